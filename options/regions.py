"""Initiation sets and terminations for continuous worlds: small, named, composable regions.

A :class:`Region` is a named predicate ``obs -> bool``.  It serves directly as an
option's initiation set and as its termination (``β = 1`` inside, 0 outside)::

    room = in_room(layout, 0)
    door = at_hallway(layout, (3, 6))
    Option.from_skill(skill, initiation=room | at_hallway(layout, (6, 2)),
                      termination=door | ~(room | door), time_limit=60)

Regions compose with ``&``, ``|`` and ``~``; the composite's name is built from
its parts (``"in room 0 | at hallway (6, 2)"``), so an :class:`InitiationError`
or a log line says which set was meant.

Constructors

* layout regions — :func:`in_cells`, :func:`in_room`, :func:`at_hallway` (the
  agent's centre lies in the given layout cells; cell ``(row, col)`` covers
  ``x ∈ [col, col+1]``, ``y ∈ [H−1−row, H−row]``, as in :mod:`worlds.physics`);
* geometry — :func:`within` (``‖p − c‖ ≤ r``) and :func:`in_box` (axis-aligned box);
* any predicate over the observation — :func:`predicate` (e.g. "block 2 lies in
  its target": ``predicate("block 2 in sink", lambda o: ...)``);
* a learned classifier — :class:`LogisticRegion`, ``σ(w·x(obs) + b) ≥ threshold``
  fitted from labelled samples by Newton's method with an L2 penalty;
  :meth:`LogisticRegion.probability` is a graded termination ``β(obs)``;
* :data:`EVERYWHERE` and :data:`NOWHERE`.

Positions are read from the observation by ``position``: a pair of indices
(default ``(0, 1)``, the agent's x, y in every Skillworks world) or a callable
``obs -> (x, y)``.

:func:`hallway_regions` gives the initiation and termination of the continuous
hallway options (one per room and hallway of that room, in the order of
:func:`options.room_options.hallway_options`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from typing import Any

import numpy as np

from worlds.layout import Cell, Layout

from .core import checkpoint
from .core.saveable import Checkpointable

Position = tuple[int, int] | Callable[[Any], Sequence[float]]


class RegionError(ValueError):
    """A region was built from bad input (unknown room, a wall cell, a bad radius, unfit samples...)."""


def _reader(position: Position) -> Callable[[Any], tuple[float, float]]:
    if callable(position):
        return lambda obs: tuple(position(obs))
    try:
        ix, iy = (int(i) for i in position)
    except (TypeError, ValueError):
        raise RegionError(f"position must be a pair of observation indices or a callable, got {position!r}") from None
    return lambda obs: (obs[ix], obs[iy])


class Region:
    """A named predicate over observations; ``region(obs) -> bool``.

    Use as an initiation set or a termination (``True`` → ``β = 1``).  ``&``, ``|``
    and ``~`` compose regions (or plain callables, named after their ``__name__``).
    """

    def __init__(self, name: str, contains: Callable[[Any], bool]):
        if not callable(contains):
            raise RegionError(f"region {name!r}: contains must be callable, got {type(contains).__name__}")
        self.name = str(name)
        self._contains = contains

    def __call__(self, obs: Any) -> bool:
        return bool(self._contains(obs))

    def probability(self, obs: Any) -> float:
        """``β(obs)``: 1.0 inside, 0.0 outside (graded for learned regions)."""
        return 1.0 if self(obs) else 0.0

    def __and__(self, other: Region | Callable) -> Region:
        a, b = self, as_region(other)
        return Region(f"({a.name}) & ({b.name})" if _compound(a, b) else f"{a.name} & {b.name}",
                      lambda obs: a(obs) and b(obs))

    def __or__(self, other: Region | Callable) -> Region:
        a, b = self, as_region(other)
        return Region(f"{a.name} | {b.name}", lambda obs: a(obs) or b(obs))

    def __invert__(self) -> Region:
        a = self
        return Region(f"not ({a.name})" if " " in a.name and ("|" in a.name or "&" in a.name) else f"not {a.name}",
                      lambda obs: not a(obs))

    __rand__ = __and__
    __ror__ = __or__

    def __repr__(self) -> str:
        return f"Region({self.name!r})"


def _compound(a: Region, b: Region) -> bool:
    return "|" in a.name or "|" in b.name


def as_region(x: Region | Callable[[Any], bool], name: str | None = None) -> Region:
    """A region from a region (returned as is) or a callable (named ``name`` or its ``__name__``)."""
    if isinstance(x, Region):
        return x
    if not callable(x):
        raise RegionError(f"cannot make a region from {type(x).__name__} {x!r}: need a callable obs -> bool")
    return Region(name or getattr(x, "__name__", type(x).__name__), x)


def predicate(name: str, fn: Callable[[Any], bool]) -> Region:
    """Any predicate over the observation as a named region (e.g. "block in its target")."""
    return Region(name, fn)


EVERYWHERE = Region("everywhere", lambda obs: True)
NOWHERE = Region("nowhere", lambda obs: False)


# ---------------------------------------------------------------- layout regions
class CellRegion(Region):
    """The agent's centre lies in one of ``cells`` of ``layout`` (a boolean lookup table, no Python sets)."""

    def __init__(self, name: str, layout: Layout, cells: Iterable[Cell], position: Position = (0, 1)):
        cells = [tuple(int(v) for v in c) for c in cells]
        if not cells:
            raise RegionError(f"region {name!r} has no cells")
        mask = np.zeros((layout.height, layout.width), dtype=bool)
        for cell in cells:
            if not layout.is_free(cell):
                what = "a wall" if cell in layout.walls else "outside the map"
                raise RegionError(f"region {name!r}: cell {cell} is {what}")
            mask[cell] = True
        self.layout = layout
        self.cells = tuple(sorted(cells, key=layout.index.__getitem__))
        self.mask = mask
        read = _reader(position)
        h, w = layout.height, layout.width
        rows = mask.tolist()

        def contains(obs) -> bool:
            x, y = read(obs)
            r, c = h - 1 - math.floor(y), math.floor(x)
            return 0 <= r < h and 0 <= c < w and rows[r][c]

        super().__init__(name, contains)

    def contains_batch(self, positions: np.ndarray) -> np.ndarray:
        """Vectorised membership of positions ``(..., 2)`` (x, y) -> ``bool[...]``."""
        p = np.asarray(positions, dtype=float)
        r = self.layout.height - 1 - np.floor(p[..., 1]).astype(np.int64)
        c = np.floor(p[..., 0]).astype(np.int64)
        ok = (r >= 0) & (r < self.layout.height) & (c >= 0) & (c < self.layout.width)
        out = np.zeros(p.shape[:-1], dtype=bool)
        out[ok] = self.mask[r[ok], c[ok]]
        return out


def in_cells(layout: Layout, cells: Iterable[Cell], name: str | None = None, position: Position = (0, 1)) -> CellRegion:
    """The agent's centre lies in one of ``cells``."""
    cells = list(cells)
    return CellRegion(name or f"in cells {cells}", layout, cells, position)


def in_room(layout: Layout, room: int, position: Position = (0, 1)) -> CellRegion:
    """The agent's centre lies in room ``room`` (an index into ``layout.rooms``; hallways excluded)."""
    if isinstance(room, bool) or int(room) != room or not 0 <= room < len(layout.rooms):
        raise RegionError(f"room {room!r} does not exist: the layout has rooms 0..{len(layout.rooms) - 1}")
    return CellRegion(f"in room {int(room)}", layout, layout.rooms[int(room)], position)


def at_hallway(layout: Layout, hallway: Cell, position: Position = (0, 1)) -> CellRegion:
    """The agent's centre lies in the hallway cell ``hallway``."""
    cell = tuple(int(v) for v in hallway)
    if cell not in layout.hallway_rooms:
        raise RegionError(f"{cell} is not a hallway of the layout (hallways: {list(layout.hallways)})")
    return CellRegion(f"at hallway {cell}", layout, [cell], position)


# ---------------------------------------------------------------- geometric regions
def within(point: Sequence[float], radius: float, position: Position = (0, 1), name: str | None = None) -> Region:
    """``‖p − point‖ ≤ radius`` for the position ``p`` read from the observation."""
    cx, cy = (float(v) for v in point)
    if not (math.isfinite(radius) and radius > 0):
        raise RegionError(f"radius must be a positive finite number, got {radius!r}")
    if not (math.isfinite(cx) and math.isfinite(cy)):
        raise RegionError(f"point must be finite, got {point!r}")
    read = _reader(position)
    r2 = float(radius) ** 2

    def contains(obs) -> bool:
        x, y = read(obs)
        return (x - cx) ** 2 + (y - cy) ** 2 <= r2

    return Region(name or f"within {radius:g} of ({cx:g}, {cy:g})", contains)


def in_box(x0: float, y0: float, x1: float, y1: float, position: Position = (0, 1),
           name: str | None = None) -> Region:
    """``x0 ≤ x ≤ x1`` and ``y0 ≤ y ≤ y1`` for the position read from the observation."""
    if not (x0 < x1 and y0 < y1):
        raise RegionError(f"box needs x0 < x1 and y0 < y1, got ({x0}, {y0}, {x1}, {y1})")
    read = _reader(position)

    def contains(obs) -> bool:
        x, y = read(obs)
        return x0 <= x <= x1 and y0 <= y <= y1

    return Region(name or f"in box [{x0:g}, {x1:g}]×[{y0:g}, {y1:g}]", contains)


# ---------------------------------------------------------------- learned regions
class LogisticRegion(Region, Checkpointable):
    """A learned region: ``P(inside | obs) = σ(w·x(obs) + b)``; inside when ``P ≥ threshold``.

    :meth:`fit` maximises the L2-penalised log-likelihood
    ``Σ_i [y_i log p_i + (1 − y_i) log(1 − p_i)] − (l2/2)‖w‖²`` by Newton's method
    (iteratively reweighted least squares).  ``features`` maps an observation to a
    vector (default: the observation itself, flattened); it is code, so
    :meth:`load` needs it again.
    """

    kind = "region.logistic"
    version = 1

    def __init__(self, name: str, weights: np.ndarray, bias: float = 0.0,
                 features: Callable[[Any], np.ndarray] | None = None, threshold: float = 0.5):
        if not 0.0 < threshold < 1.0:
            raise RegionError(f"region {name!r}: threshold must lie in (0, 1), got {threshold!r}")
        self.weights = np.asarray(weights, dtype=float).ravel()
        self.bias = float(bias)
        self.features = features
        self.threshold = float(threshold)
        self._logit = math.log(threshold / (1.0 - threshold))
        super().__init__(name, lambda obs: self.score(obs) >= self._logit)

    def _x(self, obs: Any) -> np.ndarray:
        x = np.asarray(obs if self.features is None else self.features(obs), dtype=float).ravel()
        if x.shape != self.weights.shape:
            raise RegionError(f"region {self.name!r}: features of size {x.size}, expected {self.weights.size}")
        return x

    def score(self, obs: Any) -> float:
        """The logit ``w·x(obs) + b``."""
        return float(self._x(obs) @ self.weights + self.bias)

    def probability(self, obs: Any) -> float:
        """``σ(w·x(obs) + b)`` — usable as a graded termination ``β(obs)``."""
        return 1.0 / (1.0 + math.exp(-min(max(self.score(obs), -500.0), 500.0)))

    @classmethod
    def fit(cls, observations: Sequence[Any], labels: Sequence[bool], name: str = "learned region",
            features: Callable[[Any], np.ndarray] | None = None, l2: float = 1e-3, threshold: float = 0.5,
            max_iter: int = 100, tol: float = 1e-8) -> LogisticRegion:
        """Fit to labelled samples (``labels[i]`` True when ``observations[i]`` lies in the region)."""
        y = np.asarray(labels, dtype=float).ravel()
        if len(observations) != y.size:
            raise RegionError(f"{len(observations)} observations but {y.size} labels")
        if y.size < 2 or y.min() == y.max():
            raise RegionError("fitting a region needs samples of both labels (inside and outside)")
        if not l2 >= 0:
            raise RegionError(f"l2 must be non-negative, got {l2!r}")
        X = np.stack([np.asarray(o if features is None else features(o), dtype=float).ravel() for o in observations])
        A = np.hstack([X, np.ones((len(X), 1))])
        penalty = np.full(A.shape[1], float(l2))
        penalty[-1] = 0.0
        theta = np.zeros(A.shape[1])
        for _ in range(max_iter):
            p = 1.0 / (1.0 + np.exp(-np.clip(A @ theta, -500, 500)))
            grad = A.T @ (y - p) - penalty * theta
            hess = (A * (p * (1 - p))[:, None]).T @ A + np.diag(penalty) + 1e-10 * np.eye(A.shape[1])
            step = np.linalg.solve(hess, grad)
            theta += step
            if np.max(np.abs(step)) < tol:
                break
        return cls(name, theta[:-1], float(theta[-1]), features, threshold)

    def accuracy(self, observations: Sequence[Any], labels: Sequence[bool]) -> float:
        """Fraction of samples classified as labelled."""
        pred = np.array([self(o) for o in observations])
        return float(np.mean(pred == np.asarray(labels, dtype=bool)))

    def _get_state(self) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        """Weights, bias, threshold and name (:mod:`options.core.checkpoint`); the feature function is code."""
        return {"name": self.name, "bias": self.bias, "threshold": self.threshold}, {"weights": self.weights}

    @classmethod
    def _from_state(cls, config: dict[str, Any], arrays: dict[str, np.ndarray],
                    features: Callable[[Any], np.ndarray] | None = None) -> LogisticRegion:
        weights = checkpoint.table(arrays, "weights")
        if weights.ndim != 1:
            raise checkpoint.CheckpointError(f"weights must be 1-d, got shape {weights.shape}")
        for key in ("bias", "threshold"):
            if isinstance(config.get(key), bool) or not isinstance(config.get(key), (int, float)):
                raise checkpoint.CheckpointError(f"config {key!r} must be a number")
        if not isinstance(config.get("name"), str):
            raise checkpoint.CheckpointError("config 'name' must be a string")
        return cls(config["name"], weights, config["bias"], features, config["threshold"])


# ---------------------------------------------------------------- hallway options
def hallway_regions(layout: Layout, position: Position = (0, 1)) -> list[tuple[int, Cell, Region, Region]]:
    """``(room, target hallway, initiation, termination)`` for every continuous hallway option.

    Ordered by room, then hallway in ``layout.hallways`` order — the order of
    :func:`options.room_options.hallway_options`.  Initiation: in the room or at one of
    the room's *other* hallways.  Termination: at the target hallway, or away from
    the room (in another room, or a hallway that does not open onto the room).  While the agent crosses another hallway
    of the room the option continues (its time limit bounds a skill that stalls).
    """
    if not layout.hallways:
        raise RegionError("the layout has no hallways: hallway options need rooms joined by hallways")
    out = []
    for room_id in range(len(layout.rooms)):
        doors = [h for h in layout.hallways if room_id in layout.hallway_rooms[h]]
        room = in_room(layout, room_id, position)
        away = [c for c in layout.cells if layout.room_of(c) not in (room_id, None)
                or (c in layout.hallway_rooms and c not in doors)]
        elsewhere = in_cells(layout, away, name=f"away from room {room_id}", position=position) if away else NOWHERE
        for target in doors:
            init = room
            for h in doors:
                if h != target:
                    init = init | at_hallway(layout, h, position)
            term = at_hallway(layout, target, position) | elsewhere
            out.append((room_id, target, init, term))
    return out


def goal_regions(layout: Layout, goal: Cell, position: Position = (0, 1)) -> tuple[int, Region, Region]:
    """``(room, initiation, termination)`` of an option that goes to ``goal``, a cell inside a room.

    Initiation: in the goal's room or at one of its hallways.  Termination: at the goal,
    or away from the room (in another room, or a hallway that does not open onto it).
    """
    room = layout.room_of(goal)
    if room is None:
        raise RegionError(f"goal {goal} is not inside a room (a hallway goal is reached by the hallway options)")
    doors = [h for h in layout.hallways if room in layout.hallway_rooms[h]]
    init = in_room(layout, room, position)
    for h in doors:
        init = init | at_hallway(layout, h, position)
    away = [c for c in layout.cells if layout.room_of(c) not in (room, None)
            or (c in layout.hallway_rooms and c not in doors)]
    term = in_cells(layout, [goal], name=f"at goal {goal}", position=position) | in_cells(
        layout, away, name="away", position=position)
    return room, init, term
