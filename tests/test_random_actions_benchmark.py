"""The exploration scripts of benchmarks/ run as docs/results_notes.md writes them, their tables
read back: against what the arm can do, and against the notes' rows."""

import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_random_actions_benchmark_prints_impacts_and_speeds_within_the_limits():
    r = subprocess.run([sys.executable, "benchmarks/random_actions.py", "--episodes", "2", "--hold", "5"],
                       cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    (row,) = [line for line in r.stdout.splitlines() if line.startswith("| PushOutThree-v1")]
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[1:3] == ["5", "2"]  # hold, episodes
    impacts = float(cells[3].split()[0])
    top_tool, top_joint = float(cells[-2]), float(cells[-1])
    assert impacts >= 0 and re.fullmatch(r"-?\d+\.\d\d \[.*\]", cells[4])
    # The actuators' no-load speeds (3.4-3.5 rad/s) bound the joints; the tool stays under 3 m/s.
    assert 0.5 < top_tool < 3.0 and 1.0 < top_joint < 3.5 * 1.15


def test_pretrain_exploration_rows_are_the_notes_rows():
    """benchmarks/pretrain_exploration.py on the committed runs prints the rows that
    docs/results_notes.md's tables on the fixed arm hold (so the tables are what the logs say)."""
    notes = (ROOT / "docs" / "results_notes.md").read_text()
    # the remedies' runs: results/arm_remedies/<the override>/<agent>/seed<k>, labelled by the override
    remedies = [(str(d.relative_to(ROOT)), d.name) for d in sorted((ROOT / "results" / "arm_remedies").glob("*"))]
    for root, label in (("results/study", "before"), ("results/arm_explore", "after"), *remedies):
        r = subprocess.run([sys.executable, "benchmarks/pretrain_exploration.py", root, label], cwd=ROOT,
                           capture_output=True, text=True, timeout=120)
        assert r.returncode == 0, r.stderr[-2000:]
        rows = r.stdout.strip().splitlines()
        assert rows and all(row in notes.splitlines() for row in rows), rows
