"""The typed schema of every command's config (hydra structured configs), registered in hydra's ConfigStore.

The values and their comments stay in the YAML files beside this module; the dataclasses say each
key's type, and the enums the values a key allows. Hydra merges each YAML file into its schema
when it composes a config, so an unknown key, a value of the wrong type (``seed=abc``,
``preset.gamma=abc``) or a value outside an enum (``stage=train``) is refused before the command
runs, in hydra's words. A field made with :func:`ranged` also says the range its value must be in
(``metadata``: what is allowed, in words, and the test), which
:func:`iscm_torchrl.trainer.config_check.check_ranges` applies; what a schema cannot say (files that
exist, CUDA, how values fit together) is checked by hand there.

What a run's config written before a key existed ran with is :mod:`iscm_torchrl.configs.upgrade`'s.

Each primary YAML file names its schema first in its defaults list (``- train_schema``); the
enums are ``StrEnum`` s, so a composed value compares and prints as its string.
"""

from collections.abc import Callable
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any, Optional

from hydra.core.config_store import ConfigStore
from omegaconf import MISSING

from iscm_torchrl import options
from iscm_torchrl.noise_schedule import FORMS, parse_schedule
from iscm_torchrl.scene import ALLOWED, SceneSettings

__all__ = ["AgentConfig", "ListenConfig", "DemoConfig", "PresetConfig", "ProbeConfig", "RecordConfig", "ReportConfig",
           "SceneConfig", "StudyConfig", "TaskConfig", "TrainConfig"]


def ranged(default: Any, allowed: str, ok: Callable[[Any], bool]) -> Any:
    """A dataclass field whose value must pass ``ok``; ``allowed`` says in words what passes (the
    refusal reads ``<key> must be <allowed>, got <value>``). A null passes: a key the agent has no use for."""
    return field(default=default, metadata={"allowed": allowed, "ok": ok})


def _is_schedule(text: str) -> bool:
    try:
        parse_schedule(text)
    except ValueError:
        return False
    return True


def whole_at_least(least: int) -> tuple[str, Callable[[Any], bool]]:
    """``ranged``'s words and test for a whole number of at least ``least``."""
    return f"a whole number >= {least}", lambda v: v >= least


POSITIVE_WHOLE = ("a positive whole number", lambda v: v > 0)
WHOLE = whole_at_least(0)
POSITIVE = ("positive", lambda v: v > 0)
UNIT = ("in [0, 1]", lambda v: 0.0 <= v <= 1.0)
DISCOUNT = ("in (0, 1]", lambda v: 0.0 < v <= 1.0)


# The values a key allows (hydra refuses the rest). Each member's value is its name.
Stage = StrEnum("Stage", "all pretrain finetune eval", module=__name__)
Init = StrEnum("Init", "full pr", module=__name__)
Curiosity = StrEnum("Curiosity", "iscm icm none", module=__name__)
# The agent's string settings: the values iscm_torchrl.options allows (the objectives' own checks).
Objective, EncoderLoss, FinetuneEncoderLoss, CrossmodalMode, EncoderSize, Precision, RAdamStep, UpdateSteps, \
    CriticRegression = (StrEnum(name, " ".join(values), module=__name__) for name, values in (
        ("Objective", options.OBJECTIVES), ("EncoderLoss", options.ENCODER_LOSSES),
        ("FinetuneEncoderLoss", options.ENCODER_LOSSES[1:]), ("CrossmodalMode", options.CROSSMODAL_MODES),
        ("EncoderSize", options.ENCODER_SIZES), ("Precision", options.PRECISIONS),
        ("RAdamStep", options.RADAM_STEPS), ("UpdateSteps", options.UPDATE_STEPS),
        ("CriticRegression", options.REGRESSIONS)))
Acting = StrEnum("Acting", "policy random", module=__name__)
# The scene's string settings, with the values iscm_torchrl.scene allows.
CubeMasses, CubeLayout, IKMode, ArmSpeed, GripperMap = (
    StrEnum(name, " ".join(ALLOWED[key]), module=__name__)
    for name, key in (("CubeMasses", "cube_masses"), ("CubeLayout", "cube_layout"), ("IKMode", "ik"),
                      ("ArmSpeed", "arm_speed"), ("GripperMap", "gripper")))
ListenPolicy = StrEnum("ListenPolicy", "scripted random", module=__name__)
# A trained stage: the name of its checkpoints, logs and summary entry. The order is the trainer's:
# a stage's env seed is ``seed + 1000 * index``.
StageName = StrEnum("StageName", "pretrain finetune_full finetune_pr finetune_scratch", module=__name__)


@dataclass
class TaskConfig:
    """A ``task/`` option: the ManiSkill env id, its control mode and episode length (steps)."""

    name: str = MISSING
    env_id: str = MISSING
    control_mode: str = MISSING
    max_episode_steps: int = ranged(MISSING, *whole_at_least(1))


_SCENE = SceneSettings()


@dataclass
class SceneConfig:
    """The ``scene`` node: the PushOut scene of both stages (:class:`iscm_torchrl.scene.SceneSettings`,
    whose defaults these are; ``scene=round3`` the env of rounds 2-3). Lengths in metres."""

    cube_size: float = _SCENE.cube_size
    cube_masses: CubeMasses = CubeMasses[_SCENE.cube_masses]
    cube_layout: CubeLayout = CubeLayout[_SCENE.cube_layout]
    ik: IKMode = IKMode[_SCENE.ik]
    ee_floor: float = _SCENE.ee_floor
    arm_speed: ArmSpeed = ArmSpeed[_SCENE.arm_speed]
    gripper: GripperMap = GripperMap[_SCENE.gripper]


@dataclass
class AgentConfig:
    """An ``agent/`` option. The curiosity keys (``objective`` ... ``batch_mean_crossmodal``) are null
    for agents without curiosity; the crossmodal ones for ICM."""

    name: str = MISSING
    curiosity: Curiosity = MISSING
    finetune_encoder_loss: FinetuneEncoderLoss = MISSING
    objective: Optional[Objective] = None
    encoder_loss: Optional[EncoderLoss] = None
    icm_scale: Optional[float] = ranged(None, *POSITIVE)
    loss_scale: Optional[float] = ranged(None, *POSITIVE)
    beta: Optional[float] = ranged(None, *UNIT)
    eps: Optional[float] = ranged(None, *POSITIVE)
    mode: Optional[CrossmodalMode] = None
    crossmodal_scale: Optional[float] = ranged(None, *POSITIVE)
    omega: Optional[float] = ranged(None, *POSITIVE)
    alpha: Optional[float] = ranged(None, *UNIT)
    lam: Optional[float] = ranged(None, *UNIT)
    batch_mean_crossmodal: Optional[bool] = None
    acting: Acting = Acting.policy
    # pre-training's exploration remedies (issue 57); each default is the reference's agent
    actor_warmup: int = ranged(0, *WHOLE)
    pre_tanh_weight: float = ranged(0.0, ">= 0", lambda v: v >= 0)
    stddev_schedule: str = ranged("0.2", FORMS, _is_schedule)
    seed_hold: int = ranged(1, *whole_at_least(1))


@dataclass
class PresetConfig:
    """A ``preset/`` option: network sizes, frame counts (env steps), the update's hyperparameters."""

    name: str = MISSING
    encoder: EncoderSize = MISSING
    hidden: int = ranged(MISSING, *POSITIVE_WHOLE)
    pretrain_frames: int = ranged(MISSING, *POSITIVE_WHOLE)
    finetune_frames: int = ranged(MISSING, *POSITIVE_WHOLE)
    init_random_frames: int = ranged(MISSING, *WHOLE)
    frames_per_batch: int = ranged(MISSING, *POSITIVE_WHOLE)
    update_every: int = ranged(MISSING, *POSITIVE_WHOLE)
    batch_size: int = ranged(MISSING, *POSITIVE_WHOLE)
    buffer_size: int = ranged(MISSING, *POSITIVE_WHOLE)
    n_step: int = ranged(MISSING, *POSITIVE_WHOLE)
    gamma: float = ranged(MISSING, *DISCOUNT)
    tau: float = ranged(MISSING, *DISCOUNT)
    lr: float = ranged(MISSING, *POSITIVE)
    smoothing_std: float = ranged(MISSING, ">= 0 (0: deterministic actions)", lambda v: v >= 0)
    eval_every: int = ranged(MISSING, *POSITIVE_WHOLE)
    log_every: int = ranged(MISSING, *POSITIVE_WHOLE)
    eval_episodes: int = ranged(MISSING, *POSITIVE_WHOLE)
    checkpoint_every: int = ranged(MISSING, *POSITIVE_WHOLE)
    precision: Precision = MISSING
    radam: RAdamStep = MISSING
    update_steps: UpdateSteps = UpdateSteps.sequential
    critic_regression: CriticRegression = CriticRegression.heads
    compile_frozen_encoder: bool = False
    # the fine-tunings stage=all runs after pre-training
    finetune_inits: list[Init] = field(default_factory=lambda: [Init.full, Init.pr])


@dataclass
class LoggerConfig:
    tensorboard: bool = MISSING
    wandb: bool = MISSING


@dataclass
class CollectorConfig:
    workers: int = ranged(MISSING, *WHOLE)


@dataclass
class EnvConfig:
    num_envs: int = ranged(MISSING, *whole_at_least(1))
    device: Optional[str] = MISSING


@dataclass
class TrainConfig:
    """``python -m iscm_torchrl.train`` (configs/config.yaml)."""

    task: TaskConfig = MISSING
    scene: SceneConfig = field(default_factory=SceneConfig)
    agent: AgentConfig = MISSING
    preset: PresetConfig = MISSING
    stage: Stage = MISSING
    init: Init = MISSING
    finetune_task: str = MISSING
    seed: int = ranged(MISSING, *WHOLE)
    run_dir: str = MISSING
    resume: bool = MISSING
    snapshot: Optional[str] = MISSING
    export_dir: Optional[str] = MISSING
    threads: Optional[int] = ranged(MISSING, "a whole number >= 1 or null", lambda v: v >= 1)
    logger: LoggerConfig = field(default_factory=LoggerConfig)
    collector: CollectorConfig = field(default_factory=CollectorConfig)
    env: EnvConfig = field(default_factory=EnvConfig)
    progress: bool = MISSING


@dataclass
class StudyConfig:
    """``python -m iscm_torchrl.study`` (configs/study.yaml)."""

    preset: PresetConfig = MISSING
    task: TaskConfig = MISSING
    scene: SceneConfig = field(default_factory=SceneConfig)
    seeds: int = ranged(MISSING, *whole_at_least(1))
    agents: list[str] = MISSING
    finetune_task: str = MISSING
    root: str = MISSING
    results: str = MISSING
    jobs: int = ranged(MISSING, *whole_at_least(1))
    progress: bool = MISSING
    dry_run: bool = MISSING


@dataclass
class ReportConfig:
    """``python -m iscm_torchrl.report`` (configs/report.yaml)."""

    preset: PresetConfig = MISSING
    root: str = MISSING
    page: str = MISSING
    notes: str = MISSING
    figures_dir: str = MISSING
    results: str = MISSING
    bins: int = ranged(MISSING, *whole_at_least(1))


@dataclass
class RecordConfig:
    """``python -m iscm_torchrl.record`` (configs/record.yaml)."""

    task: Optional[TaskConfig] = None
    run: Optional[str] = MISSING
    stage: StageName = MISSING
    seed: int = ranged(MISSING, *WHOLE)
    episodes: int = ranged(MISSING, *whole_at_least(1))
    out: Optional[str] = MISSING
    size: int = ranged(MISSING, *whole_at_least(16))
    spectrogram_steps: int = ranged(MISSING, *whole_at_least(1))


@dataclass
class DemoConfig:
    """``python -m iscm_torchrl.demo`` (configs/demo.yaml)."""

    task: TaskConfig = MISSING
    scene: SceneConfig = field(default_factory=SceneConfig)
    seed: int = ranged(MISSING, *WHOLE)
    frames_png: str = MISSING


@dataclass
class ListenConfig:
    """``python -m iscm_torchrl.listen`` (configs/listen.yaml)."""

    task: TaskConfig = MISSING
    scene: SceneConfig = field(default_factory=SceneConfig)
    seed: int = ranged(MISSING, *WHOLE)
    policy: ListenPolicy = MISSING
    out: str = MISSING


@dataclass
class ProbeConfig:
    """``python -m iscm_torchrl.probe`` (configs/probe.yaml)."""

    run: Optional[str] = MISSING
    episodes: int = ranged(MISSING, *whole_at_least(1))
    seed: int = ranged(MISSING, *WHOLE)


SCHEMAS: dict[str, Any] = {"train_schema": TrainConfig, "study_schema": StudyConfig, "report_schema": ReportConfig,
                           "record_schema": RecordConfig, "demo_schema": DemoConfig, "listen_schema": ListenConfig,
                           "probe_schema": ProbeConfig}


def register() -> None:
    """Store each command's schema in hydra's ConfigStore (idempotent), as ``<command>_schema``."""
    store = ConfigStore.instance()
    for name, node in SCHEMAS.items():
        store.store(name=name, node=node)


register()
