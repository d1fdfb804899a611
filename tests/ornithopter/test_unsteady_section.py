"""The unsteady section (wake lag, dynamic stall) against references outside the code.

* Theodorsen (1935): the thin airfoil's harmonic lift and moment with
  C(k) = H₁⁽²⁾(k)/(H₁⁽²⁾(k) + iH₀⁽²⁾(k)) from scipy's Hankel functions. Jones' two-state
  approximation is within 2.4 % of it over 0.05 ≤ k ≤ 1.5 (measured here: 2.37 % in lift,
  2.40 % in moment, at k ≈ 0.56; R. T. Jones 1940 and the literature quote "about 2 %").
* Wagner (1925): the indicial lift from the inverse Fourier transform of C(k),
  φ(s) = (2/π)∫₀^∞ F(k)/k sin(ks) dk, and Garrick's (s + 2)/(s + 4).
* Goman & Khrabrov (1994): static lift recovered at a vanishing pitch rate; the delayed-stall
  hysteresis loop at k = 0.1.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import quad
from scipy.special import hankel2

from orni_casadi.ornithopter.model.unsteady import (
    JONES,
    StallLag,
    section_model,
    section_state_space,
)
from orni_casadi.ornithopter.unsteady import section_frequency_response

K = np.geomspace(0.05, 1.5, 60)


def theodorsen_C(k):
    h1, h0 = hankel2(1, k), hankel2(0, k)
    return h1 / (h1 + 1j * h0)


def theodorsen_loads(k, plunge, pitch, pivot, C=theodorsen_C):
    """Theodorsen's C_L, C_M (about the pivot) for h = plunge·b e^(iωt), α = pitch e^(iωt)."""
    a = 2.0 * pivot - 1.0  # semichords aft of the mid-chord
    iw = 1j * k  # b = U = ρ = 1
    hd, hdd = iw * plunge, iw**2 * plunge
    ad, add = iw * pitch, iw**2 * pitch
    w34 = hd + pitch + (0.5 - a) * ad
    Ck = C(k)
    lift = math.pi * (hdd + ad - a * add) + 2 * math.pi * Ck * w34
    moment = (math.pi * (a * hdd - (0.5 - a) * ad - (1 / 8 + a**2) * add)
              + 2 * math.pi * (a + 0.5) * Ck * w34)
    return lift / 1.0, moment / 2.0  # ½ρU²c = 1, ½ρU²c² = 2


def test_jones_lift_deficiency_against_theodorsen():
    C = theodorsen_C(K)
    err = np.abs(JONES.lift_deficiency(K) - C) / np.abs(C)
    assert err.max() < 0.024
    assert abs(abs(theodorsen_C(0.36)) - 0.661) < 1e-3  # the issue's |C(0.36)|


MOTIONS = {"plunge": (1.0, 0.0), "pitch": (0.0, 0.1), "both": (0.5, 0.05j)}


@pytest.mark.parametrize("pivot", [0.0, 0.25, 0.5, 0.75, 1.0])
@pytest.mark.parametrize("motion", sorted(MOTIONS))
def test_harmonic_loads_against_theodorsen(pivot, motion):
    h, al = MOTIONS[motion]
    cl, cm = section_frequency_response(K, plunge=h, pitch=al, pivot=pivot)
    lref, mref = theodorsen_loads(K, h, al, pivot)
    # Within Jones' documented error of Theodorsen …
    assert np.max(np.abs(cl - lref) / np.abs(lref)) < 0.025
    if np.all(np.abs(mref) > 1e-9):
        assert np.max(np.abs(cm - mref) / np.abs(mref)) < 0.025
    # … and exactly Theodorsen's form with Jones' C(k): the section is C_J(k) times the
    # quasi-steady circulation, the apparent mass untouched.
    lj, mj = theodorsen_loads(K, h, al, pivot, C=JONES.lift_deficiency)
    np.testing.assert_allclose(cl, lj, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(cm, mj, rtol=1e-12, atol=1e-12)


def test_quasi_steady_limit():
    # The quasi-steady section is Theodorsen's with C = 1; the lagged one tends to it as k → 0.
    for pivot in (0.0, 0.25, 0.6):
        cl, cm = section_frequency_response(K, plunge=0.3, pitch=0.1, pivot=pivot,
                                            model="quasi-steady")
        lq, mq = theodorsen_loads(K, 0.3, 0.1, pivot, C=lambda k: 1.0)
        np.testing.assert_allclose(cl, lq, rtol=1e-12)
        np.testing.assert_allclose(cm, mq, rtol=1e-12, atol=1e-13)
        k = np.array([1e-5])
        cl0, _ = section_frequency_response(k, pitch=0.1, pivot=pivot)
        clq, _ = section_frequency_response(k, pitch=0.1, pivot=pivot, model="quasi-steady")
        assert abs(cl0[0] - clq[0]) < 1e-3 * abs(clq[0])
        assert abs(cl0[0] - 2 * math.pi * 0.1) < 1e-3  # the static lift slope 2π


def test_lift_slope_scales_the_circulatory_part_only():
    k = np.array([0.36])
    c1, _ = section_frequency_response(k, pitch=0.1, pivot=0.25, lift_slope=2 * math.pi)
    c2, _ = section_frequency_response(k, pitch=0.1, pivot=0.25, lift_slope=4.6)
    am = math.pi * (1j * 0.36 * 0.1 - (-0.5) * (1j * 0.36) ** 2 * 0.1)  # apparent mass
    np.testing.assert_allclose(c2 - am, (c1 - am) * 4.6 / (2 * math.pi), rtol=1e-12)


def _wagner_numerical(s: float) -> float:
    """φ(s) = (2/π)∫₀^∞ F(k)/k sin(ks) dk (Wagner from Theodorsen, inverse Fourier)."""
    head, _ = quad(lambda k: theodorsen_C(k).real * s * np.sinc(k * s / np.pi), 0.0, 1.0,
                   limit=200)
    tail, _ = quad(lambda k: theodorsen_C(k).real / k, 1.0, np.inf, weight="sin", wvar=s,
                   limlst=100)
    return 2.0 / math.pi * (head + tail)


def test_indicial_lift_against_jones_and_wagner():
    # A step of pitch at t = 0 (α̇ = α̈ = 0 after it): the section's circulatory lift over
    # 2πα is the model's indicial function; it is Jones' exponential exactly, and Wagner's
    # (numerical inverse transform of C(k)) within 0.7 % of the final lift (Garrick's
    # approximation within 2.1 %).
    from scipy.linalg import expm

    ss = section_state_space(pivot=0.25)
    alpha = 0.01
    m = np.array([0.0, 0.0, alpha, 0.0, 0.0])
    s = np.array([0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 50.0])
    n = ss.A.shape[0]
    # z(s) = A⁻¹(e^(As) − I) B m from z(0) = 0
    zs = np.array([np.linalg.solve(ss.A, (expm(ss.A * si) - np.eye(n)) @ ss.B @ m) for si in s])
    phi_model = (zs @ ss.C[0] + ss.D[0] @ m) / (2 * math.pi * alpha)
    np.testing.assert_allclose(phi_model, JONES.phi(s), rtol=1e-10)
    wagner = np.array([_wagner_numerical(si) for si in s])
    assert abs(_wagner_numerical(1e-3) - 0.5) < 1e-2  # φ(0+) = ½
    assert np.max(np.abs(phi_model - wagner)) < 0.007
    garrick = (s + 2) / (s + 4)
    assert np.max(np.abs(wagner - garrick)) < 0.021


STALL = StallLag(stall_angle=math.radians(15.0), stall_width=math.radians(2.0), tau1=3.0,
                 tau2=1.0)


def _pitching(k: float, mean_deg: float, amp_deg: float, periods: int = 3, steps: int = 400):
    """(α, α̇, C_L) over the last period of a section pitching about its quarter chord
    (the nonlinear section with wake lag and stall; RK4 in the units U = b = 1)."""
    f = section_model(pivot=0.25, lift_slope=2 * math.pi, stall=STALL)
    am, aa = math.radians(mean_deg), math.radians(amp_deg)
    t, z = ca.SX.sym("t"), ca.SX.sym("z", 3)

    def motion(t):
        return ca.vertcat(0.0, 0.0, am + aa * ca.sin(k * t), aa * k * ca.cos(k * t),
                          -aa * k**2 * ca.sin(k * t))

    dt = 2 * math.pi / k / steps
    k1 = f(z, motion(t))[0]
    k2 = f(z + 0.5 * dt * k1, motion(t + 0.5 * dt))[0]
    k3 = f(z + 0.5 * dt * k2, motion(t + 0.5 * dt))[0]
    k4 = f(z + dt * k3, motion(t + dt))[0]
    z1 = z + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    mo = motion(t + dt)
    step = ca.Function("pitching_step", [z, t], [z1, ca.vertcat(mo[2], mo[3], f(z1, mo)[1])])
    run = step.mapaccum(periods * steps)
    # Start on the static values (wake at Γ_qs = C_T c sin α cos α, x = x0(α)).
    g0 = math.pi * math.sin(2 * am)
    z0 = [g0, g0, _static_cl(am) / (math.pi * math.sin(2 * am))]
    _, out = run(z0, dt * np.arange(periods * steps)[None, :])
    return np.asarray(out).T[-steps:]


def _static_cl(alpha):
    x0 = 0.5 * (np.tanh((STALL.stall_angle - alpha) / STALL.stall_width)
                + np.tanh((STALL.stall_angle + alpha) / STALL.stall_width))
    return x0 * math.pi * np.sin(2 * alpha)  # C_T sin 2α, C_T = π


def test_static_lift_recovered_at_vanishing_pitch_rate():
    run = _pitching(k=2e-4, mean_deg=15.0, amp_deg=10.0, periods=1, steps=40000)
    np.testing.assert_allclose(run[:, 2], _static_cl(run[:, 0]), atol=2e-2)


def test_delayed_stall_hysteresis_at_k_0_1():
    run = _pitching(k=0.1, mean_deg=15.0, amp_deg=10.0)
    up, down = run[run[:, 1] > 0], run[run[:, 1] < 0]
    for a_deg in (17.0, 20.0, 23.0):  # above the static stall angle
        a = math.radians(a_deg)
        iu, idn = np.argsort(up[:, 0]), np.argsort(down[:, 0])
        cl_up = np.interp(a, up[iu, 0], up[iu, 2])
        cl_down = np.interp(a, down[idn, 0], down[idn, 2])
        assert cl_up > cl_down + 0.1, (a_deg, cl_up, cl_down)
    assert run[:, 2].max() > _static_cl(np.radians(np.linspace(0, 25, 200))).max() + 0.1
