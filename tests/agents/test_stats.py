"""agents.stats: rliable wrappers and the Kaplan-Meier latency CDF, on hand-computed cases."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agents import stats
from er_core.metrics import kaplan_meier, km_quantile, latency_stats


def test_iqm_trims_a_quarter_from_each_end():
    assert stats.iqm(np.arange(1.0, 9.0)) == pytest.approx(4.5)  # mean of 3, 4, 5, 6
    assert stats.iqm(np.arange(10.0)) == pytest.approx(4.5)  # 2 cut each side: mean of 2..7
    # sorted: -100 0 | 0 1 1 1 | 1 100 -> the outliers are trimmed, IQM 0.75
    assert stats.iqm(np.array([0.0, 0.0, 1.0, 1.0, 1.0, 100.0, -100.0, 1.0])) == 0.75


def test_interval_estimates_of_constant_scores_collapse_to_the_value():
    ci = stats.interval_estimates({"a": np.full(10, 0.25)}, reps=50)
    for name in ("iqm", "mean", "median"):
        assert ci["a"][name] == stats.Interval(0.25, 0.25, 0.25)


def test_interval_estimates_are_seeded_and_leave_the_global_generator_alone():
    x = {"a": np.linspace(-1.0, 2.0, 12), "b": np.linspace(0.0, 1.0, 12) ** 2}
    before = np.random.get_state()[1].copy()  # noqa: NPY002
    one = stats.interval_estimates(x, reps=200, seed=3)
    assert np.array_equal(np.random.get_state()[1], before)  # noqa: NPY002
    assert stats.interval_estimates(x, reps=200, seed=3) == one
    assert stats.interval_estimates(x, reps=200, seed=4) != one
    iqm = one["a"]["iqm"]
    assert iqm.value == pytest.approx(stats.iqm(x["a"]))
    assert iqm.lo < iqm.value < iqm.hi


def test_median_column_is_the_median_over_seeds_not_the_mean():
    """Regression: rliable's aggregate_median is a median over tasks of per-task means, so
    with one task every published "median" equalled the mean."""
    skewed = np.r_[np.linspace(0.0, 1.0, 19), 100.0]  # one outlier among 20 seeds
    ci = stats.interval_estimates({"a": skewed}, reps=200)["a"]
    assert ci["median"].value == pytest.approx((9 / 18 + 10 / 18) / 2)  # 10th and 11th
    assert ci["mean"].value == pytest.approx((9.5 + 100.0) / 20)
    # the outlier drags the mean's CI up, not the median's
    assert 0.0 < ci["median"].lo < ci["median"].value < ci["median"].hi < 1.0 < ci["mean"].hi


def test_probability_of_improvement_hand_cases():
    # pairs (3,1) (3,3.5) (4,1) (4,3.5): X wins 3 of 4
    p = stats.probability_of_improvement(np.array([3.0, 4.0]), np.array([1.0, 3.5]), reps=50)
    assert p.value == pytest.approx(0.75)
    assert stats.probability_of_improvement(np.ones(5), np.zeros(5), reps=50).value == 1.0
    same = stats.probability_of_improvement(np.arange(5.0), np.arange(5.0), reps=50)
    assert same.value == 0.5
    tie = stats.probability_of_improvement(np.array([2.0]), np.array([2.0, 1.0]), reps=50)
    assert tie.value == pytest.approx(0.75)  # a tie counts one half


def test_normalised_scores_map_random_to_0_oracle_to_1_and_guard_ties():
    s = stats.normalised_scores([-1.0, 0.0, 2.0, 5.0], [-2.0, -2.0, 0.0, 5.0], [0.0, 2.0, 4.0, 5.0])
    np.testing.assert_allclose(s[:3], [0.5, 0.5, 0.5])
    assert math.isnan(s[3])  # oracle == random: no scale


def test_kaplan_meier_with_censoring_by_hand():
    # t=1: 5 at risk, 1 event -> S 0.8; t=2: 4 at risk (the one censored at 2 included),
    # 1 event -> 0.6; t=3: 2 at risk, 1 event -> 0.3; censored at 4
    times = np.array([1.0, 2.0, 2.0, 3.0, 4.0])
    observed = np.array([True, False, True, True, False])
    t, surv = kaplan_meier(times, observed)
    np.testing.assert_allclose(t, [1.0, 2.0, 3.0])
    np.testing.assert_allclose(surv, [0.8, 0.6, 0.3])
    assert km_quantile(t, surv, 0.5) == 3.0
    assert math.isnan(km_quantile(t, surv, 0.9))
    x, cdf = stats.km_cdf(times, observed)
    np.testing.assert_allclose(x, [0.0, 1.0, 2.0, 3.0, 4.0])
    np.testing.assert_allclose(cdf, [0.0, 0.2, 0.4, 0.7, 0.7])


def test_km_counts_subjects_censored_at_an_event_time_as_at_risk():
    # censored at 1 s listed before the event at 1 s: 3 at risk at 1 s, S = 2/3 > 0.5
    s = latency_stats(np.zeros(3), np.array([np.nan, 1e6, np.nan]), np.array([1e6, 9e6, 5e6]))
    assert math.isnan(s["km_median_s"])
    assert s["p_detect"] == pytest.approx(1 / 3)


def test_latency_stats_km_p90():
    # latencies 1..9 s detected, one miss censored at 20 s: S(9) = 0.1 -> p90 = 9
    conf = np.array([*np.arange(1, 10) * 1e6, np.nan])
    s = latency_stats(np.zeros(10), conf, np.full(10, 20e6))
    assert s["km_median_s"] == 5.0 and s["km_p90_s"] == 9.0
    assert s["mean_s"] == 5.0  # over the detected ones only


def test_km_cdf_all_censored_is_flat_zero():
    x, cdf = stats.km_cdf(np.array([2.0, 3.0]), np.array([False, False]))
    np.testing.assert_array_equal(cdf, [0.0, 0.0])
    assert x[-1] == 3.0
    x, cdf = stats.km_cdf(np.zeros(0), np.zeros(0, bool))
    assert cdf.tolist() == [0.0, 0.0]


def test_bad_score_shapes_are_rejected():
    with pytest.raises(ValueError, match=r"scores of shape \(0,\)"):
        stats.iqm(np.zeros(0))
    with pytest.raises(ValueError, match=r"q=1\.5 must be in"):
        km_quantile(np.zeros(1), np.zeros(1), 1.5)


def test_km_quantile_ci_resamples_whole_seeds():
    from agents.stats import km_quantile_ci

    # every seed holds the same two drones (detected at 10 s and 30 s): any resample of
    # seeds gives the same estimate, so the CI collapses onto the point (10 s: S drops to
    # 0.5 at the first event)
    t = np.tile([10.0, 30.0], 5)
    seeds = np.repeat(np.arange(5), 2)
    iv = km_quantile_ci(t, np.ones(10, bool), seeds, 0.5, reps=200)
    assert (iv.value, iv.lo, iv.hi) == (10.0, 10.0, 10.0)
    # one seed detects at 5 s, one misses (censored at 60 s): half the resamples hold only
    # the miss (+inf), so the upper bound is inf; the point estimate is 5 s
    iv = km_quantile_ci(np.array([5.0, 60.0]), np.array([True, False]), np.array([0, 1]),
                        0.5, reps=400)  # fmt: skip
    assert iv.value == 5.0 and iv.lo == 5.0 and iv.hi == np.inf
    # all missed: no estimate
    iv = km_quantile_ci(np.array([5.0, 6.0]), np.zeros(2, bool), np.array([0, 1]), reps=50)
    assert np.isnan(iv.value) and iv.lo == iv.hi == np.inf
    # deterministic in its seed
    a = km_quantile_ci(np.arange(1.0, 21.0), np.ones(20, bool), np.arange(20), reps=300, seed=4)
    b = km_quantile_ci(np.arange(1.0, 21.0), np.ones(20, bool), np.arange(20), reps=300, seed=4)
    assert a == b and a.lo < a.value < a.hi
