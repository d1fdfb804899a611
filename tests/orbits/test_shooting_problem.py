"""The public multiple-shooting equations: Jacobian and parameter derivative against central
differences of the residual, and the orbit assembled from a solve."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

import orni_casadi as oc
from orni_casadi.integrators import segment_map
from orni_casadi.orbits.newton import newton_solve


def duffing(w: float = 1.2) -> oc.PeriodicSystem:
    """Forced Duffing oscillator whose forcing period 2π/ω depends on a parameter."""
    x = ca.SX.sym("x", 2)
    t = ca.SX.sym("t")
    om, a = ca.SX.sym("w"), ca.SX.sym("a")
    ode = ca.vertcat(x[1], -0.2 * x[1] - x[0] - 0.3 * x[0] ** 3 + a * ca.cos(om * t))
    return oc.PeriodicSystem(x=x, ode=ode, t=t, p=ca.vertcat(om, a), p_values=[w, 0.5],
                             period=2 * ca.pi / om, param_names=["w", "a"], name="duffing")


def vanderpol(mu: float = 1.0) -> oc.PeriodicSystem:
    """Autonomous van der Pol oscillator: the period is an unknown."""
    x = ca.SX.sym("x", 2)
    m = ca.SX.sym("mu")
    ode = ca.vertcat(x[1], m * (1 - x[0] ** 2) * x[1] - x[0])
    return oc.PeriodicSystem(x=x, ode=ode, p=m, p_values=[mu], param_names=["mu"], name="vdp")


def problem(system: oc.PeriodicSystem, segments: int = 6) -> oc.ShootingProblem:
    p = np.asarray(system.p_values, dtype=float)
    period = float("nan") if system.autonomous else system.period
    return oc.ShootingProblem(system, segment_map(system, "rk8", 12), segments, 0.3, p, period)


def _point(sh: oc.ShootingProblem, period: float, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return sh.pack(rng.normal(scale=0.8, size=(sh.n_seg, sh.n)), period)


@pytest.mark.parametrize("make, period", [(duffing, None), (vanderpol, 6.6)])
def test_jacobian_against_central_differences_of_the_residual(make, period):
    system = make()
    sh = problem(system)
    w = _point(sh, period if period is not None else system.period, seed=4)
    lin = sh.linearize(w)
    np.testing.assert_allclose(lin.residual, sh.residual(w), rtol=0, atol=1e-13)
    jac = lin.jacobian.toarray()
    assert jac.shape == (sh.size, sh.size)
    h = 1e-6
    fd = np.column_stack([(sh.residual(w + h * e) - sh.residual(w - h * e)) / (2 * h)
                          for e in np.eye(w.size)])
    if sh.free_period:
        # The phase row is the plane through the current iterate (its residual stays zero):
        # its Jacobian row is f(t0, x_0)ᵀ, not a derivative of the residual.
        np.testing.assert_allclose(jac[-1, : sh.n], system.rhs(sh.t0, w[: sh.n]), rtol=1e-14)
        jac, fd = jac[:-1], fd[:-1]
    np.testing.assert_allclose(jac, fd, rtol=1e-6, atol=1e-6 * np.abs(fd).max())
    phi, dh = lin.data
    assert phi.shape == (sh.n_seg, sh.n, sh.n) and dh.shape == (sh.n_seg, sh.n)


@pytest.mark.parametrize("make, period, index", [(duffing, None, 0), (duffing, None, 1),
                                                 (vanderpol, 6.6, 0)])
def test_parameter_derivative_against_central_differences(make, period, index):
    system = make()
    sh = problem(system)
    w = _point(sh, period if period is not None else system.period, seed=7)
    d = sh.parameter_derivative(w, index)
    assert d.shape == (sh.size,)
    h = 1e-6
    ends = []
    for sign in (1, -1):
        p = np.array(system.p_values, dtype=float)
        p[index] += sign * h
        moved = system.replace(p_values=p)
        # A forced system's grid moves with its period T(p).
        other = oc.ShootingProblem(system, sh.smap, sh.n_seg, sh.t0, p,
                                   float("nan") if system.autonomous else moved.period)
        ends.append(other.residual(w))
    np.testing.assert_allclose(d, (ends[0] - ends[1]) / (2 * h), rtol=1e-6, atol=1e-8)
    if sh.free_period:
        assert d[-1] == 0.0


def test_orbit_from_a_solve_is_the_orbit_of_find_periodic_orbit():
    system = duffing()
    disc = oc.Shooting(segments=6, steps=12)
    ref = oc.find_periodic_orbit(system, [0.5, 0.0], discretization=disc, t0=0.3,
                                 line_search=False, settle=0)
    sh = problem(system)
    rep = newton_solve(sh, sh.pack(ref.nodes, ref.period), tol=1e-10,
                       globalization=oc.orbits.FullStep())
    orbit = sh.orbit(rep)
    assert isinstance(orbit, oc.PeriodicOrbit) and orbit.converged
    assert orbit.system is system and orbit.tol == 1e-10
    np.testing.assert_allclose(orbit.nodes, ref.nodes, atol=1e-12)
    np.testing.assert_allclose(orbit.monodromy, ref.monodromy, atol=1e-10)
    np.testing.assert_allclose(orbit.times, 0.3 + system.period * np.arange(7) / 6,
                               rtol=1e-15)
    assert orbit.discretization == disc
    # At other parameter values the orbit belongs to a copy of the system with them.
    p = np.array([1.25, 0.5])
    other = oc.ShootingProblem(system, sh.smap, 6, 0.3, p, system.replace(p_values=p).period)
    moved = other.orbit(newton_solve(other, sh.pack(ref.nodes, 0.0), tol=1e-10))
    assert moved.converged and moved.system is not system
    np.testing.assert_array_equal(moved.system.p_values, p)
    np.testing.assert_array_equal(moved.p_values, p)
