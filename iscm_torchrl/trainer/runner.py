"""A run: its stages in order, every check that can fail before anything is written, each finished
stage recorded at once (``summary.json``, the export).

:func:`run` is the trainer's whole run for a config; :func:`stages_for` the stages it trains;
the snapshot a fine-tuning starts from and ``resume=true``'s checks are here too.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import torch
from omegaconf import DictConfig, OmegaConf

from iscm_torchrl.trainer import checkpoint, provenance
from iscm_torchrl.trainer.build import build_env, load_acting_policy, scene_kwargs, task_config
from iscm_torchrl.trainer.config_check import ConfigError, check_config, check_writable_dir
from iscm_torchrl.trainer.export import PRETRAINED, export_small_files, restore_exported, same_summary
from iscm_torchrl.trainer.stage import evaluate, run_stage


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
    """Raise ConfigError where ``resume=true`` would continue a run made with another agent, preset or scene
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
    was, now = scene_kwargs(old), scene_kwargs(cfg)
    changed = [f"scene.{k}={was[k]}" for k in was if now[k] != was[k]]
    if changed:
        raise ConfigError(f"{option} {run_dir} holds a run in another scene ({', '.join(changed)}); resume it with "
                          f"those settings or pick another {option}")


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
        if export is not None and restore is None and not same_summary(export, done):
            export_small_files(run_dir, export)  # an export that missed the last stage (killed in between)
        return done
    _check_rendering()
    if restore is not None:
        restore_exported(restore, run_dir)
    if cfg.threads is not None:
        torch.set_num_threads(int(cfg.threads))
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "config.yaml").write_text(OmegaConf.to_yaml(cfg, resolve=True))
    provenance.record_start(run_dir / "provenance.json")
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


def _stage_done(run_dir: Path, summary: dict, export: Path | None) -> None:
    """Write ``summary.json`` (the stages finished so far) and, with ``export``, export the run."""
    checkpoint.write_text_atomic(run_dir / "summary.json", json.dumps(summary, indent=2))
    if export is not None:
        export_small_files(run_dir, export)


def _eval_snapshot(cfg: DictConfig, snapshot: Path) -> dict[str, float]:
    """``stage=eval``: the snapshot's deterministic policy on the fine-tuning task."""
    env = build_env(cfg, task_config(cfg.finetune_task), sound=False, seed=int(cfg.seed) + 9000)
    policy = load_acting_policy(snapshot, cfg.preset, env)
    ret, success = evaluate(env, policy, int(cfg.preset.eval_episodes))
    env.close()
    return {"snapshot": str(snapshot), "return": ret, "success": success}


def _check_rendering() -> None:
    """Fail early, in one line, where SAPIEN finds no Vulkan device to render with."""
    try:
        import sapien

        sapien.render.RenderSystem()
    except Exception as e:  # SAPIEN raises RuntimeError("failed to find a rendering device")
        raise ConfigError(f"no Vulkan device for rendering ({e}); run scripts/setup.sh, which installs "
                          "Mesa's llvmpipe >= 24.3, or use a machine with a GPU driver") from None
