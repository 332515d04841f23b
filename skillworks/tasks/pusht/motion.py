"""The motion skills of PushT, written as controllers: walk around the block, press along a direction.

Both are given, not learned, and named so in every label.  They read the block's polygons
(:class:`~skillworks.tasks.pusht.world.BlockShape`) and the observation ``[agent x, y, block
x, y, θ]``; their action is the env's own: the agent's target position, clipped to the
action box ``[0, 512]²`` (the only clip).

A push ``(c, u, d)`` is given in the block's frame: a contact point ``c`` on the block's
outline, a unit direction ``u`` pointing into the block, and a depth ``d`` (pixels past first
contact).  :class:`PushSkill` runs it in three phases:

1. **walk**: from the agent to the approach point ``a = c − (r + g)·u`` (``r`` the agent's
   radius, ``g`` a gap) along the shortest path around the block grown by ``r + 3g/4``:
   a visibility graph over the grown outline's corners (Dijkstra), its waypoints taken in
   turn, each reached within ``reach`` pixels (the last within ``settle`` pixels);
2. **press**: the target moves from ``a`` along ``u`` by ``step`` pixels per env step, up to
   ``a + (r + g + d)·u``, and is held there for ``hold`` steps;
3. **retreat**: the target goes back to ``a`` until the agent is clear of the block.

:func:`push_set` builds the discrete set of pushes the high level chooses among: ``n``
contact points evenly spaced along the outline, each with the inward normal turned by each
of ``angles`` (where that approach point is clear of the grown block), at each of ``depths``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.sparse.csgraph import dijkstra

from worlds.validation import declare_fields

from options.core.checks import check_count, check_positive

from .world import BlockShape, to_block, to_world

__all__ = ["Push", "MotionConfig", "PushSkill", "push_set", "outline"]

LOW, HIGH = 0.0, 512.0
"""The env's action box: targets are clipped to it."""


@dataclass(frozen=True)
class Push:
    """A push in the block's frame: contact point, unit direction into the block, depth (pixels)."""

    contact: tuple[float, float]
    direction: tuple[float, float]
    depth: float


@declare_fields()
@dataclass(frozen=True)
class MotionConfig:
    """The controllers' settings (pixels and env steps)."""

    gap: float = 8.0
    """Clearance between the agent and the block at the approach point; the walk keeps ``3/4`` of it."""
    reach: float = 12.0
    """A waypoint of the walk counts as reached within this distance."""
    settle: float = 2.5
    """The approach point counts as reached within this distance."""
    step: float = 12.0
    """Target advance per env step while pressing."""
    hold: int = 2
    """Env steps the press target is held at full depth."""
    walk_limit: int = 40
    """Env steps after which a walk gives up (the option then ends)."""

    def __post_init__(self) -> None:
        for name in ("gap", "reach", "settle", "step"):
            check_positive(getattr(self, name), f"MotionConfig.{name}")
        for name in ("hold", "walk_limit"):
            check_count(getattr(self, name), f"MotionConfig.{name}", optional=False)


def outline(shape: BlockShape):
    """The block's outline as one shapely polygon (the union of its polygons) in the block's frame."""
    from shapely.geometry import Polygon
    from shapely.ops import unary_union

    return unary_union([Polygon(p) for p in shape.polygons])


def push_set(shape: BlockShape, n_contacts: int = 16, angles: tuple[float, ...] = (-0.5, 0.0, 0.5),
             depths: tuple[float, ...] = (4.0, 12.0, 36.0), gap: float = MotionConfig.gap) -> list[Push]:
    """``n_contacts`` points evenly along the outline × inward normal turned by each angle (rad) × each depth."""
    check_count(n_contacts, "n_contacts", optional=False)
    if not depths or min(depths) <= 0:
        raise ValueError(f"depths must be positive, got {depths!r}")
    body = outline(shape)
    grown = body.buffer(shape.agent_radius + 0.75 * gap)
    ring = body.exterior
    pushes = []
    from shapely.geometry import Point
    for s in (np.arange(n_contacts) + 0.5) / n_contacts * ring.length:
        p = np.array(ring.interpolate(s).coords[0])
        q = np.array(ring.interpolate(s + 1e-3).coords[0]) - np.array(ring.interpolate(s - 1e-3).coords[0])
        normal = np.array([q[1], -q[0]]) / np.linalg.norm(q)
        if body.contains(Point(*(p + 0.5 * normal))) is False:       # point the normal into the block
            normal = -normal
        for angle in angles:
            c, s_ = np.cos(angle), np.sin(angle)
            u = np.array([c * normal[0] - s_ * normal[1], s_ * normal[0] + c * normal[1]])
            if grown.contains(Point(*(p - (shape.agent_radius + gap) * u))):
                continue                                               # an approach point the walk cannot reach
            pushes.extend(Push((float(p[0]), float(p[1])), (float(u[0]), float(u[1])), float(d)) for d in depths)
    return pushes


class PushSkill:
    """One push as a skill: walk around the block to the approach point, press, retreat (module docstring).

    ``done`` turns true when the push is over (or the walk gave up); the option's
    termination reads it.
    """

    def __init__(self, shape: BlockShape, push: Push, config: MotionConfig | None = None):
        self.shape, self.push = shape, push
        self.config = config or MotionConfig()
        self.name = f"push at ({push.contact[0]:.0f}, {push.contact[1]:.0f}) depth {push.depth:g}"
        self._body = outline(shape)
        self.reset()

    def reset(self, obs: Any = None) -> None:
        self.phase, self.waypoints, self.k, self.done = "walk", None, 0, False

    def _geometry(self, pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        c = np.asarray(self.push.contact, dtype=float)
        u = np.asarray(self.push.direction, dtype=float)
        r = self.shape.agent_radius + self.config.gap
        world = to_world(np.stack([c - r * u, c - r * u + u]), pose)
        return world[0], world[1] - world[0]

    def _path(self, start: np.ndarray, goal: np.ndarray, pose: np.ndarray) -> list[np.ndarray]:
        """Shortest path from ``start`` to ``goal`` around the block grown by ``r + 3g/4`` (visibility graph)."""
        import shapely
        from shapely import affinity
        from shapely.geometry import Point

        grown = self._body.buffer(self.shape.agent_radius + 0.75 * self.config.gap, quad_segs=2)
        grown = affinity.affine_transform(grown, [np.cos(pose[2]), -np.sin(pose[2]), np.sin(pose[2]),
                                                  np.cos(pose[2]), pose[0], pose[1]])
        if grown.contains(Point(*start)):              # touching the block: first step out, straight away from it
            out = grown.exterior.interpolate(grown.exterior.project(Point(*start)))
            start_out = np.array(out.coords[0])
            d = start_out - start
            start_out = start_out + 2.0 * d / max(np.linalg.norm(d), 1e-9)
            return [start_out] + self._path(start_out, goal, pose)
        inner = grown.buffer(-0.5)
        corners = np.array(grown.buffer(1.0, quad_segs=2).exterior.coords[:-1])
        nodes = np.vstack([start, goal, corners])
        n = len(nodes)
        i, j = np.triu_indices(n, 1)
        blocked = shapely.intersects(inner, shapely.linestrings(np.stack([nodes[i], nodes[j]], axis=1)))
        cost = np.zeros((n, n))
        cost[i[~blocked], j[~blocked]] = np.linalg.norm(nodes[i[~blocked]] - nodes[j[~blocked]], axis=1)
        cost = cost + cost.T
        dist, prev = dijkstra(cost, indices=0, return_predecessors=True)
        if not np.isfinite(dist[1]):
            return [goal]
        path, k = [], 1
        while k != 0:
            path.append(nodes[k])
            k = prev[k]
        return path[::-1]

    def act(self, obs: Any) -> np.ndarray:
        o = np.asarray(obs, dtype=float)
        agent, pose = o[:2], o[2:5]
        approach, u = self._geometry(pose)
        cfg = self.config
        self.k += 1
        if self.phase == "walk":
            if self.waypoints is None:
                self.waypoints = self._path(agent, approach, pose)
            while len(self.waypoints) > 1 and np.linalg.norm(self.waypoints[0] - agent) < cfg.reach:
                self.waypoints.pop(0)
            if len(self.waypoints) == 1 and np.linalg.norm(approach - agent) < cfg.settle:
                self.phase, self.k, self.start, self.u = "press", 0, approach, u
            elif self.k > cfg.walk_limit:
                self.done = True
            else:
                return np.clip(self.waypoints[0], LOW, HIGH).astype(np.float32)
        if self.phase == "press":
            full = self.shape.agent_radius + cfg.gap + self.push.depth
            if self.k * cfg.step >= full + cfg.hold * cfg.step:
                self.phase = "retreat"
            else:
                return np.clip(self.start + min(self.k * cfg.step, full) * self.u, LOW, HIGH).astype(np.float32)
        clear = self.shape.agent_radius + 0.75 * cfg.gap
        from shapely.geometry import Point
        if self._body.distance(Point(*to_block(agent, pose))) >= clear:
            self.done = True
        return np.clip(approach, LOW, HIGH).astype(np.float32)
