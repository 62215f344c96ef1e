"""Exploration statistics of finished episodes, from collected batches.

The paper's evaluation asks how curiosity explores, beside the reward it earns. Per finished
episode:

- ``impacts``: (step, cube) pairs whose impact impulse (summed over the step's substeps) is above
  zero, i.e. cube-steps holding an impact (the contact recorder already drops resting jitter);
- ``cube_displacement``: m, xy distance of each cube from where the episode placed it, summed over
  cubes, at the episode's last step;
- ``sound_fraction``: fraction of the episode's steps with a ``sound_event`` (only with sound on);
- ``tool_height``: m, the tool centre point's mean height above the table over the episode's steps
  (where the arm explores: the cubes' tops are at the cube edge).

Episodes cross batch boundaries, so the running sums live here, per env. They are not
checkpointed: a resumed stage rebuilds them by replaying its recorded frames (:mod:`iscm_torchrl.trainer.resume`).
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase

STAT_NAMES = ("impacts", "cube_displacement", "sound_fraction", "tool_height")


class EpisodeStats:
    """Running per-env sums; :meth:`update` returns the statistics of the episodes a batch finished.

    Batches are ``[N, T]`` tensordicts from a collector: ``("next", "impact_impulse")``
    [N, T, C, S], ``("next", "cube_displacement")`` [N, T, C], ``("next", "tcp_height")`` [N, T],
    ``("next", "done")`` [N, T, 1] and, with sound, ``("next", "sound_event")`` [N, T, k] (k stacked
    steps, the last is the step's own).
    """

    def __init__(self) -> None:
        self._impacts: torch.Tensor | None = None  # [N]
        self._sound: torch.Tensor | None = None  # [N]
        self._steps: torch.Tensor | None = None  # [N]
        self._height: torch.Tensor | None = None  # [N]

    def update(self, batch: TensorDictBase) -> dict[str, list[float]]:
        """Add a batch [N, T]; returns each statistic's values for the episodes finished in it."""
        nxt = batch["next"]
        if "impact_impulse" not in nxt.keys():
            return {}
        # To the CPU once: the loop below reads one time step at a time.
        impacts = (nxt["impact_impulse"].sum(-1) > 0).sum(-1).double().cpu()  # [N, T]
        # sound_event [N, T, k]: CatFrames stacks k steps, the step's own is the last.
        sound = nxt["sound_event"][..., -1].double().cpu() if "sound_event" in nxt.keys() else None
        done = nxt["done"].reshape(impacts.shape).cpu()
        displacement = nxt["cube_displacement"].sum(-1).double().cpu() if "cube_displacement" in nxt.keys() else None
        height = nxt["tcp_height"].reshape(impacts.shape).double().cpu() if "tcp_height" in nxt.keys() else None
        n = impacts.shape[0]
        if self._steps is None or self._steps.shape[0] != n:
            self._impacts, self._sound, self._steps, self._height = (torch.zeros(n, dtype=torch.float64)
                                                                     for _ in range(4))
        out: dict[str, list[float]] = {name: [] for name in STAT_NAMES}
        for t in range(impacts.shape[1]):  # a Python loop over time: episodes end at any step
            self._impacts += impacts[:, t]
            self._steps += 1
            if sound is not None:
                self._sound += sound[:, t]
            if height is not None:
                self._height += height[:, t]
            ended = done[:, t]
            if ended.any():
                out["impacts"] += self._impacts[ended].tolist()
                if displacement is not None:
                    out["cube_displacement"] += displacement[ended, t].tolist()
                if sound is not None:
                    out["sound_fraction"] += (self._sound[ended] / self._steps[ended]).tolist()
                if height is not None:
                    out["tool_height"] += (self._height[ended] / self._steps[ended]).tolist()
                for acc in (self._impacts, self._sound, self._steps, self._height):
                    acc[ended] = 0
        return {k: v for k, v in out.items() if v}
