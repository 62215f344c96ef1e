"""Curiosity losses, twin-Q DDPG loss and the update: defaults, diagnostics and state, by hand.

Written to kill the mutants that survived ``mutmut run`` (docs/testing.md). Each test is fast
(well under a second) and seeded.
"""

import math

import pytest
import torch
from tensordict import TensorDict

from iscm_torchrl.networks import make_agent_modules
from iscm_torchrl.objectives import CuriosityDDPG, ICMLoss, ISCMLoss, RandomAudioEncoder

from .test_objectives import F_SMALL, A, B, agent, feature_batch, pixel_batch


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
