"""Periodic orbits by orthogonal collocation: literature values, closed forms, cross-checks."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla

import orni_casadi as oc
from orni_casadi.errors import ConvergenceError, InputError
from orni_casadi.orbits.collocation import (
    CollocationOrbit,
    collocation_scheme,
    find_periodic_orbit_collocation,
)

VDP_PERIOD = 6.663286859323130  # Van der Pol, μ = 1 (literature value)


@pytest.fixture(scope="module")
def vdp_orbit(vdp) -> CollocationOrbit:
    return find_periodic_orbit_collocation(vdp, [2.0, 0.0], period=6.5)


def test_van_der_pol_period_default_settings(vdp_orbit):
    orb = vdp_orbit
    assert orb.converged and orb.iterations <= 6
    assert abs(orb.period - VDP_PERIOD) < 1e-8
    assert orb.residuals[-1] <= 1e-10
    assert orb.nodes.shape == (40, 2) and orb.collocation_states.shape == (40, 4, 2)
    assert orb.unknowns == 40 * 5 * 2 + 1
    # Quadratic convergence: the last ratios r_{k+1}/r_k² stay bounded.
    r = np.array(orb.residuals)
    r = r[r > 1e-13]
    assert np.all(r[-3:] / r[-4:-1] ** 2 < 100.0)


@pytest.mark.parametrize("scheme, tol", [("legendre", 1e-8), ("radau", 5e-8)])
@pytest.mark.parametrize("phase", ["integral", "poincare"])
def test_van_der_pol_schemes_and_phase_conditions(vdp, scheme, tol, phase):
    orb = find_periodic_orbit_collocation(vdp, [2.0, 0.0], period=6.5, scheme=scheme,
                                          phase=phase)
    assert orb.converged and orb.scheme == scheme and orb.phase == phase
    assert abs(orb.period - VDP_PERIOD) < tol


def test_collocation_orbit_is_a_solution_of_the_ode(vdp, vdp_orbit):
    # Element boundaries follow an independent simulation (rk8) from x0 to the superconvergent
    # O(h^2d); between them the polynomial is O(h^(d+1)) accurate.
    xs = oc.simulate(vdp, vdp_orbit.x0, vdp_orbit.times, steps_per_interval=20)
    np.testing.assert_allclose(vdp_orbit.nodes, xs[:-1], atol=1e-8)
    t = np.linspace(0.0, vdp_orbit.period, 57)
    xs = oc.simulate(vdp, vdp_orbit.x0, t, steps_per_interval=20)
    np.testing.assert_allclose(vdp_orbit.state_at(t), xs, atol=3e-5)
    np.testing.assert_allclose(vdp_orbit.state_at(vdp_orbit.period), vdp_orbit.x0, atol=1e-10)
    tt, xx = vdp_orbit.trajectory(5)
    assert tt.shape == (201,) and xx.shape == (201, 2)


def test_collocation_against_shooting(vdp, vdp_orbit):
    shoot_indep = oc.find_periodic_orbit(vdp, [2.0, 0.0], period=6.5, segments=20)
    assert abs(shoot_indep.period - vdp_orbit.period) < 1e-8
    shoot = vdp_orbit.to_shooting(20)
    assert shoot.converged and shoot.iterations <= 3
    # Same orbit: the collocation polynomial at the shooting node times.
    np.testing.assert_allclose(vdp_orbit.state_at(shoot.times[:-1]), shoot.nodes, atol=1e-6)
    fl_c = oc.floquet(vdp_orbit)
    fl_s = oc.floquet(shoot_indep)
    fl_cs = oc.floquet(vdp_orbit, discretization=oc.Shooting(segments=20))
    np.testing.assert_allclose(fl_c.multipliers, fl_s.multipliers, atol=1e-6)
    np.testing.assert_allclose(fl_cs.multipliers, fl_s.multipliers, atol=1e-8)
    assert fl_c.trivial_index == 0 and fl_c.trivial_error < 1e-8
    # The trivial mode of the condensed monodromy is the flow direction at x0.
    f0 = vdp.rhs(0.0, vdp_orbit.x0)
    v = np.real(fl_c.modes[:, fl_c.trivial_index])
    assert abs(abs(v @ f0) / np.linalg.norm(f0) - 1.0) < 1e-7
    assert vdp_orbit.segment_matrices.shape == (40, 2, 2)


@pytest.mark.parametrize("scheme", ["legendre", "radau"])
def test_forced_lti_closed_form(forced_lti, scheme):
    system, a, b, omega = forced_lti
    orb = find_periodic_orbit_collocation(system, np.zeros(3), scheme=scheme)
    assert orb.converged and orb.iterations == 1  # linear: one Newton step
    def exact(t):
        z = np.linalg.solve(1j * omega * np.eye(3) - a, b)
        return np.real(z[None, :] * np.exp(1j * omega * np.atleast_1d(t))[:, None])
    np.testing.assert_allclose(orb.nodes, exact(orb.times[:-1]), atol=1e-10)
    t = np.linspace(0.0, orb.period, 23)
    np.testing.assert_allclose(orb.state_at(t), exact(t), atol=1e-8)
    m = sla.expm(a * orb.period)
    np.testing.assert_allclose(orb.monodromy, m, atol=1e-9)
    mu = np.linalg.eigvals(m)
    mu = mu[np.lexsort((-np.angle(mu), -np.abs(mu)))]
    fl = oc.floquet(orb)
    np.testing.assert_allclose(fl.multipliers, mu, rtol=1e-9)
    assert fl.trivial_index is None


def test_one_mapped_function_over_elements(vdp):
    # The equations are one element Function mapped over the elements (casadi Map), not a
    # Python loop of graph copies: the element graph does not depend on the element count.
    for n_el, tol in ((1, 2.0), (3, 1e-5), (80, 1e-8)):  # one element: a crude polynomial
        # (whose error estimate exceeds the default threshold: accepted here explicitly)
        orb = find_periodic_orbit_collocation(vdp, [2.0, 0.0], period=6.5, elements=n_el,
                                              degree=3 if n_el == 80 else 9,
                                              error_threshold=np.inf if n_el == 1 else None)
        assert orb.converged and abs(orb.period - VDP_PERIOD) < tol
        res_map, jac_map = vdp.cached(("collocation_maps", n_el, orb.degree, "legendre"),
                                      lambda: pytest.fail("the maps were not cached"))
        if n_el > 1:  # map(1) is the element Function itself
            assert res_map.class_name() == "Map" and jac_map.class_name() == "Map"
        assert jac_map.n_in() == 4 and jac_map.size_in(0) == (2, n_el * (orb.degree + 1))


def test_warm_start_from_orbits(vdp, vdp_orbit):
    orb = find_periodic_orbit_collocation(vdp, initial=vdp_orbit, elements=30, degree=5)
    assert orb.converged and orb.iterations <= 2
    shoot = oc.find_periodic_orbit(vdp, [2.0, 0.0], period=6.5, segments=10)
    orb2 = find_periodic_orbit_collocation(vdp, initial=shoot)
    assert orb2.converged and orb2.iterations <= 3
    assert abs(orb2.period - VDP_PERIOD) < 1e-8
    # A period guess far from the guess orbit's: the same phase of the cycle is used, so the
    # start is still close (first defect well below the orbit's amplitude).
    orb3 = find_periodic_orbit_collocation(vdp, initial=shoot, period=7.5)
    assert orb3.converged and orb3.residuals[0] < 1.0
    assert abs(orb3.period - VDP_PERIOD) < 1e-8


def test_scheme_coefficients():
    cs = collocation_scheme(3, "radau")
    assert cs.tau[-1] == pytest.approx(1.0) and cs.D[-1] == pytest.approx(1.0)
    cs = collocation_scheme(4, "legendre")
    assert cs.B.sum() == pytest.approx(1.0)
    # The basis interpolates: ℓ_r(τ_q) = δ_rq.
    np.testing.assert_allclose(cs.basis(cs.nodes), np.eye(5), atol=1e-12)


def test_failure_and_input_errors(vdp, forced_lti):
    orb = find_periodic_orbit_collocation(vdp, [2.0, 0.0], period=6.5, max_iter=1)
    assert not orb.converged and "maximum number" in orb.message
    with pytest.raises(ConvergenceError):
        find_periodic_orbit_collocation(vdp, [2.0, 0.0], period=6.5, max_iter=1,
                                        raise_on_failure=True)
    with pytest.raises(InputError, match="period"):
        find_periodic_orbit_collocation(vdp, [2.0, 0.0])
    with pytest.raises(InputError, match="scheme"):
        find_periodic_orbit_collocation(vdp, [2.0, 0.0], period=6.5, scheme="lobatto")
    with pytest.raises(InputError, match="degree"):
        find_periodic_orbit_collocation(vdp, [2.0, 0.0], period=6.5, degree=0)
    with pytest.raises(InputError, match="elements"):
        find_periodic_orbit_collocation(vdp, [2.0, 0.0], period=6.5, elements=2.5)
    with pytest.raises(InputError, match="phase"):
        find_periodic_orbit_collocation(vdp, [2.0, 0.0], period=6.5, phase="none")
    with pytest.raises(InputError, match="x0"):
        find_periodic_orbit_collocation(vdp, [2.0, 0.0, 1.0], period=6.5)
    with pytest.raises(InputError, match="forced"):
        find_periodic_orbit_collocation(forced_lti[0], np.zeros(3), period=1.0)
    with pytest.raises(TypeError):
        find_periodic_orbit_collocation(vdp, [2.0, 0.0], period=6.5, segments=4)
    good = find_periodic_orbit_collocation(forced_lti[0], np.zeros(3), elements=10)
    with pytest.raises(InputError, match="method"):
        oc.floquet(good, method="qr")
    with pytest.raises(InputError, match="not converged"):
        oc.floquet(orb)
    # The deprecated alias still answers, with a warning.
    with pytest.warns(DeprecationWarning):
        alias = oc.floquet_from_collocation(good)
    np.testing.assert_allclose(alias.multipliers, oc.floquet(good).multipliers, rtol=1e-12)
