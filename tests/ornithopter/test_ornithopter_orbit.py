"""Free flight: a forward-flight limit cycle with the paper's multiplier pattern, found from the
tool's own initial guess (averaged equilibrium)."""

from __future__ import annotations

import numpy as np
import pytest

import orni_casadi as oc
from orni_casadi.ornithopter.analysis import free_flight, trim


def test_forward_flight_limit_cycle(model, trimmed):
    orbit = trimmed.orbit
    assert orbit.converged, orbit.message
    assert orbit.iterations <= 8 and orbit.residuals[-1] < 1e-10
    # The tool's own guess: the averaged equilibrium, or level flight at V0 when the averaged
    # equations have no forward-flight equilibrium (the calibrated default: their only one is
    # a near-vertical descent); either way a few Newton iterations (Fig. 5: about 4).
    assert trimmed.guess_method.startswith(("averaged equilibrium", "level flight at V0"))
    assert orbit.iterations <= 5
    # Cycle means by an independent route: a plain simulation of the 4-state system.
    t = np.linspace(0.0, model.period, 201)
    xs = oc.simulate(model.system, orbit.x0, t)
    np.testing.assert_allclose(xs[-1], orbit.x0, atol=1e-8)  # closes after one period
    assert xs[:-1, 0].mean() > 3.0  # forward flight
    out = model.flight_path.map(200)(t[None, :-1], xs[:-1].T, model.p_values)
    xd, zd = np.asarray(out[0]).ravel(), np.asarray(out[1]).ravel()
    gamma = np.degrees(np.arctan2(zd.mean(), xd.mean()))
    assert gamma == pytest.approx(trimmed.mean_flight_path_angle_deg, abs=0.05)
    assert trimmed.mean_U == pytest.approx(xs[:-1, 0].mean(), rel=1e-3)


def test_multiplier_pattern_and_checks(trimmed):
    fl = trimmed.floquet
    mu = fl.multipliers
    real = np.sort([m.real for m in mu if abs(m.imag) < 1e-9])
    cplx = [m for m in mu if abs(m.imag) >= 1e-9]
    assert len(real) == 2 and len(cplx) == 2
    assert real[1] > 1.0  # one unstable real multiplier
    assert 0.0 < real[0] < 0.1  # one fast, strongly damped real mode
    assert all(abs(m) < 1.0 for m in cplx)  # a stable (phugoid-like) pair
    lv = oc.liouville_check(trimmed.orbit)
    assert lv.error < 1e-8
    assert oc.check_segment_sensitivity(trimmed.orbit, 7).max_rel_error < 1e-6


def test_free_flight_diverges_from_perturbed_trim(trimmed):
    ff = free_flight(trimmed, perturbation=(0.05, 0.05, 0.0, 0.0), duration=3.0)
    err = np.linalg.norm(ff.normalized_errors, axis=1)
    # The unstable mode grows (by e^{λt}, λ = 3.2 /s) until the vehicle leaves the orbit's
    # neighbourhood, where the normalised error saturates (about 0.7 at 4.5 m/s).
    one = np.searchsorted(ff.t - ff.t[0], 1.0)
    assert err[0] > 0 and err[one] > 5 * err[0] and np.nanmax(err) > 30 * err[0]
    # Starting exactly on the orbit, the 6-state simulation follows it.
    still = free_flight(trimmed, perturbation=(0.0, 0.0, 0.0, 0.0), duration=0.5)
    assert np.nanmax(np.abs(still.errors)) < 1e-8


def test_trim_settings_and_a_guess_that_blows_up(model, monkeypatch):
    from orni_casadi.ornithopter import analysis

    grid = analysis.shooting_from_numerics(model)
    assert grid == oc.Shooting(segments=model.problem.numerics.shooting_segments,
                               integrator=model.problem.numerics.integrator,
                               steps=model.problem.numerics.steps_per_segment)
    with pytest.raises(oc.ConvergenceError, match="periodic orbit not found"):
        trim(model, discretization=grid, max_iter=0, raise_on_failure=True)
    # No guess given: the message names the automatic guess and what to change, and does not
    # ask the user for a "better" guess they never gave.
    assert model.problem.initial_state is None  # the default problem trims from averaging
    monkeypatch.setattr(analysis, "trim_guess",
                        lambda m, system=None: (np.array([1e200, 1e200, 0.0, 0.0]), "a test"))
    with pytest.raises(oc.ConvergenceError, match="automatic guess \\(a test") as info:
        trim(model)
    assert "as guess= or as the problem file's [initial_state]" in str(info.value)
    assert "better guess" not in str(info.value)
    with pytest.raises(oc.InputError, match="^guess: x0: the one-period simulation"):
        trim(model, guess=[1e200, 1e200, 0.0, 0.0])


def test_collocation_and_shooting_agree_on_the_ornithopter(model, trimmed):
    col = trim(model, discretization="collocation")
    assert col.converged and col.orbit.iterations <= 8
    np.testing.assert_allclose(col.orbit.x0, trimmed.orbit.x0, atol=1e-6)
    np.testing.assert_allclose(col.floquet.multipliers, trimmed.floquet.multipliers,
                               rtol=1e-6)
    assert col.mean_flight_path_angle_deg == pytest.approx(
        trimmed.mean_flight_path_angle_deg, abs=1e-3)
    # The collocation trim is simulated through its shooting view (same orbit, to 1e-6).
    still = free_flight(col, perturbation=(0.0, 0.0, 0.0, 0.0), duration=0.5)
    assert np.nanmax(np.abs(still.errors)) < 1e-8
    np.testing.assert_allclose(col.orbit.shooting_view().nodes, trimmed.orbit.nodes, atol=1e-6)
