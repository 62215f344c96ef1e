"""``python -m iscm_torchrl.report preset=study``: the study's results page and figures (:mod:`iscm_torchrl.study.report`)."""

from __future__ import annotations

import hydra
from omegaconf import DictConfig

from iscm_torchrl.study.report import run_report
from iscm_torchrl.trainer.config_check import exit_on_config_error, run_checked


@hydra.main(config_path="configs", config_name="report", version_base="1.3")
@exit_on_config_error
def _main(cfg: DictConfig) -> None:
    run_report(cfg)


def main() -> None:
    run_checked(_main, "report")


if __name__ == "__main__":
    main()
