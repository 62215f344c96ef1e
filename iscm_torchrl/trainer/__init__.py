"""The trainer: what makes one training run, from a config to its run directory.

:mod:`~iscm_torchrl.trainer.runner` runs a config's stages in order (``python -m iscm_torchrl.train`` is
its command), :mod:`~iscm_torchrl.trainer.stage` one stage top to bottom (build, load, collect and
update, evaluate, finish) from the parts :mod:`~iscm_torchrl.trainer.build` makes; beside them the
atomic checkpoints (:mod:`~iscm_torchrl.trainer.checkpoint`), exact resume
(:mod:`~iscm_torchrl.trainer.resume`), the export of a run's small files
(:mod:`~iscm_torchrl.trainer.export`), provenance, the allocator setting, the per-episode exploration
statistics the trainer logs (:mod:`~iscm_torchrl.trainer.episode_stats`) and the input checks every
command uses (:mod:`~iscm_torchrl.trainer.config_check`).

It may import the pieces below it (``tasks``, ``transforms``, ``envs``, ``networks``, ``objectives``,
``configs``), never the study or the commands.
"""

from iscm_torchrl.trainer.runner import run, stages_for
from iscm_torchrl.trainer.stage import STAGE_NAMES, run_stage

__all__ = ["STAGE_NAMES", "run", "run_stage", "stages_for"]
