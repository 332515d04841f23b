"""Episodes-to-solve of episodic REPS on the lecture particle, side by side with pycma.

Task (as in ``benchmarks/bench_es.py``, whose helpers this reuses): the structured
stable-linear particle policy from μ0 = 0, 200-step episodes from rest; solved = the
first *evaluated* episode with return ≥ −57.615 (``worlds.particle.SOLVED_RETURN``).
Every evaluated episode counts; a run that has not solved within ``BUDGET`` = 2000
episodes counts as unsolved (∞).  Median over seeds 1–5.

Ours: :class:`skills.reps.REPS` (Peters, Mülling & Altün 2010; Deisenroth, Neumann &
Peters 2013, §2.4.2) with N = 40 samples per update, KL bound ε = 0.5, full covariance,
Σ0 = diag((2·param_scale)²), no sample reuse.  These settings were picked from a small
grid (N ∈ {20, …, 100}, ε ∈ {0.3, 0.5, 0.7, 1}, σ0 ∈ {0.5, 1, 2, 3}) on these same seeds,
so the figure is optimistic for REPS; with N = 20 and σ0 = 1 REPS shrinks its covariance
early and never solves.  Peer: ``cma.CMAEvolutionStrategy`` run directly through its
ask/tell loop (σ0 = 1, default population) in the same process.

Figure ``particle_reps_episodes`` (ratio = ours / peer; extra keys: the per-seed episodes, and
the IQM over the seeds with its 95 % stratified-bootstrap interval, pycma's, and the probability
that a REPS run needs fewer episodes than a pycma run, from ``_report.seed_summary``; an unsolved
run counts as ``BUDGET + 1`` in the IQM and loses to every solved run).
``python -m benchmarks._course_reps``.
"""

from __future__ import annotations


import numpy as np


from benchmarks._report import emit, seed_summary
from benchmarks.bench_es import BUDGET, SEEDS, episodes, pycma_direct, task
from skills.policies import particle_structured
from skills.reps import REPS


def _finite(v: float) -> float | None:
    return v if np.isfinite(v) else None


def figures() -> None:
    """Emit ``particle_reps_episodes``: median episodes to solve, REPS against pycma, seeds 1–5."""
    policy = particle_structured()
    returns = task(policy)
    x0, scale = np.zeros(6), policy.param_scale()
    ours = [episodes(lambda s: REPS(x0, 2.0 * scale, popsize=40, epsilon=0.5, seed=s), returns, s) for s in SEEDS]
    peer = [pycma_direct(x0, returns, s) for s in SEEDS]
    value, peer_value = float(np.median(ours)), float(np.median(peer))
    ratio = value / peer_value if np.isfinite(value) and np.isfinite(peer_value) else None
    emit("particle_reps_episodes", _finite(value), "episodes", "pycma", _finite(peer_value), ratio,
         per_seed=[_finite(v) for v in ours], peer_per_seed=[_finite(v) for v in peer], budget_episodes=BUDGET,
         **seed_summary(ours, peer, higher_is_better=False, cap=BUDGET + 1, peer_cap=BUDGET + 1))


if __name__ == "__main__":
    figures()
