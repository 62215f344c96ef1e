"""The trainer end to end: smoke runs of the agents, multi-worker collection, resume before a checkpoint,
bad input, configs, the update's settings (exact resume: tests/trainer/test_resume_exact.py)."""

import json
import os
import subprocess
import sys

import pytest
from hydra import compose, initialize_config_module

from iscm_torchrl.trainer.runner import stages_for
from tests.smoke_run import check_smoke_run, read_csv

PY = sys.executable


def train(*args, cwd=None, timeout=600, env=None):
    return subprocess.run([PY, "-m", "iscm_torchrl.train", "progress=false", *args], capture_output=True,
                          text=True, timeout=timeout, cwd=cwd, env=env)


# ICM, ISCM and DDPG at the smoke preset: the README's sweep commands (tests/commands/test_readme_train.py: the
# basic launcher's, ICM and ISCM; the local Slurm check's, DDPG) run them and check them with the same
# check_smoke_run.
@pytest.mark.parametrize("agent", ["iscm_reg", "icm_random", "ddpg_enc"])
def test_smoke_preset_end_to_end(agent, tmp_path):
    run_dir = tmp_path / "run"
    r = train(f"agent={agent}", "preset=smoke", f"run_dir={run_dir}")
    assert r.returncode == 0, r.stderr[-2000:]
    check_smoke_run(run_dir, agent)


def test_multisync_collector_with_two_workers(tmp_path):
    run_dir = tmp_path / "run"
    r = train("agent=ddpg", "preset=smoke", "collector.workers=2", "preset.frames_per_batch=4", f"run_dir={run_dir}")
    assert r.returncode == 0, r.stderr[-2000:]
    assert json.loads((run_dir / "summary.json").read_text())["finetune_scratch"]["frames"] == 200


@pytest.mark.parametrize("args, message", [
    (["task=push_out_nine"], "unknown task 'push_out_nine'; allowed: push_out_ceramic, push_out_metal"),
    (["agent=rnd"], "unknown agent 'rnd'; allowed: ddpg, ddpg_enc, icm, icm_random, iscm, iscm_reg"),
    (["preset=huge"], "unknown preset 'huge'; allowed: calibration, cpu, explore, paper, round3, round4, smoke, study"),
    (["finetune_task=push_out_gold"], "unknown finetune_task 'push_out_gold'"),
    (["preset.pretrain_frames=0"], "preset.pretrain_frames must be a positive whole number, got 0"),
    (["preset.finetune_frames=-50"], "preset.finetune_frames must be a positive whole number, got -50"),
    (["stage=finetune"], "stage=finetune needs a pre-training snapshot"),
    (["stage=warmup"], "stage: Invalid value 'warmup', expected one of [all, pretrain, finetune, eval]"),
    (["env.num_envs=0"], "env.num_envs must be a whole number >= 1, got 0"),
    (["agent.lam=1.5"], "agent.lam must be in [0, 1], got 1.5"),
    (["preset.lr=-1"], "preset.lr must be positive, got -1"),
])
def test_bad_input_is_one_line_exit_2_and_no_run_dir(args, message, tmp_path):
    run_dir = tmp_path / "run"
    r = train("preset=smoke", *args, f"run_dir={run_dir}", timeout=120)
    assert r.returncode == 2, (r.returncode, r.stderr[-1000:])
    lines = [ln for ln in r.stderr.splitlines() if ln.strip() and "WARNING" not in ln]
    assert len(lines) == 1 and message in lines[0], r.stderr
    assert "Traceback" not in r.stderr
    assert not run_dir.exists()


def test_no_vulkan_device_is_a_clear_error(tmp_path):
    env = {**os.environ, "VK_ICD_FILENAMES": str(tmp_path / "none.json")}
    r = train("agent=ddpg", "preset=smoke", f"run_dir={tmp_path / 'run'}", env=env, timeout=120)
    assert r.returncode == 2
    assert "no Vulkan device for rendering" in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "run").exists()


def test_config_composition():
    with initialize_config_module("iscm_torchrl.configs", version_base="1.3"):
        assert compose("config").preset.name == "cpu"  # the default
        cfg = compose("config", overrides=["agent=iscm_reg", "preset=cpu", "seed=3"])
        assert cfg.agent.mode == "regressor" and cfg.agent.alpha == 0.2 and cfg.agent.lam == 0.8
        assert cfg.preset.encoder == "lite" and cfg.preset.hidden == 1024
        assert cfg.run_dir == "runs/push_out_three/iscm_reg/seed3"
        assert stages_for(cfg) == ["pretrain", "finetune_pr"]  # the main job: the encoder's fine-tuning alone
        for preset in ("smoke", "study", "paper"):
            assert stages_for(compose("config", overrides=[f"preset={preset}"])) == ["pretrain", "finetune_full",
                                                                                     "finetune_pr"]
        both = compose("config", overrides=["preset.finetune_inits=[pr,full]"])
        assert stages_for(both) == ["pretrain", "finetune_full", "finetune_pr"]  # the trainer's order
        paper = compose("config", overrides=["preset=paper"])
        assert paper.preset.encoder == "paper" and paper.preset.pretrain_frames == 200000
        assert stages_for(compose("config", overrides=["agent=ddpg"])) == ["finetune_scratch"]
        assert stages_for(compose("config", overrides=["stage=finetune", "init=pr"])) == ["finetune_pr"]
        for agent in ("iscm", "ddpg"):  # an evaluation trains nothing, whether or not the fine-tuning finished
            assert stages_for(compose("config", overrides=[f"agent={agent}", "stage=eval"])) == []


def test_an_existing_run_is_not_overwritten_without_resume(tmp_path):
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    (run_dir / "config.yaml").write_text("stage: all\n")
    r = train("preset=smoke", f"run_dir={run_dir}", timeout=120)
    assert r.returncode == 2 and "holds a run already; continue it with resume=true" in r.stderr
    assert sorted(p.name for p in run_dir.iterdir()) == ["config.yaml"]


def test_the_acting_policy_encodes_every_step():
    """Rollouts carry the previous features over: the policy must encode the new pixels anyway."""
    import torch
    from tensordict import TensorDict

    from iscm_torchrl.networks import make_agent_modules
    from iscm_torchrl.trainer.build import build_policy

    modules = make_agent_modules(4, "lite", hidden=16)
    policy = build_policy(modules)
    stale = TensorDict({"pixels": torch.randint(0, 256, (1, 9, 84, 84), dtype=torch.uint8),
                        "features": torch.zeros(1, modules.feature_dim)}, batch_size=[1])
    out = policy(stale)
    assert not torch.equal(out["features"], torch.zeros(1, modules.feature_dim))
    assert torch.allclose(out["features"], modules.encoder.module(stale["pixels"]))


def test_resume_before_any_checkpoint_starts_the_logs_over(tmp_path):
    # A run killed before its first checkpoint restarts from frame 0: its old log lines go.
    run_dir = tmp_path / "run"
    args = ["agent=ddpg", "preset=smoke", f"run_dir={run_dir}", "preset.checkpoint_every=10000"]
    assert train(*args).returncode == 0
    fps = run_dir / "logs" / "finetune_scratch" / "scalars" / "train" / "fps.csv"
    steps = [s for s, _ in read_csv(fps)]
    for f in (run_dir / "summary.json", run_dir / "checkpoints" / "finetune_scratch_final.pt"):
        f.unlink()  # as if killed at the end, before anything was saved
    r = train(*args, "resume=true")
    assert r.returncode == 0, r.stderr[-2000:]
    assert [s for s, _ in read_csv(fps)] == steps  # the run again, logged once


def test_update_settings_reach_the_update():
    """The trainer's update (``build_updater``, as a stage builds it) from the composed config, at the
    same seed, weights and batches, against the reference's settings: ``preset.smoothing_std=0``
    (round 1's deterministic actions) fits another critic from the first update on;
    ``preset.update_steps=joint`` (round 1's) has the same first critic loss (nothing is stepped
    before it in either) and another first actor loss (the reference's reads the stepped critic);
    ``preset.critic_regression=min`` (round 1's) another critic loss from the first update and another
    Q from the second. In-process on synthetic pixels: the path from the command's overrides to the
    update that a run takes, without its env."""
    import torch

    from iscm_torchrl.networks import make_agent_modules
    from iscm_torchrl.trainer.build import build_updater
    from tests.objectives.test_objectives import A, pixel_batch

    logs = {}
    for setting in ("reference", "preset.smoothing_std=0", "preset.update_steps=joint", "preset.critic_regression=min"):
        with initialize_config_module("iscm_torchrl.configs", version_base="1.3"):
            cfg = compose("config",
                          overrides=["agent=ddpg", "preset=smoke", *([setting] if setting != "reference" else [])])
        torch.manual_seed(0)
        modules = make_agent_modules(A, cfg.preset.encoder, hidden=32)
        updater = build_updater(cfg, modules, None, pretrain=False, target_critic=None, device="cpu", seed=0)
        logs[setting] = [updater(pixel_batch(seed=i)) for i in range(2)]
    ref, smooth, joint, low = (logs[s] for s in ("reference", "preset.smoothing_std=0", "preset.update_steps=joint",
                                                 "preset.critic_regression=min"))
    differ = lambda a, b: a.item() != pytest.approx(b.item(), rel=1e-3)  # noqa: E731
    assert differ(smooth[0]["loss_value"], ref[0]["loss_value"])
    assert torch.equal(joint[0]["loss_value"], ref[0]["loss_value"])
    assert differ(joint[0]["loss_actor"], ref[0]["loss_actor"])
    assert differ(low[0]["loss_value"], ref[0]["loss_value"]) and differ(low[1]["q_value"], ref[1]["q_value"])
