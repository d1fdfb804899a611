import numpy as np
import pytest
import scipy.integrate as si
import scipy.linalg as sla

import orni_casadi as oc
import orni_casadi.integrators

VDP_PERIOD = 6.663286859323130  # Van der Pol, μ = 1 (literature value)


@pytest.mark.parametrize("segments", [1, 12])
def test_forced_lti_orbit_and_monodromy(forced_lti, segments):
    system, a, b, omega = forced_lti
    orb = oc.find_periodic_orbit(system, np.zeros(3), segments=segments,
                                 steps_per_segment=96 // segments)
    assert orb.converged
    # Closed form: x*(t) = Re[(iωI − A)^{-1} b e^{iωt}], M = expm(A T).
    xp = np.real(np.linalg.solve(1j * omega * np.eye(3) - a, b))
    np.testing.assert_allclose(orb.x0, xp, atol=1e-10)
    np.testing.assert_allclose(orb.monodromy, sla.expm(a * orb.period), rtol=1e-9, atol=1e-12)
    mu = np.linalg.eigvals(sla.expm(a * orb.period))
    mu = mu[np.lexsort((-np.angle(mu), -np.abs(mu)))]
    fl = oc.floquet(orb)
    np.testing.assert_allclose(fl.multipliers, mu, rtol=1e-9)
    assert fl.trivial_index is None


def test_van_der_pol_period_multipliers_liouville(vdp):
    orb = oc.find_periodic_orbit(vdp, [2.0, 0.0], period=6.5, segments=20)
    assert orb.converged and orb.iterations <= 6
    assert abs(orb.period - VDP_PERIOD) < 1e-9
    fl = oc.floquet(orb)
    assert fl.trivial_index == 0 and fl.trivial_error < 1e-8
    # Second method: variational equations with scipy's DOP853 at tight tolerance.
    def var(t, y):
        x, v = y[:2]
        j = np.array([[0.0, 1.0], [-1 - 2 * x * v, 1 - x ** 2]])
        return np.concatenate([[v, (1 - x ** 2) * v - x], (j @ y[2:].reshape(2, 2)).ravel()])
    sol = si.solve_ivp(var, (0, orb.period), np.concatenate([orb.x0, np.eye(2).ravel()]),
                       method="DOP853", rtol=1e-13, atol=1e-14)
    mu_ref = np.sort(np.abs(np.linalg.eigvals(sol.y[2:, -1].reshape(2, 2))))
    assert abs(fl.multipliers[1].real - mu_ref[0]) / mu_ref[0] < 1e-8
    np.testing.assert_allclose(sol.y[:2, -1], orb.x0, atol=1e-9)  # closes on itself
    lv = oc.liouville_check(orb)
    assert lv.error < 1e-9 and abs(lv.log_det_monodromy - lv.log_det_trace_integral) < 1e-8


def test_quadratic_convergence(vdp):
    orb = oc.find_periodic_orbit(vdp, [2.0, 0.0], period=6.5, segments=20, tol=1e-12)
    r = np.array(orb.residuals)
    assert orb.converged and all(s == 1.0 for s in orb.step_lengths[-3:])
    # Quadratic: r_{k+1} ≈ C r_k², with C bounded, over the last steps (not linear: ratio → 0).
    r = r[r > 1e-13]  # above the rounding floor
    c = r[-3:] / r[-4:-1] ** 2
    assert np.all(c < 10.0)
    assert r[-1] / r[-2] < 1e-4 and orb.residuals[-1] < 1e-12


def test_monodromy_from_any_node_and_trajectory(vdp):
    orb = oc.find_periodic_orbit(vdp, [2.0, 0.0], period=6.5, segments=10)
    ref = np.sort(np.abs(np.linalg.eigvals(orb.monodromy)))
    for node in (3, 7):
        m = orb.monodromy_at(node)
        np.testing.assert_allclose(np.sort(np.abs(np.linalg.eigvals(m))), ref, rtol=1e-8)
        np.testing.assert_allclose(oc.floquet(orb, node=node).multipliers,
                                   oc.floquet(orb).multipliers, rtol=1e-8)
    t, x = orb.trajectory(samples=5)
    assert t.shape == (51,) and x.shape == (51, 2)
    np.testing.assert_allclose(x[-1], x[0], atol=1e-9)
    np.testing.assert_allclose(x[::5], np.vstack([orb.nodes, orb.x0]), atol=1e-9)
    check = oc.check_segment_sensitivity(orb, 4)
    assert check.max_rel_error < 1e-7
    assert oc.check_jacobian(vdp, [0.7, -1.2]).max_rel_error < 1e-8


@pytest.mark.parametrize("method", ["rk4", "rk", "collocation", "cvodes"])
def test_integrators_agree_on_the_orbit(vdp, method):
    orb = oc.find_periodic_orbit(vdp, [2.0, 0.0], period=6.5, segments=20, integrator=method,
                                 steps_per_segment=60 if method in ("rk4", "rk") else None)
    assert orb.converged
    assert abs(orb.period - VDP_PERIOD) < 1e-8
    ref = oc.find_periodic_orbit(vdp, [2.0, 0.0], period=6.5, segments=20)
    np.testing.assert_allclose(oc.floquet(orb).multipliers, oc.floquet(ref).multipliers,
                               rtol=1e-6)


def test_node_guesses_and_forced_period_checks(forced_lti):
    system, *_ = forced_lti
    orb = oc.find_periodic_orbit(system, np.zeros((8, 3)), segments=8)
    assert orb.converged and orb.iterations == 1  # linear problem: one Newton step
    with pytest.raises(oc.InputError, match="forced with period"):
        oc.find_periodic_orbit(system, np.zeros(3), period=1.0)
    with pytest.raises(oc.InputError, match="expected shape \\(3,\\) or \\(8, 3\\)"):
        oc.find_periodic_orbit(system, np.zeros((7, 3)), segments=8)


def test_bad_input_and_failure_reporting(vdp):
    with pytest.raises(oc.InputError, match="x0: expected shape \\(2,\\)"):
        oc.find_periodic_orbit(vdp, [1.0, 2.0, 3.0], period=6.5)
    with pytest.raises(oc.InputError, match="non-finite entries for states \\['v'\\]"):
        oc.find_periodic_orbit(vdp, [1.0, np.nan], period=6.5)
    with pytest.raises(oc.InputError, match="period: expected a positive"):
        oc.find_periodic_orbit(vdp, [2.0, 0.0], period=-6.5)
    with pytest.raises(oc.InputError, match="autonomous; give a guess"):
        oc.find_periodic_orbit(vdp, [2.0, 0.0])
    with pytest.raises(oc.InputError, match="segments"):
        oc.find_periodic_orbit(vdp, [2.0, 0.0], period=6.5, segments=0)
    orb = oc.find_periodic_orbit(vdp, [2.0, 0.0], period=6.5, max_iter=1)
    assert not orb.converged and "maximum number of iterations" in orb.message
    assert orb.residuals[-1] > orb.tol
    with pytest.raises(oc.ConvergenceError, match="periodic orbit not found"):
        oc.find_periodic_orbit(vdp, [2.0, 0.0], period=6.5, max_iter=1, raise_on_failure=True)
    with pytest.raises(oc.InputError, match="not converged"):
        oc.floquet(orb)
    # A guess whose simulation blows up is refused with the segment named.
    with pytest.raises(oc.InputError, match="blew up in segment"):
        oc.find_periodic_orbit(vdp.with_params(mu=-3.0), [50.0, 50.0], period=50.0, segments=5)


@pytest.mark.skipif(not oc.integrators.compiler_available(), reason="no C compiler")
@pytest.mark.parametrize("structure", ["inline", "rhs"])
def test_compiled_segment_maps_give_the_same_orbit(vdp, structure):
    ref = oc.find_periodic_orbit(vdp, [2.0, 0.0], period=6.5, segments=10)
    orb = oc.find_periodic_orbit(vdp, [2.0, 0.0], period=6.5, segments=10, compiled=structure)
    assert orb.compiled == structure and orb.converged
    np.testing.assert_allclose(orb.nodes, ref.nodes, atol=1e-12)
    np.testing.assert_allclose(orb.segment_matrices, ref.segment_matrices, atol=1e-11)
    np.testing.assert_allclose(orb.dxf_dh, ref.dxf_dh, atol=1e-11)


def test_compiled_true_picks_the_structure_by_size(vdp, monkeypatch):
    if not oc.integrators.compiler_available():
        pytest.skip("no C compiler")
    assert oc.segment_map(vdp, "rk8", 8, compiled=True).compiled == "inline"
    monkeypatch.setattr(oc.integrators, "INLINE_LIMIT", 0)
    assert oc.segment_map(vdp, "rk8", 8, compiled=True).compiled == "rhs"
    with pytest.raises(oc.InputError, match="compiled: needs integrator"):
        oc.segment_map(vdp, "cvodes", compiled=True)
