"""The model-based pendulum swing-up loop (benchmarks.experiments.microdata_pendulum).

Truth: the world's own step (``PendulumEnv(continuous=True)``), hand-made angle sequences for
the stopping rule, and exact reproduction from a seed.
"""

from __future__ import annotations

import numpy as np
import pytest

from options.option import Option
from skills.lqr import MPCConfig
from benchmarks.experiments import microdata_pendulum as M
from worlds.pendulum import PendulumEnv


def test_features_round_trip_and_upright_error():
    obs = np.array([[0.0, 1.0], [np.pi, -2.0], [6.0, 0.5], [0.3, 0.0]])
    z = M.features(obs)
    assert np.allclose(M.angle(z), obs[:, 0])
    assert np.allclose(z[:, 2], obs[:, 1]) and np.allclose(z[:, 0] ** 2 + z[:, 1] ** 2, 1.0)
    assert np.allclose(M.upright_error([np.pi, np.pi + 0.05, np.pi - 0.05, 0.0, 2 * np.pi - 1e-9, -np.pi]),
                       [0.0, 0.05, 0.05, np.pi, np.pi, 0.0])
    with pytest.raises(ValueError, match="obs"):
        M.features(np.zeros(3))


def test_pendulum_step_is_the_worlds_step():
    rng = np.random.default_rng(0)
    env = PendulumEnv(continuous=True, reset_mode="uniform")
    for k in range(20):
        obs, _ = env.reset(seed=k)
        u = rng.uniform(-5, 5, 1)
        nxt, *_ = env.step(u)
        assert np.allclose(M.pendulum_step(M.features(obs)[None], u[None])[0], M.features(nxt), atol=1e-12)


def test_cost_minimum_is_near_upright():
    cost = M.swingup_cost()
    theta = np.linspace(0, 2 * np.pi, 200001)
    z = M.features(np.stack([theta, np.zeros_like(theta)], 1))
    stage = np.einsum("ti,ij,tj->t", z - cost.x_ref, cost.Q, z - cost.x_ref)
    best = theta[np.argmin(stage)]
    assert np.isclose(best, np.pi - np.arctan(M.SYMMETRY_OFFSET), atol=1e-4)
    assert M.upright_error(best) < 0.1


def test_stopping_rule_on_hand_made_trajectories():
    up = np.full(100, np.pi)
    assert M.held_upright(up)
    swinging = np.concatenate([np.linspace(0, 3, 80), np.full(20, np.pi + 0.099)])
    assert M.held_upright(swinging)                              # everything before the last 20 steps is free
    late = up.copy()
    late[85] = np.pi + 0.1                                       # one step of the last 20 at exactly 0.1 rad
    assert not M.held_upright(late)
    wrap = np.where(np.arange(100) % 2 == 0, np.pi - 0.05, np.pi + 0.05)
    assert M.held_upright(wrap)
    early = up.copy()
    early[79] = 0.0
    assert M.held_upright(early) and not M.held_upright(np.roll(early, 1))
    assert not M.held_upright(np.full(19, np.pi))                # shorter than the hold
    assert M.held_upright(np.full(10, np.pi), hold=10)
    assert M.episodes_until_held([np.zeros(100), swinging, late, up]) == 2
    assert M.episodes_until_held([np.zeros(100), late]) is None


@pytest.mark.parametrize("kwargs, match", [({"hold": 0}, "hold"), ({"tolerance": -0.1}, "tolerance"),
                                           ({"tolerance": float("nan")}, "tolerance")])
def test_stopping_rule_bad_input(kwargs, match):
    with pytest.raises(ValueError, match=match):
        M.held_upright(np.full(30, np.pi), **kwargs)


def test_stopping_rule_rejects_bad_angles():
    with pytest.raises(ValueError, match="thetas"):
        M.held_upright(np.zeros((2, 20)))
    with pytest.raises(ValueError, match="thetas"):
        M.held_upright([np.pi] * 19 + [np.nan])


SMALL = M.MicrodataConfig(max_episodes=2, max_points=60, gp_iterations=10,
                          mpc=MPCConfig(horizon=10, replan_every=10, iterations=2))


def test_loop_runs_reproducibly_from_a_seed():
    a = M.pendulum_swingup(3, SMALL)
    b = M.pendulum_swingup(3, SMALL)
    assert a == b
    assert a["episodes"] == len(a["returns"]) == len(a["final_errors"]) <= 2
    assert a["held"] == (a["final_errors"][-1] < 0.1)
    first = M.pendulum_swingup(4, M.MicrodataConfig(max_episodes=1))
    assert first["returns"][0] != a["returns"][0] and not first["held"]


def test_loop_bad_input():
    with pytest.raises(ValueError, match="seed"):
        M.pendulum_swingup(-1)
    with pytest.raises(ValueError, match="seed"):
        M.pendulum_swingup(1.5)
    for kwargs, match in (({"max_episodes": 0}, "max_episodes"), ({"max_points": 2.0}, "max_points"),
                          ({"tolerance": 0.0}, "tolerance"), ({"min_noise": -1.0}, "min_noise")):
        with pytest.raises(ValueError, match=match):
            M.MicrodataConfig(**kwargs)
    with pytest.raises(TypeError, match="mpc"):
        M.MicrodataConfig(mpc={"horizon": 3})
    with pytest.raises(TypeError, match="inner"):
        M.PendulumFeatureSkill(3)


def test_true_model_mpc_swings_up_from_rest_as_an_option():
    skill = M.mpc_skill(M.pendulum_step)
    option = Option.from_skill(skill)
    env = PendulumEnv(continuous=True)
    obs, _ = env.reset(seed=0)
    skill.reset(obs)
    thetas = []
    for _ in range(100):
        obs, *_ = env.step(option.policy(obs))
        thetas.append(obs[0])
    assert M.held_upright(thetas)
