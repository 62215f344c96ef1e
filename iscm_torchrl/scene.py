"""The PushOut scene's settings: one dataclass, its defaults and the values each setting allows.

Every PushOut task (:mod:`iscm_torchrl.tasks.push_out`) takes these as ``gym.make`` keyword arguments;
the trainer's ``scene`` config node is this dataclass (``configs/schema.py``), shared by pre-training and
fine-tuning, so that both stages run in one scene. Each default is the reference env's fact
(xf-zhao/ManipulateSound) or, where the reference leaves a setting open, the calibration's choice
(docs/results_notes.md, "Calibrating the task"); ``configs/scene/round3.yaml`` holds the env of rounds
2-3 (before 2026-12-25), what a config that has no ``scene`` node ran on.

This module imports nothing heavy: the config checks and the schema read it before any simulator loads.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields

__all__ = ["ALLOWED", "RANGES", "SceneSettings", "scene_keys"]

# The values each string setting allows, the reference's first.
ALLOWED: dict[str, tuple[str, ...]] = {
    # reference: the reference env's masses whatever the edge (wood 0.1, ceramic 1, metal 2 kg);
    # real: each material's density times the cube's volume
    "cube_masses": ("reference", "real"),
    # reference: three cubes at the reference's fixed spots, one at a uniform radius, no yaw;
    # jittered: ours before, the three spots turned 90 degrees with +-1 cm jitter and yaw
    "cube_layout": ("reference", "jittered"),
    # reference: IK from all joints zero, position alone (ikpy's); tool_down: from the rest keyframe,
    # the tool pulled towards straight down in the position's null space
    "ik": ("reference", "tool_down"),
    # real: the Dynamixel-P actuators' no-load speeds (3.4-3.5 rad/s); urdf: the vendor URDF's 6.5 rad/s
    "arm_speed": ("real", "urdf"),
    # reference: -1 the most open, +1 5 cm narrower, never closed (20-55 degrees); closed_open: -1 closed, +1 open
    "gripper": ("reference", "closed_open"),
}
# m, the range each length setting allows (inclusive).
RANGES: dict[str, tuple[float, float]] = {
    "cube_size": (0.02, 0.12),  # every cube's edge
    "ee_floor": (0.01, 0.12),  # the lowest tool-centre target above the table
}


@dataclass(frozen=True)
class SceneSettings:
    """One PushOut scene. Lengths in metres; each string one of :data:`ALLOWED`'s values.

    Raises ValueError, naming the setting and what it allows, for a value outside them.
    """

    # The calibration's choice (docs/results_notes.md): the edge the reference's masses imply, the
    # 3 cm floor and the URDF's speeds, the row of fewest departures that met the criteria C1-C3.
    cube_size: float = 0.063
    cube_masses: str = "reference"
    cube_layout: str = "reference"
    ik: str = "reference"
    ee_floor: float = 0.03
    arm_speed: str = "urdf"
    gripper: str = "reference"

    def __post_init__(self):
        for name, allowed in ALLOWED.items():
            if getattr(self, name) not in allowed:
                raise ValueError(f"{name}={getattr(self, name)!r}; allowed: {', '.join(allowed)}")
        for name, (low, high) in RANGES.items():
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not low <= value <= high:
                raise ValueError(f"{name}={value!r}; allowed: a length in metres in [{low}, {high}]")

    def kwargs(self) -> dict:
        """The settings as ``gym.make`` keyword arguments."""
        return asdict(self)


def scene_keys() -> tuple[str, ...]:
    """The settings' names, in order."""
    return tuple(f.name for f in fields(SceneSettings))
