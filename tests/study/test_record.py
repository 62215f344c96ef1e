"""record: an MP4 of a trained policy's episode with the synthesised audio as its sound track."""

import subprocess
import sys
import tempfile
from pathlib import Path

import imageio_ffmpeg
import numpy as np
import pytest
import torch

PY = sys.executable
SR, FPS, STEP = 16000, 20, 800  # the audio's sample rate, the video's frames/s, samples a frame
FLOOR = 10 ** (-60 / 20)  # the microphone floor's RMS, full scale (-60 dBFS)


def decoded_audio(mp4) -> np.ndarray:
    """The MP4's sound track decoded by ffmpeg to mono PCM at 16 kHz, full scale."""
    pcm = subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-v", "error", "-i", str(mp4), "-f", "s16le", "-ac", "1",
                          "-ar", str(SR), "-"], capture_output=True, check=True).stdout
    return np.frombuffer(pcm, np.int16) / 32768.0


def onsets(y: np.ndarray, threshold: float, gap: int = 2000) -> list[int]:
    """The samples where |y| first exceeds ``threshold`` after ``gap`` samples below it."""
    loud = np.flatnonzero(np.abs(y) > threshold)
    return loud[np.diff(loud, prepend=-gap - 1) > gap].tolist()


def test_the_sound_track_is_the_audio_written_its_level_and_onsets():
    """write_mp4's AAC track decodes to the written audio: the same length, level within 0.2 dB,
    each click's onset within 1 ms, the waveform correlated > 0.99 (a silent or shifted track fails)."""
    from iscm_torchrl.study.video import write_mp4

    audio = np.zeros(SR)
    for at in (4000, 10400):  # two 1 kHz clicks decaying at 60 /s
        k = np.arange(SR - at) / SR
        audio[at:] += 0.5 * np.exp(-60 * k) * np.sin(2 * np.pi * 1000 * k)
    frames = [np.full((64, 64, 3), 10 * i, np.uint8) for i in range(FPS)]
    out = Path(tempfile.mkdtemp()) / "clicks.mp4"
    write_mp4(out, frames, torch.tensor(audio, dtype=torch.float32), SR, FPS)
    y = decoded_audio(out)
    assert len(y) == len(audio)
    level = 20 * np.log10(np.sqrt((y ** 2).mean()) / np.sqrt((audio ** 2).mean()))
    assert abs(level) < 0.2, level
    assert onsets(y, 0.05) == pytest.approx([4000, 10400], abs=16)
    assert np.corrcoef(y, audio)[0, 1] > 0.99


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
    # The sound track: one step's audio under each frame, the microphone's floor at least (not silence;
    # that the track is the audio written, level and onsets, is the test above's).
    y = decoded_audio(out)
    assert len(y) == steps * STEP
    assert np.sqrt((y ** 2).mean()) > 0.7 * FLOOR


def test_record_bad_input_is_one_line_and_exit_2(tmp_path):
    r = run("record", f"run={tmp_path}")
    assert r.returncode == 2 and "not a run directory" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    (tmp_path / "config.yaml").write_text("{}")
    r = run("record", f"run={tmp_path}", "stage=finetune_pr")
    assert r.returncode == 2 and "stages with their final networks" in r.stderr and "Traceback" not in r.stderr
    r = run("record", f"run={tmp_path}", "stage=best")
    assert r.returncode == 2 and "expected one of [pretrain, finetune_full" in r.stderr
    r = run("record", f"run={tmp_path}", "size=0")
    assert r.returncode == 2 and "size must be a whole number >= 16" in r.stderr
    r = run("record", f"run={tmp_path}", "size=100")
    assert r.returncode == 2 and "multiple of 8" in r.stderr
    r = run("record", f"run={tmp_path}", "task=push_out_glass")
    assert r.returncode == 2 and "unknown task" in r.stderr
