"""Exploration of pre-training runs over 2,000-8,000 frames, from their CSV logs: the table of
docs/results_notes.md's section on the fixed arm.

Usage: ``python benchmarks/pretrain_exploration.py ROOT LABEL`` where ``ROOT/<icm|iscm>/seed<k>/`` are
run or export directories (``results/study``, ``results/arm_explore``). Per seed: episodes that ended in
2,000-8,000 frames, their mean impacts and cube displacement (m), the mean ``action_saturation`` logged
there, the first frame at which it passed 0.9 and the last frame of an episode with an impact (whole
run); then each agent's mean over seeds with a t interval. Prints markdown table rows.
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np
from scipy import stats

WINDOW = (2000, 8000)  # frames


def _read(path: Path) -> np.ndarray:
    """A two-column CSV log (frame, value) as [n, 2]; empty if the file is absent."""
    if not path.exists():
        return np.zeros((0, 2))
    return np.array([[float(x) for x in row] for row in csv.reader(path.open())]).reshape(-1, 2)


def _window(x: np.ndarray) -> np.ndarray:
    return x[(x[:, 0] > WINDOW[0]) & (x[:, 0] <= WINDOW[1]), 1]


def _mean_ci(x: list[float]) -> str:
    a = np.asarray(x)
    if len(a) < 2:
        return f"{a.mean():.2f}"
    half = stats.t.ppf(0.975, len(a) - 1) * a.std(ddof=1) / np.sqrt(len(a))
    return f"{a.mean():.2f} [{a.mean() - half:.2f}, {a.mean() + half:.2f}]"


def seed_row(run: Path) -> dict | None:
    """One run's statistics, or None if it has no exploration log yet."""
    d = run / "logs" / "pretrain" / "scalars"
    impacts, sat, disp = (_read(d / p) for p in ("explore/impacts.csv", "train/action_saturation.csv",
                                                  "explore/cube_displacement.csv"))
    if len(_window(impacts)) == 0:
        return None
    first = sat[sat[:, 1] > 0.9, 0]
    hit = impacts[impacts[:, 1] > 0, 0]
    return dict(episodes=len(_window(impacts)), impacts=_window(impacts).mean(), displacement=_window(disp).mean(),
                saturation=_window(sat).mean(), saturated_from=int(first[0]) if len(first) else None,
                last_impact=int(hit[-1]) if len(hit) else None)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("root", type=Path)
    parser.add_argument("label")
    args = parser.parse_args()
    for agent in ("icm", "iscm"):
        rows = {int(p.name[4:]): r for p in sorted((args.root / agent).glob("seed*")) if (r := seed_row(p))}
        for seed, r in rows.items():
            print(f"| {args.label} | {agent.upper()} | {seed} | {r['episodes']} | {r['impacts']:.2f} | "
                  f"{r['displacement']:.3f} | {r['saturation']:.2f} | {r['saturated_from']} | {r['last_impact']} |")
        if len(rows) > 1:
            print(f"| {args.label} | {agent.upper()} | mean | | " + " | ".join(
                _mean_ci([r[k] for r in rows.values()]) for k in ("impacts", "displacement", "saturation")) + " | | |")


if __name__ == "__main__":
    main()
