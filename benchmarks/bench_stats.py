"""Aggregate statistics (``skillworks.stats``) side by side with rliable on the same scores.

Scores: 3 methods × 10 runs × 5 tasks drawn once from a fixed seed. Figures:

* ``stats_point_max_abs_diff``: the largest absolute difference between our point estimates and
  rliable's (IQM, median, mean, optimality gap, probability of improvement, performance profile);
* ``stats_interval_endpoint_diff``: the largest difference between our 95 % stratified-bootstrap interval
  endpoints and rliable's, as a fraction of rliable's interval width (both with 20,000 replicates: the
  two draw different replicates, so a few per cent of Monte-Carlo disagreement is expected);
* ``stats_iqm_interval_ms``: wall time of one IQM interval with 2,000 replicates (best of 5), ours
  against rliable's ``get_interval_estimates``.

rliable (``pip install rliable "pandas<3"``, in the bench extra) needs pandas < 3 for its ``arch``
dependency; without it the peer columns are null.
"""

from __future__ import annotations

import time

import numpy as np

from benchmarks._report import emit
from skillworks import stats

TAUS = np.linspace(0.0, 1.2, 13)


def _scores() -> dict[str, np.ndarray]:
    rng = np.random.default_rng(2021)
    return {name: np.clip(rng.normal(loc, 0.25, size=(10, 5)), 0.0, None)
            for name, loc in (("A", 0.6), ("B", 0.7), ("C", 0.9))}


def _best_ms(f, repeats: int = 5) -> float:
    best = float("inf")
    for _ in range(repeats):
        t = time.perf_counter()
        f()
        best = min(best, time.perf_counter() - t)
    return 1e3 * best


def _ours(scores, reps):
    aggregates = {m: [stats.interval(x, f, reps=reps, seed=0) for f in stats.AGGREGATES.values()]
                  for m, x in scores.items()}
    poi = stats.improvement_interval(scores["C"], scores["A"], reps=reps)
    profiles = {m: stats.performance_profile(x, TAUS) for m, x in scores.items()}
    return aggregates, poi, profiles


def main() -> None:
    scores = _scores()
    reps = 20_000
    ours, our_poi, our_profiles = _ours(scores, reps)
    try:
        from rliable import library as rly
        from rliable import metrics
    except ImportError:
        emit("stats_point_max_abs_diff", None, "absolute", peer="rliable (not importable)")
        emit("stats_iqm_interval_ms", _best_ms(lambda: stats.interval(scores["A"], stats.iqm)), "ms",
             peer="rliable (not importable)")
        return
    from importlib.metadata import version

    def aggregate(x):
        return np.array([metrics.aggregate_iqm(x), metrics.aggregate_median(x), metrics.aggregate_mean(x),
                         metrics.aggregate_optimality_gap(x, 1.0)])

    points, cis = rly.get_interval_estimates(scores, aggregate, reps=reps,
                                             random_state=np.random.RandomState(0))
    poi_point, poi_ci = rly.get_interval_estimates(
        {"C,A": (scores["C"], scores["A"])}, metrics.probability_of_improvement, reps=reps,
        random_state=np.random.RandomState(0))
    poi_low, poi_high = np.ravel(poi_ci["C,A"]).astype(float)
    profiles, _ = rly.create_performance_profile(scores, TAUS, reps=10)
    point_diff = max(
        max(abs(ours[m][i].point - points[m][i]) for m in scores for i in range(4)),
        abs(our_poi.point - float(np.ravel(poi_point["C,A"])[0])),
        max(float(np.max(np.abs(our_profiles[m] - profiles[m]))) for m in scores))
    width_diff = max(
        max(max(abs(ours[m][i].low - cis[m][0, i]), abs(ours[m][i].high - cis[m][1, i]))
            / max(cis[m][1, i] - cis[m][0, i], 1e-12) for m in scores for i in range(4)),
        max(abs(our_poi.low - poi_low), abs(our_poi.high - poi_high)) / max(poi_high - poi_low, 1e-12))
    peer = f"rliable {version('rliable')}"
    emit("stats_point_max_abs_diff", point_diff, "absolute", peer=peer, peer_value=0.0, ratio=None)
    emit("stats_interval_endpoint_diff", width_diff, "fraction of the interval width", peer=peer,
         peer_value=0.0, ratio=None, reps=reps)
    x = scores["A"]
    ours_ms = _best_ms(lambda: stats.interval(x, stats.iqm, reps=2000))
    peer_ms = _best_ms(lambda: rly.get_interval_estimates({"A": x}, lambda s: np.array([metrics.aggregate_iqm(s)]),
                                                          reps=2000, random_state=np.random.RandomState(0)))
    emit("stats_iqm_interval_ms", ours_ms, "ms", peer=peer, peer_value=peer_ms, ratio=peer_ms / ours_ms,
         reps=2000)


if __name__ == "__main__":
    main()
