"""The kitchen tasks of :mod:`worlds.kitchen_tasks` seen by options: targets read from the observation, the SMDP.

The per-block options (Sutton, Precup & Singh 1999, "Between MDPs and semi-MDPs: a
framework for temporal abstraction in reinforcement learning") of
:func:`skillworks.tasks.kitchen.options.kitchen_options` apply unchanged:
their skills read each dish's target centre from the observation, and their
initiation and termination sets read "dish ``i`` in its target" from
:class:`TaskView`, which decodes this episode's target region of every dish from
that centre (the kitchen's :class:`~skillworks.tasks.kitchen.options.KitchenView` fixes the
targets at construction).  The initiation sets stay those of the kitchen — an
option is allowed wherever it can run — so the rules of the task (stacking,
blocking, nesting) are left for the high level to discover.
:func:`order_high_level_env` is the :class:`~options.env.OptionsEnv` over these
options observed through :class:`OrderStatus` (which dishes are put away × this
episode's targets × what the hands hold or touch: everything the rules depend on but
the hidden ranks) or the older :class:`PlacedStatus` (without the targets);
:func:`rank_policy` the option choice that puts the dishes away largest first.  The
skills run through :class:`StackedSkill`: a dish put away is stacked under the next
one of its region and collides with nothing (:mod:`worlds.kitchen_tasks`), so the
skills do not route around it.

The rules as a model of the abstract SMDP: :func:`order_plan` solves it by value
iteration over the enumerated placed sets for a known task (ranks) and targets;
:class:`~skillworks.tasks.kitchen.rank_posterior.RankPosterior` learns the hidden ranks as a relation — a posterior over the
rank orders (and difficulties) given every placement's outcome — and acts by
posterior sampling, so what one placement teaches holds for every target draw.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any
from collections.abc import Callable

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from worlds import geometry
from worlds.kitchen import obs_layout
from worlds.kitchen_tasks import REGIONS, KitchenOrderEnv, KitchenTask

from options.env import OptionsEnv
from skillworks.tasks.kitchen.options import BlockSkill, BlockStatus, HeldBlock, KitchenView, kitchen_options
from options.option import Option

__all__ = ["TaskView", "StackedSkill", "PlacedStatus", "OrderStatus", "encode_order_state", "decode_order_state",
           "order_world", "order_options", "order_high_level_env", "dish_option", "rank_policy", "order_plan", "plan_policy"]

KINDS = ("place", "carry", "grasp", "approach")
"""The per-dish option kinds, in the order a policy that picked a dish prefers them."""


class TaskView(KitchenView):
    """:class:`~skillworks.tasks.kitchen.options.KitchenView` whose "in its target" reads the dish's target from the obs.

    Dish ``i``'s target region is the region whose centre is nearest to the target
    centre ``t_i`` the observation carries; "in its target" = all four corners of
    the dish in that region's cells (the world's own test).
    """

    def __init__(self, env: KitchenOrderEnv):
        super().__init__(env)
        world = env.unwrapped
        H, W = self.layout.height, self.layout.width
        self.region_masks = np.zeros((len(REGIONS), H, W), dtype=bool)
        centres = []
        for k, name in enumerate(REGIONS):
            cells = world.target_cells[name]
            for r, c in cells:
                self.region_masks[k, r, c] = True
            centres.append(np.mean([geometry.cell_center(self.layout, c) for c in cells], axis=0))
        self.region_centres = np.asarray(centres)
        self._target_start = obs_layout(self.n_blocks, self.gripper)[1]

    def regions(self, obs) -> np.ndarray:
        """``int[n]``: index in :data:`~worlds.kitchen_tasks.REGIONS` of each dish's target this episode."""
        t0 = self._target_start
        t = np.asarray(obs[t0:t0 + 2 * self.n_blocks], dtype=float).reshape(self.n_blocks, 1, 2)
        return np.argmin(np.linalg.norm(t - self.region_centres[None], axis=2), axis=1)

    def done(self, obs) -> np.ndarray:
        """``bool[n]``: every corner of dish ``i`` lies in its target region's cells."""
        rows, cols = self.corner_cells(obs)
        return self.region_masks[self.regions(obs)[:, None], rows, cols].all(axis=1)


class StackedSkill:
    """A kitchen skill that does not see the dishes put away: they are stacked and collide with nothing.

    ``act(obs)`` calls the wrapped skill on ``obs`` with every other dish that is in its
    target and not held moved to :data:`AWAY` (far outside the map), so the skill's
    router neither routes around it nor slides off it (:mod:`worlds.kitchen_tasks`:
    a put-away dish is a sensor).  ``for_block(i)`` wraps the skill of dish ``i``.
    """

    AWAY = -1000.0

    def __init__(self, skill: Any, view: TaskView, block: int | None = None):
        self.skill, self.view, self.block = skill, view, block
        self._b0 = obs_layout(view.n_blocks, view.gripper)[0]

    def for_block(self, block: int) -> StackedSkill:
        return StackedSkill(self.skill.for_block(block), self.view, block)

    def act(self, obs):
        away = self.view.done(obs)
        held = self.view.held(obs)
        if held is not None:
            away[held] = False
        if self.block is not None:
            away[self.block] = False
        if away.any():
            obs = np.array(obs, copy=True)
            for j in np.flatnonzero(away):
                obs[self._b0 + 4 * j:self._b0 + 4 * j + 2] = self.AWAY
        return self.skill.act(obs)

    def reset(self, obs: Any = None) -> None:
        reset = getattr(self.skill, "reset", None)
        if callable(reset):
            reset(obs)


class PlacedStatus:
    """Abstraction ``s = phase·2ⁿ + Σ_i 2^i·done_i``: which dishes are in their targets, and the hands.

    ``phase`` is 0 with the hands free and no unplaced dish graspable, ``1 + i`` while
    unplaced dish ``i`` is graspable, ``1 + n + i`` while holding dish ``i`` — so
    ``(2n + 1)·2ⁿ`` states.  Unlike :class:`~skillworks.tasks.kitchen.options.BlockStatus` it does not
    say which dish is nearest: the rules of the task depend on which dishes are put
    away, not on where the agent stands.
    """

    def __init__(self, view: TaskView):
        if not view.gripper:
            raise ValueError("PlacedStatus needs a kitchen with gripper=True")
        self.view = view
        n = view.n_blocks
        self.n_states = (2 * n + 1) * 2 ** n
        self.observation_space = spaces.Discrete(self.n_states)
        self._bits = 2 ** np.arange(n)

    def __call__(self, obs) -> int:
        v, n = self.view, self.view.n_blocks
        done = v.done(obs)
        code = int(done @ self._bits)
        h = v.held(obs)
        if h is not None:
            return (1 + n + h) * 2 ** n + code
        g = v.graspable(obs)
        if g is not None and not done[g]:
            return (1 + g) * 2 ** n + code
        return code


def encode_order_state(phase: int, placed: Sequence[bool], targets: Sequence[int]) -> int:
    """``s = (phase·3ⁿ + Σ_i 3^i·T_i)·2ⁿ + Σ_i 2^i·P_i`` (:class:`OrderStatus`), ``n = len(placed)``."""
    n = len(placed)
    if len(targets) != n or not 0 <= phase <= 2 * n or not all(0 <= int(x) < len(REGIONS) for x in targets):
        raise ValueError(f"need phase in [0, {2 * n}] and {n} targets in [0, {len(REGIONS)}), got {phase!r}, "
                         f"{targets!r}")
    t = sum(int(x) * 3 ** i for i, x in enumerate(targets))
    code = sum(2 ** i for i, p in enumerate(placed) if p)
    return (int(phase) * 3 ** n + t) * 2 ** n + code


def decode_order_state(s: int, n: int) -> tuple[int, np.ndarray, tuple[int, ...]]:
    """``(phase, placed bool[n], targets)`` of :class:`OrderStatus`'s index ``s`` for ``n`` dishes."""
    total = (2 * n + 1) * 3 ** n * 2 ** n
    if isinstance(s, (bool, np.bool_)) or not isinstance(s, (int, np.integer)) or not 0 <= s < total:
        raise ValueError(f"state must be an integer in [0, {total}) for {n} dishes, got {s!r}")
    code, rest = int(s) % 2 ** n, int(s) // 2 ** n
    t, phase = rest % 3 ** n, rest // 3 ** n
    placed = (code >> np.arange(n)) & 1 == 1
    targets = tuple(int(t // 3 ** i) % 3 for i in range(n))
    return phase, placed, targets


class OrderStatus:
    """Abstraction ``s = (phase·3ⁿ + Σ_i 3^i·T_i)·2ⁿ + Σ_i 2^i·P_i``: put away, this episode's targets, hands.

    ``P_i``: dish ``i`` in its target and not held; ``T_i`` its target region's index in
    :data:`~worlds.kitchen_tasks.REGIONS` (read from the observation); ``phase`` 0 with the
    hands free and no unplaced dish graspable, ``1 + i`` while unplaced dish ``i`` is
    graspable, ``1 + n + i`` while holding dish ``i``: ``(2n + 1)·3ⁿ·2ⁿ`` states.  The
    rules are a function of ``(P, T)`` and the ranks (:meth:`~worlds.kitchen_tasks.KitchenTask.violation`;
    the doorway is clear once the largest dish is put away), so two target draws that need
    different orders are different states; :class:`PlacedStatus` merges them.
    """

    def __init__(self, view: TaskView):
        if not view.gripper:
            raise ValueError("OrderStatus needs a kitchen with gripper=True")
        self.view = view
        n = self.n_dishes = view.n_blocks
        self.n_states = (2 * n + 1) * 3 ** n * 2 ** n
        self.observation_space = spaces.Discrete(self.n_states)

    def encode(self, phase: int, placed: Sequence[bool], targets: Sequence[int]) -> int:
        """The index of ``(phase, placed, targets)`` (:func:`encode_order_state`)."""
        if len(placed) != self.n_dishes:
            raise ValueError(f"need {self.n_dishes} placed flags, got {placed!r}")
        return encode_order_state(phase, placed, targets)

    def decode(self, s: int) -> tuple[int, np.ndarray, tuple[int, ...]]:
        """:func:`decode_order_state` for this abstraction's number of dishes."""
        return decode_order_state(s, self.n_dishes)

    def __call__(self, obs) -> int:
        v, n = self.view, self.n_dishes
        placed = v.done(obs)
        h = v.held(obs)
        if h is not None:
            placed[h] = False
            phase = 1 + n + h
        else:
            g = v.graspable(obs)
            phase = 1 + g if g is not None and not placed[g] else 0
        return self.encode(phase, placed, v.regions(obs))


def order_world(n_dishes: int = 4, difficulty: int = 1, task_seed: int = 0, gripper: bool = True,
                **kwargs: Any) -> KitchenOrderEnv | HeldBlock:
    """The task's world for the options: with the gripper wrapped in :class:`~skillworks.tasks.kitchen.options.HeldBlock`."""
    env = KitchenOrderEnv(n_dishes, difficulty, task_seed, gripper=gripper, **kwargs)
    return HeldBlock(env) if gripper else env


def order_options(world: gym.Env, skills: Mapping[str, BlockSkill], view: TaskView | None = None) -> list[Option]:
    """The kitchen's per-block options (:func:`skillworks.tasks.kitchen.options.kitchen_options`) on a :class:`TaskView`,
    their skills wrapped in :class:`StackedSkill`."""
    view = view or TaskView(world)
    return kitchen_options(world, {k: StackedSkill(s, view) for k, s in skills.items()}, view)


def order_high_level_env(skills: Mapping[str, BlockSkill], n_dishes: int = 4, difficulty: int = 1,
                         task_seed: int = 0, gamma: float = 0.99, status: str = "order",
                         **kwargs: Any) -> tuple[OptionsEnv, OrderStatus | PlacedStatus | BlockStatus]:
    """The SMDP over the per-block options of the task (gripper), observed through :class:`OrderStatus`
    (``status="order"``), :class:`PlacedStatus` (``"placed"``) or the kitchen's
    :class:`~skillworks.tasks.kitchen.options.BlockStatus` (``"block"``)."""
    kinds = {"order": OrderStatus, "placed": PlacedStatus, "block": BlockStatus}
    if status not in kinds:
        raise ValueError(f"status must be one of {sorted(kinds)}, got {status!r}")
    world = order_world(n_dishes, difficulty, task_seed, **kwargs)
    view = TaskView(world)
    abstraction = kinds[status](view)
    return OptionsEnv(world, order_options(world, skills, view), gamma=gamma, observation=abstraction), abstraction


def rank_policy(env: OptionsEnv, rank: tuple[int, ...]) -> Callable[[Any, np.ndarray], int]:
    """``choose(obs, mask)`` for :func:`options.smdp.run_decisions`: the allowed option of the largest unplaced dish.

    Only the mask is read: a placed dish has no allowed option, so the first dish (largest
    first) with an allowed option is the largest unplaced one; its place, carry, grasp or
    approach, in that order of preference.
    """
    names = env.option_names
    order = sorted(range(len(rank)), key=rank.__getitem__)

    def choose(obs: Any, mask: np.ndarray) -> int:
        for dish in order:
            o = dish_option(names, mask, dish)
            if o is not None:
                return o
        raise ValueError("no option of any dish may start here")

    return choose


def dish_option(names: Sequence[str], mask: np.ndarray, dish: int) -> int | None:
    """The allowed option of ``dish`` (its place, carry, grasp or approach, in that order), or ``None``."""
    for kind in KINDS:
        name = f"{kind} block {dish}"
        if name in names and mask[names.index(name)]:
            return names.index(name)
    return None


def _check_targets(task: KitchenTask, targets: Sequence[int]) -> tuple[int, ...]:
    t = tuple(int(x) for x in targets)
    if len(t) != task.n_dishes or not all(0 <= x < len(REGIONS) for x in t):
        raise ValueError(f"targets must be {task.n_dishes} region indices in [0, {len(REGIONS)}), got {targets!r}")
    return t


def order_plan(task: KitchenTask, targets: Sequence[int], gamma: float = 0.99) -> tuple[np.ndarray, np.ndarray]:
    """Value iteration on the dish-level abstract SMDP of ``task`` for one target draw.

    States are the placed sets ``P`` (index ``Σ 2^i P_i``); action ``j ∉ P`` puts dish
    ``j`` away: a broken rule (:meth:`~worlds.kitchen_tasks.KitchenTask.violation`, the
    doorway clear once the largest dish is away) ends the episode with 0, else ``P → P ∪ {j}``,
    reward 1 when that is every dish.  Bellman backups
    ``V(P) = max_j [ok_j(P)]·(1 if P ∪ {j} is all else γ·V(P ∪ {j}))`` are swept over all
    ``2ⁿ`` states until no value changes (at most ``n + 1`` sweeps: the graph is acyclic).
    Returns ``(V float[2ⁿ], policy int[2ⁿ])``, the greedy dish per state (lowest index
    among ties; ``-1`` where no dish may go or all are away).
    """
    t = _check_targets(task, targets)
    n = task.n_dishes
    full = 2 ** n - 1
    ok = np.zeros((2 ** n, n), dtype=bool)
    for code in range(2 ** n):
        placed = (code >> np.arange(n)) & 1 == 1
        blocker_away = task.blocker is None or bool(placed[task.blocker])
        for j in np.flatnonzero(~placed):
            clear = blocker_away or j == task.blocker
            ok[code, j] = task.violation(int(j), t, placed, clear) is None
    nxt = np.arange(2 ** n)[:, None] | (1 << np.arange(n))[None, :]
    v = np.zeros(2 ** n)
    for _ in range(n + 2):
        q = np.where(ok, np.where(nxt == full, 1.0, gamma * v[nxt]), 0.0)
        new = q.max(axis=1)
        new[full] = 0.0
        if np.array_equal(new, v):
            break
        v = new
    q = np.where(ok, np.where(nxt == full, 1.0, gamma * v[nxt]), -1.0)
    policy = np.where(q.max(axis=1) > 0, q.argmax(axis=1), -1)
    policy[full] = -1
    return v, policy


def plan_policy(env: OptionsEnv, task: KitchenTask) -> Callable[[Any, np.ndarray], int]:
    """``choose(obs, mask)``: the greedy policy of :func:`order_plan` for this episode's targets (read from
    :class:`OrderStatus`'s state ``obs``), run by the dish's allowed option (:func:`dish_option`)."""
    names = env.option_names
    plans: dict[tuple[int, ...], np.ndarray] = {}

    def choose(obs: Any, mask: np.ndarray) -> int:
        phase, placed, targets = decode_order_state(obs, task.n_dishes)
        if phase > task.n_dishes:
            dish = phase - 1 - task.n_dishes
        else:
            if targets not in plans:
                plans[targets] = order_plan(task, targets)[1]
            dish = int(plans[targets][int(placed @ (2 ** np.arange(task.n_dishes)))])
        o = None if dish < 0 else dish_option(names, mask, dish)
        return int(np.flatnonzero(mask)[0]) if o is None else o

    return choose
