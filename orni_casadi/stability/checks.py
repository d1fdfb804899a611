"""Self-checks a user can call: Liouville's identity and AD against finite differences."""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..errors import InputError
from ..integrators import segment_map
from ..orbits.base import Orbit, as_orbit
from ..system import PeriodicSystem
from .periodic_schur import product_eigenvalues

__all__ = ["JacobianCheck", "LiouvilleCheck", "check_jacobian", "check_segment_sensitivity",
           "liouville_check"]


@dataclass(frozen=True)
class LiouvilleCheck:
    """ln det M three ways: ∫₀ᵀ tr ∂f/∂x dt, Σ ln|μ| (periodic Schur), ln|det| of explicit M."""

    log_det_trace_integral: float
    log_det_multipliers: float
    log_det_monodromy: float
    error: float

    @property
    def passed(self) -> bool:
        """``error`` (absolute, in ln det) below 1e-6."""
        return self.error < 1e-6


@dataclass(frozen=True, eq=False)
class JacobianCheck:
    """Largest difference between an AD Jacobian and central finite differences."""

    max_abs_error: float
    max_rel_error: float
    ad: np.ndarray
    fd: np.ndarray

    def __repr__(self) -> str:
        return (f"JacobianCheck(max abs error {self.max_abs_error:.2g}, max rel error "
                f"{self.max_rel_error:.2g}, shape {self.ad.shape})")


def liouville_check(orbit: Orbit) -> LiouvilleCheck:
    """Check Liouville's identity det M = exp ∫₀ᵀ tr ∂f/∂x(t, x*(t)) dt on an orbit.

    The trace integral is computed with the integrator of the orbit's shooting view on an
    augmented system (state and running integral), over all segments at once.

    Parameters
    ----------
    orbit : Orbit
        A periodic orbit (a collocation orbit is checked on its shooting view).
    """
    orbit = as_orbit(orbit).shooting_view()
    system: PeriodicSystem = orbit.system

    def build() -> PeriodicSystem:
        q = ca.SX.sym("trace_integral")
        tr = ca.trace(ca.jacobian(system.ode, system.x))
        return PeriodicSystem(x=ca.vertcat(system.x, q), ode=ca.vertcat(system.ode, tr),
                              t=system.t, p=system.p if system.n_p else None,
                              p_values=system.p_values if system.n_p else None,
                              period=system.period if not system.autonomous else None,
                              name=f"{system.name}_liouville")

    aug = system.cached("liouville_system", build)
    smap = segment_map(aug, orbit.integrator, orbit.steps_per_segment)
    n_seg = orbit.segments
    h = orbit.period / n_seg
    x0 = np.vstack([orbit.nodes.T, np.zeros((1, n_seg))])
    xf = np.asarray(smap.mapped("flow", n_seg)(x0, orbit.times[:-1][None, :], h,
                                                orbit.p_values))
    integral = float(np.sum(xf[-1]))
    ev = product_eigenvalues(orbit.segment_matrices)
    from_mult = float(np.sum(ev.log_moduli))
    _sign, from_m = np.linalg.slogdet(orbit.monodromy)
    return LiouvilleCheck(integral, from_mult, float(from_m), abs(integral - from_mult))


def _central_differences(fun, x0: np.ndarray, step: float) -> np.ndarray:
    cols = []
    for i in range(x0.size):
        d = np.zeros_like(x0)
        d[i] = step * max(1.0, abs(x0[i]))
        cols.append((fun(x0 + d) - fun(x0 - d)) / (2 * d[i]))
    return np.column_stack(cols)


def _compare(ad: np.ndarray, fd: np.ndarray) -> JacobianCheck:
    err = np.abs(ad - fd)
    scale = max(np.max(np.abs(ad)), 1e-300)
    return JacobianCheck(float(err.max()), float(err.max() / scale), ad, fd)


def check_jacobian(system: PeriodicSystem, x: np.ndarray, *, t: float = 0.0,
                   p: np.ndarray | None = None, step: float = 1e-6) -> JacobianCheck:
    """AD ∂f/∂x at (t, x, p) against central finite differences of f.

    ``max_rel_error`` is relative to the largest Jacobian entry; expect ~1e-8 for smooth f.

    Parameters
    ----------
    system : PeriodicSystem
        The system.
    x : array (n,)
        State at which the Jacobian is checked.
    t : float
        Time.
    p : array (n_p,), optional
        Parameter values (default ``system.p_values``).
    step : float
        Relative finite-difference step.
    """
    x = system.check_state(x, "x")
    p = system.p_values if p is None else np.asarray(p, dtype=float)
    ad = np.asarray(system.jac_x(t, x, p))
    fd = _central_differences(lambda xx: system.rhs(t, xx, p), x, step)
    return _compare(ad, fd)


def check_segment_sensitivity(orbit: Orbit, segment: int = 0, *, step: float = 1e-6
                              ) -> JacobianCheck:
    """AD transition matrix Φ_k of one segment against finite differences of the flow.

    Parameters
    ----------
    orbit : Orbit
        A periodic orbit (a collocation orbit is checked on its shooting view).
    segment : int
        The segment k, 0 <= k < N.
    step : float
        Relative finite-difference step.
    """
    orbit = as_orbit(orbit).shooting_view()
    if not 0 <= segment < orbit.segments:
        raise InputError(f"segment: expected 0 <= segment < {orbit.segments}, got {segment}")
    flow = orbit.segment_map.flow
    h = orbit.period / orbit.segments
    tk = orbit.times[segment]

    def fun(xx: np.ndarray) -> np.ndarray:
        return np.asarray(flow(xx, tk, h, orbit.p_values)).reshape(-1)

    fd = _central_differences(fun, orbit.nodes[segment], step)
    return _compare(np.asarray(orbit.segment_matrices[segment]), fd)
