"""The one transition type consumed by every estimator and learner.

A transition is ``(obs, action, reward, next_obs, discount, terminated, truncated)``
plus its duration ``k`` in primitive steps.

* primitive step:  ``reward = r``, ``discount = γ``
* option of k steps: ``reward = Σ_{i<k} γ^i r_i``, ``discount = γ^k``

``discount`` is 0 whenever the episode *terminated* (inside the option or on
the primitive step), so the bootstrap target ``reward + discount · V(next_obs)``
is right at every level without special cases.  On truncation (time limit) the
discount keeps its value: the next state is not terminal, the episode was cut.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True, slots=True)
class Transition:
    """``(obs, action, reward, next_obs, discount, terminated, truncated)`` and duration ``k``."""

    obs: Any
    action: Any
    reward: float
    next_obs: Any
    discount: float
    terminated: bool = False
    truncated: bool = False
    k: int = 1

    @property
    def done(self) -> bool:
        """The episode ended with this transition (terminated or truncated)."""
        return self.terminated or self.truncated

    @classmethod
    def step(cls, obs, action, reward: float, next_obs, gamma: float,
             terminated: bool = False, truncated: bool = False) -> Transition:
        """A primitive step: ``discount = γ`` (0 if terminated)."""
        return cls(obs, action, float(reward), next_obs, 0.0 if terminated else float(gamma),
                   bool(terminated), bool(truncated), 1)

    @classmethod
    def from_rewards(cls, obs, action, rewards: Sequence[float], next_obs, gamma: float,
                     terminated: bool = False, truncated: bool = False) -> Transition:
        """An option that collected ``rewards`` over ``k = len(rewards)`` steps.

        ``reward = Σ_{i<k} γ^i r_i``; ``discount = γ^k``, or 0 if the episode terminated.
        """
        k = len(rewards)
        if k == 0:
            raise ValueError("an option transition needs at least one primitive reward")
        ret, g = 0.0, 1.0
        for r in rewards:
            ret += g * float(r)
            g *= gamma
        return cls(obs, action, ret, next_obs, 0.0 if terminated else g, bool(terminated), bool(truncated), k)
