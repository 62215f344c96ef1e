"""Curiosity losses (ICM, ISCM) as TorchRL LossModules, the twin-Q DDPG loss, and the update that stacks them."""

from .icm import OBJECTIVES, ICMLoss
from .iscm import ISCMLoss, RandomAudioEncoder, sound_label
from .radam import FusedRAdam
from .twin_q_ddpg import REGRESSIONS, TwinQDDPGLoss
from .update import ENCODER_LOSSES, PRECISIONS, RADAM_STEPS, STAGES, UPDATE_STEPS, CuriosityDDPG

__all__ = ["ICMLoss", "ISCMLoss", "RandomAudioEncoder", "TwinQDDPGLoss", "CuriosityDDPG", "sound_label", "STAGES",
           "OBJECTIVES", "ENCODER_LOSSES", "PRECISIONS",
           "RADAM_STEPS", "UPDATE_STEPS", "REGRESSIONS", "FusedRAdam"]
