"""Where a result came from: the code's commit and the machine, for run directories and reports."""

from __future__ import annotations

import functools
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import torch

from iscm_torchrl.trainer.checkpoint import write_text_atomic

_REPO = Path(__file__).resolve().parents[2]


@functools.cache
def commit() -> str:
    """The git commit of this checkout (``<sha>``, with ``-dirty`` if files differ from it: changed,
    or new and not ignored), or
    ``unknown`` outside a git checkout. Read once per process: a long process (a multirun) runs
    the code it loaded at its start, whatever the checkout holds later."""
    try:
        sha = subprocess.run(["git", "rev-parse", "HEAD"], cwd=_REPO, capture_output=True, text=True,
                             check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain"], cwd=_REPO,
                               capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return sha + ("-dirty" if dirty else "")


def machine() -> str:
    """One line: CPU model, cores, memory, GPU (if any), torch version and threads."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    memory = ""
    if hasattr(os, "sysconf") and "SC_PHYS_PAGES" in os.sysconf_names:
        memory = f", {os.sysconf('SC_PHYS_PAGES') * os.sysconf('SC_PAGE_SIZE') / 2**30:.0f} GiB"
    gpu = f", GPU {torch.cuda.get_device_name(0)}" if torch.cuda.is_available() else ", no GPU"
    return (f"{cpu}, {os.cpu_count()} cores{memory}{gpu}; torch {torch.__version__}, "
            f"{torch.get_num_threads()} threads")


def record_start(path: Path) -> None:
    """Append this start (time, commit, machine, command line) to a run's ``provenance.json``:
    a resumed run lists every start, so a result names all the code that made it."""
    starts = json.loads(path.read_text()) if path.exists() else []
    starts.append({"started": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "commit": commit(), "machine": machine(),
                   "argv": sys.argv[1:]})
    write_text_atomic(path, json.dumps(starts, indent=2))
