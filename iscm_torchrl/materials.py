"""The materials table: one row per material, read by the tasks (physics, colour) and by the audio.

Physical constants are SI: density in kg/m^3, friction coefficients dimensionless, restitution is
the coefficient of restitution of the material against itself. PhysX combines the restitution of
two touching bodies by their average, so a cube of restitution ``e_c`` dropped on the table
(``e_t``) bounces with ``(e_c + e_t) / 2``.

Acoustic constants: ``loss_factor`` (eta, dimensionless) sets the decay of every mode,
``d = pi * f * eta`` in 1/s; ``wave_speed`` (m/s, sqrt(E/rho)) and the body's size L set the mode
frequencies, ``f_k = mode_ratios[k] * wave_speed / (2 L) * AUDIBLE_SCALE``; ``mode_gains`` weight
the modes. Loss factors and wave speeds are typical handbook values (see ``shared/REFERENCE.md``):
metal (steel) rings longest, then ceramic (porcelain), then wood. The mode ratios are those of a
free-free bar (1, 2.76, 5.40, 8.93), an inharmonic series typical of struck solids.

``AUDIBLE_SCALE`` (1/32) is a modelling choice, said plainly: the true lowest modes of a solid
6.3 cm cube (the PushOut scene's default edge), c / 2L, lie at 31-43 kHz, above any microphone's
band; what one hears of such a cube is a click in the low kHz. The scale keeps the physics that
matters for the agent (frequency ordered by stiffness over density and inversely by size, decay by
loss factor) and places a 6.3 cm cube's fundamental at 1.0-1.3 kHz (a 4.5 cm cube's at 1.4-1.9 kHz).

Material ids are the row indices of :data:`MATERIALS` in its fixed order; ``material_id`` keys in
the env and the audio index this table.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["AUDIBLE_SCALE", "Material", "MATERIALS", "MATERIAL_NAMES", "CUBE_MATERIALS", "material_id", "get_material"]


@dataclass(frozen=True)
class Material:
    """One material's physical, visual and acoustic constants (SI units)."""

    name: str
    density: float  # kg/m^3
    static_friction: float
    dynamic_friction: float
    restitution: float
    color: tuple[float, float, float, float]  # linear RGBA in [0, 1]
    loss_factor: float  # eta: modal decay d = pi * f * eta (1/s)
    wave_speed: float  # m/s, sqrt(Young's modulus / density)
    mode_ratios: tuple[float, ...] = (1.0, 2.756, 5.404, 8.933)  # f_k / f_1
    mode_gains: tuple[float, ...] = (1.0, 0.5, 0.3, 0.15)  # relative amplitude of each mode
    # kg, a cube's mass in the reference env (ManipulateSound sets it whatever the size); None: not a cube
    reference_mass: float | None = None

    def mode_frequencies(self, size: float) -> tuple[float, ...]:
        """Mode frequencies (Hz) of a body of this material and size ``size`` (m)."""
        f1 = self.wave_speed / (2.0 * size) * AUDIBLE_SCALE
        return tuple(r * f1 for r in self.mode_ratios)


AUDIBLE_SCALE = 1.0 / 32.0

# Cube materials: densities are real (wood ~700, porcelain ~2,400, steel ~7,850); friction and
# restitution follow the paper's environment (static 0.45 / dynamic 0.4; bounciness wood 0.48,
# ceramic 0.5, metal 0.6), and so do the reference masses (wood 0.1, ceramic 1, metal 2 kg: the
# tasks' cube_masses="reference"). "table" is hard wood (oak); "robot" is the arm's aluminium shell.
MATERIALS: tuple[Material, ...] = (
    Material("wood", 700.0, 0.45, 0.4, 0.48, (0.45, 0.27, 0.12, 1.0), 0.1, 3960.0, reference_mass=0.1),
    Material("metal", 7850.0, 0.45, 0.4, 0.6, (0.60, 0.05, 0.05, 1.0), 0.006, 5050.0, reference_mass=2.0),
    Material("ceramic", 2400.0, 0.45, 0.4, 0.5, (0.10, 0.25, 0.85, 1.0), 0.04, 5400.0, reference_mass=1.0),
    Material("table", 750.0, 0.45, 0.4, 0.5, (0.80, 0.78, 0.72, 1.0), 0.1, 4200.0),
    Material("robot", 2700.0, 0.6, 0.5, 0.3, (0.85, 0.85, 0.87, 1.0), 0.014, 5100.0),
)
MATERIAL_NAMES: tuple[str, ...] = tuple(m.name for m in MATERIALS)
CUBE_MATERIALS: tuple[str, ...] = ("wood", "metal", "ceramic")


def material_id(name: str) -> int:
    """Index of material ``name`` in :data:`MATERIALS`; ValueError naming the allowed ones."""
    try:
        return MATERIAL_NAMES.index(name)
    except ValueError:
        raise ValueError(f"unknown material {name!r}; allowed: {', '.join(MATERIAL_NAMES)}") from None


def get_material(name: str) -> Material:
    """The :class:`Material` row called ``name``."""
    return MATERIALS[material_id(name)]
