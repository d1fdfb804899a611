"""Degenerate "periodic orbits": a collapsed period, an equilibrium, a multiple of the period.

Newton's method on the periodicity conditions of an *autonomous* system has trivial
solutions that satisfy every equation and are not periodic orbits: a period that collapses to
zero (the flow over a vanishing time is the identity, from any state), and an equilibrium
(f(x*) = 0 repeats itself with every period). Both show as an orbit whose length
∮‖f‖ dt ≈ T · mean_k ‖f(x_k)‖ is negligible against the scale of the states. A forced system
has a fixed period, and a constant solution of it (y ≡ 0 of the Mathieu equation) is a
legitimate periodic orbit: it is never refused here.

A converged orbit of an autonomous system can also go around the cycle k > 1 times (a period
guess far above the true one): that is a correct periodic solution, but its *minimal* period is
T/k, which :func:`minimal_period_note` reports.

Weakness: the tests need a scale of the states; the default is max(1, max_k ‖x_k‖∞), so an
orbit whose states are all far below 1 in the system's units (a genuine cycle of amplitude
1e-7) is taken for an equilibrium unless a smaller ``scale`` is given.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from ..errors import InputError
from ..system import PeriodicSystem
from .newton import NewtonReport

__all__ = ["RELATIVE_LENGTH", "check_degenerate", "checked_report", "degeneracy_message",
           "minimal_period_note"]

#: An autonomous orbit whose length T · mean‖f‖ is at most this fraction of the state scale is
#: degenerate (a point, not a cycle).
RELATIVE_LENGTH = 1e-6


def _prepare(system: PeriodicSystem, nodes: Sequence[Sequence[float]] | np.ndarray,
             period: float, p_values: Sequence[float] | None
             ) -> tuple[np.ndarray, float, np.ndarray]:
    if not isinstance(system, PeriodicSystem):
        raise InputError(f"system: expected a PeriodicSystem, got {type(system).__name__}")
    arr = np.asarray(nodes, dtype=float)
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != system.n_x or arr.shape[0] < 1:
        raise InputError(f"nodes: expected shape (N, {system.n_x}), got {arr.shape}")
    period = float(period)
    if not np.isfinite(period):
        raise InputError(f"period: expected a finite number, got {period}")
    p = np.asarray(system.p_values if p_values is None else p_values, dtype=float)
    return arr, period, p


def _scale(nodes: np.ndarray, scale: float | None) -> float:
    if scale is None:
        return max(1.0, float(np.max(np.abs(nodes)))) if np.all(np.isfinite(nodes)) else 1.0
    scale = float(scale)
    if not (np.isfinite(scale) and scale > 0):
        raise InputError(f"scale: expected a positive finite number, got {scale}")
    return scale


def degeneracy_message(system: PeriodicSystem, nodes: Sequence[Sequence[float]] | np.ndarray,
                       period: float, *, t0: float = 0.0,
                       p_values: Sequence[float] | None = None, scale: float | None = None
                       ) -> str | None:
    """Why a solved "orbit" of an autonomous system is not a periodic orbit, or None.

    Parameters
    ----------
    system : PeriodicSystem
        The system the orbit was solved for. Forced systems always give None (a constant
        solution of a forced system is a legitimate periodic orbit).
    nodes : array (N, n) or (n,)
        Node states along the orbit (shooting nodes, collocation element starts).
    period : float
        The solved period T (units of the system's time).
    t0 : float
        Time of the first node (the nodes are taken equally spaced over [t0, t0 + T)).
    p_values : array (n_p,), optional
        Parameter values (default ``system.p_values``).
    scale : float, optional
        Scale of the states the length of the orbit is compared with (default
        max(1, max_k ‖x_k‖∞)).

    Returns
    -------
    str or None
        A message for a refused orbit — the period collapsed, or the nodes sit at an
        equilibrium (with its location) — else None.
    """
    arr, period, p = _prepare(system, nodes, period, p_values)
    if not system.autonomous:
        return None
    sc = _scale(arr, scale)
    if period <= 0:
        return f"not a periodic orbit: the period collapsed to T = {period:.3g}"
    tk = float(t0) + period * np.arange(arr.shape[0]) / arr.shape[0]
    with np.errstate(all="ignore"):
        speeds = np.array([np.linalg.norm(system.rhs(t, x, p)) for t, x in zip(tk, arr,
                                                                               strict=True)])
    if not np.all(np.isfinite(speeds)):
        return None  # not degenerate, broken: the caller's own checks report it
    length = period * float(np.mean(speeds))
    if length > RELATIVE_LENGTH * sc:
        return None
    # Negligible length: an equilibrium if f is negligible against its own Jacobian's scale
    # there, otherwise a period that shrank to nothing.
    jac = np.asarray(system.jac_x(tk[0], arr[0], p), dtype=float)
    rate = max(float(np.linalg.norm(jac, 2)), 1e-300)
    if float(np.max(speeds)) <= RELATIVE_LENGTH * rate * sc:
        where = ", ".join(f"{n} = {v:.6g}" for n, v in zip(system.state_names,
                                                             np.mean(arr, axis=0),
                                                             strict=True))
        return (f"not a periodic orbit: the nodes sit at an equilibrium ({where}; "
                f"max |f| = {float(np.max(speeds)):.2e}), where every period T satisfies "
                f"the periodicity conditions (here T = {period:.6g}); start from a state on "
                "the cycle, away from the equilibrium")
    return (f"not a periodic orbit: the period collapsed to T = {period:.3g} (the orbit's "
            f"length T·|f| = {length:.2e} is negligible against the state scale {sc:.3g}); "
            "give a period guess nearer the true one")


def minimal_period_note(system: PeriodicSystem, nodes: Sequence[Sequence[float]] | np.ndarray,
                        period: float, *, t0: float = 0.0,
                        p_values: Sequence[float] | None = None, scale: float | None = None,
                        max_multiple: int = 8, rtol: float = 1e-5) -> str | None:
    """A note when an autonomous orbit's minimal period is T/k for some k > 1, else None.

    The state is integrated (rk8, 200 steps per period) from the first node over T/k for
    k = ``max_multiple`` … 2; the largest k whose end state returns to the first node within
    ``rtol`` times the state scale is reported.

    Parameters
    ----------
    system : PeriodicSystem
        The system the orbit was solved for (forced systems give None).
    nodes : array (N, n) or (n,)
        Node states along the orbit; the first one is the state at ``t0``.
    period : float
        The solved period T.
    t0 : float
        Time of the first node.
    p_values : array (n_p,), optional
        Parameter values (default ``system.p_values``).
    scale : float, optional
        State scale of the return test (default max(1, max_k ‖x_k‖∞)).
    max_multiple : int
        Largest k tried.
    rtol : float
        Return tolerance relative to the state scale.

    Returns
    -------
    str or None
        ``"note: …"`` naming k and the minimal period, or None.
    """
    from ..integrators import simulate

    arr, period, p = _prepare(system, nodes, period, p_values)
    if not system.autonomous or not period > 0 or not np.all(np.isfinite(arr)):
        return None
    if int(max_multiple) != max_multiple or max_multiple < 2:
        raise InputError(f"max_multiple: expected an integer >= 2, got {max_multiple!r}")
    sc = _scale(arr, scale)
    x0 = arr[0]
    # One simulation of the period on a grid that contains every T/k, k = 2 … max_multiple.
    fractions = sorted({i / k for k in range(2, int(max_multiple) + 1) for i in range(1, k)})
    grid = float(t0) + period * np.array([0.0, *fractions])
    steps = max(1, int(np.ceil(200 / len(grid))))
    xs = simulate(system.replace(p_values=p), x0, grid, steps_per_interval=steps)
    index = {f: i + 1 for i, f in enumerate(fractions)}
    for k in range(int(max_multiple), 1, -1):
        xk = xs[index[1 / k]]
        if np.all(np.isfinite(xk)) and float(np.max(np.abs(xk - x0))) <= rtol * sc:
            return (f"note: the orbit closes after T/{k} = {period / k:.6g} already: its "
                    f"minimal period is T/{k}, and the solved period T = {period:.6g} goes "
                    f"around it {k} times")
    return None


def check_degenerate(system: PeriodicSystem, nodes: np.ndarray, period: float, t0: float,
                     message: str) -> tuple[bool, str]:
    """The solvers' hook: ``(converged, message)`` for an orbit whose equations are solved.

    A degenerate orbit (:func:`degeneracy_message`) becomes ``(False, <why>)``; an orbit
    whose minimal period is T/k keeps ``converged`` and gets the note appended to ``message``.

    Parameters
    ----------
    system : PeriodicSystem
        The system solved for.
    nodes : ndarray (N, n)
        The solved node states.
    period : float
        The solved period.
    t0 : float
        Time of the first node.
    message : str
        The solver's message for the converged equations.

    Returns
    -------
    tuple of (bool, str)
        Whether the orbit stands as converged, and its message.
    """
    why = degeneracy_message(system, nodes, period, t0=t0)
    if why is not None:
        return False, f"{why} (the equations are solved: {message})"
    note = minimal_period_note(system, nodes, period, t0=t0)
    return True, message if note is None else f"{message}; {note}"


def checked_report(report: NewtonReport, system: PeriodicSystem, nodes: np.ndarray,
                   period: float, t0: float) -> NewtonReport:
    """``report`` with :func:`check_degenerate` applied when its equations are solved.

    Parameters
    ----------
    report : NewtonReport
        The Newton driver's report of an orbit solve.
    system : PeriodicSystem
        The system solved for.
    nodes : ndarray (N, n)
        The solved node states.
    period : float
        The solved period.
    t0 : float
        Time of the first node.

    Returns
    -------
    NewtonReport
        ``report`` itself, or a copy with ``converged`` and ``message`` replaced.
    """
    if not report.converged:
        return report
    converged, message = check_degenerate(system, nodes, period, t0, report.message)
    if converged == report.converged and message == report.message:
        return report
    return replace(report, converged=converged, message=message)
