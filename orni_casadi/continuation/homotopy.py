"""Continuation from an orbit to other parameter values along a straight line (homotopy).

A Newton solve at new parameter values converges to whichever orbit its guess lies nearest
to, which need not be the orbit the start belongs to (past a fold of the branch there may be
none, and Newton then finds another, unrelated one). :func:`continue_to` instead follows the
branch of the start orbit along p(s) = p_a + s (p_b − p_a), s from 0 to 1, by pseudo-arclength
continuation in s (:func:`~.palc.continue_orbit`), and reports a fold on the way as such.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..errors import InputError
from ..orbits.base import Orbit, check_system
from ..orbits.find import find_periodic_orbit
from ..system import PeriodicSystem
from .branch import Branch
from .palc import continue_orbit

__all__ = ["HOMOTOPY", "Homotopy", "continue_to", "homotopy_system"]

#: The name of the homotopy parameter s.
HOMOTOPY = "homotopy"


@dataclass(frozen=True, eq=False)
class Homotopy:
    """The result of :func:`continue_to`.

    Attributes
    ----------
    reached : bool
        The branch reached s = 1 and the orbit there was re-solved on the original system.
    orbit : Orbit or None
        The orbit at the target values (a converged orbit of the original system), or None.
    branch : Branch
        The branch in s (its ``values`` are s; states, multipliers, status and message as
        :func:`~.palc.continue_orbit` gives them).
    values : dict name -> float
        The target values.
    furthest : dict name -> float
        The parameter values at the largest s the branch reached.
    message : str
        What happened, in one sentence.
    """

    reached: bool
    orbit: Orbit | None
    branch: Branch
    values: dict[str, float]
    furthest: dict[str, float]
    message: str

    def __repr__(self) -> str:
        return f"Homotopy(reached={self.reached}, {self.message[:110]})"


def homotopy_system(system: PeriodicSystem, values: Mapping[str, float]) -> PeriodicSystem:
    """``system`` with the named parameters replaced by p_a + s (p_b − p_a).

    p_a are ``system.p_values``, p_b the given ``values``; s is a new last parameter
    :data:`HOMOTOPY` (value 0). A period that is an expression of the parameters follows.

    Parameters
    ----------
    system : PeriodicSystem
        The system at the start values.
    values : mapping name -> float
        Target values of some parameters.

    Returns
    -------
    PeriodicSystem
    """
    check_system(system)
    if not values:
        raise InputError("values: give at least one parameter value")
    if HOMOTOPY in system.param_names:
        raise InputError(f"system: already has a parameter named {HOMOTOPY!r}")
    idx = system.param_index(list(values))
    a = np.asarray(system.p_values, dtype=float)
    b = a.copy()
    for i, v in zip(idx, values.values(), strict=True):
        if not np.isfinite(v):
            raise InputError(f"values: {system.param_names[i]} = {v!r} is not finite")
        b[i] = float(v)
    s = ca.SX.sym(HOMOTOPY)
    entries = [system.p[i] for i in range(system.n_p)]
    for i in idx:
        entries[i] = a[i] + s * (b[i] - a[i])
    p_of_s = ca.vertcat(*entries)
    ode = ca.substitute(system.ode, system.p, p_of_s)
    period = system.period_expression
    if period is not None:
        period = ca.substitute(period, system.p, p_of_s)
    elif not system.autonomous:
        period = float(system.period)
    return PeriodicSystem(x=system.x, ode=ode, t=system.t, p=ca.vertcat(system.p, s),
                          p_values=np.append(a, 0.0), period=period,
                          state_names=list(system.state_names),
                          state_units=system.state_units,
                          param_names=[*system.param_names, HOMOTOPY],
                          name=f"{system.name}_homotopy")


def continue_to(orbit: Orbit, values: Mapping[str, float], *, max_steps: int = 200,
                step: float = 0.02, ds_max: float = 0.1) -> Homotopy:
    """Follow the branch of ``orbit`` to other parameter values along a straight line.

    Parameters
    ----------
    orbit : Orbit
        A converged orbit (shooting; a collocation orbit is continued on its shooting view).
    values : mapping name -> float
        Target values of some of its system's parameters.
    max_steps : int
        Continuation steps at most.
    step, ds_max : float
        Initial and largest arclength step in s (the states weigh in as
        :func:`~.palc.continue_orbit` weighs them).

    Returns
    -------
    Homotopy
        ``reached`` false when the branch turns back (a fold in s), fails or runs out of
        steps before s = 1; ``message`` says which and where.
    """
    if not isinstance(orbit, Orbit):
        raise InputError(f"orbit: expected an Orbit, got {type(orbit).__name__}")
    if not orbit.converged:
        raise InputError(f"orbit: not converged ({orbit.message})")
    start = orbit.shooting_view()
    system = start.system
    hs = homotopy_system(system, values)
    disc = start.discretization
    h0 = find_periodic_orbit(hs, start.x0, discretization=disc, t0=float(start.times[0]))
    if not h0.converged:
        raise InputError(f"orbit: not an orbit of its own system at s = 0 ({h0.message})")
    br = continue_orbit(h0, HOMOTOPY, to=1.0, bounds=(-1.0, 2.0), step=step, ds_max=ds_max,
                        max_steps=max_steps, detect=())
    vals = {k: float(v) for k, v in values.items()}
    s = np.asarray(br.values, dtype=float)
    k = int(np.argmax(s))
    idx = system.param_index(list(vals))
    a = np.asarray(system.p_values, dtype=float)
    b = a.copy()
    b[idx] = list(vals.values())
    furthest = {n: float(a[i] + s[k] * (b[i] - a[i])) for n, i in zip(vals, idx, strict=True)}
    if abs(s[-1] - 1.0) < 1e-12:
        target_system = system.replace(p_values=b)
        end = find_periodic_orbit(target_system, br.states[-1], discretization=disc,
                                  t0=float(start.times[0]))
        if end.converged:
            return Homotopy(reached=True, orbit=end, branch=br, values=vals, furthest=furthest,
                            message=f"reached the target in {len(s) - 1} steps")
        return Homotopy(reached=False, orbit=None, branch=br, values=vals, furthest=furthest,
                        message=f"the branch reached the target but the orbit there did not "
                                f"converge on the original system ({end.message})")
    if k < len(s) - 1:
        why = "the branch turns back (a fold) before the target"
    else:
        why = f"the continuation stopped ({br.status}: {br.message})"
    where = ", ".join(f"{n} = {v:.6g}" for n, v in furthest.items())
    return Homotopy(reached=False, orbit=None, branch=br, values=vals, furthest=furthest,
                    message=f"{why}; the furthest point is s = {s[k]:.6g} ({where})")
