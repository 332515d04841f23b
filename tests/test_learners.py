"""Q-learning, SMDP Q-learning, SARSA and selection rules against exact solutions."""

import gymnasium as gym
import numpy as np
import pytest

import worlds  # noqa: F401  (registers the worlds)
from options.core.checkpoint import CheckpointError
from options.env import OptionsEnv
from options.room_options import hallway_options
from options.learners import SARSA, EpsilonGreedy, QLearning, Softmax, greedy
from options.models import option_models, primitive_options, smdp_value_iteration, value_iteration
from options.option import Option, TabularOption
from options.core.transition import Transition
from worlds.grid import GridWorld
from worlds.layout import Layout
from worlds.layouts import FOUR_ROOMS

from conftest import ArrivalEnv

ROOMS = Layout.from_string("""
#########
#S..#...#
#.......#
#...#..G#
#########
""")


def small_mdp_env():
    """A 4-state stochastic MDP with two actions and a terminal reward."""
    P = np.zeros((4, 2, 4))
    P[0, 0] = [0.2, 0.8, 0.0, 0.0]
    P[0, 1] = [0.0, 0.0, 0.5, 0.5]
    P[1, 0] = [0.0, 0.1, 0.0, 0.9]
    P[1, 1] = [0.5, 0.5, 0.0, 0.0]
    P[2, 0] = [0.0, 0.0, 0.3, 0.7]
    P[2, 1] = [0.9, 0.0, 0.1, 0.0]
    P[3, :, 3] = 1.0
    arrival = np.array([0.0, 0.1, -0.2, 1.0])
    terminal = np.array([False, False, False, True])
    return ArrivalEnv(P, arrival, terminal, 0)


@pytest.mark.slow
def test_q_learning_converges_to_exact_q_star():
    env = small_mdp_env()
    mdp = env.mdp()
    gamma = 0.9
    V, _ = value_iteration(mdp, gamma, tol=1e-14)
    Q_star = mdp.R + gamma * np.einsum("sat,t->sa", mdp.P, V * ~mdp.terminal)
    rng = np.random.default_rng(0)
    learner = QLearning(4, 2, alpha=0.1, seed=1)
    counts = np.zeros((4, 2))
    env.reset(seed=2)
    for _ in range(80_000):  # uniform exploring starts, 1/n step sizes per (s, a)
        s = int(rng.integers(3))
        a = int(rng.integers(2))
        env.s = s
        s2, r, term, trunc, _ = env.step(a)
        counts[s, a] += 1
        learner.alpha = 1.0 / counts[s, a] ** 0.8
        learner.update(Transition.step(s, a, r, s2, gamma, term, trunc))
    np.testing.assert_allclose(learner.q[:3], Q_star[:3], atol=0.02)


@pytest.mark.slow
def test_smdp_q_learning_with_options_converges_to_exact_option_values(make_grid_env):
    """SMDP-Q over hallway options + primitives → Q_O* computed from exact option models."""
    gamma = 0.9
    env = make_grid_env(ROOMS, ROOMS.named_cell("G"), ROOMS.named_cell("S"), slip=0.0)
    options = primitive_options(ROOMS.n_cells, 4) + hallway_options(ROOMS)
    models = option_models(env.mdp(), options, gamma)
    V, _ = smdp_value_iteration(models, env.mdp().terminal, tol=1e-14)
    Q_star = models.q_values(V)
    learner = QLearning(ROOMS.n_cells, len(options), alpha=0.5, epsilon=1.0, seed=3)
    learner.learn(OptionsEnv(env, options, gamma), total_episodes=400)
    visited = np.isfinite(Q_star) & (learner.q != 0)
    start = ROOMS.index[ROOMS.named_cell("S")]
    np.testing.assert_allclose(learner.q[start][np.isfinite(Q_star[start])], Q_star[start][np.isfinite(Q_star[start])],
                               atol=1e-3)
    assert visited.sum() > 0.5 * np.isfinite(Q_star).sum()
    np.testing.assert_allclose(learner.q[visited], Q_star[visited], atol=1e-2)


def test_smdp_update_uses_gamma_k_and_masked_max():
    learner = QLearning(3, 2, alpha=1.0)
    learner.q[2] = [5.0, 100.0]
    t = Transition.from_rewards(0, 1, [1.0, 0.0, 2.0], 2, 0.5)
    learner.update(t, next_mask=np.array([True, False]))
    assert learner.q[0, 1] == pytest.approx(1.0 + 0.25 * 2.0 + 0.125 * 5.0)
    t_end = Transition.from_rewards(1, 0, [0.0, 1.0], 2, 0.5, terminated=True)
    learner.update(t_end)
    assert learner.q[1, 0] == pytest.approx(0.5)  # no bootstrap after the terminal state


def test_sarsa_update_uses_the_next_chosen_option():
    learner = SARSA(3, 2, alpha=0.5)
    learner.q[2] = [4.0, 8.0]
    learner.update(Transition.step(0, 0, 1.0, 2, 0.9), next_action=0)
    assert learner.q[0, 0] == pytest.approx(0.5 * (1.0 + 0.9 * 4.0))
    learner.update(Transition.step(1, 1, 1.0, 2, 0.9, terminated=True), next_action=1)
    assert learner.q[1, 1] == pytest.approx(0.5)


def test_selection_respects_the_initiation_mask():
    rng = np.random.default_rng(0)
    q = np.array([10.0, 0.0, 5.0, 1.0])
    mask = np.array([False, True, False, True])
    eg = EpsilonGreedy(0.5)
    picks = {eg.select(q, mask, rng) for _ in range(200)}
    assert picks == {1, 3}
    sm = Softmax(1.0)
    assert {sm.select(q, mask, rng) for _ in range(200)} == {1, 3}
    p = sm.probs(q, mask)
    assert p[0] == p[2] == 0 and p[3] == pytest.approx(np.e / (1 + np.e))
    np.testing.assert_allclose(eg.probs(q, mask), [0, 0.25, 0, 0.75])
    assert greedy(q, mask) == 3
    with pytest.raises(ValueError, match="initiation mask is all False"):
        eg.select(q, np.zeros(4, bool), rng)


def test_greedy_ties_are_broken_by_the_generator():
    q = np.zeros(4)
    picks = {greedy(q, None, np.random.default_rng(s)) for s in range(50)}
    assert picks == {0, 1, 2, 3}
    assert greedy(q, None) == 0


def test_save_load_acts_identically(tmp_path):
    learner = QLearning(10, 3, alpha=0.3, epsilon=0.2, seed=5)
    learner.q = np.random.default_rng(0).normal(size=(10, 3))
    path = learner.save(tmp_path / "q")
    loaded = QLearning.load(path)
    assert [loaded.predict(s, deterministic=True) for s in range(10)] == \
        [learner.predict(s, deterministic=True) for s in range(10)]
    np.testing.assert_array_equal(loaded.q, learner.q)
    assert [loaded.act(s) for s in range(10)] == [learner.act(s) for s in range(10)]  # generator state saved too
    with pytest.raises(CheckpointError, match="not a SARSA"):
        SARSA.load(path)


def test_bad_arguments():
    with pytest.raises(ValueError, match="alpha"):
        QLearning(3, 2, alpha=0.0)
    with pytest.raises(ValueError, match="epsilon"):
        EpsilonGreedy(1.5)
    with pytest.raises(ValueError, match="temperature"):
        Softmax(0.0)
    with pytest.raises(ValueError, match="not an integer"):
        QLearning(3, 2).act(7)
    with pytest.raises(ValueError, match="built for 3 options, the env has 2"):
        QLearning(3, 3).learn(OptionsEnv(gym.make("worlds/GridFourRooms-v0"), [Option.primitive(0), Option.primitive(1)],
                                         0.9), total_episodes=1)
    with pytest.raises(TypeError, match="learns on an options.env.OptionsEnv"):
        QLearning(3, 3).learn(gym.make("worlds/GridFourRooms-v0"), total_episodes=1)
    with pytest.raises(ValueError, match="total_steps or total_episodes"):
        QLearning(3, 2).learn(OptionsEnv(gym.make("worlds/GridFourRooms-v0"), [Option.primitive(0), Option.primitive(1)],
                                         0.9))


def test_a_step_budget_that_runs_out_as_an_option_ends_cuts_the_episode_there():
    """An option that ends exactly on the last step of ``learn(total_steps=)`` ends the episode as truncated
    (before, the loop asked for one more option with a budget of 0 steps and raised)."""
    world = GridWorld(FOUR_ROOMS, slip=0.0)
    n = world.n_cells
    two_right = TabularOption("right x2", np.ones(n, bool), np.full(n, 3), np.zeros(n), time_limit=2)
    learner = QLearning(n, 1, seed=0).learn(OptionsEnv(world, [two_right], 0.9), total_steps=6)
    assert [(s["steps"], s["decisions"], s["truncated"]) for s in learner.episode_stats] == [(6, 3, True)]
