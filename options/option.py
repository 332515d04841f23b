"""Options: an initiation set, a policy and a termination function (Sutton, Precup & Singh 1999).

An option ``o = (I_o, π_o, β_o)`` may start in any state of ``I_o``, then
picks actions by ``π_o`` and stops in state ``s`` with probability ``β_o(s)``
(evaluated after every step, never before the first), or when its optional
``time_limit`` of primitive steps is spent.

Build an option

* from callables: ``Option("to door", policy=f, initiation=g, termination=h)``;
* from a skill (any object with ``act(obs)``, optionally ``reset(obs)``):
  ``Option.from_skill(skill, initiation, termination, time_limit)``;
* by subclassing and overriding :meth:`initiation`, :meth:`policy`, :meth:`termination`;
* from integer-indexed tables for discrete worlds: :class:`TabularOption`,
  which also yields the arrays exact option models are computed from.

An option whose policy can be queried for ``π_o(a|s)`` —
:meth:`Option.action_probabilities`: tabular and primitive options, options built
with ``probabilities=``, or a policy object with ``action_probabilities(obs)`` —
can be learnt about off-policy by intra-option learning (:mod:`options.intra`).

A policy may return another :class:`Option` instead of a primitive action:
options call options; :func:`options.execution.run_option` runs the callee
to its termination before the caller continues.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from .core.checks import check_count


class InitiationError(ValueError):
    """An option was started outside its initiation set."""


class Option:
    """An option built from callables or by subclassing.

    Args:
        name: shown in errors, logs and renders.
        policy: ``obs -> action`` (or ``-> Option``), or an object with ``act(obs)``
            (a skill; its ``reset(obs)`` is called when the option starts).
        initiation: ``obs -> bool``; ``None`` means everywhere.
        termination: ``obs -> probability of stopping``; ``None`` means never
            (then a ``time_limit`` or the episode's end stops the option).
        time_limit: most primitive steps per execution, ``None`` for no limit.
        probabilities: ``obs -> float[n_actions]``, the policy's ``π_o(·|obs)`` (optional; lets
            intra-option learners update this option from steps it did not take).
    """

    def __init__(self, name: str, policy: Callable[[Any], Any] | Any = None,
                 initiation: Callable[[Any], bool] | None = None,
                 termination: Callable[[Any], float] | None = None,
                 time_limit: int | None = None,
                 probabilities: Callable[[Any], np.ndarray] | None = None):
        time_limit = check_count(time_limit, f"option {name!r}: time_limit")
        self.name = str(name)
        self._policy = policy
        self._initiation = initiation
        self._termination = termination
        self._probabilities = probabilities
        self.time_limit = time_limit

    @classmethod
    def from_skill(cls, skill: Any, initiation: Callable[[Any], bool] | None = None,
                   termination: Callable[[Any], float] | None = None,
                   time_limit: int | None = None, name: str | None = None) -> Option:
        """Wrap a skill (``act(obs)``, optional ``reset(obs)``) as an option."""
        if not callable(getattr(skill, "act", None)):
            raise TypeError(f"{type(skill).__name__} is not a skill: it has no act(obs) method")
        return cls(name or getattr(skill, "name", type(skill).__name__), skill, initiation, termination, time_limit)

    @classmethod
    def primitive(cls, action: Any, name: str | None = None) -> Option:
        """Primitive action ``a`` as a one-step option: I = everywhere, π = a, β = 1."""
        return PrimitiveOption(action, name)

    @property
    def is_primitive(self) -> bool:
        return False

    def initiation(self, obs: Any) -> bool:
        """``obs ∈ I_o``."""
        return True if self._initiation is None else bool(self._initiation(obs))

    def termination(self, obs: Any) -> float:
        """``β_o(obs)``, the probability of stopping in ``obs``."""
        return 0.0 if self._termination is None else float(self._termination(obs))

    def policy(self, obs: Any) -> Any:
        """``π_o(obs)``: a primitive action, or an :class:`Option` to call."""
        p = self._policy
        if p is None:
            raise NotImplementedError(f"option {self.name!r} has no policy")
        act = getattr(p, "act", None)
        return act(obs) if act is not None else p(obs)

    def action_probabilities(self, obs: Any, n_actions: int) -> np.ndarray:
        """``π_o(·|obs)`` as ``float[n_actions]``; ``NotImplementedError`` naming the option if it cannot be queried."""
        query = self._probabilities or getattr(self._policy, "action_probabilities", None)
        if query is None:
            raise NotImplementedError(f"option {self.name!r} cannot be queried for π_o(a|s): build it with "
                                      "probabilities=obs->float[n_actions], or give its policy an "
                                      "action_probabilities(obs) method")
        p = np.asarray(query(obs), dtype=float).ravel()
        if p.shape != (n_actions,):
            raise ValueError(f"option {self.name!r}: action probabilities of shape {p.shape}, expected ({n_actions},)")
        return p

    def reset(self, obs: Any) -> None:
        """Called when an execution starts (resets a skill's internal state)."""
        reset = getattr(self._policy, "reset", None)
        if reset is not None:
            reset(obs)

    def check_initiation(self, obs: Any) -> None:
        """Raise :class:`InitiationError` naming the option if ``obs ∉ I_o``."""
        if not self.initiation(obs):
            raise InitiationError(f"option {self.name!r} cannot start in state {_show(obs)}: "
                                  "it is outside the option's initiation set")

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name!r})"


class PrimitiveOption(Option):
    """A primitive action as a one-step option."""

    def __init__(self, action: Any, name: str | None = None):
        super().__init__(name if name is not None else f"action {action}", time_limit=1)
        self.action = action

    @property
    def is_primitive(self) -> bool:
        return True

    def policy(self, obs: Any) -> Any:
        return self.action

    def termination(self, obs: Any) -> float:
        return 1.0

    def action_probabilities(self, obs: Any, n_actions: int) -> np.ndarray:
        """One-hot on the option's action (an integer action of a ``Discrete`` space)."""
        p = np.zeros(n_actions)
        p[int(self.action)] = 1.0
        return p


class TabularOption(Option):
    """An option over integer states given by tables.

    Args:
        name: option name.
        init: ``bool[n_states]``, the initiation set.
        pi: ``float[n_states, n_actions]`` action probabilities, or ``int[n_states]``
            deterministic actions (``-1`` where undefined, e.g. outside ``I ∪ {β<1}``).
        beta: ``float[n_states]`` termination probabilities.
        time_limit: optional step limit.
    """

    def __init__(self, name: str, init: np.ndarray, pi: np.ndarray, beta: np.ndarray,
                 time_limit: int | None = None, rng: np.random.Generator | None = None):
        super().__init__(name, time_limit=time_limit)
        self.init = np.asarray(init, dtype=bool)
        pi = np.asarray(pi)
        self.beta = np.asarray(beta, dtype=float)
        n = self.init.shape[0]
        if self.beta.shape != (n,):
            raise ValueError(f"option {name!r}: beta has shape {self.beta.shape}, expected ({n},)")
        if np.any((self.beta < 0) | (self.beta > 1)):
            raise ValueError(f"option {name!r}: termination probabilities must lie in [0, 1]")
        if pi.ndim == 1:
            if pi.shape != (n,):
                raise ValueError(f"option {name!r}: pi has shape {pi.shape}, expected ({n},)")
            self.actions = pi.astype(np.int64)
            self.pi = None
        else:
            if pi.shape[0] != n:
                raise ValueError(f"option {name!r}: pi has {pi.shape[0]} rows, expected {n}")
            self.pi = pi.astype(float)
            self.actions = None
        self._actions_list = None if self.actions is None else self.actions.tolist()
        self._init_list = self.init.tolist()
        self._beta_list = self.beta.tolist()
        self._rng = rng if rng is not None else np.random.default_rng(0)

    @property
    def n_states(self) -> int:
        return self.init.shape[0]

    def initiation(self, obs: int) -> bool:
        return self._init_list[obs]

    def termination(self, obs: int) -> float:
        return self._beta_list[obs]

    def policy(self, obs: int) -> int:
        if self._actions_list is not None:
            a = self._actions_list[obs]
            if a < 0:
                raise ValueError(f"option {self.name!r} has no action in state {obs}")
            return a
        return int(self._rng.choice(self.pi.shape[1], p=self.pi[obs]))

    def seed(self, rng: np.random.Generator) -> None:
        """Generator for stochastic policies (deterministic tables ignore it)."""
        self._rng = rng

    def action_probs(self, n_actions: int) -> np.ndarray:
        """``π_o(a|s)`` as ``float[n_states, n_actions]`` (zero rows where undefined)."""
        if self.pi is not None:
            return self.pi
        probs = np.zeros((self.n_states, n_actions))
        ok = self.actions >= 0
        if ok.any() and self.actions[ok].max() >= n_actions:
            raise ValueError(f"option {self.name!r} takes action {int(self.actions[ok].max())}, but there are "
                             f"n_actions = {n_actions}")
        probs[np.flatnonzero(ok), self.actions[ok]] = 1.0
        return probs

    def action_probabilities(self, obs: int, n_actions: int) -> np.ndarray:
        """``π_o(·|obs)``: a row of :meth:`action_probs`."""
        return self.action_probs(n_actions)[int(obs)]

    @classmethod
    def primitive(cls, action: int, n_states: int, name: str | None = None) -> TabularOption:
        """Primitive action as a tabular one-step option (I = all, β = 1)."""
        return cls(name if name is not None else f"action {action}", np.ones(n_states, bool),
                   np.full(n_states, action), np.ones(n_states))

    @property
    def is_primitive(self) -> bool:
        return bool(self.init.all() and np.all(self.beta == 1.0) and self.actions is not None
                    and np.all(self.actions == self.actions[0]))


def initiation_mask(options: list[Option], obs: Any) -> np.ndarray:
    """``bool[len(options)]``: which options may start in ``obs``."""
    return np.fromiter((o.initiation(obs) for o in options), dtype=bool, count=len(options))


def initiation_masks(options: list[Option]) -> Callable[[Any], np.ndarray]:
    """``obs -> bool[len(options)]``; for tabular options a row lookup in their stacked sets."""
    if options and all(isinstance(o, TabularOption) for o in options):
        table = np.stack([o.init for o in options], axis=1)
        return table.__getitem__
    return lambda obs: initiation_mask(options, obs)


def _show(obs: Any) -> str:
    text = np.array2string(obs, precision=3) if isinstance(obs, np.ndarray) else repr(obs)
    return text if len(text) <= 80 else text[:77] + "..."
