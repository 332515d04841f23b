"""The hallway options of Sutton, Precup & Singh (1999), built for any layout.

For every room and every hallway ``h`` opening onto it there is one option:

* initiation set: the room's cells plus the room's *other* hallways;
* policy: a shortest path inside the room to ``h`` that never steps onto
  another hallway (breadth-first search from ``h`` over the room's cells;
  ties broken by action order up, down, left, right);
* termination: ``β = 0`` on the room's cells, ``β = 1`` everywhere else —
  the target hallway, the other hallways, other rooms.

On the four rooms this gives the paper's eight options (two per room).

On the continuous worlds the same options run skills (any objects with ``act(obs)``):
:func:`skill_hallway_options` wraps one skill per :func:`~options.regions.hallway_regions`
entry, and :func:`goal_option` one that goes to a goal cell inside a room.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from typing import Any

import numpy as np

from worlds.layout import MOVES, Cell, Layout

from .option import Option, TabularOption
from .regions import goal_regions, hallway_regions


def hallway_options(layout: Layout) -> list[TabularOption]:
    """One option per (room, hallway of that room), ordered by room then hallway."""
    if not layout.hallways:
        raise ValueError("the layout has no hallways: hallway options need rooms joined by hallways")
    n = layout.n_cells
    out = []
    for room_id, room in enumerate(layout.rooms):
        doors = [h for h in layout.hallways if room_id in layout.hallway_rooms[h]]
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
