"""Curiosity losses (ICM, ISCM) as TorchRL LossModules, and the update that stacks them with DDPGLoss."""

from .icm import ICMLoss
from .iscm import ISCMLoss, RandomAudioEncoder
from .update import STAGES, CuriosityDDPG

__all__ = ["ICMLoss", "ISCMLoss", "RandomAudioEncoder", "CuriosityDDPG", "STAGES"]
