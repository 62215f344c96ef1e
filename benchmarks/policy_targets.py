"""Where a pre-trained policy sends the tool: the targets of its deterministic actions over one episode.

Usage: ``python benchmarks/policy_targets.py RUN [RUN ...] [--seed 0]`` where each ``RUN`` is a run
directory with ``config.yaml`` and ``checkpoints/pretrain_final.pt``. One deterministic episode of the
run's pre-training task (reset with ``--seed``, no acting noise); each action's arm part is the
``pd_ee_pos`` target in the robot's base frame (m), mapped onto the run's scene's ``ee_workspace``
as the controller maps it (ManiSkill's ``clip_and_scale_action``). Prints one markdown row a run: the
targets' mean and standard deviation per axis (x forward, y lateral, z height), the fraction of
action components (gripper included, as the trainer's ``action_saturation``) within 0.05 of a bound,
and the episode's impacts ((step, cube) pairs with an impact, as the study counts them).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch
from mani_skill.utils.gym_utils import clip_and_scale_action
from omegaconf import OmegaConf
from torchrl.envs.utils import ExplorationType, set_exploration_type, step_mdp

from iscm_torchrl.envs import make_env
from iscm_torchrl.objectives.update import SATURATION
from iscm_torchrl.trainer.build import env_kwargs, load_acting_policy

from _report import print_table


def targets(run: Path, seed: int) -> tuple[torch.Tensor, torch.Tensor, int]:
    """The episode's actions [T, 4] in [-1, 1], their arm targets [T, 3] (m, base frame), its impacts."""
    cfg = OmegaConf.load(run / "config.yaml")
    env = make_env(cfg.task.env_id, sound=True, seed=seed, **env_kwargs(cfg, cfg.task))  # the run's own scene
    workspace = env.base_env.maniskill_env.agent.ee_workspace
    policy = load_acting_policy(run / "checkpoints" / "pretrain_final.pt", cfg.preset, env)
    actions, impacts = [], 0
    with set_exploration_type(ExplorationType.DETERMINISTIC), torch.no_grad():
        td = env.reset()
        for _ in range(env.max_episode_steps):
            td = env.step(policy(td))
            actions.append(td["action"][0])
            impacts += int((td["next", "impact_impulse"].sum(-1) > 0).sum())  # (step, cube) pairs, as the study
            if td["next", "done"].any():
                break
            td = step_mdp(td)
    env.close()
    a = torch.stack(actions)
    return a, clip_and_scale_action(a[:, :3], *(torch.tensor(v) for v in workspace)), impacts


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", type=Path, nargs="+")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    rows = []
    for run in args.runs:
        a, p, impacts = targets(run, args.seed)
        rows.append([str(run), *(f"{m:.2f} +- {s:.2f}" for m, s in zip(p.mean(0), p.std(0))),
                     f"{(a.abs() > SATURATION).float().mean():.2f}", str(impacts)])
    print_table(f"one deterministic episode, reset seed {args.seed}",
                ["run", "x (m)", "y (m)", "z (m)", "saturation", "impacts"], rows)


if __name__ == "__main__":
    main()
