"""Checked options of the continuation front doors."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..errors import InputError

__all__ = ["MAX_STEPS", "check_bounds", "check_finite", "check_steps"]

#: Most continuation steps in one direction (a branch that needs more is a sign of a step
#: size far too small for it).
MAX_STEPS = 100_000


def check_steps(max_steps: Any, name: str = "max_steps") -> int:
    """A number of continuation steps: an integer 1 … :data:`MAX_STEPS`.

    Parameters
    ----------
    max_steps : int
        The value to check.
    name : str
        Argument name for the message.
    """
    if isinstance(max_steps, bool) or not isinstance(max_steps, (int, np.integer)) \
            or not 1 <= max_steps <= MAX_STEPS:
        raise InputError(f"{name}: expected a positive integer <= {MAX_STEPS}, got "
                         f"{max_steps!r}")
    return int(max_steps)


def check_finite(value: Any, name: str) -> float | None:
    """``value`` as a float (None stays None); NaN and ±inf are refused, naming ``name``.

    Parameters
    ----------
    value : float or None
        The value to check.
    name : str
        Argument name for the message.
    """
    if value is None:
        return None
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name}: expected a number, got {value!r}") from None
    if not np.isfinite(v):
        raise InputError(f"{name}: expected a finite number, got {value!r}")
    return v


def check_bounds(bounds: Any, name: str = "bounds") -> tuple[float, float] | None:
    """``(low, high)`` as floats with low < high (infinite ends allowed), or None; errors
    name the argument.

    Parameters
    ----------
    bounds : (float, float) or None
        The box.
    name : str
        Argument name for the message.
    """
    if bounds is None:
        return None
    try:
        lo, hi = (float(b) for b in bounds)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name}: expected (low, high), got {bounds!r}") from exc
    if not lo < hi:
        raise InputError(f"{name}: expected low < high, got {bounds!r}")
    return lo, hi
