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
``z = exp(lambda * window)``, ``lambda = -d + 2 pi i f``, and the waveform is
``Im(A_s * exp(lambda t))`` inside each window (sine phase: a mode starts at zero). Both, and the
ring-out at the step's end (the per-env ``tail``, carried into later steps and cleared only for the
envs being reset), are linear in the excitation and the tail: one precomputed real matrix
(:func:`step_matrix`) makes a step's audio and next tail in one product, vectorised over envs.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from tensordict import TensorDictBase
from tensordict.utils import NestedKey
from torchrl.data import TensorSpec, Unbounded
from torchrl.envs.transforms import Transform
from torchrl.envs.transforms.utils import _get_reset

from iscm_torchrl.materials import MATERIALS, get_material
from iscm_torchrl.scene import SceneSettings

from ._backend import backend, namespace, view

__all__ = ["ImpactAudio", "IMPULSE_KEYS"]

# in_keys, in this order: impact impulse [N, C, S] (N*s), partner [N, C, S] (int), scrape [N, C, S]
# (W), material id [N, C] (int), microphone distance [N, C] (m).
# Below this mode amplitude (-120 dBFS) a tail is inaudible and is dropped. The tail's level is
# its largest |Re| or |Im|, at least 1/sqrt(2) of the largest mode amplitude.
_SILENT_TAIL = 1e-6 / math.sqrt(2)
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
        cube_size: edge length (m) that sets the cubes' mode frequencies (default: the PushOut scene's).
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
        cube_size: float = SceneSettings.cube_size,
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

        # The mode bank: K modes of every material (as a cube), then the table's and the robot's:
        # B bodies, M = B * K modes, mode m = b * K + k.
        nyquist_guard = 0.45 * self.sample_rate
        bodies = list(MATERIALS) + [get_material(table_material), get_material(robot_material)]
        sizes = [cube_size] * len(MATERIALS) + [table_size, robot_size]
        freq = torch.tensor([b.mode_frequencies(size) for b, size in zip(bodies, sizes)], dtype=torch.float64)
        decay = math.pi * freq * torch.tensor([b.loss_factor for b in bodies], dtype=torch.float64)[:, None]  # 1/s
        # Modes above 0.45 * sample_rate would alias: they are silent.
        self._mode_gain = torch.tensor([b.mode_gains for b in bodies], dtype=torch.float64) * (freq < nyquist_guard)
        self.register_buffer("_lambda", (-decay + 2j * math.pi * freq).flatten().to(torch.complex64))  # [M], 1/s
        # Which bodies an impact on a cube of material i with partner p excites, [materials * 4, B]:
        # row 4 i + p is the cube's own body, plus the table (p = 1) or the robot (p = 2).
        n_bodies = len(bodies)
        excites = torch.zeros(len(MATERIALS), 4, n_bodies)
        excites[torch.arange(len(MATERIALS)), :, torch.arange(len(MATERIALS))] = 1.0
        excites[:, _PARTNER_TABLE, n_bodies - 2] = 1.0
        excites[:, _PARTNER_ROBOT, n_bodies - 1] = 1.0
        self.register_buffer("_excites", excites.reshape(-1, n_bodies))
        # The ring-out: each mode's complex amplitude as (Re, Im), [N, 2M] float32.
        self.register_buffer("_tail", torch.zeros(0, 2 * self._lambda.numel()))
        self._tail_level = 0.0  # largest |Re| or |Im| of the tail, to skip silent steps without touching it
        self._map_cache: tuple | None = None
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

    # -- state -------------------------------------------------------------------------------
    def _step_arrays(self, substeps: int, device: torch.device, xp) -> tuple:
        """The step's linear map (:func:`step_matrix`, built in float64) for ``substeps`` windows,
        the body table and the scrape noise loop's T-sample windows [offsets, T] (a strided view),
        as ``xp`` arrays on ``device``; cached."""
        key = (substeps, device, xp)
        if self._map_cache is None or self._map_cache[0] != key:
            if self.samples_per_step % substeps:
                raise ValueError(f"{self.samples_per_step} samples per step do not split into {substeps} substeps")
            weight = step_matrix(self._lambda.to(torch.complex128), self._mode_gain, substeps,
                                 self.samples_per_step // substeps, self.sample_rate)
            windows = self._scrape_loop.to(device).unfold(0, self.samples_per_step, 1)
            self._map_cache = (key, *(view(t, xp) for t in (weight.to(device), self._excites.to(device), windows)))
        return self._map_cache[1:]

    def _rng(self, device: torch.device) -> torch.Generator:
        if self._generator is None or self._generator.device != device:
            self._generator = torch.Generator(device=device).manual_seed(self.seed)
        return self._generator

    def _level(self) -> float:
        """The tail's largest |Re| or |Im| (0 for no envs)."""
        return float(self._tail.abs().amax()) if self._tail.numel() else 0.0

    def _ensure_tail(self, batch: int, device: torch.device) -> None:
        if self._tail.shape[0] != batch or self._tail.device != device:
            self._tail = torch.zeros(batch, 2 * self._lambda.numel(), device=device)
            self._tail_level = 0.0

    # -- synthesis -----------------------------------------------------------------------------
    @staticmethod
    def _check(xp, name: str, x) -> float:
        """``x``'s largest value; ValueError unless every value is finite and >= 0."""
        low, high = float(x.min()), float(x.max())
        if not (low >= 0 and high < math.inf):  # NaN fails both
            what = "NaN or infinite" if not bool(xp.isfinite(x).all()) else "negative"
            raise ValueError(f"ImpactAudio: {name} holds {what} values; it must be finite and >= 0")
        return high

    def synthesize(self, impulse: torch.Tensor, partner: torch.Tensor, scrape: torch.Tensor,
                   material: torch.Tensor, distance: torch.Tensor) -> torch.Tensor:
        """One step of audio [*B, T] from impulse, partner, scrape [*B, C, S], material, distance [*B, C].

        Any batch shape ``B`` (flattened inside: the tail is kept per env, [prod(B), 2M]).
        Advances the per-env tail (the ring-out carried into the next step).
        """
        batch, (c, s) = impulse.shape[:-2], impulse.shape[-2:]
        if batch.numel() == 0:
            return torch.zeros(*batch, self.samples_per_step, device=impulse.device)
        if len(batch) != 1:
            impulse, partner, scrape = (x.reshape(-1, c, s) for x in (impulse, partner, scrape))
            material, distance = material.reshape(-1, c), distance.reshape(-1, c)
        return self._synthesize(impulse, partner, scrape, material, distance).reshape(*batch, -1)

    def _synthesize(self, impulse, partner, scrape, material, distance) -> torch.Tensor:
        xp = namespace(impulse)
        impulse_a, scrape_a, distance_a = (view(x.float(), xp) for x in (impulse, scrape, distance))
        loudest = self._check(xp, "impact impulse", impulse_a)
        scrape_max = self._check(xp, "scrape", scrape_a)
        self._check(xp, "mic distance", distance_a)
        part, mat = view(partner, xp), view(material.long(), xp)
        if int(part.min()) < 0 or int(part.max()) > 3:
            raise ValueError("ImpactAudio: impact partner ids must be 0 (none), 1 (table), 2 (robot) or 3 (cube)")
        if int(mat.min()) < 0 or int(mat.max()) >= len(MATERIALS):
            raise ValueError(f"ImpactAudio: material ids must be in [0, {len(MATERIALS)}), "
                             "rows of iscm_torchrl.materials.MATERIALS")
        n, c, s = impulse.shape
        device = impulse.device
        weight, excites, windows = self._step_arrays(s, device, xp)
        self._ensure_tail(n, device)
        ringing = loudest > 0 or self._tail_level >= _SILENT_TAIL
        # Independent noise per cube adds in power: at most sqrt(C) times the loudest cube's level,
        # itself at most gain * scrape_max / min_distance. Creeping contacts 20 dB under the floor
        # are inaudible: their noise is skipped (the bound skips most without computing a level).
        audible = _INAUDIBLE * self.noise_std
        # (The bound gets 0.1% of slack: the level is computed in float32.)
        scraping = self.scrape_gain > 0 and scrape_max > 0 and \
            self.scrape_gain * scrape_max * math.sqrt(c) / self.min_distance * 1.001 >= audible
        audio = self.silence(n, device)
        out = view(audio, xp)
        if not ringing and self._tail_level:
            self._tail.zero_()
            self._tail_level = 0.0
        if not (ringing or scraping):  # the common step: the floor only
            return audio
        distance_a = distance_a.clip(self.min_distance, None)[..., None]  # [N, C, 1], m
        if ringing:
            tail = view(self._tail, xp)
            if loudest > 0:
                # Excitation of every body in every window, [N, S, B]: each cube's impulse at 1/r
                # on its own body and its partner's (table, robot).
                amp = impulse_a * (self.gain / distance_a)  # [N, C, S]
                bodies = excites[mat[..., None] * 4 + part]  # [N, C, S, B]
                excitation = (bodies * amp[..., None]).sum(1).reshape(n, -1)
                ring = xp.concatenate([excitation, tail], -1) @ weight  # [N, T + 2M]
            else:  # a ring-out only: the tail's rows of the map
                ring = tail @ weight[-tail.shape[1]:]
            out += ring[:, :self.samples_per_step]
            tail[...] = ring[:, self.samples_per_step:]
            self._tail_level = float(abs(tail).max())
        if scraping:
            # One noise stream at the root-sum-square level of the cubes'.
            level = (((scrape_a / distance_a) ** 2).sum(1) ** 0.5) * self.scrape_gain  # [N, S]
            if float(level.max()) >= audible:
                out += self._scrape_noise(level, windows, xp)
        return audio

    def _scrape_noise(self, level, windows, xp):
        """Band-limited noise [N, T] with amplitude ``level`` [N, S] (an ``xp`` array), constant
        within a window. Each env reads the precomputed 1-4 kHz noise loop (``windows``: its every
        T-sample stretch) from its own random offset."""
        n, s = level.shape
        device = self._tail.device
        start = torch.randint(windows.shape[0] - 1, (n,), generator=self._rng(device), device=device)
        band = windows[view(start, xp)].reshape(n, s, -1)  # [N, S, W]
        return (band * level[..., None]).reshape(n, self.samples_per_step)

    def silence(self, batch: int, device: torch.device) -> torch.Tensor:
        """Audio of a step in which nothing sounds, [batch, T]: the floor noise only."""
        if not self.noise_std:
            return torch.zeros(batch, self.samples_per_step, device=device)
        audio = torch.randn(batch, self.samples_per_step, generator=self._rng(device), device=device)
        samples = view(audio, backend(batch, device))
        samples *= self.noise_std
        return audio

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
        self._tail_level = self._level()
        tensordict_reset.set(self.out_keys[0], self.silence(n, device).reshape(*batch, -1))
        return tensordict_reset

    def _load_from_state_dict(self, state_dict, prefix, local_metadata, strict, missing_keys, unexpected_keys,
                              error_msgs) -> None:
        # The tail's size is the env batch, unknown at construction: take the saved one.
        tail = state_dict.get(prefix + "_tail")
        if tail is not None:
            if tail.dtype != torch.float32 or tail.ndim != 2 or tail.shape[1] != 2 * self._lambda.numel():
                raise ValueError(f"ImpactAudio: the saved tail is {tail.dtype} {tuple(tail.shape)}; this version keeps "
                                 f"float32 [envs, {2 * self._lambda.numel()}] (Re, Im of each mode)")
            self._tail = torch.zeros_like(tail, device=self._tail.device)
        super()._load_from_state_dict(state_dict, prefix, local_metadata, strict, missing_keys, unexpected_keys,
                                      error_msgs)
        self._tail_level = self._level()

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


def step_matrix(lam: torch.Tensor, mode_gain: torch.Tensor, substeps: int, window: int,
                sample_rate: int) -> torch.Tensor:
    """One step of ``substeps`` windows of ``window`` samples as one real matrix, for modes ``lam`` [M].

    With ``z = exp(lam * window / sr)`` and ``E_j`` the excitation of window ``j``, the complex
    amplitude of mode ``m`` at window ``s``'s start is ``A_s = sum_{j<=s} E_j z^(s-j) + tail z^s``,
    the waveform ``Im(A_s exp(lam t))`` and the next tail ``sum_j E_j z^(S-j) + tail z^S``. All are
    linear in the excitation and the tail, so ``[excitation, tail] @ matrix = [audio, next tail]``:
    excitation [N, S * B] (window-major, per body: a body's K modes share its excitation, weighted
    by ``mode_gain`` [B, K]), tail [N, 2M] (Re, Im of each mode), audio [N, S * window].
    Returns float32 [S * B + 2M, S * window + 2M].
    """
    bodies, k = mode_gain.shape
    m = lam.numel()
    s = torch.arange(substeps)
    t = torch.arange(window, dtype=torch.float64) / sample_rate
    basis = torch.exp(lam[:, None] * t)  # [M, W]
    z = torch.exp(lam * window / sample_rate)  # [M]
    lag = s[:, None] - s[None, :]  # [S(s), S(j)]
    tri = torch.where(lag >= 0, z[:, None, None] ** lag.clamp_min(0), 0)  # [M, S(s), S(j)]
    gain = mode_gain.reshape(m).to(lam.dtype)
    # Audio from the excitation: [(j, b), (s, w)] = sum_k gain Im(z^(s-j) exp(lam w)), j <= s.
    ring = torch.einsum("m,msj,mw->jmsw", gain, tri, basis).imag.reshape(substeps, bodies, k, -1).sum(2)
    # Next tail from the excitation: [(j, b), m] = gain z^(S-j) where mode m is body b's.
    own = torch.zeros(bodies, m, dtype=lam.dtype)
    own[torch.arange(m) // k, torch.arange(m)] = gain
    carry_e = own[None] * (z[None, :] ** (substeps - s)[:, None])[:, None]  # [S(j), B, M]
    # From the tail: Im(tail c) = Re(tail) Im(c) + Im(tail) Re(c) with c = z^s exp(lam w), and
    # the next tail is tail z^S.
    c = torch.einsum("ms,mw->msw", z[:, None] ** s, basis).reshape(m, -1)
    q = z ** substeps
    carry_t = torch.zeros(m, 2, m, 2, dtype=torch.float64)
    idx = torch.arange(m)
    carry_t[idx, 0, idx, 0], carry_t[idx, 0, idx, 1] = q.real, q.imag
    carry_t[idx, 1, idx, 0], carry_t[idx, 1, idx, 1] = -q.imag, q.real
    top = torch.cat([ring.reshape(substeps * bodies, -1),
                     torch.view_as_real(carry_e).reshape(substeps * bodies, -1)], 1)
    bottom = torch.cat([torch.stack([c.imag, c.real], 1).reshape(2 * m, -1), carry_t.reshape(2 * m, 2 * m)], 1)
    return torch.cat([top, bottom]).to(torch.float32)
