"""Sound transforms: state handling, caches, specs and edge cases, against hand-computed values.

Written to kill the mutants that survived ``mutmut run`` (docs/testing.md). Each test is fast
(well under a second) and seeded.
"""

import functools
import math

import numpy as np
import pytest
import torch
from tensordict import TensorDict
from torchrl.data import Composite, Unbounded

from iscm_torchrl.materials import MATERIALS, get_material
from iscm_torchrl.objectives import RandomAudioEncoder
from iscm_torchrl.transforms import ImpactAudio, SoundEvent, Spectrogram, sound_transforms
from iscm_torchrl.transforms._backend import NUMPY_MAX_BATCH, backend, namespace, to_tensor, view

from .test_audio import SR, T, quiet
from .test_audio import inputs as audio_inputs

# Modes in ImpactAudio's bank: K modes for every material (as a cube) plus the table and the robot.
K = len(get_material("metal").mode_frequencies(0.045))
M = (len(MATERIALS) + 2) * K
inputs = functools.partial(audio_inputs, partner=1)  # impacts on the table


# -- ImpactAudio -----------------------------------------------------------------------------------
def test_tail_width_is_re_and_im_of_every_mode_and_a_saved_tail_of_another_layout_is_refused():
    """The tail holds (Re, Im) of M = (materials + 2) * K modes; loading a float64, 1-D or
    wrong-width tail raises a ValueError naming the expected width 2M."""
    a = quiet()
    a.synthesize(*inputs(n=3, impulse=0.5))
    state = a.state_dict()
    assert state["_tail"].shape == (3, 2 * M) and state["_tail"].dtype == torch.float32
    for bad in (state["_tail"].double(), state["_tail"][0], state["_tail"][:, :-2], state["_tail"][None]):
        with pytest.raises(ValueError, match=rf"float32 \[envs, {2 * M}\]"):
            quiet().load_state_dict({**state, "_tail": bad})


def test_loading_an_empty_tail_gives_a_silent_transform():
    """A fresh transform's state (no envs yet: tail [0, 2M]) loads into another, which is then silent."""
    b = quiet()
    b.load_state_dict(quiet().state_dict())
    assert b._tail.shape == (0, 2 * M)
    assert torch.equal(b.synthesize(*inputs(n=2)), torch.zeros(2, T))


def test_state_dict_loading_reports_missing_unexpected_and_mismatched_entries():
    """load_state_dict(strict=True) refuses an extra key, a missing buffer and a wrong-sized buffer
    with torch's RuntimeError; strict=False lists the missing and unexpected keys."""
    state = quiet().state_dict()
    with pytest.raises(RuntimeError, match="Unexpected key"):
        quiet().load_state_dict({**state, "bogus": torch.zeros(1)})
    partial = {k: v for k, v in state.items() if k != "_excites"}
    with pytest.raises(RuntimeError, match="Missing key"):
        quiet().load_state_dict(partial)
    with pytest.raises(RuntimeError, match="size mismatch"):
        quiet().load_state_dict({**state, "_lambda": state["_lambda"][:-1]})
    result = quiet().load_state_dict({**partial, "bogus": torch.zeros(1)}, strict=False)
    assert result.missing_keys == ["_excites"] and result.unexpected_keys == ["bogus"]


def test_forward_synthesises_the_same_audio_as_synthesize():
    """ImpactAudio.forward(td) writes ``audio`` = synthesize(impulse keys) of a twin transform."""
    args = inputs(n=2, impulse=0.3, scrape=4.0)
    td = TensorDict(dict(zip(("impact_impulse", "impact_partner", "scrape", "material_id", "mic_distance"), args)),
                    batch_size=[2])
    out = ImpactAudio(seed=3)(td)
    assert out is td
    assert torch.equal(td["audio"], ImpactAudio(seed=3).synthesize(*args))
    renamed = ImpactAudio(seed=3, out_keys=["sound"])(td.clone())
    assert torch.equal(renamed["sound"], td["audio"])


def test_a_change_of_substeps_rebuilds_the_step_map():
    """The per-step linear map depends on the substeps S: after S = 5 a step with S = 4 equals a
    fresh transform's S = 4 step (onset at the start of window 1 of 200 samples)."""
    used = quiet()
    used.synthesize(*inputs(s=5))
    y = used.synthesize(*inputs(s=4, impulse=1.0, substep=1))
    fresh = quiet().synthesize(*inputs(s=4, impulse=1.0, substep=1))
    torch.testing.assert_close(y, fresh)
    assert y[0, :200].abs().max() == 0 and y[0, 200:].abs().max() > 1e-3  # onset at 1 * 800 / 4
    with pytest.raises(ValueError, match="800 samples per step do not split into 7 substeps"):
        quiet().synthesize(*inputs(s=7))


def test_microphone_noise_is_not_repeated_from_step_to_step():
    """The floor is white noise: two consecutive silent steps are uncorrelated, not the same draw."""
    a = ImpactAudio(SR, 20, noise_floor_dbfs=-60.0, seed=0)
    y1, y2 = a.synthesize(*inputs()), a.synthesize(*inputs())
    r = float((y1 * y2).sum() / (y1.norm() * y2.norm()))
    assert abs(r) < 0.2
    std = 10 ** (-60 / 20)
    assert float(y1.std()) == pytest.approx(std, rel=0.1)


def test_scrape_noise_reads_the_loop_from_offsets_spread_over_its_4_s():
    """Each step's scrape noise is a 50 ms stretch of a 4 s noise loop at a random offset over the
    whole loop: of 40 steps, almost no two are shifted copies of each other (overlapping stretches)."""
    a = quiet(seed=2)
    steps = np.stack([a.synthesize(*inputs(scrape=10.0))[0].numpy() for _ in range(40)]).astype(np.float64)
    overlapping = 0
    for i in range(len(steps)):
        for j in range(i + 1, len(steps)):
            x, y = steps[i], steps[j]
            xc = np.correlate(x, y, "full") / (np.linalg.norm(x) * np.linalg.norm(y))
            overlapping += xc.max() > 0.3
    # offsets uniform over ~63,200 samples: a pair overlaps with probability 1,600 / 63,200 (2.5%)
    assert overlapping <= 0.1 * 40 * 39 / 2


def test_reset_without_a_tensordict_clears_every_tail():
    """A reset call with no tensordict (every env) clears every env's ring-out and outputs the floor."""
    a = quiet()
    a.synthesize(*inputs(n=2, impulse=1.0))
    reset = TensorDict(dict(zip(("impact_impulse", "impact_partner", "scrape", "material_id", "mic_distance"),
                                inputs(n=2))), batch_size=[2])
    out = a._reset(None, reset)
    assert torch.equal(out["audio"], torch.zeros(2, T))
    assert torch.equal(a.synthesize(*inputs(n=2)), torch.zeros(2, T))


def test_audio_spec_is_float32_samples_per_step_on_the_impulse_batch():
    """The ``audio`` spec: Unbounded float32 [*batch, sample_rate / control_freq]."""
    spec = Composite(impact_impulse=Unbounded(shape=(3, 2, 5)), impact_partner=Unbounded(shape=(3, 2, 5)),
                     shape=(3,))
    out = ImpactAudio(16000, 40).transform_observation_spec(spec)
    assert out["audio"].shape == (3, 400) and out["audio"].dtype == torch.float32


def test_constructor_checks_keys_and_rates():
    """Five in_keys and one out_key; a sample rate that is not a multiple of the control rate is refused."""
    with pytest.raises(ValueError, match="one out_key"):
        ImpactAudio(in_keys=["a"])
    with pytest.raises(ValueError, match="one out_key"):
        ImpactAudio(out_keys=["a", "b"])
    with pytest.raises(ValueError, match=r"16000 Hz\) must be a multiple of control_freq \(30 Hz"):
        ImpactAudio(16000, 30)
    a = ImpactAudio(8000, 25, seed=4, noise_floor_dbfs=-40.0)
    assert a.samples_per_step == 320 and a.seed == 4
    assert a.noise_std == pytest.approx(0.01)


def test_sound_transforms_share_one_noise_floor():
    """sound_transforms(noise_floor_dbfs=f): ImpactAudio's noise RMS 10^(f/20), the spectrogram's
    edge 12 dB over the floor's bin power, the event threshold 10 dB over the floor."""
    audio, spec, event = sound_transforms(sample_rate=8000, control_freq=10, noise_floor_dbfs=-50.0, seed=3)
    assert audio.sample_rate == 8000 and audio.samples_per_step == 800 and audio.seed == 3
    assert audio.noise_std == pytest.approx(10 ** (-50 / 20))
    window_power = float(torch.hann_window(62, dtype=torch.float64).square().sum())
    assert spec.low_db == pytest.approx(-50.0 + 10 * math.log10(window_power) + 12.0)
    assert event.threshold_dbfs == pytest.approx(-40.0)


# -- Spectrogram, SoundEvent -----------------------------------------------------------------------
def test_spectrogram_spec_is_bounded_minus_one_to_one_float32_with_integer_shape():
    """The ``spectrogram`` spec: Bounded(-1, 1) float32 [*batch, 1, n_fft // 2 + 1, n_frames], ints."""
    spec = Composite(audio=Unbounded(shape=(2, 800)), shape=(2,))
    out = Spectrogram().transform_observation_spec(spec)["spectrogram"]
    assert tuple(out.shape) == (2, 1, 32, 32) and all(type(d) is int for d in out.shape)
    assert out.dtype == torch.float32
    assert float(out.space.low.min()) == -1.0 and float(out.space.high.max()) == 1.0
    ev = SoundEvent().transform_observation_spec(Composite(audio=Unbounded(shape=(2, 800)), shape=(2,)))
    assert ev["sound_event"].shape == (2, 1) and ev["sound_event"].dtype == torch.bool
    assert ev["sound_event"].space.n == 2


def test_spectrogram_and_sound_event_read_and_write_the_keys_given():
    """Custom in_keys / out_keys are used instead of ``audio`` -> ``spectrogram`` / ``sound_event``."""
    spec = Spectrogram(in_keys=["mic"], out_keys=["spec"])
    event = SoundEvent(in_keys=["mic"], out_keys=["loud"])
    assert spec.in_keys == ["mic"] and spec.out_keys == ["spec"]
    assert event.in_keys == ["mic"] and event.out_keys == ["loud"]
    td = TensorDict({"mic": torch.zeros(1, 800)}, batch_size=[1])
    spec._step(td, td)
    event._reset(td, td)
    assert td["spec"].shape == (1, 1, 32, 32) and td["loud"].shape == (1, 1) and not td["loud"].any()


def test_spectrogram_needs_n_frames_frames_of_audio():
    """775 samples give 1 + 775 // 25 = 32 frames (enough); 774 give 31 and are refused with the counts."""
    assert Spectrogram()._apply_transform(torch.zeros(1, 775)).shape == (1, 1, 32, 32)
    with pytest.raises(ValueError, match="774 samples give 31 frames with hop 25; 32 frames asked for"):
        Spectrogram()._apply_transform(torch.zeros(1, 774))


def test_sound_event_ignores_a_trailing_partial_frame_and_keeps_batch_dims():
    """Audio of 850 samples: 10 frames of 80, the last 50 samples in no frame; a burst there is
    silence. Audio [2, 3, T] gives events [2, 3, 1], each row as if alone."""
    event = SoundEvent(noise_floor_dbfs=-60.0)
    audio = torch.zeros(2, 850)
    audio[0, 810:] = 0.1
    audio[1, 700:780] = 0.1
    assert event._apply_transform(audio).flatten().tolist() == [False, True]
    batch = torch.zeros(2, 3, 800)
    batch[1, 2, 100:180] = 0.1
    out = event._apply_transform(batch)
    assert out.shape == (2, 3, 1) and out.flatten().tolist() == [False] * 5 + [True]


def test_backend_is_numpy_for_at_most_16_cpu_envs_and_views_share_memory():
    """backend: numpy up to NUMPY_MAX_BATCH = 16 envs on the CPU, torch above; view and to_tensor
    are zero-copy on the CPU."""
    cpu = torch.device("cpu")
    assert NUMPY_MAX_BATCH == 16
    assert backend(16, cpu) is np and backend(17, cpu) is torch and backend(0, cpu) is np
    assert namespace(torch.zeros(16, 2)) is np and namespace(torch.zeros(17, 2)) is torch
    assert namespace(torch.tensor(1.0)) is np
    x = torch.zeros(3)
    v = view(x, np)
    v[0] = 5.0
    assert x[0] == 5.0 and view(x, torch) is x
    t = to_tensor(v)
    t[1] = 2.0
    assert x[1] == 2.0 and to_tensor(x) is x


# -- RandomAudioEncoder ----------------------------------------------------------------------------
def test_random_audio_encoder_is_conv_relu_conv_relu_conv_maxpool_to_36_from_seed_0():
    """phi_A(s) = flatten(maxpool3(conv3(relu(conv2(relu(conv1_s2(s))))))), 3 input channels and seed 0
    by default (the global RNG untouched); noise_std 0 adds nothing and draws nothing."""
    enc = RandomAudioEncoder(noise_std=0.0)
    assert enc.net[0].in_channels == 3
    torch.testing.assert_close(enc.net[0].weight, RandomAudioEncoder(3, seed=0).net[0].weight)
    assert not torch.equal(enc.net[0].weight, RandomAudioEncoder(3, seed=1).net[0].weight)
    s = torch.rand(2, 3, 32, 32, generator=torch.Generator().manual_seed(0)) * 2 - 1
    c1, c2, c3 = enc.net[0], enc.net[2], enc.net[4]
    assert [c.kernel_size for c in (c1, c2, c3)] == [(3, 3)] * 3 and c1.stride == (2, 2)
    fn = torch.nn.functional
    h = fn.relu(fn.conv2d(s, c1.weight, c1.bias, 2))
    h = fn.relu(fn.conv2d(h, c2.weight, c2.bias))
    h = fn.max_pool2d(fn.conv2d(h, c3.weight, c3.bias), 3).flatten(1)
    state = torch.get_rng_state()
    out = enc(s)
    assert torch.equal(torch.get_rng_state(), state)
    assert out.shape == (2, 36)
    torch.testing.assert_close(out, h)


# -- ImpactAudio input checks and the scrape audibility bound --------------------------------------
def test_bad_values_are_named_in_the_error_exactly():
    """Each checked input is named, with 'negative' for a negative value and 'NaN or infinite' for NaN."""
    for which, name in ((0, "impact impulse"), (2, "scrape"), (4, "mic distance")):
        for bad, what in ((-0.1, "negative"), (float("nan"), "NaN or infinite")):
            args = list(inputs(impulse=0.1, scrape=1.0))
            args[which] = args[which].clone()
            args[which].view(-1)[0] = bad
            with pytest.raises(ValueError,
                               match=rf"^ImpactAudio: {name} holds {what} values; it must be finite and >= 0$"):
                quiet().synthesize(*args)


def test_partner_and_material_ids_just_outside_their_range_are_refused():
    """Partner ids are 0..3 (4 is refused); material ids are rows 0..len(MATERIALS) - 1."""
    imp, part, scrape, mat, dist = inputs(impulse=0.1)
    with pytest.raises(ValueError, match=r"^ImpactAudio: impact partner ids must be 0 \(none\), 1 \(table\), "
                                         r"2 \(robot\) or 3 \(cube\)$"):
        quiet().synthesize(imp, torch.full_like(part, 4), scrape, mat, dist)
    with pytest.raises(ValueError, match=rf"^ImpactAudio: material ids must be in \[0, {len(MATERIALS)}\), "
                                         r"rows of iscm_torchrl.materials.MATERIALS$"):
        quiet().synthesize(imp, part, scrape, torch.full_like(mat, len(MATERIALS)), dist)
    quiet().synthesize(imp, torch.full_like(part, 3), scrape, torch.full_like(mat, len(MATERIALS) - 1), dist)


def test_in_keys_and_out_keys_are_the_ones_given():
    """Custom in_keys / out_keys replace the defaults; the wrong count is refused naming the five keys."""
    keys = ["i", "p", "s", "m", "d"]
    a = ImpactAudio(in_keys=keys, out_keys=["mic"])
    assert a.in_keys == keys and a.out_keys == ["mic"]
    with pytest.raises(ValueError, match="^ImpactAudio takes in_keys for impact_impulse, impact_partner, scrape, "
                                         "material_id, mic_distance and one out_key$"):
        ImpactAudio(in_keys=keys[:4])
    assert ImpactAudio().seed == 0


@pytest.mark.parametrize("cubes", [1, 4])
def test_scrape_noise_just_above_a_tenth_of_the_floor_is_added_and_below_it_is_not(cubes):
    """Scrape noise of RMS level 2e-3 * sqrt(sum (scrape / r)^2) is added when that level is at least
    0.1 x the floor's RMS (1e-4 at -60 dBFS) and skipped below: cubes at 0.1 m, levels 1.5e-4 and 0.5e-4."""
    floor = 1e-3
    for level, audible in ((1.5e-4, True), (0.5e-4, False)):
        per_cube = level / math.sqrt(cubes) / 2e-3 * 0.1  # W at 0.1 m
        base = ImpactAudio(SR, 20, noise_floor_dbfs=-60.0, seed=5).synthesize(*inputs(c=cubes, distance=0.1))
        y = ImpactAudio(SR, 20, noise_floor_dbfs=-60.0, seed=5).synthesize(
            *inputs(c=cubes, scrape=per_cube, distance=0.1))
        diff = (y - base)[0]
        if audible:
            assert float(diff.square().mean().sqrt()) == pytest.approx(level, rel=0.25)
        else:
            assert torch.equal(y, base)
    assert floor * 0.1 == pytest.approx(1e-4)


def test_scrape_below_one_watt_is_heard():
    """0.5 W of scrape at 0.8 m (no microphone noise): noise of RMS 2e-3 * 0.5 / 0.8."""
    y = quiet(seed=1).synthesize(*inputs(scrape=0.5))
    assert float(y.square().mean().sqrt()) == pytest.approx(2e-3 * 0.5 / 0.8, rel=0.25)
