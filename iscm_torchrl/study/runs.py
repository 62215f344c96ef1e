"""The study's runs and the per-run numbers read from them.

:class:`Study` finds the finished stages of a study's runs under ``<root>/<preset>/<agent>/seed<seed>/``
(their ``summary.json``, ``provenance.json`` and CSV logs); :func:`read_scalar` reads one logged
metric of a run as a (frames, value) curve, :func:`binned` averages a curve in equal frame windows,
:func:`auc` gives its mean height over a stage, and :func:`mean_ci` the mean over seeds with its 95%
Student-t interval. The tables, claims and figures of the results page are built from these.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from iscm_torchrl.study.variants import AGENT_STAGES


def read_scalar(run: Path, stage: str, name: str) -> np.ndarray:
    """A logged metric as [K, 2] (frames, value); empty [0, 2] where it was not logged."""
    path = run / "logs" / stage / "scalars" / f"{name}.csv"
    if not path.exists():
        return np.zeros((0, 2))
    rows = [ln.split(",") for ln in path.read_text().splitlines() if ln]
    return np.array(rows, dtype=np.float64).reshape(-1, 2)


def mean_ci(values) -> tuple[float, float]:
    """Mean and the half-width of its 95% Student-t confidence interval (NaN for one value)."""
    from scipy import stats

    v = np.asarray(values, dtype=np.float64)
    v = v[~np.isnan(v)]
    if len(v) == 0:
        return float("nan"), float("nan")
    if len(v) == 1:
        return float(v[0]), float("nan")
    return float(v.mean()), float(stats.t.ppf(0.975, len(v) - 1) * v.std(ddof=1) / np.sqrt(len(v)))


def binned(curve: np.ndarray, total: int, bins: int) -> np.ndarray:
    """Mean value in each of ``bins`` equal frame windows of [0, total] ([bins], NaN where empty)."""
    idx = np.clip((curve[:, 0] - 1) * bins // total, 0, bins - 1).astype(int)
    sums = np.bincount(idx, curve[:, 1], minlength=bins)
    counts = np.bincount(idx, minlength=bins)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(counts > 0, sums / np.maximum(counts, 1), np.nan)


def auc(curve: np.ndarray, total: int) -> float:
    """Area under a (frames, value) curve over [0, total] divided by ``total``: the curve's mean
    height, held flat before the first and after the last point. Values logged at the same frame
    (the episodes of one collected batch) are averaged first."""
    if len(curve) == 0:
        return float("nan")
    frames, index = np.unique(curve[:, 0], return_inverse=True)
    values = np.bincount(index, curve[:, 1]) / np.bincount(index)
    x = np.concatenate([[0.0], frames, [float(total)]])
    y = np.concatenate([values[:1], values, values[-1:]])
    return float(((x[1:] - x[:-1]) * (y[1:] + y[:-1]) / 2).sum() / total)


@dataclass
class Study:
    """The finished stages of a study's runs: ``runs[agent][seed]`` = run directory. Each run's files
    are read once: :meth:`scalar` and :meth:`summary` keep what they read."""

    root: Path
    preset: str
    runs: dict[str, dict[int, Path]]
    _read: dict = field(default_factory=dict, repr=False)

    def scalar(self, run: Path, stage: str, name: str) -> np.ndarray:
        """:func:`read_scalar` of ``run``, read once."""
        key = (run, stage, name)
        if key not in self._read:
            self._read[key] = read_scalar(run, stage, name)
        return self._read[key]

    def summary(self, run: Path) -> dict:
        """``run``'s ``summary.json`` (stage -> its summary), read once."""
        key = (run, "summary.json")
        if key not in self._read:
            self._read[key] = json.loads((run / "summary.json").read_text())
        return self._read[key]

    @classmethod
    def load(cls, root: str | Path, preset: str) -> Study:
        base = Path(root) / preset
        runs: dict[str, dict[int, Path]] = {}
        for agent in AGENT_STAGES:
            for path in sorted((base / agent).glob("seed*")):
                if path.name[4:].isdigit() and (path / "summary.json").exists():
                    runs.setdefault(agent, {})[int(path.name[4:])] = path
        return cls(Path(root), preset, runs)

    def finished(self, agent: str, stage: str) -> dict[int, Path]:
        """Seed -> run directory of the runs of ``agent`` whose ``stage`` finished."""
        out = {}
        for seed, path in self.runs.get(agent, {}).items():
            if stage in self.summary(path):
                out[seed] = path
        return out

    def starts(self) -> list[dict]:
        """Every recorded start of every run (``provenance.json``: commit, machine, argv)."""
        out = []
        for runs in self.runs.values():
            for path in runs.values():
                f = path / "provenance.json"
                out += json.loads(f.read_text()) if f.exists() else []
        return out

    def seeds(self) -> int:
        """The study's number of seeds: the widest ``seed=`` sweep among the commands that started
        its runs (``provenance.json``; a run may also have been started alone, ``seed=0``), else one
        more than the largest seed found."""
        sweeps = [len(a[5:].split(",")) for start in self.starts() for a in start.get("argv", [])
                  if a.startswith("seed=")]
        return max(sweeps) if sweeps else 1 + max(seed for runs in self.runs.values() for seed in runs)

    def agents(self) -> set[str]:
        """The study's agents: those of the ``agent=`` sweeps that started its runs (``provenance.json``),
        and those with runs."""
        swept = {name for start in self.starts() for a in start.get("argv", []) if a.startswith("agent=")
                 for name in a[6:].split(",")}
        return swept | set(self.runs)

    def frames(self, stage: str) -> int:
        """The stage's frame count (from any finished run's summary)."""
        for agent in AGENT_STAGES:
            for path in self.finished(agent, stage).values():
                return int(self.summary(path)[stage]["frames"])
        return 0

    def provenance(self) -> tuple[set[str], set[str]]:
        """The commits and machines that made the runs."""
        starts = self.starts()
        return {s["commit"] for s in starts}, {s["machine"] for s in starts}
