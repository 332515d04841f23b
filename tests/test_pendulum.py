"""The lecture pendulum: dynamics by hand, cost, check_env, bad input, determinism."""

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import worlds  # noqa: F401
from worlds.pendulum import PendulumEnv, cost


def test_first_steps_by_hand():
    env = PendulumEnv()
    obs, _ = env.reset(seed=0)
    assert np.array_equal(obs, [0.0, 0.0])
    obs, r, term, trunc, info = env.step(2)   # u = +5
    assert r == pytest.approx(-(math.pi ** 2 + 0.00001 * 25))  # cost of the state before the step
    th, om, h = 0.0, 0.0, 0.01
    for _ in range(5):
        om += h * (-9.81 * math.sin(th) + 5.0)
        th += h * om
    assert obs == pytest.approx([th, om], abs=1e-15) and info["torque"] == 5.0
    assert not term and not trunc


def test_cost_minimum_upright_and_wrapping():
    assert cost(math.pi, 0.0, 0.0) == 0.0
    env = PendulumEnv()
    env.reset()
    env.theta, env.omega = 2 * math.pi - 0.001, -1.0
    obs, *_ = env.step(1)
    assert 0.0 <= obs[0] < 2 * math.pi


def test_truncates_after_100_steps_and_is_deterministic():
    env = gym.make("worlds/Pendulum-v0")
    runs = []
    for _ in range(2):
        env.reset(seed=5)
        rng = np.random.default_rng(0)
        traj, n, done = [], 0, False
        while not done:
            o, r, term, trunc, _ = env.step(int(rng.integers(3)))
            traj.append((*o, r))
            n += 1
            done = term or trunc
        runs.append(np.array(traj))
        assert n == 100
    assert np.array_equal(runs[0], runs[1])


def test_check_env():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(gym.make("worlds/Pendulum-v0", render_mode="rgb_array").unwrapped)
        check_env(gym.make("worlds/Pendulum-v0", reset_mode="uniform").unwrapped)


@pytest.mark.parametrize("action", [np.nan, 3, -1, 1.5, np.array([0, 1])])
def test_bad_action_raises(action):
    env = PendulumEnv()
    env.reset()
    with pytest.raises(ValueError, match="control index"):
        env.step(action)


def test_speed_stays_within_the_observation_space():
    env = PendulumEnv(max_steps=400)
    obs, _ = env.reset()
    for _ in range(400):
        obs, *_ = env.step(2)
        assert env.observation_space.contains(obs)


def test_rgb_array_frame():
    env = gym.make("worlds/Pendulum-v0", render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (256, 256, 3) and frame.dtype == np.uint8 and (frame != 255).any()


def test_continuous_torques_match_the_discrete_actions_exactly():
    """Torques −5, 0, 5 as Box actions give bit-identical trajectories to the discrete actions 0, 1, 2."""
    discrete, continuous = PendulumEnv(reset_mode="uniform"), PendulumEnv(reset_mode="uniform", continuous=True)
    assert continuous.action_space == gym.spaces.Box(-5.0, 5.0, (1,), np.float32)
    assert discrete.reset(seed=3)[0].tolist() == continuous.reset(seed=3)[0].tolist()
    rng = np.random.default_rng(1)
    for _ in range(100):
        i = int(rng.integers(3))
        torque = np.array([(-5.0, 0.0, 5.0)[i]], dtype=np.float32)
        assert continuous.action_space.contains(torque)
        a, b = discrete.step(i), continuous.step(torque)
        assert a[0].tolist() == b[0].tolist() and a[1:] == b[1:]


def test_continuous_torque_in_between_by_hand():
    env = PendulumEnv(continuous=True)
    env.reset()
    obs, r, *_, info = env.step(np.float64(-2.5))               # a scalar is accepted too
    assert r == pytest.approx(-(math.pi ** 2 + 0.00001 * 6.25)) and info["torque"] == -2.5
    th, om = 0.0, 0.0
    for _ in range(5):
        om += 0.01 * (-9.81 * math.sin(th) - 2.5)
        th += 0.01 * om
    assert obs == pytest.approx([th % (2 * math.pi), om], abs=1e-15)


@pytest.mark.parametrize("action", [np.array([5.0001]), -5.5, np.nan, np.inf, np.array([1.0, 2.0]),
                                    np.array([True]), "1", 1j, None])
def test_bad_continuous_torque_raises(action):
    env = PendulumEnv(continuous=True)
    env.reset()
    with pytest.raises(ValueError, match=r"torque must be one real number in \[-5.0, 5.0\]"):
        env.step(action)


@pytest.mark.parametrize("value", [1, "yes", None, 1.0])
def test_continuous_must_be_a_bool(value):
    with pytest.raises(ValueError, match=r"PendulumEnv: continuous = .*: must be a bool \(got "):
        PendulumEnv(continuous=value)


def test_check_env_continuous():
    """Only gymnasium's advice to normalise a Box action space to [−1, 1] is tolerated (the torque is in N·m)."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.filterwarnings("ignore", message=".*symmetric and normalized space")
        check_env(gym.make("worlds/Pendulum-v0", continuous=True).unwrapped)
