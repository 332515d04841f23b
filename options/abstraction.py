"""State abstractions and feature maps for high-level learners on continuous worlds.

An *abstraction* maps a continuous observation to an integer state, so the
tabular learners of :mod:`options.learners` and :mod:`options.gradient` run on
a pymunk world:

* :class:`RoomAbstraction` — the layout region holding the agent's centre:
  rooms ``0 … R−1`` (``layout.rooms`` order), then hallways ``R … R+H−1``
  (``layout.hallways`` order);
* :class:`CellAbstraction` — the layout cell (``layout.index``).

A *feature map* maps an observation to a float vector ``x(s)`` for the linear
learners (``Q(s, o) = w_o · x(s)``, ``h(s, o) = θ_o · x(s)``):

* :class:`OneHot` — ``e_{φ(s)}`` of an abstraction (a linear learner on it is tabular);
* :class:`RBFFeatures` — normalised Gaussian bumps on the positions
  ``x_i(p) = exp(−‖p − c_i‖² / 2σ²) / Σ_j exp(−‖p − c_j‖² / 2σ²)`` with centres at
  the layout's free cell centres (or given), plus an optional constant 1;
* :class:`Concat` — features side by side.

Every abstraction and feature map has an ``observation_space``, so
:class:`options.env.OptionsEnv` can expose it as the high level's observation.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from gymnasium import spaces

from worlds.layout import Cell, Layout

from worlds.validation import declare, flag, real

from .regions import Position, _reader


class AbstractionError(ValueError):
    """An observation has no abstract state (e.g. the position lies in a wall or outside the map)."""


class _LayoutAbstraction:
    """Shared lookup: cell of the position → integer state through an ``(H, W)`` table (−1 = none)."""

    def __init__(self, layout: Layout, table: np.ndarray, n_states: int, position: Position):
        self.layout = layout
        self.table = table
        self.n_states = int(n_states)
        self._rows = table.tolist()
        self._read = _reader(position)
        self.observation_space = spaces.Discrete(self.n_states)

    def __call__(self, obs: Any) -> int:
        x, y = self._read(obs)
        h, w = self.layout.height, self.layout.width
        r, c = h - 1 - math.floor(y), math.floor(x)
        s = self._rows[r][c] if 0 <= r < h and 0 <= c < w else -1
        if s < 0:
            raise AbstractionError(f"position ({x:.3f}, {y:.3f}) is in cell {(r, c)}, which has no abstract state "
                                   "(a wall or outside the map)")
        return s

    def batch(self, positions: np.ndarray) -> np.ndarray:
        """Vectorised states of positions ``(..., 2)``; −1 where there is none."""
        p = np.asarray(positions, dtype=float)
        h, w = self.layout.height, self.layout.width
        r = h - 1 - np.floor(p[..., 1]).astype(np.int64)
        c = np.floor(p[..., 0]).astype(np.int64)
        ok = (r >= 0) & (r < h) & (c >= 0) & (c < w)
        out = np.full(p.shape[:-1], -1, dtype=np.int64)
        out[ok] = self.table[r[ok], c[ok]]
        return out


class RoomAbstraction(_LayoutAbstraction):
    """Rooms ``0…R−1`` then hallways ``R…R+H−1``; ``names[s]`` says which."""

    def __init__(self, layout: Layout, position: Position = (0, 1)):
        table = np.full((layout.height, layout.width), -1, dtype=np.int64)
        for cell, room in layout.room_index.items():
            table[cell] = room
        n_rooms = len(layout.rooms)
        for i, h in enumerate(layout.hallways):
            table[h] = n_rooms + i
        self.names = [f"room {i}" for i in range(n_rooms)] + [f"hallway {h}" for h in layout.hallways]
        super().__init__(layout, table, n_rooms + len(layout.hallways), position)

    def hallway_state(self, hallway: Cell) -> int:
        """The abstract state of a hallway cell."""
        return len(self.layout.rooms) + list(self.layout.hallways).index(tuple(hallway))


class CellAbstraction(_LayoutAbstraction):
    """The free cell holding the agent's centre, as ``layout.index``."""

    def __init__(self, layout: Layout, position: Position = (0, 1)):
        table = np.full((layout.height, layout.width), -1, dtype=np.int64)
        for cell, i in layout.index.items():
            table[cell] = i
        super().__init__(layout, table, layout.n_cells, position)


# ---------------------------------------------------------------- feature maps
class OneHot:
    """``x(s) = e_{φ(s)}`` for an abstraction ``φ`` with ``n_states``."""

    def __init__(self, abstraction: Callable[[Any], int]):
        self.abstraction = abstraction
        self.n_features = int(abstraction.n_states)
        self.observation_space = spaces.Box(0.0, 1.0, (self.n_features,), np.float32)

    def __call__(self, obs: Any) -> np.ndarray:
        x = np.zeros(self.n_features, dtype=np.float32)
        x[self.abstraction(obs)] = 1.0
        return x


class RBFFeatures:
    """Normalised Gaussian RBFs on the position (module docstring), plus a constant 1 if ``bias``.

    ``centres`` default to the centres of the layout's free cells; ``sigma`` is in
    world units (one cell = 1).
    """

    @declare(sigma=real(gt=0), bias=flag())
    def __init__(self, layout: Layout | None = None, sigma: float = 0.75, centres: np.ndarray | None = None,
                 bias: bool = True, position: Position = (0, 1)):
        if centres is None:
            if layout is None:
                raise ValueError("RBFFeatures needs a layout or explicit centres")
            centres = np.array([(c + 0.5, layout.height - r - 0.5) for r, c in layout.cells])
        centres = np.asarray(centres, dtype=float)
        if centres.ndim != 2 or centres.shape[1] != 2 or len(centres) == 0:
            raise ValueError(f"centres must have shape (n, 2), got {centres.shape}")
        self.centres = centres
        self.sigma = float(sigma)
        self.bias = bool(bias)
        self._read = _reader(position)
        self.n_features = len(centres) + int(self.bias)
        self.observation_space = spaces.Box(0.0, 1.0, (self.n_features,), np.float32)

    def __call__(self, obs: Any) -> np.ndarray:
        p = np.asarray(self._read(obs), dtype=float)
        d2 = np.sum((self.centres - p) ** 2, axis=1)
        e = np.exp(-(d2 - d2.min()) / (2 * self.sigma ** 2))
        x = e / e.sum()
        return (np.append(x, 1.0) if self.bias else x).astype(np.float32)


class Concat:
    """Feature maps side by side: ``x(s) = [x_1(s), x_2(s), …]``."""

    def __init__(self, maps: Sequence[Callable[[Any], np.ndarray]]):
        if not maps:
            raise ValueError("Concat needs at least one feature map")
        self.maps = list(maps)
        self.n_features = sum(int(m.n_features) for m in self.maps)
        low = np.concatenate([m.observation_space.low for m in self.maps])
        high = np.concatenate([m.observation_space.high for m in self.maps])
        self.observation_space = spaces.Box(low, high, dtype=np.float32)

    def __call__(self, obs: Any) -> np.ndarray:
        return np.concatenate([np.asarray(m(obs), dtype=np.float32) for m in self.maps])
