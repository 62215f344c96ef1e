"""rl_stats: the report's statistics checked number by number against numpy written out by hand.

Written to kill the mutants that survived ``mutmut run`` (docs/testing.md): the bootstrap band's
resampling, percentiles, axes and the few-seed cases. Each test is fast (well under a second).
"""

import warnings

import numpy as np
import pytest
from scipy import stats

from iscm_torchrl.study.rl_stats import bootstrap_mean_band, iqm_interval, probability_of_improvement

# 3 seeds x 4 points (S != K, so a wrong axis cannot pass), one NaN and one all-NaN point.
CURVES = np.array([[0.0, 1.0, 2.0, np.nan],
                   [1.0, np.nan, 4.0, np.nan],
                   [5.0, 3.0, 0.5, np.nan]])


def _reference_band(per_seed, reps, seed=0):
    """The percentile bootstrap of the mean over seeds as its definition states it: ``reps``
    resamples of the S seeds with replacement (numpy's RandomState(seed), indices uniform on
    0..S-1), the NaN-ignoring mean of each resample, and its 2.5th and 97.5th percentiles."""
    s, k = per_seed.shape
    rng = np.random.RandomState(seed)
    low, high = np.empty(k), np.empty(k)
    idx = rng.randint(0, s, size=(reps, s))
    for j in range(k):
        col = per_seed[:, j]
        means = []
        for row in idx:
            vals = col[row]
            vals = vals[~np.isnan(vals)]
            means.append(vals.mean() if vals.size else np.nan)
        means = np.array(means)
        means = means[~np.isnan(means)]
        if means.size:
            low[j], high[j] = np.percentile(means, 2.5), np.percentile(means, 97.5)
        else:
            low[j] = high[j] = np.nan
    return low, high


def test_bootstrap_band_is_the_2p5_and_97p5_percentiles_of_5000_seeded_resample_means():
    """The mean curve is the per-point mean over seeds ignoring NaN; the band is the 2.5/97.5
    percentiles of 5,000 resample means drawn from RandomState(0), point by point."""
    mean, low, high = bootstrap_mean_band(CURVES)
    by_hand_mean = [(0 + 1 + 5) / 3, (1 + 3) / 2, (2 + 4 + 0.5) / 3, np.nan]
    np.testing.assert_allclose(mean, by_hand_mean, rtol=1e-12)
    ref_low, ref_high = _reference_band(CURVES, 5_000)
    np.testing.assert_allclose(low, ref_low, rtol=1e-12)
    np.testing.assert_allclose(high, ref_high, rtol=1e-12)
    assert mean.shape == low.shape == high.shape == (4,)


def test_bootstrap_band_of_twelve_seeds_is_the_2p5_and_97p5_percentiles_of_5000_resample_means():
    """With 12 seeds of distinct values (resample means nearly continuous), the band is exactly the
    2.5th and 97.5th percentiles of the 5,000 resample means, and it brackets the mean."""
    curves = np.random.RandomState(3).normal(size=(12, 3))
    mean, low, high = bootstrap_mean_band(curves)
    ref_low, ref_high = _reference_band(curves, 5_000)
    np.testing.assert_allclose(mean, curves.mean(0), rtol=1e-12)
    np.testing.assert_allclose(low, ref_low, rtol=1e-12)
    np.testing.assert_allclose(high, ref_high, rtol=1e-12)
    assert (low < mean).all() and (mean < high).all()


def test_bootstrap_band_takes_reps_resamples():
    """``reps`` sets the number of resamples: 200 resamples give the 200-resample percentiles."""
    _, low, high = bootstrap_mean_band(CURVES, reps=200)
    ref_low, ref_high = _reference_band(CURVES, 200)
    np.testing.assert_allclose(low, ref_low, rtol=1e-12)
    np.testing.assert_allclose(high, ref_high, rtol=1e-12)


def test_bootstrap_band_of_one_seed_is_the_curve_with_no_band():
    """With one seed the mean is that seed's curve and the band is NaN at every point (shape [K])."""
    mean, low, high = bootstrap_mean_band(np.array([[1.0, 2.0, 3.0, 4.0, 5.0]]))
    np.testing.assert_array_equal(mean, [1.0, 2.0, 3.0, 4.0, 5.0])
    assert low.shape == high.shape == (5,)
    assert np.isnan(low).all() and np.isnan(high).all()


def test_bootstrap_band_of_all_nan_points_is_nan_without_a_warning():
    """A point no seed reached is NaN in the mean and the band, quietly (no RuntimeWarning)."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        mean, low, high = bootstrap_mean_band(CURVES, reps=50)
        mean1, low1, _ = bootstrap_mean_band(CURVES[:1], reps=50)
    assert np.isnan(mean[3]) and np.isnan(low[3]) and np.isnan(high[3]) and np.isnan(mean1[3])


def test_iqm_of_four_seeds_is_the_mean_of_the_middle_two_and_ignores_nan():
    """IQM of 4 values = mean of the 2nd and 3rd (scipy's 25% trimmed mean); NaN seeds are dropped;
    one seed gives its value and no interval, none gives NaN."""
    values = [4.0, np.nan, -2.0, 1.0, 10.0]
    point, low, high = iqm_interval(values, reps=300)
    assert point == pytest.approx((1.0 + 4.0) / 2) == pytest.approx(stats.trim_mean([4.0, -2.0, 1.0, 10.0], 0.25))
    assert -2.0 <= low <= point <= high <= 10.0
    one = iqm_interval([np.nan, 3.0])
    assert one[0] == 3.0 and np.isnan(one[1]) and np.isnan(one[2])
    assert all(np.isnan(x) for x in iqm_interval([np.nan]))


def test_probability_of_improvement_with_one_seed_has_no_interval_and_ignores_nan():
    """P(a > b) with a single seed on one side: the pair count by hand (ties half), no interval."""
    point, low, high = probability_of_improvement([2.0, np.nan], [1.0, 2.0, 3.0])
    assert point == pytest.approx((1 + 0.5 + 0) / 3)
    assert np.isnan(low) and np.isnan(high)
    assert all(np.isnan(x) for x in probability_of_improvement([np.nan], [1.0, 2.0]))


@pytest.mark.parametrize("statistic", ["iqm", "probability_of_improvement"])
def test_bootstrap_intervals_do_not_hang_on_the_global_rng_and_give_it_back(statistic):
    """rliable draws its stratified resamples from NumPy's global RNG: the intervals are the same
    whatever state that RNG is in before (a report is the same on every build), and the caller's
    RNG stream goes on after the call as if the call had not been made."""
    from rliable import library as rly
    from rliable import metrics

    from iscm_torchrl.study import rl_stats

    a, b = [0.1, 0.35, 0.4, 0.8, 0.95, 1.3], [0.2, 0.5, 0.6, 0.9, 1.0, 1.1]
    if statistic == "iqm":
        data, func = {"x": np.array(a)[:, None]}, lambda s: np.array([metrics.aggregate_iqm(s)])
        ours, cached = lambda: iqm_interval(a, reps=100), rl_stats._iqm_interval
    else:
        data, func = {"p": [np.array(a)[:, None], np.array(b)[:, None]]}, metrics.probability_of_improvement
        ours, cached = lambda: probability_of_improvement(a, b, reps=100), rl_stats._probability_of_improvement
    raw = []
    for seed in (1, 2):  # the precondition: rliable alone gives a different interval for another global state
        np.random.seed(seed)
        raw.append(np.asarray(rly.get_interval_estimates(data, func, reps=100)[1][next(iter(data))]).ravel())
    assert not np.allclose(raw[0], raw[1])
    results = []
    for seed in (1, 2):
        cached.cache_clear()
        np.random.seed(seed)
        results.append(ours())
        after = np.random.random(3)
        np.random.seed(seed)
        assert np.array_equal(after, np.random.random(3))
    assert results[0] == results[1]
