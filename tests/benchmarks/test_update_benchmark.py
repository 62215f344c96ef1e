"""benchmarks/update.py at toy sizes: its FLOP count is torch's flop registry's, its rates and fractions
are what its own columns say, and the profile names ATen kernels."""

import re
import subprocess
import sys
from pathlib import Path

import pytest
import torch

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "benchmarks"))

from update import FlopCount  # noqa: E402 (benchmarks/ must be on sys.path first)


def test_flop_count_is_two_mnk_for_a_matrix_product_and_counts_backward():
    a, b = torch.randn(64, 32, requires_grad=True), torch.randn(32, 16)
    with FlopCount() as counter:
        torch.mm(a, b)
    assert counter.total == 2 * 64 * 32 * 16
    with FlopCount() as counter:
        torch.mm(a, b).sum().backward()  # the forward product and the gradient of a: 2 mnk each
    assert counter.total == 2 * 2 * 64 * 32 * 16


def _table(lines, first):
    start = next(i for i, line in enumerate(lines) if line.startswith(first))
    rows = []
    for line in lines[start + 2:]:
        if not line.startswith("|"):
            break
        rows.append([c.strip() for c in line.strip("|").split("|")])
    return rows


def test_update_benchmark_rows_read_back():
    r = subprocess.run([sys.executable, "benchmarks/update.py", "--batch", "8", "--hidden", "32", "--updates", "1",
                        "--repeats", "1", "--matmul-size", "512"],
                       cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    lines = r.stdout.splitlines()
    peak = {p: float(v) for p, v in re.findall(r"(fp32|bf16) (\d+) GFLOP/s", lines[0])}
    assert "fp32" in peak and set(peak) <= {"fp32", "bf16"} and all(v > 0 for v in peak.values())
    rows = _table(lines, "| update |")
    assert len(rows) >= 10 and {row[0].split(", ")[-1] for row in rows} == {"ISCM+DDPG", "ICM+DDPG", "fine-tuning"}
    assert any(row[0].startswith("cpu preset, frozen encoder compiled") for row in rows)
    for name, per_s, _ms, gflop, gflops, fraction, _ in rows:
        assert float(gflop) > 0
        # (GFLOP/update is printed to 0.1, GFLOP/s to 1)
        assert float(gflops) == pytest.approx(float(gflop) * float(per_s), abs=0.05 * float(per_s) + 0.5), name
        share, precision = re.fullmatch(r"(\d+)% of (fp32|bf16)", fraction).groups()
        assert int(share) == pytest.approx(100 * float(gflops) / peak[precision], abs=1 + 100 / peak[precision]), name
    kernels = _table(lines, "| kernel |")
    assert len(kernels) == 10 and all(k[0].startswith("aten::") for k in kernels)
    assert sum(int(k[3].rstrip("%")) for k in kernels) <= 100 + len(kernels)  # rounded shares of one total
    # the update's products timed alone: sorted by time, their rates and fractions what their columns say
    products = _table(lines, "| product |")
    assert 1 <= len(products) <= 10
    times = [float(p[2]) for p in products]
    assert times == sorted(times, reverse=True) and all(int(p[1]) >= 1 for p in products)
    for name, _, _, gflops, fraction in products:
        assert re.fullmatch(r"(add)?mm \d+x\d+ @ \d+x\d+( \(transposed\))?", name), name
        share, precision = re.fullmatch(r"(\d+)% of (fp32|bf16)", fraction).groups()
        assert int(share) == pytest.approx(100 * float(gflops) / peak[precision], abs=1 + 100 / peak[precision]), name
    total = re.search(r"all (\d+) shapes, (\d+) calls: ([\d.]+) GFLOP in ([\d.]+) ms timed alone, (\d+) GFLOP/s",
                      next(line for line in lines if "timed alone" in line))
    shapes, calls, gflop, ms, rate = (float(g) for g in total.groups())
    assert shapes >= len(products) and calls >= shapes
    # (GFLOP printed to 0.01, ms to 0.1, the rate to 1)
    assert (gflop - 0.005) / (ms + 0.05) * 1000 - 0.5 <= rate <= (gflop + 0.005) / (ms - 0.05) * 1000 + 0.5



def test_update_threads_benchmark_rows_read_back():
    r = subprocess.run([sys.executable, "benchmarks/update_threads.py", "--batch", "8", "--hidden", "32", "--updates",
                        "1", "--repeats", "1", "--matmul-size", "256"], cwd=ROOT, capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    lines = r.stdout.splitlines()
    precision, peak = re.search(r"(fp32|bf16) matmul 256x256 on \d+ threads (\d+) GFLOP/s", lines[0]).groups()
    rows = _table(lines, "| update |")
    assert [row[1].split(",")[0] for row in rows] == ["one process", "one process", "two side by side"] * 2
    for _update, run, ms, machine_ms, gflop, gflops, fraction in rows:
        # side by side, the machine makes two updates in the pair's time
        assert float(machine_ms) == pytest.approx(float(ms) / (2 if run.startswith("two") else 1), abs=0.06), run
        assert float(gflops) == pytest.approx(float(gflop) / float(machine_ms) * 1000, rel=0.05, abs=0.1), run
        # (the rate printed to 0.1 GFLOP/s, the matmul's to 1: under load a toy matmul is a few GFLOP/s)
        low, high = (100 * (float(gflops) + d) / (float(peak) - d * 10) for d in (-0.05, 0.05))
        assert low - 1 <= int(fraction.rstrip("%")) <= high + 1, run
    # each process counted its own update's FLOPs: the same update whatever its threads, then fine-tuning's
    assert rows[0][4] == rows[1][4] == rows[2][4] != rows[3][4] == rows[4][4] == rows[5][4]
