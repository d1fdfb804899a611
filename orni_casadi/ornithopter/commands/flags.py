"""Checks of the numeric command-line flags of the ``orni`` commands, and their bounds.

Every numeric flag is checked before any work starts: finite, inside its range, an integer
where one is expected. The error names the flag, the value and the range (and, for a bound set
by what the machine can do, why), e.g. ``--speed: expected a finite value in [0, 100] m/s, got
1e+300``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from ...errors import InputError

__all__ = ["FREE_FLIGHT_SAMPLES_MAX", "LIMITS", "check_flag", "check_flags",
           "check_free_flight_length", "non_finite"]

#: Free-flight samples ``orni analyze`` holds in memory (6 states, the reference and the
#: errors, a few hundred bytes a sample, plus the mapped CasADi call that computes them).
FREE_FLIGHT_SAMPLES_MAX = 250_000

#: flag -> (lower, upper, integer, unit, lower bound open, why the upper bound)
LIMITS: dict[str, tuple[float | None, float | None, bool, str, bool, str]] = {
    "segments": (1, 1000, True, "", False,
                 "each segment adds a dense block and an integrator call to every Newton step"),
    "samples": (2, 100_000, True, "", False, "all samples are evaluated in one mapped call"),
    "speed": (0.0, 100.0, False, "m/s", False,
              "the quasi-steady aerodynamics are a low-speed model"),
    "alpha": (-90.0, 90.0, False, "deg", False, ""),
    "duration": (0.0, None, False, "s", True, ""),
    "elements": (1, 500, True, "", False,
                 "the NLP grows with the elements; 500 take minutes and gigabytes"),
    "max_iter": (0, 100_000, True, "", False, ""),
    "gamma": (-90.0, 90.0, False, "deg", True, ""),
    "max_spectral_radius": (0.0, 1e3, False, "", True, ""),
    "smoothing": (0.0, 1e3, False, "W", True, ""),
    "max_gamma": (0.0, 90.0, False, "deg", True, ""),
    "mu": (-1e3, 1e3, False, "", False, ""),
    "rate": (-180.0, 180.0, False, "deg/s", False,
             "half a turn a second is beyond a flapping vehicle's bank limits"),
    "max_evaluations": (1, 2000, True, "", False,
                        "each evaluation is a trim and often its second-order sensitivities "
                        "(seconds)"),
}


def _describe(lo: float | None, hi: float | None, integer: bool, unit: str,
              lo_open: bool) -> str:
    kind = "an integer" if integer else "a finite value"
    u = f" {unit}" if unit else ""
    if integer and lo == 1 and not lo_open:
        return "a positive integer" + (f" <= {hi:g}" if hi is not None else "")
    if lo is not None and hi is not None:
        return f"{kind} in {'(' if lo_open else '['}{lo:g}, {hi:g}]{u}"
    if lo is not None:
        return f"{kind} {'>' if lo_open else '>='} {lo:g}{u}"
    if hi is not None:
        return f"{kind} <= {hi:g}{u}"
    return kind + u


def check_flag(value: Any, flag: str, *, lo: float | None = None, hi: float | None = None,
               integer: bool = False, unit: str = "", lo_open: bool = False,
               why: str = "") -> Any:
    """Return ``value`` if it is a finite number in range, else raise :class:`InputError`.

    Parameters
    ----------
    value : int, float or None
        The parsed flag (None, a flag left at no default, passes).
    flag : str
        Its name as typed, e.g. ``"--speed"``.
    lo, hi : float, optional
        Bounds (inclusive, unless ``lo_open``).
    integer : bool
        Whether an integer is expected.
    unit : str
        Unit for the message.
    lo_open : bool
        Exclude ``lo`` itself.
    why : str
        Why the upper bound exists (added to the message when it is exceeded).

    Returns
    -------
    int, float or None
        ``value``.

    Raises
    ------
    InputError
        Non-finite, out of range, or not an integer; the message names ``flag``.
    """
    if value is None:
        return None
    expect = _describe(lo, hi, integer, unit, lo_open)
    bad = isinstance(value, bool) or not isinstance(value, (int, float))
    if not bad:
        v = float(value)
        bad = (not math.isfinite(v) or (integer and v != int(v))
               or (lo is not None and (v < lo or (lo_open and v <= lo))))
        if not bad and hi is not None and v > hi:
            reason = f" ({why})" if why else ""
            raise InputError(f"{flag}: expected {expect}{reason}, got {value!r}")
    if bad:
        raise InputError(f"{flag}: expected {expect}, got {value!r}")
    return value


def check_flags(args: Any, names: Sequence[str] | None = None) -> None:
    """Check the numeric flags of a parsed command line against :data:`LIMITS`.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed arguments; attributes that are absent or None are skipped.
    names : sequence of str, optional
        The flags (attribute names) to check (default: every one in :data:`LIMITS`).

    Raises
    ------
    InputError
        For the first flag out of its range.
    """
    for name in names or LIMITS:
        if not hasattr(args, name):
            continue
        lo, hi, integer, unit, lo_open, why = LIMITS[name]
        check_flag(getattr(args, name), "--" + name.replace("_", "-"), lo=lo, hi=hi,
                   integer=integer, unit=unit, lo_open=lo_open, why=why)


def check_free_flight_length(duration: float, frequency: float, segments: int,
                             samples_per_segment: int = 4) -> int:
    """The number of free-flight samples of ``duration``, refused above the memory bound.

    Parameters
    ----------
    duration : float
        Simulated time [s].
    frequency : float
        Flapping frequency [Hz] (one period is ``segments * samples_per_segment`` samples).
    segments : int
        Shooting segments per period.
    samples_per_segment : int
        Samples per segment.

    Returns
    -------
    int
        The number of samples.

    Raises
    ------
    InputError
        Above :data:`FREE_FLIGHT_SAMPLES_MAX` (names ``--duration``, the bound and the longest
        duration that fits).
    """
    per_second = frequency * segments * samples_per_segment
    n = duration * per_second
    if n > FREE_FLIGHT_SAMPLES_MAX:
        raise InputError(
            f"--duration: {duration:g} s needs {n:.3g} samples ({per_second:.4g} per second); "
            f"at most {FREE_FLIGHT_SAMPLES_MAX} are held in memory, i.e. "
            f"{FREE_FLIGHT_SAMPLES_MAX / per_second:.4g} s with this problem")
    return int(math.ceil(n))


def non_finite(values: dict[str, Any]) -> list[str]:
    """Names of the entries holding a NaN or an infinity (numbers, or nested lists of them).

    Parameters
    ----------
    values : dict
        Headline results by name.

    Returns
    -------
    list of str
        The names whose value is, or contains, a non-finite number.
    """
    def bad(v: Any) -> bool:
        if isinstance(v, bool) or v is None:
            return False
        if isinstance(v, (int, float)):
            return not math.isfinite(v)
        if isinstance(v, complex):
            return not (math.isfinite(v.real) and math.isfinite(v.imag))
        if isinstance(v, (list, tuple)):
            return any(bad(x) for x in v)
        try:
            import numpy as np

            arr = np.asarray(v, dtype=complex)
            return not bool(np.all(np.isfinite(arr)))
        except (TypeError, ValueError):
            return False

    return [k for k, v in values.items() if bad(v)]
