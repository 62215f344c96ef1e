"""ICMLoss: the Intrinsic Curiosity Module as a TorchRL loss on encoder features.

Pathak et al., "Curiosity-driven Exploration by Self-supervised Prediction", ICML 2017
(https://arxiv.org/abs/1705.05363), in the form used by the ISCM paper (Zhao et al., IROS 2022):
on features ``h = phi(o_t)``, ``h' = phi(o_{t+n})`` (without gradient) and action ``a_t``,

- forward model ``f(h, a) ~ h'``: ``L_F = mean_k (f(h, a) - h')_k^2`` per sample;
- inverse model ``g(h, h') ~ a`` (tanh): ``L_I = mean_k (g(h, h') - a)_k^2`` per sample;
- ``L_D = beta * L_F + (1 - beta) * L_I``; intrinsic reward ``r = log(L_D + eps)`` per sample,
  written into the input tensordict at ``("next", "intrinsic_reward")`` [B, 1].

The returned losses, ``loss_forward = beta * mean(L_F)`` and ``loss_inverse = (1 - beta) *
mean(L_I)``, add up to ``E[L_D]``, the encoder's curiosity objective; gradients reach the encoder
through ``features``.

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

__all__ = ["ICMLoss"]


def _mlp(in_dim: int, hidden: int, out_dim: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(in_dim, hidden), nn.ReLU(), nn.Linear(hidden, out_dim))


class ICMLoss(LossModule):
    """Forward and inverse dynamics losses and the curiosity reward ``log(L_D + eps)``.

    Args:
        feature_dim: F, size of the encoder features.
        action_dim: A.
        hidden: hidden width of both models (the reference: 1024).
        beta: weight of the forward loss in ``L_D`` (0.5).
        eps: added inside the log of the reward (1.0).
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

    def __init__(self, feature_dim: int, action_dim: int, *, hidden: int = 1024, beta: float = 0.5, eps: float = 1.0):
        super().__init__()
        if not 0.0 <= beta <= 1.0:
            raise ValueError(f"beta must be in [0, 1], got {beta}")
        self.forward_model = _mlp(feature_dim + action_dim, hidden, feature_dim)
        self.inverse_model = _mlp(2 * feature_dim, hidden, action_dim)
        self.beta, self.eps = float(beta), float(eps)

    @property
    def in_keys(self) -> list[NestedKey]:
        k = self.tensor_keys
        return [k.features, k.next_features, k.action]

    def _forward_value_estimator_keys(self, **kwargs) -> None:
        pass

    def dynamics_errors(self, tensordict: TensorDictBase) -> tuple[torch.Tensor, torch.Tensor]:
        """Per-sample forward and inverse errors ``L_F``, ``L_I``, each [B]."""
        k = self.tensor_keys
        h = tensordict.get(k.features)
        h_next = tensordict.get(k.next_features).detach()
        action = tensordict.get(k.action)
        pred_next = self.forward_model(torch.cat([h, action], dim=-1))
        pred_action = torch.tanh(self.inverse_model(torch.cat([h, h_next], dim=-1)))
        return (pred_next - h_next).square().mean(-1), (pred_action - action).square().mean(-1)

    def _dynamics(self, tensordict: TensorDictBase) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        l_f, l_i = self.dynamics_errors(tensordict)
        return l_f, l_i, self.beta * l_f + (1.0 - self.beta) * l_i

    def _write_reward(self, tensordict: TensorDictBase, reward: torch.Tensor) -> torch.Tensor:
        reward = reward.detach().unsqueeze(-1)
        tensordict.set(self.tensor_keys.intrinsic_reward, reward)
        return reward

    @dispatch
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        l_f, l_i, l_d = self._dynamics(tensordict)
        reward = self._write_reward(tensordict, torch.log(l_d + self.eps))
        return TensorDict({
            "loss_forward": self.beta * l_f.mean(),
            "loss_inverse": (1.0 - self.beta) * l_i.mean(),
            "forward_error": l_f.mean().detach(),
            "inverse_error": l_i.mean().detach(),
            "intrinsic_reward": reward.mean(),
        }, batch_size=[])
