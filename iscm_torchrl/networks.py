"""Networks of the ISCM agent (URLB-style DDPG on pixels), as TensorDict modules.

- :class:`Encoder` phi: 3 stacked RGB frames uint8 [B, 9, 84, 84] -> features [B, F]; pixels are
  scaled to ``x / 255 - 0.5`` (folded into the first convolution's weights), four 3x3 convolutions
  of 32 channels with ReLU, orthogonal init.
  ``size="paper"``: strides (2, 1, 1, 1) -> 32 x 35 x 35 = 39,200 features (the reference code);
  ``size="lite"``: strides (2, 2, 2, 1) -> 32 x 7 x 7 = 1,568 features, for CPU runs.
- :class:`Actor`: Linear(F -> 50) LayerNorm Tanh trunk, 1024-1024 ReLU MLP, tanh action.
- :class:`TwinCritic`: its own 50-d trunk, the action concatenated, two Q heads 1024-1024; it
  writes both heads and their minimum (clipped double-Q).
- :class:`RandomShift`: random-shift augmentation (replicate pad 4, random crop) on uint8 pixels.
- :func:`exploration_noise`: acting noise, Gaussian std 0.2 (or a schedule's), unclipped, the action clamped
  to [-1, 1].
- :class:`SmoothingNoise`: the reference's noise on the actions of the TD target and the actor
  loss (std 0.2 clipped at 0.3, clamped to [-1 + 1e-6, 1 - 1e-6] with a straight-through gradient).

:func:`make_agent_modules` wires them with keys: the encoder reads ``pixels`` and writes
``features``; the actor reads ``features`` and writes ``action``; the critic reads ``features`` and
``action`` and writes ``state_action_value`` [B, 1] (the minimum) and ``state_action_value_heads``
[B, 2].
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict.nn import TensorDictModule
from torch import nn
from torch.nn import functional as F
from torchrl.envs.utils import ExplorationType, exploration_type

from iscm_torchrl.noise_schedule import parse_schedule
from iscm_torchrl.options import ENCODER_SIZES

__all__ = ["ENCODER_STRIDES", "Encoder", "Actor", "TwinCritic", "RandomShift", "AgentModules", "make_agent_modules",
           "exploration_noise", "ExplorationNoise", "SmoothingNoise", "orthogonal_init"]

ENCODER_STRIDES = dict(zip(ENCODER_SIZES, ((2, 1, 1, 1), (2, 2, 2, 1)), strict=True))  # paper, lite
TRUNK_DIM = 50
HIDDEN = 1024
ACTING_STD = 0.2
SMOOTHING_STD, SMOOTHING_CLIP, SMOOTHING_EPS = 0.2, 0.3, 1e-6


def orthogonal_init(module: nn.Module) -> None:
    """Orthogonal weights, zero biases (ReLU gain for convolutions), as the reference's ``weight_init``.

    Use with ``module.apply``."""
    if isinstance(module, nn.Linear):
        nn.init.orthogonal_(module.weight)
        nn.init.zeros_(module.bias)
    elif isinstance(module, nn.Conv2d):
        nn.init.orthogonal_(module.weight, nn.init.calculate_gain("relu"))
        nn.init.zeros_(module.bias)


class Encoder(nn.Module):
    """Stacked frames uint8 [B, C, H, W] -> features [B, F] (``F = out_dim``).

    Computes ``convnet(pixels / 255 - 0.5)``; the scaling is folded into the first convolution
    (weights / 255, bias - 0.5 * sum of weights), so the pixels enter as exact integers, also in bf16.
    Weights and activations are kept channels-last; the features keep the (C, H, W) order.
    """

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
        self.to(memory_format=torch.channels_last)  # oneDNN's fast layout: 2x here in fp32 and bf16

    def forward(self, pixels: torch.Tensor) -> torch.Tensor:
        first = self.convnet[0]
        weight = first.weight / 255.0
        bias = first.bias - 0.5 * first.weight.sum((1, 2, 3))
        device = pixels.device.type
        dtype = torch.get_autocast_dtype(device) if torch.is_autocast_enabled(device) else weight.dtype
        # cast, then transpose: 3x faster here than the transposing cast (2.1 against 6.4 ms a batch of 128)
        x = pixels.reshape(-1, *pixels.shape[-3:]).to(dtype).contiguous(memory_format=torch.channels_last)
        h = self.convnet[1:](F.conv2d(x, weight, bias, first.stride))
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

    def pre_tanh(self, features: torch.Tensor) -> torch.Tensor:
        """The action before its tanh [B, A] (what a pre-activation penalty reads)."""
        return self.policy(self.trunk(features))

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        return torch.tanh(self.pre_tanh(features))


class TwinCritic(nn.Module):
    """(features [B, F], action [B, A]) -> (min(Q1, Q2) [B, 1], both heads [B, 2]).

    The reference's critic: one trunk, the action concatenated after it, two Q heads. The TD target
    and the actor read the minimum; the regression trains both heads
    (:class:`~iscm_torchrl.objectives.TwinQDDPGLoss`).
    """

    def __init__(self, feature_dim: int, action_dim: int, hidden: int = HIDDEN):
        super().__init__()
        self.trunk = _trunk(feature_dim)
        self.q1 = _mlp(TRUNK_DIM + action_dim, 1, hidden)
        self.q2 = _mlp(TRUNK_DIM + action_dim, 1, hidden)
        self.apply(orthogonal_init)

    def heads(self) -> list[nn.Module]:
        """The Q heads (what a fine-tuning from a pre-trained critic starts afresh)."""
        return [self.q1, self.q2]

    def forward(self, features: torch.Tensor, action: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        h = torch.cat([self.trunk(features), action.to(features.dtype)], dim=-1)
        heads = torch.cat([self.q1(h), self.q2(h)], dim=-1)
        return heads.amin(-1, keepdim=True), heads


class RandomShift(nn.Module):
    """Random-shift augmentation of images [B, C, H, W] (H == W), any dtype (uint8 stays uint8).

    Each image is shifted by its own integer offsets in [-pad, pad] pixels, edge pixels repeated:
    the replicate-padded crop of DrQ, which the reference computes with ``grid_sample`` on floats.
    Here one gather of the flat image by precomputed indices, no padding and no float copy.
    The offsets are drawn from ``generator`` as ``randint(0, 2 * pad + 1, (B, 2))``, column 0 the
    horizontal one, as the reference's draw.
    """

    def __init__(self, pad: int = 4):
        super().__init__()
        self.pad = pad

    def forward(self, x: torch.Tensor, generator: torch.Generator | None = None) -> torch.Tensor:
        b, c, h, w = x.shape
        shift = torch.randint(0, 2 * self.pad + 1, (b, 2), generator=generator, device=x.device) - self.pad
        rows = (torch.arange(h, device=x.device) + shift[:, 1:]).clamp_(0, h - 1)  # [B, H]
        cols = (torch.arange(w, device=x.device) + shift[:, :1]).clamp_(0, w - 1)  # [B, W]
        index = (rows[:, :, None] * w + cols[:, None, :]).reshape(b, 1, h * w).expand(b, c, h * w)
        return x.reshape(b, c, h * w).gather(2, index).reshape(b, c, h, w)


def exploration_noise(action: torch.Tensor, std: float = ACTING_STD,
                      generator: torch.Generator | None = None) -> torch.Tensor:
    """``action`` plus Gaussian noise of ``std`` (unclipped, as the reference acts), clamped to [-1, 1]."""
    noise = torch.randn(action.shape, generator=generator, device=action.device, dtype=action.dtype) * std
    return (action + noise).clamp(-1.0, 1.0)


class ExplorationNoise(nn.Module):
    """:func:`exploration_noise` on the action, except under a deterministic exploration type
    (TorchRL's ``set_exploration_type``, as in evaluation).

    Its std follows ``schedule`` (:func:`iscm_torchrl.noise_schedule.parse_schedule`: ``"0.2"``, the
    reference's constant, or ``"linear(init, final, duration)"`` over frames); :meth:`step` sets it
    for a frame count, as TorchRL's annealed exploration modules are stepped by the training loop.
    """

    def __init__(self, schedule: str = str(ACTING_STD)):
        super().__init__()
        self.std_at = parse_schedule(schedule)
        self.std = self.std_at(0)

    def step(self, frames: int) -> None:
        """Set the std to the schedule's at ``frames`` (the stage's frames so far)."""
        self.std = self.std_at(frames)

    def forward(self, action: torch.Tensor) -> torch.Tensor:
        if exploration_type() in (ExplorationType.DETERMINISTIC, ExplorationType.MODE, ExplorationType.MEAN):
            return action
        return exploration_noise(action, self.std)


class SmoothingNoise(nn.Module):
    """The noise on the actions the losses evaluate (the TD target's next action, the actor loss's).

    ``a + clip(N(0, std), -clip, clip)`` clamped to ``[-1 + eps, 1 - eps]`` with a straight-through
    gradient (the clamp passes the gradient unchanged), as the reference's ``TruncatedNormal.sample``.
    Draws from ``generator`` (the update's, checkpointed); ``std=0`` switches it off.
    """

    def __init__(self, std: float = SMOOTHING_STD, clip: float = SMOOTHING_CLIP, eps: float = SMOOTHING_EPS,
                 generator: torch.Generator | None = None):
        super().__init__()
        self.std, self.clip, self.eps = float(std), float(clip), float(eps)
        self.generator = generator

    def forward(self, action: torch.Tensor) -> torch.Tensor:
        if self.std == 0:
            return action
        noise = torch.randn(action.shape, generator=self.generator, device=action.device, dtype=torch.float32)
        x = action + (noise * self.std).clamp(-self.clip, self.clip).to(action.dtype)
        return x + (x.clamp(-1.0 + self.eps, 1.0 - self.eps) - x).detach()


@dataclass
class AgentModules:
    """The agent's TensorDict modules."""

    encoder: TensorDictModule  # pixels -> features
    actor: TensorDictModule  # features -> action
    critic: TensorDictModule  # (features, action) -> state_action_value [B, 1], state_action_value_heads [B, 2]
    feature_dim: int


def make_agent_modules(action_dim: int, encoder_size: str = "lite", in_channels: int = 9,
                       image_size: int = 84, hidden: int = HIDDEN) -> AgentModules:
    """Encoder, actor and critic with the keys above (fresh parameters, drawn in that order)."""
    encoder = Encoder(encoder_size, in_channels, image_size)
    f = encoder.out_dim
    actor = TensorDictModule(Actor(f, action_dim, hidden), in_keys=["features"], out_keys=["action"])
    critic = TensorDictModule(TwinCritic(f, action_dim, hidden), in_keys=["features", "action"],
                              out_keys=["state_action_value", "state_action_value_heads"])
    return AgentModules(encoder=TensorDictModule(encoder, in_keys=["pixels"], out_keys=["features"]), actor=actor,
                        critic=critic, feature_dim=f)
