"""Intra-option learning and learned option models (Sutton, Precup & Singh 1999, §§3–4).

Every learner here works on Markov options over integer states whose policy can be
queried for ``π_o(a|s)`` (:meth:`options.option.Option.action_probabilities`: tabular
and primitive options, options built with ``probabilities=``, …) and consumes the one
transition type (:mod:`options.core.transition`).

**Intra-option Q-learning.**  After every *primitive* step ``(s, a, r, s', d)``
(``d = γ``, or 0 if the episode terminated) taken by *any* behaviour — random
primitive actions, another option, a human — every option ``o`` whose policy
is consistent with ``a`` in ``s`` is updated, whether or not it was running:

    U(s', o)  = (1 − β_o(s')) Q(s', o) + β_o(s') max_{o' ∈ O(s')} Q(s', o')
    Q(s, o)  ← Q(s, o) + α w_o [ r + d · U(s', o) − Q(s, o) ]

Consistency and the weight ``w_o``:

* deterministic option (``pi`` an action table): ``w_o = 1`` if ``π_o(s) = a``, else no update —
  exactly the paper's rule;
* stochastic option: ``w_o = π_o(a|s) / μ(a|s)`` when the behaviour probability
  ``μ(a|s)`` is given (importance sampling; every option with ``π_o(a|s) > 0`` is
  updated), otherwise ``w_o = π_o(a|s)``, which has the right fixed point when
  ``μ(·|s)`` is uniform over actions (e.g. random behaviour) — the expected update
  is then proportional to ``Σ_a π_o(a|s) δ_a``.  ``α w_o`` is clipped at 1.

``O(s')`` is the initiation mask; with no option available in ``s'`` the max is 0.
The fixed point is ``Q_O*(s, o) = r_o(s) + Σ_{s'} p_o(s, s') V_O*(s')`` for every
``s ∈ I_o`` — the values SMDP value iteration computes from the exact option models
(:func:`options.models.option_models`, :meth:`~options.models.OptionModels.q_values`).

**Intra-option model learning.**  From the same primitive steps, for every consistent option:

    r̂_o(s)     ← r̂_o(s)     + α w_o [ r + d (1 − β_o(s')) r̂_o(s') − r̂_o(s) ]
    p̂_o(s, ·)  ← p̂_o(s, ·)  + α w_o [ d (1 − β_o(s')) p̂_o(s', ·) + d β_o(s') e_{s'} − p̂_o(s, ·) ]

(a terminated step has ``d = 0``: the terminal state has value 0 and no column).

**SMDP model learning** from executed option transitions ``(s, o, R, s', γ^k)``:

    r̂_o(s)    ← r̂_o(s)    + α [ R − r̂_o(s) ]
    p̂_o(s, ·) ← p̂_o(s, ·) + α [ γ^k e_{s'} − p̂_o(s, ·) ]        (γ^k = 0 if the episode terminated)

With the default ``α = 1/n(s, o)`` these are sample averages, so they converge to
the exact models.  Both model learners return :class:`~options.models.OptionModels`,
which :func:`options.models.smdp_value_iteration` plans with (:meth:`plan`).

Step sizes: ``α_n = alpha · n(s, o)^(−power)`` with ``n`` the number of updates of
``(s, o)`` so far (``power = 0``: constant ``alpha``; ``power ∈ (1/2, 1]`` satisfies
the Robbins–Monro conditions; ``alpha = 1, power = 1`` is the sample average).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from tqdm.auto import tqdm

from worlds.validation import LIMITS, check_table, declare, declare_fields, integer, optional, real

from .core import checkpoint
from .learners import EpsilonGreedy, greedy
from .models import OptionModels, smdp_value_iteration
from .option import Option, TabularOption
from .smdp import OptionLearner
from .core.transition import Transition

__all__ = [
    "StepSize",
    "IntraOptionQLearning",
    "IntraOptionModelLearner",
    "SMDPModelLearner",
    "option_tables",
    "random_behaviour",
    "RandomBehaviour",
]


@declare_fields(alpha=real(gt=0, le=1), power=real(ge=0, le=1))
@dataclass(frozen=True)
class StepSize:
    """``α_n = alpha · n^(−power)`` for the ``n``-th update of an entry (``n ≥ 1``)."""

    alpha: float = 0.1
    power: float = 0.0

    def __call__(self, n: np.ndarray) -> np.ndarray:
        if self.power == 0.0:
            return np.full(np.shape(n), self.alpha)
        return self.alpha * np.asarray(n, float) ** (-self.power)


@dataclass(frozen=True)
class _Tables:
    """Per-(state, action) lists of consistent options and their policy probabilities."""

    probs: np.ndarray          # π_o(a|s), [n_options, n_states, n_actions]
    beta: np.ndarray           # β_o(s), [n_states, n_options]
    init: np.ndarray           # s ∈ I_o, [n_states, n_options]
    consistent: list           # consistent[s][a] = int array of options
    weights: list              # weights[s][a] = π_o(a|s) of those options
    deterministic: np.ndarray  # bool [n_options]


def option_tables(options: Sequence[Option], n_actions: int, n_states: int | None = None) -> _Tables:
    """Arrays the intra-option learners index: ``π_o(a|s)``, ``β``, ``I`` and consistency lists.

    :class:`~options.option.TabularOption` s give their tables; any other option is
    queried state by state (``initiation``, ``termination``, ``action_probabilities``)
    over ``range(n_states)``, which must then be given.
    """
    if not options:
        raise ValueError("no options given")
    for o in options:
        if not isinstance(o, Option):
            raise TypeError(f"options must be options.Option objects, got a {type(o).__name__}")
        if o.time_limit is not None and o.time_limit > 1:
            raise ValueError(f"option {o.name!r} has a time limit: intra-option learning needs Markov options")
    sizes = {o.n_states for o in options if isinstance(o, TabularOption)}
    if n_states is None:
        if not sizes:
            raise ValueError("n_states is needed for options that are not TabularOptions")
        n_states = sizes.pop() if len(sizes) == 1 else None
    if n_states is None or any(o.n_states != n_states for o in options if isinstance(o, TabularOption)):
        raise ValueError(f"options of different numbers of states: {[getattr(o, 'n_states', None) for o in options]}")
    n = int(n_states)
    probs = np.stack([o.action_probs(n_actions) if isinstance(o, TabularOption)
                      else np.stack([o.action_probabilities(s, n_actions) for s in range(n)]) for o in options])
    if probs.shape[2] != n_actions:
        raise ValueError(f"options have {probs.shape[2]} actions, expected {n_actions}")
    beta = np.stack([np.ones(n) if o.time_limit == 1 else o.beta if isinstance(o, TabularOption)
                     else np.array([o.termination(s) for s in range(n)], float) for o in options]).T.copy()
    init = np.stack([o.init if isinstance(o, TabularOption) else np.array([o.initiation(s) for s in range(n)], bool)
                     for o in options]).T.copy()
    consistent, weights = [], []
    for s in range(n):
        cs, ws = [], []
        for a in range(n_actions):
            idx = np.flatnonzero(probs[:, s, a] > 0)
            cs.append(idx)
            ws.append(probs[idx, s, a])
        consistent.append(cs)
        weights.append(ws)
    det = np.all((probs == 0.0) | (probs == 1.0), axis=(1, 2))
    return _Tables(probs, beta, init, consistent, weights, det)


class RandomBehaviour:
    """Uniformly random primitive actions, ``μ(a|s) = 1 / n_actions``; draws them in blocks from ``rng``."""

    @declare(n_actions=integer(ge=1, le=LIMITS["size"]), block=integer(ge=1, le=LIMITS["size"]))
    def __init__(self, n_actions: int, block: int = 4096):
        self.n_actions = n_actions
        self.probability = 1.0 / self.n_actions
        self._block = block
        self._buffer: list[int] = []
        self._rng: np.random.Generator | None = None

    def __call__(self, obs: Any, rng: np.random.Generator) -> int:
        if rng is not self._rng or not self._buffer:
            self._rng = rng
            self._buffer = rng.integers(self.n_actions, size=self._block).tolist()[::-1]
        return self._buffer.pop()


def random_behaviour(n_actions: int) -> RandomBehaviour:
    """Uniformly random primitive actions (a fresh :class:`RandomBehaviour`)."""
    return RandomBehaviour(n_actions)


class _IntraBase:
    """Shared pieces of the learners fed primitive steps: tables, step sizes, a behaviour loop.

    Subclasses create ``self.rng`` (the generator of the behaviour and of selection) before calling it.
    """

    def __init__(self, options: Sequence[Option], n_actions: int, step_size: StepSize,
                 n_states: int | None = None):
        self.options = list(options)
        self.n_actions = int(n_actions)
        self.tables = option_tables(self.options, self.n_actions, n_states)
        self.n_states = self.tables.beta.shape[0]
        self.step_size = step_size
        self.counts = np.zeros((self.n_states, self.n_options))
        self._available = [np.flatnonzero(row) for row in self.tables.init]
        self._constant = None if step_size.power else \
            [[np.minimum(step_size.alpha * w, 1.0) for w in ws] for ws in self.tables.weights]

    @property
    def n_options(self) -> int:
        """Number of options learnt about."""
        return len(self.options)

    def _consistent(self, s: int, a: int, behaviour_prob: float | None) -> tuple[np.ndarray, np.ndarray]:
        """``(options, α w_o)`` updated by a step taking ``a`` in ``s`` (counts advanced)."""
        idx = self.tables.consistent[s][a]
        if len(idx) == 0:
            return idx, idx
        self.counts[s, idx] += 1
        if behaviour_prob is None and self._constant is not None:
            return idx, self._constant[s][a]
        w = self.tables.weights[s][a]
        if behaviour_prob is not None:
            if not behaviour_prob > 0:
                raise ValueError(f"behaviour probability of action {a} in state {s} must be > 0, got {behaviour_prob}")
            w = w / behaviour_prob
        return idx, np.minimum(self.step_size(self.counts[s, idx]) * w, 1.0)

    def _check_step(self, t: Transition) -> tuple[int, int]:
        if t.k != 1:
            raise ValueError(f"intra-option learning consumes primitive steps; got a transition of k = {t.k} "
                             "steps (feed the option's trace instead)")
        s, a = t.obs, t.action
        if type(s) is not int or type(a) is not int:
            s, a = _integer(t.obs, "state"), _integer(t.action, "action")
        if not 0 <= s < self.n_states:
            raise ValueError(f"state {t.obs!r} is not an integer in [0, {self.n_states})")
        if not 0 <= a < self.n_actions:
            raise ValueError(f"action {t.action!r} is not an integer in [0, {self.n_actions})")
        return s, a

    def update(self, t: Transition, behaviour_prob: float | None = None) -> None:
        raise NotImplementedError

    def update_trace(self, trace: Sequence[Transition], behaviour_prob: float | None = None) -> None:
        """Learn from every primitive step of an execution trace (``OptionResult.trace``)."""
        for t in trace:
            self.update(t, behaviour_prob)

    def learn_from_behaviour(self, env, n_steps: int, gamma: float,
                             behaviour: Callable[[Any, np.random.Generator], int] | None = None,
                             start_states: Sequence[int] | None = None,
                             callback: Callable[[int, Any], bool | None] | None = None, callback_every: int = 1000,
                             progress_bar: bool = False, seed: int | None = None) -> Any:
        """Run ``behaviour`` on the world ``env`` for ``n_steps`` primitive steps, learning from every step.

        Off-policy learning without executing any option (default behaviour: uniformly
        random primitive actions); the options are learnt about from the steps alone.

        Episodes restart on termination or truncation, from a uniformly drawn
        ``start_states`` entry (``env.reset(options={"start": s})``) when given.
        ``callback(step, self)`` runs every ``callback_every`` steps; ``False`` stops.
        The behaviour's ``probability`` attribute, if any — a number, or ``(obs, a) -> μ(a|obs)`` —
        gives the importance weights of stochastic options.
        """
        if behaviour is None:
            behaviour = random_behaviour(self.n_actions)
        mu = getattr(behaviour, "probability", None)
        starts = None if start_states is None else np.asarray(start_states, dtype=np.int64)

        def reset(first: bool):
            kw = {"seed": seed} if first and seed is not None else {}
            if starts is not None:
                kw["options"] = {"start": int(starts[self.rng.integers(len(starts))])}
            return env.reset(**kw)[0]

        obs = reset(True)
        for step in tqdm(range(1, n_steps + 1), disable=not progress_bar, desc=type(self).__name__, leave=False):
            a = behaviour(obs, self.rng)
            nxt, r, terminated, truncated, _ = env.step(a)
            self.update(Transition.step(obs, a, r, nxt, gamma, terminated, truncated),
                        mu(obs, a) if callable(mu) else mu)
            obs = reset(False) if terminated or truncated else nxt
            if callback is not None and step % callback_every == 0 and callback(step, self) is False:
                break
        return self


@declare_fields()
@dataclass
class IntraOptionConfig:
    """Configuration of :class:`IntraOptionQLearning` (saved with its table)."""

    n_actions: int
    alpha: float = 0.1
    power: float = 0.0
    epsilon: float = 0.1
    initial: float = 0.0
    seed: int | None = None
    n_states: int | None = None


class IntraOptionQLearning(_IntraBase, OptionLearner):
    """Intra-option Q-learning over Markov options (module docstring).

    ``q[s, o]`` is the table; :meth:`update` takes one primitive step.
    :meth:`learn` (the protocol's) executes options ε-greedily on an
    :class:`~options.env.OptionsEnv` and learns from every primitive step of each
    execution (``env.trace``), so every option consistent with each step learns, not
    only the one running; :meth:`learn_from_behaviour` learns from any behaviour in the
    world without executing options.  :meth:`predict` is greedy over available options;
    ``save``/``load`` keep the table, visit counts and generator state (the options
    themselves are code: pass them again, ``load(path, options=...)``).
    """

    kind = "learner.intra_option_q"
    version = 2

    @declare(n_actions=integer(ge=1, le=LIMITS["size"]), alpha=real(gt=0), power=real(ge=0),
             seed=optional(integer(ge=0)), n_states=optional(integer(ge=1, le=LIMITS["table"])), epsilon=real(ge=0, le=1),
             initial=real())
    def __init__(self, options: Sequence[Option], n_actions: int, alpha: float = 0.1,
                 power: float = 0.0, epsilon: float = 0.1, initial: float = 0.0, seed: int | None = None,
                 n_states: int | None = None):
        self._init_protocol(seed)
        super().__init__(options, n_actions, StepSize(alpha, power), n_states)
        self.config = IntraOptionConfig(n_actions, alpha, power, epsilon, initial, seed, self.n_states)
        self.q = np.full((self.n_states, self.n_options), initial)
        self.selection = EpsilonGreedy(epsilon)

    def update(self, t: Transition, behaviour_prob: float | None = None) -> None:
        """Update every option consistent with ``t.action`` in ``t.obs`` (module docstring)."""
        s, a = self._check_step(t)
        idx, alpha = self._consistent(s, a, behaviour_prob)
        if len(idx) == 0:
            return
        q = self.q
        target = float(t.reward)
        if t.discount:
            s2 = int(t.next_obs)
            row = q[s2]
            avail = self._available[s2]
            v = float(row[avail].max()) if len(avail) else 0.0
            cont = row[idx]
            target = target + t.discount * (cont + self.tables.beta[s2, idx] * (v - cont))
        old = q[s, idx]
        q[s, idx] = old + alpha * (target - old)

    def values(self) -> np.ndarray:
        """``Q[s, o]`` with ``-inf`` where ``s ∉ I_o`` (the layout of :meth:`OptionModels.q_values`)."""
        return np.where(self.tables.init, self.q, -np.inf)

    def act(self, obs: int, mask: np.ndarray | None = None) -> int:
        """ε-greedy option among those available in ``obs``."""
        s = self._state(obs)
        return self.selection.select(self.q[s], self.tables.init[s] if mask is None else mask, self.rng)

    def _predict(self, observation: int, state: Any, deterministic: bool,
                 mask: np.ndarray | None) -> tuple[int, None]:
        """``(greedy available option, None)`` (lowest index among ties), or :meth:`act`."""
        if not deterministic:
            return self.act(observation, mask), None
        s = self._state(observation)
        return greedy(self.q[s], self.tables.init[s] if mask is None else mask), None

    def check_env(self, env: Any) -> None:
        """The env's options must be the learner's (its tables hold their policies and terminations)."""
        mine, theirs = [o.name for o in self.options], [o.name for o in env.options]
        if mine != theirs:
            raise ValueError(f"the env's options {theirs} are not the learner's {mine}")

    def observe(self, t: Transition, next_mask: np.ndarray, done: bool, trace: Sequence[Transition]) -> int | None:
        """Learn from every primitive step of the option just executed, then choose the next option."""
        self.update_trace(trace)
        return None if done else self.act(t.next_obs, next_mask)

    def _state(self, obs: Any) -> int:
        s = _integer(obs, "state")
        if not 0 <= s < self.n_states:
            raise ValueError(f"state {obs!r} is not an integer in [0, {self.n_states})")
        return s

    def _get_state(self) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        return asdict(self.config) | {"option_names": [o.name for o in self.options]}, \
            {"q": self.q, "counts": self.counts}

    @classmethod
    def _from_state(cls, config: dict[str, Any], arrays: dict[str, np.ndarray], **code: Any) -> IntraOptionQLearning:
        cfg = dict(config)
        options = code.get("options")
        if options is None:
            raise checkpoint.CheckpointError("an intra-option learner needs options= (options are code)")
        names = cfg.pop("option_names", None)
        if not isinstance(names, list) or names != [o.name for o in options]:
            raise checkpoint.CheckpointError(f"saved for options {names}, given {[o.name for o in options]}")
        learner = cls(options, **cfg)
        for key in ("q", "counts"):
            setattr(learner, key, checkpoint.table(arrays, key, getattr(learner, key).shape, kinds="fiub"))
        return learner


class IntraOptionModelLearner(_IntraBase):
    """Intra-option learning of ``r̂_o`` and ``p̂_o`` from primitive steps (module docstring)."""

    @declare(n_actions=integer(ge=1, le=LIMITS["size"]), alpha=real(gt=0), power=real(ge=0),
             seed=optional(integer(ge=0)), n_states=optional(integer(ge=1, le=LIMITS["table"])))
    def __init__(self, options: Sequence[Option], n_actions: int, alpha: float = 0.1,
                 power: float = 0.0, seed: int | None = None, n_states: int | None = None):
        self.rng = np.random.default_rng(seed)
        super().__init__(options, n_actions, StepSize(alpha, power), n_states)
        check_table(self.n_options * self.n_states, self.n_states, "IntraOptionModelLearner")  # the model M
        self.R = np.zeros((self.n_options, self.n_states))
        self.M = np.zeros((self.n_options, self.n_states, self.n_states))

    def update(self, t: Transition, behaviour_prob: float | None = None) -> None:
        s, a = self._check_step(t)
        idx, alpha = self._consistent(s, a, behaviour_prob)
        if len(idx) == 0:
            return
        r_target = np.full(len(idx), float(t.reward))
        m_target = np.zeros((len(idx), self.n_states))
        if t.discount:
            s2 = int(t.next_obs)
            b = self.tables.beta[s2, idx]
            c = t.discount * (1.0 - b)
            r_target += c * self.R[idx, s2]
            m_target += c[:, None] * self.M[idx, s2]
            m_target[:, s2] += t.discount * b
        self.R[idx, s] += alpha * (r_target - self.R[idx, s])
        self.M[idx, s] += alpha[:, None] * (m_target - self.M[idx, s])

    def models(self) -> OptionModels:
        """The learned models as :class:`OptionModels` (copies)."""
        return OptionModels(self.R.copy(), self.M.copy(), self.tables.init.T.copy(),
                            tuple(o.name for o in self.options))

    def plan(self, terminal: np.ndarray, **kwargs) -> tuple[np.ndarray, np.ndarray]:
        """``(V, Q)`` of SMDP value iteration on the learned models."""
        return _plan(self.models(), terminal, **kwargs)


class SMDPModelLearner:
    """SMDP learning of option models from executed option transitions (module docstring).

    Args:
        n_states: the number of states.
        n_options: the number of options.
        init: ``bool[n_options, n_states]`` initiation sets (for planning), default everywhere.
        alpha: the step-size scale: ``α_n = alpha · n^(−power)`` at the ``n``-th update of an entry.
        power: the step-size decay exponent; the default ``alpha = power = 1`` is the sample average.
        names: the options' names (default ``"option 0"``, ``"option 1"``, ...).
    """

    @declare(n_states=integer(ge=1, le=LIMITS["table"]), n_options=integer(ge=1, le=LIMITS["size"]),
             alpha=real(gt=0), power=real(ge=0))
    def __init__(self, n_states: int, n_options: int, init: np.ndarray | None = None,
                 alpha: float = 1.0, power: float = 1.0, names: Sequence[str] | None = None):
        check_table(n_options * n_states, n_states, "SMDPModelLearner")  # the model M
        self.step_size = StepSize(alpha, power)
        self.n_states, self.n_options = n_states, n_options
        self.init = np.ones((n_options, n_states), bool) if init is None else np.asarray(init, bool).copy()
        if self.init.shape != (n_options, n_states):
            raise ValueError(f"init has shape {self.init.shape}, expected ({n_options}, {n_states})")
        self.names = tuple(names) if names is not None else tuple(f"option {o}" for o in range(n_options))
        self.R = np.zeros((n_options, n_states))
        self.M = np.zeros((n_options, n_states, n_states))
        self.counts = np.zeros((n_options, n_states))

    @classmethod
    def for_options(cls, options: Sequence[TabularOption], **kwargs) -> SMDPModelLearner:
        """A learner sized for ``options`` with their initiation sets and names."""
        return cls(options[0].n_states, len(options), np.stack([o.init for o in options]),
                   names=[o.name for o in options], **kwargs)

    def update(self, t: Transition) -> None:
        """One executed option: ``t.action`` is the option index, ``t.discount`` its ``γ^k`` (0 if terminated)."""
        o, s = int(t.action), int(t.obs)
        if not (0 <= o < self.n_options and o == t.action):
            raise ValueError(f"option index {t.action!r} is not an integer in [0, {self.n_options})")
        if not (0 <= s < self.n_states and s == t.obs):
            raise ValueError(f"state {t.obs!r} is not an integer in [0, {self.n_states})")
        self.counts[o, s] += 1
        alpha = float(self.step_size(self.counts[o, s]))
        self.R[o, s] += alpha * (t.reward - self.R[o, s])
        self.M[o, s] *= 1.0 - alpha
        if t.discount:
            self.M[o, s, int(t.next_obs)] += alpha * t.discount

    def models(self) -> OptionModels:
        return OptionModels(self.R.copy(), self.M.copy(), self.init.copy(), self.names)

    def plan(self, terminal: np.ndarray, **kwargs) -> tuple[np.ndarray, np.ndarray]:
        """``(V, Q)`` of SMDP value iteration on the learned models."""
        return _plan(self.models(), terminal, **kwargs)


def _integer(x: Any, what: str) -> int:
    if isinstance(x, (bool, np.bool_)) or not isinstance(x, (int, np.integer)) and not (
            isinstance(x, (float, np.floating)) and float(x).is_integer()):
        raise ValueError(f"{what} {x!r} is not an integer")
    return int(x)


def _plan(models: OptionModels, terminal: np.ndarray, **kwargs) -> tuple[np.ndarray, np.ndarray]:
    V, _ = smdp_value_iteration(models, np.asarray(terminal, bool), **kwargs)
    return V, models.q_values(V)
