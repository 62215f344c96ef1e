"""keep_freed_memory: large blocks freed by one step are reused by the next, with no new page faults."""

import subprocess
import sys

# Allocate, write and free a 40 MB tensor (above glibc's largest mmap threshold) 40 times; print the
# minor page faults of the last 20 (the heap settles within the first 20).
LOOP = r"""
import resource, sys, torch
if sys.argv[1] == "keep":
    from iscm_torchrl.trainer.allocator import keep_freed_memory
    assert keep_freed_memory()
for _ in range(20):
    torch.empty(10_000_000).fill_(1.0)
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(20):
    torch.empty(10_000_000).fill_(1.0)
print(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
"""


def _faults(mode: str) -> int:
    out = subprocess.run([sys.executable, "-c", LOOP, mode], capture_output=True, text=True, timeout=120, check=True)
    return int(out.stdout.strip().splitlines()[-1])


def test_freed_large_blocks_are_reused_without_page_faults():
    default, kept = _faults("default"), _faults("keep")
    # each 40 MB block mapped anew by default: ~9,800 small pages a time (~20 where the kernel's
    # transparent huge pages are "always"); kept: the heap's pages again
    assert default >= 20 * 10, default
    assert kept * 50 < default, (kept, default)


def test_the_train_command_keeps_freed_memory_before_it_runs(monkeypatch):
    from iscm_torchrl import train
    from iscm_torchrl.trainer import runner

    calls = []
    monkeypatch.setattr(train, "keep_freed_memory", lambda: calls.append("keep") or True)
    monkeypatch.setattr(runner, "run", lambda cfg: calls.append("run") or {})  # train imports it when it runs
    monkeypatch.setattr(sys, "argv", ["train", "agent=ddpg", "preset=smoke"])
    train.main()
    assert calls == ["keep", "run"]
