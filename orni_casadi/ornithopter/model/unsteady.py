"""Unsteady section aerodynamics: the wake's lag (Wagner, R. T. Jones) and dynamic stall
(Goman & Khrabrov), as states of the section.

The quasi-steady section of :mod:`.aero` gives the circulatory force the circulation its
motion has *now*, Γ_qs = C_T c u w/|V| + ½ C_R c² ω_s (with C_R = C_T: C_T c w¾ at small
angles, the three-quarter-chord downwash w¾ = w + ½cω_s). In harmonic motion at reduced
frequency k = ωc/(2V) the shed wake makes the circulatory force Theodorsen's C(k) times it,
|C(0.36)| ≈ 0.66. This module adds two lags, per strip and on the tail:

* **Wake lag.** R. T. Jones' (1940) two-term exponential approximation of Wagner's indicial
  function, φ(s) ≈ 1 − A₁e^(−b₁s) − A₂e^(−b₂s), A = (0.165, 0.335), b = (0.0455, 0.3),
  s = 2Vt/c the semichords travelled, as two states y₁, y₂ [m²/s] per section:

      ẏᵢ = λᵢ (Γ_qs − yᵢ),  λᵢ = 2 bᵢ |V| / c,     Γ = (1 − A₁ − A₂) Γ_qs + A₁y₁ + A₂y₂.

  In steady flow yᵢ = Γ_qs (the quasi-steady circulation); a step of Γ_qs gives Γ(s) = φ(s)
  times it (Wagner's lift build-up), and harmonic motion the circulation
  C_J(k) Γ_qs with C_J(k) = 1 − Σ Aᵢ/(1 − i bᵢ/k), Jones' approximation of Theodorsen's
  C(k). The circulatory force ρΓ(w, −u) keeps the direction of the present velocity, as the
  quasi-steady one; the apparent-mass loads (potential flow, no wake) are unchanged.

* **Dynamic stall** (Goman & Khrabrov 1994, J. Aircraft 31(5):1109–1115). One state x ∈ [0, 1],
  the attached fraction of the flow (the separation point's position, 1 attached, 0 fully
  separated), lags its static value x₀:

      τ₁ ẋ + x = x₀(α¾ − τ₂ α̇¾),  τ₁ = T₁ c/|V|, τ₂ = T₂ c/|V|,

  with α¾ = atan2(w¾, u) the three-quarter-chord angle and x₀ the smooth stall weight
  ½[tanh((α_s − α)/Δ) + tanh((α_s + α)/Δ)] of :func:`~.delaurier.attached_weight`. On a wing
  strip x scales the circulation (static C_L(α) = x₀(α) C_T sin 2α, Wang's drag unchanged);
  on the tail it replaces the plate law's static weight σ(α_t) (:mod:`.tail`). T₁ (the
  separation's relaxation) and T₂ (its delay) are in convective times c/|V|.

:func:`section_model` is the 2-D section (plunge and pitch about a pivot, in the units
U = b = ρ = 1) built from the same expressions the vehicle's strips use;
:func:`section_frequency_response` its periodic response to harmonic plunge and pitch, in
Theodorsen's coefficients (the tests check it against Theodorsen's closed form).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from ...errors import InputError
from .aero import Coefficients, SectionLoads, quasi_steady_circulation, section_forces
from .delaurier import attached_weight

__all__ = ["JONES", "SECTION_MODELS", "WAKE_STATES", "IndicialApproximation", "StallLag",
           "lagged_circulation", "section_frequency_response", "section_model",
           "section_state_space", "separation_rhs", "three_quarter_angle",
           "unsteady_section_forces", "wake_rhs"]

Num = Any  # float, casadi.DM or casadi.SX (element-wise)

#: Models of :func:`section_model`: Jones' wake lag, or none (the quasi-steady section).
SECTION_MODELS = ("jones", "quasi-steady")


@dataclass(frozen=True)
class IndicialApproximation:
    """An exponential approximation φ(s) = 1 − Σ Aᵢ e^(−bᵢ s) of Wagner's function, s the
    semichords travelled (``A``, ``b`` dimensionless), with its ``source``."""

    A: tuple[float, ...]
    b: tuple[float, ...]
    source: str

    def phi(self, s: np.ndarray) -> np.ndarray:
        """φ(s) (lift build-up after a step of the three-quarter-chord downwash).

        Parameters
        ----------
        s : array
            Semichords travelled since the step.
        """
        s = np.asarray(s, dtype=float)
        return 1.0 - sum(a * np.exp(-b * s) for a, b in zip(self.A, self.b, strict=True))

    def lift_deficiency(self, k: np.ndarray) -> np.ndarray:
        """Its lift-deficiency function C(k) = 1 − Σ Aᵢ/(1 − i bᵢ/k).

        Parameters
        ----------
        k : array
            Reduced frequency ωb/U > 0.
        """
        k = np.asarray(k, dtype=float)
        return 1.0 - sum(a / (1.0 - 1j * b / k) for a, b in zip(self.A, self.b, strict=True))


#: R. T. Jones (1940), NACA Report 681: the two-state approximation of Wagner's function.
JONES = IndicialApproximation(A=(0.165, 0.335), b=(0.0455, 0.3),
                              source="literature: R. T. Jones 1940, NACA Report 681")
#: Wake states per section.
WAKE_STATES = len(JONES.A)


@dataclass(frozen=True)
class StallLag:
    """Goman–Khrabrov dynamic stall: the static weight's ``stall_angle`` α_s and half-width
    ``stall_width`` Δ [rad], the relaxation ``tau1`` T₁ and the delay ``tau2`` T₂ in
    convective times c/|V| (dimensionless). Values may be floats or SX parameters."""

    stall_angle: Num
    stall_width: Num
    tau1: Num
    tau2: Num


def lagged_circulation(gamma_qs: Num, states: list, approximation: IndicialApproximation = JONES
                       ) -> Num:
    """Γ = (1 − ΣAᵢ) Γ_qs + Σ Aᵢ yᵢ [m²/s] (module docstring).

    Parameters
    ----------
    gamma_qs : float or SX
        Quasi-steady circulation [m²/s].
    states : list of float or SX
        The wake states yᵢ [m²/s], one per term of the approximation.
    approximation : IndicialApproximation
        Jones' by default.
    """
    out = (1.0 - sum(approximation.A)) * gamma_qs
    for a, y in zip(approximation.A, states, strict=True):
        out = out + a * y
    return out


def wake_rhs(gamma_qs: Num, states: list, speed: Num, chord: Num,
             approximation: IndicialApproximation = JONES) -> list:
    """ẏᵢ = (2 bᵢ |V|/c)(Γ_qs − yᵢ) [m²/s²].

    Parameters
    ----------
    gamma_qs : float or SX
        Quasi-steady circulation [m²/s].
    states : list of float or SX
        The wake states yᵢ [m²/s].
    speed, chord : float or SX
        |V| [m/s] and chord c [m].
    approximation : IndicialApproximation
        Jones' by default.
    """
    return [2.0 * b * speed / chord * (gamma_qs - y)
            for b, y in zip(approximation.b, states, strict=True)]


def three_quarter_angle(u: Num, w: Num, omega_s: Num, chord: Num) -> Num:
    """α¾ = atan2(w + ½cω_s, u) [rad], the angle of the three-quarter-chord velocity.

    Parameters
    ----------
    u, w : float or SX
        Quarter-chord velocity along e_c and e_n [m/s].
    omega_s : float or SX
        Section pitch rate, nose-up [rad/s].
    chord : float or SX
        Chord c [m].
    """
    return ca.atan2(w + 0.5 * chord * omega_s, u)


def separation_rhs(x: Num, alpha: Num, alpha_dot: Num, speed: Num, chord: Num,
                   stall: StallLag) -> Num:
    """ẋ = (x₀(α − τ₂α̇) − x)/τ₁ [1/s], τ = T c/|V| (Goman & Khrabrov 1994).

    Parameters
    ----------
    x : float or SX
        The attached fraction (1 attached, 0 separated).
    alpha, alpha_dot : float or SX
        The angle of attack [rad] and its total time derivative [rad/s].
    speed, chord : float or SX
        |V| [m/s] and chord c [m].
    stall : StallLag
        α_s, Δ, T₁, T₂.
    """
    tc = chord / speed
    x0 = attached_weight(alpha - stall.tau2 * tc * alpha_dot, stall.stall_angle,
                         stall.stall_width)
    return (x0 - x) / (stall.tau1 * tc)


def unsteady_section_forces(u: Num, w: Num, omega_s: Num, w_half_dot: Num, omega_s_dot: Num,
                            wake: list, attached: Num, *, chord: Num, rho: Num,
                            coefficients: Coefficients, added_mass_factor: Num = 1.0,
                            V_eps: Num = 1e-3) -> tuple[SectionLoads, list]:
    """Loads per unit span with the lagged, stall-weighted circulation x·Γ (module docstring),
    and the wake states' rates.

    Parameters
    ----------
    u, w, omega_s, w_half_dot, omega_s_dot : float or SX
        As :func:`~.aero.section_forces`.
    wake : list of float or SX
        The wake states yᵢ [m²/s].
    attached : float or SX
        The attached fraction x (1: no stall).
    chord, rho, coefficients, added_mass_factor, V_eps
        As :func:`~.aero.section_forces`.

    Returns
    -------
    loads : SectionLoads
        ``gamma`` is the circulation x·Γ the force uses.
    wake_dot : list of float or SX
        ẏᵢ [m²/s²].
    """
    speed = ca.sqrt(u**2 + w**2 + V_eps**2)
    g_qs = quasi_steady_circulation(u, w, omega_s, speed, chord=chord, coefficients=coefficients)
    gamma = attached * lagged_circulation(g_qs, wake)
    loads = section_forces(u, w, omega_s, w_half_dot, omega_s_dot, chord=chord, rho=rho,
                           coefficients=coefficients, added_mass_factor=added_mass_factor,
                           V_eps=V_eps, circulation=gamma)
    return loads, wake_rhs(g_qs, wake, speed, chord)


# --------------------------------------------------------------------------- the 2-D section
def section_model(*, pivot: float = 0.25, lift_slope: float = 2.0 * np.pi,
                  model: str = "jones", stall: StallLag | None = None) -> ca.Function:
    """The 2-D section as a CasADi Function, in the units U = b = ρ = 1 (chord 2, time in
    semichords travelled s = Ut/b).

    ``section(z, m) -> (zdot, C_L, C_M)``: states z = (y₁, y₂, x) (wake states and attached
    fraction; x is held at 1 without ``stall``), motion m = (ḣ, ḧ, α, α̇, α̈) with h the plunge
    of the pivot (positive down) and α the pitch (nose-up); C_L = L/(½ρU²c) up and
    C_M = M/(½ρU²c²) about the pivot, nose-up. The loads are those of
    :func:`unsteady_section_forces` (C_D = 0), the section of every wing strip.

    Parameters
    ----------
    pivot : float
        Pivot in chords from the leading edge.
    lift_slope : float
        2 C_T [1/rad] (C_R = C_T, the three-quarter-chord rule).
    model : {"jones", "quasi-steady"}
        With Jones' wake lag, or without (Γ = Γ_qs).
    stall : StallLag, optional
        Goman–Khrabrov stall (angles in radians, T₁, T₂ in c/U).
    """
    if model not in SECTION_MODELS:
        raise InputError(f"model: expected one of {list(SECTION_MODELS)}, got {model!r}")
    U, b, rho = 1.0, 1.0, 1.0
    chord = 2.0 * b
    z = ca.SX.sym("z", WAKE_STATES + 1)
    hd, hdd, al, ald, aldd = (ca.SX.sym(n) for n in ("hd", "hdd", "alpha", "alpha_d",
                                                      "alpha_dd"))
    m = ca.vertcat(hd, hdd, al, ald, aldd)
    slow = ca.vertcat(hd, al, ald)  # (ḣ, α, α̇) and their rates (ḧ, α̇, α̈)
    rates = ca.vertcat(hdd, ald, aldd)

    def ddt(e: ca.SX) -> ca.SX:
        return ca.mtimes(ca.jacobian(e, slow), rates)

    d = (pivot - 0.25) * chord  # the quarter chord lies d ahead of the pivot
    u = U * ca.cos(al) - hd * ca.sin(al)
    w_pivot = U * ca.sin(al) + hd * ca.cos(al)
    w_q = w_pivot - d * ald
    w_half = w_pivot - (pivot - 0.5) * chord * ald
    co = Coefficients(0.5 * lift_slope, 0.5 * lift_slope, 0.0, 0.0)
    wake = [z[i] for i in range(WAKE_STATES)]
    attached = z[WAKE_STATES] if stall is not None else 1.0
    eps = 1e-9
    loads, wake_dot = unsteady_section_forces(u, w_q, ald, ddt(w_half), aldd, wake, attached,
                                              chord=chord, rho=rho, coefficients=co, V_eps=eps)
    if model == "quasi-steady":
        speed = ca.sqrt(u**2 + w_q**2 + eps**2)
        g_qs = quasi_steady_circulation(u, w_q, ald, speed, chord=chord, coefficients=co)
        loads = section_forces(u, w_q, ald, ddt(w_half), aldd, chord=chord, rho=rho,
                               coefficients=co, V_eps=eps, circulation=attached * g_qs)
        wake_dot = [0.0 * y for y in wake]
    if stall is not None:
        a34 = three_quarter_angle(u, w_q, ald, chord)
        sep_dot = separation_rhs(z[WAKE_STATES], a34, ddt(a34), ca.sqrt(u**2 + w_q**2), chord,
                                 stall)
    else:
        sep_dot = ca.SX(0)
    lift = loads.F_c * ca.sin(al) - loads.F_n * ca.cos(al)
    moment = loads.M - d * loads.F_n
    q = 0.5 * rho * U**2 * chord
    return ca.Function("section", [z, m], [ca.vertcat(*wake_dot, sep_dot), lift / q,
                                           moment / (q * chord)],
                       ["z", "m"], ["zdot", "C_L", "C_M"])


@dataclass(frozen=True)
class SectionStateSpace:
    """The section linearised about rest: ż = A z + B m, (C_L, C_M) = C z + D m, z the wake
    states, m = (ḣ, ḧ, α, α̇, α̈) (units U = b = 1, time in semichords)."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray


def section_state_space(*, pivot: float = 0.25, lift_slope: float = 2.0 * np.pi,
                        model: str = "jones") -> SectionStateSpace:
    """:func:`section_model` linearised by AD about rest (z = 0, m = 0), wake states only.

    Parameters
    ----------
    pivot, lift_slope, model
        As :func:`section_model`.
    """
    f = section_model(pivot=pivot, lift_slope=lift_slope, model=model)
    z, m = ca.SX.sym("z", WAKE_STATES + 1), ca.SX.sym("m", 5)
    zd, cl, cm = f(z, m)
    out = ca.vertcat(cl, cm)
    nw = WAKE_STATES
    jac = ca.Function("section_linearised", [z, m],
                      [ca.jacobian(zd[:nw], z)[:, :nw], ca.jacobian(zd[:nw], m),
                       ca.jacobian(out, z)[:, :nw], ca.jacobian(out, m)])
    A, B, C, D = (np.asarray(v, dtype=float) for v in jac(np.r_[0.0, 0.0, 1.0], np.zeros(5)))
    return SectionStateSpace(A, B, C, D)


def section_frequency_response(k: float | np.ndarray, *, plunge: complex = 0.0,
                               pitch: complex = 0.0, pivot: float = 0.25,
                               lift_slope: float = 2.0 * np.pi, model: str = "jones"
                               ) -> tuple[np.ndarray, np.ndarray]:
    """Complex amplitudes (C_L, C_M) of the section's periodic response to harmonic motion.

    Theodorsen's setting: h = h̄ b e^(iωt) (plunge of the pivot, positive down, h̄ = ``plunge``
    in semichords), α = ᾱ e^(iωt) (``pitch`` [rad], nose-up), k = ωb/U;
    C_L = L/(½ρU²c) up, C_M = M/(½ρU²c²) about the pivot, nose-up. The linear periodic
    response of :func:`section_state_space`: ẑ = (iωI − A)⁻¹ B m̂.

    Parameters
    ----------
    k : float or array
        Reduced frequency ωb/U (> 0).
    plunge, pitch : complex
        Amplitudes h̄ [semichords] and ᾱ [rad].
    pivot : float
        Pivot in chords from the leading edge.
    lift_slope : float
        2 C_T [1/rad]; 2π is the thin airfoil.
    model : {"jones", "quasi-steady"}
        The section's wake model.

    Returns
    -------
    C_L, C_M : complex ndarray, the shape of ``k``
    """
    ks = np.atleast_1d(np.asarray(k, dtype=float))
    if np.any(~np.isfinite(ks)) or np.any(ks <= 0):
        raise InputError(f"k: expected positive reduced frequencies, got {k!r}")
    ss = section_state_space(pivot=pivot, lift_slope=lift_slope, model=model)
    n = ss.A.shape[0]
    cl, cm = np.empty(ks.shape, complex), np.empty(ks.shape, complex)
    for j, om in enumerate(ks):  # U = b = 1: ω = k
        io = 1j * om
        m = np.array([io * plunge, io**2 * plunge, pitch, io * pitch, io**2 * pitch])
        z = np.linalg.solve(io * np.eye(n) - ss.A, ss.B @ m)
        cl[j], cm[j] = ss.C @ z + ss.D @ m
    shape = np.shape(k)
    return cl.reshape(shape), cm.reshape(shape)
