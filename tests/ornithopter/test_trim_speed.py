"""The trim's post-processing and warm starts, checked against independent references.

Cycle means come from the states the segment flow visits (one mapped call); here they are
compared with a scipy ``solve_ivp`` quadrature of the same outputs over the trim orbit at tight
tolerance. Warm starts (a neighbour's orbit, its nodes) must land on the orbit a start from a
single state finds. Speed itself is measured in ``scripts/bench_ornithopter.py``, not here.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import orni_casadi as oc
from orni_casadi.integrators import compiler_available, segment_map
from orni_casadi.orbits.averaging import _averaged_field
from orni_casadi.ornithopter.analysis import cycle_means, trim


@pytest.fixture(scope="module")
def trimmed(model):
    return trim(model)


@pytest.fixture(scope="module")
def quadrature(model, trimmed):
    """Cycle means by DOP853 at rtol = atol = 1e-12: the states and the running integrals of
    U, Ẋ, Ż, |V|, power and its positive part, over one period from the trim's x0."""
    orb = trimmed.orbit
    p, f, fp, pw = orb.p_values, model.system.f, model.flight_path, model.power

    def rhs(t, y):
        x = y[:4]
        out = fp(t, x, p)
        power = float(pw(t, x, p)[0])
        return np.concatenate([np.asarray(f(t, x, p)).ravel(),
                               [x[0], float(out[0]), float(out[1]), float(out[4]), power,
                                max(power, 0.0)]])

    sol = solve_ivp(rhs, (0.0, orb.period), np.concatenate([orb.x0, np.zeros(6)]),
                    method="DOP853", rtol=1e-12, atol=1e-12)
    assert sol.success
    np.testing.assert_allclose(sol.y[:4, -1], orb.x0, atol=1e-10)  # the orbit closes
    m = sol.y[4:, -1] / orb.period
    return {"mean_U": m[0], "mean_airspeed": m[3], "climb_rate": m[2], "mean_power": m[4],
            "mean_positive_power": m[5],
            "mean_flight_path_angle_deg": float(np.degrees(np.arctan2(m[2], m[1])))}


SMOOTH = ("mean_U", "mean_airspeed", "climb_rate", "mean_power", "mean_flight_path_angle_deg")


def test_cycle_means_match_an_independent_quadrature(trimmed, quadrature):
    # Smooth periodic integrands: the trapezoidal rule on 160 samples is exact to rounding.
    for key in SMOOTH:
        assert getattr(trimmed, key) == pytest.approx(quadrature[key], rel=1e-10, abs=1e-12), key
    # The positive part has kinks: second order in the sample spacing.
    assert trimmed.mean_positive_power == pytest.approx(quadrature["mean_positive_power"],
                                                        rel=1e-4)


def test_more_samples_converge_on_the_kinked_mean(model, trimmed, quadrature):
    ref = quadrature["mean_positive_power"]
    coarse = abs(trimmed.mean_positive_power - ref)
    fine = cycle_means(model, trimmed.orbit, samples=32)  # not a divisor of the 8 RK steps
    assert abs(fine["mean_positive_power"] - ref) < coarse / 4
    for key in SMOOTH:
        assert fine[key] == pytest.approx(quadrature[key], rel=1e-10, abs=1e-12), key
    with pytest.raises(oc.InputError, match="samples"):
        cycle_means(model, trimmed.orbit, samples=0)


def test_collocation_cycle_means_match_the_quadrature(model, trimmed, quadrature):
    # The collocation orbit differs from the shooting one by both discretisation errors.
    tc = trim(model, discretization="collocation", guess=trimmed.orbit)
    assert tc.converged and tc.guess_method.startswith("a neighbouring orbit")
    for key in SMOOTH:
        assert getattr(tc, key) == pytest.approx(quadrature[key], rel=1e-6, abs=1e-8), key


def test_flow_samples_visit_the_states_of_the_flow(model, trimmed):
    orb = trimmed.orbit
    smap = orb.segment_map
    h = orb.period / orb.segments
    args = (orb.nodes.T, orb.times[:-1][None, :], h, orb.p_values)
    ends = np.asarray(smap.mapped("flow", orb.segments)(*args))
    for samples in (8, 4, 3):
        xs = np.asarray(smap.mapped_samples(samples, orb.segments)(*args))
        assert xs.shape == (4, orb.segments * samples)
        last = xs[:, samples - 1::samples]
        tol = 0.0 if smap.steps % samples == 0 else 1e-9  # the flow's own steps, or others
        np.testing.assert_allclose(last, ends, rtol=0, atol=tol)
        # Interior samples against a simulation with twice the steps per sample interval.
        t_in = orb.t0 + h * np.arange(1, samples + 1) / samples
        ref = oc.simulate(model.system, orb.x0, np.concatenate([[orb.t0], t_in]),
                          steps_per_interval=16)
        np.testing.assert_allclose(xs[:, :samples].T, ref[1:], rtol=0, atol=1e-9)


def test_flow_samples_of_a_plugin_integrator_and_compiled(vdp):
    x0, h = np.array([2.0, 0.0]), 0.7
    ref = oc.simulate(vdp, x0, h * np.arange(5) / 4, steps_per_interval=20)
    rk = segment_map(vdp, "rk", 40).flow_samples(4)
    np.testing.assert_allclose(np.asarray(rk(x0, 0.0, h, vdp.p_values)).T, ref[1:], atol=1e-6)
    with pytest.raises(oc.InputError, match="samples"):
        segment_map(vdp, "rk8", 8).flow_samples(0)
    if compiler_available():
        fun = segment_map(vdp, "rk8", 8, compiled=True).flow_samples(4)
        np.testing.assert_allclose(np.asarray(fun(x0, 0.0, h, vdp.p_values)).T, ref[1:],
                                   atol=1e-10)


def test_warm_trim_from_a_neighbour_at_new_parameters(model, trimmed):
    freq = float(model.params()[model.param_names.index("frequency")])
    system = model.system_with(frequency=1.02 * freq)
    cold = trim(model, system=system, guess=trimmed.orbit.x0)  # one state: simulate, Newton
    warm = trim(model, system=system, guess=trimmed.orbit)
    assert cold.converged and warm.converged
    assert "chord steps" in warm.guess_method
    assert warm.orbit.iterations < cold.orbit.iterations
    np.testing.assert_allclose(warm.orbit.nodes, cold.orbit.nodes, rtol=0, atol=1e-10)
    np.testing.assert_allclose(warm.floquet.multipliers, cold.floquet.multipliers, rtol=0,
                               atol=1e-9)
    for key in (*SMOOTH, "mean_positive_power"):
        assert getattr(warm, key) == pytest.approx(getattr(cold, key), rel=1e-9), key
    # Node states work too (no Jacobian to reuse: plain Newton), also on another grid.
    nodes = trim(model, system=system, guess=trimmed.orbit.nodes)
    np.testing.assert_allclose(nodes.orbit.nodes, cold.orbit.nodes, rtol=0, atol=1e-10)
    coarse = trimmed.orbit.nodes[::2]  # 10 phases, resampled to the 20 nodes
    resampled = trim(model, system=system, guess=coarse)
    assert resampled.guess_method.startswith("given node states (10")
    np.testing.assert_allclose(resampled.orbit.nodes, cold.orbit.nodes, rtol=0, atol=1e-10)
    np.testing.assert_array_equal(resampled.guess, coarse[0])  # phase 0 is a knot


def test_warm_trim_at_the_same_parameters_only_verifies(model, trimmed):
    again = trim(model, guess=trimmed)
    assert again.orbit.iterations == 0 and "chord" not in again.guess_method
    np.testing.assert_array_equal(again.orbit.nodes, trimmed.orbit.nodes)
    np.testing.assert_array_equal(again.floquet.multipliers, trimmed.floquet.multipliers)
    assert again.mean_positive_power == trimmed.mean_positive_power


@pytest.mark.parametrize("bad", [np.zeros((20, 3)), np.zeros((2, 4)), "nodes",
                                 np.full((20, 4), np.nan)])
def test_bad_node_guesses_are_input_errors(model, bad):
    with pytest.raises(oc.InputError, match="^guess"):
        trim(model, guess=bad)


def test_averaged_field_and_its_jacobian(model, fd_jac):
    system = model.system
    fun = _averaged_field(system, 16)
    x = np.array([5.7, 1.8, 0.0, 0.4])
    fbar, jac = (np.asarray(v) for v in fun(x, system.p_values))
    # Independent reference: the average of f at the 16 times, and finite differences of it.
    times = np.arange(16) * system.period / 16

    def mean_f(z):
        return np.mean([system.rhs(t, z) for t in times], axis=0)

    np.testing.assert_allclose(fbar.ravel(), mean_f(x), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(jac, fd_jac(mean_f, x, 1e-6), rtol=1e-6, atol=1e-6)


def test_trajectory_is_computed_once_and_returned_as_copies(trimmed):
    orb = trimmed.orbit
    t1, x1 = orb.trajectory(5)
    x1[:] = 0.0
    t2, x2 = orb.trajectory(5)
    assert np.all(x2[:, 0] > 0) and t2.shape == t1.shape
    assert 5 in orb._trajectories
