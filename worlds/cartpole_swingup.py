"""PILCO's cart-pole swing-up: a uniform pole on a cart with friction, swung up from hanging and held.

## Description

The benchmark of Deisenroth & Rasmussen (2011), "PILCO: a model-based and data-efficient
approach to policy search": a cart moves on an unbounded horizontal track, pushed by a
horizontal force; a uniform pole hinged on it starts hanging down and must be swung up and
balanced with its tip above the origin.  The force limit (10 N) is too weak to lift the pole
in one push: it must be pumped up over a swing or two.

## Observation space

``Box(−inf, inf, (4,), float64)`` (the track and the angle are unbounded):

| index | observation | unit |
|---|---|---|
| 0 | cart position x | m |
| 1 | cart velocity ẋ | m/s |
| 2 | pole angle θ (0 = hanging, ±π = upright), **not** wrapped | rad |
| 3 | pole angular velocity θ̇ | rad/s |

The toolbox's ``dynamics_cp.m`` orders its state ``(x, ẋ, θ̇, θ)``; here θ̇ comes last.

## Action space

``Box(−1, 1, (1,), float32)``: the force is ``u = 10·a`` newtons.  An action outside
[−1, 1] is **clipped** to it (so the force never exceeds 10 N in magnitude); a non-finite,
non-real or wrongly sized action raises ``ValueError``.

## Dynamics

The equations of the PILCO toolbox's ``dynamics_cp.m`` (cart mass ``M``, pole mass ``m``,
pole length ``l``, friction ``b`` between cart and ground, gravity ``g``; the pole is a
uniform rod, inertia ``m l²/12`` about its centre)::

    ẍ = (2 m l θ̇² sin θ + 3 m g sin θ cos θ + 4 u − 4 b ẋ) / (4 (M + m) − 3 m cos² θ)
    θ̈ = (−3 m l θ̇² sin θ cos θ − 6 (M + m) g sin θ − 6 (u − b ẋ) cos θ) / (4 l (M + m) − 3 m l cos² θ)

with ``M = m = 0.5`` kg, ``b = 0.1`` N·s/m, ``g = 9.82`` m/s² and ``l = 0.6`` m as in the
paper (the toolbox file uses ``l = 0.5``; ``pole_length`` selects it).  The pole's tip is at
``(x + l sin θ, −l cos θ)``.  The force is held for ``dt = 0.1`` s and the equations are
integrated by ``substeps`` (default 50) classical fourth-order Runge–Kutta steps of
``dt/substeps`` (:func:`rk4_step`; its error over an episode is below 10⁻⁶ against an adaptive
solver at tolerance 10⁻¹⁰).

## Reward

``r = −c(s')`` on the state after the step, with PILCO's saturating cost
``c(s) = 1 − exp(−d² / (2·0.25²))`` (:func:`cost`), ``d`` the distance from the pole's tip to
the upright tip ``(0, l)`` above the origin: ``d² = (x + l sin θ)² + (l + l cos θ)²``.
The reward lies in (−1, 0]; it is 0 exactly when the pole is upright above the origin.

## Starting state

Hanging at rest with noise: ``s₀ ~ N(0, 0.1² I)`` on each of the four coordinates
(``init_std`` sets the standard deviation; 0 starts exactly at rest).

## Episode end

Never terminates (the track is unbounded); truncated after ``max_steps`` (default 40) steps,
the 4 s of the benchmark.

## Arguments

``gymnasium.make("worlds/CartPoleSwingUp-v0", pole_length=0.6, cart_mass=0.5, pole_mass=0.5,
friction=0.1, max_steps=40, substeps=50, init_std=0.1, render_mode=None)``: ``pole_length``
in (0, 100] m, the masses in (0, 10⁴] kg, ``friction`` in [0, 10⁴] N·s/m, ``init_std`` in [0, 10],
``max_steps`` from 1 to 2³⁰, ``substeps`` from 1 to 1,000; anything else raises ``ValueError``
naming the parameter (the upper bounds keep the integration finite).
``render_mode="rgb_array"`` draws a 256×256 frame, ``"human"`` shows it in a pygame window.
``info`` holds the applied ``force`` (N) and the tip ``distance`` d (m).

## Version history

* v0: initial version (``dynamics_cp.m`` with the paper's pole length, 10 N, dt 0.1 s, RK4).
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from .render import FrameRendering
from .validation import LIMITS, check_options, choice, declare, integer, optional, real

GRAVITY = 9.82
"""``g`` (m/s²), as in ``dynamics_cp.m``."""
POLE_LENGTH = 0.6
"""``l`` (m) of the paper; the toolbox file uses :data:`TOOLBOX_POLE_LENGTH`."""
TOOLBOX_POLE_LENGTH = 0.5
CART_MASS = 0.5
POLE_MASS = 0.5
FRICTION = 0.1
MAX_FORCE = 10.0
"""The force (N) of action 1."""
DT = 0.1
MAX_STEPS = 40
COST_WIDTH = 0.25
"""The width ``σ_c`` (m) of the saturating cost."""
INIT_STD = 0.1


def derivatives(states: Any, forces: Any, pole_length: float = POLE_LENGTH, cart_mass: float = CART_MASS,
                pole_mass: float = POLE_MASS, friction: float = FRICTION, gravity: float = GRAVITY) -> np.ndarray:
    """``(ẋ, ẍ, θ̇, θ̈)`` of states ``(…, 4)`` = ``(x, ẋ, θ, θ̇)`` under forces ``(…)`` in N (the module's equations)."""
    s = np.asarray(states, dtype=float)
    u = np.asarray(forces, dtype=float)
    xd, th, thd = s[..., 1], s[..., 2], s[..., 3]
    sin, cos = np.sin(th), np.cos(th)
    M, m, l, b, g = cart_mass, pole_mass, pole_length, friction, gravity
    den = 4 * (M + m) - 3 * m * cos ** 2
    xdd = (2 * m * l * thd ** 2 * sin + 3 * m * g * sin * cos + 4 * u - 4 * b * xd) / den
    thdd = (-3 * m * l * thd ** 2 * sin * cos - 6 * (M + m) * g * sin - 6 * (u - b * xd) * cos) / (l * den)
    return np.stack([xd, xdd, thd, thdd], axis=-1)


def rk4_step(states: Any, forces: Any, dt: float = DT, substeps: int = 50, **params: float) -> np.ndarray:
    """The states ``(…, 4)`` after ``dt`` seconds of the constant forces ``(…)`` (N): ``substeps`` RK4 steps.

    Each substep of ``h = dt/substeps``: ``k₁ = f(s)``, ``k₂ = f(s + h k₁/2)``, ``k₃ = f(s + h k₂/2)``,
    ``k₄ = f(s + h k₃)``, ``s ← s + h (k₁ + 2k₂ + 2k₃ + k₄)/6`` with ``f`` = :func:`derivatives`
    (``params`` are its keyword arguments).  Batched over the leading axes.
    """
    s = np.array(states, dtype=float)
    u = np.asarray(forces, dtype=float)
    h = dt / substeps
    for _ in range(substeps):
        k1 = derivatives(s, u, **params)
        k2 = derivatives(s + 0.5 * h * k1, u, **params)
        k3 = derivatives(s + 0.5 * h * k2, u, **params)
        k4 = derivatives(s + h * k3, u, **params)
        s = s + h * (k1 + 2 * k2 + 2 * k3 + k4) / 6
    return s


def tip_distance(states: Any, pole_length: float = POLE_LENGTH) -> np.ndarray:
    """``d``: the distance from the tip ``(x + l sin θ, −l cos θ)`` to the upright tip ``(0, l)``, for ``(…, 4)``."""
    s = np.asarray(states, dtype=float)
    x, th = s[..., 0], s[..., 2]
    return np.hypot(x + pole_length * np.sin(th), pole_length + pole_length * np.cos(th))


def cost(states: Any, pole_length: float = POLE_LENGTH, width: float = COST_WIDTH) -> np.ndarray:
    """PILCO's saturating cost ``1 − exp(−d²/(2 σ_c²))`` of states ``(…, 4)`` (``d`` = :func:`tip_distance`)."""
    return 1.0 - np.exp(-tip_distance(states, pole_length) ** 2 / (2 * width ** 2))


class CartPoleSwingUpEnv(FrameRendering, gym.Env):
    """PILCO's cart-pole swing-up (see the module docstring for the reference)."""

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": 10}
    window_title = "Skillworks cart-pole swing-up"

    @declare(pole_length=real(gt=0, le=100), cart_mass=real(gt=0, le=1e4), pole_mass=real(gt=0, le=1e4),
             friction=real(ge=0, le=1e4), max_steps=integer(ge=1, le=LIMITS["horizon"]),
             substeps=integer(ge=1, le=LIMITS["substeps"]), init_std=real(ge=0, le=10),
             render_mode=optional(choice(*metadata["render_modes"])))
    def __init__(self, pole_length: float = POLE_LENGTH, cart_mass: float = CART_MASS, pole_mass: float = POLE_MASS,
                 friction: float = FRICTION, max_steps: int = MAX_STEPS, substeps: int = 50,
                 init_std: float = INIT_STD, render_mode: str | None = None):
        self.params = {"pole_length": pole_length, "cart_mass": cart_mass, "pole_mass": pole_mass,
                       "friction": friction, "gravity": GRAVITY}
        self.max_steps, self.substeps, self.init_std = max_steps, substeps, init_std
        self.render_mode = render_mode
        self.observation_space = spaces.Box(-np.inf, np.inf, (4,), dtype=np.float64)
        self.action_space = spaces.Box(-1.0, 1.0, (1,), dtype=np.float32)
        self.state, self.t = np.zeros(4), 0

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        check_options(options, (), "CartPoleSwingUpEnv.reset")
        self.state = self.init_std * self.np_random.standard_normal(4)
        self.t = 0
        if self.render_mode == "human":
            self.render()
        return self.state.copy(), {}

    def force(self, action: Any) -> float:
        """The force in N of ``action``: ``10 · clip(a, −1, 1)``; a bad action raises ``ValueError``."""
        a = np.asarray(action)
        if a.size != 1 or a.dtype.kind not in "iuf" or not np.isfinite(a).all():
            raise ValueError(f"cart-pole action must be one finite real number (clipped to [-1, 1]), got {action!r}")
        return MAX_FORCE * float(np.clip(a.reshape(-1)[0], -1.0, 1.0))

    def step(self, action):
        u = self.force(action)
        self.state = rk4_step(self.state, u, DT, self.substeps, **self.params)
        self.t += 1
        d = float(tip_distance(self.state, self.params["pole_length"]))
        reward = -(1.0 - math.exp(-d ** 2 / (2 * COST_WIDTH ** 2)))
        if self.render_mode == "human":
            self.render()
        return self.state.copy(), reward, False, self.t >= self.max_steps, {"force": u, "distance": d}

    def _frame(self) -> np.ndarray:
        size, span = 256, 4.0                                       # the frame shows x ∈ [−2, 2] m around the cart
        img = np.full((size, size, 3), 255, dtype=np.uint8)
        scale = size / span
        x, th = self.state[0], self.state[2]
        cx, cy = size / 2, size / 2
        img[int(cy) + 8:int(cy) + 10, :] = (160, 160, 160)          # the track
        for j in range(-2, 3):                                      # ticks every metre, moving with the track
            col = int(cx + (j - x % 1.0) * scale)
            if 0 <= col < size:
                img[int(cy) + 10:int(cy) + 16, col] = (160, 160, 160)
        img[int(cy) - 8:int(cy) + 8, int(cx) - 16:int(cx) + 16] = (60, 60, 60)
        length = self.params["pole_length"] * scale
        tip = (cx + length * math.sin(th), cy + length * math.cos(th))   # image rows grow downwards
        for s in np.linspace(0.0, 1.0, 200):
            px, py = int(cx + s * (tip[0] - cx)), int(cy + s * (tip[1] - cy))
            img[max(py - 2, 0):py + 3, max(px - 2, 0):px + 3] = (200, 120, 40)
        yy, xx = np.ogrid[:size, :size]
        goal = (cx - x * scale, cy - length)
        img[(xx - goal[0]) ** 2 + (yy - goal[1]) ** 2 <= 9] = (40, 160, 60)
        return img
