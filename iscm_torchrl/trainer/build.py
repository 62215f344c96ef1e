"""The parts a stage is made of, built from its config: the env, the curiosity model, the acting
policy, the replay buffer, the loggers, and fine-tuning's start from a pre-training checkpoint."""

from __future__ import annotations

import inspect
from pathlib import Path

import torch
from omegaconf import DictConfig, OmegaConf

from iscm_torchrl.configs.schema import TaskConfig
from iscm_torchrl.configs.upgrade import upgrade
from iscm_torchrl.scene import SceneSettings
from iscm_torchrl.trainer import checkpoint
from iscm_torchrl.trainer.config_check import CONFIG_DIR


def task_config(name: str) -> DictConfig:
    """The task group's config ``configs/task/<name>.yaml`` (``env_id``, ``control_mode``...), typed."""
    return OmegaConf.merge(OmegaConf.structured(TaskConfig), OmegaConf.load(CONFIG_DIR / "task" / f"{name}.yaml"))


def scene_kwargs(cfg: DictConfig) -> dict:
    """``gym.make``'s scene keyword arguments of a run's config (its ``scene`` node; an older config's
    scene: :func:`~iscm_torchrl.configs.upgrade.upgrade`)."""
    scene = cfg.get("scene") or upgrade(cfg).scene
    return SceneSettings(**OmegaConf.to_container(scene, resolve=True, enum_to_str=True)).kwargs()


def env_kwargs(cfg: DictConfig, task: DictConfig) -> dict:
    """``make_env``'s keyword arguments for ``task`` in the run ``cfg``: its control mode and the scene."""
    return dict(control_mode=task.control_mode, **scene_kwargs(cfg))


def build_env(cfg: DictConfig, task: DictConfig, sound: bool, seed: int):
    """The TorchRL env of a stage, with episode returns summed (``episode_reward``)."""
    from torchrl.envs import RewardSum

    from iscm_torchrl.envs import make_env

    env = make_env(task.env_id, sound=sound, seed=seed, num_envs=int(cfg.env.num_envs), device=cfg.env.device,
                   **env_kwargs(cfg, task))
    env.append_transform(RewardSum())
    return env


class EnvFactory:
    """A picklable env constructor for MultiSyncCollector workers."""

    def __init__(self, cfg: DictConfig, task: DictConfig, sound: bool, seed: int):
        self.cfg, self.task, self.sound, self.seed = cfg, task, sound, seed

    def __call__(self):
        return build_env(self.cfg, self.task, self.sound, self.seed)


def signature_kwargs(constructor, *nodes: DictConfig) -> dict:
    """The keyword-only arguments of ``constructor`` that the config ``nodes`` hold (a later node's
    value wins), as plain values: a config group reaches a constructor by the names they share, so a
    new setting is its schema field, its YAML line and the constructor's parameter."""
    names = {n for n, p in inspect.signature(constructor).parameters.items() if p.kind is p.KEYWORD_ONLY}
    values = {}
    for node in nodes:
        plain = OmegaConf.to_container(node, resolve=True)
        values.update({k: v for k, v in plain.items() if k in names})
    return values


def build_curiosity(cfg: DictConfig, feature_dim: int, action_dim: int):
    """The agent's curiosity loss (``ICMLoss`` or ``ISCMLoss``, from the agent's keys of the same
    names), or None for DDPG."""
    from iscm_torchrl.objectives import ICMLoss, ISCMLoss

    loss = {"icm": ICMLoss, "iscm": ISCMLoss}.get(str(cfg.agent.curiosity))
    if loss is None:
        return None
    return loss(feature_dim, action_dim, hidden=cfg.preset.hidden, **signature_kwargs(loss, cfg.agent))


def build_updater(cfg: DictConfig, modules, curiosity, *, pretrain: bool, target_critic, device, seed: int):
    """The stage's update (:class:`~iscm_torchrl.objectives.CuriosityDDPG`) with the preset's settings
    of its names; in pre-training the agent's too (its encoder loss and exploration remedies),
    fine-tuning the agent's ``finetune_encoder_loss`` and the reference's actor;
    ``target_critic``: the critic the target starts from."""
    from iscm_torchrl.objectives import CuriosityDDPG

    agent = signature_kwargs(CuriosityDDPG, cfg.agent) if pretrain else {
        "encoder_loss": cfg.agent.finetune_encoder_loss}
    kwargs = {**signature_kwargs(CuriosityDDPG, cfg.preset), **agent,
              "precision": resolve_precision(cfg.preset.precision, device)}
    return CuriosityDDPG(modules, curiosity, stage="pretrain" if pretrain else "finetune",
                         target_critic=target_critic, seed=seed, **kwargs)


def load_pretrained(modules, state: dict, init: str) -> None:
    """Fine-tuning's start from a pre-training checkpoint's ``modules`` ``state``, as the reference's
    ``init_from``: copy the encoder, the actor and the critic's trunk (the Q heads keep their fresh
    init); ``pr`` then re-initialises the actor and the critic, in that order (``snapshot_rerandom:
    [actor, critic]``; the orthogonal init leaves the LayerNorms as copied), so that the critic also
    differs from the fresh target critic, as there."""
    from iscm_torchrl.networks import orthogonal_init

    modules.encoder.load_state_dict(state["encoder"])
    modules.actor.load_state_dict(state["actor"])
    trunk = {k.removeprefix("module.trunk."): v for k, v in state["critic"].items() if k.startswith("module.trunk.")}
    modules.critic.module.trunk.load_state_dict(trunk)
    if init == "pr":
        modules.actor.apply(orthogonal_init)
        modules.critic.apply(orthogonal_init)


def build_policy(modules, stddev_schedule: str = "0.2"):
    """Encoder, actor and exploration noise (unclipped; its std ``stddev_schedule``'s, the
    reference's constant 0.2 by default) for acting."""
    from tensordict.nn import TensorDictModule, TensorDictSequential

    from iscm_torchrl.networks import ExplorationNoise

    encode = modules.encoder
    noise = TensorDictModule(ExplorationNoise(stddev_schedule), in_keys=["action"], out_keys=["action"])
    return TensorDictSequential(encode, modules.actor, noise)


def load_acting_policy(snapshot: Path, preset: DictConfig, env):
    """The acting policy (encoder, actor, exploration noise: off under a deterministic exploration
    type) of a checkpoint, with networks of ``preset`` sized for ``env``'s pixels and actions."""
    from iscm_torchrl.networks import make_agent_modules

    modules = make_agent_modules(env.action_spec.shape[-1], preset.encoder,
                                 in_channels=env.observation_spec["pixels"].shape[-3], hidden=preset.hidden)
    state = checkpoint.load(snapshot)["modules"]
    modules.encoder.load_state_dict(state["encoder"])
    modules.actor.load_state_dict(state["actor"])
    return build_policy(modules)


def build_replay_buffer(cfg: DictConfig, ndim: int, storage_dir: Path, device: torch.device | str = "cpu"):
    """The n-step replay buffer, memory-mapped under ``storage_dir`` (written once per transition).

    A stored transition is ``n_step`` steps (fewer where the episode ends first): the discounted
    reward sum, the observation after its last step and that step's ``done``, ``terminated`` and
    ``truncated``, so that a window which reaches a terminal state does not bootstrap from it.
    """
    from torchrl.data import LazyMemmapStorage, TensorDictReplayBuffer
    from torchrl.envs import MultiStepTransform

    p = cfg.preset
    storage = LazyMemmapStorage(p.buffer_size, scratch_dir=storage_dir, ndim=ndim, device=device)
    # done_keys=[]: the transform gathers the end flags from the window's last step with the
    # observation; by default it keeps the first step's, and the target would bootstrap from the
    # terminal observation whenever the terminal step is not the window's first.
    return TensorDictReplayBuffer(storage=storage,
                                  batch_size=p.batch_size,
                                  transform=MultiStepTransform(n_steps=p.n_step, gamma=p.gamma, done_keys=[]))


def build_loggers(cfg: DictConfig, run_dir: Path, stage: str) -> list:
    """TorchRL's CSV logger under ``run_dir/logs/<stage>`` (and TensorBoard, W&B where enabled)."""
    from torchrl.record.loggers import CSVLogger

    loggers = [CSVLogger(exp_name=stage, log_dir=str(run_dir / "logs"))]
    if cfg.logger.tensorboard:
        from torchrl.record.loggers import TensorboardLogger

        loggers.append(TensorboardLogger(exp_name=stage, log_dir=str(run_dir / "tensorboard")))
    if cfg.logger.wandb:
        import os

        from torchrl.record.loggers import WandbLogger

        loggers.append(WandbLogger(exp_name=f"{run_dir.name}-{stage}", save_dir=str(run_dir),
                                   offline=os.environ.get("WANDB_MODE", "offline") == "offline"))
    return loggers


def resolve_precision(precision: str, device: torch.device | str) -> str:
    """``bf16`` where the device computes in bfloat16 natively (CUDA; a CPU with AVX-512 BF16 or
    AMX), else ``fp32``."""
    if precision != "bf16":
        return precision
    if torch.device(device).type == "cuda":
        return "bf16" if torch.cuda.is_bf16_supported() else "fp32"
    try:
        flags = Path("/proc/cpuinfo").read_text()
    except OSError:
        return "fp32"
    return "bf16" if ("avx512_bf16" in flags or "amx_bf16" in flags) else "fp32"
