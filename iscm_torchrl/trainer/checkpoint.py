"""Checkpoints written atomically, with the random-number states a resumed run needs.

A checkpoint is ``<name>.pt`` (models, optimizer, target networks, counters, RNG states, the
replay buffer's length, write cursor and the transitions its n-step transform holds back), written
to a temporary file and renamed over the old one. The replay buffer itself lives on disk in
``<name>.replay/`` (TorchRL's ``LazyMemmapStorage``, see :func:`replay_dir`): each transition is
written there once, when it is added, so a checkpoint writes only the buffer's small metadata,
never its contents again. A resumed run maps the same files and takes the length and cursor of its
``.pt``: what was added after that checkpoint is ignored, and overwritten as the run goes on. That
is exact while the buffer holds every transition of the stage (no wrap-around: all presets but
``paper``'s pre-training).
"""

from __future__ import annotations

import os
import random
from pathlib import Path
from typing import Any

import numpy as np
import torch

__all__ = ["save_atomic", "load", "rng_state", "seed_all", "set_rng_state", "replay_dir", "write_text_atomic"]


def seed_all(seed: int) -> None:
    """Seed Python's, numpy's and torch's global generators (a stage's start)."""
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


def rng_state() -> dict[str, Any]:
    """Python, numpy and torch (CPU, CUDA) random states."""
    state = {"python": random.getstate(), "numpy": np.random.get_state(), "torch": torch.get_rng_state()}
    if torch.cuda.is_available():
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def set_rng_state(state: dict[str, Any]) -> None:
    random.setstate(state["python"])
    np.random.set_state(state["numpy"])
    torch.set_rng_state(state["torch"])
    if "cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])


def replay_dir(path: Path) -> Path:
    """The directory of checkpoint ``path``'s replay buffer (its storage under ``storage/``)."""
    return path.with_name(f"{path.stem}.replay")


def save_atomic(path: Path, state: dict[str, Any], replay_buffer=None) -> None:
    """Write ``state`` (and the replay buffer's metadata) as checkpoint ``path``, atomically."""
    path.parent.mkdir(parents=True, exist_ok=True)
    if replay_buffer is not None:
        replay_buffer.dumps(replay_dir(path))  # in place: the memory-mapped storage is only refreshed
        state = {**state, "replay": {"len": len(replay_buffer._storage), "writer": replay_buffer._writer.state_dict(),
                                     "n_step_pending": [t._buffer for t in _n_step(replay_buffer)]}}
    tmp = path.with_name(path.name + ".tmp")
    torch.save(state, tmp)
    os.replace(tmp, path)


def load(path: Path, replay_buffer=None) -> dict[str, Any]:
    """Read checkpoint ``path`` (and map ``replay_buffer`` onto its storage, at the saved length)."""
    state = torch.load(path, map_location="cpu", weights_only=False)
    if replay_buffer is not None and "replay" in state:
        replay_buffer.loads(replay_dir(path))
        replay_buffer._storage._len = state["replay"]["len"]
        replay_buffer._writer.load_state_dict(state["replay"]["writer"])
        for t, pending in zip(_n_step(replay_buffer), state["replay"].get("n_step_pending", [])):
            t._buffer = pending
    return state


def _n_step(replay_buffer) -> list:
    """The buffer's n-step transforms: each holds its last n transitions back (``_buffer``: TorchRL
    has no state API for it) until the next ones give their n-step returns."""
    from torchrl.envs import MultiStepTransform

    return [t for t in replay_buffer.transform if isinstance(t, MultiStepTransform)]


def write_text_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file renamed over it: a kill leaves the old file or the new."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)
