"""The study: what turns many training runs into the paper's tables, figures and claims.

:mod:`~iscm_torchrl.study.runner` runs every variant over seeds as one multirun of the trainer
(``python -m iscm_torchrl.study``); :mod:`~iscm_torchrl.study.variants` names the variants;
:mod:`~iscm_torchrl.study.report` builds the results page from the runs' committed small files, with
:mod:`~iscm_torchrl.study.rl_stats` (rliable's IQM and probability of improvement);
:mod:`~iscm_torchrl.study.probe` asks a pre-trained curiosity model what it rewards, and
:mod:`~iscm_torchrl.study.video` records a trained policy's episodes with their sound.

It may import the trainer and everything below it, never the commands.
"""

from iscm_torchrl.study.runner import run_dir, run_state, train_command
from iscm_torchrl.study.variants import AGENT_STAGES, VARIANTS

__all__ = ["AGENT_STAGES", "VARIANTS", "run_dir", "run_state", "train_command"]
