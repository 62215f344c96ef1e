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

__all__ = ["ImpactAudio", "IMPULSE_KEYS"]

# in_keys, in this order: impact impulse [N, C, S] (N*s), partner [N, C, S] (int), scrape [N, C, S]
# (W), material id [N, C] (int), microphone distance [N, C] (m).
# Below this mode amplitude (-120 dBFS) a tail is inaudible and is dropped.
_SILENT_TAIL = 1e-6
IMPULSE_KEYS = ("impact_impulse", "impact_partner", "scrape", "material_id", "mic_distance")
_PARTNER_TABLE, _PARTNER_ROBOT = 1, 2  # as in iscm_torchrl.tasks.contact_impulses


def reset_mask(transform: Transform, tensordict: TensorDictBase | None, batch: int,
               device: torch.device) -> torch.Tensor:
    """Which of the ``batch`` envs a reset call resets, [batch] bool (all when no ``_reset`` entry)."""
    if tensordict is None:
        return torch.ones(batch, dtype=torch.bool, device=device)
    parent = transform.parent
    key = parent.reset_keys[0] if parent is not None and parent.reset_keys else "_reset"
    return _get_reset(key, tensordict).reshape(batch)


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
        seed: seed of the noise generator (microphone and scrape noise).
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
        self.num_materials, self.modes_per_body = len(MATERIALS), freq.shape[1]
        lam = (-decay + 2j * math.pi * freq).flatten()  # [M], 1/s
        self.register_buffer("_lambda", lam.to(torch.complex64))
        self.register_buffer("_mode_gain", mode_gain.to(torch.float32))  # [B, K]
        self.register_buffer("_tail", torch.zeros(0, lam.numel(), dtype=torch.complex64))
        self._bank_cache: tuple[int, torch.Tensor, torch.Tensor, torch.Tensor] | None = None
        # 1-4 kHz band-pass FIR for the scrape noise: windowed-sinc difference of two low-passes.
        taps = 33
        t = torch.arange(taps, dtype=torch.float64) - (taps - 1) / 2
        window = torch.hann_window(taps, periodic=False, dtype=torch.float64)

        def lowpass(fc: float) -> torch.Tensor:
            h = 2 * fc / self.sample_rate * torch.sinc(2 * fc / self.sample_rate * t)
            return h * window

        fir = lowpass(4000.0) - lowpass(1000.0)
        fir = fir / fir.square().sum().sqrt()  # unit power gain on white noise
        self.register_buffer("_fir", fir.to(torch.float32).view(1, 1, -1))

    # -- state -------------------------------------------------------------------------------
    def _bank(self, substeps: int, device: torch.device):
        """Window length W, per-window decay z^s powers [M, S], triangular matrix [M, S, S],
        and the in-window basis exp(lambda t) [M, W], cached per substep count."""
        if self._bank_cache is not None and self._bank_cache[0] == substeps and self._bank_cache[1].device == device:
            return self._bank_cache[1:]
        if self.samples_per_step % substeps:
            raise ValueError(f"{self.samples_per_step} samples per step do not split into {substeps} substeps")
        window = self.samples_per_step // substeps
        lam = self._lambda.to(device=device, dtype=torch.complex128)
        t = torch.arange(window, device=device, dtype=torch.float64) / self.sample_rate
        basis = torch.exp(lam[:, None] * t)  # [M, W]
        s = torch.arange(substeps, device=device)
        lag = (s[:, None] - s[None, :]).clamp_min(0)  # [S, S], s - j
        z = torch.exp(lam * window / self.sample_rate)  # [M]
        tri = (z[:, None, None] ** lag) * (s[:, None] >= s[None, :])  # [M, S, S]
        powers = z[:, None] ** s  # [M, S]: tail decay to each window start
        bank = (basis.to(torch.complex64), powers.to(torch.complex64), tri.to(torch.complex64), z.to(torch.complex64))
        self._bank_cache = (substeps, *bank)
        return bank

    def _noise(self, shape: tuple[int, ...], device: torch.device) -> torch.Tensor:
        if self._generator is None or self._generator.device != device:
            self._generator = torch.Generator(device=device).manual_seed(self.seed)
        return torch.randn(shape, generator=self._generator, device=device)

    def _ensure_tail(self, batch: int, device: torch.device) -> None:
        if self._tail.shape[0] != batch or self._tail.device != device:
            self._tail = torch.zeros(batch, self._lambda.numel(), dtype=torch.complex64, device=device)

    # -- synthesis -----------------------------------------------------------------------------
    @staticmethod
    def _check(name: str, x: torch.Tensor) -> None:
        # One pass: NaN fails ``>= 0``, infinity fails ``< inf``.
        if not bool(((x >= 0) & (x < math.inf)).all()):
            what = "NaN or infinite" if not bool(torch.isfinite(x).all()) else "negative"
            raise ValueError(f"ImpactAudio: {name} holds {what} values; it must be finite and >= 0")

    def synthesize(self, impulse: torch.Tensor, partner: torch.Tensor, scrape: torch.Tensor,
                   material: torch.Tensor, distance: torch.Tensor) -> torch.Tensor:
        """One step of audio [N, T] from impulse, partner, scrape [N, C, S], material, distance [N, C].

        Advances the per-env tail (the ring-out carried into the next step).
        """
        self._check("impact impulse", impulse)
        self._check("scrape", scrape)
        self._check("mic distance", distance)
        n, _, s = impulse.shape
        device = impulse.device
        basis, powers, tri, z = self._bank(s, device)
        self._ensure_tail(n, device)
        window = self.samples_per_step // s

        if not bool(impulse.any()) and float(self._tail.abs().max()) < _SILENT_TAIL:
            # Nothing rings (the common step): skip the modal bank.
            self._tail.zero_()
            audio = torch.zeros(n, self.samples_per_step, device=device)
        else:
            audio = self._ring(impulse, partner, material, distance, basis, powers, tri, z, window)
        return self._add_floor(self._add_scrape(audio, scrape, distance, window))

    def _ring(self, impulse, partner, material, distance, basis, powers, tri, z, window) -> torch.Tensor:
        """The modal part of the step's audio [N, T]; advances the tail."""
        n, _, s = impulse.shape
        amp = self.gain * impulse / distance.clamp_min(self.min_distance)[..., None]  # [N, C, S]
        # Excitation of every mode in every substep, E [N, M, S].
        onehot = torch.nn.functional.one_hot(material.long(), self.num_materials).to(amp.dtype)  # [N, C, B]
        own = torch.einsum("ncs,ncb->nbs", amp, onehot)  # [N, materials, S]
        table = (amp * (partner == _PARTNER_TABLE)).sum(1)  # [N, S]
        robot = (amp * (partner == _PARTNER_ROBOT)).sum(1)
        per_body = torch.cat([own, table[:, None], robot[:, None]], dim=1)  # [N, B, S]
        excitation = (per_body[:, :, None, :] * self._mode_gain[None, :, :, None]).reshape(n, -1, s)

        amps = torch.einsum("nmj,msj->nms", excitation.to(torch.complex64), tri) + self._tail[..., None] * powers
        self._tail = amps[..., -1] * z
        return torch.einsum("nms,mw->nsw", amps, basis).imag.reshape(n, s * window)

    def _add_scrape(self, audio: torch.Tensor, scrape: torch.Tensor, distance: torch.Tensor,
                    window: int) -> torch.Tensor:
        """Add band-limited noise of amplitude scrape_gain * scrape / r, constant within a substep."""
        if self.scrape_gain == 0 or not bool(scrape.any()):
            return audio
        n, c, _ = scrape.shape
        taps = self._fir.shape[-1]
        white = self._noise((n * c, 1, self.samples_per_step + taps - 1), audio.device)
        band = torch.nn.functional.conv1d(white, self._fir).view(n, c, self.samples_per_step)
        level = self.scrape_gain * scrape / distance.clamp_min(self.min_distance)[..., None]  # [N, C, S]
        return audio + (band * level.repeat_interleave(window, dim=-1)).sum(1)

    def _add_floor(self, audio: torch.Tensor) -> torch.Tensor:
        """Add the microphone's white noise at noise_floor_dbfs."""
        if self.noise_std == 0:
            return audio
        return audio + self.noise_std * self._noise(tuple(audio.shape), audio.device)

    def silence(self, batch: int, device: torch.device) -> torch.Tensor:
        """Audio of a step in which nothing sounds, [batch, T]: the floor noise only."""
        return self._add_floor(torch.zeros(batch, self.samples_per_step, device=device))

    # -- TorchRL hooks -----------------------------------------------------------------------
    def _inputs(self, td: TensorDictBase) -> list[torch.Tensor]:
        return [td.get(key) for key in self.in_keys]

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        audio = self.synthesize(*self._inputs(next_tensordict))
        next_tensordict.set(self.out_keys[0], audio)
        return next_tensordict

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        impulse = tensordict_reset.get(self.in_keys[0])
        n, device = impulse.shape[0], impulse.device
        self._ensure_tail(n, device)
        reset = reset_mask(self, tensordict, n, device)
        self._tail = self._tail.masked_fill(reset[:, None], 0)
        tensordict_reset.set(self.out_keys[0], self.silence(n, device))
        return tensordict_reset

    def transform_observation_spec(self, observation_spec: TensorSpec) -> TensorSpec:
        ref = observation_spec[self.in_keys[0]]
        batch = ref.shape[:-2]
        observation_spec[self.out_keys[0]] = Unbounded(
            shape=(*batch, self.samples_per_step), dtype=torch.float32, device=ref.device)
        return observation_spec

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """Synthesise ``audio`` for a tensordict holding the impulse keys (outside an env)."""
        tensordict.set(self.out_keys[0], self.synthesize(*self._inputs(tensordict)))
        return tensordict
