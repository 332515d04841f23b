"""Model-based continuous mountain car in a handful of real episodes.

Gymnasium's ``MountainCarContinuous-v0`` (Moore 1990, "Efficient memory-based learning for
robot control"; Sutton & Barto 2018, "Reinforcement Learning: An Introduction", §10.1) steps
``v' = clip(v + 0.0015·u − 0.0025·cos 3x, ±0.07)``, ``x' = clip(x + v', −1.2, 0.6)`` (and
``v' = 0`` at the left wall), with ``u`` clipped to ±1; an episode ends at ``x ≥ 0.45, v ≥ 0``
(reward +100) or after 999 steps, and every step costs ``0.1·u²``.

**The loop** (:func:`mountaincar_model_based`), one real episode at a time:

1. the first episode applies independent uniform actions in [−1, 1] (seeded);
2. :class:`FeatureLinearModel` is fitted by least squares on every transition so far;
3. shrinking-horizon iLQR-MPC (:func:`deadline_mpc`, a :class:`skills.lqr.MPC` with a deadline) on
   the model drives the real car for the next episode; stop at the first episode whose return is > 90
   (:func:`episodes_until_solved`), else go to 2.

The count is the number of real episodes until and including that one, the random one too.

**Why a feature-linear model.**  The velocity update is exactly linear in the features
``φ = (v, u, cos 3x, 1)``: ``v' = θᵀφ`` with ``θ = (1, 0.0015, −0.0025, 0)``.  Least squares on
the unclipped transitions of one random episode (≈ 1000 rows, four unknowns) therefore recovers
``θ`` to rounding, and the model is right everywhere, also on the hill tops the random episode
never visits — where a GP or a locally weighted regression on ``(x, v, u)``, fitted near the
valley floor, would have to extrapolate.  The clipping bounds are the environment's documented
limits and are applied to the prediction, not learnt.

**The planner.**  The cost is terminal only, ``J = Σ_t u_t² + 100 (x_T − 0.5)²``
(:func:`deadline_cost`): a stage cost pulling ``x`` toward the flag would penalise the back-swing
that the car needs.  The first plan has horizon ``T = 150``; each replan (every 10 steps) keeps
the same deadline, horizon ``max(T − t, 30)``, warm-started with the rest of the previous plan
(padded with its last control).
The very first initial guess is the energy-pumping rollout ``u = sign v`` (``+1`` at ``v = 0``) on
the model, from which iLQR (control limits ±1) trims the action cost.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from options.core.checks import check_count, check_positive
from skills.dynamics import TransitionBuffer, check_rows, check_transitions
from skills.lqr import MPC, MPCConfig, QuadraticCost

from skillworks.commands import check_seed_value

ENV_ID = "MountainCarContinuous-v0"
MIN_POSITION, MAX_POSITION, MAX_SPEED = -1.2, 0.6, 0.07
"""The environment's position and speed limits (Gymnasium's ``Continuous_MountainCarEnv``)."""
SOLVED_RETURN = float(gym.spec(ENV_ID).reward_threshold)
"""A return above this (90) solves the task: Gymnasium's reward threshold for ``MountainCarContinuous-v0``."""


def mountaincar_features(states: Any, actions: Any) -> np.ndarray:
    """``φ = (v, clip(u, ±1), cos 3x, 1)`` for states ``(N, 2)`` = ``(x, v)`` and actions ``(N, 1)``."""
    s, a = check_rows(states, "states", 2), check_rows(actions, "actions", 1)
    if s.shape[0] != a.shape[0]:
        raise ValueError(f"states and actions must have the same number of rows, got {s.shape[0]} and {a.shape[0]}")
    return np.stack([s[:, 1], np.clip(a[:, 0], -1.0, 1.0), np.cos(3.0 * s[:, 0]), np.ones(len(s))], axis=1)


def clipped_step(states: np.ndarray, velocity: np.ndarray) -> np.ndarray:
    """The environment's limits on an unclipped new velocity: ``v' = clip(v', ±0.07)``,
    ``x' = clip(x + v', −1.2, 0.6)``, ``v' = 0`` where ``x' = −1.2`` and ``v' < 0``; rows ``(x', v')``."""
    v = np.clip(velocity, -MAX_SPEED, MAX_SPEED)
    x = np.clip(states[:, 0] + v, MIN_POSITION, MAX_POSITION)
    v = np.where((x <= MIN_POSITION) & (v < 0), 0.0, v)
    return np.stack([x, v], axis=1)


class FeatureLinearModel:
    """``v' = θᵀφ(x, v, u)`` with :func:`mountaincar_features`, by least squares; limits by :func:`clipped_step`.

    ``fit`` uses only the transitions the limits did not touch (``|v'| < 0.07`` and
    ``−1.2 < x' < 0.6``), on which the relation is exact.
    """

    theta: np.ndarray | None = None

    def fit(self, states: Any, actions: Any, next_states: Any) -> FeatureLinearModel:
        """Fit ``θ (4,)``; ``ValueError`` when the unclipped features are rank-deficient."""
        s, a, s2 = check_transitions(states, actions, next_states)
        Phi = mountaincar_features(s, a)
        free = (np.abs(s2[:, 1]) < MAX_SPEED) & (s2[:, 0] > MIN_POSITION) & (s2[:, 0] < MAX_POSITION)
        if np.linalg.matrix_rank(Phi[free]) < Phi.shape[1]:
            raise ValueError(f"the features (v, u, cos 3x, 1) of the {int(free.sum())} unclipped transitions are "
                             "rank-deficient: excite the velocity, the action and the position")
        self.theta = np.linalg.lstsq(Phi[free], s2[free, 1], rcond=None)[0]
        self.residual_var = float(np.mean((Phi[free] @ self.theta - s2[free, 1]) ** 2))
        return self

    def predict(self, states: Any, actions: Any) -> tuple[np.ndarray, np.ndarray]:
        """Next states ``(M, 2)`` and their variance (zero for ``x'``, the residual variance for ``v'``)."""
        if self.theta is None:
            raise RuntimeError("FeatureLinearModel.predict before fit")
        s = check_rows(states, "states", 2)
        mean = clipped_step(s, mountaincar_features(s, actions) @ self.theta)
        return mean, np.broadcast_to(np.array([0.0, self.residual_var]), mean.shape).copy()

    def __call__(self, states: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """The mean next states, as ``dynamics(X (N, 2), U (N, 1))`` for :func:`skills.lqr.ilqr`."""
        return self.predict(states, actions)[0]


def true_step(states: np.ndarray, actions: np.ndarray) -> np.ndarray:
    """The environment's exact step on batches ``(N, 2)``, ``(N, 1)`` (in float64)."""
    return clipped_step(states, mountaincar_features(states, actions) @ np.array([1.0, 0.0015, -0.0025, 0.0]))


@dataclass
class MountainCarConfig:
    """Settings of :func:`mountaincar_model_based`: episode cap and the deadline MPC's horizon and cost."""

    max_episodes: int = 10
    horizon: int = 150
    min_horizon: int = 30
    replan_every: int = 10
    iterations: int = 30
    target: float = 0.5
    terminal_weight: float = 100.0
    action_weight: float = 1.0

    def __post_init__(self) -> None:
        for name in ("max_episodes", "horizon", "min_horizon", "replan_every", "iterations"):
            setattr(self, name, check_count(getattr(self, name), name, optional=False))
        if self.min_horizon > self.horizon:
            raise ValueError(f"min_horizon must be ≤ horizon ({self.horizon}), got {self.min_horizon}")
        if self.replan_every > self.min_horizon:
            raise ValueError(f"replan_every must be ≤ min_horizon ({self.min_horizon}), got {self.replan_every}")
        if isinstance(self.target, bool) or not isinstance(self.target, (int, float, np.integer, np.floating)) \
                or not MIN_POSITION < float(self.target) <= MAX_POSITION:
            raise ValueError(f"target must be a position in (−1.2, 0.6], got {self.target!r}")
        self.target = float(self.target)
        self.terminal_weight = check_positive(self.terminal_weight, "terminal_weight")
        self.action_weight = check_positive(self.action_weight, "action_weight")


def deadline_cost(config: MountainCarConfig) -> QuadraticCost:
    """``Σ_t r u_t² + q_f (x_T − target)²`` (``r`` = ``action_weight``, ``q_f`` = ``terminal_weight``)."""
    return QuadraticCost(np.zeros((2, 2)), config.action_weight * np.eye(1),
                         Q_f=np.diag([config.terminal_weight, 0.0]), x_ref=np.array([config.target, 0.0]))


def energy_pumping(state: np.ndarray, t: int) -> np.ndarray:
    """``u = sign v`` (``+1`` at ``v = 0``) for ``state = (x, v)``: the first plan's initial guess."""
    return np.array([1.0 if state[1] >= 0 else -1.0])


def deadline_mpc(dynamics: Callable[[np.ndarray, np.ndarray], np.ndarray],
                 config: MountainCarConfig | None = None) -> MPC:
    """Shrinking-horizon iLQR-MPC (see the module) on ``dynamics``, controls in ±1: a skill with
    ``reset(obs)`` and ``act(obs) -> (1,)``; the first plan starts from :func:`energy_pumping`'s rollout."""
    cfg = config or MountainCarConfig()
    if not isinstance(cfg, MountainCarConfig):
        raise TypeError(f"config must be a MountainCarConfig, got {cfg!r}")
    mpc = MPCConfig(horizon=cfg.horizon, replan_every=cfg.replan_every, iterations=cfg.iterations,
                    deadline=True, min_horizon=cfg.min_horizon)
    return MPC(dynamics, deadline_cost(cfg), -1.0, 1.0, mpc, initial_policy=energy_pumping)


def episodes_until_solved(returns: Sequence[float], threshold: float = SOLVED_RETURN) -> int | None:
    """The 1-based index of the first return ``> threshold``, else ``None``."""
    r = np.asarray(returns, dtype=float)
    if r.ndim != 1 or not np.all(np.isfinite(r)):
        raise ValueError(f"returns must be a finite 1-D sequence, got {returns!r}")
    if isinstance(threshold, bool) or not isinstance(threshold, (int, float, np.integer, np.floating)) \
            or not np.isfinite(threshold):
        raise ValueError(f"threshold must be a finite number, got {threshold!r}")
    hits = np.flatnonzero(r > threshold)
    return int(hits[0]) + 1 if hits.size else None


def run_episode(act: Callable[[np.ndarray], Any], env: gym.Env, seed: int | None = None,
                buffer: TransitionBuffer | None = None) -> tuple[float, int]:
    """One episode of ``act(obs)`` on ``env`` (reset with ``seed``); its return and length.

    Each transition ``((x, v), u, (x', v'))`` goes into ``buffer`` when one is given.
    """
    obs, _ = env.reset(seed=seed)
    total, steps, done = 0.0, 0, False
    while not done:
        u = np.asarray(act(obs), dtype=np.float32).reshape(1)
        nxt, r, term, trunc, _ = env.step(u)
        if buffer is not None:
            buffer.add(obs, u, nxt)
        total, obs, steps, done = total + float(r), nxt, steps + 1, term or trunc
    return total, steps


def mountaincar_model_based(seed: int = 0, config: MountainCarConfig | None = None) -> dict[str, Any]:
    """The loop of the module; ``episodes`` counts every real episode until and including a return > 90.

    The first episode's start is drawn by ``env.reset(seed=seed)``, later ones continue the
    environment's generator.  Returns ``episodes`` (``None`` when no return > 90 within
    ``max_episodes``), per-episode ``returns`` and ``lengths``, and the last fitted ``theta``.
    """
    seed = check_seed_value(seed)
    cfg = config or MountainCarConfig()
    if not isinstance(cfg, MountainCarConfig):
        raise TypeError(f"config must be a MountainCarConfig, got {cfg!r}")
    rng = np.random.default_rng(seed)
    env = gym.make(ENV_ID)
    buffer = TransitionBuffer(2, 1)
    returns, lengths, model = [], [], FeatureLinearModel()
    for episode in range(cfg.max_episodes):
        if episode == 0:
            act: Callable = lambda obs: rng.uniform(-1.0, 1.0, 1)  # noqa: E731
        else:
            act = deadline_mpc(model.fit(*buffer.arrays()), cfg).act
        ret, steps = run_episode(act, env, seed if episode == 0 else None, buffer)
        returns.append(ret)
        lengths.append(steps)
        if ret > SOLVED_RETURN:
            break
    env.close()
    return {"episodes": episodes_until_solved(returns), "returns": returns, "lengths": lengths,
            "theta": None if model.theta is None else model.theta.copy()}
