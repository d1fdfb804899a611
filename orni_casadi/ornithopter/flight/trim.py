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

from ...discretization import Collocation, Shooting, as_discretization
from ...errors import ConvergenceError, GuessDivergedError, InputError
from ...integrators import jit_compile, segment_map, simulate
from ...orbits import (
    CollocationOrbit,
    Orbit,
    PeriodicOrbit,
    averaged_equilibrium,
    find_periodic_orbit,
    find_periodic_orbit_collocation,
)
from ...stability import FloquetResult, floquet
from ...system import PeriodicSystem
from ..model.vehicle import Ornithopter
from .envelope import Envelope, envelope

__all__ = ["TARGET_SEARCHES", "FreeFlight", "Trim", "cycle_means", "free_flight", "full_system",
           "model_with_aero", "pitch_departure", "shooting_from_numerics", "trim", "trim_at",
           "trim_guess"]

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

    from ..model.params import AERO_MODELS, DELAURIER_KEYS, WANG_KEYS

    if aero_model not in AERO_MODELS:
        raise InputError(f"aero: expected one of {list(AERO_MODELS)}, got {aero_model!r}")
    pr = model.problem
    if pr.aero.model == aero_model:
        return model
    keys = DELAURIER_KEYS if aero_model == "delaurier" else WANG_KEYS
    if aero_model == "wang" and pr.aero.rotational_lift != "coefficient":
        keys = tuple(k for k in keys if k != "C_R")  # C_R = C_T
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

    @property
    def mode_shares(self) -> list | None:
        """Each Floquet mode's shares of the rigid-body, wake and separation states
        (:func:`~.modes.mode_shares`); None without a Floquet analysis."""
        if self.floquet is None:
            return None
        from .modes import mode_shares

        return mode_shares(self.model, self.floquet.modes, self.mean_airspeed,
                           self.orbit.p_values)

    def modal_table(self) -> str:
        """The Floquet modal table; with the unsteady model's aerodynamic states, a last
        column says which states each mode lives in (:mod:`.modes`)."""
        if self.floquet is None:
            return ""
        if self.model.n_x == 4:
            return self.floquet.table()
        return self.floquet.table(labels=[s.text() for s in self.mode_shares])

    def __str__(self) -> str:
        lines = self.summary_lines()
        if self.floquet is not None:
            lines += ["", self.modal_table()]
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
    guess : ndarray (n_x,)
        (U, W, Q, Θ) [m/s, m/s, rad/s, rad], then the unsteady model's aerodynamic states.
    how : str
        How the guess was made.
    """
    system = system or model.system
    names = dict(zip(system.param_names, system.p_values, strict=True))
    with np.errstate(all="ignore"):
        v0 = model.normalization(names).V0
    if not (np.isfinite(v0) and v0 > 0):
        shown = ", ".join(f"{k} = {names[k]:.6g}" for k in ("mass", "g", "rho", "wing_area"))
        raise InputError(f"mass, g, rho, wing_area: the characteristic speed "
                         f"V0 = sqrt(2 m g / (rho S)) is {v0!r} for {shown} (SI); check these "
                         "values")
    start = model.extend_state(np.array([v0, 0.0, 0.0, 0.0]), 0.0, system.p_values)
    eq = averaged_equilibrium(system, start)
    if eq.converged and eq.x[0] > 0:
        return eq.x, f"averaged equilibrium from U = V0 = {v0:.3f} m/s ({eq.iterations} it.)"
    why = (f"the averaged equations' equilibrium is not forward flight, U = {eq.x[0]:.3g} m/s"
           if eq.converged else f"averaging failed: {eq.message}")
    return start, f"level flight at V0 = {v0:.3f} m/s ({why})"


#: Rows of :func:`_cycle_outputs`: what the cycle means are the means of.
_CYCLE_ROWS = ("U", "Xdot", "Zdot", "airspeed", "power", "positive_power")


def _cycle_outputs(model: Ornithopter, compiled: bool) -> ca.Function:
    """``(t, x, p) -> y``: U, Ẋ, Ż, |V|, the actuator power and its positive part in one
    SX Function (built once per model; compiled when the orbit's segment maps are)."""

    def build() -> ca.Function:
        s = model.system
        t, x, p = s.time_symbol, s.x, s.p
        fp = model.flight_path(t, x, p)
        pw = model.power(t, x, p)[0]
        fun = ca.Function("ornithopter_cycle_outputs", [t, x, p],
                          [ca.vertcat(x[0], fp[0], fp[1], fp[4], pw, ca.fmax(pw, 0.0))],
                          ["t", "x", "p"], ["y"], {"cse": True})
        if compiled:
            fun = jit_compile(fun)
        return fun

    return model.system.cached(("ornithopter.cycle_outputs", bool(compiled)), build)


def _means_from_rows(means: np.ndarray, period: float) -> dict[str, float]:
    m = dict(zip(_CYCLE_ROWS, (float(v) for v in means), strict=True))
    dx, dz = m["Xdot"] * period, m["Zdot"] * period
    return {
        "mean_U": m["U"],
        "mean_airspeed": m["airspeed"],
        "mean_flight_path_angle_deg": float(np.degrees(np.arctan2(dz, dx))),
        "climb_rate": dz / period,
        "mean_power": m["power"],
        "mean_positive_power": m["positive_power"],
    }


def cycle_means(model: Ornithopter, orbit: PeriodicOrbit | CollocationOrbit, *,
                samples: int = 8) -> dict[str, float]:
    """Cycle means of speed, flight path and power along an orbit.

    The orbit's :meth:`~orni_casadi.orbits.Orbit.trajectory` (computed once per orbit and
    shared with the validity envelope; a shooting orbit's are the states its segment flow
    visits) and all outputs at it in one mapped call of a Function built once (compiled when
    the orbit's segment maps are); the means are the trapezoidal rule over the period.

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
    if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) or samples < 1:
        raise InputError(f"samples: expected a positive integer, got {samples!r}")
    samples = int(samples)
    period = orbit.period
    t, x = orbit.trajectory(samples)
    compiled = bool(getattr(orbit, "compiled", ""))
    outputs = _cycle_outputs(model, compiled)
    mapped = model.system.cached(("ornithopter.cycle_outputs.map", compiled, t.size),
                                 lambda: outputs.map(t.size))
    y = np.asarray(mapped(t[None, :], x.T, orbit.p_values))
    return _means_from_rows(np.trapezoid(y, t, axis=1) / period, period)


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


def _periodic_spline(nodes: np.ndarray) -> Callable[[np.ndarray], np.ndarray]:
    """``phases -> states``: the periodic cubic spline through node states at phases k/M."""
    from scipy.interpolate import CubicSpline

    m = nodes.shape[0]
    knots = np.append(np.arange(m) / m, 1.0)
    spline = CubicSpline(knots, np.vstack([nodes, nodes[:1]]), axis=0, bc_type="periodic")
    return lambda phases: spline(np.mod(phases, 1.0))


def _phase_resampled(nodes: np.ndarray, phases: np.ndarray) -> np.ndarray:
    """States at ``phases`` ∈ [0, 1) of the cycle from node states at phases k/M (the nodes
    themselves when the phases are theirs)."""
    m = nodes.shape[0]
    if m == phases.size and np.allclose(phases, np.arange(m) / m, rtol=0, atol=1e-14):
        return nodes.copy()
    return _periodic_spline(nodes)(phases)


def _collocation_initial(guess: object, nodes: np.ndarray, period: float
                         ) -> Orbit | Callable[[float], np.ndarray]:
    """The ``initial`` trajectory of a collocation trim from a neighbour: its orbit itself
    (resampled at the same phases by the solver), else a periodic spline through the node
    states at their phases of the cycle (t0 = 0)."""
    if isinstance(guess, Trim):
        guess = guess.orbit
    if isinstance(guess, Orbit):
        return guess
    spline = _periodic_spline(nodes)
    return lambda t: spline(np.array([t / period]))[0]


#: Cost of a chord step (one period of the flow) relative to one period of sensitivities:
#: about a quarter to a third for explicit RK on the virtual machine and compiled alike.
_CHORD_COST = 0.3


def _chord_from_neighbour(system: PeriodicSystem, orbit: PeriodicOrbit, disc: Shooting,
                          tol: float, max_steps: int = 12) -> tuple[np.ndarray, int]:
    """Node states at ``system``'s parameters from a converged neighbouring orbit on the same
    grid: chord steps, i.e. Newton steps with the neighbour's block-cyclic Newton matrix
    (its transition matrices, what its solve already has) and the new residual.

    A step costs one period of the flow (no sensitivities) and a solve with the factors of
    that matrix. The steps continue while each one shrinks ‖r‖ at least tenfold (the matrix is
    close to the new one), up to ``max_steps`` or until ‖r‖ ≤ tol / 100, or, once ‖r‖ ≤
    0.1 √tol (where one Newton step suffices), until the remaining chord steps at the observed
    rate would cost more than that step; the Newton iteration then starts from the result. A
    step that does not reduce ‖r‖ is not taken. Forced systems with t0 = 0 (the trims).

    Returns
    -------
    nodes : ndarray (N, n)
    steps : int
        Chord steps taken.
    """
    import scipy.sparse as sp
    from scipy.sparse.linalg import splu

    smap = segment_map(system, disc.integrator, disc.steps_per_segment,
                       compiled=disc.compiled)
    n_seg, n = orbit.segments, system.n_x
    flow = smap.mapped("flow", n_seg)
    h = float(system.period) / n_seg
    tk = (h * np.arange(n_seg))[None, :]
    p = np.asarray(system.p_values, dtype=float)

    def residual(nodes: np.ndarray) -> tuple[np.ndarray, float]:
        with np.errstate(all="ignore"):
            xf = np.asarray(flow(nodes.T, tk, h, p)).T
        r = (xf - np.roll(nodes, -1, axis=0)).ravel()
        return r, float(np.linalg.norm(r))

    shift = sp.csr_matrix((np.ones(n_seg), (np.arange(n_seg), (np.arange(n_seg) + 1) % n_seg)),
                          shape=(n_seg, n_seg))
    jac = sp.block_diag(list(orbit.segment_matrices)) - sp.kron(shift, sp.eye(n))
    try:
        lu = splu(sp.csc_matrix(jac))
    except RuntimeError:  # singular: a multiplier 1 of the neighbour
        return orbit.nodes.copy(), 0
    nodes = orbit.nodes.copy()
    r, rn = residual(nodes)
    steps = 0
    while steps < max_steps and np.isfinite(rn) and rn > 1e-2 * tol:
        trial = nodes - lu.solve(r).reshape(n_seg, n)
        rt, rtn = residual(trial)
        if not (np.isfinite(rtn) and rtn < rn):
            break
        nodes, r, ratio, rn = trial, rt, rtn / rn, rtn
        steps += 1
        if ratio > 0.1:
            break
        # Near the orbit one Newton step (one period of sensitivities, the cost of about
        # 1/_CHORD_COST chord steps) finishes: stop when the chord would need more than that.
        if rn <= 0.1 * np.sqrt(tol) and rn > 1e-2 * tol \
                and np.log(1e-2 * tol / rn) / np.log(ratio) * _CHORD_COST > 1.0:
            break
    return nodes, steps


def _trim_start(model: Ornithopter, system: PeriodicSystem, guess: object,
                disc: Shooting | Collocation, tol: float
                ) -> tuple[np.ndarray, np.ndarray | None, str]:
    """The Newton start of :func:`trim`: ``(x(t0) guess, node states or None, how)``.

    The node states are on the grid of ``disc`` (shooting nodes, or collocation element
    boundaries), taken at the same phases of the cycle as the guess's (a neighbour's orbit at
    another frequency has another period)."""
    if guess is None and model.problem.initial_state is not None:
        return (model.extend_state(np.array(model.problem.initial_state), 0.0,
                                   system.p_values), None, "the problem's [initial_state]")
    if guess is None:
        x, how = trim_guess(model, system=system)
        return x, None, how
    n_grid = disc.segments if isinstance(disc, Shooting) else disc.elements
    phases = np.arange(n_grid) / n_grid
    if isinstance(guess, Trim):
        guess = guess.orbit
    if isinstance(guess, Orbit):
        if not guess.converged:
            raise InputError(f"guess: the orbit did not converge ({guess.message}); give a "
                             "converged orbit, its nodes or a state")
        if guess.system.n_x != system.n_x:
            raise InputError(f"guess: an orbit of {guess.system.n_x} states, the system has "
                             f"{system.n_x}")
        how = f"a neighbouring orbit ({_orbit_grid(guess)})"
        if isinstance(guess, PeriodicOrbit) and guess.segments == n_grid and guess.t0 == 0.0:
            nodes = guess.nodes.copy()
            same_grid = isinstance(disc, Shooting) and (
                guess.integrator, guess.steps_per_segment) == (disc.integrator,
                                                               disc.steps_per_segment)
            moved = not (np.array_equal(guess.p_values, system.p_values)
                         and guess.period == system.period)
            if same_grid and moved and not system.autonomous:
                nodes, steps = _chord_from_neighbour(system, guess, disc, tol)
                how += f", {steps} chord steps with its Newton matrix"
        else:
            # The same phases of the forcing (trims start at t0 = 0).
            nodes = guess.state_at(phases * guess.period)
        return nodes[0].copy(), nodes, how
    if isinstance(guess, (str, bytes)):
        raise InputError(f"guess: expected a state, node states or an orbit, got {guess!r}")
    try:
        arr = np.asarray(guess, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError(f"guess: expected a state ({system.n_x},), node states "
                         f"(N, {system.n_x}) or an orbit, got {guess!r}") from exc
    if arr.ndim != 2:
        if arr.shape == (4,) and system.n_x > 4:  # the aerodynamic states quasi-steady
            arr = model.extend_state(arr, 0.0, system.p_values)
        return system.check_state(arr, "guess"), None, "given"
    if arr.shape[1] != system.n_x or arr.shape[0] < 3:
        raise InputError(f"guess: node states must have shape (N, {system.n_x}) with N >= 3 "
                         f"(N = {n_grid} for this grid), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InputError("guess: non-finite entries in the node states")
    nodes = _phase_resampled(arr, phases)
    return nodes[0].copy(), nodes, f"given node states ({arr.shape[0]} × {arr.shape[1]})"


def trim(model: Ornithopter, *, system: PeriodicSystem | None = None,
         guess: Sequence[float] | np.ndarray | Orbit | Trim | None = None,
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
    guess : array (4,), array (N, 4), Orbit or Trim, optional
        Initial state (U, W, Q, Θ) at t0; or the node states of a neighbouring orbit
        (``neighbour.orbit.nodes``, N equally spaced phases of the cycle, resampled if N is
        not the grid's), or that orbit or trim itself: a warm start, as in continuation and
        sweeps (``trim(model, system=model.system_with(...), guess=neighbour.orbit)``), with
        no simulation of the first period. Default the problem's ``[initial_state]``, else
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
    tol = nm.tol if tol is None else tol
    max_iter = nm.max_iterations if max_iter is None else max_iter
    x_guess, nodes, how = _trim_start(model, system, guess, disc, tol)
    options = dict(tol=tol, max_iter=max_iter, raise_on_failure=raise_on_failure,
                   callback=callback)
    try:
        if nodes is None:
            orbit = find_periodic_orbit(system, x_guess, discretization=disc, **options)
        elif isinstance(disc, Shooting):
            orbit = find_periodic_orbit(system, nodes, discretization=disc, **options)
        else:
            orbit = find_periodic_orbit_collocation(
                system, initial=_collocation_initial(guess, nodes, system.period),
                discretization=disc, **options)
    except GuessDivergedError as exc:
        if guess is not None:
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


#: How :func:`trim_at` reaches requested parameter values.
TARGET_SEARCHES = ("continuation", "newton")


def trim_at(model: Ornithopter, /, *, target_search: str = "continuation",
            start: Trim | None = None,
            discretization: Shooting | Collocation | str | None = None,
            callback: Callable[[int, float], None] | None = None,
            **values: float) -> Trim:
    """The trim at other parameter values, connected to the problem's trim.

    ``trim_at(model, frequency=5.0)`` follows the problem's trim (or ``start``) along the
    straight line in parameter space to ``values`` by pseudo-arclength continuation
    (:func:`~orni_casadi.continuation.continue_to`) and re-solves there: the result is the
    limit cycle the vehicle reaches by changing its parameters slowly, not whichever orbit
    Newton's method from the averaged equilibrium happens to find (at other parameters
    that can be an inverted or a tail-first orbit). Check ``valid`` and
    ``validity_reasons`` before using it.

    Parameters
    ----------
    model : Ornithopter
        The vehicle.
    target_search : {"continuation", "newton"}
        ``"newton"``: Newton's method from the automatic guess at ``values``, as
        ``trim(model, system=model.system_with(**values))``.
    start : Trim, optional
        The trim to continue from (default: ``trim(model)``).
    discretization : Shooting, Collocation or str, optional
        As :func:`trim`.
    callback : callable, optional
        ``callback(iteration, residual_norm)`` after each Newton iteration of the trims.
    **values : float
        Parameter values by name [SI, radians], checked as the problem file is
        (:meth:`~.model.params.Problem.check_values`).

    Returns
    -------
    Trim
        The trim at ``values`` (the start itself when nothing changes). A start or a final
        solve that did not converge is returned as is: check ``converged``.

    Raises
    ------
    InputError
        An unknown parameter or a refused value; an unknown ``target_search``; no trim at
        ``values`` on the start's branch (the branch folds back, or the continuation
        fails), with where it stopped.
    """
    if target_search not in TARGET_SEARCHES:
        raise InputError(f"target_search: expected one of {list(TARGET_SEARCHES)}, got "
                         f"{target_search!r}")
    # system_with checks the names and the values; without any, the model's own system (whose
    # Functions are built already)
    system = model.system_with(**values) if values else model.system
    if target_search == "newton":
        return trim(model, system=system, discretization=discretization, callback=callback)
    from ...continuation import continue_to

    if start is None:
        start = trim(model, discretization=discretization, callback=callback)
    if not start.converged:
        return start
    pa = np.asarray(start.orbit.p_values, dtype=float)
    pb = np.asarray(system.p_values, dtype=float)
    changed = {n: float(pb[i]) for i, n in enumerate(model.param_names) if pb[i] != pa[i]}
    if not changed:
        return start
    hom = continue_to(start.orbit, changed)
    if not hom.reached:
        from ..model.units import in_file_units

        shown = ", ".join(f"{k} = {in_file_units(model.problem, k, v)}"
                          for k, v in values.items())
        raise InputError(f"no trim at {shown} is connected to the start trim: "
                         f"{hom.message} (target_search='newton' takes Newton's trim there, "
                         "if any)")
    return trim(model, system=system, guess=hom.orbit, discretization=discretization,
                callback=callback)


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


def full_system(model: Ornithopter) -> PeriodicSystem:
    """The six-state system (U, W, Q, Θ, X, Z) of the model, X forward, Z up, then the
    unsteady model's aerodynamic states (built once per model; parameters as
    ``model.system``).

    Parameters
    ----------
    model : Ornithopter
        The vehicle.
    """
    sys4 = model.system

    def build() -> PeriodicSystem:
        x6 = ca.SX.sym("x6", sys4.n_x + 2)
        t = ca.SX.sym("t")
        ode = model.full_rhs(t, x6, sys4.p)
        names, units = list(sys4.state_names), list(sys4.state_units)
        return PeriodicSystem(
            x=x6, ode=ode, t=t, p=sys4.p, p_values=sys4.p_values, period=sys4.period,
            state_names=names[:4] + ["X", "Z"] + names[4:],
            state_units=units[:4] + ["m", "m"] + units[4:], param_names=sys4.param_names,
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
    system = full_system(tr.model).replace(p_values=orbit.p_values)
    x0 = orbit.x0.copy()
    x0[:4] += pert
    x_start = np.concatenate([x0[:4], [0.0, 0.0], x0[4:]])  # the wake states as on the trim
    xs = simulate(system, x_start, t, integrator=orbit.integrator,
                  steps_per_interval=max(1, orbit.steps_per_segment // samples_per_segment))
    bad = np.flatnonzero(~np.isfinite(xs[:, 0]) | (np.abs(xs[:, 0]) > max_speed))
    diverged_at = None
    if bad.size:
        xs[bad[0]:] = np.nan
        diverged_at = float(t[bad[0]])
    ref = ref_one[:-1][np.arange(n_steps + 1) % per_period][:, :4]
    err = xs[:, :4] - ref
    nz = tr.model.normalization(dict(zip(system.param_names, orbit.p_values, strict=True)))
    scale = np.array([1 / nz.V0, 1 / nz.V0, 1 / nz.omega0, 1.0])
    return FreeFlight(t=t, states=xs, reference=ref, errors=err, normalized_time=t / nz.t0,
                      normalized_errors=err * scale, perturbation=pert, diverged_at=diverged_at)


def pitch_departure(ff: FreeFlight, *, threshold_deg: float = 30.0) -> dict | None:
    """When a free flight leaves the trim in pitch: the first time |Θ − Θ*(t)| exceeds
    ``threshold_deg``, and which way (the paper's Fig. 7–8: the vehicle "pitches up near the
    2 s mark, enters a pitching tumble, and … begins to dive").

    Parameters
    ----------
    ff : FreeFlight
        From :func:`free_flight`.
    threshold_deg : float
        The pitch error that counts as a departure [deg].

    Returns
    -------
    dict or None
        ``time_s``, ``direction`` ("nose-up" or "nose-down"), ``threshold_deg`` and, over the
        whole run (up to a divergence), ``max_pitch_error_deg`` and ``altitude_change_m`` (Z at
        the last finite sample, Z up, from 0); None if the pitch error stays below the
        threshold.
    """
    err = np.degrees(ff.errors[:, 3])
    ok = np.isfinite(err)
    hit = np.flatnonzero(ok & (np.abs(err) > threshold_deg))
    if hit.size == 0:
        return None
    i = int(hit[0])
    last = int(np.flatnonzero(ok)[-1])
    return {"time_s": float(ff.t[i] - ff.t[0]), "threshold_deg": float(threshold_deg),
            "direction": "nose-up" if err[i] > 0 else "nose-down",
            "max_pitch_error_deg": float(np.max(np.abs(err[ok]))),
            "altitude_change_m": float(ff.states[last, 5] - ff.states[0, 5])}
