"""Quasi-steady section aerodynamics (Wang; Andersen, Pesavento & Wang 2005; Berman & Wang 2007).

One thin flat plate section of chord c, per unit span, in its own frame: chord axis e_c (towards
the leading edge) and normal e_n (e_c turned 90° nose-down, i.e. "down" for a level plate). The
section's reference point is its quarter chord. It moves through still air with velocity
components u (along e_c) and w (along e_n) at the quarter chord and turns nose-up at ω_s about
its span axis; the mid-chord and three-quarter-chord points then have the normal velocities
w_½ = w + ¼cω_s and w_¾ = w + ½cω_s. All functions work element-wise on CasADi SX/DM columns
(one entry per strip) and on floats.

Forces per unit span (components along e_c, e_n) and moment about the quarter chord (nose-up),
split as Theodorsen splits them into circulatory and non-circulatory (apparent-mass) loads:

* circulation Γ = C_T c u w/|V| + ½ C_R c² ω_s (full chord c); with C_R = C_T (the problem
  file's ``rotational_lift = "three_quarter_chord"``) this is C_T c u w_¾/|V| at small angles,
  Theodorsen's three-quarter-chord rule for any lift slope 2 C_T;
  circulatory force F_c = ρΓw, F_n = −ρΓu (perpendicular to the velocity), **at the quarter
  chord** (the flat plate's aerodynamic centre);
* drag −½ρc C_D(α)|V|(u, w), C_D(α) = C_D(0) cos²α + C_D(π/2) sin²α, written
  (C_D(0)u² + C_D(π/2)w²)/|V|² so that no angle is needed, **at the mid-chord**: at high angles
  it is the separated plate's normal force, which acts near the mid-chord;
* apparent mass (thin plate, m22 = k πρc²/4, I_a = k πρc⁴/128 about the mid-chord, k the
  ``added_mass_factor``): the fluid impulse m22 w_½ e_n of the mid-chord. Its rate gives
  F_n += −m22 ẇ_½ at the **mid-chord** and F_c += −m22 w_½ ω_s (e_n turns with the section,
  ė_n = ω_s e_c); the moment about the mid-chord is −(πρc³/16) k u ω_s − I_a ω̇_s
  (Theodorsen's non-circulatory moment: the apparent camber of the pitching plate and the added
  inertia). ẇ_½ and ω̇_s are *total* time derivatives: for a wing on a moving body they contain
  the body accelerations U̇, Ẇ, Q̇ (see :mod:`.vehicle`).

In the small-disturbance limit with C_T = C_R = π and C_D = 0 these are Theodorsen's (1935) loads
with C(k) = 1 (quasi-steady) for plunge and pitch about any pivot, term by term (a test checks
the lift and the moment to 1e-10); with C_T ≠ π the circulatory loads scale with the lift slope
2 C_T and the apparent-mass loads, which are potential flow, do not. The steady centre of
pressure is x_cp/c = ¼ + ⅛ C_D(α)/(C_T cos²α + ½ C_D(α)) from the leading edge: the quarter
chord at small angles, moving aft towards the mid-chord as α → 90°, as flat plates do.

|V| is regularised, |V|_ε = √(u² + w² + ε²), so the forces are smooth at V = 0 (hovering strips,
the wing root); the relative error in steady translation is ε²/(2V²).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca

__all__ = ["Coefficients", "SectionLoads", "added_mass", "apparent_mass_loads",
           "helmbold_lift_slope", "quasi_steady_circulation", "section_forces",
           "section_velocity", "to_body"]

Num = Any  # float, casadi.DM or casadi.SX (element-wise)


@dataclass(frozen=True)
class Coefficients:
    """Section coefficients: translational C_T, rotational C_R, drag C_D(0), C_D(π/2).

    Values may be floats or SX parameters. Steady translation at angle of attack α gives
    C_L = C_T sin 2α and C_D(α) = C_D0 cos²α + C_D90 sin²α.
    """

    C_T: Num
    C_R: Num
    C_D0: Num
    C_D90: Num


@dataclass(frozen=True, eq=False)
class SectionLoads:
    """Loads per unit span on one section, in the section frame.

    ``F_c``, ``F_n`` [N/m]: totals along the chord axis e_c and the normal e_n; ``M`` [N]:
    moment about the quarter chord, nose-up about the span axis. The parts: circulatory
    (``circ_c``, ``circ_n``, at the quarter chord), drag (``drag_c``, ``drag_n``, at the
    mid-chord), apparent mass (``am_c``, ``am_n`` at the mid-chord, and ``am_M`` =
    −(πρc³/16) k u ω_s − I_a ω̇_s, Theodorsen's non-circulatory moment about the mid-chord);
    ``lever_M`` the moment about the quarter chord of the mid-chord forces (drag and apparent
    mass, M = lever_M + am_M). ``gamma`` [m²/s] the circulation, ``speed`` [m/s] the
    regularised |V|.
    """

    F_c: Num
    F_n: Num
    M: Num
    circ_c: Num
    circ_n: Num
    drag_c: Num
    drag_n: Num
    am_c: Num
    am_n: Num
    am_M: Num
    lever_M: Num
    gamma: Num
    speed: Num


def added_mass(chord: Num, rho: Num, factor: Num = 1.0) -> tuple[Num, Num]:
    """Thin-plate added mass per span m22 = k πρc²/4 [kg/m] and inertia I_a = k πρc⁴/128
    [kg m] about the mid-chord.

    Parameters
    ----------
    chord : float or SX
        Section chord c [m].
    rho : float or SX
        Air density ρ [kg/m³].
    factor : float or SX
        The factor k (1 for the thin plate).

    Returns
    -------
    m22, I_a : float or SX
    """
    m22 = factor * ca.pi * rho * chord**2 / 4.0
    i_a = factor * ca.pi * rho * chord**4 / 128.0
    return m22, i_a


def apparent_mass_loads(u: Num, w: Num, omega_s: Num, w_half_dot: Num, omega_s_dot: Num, *,
                        chord: Num, rho: Num, factor: Num = 1.0) -> tuple[Num, Num, Num, Num]:
    """Theodorsen's non-circulatory (apparent-mass) loads on a thin plate, per unit span.

    Parameters
    ----------
    u, w : float or SX
        Quarter-chord velocity along e_c and e_n [m/s].
    omega_s : float or SX
        Nose-up pitch rate [rad/s].
    w_half_dot, omega_s_dot : float or SX
        Total time derivatives of the mid-chord normal velocity w + ¼cω_s [m/s²] and of ω_s
        [rad/s²].
    chord, rho, factor : float or SX
        Chord [m], air density [kg/m³], the added-mass factor k.

    Returns
    -------
    F_c, F_n : float or SX
        −m22 w_½ ω_s and −m22 ẇ_½ [N/m]; F_n acts at the mid-chord.
    M_mid : float or SX
        Moment about the mid-chord, −(πρc³/16) k u ω_s − I_a ω̇_s [N].
    lever : float or SX
        The moment of F_n about the quarter chord, ¼c F_n [N].
    """
    m22, i_a = added_mass(chord, rho, factor)
    w_half = w + 0.25 * chord * omega_s
    f_n = -m22 * w_half_dot
    f_c = -m22 * w_half * omega_s
    m_mid = -(ca.pi / 16.0) * factor * rho * chord**3 * u * omega_s - i_a * omega_s_dot
    return f_c, f_n, m_mid, 0.25 * chord * f_n


def section_forces(u: Num, w: Num, omega_s: Num, w_half_dot: Num, omega_s_dot: Num, *,
                   chord: Num, rho: Num, coefficients: Coefficients, added_mass_factor: Num = 1.0,
                   V_eps: Num = 1e-3, circulation: Num | None = None) -> SectionLoads:
    """Quasi-steady loads per unit span on a flat-plate section (module docstring).

    Parameters
    ----------
    u, w : float or SX
        Quarter-chord velocity through still air along e_c (forward) and e_n (down for a level
        plate) [m/s]. The angle of attack is atan2(w, u).
    omega_s : float or SX
        Section pitch rate, nose-up [rad/s].
    w_half_dot, omega_s_dot : float or SX
        Total time derivatives of the mid-chord normal velocity w + ¼cω_s [m/s²] and of ω_s
        [rad/s²] (apparent mass).
    chord : float or SX
        Full chord c [m].
    rho : float or SX
        Air density [kg/m³].
    coefficients : Coefficients
        C_T, C_R, C_D0, C_D90.
    added_mass_factor : float or SX
        Scales the apparent-mass loads (1: thin plate, 0: none).
    V_eps : float or SX
        Regularisation speed ε [m/s] in |V| = √(u² + w² + ε²).
    circulation : float or SX, optional
        Replaces the quasi-steady circulation Γ [m²/s] (:func:`quasi_steady_circulation`):
        the lagged circulation of the unsteady model (:mod:`.unsteady`).
    """
    co = coefficients
    v2 = u**2 + w**2 + V_eps**2
    speed = ca.sqrt(v2)
    gamma = (quasi_steady_circulation(u, w, omega_s, speed, chord=chord, coefficients=co)
             if circulation is None else circulation)
    circ_c = rho * gamma * w
    circ_n = -rho * gamma * u
    # ½ρc C_D(α)|V| (u, w) with cos²α = u²/|V|², sin²α = w²/|V|²: no atan2, smooth at V = 0.
    drag_scale = 0.5 * rho * chord * (co.C_D0 * u**2 + co.C_D90 * w**2) / speed
    drag_c = -drag_scale * u
    drag_n = -drag_scale * w
    am_c, am_n, am_M, am_lever = apparent_mass_loads(
        u, w, omega_s, w_half_dot, omega_s_dot, chord=chord, rho=rho, factor=added_mass_factor)
    # The circulatory force acts at the quarter chord; drag and the apparent-mass normal force
    # at the mid-chord, ¼c behind it (a force along e_n there turns the section nose-up).
    lever_M = 0.25 * chord * drag_n + am_lever
    return SectionLoads(
        F_c=circ_c + drag_c + am_c, F_n=circ_n + drag_n + am_n, M=lever_M + am_M,
        circ_c=circ_c, circ_n=circ_n, drag_c=drag_c, drag_n=drag_n,
        am_c=am_c, am_n=am_n, am_M=am_M, lever_M=lever_M, gamma=gamma, speed=speed,
    )


def quasi_steady_circulation(u: Num, w: Num, omega_s: Num, speed: Num, *, chord: Num,
                             coefficients: Coefficients) -> Num:
    """Γ = C_T c u w/|V| + ½ C_R c² ω_s [m²/s], the quasi-steady circulation (full chord c).

    Parameters
    ----------
    u, w : float or SX
        Quarter-chord velocity along e_c and e_n [m/s].
    omega_s : float or SX
        Section pitch rate, nose-up [rad/s].
    speed : float or SX
        The regularised |V| [m/s].
    chord : float or SX
        Chord c [m].
    coefficients : Coefficients
        C_T and C_R are used.
    """
    co = coefficients
    return co.C_T * chord * u * w / speed + 0.5 * co.C_R * chord**2 * omega_s


def helmbold_lift_slope(aspect_ratio: Num, section_slope: Num = 2.0 * ca.pi) -> Num:
    """Helmbold's lift slope of a low-aspect-ratio wing [1/rad] (Helmbold 1942).

    a = a0 A / (√(A² + (a0/π)²) + a0/π). It tends to the section slope a0 for A → ∞ and to
    Jones's slender-wing value πA/2 for A → 0; at the tail's A ≈ 1.9 lifting-line theory
    (a0 A/(A + 2)) overestimates it.

    Parameters
    ----------
    aspect_ratio : float or SX
        A = b²/S (dimensionless).
    section_slope : float or SX
        Section (2-D) lift slope a0 [1/rad]; thin-airfoil theory 2π by default.
    """
    k = section_slope / ca.pi
    return section_slope * aspect_ratio / (ca.sqrt(aspect_ratio**2 + k**2) + k)


def section_velocity(V_x: Num, V_n: Num, theta: Num) -> tuple[Num, Num]:
    """Velocity in the section frame from the chordwise-plane components.

    ``V_x`` is the velocity along body x, ``V_n`` along the wing normal n (down for φ = 0), and
    ``theta`` the section pitch relative to body x (nose-up) [rad]. With
    e_c = cos θ e_x − sin θ n and e_n = sin θ e_x + cos θ n:
    u = V_x cos θ − V_n sin θ, w = V_x sin θ + V_n cos θ.

    Parameters
    ----------
    V_x, V_n : float or SX
        Velocity components along body x and the wing normal [m/s].
    theta : float or SX
        Section pitch θ relative to body x, nose-up [rad].

    Returns
    -------
    u, w : float or SX
        Components along e_c and e_n [m/s].
    """
    c, s = ca.cos(theta), ca.sin(theta)
    return V_x * c - V_n * s, V_x * s + V_n * c


def to_body(F_c: Num, F_n: Num, theta: Num) -> tuple[Num, Num]:
    """Section-frame force to (body-x, wing-normal) components: the inverse rotation of
    :func:`section_velocity`.

    Parameters
    ----------
    F_c, F_n : float or SX
        Force components along e_c and e_n.
    theta : float or SX
        Section pitch θ relative to body x, nose-up [rad].

    Returns
    -------
    F_x, F_nn : float or SX
        Along body x and the wing normal; the body-z part is F_nn cos φ.
    """
    c, s = ca.cos(theta), ca.sin(theta)
    return F_c * c + F_n * s, -F_c * s + F_n * c
