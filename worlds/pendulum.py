"""The lecture's pendulum: swing a weak torque-limited pendulum up from hanging and hold it.

## Description

A point mass on a massless rod, hanging at ``θ = 0``; the goal is the upright
position ``θ = π``.  The torque (5) is about half of the largest gravity torque
(``m·g·l`` = 9.81), so the pendulum must be pumped up over several swings.

## Observation space

``Box([0, −8], [2π, 8], (2,), float64)``:

| index | observation | min | max |
|---|---|---|---|
| 0 | angle θ (0 = hanging, π = upright), wrapped to [0, 2π) | 0 | 2π |
| 1 | angular velocity ω (rad/s) | −max_speed | max_speed |

## Action space

``Discrete(3)``: index ``i`` applies the torque ``controls[i]`` with
``controls = (−5, 0, 5)``.

With ``continuous=True``: ``Box(−5, 5, (1,), float32)``, and the action is the torque
``u`` itself (any real number in [−5, 5], as a one-element array or a scalar).  A torque
outside [−5, 5], non-finite or non-real raises ``ValueError``; nothing is clipped.  The
torques ±5 and 0 give exactly the dynamics of the discrete actions 2, 0 and 1.

## Dynamics

Standard rigid pendulum, ``m = 1``, ``l = 1``, ``g = 9.81``, optional viscous damping
``b`` (default 0)::

    θ̈ = −(g/l)·sin θ − b·ω + u/(m·l²)

integrated with ``substeps = 5`` semi-implicit Euler substeps of ``h = dt/5`` per
step (``dt = 0.05`` s): ``ω ← clip(ω + h·θ̈, ±max_speed)``, ``θ ← θ + h·ω``; the
angle is then wrapped to [0, 2π).  ``max_speed = 8`` rad/s (as in Gymnasium's
Pendulum) keeps the observation bounded; it is far above the ≈ 6.3 rad/s of a
swing-up, so it only binds for a pendulum driven round and round.

## Reward

``r = −((θ − π)² + 0.01·ω² + 0.00001·u²)`` on the state *before* the step and the
applied torque ``u`` (the lecture's cost).  The lecture discounts with γ = 0.99.

## Starting state

Hanging at rest, ``(θ, ω) = (0, 0)``; ``reset_mode="uniform"`` draws θ uniform in
[0, 2π) and ω uniform in [−1, 1].

## Episode end

Never terminates; truncated after ``max_steps`` (default 100) steps.

## Arguments

``gymnasium.make("worlds/Pendulum-v0", max_steps=100, reset_mode="rest", damping=0.0,
continuous=False, render_mode=None)`` (``max_steps`` an integer ≥ 1, ``damping`` a finite
real ≥ 0, ``continuous`` a bool; anything else raises ``ValueError`` naming the parameter);
``render_mode="rgb_array"`` draws a 256×256 frame, ``"human"`` shows the frames in a pygame
window (the ``human`` extra).

## Version history

* v0: initial version (the policy-gradient lecture's pendulum).
* v0 (hardened): non-integer ``max_steps`` and non-real ``damping`` (strings, complex,
  bools) raise ``ValueError``; dynamics unchanged.
* v0 (continuous option): ``continuous=True`` makes the action the torque in
  ``Box(−5, 5, (1,))``; the default discrete world is unchanged.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from .render import FrameRendering
from .validation import LIMITS, check_options, choice, declare, flag, integer, optional, real

CONTROLS = (-5.0, 0.0, 5.0)
GRAVITY = 9.81
LENGTH = 1.0
MASS = 1.0
DT = 0.05
SUBSTEPS = 5
MAX_SPEED = 8.0
MAX_TORQUE = 5.0
TWO_PI = 2.0 * math.pi


def cost(theta: float, omega: float, u: float) -> float:
    """The lecture's cost ``(θ − π)² + 0.01·ω² + 0.00001·u²`` (θ in [0, 2π))."""
    return (theta - math.pi) ** 2 + 0.01 * omega ** 2 + 0.00001 * u ** 2


class PendulumEnv(FrameRendering, gym.Env):
    """The lecture's pendulum (see the module docstring for the reference)."""

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": 20}
    window_title = "Skillworks pendulum"

    @declare(max_steps=integer(ge=1, le=LIMITS["horizon"]), reset_mode=choice("rest", "uniform"), damping=real(ge=0),
             continuous=flag(), render_mode=optional(choice(*metadata["render_modes"])))
    def __init__(self, max_steps: int = 100, reset_mode: str = "rest", damping: float = 0.0,
                 continuous: bool = False, render_mode: str | None = None):
        self.max_steps, self.reset_mode, self.damping = max_steps, reset_mode, damping
        self.render_mode = render_mode
        self.controls, self.continuous = CONTROLS, continuous
        self.observation_space = spaces.Box(np.array([0.0, -MAX_SPEED]), np.array([TWO_PI, MAX_SPEED]),
                                            dtype=np.float64)
        self.action_space = (spaces.Box(-MAX_TORQUE, MAX_TORQUE, (1,), dtype=np.float32) if self.continuous
                             else spaces.Discrete(len(CONTROLS)))
        self.theta, self.omega, self.t = 0.0, 0.0, 0

    def _obs(self) -> np.ndarray:
        return np.array([self.theta, self.omega])

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        check_options(options, (), "PendulumEnv.reset")
        if self.reset_mode == "uniform":
            self.theta = float(self.np_random.uniform(0.0, TWO_PI))
            self.omega = float(self.np_random.uniform(-1.0, 1.0))
        else:
            self.theta, self.omega = 0.0, 0.0
        self.t = 0
        if self.render_mode == "human":
            self.render()
        return self._obs(), {}

    def _torque(self, action) -> float:
        """The torque of ``action``: ``controls[action]`` (discrete) or the action itself (continuous)."""
        a = np.asarray(action).reshape(-1)
        if self.continuous:
            if a.size != 1 or a.dtype.kind not in "iuf" or not -MAX_TORQUE <= a[0] <= MAX_TORQUE:
                raise ValueError(f"pendulum torque must be one real number in [{-MAX_TORQUE}, {MAX_TORQUE}], "
                                 f"got {action!r}")
            return float(a[0])
        if a.size != 1 or a.dtype.kind not in "iuf" or not np.isfinite(a[0]) or a[0] != int(a[0]) \
                or not 0 <= int(a[0]) < len(CONTROLS):
            raise ValueError(f"pendulum action must be a control index 0..{len(CONTROLS) - 1}, got {action!r}")
        return CONTROLS[int(a[0])]

    def step(self, action):
        u = self._torque(action)
        reward = -cost(self.theta, self.omega, u)
        h = DT / SUBSTEPS
        theta, omega = self.theta, self.omega
        for _ in range(SUBSTEPS):
            acc = -(GRAVITY / LENGTH) * math.sin(theta) - self.damping * omega + u / (MASS * LENGTH ** 2)
            omega = min(max(omega + h * acc, -MAX_SPEED), MAX_SPEED)
            theta = theta + h * omega
        self.theta, self.omega = theta % TWO_PI, omega
        self.t += 1
        if self.render_mode == "human":
            self.render()
        return self._obs(), reward, False, self.t >= self.max_steps, {"torque": u}

    def _frame(self) -> np.ndarray:
        size = 256
        img = np.full((size, size, 3), 255, dtype=np.uint8)
        c = size // 2
        r = 0.8 * c
        tip = (c + r * math.sin(self.theta), c + r * math.cos(self.theta))  # θ = 0 hangs down
        for s in np.linspace(0.0, 1.0, 200):
            x, y = int(c + s * (tip[0] - c)), int(c + s * (tip[1] - c))
            img[max(y - 1, 0):y + 2, max(x - 1, 0):x + 2] = (60, 60, 60)
        yy, xx = np.ogrid[:size, :size]
        img[(xx - tip[0]) ** 2 + (yy - tip[1]) ** 2 <= 64] = (40, 80, 200)
        img[(xx - c) ** 2 + (yy - c) ** 2 <= 9] = (0, 0, 0)
        return img
