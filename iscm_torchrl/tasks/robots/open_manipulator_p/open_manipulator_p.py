"""The OpenManipulator-Pro agent (``open_manipulator_p``): a 6-DoF arm with a 2-finger gripper.

Control modes (actions in [-1, 1], the gripper last: -1 closed, +1 open):

- ``pd_ee_pos`` (default, as in the paper): absolute tool-centre-point targets ``[x, y, z]`` in
  :attr:`OpenManipulatorP.ee_workspace` (metres, robot base frame) with the tool tilted 60 degrees down,
  solved by inverse kinematics (pinocchio on ``physx_cpu``, batched Jacobian steps on
  ``physx_cuda``); 4-D.
- ``pd_ee_delta_pos``: tool-centre-point displacements of at most 0.05 m per step; 4-D.
- ``pd_joint_delta_pos``: joint angle changes of at most 0.1 rad per step; 7-D.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import sapien
import torch

from mani_skill.agents.base_agent import BaseAgent, Keyframe
from mani_skill.agents.controllers import (
    PDEEPosController,
    PDEEPosControllerConfig,
    PDJointPosControllerConfig,
    PDJointPosMimicControllerConfig,
)
from mani_skill.agents.registration import register_agent
from mani_skill.utils.structs import Pose

from iscm_torchrl.materials import get_material

from .urdf import URDF_PATH

# The tool axis (the gripper's x) points forward and 60 degrees down, fingers opening along y: a
# rotation of TOOL_PITCH about y, as a wxyz quaternion. A tool pointing straight down (pi/2) cannot
# reach the far half of the circle with this arm; 60 degrees reaches the whole workspace box.
TOOL_PITCH = np.pi / 3
TOOL_QUAT = (float(np.cos(TOOL_PITCH / 2)), 0.0, float(np.sin(TOOL_PITCH / 2)), 0.0)


class PDEEAbsPosController(PDEEPosController):
    """Absolute end-effector position control with a fixed tool orientation.

    ManiSkill's absolute ``PDEEPosController`` asks IK for the identity orientation as well; a
    6-DoF arm then points its tool sideways. This one asks for :data:`TOOL_QUAT` at every target.
    """

    config: "PDEEAbsPosControllerConfig"

    def compute_target_pose(self, prev_ee_pose_at_base: Pose, action: torch.Tensor) -> Pose:
        if getattr(self, "_target_quat", None) is None:
            self._target_quat = torch.tensor(self.config.target_quat, dtype=action.dtype, device=action.device)
        return Pose.create_from_pq(p=action, q=self._target_quat.expand(action.shape[0], 4))

    def set_action(self, action: torch.Tensor) -> None:
        """Solve IK for the absolute target ``action`` [N, 3] (normalised) and set joint drive targets.

        Same as ManiSkill's ``PDEEPosController.set_action`` for absolute targets, except that the
        current end-effector pose (a chain of batched quaternion products) is computed only where
        the solver uses it: the GPU's Jacobian step, not pinocchio's CPU solver.
        """
        action = self._preprocess_action(action)
        self._step = 0
        self._start_qpos = self.qpos
        self._target_pose = self.compute_target_pose(None, action)
        target_qpos = self.kinematics.compute_ik(
            pose=self._target_pose,
            q0=self.articulation.get_qpos(),
            current_pose=self.ee_pose_at_base if self.kinematics.use_gpu_ik else None,
            solver_config=self.config.delta_solver_config,
        )
        # No IK solution (CPU solver): hold the current joint positions.
        self._target_qpos = self._start_qpos if target_qpos is None else target_qpos
        self.set_drive_targets(self._target_qpos)


@dataclass
class PDEEAbsPosControllerConfig(PDEEPosControllerConfig):
    target_quat: tuple[float, float, float, float] = TOOL_QUAT
    use_delta: bool = False
    # The target pose must be kept between steps so that GPU IK steps towards it.
    use_target: bool = True
    controller_cls = PDEEAbsPosController


_robot = get_material("robot")


@register_agent()
class OpenManipulatorP(BaseAgent):
    """ROBOTIS OpenManipulator-Pro with the RH-P12-RN gripper, primitive shapes, own URDF."""

    uid = "open_manipulator_p"
    urdf_path = str(URDF_PATH)
    disable_self_collisions = True
    urdf_config = dict(
        _materials=dict(
            robot=dict(static_friction=_robot.static_friction, dynamic_friction=_robot.dynamic_friction,
                       restitution=_robot.restitution),
        ),
        link={name: dict(material="robot") for name in
              ("link5", "link6", "gripper_link", "finger_left", "finger_right")},
    )

    arm_joint_names = ["joint1", "joint2", "joint3", "joint4", "joint5", "joint6"]
    gripper_joint_names = ["finger_left_joint", "finger_right_joint"]
    ee_link_name = "tcp"

    # Tool-centre-point workspace of pd_ee_pos in the base frame (m): the circle (0.15 to 0.55 m in
    # front of the base) as far as the arm reaches with its tool at TOOL_PITCH, from 1.5 cm to
    # 20 cm above the table top; every point of it has an IK solution (tested).
    ee_workspace = ((0.12, -0.25, 0.015), (0.50, 0.25, 0.20))

    # Tool centre 0.2 m above the table, 0.22 m in front of the base, at TOOL_PITCH, gripper closed.
    keyframes = dict(
        rest=Keyframe(
            qpos=np.array([0.0, -0.7872, 0.6414, 0.0, 1.193, 0.0, 0.0, 0.0]),
            pose=sapien.Pose(),
        )
    )

    arm_stiffness = 1e3
    arm_damping = 1e2
    # N*m, stall torques of the Dynamixel-P actuators: PH54-200 (joints 1-2), PH54-100 (3-4),
    # PH42-020 (5-6).
    arm_force_limit = [44.7, 44.7, 25.3, 25.3, 5.1, 5.1]
    gripper_stiffness = 1e3
    gripper_damping = 1e2
    gripper_force_limit = 50

    @property
    def _controller_configs(self):
        arm = dict(joint_names=self.arm_joint_names, stiffness=self.arm_stiffness,
                   damping=self.arm_damping, force_limit=self.arm_force_limit)
        low, high = self.ee_workspace
        arm_pd_ee_pos = PDEEAbsPosControllerConfig(
            pos_lower=list(low), pos_upper=list(high), ee_link=self.ee_link_name,
            urdf_path=self.urdf_path, **arm)
        arm_pd_ee_delta_pos = PDEEPosControllerConfig(
            pos_lower=-0.05, pos_upper=0.05, ee_link=self.ee_link_name, urdf_path=self.urdf_path, **arm)
        arm_pd_joint_delta_pos = PDJointPosControllerConfig(lower=-0.1, upper=0.1, use_delta=True, **arm)
        gripper = PDJointPosMimicControllerConfig(
            self.gripper_joint_names, lower=0.0, upper=0.048, stiffness=self.gripper_stiffness,
            damping=self.gripper_damping, force_limit=self.gripper_force_limit,
            mimic={"finger_right_joint": {"joint": "finger_left_joint"}},
        )
        return dict(
            pd_ee_pos=dict(arm=arm_pd_ee_pos, gripper=gripper),
            pd_ee_delta_pos=dict(arm=arm_pd_ee_delta_pos, gripper=gripper),
            pd_joint_delta_pos=dict(arm=arm_pd_joint_delta_pos, gripper=gripper),
        )

    def _after_init(self):
        self.tcp = self.robot.links_map[self.ee_link_name]

    def ee_pos_action(self, p_world: torch.Tensor, gripper: float = -1.0) -> torch.Tensor:
        """The ``pd_ee_pos`` action [N, 4] in [-1, 1] that moves the tool centre to ``p_world`` [N, 3] (m).

        Targets outside :attr:`ee_workspace` are clipped to it; ``gripper`` -1 closes, +1 opens.
        """
        low, high = (torch.tensor(v, device=self.device) for v in self.ee_workspace)
        p_base = torch.as_tensor(p_world, device=self.device, dtype=torch.float32) - self.robot.pose.p
        a = ((p_base - low) / (high - low) * 2 - 1).clamp(-1, 1)
        return torch.cat([a, torch.full_like(a[..., :1], gripper)], dim=-1)
