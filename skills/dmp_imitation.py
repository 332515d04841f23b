"""Imitation of demonstrations by a DMP (:meth:`~skills.dmp.DMP.imitate`): their checks and the fit.

Over all demonstrations :meth:`~skills.dmp.DMP.imitate` stacks rows ``F`` and targets ``b``::

    method="forcing":    F = s·ψ/Σψ at the samples,    b = τ²·ÿ − α·(β·(g − y) − τ·ẏ)   (target s·f)
    method="positions":  F = Φ, the weights→trajectory map on the demonstration's grid,
                         b = Y − (start_y·y0 + vel_y·τẏ0 + goal_y·g)

and solves ridge least squares (:func:`ridge_fit`)::

    min_w ‖F·w − b‖² + λ‖w‖²,    λ = ridge·trace(FᵀF)/n_basis

(one regression per dimension, on rows ``k_d·F``, when goal scaling gives the
demonstrations different gains ``k_d``).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from scipy.linalg import lstsq

from .dmp_system import DMPError


def check_demo(t: Any, Y: Any, n_dims: int, name: str) -> tuple[np.ndarray, np.ndarray]:
    """One demonstration as ``(t − t[0] [T], Y [T, n_dims])``; :class:`DMPError` naming the fault otherwise.

    ``Y`` may be flat when ``n_dims = 1``; ``t`` must be finite and strictly increasing, with 3 samples or more.
    """
    t = np.asarray(t, dtype=float)
    Y = np.asarray(Y, dtype=float)
    if t.ndim != 1:
        raise DMPError(f"{name}: time must be 1-D, got shape {t.shape}")
    if Y.ndim == 1 and n_dims == 1:
        Y = Y[:, None]
    if Y.ndim != 2 or Y.shape != (t.size, n_dims):
        raise DMPError(f"{name}: expected shape ({t.size}, {n_dims}) (samples, n_dims), got {Y.shape}")
    if t.size < 3:
        raise DMPError(f"{name}: needs at least 3 samples, got {t.size}")
    if not np.all(np.isfinite(t)):
        raise DMPError(f"{name}: time contains non-finite values")
    bad = np.flatnonzero(~np.isfinite(Y).all(axis=1))
    if bad.size:
        raise DMPError(f"{name}: sample {bad[0]} is not finite ({Y[bad[0]]})")
    dt = np.diff(t)
    if np.any(dt <= 0):
        k = int(np.flatnonzero(dt <= 0)[0])
        raise DMPError(f"{name}: time must be strictly increasing (t[{k}] = {t[k]}, t[{k + 1}] = {t[k + 1]})")
    return t - t[0], Y


def ridge_fit(F: np.ndarray, b: np.ndarray, ridge: float) -> np.ndarray:
    """``argmin ‖F·w − b‖² + λ‖w‖²``, ``λ = ridge·trace(FᵀF)/n_basis`` (lstsq on the stacked system).

    ``F [N, n_basis]``, ``b [N, k]``: returns ``w [n_basis, k]``.
    """
    n_basis = F.shape[1]
    lam = ridge * float(np.sum(F * F)) / n_basis
    if lam > 0:
        F = np.vstack([F, math.sqrt(lam) * np.eye(n_basis)])
        b = np.vstack([b, np.zeros((n_basis, b.shape[1]))])
    return lstsq(F, b, lapack_driver="gelsy", check_finite=False)[0]
