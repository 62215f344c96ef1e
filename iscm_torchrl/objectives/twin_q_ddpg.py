"""TwinQDDPGLoss: TorchRL's DDPGLoss for a critic with two Q heads (clipped double-Q).

The reference code's critic has one trunk and two heads; its TD target and its actor read
``min(Q1, Q2)``, and its regression is ``MSE(Q1, y) + MSE(Q2, y)``. TorchRL's ``DDPGLoss`` holds
one value per sample, so the critic writes the minimum at ``state_action_value`` (what DDPGLoss's
actor loss and its value estimator read: the target is the minimum of the target critic's heads)
and both heads at ``state_action_value_heads``; this subclass changes only the regression, to the
sum over the heads (``regression="heads"``, the reference's), or keeps DDPGLoss's own regression of
the minimum (``regression="min"``: only the lower head gets a gradient).
``grad_keys`` names inputs whose graph the critic loss keeps (DDPGLoss detaches every input):
``["features"]`` lets the critic train the encoder, as URLB's DDPG does.

Example::

    >>> import torch
    >>> from tensordict import TensorDict
    >>> from tensordict.nn import TensorDictModule
    >>> from iscm_torchrl.networks import Actor, TwinCritic
    >>> actor = TensorDictModule(Actor(8, 2, 16), in_keys=["features"], out_keys=["action"])
    >>> critic = TensorDictModule(TwinCritic(8, 2, 16), in_keys=["features", "action"],
    ...                           out_keys=["state_action_value", "state_action_value_heads"])
    >>> loss = TwinQDDPGLoss(actor, critic)
    >>> td = TensorDict({"features": torch.randn(4, 8), "action": torch.zeros(4, 2),
    ...                  ("next", "features"): torch.randn(4, 8), ("next", "reward"): torch.ones(4, 1),
    ...                  ("next", "done"): torch.zeros(4, 1, dtype=torch.bool),
    ...                  ("next", "terminated"): torch.zeros(4, 1, dtype=torch.bool)}, batch_size=[4])
    >>> loss.loss_value(td)[0].shape
    torch.Size([])
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch
from tensordict import TensorDictBase
from tensordict.utils import NestedKey
from torchrl.objectives import DDPGLoss
from torchrl.objectives.utils import distance_loss

from iscm_torchrl.options import REGRESSIONS

__all__ = ["TwinQDDPGLoss"]



class TwinQDDPGLoss(DDPGLoss):
    """``DDPGLoss`` whose value loss is the sum of both Q heads' losses to the clipped double-Q target
    (or the loss of their minimum alone, ``regression="min"``).

    Args:
        actor_network, value_network: as ``DDPGLoss``; the value network writes
            ``state_action_value`` [B, 1] (the minimum) and ``state_action_value_heads`` [B, 2].
        grad_keys: inputs of the value network that keep their graph in the value loss.
        regression: what the value loss regresses to the target: ``"heads"``, each of Q1 and Q2 (the
            loss is their sum), or ``"min"``, min(Q1, Q2) alone.
        **kwargs: ``DDPGLoss``'s keyword arguments.
    """

    @dataclass
    class _AcceptedKeys(DDPGLoss._AcceptedKeys):
        """DDPGLoss's keys, plus:

        Attributes:
            state_action_value_heads: both heads' values, [B, 2].
        """

        state_action_value_heads: NestedKey = "state_action_value_heads"

    default_keys = _AcceptedKeys
    tensor_keys: _AcceptedKeys

    def __init__(self, actor_network, value_network, *, grad_keys: Sequence[NestedKey] = (),
                 regression: str = "heads", **kwargs):
        if regression not in REGRESSIONS:
            raise ValueError(f"unknown regression {regression!r}; allowed: {', '.join(REGRESSIONS)}")
        super().__init__(actor_network, value_network, **kwargs)
        self.grad_keys = list(grad_keys)
        self.regressed_key = "state_action_value_heads" if regression == "heads" else "state_action_value"

    def loss_value(self, tensordict: TensorDictBase) -> tuple[torch.Tensor, dict]:
        weights = self._maybe_get_priority_weight(tensordict)
        td_copy = tensordict.select(*self.value_network.in_keys, strict=False).detach()
        for key in self.grad_keys:
            td_copy.set(key, tensordict.get(key))
        with self.value_network_params.to_module(self.value_network, preserve_module_state=False):
            self.value_network(td_copy)
        values = td_copy.get(getattr(self.tensor_keys, self.regressed_key)).float()  # [B, 2] or [B, 1]
        target = self.value_estimator.value_estimate(tensordict, target_params=self._cached_target_params)
        target = target.float().reshape(-1, 1).expand_as(values)
        loss_value = distance_loss(values, target, loss_function=self.loss_function).sum(-1)
        td_error = (values - target).pow(2).sum(-1).detach()
        tensordict.set(self.tensor_keys.priority, td_error, inplace=True)
        with torch.no_grad():
            metadata = {"td_error": td_error, "pred_value": values.amin(-1), "target_value": target[:, 0]}
        return self._reduce_loss(loss_value, tensordict=tensordict, weights=weights), metadata
