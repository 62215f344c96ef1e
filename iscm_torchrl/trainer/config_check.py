"""Checks of the commands' command lines and configs: one clear line for each bad value.

Types, unknown keys and the values an enum allows are the schema's (configs/schema.py): hydra
refuses them when it composes, and :func:`check_composes` turns its message into one line. The
checks here apply the ranges the schema's fields give (:func:`check_ranges`) and check what a schema
cannot say: group options and sweeps, paths, CUDA, how values fit together. They run
before anything is created (no run directory, no env), so bad input never leaves a half-made run
behind; a command prints ``error: <message>`` and exits with code 2.
"""

from __future__ import annotations

import dataclasses
import functools
import importlib.util
import os
import re
import shutil
import sys
import tempfile
import typing
from collections.abc import Callable
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

import iscm_torchrl.configs  # noqa: F401  (registers the configs' types in hydra's ConfigStore)
from iscm_torchrl.configs.schema import SCHEMAS, TrainConfig
from iscm_torchrl.noise_schedule import parse_schedule

__all__ = ["ConfigError", "check_argv", "check_config", "check_output_file", "check_ranges", "check_scene",
           "check_writable_dir", "exit_on_config_error", "run_checked"]

CONFIG_DIR = Path(__file__).resolve().parents[1] / "configs"

class ConfigError(ValueError):
    """A bad command-line or config value; the message names it and what is allowed."""


def exit_on_config_error(fn: Callable[..., Any]) -> Callable[..., Any]:
    """Decorator: a ConfigError raised by ``fn`` prints ``error: <message>`` and exits with code 2
    (no traceback). Put it under ``@hydra.main``, which would report the exception at length."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return fn(*args, **kwargs)
        except ConfigError as e:
            print(f"error: {e}", file=sys.stderr)
            raise SystemExit(2) from None

    return wrapper


def run_checked(app: Callable[[], None], config_name: str) -> None:
    """Check the command line's ``group=option`` arguments (:func:`check_argv`) and that hydra can
    compose ``config_name`` with them (:func:`check_composes`: unknown keys, bad values), then run
    the hydra ``app``: bad input is one line and exit code 2, before anything runs."""
    exit_on_config_error(check_argv)(sys.argv[1:], CONFIG_DIR)
    exit_on_config_error(check_composes)(sys.argv[1:], config_name)
    app()


def hydra_command(config_name: str, body: Callable[[DictConfig], None]) -> Callable[[], None]:
    """The ``main`` of a command: the command line checked (:func:`run_checked`), hydra composes
    ``configs/<config_name>.yaml`` with it, its values are checked against their schema's ranges
    (:func:`check_ranges`), and ``body`` runs on the config; a ConfigError is one line and exit code 2."""
    import hydra

    @hydra.main(config_path=str(CONFIG_DIR), config_name=config_name, version_base="1.3")
    @exit_on_config_error
    def app(cfg: DictConfig) -> None:
        check_ranges(cfg, SCHEMAS[f"{config_name}_schema"])
        body(cfg)

    return functools.partial(run_checked, app, config_name)


SWEEP_FUNCTIONS = ("range(", "choice(", "interval(", "glob(", "tag(", "sort(", "shuffle(")


def check_composes(argv: list[str], config_name: str) -> None:
    """Compose ``config_name`` with the command line's overrides and raise ConfigError with hydra's
    message on one line. A sweep's comma list is composed value by value (the other keys at their
    first value); sweep functions (``range(...)``) and hydra's own ``hydra/...`` settings are left
    to hydra."""
    from hydra import compose, initialize_config_dir

    fixed, sweeps = [], []
    for arg in argv:
        if arg.startswith("-") or arg.lstrip("+~").startswith(("hydra/", "hydra.")):
            continue
        key, sep, value = arg.partition("=")
        if value.startswith(SWEEP_FUNCTIONS):
            continue
        if sep and "," in value and not value.startswith(("[", "{", "'", '"')):
            sweeps.append([f"{key}={v}" for v in value.split(",")])
        else:
            fixed.append(arg)
    firsts = [values[0] for values in sweeps]
    variants = [fixed + firsts[:i] + [v] + firsts[i + 1:] for i, values in enumerate(sweeps) for v in values]
    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base="1.3"):
        for overrides in variants or [fixed]:
            try:
                compose(config_name, overrides=overrides)
            except Exception as e:  # hydra's and omegaconf's errors: several lines, one meaning
                raise ConfigError(_one_line(e)) from None


def _one_line(error: BaseException) -> str:
    """Hydra's composition error in one line: omegaconf's message about the value (the cause of
    hydra's "Error merging override"), after the key it names; else hydra's own message."""
    cause = error.__cause__
    if cause is not None and str(error).startswith("Error merging override"):
        lines = [line.strip() for line in str(getattr(cause, "msg", None) or cause).splitlines() if line.strip()]
        key = getattr(cause, "full_key", None)
        if key and lines:
            return f"{key}: {lines[0]}"
    return " ".join(line.strip() for line in str(error).splitlines() if line.strip()) or type(error).__name__


def _options(config_dir: Path, group: str) -> list[str]:
    return sorted(p.stem for p in (config_dir / group).glob("*.yaml"))


def check_writable_dir(path: Path, name: str) -> None:
    """Raise ConfigError unless ``path`` is a directory, or can be made one, that this user can write."""
    if path.exists() and not path.is_dir():
        raise ConfigError(f"{name} {path} is a file, not a directory; choose a directory path")
    existing = next(p for p in (path.absolute(), *path.absolute().parents) if p.exists())
    try:  # a real probe: permission bits do not tell root (or a read-only mount) the truth
        if not existing.is_dir():
            raise OSError
        tempfile.TemporaryFile(dir=existing).close()
    except OSError:
        raise ConfigError(f"{name} {path} cannot be written ({existing} is not a writable directory)") from None


def check_output_file(path: Path, name: str, make_folder: bool = False) -> None:
    """Raise ConfigError unless a file can be written at ``path``: no directory, in a writable
    folder that exists (or, with ``make_folder``, that the command will make)."""
    if path.is_dir():
        raise ConfigError(f"{name}={path} is a directory; give a file path")
    folder = path.parent
    if not make_folder and not folder.is_dir():
        raise ConfigError(f"{name}={path}: the folder {folder} does not exist; make it first or choose another")
    check_writable_dir(folder, f"{name}'s folder")


def check_argv(argv: list[str], config_dir: Path) -> None:
    """Check ``group=option`` arguments (and ``finetune_task=``) against the config files.

    Comma lists (hydra multirun sweeps) are checked option by option.
    """
    for arg in argv:
        m = re.fullmatch(r"\+?(task|scene|agent|preset|finetune_task)=(.*)", arg)
        if not m:
            continue
        key, value = m.groups()
        group = "task" if key == "finetune_task" else key
        allowed = _options(config_dir, group)
        for option in value.split(","):
            if option not in allowed:
                raise ConfigError(f"unknown {key} {option!r}; allowed: {', '.join(allowed)}")


def check_scene(cfg: DictConfig) -> None:
    """Raise ConfigError naming a ``scene`` setting outside what :class:`iscm_torchrl.scene.SceneSettings`
    allows (its ranges; hydra's schema refuses the rest)."""
    from iscm_torchrl.scene import SceneSettings

    try:
        SceneSettings(**OmegaConf.to_container(cfg.scene, resolve=True, enum_to_str=True))
    except ValueError as e:
        raise ConfigError(f"scene.{e}") from None


def check_config(cfg: DictConfig) -> None:
    """Check the ranges the trainer's schema (configs/schema.py) gives, and what it cannot say: the
    CUDA a device needs, optional packages, and how values fit together."""
    check_ranges(cfg, TrainConfig)
    if not cfg.run_dir.strip():
        raise ConfigError(f"run_dir must be a directory path, got {cfg.run_dir!r}")
    if cfg.env.device not in (None, "cpu", "cuda") and not str(cfg.env.device).startswith("cuda:"):
        raise ConfigError(f"unknown env.device {cfg.env.device!r}; allowed: cpu, cuda, cuda:<n>, null")
    if cfg.env.device is not None and str(cfg.env.device).startswith("cuda") and not _has_cuda():
        raise ConfigError(f"env.device={cfg.env.device} needs CUDA, which this machine lacks; use env.device=cpu")
    if cfg.agent.curiosity == "none" and cfg.stage == "pretrain":
        raise ConfigError(f"agent={cfg.agent.name} has no pre-training; allowed stages: all, finetune, eval")
    for key in ("pretrain_frames", "finetune_frames"):
        if cfg.preset[key] % cfg.preset.frames_per_batch:
            raise ConfigError(f"preset.{key} ({cfg.preset[key]}) must be a multiple of preset.frames_per_batch "
                              f"({cfg.preset.frames_per_batch})")
    workers, fpb = cfg.collector.workers, cfg.preset.frames_per_batch
    if workers > 0 and (fpb % workers or fpb // workers < cfg.preset.n_step):
        raise ConfigError(f"collector.workers={workers} splits preset.frames_per_batch={fpb} into one piece per "
                          f"worker, each at least preset.n_step={cfg.preset.n_step} frames: use a multiple of "
                          f"{workers} of at least {workers * cfg.preset.n_step}")
    for name, package in (("tensorboard", "tensorboard"), ("wandb", "wandb")):
        if cfg.logger[name] and importlib.util.find_spec(package) is None:
            raise ConfigError(f"logger.{name}=true needs the {package} package: pip install {package}")
    if cfg.env.num_envs > 1 and not _has_cuda():
        raise ConfigError(f"env.num_envs={cfg.env.num_envs} needs ManiSkill's GPU simulator and CUDA, which this "
                          "machine lacks; use env.num_envs=1")
    _check_agent(cfg.agent)
    check_scene(cfg)
    inits = [str(init) for init in cfg.preset.finetune_inits]
    if not inits or len(set(inits)) < len(inits):
        raise ConfigError(f"preset.finetune_inits must list full, pr or both, each once, got {inits!r}")
    if cfg.agent.acting == "random" and cfg.stage == "all" and "pr" not in inits:
        raise ConfigError(f"agent={cfg.agent.name} acts at random in pre-training and fine-tunes its encoder alone: "
                          f"preset.finetune_inits must list pr, got {inits!r}")
    schedule = parse_schedule(cfg.agent.stddev_schedule)
    if workers > 0 and (schedule.init != schedule.final or cfg.agent.seed_hold > 1):
        raise ConfigError(f"agent.stddev_schedule={cfg.agent.stddev_schedule} and agent.seed_hold="
                          f"{cfg.agent.seed_hold} follow the stage's frames, which the collector's worker copies "
                          "do not see: use collector.workers=0, or a constant std and seed_hold=1")
    # inductor writes C++ for the CPU: without a compiler the first fine-tuning update would fail
    if cfg.preset.compile_frozen_encoder and cfg.env.device in (None, "cpu") and not _cxx_compiler():
        raise ConfigError("preset.compile_frozen_encoder=true needs a C++ compiler for torch.compile on the CPU "
                          "(g++ or clang++; or set CXX): install one or set preset.compile_frozen_encoder=false")


def _has_cuda() -> bool:
    """Whether torch sees a CUDA device (torch imported here only: a refusal of bad input stays light)."""
    import torch

    return torch.cuda.is_available()


def _cxx_compiler() -> str | None:
    """The C++ compiler inductor would use: ``$CXX``, else the first of g++, c++, clang++ on the PATH."""
    return os.environ.get("CXX") or next(filter(None, map(shutil.which, ("g++", "c++", "clang++"))), None)


def check_ranges(node: DictConfig, schema: type, prefix: str = "") -> None:
    """Raise ConfigError for the first value of ``node`` outside the range its ``schema`` field
    gives (:func:`iscm_torchrl.configs.schema.ranged`; a null passes), named by its dotted key
    (``preset.gamma``), in the nodes of ``schema``'s dataclass fields too."""
    hints = typing.get_type_hints(schema)
    for f in dataclasses.fields(schema):
        inner = [t for t in (hints[f.name], *typing.get_args(hints[f.name])) if dataclasses.is_dataclass(t)]
        if "ok" not in f.metadata and not inner:  # read only what is checked (an interpolation may not resolve)
            continue
        value, name = node.get(f.name), f"{prefix}{f.name}"
        if "ok" in f.metadata and value is not None and not f.metadata["ok"](value):
            raise ConfigError(f"{name} must be {f.metadata['allowed']}, got {value!r}")
        if inner and isinstance(value, DictConfig):
            check_ranges(value, inner[0], f"{name}.")


# The agent keys each kind of curiosity reads (the schema has them all, null where an agent has no
# use for them).
CURIOSITY_KEYS = {"icm": ("objective", "encoder_loss", "icm_scale", "loss_scale", "beta", "eps"),
                  "iscm": ("objective", "encoder_loss", "icm_scale", "loss_scale", "beta", "eps", "mode",
                           "crossmodal_scale", "omega", "alpha", "lam", "batch_mean_crossmodal")}


def _check_agent(agent: DictConfig) -> None:
    for key in CURIOSITY_KEYS.get(str(agent.curiosity), ()):
        if agent[key] is None:
            raise ConfigError(f"agent.{key} is null; agent.curiosity={agent.curiosity} needs it")
