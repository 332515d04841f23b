"""Skills for the velocity-driven disk of the pymunk worlds (four rooms, kitchen).

The worlds take a normalised velocity command ``a ∈ [-1, 1]²`` (the disk is
driven at ``max_speed·a``).  :class:`VelocityCommand` adapts any skill whose
``act`` returns a velocity in world units per second::

    a = clip_disk((u + feedback·v) / max_speed),     u = skill.act(obs[:obs_dims])

``clip_disk`` scales ``a`` onto the unit disk when ``‖a‖ > 1`` (the one clip the
worlds document; nothing else is clipped).  ``v = obs[2:4]`` is the observed
velocity.  Two uses:

* a :class:`~skills.dmp.DMP` built with ``kd = 1, feedforward = 0`` and
  ``feedback = 1`` gives ``a·max_speed = k_p·(y_d − p) + ẏ_d``: velocity
  feed-forward along the DMP's desired trajectory plus proportional correction
  (the DMP's PD law minus its own ``−v`` term);
* a :class:`~skills.policies.StableLinearPolicy` with ``gain = 1``, ``obs_dims = 4``
  and ``feedback = 0`` gives ``v_cmd = diag(e^θ)·(t − s)`` directly.

:func:`clip_disk_batch` is the same map for populations (ES evaluation).
:class:`WithSettings` parameterises a skill by the option that runs it (e.g. a
DMP whose goal is the option's target).

:func:`velocity_skill` is the adapter of each kind of skill: a DMP tracks with velocity
feedback, a policy commands directly.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from worlds.validation import LIMITS, declare, integer, optional, real

from .dmp import DMP

__all__ = ["clip_disk_batch", "VelocityCommand", "WithSettings", "velocity_skill"]

MAX_SPEED = 2.0
"""The speed cap of the pymunk worlds' disk (:class:`worlds.four_rooms.FourRoomsEnv`, :class:`worlds.kitchen.KitchenEnv`)."""


def clip_disk_batch(u: np.ndarray) -> np.ndarray:
    """Rows of ``u (N, 2)`` scaled onto the unit disk where their norm exceeds 1."""
    u = np.asarray(u, dtype=float)
    n = np.linalg.norm(u, axis=-1, keepdims=True)
    return np.where(n > 1.0, u / np.maximum(n, 1e-12), u)


class VelocityCommand:
    """Wrap a velocity-output skill as a skill that emits the world's normalised action (module docstring).

    Exposes the inner skill's ``get_params``/``set_params``/``param_scale``, so an
    optimiser can search the wrapped skill directly; ``skill`` is the inner one.
    """

    @declare(max_speed=real(gt=0), feedback=real(ge=0), obs_dims=optional(integer(ge=1, le=LIMITS["width"])))
    def __init__(self, skill: Any, max_speed: float = 2.0, feedback: float = 0.0, obs_dims: int | None = None,
                 name: str | None = None):
        if not callable(getattr(skill, "act", None)):
            raise TypeError(f"{type(skill).__name__} is not a skill: it has no act(obs) method")
        self.skill = skill
        self.max_speed = max_speed
        self.feedback = feedback
        self.obs_dims = None if obs_dims is None else int(obs_dims)
        self.name = name or getattr(skill, "name", type(skill).__name__)

    def _view(self, obs: Any) -> np.ndarray:
        o = np.asarray(obs, dtype=float).ravel()
        return o if self.obs_dims is None else o[:self.obs_dims]

    def reset(self, obs: Any = None) -> None:
        reset = getattr(self.skill, "reset", None)
        if reset is not None:
            reset(None if obs is None else self._view(obs))

    def act(self, obs: Any) -> np.ndarray:
        o = np.asarray(obs, dtype=float).ravel()
        u = np.asarray(self.skill.act(self._view(o)), dtype=float)
        if self.feedback:
            u = u + self.feedback * o[2:4]
        a = u / self.max_speed
        n = float(np.hypot(a[0], a[1]))
        if not np.isfinite(n):
            raise ValueError(f"skill {self.name!r} produced a non-finite command {u}")
        return (a / n if n > 1.0 else a).astype(np.float32)

    def get_params(self) -> np.ndarray:
        return self.skill.get_params()

    def set_params(self, theta: np.ndarray) -> None:
        self.skill.set_params(theta)

    def param_scale(self) -> np.ndarray:
        return self.skill.param_scale()

    def __repr__(self) -> str:
        return f"VelocityCommand({self.skill!r}, max_speed={self.max_speed}, feedback={self.feedback})"


class WithSettings:
    """A skill parameterised by the option that runs it: ``settings`` are set on the skill at every ``reset``.

    One DMP can serve several options, each with its own goal::

        to_a = Option.from_skill(WithSettings(dmp, goal=(6.5, 9.5)), ...)
        to_b = Option.from_skill(WithSettings(dmp, goal=(2.5, 6.5)), ...)

    ``reset(obs)`` sets every ``name = value`` on the skill (``setattr``, so a DMP's
    ``goal`` setter validates it), then calls the skill's own ``reset(obs)``.
    """

    def __init__(self, skill: Any, **settings: Any):
        if not callable(getattr(skill, "act", None)):
            raise TypeError(f"{type(skill).__name__} is not a skill: it has no act(obs) method")
        for name in settings:
            if not hasattr(skill, name):
                raise AttributeError(f"{type(skill).__name__} has no setting {name!r} to parameterise")
        self.skill = skill
        self.settings = dict(settings)
        self.name = getattr(skill, "name", type(skill).__name__)

    def reset(self, obs: Any = None) -> None:
        for name, value in self.settings.items():
            setattr(self.skill, name, value)
        reset = getattr(self.skill, "reset", None)
        if reset is not None:
            reset(obs)

    def act(self, obs: Any) -> Any:
        return self.skill.act(obs)


def velocity_skill(skill: Any, max_speed: float = MAX_SPEED) -> VelocityCommand:
    """The world-action adapter of each kind: a DMP tracks with velocity feedback, a policy commands directly."""
    if isinstance(skill, DMP):
        return VelocityCommand(skill, max_speed, feedback=1.0)
    return VelocityCommand(skill, max_speed, feedback=0.0, obs_dims=4)
