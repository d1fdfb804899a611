import casadi as ca
import numpy as np
import pytest
import scipy.linalg as sla

import orni_casadi as oc
from orni_casadi.control.closed_loop import simulate_periodic_feedback
from orni_casadi.control.linearize import linearize_periodic


@pytest.fixture(scope="module")
def forced_lti_with_inputs():
    a = np.array([[0.2, 1.0], [-1.5, -0.1]])
    e = np.array([[0.0, 1.0], [1.0, 0.3]])
    x = ca.SX.sym("x", 2)
    t = ca.SX.sym("t")
    u = ca.SX.sym("u", 2)
    ode = ca.mtimes(ca.DM(a), x) + ca.vertcat(0, ca.sin(2 * t)) + ca.mtimes(ca.DM(e), u)
    s = oc.PeriodicSystem(x=x, ode=ode, t=t, p=u, p_values=[0.0, 0.0], period=np.pi,
                          param_names=["u1", "u2"])
    return s, a, e


def test_input_matrices_closed_form_and_fd(forced_lti_with_inputs):
    s, a, e = forced_lti_with_inputs
    orb = oc.find_periodic_orbit(s, [0.0, 0.0], segments=8)
    lin = linearize_periodic(orb, ["u1", "u2"])
    h = orb.period / 8
    # ZOH over a segment: B = A⁻¹ (e^{Ah} − I) E; A_k = e^{Ah}.
    np.testing.assert_allclose(lin.B[3], np.linalg.solve(a, sla.expm(a * h) - np.eye(2)) @ e,
                               rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(lin.A[5], sla.expm(a * h), rtol=1e-10)
    np.testing.assert_allclose(lin.monodromy, orb.monodromy, rtol=1e-12)
    with pytest.raises(oc.InputError, match="unknown parameter 'u3'"):
        linearize_periodic(orb, ["u3"])


def test_input_matrices_against_finite_differences_nonlinear():
    x = ca.SX.sym("x", 2)
    t = ca.SX.sym("t")
    c = ca.SX.sym("c", 3)  # damping, stiffness, forcing amplitude
    ode = ca.vertcat(x[1], -c[0] * x[1] - c[1] * ca.sin(x[0]) + c[2] * ca.cos(t))
    s = oc.PeriodicSystem(x=x, ode=ode, t=t, p=c, p_values=[0.4, 1.0, 0.5], period=2 * np.pi,
                          param_names=["damping", "stiffness", "forcing"])
    orb = oc.find_periodic_orbit(s, [0.0, 0.0], segments=10)
    assert orb.converged
    lin = linearize_periodic(orb, ["forcing", "damping"])
    k, h, eps = 6, orb.period / 10, 1e-6
    flow = orb.segment_map.flow
    for j, name in enumerate(["forcing", "damping"]):
        dp = np.zeros(3)
        dp[s.param_index(name)[0]] = eps
        fd = (np.asarray(flow(orb.nodes[k], orb.times[k], h, orb.p_values + dp))
              - np.asarray(flow(orb.nodes[k], orb.times[k], h, orb.p_values - dp))).ravel()
        np.testing.assert_allclose(lin.B[k][:, j], fd / (2 * eps), rtol=1e-6, atol=1e-9)


def test_feedback_simulation_open_loop_stays_on_stable_orbit(forced_lti_with_inputs):
    s, _a, _e = forced_lti_with_inputs
    s = s.replace(ode=s.ode - 0.5 * ca.vertcat(s.x[0], s.x[1]))  # make it stable
    orb = oc.find_periodic_orbit(s, [0.0, 0.0], segments=8)
    lin = linearize_periodic(orb, ["u1"])
    sim = simulate_periodic_feedback(orb, lin, None, orb.x0, periods=2)
    assert sim.final_error < 1e-10 and not sim.diverged
    with pytest.raises(oc.InputError, match="gains: expected shape \\(8, 1, 2\\)"):
        simulate_periodic_feedback(orb, lin, np.zeros((8, 2, 2)), orb.x0)


def test_periodic_lqr_stabilises_an_unstable_forced_orbit():
    # Forced inverted pendulum (unstable orbit); input: a torque held over each segment.
    x = ca.SX.sym("x", 2)
    t = ca.SX.sym("t")
    u = ca.SX.sym("u")
    ode = ca.vertcat(x[1], 2.0 * ca.sin(x[0]) - 0.2 * x[1] + 0.3 * ca.cos(3 * t) + u)
    s = oc.PeriodicSystem(x=x, ode=ode, t=t, p=u, p_values=[0.0], period=2 * np.pi / 3,
                          param_names=["torque"])
    orb = oc.find_periodic_orbit(s, [0.0, 0.0], segments=16)
    assert orb.converged
    assert oc.floquet(orb).spectral_radius > 1.5
    lin = linearize_periodic(orb, ["torque"])
    lqr = oc.periodic_lqr(lin.A, lin.B, np.eye(2), np.eye(1))
    assert np.max(np.abs(lqr.closed_loop_multipliers)) < 1.0
    # The closed-loop multipliers are those of the linearised closed loop A_k − B_k K_k.
    acl = lin.A - lin.B @ lqr.K
    np.testing.assert_allclose(np.abs(lqr.closed_loop_multipliers),
                               np.abs(oc.product_eigenvalues(acl).values), rtol=1e-10)
    start = orb.x0 + np.array([0.05, -0.05])
    open_loop = simulate_periodic_feedback(orb, lin, None, start, periods=10, max_error=3.0)
    closed = simulate_periodic_feedback(orb, lin, lqr.K, start, periods=10)
    assert open_loop.diverged or open_loop.final_error > 1.0
    assert closed.final_error < 1e-6
    # Diverged in the summaries' sense: the error grew past GROWTH_LIMIT times the one given,
    # whether or not the run reached its hard limit; the closed loop's decayed.
    loose = simulate_periodic_feedback(orb, lin, None, start, periods=10)
    assert loose.reference_error == pytest.approx(np.linalg.norm([0.05, -0.05]))
    assert loose.grew() and open_loop.grew() and not closed.grew()
    assert closed.error_growth < 1e-3
    # A disturbance sets the reference: a kick at step 16 from the orbit, then decay.

    def kick(step, x):
        if step == 16:
            x[0] += 0.1
        return x

    kicked = simulate_periodic_feedback(orb, lin, lqr.K, orb.x0, periods=10, disturbance=kick)
    assert kicked.reference_error == pytest.approx(0.1, rel=1e-6) and not kicked.grew()
