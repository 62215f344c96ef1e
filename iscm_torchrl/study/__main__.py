"""``python -m iscm_torchrl.study preset=round3 seeds=5``: the study's command
(:mod:`iscm_torchrl.study.runner`)."""

from __future__ import annotations

import hydra
from omegaconf import DictConfig

from iscm_torchrl.study.runner import run_study
from iscm_torchrl.trainer.config_check import exit_on_config_error, run_checked


@hydra.main(config_path="../configs", config_name="study", version_base="1.3")
@exit_on_config_error
def _main(cfg: DictConfig) -> None:
    run_study(cfg)


def main() -> None:
    run_checked(_main, "study")


if __name__ == "__main__":
    main()
