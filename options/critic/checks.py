"""Argument checks shared by the tabular and the torch option-critic (no equations here).

Both configurations share ``n_options ≥ 1``, ``max_steps ≥ 1``, ``γ ∈ [0, 1]``,
``ε ∈ [0, 1]``, a finite temperature ``T > 0`` and a finite termination margin
``ξ``; both learners take the running option (``state``).  Their action masks go through
the one mask check, :func:`options.protocol.check_mask`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ["positive_int", "check_shared", "check_option"]


def positive_int(name: str, value: Any) -> int:
    """``value`` as an ``int`` if it is a positive integer, else ``ValueError``."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"{name} must be a positive integer, got {value!r}")
    return int(value)


def check_shared(cfg: Any) -> None:
    """Checks common to both configs: ``n_options``, ``gamma``, ``epsilon``, ``temperature``,
    ``termination_reg``, ``max_steps`` (the integer fields are normalised to ``int``)."""
    cfg.n_options = positive_int("n_options", cfg.n_options)
    cfg.max_steps = positive_int("max_steps", cfg.max_steps)
    if not 0.0 <= cfg.gamma <= 1.0:
        raise ValueError(f"gamma must lie in [0, 1], got {cfg.gamma!r}")
    if not 0.0 <= cfg.epsilon <= 1.0:
        raise ValueError(f"epsilon must lie in [0, 1], got {cfg.epsilon!r}")
    if not (math.isfinite(cfg.temperature) and cfg.temperature > 0.0):
        raise ValueError(f"temperature must be a finite number > 0, got {cfg.temperature!r}")
    if not math.isfinite(cfg.termination_reg):
        raise ValueError(f"termination_reg must be finite, got {cfg.termination_reg!r}")


def check_option(state: Any, m: int) -> None:
    """``state`` must be ``None`` or an option index in ``[0, m)``."""
    if state is not None and (isinstance(state, bool) or int(state) != state or not 0 <= state < m):
        raise ValueError(f"state (the running option) must be an option index in [0, {m}), got {state!r}")
