"""Episodic REPS: the dual against finite differences and the primal, the KL bound, the update, a quadratic."""

import math
import subprocess
import sys

import numpy as np
import pytest
from scipy.optimize import minimize as scipy_minimize

from skills import optimizers as O
from skills.reps import (REPS, average_reward, kl_to_uniform, reps_dual, reps_temperature, reps_weights, reset_chain,
                         stationary_distribution, step_reps, step_reps_dual)
from worlds.grid import GridWorld

RETURNS = [np.random.default_rng(s + 2).normal(size=20) * 10.0 ** s - 3.0 * s for s in range(-2, 4)]


@pytest.mark.parametrize("R", RETURNS, ids=lambda R: f"scale{np.ptp(R):.2g}")
@pytest.mark.parametrize("rel_eta", [0.01, 0.1, 1.0, 10.0, 100.0])
def test_dual_gradient_matches_central_differences(R, rel_eta):
    eta = rel_eta * np.ptp(R)
    h = 1e-5 * eta
    g, dg = reps_dual(eta, R, 0.5)
    numeric = (reps_dual(eta + h, R, 0.5)[0] - reps_dual(eta - h, R, 0.5)[0]) / (2 * h)
    assert dg == pytest.approx(numeric, rel=1e-5, abs=1e-7)


def test_dual_equals_its_unshifted_closed_form():
    R = np.array([0.3, -1.2, 2.0, 0.7, -0.1])
    for eta in (0.5, 1.0, 4.0):
        direct = eta * 0.3 + eta * math.log(np.mean(np.exp(R / eta)))
        assert reps_dual(eta, R, 0.3)[0] == pytest.approx(direct, rel=1e-13)


@pytest.mark.parametrize("R", RETURNS, ids=lambda R: f"scale{np.ptp(R):.2g}")
@pytest.mark.parametrize("epsilon", [0.1, 0.5, 1.5])
def test_kl_binds_at_epsilon_and_strong_duality_holds(R, epsilon):
    """ε < log N = 3.0: the bound binds, KL(w ‖ 1/N) = ε and g(η*) = Σ w_i R_i."""
    eta = reps_temperature(R, epsilon)
    w = reps_weights(R, eta)
    assert kl_to_uniform(w) == pytest.approx(epsilon, abs=1e-6)
    assert reps_dual(eta, R, epsilon)[0] == pytest.approx(float(w @ R), abs=1e-6 * np.ptp(R))


def test_weights_solve_the_primal():
    """max_p Σ p_i R_i s.t. Σ p_i log(N p_i) ≤ ε, Σ p_i = 1, solved independently by SLSQP."""
    R, epsilon = np.array([1.0, 0.2, -0.5, 0.9, -2.0, 0.0]), 0.4
    N = R.size
    cons = [{"type": "eq", "fun": lambda p: p.sum() - 1.0},
            {"type": "ineq", "fun": lambda p: epsilon - np.sum(p * np.log(N * np.maximum(p, 1e-300)))}]
    res = scipy_minimize(lambda p: -p @ R, np.full(N, 1.0 / N), constraints=cons, bounds=[(1e-12, 1)] * N,
                         method="SLSQP", options={"ftol": 1e-14, "maxiter": 500})
    w = reps_weights(R, reps_temperature(R, epsilon))
    assert res.success and np.allclose(w, res.x, atol=1e-4)
    assert w @ R == pytest.approx(-res.fun, abs=1e-7)


@pytest.mark.parametrize("R, k", [(np.array([3.0, 1.0, 0.0, -1.0]), 1), (np.array([3.0, 3.0, 0.0, -1.0]), 2)])
def test_a_loose_bound_gives_greedy_weights(R, k):
    """ε = 2 ≥ log(N/k): the bound cannot bind; all mass goes to the k best, KL = log(N/k) ≤ ε."""
    w = reps_weights(R, reps_temperature(R, 2.0))
    assert np.allclose(w, np.where(R == R.max(), 1.0 / k, 0.0), atol=1e-9)
    assert kl_to_uniform(w) == pytest.approx(math.log(4 / k), abs=1e-8) and kl_to_uniform(w) <= 2.0


def test_large_temperature_gives_uniform_weights():
    R = RETURNS[3]
    for eta in (1e3, 1e6, 1e9):
        w = reps_weights(R, eta * np.ptp(R))
        assert np.allclose(w, 1 / R.size, rtol=2 / eta) and kl_to_uniform(w) < 1 / eta
    assert np.array_equal(reps_weights(R, math.inf), np.full(R.size, 1 / R.size))
    assert reps_temperature(np.full(5, 2.0), 0.5) == math.inf


def test_temperature_scales_with_the_returns_and_ignores_shifts():
    R = RETURNS[2]
    eta = reps_temperature(R, 0.5)
    assert reps_temperature(7.0 * R - 300.0, 0.5) == pytest.approx(7.0 * eta, rel=1e-6)
    assert np.allclose(reps_weights(7.0 * R - 300.0, 7.0 * eta), reps_weights(R, eta), atol=1e-12)


@pytest.mark.parametrize("unbiased", [True, False])
def test_update_is_the_weighted_maximum_likelihood_fit(unbiased):
    opt = REPS(np.array([0.5, -1.0]), sigma=[1.0, 2.0], popsize=8, epsilon=0.7, unbiased=unbiased, reg=1e-3, seed=3)
    X = opt.ask()
    f = np.sum(X ** 2, axis=1)
    opt.tell(X, f)
    w = reps_weights(-f, reps_temperature(-f, 0.7))
    mu = sum(wi * x for wi, x in zip(w, X))
    scatter = sum(wi * np.outer(x - mu, x - mu) for wi, x in zip(w, X))
    Z = 1 - np.sum(w ** 2) if unbiased else 1.0
    assert np.allclose(opt.mean, mu) and np.allclose(opt.weights, w)
    assert np.allclose(opt.cov, scatter / Z + 1e-3 * (1 + 4) / 2 * np.eye(2))
    assert opt.kl == pytest.approx(0.7, abs=1e-6) and opt.best_f == f.min()


def test_samples_follow_the_search_distribution():
    opt = REPS(np.array([1.0, -2.0, 0.5]), sigma=[0.5, 1.0, 2.0], popsize=40000, seed=0)
    X = opt.ask()
    assert np.allclose(X.mean(axis=0), [1.0, -2.0, 0.5], atol=0.05)
    assert np.allclose(np.cov(X.T), np.diag([0.25, 1.0, 4.0]), atol=0.08)


def test_diagonal_keeps_a_diagonal_covariance_and_memory_pools_populations():
    opt = REPS(np.zeros(3), popsize=6, diagonal=True, memory=2, seed=1)
    for n in (6, 12, 12):
        X = opt.ask()
        opt.tell(X, np.sum((X - 1) ** 2, axis=1) + X[:, 0] * X[:, 1])
        assert opt.weights.shape == (n,) and np.count_nonzero(opt.cov - np.diag(np.diag(opt.cov))) == 0


def test_non_finite_costs_get_zero_weight():
    opt = REPS(np.zeros(2), popsize=5, seed=2)
    X = opt.ask()
    opt.tell(X, [1.0, np.nan, 0.5, np.inf, 2.0])
    assert opt.weights[1] == 0 and opt.weights[3] == 0 and opt.weights.sum() == pytest.approx(1.0)
    assert np.all(np.isfinite(opt.mean)) and np.all(np.isfinite(opt.cov))


H = (lambda A: A @ A.T + np.eye(5))(np.random.default_rng(0).standard_normal((5, 5)))
X_STAR = np.arange(5.0) - 2.0


def quadratic(X):
    D = np.atleast_2d(X) - X_STAR
    return 0.5 * np.einsum("ni,ij,nj->n", D, H, D)


@pytest.mark.parametrize("seed", [1, 2, 3, 4, 5])
def test_minimises_a_convex_quadratic_in_5d(seed):
    """f = ½(x − x*)ᵀH(x − x*), cond(H) ≈ 8, from x0 = 0 (f(x0) ≈ 14): f ≤ 1e-8 within 5000 evaluations."""
    r = O.minimize(None, REPS(np.zeros(5), 1.0, popsize=100, epsilon=0.5, seed=seed), max_evals=5000,
                   batch=quadratic, target=1e-8, progress=False)
    assert r.solved_at is not None and r.value <= 1e-8
    assert np.allclose(r.x, X_STAR, atol=1e-3)


def test_a_small_population_stalls_on_the_quadratic():
    """The documented limitation: N = 20 shrinks Σ before the mean arrives (f stays ≥ 1e-3)."""
    r = O.minimize(None, REPS(np.zeros(5), 1.0, popsize=20, epsilon=0.5, seed=1), max_evals=5000,
                   batch=quadratic, target=1e-8, progress=False)
    assert r.solved_at is None and r.value > 1e-3


def test_same_seed_same_samples_other_seed_other_samples():
    a, b, c = (REPS(np.zeros(4), seed=s) for s in (7, 7, 8))
    for _ in range(3):
        Xa, Xb, Xc = a.ask(), b.ask(), c.ask()
        assert np.array_equal(Xa, Xb) and not np.allclose(Xa, Xc)
        for opt, X in ((a, Xa), (b, Xb), (c, Xc)):
            opt.tell(X, quadratic(np.hstack([X, X[:, :1]])))
    assert np.array_equal(a.mean, b.mean) and np.array_equal(a.cov, b.cov)


SCRIPT = ("import numpy as np; from skills import optimizers as O; from skills.reps import REPS; "
          "r = O.minimize(lambda x: float(np.sum((x - 1) ** 2)), REPS(np.zeros(3), seed=5), max_evals=300, "
          "progress=False); print(repr(r.value), r.x.tolist())")


def test_same_seed_same_run_in_a_new_process():
    out = [subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True, check=True,
                          env={"PYTHONHASHSEED": str(h), "PATH": ""}, cwd=".").stdout for h in (1, 2)]
    assert out[0] == out[1] and out[0]


def random_mdp(n=5, A=3, seed=0):
    rng = np.random.default_rng(seed)
    P = rng.dirichlet(np.ones(n), size=(n, A))
    return P, rng.uniform(-1, 1, (n, A))


def test_stationary_distribution_and_average_reward():
    """μ is a left eigenvector of P_π with eigenvalue 1; ρ equals the long-run mean of R under P_π^t."""
    P, R = random_mdp()
    pi = np.random.default_rng(1).dirichlet(np.ones(3), size=5)
    mu = stationary_distribution(P, pi)
    P_pi = np.einsum("sa,sat->st", pi, P)
    assert np.allclose(mu @ P_pi, mu, atol=1e-12) and mu.sum() == pytest.approx(1.0)
    start = np.eye(5)[0] @ np.linalg.matrix_power(P_pi, 200)
    assert average_reward(P, R, pi) == pytest.approx(float(start @ np.sum(pi * R, axis=1)), abs=1e-10)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_step_dual_gradient_matches_central_differences(seed):
    P, R = random_mdp(seed=seed)
    rng = np.random.default_rng(seed + 10)
    q = rng.dirichlet(np.ones(15)).reshape(5, 3)
    V, eta = rng.normal(size=5), 0.3
    g, dg_eta, dg_V = step_reps_dual(eta, V, q, R, P, 0.4)
    h = 1e-6
    assert dg_eta == pytest.approx((step_reps_dual(eta + h, V, q, R, P, 0.4)[0]
                                    - step_reps_dual(eta - h, V, q, R, P, 0.4)[0]) / (2 * h), rel=1e-6, abs=1e-8)
    for i in range(5):
        e = h * np.eye(5)[i]
        numeric = (step_reps_dual(eta, V + e, q, R, P, 0.4)[0] - step_reps_dual(eta, V - e, q, R, P, 0.4)[0]) / (2 * h)
        assert dg_V[i] == pytest.approx(numeric, rel=1e-6, abs=1e-8)


def test_step_update_solves_the_primal():
    """max_p Σ p R s.t. KL(p ‖ q) ≤ ε, Σ_a p(s', a) = Σ p(s, a) P(s'|s, a), Σ p = 1, solved by SLSQP
    (one stationarity equation dropped: with Σ p = 1 it is implied by the others)."""
    P, R = random_mdp(n=4, A=2, seed=3)
    pi, eps = np.full((4, 2), 0.5), 0.1
    out = step_reps(pi, P, R, eps)
    q = out.q.ravel()
    cons = [{"type": "eq", "fun": lambda p: p.sum() - 1.0},
            {"type": "eq", "fun": lambda p: (np.einsum("sa,sat->t", p.reshape(4, 2), P) - p.reshape(4, 2).sum(1))[:-1]},
            {"type": "ineq", "fun": lambda p: eps - np.sum(p * np.log(np.maximum(p, 1e-300) / q))}]
    res = scipy_minimize(lambda p: -p @ R.ravel(), q, constraints=cons, bounds=[(1e-12, 1)] * 8, method="SLSQP",
                         options={"ftol": 1e-14, "maxiter": 1000})
    assert res.success and np.allclose(out.p.ravel(), res.x, atol=1e-6)
    assert np.sum(out.p * R) == pytest.approx(-res.fun, abs=1e-9)


@pytest.fixture(scope="module")
def grid():
    env = GridWorld()
    T = np.zeros(env.n_cells)                 # minimum expected steps to the goal, by value iteration
    for _ in range(3000):
        T = (1 + env.P @ T).min(axis=1)
        T[env.goal] = 0.0
    return reset_chain(env.P, env.terminal, env.start), env.R, env.goal_reward / (T[env.start] + 1)


def test_step_update_on_the_gridworld_binds_the_kl_and_keeps_stationarity(grid):
    P, R, _ = grid
    pi = np.full((R.shape[0], 4), 0.25)
    out = step_reps(pi, P, R, 0.2)
    g = step_reps_dual(out.eta, out.V, out.q, R, P, 0.2)[0]
    assert out.kl == pytest.approx(0.2, abs=1e-5)
    assert np.allclose(np.einsum("sa,sat->t", out.p, P), out.p.sum(axis=1), atol=1e-6)
    assert g == pytest.approx(float(np.sum(out.p * R)), abs=1e-6)
    assert np.allclose(stationary_distribution(P, out.policy), out.p.sum(axis=1), atol=1e-6)
    assert average_reward(P, R, out.policy) == pytest.approx(float(np.sum(out.p * R)), abs=1e-6)


def test_step_reps_reaches_the_fastest_route_to_the_goal(grid):
    """From the uniform policy, ε = 0.5: ρ rises each update and is within 1 % of ρ* = 1/(T*(start) + 1)
    (T* the minimum expected steps to the goal) after three updates."""
    P, R, rho_star = grid
    pi, rho = np.full((R.shape[0], 4), 0.25), []
    for _ in range(3):
        pi = step_reps(pi, P, R, 0.5).policy
        rho.append(average_reward(P, R, pi))
    assert np.all(np.diff(rho) > 0) and rho[-1] >= 0.99 * rho_star and rho[-1] <= rho_star * (1 + 1e-9)


def test_bad_input_names_the_parameter():
    R = np.array([1.0, 2.0, 3.0])
    for bad in (0.0, -1.0, math.nan, math.inf):
        with pytest.raises(ValueError, match="epsilon"):
            reps_dual(1.0, R, bad)
        with pytest.raises(ValueError, match="epsilon"):
            REPS(np.zeros(2), epsilon=bad)
    with pytest.raises(TypeError, match="epsilon"):
        reps_temperature(R, "half")
    for bad in (0.0, -2.0, math.nan):
        with pytest.raises(ValueError, match="eta"):
            reps_weights(R, bad)
    with pytest.raises(ValueError, match="eta"):
        reps_dual(math.inf, R, 0.5)
    for bad in ([1.0], [[1.0, 2.0], [3.0, 4.0]], [1.0, math.nan]):
        with pytest.raises(ValueError, match="returns"):
            reps_temperature(bad, 0.5)
    for bad in (1, 0, 2.5, True):
        with pytest.raises(ValueError, match="popsize"):
            REPS(np.zeros(2), popsize=bad)
    with pytest.raises(ValueError, match="sigma"):
        REPS(np.zeros(2), sigma=[1.0, -1.0])
    with pytest.raises(ValueError, match="memory"):
        REPS(np.zeros(2), memory=0)
    with pytest.raises(ValueError, match="reg"):
        REPS(np.zeros(2), reg=-1e-3)
    with pytest.raises(ValueError, match="weights"):
        kl_to_uniform([0.5, 0.6])
    opt = REPS(np.zeros(2), popsize=4)
    with pytest.raises(ValueError, match="X must have shape"):
        opt.tell(np.zeros((4, 3)), np.zeros(4))
    with pytest.raises(ValueError, match="at least 2"):
        opt.tell(np.zeros((1, 2)), np.zeros(1))
    with pytest.raises(ValueError, match="values for a population"):
        opt.tell(opt.ask(), [1.0, 2.0])
    P, R = random_mdp()
    with pytest.raises(ValueError, match="P must"):
        step_reps(np.full((5, 3), 1 / 3), P[:, :, :4], R)
    with pytest.raises(ValueError, match="R must"):
        average_reward(P, R[:4], np.full((5, 3), 1 / 3))
    with pytest.raises(ValueError, match="P must hold"):
        step_reps(np.full((5, 3), 1 / 3), 2 * P, R)
    with pytest.raises(ValueError, match="policy"):
        step_reps(np.full((5, 3), 0.5), P, R)
    with pytest.raises(ValueError, match="q must"):
        step_reps_dual(1.0, np.zeros(5), np.ones((5, 3)), R, P, 0.5)
    with pytest.raises(ValueError, match="V must"):
        step_reps_dual(1.0, np.zeros(4), np.full((5, 3), 1 / 15), R, P, 0.5)
    with pytest.raises(ValueError, match="start"):
        reset_chain(P, np.zeros(5, bool), 5)
    with pytest.raises(ValueError, match="terminal"):
        reset_chain(P, np.zeros(4, bool), 0)
