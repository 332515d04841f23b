"""The linear system under a DMP (:class:`~skills.dmp.DMP`), integrated exactly; the DMP's error and input check.

Per dimension the transformation system is linear in the state ``x = (y, z)``::

    τ·ẋ = A·x + B·u,    A = [[0, 1], [−α·β, −α]],    B = [0, 1]ᵀ,    u = α·β·g + s·f(s) + C

Over a step of length ``h`` the input is taken linear between samples (first-order hold,
``u(t_k + θh) = u_k + θ·(u_{k+1} − u_k)``, ``θ ∈ [0, 1]``), which makes the step exact::

    x_{k+1} = A_d·x_k + Γ0·u_k + Γ1·(u_{k+1} − u_k),
    [A_d | Γ0 | Γ1] = the first two rows of exp([[A·h/τ, B·h/τ, 0], [0, 0, 1], [0, 0, 0]])

(:func:`discretise`, :func:`simulate`); a coupling term is held constant over the step.
Without coupling ``x`` is linear in ``(y0, z0, g, w)``, so the rollout on a grid is
``y(t_k) = start_y·y0 + vel_y·z0 + goal_y·g + phi_y·w`` (likewise ``z``): :class:`Maps`
holds those responses.  :func:`goal_gain` is the forcing gain of goal scaling,
``k = 1 + (span − A)·A / max(A², φ²)`` with ``span = g − y0``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.linalg import expm


class DMPError(ValueError):
    """Bad input to a DMP: wrong shapes, non-finite values, non-increasing time, bad settings."""


@dataclass
class Maps:
    """Responses of the linear system on the grid ``t``: unit start, unit start-z, unit goal, each basis."""

    t: np.ndarray          # [T] sample times
    phase: np.ndarray      # [T] s(t)
    features: np.ndarray   # [T, n_basis] s·ψ_i/Σψ
    start_y: np.ndarray    # [T] y for y0 = 1
    start_z: np.ndarray    # [T] z for y0 = 1
    vel_y: np.ndarray      # [T] y for z0 = 1
    vel_z: np.ndarray
    goal_y: np.ndarray     # [T] y for g = 1
    goal_z: np.ndarray
    phi_y: np.ndarray      # [T, n_basis] y for w_i = 1
    phi_z: np.ndarray


def goal_gain(span: np.ndarray, amplitude: np.ndarray, floor: float) -> np.ndarray:
    """``k = 1 + (span − A)·A / max(A², φ²)`` with ``span = g − y0`` (see the module doc)."""
    return 1.0 + (span - amplitude) * amplitude / np.maximum(amplitude ** 2, floor ** 2)


def as_vector(value: Any, n: int, name: str) -> np.ndarray:
    """``value`` as a finite float vector of shape ``(n,)`` (a scalar broadcasts); else :class:`DMPError`."""
    a = np.asarray(value, dtype=float)
    if a.ndim == 0:
        a = np.full(n, float(a))
    if a.shape != (n,):
        raise DMPError(f"{name} must have shape ({n},), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise DMPError(f"{name} must be finite, got {a}")
    return a


def discretise(h: np.ndarray, tau: float, alpha: float, beta: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(Ad [K,2,2], Γ0 [K,2], Γ1 [K,2])`` with ``x⁺ = Ad·x + Γ0·u_k + Γ1·(u_{k+1} − u_k)``."""
    h = np.atleast_1d(np.asarray(h, dtype=float))
    M = np.zeros((h.size, 4, 4))
    M[:, 0, 1] = h / tau
    M[:, 1, 0] = -alpha * beta * h / tau
    M[:, 1, 1] = -alpha * h / tau
    M[:, 1, 2] = h / tau
    M[:, 2, 3] = 1.0
    E = expm(M)
    return E[:, :2, :2], E[:, :2, 2], E[:, :2, 3]


def simulate(steps: tuple[np.ndarray, np.ndarray, np.ndarray], y: np.ndarray, z: np.ndarray,
             u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Advance ``(y, z)`` (any shape) through inputs ``u [T, *shape]``; return ``Y, Z [T, *shape]``.

    ``steps`` is :func:`discretise`'s output for every step, or for one step used throughout.
    """
    Ad, G0, G1 = steps
    n = u.shape[0]
    Y = np.empty_like(u)
    Z = np.empty_like(u)
    Y[0], Z[0] = y, z
    uniform = Ad.shape[0] == 1
    a = Ad.tolist()
    g0 = G0.tolist()
    g1 = G1.tolist()
    for k in range(n - 1):
        j = 0 if uniform else k
        (a00, a01), (a10, a11) = a[j]
        du = u[k + 1] - u[k]
        yk, zk, uk = Y[k], Z[k], u[k]
        Y[k + 1] = a00 * yk + a01 * zk + g0[j][0] * uk + g1[j][0] * du
        Z[k + 1] = a10 * yk + a11 * zk + g0[j][1] * uk + g1[j][1] * du
    return Y, Z


MAX_LOAD_STEPS = 10**6
"""Most time steps (``duration / dt``) a loaded DMP may imply."""


def check_load_config(config: Any) -> None:
    """Refuse a stored DMP config whose sizes or implied grid (``duration/dt × n_basis × n_dims``) exceed the
    load limits, before anything is built (:class:`~options.core.checkpoint.CheckpointError`)."""
    from options.core import checkpoint

    if not isinstance(config, dict):
        raise checkpoint.CheckpointError("a DMP config must be an object")
    n_dims, n_basis = checkpoint.size(config, "n_dims"), checkpoint.size(config, "n_basis", minimum=2)
    duration, dt = config.get("duration", 1.0), config.get("dt", 0.01)
    for key, v in (("duration", duration), ("dt", dt)):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v > 0):
            raise checkpoint.CheckpointError(f"config {key!r} must be a positive finite number, got {v!r:.60}")
    steps = duration / dt
    if steps > MAX_LOAD_STEPS or (steps + 1) * n_basis * n_dims > checkpoint.MAX_ELEMENTS:
        raise checkpoint.CheckpointError(f"duration/dt = {steps:.3g} steps × {n_basis} basis × {n_dims} dims "
                                         "exceeds the load limits")
