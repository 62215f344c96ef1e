"""``python -m iscm_torchrl.probe run=runs/study/study/iscm/seed0``: what a pre-trained curiosity model rewards (:mod:`iscm_torchrl.study.probe`)."""

from __future__ import annotations

import hydra
from omegaconf import DictConfig

from iscm_torchrl.study.probe import run_probe
from iscm_torchrl.trainer.config_check import exit_on_config_error, run_checked


@hydra.main(config_path="configs", config_name="probe", version_base="1.3")
@exit_on_config_error
def _main(cfg: DictConfig) -> None:
    run_probe(cfg)


def main() -> None:
    run_checked(_main, "probe")


if __name__ == "__main__":
    main()
