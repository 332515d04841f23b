"""Aggregate statistics over seeds and tasks, with stratified bootstrap confidence intervals.

The estimators of Agarwal, Schwarzer, Castro, Courville & Bellemare (2021), "Deep Reinforcement
Learning at the Edge of the Statistical Precipice" (NeurIPS), as the ``rliable`` package defines them.
Scores are arrays of shape ``(n_runs, n_tasks)``: one row per seed, one column per task (a 1-D array is
one task). Every aggregate reduces the last two axes, so the same function serves a point estimate and
thousands of bootstrap replicates at once.

* mean over runs and tasks; median over tasks of the per-task means;
* IQM, the interquartile mean: the mean of the middle 50 % of all ``n_runs · n_tasks`` scores,
  ``scipy.stats.trim_mean(scores.ravel(), 0.25)`` (25 % cut from each end);
* optimality gap: ``mean(max(0, γ − x))``, how far the runs fall short of the target γ (lower is better);
* probability of improvement ``P(X > Y)``: per task ``(1/nm) Σ_ij [x_i > y_j] + ½ [x_i = y_j]`` (the
  Mann–Whitney U statistic over ``nm``), averaged over tasks;
* performance profile: for each threshold τ the fraction of runs scoring above τ, averaged over tasks;
* intervals: the stratified bootstrap — each replicate resamples the runs of every task with
  replacement, independently per task (the strata), and recomputes the statistic — with percentile
  95 % intervals.

Why written here rather than imported: ``rliable`` imports ``arch`` for its bootstrap, and ``arch``
fails to import beside pandas ≥ 3; the estimators are a few lines each, and a stratified bootstrap of a
statistic over several strata is not what ``scipy.stats.bootstrap`` offers (it resamples whole
observations of each sample). ``benchmarks/bench_stats.py`` checks these functions against rliable
itself where rliable can be imported.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from worlds.validation import LIMITS, InvalidParameter, declare, integer, real

Statistic = Callable[[np.ndarray], np.ndarray]


def as_scores(scores, name: str = "scores") -> np.ndarray:
    """``scores`` as a float array ``(n_runs, n_tasks)``; a 1-D array is one task. Refuses empty or
    non-finite input, naming ``name``."""
    x = np.asarray(scores, dtype=float)
    if x.ndim == 1:
        x = x[:, None]
    if x.ndim != 2 or x.shape[0] < 1 or x.shape[1] < 1:
        raise ValueError(f"{name} must be an array (n_runs, n_tasks) with at least one run, got shape {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ValueError(f"{name} holds a non-finite score (nan or inf)")
    return x


def mean(scores: np.ndarray) -> np.ndarray:
    """The mean over runs and tasks (the last two axes)."""
    return np.asarray(scores).mean(axis=(-2, -1))


def median(scores: np.ndarray) -> np.ndarray:
    """The median over tasks of the per-task mean scores (rliable's definition; one task: its mean)."""
    return np.median(np.asarray(scores).mean(axis=-2), axis=-1)


def iqm(scores: np.ndarray) -> np.ndarray:
    """The interquartile mean over runs and tasks: ``trim_mean(x, 0.25)`` of the pooled scores."""
    from scipy.stats import trim_mean  # imported when first used: scipy.stats takes 0.6 s to import

    x = np.asarray(scores)
    return trim_mean(x.reshape(*x.shape[:-2], -1), 0.25, axis=-1)


def optimality_gap(scores: np.ndarray, target: float = 1.0) -> np.ndarray:
    """``mean(max(0, target − x))`` over runs and tasks (lower is better)."""
    return np.maximum(0.0, target - np.asarray(scores)).mean(axis=(-2, -1))


AGGREGATES: dict[str, Statistic] = {"IQM": iqm, "median": median, "mean": mean,
                                    "optimality gap": optimality_gap}
"""The aggregates every summary reports, by name."""


@dataclass(frozen=True)
class Interval:
    """A point estimate and its confidence interval ``[low, high]``."""

    point: float
    low: float
    high: float

    def __str__(self) -> str:
        return f"{self.point:.4g} [{self.low:.4g}, {self.high:.4g}]"


BOOTSTRAP = dict(reps=integer(ge=1, le=LIMITS["bootstrap_reps"]), confidence=real(gt=0, lt=1), seed=integer(ge=0))
"""The declared bootstrap parameters of every interval function (:func:`~worlds.validation.declare`)."""

MAX_RESAMPLED = 1 << 27
"""At most this many resampled scores (1 GiB of float64) in one bootstrap: ``reps × runs × tasks``."""


def resample(scores: np.ndarray, reps: int, rng: np.random.Generator) -> np.ndarray:
    """``reps`` stratified bootstrap replicates ``(reps, n_runs, n_tasks[, ...])``: the runs of each task
    are drawn with replacement, independently per task."""
    n_runs, n_tasks = scores.shape[:2]
    if reps * scores.size > MAX_RESAMPLED:
        raise InvalidParameter(f"resample: reps = {reps} × {scores.size} scores = {reps * scores.size:,} resampled "
                               f"values: must be at most {MAX_RESAMPLED:,} (lower reps)")
    idx = rng.integers(0, n_runs, size=(reps, n_runs, n_tasks))
    tasks = np.arange(n_tasks)[None, None, :]
    return scores[idx, tasks]


def _percentiles(point, replicates: np.ndarray, confidence: float) -> tuple[np.ndarray, np.ndarray]:
    alpha = 1.0 - float(confidence)
    low, high = np.quantile(replicates, [alpha / 2, 1 - alpha / 2], axis=0)
    return np.minimum(low, point), np.maximum(high, point)


@declare(**BOOTSTRAP)
def interval(scores, statistic: Statistic = iqm, reps: int = 2000, confidence: float = 0.95,
             seed: int = 0) -> Interval:
    """``statistic(scores)`` with its stratified-bootstrap percentile interval (``reps`` replicates)."""
    x = as_scores(scores)
    point = float(statistic(x))
    replicates = np.asarray(statistic(resample(x, reps, np.random.default_rng(seed))), dtype=float)
    low, high = _percentiles(point, replicates, confidence)
    return Interval(point, float(low), float(high))


@declare(**BOOTSTRAP)
def intervals(score_dict: dict[str, np.ndarray], statistics: dict[str, Statistic] | None = None,
              reps: int = 2000, confidence: float = 0.95, seed: int = 0) -> dict[str, dict[str, Interval]]:
    """``{method: {aggregate: Interval}}`` for every method's scores and every aggregate (default
    :data:`AGGREGATES`), each with the same bootstrap seed."""
    statistics = statistics or AGGREGATES
    return {method: {name: interval(x, f, reps, confidence, seed) for name, f in statistics.items()}
            for method, x in score_dict.items()}


def probability_of_improvement(x, y) -> float:
    """``P(X > Y)`` averaged over tasks: per task ``(1/nm) Σ_ij ([x_i > y_j] + ½[x_i = y_j])``."""
    x, y = as_scores(x, "x"), as_scores(y, "y")
    if x.shape[1] != y.shape[1]:
        raise ValueError(f"x and y must cover the same tasks, got {x.shape[1]} and {y.shape[1]} columns")
    return float(_poi(x[None], y[None])[0])


def _poi(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Batched ``P(X > Y)`` for ``x (B, n, T)``, ``y (B, m, T)``."""
    greater = (x[:, :, None, :] > y[:, None, :, :]).mean(axis=(1, 2))
    equal = (x[:, :, None, :] == y[:, None, :, :]).mean(axis=(1, 2))
    return (greater + 0.5 * equal).mean(axis=-1)


@declare(**BOOTSTRAP)
def improvement_interval(x, y, reps: int = 2000, confidence: float = 0.95, seed: int = 0) -> Interval:
    """:func:`probability_of_improvement` with a stratified-bootstrap interval; ``x`` and ``y`` are
    resampled independently (as rliable does)."""
    x, y = as_scores(x, "x"), as_scores(y, "y")
    point = probability_of_improvement(x, y)
    rng = np.random.default_rng(seed)
    replicates = _poi(resample(x, reps, rng), resample(y, reps, rng))
    low, high = _percentiles(point, replicates, confidence)
    return Interval(point, float(low), float(high))


def performance_profile(scores, taus: Sequence[float]) -> np.ndarray:
    """For each τ the fraction of runs scoring above τ, averaged over tasks: ``mean_t mean_i [x_it > τ]``."""
    x = as_scores(scores)
    t = np.asarray(taus, dtype=float)
    if t.ndim != 1 or t.size == 0 or not np.all(np.isfinite(t)):
        raise ValueError(f"taus must be a non-empty 1-D array of finite thresholds, got {taus!r}")
    return (x[..., None] > t).mean(axis=(-3, -2))


@declare(**BOOTSTRAP)
def profile_band(scores, taus: Sequence[float], reps: int = 2000, confidence: float = 0.95,
                 seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The performance profile at ``taus`` with its pointwise stratified-bootstrap band ``(point, low, high)``."""
    x = as_scores(scores)
    point = performance_profile(x, taus)
    replicates = (resample(x, reps, np.random.default_rng(seed))[..., None] > np.asarray(taus, float)).mean(
        axis=(-3, -2))
    low, high = _percentiles(point, replicates, confidence)
    return point, low, high


@declare(**BOOTSTRAP)
def curve_band(curves, statistic: Statistic = iqm, reps: int = 2000, confidence: float = 0.95,
               seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A sample-efficiency curve: ``statistic`` at every point of ``curves (n_runs, n_points)`` or
    ``(n_runs, n_tasks, n_points)``, with pointwise stratified-bootstrap bands ``(point, low, high)``.

    Each replicate resamples whole runs (the same runs at every point), so the band is that of a
    curve, evaluated in chunks of points to bound the memory."""
    c = np.asarray(curves, dtype=float)
    if c.ndim == 2:
        c = c[:, None, :]
    if c.ndim != 3 or c.shape[0] < 1 or c.shape[2] < 1:
        raise ValueError(f"curves must be (n_runs, n_points) or (n_runs, n_tasks, n_points), got shape {c.shape}")
    if not np.all(np.isfinite(c)):
        raise ValueError("curves hold a non-finite value (nan or inf)")
    n_runs, n_tasks, n_points = c.shape
    point = np.asarray(statistic(np.moveaxis(c, 2, 0)), dtype=float)           # (n_points,)
    idx = np.random.default_rng(seed).integers(0, n_runs, size=(reps, n_runs, n_tasks))
    tasks = np.arange(n_tasks)[None, None, :]
    low, high = np.empty(n_points), np.empty(n_points)
    chunk = max(1, 4_000_000 // (reps * n_runs * n_tasks))   # bounded memory: the same runs for every point
    for j in range(0, n_points, chunk):
        boot = c[:, :, j:j + chunk][idx, tasks]                                # (reps, n_runs, n_tasks, chunk)
        replicates = np.asarray(statistic(np.moveaxis(boot, 3, 1)), dtype=float)   # (reps, chunk)
        low[j:j + chunk], high[j:j + chunk] = _percentiles(point[j:j + chunk], replicates, confidence)
    return point, low, high
