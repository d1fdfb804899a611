"""Finite-horizon OCP over forcing cycles: closed-form optima and independent simulation."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from scipy.linalg import expm

from orni_casadi.control.tvlqr import linearize_trajectory, simulate_tracking, tvlqr
from orni_casadi.discretization import Collocation, Shooting
from orni_casadi.errors import InputError
from orni_casadi.optim.horizon import HorizonOCP, segment_integrals
from orni_casadi.orbits import find_periodic_orbit
from orni_casadi.system import PeriodicSystem

W0, OMEGA, AMP = 1.3, 1.0, 0.5
PERIOD = 2 * np.pi / OMEGA


def _oscillator() -> PeriodicSystem:
    """x'' + ω0² x = a cos(Ω t) + u, u a parameter (the control)."""
    x, t = ca.SX.sym("x", 2), ca.SX.sym("t")
    u, a = ca.SX.sym("u"), ca.SX.sym("a")
    return PeriodicSystem(x=x, ode=ca.vertcat(x[1], -W0**2 * x[0] + a * ca.cos(OMEGA * t) + u),
                          t=t, p=ca.vertcat(u, a), p_values=[0.0, AMP], period=PERIOD,
                          param_names=["u", "a"], name="oscillator")


def _least_energy_controls(cycles: int, u_a: float, u_b: float) -> np.ndarray:
    """The closed form: min Σ u_k² subject to the linear end condition (least-norm)."""
    A = np.array([[0.0, 1.0], [-W0**2, 0.0]])
    M = expm(np.block([[A, np.array([[0.0], [1.0]])], [np.zeros((1, 3))]]) * PERIOD)
    phi, gam = M[:2, :2], M[:2, 2:]
    xp0 = np.array([AMP / (W0**2 - OMEGA**2), 0.0])       # forced periodic response at t = 0
    c = (np.eye(2) - phi) @ xp0                            # its increment over one cycle
    xa, xb = xp0 + [u_a / W0**2, 0.0], xp0 + [u_b / W0**2, 0.0]
    pw = [np.linalg.matrix_power(phi, j) for j in range(cycles + 1)]
    C = np.hstack([pw[cycles - 1 - k] @ gam for k in range(cycles)])
    d = xb - pw[cycles] @ xa - sum(pw[cycles - 1 - k] @ c for k in range(cycles))
    return C.T @ np.linalg.solve(C @ C.T, d)


@pytest.fixture(scope="module")
def oscillator_solution():
    s = _oscillator()
    oa = find_periodic_orbit(s.with_params(u=0.2), [0.0, 0.0])
    ob = find_periodic_orbit(s.with_params(u=-0.3), [0.0, 0.0])
    ocp = HorizonOCP(s, cycles=6, controls=["u"], segments=8)
    ocp.start_on(oa)
    ocp.end_on(ob)
    effort = ocp.quadrature("effort", ocp.p_symbol("u") ** 2)
    ocp.minimize(effort)
    return ocp, ocp.solve(raise_on_failure=True), oa, ob


def test_oscillator_between_orbits_matches_closed_form(oscillator_solution):
    _, res, _, ob = oscillator_solution
    ref = _least_energy_controls(6, 0.2, -0.3)
    assert res.success and res.status == "Solve_Succeeded"
    np.testing.assert_allclose(res.controls["u"], ref, atol=1e-6)
    assert res.objective == pytest.approx(PERIOD * np.sum(ref**2), abs=1e-6)
    assert res.quadratures["effort"] == pytest.approx(res.objective, abs=1e-9)
    np.testing.assert_allclose(res.nodes[-1], ob.x0, atol=1e-8)
    assert res.duration == pytest.approx(6 * PERIOD)


def test_oscillator_nlp_trajectory_against_independent_simulation(oscillator_solution):
    _, res, _, _ = oscillator_solution
    v = res.verify()
    assert v.simulation_defect < 1e-8
    assert v.open_loop_error < 1e-7
    assert v.node_errors.shape == (6,)
    # segment integrals from the nodes agree with the NLP's quadrature
    q, ends = segment_integrals(res.problem.system, res.nodes, res.segment_times, res.params,
                                {"effort": res.problem.p_symbol("u") ** 2})
    assert np.sum(q["effort"]) == pytest.approx(res.quadratures["effort"], rel=1e-10)
    np.testing.assert_allclose(ends, res.nodes[1:], atol=1e-9)


def test_minimum_time_double_integrator_is_bang_bang():
    """ẍ = u, |u| ≤ 1, (0, 0) → (1, 0): u = +1 then −1, one second each (T* = 2)."""
    x, t = ca.SX.sym("x", 2), ca.SX.sym("t")
    u, f = ca.SX.sym("u"), ca.SX.sym("F")
    s = PeriodicSystem(x=x, ode=ca.vertcat(x[1], u), t=t, p=ca.vertcat(u, f),
                       p_values=[0.0, 1.0], period=1.0, param_names=["u", "F"])
    ocp = HorizonOCP(s, cycles=2, controls=["u", "F"], frequency="F", segments=4,
                     integrator="rk4", steps=2)
    ocp.start_at([0.0, 0.0])
    ocp.end_in_box([1.0, 0.0], [1.0, 0.0])
    ocp.control_bounds("u", -1.0, 1.0)
    ocp.control_bounds("F", 0.1, 10.0)
    ocp.set_initial(controls={"u": [0.5, -0.5], "F": 0.8})
    ocp.minimize(ocp.duration)
    res = ocp.solve(ipopt_options={"tol": 1e-12}, raise_on_failure=True)
    np.testing.assert_allclose(res.controls["u"], [1.0, -1.0], atol=1e-6)
    np.testing.assert_allclose(res.controls["F"], [1.0, 1.0], atol=1e-6)
    assert res.duration == pytest.approx(2.0, abs=1e-6)
    assert res.verify().simulation_defect < 1e-10


def test_rate_limit_and_bounds_are_respected():
    s = _oscillator()
    oa = find_periodic_orbit(s.with_params(u=0.2), [0.0, 0.0])
    ocp = HorizonOCP(s, cycles=5, controls=["u"], segments=6)
    ocp.start_on(oa)
    ocp.end_in_box([-np.inf, -np.inf], [np.inf, np.inf])
    ocp.control_bounds("u", -0.5, 0.5)
    ocp.rate_limit("u", 0.05, initial=0.2)
    ocp.minimize(ocp.tracking(np.zeros((31, 2))) + 0 * ocp.duration)
    res = ocp.solve(raise_on_failure=True)
    u = np.concatenate([[0.2], res.controls["u"]])
    assert np.max(np.abs(np.diff(u))) <= 0.05 + 1e-7
    assert res.verify().simulation_defect < 1e-8


def test_bad_input_raises_typed_errors():
    s = _oscillator()
    with pytest.raises(InputError, match="cycles"):
        HorizonOCP(s, cycles=0, controls=["u"])
    with pytest.raises(InputError, match="controls"):
        HorizonOCP(s, cycles=2, controls=[])
    with pytest.raises(InputError):
        HorizonOCP(s, cycles=2, controls=["nope"])
    ocp = HorizonOCP(s, cycles=2, controls=["u"])
    with pytest.raises(InputError, match="start"):
        ocp.solve()
    with pytest.raises(InputError, match="lower"):
        ocp.control_bounds("u", 1.0, 0.0)
    with pytest.raises(InputError, match="integrand"):
        ocp.quadrature("bad", ca.SX.sym("z") ** 2)
    # bounds that would rescale a control already used in an expression
    ocp.subject_to(ocp.control("u")[:, 0] <= 0.5)
    with pytest.raises(InputError, match="before using control"):
        ocp.control_bounds("u", -2.0, 2.0)


def test_tvlqr_against_naive_riccati_recursion():
    rng = np.random.default_rng(3)
    N, n, m = 7, 3, 2
    A = rng.normal(size=(N, n, n))
    B = rng.normal(size=(N, n, m))
    Q, R, Pf = np.diag([1.0, 2.0, 3.0]), np.diag([0.5, 1.5]), 4.0 * np.eye(n)
    res = tvlqr(A, B, Q, R, terminal=Pf)
    # naive: minimise the quadratic cost over the stacked inputs (batch least squares)
    # and compare the optimal first input for random initial states with −K_0 x0.
    for _ in range(3):
        x0 = rng.normal(size=n)
        # cost = Σ xᵀQx + uᵀRu + x_Nᵀ Pf x_N with x_{k+1} = A_k x_k + B_k u_k, x = Sx x0 + Su u
        Sx = np.zeros(((N + 1) * n, n))
        Su = np.zeros(((N + 1) * n, N * m))
        Sx[:n] = np.eye(n)
        for k in range(N):
            Sx[(k + 1) * n:(k + 2) * n] = A[k] @ Sx[k * n:(k + 1) * n]
            Su[(k + 1) * n:(k + 2) * n] = A[k] @ Su[k * n:(k + 1) * n]
            Su[(k + 1) * n:(k + 2) * n, k * m:(k + 1) * m] = B[k]
        Wx = np.kron(np.eye(N + 1), Q)
        Wx[N * n:, N * n:] = Pf
        Wu = np.kron(np.eye(N), R)
        H = Su.T @ Wx @ Su + Wu
        u = -np.linalg.solve(H, Su.T @ Wx @ Sx @ x0)
        np.testing.assert_allclose(u[:m], -res.K[0] @ x0, rtol=1e-9, atol=1e-12)
        cost = x0 @ (Sx.T @ Wx @ Sx) @ x0 + 2 * u @ Su.T @ Wx @ Sx @ x0 + u @ H @ u
        assert cost == pytest.approx(x0 @ res.P[0] @ x0, rel=1e-9)
    # the recursion itself, step by step
    P = Pf
    for k in range(N - 1, -1, -1):
        K = np.linalg.inv(R + B[k].T @ P @ B[k]) @ B[k].T @ P @ A[k]
        P = Q + A[k].T @ P @ A[k] - A[k].T @ P @ B[k] @ K
        np.testing.assert_allclose(res.K[k], K, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(res.P[k], P, rtol=1e-10, atol=1e-12)


def test_tvlqr_tracking_of_the_oscillator_trajectory(oscillator_solution):
    ocp, res, _, _ = oscillator_solution
    lin = res.linearize(["u"])
    assert lin.A.shape == (48, 2, 2) and lin.B.shape == (48, 2, 1)
    # A over a whole cycle is the oscillator's Φ (linear system: independent of the state)
    phi = np.eye(2)
    for a in lin.A[:8]:
        phi = a @ phi
    A = np.array([[0.0, 1.0], [-W0**2, 0.0]])
    np.testing.assert_allclose(phi, expm(A * PERIOD), atol=1e-9)
    gains = tvlqr(lin.A, lin.B, np.eye(2), np.eye(1), terminal=100 * np.eye(2)).K
    start = res.nodes[0] + [0.05, -0.05]
    closed = simulate_tracking(lin, gains, start)
    opened = simulate_tracking(lin, None, start)
    assert closed.final_error < 0.5 * opened.final_error
    exact = simulate_tracking(lin, gains, res.nodes[0])
    assert exact.final_error < 1e-8
    with pytest.raises(InputError, match="gains"):
        simulate_tracking(lin, gains[:3], start)
    with pytest.raises(InputError, match="nodes"):
        linearize_trajectory(ocp.phase_system(quadratures=False), res.nodes[:3],
                             np.arange(48.0), 0.1, res.params, ["u"])


@pytest.mark.parametrize("scheme,degree,tol", [("legendre", 4, 1e-6), ("radau", 3, 1e-3)])
def test_collocation_transfer_matches_closed_form(scheme, degree, tol):
    """The same least-energy transfer by orthogonal collocation (8 elements per cycle): the
    closed form to the scheme's accuracy (order 2d for Legendre, 2d − 1 for Radau)."""
    s = _oscillator()
    oa = find_periodic_orbit(s.with_params(u=0.2), [0.0, 0.0])
    ob = find_periodic_orbit(s.with_params(u=-0.3), [0.0, 0.0])
    ocp = HorizonOCP(s, cycles=6, controls=["u"],
                     discretization=Collocation(elements=8, degree=degree, scheme=scheme))
    assert ocp.segments == 8
    ocp.start_on(oa)
    ocp.end_on(ob)
    ocp.minimize(ocp.quadrature("effort", ocp.p_symbol("u") ** 2))
    res = ocp.solve(raise_on_failure=True)
    ref = _least_energy_controls(6, 0.2, -0.3)
    np.testing.assert_allclose(res.controls["u"], ref, atol=tol)
    # the collocation quadrature of u² (u constant per cycle) is exact: T Σ u_k²
    assert res.quadratures["effort"] == pytest.approx(PERIOD * np.sum(res.controls["u"]**2),
                                                      rel=1e-12)
    np.testing.assert_allclose(res.nodes[-1], ob.x0, atol=1e-8)
    # the collocation nodes against DOP853 from each cycle's start
    assert res.verify().simulation_defect < 10 * tol


def test_discretization_argument_is_checked():
    s = _oscillator()
    assert HorizonOCP(s, cycles=2, controls=["u"]).segments == 20
    ocp = HorizonOCP(s, cycles=2, controls=["u"], discretization=Shooting(segments=6, steps=4))
    assert (ocp.segments, ocp.steps) == (6, 4)
    with pytest.raises(InputError, match="segments"):
        HorizonOCP(s, cycles=2, controls=["u"], segments=5,
                   discretization=Collocation(elements=8))
    with pytest.raises(InputError, match="segments"):
        HorizonOCP(s, cycles=2, controls=["u"], segments=5,
                   discretization=Shooting(segments=6))
    with pytest.raises(InputError, match="discretization"):
        HorizonOCP(s, cycles=2, controls=["u"], discretization="spectral")
    ocp = HorizonOCP(s, cycles=1, controls=["u"], segments=4)
    ocp.start_at([0.0, 0.0])
    with pytest.raises(InputError, match="hessian"):
        ocp.solve(hessian="bfgs")
    with pytest.raises(InputError, match="hessian"):
        ocp.solve(hessian="exact", ipopt_options={"hessian_approximation": "limited-memory"})


def _duffing_push(hessian: str = "exact", lift_controls=None, **kw):
    """Least effort to push a Duffing-type forced oscillator past x = 2 in 3 cycles, |u| <= 1
    (the bound is active in the last cycle)."""
    x, t, u = ca.SX.sym("x", 2), ca.SX.sym("t"), ca.SX.sym("u")
    s = PeriodicSystem(x=x, ode=ca.vertcat(x[1], -x[0] - 0.2 * x[0]**3 - 0.1 * x[1]
                                           + 0.3 * ca.cos(t) + u),
                       t=t, p=u, p_values=[0.0], period=PERIOD, param_names=["u"])
    ocp = HorizonOCP(s, cycles=3, controls=["u"], **kw)
    ocp.start_at([0.0, 0.0])
    ocp.end_in_box([2.0, -np.inf], [np.inf, np.inf])
    ocp.state_bounds([-3.0, -3.0], [3.0, 3.0])
    ocp.control_bounds("u", -1.0, 1.0)
    ocp.minimize(ocp.quadrature("effort", ocp.p_symbol("u") ** 2))
    return ocp.solve(hessian=hessian, ipopt_options={"tol": 1e-10}, raise_on_failure=True,
                     lift_controls=lift_controls)


def test_collocation_against_shooting_on_a_nonlinear_transfer():
    """Collocation (Legendre, degree 4) against RK8 shooting on the same nonlinear problem:
    node states and controls agree to the collocation's own accuracy (its distance to
    DOP853), and the difference falls with the element length at the scheme's high order."""
    ref = _duffing_push(segments=6, steps=8)
    assert ref.verify().simulation_defect < 1e-10
    diffs = []
    for elements in (6, 12):
        col = _duffing_push(discretization=Collocation(elements=elements, degree=4))
        err = col.verify().simulation_defect
        dx = np.max(np.abs(col.nodes[::elements // 6] - ref.nodes))
        du = np.max(np.abs(col.controls["u"] - ref.controls["u"]))
        assert max(dx, du) < 10 * err
        diffs.append(dx)
    assert diffs[1] < diffs[0] / 20          # h halved: seen 38 (order 2d = 8: 256)


def test_exact_and_limited_memory_hessians_agree():
    """The exact Hessian and IPOPT's L-BFGS (with per-segment control copies, its default)
    reach the same optimum of a nonlinear problem, for shooting and collocation; so do the
    lifted and the plain exact-Hessian NLPs."""
    out = {hess: _duffing_push(hess, segments=6, steps=4)
           for hess in ("exact", "limited-memory")}
    ex, lm = out["exact"], out["limited-memory"]
    np.testing.assert_allclose(ex.controls["u"], lm.controls["u"], atol=1e-6)
    assert ex.objective == pytest.approx(lm.objective, rel=1e-8)
    assert ex.nodes[-1, 0] == pytest.approx(2.0, abs=1e-6)
    assert ex.controls["u"][-1] == pytest.approx(1.0, abs=1e-6)     # the bound is active
    assert ex.verify().simulation_defect < 1e-8
    col = {hess: _duffing_push(hess, discretization=Collocation(elements=6, degree=4))
           for hess in ("exact", "limited-memory")}
    np.testing.assert_allclose(col["exact"].nodes, col["limited-memory"].nodes, atol=1e-6)
    lifted = _duffing_push("exact", segments=6, steps=4, lift_controls=True)
    np.testing.assert_allclose(lifted.controls["u"], ex.controls["u"], atol=1e-6)


def _blended_integrator(frequency: bool = False) -> PeriodicSystem:
    """ẋ = u(t), u blended from u_prev to u over each cycle by the cubic S(s) = 3s² − 2s³,
    s = F (t − t_start) (F = 1 unless it is a parameter)."""
    x, t = ca.SX.sym("x"), ca.SX.sym("t")
    u, u_prev, ts, F = (ca.SX.sym(n) for n in ("u", "u_prev", "t_start", "F"))
    sf = (F if frequency else 1.0) * (t - ts)
    S = sf**2 * (3 - 2 * sf)
    return PeriodicSystem(x=x, ode=u_prev + (u - u_prev) * S, t=t,
                          p=ca.vertcat(u, u_prev, ts, F), p_values=[0.0, 0.0, 0.0, 1.0],
                          period=1.0 / F if frequency else 1.0,
                          param_names=["u", "u_prev", "t_start", "F"], name="blended")


def test_blended_controls_match_the_least_effort_closed_form():
    """min ∫ u(t)² dt, x: 0 → 1 over K = 4 unit cycles, u(t) the cubic blend from u_{k−1}
    to u_k (u_{−1} = 0.5 given, u_{K−1} = 0 fixed): a quadratic program in the u_k with the
    blend's moments ∫S = 1/2, ∫S² = 13/35, ∫S(1 − S) = 9/70, solved by numpy."""
    K, u_before = 4, 0.5
    s = _blended_integrator()
    ocp = HorizonOCP(s, cycles=K, controls=["u"], segments=6, blend_start="t_start")
    ocp.blend("u", "u_prev", initial=u_before, final=0.0)
    ocp.start_at([0.0])
    ocp.end_in_box([1.0], [1.0])
    u_t = ocp.p_symbol("u_prev") + (ocp.p_symbol("u") - ocp.p_symbol("u_prev")) * _cubic(ocp)
    ocp.minimize(ocp.quadrature("effort", u_t**2))
    ocp.quadrature("cycle_effort", u_t**2, per_cycle=True)
    res = ocp.solve(raise_on_failure=True)
    # the QP over v = (u_0 … u_{K−2}) with u_{−1} = 0.5, u_{K−1} = 0:
    # ∫ over cycle k of (a(1 − S) + b S)² = a² ∫(1−S)² + 2ab ∫S(1−S) + b² ∫S²
    s2, s1s = 13 / 35, 9 / 70
    H = np.zeros((K + 1, K + 1))            # over (u_{−1}, u_0, …, u_{K−1})
    for k in range(K):
        H[k, k] += s2
        H[k + 1, k + 1] += s2
        H[k, k + 1] += s1s
        H[k + 1, k] += s1s
    a = np.zeros(K + 1)                     # x_end = Σ_k (u_{k−1} + u_k)/2
    for k in range(K):
        a[k] += 0.5
        a[k + 1] += 0.5
    free = np.arange(1, K)
    fixed = np.array([u_before] + [0.0] * (K - 1) + [0.0])
    # stationarity of vᵀH_ff v + 2 vᵀH_fc c − 2λ(a_fᵀv − r) with r = 1 − a_cᵀc
    Hff, Hfc, af = H[np.ix_(free, free)], H[free], a[free]
    c = fixed.copy()
    c[free] = 0.0
    r = 1.0 - a @ c
    kkt = np.block([[2 * Hff, -af[:, None]], [af[None, :], np.zeros((1, 1))]])
    sol = np.linalg.solve(kkt, np.concatenate([-2 * Hfc @ c, [r]]))
    ref = np.concatenate([sol[:-1], [0.0]])
    np.testing.assert_allclose(res.controls["u"], ref, atol=1e-6)
    u_all = np.concatenate([[u_before], ref])
    assert res.objective == pytest.approx(u_all @ H @ u_all, abs=1e-6)
    # per cycle: u_{k−1}² ∫(1 − S)² + 2 u_{k−1} u_k ∫S(1 − S) + u_k² ∫S²
    per_cycle = [u_all[k]**2 * s2 + 2 * u_all[k] * u_all[k + 1] * s1s + u_all[k + 1]**2 * s2
                 for k in range(K)]
    np.testing.assert_allclose(res.cycle_quadratures["cycle_effort"], per_cycle, atol=1e-6)
    assert np.sum(res.cycle_quadratures["cycle_effort"]) == pytest.approx(
        res.quadratures["effort"], rel=1e-12)
    # the previous values the problem set, cycle by cycle
    N = res.problem.segments
    np.testing.assert_allclose(res.params[::N, 1], u_all[:-1], atol=1e-12)
    assert res.verify().simulation_defect < 1e-10


def _cubic(ocp: HorizonOCP) -> ca.SX:
    sf = ocp.system.t - ocp.p_symbol("t_start")
    return sf**2 * (3 - 2 * sf)


def test_blend_start_follows_each_cycles_own_clock_in_phase_time():
    """With the frequency a control, the blend's argument F_k (t − t_start) runs from 0 to 1
    over every cycle: the cycle's start time is (phase0 + k)/F_k on the forcing's clock."""
    s = _blended_integrator(frequency=True)
    ocp = HorizonOCP(s, cycles=3, controls=["u", "F"], frequency="F", segments=4,
                     phase0=0.25, blend_start="t_start")
    ocp.blend("u", "u_prev", initial=0.0)
    ocp.start_at([0.0])
    ocp.end_in_box([2.0], [2.0])
    ocp.control_bounds("F", 0.5, 2.0)
    ocp.control_bounds("u", -3.0, 3.0)
    ocp.minimize(ocp.quadrature("effort", ocp.p_symbol("u") ** 2) + ocp.duration)
    res = ocp.solve(raise_on_failure=True)
    F, ts = res.params[:, 3], res.params[:, 2]
    local = F[:, None] * (res.segment_times - ts[:, None])
    grid = np.arange(12) % 4 / 4
    np.testing.assert_allclose(local[:, 0], grid, atol=1e-12)
    np.testing.assert_allclose(local[:, 1], grid + 0.25, atol=1e-12)
    assert len(set(np.round(res.controls["F"], 6))) > 1      # the cycles' clocks differ
    assert res.verify().simulation_defect < 1e-9


def test_blend_input_errors():
    s = _blended_integrator(frequency=True)
    ocp = HorizonOCP(s, cycles=2, controls=["u", "F"], frequency="F")
    with pytest.raises(InputError, match="blend_start"):
        ocp.blend("u", "u_prev")
    ocp = HorizonOCP(s, cycles=2, controls=["u", "F"], frequency="F", blend_start="t_start")
    with pytest.raises(InputError, match="frequency"):
        ocp.blend("F", "u_prev")
    with pytest.raises(InputError, match="control"):
        ocp.blend("u", "F")
    with pytest.raises(InputError, match="not a control"):
        ocp.blend("u_prev", "t_start")
    with pytest.raises(InputError, match="is a control"):
        HorizonOCP(s, cycles=2, controls=["u"], blend_start="u")
    seg = HorizonOCP(s, cycles=2, controls=["u"], per_segment=True, blend_start="t_start")
    with pytest.raises(InputError, match="per segment"):
        seg.blend("u", "u_prev")


def test_per_cycle_quadrature_of_a_single_cycle():
    """One unit cycle of ẋ = u from 0 to 1, least ∫u² dt: u = 1, its per-cycle effort [1]."""
    x, t, u = ca.SX.sym("x"), ca.SX.sym("t"), ca.SX.sym("u")
    s = PeriodicSystem(x=x, ode=u, t=t, p=u, p_values=[0.0], period=1.0, param_names=["u"])
    ocp = HorizonOCP(s, cycles=1, controls=["u"], segments=4)
    ocp.start_at([0.0])
    ocp.end_in_box([1.0], [1.0])
    ocp.minimize(ocp.quadrature("effort", ocp.p_symbol("u") ** 2))
    ocp.quadrature("cycle_effort", ocp.p_symbol("u") ** 2, per_cycle=True)
    res = ocp.solve(raise_on_failure=True)
    assert set(res.quadratures) == {"effort"}
    np.testing.assert_allclose(res.cycle_quadratures["cycle_effort"], [1.0], atol=1e-8)


def test_progress_reports_every_ipopt_iteration(oscillator_solution):
    """progress=: the NLP's size, one message per IPOPT iteration (0 the starting point) and
    the status; the same solution as a quiet solve. An exception of the callable stops
    IPOPT and comes out of solve()."""
    ocp, quiet, _, _ = oscillator_solution
    msgs = []
    res = ocp.solve(progress=msgs.append)
    assert res.iterations == quiet.iterations
    np.testing.assert_array_equal(res.nodes, quiet.nodes)
    its = [m for m in msgs if m.stage == "ipopt"]
    assert [m.done for m in its] == list(range(res.iterations + 1))
    assert str(its[0]).startswith("IPOPT iteration 0: objective ")
    assert msgs[0].stage == "build" and "variables" in msgs[0] and "constraints" in msgs[0]
    assert msgs[-1].stage == "solved"
    assert str(msgs[-1]).startswith(f"IPOPT {res.status} in {res.iterations} iterations")

    class Stop(Exception):
        pass

    def give_up(m):
        if m.stage == "ipopt" and m.done == 1:
            raise Stop

    with pytest.raises(Stop):
        ocp.solve(progress=give_up)
