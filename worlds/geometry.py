"""The geometry of a layout in the world frame of the pymunk worlds: cells, wall boxes, penetration depths.

Frame and units
---------------
One layout cell is 1.0 world unit.  The frame is **y-up**: cell ``(row, col)`` of a
layout with ``H`` rows occupies

    x ∈ [col, col + 1],   y ∈ [H − 1 − row, H − row]

so row 0 (the top line of the ASCII map) is at the top, as printed.  Only the
renderer flips y.  :func:`cell_of`, :func:`cell_center`, :func:`room_of` and
:func:`hallway_of` convert between continuous positions and layout cells.

Walls and checks
----------------
* :func:`wall_rects`: every wall cell becomes part of an axis-aligned box (wall cells
  merged greedily into maximal rectangles), and a one-cell frame of boxes is added
  around the map, so a map without outer walls is closed too.  The thinnest wall is
  one cell: ``WALL_THICKNESS = 1.0``.
* :func:`box_corners`, :func:`disk_rect_penetration` and :func:`polygon_rect_penetration`
  measure how deep disks and boxes sink into the wall boxes (for the penetration checks).

Pure geometry (numpy): :mod:`worlds.physics` turns the boxes into static pymunk shapes.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from .layout import Cell, Layout

WALL_THICKNESS = 1.0
"""Thickness of the thinnest wall in world units (one layout cell)."""

Rect = tuple[float, float, float, float]
"""An axis-aligned box ``(x0, y0, x1, y1)`` in world units."""


# ---------------------------------------------------------------- cells <-> positions
def cell_center(layout: Layout, cell: Cell) -> tuple[float, float]:
    """Centre ``(col + 0.5, H − row − 0.5)`` of a layout cell in world units."""
    r, c = cell
    return (c + 0.5, layout.height - r - 0.5)


def cell_of(layout: Layout, pos: Sequence[float]) -> Cell:
    """Layout cell ``(H − 1 − ⌊y⌋, ⌊x⌋)`` holding a continuous position (may be a wall or outside the map)."""
    return (layout.height - 1 - math.floor(pos[1]), math.floor(pos[0]))


def cells_of(layout: Layout, pos: np.ndarray) -> np.ndarray:
    """Vectorised :func:`cell_of`: positions ``(..., 2)`` -> integer cells ``(..., 2)`` as (row, col)."""
    pos = np.asarray(pos, dtype=np.float64)
    out = np.empty(pos.shape, dtype=np.int64)
    out[..., 0] = layout.height - 1 - np.floor(pos[..., 1]).astype(np.int64)
    out[..., 1] = np.floor(pos[..., 0]).astype(np.int64)
    return out


def room_of(layout: Layout, pos: Sequence[float]) -> int | None:
    """Index into ``layout.rooms`` of the room holding ``pos``; ``None`` in a hallway, a wall or outside."""
    return layout.room_of(cell_of(layout, pos))


def hallway_of(layout: Layout, pos: Sequence[float]) -> Cell | None:
    """The hallway cell holding ``pos``, or ``None`` when ``pos`` is not in a hallway."""
    cell = cell_of(layout, pos)
    return cell if cell in layout.hallway_rooms else None


def free_mask(layout: Layout) -> np.ndarray:
    """Boolean ``(H, W)`` array, True on free cells (row 0 = top line of the map)."""
    mask = np.zeros((layout.height, layout.width), dtype=bool)
    for r, c in layout.cells:
        mask[r, c] = True
    return mask


# ---------------------------------------------------------------- walls
def wall_rects(layout: Layout, frame: bool = True) -> list[Rect]:
    """Wall cells merged into maximal axis-aligned boxes, plus a one-cell frame around the map.

    Greedy decomposition: scan rows top to bottom, take maximal horizontal runs
    of unclaimed wall cells and extend each run downwards while the cells below
    are walls too.  The result is deterministic and covers exactly the wall cells.
    """
    h, w = layout.height, layout.width
    wall = ~free_mask(layout)
    claimed = np.zeros_like(wall)
    rects: list[Rect] = []
    for r in range(h):
        c = 0
        while c < w:
            if not wall[r, c] or claimed[r, c]:
                c += 1
                continue
            c1 = c
            while c1 + 1 < w and wall[r, c1 + 1] and not claimed[r, c1 + 1]:
                c1 += 1
            r1 = r
            while r1 + 1 < h and wall[r1 + 1, c : c1 + 1].all() and not claimed[r1 + 1, c : c1 + 1].any():
                r1 += 1
            claimed[r : r1 + 1, c : c1 + 1] = True
            rects.append((float(c), float(h - 1 - r1), float(c1 + 1), float(h - r)))
            c = c1 + 1
    if frame:
        t = WALL_THICKNESS
        rects += [
            (-t, -t, w + t, 0.0),  # below
            (-t, float(h), w + t, h + t),  # above
            (-t, 0.0, 0.0, float(h)),  # left
            (float(w), 0.0, w + t, float(h)),  # right
        ]
    return rects


# ---------------------------------------------------------------- geometry for checks
def box_corners(x, y, cos, sin, hx, hy) -> np.ndarray:
    """Corners ``(..., 4, 2)`` of boxes with centre (x, y), orientation (cos θ, sin θ) and half sizes (hx, hy).

    All arguments broadcast together; the corners go counter-clockwise from (−hx, −hy) in the box frame.
    """
    x, y, cos, sin, hx, hy = (np.asarray(v, dtype=np.float64)[..., None] for v in (x, y, cos, sin, hx, hy))
    lx = hx * np.array([-1.0, 1.0, 1.0, -1.0])
    ly = hy * np.array([-1.0, -1.0, 1.0, 1.0])
    return np.stack([x + cos * lx - sin * ly, y + sin * lx + cos * ly], axis=-1)


def disk_rect_penetration(pos: np.ndarray, radius: float, rects: Sequence[Rect]) -> np.ndarray:
    """Depth by which disks at ``pos (N, 2)`` sink into the nearest box (≤ 0: no contact), shape ``(N,)``.

    For a centre outside a box the depth is ``radius − distance``; inside, it is
    ``radius +`` the distance to the box's nearest side.
    """
    pos = np.asarray(pos, dtype=np.float64).reshape(-1, 2)
    r = np.asarray(rects, dtype=np.float64)  # (R, 4)
    px, py = pos[:, 0:1], pos[:, 1:2]
    dx = np.maximum(np.maximum(r[:, 0] - px, px - r[:, 2]), 0.0)
    dy = np.maximum(np.maximum(r[:, 1] - py, py - r[:, 3]), 0.0)
    outside = np.hypot(dx, dy)
    inside = np.minimum(np.minimum(px - r[:, 0], r[:, 2] - px), np.minimum(py - r[:, 1], r[:, 3] - py))
    depth = np.where(outside > 0, radius - outside, radius + np.maximum(inside, 0.0))
    return depth.max(axis=1)


def polygon_rect_penetration(corners: np.ndarray, rects: Sequence[Rect]) -> np.ndarray:
    """Separating-axis overlap depth of convex polygons ``(N, K, 2)`` with boxes (≤ 0: apart), shape ``(N,)``.

    Axes tested: x, y (the boxes' normals) and the polygons' edge normals; the
    penetration depth is the smallest overlap over the axes, maximised over boxes.
    """
    corners = np.asarray(corners, dtype=np.float64)
    chunk = 4096
    if len(corners) > chunk:
        return np.concatenate([polygon_rect_penetration(corners[i : i + chunk], rects) for i in range(0, len(corners), chunk)])
    r = np.asarray(rects, dtype=np.float64)
    n, k, _ = corners.shape
    rc = np.stack([r[:, [0, 1]], r[:, [2, 1]], r[:, [2, 3]], r[:, [0, 3]]], axis=1)  # (R, 4, 2)
    edges = np.roll(corners, -1, axis=1) - corners
    normals = np.stack([-edges[..., 1], edges[..., 0]], axis=-1)
    normals /= np.linalg.norm(normals, axis=-1, keepdims=True)
    axes = np.concatenate([np.broadcast_to(np.eye(2), (n, 2, 2)), normals], axis=1)  # (N, A, 2)
    p_proj = np.einsum("nkd,nad->nak", corners, axes)  # (N, A, K)
    r_proj = np.einsum("rcd,nad->narc", rc, axes)  # (N, A, R, 4)
    p_min, p_max = p_proj.min(-1)[..., None], p_proj.max(-1)[..., None]
    r_min, r_max = r_proj.min(-1), r_proj.max(-1)
    overlap = np.minimum(p_max - r_min, r_max - p_min)  # (N, A, R)
    return overlap.min(axis=1).max(axis=1)
