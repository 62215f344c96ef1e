"""Issue 57's tables and figure (docs/results_notes.md, "Exploring in pre-training"), from the runs' CSV logs.

Usage: ``python benchmarks/explore_windows.py ROOT [--live LIVE] [--figure PNG] [--snapshot-reference]``.
``ROOT`` holds the exports (``results/explore``): ``<icm|iscm>/seed<k>`` (the 50,000-frame runs) and
``remedies/<row>/seed<k>`` (the 8,000-frame remedy runs); ``LIVE`` (``runs/explore``) the run
directories of the same layout, read where a run has no export yet (a run still going).
``--snapshot-reference`` first copies the ISCM runs' logs up to 8,000 frames (from ``LIVE`` where they
are still going) to ``ROOT/remedies/reference/seed<k>``, the remedy table's reference rows, once a
run has passed 8,000 frames.

Prints, as markdown:

1. **uniform random actions**: impacts an episode over the episodes that end within the seed frames
   (frames <= 4,000, a new uniform action every frame) of the 50,000-frame runs, pooled, with a t interval
   (the ISCM runs' from their 8,000-frame snapshot);
2. **windows**: per agent and seed, per 5,000-frame window, impacts an episode, successes per 100
   episodes, sound fraction, saturated fraction and the tool's mean height (m); and the frame from which
   the saturated fraction stays below 0.5 to the run's last log, after having been above 0.9 (the
   actor leaving its bounds), if it does;
3. **remedies**: per row and seed, over frames 4,000-8,000: impacts an episode, saturated fraction,
   mean Q, tool height, and the mean intrinsic reward of samples with and without sound; ``reference``
   is the 50,000-frame ISCM runs' first 8,000 frames (their snapshot).

``--figure`` draws the windows' impacts, saturated fraction and tool height per seed, with the
uniform random actions' impacts as a line.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from iscm_torchrl.study.runs import mean_ci, read_scalar
from iscm_torchrl.study.tables import markdown_table

SEED_FRAMES, WINDOW, REMEDY = 4000, 5000, (4000, 8000)
AGENTS = ("icm", "iscm")
ROWS = ("reference", "warmup", "pretanh", "anneal", "hold")


def logs(run: Path, name: str) -> np.ndarray:
    """A pre-training log of ``run`` as [K, 2] (frames, value)."""
    return read_scalar(run, "pretrain", name)


def between(curve: np.ndarray, start: float, stop: float) -> np.ndarray:
    """The values logged at frames in (start, stop]."""
    return curve[(curve[:, 0] > start) & (curve[:, 0] <= stop), 1]


def mean(values: np.ndarray) -> float:
    return float(np.nanmean(values)) if len(values) else float("nan")


def runs_of(root: Path, live: Path | None, sub: str) -> dict[int, Path]:
    """Seed -> the directory of each run under ``sub``: its export, else its live run directory."""
    found = {}
    for base in ([live] if live else []) + [root]:  # an export replaces the live directory
        for path in sorted((base / sub).glob("seed*")):
            if (path / "logs" / "pretrain").is_dir():
                found[int(path.name[4:])] = path
    return found


def leaves_bounds(saturation: np.ndarray) -> int | None:
    """The first logged frame from which the saturated fraction stays below 0.5 to the end, after it
    had been above 0.9; None if it never went there or never left."""
    high = np.flatnonzero(saturation[:, 1] > 0.9)
    if not len(high):
        return None
    above = np.flatnonzero(saturation[:, 1] >= 0.5)
    last = above[-1] if len(above) else -1
    return int(saturation[last + 1, 0]) if last + 1 < len(saturation) and last >= high[0] else None


def random_row(root: Path, live: Path | None) -> tuple[list[float], str]:
    """Impacts an episode of the seed frames' episodes, pooled over the 50,000-frame runs (the ISCM
    runs' from their snapshot in ``remedies/reference``)."""
    values = [v for sub in ("icm", "remedies/reference") for run in runs_of(root, live, sub).values()
              for v in between(logs(run, "explore/impacts"), 0, SEED_FRAMES)]
    m, half = mean_ci(values)
    return values, f"{m:.2f} ± {half:.2f} ({len(values)} episodes)"


def window_rows(root: Path, live: Path | None) -> tuple[list[list[str]], dict]:
    rows, curves = [], {}
    for agent in AGENTS:
        for seed, run in runs_of(root, live, agent).items():
            impacts, success, sound = (logs(run, f) for f in ("explore/impacts", "train/success",
                                                              "explore/sound_fraction"))
            saturation, height = logs(run, "train/action_saturation"), logs(run, "explore/tool_height")
            # the frames run so far: the update metrics' last log (every 200 frames, at the stage's end
            # too), not the last episode's end, which falls a few frames short of a window's
            last = int(saturation[-1, 0]) if len(saturation) else 0
            starts = range(0, last - WINDOW + 1, WINDOW)
            curve = []
            for a in starts:
                b = a + WINDOW
                curve.append((b, mean(between(impacts, a, b)), mean(between(saturation, a, b)),
                              mean(between(height, a, b))))
                rows.append([agent.upper(), str(seed), f"{a:,}-{b:,}", str(len(between(impacts, a, b))),
                             f"{curve[-1][1]:.2f}", f"{100 * mean(between(success, a, b)):.1f}",
                             f"{mean(between(sound, a, b)):.3f}", f"{curve[-1][2]:.2f}", f"{curve[-1][3]:.3f}"])
            left = leaves_bounds(saturation)
            rows.append([agent.upper(), str(seed), f"leaves the bounds at: {left if left else 'no'}", "", "", "", "",
                         "", ""])
            curves[(agent, seed)] = np.array(curve).reshape(-1, 4)
    return rows, curves


def remedy_rows(root: Path, live: Path | None) -> list[list[str]]:
    rows = []
    for row in ROWS:
        runs = runs_of(root, live, f"remedies/{row}")
        for seed, run in runs.items():
            updates = logs(run, "train/action_saturation")
            if not len(updates) or updates[-1, 0] < REMEDY[1]:  # not yet at 8,000 frames
                continue
            rows.append([row, str(seed), str(len(between(logs(run, "explore/impacts"), *REMEDY))),
                         *(f"{mean(between(logs(run, name), *REMEDY)):.{d}f}" for name, d in (
                             ("explore/impacts", 2), ("train/action_saturation", 2), ("train/q_value", 3),
                             ("explore/tool_height", 3), ("train/intrinsic_reward_sound", 4),
                             ("train/intrinsic_reward_silent", 4)))])
    return rows


def snapshot_reference(root: Path, live: Path | None) -> None:
    """Copy each ISCM run's pre-training logs, the lines up to 8,000 frames, to ``remedies/reference``
    (only runs that have passed 8,000 frames)."""
    for seed, run in runs_of(root, live, "iscm").items():
        scalars = run / "logs" / "pretrain" / "scalars"
        if logs(run, "train/action_saturation")[-1:, 0].tolist() < [REMEDY[1]]:
            continue
        out = root / "remedies" / "reference" / f"seed{seed}" / "logs" / "pretrain" / "scalars"
        for f in scalars.rglob("*.csv"):
            lines = [ln for ln in f.read_text().splitlines() if ln and float(ln.split(",")[0]) <= REMEDY[1]]
            (out / f.relative_to(scalars)).parent.mkdir(parents=True, exist_ok=True)
            (out / f.relative_to(scalars)).write_text("".join(ln + "\n" for ln in lines))


def figure(curves: dict, random_impacts: float, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colours = {"icm": "tab:orange", "iscm": "tab:green"}
    fig, axes = plt.subplots(1, 3, figsize=(15, 3.6))
    for (agent, seed), c in curves.items():
        for ax, k in zip(axes, (1, 2, 3)):
            ax.plot(c[:, 0], c[:, k], color=colours[agent], ls="-" if seed == 0 else "--", marker="o", ms=3,
                    label=f"{agent.upper()} seed {seed}")
    axes[0].axhline(random_impacts, color="tab:brown", lw=1, label="uniform random actions")
    for ax, label in zip(axes, ("impacts per episode", "saturated fraction of actions", "tool height (m)")):
        ax.set(xlabel="pre-training frames (window end)", ylabel=label)
    axes[0].legend(fontsize=8)
    fig.suptitle("Pre-training on the calibrated scene, per 5,000-frame window")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("root", type=Path)
    parser.add_argument("--live", type=Path, default=None)
    parser.add_argument("--figure", type=Path, default=None)
    parser.add_argument("--snapshot-reference", action="store_true")
    args = parser.parse_args()
    if args.snapshot_reference:
        snapshot_reference(args.root, args.live)
    values, text = random_row(args.root, args.live)
    print(f"Uniform random actions (the seed frames' episodes): impacts an episode {text}\n")
    rows, curves = window_rows(args.root, args.live)
    print("\n".join(markdown_table(["agent", "seed", "frames", "episodes", "impacts", "successes / 100", "sound",
                                    "saturated", "tool height (m)"], rows, "no run yet")))
    print()
    print("\n".join(markdown_table(["row", "seed", "episodes", "impacts", "saturated", "Q", "tool height (m)",
                                    "reward (sound)", "reward (silent)"], remedy_rows(args.root, args.live),
                                   "no remedy run yet")))
    if args.figure and curves:
        figure(curves, float(np.mean(values)) if values else float("nan"), args.figure)


if __name__ == "__main__":
    main()
