"""Per-substep contact impulses on a set of cubes: the physical signal the impact sound is made from.

PhysX reports contact impulses for the last physics substep only, so :class:`ContactImpulseRecorder`
is called after every substep (ManiSkill's ``_after_simulation_step``) and fills, for each of the
C cubes and each of the S substeps of a control step:

- ``impact_impulse`` [N, C, S] (N*s): the impact part of the contact impulse. A resting or steadily
  pushed cube receives the same impulse ``F * dt`` every substep; an impact adds a spike on top.
  So the impact impulse is the rise of each (cube, partner kind) impulse magnitude over the
  previous substep, clipped at zero: a drop gives about ``m * v * (1 + e)`` in the substep of the
  impact and resting contact gives (near) zero.
- ``impact_partner`` [N, C, S] (int64): the kind of body that contributed most of that impact,
  :data:`PARTNER_NONE` (0, no impact), :data:`PARTNER_TABLE` (1, the table or the floor),
  :data:`PARTNER_ROBOT` (2), :data:`PARTNER_CUBE` (3, another cube).
- ``scrape`` [N, C, S] (W = N*m/s): sliding speed times normal force, summed over the cube's
  contacts; the speed is the relative velocity of the two bodies' centres of mass, tangential
  to the contact impulse, and the normal force is the impulse magnitude over the substep.

The same pair-wise quantities are read on both backends: on ``physx_cpu`` from one
``get_contacts()`` call per substep; on ``physx_cuda`` from one batched contact-pair impulse query
created once for all pairs of all sub-scenes.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from mani_skill.envs.scene import ManiSkillScene
from mani_skill.utils.structs import Actor, Link

from iscm_torchrl.materials import material_id

PARTNER_NONE, PARTNER_TABLE, PARTNER_ROBOT, PARTNER_CUBE = 0, 1, 2, 3
PARTNER_NAMES = ("none", "table", "robot", "cube")
_KINDS = 3  # partner kinds that carry impulses: table, robot, cube


class ContactImpulseRecorder:
    """Accumulates per-substep impact impulses, partners and scrape for ``cubes``.

    Args:
        scene: the ManiSkill scene (CPU or GPU backend).
        cubes: the C cube actors, in the order of the output's cube axis.
        surfaces: static or kinematic actors counted as :data:`PARTNER_TABLE` (table, floor).
        robot_links: the robot's links, counted as :data:`PARTNER_ROBOT`.
        substeps: physics substeps per control step, S.
        materials: the cubes' material names (rows of :mod:`iscm_torchrl.materials`).
        mic_position: microphone position (m, world frame), for ``mic_distance``.
        min_impulse, rest_fraction: a rise below ``min_impulse + rest_fraction * m * g * dt``
            (N*s; m the cube's mass) is solver jitter of a resting contact and counts as no
            impact. Measured at rest: up to 1.05e-4 N*s on the 715 g metal cube (0.15% of its
            resting impulse m*g*dt), under 4e-5 N*s on the light cubes.
    """

    def __init__(self, scene: ManiSkillScene, cubes: Sequence[Actor], surfaces: Sequence[Actor],
                 robot_links: Sequence[Link], substeps: int, materials: Sequence[str],
                 mic_position: Sequence[float], min_impulse: float = 1e-4, rest_fraction: float = 0.01):
        self.scene = scene
        self.cubes = list(cubes)
        self.robot_links = list(robot_links)
        self.num_envs = scene.num_envs
        self.device = scene.device
        self.substeps = substeps
        self.dt = scene.px.timestep
        n_cubes = len(self.cubes)
        if len(materials) != n_cubes:
            raise ValueError(f"{n_cubes} cubes but {len(materials)} materials given")
        self.material_id = torch.tensor([material_id(m) for m in materials], device=self.device)
        self.mic_position = torch.tensor(mic_position, dtype=torch.float32, device=self.device)

        self._pairs = pairs = self._make_pairs(surfaces)
        n_pairs = len(pairs)
        gpu = scene.gpu_sim_enabled
        # CPU: the per-substep data is filled by Python from get_contacts(), so it lives in numpy
        # arrays and is reduced by numpy (a few microseconds per operation, where torch takes ten
        # times that on such small arrays); GPU: torch on the sim device. _reduce() serves both.
        zeros = (lambda *shape: torch.zeros(shape, device=self.device)) if gpu else \
            (lambda *shape: np.zeros(shape, dtype=np.float32))
        self._make_pair_sums(zeros)
        self._make_pair_lookup(gpu)

        # Raw pair impulses (N*s) and relative velocities (m/s) per substep, [N, 1 + S, P, 3];
        # slot 0 holds the previous step's last substep, the contact history of the first rise.
        self._raw_impulse = zeros(self.num_envs, 1 + substeps, n_pairs, 3)
        self._raw_v_rel = zeros(self.num_envs, 1 + substeps, n_pairs, 3)
        # Per-cube jitter threshold [1, 1, C, 1] (N*s), broadcast over envs, substeps, partner kinds.
        g = float(np.linalg.norm(scene.sim_config.scene_config.gravity))
        masses = [float(np.mean([b.mass for b in c._bodies])) for c in self.cubes]
        self._min_rise = zeros(1, 1, n_cubes, 1)
        for i, m in enumerate(masses):
            self._min_rise[0, 0, i, 0] = min_impulse + rest_fraction * m * g * self.dt
        # Sub-scenes just reset: their first substep sets the contact history and is no impact
        # (cubes are placed at rest, so the first resting impulse is not a rise).
        self._fresh = zeros(self.num_envs) > 0
        self._fresh[:] = True
        shape = (self.num_envs, n_cubes, substeps)
        self.impact_impulse = torch.zeros(shape, device=self.device)
        self.impact_partner = torch.zeros(shape, dtype=torch.long, device=self.device)
        self.scrape = torch.zeros(shape, device=self.device)
        self._substep = 0

    def _make_pairs(self, surfaces: Sequence[Actor]) -> list[tuple[object, object, int, int, int]]:
        """The contact pairs (a, b, kind, b_cube, b_vel_row): a is always a cube; b is a surface, a
        robot link or a later cube. Velocity table rows: cubes 0..C-1, links C..C+L-1, a zero row
        for static surfaces."""
        n_cubes = len(self.cubes)
        zero_row = n_cubes + len(self.robot_links)
        pairs: list[tuple[object, object, int, int, int]] = []
        for i, cube in enumerate(self.cubes):
            pairs += [(cube, s, PARTNER_TABLE, -1, zero_row) for s in surfaces]
            pairs += [(cube, link, PARTNER_ROBOT, -1, n_cubes + j) for j, link in enumerate(self.robot_links)]
            pairs += [(cube, other, PARTNER_CUBE, j, j) for j, other in enumerate(self.cubes) if j > i]
        return pairs

    def _make_pair_sums(self, zeros) -> None:
        """0/1 matrices that sum pair quantities onto cubes, [P, C], and onto (cube, partner kind),
        [P, C * kinds]; a cube-cube pair acts on both of its cubes."""
        n_pairs, n_cubes = len(self._pairs), len(self.cubes)
        self._to_cube = zeros(n_pairs, n_cubes)
        self._to_cube_kind = zeros(n_pairs, n_cubes * _KINDS)
        for p, (a, _, kind, b_cube, _) in enumerate(self._pairs):
            for c in (self.cubes.index(a), b_cube):
                if c >= 0:
                    self._to_cube[p, c] = 1.0
                    self._to_cube_kind[p, c * _KINDS + kind - 1] = 1.0

    def _make_pair_lookup(self, gpu: bool) -> None:
        """How contacts are matched to pairs: on the GPU by a contact query (created at the first
        substep, after the GPU scene is initialised); on the CPU, one env, by their two body
        components (either order), each entry saying whether the cube is the first body and whether
        the partner moves."""
        pairs = self._pairs
        if gpu:
            self._gpu_query = None
            self._pair_cube = torch.tensor([self.cubes.index(p[0]) for p in pairs], device=self.device)
            self._pair_vel_row = torch.tensor([p[4] for p in pairs], device=self.device)
            return
        self._cpu_pair_index = {}
        for p, (a, b, kind, *_) in enumerate(pairs):
            ca, cb = a._bodies[0], b._bodies[0]
            moves = kind != PARTNER_TABLE
            self._cpu_pair_index[(ca, cb)] = (p, True, moves)
            self._cpu_pair_index[(cb, ca)] = (p, False, moves)

    def reset(self, env_idx: torch.Tensor) -> None:
        """Forget the contact history of the sub-scenes ``env_idx`` (their cubes were teleported)."""
        idx = env_idx if self.scene.gpu_sim_enabled else env_idx.cpu().numpy()
        self._raw_impulse[idx] = 0.0
        self._raw_v_rel[idx] = 0.0
        self._fresh[idx] = True
        # Out of place: tensors handed out with earlier steps keep their values.
        self.impact_impulse = self.impact_impulse.index_fill(0, env_idx, 0.0)
        self.impact_partner = self.impact_partner.index_fill(0, env_idx, PARTNER_NONE)
        self.scrape = self.scrape.index_fill(0, env_idx, 0.0)

    def begin_step(self) -> None:
        """Start a control step: the next substep recorded goes into slot 1."""
        self._raw_impulse[:, 0] = self._raw_impulse[:, -1]
        self._raw_impulse[:, 1:] = 0.0
        self._raw_v_rel[:, 1:] = 0.0
        self._substep = 0

    def record_substep(self) -> None:
        """Store the last substep's pair impulses and relative velocities (call after each substep)."""
        k = self._substep + 1
        if k > self.substeps:
            raise RuntimeError(f"more than {self.substeps} substeps recorded in one control step; "
                               "call begin_step() before each control step")
        if self.scene.gpu_sim_enabled:
            px = self.scene.px
            if self._gpu_query is None:
                # Query order: pair-major, sub-scene-minor, so the result reshapes to [P, N, 3].
                body_pairs = [(a._bodies[n], b._bodies[n]) for a, b, *_ in self._pairs for n in range(self.num_envs)]
                self._gpu_query = px.gpu_create_contact_pair_impulse_query(body_pairs)
            px.gpu_query_contact_pair_impulses(self._gpu_query)
            imp = self._gpu_query.cuda_impulses.torch().reshape(len(self._pairs), self.num_envs, 3)
            self._raw_impulse[:, k] = imp.transpose(0, 1)
            # Only the velocities are read here (ManiSkill fetches everything after the step).
            px.gpu_fetch_rigid_dynamic_data()
            px.gpu_fetch_articulation_link_velocity()
            vel = torch.stack([c.linear_velocity for c in self.cubes]
                              + [link.linear_velocity for link in self.robot_links]
                              + [torch.zeros(self.num_envs, 3, device=self.device)], dim=1)
            self._raw_v_rel[:, k] = vel[:, self._pair_cube] - vel[:, self._pair_vel_row]
        else:
            imp, v_rel, index = self._raw_impulse[0, k], self._raw_v_rel[0, k], self._cpu_pair_index
            for contact in self.scene.px.get_contacts():
                b0, b1 = contact.bodies
                hit = index.get((b0, b1))
                if hit is None:
                    continue
                p, cube_first, partner_moves = hit
                imp[p] += sum(point.impulse for point in contact.points)
                cube, partner = (b0, b1) if cube_first else (b1, b0)
                v_rel[p] = cube.linear_velocity - partner.linear_velocity if partner_moves else cube.linear_velocity
        self._substep = k

    def finish_step(self) -> None:
        """Reduce the step's substeps to ``impact_impulse``, ``impact_partner`` and ``scrape``.

        The results are new tensors every step, [N, C, S], so earlier steps' values are never
        overwritten.
        """
        impact, partner, scrape = _reduce(self._raw_impulse, self._raw_v_rel, self._fresh, self._to_cube,
                                          self._to_cube_kind, self._min_rise, self.dt)
        self._fresh[:] = False
        as_torch = (lambda x: x) if self.scene.gpu_sim_enabled else torch.from_numpy
        self.impact_impulse = as_torch(impact).to(self.device)
        self.impact_partner = as_torch(partner).to(device=self.device, dtype=torch.long)
        self.scrape = as_torch(scrape).to(self.device)


    def cube_positions(self) -> torch.Tensor:
        """Cube centres [N, C, 3] (m, world frame)."""
        if self.scene.gpu_sim_enabled:
            return torch.stack([c.pose.p for c in self.cubes], dim=1)
        # One env: read the entities' poses directly (ManiSkill's batched Pose costs ~15 us a cube).
        return torch.from_numpy(np.stack([c._objs[0].pose.p for c in self.cubes])[None]).to(self.device)

    def info(self, positions: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
        """The step's impulse entries of ManiSkill's ``info`` (see the module docstring);
        ``positions`` [N, C, 3] saves reading the cube poses again."""
        pos = self.cube_positions() if positions is None else positions
        return dict(
            impact_impulse=self.impact_impulse.sum(-1),
            impact_impulse_substeps=self.impact_impulse,
            impact_partner=self.impact_partner,
            scrape=self.scrape,
            material_id=self.material_id.expand(self.num_envs, -1),
            mic_distance=torch.linalg.norm(pos - self.mic_position, dim=-1),
        )


def _reduce(imp, v, fresh, to_cube, to_cube_kind, min_rise, dt: float):
    """Per-cube impact impulse, partner and scrape, each [N, C, S], from pair data [N, 1 + S, P, 3].

    Written with operators and methods that numpy arrays and torch tensors share, so one code
    serves the CPU (numpy) and the GPU (torch).
    """
    n, s1, _, _ = imp.shape
    mag = ((imp * imp).sum(-1)) ** 0.5  # [N, 1 + S, P], N*s
    # Relative speed tangential to the impulse: |v|^2 - (v . J)^2 / |J|^2 (substeps 1..S).
    v_dot_j = (v[:, 1:] * imp[:, 1:]).sum(-1)
    mag2 = (mag[:, 1:] * mag[:, 1:]).clip(min=1e-24)
    v_tan = ((v[:, 1:] * v[:, 1:]).sum(-1) - v_dot_j * v_dot_j / mag2).clip(min=0.0) ** 0.5
    scrape = (v_tan * mag[:, 1:] / dt) @ to_cube  # [N, S, C], W
    per_kind = (mag @ to_cube_kind).reshape(n, s1, -1, _KINDS)  # [N, 1 + S, C, kinds]
    rise = (per_kind[:, 1:] - per_kind[:, :-1]).clip(min=0.0)  # [N, S, C, kinds]
    rise[:, 0] *= ~fresh[:, None, None]
    rise = rise * (rise >= min_rise)
    impact = rise.sum(-1)  # [N, S, C]
    partner = (impact > 0) * (rise.argmax(-1) + 1)
    return impact.swapaxes(1, 2), partner.swapaxes(1, 2), scrape.swapaxes(1, 2)
