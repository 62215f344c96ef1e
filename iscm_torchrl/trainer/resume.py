"""Exact resume: a stage continues from its checkpoint as if it had never stopped.

A checkpoint keeps the models, optimizers, counters and random states, and the replay buffer holds
every transition of the stage so far. What it cannot hold is the live env: the physics of the
episode in progress, the controller's target, the sound transforms' ring-out tails and noise
generator, the stacked frames, the episode's return and statistics, ManiSkill's episode RNG. So a
resumed stage rebuilds them the way they were made: its env starts from the stage's seed and
replays the recorded actions through the same collector, frame by frame (:class:`ActionReplay`);
the eval env replays its resets (:func:`replay_eval_resets`). The physics is deterministic on the
CPU, so the replayed transitions equal the recorded ones, which :class:`Replay` checks batch by batch.
When the replay has caught up with the checkpoint, the random states are set to the checkpoint's
and the stage goes on: the same episodes, updates and logs as an uninterrupted run, bit for bit.

It needs the whole stage in the buffer and one env in this process: ``collector.workers=0``,
``env.num_envs=1``, and no more frames than ``buffer_size`` (every preset but ``paper``'s
pre-training). Elsewhere a resumed stage starts new episodes instead (:func:`can_replay`).
Replaying costs env steps only, about 3-5 ms a frame here: a minute or so for 20,000 frames.
"""

from __future__ import annotations

import sys

import torch
from tensordict import TensorDictBase
from torch import nn

__all__ = ["ActionReplay", "Replay", "can_replay", "replay_eval_resets"]


def can_replay(frames: int, replay: Replay, workers: int, num_envs: int) -> bool:
    """Whether a stage stopped after ``frames`` can be replayed exactly: one env in this process and
    every frame still recorded (the buffer has not wrapped around)."""
    return workers == 0 and num_envs == 1 and replay.frames == frames


class ActionReplay(nn.Module):
    """The recorded actions instead of the policy's, one per call, then the policy's own.

    Put after the acting policy (a ``TensorDictModule`` over ``action``): the policy still runs,
    so the collector sees the same keys; only the action it took is replaced while any are left.
    It passes actions through until :meth:`start` (a collector calls its policy once when it is
    built, to learn the policy's output keys).
    """

    def __init__(self):
        super().__init__()
        self.actions = torch.empty(0)
        self.calls = 0

    def start(self, actions: torch.Tensor) -> None:
        """Replay ``actions`` ``[T, *action_shape]`` (time order) from the next call on."""
        self.actions, self.calls = actions, 0

    def forward(self, action: torch.Tensor) -> torch.Tensor:
        if self.calls < len(self.actions):
            action = self.actions[self.calls].to(action).view_as(action)
            self.calls += 1
        return action


class Replay:
    """The frames a resumed stage replays before it goes on, checked against the recorded ones.

    The recorded frames are the replay buffer's storage (``[len, 1]``: time, env) followed by the
    transitions its n-step transform holds back until the next ones arrive (``[1, n]``: env, time).

    Args:
        replay_buffer: the stage's buffer, as loaded from its checkpoint.
        keys: the keys compared with each replayed batch (what was seen and done: the buffer keeps
            n-step returns and the observation n steps on as the "next" keys).
    """

    def __init__(self, replay_buffer, keys: tuple = ("pixels", "action")):
        from torchrl.envs import MultiStepTransform

        self.keys = keys
        self.parts = [replay_buffer.storage[:len(replay_buffer)][:, 0]]  # memory-mapped views: nothing read yet
        for t in replay_buffer.transform:
            if isinstance(t, MultiStepTransform) and t._buffer is not None:
                self.parts.append(t._buffer[0])
        self.frames = sum(len(part) for part in self.parts)
        self.done = 0
        self.diverged_at: int | None = None

    @property
    def pending(self) -> bool:
        """Whether frames are left to replay."""
        return self.done < self.frames

    def actions(self) -> torch.Tensor:
        """Every recorded action, ``[frames, *action_shape]``."""
        return torch.cat([part["action"] for part in self.parts])

    def _recorded(self, start: int, n: int) -> TensorDictBase:
        pieces, offset = [], 0
        for part in self.parts:
            lo, hi = max(start - offset, 0), min(start + n - offset, len(part))
            if lo < hi:
                pieces.append(part[lo:hi].select(*self.keys).clone())
            offset += len(part)
        return torch.cat(pieces)

    def check(self, batch: TensorDictBase) -> None:
        """Compare a collector batch ``[1, T]`` with the recorded frames it replays; on the first
        difference, say so once (the stage goes on from the replayed state, no longer exact)."""
        n = batch.numel()
        if self.diverged_at is None:
            recorded = self._recorded(self.done, n)
            if not all(torch.equal(batch[0].get(k), recorded.get(k).to(batch.device)) for k in self.keys):
                self.diverged_at = self.done
                print(f"resume: the replayed frames differ from the recorded ones from frame {self.done} on; "
                      "the stage goes on from the replayed state (not an exact resume)", file=sys.stderr)
        self.done += n


def replay_eval_resets(eval_env, evaluations: int, episodes: int) -> None:
    """Bring a fresh eval env's episode RNG to where ``evaluations`` evaluations of ``episodes``
    episodes left it: each evaluation episode is one reset (``rollout``), and ManiSkill draws an
    episode seed at each reset only (stepping draws nothing)."""
    for _ in range(evaluations * episodes):
        eval_env.reset()
