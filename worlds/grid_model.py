"""The exact model of the discrete gridworld, shared by :class:`~worlds.grid.GridWorld` and
:class:`~worlds.batched_grid.BatchedGridWorld`: argument checks, successor table, slip model.

With ``n = n_cells`` free cells of a :class:`~worlds.layout.Layout` (indexed in
row-major order) and the moves of :data:`~worlds.layout.MOVES`:

* :func:`successor_table` — ``next_state[s, a]``, the cell reached by move ``a``
  from ``s``; a move into a wall (or off the map) stays at ``s``.
* :func:`slip_model` —
  ``P[s, a, s'] = (1 − slip) · δ(next_state[s, a]) + Σ_{b ≠ a} (slip / 3) · δ(next_state[s, b])``,
  with every terminal ``s`` absorbing (``P[s, a, s] = 1``).
* :func:`init_model` — sets an env's arguments, spaces and the arrays ``next_state``,
  ``terminal`` (True at the goal) and ``R[s, a] = Σ_s' P[s, a, s'] r(s')``
  (``R[goal, a] = 0``), where ``r(s') = goal_reward`` at the goal, else ``step_reward``,
  all in O(cells) time and memory.  ``P`` itself is built only when read
  (:class:`LazyExactModel`: dense ``env.P``, or ``env.P_sparse``, see :func:`sparse_slip_model`).
* :func:`slip_thresholds` — a uniform ``u`` gives the slip offset
  ``k = [u ≥ 1 − slip] + [u ≥ 1 − 2 slip / 3] + [u ≥ 1 − slip / 3]``; the executed move is
  ``(a + k) mod 4``, which is the slip model above.
"""

from __future__ import annotations

import math

import numpy as np
from gymnasium import spaces

from .layout import MOVES, Cell, Layout, LayoutError

__all__ = ["CellSpec", "resolve_cell", "successor_table", "slip_model", "sparse_slip_model", "LazyExactModel",
           "slip_thresholds", "init_model"]

CellSpec = Cell | str | int
"""A cell given as ``(row, col)``, a layout letter or a cell index."""


def resolve_cell(layout: Layout, spec: CellSpec, what: str) -> Cell:
    """The free cell named by ``spec`` (``(row, col)``, letter or index); :class:`LayoutError` if none."""
    if isinstance(spec, np.integer):
        spec = int(spec)
    try:
        return layout.cell(spec)
    except LayoutError as err:
        message = err.args[0] if err.line is None else err.args[0].split(": ", 1)[1]
        raise LayoutError(f"{what}: {message}", err.line, err.column) from None
    except (TypeError, IndexError, ValueError):
        raise LayoutError(f"{what}: {spec!r} is not a (row, col) cell, a layout letter or a cell index") from None


def _check_probability(slip: float) -> float:
    slip = float(slip)
    if not (0.0 <= slip < 1.0):
        raise ValueError(f"slip must be in [0, 1), got {slip!r}")
    return slip


def _check_finite(name: str, value: float) -> float:
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return value


def _check_horizon(max_episode_steps: int | None) -> int | None:
    if max_episode_steps is None:
        return None
    if isinstance(max_episode_steps, bool) or int(max_episode_steps) != max_episode_steps or max_episode_steps < 1:
        raise ValueError(f"max_episode_steps must be a positive integer or None, got {max_episode_steps!r}")
    return int(max_episode_steps)


def successor_table(layout: Layout) -> np.ndarray:
    """``next_state[s, a]``: index of the cell reached by move ``a`` from cell ``s`` (wall = stay).

    Vectorised: O(cells) numpy work on a padded index image of the map.
    """
    n = layout.n_cells
    rows, cols = layout.cell_arrays
    ids = np.full((layout.height + 2, layout.width + 2), -1, dtype=np.int64)
    ids[rows + 1, cols + 1] = np.arange(n)
    out = np.empty((n, len(MOVES)), dtype=np.int64)
    own = np.arange(n)
    for a, (dr, dc) in enumerate(MOVES):
        to = ids[rows + 1 + dr, cols + 1 + dc]
        out[:, a] = np.where(to >= 0, to, own)
    return out


def sparse_slip_model(next_state: np.ndarray, terminal: np.ndarray, slip: float):
    """:func:`slip_model` as a ``scipy.sparse.csr_array`` of shape ``(n·4, n)``, row ``4 s + a``.

    At most four non-zeros per row (duplicates summed in move order), so O(cells) memory.
    """
    from scipy import sparse

    n, n_actions = next_state.shape
    rows = np.arange(n * n_actions).reshape(n, n_actions)
    r_idx, c_idx, vals = [], [], []
    live = ~np.asarray(terminal, bool)
    for a in range(n_actions):
        for b in range(n_actions):
            r_idx.append(rows[live, a])
            c_idx.append(next_state[live, b])
            vals.append(np.full(int(live.sum()), (1.0 - slip) if a == b else slip / (n_actions - 1)))
    goals = np.flatnonzero(terminal)
    r_idx.append(rows[goals].reshape(-1))
    c_idx.append(np.repeat(goals, n_actions))
    vals.append(np.ones(goals.size * n_actions))
    coo = sparse.coo_array((np.concatenate(vals), (np.concatenate(r_idx), np.concatenate(c_idx))),
                           shape=(n * n_actions, n))
    out = coo.tocsr()
    out.sum_duplicates()
    out.sort_indices()
    return out


class LazyExactModel:
    """Mixin of the grid envs: the dense ``P[s, a, s']`` is built on first access only.

    ``P`` takes ``8 · 4 · n²`` bytes (104 cells: 0.35 MB; 14 400 cells: 6.6 GB), so it is
    never built by the constructor; ``P_sparse`` is the same model in O(n) memory.
    """

    @property
    def P(self) -> np.ndarray:
        """float64 ``[n, 4, n]``, built (and cached) on first access; see :func:`slip_model`."""
        P = self.__dict__.get("_P_dense")
        if P is None:
            P = self.__dict__["_P_dense"] = slip_model(self.next_state, self.terminal, self.slip)
        return P

    @property
    def P_sparse(self):
        """``scipy.sparse.csr_array`` ``(n·4, n)``, row ``4 s + a``; see :func:`sparse_slip_model`."""
        P = self.__dict__.get("_P_sparse")
        if P is None:
            P = self.__dict__["_P_sparse"] = sparse_slip_model(self.next_state, self.terminal, self.slip)
        return P


def slip_model(next_state: np.ndarray, terminal: np.ndarray, slip: float) -> np.ndarray:
    """``P[s, a, s'] = (1 − slip)·δ(next_state[s,a]) + Σ_{b≠a} (slip/3)·δ(next_state[s,b])``, terminal absorbing."""
    n, n_actions = next_state.shape
    P = np.zeros((n, n_actions, n))
    rows = np.arange(n)
    for a in range(n_actions):
        for b in range(n_actions):
            P[rows, a, next_state[:, b]] += (1.0 - slip) if a == b else slip / (n_actions - 1)
    goals = np.flatnonzero(terminal)
    P[goals] = 0.0
    P[goals, :, goals] = 1.0
    return P


def _expected_reward(next_state: np.ndarray, terminal: np.ndarray, slip: float, reward_to: np.ndarray) -> np.ndarray:
    """``R[s, a] = Σ_s' P[s, a, s'] r(s')`` from the successor table in O(cells), without the dense ``P``.

    As :func:`slip_model` does, probabilities landing in the same cell are summed first (in move
    order); the sum over the distinct successors then runs in increasing ``s'``.  numpy only (no
    scipy import on the env's construction path).  Terminal rows are the caller's to zero.
    """
    n, n_actions = next_state.shape
    same = next_state[:, :, None] == next_state[:, None, :]  # [s, b', b]
    earlier = np.triu(np.ones((n_actions, n_actions), bool), 1)  # [b', b]: b' < b
    first = ~np.any(earlier[None] & same, axis=1)  # [s, b]: no earlier move lands where b does
    order = np.argsort(next_state, axis=1, kind="stable")
    rows = np.arange(n)
    landed = reward_to[next_state]  # [s, b]
    R = np.zeros((n, n_actions))
    for a in range(n_actions):
        p = np.full(n_actions, slip / (n_actions - 1))
        p[a] = 1.0 - slip
        merged = np.zeros((n, n_actions))
        for b2 in range(n_actions):  # accumulate in move order onto every b landing in the same cell
            merged += same[:, b2, :] * p[b2]
        total = np.zeros(n)
        for j in range(n_actions):
            b = order[:, j]
            total += np.where(first[rows, b], merged[rows, b] * landed[rows, b], 0.0)
        R[:, a] = total
    return R


def slip_thresholds(slip: float) -> tuple[float, float, float]:
    """Uniform ``u`` maps to slip offset ``(u ≥ t1) + (u ≥ t2) + (u ≥ t3)``: 0 w.p. 1 − slip, 1..3 w.p. slip/3."""
    return 1.0 - slip, 1.0 - slip * 2.0 / 3.0, 1.0 - slip / 3.0


def _resolve_start_goal(layout: Layout, start, goal) -> tuple[Cell, Cell | None]:
    goal_cell = resolve_cell(layout, goal, "goal")
    if start is None:
        if layout.n_cells < 2:
            line, col = layout.where(goal_cell)
            raise LayoutError("start=None needs a free cell other than the goal to start from", line, col)
        # The first cell (in index order) outside the goal's component names the error.
        apart = np.flatnonzero(layout.component != layout.component[layout.index[goal_cell]])
        if apart.size:
            layout.check_reachable(layout.cells[int(apart[0])], goal_cell)
        return goal_cell, None
    start_cell = resolve_cell(layout, start, "start")
    if start_cell == goal_cell:
        line, col = layout.where(start_cell)
        raise LayoutError(f"start {start_cell} is the goal cell", line, col)
    layout.check_reachable(start_cell, goal_cell)
    return goal_cell, start_cell


def init_model(env, layout, start, goal, slip, goal_reward, step_reward, max_episode_steps) -> np.ndarray:
    """Validate the arguments shared by both grid envs and set their attributes and exact model on ``env``.

    Returns ``r(s')``, the reward of a step that lands in ``s'``.
    """
    if not isinstance(layout, Layout):
        raise TypeError(f"layout must be a worlds.Layout, got {type(layout).__name__}")
    env.layout = layout
    env.slip = _check_probability(slip)
    env.goal_reward = _check_finite("goal_reward", goal_reward)
    env.step_reward = _check_finite("step_reward", step_reward)
    env.max_episode_steps = _check_horizon(max_episode_steps)
    env.goal_cell, env.start_cell = _resolve_start_goal(layout, start, goal)
    n = env.n_cells = layout.n_cells
    env.goal = layout.index[env.goal_cell]
    env.start = None if env.start_cell is None else layout.index[env.start_cell]
    env.observation_space = spaces.Discrete(n)
    env.action_space = spaces.Discrete(len(MOVES))
    env.terminal = np.zeros(n, dtype=bool)
    env.terminal[env.goal] = True
    env.next_state = successor_table(layout)
    # env.P is built lazily (LazyExactModel); R needs only the successor table.
    reward_to = np.full(n, env.step_reward)
    reward_to[env.goal] = env.goal_reward
    env.R = _expected_reward(env.next_state, env.terminal, env.slip, reward_to)
    env.R[env.terminal] = 0.0
    return reward_to
