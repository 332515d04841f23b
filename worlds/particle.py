"""The lecture's 2-D particle: a point mass pushed towards a target by a clipped force.

This world has its own integrator (no pymunk): it is tiny, exact and vectorised, so
that a whole population of policies can be evaluated in one numpy call
(:func:`batch_step`, :func:`batch_rollout`).

## Description

A particle of mass 1 starts at the origin at rest (or at a random state) and must
reach the target ``(2, 2)``; the reward at each step is minus the distance to it.

## Observation space

``Box(low, high, (4,), float64)``: velocity within ±5 and position within
±``pos_limit = 2 + 0.25·max_steps`` (the farthest the particle can travel at the
speed limit in an episode, so every observation lies inside the space).

| index | observation | min | max |
|---|---|---|---|
| 0 | x position | −pos_limit | pos_limit |
| 1 | y position | −pos_limit | pos_limit |
| 2 | x velocity ẋ | −5 | 5 |
| 3 | y velocity ẏ | −5 | 5 |

## Action space

``Box(-2, 2, (2,), float64)``: the force ``(F_x, F_y)``.  Forces outside the box are
accepted and clipped componentwise to ±2 *by the dynamics* — this clipping is part of
the lecture's task (its policies output unbounded forces).  A non-finite or
wrongly shaped action, or one not of real numbers (strings, complex, bools), raises ``ValueError``.

## Dynamics

Mass ``m = 1``, ``dt = 0.01``, ``substeps = 5`` Euler substeps per environment step
(so one step is 0.05 s).  Per substep, with ``F = clip(action, −2, 2)``::

    v ← clip(v + (F / m)·dt, −5, 5)        (componentwise speed limit |v_i| ≤ 5)
    p ← p + v·dt

The lecture's code declares a damping constant ``b = 0.1`` but never uses it; it
is not used here either.

## Reward

``r = −‖p − target‖`` evaluated on the state *after* the step.

## Starting state

``reset_mode="origin"`` (default): ``(0, 0, 0, 0)``.  ``reset_mode="uniform"``:
uniform in ``±(2, 2, 0.5, 0)`` (the velocity range of y is zero: ẏ starts at 0).

## Episode end

Never terminates; truncated after ``max_steps`` (default 200) steps.

## Arguments

``gymnasium.make("worlds/Particle-v0", max_steps=200, reset_mode="origin",
target=(2, 2), render_mode=None)``: ``max_steps`` an integer ≥ 1, ``target`` two
finite reals; anything else raises ``ValueError`` naming the parameter.  ``render_mode="rgb_array"`` draws a
256×256 frame (target cross and particle); ``"human"`` shows the frames in a
pygame window (the ``human`` extra).

The best known return of a 200-step episode from rest is −54.871; a return of
at least −57.615 (within 5 %) counts as solved.

## Version history

* v0: initial version (the micro-data policy-search lecture's particle).
* v0 (hardened): constructor parameters (``max_steps``, ``target``: finite reals) and
  non-real actions (strings, complex, bools) raise ``ValueError``; dynamics unchanged.
"""

from __future__ import annotations

from collections.abc import Callable

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from .render import FrameRendering
from .validation import LIMITS, check_options, choice, declare, integer, optional

MASS = 1.0
DT = 0.01
SUBSTEPS = 5
MAX_FORCE = 2.0
MAX_SPEED = 5.0
TARGET = (2.0, 2.0)
BEST_RETURN = -54.871
SOLVED_RETURN = -57.615
UNIFORM_RESET = np.array([2.0, 2.0, 0.5, 0.0])


def _check_forces(forces: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    try:
        forces = np.asarray(forces)
    except (TypeError, ValueError) as err:
        raise ValueError(f"particle action must be a real array of shape {shape}, got {forces!r}") from err
    if forces.dtype.kind not in "iuf":  # strings, complex, bools and objects are refused, not converted
        raise ValueError(f"particle action must be a real array of shape {shape}, got {forces!r} (dtype {forces.dtype})")
    forces = forces.astype(float)
    if forces.shape != shape:
        raise ValueError(f"particle action must have shape {shape}, got {forces.shape}")
    if not np.all(np.isfinite(forces)):
        raise ValueError(f"particle action must be finite, got {forces}")
    return forces


def batch_step(states: np.ndarray, forces: np.ndarray, target=TARGET,
               substeps: int = SUBSTEPS) -> tuple[np.ndarray, np.ndarray]:
    """Advance ``N`` particles one step: ``states (N, 4)``, ``forces (N, 2)`` → ``(next_states, rewards)``.

    Exactly the arithmetic of :meth:`ParticleEnv.step`, vectorised over the first axis.
    """
    states = np.asarray(states, dtype=float)
    if states.ndim != 2 or states.shape[1] != 4:
        raise ValueError(f"particle states must have shape (N, 4), got {states.shape}")
    forces = _check_forces(forces, (states.shape[0], 2))
    acc = np.clip(forces, -MAX_FORCE, MAX_FORCE) / MASS
    p = states[:, :2].copy()
    v = states[:, 2:].copy()
    for _ in range(substeps):
        v = np.clip(v + acc * DT, -MAX_SPEED, MAX_SPEED)
        p = p + v * DT
    rewards = -np.sqrt(((p - np.asarray(target, dtype=float)) ** 2).sum(axis=1))
    return np.concatenate([p, v], axis=1), rewards


def batch_rollout(policy: Callable[[np.ndarray], np.ndarray], n: int | None = None,
                  start: np.ndarray | None = None, n_steps: int = 200, target=TARGET,
                  invalid: str = "raise") -> np.ndarray:
    """Returns of ``N`` episodes run in lock step.

    ``policy(states (N, 4)) -> forces (N, 2)`` is called once per step for all
    particles (e.g. a population of parameter vectors, see
    :meth:`skills.policies.StableLinearPolicy.batch_act`).  ``start`` is ``(N, 4)``
    or ``(4,)``; by default all particles start at rest at the origin.
    Returns the undiscounted returns, shape ``(N,)``.  A non-finite force raises
    ``ValueError`` (``invalid="raise"``) or, with ``invalid="nan"`` (for black-box
    search over diverging parameters), makes that particle's return NaN.
    """
    if invalid not in ("raise", "nan"):
        raise ValueError(f"invalid must be 'raise' or 'nan', got {invalid!r}")
    if start is None:
        if n is None:
            raise ValueError("batch_rollout needs the number of particles n or the start states")
        states = np.zeros((n, 4))
    else:
        start = np.asarray(start, dtype=float)
        states = np.tile(start, (n, 1)) if start.ndim == 1 else start.copy()
    returns = np.zeros(states.shape[0])
    bad = np.zeros(states.shape[0], dtype=bool)
    for _ in range(n_steps):
        forces = np.asarray(policy(states), dtype=float)
        if invalid == "nan":
            with np.errstate(invalid="ignore"):
                bad |= ~np.all(np.isfinite(forces), axis=-1) if forces.ndim == 2 else False
            forces = np.where(bad[:, None], 0.0, forces) if forces.ndim == 2 else forces
        states, r = batch_step(states, forces, target)
        returns += r
    returns[bad] = np.nan
    return returns


class ParticleEnv(FrameRendering, gym.Env):
    """The lecture's 2-D particle (see the module docstring for the reference)."""

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": 20}
    window_title = "Skillworks particle"

    @declare(max_steps=integer(ge=1, le=LIMITS["horizon"]), reset_mode=choice("origin", "uniform"),
             render_mode=optional(choice(*metadata["render_modes"])))
    def __init__(self, max_steps: int = 200, reset_mode: str = "origin", target=TARGET,
                 render_mode: str | None = None):
        self.max_steps = max_steps
        self.reset_mode = reset_mode
        try:
            t = np.asarray(target)
        except (TypeError, ValueError):
            t = np.asarray(None)
        if t.shape != (2,) or t.dtype.kind not in "iuf" or not np.all(np.isfinite(t)):
            raise ValueError(f"target must be a 2-D point of finite real numbers, got {target!r}")
        self.target = t.astype(float)
        self.render_mode = render_mode
        pos_limit = 2.0 + MAX_SPEED * DT * SUBSTEPS * self.max_steps
        high = np.array([pos_limit, pos_limit, MAX_SPEED, MAX_SPEED])
        self.observation_space = spaces.Box(-high, high, dtype=np.float64)
        self.action_space = spaces.Box(-MAX_FORCE, MAX_FORCE, shape=(2,), dtype=np.float64)
        self.state = np.zeros(4)
        self.t = 0

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        check_options(options, (), "ParticleEnv.reset")
        if self.reset_mode == "uniform":
            self.state = self.np_random.uniform(-UNIFORM_RESET, UNIFORM_RESET)
        else:
            self.state = np.zeros(4)
        self.t = 0
        if self.render_mode == "human":
            self.render()
        return self.state.copy(), {}

    def step(self, action):
        forces = _check_forces(action, (2,))
        states, rewards = batch_step(self.state[None], forces[None], self.target)
        self.state = states[0]
        self.t += 1
        truncated = self.t >= self.max_steps
        if self.render_mode == "human":
            self.render()
        return self.state.copy(), float(rewards[0]), False, truncated, {"distance": float(-rewards[0])}

    def _frame(self) -> np.ndarray:
        size, half = 256, 4.0
        img = np.full((size, size, 3), 255, dtype=np.uint8)

        def pix(p):
            c = ((np.asarray(p) + half) / (2 * half) * (size - 1)).round().astype(int)
            return int(np.clip(c[0], 0, size - 1)), int(np.clip(size - 1 - c[1], 0, size - 1))

        tx, ty = pix(self.target)
        img[max(ty - 6, 0):ty + 7, tx] = (200, 40, 40)
        img[ty, max(tx - 6, 0):tx + 7] = (200, 40, 40)
        px, py = pix(self.state[:2])
        yy, xx = np.ogrid[:size, :size]
        img[(xx - px) ** 2 + (yy - py) ** 2 <= 25] = (40, 80, 200)
        return img
