"""One stage (pre-training or one fine-tuning), top to bottom: build, load, collect and update,
evaluate, finish.

:func:`run_stage` reads as the loop it runs: :func:`build_stage` makes the env, the networks, the
update and the replay buffer; :func:`load_checkpoint` continues from the stage's checkpoint; then
every ``frames_per_batch`` frames the collector's batch is stored and logged (:func:`store`), the
update runs ``frames_per_batch / update_every`` times (:func:`update`), and the logs, evaluations
and checkpoints that fall due are written (:func:`log_evaluate_checkpoint`); :func:`finish` writes
the final checkpoint and returns the summary.
"""

from __future__ import annotations

import copy
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from omegaconf import DictConfig, OmegaConf

from iscm_torchrl.configs.schema import StageName
from iscm_torchrl.trainer import checkpoint
from iscm_torchrl.trainer.build import (
    EnvFactory,
    build_curiosity,
    build_env,
    build_loggers,
    build_policy,
    build_replay_buffer,
    build_updater,
    load_pretrained,
    task_config,
)

STAGE_NAMES = tuple(s.value for s in StageName)  # in this order: a stage's seed offset is its index
# What the replay buffer keeps of each transition: what the update reads, and the episode signals.
REPLAY_KEYS = ("pixels", "action", "spectrogram", ("next", "pixels"), ("next", "reward"),
               ("next", "done"), ("next", "terminated"), ("next", "truncated"))


def checkpoint_paths(run_dir: Path, stage: str) -> tuple[Path, Path]:
    """A stage's periodic checkpoint and its final one: ``checkpoints/<stage>.pt``, ``<stage>_final.pt``."""
    ckpt = run_dir / "checkpoints" / f"{stage}.pt"
    return ckpt, ckpt.with_name(f"{stage}_final.pt")


@dataclass
class Stage:
    """A stage's live parts and counters (``frames``, ``updates``, ``evals``: (frames, return,
    success) tuples, ``seconds`` by phase, ``q``), and the update metrics since the last log line."""

    cfg: DictConfig
    run_dir: Path
    name: str
    task: DictConfig
    total: int  # the stage's frames
    seed: int
    env: Any
    modules: Any
    updater: Any
    policy: Any
    rb: Any
    counters: dict = field(default_factory=lambda: {"frames": 0, "updates": 0, "evals": []})
    metrics: list = field(default_factory=list)
    loggers: list = field(default_factory=list)
    eval_env: Any = None
    replay: Any = None  # iscm_torchrl.trainer.resume.Replay while a resumed stage catches up
    resumed: dict | None = None  # the checkpoint it resumed from

    @property
    def pretrain(self) -> bool:
        return self.name == "pretrain"

    @property
    def noise(self):
        """The acting policy's :class:`~iscm_torchrl.networks.ExplorationNoise` (stepped by frames)."""
        return self.policy.module[-1].module

    @property
    def ckpt_path(self) -> Path:
        return checkpoint_paths(self.run_dir, self.name)[0]

    @property
    def final_path(self) -> Path:
        return checkpoint_paths(self.run_dir, self.name)[1]

    def log(self, name: str, value: float) -> None:
        for logger in self.loggers:
            logger.log_scalar(name, float(value), step=self.counters["frames"])

    def save(self, path: Path, summary: dict | None = None) -> None:
        """Checkpoint ``path``: networks, update, counters, random states (with the replay buffer's
        metadata, except for the final checkpoint, which has the ``summary``)."""
        modules_state = {"encoder": self.modules.encoder.state_dict(), "actor": self.modules.actor.state_dict(),
                         "critic": self.modules.critic.state_dict()}
        checkpoint.save_atomic(path, {
            "frames": self.counters["frames"], "counters": self.counters, "updater": self.updater.state_dict(),
            "optimizer": self.updater.optimizer_state_dict(), "modules": modules_state,
            "rng": checkpoint.rng_state(), "augment_rng": self.updater.generator.get_state(), "metrics": self.metrics,
            "config": OmegaConf.to_container(self.cfg, resolve=True, enum_to_str=True), "summary": summary,
        }, self.rb if summary is None else None)


def run_stage(cfg: DictConfig, run_dir: Path, stage: str, snapshot: Path | None) -> dict[str, Any]:
    """Pre-train or fine-tune one model; returns its summary. Resumes from its checkpoint."""
    _, final_path = checkpoint_paths(run_dir, stage)
    if final_path.exists():  # done in an earlier run
        return checkpoint.load(final_path)["summary"]
    st = build_stage(cfg, run_dir, stage, snapshot)
    load_checkpoint(st)
    st.loggers = build_loggers(cfg, run_dir, stage)
    st.eval_env = build_env(cfg, st.task, sound=False, seed=st.seed + 500)
    if st.total > st.counters["frames"]:
        collector = make_collector(st)
        try:
            collect_and_update(st, collector)
        finally:
            collector.shutdown()
    return finish(st)


def build_stage(cfg: DictConfig, run_dir: Path, stage: str, snapshot: Path | None) -> Stage:
    """The stage's env, networks (from ``snapshot`` where it fine-tunes a pre-training), update,
    acting policy and replay buffer, from its seed (``seed`` + 1000 x the stage's index)."""
    from iscm_torchrl.networks import make_agent_modules

    p = cfg.preset
    pretrain = stage == "pretrain"
    task = cfg.task if pretrain else task_config(cfg.finetune_task)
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
    for m in (modules.encoder, modules.actor, modules.critic, target_critic, curiosity):
        if m is not None:
            m.to(env.device)
    updater = build_updater(cfg, modules, curiosity, pretrain=pretrain, target_critic=target_critic,
                            device=env.device, seed=seed)
    ckpt_path, _ = checkpoint_paths(run_dir, stage)
    if not (cfg.resume and ckpt_path.exists()):  # a fresh start: no transitions of an earlier start
        shutil.rmtree(checkpoint.replay_dir(ckpt_path), ignore_errors=True)
    rb = build_replay_buffer(cfg, ndim=len(env.batch_size) + 1,
                             storage_dir=checkpoint.replay_dir(ckpt_path) / "storage", device=env.device)
    # pre-training acts with the agent's noise schedule; fine-tuning with the reference's
    policy = build_policy(modules, **({"stddev_schedule": cfg.agent.stddev_schedule} if pretrain else {}))
    return Stage(cfg=cfg, run_dir=run_dir, name=stage, task=task, seed=seed, env=env, modules=modules,
                 updater=updater, policy=policy, rb=rb,
                 total=int(p.pretrain_frames if pretrain else p.finetune_frames))


def load_checkpoint(st: Stage) -> None:
    """With ``resume=true``, continue from the stage's checkpoint: update, optimizer, counters and
    replay buffer, the logs cut back to its frames; the collector will replay its recorded frames to
    rebuild the live env (:mod:`iscm_torchrl.trainer.resume`), with the checkpoint's random states
    set once it has caught up (at once where it can't replay)."""
    from iscm_torchrl.trainer.resume import Replay, can_replay

    cfg = st.cfg
    if not cfg.resume:
        return
    if not st.ckpt_path.exists():  # killed before its first checkpoint: it starts over, so do its logs
        truncate_csv_logs(st.run_dir, st.name, 0)
        return
    state = st.resumed = checkpoint.load(st.ckpt_path, st.rb)
    st.updater.load_state_dict(state["updater"])
    st.updater.load_optimizer_state_dict(state["optimizer"])
    st.counters, st.metrics = state["counters"], state.get("metrics", [])
    st.updater.updates = st.counters["updates"]
    st.updater.generator.set_state(state["augment_rng"])
    truncate_csv_logs(st.run_dir, st.name, st.counters["frames"])
    st.replay = Replay(st.rb)
    if not can_replay(st.counters["frames"], st.replay, cfg.collector.workers, cfg.env.num_envs):
        st.replay = None
        checkpoint.set_rng_state(state["rng"])


def truncate_csv_logs(run_dir: Path, stage: str, frames: int) -> None:
    """Drop log lines after ``frames`` (logged after the checkpoint a run resumes from)."""
    for f in (run_dir / "logs" / stage / "scalars").rglob("*.csv"):
        lines = [ln for ln in f.read_text().splitlines() if ln and int(float(ln.split(",")[0])) <= frames]
        f.write_text("".join(ln + "\n" for ln in lines))


def random_acting(st: Stage) -> bool:
    """Whether the stage acts uniformly at random (the control ``agent=icm_random``'s pre-training)."""
    return st.pretrain and st.cfg.agent.acting == "random"


def make_collector(st: Stage):
    """The collector of the stage's remaining frames, acting with the policy (uniform random actions
    for the control; the collector's own random policy draws the seed frames the same way, or, with
    the agent's ``seed_hold`` > 1 in pre-training, :class:`~iscm_torchrl.seed_actions.HeldSeedPolicy`).
    A resumed stage that replays runs from its first frame again, its recorded actions first."""
    from tensordict.nn import TensorDictModule, TensorDictSequential
    from torchrl.collectors import Collector, MultiSyncCollector
    from torchrl.envs.utils import RandomPolicy

    from iscm_torchrl.seed_actions import HeldSeedPolicy
    from iscm_torchrl.trainer.resume import ActionReplay, replay_eval_resets

    cfg, p, frames = st.cfg, st.cfg.preset, st.counters["frames"]
    init_random, action_replay = int(p.init_random_frames), None
    acting = RandomPolicy(st.env.action_spec) if random_acting(st) else st.policy
    held = None
    if st.pretrain and cfg.agent.seed_hold > 1 and not random_acting(st):  # the collector draws no seed frames
        acting = held = HeldSeedPolicy(acting, st.env.action_spec, init_random, cfg.agent.seed_hold)
        init_random = 0
    if st.replay is not None:
        replay_eval_resets(st.eval_env, len(st.counters["evals"]), int(p.eval_episodes))
        action_replay = ActionReplay()
        acting = TensorDictSequential(acting, TensorDictModule(action_replay, in_keys=["action"], out_keys=["action"]))
        kwargs = dict(total_frames=st.total, init_random_frames=init_random)
    else:  # a fresh start, or a resume that can't replay: new episodes, the seed moved on
        kwargs = dict(total_frames=st.total - frames, init_random_frames=max(0, init_random - frames))
    kwargs.update(frames_per_batch=int(p.frames_per_batch), auto_register_policy_transforms=False)
    start = 0 if st.replay is not None else frames
    st.env.set_seed(st.seed + start)
    if cfg.collector.workers > 0:
        st.env.close()
        make = EnvFactory(cfg, st.task, st.pretrain, st.seed + start)
        collector = MultiSyncCollector([make] * int(cfg.collector.workers), acting, **kwargs)
        collector.set_seed(st.seed + start)  # a different seed for each worker
    else:
        collector = Collector(st.env, acting, **kwargs)
    if action_replay is not None:  # the policy's frames: those after the random ones
        action_replay.start(st.replay.actions()[init_random:])
    if held is not None:
        held.restart(start)
    return collector


class Clock:
    """Seconds by phase into ``seconds`` (``lap``: the time since the last lap or ``restart``), and
    the frame rate since ``start``."""

    def __init__(self, seconds: dict, frames: int):
        self.seconds, self.frames0 = seconds, frames
        self.t0 = self.last = time.perf_counter()

    def restart(self) -> None:
        self.last = time.perf_counter()

    def lap(self, phase: str) -> None:
        now = time.perf_counter()
        self.seconds[phase] = self.seconds.get(phase, 0.0) + now - self.last
        self.last = now

    def fps(self, frames: int) -> float:
        return (frames - self.frames0) / (time.perf_counter() - self.t0)


def collect_and_update(st: Stage, collector) -> None:
    """The stage's loop over the collector's batches: a resumed stage's replayed frames are checked
    against the buffer (:func:`catch_up`); every later batch is stored and logged, then updated on,
    then the logs, evaluations and checkpoints that fall due are written."""
    from tqdm import tqdm

    from iscm_torchrl.trainer.episode_stats import EpisodeStats

    seconds = st.counters.setdefault("seconds", {"collect": 0.0, "update": 0.0, "eval": 0.0, "checkpoint": 0.0})
    clock, episode_stats = Clock(seconds, st.counters["frames"]), EpisodeStats()
    bar = tqdm(total=st.total, initial=st.counters["frames"], desc=st.name, disable=not st.cfg.progress,
               unit="frames")
    st.noise.step(st.counters["frames"])
    try:
        for data in collector:
            if st.replay is not None and st.replay.pending:
                catch_up(st, data, episode_stats, clock)
                continue
            clock.lap("collect")
            data = store(st, data, episode_stats)
            st.noise.step(st.counters["frames"])  # the std of the next batch's actions
            clock.restart()
            update(st, data, collector)
            clock.lap("update")
            log_evaluate_checkpoint(st, data.numel(), clock)
            bar.update(data.numel())
            bar.set_postfix(fps=f"{clock.fps(st.counters['frames']):.0f}",
                            eval=f"{st.counters['evals'][-1][1]:.2f}" if st.counters["evals"] else "-")
            clock.restart()
    finally:
        bar.close()


def catch_up(st: Stage, data, episode_stats, clock: Clock) -> None:
    """A replayed batch: check it against the recorded one, and rebuild the open episode's statistics
    (the finished ones are logged); once caught up, the checkpoint's random states."""
    st.replay.check(data)
    episode_stats.update(data)
    if not st.replay.pending:  # caught up with the checkpoint
        checkpoint.set_rng_state(st.resumed["rng"])
        clock.lap("replay")
        clock.t0 = clock.last


def store(st: Stage, data, episode_stats):
    """Add a batch to the replay buffer and count its frames; log its finished episodes' return,
    success and exploration statistics. Returns the batch as [envs, time]."""
    if data.ndim > 2:  # MultiSyncCollector: [workers, envs, time] -> [workers * envs, time]
        data = data.flatten(0, -2)
    st.rb.extend(data.select(*REPLAY_KEYS, strict=False))
    st.counters["frames"] += data.numel()
    done = data["next", "done"].squeeze(-1)
    for ret, ok in zip(data["next", "episode_reward"][done].flatten().tolist(),
                       data["next", "success"][done].flatten().tolist()):
        st.log("train/episode_reward", ret)
        st.log("train/success", float(ok))
    for name, values in episode_stats.update(data).items():
        for value in values:
            st.log(f"explore/{name}", value)
    return data


def update(st: Stage, data, collector) -> None:
    """One update per ``update_every`` frames of the batch (at least one), once the random seed frames
    are in and the buffer holds a batch; the workers' policy copies refreshed after."""
    p = st.cfg.preset
    if st.counters["frames"] < p.init_random_frames or len(st.rb) < p.batch_size:
        return
    for _ in range(max(1, data.numel() // int(p.update_every))):
        st.metrics.append(st.updater(st.rb.sample()))
        st.counters["updates"] += 1
        record_q(st.counters, st.metrics[-1]["q_value"].item())
    if st.cfg.collector.workers > 0 and not random_acting(st):  # the workers' policy copies
        collector.update_policy_weights_()


def crossed(frames: int, batch: int, every: int) -> bool:
    """Whether the last ``batch`` frames, up to ``frames``, crossed a multiple of ``every``."""
    return frames // every > (frames - batch) // every


def log_evaluate_checkpoint(st: Stage, batch: int, clock: Clock) -> None:
    """What falls due after a batch of ``batch`` frames: the update metrics' means every ``log_every``
    frames, an evaluation every ``eval_every``, the frame rate, a checkpoint every ``checkpoint_every``
    (and the metrics and an evaluation at the stage's last frame)."""
    p, frames = st.cfg.preset, st.counters["frames"]
    last = frames >= st.total
    if st.metrics and (crossed(frames, batch, p.log_every) or last):
        for key in st.metrics[0].keys():
            st.log(f"train/{key}", torch.stack([m[key] for m in st.metrics]).nanmean())
        st.metrics.clear()
    if crossed(frames, batch, p.eval_every) or last:
        clock.restart()
        ret, success = evaluate(st.eval_env, st.policy, int(p.eval_episodes))
        clock.lap("eval")
        st.counters["evals"].append((frames, ret, success))
        st.log("eval/return", ret)
        st.log("eval/success", success)
    if crossed(frames, batch, p.log_every):
        st.log("train/fps", clock.fps(frames))
    if crossed(frames, batch, p.checkpoint_every) and not last:
        clock.restart()
        st.save(st.ckpt_path)
        clock.lap("checkpoint")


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


def record_q(counters: dict, q: float) -> None:
    """Keep the critic's mean Q on the first update's batch (``start``) and on the first batch
    1,000 frames later (``after_1000``): the Q scale a fine-tuning starts from, and where it goes."""
    seen = counters.setdefault("q", {})
    if "start" not in seen:
        seen["start"], seen["start_frames"] = q, counters["frames"]
    elif "after_1000" not in seen and counters["frames"] >= seen["start_frames"] + 1000:
        seen["after_1000"] = q


def finish(st: Stage) -> dict[str, Any]:
    """The stage's summary (an evaluation where none ran), written with the final checkpoint; the
    periodic checkpoint and its buffer removed, the envs closed."""
    p, counters = st.cfg.preset, st.counters
    evals = counters["evals"] or [(counters["frames"], *evaluate(st.eval_env, st.policy, int(p.eval_episodes)))]
    summary = {"frames": counters["frames"], "updates": counters["updates"],
               "seconds": {k: round(v, 1) for k, v in counters.get("seconds", {}).items()},
               "final_return": evals[-1][1], "final_success": evals[-1][2], "q_value": counters.get("q", {}),
               "best_return": max(e[1] for e in evals), "best_success": max(e[2] for e in evals)}
    st.save(st.final_path, summary)
    st.ckpt_path.unlink(missing_ok=True)  # the periodic checkpoint and its buffer are superseded
    shutil.rmtree(checkpoint.replay_dir(st.ckpt_path), ignore_errors=True)
    st.env.close()
    st.eval_env.close()
    return summary
