"""LQR, iLQR and MPC against closed forms: the algebraic Riccati equation, exact rollouts on linear
systems, an enumerated box-QP, a condensed convex QP, analytic Jacobians and stationarity."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import scipy.linalg
import scipy.optimize
import torch

from skills.dynamics import LinearGaussianModel
from skills.lqr import (ILQRConfig, MPC, MPCConfig, QuadraticCost, box_qp, ilqr, jacobians, lqr,
                        rollout)
from worlds.particle import SOLVED_RETURN, batch_step


def random_system(seed: int, n: int = 4, m: int = 2):
    """A random (A, B), controllable (hence stabilisable), scaled so that A is mildly unstable."""
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(n, n))
    A *= 1.1 / np.abs(np.linalg.eigvals(A)).max()
    B = rng.normal(size=(n, m))
    ctrb = np.hstack([np.linalg.matrix_power(A, i) @ B for i in range(n)])
    assert np.linalg.matrix_rank(ctrb) == n
    return A, B, rng


def linear(A, B, c=None):
    c = np.zeros(A.shape[0]) if c is None else c
    return lambda X, U: X @ A.T + U @ B.T + c


def test_first_gain_converges_to_the_discrete_are_gain():
    A, B, rng = random_system(0)
    M = rng.normal(size=(4, 4))
    Q, R = M @ M.T + 0.1 * np.eye(4), np.diag([0.5, 2.0])
    P = scipy.linalg.solve_discrete_are(A, B, Q, R)
    K_inf = -np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
    sol = lqr(A, B, QuadraticCost(Q, R), 400)
    assert np.max(np.abs(sol.K[0] - K_inf)) < 1e-8
    assert np.max(np.abs(sol.S[0] - P)) < 1e-8 * np.abs(P).max()
    assert np.max(np.abs(lqr(A, B, QuadraticCost(Q, R), 3).K[0] - K_inf)) > 1e-3   # the horizon matters


def test_cost_to_go_equals_the_rollout_cost_with_tracking_and_time_varying_affine_dynamics():
    A, B, rng = random_system(1)
    T = 25
    As = A[None] * (1 + 0.05 * rng.normal(size=(T, 1, 1)))
    Bs = B[None] + 0.1 * rng.normal(size=(T, 4, 2))
    cs = rng.normal(size=(T, 4))
    cost = QuadraticCost(np.diag([1.0, 2.0, 0.0, 0.5]), np.diag([0.3, 0.7]), Q_f=5 * np.eye(4),
                         x_ref=rng.normal(size=(T + 1, 4)))
    sol = lqr(As, Bs, cost, T, c=cs)

    for x0 in rng.normal(size=(3, 4)):
        X, U = [x0], []
        for t in range(T):
            U.append(sol.control(X[-1], t))
            X.append(As[t] @ X[-1] + Bs[t] @ U[-1] + cs[t])
        assert cost.total(np.array(X), np.array(U)) == pytest.approx(sol.cost_to_go(x0), rel=1e-10)
        assert sol.cost_to_go(X[5], 5) == pytest.approx(cost.window(5, T - 5).total(np.array(X[5:]), np.array(U[5:])),
                                                        rel=1e-10)


@pytest.mark.parametrize("derivatives", ["fd", "autograd"])
def test_ilqr_solves_a_linear_quadratic_problem_in_one_iteration(derivatives):
    A, B, rng = random_system(2)
    c = rng.normal(size=4)
    T = 30
    cost = QuadraticCost(np.eye(4), 0.1 * np.eye(2), x_ref=np.array([1.0, -1.0, 0.0, 0.5]))
    f = linear(A, B, c)
    if derivatives == "autograd":
        At, Bt, ct = (torch.as_tensor(v) for v in (A, B, c))
        dyn = lambda X, U: (X @ At.T + U @ Bt.T + ct) if isinstance(X, torch.Tensor) else f(X, U)  # noqa: E731
    else:
        dyn = f
    x0 = rng.normal(size=4)
    sol = lqr(A, B, cost, T, c=c)
    X_lqr, U_lqr = rollout(f, x0, sol.control, T)
    res = ilqr(dyn, cost, x0, rng.normal(size=(T, 2)), config=ILQRConfig(derivatives=derivatives))
    assert res.converged and len(res.costs) == 2                      # one step, then nothing left to gain
    assert res.costs[1] == pytest.approx(sol.cost_to_go(x0), rel=1e-9)
    assert np.max(np.abs(res.U - U_lqr)) < 1e-7 and np.max(np.abs(res.X - X_lqr)) < 1e-7
    assert np.max(np.abs(res.K - sol.K)) < 1e-6


def brute_force_box_qp(H, g, lo, hi):
    """Every active set (each entry at lo, at hi or free): the best feasible stationary point."""
    best, best_x = np.inf, None
    for pattern in itertools.product((0, 1, 2), repeat=g.size):
        x = np.where(np.array(pattern) == 1, lo, hi).astype(float)
        free = np.array(pattern) == 0
        if free.any():
            x[free] = np.linalg.solve(H[np.ix_(free, free)], -(g[free] + H[np.ix_(free, ~free)] @ x[~free]))
        if np.all(x >= lo - 1e-12) and np.all(x <= hi + 1e-12):
            v = 0.5 * x @ H @ x + g @ x
            if v < best:
                best, best_x = v, x
    return best_x


@pytest.mark.parametrize("seed", range(20))
def test_box_qp_equals_the_enumerated_active_set_solution(seed):
    rng = np.random.default_rng(seed)
    M = rng.normal(size=(3, 3))
    H, g = M @ M.T + 0.1 * np.eye(3), 3 * rng.normal(size=3)
    lo, hi = -rng.uniform(0.1, 1, 3), rng.uniform(0.1, 1, 3)
    x, free = box_qp(H, g, lo, hi)
    assert np.allclose(x, brute_force_box_qp(H, g, lo, hi), atol=1e-9)
    assert np.array_equal(free, (x > lo) & (x < hi))


def condensed_qp(A, B, cost, x0, T, lo, hi):
    """The same control-limited problem as one convex QP over all controls, solved by L-BFGS-B."""
    n, m = B.shape
    G = np.zeros((T + 1, n, T * m))                                   # x_t = A^t x0 + G_t u
    F = np.array([np.linalg.matrix_power(A, t) @ x0 for t in range(T + 1)])
    for t in range(1, T + 1):
        G[t] = A @ G[t - 1]
        G[t][:, (t - 1) * m:t * m] += B
    W = [cost.Q] * T + [cost.Q_f]
    ref = cost.reference(T)
    H = sum(2 * G[t].T @ W[t] @ G[t] for t in range(T + 1)) + np.kron(np.eye(T), 2 * cost.R)
    g = sum(2 * G[t].T @ W[t] @ (F[t] - ref[t]) for t in range(T + 1))
    res = scipy.optimize.minimize(lambda u: (0.5 * u @ H @ u + g @ u, H @ u + g), np.zeros(T * m), jac=True,
                                  method="L-BFGS-B", bounds=[(lo, hi)] * (T * m),
                                  options={"ftol": 1e-15, "gtol": 1e-12, "maxiter": 10000})
    return res.x.reshape(T, m)


def test_control_limited_ilqr_stays_in_bounds_beats_clamped_lqr_and_solves_the_convex_qp():
    A, B, rng = random_system(3)
    T, bound = 20, 0.4
    cost = QuadraticCost(np.eye(4), 0.05 * np.eye(2), Q_f=10 * np.eye(4), x_ref=np.array([2.0, 0.0, -1.0, 0.0]))
    f = linear(A, B)
    x0 = rng.normal(size=4)
    res = ilqr(f, cost, x0, np.zeros((T, 2)), -bound, bound, config=ILQRConfig(tol=1e-12))
    assert np.all(np.abs(res.U) <= bound) and np.any(np.isclose(np.abs(res.U), bound))   # limits are active
    assert res.converged and np.all(np.diff(res.costs) < 0)
    sol = lqr(A, B, cost, T)
    X_c, U_c = rollout(f, x0, sol.control, T, -bound, bound)
    assert res.cost <= cost.total(X_c, U_c) - 1e-3
    U_qp = condensed_qp(A, B, cost, x0, T, -bound, bound)
    X_qp, _ = rollout(f, x0, lambda x, t: U_qp[t], T)
    assert res.cost <= cost.total(X_qp, U_qp) * (1 + 1e-10)          # the QP optimum, up to its solver's tolerance
    assert np.max(np.abs(res.U - U_qp)) < 1e-4
    assert np.all(res.K[np.isclose(np.abs(res.U), bound)] == 0)     # clamped controls have no feedback rows


def pendulum(X, U, dt=0.05):
    """θ'' = −(g/l) sin θ + u with g/l = 9.81, semi-implicit Euler (numpy or torch)."""
    lib = torch if isinstance(X, torch.Tensor) else np
    w = X[:, 1] + dt * (-9.81 * lib.sin(X[:, 0]) + U[:, 0])
    return lib.stack([X[:, 0] + dt * w, w], 1)


def test_jacobians_by_finite_differences_and_autograd_equal_the_analytic_ones():
    rng = np.random.default_rng(4)
    X, U, dt = rng.normal(size=(8, 2)), rng.normal(size=(7, 1)), 0.05
    c = -9.81 * dt * np.cos(X[:7, 0])
    fx_true = np.stack([np.stack([1 + dt * c, dt * (1 + 0 * c)], 1), np.stack([c, 1 + 0 * c], 1)], 1)
    fu_true = np.tile(np.array([[dt * dt], [dt]]), (7, 1, 1))
    for method in ("fd", "autograd"):
        fx, fu = jacobians(pendulum, X, U, method)
        assert np.max(np.abs(fx - fx_true)) < 1e-8 and np.max(np.abs(fu - fu_true)) < 1e-8


def test_ilqr_on_the_pendulum_decreases_the_cost_to_a_stationary_point():
    T = 40
    cost = QuadraticCost(np.diag([1.0, 0.1]), 0.01 * np.eye(1), Q_f=100 * np.eye(2), x_ref=np.array([np.pi, 0.0]))
    x0 = np.array([0.0, 0.0])
    res = ilqr(pendulum, cost, x0, np.zeros((T, 1)), config=ILQRConfig(tol=1e-12, max_iter=300))
    assert res.converged and np.all(np.diff(res.costs) < 0) and res.cost < 0.5 * res.costs[0]

    def J(u):
        X, _ = rollout(pendulum, x0, lambda x, t: u.reshape(T, 1)[t], T)
        return cost.total(X, u.reshape(T, 1))

    u, h = res.U.ravel(), 1e-5
    grad = np.array([(J(u + h * e) - J(u - h * e)) / (2 * h) for e in np.eye(T)])
    assert np.max(np.abs(grad)) < 1e-4 * res.cost


def test_mpc_replanning_every_step_applies_the_first_gain_of_the_horizon_lqr():
    A, B, rng = random_system(5)
    H = 15
    cost = QuadraticCost(np.eye(4), 0.2 * np.eye(2), x_ref=np.array([1.0, 0.0, 0.0, -1.0]))
    sol = lqr(A, B, cost, H)
    for every in (1, 5):
        mpc = MPC(linear(A, B), cost, config=MPCConfig(horizon=H, replan_every=every))
        x = rng.normal(size=4)
        mpc.reset(x)
        for t in range(12):
            u = mpc.act(x)
            assert np.allclose(u, sol.control(x, t % every), atol=1e-7)
            x = A @ x + B @ u


def test_warm_and_cold_started_mpc_apply_the_same_unique_lq_control():
    A, B, rng = random_system(7)
    H = 15
    cost = QuadraticCost(np.eye(4), 0.2 * np.eye(2), Q_f=5 * np.eye(4), x_ref=np.array([1.0, 0.0, 0.0, -1.0]))
    first = lqr(A, B, cost, H)
    F = rng.normal(size=(2, 4))
    skills = [MPC(linear(A, B), cost, config=MPCConfig(horizon=H)),
              MPC(linear(A, B), cost, config=MPCConfig(horizon=H, warm_start=False)),
              MPC(linear(A, B), cost, config=MPCConfig(horizon=H, warm_start=False),
                  initial_policy=lambda x, t: F @ x)]
    x = rng.normal(size=4)
    for t in range(10):
        guesses = [mpc.initial_controls(x) for mpc in skills]
        us = [mpc.act(x) for mpc in skills]
        if t > 0:
            assert np.abs(guesses[0]).min() > 0 and np.all(guesses[1] == 0.0)   # the guesses differ
        for u in us:
            assert np.allclose(u, first.control(x, 0), atol=1e-7)
        x = A @ x + B @ us[0]


def test_the_warm_start_is_the_previous_plan_shifted_and_padded_with_its_last_control():
    A, B, rng = random_system(8)
    cost = QuadraticCost(np.eye(4), 0.5 * np.eye(2), x_ref=np.ones(4))
    calls = []
    f = linear(A, B)

    def dynamics(X, U):
        calls.append(np.array(U))
        return f(X, U)

    for every in (1, 3):
        mpc = MPC(dynamics, cost, config=MPCConfig(horizon=8, replan_every=every, iterations=2))
        x = rng.normal(size=4)
        for _ in range(every):
            x = A @ x + B @ mpc.act(x)
        plan = mpc.plan
        want = np.concatenate([plan.U[every:], np.repeat(plan.U[-1:], every, axis=0)])
        assert np.array_equal(mpc.initial_controls(x), want)
        calls.clear()
        mpc.act(x)
        assert mpc.plan is not plan
        assert np.array_equal(np.concatenate(calls[:8]), want)                # iLQR's first rollout


def test_a_deadline_shrinks_the_horizon_and_applies_the_finite_horizon_lqr_law():
    A, B, rng = random_system(9)
    T, floor = 12, 3
    cost = QuadraticCost(np.eye(4), 0.3 * np.eye(2), Q_f=10 * np.eye(4), x_ref=np.array([0.5, -0.5, 0.0, 1.0]))
    to_deadline, tail = lqr(A, B, cost, T), lqr(A, B, cost, floor)
    mpc = MPC(linear(A, B), cost, config=MPCConfig(horizon=T, deadline=True, min_horizon=floor))
    x = rng.normal(size=4)
    for t in range(T + 3):
        assert mpc.plan_horizon() == max(T - t, floor)
        u = mpc.act(x)
        want = to_deadline.control(x, t) if T - t >= floor else tail.control(x, 0)
        assert np.allclose(u, want, atol=1e-7)
        x = A @ x + B @ u
    mpc = MPC(linear(A, B), cost, config=MPCConfig(horizon=10, replan_every=3, deadline=True, min_horizon=4))
    lengths = []
    for _ in range(13):
        mpc.act(x)
        lengths.append(len(mpc.plan.U))
    assert lengths == [10] * 3 + [7] * 3 + [4] * 3 + [4] * 3 + [4]


def test_mpc_on_a_model_learned_from_one_random_episode_solves_the_particle():
    rng = np.random.default_rng(0)
    s, S, U, S2 = np.zeros((1, 4)), [], [], []
    for _ in range(200):
        a = rng.uniform(-2, 2, (1, 2))
        s2, _ = batch_step(s, a)
        S.append(s[0]), U.append(a[0]), S2.append(s2[0])
        s = s2
    model = LinearGaussianModel().fit(S, U, S2)
    cost = QuadraticCost(np.diag([1.0, 1.0, 0.0, 0.0]), 1e-4 * np.eye(2), x_ref=np.array([2.0, 2.0, 0.0, 0.0]))
    mpc = MPC(lambda X, A: model.predict(X, A)[0], cost, -2.0, 2.0, MPCConfig(horizon=40, replan_every=10))
    s, ret = np.zeros(4), 0.0
    mpc.reset(s)
    for _ in range(200):
        u = mpc.act(s)
        assert np.all(np.abs(u) <= 2.0)
        s2, r = batch_step(s[None], u[None])
        s, ret = s2[0], ret + r[0]
    assert ret >= SOLVED_RETURN


def test_bad_input_raises_naming_the_parameter():
    eye = np.eye(2)
    with pytest.raises(ValueError, match="Q must be symmetric"):
        QuadraticCost(np.array([[1.0, 1.0], [0.0, 1.0]]), eye)
    with pytest.raises(ValueError, match="R must be positive definite"):
        QuadraticCost(eye, np.zeros((2, 2)))
    with pytest.raises(ValueError, match="Q_f must be positive semi-definite"):
        QuadraticCost(eye, eye, Q_f=-eye)
    with pytest.raises(ValueError, match="x_ref must have shape"):
        QuadraticCost(eye, eye, x_ref=np.zeros(3))
    with pytest.raises(TypeError, match="Q must be an array of real numbers"):
        QuadraticCost([["a", "b"], ["c", "d"]], eye)
    cost = QuadraticCost(eye, eye)
    with pytest.raises(ValueError, match=r"A must have shape \(2, 2\)"):
        lqr(np.eye(3), eye, cost, 5)
    with pytest.raises(ValueError, match="B must be finite"):
        lqr(eye, np.full((2, 2), np.nan), cost, 5)
    with pytest.raises(ValueError, match="horizon = .*: must be an integer ≥ 1"):
        lqr(eye, eye, cost, 0)
    f = linear(eye, eye)
    with pytest.raises(ValueError, match=r"x0 must have shape \(2,\)"):
        ilqr(f, cost, np.zeros(3), np.zeros((5, 2)))
    with pytest.raises(ValueError, match=r"U0 must have shape \(T, 2\)"):
        ilqr(f, cost, np.zeros(2), np.zeros(5))
    with pytest.raises(ValueError, match="u_min must be ≤ u_max"):
        ilqr(f, cost, np.zeros(2), np.zeros((5, 2)), 1.0, -1.0)
    with pytest.raises(ValueError, match="derivatives must be 'fd' or 'autograd'"):
        ILQRConfig(derivatives="exact")
    with pytest.raises(ValueError, match="method must be 'fd' or 'autograd'"):
        jacobians(f, np.zeros((3, 2)), np.zeros((2, 2)), "symbolic")
    with pytest.raises(ValueError, match="alphas must be step sizes"):
        ILQRConfig(alphas=(1.0, 2.0))
    with pytest.raises(ValueError, match="replan_every must be ≤ horizon"):
        MPCConfig(horizon=5, replan_every=6)
    with pytest.raises(ValueError, match="min_horizon must be ≤ horizon"):
        MPCConfig(horizon=5, min_horizon=6)
    with pytest.raises(ValueError, match=r"replan_every must be ≤ min_horizon \(3\) with a deadline, got 4"):
        MPCConfig(horizon=10, replan_every=4, deadline=True, min_horizon=3)
    with pytest.raises(TypeError, match=r"MPCConfig: warm_start = 1: must be a bool \(got int\)"):
        MPCConfig(warm_start=1)
    with pytest.raises(TypeError, match="initial_policy must be callable or None"):
        MPC(f, cost, initial_policy=3)
    for field, value, match in (("tol", 0, "tol = 0.0: must be a finite real number > 0"),
                                ("fd_eps", True, r"ILQRConfig: fd_eps = True: must be a finite real number \(got bool\)"),
                                ("mu_max", np.inf, "ILQRConfig: mu_max = inf: must be a finite real number$"),
                                ("mu_init", -1.0, "mu_init = -1.0: must be a finite real number ≥ 0"),
                                ("mu_factor", 1.0, "mu_factor = 1.0: must be a finite real number > 1"),
                                ("mu_factor", "2", r"ILQRConfig: mu_factor = '2': must be a finite real number \(got str\)")):
        with pytest.raises(ValueError, match=match):
            ILQRConfig(**{field: value})
    with pytest.raises(TypeError, match="dynamics must be callable"):
        MPC(None, cost)
    with pytest.raises(ValueError, match=r"obs must have shape \(2,\)"):
        MPC(f, cost).act(np.zeros(4))
