"""Shared fixtures: ManiSkill envs are slow to build (about a second), so tests share them."""

import os

import gymnasium as gym
import pytest
import torch

# pytest-xdist runs one worker a core (pyproject's addopts): each worker and the commands it starts
# get that core's share of torch's and llvmpipe's threads, so that the workers do not oversubscribe.
if workers := int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "0")):
    threads = str(max(1, (os.cpu_count() or 1) // workers))
    os.environ.update(OMP_NUM_THREADS=threads, LP_NUM_THREADS=threads)
    torch.set_num_threads(int(threads))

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
