"""A scripted pushing policy for the PushOut tasks: demos, listening and tests, not learning.

For each cube in turn the tool moves above the cube on the circle-centre side, lowers to the table,
pushes the cube sideways (along +-y, away from the centre line) to the edge of the workspace and
rises again. The waypoints are planned from the cube positions at the start of the episode.
"""

from __future__ import annotations

import itertools

import torch

from .push_out import PushOutEnv

# Tool height (m above the cube's top; "low": half the cube's height, clipped to the box's floor)
# and steps spent moving to each waypoint: above, down, push, up (at the actuators' speeds: 16 steps
# a cube, so that three fit in an episode's 50).
_CLEARANCE = 0.035
_PHASES = (("above", 6), ("low", 3), ("low", 5), ("above", 2))
# m, from the cube's near face to the tool centre before the push: the leading finger's outer face is
# 3.9 cm off the tool centre at the reference gripper's narrowest (1.6 cm closed), so it comes down
# 1 cm clear of the cube.
_BEHIND = 0.05
_PUSH_Y = 0.30  # m, |y| the tool pushes to (clipped to the workspace)


def scripted_push_actions(env: PushOutEnv) -> list[torch.Tensor]:
    """``pd_ee_pos`` actions [N, 4] that push each cube of ``env`` out sideways, in cube order."""
    actions = []
    heights = {"above": env.cube_size + _CLEARANCE, "low": env.cube_size / 2}
    for cube in env.cubes:
        p = cube.pose.p  # [N, 3]
        side = torch.where(p[:, 1] >= 0, 1.0, -1.0)
        start_y = p[:, 1] - side * (env.cube_size / 2 + _BEHIND)
        for k, (height, steps) in enumerate(_PHASES):
            y = start_y if k < 2 else side * _PUSH_Y
            z = heights[height]
            target = torch.stack([p[:, 0], y, torch.full_like(y, z)], dim=-1)
            actions += [env.agent.ee_pos_action(target)] * steps
    return actions


def scripted_policy(env: PushOutEnv):
    """A TorchRL policy (tensordict in, tensordict with ``action`` out) that replays
    :func:`scripted_push_actions` planned from the current cube positions, then holds the last
    action. Plan it right after a reset."""
    actions = scripted_push_actions(env)
    replay = itertools.chain(actions, itertools.repeat(actions[-1]))

    def policy(td):
        return td.set("action", next(replay))

    policy.num_steps = len(actions)
    return policy
