"""Hydra configs of the trainer: config.yaml and the task/, agent/, preset/ groups."""
