"""Convergence from user guesses (trust region, settling), error control and error estimates.

References: independent scipy ``solve_ivp`` (DOP853, rtol = atol = 1e-11) simulations, the Van
der Pol period of the literature and the exact multipliers of a linear oscillator.
"""

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import orni_casadi as oc
from orni_casadi.errors import InputError
from orni_casadi.orbits import TrustRegionDogleg, newton_solve
from orni_casadi.orbits.newton import ArmijoLineSearch, Linearization, NewtonProblem

VDP_PERIOD = 6.663286859323130  # mu = 1 (literature value, e.g. Strogatz; tests/orbits)
MU, AMP, OMEGA = 4.0, 0.5, 1.8


def _fvdp_rhs(t, y):
    return [y[1], MU * (1 - y[0] ** 2) * y[1] - y[0] + AMP * np.cos(OMEGA * t)]


@pytest.fixture(scope="module")
def fvdp():
    """Stiff forced relaxation oscillator x'' − 4(1−x²)x' + x = 0.5 cos 1.8t, T = 3·2π/1.8."""
    x, t = ca.SX.sym("x", 2), ca.SX.sym("t")
    ode = ca.vertcat(x[1], MU * (1 - x[0] ** 2) * x[1] - x[0] + AMP * ca.cos(OMEGA * t))
    return oc.PeriodicSystem(x=x, t=t, ode=ode, period=3 * 2 * np.pi / OMEGA, name="fvdp")


@pytest.fixture(scope="module")
def vdp1():
    x, mu = ca.SX.sym("x", 2), ca.SX.sym("mu")
    return oc.PeriodicSystem(x=x, ode=ca.vertcat(x[1], mu * (1 - x[0] ** 2) * x[1] - x[0]),
                             p=mu, p_values=[1.0], name="vdp1")


def _one_period_defect(orbit, rhs):
    sol = solve_ivp(rhs, (orbit.t0, orbit.t0 + orbit.period), orbit.x0, method="DOP853",
                    rtol=1e-11, atol=1e-11)
    return float(np.max(np.abs(sol.y[:, -1] - orbit.x0)))


def test_grid_of_guesses_on_the_forced_relaxation_oscillator(fvdp):
    # The 5×5 grid of the done-when criterion: at least 23 converge with default settings,
    # and every converged orbit is periodic for an independent tight-tolerance simulation.
    grid = np.linspace(-2.5, 2.5, 5)
    good = 0
    for a in grid:
        for b in grid:
            orb = oc.find_periodic_orbit(fvdp, [a, b])
            if orb.converged:
                assert _one_period_defect(orb, _fvdp_rhs) < 1e-7
                good += 1
    assert good >= 23


def test_two_segments_give_the_same_orbit_as_twenty(fvdp):
    coarse = oc.find_periodic_orbit(fvdp, [1.0, 1.0], segments=2)
    fine = oc.find_periodic_orbit(fvdp, [1.0, 1.0], segments=20)
    assert coarse.converged and fine.converged
    assert coarse.steps_per_segment > 8  # error control chose the steps (no blow-up)
    assert _one_period_defect(coarse, _fvdp_rhs) < 1e-7
    np.testing.assert_allclose(coarse.x0, fine.x0, atol=1e-7)
    fc, ff = oc.floquet(coarse), oc.floquet(fine)
    tol = fc.multiplier_errors + ff.multiplier_errors
    assert np.all(np.abs(fc.multipliers - ff.multipliers) <= tol + 1e-12)


def test_fixed_steps_stay_fixed_and_the_armijo_search_stays_available(fvdp):
    orb = oc.find_periodic_orbit(fvdp, [1.25, 1.25], steps_per_segment=8, line_search="armijo",
                                 settle=0)
    assert orb.steps_per_segment == 8
    assert orb.discretization == oc.Shooting(steps=8)
    with pytest.raises(InputError, match="settle"):
        oc.find_periodic_orbit(fvdp, [1.0, 1.0], settle=-1)
    with pytest.raises(InputError, match="line_search"):
        oc.find_periodic_orbit(fvdp, [1.0, 1.0], line_search="newton")


def test_explicit_settling_reaches_the_attracting_orbit(fvdp):
    orb = oc.find_periodic_orbit(fvdp, [-2.5, -2.5], settle=10)
    assert orb.converged and "settling 10 periods" in orb.message
    assert _one_period_defect(orb, _fvdp_rhs) < 1e-7


def test_unstable_orbit_of_the_rossler_system_from_a_perturbed_guess():
    # Rössler a = b = 0.2, c = 5.7: the period-1 orbit (T ≈ 5.88) is unstable (chaotic
    # attractor); the guess is off the orbit and the period guess 10 % off.
    x = ca.SX.sym("x", 3)
    ode = ca.vertcat(-x[1] - x[2], x[0] + 0.2 * x[1], 0.2 + x[2] * (x[0] - 5.7))
    ross = oc.PeriodicSystem(x=x, ode=ode, name="rossler")
    orb = oc.find_periodic_orbit(ross, [-5.5, -1.0, 0.05], period=5.3)
    assert orb.converged
    rhs = lambda t, y: [-y[1] - y[2], y[0] + 0.2 * y[1], 0.2 + y[2] * (y[0] - 5.7)]  # noqa: E731
    assert _one_period_defect(orb, rhs) < 1e-7
    assert orb.period == pytest.approx(5.881, abs=5e-3)
    assert oc.floquet(orb).spectral_radius > 1.5  # unstable


def test_error_estimate_brackets_the_true_period_error(vdp1):
    # Fixed coarse rk4 steps, collocation meshes: true error <= estimate <= 100 × true error.
    any_error = {"error_threshold": np.inf}  # the coarse cases exceed the default threshold
    cases = [oc.find_periodic_orbit(vdp1, [2.0, 0.0], period=6.5, integrator="rk4",
                                    steps_per_segment=4, **any_error),
             oc.find_periodic_orbit(vdp1, [2.0, 0.0], period=6.5, segments=5, integrator="rk4",
                                    steps_per_segment=3, **any_error),
             oc.find_periodic_orbit_collocation(vdp1, [2.0, 0.0], period=6.5, elements=10,
                                                degree=2, **any_error),
             oc.find_periodic_orbit_collocation(vdp1, [2.0, 0.0], period=6.5, elements=3,
                                                degree=9, **any_error)]
    for orb in cases:
        assert orb.converged, orb.message
        true = abs(orb.period - VDP_PERIOD)
        est = orb.error_estimate.period
        assert true <= est <= 100 * true, (orb, true, est)


def test_default_error_control_keeps_the_period_to_1e9_on_coarse_grids(vdp1):
    for n_seg in (2, 5, 20):
        orb = oc.find_periodic_orbit(vdp1, [2.0, 0.0], period=6.5, segments=n_seg)
        assert orb.converged
        assert abs(orb.period - VDP_PERIOD) < 1e-9
        assert orb.error_estimate.period < 1e-9


def test_multiplier_error_estimate_on_a_linear_oscillator():
    # x'' + 0.3 x' + x = cos t: multipliers exp(λ 2π), λ = −0.15 ± i √(1 − 0.0225).
    x, t = ca.SX.sym("x", 2), ca.SX.sym("t")
    sys_ = oc.PeriodicSystem(x=x, t=t, ode=ca.vertcat(x[1], -0.3 * x[1] - x[0] + ca.cos(t)),
                             period=2 * np.pi, name="damped")
    lam = -0.15 + 1j * np.sqrt(1 - 0.0225)
    exact = np.exp(np.array([lam, np.conj(lam)]) * 2 * np.pi)
    orb = oc.find_periodic_orbit(sys_, [0.0, 0.0], segments=10, integrator="rk4",
                                 steps_per_segment=3)
    fl = oc.floquet(orb)
    err = np.array([np.min(np.abs(exact - mu)) for mu in fl.multipliers])
    assert np.all(err <= fl.multiplier_errors) and np.all(fl.multiplier_errors <= 100 * err)
    assert "err(mu)" in fl.table(errors=True)


def test_far_too_coarse_grids_are_failures_naming_the_estimate(vdp1):
    fixed = oc.Collocation(elements=3, degree=1, refine=False)
    col = oc.find_periodic_orbit_collocation(vdp1, [2.0, 0.0], period=6.5, discretization=fixed)
    assert not col.converged
    assert "estimated error" in col.message and "elements" in col.message
    assert col.error_estimate.relative > 1e-3
    # The default (refine=None) adapts a mesh that fails the guard instead of refusing it.
    auto = oc.find_periodic_orbit_collocation(vdp1, [2.0, 0.0], period=6.5, elements=3,
                                              degree=3)
    assert auto.converged and "mesh refined" in auto.message
    assert abs(auto.period - VDP_PERIOD) < 1e-8 * VDP_PERIOD
    rk4 = oc.find_periodic_orbit(vdp1, [2.0, 0.0], period=6.5, segments=3, integrator="rk4",
                                 steps_per_segment=3)
    assert not rk4.converged and "estimated error" in rk4.message and "steps" in rk4.message
    accepted = oc.find_periodic_orbit(vdp1, [2.0, 0.0], period=6.5, segments=3,
                                      integrator="rk4", steps_per_segment=3,
                                      error_threshold=np.inf)
    assert accepted.converged
    with pytest.raises(InputError, match="error_threshold"):
        oc.find_periodic_orbit(vdp1, [2.0, 0.0], period=6.5, error_threshold=-1.0)


def test_collocation_refinement_meets_the_threshold(vdp1):
    orb = oc.find_periodic_orbit_collocation(
        vdp1, [2.0, 0.0], period=6.5,
        discretization=oc.Collocation(elements=6, degree=2, refine=True),
        error_threshold=1e-6)
    assert orb.converged and "mesh refined" in orb.message
    assert abs(orb.period - VDP_PERIOD) < 1e-6 * VDP_PERIOD


class _Quadratic(NewtonProblem):
    """F(w) = (w0² + w1² − 4, w0 − w1): roots ±(√2, √2); J singular on w0 = −w1."""

    def residual(self, w):
        return np.array([w[0] ** 2 + w[1] ** 2 - 4.0, w[0] - w[1]])

    def linearize(self, w):
        return Linearization(self.residual(w), np.array([[2 * w[0], 2 * w[1]], [1.0, -1.0]]))

    def solve(self, jac, rhs):
        return np.linalg.solve(jac, rhs)


def test_dogleg_converges_quadratically_and_monotonically():
    rep = newton_solve(_Quadratic(), [30.0, -5.0], tol=1e-13, globalization=TrustRegionDogleg())
    assert rep.converged
    np.testing.assert_allclose(np.abs(rep.x), np.sqrt(2.0), rtol=1e-12)
    r = np.array(rep.residuals)
    assert np.all(np.diff(r) < 0)
    tail = r[-4:-1]
    assert tail[2] <= 10 * tail[1] ** 2 / tail[0] ** 0 or tail[2] < 1e-13  # quadratic tail
    assert rep.step_lengths[-1] == pytest.approx(1.0)
    armijo = newton_solve(_Quadratic(), [30.0, -5.0], tol=1e-13,
                          globalization=ArmijoLineSearch())
    assert armijo.converged
    with pytest.raises(InputError, match="accept"):
        TrustRegionDogleg(accept=0.5)


def test_failure_message_says_what_was_tried():
    x = ca.SX.sym("x", 3)
    ode = ca.vertcat(10 * (x[1] - x[0]), x[0] * (28 - x[2]) - x[1], x[0] * x[1] - 8 / 3 * x[2])
    lorenz = oc.PeriodicSystem(x=x, ode=ode, name="lorenz")
    orb = oc.find_periodic_orbit(lorenz, [1.0, 1.0, 1.0], period=0.5, max_iter=10)
    assert not orb.converged and orb.error_estimate is None
    for part in ("Newton from the guess", "settling 8 periods", "settling 40 periods",
                 "Best |r|", "better guess", "more segments", "continuation"):
        assert part in orb.message
    with pytest.raises(oc.ConvergenceError, match="settling"):
        orb.raise_if_failed()
