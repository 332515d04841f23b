"""Model-based continuous mountain car: one figure.

* ``mountaincar_model_based_episodes`` — real episodes of Gymnasium's ``MountainCarContinuous-v0``
  (the random first one included) until an episode's return is > 90, by the feature-linear model
  + deadline iLQR-MPC loop of
  :func:`benchmarks.experiments.microdata_mountaincar.mountaincar_model_based`; median over
  seeds 1–10 (goal ≤ 10).  Peer: the lecture ES on a linear policy
  (:func:`skillworks.experiments.course.mountaincar`, population 100, 10 elites), its first
  episode with a return > 90 (``solved_at``), median over the same seeds.  Beside the medians: the
  IQM over the seeds with its 95 % stratified-bootstrap interval, the peer's, and the probability
  that a model-based run needs fewer episodes than an ES run (``_report.seed_summary``; an unsolved
  run counts as its budget + 1, 11 or 1001 episodes, in the IQM and loses to every solved run).

``python -m benchmarks._microdata_mountaincar``
"""

from __future__ import annotations

import time

import numpy as np


from benchmarks._report import emit, seed_summary
from skillworks.experiments.course import mountaincar
from benchmarks.experiments.microdata_mountaincar import MountainCarConfig, mountaincar_model_based

SEEDS = tuple(range(1, 11))
ES_POPSIZE, ES_ITERATIONS = 100, 10
"""The peer's lecture ES: population and iterations (a budget of 1000 episodes)."""


def _median(values: list[int | None]) -> float | None:
    """The median with an unsolved seed (``None``) counted as infinitely many episodes."""
    m = float(np.median([np.inf if v is None else v for v in values]))
    return m if np.isfinite(m) else None


def figures() -> None:
    """Run both methods on every seed and emit the figure."""
    t = time.process_time()
    config = MountainCarConfig()
    runs = [mountaincar_model_based(s, config) for s in SEEDS]
    ours = [r["episodes"] for r in runs]
    t_mb = time.process_time() - t
    t = time.process_time()
    peers = [mountaincar(seed=s, popsize=ES_POPSIZE, max_iter=ES_ITERATIONS)["solved_at"] for s in SEEDS]
    value, peer = _median(ours), _median(peers)
    emit("mountaincar_model_based_episodes", value, "episodes",
         "lecture ES on a linear policy (course.mountaincar)", peer,
         value / peer if value is not None and peer is not None else None,
         per_seed=ours, peer_per_seed=peers, seeds=len(SEEDS),
         solved_returns=[round(r["returns"][-1], 2) for r in runs],
         cpu_s=round(t_mb, 1), peer_cpu_s=round(time.process_time() - t, 1),
         **seed_summary(ours, peers, higher_is_better=False, cap=config.max_episodes + 1,
                        peer_cap=ES_POPSIZE * ES_ITERATIONS + 1))


if __name__ == "__main__":
    figures()
