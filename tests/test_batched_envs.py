"""Batched means the same: a SerialEnv / ParallelEnv of PushOut envs with the sound transforms gives,
per env, exactly what a single env gives for the same seed and actions, across the automatic
(partial) resets at the 50-step truncation."""

import functools

import pytest
import torch
from torchrl.envs import ParallelEnv, SerialEnv

from iscm_torchrl.envs import make_env

SEEDS = (3, 8)
STEPS = 60  # past the 50-step truncation: each sub-env resets on its own inside the batch
KEYS = ("pixels", "impact_impulse", "impact_partner", "audio", "spectrogram", "sound_event", "reward", "done",
        "success")


def _actions(n):
    g = torch.Generator().manual_seed(0)
    return [torch.rand(n, 4, generator=g) * 2 - 1 for _ in range(STEPS)]


def _single(seed, actions):
    env = make_env("push_out_three", seed=seed)
    td = env.reset()
    out = []
    for a in actions:
        td, nxt = env.step_and_maybe_reset(td.set("action", a))
        out.append(td["next"].select(*KEYS).clone())
    env.close()
    return torch.stack(out)


@pytest.mark.parametrize("batched", [SerialEnv, ParallelEnv])
def test_batched_envs_equal_single_envs(batched):
    actions = _actions(len(SEEDS))
    env = batched(len(SEEDS), [functools.partial(make_env, "push_out_three", seed=s) for s in SEEDS])
    td = env.reset()
    out = []
    for a in actions:
        td, _ = env.step_and_maybe_reset(td.set("action", a.unsqueeze(1)))
        out.append(td["next"].select(*KEYS).clone())
    env.close()
    batch = torch.stack(out, 1)  # [envs, steps, 1, ...]
    for i, seed in enumerate(SEEDS):
        single = _single(seed, [a[i:i + 1] for a in actions])  # [steps, 1, ...]
        assert single["done"].any(), "the rollout must cross a reset"
        for key in KEYS:
            assert torch.equal(batch[i].get(key), single.get(key)), (seed, key)
