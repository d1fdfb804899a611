import numpy as np
import pytest

from orni_casadi.stability import modal_properties

T_PAPER = 0.21276  # s, flapping period implied by the paper's numbers


def test_modal_table_reproduces_paper_arithmetic():
    # Dietl & Garcia, Sec. IV: μ1 = 1.9782 has doubling time 0.21618 s; μ2 = 0.014836 a time
    # constant 0.0505 s; the complex pair 0.76642 ± 0.36764i has ζ = 0.34.
    m1 = modal_properties(1.9782, T_PAPER)
    assert m1["kind"] == "real-unstable" and m1["doubling_time"] == pytest.approx(0.21618, 1e-4)
    m2 = modal_properties(0.014836, T_PAPER)
    assert m2["time_constant"] == pytest.approx(0.0505, abs=5e-5)
    m3 = modal_properties(0.76642 + 0.36764j, T_PAPER)
    assert m3["kind"] == "complex" and m3["damping_ratio"] == pytest.approx(0.34, abs=0.005)
    lam = np.log(0.76642 + 0.36764j) / T_PAPER
    assert m3["natural_frequency"] == pytest.approx(abs(lam), 1e-12)
    assert m3["settling_time"] == pytest.approx(-4 / lam.real, 1e-12)
    neg = modal_properties(-0.5, 1.0)
    assert neg["kind"] == "negative-real" and neg["time_constant"] == pytest.approx(1 / np.log(2))


# ----------------------------------------------------------------------------- modal quantities
# A linear T-periodic system x' = A x whose monodromy expm(A T) has multipliers chosen here
# (the paper's pattern); the modal quantities are then known in closed form from the
# multipliers alone, independently of the package.
MU_REAL_UNSTABLE, MU_FAST = 1.9782, 0.014836
MU_PAIR = 0.76642 + 0.36764j


def _system_with_multipliers(period: float):
    import casadi as ca
    import scipy.linalg as sla

    import orni_casadi as oc

    lu, lf, lp = np.log(MU_REAL_UNSTABLE), np.log(MU_FAST), np.log(MU_PAIR)
    block = np.zeros((4, 4))
    block[0, 0], block[3, 3] = lu, lf
    block[1:3, 1:3] = [[lp.real, lp.imag], [-lp.imag, lp.real]]
    rng = np.random.default_rng(3)
    v = rng.standard_normal((4, 4)) + 2 * np.eye(4)
    a = v @ block @ np.linalg.inv(v) / period
    x, t = ca.SX.sym("x", 4), ca.SX.sym("t")
    system = oc.PeriodicSystem(x=x, ode=ca.mtimes(ca.DM(a), x) + 0 * t, t=t, period=period,
                               name="linear")
    return system, sla.expm(a * period)


@pytest.fixture(scope="module")
def constructed():
    import orni_casadi as oc

    system, monodromy = _system_with_multipliers(T_PAPER)
    orbit = oc.find_periodic_orbit(system, np.zeros(4), segments=20)
    assert orbit.converged
    return oc.floquet(orbit), monodromy


def test_multipliers_of_a_constructed_monodromy(constructed):
    fl, monodromy = constructed
    want = np.array([MU_REAL_UNSTABLE, MU_PAIR, np.conj(MU_PAIR), MU_FAST])
    np.testing.assert_allclose(fl.multipliers, want, rtol=1e-9)
    np.testing.assert_allclose(fl.log_moduli, np.log(np.abs(want)), rtol=1e-9)
    assert fl.trivial_index is None  # a forced (non-autonomous) system has none
    assert fl.spectral_radius == pytest.approx(MU_REAL_UNSTABLE, rel=1e-9) and not fl.stable
    # Each mode vector is an eigenvector of the monodromy matrix for its multiplier.
    for j, mu in enumerate(fl.multipliers):
        vec = fl.modes[:, j]
        assert np.linalg.norm(monodromy @ vec - mu * vec) < 1e-8 * abs(mu) + 1e-10


def test_modal_quantities_against_hand_formulas(constructed):
    fl, _ = constructed
    T = T_PAPER
    unstable, pair, _, fast = fl.modes_table
    # Real unstable mode: doubling time T ln 2 / ln |mu|.
    assert unstable.kind == "real-unstable"
    assert unstable.doubling_time == pytest.approx(T * np.log(2) / np.log(MU_REAL_UNSTABLE),
                                                   rel=1e-9)
    assert unstable.time_constant is None
    # Fast real mode: time constant -T / ln |mu|.
    assert fast.kind == "real-stable"
    assert fast.time_constant == pytest.approx(-T / np.log(MU_FAST), rel=1e-9)
    assert fast.doubling_time is None
    # Complex pair: lambda = (ln r + i theta)/T, w_n = |lambda|, zeta = -ln r / |ln mu|,
    # settling time 4/(zeta w_n) = -4 T / ln r.
    r, theta = abs(MU_PAIR), np.angle(MU_PAIR)
    assert pair.kind == "complex"
    assert pair.natural_frequency == pytest.approx(np.hypot(np.log(r), theta) / T, rel=1e-9)
    assert pair.damping_ratio == pytest.approx(-np.log(r) / np.hypot(np.log(r), theta),
                                               rel=1e-9)
    assert pair.settling_time == pytest.approx(-4 * T / np.log(r), rel=1e-9)
    # The paper's rounded values follow (Sec. IV: 0.21618 s, 0.0505 s, zeta 0.34, 2.16 rad/s
    # from 0.34 and the pair's modulus, 5.42 s): the hand formulas read them correctly.
    assert unstable.doubling_time == pytest.approx(0.21618, abs=5e-5)
    assert fast.time_constant == pytest.approx(0.0505, abs=5e-5)
    assert pair.damping_ratio == pytest.approx(0.34, abs=5e-3)
    # Exponents are ln(mu)/T.
    np.testing.assert_allclose(fl.exponents, np.log(fl.multipliers.astype(complex)) / T,
                               rtol=1e-9)


def test_trivial_multiplier_of_an_autonomous_orbit(vdp):
    import orni_casadi as oc

    orbit = oc.find_periodic_orbit(vdp, [2.0, 0.0], period=2 * np.pi, segments=20)
    fl = oc.floquet(orbit)
    j = fl.trivial_index
    assert j is not None and fl.modes_table[j].kind == "trivial"
    assert abs(fl.multipliers[j] - 1) < 1e-8 and fl.trivial_error < 1e-8
    assert fl.modes_table[j].time_constant is None and fl.modes_table[j].doubling_time is None
    # Its mode is the flow direction f(x0); the other multiplier is exp(∫ div f dt) (2-D:
    # the product of the multipliers is det M).
    f0 = np.asarray(vdp.rhs(orbit.times[0], orbit.x0)).ravel()
    v = np.real(fl.modes[:, j])
    assert abs(abs(v @ f0) / (np.linalg.norm(v) * np.linalg.norm(f0)) - 1) < 1e-8
    assert np.prod(fl.multipliers).real == pytest.approx(np.linalg.det(orbit.monodromy),
                                                         rel=1e-9)
