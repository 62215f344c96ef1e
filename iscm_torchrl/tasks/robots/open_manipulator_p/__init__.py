"""OpenManipulator-Pro: URDF generator and the ManiSkill agent ``open_manipulator_p``."""

from .open_manipulator_p import OpenManipulatorP, PDEEPosIKController, PDEEPosIKControllerConfig, configured_agent

__all__ = ["OpenManipulatorP", "PDEEPosIKController", "PDEEPosIKControllerConfig", "configured_agent"]
