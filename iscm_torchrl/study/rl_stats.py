"""Statistics for few seeds, as the field reports them (rliable: Agarwal et al., "Deep
Reinforcement Learning at the Edge of the Statistical Precipice", NeurIPS 2021).

One task here, so rliable's stratified bootstrap is the bootstrap over seeds. Every function takes
one score a seed and draws its resamples from a fixed seed, so a report is the same each time and
on every machine it is made.
"""

from __future__ import annotations

import contextlib
import functools
import warnings

import numpy as np

__all__ = ["iqm_interval", "probability_of_improvement", "bootstrap_mean_band", "REPS"]

REPS = 2_000  # bootstrap resamples (rliable's default is 50,000: 40 s a probability here, via arch's Python loop)
SEED = 0


@contextlib.contextmanager
def _seeded_numpy_global_rng():
    """NumPy's global RNG seeded with ``SEED`` inside the block, the caller's state given back after.

    rliable's stratified bootstraps draw their resample indices with ``np.random.choice`` (their
    ``update_indices``), the global RNG, not the ``random_state`` they take: unseeded, a
    report's intervals were a fresh draw each time (an interval at 3 seeds moved in its second
    decimal between two builds of the same runs)."""
    state = np.random.get_state()
    np.random.seed(SEED)
    try:
        yield
    finally:
        np.random.set_state(state)


def _clean(values) -> np.ndarray:
    v = np.asarray(values, dtype=np.float64)
    return v[~np.isnan(v)]


def iqm_interval(values, reps: int | None = None) -> tuple[float, float, float]:
    """Interquartile mean of one score a seed and its 95% stratified-bootstrap interval
    (``point, low, high``; the interval NaN with fewer than 2 seeds) over ``reps`` resamples (default
    ``REPS``, read at the call: a test of the report's layout may lower it)."""
    return _iqm_interval(tuple(_clean(values).tolist()), reps or REPS)


@functools.cache  # a report asks for the same numbers in a table and a figure
def _iqm_interval(values: tuple[float, ...], reps: int) -> tuple[float, float, float]:
    from rliable import library as rly
    from rliable import metrics

    v = np.asarray(values, dtype=np.float64)
    if len(v) == 0:
        return (float("nan"),) * 3
    if len(v) == 1:
        return float(v[0]), float("nan"), float("nan")
    with _seeded_numpy_global_rng():
        point, interval = rly.get_interval_estimates({"x": v[:, None]},
                                                     lambda s: np.array([metrics.aggregate_iqm(s)]), reps=reps)
    return float(point["x"][0]), float(interval["x"][0, 0]), float(interval["x"][1, 0])


def probability_of_improvement(a, b, reps: int | None = None) -> tuple[float, float, float]:
    """P(a > b): the chance that a seed of ``a`` scores above a seed of ``b`` (ties count half),
    with its 95% stratified-bootstrap interval (``point, low, high``; ``reps`` as for :func:`iqm_interval`)."""
    return _probability_of_improvement(tuple(_clean(a).tolist()), tuple(_clean(b).tolist()), reps or REPS)


@functools.cache
def _probability_of_improvement(a: tuple[float, ...], b: tuple[float, ...], reps: int) -> tuple[float, float, float]:
    from rliable import library as rly
    from rliable import metrics

    x, y = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    if len(x) == 0 or len(y) == 0:
        return (float("nan"),) * 3
    if len(x) < 2 or len(y) < 2:
        return float(metrics.probability_of_improvement(x[:, None], y[:, None])), float("nan"), float("nan")
    with _seeded_numpy_global_rng():
        point, interval = rly.get_interval_estimates({"p": [x[:, None], y[:, None]]},
                                                     metrics.probability_of_improvement, reps=reps)
    low, high = np.asarray(interval["p"], dtype=np.float64).reshape(2)
    return float(np.asarray(point["p"]).reshape(())), float(low), float(high)


def bootstrap_mean_band(per_seed: np.ndarray, reps: int = 5_000) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean over seeds of curves [S, K] (NaN where a seed has no point) and the 95% percentile
    bootstrap band of that mean over seeds, per point ([K] each; no band with fewer than 2 seeds)."""
    rng = np.random.RandomState(SEED)
    s, k = per_seed.shape
    with np.errstate(invalid="ignore"), warnings.catch_warnings():  # all-NaN points: NaN, quietly
        warnings.simplefilter("ignore", RuntimeWarning)
        mean = np.nanmean(per_seed, axis=0)
        if s < 2:
            return mean, np.full(k, np.nan), np.full(k, np.nan)
        means = np.nanmean(per_seed[rng.randint(0, s, size=(reps, s))], axis=1)  # [reps, K]
        low, high = np.nanpercentile(means, [2.5, 97.5], axis=0)
    return mean, low, high
