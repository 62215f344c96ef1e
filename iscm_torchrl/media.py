"""Picture and sound files of an episode: WAV audio, a strip of camera frames, frames over their
spectrograms (the commands ``demo`` and ``listen`` and the study's video write them)."""

from __future__ import annotations

import wave

import numpy as np
import torch


def write_wav(path: str, audio: torch.Tensor, sample_rate: int) -> None:
    """Write mono audio [T] in full-scale units as 16-bit PCM (clipped to [-1, 1])."""
    pcm = (audio.clamp(-1, 1) * 32767).round().to(torch.int16).cpu().numpy()
    with wave.open(path, "wb") as f:
        f.setnchannels(1)
        f.setsampwidth(2)
        f.setframerate(sample_rate)
        f.writeframes(pcm.tobytes())


def frames_and_spectrograms(pixels: torch.Tensor, spectrograms: torch.Tensor) -> np.ndarray:
    """An image [2H, T*W, 3] (uint8): frames [T, 3, H, W] over spectrograms [T, 1, F, F] in [-1, 1]."""
    h, w = pixels.shape[-2:]
    spec = torch.nn.functional.interpolate(spectrograms.flip(-2), size=(h, w), mode="nearest")
    spec = ((spec + 1) * 127.5).to(torch.uint8).expand(-1, 3, -1, -1)
    grid = torch.cat([pixels, spec], dim=-2)  # [T, 3, 2H, W]
    return grid.permute(2, 0, 3, 1).reshape(2 * h, -1, 3).cpu().numpy()


def save_frame_strip(pixels: torch.Tensor, path: str, every: int = 2) -> None:
    """Write frames [T, 3 * k, H, W] (uint8) as one PNG row, every ``every``-th frame.

    ``pixels`` may be frame stacks (``make_env``'s ``CatFrames`` gives 3 * k channels, oldest frame
    first): each step's newest RGB frame, its last 3 channels, is drawn.
    """
    import imageio.v2 as imageio

    strip = torch.cat(list(pixels[::every, -3:].permute(0, 2, 3, 1)), dim=1)
    imageio.imwrite(path, strip.cpu().numpy().astype(np.uint8))
