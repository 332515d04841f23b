"""Inputs that used to be accepted silently, and sizes that used to blow up.

Each class of input has one validation place: masks (``options.learners.check_mask``),
grid actions (``GridWorld.step`` / ``BatchedGridWorld.step``), discounts
(``options.execution.check_gamma``), option time limits (``Option.__init__``) and layout
text (``worlds.layout._map_lines``).  Property tests use the "ci" hypothesis profile.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from options.env import OptionsEnv
from options.execution import check_gamma, run_option
from options.gradient import OptionPolicyGradient, SoftmaxOptionPolicy
from options.intra import IntraOptionQLearning
from options.learners import SARSA, EpsilonGreedy, QLearning, Softmax, greedy
from options.core.protocol import check_mask
from options.option import Option
from worlds import Layout, LayoutError
from worlds.grid import BatchedGridWorld, GridWorld
from worlds.layouts import FOUR_ROOMS


def open_rect(rows: int, cols: int) -> Layout:
    return Layout.from_string("\n".join(["." * cols] * rows))


# ------------------------------------------------------------------ 1. masks
def test_wrong_shape_mask_is_refused_not_broadcast():
    learner = QLearning(104, 12)
    with pytest.raises(ValueError, match=r"mask has shape \(1,\), expected \(12,\)"):
        learner.act(0, np.array([True]))
    with pytest.raises(ValueError, match=r"mask has shape \(1,\), expected \(12,\)"):
        learner.predict(0, action_masks=np.array([True]), deterministic=True)
    with pytest.raises(ValueError, match=r"mask has shape \(2, 12\), expected \(12,\)"):
        learner.value(0, np.ones((2, 12), bool))


@pytest.mark.parametrize("mask", [np.ones(12), np.ones(12, int), [1] * 12, np.ones(12, np.float32)])
def test_non_boolean_mask_is_refused(mask):
    with pytest.raises(ValueError, match="mask must be a boolean array"):
        QLearning(104, 12).act(0, mask)


@pytest.mark.parametrize("rule", [EpsilonGreedy(0.5), Softmax(1.0)])
def test_every_selection_rule_checks_its_mask(rule):
    q, rng = np.zeros(4), np.random.default_rng(0)
    with pytest.raises(ValueError, match=r"expected \(4,\)"):
        rule.select(q, np.array([True, False]), rng)
    with pytest.raises(ValueError, match=r"expected \(4,\)"):
        rule.probs(q, np.ones(5, bool))
    with pytest.raises(ValueError, match=r"expected \(4,\)"):
        greedy(q, np.ones(3, bool), rng)
    assert check_mask([True, False, True, True], 4).dtype == bool  # a list of bools is fine


def test_policy_gradient_and_intra_option_check_masks():
    pg = OptionPolicyGradient(3, n_states=5, seed=0)
    with pytest.raises(ValueError, match=r"mask has shape \(2,\), expected \(3,\)"):
        pg.act(0, np.array([True, True]))
    with pytest.raises(ValueError, match="boolean"):
        SoftmaxOptionPolicy(3, n_states=5).probs(0, np.array([1, 0, 1]))
    from options.models import primitive_options

    intra = IntraOptionQLearning(primitive_options(6, 4), 4, seed=0)
    with pytest.raises(ValueError, match=r"mask has shape \(1,\), expected \(4,\)"):
        intra.act(0, np.array([True]))
    with pytest.raises(ValueError, match=r"mask has shape \(1,\), expected \(4,\)"):
        intra.predict(0, action_masks=np.array([True]), deterministic=True)
    with pytest.raises(ValueError, match="boolean"):
        intra.act(0, np.ones(4))
    assert intra.act(0, np.array([False, False, True, False])) == 2


masks = st.integers(1, 6).flatmap(lambda n: st.tuples(
    st.just(n), st.one_of(st.lists(st.booleans(), min_size=0, max_size=8).map(np.array),
                          st.lists(st.integers(0, 1), min_size=n, max_size=n).map(np.array))))


@given(masks, st.integers(0, 2), st.sampled_from(["q", "sarsa", "softmax", "pg"]), st.booleans())
def test_act_and_predict_respect_the_mask_or_raise(n_mask, obs, kind, deterministic):
    n, mask = n_mask
    if kind == "pg":
        learner = OptionPolicyGradient(n, n_states=3, seed=0)
    elif kind == "softmax":
        learner = QLearning(3, n, seed=0, selection=Softmax(0.5))
    else:
        learner = (QLearning if kind == "q" else SARSA)(3, n, epsilon=0.5, seed=0)
    valid = mask.dtype == bool and mask.shape == (n,) and mask.any()
    for call in (lambda: learner.act(obs, mask),
                 lambda: learner.predict(obs, action_masks=mask, deterministic=deterministic)[0]):
        if valid:
            a = call()
            assert 0 <= a < n and mask[a]
        else:
            with pytest.raises(ValueError):
                call()


# ------------------------------------------------------------------ 2. actions
@pytest.mark.parametrize("action", [True, False, 2.0, 1 + 0j, np.float64(1.0), np.bool_(True), "1", None, -1, 4])
def test_grid_refuses_non_integer_actions(action):
    env = GridWorld()
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"action must be an integer in 0\.\.3"):
        env.step(action)


def test_grid_accepts_python_and_numpy_integers():
    env = GridWorld()
    env.reset(seed=0)
    for a in (0, 1, np.int64(2), np.uint8(3), np.int32(0)):
        obs, *_ = env.step(a)
        assert type(obs) is int


@pytest.mark.parametrize("actions", [np.ones(4, bool), np.ones(4), np.ones(4, complex), [True] * 4, 1])
def test_batched_grid_refuses_non_integer_actions(actions):
    env = BatchedGridWorld(4)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="actions must be an integer array"):
        env.step(actions)


# ------------------------------------------------------------------ 3. gamma
@pytest.mark.parametrize("gamma", [2, 2.0, math.nan, -1, 0, 0.0, math.inf, True, "0.9", 1 + 0j, None])
def test_gamma_must_be_finite_in_zero_one(gamma):
    env = GridWorld()
    obs, _ = env.reset(seed=0)
    with pytest.raises(ValueError, match=r"gamma = .*: must be a finite real number in \(0, 1\]"):
        run_option(env, obs, Option.primitive(0), gamma, np.random.default_rng(0))
    with pytest.raises(ValueError, match=r"gamma = .*: must be a finite real number in \(0, 1\]"):
        OptionsEnv(GridWorld(), [Option.primitive(0)], gamma=gamma)


def test_good_gammas_pass_unchanged():
    assert check_gamma(0.9) == 0.9 and check_gamma(1) == 1.0 and check_gamma(np.float32(0.5)) == 0.5
    env = GridWorld()
    obs, _ = env.reset(seed=0)
    res = run_option(env, obs, Option.primitive(1), np.float64(0.9), np.random.default_rng(0))
    assert res.transition.discount in (0.0, 0.9)


# ------------------------------------------------------------------ 4. time limits
@pytest.mark.parametrize("limit", [math.nan, math.inf, "3", True, 2.5, 3.0, 0, -2, np.float64(3.0)])
def test_bad_time_limit_names_option_and_value(limit):
    with pytest.raises(ValueError, match=r"option 'walk': time_limit = .*: must be an integer ≥ 1 or None"):
        Option("walk", lambda obs: 0, time_limit=limit)


def test_integer_time_limits():
    assert Option("a", lambda obs: 0, time_limit=np.int64(3)).time_limit == 3
    assert type(Option("a", lambda obs: 0, time_limit=np.int64(3)).time_limit) is int
    assert Option("a", lambda obs: 0).time_limit is None


# ------------------------------------------------------------------ 5. layout text
def test_leading_free_column_and_all_space_first_row_are_kept():
    text = "     \n ..#.\n  ...\n#####"
    layout = Layout.from_string(text)
    assert (layout.height, layout.width) == (4, 5)
    assert (0, 0) in layout.index and (1, 0) in layout.index and (2, 0) in layout.index
    assert layout.n_cells == 5 + 4 + 5
    assert str(layout) == text
    # A free first column under an all-space last row.
    layout = Layout.from_string(" #\n #\n  ")
    assert (layout.height, layout.width) == (3, 2) and layout.n_cells == 4


def test_indented_triple_quoted_form_still_strips_its_indentation():
    layout = Layout.from_string("""
        #####
        #. .#
        #####
        """)
    assert (layout.height, layout.width) == (3, 5) and layout.n_cells == 3
    with pytest.raises(LayoutError) as err:
        Layout.from_string("\n    #####\n    #.?.#\n    #####\n")
    assert (err.value.line, err.value.column) == (3, 7)


def test_empty_text_and_trailing_newlines():
    assert Layout.from_string("#.#\n").height == 1
    assert Layout.from_string("\n#.#\n\n").height == 1
    for text in ("", "\n", "\n\n", "\n   \n"):
        with pytest.raises(LayoutError, match="empty"):
            Layout.from_string(text)


map_chars = st.sampled_from(list("#. +SGab") + ["\t", "*", "é", "\n", "\n", "\n"])


@given(st.text(map_chars, max_size=80))
def test_parser_works_or_raises_layout_error_naming_the_place(text):
    try:
        layout = Layout.from_string(text)
    except LayoutError as err:
        assert not isinstance(err, IndexError)
        msg = str(err)
        assert err.line is None or msg.startswith(f"line {err.line}")
        return
    assert layout.n_cells >= 1 and len(layout.cells) + len(layout.walls) == layout.height * layout.width
    assert sum(len(r) for r in layout.rooms) + len(layout.hallways) == layout.n_cells
    assert layout.graph.number_of_nodes() == layout.n_cells


@given(st.lists(st.text(st.sampled_from("#. "), min_size=3, max_size=3), min_size=1, max_size=4))
def test_plain_maps_keep_every_row_and_column(rows):
    text = "\n".join(rows)
    if "." not in text and " " not in text:
        return
    layout = Layout.from_string(text)
    assert (layout.height, layout.width) == (len(rows), 3)
    assert layout.n_cells == sum(ch != "#" for ch in text if ch != "\n")


# ------------------------------------------------------------------ 6. sizes
def test_300_by_300_open_layout_graph_and_rooms():
    r = c = 300
    layout = open_rect(r, c)
    assert layout.n_cells == r * c and layout.hallways == ()
    g = layout.graph
    assert g.number_of_nodes() == r * c
    assert g.number_of_edges() == r * (c - 1) + c * (r - 1)
    assert len(layout.rooms) == 1 and len(layout.rooms[0]) == r * c
    assert set(g.neighbors((0, 0))) == {(1, 0), (0, 1)}


def test_graph_edges_match_the_neighbour_rule_and_order():
    g = FOUR_ROOMS.graph
    expected = [(cell, n) for cell in FOUR_ROOMS.cells for n in FOUR_ROOMS.neighbours(cell)
                if FOUR_ROOMS.index[n] > FOUR_ROOMS.index[cell]]
    assert list(g.edges()) == [e for e in _edge_order(g, expected)]
    assert g.number_of_edges() == len(expected)


def _edge_order(g, expected):
    # networkx reports edges by node insertion order; build the same view from the expected list.
    import networkx as nx

    h = nx.Graph()
    h.add_nodes_from(FOUR_ROOMS.cells)
    h.add_edges_from(expected)
    return list(h.edges())


def test_120_by_120_gridworld_constructs_and_steps_without_dense_P():
    n = 120
    layout = Layout.from_string("\n".join(["#" * (n + 2)] + ["#" + "." * n + "#"] * n + ["#" * (n + 2)]))
    env = GridWorld(layout, start=(1, 1), goal=(n, n))
    assert "_P_dense" not in env.__dict__  # never built unless asked for
    obs, _ = env.reset(seed=0)
    for i in range(200):
        obs, reward, terminated, truncated, _ = env.step(i % 4)
        assert 0 <= obs < n * n
    assert env.R.shape == (n * n, 4) and env.P_sparse.shape == (4 * n * n, n * n)
    np.testing.assert_allclose(env.P_sparse.sum(axis=1), 1.0)
    batched = BatchedGridWorld(8, layout, start=None, goal=(n, n))
    batched.reset(seed=0)
    obs, *_ = batched.step(np.zeros(8, np.int64))
    assert obs.shape == (8,)


def test_lazy_P_equals_the_dense_model():
    from worlds.grid_model import slip_model

    env = GridWorld(goal_reward=2.0, step_reward=-0.5)
    P = env.P
    assert P is env.P  # cached
    np.testing.assert_array_equal(P, slip_model(env.next_state, env.terminal, env.slip))
    np.testing.assert_array_equal(env.P_sparse.toarray().reshape(P.shape), P)
    r = np.full(env.n_cells, -0.5)
    r[env.goal] = 2.0
    expected = P @ r
    expected[env.terminal] = 0.0
    np.testing.assert_allclose(env.R, expected, rtol=0, atol=1e-15)


@given(st.integers(1, 4), st.integers(1, 5), st.one_of(st.floats(-0.5, 1.5), st.just(math.nan)),
       st.one_of(st.none(), st.integers(-2, 6), st.floats(0, 5), st.booleans()),
       st.one_of(st.integers(-1, 20), st.tuples(st.integers(-1, 5), st.integers(-1, 6)), st.just("S")),
       st.lists(st.one_of(st.integers(-1, 4), st.booleans(), st.floats(0, 3)), max_size=6))
def test_gridworld_random_arguments_work_or_raise_value_error(rows, cols, slip, horizon, goal, actions):
    layout = open_rect(rows, cols)
    try:
        env = GridWorld(layout, start=None, goal=goal, slip=slip, max_episode_steps=horizon)
    except ValueError:  # LayoutError is a ValueError
        return
    obs, info = env.reset(seed=0)
    assert 0 <= obs < layout.n_cells and info["cell"] == layout.cells[obs]
    for a in actions:
        ok = type(a) is int and 0 <= a < 4
        if not ok:
            with pytest.raises(ValueError):
                env.step(a)
            continue
        obs, reward, terminated, truncated, _ = env.step(a)
        assert 0 <= obs < layout.n_cells
        if terminated or truncated:
            obs, _ = env.reset()


@given(st.lists(st.text(st.sampled_from("#.#.."), min_size=6, max_size=6), min_size=1, max_size=6))
def test_components_without_and_with_scipy_agree(rows):
    import worlds.layout as layout_module

    text = "\n".join(rows)
    if "." not in text:
        return
    small = Layout.from_string(text)
    saved = layout_module._SMALL
    layout_module._SMALL = 0
    try:
        big = Layout.from_string(text)
        assert big.component.tolist() == small.component.tolist()
        assert big.rooms == small.rooms
    finally:
        layout_module._SMALL = saved
    import networkx as nx

    comps = sorted((sorted(c) for c in nx.connected_components(small.graph)), key=lambda c: c[0])
    assert [len(c) for c in comps] == np.bincount(small.component).tolist()
