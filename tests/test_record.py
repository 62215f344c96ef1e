"""record: an MP4 of a trained policy's episode with the synthesised audio as its sound track."""

import subprocess
import sys

import imageio_ffmpeg
import numpy as np

PY = sys.executable


def run(module, *args, timeout=600):
    return subprocess.run([PY, "-m", f"iscm_torchrl.{module}", *args], capture_output=True, text=True, timeout=timeout)


def test_record_writes_video_with_audio_track(tmp_path):
    run_dir = tmp_path / "run"
    r = run("train", "agent=ddpg", "preset=smoke", "progress=false", f"run_dir={run_dir}")
    assert r.returncode == 0, r.stderr[-2000:]
    out = tmp_path / "ep.mp4"
    r = run("record", f"run={run_dir}", "stage=finetune_scratch", "task=push_out_three", f"out={out}", "size=112")
    assert r.returncode == 0, r.stderr[-2000:]
    frames = imageio_ffmpeg.read_frames(str(out))
    meta = next(frames)
    assert meta["audio_codec"] == "aac" and meta["size"] == (3 * 112, 112) and meta["fps"] == 20
    images = [np.frombuffer(f, dtype=np.uint8) for f in frames]
    steps = int(r.stdout.split(" frames")[0].rsplit(" ", 1)[-1])
    assert len(images) == steps and 1 <= steps <= 50
    assert images[0].std() > 10  # the frames show a scene, not a blank


def test_record_bad_input_is_one_line_and_exit_2(tmp_path):
    r = run("record", f"run={tmp_path}")
    assert r.returncode == 2 and "not a run directory" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    (tmp_path / "config.yaml").write_text("{}")
    r = run("record", f"run={tmp_path}", "stage=finetune_pr")
    assert r.returncode == 2 and "stages with their final networks" in r.stderr and "Traceback" not in r.stderr
    r = run("record", f"run={tmp_path}", "stage=best")
    assert r.returncode == 2 and "expected one of [pretrain, finetune_full" in r.stderr
    r = run("record", f"run={tmp_path}", "size=0")
    assert r.returncode == 2 and "size must be a whole number of at least 16" in r.stderr
    r = run("record", f"run={tmp_path}", "size=100")
    assert r.returncode == 2 and "multiple of 8" in r.stderr
    r = run("record", f"run={tmp_path}", "task=push_out_glass")
    assert r.returncode == 2 and "unknown task" in r.stderr
