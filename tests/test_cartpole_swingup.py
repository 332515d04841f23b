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
