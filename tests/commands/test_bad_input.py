"""Bad input to every command: one line naming what is wrong (and what is allowed), exit code 2, no
traceback, and nothing created, run from a scratch working directory."""

import os
import subprocess
import sys

import pytest

PY = sys.executable

CASES = [
    ("train", ["seed=abc"], "seed: Value 'abc' of type 'str' could not be converted to Integer"),
    ("train", ["seed=-1"], "seed must be a whole number >= 0, got -1"),
    ("train", ["env.device=cuda"], "env.device=cuda needs CUDA"),
    ("train", ["env.device=tpu"], "unknown env.device 'tpu'; allowed: cpu, cuda"),
    ("train", ["agent=ddpg", "stage=eval"], "stage=eval needs a trained checkpoint"),
    ("train", ["stage=finetune", "snapshot=notes.txt"], "is not a checkpoint of this trainer"),
    ("train", ["run_dir=notes.txt"], "run_dir notes.txt is a file, not a directory"),
    ("train", ["run_dir=/proc/run"], "run_dir /proc/run cannot be written"),
    ("train", ["run_dir="], "run_dir must be a directory path, got ''"),
    ("train", ["preset.gamma=abc"], "preset.gamma: Value 'abc' of type 'str' could not be converted to Float"),
    ("train", ["preset.batch_size=1.5"], "preset.batch_size: Value '1.5' of type 'float' could not be converted"),
    ("train", ["preset.radam=adam"], "preset.radam: Invalid value 'adam', expected one of [fused, foreach]"),
    ("train", ["preset.update_steps=both"],
     "preset.update_steps: Invalid value 'both', expected one of [sequential, joint]"),
    ("train", ["preset.critic_regression=max"],
     "preset.critic_regression: Invalid value 'max', expected one of [heads, min]"),
    ("train", ["preset.finetune_inits=[pr,pr]"], "preset.finetune_inits must list full, pr or both, each once, got"),
    ("train", ["preset.finetune_inits=[scratch]"], "preset.finetune_inits[0]: Invalid value 'scratch', expected one"),
    ("train", ["agent=icm_random", "preset.finetune_inits=[full]"], "preset.finetune_inits must list pr, got ['full']"),
    ("train", ["preset.smoothing_std=-0.1"], "preset.smoothing_std must be >= 0 (0: deterministic actions), got -0.1"),
    ("train", ["resume=maybe"], "resume: Value 'maybe' is not a valid bool"),
    ("train", ["agent.alpha=abc"], "agent.alpha: Value 'abc' of type 'str' could not be converted to Float"),
    ("train", ["agent.icm_scale=null"], "agent.icm_scale is null; agent.curiosity=iscm needs it"),
    ("train", ["preset.precision=fp16"], "preset.precision: Invalid value 'fp16', expected one of [fp32, bf16]"),
    ("train", ["agent.objective=text"], "agent.objective: Invalid value 'text', expected one of [code, paper]"),
    ("train", ["-m", "seed=0,abc", "agent=ddpg"], "seed: Value 'abc' of type 'str' could not be converted"),
    ("train", ["threads=0"], "threads must be a whole number >= 1 or null, got 0"),
    ("train", ["task.max_episode_steps=0"], "task.max_episode_steps must be a whole number >= 1, got 0"),
    ("train", ["collector.workers=-1"], "collector.workers must be a whole number >= 0, got -1"),
    ("train", ["agent.actor_warmup=-5"], "agent.actor_warmup must be a whole number >= 0, got -5"),
    ("train", ["agent.pre_tanh_weight=-0.1"], "agent.pre_tanh_weight must be >= 0, got -0.1"),
    ("train", ["agent.stddev_schedule=fast"],
     "agent.stddev_schedule must be a number >= 0 (e.g. 0.2) or linear(init, final, duration)"),
    ("train", ["agent.seed_hold=0"], "agent.seed_hold must be a whole number >= 1, got 0"),
    ("train", ["agent.seed_hold=5", "collector.workers=2", "preset.frames_per_batch=4"],
     "follow the stage's frames, which the collector's"),
    ("train", ["foo=1"], "Could not override 'foo'"),
    ("train", ["-m", "agent=ddpg,icm", "foo=1"], "Could not override 'foo'"),
    ("train", ["scene.cube_size=0.5"], "scene.cube_size=0.5; allowed: a length in metres in [0.02, 0.12]"),
    ("train", ["scene.ee_floor=0.005"], "scene.ee_floor=0.005; allowed: a length in metres in [0.01, 0.12]"),
    ("train", ["scene.ee_floor=abc"], "scene.ee_floor: Value 'abc' of type 'str' could not be converted to Float"),
    ("train", ["scene.ik=foo"], "scene.ik: Invalid value 'foo', expected one of [reference, tool_down]"),
    ("train", ["scene.arm_speed=fast"], "scene.arm_speed: Invalid value 'fast', expected one of [real, urdf]"),
    ("train", ["scene.gripper=open"], "scene.gripper: Invalid value 'open', expected one of [reference, closed_open]"),
    ("train", ["scene.cube_layout=random"],
     "scene.cube_layout: Invalid value 'random', expected one of [reference, jittered]"),
    ("train", ["scene.cube_masses=heavy"],
     "scene.cube_masses: Invalid value 'heavy', expected one of [reference, real]"),
    ("train", ["scene=nope"], "unknown scene 'nope'; allowed: default, round3"),
    ("probe", [], "run=None is not a run directory"),
    ("probe", ["episodes=two"], "episodes: Value 'two' of type 'str' could not be converted to Integer"),
    ("probe", ["seed=-1"], "seed must be a whole number >= 0, got -1"),
    ("probe", ["foo=1"], "Could not override 'foo'"),
    ("demo", ["seed=abc"], "seed: Value 'abc' of type 'str' could not be converted to Integer"),
    ("demo", ["seed=-2"], "seed must be a whole number >= 0, got -2"),
    ("demo", ["frames_png=missing/f.png"], "the folder missing does not exist"),
    ("demo", ["foo=1"], "Could not override 'foo'"),
    ("demo", ["scene.cube_size=0.01"], "scene.cube_size=0.01; allowed: a length in metres in [0.02, 0.12]"),
    ("listen", ["policy=greedy"], "policy: Invalid value 'greedy', expected one of [scripted, random]"),
    ("listen", ["seed=abc"], "seed: Value 'abc' of type 'str' could not be converted to Integer"),
    ("listen", ["seed=-3"], "seed must be a whole number >= 0, got -3"),
    ("listen", ["out=missing/x"], "the folder missing does not exist"),
    ("listen", ["out=/proc/x"], "cannot be written"),
    ("listen", ["task=push_out_gold"], "unknown task 'push_out_gold'"),
    ("listen", ["foo=1"], "Could not override 'foo'"),
    ("listen", ["scene.ik=none"], "scene.ik: Invalid value 'none', expected one of [reference, tool_down]"),
    ("record", ["run=."], "is not a run directory"),
    ("record", ["foo=1"], "Could not override 'foo'"),
    ("record", ["stage=best"], "stage: Invalid value 'best', expected one of [pretrain, finetune_full"),
    ("record", ["episodes=two"], "episodes: Value 'two' of type 'str' could not be converted to Integer"),
    ("record", ["spectrogram_steps=0"], "spectrogram_steps must be a whole number >= 1, got 0"),
    ("report", ["root=."], "no finished runs"),
    ("report", ["bins=0"], "bins must be a whole number >= 1, got 0"),
    ("report", ["foo=1"], "Could not override 'foo'"),
    ("report", ["bins=ten"], "bins: Value 'ten' of type 'str' could not be converted to Integer"),
    ("study", ["root=notes.txt"], "root notes.txt is a file, not a directory"),
    ("study", ["seeds=0"], "seeds must be a whole number >= 1, got 0"),
    ("study", ["jobs=0"], "jobs must be a whole number >= 1, got 0"),
    ("study", ["preset.gamma=2"], "preset.gamma must be in (0, 1], got 2.0"),  # a nested node's range
    ("study", ["agents=[rnd]"], "unknown agents ['rnd']"),
    ("study", ["agents=ddpg"], "agents: Invalid value assigned: str is not a ListConfig"),
    ("study", ["seeds=five"], "seeds: Value 'five' of type 'str' could not be converted to Integer"),
    ("study", ["foo=1"], "Could not override 'foo'"),
    ("study", ["scene.cube_size=0.2"], "scene.cube_size=0.2; allowed: a length in metres in [0.02, 0.12]"),
]


@pytest.mark.parametrize("command, args, message", CASES, ids=[f"{c}-{' '.join(a)}" for c, a, _ in CASES])
def test_bad_input_is_one_line_exit_2_and_nothing_created(command, args, message, tmp_path):
    (tmp_path / "notes.txt").write_text("not a checkpoint\n")
    extra = ["preset=smoke"] if command == "train" and "-m" not in args else []
    r = subprocess.run([PY, "-m", f"iscm_torchrl.{command}", *extra, *args], capture_output=True, text=True,
                       timeout=180, cwd=tmp_path)
    assert r.returncode == 2, (r.returncode, r.stderr[-1500:])
    lines = [ln for ln in r.stderr.splitlines() if ln.strip() and "WARNING" not in ln]
    assert len(lines) == 1 and message in lines[0], r.stderr[-1500:]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.txt"], "something was created"


# A value refused by each command's own checks (not hydra's): by then the module and its imports ran.
LIGHT_REFUSALS = [("train", "seed=-1"), ("demo", "seed=-2"), ("listen", "seed=-2"), ("probe", "seed=-1"),
                  ("record", "run=."), ("report", "bins=0"), ("study", "seeds=0")]
HEAVY = ("mani_skill", "sapien", "torchrl", "tensordict")
REFUSE_AND_LIST_IMPORTS = """
import runpy, sys
command, arg, *heavy = sys.argv[1:]
sys.argv = [command, arg]
try:
    runpy.run_module(f"iscm_torchrl.{command}", run_name="__main__")
except SystemExit as e:
    print(e.code, *sorted(m for m in heavy if m in sys.modules))
"""


@pytest.mark.parametrize("command, arg", LIGHT_REFUSALS, ids=[c for c, _ in LIGHT_REFUSALS])
def test_bad_input_is_refused_before_the_simulator_stack_loads(command, arg, tmp_path):
    """A refusal takes seconds: no command loads the simulator, TorchRL or tensordict before its checks."""
    r = subprocess.run([PY, "-c", REFUSE_AND_LIST_IMPORTS, command, arg, *HEAVY], capture_output=True, text=True,
                       timeout=120, cwd=tmp_path)
    assert r.stdout.split() == ["2"], (r.stdout, r.stderr[-1500:])


def _refused(args: list[str], cwd) -> str:
    r = subprocess.run([PY, "-m", *args], capture_output=True, text=True, timeout=180, cwd=cwd)
    assert r.returncode == 2, (r.returncode, r.stderr[-1500:])
    lines = [ln for ln in r.stderr.splitlines() if ln.strip() and "WARNING" not in ln]
    assert len(lines) == 1, r.stderr[-1500:]
    return lines[0]


def test_resume_from_an_export_of_another_agent_is_refused_and_nothing_restored(tmp_path):
    exported = tmp_path / "export"
    exported.mkdir()
    (exported / "config.yaml").write_text("agent:\n  name: icm\npreset:\n  name: smoke\n")
    (exported / "summary.json").write_text('{"pretrain": {}}')
    line = _refused(["iscm_torchrl.train", "preset=smoke", "agent=iscm", "resume=true", f"run_dir={tmp_path / 'run'}",
                     f"export_dir={exported}"], tmp_path)
    assert "holds a run with agent=icm" in line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["export"], "something was restored"


def test_resume_with_other_frames_than_the_run_started_with_is_refused(tmp_path):
    """A run made before the cpu preset changed (20,000 pre-training frames) is not continued at 8,000:
    the first key that differs is named; keys the run's config predates are not compared."""
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    (run_dir / "config.yaml").write_text("agent:\n  name: iscm\npreset:\n  name: cpu\n  pretrain_frames: 20000\n"
                                         "  batch_size: 128\n")
    before = sorted(p.name for p in run_dir.iterdir())
    line = _refused(["iscm_torchrl.train", "agent=iscm", "resume=true", f"run_dir={run_dir}"], tmp_path)
    assert "holds a run with preset.pretrain_frames=20000; resume it with that value (got 8000)" in line, line
    assert sorted(p.name for p in run_dir.iterdir()) == before


def test_export_dir_in_use_is_refused_and_nothing_created(tmp_path):
    exported = tmp_path / "export"
    exported.mkdir()
    # an export of this scene (a config without a scene node is one from before it: round 3's env)
    (exported / "config.yaml").write_text("agent:\n  name: iscm\npreset:\n  name: smoke\nscene: {}\n")
    (exported / "summary.json").write_text('{"pretrain": {}}')  # finished pre-training, no pretrained.pt
    train = ["iscm_torchrl.train", "preset=smoke", "agent=iscm", f"run_dir={tmp_path / 'run'}"]
    assert "holds a run already; continue it with resume=true" in _refused([*train, f"export_dir={exported}"],
                                                                            tmp_path)
    line = _refused([*train, "resume=true", f"export_dir={exported}"], tmp_path)  # nothing to fine-tune from
    assert "needs a pre-training snapshot" in line and "pretrained.pt does not exist" in line
    line = _refused([*train, f"export_dir={tmp_path / 'run' / 'export'}"], tmp_path)
    assert "overlap; allowed: two directories apart" in line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["export"], "something was created"
    assert sorted(p.name for p in exported.iterdir()) == ["config.yaml", "summary.json"]


def test_probe_refuses_a_pretraining_restored_from_its_export(tmp_path):
    import torch

    run = tmp_path / "run"
    (run / "checkpoints").mkdir(parents=True)
    (run / "config.yaml").write_text("agent:\n  curiosity: iscm\n")
    torch.save({"modules": {}, "config": {}, "summary": {}}, run / "checkpoints" / "pretrain_final.pt")
    line = _refused(["iscm_torchrl.probe", f"run={run}"], tmp_path)
    assert "restored from an export (pretrained.pt: no curiosity models)" in line


def test_eval_of_a_ddpg_run_rebuilt_from_its_export_says_fine_tuned_networks_are_not_exported(tmp_path):
    exported = tmp_path / "export"
    exported.mkdir()
    (exported / "config.yaml").write_text("agent:\n  name: ddpg\npreset:\n  name: smoke\nscene: {}\n")
    (exported / "summary.json").write_text('{"finetune_scratch": {}}')
    line = _refused(["iscm_torchrl.train", "preset=smoke", "agent=ddpg", "stage=eval", "resume=true",
                     f"run_dir={tmp_path / 'run'}", f"export_dir={exported}"], tmp_path)
    assert "finetune_scratch_final.pt does not exist, though the run lists its stage as finished" in line
    assert "fine-tuned ones are not exported" in line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["export"], "something was restored"


def test_compiling_without_a_cxx_compiler_is_refused_and_nothing_created(tmp_path):
    """preset.compile_frozen_encoder=true on the CPU needs a C++ compiler (inductor writes C++): without one
    on the PATH (and no CXX) the command says so before it starts."""
    env = {k: v for k, v in os.environ.items() if k != "CXX"} | {"PATH": str(tmp_path / "empty")}
    r = subprocess.run([PY, "-m", "iscm_torchrl.train", "preset=smoke", "preset.compile_frozen_encoder=true"],
                       capture_output=True, text=True, timeout=180, cwd=tmp_path, env=env)
    assert r.returncode == 2, (r.returncode, r.stderr[-1500:])
    lines = [ln for ln in r.stderr.splitlines() if ln.strip() and "WARNING" not in ln]
    assert len(lines) == 1 and "preset.compile_frozen_encoder=true needs a C++ compiler" in lines[0], r.stderr[-1500:]
    assert list(tmp_path.iterdir()) == []


def test_resume_in_another_scene_is_refused(tmp_path):
    """A run goes on in the scene it started in: a changed setting is named (and a run config without
    a scene node, from before 2026-12-25, ran on round 3's env)."""
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    (run_dir / "config.yaml").write_text("agent:\n  name: iscm\npreset:\n  name: smoke\nscene:\n  cube_size: 0.07\n")
    line = _refused(["iscm_torchrl.train", "preset=smoke", "agent=iscm", "resume=true", f"run_dir={run_dir}"],
                    tmp_path)
    assert "holds a run in another scene (scene.cube_size=0.07)" in line, line
    (run_dir / "config.yaml").write_text("agent:\n  name: iscm\npreset:\n  name: smoke\n")
    line = _refused(["iscm_torchrl.train", "preset=smoke", "agent=iscm", "resume=true", f"run_dir={run_dir}"],
                    tmp_path)
    assert "scene.cube_size=0.045" in line and "scene.arm_speed=real" in line, line
    assert sorted(p.name for p in run_dir.iterdir()) == ["config.yaml"]
