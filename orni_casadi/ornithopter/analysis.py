"""The paper's analyses on the ornithopter: trim (limit cycle), Floquet modes, free flight.

Everything here composes the generic engine (:func:`orni_casadi.find_periodic_orbit`,
:func:`orni_casadi.floquet`, :func:`orni_casadi.averaged_equilibrium`) with the model's
Functions; no numerical method lives here.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..discretization import Collocation, Shooting, as_discretization
from ..errors import ConvergenceError, GuessDivergedError, InputError
from ..integrators import simulate
from ..orbits import (
    CollocationOrbit,
    PeriodicOrbit,
    averaged_equilibrium,
    find_periodic_orbit,
)
from ..stability import FloquetResult, floquet
from ..system import PeriodicSystem
from .envelope import Envelope, envelope
from .vehicle import Ornithopter

__all__ = ["FreeFlight", "Trim", "cycle_means", "free_flight", "model_with_aero",
           "shooting_from_numerics", "trim", "trim_guess"]

#: The paper's numbers (Dietl & Garcia 2008, Eq. 36–37 and Sec. IV), for side-by-side reports.
PAPER = {
    "monodromy": np.array([[1.0565, -0.16208, -0.29621, -2.0939],
                           [-0.37531, 0.33912, 0.63510, 0.34042],
                           [-0.34225, 0.55420, 1.1198, 0.15016],
                           [-0.039648, 0.079971, 0.20947, 1.0105]]),
    "multipliers": np.array([1.9782, 0.76642 + 0.36764j, 0.76642 - 0.36764j, 0.014836]),
    "unstable_mode": np.array([-0.68, 0.42, 0.57, 0.19]),
    "doubling_time": 0.21618, "time_constant": 0.0505, "damping_ratio": 0.34,
    "natural_frequency": 2.16, "settling_time": 5.42, "newton_iterations": 4,
}


def model_with_aero(model: Ornithopter, aero_model: str) -> Ornithopter:
    """The same problem with the other aerodynamic model (``"wang"`` or ``"delaurier"``).

    The problem file must give that model's keys in ``[aero]`` (the inactive model's values
    are read and validated but kept out of ``p``).

    Parameters
    ----------
    model : Ornithopter
        The model to copy.
    aero_model : {"wang", "delaurier"}
        The aerodynamic model of the copy.

    Returns
    -------
    Ornithopter
        ``model`` itself if it already uses ``aero_model``.
    """
    from dataclasses import replace

    from .params import AERO_MODELS, DELAURIER_KEYS, WANG_KEYS

    if aero_model not in AERO_MODELS:
        raise InputError(f"aero: expected one of {list(AERO_MODELS)}, got {aero_model!r}")
    pr = model.problem
    if pr.aero.model == aero_model:
        return model
    keys = DELAURIER_KEYS if aero_model == "delaurier" else WANG_KEYS
    missing = [k for k in keys if getattr(pr.aero, k, None) is None]
    if missing:
        raise InputError(f"{pr.path}: [aero]: the {aero_model!r} model needs "
                         f"{', '.join(missing)} (not given in the problem file)")
    return Ornithopter(replace(pr, aero=replace(pr.aero, model=aero_model)))


def _orbit_grid(orbit) -> str:
    """``shooting 20 segments`` / ``collocation 40 elements`` (no arrays)."""
    n = len(orbit.nodes)
    if hasattr(orbit, "collocation_states"):
        return f"collocation {n} elements"
    return f"shooting {n} segments"


def _status(converged: bool, message: str, width: int = 60) -> str:
    if converged:
        return "converged"
    text = " ".join(str(message).split())
    return "FAILED: " + (text if len(text) <= width else text[: width - 1] + "…")


@dataclass(frozen=True, eq=False)
class Trim:
    """An ornithopter trim: the limit cycle with the flapping period and its stability.

    Attributes
    ----------
    orbit : PeriodicOrbit or CollocationOrbit
        The limit cycle over (U, W, Q, Θ) (shooting or collocation, see ``method``).
    floquet : FloquetResult or None
        Multipliers and modes (None if the orbit did not converge).
    guess : ndarray (4,)
        The state the Newton iteration started from; ``guess_method`` says how it was made.
    mean_U, mean_airspeed : float
        Cycle means of U and of |V| = √(U² + W²) [m/s].
    mean_flight_path_angle_deg : float
        atan2(ΔZ, ΔX) of the displacement over one period [deg] (Z up: positive climbs).
    climb_rate : float
        ΔZ / T [m/s].
    mean_power, mean_positive_power : float
        Cycle mean of the actuator power and of its positive part [W].
    valid : bool or None
        Whether the orbit lies inside the model's validity envelope (:mod:`.envelope`:
        reduced frequency, advance ratio, strip and body angles of attack); None if the orbit
        did not converge.
    validity_reasons : tuple of str
        Why not, one sentence per limit not met (empty when valid).
    envelope : Envelope or None
        The envelope quantities.
    """

    model: Ornithopter
    orbit: PeriodicOrbit | CollocationOrbit
    floquet: FloquetResult | None
    guess: np.ndarray
    guess_method: str
    mean_U: float
    mean_airspeed: float
    mean_flight_path_angle_deg: float
    climb_rate: float
    mean_power: float
    mean_positive_power: float
    valid: bool | None = None
    validity_reasons: tuple[str, ...] = ()
    envelope: Envelope | None = None

    @property
    def converged(self) -> bool:
        """Whether the limit cycle was found."""
        return self.orbit.converged

    def __repr__(self) -> str:
        orb = self.orbit
        head = (f"Trim({_status(orb.converged, orb.message)}, {self.model.problem.name}, "
                f"T={orb.period:.5g} s, {_orbit_grid(orb)}")
        if not self.converged:
            return head + f", {orb.iterations} iterations)"
        rho = f", rho={self.floquet.spectral_radius:.4g}" if self.floquet is not None else ""
        return (head + f", V={self.mean_airspeed:.4g} m/s, "
                f"gamma={self.mean_flight_path_angle_deg + 0.0:+.3f} deg{rho})")

    def summary_lines(self) -> list[str]:
        """The cycle means as text lines (the head of ``str(trim)``).

        Returns
        -------
        list of str
        """
        orb = self.orbit
        lines = [f"Trim of {self.model.problem.name}: {_status(orb.converged, orb.message, 200)}",
                 f"  {_orbit_grid(orb)}, period T = {orb.period:.6g} s, "
                 f"{orb.iterations} Newton iterations; guess: {self.guess_method}"]
        if not self.converged:
            return lines
        names, units = self.model.system.state_names, self.model.system.state_units
        lines.append("  x(t0) = " + ", ".join(
            f"{n} {v:+.6g} {u}".rstrip() for n, v, u in zip(names, orb.x0, units, strict=True)))
        lines += [f"  mean U {self.mean_U:.5g} m/s, mean airspeed {self.mean_airspeed:.5g} m/s",
                  f"  mean flight-path angle {self.mean_flight_path_angle_deg + 0.0:+.4f} deg, "
                  f"climb rate {self.climb_rate + 0.0:+.4g} m/s",
                  f"  mean power {self.mean_power:.4g} W (positive part "
                  f"{self.mean_positive_power:.4g} W)"]
        return lines

    def __str__(self) -> str:
        lines = self.summary_lines()
        if self.floquet is not None:
            lines += ["", self.floquet.table()]
        return "\n".join(lines)

    def _repr_html_(self) -> str:
        from html import escape

        head = "".join(f"<div>{escape(line.strip())}</div>" for line in self.summary_lines())
        if self.floquet is None:
            return f"<div><b>Trim</b>{head}</div>"
        cols = ("#", "multiplier μ", "|μ|", "kind", "t<sub>2</sub> [s]", "τ [s]", "ζ",
                "ω<sub>n</sub> [rad/s]", "t<sub>s</sub> [s]")

        def cell(v: float | None) -> str:
            return "–" if v is None else f"{v:.4g}"

        rows = []
        for j, m in enumerate(self.floquet.modes_table):
            mu = m.multiplier
            txt = f"{mu.real:.6g}{mu.imag:+.6g}i" if abs(mu.imag) > 0 else f"{mu.real:.6g}"
            rows.append("<tr>" + "".join(f"<td>{c}</td>" for c in (
                j, txt, f"{m.modulus:.5g}", escape(m.kind), cell(m.doubling_time),
                cell(m.time_constant), cell(m.damping_ratio), cell(m.natural_frequency),
                cell(m.settling_time))) + "</tr>")
        table = ("<table><thead><tr>" + "".join(f"<th>{c}</th>" for c in cols)
                 + "</tr></thead><tbody>" + "".join(rows) + "</tbody></table>")
        return f"<div><b>Trim</b>{head}{table}</div>"


def trim_guess(model: Ornithopter, *, system: PeriodicSystem | None = None
               ) -> tuple[np.ndarray, str]:
    """The tool's own initial guess: the equilibrium of the cycle-averaged equations.

    Starts from level flight at the paper's characteristic speed V0 = √(g l0); if averaging
    fails, or its equilibrium is not forward flight (U ≤ 0), that state itself is returned.

    Parameters
    ----------
    model : Ornithopter
        The vehicle.
    system : PeriodicSystem, optional
        Overrides ``model.system`` (e.g. other parameter values).

    Returns
    -------
    guess : ndarray (4,)
        (U, W, Q, Θ) [m/s, m/s, rad/s, rad].
    how : str
        How the guess was made.
    """
    system = system or model.system
    names = dict(zip(system.param_names, system.p_values, strict=True))
    v0 = model.normalization(names).V0
    start = np.array([v0, 0.0, 0.0, 0.0])
    eq = averaged_equilibrium(system, start)
    if eq.converged and eq.x[0] > 0:
        return eq.x, f"averaged equilibrium from U = V0 = {v0:.3f} m/s ({eq.iterations} it.)"
    why = (f"the averaged equations' equilibrium is not forward flight, U = {eq.x[0]:.3g} m/s"
           if eq.converged else f"averaging failed: {eq.message}")
    return start, f"level flight at V0 = {v0:.3f} m/s ({why})"


def cycle_means(model: Ornithopter, orbit: PeriodicOrbit | CollocationOrbit, *,
                samples: int = 8) -> dict[str, float]:
    """Cycle means of speed, flight path and power along an orbit.

    Parameters
    ----------
    model : Ornithopter
        The vehicle the orbit belongs to.
    orbit : PeriodicOrbit or CollocationOrbit
        A converged orbit.
    samples : int
        Samples per segment or element of the trapezoidal rule.

    Returns
    -------
    dict
        ``mean_U``, ``mean_airspeed`` [m/s], ``mean_flight_path_angle_deg`` [deg],
        ``climb_rate`` [m/s], ``mean_power``, ``mean_positive_power`` [W].
    """
    t, fp = orbit.sample(model.flight_path, samples)
    _, pw = orbit.sample(model.power, samples)
    _, xs = orbit.trajectory(samples)
    period = orbit.period

    def mean(y: np.ndarray) -> float:
        return float(np.trapezoid(y, t) / period)

    dx, dz = mean(fp[:, 0]) * period, mean(fp[:, 1]) * period
    return {
        "mean_U": mean(xs[:, 0]),
        "mean_airspeed": mean(fp[:, 4]),
        "mean_flight_path_angle_deg": float(np.degrees(np.arctan2(dz, dx))),
        "climb_rate": dz / period,
        "mean_power": mean(pw[:, 0]),
        "mean_positive_power": mean(np.maximum(pw[:, 0], 0.0)),
    }


def shooting_from_numerics(model: Ornithopter) -> Shooting:
    """The problem file's ``[numerics]`` as a :class:`~orni_casadi.Shooting` grid.

    Parameters
    ----------
    model : Ornithopter
        The model whose problem file gives the settings.
    """
    nm = model.problem.numerics
    return Shooting(segments=nm.shooting_segments, integrator=nm.integrator,
                    steps=nm.steps_per_segment)


def trim(model: Ornithopter, *, system: PeriodicSystem | None = None,
         guess: Sequence[float] | None = None,
         discretization: Shooting | Collocation | str | None = None,
         tol: float | None = None, max_iter: int | None = None,
         raise_on_failure: bool = False,
         callback: Callable[[int, float], None] | None = None) -> Trim:
    """Find the trim limit cycle (Section III) and its Floquet multipliers (Section IV).

    Parameters
    ----------
    model : Ornithopter
        The vehicle.
    system : PeriodicSystem, optional
        Overrides ``model.system`` (e.g. other parameter values).
    guess : array (4,), optional
        Initial state (U, W, Q, Θ); default the problem's ``[initial_state]``, else
        :func:`trim_guess` (the averaged equilibrium).
    discretization : Shooting, Collocation or {"shooting", "collocation"}, optional
        The transcription. Default (and ``"shooting"``): multiple shooting with the problem
        file's ``[numerics]`` (:func:`shooting_from_numerics`); ``"collocation"``:
        ``Collocation()`` (40 Legendre elements of degree 4), whose multipliers come from the
        condensed collocation Jacobian.
    tol, max_iter : float, int, optional
        Newton settings; default the problem file's ``[numerics]``.
    raise_on_failure : bool
        Raise :class:`~orni_casadi.ConvergenceError` instead of returning a non-converged
        trim.
    callback : callable, optional
        ``callback(iteration, residual_norm)`` after each Newton iteration.

    Returns
    -------
    Trim
        A non-converged orbit is returned with ``floquet=None``: check ``converged``. A
        converged one carries the validity envelope (``valid``, ``validity_reasons``,
        ``envelope``).
    """
    nm = model.problem.numerics
    if discretization is None or discretization == "shooting":
        disc = shooting_from_numerics(model)
    else:
        disc = as_discretization(discretization)
    system = system or model.system
    if guess is None and model.problem.initial_state is not None:
        x_guess, how = np.array(model.problem.initial_state), "the problem's [initial_state]"
    elif guess is None:
        x_guess, how = trim_guess(model, system=system)
    else:
        x_guess, how = system.check_state(guess, "guess"), "given"
    tol = nm.tol if tol is None else tol
    max_iter = nm.max_iterations if max_iter is None else max_iter
    try:
        orbit = find_periodic_orbit(system, x_guess, discretization=disc, tol=tol,
                                    max_iter=max_iter, raise_on_failure=raise_on_failure,
                                    callback=callback)
    except GuessDivergedError as exc:
        if how == "given":
            raise InputError(f"guess: {exc}") from exc
        # The user gave no guess: say which automatic guess failed and what to change.
        raise ConvergenceError(
            f"trim: the one-period simulation from the automatic guess ({how}; state "
            f"{np.array2string(x_guess, precision=4)}) became non-finite"
            f"{'' if exc.time is None else f' at t = {exc.time:.4g} s'}; give a state near the "
            "limit cycle (e.g. from a trim at nearby parameters) as guess= or as the problem "
            "file's [initial_state] table, or check the problem's values (mass, wing and tail "
            "geometry, kinematics)") from exc
    if not orbit.converged:
        nan = float("nan")
        return Trim(model, orbit, None, x_guess, how, nan, nan, nan, nan, nan, nan)
    env = envelope(model, orbit)
    return Trim(model, orbit, floquet(orbit), x_guess, how, **cycle_means(model, orbit),
                valid=env.valid, validity_reasons=env.reasons, envelope=env)


@dataclass(frozen=True, eq=False)
class FreeFlight:
    """A free-flight simulation from a perturbed trim (the paper's Fig. 7–8).

    ``states`` (M, 6) are U, W, Q, Θ, X, Z (SI, X forward, Z up, from X = Z = 0);
    ``reference`` (M, 4) the trim orbit at the same times; ``errors`` = states[:, :4] −
    reference; ``normalized_errors`` divide U, W by V0, Q by ω0 and leave Θ [rad];
    ``normalized_time`` is t / t0. Rows after a divergence (non-finite state or |U| above
    ``max_speed``) are NaN and ``diverged_at`` is the time it happened.
    """

    t: np.ndarray
    states: np.ndarray
    reference: np.ndarray
    errors: np.ndarray
    normalized_time: np.ndarray
    normalized_errors: np.ndarray
    perturbation: np.ndarray
    diverged_at: float | None

    def __repr__(self) -> str:
        end = ("stayed bounded" if self.diverged_at is None
               else f"diverged at t={self.diverged_at:.4g} s")
        pert = ", ".join(f"{v:g}" for v in self.perturbation)
        return (f"FreeFlight({end}, {self.t.size} samples over {self.t[-1] - self.t[0]:.4g} s, "
                f"dx0=({pert}))")


def _full_system(model: Ornithopter) -> PeriodicSystem:
    sys4 = model.system

    def build() -> PeriodicSystem:
        x6 = ca.SX.sym("x6", 6)
        t = ca.SX.sym("t")
        ode = model.full_rhs(t, x6, sys4.p)
        return PeriodicSystem(
            x=x6, ode=ode, t=t, p=sys4.p, p_values=sys4.p_values, period=sys4.period,
            state_names=list(sys4.state_names) + ["X", "Z"],
            state_units=list(sys4.state_units) + ["m", "m"], param_names=sys4.param_names,
            name="ornithopter_full")

    # Built once per model: the 4-state system's cache holds it (shared by its copies).
    return sys4.cached("ornithopter.full_system", build)


def free_flight(tr: Trim, *, perturbation: Sequence[float] = (0.05, 0.05, 0.0, 0.0),
                duration: float = 4.0, samples_per_segment: int = 4,
                max_speed: float = 100.0) -> FreeFlight:
    """Simulate the 6-state vehicle from the trim state plus ``perturbation`` (U, W, Q, Θ).

    The time grid is aligned with the orbit's samples so that the reference x*(t) is exact.
    A collocation trim is simulated with the integrator of its shooting view.

    Parameters
    ----------
    tr : Trim
        A converged trim (shooting or collocation).
    perturbation : sequence of 4 float
        Added to (U, W, Q, Θ) at t0 [m/s, m/s, rad/s, rad].
    duration : float
        Simulated time [s].
    samples_per_segment : int
        Output samples per shooting segment.
    max_speed : float
        |U| above which the run counts as diverged [m/s].

    Returns
    -------
    FreeFlight
    """
    if not tr.converged:
        raise InputError("trim: not converged; no reference orbit to perturb")
    pert = np.asarray(perturbation, dtype=float)
    if pert.shape != (4,) or not np.all(np.isfinite(pert)):
        raise InputError(f"perturbation: expected 4 finite values (U, W, Q, Theta), got {pert}")
    if not duration > 0:
        raise InputError(f"duration: expected a positive time, got {duration}")
    orbit = tr.orbit.shooting_view()
    _, ref_one = orbit.trajectory(samples_per_segment)
    per_period = orbit.segments * samples_per_segment
    dt = orbit.period / per_period
    n_steps = int(np.ceil(duration / dt))
    t = orbit.t0 + dt * np.arange(n_steps + 1)
    system = _full_system(tr.model).replace(p_values=orbit.p_values)
    x_start = np.concatenate([orbit.x0 + pert, [0.0, 0.0]])
    xs = simulate(system, x_start, t, integrator=orbit.integrator,
                  steps_per_interval=max(1, orbit.steps_per_segment // samples_per_segment))
    bad = np.flatnonzero(~np.isfinite(xs[:, 0]) | (np.abs(xs[:, 0]) > max_speed))
    diverged_at = None
    if bad.size:
        xs[bad[0]:] = np.nan
        diverged_at = float(t[bad[0]])
    ref = ref_one[:-1][np.arange(n_steps + 1) % per_period]
    err = xs[:, :4] - ref
    nz = tr.model.normalization(dict(zip(system.param_names, orbit.p_values, strict=True)))
    scale = np.array([1 / nz.V0, 1 / nz.V0, 1 / nz.omega0, 1.0])
    return FreeFlight(t=t, states=xs, reference=ref, errors=err, normalized_time=t / nz.t0,
                      normalized_errors=err * scale, perturbation=pert, diverged_at=diverged_at)
