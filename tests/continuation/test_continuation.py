"""Continuation against independent references (scipy at tight tolerances, analytic values)."""

from __future__ import annotations

import json

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq, fsolve

import orni_casadi as oc
from orni_casadi.continuation import (
    continue_equilibrium,
    continue_orbit,
    multiplier_sensitivity,
    orbit_from_hopf,
    switch_branch,
)
from orni_casadi.errors import InputError


def assert_stability_changes_at_located_points(br, autonomous):
    """The number of multipliers outside the unit circle changes only over intervals that hold
    a located point, by the parity those points imply (LPC, PD: one; NS: a pair)."""
    counts = []
    for mu in br.multipliers:
        mu = np.asarray(mu)
        if autonomous:
            mu = np.delete(mu, np.argmin(np.abs(mu - 1)))
        counts.append(int(np.sum(np.abs(mu) > 1)))
    events: dict[int, int] = {}
    for b in br.bifurcations:
        events[b.index] = events.get(b.index, 0) + (2 if b.kind == "NS" else 1)
    for i in range(len(br) - 1):
        d = abs(counts[i + 1] - counts[i])
        if i not in events:
            assert d == 0, (i, counts[i], counts[i + 1])
        else:
            assert d % 2 == events[i] % 2 and d <= events[i], (i, d, events[i])
    assert np.array_equal(br.stable, np.array(counts) == 0)


# ----------------------------------------------------------------------------- Lur'e system
def lure_system(a: float = 1.2) -> oc.PeriodicSystem:
    x = ca.SX.sym("x", 3)
    p = ca.SX.sym("a")
    ode = ca.vertcat(x[1], x[2], -p * x[2] - x[1] - x[0] + x[0] ** 2)
    return oc.PeriodicSystem(x=x, ode=ode, p=p, p_values=[a], param_names=["a"], name="lure")


def _lure_var(t, z, a):
    x, y, w = z[:3]
    J = np.array([[0, 1, 0], [0, 0, 1], [-1 + 2 * x, -1, -a]])
    Y = z[3:].reshape(3, 3)
    return np.concatenate([[y, w, -a * w - y - x + x * x], (J @ Y).ravel()])


def _scipy_cycle(a, guess):
    """Cycle through the section y = 0: unknowns (x, z, T); multipliers from the variational
    equations (rtol 1e-12)."""
    def flow(u):
        z0 = np.concatenate([[u[0], 0.0, u[1]], np.eye(3).ravel()])
        s = solve_ivp(_lure_var, (0, u[2]), z0, args=(a,), rtol=1e-12, atol=1e-13,
                      method="DOP853")
        return s.y[:, -1]

    def res(u):
        e = flow(u)
        return [e[0] - u[0], e[1], e[2] - u[1]]

    u = fsolve(res, guess, xtol=1e-13)
    M = flow(u)[3:].reshape(3, 3)
    return u, np.linalg.eigvals(M)


@pytest.fixture(scope="module")
def lure_branch():
    sysm = lure_system()
    eq = continue_equilibrium(sysm, [0, 0, 0], "a", direction=-1, max_steps=10, step=0.05)
    hopf = [b for b in eq.bifurcations if b.kind == "H"][0]
    orbit = orbit_from_hopf(hopf)
    br = continue_orbit(orbit, "a", direction=-1, step=0.02, bounds=(0.5, 1.1), max_steps=40)
    return eq, hopf, orbit, br


def test_hopf_located_on_the_equilibrium_branch(lure_branch):
    eq, hopf, orbit, _ = lure_branch
    # Characteristic polynomial s³ + a s² + s + 1: Hopf at a = 1 with ω = 1 (Routh).
    assert hopf.value == pytest.approx(1.0, abs=1e-10)
    assert hopf.angle == pytest.approx(1.0, abs=1e-9)
    assert orbit.converged and orbit.period == pytest.approx(2 * np.pi, rel=1e-3)
    # The equilibrium is stable above the Hopf point, unstable below.
    i = hopf.index
    assert eq.stable[i] != eq.stable[i + 1]
    d = json.loads(eq.to_json())
    assert d["kind"] == "equilibria" and d["periods"][0] is None
    assert d["bifurcations"][0]["kind"] == "H"
    assert np.all(eq.stable[: i + 1] == eq.stable[0])


def test_lure_period_doubling_against_scipy(lure_branch):
    _, _, _, br = lure_branch
    pds = [b for b in br.bifurcations if b.kind == "PD"]
    assert len(pds) == 1, br
    pd = pds[0]
    guess = [pd.orbit.state_at(0.0)[0], 0.0, pd.period]
    # Independent: cycles on a Poincaré section, scipy variational equations, brentq on the
    # multiplier nearest −1 (guesses re-phased to the section y = 0).
    t = np.linspace(0, pd.period, 2000)
    xs = pd.orbit.state_at(t)
    k = int(np.argmin(np.abs(xs[:, 1]) + (xs[:, 2] < 0)))
    guess = [xs[k, 0], xs[k, 2], pd.period]

    def g(a):
        _, mu = _scipy_cycle(a, guess)
        return np.real(mu[np.argmin(np.abs(mu + 1))]) + 1.0

    a_ref = brentq(g, pd.value - 2e-3, pd.value + 2e-3, xtol=1e-13)
    assert pd.value == pytest.approx(a_ref, rel=1e-9)
    assert np.min(np.abs(pd.multipliers + 1)) < 1e-8


def test_branch_points_consistent(lure_branch):
    _, _, _, br = lure_branch
    assert br.status == "bound" and br.values[-1] == pytest.approx(0.5, abs=1e-12)
    # Stability changes exactly where a located point is.
    changes = {i for i in range(len(br) - 1) if br.stable[i] != br.stable[i + 1]}
    located = {b.index for b in br.bifurcations if b.kind in ("PD", "NS", "LPC")}
    assert changes == located
    assert_stability_changes_at_located_points(br, autonomous=True)
    # Points re-solved pointwise satisfy the orbit equations; Liouville's identity holds.
    for j in (1, len(br) // 2, len(br) - 1):
        o = br.orbits[j]
        sysj = lure_system(br.values[j])
        ref = oc.find_periodic_orbit(sysj, o.nodes, period=o.period,
                                     discretization=o.discretization)
        assert ref.converged and ref.iterations <= 1
        np.testing.assert_allclose(ref.nodes, o.nodes, atol=1e-9)
        lv = oc.liouville_check(o)
        # det M = exp(∫ tr J) = exp(−a T) for this system.
        assert np.prod(br.multipliers[j]).real == pytest.approx(np.exp(-br.values[j] * o.period),
                                                                rel=1e-8)
        assert lv is not None


def test_switch_to_the_period_doubled_branch(lure_branch):
    _, _, _, br = lure_branch
    pd = [b for b in br.bifurcations if b.kind == "PD"][0]
    o2 = switch_branch(pd)
    assert o2.converged and o2.segments == 2 * pd.orbit.segments
    assert o2.period == pytest.approx(2 * pd.period, rel=1e-2)
    assert abs(o2.p_values[0] - pd.value) < 1e-2
    # A genuine period-2 orbit: not the doubled period-1 orbit (its half-period map moves).
    half = o2.nodes[o2.segments // 2]
    assert np.linalg.norm(half - o2.nodes[0]) > 1e-3
    br2 = continue_orbit(o2, "a", direction=-1, step=0.01, max_steps=4)
    assert br2.status == "completed" and len(br2) == 5
    assert np.all(np.diff(br2.values) < 0)


def test_multiplier_sensitivity_against_differences(lure_branch):
    _, _, _, br = lure_branch
    o = br.orbits[3]
    d = multiplier_sensitivity(o, "a")
    a0 = br.values[3]
    fl = oc.floquet(o)
    h = 1e-5
    mus = []
    for a in (a0 - h, a0 + h):
        oo = oc.find_periodic_orbit(lure_system(a), o.nodes, period=o.period,
                                    discretization=o.discretization)
        mus.append(oc.floquet(oo).multipliers)
    fd = (mus[1] - mus[0]) / (2 * h)
    for j, mu in enumerate(fl.multipliers):
        k = int(np.argmin(np.abs(mus[0] - mu)))
        assert d[j] == pytest.approx(fd[k], abs=1e-5 * max(1.0, abs(fd[k])))


# ----------------------------------------------------------------------------- forced Duffing
C, B, F = 0.1, 0.1, 0.5


def duffing(w: float = 0.8) -> oc.PeriodicSystem:
    x = ca.SX.sym("x", 2)
    t = ca.SX.sym("t")
    om = ca.SX.sym("w")
    ode = ca.vertcat(x[1], -C * x[1] - x[0] - B * x[0] ** 3 + F * ca.cos(om * t))
    return oc.PeriodicSystem(x=x, ode=ode, t=t, p=om, p_values=[w], period=2 * ca.pi / om,
                             param_names=["w"], name="duffing")


def _duffing_var(t, z, w):
    x, v = z[:2]
    J = np.array([[0, 1], [-1 - 3 * B * x * x, -C]])
    Y = z[2:].reshape(2, 2)
    return np.concatenate([[v, -C * v - x - B * x ** 3 + F * np.cos(w * t)], (J @ Y).ravel()])


def _scipy_fold(guess):
    """Fold of the forced response: x(T) = x0 and det(M − I) = 0, unknowns (x0, v0, ω)."""
    def res(u):
        z0 = np.concatenate([u[:2], np.eye(2).ravel()])
        s = solve_ivp(_duffing_var, (0, 2 * np.pi / u[2]), z0, args=(u[2],), rtol=1e-12,
                      atol=1e-13, method="DOP853")
        e = s.y[:, -1]
        M = e[2:].reshape(2, 2)
        return [e[0] - u[0], e[1] - u[1], np.linalg.det(M - np.eye(2))]

    return fsolve(res, guess, xtol=1e-13)


def test_duffing_fold_pair_in_the_forcing_frequency():
    sysm = duffing()
    orb = oc.find_periodic_orbit(sysm, [0, 0], discretization=oc.Shooting(segments=10))
    br = continue_orbit(orb, "w", bounds=(0.5, 2.5), step=0.02, max_steps=300)
    assert br.status == "bound" and br.values[-1] == pytest.approx(2.5)
    folds = [b for b in br.bifurcations if b.kind == "LPC"]
    assert len(folds) == 2
    for f in folds:
        ref = _scipy_fold([*f.orbit.x0, f.value])
        assert f.value == pytest.approx(ref[2], rel=1e-9)
        assert np.min(np.abs(f.multipliers - 1)) < 1e-7
    # The forcing period follows the parameter at every point.
    np.testing.assert_allclose(br.periods, 2 * np.pi / br.values, rtol=1e-14)
    # The middle branch between the folds is unstable (a saddle), the outer ones stable.
    assert_stability_changes_at_located_points(br, autonomous=False)
    i, j = sorted(f.index for f in folds)
    assert not br.stable[i + 1 : j + 1].any() and br.stable[: i + 1].all()
    assert br.stable[j + 1 :].all()
    d = json.loads(br.to_json())
    assert len(d["values"]) == len(br) and d["bifurcations"][0]["kind"] == "LPC"
    assert repr(br).startswith("Branch(bound") and len(repr(br)) <= 150
    fig = br.plot(y="max_multiplier")
    assert fig.axes[0].get_xlabel() == "w"


def test_extend_and_inputs():
    sysm = duffing()
    orb = oc.find_periodic_orbit(sysm, [0, 0], discretization=oc.Shooting(segments=10))
    calls = []
    br = continue_orbit(orb, "w", step=0.02, max_steps=3,
                        callback=lambda i, v, o: calls.append((i, v, o.period)))
    assert len(br) == 4 and br.status == "completed"
    assert [c[0] for c in calls] == [1, 2, 3]
    np.testing.assert_allclose([c[1] for c in calls], br.values[1:], rtol=1e-15)
    np.testing.assert_allclose([c[2] for c in calls], 2 * np.pi / br.values[1:], rtol=1e-14)
    br2 = br.extend(max_steps=2)
    assert len(br2) == 6
    np.testing.assert_allclose(br2.values[:4], br.values)
    with pytest.raises(InputError, match="parameter"):
        continue_orbit(orb, "nope")
    with pytest.raises(InputError, match="direction"):
        continue_orbit(orb, "w", direction=0)
    with pytest.raises(InputError, match="bounds"):
        continue_orbit(orb, "w", bounds=(2.0, 3.0))
    with pytest.raises(InputError, match="detect"):
        continue_orbit(orb, "w", detect=("XX",))


def test_progress_messages_of_a_continuation(capfd):
    """progress=: quiet by default; a callable gets one message per step and a closing one
    (the protocol of orni_casadi.progress); True writes to stderr only."""
    sysm = duffing()
    orb = oc.find_periodic_orbit(sysm, [0, 0], discretization=oc.Shooting(segments=10))
    capfd.readouterr()
    br = continue_orbit(orb, "w", step=0.02, max_steps=3)
    assert capfd.readouterr() == ("", "")
    msgs = []
    br = continue_orbit(orb, "w", step=0.02, max_steps=3, progress=msgs.append)
    assert capfd.readouterr() == ("", "")
    assert [str(m) for m in msgs] == (
        [f"step {k}/3: w = {br.values[k]:.6g}" for k in (1, 2, 3)]
        + ["completed after 3 steps: max_steps (3) reached"])
    assert [m.stage for m in msgs] == ["step"] * 3 + ["end"]
    assert [(m.done, m.total, m.fraction) for m in msgs[:3]] == [
        (1, 3, 1 / 3), (2, 3, 2 / 3), (3, 3, 1.0)]
    assert msgs[-1].fraction is None
    br.extend(max_steps=1)   # the run's reporter goes on reporting
    assert [m.stage for m in msgs[4:]] == ["step", "end"]
    continue_orbit(orb, "w", step=0.02, max_steps=2, progress=True)
    out, err = capfd.readouterr()
    assert out == ""
    assert "continue w" in err and "[continue] completed after 2 steps" in err
    with pytest.raises(InputError, match="^progress"):
        continue_orbit(orb, "w", max_steps=2, progress="yes")


def test_bifurcations_are_reported_as_they_are_located():
    sysm = duffing()
    orb = oc.find_periodic_orbit(sysm, [0, 0], discretization=oc.Shooting(segments=10))
    msgs = []
    br = continue_orbit(orb, "w", bounds=(0.5, 2.5), step=0.02, max_steps=300,
                        progress=msgs.append)
    located = [str(m) for m in msgs if m.stage == "bifurcation"]
    assert located == [f"{b.kind} at w = {b.value:.8g}" for b in br.bifurcations]
    assert len(located) >= 2
    assert str(msgs[-1]).startswith(f"bound after {len(br) - 1} steps: reached the bound")


def test_period_expression_of_the_parameters():
    sysm = duffing(0.8)
    assert sysm.period == pytest.approx(2 * np.pi / 0.8, rel=1e-15)
    s2 = sysm.replace(p_values=[1.6])
    assert s2.period == pytest.approx(2 * np.pi / 1.6, rel=1e-15)
    assert s2.with_params(w=2.0).period == pytest.approx(np.pi, rel=1e-15)
    assert sysm.replace(period=3.0).period == 3.0
    x = ca.SX.sym("x")
    with pytest.raises(InputError, match="period"):
        oc.PeriodicSystem(x=x, ode=-x, period=x + 1)


# ----------------------------------------------------------------------------- forced Van der Pol
MU, FV = 0.2, 0.2


def vanderpol(w: float = 1.0) -> oc.PeriodicSystem:
    x = ca.SX.sym("x", 2)
    t = ca.SX.sym("t")
    om = ca.SX.sym("w")
    ode = ca.vertcat(x[1], MU * (1 - x[0] ** 2) * x[1] - x[0] + FV * ca.cos(om * t))
    return oc.PeriodicSystem(x=x, ode=ode, t=t, p=om, p_values=[w], period=2 * ca.pi / om,
                             param_names=["w"], name="vdp")


def _vdp_var(t, z, w):
    x, v = z[:2]
    J = np.array([[0, 1], [-2 * MU * x * v - 1, MU * (1 - x * x)]])
    Y = z[2:].reshape(2, 2)
    return np.concatenate([[v, MU * (1 - x * x) * v - x + FV * np.cos(w * t)], (J @ Y).ravel()])


def _vdp_det(w, guess):
    def flow(x0):
        s = solve_ivp(_vdp_var, (0, 2 * np.pi / w), np.concatenate([x0, [1, 0, 0, 1]]),
                      args=(w,), rtol=1e-12, atol=1e-13, method="DOP853")
        return s.y[:, -1]

    x0 = fsolve(lambda u: flow(u)[:2] - u, guess, xtol=1e-13)
    return np.linalg.det(flow(x0)[2:].reshape(2, 2)) - 1.0


def test_neimark_sacker_of_the_forced_van_der_pol_oscillator():
    sysm = vanderpol()
    xs = oc.simulate(sysm, [2.0, 0.0], np.arange(0, 101) * 2 * np.pi)
    orb = oc.find_periodic_orbit(sysm, xs[-1], discretization=oc.Shooting(segments=10))
    br = continue_orbit(orb, "w", direction=-1, step=0.01, bounds=(0.9, 1.0), max_steps=80)
    ns = [b for b in br.bifurcations if b.kind == "NS"]
    assert len(ns) == 1, br
    b = ns[0]
    assert np.allclose(np.abs(b.multipliers), 1.0, atol=1e-9)
    assert b.angle == pytest.approx(abs(np.angle(b.multipliers[0])), rel=1e-12)
    # Independent: a complex pair on the unit circle means det M = 1 (n = 2); scipy's orbit
    # on the same branch segment, brentq on det M − 1 in the forcing frequency.
    w_ref = brentq(lambda w: _vdp_det(w, b.orbit.x0), b.value - 2e-5, b.value + 2e-5,
                   xtol=1e-14)
    assert b.value == pytest.approx(w_ref, rel=1e-9)
    assert_stability_changes_at_located_points(br, autonomous=False)


# ----------------------------------------------------------------------------- two parameters
def lure2(a: float, b: float) -> oc.PeriodicSystem:
    x = ca.SX.sym("x", 3)
    pa, pb = ca.SX.sym("a"), ca.SX.sym("b")
    ode = ca.vertcat(x[1], x[2], -pa * x[2] - pb * x[1] - x[0] + x[0] ** 2)
    return oc.PeriodicSystem(x=x, ode=ode, p=ca.vertcat(pa, pb), p_values=[a, b],
                             param_names=["a", "b"], name="lure2")


def test_two_parameter_pd_curve_agrees_with_pointwise_location():
    sysm = lure2(1.2, 1.0)
    eq = continue_equilibrium(sysm, [0, 0, 0], "a", direction=-1, max_steps=10, step=0.05)
    hopf = [h for h in eq.bifurcations if h.kind == "H"][0]
    assert hopf.value == pytest.approx(1.0, abs=1e-10)  # a·b = 1
    br = continue_orbit(orbit_from_hopf(hopf), "a", direction=-1, step=0.02,
                        bounds=(0.5, 1.1), max_steps=40)
    pd = [x for x in br.bifurcations if x.kind == "PD"][0]
    curve = oc.continue_bifurcation(pd, parameters=("a", "b"), step=0.02, max_steps=4)
    assert curve.values.shape == (5, 2) and curve.status == "completed"
    np.testing.assert_allclose(curve.values[:, 1], 1.0 + 0.02 * np.arange(5), atol=1e-14)
    for k in (1, 2, 4):
        a_k, b_k = curve.values[k]
        o = curve.orbits[k]
        start = oc.find_periodic_orbit(lure2(a_k + 0.01, b_k), o.nodes, period=o.period,
                                       discretization=o.discretization)
        one = continue_orbit(start, "a", direction=-1, step=0.005, max_steps=6, detect=("PD",))
        pds = [x for x in one.bifurcations if x.kind == "PD"]
        assert len(pds) == 1
        assert a_k == pytest.approx(pds[0].value, rel=1e-8)


# ----------------------------------------------------------------------------- Lorenz
SIGMA, BETA = 10.0, 8.0 / 3.0


def lorenz(rho: float) -> oc.PeriodicSystem:
    x = ca.SX.sym("x", 3)
    r = ca.SX.sym("rho")
    ode = ca.vertcat(SIGMA * (x[1] - x[0]), r * x[0] - x[1] - x[0] * x[2],
                     x[0] * x[1] - BETA * x[2])
    return oc.PeriodicSystem(x=x, ode=ode, p=r, p_values=[rho], param_names=["rho"],
                             name="lorenz")


def _lorenz_var(t, z, rho):
    x, y, w = z[:3]
    J = np.array([[-SIGMA, SIGMA, 0], [rho - w, -1, -x], [y, x, -BETA]])
    Y = z[3:].reshape(3, 3)
    return np.concatenate([[SIGMA * (y - x), rho * x - y - x * w, x * y - BETA * w],
                           (J @ Y).ravel()])


def _lorenz_pd_test(rho, guess, z_section):
    def flow(u):
        z0 = np.concatenate([[u[0], u[1], z_section], np.eye(3).ravel()])
        s = solve_ivp(_lorenz_var, (0, u[2]), z0, args=(rho,), rtol=1e-12, atol=1e-12,
                      method="DOP853")
        return s.y[:, -1]

    u = fsolve(lambda u: flow(u)[:3] - [u[0], u[1], z_section], guess, xtol=1e-13)
    mu = np.linalg.eigvals(flow(u)[3:].reshape(3, 3))
    return np.real(mu[np.argmin(np.abs(mu + 1))]) + 1.0


@pytest.mark.filterwarnings("ignore::scipy.linalg.LinAlgWarning")
def test_lorenz_period_doubling_cascade_of_auto_lor_demo():
    # The stable asymmetric orbit at rho = 240 (found from a simulation's return).
    sysm = lorenz(240.0)
    orb = oc.find_periodic_orbit(sysm, [-46.795, -19.075, 317.867], period=0.4698)
    assert orb.converged
    br = continue_orbit(orb, "rho", direction=-1, step=1.0, bounds=(225.0, 245.0),
                        max_steps=30)
    pd = [b for b in br.bifurcations if b.kind == "PD"]
    assert len(pd) == 1
    values = [pd[0].value]
    # Independent: scipy on a section z = const, brentq on the multiplier nearest −1.
    z0 = float(pd[0].orbit.x0[2])
    guess = [pd[0].orbit.x0[0], pd[0].orbit.x0[1], pd[0].period]
    ref = brentq(lambda r: _lorenz_pd_test(r, guess, z0), values[0] - 2e-4, values[0] + 2e-4,
                 xtol=1e-12)
    assert values[0] == pytest.approx(ref, rel=1e-9)
    # The cascade: switch at each PD and continue the doubled branch to the next one.
    for _ in range(2):
        o2 = switch_branch(pd[0])
        br2 = continue_orbit(o2, "rho", direction=-1, step=0.5, bounds=(214.5, 240.0),
                             max_steps=40, detect=("PD",))
        pd = [b for b in br2.bifurcations if b.kind == "PD"]
        assert pd, br2
        values.append(pd[0].value)
        assert pd[0].period == pytest.approx(o2.period, rel=0.05)
    # AUTO-07p demo 'lor': 229.407, 218.210, 215.966 (to its printed digits).
    assert np.round(values, 3).tolist() == [229.407, 218.210, 215.966]


def test_collocation_orbit_is_continued_on_its_shooting_view():
    sysm = duffing(0.8)
    col = oc.find_periodic_orbit(sysm, [0, 0], discretization=oc.Collocation(elements=20))
    ref = oc.find_periodic_orbit(sysm, [0, 0], discretization=oc.Shooting(segments=10))
    br = continue_orbit(col, "w", step=0.02, max_steps=2,
                        discretization=oc.Shooting(segments=10))
    br_ref = continue_orbit(ref, "w", step=0.02, max_steps=2)
    np.testing.assert_allclose(br.values, br_ref.values, rtol=1e-9)
    with pytest.raises(InputError, match="discretization"):
        continue_orbit(ref, "w", discretization=oc.Collocation())
    try:
        import pandas  # noqa: F401
    except ImportError:
        with pytest.raises(ImportError, match="pandas"):
            br.to_dataframe()
    else:
        assert len(br.to_dataframe()) == len(br)
    with pytest.raises(InputError, match="bifurcation"):
        switch_branch(br)
    with pytest.raises(InputError, match="system"):
        continue_equilibrium("not a system", [0, 0], "w")


def test_equilibria_of_the_averaged_field_fold():
    # x' = a − x² + cos²(w t): averaged field a + 1/2 − x², fold at a = −1/2, x = 0.
    x = ca.SX.sym("x")
    t = ca.SX.sym("t")
    a, w = ca.SX.sym("a"), ca.SX.sym("w")
    sysm = oc.PeriodicSystem(x=x, ode=a - x ** 2 + ca.cos(w * t) ** 2, t=t,
                             p=ca.vertcat(a, w), p_values=[1.0, 3.0],
                             period=2 * ca.pi / w, param_names=["a", "w"])
    eq = continue_equilibrium(sysm, [1.2], "a", direction=-1, step=0.1, max_steps=60)
    assert eq.states[0, 0] == pytest.approx(np.sqrt(1.5), rel=1e-12)
    lp = [b for b in eq.bifurcations if b.kind == "LP"]
    assert len(lp) == 1
    assert lp[0].value == pytest.approx(-0.5, abs=1e-12)
    assert lp[0].state[0] == pytest.approx(0.0, abs=1e-6)
    # Past the fold the branch comes back on the other side (x < 0).
    assert eq.states[-1, 0] < 0 and np.all(eq.values >= -0.5 - 1e-12)
