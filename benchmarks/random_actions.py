"""What uniform random actions do in a PushOut task: impacts, cube displacement and the arm's speed.

Usage: ``python benchmarks/random_actions.py [--task PushOutThree-v1] [--episodes 20] [--seed 0] [--hold 1]``

Episode ``k`` is reset with seed ``seed + k`` and driven by actions drawn uniformly in [-1, 1] from a
generator seeded with ``seed + k``, each held for ``hold`` steps (1: a new one every step, the
agents' seed frames), so two checkouts compare on the same layouts and the same action draws. State
observations (nothing rendered: contacts and motion do not depend on the camera), the default
control mode, physx_cpu. Per episode:

- impacts: (step, cube) pairs with an impact impulse above zero (as ``iscm_torchrl.trainer.episode_stats``);
- displacement: m, each cube's xy distance from its start at the episode's end, summed over cubes;
- tool speed: m/s, the tool centre's largest displacement between two control steps over their 0.05 s;
- joint speed: rad/s, the largest arm-joint speed read after any control step.

Prints the mean and the 95% interval of the mean (t) of each, and the largest tool and joint speeds,
as a markdown table.
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np
import torch
from scipy import stats

import iscm_torchrl.tasks  # noqa: F401

from _report import print_table


def run_episodes(task: str, episodes: int, seed: int, hold: int = 1) -> dict[str, np.ndarray]:
    """Per-episode impacts, displacement (m), largest tool speed (m/s) and joint speed (rad/s)."""
    wrapped = gym.make(task, obs_mode="state")
    env = wrapped.unwrapped
    dt = 1.0 / env.control_freq
    out: dict[str, list[float]] = {"impacts": [], "displacement": [], "tool_speed": [], "joint_speed": []}
    for k in range(episodes):
        wrapped.reset(seed=seed + k)
        g = torch.Generator().manual_seed(seed + k)
        tcp = env.agent.tcp.pose.p.clone()
        impacts, tool_speed, joint_speed, done, t = 0, 0.0, 0.0, False, 0
        while not done:
            if t % hold == 0:
                action = torch.rand(env.single_action_space.shape, generator=g) * 2 - 1
            t += 1
            _, _, term, trunc, info = wrapped.step(action)
            impacts += int((info["impact_impulse"] > 0).sum())
            new_tcp = env.agent.tcp.pose.p.clone()
            tool_speed = max(tool_speed, float(torch.linalg.norm(new_tcp - tcp)) / dt)
            tcp = new_tcp
            joint_speed = max(joint_speed, float(env.agent.robot.get_qvel()[0, :6].abs().max()))
            done = bool(term) or bool(trunc)
        out["impacts"].append(impacts)
        out["displacement"].append(float(info["cube_displacement"].sum()))
        out["tool_speed"].append(tool_speed)
        out["joint_speed"].append(joint_speed)
    wrapped.close()
    return {k: np.asarray(v, dtype=float) for k, v in out.items()}


def _mean_ci(x: np.ndarray) -> str:
    half = stats.t.ppf(0.975, len(x) - 1) * x.std(ddof=1) / np.sqrt(len(x)) if len(x) > 1 else float("nan")
    return f"{x.mean():.2f} [{x.mean() - half:.2f}, {x.mean() + half:.2f}]"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="PushOutThree-v1")
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--hold", type=int, default=1, help="steps each drawn action is held")
    args = parser.parse_args()
    r = run_episodes(args.task, args.episodes, args.seed, args.hold)
    rows = [[args.task, str(args.hold), str(args.episodes), _mean_ci(r["impacts"]), _mean_ci(r["displacement"]),
             _mean_ci(r["tool_speed"]), f"{r['tool_speed'].max():.2f}", f"{r['joint_speed'].max():.2f}"]]
    print_table(f"uniform random actions, seeds {args.seed}-{args.seed + args.episodes - 1}",
                ["task", "hold (steps)", "episodes", "impacts an episode", "displacement (m)",
                 "top tool speed an episode (m/s)", "top tool speed (m/s)", "top joint speed (rad/s)"], rows)


if __name__ == "__main__":
    main()
