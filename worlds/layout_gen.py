"""Random room-and-door layouts from a seed, with dead-end rooms.

:func:`random_layout` draws a ``rows × cols`` grid of rectangular rooms: every row of rooms
has a random height and every column a random width (uniform in ``[min_size, max_size]``),
walls one cell thick between them and around the map.  Doors are one-cell gaps in the
shared walls, at a uniform position along the wall:

1. a uniformly random spanning tree of the room-adjacency grid (Wilson 1996, "Generating
   random spanning trees more quickly than the cover time": loop-erased random walks) gets
   one door per tree edge, so every room is reachable;
2. every other shared wall whose two rooms both have two or more tree doors gets a door with
   probability ``extra_doors`` (loops in the room graph).

The tree's leaves keep a single door: they are the *dead-end rooms* (a tree on ``m ≥ 2``
rooms has at least two leaves).  Rooms are at least two cells wide, so each door opens on
both sides onto an area two cells wide and :class:`~worlds.layout.Layout` detects exactly
the doors as its hallways.  The same seed and spec give the same map in any process.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .layout import Layout
from .validation import LIMITS, InvalidParameter, Pair, declare, declare_fields, integer, real

__all__ = ["RoomGridSpec", "random_layout", "random_layouts"]


@declare_fields(Pair("min_size", "max_size"), rows=integer(ge=1, le=4096), cols=integer(ge=1, le=4096),
                min_size=integer(ge=2, le=4096), max_size=integer(ge=2, le=4096), extra_doors=real(ge=0, le=1))
@dataclass(frozen=True)
class RoomGridSpec:
    """Shape of a random room grid: ``rows × cols`` rooms of ``min_size … max_size`` cells a side,
    and the probability ``extra_doors`` of a door in a shared wall off the spanning tree."""

    rows: int = 3
    cols: int = 3
    min_size: int = 2
    max_size: int = 5
    extra_doors: float = 0.3

    def __post_init__(self):
        if self.rows * self.cols < 2:
            raise InvalidParameter(f"RoomGridSpec: rows × cols = {self.rows} × {self.cols}: must be at least 2 rooms")
        cells = (self.rows * (self.max_size + 1) + 1) * (self.cols * (self.max_size + 1) + 1)
        if cells > LIMITS["layout_cells"]:
            raise InvalidParameter(f"RoomGridSpec: rows = {self.rows}, cols = {self.cols} and max_size = {self.max_size} "
                                   f"make a map of up to {cells:,} cells: must be at most {LIMITS['layout_cells']:,}")

def _neighbours(room: int, rows: int, cols: int) -> list[int]:
    i, j = divmod(room, cols)
    out = []
    for di, dj in ((-1, 0), (1, 0), (0, -1), (0, 1)):
        if 0 <= i + di < rows and 0 <= j + dj < cols:
            out.append((i + di) * cols + j + dj)
    return out


def _spanning_tree(rows: int, cols: int, rng: np.random.Generator) -> list[tuple[int, int]]:
    """Edges ``(a, b)``, ``a < b``, of a uniform random spanning tree of the grid (Wilson's algorithm)."""
    m = rows * cols
    in_tree = np.zeros(m, bool)
    in_tree[int(rng.integers(m))] = True
    nxt = np.full(m, -1)
    edges = []
    for start in range(m):
        u = start
        while not in_tree[u]:
            nb = _neighbours(u, rows, cols)
            nxt[u] = nb[int(rng.integers(len(nb)))]
            u = int(nxt[u])
        u = start
        while not in_tree[u]:
            in_tree[u] = True
            edges.append((min(u, int(nxt[u])), max(u, int(nxt[u]))))
            u = int(nxt[u])
    return sorted(edges)


@declare(seed=integer(ge=0))
def random_layout(seed: int, spec: RoomGridSpec = RoomGridSpec()) -> Layout:
    """The random room grid of ``spec`` drawn by ``numpy.random.default_rng(seed)`` (module docstring)."""
    if not isinstance(spec, RoomGridSpec):
        raise TypeError(f"spec must be a RoomGridSpec, got {type(spec).__name__}")
    rng = np.random.default_rng(seed)
    rows, cols = spec.rows, spec.cols
    hs = rng.integers(spec.min_size, spec.max_size + 1, size=rows)
    ws = rng.integers(spec.min_size, spec.max_size + 1, size=cols)
    ys = np.concatenate([[0], np.cumsum(hs + 1)])
    xs = np.concatenate([[0], np.cumsum(ws + 1)])
    grid = np.full((ys[-1] + 1, xs[-1] + 1), "#")
    for i in range(rows):
        for j in range(cols):
            grid[ys[i] + 1:ys[i + 1], xs[j] + 1:xs[j + 1]] = "."
    tree = _spanning_tree(rows, cols, rng)
    degree = np.bincount(np.asarray(tree).ravel(), minlength=rows * cols)
    walls = sorted({(a, b) for a in range(rows * cols) for b in _neighbours(a, rows, cols) if a < b})
    chosen = set(tree)
    for a, b in walls:
        draw = rng.random()
        if (a, b) not in chosen and degree[a] >= 2 and degree[b] >= 2 and draw < spec.extra_doors:
            chosen.add((a, b))
    for a, b in walls:
        offset = rng.random()
        if (a, b) not in chosen:
            continue
        i, j = divmod(a, cols)
        if b == a + 1:                                   # wall to the right of room a
            grid[ys[i] + 1 + int(offset * hs[i]), xs[j + 1]] = "."
        else:                                            # wall below room a
            grid[ys[i + 1], xs[j] + 1 + int(offset * ws[j])] = "."
    return Layout.from_string("\n".join("".join(r) for r in grid))


@declare(n=integer(ge=1, le=LIMITS["size"]), seed=integer(ge=0))
def random_layouts(n: int, seed: int = 0, spec: RoomGridSpec = RoomGridSpec()) -> list[Layout]:
    """``n`` layouts, :func:`random_layout` of seeds ``seed, seed + 1, …``."""
    return [random_layout(seed + i, spec) for i in range(n)]
