"""The orbit protocol: both orbit kinds implement it, consumers take either, non-orbits fail."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

import orni_casadi as oc
from orni_casadi.errors import InputError


@pytest.fixture(scope="module")
def duffing() -> oc.PeriodicSystem:
    """A forced, damped Duffing oscillator with the damping and forcing amplitude as inputs."""
    x = ca.SX.sym("x", 2)
    t = ca.SX.sym("t")
    c, a = ca.SX.sym("c"), ca.SX.sym("a")
    ode = ca.vertcat(x[1], -c * x[1] - x[0] - 0.3 * x[0] ** 3 + a * ca.cos(1.4 * t))
    return oc.PeriodicSystem(x=x, ode=ode, t=t, p=ca.vertcat(c, a), p_values=[0.4, 0.8],
                             period=2 * np.pi / 1.4, param_names=["c", "a"], name="duffing")


@pytest.fixture(scope="module")
def orbits(duffing):
    shoot = oc.find_periodic_orbit(duffing, [0.5, 0.0])
    col = oc.find_periodic_orbit_collocation(duffing, [0.5, 0.0])
    assert shoot.converged and col.converged
    return shoot, col


def test_both_orbit_kinds_implement_the_protocol(orbits):
    n = 2
    for orb in orbits:
        assert isinstance(orb, oc.Orbit)
        assert orb.x0.shape == (n,) and orb.nodes.shape[1] == n
        assert orb.times.shape == (orb.segments + 1,) and orb.t0 == 0.0
        assert orb.segment_matrices.shape == (orb.segments, n, n)
        assert orb.converged and orb.iterations >= 1 and orb.residuals[-1] <= orb.tol
        assert "converged" in orb.message
        # One set of keywords for both kinds.
        t, x = orb.trajectory(samples=4)
        assert t.shape == (4 * orb.segments + 1,) and x.shape == (t.size, n)
        np.testing.assert_allclose(x[-1], x[0], atol=1e-7)
        ts, y = orb.sample(orb.system.f, samples=4)
        np.testing.assert_allclose(y, np.array([orb.system.rhs(ti, xi) for ti, xi in
                                                zip(t, x, strict=True)]), atol=1e-12)
        np.testing.assert_allclose(orb.state_at(orb.t0 + orb.period), orb.x0, atol=1e-7)
        np.testing.assert_allclose(np.linalg.eigvals(orb.monodromy_at(3)),
                                   np.linalg.eigvals(orb.monodromy), atol=1e-10)
        assert orb.raise_if_failed() is orb
    shoot, col = orbits
    # The same orbit from either method, to the accuracy of both discretisations.
    np.testing.assert_allclose(col.state_at(shoot.times[:-1]), shoot.nodes, atol=1e-7)
    with pytest.raises(InputError, match="samples"):
        shoot.trajectory(samples=True)
    with pytest.raises(InputError, match="samples"):
        col.trajectory(samples=0)


def test_collocation_orbit_linearised_on_the_default_shooting_grid(duffing, orbits):
    shoot, col = orbits
    assert shoot.segments == oc.Shooting().segments == 20
    ref = oc.linearize_periodic(shoot, ["c", "a"])
    lin = oc.linearize_periodic(col, ["c", "a"])
    assert lin.A.shape == ref.A.shape == (20, 2, 2) and lin.B.shape == (20, 2, 2)
    np.testing.assert_allclose(lin.A, ref.A, atol=1e-6)
    np.testing.assert_allclose(lin.B, ref.B, atol=1e-6)
    np.testing.assert_allclose(lin.x_trim, ref.x_trim, atol=1e-6)
    # The shooting view is solved once per grid and reused.
    assert col.shooting_view() is col.shooting_view(oc.Shooting())
    assert shoot.shooting_view() is shoot
    other = oc.linearize_periodic(col, ["a"], discretization=oc.Shooting(segments=10))
    assert other.A.shape == (10, 2, 2)
    # Floquet on the shooting view equals Floquet of the shooting orbit.
    np.testing.assert_allclose(oc.floquet(col, discretization=oc.Shooting()).multipliers,
                               oc.floquet(shoot).multipliers, atol=1e-9)
    # The closed-loop simulation and the self-checks take either kind.
    sim = oc.simulate_periodic_feedback(col, lin, None, col.x0, periods=2)
    ref_sim = oc.simulate_periodic_feedback(shoot, ref, None, shoot.x0, periods=2)
    np.testing.assert_allclose(sim.states, ref_sim.states, atol=1e-6)
    assert oc.liouville_check(col).passed
    assert oc.check_segment_sensitivity(col, 2).max_rel_error < 1e-6


@pytest.mark.parametrize("not_an_orbit", ["orbit", object(), None, np.zeros((3, 2))])
def test_non_orbits_are_refused_with_the_argument_named(orbits, not_an_orbit, tmp_path):
    shoot, _ = orbits
    lin = oc.linearize_periodic(shoot, ["a"])
    with pytest.raises(InputError, match="orbit: expected a periodic orbit"):
        oc.floquet(not_an_orbit)
    with pytest.raises(InputError, match="orbit: expected a periodic orbit"):
        oc.linearize_periodic(not_an_orbit, ["a"])
    with pytest.raises(InputError, match="orbit: expected a periodic orbit"):
        oc.simulate_periodic_feedback(not_an_orbit, lin, None, shoot.x0)
    with pytest.raises(InputError, match="orbit: expected a periodic orbit"):
        oc.export_c(not_an_orbit, tmp_path / "pkg")
    with pytest.raises(InputError, match="orbit: expected a periodic orbit"):
        oc.liouville_check(not_an_orbit)


def test_discretization_objects_and_shorthands(duffing, orbits):
    shoot, col = orbits
    assert shoot.discretization == oc.Shooting()
    assert col.discretization == oc.Collocation()
    same = oc.find_periodic_orbit(duffing, [0.5, 0.0], discretization=oc.Shooting(segments=20))
    np.testing.assert_array_equal(same.nodes, shoot.nodes)
    loose = oc.find_periodic_orbit(duffing, [0.5, 0.0], segments=10, steps_per_segment=4)
    assert loose.discretization == oc.Shooting(segments=10, steps=4)
    # A collocation discretisation given to find_periodic_orbit is solved by collocation.
    by_col = oc.find_periodic_orbit(duffing, [0.5, 0.0], discretization="collocation")
    assert isinstance(by_col, oc.CollocationOrbit)
    np.testing.assert_array_equal(by_col.nodes, col.nodes)
    with pytest.raises(InputError, match="segments: given both"):
        oc.find_periodic_orbit(duffing, [0.5, 0.0], discretization=oc.Shooting(segments=20),
                               segments=10)
    with pytest.raises(InputError, match="segments: shooting settings"):
        oc.find_periodic_orbit(duffing, [0.5, 0.0], discretization=oc.Collocation(),
                               segments=10)
    with pytest.raises(InputError, match="elements: given both"):
        oc.find_periodic_orbit_collocation(duffing, [0.5, 0.0],
                                           discretization=oc.Collocation(elements=20),
                                           elements=10)
    with pytest.raises(InputError, match="discretization"):
        oc.find_periodic_orbit(duffing, [0.5, 0.0], discretization="multiple-shooting")


def test_engine_input_checks(duffing, vdp):
    with pytest.raises(InputError, match="segments: expected a positive integer"):
        oc.find_periodic_orbit(duffing, [0.5, 0.0], segments=True)
    with pytest.raises(InputError, match="elements: expected a positive integer"):
        oc.find_periodic_orbit_collocation(duffing, [0.5, 0.0], elements=True)
    for bad in ("abc", None, [["a", "b"]]):
        with pytest.raises(InputError, match="^x0: "):
            oc.find_periodic_orbit(duffing, bad)
        with pytest.raises(InputError, match="^x0: "):
            oc.find_periodic_orbit_collocation(duffing, bad)
    with pytest.raises(InputError, match="tol"):
        oc.find_periodic_orbit(duffing, [0.5, 0.0], tol=True)
    with pytest.raises(InputError, match="max_iter"):
        oc.find_periodic_orbit(duffing, [0.5, 0.0], max_iter=2.5)
    with pytest.raises(InputError, match="line_search"):
        oc.find_periodic_orbit(duffing, [0.5, 0.0], line_search="yes")
    # A blown-up simulation says what blew up (from which x0, where) and what to change.
    with pytest.raises(oc.errors.GuessDivergedError) as info:
        oc.find_periodic_orbit(vdp.with_params(mu=-3.0), [50.0, 50.0], period=50.0, segments=5)
    text = str(info.value)
    assert "x0 = [50. 50.]" in text and "node states" in text and info.value.segment == 0
    with pytest.raises(oc.errors.GuessDivergedError, match="initial"):
        oc.find_periodic_orbit_collocation(vdp.with_params(mu=-3.0), [50.0, 50.0],
                                           period=50.0, elements=5)
