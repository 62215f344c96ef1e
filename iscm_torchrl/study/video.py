"""An episode of a trained policy as an MP4 whose sound track is the synthesised impact audio.

``python -m iscm_torchrl.record run=runs/study/study/iscm/seed0`` loads the run's fine-tuned policy
(``stage=finetune_pr`` by default; ``finetune_full``, ``finetune_scratch``, or ``pretrain`` for the
curiosity policy), runs ``episodes`` deterministic episodes on the run's fine-tuning task (or
``task=``) with sound on, and writes ``<run>/episode.mp4`` (or ``out=``): per control step one
video frame, left to right

- the agent's 84x84 camera, upscaled (what the policy sees; sound never reaches it),
- a third-person view (the task's render camera),
- the spectrogram of the last ``spectrogram_steps`` steps scrolling right to left (low
  frequencies at the bottom, the newest step at the right edge),

at the control frequency (20 frames/s), with each step's audio under its frame (the audio of a
step is the sound of the motion that led to the frame shown). ffmpeg is imageio-ffmpeg's bundled one.
"""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf

from iscm_torchrl.configs.upgrade import upgrade
from iscm_torchrl.trainer.build import env_kwargs, load_acting_policy, task_config
from iscm_torchrl.trainer.config_check import ConfigError, check_output_file
from iscm_torchrl.trainer.stage import STAGE_NAMES

if TYPE_CHECKING:  # for the annotations only: tensordict loads torch's compiler stack (2 s)
    from tensordict import TensorDictBase


def spectrogram_panel(spectrograms: torch.Tensor, size: int) -> np.ndarray:
    """Steps' spectrograms [K, F, T] in [-1, 1] side by side as an RGB image [size, size, 3] (uint8,
    magma colour map, low frequencies at the bottom)."""
    from matplotlib import colormaps

    strip = torch.cat(list(spectrograms), dim=-1).flip(0)[None, None]  # [1, 1, F, K * T]
    strip = torch.nn.functional.interpolate(strip, size=(size, size), mode="nearest")[0, 0]
    rgb = colormaps["magma"](((strip.cpu().numpy() + 1) / 2).clip(0, 1))[..., :3]
    return (rgb * 255).round().astype(np.uint8)


def upscale(image: torch.Tensor, size: int) -> np.ndarray:
    """An image [3, H, W] (uint8) resized to [size, size, 3] (nearest: the agent's pixels stay pixels)."""
    out = torch.nn.functional.interpolate(image[None].float(), size=(size, size), mode="nearest")[0]
    return out.permute(1, 2, 0).round().to(torch.uint8).cpu().numpy()


def policy_checkpoint(run: Path, stage: str) -> Path:
    """The final checkpoint of ``run``'s ``stage``; FileNotFoundError naming the finished stages."""
    path = run / "checkpoints" / f"{stage}_final.pt"
    if not path.exists():
        done = [s for s in STAGE_NAMES if (run / "checkpoints" / f"{s}_final.pt").exists()]
        raise FileNotFoundError(f"{path} does not exist; stages with their final networks in {run}: "
                                f"{', '.join(done) or 'none'} (a run rebuilt from its export has pre-training's only)")
    return path


def rollout(env, policy, episodes: int) -> tuple[TensorDictBase, list[torch.Tensor]]:
    """Deterministic episodes: each step's ``next`` entries stacked [T] (all episodes), and the
    render camera's image [H, W, 3] after each step."""
    from torchrl.envs.utils import ExplorationType, set_exploration_type, step_mdp

    views, steps = [], []
    keys = ("pixels", "spectrogram", "audio", "sound_event", "success")
    with set_exploration_type(ExplorationType.DETERMINISTIC), torch.no_grad():
        for _ in range(episodes):
            td = env.reset()
            for _ in range(env.max_episode_steps):
                td = env.step(policy(td))
                views.append(env.base_env.maniskill_env.render()[0])
                steps.append(td["next"].select(*keys)[0])
                if td["next", "done"].any():
                    break
                td = step_mdp(td)
    return torch.stack(steps), views


def video_frames(steps: TensorDictBase, views: list[torch.Tensor], size: int,
                 spectrogram_steps: int) -> list[np.ndarray]:
    """One RGB frame [size, 3 * size, 3] a step: agent camera | render camera | spectrogram history."""
    spec = steps["spectrogram"][:, -1]  # [T, F, F]: each step's own, the newest of the stack
    history = torch.cat([torch.full((spectrogram_steps - 1, *spec.shape[1:]), -1.0), spec])
    return [np.concatenate([upscale(steps["pixels"][t, -3:], size),
                            upscale(torch.as_tensor(views[t]).permute(2, 0, 1), size),
                            spectrogram_panel(history[t:t + spectrogram_steps], size)], axis=1)
            for t in range(len(steps))]


def write_mp4(path: Path, frames: list[np.ndarray], audio: torch.Tensor, sample_rate: int, fps: int) -> None:
    """H.264 video of ``frames`` at ``fps`` with mono ``audio`` [samples] (full scale) as AAC."""
    import imageio_ffmpeg

    from iscm_torchrl.media import write_wav

    path.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        wav = str(Path(tmp) / "audio.wav")
        write_wav(wav, audio, sample_rate)
        height, width = frames[0].shape[:2]
        writer = imageio_ffmpeg.write_frames(str(path), (width, height), fps=fps, audio_path=wav, audio_codec="aac",
                                             macro_block_size=8, ffmpeg_log_level="error",
                                             output_params=["-shortest"])
        writer.send(None)
        for frame in frames:
            writer.send(np.ascontiguousarray(frame))
        writer.close()


def record(run: Path, stage: str, task: DictConfig | None, seed: int, episodes: int, out: Path, size: int,
           spectrogram_steps: int) -> dict[str, float]:
    """Write the MP4; returns its number of frames, seconds, steps with sound and successes."""
    from iscm_torchrl.envs import make_env
    from iscm_torchrl.transforms import ImpactAudio

    run_cfg = upgrade(OmegaConf.load(run / "config.yaml"))
    task = task_config(run_cfg.finetune_task) if task is None else task
    env = make_env(task.env_id, sound=True, seed=seed, render_mode="rgb_array", **env_kwargs(run_cfg, task))
    policy = load_acting_policy(policy_checkpoint(run, stage), run_cfg.preset, env)
    torch.manual_seed(seed)
    steps, views = rollout(env, policy, episodes)
    sample_rate = next(t for t in env.transform if isinstance(t, ImpactAudio)).sample_rate
    fps = env.base_env.maniskill_env.control_freq
    write_mp4(out, video_frames(steps, views, size, spectrogram_steps), steps["audio"].reshape(-1), sample_rate, fps)
    env.close()
    return {"frames": len(steps), "seconds": len(steps) / fps,
            "steps_with_sound": int(steps["sound_event"][:, -1].sum()), "successes": int(steps["success"].sum())}


def run_record(cfg: DictConfig) -> None:
    """``python -m iscm_torchrl.record``: check ``cfg`` (configs/record.yaml; a bad value raises
    ConfigError naming it; the ranges, hydra_command's), then run and print what was done."""
    run = Path(cfg.run) if cfg.run else None
    if run is None or not (run / "config.yaml").exists():
        raise ConfigError(f"run={cfg.run} is not a run directory (no config.yaml); pass run=<dir> of a trainer run")
    if cfg.size % 8:  # the H.264 encoder's macro blocks
        raise ConfigError(f"size must be a multiple of 8, got {cfg.size}")
    try:
        policy_checkpoint(run, cfg.stage)
    except FileNotFoundError as e:
        raise ConfigError(str(e)) from None
    out = Path(cfg.out) if cfg.out else run / "episode.mp4"
    check_output_file(out, "out", make_folder=True)
    stats = record(run, cfg.stage, cfg.get("task"), cfg.seed, cfg.episodes, out, cfg.size, cfg.spectrogram_steps)
    print(f"{out}: {stats['frames']} frames ({stats['seconds']:.1f} s), {stats['steps_with_sound']} steps with "
          f"sound, {stats['successes']} successes")
