"""Discovered options: do they help SMDP Q-learning and planning, on the four rooms and on random layouts?

**Random layouts** (the headline): ``LAYOUTS`` maps of :func:`worlds.layout_gen.random_layout`
(seeds 0 … 19; 3 × 3 rooms of 2–5 cells a side joined by one-cell doors, with dead-end rooms),
deterministic moves, γ = 0.9, reward 1 on reaching the goal, start in the upper-left corner.
Learner seed ``s`` of layout ``ℓ`` gets one goal, by turns the far corner (the cell farthest from
the start), the deepest cell of a dead-end room (drawn by ``default_rng([ℓ, s])``), and a uniform
random cell: goals everywhere.  The headline options (:data:`HEADLINE`) are the betweenness subgoal
options of ``K_LAYOUT`` bottlenecks whose initiation is limited to ``RADIUS`` expected steps from
where they stop (:func:`options.discovery.limit_initiation`), discovered once per layout from the
goal-free dynamics and reused for every goal.  Figures:

* ``discovered_vs_primitive_first_episode`` — per layout, the mean primitive steps of episode 1 with
  primitives + options over that with primitives alone (the same goals and seeds); value = the mean
  of the per-layout ratios, extra ``iqm`` / ``iqm_low`` / ``iqm_high`` over layouts and
  ``exact_ratio_mean``: the same ratio of *exact* expected first-episode steps (with Q₀ = 0 and reward
  only at the goal every option available is equally likely in episode 1, so its length is the
  hitting time of that uniform SMDP policy, one linear solve).
* ``discovered_episodes_to_near_optimal`` — episodes of SMDP Q-learning until the greedy policy's exact
  expected steps are ≤ 1.1 × optimal; value = IQM over seeds × layouts (a censored run counts at
  ``MAX_EPISODES``), peer = primitives alone, with :func:`benchmarks._report.seed_summary` keys.
* ``discovery_first_episode_exact_<variant>`` — the exact first-episode ratio of the alternatives
  tried (today's unrestricted options, eigenoptions with limited initiation, covering options,
  hallway options with entering options): mean and IQM over layouts.

**Four rooms** (Sutton, Precup & Singh 1999), unchanged: ``N_GOALS`` goal cells drawn at random
(generator seed 0) from the other cells, learner seeds ``SEEDS``.  Every method discovers ``2 K``
options once, from the goal-free dynamics:

* ``betweenness`` — subgoal options of ``K`` betweenness bottlenecks (known graph and model);
* ``eigenoptions`` — ``±`` the first ``K`` non-trivial normalised-Laplacian eigenvectors (known);
* ``covering`` — ``K`` covering-option edges, one point option each way (known);
* ``sr`` — ``±`` the top ``K`` eigenvectors of the successor representation learned by TD
  from a ``SR_STEPS``-step uniformly random walk, policies planned on that walk's
  empirical model (no model given);
* ``headline`` — :data:`HEADLINE` options on the four rooms.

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

Usage: ``python -m benchmarks.bench_discovery`` (``--seeds N`` learner seeds per layout,
``--layouts N``, ``--goals N`` four-rooms goals, ``--four-rooms-seeds N``, ``--slip p`` for the
four rooms, ``--skip-four-rooms``, ``--skip-continuous``).  About 7 minutes of CPU time at the defaults
(single process), most of it the primitives' long first episodes on the random layouts, then about 4
minutes for the continuous four rooms (``benchmarks/_discovery_continuous.py``, which also runs alone):
``continuous_discovered_success`` (skills trained automatically for discovered subgoals against the
hand-designed hallway skills) and ``fourrooms_anygoal_success`` (the hand-designed hierarchy with goals
anywhere against flat learning).
"""

from __future__ import annotations

import argparse
import sys
import time

import networkx as nx
import numpy as np


from benchmarks._report import emit, seed_summary
from options.discovery import discover, empirical_model
from options.room_options import dead_end_rooms, hallway_options
from options.env import OptionsEnv
from options.learners import QLearning
from options.models import (TabularMDP, iterations_to_accuracy, min_expected_steps, option_model,
                            option_models, primitive_options, smdp_value_iteration)
from options.core.transition import Transition
from skillworks import stats
from worlds.grid import GridWorld, slip_model, successor_table
from worlds.layout import Layout
from worlds.layout_gen import random_layout
from worlds.layouts import FOUR_ROOMS, START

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
METHODS = ("betweenness", "eigenoptions", "covering", "sr", "headline")
LAYOUTS = 20
LAYOUT_SEEDS = 10
K_LAYOUT = 16
RADIUS = 3.0
HEADLINE = {"method": "betweenness", "k": K_LAYOUT, "radius": RADIUS}
"""The headline options: betweenness subgoals, initiation within ``RADIUS`` expected steps of the subgoal."""
ALTERNATIVES = {
    "betweenness_k4": {"method": "betweenness", "k": 4},
    "betweenness_k16": {"method": "betweenness", "k": 16},
    "betweenness_k16_radius2": {"method": "betweenness", "k": 16, "radius": 2.0},
    "betweenness_k16_radius4": {"method": "betweenness", "k": 16, "radius": 4.0},
    "eigenoptions_k4": {"method": "eigenoptions", "k": 4},
    "eigenoptions_k4_radius3": {"method": "eigenoptions", "k": 4, "radius": RADIUS},
    "covering_k4": {"method": "covering", "k": 4},
    "hallway_entering": {"method": "hallway"},
    "headline": HEADLINE,
}
"""The option sets whose exact first-episode ratio is reported beside the headline."""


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
        if method == "headline":
            sets[method] = options_of(HEADLINE, P, FOUR_ROOMS)
        elif method == "sr":
            sets[method] = discover(method, empirical_model(walk, n, 4), walk, K)
        else:
            sets[method] = discover(method, P, FOUR_ROOMS, K)
    return sets


def options_of(spec: dict, P: np.ndarray, layout: Layout) -> list:
    """The options named by ``spec`` (``method``, ``k``, optional ``radius``) on the goal-free ``P``."""
    if spec["method"] == "hallway":
        return hallway_options(layout)
    return discover(spec["method"], P, layout, spec["k"], radius=spec.get("radius"))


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


def learning_run(goal: tuple[int, int], options: list, seed: int, slip: float, layout: Layout = FOUR_ROOMS,
                 start: tuple[int, int] = START) -> tuple[int, int, float]:
    """``(steps of episode 1, episodes until greedy ≤ 1.1 × optimal or MAX_EPISODES, last greedy / optimal)``."""
    world = GridWorld(layout, start=start, goal=goal, slip=slip)
    mdp = TabularMDP.from_env(world)
    s0 = layout.index[start]
    optimal = min_expected_steps(mdp)[s0]
    evaluate = GreedySteps(mdp, options, s0)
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


def first_episode_steps(P: np.ndarray, options: list, goal: int, start: int) -> float:
    """Exact expected primitive steps of episode 1 when every available option is equally likely.

    ``T = D̄ + S̄ T`` over the non-goal states, with ``D̄(s)``, ``S̄(s, ·)`` the means over
    ``{o : s ∈ I_o}`` of the options' expected durations and stop distributions (their models
    with reward 1 per step and γ = 1 on the world with ``goal`` absorbing).
    """
    n = P.shape[0]
    terminal = np.zeros(n, bool)
    terminal[goal] = True
    P_goal = P.copy()
    P_goal[goal] = 0.0
    P_goal[goal, :, goal] = 1.0
    mdp = TabularMDP(P_goal, np.ones(P.shape[:2]), terminal)
    models = [option_model(mdp, o, 1.0) for o in options]
    init = np.stack([o.init for o in options]).astype(float)
    weights = init / init.sum(axis=0, keepdims=True)
    D = np.einsum("os,os->s", weights, np.stack([m[0] for m in models]))
    S = np.einsum("os,ost->st", weights, np.stack([m[1] for m in models]))
    live = np.flatnonzero(~terminal)
    T = np.linalg.solve(np.eye(live.size) - S[np.ix_(live, live)], D[live])
    return float(T[np.searchsorted(live, start)])


def layout_goal(layout: Layout, layout_seed: int, seed: int, start: tuple[int, int]) -> tuple[int, int]:
    """Seed ``seed``'s goal on a layout, by turns: the far corner, deep in a dead-end room, a random cell."""
    dist = nx.single_source_shortest_path_length(layout.graph, start)
    rng = np.random.default_rng([layout_seed, seed])
    kind = seed % 3
    dead = [r for r in dead_end_rooms(layout) if start not in layout.rooms[r]]
    if kind == 1 and dead:
        room = layout.rooms[dead[int(rng.integers(len(dead)))]]
        return max(sorted(room), key=dist.__getitem__)
    if kind == 2:
        cells = [c for c in layout.cells if c != start]
        return cells[int(rng.integers(len(cells)))]
    return max(layout.cells, key=dist.__getitem__)


def random_layout_figures(n_layouts: int, n_seeds: int) -> list[dict]:
    """The three random-layout figures of the module docstring."""
    t0 = time.perf_counter()
    seeds = range(1, n_seeds + 1)
    first = np.zeros((2, n_seeds, n_layouts))
    episodes = np.zeros((2, n_seeds, n_layouts))
    exact = {name: np.zeros(n_layouts) for name in ALTERNATIVES}
    n_options = []
    for ell in range(n_layouts):
        layout = random_layout(ell)
        n = layout.n_cells
        start = layout.cells[0]
        P = slip_model(successor_table(layout), np.zeros(n, bool), 0.0)
        prims = primitive_options(n, 4)
        goals = [layout_goal(layout, ell, s, start) for s in seeds]
        base = np.mean([first_episode_steps(P, prims, layout.index[g], 0) for g in goals])
        for name, spec in ALTERNATIVES.items():
            options = prims + options_of(spec, P, layout)
            exact[name][ell] = np.mean([first_episode_steps(P, options, layout.index[g], 0) for g in goals]) / base
        headline = options_of(HEADLINE, P, layout)
        n_options.append(len(headline))
        for v, options in enumerate((prims, prims + headline)):
            for i, (s, g) in enumerate(zip(seeds, goals)):
                first[v, i, ell], episodes[v, i, ell], _ = learning_run(g, options, s, 0.0, layout, start)
        print(f"# layout {ell}: {time.perf_counter() - t0:.0f} s", file=sys.stderr, flush=True)
    per_layout = first[1].mean(axis=0) / first[0].mean(axis=0)
    ci = stats.interval(per_layout, stats.iqm)
    lines = [emit(
        "discovered_vs_primitive_first_episode", float(per_layout.mean()),
        "first-episode steps with options / primitives alone (mean over layouts)",
        peer="primitives only", peer_value=1.0, ratio=float(per_layout.mean()),
        iqm=round(ci.point, 4), iqm_low=round(ci.low, 4), iqm_high=round(ci.high, 4),
        median=float(np.median(per_layout)), worst=float(per_layout.max()),
        exact_ratio_mean=float(exact["headline"].mean()), exact_ratio_iqm=float(stats.iqm(exact["headline"][:, None])),
        first_episode_steps=float(first[1].mean()), peer_first_episode_steps=float(first[0].mean()),
        layouts=n_layouts, seeds=n_seeds, options=HEADLINE, n_options=float(np.mean(n_options)),
        seconds=round(time.perf_counter() - t0, 1))]
    opts, prim = episodes[1], episodes[0]
    cap = {"cap": MAX_EPISODES, "peer_cap": MAX_EPISODES}
    summary = seed_summary(np.where(opts >= MAX_EPISODES, None, opts).tolist(),
                           np.where(prim >= MAX_EPISODES, None, prim).tolist(), higher_is_better=False, **cap)
    lines.append(emit(
        "discovered_episodes_to_near_optimal", summary["iqm"],
        f"episodes to greedy ≤ {TOLERANCE}× optimal (IQM over seeds × layouts)",
        peer="primitives only", peer_value=summary["peer_iqm"], ratio=summary["iqm"] / summary["peer_iqm"],
        **summary, mean=float(opts.mean()), peer_mean=float(prim.mean()), median=float(np.median(opts)),
        peer_median=float(np.median(prim)), mean_ratio=float(opts.mean() / prim.mean()),
        censored=int((opts >= MAX_EPISODES).sum()), peer_censored=int((prim >= MAX_EPISODES).sum()),
        max_episodes=MAX_EPISODES, layouts=n_layouts, seeds=n_seeds, options=HEADLINE,
        seconds=round(time.perf_counter() - t0, 1)))
    for name, spec in ALTERNATIVES.items():
        lines.append(emit(
            f"discovery_first_episode_exact_{name}", float(exact[name].mean()),
            "exact expected first-episode steps with options / primitives alone (mean over layouts)",
            peer="primitives only", peer_value=1.0, ratio=float(exact[name].mean()),
            iqm=float(stats.iqm(exact[name][:, None])), worst=float(exact[name].max()), options=spec,
            layouts=n_layouts, seeds=n_seeds))
    return lines


def four_rooms_figures(n_goals: int, n_seeds: int, slip: float) -> list[dict]:
    """The per-method four-rooms figures of the module docstring."""
    t0 = time.perf_counter()
    rng = np.random.default_rng(0)
    cells = [c for c in FOUR_ROOMS.cells if c != START]
    goals = [cells[i] for i in rng.choice(len(cells), size=n_goals, replace=False)]
    seeds = range(1, n_seeds + 1)
    prims = primitive_options(FOUR_ROOMS.n_cells, 4)
    variants = {"primitives": prims} | {m: prims + opts for m, opts in option_sets(slip).items()}
    results = {}
    for name, options in variants.items():
        runs = [learning_run(g, options, s, slip) for g in goals for s in seeds]
        sweeps = [planning_sweeps(g, options, slip) for g in goals]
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
            n_options=len(variants[method]) - 4, runs=len(r["episodes"]), max_episodes=MAX_EPISODES, slip=slip,
            seconds=round(time.perf_counter() - t0, 1)))
    return lines


def main(argv: list[str] | None = None) -> list[dict]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=LAYOUT_SEEDS, help="learner seeds 1 … N per random layout")
    parser.add_argument("--layouts", type=int, default=LAYOUTS, help="random layouts (seeds 0 … N−1)")
    parser.add_argument("--goals", type=int, default=N_GOALS, help="random goal cells on the four rooms")
    parser.add_argument("--four-rooms-seeds", type=int, default=len(SEEDS), help="learner seeds on the four rooms")
    parser.add_argument("--slip", type=float, default=SLIP,
                        help="four rooms: probability that another move replaces the intended one")
    parser.add_argument("--skip-four-rooms", action="store_true", help="no grid four-rooms figures")
    parser.add_argument("--skip-continuous", action="store_true",
                        help="no continuous four-rooms figures (benchmarks/_discovery_continuous.py, about 4 min CPU)")
    args = parser.parse_args(argv)
    lines = random_layout_figures(args.layouts, args.seeds)
    if not args.skip_four_rooms:
        lines += four_rooms_figures(args.goals, args.four_rooms_seeds, args.slip)
    if not args.skip_continuous:
        from benchmarks._discovery_continuous import main as continuous

        lines += list(continuous([]).values())
    return lines


if __name__ == "__main__":
    main()
