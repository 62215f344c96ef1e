"""The trainer end to end: smoke runs of every agent, resume after SIGKILL, bad input, configs."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from hydra import compose, initialize_config_module

from iscm_torchrl.trainer.runner import stages_for

PY = sys.executable


def train(*args, cwd=None, timeout=600, env=None):
    return subprocess.run([PY, "-m", "iscm_torchrl.train", "progress=false", *args], capture_output=True,
                          text=True, timeout=timeout, cwd=cwd, env=env)


def read_csv(path: Path) -> list[tuple[int, float]]:
    return [(int(a), float(b)) for a, b in (ln.split(",") for ln in path.read_text().splitlines() if ln)]


@pytest.mark.parametrize("agent", ["iscm", "iscm_reg", "icm", "icm_random", "ddpg", "ddpg_enc"])
def test_smoke_preset_end_to_end(agent, tmp_path):
    run_dir = tmp_path / "run"
    r = train(f"agent={agent}", "preset=smoke", f"run_dir={run_dir}")
    assert r.returncode == 0, r.stderr[-2000:]
    summary = json.loads((run_dir / "summary.json").read_text())
    stages = {"ddpg": ["finetune_scratch"], "ddpg_enc": ["finetune_scratch"],
              "icm_random": ["pretrain", "finetune_pr"]}.get(agent, ["pretrain", "finetune_full", "finetune_pr"])
    assert sorted(summary) == sorted(stages)
    for stage in stages:
        frames = 300 if stage == "pretrain" else 200
        assert summary[stage]["frames"] == frames
        # one update every 2 frames once 100 random frames are in: at frames 100, 102, ..., frames
        assert summary[stage]["updates"] == (frames - 100) // 2 + 1
        assert (run_dir / "checkpoints" / f"{stage}_final.pt").exists()
        evals = read_csv(run_dir / "logs" / stage / "scalars" / "eval" / "return.csv")
        assert evals[-1] == (frames, pytest.approx(summary[stage]["final_return"]))
        assert summary[stage]["best_return"] == pytest.approx(max(v for _, v in evals))
    assert (run_dir / "config.yaml").exists()
    starts = json.loads((run_dir / "provenance.json").read_text())
    assert len(starts) == 1 and starts[0]["commit"] and "cores" in starts[0]["machine"]
    if not agent.startswith("ddpg"):
        # Pre-training logs the extrinsic reward of every episode (6 episodes of 50 steps) but never uses it.
        rewards = read_csv(run_dir / "logs" / "pretrain" / "scalars" / "train" / "episode_reward.csv")
        assert len(rewards) == 6
        assert (run_dir / "logs" / "pretrain" / "scalars" / "train" / "intrinsic_reward.csv").exists()
        explore = run_dir / "logs" / "pretrain" / "scalars" / "explore"
        for name in ("impacts", "cube_displacement", "sound_fraction"):  # one value per episode
            values = [v for _, v in read_csv(explore / f"{name}.csv")]
            assert len(values) == 6 and min(values) >= 0
        assert max(v for _, v in read_csv(explore / "sound_fraction.csv")) <= 1
    if agent.startswith("iscm"):
        assert (run_dir / "logs" / "pretrain" / "scalars" / "train" / "loss_crossmodal.csv").exists()
    last = stages[-1]
    for name in ("q_value", "action_saturation"):  # the fidelity diagnostics, logged every log_every frames
        assert (run_dir / "logs" / last / "scalars" / "train" / f"{name}.csv").exists()
    assert "start" in summary[last]["q_value"]


def test_multisync_collector_with_two_workers(tmp_path):
    run_dir = tmp_path / "run"
    r = train("agent=ddpg", "preset=smoke", "collector.workers=2", "preset.frames_per_batch=4", f"run_dir={run_dir}")
    assert r.returncode == 0, r.stderr[-2000:]
    assert json.loads((run_dir / "summary.json").read_text())["finetune_scratch"]["frames"] == 200


def test_resume_after_sigkill(tmp_path):
    run_dir = tmp_path / "run"
    args = ["agent=icm", "preset=smoke", "stage=pretrain", f"run_dir={run_dir}", "preset.pretrain_frames=600",
            "preset.checkpoint_every=100"]
    proc = subprocess.Popen([PY, "-m", "iscm_torchrl.train", "progress=false", *args],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    ckpt = run_dir / "checkpoints" / "pretrain.pt"
    deadline = time.time() + 240
    import torch

    while time.time() < deadline:  # kill it once a checkpoint at >= 300 frames exists
        if ckpt.exists():
            try:
                if torch.load(ckpt, weights_only=False)["frames"] >= 300:
                    break
            except Exception:
                pass
        time.sleep(0.5)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    killed_at = torch.load(ckpt, weights_only=False)["frames"]
    assert 300 <= killed_at < 600, "the run finished before it could be killed"
    assert not (run_dir / "checkpoints" / "pretrain_final.pt").exists()

    r = train(*args, "resume=true")
    assert r.returncode == 0, r.stderr[-2000:]
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["pretrain"]["frames"] == 600
    assert len(json.loads((run_dir / "provenance.json").read_text())) == 2  # both starts recorded
    logs = run_dir / "logs" / "pretrain" / "scalars" / "train"
    steps = [s for s, _ in read_csv(logs / "fps.csv")]
    assert steps == sorted(set(steps)), "log lines repeated after the resume"
    assert steps[-1] == 600 and steps == list(range(50, 601, 50)), "log lines lost"
    rewards = read_csv(logs / "episode_reward.csv")
    assert [s for s, _ in rewards] == sorted(s for s, _ in rewards)


@pytest.mark.parametrize("args, message", [
    (["task=push_out_nine"], "unknown task 'push_out_nine'; allowed: push_out_ceramic, push_out_metal"),
    (["agent=rnd"], "unknown agent 'rnd'; allowed: ddpg, ddpg_enc, icm, icm_random, iscm, iscm_reg"),
    (["preset=huge"], "unknown preset 'huge'; allowed: cpu, paper, round3, smoke, study"),
    (["finetune_task=push_out_gold"], "unknown finetune_task 'push_out_gold'"),
    (["preset.pretrain_frames=0"], "preset.pretrain_frames must be a positive whole number, got 0"),
    (["preset.finetune_frames=-50"], "preset.finetune_frames must be a positive whole number, got -50"),
    (["stage=finetune"], "stage=finetune needs a pre-training snapshot"),
    (["stage=warmup"], "stage: Invalid value 'warmup', expected one of [all, pretrain, finetune, eval]"),
    (["env.num_envs=0"], "env.num_envs must be a whole number >= 1, got 0"),
    (["agent.lam=1.5"], "agent.lam must be in [0, 1], got 1.5"),
    (["preset.lr=-1"], "preset.lr must be positive, got -1"),
])
def test_bad_input_is_one_line_exit_2_and_no_run_dir(args, message, tmp_path):
    run_dir = tmp_path / "run"
    r = train("preset=smoke", *args, f"run_dir={run_dir}", timeout=120)
    assert r.returncode == 2, (r.returncode, r.stderr[-1000:])
    lines = [ln for ln in r.stderr.splitlines() if ln.strip() and "WARNING" not in ln]
    assert len(lines) == 1 and message in lines[0], r.stderr
    assert "Traceback" not in r.stderr
    assert not run_dir.exists()


def test_no_vulkan_device_is_a_clear_error(tmp_path):
    env = {**os.environ, "VK_ICD_FILENAMES": str(tmp_path / "none.json")}
    r = train("agent=ddpg", "preset=smoke", f"run_dir={tmp_path / 'run'}", env=env, timeout=120)
    assert r.returncode == 2
    assert "no Vulkan device for rendering" in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "run").exists()


def test_config_composition():
    with initialize_config_module("iscm_torchrl.configs", version_base="1.3"):
        assert compose("config").preset.name == "cpu"  # the default
        cfg = compose("config", overrides=["agent=iscm_reg", "preset=cpu", "seed=3"])
        assert cfg.agent.mode == "regressor" and cfg.agent.alpha == 0.2 and cfg.agent.lam == 0.8
        assert cfg.preset.encoder == "lite" and cfg.preset.hidden == 1024
        assert cfg.run_dir == "runs/push_out_three/iscm_reg/seed3"
        assert stages_for(cfg) == ["pretrain", "finetune_pr"]  # the main job: the encoder's fine-tuning alone
        for preset in ("smoke", "study", "paper"):
            assert stages_for(compose("config", overrides=[f"preset={preset}"])) == ["pretrain", "finetune_full",
                                                                                     "finetune_pr"]
        both = compose("config", overrides=["preset.finetune_inits=[pr,full]"])
        assert stages_for(both) == ["pretrain", "finetune_full", "finetune_pr"]  # the trainer's order
        paper = compose("config", overrides=["preset=paper"])
        assert paper.preset.encoder == "paper" and paper.preset.pretrain_frames == 200000
        assert stages_for(compose("config", overrides=["agent=ddpg"])) == ["finetune_scratch"]
        assert stages_for(compose("config", overrides=["stage=finetune", "init=pr"])) == ["finetune_pr"]
        for agent in ("iscm", "ddpg"):  # an evaluation trains nothing, whether or not the fine-tuning finished
            assert stages_for(compose("config", overrides=[f"agent={agent}", "stage=eval"])) == []


def test_hydra_multirun_runs_locally(tmp_path):
    r = subprocess.run([PY, "-m", "iscm_torchrl.train", "-m", "agent=ddpg", "preset=smoke", "seed=0,1", "progress=false",
                        f"run_dir={tmp_path}/" + "${agent.name}_${seed}", f"hydra.sweep.dir={tmp_path}/sweep"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    for seed in (0, 1):
        assert json.loads((tmp_path / f"ddpg_{seed}" / "summary.json").read_text())["finetune_scratch"]["frames"] == 200


def test_an_existing_run_is_not_overwritten_without_resume(tmp_path):
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    (run_dir / "config.yaml").write_text("stage: all\n")
    r = train("preset=smoke", f"run_dir={run_dir}", timeout=120)
    assert r.returncode == 2 and "holds a run already; continue it with resume=true" in r.stderr
    assert sorted(p.name for p in run_dir.iterdir()) == ["config.yaml"]


def test_the_acting_policy_encodes_every_step():
    """Rollouts carry the previous features over: the policy must encode the new pixels anyway."""
    import torch
    from tensordict import TensorDict

    from iscm_torchrl.networks import make_agent_modules
    from iscm_torchrl.trainer.build import build_policy

    modules = make_agent_modules(4, "lite", hidden=16)
    policy = build_policy(modules)
    stale = TensorDict({"pixels": torch.randint(0, 256, (1, 9, 84, 84), dtype=torch.uint8),
                        "features": torch.zeros(1, modules.feature_dim)}, batch_size=[1])
    out = policy(stale)
    assert not torch.equal(out["features"], torch.zeros(1, modules.feature_dim))
    assert torch.allclose(out["features"], modules.encoder.module(stale["pixels"]))


def test_resume_before_any_checkpoint_starts_the_logs_over(tmp_path):
    # A run killed before its first checkpoint restarts from frame 0: its old log lines go.
    run_dir = tmp_path / "run"
    args = ["agent=ddpg", "preset=smoke", f"run_dir={run_dir}", "preset.checkpoint_every=10000"]
    assert train(*args).returncode == 0
    fps = run_dir / "logs" / "finetune_scratch" / "scalars" / "train" / "fps.csv"
    steps = [s for s, _ in read_csv(fps)]
    for f in (run_dir / "summary.json", run_dir / "checkpoints" / "finetune_scratch_final.pt"):
        f.unlink()  # as if killed at the end, before anything was saved
    r = train(*args, "resume=true")
    assert r.returncode == 0, r.stderr[-2000:]
    assert [s for s, _ in read_csv(fps)] == steps  # the run again, logged once


def test_update_settings_reach_the_update(tmp_path):
    """At the same seed, against the reference's settings: ``preset.smoothing_std=0`` (round 1's
    deterministic actions) fits another critic from the first update on; ``preset.update_steps=joint``
    (round 1's) has the same first critic loss (nothing is stepped before it in either) and another one
    later; ``preset.critic_regression=min`` (round 1's) another critic, its Q different from the first
    logged updates on."""
    logs = {}
    for setting in ("reference", "preset.smoothing_std=0", "preset.update_steps=joint", "preset.critic_regression=min"):
        run_dir = tmp_path / setting.replace("=", "_")
        r = train("agent=ddpg", "preset=smoke", "preset.finetune_frames=160", f"run_dir={run_dir}",
                  *([setting] if setting != "reference" else []))
        assert r.returncode == 0, r.stderr[-2000:]
        scalars = run_dir / "logs" / "finetune_scratch" / "scalars" / "train"
        logs[setting] = {name: read_csv(scalars / f"{name}.csv") for name in ("loss_value", "q_value")}
    ref, smooth, joint, low = (logs[s] for s in ("reference", "preset.smoothing_std=0", "preset.update_steps=joint",
                                                 "preset.critic_regression=min"))
    assert len(ref["loss_value"]) > 1
    for logged in (smooth, joint, low):
        assert [f for f, _ in logged["loss_value"]] == [f for f, _ in ref["loss_value"]]
    assert smooth["loss_value"][0][1] != pytest.approx(ref["loss_value"][0][1], rel=1e-6)
    assert joint["loss_value"][0][1] == ref["loss_value"][0][1]
    assert joint["loss_value"][-1][1] != pytest.approx(ref["loss_value"][-1][1], rel=1e-6)
    assert low["q_value"][-1][1] != pytest.approx(ref["q_value"][-1][1], rel=1e-6)
