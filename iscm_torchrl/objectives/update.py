"""One agent update: a curiosity loss stacked with TorchRL's DDPGLoss, RAdam and SoftUpdate.

:class:`CuriosityDDPG` runs, on a batch sampled from the replay buffer (already n-step: its
``next`` is n steps ahead and ``steps_to_next_obs`` says n, as ``MultiStepTransform`` makes it):

1. random-shift augmentation of ``pixels`` and ``("next", "pixels")`` (independent shifts);
2. features: ``h = phi(pixels)`` with gradient, ``h' = phi(next pixels)`` without;
3. the curiosity loss (``ICMLoss`` / ``ISCMLoss``; pre-training only), which writes
   ``("next", "intrinsic_reward")``;
4. ``DDPGLoss.loss_value`` and ``loss_actor``, the reward key set to ``intrinsic_reward`` in
   pre-training and ``reward`` in fine-tuning, TD(0) targets with ``gamma ** steps_to_next_obs``;
5. one RAdam step on the sum of the losses, then ``SoftUpdate`` of the target critic (tau 0.01).

Gradient flow, as in the reference code: the encoder is trained by the critic loss and the
curiosity loss (one encoder pass shared by both, see
:class:`~iscm_torchrl.networks.SharedEncoder`); the actor reads detached features, so the actor
loss trains the actor only. The target critic reads the online encoder's features of the next
observation (DrQ); the next action comes from the online actor (no target actor). In fine-tuning
the encoder is frozen (no gradient, not in the optimizer) and there is no curiosity loss.

The twin critic reports min(Q1, Q2) (see :class:`~iscm_torchrl.networks.TwinCritic`): the TD
target and the actor use the clipped double-Q value, as the reference code does.
"""

from __future__ import annotations

from itertools import chain

import torch
from tensordict import TensorDict, TensorDictBase
from torch import nn
from torchrl.objectives import DDPGLoss, SoftUpdate, ValueEstimators

from iscm_torchrl.networks import AgentModules, RandomShift

from .icm import ICMLoss

__all__ = ["CuriosityDDPG", "STAGES"]

STAGES = ("pretrain", "finetune")


class CuriosityDDPG(nn.Module):
    """The update step of the ICM / ISCM / DDPG agents.

    Args:
        modules: encoder, actor and value network (:func:`~iscm_torchrl.networks.make_agent_modules`).
        curiosity: the curiosity loss for pre-training (``None`` in fine-tuning).
        stage: ``"pretrain"`` (intrinsic reward, curiosity, encoder trained) or ``"finetune"``
            (extrinsic reward, encoder frozen).
        gamma: discount per env step.
        tau: soft-update rate of the target critic.
        lr: RAdam learning rate for every network (the paper's text says 1e-3, its code 1e-4).
        augment: random-shift augmentation (pad 4).
        seed: seed of the augmentation's shifts.
    """

    def __init__(self, modules: AgentModules, curiosity: ICMLoss | None = None, *, stage: str = "pretrain",
                 gamma: float = 0.99, tau: float = 0.01, lr: float = 1e-4, augment: bool = True, seed: int = 0):
        super().__init__()
        if stage not in STAGES:
            raise ValueError(f"unknown stage {stage!r}; allowed: {', '.join(STAGES)}")
        if stage == "pretrain" and curiosity is None:
            raise ValueError("pre-training needs a curiosity loss (ICMLoss or ISCMLoss): its reward is the only one")
        if stage == "finetune" and curiosity is not None:
            raise ValueError("fine-tuning uses the extrinsic reward and no curiosity loss; pass curiosity=None")
        self.stage = stage
        self.modules = modules
        self.encoder = modules.encoder
        if stage == "finetune":
            self.encoder.requires_grad_(False)
        self.curiosity = curiosity
        self.ddpg = DDPGLoss(modules.actor, modules.value, delay_actor=False, delay_value=True)
        self.ddpg.make_value_estimator(ValueEstimators.TD0, gamma=gamma)
        self.ddpg.set_keys(reward="intrinsic_reward" if stage == "pretrain" else "reward")
        self.target_updater = SoftUpdate(self.ddpg, tau=tau)
        params, seen = [], set()
        for p in chain(self.ddpg.parameters(), curiosity.parameters() if curiosity is not None else ()):
            if p.requires_grad and id(p) not in seen:
                seen.add(id(p))
                params.append(p)
        self.optimizer = torch.optim.RAdam(params, lr=lr)
        self.shift = RandomShift(4) if augment else None
        self.generator = torch.Generator().manual_seed(seed)  # the augmentation's shifts (checkpointed)

    def _augment(self, pixels: torch.Tensor) -> torch.Tensor:
        if self.shift is None:
            return pixels
        if self.generator.device != pixels.device:
            self.generator = torch.Generator(device=pixels.device).manual_seed(int(self.generator.initial_seed()))
        return self.shift(pixels, self.generator)

    def losses(self, batch: TensorDictBase) -> dict[str, torch.Tensor]:
        """Steps 1-4 on ``batch`` [B]: the ``loss_*`` tensors (with their graphs) and metrics."""
        td = batch.clone(False)  # new entries and the augmented pixels go here, not into the buffer
        td.set("pixels", self._augment(td.get("pixels")))
        td.set(("next", "pixels"), self._augment(td.get(("next", "pixels"))))
        encoder = self.encoder.encoder
        with torch.no_grad():
            td.set(("next", "features"), encoder(td.get(("next", "pixels"))))
        features = encoder(td.get("pixels"))
        td.set("features", features)

        out: dict[str, torch.Tensor] = {}
        if self.curiosity is not None:
            out.update(self.curiosity(td).items())  # writes ("next", "intrinsic_reward")
        self.encoder.provide(td.get("pixels"), features)
        try:
            out["loss_value"], _ = self.ddpg.loss_value(td)
            out["loss_actor"], _ = self.ddpg.loss_actor(td)
        finally:
            self.encoder.clear()
        return out

    def forward(self, batch: TensorDictBase) -> TensorDict:
        """One update on ``batch`` [B] (step 5 included); returns the losses and metrics, detached."""
        out = self.losses(batch)
        total = sum(v for k, v in out.items() if k.startswith("loss_"))
        self.optimizer.zero_grad(set_to_none=True)
        total.backward()
        self.optimizer.step()
        self.target_updater.step()
        return TensorDict({k: v.detach() for k, v in out.items()}, batch_size=[])
