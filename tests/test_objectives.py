"""ICM / ISCM losses and their update with DDPGLoss, on synthetic tensordicts."""

import copy
import math

import pytest
import torch
from tensordict import TensorDict

from iscm_torchrl.networks import Encoder, RandomShift, exploration_noise, make_agent_modules
from iscm_torchrl.objectives import CuriosityDDPG, ICMLoss, ISCMLoss

A, F_SMALL, B = 4, 8, 6


def feature_batch(b=B, f=F_SMALL, events=None, seed=0):
    g = torch.Generator().manual_seed(seed)
    td = TensorDict({"features": torch.randn(b, f, generator=g), "action": torch.rand(b, A, generator=g) * 2 - 1,
                     ("next", "features"): torch.randn(b, f, generator=g),
                     "spectrogram": torch.rand(b, 3, 32, 32, generator=g) * 2 - 1}, batch_size=[b])
    td["sound_event"] = events if events is not None else torch.rand(b, 3, generator=g) < 0.4
    return td


def pixel_batch(b=B, seed=0):
    g = torch.Generator().manual_seed(seed)
    px = lambda: torch.randint(0, 256, (b, 9, 84, 84), generator=g, dtype=torch.uint8)  # noqa: E731
    return TensorDict({"pixels": px(), "action": torch.rand(b, A, generator=g) * 2 - 1,
                       "sound_event": torch.rand(b, 3, generator=g) < 0.4,
                       "spectrogram": torch.rand(b, 3, 32, 32, generator=g) * 2 - 1,
                       ("next", "pixels"): px(), ("next", "reward"): torch.randn(b, 1, generator=g),
                       ("next", "done"): torch.zeros(b, 1, dtype=torch.bool),
                       ("next", "terminated"): torch.zeros(b, 1, dtype=torch.bool),
                       "steps_to_next_obs": torch.full((b, 1), 2)}, batch_size=[b])


def agent(stage="pretrain", curiosity="iscm", seed=0, **kw):
    torch.manual_seed(seed)
    modules = make_agent_modules(A, "lite", hidden=32)
    if curiosity == "icm":
        cur = ICMLoss(modules.feature_dim, A, hidden=32)
    elif curiosity in ("iscm", "iscm_reg"):
        cur = ISCMLoss(modules.feature_dim, A, hidden=32, mode="regressor" if curiosity == "iscm_reg" else "discriminator")
    else:
        cur = None
    return CuriosityDDPG(modules, cur, stage=stage, seed=seed, **kw)


def test_encoder_feature_sizes():
    assert Encoder("paper").out_dim == 39200
    assert Encoder("lite").out_dim == 1568 <= 4096
    assert Encoder("lite")(torch.zeros(2, 9, 84, 84, dtype=torch.uint8)).shape == (2, 1568)
    with pytest.raises(ValueError, match="unknown encoder size 'huge'; allowed: paper, lite"):
        Encoder("huge")


def test_random_shift_and_noise():
    x = torch.arange(2 * 1 * 84 * 84, dtype=torch.float32).reshape(2, 1, 84, 84)
    y = RandomShift(4)(x, torch.Generator().manual_seed(0))
    assert y.shape == x.shape and not torch.equal(x, y)
    a = torch.zeros(1000, 4)
    n = exploration_noise(a, generator=torch.Generator().manual_seed(0))
    assert n.abs().max() <= 0.3 + 1e-6 and n.std().item() == pytest.approx(0.2 * 0.93, rel=0.1)


def test_icm_reward_matches_hand_computation():
    loss = ICMLoss(F_SMALL, A, hidden=16, beta=0.5, eps=1.0)
    td = feature_batch()
    out = loss(td)
    h, a, h2 = td["features"], td["action"], td["next", "features"]
    l_f = (loss.forward_model(torch.cat([h, a], -1)) - h2).pow(2).mean(-1)
    l_i = (torch.tanh(loss.inverse_model(torch.cat([h, h2], -1))) - a).pow(2).mean(-1)
    expect = torch.log(0.5 * l_f + 0.5 * l_i + 1.0)
    assert torch.allclose(td["next", "intrinsic_reward"].squeeze(-1), expect)
    assert out["loss_forward"].item() == pytest.approx(0.5 * l_f.mean().item(), rel=1e-5)
    assert out["loss_inverse"].item() == pytest.approx(0.5 * l_i.mean().item(), rel=1e-5)
    for v in out.values():
        assert torch.isfinite(v).all()


@pytest.mark.parametrize("mode", ["discriminator", "regressor"])
def test_iscm_reward_matches_hand_computation(mode):
    loss = ISCMLoss(F_SMALL, A, hidden=16, mode=mode, lam=0.8, alpha=0.2).eval()  # eval: no dropout
    td = feature_batch()
    out = loss(td)
    l_f, l_i = loss.dynamics_errors(td)
    l_d = 0.5 * l_f + 0.5 * l_i
    pred = loss.crossmodal(td["features"])
    if mode == "discriminator":
        y = td["sound_event"].any(-1).float()
        logp = torch.log_softmax(pred, -1)
        l_c = -(100 * y * logp[:, 1] + (1 - y) * logp[:, 0])
    else:
        torch.manual_seed(5)
        l_c = loss.crossmodal_error(td)  # the target's input noise is random: compare the formula
    expect = 0.8 * torch.log(l_c + 1) + 0.2 * torch.log(l_d + 1)
    if mode == "discriminator":
        assert torch.allclose(td["next", "intrinsic_reward"].squeeze(-1), expect, atol=1e-5)
        assert out["loss_crossmodal"].item() == pytest.approx(0.2 * l_c.mean().item(), rel=1e-5)
    assert out["loss_forward"].item() == pytest.approx(0.8 * 0.5 * l_f.mean().item(), rel=1e-5)
    for v in out.values():
        assert torch.isfinite(v).all()


def test_batch_mean_crossmodal_reward_option():
    td = feature_batch()
    loss = ISCMLoss(F_SMALL, A, hidden=16, batch_mean_crossmodal=True).eval()
    loss(td)
    l_f, l_i = loss.dynamics_errors(td)
    l_c = loss.crossmodal_error(td)
    expect = 0.8 * math.log(l_c.mean().item() + 1) + 0.2 * torch.log(0.5 * l_f + 0.5 * l_i + 1)
    assert torch.allclose(td["next", "intrinsic_reward"].squeeze(-1), expect, atol=1e-5)


def test_omega_weights_the_sound_samples():
    events = torch.tensor([[False, True, False], [False, False, False]] * 3)
    td = feature_batch(events=events)
    heavy = ISCMLoss(F_SMALL, A, hidden=16, omega=100.0).eval()
    light = copy.deepcopy(heavy)
    light.omega = 1.0
    a, b = heavy.crossmodal_error(td), light.crossmodal_error(td)
    sound = events.any(-1)
    assert torch.allclose(a[sound], 100 * b[sound])
    assert torch.allclose(a[~sound], b[~sound])


def test_set_keys_renames():
    loss = ICMLoss(F_SMALL, A, hidden=16)
    loss.set_keys(features="h", intrinsic_reward=("next", "curiosity"))
    td = feature_batch().rename_key_("features", "h")
    loss(td)
    assert ("next", "curiosity") in td.keys(True)


def _grad_norm(module):
    return sum(p.grad.abs().sum().item() for p in module.parameters() if p.grad is not None)


def test_encoder_gradient_from_critic_and_crossmodal_not_from_actor():
    up = agent()
    losses = up.losses(pixel_batch())
    enc = up.encoder.encoder
    for name, expect_grad in (("loss_value", True), ("loss_crossmodal", True), ("loss_actor", False)):
        up.optimizer.zero_grad(set_to_none=True)
        losses[name].backward(retain_graph=True)
        assert (_grad_norm(enc) > 0) == expect_grad, name
    up.optimizer.zero_grad(set_to_none=True)
    losses["loss_actor"].backward(retain_graph=True)
    assert _grad_norm(up.modules.actor) > 0


def _params(module):
    return [p.detach().clone() for p in module.parameters()]


def test_frozen_encoder_stays_bit_identical_in_finetuning():
    up = agent(stage="finetune", curiosity=None)
    before = _params(up.encoder)
    actor_before = _params(up.modules.actor)
    for seed in range(3):
        up(pixel_batch(seed=seed))
    assert all(torch.equal(a, b) for a, b in zip(before, _params(up.encoder)))
    assert not all(torch.equal(a, b) for a, b in zip(actor_before, _params(up.modules.actor)))


def test_regressor_audio_encoder_never_changes():
    up = agent(curiosity="iscm_reg")
    audio = up.curiosity.audio_encoder
    before = _params(audio)
    for seed in range(3):
        up(pixel_batch(seed=seed))
    assert all(torch.equal(a, b) for a, b in zip(before, _params(audio)))
    assert not any(p.requires_grad for p in audio.parameters())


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
    assert not all(torch.equal(x, y) for x, y in zip(_params(a.modules.value), _params(b.modules.value)))


def test_same_seed_same_first_updates():
    runs = []
    for _ in range(2):
        up = agent(seed=3)
        torch.manual_seed(11)  # dropout
        metrics = [up(pixel_batch(seed=s)) for s in range(2)]
        runs.append((_params(up), metrics))
    assert all(torch.equal(x, y) for x, y in zip(runs[0][0], runs[1][0]))
    assert all((m1 == m2).all() for m1, m2 in zip(runs[0][1], runs[1][1]))


def test_soft_update_moves_the_target_critic():
    up = agent()
    target = [p.clone() for p in up.ddpg.target_value_network_params.values(True, True)]
    up(pixel_batch())
    after = list(up.ddpg.target_value_network_params.values(True, True))
    assert any(not torch.equal(a, b) for a, b in zip(target, after))


def test_bad_stage_and_combinations():
    with pytest.raises(ValueError, match="unknown stage 'train'; allowed: pretrain, finetune"):
        agent(stage="train")
    with pytest.raises(ValueError, match="pre-training needs a curiosity loss"):
        agent(stage="pretrain", curiosity=None)
    with pytest.raises(ValueError, match="unknown ISCM mode"):
        ISCMLoss(F_SMALL, A, mode="both")


def test_one_encoder_pass_with_gradient_per_update():
    """The critic and curiosity losses share one encoder pass (SharedEncoder.provide)."""
    up = agent()
    calls = []
    hook = up.encoder.encoder.register_forward_hook(lambda m, i, o: calls.append(torch.is_grad_enabled()))
    up.losses(pixel_batch())
    hook.remove()
    assert calls == [False, True]  # next features without gradient, then the batch's, once


def test_td_target_discounts_by_gamma_to_the_n():
    """n-step batches (steps_to_next_obs = n) bootstrap with gamma ** n."""
    up = agent(stage="finetune", curiosity=None, gamma=0.9)
    batch = pixel_batch()
    td = batch.clone(False)
    with torch.no_grad():
        td["next", "features"] = up.encoder.encoder(td["next", "pixels"])
        one = up.ddpg.value_estimator.value_estimate(td.clone(False).set("steps_to_next_obs", torch.ones(B, 1, dtype=torch.long)))
        two = up.ddpg.value_estimator.value_estimate(td)
        reward = td["next", "reward"]
    assert torch.allclose((two - reward), 0.9 * (one - reward), atol=1e-5)
