"""The cart-pole swing-up world against an adaptive solver, the cost by hand, the env checker,
seeding and bad arguments; then the room's GP model and policy search on it."""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from scipy.integrate import solve_ivp

import worlds  # noqa: F401  (registers the worlds)
from worlds.cartpole_swingup import (COST_WIDTH, GRAVITY, TOOLBOX_POLE_LENGTH, CartPoleSwingUpEnv, cost,
                                     tip_distance)


def toolbox_rhs(z, u, l, M=0.5, m=0.5, b=0.1, g=GRAVITY):
    """``dynamics_cp.m`` written out again on its own state order ``(x, ẋ, θ̇, θ)``."""
    x, dx, dth, th = z
    dz2 = (2 * m * l * dth ** 2 * math.sin(th) + 3 * m * g * math.sin(th) * math.cos(th)
           + 4 * u - 4 * b * dx) / (4 * (M + m) - 3 * m * math.cos(th) ** 2)
    dz3 = (-3 * m * l * dth ** 2 * math.sin(th) * math.cos(th) - 6 * (M + m) * g * math.sin(th)
           - 6 * (u - b * dx) * math.cos(th)) / (4 * l * (m + M) - 3 * m * l * math.cos(th) ** 2)
    return [dx, dz2, dz3, dth]


@pytest.mark.parametrize("length", [0.6, TOOLBOX_POLE_LENGTH])
def test_episode_of_random_forces_matches_an_adaptive_solver(length):
    env = CartPoleSwingUpEnv(pole_length=length)
    obs, _ = env.reset(seed=3)
    rng = np.random.default_rng(0)
    z = np.array([obs[0], obs[1], obs[3], obs[2]])
    worst = 0.0
    for _ in range(40):
        a = rng.uniform(-1, 1, 1).astype(np.float32)
        obs, *_ = env.step(a)
        u = 10.0 * float(a[0])
        z = solve_ivp(lambda t, y, u=u: toolbox_rhs(y, u, length), (0.0, 0.1), z, rtol=1e-10, atol=1e-10,
                      method="DOP853").y[:, -1]
        worst = max(worst, float(np.max(np.abs(obs - z[[0, 1, 3, 2]]))))
    assert worst < 1e-6


def test_cost_at_hand_computed_states():
    l, w = 0.6, COST_WIDTH
    upright = np.array([0.0, 0.0, math.pi, 0.0])
    assert cost(upright) == pytest.approx(0.0, abs=1e-15)
    hanging = np.zeros(4)                                     # tip at (0, −l): d = 2l = 1.2
    assert tip_distance(hanging) == pytest.approx(1.2)
    assert cost(hanging) == pytest.approx(1 - math.exp(-1.44 / (2 * w * w)))
    side = np.array([0.3, 5.0, math.pi / 2, -2.0])          # tip at (0.9, 0): d² = 0.81 + 0.36
    assert cost(side) == pytest.approx(1 - math.exp(-(0.81 + l * l) / 0.125))
    shifted = np.array([-0.25, 0.0, -math.pi, 0.0])          # upright, cart 0.25 m left: d = 0.25
    assert cost(shifted) == pytest.approx(1 - math.exp(-0.5))
    env = CartPoleSwingUpEnv(init_std=0.0)
    env.reset(seed=0)
    _, reward, _, _, info = env.step(np.zeros(1, dtype=np.float32))
    assert reward == pytest.approx(-(1 - math.exp(-1.44 / 0.125)))   # hanging at rest stays there
    assert info["distance"] == pytest.approx(1.2)


def test_env_checker_and_registration():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.filterwarnings("ignore", message=".*infinity")        # the track and the angle are unbounded
        check_env(gym.make("worlds/CartPoleSwingUp-v0").unwrapped)
        check_env(gym.make("worlds/CartPoleSwingUp-v0", pole_length=0.5, render_mode="rgb_array").unwrapped)
    env = gym.make("worlds/CartPoleSwingUp-v0", render_mode="rgb_array")
    env.reset(seed=0)
    assert env.render().shape == (256, 256, 3)


def test_episode_is_40_steps_and_actions_are_clipped():
    a, b = CartPoleSwingUpEnv(), CartPoleSwingUpEnv()
    a.reset(seed=1)
    b.reset(seed=1)
    steps = 0
    done = False
    while not done:
        oa, _, term, trunc, info = a.step(np.array([5.0]))
        ob, *_ = b.step(np.array([1.0], dtype=np.float32))
        assert info["force"] == 10.0 and not term
        np.testing.assert_array_equal(oa, ob)
        steps, done = steps + 1, trunc
    assert steps == 40


def test_seeding_reproduces_and_start_noise_has_std_01():
    env = CartPoleSwingUpEnv()
    runs = []
    for _ in range(2):
        obs, _ = env.reset(seed=7)
        traj = [obs]
        for k in range(10):
            traj.append(env.step(np.array([math.sin(k)], dtype=np.float32))[0])
        runs.append(np.array(traj))
    np.testing.assert_array_equal(runs[0], runs[1])
    starts = np.array([env.reset(seed=s)[0] for s in range(2000)])
    assert np.all(np.abs(starts.std(axis=0) - 0.1) < 0.01) and np.all(np.abs(starts.mean(axis=0)) < 0.01)


@pytest.mark.parametrize("kwargs, name", [({"pole_length": 0.0}, "pole_length"), ({"cart_mass": -1}, "cart_mass"),
                                          ({"pole_mass": float("nan")}, "pole_mass"),
                                          ({"friction": -0.1}, "friction"), ({"max_steps": 0}, "max_steps"),
                                          ({"substeps": 2.0}, "substeps"), ({"init_std": True}, "init_std"),
                                          ({"render_mode": "ascii"}, "render_mode")])
def test_bad_arguments_name_the_parameter(kwargs, name):
    with pytest.raises(ValueError, match=name):
        CartPoleSwingUpEnv(**kwargs)


@pytest.mark.parametrize("action", [np.array([np.nan]), np.zeros(2), "left", np.array([1j])])
def test_bad_actions_raise(action):
    env = CartPoleSwingUpEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(action)


def true_transitions(n: int, seed: int):
    """Transitions of the true world from states spread over a swing-up (θ uniform, speeds ±2, ±6)."""
    from worlds.cartpole_swingup import rk4_step
    rng = np.random.default_rng(seed)
    S = np.stack([rng.uniform(-1, 1, n), rng.uniform(-2, 2, n), rng.uniform(-np.pi, np.pi, n),
                  rng.uniform(-6, 6, n)], axis=1)
    A = rng.uniform(-1, 1, (n, 1))
    return S, A, rk4_step(S, 10.0 * A[:, 0])


def test_gp_predicts_held_out_transitions_far_better_than_the_linear_model():
    from skills.dynamics import LinearGaussianModel
    from skillworks.tasks.cartpole.model import features, fit_dynamics
    S, A, S2 = true_transitions(250, 0)
    St, At, S2t = true_transitions(200, 1)
    gp = fit_dynamics(S, A, S2)
    gp_err = np.sqrt(np.mean((St + gp.posterior(np.concatenate([features(St), At], 1))[0] - S2t) ** 2, axis=0))
    lin = LinearGaussianModel().fit(S, A, S2)
    lin_err = np.sqrt(np.mean((lin.predict(St, At)[0] - S2t) ** 2, axis=0))
    # the GP's root-mean-square error is below a tenth of the linear model's on every coordinate
    assert np.all(gp_err < 0.1 * lin_err), (gp_err, lin_err)


def test_planning_decreases_the_predicted_cost_on_a_fixed_model():
    import torch
    from skillworks.tasks.cartpole.model import common_noise, expected_cost, fit_dynamics
    from skillworks.tasks.cartpole.trials import FeedbackPlan, model_dynamics, plan, swingup_cost
    S, A, S2 = true_transitions(250, 0)
    gp = fit_dynamics(S, A, S2)
    U0 = np.zeros((40, 1))
    X0 = np.zeros((41, 4))
    for t in range(40):
        X0[t + 1] = model_dynamics(gp)(X0[t:t + 1], U0[t:t + 1])[0]
    planned = plan(gp, U0 + 0.01, iterations=30)
    cost = swingup_cost()
    assert cost.total(planned.X, planned.U) < 0.8 * cost.total(X0, U0)
    starts, noise = common_noise(10, 40, 0.1, 0)
    with torch.no_grad():
        idle = float(expected_cost(gp, FeedbackPlan(X0, U0, np.zeros((40, 1, 4))), starts, noise))
        tuned = float(expected_cost(gp, planned, starts, noise))
    assert tuned < idle - 2.0                                 # of at most 40 (the cost of 40 steps)


def test_held_out_rule_and_bad_settings():
    from skillworks.tasks.cartpole.trials import SwingUpConfig, solved, swingup_trials
    d = np.full((2, 41), 0.1)
    d[1, 30] = 0.2                                            # 3.0 s is part of the last second
    d[0, 29] = 5.0                                            # 2.9 s is not
    assert solved(d).tolist() == [True, False]
    with pytest.raises(ValueError, match="max_trials"):
        SwingUpConfig(max_trials=0)
    with pytest.raises(ValueError, match="success"):
        SwingUpConfig(success=1.5)
    with pytest.raises(ValueError, match="seed"):
        swingup_trials(-1)
