"""Finite-horizon LQR, control-limited iLQR/DDP and a receding-horizon (MPC) skill built on it.

**Cost** (:class:`QuadraticCost`), for states ``x_0..x_T`` and controls ``u_0..u_{T−1}``::

    J = Σ_{t<T} [(x_t − r_t)ᵀ Q (x_t − r_t) + u_tᵀ R u_t] + (x_T − r_T)ᵀ Q_f (x_T − r_T)

with a reference ``r_t`` (one target state, or a trajectory; tracking gives the affine terms).

**LQR** (:func:`lqr`) for ``x' = A_t x + B_t u + c_t``: the backward Riccati recursion on the
value ``V_t(x) = xᵀS_t x + 2 s_tᵀx + σ_t``, from ``S_T = Q_f``, ``s_T = −Q_f r_T``,
``σ_T = r_Tᵀ Q_f r_T``::

    H = R + BᵀS'B,   G = BᵀS'A,   h = Bᵀ(S'c + s')
    K_t = −H⁻¹G,     k_t = −H⁻¹h,   u_t = K_t x + k_t
    S_t = Q + AᵀS'A + GᵀK_t,   s_t = −Q r_t + Aᵀ(S'c + s') + Gᵀk_t,
    σ_t = r_tᵀQ r_t + cᵀS'c + 2 s'ᵀc + σ' + hᵀk_t

(Bertsekas 2017, "Dynamic Programming and Optimal Control", vol. I, 4th ed.).  As ``T → ∞``
``K_0`` tends to the gain ``−(R + BᵀPB)⁻¹BᵀPA`` of the discrete algebraic Riccati equation.

**iLQR** (:func:`ilqr`; Li & Todorov 2004, "Iterative linear quadratic regulator design for
nonlinear biological movement systems"; Tassa, Erez & Todorov 2012, "Synthesis and
stabilization of complex behaviors through online trajectory optimization") for
``x' = f(x, u)``: linearise ``f`` about the nominal trajectory (central finite differences, or
torch autograd), run the backward pass on ``Q_x = ℓ_x + f_xᵀV_x``, ``Q_u = ℓ_u + f_uᵀV_x``,
``Q_xx = ℓ_xx + f_xᵀV_xx f_x`` (the second derivatives of ``f`` dropped), with the
Levenberg–Marquardt regularisation of Tassa 2012: ``Q̃_uu = ℓ_uu + f_uᵀ(V_xx + μI)f_u``,
``Q̃_ux = f_uᵀ(V_xx + μI)f_x``, ``μ`` raised when ``Q̃_uu`` is not positive definite or no step
improves ``J`` and lowered after a success (their quadratic schedule, factor ``mu_factor``);
then a backtracking line search over
``û_t = ū_t + α k_t + K_t(x̂_t − x̄_t)`` accepting a step when the actual reduction is a positive
fraction of the expected one ``−(α kᵀQ_u + ½α² kᵀQ_uu k)``.

**Control limits** ``u_min ≤ u ≤ u_max`` are handled as in Tassa, Mansard & Todorov 2014,
"Control-limited differential dynamic programming": each backward step solves the box-constrained
QP ``min_δu ½ δuᵀQ̃_uu δu + Q_uᵀδu`` with ``u_min ≤ ū + δu ≤ u_max`` by projected Newton
(:func:`box_qp`), and the feedback rows of the clamped controls are zero,
``K_free = −Q̃_uu,ff⁻¹ Q̃_ux,f``.  The forward pass clamps too.

**MPC** (:class:`MPC`): replan with iLQR from the observed state every ``replan_every`` steps and
act with the plan's time-varying feedback law.  Each replan is warm-started with the previous plan
shifted by the steps taken since it was made and padded with its last control; the first plan starts
from zero controls or from the rollout of a given initial policy on the model.  The horizon is fixed,
or, with a deadline, shrinks so that every plan ends at the same time ``T``
(``max(T − t, min_horizon)`` steps at time ``t``): a terminal cost ``Q_f`` then prices the state at
the deadline (Mayne, Rawlings, Rao & Scokaert 2000, "Constrained model predictive control:
Stability and optimality").
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from worlds.validation import check, declare_fields, real

from options.core.checks import check_count, check_positive


def _matrix(value: Any, name: str, shape: tuple[int, ...]) -> np.ndarray:
    arr = np.asarray(value)
    if arr.dtype.kind not in "iuf":
        raise TypeError(f"{name} must be an array of real numbers, got dtype {arr.dtype}")
    arr = arr.astype(float)
    if arr.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr}")
    return arr


def _symmetric(value: Any, name: str, n: int, definite: bool) -> np.ndarray:
    M = _matrix(value, name, (n, n))
    if not np.allclose(M, M.T, rtol=1e-10, atol=1e-12):
        raise ValueError(f"{name} must be symmetric, got {M}")
    low = np.linalg.eigvalsh(M).min()
    if low < (1e-12 if definite else -1e-12) * max(1.0, np.abs(M).max()):
        kind = "positive definite" if definite else "positive semi-definite"
        raise ValueError(f"{name} must be {kind}, its smallest eigenvalue is {low}")
    return M


def _per_step(value: Any, name: str, horizon: int, shape: tuple[int, ...]) -> np.ndarray:
    """One array ``shape`` for every step: ``value`` of shape ``shape`` (repeated) or ``(horizon, *shape)``."""
    arr = np.asarray(value)
    if arr.shape == shape:
        return np.broadcast_to(_matrix(arr, name, shape), (horizon, *shape))
    if arr.shape != (horizon, *shape):
        raise ValueError(f"{name} must have shape {shape} or {(horizon, *shape)}, got {arr.shape}")
    return _matrix(arr, name, (horizon, *shape))


@dataclass
class QuadraticCost:
    """``Σ_t (x_t − r_t)ᵀQ(x_t − r_t) + u_tᵀRu_t + (x_T − r_T)ᵀQ_f(x_T − r_T)``.

    ``x_ref`` is one target state ``(n,)`` (default: the origin) or a reference trajectory
    ``(L, n)``, row ``t`` for time ``t`` and its last row for every later time.
    ``Q_f`` defaults to ``Q``.  ``R`` must be positive definite, ``Q`` and ``Q_f`` semi-definite.
    """

    Q: Any
    R: Any
    Q_f: Any = None
    x_ref: Any = None
    n: int = field(init=False)
    m: int = field(init=False)

    def __post_init__(self) -> None:
        Q = np.asarray(self.Q)
        if Q.ndim != 2:
            raise ValueError(f"Q must be a square matrix, got shape {Q.shape}")
        self.n = Q.shape[0]
        self.Q = _symmetric(Q, "Q", self.n, definite=False)
        R = np.asarray(self.R)
        if R.ndim != 2:
            raise ValueError(f"R must be a square matrix, got shape {R.shape}")
        self.m = R.shape[0]
        self.R = _symmetric(R, "R", self.m, definite=True)
        self.Q_f = self.Q.copy() if self.Q_f is None else _symmetric(self.Q_f, "Q_f", self.n, definite=False)
        ref = np.zeros(self.n) if self.x_ref is None else np.asarray(self.x_ref)
        self.x_ref = _matrix(ref, "x_ref", (self.n,) if ref.ndim == 1 else (ref.shape[0], self.n))

    def reference(self, horizon: int, start: int = 0) -> np.ndarray:
        """The reference rows ``r_start .. r_{start+horizon}``, shape ``(horizon + 1, n)``."""
        if self.x_ref.ndim == 1:
            return np.tile(self.x_ref, (horizon + 1, 1))
        rows = np.minimum(np.arange(start, start + horizon + 1), self.x_ref.shape[0] - 1)
        return self.x_ref[rows]

    def window(self, start: int, horizon: int) -> QuadraticCost:
        """The same cost on the reference seen from time ``start`` (for receding horizons)."""
        return QuadraticCost(self.Q, self.R, self.Q_f, self.reference(horizon, start))

    def total(self, X: np.ndarray, U: np.ndarray) -> float:
        """``J`` of states ``X (T+1, n)`` and controls ``U (T, m)``."""
        T = U.shape[0]
        E = X - self.reference(T)
        stage = np.einsum("ti,ij,tj->", E[:-1], self.Q, E[:-1]) + np.einsum("ti,ij,tj->", U, self.R, U)
        return float(stage + E[-1] @ self.Q_f @ E[-1])


@dataclass
class LQRSolution:
    """Gains ``K (T, m, n)``, ``k (T, m)`` of ``u_t = K_t x + k_t`` and the value ``xᵀS_t x + 2s_tᵀx + σ_t``."""

    K: np.ndarray
    k: np.ndarray
    S: np.ndarray
    s: np.ndarray
    sigma: np.ndarray

    def cost_to_go(self, x: Any, t: int = 0) -> float:
        """``V_t(x)``: the optimal cost from state ``x`` at time ``t``."""
        x = _matrix(x, "x", (self.S.shape[1],))
        return float(x @ self.S[t] @ x + 2 * self.s[t] @ x + self.sigma[t])

    def control(self, x: Any, t: int) -> np.ndarray:
        """``u_t = K_t x + k_t``."""
        return self.K[t] @ np.asarray(x, dtype=float) + self.k[t]


def lqr(A: Any, B: Any, cost: QuadraticCost, horizon: int, c: Any = None) -> LQRSolution:
    """Finite-horizon LQR for ``x' = A_t x + B_t u + c_t`` by the backward Riccati recursion (see the module).

    ``A`` is ``(n, n)`` or ``(T, n, n)``, ``B`` is ``(n, m)`` or ``(T, n, m)``, ``c`` is ``None``,
    ``(n,)`` or ``(T, n)``.
    """
    T = check_count(horizon, "horizon", optional=False)
    n, m = cost.n, cost.m
    A = _per_step(A, "A", T, (n, n))
    B = _per_step(B, "B", T, (n, m))
    c = _per_step(np.zeros(n) if c is None else c, "c", T, (n,))
    r = cost.reference(T)
    K, k = np.zeros((T, m, n)), np.zeros((T, m))
    S, s, sigma = np.zeros((T + 1, n, n)), np.zeros((T + 1, n)), np.zeros(T + 1)
    S[T], s[T], sigma[T] = cost.Q_f, -cost.Q_f @ r[T], r[T] @ cost.Q_f @ r[T]
    for t in range(T - 1, -1, -1):
        Sn, sn = S[t + 1], s[t + 1]
        w = Sn @ c[t] + sn
        H = cost.R + B[t].T @ Sn @ B[t]
        G = B[t].T @ Sn @ A[t]
        h = B[t].T @ w
        K[t] = -np.linalg.solve(H, G)
        k[t] = -np.linalg.solve(H, h)
        St = cost.Q + A[t].T @ Sn @ A[t] + G.T @ K[t]
        S[t] = 0.5 * (St + St.T)
        s[t] = -cost.Q @ r[t] + A[t].T @ w + G.T @ k[t]
        sigma[t] = r[t] @ cost.Q @ r[t] + c[t] @ Sn @ c[t] + 2 * sn @ c[t] + sigma[t + 1] + h @ k[t]
    return LQRSolution(K, k, S, s, sigma)


def rollout(dynamics: Callable[[np.ndarray, np.ndarray], np.ndarray], x0: Any,
            policy: Callable[[np.ndarray, int], np.ndarray], horizon: int,
            u_min: Any = None, u_max: Any = None) -> tuple[np.ndarray, np.ndarray]:
    """States ``(T+1, n)`` and controls ``(T, m)`` of ``u_t = clip(policy(x_t, t), u_min, u_max)``,
    ``x_{t+1} = dynamics(x_t[None], u_t[None])[0]``."""
    T = check_count(horizon, "horizon", optional=False)
    x = np.asarray(x0, dtype=float).ravel()
    X, U = [x], []
    for t in range(T):
        u = np.asarray(policy(x, t), dtype=float)
        if u_min is not None or u_max is not None:
            u = np.clip(u, u_min, u_max)
        x = np.asarray(dynamics(x[None], u[None]), dtype=float)[0]
        X.append(x)
        U.append(u)
    return np.array(X), np.array(U)


def box_qp(H: np.ndarray, g: np.ndarray, lower: np.ndarray, upper: np.ndarray, x0: np.ndarray | None = None,
           max_iter: int = 100, tol: float = 1e-10) -> tuple[np.ndarray, np.ndarray]:
    """``argmin ½xᵀHx + gᵀx`` s.t. ``lower ≤ x ≤ upper`` by projected Newton (Tassa, Mansard & Todorov 2014).

    Each iteration takes the Newton step on the free entries (those not at a bound with the
    gradient pushing outwards) and an Armijo backtracking line search along its projection.

    ``H`` must be positive definite.  Returns the minimiser and the mask of free (unclamped) entries.
    """
    x = np.clip(np.zeros_like(g) if x0 is None else x0, lower, upper)

    def value(z):
        return 0.5 * z @ H @ z + g @ z

    free = np.ones(g.size, dtype=bool)
    for _ in range(max_iter):
        grad = g + H @ x
        clamped = ((x <= lower) & (grad > 0)) | ((x >= upper) & (grad < 0))
        free = ~clamped
        if not free.any() or np.linalg.norm(grad[free]) < tol:
            break
        search = np.zeros_like(x)
        rhs = g[free] + H[np.ix_(free, clamped)] @ x[clamped]
        search[free] = -np.linalg.solve(H[np.ix_(free, free)], rhs) - x[free]
        slope = search @ grad
        if slope >= -tol * tol:
            break
        step, old = 1.0, value(x)
        while step > 1e-12:
            trial = np.clip(x + step * search, lower, upper)
            if value(trial) - old <= 0.1 * step * slope:
                break
            step *= 0.6
        else:
            break
        x = trial
    grad = g + H @ x
    free = ~(((x <= lower) & (grad > 0)) | ((x >= upper) & (grad < 0)))
    return x, free


@declare_fields()
@dataclass
class ILQRConfig:
    """Settings of :func:`ilqr` (regularisation schedule and step sizes of Tassa, Erez & Todorov 2012,
    except ``mu_init = 0``, so that a linear-quadratic problem is solved by the first, unregularised step)."""

    max_iter: int = 100
    tol: float = 1e-9
    mu_init: float = 0.0
    mu_min: float = 1e-6
    mu_max: float = 1e10
    mu_factor: float = 1.6
    alphas: tuple[float, ...] = tuple(10.0 ** np.linspace(0, -3, 11))
    accept: float = 1e-4
    derivatives: str = "fd"
    fd_eps: float = 1e-6

    def __post_init__(self) -> None:
        self.max_iter = check_count(self.max_iter, "max_iter", optional=False)
        for name in ("tol", "mu_min", "mu_max", "fd_eps"):
            setattr(self, name, check_positive(getattr(self, name), name))
        self.mu_init = check_positive(self.mu_init, "mu_init", allow_zero=True)
        self.mu_factor = check(self.mu_factor, real(gt=1), "mu_factor")
        if len(self.alphas) == 0 or not all(0 < a <= 1 for a in self.alphas):
            raise ValueError(f"alphas must be step sizes in (0, 1], got {self.alphas!r}")
        if self.derivatives not in ("fd", "autograd"):
            raise ValueError(f"derivatives must be 'fd' or 'autograd', got {self.derivatives!r}")


@dataclass
class ILQRResult:
    """The optimised trajectory ``X (T+1, n)``, ``U (T, m)``, its feedback gains ``K (T, m, n)``,
    its cost, the cost after each iteration (``costs[0]``: the initial controls) and ``converged``."""

    X: np.ndarray
    U: np.ndarray
    K: np.ndarray
    cost: float
    costs: list[float]
    converged: bool


def jacobians(dynamics: Callable, X: np.ndarray, U: np.ndarray, method: str = "fd",
              eps: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """``f_x (T, n, n)`` and ``f_u (T, n, m)`` of a batched ``dynamics(X (N, n), U (N, m)) -> (N, n)``.

    ``"fd"``: central differences ``(f(z + h e_j) − f(z − h e_j)) / 2h`` with ``h = eps·max(1, |z_j|)``,
    every step and direction in one call.  ``"autograd"``: ``dynamics`` takes and returns torch
    tensors and ``torch.func.jacrev`` differentiates it.
    """
    if method not in ("fd", "autograd"):
        raise ValueError(f"method must be 'fd' or 'autograd', got {method!r}")
    T, n, m = U.shape[0], X.shape[1], U.shape[1]
    if method == "autograd":
        import torch

        def one(x, u):
            return dynamics(x[None], u[None])[0]

        jx, ju = torch.func.vmap(torch.func.jacrev(one, argnums=(0, 1)))(
            torch.as_tensor(X[:T], dtype=torch.float64), torch.as_tensor(U, dtype=torch.float64))
        return jx.detach().numpy(), ju.detach().numpy()
    Z = np.concatenate([X[:T], U], axis=1)                              # (T, n + m)
    h = eps * np.maximum(1.0, np.abs(Z))                                # (T, n + m)
    P = np.repeat(Z[:, None, :], 2 * (n + m), axis=1)                  # (T, 2(n + m), n + m)
    j = np.arange(n + m)
    P[:, j, j] += h
    P[:, n + m + j, j] -= h
    F = np.asarray(dynamics(P[..., :n].reshape(-1, n), P[..., n:].reshape(-1, m)), dtype=float)
    F = F.reshape(T, 2 * (n + m), n)
    J = (F[:, :n + m] - F[:, n + m:]) / (2 * h[:, :, None])             # (T, n + m, n): d f / d z_j
    J = J.transpose(0, 2, 1)
    return J[:, :, :n], J[:, :, n:]


def _limits(u_min: Any, u_max: Any, m: int) -> tuple[np.ndarray, np.ndarray]:
    lo = np.full(m, -np.inf) if u_min is None else np.broadcast_to(np.asarray(u_min, dtype=float), (m,)).copy()
    hi = np.full(m, np.inf) if u_max is None else np.broadcast_to(np.asarray(u_max, dtype=float), (m,)).copy()
    if np.any(np.isnan(lo)) or np.any(np.isnan(hi)) or np.any(lo > hi):
        raise ValueError(f"u_min must be ≤ u_max, got {u_min!r} and {u_max!r}")
    return lo, hi


def _forward(dynamics, cost, x0, X, U, K, k, alpha, lo, hi):
    Xn, Un = np.empty_like(X), np.empty_like(U)
    Xn[0] = x0
    for t in range(U.shape[0]):
        Un[t] = np.clip(U[t] + alpha * k[t] + K[t] @ (Xn[t] - X[t]), lo, hi)
        Xn[t + 1] = np.asarray(dynamics(Xn[t][None], Un[t][None]), dtype=float)[0]
    return Xn, Un, cost.total(Xn, Un)


def _backward(fx, fu, cost, X, U, mu, k_prev, lo, hi):
    """One regularised backward pass; ``None`` when a ``Q̃_uu`` is not positive definite."""
    T, n = fu.shape[0], fx.shape[1]
    m = U.shape[1]
    ref = cost.reference(T)
    limited = np.isfinite(lo).any() or np.isfinite(hi).any()
    Vx, Vxx = 2 * cost.Q_f @ (X[T] - ref[T]), 2 * cost.Q_f
    K, k = np.zeros((T, m, n)), np.zeros((T, m))
    dV = np.zeros(2)
    for t in range(T - 1, -1, -1):
        A, B = fx[t], fu[t]
        Qx = 2 * cost.Q @ (X[t] - ref[t]) + A.T @ Vx
        Qu = 2 * cost.R @ U[t] + B.T @ Vx
        Qxx = 2 * cost.Q + A.T @ Vxx @ A
        Quu = 2 * cost.R + B.T @ Vxx @ B
        Qux = B.T @ Vxx @ A
        Vreg = Vxx + mu * np.eye(n)
        Quu_r = 2 * cost.R + B.T @ Vreg @ B
        Qux_r = B.T @ Vreg @ A
        Quu_r = 0.5 * (Quu_r + Quu_r.T)
        if np.linalg.eigvalsh(Quu_r).min() <= 0:
            return None
        if limited:
            k[t], free = box_qp(Quu_r, Qu, lo - U[t], hi - U[t], k_prev[t])
            if free.any():
                K[t][free] = -np.linalg.solve(Quu_r[np.ix_(free, free)], Qux_r[free])
        else:
            k[t] = -np.linalg.solve(Quu_r, Qu)
            K[t] = -np.linalg.solve(Quu_r, Qux_r)
        dV += np.array([k[t] @ Qu, 0.5 * k[t] @ Quu @ k[t]])
        Vx = Qx + K[t].T @ Quu @ k[t] + K[t].T @ Qu + Qux.T @ k[t]
        Vxx = Qxx + K[t].T @ Quu @ K[t] + K[t].T @ Qux + Qux.T @ K[t]
        Vxx = 0.5 * (Vxx + Vxx.T)
    return K, k, dV


def ilqr(dynamics: Callable, cost: QuadraticCost, x0: Any, U0: Any, u_min: Any = None, u_max: Any = None,
         config: ILQRConfig | None = None) -> ILQRResult:
    """Control-limited iLQR from ``x0`` with initial controls ``U0 (T, m)`` (see the module for the method).

    ``dynamics(X (N, n), U (N, m)) -> (N, n)`` must be batched over rows (numpy; torch tensors
    too with ``config.derivatives = "autograd"``).  Stops, ``converged``, when the expected or an
    accepted reduction of ``J`` is below ``tol·(1 + |J|)``; unconverged when ``μ`` exceeds
    ``mu_max`` or after ``max_iter`` iterations.
    """
    cfg = ILQRConfig() if config is None else config
    x0 = _matrix(x0, "x0", (cost.n,))
    U0 = np.asarray(U0)
    if U0.ndim != 2 or U0.shape[0] < 1:
        raise ValueError(f"U0 must have shape (T, {cost.m}) with T ≥ 1, got {U0.shape}")
    U = _matrix(U0, "U0", (U0.shape[0], cost.m))
    lo, hi = _limits(u_min, u_max, cost.m)
    U = np.clip(U, lo, hi)
    X, _, J = _forward(dynamics, cost, x0, np.zeros((U.shape[0] + 1, cost.n)), U,
                       np.zeros((U.shape[0], cost.m, cost.n)), np.zeros_like(U), 0.0, lo, hi)
    mu, delta = cfg.mu_init, 1.0
    K, k = np.zeros((U.shape[0], cost.m, cost.n)), np.zeros_like(U)
    costs, converged = [J], False
    for _ in range(cfg.max_iter):
        fx, fu = jacobians(dynamics, X, U, cfg.derivatives, cfg.fd_eps)
        accepted = False
        while not accepted:
            back = _backward(fx, fu, cost, X, U, mu, k, lo, hi)
            if back is not None:
                Kn, kn, dV = back
                for alpha in cfg.alphas:
                    Xn, Un, Jn = _forward(dynamics, cost, x0, X, U, Kn, kn, alpha, lo, hi)
                    expected = -(alpha * dV[0] + alpha ** 2 * dV[1])
                    if expected <= cfg.tol * (1 + abs(J)):
                        converged = True
                        break
                    if (J - Jn) / expected > cfg.accept:
                        accepted = True
                        break
                if converged:
                    K = Kn
                    break
            if not accepted:
                delta = max(cfg.mu_factor, delta * cfg.mu_factor)
                mu = max(cfg.mu_min, mu * delta)
                if mu > cfg.mu_max:
                    break
        if not accepted:
            break
        delta = min(1.0 / cfg.mu_factor, delta / cfg.mu_factor)
        mu = mu * delta if mu * delta > cfg.mu_min else 0.0
        improvement = J - Jn
        X, U, J, K, k = Xn, Un, Jn, Kn, kn
        costs.append(J)
        if improvement < cfg.tol * (1 + abs(J)):
            converged = True
            break
    return ILQRResult(X, U, K, J, costs, converged)


@declare_fields()
@dataclass
class MPCConfig:
    """Receding-horizon settings of :class:`MPC`.

    Plan ``horizon`` steps, replan every ``replan_every`` steps, each plan by at most ``iterations``
    iLQR iterations; act with the plan's feedback gains if ``feedback``.  ``warm_start``: a replan
    starts from the previous plan shifted by the steps taken since it was made, padded with its last
    control (``False``: from the initial guess of the first plan, every time).  ``deadline``: every
    plan ends at time ``horizon``, so the plan made at time ``t`` spans ``max(horizon − t, min_horizon)``
    steps (``False``: always ``horizon``; ``min_horizon`` unused); then ``replan_every`` must be
    ``≤ min_horizon``.
    """

    horizon: int = 30
    replan_every: int = 1
    iterations: int = 20
    feedback: bool = True
    warm_start: bool = True
    deadline: bool = False
    min_horizon: int = 1

    def __post_init__(self) -> None:
        self.horizon = check_count(self.horizon, "horizon", optional=False)
        self.replan_every = check_count(self.replan_every, "replan_every", optional=False)
        self.iterations = check_count(self.iterations, "iterations", optional=False)
        self.min_horizon = check_count(self.min_horizon, "min_horizon", optional=False)
        for name in ("feedback", "warm_start", "deadline"):
            if not isinstance(getattr(self, name), bool):
                raise TypeError(f"{name} must be a bool, got {getattr(self, name)!r}")
        if self.replan_every > self.horizon:
            raise ValueError(f"replan_every must be ≤ horizon ({self.horizon}), got {self.replan_every}")
        if self.min_horizon > self.horizon:
            raise ValueError(f"min_horizon must be ≤ horizon ({self.horizon}), got {self.min_horizon}")
        if self.deadline and self.replan_every > self.min_horizon:
            raise ValueError(f"replan_every must be ≤ min_horizon ({self.min_horizon}) with a deadline, "
                             f"got {self.replan_every}")


class MPC:
    """A skill (``reset(obs)``, ``act(obs)``) that tracks ``cost`` by receding-horizon iLQR on ``dynamics``.

    Time ``t`` counts ``act`` calls since ``reset``; the plan made at time ``t`` minimises the cost
    window ``cost.window(t, H_t)`` over :meth:`plan_horizon` ``H_t`` steps, from
    :meth:`initial_controls`.  Between replans the action is ``clip(u_i + K_i(obs − x_i), u_min, u_max)``
    along the plan (``K_i = 0`` without ``feedback``).  The first plan starts from zero controls, or,
    given ``initial_policy(x, t) -> u (m,)``, from the controls of its clipped rollout on ``dynamics``
    from the observed state.
    """

    def __init__(self, dynamics: Callable, cost: QuadraticCost, u_min: Any = None, u_max: Any = None,
                 config: MPCConfig | None = None, ilqr_config: ILQRConfig | None = None,
                 initial_policy: Callable[[np.ndarray, int], Any] | None = None):
        if not callable(dynamics):
            raise TypeError(f"dynamics must be callable, got {dynamics!r}")
        if initial_policy is not None and not callable(initial_policy):
            raise TypeError(f"initial_policy must be callable or None, got {initial_policy!r}")
        self.dynamics, self.cost, self.initial_policy = dynamics, cost, initial_policy
        self.lo, self.hi = _limits(u_min, u_max, cost.m)
        self.config = MPCConfig() if config is None else config
        base = ILQRConfig() if ilqr_config is None else ilqr_config
        self.ilqr_config = replace(base, max_iter=self.config.iterations)
        self.reset()

    def reset(self, obs: Any = None) -> None:
        """Forget the plan (the next ``act`` plans from the initial guess) and restart time."""
        self.t, self.age, self.plan = 0, 0, None

    def plan_horizon(self) -> int:
        """``H_t`` of a plan made now: ``horizon``, or ``max(horizon − t, min_horizon)`` with a deadline."""
        cfg = self.config
        return max(cfg.horizon - self.t, cfg.min_horizon) if cfg.deadline else cfg.horizon

    def initial_controls(self, x: Any) -> np.ndarray:
        """iLQR's initial controls ``(H_t, m)`` for a plan made now from state ``x``.

        Warm start: the previous plan's controls from index ``age`` (the steps taken since it was
        made) on, padded with its last control and cut to ``H_t`` rows.  Otherwise (first plan, or
        ``warm_start = False``) zeros, or the rollout of ``initial_policy``, clipped to the limits.
        """
        H = self.plan_horizon()
        if self.plan is None or not self.config.warm_start:
            if self.initial_policy is None:
                return np.clip(np.zeros((H, self.cost.m)), self.lo, self.hi)
            x = _matrix(x, "x", (self.cost.n,))
            return rollout(self.dynamics, x, self.initial_policy, H, self.lo, self.hi)[1]
        U = self.plan.U
        rest = U[self.age:]
        return np.concatenate([rest, np.repeat(U[-1:], max(0, H - len(rest)), axis=0)])[:H]

    def act(self, obs: Any) -> np.ndarray:
        """The control for state ``obs`` at the current time; replans when the plan is ``replan_every`` old."""
        x = _matrix(obs, "obs", (self.cost.n,))
        if self.plan is None or self.age >= self.config.replan_every:
            U0 = self.initial_controls(x)
            self.plan = ilqr(self.dynamics, self.cost.window(self.t, len(U0)), x, U0, self.lo, self.hi,
                             self.ilqr_config)
            self.age = 0
        i = self.age
        u = self.plan.U[i] + (self.plan.K[i] @ (x - self.plan.X[i]) if self.config.feedback else 0.0)
        self.t += 1
        self.age += 1
        return np.clip(u, self.lo, self.hi)
