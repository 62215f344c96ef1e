"""ManiSkill side: importing this registers the ``open_manipulator_p`` agent and the PushOut tasks."""

from .attach_impulses import attach_contact_impulses
from .contact_impulses import PARTNER_CUBE, PARTNER_NAMES, PARTNER_NONE, PARTNER_ROBOT, PARTNER_TABLE
from .push_out import (
    CIRCLE_RADIUS,
    CUBE_SIZE,
    PushOutCeramicEnv,
    PushOutEnv,
    PushOutMetalEnv,
    PushOutThreeEnv,
    PushOutWoodEnv,
    check_action,
)
from .robots import OpenManipulatorP

# Hydra task names -> ManiSkill env ids.
TASKS = {
    "push_out_three": "PushOutThree-v1",
    "push_out_wood": "PushOutWood-v1",
    "push_out_metal": "PushOutMetal-v1",
    "push_out_ceramic": "PushOutCeramic-v1",
}

__all__ = [
    "TASKS", "attach_contact_impulses",
    "PushOutEnv", "PushOutThreeEnv", "PushOutWoodEnv", "PushOutMetalEnv", "PushOutCeramicEnv",
    "OpenManipulatorP", "check_action", "CUBE_SIZE", "CIRCLE_RADIUS",
    "PARTNER_NONE", "PARTNER_TABLE", "PARTNER_ROBOT", "PARTNER_CUBE", "PARTNER_NAMES",
]
