"""Option discovery in the continuous four rooms: a sampled cell graph, discovered subgoals, skills trained on it.

End to end, from random driving alone:

1. **Sampling.**  ``sample_episodes`` episodes of ``sample_length`` smooth random commands
   ``a_t = clip_disk(ρ a_{t−1} + σ ε_t)``, ``ε_t ~ N(0, I)``, in :class:`~worlds.four_rooms.FourRoomsEnv`
   from its seeded random starts; every primitive step is counted.
2. **Graph.**  States are clustered by the layout's grid (cluster = the cell holding the disk's
   centre, :class:`options.abstraction.CellAbstraction`).  A step whose two cells are diagonal
   neighbours crossed a corner; it is split at the boundary its straight segment crosses first, so
   every recorded move joins 4-neighbours.  :func:`options.discovery.adjacency` of the moves is the
   sampled graph; unvisited cells are left out.
3. **Subgoals.**  Betweenness bottlenecks of the sampled graph (:func:`options.graph.bottlenecks`,
   Şimşek & Barto 2008, "Skill characterization based on betweenness").  Betweenness peaks *beside*
   a one-cell doorway (every path through the doorway crosses its neighbours too), so each bottleneck
   ``b`` is moved to its doorway: among ``b`` and its neighbours ``n`` with
   ``C_B(n) ≥ doorway_ratio · C_B(b)``, the cell of lowest degree (ties: higher betweenness, then
   lower index).  The regions are the connected components of the graph without the subgoals
   (:func:`options.graph.subgoal_regions`).
4. **Skills.**  For every subgoal ``g`` and region ``R`` beside it, :class:`GraphMPCSkill`: the linear
   model ``s' = A s + B a + c`` (:func:`benchmarks.experiments.microdata_hallway.fit_model`) fitted to
   the sampled transitions, tracked by receding-horizon iLQR (:class:`skills.lqr.MPC`; Tassa, Erez &
   Todorov 2012) along the shortest path *on the sampled graph* through ``R`` to ``g``.  Each skill is
   then run from ``train_starts`` starts in its initiation set; while fewer than ``skill_goal`` of them
   reach ``g`` (up to ``refit_rounds`` times) their transitions are added and the model refitted.  Every
   step counts.  Option: initiation ``R`` plus the other subgoals beside ``R``, termination anywhere
   else (at ``g``, or on leaving), time limit ``time_limit``.  The goal skill is the same controller
   with its target read from the observation's goal, available in the goal's region(s) and the
   subgoals beside them (:func:`goal_cells`).
5. **High level.**  SMDP Q-learning (:class:`options.learners.QLearning`) over the cell abstraction
   for each goal, ``episodes`` learning episodes from random starts, then ``eval_episodes`` greedy
   ones.  The same is run over the hand-designed hierarchy (the shipped DMP hallway skills of
   :mod:`skillworks.tasks.hallway.continuous` plus the same goal skill, with the layout's rooms
   and hallways as regions and subgoals) and over primitives only (:func:`flat_options`: four
   compass drives at full speed held ``flat_repeat`` steps) with the same primitive-step budget:
   ``flat`` gets the hand-designed hierarchy's high-level steps plus its skills' training steps shared
   out over the goal-seeds; ``flat_full`` (the first ``full_budget_seeds`` seeds of each goal) gets
   the high-level steps plus *all* the skills' training steps, as if each goal paid for the skills.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Any

import networkx as nx
import numpy as np

from options.abstraction import CellAbstraction
from options.discovery import adjacency
from options.env import OptionsEnv
from options.graph import bottlenecks, subgoal_regions, transition_graph
from options.room_options import skill_hallway_options
from options.learners import QLearning
from options.option import Option
from options.core.checks import check_count
from options.regions import in_cells
from options.smdp import evaluate
from skills.dynamics import LinearGaussianModel, TransitionBuffer
from skills.velocity import clip_disk_batch, velocity_skill
from skillworks.tasks.hallway.skills import load_hallway_skills
from worlds import physics
from worlds.four_rooms import FourRoomsEnv
from worlds.layout import Cell, Layout
from worlds.layouts import FOUR_ROOMS

from skillworks.commands import check_ranges
from benchmarks.experiments.microdata_hallway import PathMPCSkill, fit_model

HIERARCHIES = ("discovered", "hand_designed", "flat", "flat_full")
"""What :func:`run` learns over: discovered skills, hand-designed skills, primitives (two budgets)."""

__all__ = ["HIERARCHIES", "DiscoveryContinuousConfig", "SampledGraph", "GraphMPCSkill", "cell_moves", "sample",
           "discover_subgoals", "subgoal_structure", "goal_cells", "run_skill", "train_skills", "goal_option",
           "hand_designed_options", "flat_options", "goal_set", "learn_goal", "run"]


@dataclass
class DiscoveryContinuousConfig:
    """Settings of sampling, discovery, skill training and the high-level comparison (module docstring)."""

    seed: int = 0
    """Root seed: sampling, skill training, goals and the high-level learners derive from it."""
    sample_episodes: int = 400
    """Random-drive episodes."""
    sample_length: int = 50
    """Steps per random-drive episode."""
    explore_rho: float = 0.9
    """``ρ``: correlation of successive random commands."""
    explore_sigma: float = 0.5
    """``σ``: standard deviation of the command noise."""
    n_subgoals: int = 4
    """Betweenness bottlenecks to keep."""
    suppress: int = 2
    """Graph distance within which a chosen bottleneck suppresses others."""
    doorway_ratio: float = 0.5
    """A neighbour of a bottleneck is a doorway candidate when its betweenness is at least this fraction."""
    lam: float = 1e-6
    """Ridge penalty of the linear model."""
    horizon: int = 10
    """MPC horizon (steps)."""
    iterations: int = 1
    """iLQR iterations per replan (one solves the linear-quadratic problem without the command box)."""
    replan_every: int = 4
    """Steps between replans (the plan's feedback gains act in between)."""
    position_weight: float = 10.0
    """``Q`` on the position error (1 on the velocity error, ``R = I``)."""
    reference_speed: float = 1.5
    """Speed (units/s) along the reference path."""
    time_limit: int = 60
    """Primitive steps an option may run."""
    train_starts: int = 10
    """Starts per skill check during training (counted)."""
    skill_goal: float = 0.9
    """Fraction of the training starts a skill must reach before training stops."""
    refit_rounds: int = 2
    """Refits of the model allowed per skill."""
    heldout_starts: int = 20
    """Held-out starts per skill (reported, not counted)."""
    random_goals: int = 4
    """Room cells drawn as goals besides the hallways and one corner per room."""
    seeds: int = 1
    """High-level seeds per goal."""
    episodes: int = 40
    """High-level learning episodes per goal and seed."""
    eval_episodes: int = 20
    """Greedy evaluation episodes."""
    gamma: float = 0.99
    """Discount."""
    alpha: float = 0.25
    """Q-learning step size."""
    epsilon: float = 0.1
    """Exploration ε."""
    flat_repeat: int = 5
    """Steps a primitive drive is held (at full speed, one cell)."""
    full_budget_seeds: int = 1
    """Seeds per goal of the ``flat_full`` peer (flat learning given all the skills' training steps)."""
    max_episode_steps: int = 500
    """Primitive step limit of an episode."""

    def __post_init__(self):
        check_ranges(self, positive=("sample_episodes", "sample_length", "n_subgoals", "horizon", "iterations",
                                     "replan_every",
                                     "time_limit", "train_starts", "heldout_starts", "seeds", "episodes",
                                     "eval_episodes", "flat_repeat", "max_episode_steps"),
                     non_negative=("suppress", "lam", "refit_rounds", "random_goals", "full_budget_seeds"),
                     probabilities=("explore_rho", "doorway_ratio", "skill_goal", "epsilon"), discounts=("gamma",))
        for name in ("explore_sigma", "position_weight", "reference_speed", "alpha"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)!r}")


@dataclass
class SampledGraph:
    """Random-drive samples: 4-neighbour cell moves ``moves (M, 2)`` (layout indices), the continuous
    transitions ``S, A, S2``, the primitive steps ``steps`` and the sampled ``graph`` (visited cells only)."""

    layout: Layout
    moves: np.ndarray
    S: np.ndarray
    A: np.ndarray
    S2: np.ndarray
    steps: int
    graph: nx.Graph


def _check_layout(layout: Any) -> Layout:
    if not isinstance(layout, Layout):
        raise TypeError(f"layout must be a worlds.layout.Layout, got {type(layout).__name__}")
    return layout


def cell_moves(layout: Layout, positions: np.ndarray) -> np.ndarray:
    """The 4-neighbour moves ``(s, s') (M, 2)`` (layout indices) of a path of positions ``(T, 2)``.

    A step between diagonal cells is split at the boundary its straight segment crosses first
    (the other corner cell if that one is a wall); steps within a cell give no move.
    """
    layout = _check_layout(layout)
    P = np.asarray(positions, dtype=float)
    if P.ndim != 2 or P.shape[1] != 2 or len(P) < 2 or not np.all(np.isfinite(P)):
        raise ValueError(f"positions must be a finite (T ≥ 2, 2) array, got shape {P.shape}")
    C = physics.cells_of(layout, P)
    moves = []
    for i in np.flatnonzero(np.any(C[1:] != C[:-1], axis=1)).tolist():
        a, b = (int(C[i, 0]), int(C[i, 1])), (int(C[i + 1, 0]), int(C[i + 1, 1]))
        if max(abs(a[0] - b[0]), abs(a[1] - b[1])) > 1 or a not in layout.index or b not in layout.index:
            raise ValueError(f"positions step {i} jumps from cell {a} to cell {b}: not a path of one-cell moves")
        path = [a, b]
        if a[0] != b[0] and a[1] != b[1]:
            p, q = P[i], P[i + 1]
            tx = (math.floor(max(p[0], q[0])) - p[0]) / (q[0] - p[0])
            ty = (math.floor(max(p[1], q[1])) - p[1]) / (q[1] - p[1])
            mid = (a[0], b[1]) if tx < ty else (b[0], a[1])
            if not layout.is_free(mid):
                mid = (b[0], a[1]) if mid == (a[0], b[1]) else (a[0], b[1])
            if not layout.is_free(mid):
                raise ValueError(f"positions step {i} passes diagonally between the walls beside {a} and {b}")
            path = [a, mid, b]
        moves += [(layout.index[u], layout.index[v]) for u, v in zip(path[:-1], path[1:])]
    return np.asarray(moves, dtype=np.int64).reshape(-1, 2)


def _graph_of(moves: np.ndarray, n_cells: int) -> nx.Graph:
    W = adjacency([tuple(m) for m in moves.tolist()], n_cells)
    g = nx.Graph()
    g.add_nodes_from(sorted(np.flatnonzero(W.sum(axis=1) > 0).tolist()))
    g.add_edges_from(map(tuple, np.argwhere(np.triu(W) > 0).tolist()))
    return g


def sample(config: DiscoveryContinuousConfig, layout: Layout = FOUR_ROOMS) -> SampledGraph:
    """Random driving (module docstring, step 1) and its sampled cell graph (step 2)."""
    layout = _check_layout(layout)
    rng = np.random.default_rng(np.random.SeedSequence([config.seed, 0]))
    env = FourRoomsEnv(layout, max_episode_steps=config.sample_length + 1)
    S, A, S2, moves = [], [], [], []
    for _ in range(config.sample_episodes):
        obs, _ = env.reset(seed=int(rng.integers(2**31)))
        noise = config.explore_sigma * rng.standard_normal((config.sample_length, 2))
        a = np.zeros(2)
        states = [obs[:4].astype(float)]
        for t in range(config.sample_length):
            a = clip_disk_batch(config.explore_rho * a + noise[t])
            A.append(a)
            obs, *_ = env.step(a.astype(np.float32))
            states.append(obs[:4].astype(float))
        X = np.array(states)
        S.append(X[:-1])
        S2.append(X[1:])
        moves.append(cell_moves(layout, X[:, :2]))
    M = np.concatenate(moves)
    return SampledGraph(layout, M, np.concatenate(S), np.array(A), np.concatenate(S2),
                        config.sample_episodes * config.sample_length, _graph_of(M, layout.n_cells))


def discover_subgoals(graph: nx.Graph, k: int = 4, suppress: int = 2,
                      doorway_ratio: float = 0.5) -> tuple[list[int], list[int]]:
    """``(bottlenecks, subgoals)``: the betweenness bottlenecks and the doorway each moves to (module step 3)."""
    if not isinstance(graph, nx.Graph) or graph.number_of_nodes() == 0:
        raise ValueError(f"graph must be a non-empty networkx.Graph, got {graph!r}")
    k = check_count(k, "k", optional=False)
    if not 0 <= doorway_ratio <= 1:
        raise ValueError(f"doorway_ratio must lie in [0, 1], got {doorway_ratio!r}")
    if not nx.is_connected(graph):
        raise ValueError(f"graph has {nx.number_connected_components(graph)} connected components; "
                         "sample until the graph is connected")
    found = bottlenecks(graph, k, suppress)
    bc = nx.betweenness_centrality(graph)
    subgoals = []
    for b in found:
        near = [b] + [n for n in sorted(graph.neighbors(b)) if bc[n] >= doorway_ratio * bc[b]]
        door = min(near, key=lambda s: (graph.degree(s), -bc[s], s))
        if door not in subgoals:
            subgoals.append(door)
    return found, subgoals


def subgoal_structure(graph: nx.Graph, subgoals: list[int]) -> tuple[list[list[int]], list[tuple[int, int, list[int]]]]:
    """``(regions, options)``: the regions and, per (subgoal ``g``, region ``i`` beside it), ``(g, i, init)``
    with ``init`` = region ``i`` plus the other subgoals beside it (as :func:`options.graph.subgoal_options`)."""
    regions = subgoal_regions(graph, subgoals)
    region_of = {s: i for i, reg in enumerate(regions) for s in reg}
    out = []
    for g in subgoals:
        for i in sorted({region_of[m] for m in graph.neighbors(g) if m in region_of}):
            others = [h for h in subgoals if h != g and any(region_of.get(m) == i for m in graph.neighbors(h))]
            out.append((g, i, sorted(regions[i] + others)))
    return regions, out


def goal_cells(graph: nx.Graph, subgoals: list[int], goal: int) -> list[int]:
    """Where the goal skill may start: the goal's region (every region beside it for a subgoal goal),
    the subgoals beside those regions and the goal itself."""
    if goal not in graph:
        raise ValueError(f"goal {goal!r} is not a cell of the graph")
    regions = subgoal_regions(graph, subgoals)
    if goal in subgoals:
        chosen = [reg for reg in regions if any(m in reg for m in graph.neighbors(goal))]
    else:
        chosen = [reg for reg in regions if goal in reg]
    cells = {s for reg in chosen for s in reg} | {goal}
    cells |= {h for h in subgoals if any(m in cells for m in graph.neighbors(h))}
    return sorted(cells)


def _bfs_path(graph: nx.Graph, allowed: set[int], start: int, target: int) -> list[int]:
    """Shortest path ``start → target`` through ``allowed`` (the whole graph when none there), lowest index first."""
    for nodes in (allowed | {start, target}, set(graph.nodes)):
        prev = {start: None}
        queue = deque([start])
        while queue:
            s = queue.popleft()
            if s == target:
                path = [s]
                while prev[path[-1]] is not None:
                    path.append(prev[path[-1]])
                return path[::-1]
            for n in sorted(graph.neighbors(s)) if s in graph else ():
                if n in nodes and n not in prev:
                    prev[n] = s
                    queue.append(n)
    raise ValueError(f"no path from cell {start} to cell {target} on the sampled graph")


class GraphMPCSkill(PathMPCSkill):
    """:class:`~benchmarks.experiments.microdata_hallway.PathMPCSkill` along the shortest path on ``graph``
    to ``target`` through the ``allowed`` cells (module step 4), replanning every ``config.replan_every`` steps.

    ``target`` is a layout index, or ``None`` for the goal cell read from the observation
    (entries 4–5, the goal cell's centre).  The path's points are the observed position, then the
    centres of the path's cells after the first.
    """

    def __init__(self, model: LinearGaussianModel, layout: Layout, graph: nx.Graph, allowed: list[int],
                 target: int | None, config: DiscoveryContinuousConfig):
        if not isinstance(model, LinearGaussianModel) or (model.state_dim, model.action_dim) != (4, 2):
            raise TypeError(f"model must be a LinearGaussianModel fitted to 4 states and 2 actions, got {model!r}")
        if target is not None and target not in graph:
            raise ValueError(f"target {target!r} is not a cell of the graph")
        self.model, self.layout, self.graph, self.config = model, layout, graph, config
        self.allowed, self.target = set(allowed), target
        self.replan_every = config.replan_every
        self.name = "goal skill" if target is None else f"MPC to cell {layout.cells[target]}"

    def reference(self, obs: np.ndarray) -> np.ndarray:
        """Reference states ``(L, 4)`` from the observed position to the target cell's centre."""
        lay = self.layout
        target = self.target if self.target is not None else lay.index[physics.cell_of(lay, obs[4:6])]
        path = _bfs_path(self.graph, self.allowed, lay.index[physics.cell_of(lay, obs[:2])], target)
        pts = np.array([obs[:2]] + [physics.cell_center(lay, lay.cells[s]) for s in path[1:]], dtype=float)
        if len(pts) < 2:
            pts = np.vstack([pts, pts])
        return self.timed_reference(pts)


def _option(skill: Any, layout: Layout, init: list[int], time_limit: int, name: str) -> Option:
    """Initiation ``init`` cells, termination every other free cell."""
    cells = [layout.cells[s] for s in init]
    rest = [c for c in layout.cells if layout.index[c] not in set(init)]
    term = in_cells(layout, rest, name=f"outside {name}") if rest else None
    return Option.from_skill(skill, in_cells(layout, cells, name=f"start of {name}"), term, time_limit, name=name)


def _starts(layout: Layout, cells: list[int], exclude: int, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` positions: uniform cells of ``cells`` other than ``exclude``, jittered within ±0.2 of the centre."""
    pool = [s for s in cells if s != exclude]
    picks = rng.choice(len(pool), size=n)
    centres = np.array([physics.cell_center(layout, layout.cells[pool[i]]) for i in picks.tolist()])
    return centres + rng.uniform(-0.2, 0.2, size=(n, 2))


def run_skill(env: FourRoomsEnv, option: Option, target: int, position: np.ndarray,
              time_limit: int) -> tuple[bool, np.ndarray, np.ndarray, np.ndarray]:
    """Run ``option`` from rest at ``position`` (the env's goal set to ``target``) until it terminates:
    ``(reached target, S, A, S2)``."""
    layout = env.layout
    obs, _ = env.reset(options={"position": tuple(position), "velocity": (0.0, 0.0),
                                "goal": layout.cells[target]})
    option.reset(obs)
    S, A, S2 = [], [], []
    for _ in range(time_limit):
        a = option.policy(obs)
        nxt, _, terminated, _, _ = env.step(a)
        S.append(obs[:4])
        A.append(a)
        S2.append(nxt[:4])
        obs = nxt
        if terminated or option.termination(obs) >= 1.0:
            break
    return bool(layout.index[physics.cell_of(layout, obs[:2])] == target), np.array(S), np.array(A), np.array(S2)


def train_skills(samples: SampledGraph, subgoals: list[int], config: DiscoveryContinuousConfig,
                 ) -> tuple[list[Option], LinearGaussianModel, list[dict], int]:
    """The discovered options (module step 4): ``(options, model, records, training steps after sampling)``."""
    layout, graph = samples.layout, samples.graph
    rng = np.random.default_rng(np.random.SeedSequence([config.seed, 1]))
    held_rng = np.random.default_rng(np.random.SeedSequence([config.seed, 2]))
    buffer = TransitionBuffer(4, 2)
    buffer.extend(samples.S, samples.A, samples.S2)
    model = fit_model(buffer, layout, config.lam)
    env = FourRoomsEnv(layout, max_episode_steps=10 * config.time_limit)
    env.reset(seed=config.seed)
    _, structure = subgoal_structure(graph, subgoals)
    options, records, steps = [], [], 0
    for g, region, init in structure:
        name = f"region {region} -> subgoal {layout.cells[g]}"
        for round_ in range(config.refit_rounds + 1):
            option = _option(GraphMPCSkill(model, layout, graph, init, g, config), layout, init,
                             config.time_limit, name)
            runs = [run_skill(env, option, g, p, config.time_limit)
                    for p in _starts(layout, init, g, config.train_starts, rng)]
            steps += sum(len(r[1]) for r in runs)
            rate = float(np.mean([r[0] for r in runs]))
            if rate >= config.skill_goal or round_ == config.refit_rounds:
                break
            for r in runs:
                buffer.extend(r[1], r[2], r[3])
            model = fit_model(buffer, layout, config.lam)
        held = [run_skill(env, option, g, p, config.time_limit)[0]
                for p in _starts(layout, init, g, config.heldout_starts, held_rng)]
        options.append(option)
        records.append({"option": name, "target": list(layout.cells[g]), "region": region, "refits": round_,
                        "train_success": rate, "heldout_success": float(np.mean(held))})
    return options, model, records, steps


def goal_option(model: LinearGaussianModel, layout: Layout, graph: nx.Graph, subgoals: list[int], goal: Cell,
                config: DiscoveryContinuousConfig) -> Option:
    """The goal skill (target from the observation) over :func:`goal_cells` of ``goal``."""
    init = goal_cells(graph, subgoals, layout.index[goal])
    return _option(GraphMPCSkill(model, layout, graph, init, None, config), layout, init, config.time_limit,
                   f"goal skill at {goal}")


def hand_designed_options(layout: Layout = FOUR_ROOMS, time_limit: int = 60) -> tuple[list[Option], int]:
    """The shipped DMP hallway options and their training steps."""
    skills, meta = load_hallway_skills("dmp")
    return skill_hallway_options([velocity_skill(s) for s in skills], layout, time_limit), int(meta["training_steps"])


def flat_options(repeat: int = 5) -> list[Option]:
    """Four compass drives at full speed (``a`` = ±e_x, ±e_y), each held ``repeat`` primitive steps."""
    repeat = check_count(repeat, "repeat", optional=False)
    out = []
    for name, a in (("north", (0.0, 1.0)), ("south", (0.0, -1.0)), ("west", (-1.0, 0.0)), ("east", (1.0, 0.0))):
        command = np.array(a, np.float32)
        out.append(Option(f"drive {name}", lambda obs, c=command: c, time_limit=repeat))
    return out


def goal_set(layout: Layout, n_random: int, rng: np.random.Generator) -> list[Cell]:
    """The hallways, one corner per room (its cell farthest from the hallways) and ``n_random`` other room cells."""
    goals = list(layout.hallways)
    doors = [layout.index[h] for h in layout.hallways]
    dist = nx.multi_source_dijkstra_path_length(transition_graph(layout), doors)
    for room in layout.rooms:
        cells = sorted(room, key=layout.index.__getitem__)
        goals.append(max(cells, key=lambda c: (dist[layout.index[c]], -layout.index[c])))
    pool = [c for c in layout.cells if layout.room_of(c) is not None and c not in goals]
    goals += [pool[i] for i in sorted(rng.choice(len(pool), size=min(n_random, len(pool)), replace=False).tolist())]
    return goals


def learn_goal(options: list[Option], goal: Cell, seed: int, config: DiscoveryContinuousConfig,
               layout: Layout = FOUR_ROOMS, total_steps: int | None = None) -> dict:
    """SMDP Q-learning over ``options`` on the cell abstraction for ``goal``, then greedy evaluation.

    ``episodes`` learning episodes, or exactly ``total_steps`` primitive steps when given (the learner's
    step budget cuts the last episode).
    """
    world = FourRoomsEnv(layout, goal=goal, max_episode_steps=config.max_episode_steps)
    cells = CellAbstraction(layout)
    env = OptionsEnv(world, options, config.gamma, observation=cells)
    learner = QLearning(cells.n_states, len(options), alpha=config.alpha, epsilon=config.epsilon, seed=seed)
    if total_steps is None:
        learner.learn(env, total_episodes=config.episodes)
    else:
        learner.learn(env, total_steps=total_steps)
    steps = int(learner.num_timesteps)
    evals = evaluate(learner, env, config.eval_episodes, deterministic=True, seed=seed + 10_000)
    return {"goal": list(goal), "seed": seed, "learning_steps": steps,
            "success": float(np.mean([e["success"] for e in evals])),
            "eval_steps": float(np.mean([e["steps"] for e in evals]))}


def run(config: DiscoveryContinuousConfig | None = None, layout: Layout = FOUR_ROOMS,
        hierarchies: tuple[str, ...] = HIERARCHIES) -> dict:
    """Sampling, discovery, skill training, and the high-level results per goal and seed of each hierarchy."""
    config = config or DiscoveryContinuousConfig()
    for h in hierarchies:
        if h not in HIERARCHIES:
            raise ValueError(f"hierarchies must be among {list(HIERARCHIES)}, got {h!r}")
    samples = sample(config, layout)
    found, subgoals = discover_subgoals(samples.graph, config.n_subgoals, config.suppress, config.doorway_ratio)
    options, model, records, check_steps = train_skills(samples, subgoals, config)
    hand, hand_steps = hand_designed_options(layout, config.time_limit)
    layout_graph, hallways = transition_graph(layout), [layout.index[h] for h in layout.hallways]
    goals = goal_set(layout, config.random_goals, np.random.default_rng(np.random.SeedSequence([config.seed, 3])))
    results: dict[str, list[dict]] = {h: [] for h in hierarchies}
    for gi, goal in enumerate(goals):
        for i in range(config.seeds):
            seed = config.seed + 1000 * gi + i
            done: dict[str, dict] = {}
            if "discovered" in hierarchies:
                mine = options + [goal_option(model, layout, samples.graph, subgoals, goal, config)]
                done["discovered"] = learn_goal(mine, goal, seed, config, layout)
            if {"hand_designed", "flat", "flat_full"} & set(hierarchies):
                theirs = hand + [goal_option(model, layout, layout_graph, hallways, goal, config)]
                done["hand_designed"] = learn_goal(theirs, goal, seed, config, layout)
            if "flat" in hierarchies:
                budget = done["hand_designed"]["learning_steps"] + hand_steps // (len(goals) * config.seeds)
                done["flat"] = learn_goal(flat_options(config.flat_repeat), goal, seed, config, layout, budget)
                done["flat"]["budget_steps"] = budget
            if "flat_full" in hierarchies and i < config.full_budget_seeds:
                budget = done["hand_designed"]["learning_steps"] + hand_steps
                done["flat_full"] = learn_goal(flat_options(config.flat_repeat), goal, seed, config, layout, budget)
                done["flat_full"]["budget_steps"] = budget
            for h in hierarchies:
                if h in done:
                    results[h].append(done[h])
    return {"sample_steps": samples.steps, "skill_check_steps": check_steps,
            "train_steps": samples.steps + check_steps, "peer_train_steps": hand_steps,
            "graph_nodes": samples.graph.number_of_nodes(), "graph_edges": samples.graph.number_of_edges(),
            "bottlenecks": [list(layout.cells[s]) for s in found],
            "subgoals": [list(layout.cells[s]) for s in subgoals], "skills": records,
            "goals": [list(g) for g in goals], "results": results}
