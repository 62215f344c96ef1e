"""The control ``agent=icm_random``: its pre-training acts with uniform random actions on every frame
(ICM's losses and the DDPG updates as usual), and ``stage=all`` fine-tunes its encoder alone."""

from __future__ import annotations

import torch
from hydra import compose, initialize_config_module
from scipy import stats
from torchrl.envs import Transform

import iscm_torchrl.trainer.stage as stage
from iscm_torchrl.trainer import run, stages_for

RANDOM_FRAMES = 50  # the collector's random seed frames, for both agents


class RecordActions(Transform):
    """Keeps every action the env is stepped with ([*batch, 4] each)."""

    def __init__(self):
        super().__init__()
        self.actions: list[torch.Tensor] = []

    def _step(self, tensordict, next_tensordict):
        self.actions.append(tensordict["action"].detach().clone())
        return next_tensordict


def pretrain_actions(agent: str, tmp_path, monkeypatch) -> torch.Tensor:
    """The actions of a 200-frame smoke pre-training after its random seed frames, [150, 4]."""
    with initialize_config_module("iscm_torchrl.configs", version_base="1.3"):
        cfg = compose("config", overrides=[f"agent={agent}", "preset=smoke", "stage=pretrain", "progress=false",
                                           "threads=1", "preset.pretrain_frames=200",
                                           f"preset.init_random_frames={RANDOM_FRAMES}", "preset.eval_every=200",
                                           f"run_dir={tmp_path / agent}"])
    recorders = []

    def build_env(*args, **kwargs):
        env = build(*args, **kwargs)
        recorders.append(RecordActions())
        env.append_transform(recorders[-1])
        return env

    build = stage.build_env
    monkeypatch.setattr(stage, "build_env", build_env)
    summary = run(cfg)
    assert summary["pretrain"]["updates"] == (200 - RANDOM_FRAMES) // 2 + 1  # the updates ran as usual
    actions = torch.cat([a.reshape(-1, 4) for a in recorders[0].actions])  # the training env's (the first built)
    assert len(actions) == 200
    return actions[RANDOM_FRAMES:]


def test_random_acting_is_uniform_where_the_policy_is_not(tmp_path, monkeypatch):
    control = pretrain_actions("icm_random", tmp_path, monkeypatch)
    icm = pretrain_actions("icm", tmp_path, monkeypatch)
    # uniform on [-1, 1] in each action dimension (Kolmogorov-Smirnov), the policy's actions not
    for name, actions in (("icm_random", control), ("icm", icm)):
        p = min(stats.kstest(actions[:, d].numpy(), stats.uniform(-1, 2).cdf).pvalue for d in range(4))
        assert (p > 1e-3) == (name == "icm_random"), (name, p)


def test_random_acting_fine_tunes_its_encoder_alone():
    with initialize_config_module("iscm_torchrl.configs", version_base="1.3"):
        for preset in ("smoke", "study", "round3"):
            cfg = compose("config", overrides=["agent=icm_random", f"preset={preset}"])
            assert cfg.agent.acting == "random" and cfg.agent.curiosity == "icm"
            assert stages_for(cfg) == ["pretrain", "finetune_pr"]
        for agent in ("icm", "iscm", "iscm_reg"):
            assert compose("config", overrides=[f"agent={agent}"]).agent.acting == "policy"

