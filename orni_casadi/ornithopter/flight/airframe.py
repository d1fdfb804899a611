"""The frozen-flapping airplane: static margin, neutral point and rigid-airplane eigenvalues.

Dietl & Garcia analyse the flapping vehicle's limit cycle by Floquet theory. Its multiplier
pattern (one real unstable, a stable complex pair, a fast real one) can be read against the
rigid airplane obtained by **freezing the flapping**: the wings held at their cycle-mean dihedral
and twist (φ = φ̄, η = η̄(r), φ̇ = η̇ = 0), the same aerodynamics, masses and tail, at the trim's
mean speed and attitude. This module builds that airplane from the model (same problem, same
parameter vector, only the kinematics component replaced) and gives:

* the **neutral point** and **static margin**: the body-x position about which the steady
  pitching moment does not change with the body angle of attack α at constant airspeed,
  x_np = (∂M_y/∂α)/(∂N/∂α) with N = −F_z the body-normal aerodynamic force (up) and M_y the
  nose-up moment about the CG O; static margin = −x_np/c̄ (positive = stable, neutral point
  behind the CG). The loads are the steady ones (zero body acceleration, Q = 0);
* the **rigid-airplane eigenvalues**: of A = ∂f/∂x of the frozen vehicle at the trim's mean
  state (Ū, W̄, 0, Θ̄). That state is not an equilibrium of the frozen airplane (no flapping, no
  thrust); the missing force is taken as a constant (the cycle-mean flapping loads), which does
  not change A because the frozen vehicle's mass matrix does not depend on the state. Mapped
  over one flapping period, exp(λT) can be compared with the Floquet multipliers.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..model.kinematics import Kinematics
from ..model.vehicle import LOAD_NAMES, MEAN_TWIST_SAMPLES, Ornithopter

__all__ = ["AirframeComparison", "AirframeModes", "FrozenKinematics", "StaticStability",
           "compare_airframe", "frozen_model", "frozen_modes", "mean_state", "static_stability",
           "wing_center_of_pressure"]


class FrozenKinematics(Kinematics):
    """The cycle mean of another kinematics component: φ = φ̄, η = η̄(r), no rates.

    The means are taken over ``samples`` equally spaced times of one period (exact for
    kinematics with fewer harmonics than ``samples``).

    Parameters
    ----------
    base : Kinematics
        The flapping kinematics to freeze.
    samples : int
        Time samples per period for the means.
    """

    def __init__(self, base: Kinematics, samples: int = MEAN_TWIST_SAMPLES) -> None:
        self.base = base
        self.samples = int(samples)
        self.param_names = tuple(base.param_names)

    def angles(self, t: ca.SX, s: ca.SX, p: Mapping[str, ca.SX]) -> tuple[ca.SX, ca.SX]:
        """Cycle-mean φ̄ [rad] and η̄(s) [rad]; ``t`` does not appear.

        Parameters
        ----------
        t : casadi.SX
            Time [s] (not used: the angles are frozen).
        s : casadi.SX
            Span fractions r/R, a column.
        p : mapping name -> casadi.SX
            The model parameters by name.
        """
        n = self.samples
        phi, eta = 0.0, 0.0
        for j in range(n):
            ph, et = self.base.angles(j / (n * p["frequency"]), s, p)
            phi, eta = phi + ph / n, eta + et / n
        return phi, eta


def frozen_model(model: Ornithopter) -> Ornithopter:
    """The same vehicle with its flapping frozen at the cycle mean (cached on ``model``).

    Parameters
    ----------
    model : Ornithopter
        The flapping vehicle; same problem, parameters, strips and stall mode.
    """
    def build() -> Ornithopter:
        return Ornithopter(model.problem, kinematics=FrozenKinematics(model.kinematics),
                           quadrature_points=model.quadrature_points,
                           stall_mode=model.stall_mode)

    # Built once per model: the flapping system's cache holds it (shared by its copies).
    return model.system.cached("ornithopter.frozen_model", build)


def mean_state(orbit, samples: int = 8) -> np.ndarray:
    """Cycle mean of (U, W, Q, Θ) along a periodic orbit (trapezoidal rule) [SI].

    Parameters
    ----------
    orbit : PeriodicOrbit or CollocationOrbit
        A converged orbit.
    samples : int
        Samples per segment or element.
    """
    t, xs = orbit.trajectory(samples)
    return np.trapezoid(xs, t, axis=0) / orbit.period


@dataclass(frozen=True)
class StaticStability:
    """Steady longitudinal static stability of the frozen-flapping airplane.

    Attributes
    ----------
    speed : float
        Airspeed of the evaluation [m/s].
    alpha : float
        Body angle of attack atan2(W, U) of the evaluation [rad].
    dN_dalpha : float
        ∂N/∂α of the body-normal aerodynamic force N = −F_z (up) [N/rad].
    dM_dalpha : float
        ∂M_y/∂α of the nose-up moment about the CG [N m/rad].
    neutral_point_ahead_of_cg : float
        x_np = (∂M_y/∂α)/(∂N/∂α) [m], positive ahead of the CG.
    mean_chord : float
        c̄ = S/b [m].
    static_margin : float
        −x_np/c̄ (fraction of the mean chord; positive = stable).
    wing_dN_dalpha, tail_dN_dalpha : float
        The wing's and the tail's parts of ∂N/∂α [N/rad].
    """

    speed: float
    alpha: float
    dN_dalpha: float
    dM_dalpha: float
    neutral_point_ahead_of_cg: float
    mean_chord: float
    static_margin: float
    wing_dN_dalpha: float
    tail_dN_dalpha: float


def static_stability(model: Ornithopter, speed: float, alpha: float,
                     p: np.ndarray | None = None) -> StaticStability:
    """Neutral point and static margin with the flapping frozen (module docstring).

    Parameters
    ----------
    model : Ornithopter
        The flapping vehicle; its frozen counterpart is built (and cached) here.
    speed : float
        Airspeed |V| of the CG [m/s] (e.g. the trim's mean airspeed).
    alpha : float
        Body angle of attack [rad] (e.g. the trim's cycle-mean atan2(W, U)).
    p : ndarray, optional
        Parameter vector (default ``model.p_values``).

    Returns
    -------
    StaticStability
        Derivatives by AD of the steady loads (zero body acceleration, Q = 0).
    """
    fm = frozen_model(model)
    pv = model.p_values if p is None else np.asarray(p, dtype=float)
    a = ca.SX.sym("alpha")
    x = ca.vertcat(speed * ca.cos(a), speed * ca.sin(a), 0.0, 0.0)
    if fm.n_x > 4:  # steady flight: the unsteady model's wake at its steady (quasi-steady) value
        x = ca.vertcat(x, fm.aero_state_equilibrium(0.0, ca.vertcat(x, ca.SX.zeros(fm.n_x - 4)),
                                                    pv))
    outs = fm.aero_loads(0.0, x, ca.SX.zeros(4), pv)
    ld = dict(zip(LOAD_NAMES, outs, strict=True))
    exprs = [-ld["Fz"], ld["My"], -ld["Fz_wing"], -ld["Fz_tail"]]
    jac = ca.Function("dloads", [a], [ca.jacobian(ca.vertcat(*exprs), a)])
    dN, dM, dNw, dNt = (float(v) for v in np.asarray(jac(float(alpha))).ravel())
    vals = dict(zip(model.param_names, pv, strict=True))
    cbar = vals["wing_area"] / vals["span"]
    x_np = dM / dN
    return StaticStability(speed=float(speed), alpha=float(alpha), dN_dalpha=dN, dM_dalpha=dM,
                           neutral_point_ahead_of_cg=x_np, mean_chord=cbar,
                           static_margin=-x_np / cbar, wing_dN_dalpha=dNw,
                           tail_dN_dalpha=dNt)


@dataclass(frozen=True)
class AirframeModes:
    """Eigenvalues of the frozen-flapping airplane at a state, mapped over a period.

    Attributes
    ----------
    state : ndarray (4,)
        (U, W, Q, Θ) of the linearisation [SI].
    A : ndarray (4, 4)
        ∂f/∂x of the frozen vehicle there [1/s and SI state units].
    eigenvalues : ndarray (4,) complex
        Eigenvalues of A [1/s], sorted by real part (largest first).
    period : float
        The flapping period T [s] used for the mapping.
    mapped : ndarray (4,) complex
        exp(λT), comparable with Floquet multipliers.
    phugoid : complex or None
        The eigenvalue (positive imaginary part) of the slow complex pair, if any [1/s].
    phugoid_natural_frequency : float or None
        |λ| of that pair [rad/s].
    lanchester_frequency : float
        √2·g/V, Lanchester's phugoid estimate at the state's airspeed [rad/s].
    short_period : tuple of complex
        The other two eigenvalues (a complex pair, or for a statically unstable airframe a
        real divergence and a real subsidence) [1/s].
    """

    state: np.ndarray
    A: np.ndarray
    eigenvalues: np.ndarray
    period: float
    mapped: np.ndarray
    phugoid: complex | None
    phugoid_natural_frequency: float | None
    lanchester_frequency: float
    short_period: tuple[complex, ...]

    @property
    def short_period_kind(self) -> str:
        """``"oscillatory"`` or ``"divergence + subsidence"`` (or ``"two subsidences"``)."""
        sp = self.short_period
        if any(abs(z.imag) > 1e-12 for z in sp):
            return "oscillatory"
        if max(z.real for z in sp) > 0:
            return "divergence + subsidence"
        return "two subsidences"


def frozen_modes(model: Ornithopter, state: np.ndarray, period: float | None = None,
                 p: np.ndarray | None = None) -> AirframeModes:
    """Eigenvalues of the frozen-flapping airplane linearised at ``state`` (by AD).

    Parameters
    ----------
    model : Ornithopter
        The flapping vehicle.
    state : array (4,)
        (U, W, Q, Θ) [m/s, m/s, rad/s, rad], e.g. :func:`mean_state` of the trim orbit.
    period : float, optional
        Mapping period T [s] (default: the flapping period of ``p``).
    p : ndarray, optional
        Parameter vector (default ``model.p_values``).
    """
    fm = frozen_model(model)
    pv = model.p_values if p is None else np.asarray(p, dtype=float)
    vals = dict(zip(model.param_names, pv, strict=True))
    T = 1.0 / vals["frequency"] if period is None else float(period)
    xs = ca.SX.sym("x", fm.n_x)
    jac = ca.Function("A", [xs], [ca.jacobian(fm.rhs(0.0, xs, pv), xs)])
    # The unsteady model's aerodynamic states at their steady values (their modes join A's).
    x0 = fm.extend_state(np.asarray(state, dtype=float)[:4], 0.0, pv)
    A = np.asarray(jac(x0))
    lam = np.linalg.eigvals(A)
    lam = lam[np.argsort(-lam.real)]
    cplx = [z for z in lam if z.imag > 1e-9]
    # The phugoid: the complex pair of smallest modulus.
    ph = min(cplx, key=abs) if cplx else None
    rest = [z for z in lam if ph is None or (abs(z - ph) > 1e-12 and abs(z - np.conj(ph))
                                             > 1e-12)]
    V = float(np.hypot(x0[0], x0[1]))
    return AirframeModes(state=x0, A=A, eigenvalues=lam, period=T, mapped=np.exp(lam * T),
                         phugoid=None if ph is None else complex(ph),
                         phugoid_natural_frequency=None if ph is None else float(abs(ph)),
                         lanchester_frequency=float(np.sqrt(2.0) * vals["g"] / V),
                         short_period=tuple(complex(z) for z in rest))


def wing_center_of_pressure(model: Ornithopter, alpha: float = 4.0 * np.pi / 180.0,
                            speed: float = 7.0, p: np.ndarray | None = None) -> float:
    """Steady centre of pressure of a wing section, fraction of the chord from the leading
    edge, from the section loads and the point of application the vehicle uses.

    The section (mean chord, no pitch rate, no acceleration) translates at ``speed`` [m/s] and
    angle of attack ``alpha`` [rad]; the centre of pressure is the point of the chord about
    which its moment vanishes: 0.25 + M_c/4 / (F_n c) (a force along e_n at a point a ahead of
    the quarter chord turns the section by −a F_n).

    Parameters
    ----------
    model : Ornithopter
        The vehicle (its aerodynamic model and coefficients).
    alpha : float
        Angle of attack [rad] (default 4°).
    speed : float
        Airspeed [m/s] (the centre of pressure of the quasi-steady sections does not depend
        on it, apart from the regularisation).
    p : ndarray, optional
        Parameter vector (default ``model.p_values``).
    """
    from ..model.aero import Coefficients, section_forces
    from ..model.delaurier import DeLaurierConstants, delaurier_section_forces

    pv = model.p_values if p is None else np.asarray(p, dtype=float)
    v = dict(zip(model.param_names, pv, strict=True))
    c = v["wing_area"] / v["span"]
    u, w = speed * np.cos(alpha), speed * np.sin(alpha)
    if model.aero_model == "delaurier":
        dl = DeLaurierConstants(*(v[k] for k in ("alpha0", "eta_s", "stall_angle", "C_dcf",
                                                 "C_df", "C_mac", "blend_width")))
        ld = delaurier_section_forces(
            u, w, 0.0, forward_speed=u, w_ref=w, alpha_rel_dot=0.0, w_half_dot=0.0,
            omega_s_dot=0.0, chord=c, rho=v["rho"], aspect_ratio=v["span"]**2 / v["wing_area"],
            omega=2 * np.pi * v["frequency"], constants=dl,
            added_mass_factor=v["added_mass_factor"], V_eps=v["V_eps"],
            stall_mode=model.stall_mode)
    else:
        co = Coefficients(v["C_T"], v.get("C_R", v["C_T"]), v["C_D0"], v["C_D90"])
        ld = section_forces(u, w, 0.0, 0.0, 0.0, chord=c, rho=v["rho"], coefficients=co,
                            added_mass_factor=v["added_mass_factor"], V_eps=v["V_eps"])
    return 0.25 + float(ld.M) / (float(ld.F_n) * c)


@dataclass(frozen=True)
class AirframeComparison:
    """The frozen-flapping airplane next to the flapping vehicle's trim.

    Attributes
    ----------
    static : StaticStability
        At the trim's mean airspeed and mean body angle of attack.
    modes : AirframeModes
        At the trim's mean state (U, W, Q, Θ).
    wing_center_of_pressure : float
        Steady wing section at 4°, fraction of the chord from the leading edge.
    tail_lift_slope : float
        Before downwash [1/rad].
    downwash_gradient : float
        dε/dα at the tail.
    """

    static: StaticStability
    modes: AirframeModes
    wing_center_of_pressure: float
    tail_lift_slope: float
    downwash_gradient: float

    def results(self) -> dict:
        """The ``results.json`` keys of ``orni analyze`` (SI; multipliers as [re, im])."""
        md = self.modes
        return {
            "static_margin": float(self.static.static_margin),
            "neutral_point_ahead_of_cg_m": float(self.static.neutral_point_ahead_of_cg),
            "wing_center_of_pressure": float(self.wing_center_of_pressure),
            "tail_lift_slope_per_rad": float(self.tail_lift_slope),
            "downwash_gradient": float(self.downwash_gradient),
            "frozen_flapping_airplane": {
                "state": md.state.tolist(),
                "eigenvalues": [[float(z.real), float(z.imag)] for z in md.eigenvalues],
                "mapped_over_period": [[float(z.real), float(z.imag)] for z in md.mapped],
                "period": md.period,
                "short_period": [[float(z.real), float(z.imag)] for z in md.short_period],
                "short_period_kind": md.short_period_kind,
                "phugoid_natural_frequency": md.phugoid_natural_frequency,
                "lanchester_frequency": md.lanchester_frequency,
                "static_stability": {"speed": self.static.speed,
                                     "alpha_deg": float(np.degrees(self.static.alpha)),
                                     "dN_dalpha": self.static.dN_dalpha,
                                     "dM_dalpha": self.static.dM_dalpha,
                                     "wing_dN_dalpha": self.static.wing_dN_dalpha,
                                     "tail_dN_dalpha": self.static.tail_dN_dalpha},
            },
        }


def compare_airframe(model: Ornithopter, orbit) -> AirframeComparison:
    """The frozen-flapping airplane at a converged orbit's mean speed and attitude.

    Parameters
    ----------
    model : Ornithopter
        The vehicle of the orbit.
    orbit : PeriodicOrbit or CollocationOrbit
        A converged trim orbit (its ``p_values`` are used).
    """
    pv = np.asarray(orbit.p_values, dtype=float)
    t, fp = orbit.sample(model.flight_path, 8)
    dt = np.diff(t)
    speed = float(np.sum(fp[:-1, 4] * dt) / orbit.period)
    alpha = float(np.sum(fp[:-1, 3] * dt) / orbit.period)
    vals = dict(zip(model.param_names, pv, strict=True))
    return AirframeComparison(
        static=static_stability(model, speed, alpha, pv),
        modes=frozen_modes(model, mean_state(orbit), period=orbit.period, p=pv),
        wing_center_of_pressure=wing_center_of_pressure(model, p=pv),
        tail_lift_slope=model.tail_lift_slope(pv),
        downwash_gradient=float(vals["downwash_gradient"]))
