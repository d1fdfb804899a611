"""The horizon NLP's solution is read back by symbol: with no IPOPT iteration it is the guess."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from orni_casadi.discretization import Collocation, Shooting
from orni_casadi.optim.horizon import HorizonOCP
from orni_casadi.system import PeriodicSystem

PERIOD = 2 * np.pi


def _oscillator() -> PeriodicSystem:
    """x'' + 1.3² x = 0.5 cos t + u, u a parameter (the control)."""
    x, t, u = ca.SX.sym("x", 2), ca.SX.sym("t"), ca.SX.sym("u")
    return PeriodicSystem(x=x, ode=ca.vertcat(x[1], -1.69 * x[0] + 0.5 * ca.cos(t) + u),
                          t=t, p=u, p_values=[0.0], period=PERIOD, param_names=["u"])


@pytest.mark.parametrize("discretization", [Shooting(segments=4, steps=4),
                                            Collocation(elements=4, degree=3)],
                         ids=["shooting", "collocation"])
def test_solution_read_back_by_symbol_is_the_packed_guess(discretization):
    """max_iter = 0: IPOPT returns its starting point, so every part of the result is the
    initial guess it was packed from (nodes, controls, an extra variable) or follows from it
    in closed form (the effort of controls constant per cycle, T u_k² per cycle)."""
    K = 3
    ocp = HorizonOCP(_oscillator(), cycles=K, controls=["u"], discretization=discretization)
    x0 = np.array([0.1, -0.2])
    ocp.start_at(x0)
    rng = np.random.default_rng(7)
    states = rng.normal(size=(ocp.nodes.size2(), 2))
    states[0] = x0                       # the start is fixed: a guess elsewhere is clipped
    u = np.array([0.3, -0.2, 0.45])
    ocp.set_initial(controls={"u": u}, states=states)
    slack = ocp.variable("slack", 2, lower=-1.0, upper=1.0, init=0.25)
    effort = ocp.quadrature("effort", ocp.p_symbol("u") ** 2)
    ocp.quadrature("cycle_effort", ocp.p_symbol("u") ** 2, per_cycle=True)
    ocp.minimize(effort + ca.sumsqr(slack))
    # lifted: the per-segment control copies are packed too, after everything else
    res = ocp.solve(ipopt_options={"max_iter": 0}, lift_controls=True)
    assert res.iterations == 0 and not res.success
    np.testing.assert_array_equal(res.nodes, states)
    np.testing.assert_array_equal(res.controls["u"], u)
    np.testing.assert_array_equal(res.variables["slack"], [0.25, 0.25])
    np.testing.assert_allclose(res.cycle_quadratures["cycle_effort"], PERIOD * u**2,
                               rtol=1e-12)
    assert res.quadratures["effort"] == pytest.approx(PERIOD * np.sum(u**2), rel=1e-12)
    np.testing.assert_array_equal(res.params[:, 0], np.repeat(u, ocp.segments))
    # the same symbols evaluated through the whole decision vector
    np.testing.assert_array_equal(res.value(ocp.nodes).T, states)
    np.testing.assert_array_equal(np.ravel(res.value(slack)), [0.25, 0.25])


def test_quadratures_may_take_the_names_of_the_nlps_own_blocks():
    """A user's name cannot collide with the transcription's blocks ("nodes", "increments")."""
    ocp = HorizonOCP(_oscillator(), cycles=2, controls=["u"],
                     discretization=Shooting(segments=4, steps=4))
    ocp.start_at([0.1, -0.2])
    ocp.set_initial(controls={"u": np.array([0.3, -0.2])})
    ocp.quadrature("nodes", ocp.p_symbol("u") ** 2)
    ocp.quadrature("increments", ocp.p_symbol("u") ** 2, per_cycle=True)
    res = ocp.solve(ipopt_options={"max_iter": 0})
    assert res.quadratures["nodes"] == pytest.approx(PERIOD * (0.3**2 + 0.2**2), rel=1e-12)
    np.testing.assert_allclose(res.cycle_quadratures["increments"], PERIOD * np.array(
        [0.3, 0.2])**2, rtol=1e-12)
