"""The exploration scripts of benchmarks/ run as docs/results_notes.md writes them, their tables
read back: against what the arm can do, and against the notes' rows."""

import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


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
    # The default scene's URDF speeds (6.5 rad/s) bound the joints (PhysX lets a contact push one up
    # to 15% past); the tool stays under 0.87 m times that (tests/tasks/test_robot.py).
    assert 0.5 < top_tool < 0.87 * 6.5 and 1.0 < top_joint < 6.5 * 1.15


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


def test_actor_saturation_benchmark_rows_read_back():
    """benchmarks/actor_saturation.py, shortened: one row an optimizer, the agreement a fraction of at
    least one half (the majority sign), the first updates' outputs small, no saturation in 3 updates."""
    r = subprocess.run([sys.executable, "benchmarks/actor_saturation.py", "--updates", "3"], cwd=ROOT,
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    rows = [[c.strip() for c in line.strip("|").split("|")] for line in r.stdout.splitlines()
            if line.startswith(("| RAdam", "| Adam"))]
    assert [(row[0], row[1]) for row in rows] == [("RAdam", "0.0001"), ("Adam", "0.0001"), ("RAdam", "0.001"),
                                                   ("RAdam", "1e-05")]
    for row in rows:
        assert 0.5 <= float(row[2]) <= 1.0 and 0.0 < float(row[3]) < 0.5
        assert row[4:6] == ["-", "-"] and float(row[6]) >= 0 and row[7] == "> 3"
    assert float(rows[1][6]) > float(rows[0][6])  # Adam's first steps are lr-sized, RAdam's far smaller
    assert len({row[2] for row in rows}) == 1  # the same first batch and critic for every optimizer


def test_task_calibration_table_is_the_committed_runs_and_the_script_runs():
    """docs/results_notes.md's calibration table is results/calibration/random_actions.json's numbers
    as the script prints them; one episode of a row runs and prints a row in range."""
    import json

    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        from task_calibration import ROWS, TASKS, table_rows
    finally:
        sys.path.remove(str(ROOT / "benchmarks"))
    data = json.loads((ROOT / "results" / "calibration" / "random_actions.json").read_text())
    assert [r["name"] for r in data["rows"]] == [r.name for r in ROWS]
    assert len(data["results"]) == len(ROWS) * len(TASKS) and all(r["episodes"] == 200 for r in data["results"])
    notes = (ROOT / "docs" / "results_notes.md").read_text().splitlines()
    for cells in table_rows(data["results"]):
        assert "| " + " | ".join(cells) + " |" in notes, cells
    r = subprocess.run([sys.executable, "benchmarks/task_calibration.py", "--episodes", "1", "--rows", "0",
                        "--jobs", "1"], cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    rows = [line for line in r.stdout.splitlines() if line.startswith("| edge 4.5 cm |")]
    assert len(rows) == 2
    for row in rows:
        cells = [c.strip() for c in row.strip("|").split("|")]
        assert 0 <= float(cells[2]) <= 100 and float(cells[3]) >= 0 and 0 < float(cells[-1]) < 0.87 * 6.5


def test_explore_windows_rows_are_the_notes_rows():
    """benchmarks/explore_windows.py on the committed exports prints the windows table, the remedy
    table and the uniform random actions' figure that docs/results_notes.md's section on exploring in
    pre-training holds."""
    notes = (ROOT / "docs" / "results_notes.md").read_text()
    r = subprocess.run([sys.executable, "benchmarks/explore_windows.py", "results/explore"], cwd=ROOT,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    tables = r.stdout.split("\n\n")
    remedy_rows = [row for row in tables[-1].splitlines() if row.startswith("| ") and "---" not in row][1:]
    assert len(remedy_rows) >= 8 and all(row in notes.splitlines() for row in remedy_rows), remedy_rows
    window_rows = [row for row in tables[1].splitlines() if row.startswith("| ") and "---" not in row][1:]
    assert len(window_rows) >= 2 * 11 and all(row in notes.splitlines() for row in window_rows), window_rows
    uniform = re.search(r"impacts an episode (\S+ ± \S+ \(\d+ episodes\))", r.stdout).group(1)
    assert uniform in notes
