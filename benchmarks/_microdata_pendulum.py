"""Model-based micro-data swing-up of the pendulum, and guided policy search: two figures.

* ``pendulum_swingup_model_based_episodes`` — real 100-step episodes (the random first one
  included) until an episode is held within 0.1 rad of upright for its last 20 steps, by the
  GP + iLQR-MPC loop of :func:`benchmarks.experiments.microdata_pendulum.pendulum_swingup`; median over
  seeds 1–10 (goal ≤ 10).  Peer: the course's tabular Q-learning swing-up, the first training
  budget of 125, 250, 500, … episodes (of 200 steps) whose greedy episode is held by the same
  rule (:func:`~benchmarks.experiments.microdata_pendulum.qlearning_episodes`), median over the same seeds.
  Beside the medians: the IQM over the seeds with its 95 % stratified-bootstrap interval, the
  peer's, and the probability that a model-based run needs fewer episodes than a Q-learning run
  (``_report.seed_summary``; a run that is never held counts as one episode more than its budget,
  13 or 4001, in the IQM and loses to every held run).
* ``gps_policy_success`` — the fraction of 100 held-out uniform starts (reset seeds 10⁶ + i)
  from which the MLP distilled by guided policy search (:mod:`skills.gps`, 30 training starts,
  3 supervised rounds, on the true model) ends held; peer: iLQR-MPC on the true model from the
  same starts (goal ≥ 0.9).

``python -m benchmarks._microdata_pendulum``
"""

from __future__ import annotations

import time

import numpy as np


from benchmarks._report import emit, seed_summary
from skills.gps import GPSConfig
from skills.lqr import MPCConfig
from benchmarks.experiments.microdata_pendulum import MicrodataConfig, gps_success, pendulum_swingup, qlearning_episodes

SEEDS = tuple(range(1, 11))
Q_BUDGETS = (125, 250, 500, 1000, 2000, 4000)
"""The Q-learning training budgets tried in turn (episodes of 200 steps)."""
GPS = GPSConfig(rounds=3, hidden=(64, 64), obs_scale=(1.0, 1.0, 8.0), epochs=2000, samples=3,
                mpc=MPCConfig(horizon=30, replan_every=5, iterations=5))


def figures() -> None:
    """Run both experiments and emit their figures."""
    t = time.process_time()
    config = MicrodataConfig()
    runs = [pendulum_swingup(s, config) for s in SEEDS]
    eps = [r["episodes"] if r["held"] else None for r in runs]
    ours = float(np.median([e if e is not None else np.inf for e in eps]))
    t_mb = time.process_time() - t
    t = time.process_time()
    q = [qlearning_episodes(s, Q_BUDGETS)["episodes"] for s in SEEDS]
    peer = float(np.median([e if e is not None else np.inf for e in q]))
    finite = np.isfinite(ours) and np.isfinite(peer)
    emit("pendulum_swingup_model_based_episodes", ours if np.isfinite(ours) else None, "episodes",
         "tabular Q-learning (course.qlearning_swingup, 200-step episodes)", peer if np.isfinite(peer) else None,
         ours / peer if finite else None, per_seed=eps, peer_per_seed=q, seeds=len(SEEDS),
         cpu_s=round(t_mb, 1), peer_cpu_s=round(time.process_time() - t, 1),
         **seed_summary(eps, q, higher_is_better=False, cap=config.max_episodes + 1, peer_cap=Q_BUDGETS[-1] + 1))
    t = time.process_time()
    res = gps_success(seed=0, starts=30, n_test=100, peer=True, config=GPS)
    emit("gps_policy_success", res["gps"], "fraction held", "iLQR-MPC on the true model", res["mpc"],
         res["gps"] / res["mpc"] if res["mpc"] else None, starts=30, held_out=100,
         guiding_held=res["trajectories_held"], losses=[round(v, 4) for v in res["losses"]],
         cpu_s=round(time.process_time() - t, 1))


if __name__ == "__main__":
    figures()
