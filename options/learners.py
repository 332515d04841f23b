"""Tabular action-value learners over actions or options, and selection rules.

One update serves primitive steps and options because the transition carries
its own discount (:mod:`options.core.transition`):

* Q-learning / SMDP Q-learning (Bradtke & Duff 1995; Sutton, Precup & Singh 1999)::

      Q(s, o) ← Q(s, o) + α [ r + d · max_{o' ∈ O(s')} Q(s', o') − Q(s, o) ]

  with ``r = Σ_{i<k} γ^i r_i`` and ``d = γ^k`` (0 if the episode terminated);
* SARSA::

      Q(s, o) ← Q(s, o) + α [ r + d · Q(s', o') − Q(s, o) ]

``O(s')`` is the initiation mask: selection and the max only range over
options that may start in ``s'``.  Greedy ties are broken uniformly at random
by the learner's generator, so a run is a function of its seed alone.

The learners speak the protocol of :mod:`options.core.protocol` and learn on an
:class:`options.env.OptionsEnv` through the one decision loop of :mod:`options.smdp`;
on primitive actions, wrap the world with one-step options
(:meth:`options.option.Option.primitive`).  ``update`` is also public, for
transitions gathered elsewhere.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from worlds.validation import LIMITS, check_table, declare_fields, integer, optional, real

from .core import checkpoint
from .core.protocol import check_mask
from .smdp import OptionLearner
from .core.transition import Transition

__all__ = ["EpsilonGreedy", "Softmax", "greedy", "TabularConfig", "QLearning", "SARSA", "LinearConfig",
           "LinearQLearning"]


# ---------------------------------------------------------------- selection
@declare_fields(epsilon=real(ge=0, le=1))
@dataclass(frozen=True)
class EpsilonGreedy:
    """With probability ε a uniformly random available option, else a greedy one (random ties)."""

    epsilon: float = 0.1

    def select(self, q: np.ndarray, mask: np.ndarray | None, rng: np.random.Generator) -> int:
        if self.epsilon > 0 and rng.random() < self.epsilon:
            allowed = _allowed(q, mask)
            return int(allowed[rng.integers(len(allowed))])
        return greedy(q, mask, rng)

    def probs(self, q: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
        """Selection probabilities (ties share the greedy mass)."""
        allowed = _allowed(q, mask)
        p = np.zeros(len(q))
        p[allowed] = self.epsilon / len(allowed)
        best = allowed[q[allowed] == q[allowed].max()]
        p[best] += (1.0 - self.epsilon) / len(best)
        return p


@declare_fields(temperature=real(gt=0))
@dataclass(frozen=True)
class Softmax:
    """Boltzmann selection ``π(o|s) ∝ exp(Q(s, o) / T)`` over available options."""

    temperature: float = 1.0

    def probs(self, q: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
        allowed = _allowed(q, mask)
        z = q[allowed] / self.temperature
        e = np.exp(z - z.max())
        p = np.zeros(len(q))
        p[allowed] = e / e.sum()
        return p

    def select(self, q: np.ndarray, mask: np.ndarray | None, rng: np.random.Generator) -> int:
        p = self.probs(q, mask)
        return int(np.searchsorted(np.cumsum(p), rng.random() * p.sum(), side="right").clip(0, len(p) - 1))


def greedy(q: np.ndarray, mask: np.ndarray | None, rng: np.random.Generator | None = None) -> int:
    """``argmax`` over available entries; ties broken by ``rng`` (lowest index without one)."""
    if mask is not None:
        q = np.where(check_mask(mask, len(q)), q, -np.inf)
    top = q.max()
    if top == -np.inf and mask is not None:
        _allowed(q, mask)  # raises if nothing may start here
    best = np.flatnonzero(q == top)
    if rng is None or len(best) == 1:
        return int(best[0])
    return int(best[rng.integers(len(best))])


def _allowed(q: np.ndarray, mask: np.ndarray | None) -> np.ndarray:
    if mask is None:
        return np.arange(len(q))
    allowed = np.flatnonzero(check_mask(mask, len(q)))
    if len(allowed) == 0:
        raise ValueError("no option may start in this state (the initiation mask is all False)")
    return allowed


# ---------------------------------------------------------------- learners
@declare_fields(n_states=integer(ge=1, le=LIMITS["table"]), n_actions=integer(ge=1, le=LIMITS["size"]),
                alpha=real(gt=0), epsilon=real(ge=0, le=1), seed=optional(integer(ge=0)))
@dataclass
class TabularConfig:
    """Configuration shared by the tabular learners."""

    n_states: int
    n_actions: int
    alpha: float = 0.125
    epsilon: float = 0.1
    initial: float = 0.0
    seed: int | None = None


class _TabularQ(OptionLearner):
    """Common table, selection, ``predict`` and persistence of Q-learning and SARSA."""

    kind = "learner.tabular_q"
    version = 2

    def __init__(self, n_states: int, n_actions: int, alpha: float = 0.125, epsilon: float = 0.1,
                 initial: float = 0.0, seed: int | None = None, selection: EpsilonGreedy | Softmax | None = None):
        self.config = cfg = TabularConfig(n_states, n_actions, alpha, epsilon, initial, seed)  # checks them
        check_table(cfg.n_states, cfg.n_actions, type(self).__name__)
        self._init_protocol(cfg.seed)
        self.alpha = cfg.alpha
        self.q = np.full((cfg.n_states, cfg.n_actions), cfg.initial)
        self.selection = selection if selection is not None else EpsilonGreedy(epsilon)

    @property
    def n_options(self) -> int:
        return self.q.shape[1]

    # -- acting
    def act(self, obs: int, mask: np.ndarray | None = None) -> int:
        """Behaviour policy (ε-greedy or softmax) restricted to ``mask``."""
        return self.selection.select(self.q_values(obs), mask, self.rng)

    def _predict(self, observation: Any, state: Any, deterministic: bool,
                 mask: np.ndarray | None) -> tuple[int, None]:
        """``(greedy option, None)`` (lowest index among ties) or, with ``deterministic=False``, :meth:`act`."""
        if not deterministic:
            return self.act(observation, mask), None
        return greedy(self.q_values(observation), mask), None

    def greedy(self, obs: Any, mask: np.ndarray | None = None) -> int:
        """Greedy action, ties broken at random by the learner's generator."""
        return greedy(self.q_values(obs), mask, self.rng)

    def q_values(self, obs: Any) -> np.ndarray:
        """``Q(s, ·)``."""
        return self.q[self._index(obs)]

    def value(self, obs: Any, mask: np.ndarray | None = None) -> float:
        """``max_{o ∈ O(s)} Q(s, o)``."""
        row = self.q_values(obs)
        return float(row.max() if mask is None else np.where(check_mask(mask, len(row)), row, -np.inf).max())

    def _index(self, obs: Any) -> int:
        s = int(obs)
        if not 0 <= s < self.q.shape[0] or s != obs:
            raise ValueError(f"state {obs!r} is not an integer in [0, {self.q.shape[0]})")
        return s

    def _bootstrap(self, t: Transition, next_value: float) -> float:
        s, a = self._index(t.obs), int(t.action)
        target = t.reward + (t.discount * next_value if t.discount else 0.0)
        delta = target - self.q[s, a]
        self.q[s, a] += self.alpha * delta
        return float(delta)

    # -- persistence
    def _get_state(self) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        cfg = asdict(self.config) | {"class": type(self).__name__, "selection": _selection_config(self.selection)}
        return cfg, {"q": self.q}

    @classmethod
    def _from_state(cls, config: dict[str, Any], arrays: dict[str, np.ndarray], **code: Any) -> _TabularQ:
        cfg = dict(config)
        klass = {"QLearning": QLearning, "SARSA": SARSA}.get(cfg.pop("class", None))
        if klass is None or not issubclass(klass, cls):
            raise checkpoint.CheckpointError(f"the checkpoint holds a learner that is not a {cls.__name__}")
        shape = (checkpoint.size(cfg, "n_states"), checkpoint.size(cfg, "n_actions"))
        q = checkpoint.table(arrays, "q", shape)              # checked before the learner is built
        selection = _selection_from_config(cfg.pop("selection"))
        learner = klass(**cfg, selection=selection)
        learner.q = q
        return learner


class QLearning(_TabularQ):
    """Tabular Q-learning; fed option transitions it is SMDP Q-learning (module docstring)."""

    def update(self, t: Transition, next_mask: np.ndarray | None = None) -> float:
        """One backup; returns the TD error.  ``next_mask`` restricts the max to available options."""
        nxt = 0.0 if t.discount == 0 else self.value(t.next_obs, next_mask)
        return self._bootstrap(t, nxt)

    def observe(self, t: Transition, next_mask: np.ndarray, done: bool, trace: Sequence[Transition]) -> int | None:
        """Update toward ``max_{o'} Q(s', o')``, then choose the next option."""
        self.update(t, next_mask)
        return None if done else self.act(t.next_obs, next_mask)


class SARSA(_TabularQ):
    """Tabular SARSA over actions or options (module docstring)."""

    def update(self, t: Transition, next_action: int | None) -> float:
        """One backup toward ``r + d·Q(s', o')``; returns the TD error."""
        nxt = 0.0 if t.discount == 0 or next_action is None else float(self.q[self._index(t.next_obs), next_action])
        return self._bootstrap(t, nxt)

    def observe(self, t: Transition, next_mask: np.ndarray, done: bool, trace: Sequence[Transition]) -> int | None:
        """Choose the next option ``o'``, then update toward ``Q(s', o')``."""
        nxt = None if done else self.act(t.next_obs, next_mask)
        self.update(t, nxt)
        return nxt


def _selection_config(sel) -> dict:
    return {"type": type(sel).__name__, **asdict(sel)}


def _selection_from_config(cfg: dict):
    cfg = dict(cfg)
    kind = cfg.pop("type")
    if kind not in ("EpsilonGreedy", "Softmax"):
        raise checkpoint.CheckpointError(f"unknown selection rule {kind!r}")
    return {"EpsilonGreedy": EpsilonGreedy, "Softmax": Softmax}[kind](**cfg)


# ---------------------------------------------------------------- linear function approximation
@declare_fields(n_features=integer(ge=1, le=LIMITS["table"]), n_actions=integer(ge=1, le=LIMITS["size"]),
                alpha=real(gt=0), epsilon=real(ge=0, le=1), seed=optional(integer(ge=0)))
@dataclass
class LinearConfig:
    """Configuration of :class:`LinearQLearning` (the feature function itself is code, not config)."""

    n_features: int
    n_actions: int
    alpha: float = 0.1
    epsilon: float = 0.1
    initial: float = 0.0
    normalize: bool = True
    seed: int | None = None


class LinearQLearning(_TabularQ):
    """(SMDP) Q-learning with ``Q(s, o) = w_o · x(s)`` — the tabular update's semi-gradient form::

        δ = r + d · max_{o' ∈ O(s')} w_{o'} · x(s') − w_o · x(s),     w_o ← w_o + α_t δ x(s)

    with ``r = Σ_{i<k} γ^i r_i`` and ``d = γ^k`` (0 if terminated), as in the module
    docstring.  ``α_t = α / ‖x(s)‖²`` when ``normalize`` (so one-hot features give
    exactly the tabular learner), else ``α``.  ``features(obs) -> float[n_features]``
    is any feature map (:mod:`options.abstraction`); selection, ``learn``, ``predict``
    and ``save`` are those of :class:`QLearning`; :meth:`load` needs ``features=`` again.
    """

    kind = "learner.linear_q"
    version = 2

    def __init__(self, features: Callable[[Any], np.ndarray], n_features: int, n_actions: int,
                 alpha: float = 0.1, epsilon: float = 0.1, initial: float = 0.0, normalize: bool = True,
                 seed: int | None = None, selection: EpsilonGreedy | Softmax | None = None):
        if not callable(features):
            raise TypeError(f"features must be callable obs -> float[n_features], got {type(features).__name__}")
        self.config = cfg = LinearConfig(n_features, n_actions, alpha, epsilon, initial, normalize, seed)  # checks them
        check_table(cfg.n_features, cfg.n_actions, type(self).__name__)
        self._init_protocol(cfg.seed)
        self.features = features
        self.alpha, self.normalize, self.initial = cfg.alpha, cfg.normalize, cfg.initial
        self.weights = np.zeros((cfg.n_features, cfg.n_actions))
        self.selection = selection if selection is not None else EpsilonGreedy(epsilon)

    @property
    def q(self) -> np.ndarray:
        """The weights ``[n_features, n_options]`` (in the place of the tabular learner's table)."""
        return self.weights

    def observation_ndim(self) -> int | None:
        """Axes of the observations of the env it learned on; ``None`` (never a batch) before it learned."""
        return self.learned_observation_ndim()

    def _x(self, obs: Any) -> np.ndarray:
        x = np.asarray(self.features(obs), dtype=float).ravel()
        if x.shape != (self.weights.shape[0],):
            raise ValueError(f"features(obs) has shape {x.shape}, expected ({self.weights.shape[0]},)")
        return x

    def q_values(self, obs: Any) -> np.ndarray:
        """``Q(s, ·) = Wᵀ x(s)`` (plus the constant ``initial``)."""
        return self._x(obs) @ self.weights + self.initial

    def update(self, t: Transition, next_mask: np.ndarray | None = None) -> float:
        """One semi-gradient backup (class docstring); returns the TD error."""
        x = self._x(t.obs)
        a = int(t.action)
        nxt = 0.0 if t.discount == 0 else self.value(t.next_obs, next_mask)
        delta = t.reward + t.discount * nxt - (x @ self.weights[:, a] + self.initial)
        step = self.alpha / max(float(x @ x), 1e-12) if self.normalize else self.alpha
        self.weights[:, a] += step * delta * x
        return float(delta)

    def observe(self, t: Transition, next_mask: np.ndarray, done: bool, trace: Sequence[Transition]) -> int | None:
        """Update toward ``max_{o'} Q(s', o')``, then choose the next option."""
        self.update(t, next_mask)
        return None if done else self.act(t.next_obs, next_mask)

    def _get_state(self) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        return asdict(self.config) | {"selection": _selection_config(self.selection)}, {"weights": self.weights}

    @classmethod
    def _from_state(cls, config: dict[str, Any], arrays: dict[str, np.ndarray], **code: Any) -> LinearQLearning:
        features = code.pop("features", None)
        if features is None:
            raise checkpoint.CheckpointError("a linear learner needs features= (the feature function is code)")
        cfg = dict(config)
        w = checkpoint.table(arrays, "weights", (checkpoint.size(cfg, "n_features"), checkpoint.size(cfg, "n_actions")))
        selection = _selection_from_config(cfg.pop("selection"))
        learner = cls(features, **cfg, selection=selection)
        learner.weights = w
        return learner
