"""Options of the Newton driver and the orbit solvers: ``min_step`` belongs to the Armijo line
search (refused with another globalisation instead of quietly switching to, or ignoring, the
line search); the step convergence test stops on a small step without evaluating there."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

import orni_casadi as oc
from orni_casadi.errors import InputError
from orni_casadi.orbits.newton import (
    ArmijoLineSearch,
    FullStep,
    Linearization,
    NewtonProblem,
    as_globalization,
    newton_solve,
)


@pytest.fixture(scope="module")
def vdp() -> oc.PeriodicSystem:
    x = ca.SX.sym("x", 2)
    return oc.PeriodicSystem(x=x, ode=ca.vertcat(x[1], (1 - x[0] ** 2) * x[1] - x[0]),
                             name="vdp")


def test_min_step_selects_the_armijo_step_floor():
    assert as_globalization("armijo", 0.125) == ArmijoLineSearch(min_step=0.125)
    assert as_globalization(True, 0.125) == ArmijoLineSearch(min_step=0.125)


@pytest.mark.parametrize("choice", ["dogleg", False])
def test_min_step_with_another_globalisation_names_both_options(choice):
    with pytest.raises(InputError, match=r"line_search=.*, min_step=0\.125: min_step is the "
                                         "smallest step of the Armijo line search"):
        as_globalization(choice, 0.125)


def test_the_orbit_solvers_refuse_min_step_with_the_default_dogleg(vdp):
    with pytest.raises(InputError, match="line_search='dogleg', min_step"):
        oc.find_periodic_orbit(vdp, [2.0, 0.0], period=6.6, min_step=0.125)
    with pytest.raises(InputError, match="line_search='dogleg', min_step"):
        oc.find_periodic_orbit_collocation(vdp, [2.0, 0.0], period=6.6, min_step=0.125)
    orbit = oc.find_periodic_orbit(vdp, [2.0, 0.0], period=6.6, line_search="armijo",
                                   min_step=0.125)
    assert orbit.converged


class Cubic(NewtonProblem):
    """w³ = 8 (root 2), counting the evaluations."""

    linearize_full_step = True  # one evaluation per full step

    def __init__(self) -> None:
        self.evaluations = 0

    def residual(self, w):
        return self.linearize(w).residual

    def linearize(self, w):
        self.evaluations += 1
        return Linearization(np.array([w[0] ** 3 - 8.0]), np.array([[3 * w[0] ** 2]]))

    def solve(self, jac, rhs):
        return np.linalg.solve(jac, rhs)


def test_step_convergence_takes_the_small_step_without_evaluating_there():
    ref = Cubic()
    by_residual = newton_solve(ref, [3.0], tol=1e-12, globalization=FullStep())
    prob = Cubic()
    rep = newton_solve(prob, [3.0], tol=1e-12, globalization=FullStep(), convergence="step")
    assert rep.converged and "step" in rep.message
    assert rep.x[0] == pytest.approx(2.0, abs=1e-14)
    # The last step is below tol·max(1, |w|); it is taken, F is not evaluated after it (the
    # report's linearisation is the one the step came from).
    assert prob.evaluations == rep.iterations == len(rep.residuals)
    assert abs(rep.linearization.residual[0]) == rep.residuals[-1] > 0.0
    assert abs(rep.x[0] - by_residual.x[0]) <= 1e-12 * 2
    # A residual already at zero does not stop the step test before its first step.
    at_root = newton_solve(Cubic(), [2.0], tol=1e-12, globalization=FullStep(),
                           convergence="step")
    assert at_root.converged and at_root.iterations == 1 and at_root.x[0] == 2.0
    not_yet = newton_solve(Cubic(), [3.0], tol=1e-12, max_iter=2, globalization=FullStep(),
                           convergence="step")
    assert not not_yet.converged and "maximum number of iterations (2)" in not_yet.message
    with pytest.raises(InputError, match="convergence"):
        newton_solve(Cubic(), [3.0], convergence="residuals")
