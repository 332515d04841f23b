"""Option discovery in the continuous four rooms: the sampled graph against the layout, the discovered
doorways, an automatically trained skill from a held-out start, seeds, bad input."""

from dataclasses import replace

import networkx as nx
import numpy as np
import pytest

from options.graph import transition_graph
from benchmarks.experiments.discovery_continuous import (DiscoveryContinuousConfig, cell_moves, discover_subgoals,
                                                         flat_options, goal_cells, goal_option, goal_set, learn_goal,
                                                         run, run_skill, sample, subgoal_structure, train_skills)
from worlds import physics
from worlds.four_rooms import FourRoomsEnv
from worlds.layouts import FOUR_ROOMS as L

CONFIG = DiscoveryContinuousConfig(sample_episodes=400, train_starts=3, heldout_starts=1)


@pytest.fixture(scope="module")
def samples():
    return sample(CONFIG)


def edges(graph: nx.Graph) -> set[frozenset]:
    return {frozenset(e) for e in graph.edges}


def test_sampled_graph_recovers_the_layout_adjacency(samples):
    truth = transition_graph(L)
    assert samples.steps == CONFIG.sample_episodes * CONFIG.sample_length == len(samples.S)
    assert edges(samples.graph) <= edges(truth)                       # every edge seen is a true edge
    comps = sorted(sorted(c) for c in nx.connected_components(samples.graph))
    assert comps == sorted(sorted(c) for c in nx.connected_components(truth))
    assert edges(samples.graph) == edges(truth)                       # 20 000 steps see all 168 edges


def test_few_samples_see_only_true_edges():
    few = sample(replace(CONFIG, sample_episodes=10))
    assert 0 < few.graph.number_of_edges() < transition_graph(L).number_of_edges()
    assert edges(few.graph) <= edges(transition_graph(L))


def test_diagonal_step_is_split_through_the_first_boundary_crossed():
    # Cell (1, 1) covers x in [1, 2], y in [11, 12]; cell (2, 2) covers x in [2, 3], y in [10, 11].
    # (1.9, 11.1) -> (2.1, 10.95) crosses x = 2 at t = 0.5 and y = 11 at t = 2/3: through cell (1, 2).
    moves = cell_moves(L, np.array([[1.9, 11.1], [2.1, 10.95]]))
    assert [tuple(L.cells[s] for s in m) for m in moves.tolist()] == [((1, 1), (1, 2)), ((1, 2), (2, 2))]
    # (1.8, 11.01) -> (2.01, 10.8) crosses y = 11 at t = 1/21 and x = 2 at t = 20/21: through cell (2, 1).
    moves = cell_moves(L, np.array([[1.8, 11.01], [2.01, 10.8]]))
    assert [tuple(L.cells[s] for s in m) for m in moves.tolist()] == [((1, 1), (2, 1)), ((2, 1), (2, 2))]
    assert cell_moves(L, np.array([[1.5, 11.5], [1.6, 11.4]])).shape == (0, 2)


def test_betweenness_on_the_sampled_graph_finds_the_four_hallways(samples):
    found, subgoals = discover_subgoals(samples.graph, 4, 2, 0.5)
    assert sorted(L.cells[s] for s in subgoals) == sorted(L.hallways)
    assert all(nx.shortest_path_length(samples.graph, b, s) <= 1 for b, s in zip(found, subgoals))
    regions, options = subgoal_structure(samples.graph, subgoals)
    assert sorted(sorted(L.cells[s] for s in r) for r in regions) == sorted(sorted(r) for r in L.rooms)
    assert len(options) == 8


def test_goal_cells_on_the_layout_are_the_room_and_its_hallways():
    graph, halls = transition_graph(L), [L.index[h] for h in L.hallways]
    goal = (1, 1)
    room = L.room_of(goal)
    expected = set(L.rooms[room]) | {h for h in L.hallways if room in L.hallway_rooms[h]}
    assert {L.cells[s] for s in goal_cells(graph, halls, L.index[goal])} == expected
    hall = L.hallways[0]
    both = set().union(*(L.rooms[r] for r in L.hallway_rooms[hall]))
    got = {L.cells[s] for s in goal_cells(graph, halls, L.index[hall])}
    assert both < got and hall in got


def test_trained_skill_reaches_its_subgoal_from_a_held_out_start(samples):
    _, subgoals = discover_subgoals(samples.graph)
    options, _, records, steps = train_skills(samples, subgoals, CONFIG)
    assert steps > 0 and len(options) == 8
    _, structure = subgoal_structure(samples.graph, subgoals)
    env = FourRoomsEnv(L, max_episode_steps=1000)
    env.reset(seed=5)
    for (g, _, init), option in zip(structure, options):
        far = max((s for s in init if s != g), key=lambda s: (nx.shortest_path_length(samples.graph, s, g), s))
        start = np.array(physics.cell_center(L, L.cells[far])) + np.array([0.13, -0.17])
        reached, S, _, _ = run_skill(env, option, g, start, CONFIG.time_limit)
        assert reached, (option.name, L.cells[far])
        assert len(S) <= CONFIG.time_limit


def test_hierarchy_solves_a_corner_goal(samples):
    _, subgoals = discover_subgoals(samples.graph)
    options, model, _, _ = train_skills(samples, subgoals, replace(CONFIG, train_starts=1))
    goal = (11, 11)
    mine = options + [goal_option(model, L, samples.graph, subgoals, goal, CONFIG)]
    res = learn_goal(mine, goal, 0, replace(CONFIG, episodes=25, eval_episodes=10))
    assert res["success"] >= 0.9
    flat = learn_goal(flat_options(5), goal, 0, CONFIG, total_steps=777)
    assert flat["learning_steps"] == 777


def test_seeds_reproduce():
    a, b = sample(replace(CONFIG, sample_episodes=5)), sample(replace(CONFIG, sample_episodes=5))
    c = sample(replace(CONFIG, sample_episodes=5, seed=1))
    np.testing.assert_array_equal(a.S2, b.S2)
    np.testing.assert_array_equal(a.moves, b.moves)
    assert not np.array_equal(a.S2, c.S2)
    rng = lambda: np.random.default_rng(3)  # noqa: E731
    assert goal_set(L, 4, rng()) == goal_set(L, 4, rng())


def test_goal_set_covers_hallways_corners_and_rooms():
    goals = goal_set(L, 4, np.random.default_rng(0))
    assert len(goals) == len(set(goals)) == 12
    assert set(L.hallways) <= set(goals)
    assert {(1, 1), (1, 11), (11, 1), (11, 11)} <= set(goals)
    assert {L.room_of(g) for g in goals} == {None, 0, 1, 2, 3}


@pytest.mark.parametrize("field, value, match", [("sample_episodes", 0, "sample_episodes"),
                                                  ("explore_rho", 1.5, "explore_rho"),
                                                  ("explore_sigma", 0.0, "explore_sigma"),
                                                  ("gamma", 0.0, "gamma"), ("seed", -1, "seed")])
def test_bad_config_raises(field, value, match):
    with pytest.raises(ValueError, match=match):
        DiscoveryContinuousConfig(**{field: value})


def test_bad_input_raises(samples):
    with pytest.raises(ValueError, match="positions"):
        cell_moves(L, np.zeros((1, 2)))
    with pytest.raises(ValueError, match="jumps"):
        cell_moves(L, np.array([[1.5, 11.5], [3.5, 11.5]]))
    with pytest.raises(TypeError, match="layout"):
        cell_moves("four rooms", np.zeros((2, 2)))
    split = nx.Graph([(0, 1), (2, 3)])
    with pytest.raises(ValueError, match="connected components"):
        discover_subgoals(split)
    with pytest.raises(ValueError, match="doorway_ratio"):
        discover_subgoals(samples.graph, doorway_ratio=2.0)
    with pytest.raises(ValueError, match="goal"):
        goal_cells(samples.graph, [], 10_000)
    with pytest.raises(ValueError, match="repeat"):
        flat_options(0)
    with pytest.raises(ValueError, match="hierarchies"):
        run(CONFIG, hierarchies=("options",))


def test_benchmark_emits_both_figures_from_the_results(monkeypatch, capsys):
    import json

    from benchmarks import _discovery_continuous as bench

    goals = [[1, 1], [3, 6]]
    rows = lambda values, **kw: [{"success": v, "learning_steps": 100, "eval_steps": 50.0, **kw}  # noqa: E731
                                 for v in values]
    fake = {"train_steps": 22_000, "peer_train_steps": 110_000, "sample_steps": 20_000, "subgoals": [],
            "bottlenecks": [], "graph_edges": 168, "skills": [{"heldout_success": 1.0}], "goals": goals,
            "results": {"discovered": rows([1.0, 0.5, 1.0, 1.0]), "hand_designed": rows([1.0, 1.0, 1.0, 0.0]),
                        "flat": rows([0.25, 0.0, 0.0, 0.25], budget_steps=300),
                        "flat_full": rows([1.0, 0.0], budget_steps=9000)}}
    monkeypatch.setattr(bench, "run", lambda config: fake)
    out = bench.main(["--seeds", "2"])
    lines = [json.loads(x) for x in capsys.readouterr().out.strip().splitlines()]
    assert [x["figure"] for x in lines] == ["continuous_discovered_success", "fourrooms_anygoal_success"]
    first, second = out["continuous_discovered_success"], out["fourrooms_anygoal_success"]
    assert first["value"] == pytest.approx(0.875) and first["peer_value"] == pytest.approx(0.75)
    assert first["ratio"] == pytest.approx(0.875 / 0.75)
    assert first["per_goal"] == [0.75, 1.0] and first["peer_per_goal"] == [1.0, 0.5]   # rows are goal-major
    assert (first["train_steps"], first["peer_train_steps"]) == (22_000, 110_000)
    assert second["peer_value"] == pytest.approx(0.125) and second["flat_full_budget_success"] == 0.5
    assert second["peer_budget_steps"] == 300 and second["budget_steps"] == 100
    assert "iqm_low" in first and "probability_of_improvement" in second
