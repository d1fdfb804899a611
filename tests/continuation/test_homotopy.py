"""continue_to: an orbit followed to other parameter values along a straight line."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from orni_casadi.continuation import HOMOTOPY, continue_to, homotopy_system
from orni_casadi.errors import InputError
from orni_casadi.orbits import find_periodic_orbit
from orni_casadi.system import PeriodicSystem


def _forced_linear() -> PeriodicSystem:
    """x'' + c x' + k x = a cos t: the periodic response is known in closed form."""
    x, t = ca.SX.sym("x", 2), ca.SX.sym("t")
    c, k, a = ca.SX.sym("c"), ca.SX.sym("k"), ca.SX.sym("a")
    return PeriodicSystem(x=x, ode=ca.vertcat(x[1], -k * x[0] - c * x[1] + a * ca.cos(t)),
                          t=t, p=ca.vertcat(c, k, a), p_values=[0.2, 1.7, 0.5],
                          period=2 * np.pi, param_names=["c", "k", "a"], name="linear")


def _response(c: float, k: float, a: float) -> np.ndarray:
    """x(0), x'(0) of the periodic response a Re[e^{it} / (k − 1 + i c)]."""
    z = a / complex(k - 1.0, c)
    return np.array([z.real, -z.imag])


def test_two_parameters_reach_the_closed_form_orbit():
    s = _forced_linear()
    start = find_periodic_orbit(s, [0.0, 0.0])
    hom = continue_to(start, {"k": 3.0, "a": -0.8})
    assert hom.reached and hom.orbit.converged
    np.testing.assert_allclose(hom.orbit.x0, _response(0.2, 3.0, -0.8), atol=1e-9)
    np.testing.assert_allclose(hom.orbit.p_values, [0.2, 3.0, -0.8])
    assert hom.branch.values[-1] == pytest.approx(1.0, abs=1e-12)
    # the homotopy system halfway is the system at the midpoint
    hs = homotopy_system(s, {"k": 3.0, "a": -0.8})
    assert hs.param_names[-1] == HOMOTOPY
    x, t = np.array([0.3, -0.2]), 0.7
    np.testing.assert_allclose(hs.rhs(t, x, [0.2, 1.7, 0.5, 0.5]),
                               s.rhs(t, x, [0.2, 2.35, -0.15]), atol=1e-14)


def test_a_fold_on_the_way_is_reported_where_it_is():
    """ẋ = μ − x² + ε cos t: the stable branch x ≈ √μ meets the unstable one at a fold
    near μ = 0 (exactly 0 for ε = 0); going to μ = −1 the branch turns back there."""
    x, t, mu = ca.SX.sym("x"), ca.SX.sym("t"), ca.SX.sym("mu")
    s = PeriodicSystem(x=x, ode=mu - x**2 + 0.05 * ca.cos(t), t=t, p=mu, p_values=[1.0],
                       period=2 * np.pi, param_names=["mu"], name="fold")
    start = find_periodic_orbit(s, [1.0])
    hom = continue_to(start, {"mu": -1.0})
    assert not hom.reached and hom.orbit is None
    assert "turns back" in hom.message
    assert abs(hom.furthest["mu"]) < 0.01
    # past the fold the branch comes back on the other (x < 0) side
    assert hom.branch.states[-1][0] < 0 < hom.branch.states[0][0]


def test_bad_input():
    s = _forced_linear()
    start = find_periodic_orbit(s, [0.0, 0.0])
    with pytest.raises(InputError, match="values"):
        continue_to(start, {})
    with pytest.raises(InputError):
        continue_to(start, {"nope": 1.0})
    with pytest.raises(InputError, match="not finite"):
        continue_to(start, {"k": float("nan")})
