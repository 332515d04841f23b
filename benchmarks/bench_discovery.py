"""Discovered options on the four rooms: does adding them to the primitives help SMDP Q-learning and planning?

Setting: the four rooms of Sutton, Precup & Singh (1999) with deterministic moves
(``--slip 0.3333`` gives their stochastic moves, where few runs get within 1.1× optimal before
the episode cap), γ = 0.9, reward 1 on reaching the goal, start in the upper-left corner,
``N_GOALS`` goal cells drawn at random (generator seed 0) from the other cells, learner seeds
``SEEDS``.  Every method discovers ``2 K`` options once, from the goal-free dynamics, and they
are reused for every goal:

* ``betweenness`` — subgoal options of ``K`` betweenness bottlenecks (known graph and model);
* ``eigenoptions`` — ``±`` the first ``K`` non-trivial normalised-Laplacian eigenvectors (known);
* ``covering`` — ``K`` covering-option edges, one point option each way (known);
* ``sr`` — ``±`` the top ``K`` eigenvectors of the successor representation learned by TD
  from a ``SR_STEPS``-step uniformly random walk, policies planned on that walk's
  empirical model (no model given).

Per method, one JSON line ``discovery_<method>_episodes``: SMDP Q-learning
(:class:`options.learners.QLearning`, ε = 0.1, α = 1/8, Q₀ = 0, on
:class:`options.env.OptionsEnv`, episodes cut at ``MAX_STEPS`` steps) over primitives +
the method's options; value = median over goals × seeds of the episodes until the greedy
policy's exact expected steps from the start (option models with γ = 1, evaluated after
every episode) are within 1.1× the optimal expected steps; a run that never gets there
within ``MAX_EPISODES`` counts as ``MAX_EPISODES`` and is reported in ``censored``.
Peer: the same with primitives alone; ratio = options / primitives (below 1: options help).
Extra keys: ``first_episode_steps`` (median primitive steps of episode 1, and the
primitives' ``peer_first_episode_steps``; ``…_p90`` their 90th percentiles: options whose
initiation sets cover the map can trap random exploration far from a goal),
``final_ratio`` / ``peer_final_ratio`` (median of the greedy policy's expected steps over the
optimal ones when the run stopped: how far off the censored runs are), ``sweeps`` /
``peer_sweeps`` (median over goals of SMDP value-iteration sweeps until every state's value
is within 1% of V*), and the number of options.

Usage: ``python benchmarks/bench_discovery.py`` (``--seeds N``, ``--goals N`` to shrink it, ``--slip p``).
About 1.5 minutes of CPU time for either move rule (single process).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks._report import emit  # noqa: E402
from options.discovery import discover, empirical_model  # noqa: E402
from options.env import OptionsEnv  # noqa: E402
from options.learners import QLearning  # noqa: E402
from options.models import (TabularMDP, iterations_to_accuracy, min_expected_steps, option_model,  # noqa: E402
                            option_models, primitive_options, smdp_value_iteration)
from options.transition import Transition  # noqa: E402
from worlds.grid import GridWorld, slip_model, successor_table  # noqa: E402
from worlds.layouts import FOUR_ROOMS, START  # noqa: E402

SLIP = 0.0
"""Default probability that another move replaces the intended one."""
GAMMA = 0.9
K = 4
N_GOALS = 10
SEEDS = (1, 2, 3, 4, 5)
MAX_EPISODES = 400
MAX_STEPS = 20_000
TOLERANCE = 1.1
SR_STEPS = 50_000
METHODS = ("betweenness", "eigenoptions", "covering", "sr")


def random_walk(P: np.ndarray, steps: int, seed: int = 0) -> list[Transition]:
    """Uniformly random actions under ``P`` from state 0."""
    rng = np.random.default_rng(seed)
    cum = np.cumsum(P, axis=2)
    actions = rng.integers(P.shape[1], size=steps).tolist()
    u = rng.random(steps).tolist()
    s, out = 0, []
    for a, x in zip(actions, u):
        t = min(int(np.searchsorted(cum[s, a], x, side="right")), P.shape[0] - 1)
        out.append(Transition.step(s, a, 0.0, t, GAMMA))
        s = t
    return out


def option_sets(slip: float) -> dict[str, list]:
    """Each method's options, discovered once on the goal-free four rooms."""
    n = FOUR_ROOMS.n_cells
    P = slip_model(successor_table(FOUR_ROOMS), np.zeros(n, bool), slip)
    walk = random_walk(P, SR_STEPS)
    sets = {}
    for method in METHODS:
        if method == "sr":
            sets[method] = discover(method, empirical_model(walk, n, 4), walk, K)
        else:
            sets[method] = discover(method, P, FOUR_ROOMS, K)
    return sets


class GreedySteps:
    """Exact expected primitive steps from ``start`` of the greedy policy over ``options`` (cached models)."""

    def __init__(self, mdp: TabularMDP, options: list, start: int):
        steps_mdp = TabularMDP(mdp.P, np.ones_like(mdp.R), mdp.terminal)
        models = [option_model(steps_mdp, o, 1.0) for o in options]
        self.D = np.stack([m[0] for m in models])               # [o, s] expected duration
        self.S = np.stack([m[1] for m in models])               # [o, s, s'] stop distribution (goal column 0)
        self.init = np.stack([o.init for o in options], axis=1)
        self.terminal, self.start = mdp.terminal, start
        self.rows = np.arange(mdp.n_states)

    def __call__(self, q: np.ndarray) -> float:
        choice = np.argmax(np.where(self.init, q, -np.inf), axis=1)     # lowest index among ties
        S = self.S[choice, self.rows]
        S[self.terminal] = 0.0
        reach = np.zeros(len(S), bool)
        reach[self.start] = True
        while True:
            grown = reach | (S[reach] > 1e-15).any(axis=0)
            if (grown == reach).all():
                break
            reach = grown
        live = reach & ~self.terminal
        leaks = (1.0 - S.sum(axis=1) > 1e-12) & live
        proper = leaks.copy()
        while True:
            grown = proper | (live & ((S[:, proper] > 1e-15).any(axis=1)))
            if (grown == proper).all():
                break
            proper = grown
        if not proper[live].all():
            return float("inf")
        idx = np.flatnonzero(live)
        A = np.eye(len(idx)) - S[np.ix_(idx, idx)]
        T = np.linalg.solve(A, self.D[choice[idx], idx])
        return float(T[np.searchsorted(idx, self.start)])


def learning_run(goal: tuple[int, int], options: list, seed: int, slip: float) -> tuple[int, int, float]:
    """``(steps of episode 1, episodes until greedy ≤ 1.1 × optimal or MAX_EPISODES, last greedy / optimal)``."""
    world = GridWorld(FOUR_ROOMS, start=START, goal=goal, slip=slip)
    mdp = TabularMDP.from_env(world)
    start = FOUR_ROOMS.index[START]
    optimal = min_expected_steps(mdp)[start]
    evaluate = GreedySteps(mdp, options, start)
    learner = QLearning(world.n_cells, len(options), alpha=0.125, epsilon=0.1, seed=seed)
    reached: list[int] = []
    last = [np.inf]

    def keep_going(stats: dict) -> bool:
        last[0] = evaluate(learner.q)
        if last[0] <= TOLERANCE * optimal:
            reached.append(learner.num_episodes)
            return False
        return True

    learner.learn(OptionsEnv(world, options, GAMMA, max_steps=MAX_STEPS), total_episodes=MAX_EPISODES,
                  callback=keep_going)
    return int(learner.episode_stats[0]["steps"]), (reached[0] if reached else MAX_EPISODES), last[0] / optimal


def planning_sweeps(goal: tuple[int, int], options: list, slip: float) -> int:
    """SMDP value-iteration sweeps until every value is within 1% of V* (primitives + ``options``)."""
    mdp = TabularMDP.from_env(GridWorld(FOUR_ROOMS, start=START, goal=goal, slip=slip))
    models = option_models(mdp, options, GAMMA)
    V_star, _ = smdp_value_iteration(option_models(mdp, options[:4], GAMMA), mdp.terminal, tol=1e-12)
    _, hist = smdp_value_iteration(models, mdp.terminal, tol=1e-12)
    return int(iterations_to_accuracy(hist, V_star, rel=0.01))


def main(argv: list[str] | None = None) -> list[dict]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=len(SEEDS), help="learner seeds 1 … N")
    parser.add_argument("--goals", type=int, default=N_GOALS, help="random goal cells")
    parser.add_argument("--slip", type=float, default=SLIP,
                        help="probability that another move replaces the intended one")
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    rng = np.random.default_rng(0)
    cells = [c for c in FOUR_ROOMS.cells if c != START]
    goals = [cells[i] for i in rng.choice(len(cells), size=args.goals, replace=False)]
    seeds = range(1, args.seeds + 1)
    prims = primitive_options(FOUR_ROOMS.n_cells, 4)
    variants = {"primitives": prims} | {m: prims + opts for m, opts in option_sets(args.slip).items()}
    results = {}
    for name, options in variants.items():
        runs = [learning_run(g, options, s, args.slip) for g in goals for s in seeds]
        sweeps = [planning_sweeps(g, options, args.slip) for g in goals]
        results[name] = {"first": [r[0] for r in runs], "episodes": [r[1] for r in runs],
                         "final": [r[2] for r in runs], "sweeps": sweeps}
        print(f"# {name}: {time.perf_counter() - t0:.0f} s", file=sys.stderr, flush=True)
    base = results["primitives"]
    lines = []
    for method in METHODS:
        r = results[method]
        value, peer = float(np.median(r["episodes"])), float(np.median(base["episodes"]))
        lines.append(emit(
            f"discovery_{method}_episodes", value, f"episodes to greedy ≤ {TOLERANCE}× optimal (median)",
            peer="primitives only", peer_value=peer, ratio=value / peer,
            censored=sum(e >= MAX_EPISODES for e in r["episodes"]),
            peer_censored=sum(e >= MAX_EPISODES for e in base["episodes"]),
            first_episode_steps=float(np.median(r["first"])),
            peer_first_episode_steps=float(np.median(base["first"])),
            first_episode_steps_p90=float(np.percentile(r["first"], 90)),
            peer_first_episode_steps_p90=float(np.percentile(base["first"], 90)),
            final_ratio=float(np.median(r["final"])), peer_final_ratio=float(np.median(base["final"])),
            sweeps=float(np.median(r["sweeps"])), peer_sweeps=float(np.median(base["sweeps"])),
            n_options=len(variants[method]) - 4, runs=len(r["episodes"]), max_episodes=MAX_EPISODES, slip=args.slip,
            seconds=round(time.perf_counter() - t0, 1)))
    return lines


if __name__ == "__main__":
    main()
