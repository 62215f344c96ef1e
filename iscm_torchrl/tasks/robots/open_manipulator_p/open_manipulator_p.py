"""The OpenManipulator-Pro agent (``open_manipulator_p``): a 6-DoF arm with a 2-finger gripper.

Control modes (actions in [-1, 1], the gripper last: with ``gripper="reference"`` -1 is the most open
and +1 a 5 cm narrower span that never closes, as the reference env's 20-55 degrees; with
``gripper="closed_open"`` -1 closed, +1 open):

- ``pd_ee_pos`` (default, as in the paper): absolute tool-centre-point targets ``[x, y, z]`` in
  :attr:`OpenManipulatorP.ee_workspace` (metres, robot base frame), solved for position only from the
  same start every step (:mod:`.position_ik`, as the paper's env): one action, one place; 4-D.
- ``pd_ee_delta_pos``: tool-centre-point displacements of at most 0.05 m per step; 4-D.
- ``pd_joint_delta_pos``: joint angle changes of at most 0.1 rad per step; 7-D.

Every joint turns at most at its actuator's no-load speed (3.4-3.5 rad/s, :mod:`.urdf`), or, with
``arm_speed="urdf"``, at the vendor URDF's 6.5 rad/s. :func:`configured_agent` gives the agent class
of one choice of these settings (the IK's start and tilt term, the box's floor, the arm's speed, the
gripper's map); the registered ``open_manipulator_p`` is the reference's choice.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np
import sapien
import torch
from gymnasium import spaces
from mani_skill.agents.base_agent import BaseAgent, Keyframe
from mani_skill.agents.controllers import (
    PDEEPosControllerConfig,
    PDJointPosController,
    PDJointPosControllerConfig,
    PDJointPosMimicController,
    PDJointPosMimicControllerConfig,
)
from mani_skill.agents.registration import register_agent

from iscm_torchrl.materials import get_material
from iscm_torchrl.scene import SceneSettings

from .position_ik import ORIENTATION_GAIN, position_ik
from .urdf import JOINTS, URDF_PATH

URDF_VELOCITY = 6.5  # rad/s, every arm joint's velocity limit in ROBOTIS's URDF
EE_TOP = 0.15  # m, the box's ceiling (the reference's ACTION_RANGE_VEC height)
# m, each finger's opening at gripper action -1 and +1 (reference map): most open, and 25 mm closer
# each, the 5 cm narrower span of the reference's 20-55 degrees (outer span ~0.157 -> ~0.107 m).
REFERENCE_FINGER_OPENING = (0.048, 0.023)


class PDEEPosIKController(PDJointPosController):
    """Absolute tool-centre position control through stateless position-only IK, as the paper's env.

    An action [N, 3] in [-1, 1] maps linearly onto :attr:`PDEEPosIKControllerConfig.pos_lower` ..
    ``pos_upper`` (m, base frame); :mod:`.position_ik` turns the target into joint angles that do not
    depend on where the arm is (the tool's orientation left free). The joints then move there together,
    along the straight joint path, as fast as the joint with the farthest to go relative to its
    actuator's speed allows (:attr:`PDEEPosIKControllerConfig.joint_velocity`): at every physics substep
    the path's next point is the drives' position target and its rate their velocity target, so that
    the joints track the path instead of lagging it; PhysX holds each joint to the same speed
    (:meth:`OpenManipulatorP._after_loading_articulation`).

    State (:meth:`get_state`): the goal and the path's current point, [N, J] rad each.
    """

    config: PDEEPosIKControllerConfig
    _goal_qpos = None  # [N, J], rad: the IK solution of the action's target
    _command_qpos = None  # [N, J], rad: the point on the way there that the drives follow now

    def _initialize_action_space(self):
        self.single_action_space = spaces.Box(np.array(self.config.pos_lower, dtype=np.float32),
                                              np.array(self.config.pos_upper, dtype=np.float32), dtype=np.float32)

    def _initialize_joints(self):
        super()._initialize_joints()
        limits = self.articulation.get_qlimits()[0, self.active_joint_indices].cpu().numpy()
        self.ik = position_ik(self.config.urdf_path, self.config.ee_link, tuple(self.config.q_start),
                              tuple(limits[:, 0]), tuple(limits[:, 1]),
                              tuple(self.config.pos_lower), tuple(self.config.pos_upper),
                              orientation_gain=self.config.orientation_gain)
        self._dt = 1.0 / (self._sim_steps * self._control_freq)  # s, one physics substep
        self._max_dq = torch.tensor(self.config.joint_velocity, device=self.device) * self._dt  # [J], rad

    def reset(self):
        super().reset()
        if self._goal_qpos is None:
            self._goal_qpos, self._command_qpos = self.qpos.clone(), self.qpos.clone()
        else:
            mask = self.scene._reset_mask
            self._goal_qpos[mask], self._command_qpos[mask] = self.qpos[mask], self.qpos[mask]

    def set_action(self, action: torch.Tensor) -> None:
        """Send the tool centre to the target ``action`` [N, 3] (normalised)."""
        self._goal_qpos = self.ik(self._preprocess_action(action))

    def before_simulation_step(self):
        q0 = self._command_qpos
        dq = self._goal_qpos - q0
        scale = (self._max_dq / dq.abs().clamp_min(1e-9)).amin(-1, keepdim=True).clamp(max=1.0)
        self._command_qpos = q0 + dq * scale
        self.set_drive_targets(self._command_qpos)
        self.articulation.set_joint_drive_velocity_targets(dq * scale / self._dt, self.joints,
                                                           self.active_joint_indices)

    def get_state(self) -> dict:
        return {"goal_qpos": self._goal_qpos, "command_qpos": self._command_qpos}

    def set_state(self, state: dict):
        self._goal_qpos, self._command_qpos = state["goal_qpos"].clone(), state["command_qpos"].clone()


@dataclass
class PDEEPosIKControllerConfig(PDJointPosControllerConfig):
    """``pos_lower``, ``pos_upper``: the tool-centre box (m, base frame); ``q_start``: the joint angles
    (rad) every IK solve starts from; ``orientation_gain``: the solve's pull of the tool towards
    straight down (0: position alone); ``urdf_path`` and ``ee_link``: the chain; ``joint_velocity``: rad/s."""

    pos_lower: tuple[float, float, float] = (0.0, 0.0, 0.0)
    pos_upper: tuple[float, float, float] = (0.0, 0.0, 0.0)
    q_start: tuple[float, ...] = ()
    orientation_gain: float = 0.0
    urdf_path: str = ""
    ee_link: str = ""
    joint_velocity: tuple[float, ...] = ()  # rad/s, each joint's top speed
    controller_cls = PDEEPosIKController


class ReversedMimicController(PDJointPosMimicController):
    """The mimic gripper with its action reversed: -1 drives to ``upper``, +1 to ``lower``, so that a
    map from most open (-1) to narrower (+1) keeps ManiSkill's ``lower`` < ``upper``."""

    def set_action(self, action: torch.Tensor) -> None:
        super().set_action(-action)


@dataclass
class ReversedMimicControllerConfig(PDJointPosMimicControllerConfig):
    controller_cls = ReversedMimicController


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

    # The settings of configured_agent, at their defaults.
    ik = SceneSettings.ik
    arm_speed = SceneSettings.arm_speed
    gripper = SceneSettings.gripper
    # Tool-centre workspace of pd_ee_pos in the base frame (m): the reference's 0.7 m square centred
    # on the circle (0 to 0.7 m in front of the base, +-0.35 m across; ManipulateSound's
    # ACTION_RANGE_VEC), all of it within the arm's reach (tested), from the floor (the reference's
    # 5 cm by default) to the reference's 15 cm.
    ee_workspace = ((0.0, -0.35, SceneSettings.ee_floor), (0.70, 0.35, EE_TOP))

    # Tool centre 0.2 m above the table, 0.22 m in front of the base, tool 60 degrees down, gripper
    # closed: every episode starts here, and with ik="tool_down" every pd_ee_pos IK solve.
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
        q_start = tuple(self.keyframes["rest"].qpos[:6]) if self.ik == "tool_down" else (0.0,) * 6
        arm_pd_ee_pos = PDEEPosIKControllerConfig(
            lower=None, upper=None, pos_lower=low, pos_upper=high, q_start=q_start,
            orientation_gain=ORIENTATION_GAIN if self.ik == "tool_down" else 0.0,
            joint_velocity=tuple(self.joint_velocity[name] for name in self.arm_joint_names),
            ee_link=self.ee_link_name, urdf_path=self.urdf_path, **arm)
        arm_pd_ee_delta_pos = PDEEPosControllerConfig(
            pos_lower=-0.05, pos_upper=0.05, ee_link=self.ee_link_name, urdf_path=self.urdf_path, **arm)
        arm_pd_joint_delta_pos = PDJointPosControllerConfig(lower=-0.1, upper=0.1, use_delta=True, **arm)
        reference = self.gripper == "reference"
        gripper_cfg = ReversedMimicControllerConfig if reference else PDJointPosMimicControllerConfig
        gripper = gripper_cfg(
            self.gripper_joint_names, lower=REFERENCE_FINGER_OPENING[1] if reference else 0.0,
            upper=REFERENCE_FINGER_OPENING[0] if reference else 0.048, stiffness=self.gripper_stiffness,
            damping=self.gripper_damping, force_limit=self.gripper_force_limit,
            mimic={"finger_right_joint": {"joint": "finger_left_joint"}},
        )
        return dict(
            pd_ee_pos=dict(arm=arm_pd_ee_pos, gripper=gripper),
            pd_ee_delta_pos=dict(arm=arm_pd_ee_delta_pos, gripper=gripper),
            pd_joint_delta_pos=dict(arm=arm_pd_joint_delta_pos, gripper=gripper),
        )

    # rad/s (m/s for the fingers), the actuators' top speeds (urdf.JOINTS).
    joint_velocity = {j.name: j.velocity for j in JOINTS if j.type != "fixed"}

    def _after_loading_articulation(self):
        # PhysX holds every joint to its actuator's speed: without it a PD drive at its force limit
        # swings the light arm at up to 50 rad/s (every control mode, not only pd_ee_pos's paths).
        for joint in self.robot.get_active_joints():
            for obj in joint._objs:
                obj.set_max_velocity(self.joint_velocity[joint.name])

    def _after_init(self):
        self.tcp = self.robot.links_map[self.ee_link_name]

    @property
    def gripper_closed_action(self) -> float:
        """The gripper action that closes the fingers furthest (+1 on the reference's map, -1 on ours)."""
        return 1.0 if self.gripper == "reference" else -1.0

    def ee_pos_action(self, p_world: torch.Tensor, gripper: float | None = None) -> torch.Tensor:
        """The ``pd_ee_pos`` action [N, 4] in [-1, 1] that moves the tool centre to ``p_world`` [N, 3] (m).

        Targets outside :attr:`ee_workspace` are clipped to it; ``gripper`` is the gripper's action
        (default: :attr:`gripper_closed_action`).
        """
        gripper = self.gripper_closed_action if gripper is None else gripper
        low, high = (torch.tensor(v, device=self.device) for v in self.ee_workspace)
        p_base = torch.as_tensor(p_world, device=self.device, dtype=torch.float32) - self.robot.pose.p
        a = ((p_base - low) / (high - low) * 2 - 1).clamp(-1, 1)
        return torch.cat([a, torch.full_like(a[..., :1], gripper)], dim=-1)


@cache
def configured_agent(ik: str = SceneSettings.ik, ee_floor: float = SceneSettings.ee_floor,
                     arm_speed: str = SceneSettings.arm_speed,
                     gripper: str = SceneSettings.gripper) -> type[OpenManipulatorP]:
    """The :class:`OpenManipulatorP` class of one choice of settings (one class a choice, so that
    ManiSkill builds it as any agent class; ``robot_uids=configured_agent(...)``).

    Args (the values :data:`iscm_torchrl.scene.ALLOWED` and ``RANGES`` allow; ValueError otherwise):
        ik: ``reference``, the solve from all joints zero for the position alone
            (ikpy's in the reference env); ``tool_down``, from the ``rest`` keyframe with the tool pulled
            towards straight down in the position's null space.
        ee_floor: m, the lowest tool-centre target above the table (the reference's 0.05).
        arm_speed: ``real``, each actuator's no-load speed (3.4-3.5 rad/s); ``urdf``,
            the vendor URDF's 6.5 rad/s for every arm joint.
        gripper: ``reference``, -1 the most open and +1 5 cm narrower (the
            reference's 20-55 degrees); ``closed_open``, -1 closed and +1 open.
    """
    SceneSettings(ik=ik, ee_floor=ee_floor, arm_speed=arm_speed, gripper=gripper)  # raises for a bad value
    base = OpenManipulatorP
    velocity = dict(base.joint_velocity)
    if arm_speed == "urdf":
        velocity.update({name: URDF_VELOCITY for name in base.arm_joint_names})
    low, high = base.ee_workspace
    attrs = dict(ik=ik, arm_speed=arm_speed, gripper=gripper, joint_velocity=velocity,
                 ee_workspace=((low[0], low[1], float(ee_floor)), high))
    return type(f"OpenManipulatorP_{ik}_{ee_floor:g}_{arm_speed}_{gripper}", (base,), attrs)
