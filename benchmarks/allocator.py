"""The update with glibc's default allocator settings against :func:`~iscm_torchrl.trainer.allocator.keep_freed_memory`.

Usage: ``python benchmarks/allocator.py [--updates 20] [--threads 1] [--repeats 2]``.

Each row is measured in a fresh process (the allocator's settings hold for a whole process), with
the cpu preset's networks and batch (lite encoder, 1024-wide MLPs, batch 128) at the study's one
thread: the fine-tuning update (encoder frozen) and ISCM's pre-training update, each once with the
default settings and once with freed memory kept. Columns: seconds an update, the process's system
(kernel) CPU seconds and minor page faults per update, and each row's speed over its default row.
Processes of the two settings alternate, ``--repeats`` times, and each row keeps its best.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

from omegaconf import OmegaConf

from iscm_torchrl.trainer.config_check import CONFIG_DIR

from _report import print_table

WORKER = r"""
import json, resource, sys, time
import torch
sys.path.insert(0, {bench!r})
keep, agent, updates, threads = {keep}, {agent!r}, {updates}, {threads}
encoder, hidden, batch_size, radam = {encoder!r}, {hidden}, {batch_size}, {radam!r}
if keep:
    from iscm_torchrl.trainer.allocator import keep_freed_memory
    assert keep_freed_memory(), "mallopt refused"
from update import A, WARMUP, make_batch
from iscm_torchrl.networks import make_agent_modules
from iscm_torchrl.objectives import CuriosityDDPG, ISCMLoss
torch.set_num_threads(threads)
torch.manual_seed(0)
modules = make_agent_modules(A, encoder, hidden=hidden)
if agent == "finetune":
    update = CuriosityDDPG(modules, None, stage="finetune", precision="fp32", radam=radam)
else:
    update = CuriosityDDPG(modules, ISCMLoss(modules.feature_dim, A, hidden=hidden), precision="fp32", radam=radam)
batch = make_batch(batch_size)
for _ in range(WARMUP):
    update(batch)
before, t = resource.getrusage(resource.RUSAGE_SELF), time.perf_counter()
for _ in range(updates):
    update(batch)
seconds, after = time.perf_counter() - t, resource.getrusage(resource.RUSAGE_SELF)
print(json.dumps({{"s": seconds / updates, "sys": (after.ru_stime - before.ru_stime) / updates,
                  "faults": (after.ru_minflt - before.ru_minflt) / updates}}))
"""


def measure(keep: bool, agent: str, updates: int, threads: int) -> dict:
    """One process's seconds, system seconds and minor page faults an update."""
    cpu = OmegaConf.load(CONFIG_DIR / "preset" / "cpu.yaml")
    code = WORKER.format(bench=str(Path(__file__).resolve().parent), keep=keep, agent=agent, updates=updates,
                         threads=threads, encoder=cpu.encoder, hidden=cpu.hidden, batch_size=cpu.batch_size,
                         radam=cpu.radam)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    if out.returncode != 0:
        raise SystemExit(f"the measuring process failed:\n{out.stderr}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--updates", type=int, default=20)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--repeats", type=int, default=2)
    args = parser.parse_args()
    rows = []
    for agent, label in (("finetune", "fine-tuning (encoder frozen)"), ("iscm", "ISCM pre-training")):
        best: dict[bool, dict] = {}
        for _ in range(args.repeats):
            for keep in (False, True):
                m = measure(keep, agent, args.updates, args.threads)
                if keep not in best or m["s"] < best[keep]["s"]:
                    best[keep] = m
        for keep in (False, True):
            m = best[keep]
            rows.append([f"{label}, {'freed memory kept' if keep else 'glibc default'}", f"{1000 * m['s']:.0f}",
                         f"{1000 * m['sys']:.0f}", f"{m['faults']:,.0f}", f"{best[False]['s'] / m['s']:.2f}x"])
    print_table(f"cpu preset networks and batch, fp32, {args.threads} thread(s), best of {args.repeats} x "
                f"{args.updates} updates, one process a measurement",
                ["update", "ms/update", "system ms/update", "minor faults/update", "vs default"], rows)


if __name__ == "__main__":
    main()
