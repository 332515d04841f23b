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
* :func:`outcome_table` — the move rules of :data:`DYNAMICS` as outcome lists
  ``succ[s, a, k]``, ``prob[s, a, k]`` (``F(c)`` = the free neighbours of cell ``c``,
  ``m = next_state[s, a]``):

  - ``"sutton1999"`` (Sutton, Precup & Singh 1999, "Between MDPs and semi-MDPs"): the slip model above;
  - ``"bacon2017"`` (Bacon, Harb & Precup 2017, "The option-critic architecture": a failed move
    takes the agent to a random empty adjacent cell):
    ``P[s, a, ·] = (1 − slip) δ(m) + Σ_{c ∈ F(s)} (slip / |F(s)|) δ(c)``;
  - ``"published_code"`` (the four-rooms environment of the option-critic authors' published code,
    ``fourrooms.py``): a move into a wall does nothing; a successful move to ``m`` is followed, with
    probability ``slip``, by an extra move to a uniform free neighbour of ``m``:
    ``P[s, a, ·] = δ(s)`` if ``m = s``, else ``(1 − slip) δ(m) + Σ_{c ∈ F(m)} (slip / |F(m)|) δ(c)``.
    Only the final cell counts: passing through the goal on the way to the extra move does not end
    the episode.

  Mean optimal floors on :data:`~worlds.layouts.FOUR_ROOMS` with goal ``G1`` and ``slip = 1/3``
  (uniform non-goal starts): 15.01, 12.06 and 8.39 steps.
* :func:`dynamics_model`, :func:`sparse_dynamics_model`, :func:`dynamics_reward` — dense ``P``,
  sparse ``P`` and ``R`` of any of them.
"""

from __future__ import annotations


import numpy as np
from gymnasium import spaces

from .layout import MOVES, Cell, Layout, LayoutError
from .validation import LIMITS, choice, declare, integer, optional, real

__all__ = ["CellSpec", "resolve_cell", "successor_table", "slip_model", "sparse_slip_model", "LazyExactModel",
           "slip_thresholds", "init_model", "DYNAMICS", "SLIP", "GRID_PARAMETERS", "outcome_table", "dynamics_model",
           "sparse_dynamics_model", "dynamics_reward", "outcome_lists"]

DYNAMICS = ("sutton1999", "bacon2017", "published_code")
"""The move rules of :func:`outcome_table`."""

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


SLIP = real(ge=0, lt=1)
"""A slip probability: ``[0, 1)`` (at 1 no move ever goes where it was meant)."""

GRID_PARAMETERS = dict(slip=SLIP, goal_reward=real(), step_reward=real(),
                       max_episode_steps=optional(integer(ge=1, le=LIMITS["horizon"])))
"""The declared parameters both grid envs share (:func:`~worlds.validation.declare`)."""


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
    never built by the constructor; ``P_sparse`` is the same model in O(n) memory.  The move
    rule is the env's ``dynamics`` (:data:`DYNAMICS`; ``"sutton1999"`` unless the env sets another).
    """

    dynamics = "sutton1999"

    @property
    def P(self) -> np.ndarray:
        """float64 ``[n, 4, n]``, built (and cached) on first access; see :func:`slip_model`, :func:`dynamics_model`."""
        P = self.__dict__.get("_P_dense")
        if P is None:
            P = self.__dict__["_P_dense"] = (
                slip_model(self.next_state, self.terminal, self.slip) if self.dynamics == "sutton1999"
                else dynamics_model(self.next_state, self.terminal, self.slip, self.dynamics))
        return P

    @property
    def P_sparse(self):
        """``scipy.sparse.csr_array`` ``(n·4, n)``, row ``4 s + a``; see :func:`sparse_slip_model`."""
        P = self.__dict__.get("_P_sparse")
        if P is None:
            P = self.__dict__["_P_sparse"] = (
                sparse_slip_model(self.next_state, self.terminal, self.slip) if self.dynamics == "sutton1999"
                else sparse_dynamics_model(self.next_state, self.terminal, self.slip, self.dynamics))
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
    """Set the arguments shared by both grid envs (checked by their :data:`GRID_PARAMETERS` declarations) and
    their exact model on ``env``.

    Returns ``r(s')``, the reward of a step that lands in ``s'``.
    """
    if not isinstance(layout, Layout):
        raise TypeError(f"layout must be a worlds.Layout, got {type(layout).__name__}")
    env.layout = layout
    env.slip, env.goal_reward, env.step_reward = slip, goal_reward, step_reward
    env.max_episode_steps = max_episode_steps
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


# --------------------------------------------------------------------------- move rules (DYNAMICS)
@declare(slip=SLIP, dynamics=choice(*DYNAMICS))
def outcome_table(next_state: np.ndarray, terminal: np.ndarray, slip: float,
                  dynamics: str) -> tuple[np.ndarray, np.ndarray]:
    """``succ[s, a, k]`` (int64) and ``prob[s, a, k]`` (``Σ_k prob = 1``) of a move rule (module docstring).

    ``k = 0`` is the intended move (``sutton1999``: ``k`` is the slip offset, move ``(a + k) mod 4``;
    otherwise ``k = 1 + b`` is the failure or extra move ``b``, probability 0 where ``b`` leads into a
    wall).  A cell with no free neighbour keeps the failure probability in place.  Terminal rows are
    absorbing (``succ = s``, ``prob = 1`` at ``k = 0``).  Vectorised, O(cells).
    """
    n, n_actions = next_state.shape
    own = np.arange(n)
    if dynamics == "sutton1999":
        succ = np.stack([next_state[:, (np.arange(n_actions) + k) % n_actions] for k in range(n_actions)], axis=2)
        prob = np.broadcast_to(np.array([1.0 - slip] + [slip / (n_actions - 1)] * (n_actions - 1)),
                               (n, n_actions, n_actions)).copy()
    else:
        free = next_state != own[:, None]                                   # [c, b]
        n_free = free.sum(axis=1)
        # p_fail[c, b]: probability of failure (or extra) move b from cell c.
        p_fail = np.where(n_free[:, None] > 0, free * slip / np.maximum(n_free, 1)[:, None], slip / n_actions)
        base = own[:, None].repeat(n_actions, axis=1) if dynamics == "bacon2017" else next_state   # [s, a]
        succ = np.concatenate([next_state[:, :, None], next_state[base]], axis=2)                  # [s, a, 1 + b]
        prob = np.concatenate([np.full((n, n_actions, 1), 1.0 - slip), p_fail[base]], axis=2)
        if dynamics == "published_code":
            blocked = next_state == own[:, None]                            # a move into a wall does nothing
            prob[blocked] = np.eye(1, n_actions + 1)[0]
    goals = np.flatnonzero(terminal)
    succ[goals] = goals[:, None, None]
    prob[goals] = np.eye(1, succ.shape[2])[0]
    return succ, prob


def dynamics_model(next_state: np.ndarray, terminal: np.ndarray, slip: float, dynamics: str) -> np.ndarray:
    """Dense ``P[s, a, s′] = Σ_k prob[s, a, k] δ(succ[s, a, k])`` of :func:`outcome_table`."""
    succ, prob = outcome_table(next_state, terminal, slip, dynamics)
    n, n_actions, _ = succ.shape
    P = np.zeros((n, n_actions, n))
    s_idx = np.broadcast_to(np.arange(n)[:, None, None], succ.shape)
    a_idx = np.broadcast_to(np.arange(n_actions)[None, :, None], succ.shape)
    np.add.at(P, (s_idx, a_idx, succ), prob)
    return P


def sparse_dynamics_model(next_state: np.ndarray, terminal: np.ndarray, slip: float, dynamics: str):
    """:func:`dynamics_model` as a ``scipy.sparse.csr_array`` ``(n·4, n)``, row ``4 s + a`` (O(cells) memory)."""
    from scipy import sparse

    succ, prob = outcome_table(next_state, terminal, slip, dynamics)
    n, n_actions, K = succ.shape
    rows = np.repeat(np.arange(n * n_actions), K)
    keep = prob.reshape(-1) > 0
    coo = sparse.coo_array((prob.reshape(-1)[keep], (rows[keep], succ.reshape(-1)[keep])), shape=(n * n_actions, n))
    out = coo.tocsr()
    out.sum_duplicates()
    out.sort_indices()
    return out


def dynamics_reward(next_state: np.ndarray, terminal: np.ndarray, slip: float, dynamics: str,
                    reward_to: np.ndarray) -> np.ndarray:
    """``R[s, a] = Σ_k prob[s, a, k] r(succ[s, a, k])`` of :func:`outcome_table`, ``R[goal, a] = 0``."""
    succ, prob = outcome_table(next_state, terminal, slip, dynamics)
    R = (prob * np.asarray(reward_to, float)[succ]).sum(axis=2)
    R[np.asarray(terminal, bool)] = 0.0
    return R


def outcome_lists(next_state: np.ndarray, terminal: np.ndarray, slip: float, dynamics: str) -> list:
    """``out[s][a] = (cdf, successors)``: the distinct successors of :func:`outcome_table` with positive
    probability (merged, in first-seen order) and their cumulative probabilities, the last set to 2 so
    every uniform ``u ∈ [0, 1)`` falls in a bucket (nested lists for a numpy-free stepping loop)."""
    succ, prob = outcome_table(next_state, terminal, slip, dynamics)
    out = []
    for s_row, p_row in zip(succ.tolist(), prob.tolist()):
        row = []
        for targets, probs in zip(s_row, p_row):
            merged: dict[int, float] = {}
            for t, p in zip(targets, probs):
                if p > 0.0:
                    merged[t] = merged.get(t, 0.0) + p
            cdf = np.cumsum(list(merged.values())).tolist()
            cdf[-1] = 2.0
            row.append((cdf, list(merged)))
        out.append(row)
    return out
