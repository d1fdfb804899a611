"""Curves of special points (PD, NS, LPC) in two parameters.

The curve is traced in steps of the second parameter: a secant predictor in the first
parameter (and the orbit), then the point is relocated at the new value of the second
parameter by the secant method on the same smooth test function as one-parameter location
(the critical multiplier's distance to −1 or to the unit circle, or ∏(μ − 1) for a fold of a
forced orbit), with the orbit re-solved by Newton at each trial. Weakness: not the minimally
augmented system of Govaerts — the curve cannot pass a fold with respect to the second
parameter (the run stops there and says so).
"""

from __future__ import annotations

import time

import numpy as np

from ..errors import InputError
from ..orbits.shooting import find_periodic_orbit
from ..stability.floquet import floquet
from .branch import Bifurcation, Branch
from .palc import _check_bounds, _check_steps, _is_real

__all__ = ["continue_bifurcation"]


def _test(kind: str, mult: np.ndarray, trivial: int | None) -> float:
    mu = mult if trivial is None else np.delete(mult, trivial)
    if kind == "PD":
        return float(np.prod((mu + 1.0) / (1.0 + np.abs(mu))).real)
    if kind == "NS":
        c = mu[~_is_real(mu)]
        if not c.size:
            return np.nan
        lm = np.log(np.abs(c))
        return float(lm[np.argmin(np.abs(lm))])
    return float(np.prod((mu - 1.0) / (1.0 + np.abs(mu))).real)


def continue_bifurcation(
    bifurcation: Bifurcation,
    parameters: tuple[str, str],
    *,
    to: float | None = None,
    bounds: tuple[float, float] | None = None,
    step: float | None = None,
    max_steps: int | None = None,
    tol: float = 1e-12,
) -> Branch:
    """Trace a located PD, NS or LPC point in two parameters.

    Parameters
    ----------
    bifurcation : Bifurcation
        A point located by :func:`continue_orbit` in ``parameters[0]``.
    parameters : (str, str)
        The located point's parameter and the second parameter, which is stepped.
    to : float, optional
        Stop when the second parameter reaches this value.
    bounds : (float, float), optional
        Box of the second parameter.
    step : float, optional
        Step of the second parameter (signed; default 1 % of max(|p2|, 1)).
    max_steps : int, optional
        Steps (default 20).
    tol : float
        Relocation stops when the secant update of the first parameter is below
        ``tol·max(1, |p1|)``.

    Returns
    -------
    Branch
        ``values`` (M, 2) in the order of ``parameters``; ``kind`` ``"PD curve"`` etc.
    """
    if not isinstance(bifurcation, Bifurcation) or bifurcation.kind not in ("PD", "NS", "LPC"):
        raise InputError(f"bifurcation: expected a PD, NS or LPC point, got {bifurcation!r}")
    try:
        p1, p2 = parameters
    except (TypeError, ValueError) as exc:
        raise InputError(f"parameters: expected (p1, p2), got {parameters!r}") from exc
    if p1 != bifurcation.parameter:
        raise InputError(f"parameters: the first must be the point's parameter "
                         f"{bifurcation.parameter!r}, got {p1!r}")
    kind = bifurcation.kind
    orbit = bifurcation.orbit
    system = orbit.system
    i1, i2 = system.param_index([p1, p2])
    ms = _check_steps(20 if max_steps is None else max_steps)
    lo, hi = _check_bounds(bounds) or (-np.inf, np.inf)
    pv = np.array(orbit.p_values, dtype=float)
    dstep = 0.01 * max(abs(pv[i2]), 1.0) if step is None else float(step)
    if not (np.isfinite(dstep) and dstep != 0):
        raise InputError(f"step: expected a non-zero number, got {step!r}")
    disc = orbit.discretization
    started = time.perf_counter()

    def solve(v1, v2, guess):
        p = pv.copy()
        p[i1], p[i2] = v1, v2
        o = find_periodic_orbit(system.replace(p_values=p), guess.nodes,
                                period=guess.period if system.autonomous else None,
                                discretization=disc, t0=guess.t0, tol=orbit.tol)
        if not o.converged:
            return None, None
        fl = floquet(o)
        return o, fl

    def relocate(v1, v2, guess):
        o, fl = solve(v1, v2, guess)
        if o is None:
            return None
        f0 = _test(kind, fl.multipliers, fl.trivial_index)
        h = 1e-6 * max(1.0, abs(v1))
        va, fa = v1, f0
        vb = v1 + h
        ob, flb = solve(vb, v2, o)
        if ob is None:
            return None
        fb = _test(kind, flb.multipliers, flb.trivial_index)
        for _ in range(30):
            if not np.isfinite(fa) or not np.isfinite(fb) or fb == fa:
                return None
            vc = vb - fb * (vb - va) / (fb - fa)
            oc_, flc = solve(vc, v2, ob)
            if oc_ is None:
                return None
            va, fa = vb, fb
            vb, ob, flb = vc, oc_, flc
            fb = _test(kind, flc.multipliers, flc.trivial_index)
            if abs(vb - va) <= tol * max(1.0, abs(vb)):
                return vb, ob, flb
        return None

    first = relocate(float(pv[i1]), float(pv[i2]), orbit)
    if first is None:
        raise InputError(f"bifurcation: the {kind} point could not be relocated")
    pts = [(first[0], float(pv[i2]), first[1], first[2])]
    status, message = "completed", f"max_steps ({ms}) reached"
    while len(pts) <= ms:
        v1, v2, o, _ = pts[-1]
        nv2 = v2 + dstep
        if not lo <= nv2 <= hi:
            nv2, status = (lo if nv2 < lo else hi), "bound"
        if to is not None and (v2 - to) * (nv2 - to) <= 0 and nv2 != v2:
            nv2, status = float(to), "target"
        pred = v1 if len(pts) < 2 else v1 + (v1 - pts[-2][0]) * (nv2 - v2) / (v2 - pts[-2][1])
        r = relocate(pred, nv2, o)
        if r is None:
            status = "failed"
            message = (f"the {kind} point was not relocated at {p2}={nv2:.10g} (from "
                       f"{p1}={v1:.10g}); the curve may turn back in {p2}")
            break
        pts.append((r[0], nv2, r[1], r[2]))
        if status in ("bound", "target"):
            message = f"reached the {status} {p2}={nv2:.10g}"
            break
    return Branch(parameter=(p1, p2), values=np.array([[p[0], p[1]] for p in pts]),
                  orbits=[p[2] for p in pts], periods=np.array([p[2].period for p in pts]),
                  multipliers=np.array([p[3].multipliers for p in pts]),
                  stable=np.array([p[3].stable for p in pts]), bifurcations=[],
                  status=status, message=message,
                  iterations=np.array([p[2].iterations for p in pts]),
                  states=np.array([p[2].x0 for p in pts]),
                  elapsed=time.perf_counter() - started, kind=f"{kind} curve")
