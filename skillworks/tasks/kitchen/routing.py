"""Routes for the kitchen skills: shortest cell paths, line-of-sight shortcuts, wall clearance.

A :class:`Router` gives a shortest path over the layout's cell
graph (cells blocked by the other blocks cost 21 instead of 1) from the moving
point's cell to the goal's cell, shortcut to the farthest path point visible
with a clearance ``c`` (every point of the segment at least ``c`` from the walls
— distances from an exact Euclidean distance transform of the map — and
``c + r_j`` from the other blocks' centres).  Closer than ``c`` to a wall, the
part of the command that goes closer is dropped and a push of up to ``4·(c − clear)``
away is added (:meth:`Router.slide`), so the agent slides along walls and other
blocks instead of into them.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
from scipy.ndimage import distance_transform_edt
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra, shortest_path

from worlds.layout import Layout

from worlds.validation import declare, real

__all__ = ["REPULSION", "Router", "router_for"]


REPULSION = 4.0
"""Gain (1/s) of the push away from walls closer than a route's clearance (:meth:`Router.repulsion`)."""


class Router:
    """Shortest cell paths with line-of-sight shortcuts and wall clearance (module docstring).

    Args:
        layout: the map (walls ``#``; one cell = 1 world unit, ``y`` up).
        resolution: grid step of the clearance field in world units.
    """

    @declare(resolution=real(ge=0.01, le=1))  # a fine grid of (1/resolution)² cells per map cell
    def __init__(self, layout: Layout, resolution: float = 0.05):
        self.layout = layout
        self.resolution = resolution
        H, W = layout.height, layout.width
        k = int(round(1.0 / self.resolution))
        free = np.zeros((H, W), dtype=bool)
        for r, c in layout.cells:
            free[r, c] = True
        fine = np.kron(free, np.ones((k, k), dtype=bool))  # fine row 0 = top of the map
        self._k = k
        self._clear = distance_transform_edt(fine) * self.resolution
        self._H = H
        cells = list(layout.cells)
        self._cells = np.array(cells, dtype=np.int64)
        self._index = -np.ones((H, W), dtype=np.int64)
        for i, (r, c) in enumerate(cells):
            self._index[r, c] = i
        rows, cols = [], []
        for i, cell in enumerate(cells):
            for n in layout.neighbours(cell):
                rows.append(i)
                cols.append(int(self._index[n]))
        self._edges = (np.asarray(rows), np.asarray(cols))
        self._cache: dict[tuple, np.ndarray] = {}
        graph = csr_matrix((np.ones(len(rows)), self._edges), shape=(len(cells), len(cells)))
        _, pred = shortest_path(graph, unweighted=True, return_predecessors=True)
        self._pred = pred  # pred[goal, i]: the next cell from i towards goal (paths are symmetric)
        self._centres = np.column_stack([self._cells[:, 1] + 0.5, H - self._cells[:, 0] - 0.5])

    def clearance(self, points: np.ndarray) -> np.ndarray:
        """Distance from each point ``(..., 2)`` to the nearest wall (0 inside walls and outside the map)."""
        p = np.asarray(points, dtype=float)
        j = np.floor(p[..., 0] / self.resolution).astype(np.int64)
        i = np.floor((self._H - p[..., 1]) / self.resolution).astype(np.int64)
        ok = (i >= 0) & (i < self._clear.shape[0]) & (j >= 0) & (j < self._clear.shape[1])
        out = np.zeros(p.shape[:-1])
        out[ok] = self._clear[i[ok], j[ok]]
        return out

    def visible(self, a: np.ndarray, b: np.ndarray, clearance: float) -> np.ndarray:
        """Whether the segments ``a → b`` (``(n, 2)`` each, or one point ``a``) keep ``clearance`` from every wall."""
        a, b = np.broadcast_arrays(np.atleast_2d(a), np.atleast_2d(b))
        n = max(2, int(math.ceil(np.max(np.linalg.norm(b - a, axis=1)) / (0.5 * self.resolution))) + 1)
        s = np.linspace(0.0, 1.0, n)[None, :, None]
        pts = a[:, None, :] + s * (b - a)[:, None, :]
        return (self.clearance(pts) >= clearance).all(axis=1)

    def slide(self, p: np.ndarray, v: np.ndarray, clearance: float, gain: float) -> np.ndarray:
        """``v`` near walls: closer than ``c`` to a wall, drop the part of ``v`` that goes closer and add
        ``gain·(c − clear(p))·ĝ`` (``ĝ`` the unit gradient of the clearance), so the point slides along
        the wall's clearance contour and backs off to ``c``."""
        h = self.resolution
        c0 = float(self.clearance(p))
        if c0 >= clearance:
            return v
        q = np.asarray(p, dtype=float) + np.array([[h, 0.0], [-h, 0.0], [0.0, h], [0.0, -h]])
        c = self.clearance(q)
        g = np.array([c[0] - c[1], c[2] - c[3]])
        n = float(np.hypot(g[0], g[1]))
        if n < 1e-12:
            return v
        g /= n
        toward = float(v @ g)
        return v - min(toward, 0.0) * g + gain * (clearance - c0) * g

    def cell_index(self, p: np.ndarray) -> int:
        r = self._H - 1 - int(math.floor(p[1]))
        c = int(math.floor(p[0]))
        if not (0 <= r < self._H and 0 <= c < self.layout.width) or self._index[r, c] < 0:
            return -1
        return int(self._index[r, c])

    def _blocked(self, points: np.ndarray, obstacles: np.ndarray | None, clearance: float) -> np.ndarray:
        """``bool[...]``: points closer than ``clearance + r`` to an obstacle disk ``(x, y, r)``."""
        if obstacles is None or len(obstacles) == 0:
            return np.zeros(points.shape[:-1], dtype=bool)
        d = np.linalg.norm(points[..., None, :] - obstacles[:, :2], axis=-1)
        return (d < clearance + obstacles[:, 2]).any(axis=-1)

    def path(self, p: np.ndarray, goal: np.ndarray, obstacles: np.ndarray | None = None,
             clearance: float = 0.0) -> np.ndarray:
        """Cell-centre waypoints from ``p``'s cell to ``goal``'s cell, ending at ``goal`` itself.

        Cells whose centre an obstacle disk blocks cost ``1 + 20`` to enter instead of 1.
        """
        i, g = self.cell_index(p), self.cell_index(goal)
        if i < 0 or g < 0 or i == g:
            return np.asarray(goal, dtype=float)[None]
        pred = self._pred[g]
        if obstacles is not None and len(obstacles):
            blocked = self._blocked(self._centres, obstacles, clearance)
            if blocked.any():
                key = (g, blocked.tobytes())
                pred = self._cache.get(key)
                if pred is None:
                    cost = 1.0 + 20.0 * blocked
                    rows, cols = self._edges
                    graph = csr_matrix((cost[rows], (rows, cols)), shape=(len(cost), len(cost)))
                    _, pred = dijkstra(graph.T, indices=g, return_predecessors=True)
                    if len(self._cache) > 4096:
                        self._cache.clear()
                    self._cache[key] = pred
        hops = []
        while i != g and i >= 0:
            i = int(pred[i])
            hops.append(i)
        pts = self._centres[hops[:-1]] if len(hops) > 1 else np.empty((0, 2))
        return np.vstack([pts, np.asarray(goal, dtype=float)[None]])

    @staticmethod
    def effective(p: np.ndarray, goal: np.ndarray, obstacles: np.ndarray | None, clearance: float) -> np.ndarray:
        """Obstacles as ``(x, y, R)`` with ``R = min(c + r, ‖p − centre‖ − 10⁻³)``; those holding the goal dropped."""
        if obstacles is None or len(obstacles) == 0:
            return np.empty((0, 3))
        reach = clearance + obstacles[:, 2]
        obstacles = obstacles[np.linalg.norm(obstacles[:, :2] - goal, axis=1) >= reach]
        d = np.linalg.norm(obstacles[:, :2] - p, axis=1)
        return np.column_stack([obstacles[:, :2], np.minimum(clearance + obstacles[:, 2], d - 1e-3)])

    def slide_obstacles(self, p: np.ndarray, v: np.ndarray, obstacles: np.ndarray | None,
                        clearance: float) -> np.ndarray:
        """Drop the part of ``v`` that goes towards an obstacle whose inflated disk already holds ``p``."""
        if obstacles is None or len(obstacles) == 0:
            return v
        for x, y, r in obstacles:
            u = np.asarray(p, dtype=float) - (x, y)
            d = float(np.hypot(u[0], u[1]))
            if 1e-9 < d < clearance + r:
                u /= d
                v = v - min(float(v @ u), 0.0) * u
        return v

    def waypoint(self, p: np.ndarray, goal: np.ndarray, clearance: float,
                 obstacles: np.ndarray | None = None) -> tuple[np.ndarray, float]:
        """The farthest path point visible from ``p``; and the path length left.

        Visible: the segment keeps ``c`` from the walls and ``c + r`` from the centres of
        the obstacle disks ``(x, y, r)``, where ``c = clearance``; both are lowered to what
        ``p`` already has (so a point near a wall or an obstacle can leave it but not go
        deeper) and, for the goal, to the goal's own.  Obstacles holding the goal are ignored.
        """
        p = np.asarray(p, dtype=float)
        goal = np.asarray(goal, dtype=float)
        obstacles = self.effective(p, goal, obstacles, clearance)
        pts = self.path(p, goal, obstacles, 0.0)
        if len(pts) == 1:
            return pts[0], float(np.linalg.norm(pts[0] - p))
        c = np.full(len(pts), min(float(clearance), float(self.clearance(p)) - 1e-3))
        c[-1] = min(c[-1], float(self.clearance(goal)) - 1e-3)
        n = max(2, int(math.ceil(float(np.max(np.linalg.norm(pts - p, axis=1))) / (0.5 * self.resolution))) + 1)
        seg = p + np.linspace(0.0, 1.0, n)[None, :, None] * (pts[:, None, :] - p)
        seen = (self.clearance(seg) >= c[:, None]).all(axis=1)
        if len(obstacles):
            seen &= ~self._blocked(seg[:, ::4], obstacles, 0.0).any(axis=1)
        k = int(np.flatnonzero(seen)[-1]) if seen.any() else 0
        rest = float(np.linalg.norm(np.diff(pts[k:], axis=0), axis=1).sum()) if k < len(pts) - 1 else 0.0
        return pts[k], float(np.linalg.norm(pts[k] - p)) + rest


@lru_cache(maxsize=8)
def router_for(text: str) -> Router:
    """The :class:`Router` of a layout given as its text (cached: skills of one kitchen share it)."""
    return Router(Layout.from_string(text))
