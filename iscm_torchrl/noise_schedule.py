"""Noise schedules written as the paper's code and DrQ-v2 write them (``stddev_schedule``).

A schedule is a string: a constant (``"0.2"``, the reference's acting std) or
``"linear(init, final, duration)"``, the std going linearly from ``init`` at frame 0 to ``final`` at
``duration`` frames and staying there. This is ``utils.schedule`` of facebookresearch/drqv2 (and of
URLB, from which xf-zhao/ISCM's ``utils.py`` comes): ``mix = clip(step / duration, 0, 1)``,
``(1 - mix) * init + mix * final``; its ``step_linear`` form is not offered here. Their ``step`` is
the agent's step; here it is the stage's frames (env steps; we repeat no action). Pure Python: the
configs' checks parse a schedule without importing torch.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

__all__ = ["FORMS", "Schedule", "parse_schedule"]

FORMS = "a number >= 0 (e.g. 0.2) or linear(init, final, duration): stds >= 0, duration > 0 frames"
_NUMBER = r"\s*([-+0-9.eE]+)\s*"
_LINEAR = re.compile(rf"linear\({_NUMBER},{_NUMBER},{_NUMBER}\)")


@dataclass(frozen=True)
class Schedule:
    """A std as a function of frames: ``init`` to ``final`` linearly over ``duration`` frames, then
    ``final``; ``duration=None``: ``init`` always. A plain object: it pickles (a collector's workers)."""

    init: float
    final: float
    duration: float | None = None

    def __call__(self, frames: int) -> float:
        if self.duration is None:
            return self.init
        mix = min(max(frames / self.duration, 0.0), 1.0)
        return (1.0 - mix) * self.init + mix * self.final


def parse_schedule(text: str) -> Schedule:
    """The schedule ``text`` as a :class:`Schedule` (frames -> std); ValueError naming ``text`` and the
    allowed forms if it is neither form or has a negative std or a duration <= 0."""
    text = str(text).strip()
    try:
        std = float(text)
    except ValueError:
        match = _LINEAR.fullmatch(text)
        try:
            init, final, duration = (float(g) for g in match.groups()) if match else (None, None, None)
        except ValueError:
            init = None
        if init is None or min(init, final) < 0 or not duration > 0:
            raise ValueError(f"{text!r} is not a noise schedule; allowed: {FORMS}") from None
        return Schedule(init, final, duration)
    if not std >= 0:
        raise ValueError(f"{text!r} is not a noise schedule; allowed: {FORMS}")
    return Schedule(std, std)
