"""The task's calibration table: what uniform random actions do under each setting of the scene.

Usage: ``python benchmarks/task_calibration.py [--episodes 200] [--rows all] [--jobs 2] [--json FILE]``

Each row is one choice of the settings the reference leaves open or that we chose ourselves (the
cube's edge, the IK's start and tilt term, the box's floor, the arm's speed), every other setting at
:data:`BASELINE`, the reference's facts (its 5 cm floor, its IK, layout, gripper map and masses) and
the actuators' speeds: the calibration's starting point, not the default it chose. Per row and task
(``PushOutCeramic-v1``,
``PushOutThree-v1``), ``episodes`` episodes, episode ``k`` reset with seed ``k`` and driven by actions
drawn uniformly in [-1, 1] from a generator seeded with ``k``, a new one every step (the agents' seed
frames); state observations (nothing rendered), physx_cpu. Columns:

- touched: % of episodes in which a cube was touched (a robot impact on it, or a cube moved > 5 mm);
- impacts: (step, cube) pairs with an impact impulse, an episode (as the trainer's ``explore/impacts``);
- fingertip z: the lowest point of the two finger boxes above the table at every step's end, p5 and
  median (cm), beside the same point at the IK's solution of the step's action (the commanded pose);
- successes per 100 episodes;
- the fastest cube on the table (its centre above the table's top) and the tool's peak speed (m/s,
  instantaneous, read at the control steps' ends).

``--json`` writes every number of the table (for ``results/calibration/``). Rows run ``--jobs`` at a
time, each process on one thread.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import torch

BASELINE = dict(cube_size=0.045, ik="reference", ee_floor=0.05, arm_speed="real")


@dataclass(frozen=True)
class Row:
    name: str
    settings: dict

    def kwargs(self) -> dict:
        return {**BASELINE, **self.settings}


def _rows() -> list[Row]:
    rows = [Row(f"edge {e * 100:g} cm", dict(cube_size=e)) for e in (0.045, 0.063, 0.07, 0.10)]
    for edge in (0.045, 0.063):
        rows += [Row(f"edge {edge * 100:g} cm, ik tool_down", dict(cube_size=edge, ik="tool_down")),
                 Row(f"edge {edge * 100:g} cm, floor 3 cm", dict(cube_size=edge, ee_floor=0.03)),
                 Row(f"edge {edge * 100:g} cm, urdf speed", dict(cube_size=edge, arm_speed="urdf"))]
    rows += [Row("edge 6.3 cm, ik tool_down, floor 3 cm", dict(cube_size=0.063, ik="tool_down", ee_floor=0.03)),
             Row("edge 6.3 cm, floor 3 cm, urdf speed", dict(cube_size=0.063, ee_floor=0.03, arm_speed="urdf")),
             Row("edge 7 cm, floor 3 cm", dict(cube_size=0.07, ee_floor=0.03)),
             Row("round 3's env (4.5 cm, tool_down, floor 3 cm, jittered, closed_open, real masses)",
                 dict(cube_size=0.045, ik="tool_down", ee_floor=0.03, cube_layout="jittered",
                      gripper="closed_open", cube_masses="real"))]
    return rows


ROWS = _rows()
TASKS = ("PushOutCeramic-v1", "PushOutThree-v1")

# m, in the gripper frame (x along the tool, from the tool centre at the fingertips' end): each finger
# box's corners but for its opening q along +-y (urdf.py: origin 0.08 m out, 6 mm off the axis, box
# 0.06 x 0.01 x 0.02 centred 0.03 m further and 5 mm out).
_FINGER_X = (-0.06, 0.0)
_FINGER_Y = (0.006, 0.016)
_FINGER_Z = (-0.01, 0.01)


def lowest_finger_z(tcp: torch.Tensor, opening: float) -> float:
    """The lowest point (m above the table) of both finger boxes for the tool-centre pose ``tcp``
    [4, 4] (base frame = world heights) at finger opening ``opening`` (m)."""
    import torch

    corners = torch.tensor([[x, s * (y + opening), z, 1.0] for x in _FINGER_X for y in _FINGER_Y
                            for z in _FINGER_Z for s in (1, -1)], dtype=tcp.dtype)
    return float((tcp @ corners.T)[2].min())


def run_row(row: Row, task: str, episodes: int) -> dict:
    """One row's numbers on one task (means over episodes, percentiles over steps)."""
    import gymnasium as gym
    import torch

    import iscm_torchrl.tasks  # noqa: F401
    from iscm_torchrl.tasks import PARTNER_ROBOT

    torch.set_num_threads(1)
    wrapped = gym.make(task, obs_mode="state", **row.kwargs())
    env = wrapped.unwrapped
    arm = env.agent.controller.controllers["arm"]
    finger = env.agent.robot.active_joints_map["finger_left_joint"]
    touched, impacts, successes, cube_speed, tool_speed = [], [], [], 0.0, 0.0
    actual_z, commanded_z = [], []
    for k in range(episodes):
        wrapped.reset(seed=k)
        g = torch.Generator().manual_seed(k)
        hit, n_impacts, done = False, 0, False
        while not done:
            action = torch.rand(env.single_action_space.shape, generator=g) * 2 - 1
            _, _, term, trunc, info = wrapped.step(action)
            done = bool(term) or bool(trunc)
            n_impacts += int((info["impact_impulse"] > 0).sum())
            hit |= bool((info["impact_partner"] == PARTNER_ROBOT).any())
            opening = float(finger.qpos[0])
            tcp_world = env.agent.tcp.pose.to_transformation_matrix()[0].double()
            actual_z.append(lowest_finger_z(tcp_world, opening))
            goal = arm.ik.chain.forward_kinematics(arm._goal_qpos.double().cpu()).get_matrix()[0]
            commanded_z.append(lowest_finger_z(goal, opening))
            # A cube falling off the table's edge speeds up under gravity: only cubes on the table count.
            cube_speed = max([cube_speed] + [float(torch.linalg.norm(c.linear_velocity)) for c in env.cubes
                                             if float(c.pose.p[0, 2]) > 0])
            tool_speed = max(tool_speed, float(torch.linalg.norm(env.agent.tcp.linear_velocity)))
        touched.append(hit or bool((info["cube_displacement"] > 0.005).any()))
        impacts.append(n_impacts)
        successes.append(bool(info["success"].any()))
    wrapped.close()
    pct = lambda v, q: float(np.percentile(np.asarray(v) * 100, q))  # noqa: E731, cm
    return dict(row=row.name, settings=row.kwargs(), task=task, episodes=episodes,
                touched_pct=100 * float(np.mean(touched)), impacts=float(np.mean(impacts)),
                finger_z_p5_cm=pct(actual_z, 5), finger_z_median_cm=pct(actual_z, 50),
                commanded_z_p5_cm=pct(commanded_z, 5), commanded_z_median_cm=pct(commanded_z, 50),
                successes_per_100=100 * float(np.mean(successes)), cube_speed=cube_speed, tool_speed=tool_speed)


def _job(args) -> dict:
    return run_row(*args)


def table_rows(results: list[dict]) -> list[list[str]]:
    """The markdown table's rows: one a (row, task)."""
    return [[r["row"], r["task"].removeprefix("PushOut").removesuffix("-v1"), f"{r['touched_pct']:.1f}",
             f"{r['impacts']:.2f}", f"{r['finger_z_p5_cm']:.1f} / {r['finger_z_median_cm']:.1f}",
             f"{r['commanded_z_p5_cm']:.1f} / {r['commanded_z_median_cm']:.1f}", f"{r['successes_per_100']:.1f}",
             f"{r['cube_speed']:.2f}", f"{r['tool_speed']:.2f}"] for r in results]


HEADER = ["row", "task", "touched (% episodes)", "impacts an episode", "fingertip z p5 / median (cm)",
          "commanded fingertip z p5 / median (cm)", "successes per 100", "fastest cube (m/s)",
          "tool peak speed (m/s)"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--rows", default="all", help="comma-separated row numbers (0-based), or all")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--json", default=None, help="write every number here")
    args = parser.parse_args()
    if args.episodes < 1 or args.jobs < 1:
        parser.error("--episodes and --jobs must be positive")
    chosen = ROWS if args.rows == "all" else [ROWS[int(i)] for i in args.rows.split(",")]
    jobs = [(row, task, args.episodes) for row in chosen for task in TASKS]
    with mp.get_context("spawn").Pool(args.jobs) as pool:
        results = pool.map(_job, jobs, chunksize=1)
    from _report import print_table

    print_table(f"uniform random actions, episode seeds 0-{args.episodes - 1}", HEADER, table_rows(results),
                numeric_from=2)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(dict(rows=[asdict(r) for r in chosen], results=results), f, indent=1)


if __name__ == "__main__":
    main()
