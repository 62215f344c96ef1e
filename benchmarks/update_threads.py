"""The cpu preset's update on this machine's cores: one process on every thread, one on one thread,
and two processes side by side on one thread each (as the study runs its stages, ``jobs=2``).

Usage: ``python benchmarks/update_threads.py [--updates 8] [--repeats 3] [--batch 128] [--hidden 1024]
[--matmul-size 2048]`` (the defaults: the cpu preset's batch and networks). Rows: the pre-training
update (ISCM+DDPG) and the fine-tuning update (frozen encoder, compiled as the preset does), each
way; per row the time of one update in one process, the machine's time per update (side by side:
the pair's time over two), its GFLOP/s (torch's flop registry, as ``benchmarks/update.py``) and that
rate as a fraction of the matrix-product rate on every thread in the update's precision, measured in the same run (the
best of ``--repeats`` timings before the runs and as many after; the target of issue 36 is 60%).
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import torch
from omegaconf import OmegaConf
from update import WARMUP, A, _rate, make_batch, matmul_rate, update_flops

from iscm_torchrl.networks import make_agent_modules
from iscm_torchrl.objectives import CuriosityDDPG, ISCMLoss
from iscm_torchrl.trainer.allocator import keep_freed_memory
from iscm_torchrl.trainer.build import resolve_precision
from iscm_torchrl.trainer.config_check import CONFIG_DIR

from _report import print_table


def _together(barrier: str | None, parties: int, tag: str) -> None:
    """Wait until ``parties`` processes have reached ``tag`` (files in the folder ``barrier``)."""
    if barrier is None:
        return
    Path(barrier, f"{tag}.{os.getpid()}").touch()
    while len(list(Path(barrier).glob(f"{tag}.*"))) < parties:
        time.sleep(0.01)


def measure(updates: int, repeats: int, batch_size: int, hidden: int, barrier: str | None = None,
            parties: int = 1) -> dict[str, float]:
    """In this process: ms of the pre-training and the fine-tuning update (best of ``repeats``), their
    FLOPs. With ``barrier``, each timing starts when all ``parties`` processes are ready for it, so the
    side-by-side timings overlap."""
    keep_freed_memory()
    cpu = OmegaConf.load(CONFIG_DIR / "preset" / "cpu.yaml")
    batch = make_batch(batch_size)
    torch.manual_seed(0)
    modules = make_agent_modules(A, cpu.encoder, hidden=hidden)
    curiosity = ISCMLoss(modules.feature_dim, A, hidden=hidden)
    out = {}
    for stage, cur in (("pretrain", curiosity), ("finetune", None)):
        def make(compiled: bool) -> CuriosityDDPG:
            return CuriosityDDPG(*copy.deepcopy((modules, cur)), stage=stage, radam=cpu.radam,
                                 precision=resolve_precision(cpu.precision, "cpu"), compile_frozen_encoder=compiled)

        compiled = stage == "finetune" and cpu.compile_frozen_encoder
        update = make(compiled)  # as the preset trains
        for _ in range(WARMUP):
            update(batch)
        rates = []
        for i in range(repeats):
            _together(barrier, parties, f"{stage}{i}")
            rates.append(_rate(update, batch, updates))
        out[f"{stage}_ms"] = 1000 / max(rates)
        # a dispatch mode cannot count inside a compiled graph: there, an eager update's FLOPs (the same work)
        out[f"{stage}_flop"] = update_flops(make(False) if compiled else update, batch)
    return out


def _child(threads: int, args, barrier: str | None = None, parties: int = 1) -> subprocess.Popen:
    code = (f"import json, sys, torch; sys.path.insert(0, {str(Path(__file__).parent)!r}); "
            f"torch.set_num_threads({threads}); from update_threads import measure; "
            f"print(json.dumps(measure({args.updates}, {args.repeats}, {args.batch}, {args.hidden}, "
            f"{barrier!r}, {parties})))")
    return subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)


def _result(proc: subprocess.Popen) -> dict[str, float]:
    out, _ = proc.communicate()
    if proc.returncode:
        raise SystemExit(f"a measuring process failed (exit code {proc.returncode})")
    return json.loads(out.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--updates", type=int, default=8)
    parser.add_argument("--repeats", type=int, default=3)
    cpu = OmegaConf.load(CONFIG_DIR / "preset" / "cpu.yaml")
    parser.add_argument("--batch", type=int, default=cpu.batch_size)
    parser.add_argument("--hidden", type=int, default=cpu.hidden)
    parser.add_argument("--matmul-size", type=int, default=2048)
    args = parser.parse_args()
    cores = os.cpu_count() or 1
    precision = resolve_precision(cpu.precision, "cpu")  # fp32 where the CPU lacks bf16
    dtype = torch.bfloat16 if precision == "bf16" else torch.float32
    matmul = [matmul_rate(dtype, "cpu", args.matmul_size) for _ in range(args.repeats)]
    every = _result(_child(cores, args))
    one = _result(_child(1, args))
    with tempfile.TemporaryDirectory() as barrier:
        pair = [_result(p) for p in [_child(1, args, barrier, 2) for _ in range(2)]]
    # timed again after the runs, the best of both taken: the machine's rate moves within minutes
    peak = max(matmul + [matmul_rate(dtype, "cpu", args.matmul_size) for _ in range(args.repeats)])
    rows = []
    for stage, label in (("pretrain", "pre-training (ISCM+DDPG)"), ("finetune", "fine-tuning (frozen encoder)")):
        side = max(pair, key=lambda r: r[f"{stage}_ms"])  # the slower of the pair: its time for two updates
        for way, run, machine_ms in ((f"one process, {cores} threads", every, every[f"{stage}_ms"]),
                                     ("one process, 1 thread", one, one[f"{stage}_ms"]),
                                     ("two side by side, 1 thread each", side, side[f"{stage}_ms"] / 2)):
            ms, flop = run[f"{stage}_ms"], run[f"{stage}_flop"]  # each process counts its own update's FLOPs
            rate = flop / 1e9 / (machine_ms / 1000)
            rows.append([label, way, f"{ms:.1f}", f"{machine_ms:.1f}", f"{flop / 1e9:.2f}", f"{rate:.1f}",
                         f"{rate / peak:.0%}"])
    print_table(f"cpu preset updates ({precision}), batch {args.batch}, hidden {args.hidden}, "
                f"best of {args.repeats} x {args.updates}; {precision} matmul {args.matmul_size}x{args.matmul_size} on "
                f"{cores} threads {peak:.0f} GFLOP/s",
                ["update", "run", "ms/update", "machine ms/update", "GFLOP/update", "GFLOP/s", "of matmul rate"], rows,
                numeric_from=2)


if __name__ == "__main__":
    main()
