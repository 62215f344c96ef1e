"""Pre-training's exploration remedies (issue 57), each a setting whose default is the reference's
agent: the critic warm-up (``actor_warmup``), the penalty on the actor's pre-tanh outputs
(``pre_tanh_weight``), the acting noise's schedule (``stddev_schedule``) and the seed frames' held
random actions (``seed_hold``). Each changes what it says; the defaults compute what they did."""

from __future__ import annotations

import pytest
import torch
from hydra import compose, initialize_config_module
from tensordict import TensorDict
from tensordict.nn import TensorDictModule, TensorDictSequential
from torchrl.collectors import Collector
from torchrl.data import Bounded

import iscm_torchrl.trainer.stage as stage
from iscm_torchrl.networks import ExplorationNoise
from iscm_torchrl.noise_schedule import parse_schedule
from iscm_torchrl.seed_actions import HeldSeedPolicy
from iscm_torchrl.trainer import run
from tests.objectives.test_objectives import A, _params, agent, pixel_batch
from tests.trainer.test_random_acting import RecordActions


def test_schedules_are_drqv2s_constant_and_linear_forms():
    linear = parse_schedule("linear(1.0, 0.2, 20000)")
    assert [linear(f) for f in (0, 10000, 20000, 90000)] == pytest.approx([1.0, 0.6, 0.2, 0.2])
    assert parse_schedule("0.2")(12345) == 0.2
    for bad in ("fast", "-0.1", "nan", "linear(1, 0.2, 0)", "linear(1, -1, 5)", "linear(a, b, c)",
                "step_linear(1,0,1,0,1)"):
        with pytest.raises(ValueError, match="is not a noise schedule; allowed: a number >= 0"):
            parse_schedule(bad)


class ZeroActor(torch.nn.Module):
    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        return torch.zeros(*observation.shape[:-1], 1)


def test_a_stepped_noise_changes_the_collectors_actions():
    """The collector acts with the policy object itself: the std a trainer steps is the std it acts with."""
    from torchrl.envs import GymEnv

    env = GymEnv("Pendulum-v1")
    env.set_seed(0)
    noise = ExplorationNoise("linear(0.0, 1.0, 100)")
    policy = TensorDictSequential(TensorDictModule(ZeroActor(), ["observation"], ["action"]),
                                  TensorDictModule(noise, ["action"], ["action"]))
    collector = Collector(env, policy, frames_per_batch=100, total_frames=200, auto_register_policy_transforms=False)
    batches = []
    for data in collector:
        batches.append(data["action"].clone())
        noise.step(100 * len(batches))
    collector.shutdown()
    assert torch.all(batches[0] == 0)  # std 0 at frame 0
    assert batches[1].std().item() == pytest.approx(0.75, abs=0.12)  # std 1, clamped to [-1, 1]


def test_held_seed_policy_holds_each_draw_then_hands_over():
    spec = Bounded(-1.0, 1.0, shape=(A,))
    policy = TensorDictModule(lambda obs: torch.full((A,), 0.5), ["observation"], ["action"])
    held = HeldSeedPolicy(policy, spec, seed_frames=20, hold=5)
    torch.manual_seed(0)
    actions = torch.stack([held(TensorDict({"observation": torch.zeros(3)}, []))["action"] for _ in range(25)])
    for block in actions[:20].split(5):
        assert torch.all(block == block[0])
    assert len({tuple(b[0].tolist()) for b in actions[:20].split(5)}) == 4  # a new draw every 5 frames
    assert torch.all(actions[20:] == 0.5)  # the policy's from the seed frames' end
    held.restart(18)  # a resume at frame 18: a new draw, held to the seed frames' end
    resumed = torch.stack([held(TensorDict({"observation": torch.zeros(3)}, []))["action"] for _ in range(3)])
    assert torch.equal(resumed[0], resumed[1]) and not torch.equal(resumed[0], actions[15])
    assert torch.all(resumed[2] == 0.5)


def test_actor_warmup_leaves_the_actor_unstepped_for_k_updates():
    up = agent(actor_warmup=2)
    actor0, critic0 = _params(up.modules.actor), _params(up.modules.critic)
    for s in range(2):
        up(pixel_batch(seed=s))
    assert all(torch.equal(a, b) for a, b in zip(actor0, _params(up.modules.actor)))
    assert not all(torch.equal(a, b) for a, b in zip(critic0, _params(up.modules.critic)))
    up(pixel_batch(seed=2))
    assert up.updates == 3 and not all(torch.equal(a, b) for a, b in zip(actor0, _params(up.modules.actor)))


@pytest.mark.parametrize("update_steps", ["sequential", "joint"])
def test_actor_warmup_in_the_joint_update_steps_every_optimizer_but_the_actors(update_steps):
    up = agent(actor_warmup=1, update_steps=update_steps)
    actor0, encoder0 = _params(up.modules.actor), _params(up.encoder)
    up(pixel_batch(seed=0))
    assert all(torch.equal(a, b) for a, b in zip(actor0, _params(up.modules.actor)))
    assert not all(torch.equal(a, b) for a, b in zip(encoder0, _params(up.encoder)))


def test_pre_tanh_penalty_is_rlkits_weighted_mean_of_summed_squares():
    batch = pixel_batch(seed=0)
    twin, up = agent(seed=1, pre_tanh_weight=0.5), agent(seed=1, pre_tanh_weight=0.5)
    encoded = twin.encode(batch.clone())  # the features of up's first update (the same first shifts)
    u = twin.modules.actor.module.pre_tanh(encoded["features"].detach())
    expected = 0.5 * u.pow(2).sum(-1).mean()
    plain = agent(seed=1)
    out, out_plain = (torch.manual_seed(11) and m(batch) for m in (up, plain))  # the same dropout in both
    torch.testing.assert_close(out["loss_pre_tanh"], expected.detach(), rtol=1e-5, atol=0)
    assert "loss_pre_tanh" not in out_plain.keys()
    torch.testing.assert_close(out["loss_actor"], out_plain["loss_actor"])  # the same Q part before the step
    assert not all(torch.equal(a, b) for a, b in zip(_params(up.modules.actor), _params(plain.modules.actor)))


def test_defaults_compute_the_reference_update():
    """``actor_warmup=0`` and ``pre_tanh_weight=0`` are the update as it was (bit for bit)."""
    runs = []
    for kw in ({}, {"actor_warmup": 0, "pre_tanh_weight": 0.0}):
        up = agent(seed=3, **kw)
        metrics = [up(pixel_batch(seed=s)) for s in range(2)]
        runs.append((_params(up), metrics))
    assert all(torch.equal(x, y) for x, y in zip(runs[0][0], runs[1][0]))
    assert runs[0][1][1].keys() == runs[1][1][1].keys()


def test_trainer_holds_seed_actions_and_steps_the_noise_schedule(tmp_path, monkeypatch):
    """A smoke pre-training with ``seed_hold=10`` and a std from 5 to 0 over 120 frames: its 50 seed
    frames are 5 held draws; the noisy frames after them are mostly clamped at the bounds, the
    frames after 120 none (the actor's tanh alone)."""
    with initialize_config_module("iscm_torchrl.configs", version_base="1.3"):
        cfg = compose("config", overrides=["agent=iscm", "preset=smoke", "stage=pretrain", "progress=false",
                                           "threads=1", "preset.pretrain_frames=200", "preset.init_random_frames=50",
                                           "preset.eval_every=200", "agent.seed_hold=10", "agent.actor_warmup=20",
                                           "agent.pre_tanh_weight=0.1", "agent.stddev_schedule='linear(5.0,0.0,120)'",
                                           f"run_dir={tmp_path / 'run'}"])
    recorders = []
    build = stage.build_env

    def build_env(*args, **kwargs):
        env = build(*args, **kwargs)
        recorders.append(RecordActions())
        env.append_transform(recorders[-1])
        return env

    monkeypatch.setattr(stage, "build_env", build_env)
    run(cfg)
    actions = torch.cat([a.reshape(-1, 4) for a in recorders[0].actions])
    assert len(actions) == 200
    blocks = actions[:50].split(10)
    assert all(torch.all(b == b[0]) for b in blocks) and len({tuple(b[0].tolist()) for b in blocks}) == 5
    assert (actions[52:100].abs() == 1).float().mean() > 0.5
    assert (actions[124:].abs() == 1).float().mean() == 0
    logs = tmp_path / "run" / "logs" / "pretrain" / "scalars" / "train"
    assert (logs / "loss_pre_tanh.csv").read_text().strip()
