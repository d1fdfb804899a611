"""The front door of the orbit solvers: :func:`find_periodic_orbit`, one call for either
discretisation.

It sits above both (:mod:`.shooting` and :mod:`.collocation`), so neither imports the other
for the dispatch: the orbit protocol (:mod:`.base`) is below both, collocation builds on
shooting (its error estimate and shooting views), this module on the two.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from ..discretization import Collocation, Discretization, shooting_from_keywords
from ..system import PeriodicSystem
from .base import Orbit
from .collocation import find_periodic_orbit_collocation
from .newton import Globalization
from .shooting import find_periodic_orbit_shooting

__all__ = ["find_periodic_orbit"]


def find_periodic_orbit(
    system: PeriodicSystem,
    x0: Sequence[float] | np.ndarray,
    *,
    period: float | None = None,
    discretization: Discretization | str | None = None,
    segments: int | None = None,
    integrator: str | None = None,
    steps_per_segment: int | None = None,
    compiled: bool | str | None = None,
    t0: float = 0.0,
    tol: float = 1e-10,
    max_iter: int = 50,
    line_search: bool | str | Globalization = "dogleg",
    min_step: float | None = None,
    settle: int | str = "auto",
    error_threshold: float | None = None,
    raise_on_failure: bool = False,
    callback: Callable[[int, float], None] | None = None,
) -> Orbit:
    """Find a periodic orbit by multiple shooting (or collocation) and Newton's method.

    The front door: the discretisation from ``discretization=`` and the shooting shorthands
    (:func:`~orni_casadi.discretization.shooting_from_keywords`), then
    :func:`~orni_casadi.orbits.shooting.find_periodic_orbit_shooting` on a ``Shooting`` grid
    or :func:`~orni_casadi.orbits.collocation.find_periodic_orbit_collocation` on a
    ``Collocation`` mesh (settling, a start from a shooting orbit and mesh adaptation as the
    ``Collocation`` says).

    Parameters
    ----------
    system : PeriodicSystem
        Forced (fixed ``system.period``) or autonomous (period unknown).
    x0 : array (n,) or (segments, n)
        Guess of the state at ``t0`` (nodes from a simulation of one period), or guesses of all
        node states.
    period : float, optional
        Guess of the period (required for autonomous systems; for forced systems it must be
        omitted or equal to ``system.period``).
    discretization : Shooting, Collocation or {"shooting", "collocation"}, optional
        The transcription; default ``Shooting()`` (20 segments, rk8 with error-controlled
        steps). A collocation discretisation is solved by
        :func:`find_periodic_orbit_collocation`.
    segments : int, optional
        Shorthand for ``Shooting(segments=…)``: number of shooting segments N (equal length).
    integrator : str, optional
        Shorthand for ``Shooting(integrator=…)``, one of
        :data:`orni_casadi.integrators.INTEGRATORS`.
    steps_per_segment : int, optional
        Shorthand for ``Shooting(steps=…)``: fixed integrator steps per segment (no error
        control).
    compiled : bool or {"inline", "rhs"}, optional
        Shorthand for ``Shooting(compiled=…)``: run the segment maps as compiled code.
    t0 : float
        Time of the first node (forced systems: the phase of the forcing).
    tol : float
        Convergence when ‖r‖₂ ≤ tol (r: all shooting defects, units of the states).
    max_iter : int
        Maximum Newton iterations (per attempt, see ``settle``).
    line_search : bool, str or Globalization
        ``"dogleg"`` (default): Powell's dogleg trust region
        (:class:`~orni_casadi.orbits.TrustRegionDogleg`); ``True`` or ``"armijo"``: Armijo
        backtracking on ½‖r‖² (:class:`~orni_casadi.orbits.ArmijoLineSearch`); ``False``: full
        Newton steps; or a globalisation object.
    min_step : float, optional
        Smallest step of the Armijo line search before it gives up (default 2⁻¹²); only
        with ``line_search="armijo"`` or True (given with the dogleg trust region, the
        default, it raises :class:`~orni_casadi.errors.InputError`).
    settle : int or "auto"
        Periods of plain simulation from ``x0`` before Newton starts (puts the nodes near an
        attracting orbit). ``"auto"`` (default): Newton from the guess first (for a forced
        system at most 15 iterations when ``max_iter`` allows settling); if that fails and
        ``max_iter`` ≥ 10, Newton again after settling 8 and then 40 periods. ``message`` says
        what was done.
    error_threshold : float, optional
        Largest accepted estimated error of the orbit, relative to its scale (see
        :class:`~orni_casadi.orbits.base.ErrorEstimate`); default
        :data:`~orni_casadi.orbits.base.ERROR_THRESHOLD`; ``float("inf")`` accepts any.
        A solve whose estimate exceeds it is reported as not converged.
    raise_on_failure : bool
        Raise :class:`ConvergenceError` instead of returning a non-converged orbit.
    callback : callable, optional
        Called as ``callback(iteration, residual_norm)`` after each iteration (progress).

    Returns
    -------
    PeriodicOrbit
        (:class:`CollocationOrbit` for a collocation discretisation.) Check ``converged``; a
        non-converged orbit carries the last iterate and ``message``. ``error_estimate`` holds
        the estimated error of the period and the states.
    """
    disc = shooting_from_keywords(discretization, segments, integrator, steps_per_segment,
                                  compiled)
    if isinstance(disc, Collocation):
        return find_periodic_orbit_collocation(
            system, x0, period=period, discretization=disc, t0=t0, tol=tol, max_iter=max_iter,
            line_search=line_search, min_step=min_step, error_threshold=error_threshold,
            raise_on_failure=raise_on_failure, callback=callback, settle=settle)
    return find_periodic_orbit_shooting(
        system, x0, discretization=disc, period=period, t0=t0, tol=tol, max_iter=max_iter,
        line_search=line_search, min_step=min_step, settle=settle,
        error_threshold=error_threshold, raise_on_failure=raise_on_failure, callback=callback)
