"""Interruption never does worse than call-and-return greedy over Q_O*, exactly and by Monte Carlo."""

import functools

import numpy as np
import pytest

from options.room_options import hallway_options
from options.interruption import InterruptionRule, interruption_values, run_episode, run_with_interruption
from options.models import TabularMDP, option_models, primitive_options, smdp_value_iteration
from options.option import TabularOption
from worlds.grid import GridWorld
from worlds.layouts import FOUR_ROOMS, G1, G2, START

from conftest import grid_arrays

GAMMA = 0.9


@functools.cache
def setup(goal, slip, with_primitives=False):
    """Exact MDP, options, V_O* and Q_O* (cached: tests only read them)."""
    P, arrival, terminal = grid_arrays(FOUR_ROOMS, goal, slip)
    R = np.einsum("sat,t->sa", P, arrival)
    R[terminal] = 0.0
    mdp = TabularMDP(P, R, terminal)
    options = hallway_options(FOUR_ROOMS)
    if with_primitives:
        options += primitive_options(FOUR_ROOMS.n_cells, 4)
    models = option_models(mdp, options, GAMMA)
    V, _ = smdp_value_iteration(models, terminal, tol=1e-14)
    return mdp, options, V, models.q_values(V)


CASES = [(G1, 0.0, False), (G1, 1 / 3, False), (G2, 1 / 3, False), (G2, 0.0, True), (G2, 1 / 3, True)]


@pytest.mark.parametrize("goal,slip,prims", CASES)
def test_without_interruption_the_exact_chain_gives_the_smdp_optimal_values(goal, slip, prims):
    mdp, options, V, Q = setup(goal, slip, prims)
    np.testing.assert_allclose(interruption_values(mdp, options, Q, GAMMA, interrupt=False), V, atol=1e-12)


@pytest.mark.parametrize("goal,slip,prims", CASES)
def test_interruption_never_does_worse_in_any_state(goal, slip, prims):
    mdp, options, V, Q = setup(goal, slip, prims)
    V_int = interruption_values(mdp, options, Q, GAMMA, interrupt=True)
    assert np.all(V_int >= V - 1e-12)


def test_interruption_does_strictly_better_with_hallway_options_and_a_mid_room_goal():
    """G2 with the eight hallway options and 2/3 moves: interrupting beats the SMDP-optimal policy."""
    mdp, options, V, Q = setup(G2, 1 / 3)
    V_int = interruption_values(mdp, options, Q, GAMMA)
    s = FOUR_ROOMS.index[START]
    assert V_int[s] > V[s] + 0.004
    assert (V_int > V + 1e-6).sum() >= 20


def test_monte_carlo_returns_agree_with_the_exact_values_and_interruption_is_not_worse():
    mdp, options, V, Q = setup(G2, 1 / 3)
    V_int = interruption_values(mdp, options, Q, GAMMA)
    env = GridWorld(FOUR_ROOMS, start=START, goal=G2, slip=1 / 3)
    np.testing.assert_allclose(env.P, mdp.P, atol=1e-15)
    rule = InterruptionRule(Q, options)
    s = FOUR_ROOMS.index[START]
    n = 1500
    stats = {}
    for interrupt, exact in ((False, V[s]), (True, V_int[s])):
        episodes = [run_episode(env, rule, GAMMA, interrupt=interrupt, seed=11 if i == 0 else None, max_steps=2000)
                    for i in range(n)]
        returns = np.array([e["return"] for e in episodes])
        mean, se = returns.mean(), returns.std(ddof=1) / np.sqrt(n)
        assert abs(mean - exact) < 4.5 * se, (interrupt, mean, exact, se)
        stats[interrupt] = (mean, se, sum(e["interruptions"] for e in episodes))
    (m0, se0, i0), (m1, se1, i1) = stats[False], stats[True]
    assert i0 == 0 and i1 > 0
    assert m1 - m0 > -3.0 * np.hypot(se0, se1)


def test_run_with_interruption_stops_when_another_option_is_better():
    """A 3-state chain: option 0 walks right forever, option 1 is preferred from state 1 on."""
    n = 4
    P = np.zeros((n, 1, n))
    for s in range(n - 1):
        P[s, 0, s + 1] = 1.0
    P[n - 1, 0, n - 1] = 1.0
    arrival = np.zeros(n)
    arrival[n - 1] = 1.0
    terminal = np.zeros(n, bool)
    terminal[n - 1] = True
    from conftest import ArrivalEnv
    env = ArrivalEnv(P, arrival, terminal, 0)
    walk = TabularOption("walk", np.ones(n, bool), np.zeros(n, dtype=np.int64), np.zeros(n))
    other = TabularOption("other", np.ones(n, bool), np.zeros(n, dtype=np.int64), np.ones(n))
    q = np.array([[1.0, 0.0], [0.0, 1.0], [0.0, 1.0], [0.0, 0.0]])
    rule = InterruptionRule(q, [walk, other])
    obs, _ = env.reset(seed=0)
    res = run_with_interruption(env, obs, 0, rule, GAMMA, np.random.default_rng(0))
    assert res.interrupted and res.transition.k == 1 and res.next_obs == 1
    stats = run_episode(env, rule, GAMMA, interrupt=False, seed=0)
    assert stats["decisions"] == 1 and stats["steps"] == 3 and stats["interruptions"] == 0
    stats = run_episode(env, rule, GAMMA, interrupt=True, seed=0)
    assert stats["decisions"] == 3 and stats["steps"] == 3 and stats["interruptions"] == 1   # walk, other, other


def test_bad_q_shape_is_refused():
    mdp, options, _, Q = setup(G1, 0.0)
    with pytest.raises(ValueError, match="q has shape"):
        InterruptionRule(Q[:, :3], options)
    with pytest.raises(ValueError, match="q has shape"):
        interruption_values(mdp, options, Q[:5], GAMMA)
