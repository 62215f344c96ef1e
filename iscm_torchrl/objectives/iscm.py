"""ISCMLoss: ICM plus a vision-to-sound (crossmodal) predictor, the paper's sound curiosity.

Zhao et al., "Impact Makes a Sound and Sound Makes an Impact: Sound Guides Representations and
Explorations", IROS 2022. On top of :class:`~iscm_torchrl.objectives.icm.ICMLoss`, a head
``C(h)`` (Linear(F, 128) ReLU Dropout(0.5) Linear(128, out), orthogonal init) predicts the
auditory feature of the step from its visual features:

- ``mode="discriminator"``: is there sound? Label ``y = 1`` where more than one value of the
  stacked ``spectrogram`` [B, k, 32, 32] lies above -0.99 (silence is -1), as the reference code
  labels it; two logits, cross entropy with class weights ``[1, omega]`` (omega = 100: sound is rare).
- ``mode="regressor"``: a fixed, randomly initialised audio encoder ``phi_A`` (orthogonal init,
  never trained) maps the stacked ``spectrogram`` plus N(0, 0.01) input noise to 36 numbers;
  squared error.

Two forms, chosen by ``objective`` (see :class:`ICMLoss` for the dynamics terms):

- ``"code"`` (default; ``agent/icm.py`` of the paper's code): ``loss_crossmodal = crossmodal_scale
  * CE`` with PyTorch's weighted mean (``sum w_i l_i / sum w_i``), or ``crossmodal_scale * MSE``;
  the dynamics losses as ICM's ``"code"`` form, unweighted by alpha. Reward ``icm_scale *
  log(d_F + 1) + crossmodal_scale * log(L_C + 1)``, where ``L_C`` is that batch loss, one number
  for every sample of the batch.
- ``"paper"`` (the paper's text): per sample ``L_C = -omega y log p - (1 - y) log(1 - p)`` or
  ``mean_k (C(h) - phi_A(s))_k^2``; encoder objective ``(1 - alpha) E[L_D] + alpha E[L_C]``; reward
  ``lam * log(L_C + eps) + (1 - lam) * log(L_D + eps)`` per sample (``batch_mean_crossmodal=True``:
  the batch mean of ``L_C`` in the crossmodal term).

The crossmodal reward term is computed in ``forward`` without gradient, on a second pass of the
head (a fresh dropout mask), before any optimizer step, and kept at ``("next",
"crossmodal_reward")``; :meth:`intrinsic_reward` adds the dynamics term with the current weights.

Example::

    >>> import torch
    >>> from tensordict import TensorDict
    >>> loss = ISCMLoss(feature_dim=8, action_dim=2, hidden=16)
    >>> td = TensorDict({"features": torch.randn(4, 8), "action": torch.zeros(4, 2),
    ...                  ("next", "features"): torch.randn(4, 8),
    ...                  "spectrogram": torch.rand(4, 3, 32, 32) * 2 - 1}, batch_size=[4])
    >>> sorted(k for k in loss(td).keys() if k.startswith("loss_"))
    ['loss_crossmodal', 'loss_forward', 'loss_inverse']
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import dispatch
from tensordict.utils import NestedKey
from torch import nn
from torch.nn import functional as F

from iscm_torchrl.networks import orthogonal_init
from iscm_torchrl.options import CROSSMODAL_MODES

from .icm import ICMLoss

__all__ = ["ISCMLoss", "RandomAudioEncoder", "sound_label"]

SILENCE_ABOVE = -0.99  # a spectrogram value above this is not silence (silence is -1)
SOUND_MIN_VALUES = 1  # sound: more than this many values above SILENCE_ABOVE in the stack


def sound_label(spectrogram: torch.Tensor) -> torch.Tensor:
    """The discriminator's label, int64 [B]: 1 where more than one value of the stack [B, k, 32, 32]
    lies above -0.99, else 0 (the reference's threshold on its spectrogram stack)."""
    return ((spectrogram > SILENCE_ABOVE).flatten(1).sum(-1) > SOUND_MIN_VALUES).long()


class RandomAudioEncoder(nn.Module):
    """phi_A of the regressor: spectrogram stack [B, k, 32, 32] -> [B, 36], frozen at construction.

    Conv(k, 16, 3, stride 2) ReLU Conv(16, 8, 3) ReLU Conv(8, 4, 3) MaxPool(3) -> 4 x 3 x 3, with the
    reference's orthogonal init (ReLU gain), drawn from ``seed``; N(0, ``noise_std``) input noise.
    """

    def __init__(self, in_channels: int = 3, noise_std: float = 0.01, seed: int = 0):
        super().__init__()
        with torch.random.fork_rng():
            torch.manual_seed(seed)
            self.net = nn.Sequential(nn.Conv2d(in_channels, 16, 3, stride=2), nn.ReLU(), nn.Conv2d(16, 8, 3),
                                     nn.ReLU(), nn.Conv2d(8, 4, 3), nn.MaxPool2d(3), nn.Flatten())
            self.apply(orthogonal_init)
        self.requires_grad_(False)
        self.noise_std = float(noise_std)

    def forward(self, spectrogram: torch.Tensor) -> torch.Tensor:
        x = spectrogram.float()
        if self.noise_std > 0:
            x = x + self.noise_std * torch.randn_like(x)
        return self.net(x)


class ISCMLoss(ICMLoss):
    """ICM plus the crossmodal loss and the sound-curiosity reward.

    Args:
        feature_dim, action_dim, hidden, objective, icm_scale, loss_scale, beta, eps: as :class:`ICMLoss`.
        mode: ``"discriminator"`` or ``"regressor"``.
        crossmodal_scale: ``"code"``: scale of the crossmodal loss and reward (0.8).
        omega: weight of the sound class in the discriminator (100).
        alpha: ``"paper"``: weight of the crossmodal loss in the encoder objective (0.2).
        lam: ``"paper"``: weight of the crossmodal term in the reward (0.8).
        batch_mean_crossmodal: ``"paper"``: the batch mean of ``L_C`` in the reward.
        crossmodal_hidden: width of C's hidden layer (128).
        audio_seed: seed of the regressor's frozen audio encoder.
    """

    @dataclass
    class _AcceptedKeys(ICMLoss._AcceptedKeys):
        """ICM's keys, plus:

        Attributes:
            spectrogram: stacked spectrograms, [B, k, 32, 32] in [-1, 1] (the target's source).
            crossmodal_reward: where the crossmodal reward term is kept, [B, 1].
        """

        spectrogram: NestedKey = "spectrogram"
        crossmodal_reward: NestedKey = ("next", "crossmodal_reward")

    default_keys = _AcceptedKeys
    tensor_keys: _AcceptedKeys

    def __init__(self, feature_dim: int, action_dim: int, *, mode: str = "discriminator", hidden: int = 1024,
                 objective: str = "code", icm_scale: float = 0.2, loss_scale: float = 0.2,
                 crossmodal_scale: float = 0.8, omega: float = 100.0, alpha: float = 0.2, beta: float = 0.5,
                 lam: float = 0.8, eps: float = 1.0, batch_mean_crossmodal: bool = False,
                 crossmodal_hidden: int = 128, stack: int = 3, audio_seed: int = 0):
        super().__init__(feature_dim, action_dim, hidden=hidden, objective=objective, icm_scale=icm_scale,
                         loss_scale=loss_scale, beta=beta, eps=eps)
        if mode not in CROSSMODAL_MODES:
            raise ValueError(f"unknown ISCM mode {mode!r}; allowed: {', '.join(CROSSMODAL_MODES)}")
        for name, value in (("alpha", alpha), ("lam", lam)):
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"{name} must be in [0, 1], got {value}")
        self.mode = mode
        self.crossmodal_scale, self.omega = float(crossmodal_scale), float(omega)
        self.alpha, self.lam = float(alpha), float(lam)
        self.batch_mean_crossmodal = bool(batch_mean_crossmodal)
        self.register_buffer("class_weight", torch.tensor([1.0, self.omega]))
        out = 2 if mode == "discriminator" else 36
        self.crossmodal = nn.Sequential(nn.Linear(feature_dim, crossmodal_hidden), nn.ReLU(), nn.Dropout(0.5),
                                        nn.Linear(crossmodal_hidden, out))
        self.crossmodal.apply(orthogonal_init)
        self.audio_encoder = RandomAudioEncoder(stack, seed=audio_seed) if mode == "regressor" else None

    @property
    def in_keys(self) -> list[NestedKey]:
        return [*super().in_keys, self.tensor_keys.spectrogram]

    def crossmodal_target(self, tensordict: TensorDictBase) -> torch.Tensor:
        """The label int64 [B] (discriminator) or the frozen encoder's output [B, 36] (regressor)."""
        spectrogram = tensordict.get(self.tensor_keys.spectrogram)
        if self.mode == "discriminator":
            return sound_label(spectrogram)
        with torch.no_grad():
            return self.audio_encoder(spectrogram)

    def crossmodal_error(self, features: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        """``L_C``: the batch loss [] (``"code"``) or per sample [B] (``"paper"``), fp32."""
        pred = self.crossmodal(features).float()
        if self.mode == "discriminator":
            if self.objective == "code":
                return F.cross_entropy(pred, target, weight=self.class_weight)
            per_class = -torch.log_softmax(pred, dim=-1).gather(1, target[:, None]).squeeze(1)
            return self.class_weight[target] * per_class
        if self.objective == "code":
            return F.mse_loss(pred, target)
        return (pred - target).square().mean(-1)

    def crossmodal_reward(self, l_c: torch.Tensor, batch: int) -> torch.Tensor:
        """The crossmodal term of the reward [B] from ``L_C``."""
        if self.objective == "code":
            return (self.crossmodal_scale * torch.log(l_c + 1.0)).expand(batch)
        if self.batch_mean_crossmodal:
            l_c = l_c.mean().expand(batch)
        return self.lam * torch.log(l_c + self.eps)

    def dynamics_loss(self, l_f: torch.Tensor, l_i: torch.Tensor) -> dict[str, torch.Tensor]:
        losses = super().dynamics_loss(l_f, l_i)
        if self.objective == "paper":
            losses = {k: (1.0 - self.alpha) * v for k, v in losses.items()}
        return losses

    def dynamics_reward(self, l_f: torch.Tensor, l_i: torch.Tensor) -> torch.Tensor:
        reward = super().dynamics_reward(l_f, l_i)
        return reward if self.objective == "code" else (1.0 - self.lam) * reward

    @torch.no_grad()
    def intrinsic_reward(self, tensordict: TensorDictBase) -> torch.Tensor:
        dynamics = self.dynamics_reward(*self.dynamics_errors(tensordict))
        crossmodal = tensordict.get(self.tensor_keys.crossmodal_reward).squeeze(-1)
        return self._write_reward(tensordict, dynamics + crossmodal)

    @dispatch
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        l_f, l_i = self.dynamics_errors(tensordict)
        features = tensordict.get(self.tensor_keys.features)
        target = self.crossmodal_target(tensordict)
        l_c = self.crossmodal_error(features, target)
        with torch.no_grad():  # the reward's own pass: a fresh dropout mask, as the reference computes it
            crossmodal = self.crossmodal_reward(self.crossmodal_error(features, target), features.shape[0])
        tensordict.set(self.tensor_keys.crossmodal_reward, crossmodal.unsqueeze(-1))
        reward = self._write_reward(tensordict, self.dynamics_reward(l_f, l_i) + crossmodal)
        scale = self.crossmodal_scale if self.objective == "code" else self.alpha
        return TensorDict({**self.dynamics_loss(l_f, l_i), "loss_crossmodal": scale * l_c.mean(),
                           "forward_error": l_f.mean().detach(), "inverse_error": l_i.mean().detach(),
                           "crossmodal_error": l_c.mean().detach(), "intrinsic_reward": reward.mean()},
                          batch_size=[])
