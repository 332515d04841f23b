"""Kitchen skills: approach, grasp, carry, place and push controllers parameterised by the option's block.

Each skill reads the flat observation of :class:`worlds.kitchen.KitchenEnv`
(``observe_targets=True``): agent ``x, y, vx, vy``, the held flag (gripper only),
then ``x, y, cos θ, sin θ`` per block, then the target centre ``t_i`` per block.
The skill's ``block`` says which block (and so which target) it works on; its
output is the world's normalised action (``max_speed·a`` is the velocity
command; a third component grips when the gripper is on).

Skills route with a :class:`~skillworks.tasks.kitchen.routing.Router` (shortest cell paths,
line-of-sight shortcuts, wall clearance; they slide along walls and other blocks).  With ``d`` the route length left, ``û`` the
direction to the chosen path point, ``p`` the agent, ``b`` the block, ``t`` its
target centre, ``r`` the agent's radius, ``s`` the block's side and ``h = s/√2``
its half diagonal, the skills and their flat parameters (searched by ES,
:mod:`skills.optimizers`) are:

* :class:`Approach` (``v_max, k_p``): ``p → b``, ``v = min(v_max, k_p·(d − r − s/2 + 0.15))·û``
  (it ends pressed against the block); gripper open.
* :class:`Grasp`: ``a = (0, 0, +1)``.
* :class:`Carry` (``v_max, k_p``): agent and held block translate together, so the
  route is planned for their midpoint ``m = (p + b)/2`` to ``t − (b − p)/2`` with the
  pair's clearance; ``v = min(v_max, k_p·d)·û``; gripper closed.
* :class:`Place`: ``a = (0, 0, −1)``.
* :class:`PushApproach` (``v_max, k_p, g, w``): to the push pose ``b − n̂·(h + r + g)``,
  ``n̂`` the block's route direction to its target (when that pose is closer than
  ``r`` to a wall, the nearest of 24 directions whose pose is not); in front of the
  block it goes to the side point ``b ± w·n̂⊥`` first, beside it to the rear corner.
* :class:`Push` (``v_p, k_lat, k_p, g``): ``v = α·min(v_p, k_p·d + 0.2)·n̂ + k_lat·(c − p)``
  with ``c`` the contact point behind the block along ``n̂`` and
  ``α = max(0, cos∠(b − p, n̂))³``: it pushes only from behind, else slides to ``c`` first.

Every skill saves and loads through :mod:`options.core.checkpoint` (:meth:`Skill.save`);
:func:`load_skill` loads any of them by the file's kind.  :data:`SKILL_SETS` names the
skills of each mode (``grip``: approach, grasp, carry, place; ``push``: approach, push);
:func:`make_skill` builds one for a given kitchen and :func:`load_skills` a mode's set with
trained gains (the shipped ones of :mod:`skills.trained`, or a folder's).
"""

from __future__ import annotations

import math
import os
from typing import Any, ClassVar

import numpy as np

from worlds.kitchen import obs_layout

from worlds.validation import Pair, declare, flag, integer, real

from skills import trained
from skills.base import Skill

from .routing import REPULSION, router_for

__all__ = ["KitchenSkill", "Approach", "Grasp", "Carry", "Place", "PushApproach", "Push",
           "SKILL_CLASSES", "SKILL_SETS", "obs_layout", "load_skill", "make_skill", "trained_kinds",
           "trained_file", "load_skills"]


def _unit_disk(v: np.ndarray) -> np.ndarray:
    n = float(np.hypot(v[0], v[1]))
    return v / n if n > 1.0 else v


class KitchenSkill(Skill):
    """Base of the kitchen skills: the block it works on, the observation layout, routing and the gains.

    Args:
        block: index of the block (and of its target) the skill works on.
        n_blocks: blocks in the world.
        gripper: whether the world has the gripper (a third action component and the held flag).
        layout: the map's text (``str(layout)``), for routing.
        params (np.ndarray | None): the flat gains, any float sequence (defaults: :attr:`DEFAULTS`).
        max_speed: the world's agent speed cap.
        radius: the agent's radius.
        block_size: the side of a block.
    """

    kind: ClassVar[str] = "skill.kitchen"
    version: ClassVar[int] = 1
    PARAMS: ClassVar[tuple[str, ...]] = ()
    DEFAULTS: ClassVar[tuple[float, ...]] = ()
    SCALE: ClassVar[tuple[float, ...]] = ()

    @declare(Pair("block", "n_blocks", strict=True), block=integer(ge=0), n_blocks=integer(ge=1, le=64), gripper=flag(),
             max_speed=real(gt=0), radius=real(gt=0, lt=0.5), block_size=real(gt=0, le=0.7))
    def __init__(self, block: int, n_blocks: int, gripper: bool, layout: str, params=None,
                 max_speed: float = 2.0, radius: float = 0.25, block_size: float = 0.6):
        self.block = block
        self.n_blocks = n_blocks
        self.gripper = gripper
        self.layout_text = str(layout)
        self.router = router_for(self.layout_text)
        self.max_speed = max_speed
        self.radius = radius
        self.block_size = float(block_size)
        self._b0, self._t0 = obs_layout(self.n_blocks, self.gripper)
        self._theta = np.asarray(self.DEFAULTS, dtype=float)
        if params is not None:
            self.set_params(params)
        self.name = f"{self.short_name} {self.block}"

    short_name: ClassVar[str] = "kitchen skill"

    # -- observation
    def agent(self, obs: np.ndarray) -> np.ndarray:
        return np.asarray(obs[0:2], dtype=float)

    def block_xy(self, obs: np.ndarray, i: int | None = None) -> np.ndarray:
        j = self.block if i is None else i
        return np.asarray(obs[self._b0 + 4 * j:self._b0 + 4 * j + 2], dtype=float)

    def target_xy(self, obs: np.ndarray) -> np.ndarray:
        j = self._t0 + 2 * self.block
        return np.asarray(obs[j:j + 2], dtype=float)

    def _action(self, v: np.ndarray, grip: float = 0.0) -> np.ndarray:
        a = _unit_disk(np.asarray(v, dtype=float) / self.max_speed)
        if not np.all(np.isfinite(a)):
            raise ValueError(f"skill {self.name!r} produced a non-finite command {v}")
        return np.array([a[0], a[1], grip] if self.gripper else [a[0], a[1]], dtype=np.float32)

    def obstacles(self, obs: np.ndarray) -> np.ndarray:
        """The other blocks as disks ``(x, y, half diagonal)``."""
        others = [i for i in range(self.n_blocks) if i != self.block]
        r = 0.5 * math.sqrt(2.0) * self.block_size
        return np.array([[*self.block_xy(obs, i), r] for i in others]).reshape(-1, 3)

    def _drive(self, p: np.ndarray, goal: np.ndarray, clearance: float, stop: float, v_max: float,
               k_p: float, obstacles: np.ndarray | None = None) -> np.ndarray:
        """Velocity that moves point ``p`` along its route to ``goal``: ``min(v_max, k_p·(d − stop))·u``."""
        aim, left = self.router.waypoint(p, goal, clearance, obstacles)
        u = aim - p
        n = float(np.hypot(u[0], u[1]))
        v = np.zeros(2) if n < 1e-9 else min(v_max, k_p * max(left - stop, 0.0)) * u / n
        v = self.router.slide_obstacles(p, v, obstacles, clearance)
        return self.router.slide(p, v, clearance, REPULSION * min(1.0, left))

    # -- parameters
    def get_params(self) -> np.ndarray:
        return self._theta.copy()

    def set_params(self, theta) -> None:
        self._theta = self.check_params(theta) if self.PARAMS else np.zeros(0)

    @property
    def n_params(self) -> int:
        return len(self.PARAMS)

    def param_scale(self) -> np.ndarray:
        return np.asarray(self.SCALE, dtype=float)

    def params(self) -> dict[str, float]:
        """The gains by name."""
        return dict(zip(self.PARAMS, self._theta.tolist()))

    #: Most grid cells (rows × columns) the layout of a loaded skill may have (its router is all-pairs).
    MAX_LOAD_CELLS: ClassVar[int] = 4096

    @classmethod
    def from_config(cls, config: dict[str, Any]) -> KitchenSkill:
        """A skill from a stored config; the layout's size is checked before its router is built."""
        from options.core import checkpoint

        if not isinstance(config, dict):
            raise checkpoint.CheckpointError("a kitchen skill config must be an object")
        checkpoint.size(config, "n_blocks", limit=1024)
        checkpoint.size(config, "block", limit=config["n_blocks"] - 1, minimum=0)
        text = config.get("layout")
        if not isinstance(text, str):
            raise checkpoint.CheckpointError("config 'layout' must be a string")
        rows = text.strip("\n").split("\n")
        if len(rows) * max(len(r) for r in rows) > cls.MAX_LOAD_CELLS:
            raise checkpoint.CheckpointError(f"layout of {len(rows)} rows × {max(len(r) for r in rows)} columns "
                                             f"exceeds {cls.MAX_LOAD_CELLS} cells")
        if not isinstance(config.get("gripper"), bool):
            raise checkpoint.CheckpointError("config 'gripper' must be a boolean")
        return cls(**config)

    def config(self) -> dict[str, Any]:
        return {"block": self.block, "n_blocks": self.n_blocks, "gripper": self.gripper, "layout": self.layout_text,
                "max_speed": self.max_speed, "radius": self.radius, "block_size": self.block_size}

    def for_block(self, block: int) -> KitchenSkill:
        """The same skill (same gains) working on another block."""
        cfg = self.config() | {"block": int(block)}
        return type(self)(**cfg, params=self.get_params())

    def __repr__(self) -> str:
        gains = ", ".join(f"{k}={v:.3g}" for k, v in self.params().items())
        return f"{type(self).__name__}(block={self.block}{', ' + gains if gains else ''})"


class Approach(KitchenSkill):
    """Drive the agent to block ``block`` until it touches it (route with the agent's clearance)."""

    kind = "skill.kitchen.approach"
    short_name = "approach"
    PARAMS = ("v_max", "k_p")
    DEFAULTS = (2.0, 2.0)
    SCALE = (0.5, 1.0)

    def act(self, obs):
        p, b = self.agent(obs), self.block_xy(obs)
        v_max, k_p = self._theta
        stop = self.radius + 0.5 * self.block_size
        v = self._drive(p, b, self.radius + 0.05, stop - 0.15, v_max, k_p, self.obstacles(obs))
        return self._action(v, grip=-1.0)


class Grasp(KitchenSkill):
    """Close the gripper (a block within the grasp margin is pinned to the agent)."""

    kind = "skill.kitchen.grasp"
    short_name = "grasp"

    def act(self, obs):
        if not self.gripper:
            raise ValueError("Grasp needs a world with gripper=True")
        return self._action(np.zeros(2), grip=1.0)


class Carry(KitchenSkill):
    """Move the held block ``block`` to its target centre (gripper closed).

    Agent and block translate together: the route is planned for their midpoint
    ``m = (p + b)/2`` to ``t − (b − p)/2`` with the clearance of the pair.
    """

    kind = "skill.kitchen.carry"
    short_name = "carry"
    PARAMS = ("v_max", "k_p")
    DEFAULTS = (1.5, 2.0)
    SCALE = (0.5, 1.0)

    def act(self, obs):
        p, b, t = self.agent(obs), self.block_xy(obs), self.target_xy(obs)
        v_max, k_p = self._theta
        half = 0.5 * (b - p)
        reach = float(np.hypot(*half)) + 0.5 * math.sqrt(2.0) * self.block_size + 0.05
        v = self._drive(p + half, t - half, reach, 0.0, v_max, k_p, self.obstacles(obs))
        return self._action(v, grip=1.0)


class Place(KitchenSkill):
    """Open the gripper (the held block rests where it is)."""

    kind = "skill.kitchen.place"
    short_name = "place"

    def act(self, obs):
        if not self.gripper:
            raise ValueError("Place needs a world with gripper=True")
        return self._action(np.zeros(2), grip=-1.0)


_ANGLES = np.linspace(0.0, 2.0 * math.pi, 24, endpoint=False)
_DIRECTIONS = np.column_stack([np.cos(_ANGLES), np.sin(_ANGLES)])


class _PushGeometry(KitchenSkill):
    """Push direction ``n̂`` and the push pose ``b − n̂·(h + r + g)`` behind the block.

    ``n̂`` is the block's route direction to its target; when that pose lies
    closer than ``r`` to a wall (a block against a wall), the feasible one of 24
    directions closest to it (``n̂·n̂_route > 0.2``) is used instead.
    """

    def direction(self, obs, gap: float = 0.0) -> tuple[np.ndarray, float]:
        b, t = self.block_xy(obs), self.target_xy(obs)
        aim, left = self.router.waypoint(b, t, 0.5 * math.sqrt(2.0) * self.block_size + 0.05)
        u = aim - b
        n = float(np.hypot(u[0], u[1]))
        u = u / n if n > 1e-9 else np.array([1.0, 0.0])
        reach = 0.5 * math.sqrt(2.0) * self.block_size + self.radius + gap
        if self.router.clearance(b - reach * u) >= self.radius + 0.02:
            return u, left
        ok = (self.router.clearance(b - reach * _DIRECTIONS) >= self.radius + 0.02) & (_DIRECTIONS @ u > 0.2)
        if not ok.any():
            return u, left
        score = np.where(ok, _DIRECTIONS @ u, -np.inf)
        return _DIRECTIONS[int(np.argmax(score))], left

    def pose(self, obs, gap: float) -> tuple[np.ndarray, np.ndarray]:
        n, _ = self.direction(obs, gap)
        return self.block_xy(obs) - n * (0.5 * math.sqrt(2.0) * self.block_size + self.radius + gap), n


class PushApproach(_PushGeometry):
    """Go to the push pose behind block ``block`` (relative to its route to the target), around the block if needed.

    In front of the block (``along > 0.1``, ``|lateral| < w``) the agent first goes to the
    side point ``b ± w·n̂⊥``; beside it, to the rear corner ``b ± w·n̂⊥ − (h + r + g)·n̂``;
    behind it, to the pose.
    """

    kind = "skill.kitchen.push_approach"
    short_name = "approach"
    PARAMS = ("v_max", "k_p", "gap", "side")
    DEFAULTS = (2.0, 3.0, 0.1, 0.9)
    SCALE = (0.5, 1.0, 0.05, 0.2)

    def act(self, obs):
        v_max, k_p, gap, side = self._theta
        p, b = self.agent(obs), self.block_xy(obs)
        goal, n = self.pose(obs, gap)
        rel = p - b
        along = float(rel @ n)
        perp = np.array([-n[1], n[0]])
        lateral = float(rel @ perp)
        sign = 1.0 if lateral >= 0 else -1.0
        reach = 0.5 * math.sqrt(2.0) * self.block_size + self.radius + gap
        if abs(lateral) < side and along > 0.1:
            goal = b + sign * side * perp  # in front of the block: first to its side
        elif abs(lateral) > 0.3 and along > -0.8 * reach:
            goal = b + sign * side * perp - reach * n  # beside it: to the rear corner on this side
        v = self._drive(p, goal, self.radius + 0.02, 0.0, v_max, k_p)
        return self._action(v)


class Push(_PushGeometry):
    """Push block ``block`` along its route to the target, staying on the push line (module docstring)."""

    kind = "skill.kitchen.push"
    short_name = "push"
    PARAMS = ("v_push", "k_lat", "k_p", "gap")
    DEFAULTS = (1.0, 2.0, 2.0, 0.1)
    SCALE = (0.3, 1.0, 1.0, 0.05)

    def act(self, obs):
        v_push, k_lat, k_p, gap = self._theta
        p, b = self.agent(obs), self.block_xy(obs)
        n, left = self.direction(obs, gap)
        j = self._b0 + 4 * self.block
        c, s = float(obs[j + 2]), float(obs[j + 3])
        face = 0.5 * self.block_size * (abs(n[0] * c + n[1] * s) + abs(-n[0] * s + n[1] * c))  # support of the box along n̂
        contact = b - n * (face + self.radius - 0.02)
        to_block = b - p
        align = max(0.0, float(to_block @ n) / max(float(np.hypot(*to_block)), 1e-9)) ** 3
        v = align * min(v_push, k_p * left + 0.2) * n + k_lat * (contact - p)
        return self._action(v)


SKILL_CLASSES: dict[str, type[KitchenSkill]] = {
    cls.kind: cls for cls in (Approach, Grasp, Carry, Place, PushApproach, Push)
}


def load_skill(path) -> KitchenSkill:
    """Load any kitchen skill saved by :meth:`Skill.save` (the file's kind picks the class)."""
    from options.core import checkpoint

    meta, arrays = checkpoint.load(path)
    cls = SKILL_CLASSES.get(meta.get("kind"))
    if cls is None:
        raise checkpoint.CheckpointError(f"{path}: holds {meta.get('kind')!r}, not a kitchen skill "
                                         f"({sorted(SKILL_CLASSES)})")
    return cls._from_checkpoint(path, meta, arrays)


SKILL_SETS: dict[str, dict[str, type[KitchenSkill]]] = {
    "grip": {"approach": Approach, "grasp": Grasp, "carry": Carry, "place": Place},
    "push": {"approach": PushApproach, "push": Push},
}
"""The skills of each kitchen mode in chain order: with the gripper (``grip``) or pushing (``push``)."""


def _skill_class(mode: str, kind: str) -> type[KitchenSkill]:
    if mode not in SKILL_SETS:
        raise ValueError(f"unknown mode {mode!r}; choose from {list(SKILL_SETS)}")
    if kind not in SKILL_SETS[mode]:
        raise ValueError(f"mode {mode!r} has no skill {kind!r} (skills: {list(SKILL_SETS[mode])})")
    return SKILL_SETS[mode][kind]


def make_skill(mode: str, kind: str, env: Any, block: int = 0, params=None) -> KitchenSkill:
    """A fresh skill of ``kind`` for ``block`` in the kitchen ``env`` (default gains unless ``params``)."""
    e = env.unwrapped
    return _skill_class(mode, kind)(block, e.n_blocks, e.gripper, str(e.layout), params=params,
                                    max_speed=e.max_speed, radius=e.radius, block_size=float(e.block_sizes[0]))


def trained_kinds(mode: str) -> tuple[str, ...]:
    """The skills of ``mode`` that have gains to train (the others are fixed actions)."""
    return tuple(kind for kind in SKILL_SETS[mode] if _skill_class(mode, kind).PARAMS)


def trained_file(mode: str, kind: str) -> str:
    """File name of a trained skill: ``kitchen_<mode>_<kind>.npz``."""
    return f"kitchen_{mode}_{kind}.npz"


def load_skills(mode: str, env: Any, directory: str | os.PathLike | None = None) -> dict[str, KitchenSkill]:
    """The skills of ``mode`` for block 0 of ``env`` (:meth:`KitchenSkill.for_block` for the others).

    Kinds with gains take them from ``directory`` (default: the shipped skills); the fixed
    actions are built fresh.
    """
    src = trained.source(directory)
    out = {}
    for kind in SKILL_SETS[mode]:
        params = None
        if kind in trained_kinds(mode):
            params = trained.load(src.joinpath(trained_file(mode, kind)), load_skill).get_params()
        out[kind] = make_skill(mode, kind, env, 0, params)
    return out
