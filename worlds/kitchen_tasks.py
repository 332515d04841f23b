"""Kitchen tasks whose order matters: stacked dishes, a dish blocking the shelf, targets drawn per episode.

Description
-----------
The kitchen of :mod:`worlds.kitchen` (layout :data:`~worlds.kitchen.KITCHEN`, the
gripper by default) with ``n_dishes`` dishes and rules that no initiation set can
express, because every rule is about *when* a dish is put away, not whether the
agent can move it:

* **Targets per episode.**  At every reset each dish draws its target region
  (sink, shelf or bin): the first ``n_dishes`` entries of a random shuffle of two
  slots per region, so a region receives at most two dishes (the skills carry a
  dish to its region's centre, and a third one pushes the others out).  The observation carries
  each dish's target centre, as in the kitchen.
* **Stacking** (every difficulty).  Dishes have sizes, ``rank[i] = 0`` the largest;
  a dish put on a region must rest on the larger dishes of that region: a dish
  placed while a larger dish with the same target is not yet placed topples the
  stack.
* **Blocking** (``difficulty ≥ 1``).  The largest dish starts in the shelf's
  doorway (cell :data:`BLOCKER_CELL`, in front of the shelf); while any dish's
  centre lies in a :data:`DOORWAY` cell the shelf's door cannot open, and a dish
  placed on the shelf then hits it.
* **Nesting** (``difficulty = 2``).  The dishes nest: a dish may be put away only
  after every larger dish is, whatever the targets.

*Placed* means inside its target region (all four corners in the region's cells)
and not held.  A dish placed with no rule broken is *put away*: it stays where it
is and collides with nothing from then on (its shape becomes a pymunk sensor), so
the next dish of its region is stacked on it instead of pushing it out.  A broken
rule ends the episode without reward; the ranks are not observed, so a learner has
to discover them.  Putting the dishes away largest
first obeys every rule for every draw of the targets.

Tasks are generated from ``task_seed`` (:func:`make_task`: the ranks are a random
permutation of the dishes).  A uniformly random placement order obeys the rules
with probability :func:`order_probability` (exact, by enumeration over orders and
target draws; it falls with ``n_dishes`` and with ``difficulty``):

=========  ======  ======  ======  ======
n_dishes   3       4       5       6
=========  ======  ======  ======  ======
d = 0      0.700   0.450   0.250   0.125
d = 1      0.522   0.319   0.172   0.083
d = 2      0.167   0.042   0.008   0.001
=========  ======  ======  ======  ======

Hard tasks
----------
:data:`HARD_TASKS` are ``(n_dishes, difficulty, task_seed)`` of five tasks none of the
shipped skills was trained on (those learned on the 3-block kitchen), each made with
``gym.make("worlds/KitchenOrder-v0", n_dishes=n, difficulty=d, task_seed=s)``; every
reset draws new targets and dish cells.  A random placement order clears them with
probability 0.042, 0.172, 0.008, 0.083, 0.001 (:func:`order_probability`), 0.061 on average.

Action space
------------
As :mod:`worlds.kitchen`: ``Box(-1, 1, (3,), float32)`` with the gripper (velocity and
grip), ``(2,)`` without.

Observation space
-----------------
As :mod:`worlds.kitchen` with ``observe_targets=True``: agent ``x, y, vx, vy``, the
held flag (gripper only), ``x, y, cos θ, sin θ`` per dish, then the centre of each
dish's target region for this episode.

Dynamics
--------
Those of :mod:`worlds.kitchen` (pymunk, ``dt = 0.1`` s, dishes of side 0.6 with
floor friction) until a dish is put away (above); the rules are checked after every
step on the dishes that became placed in it.

Rewards
-------
1 on the step that places the last dish with no rule broken, else 0 (``reward="sparse"``,
the default); ``reward="dense"`` adds the kitchen's potential shaping
(:mod:`worlds.kitchen`) on every step but the one that breaks a rule (0).

Starting state
--------------
The agent in the layout's ``S`` cell; with ``difficulty ≥ 1`` the largest dish in
:data:`BLOCKER_CELL`; the other dishes in distinct random free cells outside the
target regions and the doorway, not next to the agent (jitter and angle as in the
kitchen).  ``reset(options={"targets": [...], "blocks": [...], "start": cell})``
fixes the targets (region names), the dishes' cells and the start.

Episode end
-----------
terminated: every dish placed with no rule broken (``info["is_success"]`` true), or a
rule broken (``info["violation"]`` is ``"order"`` or ``"blocked"``, ``info["dish"]``
the dish whose placing broke it, ``info["is_success"]`` false).  ``is_success`` is in
every ``info`` (false before the end and at truncation), so
:class:`options.env.OptionsEnv` and the learners count a success only when the
dishes were put away by the rules, never when a rule ended the episode.  truncated:
after ``max_episode_steps`` (default ``150·n_dishes``).

Arguments
---------
``n_dishes`` (4, in ``[3, 6]``), ``difficulty`` (1, in ``{0, 1, 2}``), ``task_seed``
(0, a non-negative integer), ``gripper`` (True), ``max_episode_steps`` (``None`` =
``150·n_dishes``), ``render_mode``, ``render_size`` (256), ``reward`` (``"sparse"``).  Invalid values raise a
``ValueError`` naming the parameter.  Registered as ``worlds/KitchenOrder-v0``.

Rendering
---------
As :mod:`worlds.kitchen`: each dish drawn in its target's colour for this episode.

Version history
---------------
* v0: initial version; dishes put away collide with nothing (stacking), ``is_success`` in every ``info``.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import gymnasium as gym
import numpy as np

from .kitchen import KITCHEN, TARGETS, KitchenEnv
from .layout import Cell
from .validation import check_options, declare, declare_fields, flag, integer

__all__ = ["REGIONS", "SHELF", "DOORWAY", "BLOCKER_CELL", "DISHES", "DIFFICULTIES", "PER_REGION", "HARD_TASKS",
           "KitchenTask", "make_task", "draw_targets", "target_draws", "order_probability", "KitchenOrderEnv"]

REGIONS: tuple[str, ...] = tuple(TARGETS)
"""Target regions of the kitchen, by index: sink, shelf, bin."""
SHELF = REGIONS.index("shelf")
DOORWAY: tuple[Cell, ...] = ((3, 9), (3, 10))
"""The cells in front of the shelf (rows from the top of :data:`~worlds.kitchen.KITCHEN`)."""
BLOCKER_CELL: Cell = DOORWAY[0]
"""Where the largest dish starts when ``difficulty ≥ 1``."""
DISHES = (3, 6)
"""Allowed numbers of dishes."""
DIFFICULTIES = (0, 1, 2)
"""0: stacking; 1: stacking and blocking; 2: stacking, blocking and nesting (module docstring)."""
PER_REGION = 2
"""Most dishes one target region receives in an episode."""
HARD_TASKS: tuple[tuple[int, int, int], ...] = ((4, 2, 101), (5, 1, 102), (5, 2, 103), (6, 1, 104), (6, 2, 105))
"""``(n_dishes, difficulty, task_seed)`` of the hard tasks (module docstring)."""


DISH_COUNT = integer(ge=DISHES[0], le=DISHES[1])
DIFFICULTY = integer(ge=DIFFICULTIES[0], le=DIFFICULTIES[-1])


@declare_fields(n_dishes=DISH_COUNT, difficulty=DIFFICULTY)
@dataclass(frozen=True)
class KitchenTask:
    """One task of the family: its dishes' ranks (0 = largest) and which rules hold."""

    n_dishes: int
    difficulty: int
    rank: tuple[int, ...]

    @property
    def blocker(self) -> int | None:
        """The dish that starts in the shelf's doorway (the largest), or ``None`` below difficulty 1."""
        return self.rank.index(0) if self.difficulty >= 1 else None

    @property
    def order(self) -> tuple[int, ...]:
        """The dishes largest first: an order that obeys every rule for every draw of the targets."""
        return tuple(sorted(range(self.n_dishes), key=self.rank.__getitem__))

    def precedes(self, dish: int, targets: Sequence[int]) -> np.ndarray:
        """``bool[n]``: the dishes that must be placed before ``dish`` (stacking; nesting at difficulty 2)."""
        rank = np.asarray(self.rank)
        larger = rank < rank[dish]
        return larger if self.difficulty == 2 else larger & (np.asarray(targets) == targets[dish])

    def violation(self, dish: int, targets: Sequence[int], placed: Sequence[bool], doorway_clear: bool) -> str | None:
        """The rule broken by placing ``dish`` now (``placed``: the dishes placed before it), or ``None``.

        ``"blocked"``: on the shelf while a dish stands in the doorway (difficulty ≥ 1);
        ``"order"``: a dish that must precede it (:meth:`precedes`) is not placed.
        """
        if self.difficulty >= 1 and targets[dish] == SHELF and not doorway_clear:
            return "blocked"
        if (self.precedes(dish, targets) & ~np.asarray(placed, dtype=bool)).any():
            return "order"
        return None


@declare(n_dishes=DISH_COUNT, difficulty=DIFFICULTY, seed=integer(ge=0))
def make_task(n_dishes: int, difficulty: int, seed: int) -> KitchenTask:
    """The task of ``seed``: ranks ``rank = permutation(n_dishes)`` drawn by ``numpy.random.default_rng(seed)``."""
    rank = np.random.default_rng(seed).permutation(n_dishes)
    return KitchenTask(n_dishes, difficulty, tuple(int(r) for r in rank))


def draw_targets(n_dishes: int, rng: np.random.Generator) -> tuple[int, ...]:
    """Target region per dish: the first ``n_dishes`` of a random shuffle of :data:`PER_REGION` slots per region."""
    slots = np.repeat(np.arange(len(REGIONS)), PER_REGION)
    return tuple(int(t) for t in rng.permutation(slots)[:n_dishes])


@declare(n_dishes=integer(ge=1, le=PER_REGION * len(REGIONS)))  # checked before the cache is asked (True == 1)
@lru_cache(maxsize=8)
def target_draws(n_dishes: int) -> dict[tuple[int, ...], float]:
    """The distribution of :func:`draw_targets`: probability of every target tuple, by enumeration of the
    ordered picks of ``n_dishes`` of the :data:`PER_REGION` slots per region."""
    n = n_dishes
    slots = np.repeat(np.arange(len(REGIONS)), PER_REGION)
    draws: dict[tuple[int, ...], float] = {}
    picks = list(itertools.permutations(range(len(slots)), n))
    for pick in picks:
        key = tuple(int(slots[i]) for i in pick)
        draws[key] = draws.get(key, 0.0) + 1.0 / len(picks)
    return draws


@lru_cache(maxsize=32)
def order_probability(n_dishes: int, difficulty: int) -> float:
    """Probability that a uniformly random placement order obeys the rules, averaged over the target draws.

    Exact enumeration over the ``n!`` orders and the ordered slot draws of :func:`draw_targets`;
    with the blocker, the doorway is taken as clear from the moment the largest dish is placed
    (the ranks' labels do not matter, so ``rank = identity``).
    """
    task = KitchenTask(n_dishes, difficulty, tuple(range(n_dishes)))
    p = 0.0
    for targets, weight in target_draws(n_dishes).items():
        good = 0
        for order in itertools.permutations(range(n_dishes)):
            placed = np.zeros(n_dishes, dtype=bool)
            for dish in order:
                if task.violation(dish, targets, placed, doorway_clear=bool(placed[0]) or dish == 0) is not None:
                    break
                placed[dish] = True
            else:
                good += 1
        p += weight * good / math.factorial(n_dishes)
    return p


class KitchenOrderEnv(KitchenEnv):
    """The kitchen with stacking, blocking and nesting rules and per-episode targets (module docstring)."""

    @declare(n_dishes=DISH_COUNT, difficulty=DIFFICULTY, task_seed=integer(ge=0), gripper=flag())
    def __init__(self, n_dishes: int = 4, difficulty: int = 1, task_seed: int = 0, gripper: bool = True,
                 max_episode_steps: int | None = None, render_mode: str | None = None, render_size: int = 256,
                 reward: str = "sparse"):
        self.task = make_task(n_dishes, difficulty, task_seed)
        self.task_seed = task_seed
        steps = 150 * self.task.n_dishes if max_episode_steps is None else max_episode_steps
        self._kitchen = {"layout": KITCHEN, "n_blocks": self.task.n_dishes, "gripper": gripper,
                         "max_episode_steps": steps, "render_mode": render_mode, "render_size": render_size,
                         "observe_targets": True, "reward": reward}
        self.targets: tuple[int, ...] = draw_targets(self.task.n_dishes, np.random.default_rng(self.task_seed))
        self._configure(self.targets)
        self._placed = np.zeros(self.task.n_dishes, dtype=bool)
        self._doorway = np.zeros((KITCHEN.height, KITCHEN.width), dtype=bool)
        for r, c in DOORWAY:
            self._doorway[r, c] = True

    def _configure(self, targets: Sequence[int]) -> None:
        """(Re)build the kitchen for this episode's targets (the kitchen's targets are fixed at construction)."""
        KitchenEnv.__init__(self, **self._kitchen, assignment=[REGIONS[t] for t in targets])

    @property
    def n_dishes(self) -> int:
        return self.task.n_dishes

    def placed(self) -> np.ndarray:
        """``bool[n]``: dish ``i`` in its target region and not held."""
        placed = self.blocks_in_target()
        if self.held is not None:
            placed[self.held] = False
        return placed

    def doorway_clear(self) -> bool:
        """No dish's centre lies in a :data:`DOORWAY` cell."""
        p = self.block_poses()
        rows = self.layout.height - 1 - np.floor(p[:, 1]).astype(int)
        cols = np.floor(p[:, 0]).astype(int)
        inside = (rows >= 0) & (rows < self.layout.height) & (cols >= 0) & (cols < self.layout.width)
        return not self._doorway[rows[inside], cols[inside]].any()

    def _targets_option(self, value: Any) -> tuple[int, ...]:
        if isinstance(value, (str, bytes)) or not isinstance(value, Sequence) or len(value) != self.n_dishes:
            raise ValueError(f"reset option 'targets' needs one region name per dish ({self.n_dishes}), got {value!r}")
        for name in value:
            if name not in REGIONS:
                raise ValueError(f"reset option 'targets' names unknown region {name!r} (regions: {list(REGIONS)})")
        return tuple(REGIONS.index(name) for name in value)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        gym.Env.reset(self, seed=seed)
        options = check_options(options, ("targets", "blocks", "start"), "KitchenOrderEnv.reset")
        rng = self.np_random
        if options.get("targets") is not None:
            self.targets = self._targets_option(options["targets"])
        else:
            self.targets = draw_targets(self.n_dishes, rng)
        self._configure(self.targets)
        start = options.get("start")
        if start is None:
            start = self.layout.named["S"][0]
        elif isinstance(start, (str, bytes)) or not isinstance(start, Sequence) or len(start) != 2:
            raise ValueError(f"reset option 'start' must be a (row, col) cell, got {start!r}")
        start = (int(start[0]), int(start[1]))
        cells = options.get("blocks")
        if cells is None:
            cells = self._draw_cells(start, rng)
        obs, info = KitchenEnv.reset(self, options={"start": start, "blocks": cells})
        self._placed = self.placed()
        for dish in np.flatnonzero(self._placed):
            self.blocks[dish].shape.sensor = True
        return obs, info

    def _draw_cells(self, start: Cell, rng: np.random.Generator) -> list[Cell]:
        """Dish cells: the blocker (difficulty ≥ 1) in :data:`BLOCKER_CELL`, the others at random (module docstring)."""
        pool = [c for c in self.spawn_cells if abs(c[0] - start[0]) + abs(c[1] - start[1]) > 1 and c not in DOORWAY]
        picks = [pool[i] for i in rng.choice(len(pool), size=self.n_dishes, replace=False)]
        blocker = self.task.blocker
        if blocker is not None:
            picks[blocker] = BLOCKER_CELL
        return picks

    def step(self, action):
        obs, reward, terminated, truncated, info = super().step(action)
        placed = self.placed()
        new = np.flatnonzero(placed & ~self._placed)
        if new.size:
            clear = self.doorway_clear()
            for dish in new:
                broken = self.task.violation(int(dish), self.targets, self._placed, clear)
                if broken is not None:
                    info = dict(info, is_success=False, violation=broken, dish=int(dish))
                    self._placed = placed
                    return obs, 0.0, True, False, info
        for dish in np.flatnonzero(placed != self._placed):
            self.blocks[dish].shape.sensor = bool(placed[dish])   # put away: the next dish stacks on it
        self._placed = placed
        return obs, reward, terminated, truncated, dict(info, is_success=bool(info.get("is_success", terminated)))
