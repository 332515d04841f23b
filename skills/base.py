"""The skill protocol: what an option runs.

A skill maps observations to actions and exposes a flat parameter vector for
black-box search::

    skill.reset(obs)            # start of an execution (optional for simple skills)
    action = skill.act(obs)     # one control step
    theta = skill.get_params()  # flat float64 vector
    skill.set_params(theta)
    skill.param_scale()         # per-parameter scale for search noise (same shape as theta)
    skill.save(path); Skill.load(path)

``options`` never imports ``skills``: any object with ``act`` (and optionally
``reset``) can be an option's policy.  :class:`Skill` is the base class that
supplies parameter scaling and versioned save/load through
:class:`options.core.saveable.Checkpointable` (one :mod:`options.core.checkpoint` file);
subclasses declare ``kind``/``version`` and implement ``get_params``/``set_params``,
``config`` and ``from_config`` (and ``state_arrays``/``load_state_arrays`` where the
flat parameters are not all their state).
"""

from __future__ import annotations

from typing import Any, ClassVar, Protocol, runtime_checkable

import numpy as np

from options.core import checkpoint
from options.core.saveable import Checkpointable


@runtime_checkable
class SkillLike(Protocol):
    """Anything an option can run: ``act(obs) -> action`` (``reset(obs)`` optional)."""

    def act(self, obs: Any) -> Any: ...


class Skill(Checkpointable):
    """Base class of parameterised skills with flat parameters, on the one save/load base."""

    kind: ClassVar[str] = "skill"
    version: ClassVar[int] = 1

    def reset(self, obs: Any = None) -> None:
        """Start a new execution from ``obs`` (stateless skills do nothing)."""

    def act(self, obs: Any) -> Any:
        raise NotImplementedError

    def get_params(self) -> np.ndarray:
        raise NotImplementedError

    def set_params(self, theta: np.ndarray) -> None:
        raise NotImplementedError

    def param_scale(self) -> np.ndarray:
        """Per-parameter scale of search noise (default: ones)."""
        return np.ones_like(self.get_params(), dtype=float)

    @property
    def n_params(self) -> int:
        return int(self.get_params().size)

    def check_params(self, theta: np.ndarray) -> np.ndarray:
        """Validate a flat parameter vector: right size, finite; return it as float64."""
        theta = np.asarray(theta, dtype=float).ravel()
        n = self.n_params
        if theta.size != n:
            raise ValueError(f"{type(self).__name__} has {n} parameters, got a vector of {theta.size}")
        if not np.all(np.isfinite(theta)):
            bad = int(np.flatnonzero(~np.isfinite(theta))[0])
            raise ValueError(f"{type(self).__name__}: parameter {bad} is {theta[bad]} (must be finite)")
        return theta

    def config(self) -> dict[str, Any]:
        """JSON-serialisable constructor arguments (everything but the parameters)."""
        raise NotImplementedError

    @classmethod
    def from_config(cls, config: dict[str, Any]) -> Skill:
        return cls(**config)

    def state_arrays(self) -> dict[str, np.ndarray]:
        """Arrays saved beside the config (default: the flat parameters)."""
        return {"params": self.get_params()}

    def load_state_arrays(self, arrays: dict[str, np.ndarray]) -> None:
        self.set_params(checkpoint.table(arrays, "params"))

    def _get_state(self) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        """The config and the state arrays (see :mod:`options.core.checkpoint`)."""
        return self.config(), self.state_arrays()

    @classmethod
    def _from_state(cls, config: dict[str, Any], arrays: dict[str, np.ndarray]) -> Skill:
        """A skill built by :meth:`from_config`, its state arrays restored; nothing is code."""
        skill = cls.from_config(config)
        try:
            skill.load_state_arrays(arrays)
        except (KeyError, TypeError, ValueError, IndexError, AttributeError, OverflowError, RuntimeError) as e:
            raise checkpoint.CheckpointError(f"parameters do not fit a {cls.kind} ({type(e).__name__}: {e})") from None
        return skill
