"""The sound transforms' documented constants, each against a value computed independently.

README "## Sound" and the transforms' docstrings fix absolute numbers: an impact of J N*s at r m
rings each mode at 0.2 * J / r full scale times the mode's gain, from the start of its substep's
10 ms window, in sine phase, decaying at d = pi * f * eta; sliding adds 1-4 kHz noise of
2e-3 * scrape / r; the microphone floor is -60 dBFS; the spectrogram maps a 60 dB range starting
12 dB above the floor's expected bin power (n_fft 62, hop 25, Hann) to [-1, 1]; a sound event is
a 5 ms frame 10 dB above the floor. The tests in tests/transforms/test_audio.py check shapes and ratios;
these check the levels, rates and edges themselves, by hand-computed values or by fits (numpy),
at tolerances far tighter than the constants' plausible mistakes (a gain 4x off, a decay 1.4x
off, a margin 3 dB off).
"""

import math

import numpy as np
import pytest
import torch

from iscm_torchrl.materials import get_material, material_id
from iscm_torchrl.transforms import ImpactAudio, SoundEvent, Spectrogram

SR, T, S = 16000, 800, 5  # 16 kHz, 20 Hz control: 800 samples a step, 5 substeps
W = T // S  # 160 samples = 10 ms: one substep's window
GAIN, SCRAPE_GAIN, FLOOR_DBFS, MIN_DISTANCE = 0.2, 2e-3, -60.0, 0.1  # README / docstring values
CUBE, TABLE, ROBOT = 0.045, 0.5, 0.1  # resonant sizes (m): the cube (a 4.5 cm one, set), the table, the robot
PARTNER_BODY = {0: None, 1: ("table", TABLE), 2: ("robot", ROBOT), 3: None}  # 3: cube-cube, own modes


# -- the documented model, written out independently of the transform -----------------------------
def documented_modes(name, size):
    """(f Hz, d 1/s, gain) of each audible mode of a body: f_k = ratio_k * c / (2 L) / 32,
    d = pi * f * eta (materials.py); modes at or above 0.45 * SR are silent (no aliasing)."""
    mat = get_material(name)
    f1 = mat.wave_speed / (2.0 * size) / 32.0
    return [(r * f1, math.pi * r * f1 * mat.loss_factor, g)
            for r, g in zip(mat.mode_ratios, mat.mode_gains) if r * f1 < 0.45 * SR]


def reference_audio(impacts, samples):
    """The documented waveform, float64 [samples]: each impact (J, r, material, partner, substep)
    rings gain * J / max(r, 0.1) * g_k * exp(-d_k tau) * sin(2 pi f_k tau), tau from its window start."""
    n = np.arange(samples)
    y = np.zeros(samples)
    for j, r, material, partner, substep in impacts:
        tau = (n - substep * W) / SR
        on = tau >= 0
        bodies = [(material, CUBE)] + ([PARTNER_BODY[partner]] if PARTNER_BODY[partner] else [])
        for name, size in bodies:
            for f, d, g in documented_modes(name, size):
                y[on] += GAIN * j / max(r, MIN_DISTANCE) * g * np.exp(-d * tau[on]) * np.sin(2 * np.pi * f * tau[on])
    return y


def synthesize(impacts, steps, noise_floor_dbfs=None, seed=0, scrape=0.0):
    """ImpactAudio's output for one env holding one cube per impact, impacts in the first step, [steps * T]."""
    c = len(impacts)
    imp, part = torch.zeros(1, c, S), torch.zeros(1, c, S, dtype=torch.long)
    mat, dist = torch.zeros(1, c, dtype=torch.long), torch.zeros(1, c)
    for i, (j, r, material, partner, substep) in enumerate(impacts):
        imp[0, i, substep], part[0, i, substep] = j, partner
        mat[0, i], dist[0, i] = material_id(material), r
    audio = ImpactAudio(SR, 20, noise_floor_dbfs=noise_floor_dbfs, seed=seed, cube_size=CUBE)
    scr = torch.full((1, c, S), float(scrape))
    out = [audio.synthesize(imp, part, scr, mat, dist)]
    out += [audio.synthesize(torch.zeros_like(imp), part, scr, mat, dist) for _ in range(steps - 1)]
    return torch.cat(out, -1)[0].double().numpy()


def fit_damped_modes(y, modes):
    """Fit y[n] = sum_k Im(A_k p_k^n) with ``modes`` damped sines by the matrix pencil method (SVD of
    the Hankel matrix, rank 2 * modes: robust where plain linear prediction is not), then the
    complex amplitudes by least squares. Returns frequency (Hz), decay rate (1/s) and A_k (complex,
    at n = 0), sorted by frequency."""
    lag = len(y) // 3
    hankel = np.lib.stride_tricks.sliding_window_view(y, lag + 1)  # [n - lag, lag + 1]
    v = np.linalg.svd(hankel, full_matrices=False)[2][:2 * modes].T  # signal subspace [lag + 1, 2 modes]
    poles = np.linalg.eigvals(np.linalg.pinv(v[:-1]) @ v[1:])
    poles = poles[poles.imag > 0]
    assert len(poles) == modes, poles
    poles = poles[np.argsort(np.angle(poles))]
    both = np.r_[poles, poles.conj()]
    vander = both[None, :] ** np.arange(len(y))[:, None]
    c = np.linalg.lstsq(vander, y.astype(complex), rcond=None)[0][:modes]
    # Im(A p^n) = (A p^n - conj(A) conj(p)^n) / 2i: the coefficient of p^n is A / 2i.
    return np.angle(poles) * SR / (2 * np.pi), -np.log(np.abs(poles)) * SR, 2j * c


# -- ImpactAudio ------------------------------------------------------------------------------------
@pytest.mark.parametrize("material", ["wood", "metal", "ceramic"])
@pytest.mark.parametrize("partner", [0, 1, 2, 3])
@pytest.mark.parametrize("substep", [0, 3])
def test_waveform_is_0p2_J_over_r_times_mode_gain_damped_sines_from_the_window_start(material, partner, substep):
    """An impact of J at r rings sum_k 0.2 J / r g_k e^(-pi f_k eta tau) sin(2 pi f_k tau) from its 10 ms window's
    start.

    Sample by sample against the documented model written out in numpy, over the impact's step and
    two steps of ring-out; the partner adds the table's (hard wood, 0.5 m) or the robot's
    (aluminium, 0.1 m) modes at the same level; a cube-cube impact (3) rings the cube's own modes.
    """
    impacts = [(0.37, 0.6, material, partner, substep)]
    y, ref = synthesize(impacts, steps=3), reference_audio(impacts, 3 * T)
    peak = np.abs(ref).max()
    assert peak > 0.05
    assert np.abs(y - ref).max() < 1e-4 * peak
    assert np.all(y[:substep * W] == 0) and y[substep * W] == 0  # silent before the onset, sine phase at it


def test_two_cubes_add_and_the_microphone_distance_clamps_at_0p1_m():
    """Two cubes' impacts add linearly, each at 0.2 J / max(r, 0.1 m): a cube at 5 cm is heard as at 10 cm."""
    impacts = [(0.8, 0.05, "wood", 1, 1), (0.25, 1.7, "metal", 2, 4)]
    y, ref = synthesize(impacts, steps=2), reference_audio(impacts, 2 * T)
    assert np.abs(y - ref).max() < 1e-4 * np.abs(ref).max()
    near = synthesize([(0.8, 0.05, "wood", 0, 0)], steps=1)
    assert np.abs(near).max() == pytest.approx(np.abs(reference_audio([(0.8, 0.1, "wood", 0, 0)], T)).max(), rel=1e-4)


@pytest.mark.parametrize("material", ["wood", "metal", "ceramic"])
def test_fitted_modes_have_frequency_c_over_2L_over_32_decay_pi_f_eta_and_amplitude_0p2_J_over_r_g(material):
    """A fit of one struck cube's damped sines: each mode's decay rate is pi f eta (1%), its amplitude 0.2 J / r g_k
    (1%), sine phase.

    The fit knows only the number of audible modes (2: the third and fourth of every cube lie above
    0.45 * 16 kHz) and reads frequency, decay and complex amplitude off the waveform.
    """
    j, r = 0.5, 0.8
    y = synthesize([(j, r, material, 0, 0)], steps=1)
    freq, decay, amp = fit_damped_modes(y[:400], 2)
    mat = get_material(material)
    f1 = mat.wave_speed / (2 * CUBE) / 32
    for k in range(2):
        f = mat.mode_ratios[k] * f1
        assert freq[k] == pytest.approx(f, rel=1e-3)
        assert decay[k] == pytest.approx(math.pi * f * mat.loss_factor, rel=0.01)
        assert abs(amp[k]) == pytest.approx(GAIN * j / r * mat.mode_gains[k], rel=0.01)
        assert abs(np.angle(amp[k])) < 0.01  # Im(A e^(lambda t)) with A real > 0: a sine, zero at the onset


@pytest.mark.parametrize("partner, name, size", [(1, "table", TABLE), (2, "robot", ROBOT)])
def test_partner_modes_decay_at_pi_f_eta_of_hard_wood_and_aluminium(partner, name, size):
    """The partner's own ring (on_partner - alone, by linearity) decays at pi f eta of the table (eta 0.1) or robot
    (0.014)."""
    on = synthesize([(0.5, 0.8, "wood", partner, 0)], steps=1)
    alone = synthesize([(0.5, 0.8, "wood", 0, 0)], steps=1)
    modes = documented_modes(name, size)
    assert len(modes) == 4
    freq, decay, amp = fit_damped_modes(on - alone, 4)
    for k, (f, d, g) in enumerate(modes):
        assert freq[k] == pytest.approx(f, rel=1e-3)
        assert decay[k] == pytest.approx(d, rel=0.01)
        assert abs(amp[k]) == pytest.approx(GAIN * 0.5 / 0.8 * g, rel=0.01)


def _interpolated_peaks(y):
    """Positive local maxima of y as (sample position, value), refined by a parabola through 3 samples."""
    i = np.flatnonzero((y[1:-1] > y[:-2]) & (y[1:-1] >= y[2:]) & (y[1:-1] > 0)) + 1
    a, b, c = y[i - 1], y[i], y[i + 1]
    curv = a - 2 * b + c
    return i + 0.5 * (a - c) / curv, b - (a - c) ** 2 / (8 * curv)


@pytest.mark.parametrize("material, eta, t40", [("metal", 0.006, 0.14), ("ceramic", 0.04, 0.020), ("wood", 0.1, 0.011)])
def test_fundamental_falls_40_db_in_the_documented_time(material, eta, t40):
    """The fundamental's peaks fall 40 dB in ln(100) / (pi f eta): metal 0.14 s, ceramic 20 ms, wood 11 ms.

    A straight-line fit of ln(peak amplitude) against time, once the second mode is under 1% of the
    fundamental, over the following 40 dB: slope -d with d = pi f1 eta within 2%, ln(100) / d the
    README's ring time within 5% (its values are rounded to 2 figures).
    """
    assert get_material(material).loss_factor == eta
    (f1, d1, g1), (_, d2, g2) = documented_modes(material, CUBE)[:2]
    start = math.log(g2 / g1 / 0.01) / (d2 - d1)  # s: mode 2 below 1% of mode 1
    stop = start + math.log(100) / d1
    y = synthesize([(1.0, 0.5, material, 0, 0)], steps=math.ceil(stop * SR / T) + 1)
    pos, val = _interpolated_peaks(y)
    t = pos / SR
    keep = (t >= start) & (t <= stop)
    assert keep.sum() > 10
    slope = np.polyfit(t[keep], np.log(val[keep]), 1)[0]
    assert -slope == pytest.approx(math.pi * f1 * eta, rel=0.02)
    assert math.log(100) / -slope == pytest.approx(t40, rel=0.05)


def test_microphone_floor_is_white_noise_at_minus_60_dbfs_rms():
    """With no impact the audio is the -60 dBFS floor: RMS 1e-3 full scale (1%), zero mean, a flat spectrum."""
    audio = ImpactAudio(SR, 20, seed=3, cube_size=CUBE)
    zeros = torch.zeros(64, 1, S)
    y = audio.synthesize(zeros, zeros.long(), zeros, torch.zeros(64, 1, dtype=torch.long), torch.ones(64, 1))
    y = y.double().numpy()
    assert np.sqrt(np.mean(y ** 2)) == pytest.approx(10 ** (FLOOR_DBFS / 20), rel=0.01)
    assert abs(y.mean()) < 5 * 10 ** (FLOOR_DBFS / 20) / math.sqrt(y.size)  # 5 standard errors
    p = (np.abs(np.fft.rfft(y, axis=-1)) ** 2).mean(0)
    assert p[1:200].sum() / p[200:400].sum() == pytest.approx(1.0, rel=0.05)


def test_scrape_noise_rms_is_2e_3_scrape_over_r_in_1_to_4_khz():
    """Sliding adds band-limited noise of RMS 2e-3 * scrape / r (3%, over 256 envs), its power in 1-4 kHz."""
    n, scrape, r = 256, 4.0, 0.5
    audio = ImpactAudio(SR, 20, noise_floor_dbfs=None, seed=2, cube_size=CUBE)
    zeros = torch.zeros(n, 1, S)
    y = audio.synthesize(zeros, zeros.long(), torch.full((n, 1, S), scrape), torch.zeros(n, 1, dtype=torch.long),
                         torch.full((n, 1), r)).double().numpy()
    assert np.sqrt(np.mean(y ** 2)) == pytest.approx(SCRAPE_GAIN * scrape / r, rel=0.03)
    p = (np.abs(np.fft.rfft(y, axis=-1)) ** 2).mean(0)
    f = np.fft.rfftfreq(T, 1 / SR)
    assert p[(f >= 1000) & (f <= 4000)].sum() / p.sum() > 0.8
    assert p[(f < 300) | (f > 5500)].sum() / p.sum() < 0.05


# -- Spectrogram ----------------------------------------------------------------------------------------
HANN_SUM, HANN_SQ_SUM = 31.0, 23.25  # periodic Hann of 62: sum w = N / 2, sum w^2 = 3 N / 8
# The lower edge: the floor's expected bin power, sigma^2 sum w^2, plus 12 dB.
LOW_DB = 10 * math.log10(10 ** (FLOOR_DBFS / 10) * HANN_SQ_SUM) + 12.0  # -34.34 dB
INSIDE = slice(2, 31)  # frames 2..30 (centred on 25 t, 62 samples): wholly inside the 800 samples


def _reading(power_db, edge_db=LOW_DB):
    return float(np.clip(2 * (power_db - edge_db) / 60.0 - 1, -1, 1))


def _tone(k, above_edge_db, phase=0.3):
    """A sine at bin k's centre (k * 16000 / 62 Hz) whose bin power |X_k|^2 = (A * sum w / 2)^2 sits
    ``above_edge_db`` over the lower edge."""
    power = 10 ** ((LOW_DB + above_edge_db) / 10)
    amp = 2 * math.sqrt(power) / HANN_SUM
    n = torch.arange(T, dtype=torch.float64)
    return (amp * torch.sin(2 * math.pi * k * n / 62 + phase)).float()[None]


@pytest.mark.parametrize("above", [1.0, 15.0, 30.0, 45.0, 59.0, 60.0])
def test_spectrogram_maps_bin_power_linearly_in_db_from_12_db_over_the_floor_to_60_db_higher(above):
    """A bin-centred tone of bin power P reads 2 (10 log10 P - edge) / 60 - 1, edge = 10 log10(1e-6 * 23.25) + 12 dB.

    So a tone at the range's top reads +1 and 1 dB over the edge reads -29/30; the neighbouring bins
    hold a quarter of the power (-6.02 dB: Hann's |W(1)| / W(0) = 1/2), the others nothing (-1).
    """
    k = 8
    out = Spectrogram()._apply_transform(_tone(k, above))[0, 0][:, INSIDE].double()
    assert out[k].numpy() == pytest.approx(_reading(LOW_DB + above), abs=1e-3)
    quarter = _reading(LOW_DB + above - 10 * math.log10(4))
    assert out[[k - 1, k + 1]].numpy() == pytest.approx(quarter, abs=1e-3)
    others = [b for b in range(32) if abs(b - k) > 1]
    assert (out[others] == -1).all()


def test_spectrogram_clips_below_the_edge_to_exactly_minus_one_and_above_the_top_to_one():
    """A tone 1 dB under the lower edge reads exactly -1 (silence), one 3 dB over the top exactly +1."""
    spec = Spectrogram()
    assert (spec._apply_transform(_tone(8, -1.0))[0, 0][:, INSIDE] == -1).all()
    assert (spec._apply_transform(_tone(8, 63.0))[0, 0][8, INSIDE] == 1).all()
    assert (spec._apply_transform(torch.zeros(1, T)) == -1).all()


def test_spectrogram_dc_bin_has_4_db_more_margin():
    """A constant c has DC bin power (31 c)^2; the real DC bin's edge is 4 dB above the complex bins'."""
    power_db = LOW_DB + 4.0 + 20.0
    c = math.sqrt(10 ** (power_db / 10)) / HANN_SUM
    out = Spectrogram()._apply_transform(torch.full((1, T), c))[0, 0][0, INSIDE].double().numpy()
    assert out == pytest.approx(_reading(power_db, LOW_DB + 4.0), abs=1e-3)


def test_spectrogram_frames_are_hann_windows_centred_every_25_samples():
    """A click at sample 400 is seen by frames 15, 16, 17 (centred on 375, 400, 425) with power a^2 w[n]^2, w the
    periodic Hann.

    Frame t covers samples 25 t - 31 .. 25 t + 30, so the click sits at window index 56, 31 (w = 1)
    and 6 (w = 0.0896, 21 dB down): every complex bin reads the same; all other frames read -1.
    """
    power_db = LOW_DB + 40.0
    x = torch.zeros(1, T)
    x[0, 400] = math.sqrt(10 ** (power_db / 10))
    out = Spectrogram()._apply_transform(x)[0, 0].double().numpy()
    hann = lambda i: 0.5 - 0.5 * math.cos(2 * math.pi * i / 62)  # noqa: E731
    for frame, index in [(15, 56), (16, 31), (17, 6)]:
        expect = _reading(power_db + 20 * math.log10(hann(index)))
        assert out[1:31, frame] == pytest.approx(expect, abs=1e-3), frame
    assert (np.delete(out, [15, 16, 17], axis=1) == -1).all()


# -- SoundEvent -------------------------------------------------------------------------------------------
def _burst(level_db, floor_db=FLOOR_DBFS, start=400, length=80, n=1):
    """A +-a square burst (mean power exactly a^2) ``level_db`` over the floor, in samples [start, start + length)."""
    x = torch.zeros(n, T, dtype=torch.float64)
    a = 10 ** ((floor_db + level_db) / 20)
    x[:, start:start + length] = a * torch.tensor([1.0, -1.0]).repeat(length // 2)
    return x


@pytest.mark.parametrize("floor", [-60.0, -50.0])
def test_sound_event_fires_exactly_when_a_5_ms_frame_is_over_10_db_above_the_floor(floor):
    """A 5 ms frame of mean power 10.2 dB over the floor is a sound event, 9.8 dB is not (noise-free)."""
    event = SoundEvent(noise_floor_dbfs=floor)
    assert event.threshold_dbfs == pytest.approx(floor + 10.0, abs=1e-9)
    for level, fires in [(9.0, False), (9.8, False), (10.2, True), (11.0, True)]:
        assert bool(event._apply_transform(_burst(level, floor).float())[0, 0]) is fires, level


def test_sound_event_over_the_noise_fires_at_11_db_not_at_9_db():
    """Over the -60 dBFS floor (64 seeded envs): a frame 11 dB above the floor fires, 9 dB does not.

    The burst's power is set so the frame's expected total (burst plus floor) is at that level.
    """
    event = SoundEvent()
    sigma = 10 ** (FLOOR_DBFS / 20)
    noise = torch.randn(64, T, generator=torch.Generator().manual_seed(0), dtype=torch.float64) * sigma
    for level, fires in [(11.0, True), (9.0, False)]:
        burst_db = 10 * math.log10(10 ** (level / 10) - 1)  # the burst's own level: total minus the floor
        out = event._apply_transform((noise + _burst(burst_db, n=64)).float())
        assert bool(out.all() if fires else not out.any()), level


def test_sound_event_frames_are_5_ms_aligned_to_the_step():
    """Frames are 80 samples from the step's start: an 80-sample burst 11 dB up fires inside one frame,
    not when it straddles two (8 dB in each)."""
    event = SoundEvent()
    assert bool(event._apply_transform(_burst(11.0, start=400).float())[0, 0])
    assert not bool(event._apply_transform(_burst(11.0, start=440).float())[0, 0])
