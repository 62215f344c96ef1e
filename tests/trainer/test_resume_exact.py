"""A run killed and resumed ends bit for bit where an uninterrupted run with the same seed ends:
weights, optimizer states, RNG states, counters, evaluations and logs, killed inside pre-training,
between the stages and inside a fine-tuning (iscm_torchrl.trainer.resume replays the recorded frames), and
one whose machine was lost in its last stage, continued from its export_dir alone.
Also: a checkpoint keeps the replay buffer's contents, including the transitions the n-step
transform holds back."""

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

PY = sys.executable
# ISCM (sound, dropout, both fine-tunings) at the smoke preset on one thread: pre-training 300
# frames, each fine-tuning 200, a checkpoint every 100.
ARGS = ["agent=iscm", "preset=smoke", "threads=1", "progress=false"]


def _train(run_dir: Path, *extra: str) -> subprocess.Popen:
    return subprocess.Popen([PY, "-m", "iscm_torchrl.train", *ARGS, f"run_dir={run_dir}", *extra],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


def _frames(path: Path) -> int:
    try:
        return torch.load(path, weights_only=False)["frames"]
    except Exception:  # not there yet, or being replaced
        return -1


def _kill_when(proc: subprocess.Popen, ready, timeout: float = 400) -> None:
    deadline = time.time() + timeout
    while time.time() < deadline and proc.poll() is None and not ready():
        time.sleep(0.2)
    assert proc.poll() is None, "the run ended before the kill point: " + proc.stderr.read()[-2000:]
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()


def _flat(x, prefix=""):
    if isinstance(x, dict):
        return {k: v for key, value in x.items() for k, v in _flat(value, f"{prefix}/{key}").items()}
    if isinstance(x, (list, tuple)):
        return {k: v for i, value in enumerate(x) for k, v in _flat(value, f"{prefix}[{i}]").items()}
    return {prefix: x}


def _same(x, y) -> bool:
    if isinstance(x, torch.Tensor):
        return isinstance(y, torch.Tensor) and x.dtype == y.dtype and torch.equal(x, y)
    if hasattr(x, "__array__"):
        return bool((x == y).all())
    return x == y


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("uninterrupted") / "run"
    proc = _train(run_dir)
    assert proc.wait(timeout=900) == 0, proc.stderr.read()[-2000:]
    return run_dir


def test_killed_inside_pretraining_between_stages_and_inside_finetuning_ends_as_uninterrupted(
        uninterrupted, tmp_path):
    run_dir = tmp_path / "run"
    ckpt = run_dir / "checkpoints"
    kill_points = [lambda: _frames(ckpt / "pretrain.pt") >= 200,  # inside pre-training
                   lambda: (ckpt / "pretrain_final.pt").exists(),  # between pre-training and fine-tuning
                   lambda: _frames(ckpt / "finetune_full.pt") >= 100]  # inside the first fine-tuning
    messages = ""
    for i, ready in enumerate(kill_points):
        proc = _train(run_dir, *(["resume=true"] if i else []))
        _kill_when(proc, ready)
        messages += proc.stderr.read()
    proc = _train(run_dir, "resume=true")
    assert proc.wait(timeout=900) == 0, proc.stderr.read()[-2000:]
    messages += proc.stderr.read()
    assert "not an exact resume" not in messages, messages[-2000:]
    assert len(json.loads((run_dir / "provenance.json").read_text())) == len(kill_points) + 1  # every start

    finals = sorted(p.name for p in (uninterrupted / "checkpoints").glob("*_final.pt"))
    assert finals == ["finetune_full_final.pt", "finetune_pr_final.pt", "pretrain_final.pt"]
    for name in finals:
        a = _flat(torch.load(uninterrupted / "checkpoints" / name, weights_only=False))
        b = _flat(torch.load(ckpt / name, weights_only=False))
        # Wall-clock seconds differ (a resumed stage adds its replay's), and the config names its
        # run_dir; all else (weights, optimizer moments, target critic, RNG states, update and frame
        # counters, evaluations, the Q diagnostics) is equal.
        compared = [k for k in a if "seconds" not in k and not k.startswith("/config")]
        assert compared == [k for k in b if "seconds" not in k and not k.startswith("/config")], name
        assert any(k.startswith("/updater/") for k in compared) and any(k.startswith("/rng/") for k in compared)
        differ = [k for k in compared if not _same(a[k], b[k])]
        assert not differ, f"{name}: {len(differ)} entries differ, e.g. {differ[:5]}"

    logs_a = sorted(p.relative_to(uninterrupted) for p in (uninterrupted / "logs").rglob("*.csv"))
    assert logs_a == sorted(p.relative_to(run_dir) for p in (run_dir / "logs").rglob("*.csv"))
    for rel in logs_a:
        if rel.name != "fps.csv":  # frames per second of wall-clock time
            assert (uninterrupted / rel).read_text() == (run_dir / rel).read_text(), rel
    summary_a, summary_b = (json.loads((d / "summary.json").read_text()) for d in (uninterrupted, run_dir))
    for stage in summary_a:
        summary_a[stage].pop("seconds"), summary_b[stage].pop("seconds")
    assert summary_a == summary_b


def _exported_stages(exported: Path) -> set:
    try:
        return set(json.loads((exported / "summary.json").read_text()))
    except (OSError, ValueError):
        return set()


def test_a_run_lost_during_its_last_stage_goes_on_from_its_export_as_uninterrupted(uninterrupted, tmp_path):
    """The machine is replaced during the second fine-tuning: only ``export_dir`` (the small files
    and pretrained.pt, exported as each stage finished) is left, and ``resume=true`` runs the one
    stage left, ending as the uninterrupted run."""
    run_dir, exported = tmp_path / "run", tmp_path / "export"
    _kill_when(_train(run_dir, f"export_dir={exported}"), lambda: "finetune_full" in _exported_stages(exported))
    assert _exported_stages(exported) == {"pretrain", "finetune_full"}
    slim = torch.load(exported / "pretrained.pt", weights_only=False)
    assert set(slim) == {"modules", "config", "summary"}  # no optimizer, curiosity models or buffer
    assert slim["modules"]["critic"] and all(k.startswith("module.trunk.") for k in slim["modules"]["critic"])
    shutil.rmtree(run_dir)
    proc = _train(run_dir, "resume=true", f"export_dir={exported}")
    assert proc.wait(timeout=900) == 0, proc.stderr.read()[-2000:]
    # Neither pre-training nor the first fine-tuning ran again: their final checkpoints are not here.
    assert sorted(p.name for p in (run_dir / "checkpoints").glob("*.pt")) == ["finetune_pr_final.pt",
                                                                            "pretrain_final.pt"]
    assert "updater" not in torch.load(run_dir / "checkpoints" / "pretrain_final.pt", weights_only=False)

    a = _flat(torch.load(uninterrupted / "checkpoints" / "finetune_pr_final.pt", weights_only=False))
    b = _flat(torch.load(run_dir / "checkpoints" / "finetune_pr_final.pt", weights_only=False))
    compared = [k for k in a if "seconds" not in k and not k.startswith("/config")]
    assert compared == [k for k in b if "seconds" not in k and not k.startswith("/config")]
    assert any(k.startswith("/updater/") for k in compared)
    differ = [k for k in compared if not _same(a[k], b[k])]
    assert not differ, f"{len(differ)} entries differ, e.g. {differ[:5]}"
    logs = sorted(p.relative_to(uninterrupted) for p in (uninterrupted / "logs").rglob("*.csv"))
    assert logs == sorted(p.relative_to(exported) for p in (exported / "logs").rglob("*.csv"))
    for rel in logs:
        if rel.name != "fps.csv":
            assert (uninterrupted / rel).read_text() == (exported / rel).read_text(), rel
    summary_a, summary_b = (json.loads((d / "summary.json").read_text()) for d in (uninterrupted, exported))
    for stage in summary_a:
        summary_a[stage].pop("seconds"), summary_b[stage].pop("seconds")
    assert summary_a == summary_b
    assert len(json.loads((exported / "provenance.json").read_text())) == 2  # both starts named
    assert sorted(p.name for p in tmp_path.iterdir()) == ["export", "run"]  # no export left half-built


def test_a_checkpoint_keeps_the_buffer_and_the_n_step_transitions_held_back(tmp_path):
    """Two buffers fed the same transitions, one saved and loaded into a fresh buffer halfway, hold
    the same n-step transitions at the end (the n-step transform holds the last n back)."""
    from tensordict import TensorDict
    from torchrl.data import LazyMemmapStorage, TensorDictReplayBuffer
    from torchrl.envs import MultiStepTransform

    from iscm_torchrl.trainer import checkpoint

    def buffer(path):
        return TensorDictReplayBuffer(storage=LazyMemmapStorage(100, scratch_dir=path, ndim=2), batch_size=4,
                                      transform=MultiStepTransform(n_steps=2, gamma=0.5))

    def batch(k):  # [env 1, time 2]; an episode ends at k = 3
        done = torch.tensor([[[False], [k == 3]]])
        return TensorDict({"observation": torch.tensor([[[2.0 * k], [2.0 * k + 1]]]),
                           "next": {"reward": torch.tensor([[[1.0], [10.0]]]) * (k + 1), "done": done,
                                    "terminated": done.clone(), "truncated": torch.zeros_like(done)}}, [1, 2])

    uninterrupted, first = buffer(tmp_path / "a"), buffer(tmp_path / "b.replay" / "storage")
    for k in range(3):
        uninterrupted.extend(batch(k))
        first.extend(batch(k))
    checkpoint.save_atomic(tmp_path / "b.pt", {}, first)
    resumed = buffer(tmp_path / "b.replay" / "storage")  # the same files, as a resumed run maps them
    assert checkpoint.load(tmp_path / "b.pt", resumed)["replay"]["len"] == 4  # 6 frames, 2 held back
    for k in range(3, 6):
        uninterrupted.extend(batch(k))
        resumed.extend(batch(k))
    assert len(resumed) == len(uninterrupted) == 10
    a, b = uninterrupted.storage[:10], resumed.storage[:10]
    for key in [("observation",), ("next", "reward"), ("next", "done")]:
        assert torch.equal(a.get(key), b.get(key)), key
    # The n-step return (gamma 0.5) of frame 0: r0 + 0.5 r1 = 1 + 0.5 * 10.
    assert a["next", "reward"][0, 0].item() == 6.0


def test_replayed_resets_bring_a_fresh_eval_env_to_the_episode_an_evaluated_one_is_at():
    """ManiSkill draws an episode seed at each reset only: after k evaluation episodes (stepped with
    random actions here), a fresh env given k resets starts the same next episode."""
    from iscm_torchrl.envs import make_env
    from iscm_torchrl.trainer.resume import replay_eval_resets

    used, fresh = (make_env("push_out_ceramic", sound=False, seed=7) for _ in range(2))
    for _ in range(3):
        used.rollout(10, break_when_any_done=True)  # random actions: stepping draws no episode seed
    replay_eval_resets(fresh, evaluations=3, episodes=1)
    a, b = used.reset(), fresh.reset()
    assert torch.equal(a["pixels"], b["pixels"])
    assert not torch.equal(a["pixels"], make_env("push_out_ceramic", sound=False, seed=7).reset()["pixels"])


def test_the_random_acting_control_killed_inside_pretraining_ends_as_uninterrupted(tmp_path):
    """agent=icm_random: its uniform random actions after the seed frames are replayed on resume too,
    and after the replay the random policy goes on from the checkpoint's random state."""
    args = ["agent=icm_random", "stage=pretrain"]
    whole, run_dir = tmp_path / "whole", tmp_path / "run"
    proc = _train(whole, *args)
    assert proc.wait(timeout=900) == 0, proc.stderr.read()[-2000:]
    _kill_when(_train(run_dir, *args), lambda: _frames(run_dir / "checkpoints" / "pretrain.pt") >= 200)
    proc = _train(run_dir, *args, "resume=true")
    assert proc.wait(timeout=900) == 0, proc.stderr.read()[-2000:]
    assert "not an exact resume" not in proc.stderr.read()
    a, b = (_flat(torch.load(d / "checkpoints" / "pretrain_final.pt", weights_only=False)) for d in (whole, run_dir))
    compared = [k for k in a if "seconds" not in k and not k.startswith("/config")]
    assert compared == [k for k in b if "seconds" not in k and not k.startswith("/config")]
    differ = [k for k in compared if not _same(a[k], b[k])]
    assert not differ, f"{len(differ)} entries differ, e.g. {differ[:5]}"
    for name in ("impacts", "cube_displacement"):  # the episodes the random actions made
        rel = Path("logs/pretrain/scalars/explore") / f"{name}.csv"
        assert (whole / rel).read_text() == (run_dir / rel).read_text()
