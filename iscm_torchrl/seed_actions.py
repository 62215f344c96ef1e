"""The seed frames' actions held for several frames: uniform random targets the arm has time to reach.

Uniform random actions drawn anew every frame (TorchRL's ``init_random_frames``, the reference's
``num_expl_steps``) make an end-effector target controller jitter around the box's middle; held for
``hold`` frames, each target is approached before the next is drawn. This is the temporally extended
random action of epsilon-z-greedy (Dabney, Ostrovski and Barreto, ICLR 2021; automl/Mighty's
``mighty_exploration/ez_greedy.py`` replays its frozen random action for a Zipf-drawn count), here with a
fixed count and in the seed frames only; DrQ-v2's ``ActionRepeatWrapper`` (``dmc.py``) holds every
action, random or not, for ``action_repeat`` frames.
"""

from __future__ import annotations

from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase

__all__ = ["HeldSeedPolicy"]


class HeldSeedPolicy(TensorDictModuleBase):
    """``policy`` after the first ``seed_frames`` frames; before, a uniform draw of ``action_spec``
    held for ``hold`` frames (a new draw every ``hold`` frames, counted from the stage's start).

    Args:
        policy: the acting policy (a TensorDict module writing ``action``).
        action_spec: the env's action spec (``rand()`` draws from torch's global generator, as
            TorchRL's ``RandomPolicy``).
        seed_frames: frames of held random actions.
        hold: frames each draw is held (1: a new draw every frame).

    Frames are counted by calls (one frame a call per env); :meth:`restart` sets the count where a
    collector's first step is (a collector calls its policy once as it is built, without a step).
    """

    def __init__(self, policy, action_spec, seed_frames: int, hold: int):
        super().__init__()
        if hold < 1 or seed_frames < 0:
            raise ValueError(f"hold ({hold}) must be >= 1 and seed_frames ({seed_frames}) >= 0")
        self.policy, self.action_spec = policy, action_spec
        self.seed_frames, self.hold = int(seed_frames), int(hold)
        self.in_keys, self.out_keys = list(policy.in_keys), ["action"]
        self.restart(0)

    def restart(self, frames: int) -> None:
        """Count from ``frames`` (the stage's frames at the next call), with a new draw at that call."""
        self.frames, self.action = int(frames), None

    def forward(self, td: TensorDictBase) -> TensorDictBase:
        frames, self.frames = self.frames, self.frames + td.numel()
        if frames >= self.seed_frames:
            return self.policy(td)
        if self.action is None or frames % self.hold == 0:
            self.action = self.action_spec.rand()
        return td.set("action", self.action.clone())
