import casadi as ca
import numpy as np
import pytest
import scipy.integrate as si
import scipy.linalg as sla

import orni_casadi as oc
from orni_casadi.integrators import segment_map


def _reference_flow(system, x0, t0, h):
    sol = si.solve_ivp(lambda t, x: system.rhs(t, x), (t0, t0 + h), x0, method="DOP853",
                       rtol=1e-13, atol=1e-13)
    return sol.y[:, -1]


@pytest.mark.parametrize("method,steps,tol", [("rk8", None, 1e-10), ("rk4", 200, 1e-9),
                                              ("rk", 200, 1e-9), ("collocation", None, 1e-9),
                                              ("cvodes", None, 1e-8)])
def test_flow_matches_reference(vdp, method, steps, tol):
    smap = segment_map(vdp, method, steps)
    xf = np.asarray(smap.flow([1.5, -0.3], 0.2, 0.5, vdp.p_values)).ravel()
    np.testing.assert_allclose(xf, _reference_flow(vdp, [1.5, -0.3], 0.2, 0.5), atol=tol)


def test_rk8_is_eighth_order(vdp):
    ref = _reference_flow(vdp, [2.0, 0.0], 0.0, 2.0)
    errs = [np.linalg.norm(np.asarray(segment_map(vdp, "rk8", k).flow([2.0, 0.0], 0, 2.0, 1.0))
                           .ravel() - ref) for k in (8, 16)]
    assert 2 ** 7 < errs[0] / errs[1] < 2 ** 9  # → 2⁸ as h → 0


def test_lti_transition_matrix_is_expm(forced_lti):
    system, a, _b, _omega = forced_lti
    smap = segment_map(system)
    _, phi, _ = smap.flow_sens([0.1, 0.2, 0.3], 0.4, 0.7, system.p_values)
    np.testing.assert_allclose(np.asarray(phi), sla.expm(0.7 * a), rtol=1e-11, atol=1e-12)


@pytest.mark.parametrize("method", ["rk8", "rk", "collocation", "cvodes"])
def test_parameter_sensitivities_against_finite_differences(method):
    # Three parameter directions: the case where plain CVODES sensitivities are wrong in 3.8.2.
    x = ca.SX.sym("x", 2)
    p = ca.SX.sym("p", 3)
    ode = ca.vertcat(-p[0] * x[0] + p[1] * x[1], -p[2] * x[1] + ca.sin(x[0]))
    s = oc.PeriodicSystem(x=x, ode=ode, p=p, p_values=[0.5, 0.8, 0.3], name="three")
    smap = segment_map(s, method)
    fun = smap.flow_param_sens([0, 1, 2])
    x0, h = np.array([1.0, 0.5]), 1.3
    _, _, dp = fun(x0, 0.0, h, s.p_values)
    fd = np.column_stack([
        (np.asarray(smap.flow(x0, 0, h, s.p_values + e)).ravel()
         - np.asarray(smap.flow(x0, 0, h, s.p_values - e)).ravel()) / 2e-6
        for e in 1e-6 * np.eye(3)])
    np.testing.assert_allclose(np.asarray(dp), fd, rtol=1e-6, atol=1e-8)


def test_simulate_and_errors(vdp):
    t = np.linspace(0, 3, 31)
    xs = oc.simulate(vdp, [2.0, 0.0], t)
    np.testing.assert_allclose(xs[-1], _reference_flow(vdp, [2.0, 0.0], 0.0, 3.0), atol=1e-9)
    with pytest.raises(oc.InputError, match="unknown method 'euler'"):
        segment_map(vdp, "euler")
    with pytest.raises(oc.InputError, match="steps_per_segment"):
        segment_map(vdp, "rk4", 0)
    with pytest.raises(oc.InputError, match="t_grid"):
        oc.simulate(vdp, [2.0, 0.0], [0.0, 0.0])


def _forced_duffing() -> oc.PeriodicSystem:
    x, t, p = ca.SX.sym("x", 2), ca.SX.sym("t"), ca.SX.sym("p", 2)
    ode = ca.vertcat(x[1], -0.2 * x[1] - x[0] - p[0] * x[0] ** 3 + p[1] * ca.cos(1.3 * t))
    return oc.PeriodicSystem(x=x, ode=ode, t=t, p=p, p_values=[0.8, 0.5],
                             period=2 * np.pi / 1.3, name="duffing")


@pytest.mark.parametrize("method,steps", [("rk8", 3), ("rk4", 5)])
def test_variational_sensitivities_equal_ad_of_the_unrolled_scheme(method, steps):
    # Reference: CasADi's AD Jacobian of the unrolled RK scheme in SX (the former
    # construction); the variational equations must agree with it to rounding.
    s = _forced_duffing()
    step = oc.integrators.explicit_rk_step(s, method)
    x0, t0, h, p = ca.SX.sym("x0", 2), ca.SX.sym("t0"), ca.SX.sym("h"), ca.SX.sym("p", 2)
    x = x0
    for i in range(steps):
        x = step(x, t0 + i * h / steps, h / steps, p)
    ref = ca.Function("ref", [x0, t0, h, p],
                      [x, ca.jacobian(x, x0), ca.jacobian(x, h), ca.jacobian(x, p)])
    smap = segment_map(s, method, steps)
    args = ([0.9, -0.4], 0.3, 0.8, s.p_values)
    xf_ref, phi_ref, dh_ref, dp_ref = (np.asarray(v) for v in ref(*args))
    xf, phi, dh = (np.asarray(v) for v in smap.flow_sens(*args))
    np.testing.assert_allclose(np.asarray(smap.flow(*args)), xf_ref, rtol=1e-14, atol=1e-15)
    np.testing.assert_allclose(xf, xf_ref, rtol=1e-14, atol=1e-15)
    np.testing.assert_allclose(phi, phi_ref, rtol=1e-13, atol=1e-14)
    np.testing.assert_allclose(dh, dh_ref, rtol=1e-13, atol=1e-14)
    _, phi_p, dp = (np.asarray(v) for v in smap.flow_param_sens([1, 0])(*args))
    np.testing.assert_allclose(phi_p, phi_ref, rtol=1e-13, atol=1e-14)
    np.testing.assert_allclose(dp, dp_ref[:, [1, 0]], rtol=1e-13, atol=1e-14)
    # And against central finite differences of the flow in the state and the length.
    eps = 1e-6
    fd_h = (np.asarray(smap.flow(args[0], 0.3, 0.8 + eps, s.p_values))
            - np.asarray(smap.flow(args[0], 0.3, 0.8 - eps, s.p_values))) / (2 * eps)
    np.testing.assert_allclose(dh, fd_h, rtol=1e-7, atol=1e-9)
    fd_x = np.column_stack([
        (np.asarray(smap.flow(np.add(args[0], e), 0.3, 0.8, s.p_values))
         - np.asarray(smap.flow(np.subtract(args[0], e), 0.3, 0.8, s.p_values))).ravel()
        / (2 * eps) for e in eps * np.eye(2)])
    np.testing.assert_allclose(phi, fd_x, rtol=1e-7, atol=1e-9)
