"""The options of the continuation front doors: one validated, immutable settings object.

:class:`ContinuationSettings` holds how a branch (:func:`~orni_casadi.continue_orbit`) or a
curve of special points (:func:`~orni_casadi.continue_bifurcation`) is continued: step
sizes and their control, the corrector's Newton options, where to stop, what to detect. The
front doors take it as ``settings=`` next to their keywords (see
:func:`resolve_settings` for how the two combine) and hand the one resolved object down;
:func:`next_step` is the step control both share, with each front door's constants
(``step_growth``, ``step_shrink``) as explicit settings of its defaults.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import InputError, check_flag

__all__ = ["DETECTABLE", "MAX_STEPS", "STEP_CONTROL", "ContinuationSettings", "check_bounds",
           "check_finite", "check_steps", "next_step", "resolve_settings"]

#: The special points :func:`~orni_casadi.continue_orbit` detects and locates.
DETECTABLE = ("LPC", "PD", "NS", "BP")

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


def _positive(value: Any, name: str) -> float:
    v = check_finite(value, name)
    if not v > 0:
        raise InputError(f"{name}: expected a positive number, got {value!r}")
    return v


def _number(value: Any, name: str) -> float:
    if isinstance(value, bool):
        raise InputError(f"{name}: expected a number, got {value!r}")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name}: expected a number, got {value!r}") from None
    if np.isnan(v):
        raise InputError(f"{name}: expected a number, got {value!r}")
    return v


def _count(value: Any, name: str, least: int) -> int:
    if isinstance(value, (float, np.floating)) and float(value).is_integer():
        value = int(value)  # 8.0 is a count too
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < least:
        kind = "a non-negative integer" if least == 0 else f"an integer >= {least}"
        raise InputError(f"{name}: expected {kind}, got {value!r}")
    return int(value)


@dataclass(frozen=True)
class ContinuationSettings:
    """How a branch or a curve of special points is continued (validated, immutable).

    Every field is optional: None takes the front door's default, given here for
    :func:`~orni_casadi.continue_orbit` / :func:`~orni_casadi.continue_bifurcation`. A
    front door takes the object as ``settings=`` together with its keywords (same names as
    the fields): a keyword given (not None) counts as that field, an option given both ways
    with different values raises :class:`~orni_casadi.errors.InputError` naming it, and a
    field the front door never reads (e.g. ``detect`` for a curve) raises too. (The curve of
    an autonomous orbit, traced by relocation at fixed steps, does not use the step control
    -- ``ds_min``, ``ds_max``, growth and shrink -- nor ``max_iter``.) Change a copy with
    :meth:`with_`. Invalid values raise InputError naming the field and the value.

    Attributes
    ----------
    step : float or None
        Initial arclength step (the node states weighted by θ²/N for a branch; Euclidean in
        z = (x0, p1, p2) for a curve of a forced orbit, the step of p2 for an autonomous
        one). Branches: positive (``direction`` gives the sense); curves: signed, the sign
        is the initial sense of p2. Default 1 % of max(|value|, 1) of the continued
        parameter (p2 for a curve).
    ds_min, ds_max : float or None
        Step bounds (positive). Default ``|step|·ds_min_ratio`` and ``|step|·ds_max_ratio``.
    max_steps : int or None
        Steps in one run, 1 … :data:`MAX_STEPS` (default 100 / 20): K steps give K + 1
        points unless a stop comes first.
    tol : float or None
        Corrector tolerance, positive: on the residual norm for a branch (default the
        orbit's ``tol``); on the step ‖Δz‖∞ ≤ tol·max(1, ‖z‖∞) for a curve of a forced
        orbit, on the secant update of p1 for an autonomous one (default 1e-11).
    max_iter : int or None
        Corrector Newton iterations per point, ≥ 0 (default 8 / 10).
    to : float or None
        Stop when the continued parameter (p2 for a curve) reaches this value; the last
        point is exactly there.
    bounds : (float, float) or None
        Box of the continued parameter (p2 for a curve), low < high; the run stops on it.
    direction : {+1, -1} or None
        Branches: the initial sense of the parameter (default +1).
    detect : tuple of str or None
        Branches: the special points to detect and locate, of :data:`DETECTABLE` (default
        all).
    gate : float or None
        Branches of autonomous orbits: PD/NS are tested only where the trivial multiplier's
        error |μ_trivial − 1| ≤ gate (≥ 0; default 1e-5).
    arclength_scaling : bool or None
        Branches: adapt the state weight θ² of the arclength product (default True; see
        :func:`~orni_casadi.continue_orbit`).
    bounds1 : (float, float) or None
        Curves: the box of the located parameter p1.
    step_growth : tuple of (int, float) or None
        Step control after an accepted point: ``((k_1, g_1), (k_2, g_2), …)`` with
        k_1 < k_2 < …: a point corrected in at most k_i iterations (the first i that
        applies) multiplies the step by g_i ≥ 1, capped at ``ds_max``. Default
        ``((3, 1.5),)`` / ``((3, 1.5), (4, 1.25))``.
    step_shrink : (int, float) or None
        ``(k, f)``: a point that took k or more iterations multiplies the step by
        0 < f ≤ 1, floored at ``ds_min``. Default ``(6, 0.7)`` / ``(7, 0.7)``.
    ds_min_ratio, ds_max_ratio : float or None
        The default step bounds relative to ``|step|`` (default 1e-4 and 20 / 10).
    """

    step: float | None = None
    ds_min: float | None = None
    ds_max: float | None = None
    max_steps: int | None = None
    tol: float | None = None
    max_iter: int | None = None
    to: float | None = None
    bounds: tuple[float, float] | None = None
    direction: int | None = None
    detect: tuple[str, ...] | None = None
    gate: float | None = None
    arclength_scaling: bool | None = None
    bounds1: tuple[float, float] | None = None
    step_growth: tuple[tuple[int, float], ...] | None = None
    step_shrink: tuple[int, float] | None = None
    ds_min_ratio: float | None = None
    ds_max_ratio: float | None = None

    def __post_init__(self) -> None:
        checks = {
            "step": self._check_step,
            "ds_min": _positive, "ds_max": _positive, "tol": _positive,
            "ds_min_ratio": _positive, "ds_max_ratio": _positive,
            "max_steps": check_steps,
            "max_iter": lambda v, name: _count(v, name, 0),
            "to": check_finite,
            "bounds": check_bounds, "bounds1": check_bounds,
            "direction": self._check_direction,
            "detect": self._check_detect,
            "gate": self._check_gate,
            "arclength_scaling": check_flag,
            "step_growth": self._check_growth,
            "step_shrink": self._check_shrink,
        }
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if value is not None:
                object.__setattr__(self, f.name, checks[f.name](value, f.name))

    # ------------------------------------------------------------------ field checks
    @staticmethod
    def _check_step(value: Any, name: str) -> float:
        v = check_finite(value, name)
        if v == 0:
            raise InputError(f"{name}: expected a non-zero number, got {value!r}")
        return v

    @staticmethod
    def _check_direction(value: Any, name: str) -> int:
        if isinstance(value, bool) or value not in (1, -1):
            raise InputError(f"{name}: expected +1 or -1, got {value!r}")
        return int(value)

    @staticmethod
    def _check_detect(value: Any, name: str) -> tuple[str, ...]:
        if isinstance(value, str):
            raise InputError(f"{name}: expected a sequence of kinds of {list(DETECTABLE)}, "
                             f"got {value!r}")
        try:
            kinds = tuple(value)
        except TypeError:
            raise InputError(f"{name}: expected a sequence of kinds of {list(DETECTABLE)}, "
                             f"got {value!r}") from None
        bad = [k for k in kinds if k not in DETECTABLE]
        if bad:
            raise InputError(f"{name}: unknown kinds {bad}; choose from {list(DETECTABLE)}")
        return kinds

    @staticmethod
    def _check_gate(value: Any, name: str) -> float:
        v = _number(value, name)
        if v < 0:
            raise InputError(f"{name}: expected a number >= 0 (inf: never skip), got "
                             f"{value!r}")
        return v

    @staticmethod
    def _check_growth(value: Any, name: str) -> tuple[tuple[int, float], ...]:
        try:
            rules = tuple((k, g) for k, g in value)
        except (TypeError, ValueError):
            raise InputError(f"{name}: expected ((iterations, factor), ...), got "
                             f"{value!r}") from None
        out, last = [], -1
        for k, g in rules:
            k = _count(k, name, 0)
            g = check_finite(g, name)
            if k <= last or g < 1:
                raise InputError(f"{name}: expected increasing iteration counts with "
                                 f"factors >= 1, got {value!r}")
            out.append((k, g))
            last = k
        return tuple(out)

    @staticmethod
    def _check_shrink(value: Any, name: str) -> tuple[int, float]:
        try:
            k, f = value
        except (TypeError, ValueError):
            raise InputError(f"{name}: expected (iterations, factor), got {value!r}") from None
        k, f = _count(k, name, 1), check_finite(f, name)
        if not 0 < f <= 1:
            raise InputError(f"{name}: expected a factor 0 < factor <= 1, got {value!r}")
        return k, f

    # ------------------------------------------------------------------ copies
    def with_(self, **changes: Any) -> ContinuationSettings:
        """A copy with some fields changed (validated like the original).

        Parameters
        ----------
        **changes
            New values of fields (None: back to the front door's default).
        """
        return dataclasses.replace(self, **changes)

    def given(self) -> dict[str, Any]:
        """The fields that are set (not None), by name."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)
                if getattr(self, f.name) is not None}


#: The step-control settings: valid with every front door (they have no keyword).
STEP_CONTROL = ("step_growth", "step_shrink", "ds_min_ratio", "ds_max_ratio")


def resolve_settings(defaults: ContinuationSettings, settings: Any,
                     keywords: Mapping[str, Any], *, front_door: str) -> ContinuationSettings:
    """The settings of one call: the front door's defaults, then the fields of
    ``settings=``, then the keywords given.

    Rules: a keyword given (not None) counts as a field of ``settings``; the same option
    given both ways with different values raises :class:`InputError` naming it (equal values
    are fine); a field of ``settings`` that is neither one of the front door's keywords nor
    a step-control setting (:data:`STEP_CONTROL`) raises too; fields set nowhere keep the
    defaults (None there: the front door derives them from the start point).

    Parameters
    ----------
    defaults : ContinuationSettings
        The front door's defaults.
    settings : ContinuationSettings or None
        The caller's ``settings=``.
    keywords : mapping
        The front door's keyword options by name (None: not given).
    front_door : str
        Its name, for messages.
    """
    if settings is None:
        settings = ContinuationSettings()
    elif not isinstance(settings, ContinuationSettings):
        raise InputError(f"settings: expected a ContinuationSettings, got "
                         f"{type(settings).__name__}")
    given = ContinuationSettings(**{k: v for k, v in keywords.items() if v is not None})
    from_keywords, from_settings = given.given(), settings.given()
    foreign = [k for k in from_settings if k not in keywords and k not in STEP_CONTROL]
    if foreign:
        raise InputError(f"{', '.join(foreign)}: not an option of {front_door} (given in "
                         "settings=)")
    clash = [k for k, v in from_keywords.items() if k in from_settings
             and from_settings[k] != v]
    if clash:
        both = "; ".join(f"{k}={from_keywords[k]!r} and settings.{k}={from_settings[k]!r}"
                         for k in clash)
        raise InputError(f"{', '.join(clash)}: given both as a keyword and in settings= "
                         f"with different values ({both}); give one")
    return defaults.with_(**{**from_settings, **from_keywords})


def next_step(ds: float, iterations: int, settings: ContinuationSettings) -> float:
    """The step after an accepted point: grown after an easy correction, shrunk after a
    hard one (``step_growth``, ``step_shrink``), within [``ds_min``, ``ds_max``].

    Parameters
    ----------
    ds : float
        The current step (positive).
    iterations : int
        Corrector iterations of the accepted point.
    settings : ContinuationSettings
        Resolved settings (step control and bounds set).
    """
    for most, factor in settings.step_growth:
        if iterations <= most:
            return min(ds * factor, settings.ds_max)
    least, factor = settings.step_shrink
    if iterations >= least:
        return max(ds * factor, settings.ds_min)
    return ds
