"""Collocation from poor guesses (settling, a shooting start) and adaptive meshes.

References: tight scipy ``solve_ivp`` (DOP853) computations independent of the toolbox: the
Van der Pol μ = 5 period from successive crossings of x' = 0 (rtol = atol = 1e-13), its
non-trivial multiplier exp ∫ μ (1 − x²) dt along the cycle, and one-period return maps
(rtol = atol = 1e-11) of every converged orbit.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import orni_casadi as oc
from orni_casadi.errors import InputError
from orni_casadi.orbits.collocation import adapted_mesh, find_periodic_orbit_collocation

MU5 = 5.0


def _vdp5_rhs(t, y):
    return [y[1], MU5 * (1 - y[0] ** 2) * y[1] - y[0]]


def _fvdp_rhs(t, y):
    return [y[1], 4.0 * (1 - y[0] ** 2) * y[1] - y[0] + 0.5 * np.cos(1.8 * t)]


def _rossler_rhs(t, y):
    return [-y[1] - y[2], y[0] + 0.2 * y[1], 0.2 + y[2] * (y[0] - 5.7)]


def _return_defect(orbit, rhs) -> float:
    sol = solve_ivp(rhs, (orbit.t0, orbit.t0 + orbit.period), orbit.x0, method="DOP853",
                    rtol=1e-11, atol=1e-11)
    return float(np.max(np.abs(sol.y[:, -1] - orbit.x0)))


@pytest.fixture(scope="module")
def vdp5_reference():
    """Period and non-trivial multiplier of the μ = 5 cycle (independent solve_ivp)."""
    y0 = solve_ivp(_vdp5_rhs, (0, 60), [2.0, 0.0], method="DOP853", rtol=1e-12,
                   atol=1e-12).y[:, -1]
    ev = lambda t, y: y[1]  # noqa: E731
    ev.direction = -1
    sol = solve_ivp(_vdp5_rhs, (0, 25), y0, method="DOP853", rtol=1e-13, atol=1e-13,
                    events=ev)
    t_ev, y_ev = sol.t_events[0], sol.y_events[0]
    period = float(t_ev[-1] - t_ev[-2])
    aug = lambda t, y: [*_vdp5_rhs(t, y[:2]), MU5 * (1 - y[0] ** 2)]  # noqa: E731
    div = solve_ivp(aug, (0, period), [*y_ev[-1], 0.0], method="DOP853", rtol=1e-13,
                    atol=1e-13).y[2, -1]
    return period, float(np.exp(div))


@pytest.fixture(scope="module")
def vdp5():
    x, mu = ca.SX.sym("x", 2), ca.SX.sym("mu")
    return oc.PeriodicSystem(x=x, ode=ca.vertcat(x[1], mu * (1 - x[0] ** 2) * x[1] - x[0]),
                             p=mu, p_values=[MU5], name="vdp5")


@pytest.fixture(scope="module")
def fvdp():
    x, t = ca.SX.sym("x", 2), ca.SX.sym("t")
    ode = ca.vertcat(x[1], 4.0 * (1 - x[0] ** 2) * x[1] - x[0] + 0.5 * ca.cos(1.8 * t))
    return oc.PeriodicSystem(x=x, t=t, ode=ode, period=3 * 2 * np.pi / 1.8, name="fvdp")


@pytest.fixture(scope="module")
def rossler():
    x = ca.SX.sym("x", 3)
    ode = ca.vertcat(-x[1] - x[2], x[0] + 0.2 * x[1], 0.2 + x[2] * (x[0] - 5.7))
    return oc.PeriodicSystem(x=x, ode=ode, name="rossler")


@pytest.fixture(scope="module")
def vdp5_orbit(vdp5):
    return find_periodic_orbit_collocation(vdp5, [2.0, 0.0], period=11.0)


def test_van_der_pol_mu5_from_a_poor_guess_meets_the_default_target(vdp5_orbit,
                                                                   vdp5_reference):
    t_ref, mu_ref = vdp5_reference
    orb = vdp5_orbit
    assert orb.converged, orb.message
    assert abs(t_ref - 11.6123) < 1e-4  # the literature value, to its digits
    assert abs(orb.period - t_ref) < 1e-8
    est = orb.error_estimate
    assert est.meets_target and est.target_ratio <= 1.0
    assert abs(orb.period - t_ref) <= est.period  # the estimate bounds the true error
    assert "mesh refined" in orb.message and orb.mesh is not None
    h = np.diff(orb.times)
    assert h.max() / h.min() > 5  # non-uniform: short elements in the fast phases
    # The non-trivial multiplier against exp ∫ div f dt; within its own estimate.
    fl = oc.floquet(orb)
    mu = np.real(fl.multipliers[1 - fl.trivial_index])
    assert abs(mu - mu_ref) <= est.multipliers + 1e-12
    assert abs(mu - mu_ref) < 1e-8 * max(1.0, abs(mu_ref))
    assert fl.trivial_error < 1e-8
    assert _return_defect(orb, _vdp5_rhs) < 1e-7


def test_adaptive_mesh_is_smaller_than_the_uniform_one_of_the_same_error(vdp5, vdp5_orbit,
                                                                        vdp5_reference):
    t_ref, _ = vdp5_reference
    orb = vdp5_orbit
    err = abs(orb.period - t_ref)
    fixed = oc.Collocation(elements=orb.elements, refine=False)
    uni = find_periodic_orbit_collocation(vdp5, initial=orb, discretization=fixed,
                                          error_threshold=np.inf)
    assert uni.converged and uni.mesh is None
    # The uniform mesh of the same size is far less accurate: reaching the adaptive mesh's
    # error takes more uniform elements.
    assert abs(uni.period - t_ref) > 10 * err
    assert orb.elements <= 2 * 40  # 40 uniform -> adapted, no larger than 80 elements
    # The adapted mesh as a fixed mesh: same orbit, and its discretization round-trips.
    again = find_periodic_orbit_collocation(vdp5, initial=orb,
                                            discretization=orb.discretization.with_(
                                                refine=False))
    assert again.converged and again.iterations <= 2
    assert abs(again.period - orb.period) < 1e-11


def test_state_on_a_non_uniform_mesh_follows_the_ode(vdp5_orbit):
    orb = vdp5_orbit
    t = np.linspace(0.0, orb.period, 41)[:-1]
    sol = solve_ivp(_vdp5_rhs, (0.0, orb.period), orb.x0, method="DOP853", rtol=1e-12,
                    atol=1e-12, t_eval=t)
    np.testing.assert_allclose(orb.state_at(t), sol.y.T, atol=1e-5)
    tt, xx = orb.trajectory(3)
    assert tt.shape == (3 * orb.elements + 1,) and np.all(np.diff(tt) > 0)
    np.testing.assert_allclose(xx[-1], xx[0])


def test_forced_relaxation_oscillator_from_1_1(fvdp):
    orb = find_periodic_orbit_collocation(fvdp, [1.0, 1.0])
    assert orb.converged, orb.message
    assert "settling" in orb.message
    assert _return_defect(orb, _fvdp_rhs) < 1e-7
    assert orb.error_estimate.meets_target


@pytest.mark.parametrize("guess", [(-2.5, -2.5), (0.0, 0.0), (2.5, 0.0), (-1.25, 2.5)])
def test_grid_guesses_of_the_forced_oscillator(fvdp, guess):
    # Part of the 5×5 grid of tests/orbits/test_robust.py (all 25, 25 converged, in
    # scripts/bench_collocation_guesses.py): converged and periodic for solve_ivp.
    orb = oc.find_periodic_orbit(fvdp, list(guess), discretization=oc.Collocation())
    assert orb.converged, orb.message
    assert _return_defect(orb, _fvdp_rhs) < 1e-7


@pytest.mark.parametrize("guess", [[1.0, 1.0, 1.0], [-5.0, 0.0, 0.0]])
def test_unstable_rossler_orbit_from_t0_5(rossler, guess):
    orb = oc.find_periodic_orbit(rossler, guess, period=5.0, discretization="collocation")
    assert orb.converged, orb.message
    assert _return_defect(orb, _rossler_rhs) < 1e-7
    assert orb.period == pytest.approx(5.8811, abs=1e-3)
    assert oc.floquet(orb).spectral_radius > 1.5


def test_start_from_a_shooting_orbit(fvdp):
    orb = find_periodic_orbit_collocation(fvdp, [1.0, 1.0],
                                          discretization=oc.Collocation(start="shooting"))
    assert orb.converged and "multiple-shooting orbit" in orb.message
    assert _return_defect(orb, _fvdp_rhs) < 1e-7
    guess_only = find_periodic_orbit_collocation(fvdp, [1.0, 1.0], start="guess", settle=0,
                                                 max_iter=15)
    assert not guess_only.converged and "multiple" not in guess_only.message


def test_failure_message_says_what_was_tried():
    x = ca.SX.sym("x", 3)
    ode = ca.vertcat(10 * (x[1] - x[0]), x[0] * (28 - x[2]) - x[1], x[0] * x[1] - 8 / 3 * x[2])
    lorenz = oc.PeriodicSystem(x=x, ode=ode, name="lorenz_c")
    orb = find_periodic_orbit_collocation(lorenz, [1.0, 1.0, 1.0], period=0.5, max_iter=10)
    assert not orb.converged and orb.error_estimate is None
    for part in ("Newton from the guess", "settling 8 periods", "settling 40 periods",
                 "Best |r|", "start='shooting'"):
        assert part in orb.message
    assert "multiple shooting" in orb.message or "multiple-shooting orbit" in orb.message
    with pytest.raises(oc.ConvergenceError):
        orb.raise_if_failed()


def test_adapted_mesh_equidistributes(vdp5_orbit):
    mesh = adapted_mesh(vdp5_orbit, 50)
    assert len(mesh) == 51 and mesh[0] == 0.0 and mesh[-1] == 1.0
    assert np.all(np.diff(mesh) > 0)
    with pytest.raises(InputError, match="elements"):
        adapted_mesh(vdp5_orbit, 0)


def test_collocation_options_are_checked():
    c = oc.Collocation(mesh=[0.0, 0.2, 0.5, 1.0])
    assert c.elements == 3 and c.fractions == pytest.approx((0.2, 0.3, 0.5))
    assert c.with_(elements=8).mesh is None
    assert oc.Collocation().refine is None and oc.Collocation().rtol == 1e-8
    for kw, name in (({"mesh": [0.0, 0.6, 0.4, 1.0]}, "mesh"), ({"mesh": [0.1, 1.0]}, "mesh"),
                     ({"mesh": [0.0, 0.5, 1.0], "elements": 3}, "elements"),
                     ({"refine": "yes"}, "refine"), ({"rtol": 0.0}, "rtol"),
                     ({"atol": 2.0}, "atol"), ({"start": "newton"}, "start")):
        with pytest.raises(InputError, match=name):
            oc.Collocation(**kw)


def test_nlp_on_an_adapted_mesh(vdp5, vdp5_orbit):
    # PeriodicOCP keeps the adapted (non-uniform) mesh fixed: a trim with μ free and the
    # period constrained to the μ = 5 orbit's lands on μ = 5.
    from orni_casadi.optim import PeriodicOCP

    prob = PeriodicOCP(vdp5, discretization=vdp5_orbit.discretization, x0=vdp5_orbit)
    prob.parameter("mu", lower=4.0, upper=6.0, init=4.8)
    prob.subject_to(prob.period == vdp5_orbit.period)
    sol = prob.solve(raise_on_failure=True)
    assert sol.params["mu"] == pytest.approx(MU5, abs=1e-7)
    mean = PeriodicOCP(vdp5, discretization=vdp5_orbit.discretization, x0=vdp5_orbit)
    m = mean.mean(lambda t, x, p: x[0] ** 2)
    val = float(ca.Function("m", [mean._x, mean._period, mean._p], [m])(
        np.concatenate([vdp5_orbit.nodes[:, None, :], vdp5_orbit.collocation_states],
                       axis=1).reshape(-1, 2).T, vdp5_orbit.period, MU5))
    t = np.linspace(0, vdp5_orbit.period, 4001)
    ref = np.trapezoid(vdp5_orbit.state_at(t)[:, 0] ** 2, t) / vdp5_orbit.period
    assert val == pytest.approx(ref, rel=1e-6)


def test_horizon_refuses_a_non_uniform_mesh(fvdp):
    from orni_casadi.optim import HorizonOCP

    with pytest.raises(InputError, match="mesh"):
        HorizonOCP(fvdp, cycles=1, controls="a",
                   discretization=oc.Collocation(mesh=[0.0, 0.3, 1.0]))


def test_continuation_from_an_adapted_orbit(vdp5_orbit, vdp5_reference):
    # Continuation runs on the orbit's shooting view, started on the adapted polynomial.
    view = vdp5_orbit.shooting_view()
    assert view.converged and abs(view.period - vdp5_reference[0]) < 1e-8
    br = oc.continue_orbit(vdp5_orbit, "mu", direction=-1, step=0.1, bounds=(4.7, 5.1),
                           max_steps=4)
    assert br.status != "failed" and len(br.values) >= 3 and br.values[-1] < 5.0
    # (the branch is on the fixed rk8×8 steps of continuation: its own error ~1e-7)
    assert br.periods[0] == pytest.approx(vdp5_reference[0], abs=1e-6)
    assert np.all(np.diff(br.periods) < 0)  # the relaxation period shrinks with μ
