"""The option graph (networkx): planning over options, hierarchy checks, and subgoal discovery.

**OptionGraph.**  Nodes are subgoal regions (any hashable label: a room, a
subgoal cell); a directed edge ``u → v``, named and carrying an option, says that the
option, started in ``u``, is meant to reach ``v`` (one option may label several edges).  Every edge learns from the
executions recorded on it (:meth:`OptionGraph.record`), by sample averages:

* ``duration`` — mean number of primitive steps ``k``;
* ``reward`` — mean discounted reward ``Σ_{i<k} γ^i r_i``;
* ``success`` — fraction of executions that reached ``v``.

:meth:`OptionGraph.plan` is the shortest-*duration* path (Dijkstra on
``duration / success``, the expected steps until a success when failures retry),
returned as the list of edge names to run (``graph.edges[u, v, name]["option"]`` is the option).

**Hierarchies.**  Options that call options must form a DAG:
:func:`check_hierarchy` raises :class:`HierarchyError` naming a cycle
(``a -> b -> a``).

**Discovery** (works on any layout):

1. :func:`transition_graph` — the undirected state-transition graph of a world,
   from its layout (free cells, 4-neighbour moves) or from collected experience
   (:func:`experience_graph`: an edge per observed ``s → s'``, ``s ≠ s'``); nodes
   are integer states inserted in increasing order, so every networkx result is
   a function of the graph alone (not of ``PYTHONHASHSEED``).
2. :func:`bottlenecks` — rank states by betweenness centrality (exact,
   ``networkx.betweenness_centrality``); take the best, suppress every state
   within ``suppress`` steps of it, repeat.  Ties (betweenness equal to 1e-9
   relative) go to the lower state index.  Raw betweenness peaks *beside* a
   one-cell hallway (every path through the hallway also crosses both of its
   neighbours), so on the four rooms the chosen cells are next to the hallways.
3. :func:`subgoal_options` — remove the subgoal states from the graph; each
   connected component is a region.  For every subgoal ``g`` and every region
   ``R`` next to it there is one option: initiation set ``R`` plus the other
   subgoals bordering ``R``; termination ``β = 0`` in ``R``, 1 elsewhere; policy
   greedy for the option's *subgoal MDP* — the world's goal-free ``P`` with every
   state outside ``R`` absorbing, reward 1 on entering ``g`` and 0 otherwise (also 0
   on leaving ``R`` elsewhere), solved by value iteration
   (:func:`options.models.smdp_value_iteration` over one-step action models)
   with discount ``subgoal_gamma``.
   Ties between actions go to the lowest action index.

:mod:`options.discovery` puts this method beside eigenoptions, covering options and
successor-representation options, all from a known graph or from sampled transitions.
"""

from __future__ import annotations

from collections.abc import Hashable, Iterable, Mapping, Sequence
from typing import Any

import networkx as nx
import numpy as np

from worlds.layout import Layout

from .models import OptionModels, TabularMDP, smdp_value_iteration
from .option import Option, TabularOption
from .core.transition import Transition

__all__ = [
    "HierarchyError",
    "OptionGraph",
    "check_hierarchy",
    "transition_graph",
    "experience_graph",
    "bottlenecks",
    "subgoal_regions",
    "subgoal_options",
    "discover_options",
    "option_graph",
]


class HierarchyError(ValueError):
    """Options calling options in a cycle; the message names the cycle."""


class OptionGraph:
    """Subgoal regions as nodes, options as edges with learned duration, reward and success rate."""

    def __init__(self):
        self.graph = nx.MultiDiGraph()
        self._options: dict[str, Option | None] = {}
        self._calls: dict[str, list[str]] = {}

    def add_option(self, name: str, source: Hashable, target: Hashable, option: Option | None = None,
                   calls: Sequence[str] = ()) -> None:
        """Add the edge ``name``: option ``option`` run from ``source`` to reach ``target``.

        ``calls`` names the options this one runs (checked to form a DAG).
        """
        if name in self._options:
            raise ValueError(f"an edge named {name!r} is already in the graph")
        self._options[name] = option
        self._calls[name] = list(calls)
        self.graph.add_edge(source, target, key=name, option=option, n=0, duration=np.nan,
                            reward=np.nan, success=np.nan)
        try:
            check_hierarchy(self._calls)
        except HierarchyError:
            self.graph.remove_edge(source, target, key=name)
            del self._options[name], self._calls[name]
            raise

    def edge(self, name: str) -> tuple[Hashable, Hashable, dict[str, Any]]:
        """``(source, target, attributes)`` of the edge of option ``name``."""
        for u, v, k, data in self.graph.edges(keys=True, data=True):
            if k == name:
                return u, v, data
        raise KeyError(f"no option named {name!r} in the graph (options: {list(self._options)})")

    def record(self, name: str, transition: Transition, success: bool) -> None:
        """Learn from one execution of option ``name``: running means of ``k``, reward, success."""
        _, _, data = self.edge(name)
        n = data["n"] + 1
        for key, x in (("duration", float(transition.k)), ("reward", float(transition.reward)),
                       ("success", float(bool(success)))):
            old = 0.0 if data["n"] == 0 else data[key]
            data[key] = old + (x - old) / n
        data["n"] = n

    def plan(self, source: Hashable, target: Hashable) -> list[str]:
        """Edge names of the shortest expected-duration path ``source → target``.

        Edge cost ``duration / success`` (``inf`` when never successful); edges
        without recorded executions cost 1 step per option.  Raises
        ``networkx.NetworkXNoPath`` if the target cannot be reached.
        """
        best: dict[tuple, tuple[float, str]] = {}
        for u, v, k, data in self.graph.edges(keys=True, data=True):
            cost = 1.0 if data["n"] == 0 else (data["duration"] / data["success"] if data["success"] > 0 else np.inf)
            if np.isfinite(cost) and ((u, v) not in best or cost < best[(u, v)][0]):
                best[(u, v)] = (cost, k)
        simple = nx.DiGraph()
        simple.add_nodes_from(self.graph.nodes)
        for (u, v), (cost, k) in best.items():
            simple.add_edge(u, v, cost=cost, option=k)
        path = nx.dijkstra_path(simple, source, target, weight="cost")
        return [simple.edges[u, v]["option"] for u, v in zip(path[:-1], path[1:])]

    def validate(self) -> None:
        """Raise :class:`HierarchyError` if the options' calls form a cycle."""
        check_hierarchy(self._calls)


def check_hierarchy(calls: Mapping[str, Iterable[str]] | Iterable[Option]) -> nx.DiGraph:
    """The call graph of a hierarchy of options; :class:`HierarchyError` names a cycle if it has one.

    ``calls`` maps an option name to the names of the options it may run, or is a
    list of options each with an optional ``calls`` attribute (a sequence of options).
    """
    g = nx.DiGraph()
    if isinstance(calls, Mapping):
        items = [(str(k), [str(c) for c in v]) for k, v in calls.items()]
    else:
        items = [(o.name, [c.name for c in getattr(o, "calls", ())]) for o in calls]
    for name, callees in items:
        g.add_node(name)
        for c in callees:
            g.add_edge(name, c)
    try:
        cycle = nx.find_cycle(g)
    except nx.NetworkXNoCycle:
        return g
    names = [u for u, _ in cycle] + [cycle[0][0]]
    raise HierarchyError("options call each other in a cycle: " + " -> ".join(names)
                         + " (options calling options must form a DAG)")


# ---------------------------------------------------------------- discovery
def transition_graph(world: Layout | np.ndarray) -> nx.Graph:
    """Undirected state-transition graph over integer states.

    ``world`` is a :class:`~worlds.layout.Layout` (cells by ``layout.index``,
    edges between 4-neighbours) or a successor table ``next_state[s, a]``
    (e.g. ``GridWorld.next_state``; self-loops dropped).
    """
    g = nx.Graph()
    if isinstance(world, Layout):
        g.add_nodes_from(range(world.n_cells))
        for cell, i in world.index.items():
            for n in world.neighbours(cell):
                j = world.index[n]
                if j > i:
                    g.add_edge(i, j)
        return g
    nxt = np.asarray(world)
    if nxt.ndim != 2:
        raise ValueError(f"a successor table must be [n_states, n_actions], got shape {nxt.shape}")
    g.add_nodes_from(range(nxt.shape[0]))
    for s, row in enumerate(nxt.tolist()):
        for t in sorted(set(row)):
            if t != s:
                g.add_edge(s, t)
    return g


def experience_graph(transitions: Iterable[Transition], n_states: int | None = None) -> nx.Graph:
    """Undirected graph with an edge per observed primitive move ``s → s'`` (``s ≠ s'``)."""
    pairs = sorted({(min(int(t.obs), int(t.next_obs)), max(int(t.obs), int(t.next_obs)))
                    for t in transitions if int(t.obs) != int(t.next_obs)})
    nodes = sorted({s for p in pairs for s in p} | (set(range(n_states)) if n_states is not None else set()))
    g = nx.Graph()
    g.add_nodes_from(nodes)
    g.add_edges_from(pairs)
    return g


def bottlenecks(graph: nx.Graph, k: int, suppress: int = 2, exclude: Iterable[int] = ()) -> list[int]:
    """The ``k`` states of highest betweenness, none within ``suppress`` steps of a better one.

    ``exclude`` (e.g. the goal) is never chosen.  Fewer than ``k`` are returned if the graph runs out.
    """
    if k < 0 or suppress < 0:
        raise ValueError(f"k and suppress must be ≥ 0, got {k}, {suppress}")
    bc = nx.betweenness_centrality(graph)
    scale = max(bc.values(), default=0.0) or 1.0
    order = sorted(graph.nodes, key=lambda s: (-round(bc[s] / scale, 9), s))
    blocked = set(int(s) for s in exclude)
    chosen: list[int] = []
    for s in order:
        if len(chosen) == k:
            break
        if s in blocked:
            continue
        chosen.append(s)
        blocked.update(nx.single_source_shortest_path_length(graph, s, cutoff=suppress))
    return chosen


def subgoal_regions(graph: nx.Graph, subgoals: Sequence[int]) -> list[list[int]]:
    """Connected components of the graph without the subgoals, each sorted, ordered by first state."""
    sub = set(subgoals)
    rest = graph.subgraph([s for s in graph.nodes if s not in sub])
    comps = [sorted(c) for c in nx.connected_components(rest)]
    return sorted(comps, key=lambda c: c[0])


def subgoal_options(dynamics: TabularMDP | np.ndarray, graph: nx.Graph, subgoals: Sequence[int],
                    subgoal_gamma: float = 0.95) -> list[TabularOption]:
    """One option per (subgoal, adjacent region), trained by value iteration (module docstring).

    ``dynamics`` is ``P[s, a, s']`` (or a :class:`TabularMDP`, whose ``P`` is used).
    Pass the world's *goal-free* dynamics (e.g. ``worlds.grid.slip_model(next_state,
    no terminals, slip)``) to get options that are reusable skills: a state that is
    absorbing in ``P`` (a goal made absorbing) is a dead end to the option, which then
    avoids it — and cannot reach its subgoal if the only way passes through it.
    """
    P = np.asarray(dynamics.P if isinstance(dynamics, TabularMDP) else dynamics, float)
    if P.ndim != 3 or P.shape[0] != P.shape[2]:
        raise ValueError(f"dynamics must be P[s, a, s'], got shape {P.shape}")
    n = P.shape[0]
    if any(not 0 <= g < n for g in subgoals):
        raise ValueError(f"subgoals {list(subgoals)} must be states in [0, {n})")
    regions = subgoal_regions(graph, subgoals)
    region_of = np.full(n, -1)
    for i, reg in enumerate(regions):
        region_of[reg] = i
    out = []
    for g in subgoals:
        borders = sorted({int(region_of[m]) for m in graph.neighbors(g) if region_of[m] >= 0})
        for i in borders:
            region = np.zeros(n, bool)
            region[regions[i]] = True
            others = [h for h in subgoals if h != g and any(region_of[m] == i for m in graph.neighbors(h))]
            start = region.copy()
            start[others] = True
            acts = np.full(n, -1, dtype=np.int64)
            acts[start] = _subgoal_policy(P, region, g, subgoal_gamma)[start]
            beta = np.where(region, 0.0, 1.0)
            out.append(TabularOption(f"region {i} -> subgoal {g}", start, acts, beta))
    return out


def _subgoal_policy(P: np.ndarray, region: np.ndarray, goal: int, gamma: float) -> np.ndarray:
    """Greedy actions of the subgoal MDP: states outside ``region`` absorbing, +1 on entering ``goal``."""
    outside = ~region
    P_sub = P.copy()
    P_sub[outside] = 0.0
    idx = np.flatnonzero(outside)
    P_sub[idx, :, idx] = 1.0
    enter = P[:, :, goal].copy()
    R = np.where(outside[:, None], 0.0, enter)
    # One-step models of the primitive actions (what value_iteration builds, without its linear solves).
    models = OptionModels(R.T.copy(), gamma * P_sub.transpose(1, 0, 2) * region[None, None, :],
                          np.ones((P.shape[1], P.shape[0]), bool), tuple(f"action {a}" for a in range(P.shape[1])))
    V, _ = smdp_value_iteration(models, outside)
    Q = enter + gamma * np.einsum("sat,t->sa", P, V * region)
    return np.argmax(Q, axis=1)


def discover_options(dynamics: TabularMDP | np.ndarray, world: Layout | np.ndarray | nx.Graph, k: int = 4,
                     suppress: int = 2, subgoal_gamma: float = 0.95,
                     exclude: Iterable[int] = ()) -> tuple[list[int], list[TabularOption]]:
    """Bottleneck subgoals of ``world`` and their subgoal options: ``(subgoals, options)``.

    ``world`` gives the transition graph (a layout, a successor table or the graph
    itself, e.g. from :func:`experience_graph`); ``dynamics`` trains the options (see
    :func:`subgoal_options`); ``exclude`` lists states never to choose as subgoals.
    """
    graph = world if isinstance(world, nx.Graph) else transition_graph(world)
    subgoals = bottlenecks(graph, k, suppress, exclude=exclude)
    return subgoals, subgoal_options(dynamics, graph, subgoals, subgoal_gamma)


def option_graph(options: Sequence[TabularOption], graph: nx.Graph, subgoals: Sequence[int]) -> OptionGraph:
    """An :class:`OptionGraph` of subgoal options (from :func:`subgoal_options`).

    Nodes ``"region i"`` and ``"subgoal g"``; option ``region i -> subgoal g`` is the
    edge ``region i → subgoal g`` and, for each other subgoal ``h`` it may start in,
    the edge ``subgoal h → subgoal g`` keyed ``"<name> from subgoal h"``.
    """
    og = OptionGraph()
    for o in options:
        target = next(g for g in subgoals if o.name.endswith(f"-> subgoal {g}"))
        starts = np.flatnonzero(o.init).tolist()
        region = o.name.split(" -> ")[0]
        og.add_option(o.name, region, f"subgoal {target}", o)
        for h in starts:
            if h in subgoals:
                og.add_option(f"{o.name} from subgoal {h}", f"subgoal {h}", f"subgoal {target}", o)
    return og
