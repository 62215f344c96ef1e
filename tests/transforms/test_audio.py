"""The sound transforms: physics of the synthesised audio, state, composition and specs."""

import math

import numpy as np
import pytest
import torch
from tensordict import TensorDict
from torchrl.envs import CatFrames, Compose, ParallelEnv, SerialEnv, TransformedEnv
from torchrl.envs.utils import check_env_specs

from iscm_torchrl.materials import get_material, material_id
from iscm_torchrl.scene import SceneSettings
from iscm_torchrl.transforms import ImpactAudio, SoundEvent, Spectrogram, sound_transforms
from iscm_torchrl.transforms.impact_audio import dbfs_to_amplitude
from tests.toy_impulse_env import ImpulseToyEnv, make_toy_with_sound

SR, T, S = 16000, 800, 5
W = T // S  # samples per substep window


def inputs(n=1, c=1, impulse=None, partner=0, material="metal", scrape=0.0, distance=0.8, substep=0, s=S):
    """Impulse-key tensors for n envs and c cubes over ``s`` substeps with one impact in ``substep``."""
    imp = torch.zeros(n, c, s)
    if impulse is not None:
        imp[..., substep] = impulse
    part = torch.where(imp > 0, partner, 0).long()
    return (imp, part, torch.full((n, c, s), float(scrape)), torch.full((n, c), material_id(material)),
            torch.full((n, c), float(distance)))


def quiet(**kw):
    return ImpactAudio(SR, 20, noise_floor_dbfs=None, **kw)


def ring(material, steps=8, impulse=1.0):
    """Audio of one impact on a cube of ``material`` and the steps after it, [steps * T]."""
    audio = quiet()
    out = [audio.synthesize(*inputs(impulse=impulse, material=material))]
    out += [audio.synthesize(*inputs(material=material)) for _ in range(steps - 1)]
    return torch.cat(out, -1)[0]


def test_zero_impulses_give_only_the_floor():
    audio = ImpactAudio(SR, 20, noise_floor_dbfs=-60.0, seed=0)
    y = torch.cat([audio.synthesize(*inputs(c=3)) for _ in range(50)], -1)
    rms = y.square().mean().sqrt().item()
    assert rms == pytest.approx(dbfs_to_amplitude(-60.0), rel=0.05)
    spec = Spectrogram()._apply_transform(y.view(50, T))
    assert (spec == -1).all(), "the floor must read -1"
    event = SoundEvent()._apply_transform(y.view(50, T))
    assert not event.any()
    assert (y != 0).all()  # the reference code's "any non-zero value" rule would fire on every step


def test_the_floor_reads_minus_one_over_many_seeds():
    spec, event = Spectrogram(), SoundEvent()
    for seed in range(8):  # 8 x 512 floor-only steps
        y = ImpactAudio(SR, 20, seed=seed).synthesize(*inputs(n=512, c=3))
        assert (spec._apply_transform(y) == -1).all(), seed
        assert not event._apply_transform(y).any(), seed


def test_amplitude_is_linear_in_the_impulse():
    a = quiet().synthesize(*inputs(impulse=0.3, partner=1))
    b = quiet().synthesize(*inputs(impulse=0.6, partner=1))
    assert a.abs().max() > 1e-3
    assert torch.allclose(b, 2 * a, atol=1e-6)


def test_attenuation_with_distance():
    near = quiet().synthesize(*inputs(impulse=0.5, distance=0.5))
    far = quiet().synthesize(*inputs(impulse=0.5, distance=1.0))
    assert torch.allclose(far, near / 2, atol=1e-6)


def _ring_time(y, db=-40.0):
    """Seconds until the 5 ms-frame RMS last exceeds its peak by ``db``."""
    rms = y.view(-1, 80).square().mean(-1).sqrt()
    loud = (rms > rms.max() * 10 ** (db / 20)).nonzero().flatten()
    return (loud[-1].item() + 1) * 80 / SR


def test_metal_rings_longer_than_ceramic_longer_than_wood():
    t = {m: _ring_time(ring(m)) for m in ("metal", "ceramic", "wood")}
    assert t["metal"] > 2 * t["ceramic"] > 2 * t["wood"] > 0
    # Against the loss factor: an amplitude falls by 40 dB in ln(100) / (pi f eta) seconds.
    for m in ("metal", "ceramic", "wood"):
        mat = get_material(m)
        f1 = mat.mode_frequencies(SceneSettings.cube_size)[0]
        expect = math.log(100) / (math.pi * f1 * mat.loss_factor)
        assert t[m] == pytest.approx(expect, rel=0.35, abs=0.006)


@pytest.mark.parametrize("material", ["wood", "metal", "ceramic"])
def test_spectral_peak_at_the_material_fundamental(material):
    y = ring(material, steps=4).numpy()
    f = np.fft.rfftfreq(len(y), 1 / SR)
    peak = f[np.abs(np.fft.rfft(y)).argmax()]
    assert peak == pytest.approx(get_material(material).mode_frequencies(SceneSettings.cube_size)[0], rel=0.03)


def test_table_rings_too():
    alone = quiet().synthesize(*inputs(impulse=0.5, partner=0, material="wood"))
    on_table = quiet().synthesize(*inputs(impulse=0.5, partner=1, material="wood"))
    table = (on_table - alone)[0].numpy()
    f = np.fft.rfftfreq(T, 1 / SR)
    assert np.abs(table).max() > 1e-3
    assert f[np.abs(np.fft.rfft(table)).argmax()] < 500  # the table's low modes (131, 362 Hz)


@pytest.mark.parametrize("substep", range(S))
def test_onset_lands_in_its_substep_window(substep):
    y = quiet().synthesize(*inputs(impulse=1.0, substep=substep))[0]
    first = (y.abs() > 1e-6).nonzero().flatten()[0].item()
    assert substep * W <= first < (substep + 1) * W


def test_tail_carries_over_and_is_cleared_on_reset_of_that_env_only():
    env = TransformedEnv(ImpulseToyEnv(num_envs=2, materials=(material_id("metal"),)),
                         ImpactAudio(SR, 20, noise_floor_dbfs=None))
    td = env.reset()
    td = env.step(td.set("action", torch.ones(2, 1)))
    td = env.step(td["next"].set("action", torch.zeros(2, 1)))
    tail = td["next", "audio"].abs().amax(-1)
    assert (tail > 1e-3).all(), "the metal ring-out must carry into the next step"
    env.reset(TensorDict({"_reset": torch.tensor([[True], [False]])}, batch_size=[2]))
    td = env.step(td["next"].set("action", torch.zeros(2, 1)))
    after = td["next", "audio"].abs().amax(-1)
    assert after[0] == 0 and after[1] > 1e-3


def test_same_seed_same_audio_other_seed_other_noise():
    def run(seed):
        audio = ImpactAudio(SR, 20, seed=seed)
        return torch.cat([audio.synthesize(*inputs(impulse=0.2, scrape=5.0)) for _ in range(3)], -1)
    assert torch.equal(run(3), run(3))
    assert not torch.equal(run(3), run(4))


def test_scrape_is_band_limited_noise_proportional_to_the_scrape():
    y1 = ImpactAudio(SR, 20, noise_floor_dbfs=None, seed=1).synthesize(*inputs(scrape=10.0))
    y2 = ImpactAudio(SR, 20, noise_floor_dbfs=None, seed=1).synthesize(*inputs(scrape=20.0))
    assert torch.allclose(y2, 2 * y1, atol=1e-7)
    p = np.abs(np.fft.rfft(y1[0].numpy())) ** 2
    f = np.fft.rfftfreq(T, 1 / SR)
    band = p[(f > 1000) & (f < 4000)].sum() / p.sum()
    assert band > 0.8


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -0.1])
@pytest.mark.parametrize("which", [0, 2, 4])  # impulse, scrape, distance
def test_bad_inputs_raise_a_clear_error(bad, which):
    args = list(inputs(impulse=0.1, scrape=1.0))
    args[which] = args[which].clone()
    args[which].view(-1)[0] = bad
    with pytest.raises(ValueError, match="ImpactAudio: .* (NaN or infinite|negative) values"):
        ImpactAudio().synthesize(*args)


def test_spectrogram_grid_is_the_stft_itself():
    spec = Spectrogram()
    tone = torch.sin(2 * math.pi * 2000.0 * torch.arange(T) / SR)[None] * 0.1
    out = spec._apply_transform(tone)
    assert out.shape == (1, 1, 32, 32)
    assert out.min() >= -1 and out.max() <= 1
    # 2 kHz lands in bin 2000 / (16000 / 62) = 7.75, i.e. bins 7-8, in every frame.
    assert set(out[0, 0].argmax(0).tolist()) <= {7, 8}


# the default; an odd window whose last frame ends at the right pad's end
@pytest.mark.parametrize("n_fft, samples", [(62, T), (63, 775)])
def test_spectrogram_equals_torch_stft(n_fft, samples):
    spec = Spectrogram(n_fft=n_fft)
    x = torch.randn(3, samples, generator=torch.Generator().manual_seed(0)) * 0.05
    stft = torch.stft(x, n_fft, hop_length=25, window=torch.hann_window(n_fft), center=True, pad_mode="constant",
                      return_complex=True)[..., :32]
    bins = n_fft // 2 + 1
    edge = torch.full((bins, 1), spec.low_db)
    edge[[0, bins - 1] if n_fft % 2 == 0 else [0]] += 4.0  # the real DC (and Nyquist) bins: a 4 dB higher edge
    ref = ((10 * torch.log10(stft.abs() ** 2 + 1e-20) - edge) / spec.dynamic_range_db * 2 - 1).clamp(-1, 1)
    out = spec._apply_transform(x)
    assert out.shape == (3, 1, bins, 32)
    # With an odd window torch.stft stops a frame early (its last frame would need one sample of
    # padding more than it adds); ours zero-pads it.
    assert torch.allclose(out[:, 0, :, :ref.shape[-1]], ref, atol=1e-4)


def test_sound_event_margin():
    event = SoundEvent(noise_floor_dbfs=-60.0, margin_db=10.0)
    noise = torch.randn(200, T, generator=torch.Generator().manual_seed(0)) * dbfs_to_amplitude(-60.0)
    assert not event._apply_transform(noise).any()
    click = noise.clone()
    click[:, 400:480] += dbfs_to_amplitude(-45.0)  # 15 dB above the floor for 5 ms
    assert event._apply_transform(click).all()


def test_composition_specs_and_stacking_on_batched_env():
    env = TransformedEnv(ImpulseToyEnv(num_envs=4), Compose(
        *sound_transforms(), CatFrames(3, -3, in_keys=["spectrogram"]), CatFrames(3, -1, in_keys=["sound_event"])))
    check_env_specs(env)
    td = env.rollout(5)
    assert td["next", "audio"].shape == (4, 5, T) and td["next", "audio"].dtype == torch.float32
    assert td["next", "spectrogram"].shape == (4, 5, 3, 32, 32)
    assert td["next", "sound_event"].shape == (4, 5, 3) and td["next", "sound_event"].dtype == torch.bool
    assert td["next", "sound_event"][:, :, -1].any(), "random impulses up to 1 N*s must be heard"


def test_serial_and_parallel_envs():
    serial = SerialEnv(2, make_toy_with_sound)
    check_env_specs(serial)
    assert serial.rollout(3)["next", "spectrogram"].shape == (2, 1, 3, 1, 32, 32)  # [workers, envs, time, ...]
    serial.close()
    parallel = ParallelEnv(2, make_toy_with_sound, mp_start_method="fork")
    check_env_specs(parallel)
    td = parallel.rollout(3)
    assert td["next", "sound_event"].shape == (2, 1, 3, 1)
    parallel.close()


def test_on_the_push_out_env(three_state_sound):
    env = three_state_sound
    from iscm_torchrl.tasks.scripted import scripted_push_actions

    td = env.reset()
    heard, impacts = [], []
    for action in scripted_push_actions(env.maniskill_env)[:14]:
        td = env.step(td.set("action", action))["next"]
        heard.append(td["sound_event"][0, -1].item())
        impacts.append(td["impact_impulse"].sum().item())
    heard, impacts = torch.tensor(heard), torch.tensor(impacts)
    assert heard[impacts > 0.01].all(), "every impact above 0.01 N*s is a sound event"
    assert not heard[:4].any(), "silence before the robot reaches the cube"


@pytest.fixture(scope="module")
def three_state_sound():
    from iscm_torchrl.envs import make_env

    env = make_env("push_out_wood", seed=0, obs_mode="state")
    yield env
    env.close()


def test_numpy_and_torch_backends_agree():
    """Small batches run on numpy, large ones on torch (see transforms/_backend.py): same numbers."""
    from iscm_torchrl.transforms._backend import NUMPY_MAX_BATCH

    n = NUMPY_MAX_BATCH + 4
    gen = torch.Generator().manual_seed(0)
    imp = torch.rand(n, 3, S, generator=gen) * (torch.rand(n, 3, S, generator=gen) < 0.3)
    part = torch.randint(0, 4, (n, 3, S), generator=gen)
    mat = torch.randint(0, 3, (n, 3), generator=gen)
    dist = 0.5 + torch.rand(n, 3, generator=gen)
    zeros = torch.zeros(n, 3, S)
    batched, single = quiet(), [quiet() for _ in range(n)]
    for step in range(3):  # an impact, then two steps of ring-out
        x = imp if step == 0 else zeros
        big = batched.synthesize(x, part, zeros, mat, dist)
        small = torch.cat([single[i].synthesize(x[i:i + 1], part[i:i + 1], zeros[i:i + 1], mat[i:i + 1],
                                                dist[i:i + 1]) for i in range(n)])
        assert torch.allclose(big, small, atol=1e-5)
    spec, event = Spectrogram(), SoundEvent()
    audio = big + 1e-3 * torch.randn(n, T, generator=gen)
    assert torch.allclose(spec._apply_transform(audio), torch.cat([spec._apply_transform(a[None]) for a in audio]),
                          atol=1e-4)
    assert torch.equal(event._apply_transform(audio), torch.cat([event._apply_transform(a[None]) for a in audio]))


def test_tail_survives_state_dict_round_trip():
    a = quiet()
    a.synthesize(*inputs(n=2, impulse=1.0))
    state = a.state_dict()
    b = quiet()
    b.load_state_dict(state)
    assert torch.equal(b._tail, a._tail)
    assert torch.allclose(b.synthesize(*inputs(n=2)), a.synthesize(*inputs(n=2)))
    assert b.synthesize(*inputs(n=2)).abs().max() > 1e-3  # still ringing after the load


def test_multi_dimensional_batch_outside_a_serial_env():
    env = TransformedEnv(SerialEnv(2, lambda: ImpulseToyEnv(1)), Compose(*sound_transforms()))
    check_env_specs(env)
    td = env.rollout(3)
    assert td["next", "audio"].shape == (2, 1, 3, T)
    assert td["next", "spectrogram"].shape == (2, 1, 3, 1, 32, 32)
    env.close()


def test_bad_ids_raise():
    args = list(inputs(impulse=0.1))
    with pytest.raises(ValueError, match="material ids"):
        quiet().synthesize(*args[:3], torch.full((1, 1), 7), args[4])
    with pytest.raises(ValueError, match="partner ids"):
        quiet().synthesize(args[0], torch.full_like(args[1], 5), *args[2:])
