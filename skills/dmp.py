"""Discrete dynamic movement primitives (DMPs) in any dimension, with batched rollouts.

Equations (each dimension ``d`` separately; all dimensions share α, β, τ and the phase)::

    τ·ẏ = z                                                   (z is the scaled velocity τ·ẏ)
    τ·ż = α·(β·(g − y) − z) + s·f(s) + C(y, z, t)             (transformation system)
    τ·ṡ = −α_s·s,   s(0) = 1,   α_s = −ln(s_end)              (canonical system: s(τ) = s_end)
    f(s) = Σ_i ψ_i(s)·w_i / Σ_i ψ_i(s),   ψ_i(s) = exp(−h_i·(s − c_i)²)

* ``τ`` is the duration, ``g`` the goal, ``y0``/``ẏ0`` the start position and velocity (``z(0) = τ·ẏ0``:
  a non-zero start velocity is honoured), ``β = α/4`` by default (critically damped).
* The centres ``c_i = exp(−α_s·i/(n_basis − 1))`` are spaced evenly in time over ``[0, τ]`` (hence in
  phase from 1 to ``s_end``); the widths put ψ at 1/2 at the neighbouring centre:
  ``h_i = ln 2 / (c_{i+1} − c_i)²`` (the last one copies its neighbour).
* The forcing term is **not** scaled by ``(g − y0)``: that factor (Ijspeert's original form, pydmps)
  makes the fitted weights explode when the start equals the goal in a dimension.  Here ``s·f(s)``
  is an acceleration term in absolute units (τ²·m/s²); a goal change moves the attractor and keeps
  the learned shape, and since ``s → 0`` the system converges to any goal.
  By linearity a goal change ``Δg`` adds exactly ``Δg·(1 − (1 + λt)·e^{−λt})``, ``λ = α/2τ``,
  to the rollout: the demonstrated shape, shifted smoothly.
* ``goal_scaling=True`` instead stretches the shape with the goal, per dimension, with a
  gain that stays bounded when the demo's start equals its goal::

      s·f(s) → k_d·s·f(s),   k_d = 1 + ((g_d − y0_d) − A_d)·A_d / max(A_d², φ²)

  ``A = g_demo − y0_demo`` (the demonstration's amplitude) and ``φ`` a floor (default 10% of
  the demo's largest extent): ``k = (g − y0)/A`` (Ijspeert's scaling, mirroring included)
  where ``|A| ≥ φ``, ``k = 1`` (pure shift) where ``A = 0``, continuous in between, and
  ``|∂k/∂g| ≤ 1/φ``.  The demonstration itself always has ``k = 1``.
* ``C`` is an optional coupling term (e.g. :class:`ObstacleAvoidance`).

Integration is exact for the linear system: the input is taken linear between samples
(first-order hold) and a coupling term constant over a step (:mod:`skills.dmp_system`).
Without coupling, the rollout is affine in the weights, ``Y = Y0(y0, z0, g) + Φ·w``; the
maps are computed once per (τ, dt, horizon), which makes a population rollout one matrix
product (:meth:`DMP.rollout_batch`).

As a :class:`~skills.base.Skill`, a DMP tracks its own desired trajectory (:meth:`DMP.act`)
with a PD law on a force-driven agent, or a P law with velocity feed-forward on a
velocity-driven one (e.g. ``worlds/FourRooms-v0`` with ``action_type="velocity"``)::

    control="force":     u = (k_p·(y_d − p) + k_d·(ẏ_d − v) + m_ff·ÿ_d) / action_scale
    control="velocity":  u = (ẏ_d + k_p·(y_d − p)) / action_scale

where ``p``, ``v`` come from the observation, and the DMP advances one control step
(``dt``) per call.  With ``action_limit`` each component of ``u`` is clipped to
``±action_limit`` (the one documented clip; off by default); :meth:`DMP.rollout_closed_loop`
runs the same law on a population (:mod:`skills.tracking`).  The parameters are the
weights, flat, dimension-major.

This module holds :class:`DMP` (imitation's checks and fit: :mod:`skills.dmp_imitation`) and
re-exports :class:`DMPError`, the coupling terms and the closed-loop pieces.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

import numpy as np

from worlds.validation import LIMITS, choice, declare, flag, integer, optional, real

from .base import Skill
from .dmp_coupling import Coupling, ObstacleAvoidance
from .dmp_imitation import check_demo, ridge_fit
from .dmp_system import DMPError, Maps, as_vector, check_load_config, discretise, goal_gain, simulate
from .tracking import ClosedLoopResult, Plant, PointMass, track

__all__ = ["DMP", "ClosedLoopResult", "Coupling", "DMPError", "ObstacleAvoidance", "PointMass"]


class DMP(Skill):
    """Discrete DMP in ``n_dims`` dimensions with ``n_basis`` weights per dimension (see the module doc).

    Args:
        n_dims: dimensions of the movement.
        n_basis: radial basis functions (weights) per dimension.
        duration: τ, the movement time (s).
        dt: sample / control step (s); rollouts are sampled at ``t_k = k·dt``.
        alpha: the gain α (damping α, stiffness α·β).
        beta: the gain β (default ``alpha/4``, critical damping).
        s_end: the phase at ``t = τ`` (``α_s = −ln s_end``).
        start: ``y0`` (a scalar broadcasts, as do ``goal`` and ``start_velocity``).
        goal: ``g``.
        start_velocity: ``ẏ0``.
        kp: the tracking gain ``k_p`` of :meth:`act`.
        kd: the tracking gain ``k_d``.
        feedforward: the feed-forward mass ``m_ff``.
        control: ``"force"`` (PD + feed-forward) or ``"velocity"`` (``kd``, ``feedforward`` unused).
        action_scale: divides the command (e.g. the world's ``max_force`` or ``max_speed``: actions in [−1, 1]).
        action_limit: clip each command component to ``±action_limit`` (``None``: no clip).
        goal_scaling: scale the forcing per dimension with the goal (module doc).
        amplitude: ``A`` (default ``goal − start``); :meth:`imitate` sets it from the demonstrations.
        floor: ``φ`` (default 10% of the largest entry of ``A``); :meth:`imitate` sets it too.
    """

    kind: ClassVar[str] = "dmp"
    version: ClassVar[int] = 1

    @declare(n_dims=integer(ge=1, le=LIMITS["width"]), n_basis=integer(ge=2, le=10_000), alpha=real(gt=0),
             beta=optional(real(gt=0)), s_end=real(gt=0, lt=1), kp=real(), kd=real(), feedforward=real(),
             control=choice("force", "velocity"), action_scale=real(gt=0), action_limit=optional(real(gt=0)),
             goal_scaling=flag(), floor=optional(real(gt=0)))
    def __init__(self, n_dims: int, n_basis: int = 50, duration: float = 1.0, dt: float = 0.01,
                 alpha: float = 25.0, beta: float | None = None, s_end: float = 0.01,
                 start: Any = 0.0, goal: Any = 1.0, start_velocity: Any = 0.0,
                 kp: float = 400.0, kd: float = 40.0, feedforward: float = 1.0, control: str = "force",
                 action_scale: float = 1.0, action_limit: float | None = None, goal_scaling: bool = False,
                 amplitude: Any = None, floor: float | None = None) -> None:
        self.n_dims = int(n_dims)
        self.n_basis = int(n_basis)
        self.alpha = float(alpha)
        self.beta = float(alpha / 4.0 if beta is None else beta)
        self.s_end = float(s_end)
        self.alpha_s = -math.log(self.s_end)
        self._duration = 1.0
        self._dt = 0.01
        self.duration = duration
        self.dt = dt
        self.start = start
        self.goal = goal
        self.start_velocity = start_velocity
        self.kp, self.kd, self.feedforward = float(kp), float(kd), float(feedforward)
        self.control, self.action_scale = control, float(action_scale)
        self.action_limit = None if action_limit is None else float(action_limit)
        self.goal_scaling = bool(goal_scaling)
        self.amplitude = self.goal - self.start if amplitude is None else amplitude
        if floor is None:
            floor = 0.1 * float(np.abs(self.amplitude).max()) or 1e-3
        if not (np.isfinite(floor) and floor > 0):
            raise DMPError(f"floor must be positive and finite, got {floor}")
        self.floor = float(floor)
        k = np.arange(self.n_basis)
        self.centres = np.exp(-self.alpha_s * k / (self.n_basis - 1))
        gaps = -np.diff(self.centres)
        self.widths = math.log(2.0) / np.append(gaps, gaps[-1]) ** 2
        self.weights = np.zeros((self.n_dims, self.n_basis))
        self.coupling: Coupling | None = None
        self._maps: Maps | None = None
        self._steps: dict[tuple[float, float], tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self.reset()

    # ------------------------------------------------------------------ settings
    @property
    def duration(self) -> float:
        return self._duration

    @duration.setter
    def duration(self, value: float) -> None:
        if not (np.isfinite(value) and value > 0):
            raise DMPError(f"duration must be positive and finite, got {value}")
        self._duration = float(value)
        self._maps = None

    @property
    def dt(self) -> float:
        return self._dt

    @dt.setter
    def dt(self, value: float) -> None:
        if not (np.isfinite(value) and value > 0):
            raise DMPError(f"dt must be positive and finite, got {value}")
        self._dt = float(value)
        self._maps = None

    @property
    def start(self) -> np.ndarray:
        return self._start

    @start.setter
    def start(self, value: Any) -> None:
        self._start = as_vector(value, self.n_dims, "start")

    @property
    def goal(self) -> np.ndarray:
        return self._goal

    @goal.setter
    def goal(self, value: Any) -> None:
        self._goal = as_vector(value, self.n_dims, "goal")

    @property
    def amplitude(self) -> np.ndarray:
        return self._amplitude

    @amplitude.setter
    def amplitude(self, value: Any) -> None:
        self._amplitude = as_vector(value, self.n_dims, "amplitude")

    def forcing_gain(self, goal: Any = None, start: Any = None) -> np.ndarray:
        """``k_d`` of the goal scaling (ones when ``goal_scaling`` is off); broadcasts over leading axes."""
        g = self.goal if goal is None else np.asarray(goal, dtype=float)
        y0 = self.start if start is None else np.asarray(start, dtype=float)
        if not self.goal_scaling:
            return np.ones(np.broadcast_shapes(g.shape, y0.shape))
        return goal_gain(g - y0, self._amplitude, self.floor)

    @property
    def start_velocity(self) -> np.ndarray:
        return self._start_velocity

    @start_velocity.setter
    def start_velocity(self, value: Any) -> None:
        self._start_velocity = as_vector(value, self.n_dims, "start_velocity")

    # ------------------------------------------------------------------ basis and phase
    def phase(self, t: np.ndarray | float, duration: float | None = None) -> np.ndarray:
        """Canonical system solution ``s(t) = exp(−α_s·t/τ)``."""
        tau = self._duration if duration is None else duration
        return np.exp(-self.alpha_s * np.asarray(t, dtype=float) / tau)

    def features(self, s: np.ndarray) -> np.ndarray:
        """Forcing features ``s·ψ_i(s)/Σψ(s)``, shape ``s.shape + (n_basis,)``."""
        s = np.asarray(s, dtype=float)[..., None]
        e = -self.widths * (s - self.centres) ** 2
        psi = np.exp(e - e.max(axis=-1, keepdims=True))   # ratio unchanged; no 0/0 far from every centre
        return s * psi / np.sum(psi, axis=-1, keepdims=True)

    def times(self, t_end: float | None = None) -> np.ndarray:
        """Sample times ``k·dt``, ``k = 0 … round(t_end/dt)`` (``t_end`` defaults to the duration)."""
        t_end = self._duration if t_end is None else float(t_end)
        if not (np.isfinite(t_end) and t_end > 0):
            raise DMPError(f"t_end must be positive and finite, got {t_end}")
        return np.arange(int(round(t_end / self._dt)) + 1) * self._dt

    # ------------------------------------------------------------------ exact discretisation
    def _grid_steps(self, t: np.ndarray, tau: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        h = np.diff(t)
        if np.allclose(h, h[0], rtol=1e-9, atol=0.0):
            key = (round(float(h[0]), 15), tau)
            if key not in self._steps:
                self._steps[key] = discretise(h[:1], tau, self.alpha, self.beta)
            return self._steps[key]
        return discretise(h, tau, self.alpha, self.beta)

    def _compute_maps(self, t: np.ndarray, tau: float) -> Maps:
        s = self.phase(t, tau)
        F = self.features(s)
        nb = self.n_basis
        u = np.zeros((t.size, 3 + nb))
        u[:, 2] = self.alpha * self.beta
        u[:, 3:] = F
        y = np.zeros(3 + nb)
        z = np.zeros(3 + nb)
        y[0] = 1.0
        z[1] = 1.0
        Y, Z = simulate(self._grid_steps(t, tau), y, z, u)
        return Maps(t=t, phase=s, features=F, start_y=Y[:, 0], start_z=Z[:, 0], vel_y=Y[:, 1],
                    vel_z=Z[:, 1], goal_y=Y[:, 2], goal_z=Z[:, 2], phi_y=Y[:, 3:], phi_z=Z[:, 3:])

    def maps(self, t_end: float | None = None) -> Maps:
        """The (cached) responses on ``times(t_end)``: ``y(t_k) = start_y·y0 + vel_y·τẏ0 + goal_y·g + phi_y·w``."""
        t = self.times(t_end)
        m = self._maps
        if m is None or m.t.size < t.size:
            m = self._maps = self._compute_maps(t, self._duration)
        if m.t.size == t.size:
            return m
        n = t.size
        return Maps(*(getattr(m, f)[:n] for f in m.__dataclass_fields__))

    # ------------------------------------------------------------------ skill parameters
    def get_params(self) -> np.ndarray:
        return self.weights.ravel().copy()

    def set_params(self, theta: np.ndarray) -> None:
        self.weights = self.check_params(theta).reshape(self.n_dims, self.n_basis).copy()

    def param_scale(self) -> np.ndarray:
        """Per-weight noise scale ``1/rms_t(Φ[:, i])`` on the rollout grid.

        A change of ``σ·scale_i`` in weight ``i`` moves the trajectory by ``σ`` (RMS over time, position
        units): equal noise in every weight's *effect*, whose raw size differs by orders of magnitude
        between early and late basis functions (with goal scaling, times the current goal's ``k_d``).
        """
        rms = np.sqrt(np.mean(self.maps().phi_y ** 2, axis=0))
        return np.tile(1.0 / rms, self.n_dims)

    @classmethod
    def from_config(cls, config: dict[str, Any]) -> DMP:
        """A DMP from a stored config, its sizes checked first (:func:`skills.dmp_system.check_load_config`)."""
        check_load_config(config)
        return cls(**config)

    def config(self) -> dict[str, Any]:
        return {"n_dims": self.n_dims, "n_basis": self.n_basis, "duration": self._duration, "dt": self._dt,
                "alpha": self.alpha, "beta": self.beta, "s_end": self.s_end, "start": self.start.tolist(),
                "goal": self.goal.tolist(), "start_velocity": self.start_velocity.tolist(),
                "kp": self.kp, "kd": self.kd, "feedforward": self.feedforward,
                "control": self.control, "action_scale": self.action_scale, "action_limit": self.action_limit,
                "goal_scaling": self.goal_scaling,
                "amplitude": self.amplitude.tolist(), "floor": self.floor}

    # ------------------------------------------------------------------ imitation
    def imitate(self, t: np.ndarray | Sequence[np.ndarray], Y: np.ndarray | Sequence[np.ndarray], *,
                velocities: np.ndarray | Sequence[np.ndarray] | None = None,
                accelerations: np.ndarray | Sequence[np.ndarray] | None = None,
                ridge: float = 1e-10, method: str = "forcing") -> DMP:
        """Fit the weights to one demonstration ``(t [T], Y [T, n])`` or lists of several.

        ``method="forcing"`` regresses the target forcing
        ``s·f = τ²ÿ − α(β(g − y) − τẏ)`` on the features ``s·ψ/Σψ``;
        ``method="positions"`` fits the rollout itself: ``Y − Y0 ≈ Φ·w`` through the exact
        weights→trajectory map (demo start velocity included).  Both solve ridge least squares
        ``min ‖F·w − b‖² + λ‖w‖²`` over all demos stacked, ``λ = ridge·trace(FᵀF)/n_basis``.
        Velocities/accelerations default to second-order finite differences.  Sets ``start``,
        ``goal``, ``start_velocity`` and ``duration`` to the demos' means, and ``dt`` to the
        mean step of the first demo.
        """
        if method not in ("forcing", "positions"):
            raise DMPError(f"method must be 'forcing' or 'positions', got {method!r}")
        if not (np.isfinite(ridge) and ridge >= 0):
            raise DMPError(f"ridge must be non-negative and finite, got {ridge}")
        many = isinstance(t, (list, tuple)) and len(t) > 0 and np.ndim(t[0]) == 1
        ts = list(t) if many else [t]
        Ys = list(Y) if many else [Y]
        if len(ts) != len(Ys):
            raise DMPError(f"{len(ts)} time arrays but {len(Ys)} position arrays")
        Vs = [None] * len(ts) if velocities is None else (list(velocities) if many else [velocities])
        As = [None] * len(ts) if accelerations is None else (list(accelerations) if many else [accelerations])
        if len(Vs) != len(ts) or len(As) != len(ts):
            raise DMPError("give one velocity/acceleration array per demonstration")
        demos = [check_demo(tj, Yj, self.n_dims, f"demonstration {j}")
                 for j, (tj, Yj) in enumerate(zip(ts, Ys))]
        amplitude = np.mean([Yj[-1] - Yj[0] for _, Yj in demos], axis=0)
        floor = 0.1 * max(float(np.ptp(Yj, axis=0).max()) for _, Yj in demos) or 1e-3
        rows, targets, gains, starts, goals, vels, taus = [], [], [], [], [], [], []
        for j, ((tj, Yj), Vj, Aj) in enumerate(zip(demos, Vs, As)):
            name = f"demonstration {j}"
            Vj = np.gradient(Yj, tj, axis=0, edge_order=2) if Vj is None else \
                check_demo(tj, Vj, self.n_dims, name + " velocities")[1]
            tau = float(tj[-1])
            y0, g, v0 = Yj[0], Yj[-1], Vj[0]
            if method == "forcing":
                Aj = np.gradient(Vj, tj, axis=0, edge_order=2) if Aj is None else \
                    check_demo(tj, Aj, self.n_dims, name + " accelerations")[1]
                rows.append(self.features(self.phase(tj, tau)))
                targets.append(tau ** 2 * Aj - self.alpha * (self.beta * (g - Yj) - tau * Vj))
            else:
                m = self._compute_maps(tj, tau)
                base = np.outer(m.start_y, y0) + np.outer(m.vel_y, tau * v0) + np.outer(m.goal_y, g)
                rows.append(m.phi_y)
                targets.append(Yj - base)
            gain = goal_gain(g - y0, amplitude, floor) if self.goal_scaling else 1.0
            gains.append(np.broadcast_to(gain, (tj.size, self.n_dims)))
            starts.append(y0)
            goals.append(g)
            vels.append(v0)
            taus.append(tau)
        F = np.concatenate(rows)
        b = np.concatenate(targets)
        k = np.concatenate(gains)
        if np.all(k == 1.0):
            self.weights = ridge_fit(F, b, ridge).T.copy()
        else:   # demos with different gains: one regression per dimension on rows k_jd·F_j
            self.weights = np.stack([ridge_fit(k[:, d, None] * F, b[:, d, None], ridge)[:, 0]
                                     for d in range(self.n_dims)])
        self.amplitude = amplitude
        self.floor = floor
        self.start = np.mean(starts, axis=0)
        self.goal = np.mean(goals, axis=0)
        self.start_velocity = np.mean(vels, axis=0)
        self.duration = float(np.mean(taus))
        t0 = np.asarray(ts[0], dtype=float)
        self.dt = float((t0[-1] - t0[0]) / (t0.size - 1))
        self.reset()
        return self

    def _scaled(self, W: np.ndarray, g: np.ndarray, y0: np.ndarray) -> np.ndarray:
        """Weights with the goal-scaling gain applied, ``k[pop, n, None]·W`` (``W`` itself when off)."""
        return W * self.forcing_gain(g, y0)[:, :, None] if self.goal_scaling else W

    # ------------------------------------------------------------------ rollouts
    def _check_batch(self, W: np.ndarray | None) -> np.ndarray:
        if W is None:
            return self.weights[None]
        W = np.asarray(W, dtype=float)
        if W.ndim == 2 and W.shape[1] == self.n_dims * self.n_basis:
            W = W.reshape(W.shape[0], self.n_dims, self.n_basis)
        if W.ndim != 3 or W.shape[1:] != (self.n_dims, self.n_basis):
            raise DMPError(f"weights must have shape (pop, {self.n_dims}, {self.n_basis}) or "
                           f"(pop, {self.n_dims * self.n_basis}), got {W.shape}")
        if not np.all(np.isfinite(W)):
            raise DMPError("weights must be finite")
        return W

    def _boundary(self, values: Any, default: np.ndarray, name: str, pop: int) -> np.ndarray:
        if values is None:
            return np.broadcast_to(default, (pop, self.n_dims))
        a = np.asarray(values, dtype=float)
        if a.ndim <= 1:
            return np.broadcast_to(as_vector(a, self.n_dims, name), (pop, self.n_dims))
        if a.shape != (pop, self.n_dims) or not np.all(np.isfinite(a)):
            raise DMPError(f"{name} must be finite with shape ({self.n_dims},) or ({pop}, {self.n_dims}), "
                           f"got {a.shape}")
        return a

    def rollout_batch(self, W: np.ndarray | None = None, *, t_end: float | None = None, goal: Any = None,
                      start: Any = None, start_velocity: Any = None,
                      return_velocity: bool = False) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
        """Open-loop rollouts of a population ``W [pop, n_dims, n_basis]`` → ``Y [pop, T, n_dims]``.

        One matrix product through the weights→trajectory map ``Y = Y0 + Φ·w`` (no coupling
        term: use :meth:`integrate` for that).  ``goal``/``start``/``start_velocity`` may be
        given per member ``[pop, n_dims]``.  With ``return_velocity`` also returns ``Ẏ``.
        """
        W = self._check_batch(W)
        pop = W.shape[0]
        m = self.maps(t_end)
        y0 = self._boundary(start, self.start, "start", pop)
        z0 = self._duration * self._boundary(start_velocity, self.start_velocity, "start_velocity", pop)
        g = self._boundary(goal, self.goal, "goal", pop)
        WT = self._scaled(W, g, y0).transpose(0, 2, 1)
        same = start is None and start_velocity is None and goal is None

        def assemble(a: np.ndarray, b: np.ndarray, c: np.ndarray, phi: np.ndarray) -> np.ndarray:
            out = np.matmul(phi, WT, out=np.empty((pop, a.size, self.n_dims)))
            if same:
                out += np.outer(a, y0[0]) + np.outer(b, z0[0]) + np.outer(c, g[0])
            else:
                out += a[None, :, None] * y0[:, None] + b[None, :, None] * z0[:, None] + c[None, :, None] * g[:, None]
            return out

        Y = assemble(m.start_y, m.vel_y, m.goal_y, m.phi_y)
        if not return_velocity:
            return Y
        Yd = assemble(m.start_z, m.vel_z, m.goal_z, m.phi_z) / self._duration
        return Y, Yd

    def rollout(self, t_end: float | None = None, return_velocity: bool = False):
        """Open-loop rollout of the current weights: ``Y [T, n_dims]`` (and ``Ẏ``) at :meth:`times`."""
        out = self.rollout_batch(None, t_end=t_end, return_velocity=return_velocity)
        return (out[0][0], out[1][0]) if return_velocity else out[0]

    def _step_matrices(self) -> tuple[tuple[float, float, float, float], tuple[float, float], tuple[float, float]]:
        Ad, G0, G1 = self._grid_steps(np.array([0.0, self._dt]), self._duration)
        return tuple(Ad[0].ravel().tolist()), tuple(G0[0].tolist()), tuple(G1[0].tolist())

    def integrate(self, W: np.ndarray | None = None, *, t_end: float | None = None,
                  coupling: Coupling | None = None, goal: Any = None, start: Any = None,
                  start_velocity: Any = None) -> tuple[np.ndarray, np.ndarray]:
        """Step-by-step rollout of a population with an optional coupling term ``C(y, z, t)``.

        Returns ``Y, Ẏ [pop, T, n_dims]``.  Without coupling it equals :meth:`rollout_batch`
        (same exact discretisation); with it, ``C`` is evaluated on the batch ``[pop, n_dims]``
        and held over each step.  ``coupling`` defaults to the attribute :attr:`coupling`.
        """
        W = self._check_batch(W)
        pop = W.shape[0]
        Y, Z, _ = self._integrate(W, self.times(t_end), self.coupling if coupling is None else coupling,
                                  self._boundary(goal, self.goal, "goal", pop),
                                  self._boundary(start, self.start, "start", pop),
                                  self._boundary(start_velocity, self.start_velocity, "start_velocity", pop))
        return Y, Z / self._duration

    def _integrate(self, W: np.ndarray, t: np.ndarray, coupling: Coupling | None, g: np.ndarray,
                   y0: np.ndarray, v0: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray | float]:
        """``Y, Z [pop, T, n]`` and the coupling values ``C`` at every sample (0.0 without coupling)."""
        tau = self._duration
        forcing = np.matmul(self.features(self.phase(t)), self._scaled(W, g, y0).transpose(0, 2, 1))
        u = forcing + self.alpha * self.beta * g[:, None]
        (a00, a01, a10, a11), (b0, c0), (b1, c1) = self._step_matrices()
        Y = np.empty_like(u)
        Z = np.empty_like(u)
        C = np.zeros_like(u) if coupling is not None else 0.0
        Y[:, 0] = y0
        Z[:, 0] = tau * v0
        for k in range(t.size - 1):
            y, z = Y[:, k], Z[:, k]
            uk = u[:, k]
            du = u[:, k + 1] - uk
            if coupling is not None:
                C[:, k] = coupling(y, z, float(t[k]))
                uk = uk + C[:, k]
            Y[:, k + 1] = a00 * y + a01 * z + b0 * uk + b1 * du
            Z[:, k + 1] = a10 * y + a11 * z + c0 * uk + c1 * du
        if coupling is not None:
            C[:, -1] = coupling(Y[:, -1], Z[:, -1], float(t[-1]))
        return Y, Z, C

    def acceleration(self, y: np.ndarray, yd: np.ndarray, forcing: np.ndarray, goal: np.ndarray,
                     coupling: np.ndarray | float = 0.0) -> np.ndarray:
        """``ÿ = (α(β(g − y) − τẏ) + s·f + C)/τ²`` (the transformation system solved for ÿ)."""
        tau = self._duration
        return (self.alpha * (self.beta * (goal - y) - tau * yd) + forcing + coupling) / tau ** 2

    # ------------------------------------------------------------------ closed loop
    def _observe(self, obs: Any) -> tuple[np.ndarray, np.ndarray]:
        if isinstance(obs, Mapping):
            p, v = obs["position"], obs["velocity"]
        else:
            a = np.asarray(obs, dtype=float).ravel()
            if a.size < 2 * self.n_dims:
                raise DMPError(f"observation must hold position and velocity ({2 * self.n_dims} numbers), "
                               f"got {a.size}")
            p, v = a[:self.n_dims], a[self.n_dims:2 * self.n_dims]
        return as_vector(p, self.n_dims, "observed position"), as_vector(v, self.n_dims, "observed velocity")

    def reset(self, obs: Any = None) -> None:
        """Start an execution: from the observed position and velocity, or from ``start``/``start_velocity``.

        ``obs`` is a mapping with ``"position"`` and ``"velocity"`` or a flat array ``[p, v, ...]``.
        """
        if obs is None:
            p, v = self.start, self.start_velocity
        else:
            p, v = self._observe(obs)
        self._k = 0
        self._y = p.copy()
        self._z = self._duration * v
        self._gain = self.forcing_gain(self.goal, p)

    @property
    def time(self) -> float:
        """Execution time of the current :meth:`act` sequence."""
        return self._k * self._dt

    def act(self, obs: Any) -> np.ndarray:
        """Tracking command toward the DMP's desired state (module doc); then advance the DMP by ``dt``.

        The goal-scaling gain is fixed at :meth:`reset`; a goal changed mid-execution moves the attractor.
        """
        p, v = self._observe(obs)
        tau = self._duration
        t0, t1 = self._k * self._dt, (self._k + 1) * self._dt
        f0, f1 = self.features(self.phase(np.array([t0, t1]))) @ (self._gain[:, None] * self.weights).T
        y, z = self._y, self._z
        c = 0.0 if self.coupling is None else np.asarray(self.coupling(y, z, t0), dtype=float)
        yd = z / tau
        ydd = self.acceleration(y, yd, f0, self.goal, c)
        if self.control == "force":
            u = (self.kp * (y - p) + self.kd * (yd - v) + self.feedforward * ydd) / self.action_scale
        else:
            u = (yd + self.kp * (y - p)) / self.action_scale
        if self.action_limit is not None:
            u = np.clip(u, -self.action_limit, self.action_limit)
        (a00, a01, a10, a11), (b0, c0), (b1, c1) = self._step_matrices()
        u0 = self.alpha * self.beta * self.goal + f0 + c
        du = f1 - f0
        self._y = a00 * y + a01 * z + b0 * u0 + b1 * du
        self._z = a10 * y + a11 * z + c0 * u0 + c1 * du
        self._k += 1
        return u

    def rollout_closed_loop(self, W: np.ndarray | None, plant: Plant, *, position: Any = None, velocity: Any = None,
                            t_end: float | None = None, goal: Any = None) -> ClosedLoopResult:
        """Batched closed-loop tracking: every member's agent follows its own DMP with :meth:`act`'s law.

        ``plant(p, v, u) -> (p, v)`` advances all agents ``[pop, n_dims]`` by ``dt`` (e.g.
        :class:`PointMass`).  The DMPs start at ``start``/``start_velocity`` and the agents at
        ``position``/``velocity`` (default: the same).  Equals ``reset`` + a loop of :meth:`act`
        per member; the coupling attribute is honoured (desired states via :meth:`integrate`).
        """
        W = self._check_batch(W)
        pop, n_dims = W.shape[0], self.n_dims
        g = self._boundary(goal, self.goal, "goal", pop)
        y0 = np.broadcast_to(self.start, (pop, n_dims))
        v0 = np.broadcast_to(self.start_velocity, (pop, n_dims))
        t = self.times(t_end)
        # desired states, time-major [T, pop, n]: one matrix product each through the maps
        Wk = self._scaled(W, g, y0).reshape(pop * n_dims, self.n_basis).T
        m = self.maps(t_end)
        T = t.size
        forcing = (m.features @ Wk).reshape(T, pop, n_dims)
        if self.coupling is None:
            z0 = self._duration * v0
            if goal is None:
                def base(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
                    return (np.outer(a, self.start) + np.outer(b, z0[0]) + np.outer(c, self.goal))[:, None]
            else:
                def base(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
                    return a[:, None, None] * y0 + b[:, None, None] * z0 + c[:, None, None] * g
            pos_d = (m.phi_y @ Wk).reshape(T, pop, n_dims)
            pos_d += base(m.start_y, m.vel_y, m.goal_y)
            vel_d = (m.phi_z @ Wk).reshape(T, pop, n_dims)
            vel_d += base(m.start_z, m.vel_z, m.goal_z)
            vel_d /= self._duration
            c = 0.0
        else:
            pos_d, z_d, c = (np.ascontiguousarray(a.transpose(1, 0, 2))
                             for a in self._integrate(W, t, self.coupling, g, y0, v0))
            vel_d = z_d / self._duration
        acc_d = self.acceleration(pos_d, vel_d, forcing, g, c)
        return track(plant, t, self._boundary(position, self.start, "position", pop),
                     self._boundary(velocity, self.start_velocity, "velocity", pop), pos_d, vel_d, acc_d,
                     control=self.control, kp=self.kp, kd=self.kd, feedforward=self.feedforward,
                     action_scale=self.action_scale, action_limit=self.action_limit)
