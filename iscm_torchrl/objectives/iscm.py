"""ISCMLoss: ICM plus a vision-to-sound (crossmodal) predictor, the paper's sound curiosity.

Zhao et al., "Impact Makes a Sound and Sound Makes an Impact: Sound Guides Representations and
Explorations", IROS 2022. On top of :class:`~iscm_torchrl.objectives.icm.ICMLoss`, a head
``C(h)`` (Linear(F, 128) ReLU Dropout(0.5) Linear(128, out)) predicts the auditory feature of the
step from its visual features:

- ``mode="discriminator"``: is there sound? Target ``y`` = any of the stacked ``sound_event``
  flags; ``L_C = -omega * y * log p - (1 - y) * log(1 - p)`` per sample (omega = 100: sound is rare).
- ``mode="regressor"``: a fixed, randomly initialised audio encoder ``phi_A`` (never trained) maps
  the stacked ``spectrogram`` [B, k, 32, 32] (plus N(0, 0.01) input noise) to 36 numbers;
  ``L_C = mean_k (C(h) - phi_A(s))_k^2`` per sample.

Encoder objective ``(1 - alpha) * L_D + alpha * L_C``: the losses ``loss_forward``,
``loss_inverse`` (scaled by ``1 - alpha``) and ``loss_crossmodal`` (``alpha * mean(L_C)``) add up to
it. Intrinsic reward per sample ``lambda * log(L_C + eps) + (1 - lambda) * log(L_D + eps)``; with
``batch_mean_crossmodal=True`` the crossmodal term uses the batch mean of ``L_C`` for every sample,
as the reference code does. Defaults: alpha 0.2, beta 0.5, lambda 0.8, omega 100, eps 1.

Example::

    >>> import torch
    >>> from tensordict import TensorDict
    >>> loss = ISCMLoss(feature_dim=8, action_dim=2, hidden=16)
    >>> td = TensorDict({"features": torch.randn(4, 8), "action": torch.zeros(4, 2),
    ...                  ("next", "features"): torch.randn(4, 8),
    ...                  "sound_event": torch.tensor([[False] * 3, [True] * 3] * 2)}, batch_size=[4])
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

from .icm import ICMLoss

__all__ = ["ISCMLoss", "RandomAudioEncoder"]

MODES = ("discriminator", "regressor")


class RandomAudioEncoder(nn.Module):
    """phi_A of the regressor: spectrogram stack [B, k, 32, 32] -> [B, 36], frozen at construction.

    Conv(k, 16, 3, stride 2) ReLU Conv(16, 8, 3) ReLU Conv(8, 4, 3) MaxPool(3) -> 4 x 3 x 3.
    """

    def __init__(self, in_channels: int = 3, noise_std: float = 0.01, seed: int = 0):
        super().__init__()
        with torch.random.fork_rng():
            torch.manual_seed(seed)
            self.net = nn.Sequential(nn.Conv2d(in_channels, 16, 3, stride=2), nn.ReLU(), nn.Conv2d(16, 8, 3),
                                     nn.ReLU(), nn.Conv2d(8, 4, 3), nn.MaxPool2d(3), nn.Flatten())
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
        feature_dim, action_dim, hidden, beta, eps: as :class:`ICMLoss`.
        mode: ``"discriminator"`` or ``"regressor"``.
        alpha: weight of the crossmodal loss in the encoder objective (0.2).
        lam: weight of the crossmodal term in the reward (0.8).
        omega: weight of positive (sound) samples in the discriminator (100).
        crossmodal_hidden: width of C's hidden layer (128).
        audio_dim: output size of the regressor's audio encoder (36, fixed by its architecture).
        stack: stacked steps in ``spectrogram`` (regressor input channels, 3).
        batch_mean_crossmodal: the reference code's batch-mean crossmodal reward.
    """

    @dataclass
    class _AcceptedKeys(ICMLoss._AcceptedKeys):
        """ICM's keys, plus:

        Attributes:
            sound_event: stacked sound flags, bool [B, k] (discriminator target).
            spectrogram: stacked spectrograms, [B, k, 32, 32] (regressor target).
        """

        sound_event: NestedKey = "sound_event"
        spectrogram: NestedKey = "spectrogram"

    default_keys = _AcceptedKeys
    tensor_keys: _AcceptedKeys

    def __init__(self, feature_dim: int, action_dim: int, *, mode: str = "discriminator", hidden: int = 1024,
                 alpha: float = 0.2, beta: float = 0.5, lam: float = 0.8, omega: float = 100.0, eps: float = 1.0,
                 crossmodal_hidden: int = 128, stack: int = 3, batch_mean_crossmodal: bool = False,
                 audio_seed: int = 0):
        super().__init__(feature_dim, action_dim, hidden=hidden, beta=beta, eps=eps)
        if mode not in MODES:
            raise ValueError(f"unknown ISCM mode {mode!r}; allowed: {', '.join(MODES)}")
        for name, value in (("alpha", alpha), ("lam", lam)):
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"{name} must be in [0, 1], got {value}")
        self.mode = mode
        self.alpha, self.lam, self.omega = float(alpha), float(lam), float(omega)
        self.batch_mean_crossmodal = bool(batch_mean_crossmodal)
        self.audio_encoder = RandomAudioEncoder(stack, seed=audio_seed) if mode == "regressor" else None
        out = 2 if mode == "discriminator" else 36
        self.crossmodal = nn.Sequential(nn.Linear(feature_dim, crossmodal_hidden), nn.ReLU(), nn.Dropout(0.5),
                                        nn.Linear(crossmodal_hidden, out))

    @property
    def in_keys(self) -> list[NestedKey]:
        k = self.tensor_keys
        return [*super().in_keys, k.sound_event if self.mode == "discriminator" else k.spectrogram]

    def crossmodal_error(self, tensordict: TensorDictBase) -> torch.Tensor:
        """Per-sample crossmodal loss ``L_C`` [B]."""
        pred = self.crossmodal(tensordict.get(self.tensor_keys.features))
        if self.mode == "discriminator":
            event = tensordict.get(self.tensor_keys.sound_event)
            y = event.reshape(event.shape[0], -1).any(-1).to(pred.dtype)
            logp = torch.log_softmax(pred, dim=-1)
            return -(self.omega * y * logp[:, 1] + (1.0 - y) * logp[:, 0])
        with torch.no_grad():
            target = self.audio_encoder(tensordict.get(self.tensor_keys.spectrogram))
        return (pred - target).square().mean(-1)

    @dispatch
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        l_f, l_i, l_d = self._dynamics(tensordict)
        l_c = self.crossmodal_error(tensordict)
        l_c_reward = l_c.mean().expand_as(l_c) if self.batch_mean_crossmodal else l_c
        reward = self._write_reward(tensordict, self.lam * torch.log(l_c_reward + self.eps)
                                    + (1.0 - self.lam) * torch.log(l_d + self.eps))
        keep = 1.0 - self.alpha
        return TensorDict({
            "loss_forward": keep * self.beta * l_f.mean(),
            "loss_inverse": keep * (1.0 - self.beta) * l_i.mean(),
            "loss_crossmodal": self.alpha * l_c.mean(),
            "forward_error": l_f.mean().detach(),
            "inverse_error": l_i.mean().detach(),
            "crossmodal_error": l_c.mean().detach(),
            "intrinsic_reward": reward.mean(),
        }, batch_size=[])
