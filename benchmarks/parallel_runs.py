"""Two trainer runs on this machine's cores: one after another (all threads each) or side by side
(threads split between them), as the study can run them (``jobs=2``).

Usage: ``python benchmarks/parallel_runs.py [--frames 1000] [--agent ddpg] [--preset cpu]``.
Each run is ``python -m iscm_torchrl.train agent=<agent> preset=<preset>`` fine-tuning from scratch
for ``--frames`` frames (200 of them random) in a scratch directory; prints a table of the wall
times of the pair and the speed-up of running them side by side.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time

from _report import print_table


def command(run_dir: str, args, threads: int) -> list[str]:
    return [sys.executable, "-m", "iscm_torchrl.train", f"agent={args.agent}", f"preset={args.preset}",
            "progress=false", f"preset.finetune_frames={args.frames}", "preset.init_random_frames=200",
            f"preset.eval_every={args.frames}", f"threads={threads}", f"run_dir={run_dir}"]


def pair(args, side_by_side: bool) -> float:
    cores = os.cpu_count() or 1
    with tempfile.TemporaryDirectory() as tmp:
        cmds = [command(f"{tmp}/run{i}", args, cores // 2 if side_by_side else cores) for i in range(2)]
        t = time.perf_counter()
        if side_by_side:
            procs = [subprocess.Popen(c, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL) for c in cmds]
            codes = [p.wait() for p in procs]
        else:
            codes = [subprocess.call(c, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL) for c in cmds]
        if any(codes):
            raise SystemExit(f"a run failed: exit codes {codes}")
        return time.perf_counter() - t


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=1000)
    parser.add_argument("--agent", default="ddpg")
    parser.add_argument("--preset", default="cpu")
    args = parser.parse_args()
    cores = os.cpu_count() or 1
    after = pair(args, side_by_side=False)
    beside = pair(args, side_by_side=True)
    print_table(f"two runs of agent={args.agent} preset={args.preset}, {args.frames} frames each",
                ["two runs", "threads each", "wall time (s)", "speed-up"],
                [["one after another", str(cores), f"{after:.0f}", "1.00x"],
                 ["side by side", str(max(1, cores // 2)), f"{beside:.0f}", f"{after / beside:.2f}x"]])


if __name__ == "__main__":
    main()
