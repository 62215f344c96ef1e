"""ICMLoss: the Intrinsic Curiosity Module as a TorchRL loss on encoder features.

Pathak et al., "Curiosity-driven Exploration by Self-supervised Prediction", ICML 2017
(https://arxiv.org/abs/1705.05363), as the ISCM paper (Zhao et al., IROS 2022) uses it. On
features ``h = phi(o_t)``, ``h' = phi(o_{t+n})`` (without gradient) and action ``a_t``, a forward
model ``f(h, a) ~ h'`` and an inverse model ``g(h, h') ~ a`` (tanh output). Two forms, chosen by
``objective``:

- ``"code"`` (default; the paper's own code, ``agent/icm.py``): per-sample L2 norms (not squared)
  ``d_F = ||f(h, a) - h'||``, ``d_I = ||g(h, h') - a||``; loss
  ``loss_scale * icm_scale * (mean d_F + mean d_I)`` (0.2 x 0.2); reward
  ``icm_scale * log(d_F + 1)``, the forward error only.
- ``"paper"`` (the paper's text): per-sample mean squared errors ``L_F``, ``L_I``;
  ``L_D = beta * L_F + (1 - beta) * L_I``; loss ``E[L_D]``; reward ``log(L_D + eps)``.

``forward`` returns the ``loss_*`` entries (summing to the encoder's curiosity objective, gradients
reaching the encoder through ``features``) and writes the reward at ``("next", "intrinsic_reward")``
[B, 1]. :meth:`intrinsic_reward` recomputes it with the current weights: the update calls it after
its curiosity step, as the reference code does.

Example::

    >>> import torch
    >>> from tensordict import TensorDict
    >>> loss = ICMLoss(feature_dim=8, action_dim=2, hidden=16)
    >>> td = TensorDict({"features": torch.randn(4, 8), "action": torch.rand(4, 2) * 2 - 1,
    ...                  ("next", "features"): torch.randn(4, 8)}, batch_size=[4])
    >>> out = loss(td)
    >>> sorted(k for k in out.keys() if k.startswith("loss_"))
    ['loss_forward', 'loss_inverse']
    >>> td["next", "intrinsic_reward"].shape
    torch.Size([4, 1])
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import dispatch
from tensordict.utils import NestedKey
from torch import nn
from torchrl.objectives import LossModule

from iscm_torchrl.networks import orthogonal_init
from iscm_torchrl.options import OBJECTIVES

__all__ = ["ICMLoss"]



def _mlp(in_dim: int, hidden: int, out_dim: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(in_dim, hidden), nn.ReLU(), nn.Linear(hidden, out_dim))


class ICMLoss(LossModule):
    """Forward and inverse dynamics losses and the curiosity reward.

    Args:
        feature_dim: F, size of the encoder features.
        action_dim: A.
        hidden: hidden width of both models (the reference: 1024).
        objective: ``"code"`` or ``"paper"`` (see the module docstring).
        icm_scale: ``"code"``: scale of the loss and of the reward (0.2).
        loss_scale: ``"code"``: the further factor on the loss (0.2).
        beta: ``"paper"``: weight of the forward loss in ``L_D`` (0.5).
        eps: ``"paper"``: added inside the log of the reward (1.0).
    """

    @dataclass
    class _AcceptedKeys:
        """Keys of the input tensordict; rename them with ``set_keys``.

        Attributes:
            features: encoder features of the observation, [B, F] (with gradient).
            next_features: features of the next (n-step) observation, [B, F].
            action: the action taken, [B, A].
            intrinsic_reward: where the reward is written, [B, 1].
        """

        features: NestedKey = "features"
        next_features: NestedKey = ("next", "features")
        action: NestedKey = "action"
        intrinsic_reward: NestedKey = ("next", "intrinsic_reward")

    default_keys = _AcceptedKeys
    tensor_keys: _AcceptedKeys

    def __init__(self, feature_dim: int, action_dim: int, *, hidden: int = 1024, objective: str = "code",
                 icm_scale: float = 0.2, loss_scale: float = 0.2, beta: float = 0.5, eps: float = 1.0):
        super().__init__()
        if objective not in OBJECTIVES:
            raise ValueError(f"unknown objective {objective!r}; allowed: {', '.join(OBJECTIVES)}")
        if not 0.0 <= beta <= 1.0:
            raise ValueError(f"beta must be in [0, 1], got {beta}")
        self.forward_model = _mlp(feature_dim + action_dim, hidden, feature_dim)
        self.inverse_model = _mlp(2 * feature_dim, hidden, action_dim)
        self.apply(orthogonal_init)
        self.objective = objective
        self.icm_scale, self.loss_scale = float(icm_scale), float(loss_scale)
        self.beta, self.eps = float(beta), float(eps)

    @property
    def in_keys(self) -> list[NestedKey]:
        k = self.tensor_keys
        return [k.features, k.next_features, k.action]

    def _forward_value_estimator_keys(self, **kwargs) -> None:
        pass

    def dynamics_errors(self, tensordict: TensorDictBase) -> tuple[torch.Tensor, torch.Tensor]:
        """Per-sample forward and inverse errors [B] (fp32): L2 norms (``"code"``) or mean squares (``"paper"``)."""
        k = self.tensor_keys
        h = tensordict.get(k.features)
        h_next = tensordict.get(k.next_features).detach()
        action = tensordict.get(k.action)
        pred_next = self.forward_model(torch.cat([h, action.to(h.dtype)], dim=-1)).float()
        pred_action = torch.tanh(self.inverse_model(torch.cat([h, h_next.to(h.dtype)], dim=-1)).float())
        d_next, d_action = pred_next - h_next.float(), pred_action - action.float()
        if self.objective == "code":
            return torch.linalg.vector_norm(d_next, dim=-1), torch.linalg.vector_norm(d_action, dim=-1)
        return d_next.square().mean(-1), d_action.square().mean(-1)

    def dynamics_loss(self, l_f: torch.Tensor, l_i: torch.Tensor) -> dict[str, torch.Tensor]:
        """The ``loss_forward`` and ``loss_inverse`` terms of the objective, from the per-sample errors."""
        if self.objective == "code":
            scale = self.loss_scale * self.icm_scale
            return {"loss_forward": scale * l_f.mean(), "loss_inverse": scale * l_i.mean()}
        return {"loss_forward": self.beta * l_f.mean(), "loss_inverse": (1.0 - self.beta) * l_i.mean()}

    def dynamics_reward(self, l_f: torch.Tensor, l_i: torch.Tensor) -> torch.Tensor:
        """The dynamics term of the reward [B]."""
        if self.objective == "code":
            return self.icm_scale * torch.log(l_f + 1.0)
        return torch.log(self.beta * l_f + (1.0 - self.beta) * l_i + self.eps)

    def _write_reward(self, tensordict: TensorDictBase, reward: torch.Tensor) -> torch.Tensor:
        reward = reward.detach().unsqueeze(-1)
        tensordict.set(self.tensor_keys.intrinsic_reward, reward)
        return reward

    @torch.no_grad()
    def intrinsic_reward(self, tensordict: TensorDictBase) -> torch.Tensor:
        """The reward [B, 1] with the current weights, written at ``intrinsic_reward``."""
        return self._write_reward(tensordict, self.dynamics_reward(*self.dynamics_errors(tensordict)))

    @dispatch
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        l_f, l_i = self.dynamics_errors(tensordict)
        reward = self._write_reward(tensordict, self.dynamics_reward(l_f, l_i))
        return TensorDict({**self.dynamics_loss(l_f, l_i), "forward_error": l_f.mean().detach(),
                           "inverse_error": l_i.mean().detach(), "intrinsic_reward": reward.mean()}, batch_size=[])
