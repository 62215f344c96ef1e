"""The OpenManipulator-Pro: URDF, inertias, control modes, IK over the workspace."""

import itertools

import numpy as np
import pytest
import torch

from iscm_torchrl.tasks.push_out import CUBE_SIZE, ROBOT_BASE_X
from iscm_torchrl.tasks.robots.open_manipulator_p import urdf as om_urdf
from iscm_torchrl.tasks.robots.open_manipulator_p.open_manipulator_p import OpenManipulatorP
from tests.conftest import ALL_TASKS, make


def test_committed_urdf_matches_generator():
    assert om_urdf.URDF_PATH.read_text() == om_urdf.build_urdf()


def test_box_inertia_formula():
    ixx, iyy, izz = om_urdf.box_inertia(12.0, (1.0, 2.0, 3.0))
    assert (ixx, iyy, izz) == pytest.approx((13.0, 10.0, 5.0))


def test_published_kinematics_and_masses():
    joints = {j.name: j for j in om_urdf.JOINTS}
    assert joints["joint3"].xyz == (0.030, -0.0115, 0.264)
    assert joints["joint6"].axis == (1, 0, 0)
    links = {link.name: link for link in om_urdf.LINKS}
    assert [links[f"link{i}"].mass for i in range(1, 7)] == [0.856, 0.947, 1.303, 1.160, 0.447, 0.433]


@pytest.mark.parametrize("task", ALL_TASKS)
@pytest.mark.parametrize("mode", ["pd_ee_pos", "pd_ee_delta_pos", "pd_joint_delta_pos"])
def test_every_task_and_control_mode_steps(task, mode):
    env = make(task, control_mode=mode)
    env.reset(seed=1)
    assert env.agent.control_mode == mode
    dim = env.single_action_space.shape[0]
    assert dim == (7 if mode == "pd_joint_delta_pos" else 4)
    q0 = env.agent.robot.get_qpos().clone()
    for _ in range(3):
        obs, reward, terminated, truncated, info = env.step(torch.full((dim,), 0.5))
    assert torch.isfinite(obs).all()
    assert not torch.allclose(env.agent.robot.get_qpos(), q0), "the arm did not move"
    env.close()


def test_default_control_mode_is_absolute_ee_position(three_state):
    assert three_state.agent.control_mode == "pd_ee_pos"
    assert three_state.single_action_space.shape == (4,)


def _base_target(env, action):
    low, high = (torch.tensor(v) for v in env.agent.ee_workspace)
    return low + (torch.as_tensor(action[:3]) + 1) / 2 * (high - low)


@pytest.mark.parametrize("action", [[0.0, 0.0, 0.0], [0.8, -0.8, -0.9], [-0.8, 0.8, 0.5], [0.9, 0.9, -0.5]])
def test_pd_ee_pos_reaches_its_target(three_state, action):
    env = three_state
    env.reset(seed=0)
    a = torch.tensor([*action, -1.0])
    for _ in range(15):
        env.step(a)
    base = env.agent.robot.pose.p[0]
    tcp = env.agent.tcp.pose.p[0] - base
    assert torch.linalg.norm(tcp - _base_target(env, a)) < 0.01


def test_workspace_box_is_the_references_square_centred_on_the_circle():
    low, high = (np.array(v) for v in OpenManipulatorP.ee_workspace)
    centre = (low + high) / 2
    assert centre[:2] == pytest.approx([-ROBOT_BASE_X, 0.0])  # the circle's centre, base frame
    assert (high - low)[:2] == pytest.approx([0.7, 0.7])  # ManipulateSound's ACTION_RANGE_VEC
    assert 0.0 < low[2] < CUBE_SIZE < high[2]  # the tool meets the cube at its floor


def test_position_ik_is_stateless_and_solves_the_whole_box(three_state):
    ik = three_state.agent.controller.controllers["arm"].ik
    low, high = (torch.tensor(v, dtype=torch.float64) for v in OpenManipulatorP.ee_workspace)
    g = torch.Generator().manual_seed(0)
    p = low + torch.rand(500, 3, generator=g, dtype=torch.float64) * (high - low)
    # Solved directly (from the same start, whatever came before): every point within 0.1 mm.
    assert torch.linalg.norm(ik.tool_position(ik.solve(p)) - p, dim=-1).max() < 1e-4
    # Tabulated and interpolated, as the controller uses it: within 3 mm; the same answer twice.
    q = ik(p.float())
    assert torch.linalg.norm(ik.tool_position(q) - p, dim=-1).max() < 3e-3
    assert torch.equal(ik(p.float().flip(0)).flip(0), q)


def _tool_axis_down(ik, targets: torch.Tensor) -> torch.Tensor:
    """cos of the angle between the tool axis (the end link's x) and straight down, at each target's solve."""
    pose = ik.chain.forward_kinematics(ik.solve(targets)).get_matrix()
    return -pose[:, 2, 0]


def test_reference_ik_solves_from_zero_joints_for_the_position_alone(three_state):
    """The reference env's ikpy: every solve from all joints zero, no term for the tool's tilt;
    ``ik=tool_down`` (ours before) starts from the rest keyframe and pulls the tool straight down."""
    ik = three_state.agent.controller.controllers["arm"].ik
    assert torch.equal(ik.q_start, torch.zeros(6, dtype=torch.float64)) and ik.orientation_gain == 0.0
    env = make("PushOutThree-v1", ik="tool_down")
    down = env.agent.controller.controllers["arm"].ik
    assert torch.allclose(down.q_start, torch.tensor(OpenManipulatorP.keyframes["rest"].qpos[:6]))
    assert down.orientation_gain > 0
    low = torch.tensor([[0.35, y, 0.04] for y in (-0.2, 0.0, 0.2)], dtype=torch.float64)
    assert (_tool_axis_down(down, low) > _tool_axis_down(ik, low) + 0.05).all()
    env.close()


def _tcp_in_base(env) -> torch.Tensor:
    return env.agent.tcp.pose.p[0] - env.agent.robot.pose.p[0]


def _reach(env, action: torch.Tensor, steps: int = 20) -> tuple[int, float, float, float]:
    """Hold ``action`` until the tool centre is within 2 cm of its target; (steps, error m, top tool
    speed m/s, top joint speed over each joint's limit)."""
    target = _base_target(env, action)
    limits = torch.tensor([env.agent.joint_velocity[n] for n in env.agent.arm_joint_names])
    dt = 1.0 / env.control_freq
    tool_speed = joint_ratio = 0.0
    for k in range(1, steps + 1):  # noqa: B007 (k, the steps taken, is returned after the loop)
        before = _tcp_in_base(env)
        env.step(action)
        tool_speed = max(tool_speed, float(torch.linalg.norm(_tcp_in_base(env) - before)) / dt)
        joint_ratio = max(joint_ratio, float((env.agent.robot.get_qvel()[0, :6].abs() / limits).max()))
        err = float(torch.linalg.norm(_tcp_in_base(env) - target))
        if err < 0.02:
            break
    return k, err, tool_speed, joint_ratio


def _tool_speed_limit(env) -> float:
    """m/s, the tool's top speed: the fastest joint's limit at 0.87 m (the actuators' 3.4-3.5 rad/s
    give 3.0 m/s, the arm's 0.8 m reach and the joints' sum)."""
    return 0.87 * max(env.agent.joint_velocity[n] for n in env.agent.arm_joint_names)


# PhysX holds a joint to its speed limit but for the push of a contact: a fingertip that touches the
# table on a low move throws a joint up to 12% past it (measured; never more than 15%).
JOINT_SPEED_SLACK = 1.15


def test_every_corner_reaches_every_other_corner_in_one_second_at_the_actuators_speeds():
    env = make("PushOutThree-v1", arm_speed="real")
    env.reset(seed=0)
    corners = [torch.tensor([*c, -1.0]) for c in itertools.product([-1.0, 1.0], repeat=3)]
    for a, b in itertools.permutations(corners, 2):
        assert _reach(env, a)[1] < 0.02, a
        steps, err, tool_speed, joint_ratio = _reach(env, b)
        assert err < 0.02, (a, b, err)
        assert tool_speed < _tool_speed_limit(env) and joint_ratio < JOINT_SPEED_SLACK, (a, b, tool_speed)
    env.close()


def test_200_random_targets_reached_from_wherever_the_last_one_left_the_arm(three_state):
    """At the default URDF speeds a move from beside the base (the box's near low corners) to its far
    half can knock the wrist (5.1 N m) over against the table, and it stays jammed while that target
    holds (measured: 6 of the 56 corner-to-corner moves, 1 of these 201): at most 2 misses, and the
    next target frees the arm."""
    env = three_state
    env.reset(seed=0)
    g = torch.Generator().manual_seed(1)
    missed = []
    for i in range(201):  # each target is the next one's start
        a = torch.cat([torch.rand(3, generator=g) * 2 - 1, torch.tensor([-1.0])])
        steps, err, tool_speed, joint_ratio = _reach(env, a)
        if err >= 0.02:
            missed.append(i)
        assert tool_speed < _tool_speed_limit(env) and joint_ratio < JOINT_SPEED_SLACK, (a, tool_speed, joint_ratio)
    assert len(missed) <= 2 and all(i + 1 not in missed for i in missed), missed


def test_joint_speed_limits_are_the_actuators_no_load_speeds():
    rpm = {j.name: j.velocity * 60 / (2 * np.pi) for j in om_urdf.JOINTS if j.type == "revolute"}
    assert rpm == pytest.approx({"joint1": 33.1, "joint2": 33.1, "joint3": 33.3, "joint4": 33.3,
                                 "joint5": 32.7, "joint6": 32.7})
    assert OpenManipulatorP.joint_velocity["joint1"] == pytest.approx(33.1 * 2 * np.pi / 60)


def test_rest_keyframe(three_state):
    env = three_state
    env.reset(seed=0)
    tcp = env.agent.tcp.pose.p[0] - env.agent.robot.pose.p[0]
    assert tcp.tolist() == pytest.approx([0.22, 0.0, 0.2], abs=2e-3)


def _finger_openings(env, gripper_action: float) -> tuple[float, float]:
    """Each finger's opening (m) after holding the gripper action for 10 steps, the tool high."""
    env.reset(seed=0)
    for _ in range(10):
        env.step(torch.tensor([0.0, 0.0, 1.0, gripper_action]))
    q = env.agent.robot.get_qpos()[0]
    return float(q[6]), float(q[7])


def test_reference_gripper_map_is_most_open_at_minus_one_and_never_closes(three_state):
    """The reference env's gripper: -1 the most open, +1 5 cm narrower (both fingers at 20-55 degrees)."""
    (left, right), (left_n, right_n) = _finger_openings(three_state, -1.0), _finger_openings(three_state, 1.0)
    assert left == pytest.approx(0.048, abs=2e-3) and right == pytest.approx(left, abs=1e-3)
    assert left_n == pytest.approx(0.023, abs=2e-3) and right_n == pytest.approx(left_n, abs=1e-3)
    assert three_state.agent.gripper_closed_action == 1.0


def test_closed_open_gripper_map_closes_at_minus_one():
    env = make("PushOutThree-v1", gripper="closed_open")
    assert _finger_openings(env, -1.0)[0] == pytest.approx(0.0, abs=2e-3)
    assert _finger_openings(env, 1.0)[0] == pytest.approx(0.048, abs=2e-3)
    assert env.agent.gripper_closed_action == -1.0
    env.close()


def test_ik_table_kept_on_disk_is_the_solved_one(tmp_path, monkeypatch):
    from iscm_torchrl.tasks.robots.open_manipulator_p.position_ik import position_ik

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    q0 = tuple(OpenManipulatorP.keyframes["rest"].qpos[:6])
    args = (str(om_urdf.URDF_PATH), "tcp", q0, (-np.pi,) * 6, (np.pi,) * 6, *OpenManipulatorP.ee_workspace)
    solved = position_ik.__wrapped__(*args)  # no file yet: solves and writes it
    (written,) = (tmp_path / "iscm_torchrl").glob("position_ik_*.pt")
    loaded = position_ik.__wrapped__(*args)
    assert torch.equal(loaded.table, solved.table) and torch.equal(torch.load(written), solved.table)
