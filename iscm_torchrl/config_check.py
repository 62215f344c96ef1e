"""Checks of the trainer's command line and config: one clear line for each bad value.

They run before anything is created (no run directory, no env), so bad input never leaves a
half-made run behind; ``iscm_torchrl.train`` prints ``error: <message>`` and exits with code 2.
"""

from __future__ import annotations

import functools
import importlib.util
import re
import sys
import tempfile
from pathlib import Path
from typing import Any, Callable

import torch

from omegaconf import DictConfig

__all__ = ["ConfigError", "check_argv", "check_config", "check_output_file", "check_seed", "check_writable_dir",
           "exit_on_config_error", "run_checked", "GROUPS"]

CONFIG_DIR = Path(__file__).with_name("configs")

GROUPS = ("task", "agent", "preset")
STAGES = ("all", "pretrain", "finetune", "eval")
INITS = ("full", "pr")
POSITIVE = ("pretrain_frames", "finetune_frames", "frames_per_batch", "batch_size", "buffer_size", "n_step",
            "update_every", "eval_every", "log_every", "eval_episodes", "checkpoint_every", "hidden")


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


SWEEP_FUNCTIONS = ("range(", "choice(", "interval(", "glob(", "tag(", "sort(", "shuffle(")


def check_composes(argv: list[str], config_name: str) -> None:
    """Compose ``config_name`` with the command line's overrides (a sweep's first value; hydra's own
    ``hydra/...`` settings left to hydra) and raise ConfigError with hydra's message on one line."""
    from hydra import compose, initialize_config_dir

    overrides = []
    for arg in argv:
        if arg.startswith("-") or arg.lstrip("+~").startswith(("hydra/", "hydra.")):
            continue
        key, sep, value = arg.partition("=")
        if value.startswith(SWEEP_FUNCTIONS):
            continue
        if sep and "," in value and not value.startswith(("[", "{", "'", '"')):
            value = value.split(",")[0]
        overrides.append(f"{key}{sep}{value}")
    try:
        with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base="1.3"):
            compose(config_name, overrides=overrides)
    except Exception as e:  # hydra's and omegaconf's errors: several lines, one meaning
        message = " ".join(line.strip() for line in str(e).splitlines() if line.strip())
        raise ConfigError(message or type(e).__name__) from None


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


def check_seed(seed: Any) -> None:
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise ConfigError(f"seed must be a whole number >= 0, got {seed!r}")


def check_argv(argv: list[str], config_dir: Path) -> None:
    """Check ``group=option`` arguments (and ``finetune_task=``) against the config files.

    Comma lists (hydra multirun sweeps) are checked option by option.
    """
    for arg in argv:
        m = re.fullmatch(r"\+?(task|agent|preset|finetune_task)=(.*)", arg)
        if not m:
            continue
        key, value = m.groups()
        group = "task" if key == "finetune_task" else key
        allowed = _options(config_dir, group)
        for option in value.split(","):
            if option not in allowed:
                raise ConfigError(f"unknown {key} {option!r}; allowed: {', '.join(allowed)}")


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def check_config(cfg: DictConfig) -> None:
    """Check the composed config's values."""
    check_seed(cfg.seed)
    if not isinstance(cfg.run_dir, str) or not cfg.run_dir.strip():
        raise ConfigError(f"run_dir must be a directory path, got {cfg.run_dir!r}")
    if cfg.env.device not in (None, "cpu", "cuda") and not str(cfg.env.device).startswith("cuda:"):
        raise ConfigError(f"unknown env.device {cfg.env.device!r}; allowed: cpu, cuda, cuda:<n>, null")
    if cfg.env.device is not None and str(cfg.env.device).startswith("cuda") and not torch.cuda.is_available():
        raise ConfigError(f"env.device={cfg.env.device} needs CUDA, which this machine lacks; use env.device=cpu")
    if cfg.threads is not None and (not isinstance(cfg.threads, int) or isinstance(cfg.threads, bool)
                                    or cfg.threads < 1):
        raise ConfigError(f"threads must be a whole number >= 1 or null, got {cfg.threads!r}")
    for key in ("gamma", "tau", "lr"):
        if not _is_number(cfg.preset[key]):
            raise ConfigError(f"preset.{key} must be a number, got {cfg.preset[key]!r}")
    for key in ("alpha", "beta", "lam", "omega", "eps", "icm_scale", "loss_scale", "crossmodal_scale"):
        if key in cfg.agent and not _is_number(cfg.agent[key]):
            raise ConfigError(f"agent.{key} must be a number, got {cfg.agent[key]!r}")
    if cfg.stage not in STAGES:
        raise ConfigError(f"unknown stage {cfg.stage!r}; allowed: {', '.join(STAGES)}")
    if cfg.init not in INITS:
        raise ConfigError(f"unknown init {cfg.init!r}; allowed: {', '.join(INITS)}")
    if cfg.agent.curiosity == "none" and cfg.stage == "pretrain":
        raise ConfigError(f"agent={cfg.agent.name} has no pre-training; allowed stages: all, finetune, eval")
    for key in POSITIVE:
        value = cfg.preset[key]
        if not isinstance(value, int) or isinstance(value, bool) or value <= 0:
            raise ConfigError(f"preset.{key} must be a positive whole number, got {value!r}")
    if not isinstance(cfg.preset.init_random_frames, int) or cfg.preset.init_random_frames < 0:
        raise ConfigError(f"preset.init_random_frames must be a whole number >= 0, got "
                          f"{cfg.preset.init_random_frames!r}")
    for key in ("pretrain_frames", "finetune_frames"):
        if cfg.preset[key] % cfg.preset.frames_per_batch:
            raise ConfigError(f"preset.{key} ({cfg.preset[key]}) must be a multiple of preset.frames_per_batch "
                              f"({cfg.preset.frames_per_batch})")
    if not isinstance(cfg.collector.workers, int) or cfg.collector.workers < 0:
        raise ConfigError(f"collector.workers must be a whole number >= 0, got {cfg.collector.workers!r}")
    workers, fpb = cfg.collector.workers, cfg.preset.frames_per_batch
    if workers > 0 and (fpb % workers or fpb // workers < cfg.preset.n_step):
        raise ConfigError(f"collector.workers={workers} splits preset.frames_per_batch={fpb} into one piece per "
                          f"worker, each at least preset.n_step={cfg.preset.n_step} frames: use a multiple of "
                          f"{workers} of at least {workers * cfg.preset.n_step}")
    for name, package in (("tensorboard", "tensorboard"), ("wandb", "wandb")):
        if cfg.logger[name] and importlib.util.find_spec(package) is None:
            raise ConfigError(f"logger.{name}=true needs the {package} package: pip install {package}")
    if not isinstance(cfg.env.num_envs, int) or cfg.env.num_envs < 1:
        raise ConfigError(f"env.num_envs must be a whole number >= 1, got {cfg.env.num_envs!r}")
    if cfg.env.num_envs > 1 and not torch.cuda.is_available():
        raise ConfigError(f"env.num_envs={cfg.env.num_envs} needs ManiSkill's GPU simulator and CUDA, which this "
                          "machine lacks; use env.num_envs=1")
    agent = cfg.agent
    if agent.curiosity not in ("iscm", "icm", "none"):
        raise ConfigError(f"unknown agent.curiosity {agent.curiosity!r}; allowed: iscm, icm, none")
    choices = [("objective", ("code", "paper")), ("encoder_loss", ("curiosity", "critic", "none")),
               ("finetune_encoder_loss", ("critic", "none"))]
    for key, allowed in choices:
        if key in agent and agent[key] not in allowed:
            raise ConfigError(f"unknown agent.{key} {agent[key]!r}; allowed: {', '.join(allowed)}")
    if cfg.preset.precision not in ("bf16", "fp32"):
        raise ConfigError(f"unknown preset.precision {cfg.preset.precision!r}; allowed: bf16, fp32")
    if agent.curiosity == "iscm" and agent.mode not in ("discriminator", "regressor"):
        raise ConfigError(f"unknown agent.mode {agent.mode!r}; allowed: discriminator, regressor")
    for key in ("alpha", "beta", "lam"):
        if key in agent and not 0.0 <= agent[key] <= 1.0:
            raise ConfigError(f"agent.{key} must be in [0, 1], got {agent[key]!r}")
    for key in ("omega", "eps", "icm_scale", "loss_scale", "crossmodal_scale"):
        if key in agent and not agent[key] > 0:
            raise ConfigError(f"agent.{key} must be positive, got {agent[key]!r}")
    if not 0.0 < cfg.preset.gamma <= 1.0:
        raise ConfigError(f"preset.gamma must be in (0, 1], got {cfg.preset.gamma!r}")
    if not 0.0 < cfg.preset.tau <= 1.0:
        raise ConfigError(f"preset.tau must be in (0, 1], got {cfg.preset.tau!r}")
    if not cfg.preset.lr > 0:
        raise ConfigError(f"preset.lr must be positive, got {cfg.preset.lr!r}")
    if cfg.preset.encoder not in ("paper", "lite"):
        raise ConfigError(f"unknown preset.encoder {cfg.preset.encoder!r}; allowed: paper, lite")
