"""Degenerate "orbits" (a collapsed period, an equilibrium) are refused, not converged."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

import orni_casadi as oc
from orni_casadi.errors import InputError
from orni_casadi.orbits.degenerate import degeneracy_message, minimal_period_note

SOLVERS = [oc.find_periodic_orbit, oc.find_periodic_orbit_collocation]
VDP_PERIOD = 6.663286859323130


def _autonomous(ode, name):
    x = ca.SX.sym("x", 2)
    return oc.PeriodicSystem(x=x, ode=ode(x), name=name)


@pytest.fixture(scope="module")
def node():
    return _autonomous(lambda x: ca.vertcat(-x[0], -2 * x[1]), "node")


@pytest.fixture(scope="module")
def oscillator():
    return _autonomous(lambda x: ca.vertcat(x[1], -x[0]), "oscillator")


@pytest.fixture(scope="module")
def mathieu():
    y, t = ca.SX.sym("y", 2), ca.SX.sym("t")
    return oc.PeriodicSystem(x=y, t=t, ode=ca.vertcat(y[1], -(1 + 0.2 * ca.cos(t)) * y[0]),
                             period=2 * np.pi, name="mathieu")


@pytest.mark.parametrize("solve", SOLVERS)
def test_stable_node_period_collapse_is_refused(node, solve):
    orb = solve(node, [1.0, 1.0], period=1.0)
    assert not orb.converged
    assert "not a periodic orbit" in orb.message
    assert "collapsed" in orb.message or "equilibrium" in orb.message
    with pytest.raises(InputError, match="not converged"):
        oc.floquet(orb)  # no multipliers [1, 1] of a non-orbit
    with pytest.raises(oc.ConvergenceError):
        solve(node, [1.0, 1.0], period=1.0, raise_on_failure=True)


@pytest.mark.parametrize("solve", SOLVERS)
@pytest.mark.parametrize("x0, guess", [((0.1, 0.0), 6.0), ((0.0, 0.0), 6.0), ((2.0, 0.0), 0.01),
                                       ((2.0, 0.0), 0.1), ((2.0, 0.0), 0.5), ((2.0, 0.0), 1.0),
                                       ((2.0, 0.0), 2.0)])
def test_van_der_pol_equilibrium_or_collapse_is_refused(vdp, solve, x0, guess):
    orb = solve(vdp, list(x0), period=guess)
    if orb.converged:  # a converged answer must be the true cycle, never the equilibrium
        assert orb.period == pytest.approx(VDP_PERIOD, rel=1e-6)
        assert np.max(np.abs(orb.x0)) > 0.5
    else:
        assert orb.message  # a failure says why
    if np.max(np.abs(orb.x0)) < 1e-6 and not orb.converged:
        assert "equilibrium" in orb.message and "x = " in orb.message


def test_van_der_pol_at_the_origin_names_the_equilibrium(vdp):
    orb = oc.find_periodic_orbit(vdp, [0.0, 0.0], period=6.0)
    assert not orb.converged
    assert "equilibrium (x = 0, v = 0" in orb.message


@pytest.mark.parametrize("solve", SOLVERS)
def test_harmonic_oscillator_centre_is_refused(oscillator, solve):
    orb = solve(oscillator, [1.0, 0.0], period=6.0)
    assert not orb.converged and "equilibrium" in orb.message


@pytest.mark.parametrize("solve", SOLVERS)
def test_mathieu_zero_solution_is_kept(mathieu, solve):
    orb = solve(mathieu, [0.0, 0.0])
    assert orb.converged and np.allclose(orb.x0, 0.0)
    assert degeneracy_message(mathieu, orb.nodes, orb.period) is None


@pytest.mark.parametrize("solve", SOLVERS)
def test_van_der_pol_triple_period_gets_a_note(vdp, solve):
    orb = solve(vdp, [2.0, 0.0], period=20.0)
    assert orb.converged
    assert orb.period == pytest.approx(3 * VDP_PERIOD, rel=1e-5)
    assert "note:" in orb.message and "T/3" in orb.message


def test_the_true_cycle_has_no_note(vdp):
    orb = oc.find_periodic_orbit(vdp, [2.0, 0.0], period=6.6)
    assert orb.converged and "note" not in orb.message
    assert minimal_period_note(vdp, orb.nodes, orb.period) is None


def test_bad_arguments_are_input_errors(vdp):
    with pytest.raises(InputError, match="nodes"):
        degeneracy_message(vdp, np.zeros((3, 5)), 1.0)
    with pytest.raises(InputError, match="system"):
        degeneracy_message("vdp", np.zeros((3, 2)), 1.0)
    with pytest.raises(InputError, match="scale"):
        degeneracy_message(vdp, np.zeros((3, 2)), 1.0, scale=-1.0)
