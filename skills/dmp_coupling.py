"""Coupling terms of a DMP: the ``C(y, z, t)`` added to its transformation system.

With a coupling term the transformation system of :class:`~skills.dmp.DMP` reads::

    τ·ż = α·(β·(g − y) − z) + s·f(s) + C(y, z, t)

``C`` maps the batch of positions ``y`` and scaled velocities ``z = τ·ẏ`` (``[..., n_dims]``)
and the time ``t`` to an acceleration term of the same shape (:data:`Coupling`).
:class:`ObstacleAvoidance` is the steering-angle term of Hoffmann et al. (2009).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .dmp_system import DMPError

Coupling = Callable[[np.ndarray, np.ndarray, float], np.ndarray]
"""A coupling term ``C(y, z, t)``: positions and scaled velocities ``[..., n_dims]`` and the time."""


@dataclass
class ObstacleAvoidance:
    """Steering-angle coupling term for point obstacles (Hoffmann et al. 2009, ICRA), any dimension.

    For each obstacle ``o`` with ``r = o − y`` and the angle ``φ`` between ``r`` and the velocity ``z``::

        C = γ · φ · exp(−β_φ·φ) · exp(−‖r‖ / d) · ‖z‖ · n̂,     n̂ = −r⊥ / ‖r⊥‖,  r⊥ = r − (r·ẑ)ẑ

    i.e. ``z`` turned by 90° in the plane of ``(z, r)``, away from the obstacle (the 2-D/3-D
    ``R·z`` of Hoffmann et al.).  ``φ·exp(−β_φ·φ)`` peaks at ``φ = 1/β_φ`` and is negligible for
    obstacles beside or behind the motion; ``d`` (``None`` = ∞, the original form) limits the
    influence to nearby obstacles.  A head-on obstacle (``r⊥ = 0``, ``φ = 0``) gives no steering.
    Terms of several obstacles add up.  Defaults: ``γ = 1000``, ``β_φ = 20/π`` (the paper's).
    """

    obstacles: np.ndarray
    gamma: float = 1000.0
    beta: float = 20.0 / math.pi
    distance: float | None = None

    def __post_init__(self) -> None:
        self.obstacles = np.atleast_2d(np.asarray(self.obstacles, dtype=float))
        if self.obstacles.ndim != 2 or not np.all(np.isfinite(self.obstacles)):
            raise DMPError(f"obstacles must be a finite [m, n_dims] array, got shape {self.obstacles.shape}")
        if self.distance is not None and not self.distance > 0:
            raise DMPError(f"distance must be positive or None, got {self.distance}")

    def __call__(self, y: np.ndarray, z: np.ndarray, t: float) -> np.ndarray:
        eps = 1e-12
        r = self.obstacles - y[..., None, :]                      # [..., m, n]
        zn = np.linalg.norm(z, axis=-1, keepdims=True)            # [..., 1]
        zhat = (z / np.maximum(zn, eps))[..., None, :]            # [..., 1, n]
        rn = np.linalg.norm(r, axis=-1, keepdims=True)            # [..., m, 1]
        cos = np.clip(np.sum(r * zhat, axis=-1, keepdims=True) / np.maximum(rn, eps), -1.0, 1.0)
        phi = np.arccos(cos)
        r_perp = r - np.sum(r * zhat, axis=-1, keepdims=True) * zhat
        rp = np.linalg.norm(r_perp, axis=-1, keepdims=True)
        n_hat = np.where(rp > eps, -r_perp / np.maximum(rp, eps), 0.0)
        gain = self.gamma * phi * np.exp(-self.beta * phi)
        if self.distance is not None:
            gain = gain * np.exp(-rn / self.distance)
        return np.sum(gain * n_hat, axis=-2) * zn

