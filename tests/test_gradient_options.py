"""Policy gradient over options: the score, the REINFORCE step, learning on a small problem, save/load."""

import networkx as nx
import numpy as np
import pytest

from options.core.checkpoint import CheckpointError
from options.env import OptionsEnv
from options.gradient import OptionPolicyGradient, SoftmaxOptionPolicy, policy_values
from options.room_options import hallway_options
from options.models import TabularMDP, option_models, primitive_options, smdp_value_iteration
from options.core.transition import Transition
from options.core.values import TD0, Linear, MonteCarlo, Tabular, discounted_returns
from worlds.grid import GridWorld
from worlds.layout import Layout

from conftest import grid_arrays

GAMMA = 0.9
TWO_ROOMS = Layout.from_string("""
#########
#   #   #
#       #
#   #   #
#########""")
START, GOAL = (1, 1), (3, 7)


def problem():
    P, arrival, terminal = grid_arrays(TWO_ROOMS, GOAL, 0.0)
    R = np.einsum("sat,t->sa", P, arrival)
    R[terminal] = 0.0
    mdp = TabularMDP(P, R, terminal)
    with pytest.warns(UserWarning, match="single hallway"):   # both rooms are dead ends: the paper's options only
        options = hallway_options(TWO_ROOMS, enter_dead_ends=False) + primitive_options(TWO_ROOMS.n_cells, 4)
    models = option_models(mdp, options, GAMMA)
    V, _ = smdp_value_iteration(models, terminal, tol=1e-14)
    env = GridWorld(TWO_ROOMS, start=START, goal=GOAL, slip=0.0, max_episode_steps=200)
    np.testing.assert_allclose(env.P, P, atol=1e-15)
    return mdp, options, models, V, env


def start_value(learner, options, models, mdp):
    init = models.init.T
    probs = np.array([learner.policy.probs(s, init[s]) if init[s].any() else np.zeros(len(options))
                      for s in range(mdp.n_states)])
    return policy_values(probs, models, mdp.terminal)[TWO_ROOMS.index[START]]


def row_col_features(s):
    """Row one-hot, column one-hot and a bias: 3 + 7 + 1 features, not a table."""
    r, c = TWO_ROOMS.cells[s]
    x = np.zeros(11)
    x[r - 1] = 1.0
    x[3 + c - 1] = 1.0
    x[10] = 1.0
    return x


@pytest.mark.parametrize("linear", [False, True])
def test_score_matches_finite_differences_of_log_pi(linear):
    rng = np.random.default_rng(0)
    pol = SoftmaxOptionPolicy(5, features=row_col_features, n_features=11) if linear \
        else SoftmaxOptionPolicy(5, n_states=TWO_ROOMS.n_cells)
    pol.theta = rng.normal(size=pol.theta.shape)
    mask = np.array([True, False, True, True, False])
    s, o, eps = 4, 2, 1e-6
    g = pol.score(s, o, mask)
    num = np.zeros_like(g)
    for idx in np.ndindex(*g.shape):
        for sign in (1, -1):
            pol.theta[idx] += sign * eps
            num[idx] += sign * np.log(pol.probs(s, mask)[o]) / (2 * eps)
            pol.theta[idx] -= sign * eps
    np.testing.assert_allclose(g, num, atol=1e-7)
    assert np.all(g[:, ~mask] == 0.0)
    assert pol.probs(s, mask)[~mask].sum() == 0.0


def test_reinforce_step_is_alpha_gamma_t_advantage_times_score():
    pol_learner = OptionPolicyGradient(3, n_states=4, alpha=0.5, baseline=TD0(Tabular(4), alpha=0.1), seed=0)
    pol_learner.baseline.weights[:] = [0.1, 0.2, 0.3, 0.0]
    pol_learner.policy.theta = np.arange(12, dtype=float).reshape(4, 3) / 10
    ts = [Transition.from_rewards(0, 1, [0.0, 1.0], 2, GAMMA), Transition.step(2, 0, 2.0, 3, GAMMA, terminated=True)]
    masks = [np.array([True, True, False]), None]
    theta0 = pol_learner.policy.theta.copy()
    b = [0.1, 0.3]
    G = discounted_returns(ts)
    expected = theta0 + 0.5 * ((G[0] - b[0]) * pol_learner.policy.score(0, 1, masks[0])
                               + GAMMA ** 2 * (G[1] - b[1]) * pol_learner.policy.score(2, 0, None))
    adv = pol_learner.update_episode(ts, masks)
    np.testing.assert_allclose(adv, G - b)
    np.testing.assert_allclose(pol_learner.policy.theta, expected, atol=1e-12)
    assert pol_learner.baseline.weights[0] != 0.1  # the baseline learned from the same episode


def test_policy_values_of_the_greedy_policy_are_the_smdp_optimal_values():
    mdp, options, models, V, _ = problem()
    Q = models.q_values(V)
    live = ~mdp.terminal
    probs = np.zeros_like(Q)
    probs[live, np.argmax(Q[live], axis=1)] = 1.0
    np.testing.assert_allclose(policy_values(probs, models, mdp.terminal), V, atol=1e-12)


@pytest.mark.parametrize("linear", [False, True])
def test_policy_gradient_over_options_learns_a_near_optimal_policy(linear):
    mdp, options, models, V, env = problem()
    n = TWO_ROOMS.n_cells
    if linear:
        learner = OptionPolicyGradient(len(options), features=row_col_features, n_features=11, alpha=0.3,
                                       baseline=TD0(Linear(row_col_features, 11), alpha=0.05), seed=0)
    else:
        learner = OptionPolicyGradient(len(options), n_states=n, alpha=0.5,
                                       baseline=MonteCarlo(Tabular(n), alpha=0.1), seed=0)
    v_star = V[TWO_ROOMS.index[START]]
    before = start_value(learner, options, models, mdp)
    history = learner.learn(OptionsEnv(env, options, GAMMA), total_episodes=300).episode_stats
    after = start_value(learner, options, models, mdp)
    assert before < 0.1 * v_star
    assert after > 0.8 * v_star
    shortest = nx.shortest_path_length(TWO_ROOMS.graph, START, GOAL)
    assert np.mean([h["steps"] for h in history[-20:]]) < 1.5 * shortest


def test_same_seed_same_parameters_and_save_load_round_trip(tmp_path):
    mdp, options, models, V, env = problem()
    n = TWO_ROOMS.n_cells
    thetas = []
    for _ in range(2):
        learner = OptionPolicyGradient(len(options), n_states=n, alpha=0.5, baseline=MonteCarlo(Tabular(n)), seed=3)
        learner.learn(OptionsEnv(env, options, GAMMA), total_episodes=20)
        thetas.append(learner.policy.theta.copy())
    np.testing.assert_array_equal(thetas[0], thetas[1])
    path = learner.save(tmp_path / "pg")
    loaded = OptionPolicyGradient.load(path)
    np.testing.assert_array_equal(loaded.policy.theta, learner.policy.theta)
    np.testing.assert_array_equal(loaded.baseline.values(), learner.baseline.values())
    init = models.init.T
    for s in range(n):
        if init[s].any():
            assert loaded.predict(s, action_masks=init[s], deterministic=True) == \
                learner.predict(s, action_masks=init[s], deterministic=True)
            assert loaded.predict(s, action_masks=init[s], deterministic=True)[1] is None

    lin = OptionPolicyGradient(len(options), features=row_col_features, n_features=11, seed=1)
    lin.policy.theta[:] = np.random.default_rng(1).normal(size=lin.policy.theta.shape)
    path = lin.save(tmp_path / "pg_linear")
    with pytest.raises(CheckpointError, match="features"):
        OptionPolicyGradient.load(path)
    again = OptionPolicyGradient.load(path, features=row_col_features)
    np.testing.assert_allclose(again.policy.probs(5), lin.policy.probs(5))


def test_bad_input_raises_specific_errors():
    with pytest.raises(ValueError, match="either n_states"):
        SoftmaxOptionPolicy(3)
    with pytest.raises(ValueError, match="mask is all False"):
        SoftmaxOptionPolicy(3, n_states=2).probs(0, np.zeros(3, bool))
    with pytest.raises(ValueError, match="shape"):
        SoftmaxOptionPolicy(3, features=lambda s: np.zeros(2), n_features=4).probs(0)
    with pytest.raises(TypeError, match="baseline"):
        OptionPolicyGradient(3, n_states=2, baseline=object())
    with pytest.raises(ValueError, match="masks"):
        OptionPolicyGradient(3, n_states=2).update_episode([Transition.step(0, 0, 0.0, 1, GAMMA)], [])


def test_loaded_learner_continues_the_same_sampling(tmp_path):
    learner = OptionPolicyGradient(6, n_states=20, seed=4)
    learner.policy.theta[...] = np.random.default_rng(0).normal(size=learner.policy.theta.shape)
    learner.rng.random(5)
    loaded = OptionPolicyGradient.load(learner.save(tmp_path / "pg"))
    assert [learner.act(s) for s in range(20)] == [loaded.act(s) for s in range(20)]
