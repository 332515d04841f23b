"""The continuous hallway skills of the pymunk four rooms.

The continuous hallway skills (one per room and hallway of that room, in the order of
:func:`options.regions.hallway_regions`): :func:`imitated_dmp` fits a DMP to planner
demonstrations (:func:`planner_path` → cell-centre waypoints → :func:`demonstration`);
:func:`skills.velocity.velocity_skill` is the adapter of each kind; :func:`load_hallway_skills` reads the
trained ones (the shipped ``skills/trained/four_rooms/``, or a folder of the user's).
"""

from __future__ import annotations

import os
from collections import deque

import numpy as np

from worlds import physics
from worlds.layout import Cell, Layout

from skills import trained
from skills.dmp import DMP
from skills.policies import StableLinearPolicy

SKILL_KINDS = ("dmp", "stable_linear")
"""Kinds of continuous hallway skill: an imitated DMP, or the structured stable linear policy."""
DT = 0.1
"""Step (s) of the pymunk four rooms (:class:`worlds.four_rooms.FourRoomsEnv`); speed cap in :mod:`skills.velocity`."""
DMP_BASIS, DMP_DURATION, DMP_KP = 8, 4.0, 3.0
"""Basis functions, duration (s) and gain of the imitated hallway DMPs."""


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
