"""Guided policy search, simplified: iLQR trajectories distilled into an MLP policy, alternating.

After Levine & Koltun 2013, "Guided Policy Search", and Levine & Abbeel 2014, "Learning Neural
Network Policies with Guided Policy Search under Unknown Dynamics": trajectory optimisation
guides the supervised training of a neural-network policy, and the trajectories are in turn
re-optimised to stay close to what the policy does.  The penalty on the policy's actions is
that of Mordatch & Todorov 2014, "Combining the benefits of function approximation and
trajectory optimization".  Here, from starts ``x_0^j``, on a known (or learned) model ``f``:

1. **Trajectories.**  Receding-horizon control-limited iLQR (:class:`skills.lqr.MPC`) on the
   model minimises ``J = Σ_t (x_t − r)ᵀQ(x_t − r) + u_tᵀRu_t + (x_T − r)ᵀQ_f(x_T − r)`` from
   each start over ``horizon`` steps; step ``t`` comes with its plan's affine controller,
   re-centred on the visited state, ``u_t(x) = clip(ū_t + K_t(x − x_t))``.
2. **Supervised step.**  The MLP ``π_θ`` minimises the mean squared error
   ``Σ_{j,t,i} ‖π_θ(x̃) − u_t^j(x̃)‖²`` over the visited states ``x̃ = x_t^j`` and
   ``samples`` perturbed ones ``x̃ = x_t^j + σ ⊙ ξ``, ``ξ ~ N(0, I)``, each labelled by its
   trajectory's controller (the controllers' neighbourhoods, as the linear-Gaussian
   controllers of GPS supply them), by full-batch Adam, continuing from the last round's weights;
   with ``aggregate`` on the samples of every round so far, else on the current round's.
3. **Re-optimisation with the penalty.**  Each trajectory is optimised again from its start on
   ``J_λ = J + λ Σ_t ‖u_t − π_θ(x_t)‖²`` with ``π_θ`` frozen.  The planner's control is the
   offset ``v_t = u_t − π_θ(x_t)`` (so ``u = clip(π_θ(x) + v)``; the penalty is on ``v``, which
   differs from ``u − π_θ(x)`` only where the clip binds; each plan starts from ``v = 0``, the
   policy's own actions) and its state is
   ``(x_t, u_{t−1})``, the last control carried along so that the effort ``u_tᵀRu_t`` is a
   quadratic state cost one step later (``Q̃ = diag(Q, R)``, ``Q̃_f = diag(Q_f, R)``,
   ``R̃ = λI``): ``J_λ`` is then exactly the quadratic cost of :class:`skills.lqr.QuadraticCost`.
   As ``λ → ∞``, ``v → 0`` and the trajectory becomes the policy's own rollout.  The
   controller is ``u_t(x) = clip(π_θ(x) + v̄_t + K_t(x − x_t))``.
4. Alternate 2 and 3, ``λ`` growing by ``penalty_growth`` each time from ``penalty``,
   ``rounds`` supervised steps in all (the last one gives the policy).

The result, :class:`DistilledPolicy`, is a skill (``act(obs)``) for
:meth:`options.option.Option.from_skill`.
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch
from torch import nn

from worlds.validation import LIMITS, declare, declare_fields, integer, sizes

from options.core.checks import check_count, check_positive

from .base import Skill
from .lqr import MPC, MPCConfig, QuadraticCost
from .policies import mlp


def _limits(u_min: Any, u_max: Any, m: int) -> tuple[np.ndarray, np.ndarray]:
    lo = np.broadcast_to(np.asarray(u_min, dtype=float), (m,)).copy()
    hi = np.broadcast_to(np.asarray(u_max, dtype=float), (m,)).copy()
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(lo < hi)):
        raise ValueError(f"u_min and u_max must be finite with u_min < u_max, got {u_min!r} and {u_max!r}")
    return lo, hi


class DistilledPolicy(Skill):
    """``π_θ(x) = clip(c + s ⊙ MLP_θ(x / d), u_min, u_max)``, ``c, s`` the middle and half-width of the box.

    A deterministic float64 MLP (:func:`skills.policies.mlp`, tanh hidden layers; ``hidden=()``
    is affine), initialised by ``torch.manual_seed(seed)``; ``obs_scale`` is ``d`` (default ones),
    a fixed per-dimension input scale.
    """

    kind = "gps_policy"
    version = 1

    @declare(obs_dim=integer(ge=1, le=LIMITS["width"]), act_dim=integer(ge=1, le=LIMITS["width"]),
             hidden=sizes(le=LIMITS["width"]), seed=integer(ge=0))
    def __init__(self, obs_dim: int, act_dim: int, u_min: Any, u_max: Any, hidden: Sequence[int] = (32, 32),
                 obs_scale: Any = None, seed: int = 0):
        self.obs_dim, self.act_dim = obs_dim, act_dim
        self.lo, self.hi = _limits(u_min, u_max, self.act_dim)
        self.hidden = list(hidden)
        d = np.ones(self.obs_dim) if obs_scale is None else np.asarray(obs_scale, dtype=float)
        if d.shape != (self.obs_dim,) or not np.all(np.isfinite(d)) or np.any(d <= 0):
            raise ValueError(f"obs_scale must be {self.obs_dim} finite numbers > 0, got {obs_scale!r}")
        self.obs_scale = d
        self.seed = seed
        torch.manual_seed(self.seed)
        self.net = mlp([self.obs_dim, *self.hidden, self.act_dim])
        self._mid = torch.as_tensor((self.hi + self.lo) / 2)
        self._half = torch.as_tensor((self.hi - self.lo) / 2)
        self._scale = torch.as_tensor(self.obs_scale)

    def config(self) -> dict[str, Any]:
        return {"obs_dim": self.obs_dim, "act_dim": self.act_dim, "u_min": self.lo.tolist(),
                "u_max": self.hi.tolist(), "hidden": self.hidden, "obs_scale": self.obs_scale.tolist(),
                "seed": self.seed}

    def get_params(self) -> np.ndarray:
        return nn.utils.parameters_to_vector(self.net.parameters()).detach().numpy().astype(float)

    def set_params(self, theta: Any) -> None:
        theta = self.check_params(theta)
        nn.utils.vector_to_parameters(torch.as_tensor(theta, dtype=torch.float64), self.net.parameters())

    def _raw(self, states: torch.Tensor) -> torch.Tensor:
        return self._mid + self._half * self.net(states / self._scale)

    def _states(self, states: Any) -> np.ndarray:
        x = np.asarray(states, dtype=float)
        if x.ndim != 2 or x.shape[1] != self.obs_dim or not np.all(np.isfinite(x)):
            raise ValueError(f"states must be a finite array of shape (N, {self.obs_dim}), got shape {x.shape}")
        return x

    def batch_act(self, states: Any) -> np.ndarray:
        """Actions ``(N, act_dim)`` for states ``(N, obs_dim)``."""
        x = self._states(states)
        with torch.no_grad():
            u = self._raw(torch.as_tensor(x)).numpy()
        return np.clip(u, self.lo, self.hi)

    def act(self, obs: Any) -> np.ndarray:
        """The action ``(act_dim,)`` at one state ``obs (obs_dim,)``."""
        return self.batch_act(np.asarray(obs, dtype=float).reshape(1, -1))[0]

    def fit(self, states: Any, actions: Any, epochs: int = 1000, lr: float = 3e-3) -> float:
        """Minimise ``mean ‖c + s ⊙ MLP(x / d) − u‖²`` over the rows by ``epochs`` full-batch Adam steps.

        Returns the final loss.
        """
        x = torch.as_tensor(self._states(states))
        u = np.asarray(actions, dtype=float)
        if u.shape != (x.shape[0], self.act_dim) or not np.all(np.isfinite(u)):
            raise ValueError(f"actions must be a finite array of shape ({x.shape[0]}, {self.act_dim}), got {u.shape}")
        y = torch.as_tensor(u)
        opt = torch.optim.Adam(self.net.parameters(), lr=check_positive(lr, "lr"))
        for _ in range(check_count(epochs, "epochs", optional=False)):
            opt.zero_grad()
            loss = ((self._raw(x) - y) ** 2).sum(dim=1).mean()
            loss.backward()
            opt.step()
        with torch.no_grad():
            return float(((self._raw(x) - y) ** 2).sum(dim=1).mean())


@dataclass
class GuidingTrajectory:
    """An optimised trajectory ``X (T+1, n)``, ``U (T, m)`` and its controller
    ``u_t(x) = clip(π_ref(x) + V_t + K_t(x − X_t))`` (``π_ref = 0`` when ``reference`` is ``None``)."""

    X: np.ndarray
    U: np.ndarray
    V: np.ndarray
    K: np.ndarray
    cost: float
    lo: np.ndarray
    hi: np.ndarray
    reference: DistilledPolicy | None = None

    def action(self, t: int, states: np.ndarray) -> np.ndarray:
        """The controller's actions ``(N, m)`` at time ``t`` for states ``(N, n)``."""
        base = 0.0 if self.reference is None else self.reference.batch_act(states)
        return np.clip(base + self.V[t] + (states - self.X[t]) @ self.K[t].T, self.lo, self.hi)


def guiding_trajectory(dynamics: Callable, cost: QuadraticCost, x0: Any, u_min: Any, u_max: Any,
                       policy: DistilledPolicy | None = None, penalty: float = 0.0, horizon: int = 100,
                       mpc: MPCConfig | None = None) -> GuidingTrajectory:
    """A ``horizon``-step trajectory from ``x0`` optimised on ``J_λ`` (see the module, step 3) by
    receding-horizon iLQR (:class:`skills.lqr.MPC`), and its controller.

    With ``policy=None`` this is MPC on ``J`` (step 1); with a policy, ``penalty`` ``λ`` must be
    > 0.  ``dynamics(X (N, n), U (N, m))`` is batched.  The controller at step ``t`` is the plan's
    affine law ``v = v̄ + K(z − z̄)`` re-centred on the visited state.
    """
    lam = check_positive(penalty, "penalty", allow_zero=True)
    lo, hi = _limits(u_min, u_max, cost.m)
    T = check_count(horizon, "horizon", optional=False)
    ref = None if policy is None else copy.deepcopy(policy)
    if ref is not None and not isinstance(ref, DistilledPolicy):
        raise TypeError(f"policy must be a DistilledPolicy or None, got {policy!r}")

    def base(X: np.ndarray) -> np.ndarray | float:
        return 0.0 if ref is None else ref.batch_act(X)

    n, m = cost.n, cost.m
    if ref is None:
        planner = MPC(dynamics, cost, lo, hi, mpc or MPCConfig(horizon=30, replan_every=5, iterations=10))
    else:
        if lam == 0.0:
            raise ValueError("penalty must be > 0 when a policy is given, got 0.0")

        def augmented(Z: np.ndarray, V: np.ndarray) -> np.ndarray:
            U = np.clip(ref.batch_act(Z[:, :n]) + V, lo, hi)
            return np.concatenate([dynamics(Z[:, :n], U), U], axis=1)

        blocks = np.zeros((n + m, n + m))
        Qa, Qfa = blocks.copy(), blocks.copy()
        Qa[:n, :n], Qa[n:, n:], Qfa[:n, :n], Qfa[n:, n:] = cost.Q, cost.R, cost.Q_f, cost.R
        r = np.asarray(cost.x_ref)
        ref_a = np.concatenate([r, np.zeros(r.shape[:-1] + (m,))], axis=-1)
        planner = MPC(augmented, QuadraticCost(Qa, lam * np.eye(m), Qfa, ref_a), lo - hi, hi - lo,
                      mpc or MPCConfig(horizon=30, replan_every=5, iterations=10))
    planner.reset()
    x = np.asarray(x0, dtype=float).reshape(n)
    u_prev = np.zeros(m)
    X, U, V, K = [x], [], [], []
    for _ in range(T):
        z = x if ref is None else np.concatenate([x, u_prev])
        planner.act(z)
        plan, i = planner.plan, planner.age - 1
        V.append(plan.U[i] + plan.K[i] @ (z - plan.X[i]))
        K.append(plan.K[i][:, :n])
        u = np.clip(base(x[None]) + V[-1], lo, hi).reshape(m)
        U.append(u)
        x = np.asarray(dynamics(x[None], u[None]), dtype=float)[0]
        X.append(x)
        u_prev = u
    Xa, Ua = np.array(X), np.array(U)
    return GuidingTrajectory(Xa, Ua, np.array(V), np.array(K), cost.total(Xa, Ua), lo, hi, ref)


@declare_fields()
@dataclass
class GPSConfig:
    """Settings of :func:`guided_policy_search` (see the module for each step)."""

    horizon: int = 100
    rounds: int = 3
    penalty: float = 0.01
    penalty_growth: float = 10.0
    mpc: MPCConfig = field(default_factory=lambda: MPCConfig(horizon=30, replan_every=5, iterations=10))
    hidden: tuple[int, ...] = (32, 32)
    obs_scale: Any = None
    epochs: int = 1500
    lr: float = 3e-3
    samples: int = 3
    noise: Any = 0.05
    aggregate: bool = False
    seed: int = 0

    def __post_init__(self) -> None:
        if not isinstance(self.mpc, MPCConfig):
            raise TypeError(f"mpc must be an MPCConfig, got {self.mpc!r}")
        for name in ("horizon", "rounds", "epochs"):
            setattr(self, name, check_count(getattr(self, name), name, optional=False))
        if isinstance(self.samples, (bool, np.bool_)) or not isinstance(self.samples, (int, np.integer)) \
                or self.samples < 0:
            raise ValueError(f"samples must be an integer ≥ 0, got {self.samples!r}")
        self.penalty = check_positive(self.penalty, "penalty")
        self.penalty_growth = check_positive(self.penalty_growth, "penalty_growth")
        self.lr = check_positive(self.lr, "lr")
        noise = np.asarray(self.noise, dtype=float)
        if noise.ndim > 1 or not np.all(np.isfinite(noise)) or np.any(noise < 0):
            raise ValueError(f"noise must be a scalar or vector of finite stds ≥ 0, got {self.noise!r}")
        self.hidden = tuple(check_count(h, "hidden size", optional=False) for h in self.hidden)
        if not isinstance(self.aggregate, (bool, np.bool_)):
            raise ValueError(f"aggregate must be a bool, got {self.aggregate!r}")


@dataclass
class GPSResult:
    """The distilled ``policy``, the last ``trajectories``, the supervised ``losses`` per round and the
    ``penalties`` used."""

    policy: DistilledPolicy
    trajectories: list[GuidingTrajectory]
    losses: list[float]
    penalties: list[float]


def guiding_samples(trajectories: Sequence[GuidingTrajectory], samples: int, noise: Any,
                    rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """States and labels: each nominal state with its control, and ``samples`` Gaussian perturbations
    (std ``noise`` per dimension) of it labelled by the trajectory's controller."""
    S, A = [], []
    for traj in trajectories:
        T, n = traj.U.shape[0], traj.X.shape[1]
        S.append(traj.X[:T])
        A.append(traj.U)
        if samples:
            Xp = traj.X[:T, None, :] + np.asarray(noise, dtype=float) * rng.standard_normal((T, samples, n))
            flat = Xp.reshape(-1, n)
            base = 0.0 if traj.reference is None else traj.reference.batch_act(flat).reshape(T, samples, -1)
            dx = Xp - traj.X[:T, None, :]
            U = base + traj.V[:, None, :] + np.einsum("tmn,tsn->tsm", traj.K, dx)
            S.append(flat)
            A.append(np.clip(U, traj.lo, traj.hi).reshape(T * samples, -1))
    return np.concatenate(S), np.concatenate(A)


def guided_policy_search(dynamics: Callable, cost: QuadraticCost, starts: Any, u_min: Any, u_max: Any,
                         config: GPSConfig | None = None) -> GPSResult:
    """The alternation of the module from the rows of ``starts (J, n)``; the distilled policy and the last trajectories.

    ``dynamics(X (N, n), U (N, m)) -> (N, n)`` is batched (numpy).  Reproducible from ``config.seed``.
    """
    if not callable(dynamics):
        raise TypeError(f"dynamics must be callable, got {dynamics!r}")
    cfg = config or GPSConfig()
    x0s = np.asarray(starts, dtype=float)
    if x0s.ndim != 2 or x0s.shape[1] != cost.n or x0s.shape[0] < 1 or not np.all(np.isfinite(x0s)):
        raise ValueError(f"starts must be a finite array of shape (J ≥ 1, {cost.n}), got shape {x0s.shape}")
    lo, hi = _limits(u_min, u_max, cost.m)
    noise = np.broadcast_to(np.asarray(cfg.noise, dtype=float), (cost.n,))
    rng = np.random.default_rng(cfg.seed)
    policy = DistilledPolicy(cost.n, cost.m, lo, hi, cfg.hidden, cfg.obs_scale, cfg.seed)
    trajs = [guiding_trajectory(dynamics, cost, x0, lo, hi, None, 0.0, cfg.horizon, cfg.mpc) for x0 in x0s]
    losses, penalties, data = [], [], []
    for k in range(cfg.rounds):
        data = (data if cfg.aggregate else []) + [guiding_samples(trajs, cfg.samples, noise, rng)]
        S, A = np.concatenate([d[0] for d in data]), np.concatenate([d[1] for d in data])
        losses.append(policy.fit(S, A, cfg.epochs, cfg.lr))
        if k == cfg.rounds - 1:
            break
        lam = cfg.penalty * cfg.penalty_growth ** k
        penalties.append(lam)
        trajs = [guiding_trajectory(dynamics, cost, x0, lo, hi, policy, lam, cfg.horizon, cfg.mpc) for x0 in x0s]
    return GPSResult(policy, trajs, losses, penalties)
