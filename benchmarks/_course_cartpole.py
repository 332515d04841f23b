"""CartPole-v1 REINFORCE trained to a stability criterion, against the earlier stop-at-the-first-500 protocol.

Ours (:func:`skillworks.experiments.course.cartpole_reinforce` with
:data:`~skillworks.experiments.course.CARTPOLE_REINFORCE`): a (32,) tanh MLP trained until
the mean length of the last 100 episodes reaches 475 (Gymnasium's CartPole-v1 reward
threshold) or ``BUDGET`` episodes, then the greedy policy's mean length over 100
evaluation episodes.  The peer is the earlier protocol on the same seeds: the fixed-step
REINFORCE of :data:`~skillworks.experiments.course.FIRST_500_REINFORCE`, stopped at its
first 500-step episode, then the same greedy evaluation.

Figures (medians over ``SEEDS``):

* ``cartpole_reinforce_criterion_episode`` — the episode at which the last-100 mean
  reaches 475; a seed that never does counts as ``BUDGET + 1`` (listed in ``not_met``).
  No peer (the earlier protocol has no criterion).
* ``cartpole_reinforce_greedy_mean`` — greedy mean length; peer: the earlier protocol's.
* ``cartpole_reinforce_first_500_episode`` — ours' first 500-step episode, for contrast;
  peer: the earlier protocol's (the same quantity, where it stops).

Beside each median: the IQM over the seeds with its 95 % stratified-bootstrap interval (and the
peer's), and the probability that a run of ours beats one of the peer's — fewer episodes, or a longer
greedy mean (``_report.seed_summary``; a seed that misses counts as ``BUDGET + 1`` in the IQM, as in
the median, and loses to every seed that does not).

``python -m benchmarks._course_cartpole [--seeds K] [--first-seed S] [--budget N] [--workers W]``
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from concurrent.futures import ProcessPoolExecutor


from benchmarks._report import emit, seed_summary

BUDGET = 1000
SEEDS = (10, 11, 12, 13, 14)
"""Seeds 0–9 were used to choose the settings; the figures come from these other five."""
PEER = "REINFORCE, fixed step 0.01, stopped at the first 500-step episode"


def run(job: tuple[str, int, int]) -> dict:
    """One training run: ``protocol`` ("criterion" or "first_500"), seed, budget → its report and seconds."""
    protocol, seed, budget = job
    import torch

    torch.set_num_threads(1)
    from skillworks.experiments import course

    config = course.CARTPOLE_REINFORCE if protocol == "criterion" else course.FIRST_500_REINFORCE
    start = time.perf_counter()
    res = course.cartpole_reinforce(seed, budget, config, stop=protocol)
    return {"protocol": protocol, "seed": seed, "seconds": time.perf_counter() - start, **res}


def figures(seeds: tuple[int, ...] = SEEDS, budget: int = BUDGET, workers: int = 2) -> None:
    """Emit the three CartPole REINFORCE figures (medians over ``seeds``)."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    jobs = [(protocol, s, budget) for s in seeds for protocol in ("criterion", "first_500")]
    with ProcessPoolExecutor(max_workers=workers) as pool:
        results = []
        for r in pool.map(run, jobs):
            results.append(r)
            print("run", {k: round(v, 1) if isinstance(v, float) else v for k, v in r.items()},
                  file=sys.stderr, flush=True)
    ours = [r for r in results if r["protocol"] == "criterion"]
    peer = [r for r in results if r["protocol"] == "first_500"]
    criterion = [r["criterion_at"] if r["criterion_at"] is not None else budget + 1 for r in ours]
    common = {"seeds": list(seeds), "budget_episodes": budget,
              "seconds_per_seed": round(statistics.mean(r["seconds"] for r in ours), 1)}
    emit("cartpole_reinforce_criterion_episode", statistics.median(criterion), "episodes",
         per_seed=criterion, not_met=[r["seed"] for r in ours if r["criterion_at"] is None], goal_at_most=400,
         **common, **seed_summary([r["criterion_at"] for r in ours], cap=budget + 1))
    greedy, peer_greedy = statistics.median(r["greedy_mean"] for r in ours), statistics.median(
        r["greedy_mean"] for r in peer)
    emit("cartpole_reinforce_greedy_mean", greedy, "steps", peer=PEER, peer_value=peer_greedy,
         ratio=greedy / peer_greedy, per_seed=[r["greedy_mean"] for r in ours],
         peer_per_seed=[r["greedy_mean"] for r in peer], eval_episodes=100, goal_at_least=475, **common,
         **seed_summary([r["greedy_mean"] for r in ours], [r["greedy_mean"] for r in peer]))
    first = [r["first_500_at"] if r["first_500_at"] is not None else budget + 1 for r in ours]
    peer_first = [r["first_500_at"] if r["first_500_at"] is not None else budget + 1 for r in peer]
    emit("cartpole_reinforce_first_500_episode", statistics.median(first), "episodes", peer=PEER,
         peer_value=statistics.median(peer_first), ratio=statistics.median(first) / statistics.median(peer_first),
         per_seed=first, peer_per_seed=peer_first, **common,
         **seed_summary([r["first_500_at"] for r in ours], [r["first_500_at"] for r in peer], higher_is_better=False,
                        cap=budget + 1, peer_cap=budget + 1))


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=len(SEEDS))
    parser.add_argument("--first-seed", type=int, default=SEEDS[0])
    parser.add_argument("--budget", type=int, default=BUDGET)
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    figures(tuple(range(args.first_seed, args.first_seed + args.seeds)), args.budget, args.workers)
