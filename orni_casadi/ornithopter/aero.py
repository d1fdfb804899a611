"""Quasi-steady section aerodynamics (Wang; Andersen, Pesavento & Wang 2005; Berman & Wang 2007).

One thin flat plate section of chord c, per unit span, in its own frame: chord axis e_c (towards
the leading edge) and normal e_n (e_c turned 90° nose-down, i.e. "down" for a level plate). The
section's reference point is its quarter chord. It moves through still air with velocity
components u (along e_c) and w (along e_n) and turns nose-up at ω_s about its span axis. All
functions work element-wise on CasADi SX/DM columns (one entry per strip) and on floats.

Forces per unit span (components along e_c, e_n) and moment about the reference point (nose-up):

* circulation Γ = C_T c u w/|V| + ½ C_R c² ω_s (full chord c);
  circulatory force F_c = ρΓw, F_n = −ρΓu (perpendicular to the velocity);
* drag −½ρc C_D(α)|V|(u, w), C_D(α) = C_D(0) cos²α + C_D(π/2) sin²α, written
  (C_D(0)u² + C_D(π/2)w²)/|V|² so that no angle is needed;
* added mass (thin plate, m11 = 0, m22 = k_am πρc²/4, I_a = k_am πρc⁴/128, k_am the
  ``added_mass_factor``): the fluid impulse of the section is m22 w e_n. The force on the plate is
  minus its inertial rate of change, −m22 ẇ e_n − m22 w ė_n, and e_n turns with the section,
  ė_n = ω_s e_c (e_c, e_n, span axis: ė_c = −ω_s e_n, ė_n = +ω_s e_c for nose-up ω_s). Hence
  F_n += −m22 ẇ and F_c += −m22 w ω_s. The moment is −d/dt(I_a ω_s) − (v × impulse): with
  v = u e_c + w e_n and e_c × e_n = −(span axis), M += m22 u w (Munk, nose-up for u, w > 0, i.e.
  destabilising) − I_a ω̇_s. Here ẇ and ω̇_s are *total* time derivatives: for a wing on a moving
  body they contain the body accelerations U̇, Ẇ, Q̇ (see :mod:`.vehicle`).

|V| is regularised, |V|_ε = √(u² + w² + ε²), so the forces are smooth at V = 0 (hovering strips,
the wing root); the relative error in steady translation is ε²/(2V²).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca

__all__ = ["Coefficients", "SectionLoads", "added_mass", "section_forces", "section_velocity",
           "to_body"]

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
    (``circ_c``, ``circ_n``), drag (``drag_c``, ``drag_n``), added mass (``am_c``, ``am_n``,
    ``am_M``). ``gamma`` [m²/s] the circulation, ``speed`` [m/s] the regularised |V|.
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


def section_forces(u: Num, w: Num, omega_s: Num, w_dot: Num, omega_s_dot: Num, *, chord: Num,
                   rho: Num, coefficients: Coefficients, added_mass_factor: Num = 1.0,
                   V_eps: Num = 1e-3) -> SectionLoads:
    """Quasi-steady loads per unit span on a flat-plate section (module docstring).

    Parameters
    ----------
    u, w : float or SX
        Section velocity through still air along e_c (forward) and e_n (down for a level
        plate) [m/s]. The angle of attack is atan2(w, u).
    omega_s : float or SX
        Section pitch rate, nose-up [rad/s].
    w_dot, omega_s_dot : float or SX
        Total time derivatives of w [m/s²] and ω_s [rad/s²] (added mass).
    chord : float or SX
        Full chord c [m].
    rho : float or SX
        Air density [kg/m³].
    coefficients : Coefficients
        C_T, C_R, C_D0, C_D90.
    added_mass_factor : float or SX
        Scales m22 and I_a (1: thin plate, 0: no added mass).
    V_eps : float or SX
        Regularisation speed ε [m/s] in |V| = √(u² + w² + ε²).
    """
    co = coefficients
    v2 = u**2 + w**2 + V_eps**2
    speed = ca.sqrt(v2)
    gamma = co.C_T * chord * u * w / speed + 0.5 * co.C_R * chord**2 * omega_s
    circ_c = rho * gamma * w
    circ_n = -rho * gamma * u
    # ½ρc C_D(α)|V| (u, w) with cos²α = u²/|V|², sin²α = w²/|V|²: no atan2, smooth at V = 0.
    drag_scale = 0.5 * rho * chord * (co.C_D0 * u**2 + co.C_D90 * w**2) / speed
    drag_c = -drag_scale * u
    drag_n = -drag_scale * w
    m22, i_a = added_mass(chord, rho, added_mass_factor)
    am_c = -m22 * w * omega_s
    am_n = -m22 * w_dot
    am_M = m22 * u * w - i_a * omega_s_dot
    return SectionLoads(
        F_c=circ_c + drag_c + am_c, F_n=circ_n + drag_n + am_n, M=am_M,
        circ_c=circ_c, circ_n=circ_n, drag_c=drag_c, drag_n=drag_n,
        am_c=am_c, am_n=am_n, am_M=am_M, gamma=gamma, speed=speed,
    )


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
