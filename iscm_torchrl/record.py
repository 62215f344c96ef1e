"""``python -m iscm_torchrl.record run=runs/study/study/iscm/seed0``: a trained policy's episodes as MP4 with their sound (:mod:`iscm_torchrl.study.video`)."""

from __future__ import annotations

import hydra
from omegaconf import DictConfig

from iscm_torchrl.study.video import run_record
from iscm_torchrl.trainer.config_check import exit_on_config_error, run_checked


@hydra.main(config_path="configs", config_name="record", version_base="1.3")
@exit_on_config_error
def _main(cfg: DictConfig) -> None:
    run_record(cfg)


def main() -> None:
    run_checked(_main, "record")


if __name__ == "__main__":
    main()
