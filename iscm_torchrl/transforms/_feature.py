"""The shared shape of Spectrogram and SoundEvent: a per-step function of ``audio``."""

from __future__ import annotations

from tensordict import TensorDictBase
from torchrl.envs.transforms import Transform


class AudioFeature(Transform):
    """A transform computing ``out_keys[i] = _apply_transform(in_keys[i])`` on every step and reset.

    It reads the step's ``next`` data directly (no inverse, no missing-key tolerance): the
    ``audio`` it reads is written by :class:`~iscm_torchrl.transforms.ImpactAudio` before it.
    """

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        for in_key, out_key in zip(self.in_keys, self.out_keys):
            next_tensordict.set(out_key, self._apply_transform(next_tensordict.get(in_key)))
        return next_tensordict

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        return self._step(tensordict, tensordict_reset)
