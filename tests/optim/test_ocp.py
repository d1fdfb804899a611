"""Periodic NLPs through IPOPT: trim with a free parameter, infeasibility, design, stability."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import trapezoid

import orni_casadi as oc
from orni_casadi.errors import InputError, SolverError
from orni_casadi.optim import PeriodicOCP, spectral_radius_conditions

DAMPING, OMEGA = 1.0, 1.3  # forced oscillator: x'' + (c0 − k) x' + x = cos(ω t)


@pytest.fixture(scope="module")
def oscillator() -> oc.PeriodicSystem:
    x = ca.SX.sym("x", 2)
    t = ca.SX.sym("t")
    k = ca.SX.sym("k")
    ode = ca.vertcat(x[1], -x[0] - (DAMPING - k) * x[1] + ca.cos(OMEGA * t))
    return oc.PeriodicSystem(x=x, ode=ode, t=t, p=k, p_values=[0.0], period=2 * np.pi / OMEGA,
                             name="osc")


@pytest.mark.parametrize("disc", ["shooting", "collocation"])
def test_free_parameter_trim_van_der_pol(vdp, disc):
    prob = PeriodicOCP(vdp, discretization=disc, x0=[2.0, 0.0], period=6.6)
    mu = prob.parameter("mu", lower=0.1, upper=5.0)
    prob.subject_to(prob.period == 7.0)
    prob.minimize((mu - 1.0) ** 2)  # the only μ with T = 7 anyway
    sol = prob.solve(ipopt_options={"tol": 1e-12}, raise_on_failure=True)
    assert sol.success and sol.status == "Solve_Succeeded"
    assert sol.period == pytest.approx(7.0, abs=1e-10)
    text = repr(sol)
    assert text.startswith("OCPResult(success, objective=") and len(text) <= 150, text
    assert 1.3 < sol.params["mu"] < 1.5 and sol.value(mu) == pytest.approx(sol.params["mu"])
    # Independent check: a Newton shooting solve at the returned μ has period 7.
    orb = oc.find_periodic_orbit(sol.system, sol.x0, period=7.0, segments=20)
    assert orb.converged
    assert abs(orb.period - 7.0) < (1e-8 if disc == "shooting" else 1e-7)


@pytest.mark.parametrize("disc", ["shooting", "collocation"])
def test_infeasible_problem_raises_with_ipopt_status(vdp, disc):
    prob = PeriodicOCP(vdp, discretization=disc, x0=[2.0, 0.0], period=6.6)
    prob.parameter("mu", lower=0.1, upper=0.5, init=0.5)  # T(μ ≤ 0.5) < 6.4
    prob.subject_to(prob.period == 7.0)
    with pytest.raises(SolverError, match="Infeasible_Problem_Detected") as err:
        prob.solve(raise_on_failure=True)
    assert err.value.status == "Infeasible_Problem_Detected"
    sol = prob.solve()
    assert not sol.success and sol.status == "Infeasible_Problem_Detected"
    assert sol.constraint_violation > 1e-3


def test_contradictory_constraints(vdp):
    prob = PeriodicOCP(vdp, x0=[2.0, 0.0], period=6.6, segments=10)
    mu = prob.parameter("mu", lower=0.1, upper=5.0)
    prob.subject_to(mu >= 2.0, mu <= 1.5)
    with pytest.raises(SolverError, match="Infeasible"):
        prob.solve(raise_on_failure=True)


def _design(system, disc, bound=None):
    prob = PeriodicOCP(system, discretization=disc, x0=[0.0, 0.0])
    k = prob.parameter("k", lower=-2.0, upper=3.0)
    power = prob.mean(lambda t, x, p: x[0] ** 2)
    prob.minimize(-power + 0.2 * (k - 1.5) ** 2)
    if bound is not None:
        prob.stability_constraint(bound)
    return prob, prob.solve(raise_on_failure=True), power


@pytest.mark.parametrize("disc", ["shooting", "collocation"])
def test_objective_decreases_and_constraints_hold(oscillator, disc):
    prob, sol, power = _design(oscillator, disc)
    assert sol.objective < sol.initial_objective - 1.0
    orb = oc.find_periodic_orbit(sol.system, sol.x0, segments=20)  # independent trim
    assert orb.converged and orb.iterations <= 1
    np.testing.assert_allclose(orb.x0, sol.x0, atol=1e-7)
    # The cycle average by quadrature against a dense trapezoidal sample of the orbit.
    t, x = orb.trajectory(50)
    mean = trapezoid(x[:, 0] ** 2, t) / orb.period  # spectrally accurate: periodic
    assert sol.value(power) == pytest.approx(mean, rel=1e-6)
    # The unconstrained optimum is an unstable orbit (negative effective damping).
    assert sol.params["k"] > DAMPING and oc.floquet(orb).spectral_radius > 1.0


@pytest.mark.parametrize("disc", ["shooting", "collocation"])
def test_stability_constraint(oscillator, disc):
    bound = 0.9
    _, sol, _ = _design(oscillator, disc, bound)
    period = 2 * np.pi / OMEGA
    # |μ| = exp(−(c0 − k) T/2) ⇒ the constraint is active at k = c0 − 2 ln(1/ρ)/T.
    assert sol.params["k"] == pytest.approx(DAMPING - 2 * np.log(1 / bound) / period, abs=1e-6)
    orb = oc.find_periodic_orbit(sol.system, sol.x0, segments=20)
    rho = oc.floquet(orb).spectral_radius
    assert rho <= bound + 1e-7 and rho > bound - 1e-5


def test_stability_constraint_autonomous_deflates_trivial_multiplier(vdp):
    prob = PeriodicOCP(vdp, discretization="collocation", elements=30, x0=[2.0, 0.0],
                       period=6.6)
    mu = prob.parameter("mu", lower=0.05, upper=5.0)
    prob.stability_constraint(0.05)
    prob.minimize((mu - 0.3) ** 2)
    sol = prob.solve(raise_on_failure=True)
    orb = oc.find_periodic_orbit(sol.system, sol.x0, period=sol.period, segments=20)
    fl = oc.floquet(orb)
    assert fl.trivial_error < 1e-8
    assert fl.spectral_radius == pytest.approx(0.05, abs=1e-6)


def test_spectral_radius_conditions_match_eigenvalues():
    rng = np.random.default_rng(3)
    for n in range(1, 7):
        for _ in range(60):
            m = rng.standard_normal((n, n)) * rng.uniform(0.2, 1.2)
            r = rng.uniform(0.3, 2.0)
            rho = np.max(np.abs(np.linalg.eigvals(m)))
            if abs(rho - r) > 1e-6:
                assert np.all(spectral_radius_conditions(m, r) > 0) == (rho < r)
    # Deflation of the trivial multiplier 1.
    v = rng.standard_normal((3, 3))
    m = v @ np.diag([1.0, 0.5, -0.2]) @ np.linalg.inv(v)
    assert np.all(spectral_radius_conditions(m, 0.6, deflate_trivial=True) > 0)
    assert not np.all(spectral_radius_conditions(m, 0.4, deflate_trivial=True) > 0)


def test_api_errors(vdp, oscillator):
    prob = PeriodicOCP(vdp, x0=[2.0, 0.0], period=6.6, segments=8)
    with pytest.raises(InputError, match="unknown parameter"):
        prob.parameter("nu")
    mu = prob.parameter("mu", lower=0.1, upper=3.0)
    with pytest.raises(InputError, match="already"):
        prob.parameter("mu")
    with pytest.raises(InputError, match="not decision variables"):
        prob.subject_to(ca.MX.sym("z") <= 1.0)
    with pytest.raises(InputError, match="comparison"):
        prob.subject_to(mu + 1.0)
    with pytest.raises(InputError, match="comparison"):
        prob.subject_to(True)
    with pytest.raises(InputError, match="scalar"):
        prob.minimize(prob.state(0))
    with pytest.raises(InputError, match="discretization"):
        PeriodicOCP(vdp, discretization="pseudospectral")
    with pytest.raises(InputError, match="init"):
        PeriodicOCP(vdp).parameter("mu", lower=2.0, upper=3.0)
    with pytest.raises(InputError, match="set_initial"):
        PeriodicOCP(vdp, segments=4).solve()
    prob.subject_to(prob.bounded(0.5, mu, 2.0), prob.state(0)[1] == 0.0)
    with pytest.raises(InputError, match="no_such_option"):
        prob.solve(ipopt_options={"no_such_option": 1})
    with pytest.raises(TypeError):
        PeriodicOCP(vdp, segment=4)
    with pytest.raises(InputError, match="forced"):
        PeriodicOCP(oscillator).period_bounds(1.0, 2.0)
    # Discretisation objects, their shorthands, and no mixing of the two methods' settings.
    assert PeriodicOCP(vdp, discretization=oc.Shooting(segments=8)).N == 8
    assert PeriodicOCP(vdp, discretization="collocation", elements=12).N == 12
    with pytest.raises(InputError, match="elements: not a setting"):
        PeriodicOCP(vdp, discretization="shooting", elements=12)
    with pytest.raises(InputError, match="segments: given both"):
        PeriodicOCP(vdp, discretization=oc.Shooting(segments=8), segments=10)
