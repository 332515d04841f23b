"""A high level told the kitchen order tasks' rule family: :class:`RankPosterior`, and the rules as a model.

:class:`RankPosterior` holds a posterior over the family's own hypotheses (every
permutation of dish ranks × every difficulty, under
:meth:`worlds.kitchen_tasks.KitchenTask.violation`) and acts by posterior sampling.  It is
given the rule family: a strong prior, which every figure it gives names.
:class:`OrderModel` is the rule model of one task as a world without physics (each
per-dish option one step), and :func:`order_model_env` the
:class:`~options.env.OptionsEnv` over it.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from worlds.kitchen_tasks import DIFFICULTIES, SHELF, KitchenTask, draw_targets

from worlds.validation import declare, integer, optional, real

from options.core import checkpoint
from options.env import OptionsEnv
from options.option import Option
from options.core.protocol import check_mask
from options.smdp import OptionLearner
from options.core.transition import Transition

from .order import KINDS, encode_order_state, decode_order_state, dish_option
from options.core.checks import check_count

__all__ = ["RankPosterior", "OrderModel", "order_model_env"]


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

    @declare(n_dishes=integer(ge=1, le=7), noise=real(gt=0, lt=0.5), seed=optional(integer(ge=0)))
    def __init__(self, n_dishes: int, option_names: Sequence[str], noise: float = 0.05,
                 difficulties: Sequence[int] = DIFFICULTIES, seed: int | None = None):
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
        self.max_episode_steps = 8 * n if max_episode_steps is None else check_count(max_episode_steps,
                                                                                    "max_episode_steps", False)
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
