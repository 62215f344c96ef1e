"""A run's small files, exported as each stage finishes (``export_dir``), and a run rebuilt from them
on a machine that lacks its directory."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

from iscm_torchrl.trainer import checkpoint

EXPORTED = ("config.yaml", "summary.json", "provenance.json")
PRETRAINED = "pretrained.pt"  # in an export: what a fine-tuning takes of the finished pre-training


def export_small_files(run_dir: Path, out: Path) -> None:
    """Copy what a report needs of a run's finished stages (``config.yaml``, ``summary.json``,
    ``provenance.json``, ``logs/**/*.csv``) to ``out``, replacing what was there; once pre-training
    has finished, also its networks that fine-tuning reads (:data:`PRETRAINED`: the encoder, the
    actor and the critic's trunk, about 5 MB at preset=cpu; no optimizer, curiosity models or replay
    buffer), so that :func:`restore_exported` can continue the run on another machine. Built beside
    ``out`` and renamed into place: a kill leaves the old export or the new one, whole."""
    tmp, old = out.with_name(out.name + ".tmp"), out.with_name(out.name + ".old")
    shutil.rmtree(tmp, ignore_errors=True)
    for rel in [*EXPORTED, *(p.relative_to(run_dir) for p in sorted((run_dir / "logs").rglob("*.csv")))]:
        (tmp / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(run_dir / rel, tmp / rel)
    final = run_dir / "checkpoints" / "pretrain_final.pt"
    if final.exists():
        state = checkpoint.load(final)
        modules = dict(state["modules"])
        modules["critic"] = {k: v for k, v in modules["critic"].items() if k.startswith("module.trunk.")}
        checkpoint.save_atomic(tmp / PRETRAINED, {"modules": modules, "config": state["config"],
                                                 "summary": state["summary"]})
    shutil.rmtree(old, ignore_errors=True)
    if out.exists():
        os.replace(out, old)
    os.replace(tmp, out)
    shutil.rmtree(old, ignore_errors=True)


def restore_exported(exported: Path, run_dir: Path) -> None:
    """Rebuild ``run_dir`` from :func:`export_small_files`' ``exported`` copy: its finished stages,
    and pre-training's networks as ``checkpoints/pretrain_final.pt``, so that ``resume=true`` goes on
    with the next stage (the fine-tuned networks are not exported: ``record`` and ``stage=eval``
    need a fine-tuning that ran on this machine)."""
    shutil.copytree(exported, run_dir, ignore=shutil.ignore_patterns(PRETRAINED), dirs_exist_ok=True)
    if (exported / PRETRAINED).exists():
        (run_dir / "checkpoints").mkdir(parents=True, exist_ok=True)
        shutil.copyfile(exported / PRETRAINED, run_dir / "checkpoints" / "pretrain_final.pt")


def same_summary(export: Path, summary: dict) -> bool:
    """Whether ``export`` holds the run's stages listed in ``summary`` (no stage missed)."""
    path = export / "summary.json"
    return path.exists() and json.loads(path.read_text()) == summary
