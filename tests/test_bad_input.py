"""Bad input to every command: one line naming what is wrong (and what is allowed), exit code 2, no
traceback, and nothing created, run from a scratch working directory."""

import subprocess
import sys

import pytest

PY = sys.executable

CASES = [
    ("train", ["seed=abc"], "seed must be a whole number >= 0, got 'abc'"),
    ("train", ["seed=-1"], "seed must be a whole number >= 0, got -1"),
    ("train", ["env.device=cuda"], "env.device=cuda needs CUDA"),
    ("train", ["env.device=tpu"], "unknown env.device 'tpu'; allowed: cpu, cuda"),
    ("train", ["agent=ddpg", "stage=eval"], "stage=eval needs a trained checkpoint"),
    ("train", ["stage=finetune", "snapshot=notes.txt"], "is not a checkpoint of this trainer"),
    ("train", ["run_dir=notes.txt"], "run_dir notes.txt is a file, not a directory"),
    ("train", ["run_dir=/proc/run"], "run_dir /proc/run cannot be written"),
    ("train", ["run_dir="], "run_dir must be a directory path, got ''"),
    ("train", ["preset.gamma=abc"], "preset.gamma must be a number, got 'abc'"),
    ("train", ["agent.alpha=abc"], "agent.alpha must be a number, got 'abc'"),
    ("train", ["preset.precision=fp16"], "unknown preset.precision 'fp16'; allowed: bf16, fp32"),
    ("train", ["agent.objective=text"], "unknown agent.objective 'text'; allowed: code, paper"),
    ("train", ["threads=0"], "threads must be a whole number >= 1 or null, got 0"),
    ("train", ["foo=1"], "Could not override 'foo'"),
    ("train", ["-m", "agent=ddpg,icm", "foo=1"], "Could not override 'foo'"),
    ("demo", ["seed=abc"], "seed must be a whole number >= 0, got 'abc'"),
    ("demo", ["frames_png=missing/f.png"], "the folder missing does not exist"),
    ("demo", ["foo=1"], "Could not override 'foo'"),
    ("listen", ["policy=greedy"], "unknown policy 'greedy'; allowed: scripted, random"),
    ("listen", ["seed=abc"], "seed must be a whole number >= 0, got 'abc'"),
    ("listen", ["out=missing/x"], "the folder missing does not exist"),
    ("listen", ["out=/proc/x"], "cannot be written"),
    ("listen", ["task=push_out_gold"], "unknown task 'push_out_gold'"),
    ("record", ["run=."], "is not a run directory"),
    ("record", ["foo=1"], "Could not override 'foo'"),
    ("report", ["root=."], "no finished runs"),
    ("report", ["bins=0"], "bins must be a whole number of at least 1, got 0"),
    ("report", ["foo=1"], "Could not override 'foo'"),
    ("study", ["root=notes.txt"], "root notes.txt is a file, not a directory"),
    ("study", ["seeds=0"], "seeds must be a whole number of at least 1, got 0"),
    ("study", ["jobs=0"], "jobs must be a whole number of at least 1, got 0"),
    ("study", ["agents=[rnd]"], "unknown agents ['rnd']"),
    ("study", ["foo=1"], "Could not override 'foo'"),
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
