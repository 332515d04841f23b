"""Exact option models and (SMDP) value iteration against independent solutions."""

import networkx as nx
import numpy as np
import pytest

from options.room_options import hallway_options
from options.models import (
    TabularMDP, expected_steps, iterations_to_accuracy, min_expected_steps, option_models, primitive_options,
    smdp_value_iteration, value_iteration,
)
from options.option import TabularOption
from worlds.layouts import FOUR_ROOMS, G1, G2

from conftest import grid_arrays

GAMMA = 0.9


def four_rooms_mdp(goal, slip):
    P, arrival, terminal = grid_arrays(FOUR_ROOMS, goal, slip)
    R = np.einsum("sat,t->sa", P, arrival)
    R[terminal] = 0.0
    return TabularMDP(P, R, terminal)


def policy_iteration(mdp: TabularMDP, gamma: float) -> np.ndarray:
    """Independent optimal values: policy evaluation by linear solves until the policy is stable."""
    n = mdp.n_states
    live = ~mdp.terminal
    policy = np.zeros(n, dtype=int)
    while True:
        P_pi = mdp.P[np.arange(n), policy] * live[None, :]
        r_pi = mdp.R[np.arange(n), policy]
        V = np.linalg.solve(np.eye(n) - gamma * P_pi, r_pi)
        V[mdp.terminal] = 0.0
        q = mdp.R + gamma * np.einsum("sat,t->sa", mdp.P, V * live)
        new = np.where(q.max(axis=1) > q[np.arange(n), policy] + 1e-12, q.argmax(axis=1), policy)
        if np.array_equal(new, policy):
            return V
        policy = new


@pytest.mark.parametrize("goal,slip", [(G1, 0.0), (G1, 1 / 3), (G2, 1 / 3)])
def test_value_iteration_equals_policy_iteration(goal, slip):
    mdp = four_rooms_mdp(goal, slip)
    V, _ = value_iteration(mdp, GAMMA, tol=1e-13)
    np.testing.assert_allclose(V, policy_iteration(mdp, GAMMA), atol=1e-10)


def test_deterministic_values_are_gamma_to_the_distance():
    mdp = four_rooms_mdp(G1, 0.0)
    V, _ = value_iteration(mdp, GAMMA, tol=1e-14)
    dist = nx.single_source_shortest_path_length(FOUR_ROOMS.graph, G1)
    for cell, i in FOUR_ROOMS.index.items():
        expected = 0.0 if cell == G1 else GAMMA ** (dist[cell] - 1)
        assert V[i] == pytest.approx(expected, abs=1e-12)


def test_hallway_option_model_deterministic_closed_form():
    """Deterministic moves: r_o = 0 unless the goal is hit; p_o(s, target) = γ^{d(s, target)}."""
    mdp = four_rooms_mdp(G2, 0.0)  # G2 is mid-room: pick an option whose room does not hold it
    options = hallway_options(FOUR_ROOMS)
    models = option_models(mdp, options, GAMMA)
    o = 0  # room 0 -> its first hallway
    target = next(h for h in FOUR_ROOMS.hallways if FOUR_ROOMS.index[h] == int(np.argmax(models.M[o].sum(axis=0))))
    room = FOUR_ROOMS.rooms[0] | {target}
    dist = nx.single_source_shortest_path_length(FOUR_ROOMS.graph.subgraph(room), target)
    for cell in FOUR_ROOMS.rooms[0]:
        s = FOUR_ROOMS.index[cell]
        assert models.R[o, s] == 0.0
        assert models.M[o, s, FOUR_ROOMS.index[target]] == pytest.approx(GAMMA ** dist[cell], rel=1e-12)
        assert models.M[o, s].sum() == pytest.approx(GAMMA ** dist[cell], rel=1e-12)


def test_option_model_of_a_chain_option():
    """A 'walk right' option on a 1-D chain with slip: closed-form absorbing-chain values."""
    n, p, g = 6, 0.8, 0.95  # move right w.p. p, stay otherwise; goal at the right end
    P = np.zeros((n, 1, n))
    for s in range(n - 1):
        P[s, 0, s + 1] = p
        P[s, 0, s] = 1 - p
    P[n - 1, 0, n - 1] = 1.0
    R = np.zeros((n, 1))
    R[n - 2, 0] = p
    terminal = np.zeros(n, bool)
    terminal[-1] = True
    mdp = TabularMDP(P, R, terminal)
    beta = np.zeros(n)
    opt = TabularOption("right", np.ones(n, bool), np.zeros(n, int), beta)
    models = option_models(mdp, [opt], g)
    step = g * p / (1 - g * (1 - p))  # E[γ^T] for one geometric advance
    for s in range(n - 1):
        assert models.R[0, s] == pytest.approx(step ** (n - 1 - s) / g, rel=1e-12)
        assert np.allclose(models.M[0, s], 0.0)  # the only stop is the terminal state, worth 0


def test_smdp_vi_with_hallway_options_exact_after_two_iterations_g1():
    mdp = four_rooms_mdp(G1, 0.0)
    models = option_models(mdp, hallway_options(FOUR_ROOMS), GAMMA)
    V, history = smdp_value_iteration(models, mdp.terminal)
    np.testing.assert_allclose(history[2], V, atol=1e-12)
    assert not np.allclose(history[1], V, atol=1e-6)
    V_star, _ = value_iteration(mdp, GAMMA, tol=1e-14)
    np.testing.assert_allclose(V, V_star, atol=1e-12)  # hallway options are optimal for G1 here
    _, prim = value_iteration(mdp, GAMMA, tol=1e-14)
    assert iterations_to_accuracy(prim, V_star, atol=1e-9) > 10  # primitives spread a cell per sweep


def test_stochastic_moves_options_reach_one_percent_sooner_than_primitives():
    mdp = four_rooms_mdp(G1, 1 / 3)
    V_p, hist_p = value_iteration(mdp, GAMMA, tol=1e-13)
    models = option_models(mdp, hallway_options(FOUR_ROOMS), GAMMA)
    V_h, hist_h = smdp_value_iteration(models, mdp.terminal, tol=1e-13)
    k_h = iterations_to_accuracy(hist_h, V_h, rel=0.01)
    k_p = iterations_to_accuracy(hist_p, V_p, rel=0.01)
    assert k_h < k_p
    assert np.all(V_h <= V_p + 1e-12)  # options restrict the policy class


def test_models_reject_inconsistent_mdp():
    with pytest.raises(ValueError, match="sum to 1"):
        TabularMDP(np.zeros((2, 1, 2)), np.zeros((2, 1)), np.zeros(2, bool))
    with pytest.raises(ValueError, match="inconsistent shapes"):
        TabularMDP(np.ones((2, 1, 2)) / 2, np.zeros((3, 1)), np.zeros(2, bool))
    with pytest.raises(ValueError, match="no options"):
        option_models(four_rooms_mdp(G1, 0.0), [], GAMMA)
    assert len(primitive_options(5, 3)) == 3


def test_min_expected_steps_and_expected_steps_of_an_option_policy():
    mdp = four_rooms_mdp(G1, 0.0)
    T = min_expected_steps(mdp)
    dist = nx.single_source_shortest_path_length(FOUR_ROOMS.graph, G1)
    for cell, i in FOUR_ROOMS.index.items():
        assert T[i] == pytest.approx(dist[cell])
    options = hallway_options(FOUR_ROOMS)
    models = option_models(mdp, options, GAMMA)
    V, _ = smdp_value_iteration(models, mdp.terminal)
    q = models.q_values(V)
    choice = np.where(np.isfinite(q).any(axis=1), np.nan_to_num(q, neginf=-1e9).argmax(axis=1), -1)
    start = FOUR_ROOMS.index[(1, 1)]
    assert expected_steps(mdp, options, choice, start) == pytest.approx(dist[(1, 1)])
    # stochastic moves: the expected steps of always walking right-then-down satisfy T = 1 + P T
    slip = four_rooms_mdp(G1, 1 / 3)
    prims = primitive_options(FOUR_ROOMS.n_cells, 4)
    pol = np.array([3 if c[1] < 9 else (1 if c[0] < 7 else 0) for c in FOUR_ROOMS.cells])
    T_pol = expected_steps(slip, prims, pol, start)
    live = ~slip.terminal
    P_pol = slip.P[np.arange(slip.n_states), pol] * live[None, :]
    exact = np.linalg.solve(np.eye(slip.n_states) - P_pol + np.diag(~live), live.astype(float))
    assert T_pol == pytest.approx(exact[start], rel=1e-9)
    assert min_expected_steps(slip)[start] <= T_pol
    never = np.full(FOUR_ROOMS.n_cells, 0)  # always 'up' with deterministic moves: never reaches G1
    assert expected_steps(mdp, prims, never, start) == float("inf")
    assert 1e5 < expected_steps(slip, prims, never, start) < float("inf")  # slips get there, eventually
