"""Many copies of the discrete gridworld stepped together with numpy.

:class:`BatchedGridWorld` has the arguments, dynamics and exact model of
:class:`~worlds.grid.GridWorld` (see :mod:`worlds.grid` for the reference and
:mod:`worlds.grid_model` for the model's equations); its class docstring gives the
automatic reset and how slip outcomes are drawn.  :mod:`worlds.grid` re-exports it.
"""

from __future__ import annotations

import math

import numpy as np

from .grid_model import GRID_PARAMETERS, CellSpec, LazyExactModel, init_model, slip_thresholds
from .validation import LIMITS, declare, integer
from .layout import MOVES, Layout
from .layouts import FOUR_ROOMS, G1, START

__all__ = ["BatchedGridWorld"]


class BatchedGridWorld(LazyExactModel):
    """``n_envs`` independent copies of :class:`~worlds.grid.GridWorld` stepped together with numpy.

    Same arguments, dynamics and model arrays (``next_state``, ``P``, ``R``,
    ``terminal``) as :class:`~worlds.grid.GridWorld` (plus ``n_envs``), without rendering.
    ``reset(seed)`` returns ``obs`` (int64 ``[n_envs]``); ``step(actions)``
    returns ``(obs, reward, terminated, truncated)`` (int64, float64, bool, bool).

    Automatic reset: a copy that terminates or is truncated in a step is reset
    in the same step.  Its entry of the returned ``obs`` is then the *first
    observation of its next episode*; the observation it reached (the goal, or
    the cell where it was truncated) is in :attr:`final_obs`, which holds the
    pre-reset observation of every copy for the last step (equal to ``obs``
    where neither flag is set).  Returned arrays are new every step.

    Slip outcomes: one random byte ``b`` per copy places ``u = (b + v) / 256``
    in one of 256 buckets; only the few copies whose bucket straddles a slip
    threshold draw ``v`` (a float64 uniform) to settle the outcome, so the
    probabilities are those of :class:`~worlds.grid.GridWorld` to float64 resolution.
    """

    @declare(**GRID_PARAMETERS, n_envs=integer(ge=1, le=LIMITS["n_envs"]))
    def __init__(
        self,
        n_envs: int,
        layout: Layout = FOUR_ROOMS,
        start: CellSpec | None = START,
        goal: CellSpec = G1,
        slip: float = 1 / 3,
        goal_reward: float = 1.0,
        step_reward: float = 0.0,
        max_episode_steps: int | None = None,
    ):
        self.n_envs = n_envs
        reward_to = init_model(self, layout, start, goal, slip, goal_reward, step_reward, max_episode_steps)
        n = self.n_cells

        # _table[16 s + 4 a + k]: successor of s when slip offset k turns action a into (a + k) % 4.
        a = np.arange(4)
        turned = (a[:, None] + a[None, :]) % 4  # [a, k]
        self._table = self.next_state[:, turned].reshape(-1).astype(np.int32)
        self._reward_to = reward_to
        self._starts = np.array([s for s in range(n) if s != self.goal], dtype=np.int32)
        self._thresholds = slip_thresholds(self.slip)
        # Byte b counts threshold t surely once b >= ceil(256 t); bucket floor(256 t) straddles t.
        self._scaled = np.array([256.0 * t for t in self._thresholds])
        self._sure = [np.uint8(math.ceil(x)) for x in self._scaled if math.ceil(x) < 256]
        self._straddled = [np.uint8(math.floor(x)) for x in self._scaled if x != math.floor(x)]
        self.np_random: np.random.Generator | None = None
        self._s: np.ndarray | None = None
        self._t = np.zeros(self.n_envs, dtype=np.int64)
        # Preallocated work buffers (never returned).
        m = self.n_envs
        self._idx = np.empty(m, dtype=np.int32)
        self._a4 = np.empty(m, dtype=np.uint8)
        self._off = np.empty(m, dtype=np.uint8)
        self._hit = np.empty(m, dtype=bool)
        self._spare = np.empty(m, dtype=np.int32)
        self._done_ids = np.empty(0, dtype=np.int64)
        self._done_obs = np.empty(0, dtype=np.int32)

    @property
    def final_obs(self) -> np.ndarray:
        """int64 ``[n_envs]``: the observation each copy reached in the last step, before any automatic reset."""
        if self._s is None:
            raise RuntimeError("call reset() before reading final_obs")
        out = self._s.astype(np.int64)
        out[self._done_ids] = self._done_obs
        return out

    def _start_states(self, count: int) -> np.ndarray | int:
        """Start cells for ``count`` copies (a scalar when the start is fixed)."""
        if self.start is not None:
            return self.start
        return self._starts[self.np_random.integers(len(self._starts), size=count)]

    def reset(self, seed: int | None = None) -> np.ndarray:
        """Reset every copy; a ``seed`` re-seeds the generator (else the stream continues)."""
        if seed is not None or self.np_random is None:
            self.np_random = np.random.default_rng(seed)
        self._s = np.empty(self.n_envs, dtype=np.int32)
        self._s[:] = self._start_states(self.n_envs)
        self._spare = np.empty_like(self._s)
        self._t[:] = 0
        self._done_ids = np.empty(0, dtype=np.int64)
        self._done_obs = np.empty(0, dtype=np.int32)
        return self._s.astype(np.int64)

    def _slip_offsets(self) -> np.ndarray:
        """uint8 ``[n_envs]`` slip offsets (a work buffer): 0 w.p. 1 − slip, 1, 2, 3 w.p. slip/3 each."""
        n = self.n_envs
        b = self.np_random.bit_generator.random_raw((n + 7) // 8).view(np.uint8)[:n]
        off, hit = self._off, self._hit
        off.fill(0)
        for c in self._sure:
            np.greater_equal(b, c, out=hit)
            off += hit.view(np.uint8)
        if self._straddled:
            np.equal(b, self._straddled[0], out=hit)
            for q in self._straddled[1:]:
                hit |= b == q
            ids = np.flatnonzero(hit)
            if ids.size:
                u = b[ids] + self.np_random.random(ids.size)  # 256 × a uniform inside bucket b
                off[ids] = np.searchsorted(self._scaled, u, side="right")
        return off

    def step(self, actions) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Step every copy; see the class docstring for the automatic reset."""
        if self._s is None:
            raise RuntimeError("call reset() before step()")
        a = np.asarray(actions)
        if a.shape != (self.n_envs,) or a.dtype.kind not in "iu":
            raise ValueError(f"actions must be an integer array of shape ({self.n_envs},), got {a.dtype} {a.shape}")
        if a.max() > 3 or (a.dtype.kind == "i" and a.min() < 0):
            raise ValueError(f"actions must be in 0..{len(MOVES) - 1}, got min {a.min()} max {a.max()}")
        move = np.left_shift(a, 2, out=self._a4, casting="unsafe")  # uint8: 4 a + k
        move |= self._slip_offsets()
        idx = np.left_shift(self._s, 4, out=self._idx)
        idx |= move
        nxt = np.take(self._table, idx, out=self._spare, mode="clip")  # idx is in range by construction
        self._spare = self._s
        terminated = nxt == self.goal
        reward = terminated * self.goal_reward if self.step_reward == 0.0 else self._reward_to.take(nxt)
        if self.max_episode_steps is None:
            truncated = np.zeros(self.n_envs, dtype=bool)
            done = terminated
        else:
            self._t += 1
            truncated = self._t >= self.max_episode_steps
            done = terminated | truncated
        ids = np.flatnonzero(done)
        self._done_ids = ids
        self._done_obs = nxt[ids]
        if ids.size:
            nxt[ids] = self._start_states(ids.size)
            self._t[ids] = 0
        self._s = nxt
        return nxt.astype(np.int64), reward, terminated, truncated
