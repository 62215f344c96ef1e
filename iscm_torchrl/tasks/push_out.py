"""PushOut tasks: push every cube out of a red circle on a table with an OpenManipulator-Pro.

**Task description.** A table top at z = 0 carries a red ring of radius 0.2 m (visual only,
no collision) centred at the world origin, 0.35 m in front of the robot base. Cubes of edge
``cube_size`` (default :data:`CUBE_SIZE`) made of wood, metal or ceramic (friction and restitution
from :mod:`iscm_torchrl.materials`; the reference env's masses, 0.1, 2 and 1 kg, whatever the size, or
real densities times the volume with ``cube_masses="real"``) start inside it. One 84x84 RGB camera
stands where the reference env's does, beyond the circle 0.79 m above the table, looking back at the
circle's centre 66 degrees down; a microphone sits beside it (:attr:`PushOutEnv.mic_position`).

**Randomisations.** ``cube_layout="reference"`` (the reference env's): one cube at a uniform angle
and a radius uniform in [0, 0.1] m around the centre; three cubes at fixed spots, wood (+0.1, -0.1),
ceramic (+0.1, +0.1), metal (-0.1, 0) m (base frame (0.45, -0.10), (0.45, 0.10), (0.25, 0)); no yaw.
``cube_layout="jittered"`` (ours before 2026-12-25): one cube uniform over the disc of radius 0.1 m;
three at (+0.1, +0.1), (-0.1, +0.1) and (0, -0.1) m (wood, metal, ceramic: the reference's turned 90
degrees), each jittered +-1 cm; yaw uniform in [0, pi/2). The robot starts at its ``rest`` keyframe.

**Success.** Every cube's centre is outside the circle in xy (a cube that fell off the table
counts). Sparse reward -1/50 per step plus 1 at success; terminated at success, truncated at 50
steps.

**Contact impulses.** Every step's ``info`` holds ``impact_impulse`` [N, C] (N*s, summed over the
step's substeps) and, per substep, ``impact_impulse_substeps``, ``impact_partner`` and ``scrape``
[N, C, S] (see :mod:`iscm_torchrl.tasks.contact_impulses`), with ``material_id`` and
``mic_distance`` [N, C], and ``cube_displacement`` [N, C] (m, each cube's xy distance from where
the episode placed it: how far exploration moved it), and ``tcp_height`` [N] (m, the tool centre
point above the table top: where the arm explores).

**Settings** (keyword arguments of ``gym.make``, each defaulting to the reference's fact or, where the
reference leaves it open, to the calibration's choice, docs/results_notes.md): ``cube_size``,
``cube_masses``, ``cube_layout``, and the robot's ``ik``, ``ee_floor``, ``arm_speed`` and ``gripper``
(:func:`~iscm_torchrl.tasks.robots.open_manipulator_p.configured_agent`).

Registered tasks: ``PushOutThree-v1`` (wood, metal, ceramic), ``PushOutWood-v1``,
``PushOutMetal-v1``, ``PushOutCeramic-v1``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import sapien
import torch
from mani_skill.envs.sapien_env import BaseEnv
from mani_skill.sensors.camera import CameraConfig
from mani_skill.utils import sapien_utils
from mani_skill.utils.registration import register_env
from mani_skill.utils.structs import Actor, Pose
from mani_skill.utils.structs.types import SceneConfig, SimConfig

from iscm_torchrl.materials import get_material
from iscm_torchrl.scene import SceneSettings, scene_keys

from .contact_impulses import ContactImpulseRecorder
from .robots.open_manipulator_p import OpenManipulatorP, configured_agent

CUBE_SIZE = SceneSettings.cube_size  # m, the default edge length of every cube
CIRCLE_RADIUS = 0.2  # m
ROBOT_BASE_X = -0.35  # m, robot base in front of (behind) the circle centre at the origin
# The camera stands where the reference env's does (ManipulateSound, manipulation.py): beyond the
# circle, 0.70 m in front of the robot base and 0.79 m above the table, looking back at the circle's
# centre, 66 degrees below the horizontal.
CAMERA_EYE = (0.35, 0.0, 0.79)  # m, world frame
TABLE_HALF_SIZE = (0.55, 0.6)  # m, table top from x = -0.6 to 0.5 and y = -0.6 to 0.6
TABLE_CENTRE_X = -0.05
TABLE_HEIGHT = 0.75  # m, the floor is this far below the table top
MAX_EPISODE_STEPS = 50
# m, world frame: the reference env's three-cube spots by material (ManipulateSound manipulation.py)
REFERENCE_THREE_XY = {"wood": (0.10, -0.10), "ceramic": (0.10, 0.10), "metal": (-0.10, 0.0)}
# Restitution acts only above this approach speed (PhysX's default, 2 m/s, would silence every
# tabletop impact: a 2 cm drop lands at 0.63 m/s).
BOUNCE_THRESHOLD = 0.2  # m/s


def check_action(action: Any) -> None:
    """Raise ValueError if ``action`` holds NaN or infinite values (PhysX would turn them into NaN poses).

    Accepts ManiSkill's action forms: an array, or a dict with ``"action"`` (and ``"control_mode"``).
    On the GPU this reads one flag back from the device.
    """
    if isinstance(action, dict):
        action = action.get("action")
    if action is not None and not torch.isfinite(torch.as_tensor(action)).all():
        raise ValueError("action holds NaN or infinite values; actions must be finite numbers in [-1, 1]")


class PushOutEnv(BaseEnv):
    """Base of the PushOut tasks; subclasses set :attr:`cube_material_names` (and register)."""

    # The robot is the OpenManipulator-Pro of this task's settings (configured_agent), a class of its own.
    SUPPORTED_REWARD_MODES = ("sparse", "none")
    agent: OpenManipulatorP

    cube_material_names: tuple[str, ...] = ()
    # The jittered layout's three spots (m), in cube order; a single cube is placed at random instead.
    jittered_three_xy = ((0.1, 0.1), (-0.1, 0.1), (0.0, -0.1))
    jitter = 0.01  # m, the jittered layout's
    single_cube_radius = 0.1  # m
    mic_position = (CAMERA_EYE[0], 0.05, CAMERA_EYE[2])  # m, beside the camera

    def __init__(self, *args, robot_uids=None, obs_mode: str = "rgb", reward_mode: str = "sparse", **kwargs):
        """Keyword arguments named as :class:`~iscm_torchrl.scene.SceneSettings`' fields set the scene
        (``cube_size``, ``cube_masses``, ``cube_layout``, and the robot's ``ik``, ``ee_floor``,
        ``arm_speed``, ``gripper``: :func:`~iscm_torchrl.tasks.robots.open_manipulator_p.configured_agent`,
        used when ``robot_uids`` is left out); the rest go to ManiSkill's ``BaseEnv``."""
        if not self.cube_material_names:
            raise TypeError(f"{type(self).__name__} sets no cube_material_names; use a registered PushOut task")
        self.scene_settings = SceneSettings(**{k: kwargs.pop(k) for k in scene_keys() if k in kwargs})
        s = self.scene_settings
        if robot_uids is None:
            robot_uids = configured_agent(ik=s.ik, ee_floor=float(s.ee_floor), arm_speed=s.arm_speed,
                                          gripper=s.gripper)
        self.cube_size, self.cube_masses, self.cube_layout = float(s.cube_size), s.cube_masses, s.cube_layout
        self.cube_materials: list[str] = list(self.cube_material_names)
        self.cubes: list[Actor] = []
        self._cube_start_xy: torch.Tensor | None = None  # [N, C, 2], m, set at each episode's start
        super().__init__(*args, robot_uids=robot_uids, obs_mode=obs_mode, reward_mode=reward_mode, **kwargs)

    @property
    def _default_sim_config(self) -> SimConfig:
        return SimConfig(sim_freq=100, control_freq=20, scene_config=SceneConfig(bounce_threshold=BOUNCE_THRESHOLD))

    @property
    def _default_sensor_configs(self):
        # From beyond the circle back at its centre: the robot base is at the top of the image.
        pose = sapien_utils.look_at(eye=list(CAMERA_EYE), target=[0.0, 0.0, 0.0])
        return [CameraConfig("base_camera", pose=pose, width=84, height=84, fov=0.9, near=0.01, far=3.0)]

    @property
    def _default_human_render_camera_configs(self):
        pose = sapien_utils.look_at([0.55, 0.55, 0.55], [-0.05, 0.0, 0.05])
        return CameraConfig("render_camera", pose=pose, width=512, height=512, fov=1.0, near=0.01, far=5.0)

    def _load_agent(self, options: dict):
        super()._load_agent(options, sapien.Pose(p=[ROBOT_BASE_X, 0.0, 0.0]))

    def _load_scene(self, options: dict):
        table = get_material("table")
        table_mat = sapien.physx.PhysxMaterial(table.static_friction, table.dynamic_friction, table.restitution)
        hx, hy = TABLE_HALF_SIZE
        self.table = self._build_box("table", (hx, hy, 0.02), table.color, table_mat, "static",
                                     (TABLE_CENTRE_X, 0.0, -0.02))
        self.floor = self._build_box("floor", (3.0, 3.0, 0.05), (0.35, 0.35, 0.38, 1.0), table_mat, "static",
                                     (0.0, 0.0, -TABLE_HEIGHT - 0.05))
        # A red ring: a red disc under a table-coloured one, both visual only.
        builder = self.scene.create_actor_builder()
        up = sapien.Pose(q=[np.cos(np.pi / 4), 0.0, np.sin(np.pi / 4), 0.0])  # cylinder axis x -> z
        builder.add_cylinder_visual(pose=sapien.Pose(p=[0, 0, 5e-4]) * up, radius=CIRCLE_RADIUS, half_length=5e-4,
                                    material=sapien.render.RenderMaterial(base_color=[0.9, 0.05, 0.05, 1.0]))
        builder.add_cylinder_visual(pose=sapien.Pose(p=[0, 0, 1.5e-3]) * up, radius=CIRCLE_RADIUS - 0.012,
                                    half_length=5e-4, material=sapien.render.RenderMaterial(base_color=table.color))
        builder.initial_pose = sapien.Pose()
        self.circle = builder.build_kinematic(name="circle")

        self.cubes = []
        for i, name in enumerate(self.cube_materials):
            m = get_material(name)
            phys = sapien.physx.PhysxMaterial(m.static_friction, m.dynamic_friction, m.restitution)
            density = m.density if self.cube_masses == "real" else m.reference_mass / self.cube_size**3
            self.cubes.append(self._build_box(f"cube_{i}_{name}", (self.cube_size / 2,) * 3, m.color, phys,
                                              "dynamic", (0.0, 0.3 * i, self.cube_size / 2), density=density))
        self.impulses = ContactImpulseRecorder(
            self.scene, self.cubes, surfaces=[self.table, self.floor], robot_links=self.agent.robot.links,
            substeps=self._sim_steps_per_control, materials=self.cube_materials, mic_position=self.mic_position)

    def _build_box(self, name: str, half_size, color, material, body_type: str, p, density: float = 1000.0) -> Actor:
        builder = self.scene.create_actor_builder()
        builder.add_box_collision(half_size=half_size, material=material, density=density)
        builder.add_box_visual(half_size=half_size, material=sapien.render.RenderMaterial(base_color=list(color)))
        builder.initial_pose = sapien.Pose(p=list(p))
        return {"static": builder.build_static, "dynamic": builder.build}[body_type](name=name)

    def _initialize_episode(self, env_idx: torch.Tensor, options: dict):
        with torch.device(self.device):
            b, n_cubes = len(env_idx), len(self.cubes)
            self.agent.reset(torch.as_tensor(self.agent.keyframes["rest"].qpos, dtype=torch.float32))
            # Each sub-scene's own episode RNG: a partial reset draws new layouts for exactly the
            # reset sub-scenes, and a seed fixes every episode that follows it.
            rng = self._batched_episode_rng[env_idx.cpu().numpy()]
            u = torch.from_numpy(rng.uniform(size=(n_cubes, 3))).float().reshape(b, n_cubes, 3).to(self.device)
            xy, yaw = self._cube_layout_xy_yaw(u)
            for i, cube in enumerate(self.cubes):
                half = yaw[:, i] / 2
                q = torch.stack([torch.cos(half), torch.zeros(b), torch.zeros(b), torch.sin(half)], -1)
                p = torch.cat([xy[:, i], torch.full((b, 1), self.cube_size / 2)], dim=-1)
                cube.set_pose(Pose.create_from_pq(p=p, q=q))
                cube.set_linear_velocity(torch.zeros(b, 3))
                cube.set_angular_velocity(torch.zeros(b, 3))
            if self._cube_start_xy is None:
                self._cube_start_xy = torch.zeros(self.num_envs, n_cubes, 2)
            self._cube_start_xy[env_idx] = xy
            self.impulses.reset(env_idx)

    def _cube_layout_xy_yaw(self, u: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The cubes' start centres [B, C, 2] (m) and yaws [B, C] (rad) from uniform draws ``u`` [B, C, 3]."""
        reference = self.cube_layout == "reference"
        if len(self.cubes) == 1:
            # The reference draws the radius uniformly (denser near the centre); ours was uniform over the disc.
            r = self.single_cube_radius * (u[..., 0] if reference else torch.sqrt(u[..., 0]))
            phi = 2 * np.pi * u[..., 1]
            xy = torch.stack([r * torch.cos(phi), r * torch.sin(phi)], dim=-1)
        elif reference:
            xy = torch.tensor([REFERENCE_THREE_XY[m] for m in self.cube_materials]).expand_as(u[..., :2])
        else:
            ref = torch.tensor(self.jittered_three_xy[:len(self.cubes)], dtype=torch.float32)
            xy = ref + (u[..., :2] * 2 - 1) * self.jitter
        yaw = torch.zeros_like(u[..., 2]) if reference else u[..., 2] * (np.pi / 2)
        return xy, yaw

    def step(self, action):
        check_action(action)
        return super().step(action)

    def set_state_dict(self, state: dict, env_idx: torch.Tensor | None = None):
        super().set_state_dict(state, env_idx)
        # ManiSkill 3.0.1 saves the controller's state (pd_ee_pos: its target pose) in get_state_dict
        # but does not restore it; without this the round trip misses the target (up to 0.14 m).
        if "controller" in state:
            self.agent.set_controller_state(state["controller"])
        # Teleported bodies: their contact history no longer applies.
        self.impulses.reset(torch.arange(self.num_envs, device=self.device) if env_idx is None else env_idx)

    def _before_control_step(self):
        self.impulses.begin_step()

    def _after_simulation_step(self):
        self.impulses.record_substep()

    def _after_control_step(self):
        self.impulses.finish_step()

    def evaluate(self) -> dict[str, torch.Tensor]:
        pos = self.impulses.cube_positions()  # [N, C, 3]
        outside = torch.linalg.norm(pos[..., :2], dim=-1) > CIRCLE_RADIUS  # circle centre at the origin
        displacement = torch.linalg.norm(pos[..., :2] - self._cube_start_xy, dim=-1)
        return dict(success=outside.all(dim=-1), cube_displacement=displacement,
                    tcp_height=self.agent.tcp.pose.p[..., 2], **self.impulses.info(pos))

    def _get_obs_agent(self):
        # The paper's agent sees pixels only: no proprioception unless the state is asked for.
        return super()._get_obs_agent() if self.obs_mode_struct.use_state else dict()

    def _get_obs_extra(self, info: dict):
        if not self.obs_mode_struct.use_state:
            return dict()
        return dict(tcp_pose=self.agent.tcp.pose.raw_pose,
                    cube_pose=torch.cat([c.pose.raw_pose for c in self.cubes], dim=-1))

    def compute_sparse_reward(self, obs: Any, action: torch.Tensor, info: dict) -> torch.Tensor:
        return info["success"].float() - 1.0 / MAX_EPISODE_STEPS


@register_env("PushOutThree-v1", max_episode_steps=MAX_EPISODE_STEPS)
class PushOutThreeEnv(PushOutEnv):
    """Three cubes, wood, metal and ceramic (the pre-training task)."""

    cube_material_names = ("wood", "metal", "ceramic")


@register_env("PushOutWood-v1", max_episode_steps=MAX_EPISODE_STEPS)
class PushOutWoodEnv(PushOutEnv):
    """One brown wooden cube."""

    cube_material_names = ("wood",)


@register_env("PushOutMetal-v1", max_episode_steps=MAX_EPISODE_STEPS)
class PushOutMetalEnv(PushOutEnv):
    """One red metal cube."""

    cube_material_names = ("metal",)


@register_env("PushOutCeramic-v1", max_episode_steps=MAX_EPISODE_STEPS)
class PushOutCeramicEnv(PushOutEnv):
    """One blue ceramic cube (the fine-tuning task)."""

    cube_material_names = ("ceramic",)
