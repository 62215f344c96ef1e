"""ICM / ISCM losses, the twin-Q DDPG loss and their update, on synthetic tensordicts; every formula
checked against a hand computation of the form the docstrings state (the paper code's by default)."""

import copy
import math

import pytest
import torch
from scipy import stats
from tensordict import TensorDict
from torch.nn import functional as F

from iscm_torchrl.networks import Encoder, RandomShift, SmoothingNoise, exploration_noise, make_agent_modules
from iscm_torchrl.objectives import CuriosityDDPG, ICMLoss, ISCMLoss, RandomAudioEncoder, sound_label

A, F_SMALL, B = 4, 8, 6


def feature_batch(b=B, f=F_SMALL, seed=0, sound=(0, 2)):
    g = torch.Generator().manual_seed(seed)
    spectrogram = -torch.ones(b, 3, 32, 32)
    for i in sound:
        spectrogram[i, 1, 3:5, 7] = 0.5  # two values above -0.99: sound
    return TensorDict({"features": torch.randn(b, f, generator=g), "action": torch.rand(b, A, generator=g) * 2 - 1,
                       ("next", "features"): torch.randn(b, f, generator=g), "spectrogram": spectrogram},
                      batch_size=[b])


def pixel_batch(b=B, seed=0):
    g = torch.Generator().manual_seed(seed)
    px = lambda: torch.randint(0, 256, (b, 9, 84, 84), generator=g, dtype=torch.uint8)  # noqa: E731
    td = feature_batch(b, seed=seed).exclude("features", ("next", "features"))
    td.update({"pixels": px(), ("next", "pixels"): px(), ("next", "reward"): torch.randn(b, 1, generator=g),
               ("next", "done"): torch.zeros(b, 1, dtype=torch.bool),
               ("next", "terminated"): torch.zeros(b, 1, dtype=torch.bool),
               "steps_to_next_obs": torch.full((b, 1), 2)})
    return td


def agent(stage="pretrain", curiosity="iscm", seed=0, **kw):
    torch.manual_seed(seed)
    modules = make_agent_modules(A, "lite", hidden=32)
    if curiosity == "icm":
        cur = ICMLoss(modules.feature_dim, A, hidden=32)
    elif curiosity in ("iscm", "iscm_reg"):
        cur = ISCMLoss(modules.feature_dim, A, hidden=32,
                       mode="regressor" if curiosity == "iscm_reg" else "discriminator")
    else:
        cur = None
    return CuriosityDDPG(modules, cur, stage=stage, seed=seed, **kw)


def _params(module):
    return [p.detach().clone() for p in module.parameters()]


# -- networks ---------------------------------------------------------------------------------------
def test_encoder_feature_sizes():
    assert Encoder("paper").out_dim == 32 * 35 * 35 == 39200
    assert Encoder("lite").out_dim == 32 * 7 * 7 == 1568
    assert Encoder("lite")(torch.zeros(2, 9, 84, 84, dtype=torch.uint8)).shape == (2, 1568)
    with pytest.raises(ValueError, match="unknown encoder size 'huge'; allowed: paper, lite"):
        Encoder("huge")


def test_encoder_scales_pixels_to_minus_half_plus_half():
    """phi(x) = convnet(x / 255 - 0.5): the folded first convolution gives the reference's features."""
    enc = Encoder("lite")
    x = torch.randint(0, 256, (3, 9, 84, 84), dtype=torch.uint8)
    expect = enc.convnet(x.float() / 255.0 - 0.5).flatten(1)
    assert torch.allclose(enc(x), expect, atol=1e-5, rtol=1e-4)


def test_random_shift_is_a_replicate_padded_integer_crop():
    x = torch.randint(0, 256, (64, 3, 84, 84), dtype=torch.uint8)
    y = RandomShift(4)(x, torch.Generator().manual_seed(0))
    assert y.dtype == torch.uint8 and y.shape == x.shape
    padded = F.pad(x.float(), (4,) * 4, mode="replicate")
    shifts = set()
    for i in range(64):
        match = [(dy, dx) for dy in range(9) for dx in range(9)
                 if torch.equal(padded[i, :, dy:dy + 84, dx:dx + 84], y[i].float())]
        assert match, f"sample {i} is no crop of the padded image"
        shifts.add(match[0])
    assert len(shifts) > 30  # 81 offsets possible; 64 draws hit many of them


def test_acting_noise_is_gaussian_std_0_2_unclipped():
    a = torch.zeros(20000, 4)
    n = exploration_noise(a, generator=torch.Generator().manual_seed(0))
    assert n.std().item() == pytest.approx(0.2, rel=0.02)
    assert n.abs().max() > 0.6  # not clipped at 0.3 (P(|z| > 3 sigma) * 80000 ~ 200 samples)
    assert exploration_noise(torch.full((1000, 1), 0.95)).max() <= 1.0


def test_smoothing_noise_is_clipped_at_0_3_with_a_straight_through_clamp():
    noise = SmoothingNoise(generator=torch.Generator().manual_seed(0))
    out = noise(torch.zeros(50000, 2))
    k = 0.3 / 0.2  # clip in standard deviations; std of a normal clipped at +-k sigma, by scipy
    var = (stats.norm.cdf(k) - stats.norm.cdf(-k)) - 2 * k * stats.norm.pdf(k) + 2 * k * k * stats.norm.sf(k)
    assert out.abs().max().item() == pytest.approx(0.3, abs=1e-6)
    assert out.std().item() == pytest.approx(0.2 * math.sqrt(var), rel=0.02)
    a = torch.full((4, 2), 0.99, requires_grad=True)
    y = noise(a)
    assert y.max() <= 1 - 1e-6 + 1e-7
    y.sum().backward()
    assert torch.equal(a.grad, torch.ones_like(a))  # the clamp passes the gradient through


# -- curiosity --------------------------------------------------------------------------------------
def _icm_outputs(loss, td):
    h, a, h2 = td["features"], td["action"], td["next", "features"]
    d_f = loss.forward_model(torch.cat([h, a], -1)) - h2
    d_i = torch.tanh(loss.inverse_model(torch.cat([h, h2], -1))) - a
    return d_f, d_i


def test_icm_code_form_norms_loss_and_reward():
    """Reference code: ||dF||, ||dI|| (not squared); loss 0.2 * 0.2 * (mean ||dF|| + mean ||dI||);
    reward 0.2 * log(||dF|| + 1)."""
    loss = ICMLoss(F_SMALL, A, hidden=16)
    td = feature_batch()
    out = loss(td)
    d_f, d_i = _icm_outputs(loss, td)
    n_f, n_i = d_f.pow(2).sum(-1).sqrt(), d_i.pow(2).sum(-1).sqrt()
    assert out["loss_forward"].item() + out["loss_inverse"].item() == pytest.approx(
        0.04 * (n_f.mean() + n_i.mean()).item(), rel=1e-5)
    assert torch.allclose(td["next", "intrinsic_reward"].squeeze(-1), 0.2 * torch.log(n_f + 1), rtol=1e-5)


def test_icm_paper_form_mean_squares_and_log_of_l_d():
    loss = ICMLoss(F_SMALL, A, hidden=16, objective="paper", beta=0.3)
    td = feature_batch()
    out = loss(td)
    d_f, d_i = _icm_outputs(loss, td)
    l_f, l_i = d_f.pow(2).mean(-1), d_i.pow(2).mean(-1)
    assert out["loss_forward"].item() == pytest.approx(0.3 * l_f.mean().item(), rel=1e-5)
    assert out["loss_inverse"].item() == pytest.approx(0.7 * l_i.mean().item(), rel=1e-5)
    assert torch.allclose(td["next", "intrinsic_reward"].squeeze(-1), torch.log(0.3 * l_f + 0.7 * l_i + 1), rtol=1e-5)


def test_sound_label_is_more_than_one_value_above_minus_0_99():
    s = -torch.ones(4, 3, 32, 32)
    s[1, 0, 0, 0] = 0.0  # one value: silence
    s[2, 0, 0, :2] = -0.98  # two values just above: sound
    s[3, 0, 0, :5] = -0.99  # at the threshold, not above: silence
    assert sound_label(s).tolist() == [0, 0, 1, 0]


def test_iscm_code_discriminator_weighted_mean_cross_entropy():
    """loss 0.8 * sum_i w_i CE_i / sum_i w_i with w = 1 (silence), 100 (sound); crossmodal reward
    0.8 * log(that + 1), the same for every sample (eval mode: the second pass equals the first)."""
    loss = ISCMLoss(F_SMALL, A, hidden=16).eval()
    td = feature_batch(sound=(0, 2))
    out = loss(td)
    logp = torch.log_softmax(loss.crossmodal(td["features"]), -1)
    y = torch.tensor([1, 0, 1, 0, 0, 0])
    w = torch.where(y == 1, 100.0, 1.0)
    ce = -(w * logp[torch.arange(B), y]).sum() / w.sum()
    assert out["loss_crossmodal"].item() == pytest.approx(0.8 * ce.item(), rel=1e-5)
    d_f, _ = _icm_outputs(loss, td)
    expect = 0.2 * torch.log(d_f.norm(dim=-1) + 1) + 0.8 * torch.log(ce + 1)
    assert torch.allclose(td["next", "intrinsic_reward"].squeeze(-1), expect, rtol=1e-5)
    assert torch.allclose(td["next", "crossmodal_reward"], torch.full((B, 1), 0.8 * math.log(ce.item() + 1)))


def test_iscm_code_regressor_mse_to_the_frozen_audio_encoder():
    loss = ISCMLoss(F_SMALL, A, hidden=16, mode="regressor").eval()
    loss.audio_encoder.noise_std = 0.0
    td = feature_batch()
    out = loss(td)
    target = loss.audio_encoder.net(td["spectrogram"])
    assert target.shape == (B, 36)
    mse = (loss.crossmodal(td["features"]) - target).pow(2).mean()
    assert out["loss_crossmodal"].item() == pytest.approx(0.8 * mse.item(), rel=1e-5)
    assert out["crossmodal_error"].item() == pytest.approx(mse.item(), rel=1e-5)
    assert mse.item() > 0.05  # orthogonal targets are not near zero


def test_regressor_target_network_has_the_reference_orthogonal_init():
    enc = ISCMLoss(F_SMALL, A, hidden=16, mode="regressor").audio_encoder
    w = enc.net[0].weight.reshape(16, -1)  # 16 filters of 3 x 3 x 3 = 27: orthonormal rows times sqrt(2)
    assert torch.allclose(w @ w.T, 2.0 * torch.eye(16), atol=1e-5)
    assert not any(p.requires_grad for p in enc.parameters())


def test_iscm_paper_form_per_sample_alpha_and_lambda():
    loss = ISCMLoss(F_SMALL, A, hidden=16, objective="paper", alpha=0.2, lam=0.8, omega=100).eval()
    td = feature_batch(sound=(1,))
    out = loss(td)
    d_f, d_i = _icm_outputs(loss, td)
    l_d = 0.5 * d_f.pow(2).mean(-1) + 0.5 * d_i.pow(2).mean(-1)
    logp = torch.log_softmax(loss.crossmodal(td["features"]), -1)
    y = torch.tensor([0, 1, 0, 0, 0, 0])
    l_c = -(100 * y * logp[:, 1] + (1 - y) * logp[:, 0])
    assert out["loss_crossmodal"].item() == pytest.approx(0.2 * l_c.mean().item(), rel=1e-5)
    assert (out["loss_forward"] + out["loss_inverse"]).item() == pytest.approx(0.8 * l_d.mean().item(), rel=1e-5)
    expect = 0.8 * torch.log(l_c + 1) + 0.2 * torch.log(l_d + 1)
    assert torch.allclose(td["next", "intrinsic_reward"].squeeze(-1), expect, rtol=1e-5)
    batch_mean = ISCMLoss(F_SMALL, A, hidden=16, objective="paper", batch_mean_crossmodal=True).eval()
    batch_mean.load_state_dict(loss.state_dict())
    batch_mean(td)
    expect = 0.8 * torch.log(l_c.mean() + 1) + 0.2 * torch.log(l_d + 1)
    assert torch.allclose(td["next", "intrinsic_reward"].squeeze(-1), expect, rtol=1e-5)


def test_set_keys_renames():
    loss = ICMLoss(F_SMALL, A, hidden=16)
    loss.set_keys(features="h", intrinsic_reward=("next", "curiosity"))
    td = feature_batch().rename_key_("features", "h")
    loss(td)
    assert ("next", "curiosity") in td.keys(True)


def test_bad_values_are_refused():
    with pytest.raises(ValueError, match="unknown objective 'text'; allowed: code, paper"):
        ICMLoss(F_SMALL, A, objective="text")
    with pytest.raises(ValueError, match="unknown ISCM mode"):
        ISCMLoss(F_SMALL, A, mode="both")
    with pytest.raises(ValueError, match="unknown stage 'train'; allowed: pretrain, finetune"):
        agent(stage="train")
    with pytest.raises(ValueError, match="pre-training needs a curiosity loss"):
        agent(stage="pretrain", curiosity=None)
    with pytest.raises(ValueError, match="encoder_loss 'curiosity' is not possible at stage finetune"):
        agent(stage="finetune", curiosity=None, encoder_loss="curiosity")


# -- the update -------------------------------------------------------------------------------------
def _encoder_grads(loss, up):
    grads = torch.autograd.grad(loss, list(up.encoder.parameters()), retain_graph=True, allow_unused=True)
    return [g is not None and g.abs().sum() > 0 for g in grads]


@pytest.mark.parametrize("encoder_loss", ["curiosity", "critic"])
def test_what_trains_the_encoder(encoder_loss):
    """Reference: only the curiosity losses (the critic and the actor read detached features);
    encoder_loss=critic: the critic loss (URLB's DDPG); the actor never."""
    up = agent(encoder_loss=encoder_loss)
    td = up.encode(pixel_batch())
    cur = up.curiosity_losses(td)
    assert all(_encoder_grads(sum(v for k, v in cur.items() if k.startswith("loss_")), up)) == (
        encoder_loss == "curiosity")
    up.curiosity.intrinsic_reward(td)
    value, _ = up.ddpg.loss_value(td)
    assert all(_encoder_grads(value, up)) == (encoder_loss == "critic")
    actor, _ = up.ddpg.loss_actor(td)
    assert not any(_encoder_grads(actor, up))


def test_frozen_encoder_stays_bit_identical_in_finetuning():
    up = agent(stage="finetune", curiosity=None)
    before, actor_before = _params(up.encoder), _params(up.modules.actor)
    for seed in range(3):
        up(pixel_batch(seed=seed))
    assert all(torch.equal(a, b) for a, b in zip(before, _params(up.encoder)))
    assert not all(torch.equal(a, b) for a, b in zip(actor_before, _params(up.modules.actor)))


def test_regressor_audio_encoder_never_changes():
    up = agent(curiosity="iscm_reg")
    before = _params(up.curiosity.audio_encoder)
    for seed in range(3):
        up(pixel_batch(seed=seed))
    assert all(torch.equal(a, b) for a, b in zip(before, _params(up.curiosity.audio_encoder)))


@pytest.mark.parametrize("curiosity", ["icm", "iscm", "iscm_reg"])
def test_pretraining_ignores_the_extrinsic_reward(curiosity):
    a, b = agent(curiosity=curiosity), agent(curiosity=curiosity)
    batch = pixel_batch()
    other = batch.clone()
    other["next", "reward"] = other["next", "reward"] * -50 + 7
    torch.manual_seed(1)
    a(batch)
    torch.manual_seed(1)
    b(other)
    assert all(torch.equal(x, y) for x, y in zip(_params(a), _params(b)))


def test_finetuning_uses_the_extrinsic_reward():
    a, b = agent(stage="finetune", curiosity=None), agent(stage="finetune", curiosity=None)
    batch = pixel_batch()
    other = batch.clone()
    other["next", "reward"] = other["next", "reward"] + 5
    a(batch)
    b(other)
    assert not all(torch.equal(x, y) for x, y in zip(_params(a.modules.critic), _params(b.modules.critic)))


def test_same_seed_same_first_updates():
    runs = []
    for _ in range(2):
        up = agent(seed=3)
        torch.manual_seed(11)  # dropout
        metrics = [up(pixel_batch(seed=s)) for s in range(2)]
        runs.append((_params(up), metrics))
    assert all(torch.equal(x, y) for x, y in zip(runs[0][0], runs[1][0]))
    for m1, m2 in zip(runs[0][1], runs[1][1]):
        for key in m1.keys():
            torch.testing.assert_close(m1[key], m2[key], rtol=0, atol=0, equal_nan=True)


def test_soft_update_moves_the_target_by_tau():
    """target <- (1 - tau) target + tau online, tau = 0.01, after the critic's step."""
    up = agent(tau=0.01)
    target = up.ddpg.target_value_network_params.clone()
    up(pixel_batch())
    online = up.ddpg.value_network_params
    for key, after in up.ddpg.target_value_network_params.items(True, True):
        expect = 0.99 * target.get(key) + 0.01 * online.get(key)
        assert torch.allclose(after, expect, atol=1e-7), key
    assert not torch.allclose(up.ddpg.target_value_network_params.get(("module", "q1", "0", "weight")),
                              online.get(("module", "q1", "0", "weight")))


def _heads(critic, features, action):
    return critic.module(features, action)[1]


def test_critic_regresses_both_heads_onto_the_clipped_double_q_target():
    """loss = MSE(Q1, y) + MSE(Q2, y), y = r + gamma^n min(Q1', Q2')(h', a'), a' = actor(h') (no noise here)."""
    up = agent(stage="finetune", curiosity=None, smoothing_std=0.0, gamma=0.9)
    with torch.no_grad():  # a target critic unlike the online one, so that the test sees which is read
        for p in up.ddpg.target_value_network_params.values(True, True):
            p.mul_(1.5)
    td = up.encode(pixel_batch())
    loss, _ = up.ddpg.loss_value(td)
    h, h2 = td["features"], td["next", "features"]
    target = copy.deepcopy(up.modules.critic)
    up.ddpg.target_value_network_params.to_module(target)
    with torch.no_grad():
        a2 = up.modules.actor.module(h2).clamp(-1 + 1e-6, 1 - 1e-6)
        y = td["next", "reward"] + 0.81 * _heads(target, h2, a2).amin(-1, keepdim=True)
        q = _heads(up.modules.critic, h, td["action"])
    expect = F.mse_loss(q[:, :1], y) + F.mse_loss(q[:, 1:], y)
    assert loss.item() == pytest.approx(expect.item(), rel=1e-5)


def test_critic_regression_min_regresses_the_minimum_alone():
    """critic_regression=min (round 1's): loss = MSE(min(Q1, Q2), y), the same target as the reference's."""
    up = agent(stage="finetune", curiosity=None, smoothing_std=0.0, gamma=0.9, critic_regression="min")
    td = up.encode(pixel_batch())
    loss, meta = up.ddpg.loss_value(td)
    with torch.no_grad():
        q = _heads(up.modules.critic, td["features"], td["action"])
    y = meta["target_value"].unsqueeze(-1)
    assert loss.item() == pytest.approx(F.mse_loss(q.amin(-1, keepdim=True), y).item(), rel=1e-5)
    assert loss.item() != pytest.approx((F.mse_loss(q[:, :1], y) + F.mse_loss(q[:, 1:], y)).item(), rel=1e-3)
    with pytest.raises(ValueError, match="unknown critic_regression 'max'; allowed: heads, min"):
        agent(stage="finetune", curiosity=None, critic_regression="max")


@pytest.mark.parametrize("curiosity, encoder_loss", [("icm", None), ("iscm", None), ("icm", "critic"), (None, None),
                                                    (None, "critic")])
def test_joint_update_steps_every_optimizer_on_the_losses_before_any_step(curiosity, encoder_loss):
    """update_steps=joint (round 1's): each optimizer's step is the one its gradient of the summed losses,
    all taken on the models before the update, gives (every optimizer: encoder, curiosity, critic, actor);
    the reference's steps differ (later losses see the stepped models)."""
    stage = "pretrain" if curiosity else "finetune"
    kw = dict(encoder_loss=encoder_loss) if encoder_loss else {}
    joint, manual = (agent(stage, curiosity, update_steps="joint", **kw) for _ in range(2))
    sequential = agent(stage, curiosity, **kw)
    batch = pixel_batch()
    torch.manual_seed(1)
    td = manual.encode(batch)
    losses = dict(manual.curiosity_losses(td)) if curiosity else {}
    losses["loss_value"], _ = manual.ddpg.loss_value(td)
    losses["loss_actor"], _ = manual.ddpg.loss_actor(td)
    params = [p for opt in manual.optimizers.values() for g in opt.param_groups for p in g["params"]]
    grads = torch.autograd.grad(sum(v for k, v in losses.items() if k.startswith("loss_")), params, allow_unused=True)
    for p, g in zip(params, grads):
        p.grad = g
    for opt in manual.optimizers.values():
        opt.step()
    for up in (joint, sequential):
        torch.manual_seed(1)
        up(batch)
    assert set(joint.optimizers) == set(manual.optimizers) >= {"critic", "actor"}
    assert ("encoder" in joint.optimizers) == (stage == "pretrain" or encoder_loss == "critic")
    for name, opt in joint.optimizers.items():
        ours, expect = opt.param_groups[0]["params"], manual.optimizers[name].param_groups[0]["params"]
        assert all(torch.equal(a, b) for a, b in zip(ours, expect)), name
    # (RAdam's first steps are lr times the gradient: the difference is small, but not zero)
    assert not all(torch.equal(a, b) for a, b in zip(_params(joint.modules.actor), _params(sequential.modules.actor)))
    with pytest.raises(ValueError, match="unknown update_steps 'both'; allowed: sequential, joint"):
        agent(update_steps="both")


@pytest.mark.parametrize("encoder_loss", ["curiosity", "critic"])
def test_actor_loss_reaches_the_actor_only(encoder_loss):
    """The joint update sums the actor's loss with the others: its gradient must reach neither the critic
    nor the encoder (DDPGLoss reads the critic's detached weights and the detached features)."""
    up = agent(encoder_loss=encoder_loss)
    td = up.encode(pixel_batch())
    loss, _ = up.ddpg.loss_actor(td)
    loss.backward()
    assert all(p.grad is None for m in (up.modules.critic, up.encoder) for p in m.parameters())
    assert all(p.grad is not None for p in up.modules.actor.parameters())


def test_actor_loss_is_minus_the_mean_of_min_q():
    up = agent(stage="finetune", curiosity=None, smoothing_std=0.0)
    td = up.encode(pixel_batch())
    loss, _ = up.ddpg.loss_actor(td)
    with torch.no_grad():
        a = up.modules.actor.module(td["features"]).clamp(-1 + 1e-6, 1 - 1e-6)
        expect = -_heads(up.modules.critic, td["features"], a).amin(-1).mean()
    assert loss.item() == pytest.approx(expect.item(), rel=1e-5)


def test_terminal_transitions_do_not_bootstrap():
    up = agent(stage="finetune", curiosity=None, gamma=0.9)
    td = up.encode(pixel_batch())
    td["next", "terminated"][:3] = True
    td["next", "done"][:3] = True
    with torch.no_grad():
        value = up.ddpg.value_estimator.value_estimate(td)
    assert torch.equal(value[:3], td["next", "reward"][:3])
    assert not torch.equal(value[3:], td["next", "reward"][3:])


def test_td_target_discounts_by_gamma_to_the_n():
    """n-step batches (steps_to_next_obs = n) bootstrap with gamma ** n."""
    up = agent(stage="finetune", curiosity=None, gamma=0.9, smoothing_std=0.0)
    td = up.encode(pixel_batch())
    with torch.no_grad():
        one = up.ddpg.value_estimator.value_estimate(
            td.clone(False).set("steps_to_next_obs", torch.ones(B, 1, dtype=torch.long)))
        two = up.ddpg.value_estimator.value_estimate(td)
    reward = td["next", "reward"]
    assert torch.allclose(two - reward, 0.9 * (one - reward), atol=1e-6)


def test_diagnostics_reward_by_sound_and_action_saturation():
    up = agent()
    out = up(pixel_batch())
    assert {"intrinsic_reward_sound", "intrinsic_reward_silent", "q_value", "action_saturation"} <= set(out.keys())
    assert 0.0 <= out["action_saturation"].item() <= 1.0
    # pixel_batch has sound in samples 0 and 2: the weighted mean of the two parts is the mean
    assert ((2 * out["intrinsic_reward_sound"] + 4 * out["intrinsic_reward_silent"]) / 6).item() == pytest.approx(
        out["intrinsic_reward"].item(), rel=1e-5)


@pytest.mark.parametrize("precision", ["fp32", "bf16"])
def test_compiled_frozen_encoder_gives_the_eager_updates(precision):
    """compile_frozen_encoder (fine-tuning's frozen encoder through inductor, weights frozen): the same
    features to float rounding (fp32: oneDNN's packed convolutions round differently; bf16: the same bits
    here), so the same parameters after two updates; the state dict keeps its keys."""
    eager = agent(stage="finetune", curiosity=None, precision=precision)
    compiled = agent(stage="finetune", curiosity=None, precision=precision, compile_frozen_encoder=True)
    assert compiled.state_dict().keys() == eager.state_dict().keys()
    assert compiled._compiled_encoder is not None and eager._compiled_encoder is None
    features = [up.encode(pixel_batch())["next", "features"].float() for up in (eager, compiled)]
    torch.testing.assert_close(features[1], features[0], rtol=1e-5, atol=1e-6)
    for seed in range(2):
        for up in (eager, compiled):
            up(pixel_batch(seed=seed))
    for a, b in zip(_params(eager), _params(compiled)):
        torch.testing.assert_close(b, a, rtol=1e-5, atol=1e-6)


# == Defaults, diagnostics and state by hand (written to kill the mutants that survived ``mutmut run``,
# docs/testing.md; each fast and seeded) ==============================================================
# -- ICM / ISCM construction ------------------------------------------------------------------------
def test_icm_defaults_are_the_reference_code_hidden_1024_scales_0p2_beta_0p5_eps_1():
    """ICMLoss(F, A): forward model Linear(F + A, 1024) ReLU Linear(1024, F), inverse model
    Linear(2F, 1024) ReLU Linear(1024, A); icm_scale 0.2, loss_scale 0.2, beta 0.5, eps 1, code form."""
    loss = ICMLoss(F_SMALL, A)
    fm, im = loss.forward_model, loss.inverse_model
    assert (fm[0].in_features, fm[0].out_features, fm[2].out_features) == (F_SMALL + A, 1024, F_SMALL)
    assert (im[0].in_features, im[0].out_features, im[2].out_features) == (2 * F_SMALL, 1024, A)
    assert isinstance(fm[1], torch.nn.ReLU) and isinstance(im[1], torch.nn.ReLU)
    assert (loss.objective, loss.icm_scale, loss.loss_scale, loss.beta, loss.eps) == ("code", 0.2, 0.2, 0.5, 1.0)
    assert not fm[0].bias.any()  # orthogonal init: zero biases


def test_icm_beta_must_lie_in_0_to_1_inclusive():
    """beta = 0 and beta = 1 are accepted; -0.1 and 1.1 are refused with the value."""
    ICMLoss(F_SMALL, A, hidden=8, beta=0.0)
    ICMLoss(F_SMALL, A, hidden=8, beta=1.0)
    for bad in (-0.1, 1.1):
        with pytest.raises(ValueError, match=rf"beta must be in \[0, 1\], got {bad}"):
            ICMLoss(F_SMALL, A, hidden=8, beta=bad)


def test_icm_paper_form_reward_uses_eps_and_diagnostics_are_the_batch_means():
    """Paper form with eps = 2: reward log(beta L_F + (1 - beta) L_I + 2); the outputs forward_error,
    inverse_error and intrinsic_reward are the batch means of L_F, L_I and the reward."""
    loss = ICMLoss(F_SMALL, A, hidden=16, objective="paper", eps=2.0)
    td = feature_batch()
    out = loss(td)
    h, a, h2 = td["features"], td["action"], td["next", "features"]
    l_f = (loss.forward_model(torch.cat([h, a], -1)) - h2).pow(2).mean(-1)
    l_i = (torch.tanh(loss.inverse_model(torch.cat([h, h2], -1))) - a).pow(2).mean(-1)
    reward = torch.log(0.5 * l_f + 0.5 * l_i + 2.0)
    torch.testing.assert_close(td["next", "intrinsic_reward"], reward[:, None].detach())
    assert out["forward_error"].item() == pytest.approx(l_f.mean().item(), rel=1e-5)
    assert out["inverse_error"].item() == pytest.approx(l_i.mean().item(), rel=1e-5)
    assert out["intrinsic_reward"].item() == pytest.approx(reward.mean().item(), rel=1e-5)
    assert loss.intrinsic_reward(td).shape == (B, 1)


def test_icm_code_form_loss_scale_and_icm_scale_multiply():
    """Code form with icm_scale 0.5, loss_scale 0.1: loss_forward = 0.05 mean ||dF||,
    loss_inverse = 0.05 mean ||dI||, reward 0.5 log(||dF|| + 1)."""
    loss = ICMLoss(F_SMALL, A, hidden=16, icm_scale=0.5, loss_scale=0.1)
    td = feature_batch()
    out = loss(td)
    h, a, h2 = td["features"], td["action"], td["next", "features"]
    n_f = (loss.forward_model(torch.cat([h, a], -1)) - h2).norm(dim=-1)
    n_i = (torch.tanh(loss.inverse_model(torch.cat([h, h2], -1))) - a).norm(dim=-1)
    assert out["loss_forward"].item() == pytest.approx(0.05 * n_f.mean().item(), rel=1e-5)
    assert out["loss_inverse"].item() == pytest.approx(0.05 * n_i.mean().item(), rel=1e-5)
    torch.testing.assert_close(td["next", "intrinsic_reward"], (0.5 * torch.log(n_f + 1))[:, None].detach())


def test_iscm_defaults_omega_100_head_128_dropout_0p5_and_icm_arguments_passed_on():
    """ISCMLoss: class weights [1, 100]; head Linear(F, 128) ReLU Dropout(0.5) Linear(128, 2 or 36);
    hidden, loss_scale, beta and eps reach the ICM part; the regressor's audio encoder is seed 0's."""
    loss = ISCMLoss(F_SMALL, A)
    assert loss.class_weight.tolist() == [1.0, 100.0]
    head = loss.crossmodal
    assert [type(m) for m in head] == [torch.nn.Linear, torch.nn.ReLU, torch.nn.Dropout, torch.nn.Linear]
    assert (head[0].in_features, head[0].out_features, head[2].p, head[3].out_features) == (F_SMALL, 128, 0.5, 2)
    assert loss.forward_model[0].out_features == 1024
    assert (loss.crossmodal_scale, loss.alpha, loss.lam, loss.batch_mean_crossmodal) == (0.8, 0.2, 0.8, False)
    other = ISCMLoss(F_SMALL, A, hidden=12, loss_scale=0.3, beta=0.4, eps=2.5, icm_scale=0.6, objective="paper")
    assert other.forward_model[0].out_features == 12
    assert (other.loss_scale, other.beta, other.eps, other.icm_scale, other.objective) == (0.3, 0.4, 2.5, 0.6, "paper")
    reg = ISCMLoss(F_SMALL, A, hidden=8, mode="regressor")
    assert reg.crossmodal[3].out_features == 36 and loss.audio_encoder is None
    torch.testing.assert_close(reg.audio_encoder.net[0].weight, RandomAudioEncoder(3, seed=0).net[0].weight)
    assert ISCMLoss(F_SMALL, A, hidden=8, crossmodal_hidden=5).crossmodal[0].out_features == 5


def test_iscm_alpha_and_lam_must_lie_in_0_to_1_inclusive():
    """alpha, lam in {0, 1} accepted; 1.5 and -0.1 refused, naming the argument and the value."""
    for name in ("alpha", "lam"):
        for ok in (0.0, 1.0):
            ISCMLoss(F_SMALL, A, hidden=8, **{name: ok})
        for bad in (1.5, -0.1):
            with pytest.raises(ValueError, match=rf"^{name} must be in \[0, 1\], got {bad}$"):
                ISCMLoss(F_SMALL, A, hidden=8, **{name: bad})
    with pytest.raises(ValueError, match="allowed: discriminator, regressor"):
        ISCMLoss(F_SMALL, A, hidden=8, mode="both")


def test_iscm_paper_regressor_is_the_per_sample_mean_square_to_the_frozen_encoder():
    """Paper form, regressor: L_C per sample = mean_k (C(h) - phi_A(s))_k^2; loss alpha * mean L_C;
    reward lam log(L_C + eps) + (1 - lam) log(L_D + eps)."""
    loss = ISCMLoss(F_SMALL, A, hidden=16, mode="regressor", objective="paper", alpha=0.3, lam=0.6).eval()
    loss.audio_encoder.noise_std = 0.0
    td = feature_batch()
    out = loss(td)
    h, a, h2 = td["features"], td["action"], td["next", "features"]
    target = loss.audio_encoder.net(td["spectrogram"])
    l_c = (loss.crossmodal(h) - target).pow(2).mean(-1)
    l_d = 0.5 * (loss.forward_model(torch.cat([h, a], -1)) - h2).pow(2).mean(-1) + \
        0.5 * (torch.tanh(loss.inverse_model(torch.cat([h, h2], -1))) - a).pow(2).mean(-1)
    assert out["loss_crossmodal"].item() == pytest.approx(0.3 * l_c.mean().item(), rel=1e-5)
    assert out["crossmodal_error"].item() == pytest.approx(l_c.mean().item(), rel=1e-5)
    expect = 0.6 * torch.log(l_c + 1) + 0.4 * torch.log(l_d + 1)
    torch.testing.assert_close(td["next", "intrinsic_reward"].squeeze(-1), expect.detach(), rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(td["next", "crossmodal_reward"].squeeze(-1), (0.6 * torch.log(l_c + 1)).detach(),
                               rtol=1e-5, atol=1e-6)


# -- twin-Q DDPG loss -------------------------------------------------------------------------------
def test_twin_q_value_loss_metadata_td_error_and_priority():
    """loss_value's metadata: td_error = sum over both heads of (Q_i - y)^2 (also written as the
    priority), pred_value = min(Q1, Q2), target_value = y."""
    up = agent(stage="finetune", curiosity=None, smoothing_std=0.0, gamma=0.9)
    td = up.encode(pixel_batch())
    loss, meta = up.ddpg.loss_value(td)
    q = up.modules.critic.module(td["features"].detach(), td["action"])[1].detach()
    with torch.no_grad():
        y = up.ddpg.value_estimator.value_estimate(td.clone()).reshape(-1, 1)
    torch.testing.assert_close(meta["td_error"], ((q - y) ** 2).sum(-1), rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(td.get(up.ddpg.tensor_keys.priority), meta["td_error"])
    torch.testing.assert_close(meta["pred_value"], q.amin(-1))
    torch.testing.assert_close(meta["target_value"], y[:, 0])
    assert loss.item() == pytest.approx((((q - y) ** 2).mean(0)).sum().item(), rel=1e-5)


# -- the update -------------------------------------------------------------------------------------
def test_optimizer_state_round_trip_restores_every_optimizers_moments_and_steps():
    """optimizer_state_dict / load_optimizer_state_dict: a fresh agent given another's optimizer
    state holds the same RAdam state (step count, first and second moments) for every network."""
    a = agent(seed=2)
    a(pixel_batch(seed=0))
    saved = a.optimizer_state_dict()
    assert set(saved) == {"encoder", "curiosity", "critic", "actor"}
    b = agent(seed=2)
    b.load_optimizer_state_dict(saved)
    for name, opt in b.optimizers.items():
        mine, theirs = opt.state_dict()["state"], saved[name]["state"]
        assert mine.keys() == theirs.keys() and len(mine) > 0
        for idx in mine:
            for key in ("step", "exp_avg", "exp_avg_sq"):
                assert torch.equal(mine[idx][key], theirs[idx][key]), (name, idx, key)
        assert float(mine[0]["step"]) == 1.0


def test_optimizers_are_radam_at_lr_1e_4_for_what_trains():
    """Every network trains with RAdam at the reference's lr 1e-4; a frozen encoder has no optimizer."""
    up = agent()
    assert set(up.optimizers) == {"encoder", "curiosity", "critic", "actor"}
    for opt in up.optimizers.values():
        assert isinstance(opt, torch.optim.RAdam) and opt.defaults["lr"] == 1e-4
    ft = agent(stage="finetune", curiosity=None)
    assert set(ft.optimizers) == {"critic", "actor"}
    assert not any(p.requires_grad for p in ft.encoder.parameters())
    assert agent(stage="finetune", curiosity=None, lr=3e-3).optimizers["actor"].defaults["lr"] == 3e-3


def test_bf16_precision_runs_the_forward_passes_under_cpu_bfloat16_autocast():
    """precision='bf16': the update's autocast context is torch.autocast(cpu, bfloat16); 'fp32': none."""
    up = agent(precision="bf16")
    with up._autocast():
        assert torch.is_autocast_enabled("cpu") and torch.get_autocast_dtype("cpu") == torch.bfloat16
    with agent()._autocast():
        assert not torch.is_autocast_enabled("cpu")
    with pytest.raises(ValueError, match="unknown precision 'fp16'; allowed: fp32, bf16"):
        agent(precision="fp16")


def test_reward_by_sound_is_nan_without_samples_of_that_kind():
    """All-silent batch: the silent mean is the batch mean and the sound mean NaN; no spectrogram: none."""
    reward = torch.arange(4.0)[:, None]
    silent = TensorDict({"spectrogram": -torch.ones(4, 3, 32, 32)}, batch_size=[4])
    out = CuriosityDDPG._reward_by_sound(silent, reward)
    assert math.isnan(out["intrinsic_reward_sound"].item()) and out["intrinsic_reward_silent"].item() == 1.5
    loud = TensorDict({"spectrogram": torch.ones(4, 3, 32, 32)}, batch_size=[4])
    out = CuriosityDDPG._reward_by_sound(loud, reward)
    assert out["intrinsic_reward_sound"].item() == 1.5 and math.isnan(out["intrinsic_reward_silent"].item())
    assert CuriosityDDPG._reward_by_sound(TensorDict({}, batch_size=[4]), reward) == {}


def test_action_saturation_is_the_fraction_of_actor_outputs_beyond_0p95():
    """action_saturation = fraction of |actor(h)| > 0.95 on the batch's (augmented) features after
    the update; q_value = mean min(Q1, Q2) of the batch actions before the critic's step."""
    up = agent(stage="finetune", curiosity=None, augment=False)
    with torch.no_grad():  # a saturated output unit: half the components beyond 0.95
        last = up.modules.actor.module.policy[-1]
        last.bias[:2] = 10.0
    batch = pixel_batch()
    with torch.no_grad():
        h = up.encoder.module(batch["pixels"])
        q0 = up.modules.critic.module(h, batch["action"])[0].mean()
    out = up(batch)
    with torch.no_grad():
        act = up.modules.actor.module(up.encoder.module(batch["pixels"]))
    assert out["action_saturation"].item() == pytest.approx((act.abs() > 0.95).float().mean().item())
    assert 0.45 <= out["action_saturation"].item() <= 1.0
    assert out["q_value"].item() == pytest.approx(q0.item(), rel=1e-5)
    assert set(out.keys()) == {"loss_value", "loss_actor", "q_value", "action_saturation"}


def test_constructor_refuses_a_curiosity_loss_in_finetuning_and_names_the_allowed_encoder_losses():
    """fine-tuning takes no curiosity loss; encoder_loss outside {curiosity, critic, none} is refused,
    listing critic, none where there is no curiosity loss."""
    modules = make_agent_modules(A, "lite", hidden=8)
    with pytest.raises(ValueError, match="fine-tuning uses the extrinsic reward and no curiosity loss"):
        CuriosityDDPG(modules, ICMLoss(modules.feature_dim, A, hidden=8), stage="finetune")
    with pytest.raises(ValueError,
                       match="encoder_loss 'both' is not possible at stage finetune; allowed: critic, none"):
        CuriosityDDPG(modules, None, stage="finetune", encoder_loss="both")
    with pytest.raises(ValueError, match="allowed: curiosity, critic, none"):
        CuriosityDDPG(modules, ICMLoss(modules.feature_dim, A, hidden=8), encoder_loss="both")
    up = CuriosityDDPG(modules, None, stage="finetune")
    assert (up.stage, up.encoder_loss, up.precision) == ("finetune", "none", "fp32")
    assert CuriosityDDPG(make_agent_modules(A, "lite", hidden=8),
                         ICMLoss(1568, A, hidden=8)).encoder_loss == "curiosity"


def test_a_pretraining_update_reports_its_losses_reward_and_diagnostics_under_their_logged_names():
    """The keys CuriosityDDPG returns are the CSV names the trainer logs (``train/<key>``) and the
    report reads: the losses, the intrinsic reward (mean and by sound), the Q and saturation diagnostics."""
    updater = agent("pretrain", "iscm")
    out = updater(pixel_batch())
    expected = {"loss_value", "loss_actor", "intrinsic_reward", "intrinsic_reward_sound", "intrinsic_reward_silent",
                "q_value", "action_saturation"}
    assert expected <= set(out.keys()), sorted(out.keys())
    assert torch.isfinite(out["intrinsic_reward"]) and out["intrinsic_reward"].ndim == 0
