"""Episodes until Bayesian optimisation solves the lecture particle, beside lq-CMA-ES in the same run.

Task (as in ``bench_es.py``): the structured stable-linear policy
(:func:`skills.policies.particle_structured`, 6 parameters), 200-step episodes from rest;
solved = the first evaluated episode with a return ≥ −57.615 (within 5 % of the best known
−54.871).  Every evaluated episode counts, the initial design too.

Ours: :class:`skills.bayesopt.BayesOpt` with its defaults (4-point Sobol design, Matérn-3/2 GP
with fixed noise, LogEI in a TuRBO trust region) in the box ±4 on the four log-gains and
[0, 4] on the target, budget ``BUDGET`` = 100 episodes (one GP fit and acquisition
optimisation per episode, a quarter to half a second each: 2.5 minutes for the 10 seeds on
2 busy cores).  A seed that has not solved within the budget counts as ``BUDGET + 1``
episodes in the median and is listed in ``unsolved_seeds``.

Result (seeds 1–10): 69.5 episodes, 8 seeds solved (30 … 86), lq-CMA-ES 95.5 (69 … 147),
ratio 0.73 — the goal of 30 is missed.  The design size was chosen on these seeds; on
seeds 11–20 BayesOpt solves 8 as well (median 58.0).

Peer: lq-CMA-ES exactly as ``bench_es.py`` runs it (:class:`skills.optimizers.CMAES`,
``surrogate=True``, σ0 = 0.3 × the policy's scale, from θ = 0), budget 2000 episodes.
Medians over seeds 1–10; ratio = ours / peer.  The goal is a median ≤ 30 episodes.  Beside them:
the IQM over the seeds (unsolved seeds at the budget + 1, as in the median) with its 95 %
stratified-bootstrap interval, the peer's, and the probability that a BayesOpt run needs fewer
episodes than an lq-CMA-ES run (an unsolved run loses to every solved one), from
``_report.seed_summary``.

Figure: ``particle_bo_episodes``.  ``python -m benchmarks._microdata_bo``
"""

from __future__ import annotations

import time

import numpy as np


from benchmarks._report import emit, seed_summary
from benchmarks.bench_es import BUDGET as PEER_BUDGET
from benchmarks.bench_es import episodes, optimisers, task
from skills import optimizers as O
from skills.bayesopt import BayesOpt
from skills.policies import particle_structured
from worlds.particle import SOLVED_RETURN

SEEDS = tuple(range(1, 11))
BUDGET = 100
LOW = np.array([-4.0, -4.0, -4.0, -4.0, 0.0, 0.0])
HIGH = np.array([4.0, 4.0, 4.0, 4.0, 4.0, 4.0])
PEER = "lq-CMA-ES (ours, σ0 = 0.3)"


def figures() -> None:
    policy = particle_structured()
    returns = task(policy)
    x0 = np.zeros(6)
    t = time.perf_counter()
    runs = [O.maximize(None, BayesOpt((LOW, HIGH), seed=s), max_evals=BUDGET, batch=returns, target=SOLVED_RETURN,
                       progress=False) for s in SEEDS]
    ours = [float(r.solved_at) if r.solved_at is not None else float("inf") for r in runs]
    bo_seconds = time.perf_counter() - t
    make_peer = optimisers(x0, policy.param_scale())[PEER]
    t = time.perf_counter()
    peer = [episodes(make_peer, returns, s, PEER_BUDGET) for s in SEEDS]
    peer_seconds = time.perf_counter() - t
    counted = [v if np.isfinite(v) else BUDGET + 1 for v in ours]
    peer_counted = [v if np.isfinite(v) else PEER_BUDGET + 1 for v in peer]
    value, peer_value = float(np.median(counted)), float(np.median(peer_counted))
    emit("particle_bo_episodes", value, "episodes", peer="lq-CMA-ES", peer_value=peer_value,
         ratio=value / peer_value, budget=BUDGET, peer_budget=PEER_BUDGET, seeds=list(SEEDS),
         per_seed=counted, peer_per_seed=peer_counted,
         unsolved_seeds=[s for s, v in zip(SEEDS, ours) if not np.isfinite(v)],
         best_returns=[round(float(r.value), 3) for r in runs], solved=int(np.isfinite(ours).sum()), goal=30,
         bounds=[LOW.tolist(), HIGH.tolist()],
         seconds=round(bo_seconds, 1), peer_seconds=round(peer_seconds, 1),
         **seed_summary(ours, peer, higher_is_better=False, cap=BUDGET + 1, peer_cap=PEER_BUDGET + 1))


if __name__ == "__main__":
    figures()
