"""Hydra configs of the commands: config.yaml (the trainer) with its task/, agent/, preset/ groups,
study.yaml, report.yaml, record.yaml, demo.yaml, listen.yaml, and their types (:mod:`.schema`,
registered in hydra's ConfigStore on import)."""

from iscm_torchrl.configs import schema  # noqa: F401
