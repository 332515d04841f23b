"""Argument checks shared by the tabular and the torch option-critic (no equations here).

Both configurations share ``n_options ≥ 1``, ``max_steps ≥ 1``, ``γ ∈ [0, 1]``,
``ε ∈ [0, 1]``, a finite temperature ``T > 0``, a finite termination margin
``ξ`` and a finite deliberation cost ``η ≥ 0`` (:func:`check_deliberation_cost`, also
used by :mod:`options.critic.theory`); both learners take the running option
(``state``).  Their action masks go through the one mask check,
:func:`options.core.protocol.check_mask`.
"""

from __future__ import annotations

import math
from typing import Any

from ..core.checks import check_count, check_positive

__all__ = ["check_shared", "check_option", "check_deliberation_cost"]


def check_shared(cfg: Any) -> None:
    """Checks common to both configs: ``n_options``, ``gamma``, ``epsilon``, ``temperature``,
    ``termination_reg``, ``deliberation_cost``, ``max_steps`` (the integer fields are normalised to ``int``)."""
    cfg.n_options = check_count(cfg.n_options, "n_options", optional=False)
    cfg.max_steps = check_count(cfg.max_steps, "max_steps", optional=False)
    if not 0.0 <= cfg.gamma <= 1.0:
        raise ValueError(f"gamma must lie in [0, 1], got {cfg.gamma!r}")
    if not 0.0 <= cfg.epsilon <= 1.0:
        raise ValueError(f"epsilon must lie in [0, 1], got {cfg.epsilon!r}")
    check_positive(cfg.temperature, "temperature")
    if not math.isfinite(cfg.termination_reg):
        raise ValueError(f"termination_reg must be finite, got {cfg.termination_reg!r}")
    cfg.deliberation_cost = check_deliberation_cost(cfg.deliberation_cost)


def check_deliberation_cost(value: Any) -> float:
    """``value`` as a float if it is a finite number ``≥ 0``, else ``ValueError`` naming ``deliberation_cost``."""
    return check_positive(value, "deliberation_cost", allow_zero=True)


def check_option(state: Any, m: int) -> None:
    """``state`` must be ``None`` or an option index in ``[0, m)``."""
    if state is not None and (isinstance(state, bool) or int(state) != state or not 0 <= state < m):
        raise ValueError(f"state (the running option) must be an option index in [0, {m}), got {state!r}")
