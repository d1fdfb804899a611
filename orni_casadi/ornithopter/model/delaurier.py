"""DeLaurier's modified strip theory (DeLaurier 1993), per section, in CasADi.

Source: J. D. DeLaurier, "An aerodynamic model for flapping-wing flight", The Aeronautical
Journal 97(964):125–130, 1993. The Jones-modified Theodorsen function uses Scherer's fit as quoted
there. The formulas are rewritten here for a section of the vehicle (:mod:`.vehicle`), with the
same frame and interface as the Wang model (:mod:`.aero`).

Frame and signs (the same as :mod:`.aero`)
------------------------------------------
The section has chord c, a chord axis e_c towards the leading edge and a normal e_n (e_c turned
90° nose-down, "down" for a level plate). Its reference point is the quarter chord, which is the
twist axis of the vehicle. u and w are the components of the section's velocity through still
air along e_c and e_n. A positive w means the air meets the plate from below, so it raises the
angle of attack. ω_s is the section's nose-up pitch rate. The loads are returned like
:class:`~.aero.SectionLoads`: ``F_c`` along e_c, ``F_n`` along e_n (per unit span) and ``M``
about the quarter chord, nose-up. DeLaurier's normal force N is positive "up", along −e_n, so
F_n = −N. His chordwise force F_x is positive forward, so F_c = F_x.

DeLaurier pitches the section about its leading edge (his 0.75cθ̇, ½cθ̇ terms). The vehicle
twists it about the quarter chord. Every term of the theory is a normal velocity at a chord
station, and those do not depend on the pivot. With a pivot at c/4, the station ξ behind the
quarter chord moves at w + ξω_s. Hence:

* 3/4 chord: w + ½cω_s (DeLaurier's ḣcos(θ − θ_a) + 0.75cθ̇ + Uθ);
* mid-chord: w + ¼cω_s (his V_n, and the apparent-mass acceleration Uα̇ − ¼cθ̈);
* leading edge: the 3/4-chord value − ¾cω_s (his stall criterion).

Angles (all rad; small-angle ratios of normal velocity to forward speed, as in the theory)
------------------------------------------------------------------------------------------
* U_s = √(V_x² + ε²): the forward speed of the strip. V_x is its velocity along body x, which
  is the flapping axis; ε = ``V_eps`` regularises U_s → 0. This is DeLaurier's flight speed U.
* α_ref = w_ref/U_s: the steady reference angle at the 3/4 chord, DeLaurier's θ̄. w_ref is the
  3/4-chord normal velocity the section would have without its prescribed motion relative to
  the body, i.e. at its mean twist, with no flapping rate and no twist rate. The caller
  supplies it (see :mod:`.vehicle`).
* α_rel = (w + ½cω_s − w_ref)/U_s: DeLaurier's relative angle α, caused by the flapping and
  twisting motion. Its rate ``alpha_rel_dot`` is taken along the prescribed motion with the
  flight state frozen, which is DeLaurier's α̇ at constant U.
* α_e = AR/(2 + AR)[F′α_rel + (c/2U_s)(G′/k)α̇_rel + α_ref] − 2α0/(2 + AR): DeLaurier's
  α′ + θ̄, the effective 3/4-chord angle. The term −2α0/(2 + AR) together with the factor
  AR/(2 + AR) on α_ref is his downwash w0/U = 2(α0 + θ̄)/(2 + AR).
* α_LE = α_e − ¾cω_s/U_s: the flow angle at the leading edge (the stall criterion).

Per unit span, attached flow
----------------------------
* Reduced frequency k = cω/(2U_s), with ω = 2πf the flapping frequency.
* Jones-modified Theodorsen function (Scherer's fit): C1 = 0.5AR/(2.32 + AR),
  C2 = 0.181 + 0.772/AR, F′ = 1 − C1k²/(k² + C2²), G′ = −C1C2k/(k² + C2²). The code uses
  G′/k = −C1C2/(k² + C2²), which stays finite as k → 0.
* Circulatory normal force N_c = ½ρU_sV c · 2π(α_e + α0), where
  V = √(u² + (U_sα_e − ½cω_s)² + ε²) is the flow speed at the quarter chord.
* Apparent-mass normal force N_a = k_am (ρπc²/4) ẇ_½. Here ẇ_½ is the total time derivative of
  the mid-chord normal velocity w + ¼cω_s, so it contains the body accelerations (M(x,t)ẋ = F).
* Leading-edge suction T_s = η_s 2π(α_e − ¼cω_s/U_s)² · ½ρU_sV c.
* Camber "drag" D_camber = −2πα0 α_e · ½ρU_sV c.
* Friction drag D_f = C_df ½ρ u|u|_ε c. For u > 0 this is DeLaurier's C_df ½ρV_x²c; this form
  keeps the sign of u, and |u|_ε = √(u² + ε²).
* Chordwise force F_x = T_s − D_camber − D_f.
* Moment about the quarter chord, nose-up: M = C_mac ½ρU_sV c² + M_a − ¼c N_a. The apparent-mass
  moment about the mid-chord is M_a = −k_am[(ρπc³/16)U_sω_s + (ρπc⁴/128)ω̇_s] (DeLaurier's dM_a,
  which is Theodorsen's non-circulatory moment). N_a acts at the mid-chord and N_c at the
  quarter chord.

Separated flow (|α_LE| above the stall angle)
---------------------------------------------
* N = C_dcf ½ρV̂ V_n c + ½N_a, with V_n = w + ¼cω_s and V̂ = √(u² + V_n² + ε²).
* F_x = 0.
* M = −¼c N: the force acts at the mid-chord, and M_ac and M_a are dropped, as in DeLaurier's
  separated-flow power.

DeLaurier states the criterion for positive angles. The vehicle's section is a flat plate, so the
same limit is applied to −α_LE as well.

Stall switch
------------
The attached weight is a ∈ [0, 1], and the loads are a·attached + (1 − a)·separated.

* ``"sharp"``: a = 1 if |α_LE| ≤ α_stall, otherwise 0 (``casadi.if_else``). This is DeLaurier's
  switch, for simulation.
* ``"smooth"`` (the default, for Newton and IPOPT):
  a = ½[tanh((α_stall − α_LE)/Δ) + tanh((α_stall + α_LE)/Δ)]. Δ = ``blend_width`` is the
  half-width of the transition: a goes from 0.88 to 0.12 as α_LE goes from α_stall − Δ to
  α_stall + Δ. The weight is C^∞ and tends to the sharp switch as Δ → 0.

The numbers in the formulas (2π, ρπc²/4, 1/16, 1/128, ½, ¼, ¾, and Scherer's 0.5, 2.32, 0.181,
0.772) belong to the theory. The constants a user would change (α0, η_s, α_stall, C_dcf, C_df,
C_mac, Δ) are inputs, so they can be CasADi parameters.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca

__all__ = ["STALL_MODES", "DeLaurierConstants", "DeLaurierLoads", "attached_weight",
           "delaurier_section_forces", "jones_theodorsen", "strip_angles"]

Num = Any  # float, casadi.DM or casadi.SX (element-wise)

#: Stall-switch options: the sharp switch (``if_else``) and the smooth tanh blend.
STALL_MODES = ("smooth", "sharp")


@dataclass(frozen=True)
class DeLaurierConstants:
    """Section constants of DeLaurier's model; floats or SX parameters.

    Attributes
    ----------
    alpha0 : float or SX
        Zero-lift angle of the section (camber) [rad]; C_n = 2π(α_e + α0).
    eta_s : float or SX
        Leading-edge suction efficiency [-] (DeLaurier 1993: 0.98).
    stall_angle : float or SX
        Stall angle of the leading-edge flow angle α_LE [rad] (13° is the usual value with this
        model; 20° is also quoted, so the value is an input).
    C_dcf : float or SX
        Cross-flow drag coefficient of the separated section [-] (DeLaurier 1993, after
        Hoerner: 1.98).
    C_df : float or SX
        Chordwise friction-drag coefficient [-] (DeLaurier 1993: 0.89/(log₁₀ Re)^2.58).
    C_mac : float or SX
        Section moment coefficient about the aerodynamic centre, nose-up positive [-].
    blend_width : float or SX
        Half-width Δ of the smooth stall blend [rad]; not used by the sharp switch.
    """

    alpha0: Num
    eta_s: Num
    stall_angle: Num
    C_dcf: Num
    C_df: Num
    C_mac: Num
    blend_width: Num

    def flat_plate(self) -> DeLaurierConstants:
        """The same constants with no camber and no section moment (α0 = C_mac = 0), as used
        for the vehicle's flat-plate tail."""
        return DeLaurierConstants(0.0, self.eta_s, self.stall_angle, self.C_dcf, self.C_df,
                                  0.0, self.blend_width)


@dataclass(frozen=True, eq=False)
class DeLaurierLoads:
    """Loads per unit span on one section from DeLaurier's model.

    ``F_c`` and ``F_n`` [N/m] are along e_c and e_n, and ``M`` [N] is about the quarter chord,
    nose-up. These match :class:`~.aero.SectionLoads`, so the vehicle can use either model.
    The parts use DeLaurier's signs (N up, F_x forward) and are given *before* the stall weight:
    ``N_c``, ``N_a``, ``T_s``, ``D_camber`` and ``D_f`` for attached flow, ``N_sep`` for separated
    flow, and ``M_ac`` and ``M_a`` for the moment. ``attached`` is the weight a ∈ [0, 1]
    (1 = attached). ``alpha_ref``, ``alpha_rel``, ``alpha_eff`` (α′ + θ̄) and ``alpha_le`` are in
    rad. ``k`` is the reduced frequency, ``F_prime`` and ``G_prime`` the Jones–Theodorsen
    function, ``speed`` the quarter-chord flow speed V [m/s] and ``forward_speed`` U_s [m/s].
    """

    F_c: Num
    F_n: Num
    M: Num
    N_c: Num
    N_a: Num
    T_s: Num
    D_camber: Num
    D_f: Num
    N_sep: Num
    M_ac: Num
    M_a: Num
    attached: Num
    alpha_ref: Num
    alpha_rel: Num
    alpha_eff: Num
    alpha_le: Num
    k: Num
    F_prime: Num
    G_prime: Num
    speed: Num
    forward_speed: Num


def jones_theodorsen(k: Num, aspect_ratio: Num) -> tuple[Num, Num, Num]:
    """Jones-modified Theodorsen function C′(k) = F′ + iG′ for a wing of aspect ratio AR.

    Scherer's fit, as quoted by DeLaurier (1993): C1 = 0.5AR/(2.32 + AR), C2 = 0.181 + 0.772/AR,
    F′ = 1 − C1k²/(k² + C2²), G′ = −C1C2k/(k² + C2²).

    Parameters
    ----------
    k : float or SX
        Reduced frequency.
    aspect_ratio : float or SX
        Wing aspect ratio AR.

    Returns
    -------
    F_prime, G_prime, G_over_k
        F′, G′ and G′/k = −C1C2/(k² + C2²), which is finite at k = 0.
    """
    c1 = 0.5 * aspect_ratio / (2.32 + aspect_ratio)
    c2 = 0.181 + 0.772 / aspect_ratio
    den = k**2 + c2**2
    f_prime = 1.0 - c1 * k**2 / den
    g_over_k = -c1 * c2 / den
    return f_prime, g_over_k * k, g_over_k


def attached_weight(alpha_le: Num, stall_angle: Num, blend_width: Num,
                    mode: str = "smooth") -> Num:
    """Attached-flow weight a ∈ [0, 1] of the leading-edge angle (1 attached, 0 separated).

    ``"sharp"``: a = 1 if |α_LE| ≤ α_stall, otherwise 0 (``casadi.if_else``). ``"smooth"``:
    a = ½[tanh((α_stall − α_LE)/Δ) + tanh((α_stall + α_LE)/Δ)], with Δ = ``blend_width`` [rad].
    It is computed directly rather than as 1 − σ, so it is exactly 0 deep in stall.

    Parameters
    ----------
    alpha_le : float or SX
        Leading-edge angle of attack α_LE [rad].
    stall_angle : float or SX
        Stall angle α_stall [rad].
    blend_width : float or SX
        Blend width Δ of the smooth switch [rad].
    mode : {"smooth", "sharp"}
        The switch.

    Returns
    -------
    float or SX
    """
    if mode == "sharp":
        return ca.if_else(ca.fabs(alpha_le) <= stall_angle, 1.0, 0.0)
    if mode == "smooth":
        return 0.5 * (ca.tanh((stall_angle - alpha_le) / blend_width)
                      + ca.tanh((stall_angle + alpha_le) / blend_width))
    raise ValueError(f"stall mode: expected one of {list(STALL_MODES)}, got {mode!r}")


def strip_angles(w: Num, omega_s: Num, *, forward_speed: Num, w_ref: Num, chord: Num,
                 V_eps: Num = 1e-3) -> tuple[Num, Num, Num]:
    """Regularised forward speed and DeLaurier's reference and relative angles of a section.

    Parameters
    ----------
    w : float or SX
        Normal velocity of the quarter chord along e_n [m/s].
    omega_s : float or SX
        Section pitch rate, nose-up [rad/s].
    forward_speed : float or SX
        V_x, the strip's velocity along the flapping axis (body x) [m/s].
    w_ref : float or SX
        3/4-chord normal velocity of the reference (steady) motion [m/s].
    chord : float or SX
        Chord c [m].
    V_eps : float or SX
        Regularisation ε [m/s]: U_s = √(V_x² + ε²).

    Returns
    -------
    U_s, alpha_ref, alpha_rel
        U_s [m/s], α_ref = w_ref/U_s and α_rel = (w + ½cω_s − w_ref)/U_s [rad].
    """
    U_s = ca.sqrt(forward_speed**2 + V_eps**2)
    return U_s, w_ref / U_s, (w + 0.5 * chord * omega_s - w_ref) / U_s


def delaurier_section_forces(u: Num, w: Num, omega_s: Num, *, forward_speed: Num, w_ref: Num,
                             alpha_rel_dot: Num, w_half_dot: Num, omega_s_dot: Num,
                             chord: Num, rho: Num, aspect_ratio: Num, omega: Num,
                             constants: DeLaurierConstants, added_mass_factor: Num = 1.0,
                             V_eps: Num = 1e-3, stall_mode: str = "smooth") -> DeLaurierLoads:
    """DeLaurier's loads per unit span on one section (formulas in the module docstring).

    Parameters
    ----------
    u, w : float or SX
        Section velocity through still air at the quarter chord, along e_c (forward) and e_n
        (down for a level plate) [m/s].
    omega_s : float or SX
        Section pitch rate, nose-up [rad/s].
    forward_speed : float or SX
        V_x, the strip's velocity along the flapping axis (body x) [m/s]; regularised inside.
    w_ref : float or SX
        3/4-chord normal velocity of the reference motion [m/s]. In steady flow
        w_ref = w + ½cω_s, so α_rel = 0 and the whole angle is steady.
    alpha_rel_dot : float or SX
        Rate of α_rel along the prescribed motion [rad/s].
    w_half_dot : float or SX
        Total time derivative of the mid-chord normal velocity w + ¼cω_s [m/s²]. It may contain
        the body accelerations.
    omega_s_dot : float or SX
        Total time derivative of ω_s [rad/s²].
    chord : float or SX
        Chord c [m].
    rho : float or SX
        Air density [kg/m³].
    aspect_ratio : float or SX
        AR of the whole lifting surface, tip to tip (the vehicle uses span²/area).
    omega : float or SX
        Flapping circular frequency ω = 2πf [rad/s], for k = cω/(2U_s).
    constants : DeLaurierConstants
        α0, η_s, α_stall, C_dcf, C_df, C_mac, Δ.
    added_mass_factor : float or SX
        Scales the apparent-mass terms N_a and M_a (1: thin plate, 0: none).
    V_eps : float or SX
        Regularisation speed ε [m/s] of U_s, V, V̂ and |u|.
    stall_mode : {"smooth", "sharp"}
        The stall switch (see :func:`attached_weight`).
    """
    co = constants
    c = chord
    U_s, alpha_ref, alpha_rel = strip_angles(w, omega_s, forward_speed=forward_speed,
                                             w_ref=w_ref, chord=c, V_eps=V_eps)
    k = c * omega / (2.0 * U_s)
    f_prime, g_prime, g_over_k = jones_theodorsen(k, aspect_ratio)
    ar = aspect_ratio / (2.0 + aspect_ratio)
    alpha_eff = (ar * (f_prime * alpha_rel + c / (2.0 * U_s) * g_over_k * alpha_rel_dot
                       + alpha_ref)
                 - 2.0 * co.alpha0 / (2.0 + aspect_ratio))
    speed = ca.sqrt(u**2 + (U_s * alpha_eff - 0.5 * c * omega_s)**2 + V_eps**2)
    q = 0.5 * rho * U_s * speed * c  # ½ρU V c [N/m per unit coefficient]
    two_pi = 2.0 * ca.pi
    # attached flow
    N_c = q * two_pi * (alpha_eff + co.alpha0)
    m22 = added_mass_factor * ca.pi * rho * c**2 / 4.0
    N_a = m22 * w_half_dot
    T_s = co.eta_s * two_pi * (alpha_eff - 0.25 * c * omega_s / U_s)**2 * q
    D_camber = -two_pi * co.alpha0 * alpha_eff * q
    D_f = co.C_df * 0.5 * rho * c * u * ca.sqrt(u**2 + V_eps**2)
    M_ac = co.C_mac * q * c
    M_a = -added_mass_factor * ca.pi * rho * (c**3 / 16.0 * U_s * omega_s
                                              + c**4 / 128.0 * omega_s_dot)
    N_att = N_c + N_a
    Fx_att = T_s - D_camber - D_f
    M_att = M_ac + M_a - 0.25 * c * N_a
    # separated flow: cross-flow drag of the mid-chord normal velocity, at the mid-chord
    v_n = w + 0.25 * c * omega_s
    v_hat = ca.sqrt(u**2 + v_n**2 + V_eps**2)
    N_sep = co.C_dcf * 0.5 * rho * v_hat * v_n * c + 0.5 * N_a
    M_sep = -0.25 * c * N_sep
    # stall switch on the leading-edge flow angle
    alpha_le = alpha_eff - 0.75 * c * omega_s / U_s
    a = attached_weight(alpha_le, co.stall_angle, co.blend_width, stall_mode)
    N = a * N_att + (1.0 - a) * N_sep
    F_x = a * Fx_att
    M = a * M_att + (1.0 - a) * M_sep
    return DeLaurierLoads(
        F_c=F_x, F_n=-N, M=M, N_c=N_c, N_a=N_a, T_s=T_s, D_camber=D_camber, D_f=D_f,
        N_sep=N_sep, M_ac=M_ac, M_a=M_a, attached=a, alpha_ref=alpha_ref, alpha_rel=alpha_rel,
        alpha_eff=alpha_eff, alpha_le=alpha_le, k=k, F_prime=f_prime, G_prime=g_prime,
        speed=speed, forward_speed=U_s,
    )
