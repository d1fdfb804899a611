"""Brent's root finder, as ``scipy.optimize.brentq`` computes it, without importing
``scipy.optimize`` (a sixth of a second of every cold start that continues a branch).

The iteration is that of scipy's C routine (``brentq.c``, after Brent's *Algorithms for
minimization without derivatives*, 1973): the same trial points in the same order, so the
located points are those scipy's ``brentq`` gives.
"""

from __future__ import annotations

import math
from collections.abc import Callable

__all__ = ["brentq"]

#: The smallest relative tolerance scipy's brentq accepts (4 machine epsilons).
RTOL_MIN = 4 * 2.220446049250313e-16


def brentq(f: Callable[[float], float], a: float, b: float, *, xtol: float = 2e-12,
           rtol: float = RTOL_MIN, maxiter: int = 100) -> float:
    """A root of ``f`` in the bracket [a, b] (f(a) and f(b) of opposite signs).

    Parameters
    ----------
    f : callable
        ``f(x) -> float``, continuous on the bracket.
    a, b : float
        The bracket.
    xtol, rtol : float
        Tolerances: the iteration stops when the bracket's half width is below
        (xtol + rtol |x|)/2 at the current iterate x.
    maxiter : int
        Iterations after the two evaluations at the ends.

    Raises
    ------
    ValueError
        f(a) and f(b) of the same sign, a NaN value of f, or bad tolerances (as scipy).
    RuntimeError
        No convergence within ``maxiter`` iterations.
    """
    if xtol <= 0:
        raise ValueError(f"xtol too small ({xtol:g} <= 0)")
    if rtol < RTOL_MIN:
        raise ValueError(f"rtol too small ({rtol:g} < {RTOL_MIN:g})")

    def fx(x: float) -> float:
        v = float(f(x))
        if math.isnan(v):
            raise ValueError(f"The function value at x={x:f} is NaN; solver cannot continue.")
        return v

    xpre, xcur = float(a), float(b)
    xblk = fblk = spre = scur = 0.0
    fpre, fcur = fx(xpre), fx(xcur)
    if fpre == 0:
        return xpre
    if fcur == 0:
        return xcur
    if math.copysign(1.0, fpre) == math.copysign(1.0, fcur):
        raise ValueError("f(a) and f(b) must have different signs")
    for _ in range(maxiter):
        if fpre != 0 and fcur != 0 and math.copysign(1.0, fpre) != math.copysign(1.0, fcur):
            xblk, fblk = xpre, fpre
            spre = scur = xcur - xpre
        if abs(fblk) < abs(fcur):
            xpre, xcur, xblk = xcur, xblk, xcur
            fpre, fcur, fblk = fcur, fblk, fcur
        delta = (xtol + rtol * abs(xcur)) / 2
        sbis = (xblk - xcur) / 2
        if fcur == 0 or abs(sbis) < delta:
            return xcur
        if abs(spre) > delta and abs(fcur) < abs(fpre):
            if xpre == xblk:  # interpolate
                stry = -fcur * (xcur - xpre) / (fcur - fpre)
            else:  # extrapolate (inverse quadratic)
                dpre = (fpre - fcur) / (xpre - xcur)
                dblk = (fblk - fcur) / (xblk - xcur)
                stry = -fcur * (fblk * dblk - fpre * dpre) / (dblk * dpre * (fblk - fpre))
            if 2 * abs(stry) < min(abs(spre), 3 * abs(sbis) - delta):  # a good short step
                spre, scur = scur, stry
            else:
                spre = scur = sbis
        else:
            spre = scur = sbis
        xpre, fpre = xcur, fcur
        xcur += scur if abs(scur) > delta else (delta if sbis > 0 else -delta)
        fcur = fx(xcur)
    raise RuntimeError(f"Failed to converge after {maxiter} iterations, value is {xcur}")
