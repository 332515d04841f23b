"""Guided policy search (skills.gps): the supervised step, the penalty, bad input and seeds.

Truth: the discrete algebraic Riccati gain (scipy) of a double integrator, the policy's own
rollout computed by iterating the model, and exact reproduction from a seed.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import solve_discrete_are

from options.option import Option
from skills.gps import (DistilledPolicy, GPSConfig, GuidingTrajectory, guided_policy_search, guiding_samples,
                        guiding_trajectory)
from skills.lqr import MPCConfig, QuadraticCost

DT = 0.1
A = np.array([[1.0, DT], [0.0, 1.0]])
B = np.array([[0.5 * DT ** 2], [DT]])
Q, R = np.eye(2), np.array([[0.1]])
COST = QuadraticCost(Q, R)
LIMIT = 50.0


def linear(X, U):
    return X @ A.T + U @ B.T


def dare_gain() -> np.ndarray:
    P = solve_discrete_are(A, B, Q, R)
    return np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)        # u = −K x


def controller_trajectory(x0: np.ndarray, K: np.ndarray, T: int = 40) -> GuidingTrajectory:
    """A rollout of ``u = −Kx`` with its own controller ``u_t(x) = u_t − K(x − x_t)`` (= −Kx exactly)."""
    X, U = [x0], []
    for _ in range(T):
        U.append(-K @ X[-1])
        X.append(A @ X[-1] + B @ U[-1])
    X, U = np.array(X), np.array(U)
    Ks = np.repeat(-K[None], T, axis=0)
    return GuidingTrajectory(X, U, U.copy(), Ks, COST.total(X, U), np.array([-LIMIT]), np.array([LIMIT]))


def test_supervised_step_reproduces_a_linear_controller():
    K = dare_gain()
    rng = np.random.default_rng(0)
    trajs = [controller_trajectory(x0, K) for x0 in rng.uniform(-2, 2, (8, 2))]
    S, U = guiding_samples(trajs, 3, 0.2, rng)
    assert np.allclose(U, -S @ K.T)                       # the labels are the controller's actions
    policy = DistilledPolicy(2, 1, -LIMIT, LIMIT, hidden=(), seed=0)
    loss = policy.fit(S, U, epochs=2000, lr=1e-2)
    test = rng.uniform(-2, 2, (200, 2))
    assert loss < 1e-8
    assert np.max(np.abs(policy.batch_act(test) - (-test @ K.T))) < 1e-3


def test_gps_on_a_linear_quadratic_problem_finds_the_riccati_gain():
    rng = np.random.default_rng(1)
    cfg = GPSConfig(horizon=40, rounds=2, hidden=(), epochs=1500, lr=1e-2, samples=2, noise=0.2, aggregate=True,
                    mpc=MPCConfig(horizon=40, replan_every=10, iterations=2))
    res = guided_policy_search(linear, COST, rng.uniform(-2, 2, (4, 2)), -LIMIT, LIMIT, cfg)
    test = rng.uniform(-1, 1, (100, 2))
    err = np.abs(res.policy.batch_act(test) - (-test @ dare_gain().T))
    assert np.max(err) < 0.02 * np.max(np.abs(test @ dare_gain().T))
    assert len(res.losses) == 2 and res.penalties == [cfg.penalty]


def rollout(policy: DistilledPolicy, x0: np.ndarray, T: int) -> np.ndarray:
    X = [x0]
    for _ in range(T):
        X.append(linear(X[-1][None], policy.batch_act(X[-1][None]))[0])
    return np.array(X)


def test_penalty_pulls_the_trajectory_onto_the_policy():
    policy = DistilledPolicy(2, 1, -3.0, 3.0, hidden=(8,), seed=3)
    x0, T = np.array([1.5, -0.5]), 30
    mpc = MPCConfig(horizon=15, replan_every=3, iterations=5)
    gaps, costs = [], []
    for lam in (0.01, 1.0, 100.0, 1e9):
        tr = guiding_trajectory(linear, COST, x0, -3.0, 3.0, policy, lam, T, mpc)
        gaps.append(np.sum((tr.U - policy.batch_act(tr.X[:-1])) ** 2))
        costs.append(tr.cost)
        assert np.allclose(tr.X[1:], linear(tr.X[:-1], tr.U))
        assert np.isclose(tr.cost, COST.total(tr.X, tr.U))
    assert gaps[0] > gaps[1] > gaps[2] > gaps[3]               # Σ‖u − π(x)‖² falls as λ grows ...
    assert costs[0] < costs[1] < costs[2] < costs[3]           # ... and the task cost J rises
    far = guiding_trajectory(linear, COST, x0, -3.0, 3.0, policy, 1e9, T, mpc)
    assert np.max(np.abs(far.X - rollout(policy, x0, T))) < 1e-6
    free = guiding_trajectory(linear, COST, x0, -3.0, 3.0, None, 0.0, T, mpc)
    assert free.cost < far.cost                              # the penalty trades task cost for closeness


def test_controller_labels_follow_the_reference_policy():
    policy = DistilledPolicy(2, 1, -3.0, 3.0, hidden=(8,), seed=4)
    tr = guiding_trajectory(linear, COST, np.array([1.0, 0.0]), -3.0, 3.0, policy, 0.5, 10,
                            MPCConfig(horizon=8, replan_every=2, iterations=3))
    for t in range(10):
        assert np.allclose(tr.action(t, tr.X[t][None])[0], tr.U[t])


def test_seed_reproduces_and_policy_is_a_skill(tmp_path):
    cfg = GPSConfig(horizon=10, rounds=2, hidden=(4,), epochs=50, samples=1, seed=7,
                    mpc=MPCConfig(horizon=5, replan_every=5, iterations=2))
    starts = np.array([[1.0, 0.0], [-1.0, 0.5]])
    a = guided_policy_search(linear, COST, starts, -3, 3, cfg)
    b = guided_policy_search(linear, COST, starts, -3, 3, cfg)
    c = guided_policy_search(linear, COST, starts, -3, 3, GPSConfig(**{**cfg.__dict__, "seed": 8}))
    assert np.array_equal(a.policy.get_params(), b.policy.get_params())
    assert not np.array_equal(a.policy.get_params(), c.policy.get_params())
    loaded = DistilledPolicy.load(a.policy.save(tmp_path / "gps"))
    obs = np.array([0.3, -0.2])
    assert np.array_equal(loaded.act(obs), a.policy.act(obs))
    option = Option.from_skill(a.policy)
    assert np.array_equal(option.policy(obs), a.policy.act(obs))


@pytest.mark.parametrize("kwargs, match", [
    ({"obs_dim": 0}, "obs_dim"), ({"u_min": 1.0, "u_max": 1.0}, "u_min"), ({"hidden": (0,)}, "hidden"),
    ({"obs_scale": (1.0, -1.0)}, "obs_scale"), ({"seed": 1.5}, "seed")])
def test_policy_bad_input(kwargs, match):
    args = {"obs_dim": 2, "act_dim": 1, "u_min": -1.0, "u_max": 1.0} | kwargs
    with pytest.raises(ValueError, match=match):
        DistilledPolicy(**args)


def test_bad_input():
    for kwargs, match in (({"rounds": 0}, "rounds"), ({"penalty": -1.0}, "penalty"), ({"noise": -0.1}, "noise"),
                          ({"samples": -1}, "samples"), ({"lr": 0.0}, "lr"),
                          ({"aggregate": "yes"}, "aggregate")):
        with pytest.raises(ValueError, match=match):
            GPSConfig(**kwargs)
    with pytest.raises(TypeError, match="mpc"):
        GPSConfig(mpc=3)
    with pytest.raises(ValueError, match="starts"):
        guided_policy_search(linear, COST, np.zeros((2, 3)), -1, 1)
    with pytest.raises(TypeError, match="dynamics"):
        guided_policy_search(None, COST, np.zeros((2, 2)), -1, 1)
    with pytest.raises(TypeError, match="policy"):
        guiding_trajectory(linear, COST, np.zeros(2), -1, 1, policy=lambda x: x)
    with pytest.raises(ValueError, match="penalty"):
        guiding_trajectory(linear, COST, np.zeros(2), -1, 1, penalty=-2.0)
    with pytest.raises(ValueError, match="penalty must be > 0"):
        guiding_trajectory(linear, COST, np.zeros(2), -1, 1, DistilledPolicy(2, 1, -1, 1), penalty=0.0)
    policy = DistilledPolicy(2, 1, -1, 1)
    with pytest.raises(ValueError, match="actions"):
        policy.fit(np.zeros((5, 2)), np.zeros((4, 1)))
    with pytest.raises(ValueError, match="states"):
        policy.batch_act(np.zeros((5, 3)))
