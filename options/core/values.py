"""Shared state-value estimators: Monte Carlo, TD(0), n-step TD and TD(λ).

Every estimator consumes only :class:`options.core.transition.Transition`.  The
bootstrap target of a transition is ``reward + discount · V(next_obs)``, where
``reward`` and ``discount`` come from the transition itself: ``r`` and ``γ`` for a
primitive step, ``Σ_{i<k} γ^i r_i`` and ``γ^k`` for an option that ran ``k`` steps,
and ``discount = 0`` when the episode terminated.  So the same class does TD(0)
on primitive steps and SMDP TD on option transitions; no estimator takes a γ.
``V(next_obs)`` is never evaluated when ``discount == 0``, so a terminal
observation is never looked up and never updated.

Representations (``v(s) = w · x(s)``), defined in :mod:`options.core.representations`
and re-exported here with :class:`ObservationError`:

* :class:`Tabular` — ``obs`` is an integer index in ``[0, n_states)``;
  ``x(s)`` is one-hot, implemented by indexing.
* :class:`Linear` — ``x(s) = features(obs)``, a vector of ``n_features``.

Estimators (all with ``update(t)``, ``value(obs)``, ``values()``,
``reset_episode()``, ``save(path)`` / ``load(path)``):

* :class:`MonteCarlo` — ``w += α Σ_t (G_t − v(S_t)) ∇v(S_t)`` at episode end
  (first- or every-visit; tabular ``α = None`` gives exact 1/n sample averages).
* :class:`TD0` — ``w += α [r + discount · v(s') − v(s)] ∇v(s)``.
* :class:`NStepTD` — n-step return ``G = r_0 + d_0 (r_1 + d_1 (… + d_{n−1} v(s_n)))``.
* :class:`TDLambda` — eligibility traces ``e ← d_prev λ e + ∇v(s)``, ``w += α δ e``.

Episode ends: an estimator treats a transition with ``terminated`` or
``truncated`` as the last of its episode.  On truncation (a time limit cut the
episode; ``next_obs`` is not terminal) TD targets bootstrap through
``discount`` as usual, and :class:`MonteCarlo` bootstraps its returns from the
current ``v(next_obs)`` unless ``bootstrap_truncated=False`` (then the return of
a truncated episode is biased towards 0).
"""

from __future__ import annotations

import math
import os
from abc import abstractmethod
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from typing import Any, ClassVar

import numpy as np

from worlds.validation import declare_fields

from . import checkpoint
from .checks import check_positive
from .saveable import Checkpointable
from .representations import Linear, ObservationError, Representation, Tabular, representation_from
from .transition import Transition

__all__ = [
    "ObservationError",
    "TransitionError",
    "Representation",
    "Tabular",
    "Linear",
    "Estimator",
    "MonteCarlo",
    "MonteCarloConfig",
    "TD0",
    "TD0Config",
    "NStepTD",
    "NStepTDConfig",
    "TDLambda",
    "TDLambdaConfig",
    "discounted_returns",
    "load_estimator",
]


class TransitionError(ValueError):
    """A transition whose discount or reward cannot be right (discount outside [0, 1], terminated with discount > 0)."""


# --------------------------------------------------------------------------- helpers


def _check_transition(t: Transition) -> tuple[float, float]:
    """``(reward, discount)`` of ``t``, validated."""
    d = float(t.discount)
    r = float(t.reward)
    if not 0.0 <= d <= 1.0:
        raise TransitionError(f"transition discount {d} outside [0, 1]")
    if t.terminated and d != 0.0:
        raise TransitionError(f"terminated transition has discount {d}; a terminal next state must not "
                              "be bootstrapped (build it with Transition.step / from_rewards)")
    if not math.isfinite(r):
        raise TransitionError(f"transition reward {r} is not finite")
    return r, d


def _backward_returns(rewards: Sequence[float], discounts: Sequence[float], bootstrap: float) -> np.ndarray:
    """``G_t = r_t + d_t · G_{t+1}`` with ``G_T = bootstrap``."""
    out = np.empty(len(rewards))
    g = float(bootstrap)
    for i in range(len(rewards) - 1, -1, -1):
        g = rewards[i] + discounts[i] * g
        out[i] = g
    return out


def discounted_returns(rewards_or_transitions: Sequence[float] | Sequence[Transition],
                       gamma: float | None = None, bootstrap: float = 0.0) -> np.ndarray:
    """Discounted returns ``G_t = r_t + d_t · G_{t+1}`` of one episode, ``G_T = bootstrap``.

    Given transitions, ``r_t = t.reward`` and ``d_t = t.discount`` (so option
    transitions give SMDP returns and a terminated last transition ignores
    ``bootstrap``); given plain rewards, ``d_t = gamma`` (required).
    """
    items = list(rewards_or_transitions)
    if items and isinstance(items[0], Transition):
        if gamma is not None:
            raise ValueError("discounted_returns: transitions carry their own discount; do not pass gamma")
        if not all(isinstance(t, Transition) for t in items):
            raise ValueError("discounted_returns: mixed transitions and plain rewards")
        rd = [_check_transition(t) for t in items]
        return _backward_returns([r for r, _ in rd], [d for _, d in rd], bootstrap)
    if gamma is None or not 0.0 <= float(gamma) <= 1.0:
        raise ValueError(f"discounted_returns: plain rewards need gamma in [0, 1], got {gamma!r}")
    rewards = np.asarray(items, dtype=np.float64)
    if rewards.ndim != 1:
        raise ValueError(f"discounted_returns: rewards must be a flat sequence, got shape {rewards.shape}")
    return _backward_returns(rewards.tolist(), [float(gamma)] * len(rewards), bootstrap)


# --------------------------------------------------------------------------- estimators


class Estimator(Checkpointable):
    """Base of the value estimators: a representation, a config dataclass, versioned save/load."""

    kind: ClassVar[str]
    version: ClassVar[int] = 1
    registry: ClassVar[dict[str, type[Estimator]]] = {}

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        if "kind" in cls.__dict__:
            Estimator.registry[cls.kind] = cls

    def __init__(self, representation: Representation, config: Any):
        if not isinstance(representation, Representation):
            raise ValueError(f"{type(self).__name__}: representation must be a Tabular or Linear, "
                             f"got {type(representation).__name__}")
        self.representation = representation
        self.config = config

    @abstractmethod
    def update(self, t: Transition) -> None:
        """Learn from one transition (the last of its episode if ``t.done``)."""

    def reset_episode(self) -> None:  # noqa: B027 (an optional hook: estimators without pending state keep it)
        """Forget the current episode's pending state (buffers, traces) without learning from it."""

    def value(self, obs: Any) -> float:
        """``v(obs)``."""
        return self.representation.value(obs)

    def values(self, observations: Sequence[Any] | None = None) -> np.ndarray:
        """All state values (tabular), or the values of ``observations``."""
        return self.representation.values(observations)

    @property
    def weights(self) -> np.ndarray:
        """The weight vector ``w`` (the value table for :class:`Tabular`), live."""
        return self.representation.weights

    def _state_arrays(self) -> dict[str, np.ndarray]:
        return {"weights": self.representation.weights}

    def _load_state_arrays(self, arrays: dict[str, np.ndarray]) -> None:  # noqa: B027 (optional hook)
        """Restore learning state beyond the weights (default: none)."""

    def _get_state(self) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        """The config, representation and learning state (episode state is not saved)."""
        return {"estimator": asdict(self.config), "representation": self.representation.describe()}, \
            self._state_arrays()

    @classmethod
    def _from_state(cls, config: dict[str, Any], arrays: dict[str, np.ndarray],
                    features: Callable[[Any], np.ndarray] | None = None) -> Estimator:
        """A :class:`Linear` estimator needs its ``features`` again (code is not saved)."""
        if not isinstance(config["representation"], dict) or not isinstance(config["estimator"], dict):
            raise checkpoint.CheckpointError("representation and estimator must be objects")
        rep = representation_from(config["representation"], checkpoint.table(arrays, "weights"), features)
        est = cls(rep, **config["estimator"])
        est._load_state_arrays(arrays)
        return est


def load_estimator(path: str | os.PathLike, features: Callable[[Any], np.ndarray] | None = None) -> Estimator:
    """Load any estimator saved by :meth:`Estimator.save`, dispatching on its kind."""
    meta, arrays = checkpoint.load(path)
    cls = Estimator.registry.get(meta.get("kind"))
    if cls is None:
        raise checkpoint.CheckpointError(f"{path}: holds a {meta.get('kind')!r}, not a value estimator")
    return cls._from_checkpoint(path, meta, arrays, features=features)


@declare_fields()
@dataclass(frozen=True)
class MonteCarloConfig:
    """``first_visit``; ``alpha`` (None: 1/n sample averages, tabular only); ``bootstrap_truncated``."""

    first_visit: bool = True
    alpha: float | None = None
    bootstrap_truncated: bool = True

    def __post_init__(self) -> None:
        if self.alpha is not None:
            object.__setattr__(self, "alpha", check_positive(self.alpha, "MonteCarlo: alpha"))
        if not isinstance(self.first_visit, bool) or not isinstance(self.bootstrap_truncated, bool):
            raise ValueError("MonteCarlo: first_visit and bootstrap_truncated must be bools")


class MonteCarlo(Estimator):
    """Monte Carlo prediction, updated once per episode from its returns.

    At the end of an episode (a transition with ``terminated`` or ``truncated``)
    it computes ``G_t = r_t + d_t · G_{t+1}`` backwards and applies, with every
    term from the weights at the episode's start,

    * ``alpha`` constant: ``w += α Σ_t (G_t − v(S_t)) ∇v(S_t)``;
    * ``alpha=None`` (tabular only): ``V(s)`` = the mean of all returns seen from ``s``.

    First-visit uses only the first ``t`` of each state in the episode
    (observations compared by value); every-visit uses all.  ``G_T = 0`` after a
    termination; after a truncation ``G_T = v(next_obs)`` with the current weights
    when ``bootstrap_truncated`` (the default), else 0 — which biases the returns
    of truncated episodes towards 0.  With constant α and many visits of one state
    in an episode the summed every-visit step is ``α · visits``: keep it below 1.
    """

    kind = "estimator.monte_carlo"

    def __init__(self, representation: Representation, first_visit: bool = True,
                 alpha: float | None = None, bootstrap_truncated: bool = True):
        super().__init__(representation, MonteCarloConfig(first_visit, alpha, bootstrap_truncated))
        if alpha is None and not isinstance(representation, Tabular):
            raise ValueError("MonteCarlo: 1/n sample averages (alpha=None) need a Tabular representation; "
                             "give a Linear one a constant alpha")
        self.counts = np.zeros(representation.n_weights) if alpha is None else None
        self.reset_episode()

    def reset_episode(self) -> None:
        self._obs: list[Any] = []
        self._codes: list[Any] = []
        self._rewards: list[float] = []
        self._discounts: list[float] = []

    returns = staticmethod(discounted_returns)

    def update(self, t: Transition) -> None:
        r, d = _check_transition(t)
        rep = self.representation
        self._codes.append(rep.encode(t.obs))
        if self.config.first_visit and not isinstance(rep, Tabular):
            self._obs.append(t.obs)
        self._rewards.append(r)
        self._discounts.append(d)
        if not t.done:
            return
        boot = 0.0
        if t.truncated and d > 0.0 and self.config.bootstrap_truncated:
            boot = rep.value(t.next_obs)
        g = _backward_returns(self._rewards, self._discounts, boot)
        codes = self._codes
        if self.config.first_visit:
            first = self._first_visits()
            codes, g = [codes[i] for i in first], g[first]
        self._learn(codes, g)
        self.reset_episode()

    def _first_visits(self) -> np.ndarray:
        if isinstance(self.representation, Tabular):
            _, first = np.unique(np.asarray(self._codes, dtype=np.intp), return_index=True)
            return np.sort(first)
        try:
            keys = np.asarray(self._obs)
        except ValueError:
            keys = np.empty(0, dtype=object)
        if keys.dtype == object:
            raise ObservationError("MonteCarlo(first_visit=True) with a Linear representation compares "
                                   "observations as arrays; these are not (use first_visit=False)")
        _, first = np.unique(keys.reshape(len(self._obs), -1), axis=0, return_index=True)
        return np.sort(first)

    def _learn(self, codes: list[Any], g: np.ndarray) -> None:
        rep = self.representation
        err = g - rep.values_of_batch(codes)
        if self.counts is None:
            rep.add_batch(codes, self.config.alpha * err)
            return
        idx = np.asarray(codes, dtype=np.intp)
        n = rep.n_weights
        visits = np.bincount(idx, minlength=n).astype(np.float64)
        err_sum = np.bincount(idx, weights=err, minlength=n)
        seen = visits > 0
        self.counts[seen] += visits[seen]
        rep.weights[seen] += err_sum[seen] / self.counts[seen]

    def _state_arrays(self) -> dict[str, np.ndarray]:
        arrays = super()._state_arrays()
        if self.counts is not None:
            arrays["counts"] = self.counts
        return arrays

    def _load_state_arrays(self, arrays: dict[str, np.ndarray]) -> None:
        if self.counts is not None:
            self.counts[...] = checkpoint.table(arrays, "counts", self.counts.shape, kinds="fiu")


@declare_fields()
@dataclass(frozen=True)
class TD0Config:
    """Step size ``alpha``."""

    alpha: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "alpha", check_positive(self.alpha, "TD0: alpha"))


class TD0(Estimator):
    """TD(0): ``w += α [r + discount · v(s') − v(s)] ∇v(s)`` (SMDP TD on option transitions)."""

    kind = "estimator.td0"

    def __init__(self, representation: Representation, alpha: float):
        super().__init__(representation, TD0Config(alpha))

    def update(self, t: Transition) -> None:
        r, d = _check_transition(t)
        rep = self.representation
        code = rep.encode(t.obs)
        boot = rep.value(t.next_obs) if d > 0.0 else 0.0
        target = r + d * boot
        rep.add(code, self.config.alpha * (target - rep.value_of(code)))


@declare_fields()
@dataclass(frozen=True)
class NStepTDConfig:
    """Number of transitions ``n`` per return and step size ``alpha``."""

    n: int
    alpha: float

    def __post_init__(self) -> None:
        if isinstance(self.n, bool) or not isinstance(self.n, (int, np.integer)) or self.n < 1:
            raise ValueError(f"NStepTD: n must be an integer >= 1, got {self.n!r}")
        object.__setattr__(self, "n", int(self.n))
        object.__setattr__(self, "alpha", check_positive(self.alpha, "NStepTD: alpha"))


class NStepTD(Estimator):
    """n-step TD: ``w += α [G − v(S_τ)] ∇v(S_τ)`` with ``G = r_τ + d_τ (r_{τ+1} + … + d_{τ+n−1} v(S_{τ+n}))``.

    ``n`` counts transitions (options count as one), discounts multiply as the
    transitions give them.  ``S_τ`` is updated once ``n`` transitions after it are
    seen; at the episode's end the remaining states are updated, oldest first,
    with the shorter returns (bootstrapped through ``discount`` on truncation, not
    at all after a termination).  ``n = 1`` is exactly :class:`TD0`.
    """

    kind = "estimator.n_step_td"

    def __init__(self, representation: Representation, n: int, alpha: float):
        super().__init__(representation, NStepTDConfig(n, alpha))
        self.reset_episode()

    def reset_episode(self) -> None:
        self._codes: deque[Any] = deque()
        self._rewards: deque[float] = deque()
        self._discounts: deque[float] = deque()

    def update(self, t: Transition) -> None:
        r, d = _check_transition(t)
        rep = self.representation
        self._codes.append(rep.encode(t.obs))
        self._rewards.append(r)
        self._discounts.append(d)
        if not t.done and len(self._codes) < self.config.n:
            return
        boot = rep.encode(t.next_obs) if d > 0.0 else None
        self._update_oldest(boot)
        if t.done:
            while self._codes:
                self._update_oldest(boot)

    def _update_oldest(self, boot: Any) -> None:
        rep = self.representation
        g = rep.value_of(boot) if boot is not None else 0.0
        for r, d in zip(reversed(self._rewards), reversed(self._discounts)):
            g = r + d * g
        code = self._codes.popleft()
        self._rewards.popleft()
        self._discounts.popleft()
        rep.add(code, self.config.alpha * (g - rep.value_of(code)))


@declare_fields()
@dataclass(frozen=True)
class TDLambdaConfig:
    """``lam`` in [0, 1], step size ``alpha``, ``traces`` ("accumulating" | "replacing"), ``online``."""

    lam: float
    alpha: float
    traces: str = "accumulating"
    online: bool = True

    def __post_init__(self) -> None:
        if isinstance(self.lam, bool) or not isinstance(self.lam, (int, float, np.floating, np.integer)) \
                or not 0.0 <= self.lam <= 1.0:
            raise ValueError(f"TDLambda: lam must be in [0, 1], got {self.lam!r}")
        object.__setattr__(self, "lam", float(self.lam))
        object.__setattr__(self, "alpha", check_positive(self.alpha, "TDLambda: alpha"))
        if self.traces not in ("accumulating", "replacing"):
            raise ValueError(f"TDLambda: traces must be 'accumulating' or 'replacing', got {self.traces!r}")
        if not isinstance(self.online, bool):
            raise ValueError(f"TDLambda: online must be a bool, got {self.online!r}")


class TDLambda(Estimator):
    """TD(λ) with eligibility traces (backward view).

    ``e ← d_prev · λ · e + ∇v(s)`` (``d_prev`` = the previous transition's discount,
    so option durations decay the trace by ``γ^k λ``), ``δ = r + discount · v(s') − v(s)``,
    ``w += α δ e``.  Replacing traces set ``e[s] = 1`` (tabular) or clip at 1
    (linear, for binary features; see :class:`Linear`).  Traces reset at the
    episode's end.  ``online=False`` accumulates ``Σ α δ e`` with the weights of the
    episode's start and applies it at the end: offline TD(1) with accumulating
    traces then equals every-visit constant-α :class:`MonteCarlo`.  ``lam = 0`` is
    exactly :class:`TD0`.
    """

    kind = "estimator.td_lambda"

    def __init__(self, representation: Representation, lam: float, alpha: float,
                 traces: str = "accumulating", online: bool = True):
        super().__init__(representation, TDLambdaConfig(lam, alpha, traces, online))
        self._replacing = traces == "replacing"
        self.eligibility = np.zeros(representation.n_weights)
        self._pending = None if online else np.zeros(representation.n_weights)
        self._prev_discount = 0.0

    def reset_episode(self) -> None:
        self.eligibility[...] = 0.0
        self._prev_discount = 0.0
        if self._pending is not None:
            self._pending[...] = 0.0

    def update(self, t: Transition) -> None:
        r, d = _check_transition(t)
        rep = self.representation
        code = rep.encode(t.obs)
        boot = rep.value(t.next_obs) if d > 0.0 else 0.0
        delta = r + d * boot - rep.value_of(code)
        rep.trace(self.eligibility, code, self._prev_discount * self.config.lam, self._replacing)
        step = (self.config.alpha * delta) * self.eligibility
        if self._pending is None:
            rep.weights += step
        else:
            self._pending += step
        self._prev_discount = d
        if t.done:
            if self._pending is not None:
                rep.weights += self._pending
            self.reset_episode()
