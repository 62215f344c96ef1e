"""Env steps per second: PushOut (rgb 84x84 plus contact impulses) against stock PushCube-v1.

Usage: ``python benchmarks/env.py [--steps 300] [--repeats 3] [--gpu-envs 256]``

All rows are measured in the same run, one env on the CPU (physx_cpu), uniform random actions in [-1, 1] drawn
before timing;
each row is the median over ``--repeats`` timed runs of ``--steps`` steps after 20 warm-up steps
(resets included where an episode ends). With CUDA, a physx_cuda row with ``--gpu-envs`` envs is
added. Prints a markdown table.
"""

from __future__ import annotations

import argparse
import statistics
import time

import gymnasium as gym
import torch

import iscm_torchrl.tasks  # noqa: F401
from iscm_torchrl.envs import make_env

from _report import print_table


def _time_gym(env, steps: int) -> float:
    env.reset(seed=0)
    n = env.unwrapped.num_envs
    # Uniform random actions drawn before timing, so that the sampler is not timed.
    space = env.unwrapped.single_action_space
    actions = torch.rand(steps + 20, n, *space.shape) * 2 - 1

    def run(first, k):
        for i in range(first, first + k):
            _, _, term, trunc, _ = env.step(actions[i])
            if n == 1 and (bool(term) or bool(trunc)):
                env.reset()

    run(0, 20)
    t = time.perf_counter()
    run(20, steps)
    return steps * n / (time.perf_counter() - t)


def _time_torchrl(env, steps: int) -> float:
    # Uniform random actions drawn before timing, so that the spec's sampler is not timed.
    actions = iter(torch.rand(steps + 20, *env.action_spec.shape) * 2 - 1)

    def policy(td):
        return td.set("action", next(actions))

    env.rollout(20, policy, break_when_any_done=False)
    t = time.perf_counter()
    env.rollout(steps, policy, break_when_any_done=False)
    return steps * env.batch_size.numel() / (time.perf_counter() - t)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--gpu-envs", type=int, default=256)
    args = parser.parse_args()
    rgb84 = dict(obs_mode="rgb", sensor_configs=dict(width=84, height=84))

    rows: list[tuple[str, str, object]] = [
        ("PushCube-v1, rgb 84x84 (ManiSkill)", "cpu x1", lambda: gym.make("PushCube-v1", **rgb84)),
        ("PushCube-v1, state (ManiSkill)", "cpu x1", lambda: gym.make("PushCube-v1", obs_mode="state")),
        ("PushOutThree-v1, rgb 84x84 + impulses (ManiSkill)", "cpu x1", lambda: gym.make("PushOutThree-v1")),
        ("PushOutThree-v1, rgb 84x84 + impulses (TorchRL env)", "cpu x1",
         lambda: make_env("push_out_three", sound=False, frame_stack=1)),
        ("PushOutThree-v1, pre-training env: + sound, 3 frames stacked (TorchRL env)", "cpu x1",
         lambda: make_env("push_out_three")),
    ]
    if torch.cuda.is_available():
        n = args.gpu_envs
        rows.append(("PushOutThree-v1, pre-training env: + sound, 3 frames stacked (TorchRL env)", f"cuda x{n}",
                     lambda: make_env("push_out_three", num_envs=n, device="cuda")))

    results = []
    for name, where, build in rows:
        env = build()
        timer = _time_torchrl if "TorchRL" in name else _time_gym
        rates = [timer(env, args.steps) for _ in range(args.repeats)]
        env.close()
        results.append((name, where, statistics.median(rates)))

    base = results[0][2]
    print_table("", ["env", "sim", "env steps/s", "vs PushCube rgb"],
                [[name, where, f"{rate:,.0f}", f"{rate / base:.1f}x"] for name, where, rate in results], numeric_from=2)


if __name__ == "__main__":
    main()
