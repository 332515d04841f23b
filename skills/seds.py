"""A globally stable dynamical-system skill learned from demonstrations (SEDS).

Khansari-Zadeh & Billard (2011), "Learning Stable Nonlinear Dynamical Systems With
Gaussian Mixture Models", IEEE Transactions on Robotics 27(5), model the motion as an
autonomous first-order system, a mixture of linear systems gated by a Gaussian mixture
over the position ``ξ``::

    ξ̇ = f(ξ) = Σ_k h_k(ξ)·(A_k ξ + b_k),    h_k(ξ) = π_k N(ξ; μ_k, Σ_k) / Σ_j π_j N(ξ; μ_j, Σ_j)

with the stability conditions of their Theorem 1, ``b_k = −A_k ξ*`` and ``A_k + A_kᵀ ≺ 0``.
Then ``f(ξ) = Σ_k h_k(ξ) A_k (ξ − ξ*)`` and ``V(ξ) = ½‖ξ − ξ*‖²`` is a Lyapunov function::

    V̇(ξ) = (ξ − ξ*)ᵀ f(ξ) = Σ_k h_k(ξ) (ξ − ξ*)ᵀ A_k (ξ − ξ*) < 0    for ξ ≠ ξ*,

so every trajectory, from anywhere, converges to the attractor ``ξ*``.

**The fit here** (:meth:`SEDS.fit`) is the *constrained least-squares* form, not the
paper's likelihood or MSE objective solved by SQP over all GMM parameters:

1. a Gaussian mixture over the demonstrated positions alone (scikit-learn's
   ``GaussianMixture``, full covariances, seeded), which fixes ``h_k``;
2. the ``A_k`` by ridge-regularised least squares on the demonstrated velocities ``ẋ_n``
   at the positions ``x_n`` (``e_n = x_n − ξ*``)::

       J = Σ_n ‖ẋ_n − f(x_n)‖² / Σ_n ‖ẋ_n‖²  +  ρ·(Σ_n ‖e_n‖² / Σ_n ‖ẋ_n‖²)·Σ_k ‖A_k + λ₀I‖²_F

   where ``λ₀ = max(−Σ_n ẋ_nᵀe_n / Σ_n ‖e_n‖², 2δ)`` is the best isotropic rate: the ridge term
   (scaled like the data term) fixes the directions the demonstrations leave undetermined —
   a component whose samples lie on a line says nothing about the orthogonal direction — at
   the isotropic contraction.  The constraint is built into the parametrisation::

       A_k = −(L_k L_kᵀ + δ I) + (S_k − S_kᵀ),   L_k lower triangular,  S_k strictly upper triangular

   whose symmetric part ``½(A_k + A_kᵀ) = −(L_k L_kᵀ + δI) ≼ −δI`` is negative definite
   for every parameter value (``d²`` parameters per component, as many as a free ``A_k``).
   The feasible set ``{A : A + Aᵀ ≼ −2δI}`` is convex and ``J`` is a convex quadratic in
   ``A``; it is minimised over ``(L, S)`` by L-BFGS with the exact gradient
   (``∂J/∂A_k = G_k``, ``∂J/∂L_k = −(G_k + G_kᵀ) L_k``, ``∂J/∂S_k = G_k − G_kᵀ``), started
   from ``A_k = −λ₀I``.

The margin ``δ`` bounds the contraction: ``V̇ ≤ −2δ·V``, so ``‖ξ(t) − ξ*‖ ≤ ‖ξ(0) − ξ*‖·e^{−r t}``
with ``r = min_k λ_min(−½(A_k + A_kᵀ)) ≥ δ`` (:meth:`SEDS.contraction_rate`).

**As a skill** (:meth:`SEDS.act`) the field is a velocity command in the world's
normalised action convention (a velocity-driven disk moving at ``action_scale·a``, e.g.
``worlds/FourRooms-v0``, ``action_scale = max_speed = 2``)::

    a = clip_disk(speed_gain · f(ξ) / action_scale)

``clip_disk`` scales ``a`` onto the unit disk where ``‖a‖ > 1`` (the action bound), which keeps
its direction: the commanded velocity is ``s(ξ)·f(ξ)`` with ``s > 0``, so ``V̇ < 0`` still
holds for it.  ``speed_gain`` rescales the demonstrated speeds (demonstrations that start
and end at rest make ``f`` slow near their starts).  ``ξ`` is the first ``n_dims`` entries
of the observation (or its ``"position"``).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np
from scipy.optimize import minimize
from sklearn.mixture import GaussianMixture

from worlds.validation import LIMITS, declare, integer, real

from options.core import checkpoint
from options.core.checks import check_count

from .base import Skill

__all__ = ["SEDS"]


class SEDS(Skill):
    """Stable mixture of linear systems ``ξ̇ = Σ_k h_k(ξ) A_k (ξ − ξ*)`` (see the module docstring).

    Args:
        n_dims: dimension ``d`` of the position ``ξ``.
        n_components: Gaussian components ``K`` (one ``A_k`` each).
        attractor: ``ξ*`` (scalars broadcast); :meth:`fit` sets it (default: the mean demonstration end).
        margin: ``δ > 0``, the least contraction rate (1/s): ``A_k + A_kᵀ ≼ −2δI``.
        action_scale: world speed of a unit action (e.g. the world's ``max_speed``).
        speed_gain: factor on ``f`` before the saturation of :meth:`act`.
        reg_covar: added to the diagonal of every GMM covariance (position units²).
        ridge: ``ρ ≥ 0``, the weight of the fit's pull of every ``A_k`` toward ``−λ₀I`` (module docstring).
        seed: seed of the GMM's initialisation (the rest of the fit is deterministic).
    """

    kind: ClassVar[str] = "seds"
    version: ClassVar[int] = 1

    @declare(n_dims=integer(ge=1, le=LIMITS["width"]), n_components=integer(ge=1, le=1024), margin=real(gt=0),
             action_scale=real(gt=0), speed_gain=real(gt=0), reg_covar=real(gt=0), ridge=real(ge=0),
             seed=integer(ge=0))
    def __init__(self, n_dims: int = 2, n_components: int = 3, attractor: Any = 0.0, margin: float = 0.05,
                 action_scale: float = 1.0, speed_gain: float = 1.0, reg_covar: float = 1e-2,
                 ridge: float = 1e-3, seed: int = 0) -> None:
        self.n_dims, self.n_components, self.margin, self.action_scale = n_dims, n_components, margin, action_scale
        self.speed_gain, self.reg_covar, self.ridge, self.seed = speed_gain, reg_covar, ridge, seed
        self.attractor = attractor
        d, k = self.n_dims, self.n_components
        self._tril = np.tril_indices(d)
        self._triu = np.triu_indices(d, 1)
        self.set_gmm(np.full(k, 1.0 / k), np.broadcast_to(self._attractor, (k, d)),
                     np.broadcast_to(np.eye(d), (k, d, d)))
        diag = np.sqrt(max(1.0 - self.margin, 0.0)) * np.eye(d)          # A_k = −I (or −δI when δ ≥ 1)
        self.set_params(np.tile(self._pack(diag, np.zeros((d, d))), k))
        self.fit_error: float | None = None
        """The fit's relative squared velocity error ``Σ‖ẋ − f(x)‖²/Σ‖ẋ‖²`` (``None`` before :meth:`fit`)."""

    # ------------------------------------------------------------------ settings
    @property
    def attractor(self) -> np.ndarray:
        """``ξ*``, the equilibrium every trajectory converges to."""
        return self._attractor.copy()

    @attractor.setter
    def attractor(self, value: Any) -> None:
        a = np.asarray(value, dtype=float)
        if a.ndim == 0:
            a = np.full(self.n_dims, float(a))
        if a.shape != (self.n_dims,) or not np.all(np.isfinite(a)):
            raise ValueError(f"attractor must be finite with shape ({self.n_dims},), got {value!r}")
        self._attractor = a

    def set_gmm(self, priors: Any, means: Any, covariances: Any) -> None:
        """The gating mixture: ``priors [K]`` (positive, summing to 1), ``means [K, d]``, ``covariances [K, d, d]``."""
        d, k = self.n_dims, self.n_components
        priors, means, covs = (np.array(x, dtype=float) for x in (priors, means, covariances))
        for name, a, shape in (("priors", priors, (k,)), ("means", means, (k, d)), ("covariances", covs, (k, d, d))):
            if a.shape != shape or not np.all(np.isfinite(a)):
                raise ValueError(f"{name} must be finite with shape {shape}, got shape {a.shape}")
        if np.any(priors <= 0) or abs(priors.sum() - 1.0) > 1e-6:
            raise ValueError(f"priors must be positive and sum to 1, got {priors}")
        if not np.allclose(covs, covs.transpose(0, 2, 1), rtol=1e-9, atol=1e-12):
            raise ValueError("covariances must be symmetric")
        try:
            chol = np.linalg.cholesky(covs)
        except np.linalg.LinAlgError:
            raise ValueError("covariances must be positive definite") from None
        self.priors, self.means, self.covariances = priors / priors.sum(), means, covs
        self._chol_inv = np.linalg.inv(chol)
        self._log_norm = (np.log(self.priors) - np.log(np.diagonal(chol, axis1=1, axis2=2)).sum(axis=1)
                          - 0.5 * d * np.log(2 * np.pi))

    # ------------------------------------------------------------------ parameters: (L_k, S_k) per component
    def _pack(self, L: np.ndarray, S: np.ndarray) -> np.ndarray:
        return np.concatenate([L[self._tril], S[self._triu]])

    def _factors(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``L [K, d, d]`` (lower) and ``S [K, d, d]`` (strictly upper) from the flat parameters."""
        d, k = self.n_dims, self.n_components
        rows = theta.reshape(k, d * d)
        n_low = len(self._tril[0])
        L = np.zeros((k, d, d))
        S = np.zeros((k, d, d))
        L[:, self._tril[0], self._tril[1]] = rows[:, :n_low]
        S[:, self._triu[0], self._triu[1]] = rows[:, n_low:]
        return L, S

    def _matrices(self, theta: np.ndarray) -> np.ndarray:
        L, S = self._factors(theta)
        return -(L @ L.transpose(0, 2, 1) + self.margin * np.eye(self.n_dims)) + (S - S.transpose(0, 2, 1))

    def get_params(self) -> np.ndarray:
        """``K·d²`` numbers: per component the lower triangle of ``L_k`` (row-major), then ``S_k``'s strict upper."""
        return self._theta.copy()

    def set_params(self, theta: np.ndarray) -> None:
        theta = np.asarray(theta, dtype=float).ravel()
        n = self.n_components * self.n_dims ** 2
        if theta.size != n:
            raise ValueError(f"SEDS has {n} parameters, got a vector of {theta.size}")
        if not np.all(np.isfinite(theta)):
            raise ValueError(f"SEDS: parameter {int(np.flatnonzero(~np.isfinite(theta))[0])} is not finite")
        self._theta = theta.copy()
        self._A = self._matrices(self._theta)

    @property
    def matrices(self) -> np.ndarray:
        """``A_k [K, d, d]``; their symmetric parts are ``≼ −δI`` by construction."""
        return self._A.copy()

    @property
    def offsets(self) -> np.ndarray:
        """``b_k = −A_k ξ* [K, d]``."""
        return -self._A @ self._attractor

    def contraction_rate(self) -> float:
        """``r = min_k λ_min(−½(A_k + A_kᵀ)) ≥ δ``: ``‖ξ(t) − ξ*‖ ≤ ‖ξ(0) − ξ*‖·e^{−rt}`` along ``ξ̇ = f(ξ)``."""
        sym = 0.5 * (self._A + self._A.transpose(0, 2, 1))
        return float(-np.linalg.eigvalsh(sym)[:, -1].max())

    # ------------------------------------------------------------------ the field
    def _positions(self, X: Any, name: str = "X") -> np.ndarray:
        X = np.asarray(X, dtype=float)
        if X.ndim != 2 or X.shape[1] != self.n_dims:
            raise ValueError(f"{name} must have shape (n, {self.n_dims}), got {X.shape}")
        if not np.all(np.isfinite(X)):
            raise ValueError(f"{name} must be finite; row {int(np.flatnonzero(~np.isfinite(X).all(1))[0])} is not")
        return X

    def responsibilities(self, X: Any) -> np.ndarray:
        """``h_k(ξ_n) [n, K]``, the posterior of each component (log-sum-exp, so far points get the nearest one)."""
        X = self._positions(X)
        diff = X[:, None, :] - self.means[None]                                        # [n, K, d]
        z = np.einsum("kij,nkj->nki", self._chol_inv, diff)                           # C_k⁻¹(ξ − μ_k), Σ_k = C_k C_kᵀ
        log_p = self._log_norm[None] - 0.5 * np.sum(z * z, axis=-1)
        log_p -= log_p.max(axis=1, keepdims=True)
        p = np.exp(log_p)
        return p / p.sum(axis=1, keepdims=True)

    def velocity(self, X: Any) -> np.ndarray:
        """``f(ξ_n) = Σ_k h_k(ξ_n) A_k (ξ_n − ξ*)`` for the rows of ``X [n, d]``."""
        X = self._positions(X)
        e = X - self._attractor
        return np.einsum("nk,kij,nj->ni", self.responsibilities(X), self._A, e)

    def lyapunov_derivative(self, X: Any) -> np.ndarray:
        """``V̇(ξ_n) = (ξ_n − ξ*)ᵀ f(ξ_n)`` (negative except at ``ξ*``)."""
        X = self._positions(X)
        return np.sum((X - self._attractor) * self.velocity(X), axis=1)

    def command(self, X: Any) -> np.ndarray:
        """Normalised actions ``clip_disk(speed_gain·f(ξ_n)/action_scale)`` for the rows of ``X`` (module docstring)."""
        a = self.speed_gain * self.velocity(X) / self.action_scale
        n = np.linalg.norm(a, axis=1, keepdims=True)
        return np.where(n > 1.0, a / np.maximum(n, 1e-300), a)

    def act(self, obs: Any) -> np.ndarray:
        """The action at the observed position ``ξ``: the first ``n_dims`` entries of ``obs``, or its ``"position"``."""
        p = obs["position"] if isinstance(obs, Mapping) else np.asarray(obs, dtype=float).ravel()[:self.n_dims]
        p = np.asarray(p, dtype=float).ravel()
        if p.size != self.n_dims:
            raise ValueError(f"obs must hold a position of {self.n_dims} numbers, got {p.size}")
        return self.command(p[None])[0]

    # ------------------------------------------------------------------ fit
    def _demos(self, ts: Any, Ys: Any, velocities: Any) -> tuple[np.ndarray, np.ndarray]:
        """Stacked positions and velocities of the demonstrations, every fault a ``ValueError`` naming the parameter."""
        many = isinstance(Ys, (list, tuple))
        ts, Ys = (list(ts), list(Ys)) if many else ([ts], [Ys])
        if not Ys:
            raise ValueError("Ys must hold at least one demonstration, got none")
        if len(ts) != len(Ys):
            raise ValueError(f"ts holds {len(ts)} time arrays but Ys holds {len(Ys)} demonstrations")
        Vs = [None] * len(Ys) if velocities is None else (list(velocities) if many else [velocities])
        if len(Vs) != len(Ys):
            raise ValueError(f"velocities holds {len(Vs)} arrays for {len(Ys)} demonstrations")
        X, V = [], []
        for j, (t, Y, Vj) in enumerate(zip(ts, Ys, Vs)):
            t, Y = np.asarray(t, dtype=float), np.asarray(Y, dtype=float)
            if t.ndim != 1 or t.size < 3:
                raise ValueError(f"ts[{j}] must be 1-D with at least 3 samples, got shape {t.shape}")
            if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
                raise ValueError(f"ts[{j}] must be finite and strictly increasing")
            if Y.shape != (t.size, self.n_dims):
                raise ValueError(f"Ys[{j}] must have shape ({t.size}, {self.n_dims}), got {Y.shape}")
            if not np.all(np.isfinite(Y)):
                raise ValueError(f"Ys[{j}] must be finite")
            if Vj is None:
                Vj = np.gradient(Y, t, axis=0, edge_order=2)
            Vj = np.asarray(Vj, dtype=float)
            if Vj.shape != Y.shape or not np.all(np.isfinite(Vj)):
                raise ValueError(f"velocities[{j}] must be finite with shape {Y.shape}, got {Vj.shape}")
            X.append(Y)
            V.append(Vj)
        return np.concatenate(X), np.concatenate(V)

    def fit(self, ts: Any, Ys: Any, velocities: Any = None, attractor: Any = None, max_iter: int = 500) -> SEDS:
        """Fit the GMM, then the ``A_k`` by constrained least squares (module docstring); return ``self``.

        ``ts``/``Ys``: one demonstration (``t [T]``, ``Y [T, d]``) or lists of them; ``velocities``
        default to finite differences of ``Y``.  ``attractor`` defaults to the mean demonstration end.
        """
        many = isinstance(Ys, (list, tuple))
        X, V = self._demos(ts, Ys, velocities)
        if len(X) < self.n_components:
            raise ValueError(f"the demonstrations hold {len(X)} samples, fewer than n_components = {self.n_components}")
        max_iter = check_count(max_iter, "max_iter", optional=False)
        ends = [np.asarray(Y, dtype=float)[-1] for Y in (Ys if many else [Ys])]
        self.attractor = np.mean(ends, axis=0) if attractor is None else attractor
        gmm = GaussianMixture(self.n_components, covariance_type="full", reg_covar=self.reg_covar,
                              random_state=self.seed).fit(X)
        self.set_gmm(gmm.weights_, gmm.means_, gmm.covariances_)
        data = self._fit_data(X, V)
        d, k, lam = self.n_dims, self.n_components, data[4]
        start = np.tile(self._pack(np.sqrt(lam - self.margin) * np.eye(d), np.zeros((d, d))), k)
        res = minimize(self._objective, start, args=data, jac=True, method="L-BFGS-B",
                       options={"maxiter": max_iter, "ftol": 1e-15, "gtol": 1e-12})
        self.set_params(res.x)
        R = self.velocity(X) - V
        self.fit_error = float(np.sum(R * R)) / data[3]
        return self

    def _fit_data(self, X: np.ndarray, V: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, float, float]:
        """``(H, E, V, Σ‖ẋ‖², λ₀, ρ·Σ‖e‖²/Σ‖ẋ‖²)``: what the objective needs, with the GMM (hence ``h_k``) fixed."""
        E = X - self._attractor
        scale = float(np.sum(V * V)) or 1.0
        spread = float(np.sum(E * E))
        lam = max(-float(np.sum(V * E)) / max(spread, 1e-300), 2.0 * self.margin)
        return self.responsibilities(X), E, V, scale, lam, self.ridge * spread / scale

    def _objective(self, theta: np.ndarray, H: np.ndarray, E: np.ndarray, V: np.ndarray, scale: float,
                   lam: float, weight: float) -> tuple[float, np.ndarray]:
        """``J`` of the module docstring and ``∂J/∂θ`` through ``G_k = ∂J/∂A_k``."""
        L, _ = self._factors(theta)
        A = self._matrices(theta)
        R = np.einsum("nk,kij,nj->ni", H, A, E) - V
        D = A + lam * np.eye(self.n_dims)
        G = 2.0 * np.einsum("nk,ni,nj->kij", H, R, E) / scale + 2.0 * weight * D
        gL = -(G + G.transpose(0, 2, 1)) @ L
        gS = G - G.transpose(0, 2, 1)
        grad = np.concatenate([gL[:, self._tril[0], self._tril[1]], gS[:, self._triu[0], self._triu[1]]], axis=1)
        return float(np.sum(R * R)) / scale + weight * float(np.sum(D * D)), grad.ravel()

    def loss_and_gradient(self, ts: Any, Ys: Any, velocities: Any = None) -> tuple[float, np.ndarray]:
        """The fit's objective ``J`` (module docstring) on demonstrations and its parameter gradient (GMM fixed)."""
        X, V = self._demos(ts, Ys, velocities)
        return self._objective(self._theta, *self._fit_data(X, V))

    # ------------------------------------------------------------------ save / load
    def config(self) -> dict[str, Any]:
        return {"n_dims": self.n_dims, "n_components": self.n_components, "attractor": self._attractor.tolist(),
                "margin": self.margin, "action_scale": self.action_scale, "speed_gain": self.speed_gain,
                "reg_covar": self.reg_covar, "ridge": self.ridge, "seed": self.seed}

    @classmethod
    def from_config(cls, config: dict[str, Any]) -> SEDS:
        """A SEDS from a stored config, its sizes checked before anything is allocated."""
        k, d = checkpoint.size(config, "n_components"), checkpoint.size(config, "n_dims")
        if k * d * d > checkpoint.MAX_ELEMENTS:
            raise checkpoint.CheckpointError(f"n_components = {k} and n_dims = {d} imply {k * d * d} parameters "
                                             f"(limit {checkpoint.MAX_ELEMENTS})")
        return cls(**config)

    def state_arrays(self) -> dict[str, np.ndarray]:
        return {"params": self.get_params(), "priors": self.priors, "means": self.means,
                "covariances": self.covariances}

    def load_state_arrays(self, arrays: dict[str, np.ndarray]) -> None:
        d, k = self.n_dims, self.n_components
        self.set_gmm(checkpoint.table(arrays, "priors", (k,)), checkpoint.table(arrays, "means", (k, d)),
                     checkpoint.table(arrays, "covariances", (k, d, d)))
        self.set_params(checkpoint.table(arrays, "params", (k * d * d,)))

    def __repr__(self) -> str:
        return (f"SEDS(n_dims={self.n_dims}, n_components={self.n_components}, "
                f"attractor={self._attractor.tolist()}, margin={self.margin})")
