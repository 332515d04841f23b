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

The continuous hallway skills (one per room and hallway of that room, in the order of
:func:`options.regions.hallway_regions`): :func:`imitated_dmp` fits a DMP to planner
demonstrations (:func:`planner_path` → cell-centre waypoints → :func:`demonstration`);
:func:`velocity_skill` is the adapter of each kind; :func:`load_hallway_skills` reads the
trained ones (the shipped ``skills/trained/four_rooms/``, or a folder of the user's).
"""

from __future__ import annotations

import os
from collections import deque
from typing import Any

import numpy as np

from worlds import physics
from worlds.layout import Cell, Layout

from . import trained
from .dmp import DMP
from .policies import StableLinearPolicy

SKILL_KINDS = ("dmp", "stable_linear")
"""Kinds of continuous hallway skill: an imitated DMP, or the structured stable linear policy."""
DT, MAX_SPEED = 0.1, 2.0
"""Step and speed cap of the pymunk four rooms (:class:`worlds.four_rooms.FourRoomsEnv`)."""
DMP_BASIS, DMP_DURATION, DMP_KP = 8, 4.0, 3.0
"""Basis functions, duration (s) and gain of the imitated hallway DMPs."""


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

    def __init__(self, skill: Any, max_speed: float = 2.0, feedback: float = 0.0, obs_dims: int | None = None,
                 name: str | None = None):
        if not callable(getattr(skill, "act", None)):
            raise TypeError(f"{type(skill).__name__} is not a skill: it has no act(obs) method")
        if not (np.isfinite(max_speed) and max_speed > 0):
            raise ValueError(f"max_speed must be positive and finite, got {max_speed!r}")
        self.skill = skill
        self.max_speed = float(max_speed)
        self.feedback = float(feedback)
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


# ---------------------------------------------------------------- continuous hallway skills
def planner_path(layout: Layout, room: int, start: Cell, target: Cell) -> list[Cell]:
    """Shortest cell path from ``start`` to ``target`` through the room's cells (BFS on the layout graph)."""
    allowed = layout.rooms[room] | {target}
    prev = {start: None}
    queue = deque([start])
    while queue:
        cell = queue.popleft()
        if cell == target:
            break
        for n in layout.neighbours(cell):
            if n in allowed and n not in prev:
                prev[n] = cell
                queue.append(n)
    path = [target]
    while prev[path[-1]] is not None:
        path.append(prev[path[-1]])
    return path[::-1]


def demonstration(waypoints: np.ndarray, duration: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Smooth demo through waypoints: two rounds of corner cutting, then arc-length resampling on a smoothstep clock."""
    pts = np.asarray(waypoints, float)
    for _ in range(2):
        if len(pts) > 2:
            q = 0.75 * pts[:-1] + 0.25 * pts[1:]
            r = 0.25 * pts[:-1] + 0.75 * pts[1:]
            pts = np.vstack([pts[:1], np.stack([q, r], 1).reshape(-1, 2)[1:-1], pts[-1:]])
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    t = np.arange(int(round(duration / dt)) + 1) * dt
    u = t / duration
    along = (3 * u ** 2 - 2 * u ** 3) * s[-1]          # smoothstep: zero speed at both ends
    Y = np.stack([np.interp(along, s, pts[:, d]) for d in range(2)], axis=1)
    return t, Y


def planner_demonstrations(layout: Layout, room: int, starts: list[Cell],
                           target: Cell) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """``(ts, Ys)``: the planner path from each of ``starts`` to ``target``, smoothed by :func:`demonstration`."""
    ts, Ys = [], []
    for cell in starts:
        path = planner_path(layout, room, cell, target)
        t, Y = demonstration([physics.cell_center(layout, c) for c in path], DMP_DURATION, DT)
        ts.append(t)
        Ys.append(Y)
    return ts, Ys


def imitated_dmp(layout: Layout, room: int, target: Cell, rng: np.random.Generator, n_demos: int = 8) -> DMP:
    """A DMP imitated from planner demonstrations out of ``n_demos`` room cells, its goal at ``target``'s centre."""
    cells = [c for c in sorted(layout.rooms[room], key=layout.index.__getitem__) if c != target]
    picks = rng.choice(len(cells), size=min(n_demos, len(cells)), replace=False)
    goal = np.array(physics.cell_center(layout, target))
    ts, Ys = planner_demonstrations(layout, room, [cells[i] for i in sorted(picks.tolist())], target)
    return dmp_from_demonstrations(ts, Ys, goal)


def dmp_from_demonstrations(ts: list[np.ndarray], Ys: list[np.ndarray], goal: np.ndarray) -> DMP:
    """The hallway skills' DMP (velocity tracking) imitating ``(ts, Ys)`` (ridge 1e-6), its goal set to ``goal``."""
    dmp = DMP(2, n_basis=DMP_BASIS, duration=DMP_DURATION, dt=DT, kp=DMP_KP, kd=1.0, feedforward=0.0)
    dmp.imitate(ts, Ys, ridge=1e-6)
    dmp.goal = goal
    return dmp


def velocity_skill(skill: Any, max_speed: float = MAX_SPEED) -> VelocityCommand:
    """The world-action adapter of each kind: a DMP tracks with velocity feedback, a policy commands directly."""
    if isinstance(skill, DMP):
        return VelocityCommand(skill, max_speed, feedback=1.0)
    return VelocityCommand(skill, max_speed, feedback=0.0, obs_dims=4)


def skill_file(kind: str, index: int) -> str:
    """File name of trained hallway skill ``index`` of ``kind``: ``<kind>_<index>.npz``."""
    return f"{kind}_{index}.npz"


def load_hallway_skills(kind: str = "dmp", directory: str | os.PathLike | None = None) -> tuple[list, dict]:
    """The trained hallway skills of ``kind`` in option order, and their training record (``<kind>.json``).

    ``directory`` holds them (default: the shipped ``skills/trained/four_rooms/``).
    """
    if kind not in SKILL_KINDS:
        raise ValueError(f"unknown skill kind {kind!r}; choose from {list(SKILL_KINDS)}")
    src = trained.source(directory) if directory is not None else trained.source().joinpath("four_rooms")
    meta = trained.read_json(src.joinpath(f"{kind}.json"))
    if not meta:
        raise FileNotFoundError(f"no trained {kind} skills in {src}: train them with "
                                f"`skillworks hallway --world continuous --train --skills {kind}`")
    cls = DMP if kind == "dmp" else StableLinearPolicy
    skills = [trained.load(src.joinpath(skill_file(kind, i)), cls.load) for i in range(len(meta["skills"]))]
    return skills, meta
