"""Networks of the ISCM agent (DrQ/URLB-style DDPG on pixels), as TensorDict modules.

- :class:`Encoder` phi: 3 stacked RGB frames uint8 [B, 9, 84, 84] -> features [B, F]; pixels are
  scaled to ``x / 255 - 0.5``, four 3x3 convolutions of 32 channels with ReLU, orthogonal init.
  ``size="paper"``: strides (2, 1, 1, 1) -> 32 x 35 x 35 = 39,200 features (the reference code);
  ``size="lite"``: strides (2, 2, 2, 1) -> 32 x 7 x 7 = 1,568 features, for CPU runs.
- :class:`Actor`: Linear(F -> 50) LayerNorm Tanh trunk, 1024-1024 ReLU MLP, tanh action.
- :class:`TwinCritic`: its own 50-d trunk, the action concatenated, two Q heads 1024-1024;
  ``state_action_value`` [B, 1] is their minimum (clipped double-Q, as the reference's target).
- :class:`RandomShift`: random-shift augmentation (replicate pad 4, random crop), pixels only.
- :func:`exploration_noise`: Gaussian action noise, std 0.2 clipped at 0.3, then clipped to [-1, 1].

:func:`make_agent_modules` wires them with keys: the encoder reads ``pixels`` and writes
``features``; the actor reads ``features`` and writes ``action``; the value network is a
:class:`SharedEncoder` followed by the critic (``pixels``, ``action`` -> ``state_action_value``), so
that TorchRL's ``DDPGLoss`` trains the encoder through the critic loss while the actor, which
reads detached features, does not.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule, TensorDictModuleBase, TensorDictSequential
from torch import nn
from torchrl.envs.utils import ExplorationType, exploration_type

__all__ = ["ENCODER_STRIDES", "Encoder", "SharedEncoder", "Actor", "TwinCritic", "RandomShift", "AgentModules",
           "make_agent_modules", "exploration_noise", "ExplorationNoise"]

ENCODER_STRIDES = {"paper": (2, 1, 1, 1), "lite": (2, 2, 2, 1)}
TRUNK_DIM = 50
HIDDEN = 1024


def orthogonal_init(module: nn.Module) -> None:
    """Orthogonal weights, zero biases (ReLU gain for convolutions), as in the reference code."""
    if isinstance(module, nn.Linear):
        nn.init.orthogonal_(module.weight)
        nn.init.zeros_(module.bias)
    elif isinstance(module, nn.Conv2d):
        nn.init.orthogonal_(module.weight, nn.init.calculate_gain("relu"))
        nn.init.zeros_(module.bias)


class Encoder(nn.Module):
    """Stacked frames uint8 [B, C, H, W] -> features [B, F] (``F = out_dim``)."""

    def __init__(self, size: str = "lite", in_channels: int = 9, image_size: int = 84, channels: int = 32):
        super().__init__()
        if size not in ENCODER_STRIDES:
            raise ValueError(f"unknown encoder size {size!r}; allowed: {', '.join(ENCODER_STRIDES)}")
        layers, c, hw = [], in_channels, image_size
        for stride in ENCODER_STRIDES[size]:
            layers += [nn.Conv2d(c, channels, 3, stride=stride), nn.ReLU()]
            c, hw = channels, (hw - 3) // stride + 1
        self.convnet = nn.Sequential(*layers)
        self.out_dim = channels * hw * hw
        self.apply(orthogonal_init)

    def forward(self, pixels: torch.Tensor) -> torch.Tensor:
        x = pixels.float() / 255.0 - 0.5
        h = self.convnet(x.reshape(-1, *x.shape[-3:]))
        return h.flatten(1).reshape(*pixels.shape[:-3], -1)


class SharedEncoder(TensorDictModuleBase):
    """The encoder as the first module of the value network, computing each features tensor once.

    ``DDPGLoss`` runs its value network on detached copies of the batch, so a critic loss that is
    to train the encoder must encode the pixels itself. To share that one encoder pass with the
    curiosity loss, the update step encodes the batch (with gradient) and hands the result over with
    :meth:`provide`; then, on a call for the same pixels (same storage), this module outputs those
    features, graph attached, instead of encoding again. Where the tensordict already holds
    ``features`` (the actor loss, the target on the next observation) they are used as they are.
    """

    def __init__(self, encoder: Encoder, in_key: str = "pixels", out_key: str = "features"):
        super().__init__()
        self.encoder = encoder
        self.in_keys, self.out_keys = [in_key], [out_key]
        self._provided: tuple[torch.Tensor, torch.Tensor] | None = None

    def provide(self, pixels: torch.Tensor, features: torch.Tensor) -> None:
        """Use ``features`` for calls on (views of the storage of) ``pixels``; ``clear()`` after."""
        self._provided = (pixels, features)

    def clear(self) -> None:
        self._provided = None

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        out_key = self.out_keys[0]
        if out_key in tensordict.keys():
            return tensordict
        pixels = tensordict.get(self.in_keys[0])
        if self._provided is not None:
            given, features = self._provided
            if pixels.data_ptr() == given.data_ptr() and pixels.shape == given.shape:
                return tensordict.set(out_key, features)
        return tensordict.set(out_key, self.encoder(pixels))


def _trunk(in_dim: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(in_dim, TRUNK_DIM), nn.LayerNorm(TRUNK_DIM), nn.Tanh())


def _mlp(in_dim: int, out_dim: int, hidden: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(in_dim, hidden), nn.ReLU(), nn.Linear(hidden, hidden), nn.ReLU(),
                         nn.Linear(hidden, out_dim))


class Actor(nn.Module):
    """features [B, F] -> deterministic action [B, A] in [-1, 1]."""

    def __init__(self, feature_dim: int, action_dim: int, hidden: int = HIDDEN):
        super().__init__()
        self.trunk = _trunk(feature_dim)
        self.policy = _mlp(TRUNK_DIM, action_dim, hidden)
        self.apply(orthogonal_init)

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        return torch.tanh(self.policy(self.trunk(features)))


class TwinCritic(nn.Module):
    """(features [B, F], action [B, A]) -> min(Q1, Q2) [B, 1].

    TorchRL's ``DDPGLoss`` and its TD(0) estimator hold one value per sample, so the critic reports
    the minimum of its two heads: the actor and the TD target see the clipped double-Q value, as in
    the reference code, and the regression trains, sample by sample, the head that is lower
    (the reference regresses both heads). :meth:`heads` gives both.
    """

    def __init__(self, feature_dim: int, action_dim: int, hidden: int = HIDDEN):
        super().__init__()
        self.trunk = _trunk(feature_dim)
        self.q1 = _mlp(TRUNK_DIM + action_dim, 1, hidden)
        self.q2 = _mlp(TRUNK_DIM + action_dim, 1, hidden)
        self.apply(orthogonal_init)

    def heads(self, features: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """Both heads' Q values [B, 2]."""
        h = torch.cat([self.trunk(features), action], dim=-1)
        return torch.cat([self.q1(h), self.q2(h)], dim=-1)

    def forward(self, features: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        return self.heads(features, action).amin(-1, keepdim=True)


class RandomShift(nn.Module):
    """Random-shift augmentation of images [B, C, H, W] (H == W): replicate-pad ``pad``, crop back.

    Each image gets its own integer shift in [-pad, pad] pixels (DrQ), drawn from ``generator``.
    """

    def __init__(self, pad: int = 4):
        super().__init__()
        self.pad = pad

    def forward(self, x: torch.Tensor, generator: torch.Generator | None = None) -> torch.Tensor:
        b, _, h, w = x.shape
        padded = nn.functional.pad(x.float(), (self.pad,) * 4, mode="replicate")
        shift = torch.randint(0, 2 * self.pad + 1, (b, 2), generator=generator, device=x.device)
        rows = (torch.arange(h, device=x.device)[None, :] + shift[:, :1])[:, :, None]  # [B, H, 1]
        cols = (torch.arange(w, device=x.device)[None, :] + shift[:, 1:])[:, None, :]  # [B, 1, W]
        batch = torch.arange(b, device=x.device)[:, None, None]
        out = padded.permute(0, 2, 3, 1)[batch, rows, cols].permute(0, 3, 1, 2)
        return out.to(x.dtype) if not x.dtype.is_floating_point else out


def exploration_noise(action: torch.Tensor, std: float = 0.2, clip: float = 0.3,
                      generator: torch.Generator | None = None) -> torch.Tensor:
    """``action`` plus Gaussian noise of ``std``, the noise clipped to +-``clip``, the sum to [-1, 1]."""
    noise = torch.randn(action.shape, generator=generator, device=action.device, dtype=action.dtype) * std
    return (action + noise.clamp(-clip, clip)).clamp(-1.0, 1.0)


class ExplorationNoise(nn.Module):
    """:func:`exploration_noise` on the action, except under a deterministic exploration type
    (TorchRL's ``set_exploration_type``, as in evaluation)."""

    def forward(self, action: torch.Tensor) -> torch.Tensor:
        if exploration_type() in (ExplorationType.DETERMINISTIC, ExplorationType.MODE, ExplorationType.MEAN):
            return action
        return exploration_noise(action)


@dataclass
class AgentModules:
    """The agent's TensorDict modules, sharing one encoder."""

    encoder: SharedEncoder  # pixels -> features
    actor: TensorDictModule  # features -> action
    value: TensorDictSequential  # (pixels, action) -> state_action_value [B, 1]; encoder inside
    feature_dim: int


def make_agent_modules(action_dim: int, encoder_size: str = "lite", in_channels: int = 9,
                       image_size: int = 84, hidden: int = HIDDEN) -> AgentModules:
    """Encoder, actor and value network with the keys above (fresh parameters)."""
    encoder = Encoder(encoder_size, in_channels, image_size)
    f = encoder.out_dim
    enc = SharedEncoder(encoder)
    actor = TensorDictModule(Actor(f, action_dim, hidden), in_keys=["features"], out_keys=["action"])
    critic = TensorDictModule(TwinCritic(f, action_dim, hidden), in_keys=["features", "action"],
                              out_keys=["state_action_value"])
    return AgentModules(encoder=enc, actor=actor, value=TensorDictSequential(enc, critic), feature_dim=f)
