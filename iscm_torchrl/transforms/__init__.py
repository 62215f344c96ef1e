"""Impact sound as TorchRL transforms: contact impulses -> audio -> spectrogram and sound events.

Usable on any TorchRL env whose observations carry the impulse keys of
:data:`~iscm_torchrl.transforms.impact_audio.IMPULSE_KEYS` (the PushOut tasks, or any ManiSkill
task with :func:`iscm_torchrl.tasks.attach_contact_impulses`).
"""

from __future__ import annotations

from torchrl.envs.transforms import Transform

from iscm_torchrl.scene import SceneSettings

from .impact_audio import IMPULSE_KEYS, ImpactAudio
from .sound_event import SoundEvent
from .spectrogram import Spectrogram

__all__ = ["IMPULSE_KEYS", "ImpactAudio", "Spectrogram", "SoundEvent", "sound_transforms"]


def sound_transforms(*, sample_rate: int = 16000, control_freq: int = 20, noise_floor_dbfs: float = -60.0,
                     seed: int = 0, cube_size: float = SceneSettings.cube_size) -> list[Transform]:
    """ImpactAudio, Spectrogram and SoundEvent with one consistent noise floor, in order; ``cube_size``
    (m) sets the cubes' mode frequencies."""
    return [
        ImpactAudio(sample_rate, control_freq, noise_floor_dbfs=noise_floor_dbfs, seed=seed, cube_size=cube_size),
        Spectrogram(noise_floor_dbfs=noise_floor_dbfs),
        SoundEvent(noise_floor_dbfs=noise_floor_dbfs),
    ]
