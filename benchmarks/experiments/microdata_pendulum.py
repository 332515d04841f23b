"""Model-based micro-data swing-up of the project's pendulum, and guided policy search on it.

**The loop** (:func:`pendulum_swingup`), one real 100-step episode from hanging at rest at a time:

1. the first episode applies independent uniform torques in [−5, 5] (seeded);
2. a :class:`skills.dynamics.GPModel` is fitted on every transition so far (at most
   ``max_points`` of them, a seeded random subset when there are more);
3. receding-horizon control-limited iLQR (:class:`skills.lqr.MPC`) on the GP's mean swings
   up and holds the real pendulum for the next episode; stop once an episode is **held**
   (:func:`held_upright`: within 0.1 rad of upright for its last 20 steps), else go to 2.

The reported count is the number of real episodes until and including the held one, the
random one too (as in Deisenroth & Rasmussen 2011, "PILCO: a model-based and data-efficient
approach to policy search", who swing a pendulum up in a handful of trials).

**Angle wrapping.**  The world's angle θ ∈ [0, 2π) jumps at hanging.  Everything here works
on the features ``z = (sin θ, cos θ, ω)`` (:func:`features`), in which the wrap does not
exist: the GP's inputs are ``(z, u)`` and its targets the changes ``z' − z`` (continuous
through the wrap), and the planner's state is ``z``; the predicted ``(sin, cos)`` pair is
projected back onto the unit circle (divided by its norm) so that rollouts stay on it.  The
cost is quadratic in ``z``: ``(sin θ − ε)² + (cos θ + 1)² + 0.01 ω² + 10⁻³ u²``, whose first
two terms are ``2(1 + cos θ) ≈ (θ − π)²`` near upright.  ``ε = 0.01`` breaks the symmetry
of the hanging rest state (there the gradient of the cost with ``ε = 0`` vanishes and iLQR
from zero torques never leaves it); it moves the cost's minimum to ``θ = π − atan ε``,
0.01 rad from upright.

**Guided policy search** (:func:`pendulum_gps`, :func:`gps_success`): :mod:`skills.gps` on the
true model in the features ``z``, from seeded uniform starts (θ ~ U[0, 2π), ω ~ U[−1, 1]); the
distilled MLP is scored by the same hold rule from held-out starts (:func:`held_out_starts`).

**Peers.**  The course's tabular Q-learning swing-up
(:func:`skillworks.experiments.course.qlearning_swingup`: 200-step episodes) trains for a
fixed number of episodes and then runs its greedy policy once; :func:`qlearning_episodes`
runs it for the budgets 125, 250, 500, … and reports the first budget whose greedy episode
is held by the same rule.  For the guided-policy-search figure (:func:`gps_success`), the
peer is iLQR-MPC on the true model (:func:`pendulum_step`, exact) from the same starts.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from options.core.checks import check_count, check_positive
from skills.dynamics import GPModel, TransitionBuffer
from skills.gps import GPSConfig, GPSResult, guided_policy_search
from skills.lqr import MPC, MPCConfig, QuadraticCost
from worlds.pendulum import DT, GRAVITY, LENGTH, MASS, MAX_SPEED, MAX_TORQUE, SUBSTEPS, PendulumEnv

from skillworks.commands import check_seed_value
from skillworks.experiments.course import qlearning_swingup

SYMMETRY_OFFSET = 0.01
"""``ε`` of the cost's reference ``(ε, −1, 0)`` (see the module)."""


def features(obs: Any) -> np.ndarray:
    """``(θ, ω) ↦ (sin θ, cos θ, ω)``, for one observation ``(2,)`` or a batch ``(N, 2)``."""
    o = np.asarray(obs, dtype=float)
    if o.shape[-1:] != (2,):
        raise ValueError(f"obs must have a last axis of size 2 (θ, ω), got shape {o.shape}")
    return np.stack([np.sin(o[..., 0]), np.cos(o[..., 0]), o[..., 1]], axis=-1)


def angle(z: Any) -> np.ndarray:
    """The angle θ ∈ [0, 2π) of features ``(sin θ, cos θ, ω)`` (last axis), ``atan2(sin, cos) mod 2π``."""
    z = np.asarray(z, dtype=float)
    return np.mod(np.arctan2(z[..., 0], z[..., 1]), 2 * np.pi)


def upright_error(theta: Any) -> np.ndarray:
    """``|θ − π|`` for angles wrapped to [0, 2π) (any real θ is wrapped first)."""
    return np.abs(np.mod(np.asarray(theta, dtype=float), 2 * np.pi) - np.pi)


def pendulum_step(Z: np.ndarray, U: np.ndarray) -> np.ndarray:
    """The world's exact step on a batch of features ``Z (N, 3)`` and torques ``U (N, 1)``.

    The semi-implicit Euler of :mod:`worlds.pendulum` (5 substeps of ``dt/5``,
    ``ω ← clip(ω + h(−(g/l) sin θ + u/(m l²)), ±8)``, ``θ ← θ + hω``), undamped, with
    ``θ = atan2(sin, cos)``; the torque is used as given (the planner keeps it in ±5).
    """
    theta, omega, u = np.arctan2(Z[:, 0], Z[:, 1]), np.array(Z[:, 2], dtype=float), U[:, 0]
    h = DT / SUBSTEPS
    for _ in range(SUBSTEPS):
        omega = np.clip(omega + h * (-(GRAVITY / LENGTH) * np.sin(theta) + u / (MASS * LENGTH ** 2)),
                        -MAX_SPEED, MAX_SPEED)
        theta = theta + h * omega
    return np.stack([np.sin(theta), np.cos(theta), omega], axis=1)


def swingup_cost() -> QuadraticCost:
    """``(sin θ − ε)² + (cos θ + 1)² + 0.01 ω² + 10⁻³ u²`` on ``z = (sin θ, cos θ, ω)`` (the module)."""
    return QuadraticCost(np.diag([1.0, 1.0, 0.01]), 1e-3 * np.eye(1), x_ref=np.array([SYMMETRY_OFFSET, -1.0, 0.0]))


def held_upright(thetas: Any, hold: int = 20, tolerance: float = 0.1) -> bool:
    """Whether the last ``hold`` angles of an episode are all within ``tolerance`` rad of upright (θ = π)."""
    hold = check_count(hold, "hold", optional=False)
    tolerance = check_positive(tolerance, "tolerance")
    th = np.asarray(thetas, dtype=float)
    if th.ndim != 1 or not np.all(np.isfinite(th)):
        raise ValueError(f"thetas must be a finite 1-D sequence of angles, got shape {th.shape}")
    return bool(th.size >= hold and np.max(upright_error(th[-hold:])) < tolerance)


def episodes_until_held(episodes: Sequence[Any], hold: int = 20, tolerance: float = 0.1) -> int | None:
    """The 1-based index of the first episode (a sequence of angles) that is :func:`held_upright`, else ``None``."""
    for i, thetas in enumerate(episodes):
        if held_upright(thetas, hold, tolerance):
            return i + 1
    return None


class PendulumFeatureSkill:
    """A skill on the pendulum's observation ``(θ, ω)`` that runs ``inner`` (a skill on :func:`features`)."""

    def __init__(self, inner: Any):
        if not callable(getattr(inner, "act", None)):
            raise TypeError(f"inner must be a skill with act(obs), got {inner!r}")
        self.inner = inner

    def reset(self, obs: Any = None) -> None:
        """Reset ``inner`` (with the features of ``obs``)."""
        if callable(getattr(self.inner, "reset", None)):
            self.inner.reset(None if obs is None else features(obs))

    def act(self, obs: Any) -> np.ndarray:
        """``inner.act(features(obs))`` as a float32 torque array ``(1,)`` for ``continuous=True``."""
        return np.asarray(self.inner.act(features(obs)), dtype=np.float32).reshape(1)


@dataclass
class MicrodataConfig:
    """Settings of :func:`pendulum_swingup`: episode cap, the hold rule, the GP and the MPC."""

    max_episodes: int = 12
    hold: int = 20
    tolerance: float = 0.1
    max_points: int = 300
    gp_iterations: int = 50
    min_noise: float = 1e-4
    mpc: MPCConfig = field(default_factory=lambda: MPCConfig(horizon=30, replan_every=5, iterations=10))

    def __post_init__(self) -> None:
        for name in ("max_episodes", "hold", "max_points", "gp_iterations"):
            setattr(self, name, check_count(getattr(self, name), name, optional=False))
        self.tolerance = check_positive(self.tolerance, "tolerance")
        self.min_noise = check_positive(self.min_noise, "min_noise")
        if not isinstance(self.mpc, MPCConfig):
            raise TypeError(f"mpc must be an MPCConfig, got {self.mpc!r}")


def gp_dynamics(buffer: TransitionBuffer, config: MicrodataConfig, rng: np.random.Generator) -> Callable:
    """Fit a GP on (a random subset of ≤ ``max_points``) transitions; return its mean, renormalised to the circle."""
    S, A, S2 = buffer.arrays()
    if len(S) > config.max_points:
        keep = np.sort(rng.choice(len(S), config.max_points, replace=False))
        S, A, S2 = S[keep], A[keep], S2[keep]
    gp = GPModel(iterations=config.gp_iterations, min_noise=config.min_noise).fit(S, A, S2)

    def dynamics(Z: np.ndarray, U: np.ndarray) -> np.ndarray:
        mean = gp.predict(Z, U)[0]
        norm = np.maximum(np.hypot(mean[:, 0], mean[:, 1]), 1e-9)[:, None]
        return np.concatenate([mean[:, :2] / norm, mean[:, 2:]], axis=1)

    return dynamics


def mpc_skill(dynamics: Callable, config: MPCConfig | None = None) -> PendulumFeatureSkill:
    """iLQR-MPC on ``dynamics`` (features) with :func:`swingup_cost` and torques in ±5, as a skill on ``(θ, ω)``."""
    return PendulumFeatureSkill(MPC(dynamics, swingup_cost(), -MAX_TORQUE, MAX_TORQUE,
                                    config or MPCConfig(horizon=30, replan_every=5, iterations=10)))


def run_episode(act: Callable[[np.ndarray], Any], env: PendulumEnv, seed: int | None = None,
                buffer: TransitionBuffer | None = None) -> tuple[float, np.ndarray]:
    """One episode of ``act(obs)`` on ``env``: its return and its angles after each step.

    Each transition, in features, goes into ``buffer`` when one is given.
    """
    obs, _ = env.reset(seed=seed)
    total, thetas, done = 0.0, [], False
    while not done:
        u = np.asarray(act(obs), dtype=float).reshape(1)
        nxt, r, term, trunc, _ = env.step(u)
        if buffer is not None:
            buffer.add(features(obs), u, features(nxt))
        total, obs, done = total + r, nxt, term or trunc
        thetas.append(nxt[0])
    return total, np.array(thetas)


def pendulum_swingup(seed: int = 0, config: MicrodataConfig | None = None) -> dict[str, Any]:
    """The model-based loop of the module from hanging at rest; ``episodes`` counts every real episode.

    Returns ``episodes`` (until and including the first held one, or ``max_episodes``),
    ``held``, per-episode ``returns`` and ``final_errors`` (the largest ``|θ − π|`` over each
    episode's last ``hold`` steps).
    """
    seed = check_seed_value(seed)
    cfg = config or MicrodataConfig()
    rng = np.random.default_rng(seed)
    env = PendulumEnv(continuous=True)
    buffer = TransitionBuffer(3, 1)
    returns, errors, held = [], [], False
    for episode in range(cfg.max_episodes):
        if episode == 0:
            act: Callable = lambda obs: rng.uniform(-MAX_TORQUE, MAX_TORQUE, 1)  # noqa: E731
        else:
            skill = mpc_skill(gp_dynamics(buffer, cfg, rng), cfg.mpc)
            skill.reset()
            act = skill.act
        ret, thetas = run_episode(act, env, seed, buffer)
        returns.append(float(ret))
        errors.append(float(np.max(upright_error(thetas[-cfg.hold:]))))
        if held_upright(thetas, cfg.hold, cfg.tolerance):
            held = True
            break
    return {"episodes": len(returns), "held": held, "returns": returns, "final_errors": errors}


def qlearning_episodes(seed: int = 0, budgets: Sequence[int] = (125, 250, 500, 1000, 2000, 4000),
                       hold: int = 20, tolerance: float = 0.1) -> dict[str, Any]:
    """The first training budget (episodes of 200 steps) at which the course's Q-learning greedy episode is held.

    Each budget trains :func:`~skillworks.experiments.course.qlearning_swingup` afresh with
    ``seed``; held means its largest ``|θ − π|`` over the last ``hold`` steps is < ``tolerance``.
    ``episodes`` is ``None`` when no budget is held.
    """
    seed = check_seed_value(seed)
    tolerance = check_positive(tolerance, "tolerance")
    tried = []
    for budget in budgets:
        res = qlearning_swingup(episodes=check_count(budget, "budget", optional=False), seed=seed, hold=hold)
        tried.append((int(budget), float(res["max_error_last_steps"])))
        if res["max_error_last_steps"] < tolerance:
            return {"episodes": int(budget), "tried": tried}
    return {"episodes": None, "tried": tried}


def held_out_starts(n: int = 100, seed: int = 10 ** 6) -> list[int]:
    """Reset seeds of ``n`` held-out starts of ``PendulumEnv(reset_mode="uniform")``
    (θ ~ U[0, 2π), ω ~ U[−1, 1])."""
    return [int(seed) + i for i in range(check_count(n, "n", optional=False))]


def success_rate(make_skill: Callable[[], Any], starts: Sequence[int], hold: int = 20,
                 tolerance: float = 0.1) -> float:
    """The fraction of ``starts`` (reset seeds of the uniform-start pendulum) from which a fresh
    ``make_skill()`` (reset, then run 100 steps) ends :func:`held_upright`."""
    env = PendulumEnv(continuous=True, reset_mode="uniform")
    wins = 0
    for s in starts:
        skill = make_skill()
        obs, _ = env.reset(seed=int(s))
        if callable(getattr(skill, "reset", None)):
            skill.reset(obs)
        _, thetas = run_episode(skill.act, env, int(s))
        wins += held_upright(thetas, hold, tolerance)
    return wins / len(starts)


def pendulum_gps(seed: int = 0, starts: int = 30, config: GPSConfig | None = None) -> GPSResult:
    """Guided policy search (:func:`skills.gps.guided_policy_search`) on the true pendulum model
    (:func:`pendulum_step`, :func:`swingup_cost`, torques in ±5) from ``starts`` seeded uniform starts."""
    seed = check_seed_value(seed)
    rng = np.random.default_rng(seed)
    obs = np.stack([rng.uniform(0.0, 2 * np.pi, check_count(starts, "starts", optional=False)),
                    rng.uniform(-1.0, 1.0, starts)], axis=1)
    cfg = replace(config or GPSConfig(), seed=seed)
    return guided_policy_search(pendulum_step, swingup_cost(), features(obs), -MAX_TORQUE, MAX_TORQUE, cfg)


def gps_success(seed: int = 0, starts: int = 30, n_test: int = 100, peer: bool = True,
                config: GPSConfig | None = None) -> dict[str, Any]:
    """The distilled policy's :func:`success_rate` from ``n_test`` held-out starts, and (``peer``)
    iLQR-MPC's on the true model from the same starts."""
    result = pendulum_gps(seed, starts, config)
    test = held_out_starts(n_test)
    out = {"gps": success_rate(lambda: PendulumFeatureSkill(result.policy), test),
           "trajectories_held": float(np.mean([held_upright(angle(t.X[1:])) for t in result.trajectories])),
           "losses": result.losses}
    if peer:
        out["mpc"] = success_rate(lambda: mpc_skill(pendulum_step), test)
    return out
