"""ImpactAudio: contact impulses to a mono waveform by modal synthesis, one step at a time.

A struck body rings as a sum of exponentially decaying sinusoids (modes). For each impact of impulse
``J`` (N*s) on a cube at distance ``r`` (m) from the microphone, in physics substep ``s``:

- the cube's own modes ring (frequencies from its material and size, decay ``d = pi * f * eta``,
  :mod:`iscm_torchrl.materials`), with amplitude ``gain * J / r`` times the mode's gain;
- the partner rings too: the table (hard wood) when the cube hit the table, the robot (aluminium)
  when it hit the robot; a cube-cube impact is recorded on both cubes, so both cubes ring;
- the onset is the start of substep ``s``'s window of ``samples_per_step / S`` samples.

Sliding adds band-limited noise (1-4 kHz) of amplitude ``scrape_gain * scrape / r`` (scrape in W),
and the microphone adds white noise at ``noise_floor_dbfs`` (seeded). Amplitudes are in full-scale
units: 1.0 is 0 dBFS.

Modes of equal frequency add linearly, so the state is one complex amplitude per mode of a fixed
bank: every material's modes (at the cube size) plus the table's and the robot's. Within a step the
amplitude at each substep's window start is ``A_s = sum_{j<=s} E_j z^(s-j) + tail z^s`` with
``z = exp(lambda * window)``, ``lambda = -d + 2 pi i f``: a triangular matrix product, vectorised
over envs, modes and substeps. The waveform is ``Im(A_s * exp(lambda t))`` inside each window (sine
phase: a mode starts at zero). The ring-out at the step's end is the per-env ``tail``, carried into
later steps and cleared only for the envs being reset.
"""

from __future__ import annotations

import math
from typing import Sequence

import torch
from tensordict import TensorDictBase
from tensordict.utils import NestedKey
from torchrl.data import TensorSpec, Unbounded
from torchrl.envs.transforms import Transform
from torchrl.envs.transforms.utils import _get_reset

from iscm_torchrl.materials import MATERIALS, get_material

from ._backend import namespace, view

__all__ = ["ImpactAudio", "IMPULSE_KEYS"]

# in_keys, in this order: impact impulse [N, C, S] (N*s), partner [N, C, S] (int), scrape [N, C, S]
# (W), material id [N, C] (int), microphone distance [N, C] (m).
# Below this mode amplitude (-120 dBFS) a tail is inaudible and is dropped.
_SILENT_TAIL = 1e-6
_INAUDIBLE = 0.1  # scrape noise below this fraction of the floor's RMS (-20 dB) is not added
IMPULSE_KEYS = ("impact_impulse", "impact_partner", "scrape", "material_id", "mic_distance")
_PARTNER_TABLE, _PARTNER_ROBOT = 1, 2  # as in iscm_torchrl.tasks.contact_impulses


def reset_mask(transform: Transform, tensordict: TensorDictBase | None, batch: torch.Size,
               device: torch.device) -> torch.Tensor:
    """Which envs of batch shape ``batch`` a reset call resets, bool [*batch] (all without ``_reset``)."""
    if tensordict is None:
        return torch.ones(batch, dtype=torch.bool, device=device)
    parent = transform.parent
    key = parent.reset_keys[0] if parent is not None and parent.reset_keys else "_reset"
    return _get_reset(key, tensordict).expand(batch)


def dbfs_to_amplitude(dbfs: float) -> float:
    """RMS amplitude (full-scale units) of a level in dBFS."""
    return 10.0 ** (dbfs / 20.0)


class ImpactAudio(Transform):
    """Synthesise each step's impact sound from the env's contact impulses.

    Args:
        sample_rate: audio samples per second (Hz).
        control_freq: env steps per second (Hz); ``samples_per_step = sample_rate / control_freq``.
        cube_size: edge length (m) that sets the cubes' mode frequencies.
        table_material, table_size: the table's material row and resonant size (m).
        robot_material, robot_size: the robot's material row and resonant size (m).
        gain: amplitude per N*s at 1 m (full-scale units).
        scrape_gain: noise amplitude per W of scrape at 1 m.
        min_distance: distances below this (m) are taken as this (near-field clamp).
        noise_floor_dbfs: microphone noise level (RMS, dBFS); ``None`` for no noise.
        seed: seed of the noise generator (microphone and scrape noise). ``TransformedEnv.set_seed``
            seeds only the base env, so give each worker of a SerialEnv / ParallelEnv its own seed
            here (``make_env(seed=...)`` does).
        in_keys: the five impulse keys, in the order of :data:`IMPULSE_KEYS`.
        out_keys: ``["audio"]``, float32 [N, samples_per_step].
    """

    def __init__(
        self,
        sample_rate: int = 16000,
        control_freq: int = 20,
        *,
        cube_size: float = 0.045,
        table_material: str = "table",
        table_size: float = 0.5,
        robot_material: str = "robot",
        robot_size: float = 0.1,
        gain: float = 0.2,
        scrape_gain: float = 2e-3,
        min_distance: float = 0.1,
        noise_floor_dbfs: float | None = -60.0,
        seed: int = 0,
        in_keys: Sequence[NestedKey] | None = None,
        out_keys: Sequence[NestedKey] | None = None,
    ):
        in_keys = list(IMPULSE_KEYS) if in_keys is None else list(in_keys)
        out_keys = ["audio"] if out_keys is None else list(out_keys)
        if len(in_keys) != len(IMPULSE_KEYS) or len(out_keys) != 1:
            raise ValueError(f"ImpactAudio takes in_keys for {', '.join(IMPULSE_KEYS)} and one out_key")
        if sample_rate % control_freq:
            raise ValueError(f"sample_rate ({sample_rate} Hz) must be a multiple of control_freq ({control_freq} Hz)")
        super().__init__(in_keys=in_keys, out_keys=out_keys)
        self.sample_rate = int(sample_rate)
        self.samples_per_step = self.sample_rate // int(control_freq)
        self.gain, self.scrape_gain, self.min_distance = float(gain), float(scrape_gain), float(min_distance)
        self.noise_std = 0.0 if noise_floor_dbfs is None else dbfs_to_amplitude(noise_floor_dbfs)
        self.seed = int(seed)
        self._generator: torch.Generator | None = None

        # The mode bank: K modes of every material (as a cube), then the table's and the robot's.
        nyquist_guard = 0.45 * self.sample_rate
        rows = [m.mode_frequencies(cube_size) for m in MATERIALS]
        rows += [get_material(table_material).mode_frequencies(table_size),
                 get_material(robot_material).mode_frequencies(robot_size)]
        etas = [m.loss_factor for m in MATERIALS] + [get_material(table_material).loss_factor,
                                                     get_material(robot_material).loss_factor]
        gains = [m.mode_gains for m in MATERIALS] + [get_material(table_material).mode_gains,
                                                     get_material(robot_material).mode_gains]
        freq = torch.tensor(rows, dtype=torch.float64)  # [B, K], Hz
        decay = math.pi * freq * torch.tensor(etas, dtype=torch.float64)[:, None]  # 1/s
        # Modes above 0.45 * sample_rate would alias: they are silent.
        mode_gain = torch.tensor(gains, dtype=torch.float64) * (freq < nyquist_guard)
        lam = (-decay + 2j * math.pi * freq).flatten()  # [M], 1/s
        self.register_buffer("_lambda", lam.to(torch.complex64))
        # Per cube material, the gain of every bank mode for the three channels (own body, table,
        # robot), [materials, 3, M]: row b of the bank is body b's K modes.
        bodies, k = freq.shape
        slot = torch.zeros(len(MATERIALS), 3, bodies, k, dtype=torch.float64)
        for i in range(len(MATERIALS)):
            slot[i, 0, i] = mode_gain[i]
            slot[i, 1, bodies - 2] = mode_gain[bodies - 2]
            slot[i, 2, bodies - 1] = mode_gain[bodies - 1]
        self.register_buffer("_body_gains", slot.reshape(len(MATERIALS), 3, -1).to(torch.float32))
        self.register_buffer("_tail", torch.zeros(0, lam.numel(), dtype=torch.complex64))
        self._tail_level = 0.0  # max |tail|, to skip silent steps without touching the tail
        self._bank_cache: _ModalBank | None = None
        # 1-4 kHz band-pass FIR for the scrape noise: windowed-sinc difference of two low-passes.
        taps = 33
        t = torch.arange(taps, dtype=torch.float64) - (taps - 1) / 2
        window = torch.hann_window(taps, periodic=False, dtype=torch.float64)

        def lowpass(fc: float) -> torch.Tensor:
            h = 2 * fc / self.sample_rate * torch.sinc(2 * fc / self.sample_rate * t)
            return h * window

        fir = lowpass(4000.0) - lowpass(1000.0)
        fir = fir / fir.square().sum().sqrt()  # unit power gain on white noise
        # A 4 s loop of unit-RMS 1-4 kHz noise, filtered once (circularly, so the loop is seamless).
        gen = torch.Generator().manual_seed(self.seed)
        white = torch.randn(4 * self.sample_rate, generator=gen, dtype=torch.float64)
        padded = torch.cat([white[-(taps - 1):], white])
        band = torch.nn.functional.conv1d(padded.view(1, 1, -1), fir.flip(0).view(1, 1, -1)).flatten()
        self.register_buffer("_scrape_loop", (band / band.square().mean().sqrt()).to(torch.float32))
        self.register_buffer("_sample_index", torch.arange(self.samples_per_step))

    # -- state -------------------------------------------------------------------------------
    def _bank(self, substeps: int, device: torch.device) -> "_ModalBank":
        """The step's linear maps for ``substeps`` windows, cached (built in float64)."""
        bank = self._bank_cache
        if bank is not None and bank.substeps == substeps and bank.linear.device == device:
            return bank
        if self.samples_per_step % substeps:
            raise ValueError(f"{self.samples_per_step} samples per step do not split into {substeps} substeps")
        self._bank_cache = _ModalBank(self._lambda.to(torch.complex128), substeps,
                                      self.samples_per_step // substeps, self.sample_rate, device)
        return self._bank_cache

    def _noise(self, shape: tuple[int, ...], device: torch.device) -> torch.Tensor:
        return torch.randn(shape, generator=self._rng(device), device=device)

    def _rng(self, device: torch.device) -> torch.Generator:
        if self._generator is None or self._generator.device != device:
            self._generator = torch.Generator(device=device).manual_seed(self.seed)
        return self._generator

    def _ensure_tail(self, batch: int, device: torch.device) -> None:
        if self._tail.shape[0] != batch or self._tail.device != device:
            self._tail = torch.zeros(batch, self._lambda.numel(), dtype=torch.complex64, device=device)
            self._tail_level = 0.0

    # -- synthesis -----------------------------------------------------------------------------
    @staticmethod
    def _check(xp, **inputs) -> None:
        for name, x in inputs.items():
            if not (float(x.min()) >= 0 and float(x.max()) < math.inf):  # NaN fails both
                what = "NaN or infinite" if not bool(xp.isfinite(x).all()) else "negative"
                raise ValueError(f"ImpactAudio: {name.replace('_', ' ')} holds {what} values; "
                                 "it must be finite and >= 0")

    def synthesize(self, impulse: torch.Tensor, partner: torch.Tensor, scrape: torch.Tensor,
                   material: torch.Tensor, distance: torch.Tensor) -> torch.Tensor:
        """One step of audio [*B, T] from impulse, partner, scrape [*B, C, S], material, distance [*B, C].

        Any batch shape ``B`` (flattened inside: the tail is kept per env, [prod(B), M]).
        Advances the per-env tail (the ring-out carried into the next step).
        """
        batch, (c, s) = impulse.shape[:-2], impulse.shape[-2:]
        if batch.numel() == 0:
            return torch.zeros(*batch, self.samples_per_step, device=impulse.device)
        impulse, partner, scrape = (x.reshape(-1, c, s) for x in (impulse, partner, scrape))
        material, distance = material.reshape(-1, c), distance.reshape(-1, c)
        return self._synthesize(impulse, partner, scrape, material, distance).reshape(*batch, -1)

    def _synthesize(self, impulse, partner, scrape, material, distance) -> torch.Tensor:
        xp = namespace(impulse)
        impulse_a, scrape_a, distance_a = (view(x.float(), xp) for x in (impulse, scrape, distance))
        self._check(xp, impact_impulse=impulse_a, scrape=scrape_a, mic_distance=distance_a)
        part, mat = view(partner, xp), view(material.long(), xp)
        if int(part.min()) < 0 or int(part.max()) > 3:
            raise ValueError("ImpactAudio: impact partner ids must be 0 (none), 1 (table), 2 (robot) or 3 (cube)")
        if int(mat.min()) < 0 or int(mat.max()) >= len(MATERIALS):
            raise ValueError(f"ImpactAudio: material ids must be in [0, {len(MATERIALS)}), "
                             "rows of iscm_torchrl.materials.MATERIALS")
        n, _, s = impulse.shape
        device = impulse.device
        bank = self._bank(s, device)
        self._ensure_tail(n, device)
        ringing = bool(impulse_a.any()) or self._tail_level >= _SILENT_TAIL
        scraping = self.scrape_gain > 0 and bool(scrape_a.any())
        if self.noise_std > 0:
            audio = self._noise((n, self.samples_per_step), device).mul_(self.noise_std)
        else:
            audio = torch.zeros(n, self.samples_per_step, device=device)
        if not (ringing or scraping):  # the common step: the floor only
            self._tail_level = 0.0
            self._tail.zero_()
            return audio
        out = view(audio, xp)
        inv_r = 1.0 / distance_a.clip(self.min_distance, None)[..., None]  # [N, C, 1], 1/m
        tail = view(self._tail, xp)
        if ringing:
            # Excitation of every mode in every window, E [N, M, S]: the cube's own modes, the
            # table's when it hit the table, the robot's when it hit the robot.
            amp = self.gain * impulse_a * inv_r  # [N, C, S]
            channels = xp.stack([amp, amp * (part == _PARTNER_TABLE), amp * (part == _PARTNER_ROBOT)], 2)
            gains = view(self._body_gains, xp)[mat]  # [N, C, 3, M]
            excitation = gains.reshape(n, -1, gains.shape[-1]).swapaxes(1, 2) @ channels.reshape(n, -1, s)
            ring, tail[...] = bank.apply(excitation, tail, xp)
            self._tail_level = float(abs(tail).max())
            out += ring
        else:
            self._tail_level = 0.0
            tail[...] = 0
        if scraping:
            # Independent noise per cube adds in power: one stream at the root-sum-square level.
            level = ((self.scrape_gain * scrape_a * inv_r) ** 2).sum(1) ** 0.5  # [N, S]
            # Creeping contacts 20 dB under the floor are inaudible: skip their noise.
            if float(level.max()) >= _INAUDIBLE * self.noise_std:
                out += self._scrape_noise(level, xp)
        return audio

    def _scrape_noise(self, level, xp):
        """Band-limited noise [N, T] with amplitude ``level`` [N, S] (an ``xp`` array), constant
        within a window. Each env reads the precomputed 1-4 kHz noise loop from its own random
        offset."""
        n, s = level.shape
        device = self._scrape_loop.device
        start = torch.randint(self._scrape_loop.numel() - self.samples_per_step, (n, 1),
                              generator=self._rng(device), device=device)
        index = view(start, xp) + view(self._sample_index, xp)
        band = view(self._scrape_loop, xp)[index].reshape(n, s, -1)  # [N, S, W]
        return (band * level[..., None]).reshape(n, self.samples_per_step)

    def silence(self, batch: int, device: torch.device) -> torch.Tensor:
        """Audio of a step in which nothing sounds, [batch, T]: the floor noise only."""
        audio = torch.zeros(batch, self.samples_per_step, device=device)
        return audio + self.noise_std * self._noise((batch, self.samples_per_step), device) if self.noise_std else audio

    # -- TorchRL hooks -----------------------------------------------------------------------
    def _inputs(self, td: TensorDictBase) -> list[torch.Tensor]:
        return [td.get(key) for key in self.in_keys]

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        audio = self.synthesize(*self._inputs(next_tensordict))
        next_tensordict.set(self.out_keys[0], audio)
        return next_tensordict

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        impulse = tensordict_reset.get(self.in_keys[0])
        batch, device = impulse.shape[:-2], impulse.device
        n = batch.numel()
        self._ensure_tail(n, device)
        reset = reset_mask(self, tensordict, batch, device).reshape(n)
        self._tail = self._tail.masked_fill(reset[:, None], 0)
        self._tail_level = float(self._tail.abs().amax()) if n else 0.0
        tensordict_reset.set(self.out_keys[0], self.silence(n, device).reshape(*batch, -1))
        return tensordict_reset

    def _load_from_state_dict(self, state_dict, prefix, local_metadata, strict, missing_keys, unexpected_keys,
                              error_msgs) -> None:
        # The tail's size is the env batch, unknown at construction: take the saved one.
        tail = state_dict.get(prefix + "_tail")
        if tail is not None:
            self._tail = torch.zeros_like(tail, device=self._tail.device)
        super()._load_from_state_dict(state_dict, prefix, local_metadata, strict, missing_keys, unexpected_keys,
                                      error_msgs)
        self._tail_level = float(self._tail.abs().amax()) if self._tail.numel() else 0.0

    def transform_observation_spec(self, observation_spec: TensorSpec) -> TensorSpec:
        ref = observation_spec[self.in_keys[0]]
        batch = ref.shape[:-2]
        observation_spec[self.out_keys[0]] = Unbounded(
            shape=(*batch, self.samples_per_step), dtype=torch.float32, device=ref.device)
        return observation_spec

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """Synthesise ``audio`` for a tensordict holding the impulse keys (outside an env).

        This advances the same tail and noise generator as the env steps do: use a separate
        ImpactAudio for offline synthesis beside a running env.
        """
        tensordict.set(self.out_keys[0], self.synthesize(*self._inputs(tensordict)))
        return tensordict


class _ModalBank:
    """The linear maps of one step of ``substeps`` windows of ``window`` samples, for modes ``lam``.

    With ``z = exp(lam * window / sr)``, the complex amplitude at window ``s``'s start is
    ``A_s = sum_{j<=s} E_j z^(s-j) + tail z^s`` and the waveform ``Im(A_s exp(lam t))``; both are
    linear in ``E`` and ``tail``, so they are precomputed as one real matrix:
    audio = [E, Re tail, Im tail] @ [excite; carry]; the next tail is
    sum_j E_j z^(S-j) + tail z^S.
    """

    def __init__(self, lam: torch.Tensor, substeps: int, window: int, sample_rate: int, device):
        self.substeps = substeps
        s = torch.arange(substeps)
        t = torch.arange(window, dtype=torch.float64) / sample_rate
        basis = torch.exp(lam[:, None] * t)  # [M, W]
        z = torch.exp(lam * window / sample_rate)  # [M]
        lag = s[:, None] - s[None, :]  # [S(s), S(j)]
        tri = torch.where(lag >= 0, z[:, None, None] ** lag.clamp_min(0), 0)  # [M, S, S]
        # excite[(m, j), (s, w)] = Im(z^(s-j) exp(lam w)), j <= s.
        m = lam.numel()
        excite = torch.einsum("msj,mw->mjsw", tri, basis).imag.reshape(m * substeps, -1)
        powers = z[:, None] ** s  # [M, S]
        carry = torch.einsum("ms,mw->msw", powers, basis).reshape(m, -1)  # tail z^s exp(lam w)
        # Im(t * c) = Re(t) Im(c) + Im(t) Re(c)
        self.linear = torch.cat([excite, carry.imag, carry.real]).to(device=device, dtype=torch.float32)
        self.next_from_excitation = (z[:, None] ** (substeps - s)).to(device=device, dtype=torch.complex64)  # [M, S]
        self.next_from_tail = (z ** substeps).to(device=device, dtype=torch.complex64)  # [M]

    def apply(self, excitation, tail, xp):
        """Audio [N, S * W] and the next tail [N, M] from excitation [N, M, S] and tail [N, M],
        as arrays of ``xp`` (numpy or torch)."""
        n = excitation.shape[0]
        audio = xp.concatenate([excitation.reshape(n, -1), tail.real, tail.imag], -1) @ view(self.linear, xp)
        next_tail = (excitation * view(self.next_from_excitation, xp)).sum(-1) + tail * view(self.next_from_tail, xp)
        return audio, next_tail
