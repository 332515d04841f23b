"""Episodes-to-solve of the black-box optimisers on the lecture particle, side by side with pycma.

Task (the lecture particle): 200-step episodes from rest; solved = the first *evaluated*
episode with return ≥ −57.615 (within 5 % of the best known −54.871).  Every
evaluated episode counts.  Structured policy: stable linear, μ0 = 0; unstructured:
tied linear, μ0 = 1 (the lecture's starts).  Medians over seeds 1–5; a run that
has not solved within ``BUDGET`` episodes counts as unsolved (∞).  The peer,
``cma.CMAEvolutionStrategy`` run directly through its ask/tell loop (σ0 = 1, default
population), runs in the same process.

Figures: ``particle_structured_episodes`` and ``particle_unstructured_episodes``
(our best optimiser, lq-CMA-ES; peer pycma direct; ratio = ours / peer) and
``cma_episodes`` (our :class:`skills.optimizers.CMAES` in the driver on the
structured task; peer pycma direct; ratio = ours / peer).  Beside each median, the
interquartile mean over the seeds with its 95 % stratified-bootstrap interval, ours and the
peer's, and the probability that a run of ours needs fewer episodes than one of the peer's
(``benchmarks/_report.py``'s ``seed_summary``; an unsolved run counts as ``BUDGET + 1`` in the
IQM and loses to every solved run).

``python -m benchmarks.bench_es [--bo]`` (``--bo`` adds Bayesian optimisation with a
100-episode budget, which takes minutes).
"""

from __future__ import annotations

import sys
import time

import numpy as np


from skills import optimizers as O
from skills.bayesopt import BayesOpt
from skills.policies import particle_structured, particle_unstructured
from worlds.particle import SOLVED_RETURN, batch_rollout

from benchmarks._report import emit, seed_summary

SEEDS = (1, 2, 3, 4, 5)
BUDGET = 2000


def task(policy):
    def returns(X):
        X = np.atleast_2d(X)
        return batch_rollout(lambda s: policy.batch_act(X, s), n=len(X), invalid="nan")
    return returns


def optimisers(x0: np.ndarray, scale: np.ndarray) -> dict:
    return {
        "lecture ES (σ², as on the slide)": lambda s: O.LectureES(x0, 1.0, 20, 5, "slide", seed=s),
        "lecture ES (σ, corrected)": lambda s: O.LectureES(x0, 1.0, 20, 5, "sigma", seed=s),
        "CEM (20/5, α = 0.7)": lambda s: O.CEM(x0, scale, 20, 5, alpha=0.7, seed=s),
        "(1+1)-ES, 1/5 rule": lambda s: O.OnePlusOneES(x0, 1.0, scale, seed=s),
        "finite differences": lambda s: O.FiniteDifference(x0, 0.2, 0.1 * scale, normalize=True, seed=s),
        "CMA-ES (ours, σ0 = 1)": lambda s: O.CMAES(x0, 1.0, seed=s),
        "lq-CMA-ES (ours, σ0 = 0.3)": lambda s: O.CMAES(x0, 0.3, scale=scale, seed=s, surrogate=True),
    }


def episodes(make, returns, seed: int, budget: int = BUDGET) -> float:
    r = O.maximize(None, make(seed), max_evals=budget, batch=returns, target=SOLVED_RETURN, progress=False)
    return float(r.solved_at) if r.solved_at is not None else float("inf")


def pycma_direct(x0: np.ndarray, returns, seed: int, budget: int = BUDGET) -> float:
    import cma

    es = cma.CMAEvolutionStrategy(x0, 1.0, {"seed": seed, "verbose": -9})
    n = 0
    while n < budget and not es.stop():
        X = es.ask()
        R = returns(np.asarray(X))
        hit = np.flatnonzero(R >= SOLVED_RETURN)
        if hit.size:
            return float(n + hit[0] + 1)
        n += len(X)
        es.tell(X, list(np.where(np.isfinite(R), -R, 1e300)))
    return float("inf")


def fmt(v: float) -> str:
    return "never" if not np.isfinite(v) else f"{v:.0f}"


def main() -> None:
    with_bo = "--bo" in sys.argv[1:]
    cases = {"structured": (particle_structured(), np.zeros(6)),
             "unstructured": (particle_unstructured(), np.ones(6))}
    medians: dict[tuple[str, str], float] = {}
    runs: dict[tuple[str, str], list[float]] = {}
    print(f"Particle, episodes to a return ≥ {SOLVED_RETURN} (median of seeds {SEEDS}, budget {BUDGET})")
    print(f"{'optimiser':36s} {'task':13s} {'median':>7s}  per seed                          time")
    for case, (policy, x0) in cases.items():
        returns = task(policy)
        scale = policy.param_scale()
        rows = dict(optimisers(x0, scale))
        if with_bo:
            lo, hi = x0 - 3 * scale, x0 + 3 * scale
            rows["BayesOpt (botorch, 100 episodes)"] = lambda s, lo=lo, hi=hi, x0=x0: BayesOpt((lo, hi), x0=x0, seed=s)
        for name, make in rows.items():
            t = time.perf_counter()
            budget = 100 if name.startswith("BayesOpt") else BUDGET
            per_seed = runs[name, case] = [episodes(make, returns, s, budget) for s in SEEDS]
            medians[name, case] = float(np.median(per_seed))
            print(f"{name:36s} {case:13s} {fmt(medians[name, case]):>7s}  {[fmt(v) for v in per_seed]!s:34s}"
                  f"{time.perf_counter() - t:5.1f} s", flush=True)
        t = time.perf_counter()
        per_seed = runs["pycma (direct)", case] = [pycma_direct(x0, returns, s) for s in SEEDS]
        medians["pycma (direct)", case] = float(np.median(per_seed))
        print(f"{'pycma (direct), σ0 = 1':36s} {case:13s} {fmt(medians['pycma (direct)', case]):>7s}  "
              f"{[fmt(v) for v in per_seed]!s:34s}{time.perf_counter() - t:5.1f} s", flush=True)

    best = "lq-CMA-ES (ours, σ0 = 0.3)"

    def finite(v):
        return v if np.isfinite(v) else None

    def summary(name: str, case: str) -> dict:
        return seed_summary(runs[name, case], runs["pycma (direct)", case], higher_is_better=False,
                            cap=BUDGET + 1, peer_cap=BUDGET + 1)

    for case in cases:
        ours, peer = medians[best, case], medians["pycma (direct)", case]
        emit(f"particle_{case}_episodes", finite(ours), "episodes", "pycma (direct)", finite(peer),
             ours / peer if np.isfinite(ours) and np.isfinite(peer) else None, **summary(best, case))
    ours, peer = medians["CMA-ES (ours, σ0 = 1)", "structured"], medians["pycma (direct)", "structured"]
    emit("cma_episodes", finite(ours), "episodes", "cma", finite(peer),
         ours / peer if np.isfinite(ours) and np.isfinite(peer) else None,
         **summary("CMA-ES (ours, σ0 = 1)", "structured"))


if __name__ == "__main__":
    main()
