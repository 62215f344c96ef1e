"""The paper's study: every variant over several seeds, as one hydra multirun of the trainer.

``python -m iscm_torchrl.study preset=cpu seeds=3`` runs ``python -m iscm_torchrl.train -m`` over
``seed`` (outer) and ``agent`` (inner), so the first seed of every agent is done before the second
begins. Each run's directory is ``<root>/<preset>/<agent>/seed<seed>``; the trainer is called with
``resume=true``, so a finished stage is skipped and an interrupted one continues from its last
checkpoint: run the same command again after a kill and the study goes on. Each finished stage's
small files (and pre-training's networks) are copied to ``<results>/<preset>/<agent>/seed<seed>``
at once; on a machine without the run's directory the trainer rebuilds it from there, so a study
committed stage by stage goes on from a fresh clone.

The seven variants of the paper (Table I, Figs. 3 and 4) come from four trainer runs a seed:
``ddpg`` fine-tunes from scratch with its random encoder frozen (the reference), ``ddpg_enc``
(not one of the paper's) with the encoder trained by the critic (URLB's DDPG), and each curiosity
agent pre-trains once and fine-tunes twice, ``init=full`` and ``init=pr``
(:data:`~iscm_torchrl.study.variants.VARIANTS`). The
control ``icm_random`` (``agents=[...,icm_random]``) pre-trains ICM's losses on uniform random
actions and fine-tunes from its encoder alone.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from iscm_torchrl.study.variants import AGENT_STAGES
from iscm_torchrl.trainer.config_check import ConfigError, check_scene, check_writable_dir


def run_dir(root: str | Path, preset: str, agent: str, seed: int | str) -> Path:
    """Where the study keeps one trainer run (``agent``, ``seed`` may be hydra interpolations)."""
    return Path(root) / preset / agent / f"seed{seed}"


def run_state(path: Path, agent: str, exported: Path) -> str:
    """``done`` (every stage finished), ``partial`` (something to resume) or ``new``, from the run's
    directory ``path`` or, where this machine has none, from its ``exported`` small files (which
    the trainer restores it from)."""
    where = path if (path / "config.yaml").exists() else exported
    summary = where / "summary.json"
    finished = set(json.loads(summary.read_text())) if summary.exists() else set()
    if finished >= set(AGENT_STAGES[agent]):
        return "done"
    return "partial" if (where / "config.yaml").exists() else "new"


def train_command(cfg: DictConfig) -> list[str]:
    """The trainer's multirun command line for ``cfg`` (a study config)."""
    seeds = ",".join(str(s) for s in range(int(cfg.seeds)))
    command = [sys.executable, "-m", "iscm_torchrl.train", "-m", f"seed={seeds}", f"agent={','.join(cfg.agents)}",
               f"preset={cfg.preset.name}", f"task={cfg.task.name}", f"finetune_task={cfg.finetune_task}",
               "preset.finetune_inits=[full,pr]",  # every variant (the cpu preset's main job runs pr alone)
               *scene_overrides(cfg),
               "resume=true", f"progress={str(bool(cfg.progress)).lower()}",
               f"run_dir='{run_dir(cfg.root, cfg.preset.name, '${agent.name}', '${seed}')}'",
               f"export_dir='{run_dir(cfg.results, cfg.preset.name, '${agent.name}', '${seed}')}'",
               f"hydra.sweep.dir='{Path(cfg.root) / cfg.preset.name / 'multirun'}'"]
    if int(cfg.jobs) > 1:  # side by side: each run on its share of the cores
        threads = max(1, (os.cpu_count() or 1) // int(cfg.jobs))
        command += ["hydra/launcher=joblib", f"hydra.launcher.n_jobs={int(cfg.jobs)}", f"threads={threads}"]
    return command


def scene_overrides(cfg: DictConfig) -> list[str]:
    """The study's scene as the trainer's ``scene.<setting>=<value>`` arguments, every setting named."""
    scene = OmegaConf.to_container(cfg.scene, resolve=True, enum_to_str=True)
    return [f"scene.{key}={value}" for key, value in scene.items()]


def check_study(cfg: DictConfig) -> None:
    """Raise ConfigError naming a bad ``root``, ``results``, ``agents`` or ``scene`` value and what is
    allowed (``seeds`` and ``jobs``: their schema's ranges)."""
    for key in ("root", "results"):
        check_writable_dir(Path(cfg[key]), key)
    check_scene(cfg)
    unknown = [a for a in cfg.agents if a not in AGENT_STAGES]
    if unknown or not cfg.agents:
        raise ConfigError(f"unknown agents {list(unknown)}; allowed: a non-empty list of {', '.join(AGENT_STAGES)}")


def run_study(cfg: DictConfig) -> None:
    """Print each run's state and the trainer's command, then run it (``dry_run``: print only)."""
    check_study(cfg)
    states = {(a, s): run_state(run_dir(cfg.root, cfg.preset.name, a, s), a,
                                run_dir(cfg.results, cfg.preset.name, a, s))
              for s in range(int(cfg.seeds)) for a in cfg.agents}
    for (agent, seed), state in states.items():
        print(f"{agent:>9} seed {seed}: {state}")
    command = train_command(cfg)
    print(" ".join(command))
    if cfg.dry_run or all(state == "done" for state in states.values()):
        return
    # The trainer checks its own arguments (preset, task) and exits with 2 on bad ones.
    raise SystemExit(subprocess.call(command))
