"""PILCO's cart-pole swing-up from a handful of trials: four figures of the room's loop.

The loop of :func:`skillworks.tasks.cartpole.trials.swingup_trials` (a random trial, then a GP
on state changes with sin/cos inputs and control-limited iLQR on its mean with time-varying
feedback, two plans ranked by their particle expected cost under the GP) on
``worlds/CartPoleSwingUp-v0`` (pole 0.6 m, 10 N, 4-s episodes).  Per replicate (seed):

* ``cartpole_swingup_trials`` — real trials, the random one and the scoring controller's own
  included, until the controller solves ≥ 90 % of 100 held-out starts (a start is solved when
  the tip stays within 0.15 m of the upright tip for the last second); median over the
  replicates with its 95 % bootstrap interval (a replicate unsolved within 10 trials counts as
  11); goal ≤ 3.  Peers, **recorded from their papers, not run here**: GP-MPC (Kamthe &
  Deisenroth 2018) 3 trials, PILCO (Deisenroth & Rasmussen 2011) ≈ 5 (+1 random),
  Black-DROPS (Chatzilygeroudis et al. 2017) ≈ 5 — each under its own success rule.
* ``cartpole_swingup_data_seconds`` — the seconds of real interaction (4 s per trial) of the
  solved replicates, median.
* ``cartpole_swingup_replicates_solved`` — replicates solved within 10 trials.
* ``cartpole_swingup_wall_seconds`` — wall-clock seconds per replicate, median (goal ≤ 600 on 2 cores).

The default run has 3 replicates (seeds 1–3) to stay within the 30-minute budget of a
benchmark; ``--full`` runs the 10 replicates (seeds 1–10).

``python -m benchmarks._microdata_cartpole [--full]``
"""

from __future__ import annotations

import sys

import numpy as np
import torch

from benchmarks._report import emit
from skillworks import stats
from skillworks.tasks.cartpole.trials import SwingUpConfig, swingup_trials

DEFAULT_SEEDS = (1, 2, 3)
FULL_SEEDS = tuple(range(1, 11))
RECORDED_RESULTS = "recorded from the papers, not run here: GP-MPC 3 trials, PILCO ≈ 5 (+1 random), Black-DROPS ≈ 5"


def figures(full: bool = False) -> None:
    """Run the replicates (progress on stdout) and emit the four figures."""
    torch.set_num_threads(1)
    seeds = FULL_SEEDS if full else DEFAULT_SEEDS
    config = SwingUpConfig()
    print(f"cart-pole swing-up: {len(seeds)} replicates (seeds {seeds[0]}–{seeds[-1]})"
          f"{'' if full else '; --full runs 10'}", flush=True)
    runs = [swingup_trials(s, config, progress=lambda line: print("  " + line, flush=True)) for s in seeds]
    trials = [r["trials"] for r in runs]
    counted = np.array([t if t is not None else config.max_trials + 1 for t in trials], dtype=float)
    ci = stats.interval(counted, lambda x: np.median(x.reshape(*x.shape[:-2], -1), axis=-1), seed=0)
    emit("cartpole_swingup_trials", ci.point, "trials", "GP-MPC (Kamthe & Deisenroth 2018), recorded", 3.0,
         ci.point / 3.0, median_low=ci.low, median_high=ci.high, per_seed=trials, replicates=len(seeds),
         unsolved_counted_as=config.max_trials + 1, goal=3, pilco_recorded=5, black_drops_recorded=5,
         recorded_peers=RECORDED_RESULTS, full=full)
    solved = [r["data_seconds"] for r in runs if r["trials"] is not None]
    emit("cartpole_swingup_data_seconds", float(np.median(solved)) if solved else None, "s of real interaction",
         "GP-MPC, recorded", 9.0, float(np.median(solved)) / 9.0 if solved else None,
         per_seed=[r["data_seconds"] if r["trials"] is not None else None for r in runs],
         pilco_recorded="15–17.5", black_drops_recorded=20)
    emit("cartpole_swingup_replicates_solved", sum(t is not None for t in trials), f"of {len(seeds)}",
         "Black-DROPS, recorded (93 % of 120 replicates)", 0.93 * len(seeds), None, within_trials=config.max_trials)
    wall = [r["wall_seconds"] for r in runs]
    emit("cartpole_swingup_wall_seconds", round(float(np.median(wall)), 1), "s per replicate", None, None, None,
         per_seed=[round(w, 1) for w in wall], goal=600)


if __name__ == "__main__":
    figures(full="--full" in sys.argv[1:])
