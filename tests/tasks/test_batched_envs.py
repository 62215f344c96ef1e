"""Batched means the same: a SerialEnv / ParallelEnv of PushOut envs with the sound transforms gives,
per env, exactly what a single env gives for the same seed and actions, across the automatic
(partial) resets at the 50-step truncation."""

import functools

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


def _batched(batched, actions):
    env = batched(len(SEEDS), [functools.partial(make_env, "push_out_three", seed=s) for s in SEEDS])
    td = env.reset()
    out = []
    for a in actions:
        td, _ = env.step_and_maybe_reset(td.set("action", a.unsqueeze(1)))
        out.append(td["next"].select(*KEYS).clone())
    env.close()
    return torch.stack(out, 1)  # [envs, steps, 1, ...]


def test_batched_envs_equal_single_envs():
    """SerialEnv and ParallelEnv against the same single-env rollouts (made once: they are most of the time)."""
    actions = _actions(len(SEEDS))
    singles = [_single(seed, [a[i:i + 1] for a in actions]) for i, seed in enumerate(SEEDS)]  # [steps, 1, ...]
    for single in singles:
        assert single["done"].any(), "the rollout must cross a reset"
    for batched in (SerialEnv, ParallelEnv):
        batch = _batched(batched, actions)
        for i, seed in enumerate(SEEDS):
            for key in KEYS:
                assert torch.equal(batch[i].get(key), singles[i].get(key)), (batched.__name__, seed, key)
