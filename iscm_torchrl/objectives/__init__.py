"""Curiosity losses (ICM, ISCM) as TorchRL LossModules, the twin-Q DDPG loss, and the update that stacks them.

The values their string arguments allow are in :mod:`iscm_torchrl.options`."""

from .icm import ICMLoss
from .iscm import ISCMLoss, RandomAudioEncoder, sound_label
from .radam import FusedRAdam
from .twin_q_ddpg import TwinQDDPGLoss
from .update import RADAM_STEPS, STAGES, CuriosityDDPG

__all__ = ["ICMLoss", "ISCMLoss", "RandomAudioEncoder", "TwinQDDPGLoss", "CuriosityDDPG", "sound_label", "STAGES",
           "RADAM_STEPS", "FusedRAdam"]
