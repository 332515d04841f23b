"""The lecture particle: hand-computed steps, batch = single steps, check_env, bad input."""

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import worlds  # noqa: F401  (registers worlds/…)
from worlds.particle import BEST_RETURN, ParticleEnv, batch_rollout, batch_step


def hand_step(state, force):
    """Spec §7 written out: 5 substeps of v += a·dt, clip |v| ≤ 5, p += v·dt, force clipped to ±2."""
    x, y, vx, vy = state
    fx, fy = min(max(force[0], -2.0), 2.0), min(max(force[1], -2.0), 2.0)
    for _ in range(5):
        vx = min(max(vx + fx * 0.01, -5.0), 5.0)
        vy = min(max(vy + fy * 0.01, -5.0), 5.0)
        x += vx * 0.01
        y += vy * 0.01
    return [x, y, vx, vy], -((x - 2.0) ** 2 + (y - 2.0) ** 2) ** 0.5


def test_first_step_from_rest_by_hand():
    env = ParticleEnv()
    obs, _ = env.reset(seed=0)
    assert np.array_equal(obs, np.zeros(4))
    obs, r, term, trunc, _ = env.step(np.array([1.0, -3.0]))  # -3 is clipped to -2
    # v after k substeps: k·a·dt; p = dt²·a·(1+2+3+4+5) = 15·a·1e-4
    assert np.allclose(obs, [15e-4, -30e-4, 0.05, -0.10], atol=1e-15)
    assert r == pytest.approx(-np.hypot(2 - 15e-4, 2 + 30e-4))
    assert not term and not trunc


def test_speed_limit_and_force_clip_against_hand_steps():
    env = ParticleEnv()
    env.reset()
    env.state = np.array([0.3, -1.0, 4.99, -4.97])
    state = env.state.tolist()
    for force in ([100.0, -100.0], [2.0, -2.0], [-0.5, 7.0]):
        state, r = hand_step(state, force)
        obs, reward, *_ = env.step(np.array(force))
        assert np.allclose(obs, state, rtol=0, atol=1e-14)
        assert reward == pytest.approx(r, abs=1e-14)
    assert np.all(np.abs(obs[2:]) <= 5.0)


def test_batch_step_equals_single_steps_exactly():
    rng = np.random.default_rng(1)
    states = rng.uniform(-3, 3, (16, 4))
    forces = rng.uniform(-4, 4, (16, 2))
    nxt, rew = batch_step(states, forces)
    env = ParticleEnv()
    env.reset()
    for i in range(16):
        env.state = states[i].copy()
        o, r, *_ = env.step(forces[i])
        assert np.array_equal(o, nxt[i]) and r == rew[i]


def test_batch_rollout_equals_env_episode_and_best_known_return():
    theta = np.array([1.60336361, 1.87641182, 0.97997297, 1.26596004, 2.0, 2.0])

    def policy(s):  # the lecture's stable linear policy, written out
        t = np.array([theta[4], theta[5], 0.0, 0.0])
        v = np.exp(theta[:4]) * (t - s)
        return 10 * v[..., :2] + 10 * v[..., 2:]

    env = gym.make("worlds/Particle-v0")
    obs, _ = env.reset(seed=0)
    ret, steps, done = 0.0, 0, False
    while not done:
        obs, r, term, trunc, _ = env.step(policy(obs))
        ret += r
        steps += 1
        done = term or trunc
    assert steps == 200
    batch = batch_rollout(policy, n=3)
    assert np.allclose(batch, ret, rtol=0, atol=1e-12)
    assert ret == pytest.approx(BEST_RETURN, abs=1e-3)


def test_check_env_and_reset_modes():
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*symmetric and normalized.*")
        check_env(gym.make("worlds/Particle-v0", render_mode="rgb_array").unwrapped)
        check_env(gym.make("worlds/Particle-v0", reset_mode="uniform").unwrapped)
    env = ParticleEnv(reset_mode="uniform")
    a, _ = env.reset(seed=3)
    b, _ = env.reset(seed=3)
    assert np.array_equal(a, b) and np.all(np.abs(a) <= [2, 2, 0.5, 0]) and a[3] == 0.0


@pytest.mark.parametrize("action", [np.array([np.nan, 0.0]), np.array([np.inf, 0.0]), np.zeros(3)])
def test_bad_action_raises(action):
    env = ParticleEnv()
    env.reset()
    with pytest.raises(ValueError, match="particle action"):
        env.step(action)


def test_invalid_nan_mode_marks_diverging_rows():
    def policy(s):
        f = np.zeros((s.shape[0], 2))
        f[1] = np.nan
        return f

    out = batch_rollout(policy, n=2, n_steps=5, invalid="nan")
    assert np.isfinite(out[0]) and np.isnan(out[1])
    with pytest.raises(ValueError, match="finite"):
        batch_rollout(policy, n=2, n_steps=5)


def test_bad_arguments():
    with pytest.raises(ValueError, match="reset_mode"):
        ParticleEnv(reset_mode="corner")
    with pytest.raises(ValueError, match="max_steps"):
        ParticleEnv(max_steps=0)


def test_rgb_array_frame():
    env = gym.make("worlds/Particle-v0", render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (256, 256, 3) and frame.dtype == np.uint8 and (frame != 255).any()
