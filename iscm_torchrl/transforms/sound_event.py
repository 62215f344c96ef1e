"""SoundEvent: does this step hold sound above the microphone's noise floor?

The crossmodal discriminator's target. The step's audio is cut into frames of ``frame_length``
samples (5 ms at 16 kHz); the step is a sound event when the loudest frame's mean power exceeds the
noise floor by ``margin_db`` (10 dB by default). The floor itself never fires: a 5 ms frame of
white noise fluctuates by under 2 dB around its level. (The reference code's rule, any non-zero
value, would fire on every step of a noisy microphone.)

Output ``sound_event`` bool [N, 1].
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from tensordict.utils import NestedKey
from torchrl.data import Categorical, TensorSpec

from ._backend import namespace, to_tensor, view
from ._feature import AudioFeature

__all__ = ["SoundEvent"]


class SoundEvent(AudioFeature):
    """``sound_event`` [N, 1] (bool) from ``audio`` [N, T].

    Args:
        noise_floor_dbfs: the microphone noise level (RMS, dBFS) of the audio.
        margin_db: how far above the floor the loudest frame must be.
        frame_length: samples per frame.
    """

    def __init__(self, *, noise_floor_dbfs: float = -60.0, margin_db: float = 10.0, frame_length: int = 80,
                 in_keys: Sequence[NestedKey] | None = None, out_keys: Sequence[NestedKey] | None = None):
        super().__init__(in_keys=["audio"] if in_keys is None else in_keys,
                         out_keys=["sound_event"] if out_keys is None else out_keys)
        self.frame_length = int(frame_length)
        # Mean-square threshold in full-scale units squared.
        self.threshold = 10.0 ** ((noise_floor_dbfs + margin_db) / 10.0)
        self.noise_floor_dbfs, self.margin_db = float(noise_floor_dbfs), float(margin_db)

    def _apply_transform(self, audio: torch.Tensor) -> torch.Tensor:
        audio = audio.float()
        xp = namespace(audio)
        t = audio.shape[-1] - audio.shape[-1] % self.frame_length
        frames = view(audio, xp)[..., :t].reshape(*audio.shape[:-1], -1, self.frame_length)
        loudest = xp.amax((frames * frames).sum(-1), -1)  # energy of the loudest frame
        return to_tensor(loudest > self.threshold * self.frame_length).reshape(*audio.shape[:-1], 1)

    def transform_observation_spec(self, observation_spec: TensorSpec) -> TensorSpec:
        for in_key, out_key in zip(self.in_keys, self.out_keys):
            ref = observation_spec[in_key]
            observation_spec[out_key] = Categorical(2, shape=(*ref.shape[:-1], 1), dtype=torch.bool, device=ref.device)
        return observation_spec

    @property
    def threshold_dbfs(self) -> float:
        """The frame level (dBFS) above which a step is a sound event."""
        return 10.0 * math.log10(self.threshold)
