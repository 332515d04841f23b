"""Intra-option Q-learning and option-model learning against the exact option models."""

import numpy as np
import pytest

from options.core.checkpoint import CheckpointError
from options.env import OptionsEnv
from options.execution import run_option
from options.room_options import hallway_options
from options.intra import IntraOptionModelLearner, IntraOptionQLearning, SMDPModelLearner, StepSize
from options.models import TabularMDP, option_models, primitive_options, smdp_value_iteration
from options.option import Option, TabularOption
from options.core.transition import Transition
from worlds.grid import GridWorld
from worlds.layout import Layout
from worlds.layouts import FOUR_ROOMS, G1, G2, START

from conftest import grid_arrays

GAMMA = 0.9
TWO_ROOMS = Layout.from_string("""
#########
#   #   #
#       #
#   #   #
#########""")


def truth(layout, goal, slip, options):
    """Exact MDP from the tests' own move rule, the env (checked to match it) and Q_O*."""
    P, arrival, terminal = grid_arrays(layout, goal, slip)
    R = np.einsum("sat,t->sa", P, arrival)
    R[terminal] = 0.0
    mdp = TabularMDP(P, R, terminal)
    env = GridWorld(layout, start=None, goal=goal, slip=slip)
    np.testing.assert_allclose(env.P, P, atol=1e-15)
    models = option_models(mdp, options, GAMMA)
    V, _ = smdp_value_iteration(models, terminal, tol=1e-14)
    return mdp, env, models, models.q_values(V)


def live_entries(mdp, Q):
    return np.isfinite(Q) & ~mdp.terminal[:, None]


@pytest.mark.parametrize("goal,with_primitives", [(G1, False), (G2, True)])
def test_intra_option_q_from_random_actions_converges_exactly_with_deterministic_moves(goal, with_primitives):
    options = hallway_options(FOUR_ROOMS)
    if with_primitives:
        options += primitive_options(FOUR_ROOMS.n_cells, 4)
    mdp, env, _, Q = truth(FOUR_ROOMS, goal, 0.0, options)
    learner = IntraOptionQLearning(options, 4, alpha=0.5, seed=0)
    learner.learn_from_behaviour(env, 30_000, gamma=GAMMA, seed=0)
    ok = live_entries(mdp, Q)
    np.testing.assert_allclose(learner.q[ok], Q[ok], atol=1e-10)
    np.testing.assert_array_equal(np.isfinite(learner.values()), np.isfinite(Q))


@pytest.mark.slow
def test_intra_option_q_converges_with_slippery_moves():
    options = hallway_options(FOUR_ROOMS)
    mdp, env, _, Q = truth(FOUR_ROOMS, G1, 1 / 3, options)
    learner = IntraOptionQLearning(options, 4, alpha=1.0, power=0.8, seed=0)
    learner.learn_from_behaviour(env, 300_000, gamma=GAMMA, seed=0)
    ok = live_entries(mdp, Q)
    err = learner.q[ok] - Q[ok]
    assert np.sqrt(np.mean(err ** 2)) < 0.015
    assert np.abs(err).max() < 0.08


def soft_options(layout, eps):
    """Hallway options made stochastic: the path action w.p. 1 − eps, each action eps/4 on top."""
    out = []
    for o in hallway_options(layout):
        pi = o.action_probs(4)
        defined = pi.sum(axis=1) > 0
        pi = np.where(defined[:, None], (1 - eps) * pi + eps / 4, 0.0)
        out.append(TabularOption(o.name, o.init, pi, o.beta))
    return out


def test_stochastic_options_weighted_by_policy_probability_converge():
    options = soft_options(TWO_ROOMS, 0.4)
    mdp, env, _, Q = truth(TWO_ROOMS, (3, 7), 0.0, options + primitive_options(TWO_ROOMS.n_cells, 4))
    learner = IntraOptionQLearning(options + primitive_options(TWO_ROOMS.n_cells, 4), 4, alpha=1.0, power=0.7,
                                   seed=1)
    learner.learn_from_behaviour(env, 40_000, gamma=GAMMA, seed=1)
    ok = live_entries(mdp, Q)
    assert np.abs(learner.q[ok] - Q[ok]).max() < 0.03


def test_stochastic_options_with_importance_weights_from_a_biased_behaviour():
    options = soft_options(TWO_ROOMS, 0.4) + primitive_options(TWO_ROOMS.n_cells, 4)
    mdp, env, _, Q = truth(TWO_ROOMS, (3, 7), 0.0, options)
    mu = np.array([0.1, 0.2, 0.3, 0.4])

    cdf = np.cumsum(mu)

    def behaviour(obs, rng):
        return int(np.searchsorted(cdf, rng.random(), side="right"))
    behaviour.probability = lambda obs, a: mu[a]
    learner = IntraOptionQLearning(options, 4, alpha=0.5, power=0.7, seed=2)
    learner.learn_from_behaviour(env, 60_000, behaviour=behaviour, gamma=GAMMA, seed=2)
    ok = live_entries(mdp, Q)
    assert np.abs(learner.q[ok] - Q[ok]).max() < 0.03


def test_only_consistent_options_are_updated():
    options = hallway_options(FOUR_ROOMS)
    learner = IntraOptionQLearning(options, 4, alpha=1.0, initial=0.0)
    s = FOUR_ROOMS.index[START]
    a = int(options[0].actions[s])
    consistent = [i for i, o in enumerate(options) if o.actions[s] == a]
    assert 0 < len(consistent) < len(options)
    learner.update(Transition.step(s, a, 1.0, s + 1, GAMMA, terminated=True))
    touched = np.flatnonzero(learner.q[s] != 0.0).tolist()
    assert touched == consistent
    assert np.all(learner.q[s, consistent] == 1.0)


def test_intra_option_target_uses_termination_weighted_continuation():
    """U(s', o) = (1 − β_o(s')) Q(s', o) + β_o(s') max_o' Q(s', o') on a 3-state chain."""
    init = np.array([True, True, False])
    a = TabularOption("half", init, np.array([0, 0, -1]), np.array([0.0, 0.25, 1.0]))
    b = TabularOption("other", init, np.array([1, 1, -1]), np.array([1.0, 1.0, 1.0]))
    learner = IntraOptionQLearning([a, b], 2, alpha=1.0)
    learner.q[1] = [2.0, 5.0]
    learner.update(Transition.step(0, 0, 0.5, 1, GAMMA))
    assert learner.q[0, 0] == pytest.approx(0.5 + GAMMA * (0.75 * 2.0 + 0.25 * 5.0))
    assert learner.q[0, 1] == 0.0


def test_intra_option_model_learning_converges_to_exact_models():
    options = hallway_options(FOUR_ROOMS)
    mdp, env, models, _ = truth(FOUR_ROOMS, G2, 0.0, options)
    learner = IntraOptionModelLearner(options, 4, alpha=0.5, seed=0)
    learner.learn_from_behaviour(env, 30_000, gamma=GAMMA, seed=0)
    learned = learner.models()
    for o in range(len(options)):
        rows = options[o].init & ~mdp.terminal
        np.testing.assert_allclose(learned.R[o, rows], models.R[o, rows], atol=1e-10)
        np.testing.assert_allclose(learned.M[o, rows], models.M[o, rows], atol=1e-10)
    V, Q = learner.plan(mdp.terminal, tol=1e-14)
    V_exact, _ = smdp_value_iteration(models, mdp.terminal, tol=1e-14)
    np.testing.assert_allclose(V, V_exact, atol=1e-10)


@pytest.mark.slow
def test_intra_option_model_learning_converges_with_slippery_moves():
    options = hallway_options(FOUR_ROOMS)
    mdp, env, models, _ = truth(FOUR_ROOMS, G1, 1 / 3, options)
    learner = IntraOptionModelLearner(options, 4, alpha=1.0, power=0.8, seed=0)
    rows = models.init & ~mdp.terminal[None, :]
    errors = []

    def record(step, learner):
        errors.append(np.sqrt(np.mean((learner.M - models.M)[rows] ** 2)))
    learner.learn_from_behaviour(env, 200_000, gamma=GAMMA, seed=0, callback=record, callback_every=20_000)
    assert errors[-1] < 0.5 * errors[0]
    assert np.sqrt(np.mean((learner.R - models.R)[rows] ** 2)) < 0.025
    assert np.abs(learner.M - models.M)[rows].max() < 0.12
    V, _ = learner.plan(mdp.terminal, tol=1e-12)
    V_exact, _ = smdp_value_iteration(models, mdp.terminal, tol=1e-12)
    assert np.abs(V - V_exact).max() < 0.12


def execute_everywhere(env, options, learner, reps, rng):
    for o, opt in enumerate(options):
        for s in np.flatnonzero(opt.init & ~env.terminal):
            for _ in range(reps):
                obs, _ = env.reset(options={"start": int(s)})
                learner.update(run_option(env, obs, opt, GAMMA, rng, action=o).transition)


def test_smdp_models_from_executed_options_are_exact_with_deterministic_moves_and_plan_exactly():
    options = hallway_options(FOUR_ROOMS) + primitive_options(FOUR_ROOMS.n_cells, 4)
    mdp, env, models, _ = truth(FOUR_ROOMS, G2, 0.0, options)
    learner = SMDPModelLearner.for_options(options)
    env.reset(seed=0)
    execute_everywhere(env, options, learner, 1, np.random.default_rng(0))
    live = ~mdp.terminal
    np.testing.assert_allclose(learner.R[:, live], models.R[:, live], atol=1e-12)
    np.testing.assert_allclose(learner.M[:, live], models.M[:, live], atol=1e-12)
    V, Q = learner.plan(mdp.terminal, tol=1e-14)
    V_exact, _ = smdp_value_iteration(models, mdp.terminal, tol=1e-14)
    np.testing.assert_allclose(V, V_exact, atol=1e-10)
    assert learner.models().names == models.names


def test_smdp_models_are_sample_averages_within_a_statistical_bound_with_slips():
    options = hallway_options(FOUR_ROOMS)
    mdp, env, models, _ = truth(FOUR_ROOMS, G1, 1 / 3, options)
    learner = SMDPModelLearner.for_options(options)
    s = FOUR_ROOMS.index[START]
    env.reset(seed=3)
    rng = np.random.default_rng(3)
    n = 1500
    samples = []
    for _ in range(n):
        obs, _ = env.reset(options={"start": s})
        t = run_option(env, obs, options[0], GAMMA, rng, action=0).transition
        learner.update(t)
        samples.append(np.eye(mdp.n_states)[int(t.next_obs)] * t.discount)
    samples = np.array(samples)
    np.testing.assert_allclose(learner.M[0, s], samples.mean(axis=0), atol=1e-12)
    se = samples.std(axis=0, ddof=1) / np.sqrt(n)
    bound = 4.5 * se + 1e-12
    assert np.all(np.abs(learner.M[0, s] - models.M[0, s]) <= bound)
    assert learner.counts[0, s] == n


def test_same_seed_same_table_and_save_load_round_trip(tmp_path):
    options = hallway_options(FOUR_ROOMS)
    env = GridWorld(FOUR_ROOMS, start=None, goal=G1, slip=1 / 3)
    runs = []
    for _ in range(2):
        learner = IntraOptionQLearning(options, 4, alpha=0.2, epsilon=0.05, seed=7)
        learner.learn_from_behaviour(env, 3000, gamma=GAMMA, seed=7)
        runs.append(learner)
    np.testing.assert_array_equal(runs[0].q, runs[1].q)
    path = runs[0].save(tmp_path / "intra")
    loaded = IntraOptionQLearning.load(path, options=options)
    np.testing.assert_array_equal(loaded.q, runs[0].q)
    assert loaded.config == runs[0].config
    for s in range(FOUR_ROOMS.n_cells):
        if options[0].init[s] or options[1].init[s] or any(o.init[s] for o in options):
            assert loaded.predict(s, deterministic=True) == runs[0].predict(s, deterministic=True)
    assert [loaded.act(s) for s in range(20)] == [runs[0].act(s) for s in range(20)]  # generator state kept
    with pytest.raises(CheckpointError, match="saved for options"):
        IntraOptionQLearning.load(path, options=options[::-1])


def test_any_option_that_can_be_queried_for_its_action_probabilities_learns_like_its_table():
    """Hallway options rebuilt from callables (with ``probabilities=``) give the tabular learner's numbers."""
    tables = hallway_options(FOUR_ROOMS)
    generic = [Option(o.name, policy=o.policy, initiation=o.initiation, termination=o.termination,
                      probabilities=lambda s, o=o: o.action_probabilities(s, 4)) for o in tables]
    env = GridWorld(start=None, slip=0.0)
    a = IntraOptionQLearning(tables, 4, alpha=0.5, seed=0).learn_from_behaviour(env, 5_000, gamma=GAMMA, seed=0)
    b = IntraOptionQLearning(generic, 4, alpha=0.5, seed=0, n_states=FOUR_ROOMS.n_cells)
    b.learn_from_behaviour(GridWorld(start=None, slip=0.0), 5_000, gamma=GAMMA, seed=0)
    np.testing.assert_array_equal(a.q, b.q)
    assert a.q.any()


def test_learn_executes_options_and_learns_about_every_consistent_one():
    """The protocol's ``learn`` runs options on an OptionsEnv and updates every option consistent with each step."""
    options = hallway_options(FOUR_ROOMS) + primitive_options(FOUR_ROOMS.n_cells, 4)
    env = OptionsEnv(GridWorld(start=None, slip=0.0), options, GAMMA)
    learner = IntraOptionQLearning(options, 4, alpha=0.5, epsilon=0.3, seed=1).learn(env, total_steps=20_000)
    assert learner.num_timesteps == 20_000 and sum(s["steps"] for s in learner.episode_stats) == 20_000
    assert learner.counts.sum() > 1.5 * 20_000   # a step updates every consistent option, not only the running one
    mdp = TabularMDP.from_env(GridWorld(start=None, slip=0.0))
    models = option_models(mdp, options, GAMMA)
    V, _ = smdp_value_iteration(models, mdp.terminal, tol=1e-14)
    Q = models.q_values(V)
    with pytest.raises(ValueError, match="are not the learner's"):
        learner.learn(OptionsEnv(GridWorld(start=None), options[::-1], GAMMA), total_episodes=1)
    learnt = learner.counts >= 100               # deterministic moves, α = 1/2: well-visited entries are exact
    assert learnt.sum() >= 50
    np.testing.assert_allclose(learner.q[learnt], Q[learnt], atol=1e-9)


def test_bad_input_raises_specific_errors():
    options = hallway_options(FOUR_ROOMS)
    learner = IntraOptionQLearning(options, 4)
    with pytest.raises(ValueError, match="primitive steps"):
        learner.update(Transition.from_rewards(0, 0, [0.0, 0.0], 1, GAMMA))
    with pytest.raises(ValueError, match="action 7"):
        learner.update(Transition.step(0, 7, 0.0, 1, GAMMA))
    with pytest.raises(ValueError, match="n_states is needed"):
        IntraOptionQLearning([Option("callable", policy=lambda s: 0)], 4)
    with pytest.raises(NotImplementedError, match="option 'callable' cannot be queried"):
        IntraOptionQLearning([Option("callable", policy=lambda s: 0)], 4, n_states=3)
    with pytest.raises(ValueError, match="alpha"):
        StepSize(alpha=0.0)
    with pytest.raises(ValueError, match="option index"):
        SMDPModelLearner(4, 2).update(Transition.step(0, 5, 0.0, 1, GAMMA))


def test_intra_option_value_error_figure_falls_with_more_steps():
    from skillworks.experiments.option_learning import intra_option_value_error
    short = intra_option_value_error(steps=2_000, seed=0)
    longer = intra_option_value_error(steps=20_000, seed=0)
    assert 0.0 < longer < short
    assert intra_option_value_error(steps=20_000, seed=0, metric="max") >= longer
    with pytest.raises(ValueError, match="metric"):
        intra_option_value_error(steps=10, metric="mean")


def test_same_numbers_in_a_new_process_with_any_pythonhashseed():
    import os
    import subprocess
    import sys
    from pathlib import Path
    code = ("from options.intra import IntraOptionQLearning; from options.room_options import hallway_options;"
            "from options.gradient import OptionPolicyGradient; from options.core.values import MonteCarlo, Tabular;"
            "from worlds.grid import GridWorld; from worlds.layouts import FOUR_ROOMS;"
            "o = hallway_options(FOUR_ROOMS); env = GridWorld(start=None);"
            "l = IntraOptionQLearning(o, 4, alpha=0.3, seed=4).learn_from_behaviour(env, 5000, 0.9, seed=4);"
            "pg = OptionPolicyGradient(8, n_states=104, baseline=MonteCarlo(Tabular(104)), seed=4);"
            "from options.env import OptionsEnv;"
            "pg.learn(OptionsEnv(GridWorld(slip=1/3, max_episode_steps=300), o, 0.9), total_episodes=3);"
            "print(repr(float(l.q.sum())), repr(float((pg.policy.theta ** 2).sum())))")
    outs = set()
    for hashseed in ("1", "999"):
        env = dict(os.environ, PYTHONHASHSEED=hashseed, OPENBLAS_NUM_THREADS="1")
        run = subprocess.run([sys.executable, "-c", code], cwd=Path(__file__).resolve().parents[1], env=env,
                             capture_output=True, text=True, check=True, timeout=120)
        outs.add(run.stdout)
    assert len(outs) == 1
