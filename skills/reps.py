"""Relative entropy policy search (REPS): episodic as an ask/tell optimiser, step-based on a tabular model.

Episodic REPS (Peters, Mülling & Altün 2010, "Relative Entropy Policy Search";
Deisenroth, Neumann & Peters 2013, "A Survey on Policy Search for Robotics", §2.4.2)
keeps a Gaussian search distribution ``N(μ, Σ)`` over the parameters and, after each
population of ``N`` samples ``x_i`` with returns ``R_i``, solves

    max_p  Σ_i p_i R_i   subject to   KL(p ‖ q) = Σ_i p_i log(N p_i) ≤ ε,   Σ_i p_i = 1,

against the uniform sample distribution ``q_i = 1/N``.  The solution is
``p_i = w_i ∝ exp((R_i − max R)/η)``, the temperature ``η > 0`` minimising the convex dual

    g(η) = η ε + max R + η log( (1/N) Σ_i exp((R_i − max R)/η) ),

whose derivative is

    g'(η) = ε + log( (1/N) Σ_i exp((R_i − max R)/η) ) − Σ_i w_i (R_i − max R) / η

(subtracting ``max R`` leaves ``g`` unchanged and keeps the exponentials in range).  At a
stationary point ``g'(η) = 0`` the KL of the weights to the uniform distribution is exactly
``ε``, and ``g(η*) = Σ_i w_i R_i`` (strong duality).  When ``ε ≥ log(N/k)`` (``k`` the number
of samples tied at the maximum) the bound cannot bind, ``g' > 0`` throughout and the
minimiser sits on the lower bound of ``η`` (greedy weights).  The new search distribution
is the weighted maximum-likelihood fit

    μ ← Σ_i w_i x_i,     Σ ← Σ_i w_i (x_i − μ)(x_i − μ)ᵀ / Z + λ (tr Σ_old / d) I,

with ``Z = 1 − Σ_i w_i²`` (``unbiased=True``: the bias correction ``((Σw)² − Σw²)/Σw`` of a
weighted sample covariance, at ``Σw = 1``; ``Z = 1`` is the plain ML estimate) and a small
regulariser ``λ = reg`` relative to the previous covariance ``Σ_old``, which keeps ``Σ``
positive definite even when the weights put all their mass on one sample
(``diagonal=True`` keeps only the diagonal of the weighted scatter).  ``memory = k`` pools
the samples of the last ``k`` populations into each update (sample reuse, without
importance weights), as e.g. bolero's ``REPSOptimizer`` does with its sliding window.

The weighted ML fit can shrink ``Σ`` before the mean reaches the optimum when the
population is small: on a 5-D convex quadratic it stalls for ``N = 20``
and converges for ``N = 100`` (see ``tests/test_reps.py``).

The optimiser minimises like every :class:`skills.optimizers.Optimizer`: ``tell(X, f)``
takes costs ``f`` and uses the returns ``R = −f``; non-finite costs get weight zero.

Step-based REPS (Peters, Mülling & Altün 2010) on a known tabular model — :func:`step_reps`,
:func:`step_reps_dual` — bounds the KL between successive *state-action* distributions
subject to stationarity, with a value function ``V`` as the multiplier of the stationarity
constraints; :func:`reset_chain` turns an episodic task (e.g. ``worlds.grid.GridWorld``'s
``P``, ``terminal``, ``start``) into the recurrent chain whose average reward it maximises.
It uses exact expectations under the model, not sampled transitions.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from scipy.optimize import minimize as scipy_minimize

from worlds.validation import LIMITS, declare, flag, integer, optional, real

from .optimizers import Optimizer

ETA_RANGE = (1e-8, 1e8)
"""Bounds of ``η`` relative to the spread ``max R − min R`` of the returns."""


def _epsilon(epsilon) -> float:
    try:
        eps = float(epsilon)
    except (TypeError, ValueError):
        raise TypeError(f"epsilon must be a real number, got {epsilon!r}") from None
    if not (eps > 0 and math.isfinite(eps)):
        raise ValueError(f"epsilon must be positive and finite, got {epsilon!r}")
    return eps


def _eta(eta) -> float:
    try:
        value = float(eta)
    except (TypeError, ValueError):
        raise TypeError(f"eta must be a real number, got {eta!r}") from None
    if not value > 0 or math.isnan(value):
        raise ValueError(f"eta must be positive, got {eta!r}")
    return value


def _returns(returns) -> np.ndarray:
    R = np.asarray(returns, dtype=float)
    if R.ndim != 1 or R.size < 2:
        raise ValueError(f"returns must be a vector of at least 2 values, got shape {R.shape}")
    if not np.all(np.isfinite(R)):
        raise ValueError(f"returns must be finite, got {R!r}")
    return R


def reps_weights(returns: ArrayLike, eta: float) -> np.ndarray:
    """The REPS sample weights ``w_i = exp((R_i − max R)/η) / Σ_j exp((R_j − max R)/η)`` (sum to 1).

    ``eta = inf`` gives the uniform weights ``1/N``.
    """
    R, eta = _returns(returns), _eta(eta)
    z = np.exp((R - R.max()) / eta)
    return z / z.sum()


def reps_dual(eta: float, returns: ArrayLike, epsilon: float) -> tuple[float, float]:
    """The episodic REPS dual and its derivative, ``(g(η), g'(η))``.

    ``g(η) = η ε + max R + η log((1/N) Σ_i exp((R_i − max R)/η))`` and
    ``g'(η) = ε + log((1/N) Σ_i exp((R_i − max R)/η)) − Σ_i w_i (R_i − max R)/η``
    (Deisenroth, Neumann & Peters 2013, "A Survey on Policy Search for Robotics", §2.4.2).
    """
    R, eta, eps = _returns(returns), _eta(eta), _epsilon(epsilon)
    if not math.isfinite(eta):
        raise ValueError(f"eta must be finite for the dual, got {eta!r}")
    a = R - R.max()
    z = np.exp(a / eta)
    log_mean = math.log(z.mean())
    w = z / z.sum()
    g = eta * eps + R.max() + eta * log_mean
    dg = eps + log_mean - float(w @ a) / eta
    return float(g), float(dg)


def kl_to_uniform(weights: ArrayLike) -> float:
    """``KL(p ‖ q) = Σ_i p_i log(N p_i)`` of the weights ``p`` to the uniform ``q_i = 1/N`` (``0 log 0 = 0``)."""
    p = np.asarray(weights, dtype=float)
    if p.ndim != 1 or p.size < 1 or np.any(p < 0) or not np.isclose(p.sum(), 1.0):
        raise ValueError(f"weights must be a non-negative vector summing to 1, got {weights!r}")
    nz = p > 0
    return float(np.sum(p[nz] * np.log(p.size * p[nz])))


def reps_temperature(returns: ArrayLike, epsilon: float) -> float:
    """The temperature ``η`` minimising :func:`reps_dual` over ``η ∈ s·[1e-8, 1e8]``, ``s = max R − min R``.

    Solved by L-BFGS-B on ``t = log η`` with the analytic gradient ``dg/dt = η g'(η)``.
    Equal returns give ``η = inf`` (every weighting is uniform).
    """
    R, eps = _returns(returns), _epsilon(epsilon)
    spread = float(R.max() - R.min())
    if spread == 0.0:
        return math.inf
    lo, hi = math.log(ETA_RANGE[0] * spread), math.log(ETA_RANGE[1] * spread)

    def dual(t):
        eta = math.exp(float(t[0]))
        g, dg = reps_dual(eta, R, eps)
        return g / spread, np.array([eta * dg / spread])

    res = scipy_minimize(dual, np.array([math.log(spread)]), jac=True, method="L-BFGS-B",
                         bounds=[(lo, hi)], options={"ftol": 1e-15, "gtol": 1e-12, "maxiter": 500})
    return math.exp(float(res.x[0]))


class REPS(Optimizer):
    """Episodic REPS: sample ``x_i ~ N(μ, Σ)``, weight by ``exp(R_i/η)`` under ``KL ≤ ε``, refit ``μ, Σ``.

    ``sigma`` (scalar or per-parameter) sets ``Σ₀ = diag(sigma²)``; ``popsize`` samples per
    ask (default ``max(10, 2(d + 1))``, enough for a full-rank weighted covariance);
    ``epsilon`` the KL bound; ``memory`` the number of past populations pooled per update;
    ``diagonal=True`` fits a diagonal ``Σ``; ``unbiased`` divides the weighted scatter by
    ``1 − Σ w_i²``; ``reg`` the relative regulariser ``λ`` of the covariance (see the module
    docstring).  After each ``tell``,
    ``eta``, ``weights`` and ``kl`` hold the temperature, the sample weights and their KL
    to the uniform distribution over the samples with finite costs (the others weigh 0).
    """

    @declare(popsize=optional(integer(ge=2, le=LIMITS["size"])), memory=integer(ge=1, le=1024), diagonal=flag(),
             unbiased=flag(), reg=real(ge=0), seed=optional(integer(ge=0)))
    def __init__(self, x0: ArrayLike, sigma: ArrayLike = 1.0, popsize: int | None = None, epsilon: float = 0.5,
                 memory: int = 1, diagonal: bool = False, unbiased: bool = True, reg: float = 1e-8,
                 seed: int | None = None):
        super().__init__(x0, seed)
        s = np.broadcast_to(np.asarray(sigma, dtype=float), (self.dim,)).copy()
        if not np.all(np.isfinite(s)) or np.any(s <= 0):
            raise ValueError(f"sigma must be positive and finite, got {sigma!r}")
        self.popsize = max(10, 2 * (self.dim + 1)) if popsize is None else popsize
        if isinstance(self.popsize, bool) or not isinstance(self.popsize, (int, np.integer)) or self.popsize < 2:
            raise ValueError(f"popsize must be an integer ≥ 2, got {popsize!r}")
        self.popsize = int(self.popsize)
        self.epsilon = _epsilon(epsilon)
        if not isinstance(reg, (int, float, np.floating, np.integer)) or not (reg >= 0 and math.isfinite(reg)):
            raise ValueError(f"reg must be non-negative and finite, got {reg!r}")
        if isinstance(memory, bool) or not isinstance(memory, (int, np.integer)) or memory < 1:
            raise ValueError(f"memory must be an integer ≥ 1, got {memory!r}")
        self.memory, self.diagonal, self.unbiased, self.reg = int(memory), bool(diagonal), bool(unbiased), float(reg)
        self.samples: list[tuple[np.ndarray, np.ndarray]] = []
        self._mean = self.x0.copy()
        self.cov = np.diag(s ** 2)
        self.eta = math.inf
        self.weights = np.full(self.popsize, 1.0 / self.popsize)
        self.kl = 0.0

    @property
    def mean(self) -> np.ndarray:
        return self._mean.copy()

    def ask(self) -> np.ndarray:
        """``popsize`` samples ``x_i = μ + L y_i``, ``L Lᵀ = Σ``, ``y_i ~ N(0, I)``."""
        L = np.linalg.cholesky(self.cov)
        return self._mean + self.rng.standard_normal((self.popsize, self.dim)) @ L.T

    def tell(self, X: ArrayLike, f: ArrayLike) -> None:
        """Update with costs ``f`` (returns ``R = −f``) of the population ``X (N, d)``, ``N ≥ 2``."""
        X = np.asarray(X, dtype=float)
        if X.ndim != 2 or X.shape[1] != self.dim:
            raise ValueError(f"X must have shape (N, {self.dim}), got {X.shape}")
        if X.shape[0] < 2:
            raise ValueError(f"X must hold a population of at least 2, got {X.shape[0]}")
        super().tell(X, f)

    def _update(self, X: np.ndarray, f: np.ndarray) -> None:
        self.samples = [*self.samples, (X.copy(), f.copy())][-self.memory:]
        X = np.vstack([x for x, _ in self.samples])
        f = np.concatenate([v for _, v in self.samples])
        finite = np.isfinite(f)
        if finite.sum() < 2:
            return
        R = -f[finite]
        self.eta = reps_temperature(R, self.epsilon)
        w = np.zeros(X.shape[0])
        w[finite] = reps_weights(R, self.eta)
        self.weights, self.kl = w, kl_to_uniform(w[finite])
        mu = w @ X
        D = X - mu
        cov = (w[:, None] * D).T @ D
        if self.unbiased:
            cov /= max(1.0 - float(w @ w), 1e-12)
        if self.diagonal:
            cov = np.diag(np.diag(cov))
        self.cov = cov + self.reg * (np.trace(self.cov) / self.dim) * np.eye(self.dim)
        self._mean = mu

    def stop(self) -> bool:
        """The search distribution has collapsed: every standard deviation ≤ 1e-12 × max(|μ|, 1)."""
        return bool(np.all(np.sqrt(np.diag(self.cov)) <= 1e-12 * np.maximum(np.abs(self._mean), 1.0)))


# --------------------------------------------------------------------------- step-based REPS
def _transitions(P) -> np.ndarray:
    P = np.asarray(P, dtype=float)
    if P.ndim != 3 or P.shape[0] != P.shape[2]:
        raise ValueError(f"P must have shape (n, A, n), got {P.shape}")
    if not (np.all(np.isfinite(P)) and np.all(P >= 0) and np.allclose(P.sum(axis=2), 1.0)):
        raise ValueError("P must hold transition probabilities: non-negative rows P[s, a, :] summing to 1")
    return P


def _model(P, R) -> tuple[np.ndarray, np.ndarray]:
    P, R = _transitions(P), np.asarray(R, dtype=float)
    if R.shape != P.shape[:2]:
        raise ValueError(f"R must have shape {P.shape[:2]} (that of P[:, :, 0]), got {R.shape}")
    if not np.all(np.isfinite(R)):
        raise ValueError(f"R must be finite, got {R!r}")
    return P, R


def _policy(policy, shape: tuple[int, int]) -> np.ndarray:
    pi = np.asarray(policy, dtype=float)
    if pi.shape != shape or np.any(pi < 0) or not np.allclose(pi.sum(axis=1), 1.0):
        raise ValueError(f"policy must be an (n, A) = {shape} array of rows of probabilities, got shape {pi.shape}")
    return pi


def reset_chain(P: ArrayLike, terminal: ArrayLike, start: int) -> np.ndarray:
    """``P`` with every terminal state's rows sent to ``start``: the episodic task as a recurrent chain.

    Its average reward is the episodic return per step, ``ρ = E[return] / E[steps + 1]``
    (one extra step per episode for the reset).
    """
    P = np.array(P, dtype=float)
    done = np.asarray(terminal, dtype=bool)
    if done.shape != (P.shape[0],):
        raise ValueError(f"terminal must have shape ({P.shape[0]},), got {done.shape}")
    if isinstance(start, bool) or not isinstance(start, (int, np.integer)) or not 0 <= start < P.shape[0]:
        raise ValueError(f"start must be a state index in [0, {P.shape[0]}), got {start!r}")
    P[done] = 0.0
    P[done, :, start] = 1.0
    return P


def stationary_distribution(P: ArrayLike, policy: ArrayLike) -> np.ndarray:
    """The state distribution ``μ = μ P_π``, ``Σ μ = 1``, of a unichain, ``P_π[s, s'] = Σ_a π(a|s) P[s, a, s']``."""
    P = _transitions(P)
    pi = _policy(policy, P.shape[:2])
    n = P.shape[0]
    P_pi = np.einsum("sa,sat->st", pi, P)
    A = np.vstack([P_pi.T - np.eye(n), np.ones((1, n))])
    mu = np.linalg.lstsq(A, np.concatenate([np.zeros(n), [1.0]]), rcond=None)[0]
    return np.clip(mu, 0.0, None) / np.clip(mu, 0.0, None).sum()


def average_reward(P: ArrayLike, R: ArrayLike, policy: ArrayLike) -> float:
    """``ρ(π) = Σ_s μ(s) Σ_a π(a|s) R(s, a)`` with ``μ`` the stationary distribution."""
    P, R = _model(P, R)
    pi = _policy(policy, R.shape)
    return float(np.sum(stationary_distribution(P, pi)[:, None] * pi * R))


def step_reps_dual(eta: float, V: ArrayLike, q: ArrayLike, R: ArrayLike, P: ArrayLike,
                   epsilon: float) -> tuple[float, float, np.ndarray]:
    """The step-based REPS dual with tabular features and its gradient, ``(g, ∂g/∂η, ∂g/∂V)``.

    Peters, Mülling & Altün (2010), "Relative Entropy Policy Search", with one-hot state
    features and exact expectations under the model: for the state-action distribution
    ``q(s, a)`` of the current policy and the Bellman error
    ``δ(s, a) = R(s, a) + Σ_s' P(s'|s, a) V(s') − V(s)``,

        g(η, V) = η ε + η log Σ_{s,a} q(s, a) exp(δ(s, a)/η),
        ∂g/∂η   = ε + log Σ q exp(δ/η) − Σ p δ / η,
        ∂g/∂V   = Σ_{s,a} p(s, a) (P(·|s, a) − 1[s = ·]),

    with ``p ∝ q exp(δ/η)`` (computed after subtracting ``max δ``).
    """
    P, R = _model(P, R)
    q = np.asarray(q, dtype=float)
    V = np.asarray(V, dtype=float)
    if q.shape != R.shape or np.any(q < 0) or not np.isclose(q.sum(), 1.0):
        raise ValueError(f"q must be a distribution of shape {R.shape}, got shape {q.shape}")
    if V.shape != (P.shape[0],) or not np.all(np.isfinite(V)):
        raise ValueError(f"V must be a finite vector of shape ({P.shape[0]},), got shape {V.shape}")
    eta, eps = _eta(eta), _epsilon(epsilon)
    if not math.isfinite(eta):
        raise ValueError(f"eta must be finite for the dual, got {eta!r}")
    g, dg_eta, dg_V, _ = _step_dual(eta, V, q, R, P, eps)
    return g, dg_eta, dg_V


def _step_dual(eta: float, V: np.ndarray, q: np.ndarray, R: np.ndarray, P: np.ndarray, eps: float):
    delta = R + P @ V - V[:, None]
    live = q > 0
    m = float(delta[live].max())
    z = np.where(live, q * np.exp(np.where(live, delta - m, 0.0) / eta), 0.0)
    total = float(z.sum())
    p = z / total
    g = eta * eps + m + eta * math.log(total)
    dg_eta = eps + math.log(total) - float(np.sum(p * (delta - m))) / eta
    dg_V = np.einsum("sa,sat->t", p, P) - p.sum(axis=1)
    return float(g), float(dg_eta), dg_V, p


@dataclass
class StepREPSUpdate:
    """One step-based REPS update: the new policy and the solved dual."""

    policy: np.ndarray
    """``π'(a|s)``, shape ``(n, A)``."""
    p: np.ndarray
    """The new state-action distribution ``p ∝ q exp(δ/η)``."""
    q: np.ndarray
    """The old one, ``μ_π(s) π(a|s)``."""
    eta: float
    V: np.ndarray
    """The stationarity multipliers (a differential value function, up to a constant)."""
    kl: float
    """``KL(p ‖ q) = Σ p log(p/q)`` (≤ ε up to solver tolerance)."""


def step_reps(policy: ArrayLike, P: ArrayLike, R: ArrayLike, epsilon: float = 0.5) -> StepREPSUpdate:
    """One step-based REPS update of a tabular policy on a known recurrent model ``P[s, a, s']``, ``R[s, a]``.

    Solves ``max_p Σ p R`` subject to ``KL(p ‖ q) ≤ ε``, the stationarity constraints
    ``Σ_a p(s', a) = Σ_{s,a} p(s, a) P(s'|s, a)`` and ``Σ p = 1`` (``q = μ_π π`` the current
    state-action distribution) through :func:`step_reps_dual`, minimised by L-BFGS-B over
    ``(log η, V)``; the new policy is ``π'(a|s) = p(s, a) / Σ_b p(s, b)`` (the old ``π`` where
    ``Σ_b p(s, b) = 0``).
    """
    P, R = _model(P, R)
    pi, eps = _policy(policy, R.shape), _epsilon(epsilon)
    n = P.shape[0]
    q = stationary_distribution(P, pi)[:, None] * pi
    spread = max(float(np.ptp(R)), 1e-12)
    lo, hi = math.log(ETA_RANGE[0] * spread), math.log(ETA_RANGE[1] * spread)

    def dual(x):
        eta = math.exp(float(x[0]))
        g, dg_eta, dg_V, _ = _step_dual(eta, x[1:], q, R, P, eps)
        return g / spread, np.concatenate([[eta * dg_eta], dg_V]) / spread

    x0 = np.concatenate([[math.log(spread)], np.zeros(n)])
    res = scipy_minimize(dual, x0, jac=True, method="L-BFGS-B", bounds=[(lo, hi)] + [(None, None)] * n,
                         options={"ftol": 1e-15, "gtol": 1e-10, "maxiter": 5000, "maxcor": 30})
    eta, V = math.exp(float(res.x[0])), res.x[1:]
    p = _step_dual(eta, V, q, R, P, eps)[3]
    mass = p.sum(axis=1, keepdims=True)
    new = np.where(mass > 0, p / np.where(mass > 0, mass, 1.0), pi)
    kl = float(np.sum(p[p > 0] * np.log(p[p > 0] / q[p > 0])))
    return StepREPSUpdate(new, p, q, eta, V, kl)


__all__ = ["REPS", "reps_dual", "reps_weights", "reps_temperature", "kl_to_uniform", "ETA_RANGE",
           "reset_chain", "stationary_distribution", "average_reward", "step_reps_dual", "step_reps",
           "StepREPSUpdate"]
