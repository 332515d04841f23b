"""Linear value-function representations ``v(s) = w · x(s)``, shared by the estimators of :mod:`options.core.values`.

* :class:`Tabular` — ``obs`` is an integer index in ``[0, n_states)``;
  ``x(s)`` is one-hot, implemented by indexing: ``v(s) = w[s]``.
* :class:`Linear` — ``x(s) = features(obs)``, a vector of ``n_features``.

Both expose the operations the estimators need, on *codes* (an observation
encoded once by ``encode``): ``v = w · x``; the gradient ``∇_w v(s) = x(s)``;
the step ``w += amount · x(s)`` and its batched form
``w += Σ_i amounts[i] · x(s_i)`` (every term from the same ``w``); and the
eligibility trace, accumulating ``e ← decay · e + x(s)`` or replacing
(``e ← decay · e`` then ``e[s] = 1`` for :class:`Tabular`,
``e ← min(decay · e + x, 1)`` for :class:`Linear`).  :func:`representation_from` rebuilds one from a checkpoint's
description and weights.  :mod:`options.core.values` re-exports the representations and
:class:`ObservationError`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from worlds.validation import LIMITS, declare, integer, real

from . import checkpoint

__all__ = ["ObservationError", "Representation", "Tabular", "Linear", "representation_from"]


class ObservationError(ValueError):
    """An observation the representation cannot encode (wrong type, index out of range, wrong feature shape)."""


class Representation(ABC):
    """A linear value function ``v(s) = w · x(s)`` over encoded observations.

    ``encode(obs)`` validates an observation and returns its *code* (an index for
    :class:`Tabular`, the feature vector for :class:`Linear`); the estimators encode
    each observation once and work on codes.
    """

    weights: np.ndarray

    @property
    def n_weights(self) -> int:
        return int(self.weights.size)

    @abstractmethod
    def encode(self, obs: Any) -> Any:
        """Validate ``obs`` and return its code."""

    @abstractmethod
    def value_of(self, code: Any) -> float:
        """``w · x`` for an encoded observation."""

    @abstractmethod
    def add(self, code: Any, amount: float) -> None:
        """``w += amount · ∇v`` at an encoded observation."""

    @abstractmethod
    def add_batch(self, codes: Sequence[Any], amounts: np.ndarray) -> None:
        """``w += Σ_i amounts[i] · ∇v(codes[i])`` (all terms from the same ``w``)."""

    @abstractmethod
    def values_of_batch(self, codes: Sequence[Any]) -> np.ndarray:
        """``v`` at each encoded observation, as one array."""

    @abstractmethod
    def trace(self, e: np.ndarray, code: Any, decay: float, replacing: bool) -> None:
        """In place: ``e ← decay · e + ∇v`` (accumulating) or its replacing variant."""

    @abstractmethod
    def gradient(self, obs: Any) -> np.ndarray:
        """``∇_w v(obs) = x(obs)`` as a dense vector."""

    @abstractmethod
    def describe(self) -> dict[str, Any]:
        """JSON description for checkpoints (everything but the weights and the feature function)."""

    def value(self, obs: Any) -> float:
        """``v(obs) = w · x(obs)``."""
        return self.value_of(self.encode(obs))

    def values(self, observations: Sequence[Any] | None = None) -> np.ndarray:
        """``v`` at each of ``observations`` (a copy)."""
        if observations is None:
            raise ValueError(f"{type(self).__name__}.values() needs the observations to evaluate")
        return self.values_of_batch([self.encode(o) for o in observations])

    def _set_weights(self, weights: np.ndarray) -> None:
        weights = np.asarray(weights, dtype=np.float64)
        if weights.shape != self.weights.shape:
            raise ValueError(f"{type(self).__name__} has {self.weights.size} weights, got an array of shape {weights.shape}")
        self.weights[...] = weights


class Tabular(Representation):
    """One value per state: ``obs`` is an integer index in ``[0, n_states)``; ``v(s) = w[s]``."""

    @declare(n_states=integer(ge=1, le=LIMITS["table"]), initial=real())
    def __init__(self, n_states: int, initial: float = 0.0):
        self.n_states = n_states
        self.weights = np.full(self.n_states, initial)

    def encode(self, obs: Any) -> int:
        if type(obs) is not int:
            if isinstance(obs, np.ndarray) and obs.ndim == 0:
                obs = obs[()]
            if isinstance(obs, (bool, np.bool_)) or not isinstance(obs, (int, np.integer)):
                raise ObservationError(f"Tabular: observation must be an integer state index, got {obs!r} "
                                       f"of type {type(obs).__name__}")
            obs = int(obs)
        if not 0 <= obs < self.n_states:
            raise ObservationError(f"Tabular: state index {obs} out of range [0, {self.n_states})")
        return obs

    def value_of(self, code: int) -> float:
        return float(self.weights[code])

    def add(self, code: int, amount: float) -> None:
        self.weights[code] += amount

    def add_batch(self, codes: Sequence[int], amounts: np.ndarray) -> None:
        self.weights += np.bincount(np.asarray(codes, dtype=np.intp), weights=amounts, minlength=self.n_states)

    def values_of_batch(self, codes: Sequence[int]) -> np.ndarray:
        return self.weights[np.asarray(codes, dtype=np.intp)]

    def trace(self, e: np.ndarray, code: int, decay: float, replacing: bool) -> None:
        """Accumulating ``e ← decay·e; e[s] += 1``; replacing ``e ← decay·e; e[s] = 1``."""
        e *= decay
        if replacing:
            e[code] = 1.0
        else:
            e[code] += 1.0

    def gradient(self, obs: Any) -> np.ndarray:
        g = np.zeros(self.n_states)
        g[self.encode(obs)] = 1.0
        return g

    def values(self, observations: Sequence[Any] | None = None) -> np.ndarray:
        """All state values (a copy), or those of ``observations``."""
        if observations is None:
            return self.weights.copy()
        return super().values(observations)

    def describe(self) -> dict[str, Any]:
        return {"type": "tabular", "n_states": self.n_states}


class Linear(Representation):
    """``v(s) = w · x(s)`` with ``x(s) = features(obs)``, a vector of ``n_features`` numbers.

    Replacing traces (:class:`~options.core.values.TDLambda`) are defined for binary features:
    ``e ← min(decay·e + x, 1)`` element-wise, which sets the trace of each active
    feature to 1; for non-binary features this clips every trace at 1.
    """

    @declare(n_features=integer(ge=1, le=LIMITS["table"]))
    def __init__(self, features: Callable[[Any], np.ndarray], n_features: int,
                 weights: np.ndarray | None = None):
        if not callable(features):
            raise ValueError(f"Linear: features must be a callable obs -> vector, got {features!r}")
        self.features = features
        self.n_features = n_features
        self.weights = np.zeros(self.n_features)
        if weights is not None:
            self._set_weights(weights)

    def encode(self, obs: Any) -> np.ndarray:
        x = np.asarray(self.features(obs), dtype=np.float64)
        if x.shape != (self.n_features,):
            raise ObservationError(f"Linear: features({obs!r}) has shape {x.shape}, expected ({self.n_features},)")
        return x

    def value_of(self, code: np.ndarray) -> float:
        return float(self.weights @ code)

    def add(self, code: np.ndarray, amount: float) -> None:
        self.weights += amount * code

    def add_batch(self, codes: Sequence[np.ndarray], amounts: np.ndarray) -> None:
        self.weights += np.asarray(amounts) @ np.asarray(codes).reshape(len(codes), self.n_features)

    def values_of_batch(self, codes: Sequence[np.ndarray]) -> np.ndarray:
        return np.asarray(codes).reshape(len(codes), self.n_features) @ self.weights

    def trace(self, e: np.ndarray, code: np.ndarray, decay: float, replacing: bool) -> None:
        """Accumulating ``e ← decay·e + x``; replacing ``e ← min(decay·e + x, 1)``."""
        e *= decay
        e += code
        if replacing:
            np.minimum(e, 1.0, out=e)

    def gradient(self, obs: Any) -> np.ndarray:
        return self.encode(obs).copy()

    def describe(self) -> dict[str, Any]:
        return {"type": "linear", "n_features": self.n_features}


def representation_from(desc: dict[str, Any], weights: np.ndarray,
                         features: Callable[[Any], np.ndarray] | None) -> Representation:
    """The representation ``desc`` describes (see ``describe()``) holding ``weights``; a linear one needs ``features``."""
    kind = desc.get("type")
    if kind == "tabular":
        if features is not None:
            raise ValueError("this checkpoint holds a tabular estimator; it takes no features")
        rep: Representation = Tabular(checkpoint.size(desc, "n_states"))
    elif kind == "linear":
        if features is None:
            raise ValueError("this checkpoint holds a linear estimator: pass features= (the feature "
                             "function is code and is not saved)")
        rep = Linear(features, checkpoint.size(desc, "n_features"))
    else:
        raise checkpoint.CheckpointError(f"unknown representation type {kind!r}")
    try:
        rep._set_weights(weights)
    except ValueError as e:
        raise checkpoint.CheckpointError(str(e)) from None
    return rep
