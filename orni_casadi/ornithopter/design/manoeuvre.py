"""Optimal manoeuvres between two trims over flapping cycles (IPOPT), verified and tracked.

:func:`plan_manoeuvre` finds both end trims with :func:`~.flight.trim.trim` (at the given
parameter values, through :meth:`~.model.vehicle.Ornithopter.system_with`), then solves a
:class:`~orni_casadi.optim.HorizonOCP`: ``cycles`` flapping cycles, each with its own
frequency, flapping amplitude and elevator (the default controls), in phase time so that the
frequency is free; the amplitude (any kinematic control but the frequency) blended over each
cycle from the previous cycle's value, from the start trim's to the target trim's, so that the
wing's motion stays continuous (:meth:`~.model.vehicle.Ornithopter.blending`); start on the first
trim's limit cycle at phase 0, end on the target trim's limit cycle at phase 0, altitude
change Z(end) − Z(0) ≥ 0 (no height traded for energy) or = ``climb``; minimum positive
mechanical energy ∫ max(P, 0) dt (softplus-smoothed in the NLP) or minimum time. Parameters
that are not controls take the target trim's values from the first cycle. Its options are the
fields of :class:`ManoeuvreSettings`, checked once when the object is made, given as
``settings=`` or as keywords.

The check (:meth:`~orni_casadi.optim.HorizonResult.verify`): every cycle re-simulated from the
NLP's node by scipy's DOP853 (rtol 1e-11) on the vehicle's right-hand side; the energy, X and Z
reported are integrated segment by segment from the nodes with the exact max(P, 0).

:func:`naive_manoeuvre` is the reference: the kinematics switched to the target trim's at once
and the target trim's periodic LQR (the problem's ``[control]``) left to bring the vehicle
there over the same number of cycles. :func:`track_manoeuvre` flies the optimal schedule with a
time-varying LQR (finite-horizon Riccati recursion along the trajectory, terminal cost the
target's periodic P) under the ``[control]`` perturbation and gust, then hands over to the
target's periodic LQR.

Solver setting: IPOPT's limited-memory Hessian by default (exact gradient and Jacobian from
CasADi's AD); ``hessian="exact"`` takes second derivatives through every RK8 step of every
segment (seconds per evaluation for the vehicle, see the README's timings). Transcription:
multiple shooting on the trim's segments (default) or ``discretization="collocation"``
(Legendre degree 4 on the same elements), whose exact Hessian only needs second derivatives of
the right-hand side at the collocation points.
"""

from __future__ import annotations

import numbers
from collections.abc import Callable, Mapping
from dataclasses import dataclass, fields, is_dataclass, replace
from types import MappingProxyType
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from ...control.closed_loop import FeedbackSimulation, simulate_periodic_feedback
from ...control.tvlqr import (
    TrackingSimulation,
    TrajectoryLinearization,
    simulate_tracking,
    tvlqr,
)
from ...discretization import Collocation, Discretization, Shooting, as_discretization
from ...errors import ConvergenceError, InputError, check_flag
from ...integrators import segment_map
from ...optim.horizon import (
    HESSIANS,
    HorizonOCP,
    HorizonResult,
    HorizonVerification,
    segment_integrals,
)
from ...progress import Progress, as_progress
from ..flight.envelope import Envelope, EnvelopeLimits, envelope_of_samples
from ..flight.feedback import LQRDesign, design_lqr
from ..flight.trim import TARGET_SEARCHES, Trim, trim_at
from ..model.kinematics import SinusoidalKinematics
from ..model.params import ControlSpec
from ..model.vehicle import BLEND_START, STATE_NAMES, Ornithopter, previous_name
from .nlp import DEFAULT_BOUNDS

if TYPE_CHECKING:
    from ...export import ExportResult

__all__ = ["DEFAULT_CONTROLS", "DEFAULT_STATE_BOUNDS", "Manoeuvre", "ManoeuvreSettings",
           "NaiveManoeuvre", "TrackedManoeuvre", "export_manoeuvre", "naive_manoeuvre",
           "plan_manoeuvre", "track_manoeuvre"]

#: The default manoeuvre controls: flapping frequency, flapping amplitude, elevator.
DEFAULT_CONTROLS = ("frequency", "C_h", "delta_e")
#: The default path constraints at every node (SI): forward flight, U ≥ 1 m/s, with the
#: pitch attitude within ±90° (upright, as the validity envelope's cycle-mean pitch).
DEFAULT_STATE_BOUNDS = {"U": (1.0, np.inf), "Theta": (-np.pi / 2, np.pi / 2)}
OBJECTIVES = ("energy", "time")


def _check_pairs(name: str, value: object) -> Mapping[str, tuple[float, float]]:
    """A read-only copy of ``{name: (lower, upper)}`` with lower <= upper (±inf allowed)."""
    if not isinstance(value, Mapping):
        raise InputError(f"{name}: expected a mapping name -> (lower, upper), got {value!r}")
    out = {}
    for k, pair in value.items():
        try:
            lo, hi = (float(v) for v in pair)
        except (TypeError, ValueError):
            raise InputError(f"{name}[{k!r}]: expected (lower, upper), got {pair!r}") from None
        if not lo <= hi:   # also NaN
            raise InputError(f"{name}[{k!r}]: expected lower <= upper, got {pair!r}")
        out[str(k)] = (lo, hi)
    return MappingProxyType(out)


def _thawed(value: object) -> object:
    """A field's value with its read-only mappings as dicts (for pickling)."""
    if isinstance(value, MappingProxyType):
        return {k: _thawed(v) for k, v in value.items()}
    return value


def _rebuilt(cls: type, values: dict) -> object:
    return cls(**values)


def _plain(value: object) -> object:
    """A settings value as plain Python values (for records): mappings as dicts, tuples as
    lists, dataclasses (limits, discretisations) as dicts with their type."""
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (tuple, list)):
        return [_plain(v) for v in value]
    if is_dataclass(value) and not isinstance(value, type):
        return {"type": type(value).__name__,
                **{f.name: _plain(getattr(value, f.name)) for f in fields(value)}}
    return value


@dataclass(frozen=True)
class ManoeuvreSettings:
    """The options of :func:`plan_manoeuvre`, checked once when made (immutable).

    Every field is checked in ``__post_init__`` (an :class:`~orni_casadi.errors.InputError`
    names the field and the value); the checks that need the vehicle or the trims (control
    names, the trims' limit cycles within ``state_bounds``) are made by
    :func:`plan_manoeuvre`. Mappings are held as read-only copies. Change a field with
    :func:`dataclasses.replace`, which checks again.

    Attributes
    ----------
    controls : tuple of str
        Parameters free per cycle (default frequency, C_h, delta_e).
    objective : {"energy", "time"}
        Least positive mechanical energy, or least time (needs ``frequency`` a control).
    climb : float or None
        Altitude change Z(end) − Z(0) [m]; None (default): at least 0.
    bounds : mapping name -> (lower, upper) or None
        Bounds of the controls (SI), over the documented :data:`~.nlp.DEFAULT_BOUNDS`.
    smoothing : float
        ε of the softplus of the positive power in the NLP [W].
    steps : int
        RK8 steps per shooting segment (the segments are the trim's).
    ipopt_options : mapping or None
        IPOPT options (default: optimality tol 1e-6 with the constraints to 1e-10, 500
        iterations); a ``hessian_approximation`` given here wins over ``hessian``.
    hessian : {"limited-memory", "exact"}
        IPOPT's Hessian of the Lagrangian (:meth:`~orni_casadi.optim.HorizonOCP.solve`).
    discretization : Shooting, Collocation, str or None
        Transcription: None or ``"shooting"`` (the trim's segments, RK8 × ``steps``),
        ``"collocation"`` (Legendre degree 4, one element per trim segment) or a
        ``Collocation(...)`` (its ``elements`` per cycle).
    lift_controls : bool or None
        Per-segment copies of the controls in the NLP (default: with the limited-memory
        Hessian; see :meth:`~orni_casadi.optim.HorizonOCP.solve`).
    max_flap_jump : float or None
        Largest jump of the flapping angle at a cycle boundary [rad] for flap controls
        (C_h, phi0) that are not blended (default 1°; None: no limit). Such a control is
        constant per cycle and a cycle starts at phase 0, where Eq. (1) gives φ = φ0 + C_h:
        the wing would move at once by its change, so its changes (from the start trim,
        between cycles and to the target trim) are limited to this.
        :meth:`Manoeuvre.kinematics_jumps` reports what the solution does.
    guess : {"blend", "target"}
        IPOPT's initial controls: blended linearly from the start trim's to the target's
        over the cycles, or the target's in every cycle (the naive manoeuvre's kinematics);
        the node states blend the two limit cycles either way.
    blend : bool
        Blend the kinematic controls other than the frequency (C_h, phi0, C_t, … when they
        are controls) over each cycle from the previous cycle's value
        (:meth:`~.model.vehicle.Ornithopter.blending`, :meth:`~orni_casadi.optim.HorizonOCP.blend`):
        φ, φ̇ and φ̈ stay continuous from the start trim through every cycle, and the last
        cycle blends to the target trim's value. Default True; False: constant per cycle
        (with ``max_flap_jump``). The frequency changes per cycle either way (at phase 0,
        where φ̇ = 0 for Eq. (1)); the elevator and other parameters change in steps.
    state_bounds : mapping state name -> (lower, upper)
        Bounds on the states (SI) at every node; None when made: :data:`DEFAULT_STATE_BOUNDS`
        (U ≥ 1 m/s, |Θ| ≤ 90°); ``{}`` for none.
    allow_invalid_trims : bool
        Accept end trims outside the model's validity envelope (``Trim.valid`` false, e.g.
        an inverted or tail-first orbit the trim found at the given values). Default: such a
        trim is an :class:`~orni_casadi.errors.InputError` naming the envelope's reasons.
    envelope_limits : EnvelopeLimits or bool
        Constrain every cycle to the limits of the validity envelope (True: the default
        :class:`~.flight.envelope.EnvelopeLimits`), as per-cycle integrals: reduced frequency
        k = π f c̄ / V̄ ≤ k_max and advance ratio J = V̄ / (2 Φ f R) ≥ J_min, i.e. the
        distance flown through the air in the cycle ∫ V dt ≥ π c̄ / k_max and
        ≥ 2 J_min R Φ_k (Φ_k the peak-to-peak flapping angle of Eq. (1); for a blended C_h
        both estimates C_h,k−1 + C_h(½) and C_h,k + C_h(½)); the fraction of cycle and
        outer span above the strip stall angle (counted with a smooth indicator of width
        1°); the cycle-mean body angle of attack within its range. Each is kept 1 % (k, J),
        0.01 (fraction) or 0.1° (α) inside its limit, since
        :meth:`Manoeuvre.cycle_envelopes`, which reports every limit, samples the cycles and
        counts sharply. False: none of these constraints.
    target_search : {"continuation", "newton"}
        How the target trim is found: by following the start trim's branch to the target
        values along a straight line in the changed parameters
        (:func:`~orni_casadi.continuation.continue_to`), then :func:`~.flight.trim.trim` from
        the orbit it reaches (default; a fold on the way is an
        :class:`~orni_casadi.errors.InputError` saying where), or by
        :func:`~.flight.trim.trim` at the target values from its own guess, which may converge
        to an orbit not connected to the start trim.
    """

    controls: tuple[str, ...] = DEFAULT_CONTROLS
    objective: str = "energy"
    climb: float | None = None
    bounds: Mapping[str, tuple[float, float]] | None = None
    smoothing: float = 0.05
    steps: int = 3
    ipopt_options: Mapping[str, object] | None = None
    hessian: str = "limited-memory"
    discretization: Discretization | str | None = None
    lift_controls: bool | None = None
    max_flap_jump: float | None = float(np.radians(1.0))
    guess: str = "blend"
    blend: bool = True
    state_bounds: Mapping[str, tuple[float, float]] | None = None
    allow_invalid_trims: bool = False
    envelope_limits: EnvelopeLimits | bool = True
    target_search: str = "continuation"

    def __post_init__(self) -> None:
        def put(name: str, value: object) -> None:
            object.__setattr__(self, name, value)   # normalised values on a frozen object

        c = self.controls
        try:  # once: a generator is used up by the check
            names = None if isinstance(c, str) else tuple(c)
        except TypeError:
            names = None
        if names is None or not all(isinstance(n, str) for n in names):
            raise InputError(f"controls: expected a sequence of parameter names, got {c!r}")
        put("controls", names)
        if not self.controls:
            raise InputError("controls: expected at least one parameter name, got none")
        if self.objective not in OBJECTIVES:
            raise InputError(f"objective: expected one of {OBJECTIVES}, got "
                             f"{self.objective!r}")
        if self.objective == "time" and "frequency" not in self.controls:
            raise InputError("objective 'time': the horizon is free only when 'frequency' is "
                             "a control")
        if self.climb is not None:
            ok = (not isinstance(self.climb, bool) and np.ndim(self.climb) == 0
                  and np.isrealobj(self.climb) and np.isfinite(self.climb))
            if not ok:
                raise InputError(f"climb: expected a finite height in m, got {self.climb!r}")
            put("climb", float(self.climb))
        if self.bounds is not None:
            put("bounds", _check_pairs("bounds", self.bounds))
        if not (isinstance(self.smoothing, numbers.Real) and np.isfinite(self.smoothing)
                and self.smoothing > 0):
            raise InputError(f"smoothing: expected a positive number, got {self.smoothing!r}")
        put("smoothing", float(self.smoothing))
        if (isinstance(self.steps, bool) or not isinstance(self.steps, numbers.Integral)
                or self.steps < 1):
            raise InputError(f"steps: expected a positive integer, got {self.steps!r}")
        put("steps", int(self.steps))
        if self.ipopt_options is not None:
            if not (isinstance(self.ipopt_options, Mapping)
                    and all(isinstance(k, str) for k in self.ipopt_options)):
                raise InputError(f"ipopt_options: expected a mapping of option names, got "
                                 f"{self.ipopt_options!r}")
            put("ipopt_options", MappingProxyType(dict(self.ipopt_options)))
        if self.hessian not in HESSIANS:
            raise InputError(f"hessian: expected one of {HESSIANS}, got {self.hessian!r}")
        if self.discretization is not None:
            as_discretization(self.discretization)   # raises, naming it, if it is none
        if self.lift_controls is not None:
            put("lift_controls", check_flag(self.lift_controls, "lift_controls"))
        m = self.max_flap_jump
        if m is not None:
            if not (isinstance(m, numbers.Real) and np.isfinite(m) and m >= 0):
                raise InputError(f"max_flap_jump: expected a non-negative angle in rad, got "
                                 f"{m!r}")
            put("max_flap_jump", float(m))
        if self.guess not in ("blend", "target"):
            raise InputError(f"guess: expected 'blend' or 'target', got {self.guess!r}")
        put("blend", check_flag(self.blend, "blend"))
        sb = _check_pairs("state_bounds", DEFAULT_STATE_BOUNDS if self.state_bounds is None
                          else self.state_bounds)
        bad = [k for k in sb if k not in STATE_NAMES]
        if bad:
            raise InputError(f"state_bounds: unknown states {bad}; states are "
                             f"{list(STATE_NAMES)}")
        put("state_bounds", sb)
        put("allow_invalid_trims", check_flag(self.allow_invalid_trims, "allow_invalid_trims"))
        lim = self.envelope_limits
        if not isinstance(lim, (bool, np.bool_, EnvelopeLimits)):
            raise InputError(f"envelope_limits: expected EnvelopeLimits, True or False, got "
                             f"{lim!r}")
        put("envelope_limits", lim if isinstance(lim, EnvelopeLimits) else bool(lim))
        geometry = [g for g in ("wing_area", "span") if g in self.controls]
        if self.envelope_limits is not False and geometry:
            raise InputError(f"envelope_limits: the wing's size {geometry} is a control; pass "
                             "envelope_limits=False")
        if self.target_search not in TARGET_SEARCHES:
            raise InputError(f"target_search: expected one of {list(TARGET_SEARCHES)}, got "
                             f"{self.target_search!r}")

    def __reduce__(self):
        # Read-only mappings neither pickle nor deep-copy: rebuild (and re-check) from dicts,
        # so that settings travel to Dask workers and through copy.deepcopy.
        return (_rebuilt, (type(self), {f.name: _thawed(getattr(self, f.name))
                                        for f in fields(self)}))

    def as_dict(self) -> dict[str, object]:
        """The settings as plain values, one entry per field (for a run's record).

        Returns
        -------
        dict
            Field name -> value; mappings as dicts, tuples as lists, limits and
            discretisation objects as dicts with their ``type``.
        """
        return {f.name: _plain(getattr(self, f.name)) for f in fields(self)}


@dataclass(frozen=True, eq=False)
class Manoeuvre:
    """An optimal manoeuvre between two trims.

    Attributes
    ----------
    model : Ornithopter
        The vehicle.
    flown : Ornithopter
        The vehicle the schedule flies: ``model`` with the blended controls
        (:meth:`~.model.vehicle.Ornithopter.blending`; ``model`` itself when nothing is blended).
        ``result.params`` are its parameter vectors.
    start, target : Trim
        The end trims (limit cycles found by :func:`~.flight.trim.trim`).
    result : HorizonResult
        The NLP's solution (nodes, per-cycle controls, IPOPT status).
    verification : HorizonVerification
        The cycle-by-cycle DOP853 check.
    energy : float
        ∫ max(P, 0) dt over the manoeuvre [J], exact positive part, from the nodes.
    segment_energy : ndarray (cycles · segments,)
        Its value per segment [J].
    X, Z : ndarray (cycles · segments + 1,)
        Horizontal distance and altitude from the start [m] at the nodes.
    terminal_defect : float
        ‖x − x_target‖∞ at the end: the larger of the NLP's end node and the last cycle
        simulated by DOP853 from the NLP's node.
    objective : str
        ``"energy"`` or ``"time"``.
    climb : float or None
        Prescribed altitude change [m] (None: Z(end) − Z(0) ≥ 0).
    start_values, target_values : dict name -> float
        The parameter values (SI) of the two trims that were given.
    state_bounds : dict state name -> (lower, upper)
        The path constraints at the nodes (SI; ±inf: free).
    """

    model: Ornithopter
    flown: Ornithopter
    start: Trim
    target: Trim
    result: HorizonResult
    verification: HorizonVerification
    energy: float
    segment_energy: np.ndarray
    X: np.ndarray
    Z: np.ndarray
    terminal_defect: float
    objective: str
    climb: float | None
    start_values: dict[str, float]
    target_values: dict[str, float]
    state_bounds: dict[str, tuple[float, float]]

    @property
    def converged(self) -> bool:
        """IPOPT reported success."""
        return self.result.success

    @property
    def duration(self) -> float:
        """Length of the manoeuvre [s]."""
        return self.result.duration

    @property
    def cycles(self) -> int:
        """Number of flapping cycles."""
        return self.result.problem.cycles

    def node_power(self) -> np.ndarray:
        """Mechanical power P [W] at the nodes (each with its segment's parameters).

        Returns
        -------
        ndarray (cycles · segments + 1,)
        """
        r = self.result
        ts = np.append(r.segment_times[:, 0], r.segment_times[-1, 1])
        ps = np.vstack([r.params, r.params[-1:]])
        fn = self.flown.power.map(ts.size)
        return np.asarray(fn(ts[None, :], r.nodes.T, ps.T)[0]).ravel()

    def kinematics_jumps(self) -> dict[str, float]:
        """The largest jumps of the prescribed wing motion at the cycle boundaries.

        A control that is constant per cycle and not blended moves the wing at once where its
        harmonics are not zero at the boundary phase (for Eq. (1) at phase 0, φ = φ0 + C_h: a
        change of C_h is a jump of φ); blended controls change continuously. Boundaries
        include the hand-overs from the start trim and to the target trim.

        Returns
        -------
        dict
            ``flap_angle`` — largest |Δφ| [rad]; ``flap_rate`` — largest |Δφ̇| [rad/s];
            ``tip_twist_angle`` — largest |Δη| at the tip [rad]; ``boundary`` — the cycle
            boundary (0 … cycles) of the largest flap jump.
        """
        fm, r = self.flown, self.result
        N, K = r.problem.segments, self.cycles
        fn = fm.wing_angles
        fi = fm.param_names.index("frequency")
        ph = r.problem.phase0

        def at(t: float, p: np.ndarray) -> np.ndarray:
            return np.concatenate([np.asarray(v, float).ravel() for v in fn(t, p)])

        pa = fm.embed_params(self.start.orbit.p_values)
        pb = fm.embed_params(self.target.orbit.p_values)
        # wing angles just before and just after each boundary
        before = [at((ph + 1.0) / pa[fi], pa)]
        after = []
        for k in range(K):
            after.append(at(r.segment_times[k * N, 0], r.params[k * N]))
            before.append(at(r.segment_times[(k + 1) * N - 1, 1], r.params[(k + 1) * N - 1]))
        after.append(at(ph / pb[fi], pb))
        jumps = np.abs(np.array(after) - np.array(before))
        k = int(np.argmax(jumps[:, 0]))
        return {"flap_angle": float(jumps[k, 0]), "flap_rate": float(np.max(jumps[:, 1])),
                "tip_twist_angle": float(np.max(jumps[:, 2])), "boundary": k}

    def cycle_envelopes(self, *, samples: int = 4) -> list[Envelope]:
        """The validity envelope (:func:`~.flight.envelope.envelope_of_samples`) of every cycle.

        Each segment is sampled ``samples`` times by the fixed-step integrator of the NLP
        from its node (with the cycle's parameters, blends included), so a cycle's statistics
        are those a trim's envelope takes over its period.

        Parameters
        ----------
        samples : int
            Samples per shooting segment.

        Returns
        -------
        list of Envelope
            One per cycle.
        """
        if int(samples) != samples or samples < 1:
            raise InputError(f"samples: expected a positive integer, got {samples!r}")
        r, fm = self.result, self.flown
        N, K, S = r.problem.segments, self.cycles, int(samples)
        KN = K * N
        flow = segment_map(fm.system, r.problem.integrator, r.problem.steps).flow.map(KN)
        t0 = r.segment_times[:, 0]
        dt = r.segment_times[:, 1] - t0
        # states at t0 + dt·i/S of every segment, i = 0 … S − 1 (row j·S + i)
        xs = np.empty((KN * S, fm.system.n_x))
        for i in range(S):
            xs[i::S] = np.asarray(flow(r.nodes[:KN].T, t0[None, :], (dt * i / S)[None, :],
                                       r.params.T)).T
        ts = (t0[:, None] + dt[:, None] * np.arange(S)[None, :] / S).ravel()
        ps = np.repeat(r.params, S, axis=0)
        # each cycle's samples closed by its end node (with its last segment's parameters)
        last = np.arange(1, K + 1) * N
        ts = np.concatenate([ts, r.segment_times[last - 1, 1]])
        xs = np.vstack([xs, r.nodes[last]])
        ps = np.vstack([ps, r.params[last - 1]])
        M = ts.size
        fp = np.vstack([np.asarray(v) for v in
                        fm.flight_path.map(M)(ts[None, :], xs.T, ps.T)]).T
        sa = np.asarray(fm.strip_kinematics.map(M)(ts[None, :], xs.T, ps.T)).T
        ta = np.asarray(fm.tail_angles.map(M)(ts[None, :], xs.T, ps.T)[0]).ravel()
        ith = STATE_NAMES.index("Theta")
        out = []
        for k in range(K):
            rows = np.append(np.arange(k * N * S, (k + 1) * N * S), KN * S + k)
            out.append(envelope_of_samples(fm, r.params[k * N], ts[rows], fp[rows], sa[rows],
                                           xs[rows, ith], tail_alpha=ta[rows]))
        return out

    def __repr__(self) -> str:
        status = "success" if self.converged else f"FAILED ({self.result.status})"
        return (f"Manoeuvre({status}, {self.cycles} cycles, {self.duration:.4g} s, energy "
                f"{self.energy:.4g} J, terminal defect {self.terminal_defect:.2e}, "
                f"simulation defect {self.verification.simulation_defect:.2e})")


@dataclass(frozen=True, eq=False)
class NaiveManoeuvre:
    """The kinematics switched at once, the target's periodic LQR bringing the vehicle there.

    Attributes
    ----------
    run : FeedbackSimulation
        The closed-loop simulation over the cycles (node states, inputs).
    energy : float
        ∫ max(P, 0) dt [J] (NaN if the run diverged).
    duration : float
        Its length [s].
    final_error : float
        ‖x − x_target‖₂ at the end.
    """

    run: FeedbackSimulation
    energy: float
    duration: float
    final_error: float

    def __repr__(self) -> str:
        return (f"NaiveManoeuvre(energy {self.energy:.4g} J, {self.duration:.4g} s, final "
                f"|e| {self.final_error:.2e})")


@dataclass(frozen=True, eq=False)
class TrackedManoeuvre:
    """The optimal schedule flown under a perturbation and a gust, closed and open loop.

    Attributes
    ----------
    closed, open : TrackingSimulation
        Over the manoeuvre, with the TV-LQR and without feedback.
    closed_handover, open_handover : FeedbackSimulation or None
        Afterwards, on the target trim with its periodic LQR (closed) or none (open); None if
        the manoeuvre part diverged.
    gains : ndarray (cycles · segments, m, n)
        The TV-LQR gains.
    u_ref : ndarray (cycles · segments, m)
        The feedback inputs' values along the manoeuvre.
    u_lower, u_upper : tuple of float
        Their limits (``[control].limits``).
    closed_error, open_error : float
        ‖x − x_target‖₂ at the end of the hand-over (inf: diverged).
    input_names : tuple of str
        The feedback inputs.
    trajectory : TrajectoryLinearization
        The optimal trajectory and its linearisation in the feedback inputs (phase time).
    design : LQRDesign
        The target trim's periodic LQR (the hand-over controller and the [control] spec).
    start_state : ndarray (n,)
        The perturbed start, first node + ``[control].perturbation``.
    impulses : tuple of (int, int, float)
        The gust as (segment step, state index, increment) within the manoeuvre (empty when
        ``[control.gust]`` falls after it).
    handover_periods : int
        Target periods flown after the manoeuvre.
    """

    closed: TrackingSimulation
    open: TrackingSimulation
    closed_handover: FeedbackSimulation | None
    open_handover: FeedbackSimulation | None
    gains: np.ndarray
    u_ref: np.ndarray
    u_lower: tuple[float, ...]
    u_upper: tuple[float, ...]
    closed_error: float
    open_error: float
    input_names: tuple[str, ...]
    trajectory: TrajectoryLinearization
    design: LQRDesign
    start_state: np.ndarray
    impulses: tuple[tuple[int, int, float], ...]
    handover_periods: int

    @property
    def final_state(self) -> np.ndarray:
        """The closed loop's state at the end of the hand-over (NaN if it diverged)."""
        if self.closed_handover is not None:
            return self.closed_handover.states[-1].copy()
        return self.closed.states[-1].copy()

    def __repr__(self) -> str:
        return (f"TrackedManoeuvre(inputs {', '.join(self.input_names)}: final |e| closed "
                f"{self.closed_error:.2e}, open {self.open_error:.2e})")


def _values(model: Ornithopter, values: Mapping[str, float] | None, what: str
            ) -> dict[str, float]:
    out = {}
    for k, v in (values or {}).items():
        if k not in model.param_names:
            raise InputError(f"{what}: unknown parameter {k!r}; parameters are "
                             f"{list(model.param_names)}")
        if not np.isfinite(v):
            raise InputError(f"{what}: {k} = {v!r} is not a finite number")
        out[k] = float(v)
    if "frequency" in out and out["frequency"] <= 0:
        raise InputError(f"{what}: frequency must be positive, got {out['frequency']}")
    return out


def _end_trim(model: Ornithopter, what: str, values: dict[str, float], *,
              start: Trim | None = None, target_search: str = "newton") -> Trim:
    """A manoeuvre's start or target trim (:func:`.flight.trim.trim_at`); converged or raises."""
    try:
        tr = trim_at(model, target_search=target_search, start=start, **values)
    except InputError as exc:
        raise InputError(f"{what}: {exc} (orni manoeuvre --target-search newton)") from None
    if not tr.converged:
        raise ConvergenceError(f"{what}: no trim at {values}: {tr.orbit.message}", tr.orbit)
    return tr


def _settings_of(settings: ManoeuvreSettings | None, options: dict[str, object]
                 ) -> ManoeuvreSettings:
    """The settings of a plan: ``settings`` and the keywords, each option given once."""
    names = {f.name for f in fields(ManoeuvreSettings)}
    unknown = sorted(set(options) - names)
    if unknown:
        # what Python says of an unknown keyword: the options are keywords of the function
        raise TypeError(f"plan_manoeuvre() got an unexpected keyword argument {unknown[0]!r}")
    if settings is None:
        return ManoeuvreSettings(**options)
    if not isinstance(settings, ManoeuvreSettings):
        raise InputError(f"settings: expected ManoeuvreSettings, got {settings!r}")
    merged = replace(settings, **options)     # the keywords checked as the fields are
    clash = [f"{k}: {getattr(merged, k)!r} differs from settings.{k} = "
             f"{getattr(settings, k)!r}" for k in options
             if getattr(merged, k) != getattr(settings, k)]
    if clash:
        raise InputError("; ".join(clash) + "; give each option in one place")
    return settings


def plan_manoeuvre(model: Ornithopter, *, cycles: int,
                   start: Mapping[str, float] | None = None,
                   target: Mapping[str, float] | None = None,
                   start_trim: Trim | None = None, target_trim: Trim | None = None,
                   settings: ManoeuvreSettings | None = None,
                   progress: bool | Callable[[str], None] | Progress | None = False,
                   **options: object) -> Manoeuvre:
    """Solve for the optimal manoeuvre from one trim to another over ``cycles`` cycles.

    The options are the fields of :class:`ManoeuvreSettings`, given as ``settings=`` or
    one by one as keywords (``plan_manoeuvre(model, cycles=4, blend=False)``); both may be
    given, each option in one place: a keyword whose value differs from the settings' is
    an :class:`~orni_casadi.errors.InputError` naming it (an equal one is accepted).

    Parameters
    ----------
    model : Ornithopter
        The vehicle.
    cycles : int
        Flapping cycles of the manoeuvre.
    start, target : mapping name -> float, optional
        Parameter values (SI) of the start and target trims (default: the problem's).
    start_trim, target_trim : Trim, optional
        Already computed end trims (skip the trims).
    settings : ManoeuvreSettings, optional
        The options (default ``ManoeuvreSettings()`` with the keywords).
    progress : bool, callable or Progress
        Report the stages (:mod:`orni_casadi.progress`; default quiet; True: lines and a
        count of IPOPT's iterations on stderr). A callable gets, as ``progress(message)``:
        ``"start trim: given"`` or ``"start trim at {...}: solving"`` and the same for the
        target (stage ``"trim"``), ``"manoeuvre NLP: n cycles, controls ..."`` (stage
        ``"build"``), the solve's messages (:meth:`~orni_casadi.optim.horizon.HorizonOCP.solve`:
        the NLP's size, ``"IPOPT iteration k: ..."`` per iteration with ``done=k``, stage
        ``"ipopt"``, and ``"IPOPT <status> in k iterations (t s)"``, stage ``"solved"``),
        ``"checking the plan: ..."`` (stage ``"check"``) and at the end ``"manoeuvre
        converged: ..."`` or ``"manoeuvre FAILED: ..."`` (stage ``"end"``). Not a field of
        the settings: it changes nothing in the plan, nor in its record.
    **options
        Fields of :class:`ManoeuvreSettings` (documented there) as keywords.

    Returns
    -------
    Manoeuvre
        Check ``converged``: a failed solve is returned with IPOPT's status, never silently.

    Raises
    ------
    InputError
        An option out of its range (naming it), a control that is not a parameter of the
        model, end trims outside the validity envelope or limit cycles outside
        ``state_bounds``.
    ConvergenceError
        No trim found at the start or target values.
    TypeError
        A keyword that is not an option.
    """
    s = _settings_of(settings, options)
    bad = [c for c in s.controls if c not in model.param_names]
    if bad:
        raise InputError(f"controls: unknown parameter(s) {bad}; parameters are "
                         f"{list(model.param_names)}")
    sv, tv = _values(model, start, "start"), _values(model, target, "target")
    report = as_progress(progress, "manoeuvre")
    ta, tb = _end_trims(model, sv, tv, start_trim, target_trim, s, report)
    report(f"manoeuvre NLP: {cycles} cycle{'s' if cycles != 1 else ''}, controls "
           f"{', '.join(s.controls)}, objective {s.objective}", stage="build")
    ocp, flown = _manoeuvre_problem(model, cycles, ta, tb, tv, s)
    ip = {"tol": 1e-6, "constr_viol_tol": 1e-10, "max_iter": 500}
    ip.update(s.ipopt_options or {})
    res = ocp.solve(hessian=str(ip.pop("hessian_approximation", s.hessian)), ipopt_options=ip,
                    lift_controls=s.lift_controls, progress=report)
    report("checking the plan: DOP853 simulation of the cycles, energy and path integrals",
           stage="check")
    man = _checked_manoeuvre(model, flown, ta, tb, res, sv, tv, s)
    report(f"manoeuvre {'converged' if man.converged else 'FAILED'}: IPOPT {res.status}, "
           f"terminal defect {man.terminal_defect:.2e}", stage="end")
    return man


def _end_trims(model: Ornithopter, sv: dict[str, float], tv: dict[str, float],
               start_trim: Trim | None, target_trim: Trim | None, s: ManoeuvreSettings,
               report: Progress) -> tuple[Trim, Trim]:
    """The start and target trims (given or found), inside the validity envelope unless
    ``allow_invalid_trims``."""
    def say(what: str, given: Trim | None, vals: dict[str, float]) -> None:
        report(f"{what} trim: given" if given is not None else
               f"{what} trim at {vals or 'the problem values'}: solving", stage="trim")

    say("start", start_trim, sv)
    ta = start_trim or _end_trim(model, "start", sv)
    say("target", target_trim, tv)
    tb = target_trim or _end_trim(model, "target", tv, start=ta, target_search=s.target_search)
    for tr, what, vals in ((ta, "start", sv), (tb, "target", tv)):
        if tr.valid is False and not s.allow_invalid_trims:
            raise InputError(
                f"{what}: the trim at {vals or 'the problem values'} is outside the model's "
                f"validity envelope: {'; '.join(tr.validity_reasons)}. Choose other values "
                "(orni map shows where the trims are valid) or pass allow_invalid_trims=True "
                "(orni manoeuvre --allow-invalid-trims)")
    return ta, tb


def _manoeuvre_problem(model: Ornithopter, cycles: int, ta: Trim, tb: Trim,
                       tv: dict[str, float], s: ManoeuvreSettings
                       ) -> tuple[HorizonOCP, Ornithopter]:
    """The manoeuvre's NLP (see :func:`plan_manoeuvre`) and the vehicle it flies."""
    controls = list(s.controls)
    names = list(model.param_names)
    pa = dict(zip(names, ta.orbit.p_values, strict=True))
    pb = dict(zip(names, tb.orbit.p_values, strict=True))
    blended = [c for c in controls if s.blend and c in model.kinematics.param_names
               and c != "frequency" and c not in model.blend]
    flown = model.blending(blended)
    base = flown.system.replace(p_values=flown.embed_params(model.params(**tv)))
    disc = s.discretization
    if disc is None or disc == "shooting":
        disc = Shooting(segments=tb.orbit.segments, integrator="rk8", steps=s.steps)
    elif disc == "collocation":
        disc = Collocation(elements=tb.orbit.segments, degree=4)
    ocp = HorizonOCP(base, cycles=cycles, controls=controls, frequency="frequency",
                     steps=s.steps, discretization=disc,
                     blend_start=BLEND_START if blended else None)
    for c in blended:
        ocp.blend(c, previous_name(c), initial=pa[c], final=pb[c])
    lims = dict(DEFAULT_BOUNDS)
    lims.update(s.bounds or {})
    for c in controls:
        if c in lims:
            lo, hi = lims[c]
            lo, hi = min(lo, pa[c], pb[c]), max(hi, pa[c], pb[c])
            ocp.control_bounds(c, lo, hi)
    ocp.start_on(ta.orbit)
    ocp.end_on(tb.orbit)
    if s.state_bounds:
        _bound_states(ocp, s.state_bounds, ta, tb)
    flap = [c for c in ("C_h", "phi0") if c in controls and c not in blended]
    if s.max_flap_jump is not None and flap:
        _limit_flap_jumps(ocp, flap, blended, pa, pb, s.max_flap_jump)
    t, x, p = flown.t, flown.x, flown.p
    if s.envelope_limits is not False:
        _constrain_envelope(ocp, flown, pb, blended,
                            EnvelopeLimits() if s.envelope_limits is True
                            else s.envelope_limits)
    dz = ocp.quadrature("Z", flown.flight_path(t, x, p)[1])
    ocp.subject_to(dz >= 0.0 if s.climb is None else dz == s.climb)
    if s.objective == "energy":
        ocp.minimize(ocp.energy(flown.power(t, x, p)[0], smoothing=s.smoothing))
    else:
        ocp.minimize(ocp.duration)
    w = (np.arange(cycles) + 0.5) / cycles if s.guess == "blend" else np.ones(cycles)
    ocp.set_initial(controls={c: pa[c] + (pb[c] - pa[c]) * w for c in controls})
    return ocp, flown


def _bound_states(ocp: HorizonOCP, bounds: Mapping[str, tuple[float, float]], ta: Trim,
                  tb: Trim) -> None:
    """The path constraints at the nodes, refused when an end trim's limit cycle leaves
    them (the manoeuvre could not start or end there)."""
    lo = np.full(len(STATE_NAMES), -np.inf)
    hi = np.full(len(STATE_NAMES), np.inf)
    for k, (a, b) in bounds.items():
        i = STATE_NAMES.index(k)
        lo[i], hi[i] = a, b
    for tr, what in ((ta, "start"), (tb, "target")):
        xs = tr.orbit.trajectory(samples=4)[1]
        out = [STATE_NAMES[i] for i in range(len(lo))
               if np.any(xs[:, i] < lo[i]) or np.any(xs[:, i] > hi[i])]
        if out:
            raise InputError(f"state_bounds: the {what} trim's limit cycle leaves the "
                             f"bounds of {out}; widen them")
    ocp.state_bounds(lo, hi)


def _limit_flap_jumps(ocp: HorizonOCP, flap: list[str], blended: list[str],
                      pa: dict[str, float], pb: dict[str, float], max_jump: float) -> None:
    """|Δφ| at phase 0 ≤ ``max_jump`` at every cycle boundary for the unblended flap
    controls ``flap`` (see ``ManoeuvreSettings.max_flap_jump``)."""
    # The unblended part of φ at phase 0 of each cycle, from the start trim's through
    # the target trim's (blended controls change continuously; parameters that are not
    # controls take the target's values in every cycle).
    edge = sum(ocp.control(c) if c in flap else pb[c]
               for c in ("C_h", "phi0") if c not in blended)
    seq = ca.horzcat(ca.MX(sum(pa[c] for c in ("C_h", "phi0") if c not in blended)),
                     edge, ca.MX(sum(pb[c] for c in ("C_h", "phi0") if c not in blended)))
    d = seq[:, 1:] - seq[:, :-1]
    ocp.subject_to(ocp.bounded(np.full(d.numel(), -max_jump), ca.vec(d),
                               np.full(d.numel(), max_jump)))


def _checked_manoeuvre(model: Ornithopter, flown: Ornithopter, ta: Trim, tb: Trim,
                       res: HorizonResult, sv: dict[str, float], tv: dict[str, float],
                       s: ManoeuvreSettings) -> Manoeuvre:
    """The manoeuvre with its DOP853 check and the energy, X and Z integrated segment by
    segment from the nodes (exact max(P, 0))."""
    ver = res.verify()
    t, x, p = flown.t, flown.x, flown.p
    path = flown.flight_path(t, x, p)
    ints, _ = segment_integrals(flown.system, res.nodes, res.segment_times, res.params,
                                {"energy": ca.fmax(flown.power(t, x, p)[0], 0),
                                 "Zdot": path[1], "Xdot": path[0]})
    x_target = np.asarray(tb.orbit.state_at(tb.orbit.times[0]), dtype=float).ravel()
    defect = max(float(np.max(np.abs(res.nodes[-1] - x_target))),
                 float(np.max(np.abs(ver.cycle_ends[-1] - x_target))))
    return Manoeuvre(model=model, flown=flown, start=ta, target=tb, result=res,
                     verification=ver,
                     energy=float(np.sum(ints["energy"])), segment_energy=ints["energy"],
                     X=np.concatenate([[0.0], np.cumsum(ints["Xdot"])]),
                     Z=np.concatenate([[0.0], np.cumsum(ints["Zdot"])]),
                     terminal_defect=defect, objective=s.objective, climb=s.climb,
                     start_values=sv, target_values=tv, state_bounds=dict(s.state_bounds))


def _constrain_envelope(ocp: HorizonOCP, flown: Ornithopter, pb: dict[str, float],
                        blended: list[str], lim: EnvelopeLimits) -> None:
    """The smooth limits of the validity envelope on every cycle (see
    ``ManoeuvreSettings.envelope_limits``)."""
    t, x, p = flown.t, flown.x, flown.p
    fp = flown.flight_path(t, x, p)
    air = ocp.quadrature("envelope_airspeed", fp[4], per_cycle=True)  # ∫ V dt per cycle
    alpha = ocp.quadrature("envelope_body_alpha", fp[3], per_cycle=True)
    # the outer-strip stall fraction with a smooth indicator of |α| > α_lim (width 1°)
    a_s = flown.strip_kinematics(t, x, p)[:flown.quadrature_points]
    outer = flown.strips["s"] >= 0.5
    w_out = flown.strips["weights"][outer] / np.sum(flown.strips["weights"][outer])
    a_lim, width = lim.strip_alpha_limit, np.radians(1.0)
    above = sum(float(w) * 0.5 * (1.0 + ca.tanh((a_s[i] ** 2 - a_lim**2) / (2 * a_lim * width)))
                for w, i in zip(w_out, np.flatnonzero(outer), strict=True))
    stall = ocp.quadrature("envelope_outer_stall", above, per_cycle=True)
    cbar, R = pb["wing_area"] / pb["span"], 0.5 * pb["span"]
    K = ocp.cycles
    freq = ocp.cycle_param("frequency")
    # margins: the measured envelope (Manoeuvre.cycle_envelopes) samples the cycle and
    # counts the stall sharply and the amplitude exactly, so the NLP keeps inside the limits
    rel, frac_margin, alpha_margin = 0.01, 0.01, np.radians(0.1)
    ocp.subject_to(air.T >= np.full(K, (1 + rel) * np.pi * cbar / lim.max_reduced_frequency))
    ocp.subject_to((stall * freq).T <= np.full(K, lim.max_outer_fraction_above - frac_margin))
    if isinstance(flown.kinematics, SinusoidalKinematics):
        c_h = ocp.cycle_param("C_h")
        if "C_h" in blended:
            prev = ocp.cycle_param(previous_name("C_h"))
            mid = 0.5 * (prev + c_h)       # the blend at half cycle (S(½) = ½)
            amplitudes = [prev + mid, c_h + mid]
        else:
            amplitudes = [2.0 * c_h]
        for amp in amplitudes:
            ocp.subject_to(air.T - 2.0 * (1 + rel) * lim.min_advance_ratio * R * amp.T >= 0.0)
    lo, hi = lim.body_alpha_range
    ocp.subject_to(ocp.bounded(np.full(K, lo + alpha_margin), (alpha * freq).T,
                               np.full(K, hi - alpha_margin)))


def _lqr(tr: Trim, spec: ControlSpec | None) -> LQRDesign:
    return design_lqr(tr, spec)


def naive_manoeuvre(man: Manoeuvre, *, design: LQRDesign | None = None) -> NaiveManoeuvre:
    """The reference manoeuvre: target kinematics at once, its periodic LQR for the cycles.

    Parameters
    ----------
    man : Manoeuvre
        The optimal manoeuvre (its trims and number of cycles).
    design : LQRDesign, optional
        The target trim's periodic LQR (default from the problem's ``[control]``).

    Returns
    -------
    NaiveManoeuvre
    """
    design = design or _lqr(man.target, None)
    spec, orbit, lin = design.spec, man.target.orbit, design.lin
    run = simulate_periodic_feedback(orbit, lin, design.lqr.K, man.result.nodes[0],
                                     periods=man.cycles, u_lower=spec.lower,
                                     u_upper=spec.upper)
    duration = man.cycles * orbit.period
    if run.diverged:
        return NaiveManoeuvre(run=run, energy=float("nan"), duration=duration,
                              final_error=float("inf"))
    n_steps = run.inputs.shape[0]
    h = orbit.period / lin.segments
    st = np.column_stack([run.times[:-1], run.times[:-1] + h])
    params = np.tile(np.asarray(orbit.p_values, float), (n_steps, 1))
    params[:, list(lin.input_indices)] = run.inputs
    m = man.model
    power = m.power(m.t, m.x, m.p)[0]
    ints, _ = segment_integrals(m.system, run.states, st, params,
                                {"energy": ca.fmax(power, 0)})
    return NaiveManoeuvre(run=run, energy=float(np.sum(ints["energy"])), duration=duration,
                          final_error=run.final_error)


def track_manoeuvre(man: Manoeuvre, *, design: LQRDesign | None = None,
                    handover_periods: int | None = None) -> TrackedManoeuvre:
    """Fly the optimal schedule with a TV-LQR under the ``[control]`` perturbation and gust.

    Parameters
    ----------
    man : Manoeuvre
        The optimal manoeuvre.
    design : LQRDesign, optional
        The target trim's periodic LQR (inputs, weights, limits, perturbation, gust; default
        from the problem's ``[control]``).
    handover_periods : int, optional
        Periods flown on the target trim afterwards (default ``[control].periods``).

    Returns
    -------
    TrackedManoeuvre
    """
    design = design or _lqr(man.target, None)
    spec = design.spec
    H = spec.periods if handover_periods is None else int(handover_periods)
    if H < 0:
        raise InputError(f"handover_periods: expected a non-negative integer, got {H}")
    lin = man.result.linearize(list(spec.inputs))
    gains = tvlqr(lin.A, lin.B, np.diag(spec.state_weights), np.diag(spec.input_weights),
                  terminal=design.lqr.P[0]).K
    N = man.result.problem.segments
    gust_step = spec.gust_period * N

    def gust(step: int, x: np.ndarray) -> np.ndarray:
        if step == gust_step:
            x[1] += spec.gust_W
        return x

    impulses = ((gust_step, 1, float(spec.gust_W)),) if gust_step < lin.B.shape[0] else ()
    start = man.result.nodes[0] + np.asarray(spec.perturbation)
    kw = dict(u_lower=spec.lower, u_upper=spec.upper, disturbance=gust)
    closed = simulate_tracking(lin, gains, start, **kw)
    opened = simulate_tracking(lin, None, start, **kw)
    orbit = man.target.orbit

    def hand_over(run: TrackingSimulation, gains_p) -> tuple[FeedbackSimulation | None, float]:
        if run.diverged:
            return None, float("inf")
        if H == 0:
            return None, run.final_error
        sim = simulate_periodic_feedback(orbit, design.lin, gains_p, run.states[-1],
                                         periods=H, u_lower=spec.lower, u_upper=spec.upper)
        return sim, sim.final_error

    ch, ce = hand_over(closed, design.lqr.K)
    oh, oe = hand_over(opened, None)
    return TrackedManoeuvre(closed=closed, open=opened, closed_handover=ch, open_handover=oh,
                            gains=gains, u_ref=lin.u_ref, u_lower=tuple(spec.lower),
                            u_upper=tuple(spec.upper), closed_error=ce, open_error=oe,
                            input_names=tuple(spec.inputs), trajectory=lin, design=design,
                            start_state=start, impulses=impulses, handover_periods=H)


def export_manoeuvre(man: Manoeuvre, tracked: TrackedManoeuvre, out_dir: str, *,
                     name: str = "manoeuvre") -> ExportResult:
    """Write the C package that flies the tracked manoeuvre
    (:func:`~orni_casadi.export.export_tracking_c`).

    The package holds the vehicle's dynamics and the target trim's segment map and periodic
    LQR (``<name>.c``, ``<name>_controller.c``, ``example.c`` as ``orni export-c``), the
    schedule (``<name>_schedule.c``: per shooting segment its phase span, reference state,
    scheduled controls in SI and TV-LQR gains), the phase-time segment map
    ``<name>_schedule_flow`` and ``schedule_example.c``: from the perturbed start (and the
    gust, when it falls within the manoeuvre) the schedule flown with the TV-LQR, then
    ``tracked.handover_periods`` periods of the target's periodic LQR. Its final state is
    :attr:`TrackedManoeuvre.final_state`.

    Parameters
    ----------
    man : Manoeuvre
        The optimal manoeuvre.
    tracked : TrackedManoeuvre
        Its tracking design (:func:`track_manoeuvre`).
    out_dir : str
        Output folder (created; an earlier export there is replaced).
    name : str
        C identifier prefix.

    Returns
    -------
    ExportResult
        Build it with :func:`~orni_casadi.export.build_export`; the executable is
        ``schedule_example``.
    """
    from ...export.schedule import export_tracking_c

    design, spec = tracked.design, tracked.design.spec
    units = man.model.problem.quantities
    return export_tracking_c(
        man.target.orbit, out_dir, trajectory=tracked.trajectory, gains=tracked.gains,
        handover_gains=design.lqr.K, u_lower=spec.lower, u_upper=spec.upper,
        perturbation=spec.perturbation, impulses=tracked.impulses,
        handover_periods=tracked.handover_periods, periods=spec.periods,
        scheduled=[c for c in man.flown.param_names if c not in spec.inputs
                   and (c in man.result.controls or c not in man.model.param_names)],
        name=name,
        input_units=[units[n].si_unit for n in spec.inputs], time_unit="s")
