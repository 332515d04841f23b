"""The kitchen tasks of :mod:`worlds.kitchen_tasks` seen by options: targets read from the observation, the SMDP.

The per-block options (Sutton, Precup & Singh 1999, "Between MDPs and semi-MDPs: a
framework for temporal abstraction in reinforcement learning") of
:func:`options.kitchen.kitchen_options` apply unchanged:
their skills read each dish's target centre from the observation, and their
initiation and termination sets read "dish ``i`` in its target" from
:class:`TaskView`, which decodes this episode's target region of every dish from
that centre (the kitchen's :class:`~options.kitchen.KitchenView` fixes the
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
:class:`RankPosterior` learns the hidden ranks as a relation — a posterior over the
rank orders (and difficulties) given every placement's outcome — and acts by
posterior sampling, so what one placement teaches holds for every target draw.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from typing import Any
from collections.abc import Callable

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from worlds import geometry
from worlds.kitchen import obs_layout
from worlds.kitchen_tasks import DIFFICULTIES, REGIONS, SHELF, KitchenOrderEnv, KitchenTask, draw_targets

from .core import checkpoint
from .env import OptionsEnv
from .kitchen import BlockSkill, BlockStatus, HeldBlock, KitchenView, kitchen_options
from .option import Option
from .core.protocol import check_mask
from .smdp import OptionLearner
from .core.transition import Transition

__all__ = ["TaskView", "StackedSkill", "PlacedStatus", "OrderStatus", "encode_order_state", "decode_order_state",
           "order_world", "order_options", "order_high_level_env", "dish_option", "rank_policy", "order_plan", "plan_policy",
           "RankPosterior", "OrderModel", "order_model_env"]

KINDS = ("place", "carry", "grasp", "approach")
"""The per-dish option kinds, in the order a policy that picked a dish prefers them."""


class TaskView(KitchenView):
    """:class:`~options.kitchen.KitchenView` whose "in its target" reads each dish's target from the observation.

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
    ``(2n + 1)·2ⁿ`` states.  Unlike :class:`~options.kitchen.BlockStatus` it does not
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
    """The task's world for the options: with the gripper wrapped in :class:`~options.kitchen.HeldBlock`."""
    env = KitchenOrderEnv(n_dishes, difficulty, task_seed, gripper=gripper, **kwargs)
    return HeldBlock(env) if gripper else env


def order_options(world: gym.Env, skills: Mapping[str, BlockSkill], view: TaskView | None = None) -> list[Option]:
    """The kitchen's per-block options (:func:`options.kitchen.kitchen_options`) on a :class:`TaskView`,
    their skills wrapped in :class:`StackedSkill`."""
    view = view or TaskView(world)
    return kitchen_options(world, {k: StackedSkill(s, view) for k, s in skills.items()}, view)


def order_high_level_env(skills: Mapping[str, BlockSkill], n_dishes: int = 4, difficulty: int = 1,
                         task_seed: int = 0, gamma: float = 0.99, status: str = "order",
                         **kwargs: Any) -> tuple[OptionsEnv, OrderStatus | PlacedStatus | BlockStatus]:
    """The SMDP over the per-block options of the task (gripper), observed through :class:`OrderStatus`
    (``status="order"``), :class:`PlacedStatus` (``"placed"``) or the kitchen's
    :class:`~options.kitchen.BlockStatus` (``"block"``)."""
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


class RankPosterior(OptionLearner):
    """Learns the hidden ranks as a relation: a posterior over rank orders and difficulties, posterior sampling.

    Hypotheses ``h = (rank, d)``: every permutation of the ``n`` dishes × every difficulty
    in ``difficulties``, under the rules of :meth:`~worlds.kitchen_tasks.KitchenTask.violation`
    (the doorway clear once the largest dish is away).  Each placement seen on the
    :class:`OrderStatus` states — the dishes ``N`` put away in one option from the placed
    set ``P`` with targets ``T``, and whether a rule ended the episode there (terminated
    with no reward) — multiplies the weight of ``h`` by ``1 − ε`` if ``h`` predicts that
    outcome (a violation iff some ``j ∈ N`` breaks a rule), else by ``ε`` (``noise``: a
    skill may knock a dish into its target).  So one outcome informs every target draw.

    Learning acts by posterior sampling (Strens 2000, "A Bayesian framework for
    reinforcement learning"; Osband, Russo & Van Roy 2013, "(More) efficient
    reinforcement learning via posterior sampling"): one ``h`` drawn per episode, and
    with the hands free the dish chosen is one that ``h`` allows now (every rule-abiding
    placement keeps success reachable: the rest can go largest first), preferring the
    graspable dish, then the highest posterior probability ``P(ok_j)``.  ``predict``
    (deterministic) takes the dish of highest ``P(ok_j) = Σ_h w_h [h allows j]``, the
    graspable one among ties, then the lowest index.  While a dish is held its own option
    runs (the masks allow nothing else).
    """

    kind = "learner.kitchen_rank_posterior"
    version = 1

    def __init__(self, n_dishes: int, option_names: Sequence[str], noise: float = 0.05,
                 difficulties: Sequence[int] = DIFFICULTIES, seed: int | None = None):
        if isinstance(n_dishes, bool) or not isinstance(n_dishes, (int, np.integer)) or not 1 <= n_dishes <= 7:
            raise ValueError(f"n_dishes must be an integer in [1, 7], got {n_dishes!r}")
        if not 0.0 < float(noise) < 0.5:
            raise ValueError(f"noise must lie in (0, 0.5), got {noise!r}")
        diffs = tuple(int(d) for d in difficulties)
        if not diffs or len(set(diffs)) != len(diffs) or not set(diffs) <= set(DIFFICULTIES):
            raise ValueError(f"difficulties must be distinct values of {DIFFICULTIES}, got {difficulties!r}")
        names = [str(x) for x in option_names]
        self.slots = np.full((len(KINDS), int(n_dishes)), -1)
        for i, name in enumerate(names):
            parts = name.split()
            if len(parts) == 3 and parts[0] in KINDS and parts[1] == "block" and parts[2].isdigit() and \
                    int(parts[2]) < n_dishes:
                self.slots[KINDS.index(parts[0]), int(parts[2])] = i
        if (self.slots < 0).any():
            raise ValueError(f"option_names must hold '<kind> block <i>' for every kind of {KINDS} and dish "
                             f"i < {n_dishes}, got {names!r}")
        self._init_protocol(seed)
        self.n, self.names, self.noise, self.difficulties = int(n_dishes), names, float(noise), diffs
        perms = np.array(list(itertools.permutations(range(self.n))), dtype=int)
        self.ranks = np.tile(perms, (len(diffs), 1))                         # (H, n)
        self.levels = np.repeat(np.array(diffs), len(perms))                 # (H,)
        self.larger = self.ranks[:, :, None] < self.ranks[:, None, :]        # (H, i, j): rank_i < rank_j
        self.blocker = self.ranks.argmin(axis=1)
        self.log_w = np.zeros(len(self.ranks))
        self.sample = 0

    @property
    def n_options(self) -> int:
        return len(self.names)

    @property
    def n_hypotheses(self) -> int:
        return len(self.ranks)

    def posterior(self) -> np.ndarray:
        """``w_h``, the normalised posterior weights of the hypotheses (:attr:`ranks`, :attr:`levels`)."""
        w = np.exp(self.log_w - self.log_w.max())
        return w / w.sum()

    def violations(self, placed: np.ndarray, targets: Sequence[int]) -> np.ndarray:
        """``bool[H, n]``: hypothesis ``h`` says putting dish ``j`` away now breaks a rule."""
        t = np.asarray(targets)
        same = t[:, None] == t[None, :]
        prec = self.larger & (same[None] | (self.levels == 2)[:, None, None])
        order = (prec & ~placed[None, :, None]).any(axis=1)
        away = placed[self.blocker]
        j = np.arange(self.n)
        blocked = ((self.levels >= 1) & ~away)[:, None] & (t == SHELF)[None, :] & (j[None] != self.blocker[:, None])
        return order | blocked

    def _choose(self, obs: Any, mask: np.ndarray | None, sampled: bool) -> int:
        mask = np.ones(self.n_options, bool) if mask is None else check_mask(mask, self.n_options)
        allowed = np.flatnonzero(mask)
        if len(allowed) == 0:
            raise ValueError("no option may start in this state (the initiation mask is all False)")
        phase, placed, targets = decode_order_state(obs, self.n)
        if phase > self.n:
            dish = phase - 1 - self.n
            o = dish_option(self.names, mask, dish)
            return int(allowed[0]) if o is None else o
        options = np.where(mask[self.slots[KINDS.index("grasp")]], self.slots[KINDS.index("grasp")],
                           np.where(mask[self.slots[KINDS.index("approach")]], self.slots[KINDS.index("approach")],
                                    -1))
        free = np.flatnonzero(options >= 0)
        if len(free) == 0:
            return int(allowed[0])
        return int(options[self.best_dish(placed, targets, free, phase - 1, sampled)])

    def best_dish(self, placed: np.ndarray, targets: Sequence[int], candidates: Sequence[int],
                  graspable: int = -1, sampled: bool = False) -> int:
        """The dish to put away next among ``candidates`` (class docstring): highest ``P(ok_j)``, the
        ``graspable`` dish first among ties, then the lowest index; ``sampled``: among those the
        current sample allows first."""
        free = np.asarray(candidates, dtype=int)
        bad = self.violations(np.asarray(placed, dtype=bool), targets)
        key = self.posterior() @ ~bad[:, free] + 1e-9 * (free == graspable)   # P(ok_j), graspable first
        if sampled:
            ok = ~bad[self.sample, free]
            key = key + 2.0 * ok + 1.0 * (ok & (free == graspable))
        return int(free[int(np.argmax(key))])

    def begin_episode(self) -> None:
        """Draw this episode's hypothesis from the posterior."""
        self.sample = int(self.rng.choice(self.n_hypotheses, p=self.posterior()))

    def act(self, obs: Any, mask: np.ndarray | None = None) -> int:
        return self._choose(obs, mask, sampled=True)

    def _predict(self, observation: Any, state: Any, deterministic: bool,
                 mask: np.ndarray | None) -> tuple[int, None]:
        """``(option, None)``: the posterior's best dish (class docstring), or with ``deterministic=False``
        the current sample's."""
        return self._choose(observation, mask, sampled=not deterministic), None

    def greedy(self, obs: Any, mask: np.ndarray | None = None) -> int:
        """:meth:`predict`'s option, for :func:`options.smdp.run_decisions`."""
        return self._choose(obs, mask, sampled=False)

    def update(self, t: Transition) -> None:
        """Weigh every hypothesis by its prediction of the placements in ``t`` (class docstring)."""
        _, before, targets = decode_order_state(t.obs, self.n)
        _, after, _ = decode_order_state(t.next_obs, self.n)
        new = after & ~before
        if not new.any():
            return
        broke = bool(t.terminated) and not t.reward > 0
        predicted = self.violations(before, targets)[:, new].any(axis=1)
        self.log_w += np.where(predicted == broke, math.log1p(-self.noise), math.log(self.noise))
        self.log_w -= self.log_w.max()

    def observe(self, t: Transition, next_mask: np.ndarray, done: bool, trace: Sequence[Transition]) -> int | None:
        self.update(t)
        return None if done else self.act(t.next_obs, next_mask)

    def _get_state(self) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        return ({"n_dishes": self.n, "option_names": self.names, "noise": self.noise,
                 "difficulties": list(self.difficulties), "sample": self.sample}, {"log_w": self.log_w})

    @classmethod
    def _from_state(cls, config: dict[str, Any], arrays: dict[str, np.ndarray], **code: Any) -> RankPosterior:
        cfg = dict(config)
        sample = cfg.pop("sample")
        n = checkpoint.size(cfg, "n_dishes", limit=7)
        cfg["n_dishes"] = n
        learner = cls(**cfg)
        learner.log_w = checkpoint.table(arrays, "log_w", (learner.n_hypotheses,))
        if isinstance(sample, bool) or not isinstance(sample, int) or not 0 <= sample < learner.n_hypotheses:
            raise checkpoint.CheckpointError(f"sample must be a hypothesis index, got {sample!r:.60}")
        learner.sample = int(sample)
        return learner



class OrderModel(gym.Env):
    """The rule model of a task as a world without physics: each per-dish option takes one step.

    Observation ``[s, c]``: ``s`` the :class:`OrderStatus` index (phase, put away, targets),
    ``c = 1`` while the held dish is over its target.  Action ``4·i + k`` runs kind ``k`` of
    :data:`KINDS`' order ``approach, grasp, carry, place`` on dish ``i``: approach makes it
    graspable, grasp holds it, carry brings it over its target, place puts it away — a broken
    rule (:meth:`~worlds.kitchen_tasks.KitchenTask.violation`, the doorway clear once the
    largest dish is away) ends the episode with 0 and ``is_success`` false, the last dish with
    1 and ``is_success`` true; an action that cannot start changes nothing.  Targets are drawn
    by :func:`~worlds.kitchen_tasks.draw_targets` at every reset; truncated after
    ``max_episode_steps`` (default ``8·n``).  :func:`order_model_env` puts the options on it.
    """

    ORDER = ("approach", "grasp", "carry", "place")

    def __init__(self, task: KitchenTask, max_episode_steps: int | None = None):
        if not isinstance(task, KitchenTask):
            raise TypeError(f"task must be a worlds.kitchen_tasks.KitchenTask, got {type(task).__name__}")
        self.task, n = task, task.n_dishes
        self.max_episode_steps = 8 * n if max_episode_steps is None else int(max_episode_steps)
        if self.max_episode_steps < 1:
            raise ValueError(f"max_episode_steps must be a positive integer, got {max_episode_steps!r}")
        self.n_states = (2 * n + 1) * 3 ** n * 2 ** n
        self.observation_space = spaces.MultiDiscrete([self.n_states, 2])
        self.action_space = spaces.Discrete(4 * n)

    def _obs(self) -> np.ndarray:
        return np.array([encode_order_state(self.phase, self.placed, self.targets), int(self.over)], dtype=np.int64)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self.targets = draw_targets(self.task.n_dishes, self.np_random)
        self.placed = np.zeros(self.task.n_dishes, dtype=bool)
        self.phase, self.over, self.steps = 0, False, 0
        return self._obs(), {"is_success": False}

    def step(self, action):
        n, (dish, kind) = self.task.n_dishes, divmod(int(action), 4)
        name, reward, terminated, success = self.ORDER[kind], 0.0, False, False
        held = self.phase - 1 - n if self.phase > n else None
        if name == "approach" and held is None and not self.placed[dish]:
            self.phase = 1 + dish
        elif name == "grasp" and self.phase == 1 + dish:
            self.phase = 1 + n + dish
        elif name == "carry" and held == dish:
            self.over = True
        elif name == "place" and held == dish and self.over:
            blocker = self.task.blocker
            clear = blocker is None or bool(self.placed[blocker]) or dish == blocker
            terminated = self.task.violation(dish, self.targets, self.placed, clear) is not None
            self.placed[dish], self.phase, self.over = True, 0, False
            if not terminated and self.placed.all():
                reward, terminated, success = 1.0, True, True
        self.steps += 1
        truncated = not terminated and self.steps >= self.max_episode_steps
        return self._obs(), reward, terminated, truncated, {"is_success": success}


class _ModelIndex:
    """The :class:`OrderStatus` index of an :class:`OrderModel` observation."""

    def __init__(self, n_states: int):
        self.observation_space = spaces.Discrete(n_states)

    def __call__(self, obs) -> int:
        return int(obs[0])


def _model_option(n: int, dish: int, kind: str) -> Option:
    action = 4 * dish + OrderModel.ORDER.index(kind)

    def can_start(obs) -> bool:
        phase, placed, _ = decode_order_state(int(obs[0]), n)
        return {"approach": phase <= n and phase != 1 + dish and not placed[dish], "grasp": phase == 1 + dish,
                "carry": phase == 1 + n + dish and not obs[1], "place": phase == 1 + n + dish and bool(obs[1])}[kind]

    return Option(f"{kind} block {dish}", lambda obs: action, can_start, lambda obs: 1.0)


def order_model_env(task: KitchenTask, gamma: float = 0.99, max_episode_steps: int | None = None) -> OptionsEnv:
    """The :class:`OptionsEnv` of the per-dish options on :class:`OrderModel`, observed as :class:`OrderStatus`
    indices: the options' names and the states of :func:`order_high_level_env`, without the skills."""
    world = OrderModel(task, max_episode_steps)
    options = [_model_option(task.n_dishes, i, kind) for i in range(task.n_dishes) for kind in OrderModel.ORDER]
    return OptionsEnv(world, options, gamma=gamma, observation=_ModelIndex(world.n_states))
