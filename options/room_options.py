"""The hallway options of Sutton, Precup & Singh (1999), built for any layout.

For every room and every hallway ``h`` opening onto it there is one option:

* initiation set: the room's cells plus the room's *other* hallways;
* policy: a shortest path inside the room to ``h`` that never steps onto
  another hallway (breadth-first search from ``h`` over the room's cells;
  ties broken by action order up, down, left, right);
* termination: ``β = 0`` on the room's cells, ``β = 1`` everywhere else —
  the target hallway, the other hallways, other rooms.

On the four rooms this gives the paper's eight options (two per room).

**Dead-end rooms.**  A room with a single hallway (:func:`dead_end_rooms`) cannot be entered
by those options: its only option starts inside it, and the options of the rooms beyond
its hallway stop at the hallway.  Over options alone a goal inside it is unreachable.
By default (``enter_dead_ends=True``) :func:`hallway_options` therefore appends, after the
options above and in room order, one *entering option* per dead-end room ``r`` with hallway
``h`` (:func:`entering_options`), named ``"enter room r via hallway h"``:

* initiation set: the cells of the rooms on the other side of ``h``, their other
  hallways, and ``h`` itself;
* policy: a shortest path inside those rooms to ``h`` (the same search and ties as
  above), then the step through ``h`` into ``r``;
* termination: ``β = 1`` on the cells of ``r`` — the option stops on the first interior
  cell, from where the room's own option leads out again — and everywhere it may not
  run; ``β = 0`` in the rooms beyond ``h`` and on ``h``.

The name says which rooms needed one.  With ``enter_dead_ends=False`` the list is the
plain hallway options, and a :class:`UserWarning` names the dead-end rooms left unenterable.

On the continuous worlds the same options run skills (any objects with ``act(obs)``):
:func:`skill_hallway_options` wraps one skill per :func:`~options.regions.hallway_regions`
entry, and :func:`goal_option` one that goes to a goal cell inside a room.
"""

from __future__ import annotations

import warnings
from collections import deque
from collections.abc import Sequence
from typing import Any

import numpy as np

from worlds.layout import MOVES, Cell, Layout

from options.option import Option, TabularOption
from options.regions import goal_regions, hallway_regions


def _doors(layout: Layout, room_id: int) -> list[Cell]:
    return [h for h in layout.hallways if room_id in layout.hallway_rooms[h]]


def dead_end_rooms(layout: Layout) -> list[int]:
    """Indices of the rooms of ``layout`` with exactly one hallway, ascending."""
    if not isinstance(layout, Layout):
        raise TypeError(f"layout must be a worlds.layout.Layout, got {type(layout).__name__}")
    return [r for r in range(len(layout.rooms)) if len(_doors(layout, r)) == 1]


def hallway_options(layout: Layout, enter_dead_ends: bool = True) -> list[TabularOption]:
    """One option per (room, hallway of that room), ordered by room then hallway; then, unless
    ``enter_dead_ends`` is False, :func:`entering_options` for the dead-end rooms (module docstring)."""
    if not layout.hallways:
        raise ValueError("the layout has no hallways: hallway options need rooms joined by hallways")
    if not isinstance(enter_dead_ends, bool):
        raise TypeError(f"enter_dead_ends must be a bool, got {enter_dead_ends!r}")
    n = layout.n_cells
    out = []
    for room_id, room in enumerate(layout.rooms):
        doors = _doors(layout, room_id)
        for target in doors:
            others = [h for h in doors if h != target]
            dist = _distances_to(layout, target, room)
            actions = np.full(n, -1, dtype=np.int64)
            for cell in sorted(room, key=layout.index.__getitem__) + others:
                actions[layout.index[cell]] = _downhill(layout, cell, dist)
            init = np.zeros(n, dtype=bool)
            beta = np.ones(n)
            for cell in room:
                init[layout.index[cell]] = True
                beta[layout.index[cell]] = 0.0
            for cell in others:
                init[layout.index[cell]] = True
            name = f"room {room_id} -> hallway {target}"
            out.append(TabularOption(name, init, actions, beta))
    dead = dead_end_rooms(layout)
    if enter_dead_ends:
        return out + entering_options(layout)
    if dead:
        warnings.warn(f"rooms {dead} have a single hallway: no hallway option enters them "
                      "(enter_dead_ends=True adds options that do)", UserWarning, stacklevel=2)
    return out


def entering_options(layout: Layout) -> list[TabularOption]:
    """One option per dead-end room ``r`` (:func:`dead_end_rooms`) that enters it through its hallway,
    named ``"enter room r via hallway h"`` (module docstring)."""
    n = layout.n_cells
    out = []
    for room_id in dead_end_rooms(layout):
        (door,) = _doors(layout, room_id)
        beyond = [q for q in layout.hallway_rooms[door] if q != room_id]
        outside: set[Cell] = set().union(*(layout.rooms[q] for q in beyond)) if beyond else set()
        dist = _distances_to(layout, door, outside)
        inside = next(c for c in layout.neighbours(door) if layout.room_of(c) == room_id)
        others = sorted({h for q in beyond for h in _doors(layout, q) if h != door}, key=layout.index.__getitem__)
        actions = np.full(n, -1, dtype=np.int64)
        init = np.zeros(n, dtype=bool)
        beta = np.ones(n)
        for cell in sorted(outside, key=layout.index.__getitem__) + others:
            actions[layout.index[cell]] = _downhill(layout, cell, dist)
            init[layout.index[cell]] = True
        for cell in outside | {door}:
            beta[layout.index[cell]] = 0.0
        actions[layout.index[door]] = MOVES.index((inside[0] - door[0], inside[1] - door[1]))
        init[layout.index[door]] = True
        out.append(TabularOption(f"enter room {room_id} via hallway {door}", init, actions, beta))
    return out


def skill_hallway_options(skills: Sequence[Any], layout: Layout, time_limit: int = 60) -> list[Option]:
    """One option per (room, hallway of that room) running ``skills[i]``, ordered as :func:`hallway_regions`.

    Initiation: the room or its other hallways; termination: the target hallway reached,
    or the room left; at most ``time_limit`` steps.
    """
    regions = hallway_regions(layout)
    if len(skills) != len(regions):
        raise ValueError(f"{len(skills)} skills for {len(regions)} hallway options")
    return [Option.from_skill(s, init, term, time_limit, name=f"room {room} -> hallway {target}")
            for s, (room, target, init, term) in zip(skills, regions)]


def goal_option(skill: Any, layout: Layout, goal: Cell, time_limit: int = 60) -> Option:
    """An option running ``skill`` to ``goal`` inside a room (regions: :func:`~options.regions.goal_regions`)."""
    room, init, term = goal_regions(layout, goal)
    return Option.from_skill(skill, init, term, time_limit, name=f"room {room} -> goal {goal}")


def _distances_to(layout: Layout, target: Cell, room: set[Cell]) -> dict[Cell, int]:
    """BFS distances from ``target`` through the room's cells only."""
    dist = {target: 0}
    queue = deque([target])
    while queue:
        cell = queue.popleft()
        for n in layout.neighbours(cell):
            if n in room and n not in dist:
                dist[n] = dist[cell] + 1
                queue.append(n)
    return dist


def _downhill(layout: Layout, cell: Cell, dist: dict[Cell, int]) -> int:
    """The first action (in MOVES order) that reduces the distance to the target."""
    here = dist.get(cell)
    best, best_d = -1, here if here is not None else np.inf
    for a, (dr, dc) in enumerate(MOVES):
        d = dist.get((cell[0] + dr, cell[1] + dc))
        if d is not None and d < best_d:
            best, best_d = a, d
    if best < 0:
        raise ValueError(f"cell {cell} cannot reach the option's hallway inside its room")
    return best
