"""Spectrogram: one step of audio to a 32x32 log-power spectrogram in [-1, 1], -1 at the floor.

The grid comes from the STFT itself, not from a resize: with the default 16 kHz audio and 800
samples a step (20 Hz control), ``n_fft = 62`` gives 32 frequency bins (0 to 8 kHz, 258 Hz apart)
and ``hop = 25`` samples (1.56 ms) gives 33 frames with ``center=True`` (zero padding at the step's
edges), of which the first 32 are kept (the 33rd is centred on the next step's first sample). Hann
window of 62 samples (periodic, torch's default).

The STFT is computed as one matrix product of the frames (a strided view of a zero-padded buffer,
no copy) with the Hann-windowed real DFT basis (numpy on the CPU, see :mod:`._backend`): the same
numbers as ``torch.stft(audio, 62, 25, window=hann, center=True, pad_mode="constant")[..., :32]``
(a test checks it), at a fraction of its cost on 62-sample frames, where the FFT's per-call
overhead dominates. Power ``|X|^2`` in dB is mapped linearly to [-1, 1] over
``[floor + margin_db, floor + margin_db + dynamic_range_db]`` and clipped, where ``floor`` is the
expected power of the microphone noise (``noise_floor_dbfs``) in one bin. The margin (12 dB)
puts the noise's power fluctuations below the lower edge, so silence reads exactly -1: the
power of a complex bin exceeds 16x its mean with probability e^-16 = 1e-7; the DC and Nyquist
bins are real, with a heavier tail, and get 4 dB more margin (their chance: 3e-10).

Output ``spectrogram`` float32 [N, 1, F, T] = [N, 1, 32, 32]: row ``f`` is frequency bin ``f``
(row 0 the lowest), column ``t`` is time within the step.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from tensordict.utils import NestedKey
from torchrl.data import Bounded, TensorSpec

from ._backend import namespace, to_tensor, view
from ._feature import AudioFeature
from .impact_audio import dbfs_to_amplitude

__all__ = ["Spectrogram"]

_REAL_BIN_MARGIN_DB = 4.0


class Spectrogram(AudioFeature):
    """Log-power STFT of ``audio`` [N, T] into ``spectrogram`` [N, 1, n_fft // 2 + 1, n_frames].

    Args:
        n_fft: FFT size (and Hann window length), samples.
        hop: hop between frames, samples.
        n_frames: frames kept (the first ``n_frames`` of ``1 + T // hop``).
        noise_floor_dbfs: the microphone noise level (RMS, dBFS) of the audio.
        margin_db: lower edge of the dB range above the floor's expected bin power.
        dynamic_range_db: width of the dB range mapped to [-1, 1].
    """

    def __init__(self, n_fft: int = 62, hop: int = 25, n_frames: int = 32, *, noise_floor_dbfs: float = -60.0,
                 margin_db: float = 12.0, dynamic_range_db: float = 60.0,
                 in_keys: Sequence[NestedKey] | None = None, out_keys: Sequence[NestedKey] | None = None):
        super().__init__(in_keys=["audio"] if in_keys is None else in_keys,
                         out_keys=["spectrogram"] if out_keys is None else out_keys)
        self.n_fft, self.hop, self.n_frames = int(n_fft), int(hop), int(n_frames)
        window = torch.hann_window(self.n_fft, dtype=torch.float64)
        # Windowed real DFT basis [n_fft, 2 * bins]: cos columns then -sin columns.
        bins = self.n_fft // 2 + 1
        angle = 2 * math.pi * torch.outer(torch.arange(self.n_fft, dtype=torch.float64),
                                          torch.arange(bins, dtype=torch.float64)) / self.n_fft
        basis = torch.cat([torch.cos(angle), -torch.sin(angle)], dim=1) * window[:, None]
        self.register_buffer("_dft", basis.to(torch.float32))
        self._frames_cache: tuple | None = None
        # Expected |X|^2 of white noise of variance s^2 in one bin: s^2 * sum(w^2).
        floor_power = dbfs_to_amplitude(noise_floor_dbfs) ** 2 * float(window.square().sum())
        self.low_db = 10.0 * math.log10(floor_power) + margin_db
        self.dynamic_range_db = float(dynamic_range_db)
        # Lower edge per bin (dB): the real bins (DC, Nyquist) 4 dB higher.
        edge = torch.full((bins,), self.low_db)
        edge[0] += _REAL_BIN_MARGIN_DB
        if self.n_fft % 2 == 0:
            edge[-1] += _REAL_BIN_MARGIN_DB
        self.register_buffer("_offset", 2.0 * edge / self.dynamic_range_db + 1.0)

    def _frames(self, batch: int, samples: int, device: torch.device, xp) -> tuple:
        """The arrays (``xp``) of a call on [batch, samples] audio, cached: a zero-padded buffer
        [batch, n_fft // 2 + samples + n_fft - n_fft // 2] and its frames, a strided view of it [batch, n_frames, n_fft]
        (frame t is centred on sample t * hop, as torch.stft's center=True); the DFT basis and the
        dB offset. Each call writes its audio into the buffer's middle."""
        key = (batch, samples, device, xp)
        if self._frames_cache is None or self._frames_cache[0] != key:
            frames = 1 + samples // self.hop
            if frames < self.n_frames:
                raise ValueError(f"Spectrogram: {samples} samples give {frames} frames with hop {self.hop}; "
                                 f"{self.n_frames} frames asked for")
            left = self.n_fft // 2
            buffer = torch.zeros(batch, left + samples + self.n_fft - left, device=device)
            framed = buffer.as_strided((batch, self.n_frames, self.n_fft), (buffer.shape[1], self.hop, 1))
            self._frames_cache = (key, *(view(t, xp) for t in (buffer, framed, self._dft.to(device),
                                                               self._offset.to(device))))
        return self._frames_cache[1:]

    def _apply_transform(self, audio: torch.Tensor) -> torch.Tensor:
        audio = audio.float()
        xp = namespace(audio)
        samples = audio.shape[-1]
        x = view(audio, xp).reshape(-1, samples)
        buffer, frames, dft, offset = self._frames(x.shape[0], samples, audio.device, xp)
        pad = self.n_fft // 2
        buffer[:, pad:pad + samples] = x
        re_im = frames @ dft  # [B, T, 2F]: Re columns then Im columns
        re_im = re_im * re_im
        bins = re_im.shape[-1] // 2
        power = re_im[..., :bins] + re_im[..., bins:] + 1e-20  # [B, T, F]
        # 10 log10(p) mapped from [edge, edge + range] to [-1, 1].
        spec = (xp.log10(power) * (20.0 / self.dynamic_range_db) - offset).clip(-1.0, 1.0).swapaxes(-1, -2)
        return to_tensor(spec).reshape(*audio.shape[:-1], 1, bins, self.n_frames)

    def transform_observation_spec(self, observation_spec: TensorSpec) -> TensorSpec:
        for in_key, out_key in zip(self.in_keys, self.out_keys):
            ref = observation_spec[in_key]
            shape = (*ref.shape[:-1], 1, self.n_fft // 2 + 1, self.n_frames)
            observation_spec[out_key] = Bounded(-1.0, 1.0, shape=shape, dtype=torch.float32, device=ref.device)
        return observation_spec
