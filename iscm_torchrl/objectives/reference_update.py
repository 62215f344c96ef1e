"""The paper code's agent update in plain PyTorch: the oracle that tests/objectives/test_parity.py and
benchmarks/update.py compare :class:`~iscm_torchrl.objectives.CuriosityDDPG` with (not used in training).

Written from the semantics of xf-zhao/ISCM at cc40d77 (``agent/icm.py`` ``ICMAgent.update``,
``agent/ddpg.py`` ``DDPGAgent.update_critic`` / ``update_actor`` / ``init_from``, ``utils.py``
``RandomShiftsAug``, ``TruncatedNormal``, ``soft_update_params``), with no TorchRL and no
TensorDict: the reference's own formulations where ours differ in form (the augmentation by
``grid_sample`` on floats, ``pixels / 255 - 0.5`` before the first convolution, one optimizer per
network, ``torch.norm``, ``nn.CrossEntropyLoss(weight=[1, 100])``). It borrows only the network
classes' weights (``iscm_torchrl.networks``, the curiosity models), copied at construction.

Random draws come from the same sources as :class:`~iscm_torchrl.objectives.CuriosityDDPG`
takes them, in the same order, so that both see the same numbers: the shifts (obs, then next obs)
and the two smoothing-noise draws (TD target, then actor loss) from ``generator``; dropout and the
regressor's input noise from torch's global generator. The reference's env never ends an episode
with discount 0, so this update bootstraps every transition (``discount = gamma ** n``); ours
does not bootstrap from a terminal state (a deviation the README lists).
"""

from __future__ import annotations

import copy

import torch
from torch import nn
from torch.nn import functional as F

__all__ = ["ReferenceUpdate", "reference_init_from"]


def _random_shift(x: torch.Tensor, pad: int, generator: torch.Generator) -> torch.Tensor:
    """The reference's ``RandomShiftsAug``: replicate pad, integer shift by ``grid_sample``."""
    x = x.float()
    n, _, h, w = x.shape
    x = F.pad(x, (pad,) * 4, "replicate")
    eps = 1.0 / (h + 2 * pad)
    arange = torch.linspace(-1.0 + eps, 1.0 - eps, h + 2 * pad, device=x.device)[:h]
    arange = arange.unsqueeze(0).repeat(h, 1).unsqueeze(2)
    base_grid = torch.cat([arange, arange.transpose(1, 0)], dim=2).unsqueeze(0).repeat(n, 1, 1, 1)
    shift = torch.randint(0, 2 * pad + 1, (n, 1, 1, 2), generator=generator, device=x.device).float()
    return F.grid_sample(x, base_grid + shift * 2.0 / (h + 2 * pad), padding_mode="zeros", align_corners=False)


def _sample(mu: torch.Tensor, std: float, clip: float | None, generator: torch.Generator) -> torch.Tensor:
    """``TruncatedNormal(mu, std).sample(clip)``: clipped noise, a straight-through clamp to +-(1 - 1e-6)."""
    eps = torch.randn(mu.shape, generator=generator, device=mu.device) * std
    if clip is not None:
        eps = eps.clamp(-clip, clip)
    x = mu + eps
    return x - x.detach() + x.clamp(-1.0 + 1e-6, 1.0 - 1e-6).detach()


def reference_init_from(fresh: dict[str, nn.Module], pretrained: dict[str, nn.Module], rerandom: tuple[str, ...],
                        weight_init) -> nn.Module:
    """``DDPGAgent.init_from``: into the ``fresh`` agent's networks copy the ``pretrained`` encoder,
    actor and critic trunk, then re-initialise the parts in ``rerandom``; returns the target critic,
    a copy of the fresh critic made before any of that (the agent's constructor makes it)."""
    target = copy.deepcopy(fresh["critic"])
    for name in ("encoder", "actor"):
        fresh[name].load_state_dict(pretrained[name].state_dict())
    fresh["critic"].trunk.load_state_dict(pretrained["critic"].trunk.state_dict())
    for name in rerandom:
        fresh[name].apply(weight_init)
    return target


class ReferenceUpdate:
    """One update of the reference's ICM agent (``icm is not None``; with ``crossmodal`` for ISCM)
    or of its DDPG fine-tuning (``icm is None``, extrinsic reward, encoder frozen).

    Args:
        encoder: an :class:`~iscm_torchrl.networks.Encoder` (its ``convnet`` is used as the reference's).
        actor, critic: :class:`~iscm_torchrl.networks.Actor`, :class:`~iscm_torchrl.networks.TwinCritic`.
        icm: an ``ICMLoss`` or ``ISCMLoss`` (its ``forward_model``, ``inverse_model``, ``crossmodal``,
            ``audio_encoder`` and ``mode``), or ``None``.
        target_critic: the target critic's start (default: a copy of ``critic``).
        encoder_trains: pre-training's ``update_encoder=True``.
    """

    def __init__(self, encoder, actor, critic, icm=None, *, target_critic=None, encoder_trains=True, gamma=0.99,
                 tau=0.01, lr=1e-4, icm_scale=0.2, crossmodal_scale=0.8, std=0.2, std_clip=0.3, seed=0):
        # as the reference: NCHW
        self.convnet = copy.deepcopy(encoder.convnet).to(memory_format=torch.contiguous_format)
        self.actor, self.critic = copy.deepcopy(actor), copy.deepcopy(critic)
        self.critic_target = copy.deepcopy(target_critic if target_critic is not None else critic)
        self.icm = None if icm is None else copy.deepcopy(icm)
        self.reward_free = icm is not None
        self.crossmodal = getattr(self.icm, "crossmodal", None)
        self.gamma, self.tau, self.icm_scale, self.crossmodal_scale = gamma, tau, icm_scale, crossmodal_scale
        self.std, self.std_clip = std, std_clip
        self.generator = torch.Generator().manual_seed(seed)
        radam = lambda m: torch.optim.RAdam(m.parameters(), lr=lr)  # noqa: E731
        self.encoder_opt = radam(self.convnet) if encoder_trains else None
        self.actor_opt, self.critic_opt = radam(self.actor), radam(self.critic)
        if self.icm is not None:
            self.icm_opt = torch.optim.RAdam([*self.icm.forward_model.parameters(),
                                              *self.icm.inverse_model.parameters()], lr=lr)
            self.crossmodal_opt = radam(self.crossmodal) if self.crossmodal is not None else None
            if self.crossmodal is not None and self.icm.mode == "discriminator":
                self.criterion = nn.CrossEntropyLoss(weight=torch.tensor([1.0, 100.0]))
            else:
                self.criterion = nn.MSELoss()

    def encode(self, pixels: torch.Tensor) -> torch.Tensor:
        return self.convnet(pixels / 255.0 - 0.5).flatten(1)

    def icm_errors(self, obs, action, next_obs):
        next_hat = self.icm.forward_model(torch.cat([obs, action], -1))
        action_hat = torch.tanh(self.icm.inverse_model(torch.cat([obs, next_obs], -1)))
        return (torch.norm(next_obs - next_hat, dim=-1, p=2, keepdim=True),
                torch.norm(action - action_hat, dim=-1, p=2, keepdim=True))

    def cross_target(self, spectrogram):
        if self.icm.mode == "discriminator":
            return ((spectrogram > -0.99).sum(dim=[1, 2, 3]) > 1).long()
        noisy = spectrogram + torch.randn(spectrogram.size()) * 0.01
        return self.icm.audio_encoder.net(noisy)

    def __call__(self, batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """One update on ``batch`` (plain tensors: pixels, action, next_pixels, reward, steps,
        spectrogram); returns the losses and the reward, detached."""
        action = batch["action"]
        discount = self.gamma ** batch["steps"].float()
        obs = self.encode(_random_shift(batch["pixels"], 4, self.generator))
        with torch.no_grad():
            next_obs = self.encode(_random_shift(batch["next_pixels"], 4, self.generator))
        out = {}
        reward = self._update_curiosity(obs, action, next_obs, batch, out) if self.reward_free else batch["reward"]
        out["reward"] = reward
        # ICMAgent.update hands the critic detached features; DDPGAgent.update (URLB's DDPG, the
        # encoder trained in fine-tuning) does not, and steps the encoder with the critic.
        critic_trains_encoder = self.encoder_opt is not None and not self.reward_free
        critic_obs = obs if critic_trains_encoder else obs.detach()
        obs, next_obs = obs.detach(), next_obs.detach()
        out["loss_value"] = self._update_critic(critic_obs, action, reward, discount, next_obs, critic_trains_encoder)
        out["loss_actor"] = self._update_actor(obs)
        with torch.no_grad():  # soft update
            for p, tp in zip(self.critic.parameters(), self.critic_target.parameters()):
                tp.data.copy_(self.tau * p.data + (1 - self.tau) * tp.data)
        return {k: v.detach() for k, v in out.items()}

    def _update_curiosity(self, obs, action, next_obs, batch, out: dict) -> torch.Tensor:
        """ICMAgent.update's curiosity step (and the crossmodal model's): the losses into ``out``;
        returns the intrinsic reward after the step."""
        if self.encoder_opt is not None:
            self.encoder_opt.zero_grad(set_to_none=True)
        loss = 0.0
        intr_cross_reward = 0.0
        if self.crossmodal is not None:
            cross_obs = self.cross_target(batch["spectrogram"])
            self.crossmodal_opt.zero_grad(set_to_none=True)
            cross_loss = self.criterion(self.crossmodal(obs), cross_obs) * self.crossmodal_scale
            with torch.no_grad():
                error = self.criterion(self.crossmodal(obs), cross_obs)
                intr_cross_reward = torch.log(error + 1.0) * self.crossmodal_scale
            out["loss_crossmodal"] = cross_loss
            loss = cross_loss
        forward_error, backward_error = self.icm_errors(obs, action, next_obs)
        self.icm_opt.zero_grad(set_to_none=True)
        icm_loss = (forward_error.mean() + backward_error.mean()) * self.icm_scale * 0.2
        out["loss_icm"] = icm_loss
        (icm_loss + loss).backward()
        if self.crossmodal_opt is not None:
            self.crossmodal_opt.step()
        self.icm_opt.step()
        if self.encoder_opt is not None:
            self.encoder_opt.step()
        with torch.no_grad():
            forward_error, _ = self.icm_errors(obs, action, next_obs)
            return torch.log(forward_error + 1.0) * self.icm_scale + intr_cross_reward

    def _update_critic(self, obs, action, reward, discount, next_obs, trains_encoder: bool) -> torch.Tensor:
        """DDPGAgent.update_critic: both Q heads regress the smoothed, clipped double-Q target."""
        with torch.no_grad():
            next_action = _sample(self.actor(next_obs), self.std, self.std_clip, self.generator)
            _, target_heads = self.critic_target(next_obs, next_action)
            target_q = reward + discount * target_heads.min(-1, keepdim=True).values
        _, heads = self.critic(obs, action)
        critic_loss = F.mse_loss(heads[:, :1], target_q) + F.mse_loss(heads[:, 1:], target_q)
        if trains_encoder:
            self.encoder_opt.zero_grad(set_to_none=True)
        self.critic_opt.zero_grad(set_to_none=True)
        critic_loss.backward()
        self.critic_opt.step()
        if trains_encoder:
            self.encoder_opt.step()
        return critic_loss

    def _update_actor(self, obs) -> torch.Tensor:
        """DDPGAgent.update_actor: -min(Q1, Q2) at a smoothed action of the stepped critic."""
        policy_action = _sample(self.actor(obs), self.std, self.std_clip, self.generator)
        _, heads = self.critic(obs, policy_action)
        actor_loss = -heads.min(-1, keepdim=True).values.mean()
        self.actor_opt.zero_grad(set_to_none=True)
        actor_loss.backward()
        self.actor_opt.step()
        return actor_loss
