"""Equilibria of autonomous systems (and of the averaged field of forced ones) in one
parameter (folds LP, Hopf points H), and the cycle branch started at a Hopf point — the usual
way to a first periodic orbit without a guess.

The equilibrium branch is followed by the same pseudo-arclength corrector (the shared
Newton driver on a :class:`~orni_casadi.orbits.newton.BorderedProblem`) on f(x, λ) = 0 with
the AD Jacobians. Hopf test: the real part of the complex eigenvalue pair nearest the
imaginary axis changes sign (so a neutral saddle, a real pair λ, −λ, is not reported); it is
located by Brent's method on that real part along the arclength.
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np

from ..discretization import Shooting
from ..errors import InputError
from ..orbits.base import Orbit
from ..orbits.newton import (
    BorderedProblem,
    FullStep,
    Linearization,
    NewtonProblem,
    newton_solve,
)
from ..system import PeriodicSystem
from .branch import Bifurcation, Branch
from .brent import brentq
from .core import ShootingFamily, dense_lu, lu_solve, solve_corrector, tangent
from .settings import check_bounds, check_steps

__all__ = ["continue_equilibrium", "orbit_from_hopf"]


class _EqBase(NewtonProblem):
    residual_name = "equilibrium residual"

    def __init__(self, fam: _EqFamily):
        self.fam, self.lam = fam, 0.0

    def residual(self, w: np.ndarray) -> np.ndarray:
        return self.fam.f(w, self.lam)

    def linearize(self, w: np.ndarray) -> Linearization:
        return Linearization(self.fam.f(w, self.lam), np.array(self.fam.jx(w, self.lam)))


class _EqFamily:
    """f(x, p) of an autonomous system, or the cycle average f̄(x, p) = (1/S) Σ_j f(t_j, x, p)
    over S equispaced phases t_j = j T(p)/S of a forced one (T may depend on p)."""

    def __init__(self, system: PeriodicSystem, index: int, samples: int):
        self.system, self.index = system, index
        self.base_p = np.array(system.p_values, dtype=float)
        self.weights = np.ones(system.n_x + 1)
        expr = system.period_expression
        key = ("continuation.equilibrium_field", samples,
               "autonomous" if system.autonomous else
               (str(expr) if expr is not None else repr(float(system.period))))
        self._fns = system.cached(key, lambda: self._build(samples))
        self._last: tuple | None = None

    def _build(self, samples: int) -> ca.Function:
        sysm = self.system
        if sysm.autonomous:
            field = ca.substitute(sysm.ode, sysm.time_symbol, ca.SX(0.0))
        else:
            period = sysm.period_expression if sysm.period_expression is not None \
                else ca.SX(sysm.period)
            field = 0
            for j in range(samples):
                tj = period * j / samples
                field = field + ca.substitute(sysm.ode, sysm.time_symbol, tj)
            field = field / samples
        return ca.Function("equilibrium_field", [sysm.x, sysm.p],
                           [field, ca.jacobian(field, sysm.x), ca.jacobian(field, sysm.p)])

    def p_at(self, lam: float) -> np.ndarray:
        p = self.base_p.copy()
        p[self.index] = lam
        return p

    def _eval(self, x, lam) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(f, ∂f/∂x, ∂f/∂p) at (x, λ): one call, kept for the next query at the same point
        (a corrector iteration asks for all three)."""
        x = np.asarray(x, dtype=float).ravel()
        last = self._last
        if last is not None and last[1] == lam and np.array_equal(last[0], x):
            return last[2]
        out = tuple(np.asarray(v) for v in self._fns(x, self.p_at(lam)))
        self._last = (x.copy(), float(lam), out)
        return out

    def f(self, x, lam):
        return self._eval(x, lam)[0].ravel()

    def jx(self, x, lam):
        return self._eval(x, lam)[1]

    def jp(self, x, lam):
        return self._eval(x, lam)[2][:, self.index]


class _EqCorrector(BorderedProblem):
    def __init__(self, fam: _EqFamily, row: np.ndarray, rhs: float):
        self.fam, self.row, self.rhs = fam, row, float(rhs)
        self.base_problem = _EqBase(fam)
        super().__init__(self.base_problem, fam.system.n_x, self._extra, self._residual)

    def linearize(self, w):
        self.base_problem.lam = float(w[-1])
        return super().linearize(w)

    def residual(self, w):
        self.base_problem.lam = float(w[-1])
        return super().residual(w)

    def _g(self, wb, s):
        return float(self.row[:-1] @ wb + self.row[-1] * s[0] - self.rhs)

    def _extra(self, wb, s):
        lam = float(s[0])
        return (self.fam.f(wb, lam), self.fam.jp(wb, lam)[:, None], [self._g(wb, s)],
                self.row[None, :-1], [[self.row[-1]]])

    def _residual(self, wb, s):
        return self.fam.f(wb, float(s[0])), [self._g(wb, s)]

    def solve(self, jac, rhs):
        dense = dense_lu(jac)
        if dense is None:
            return super().solve(jac, rhs)
        return lu_solve(dense, rhs)


def _eq_solve(fam, guess, row, rhs, tol, max_iter):
    return newton_solve(_EqCorrector(fam, row, rhs), guess, tol=tol, max_iter=max_iter,
                        globalization=FullStep())


def _hopf_value(ev: np.ndarray) -> float:
    c = ev[np.abs(ev.imag) > 1e-9 * np.maximum(1.0, np.abs(ev))]
    if not c.size:
        return np.nan
    return float(c.real[np.argmin(np.abs(c.real))])


def continue_equilibrium(
    system: PeriodicSystem,
    x0: np.ndarray,
    parameter: str,
    *,
    to: float | None = None,
    bounds: tuple[float, float] | None = None,
    direction: int = +1,
    step: float | None = None,
    max_steps: int | None = None,
    tol: float = 1e-11,
    max_iter: int = 10,
    samples: int = 32,
) -> Branch:
    """Continue equilibria f(x, p) = 0 of an autonomous system (or of the cycle-averaged
    field of a forced one) in one parameter.

    Parameters
    ----------
    system : PeriodicSystem
        An autonomous system, or a forced one: then the equilibria of its averaged field
        f̄(x, p) = (1/S) Σ_j f(j T(p)/S, x, p) (the usual first guess of a forced orbit).
    x0 : array (n,)
        Guess of an equilibrium at the system's ``p_values``.
    parameter : str
        Continuation parameter.
    to : float, optional
        Stop when the parameter reaches this value.
    bounds : (float, float), optional
        Parameter box.
    direction : {+1, -1}
        Initial sense of the parameter.
    step : float, optional
        Arclength step (default 1 % of max(|λ0|, 1)).
    max_steps : int, optional
        Steps (default 100).
    tol : float
        Newton tolerance on ‖f‖₂.
    max_iter : int
        Newton iterations per step.
    samples : int
        S, the phases of the average for a forced system.

    Returns
    -------
    Branch
        ``kind="equilibria"``; ``multipliers`` are the Jacobian's eigenvalues; special points
        ``"LP"`` (fold) and ``"H"`` (Hopf, ``angle`` = ω, ``period`` = 2π/ω).
    """
    if not isinstance(system, PeriodicSystem):
        raise InputError(f"system: expected a PeriodicSystem, got {type(system).__name__}")
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
        raise InputError(f"samples: expected a positive integer, got {samples!r}")
    if direction not in (1, -1):
        raise InputError(f"direction: expected +1 or -1, got {direction!r}")
    index = system.param_index(parameter)[0]
    x0 = system.check_state(np.asarray(x0, dtype=float).ravel(), "x0")
    ms = check_steps(100 if max_steps is None else max_steps)
    lo, hi = check_bounds(bounds) or (-np.inf, np.inf)
    fam = _EqFamily(system, index, samples)
    lam0 = float(system.p_values[index])
    ds = 0.01 * max(abs(lam0), 1.0) if step is None else float(step)
    started = time.perf_counter()
    e = np.zeros(system.n_x + 1)
    e[-1] = 1.0
    rep = _eq_solve(fam, np.append(x0, lam0), e, lam0, tol, max_iter)
    if not rep.converged:
        raise InputError(f"x0: no equilibrium found near it ({rep.message})")

    def point(rep, prev):
        tau, _, _ = tangent(rep.linearization.jacobian, fam.weights, prev)
        ev = np.linalg.eigvals(fam.jx(rep.x[:-1], rep.x[-1]))
        return {"u": rep.x, "tau": tau, "ev": ev[np.argsort(-ev.real)], "it": rep.iterations}

    first = point(rep, None)
    if np.sign(first["tau"][-1]) != direction:
        first["tau"] = -first["tau"]
    pts, bifs = [first], []
    status, message = "completed", f"max_steps ({ms}) reached"

    def corrected(a, s):
        row = fam.weights * a["tau"]
        r = _eq_solve(fam, a["u"] + s * a["tau"], row, row @ a["u"] + s, tol, max_iter)
        return point(r, a["tau"]) if r.converged else None

    while len(pts) <= ms:
        a = pts[-1]
        b = corrected(a, ds)
        while b is None:
            ds *= 0.5
            if ds < 1e-8:
                return _eq_branch(system, parameter, pts, bifs, "failed",
                                  f"corrector failed at {parameter}={a['u'][-1]:.10g}",
                                  started)
            b = corrected(a, ds)
        lam = b["u"][-1]
        stop = None
        if not lo <= lam <= hi or (to is not None and (a["u"][-1] - to) * (lam - to) <= 0):
            target = (lo if lam < lo else hi) if not lo <= lam <= hi else float(to)
            stop = "bound" if not lo <= lam <= hi else "target"
            r = _eq_solve(fam, a["u"] + (target - a["u"][-1]) / a["tau"][-1] * a["tau"], e,
                          target, tol, max_iter)
            if not r.converged:
                return _eq_branch(system, parameter, pts, bifs, "failed",
                                  f"no equilibrium at the {stop} {parameter}={target:.10g}",
                                  started)
            b = point(r, a["tau"])
        if np.sign(a["tau"][-1]) != np.sign(b["tau"][-1]):
            p = _locate(corrected, a, b["u"], lambda q: q["tau"][-1])
            if p is None:
                return _eq_branch(system, parameter, pts, bifs, "failed", f"fold near "
                                  f"{parameter}={a['u'][-1]:.10g} not located", started)
            bifs.append(Bifurcation(kind="LP", value=float(p["u"][-1]), period=np.nan,
                                    multipliers=p["ev"], orbit=None, index=len(pts) - 1,
                                    parameter=parameter, state=p["u"][:-1].copy()))
        ha, hb = _hopf_value(a["ev"]), _hopf_value(b["ev"])
        if np.isfinite(ha) and np.isfinite(hb) and np.sign(ha) != np.sign(hb) and stop is None:
            p = _locate(corrected, a, b["u"], lambda q: _hopf_value(q["ev"]))
            if p is None:
                return _eq_branch(system, parameter, pts, bifs, "failed", f"Hopf point near "
                                  f"{parameter}={a['u'][-1]:.10g} not located", started)
            c = p["ev"][np.abs(p["ev"].imag) > 0]
            k = int(np.argmin(np.abs(c.real)))
            omega = float(abs(c[k].imag))
            bifs.append(Bifurcation(kind="H", value=float(p["u"][-1]),
                                    period=2 * np.pi / omega, multipliers=p["ev"], orbit=None,
                                    index=len(pts) - 1, parameter=parameter, angle=omega,
                                    test_value=float(c[k].real), state=p["u"][:-1].copy(),
                                    system=system))
        pts.append(b)
        if stop is not None:
            status, message = stop, f"reached the {stop} {parameter}={b['u'][-1]:.10g}"
            break
        if b["it"] <= 3:
            ds = min(ds * 1.5, 20 * (0.01 * max(abs(lam0), 1.0) if step is None else step))
    return _eq_branch(system, parameter, pts, bifs, status, message, started)


def _locate(corrected, a: dict, u_b: np.ndarray, test) -> dict | None:
    """Brent's method on ``test`` along the arclength from ``a`` to the point ``u_b``."""
    s_b = float(a["tau"] @ (u_b - a["u"]))

    def fn(s: float) -> float:
        q = corrected(a, s)
        if q is None:
            raise _NotLocated
        return float(test(q))

    try:
        s = brentq(fn, 0.0, s_b, xtol=1e-15, rtol=1e-15)
    except (_NotLocated, ValueError):
        return None
    return corrected(a, s)


class _NotLocated(RuntimeError):
    pass


def _eq_branch(system, parameter, pts, bifs, status, message, started) -> Branch:
    ev = np.array([p["ev"] for p in pts])
    return Branch(parameter=parameter, values=np.array([p["u"][-1] for p in pts]), orbits=[],
                  periods=np.full(len(pts), np.nan), multipliers=ev,
                  stable=np.all(ev.real < 0, axis=1), bifurcations=bifs, status=status,
                  message=message, iterations=np.array([p["it"] for p in pts]),
                  states=np.array([p["u"][:-1] for p in pts]),
                  elapsed=time.perf_counter() - started, kind="equilibria")


def orbit_from_hopf(bifurcation: Bifurcation, *, amplitude: float = 1e-2,
                    discretization: Shooting | None = None, tol: float = 1e-10) -> Orbit:
    """The small periodic orbit born at a located Hopf point.

    The orbit is solved on the bordered system whose extra row fixes its distance
    ``amplitude`` from the equilibrium along the Hopf eigenvector x_H + ε Re(q e^{iωt}), with
    the parameter free; the result is an ordinary converged orbit, ready for
    :func:`continue_orbit`.

    Parameters
    ----------
    bifurcation : Bifurcation
        A Hopf point (``kind="H"``) from :func:`continue_equilibrium`.
    amplitude : float
        ε, the orbit's distance from the equilibrium (states' units, scaled by max(1, |x_H|)).
    discretization : Shooting, optional
        The grid (default ``Shooting()``).
    tol : float
        Newton tolerance.

    Returns
    -------
    Orbit
        A converged orbit at a parameter value near the Hopf point.
    """
    if not isinstance(bifurcation, Bifurcation) or bifurcation.kind != "H":
        raise InputError(f"bifurcation: expected a Hopf point (kind 'H'), got {bifurcation!r}")
    if not (np.isfinite(amplitude) and amplitude > 0):
        raise InputError(f"amplitude: expected a positive number, got {amplitude!r}")
    system = bifurcation.system
    if system is None:
        raise InputError(f"bifurcation: expected a Hopf point located by "
                         f"continue_equilibrium, got {bifurcation!r}")
    index = system.param_index(bifurcation.parameter)[0]
    if not system.autonomous:
        raise InputError("bifurcation: a Hopf point of an averaged field; the cycle branch "
                         "starts from Hopf points of autonomous systems only")
    disc = Shooting() if discretization is None else discretization
    xh, lam, omega = bifurcation.state, float(bifurcation.value), float(bifurcation.angle)
    p = np.array(system.p_values, dtype=float)
    p[index] = lam
    sys_h = system.replace(p_values=p)
    fam = ShootingFamily(sys_h, index, disc, 0.0, p)
    A = np.asarray(sys_h.jac_x(0.0, xh, p))
    ev, vecs = np.linalg.eig(A)
    q = vecs[:, int(np.argmin(np.abs(ev - 1j * omega)))]
    T = 2 * np.pi / omega
    tk = T / disc.segments * np.arange(disc.segments)
    v = np.real(q[None, :] * np.exp(1j * omega * tk)[:, None])
    dirn = np.concatenate([v.ravel(), [0.0, 0.0]])
    dirn /= np.sqrt(np.sum(fam.weights * dirn ** 2))
    eps = amplitude * max(1.0, float(np.linalg.norm(xh)))
    u_h = np.concatenate([np.tile(xh, disc.segments), [T, lam]])
    row = fam.weights * dirn
    rep = solve_corrector(fam, u_h + eps * dirn, row, float(row @ u_h) + eps, tol, 20)
    if not rep.converged:
        raise InputError(f"amplitude: no periodic orbit found at distance {amplitude:g} from "
                         f"the Hopf point ({rep.message}); try a smaller one")
    return fam.orbit_at(rep.x, tol)
