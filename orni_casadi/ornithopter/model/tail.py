"""The horizontal tail: a low-aspect-ratio flat plate with stall, behind the wing's downwash.

One law for the tail whichever model the wing strips use (the tail does not flap, and it is
the same plate under either wing theory). Per unit span, in the tail's section frame (chord
axis e_c towards the leading edge, normal e_n "down" for a level plate; the frame of
:mod:`.aero`), with the quarter-chord velocity (u, w) through still air and the pitch rate Q:

* **Downwash as an angle.** The wing turns the flow at the tail down by
  ε = ε0 + (dε/dα)·α_w, with α_w the wing's angle of attack from the body's motion
  (:func:`downwash_angle`). The tail sees its velocity turned by ε: its angle of attack is
  α_t = atan2(w¾, u) − ε, where w¾ = w + ½c_t Q is the three-quarter-chord normal velocity
  (Theodorsen's rule for the pitch-rate lift), and the speed is unchanged (ε is small).
* **Force normal to the plate.** A thin flat plate with a sharp leading edge at chord Reynolds
  numbers of 10⁴–10⁵ has little leading-edge suction: its force is close to normal to the
  plate (Pelletier & Mueller 2000; Torres & Mueller 2004). The normal-force coefficient is
  C_N(α) = [σ(α) a_t + (1 − σ(α)) C_N,90]·sin α, so C_L = C_N cos α ≈ a_t α at small angles,
  with a_t the plate's lift slope (Helmbold's, from its aspect ratio), and after the stall the
  separated plate's C_N,90 sin α (Hoerner's normal force of a plate across the flow, for its
  aspect ratio). σ is the smooth stall weight of :func:`~.delaurier.attached_weight`,
  ½[tanh((α_s − α)/Δ) + tanh((α_s + α)/Δ)], with the stall angle α_s of the plate's aspect
  ratio and Reynolds number and a half-width Δ. Skin friction ½ρc C_D0 |V| u acts along the
  chord.
* **Where it acts.** The attached normal force at the quarter chord, the separated one at the
  mid-chord (the centre of pressure of a stalled plate).
* **Apparent mass** as on the wing strips (:func:`~.aero.apparent_mass_loads`).

The elevator turns the whole surface (an all-moving tail): the tail's incidence is
i_t + τ δ_e with τ = ``elevator_effectiveness`` = 1. A plain flap of chord fraction E turns the
zero-lift line by τ δ_e with Glauert's thin-airfoil effectiveness
τ = 1 − (θ_f − sin θ_f)/π, cos θ_f = 2E − 1 (τ ≈ 0.66 for E = 0.3), which a problem file can
give instead; the plate law then stands for the flapped tail.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca

from .aero import SectionLoads, apparent_mass_loads
from .delaurier import attached_weight

__all__ = ["TailLaw", "downwash_angle", "flap_effectiveness", "tail_angle", "tail_circulation",
           "tail_forces"]

Num = Any  # float, casadi.DM or casadi.SX


@dataclass(frozen=True)
class TailLaw:
    """The tail plate's force law: lift slope ``slope`` a_t [1/rad], stall angle
    ``stall_angle`` α_s [rad] and half-width ``stall_width`` Δ [rad] of the stall blend,
    normal-force coefficient ``C_N90`` of the plate across the flow and friction ``C_D0``.
    Values may be floats or SX parameters."""

    slope: Num
    stall_angle: Num
    stall_width: Num
    C_N90: Num
    C_D0: Num


def flap_effectiveness(chord_fraction: float) -> float:
    """Glauert's thin-airfoil effectiveness τ = dα_0L/dδ of a plain flap (magnitude).

    τ = 1 − (θ_f − sin θ_f)/π with cos θ_f = 2E − 1, E the flap's fraction of the chord:
    0 for E = 0, 1 for E = 1 (the whole surface).

    Parameters
    ----------
    chord_fraction : float
        E in [0, 1].
    """
    import math

    if not 0.0 <= chord_fraction <= 1.0:
        raise ValueError(f"chord_fraction: expected a value in [0, 1], got {chord_fraction!r}")
    theta = math.acos(2.0 * chord_fraction - 1.0)
    return 1.0 - (theta - math.sin(theta)) / math.pi


def downwash_angle(alpha_wing: Num, *, gradient: Num, angle0: Num) -> Num:
    """The wing's downwash at the tail, ε = ε0 + (dε/dα)·α_w [rad].

    Parameters
    ----------
    alpha_wing : float or SX
        The wing's angle of attack from the body's motion [rad].
    gradient : float or SX
        dε/dα (dimensionless; 2 a_w/(π A_w) for an elliptically loaded wing).
    angle0 : float or SX
        ε0, the downwash at α_w = 0 [rad].
    """
    return angle0 + gradient * alpha_wing


def _turned(u: Num, w: Num, omega: Num, chord: Num, epsilon: Num) -> tuple[Num, Num]:
    """(u, w¾) turned by the downwash: the velocity the tail's circulation sees."""
    w34 = w + 0.5 * chord * omega
    ce, se = ca.cos(epsilon), ca.sin(epsilon)
    return u * ce + w34 * se, w34 * ce - u * se


def tail_angle(u: Num, w: Num, omega: Num, *, chord: Num, epsilon: Num) -> Num:
    """The tail's angle of attack α_t = atan2(w¾, u) − ε (module docstring) [rad].

    Parameters
    ----------
    u, w : float or SX
        Quarter-chord velocity along e_c and e_n [m/s].
    omega : float or SX
        Pitch rate, nose-up [rad/s].
    chord : float or SX
        Tail chord [m].
    epsilon : float or SX
        Downwash angle [rad].
    """
    u_e, w_e = _turned(u, w, omega, chord, epsilon)
    return ca.atan2(w_e, u_e)


def tail_circulation(u: Num, w: Num, omega: Num, *, chord: Num, slope: Num,
                     epsilon: Num) -> Num:
    """The attached tail plate's quasi-steady circulation ½ a_t c w_e [m²/s], w_e the
    three-quarter-chord normal velocity turned by the downwash (:func:`tail_forces`).

    Parameters
    ----------
    u, w : float or SX
        Quarter-chord velocity along e_c and e_n [m/s].
    omega : float or SX
        Pitch rate, nose-up [rad/s].
    chord, slope, epsilon : float or SX
        Tail chord [m], lift slope a_t [1/rad], downwash angle [rad].
    """
    return 0.5 * slope * chord * _turned(u, w, omega, chord, epsilon)[1]


def tail_forces(u: Num, w: Num, omega: Num, w_half_dot: Num, omega_dot: Num, *, chord: Num,
                rho: Num, law: TailLaw, epsilon: Num, added_mass_factor: Num = 1.0,
                V_eps: Num = 1e-3, circulation: Num | None = None,
                attached: Num | None = None) -> SectionLoads:
    """Loads per unit span on the tail plate (module docstring), as :class:`~.aero.SectionLoads`.

    ``circ_c``/``circ_n`` hold the attached part of the normal force (at the quarter chord),
    ``drag_c``/``drag_n`` the friction and the separated normal force (at the mid-chord).

    Parameters
    ----------
    u, w : float or SX
        Quarter-chord velocity through still air along e_c and e_n [m/s].
    omega : float or SX
        Pitch rate, nose-up [rad/s].
    w_half_dot, omega_dot : float or SX
        Total time derivatives of the mid-chord normal velocity w + ¼cω and of ω.
    chord : float or SX
        Tail chord [m].
    rho : float or SX
        Air density [kg/m³].
    law : TailLaw
        The plate's coefficients.
    epsilon : float or SX
        The downwash angle at the tail [rad].
    added_mass_factor : float or SX
        Scales the apparent-mass loads.
    V_eps : float or SX
        Regularisation speed [m/s].
    circulation : float or SX, optional
        Replaces the attached plate's circulation ½ a_t c w_e [m²/s] (:func:`tail_circulation`)
        by a lagged one (:mod:`.unsteady`); the attached normal force is then −ρ|V|σΓ.
    attached : float or SX, optional
        Replaces the static attached-flow weight σ(α_t) by a lagged one in [0, 1] (the
        Goman–Khrabrov separation state of :mod:`.unsteady`).
    """
    u_e, w_e = _turned(u, w, omega, chord, epsilon)
    speed = ca.sqrt(u_e**2 + w_e**2 + V_eps**2)
    alpha = ca.atan2(w_e, u_e)
    sigma = attached_weight(alpha, law.stall_angle, law.stall_width) if attached is None \
        else attached
    q = 0.5 * rho * chord * speed
    if circulation is None:
        n_att = -q * sigma * law.slope * w_e  # along e_n: up (−e_n) for w_e > 0
    else:
        n_att = -rho * speed * sigma * circulation
    n_sep = -q * (1.0 - sigma) * law.C_N90 * w_e
    friction = -q * law.C_D0 * u_e
    am_c, am_n, am_M, am_lever = apparent_mass_loads(
        u, w, omega, w_half_dot, omega_dot, chord=chord, rho=rho, factor=added_mass_factor)
    lever = 0.25 * chord * n_sep + am_lever
    return SectionLoads(
        F_c=friction + am_c, F_n=n_att + n_sep + am_n, M=lever + am_M,
        circ_c=0.0 * u_e, circ_n=n_att, drag_c=friction,
        drag_n=n_sep, am_c=am_c, am_n=am_n, am_M=am_M, lever_M=lever, gamma=0.0 * u,
        speed=speed,
    )
