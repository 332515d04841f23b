"""The shared checks of the kernel: one function per kind of number a setting may be.

Each returns the value as a plain Python number or raises a ``ValueError`` that names the
setting, the value given and what it must be.  Each is a declaration of :mod:`worlds.validation`
(``integer(ge=1)``, ``real(gt=0)``, …) with a fast path for the common case, so a setting checked
here and one declared on a constructor are refused in the same wording.
"""

from __future__ import annotations

from typing import Any

from worlds.validation import check, integer, real
from worlds.validation import optional as optional_

__all__ = ["check_count", "check_natural", "check_positive", "check_gamma"]


_COUNT, _NATURAL, _POSITIVE, _NON_NEGATIVE, _DISCOUNT = (integer(ge=1), integer(ge=0), real(gt=0), real(ge=0),
                                                       real(gt=0, le=1))


def check_count(value: Any, what: str, optional: bool = True) -> int | None:
    """A positive integer (a Python or numpy integer, never a bool) as an ``int``; ``None`` too when ``optional``.

    Anything else — ``0``, ``3.0``, ``True``, ``nan``, ``"3"`` — is refused by the declaration
    ``integer(ge=1)`` (:func:`worlds.validation.check`): ``"<what> = <value>: must be an integer ≥ 1[ or
    None]"``.  The one check of step budgets, caps, time limits, counts and sizes; the plain-``int`` case
    costs one type test.
    """
    if type(value) is int and value >= 1 or (value is None and optional):
        return value
    return check(value, optional_(_COUNT) if optional else _COUNT, what)


def check_natural(value: Any, what: str, optional: bool = False) -> int | None:
    """A non-negative integer (a Python or numpy integer, never a bool) as an ``int``; ``None`` too when ``optional``.

    Anything else — ``-1``, ``3.0``, ``True``, ``"3"`` — is refused by the declaration ``integer(ge=0)``.
    The one check of seeds and other counts that may be zero, beside :func:`check_count`.
    """
    if value is None and optional:
        return None
    return check(value, optional_(_NATURAL) if optional else _NATURAL, what)


def check_positive(value: Any, what: str, allow_zero: bool = False) -> float:
    """A finite real number ``> 0`` (``≥ 0`` when ``allow_zero``; a Python or numpy number, never a bool) as a
    ``float``.  Anything else — ``0``, ``nan``, ``inf``, ``True``, ``"1"`` — is refused by the declaration
    ``real(gt=0)`` (``real(ge=0)``).  The one check of step sizes, weights, tolerances and other positive real
    settings, beside :func:`check_count`."""
    return check(value, _NON_NEGATIVE if allow_zero else _POSITIVE, what)


def check_gamma(gamma: Any, who: str = "gamma") -> float:
    """``gamma`` as a float if it is a finite real number in ``(0, 1]`` (the declaration ``real(gt=0, le=1)``).

    The one check of a discount, shared by :func:`~options.execution.run_option`,
    :class:`options.env.OptionsEnv` and the skill learners; the common case (a float in range) costs two
    comparisons.  bool, complex, strings and NaN are refused.
    """
    if type(gamma) is float and 0.0 < gamma <= 1.0:  # the common case, without further cost
        return gamma
    return check(gamma, _DISCOUNT, who)
