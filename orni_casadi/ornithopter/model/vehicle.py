"""The ornithopter: longitudinal rigid-body dynamics with flapping wings, tail and fuselage.

Frames (see ``docs/model.md``): body axes with origin O at the vehicle centre of mass in the
reference configuration (wings flat, φ = 0, η = 0), x forward, y right, z down; inertial X
forward, Z up. States x = (U, W, Q, Θ): body-axis velocity of O [m/s], pitch rate [rad/s], pitch
angle [rad], nose-up positive. The full system appends X, Z (Eq. 14–15).

Equations of motion. The wings move relative to the body in a prescribed way, so the vehicle is
written with its momenta: linear momentum P and angular momentum H_y about O of *all* the mass
(total mass m; each wing represented, strip by strip, by two point masses per section that
reproduce its chordwise centre of mass and radius of gyration), and

    Ṗ|_B + ω × P = F_aero + m g,     Ḣ_y + (v_O × P)_y = M_aero + (m r_G × g)_y,

where r_G is the offset of the CG from O caused by the wing motion. With the wings frozen these
are Eq. (10)–(12) exactly. The aerodynamic loads contain the added-mass terms, which depend on
U̇, Ẇ, Q̇: the residual R(ẋ) = (the three equations above) is affine in ẋ, M = ∂R/∂ẋ is taken
by AD and the 3×3 system M ẋ = −R(0) is solved in SX, so nothing is dropped.

Aerodynamics: the problem's ``[aero].model`` selects Wang's quasi-steady model (:mod:`.aero`),
DeLaurier's modified strip theory (:mod:`.delaurier`) or Wang's section with the wake's lag and
dynamic stall (``"wang-unsteady"``, :mod:`.unsteady`) for the wing strips and the tail. The
unsteady model's wake and separation states follow (U, W, Q, Θ) in the state vector
(:attr:`Ornithopter.state_names`); their rates use the solved accelerations. Both
return loads per unit span in the same section frame, and both make the residual affine in ẋ
(added or apparent mass), so the rest of the vehicle is the same for either.

Every physical number is an entry of the CasADi parameter vector ``p`` (named; see
``model.param_names``), so sensitivities, linearisation and calibration with respect to any of
them come from AD.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from functools import cached_property
from types import MappingProxyType

import casadi as ca
import numpy as np

from ...errors import InputError
from ...system import PeriodicSystem
from .aero import (
    Coefficients,
    helmbold_lift_slope,
    quasi_steady_circulation,
    section_forces,
    section_velocity,
    to_body,
)
from .delaurier import (
    STALL_MODES,
    DeLaurierConstants,
    attached_weight,
    delaurier_section_forces,
    strip_angles,
)
from .kinematics import Kinematics, kinematics_from_spec
from .params import Problem
from .tail import TailLaw, downwash_angle, tail_angle, tail_circulation, tail_forces
from .unsteady import (
    JONES,
    WAKE_STATES,
    StallLag,
    lagged_circulation,
    separation_rhs,
    three_quarter_angle,
    unsteady_section_forces,
    wake_rhs,
)

__all__ = ["BLEND_START", "LOAD_NAMES", "MEAN_TWIST_SAMPLES", "STATE_KINDS", "STATE_NAMES",
           "STATE_UNITS", "Normalization", "Ornithopter", "blend_weight", "previous_name"]

#: The rigid-body states (U, W, Q, Θ), the first four of every model's state vector.
STATE_NAMES = ("U", "W", "Q", "Theta")
STATE_UNITS = ("m/s", "m/s", "rad/s", "rad")
#: What a state of :attr:`Ornithopter.state_kinds` is: the rigid body's, a wake state of
#: Jones' lag, or a Goman–Khrabrov separation state (``[aero].model = "wang-unsteady"``).
STATE_KINDS = ("rigid", "wake", "stall")
#: Outputs of :attr:`Ornithopter.loads` (body axes [N], [N m]; lift/thrust in wind axes [N]).
LOAD_NAMES = ("Fx", "Fz", "My", "Fx_wing", "Fz_wing", "My_wing", "Fx_tail", "Fz_tail",
              "My_tail", "Fx_fuselage", "Fz_fuselage", "My_fuselage", "lift", "thrust")
#: Time samples per period for the cycle-mean twist η̄(r) of DeLaurier's reference angle (exact
#: for kinematics with fewer harmonics than this).
MEAN_TWIST_SAMPLES = 32
#: The parameter of a blending model that holds the time its blends start [s].
BLEND_START = "blend_start"


def previous_name(name: str) -> str:
    """The parameter of a blending model that holds the value ``name`` blends from.

    Parameters
    ----------
    name : str
        A blended parameter.
    """
    return f"{name}_previous"


def blend_weight(u: ca.SX) -> ca.SX:
    """The blend S(u) = u³(10 − 15u + 6u²) from S(0) = 0 to S(1) = 1 (u: cycle fraction).

    Its first and second derivatives vanish at both ends, so a parameter blended with it has
    continuous first and second time derivatives where one blend hands over to the next.

    Parameters
    ----------
    u : casadi.SX or array
        The fraction of the cycle, in [0, 1].
    """
    return u**3 * (10.0 + u * (-15.0 + 6.0 * u))


@dataclass(frozen=True)
class Normalization:
    """The paper's characteristic scales: l0 = 2m/(ρS) [m], V0 = √(g l0) [m/s],
    t0 = √(l0/g) [s], ω0 = 2π/t0 [rad/s] (m total mass, S wing planform of both wings)."""

    l0: float
    V0: float
    t0: float
    omega0: float


class Ornithopter:
    """Ornithopter longitudinal model built once from a :class:`~.params.Problem`.

    Parameters
    ----------
    problem : Problem
        Validated problem (``load_problem``). Its values fill ``p_values``.
    kinematics : Kinematics, optional
        Wing kinematics component; default from ``problem.kinematics.type``. Its parameter names
        must be among the problem's parameters.
    quadrature_points : int, optional
        Gauss–Legendre strips per wing (default ``problem.numerics.quadrature_points``).
    stall_mode : {"smooth", "sharp"}, optional
        DeLaurier's stall switch (default ``problem.aero.stall_mode``): the smooth blend for
        Newton and IPOPT, the sharp ``if_else`` switch for simulation. Wang's model has no stall
        switch and ignores it.
    blend : sequence of str, optional
        Parameters (not ``frequency``) that change smoothly over a flapping cycle instead of
        being constant, for manoeuvres whose controls change from cycle to cycle. Each name
        ``q`` gets a partner parameter ``q_previous`` (:func:`previous_name`), and the model
        gets ``blend_start`` t_s [s]; the model then uses
        q(t) = q_previous + (q − q_previous) S(f (t − t_s)) with S = :func:`blend_weight`
        throughout, before the time derivatives of the kinematics are taken, so φ̇, φ̈, η̇ and
        the power include the change of amplitude. The extra parameters follow the problem's
        in ``param_names`` (q_previous = q, t_s = 0 in ``p_values``: the model of the problem).

    Attributes
    ----------
    system : PeriodicSystem
        ẋ = f(t, x, p) over x = (U, W, Q, Θ), forced with period 1/f.
    t, x, p : casadi.SX
        Time, state and parameter symbols.
    param_names : tuple of str
        Names of the entries of ``p``; ``p_values`` their values from the problem.
    aero_model : str
        ``"wang"``, ``"delaurier"`` or ``"wang-unsteady"`` (``problem.aero.model``).
    state_names, state_units, state_kinds : tuple of str
        The states of ``system``: (U, W, Q, Θ), then with ``"wang-unsteady"`` the wake states
        of the right wing's strips (``wake1_s0`` … root to tip, then ``wake2_s0`` …) and of
        the tail (``wake1_tail``, ``wake2_tail``) [m²/s], and with dynamic stall the attached
        fractions ``sep_s0`` …, ``sep_tail`` (dimensionless); ``state_kinds`` one of
        :data:`STATE_KINDS` per state.
    """

    def __init__(self, problem: Problem, *, kinematics: Kinematics | None = None,
                 quadrature_points: int | None = None, stall_mode: str | None = None,
                 blend: tuple[str, ...] | list[str] = ()) -> None:
        self.problem = problem
        self.aero_model = problem.aero.model
        self.unsteady = self.aero_model == "wang-unsteady"
        self.dynamic_stall = self.unsteady and problem.aero.dynamic_stall
        mode = problem.aero.stall_mode if stall_mode is None else stall_mode
        if mode not in STALL_MODES:
            raise InputError(f"stall_mode: expected one of {list(STALL_MODES)}, got {mode!r}")
        self.stall_mode = mode
        kin = kinematics or kinematics_from_spec(problem.kinematics.type,
                                                 problem.kinematics.values)
        self.kinematics = kin
        names = problem.param_names()
        missing = [n for n in kin.param_names if n not in names]
        if missing:
            raise InputError(f"kinematics: parameters {missing} are not in the problem "
                             f"(problem parameters: {names})")
        n_q = problem.numerics.quadrature_points if quadrature_points is None \
            else int(quadrature_points)
        if n_q < 1:
            raise InputError(f"quadrature_points: expected >= 1, got {n_q}")
        self.quadrature_points = n_q
        blend = tuple(blend)
        bad = [b for b in blend if b not in names or b == "frequency"]
        if bad or len(set(blend)) != len(blend):
            raise InputError(f"blend: {bad or list(blend)} are not distinct problem parameters "
                             "other than frequency (a frequency blend would not keep the "
                             "flapping phase f t)")
        self.blend = blend
        extra = [previous_name(b) for b in blend] + ([BLEND_START] if blend else [])
        clash = [e for e in extra if e in names]
        if clash:
            raise InputError(f"blend: the problem already has parameters {clash}")
        values = problem.param_vector()
        self.param_names = (*names, *extra)
        self.p_values = np.concatenate([values, [values[names.index(b)] for b in blend],
                                        [0.0] if blend else []])
        self.period = 1.0 / problem.kinematics.frequency
        self._functions: dict[str, ca.Function] = {}
        names_, units_, kinds_ = list(STATE_NAMES), list(STATE_UNITS), ["rigid"] * 4
        if self.unsteady:
            for i in range(WAKE_STATES):
                names_ += [f"wake{i + 1}_s{j}" for j in range(n_q)] + []
            names_ += [f"wake{i + 1}_tail" for i in range(WAKE_STATES)]
            units_ += ["m^2/s"] * (WAKE_STATES * (n_q + 1))
            kinds_ += ["wake"] * (WAKE_STATES * (n_q + 1))
            if self.dynamic_stall:
                names_ += [f"sep_s{j}" for j in range(n_q)] + ["sep_tail"]
                units_ += ["1"] * (n_q + 1)
                kinds_ += ["stall"] * (n_q + 1)
        self.state_names, self.state_units = tuple(names_), tuple(units_)
        self.state_kinds = tuple(kinds_)
        self._build()

    # ------------------------------------------------------------------ construction
    def _build(self) -> None:
        """The expression graph: wing strips, tail, fuselage, wing masses, the equations of
        motion solved for the accelerations, the power and the energy bookkeeping."""
        P = {n: ca.SX.sym(n) for n in self.param_names}
        self._P = P
        self.p = ca.vertcat(*[P[n] for n in self.param_names])
        t = ca.SX.sym("t")
        if self.blend:
            # Every use below sees the blended values, so the AD time derivatives of the
            # kinematics include the amplitude's change.
            S = blend_weight(P["frequency"] * (t - P[BLEND_START]))
            P = dict(P)
            for b in self.blend:
                prev = self._P[previous_name(b)]
                P[b] = prev + (self._P[b] - prev) * S
        U, W, Q, Theta = (ca.SX.sym(n) for n in STATE_NAMES)
        x = ca.vertcat(U, W, Q, Theta)
        xd = ca.SX.sym("xdot", 3)  # (U̇, Ẇ, Q̇): the accelerations the added mass depends on
        xdot = ca.vertcat(xd, Q)  # Θ̇ = Q
        # The aerodynamic states (wake, separation) of the unsteady model, after (U, W, Q, Θ).
        z = ca.SX.sym("z", len(self.state_names) - 4)
        self._z = z
        self.t, self.x = t, ca.vertcat(x, z)

        def ddt(expr: ca.SX) -> ca.SX:
            # Total time derivative along the motion, with ẋ = (U̇, Ẇ, Q̇, Q) symbolic (the
            # kinematic quantities it is taken of do not depend on the aerodynamic states).
            return ca.mtimes(ca.jacobian(expr, x), xdot) + ca.jacobian(expr, t)

        rho, g, m, eps = P["rho"], P["g"], P["mass"], P["V_eps"]
        # The aerodynamic states' rates (which may hold xd) and their quasi-steady values, by
        # part: "wing_wake", "tail_wake", "wing_stall", "tail_stall".
        self._z_parts: dict[str, tuple[ca.SX, ca.SX]] = {}
        wing = self._wing_loads(P, t, x, ddt)
        tail = self._tail_loads(P, x, xd, ddt, wing["coefficients"])

        # --- fuselage parasite drag along the CG velocity -------------------------------
        V_O = ca.sqrt(U**2 + W**2 + eps**2)
        q_f = 0.5 * rho * P["fuselage_area"] * P["fuselage_C_D"] * V_O
        Fx_f, Fz_f, My_f = -q_f * U, -q_f * W, ca.SX(0)

        Fx = wing["Fx"] + tail["Fx"] + Fx_f
        Fz = wing["Fz"] + tail["Fz"] + Fz_f
        My = wing["My"] + tail["My"] + My_f

        wm = self._wing_masses(P, t, wing)
        dm, xm, zm, xmd, ymd, zmd = (wm[k] for k in ("dm", "xm", "zm", "xmd", "ymd", "zmd"))
        mrGx, mrGz, mrGxd, mrGzd, dI = (wm[k] for k in ("mrGx", "mrGz", "mrGxd", "mrGzd",
                                                         "dI"))
        # Linear momentum P = m v_O + ω × (m r_G) + m ṙ_G, ω × r = Q (r_z, 0, −r_x)
        Px = m * U + Q * mrGz + mrGxd
        Pz = m * W - Q * mrGx + mrGzd
        # Angular momentum about O (y): m r_G × v_O + Q Σ dm (x² + z²) + Σ dm (r × ṙ)
        Hy = (mrGz * U - mrGx * W) + Q * (P["I_y"] + dI) + 2.0 * ca.dot(dm, zm * xmd - xm * zmd)
        gx, gz = -g * ca.sin(Theta), g * ca.cos(Theta)

        res = ca.vertcat(
            ddt(Px) + Q * Pz - Fx - m * gx,
            ddt(Pz) - Q * Px - Fz - m * gz,
            ddt(Hy) + (W * Px - U * Pz) - My - (mrGz * gx - mrGx * gz),
        )
        Mmat = ca.jacobian(res, xd)
        res0 = ca.substitute(res, xd, ca.SX.zeros(3))
        xd_sol = ca.solve(Mmat, -res0)
        ode = ca.vertcat(xd_sol, Q)
        if self.unsteady:
            order = ["wing_wake", "tail_wake"] + (["wing_stall", "tail_stall"]
                                                  if self.dynamic_stall else [])
            zdot = ca.vertcat(*[self._z_parts[k][0] for k in order])
            self._zdot = zdot  # with the accelerations xd symbolic
            ode = ca.vertcat(ode, ca.substitute(zdot, xd, xd_sol))
            self._z_eq = ca.vertcat(*[self._z_parts[k][1] for k in order])
        else:
            self._zdot = self._z_eq = ca.SX(0, 1)

        self._xd = xd
        self._res = res
        self._Mmat = Mmat
        self._res0 = res0
        self._xd_sol = xd_sol
        self._ode = ode
        self._loads_expr = self._wind_axes(
            [Fx, Fz, My, wing["Fx"], wing["Fz"], wing["My"], tail["Fx"], tail["Fz"], tail["My"],
             Fx_f, Fz_f, My_f], U, W, eps)

        # Actuator power: work rate of the hinge loads through the wings' relative motion =
        # inertial part Σ dm (a − g)·ṙ_rel  −  aerodynamic part Σ (f·ṙ_p + M_s η̇).
        sec = self._wing_sections
        wr, r, wl, fnn, mo = sec["weights"], sec["r"], sec["loads"], sec["fnn"], sec["motion"]
        vx = U + Q * zm + xmd
        vy = ymd
        vz = W - Q * xm + zmd
        ax = ddt(vx) + Q * vz
        ay = ddt(vy)
        az = ddt(vz) - Q * vx
        p_inertial = 2.0 * ca.dot(dm, (ax - gx) * xmd + ay * ymd + (az - gz) * zmd)
        p_aero_on_wing = 2.0 * ca.dot(wr, -r * mo.phi_dot * fnn + wl.M * mo.eta_dot)
        self._power_expr = [p_inertial - p_aero_on_wing, -p_aero_on_wing, p_inertial]

        # Energy bookkeeping (a check of the equations of motion and of the power formula):
        # kinetic energy ½ Σ dm |v_O + ω × r + ṙ|² written with the reference inertia I_y.
        ke = (0.5 * m * (U**2 + W**2) + U * (Q * mrGz + mrGxd) + W * (-Q * mrGx + mrGzd)
              + 0.5 * Q**2 * (P["I_y"] + dI) + Q * 2.0 * ca.dot(dm, zm * xmd - xm * zmd)
              + ca.dot(dm, xmd**2 + ymd**2 + zmd**2))
        de_dt = ddt(ke) - (gx * Px + gz * Pz)  # potential energy rate −g·P
        aero_power = (2.0 * ca.dot(wr, sec["fx"] * wing["V_x"] + fnn * wing["V_n"]
                                   + wl.M * sec["omega_s"])
                      + P["tail_span"] * (tail["fx"] * U + tail["fz"] * (W - Q * tail["x_t"])
                                          + tail["loads"].M * Q)
                      + Fx_f * U + Fz_f * W)
        self._energy_expr = [ke, de_dt, aero_power]

    def _wing_loads(self, P: dict, t: ca.SX, x: ca.SX, ddt: Callable) -> dict:
        """Strip loads of the right wing (the left one is its mirror image) and their sums
        over both wings, in body axes; records the strips and the tip angles."""
        pr = self.problem
        U, W, Q, _ = (x[i] for i in range(4))
        rho, k_am, eps = P["rho"], P["added_mass_factor"], P["V_eps"]
        delaurier = self.aero_model == "delaurier"
        co = None
        if delaurier:
            dl = DeLaurierConstants(*(P[k] for k in ("alpha0", "eta_s", "stall_angle", "C_dcf",
                                                      "C_df", "C_mac", "blend_width")))
            omega_f = 2.0 * ca.pi * P["frequency"]
        else:
            # C_R = C_T: Theodorsen's three-quarter-chord rule at the lift slope in use.
            c_r = P["C_T"] if pr.aero.rotational_lift == "three_quarter_chord" else P["C_R"]
            co = Coefficients(P["C_T"], c_r, P["C_D0"], P["C_D90"])

        xi, wq = np.polynomial.legendre.leggauss(self.quadrature_points)
        s_np = 0.5 * (xi + 1.0)
        s = ca.SX(ca.DM(s_np))
        R = 0.5 * P["span"]
        cbar = P["wing_area"] / P["span"]
        r = R * s
        wr = R * ca.SX(ca.DM(0.5 * wq))  # quadrature weights in metres
        if pr.wing.chord_shape == "rectangular":
            chord = cbar * ca.SX.ones(self.quadrature_points)
        else:  # elliptic, same area
            chord = (4.0 * cbar / np.pi) * ca.SX(ca.DM(np.sqrt(1.0 - s_np**2)))
        self._strips = MappingProxyType({"s": s_np, "weights": 0.5 * wq})

        mo = self.kinematics.evaluate(t, s, P)
        phi_tip, eta_tip = self.kinematics.angles(t, ca.SX(1.0), P)
        self._angles_expr = [phi_tip, mo.phi_dot, eta_tip]
        phi, phid = mo.phi, mo.phi_dot
        theta = P["i_w"] + mo.eta
        cphi, sphi = ca.cos(phi), ca.sin(phi)
        x_w = P["x_w"]
        p_z = -r * sphi  # quarter-chord point (x_w, r cos φ, −r sin φ)
        V_x = U - Q * r * sphi
        V_n = (W - Q * x_w) * cphi - r * phid
        u, w = section_velocity(V_x, V_n, theta)
        om = Q * cphi + mo.eta_dot
        if delaurier:
            # Reference (steady) motion: the body's velocity seen by the section at its mean
            # twist, without the flapping and twisting rates; the rest is DeLaurier's α.
            n_mean = MEAN_TWIST_SAMPLES
            eta_bar = sum(self.kinematics.angles(j / (n_mean * P["frequency"]), s, P)[1]
                          for j in range(n_mean)) / n_mean
            th_bar = P["i_w"] + eta_bar
            V_nb = (W - Q * x_w) * cphi
            w_ref = V_x * ca.sin(th_bar) + V_nb * ca.cos(th_bar) + 0.5 * chord * Q * cphi
            _, _, a_rel = strip_angles(w, om, forward_speed=V_x, w_ref=w_ref, chord=chord,
                                       V_eps=eps)
            wl = delaurier_section_forces(
                u, w, om, forward_speed=V_x, w_ref=w_ref,
                alpha_rel_dot=ca.jacobian(a_rel, t),  # along the prescribed motion, x frozen
                w_half_dot=ddt(w + 0.25 * chord * om), omega_s_dot=ddt(om), chord=chord,
                rho=rho, aspect_ratio=P["span"]**2 / P["wing_area"], omega=omega_f,
                constants=dl, added_mass_factor=k_am, V_eps=eps, stall_mode=self.stall_mode)
        elif self.unsteady:
            wl = self._unsteady_strips(P, u, w, om, ddt, chord, co)
        else:
            wl = section_forces(u, w, om, ddt(w + 0.25 * chord * om), ddt(om), chord=chord,
                                rho=rho, coefficients=co, added_mass_factor=k_am, V_eps=eps)
        fx, fnn = to_body(wl.F_c, wl.F_n, theta)
        fz = fnn * cphi
        my = p_z * fx - x_w * fz + wl.M * cphi
        self._wing_sections = dict(u=u, w=w, omega_s=om, loads=wl, fx=fx, fz=fz, fnn=fnn,
                                   theta=theta, r=r, chord=chord, weights=wr, phi=phi,
                                   motion=mo)
        # Both wings: x/z forces and pitching moments double, y-forces cancel.
        return {"Fx": 2.0 * ca.dot(wr, fx), "Fz": 2.0 * ca.dot(wr, fz),
                "My": 2.0 * ca.dot(wr, my), "V_x": V_x, "V_n": V_n, "coefficients": co}

    def _stall_lag(self, P: dict) -> StallLag:
        return StallLag(P["wing_stall_angle"], P["wing_stall_width"], P["stall_tau1"],
                        P["stall_tau2"])

    def _unsteady_strips(self, P: dict, u: ca.SX, w: ca.SX, om: ca.SX, ddt: Callable,
                         chord: ca.SX, co: Coefficients):
        """The strips' loads with Jones' wake lag (and Goman–Khrabrov stall) on their
        circulation (:mod:`.unsteady`); records the states' rates and quasi-steady values."""
        n_q, z = self.quadrature_points, self._z
        wake = [z[i * n_q:(i + 1) * n_q] for i in range(WAKE_STATES)]
        eps = P["V_eps"]
        if self.dynamic_stall:
            first = WAKE_STATES * (n_q + 1)
            attached = z[first:first + n_q]
        else:
            attached = 1.0
        wl, wake_dot = unsteady_section_forces(
            u, w, om, ddt(w + 0.25 * chord * om), ddt(om), wake, attached, chord=chord,
            rho=P["rho"], coefficients=co, added_mass_factor=P["added_mass_factor"], V_eps=eps)
        speed = wl.speed
        g_qs = quasi_steady_circulation(u, w, om, speed, chord=chord, coefficients=co)
        self._z_parts["wing_wake"] = (ca.vertcat(*wake_dot),
                                      ca.vertcat(*([g_qs] * WAKE_STATES)))
        if self.dynamic_stall:
            st = self._stall_lag(P)
            a34 = three_quarter_angle(u, w, om, chord)
            self._z_parts["wing_stall"] = (
                separation_rhs(attached, a34, ddt(a34), speed, chord, st),
                attached_weight(a34, st.stall_angle, st.stall_width))
        return wl

    def _tail_loads(self, P: dict, x: ca.SX, xd: ca.SX, ddt: Callable,
                    co: Coefficients | None) -> dict:
        """Loads of the tail in body axes: a low-aspect-ratio flat plate with stall at x_t
        (:mod:`.tail`), the same law under either wing model; incidence i_t + τ δ_e; the
        wing's downwash turns the flow it sees by ε = ε0 + (dε/dα) α_w, α_w the wing root's
        angle from the body motion."""
        U, W, Q, _ = (x[i] for i in range(4))
        rho, k_am, eps = P["rho"], P["added_mass_factor"], P["V_eps"]
        c_t = P["tail_area"] / P["tail_span"]
        ar_t = P["tail_span"]**2 / P["tail_area"]
        th_t = P["i_t"] + P["elevator_effectiveness"] * P["delta_e"]
        x_t = P["x_t"]
        u_t, w_t = section_velocity(U, W - Q * x_t, th_t)
        if self.problem.tail.lift_slope == "helmbold":
            tail_slope = helmbold_lift_slope(ar_t)
        else:  # the wing section's 2-D slope
            tail_slope = 2.0 * ca.pi if co is None else 2.0 * co.C_T
        alpha_wing = P["i_w"] + ca.atan2(W - Q * P["x_w"], U)
        eps_dw = downwash_angle(alpha_wing, gradient=P["downwash_gradient"],
                                angle0=P["downwash_angle"])
        law = TailLaw(tail_slope, P["tail_stall_angle"], P["tail_stall_width"],
                      P["tail_C_N90"], P["tail_C_D0"])
        unsteady = {}
        if self.unsteady:
            # Jones' wake lag on the attached plate's circulation, Goman–Khrabrov's on its
            # stall weight (the tail's own stall angle and width, the wing's time constants).
            n_q, z = self.quadrature_points, self._z
            wake = [z[WAKE_STATES * n_q + i] for i in range(WAKE_STATES)]
            g_qs = tail_circulation(u_t, w_t, Q, chord=c_t, slope=tail_slope, epsilon=eps_dw)
            u_e = u_t * ca.cos(eps_dw) + (w_t + 0.5 * c_t * Q) * ca.sin(eps_dw)
            w_e = (w_t + 0.5 * c_t * Q) * ca.cos(eps_dw) - u_t * ca.sin(eps_dw)
            speed = ca.sqrt(u_e**2 + w_e**2 + eps**2)
            unsteady["circulation"] = lagged_circulation(g_qs, wake, JONES)
            self._z_parts["tail_wake"] = (ca.vertcat(*wake_rhs(g_qs, wake, speed, c_t)),
                                          ca.vertcat(*([g_qs] * WAKE_STATES)))
            if self.dynamic_stall:
                x_s = z[WAKE_STATES * (n_q + 1) + n_q]
                a_t = ca.atan2(w_e, u_e)
                st = StallLag(P["tail_stall_angle"], P["tail_stall_width"], P["stall_tau1"],
                              P["stall_tau2"])
                unsteady["attached"] = x_s
                self._z_parts["tail_stall"] = (
                    separation_rhs(x_s, a_t, ddt(a_t), speed, c_t, st),
                    attached_weight(a_t, st.stall_angle, st.stall_width))
        tl = tail_forces(u_t, w_t, Q, ddt(w_t) + 0.25 * c_t * xd[2], xd[2], chord=c_t,
                         rho=rho, law=law, epsilon=eps_dw, added_mass_factor=k_am, V_eps=eps,
                         **unsteady)
        self._tail_angles_expr = [tail_angle(u_t, w_t, Q, chord=c_t, epsilon=eps_dw), eps_dw]
        self._tail_slope = tail_slope
        fx_t, fz_t = to_body(tl.F_c, tl.F_n, th_t)
        return {"Fx": P["tail_span"] * fx_t, "Fz": P["tail_span"] * fz_t,
                "My": P["tail_span"] * (-x_t * fz_t + tl.M), "fx": fx_t, "fz": fz_t,
                "loads": tl, "x_t": x_t}

    def _wing_masses(self, P: dict, t: ca.SX, wing: dict) -> dict:
        """The wings' mass as two point masses per strip section, and the first and second
        moments about O they add (both wings), with their rates along the prescribed motion.

        Section CG at wing_cg_offset·c behind the quarter chord; the two points sit
        ±wing_gyration·c from it along the chord, which reproduces the chordwise radius of
        gyration (the strip's inertia about its span axis and about its normal)."""
        sec = self._wing_sections
        chord, r, wr, phi, theta = (sec[k] for k in ("chord", "r", "weights", "phi", "theta"))
        x_w = P["x_w"]
        mu_w = P["wing_mass"] * (wr * chord) / ca.dot(wr, chord)  # mass per strip, sums to m_w
        a_pts = ca.vertcat(P["wing_cg_offset"] - P["wing_gyration"],
                           P["wing_cg_offset"] + P["wing_gyration"])

        def points(phi_, theta_):
            a = ca.kron(a_pts, ca.SX.ones(self.quadrature_points))
            cc = ca.vertcat(chord, chord)
            th = ca.vertcat(theta_, theta_)
            rr = ca.vertcat(r, r)
            # r_m = p − a c e_c, e_c = (cos θ, −sin θ sin φ, −sin θ cos φ)
            xm = x_w - a * cc * ca.cos(th)
            ym = rr * ca.cos(phi_) + a * cc * ca.sin(th) * ca.sin(phi_)
            zm = -rr * ca.sin(phi_) + a * cc * ca.sin(th) * ca.cos(phi_)
            return xm, ym, zm

        xm, ym, zm = points(phi, theta)
        xm0, _, zm0 = points(ca.SX(0), P["i_w"] * ca.SX.ones(self.quadrature_points))
        dm = 0.5 * ca.vertcat(mu_w, mu_w)
        xmd, ymd, zmd = (ca.jacobian(e, t) for e in (xm, ym, zm))  # prescribed: t only
        # Both wings (mirror: x, z double, y cancels).
        return {"dm": dm, "xm": xm, "zm": zm, "xmd": xmd, "ymd": ymd, "zmd": zmd,
                "mrGx": 2.0 * ca.dot(dm, xm - xm0), "mrGz": 2.0 * ca.dot(dm, zm - zm0),
                "mrGxd": 2.0 * ca.dot(dm, xmd), "mrGzd": 2.0 * ca.dot(dm, zmd),
                "dI": 2.0 * ca.dot(dm, xm**2 + zm**2 - xm0**2 - zm0**2)}

    @staticmethod
    def _wind_axes(body: list[ca.SX], U: ca.SX, W: ca.SX, eps: ca.SX) -> list[ca.SX]:
        Fx, Fz = body[0], body[1]
        V = ca.sqrt(U**2 + W**2 + eps**2)
        thrust = (Fx * U + Fz * W) / V  # along the velocity of O
        lift = (Fx * W - Fz * U) / V  # perpendicular to it, up
        return [*body, lift, thrust]

    # ------------------------------------------------------------------ public Functions
    @property
    def strips(self) -> Mapping[str, np.ndarray]:
        """The wing's strips: ``"s"`` the stations y/R in (0, 1), ``"weights"`` their quadrature
        weights in y/R (Gauss–Legendre on the half span; they sum to 1)."""
        return self._strips

    @cached_property
    def system(self) -> PeriodicSystem:
        """The forced system ẋ = f(t, x, p), x = (U, W, Q, Θ) (and the aerodynamic states of
        the unsteady model, :attr:`state_names`), period 1/f.

        The period is the expression 1/frequency of the parameters, so the flapping frequency
        is a continuation parameter and new parameter values carry their period.
        """
        return PeriodicSystem(
            x=self.x, ode=self._ode, t=self.t, p=self.p, p_values=self.p_values,
            period=1.0 / self._P["frequency"], state_names=list(self.state_names),
            state_units=list(self.state_units),
            param_names=list(self.param_names), name="ornithopter",
        )

    def _fn(self, key: str, ins: list, outs: list, in_names: list[str],
            out_names: list[str]) -> ca.Function:
        if key not in self._functions:
            self._functions[key] = ca.Function(f"ornithopter_{key}", ins, outs, in_names, out_names)
        return self._functions[key]

    @property
    def n_x(self) -> int:
        """The number of states of :attr:`system` (4 with the quasi-steady models)."""
        return len(self.state_names)

    @property
    def aero_state_equilibrium(self) -> ca.Function:
        """``aero_state_equilibrium(t, x, p) -> z``: the aerodynamic states' quasi-steady
        values at the rigid-body state x[:4] and time t (wake states at the quasi-steady
        circulation, separation states at the static attached fraction); empty for the
        quasi-steady models."""
        return self._fn("aero_state_equilibrium", [self.t, self.x, self.p], [self._z_eq],
                        ["t", "x", "p"], ["z"])

    def extend_state(self, x: np.ndarray, t: float = 0.0,
                     p: np.ndarray | None = None) -> np.ndarray:
        """A state of :attr:`system` from the rigid-body state (U, W, Q, Θ) at time t: the
        aerodynamic states at their quasi-steady values (:attr:`aero_state_equilibrium`);
        ``x`` itself when it has all :attr:`n_x` entries already.

        Parameters
        ----------
        x : array (4,) or (n_x,)
            The state [SI].
        t : float
            Time [s].
        p : array, optional
            Parameter values (default ``p_values``).
        """
        x = np.asarray(x, dtype=float).ravel()
        if x.size == self.n_x:
            return x.copy()
        if x.size != 4:
            raise InputError(f"x: expected (U, W, Q, Theta) or all {self.n_x} states, got "
                             f"{x.size} values")
        full = np.concatenate([x, np.zeros(self.n_x - 4)])
        pv = self.p_values if p is None else np.asarray(p, dtype=float)
        z = np.asarray(self.aero_state_equilibrium(t, full, pv), dtype=float).ravel()
        return np.concatenate([x, z])

    @property
    def rhs(self) -> ca.Function:
        """``rhs(t, x, p) -> xdot`` over the states (same as ``system.f``)."""
        return self._fn("rhs", [self.t, self.x, self.p], [self._ode], ["t", "x", "p"], ["xdot"])

    @property
    def full_rhs(self) -> ca.Function:
        """``full_rhs(t, x, p) -> xdot`` over (U, W, Q, Θ, X, Z), X forward, Z up
        (Eq. 14–15), then the unsteady model's aerodynamic states (as in :attr:`system`)."""
        if "full_rhs" not in self._functions:
            X, Z = ca.SX.sym("X"), ca.SX.sym("Z")
            U, W, Th = self.x[0], self.x[1], self.x[3]
            x6 = ca.vertcat(self.x[:4], X, Z, self.x[4:])
            xdot6 = ca.vertcat(self._ode[:4], U * ca.cos(Th) + W * ca.sin(Th),
                               U * ca.sin(Th) - W * ca.cos(Th), self._ode[4:])
            self._functions["full_rhs"] = ca.Function("ornithopter_full_rhs", [self.t, x6, self.p],
                                                  [xdot6], ["t", "x", "p"], ["xdot"])
        return self._functions["full_rhs"]

    @property
    def loads(self) -> ca.Function:
        """``loads(t, x, p) -> Fx, Fz, My, Fx_wing, …, lift, thrust`` (see ``LOAD_NAMES``).

        Aerodynamic loads in body axes [N], [N m] about the reference CG O (Fz positive down,
        My nose-up), including the added-mass reactions evaluated with the solved ẋ; their
        wing, tail and fuselage parts; total lift and thrust in the wind axes of O's velocity
        [N] (lift perpendicular, up; thrust along the velocity).
        """
        outs = [ca.substitute(e, self._xd, self._xd_sol) for e in self._loads_expr]
        return self._fn("loads", [self.t, self.x, self.p], outs, ["t", "x", "p"],
                        list(LOAD_NAMES))

    @property
    def aero_loads(self) -> ca.Function:
        """``aero_loads(t, x, xdot, p) -> …`` as :attr:`loads`, with the body accelerations
        given (``xdot`` = (U̇, Ẇ, Q̇, Θ̇); Θ̇ is not used). ``xdot = 0`` is a sting."""
        xdot = ca.SX.sym("xdot_in", 4)
        outs = [ca.substitute(e, self._xd, xdot[:3]) for e in self._loads_expr]
        return self._fn("aero_loads", [self.t, self.x, xdot, self.p], outs,
                        ["t", "x", "xdot", "p"], list(LOAD_NAMES))

    @property
    def aero_state_rates(self) -> ca.Function:
        """``aero_state_rates(t, x, xdot, p) -> zdot``: the rates of the aerodynamic states
        (wake, separation) of the unsteady model with the body accelerations given
        (``xdot`` = (U̇, Ẇ, Q̇, Θ̇); ``xdot = 0`` is a sting); empty for the quasi-steady
        models."""
        xdot = ca.SX.sym("xdot_in", 4)
        out = ca.substitute(self._zdot, self._xd, xdot[:3])
        return self._fn("aero_state_rates", [self.t, self.x, xdot, self.p], [out],
                        ["t", "x", "xdot", "p"], ["zdot"])

    @property
    def strip_kinematics(self) -> ca.Function:
        """``strip_kinematics(t, x, p) -> alpha_phi``: the right wing's strip angles of attack
        atan2(w, u) at the quarter chord [rad] (one per strip, root to tip) followed by the
        flapping angle φ [rad] (a column of ``quadrature_points + 1`` entries)."""
        ws = self._wing_sections
        out = ca.vertcat(ca.atan2(ws["w"], ws["u"]), ca.SX(ws["phi"]))
        return self._fn("strip_kinematics", [self.t, self.x, self.p], [out], ["t", "x", "p"],
                        ["alpha_phi"])

    @property
    def tail_angles(self) -> ca.Function:
        """``tail_angles(t, x, p) -> alpha_tail, epsilon``: the tail's angle of attack after
        the wing's downwash, at its three-quarter chord [rad], and the downwash angle ε [rad]
        (:mod:`.tail`)."""
        return self._fn("tail_angles", [self.t, self.x, self.p], self._tail_angles_expr,
                        ["t", "x", "p"], ["alpha_tail", "epsilon"])

    @property
    def wing_angles(self) -> ca.Function:
        """``wing_angles(t, p) -> phi, phi_dot, eta_tip``: the prescribed flapping angle φ
        [rad], its rate φ̇ as the model uses it [rad/s] and the tip twist η(R) [rad] (with the
        blends of a blending model)."""
        return self._fn("wing_angles", [self.t, self.p], self._angles_expr, ["t", "p"],
                        ["phi", "phi_dot", "eta_tip"])

    @property
    def implicit(self) -> ca.Function:
        """``implicit(t, x, xdot, p) -> residual``: M(x, t) ẋ − F(x, t) (rows: x-force [N],
        z-force [N], moment about O [N m], Θ̇ − Q [rad/s], then the aerodynamic states'
        ż − g(t, x, ẋ)); zero on the solution."""
        xdot = ca.SX.sym("xdot_in", self.n_x)
        r = ca.vertcat(ca.substitute(self._res, self._xd, xdot[:3]),
                       xdot[3] - self.x[2],
                       xdot[4:] - ca.substitute(self._zdot, self._xd, xdot[:3]))
        return self._fn("implicit", [self.t, self.x, xdot, self.p], [r],
                        ["t", "x", "xdot", "p"], ["residual"])

    @property
    def mass_matrix(self) -> ca.Function:
        """``mass_matrix(t, x, p) -> M, F`` with M ẋ = F (n_x×n_x and n_x×1; M holds the
        rigid-body and wing mass, the pitch inertia and the added-mass coupling, and the unit
        rows of Θ and of the aerodynamic states)."""
        M = ca.diagcat(self._Mmat, ca.SX.eye(self.n_x - 3))
        F = ca.vertcat(-self._res0, self.x[2], self._ode[4:])
        return self._fn("mass_matrix", [self.t, self.x, self.p], [M, F], ["t", "x", "p"],
                        ["M", "F"])

    @property
    def power(self) -> ca.Function:
        """``power(t, x, p) -> power, power_aero, power_inertial`` [W], both wings.

        Mechanical power the flapping and twisting actuators deliver to the wings, the work
        rate of the hinge loads through the wings' motion relative to the body:
        power = Σ dm (a − g)·ṙ_rel − Σ_strips (f_aero·ṙ_p + M_s η̇) dr, where a is a wing mass
        point's inertial acceleration (solved ẋ), ṙ_rel its velocity relative to the body, f_aero
        the section force at the quarter chord p (ṙ_p = −r φ̇ n) and M_s its section moment.
        ``power_aero`` is the second term (work done against the air), ``power_inertial`` the
        first (its mean over a period is ≈ 0 on a periodic orbit). Negative values are power
        returned by the wings; take the positive part for an actuator without recovery.
        """
        outs = [ca.substitute(e, self._xd, self._xd_sol) for e in self._power_expr]
        return self._fn("power", [self.t, self.x, self.p], outs, ["t", "x", "p"],
                        ["power", "power_aero", "power_inertial"])

    @property
    def energy(self) -> ca.Function:
        """``energy(t, x, p) -> kinetic, dE_dt, aero_power`` [J], [W], [W].

        Kinetic energy of the whole vehicle (wings included), the rate of kinetic plus
        potential energy along the solved motion, and the power of all aerodynamic loads at
        their points of application. Energy balance: ``dE_dt = aero_power + power``.
        """
        outs = [ca.substitute(e, self._xd, self._xd_sol) for e in self._energy_expr]
        return self._fn("energy", [self.t, self.x, self.p], outs, ["t", "x", "p"],
                        ["kinetic", "dE_dt", "aero_power"])

    @property
    def flight_path(self) -> ca.Function:
        """``flight_path(t, x, p) -> Xdot, Zdot, gamma, alpha, airspeed``: inertial velocity
        (X forward, Z up) [m/s], flight-path angle γ = atan2(Ż, Ẋ) [rad], body angle of
        attack α = atan2(W, U) [rad], |V| [m/s]."""
        U, W, Th = self.x[0], self.x[1], self.x[3]
        Xd = U * ca.cos(Th) + W * ca.sin(Th)
        Zd = U * ca.sin(Th) - W * ca.cos(Th)
        return self._fn("flight_path", [self.t, self.x, self.p],
                        [Xd, Zd, ca.atan2(Zd, Xd), ca.atan2(W, U), ca.sqrt(U**2 + W**2)],
                        ["t", "x", "p"], ["Xdot", "Zdot", "gamma", "alpha", "airspeed"])

    # ------------------------------------------------------------------ utilities
    def tail_lift_slope(self, p: np.ndarray | None = None) -> float:
        """The tail's lift slope before downwash [1/rad]: Helmbold's (or the section's 2·C_T
        with ``[tail] lift_slope = "section"``) for Wang's model, 2π AR/(2 + AR) for
        DeLaurier's.

        Parameters
        ----------
        p : ndarray, optional
            Parameter vector (default ``p_values``).
        """
        fn = self._fn("tail_slope", [self.p], [ca.SX(self._tail_slope)], ["p"], ["slope"])
        return float(fn(self.p_values if p is None else p))

    def normalization(self, p: Mapping[str, float] | None = None) -> Normalization:
        """The paper's scales l0, V0, t0, ω0 for the problem's (or the given) values.

        Parameters
        ----------
        p : mapping name -> float, optional
            Parameter values (SI) that replace the problem's.

        Returns
        -------
        Normalization
        """
        vals = dict(zip(self.param_names, self.p_values, strict=True))
        if p:
            vals.update(p)
        l0 = 2.0 * vals["mass"] / (vals["rho"] * vals["wing_area"])
        g = vals["g"]
        t0 = float(np.sqrt(l0 / g))
        return Normalization(l0=l0, V0=float(np.sqrt(g * l0)), t0=t0, omega0=2.0 * np.pi / t0)

    def params(self, **values: float) -> np.ndarray:
        """``p_values`` with some entries replaced by name (SI units, radians); an unknown
        name is an InputError (:meth:`~orni_casadi.PeriodicSystem.with_params`)."""
        return np.array(self.system.with_params(**values).p_values, dtype=float)

    def blending(self, names: tuple[str, ...] | list[str]) -> Ornithopter:
        """This vehicle with the parameters ``names`` blended over each cycle (see ``blend``);
        itself when ``names`` is empty.

        Parameters
        ----------
        names : sequence of str
            The blended parameters.
        """
        names = tuple(names)
        if names == self.blend:
            return self
        return Ornithopter(self.problem, kinematics=self.kinematics,
                           quadrature_points=self.quadrature_points, stall_mode=self.stall_mode,
                           blend=names)

    def embed_params(self, p: np.ndarray) -> np.ndarray:
        """A parameter vector of the problem (without the blend parameters) as one of this
        model: each ``q_previous`` = q and ``blend_start`` = 0, i.e. nothing blended.

        Parameters
        ----------
        p : array (len(problem parameters),)
            Parameter values in the problem's order.
        """
        p = np.asarray(p, dtype=float).ravel()
        n = len(self.param_names) - len(self.blend) - (1 if self.blend else 0)
        if p.shape != (n,):
            raise InputError(f"p: expected the problem's {n} parameter values, got "
                             f"{p.shape}")
        idx = [self.param_names.index(b) for b in self.blend]
        return np.concatenate([p, p[idx], [0.0] if self.blend else []])

    def system_with(self, **values: float) -> PeriodicSystem:
        """:attr:`system` with some parameter values changed (SI, radians); a new
        ``frequency`` also sets the period 1/f.

        Raises
        ------
        InputError
            An unknown parameter, or a value the problem file would refuse (a negative
            mass, an angle out of its range, an input outside its ``[control.limits]``;
            :meth:`Problem.check_values <.params.Problem.check_values>`).
        """
        p = self.params(**values)
        self.problem.check_values(values, what="system_with")
        return self.system.replace(p_values=p)

    @property
    def initial_state(self) -> np.ndarray | None:
        """The problem file's ``[initial_state]`` (U, W, Q, Θ) or None."""
        st = self.problem.initial_state
        return None if st is None else np.array(st, dtype=float)

    def __repr__(self) -> str:
        aero = self.aero_model + (f"/{self.stall_mode}" if self.aero_model == "delaurier" else
                                  "+stall" if self.dynamic_stall else "")
        return (f"Ornithopter({self.problem.name!r}, aero={aero}, "
                f"kinematics={type(self.kinematics).__name__}, "
                f"strips={self.quadrature_points}, n_p={len(self.param_names)}"
                + (f", blend={list(self.blend)})" if self.blend else ")"))
