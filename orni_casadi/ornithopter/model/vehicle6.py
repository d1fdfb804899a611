"""The six-degree-of-freedom ornithopter: both wings, the horizontal tail and a vertical fin.

Frames as in :mod:`.vehicle`: body axes with origin O at the vehicle's centre of mass in the
reference configuration (wings flat, φ = 0, η = 0), x forward, y right, z down. States
x = (U, V, W, P, Q, R, Φ, Θ): body-axis velocity of O [m/s], body rates (roll right wing down,
pitch nose up, yaw nose right) [rad/s], bank and pitch angles [rad] (3-2-1 Euler angles).
The heading Ψ [rad] and the position (X forward, Y right, Z up) [m] do not enter the dynamics:
they are outputs (:attr:`Ornithopter6.full_rhs`), so a turn is a periodic orbit of the eight
states whose heading advances by Ψ̇·T each cycle.

Equations of motion, with the momenta of all the mass (wings included, each strip's section as
two point masses, as in :mod:`.vehicle`): P = m v + ω × S + Ṡ, H = S × v + J(t) ω + Σ dm r × ṙ,

    Ṗ|_B + ω × P = F + m g_b,   Ḣ|_B + ω × H + v × P = M_O + S × g_b,

S = Σ dm (r − r_ref) the first moment the wing motion adds, J(t) = J_ref + Σ dm [(r·r)1 − r rᵀ]
− (the same at the reference), J_ref from I_x, I_y, I_z, I_xz. The residual is affine in the
accelerations (U̇, V̇, Ẇ, Ṗ, Q̇, Ṙ) through the added mass; the 6×6 system is solved in SX.

Loads. Each wing's strips are evaluated from their own velocity (quarter chord
p = (x_w, σ r cos φ, −r sin φ), σ = +1 right, −1 left, normal n = (0, σ sin φ, cos φ)):
V_x = U − Q r sin φ − σ R r cos φ, V_n = σ (V + R x_w) sin φ + σ P r + (W − Q x_w) cos φ − r φ̇,
section pitch rate ω_s = Q cos φ − σ R sin φ + η̇ (spanwise flow neglected); the section law
of :mod:`.aero` (Wang's model; DeLaurier's is not offered here). φ(t) is each wing's own
Eq. (1) angle, so its mean φ0 is the wings' dihedral; with sinusoidal kinematics the right
wing flaps with C_h + ½Δ_h and twists with C_t + ½Δ_t, the left with C_h − ½Δ_h, C_t − ½Δ_t
(``differential_amplitude`` Δ_h, ``differential_twist`` Δ_t [rad]: roll controls).
The horizontal tail is the longitudinal model's centre section (its roll damping is
neglected). The vertical fin is the tail's plate law (:mod:`.tail`) turned on its side: quarter
chord at (x_f, 0, −h_f), velocity (U − Q h_f, V + R x_f + P h_f, W − Q x_f), normal +y, pitch
rate −R, lift slope Helmbold's of its aspect ratio fin_span²/fin_area, sidewash
σ = (dσ/dβ) β with β = atan2(V, U) taking the place of the downwash, and incidence
−τ_r δ_r (δ_r positive trailing edge left). Its friction drag is counted in the fuselage's, so
in symmetric flight (V = P = R = Φ = 0, equal wings) the fin carries no load and the model is
the longitudinal model of :mod:`.vehicle` exactly.
"""

from __future__ import annotations

from collections.abc import Mapping
from functools import cached_property

import casadi as ca
import numpy as np

from ...errors import InputError
from ...system import PeriodicSystem
from .aero import Coefficients, helmbold_lift_slope, section_forces, section_velocity, to_body
from .kinematics import Kinematics, SinusoidalKinematics, kinematics_from_spec
from .params import Lateral, Problem
from .tail import TailLaw, downwash_angle, tail_forces

__all__ = ["DIFFERENTIAL_PARAMS", "LATERAL", "LONGITUDINAL", "STATE_NAMES6", "STATE_UNITS6",
           "Ornithopter6", "embed_longitudinal", "mirror_state"]

STATE_NAMES6 = ("U", "V", "W", "P", "Q", "R", "Phi", "Theta")
STATE_UNITS6 = ("m/s", "m/s", "m/s", "rad/s", "rad/s", "rad/s", "rad", "rad")
#: Indices of (U, W, Q, Θ) and of (V, P, R, Φ) in the six-degree-of-freedom state.
LONGITUDINAL = (0, 2, 4, 7)
LATERAL = (1, 3, 5, 6)
#: The wings' differential controls (sinusoidal kinematics) [rad].
DIFFERENTIAL_PARAMS = ("differential_amplitude", "differential_twist")
#: Sign of each state under the mirror image y → −y.
_MIRROR = np.array([1.0, -1.0, 1.0, -1.0, 1.0, -1.0, -1.0, 1.0])


def embed_longitudinal(x4: np.ndarray) -> np.ndarray:
    """The symmetric six-degree-of-freedom state of a longitudinal one (U, W, Q, Θ).

    Parameters
    ----------
    x4 : array (..., 4)
        Longitudinal states (U, W, Q, Θ) [m/s, m/s, rad/s, rad].

    Returns
    -------
    ndarray (..., 8)
        (U, 0, W, 0, Q, 0, 0, Θ).
    """
    x4 = np.asarray(x4, dtype=float)
    out = np.zeros(x4.shape[:-1] + (8,))
    out[..., list(LONGITUDINAL)] = x4
    return out


def mirror_state(x: np.ndarray) -> np.ndarray:
    """The mirror image (y → −y) of six-degree-of-freedom states: V, P, R, Φ change sign.

    Parameters
    ----------
    x : array (..., 8)
        States (U, V, W, P, Q, R, Φ, Θ).
    """
    return np.asarray(x, dtype=float) * _MIRROR


class Ornithopter6:
    """The six-degree-of-freedom ornithopter built once from a :class:`~.params.Problem`.

    Parameters
    ----------
    problem : Problem
        Validated problem with ``[lateral]`` and ``[fin]`` tables and ``[aero] model = "wang"``.
    kinematics : Kinematics, optional
        Wing kinematics (default from the problem).
    quadrature_points : int, optional
        Gauss–Legendre strips per wing (default ``problem.numerics.quadrature_points``).

    Attributes
    ----------
    system : PeriodicSystem
        ẋ = f(t, x, p) over the eight states, forced with period 1/f.
    param_names : tuple of str
        The problem's parameters, then :attr:`Lateral.PARAMS <.params.Lateral.PARAMS>`, then
        (sinusoidal kinematics) :data:`DIFFERENTIAL_PARAMS`; ``p_values`` their values.
    """

    def __init__(self, problem: Problem, *, kinematics: Kinematics | None = None,
                 quadrature_points: int | None = None) -> None:
        if problem.lateral is None:
            raise InputError(f"{problem.path}: [lateral], [fin]: missing tables (the "
                             "six-degree-of-freedom model needs the roll and yaw inertias and "
                             "the vertical fin)")
        if problem.aero.model != "wang":
            raise InputError(f"[aero].model: the six-degree-of-freedom model uses Wang's "
                             f"quasi-steady strips, got {problem.aero.model!r}")
        self.problem = problem
        self.lateral: Lateral = problem.lateral
        kin = kinematics or kinematics_from_spec(problem.kinematics.type,
                                                 problem.kinematics.values)
        self.kinematics = kin
        n_q = problem.numerics.quadrature_points if quadrature_points is None \
            else int(quadrature_points)
        if n_q < 1:
            raise InputError(f"quadrature_points: expected >= 1, got {n_q}")
        self.quadrature_points = n_q
        self.differential = isinstance(kin, SinusoidalKinematics)
        names = [*problem.param_names(), *Lateral.PARAMS]
        values = [*problem.param_vector(), *self.lateral.param_dict().values()]
        if self.differential:
            names += list(DIFFERENTIAL_PARAMS)
            values += [0.0, 0.0]
        self.param_names = tuple(names)
        self.p_values = np.array(values, dtype=float)
        self.period = 1.0 / problem.kinematics.frequency
        self._functions: dict[str, ca.Function] = {}
        self._build()

    # ------------------------------------------------------------------ construction
    def _build(self) -> None:
        P = {n: ca.SX.sym(n) for n in self.param_names}
        self._P = P
        self.p = ca.vertcat(*[P[n] for n in self.param_names])
        t = ca.SX.sym("t")
        x = ca.vertcat(*[ca.SX.sym(n) for n in STATE_NAMES6])
        U, V, W, Pr, Q, R, Phi, Th = ca.vertsplit(x)
        xd = ca.SX.sym("xdot", 6)  # (U̇, V̇, Ẇ, Ṗ, Q̇, Ṙ)
        phi_dot = Pr + (Q * ca.sin(Phi) + R * ca.cos(Phi)) * ca.tan(Th)
        th_dot = Q * ca.cos(Phi) - R * ca.sin(Phi)
        xdot = ca.vertcat(xd, phi_dot, th_dot)
        self.t, self.x = t, x

        def ddt(expr: ca.SX) -> ca.SX:
            return ca.mtimes(ca.jacobian(expr, x), xdot) + ca.jacobian(expr, t)

        rho, g, m, eps = P["rho"], P["g"], P["mass"], P["V_eps"]
        om = ca.vertcat(Pr, Q, R)
        v = ca.vertcat(U, V, W)
        wing = self._wing(P, t, x, ddt)
        tail = self._tail(P, x, xd, ddt)
        fin = self._fin(P, x, ddt)
        V_O = ca.sqrt(U**2 + V**2 + W**2 + eps**2)
        q_f = 0.5 * rho * P["fuselage_area"] * P["fuselage_C_D"] * V_O
        F = wing["F"] + tail["F"] + fin["F"] - q_f * v
        M = wing["M"] + tail["M"] + fin["M"]

        wm = self._wing_masses(P, t)
        S, Sd, dJ, h_rel = wm["S"], wm["Sd"], wm["dJ"], wm["h_rel"]
        J = ca.SX(3, 3)
        J[0, 0], J[1, 1], J[2, 2] = P["I_x"], P["I_y"], P["I_z"]
        J[0, 2] = J[2, 0] = -P["I_xz"]
        J = J + dJ
        Plin = m * v + ca.cross(om, S) + Sd
        H = ca.cross(S, v) + ca.mtimes(J, om) + h_rel
        gb = g * ca.vertcat(-ca.sin(Th), ca.sin(Phi) * ca.cos(Th), ca.cos(Phi) * ca.cos(Th))
        res = ca.vertcat(ddt(Plin) + ca.cross(om, Plin) - F - m * gb,
                         ddt(H) + ca.cross(om, H) + ca.cross(v, Plin) - M - ca.cross(S, gb))
        Mmat = ca.jacobian(res, xd)
        res0 = ca.substitute(res, xd, ca.SX.zeros(6))
        xd_sol = ca.solve(Mmat, -res0)
        self._ode = ca.vertcat(xd_sol, phi_dot, th_dot)
        self._xd, self._res = xd, res
        self._loads_expr = [F, M, wing["F"], wing["M"], tail["F"], tail["M"], fin["F"],
                            fin["M"]]
        self._fin_angle = fin["alpha"]
        self._psi_dot = (Q * ca.sin(Phi) + R * ca.cos(Phi)) / ca.cos(Th)

    def _wing(self, P: dict, t: ca.SX, x: ca.SX, ddt) -> dict:
        """Both wings' strips, right (σ = +1) then left (σ = −1), in one column each."""
        U, V, W, Pr, Q, R, _, _ = ca.vertsplit(x)
        n = self.quadrature_points
        rho, eps = P["rho"], P["V_eps"]
        c_r = P["C_T"] if self.problem.aero.rotational_lift == "three_quarter_chord" \
            else P["C_R"]
        co = Coefficients(P["C_T"], c_r, P["C_D0"], P["C_D90"])
        xi, wq = np.polynomial.legendre.leggauss(n)
        s_np = 0.5 * (xi + 1.0)
        s = ca.SX(ca.DM(s_np))
        R_span = 0.5 * P["span"]
        cbar = P["wing_area"] / P["span"]
        if self.problem.wing.chord_shape == "rectangular":
            chord1 = cbar * ca.SX.ones(n)
        else:
            chord1 = (4.0 * cbar / np.pi) * ca.SX(ca.DM(np.sqrt(1.0 - s_np**2)))
        P_r, P_l = dict(P), dict(P)
        if self.differential:
            for key, d in (("C_h", "differential_amplitude"), ("C_t", "differential_twist")):
                P_r[key] = P[key] + 0.5 * P[d]
                P_l[key] = P[key] - 0.5 * P[d]
        mo_r = self.kinematics.evaluate(t, s, P_r)
        mo_l = self.kinematics.evaluate(t, s, P_l)
        one = ca.SX.ones(n)
        sig = ca.SX(ca.DM(np.r_[np.ones(n), -np.ones(n)]))
        r = R_span * ca.vertcat(s, s)
        wr = R_span * ca.SX(ca.DM(np.r_[0.5 * wq, 0.5 * wq]))
        chord = ca.vertcat(chord1, chord1)
        phi = ca.vertcat(mo_r.phi * one, mo_l.phi * one)
        phid = ca.vertcat(mo_r.phi_dot * one, mo_l.phi_dot * one)
        eta = ca.vertcat(mo_r.eta, mo_l.eta)
        etad = ca.vertcat(mo_r.eta_dot, mo_l.eta_dot)
        theta = P["i_w"] + eta
        cphi, sphi = ca.cos(phi), ca.sin(phi)
        x_w = P["x_w"]
        V_x = U - Q * r * sphi - sig * R * r * cphi
        V_n = sig * (V + R * x_w) * sphi + sig * Pr * r + (W - Q * x_w) * cphi - r * phid
        u, w = section_velocity(V_x, V_n, theta)
        om_s = Q * cphi - sig * R * sphi + etad
        wl = section_forces(u, w, om_s, ddt(w + 0.25 * chord * om_s), ddt(om_s), chord=chord,
                            rho=rho, coefficients=co, added_mass_factor=P["added_mass_factor"],
                            V_eps=eps)
        fx, fnn = to_body(wl.F_c, wl.F_n, theta)
        fy, fz = sig * fnn * sphi, fnn * cphi
        py, pz = sig * r * cphi, -r * sphi
        mx = py * fz - pz * fy
        my = pz * fx - x_w * fz + wl.M * cphi
        mz = x_w * fy - py * fx - sig * wl.M * sphi
        self._strips = dict(r=r, chord=chord, weights=wr, phi=phi, theta=theta, sig=sig,
                            alpha=ca.atan2(w, u))
        return {"F": ca.vertcat(ca.dot(wr, fx), ca.dot(wr, fy), ca.dot(wr, fz)),
                "M": ca.vertcat(ca.dot(wr, mx), ca.dot(wr, my), ca.dot(wr, mz))}

    def _tail(self, P: dict, x: ca.SX, xd: ca.SX, ddt) -> dict:
        """The horizontal tail: the longitudinal model's centre section (:mod:`.vehicle`)."""
        U, _, W, _, Q, _, _, _ = ca.vertsplit(x)
        c_t = P["tail_area"] / P["tail_span"]
        ar_t = P["tail_span"]**2 / P["tail_area"]
        th_t = P["i_t"] + P["elevator_effectiveness"] * P["delta_e"]
        x_t = P["x_t"]
        u_t, w_t = section_velocity(U, W - Q * x_t, th_t)
        if self.problem.tail.lift_slope == "helmbold":
            slope = helmbold_lift_slope(ar_t)
        else:
            slope = 2.0 * P["C_T"]
        alpha_wing = P["i_w"] + ca.atan2(W - Q * P["x_w"], U)
        eps_dw = downwash_angle(alpha_wing, gradient=P["downwash_gradient"],
                                angle0=P["downwash_angle"])
        law = TailLaw(slope, P["tail_stall_angle"], P["tail_stall_width"], P["tail_C_N90"],
                      P["tail_C_D0"])
        tl = tail_forces(u_t, w_t, Q, ddt(w_t) + 0.25 * c_t * xd[4], xd[4], chord=c_t,
                         rho=P["rho"], law=law, epsilon=eps_dw,
                         added_mass_factor=P["added_mass_factor"], V_eps=P["V_eps"])
        fx, fz = to_body(tl.F_c, tl.F_n, th_t)
        b = P["tail_span"]
        return {"F": ca.vertcat(b * fx, 0, b * fz),
                "M": ca.vertcat(0, b * (-x_t * fz + tl.M), 0)}

    def _fin(self, P: dict, x: ca.SX, ddt) -> dict:
        """The vertical fin: the tail's plate law on its side (module docstring)."""
        U, V, W, Pr, Q, R, _, _ = ca.vertsplit(x)
        b_f = P["fin_span"]
        c_f = P["fin_area"] / b_f
        ar_f = b_f**2 / P["fin_area"]
        x_f, h_f = P["x_f"], P["h_f"]
        th_f = -P["rudder_effectiveness"] * P["delta_r"]
        u_f, w_f = section_velocity(U - Q * h_f, V + R * x_f + Pr * h_f, th_f)
        om_f = -R
        sidewash = P["sidewash_gradient"] * ca.atan2(V, U)
        law = TailLaw(helmbold_lift_slope(ar_f), P["tail_stall_angle"], P["tail_stall_width"],
                      P["tail_C_N90"], 0.0)
        fl = tail_forces(u_f, w_f, om_f, ddt(w_f + 0.25 * c_f * om_f), ddt(om_f), chord=c_f,
                         rho=P["rho"], law=law, epsilon=sidewash,
                         added_mass_factor=P["added_mass_factor"], V_eps=P["V_eps"])
        fx, fy = to_body(fl.F_c, fl.F_n, th_f)
        Fx, Fy = b_f * fx, b_f * fy
        # r_f = (x_f, 0, −h_f); the section moment acts about −z (the fin's "nose-up" axis).
        return {"F": ca.vertcat(Fx, Fy, 0),
                "M": ca.vertcat(h_f * Fy, -h_f * Fx, x_f * Fy - b_f * fl.M),
                "alpha": ca.atan2(w_f, u_f) - sidewash}

    def _wing_masses(self, P: dict, t: ca.SX) -> dict:
        """The wings' mass points (two per strip section, as :mod:`.vehicle`), both wings: the
        first moment S, its rate Ṡ, the inertia change ΔJ and Σ dm r × ṙ (relative motion)."""
        st = self._strips
        r, chord, wr, phi, theta, sig = (st[k] for k in ("r", "chord", "weights", "phi",
                                                           "theta", "sig"))
        n2 = 2 * self.quadrature_points
        half = ca.SX(ca.DM(np.r_[np.ones(n2 // 2), np.zeros(n2 // 2)]))
        # mass per strip of each wing sums to wing_mass
        wc = wr * chord
        tot = ca.dot(half, wc)
        mu = P["wing_mass"] * wc / tot
        a_pts = (P["wing_cg_offset"] - P["wing_gyration"], P["wing_cg_offset"] + P["wing_gyration"])

        def points(phi_, theta_):
            xs, ys, zs = [], [], []
            for a in a_pts:
                xs.append(P["x_w"] - a * chord * ca.cos(theta_))
                ys.append(sig * (r * ca.cos(phi_) + a * chord * ca.sin(theta_) * ca.sin(phi_)))
                zs.append(-r * ca.sin(phi_) + a * chord * ca.sin(theta_) * ca.cos(phi_))
            return ca.vertcat(*xs), ca.vertcat(*ys), ca.vertcat(*zs)

        xm, ym, zm = points(phi, theta)
        x0, y0, z0 = points(ca.SX.zeros(n2), P["i_w"] * ca.SX.ones(n2))
        dm = 0.5 * ca.vertcat(mu, mu)
        xmd, ymd, zmd = (ca.jacobian(e, t) for e in (xm, ym, zm))

        def inertia(xx, yy, zz):
            J = ca.SX(3, 3)
            J[0, 0] = ca.dot(dm, yy**2 + zz**2)
            J[1, 1] = ca.dot(dm, xx**2 + zz**2)
            J[2, 2] = ca.dot(dm, xx**2 + yy**2)
            J[0, 1] = J[1, 0] = -ca.dot(dm, xx * yy)
            J[0, 2] = J[2, 0] = -ca.dot(dm, xx * zz)
            J[1, 2] = J[2, 1] = -ca.dot(dm, yy * zz)
            return J

        S = ca.vertcat(ca.dot(dm, xm - x0), ca.dot(dm, ym - y0), ca.dot(dm, zm - z0))
        Sd = ca.vertcat(ca.dot(dm, xmd), ca.dot(dm, ymd), ca.dot(dm, zmd))
        h_rel = ca.vertcat(ca.dot(dm, ym * zmd - zm * ymd), ca.dot(dm, zm * xmd - xm * zmd),
                           ca.dot(dm, xm * ymd - ym * xmd))
        return {"S": S, "Sd": Sd, "dJ": inertia(xm, ym, zm) - inertia(x0, y0, z0),
                "h_rel": h_rel}

    # ------------------------------------------------------------------ public Functions
    def _fn(self, key: str, ins: list, outs: list, in_names: list[str],
            out_names: list[str]) -> ca.Function:
        if key not in self._functions:
            self._functions[key] = ca.Function(f"ornithopter6_{key}", ins, outs, in_names,
                                               out_names)
        return self._functions[key]

    @cached_property
    def system(self) -> PeriodicSystem:
        """ẋ = f(t, x, p) over (U, V, W, P, Q, R, Φ, Θ), period 1/f."""
        return PeriodicSystem(
            x=self.x, ode=self._ode, t=self.t, p=self.p, p_values=self.p_values,
            period=1.0 / self._P["frequency"], state_names=list(STATE_NAMES6),
            state_units=list(STATE_UNITS6), param_names=list(self.param_names),
            name="ornithopter6")

    @property
    def rhs(self) -> ca.Function:
        """``rhs(t, x, p) -> xdot`` over the eight states."""
        return self._fn("rhs", [self.t, self.x, self.p], [self._ode], ["t", "x", "p"], ["xdot"])

    @property
    def full_rhs(self) -> ca.Function:
        """``full_rhs(t, x, p) -> xdot`` over (U, V, W, P, Q, R, Φ, Θ, Ψ, X, Y, Z): the
        heading rate and the inertial velocity (X forward at Ψ = 0, Y right, Z up) [m/s]."""
        if "full_rhs" not in self._functions:
            extra = ca.SX.sym("extra", 4)  # Ψ, X, Y, Z
            U, V, W, _, _, _, Phi, Th = ca.vertsplit(self.x)
            Psi = extra[0]
            cf, sf, ct, st, cp, sp = (ca.cos(Phi), ca.sin(Phi), ca.cos(Th), ca.sin(Th),
                                      ca.cos(Psi), ca.sin(Psi))
            # body → north-east-down (3-2-1)
            Rbn = ca.vertcat(
                ca.horzcat(ct * cp, sf * st * cp - cf * sp, cf * st * cp + sf * sp),
                ca.horzcat(ct * sp, sf * st * sp + cf * cp, cf * st * sp - sf * cp),
                ca.horzcat(-st, sf * ct, cf * ct))
            vn = ca.mtimes(Rbn, ca.vertcat(U, V, W))
            xdot = ca.vertcat(self._ode, self._psi_dot, vn[0], vn[1], -vn[2])
            self._functions["full_rhs"] = ca.Function(
                "ornithopter6_full_rhs", [self.t, ca.vertcat(self.x, extra), self.p], [xdot],
                ["t", "x", "p"], ["xdot"])
        return self._functions["full_rhs"]

    @property
    def outputs(self) -> ca.Function:
        """``outputs(t, x, p) -> psi_dot, airspeed, beta, fin_alpha``: heading rate [rad/s],
        |v| [m/s], sideslip asin(V/|v|) [rad] and the fin's angle of attack after the
        sidewash [rad]."""
        U, V, W = self.x[0], self.x[1], self.x[2]
        speed = ca.sqrt(U**2 + V**2 + W**2)
        return self._fn("outputs", [self.t, self.x, self.p],
                        [self._psi_dot, speed, ca.asin(V / speed), self._fin_angle],
                        ["t", "x", "p"], ["psi_dot", "airspeed", "beta", "fin_alpha"])

    @property
    def loads(self) -> ca.Function:
        """``loads(t, x, p) -> F, M, F_wing, M_wing, F_tail, M_tail, F_fin, M_fin``: body-axis
        aerodynamic forces [N] and moments about O [N m] with the solved accelerations."""
        outs = [ca.substitute(e, self._xd, self._ode[:6]) for e in self._loads_expr]
        return self._fn("loads", [self.t, self.x, self.p], outs, ["t", "x", "p"],
                        ["F", "M", "F_wing", "M_wing", "F_tail", "M_tail", "F_fin", "M_fin"])

    @property
    def strip_alpha(self) -> ca.Function:
        """``strip_alpha(t, x, p) -> alpha``: both wings' strip angles of attack atan2(w, u)
        [rad], right wing root to tip, then left."""
        return self._fn("strip_alpha", [self.t, self.x, self.p], [self._strips["alpha"]],
                        ["t", "x", "p"], ["alpha"])

    # ------------------------------------------------------------------ utilities
    def params(self, **values: float) -> np.ndarray:
        """``p_values`` with some entries replaced by name (SI units, radians); an unknown
        name is an InputError (:meth:`~orni_casadi.PeriodicSystem.with_params`)."""
        return np.array(self.system.with_params(**values).p_values, dtype=float)

    def param(self, p: np.ndarray, name: str) -> float:
        """The value of parameter ``name`` in the vector ``p``.

        Parameters
        ----------
        p : array (n_p,)
            Parameter values of this model.
        name : str
            The parameter.
        """
        return float(np.asarray(p, dtype=float)[self.param_names.index(name)])

    def mirror_params(self, p: np.ndarray) -> np.ndarray:
        """The parameters of the mirror-image vehicle: the rudder and the differential
        controls change sign (the geometry is symmetric).

        Parameters
        ----------
        p : array (n_p,)
            Parameter values of this model.
        """
        out = np.array(p, dtype=float)
        for name in ("delta_r", *DIFFERENTIAL_PARAMS):
            if name in self.param_names:
                out[self.param_names.index(name)] *= -1.0
        return out

    def frozen_params(self, p: np.ndarray | None = None) -> np.ndarray:
        """Parameters of the frozen-flapping airplane: every flapping and twisting amplitude
        zero, so the wings stay at their mean dihedral φ0 (and mean twist).

        Parameters
        ----------
        p : array (n_p,), optional
            Parameter values of this model (default ``p_values``).
        """
        out = np.array(self.p_values if p is None else p, dtype=float)
        keep = {"frequency", "phi0", "eta_mean", "phi_eta0"}
        for name in self.kinematics.param_names:
            if name not in keep:
                out[self.param_names.index(name)] = 0.0
        for name in DIFFERENTIAL_PARAMS:
            if name in self.param_names:
                out[self.param_names.index(name)] = 0.0
        return out

    def params_from_longitudinal(self, p4: np.ndarray) -> np.ndarray:
        """This model's parameters with the problem's part replaced by a longitudinal
        model's vector.

        Parameters
        ----------
        p4 : array
            The problem's parameters, in its order (a longitudinal ``p``).
        """
        p4 = np.asarray(p4, dtype=float).ravel()
        n = len(self.problem.param_names())
        if p4.shape != (n,):
            raise InputError(f"p4: expected the problem's {n} parameter values, got {p4.shape}")
        out = np.array(self.p_values, dtype=float)
        out[:n] = p4
        return out

    def values(self, p: np.ndarray | None = None) -> Mapping[str, float]:
        """The parameters by name (SI, radians).

        Parameters
        ----------
        p : array (n_p,), optional
            Parameter values of this model (default ``p_values``).
        """
        return dict(zip(self.param_names, self.p_values if p is None else p, strict=True))

    def __repr__(self) -> str:
        return (f"Ornithopter6({self.problem.name!r}, kinematics="
                f"{type(self.kinematics).__name__}, strips={self.quadrature_points} per wing, "
                f"n_p={len(self.param_names)})")
