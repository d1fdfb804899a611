"""Lateral-directional flight of the six-degree-of-freedom ornithopter (:mod:`..model.vehicle6`).

* :func:`symmetric_trim`: the longitudinal trim as a six-degree-of-freedom orbit (it is one,
  exactly) and its monodromy, whose longitudinal and lateral blocks decouple.
* :func:`lateral_stability`: the Floquet multipliers of the lateral block (V, P, R, Φ) named
  roll, spiral and Dutch roll by their eigenvectors, beside the lateral modes of the
  frozen-flapping airplane (wings held at their mean dihedral, untwisted).
* :func:`turn`: a turning trim, the periodic orbit of the eight body states whose heading
  advances by Ψ̇·T each cycle, with the rudder the unknown that sets the mean turn rate (and,
  for a coordinated turn, a differential wing control that zeroes the mean side force).

Everything composes the generic engine (:func:`orni_casadi.find_periodic_orbit`); the controls
are found by Newton–Broyden steps on the orbit's cycle means around it, each orbit
warm-started from the previous one.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ...discretization import Shooting
from ...errors import InputError
from ...orbits import PeriodicOrbit, find_periodic_orbit
from ..model.vehicle6 import (
    DIFFERENTIAL_PARAMS,
    LATERAL,
    LONGITUDINAL,
    Ornithopter6,
    embed_longitudinal,
)
from .trim import Trim

__all__ = ["COORDINATIONS", "LateralMode", "LateralStability", "Turn", "cycle_means6",
           "lateral_multipliers", "lateral_stability", "symmetric_trim", "turn"]

#: Largest |mean sideslip| [rad] and |mean bank| [rad] of a turn inside the validity envelope.
MAX_SIDESLIP = np.radians(15.0)
MAX_BANK = np.radians(60.0)


def _shooting(model: Ornithopter6) -> Shooting:
    nm = model.problem.numerics
    return Shooting(segments=nm.shooting_segments, integrator=nm.integrator,
                    steps=nm.steps_per_segment)


def symmetric_trim(model: Ornithopter6, trim4: Trim) -> PeriodicOrbit:
    """The longitudinal trim as an orbit of the six-degree-of-freedom model.

    The nodes (U, 0, W, 0, Q, 0, 0, Θ) of ``trim4`` solve the shooting equations of the
    symmetric vehicle (V = P = R = Φ = 0 stays zero); Newton checks that and returns the orbit
    with its 8×8 segment matrices.

    Parameters
    ----------
    model : Ornithopter6
        The vehicle (same problem as ``trim4``).
    trim4 : Trim
        A converged longitudinal trim (:func:`~.trim.trim`).
    """
    if not trim4.converged:
        raise InputError("trim4: expected a converged longitudinal trim")
    p = model.params_from_longitudinal(trim4.orbit.p_values)
    return find_periodic_orbit(model.system.replace(p_values=p),
                               embed_longitudinal(trim4.orbit.nodes),
                               discretization=_shooting(model), tol=model.problem.numerics.tol,
                               t0=trim4.orbit.t0)


def cycle_means6(model: Ornithopter6, orbit: PeriodicOrbit, samples: int = 10) -> dict:
    """Cycle means of an orbit: speed |v| [m/s], bank Φ [rad], heading rate Ψ̇ [rad/s],
    sideslip β [rad], pitch Θ [rad], the side load factor n_y = F_y/(m g) of the
    aerodynamic force and the largest fin angle of attack [rad].

    The periodic trapezoidal rule on the orbit's own flow samples (spectrally accurate for a
    smooth periodic integrand).

    Parameters
    ----------
    model : Ornithopter6
        The vehicle.
    orbit : PeriodicOrbit
        A converged orbit of ``model.system``.
    samples : int
        Samples per shooting segment.
    """
    t, xs = orbit.trajectory(samples)
    t, xs = t[:-1], xs[:-1]
    out = np.array(model.outputs.map(len(t))(t[None, :], xs.T, orbit.p_values))
    loads = model.loads.map(len(t))(t[None, :], xs.T, orbit.p_values)
    mg = model.param(orbit.p_values, "mass") * model.param(orbit.p_values, "g")
    return {"speed": float(np.mean(out[1])), "bank": float(np.mean(xs[:, 6])),
            "side_load_factor": float(np.mean(np.array(loads[0])[1])) / mg,
            "turn_rate": float(np.mean(out[0])), "sideslip": float(np.mean(out[2])),
            "pitch": float(np.mean(xs[:, 7])), "max_fin_alpha": float(np.max(np.abs(out[3]))),
            "state_mean": np.mean(xs, axis=0)}


# ---------------------------------------------------------------------------- lateral modes
@dataclass(frozen=True)
class LateralMode:
    """One lateral mode: its ``name`` ("roll", "spiral", "Dutch roll" or "lateral"), the
    Floquet ``multiplier`` μ, the exponent ln(μ)/T [1/s] and the scaled eigenvector
    (β = V/V̄, p̂ = P b/(2V̄), r̂ = R b/(2V̄), Φ) ``shape`` (unit norm)."""

    name: str
    multiplier: complex
    exponent: complex
    shape: np.ndarray


@dataclass(frozen=True, eq=False)
class LateralStability:
    """The lateral block of a symmetric orbit's monodromy and its modes.

    Attributes
    ----------
    monodromy : ndarray (8, 8)
        The six-degree-of-freedom monodromy matrix at node 0.
    lateral_block, longitudinal_block : ndarray (4, 4)
        Its (V, P, R, Φ) and (U, W, Q, Θ) blocks.
    coupling : float
        Largest entry of the two off-diagonal blocks (zero for symmetric flight).
    modes : list of LateralMode
        The lateral multipliers with their names.
    frozen : list of LateralMode
        The frozen-flapping airplane's lateral modes: eigenvalues λ of the lateral block of
        the Jacobian at the cycle-mean state, wings at their mean dihedral and untwisted;
        ``multiplier`` = exp(λT) for comparison, ``exponent`` = λ.
    period : float
        T [s].
    """

    monodromy: np.ndarray
    lateral_block: np.ndarray
    longitudinal_block: np.ndarray
    coupling: float
    modes: list[LateralMode]
    frozen: list[LateralMode]
    period: float
    frozen_jacobian: np.ndarray = field(repr=False, default=None)

    def table(self) -> str:
        """The modes beside the frozen airplane's, one line each."""
        head = (f"{'mode':>11}  {'multiplier':>24}  {'|mu|':>9}  {'exponent [1/s]':>20}  "
                f"{'frozen airplane [1/s]':>22}")
        lines = [head, "-" * len(head)]
        frozen = list(self.frozen)

        def cplx(z: complex, digits: str) -> str:
            return f"{z.real:+{digits}}{z.imag:+{digits}}i"

        for m in self.modes:
            fz = next((f for f in frozen if f.name == m.name
                       and np.sign(f.exponent.imag) == np.sign(m.exponent.imag)), None)
            if fz is not None:
                frozen.remove(fz)
            ftxt = "-" if fz is None else cplx(fz.exponent, ".4g")
            lines.append(f"{m.name:>11}  {cplx(m.multiplier, '.6f'):>24}  "
                         f"{abs(m.multiplier):9.4g}  {cplx(m.exponent, '.4g'):>20}  "
                         f"{ftxt:>22}")
        return "\n".join(lines)


def lateral_multipliers(model: Ornithopter6, orbit: PeriodicOrbit, speed: float
                        ) -> tuple[np.ndarray, np.ndarray]:
    """All eight multipliers of an orbit, and the four whose eigenvectors are most lateral.

    The eigenvectors are scaled (velocities by 1/V̄, rates by b/(2V̄)); the lateral share of
    each is the norm of its (V, P, R, Φ) part. In symmetric flight the four lateral ones are
    exactly the lateral block's multipliers; in a turn the blocks couple and these are the
    full monodromy's.

    Parameters
    ----------
    model : Ornithopter6
        The vehicle.
    orbit : PeriodicOrbit
        A converged orbit.
    speed : float
        V̄ [m/s] for the scaling.
    """
    M = orbit.monodromy_at(0)
    mu, vec = np.linalg.eig(M)
    b2v = 0.5 * model.problem.wing.span / speed
    scale = np.array([1.0 / speed, 1.0 / speed, 1.0 / speed, b2v, b2v, b2v, 1.0, 1.0])
    shapes = vec * scale[:, None]
    share = np.linalg.norm(shapes[list(LATERAL)], axis=0) / np.linalg.norm(shapes, axis=0)
    pick = np.sort(np.argsort(-share)[:4])
    order = np.argsort(-np.abs(mu))
    return mu[order], mu[[i for i in order if i in pick]]


def _named_modes(values: np.ndarray, vectors: np.ndarray, speed: float, semi_span: float,
                 period: float, continuous: bool) -> list[LateralMode]:
    """Name lateral modes by their eigenvectors (scaled β, p̂, r̂, Φ): the complex pair with
    the largest sideslip-and-yaw share is the Dutch roll, the real mode with the largest roll
    rate share the roll, the real mode with the largest bank share the spiral."""
    scale = np.array([1.0 / speed, semi_span / speed, semi_span / speed, 1.0])
    shapes = vectors * scale[:, None]
    shapes = shapes / np.linalg.norm(shapes, axis=0)
    mag = np.abs(shapes)
    n = len(values)
    names = ["lateral"] * n
    real = np.abs(values.imag) <= 1e-9 * np.maximum(1.0, np.abs(values))
    free = np.ones(n, dtype=bool)

    def pick(mask, score, name, pair=False):
        cand = np.where(mask & free)[0]
        if cand.size == 0:
            return
        j = cand[np.argmax(score[cand])]
        idx = [j]
        if pair:
            k = [i for i in np.where(free)[0] if i != j
                 and abs(values[i] - np.conj(values[j])) <= 1e-9 * max(1.0, abs(values[j]))]
            idx += k[:1]
        for i in idx:
            names[i] = name
            free[i] = False

    pick(~real, mag[0] + mag[2], "Dutch roll", pair=True)
    pick(real, mag[1], "roll")
    pick(real, mag[3], "spiral")
    out = []
    for j in range(n):
        lam = values[j]
        if continuous:
            mu, ex = np.exp(lam * period), lam
        else:
            mu, ex = lam, np.log(complex(lam)) / period
        out.append(LateralMode(names[j], complex(mu), complex(ex), shapes[:, j]))
    order = {"roll": 0, "spiral": 1, "Dutch roll": 2}
    out.sort(key=lambda m: (order.get(m.name, 3), -m.multiplier.imag))
    return out


def lateral_stability(model: Ornithopter6, orbit: PeriodicOrbit) -> LateralStability:
    """The lateral Floquet modes of a symmetric orbit, and the frozen airplane's.

    Parameters
    ----------
    model : Ornithopter6
        The vehicle.
    orbit : PeriodicOrbit
        A converged six-degree-of-freedom orbit (symmetric flight: :func:`symmetric_trim`;
        for a turn the blocks couple and ``coupling`` says how much).
    """
    M = orbit.monodromy_at(0)
    lon, lat = list(LONGITUDINAL), list(LATERAL)
    B = M[np.ix_(lat, lat)]
    coupling = float(max(np.abs(M[np.ix_(lon, lat)]).max(), np.abs(M[np.ix_(lat, lon)]).max()))
    means = cycle_means6(model, orbit)
    speed, semi = means["speed"], 0.5 * model.problem.wing.span
    T = orbit.period
    mu, vec = np.linalg.eig(B)
    modes = _named_modes(mu, vec, speed, semi, T, continuous=False)
    # The frozen airplane at the cycle-mean state
    xbar = means["state_mean"]
    jac = ca.Function("jac6", [model.t, model.x, model.p],
                      [ca.jacobian(model.rhs(model.t, model.x, model.p), model.x)])
    A = np.array(jac(0.0, xbar, model.frozen_params(orbit.p_values)))
    A_lat = A[np.ix_(lat, lat)]
    lam, lvec = np.linalg.eig(A_lat)
    frozen = _named_modes(lam, lvec, speed, semi, T, continuous=True)
    return LateralStability(M, B, M[np.ix_(lon, lon)], coupling, modes, frozen, T, A_lat)


# ---------------------------------------------------------------------------- turns
@dataclass(frozen=True, eq=False)
class Turn:
    """A turning trim: a periodic orbit of the body states with a heading advancing each cycle.

    Attributes
    ----------
    orbit : PeriodicOrbit
        The orbit over (U, V, W, P, Q, R, Φ, Θ).
    converged : bool
        Orbit converged and the mean turn rate met to ``rate_tol``.
    target_rate : float
        The requested mean heading rate Ψ̇ [rad/s] (positive: to the right).
    delta_r : float
        The rudder that gives it [rad] (positive trailing edge left).
    roll_control : float
        The differential wing control of a coordinated turn [rad] (0 for a rudder turn).
    coordinate : str or None
        What a coordinated turn holds at zero (``"side_force"``, ``"sideslip"``) or None.
    mean_speed : float
        Cycle mean of |v| [m/s].
    mean_bank, mean_turn_rate, mean_sideslip, mean_pitch : float
        Cycle means of Φ [rad], Ψ̇ [rad/s], β [rad], Θ [rad].
    side_load_factor : float
        Cycle mean of the body-y aerodynamic force over the weight, n_y = F_y/(m g).
    heading_advance : float
        Ψ̇ T, the heading gained per cycle [rad].
    multipliers : ndarray of complex (8,)
        Floquet multipliers of the orbit (all eight states; a turn couples the blocks).
    lateral_multipliers : ndarray of complex (4,)
        The four of ``multipliers`` whose eigenvectors are most lateral
        (:func:`lateral_multipliers`), by modulus.
    valid : bool
        Inside the envelope: fin below its stall angle, |β̄| ≤ 15°, |Φ̄| ≤ 60°.
    validity_reasons : tuple of str
        Why not.
    iterations : int
        Newton (Broyden) steps on the controls.
    message : str
        What happened.
    """

    model: Ornithopter6
    orbit: PeriodicOrbit
    converged: bool
    target_rate: float
    delta_r: float
    roll_control: float
    coordinate: str | None
    mean_speed: float
    mean_bank: float
    mean_turn_rate: float
    mean_sideslip: float
    mean_pitch: float
    side_load_factor: float
    heading_advance: float
    multipliers: np.ndarray
    lateral_multipliers: np.ndarray
    valid: bool
    validity_reasons: tuple[str, ...]
    iterations: int
    message: str

    def turn_relation_error(self, side_force: bool = False) -> float:
        """Relative error of the level-turn relation tan Φ̄ = V̄ Ψ̇ / g (zero side force), or
        with ``side_force`` of tan Φ̄ = V̄ Ψ̇ / g − n_y / cos Φ̄, its form with the side load
        factor n_y (the balance of the body-y and body-z forces across and along the
        vertical).

        Parameters
        ----------
        side_force : bool
            Count the side force.
        """
        g = self.model.param(self.orbit.p_values, "g")
        ref = self.mean_speed * self.mean_turn_rate / g
        if side_force:
            ref -= self.side_load_factor / np.cos(self.mean_bank)
        return float(abs(np.tan(self.mean_bank) - ref) / abs(ref))

    def __repr__(self) -> str:
        return (f"Turn({'converged' if self.converged else 'NOT converged'}, "
                f"rate={np.degrees(self.mean_turn_rate):+.4g} deg/s, "
                f"bank={np.degrees(self.mean_bank):+.4g} deg, "
                f"beta={np.degrees(self.mean_sideslip):+.3g} deg, "
                f"delta_r={np.degrees(self.delta_r):+.4g} deg, V={self.mean_speed:.4g} m/s)")


#: What a coordinated turn holds at zero besides the turn rate (``turn(coordinate=…)``).
COORDINATIONS = ("side_force", "sideslip")


def turn(model: Ornithopter6, rate: float, *, start: PeriodicOrbit,
         coordinate: str | None = None, roll_control: str = "differential_twist",
         rate_tol: float = 1e-9, tol: float | None = None, max_iter: int = 30,
         max_step: float = np.radians(3.0)) -> Turn:
    """Trim a turn at the mean heading rate ``rate``.

    The rudder δ_r is the unknown that sets the mean heading rate; with ``coordinate`` the
    wings' differential ``roll_control`` is a second unknown that makes the cycle-mean side
    force (``"side_force"``, the ball centred) or the mean sideslip (``"sideslip"``) zero.
    Newton's method on these one or two cycle means, its Jacobian from one forward difference
    per control and then Broyden's updates (the secant method for one control), every orbit
    found by multiple shooting and Newton from the previous one's nodes.

    Parameters
    ----------
    model : Ornithopter6
        The vehicle.
    rate : float
        Mean heading rate [rad/s], positive to the right.
    start : PeriodicOrbit
        A converged orbit of ``model.system`` (a symmetric trim or a neighbouring turn; its
        parameter values are kept but the controls).
    coordinate : {"side_force", "sideslip"}, optional
        The second condition, with ``roll_control`` its control (sinusoidal kinematics).
    roll_control : {"differential_twist", "differential_amplitude"}
        The wings' differential control of a coordinated turn [rad].
    rate_tol : float
        Accepted |mean Ψ̇ − rate| [rad/s]; the side load factor or the sideslip [rad] of a
        coordinated turn to the same number.
    tol : float, optional
        Shooting tolerance (default the problem's ``[numerics] tol``).
    max_iter : int
        Newton steps on the controls.
    max_step : float
        Largest change of a control per step [rad].

    Returns
    -------
    Turn
        Check ``converged`` and ``valid``.
    """
    if not start.converged:
        raise InputError("start: expected a converged orbit")
    if not np.isfinite(rate):
        raise InputError(f"rate: expected a finite turn rate, got {rate!r}")
    if coordinate is not None and coordinate not in COORDINATIONS:
        raise InputError(f"coordinate: expected one of {list(COORDINATIONS)} or None, got "
                         f"{coordinate!r}")
    names = ["delta_r"]
    if coordinate is not None:
        if roll_control not in DIFFERENTIAL_PARAMS or roll_control not in model.param_names:
            raise InputError(f"roll_control: expected one of {list(DIFFERENTIAL_PARAMS)} "
                             "(differential controls need sinusoidal kinematics), got "
                             f"{roll_control!r}")
        names.append(roll_control)
    tol = model.problem.numerics.tol if tol is None else tol
    idx = [model.param_names.index(n) for n in names]
    lo, hi = model.lateral.delta_r_limits
    lower = np.array([lo] + [-np.radians(30.0)] * (len(names) - 1))
    upper = np.array([hi] + [np.radians(30.0)] * (len(names) - 1))
    base = np.array(start.p_values, dtype=float)

    def conditions(orb: PeriodicOrbit) -> np.ndarray:
        m = cycle_means6(model, orb)
        g = [m["turn_rate"] - rate]
        if coordinate == "side_force":
            g.append(m["side_load_factor"])
        elif coordinate == "sideslip":
            g.append(m["sideslip"])
        return np.array(g)

    def solve(u: np.ndarray, prev: PeriodicOrbit) -> PeriodicOrbit:
        p = base.copy()
        p[idx] = u
        return find_periodic_orbit(model.system.replace(p_values=p), prev.nodes,
                                   discretization=_shooting(model), tol=tol, t0=prev.t0,
                                   settle=0, max_iter=model.problem.numerics.max_iterations)

    u0 = base[idx].copy()
    orb0, g0 = start, conditions(start)
    # Jacobian by forward differences (the rudder's yaw moment turns left for δ_r > 0)
    jac = np.empty((len(names), len(names)))
    h = np.radians(0.25)
    for j in range(len(names)):
        u = u0.copy()
        u[j] += h
        orb = solve(u, orb0)
        if not orb.converged:
            raise InputError(f"{names[j]}: no orbit {np.degrees(h):g} deg from the start "
                             f"({orb.message})")
        jac[:, j] = (conditions(orb) - g0) / h
    message, it = "", 0
    for it in range(1, max_iter + 1):
        if np.all(np.abs(g0) <= rate_tol):
            message = f"turn trimmed in {it - 1} steps on {', '.join(names)}"
            break
        try:
            step = np.linalg.solve(jac, -g0)
        except np.linalg.LinAlgError:
            message = f"the turn does not respond to {', '.join(names)}"
            break
        big = np.max(np.abs(step))
        if big > max_step:
            step *= max_step / big
        u1 = np.clip(u0 + step, lower, upper)
        if np.allclose(u1, u0, rtol=0.0, atol=1e-14):
            message = f"the controls {', '.join(names)} are at their limits"
            break
        orb1 = solve(u1, orb0)
        while not orb1.converged and np.max(np.abs(u1 - u0)) > 1e-6:
            u1 = 0.5 * (u0 + u1)
            orb1 = solve(u1, orb0)
        if not orb1.converged:
            shown = ", ".join(f"{n} = {np.degrees(v):+.4g} deg"
                              for n, v in zip(names, u0, strict=True))
            message = f"the orbit is lost near {shown}"
            break
        g1 = conditions(orb1)
        s_ = u1 - u0
        jac += np.outer((g1 - g0) - jac @ s_, s_) / float(s_ @ s_)  # Broyden
        u0, orb0, g0 = u1, orb1, g1
    else:
        message = f"not trimmed after {max_iter} steps (conditions {g0})"
    orbit = orb0
    ok = bool(orbit.converged and np.all(np.abs(g0) <= rate_tol))
    means = cycle_means6(model, orbit)
    mu_all, mu_lat = lateral_multipliers(model, orbit, means["speed"])
    reasons = []
    stall = model.param(orbit.p_values, "tail_stall_angle")
    if means["max_fin_alpha"] > stall:
        reasons.append(f"the fin's angle of attack reaches {np.degrees(means['max_fin_alpha']):.3g}"
                       f" deg, beyond its stall angle {np.degrees(stall):.3g} deg")
    if abs(means["sideslip"]) > MAX_SIDESLIP:
        reasons.append(f"mean sideslip {np.degrees(means['sideslip']):+.3g} deg beyond "
                       f"+-{np.degrees(MAX_SIDESLIP):.0f} deg")
    if abs(means["bank"]) > MAX_BANK:
        reasons.append(f"mean bank {np.degrees(means['bank']):+.3g} deg beyond "
                       f"+-{np.degrees(MAX_BANK):.0f} deg")
    return Turn(model=model, orbit=orbit, converged=ok, target_rate=float(rate),
                delta_r=model.param(orbit.p_values, "delta_r"),
                roll_control=model.param(orbit.p_values, names[1]) if coordinate else 0.0,
                coordinate=coordinate, mean_speed=means["speed"],
                mean_bank=means["bank"], mean_turn_rate=means["turn_rate"],
                mean_sideslip=means["sideslip"], mean_pitch=means["pitch"],
                side_load_factor=means["side_load_factor"],
                heading_advance=means["turn_rate"] * orbit.period,
                multipliers=mu_all, lateral_multipliers=mu_lat, valid=not reasons,
                validity_reasons=tuple(reasons),
                iterations=it, message=message or "stopped")
