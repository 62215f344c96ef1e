"""Stateless position-only inverse kinematics for the OpenManipulator-Pro, as the paper's env does it.

The reference env (xf-zhao/ManipulateSound, ``action_to_targets``) solves every action with ikpy for the
tool's position only, from the same start every step, and takes the best fit whether or not the target
is reachable: an action means one arm configuration wherever the arm was. :class:`PositionIK` does the
same with damped least squares (pytorch_kinematics' chain and Jacobian, as ManiSkill's own GPU IK),
started from the same ``q_start`` at every call (the reference's all joints zero, or the ``rest``
keyframe), keeping the iterate nearest the target; with ``orientation_gain`` > 0 the joints the
position leaves free also pull the tool towards straight down (0: the position alone, as ikpy).

Solving at every control step would cost tens of milliseconds on a CPU, so the solution is tabulated
once on a grid over the workspace box and interpolated trilinearly (:meth:`PositionIK.__call__`, torch's
``grid_sample``): the same
few tensor operations on physx_cpu and physx_cuda, batched over envs; the table is solved once a
machine (:func:`position_ik` keeps it on disk). The solution is smooth in the
target inside the box (no branch switch from a fixed start; tested), so the interpolated joints put the
tool within millimetres of the solved ones.
"""

from __future__ import annotations

import hashlib
import os
from functools import lru_cache
from pathlib import Path

import pytorch_kinematics as pk
import torch

DAMPING = 0.05  # m, damped least squares' lambda: steps shrink where the Jacobian loses rank
MAX_STEP = 0.2  # rad, the largest joint change of one iteration
ORIENTATION_GAIN = 0.5  # rad per rad of tool-axis error, the null-space step towards a downward tool
REFINE = 15  # last iterations on the position alone: the damped null space is not exact near full reach
ITERATIONS = 50


def solve_position_ik(chain: pk.SerialChain, targets: torch.Tensor, q_start: torch.Tensor,
                      lower: torch.Tensor, upper: torch.Tensor, iterations: int = ITERATIONS,
                      orientation_gain: float = ORIENTATION_GAIN) -> torch.Tensor:
    """Joint angles [B, J] (rad) that put the chain's end at ``targets`` [B, 3] (m, chain root frame).

    Damped least squares on the position rows of the Jacobian, every target from ``q_start`` [J],
    joints clipped to [``lower``, ``upper``] [J]; returns each target's best iterate (the nearest fit
    when the target is out of reach). The arm's spare freedom (6 joints, 3 coordinates) turns the
    tool axis (the end link's x) towards straight down, in the position task's null space, so that it
    never costs position: the wrist stays above the tool wherever the tool can point down, and the tool
    tilts only as far as reaching takes. The last :data:`REFINE` iterations solve the position alone.
    """
    q = q_start.expand(targets.shape[0], -1).clone()
    best_q, best_err = q.clone(), torch.full(targets.shape[:1], float("inf"), dtype=targets.dtype)
    eye3, eyej = torch.eye(3, dtype=targets.dtype), torch.eye(q.shape[-1], dtype=targets.dtype)
    down = torch.tensor([0.0, 0.0, -1.0], dtype=targets.dtype).expand_as(targets)
    for i in range(iterations + 1):
        jac, pose = chain.jacobian(q, ret_eef_pose=True)
        jp, jo = jac[:, :3], jac[:, 3:]  # [B, 3, J]: linear and angular rows
        e = targets - pose[:, :3, 3]  # [B, 3]
        err = torch.linalg.norm(e, dim=-1)
        better = err < best_err
        best_q[better], best_err[better] = q[better], err[better]
        # Position: dq = Jp^T (Jp Jp^T + lambda^2 I)^-1 e.
        jp_pinv = jp.transpose(1, 2) @ torch.linalg.inv(jp @ jp.transpose(1, 2) + DAMPING**2 * eye3)  # [B, J, 3]
        dq = (jp_pinv @ e.unsqueeze(-1)).squeeze(-1)
        # Tool axis: the rotation a x d turns the axis a onto d; its gradient step, projected onto
        # the position task's null space.
        turn = torch.linalg.cross(pose[:, :3, 0], down)
        gain = orientation_gain if i < iterations - REFINE else 0.0
        dq_o = (jo.transpose(1, 2) @ turn.unsqueeze(-1)).squeeze(-1) * gain
        dq = dq + ((eyej - jp_pinv @ jp) @ dq_o.unsqueeze(-1)).squeeze(-1)
        dq = dq * (MAX_STEP / dq.abs().amax(-1, keepdim=True).clamp_min(MAX_STEP))
        q = torch.minimum(torch.maximum(q + dq, lower), upper)
    return best_q


class PositionIK:
    """Tabulated stateless position IK over an axis-aligned box: ``ik(p)`` [N, 3] (m) -> joints [N, J].

    Args:
        urdf: the robot's URDF text; ``end_link``: the link whose origin is placed (the tool centre).
        q_start: [J] joint angles (rad) every solve starts from.
        lower, upper: [J] joint limits (rad).
        box_low, box_high: the box's corners (m, base frame); targets outside it are clipped to it.
        spacing: m, the grid's largest spacing along each axis.
        orientation_gain: the null-space pull of the tool axis towards straight down
            (:func:`solve_position_ik`; 0: position alone).
    """

    def __init__(self, urdf: str, end_link: str, q_start, lower, upper, box_low, box_high, spacing: float = 0.02,
                 table: torch.Tensor | None = None, orientation_gain: float = ORIENTATION_GAIN):
        self.chain = pk.build_serial_chain_from_urdf(urdf.encode(), end_link)
        self.box_low = torch.tensor(box_low, dtype=torch.float64)
        self.box_high = torch.tensor(box_high, dtype=torch.float64)
        size = self.box_high - self.box_low
        self.shape = tuple(int(n) for n in torch.ceil(size / spacing).long() + 1)  # nodes along x, y, z
        axes = [torch.linspace(float(lo), float(hi), n, dtype=torch.float64)
                for lo, hi, n in zip(self.box_low, self.box_high, self.shape)]
        nodes = torch.stack(torch.meshgrid(*axes, indexing="ij"), dim=-1).reshape(-1, 3)
        self.chain = self.chain.to(dtype=torch.float64)
        t = lambda v: torch.as_tensor(v, dtype=torch.float64)  # noqa: E731
        self.q_start, self.lower, self.upper = t(q_start), t(lower), t(upper)
        self.orientation_gain = orientation_gain
        if table is None:
            table = self.solve(nodes).reshape(*self.shape, -1)
        self.table = table  # [X, Y, Z, J], rad, float64 on the CPU
        self._device_tables: dict[torch.device, tuple[torch.Tensor, torch.Tensor, torch.Tensor]] = {}

    def solve(self, targets: torch.Tensor) -> torch.Tensor:
        """The untabulated solve: joints [B, J] (float64, CPU) for ``targets`` [B, 3] (m)."""
        return solve_position_ik(self.chain, targets.to(torch.float64).cpu(), self.q_start, self.lower, self.upper,
                                 orientation_gain=self.orientation_gain)

    def tool_position(self, q: torch.Tensor) -> torch.Tensor:
        """Forward kinematics: the end link's position [B, 3] (m, base frame) at joints ``q`` [B, J]."""
        return self.chain.forward_kinematics(q.to(torch.float64).cpu()).get_matrix()[:, :3, 3]

    def __call__(self, p: torch.Tensor) -> torch.Tensor:
        """Joints [N, J] (``p``'s dtype and device) for tool-centre targets ``p`` [N, 3] (m, base frame)."""
        if p.device not in self._device_tables:
            # grid_sample's layout: channels J, then depth z, height y, width x; its grid's last axis is (x, y, z).
            self._device_tables[p.device] = (self.table.permute(3, 2, 1, 0).unsqueeze(0).to(p.device, torch.float32),
                                             self.box_low.to(p.device, torch.float32),
                                             self.box_high.to(p.device, torch.float32))
        table, low, high = self._device_tables[p.device]
        grid = ((p.float() - low) / (high - low) * 2 - 1).clamp(-1, 1)  # [N, 3], the box as [-1, 1]
        q = torch.nn.functional.grid_sample(table, grid.view(1, -1, 1, 1, 3), mode="bilinear",  # trilinear in 3-D
                                            padding_mode="border", align_corners=True)  # [1, J, N, 1, 1]
        return q.view(table.shape[1], -1).T.to(p.dtype)


@lru_cache(maxsize=4)
def position_ik(urdf_path: str, end_link: str, q_start: tuple, lower: tuple, upper: tuple,
                box_low: tuple, box_high: tuple, orientation_gain: float = ORIENTATION_GAIN) -> PositionIK:
    """One :class:`PositionIK` a process for each robot and box. The table takes seconds to solve, so it
    is also kept on disk (``$XDG_CACHE_HOME/iscm_torchrl``, else ``~/.cache/iscm_torchrl``) under a hash
    of everything it depends on, this module's source included: a later process loads the same numbers."""
    urdf = Path(urdf_path).read_text()
    key = hashlib.sha256(repr((urdf, end_link, q_start, lower, upper, box_low, box_high, orientation_gain,
                               Path(__file__).read_text())).encode()).hexdigest()[:20]
    cache = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "iscm_torchrl" / f"position_ik_{key}.pt"
    table = torch.load(cache) if cache.exists() else None
    ik = PositionIK(urdf, end_link, q_start, lower, upper, box_low, box_high, table=table,
                    orientation_gain=orientation_gain)
    if table is None:
        try:  # atomically: parallel processes may write the same file
            cache.parent.mkdir(parents=True, exist_ok=True)
            tmp = cache.with_suffix(f".{os.getpid()}.tmp")
            torch.save(ik.table, tmp)
            os.replace(tmp, cache)
        except OSError:  # a read-only home: solve again next time
            pass
    return ik
