"""What a MiniGrid env's full state says: rooms, passages, objects and the agent, read from ``env.unwrapped``.

Everything here is a function of the env's public state — ``grid`` (its cells and their
objects: ``Door.is_open``, ``Door.is_locked``, ``Key``, ``Goal``, …), ``agent_pos``, ``agent_dir``
and ``carrying`` — and nothing is remembered across calls except the room map of the current
grid (walls never move within an episode, so it is recomputed only when the env builds a new grid).

* **Passages** join rooms: every door, and (``openings=True``, the four rooms) every *opening*,
  an empty cell with walls on both sides along one axis and free cells on both sides along the other.
* **Rooms** are the 4-connected components of the cells that are neither walls nor passages,
  numbered in row-major order of their first cell (so the same room gets the same number in
  every layout of a fixed wall plan, e.g. the four rooms).
* The agent's rooms ``A(s)``: the room of its cell, or, on a passage, the rooms next to that passage.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import ndimage

from minigrid.core.constants import DIR_TO_VEC

__all__ = ["RoomMap", "room_map", "front", "cell", "agent_rooms", "rooms_next_to", "is_passable",
           "objects_of", "first_in_rooms", "relative", "N_ROOMS_MAX"]

N_ROOMS_MAX = 10
"""Rooms a map may have (more raise a ``ValueError``); fixes the size of the high level's state space."""

Cell = tuple[int, int]


@dataclass(frozen=True)
class RoomMap:
    """Rooms and passages of one grid.

    Attributes:
        labels: ``int[width, height]``, the room of each cell (``-1`` on walls and passages).
        openings: the openings (passages that are not doors), in row-major order.
        n_rooms: the number of rooms.
    """

    labels: np.ndarray
    openings: tuple[Cell, ...]
    n_rooms: int


_cache: dict[int, tuple[weakref.ref, bool, RoomMap]] = {}


def _is_wall(obj: Any) -> bool:
    return obj is not None and obj.type == "wall"


def room_map(env: Any, openings: bool) -> RoomMap:
    """The :class:`RoomMap` of ``env.unwrapped.grid`` (see the module docstring)."""
    u = env.unwrapped
    grid = u.grid
    hit = _cache.get(id(u))
    if hit is not None and hit[0]() is grid and hit[1] == openings:
        return hit[2]
    w, h = grid.width, grid.height
    free = np.zeros((w, h), dtype=bool)
    for x in range(w):
        for y in range(h):
            obj = grid.get(x, y)
            free[x, y] = not _is_wall(obj) and not (obj is not None and obj.type == "door")
    found: list[Cell] = []
    if openings:
        for y in range(1, h - 1):
            for x in range(1, w - 1):
                if not free[x, y] or grid.get(x, y) is not None:
                    continue
                walls_x = _is_wall(grid.get(x - 1, y)) and _is_wall(grid.get(x + 1, y))
                walls_y = _is_wall(grid.get(x, y - 1)) and _is_wall(grid.get(x, y + 1))
                if (walls_x and free[x, y - 1] and free[x, y + 1]) or (walls_y and free[x - 1, y] and free[x + 1, y]):
                    found.append((x, y))
        for c in found:
            free[c] = False
    # row-major numbering: label the transposed array (rows = y) so the scan runs along x within each row
    lab, n = ndimage.label(free.T)
    if n > N_ROOMS_MAX:
        raise ValueError(f"the grid has {n} rooms; at most N_ROOMS_MAX={N_ROOMS_MAX} are supported")
    rm = RoomMap(lab.T.astype(np.int64) - 1, tuple(found), int(n))
    _cache[id(u)] = (weakref.ref(grid), openings, rm)
    return rm


def cell(env: Any, pos: Cell) -> Any:
    """The object on ``pos`` (``None`` for an empty cell)."""
    return env.unwrapped.grid.get(int(pos[0]), int(pos[1]))


def front(env: Any) -> Cell:
    """The cell the agent faces, ``agent_pos + DIR_TO_VEC[agent_dir]``."""
    u = env.unwrapped
    d = DIR_TO_VEC[u.agent_dir]
    return int(u.agent_pos[0] + d[0]), int(u.agent_pos[1] + d[1])


def is_passable(obj: Any) -> bool:
    """The agent can step onto a cell holding ``obj`` (empty, an open door, the goal, …)."""
    return obj is None or bool(obj.can_overlap())


def rooms_next_to(rm: RoomMap, pos: Cell) -> frozenset[int]:
    """The rooms 4-adjacent to ``pos``."""
    x, y = pos
    w, h = rm.labels.shape
    out = {int(rm.labels[x + dx, y + dy]) for dx, dy in ((1, 0), (-1, 0), (0, 1), (0, -1))
           if 0 <= x + dx < w and 0 <= y + dy < h}
    out.discard(-1)
    return frozenset(out)


def agent_rooms(env: Any, rm: RoomMap) -> frozenset[int]:
    """``A(s)``: the agent's room, or the rooms next to the passage it stands on."""
    x, y = (int(v) for v in env.unwrapped.agent_pos)
    r = int(rm.labels[x, y])
    return frozenset((r,)) if r >= 0 else rooms_next_to(rm, (x, y))


def objects_of(env: Any, kind: str) -> list[tuple[Cell, Any]]:
    """``(cell, object)`` for every object of type ``kind`` on the grid, in row-major order."""
    grid = env.unwrapped.grid
    out = []
    for i, obj in enumerate(grid.grid):
        if obj is not None and obj.type == kind:
            out.append(((i % grid.width, i // grid.width), obj))
    return out


def first_in_rooms(env: Any, rm: RoomMap, kind: str, rooms: frozenset[int],
                   where: Any = None) -> tuple[Cell, Any] | None:
    """The first object of type ``kind`` (row-major) in, or for a door next to, one of ``rooms`` and
    for which ``where(obj)`` holds (``None`` for every object); ``None`` if there is none."""
    for pos, obj in objects_of(env, kind):
        if where is not None and not where(obj):
            continue
        here = rooms_next_to(rm, pos) if rm.labels[pos] < 0 else frozenset((int(rm.labels[pos]),))
        if here & rooms:
            return pos, obj
    return None


def relative(env: Any, target: Cell) -> tuple[int, int]:
    """``(forward, right)``: ``target − agent_pos`` in the agent's frame, ``f = DIR_TO_VEC[dir]``,
    ``r = (−f_y, f_x)``: ``forward = Δ·f``, ``right = Δ·r``."""
    u = env.unwrapped
    fx, fy = (int(v) for v in DIR_TO_VEC[u.agent_dir])
    dx, dy = int(target[0]) - int(u.agent_pos[0]), int(target[1]) - int(u.agent_pos[1])
    return dx * fx + dy * fy, -dx * fy + dy * fx
