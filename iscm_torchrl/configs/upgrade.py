"""A run's saved ``config.yaml`` brought up to today's keys: what each change added, and what a run
whose config predates it ran with.

The schema's defaults (:mod:`iscm_torchrl.configs.schema`) are today's; a run directory made before a
key existed ran with the value :data:`ADDED` names, which is what :func:`upgrade` fills in wherever a
saved config is used to rebuild a run's env, networks or update (the probe, the video, the scene of a
resume). Dated notes of what older configs lack live here, not in the schema.
"""

from __future__ import annotations

from pathlib import Path

from omegaconf import DictConfig, OmegaConf

__all__ = ["ADDED", "SCENE_BEFORE", "upgrade"]

SCENE_BEFORE = Path(__file__).resolve().parent / "scene" / "round3.yaml"  # the env of rounds 2-3
# key -> (the day it came, the value a config without it ran with)
ADDED: dict[str, tuple[str, object]] = {
    "agent.acting": ("2026-12-21", "policy"),
    "preset.update_steps": ("2026-12-21", "sequential"),
    "preset.critic_regression": ("2026-12-21", "heads"),
    "preset.compile_frozen_encoder": ("2026-12-21", False),
    "preset.finetune_inits": ("2026-12-21", ["full", "pr"]),
    "agent.actor_warmup": ("2026-12-25", 0),
    "agent.pre_tanh_weight": ("2026-12-25", 0.0),
    "agent.stddev_schedule": ("2026-12-25", "0.2"),
    "agent.seed_hold": ("2026-12-25", 1),
}


def upgrade(cfg: DictConfig) -> DictConfig:
    """A copy of the run config ``cfg`` with every key of :data:`ADDED` it lacks set to what it ran
    with, and, where it has no ``scene`` node (written before 2026-12-25), round 3's scene
    (``configs/scene/round3.yaml``) with its task's ``cube_masses``."""
    out = OmegaConf.create(OmegaConf.to_container(cfg, resolve=True, enum_to_str=True))
    for key, (_, value) in ADDED.items():
        node = key.split(".")[0]
        if node in out and OmegaConf.select(out, key) is None:
            OmegaConf.update(out, key, value)
    if out.get("scene") is None:
        scene = OmegaConf.load(SCENE_BEFORE)
        scene.cube_masses = (out.get("task") or {}).get("cube_masses", scene.cube_masses)
        out.scene = scene
    return out
