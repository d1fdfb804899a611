"""Pseudo-arclength continuation of periodic orbits in one parameter, with bifurcation detection.

Unknowns u = (w, λ): the multiple-shooting unknowns w (node states, and the period of an
autonomous orbit, with the shooting solver's phase condition) and the parameter λ. A step
predicts along the tangent τ (from the second step on, along the parabola through the point
before with that tangent) and corrects with the shared Newton driver on the bordered system
[F(w, λ) = 0; ⟨τ, u − u_prev⟩ = ds] (:class:`~orni_casadi.orbits.newton.BorderedProblem`);
∂F/∂λ comes from AD: for the RK integrators a λ column of the variational equations next to
the transition matrices, in the same pass (on a grid that moves with a forcing period T(p),
the column is taken along the moving grid); otherwise a forward directional derivative
through the segment map. The scalar product weights the node states by θ²/N: 1/N averages
over the nodes, and θ ≤ 1 starts at 1. Where a step is held at ds_max although its correction
was easy and the tangent hardly turned — the bound, not the branch, limits the progress —
and the parameter has less than a quarter of the squared tangent norm, θ is lowered so that
orbit and parameter weigh equally along the tangent: ds mixes units, and a parameter in
radians on which the states depend at 12 m/s per rad gets 0.7 % of the norm, so a step bound
meant in parameter units would move the parameter by a twelfth of it. θ is raised again
(towards 1, the step kept the same displacement) where the parameter's share exceeds 0.8, as
the orbit stops changing. Lowering only on capped steps leaves branches whose steps the
curvature limits as they were (a cycle branch born at a Hopf point, nearly all amplitude at
first, would be sharply curved in the equal-share product).

Test functions on the periodic-Schur multipliers (:func:`~orni_casadi.floquet`) between
consecutive points: LPC — the parameter component of the tangent changes sign; PD — a real
multiplier crosses −1 (∏(μ_i + 1) changes sign); NS — ∏_{i<j}(μ_i μ_j − 1) changes sign and
the located point has a complex pair on the unit circle (a neutral saddle is rejected);
BP — the determinant of the bordered Newton matrix changes sign without a fold. For
autonomous orbits PD/NS are only tested where the trivial multiplier is accurate
(``|μ_trivial − 1|`` below ``gate``), as AUTO does. A detected point is located by Brent's
method on the arclength from the point before it, with the corrector at each trial (started
from the cubic Hermite interpolant of the computed points around it), on the
continuous test functions above (normalised against overflow), the tangent component, or the
scaled determinant.

Weakness: a shooting discretisation only (a collocation orbit is continued on its shooting
view); the step control is heuristic (growth on easy corrections, halving on failures and on
sharp turns of the tangent); the scaling is a heuristic too, and makes ds a parameter change
only approximately (the points depend on the parameter's units until θ is first lowered).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..discretization import Collocation, Shooting, as_discretization
from ..errors import InputError
from ..integrators import segment_map
from ..orbits.base import Orbit, as_orbit
from ..orbits.find import find_periodic_orbit
from ..progress import QUIET, Progress, as_progress
from ..stability.floquet import floquet
from ..stability.periodic_schur import product_eigenvalues
from .branch import Bifurcation, Branch
from .brent import brentq
from .core import ShootingFamily, is_real, pd_test, solve_corrector, tangent
from .settings import DETECTABLE, ContinuationSettings, next_step, resolve_settings
from .settings import MAX_STEPS as MAX_STEPS  # kept importable from here
from .settings import check_bounds as check_bounds  # kept importable from here

__all__ = ["continue_orbit", "multiplier_sensitivity"]

#: Arclength scaling: the parameter's share of the squared tangent norm aimed at, the shares
#: below which (on steps capped by ds_max) the state weight is lowered and above which it is
#: raised again, and the smallest state weight factor θ².
SHARE_GOAL, SHARE_LOW, SHARE_MAX, SCALE_MIN = 0.5, 0.25, 0.8, 1e-6
#: A predicted point is accepted without a corrector step only where its residual is below
#: this fraction of the tolerance (where a Newton step from further away typically ends).
POLISHED = 1e-3


# ---------------------------------------------------------------------------- points
@dataclass(eq=False)
class _Point:
    u: np.ndarray
    tau: np.ndarray
    orbit: Orbit
    mult: np.ndarray
    trivial: int | None
    trivial_error: float
    stable: bool
    det_sign: float
    logdet: float
    iterations: int
    ds: float = 0.0  # arclength from the previous point
    residual: float = 0.0  # the corrector's final residual norm


def _nontrivial(p: _Point) -> np.ndarray:
    mu = p.mult
    if p.trivial is None:
        return mu
    return np.delete(mu, p.trivial)


def _pd_sign(p: _Point) -> float:
    mu = _nontrivial(p)
    r = mu[is_real(mu)].real
    return float(np.prod(np.sign(r + 1.0))) if r.size else 1.0


def _ns_sign(p: _Point) -> float:
    return float(np.sign(_ns_value(p)))


def _pd_value(p: _Point) -> float:
    """The PD test function over the non-trivial multipliers (see :func:`.core.pd_test`)."""
    return pd_test(p.mult, p.trivial)


def _ns_value(p: _Point, count: int = 0) -> float:
    """Re ∏_{i<j} (μ_i μ_j − 1)/(1 + |μ_i μ_j|) over the non-trivial multipliers: zero where
    a complex pair is on the unit circle (also where a real pair has μ_i μ_j = 1, a neutral
    saddle, which location rejects), continuous where a real pair becomes complex."""
    mu = _nontrivial(p)
    prod = 1.0 + 0j
    for i in range(mu.size):
        for j in range(i + 1, mu.size):
            q = mu[i] * mu[j]
            prod *= (q - 1.0) / (1.0 + abs(q))
    return float(prod.real)


class _Runner:
    """One continuation run (shared by :func:`continue_orbit` and :meth:`Branch.extend`):
    the family, the resolved settings (every option set), the per-point callback and the
    progress reporter (both kept for :meth:`Branch.extend`)."""

    def __init__(self, fam: ShootingFamily, settings: ContinuationSettings,
                 callback: Callable | None, progress: Progress = QUIET):
        self.fam, self.settings, self.callback = fam, settings, callback
        self.progress = progress
        self._count = QUIET.counter(None, desc="")  # run() sets the count of each run
        self.scale = 1.0  # θ²: the factor on the weights of everything but the parameter
        self.weights = fam.weights.copy()
        self.warnings: list[str] = []

    # ------------------------------------------------------------------ the scalar product
    def _set_scale(self, scale: float) -> None:
        self.scale = float(scale)
        self.weights = self.fam.weights.copy()
        self.weights[:-1] *= self.scale

    def rescale(self, pt: _Point, *, capped: bool) -> float:
        """Adapt θ² to the tangent at ``pt`` and renormalise ``pt.tau`` in the new scalar
        product: lowered (to the goal share :data:`SHARE_GOAL` of the parameter) when the
        parameter's share is below :data:`SHARE_LOW` and ``capped`` — the step was at ds_max
        with an easy correction and hardly any turn, so the bound, not the branch, limits the
        progress; raised (to the goal, at most 1) when the share exceeds
        :data:`SHARE_MAX`. A step's two ends always share one scalar product: this runs only
        between steps. Returns the factor on ds that keeps a step along ``pt.tau`` the same
        displacement after a raise (1 otherwise: after a lowering the capped step is meant
        to move further)."""
        if not self.settings.arclength_scaling:
            return 1.0
        base = self.fam.weights
        orbit_part = float(np.sum(base[:-1] * pt.tau[:-1] ** 2))
        par = float(pt.tau[-1] ** 2)
        if orbit_part <= 0 or par <= 0:
            return 1.0  # a constant orbit, or exactly a fold: nothing to balance
        share = par / (self.scale * orbit_part + par)
        goal = par * (1.0 - SHARE_GOAL) / (SHARE_GOAL * orbit_part)
        if share > SHARE_MAX and self.scale < 1.0:
            self._set_scale(min(1.0, goal))
            factor = float(np.sqrt(np.sum(self.weights * pt.tau ** 2)))
        elif capped and share < SHARE_LOW:
            self._set_scale(max(SCALE_MIN, min(self.scale, goal)))
            factor = 1.0
        else:
            return 1.0
        pt.tau = pt.tau / np.sqrt(np.sum(self.weights * pt.tau ** 2))
        return factor

    def _cos(self, a: np.ndarray, b: np.ndarray) -> float:
        w = self.weights
        return float(np.sum(w * a * b) / np.sqrt(np.sum(w * a * a) * np.sum(w * b * b)))

    # ------------------------------------------------------------------ pieces
    def point(self, rep, row_prev_tau: np.ndarray | None, iterations: int) -> _Point:
        u = rep.x
        tau, sign, logdet = tangent(rep.linearization.jacobian, self.weights,
                                     row_prev_tau)
        orbit = self.fam.orbit_from(rep)
        # The multipliers alone (periodic Schur, as floquet() computes them; no modes).
        ev = product_eigenvalues(orbit.segment_matrices)
        mult, logm = np.asarray(ev.values), np.asarray(ev.log_moduli)
        trivial, terr = None, 0.0
        if self.fam.free:
            trivial = int(np.argmin(np.abs(mult - 1.0)))
            terr = float(abs(mult[trivial] - 1.0))
        rest = logm if trivial is None else np.delete(logm, trivial)
        return _Point(u=u, tau=tau, orbit=orbit, mult=mult, trivial=trivial,
                      trivial_error=terr, stable=bool(np.all(rest < 0)), det_sign=sign,
                      logdet=logdet, iterations=iterations,
                      residual=float(rep.residuals[-1]) if rep.residuals else 0.0)

    def step_from(self, a: _Point, ds: float, guess: np.ndarray | None = None,
                  start_tol: float | None = None) -> tuple[_Point | None, str]:
        """The point at arclength ``ds`` from ``a`` (⟨w τ_a, u − u_a⟩ = ds), corrected from
        the tangent predictor u_a + ds τ_a, or from ``guess``: a guess is taken as it is only
        where its residual is at the level a Newton step leaves (below ``start_tol``, default
        :data:`POLISHED` tol), otherwise it gets at least one step."""
        w = self.weights
        row = w * a.tau
        rhs = float(row @ a.u) + ds
        cfg = self.settings
        start = a.u + ds * a.tau if guess is None else guess
        rep = solve_corrector(self.fam, start, row, rhs, cfg.tol, cfg.max_iter,
                              start_tol=None if guess is None else
                              POLISHED * cfg.tol if start_tol is None else start_tol)
        if not rep.converged:
            return None, rep.message
        pt = self.point(rep, a.tau, rep.iterations)
        pt.ds = ds
        return pt, ""

    def predict(self, pts: list[_Point], ds: float) -> np.ndarray | None:
        """The predictor of the step ``ds`` from the last point a: the parabola through the
        point before it with a's tangent, u_a + s τ_a + c s² (error O(ds³) against the
        tangent's O(ds²): fewer corrector iterations where the branch is smooth). None (the tangent
        predictor) at the first step, or where the previous point lies ahead of a along τ_a
        or more than 4 steps behind."""
        if len(pts) < 2:
            return None
        a, p = pts[-1], pts[-2]
        d = p.u - a.u
        sig = float((self.weights * a.tau) @ d)
        if not -4 * ds <= sig < -1e-3 * ds:
            return None
        c = (d - sig * a.tau) / sig ** 2
        return a.u + ds * a.tau + ds * ds * c

    def start(self, orbit: Orbit, direction: int) -> _Point:
        fam = self.fam
        u0 = np.append(fam.pack(orbit), orbit.p_values[fam.index])
        row = np.zeros(u0.size)
        row[-1] = 1.0
        rep = solve_corrector(fam, u0, row, u0[-1], self.settings.tol, self.settings.max_iter)
        if not rep.converged:
            raise InputError(f"orbit: not a converged orbit of the family ({rep.message})")
        pt = self.point(rep, None, rep.iterations)
        if np.sign(pt.tau[-1]) != direction and pt.tau[-1] != 0:
            pt.tau, pt.det_sign = -pt.tau, -pt.det_sign
        return pt

    def fixed(self, a: _Point, lam: float) -> _Point | None:
        """The point at parameter value ``lam`` (natural parametrisation) near ``a``."""
        row = np.zeros(a.u.size)
        row[-1] = 1.0
        guess = a.u + (lam - a.u[-1]) / a.tau[-1] * a.tau if abs(a.tau[-1]) > 1e-12 else a.u
        rep = solve_corrector(self.fam, guess, row, lam, self.settings.tol,
                              self.settings.max_iter)
        if not rep.converged:
            return None
        pt = self.point(rep, a.tau, rep.iterations)
        pt.ds = float(np.sqrt(np.sum(self.weights * (pt.u - a.u) ** 2)))
        return pt

    # ------------------------------------------------------------------ detection
    def events(self, a: _Point, b: _Point) -> list[str]:
        out = []
        detect, gate = self.settings.detect, self.settings.gate
        gated = self.fam.free and max(a.trivial_error, b.trivial_error) > gate
        if "LPC" in detect and np.sign(a.tau[-1]) != np.sign(b.tau[-1]):
            out.append("LPC")
        elif "BP" in detect and a.det_sign != b.det_sign:
            out.append("BP")
        if gated:
            if ("PD" in detect or "NS" in detect) and (
                    _pd_sign(a) != _pd_sign(b) or _ns_sign(a) != _ns_sign(b)):
                self.warnings.append(
                    f"PD/NS test skipped near {self.fam.system.param_names[self.fam.index]}="
                    f"{a.u[-1]:.6g}: trivial multiplier error "
                    f"{max(a.trivial_error, b.trivial_error):.1e} > gate {gate:.1e}")
            return out
        if "PD" in detect and _pd_sign(a) != _pd_sign(b):
            out.append("PD")
        if "NS" in detect and _ns_sign(a) != _ns_sign(b):
            out.append("NS")
        return out

    def _test(self, kind: str, p: _Point, ref: _Point) -> float:
        if kind == "LPC":
            return float(p.tau[-1])
        if kind == "PD":
            return _pd_value(p)
        if kind == "NS":
            return _ns_value(p, 0)
        # BP: the bordered determinant scaled by its value at the reference point
        return float(p.det_sign * np.exp(np.clip(p.logdet - ref.logdet, -700, 700)))

    def locate(self, kind: str, a: _Point, b: _Point, index: int) -> Bifurcation | None:
        cache: dict[float, _Point] = {0.0: a, b.ds: b}
        row = self.weights * a.tau
        cfg = self.settings

        def at(s: float) -> _Point:
            if s not in cache:
                guess, floor = _hermite(cache, row, a, s)
                # accepted as it is at the rounding level of the points it interpolates
                pt, msg = self.step_from(a, s, guess, min(cfg.tol, max(POLISHED * cfg.tol,
                                                                        4 * floor)))
                if pt is None:
                    raise _LocateError(msg)
                cache[s] = pt
            return cache[s]

        def fn(s: float) -> float:
            v = self._test(kind, at(s), a)
            if not np.isfinite(v):
                raise _LocateError(f"{kind} test function undefined at s={s:.3g}")
            return v

        try:
            fa, fb = fn(0.0), fn(b.ds)
            if np.sign(fa) == np.sign(fb):
                self.warnings.append(f"{kind} between points {index} and {index + 1}: no "
                                     "sign change of the smooth test function; not located")
                return None
            s = brentq(fn, 0.0, b.ds, xtol=1e-13 * max(1.0, abs(a.u[-1])), rtol=1e-14,
                       maxiter=60)
        except _LocateError as exc:
            self.warnings.append(f"{kind} between points {index} and {index + 1} not "
                                 f"located: {exc}")
            return None
        pt = at(s)
        mu = pt.mult
        angle = None
        if kind == "NS":
            c = _nontrivial(pt)
            c = c[~is_real(c)]
            if not c.size or np.min(np.abs(np.abs(c) - 1.0)) > 1e-6:
                name = self.fam.system.param_names[self.fam.index]
                self.warnings.append(f"NS candidate at {name}={pt.u[-1]:.10g} is a neutral "
                                     "saddle (real pair); not reported")
                return None
            k = int(np.argmin(np.abs(np.abs(c) - 1.0)))
            angle = float(abs(np.angle(c[k])))
        name = self.fam.system.param_names[self.fam.index]
        return Bifurcation(kind=kind, value=float(pt.u[-1]), period=float(pt.orbit.period),
                           multipliers=mu, orbit=pt.orbit, index=index, parameter=name,
                           angle=angle, test_value=float(self._test(kind, pt, a)),
                           family=self.fam)

    # ------------------------------------------------------------------ the loop
    def run(self, first: _Point, *, ds: float, start_index: int = 0):
        """Steps from ``first`` until ``max_steps``, the bounds, the target or a closed
        branch stop them (the settings' stops), or a failure; reported to the progress
        reporter as one count over ``max_steps`` and one closing line."""
        name = self.fam.system.param_names[self.fam.index]
        with self.progress.counter(self.settings.max_steps, desc=f"continue {name}",
                                   unit="step", stage="step") as self._count:
            out = self._steps(first, ds=ds, start_index=start_index)
        pts, _, status, message, _ = out
        self.progress(f"{status} after {len(pts) - 1} steps: {message}", stage="end")
        return out

    def _steps(self, first: _Point, *, ds: float, start_index: int):
        cfg = self.settings
        max_steps, to = cfg.max_steps, cfg.to
        pts = [first]
        bifs: list[Bifurcation] = []
        status, message = "completed", f"max_steps ({max_steps}) reached"
        lo, hi = cfg.bounds if cfg.bounds is not None else (-np.inf, np.inf)
        name = self.fam.system.param_names[self.fam.index]
        while len(pts) <= max_steps:
            a = pts[-1]
            cosang = 1.0
            while True:
                b, msg = self.step_from(a, ds, self.predict(pts, ds))
                if b is not None:
                    cosang = float(np.sum(self.weights * a.tau * b.tau))
                    if cosang < 0.9 and ds > cfg.ds_min:
                        b, msg = None, f"tangent turned by {np.degrees(np.arccos(cosang)):.0f}°"
                if b is not None:
                    break
                ds *= 0.5
                if ds < cfg.ds_min:
                    status = "failed"
                    message = (f"corrector failed at {name}={a.u[-1]:.10g} with the step down "
                               f"to ds_min={cfg.ds_min:.2e}: {msg}")
                    return pts, bifs, status, message, ds
            lam = b.u[-1]
            target = None
            if not lo <= lam <= hi:
                target, status = (lo if lam < lo else hi), "bound"
            elif to is not None and (a.u[-1] - to) * (lam - to) <= 0 and lam != a.u[-1]:
                target, status = float(to), "target"
            if target is not None:
                b2 = self.fixed(a, target)
                if b2 is None:
                    status, message = "failed", (f"the point at the {status} {name}={target:.10g}"
                                                 " did not converge")
                    return pts, bifs, status, message, ds
                b = b2
            for kind in self.events(a, b):
                bif = self.locate(kind, a, b, start_index + len(pts) - 1)
                if bif is not None:
                    bifs.append(bif)
                    self.progress(f"{bif.kind} at {name} = {bif.value:.8g}",
                                  stage="bifurcation")
            pts.append(b)
            if self.callback is not None:
                self.callback(len(pts) - 1, float(b.u[-1]), b.orbit)
            self._count.update(text=f"step {len(pts) - 1}/{max_steps}: {name} = "
                               f"{b.u[-1]:.6g}", postfix={name: f"{b.u[-1]:.6g}"})
            if target is not None:
                message = f"reached the {status} {name}={target:.10g}"
                return pts, bifs, status, message, ds
            capped = (ds >= cfg.ds_max * (1 - 1e-12) and b.iterations <= 3
                      and cosang >= 0.99)
            ds = min(ds * self.rescale(b, capped=capped), cfg.ds_max)
            if len(pts) > 4:
                # back near the first point after having been away from it (in the current
                # product: a lowered state weight brings all points of a steep start close)
                d = np.sqrt(np.sum(self.weights * (np.array([q.u for q in pts])
                                                   - pts[0].u) ** 2, axis=1))
                if d[-1] < 0.5 * ds and d.max() > 4 * ds \
                        and self._cos(b.tau, pts[0].tau) > 0.9:
                    return pts, bifs, "closed", "closed branch: back at the first point", ds
            ds = next_step(ds, b.iterations, cfg)
        return pts, bifs, status, message, ds


class _LocateError(RuntimeError):
    pass


def _hermite(cache: dict[float, _Point], row: np.ndarray, a: _Point, s: float
             ) -> tuple[np.ndarray, float]:
    """The predictor of a trial point of location at arclength ``s`` from ``a``: the cubic
    Hermite interpolant of the branch between the two computed points nearest to ``s`` on
    either side, from their values and tangents (error O(h⁴) in their distance h, so the
    trials of a shrinking bracket start nearly converged). Each point's position is its
    projection σ = ⟨row, u − u_a⟩, the arclength of the constraint, and du/dσ = τ/⟨row, τ⟩.
    Also returns the smaller final residual of the two points (0: the tangent predictor)."""
    pts = sorted(cache.values(), key=lambda p: float(row @ (p.u - a.u)))
    sig = [float(row @ (p.u - a.u)) for p in pts]
    lo = max((i for i in range(len(pts)) if sig[i] <= s), default=None)
    hi = min((i for i in range(len(pts)) if sig[i] >= s), default=None)
    if lo is None or hi is None or lo == hi:
        return a.u + s * a.tau, 0.0
    p, q = pts[lo], pts[hi]
    h = sig[hi] - sig[lo]
    dp, dq = float(row @ p.tau), float(row @ q.tau)
    if h <= 0 or abs(dp) < 1e-12 or abs(dq) < 1e-12:
        return a.u + s * a.tau, 0.0
    t = (s - sig[lo]) / h
    h00, h10 = (1 + 2 * t) * (1 - t) ** 2, t * (1 - t) ** 2
    h01, h11 = t * t * (3 - 2 * t), t * t * (t - 1)
    return (h00 * p.u + h10 * h * p.tau / dp + h01 * q.u + h11 * h * q.tau / dq,
            min(p.residual, q.residual))


def _make_branch(runner: _Runner, pts: list[_Point], bifs: list, status: str, message: str,
                 elapsed: float, ds: float) -> Branch:
    name = runner.fam.system.param_names[runner.fam.index]
    if runner.warnings:
        message = message + "; " + "; ".join(dict.fromkeys(runner.warnings))
    settings = runner.settings

    def resume(branch: Branch, *, max_steps=None, to=None, bounds=None) -> Branch:
        started = time.perf_counter()
        # The original run's max_steps and bounds unless given; a target only if given.
        runner.settings = settings.with_(
            max_steps=settings.max_steps if max_steps is None else max_steps,
            bounds=settings.bounds if bounds is None else bounds, to=to)
        runner.warnings.clear()
        more, mb, st, msg, ds2 = runner.run(pts[-1], ds=ds, start_index=len(pts) - 1)
        return _make_branch(runner, pts + more[1:], bifs + mb, st, msg,
                            branch.elapsed + time.perf_counter() - started, ds2)

    return Branch(parameter=name, values=np.array([p.u[-1] for p in pts]),
                  orbits=[p.orbit for p in pts],
                  periods=np.array([p.orbit.period for p in pts]),
                  multipliers=np.array([p.mult for p in pts]),
                  stable=np.array([p.stable for p in pts]), bifurcations=bifs, status=status,
                  message=message, iterations=np.array([p.iterations for p in pts]),
                  states=np.array([p.orbit.x0 for p in pts]), elapsed=elapsed,
                  _resume=resume)


def _family_for(orbit: Orbit, parameter: str, discretization) -> tuple[ShootingFamily, Orbit]:
    system = orbit.system
    if not isinstance(parameter, str):
        raise InputError(f"parameter: expected a parameter name, got {parameter!r}")
    index = system.param_index(parameter)[0]
    if discretization is None:
        disc = orbit.discretization if isinstance(orbit.discretization, Shooting) \
            else Shooting()
    else:
        disc = as_discretization(discretization)
        if isinstance(disc, Collocation):
            raise InputError("discretization: continuation runs on multiple shooting; give "
                             "a Shooting (a collocation orbit is continued on its shooting "
                             "view)")
    if not isinstance(orbit.discretization, Shooting) or orbit.discretization != disc:
        orbit = orbit.shooting_view(disc) if not isinstance(orbit.discretization, Shooting) \
            else find_periodic_orbit(system, orbit.x0, period=orbit.period if
                                     system.autonomous else None, discretization=disc,
                                     t0=orbit.t0, tol=orbit.tol)
        if not orbit.converged:
            raise InputError(f"orbit: not converged on {disc!r}: {orbit.message}")
    return ShootingFamily(system, index, disc, orbit.t0, orbit.p_values), orbit


#: :func:`continue_orbit`'s defaults. ``step``, ``ds_min``, ``ds_max`` and ``tol`` follow from
#: the start: 1 % of max(|λ0|, 1), ``step``·1e-4, ``step``·20 and the orbit's ``tol``.
ORBIT_DEFAULTS = ContinuationSettings(
    max_steps=100, max_iter=8, direction=+1, detect=DETECTABLE, gate=1e-5,
    arclength_scaling=True, step_growth=((3, 1.5),), step_shrink=(6, 0.7),
    ds_min_ratio=1e-4, ds_max_ratio=20.0)


def continue_orbit(
    orbit: Orbit,
    parameter: str,
    *,
    settings: ContinuationSettings | None = None,
    to: float | None = None,
    bounds: tuple[float, float] | None = None,
    direction: int | None = None,
    step: float | None = None,
    max_steps: int | None = None,
    detect: Sequence[str] | None = None,
    discretization: Shooting | None = None,
    ds_min: float | None = None,
    ds_max: float | None = None,
    gate: float | None = None,
    tol: float | None = None,
    max_iter: int | None = None,
    callback: Callable[[int, float, Orbit], None] | None = None,
    arclength_scaling: bool | None = None,
    progress: bool | Callable[[str], None] | Progress | None = False,
) -> Branch:
    """Continue a branch of periodic orbits in one parameter (pseudo-arclength).

    Parameters
    ----------
    orbit : Orbit
        A converged orbit of a system with parameter ``parameter`` (forced — the period may
        depend on the parameters — or autonomous).
    parameter : str
        Name of the continuation parameter (an entry of ``orbit.system.param_names``).
    settings : ContinuationSettings, optional
        The options below as one object (defaults :data:`ORBIT_DEFAULTS`); a keyword given
        as well counts as its field, the same option given both ways with different values
        raises :class:`~orni_casadi.errors.InputError` (see
        :func:`~orni_casadi.continuation.settings.resolve_settings`).
    to : float, optional
        Stop when the parameter reaches this value (the last point is exactly there).
    bounds : (float, float), optional
        Parameter box; the branch stops on its boundary (the last point exactly there).
    direction : {+1, -1}, optional
        Initial sense of the parameter (default +1).
    step : float, optional
        Initial arclength step, positive: node states weighted by θ²/N, θ = 1 at first (see
        ``arclength_scaling``). Default 1 % of max(|λ0|, 1).
    max_steps : int, optional
        Number of steps (default 100): K steps give K + 1 points unless a bound, the target
        or a closed branch stops it first.
    detect : sequence of str, optional
        Which special points to detect and locate, of ``("LPC", "PD", "NS", "BP")`` (default
        all).
    discretization : Shooting, optional
        The grid (default: the orbit's own shooting grid, or ``Shooting()`` for a collocation
        orbit).
    ds_min, ds_max : float, optional
        Step bounds (default ``step·1e-4`` and ``step·20``).
    gate : float, optional
        Autonomous orbits: PD/NS are tested only where |μ_trivial − 1| ≤ gate (default
        1e-5).
    tol : float, optional
        Corrector tolerance on the residual norm (default: the orbit's ``tol``).
    max_iter : int, optional
        Corrector Newton iterations per step (default 8).
    callback : callable, optional
        ``callback(step, value, orbit)`` after each accepted point (progress).
    arclength_scaling : bool, optional
        Lower the node states' weight θ² in the arclength scalar product where steps are
        held at ``ds_max`` on an easy, straight branch whose orbit changes much faster than
        the parameter (θ set so that both weigh equally along the tangent), and raise it
        again towards 1 when the orbit stops changing: ``ds_max`` then bounds a parameter
        change, whatever the units of the states and of the parameter (False: θ = 1;
        default True).
    progress : bool, callable or Progress
        Report the run (:mod:`orni_casadi.progress`; default quiet). True: a bar over
        ``max_steps`` on stderr. A callable gets, as ``progress(message)``: per accepted
        point ``"step k/max_steps: <parameter> = <value>"`` (stage ``"step"``, ``done=k``,
        ``total=max_steps``), per located point ``"<kind> at <parameter> = <value>"``
        (stage ``"bifurcation"``) and at the end ``"<status> after k steps: <message>"``
        (stage ``"end"``). :meth:`Branch.extend` reports to the same reporter. Not a field
        of ``settings``: it changes no number of the branch.

    Returns
    -------
    Branch
        Check ``status`` and ``message``: a branch stopped by a failure says where and why.
    """
    orbit = as_orbit(orbit)
    if not orbit.converged:
        raise InputError(f"orbit: not converged ({orbit.message})")
    cfg = resolve_settings(ORBIT_DEFAULTS, settings, dict(
        to=to, bounds=bounds, direction=direction, step=step, max_steps=max_steps,
        detect=detect, ds_min=ds_min, ds_max=ds_max, gate=gate, tol=tol, max_iter=max_iter,
        arclength_scaling=arclength_scaling), front_door="continue_orbit")
    if cfg.step is not None and cfg.step < 0:
        raise InputError(f"step: expected a positive number (the sense is direction=), got "
                         f"{cfg.step!r}")
    fam, orbit = _family_for(orbit, parameter, discretization)
    lam0 = float(orbit.p_values[fam.index])
    bd = cfg.bounds
    if bd is not None and not bd[0] <= lam0 <= bd[1]:
        raise InputError(f"bounds: the orbit's {parameter}={lam0:.6g} is outside {bd}")
    ds = 0.01 * max(abs(lam0), 1.0) if cfg.step is None else cfg.step
    cfg = cfg.with_(step=ds, ds_min=ds * cfg.ds_min_ratio if cfg.ds_min is None else cfg.ds_min,
                    ds_max=ds * cfg.ds_max_ratio if cfg.ds_max is None else cfg.ds_max,
                    tol=float(orbit.tol) if cfg.tol is None else cfg.tol)
    runner = _Runner(fam, cfg, callback, as_progress(progress, "continue"))
    started = time.perf_counter()
    first = runner.start(orbit, cfg.direction)
    pts, bifs, status, message, ds_end = runner.run(first, ds=ds)
    return _make_branch(runner, pts, bifs, status, message, time.perf_counter() - started,
                        ds_end)


def multiplier_sensitivity(orbit: Orbit, parameter: str, *, discretization: Shooting | None
                           = None) -> np.ndarray:
    """dμ/dp: the derivative of each Floquet multiplier along the family of orbits.

    The orbit moves with the parameter (its nodes and, if autonomous, period follow from the
    linearised shooting equations), and μ is differentiated as a simple eigenvalue of the
    monodromy matrix: dμ = yᴴ dM x / (yᴴ x) with dM the exact directional derivative of the
    segment transition matrices (AD through the variational equations).

    Parameters
    ----------
    orbit : Orbit
        A converged orbit.
    parameter : str
        Parameter name.
    discretization : Shooting, optional
        The grid (default: the orbit's own).

    Returns
    -------
    ndarray of complex (n,)
        dμ/dp in the order of ``floquet(orbit).multipliers`` [1/parameter unit].
    """
    orbit = as_orbit(orbit)
    if not orbit.converged:
        raise InputError(f"orbit: not converged ({orbit.message})")
    fam, orbit = _family_for(orbit, parameter, discretization)
    system, n, N = fam.system, fam.n, fam.N
    lam = float(orbit.p_values[fam.index])
    w = fam.pack(orbit)
    lin = fam.shooting(lam).linearize(w)
    jac = sp.csc_matrix(lin.jacobian)
    dF = fam.parameter_derivative(w, lam)
    dw = -spla.splu(jac).solve(dF) if not fam.free else np.linalg.lstsq(
        jac.toarray(), -dF, rcond=None)[0]

    def build() -> ca.Function:
        smap = segment_map(system, fam.disc.integrator, fam.disc.steps_per_segment)
        X = ca.MX.sym("X", n, N)
        p = ca.MX.sym("p", system.n_p)
        T = ca.MX.sym("T") if fam.free else system.period_function(p)
        dX = ca.MX.sym("dX", n, N)
        dT = ca.MX.sym("dT")
        e = ca.MX.sym("e", system.n_p)
        h = T / N
        tk = fam.t0 + h * ca.DM(np.arange(N)).T
        _, phi, _ = smap.mapped("flow_sens", N)(X, tk, h, p)
        vars_ = [ca.vec(X), p] + ([T] if fam.free else [])
        dirs = [ca.vec(dX), e] + ([dT] if fam.free else [])
        dphi = ca.jtimes(phi, ca.vertcat(*vars_), ca.vertcat(*dirs))
        ins = [X, p, dX, e] + ([T, dT] if fam.free else [])
        return ca.Function("dphi_dp", ins, [phi, dphi])

    f = system.cached(("continuation.dphi_dp", fam.disc.integrator, fam.smap.steps, N,
                       fam.free, fam.t0, str(system.period_expression)), build)
    e = np.zeros(system.n_p)
    e[fam.index] = 1.0
    X = orbit.nodes.T
    dX = dw[: N * n].reshape(N, n).T
    args = [X, orbit.p_values, dX, e] + ([orbit.period, dw[-1]] if fam.free else [])
    phi, dphi = (np.asarray(a).reshape(n, N, n).transpose(1, 0, 2) for a in f(*args))
    M = np.eye(n)
    dM = np.zeros((n, n))
    for k in range(N):
        dM = phi[k] @ dM + dphi[k] @ M
        M = phi[k] @ M
    fl = floquet(orbit)
    out = np.zeros(n, dtype=complex)
    evals, left = np.linalg.eig(M.T)
    for j, mu in enumerate(fl.multipliers):
        v = fl.modes[:, j]
        y = np.conj(left[:, int(np.argmin(np.abs(evals - mu)))])
        out[j] = (y.conj() @ dM @ v) / (y.conj() @ v)
    return out
