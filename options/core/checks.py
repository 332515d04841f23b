"""The shared checks of the kernel: one function per kind of number a setting may be.

Each returns the value as a plain Python number or raises a ``ValueError`` that names the
setting, what it must be and the value given.  Every constructor and loop of the library
uses these, so one kind of setting is refused in one wording everywhere.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ["check_count", "check_natural", "check_positive", "check_gamma"]


def check_count(value: Any, what: str, optional: bool = True) -> int | None:
    """A positive integer (a Python or numpy integer, never a bool) as an ``int``; ``None`` too when ``optional``.

    Anything else — ``0``, ``3.0``, ``True``, ``nan``, ``"3"`` — raises ``ValueError``:
    ``"<what> must be a positive integer[ or None], got <value>"``.  The one check of step
    budgets, caps, time limits, counts and sizes; the plain-``int`` case costs one type test.
    """
    if type(value) is int and value >= 1 or (value is None and optional):
        return value
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"{what} must be a positive integer{' or None' if optional else ''}, got {value!r}")
    return int(value)


def check_natural(value: Any, what: str, optional: bool = False) -> int | None:
    """A non-negative integer (a Python or numpy integer, never a bool) as an ``int``; ``None`` too when ``optional``.

    Anything else — ``-1``, ``3.0``, ``True``, ``"3"`` — raises ``ValueError``:
    ``"<what> must be a non-negative integer[ or None], got <value>"``.  The one check of seeds and
    other counts that may be zero, beside :func:`check_count`.
    """
    if value is None and optional:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
        raise ValueError(f"{what} must be a non-negative integer{' or None' if optional else ''}, got {value!r}")
    return int(value)


def check_positive(value: Any, what: str, allow_zero: bool = False) -> float:
    """A finite real number ``> 0`` (``≥ 0`` when ``allow_zero``; a Python or numpy number, never a bool) as a
    ``float``.  Anything else — ``0``, ``nan``, ``inf``, ``True``, ``"1"`` — raises ``ValueError``:
    ``"<what> must be a finite number > 0, got <value>"`` (``≥ 0`` when ``allow_zero``).  The one check of
    step sizes, weights, tolerances and other positive real settings, beside :func:`check_count`."""
    if isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_)):
        v = float(value)
        if math.isfinite(v) and (v >= 0.0 if allow_zero else v > 0.0):
            return v
    raise ValueError(f"{what} must be a finite number {'≥' if allow_zero else '>'} 0, got {value!r}")


def check_gamma(gamma: Any, who: str = "gamma") -> float:
    """``gamma`` as a float; :class:`ValueError` unless it is a finite real number in ``(0, 1]``.

    The one check of a discount, shared by :func:`~options.execution.run_option`,
    :class:`options.env.OptionsEnv` and the skill learners.
    bool, complex, strings and NaN are refused.
    """
    if type(gamma) is float and 0.0 < gamma <= 1.0:  # the common case, without further cost
        return gamma
    if isinstance(gamma, (int, float, np.integer, np.floating)) and not isinstance(gamma, (bool, np.bool_)):
        g = float(gamma)
        if 0.0 < g <= 1.0:  # NaN fails both comparisons
            return g
    raise ValueError(f"{who} must be a finite number in (0, 1], got {gamma!r}")
