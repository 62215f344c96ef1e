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

import importlib

__all__ = ["STAGE_NAMES", "run", "run_stage", "stages_for"]
_HOME = {"run": "runner", "stages_for": "runner", "STAGE_NAMES": "stage", "run_stage": "stage"}


def __getattr__(name: str):
    # imported when first asked for: they import torch, which a command refusing bad input
    # (through config_check, in this package) never needs
    if name in _HOME:
        return getattr(importlib.import_module(f"{__name__}.{_HOME[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
