"""The discrete gridworld of Sutton, Precup & Singh (1999), single and batched.

:class:`GridWorld` is a gymnasium environment; :class:`BatchedGridWorld` steps
thousands of copies per call with numpy; :func:`draw_grid` draws a layout with
an optional value function and policy (numpy only).  This module holds
:class:`GridWorld` and the drawing; :class:`BatchedGridWorld`
(:mod:`worlds.batched_grid`) and the exact model shared by both
(:mod:`worlds.grid_model`: ``resolve_cell``, ``successor_table``, ``slip_model``)
are re-exported here.

## Description

The agent moves between the free cells of an ASCII :class:`~worlds.layout.Layout`
(default :data:`~worlds.layouts.FOUR_ROOMS`: 13×13, 104 free cells, four rooms
joined by four hallways) until it reaches the goal cell.

## Action space

``Discrete(4)``, the order of :data:`worlds.layout.MOVES`:

======  ======  ==============
action  move    (drow, dcol)
======  ======  ==============
0       up      (-1, 0)
1       down    (+1, 0)
2       left    (0, -1)
3       right   (0, +1)
======  ======  ==============

## Observation space

``Discrete(n_cells)``: the index of the agent's cell, ``layout.index[(row, col)]``
(free cells in row-major order).  ``reset`` returns ``info["cell"]``, the
``(row, col)`` cell; :attr:`GridWorld.cell` is the current one.

## Transition dynamics

The executed move is the intended action with probability ``1 − slip`` and each
of the other three moves with probability ``slip / 3`` (default ``slip = 1/3``:
2/3 and 1/9 each).  The slip *replaces* the intended move; it is never an extra
step.  A move into a wall (or off the map) leaves the agent in place.  The goal
is absorbing.  The exact model is exposed as arrays (``n = n_cells``):

==============  ======================  ==========================================
attribute       dtype, shape            meaning
==============  ======================  ==========================================
``next_state``  int64 ``[n, 4]``        cell reached by move ``a`` from ``s``
                                        (layout geometry; the goal not absorbing)
``P``           float64 ``[n, 4, n]``   ``P[s, a, s']``; ``P[goal, a, goal] = 1``;
                                        built on first access (``8·4·n²`` bytes)
``P_sparse``    csr ``[4 n, n]``        the same, row ``4 s + a``, O(n) memory
``R``           float64 ``[n, 4]``      expected reward ``Σ_s' P[s,a,s'] r(s')``;
                                        ``R[goal, a] = 0``
``terminal``    bool ``[n]``            True at the goal
==============  ======================  ==========================================

    P[s, a, ·] = (1 − slip) · δ(next_state[s, a]) + Σ_{b ≠ a} (slip / 3) · δ(next_state[s, b])

That is ``dynamics="sutton1999"`` (the default).  The two other move rules of the
option-critic literature (:data:`worlds.grid_model.DYNAMICS`, equations in
:func:`worlds.grid_model.outcome_table`): ``"bacon2017"`` — a failed move (probability
``slip``) takes the agent to a uniformly drawn free neighbour of its cell (Bacon, Harb &
Precup 2017, "The option-critic architecture"); ``"published_code"`` — the rule of those
authors' published four-rooms code: a move into a wall does nothing, a successful move is
followed with probability ``slip`` by an extra move to a uniform free neighbour of the new cell.
``P``, ``P_sparse`` and ``R`` follow the rule in force.

## Rewards

``goal_reward`` (default 1) on the step that reaches the goal, ``step_reward``
(default 0) on every other step.

## Starting state

``start`` (default :data:`~worlds.layouts.START`, the upper-left corner); with
``start=None`` a cell drawn uniformly from the non-goal cells at each reset.
``reset(options={"start": cell})`` starts one episode from a given cell.

## Episode end

* Termination: the agent reaches the goal.
* Truncation: ``max_episode_steps`` steps (if given); as with gymnasium's
  ``TimeLimit`` both flags are set when the goal is reached on the last step.
  Stepping a terminated episode keeps the agent at the goal with reward 0.

## Arguments

===================== ==============================================================
``layout``            a :class:`~worlds.layout.Layout` (default ``FOUR_ROOMS``)
``start``, ``goal``   a ``(row, col)`` cell, a layout letter (``"S"``) or a cell index;
                      ``start=None``: uniform over the non-goal cells.  A wall, an
                      unknown letter or an unreachable goal raises
                      :class:`~worlds.layout.LayoutError` naming line and column.
``slip``              probability in ``[0, 1)`` that another move replaces the intended one
                      (``dynamics="published_code"``: that an extra move follows it)
``dynamics``          move rule: ``"sutton1999"`` (default), ``"bacon2017"`` or ``"published_code"``
``goal_reward``       reward on reaching the goal
``step_reward``       reward on every other step
``max_episode_steps`` truncation horizon, ``None`` for none
``render_mode``       ``None`` or ``"rgb_array"``
``cell_px``           pixels per cell of the rendered image
===================== ==============================================================

## Rendering

``render()`` returns an ``(height·cell_px, width·cell_px, 3)`` uint8 image:
walls, floor, hallways and goal are drawn once; the agent is a disk on top.
``set_overlay(values=..., policy=...)`` colours the cells by a value function
and marks a policy's action per cell with an arrow.  A window (pygame):
``gymnasium.wrappers.HumanRendering(gym.make(..., render_mode="rgb_array"))``.

## Speed

``step`` keeps numpy out of its hot path: the successor table is Python lists
and dicts, slip outcomes are drawn from ``self.np_random`` 4096 at a time, and
observations and rewards are Python ints and floats.  With another ``dynamics`` the
instance's ``step`` is the outcome-list sampler (one uniform per step, drawn 4096 at a time).  ``step`` returns an empty
``info``; the cell is ``env.cell`` or ``layout.cells[obs]``.

## Version history

* v0: initial version.
"""

from __future__ import annotations

from collections.abc import Sequence

import gymnasium as gym
import numpy as np

from .batched_grid import BatchedGridWorld
from .grid_model import (DYNAMICS, GRID_PARAMETERS, CellSpec, LazyExactModel, dynamics_reward, init_model,
                         outcome_lists, resolve_cell, slip_model, slip_thresholds, successor_table)
from .layout import MOVES, Cell, Layout
from .layouts import FOUR_ROOMS, G1, START
from .validation import check_options, choice, declare, integer, optional

__all__ = [
    "GridWorld",
    "BatchedGridWorld",
    "draw_grid",
    "CellSpec",
    "resolve_cell",
    "successor_table",
    "slip_model",
    "WALL_RGB",
    "FLOOR_RGB",
    "HALLWAY_RGB",
    "GOAL_RGB",
    "AGENT_RGB",
    "ARROW_RGB",
    "LINE_RGB",
]

_BLOCK = 4096

# Colours match worlds.render (the pymunk worlds); the agent is red to stand out on value maps.
WALL_RGB = (55, 60, 70)
FLOOR_RGB = (243, 239, 229)
HALLWAY_RGB = (210, 215, 235)
GOAL_RGB = (92, 184, 92)
AGENT_RGB = (215, 50, 45)
ARROW_RGB = (20, 20, 20)
LINE_RGB = (200, 200, 195)
# Anchors of matplotlib's viridis colour map, interpolated linearly.
_VIRIDIS = np.array(
    [(68, 1, 84), (59, 82, 139), (33, 145, 140), (94, 201, 98), (253, 231, 37)], dtype=np.float64
)


# --------------------------------------------------------------------------- drawing
def _colormap(values: np.ndarray, vmin: float | None, vmax: float | None) -> np.ndarray:
    """RGB float colours of ``values`` on a viridis ramp; NaN stays NaN."""
    finite = np.isfinite(values)
    lo = float(vmin) if vmin is not None else float(values[finite].min()) if finite.any() else 0.0
    hi = float(vmax) if vmax is not None else float(values[finite].max()) if finite.any() else 1.0
    x = np.clip((values - lo) / (hi - lo), 0.0, 1.0) if hi > lo else np.full_like(values, 0.5)
    pos = np.where(finite, x, 0.0) * (len(_VIRIDIS) - 1)
    i = np.minimum(pos.astype(np.int64), len(_VIRIDIS) - 2)
    f = (pos - i)[:, None]
    rgb = _VIRIDIS[i] * (1 - f) + _VIRIDIS[i + 1] * f
    rgb[~finite] = np.nan
    return rgb


def _arrow_masks(px: int) -> np.ndarray:
    """Boolean ``[4, px, px]`` arrow heads pointing up, down, left, right."""
    y, x = (np.mgrid[0:px, 0:px] + 0.5) / px - 0.5  # cell-centred coordinates in [-0.5, 0.5]
    # An arrow pointing up: a triangle (apex at top) plus a short shaft.
    head = (y >= -0.36) & (y <= 0.0) & (np.abs(x) <= (y + 0.36) * 0.75)
    shaft = (y > 0.0) & (y <= 0.32) & (np.abs(x) <= 0.07)
    up = head | shaft
    return np.stack([up, up[::-1], up.T, up.T[:, ::-1]])


def _disk_mask(px: int) -> np.ndarray:
    y, x = (np.mgrid[0:px, 0:px] + 0.5) / px - 0.5
    return x * x + y * y <= 0.34**2


def _cells_of(layout: Layout, spec) -> list[Cell]:
    if spec is None:
        return []
    if isinstance(spec, (str, int, np.integer)) or (
        isinstance(spec, Sequence) and len(spec) == 2 and all(isinstance(v, (int, np.integer)) for v in spec)
    ):
        return [resolve_cell(layout, spec, "cell")]
    return [resolve_cell(layout, s, "cell") for s in spec]


def draw_grid(
    layout: Layout,
    values: np.ndarray | None = None,
    policy: np.ndarray | None = None,
    agent: CellSpec | None = None,
    goal: CellSpec | Sequence[CellSpec] | None = None,
    cell_px: int = 16,
    vmin: float | None = None,
    vmax: float | None = None,
) -> np.ndarray:
    """Draw ``layout`` as an ``(height·cell_px, width·cell_px, 3)`` uint8 image.

    ``values`` (length ``n_cells``, NaN = not drawn) colour the free cells on a
    viridis ramp from ``vmin`` (dark) to ``vmax`` (yellow), by default their
    range; ``policy`` (length ``n_cells``, action 0–3 per cell, −1 = none) draws
    an arrow per cell; ``goal`` (one cell or several) is filled green and
    ``agent`` is a red disk.
    """
    px = int(cell_px)
    if px < 4:
        raise ValueError(f"cell_px must be at least 4, got {cell_px!r}")
    n, H, W = layout.n_cells, layout.height, layout.width
    rows = np.array([r for r, _ in layout.cells], dtype=np.int64)
    cols = np.array([c for _, c in layout.cells], dtype=np.int64)
    grid = np.empty((H, W, 3), dtype=np.float64)
    grid[:] = WALL_RGB
    grid[rows, cols] = FLOOR_RGB
    for r, c in layout.hallways:
        grid[r, c] = HALLWAY_RGB
    if values is not None:
        values = np.asarray(values, dtype=np.float64)
        if values.shape != (n,):
            raise ValueError(f"values must have shape ({n},) (one per free cell), got {values.shape}")
        rgb = _colormap(values, vmin, vmax)
        ok = ~np.isnan(rgb[:, 0])
        grid[rows[ok], cols[ok]] = rgb[ok]
    for r, c in _cells_of(layout, goal):
        grid[r, c] = GOAL_RGB
    img = np.repeat(np.repeat(np.rint(grid).astype(np.uint8), px, axis=0), px, axis=1)
    # Thin lines between free cells.
    free = np.zeros((H, W), dtype=bool)
    free[rows, cols] = True
    line = np.zeros((px, px), dtype=bool)
    line[-1, :] = line[:, -1] = True
    cells5 = img.reshape(H, px, W, px, 3)
    cells5[free[:, None, :, None] & line[None, :, None, :]] = LINE_RGB
    if policy is not None:
        policy = np.asarray(policy)
        if policy.shape != (n,) or policy.dtype.kind not in "iu":
            raise ValueError(f"policy must be an integer array of shape ({n},), got {policy.dtype} {policy.shape}")
        if ((policy < -1) | (policy >= len(MOVES))).any():
            raise ValueError(f"policy actions must be in 0..{len(MOVES) - 1} (or -1 for none)")
        arrows = _arrow_masks(px)
        for a in range(len(MOVES)):
            on = np.zeros((H, W), dtype=bool)
            on[rows[policy == a], cols[policy == a]] = True
            cells5[on[:, None, :, None] & arrows[a][None, :, None, :]] = ARROW_RGB
    for r, c in _cells_of(layout, agent):
        cells5[r, :, c][_disk_mask(px)] = AGENT_RGB
    return img


# --------------------------------------------------------------------------- single env
class GridWorld(LazyExactModel, gym.Env):
    """Four-room style gridworld with slippery moves; see the module docstring for the reference."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 8}

    @declare(**GRID_PARAMETERS, render_mode=optional(choice(*metadata["render_modes"])), cell_px=integer(ge=4, le=256),
             dynamics=choice(*DYNAMICS))
    def __init__(
        self,
        layout: Layout = FOUR_ROOMS,
        start: CellSpec | None = START,
        goal: CellSpec = G1,
        slip: float = 1 / 3,
        goal_reward: float = 1.0,
        step_reward: float = 0.0,
        max_episode_steps: int | None = None,
        render_mode: str | None = None,
        cell_px: int = 16,
        dynamics: str = "sutton1999",
    ):
        reward_to = init_model(self, layout, start, goal, slip, goal_reward, step_reward, max_episode_steps)
        self.dynamics = dynamics
        self._outcomes = None
        if self.dynamics != "sutton1999":
            self.R = dynamics_reward(self.next_state, self.terminal, self.slip, self.dynamics, reward_to)
            self._outcomes = [dict(enumerate(row)) for row in
                              outcome_lists(self.next_state, self.terminal, self.slip, self.dynamics)]
            self.step = self._step_outcomes
        self.render_mode = render_mode
        self.cell_px = cell_px
        n = self.n_cells

        # Hot-path table: _table[s][a][k] is the successor when slip offset k turns a into (a + k) % 4;
        # rows are dicts so that an invalid action (even -1) is a KeyError, not a wrapped index.
        nxt = self.next_state.tolist()
        nxt[self.goal] = [self.goal] * len(MOVES)
        self._table = [{a: [row[(a + k) % 4] for k in range(4)] for a in range(4)} for row in nxt]
        self._cells = list(layout.cells)
        self._starts = [s for s in range(n) if s != self.goal]
        self._thresholds = slip_thresholds(self.slip)
        self._slips = iter(())
        self._limit = self.max_episode_steps if self.max_episode_steps is not None else -1
        self._s = None  # indexing the table with None fails: step() before reset() raises
        self._left = -1  # steps left before truncation; never reaches 0 without a limit
        self._values = None
        self._policy = None
        self._canvas = None

    # ----------------------------------------------------------------- API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start an episode at ``start`` (or ``options["start"]``); returns ``(obs, {"cell": cell})``."""
        super().reset(seed=seed)
        if seed is not None:
            self._slips = iter(())  # discard slip outcomes drawn from the previous generator
        options = check_options(options, ("start",), "GridWorld.reset")
        if options.get("start") is not None:
            cell = resolve_cell(self.layout, options["start"], "start")
            s = self.layout.index[cell]
        elif self.start is None:
            s = self._starts[int(self.np_random.integers(len(self._starts)))]
        else:
            s = self.start
        self._s = s
        self._left = self._limit
        return s, {"cell": self._cells[s]}

    def step(self, action):
        """One move; returns ``(obs, reward, terminated, truncated, {})``."""
        try:
            k = next(self._slips)
        except StopIteration:
            self._slips = self._draw_slips()
            k = next(self._slips)
        s = self._s
        if type(action) is not int:  # bool, float and complex equal 0..3 as dict keys: refuse them here
            action = self._action(action)
        try:
            nxt = self._table[s][action][k]
        except (KeyError, TypeError):
            raise self._bad_step(action) from None
        self._s = nxt
        if self._limit < 0:  # no truncation: skip the step counter (pays for the action check above)
            if nxt == self.goal:
                return nxt, (0.0 if s == nxt else self.goal_reward), True, False, {}
            return nxt, self.step_reward, False, False, {}
        left = self._left - 1
        self._left = left
        if nxt == self.goal:
            return nxt, (0.0 if s == nxt else self.goal_reward), True, left == 0, {}
        return nxt, self.step_reward, False, left == 0, {}

    def _step_outcomes(self, action):
        """:meth:`step` under ``dynamics`` other than ``"sutton1999"``: ``s′`` drawn from the outcome lists."""
        try:
            u = next(self._slips)
        except StopIteration:
            self._slips = self._draw_slips()
            u = next(self._slips)
        s = self._s
        if type(action) is not int:
            action = self._action(action)
        try:
            cdf, succ = self._outcomes[s][action]
        except (KeyError, TypeError):
            raise self._bad_step(action) from None
        k = 0
        while u >= cdf[k]:
            k += 1
        nxt = succ[k]
        self._s = nxt
        left = self._left - 1 if self._limit >= 0 else -1
        self._left = left
        if nxt == self.goal:
            return nxt, (0.0 if s == nxt else self.goal_reward), True, left == 0, {}
        return nxt, self.step_reward, False, left == 0, {}

    def _draw_slips(self):
        """An iterator over the next ``_BLOCK`` slip offsets (other ``dynamics``: uniforms), drawn from
        ``self.np_random``."""
        if self._outcomes is not None:
            return iter(self.np_random.random(_BLOCK).tolist())
        t1, t2, t3 = self._thresholds
        u = self.np_random.random(_BLOCK)
        return iter(((u >= t1).astype(np.int64) + (u >= t2) + (u >= t3)).tolist())

    def _action(self, action) -> int:
        """A numpy integer as a Python int; anything else that is not an int (bool, float, complex) raises."""
        if isinstance(action, np.integer):
            return int(action)
        raise self._bad_step(action)

    def _bad_step(self, action) -> Exception:
        if self._s is None:
            return RuntimeError("call reset() before step()")
        return ValueError(f"action must be an integer in 0..{len(MOVES) - 1} (int or numpy integer, not bool "
                          f"or float), got {action!r} of type {type(action).__name__}")

    @property
    def cell(self) -> Cell:
        """The agent's ``(row, col)`` cell."""
        return self._cells[self._s]

    def set_overlay(self, values: np.ndarray | None = None, policy: np.ndarray | None = None) -> None:
        """Colour rendered cells by ``values`` and/or draw ``policy`` arrows (``None`` clears)."""
        # Validate now (draw_grid raises the specific error) rather than at the next render.
        draw_grid(self.layout, values=values, policy=policy, cell_px=4)
        self._values = None if values is None else np.array(values, dtype=np.float64)
        self._policy = None if policy is None else np.array(policy)
        self._canvas = None

    def render(self):
        """The ``rgb_array`` image of the grid, the overlay and the agent."""
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array'")
            return None
        if self._canvas is None:
            self._canvas = draw_grid(
                self.layout, values=self._values, policy=self._policy, goal=self.goal_cell, cell_px=self.cell_px
            )
            self._disk = _disk_mask(self.cell_px)
        img = self._canvas.copy()
        if self._s is not None:
            r, c = self._cells[self._s]
            px = self.cell_px
            img[r * px : (r + 1) * px, c * px : (c + 1) * px][self._disk] = AGENT_RGB
        return img

    def close(self) -> None:
        self._canvas = None
