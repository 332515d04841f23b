"""Micro-data swing-up of PILCO's cart-pole: trials of the real world, a GP model, iLQR on it.

**The loop** (:func:`swingup_trials`), one real 4-s episode (40 steps) at a time:

1. the first trial applies independent uniform actions in [−1, 1] (seeded);
2. a GP (:func:`skillworks.tasks.cartpole.model.fit_dynamics`) is fitted on every transition so far;
3. control-limited iLQR (:func:`skills.lqr.ilqr`) on the GP's mean ``s' = s + μ(φ(s), a)`` plans a
   40-step swing-up from the mean start ``s = 0`` with the quadratic cost
   ``Σ_t (s_t − r)ᵀQ(s_t − r) + 0.1 a_t²``, ``r = (0, 0, π, 0)``, ``Q = diag(1, 0.1, 1, 0.1)``,
   ``Q_f = 10 Q``; it is solved twice, warm-started from the last trial's plan and from small seeded
   random actions, and of the two controllers the one with the lower **expected** saturating cost
   under the GP's uncertainty (:func:`~skillworks.tasks.cartpole.model.expected_cost`, 20
   particles, common random numbers) is kept;
4. the controller is the plan's time-varying feedback law (:class:`FeedbackPlan`),
   ``a_t = clip(ū_t + K_t (s_t − x̄_t), −1, 1)``; it runs the next real trial, and is scored on
   100 held-out starts (:func:`success_rate`); stop when it solves at least 90 % of them, else go to 2.

A start is **solved** (:func:`solved`) when the pole's tip stays within 0.15 m of the upright tip
for the last second of the episode (the 11 states at 3.0, 3.1, …, 4.0 s).  The reported count is
the number of real trials run, the random one and the one of the scoring controller included
(the held-out starts are a test, not data).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from worlds.validation import declare_fields

from options.core.checks import check_count, check_positive
from skills.dynamics import GPModel, TransitionBuffer
from skills.lqr import ILQRConfig, QuadraticCost, ilqr
from worlds.cartpole_swingup import DT, MAX_FORCE, CartPoleSwingUpEnv, rk4_step, tip_distance

from skillworks.commands import check_seed_value

from .model import common_noise, expected_cost, features, fit_dynamics

HOLD_STEPS = 10
"""The last second (10 steps of 0.1 s) during which a solved start's tip stays near upright."""
TOLERANCE = 0.15
"""The largest tip distance (m) from the upright tip over the last second of a solved start."""
HELD_OUT_SEED = 10 ** 6
"""Reset seeds ``HELD_OUT_SEED + i`` of the held-out starts."""


def swingup_cost() -> QuadraticCost:
    """The planning cost of the module on ``s = (x, ẋ, θ, θ̇)``, reference ``(0, 0, π, 0)``."""
    Q = np.diag([1.0, 0.1, 1.0, 0.1])
    return QuadraticCost(Q, 0.1 * np.eye(1), Q_f=10 * Q, x_ref=np.array([0.0, 0.0, np.pi, 0.0]))


@dataclass
class FeedbackPlan:
    """A plan ``x̄ (T+1, 4)``, ``ū (T, 1)`` with gains ``K (T, 1, 4)``: ``a_t = clip(ū_t + K_t(s_t − x̄_t), −1, 1)``."""

    X: np.ndarray
    U: np.ndarray
    K: np.ndarray

    def act_batch(self, states: np.ndarray, t: int) -> np.ndarray:
        """Actions ``(N, 1)`` for states ``(N, 4)`` at step ``t`` (past the plan: its last gains and control)."""
        t = min(t, len(self.U) - 1)
        return np.clip(self.U[t] + (np.asarray(states) - self.X[t]) @ self.K[t].T, -1.0, 1.0)

    def __call__(self, states: torch.Tensor, t: int) -> torch.Tensor:
        """:meth:`act_batch` on torch states (for :func:`~skillworks.tasks.cartpole.model.expected_cost`)."""
        t = min(t, len(self.U) - 1)
        u = torch.as_tensor(self.U[t]) + (states - torch.as_tensor(self.X[t])) @ torch.as_tensor(self.K[t]).T
        return torch.clamp(u, -1.0, 1.0)


@declare_fields()
@dataclass
class SwingUpConfig:
    """Settings of :func:`swingup_trials`."""

    max_trials: int = 10
    held_out: int = 100
    success: float = 0.9
    """The fraction of held-out starts a controller must solve."""
    gp_iterations: int = 50
    ilqr_iterations: int = 100
    particles: int = 20

    def __post_init__(self) -> None:
        for name in ("max_trials", "held_out", "gp_iterations", "ilqr_iterations", "particles"):
            setattr(self, name, check_count(getattr(self, name), name, optional=False))
        self.success = check_positive(self.success, "success")
        if self.success > 1:
            raise ValueError(f"success must be a fraction in (0, 1], got {self.success!r}")


def model_dynamics(gp: GPModel) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    """The GP's mean step ``(S (N, 4), A (N, 1)) ↦ S + μ(φ(S), A)``, batched, for iLQR."""
    def step(S: np.ndarray, A: np.ndarray) -> np.ndarray:
        return S + gp.posterior(np.concatenate([features(S), A], axis=1))[0]
    return step


def plan(gp: GPModel, U0: np.ndarray, iterations: int = 100) -> FeedbackPlan:
    """iLQR on the GP's mean from ``s = 0`` with initial actions ``U0 (T, 1)``, actions in [−1, 1]."""
    res = ilqr(model_dynamics(gp), swingup_cost(), np.zeros(4), U0, -1.0, 1.0, ILQRConfig(max_iter=iterations))
    return FeedbackPlan(res.X, res.U, res.K)


def held_out_starts(n: int = 100) -> np.ndarray:
    """The starts ``(n, 4)`` of the world's resets with seeds ``HELD_OUT_SEED + i``."""
    env = CartPoleSwingUpEnv()
    return np.array([env.reset(seed=HELD_OUT_SEED + i)[0] for i in range(check_count(n, "n", optional=False))])


def solved(distances: Any) -> np.ndarray:
    """Per episode (rows of tip distances at 0, 0.1, …, 4 s), whether the last second stays within 0.15 m."""
    d = np.atleast_2d(np.asarray(distances, dtype=float))
    return np.all(d[:, -(HOLD_STEPS + 1):] <= TOLERANCE, axis=1)


def distances(act_batch: Callable[[np.ndarray, int], np.ndarray], starts: np.ndarray, steps: int = 40) -> np.ndarray:
    """Tip distances ``(N, steps + 1)`` of the real world (:func:`worlds.cartpole_swingup.rk4_step`) from
    ``starts (N, 4)`` under ``act_batch(states, t)``, all starts at once."""
    s = np.array(starts, dtype=float)
    out = [tip_distance(s)]
    for t in range(steps):
        s = rk4_step(s, MAX_FORCE * np.clip(act_batch(s, t)[:, 0], -1.0, 1.0), DT)
        out.append(tip_distance(s))
    return np.stack(out, axis=1)


def success_rate(controller: FeedbackPlan, starts: np.ndarray) -> float:
    """The fraction of ``starts`` that ``controller`` solves on the real world."""
    return float(np.mean(solved(distances(controller.act_batch, starts))))


def real_trial(env: CartPoleSwingUpEnv, act_batch: Callable[[np.ndarray, int], np.ndarray], seed: int,
               buffer: TransitionBuffer) -> np.ndarray:
    """One real episode from ``env.reset(seed=seed)``; its transitions go into ``buffer``; its tip distances."""
    obs, _ = env.reset(seed=seed)
    d, done, t = [float(tip_distance(obs))], False, 0
    while not done:
        a = np.clip(np.asarray(act_batch(obs[None], t), dtype=float).reshape(1), -1.0, 1.0)
        nxt, _, term, trunc, info = env.step(a.astype(np.float32))
        buffer.add(obs, a, nxt)
        obs, done, t = nxt, term or trunc, t + 1
        d.append(info["distance"])
    return np.array(d)


def swingup_trials(seed: int = 0, config: SwingUpConfig | None = None,
                   progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """The loop of the module; one seed drives the random trial, the trials' starts, the restarts and particles.

    Returns ``trials`` (real trials until a controller solves ``success`` of the held-out starts,
    ``None`` if none does within ``max_trials``), ``success`` (per controller), ``real_solved``
    (per trial), ``data_seconds`` (4 s per trial run) and ``wall_seconds``.
    """
    seed = check_seed_value(seed)
    cfg = config or SwingUpConfig()
    start_time = time.perf_counter()
    rng = np.random.default_rng(seed)
    env, buffer = CartPoleSwingUpEnv(), TransitionBuffer(4, 1)
    starts = held_out_starts(cfg.held_out)
    trial_seeds = rng.integers(0, 2 ** 31, cfg.max_trials)
    first = real_trial(env, lambda s, t: rng.uniform(-1.0, 1.0, (1, 1)), int(trial_seeds[0]), buffer)
    real, success, trials, U = [bool(solved(first)[0])], [], None, np.zeros((env.max_steps, 1))
    while len(real) < cfg.max_trials:
        gp = fit_dynamics(*buffer.arrays(), iterations=cfg.gp_iterations)
        candidates = [plan(gp, U, cfg.ilqr_iterations),
                      plan(gp, rng.uniform(-0.3, 0.3, U.shape), cfg.ilqr_iterations)]
        particles, noise = common_noise(cfg.particles, env.max_steps, env.init_std, int(rng.integers(2 ** 31)))
        with torch.no_grad():
            scores = [float(expected_cost(gp, c, particles, noise)) for c in candidates]
        controller = candidates[int(np.argmin(scores))]
        U = controller.U
        real.append(bool(solved(real_trial(env, controller.act_batch, int(trial_seeds[len(real)]), buffer))[0]))
        success.append(success_rate(controller, starts))
        if progress is not None:
            progress(f"seed {seed} trial {len(real)}: held-out success {success[-1]:.2f}, expected cost "
                     f"{min(scores):.1f}, {time.perf_counter() - start_time:.0f} s")
        if success[-1] >= cfg.success:
            trials = len(real)
            break
    return {"trials": trials, "success": success, "real_solved": real,
            "data_seconds": len(real) * env.max_steps * DT, "wall_seconds": time.perf_counter() - start_time}
