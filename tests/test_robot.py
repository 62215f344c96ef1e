"""The OpenManipulator-Pro: URDF, inertias, control modes, IK over the workspace."""

import numpy as np
import pytest
import sapien
import torch

from iscm_torchrl.tasks.robots.open_manipulator_p import urdf as om_urdf
from iscm_torchrl.tasks.robots.open_manipulator_p.open_manipulator_p import TOOL_QUAT, OpenManipulatorP

from .conftest import ALL_TASKS, PARK, make


def test_committed_urdf_matches_generator():
    assert om_urdf.URDF_PATH.read_text() == om_urdf.build_urdf()


def test_box_inertia_formula():
    ixx, iyy, izz = om_urdf.box_inertia(12.0, (1.0, 2.0, 3.0))
    assert (ixx, iyy, izz) == pytest.approx((13.0, 10.0, 5.0))


def test_published_kinematics_and_masses():
    joints = {j.name: j for j in om_urdf.JOINTS}
    assert joints["joint3"].xyz == (0.030, -0.0115, 0.264)
    assert joints["joint6"].axis == (1, 0, 0)
    links = {l.name: l for l in om_urdf.LINKS}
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


def test_ik_solves_the_whole_workspace_box(three_state):
    kin = three_state.agent.controller.controllers["arm"].kinematics
    low, high = OpenManipulatorP.ee_workspace
    q0 = OpenManipulatorP.keyframes["rest"].qpos
    for x in np.linspace(low[0], high[0], 5):
        for y in np.linspace(low[1], high[1], 5):
            for z in np.linspace(low[2], high[2], 3):
                _, ok, _ = kin.pmodel.compute_inverse_kinematics(
                    kin.end_link_idx, sapien.Pose([x, y, z], TOOL_QUAT), initial_qpos=q0,
                    active_qmask=kin.qmask, max_iterations=200)
                assert ok, (x, y, z)


def test_rest_keyframe_and_mimic_gripper(three_state):
    env = three_state
    env.reset(seed=0)
    tcp = env.agent.tcp.pose.p[0] - env.agent.robot.pose.p[0]
    assert tcp.tolist() == pytest.approx([0.22, 0.0, 0.2], abs=2e-3)
    for _ in range(10):
        env.step(torch.tensor([0.0, 0.0, 1.0, 1.0]))  # open the gripper
    q = env.agent.robot.get_qpos()[0]
    assert q[6] == pytest.approx(0.048, abs=2e-3) and q[7] == pytest.approx(q[6].item(), abs=1e-3)
    env.step(PARK)
