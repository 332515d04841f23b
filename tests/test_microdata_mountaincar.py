"""Model-based continuous mountain car (benchmarks.experiments.microdata_mountaincar).

Truth: Gymnasium's own ``MountainCarContinuous-v0`` step, its documented constants
(``v' = v + 0.0015·u − 0.0025·cos 3x``), hand-made return sequences for the stopping rule,
and exact reproduction of a seeded run in a new process.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from skills.dynamics import TransitionBuffer
from benchmarks.experiments import microdata_mountaincar as M

ROOT = Path(__file__).resolve().parents[1]
TRUE_THETA = np.array([1.0, 0.0015, -0.0025, 0.0])


def random_episode(seed: int) -> TransitionBuffer:
    rng = np.random.default_rng(seed)
    buffer = TransitionBuffer(2, 1)
    M.run_episode(lambda obs: rng.uniform(-1.0, 1.0, 1), gym.make(M.ENV_ID), seed, buffer)
    return buffer


def test_true_step_is_the_environments_step_including_the_limits():
    env = gym.make(M.ENV_ID).unwrapped
    rng = np.random.default_rng(0)
    S = np.stack([rng.uniform(-1.2, 0.6, 400), rng.uniform(-0.07, 0.07, 400)], axis=1)
    S[:20] = [-1.19, -0.06]                           # into the left wall: v' = 0
    S[20:40, 1] = 0.069                               # into the speed limit
    U = rng.uniform(-1.5, 1.5, (400, 1))              # beyond ±1: the force is clipped
    env.reset(seed=0)
    want = []
    for s, u in zip(S, U):
        env.state = s.astype(np.float32)
        want.append(env.step(u.astype(np.float32))[0])
    got = M.true_step(S, U)
    assert np.allclose(got, want, atol=1e-6)
    assert np.all(got[:20] == [-1.2, 0.0])


def test_one_random_episode_recovers_the_true_dynamics():
    buffer = random_episode(1)
    assert len(buffer) == 999
    model = M.FeatureLinearModel().fit(*buffer.arrays())
    assert np.allclose(model.theta, TRUE_THETA, rtol=0, atol=1e-6)
    assert model.residual_var < 1e-14
    held_out = random_episode(2)
    S, A, S2 = held_out.arrays()
    mean, var = model.predict(S, A)
    assert np.max(np.abs(mean - S2)) < 1e-6
    assert var.shape == S.shape and np.all(var[:, 0] == 0)
    rng = np.random.default_rng(3)
    X = np.stack([rng.uniform(-1.2, 0.6, 300), rng.uniform(-0.07, 0.07, 300)], axis=1)
    U = rng.uniform(-1, 1, (300, 1))
    assert np.max(np.abs(model(X, U) - M.true_step(X, U))) < 1e-6     # on the hill tops too


def test_the_model_rejects_data_that_cannot_identify_it_and_bad_queries():
    S = np.stack([np.linspace(-0.6, -0.4, 50), np.linspace(-0.01, 0.01, 50)], axis=1)
    zero_action = np.zeros((50, 1))
    with pytest.raises(ValueError, match="rank-deficient"):
        M.FeatureLinearModel().fit(S, zero_action, M.true_step(S, zero_action))
    with pytest.raises(RuntimeError, match="before fit"):
        M.FeatureLinearModel().predict(S, zero_action)
    with pytest.raises(ValueError, match="states"):
        M.mountaincar_features(np.zeros((3, 3)), np.zeros((3, 1)))
    with pytest.raises(ValueError, match="same number of rows"):
        M.mountaincar_features(np.zeros((3, 2)), np.zeros((2, 1)))
    with pytest.raises(TypeError, match="actions"):
        M.mountaincar_features(np.zeros((3, 2)), np.array([["a"], ["b"], ["c"]]))


def test_the_first_plan_starts_from_the_energy_pumping_rollout():
    skill = M.deadline_mpc(M.true_step)
    x = np.array([-0.5, 0.0])
    U0 = skill.initial_controls(x)
    assert U0.shape == (150, 1) and np.all(np.abs(U0) == 1.0) and U0[0, 0] == 1.0
    states = [x]
    for u in U0[:-1]:
        states.append(M.true_step(states[-1][None], u[None])[0])
    assert np.array_equal(U0[:, 0], np.where(np.array(states)[:, 1] >= 0, 1.0, -1.0))
    assert M.energy_pumping(np.array([0.1, -0.01]), 0).tolist() == [-1.0]


def test_stopping_rule():
    assert M.episodes_until_solved([-33.0, 89.9, 90.0, 90.5, 99.0]) == 4
    assert M.episodes_until_solved([95.0]) == 1
    assert M.episodes_until_solved([-30.0, 90.0]) is None
    assert M.episodes_until_solved([]) is None
    assert M.episodes_until_solved([1.0, 2.0], threshold=1.5) == 2
    with pytest.raises(ValueError, match="returns"):
        M.episodes_until_solved([1.0, np.nan])
    with pytest.raises(ValueError, match="returns"):
        M.episodes_until_solved([[1.0]])
    with pytest.raises(ValueError, match="threshold"):
        M.episodes_until_solved([1.0], threshold=np.inf)


def test_the_loop_solves_in_two_episodes_and_stops_there():
    res = M.mountaincar_model_based(1)
    assert res["episodes"] == 2 == len(res["returns"]) == len(res["lengths"])
    assert res["returns"][0] <= 90 < res["returns"][1] and res["lengths"][0] == 999
    assert res["lengths"][1] < 999                                    # it reached the flag
    assert np.allclose(res["theta"], TRUE_THETA, atol=1e-6)
    capped = M.mountaincar_model_based(1, M.MountainCarConfig(max_episodes=1))
    assert capped["episodes"] is None and len(capped["returns"]) == 1 and capped["theta"] is None
    assert capped["returns"][0] == res["returns"][0]


def test_deadline_mpc_on_the_true_model_reaches_the_flag_cheaply():
    env = gym.make(M.ENV_ID)
    skill = M.deadline_mpc(M.true_step)
    ret, steps = M.run_episode(skill.act, env, seed=5)
    assert ret > 90 and steps < 999
    assert skill.config.deadline and skill.config.min_horizon == 30 and skill.config.replan_every == 10
    assert M.deadline_cost(M.MountainCarConfig()).total(np.array([[0.0, 0.0], [0.5, 0.1]]), np.array([[2.0]])) == 4.0


@pytest.mark.parametrize("kwargs, match", [
    ({"max_episodes": 0}, "max_episodes"), ({"horizon": 2.5}, "horizon"),
    ({"horizon": 20, "min_horizon": 30}, "min_horizon"), ({"replan_every": True}, "replan_every"),
    ({"replan_every": 40}, r"replan_every must be ≤ min_horizon \(30\), got 40"),
    ({"target": 0.7}, "target"), ({"target": "0.5"}, "target"), ({"terminal_weight": -1.0}, "terminal_weight"),
    ({"action_weight": np.nan}, "action_weight"), ({"iterations": -3}, "iterations")])
def test_bad_config_raises_naming_the_parameter(kwargs, match):
    with pytest.raises(ValueError, match=match):
        M.MountainCarConfig(**kwargs)


def test_bad_arguments_raise():
    for seed in (-1, 1.0, True, "1"):
        with pytest.raises(ValueError, match="seed"):
            M.mountaincar_model_based(seed)
    with pytest.raises(TypeError, match="config"):
        M.mountaincar_model_based(1, config={"max_episodes": 2})
    with pytest.raises(TypeError, match="dynamics"):
        M.deadline_mpc("not callable")
    with pytest.raises(TypeError, match="config"):
        M.deadline_mpc(M.true_step, {"horizon": 150})


def test_a_seed_reproduces_the_run_in_a_new_process():
    code = ("import json; from benchmarks.experiments.microdata_mountaincar import mountaincar_model_based as f; "
            "r = f(4); print(json.dumps({'returns': r['returns'], 'lengths': r['lengths']}))")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True)
    here = M.mountaincar_model_based(4)
    there = json.loads(out.stdout.strip().splitlines()[-1])
    assert there == {"returns": here["returns"], "lengths": here["lengths"]}
    assert M.mountaincar_model_based(5)["returns"][0] != here["returns"][0]
