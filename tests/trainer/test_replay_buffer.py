"""The trainer's n-step replay buffer: what a stored transition holds at an episode's end."""

import pytest
import torch
from omegaconf import OmegaConf
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torchrl.objectives.value import TD0Estimator

from iscm_torchrl.trainer.build import build_replay_buffer

GAMMA = 0.5


def episode(end: str) -> TensorDict:
    """One env's 5 steps [1, 5] (env, time), observation = step index, reward 1 a step and 10 at
    the last, whose end is ``end`` ("terminated" or "truncated"), then 3 steps of the next episode."""
    T = 8
    last = torch.zeros(1, T, 1, dtype=torch.bool)
    last[0, 4] = True
    terminated = last if end == "terminated" else torch.zeros_like(last)
    obs = torch.arange(T, dtype=torch.float32).view(1, T, 1)
    next_obs = obs + 1
    next_obs[0, 4] = 100.0  # the terminal (or truncated) observation, never a root observation
    reward = torch.ones(1, T, 1)
    reward[0, 4] = 10.0
    return TensorDict({"observation": obs,
                       "next": {"observation": next_obs, "reward": reward, "done": last.clone(),
                                "terminated": terminated.clone(), "truncated": last & ~terminated}},
                      batch_size=[1, T])


def stored(end: str, tmp_path) -> TensorDict:
    cfg = OmegaConf.create({"preset": {"buffer_size": 100, "batch_size": 4, "n_step": 2, "gamma": GAMMA}})
    rb = build_replay_buffer(cfg, ndim=2, storage_dir=tmp_path)
    rb.extend(episode(end))
    return rb.storage[:len(rb)].squeeze(1)  # [time] (the n-step transform holds the last 2 back)


@pytest.mark.parametrize("end", ["terminated", "truncated"])
def test_a_window_that_reaches_the_episode_end_carries_its_end_flags(end, tmp_path):
    data = stored(end, tmp_path)
    # step 3's window is steps 3 and 4: the reward sum and the observation after step 4
    assert data["next", "reward"][3].item() == 1.0 + GAMMA * 10.0
    assert data["next", "observation"][3].item() == 100.0
    assert data["steps_to_next_obs"][3].item() == 2
    assert data["next", "done"][3].item()
    assert data["next", "terminated"][3].item() == (end == "terminated")
    assert data["next", "truncated"][3].item() == (end == "truncated")
    # step 4's window stops at the end: one step; step 2's reaches step 3 only, which ends nothing
    assert data["steps_to_next_obs"][4].item() == 1 and data["next", "terminated"][4].item() == (end == "terminated")
    assert not data["next", "done"][2].item() and data["next", "observation"][2].item() == 4.0
    # the next episode's first window does not reach back into the ended one
    assert data["next", "observation"][5].item() == 7.0 and not data["next", "done"][5].item()


def test_the_td0_target_does_not_bootstrap_from_a_terminal_state(tmp_path):
    """The update's value estimator (TD(0) on the n-step transitions, ``gamma ** steps``), with a
    critic worth 7 everywhere: the windows that reach the terminal step get their reward only."""
    data = stored("terminated", tmp_path)
    critic = TensorDictModule(lambda obs: torch.full_like(obs, 7.0), ["observation"], ["state_value"])
    target = TD0Estimator(gamma=GAMMA, value_network=critic).value_estimate(data).squeeze(-1)
    assert target[3].item() == 1.0 + GAMMA * 10.0  # window 3-4: terminal, no bootstrap
    assert target[4].item() == 10.0
    assert target[2].item() == 1.0 + GAMMA * 1.0 + GAMMA ** 2 * 7.0  # window 2-3, then bootstrap
