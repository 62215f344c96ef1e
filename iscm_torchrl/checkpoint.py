"""Checkpoints written atomically, with the random-number states a resumed run needs.

A checkpoint is ``<name>.pt`` (models, optimizer, target networks, counters, RNG states, the log
step) beside the replay buffer dumped to ``<name>.rb<frames>/``. The buffer is dumped first under
a new name, then the ``.pt`` is written to a temporary file and renamed over the old one, then
older buffer dumps are deleted: a kill at any point leaves a complete previous checkpoint.
"""

from __future__ import annotations

import os
import random
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import torch

__all__ = ["save_atomic", "load", "rng_state", "set_rng_state", "buffer_dir"]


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


def buffer_dir(path: Path, frames: int) -> Path:
    """Where the replay buffer of checkpoint ``path`` at ``frames`` frames is dumped."""
    return path.with_name(f"{path.stem}.rb{frames}")


def save_atomic(path: Path, state: dict[str, Any], replay_buffer=None) -> None:
    """Write ``state`` (and the replay buffer) as checkpoint ``path``, atomically."""
    path.parent.mkdir(parents=True, exist_ok=True)
    if replay_buffer is not None:
        rb_dir = buffer_dir(path, state["frames"])
        tmp_dir = rb_dir.with_name(rb_dir.name + ".tmp")
        shutil.rmtree(tmp_dir, ignore_errors=True)
        replay_buffer.dumps(tmp_dir)
        shutil.rmtree(rb_dir, ignore_errors=True)
        os.replace(tmp_dir, rb_dir)
        state = {**state, "replay_buffer_dir": rb_dir.name}
    tmp = path.with_name(path.name + ".tmp")
    torch.save(state, tmp)
    os.replace(tmp, path)
    for old in path.parent.glob(f"{path.stem}.rb*"):
        if old.name != state.get("replay_buffer_dir"):
            shutil.rmtree(old, ignore_errors=True)


def load(path: Path, replay_buffer=None) -> dict[str, Any]:
    """Read checkpoint ``path`` (and fill ``replay_buffer`` from its dump)."""
    state = torch.load(path, map_location="cpu", weights_only=False)
    if replay_buffer is not None and state.get("replay_buffer_dir"):
        replay_buffer.loads(path.with_name(state["replay_buffer_dir"]))
    return state
