"""Networks of the ISCM agent (DrQ/URLB-style DDPG on pixels), as TensorDict modules.

- :class:`Encoder` phi: 3 stacked RGB frames uint8 [B, 9, 84, 84] -> features [B, F]; pixels are
  scaled to ``x / 255 - 0.5``, four 3x3 convolutions of 32 channels with ReLU, orthogonal init.
  ``size="paper"``: strides (2, 1, 1, 1) -> 32 x 35 x 35 = 39,200 features (the reference code);
  ``size="lite"``: strides (2, 2, 2, 1) -> 32 x 7 x 7 = 1,568 features, for CPU runs.
- :class:`Actor`: Linear(F -> 50) LayerNorm Tanh trunk, 1024-1024 ReLU MLP, tanh action.
- :class:`TwinCritic`: its own 50-d trunk, the action concatenated, two Q heads 1024-1024 ->
  ``state_action_value`` [B, 2] (one column a head).
- :class:`RandomShift`: random-shift augmentation (replicate pad 4, random crop), pixels only.
- :func:`exploration_noise`: Gaussian action noise, std 0.2 clipped at 0.3, then clipped to [-1, 1].

:func:`make_agent_modules` wires them with keys: the encoder reads ``pixels`` and writes
``features``; the actor reads ``features`` and writes ``action``; the value network is the encoder
followed by the critic (``pixels``, ``action`` -> ``state_action_value``), so that the critic loss
trains the encoder while the actor, which reads features computed without gradient, does not.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict.nn import TensorDictModule, TensorDictSequential
from torch import nn

__all__ = ["ENCODER_STRIDES", "Encoder", "Actor", "TwinCritic", "RandomShift", "AgentModules",
           "make_agent_modules", "exploration_noise"]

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
    """(features [B, F], action [B, A]) -> the two heads' Q values [B, 2]."""

    def __init__(self, feature_dim: int, action_dim: int, hidden: int = HIDDEN):
        super().__init__()
        self.trunk = _trunk(feature_dim)
        self.q1 = _mlp(TRUNK_DIM + action_dim, 1, hidden)
        self.q2 = _mlp(TRUNK_DIM + action_dim, 1, hidden)
        self.apply(orthogonal_init)

    def forward(self, features: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        h = torch.cat([self.trunk(features), action], dim=-1)
        return torch.cat([self.q1(h), self.q2(h)], dim=-1)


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


@dataclass
class AgentModules:
    """The agent's TensorDict modules, sharing one encoder."""

    encoder: TensorDictModule  # pixels -> features
    actor: TensorDictModule  # features -> action
    value: TensorDictSequential  # (pixels, action) -> state_action_value [B, 2]; encoder inside
    feature_dim: int


def make_agent_modules(action_dim: int, encoder_size: str = "lite", in_channels: int = 9,
                       image_size: int = 84, hidden: int = HIDDEN) -> AgentModules:
    """Encoder, actor and value network with the keys above (fresh parameters)."""
    encoder = Encoder(encoder_size, in_channels, image_size)
    f = encoder.out_dim
    enc = TensorDictModule(encoder, in_keys=["pixels"], out_keys=["features"])
    actor = TensorDictModule(Actor(f, action_dim, hidden), in_keys=["features"], out_keys=["action"])
    critic = TensorDictModule(TwinCritic(f, action_dim, hidden), in_keys=["features", "action"],
                              out_keys=["state_action_value"])
    return AgentModules(encoder=enc, actor=actor, value=TensorDictSequential(enc, critic), feature_dim=f)
