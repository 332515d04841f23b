"""Aggregate statistics against their definitions and closed forms."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from skillworks import stats


def test_iqm_is_the_mean_of_the_middle_half():
    assert stats.iqm(np.arange(1.0, 9.0)[:, None]) == pytest.approx(4.5)          # mean(3, 4, 5, 6)
    # pooled over tasks: 2 runs × 4 tasks hold 1..8 in any arrangement
    assert stats.iqm(np.array([[8.0, 1, 5, 3], [2, 7, 4, 6]])) == pytest.approx(4.5)


@given(arrays(float, st.tuples(st.integers(1, 12), st.integers(1, 4)),
              elements=st.floats(-1e3, 1e3, allow_nan=False)))
def test_iqm_lies_between_the_quartiles_and_is_translation_equivariant(x):
    q1, q3 = np.quantile(x, [0.25, 0.75])
    assert q1 - 1e-9 <= stats.iqm(x) <= q3 + 1e-9 or x.size < 4
    assert stats.iqm(x + 7.0) == pytest.approx(stats.iqm(x) + 7.0, abs=1e-6)


def test_median_is_the_median_of_the_per_task_means():
    x = np.array([[0.0, 10.0, 4.0], [2.0, 0.0, 4.0]])          # task means 1, 5, 4
    assert stats.median(x) == pytest.approx(4.0)
    assert stats.median(np.array([[1.0], [9.0], [2.0]])) == pytest.approx(4.0)   # one task: its mean


def test_optimality_gap_counts_only_the_shortfall():
    x = np.array([[0.5, 1.5], [1.0, 0.0]])
    assert stats.optimality_gap(x, target=1.0) == pytest.approx((0.5 + 0 + 0 + 1.0) / 4)


def test_probability_of_improvement_is_the_mann_whitney_statistic():
    x, y = np.array([3.0, 4.0, 5.0]), np.array([1.0, 4.0])
    # pairs: (3>1) (3<4) (4>1) (4=4) (5>1) (5>4) → (5 + 0.5) / 6 minus the one loss
    assert stats.probability_of_improvement(x, y) == pytest.approx((1 + 0 + 1 + 0.5 + 1 + 1) / 6)
    assert stats.probability_of_improvement(x, x) == pytest.approx(0.5)
    assert stats.probability_of_improvement(x + 10, x) == 1.0
    # averaged over tasks: task 0 always better, task 1 always worse
    both = stats.probability_of_improvement(np.array([[2.0, 0.0]]), np.array([[1.0, 1.0]]))
    assert both == pytest.approx(0.5)


def test_performance_profile_is_the_fraction_above_each_threshold():
    x = np.array([[0.1, 0.9], [0.5, 0.3]])
    assert np.allclose(stats.performance_profile(x, [0.0, 0.4, 1.0]), [1.0, 0.5, 0.0])


def test_constant_scores_give_a_degenerate_interval():
    ci = stats.interval(np.full((5, 3), 2.5), stats.iqm, reps=200)
    assert (ci.point, ci.low, ci.high) == (2.5, 2.5, 2.5)
    assert str(ci) == "2.5 [2.5, 2.5]"


def test_interval_brackets_its_point_and_is_reproducible():
    x = np.random.default_rng(0).normal(size=(10, 2))
    a = stats.interval(x, stats.mean, reps=500, seed=3)
    assert a.low <= a.point <= a.high
    assert a == stats.interval(x, stats.mean, reps=500, seed=3)


def test_bootstrap_resamples_within_each_task():
    x = np.array([[0.0, 100.0], [1.0, 101.0], [2.0, 102.0]])
    boot = stats.resample(x, 50, np.random.default_rng(0))
    assert boot.shape == (50, 3, 2)
    assert set(np.unique(boot[..., 0])) <= {0.0, 1.0, 2.0} and set(np.unique(boot[..., 1])) <= {100.0, 101.0, 102.0}


def test_the_mean_interval_covers_the_true_mean_about_95_percent_of_the_time():
    rng = np.random.default_rng(1)
    covered = 0
    for trial in range(200):
        x = rng.normal(loc=3.0, size=(40, 1))
        ci = stats.interval(x, stats.mean, reps=400, seed=trial)
        covered += ci.low <= 3.0 <= ci.high
    assert 0.88 <= covered / 200 <= 0.99        # the percentile bootstrap is slightly liberal at n = 40


def test_curve_band_is_the_statistic_at_every_point():
    curves = np.random.default_rng(2).normal(size=(8, 5))
    point, low, high = stats.curve_band(curves, stats.iqm, reps=300)
    assert np.allclose(point, [stats.iqm(curves[:, [j]]) for j in range(5)])
    assert np.all(low <= point) and np.all(point <= high)
    tasks = np.random.default_rng(3).normal(size=(8, 2, 4))
    point, _, _ = stats.curve_band(tasks, stats.mean, reps=10)
    assert np.allclose(point, tasks.mean(axis=(0, 1)))


def test_improvement_interval_and_profile_band_bracket_their_points():
    rng = np.random.default_rng(4)
    x, y = rng.normal(1.0, size=(10, 2)), rng.normal(size=(10, 2))
    ci = stats.improvement_interval(x, y, reps=300)
    assert 0.0 <= ci.low <= ci.point <= ci.high <= 1.0 and ci.point > 0.5
    point, low, high = stats.profile_band(x, [0.0, 1.0], reps=300)
    assert np.all(low <= point) and np.all(point <= high)


def test_intervals_report_every_aggregate_for_every_method():
    table = stats.intervals({"a": np.ones((3, 1)), "b": np.zeros((3, 1))}, reps=10)
    assert set(table) == {"a", "b"} and set(table["a"]) == set(stats.AGGREGATES)
    assert table["b"]["optimality gap"].point == 1.0


@pytest.mark.parametrize("bad, match", [
    (np.array([]), "at least one run"),
    (np.array([[1.0, np.nan]]), "non-finite"),
    (np.zeros((2, 2, 2)), r"\(n_runs, n_tasks\)"),
])
def test_bad_scores_are_refused(bad, match):
    with pytest.raises(ValueError, match=match):
        stats.interval(bad)


def test_bad_bootstrap_settings_and_mismatched_tasks_are_refused():
    with pytest.raises(ValueError, match="reps"):
        stats.interval(np.ones(3), reps=0)
    with pytest.raises(ValueError, match="confidence"):
        stats.interval(np.ones(3), confidence=1.0)
    with pytest.raises(ValueError, match="same tasks"):
        stats.probability_of_improvement(np.ones((3, 2)), np.ones((3, 1)))
    with pytest.raises(ValueError, match="taus"):
        stats.performance_profile(np.ones(3), [])
