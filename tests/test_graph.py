"""Option graph, hierarchy checks and bottleneck discovery, on the four rooms and on random layouts."""

import os
import subprocess
import sys
from pathlib import Path

import networkx as nx
import numpy as np
import pytest

from options.graph import (
    HierarchyError, OptionGraph, bottlenecks, check_hierarchy, discover_options, experience_graph, option_graph,
    subgoal_options, subgoal_regions, transition_graph,
)
from options.models import TabularMDP, iterations_to_accuracy, option_models, primitive_options, smdp_value_iteration
from options.option import Option
from options.core.transition import Transition
from worlds.layout import MOVES, Layout
from worlds.layouts import FOUR_ROOMS

from conftest import grid_arrays

GAMMA = 0.9
ROOT = Path(__file__).resolve().parents[1]


def mdp_of(layout, goal, slip):
    P, arrival, terminal = grid_arrays(layout, goal, slip)
    R = np.einsum("sat,t->sa", P, arrival)
    R[terminal] = 0.0
    return TabularMDP(P, R, terminal)


def free_dynamics(layout, slip):
    """``P[s, a, s']`` of the move rule with no goal (nothing absorbing): what subgoal options train on."""
    n = layout.n_cells
    P = np.zeros((n, 4, n))
    for (r, c), i in layout.index.items():
        for a in range(4):
            for b, (dr, dc) in enumerate(MOVES):
                P[i, a, layout.index.get((r + dr, c + dc), i)] += 1.0 - slip if a == b else slip / 3.0
    return P


def random_rooms(seed: int, rows: int = 2, cols: int = 3, lo: int = 3, hi: int = 6) -> tuple[Layout, int]:
    """A rows × cols grid of rooms of random sizes, one door at a random place in each shared wall."""
    rng = np.random.default_rng(seed)
    hs, ws = rng.integers(lo, hi + 1, size=rows), rng.integers(lo, hi + 1, size=cols)
    ys, xs = np.concatenate([[0], np.cumsum(hs + 1)]), np.concatenate([[0], np.cumsum(ws + 1)])
    grid = np.full((ys[-1] + 1, xs[-1] + 1), "#")
    for i in range(rows):
        for j in range(cols):
            grid[ys[i] + 1:ys[i + 1], xs[j] + 1:xs[j + 1]] = "."
            if j + 1 < cols:
                grid[ys[i] + 1 + rng.integers(hs[i]), xs[j + 1]] = "."
            if i + 1 < rows:
                grid[ys[i + 1], xs[j] + 1 + rng.integers(ws[j])] = "."
    doors = rows * (cols - 1) + (rows - 1) * cols
    return Layout.from_string("\n".join("".join(r) for r in grid)), doors


def test_top_four_subgoals_on_the_four_rooms_lie_next_to_distinct_hallways():
    graph = transition_graph(FOUR_ROOMS)
    chosen = bottlenecks(graph, 4, suppress=2)
    halls = [FOUR_ROOMS.index[h] for h in FOUR_ROOMS.hallways]
    nearest = []
    for s in chosen:
        d = {h: nx.shortest_path_length(graph, s, h) for h in halls}
        h = min(d, key=d.get)
        assert d[h] <= 1
        nearest.append(h)
    assert sorted(nearest) == sorted(halls)
    bc = nx.betweenness_centrality(graph)
    assert max(bc, key=lambda s: (bc[s], -s)) not in halls  # raw betweenness peaks beside a hallway


def test_experience_graph_from_a_covering_random_walk_gives_the_same_subgoals():
    nxt = np.array([[FOUR_ROOMS.index.get((r + dr, c + dc), i) for dr, dc in MOVES]
                    for i, (r, c) in enumerate(FOUR_ROOMS.cells)])
    rng = np.random.default_rng(0)
    s, ts = 0, []
    for _ in range(20_000):
        a = int(rng.integers(4))
        t = int(nxt[s, a])
        ts.append(Transition.step(s, a, 0.0, t, GAMMA))
        s = t
    graph = experience_graph(ts, n_states=FOUR_ROOMS.n_cells)
    assert nx.utils.graphs_equal(graph, transition_graph(FOUR_ROOMS))
    assert bottlenecks(graph, 4) == bottlenecks(transition_graph(FOUR_ROOMS), 4)
    assert nx.utils.graphs_equal(transition_graph(nxt), transition_graph(FOUR_ROOMS))


def test_subgoal_options_follow_shortest_paths_to_their_subgoal():
    P = free_dynamics(FOUR_ROOMS, 0.0)
    n = FOUR_ROOMS.n_cells
    mdp = TabularMDP(P, np.zeros((n, 4)), np.zeros(n, bool))
    graph = transition_graph(FOUR_ROOMS)
    subgoals = bottlenecks(graph, 4)
    options = subgoal_options(P, graph, subgoals)
    assert len(options) == 8
    models = option_models(mdp, options, GAMMA)
    regions = subgoal_regions(graph, subgoals)
    for o, opt in enumerate(options):
        g = int(opt.name.rsplit(" ", 1)[1])
        region = [s for s in regions[int(opt.name.split()[1])] if not mdp.terminal[s]]
        dist = nx.single_source_shortest_path_length(graph.subgraph(region + [g]), g)
        for s in region:
            assert models.M[o, s, g] == pytest.approx(GAMMA ** dist[s], rel=1e-12)
            assert models.M[o, s].sum() == pytest.approx(GAMMA ** dist[s], rel=1e-12)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_discovered_options_plan_faster_than_primitives_on_a_random_layout(seed):
    layout, doors = random_rooms(seed)
    rng = np.random.default_rng(100 + seed)
    goal = layout.cells[int(rng.integers(layout.n_cells))]
    mdp = mdp_of(layout, goal, 1 / 3)
    subgoals, options = discover_options(free_dynamics(layout, 1 / 3), layout, k=doors,
                                         exclude=[layout.index[goal]])
    assert layout.index[goal] not in subgoals
    assert len(subgoals) == doors and len(options) >= doors
    prims = primitive_options(mdp.n_states, 4)
    V_star, hist = smdp_value_iteration(option_models(mdp, prims, GAMMA), mdp.terminal, tol=1e-13)
    V, hist_opt = smdp_value_iteration(option_models(mdp, options + prims, GAMMA), mdp.terminal, tol=1e-13)
    np.testing.assert_allclose(V, V_star, atol=1e-10)
    k_prims = iterations_to_accuracy(hist, V_star, rel=0.01)
    k_opts = iterations_to_accuracy(hist_opt, V_star, rel=0.01)
    assert k_opts < 0.75 * k_prims


def test_option_graph_learns_edge_statistics_and_plans_shortest_duration():
    og = OptionGraph()
    og.add_option("a->b", "a", "b")
    og.add_option("b->c", "b", "c")
    og.add_option("a->c direct", "a", "c")
    og.record("a->b", Transition.from_rewards(0, 0, [0.0] * 3, 1, GAMMA), True)
    og.record("a->b", Transition.from_rewards(0, 0, [0.0] * 5, 1, GAMMA), True)
    og.record("b->c", Transition.from_rewards(1, 0, [0.0, 1.0], 2, GAMMA), True)
    og.record("a->c direct", Transition.from_rewards(0, 0, [0.0] * 6, 2, GAMMA), True)
    og.record("a->c direct", Transition.from_rewards(0, 0, [0.0] * 6, 0, GAMMA), False)
    _, _, ab = og.edge("a->b")
    assert ab["n"] == 2 and ab["duration"] == 4.0 and ab["success"] == 1.0
    _, _, bc = og.edge("b->c")
    assert bc["reward"] == pytest.approx(GAMMA)
    # direct: 6 steps at 50% success = 12 expected steps > 4 + 2 via b
    assert og.plan("a", "c") == ["a->b", "b->c"]
    og.record("a->c direct", Transition.from_rewards(0, 0, [0.0] * 2, 2, GAMMA), True)
    og.record("a->c direct", Transition.from_rewards(0, 0, [0.0] * 2, 2, GAMMA), True)
    assert og.plan("a", "c") == ["a->c direct"]  # (6+6+2+2)/4 / 0.75 = 5.33 < 6
    with pytest.raises(nx.NetworkXNoPath):
        og.plan("c", "a")
    with pytest.raises(KeyError, match="no option named"):
        og.edge("missing")


def test_a_cycle_of_options_calling_options_is_an_error_naming_it():
    og = OptionGraph()
    og.add_option("clean", "x", "y", calls=["grasp", "pour"])
    og.add_option("grasp", "x", "x", calls=["reach"])
    og.add_option("pour", "y", "y")
    with pytest.raises(HierarchyError, match="grasp -> reach -> grasp"):
        og.add_option("reach", "x", "x", calls=["grasp"])
    og.validate()  # the refused edge left no trace
    assert "reach" not in [k for *_, k in og.graph.edges(keys=True)]
    a, b = Option("a", policy=lambda s: 0), Option("b", policy=lambda s: 0)
    a.calls, b.calls = [b], [a]
    with pytest.raises(HierarchyError, match="a -> b -> a"):
        check_hierarchy([a, b])
    assert nx.is_directed_acyclic_graph(check_hierarchy({"top": ["mid"], "mid": ["low"], "low": []}))


def test_option_graph_of_discovered_options_plans_between_regions():
    graph = transition_graph(FOUR_ROOMS)
    subgoals, options = discover_options(free_dynamics(FOUR_ROOMS, 0.0), graph, k=4)
    og = option_graph(options, graph, subgoals)
    plan = og.plan("region 0", f"subgoal {subgoals[-1]}")
    assert 1 <= len(plan) <= 3
    for name in plan:
        assert og.edge(name)[2]["option"] in options


def test_discovery_works_on_an_open_room_and_asks_for_more_than_exist():
    layout = Layout.from_string("""
    #######
    #.....#
    #.....#
    #.....#
    #######""")
    subgoals, options = discover_options(free_dynamics(layout, 0.0), layout, k=10, exclude=[0])
    assert 1 <= len(subgoals) < 10 and 0 not in subgoals
    for o in options:
        assert np.all(o.actions[o.init] >= 0)
    with pytest.raises(ValueError, match="must be"):
        bottlenecks(transition_graph(layout), -1)


def test_discovery_is_independent_of_pythonhashseed():
    code = ("import numpy as np, sys; sys.path.insert(0, 'tests'); from test_graph import random_rooms, mdp_of;"
            "from test_graph import free_dynamics; from options.graph import discover_options; L, d = random_rooms(5);"
            "s, o = discover_options(free_dynamics(L, 1/3), L, k=d); "
            "print(s, [x.name for x in o], sum(int(x.actions.sum()) for x in o))")
    outs = set()
    for hashseed in ("0", "12345"):
        env = dict(os.environ, PYTHONHASHSEED=hashseed, OPENBLAS_NUM_THREADS="1")
        out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True,
                             check=True, timeout=120)
        outs.add(out.stdout)
    assert len(outs) == 1
