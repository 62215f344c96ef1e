"""One agent update: a curiosity loss, then TorchRL's DDPG losses, each with its own RAdam step.

:class:`CuriosityDDPG` runs, on a batch sampled from the replay buffer (already n-step: its
``next`` is n steps ahead and ``steps_to_next_obs`` says n, as ``MultiStepTransform`` makes it),
what the paper's code (``agent/icm.py``, ``agent/ddpg.py`` of xf-zhao/ISCM) runs:

1. random-shift augmentation of ``pixels`` and ``("next", "pixels")`` (independent shifts);
2. features ``h = phi(pixels)`` (with gradient where the encoder trains) and ``h' = phi(next pixels)``
   (without);
3. pre-training: the curiosity loss (``ICMLoss`` / ``ISCMLoss``) and one step of the encoder's and
   the curiosity models' optimizers; then the intrinsic reward with the stepped models, written at
   ``("next", "intrinsic_reward")``;
4. the critic: ``TwinQDDPGLoss.loss_value`` on detached features, the reward key
   ``intrinsic_reward`` (pre-training) or ``reward`` (fine-tuning), TD(0) targets
   ``r + gamma ** steps_to_next_obs * min(Q1', Q2')`` from the target critic at a smoothed next
   action of the online actor; one step of the critic's optimizer;
5. the actor: ``loss_actor``, ``-min(Q1, Q2)`` of the stepped critic at a smoothed action, on
   detached features; one step of the actor's optimizer;
6. ``SoftUpdate`` of the target critic (tau 0.01).

That is ``update_steps="sequential"``, the reference's. ``"joint"``: every loss of
steps 3-5 on the models as they were before the update (the intrinsic reward and the actor's critic
included), one backward of their sum, then every optimizer's step. ``critic_regression`` is
:class:`TwinQDDPGLoss`'s ``regression``: ``"heads"`` (the reference's) or ``"min"`` (the minimum alone).

Two settings change the actor's part, both off by default (the reference's agent):
``actor_warmup=K`` leaves the actor unstepped for the stage's first K updates, so that it first follows
a critic that has fitted K batches: a critic warm-up, TD3's delayed actor taken as one delay at the
start (sfujim/TD3 ``TD3.py`` steps the actor every ``policy_freq``-th critic update, 2; TorchRL's
``sota-implementations/td3`` the same as ``optim.policy_update_delay``); the target critic's soft
update goes on every update, as here otherwise. ``pre_tanh_weight=w`` adds
``w * mean_batch(sum_actions(u ** 2))`` on the actor's pre-tanh outputs ``u`` to its loss (rlkit's
``policy_pre_activation_weight``, ``rlkit/torch/ddpg/ddpg.py``, the same form; default 0 there too): a
saturated tanh has almost no gradient to leave its bound, and the penalty pulls ``u`` back.
:attr:`updates` counts the updates (the trainer restores it on a resume).

What trains the encoder is ``encoder_loss``: ``"curiosity"`` (pre-training's default, the
reference), ``"critic"`` (URLB's DDPG: the critic loss, through ``h``), or ``"none"`` (frozen:
fine-tuning's default, DDPG from scratch of the reference included). The actor never does.

``precision="bf16"`` runs the forward passes under ``torch.autocast`` (bfloat16 matrix products and
convolutions where the CPU has them); weights, optimizer state, targets, rewards and losses stay fp32.
``compile_frozen_encoder=True`` runs a frozen encoder (``encoder_loss="none"``: fine-tuning) through
``torch.compile`` with inductor's freezing: its weights folded in as constants, each convolution fused
with its ReLU (a fine-tuning update 4-8% faster on the CPU; the same features to float rounding, in bf16
the same bits here; about 15 s compiling at the first update). The encoder must not change after that
first update.
``radam="fused"`` takes RAdam's rectified steps through PyTorch's fused Adam kernel
(:class:`~iscm_torchrl.objectives.radam.FusedRAdam`, the same step to float rounding);
``"foreach"`` is ``torch.optim.RAdam``'s own multi-tensor step.
"""

from __future__ import annotations

import contextlib
import functools

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModule, TensorDictSequential
from torch import nn
from torchrl.objectives import SoftUpdate, ValueEstimators

from iscm_torchrl import options
from iscm_torchrl.networks import AgentModules, RandomShift, SmoothingNoise
from iscm_torchrl.options import ENCODER_LOSSES, PRECISIONS, REGRESSIONS, UPDATE_STEPS

from .icm import ICMLoss
from .iscm import sound_label
from .radam import FusedRAdam
from .twin_q_ddpg import TwinQDDPGLoss

__all__ = ["CuriosityDDPG", "STAGES", "RADAM_STEPS", "SATURATION"]

STAGES = ("pretrain", "finetune")
# each of options.RADAM_STEPS, its optimizer
RADAM_STEPS = dict(zip(options.RADAM_STEPS, (FusedRAdam, functools.partial(torch.optim.RAdam, foreach=True)),
                       strict=True))
SATURATION = 0.95  # an action component within 0.05 of a bound counts as saturated


def _loss_sum(out: dict[str, torch.Tensor]) -> torch.Tensor:
    """The sum of ``out``'s ``loss_*`` entries (the losses' names, as TorchRL's LossModules write them)."""
    return sum(v for k, v in out.items() if k.startswith("loss_"))


class CuriosityDDPG(nn.Module):
    """The update step of the ICM / ISCM / DDPG agents.

    Args:
        modules: encoder, actor and critic (:func:`~iscm_torchrl.networks.make_agent_modules`).
        curiosity: the curiosity loss for pre-training (``None`` in fine-tuning).
        stage: ``"pretrain"`` (intrinsic reward, curiosity) or ``"finetune"`` (extrinsic reward).
        encoder_loss: what trains the encoder (see the module docstring); default ``"curiosity"``
            in pre-training, ``"none"`` in fine-tuning.
        gamma: discount per env step.
        tau: soft-update rate of the target critic.
        lr: RAdam learning rate of every network (the reference code's 1e-4; its paper says 1e-3).
        augment: random-shift augmentation (pad 4).
        smoothing_std, smoothing_clip: noise on the actions of the TD target and the actor loss.
        target_critic: a critic whose weights the target critic starts from (default: the online
            critic's). The reference's fine-tuning starts it from the fresh critic, before the
            pre-trained trunk is copied in.
        precision: ``"fp32"`` or ``"bf16"`` (autocast of the forward passes).
        radam: ``"fused"`` or ``"foreach"``: how the RAdam optimizers step (see the module docstring).
        update_steps: ``"sequential"`` or ``"joint"`` (see the module docstring).
        critic_regression: ``"heads"`` or ``"min"`` (see the module docstring).
        compile_frozen_encoder: compile a frozen encoder for the update's passes (see the module docstring).
        actor_warmup: updates before the actor's first step (0: from the first; see the module docstring).
        pre_tanh_weight: weight of the penalty on the actor's pre-tanh outputs (0: none).
        seed: seed of the update's generator (the shifts and the smoothing noise; checkpointed).
    """

    def __init__(self, modules: AgentModules, curiosity: ICMLoss | None = None, *, stage: str = "pretrain",
                 encoder_loss: str | None = None, gamma: float = 0.99, tau: float = 0.01, lr: float = 1e-4,
                 augment: bool = True, smoothing_std: float = 0.2, smoothing_clip: float = 0.3,
                 target_critic: TensorDictModule | None = None, precision: str = "fp32", radam: str = "fused",
                 update_steps: str = "sequential", critic_regression: str = "heads",
                 compile_frozen_encoder: bool = False, actor_warmup: int = 0, pre_tanh_weight: float = 0.0,
                 seed: int = 0):
        super().__init__()
        if stage not in STAGES:
            raise ValueError(f"unknown stage {stage!r}; allowed: {', '.join(STAGES)}")
        if stage == "pretrain" and curiosity is None:
            raise ValueError("pre-training needs a curiosity loss (ICMLoss or ISCMLoss): its reward is the only one")
        if stage == "finetune" and curiosity is not None:
            raise ValueError("fine-tuning uses the extrinsic reward and no curiosity loss; pass curiosity=None")
        encoder_loss = encoder_loss or ("curiosity" if stage == "pretrain" else "none")
        if encoder_loss not in ENCODER_LOSSES or (encoder_loss == "curiosity" and curiosity is None):
            allowed = ENCODER_LOSSES if curiosity is not None else ENCODER_LOSSES[1:]
            raise ValueError(f"encoder_loss {encoder_loss!r} is not possible at stage {stage}; "
                             f"allowed: {', '.join(allowed)}")
        if precision not in PRECISIONS:
            raise ValueError(f"unknown precision {precision!r}; allowed: {', '.join(PRECISIONS)}")
        if radam not in RADAM_STEPS:
            raise ValueError(f"unknown radam step {radam!r}; allowed: {', '.join(RADAM_STEPS)}")
        if update_steps not in UPDATE_STEPS:
            raise ValueError(f"unknown update_steps {update_steps!r}; allowed: {', '.join(UPDATE_STEPS)}")
        if critic_regression not in REGRESSIONS:
            raise ValueError(f"unknown critic_regression {critic_regression!r}; allowed: {', '.join(REGRESSIONS)}")
        if actor_warmup < 0 or pre_tanh_weight < 0:
            raise ValueError(f"actor_warmup ({actor_warmup}) and pre_tanh_weight ({pre_tanh_weight}) must be >= 0")
        self.stage, self.encoder_loss, self.precision = stage, encoder_loss, precision
        self.actor_warmup, self.pre_tanh_weight, self.updates = int(actor_warmup), float(pre_tanh_weight), 0
        self.joint = update_steps == "joint"
        self.modules = modules
        self.encoder = modules.encoder
        self.encoder.requires_grad_(encoder_loss != "none")
        self.curiosity = curiosity
        device = next(modules.actor.parameters()).device
        self.generator = torch.Generator(device=device).manual_seed(seed)  # shifts and smoothing noise
        smoothing = SmoothingNoise(smoothing_std, smoothing_clip, generator=self.generator)
        noisy_actor = TensorDictSequential(modules.actor, TensorDictModule(smoothing, ["action"], ["action"]))
        self.ddpg = TwinQDDPGLoss(noisy_actor, modules.critic, delay_actor=False, delay_value=True,
                                  grad_keys=["features"] if encoder_loss == "critic" else (),
                                  regression=critic_regression)
        self.ddpg.make_value_estimator(ValueEstimators.TD0, gamma=gamma)
        self.ddpg.set_keys(reward="intrinsic_reward" if stage == "pretrain" else "reward")
        self.target_updater = SoftUpdate(self.ddpg, tau=tau)  # (it copies the online critic into the target)
        if target_critic is not None:
            self.ddpg.target_value_network_params.data.update_(TensorDict.from_module(target_critic).data)
        groups = {"encoder": self.encoder, "curiosity": curiosity, "critic": modules.critic, "actor": modules.actor}
        self.optimizers = {name: RADAM_STEPS[radam](params, lr=lr) for name, m in groups.items()
                           if m is not None and (params := [p for p in m.parameters() if p.requires_grad])}
        self.shift = RandomShift(4) if augment else None
        # a compiled bound method, not a submodule: the state dict stays the encoder's own
        self._compiled_encoder = None
        if compile_frozen_encoder and encoder_loss == "none":
            self._compiled_encoder = torch.compile(self.encoder.module.forward, options={"freezing": True})

    def _autocast(self):
        if self.precision == "bf16":
            return torch.autocast(self.generator.device.type, dtype=torch.bfloat16)
        return contextlib.nullcontext()

    def _step(self, loss: torch.Tensor, *names: str) -> None:
        """Backward ``loss`` and step the optimizers ``names`` (those that exist)."""
        optimizers = [self.optimizers[n] for n in names if n in self.optimizers]
        for opt in optimizers:
            opt.zero_grad(set_to_none=True)
        loss.backward()
        for opt in optimizers:
            opt.step()

    def encode(self, batch: TensorDictBase) -> TensorDictBase:
        """Steps 1-2 on ``batch`` [B]: a shallow copy with the augmented pixels and both features."""
        td = batch.clone(False)  # new entries and the augmented pixels go here, not into the buffer
        for key in ("pixels", ("next", "pixels")):
            if self.shift is not None:
                td.set(key, self.shift(td.get(key), self.generator))
        encoder = self._compiled_encoder or self.encoder.module
        with self._autocast():
            with torch.no_grad():
                td.set(("next", "features"), encoder(td.get(("next", "pixels"))))
            with torch.set_grad_enabled(self.encoder_loss != "none"):
                td.set("features", encoder(td.get("pixels")))
        return td

    def forward(self, batch: TensorDictBase) -> TensorDict:
        """One update on ``batch`` [B]; returns its losses and diagnostics (detached scalars)."""
        td = self.encode(batch)
        out: dict[str, torch.Tensor] = {}
        if self.curiosity is not None:
            out.update(self.curiosity_losses(td))
            if self.joint:  # the reward this pass wrote, of the models before the update
                reward = td.get(self.curiosity.tensor_keys.intrinsic_reward)
            else:
                self._step(_loss_sum(out), "encoder", "curiosity")
                with self._autocast():
                    reward = self.curiosity.intrinsic_reward(td)  # with the stepped models, as the reference
            out["intrinsic_reward"] = reward.mean()
            out.update(self._reward_by_sound(td, reward))
        with self._autocast():
            out["loss_value"], value = self.ddpg.loss_value(td)
        if not self.joint:
            self._step(out["loss_value"], "critic", *(("encoder",) if self.encoder_loss == "critic" else ()))
        with self._autocast():
            out["loss_actor"], _ = self.ddpg.loss_actor(td)
            if self.pre_tanh_weight:
                pre_tanh = self.modules.actor.module.pre_tanh(td.get("features").detach()).float()
                out["loss_pre_tanh"] = self.pre_tanh_weight * pre_tanh.pow(2).sum(-1).mean()
        actor_losses = ("loss_actor", "loss_pre_tanh")
        steps_actor = self.updates >= self.actor_warmup
        if self.joint:
            losses = {k: v for k, v in out.items() if steps_actor or k not in actor_losses}
            self._step(_loss_sum(losses), *(n for n in self.optimizers if steps_actor or n != "actor"))
        elif steps_actor:
            self._step(_loss_sum({k: out[k] for k in actor_losses if k in out}), "actor")
        self.target_updater.step()
        self.updates += 1
        with torch.no_grad(), self._autocast():
            action = self.modules.actor.module(td.get("features").detach()).float()
        out["q_value"] = value["pred_value"].mean()
        out["action_saturation"] = (action.abs() > SATURATION).float().mean()
        return TensorDict({k: v.detach().float() for k, v in out.items()}, batch_size=[])

    def curiosity_losses(self, td: TensorDictBase) -> dict[str, torch.Tensor]:
        """Step 3's losses on ``td`` (from :meth:`encode`): through ``features`` where the encoder
        trains by curiosity, on detached features otherwise (``td`` keeps its features as they are)."""
        features = td.get("features")
        if self.encoder_loss != "curiosity":
            td.set("features", features.detach())
        with self._autocast():
            out = dict(self.curiosity(td).items())
        td.set("features", features)
        return out

    @staticmethod
    def _reward_by_sound(td: TensorDictBase, reward: torch.Tensor) -> dict[str, torch.Tensor]:
        """Mean intrinsic reward on the samples with and without sound (NaN where there are none)."""
        if "spectrogram" not in td.keys():
            return {}
        sound = sound_label(td.get("spectrogram")).bool()
        reward = reward.squeeze(-1)
        nan = reward.new_tensor(float("nan"))
        return {"intrinsic_reward_sound": reward[sound].mean() if sound.any() else nan,
                "intrinsic_reward_silent": reward[~sound].mean() if (~sound).any() else nan}

    def optimizer_state_dict(self) -> dict:
        return {name: opt.state_dict() for name, opt in self.optimizers.items()}

    def load_optimizer_state_dict(self, state: dict) -> None:
        for name, opt in self.optimizers.items():
            opt.load_state_dict(state[name])
