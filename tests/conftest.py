"""Shared fixtures: ManiSkill envs are slow to build (about a second), so tests share them."""

import gymnasium as gym
import pytest
import torch

import iscm_torchrl.tasks  # noqa: F401  (registers the tasks)

SINGLE_TASKS = {"wood": "PushOutWood-v1", "metal": "PushOutMetal-v1", "ceramic": "PushOutCeramic-v1"}
ALL_TASKS = ["PushOutThree-v1", *SINGLE_TASKS.values()]
# pd_ee_pos action that parks the tool near the base, high above the table, gripper closed.
PARK = torch.tensor([-1.0, 0.0, 1.0, -1.0])


def make(env_id: str, **kwargs):
    kwargs.setdefault("obs_mode", "state")
    return gym.make(env_id, **kwargs).unwrapped


@pytest.fixture(scope="module")
def three_state():
    env = make("PushOutThree-v1")
    yield env
    env.close()


@pytest.fixture(scope="module")
def three_rgb():
    env = make("PushOutThree-v1", obs_mode="rgb")
    yield env
    env.close()
