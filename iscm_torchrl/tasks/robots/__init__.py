"""Robots registered with ManiSkill's ``register_agent``."""

from .open_manipulator_p import OpenManipulatorP

__all__ = ["OpenManipulatorP"]
