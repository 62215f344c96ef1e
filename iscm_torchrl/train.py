"""The trainer: ``python -m iscm_torchrl.train task=push_out_three agent=iscm preset=cpu``.

``stage=all`` (default) pre-trains on ``task`` with sound and the intrinsic reward only (the
extrinsic reward is logged, never used), then fine-tunes on ``finetune_task`` with sound off and
the encoder frozen, once for each of ``preset.finetune_inits`` (the cpu preset, the main job: ``pr``;
the others: both): ``init=full`` (encoder, actor and the critic's trunk from pre-training; the Q heads
and the target critic fresh, as the reference's ``init_from``) and ``init=pr`` (the encoder only;
actor and critic fresh). ``agent=icm_random``, a control, acts uniformly at random in pre-training
and fine-tunes with ``init=pr`` alone. ``agent=ddpg`` fine-tunes from scratch with its random
encoder frozen (the reference), ``agent=ddpg_enc`` with the encoder trained by the critic (URLB).
Acting and updating interleave: every ``frames_per_batch`` frames, ``frames_per_batch /
update_every`` updates (the presets: 2 frames, one update, as the reference). ``stage=pretrain``,
``stage=finetune`` (with ``init``) and ``stage=eval`` run one part; ``resume=true`` continues the
run in ``run_dir`` from its checkpoints.

Run directory ``run_dir`` (default ``runs/<task>/<agent>/seed<seed>``): ``config.yaml`` (resolved),
``logs/<stage>/scalars/<metric>.csv`` (TorchRL's CSV logger: one file a metric, lines
``frames,value``), ``checkpoints/<stage>.pt`` (periodic, atomic) and ``<stage>_final.pt``,
``summary.json``, and ``provenance.json`` (time, commit and machine of every start). Stages:
``pretrain``, ``finetune_full``, ``finetune_pr``, ``finetune_scratch``. With ``export_dir``, each
finished stage's small files (and pre-training's networks, ``pretrained.pt``) are copied there at
once, and ``resume=true`` rebuilds a ``run_dir`` this machine lacks from them
(:func:`export_small_files`, :func:`restore_exported`).

Metrics (CSV names): ``train/episode_reward`` (extrinsic, every finished episode, also in
pre-training), ``train/success``, ``train/<loss or metric>`` (means over the updates of ``log_every`` frames;
with the diagnostics ``q_value``, ``action_saturation``, ``intrinsic_reward_sound`` and
``intrinsic_reward_silent``),
``eval/return`` and ``eval/success`` (deterministic policy, ``eval_episodes`` episodes every
``eval_every`` frames), ``train/fps``, and per finished episode ``explore/impacts``,
``explore/cube_displacement`` and (with sound) ``explore/sound_fraction`` (see
:mod:`iscm_torchrl.exploration`).
"""

from __future__ import annotations

import copy
import json
import os
import shutil
import sys
import time
from pathlib import Path
from typing import Any

import torch
from omegaconf import DictConfig, OmegaConf

from iscm_torchrl import checkpoint
from iscm_torchrl.allocator import keep_freed_memory
from iscm_torchrl.config_check import (CONFIG_DIR, ConfigError, check_config, check_writable_dir, exit_on_config_error,
                                       run_checked)
from iscm_torchrl.configs.schema import StageName, TaskConfig

STAGE_NAMES = tuple(s.value for s in StageName)  # in this order: a stage's seed offset is its index
# What the replay buffer keeps of each transition: what the update reads, and the episode signals.
REPLAY_KEYS = ("pixels", "action", "spectrogram", ("next", "pixels"), ("next", "reward"),
               ("next", "done"), ("next", "terminated"), ("next", "truncated"))


# -- builders -------------------------------------------------------------------------------------
def build_env(cfg: DictConfig, task: DictConfig, sound: bool, seed: int):
    """The TorchRL env of a stage, with episode returns summed (``episode_reward``)."""
    from torchrl.envs import RewardSum

    from iscm_torchrl.envs import make_env

    env = make_env(task.env_id, sound=sound, seed=seed, control_mode=task.control_mode,
                   cube_masses=str(task.cube_masses), num_envs=int(cfg.env.num_envs), device=cfg.env.device)
    env.append_transform(RewardSum())
    return env


def build_curiosity(cfg: DictConfig, feature_dim: int, action_dim: int):
    from iscm_torchrl.objectives import ICMLoss, ISCMLoss

    a, hidden = cfg.agent, cfg.preset.hidden
    common = dict(hidden=hidden, objective=a.objective, icm_scale=a.icm_scale, loss_scale=a.loss_scale, beta=a.beta,
                  eps=a.eps)
    if a.curiosity == "icm":
        return ICMLoss(feature_dim, action_dim, **common)
    if a.curiosity == "iscm":
        return ISCMLoss(feature_dim, action_dim, mode=a.mode, crossmodal_scale=a.crossmodal_scale, omega=a.omega,
                        alpha=a.alpha, lam=a.lam, batch_mean_crossmodal=a.batch_mean_crossmodal, **common)
    return None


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


def build_policy(modules):
    """Encoder, actor and exploration noise (std 0.2, unclipped) for acting."""
    from tensordict.nn import TensorDictModule, TensorDictSequential

    from iscm_torchrl.networks import ExplorationNoise

    encode = modules.encoder
    noise = TensorDictModule(ExplorationNoise(), in_keys=["action"], out_keys=["action"])
    return TensorDictSequential(encode, modules.actor, noise)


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


def truncate_csv_logs(run_dir: Path, stage: str, frames: int) -> None:
    """Drop log lines after ``frames`` (logged after the checkpoint a run resumes from)."""
    for f in (run_dir / "logs" / stage / "scalars").rglob("*.csv"):
        lines = [ln for ln in f.read_text().splitlines() if ln and int(float(ln.split(",")[0])) <= frames]
        f.write_text("".join(ln + "\n" for ln in lines))


# -- one stage --------------------------------------------------------------------------------------
def evaluate(env, policy, episodes: int) -> tuple[float, float]:
    """Mean return and success rate of the deterministic policy over ``episodes`` episodes."""
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    returns, successes = [], []
    with set_exploration_type(ExplorationType.DETERMINISTIC), torch.no_grad():
        for _ in range(episodes):
            td = env.rollout(env.max_episode_steps, policy)
            returns.append(td["next", "reward"].sum().item())
            successes.append(float(td["next", "success"].any().item()))
    return sum(returns) / episodes, sum(successes) / episodes


def run_stage(cfg: DictConfig, run_dir: Path, stage: str, snapshot: Path | None) -> dict[str, Any]:
    """Pre-train or fine-tune one model; returns its summary. Resumes from its checkpoint."""
    from tensordict.nn import TensorDictModule, TensorDictSequential
    from torchrl.collectors import Collector, MultiSyncCollector
    from torchrl.envs.utils import RandomPolicy
    from tqdm import tqdm

    from iscm_torchrl.exploration import EpisodeStats
    from iscm_torchrl.resume import ActionReplay, Replay, can_replay, replay_eval_resets
    from iscm_torchrl.networks import make_agent_modules
    from iscm_torchrl.objectives import CuriosityDDPG

    p = cfg.preset
    ckpt_dir = run_dir / "checkpoints"
    final_path, ckpt_path = ckpt_dir / f"{stage}_final.pt", ckpt_dir / f"{stage}.pt"
    if final_path.exists():  # done in an earlier run
        return checkpoint.load(final_path)["summary"]
    pretrain = stage == "pretrain"
    task = cfg.task if pretrain else task_config(cfg.finetune_task)
    total = int(p.pretrain_frames if pretrain else p.finetune_frames)
    seed = int(cfg.seed) + STAGE_NAMES.index(stage) * 1000

    checkpoint.seed_all(seed)
    env = build_env(cfg, task, sound=pretrain, seed=seed)
    action_dim = env.action_spec.shape[-1]
    modules = make_agent_modules(action_dim, p.encoder, in_channels=env.observation_spec["pixels"].shape[-3],
                                 hidden=p.hidden)
    target_critic = copy.deepcopy(modules.critic)  # the reference's target: the fresh critic, before any copy
    if snapshot is not None:  # fine-tuning from pre-training
        load_pretrained(modules, checkpoint.load(snapshot)["modules"], "full" if stage == "finetune_full" else "pr")
    curiosity = build_curiosity(cfg, modules.feature_dim, action_dim) if pretrain else None
    device = env.device
    for m in (modules.encoder, modules.actor, modules.critic, target_critic, curiosity):
        if m is not None:
            m.to(device)
    encoder_loss = cfg.agent.encoder_loss if pretrain else cfg.agent.finetune_encoder_loss
    updater = CuriosityDDPG(modules, curiosity, stage="pretrain" if pretrain else "finetune",
                            encoder_loss=encoder_loss, gamma=p.gamma, tau=p.tau, lr=p.lr,
                            smoothing_std=p.smoothing_std, target_critic=target_critic,
                            precision=resolve_precision(p.precision, device), radam=p.radam,
                            update_steps=p.update_steps, critic_regression=p.critic_regression,
                            compile_frozen_encoder=p.compile_frozen_encoder, seed=seed)
    policy = build_policy(modules)
    if not (cfg.resume and ckpt_path.exists()):  # a fresh start: no transitions of an earlier start
        shutil.rmtree(checkpoint.replay_dir(ckpt_path), ignore_errors=True)
    rb = build_replay_buffer(cfg, ndim=len(env.batch_size) + 1,
                             storage_dir=checkpoint.replay_dir(ckpt_path) / "storage", device=device)
    counters = {"frames": 0, "updates": 0, "evals": []}
    metrics: list = []  # the updates since the last log line
    state = None
    if cfg.resume and ckpt_path.exists():
        state = checkpoint.load(ckpt_path, rb)
        updater.load_state_dict(state["updater"])
        updater.load_optimizer_state_dict(state["optimizer"])
        counters, metrics = state["counters"], state.get("metrics", [])
        updater.generator.set_state(state["augment_rng"])
        truncate_csv_logs(run_dir, stage, counters["frames"])
    elif cfg.resume:  # killed before its first checkpoint: it starts over, so do its logs
        truncate_csv_logs(run_dir, stage, 0)
    # A resumed stage replays its recorded frames to rebuild the live env (iscm_torchrl.resume);
    # the random states are the checkpoint's once it has caught up (before that, where it can't).
    replay = Replay(rb) if state is not None else None
    if replay is not None and not can_replay(counters["frames"], replay, cfg.collector.workers, cfg.env.num_envs):
        replay = None
        checkpoint.set_rng_state(state["rng"])
    loggers = build_loggers(cfg, run_dir, stage)

    def log(name: str, value: float) -> None:
        for logger in loggers:
            logger.log_scalar(name, float(value), step=counters["frames"])

    def save(path: Path, summary: dict | None = None) -> None:
        modules_state = {"encoder": modules.encoder.state_dict(), "actor": modules.actor.state_dict(),
                         "critic": modules.critic.state_dict()}
        checkpoint.save_atomic(path, {
            "frames": counters["frames"], "counters": counters, "updater": updater.state_dict(),
            "optimizer": updater.optimizer_state_dict(), "modules": modules_state, "rng": checkpoint.rng_state(),
            "augment_rng": updater.generator.get_state(), "metrics": metrics,
            "config": OmegaConf.to_container(cfg, resolve=True, enum_to_str=True), "summary": summary,
        }, rb if summary is None else None)

    remaining = total - counters["frames"]
    eval_env = build_env(cfg, task, sound=False, seed=seed + 500)
    if remaining > 0:
        init_random, action_replay = int(p.init_random_frames), None
        # the control agent=icm_random: uniform random actions every frame (the collector's own random
        # policy draws the seed frames the same way), the updates as usual
        random_acting = pretrain and cfg.agent.acting == "random"
        acting = RandomPolicy(env.action_spec) if random_acting else policy
        if replay is not None:  # the collector runs the stage from its first frame again
            replay_eval_resets(eval_env, len(counters["evals"]), int(p.eval_episodes))
            action_replay = ActionReplay()
            acting = TensorDictSequential(acting, TensorDictModule(action_replay, in_keys=["action"],
                                                                   out_keys=["action"]))
            kwargs = dict(total_frames=total, init_random_frames=init_random)
        else:  # a fresh start, or a resume that can't replay: new episodes, the seed moved on
            kwargs = dict(total_frames=remaining, init_random_frames=max(0, init_random - counters["frames"]))
        kwargs.update(frames_per_batch=int(p.frames_per_batch), auto_register_policy_transforms=False)
        start = 0 if replay is not None else counters["frames"]
        env.set_seed(seed + start)
        if cfg.collector.workers > 0:
            env.close()
            make = _EnvFactory(cfg, task, pretrain, seed + start)
            collector = MultiSyncCollector([make] * int(cfg.collector.workers), acting, **kwargs)
            collector.set_seed(seed + start)  # a different seed for each worker
        else:
            collector = Collector(env, acting, **kwargs)
        if action_replay is not None:  # the policy's frames: those after the random ones
            action_replay.start(replay.actions()[init_random:])
        bar = tqdm(total=total, initial=counters["frames"], desc=stage, disable=not cfg.progress, unit="frames")
        t0, f0 = time.perf_counter(), counters["frames"]
        timing = counters.setdefault("seconds", {"collect": 0.0, "update": 0.0, "eval": 0.0, "checkpoint": 0.0})
        episode_stats = EpisodeStats()

        def crossed(every: int) -> bool:
            """Whether this batch's frames crossed a multiple of ``every``."""
            return counters["frames"] // every > (counters["frames"] - data.numel()) // every

        try:
            tick = time.perf_counter()
            for data in collector:
                if replay is not None and replay.pending:
                    replay.check(data)
                    episode_stats.update(data)  # the open episode's statistics (the finished ones are logged)
                    if not replay.pending:  # caught up with the checkpoint
                        checkpoint.set_rng_state(state["rng"])
                        timing["replay"] = timing.get("replay", 0.0) + time.perf_counter() - tick
                        t0 = tick = time.perf_counter()
                    continue
                timing["collect"] += time.perf_counter() - tick
                if data.ndim > 2:  # MultiSyncCollector: [workers, envs, time] -> [workers * envs, time]
                    data = data.flatten(0, -2)
                rb.extend(data.select(*REPLAY_KEYS, strict=False))
                counters["frames"] += data.numel()
                done = data["next", "done"].squeeze(-1)
                for ret, ok in zip(data["next", "episode_reward"][done].flatten().tolist(),
                                   data["next", "success"][done].flatten().tolist()):
                    log("train/episode_reward", ret)
                    log("train/success", float(ok))
                for name, values in episode_stats.update(data).items():
                    for value in values:
                        log(f"explore/{name}", value)
                tick = time.perf_counter()
                if counters["frames"] >= p.init_random_frames and len(rb) >= p.batch_size:
                    for _ in range(max(1, data.numel() // int(p.update_every))):
                        metrics.append(updater(rb.sample()))
                        counters["updates"] += 1
                        _record_q(counters, metrics[-1]["q_value"].item())
                    if cfg.collector.workers > 0 and not random_acting:  # the workers' policy copies
                        collector.update_policy_weights_()
                timing["update"] += time.perf_counter() - tick
                frames = counters["frames"]
                if metrics and (crossed(p.log_every) or frames >= total):
                    for key in metrics[0].keys():
                        log(f"train/{key}", torch.stack([m[key] for m in metrics]).nanmean())
                    metrics.clear()
                if crossed(p.eval_every) or frames >= total:
                    tick = time.perf_counter()
                    ret, success = evaluate(eval_env, policy, int(p.eval_episodes))
                    timing["eval"] += time.perf_counter() - tick
                    counters["evals"].append((frames, ret, success))
                    log("eval/return", ret)
                    log("eval/success", success)
                fps = (frames - f0) / (time.perf_counter() - t0)
                if crossed(p.log_every):
                    log("train/fps", fps)
                bar.update(data.numel())
                bar.set_postfix(fps=f"{fps:.0f}", eval=f"{counters['evals'][-1][1]:.2f}" if counters["evals"] else "-")
                if crossed(p.checkpoint_every) and frames < total:
                    tick = time.perf_counter()
                    save(ckpt_path)
                    timing["checkpoint"] += time.perf_counter() - tick
                tick = time.perf_counter()
        finally:
            bar.close()
            collector.shutdown()
    evals = counters["evals"] or [(counters["frames"], *evaluate(eval_env, policy, int(p.eval_episodes)))]
    summary = {"frames": counters["frames"], "updates": counters["updates"],
               "seconds": {k: round(v, 1) for k, v in counters.get("seconds", {}).items()},
               "final_return": evals[-1][1], "final_success": evals[-1][2], "q_value": counters.get("q", {}),
               "best_return": max(e[1] for e in evals), "best_success": max(e[2] for e in evals)}
    save(final_path, summary)
    ckpt_path.unlink(missing_ok=True)  # the periodic checkpoint and its buffer are superseded
    shutil.rmtree(checkpoint.replay_dir(ckpt_path), ignore_errors=True)
    env.close()
    eval_env.close()
    return summary


def _record_q(counters: dict, q: float) -> None:
    """Keep the critic's mean Q on the first update's batch (``start``) and on the first batch
    1,000 frames later (``after_1000``): the Q scale a fine-tuning starts from, and where it goes."""
    seen = counters.setdefault("q", {})
    if "start" not in seen:
        seen["start"], seen["start_frames"] = q, counters["frames"]
    elif "after_1000" not in seen and counters["frames"] >= seen["start_frames"] + 1000:
        seen["after_1000"] = q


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


class _EnvFactory:
    """A picklable env constructor for MultiSyncCollector workers."""

    def __init__(self, cfg: DictConfig, task: DictConfig, sound: bool, seed: int):
        self.cfg, self.task, self.sound, self.seed = cfg, task, sound, seed

    def __call__(self):
        return build_env(self.cfg, self.task, self.sound, self.seed)


# -- entry point -----------------------------------------------------------------------------------
def stages_for(cfg: DictConfig) -> list[str]:
    """The stages a config trains, in order (``stage=eval`` trains none)."""
    if cfg.stage == "eval":
        return []
    if cfg.agent.curiosity == "none":
        return [] if cfg.stage == "pretrain" else ["finetune_scratch"]
    if cfg.stage == "all":  # the fine-tunings in the trainer's order, whatever the preset lists' order
        # a policy that never acted (acting=random) is not fine-tuned as a whole: its encoder is the result
        inits = ("pr",) if cfg.agent.acting == "random" else ("full", "pr")
        return ["pretrain"] + [f"finetune_{init}" for init in inits if init in cfg.preset.finetune_inits]
    if cfg.stage == "pretrain":
        return ["pretrain"]
    return [f"finetune_{cfg.init}"]


def snapshot_stage(cfg: DictConfig) -> str:
    """The stage whose final checkpoint is a run's own snapshot: pre-training (DDPG: its fine-tuning)."""
    return "pretrain" if cfg.agent.curiosity != "none" else "finetune_scratch"


def default_snapshot(cfg: DictConfig, run_dir: Path) -> Path:
    """``snapshot``, else the run's own: the final checkpoint of :func:`snapshot_stage`."""
    if cfg.snapshot:
        return Path(cfg.snapshot)
    return run_dir / "checkpoints" / f"{snapshot_stage(cfg)}_final.pt"


def check_snapshot(cfg: DictConfig, snapshot: Path, finished: bool = False) -> None:
    """Raise ConfigError unless ``snapshot`` is a final checkpoint of this trainer with ``cfg``'s networks
    (``finished``: the run lists the stage that writes it as done)."""
    if not snapshot.is_file():
        what = "a pre-training snapshot" if cfg.agent.curiosity != "none" else "a trained checkpoint"
        hint = "; run the stage that makes it first"
        if finished:  # the stage ran, so its networks were lost, or never came with a rebuilt run
            why = (" (a run rebuilt from export_dir has pre-training's networks only; fine-tuned ones are not "
                   "exported)" if snapshot_stage(cfg) != "pretrain" else "")
            hint = f", though the run lists its stage as finished{why}: train it again in a new run_dir"
        raise ConfigError(f"stage={cfg.stage} needs {what}: {snapshot} does not exist{hint} or pass snapshot=<file>")
    try:
        state = checkpoint.load(snapshot)
        made = state["config"]["preset"]
        state["modules"]["encoder"]
    except Exception as e:
        raise ConfigError(f"snapshot {snapshot} is not a checkpoint of this trainer ({type(e).__name__}); pass a "
                          "<stage>_final.pt from a run's checkpoints/") from None
    for key in ("encoder", "hidden"):
        if made.get(key) != cfg.preset[key]:
            raise ConfigError(f"snapshot {snapshot} was made with preset={made.get('name')} (preset.{key}="
                              f"{made.get(key)}); this run has preset={cfg.preset.name} (preset.{key}="
                              f"{cfg.preset[key]}): use the snapshot's preset")


def check_resume(cfg: DictConfig, run_dir: Path, option: str = "run_dir") -> None:
    """Raise ConfigError where ``resume=true`` would continue a run made with another agent or preset
    (``run_dir``: the run's directory, or with ``option="export_dir"`` the export it is restored from)."""
    saved = run_dir / "config.yaml"
    if not (cfg.resume and saved.exists()):
        return
    old = OmegaConf.load(saved)
    for key in ("agent", "preset"):
        if old[key].name != cfg[key].name:
            raise ConfigError(f"{option} {run_dir} holds a run with {key}={old[key].name}; resume it with "
                              f"{key}={old[key].name} or pick another {option}")
        # a run goes on as it started: its frames, sizes and update (keys its config predates: the defaults)
        now = OmegaConf.to_container(cfg[key], resolve=True, enum_to_str=True)
        for name, was in OmegaConf.to_container(old[key], resolve=True).items():
            if name in now and now[name] != was:
                raise ConfigError(f"{option} {run_dir} holds a run with {key}.{name}={was}; resume it with that "
                                  f"value (got {now[name]}) or pick another {option}")


def run(cfg: DictConfig) -> dict[str, Any]:
    """Run the stages of ``cfg``; returns the summary (also written to ``summary.json``). Every
    check that can fail runs before anything is written."""
    check_config(cfg)
    run_dir = Path(cfg.run_dir)
    check_writable_dir(run_dir, "run_dir")
    export = Path(cfg.export_dir) if cfg.export_dir else None
    if export is not None:
        check_writable_dir(export, "export_dir")
        check_apart(run_dir, export)
    has_run, exported = (run_dir / "config.yaml").exists(), export is not None and (export / "summary.json").exists()
    for option, path, there in (("run_dir", run_dir, has_run), ("export_dir", export, exported)):
        if there and not cfg.resume:
            raise ConfigError(f"{option} {path} holds a run already; continue it with resume=true or pick another "
                              f"{option}")
    # resume=true where this machine lost the run but its export holds finished stages: go on from those
    restore = export if cfg.resume and exported and not has_run else None
    source = restore or run_dir  # where the run's finished stages are listed
    check_resume(cfg, source, "export_dir" if restore else "run_dir")
    listed = cfg.resume and (source / "summary.json").exists()
    done = json.loads((source / "summary.json").read_text()) if listed else {}
    todo = [st for st in stages_for(cfg) if st not in done]
    snapshot = default_snapshot(cfg, run_dir)
    fine_tunes = any(st in ("finetune_full", "finetune_pr") for st in todo)
    if cfg.stage == "eval" or (fine_tunes and "pretrain" not in todo):  # the networks they start from exist
        restored = restore is not None and not cfg.snapshot and cfg.agent.curiosity != "none"
        check_snapshot(cfg, restore / PRETRAINED if restored else snapshot,
                       not cfg.snapshot and snapshot_stage(cfg) in done)
    if listed and not todo and cfg.stage != "eval":  # finished: nothing to run (a study's sweep passes over it)
        if export is not None and restore is None and not _same_summary(export, done):
            export_small_files(run_dir, export)  # an export that missed the last stage (killed in between)
        return done
    _check_rendering()
    if restore is not None:
        restore_exported(restore, run_dir)
    if cfg.threads is not None:
        torch.set_num_threads(int(cfg.threads))
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "config.yaml").write_text(OmegaConf.to_yaml(cfg, resolve=True))
    _record_provenance(run_dir / "provenance.json")
    summary = dict(done)
    if cfg.stage == "eval":
        summary["eval"] = _eval_snapshot(cfg, snapshot)
        _stage_done(run_dir, summary, export)
    for stage in todo:
        uses_snapshot = stage in ("finetune_full", "finetune_pr")
        summary[stage] = run_stage(cfg, run_dir, stage, snapshot if uses_snapshot else None)
        _stage_done(run_dir, summary, export)  # at once: a lost machine loses only the stage in progress
    return summary


def check_apart(run_dir: Path, export: Path) -> None:
    """Raise ConfigError where ``export_dir`` and ``run_dir`` are one directory or one holds the
    other (an export replaces its whole directory)."""
    r, e = run_dir.resolve(), export.resolve()
    if r == e or r in e.parents or e in r.parents:
        raise ConfigError(f"export_dir {export} and run_dir {run_dir} overlap; allowed: two directories apart, "
                          "neither inside the other")


def _same_summary(export: Path, summary: dict) -> bool:
    path = export / "summary.json"
    return path.exists() and json.loads(path.read_text()) == summary


def _stage_done(run_dir: Path, summary: dict, export: Path | None) -> None:
    """Write ``summary.json`` (the stages finished so far) and, with ``export``, export the run."""
    _write_atomic(run_dir / "summary.json", json.dumps(summary, indent=2))
    if export is not None:
        export_small_files(run_dir, export)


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


def _record_provenance(path: Path) -> None:
    """Append this start (time, commit, machine, command line) to the run's ``provenance.json``:
    a resumed run lists every start, so a result names all the code that made it."""
    from iscm_torchrl import provenance

    starts = json.loads(path.read_text()) if path.exists() else []
    starts.append({"started": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "commit": provenance.commit(),
                   "machine": provenance.machine(), "argv": sys.argv[1:]})
    _write_atomic(path, json.dumps(starts, indent=2))


def _write_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def _eval_snapshot(cfg: DictConfig, snapshot: Path) -> dict[str, float]:
    env = build_env(cfg, task_config(cfg.finetune_task), sound=False, seed=int(cfg.seed) + 9000)
    policy = load_acting_policy(snapshot, cfg.preset, env)
    ret, success = evaluate(env, policy, int(cfg.preset.eval_episodes))
    env.close()
    return {"snapshot": str(snapshot), "return": ret, "success": success}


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


def task_config(name: str) -> DictConfig:
    """The task group's config ``configs/task/<name>.yaml`` (``env_id``, ``control_mode``...), typed."""
    return OmegaConf.merge(OmegaConf.structured(TaskConfig), OmegaConf.load(CONFIG_DIR / "task" / f"{name}.yaml"))


def _check_rendering() -> None:
    """Fail early, in one line, where SAPIEN finds no Vulkan device to render with."""
    try:
        import sapien

        sapien.render.RenderSystem()
    except Exception as e:  # SAPIEN raises RuntimeError("failed to find a rendering device")
        raise ConfigError(f"no Vulkan device for rendering ({e}); run scripts/setup.sh, which installs "
                          "Mesa's llvmpipe >= 24.3, or use a machine with a GPU driver") from None


def main() -> None:
    import hydra

    @hydra.main(config_path="configs", config_name="config", version_base="1.3")
    @exit_on_config_error
    def _main(cfg: DictConfig) -> None:
        keep_freed_memory()  # each update's large tensors reuse the same pages (iscm_torchrl/allocator.py)
        print(json.dumps(run(cfg), indent=2))

    try:
        run_checked(_main, "config")
    except KeyboardInterrupt:  # the checkpoints are atomic: the run goes on from its last one
        print("interrupted: continue the run with the same command and resume=true", file=sys.stderr)
        raise SystemExit(130) from None


if __name__ == "__main__":
    main()
