"""Closed-loop tracking of a DMP's desired states by simulated agents (:meth:`~skills.dmp.DMP.rollout_closed_loop`).

Every agent of a population follows its own desired trajectory ``(y_d, ẏ_d, ÿ_d)`` with
the law of :meth:`~skills.dmp.DMP.act`::

    control="force":     u = (k_p·(y_d − p) + k_d·(ẏ_d − v) + m_ff·ÿ_d) / action_scale
    control="velocity":  u = (ẏ_d + k_p·(y_d − p)) / action_scale

each component clipped to ``±action_limit`` when one is given.  The parts that do not
depend on the agent are computed for all steps at once; the loop over steps then only
applies the gains to the agents' states and advances them with a :data:`Plant`, e.g.
:class:`PointMass`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from worlds.validation import declare_fields, real

Plant = Callable[[np.ndarray, np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]
"""``plant(p, v, u) -> (p, v)``: advances all agents ``[pop, n_dims]`` by one control step."""


@dataclass
class ClosedLoopResult:
    """Batched closed-loop rollout: agent states, commands and the DMP's desired states (time-major views)."""

    t: np.ndarray            # [T]
    positions: np.ndarray    # [pop, T, n]
    velocities: np.ndarray   # [pop, T, n]
    commands: np.ndarray     # [pop, T - 1, n]  (command k is applied between t_k and t_{k+1})
    desired: np.ndarray      # [pop, T, n]


@declare_fields(dt=real(gt=0), mass=real(gt=0), damping=real(ge=0))
@dataclass
class PointMass:
    """A vectorised point mass, ``m·v̇ = u − c·v``, semi-implicit Euler: ``v += dt·(u − c·v)/m; p += dt·v``."""

    dt: float
    mass: float = 1.0
    damping: float = 0.0

    def __call__(self, p: np.ndarray, v: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        v = v + (self.dt / self.mass) * (u - self.damping * v if self.damping else u)
        return p + self.dt * v, v



def track(plant: Plant, t: np.ndarray, position: np.ndarray, velocity: np.ndarray, pos_d: np.ndarray,
          vel_d: np.ndarray, acc_d: np.ndarray, *, control: str, kp: float, kd: float, feedforward: float,
          action_scale: float, action_limit: float | None) -> ClosedLoopResult:
    """Agents starting at ``position``/``velocity [pop, n]`` track the desired ``pos_d, vel_d, acc_d [T, pop, n]``.

    The law is the module doc's; ``plant`` advances the agents from each sample of ``t [T]`` to the next.
    """
    T, pop, n_dims = pos_d.shape
    # the desired and feed-forward parts of the law do not depend on the agent: precompute them
    if control == "force":
        drive = kp * pos_d + kd * vel_d + feedforward * acc_d
    else:
        drive = vel_d + kp * pos_d
        kd = 0.0
    drive /= action_scale
    kp, kd = kp / action_scale, kd / action_scale
    P = np.empty((T, pop, n_dims))
    V = np.empty_like(P)
    U = np.empty((T - 1, pop, n_dims))
    P[0] = position
    V[0] = velocity
    p, v = P[0], V[0]
    for k in range(T - 1):
        u = U[k]
        np.subtract(drive[k], kp * p, out=u)
        u -= kd * v
        if action_limit is not None:
            np.clip(u, -action_limit, action_limit, out=u)
        p, v = plant(p, v, u)
        P[k + 1], V[k + 1] = p, v
    P, V, U, D = (a.transpose(1, 0, 2) for a in (P, V, U, pos_d))   # [pop, T, n] views
    return ClosedLoopResult(t=t, positions=P, velocities=V, commands=U, desired=D)
