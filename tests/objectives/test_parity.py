"""Parity with the paper's code: one CuriosityDDPG update equals the reference's update, written in
plain PyTorch from xf-zhao/ISCM (iscm_torchrl/objectives/reference_update.py), on the same weights, batch and
random draws: losses, intrinsic reward and every network's parameters after two updates, for ICM,
ISCM and ISCM/Reg pre-training, fine-tuning from init=full and init=pr, and both DDPGs from scratch."""

import copy

import pytest
import torch
from tensordict import TensorDict

from iscm_torchrl.networks import make_agent_modules, orthogonal_init
from iscm_torchrl.objectives import CuriosityDDPG, ICMLoss, ISCMLoss
from iscm_torchrl.objectives.reference_update import ReferenceUpdate, reference_init_from
from iscm_torchrl.trainer.build import load_pretrained

A, B, HIDDEN, SEED = 4, 16, 32, 5
# float32 tolerance, loosened by the reference's augmentation: grid_sample at integer offsets
# returns pixels within 0.004 of the integer crop (checked in test_shift_equals_grid_sample).
RTOL, ATOL = 2e-4, 2e-6


def batch(seed=0):
    g = torch.Generator().manual_seed(seed)
    px = lambda: torch.randint(0, 256, (B, 9, 84, 84), generator=g, dtype=torch.uint8)  # noqa: E731
    spectrogram = -torch.ones(B, 3, 32, 32)
    spectrogram[: B // 4, :, 4:8, 4:8] = torch.rand(B // 4, 3, 4, 4, generator=g)  # a quarter with sound
    return TensorDict({"pixels": px(), "action": torch.rand(B, A, generator=g) * 2 - 1, "spectrogram": spectrogram,
                       ("next", "pixels"): px(), ("next", "reward"): torch.randn(B, 1, generator=g),
                       ("next", "done"): torch.zeros(B, 1, dtype=torch.bool),
                       ("next", "terminated"): torch.zeros(B, 1, dtype=torch.bool),
                       "steps_to_next_obs": torch.full((B, 1), 2)}, batch_size=[B])


def plain(td):
    return {"pixels": td["pixels"], "action": td["action"], "next_pixels": td["next", "pixels"],
            "reward": td["next", "reward"], "steps": td["steps_to_next_obs"], "spectrogram": td["spectrogram"]}


def curiosity_for(kind, f):
    if kind == "icm":
        return ICMLoss(f, A, hidden=HIDDEN)
    return ISCMLoss(f, A, hidden=HIDDEN, mode="regressor" if kind == "iscm_reg" else "discriminator")


def close(a, b, what):
    assert torch.allclose(a, b, rtol=RTOL, atol=ATOL), f"{what}: max diff {(a - b).abs().max().item():.3g}"


def compare_params(ours: torch.nn.Module, ref: torch.nn.Module, what: str):
    for (name, p), q in zip(ours.named_parameters(), ref.parameters(), strict=True):
        close(p.detach(), q.detach(), f"{what}.{name}")


def run_both(up: CuriosityDDPG, ref: ReferenceUpdate, updates=2):
    outs = []
    for i in range(updates):
        td = batch(i)
        torch.manual_seed(100 + i)  # dropout and the regressor's input noise
        mine = up(td)
        torch.manual_seed(100 + i)
        theirs = ref(plain(td))
        outs.append((mine, theirs))
    return outs


def check_losses(mine, theirs, curiosity: bool):
    close(mine["loss_value"], theirs["loss_value"], "critic loss")
    close(mine["loss_actor"], theirs["loss_actor"], "actor loss")
    if curiosity:
        close(mine["loss_forward"] + mine["loss_inverse"], theirs["loss_icm"], "ICM loss")
        close(mine["intrinsic_reward"], theirs["reward"].mean(), "intrinsic reward")
        if "loss_crossmodal" in theirs:
            close(mine["loss_crossmodal"], theirs["loss_crossmodal"], "crossmodal loss")


def check_networks(up: CuriosityDDPG, ref: ReferenceUpdate):
    compare_params(up.modules.encoder.module.convnet, ref.convnet, "encoder")
    compare_params(up.modules.actor.module, ref.actor, "actor")
    compare_params(up.modules.critic.module, ref.critic, "critic")
    target = copy.deepcopy(up.modules.critic)
    up.ddpg.target_value_network_params.to_module(target)
    compare_params(target.module, ref.critic_target, "target critic")


@pytest.mark.parametrize("kind", ["icm", "iscm", "iscm_reg"])
def test_pretraining_update_equals_the_reference(kind):
    torch.manual_seed(0)
    modules = make_agent_modules(A, "lite", hidden=HIDDEN)
    cur = curiosity_for(kind, modules.feature_dim)
    ref = ReferenceUpdate(modules.encoder.module, modules.actor.module, modules.critic.module, cur, seed=SEED)
    up = CuriosityDDPG(modules, cur, seed=SEED)
    for mine, theirs in run_both(up, ref):
        check_losses(mine, theirs, curiosity=True)
    check_networks(up, ref)
    compare_params(cur.forward_model, ref.icm.forward_model, "ICM forward model")
    compare_params(cur.inverse_model, ref.icm.inverse_model, "ICM inverse model")
    if kind != "icm":
        compare_params(cur.crossmodal, ref.crossmodal, "crossmodal head")


def _pretrained_modules():
    torch.manual_seed(1)
    m = make_agent_modules(A, "lite", hidden=HIDDEN)
    with torch.no_grad():  # a "trained" agent: weights away from any fresh init
        for p in [*m.encoder.parameters(), *m.actor.parameters(), *m.critic.parameters()]:
            p.add_(0.05 * torch.randn_like(p))
    return m


@pytest.mark.parametrize("init", ["full", "pr"])
def test_finetuning_update_equals_the_reference(init):
    pre = _pretrained_modules()
    state = {"encoder": pre.encoder.state_dict(), "actor": pre.actor.state_dict(), "critic": pre.critic.state_dict()}
    torch.manual_seed(2)
    modules = make_agent_modules(A, "lite", hidden=HIDDEN)
    fresh = {"encoder": copy.deepcopy(modules.encoder.module), "actor": copy.deepcopy(modules.actor.module),
             "critic": copy.deepcopy(modules.critic.module)}
    target_critic = copy.deepcopy(modules.critic)
    torch.manual_seed(3)
    load_pretrained(modules, state, init)
    torch.manual_seed(3)
    ref_target = reference_init_from(fresh, {"encoder": pre.encoder.module, "actor": pre.actor.module,
                                             "critic": pre.critic.module},
                                     ("actor", "critic") if init == "pr" else (), orthogonal_init)
    ref = ReferenceUpdate(fresh["encoder"], fresh["actor"], fresh["critic"], None, target_critic=ref_target,
                          encoder_trains=False, seed=SEED)
    up = CuriosityDDPG(modules, None, stage="finetune", target_critic=target_critic, seed=SEED)
    check_networks(up, ref)  # the starting point: what init_from copies and what starts afresh
    encoder_before = copy.deepcopy(modules.encoder.module)
    for mine, theirs in run_both(up, ref):
        check_losses(mine, theirs, curiosity=False)
    check_networks(up, ref)
    compare_params(modules.encoder.module, encoder_before, "frozen encoder")


@pytest.mark.parametrize("encoder_loss", ["none", "critic"])
def test_ddpg_from_scratch_equals_the_reference(encoder_loss):
    """``none``: the reference's DDPG (random encoder frozen); ``critic``: URLB's (trained by the critic)."""
    torch.manual_seed(4)
    modules = make_agent_modules(A, "lite", hidden=HIDDEN)
    ref = ReferenceUpdate(modules.encoder.module, modules.actor.module, modules.critic.module, None,
                          encoder_trains=encoder_loss == "critic", seed=SEED)
    up = CuriosityDDPG(modules, None, stage="finetune", encoder_loss=encoder_loss, seed=SEED)
    for mine, theirs in run_both(up, ref):
        check_losses(mine, theirs, curiosity=False)
    check_networks(up, ref)


def test_init_full_copies_the_trunk_and_keeps_fresh_heads_and_target():
    pre = _pretrained_modules()
    state = {"encoder": pre.encoder.state_dict(), "actor": pre.actor.state_dict(), "critic": pre.critic.state_dict()}
    torch.manual_seed(2)
    modules = make_agent_modules(A, "lite", hidden=HIDDEN)
    fresh_critic = copy.deepcopy(modules.critic.module)
    load_pretrained(modules, state, "full")
    critic = modules.critic.module
    compare_params(critic.trunk, pre.critic.module.trunk, "trunk")
    compare_params(critic.q1, fresh_critic.q1, "Q1 head")
    compare_params(critic.q2, fresh_critic.q2, "Q2 head")
    assert not torch.allclose(critic.q1[0].weight, pre.critic.module.q1[0].weight)
