"""``min_step`` belongs to the Armijo line search: the solvers refuse it with another
globalisation instead of quietly switching to (or ignoring) the line search."""

from __future__ import annotations

import casadi as ca
import pytest

import orni_casadi as oc
from orni_casadi.errors import InputError
from orni_casadi.orbits.newton import ArmijoLineSearch, as_globalization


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
