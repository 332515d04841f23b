"""Dynamics models learned from transitions ``(s, a, s')``, for model-based micro-data control.

Every model is fitted with ``fit(states (N, ds), actions (N, da), next_states (N, ds))`` and
answers ``predict(states (M, ds), actions (M, da)) -> (mean (M, ds), var (M, ds) or None)``:
the mean of the **next state** ``s'`` and its per-dimension variance.  All work is batched
over the leading axis.

* :class:`LinearGaussianModel` — ``s' = A s + B a + c + ε``, ``ε ~ N(0, Σ)``, by ridge
  regression ``θ = (ZᵀZ + λ·D)⁻¹ ZᵀY`` on the regressors ``z = (s, a, 1)`` (``D`` is the
  identity with a zero for the intercept, so ``c`` is never shrunk; ``λ = 0`` is ordinary
  least squares).  ``Σ`` is the residual covariance ``RᵀR / N``; the variance is its diagonal.
* :class:`LocallyWeightedModel` — locally weighted linear regression (Atkeson, Moore &
  Schaal 1997, "Locally Weighted Learning"): for each query ``q`` the same ridge regression
  with weights ``w_i = exp(−½ ‖(x_i − x_q) / h‖²)`` on the inputs ``x = (s, a)``,
  ``θ_q = (ZᵀW_qZ + λ·D)⁻¹ ZᵀW_qY``; the variance is the weighted residual variance.  As the
  bandwidth ``h → ∞`` every weight is 1 and it is :class:`LinearGaussianModel`.
* :class:`GPModel` — one Gaussian process per output dimension on the **change** ``Δs = s' − s``
  (the mean returned is ``s + E[Δs]``), with the ARD squared-exponential kernel
  ``k(x, x') = σ_f² exp(−½ Σ_j (x_j − x'_j)² / ℓ_j²)`` and noise ``σ_n²``; hyper-parameters
  maximise the log marginal likelihood ``−½ yᵀK_y⁻¹y − ½ log|K_y| − (N/2) log 2π``,
  ``K_y = K + σ_n² I`` (Rasmussen & Williams 2006, "Gaussian Processes for Machine Learning",
  eqs. 2.25–2.26 and 2.30).  The variance is that of the latent function, ``k(x*, x*) − k*ᵀK_y⁻¹k*``.
  ``fit_regression(inputs, targets)`` is the same regression from any inputs (features of the
  state, such as ``sin θ`` and ``cos θ``) to any targets, read by ``posterior`` (numpy) or
  ``posterior_torch`` (differentiable, for gradients of rollouts through the model).
* :class:`TransitionBuffer` — a growing numpy store of transitions; ``arrays()`` feeds ``fit``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from worlds.validation import LIMITS, check_table, declare, integer, optional, real

from options.core.checks import check_count, check_positive


def _real_array(value: Any, name: str) -> np.ndarray:
    arr = np.asarray(value)
    if arr.dtype.kind not in "iuf":
        raise TypeError(f"{name} must be an array of real numbers, got dtype {arr.dtype}")
    arr = arr.astype(float)
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {int(np.sum(~np.isfinite(arr)))} non-finite entries")
    return arr


def check_rows(value: Any, name: str, width: int | None = None) -> np.ndarray:
    """``value`` as a finite float array of shape ``(N, width)``; else ``ValueError``/``TypeError`` naming ``name``."""
    arr = _real_array(value, name)
    if arr.ndim != 2 or (width is not None and arr.shape[1] != width):
        want = f"(N, {width})" if width is not None else "(N, d)"
        raise ValueError(f"{name} must have shape {want}, got {arr.shape}")
    return arr


def check_transitions(states: Any, actions: Any, next_states: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Validate a batch of transitions: ``(N, ds)``, ``(N, da)``, ``(N, ds)``, finite, same ``N``."""
    s = check_rows(states, "states")
    a = check_rows(actions, "actions")
    s2 = check_rows(next_states, "next_states", s.shape[1])
    if not (s.shape[0] == a.shape[0] == s2.shape[0]):
        raise ValueError(f"states, actions and next_states must have the same number of rows, "
                         f"got {s.shape[0]}, {a.shape[0]}, {s2.shape[0]}")
    return s, a, s2


def _penalty(p: int, lam: float) -> np.ndarray:
    """``λ·D``: ridge on every regressor but the last (the intercept)."""
    d = np.full(p, lam)
    d[-1] = 0.0
    return np.diag(d)


class TransitionBuffer:
    """A numpy store of transitions ``(s, a, s')`` that grows without bound (capacity doubles when full)."""

    @declare(state_dim=integer(ge=1, le=LIMITS["width"]), action_dim=integer(ge=1, le=LIMITS["width"]),
             capacity=integer(ge=1, le=LIMITS["table"]))
    def __init__(self, state_dim: int, action_dim: int, capacity: int = 256):
        check_table(capacity, 2 * state_dim + action_dim, "TransitionBuffer")
        self.state_dim, self.action_dim = state_dim, action_dim
        self._rows = np.zeros((capacity, 2 * state_dim + action_dim))
        self._n = 0

    def __len__(self) -> int:
        return self._n

    def extend(self, states: Any, actions: Any, next_states: Any) -> None:
        """Append ``N`` transitions (arrays ``(N, ds)``, ``(N, da)``, ``(N, ds)``)."""
        s, a, s2 = check_transitions(states, actions, next_states)
        if s.shape[1] != self.state_dim or a.shape[1] != self.action_dim:
            raise ValueError(f"transitions must have state size {self.state_dim} and action size "
                             f"{self.action_dim}, got {s.shape[1]} and {a.shape[1]}")
        n = s.shape[0]
        while self._n + n > self._rows.shape[0]:
            self._rows = np.concatenate([self._rows, np.zeros_like(self._rows)])
        self._rows[self._n:self._n + n] = np.concatenate([s, a, s2], axis=1)
        self._n += n

    def add(self, state: Any, action: Any, next_state: Any) -> None:
        """Append one transition (vectors of sizes ``ds``, ``da``, ``ds``)."""
        s = _real_array(state, "state").reshape(1, -1)
        a = _real_array(action, "action").reshape(1, -1)
        self.extend(s, a, _real_array(next_state, "next_state").reshape(1, -1))

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Copies of ``(states (N, ds), actions (N, da), next_states (N, ds))``."""
        rows = self._rows[:self._n]
        ds, da = self.state_dim, self.action_dim
        return rows[:, :ds].copy(), rows[:, ds:ds + da].copy(), rows[:, ds + da:].copy()


class _Model:
    """Shared bookkeeping: input sizes fixed by ``fit``, queries checked against them."""

    state_dim: int | None = None
    action_dim: int | None = None

    def _set_dims(self, s: np.ndarray, a: np.ndarray) -> None:
        self.state_dim, self.action_dim = s.shape[1], a.shape[1]

    def _query(self, states: Any, actions: Any) -> tuple[np.ndarray, np.ndarray]:
        if self.state_dim is None:
            raise RuntimeError(f"{type(self).__name__}.predict before fit")
        s = check_rows(states, "states", self.state_dim)
        a = check_rows(actions, "actions", self.action_dim)
        if s.shape[0] != a.shape[0]:
            raise ValueError(f"states and actions must have the same number of rows, got {s.shape[0]} and {a.shape[0]}")
        return s, a

    def _enough(self, n: int, need: int) -> None:
        if n < need:
            raise ValueError(f"{type(self).__name__} needs at least {need} transitions, got {n}")


class LinearGaussianModel(_Model):
    """``s' = A s + B a + c + ε`` by ridge regression with penalty ``lam`` (0: least squares); see the module."""

    def __init__(self, lam: float = 0.0):
        self.lam = check_positive(lam, "lam", allow_zero=True)

    def fit(self, states: Any, actions: Any, next_states: Any) -> LinearGaussianModel:
        """Fit ``A (ds, ds)``, ``B (ds, da)``, ``c (ds,)`` and the residual covariance ``cov (ds, ds)``."""
        s, a, s2 = check_transitions(states, actions, next_states)
        ds, da = s.shape[1], a.shape[1]
        if self.lam == 0.0:
            self._enough(s.shape[0], ds + da + 1)
        Z = np.concatenate([s, a, np.ones((s.shape[0], 1))], axis=1)
        G = Z.T @ Z + _penalty(Z.shape[1], self.lam)
        if np.linalg.matrix_rank(G) < G.shape[0]:
            raise ValueError(f"the regressors (states, actions, 1) of {s.shape[0]} transitions are rank-deficient: "
                             "excite every state and action dimension or use lam > 0")
        theta = np.linalg.solve(G, Z.T @ s2)                      # (ds + da + 1, ds)
        self._set_dims(s, a)
        self.A, self.B, self.c = theta[:ds].T.copy(), theta[ds:ds + da].T.copy(), theta[-1].copy()
        resid = s2 - Z @ theta
        self.cov = resid.T @ resid / s.shape[0]
        return self

    def predict(self, states: Any, actions: Any) -> tuple[np.ndarray, np.ndarray]:
        """Mean ``A s + B a + c`` and variance ``diag(cov)`` for each row."""
        s, a = self._query(states, actions)
        mean = s @ self.A.T + a @ self.B.T + self.c
        return mean, np.broadcast_to(np.diag(self.cov), mean.shape).copy()


class LocallyWeightedModel(_Model):
    """Gaussian-kernel locally weighted linear regression around each query (see the module).

    ``bandwidth`` is ``h``: a positive scalar or one positive value per input ``(s, a)`` dimension.
    """

    def __init__(self, bandwidth: Any = 1.0, lam: float = 0.0):
        h = _real_array(bandwidth, "bandwidth")
        if h.ndim > 1 or np.any(h <= 0):
            raise ValueError(f"bandwidth must be a positive scalar or vector, got {bandwidth!r}")
        self.bandwidth = h
        self.lam = check_positive(lam, "lam", allow_zero=True)

    def fit(self, states: Any, actions: Any, next_states: Any) -> LocallyWeightedModel:
        """Store the transitions (the regressions happen at query time)."""
        s, a, s2 = check_transitions(states, actions, next_states)
        if self.bandwidth.ndim == 1 and self.bandwidth.size != s.shape[1] + a.shape[1]:
            raise ValueError(f"bandwidth must have one value per input dimension ({s.shape[1] + a.shape[1]}), "
                             f"got {self.bandwidth.size}")
        if self.lam == 0.0:
            self._enough(s.shape[0], s.shape[1] + a.shape[1] + 1)
        self._set_dims(s, a)
        self._X = np.concatenate([s, a], axis=1)
        self._Y = s2
        return self

    def weights(self, states: Any, actions: Any) -> np.ndarray:
        """Kernel weights ``(M, N)`` of the ``N`` stored transitions for ``M`` queries."""
        s, a = self._query(states, actions)
        d = (np.concatenate([s, a], axis=1)[:, None, :] - self._X[None]) / self.bandwidth
        return np.exp(-0.5 * np.sum(d * d, axis=-1))

    def predict(self, states: Any, actions: Any) -> tuple[np.ndarray, np.ndarray]:
        """Each query's own weighted ridge prediction and weighted residual variance."""
        s, a = self._query(states, actions)
        W = self.weights(s, a)                                         # (M, N)
        Z = np.concatenate([self._X, np.ones((self._X.shape[0], 1))], axis=1)
        G = np.einsum("mn,ni,nj->mij", W, Z, Z) + _penalty(Z.shape[1], self.lam)
        if np.any(np.linalg.matrix_rank(G) < Z.shape[1]):
            raise ValueError("a query has too little weighted data for its local regression: "
                             "widen the bandwidth or use lam > 0")
        theta = np.linalg.solve(G, np.einsum("mn,ni,nk->mik", W, Z, self._Y))   # (M, p, ds)
        zq = np.concatenate([s, a, np.ones((s.shape[0], 1))], axis=1)
        mean = np.einsum("mi,mik->mk", zq, theta)
        resid = self._Y[None] - np.einsum("ni,mik->mnk", Z, theta)
        var = np.einsum("mn,mnk->mk", W, resid ** 2) / W.sum(axis=1, keepdims=True)
        return mean, var


class GPModel(_Model):
    """One exact GP per state dimension on ``Δs = s' − s`` (ARD RBF kernel; see the module).

    ``noise``: a fixed noise variance ``σ_n²`` (in the units of the standardised targets), or
    ``None`` to fit it, as ``σ_n² = min_noise + exp(ρ)``, with the other hyper-parameters (the
    floor keeps ``K_y`` well conditioned on noiseless data, whose likelihood grows as ``σ_n² → 0``).
    ``iterations`` L-BFGS steps maximise the log marginal likelihood; the targets are
    standardised per dimension first.
    """

    @declare(noise=optional(real(gt=0)), iterations=integer(ge=0, le=LIMITS["size"]), min_noise=real(ge=0),
             jitter=real(ge=0))
    def __init__(self, noise: float | None = None, iterations: int = 50, min_noise: float = 1e-6,
                 jitter: float = 1e-10):
        self.noise = None if noise is None else check_positive(noise, "noise")
        self.min_noise = check_positive(min_noise, "min_noise", allow_zero=True)
        self.iterations = check_count(iterations, "iterations", optional=False)
        self.jitter = check_positive(jitter, "jitter", allow_zero=True)
        self._hyper: list[tuple[torch.Tensor, torch.Tensor, torch.Tensor]] = []
        self.input_dim: int | None = None
        self._batched: tuple[torch.Tensor, ...] | None = None

    @staticmethod
    def _kernel(x1: torch.Tensor, x2: torch.Tensor, log_ell: torch.Tensor, log_sf2: torch.Tensor) -> torch.Tensor:
        d = (x1[:, None, :] - x2[None, :, :]) / torch.exp(log_ell)
        return torch.exp(log_sf2 - 0.5 * (d * d).sum(-1))

    def _noise_var(self, raw: torch.Tensor) -> torch.Tensor:
        return torch.exp(raw) if self.noise is not None else self.min_noise + torch.exp(raw)

    def _cholesky(self, x: torch.Tensor, log_ell, log_sf2, raw_noise) -> torch.Tensor:
        eye = torch.eye(len(x), dtype=x.dtype)
        K = self._kernel(x, x, log_ell, log_sf2) + (self._noise_var(raw_noise) + self.jitter) * eye
        L, info = torch.linalg.cholesky_ex(K)
        if info.item() != 0:
            raise ValueError("the GP kernel matrix is not positive definite: the inputs have (near-)duplicate "
                             "rows; raise noise or min_noise")
        return L

    def _nll(self, x: torch.Tensor, y: torch.Tensor, log_ell, log_sf2, raw_noise) -> torch.Tensor:
        L = self._cholesky(x, log_ell, log_sf2, raw_noise)
        alpha = torch.cholesky_solve(y[:, None], L)[:, 0]
        return 0.5 * y @ alpha + torch.log(torch.diagonal(L)).sum() + 0.5 * len(x) * np.log(2 * np.pi)

    def fit(self, states: Any, actions: Any, next_states: Any) -> GPModel:
        """Fit the hyper-parameters ``(ℓ, σ_f², σ_n²)`` of each output dimension by marginal likelihood."""
        s, a, s2 = check_transitions(states, actions, next_states)
        self._enough(s.shape[0], 2)
        self.fit_regression(np.concatenate([s, a], axis=1), s2 - s)
        self._set_dims(s, a)
        return self

    def fit_regression(self, inputs: Any, targets: Any) -> GPModel:
        """One GP per column of ``targets (N, k)`` on ``inputs (N, d)``: a regression with any inputs.

        :meth:`fit` is this with inputs ``(s, a)`` and targets ``s' − s``; a caller whose model
        inputs are features of the state (``sin θ`` and ``cos θ`` for an angle) and whose targets are
        the changes of the state calls it directly and reads :meth:`posterior`.
        """
        X = check_rows(inputs, "inputs")
        dY = check_rows(targets, "targets")
        if X.shape[0] != dY.shape[0]:
            raise ValueError(f"inputs and targets must have the same number of rows, got {X.shape[0]} and "
                             f"{dY.shape[0]}")
        self._enough(X.shape[0], 2)
        self.state_dim = self.action_dim = None
        self.input_dim = X.shape[1]
        self._y_mean, self._y_std = dY.mean(axis=0), dY.std(axis=0)
        self._y_std[self._y_std == 0] = 1.0
        x = torch.as_tensor(X, dtype=torch.float64)
        spread = np.maximum(X.std(axis=0), 1e-3)
        self._X, self._hyper, self._chol, self._alpha, self._batched = x, [], [], [], None
        for k in range(dY.shape[1]):
            y = torch.as_tensor((dY[:, k] - self._y_mean[k]) / self._y_std[k], dtype=torch.float64)
            log_ell = torch.tensor(np.log(spread), dtype=torch.float64, requires_grad=True)
            log_sf2 = torch.zeros((), dtype=torch.float64, requires_grad=True)
            fixed = self.noise is not None
            raw_noise = torch.tensor(np.log(self.noise if fixed else 1e-2), dtype=torch.float64,
                                     requires_grad=not fixed)
            params = [log_ell, log_sf2] + ([] if fixed else [raw_noise])
            opt = torch.optim.LBFGS(params, max_iter=self.iterations, line_search_fn="strong_wolfe")

            def closure(y=y, log_ell=log_ell, log_sf2=log_sf2, raw_noise=raw_noise, opt=opt):
                opt.zero_grad()
                loss = self._nll(x, y, log_ell, log_sf2, raw_noise)
                loss.backward()
                return loss

            opt.step(closure)
            with torch.no_grad():
                hyper = (log_ell.detach().clone(), log_sf2.detach().clone(), raw_noise.detach().clone())
                L = self._cholesky(x, *hyper)
                self._hyper.append(hyper)
                self._chol.append(L)
                self._alpha.append(torch.cholesky_solve(y[:, None], L)[:, 0])
        return self

    def hyperparameters(self) -> list[dict[str, np.ndarray | float]]:
        """Per output dimension: ``lengthscales`` ``ℓ``, ``signal_var`` ``σ_f²`` and ``noise_var`` ``σ_n²``."""
        return [{"lengthscales": torch.exp(h[0]).numpy(), "signal_var": float(torch.exp(h[1])),
                 "noise_var": float(self._noise_var(h[2]))} for h in self._hyper]

    def posterior_torch(self, inputs: torch.Tensor, noise: bool = False) -> tuple[torch.Tensor, torch.Tensor]:
        """The posterior of the targets at ``inputs (M, d)``, differentiable in ``inputs`` (float64 tensors).

        Per target ``k``: mean ``μ_k + σ_k k*ᵀK_y⁻¹y_k`` and variance ``σ_k²(σ_f² − k*ᵀK_y⁻¹k*)``
        (``μ_k``, ``σ_k`` the targets' mean and standard deviation), plus ``σ_k² σ_n²`` when ``noise``
        (the predictive variance of an observed target).  Returns ``(mean (M, k), var (M, k))``; all
        targets at once, as batched matrix products with ``L⁻¹`` (``K_y = LLᵀ``) formed once after the fit.
        """
        if not self._hyper:
            raise RuntimeError("GPModel.posterior before fit")
        if inputs.ndim != 2 or inputs.shape[1] != self.input_dim:
            raise ValueError(f"inputs must have shape (M, {self.input_dim}), got {tuple(inputs.shape)}")
        if self._batched is None:
            with torch.no_grad():
                eye = torch.eye(len(self._X), dtype=torch.float64)
                self._batched = (torch.stack([torch.exp(h[0]) for h in self._hyper]),       # ℓ (k, d)
                                 torch.stack([h[1] for h in self._hyper]),                  # log σ_f² (k,)
                                 torch.stack(self._alpha),                                  # (k, N)
                                 torch.stack([torch.linalg.solve_triangular(L, eye, upper=False) for L in self._chol]),  # L⁻¹
                                 torch.stack([self._noise_var(h[2]) for h in self._hyper]))
        ell, log_sf2, alpha, L_inv, noise_var = self._batched
        d = (inputs[None, :, None, :] - self._X[None, None]) / ell[:, None, None, :]   # (k, M, N, d)
        ks = torch.exp(log_sf2[:, None, None] - 0.5 * (d * d).sum(-1))                # (k, M, N)
        mean = (ks * alpha[:, None, :]).sum(-1).T                                        # (M, k)
        v = ks @ L_inv.transpose(1, 2)                                                    # (k, M, N)
        var = torch.clamp(torch.exp(log_sf2)[:, None] - (v * v).sum(-1), min=0.0).T
        if noise:
            var = var + noise_var
        y_mean = torch.as_tensor(self._y_mean, dtype=inputs.dtype)
        y_std = torch.as_tensor(self._y_std, dtype=inputs.dtype)
        return y_mean + mean * y_std, var * y_std ** 2

    def posterior(self, inputs: Any, noise: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`posterior_torch` on a numpy array ``inputs (M, d)``: ``(mean (M, k), var (M, k))``."""
        x = torch.as_tensor(check_rows(inputs, "inputs", getattr(self, "input_dim", None)), dtype=torch.float64)
        with torch.no_grad():
            mean, var = self.posterior_torch(x, noise)
        return mean.numpy(), var.numpy()

    def predict(self, states: Any, actions: Any) -> tuple[np.ndarray, np.ndarray]:
        """Per dimension: mean ``s + μ_y + σ_y k*ᵀK_y⁻¹y``, variance ``σ_y²(σ_f² − k*ᵀK_y⁻¹k*)``."""
        s, a = self._query(states, actions)
        mean, var = self.posterior(np.concatenate([s, a], axis=1))
        return s + mean, var
