"""Finite-horizon optimal control over forcing cycles, solved by IPOPT (multiple shooting).

A :class:`HorizonOCP` steers a periodically forced system over ``cycles`` forcing cycles, each
with its own values of chosen system parameters (the *controls*, piecewise constant per cycle
or per shooting segment), e.g. from one periodic orbit to another::

    ocp = HorizonOCP(system, cycles=10, controls=("u",))
    ocp.start_on(orbit_a)                 # x(t0) on orbit a at phase 0
    ocp.end_on(orbit_b)                   # x(t_end) on orbit b at the same phase
    ocp.control_bounds("u", -1.0, 1.0)
    ocp.minimize(ocp.quadrature("effort", ocp.p_symbol("u") ** 2))
    res = ocp.solve()
    res.verify()                          # cycle by cycle against scipy's DOP853

Transcription (``discretization=``): multiple shooting (default) on ``segments`` segments
per cycle, every segment one call of the exact-sensitivity segment map of
:mod:`orni_casadi.integrators` (fixed steps, so the NLP's graph is fixed), all ``cycles ×
segments`` of them one mapped CasADi Function; or orthogonal collocation
(``Collocation(elements=, degree=, scheme=)``, ``elements`` per cycle), the element equations
of :func:`~orni_casadi.orbits.collocation.collocation_element` with the collocation states as
decision variables. Integrals (energy, altitude, any output) are quadrature states of an
augmented system reset to zero at each node (shooting) or the element quadrature
h Σ_j B_j g(τ_j) at the collocation points (collocation: the same polynomial, so the same
order); the integral over the horizon is a decision variable tied to the sum of the segment
increments by one equality (so the Jacobian stays sparse). IPOPT gets the exact sparse
Jacobian and, with ``solve(hessian="exact")``, the exact Hessian of the Lagrangian. The
decision vector and the constraints are stacked from named blocks, each added with its bounds
(and initial values), and the solution is read back by the blocks' own symbols.

Free cycle period (``frequency=``): the system is written in the forcing phase τ = F t (one
cycle per unit of τ), dx/dτ = f(τ/F, x, p)/F with F the named frequency parameter; every cycle
then has the same phase grid whatever its frequency, and the frequency can be a control. This
assumes the right-hand side depends on time only through the forcing phase F t (true for a
harmonic forcing cos(2π F t) and its derivatives); a cycle k lasts 1/F_k and the horizon
Σ_k 1/F_k (:attr:`HorizonOCP.duration`, the objective of a minimum-time problem).

Blends between cycles (:meth:`HorizonOCP.blend`): a control held constant per cycle changes in
a step at each cycle boundary. A system that declares a *previous-value* parameter for a
control and a *blend-start* parameter can instead blend it over each cycle from the previous
cycle's value; the problem fills those parameters (the control of cycle k − 1, the start time
of cycle k on the system's clock) and the system writes the blend in its own equations, where
its derivatives are consistent (for the ornithopter, before the kinematics' time derivatives
are taken). The end value can be fixed (``final=``) so the forcing also hands over to a target
orbit continuously.

Weaknesses: IPOPT is local; the default initial guess blends the start and target orbits
linearly, which serves a transition between nearby orbits. With collocation,
:meth:`HorizonResult.linearize` (the TV-LQR) and :meth:`HorizonResult.verify` still integrate
the segments with the fixed-step ``integrator``: they differ from the collocation polynomial by
its discretisation error.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from ..discretization import Collocation, Discretization, Shooting, as_discretization
from ..errors import InputError, SolverError
from ..integrators import segment_map
from ..orbits.base import Orbit, check_system
from ..orbits.collocation import collocation_element, collocation_scheme
from ..progress import QUIET, Progress, as_progress
from ..system import PeriodicSystem
from .common import (
    IPOPT_DEFAULTS,
    Bounded,
    IterationReporter,
    NLPColumn,
    SolutionValues,
    constraint_rows,
    softplus,
)

__all__ = ["HESSIANS", "HorizonOCP", "HorizonResult", "HorizonVerification",
           "segment_integrals"]

#: The choices of ``HorizonOCP.solve(hessian=)``.
HESSIANS = ("exact", "limited-memory")


def segment_integrals(system: PeriodicSystem, nodes: np.ndarray, segment_times: np.ndarray,
                      params: np.ndarray, integrands: Mapping[str, ca.SX], *,
                      integrator: str = "rk8", steps: int = 16
                      ) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """Integrals of outputs over each segment of a trajectory, each from its own node.

    Parameters
    ----------
    system : PeriodicSystem
        The system (physical time).
    nodes : array (N + 1, n) or (N, n)
        Segment start states (a last row, the end state, is ignored).
    segment_times : array (N, 2)
        Start and end time of each segment.
    params : array (N, n_p)
        Parameters over each segment.
    integrands : mapping name -> casadi.SX
        Scalar expressions g(t, x, p) of the system's symbols.
    integrator : {"rk8", "rk4"}
        Fixed-step integrator.
    steps : int
        Steps per segment.

    Returns
    -------
    integrals : dict name -> ndarray (N,)
        ∫ g dt over each segment.
    ends : ndarray (N, n)
        The state at each segment's end.
    """
    st = np.asarray(segment_times, dtype=float)
    N = st.shape[0]
    x = np.asarray(nodes, dtype=float)[:N]
    P = np.asarray(params, dtype=float)
    if st.shape != (N, 2) or np.any(st[:, 1] <= st[:, 0]):
        raise InputError("segment_times: expected (N, 2) increasing time spans")
    if x.shape != (N, system.n_x) or P.shape != (N, system.n_p):
        raise InputError(f"nodes/params: expected ({N}, {system.n_x}) and ({N}, {system.n_p})")
    names = list(integrands)
    q = ca.SX.sym("q", len(names))
    aug = PeriodicSystem(x=ca.vertcat(system.x, q),
                         ode=ca.vertcat(system.ode, *[ca.SX(integrands[k]) for k in names]),
                         t=system.time_symbol, p=system.p, p_values=system.p_values,
                         period=system.period, name=f"{system.name}_integrals")
    flow = segment_map(aug, integrator, steps).flow.map(N)
    xa = np.vstack([x.T, np.zeros((len(names), N))])
    out = np.asarray(flow(xa, st[:, 0][None, :], (st[:, 1] - st[:, 0])[None, :], P.T))
    n = system.n_x
    return {k: out[n + i].copy() for i, k in enumerate(names)}, out[:n].T.copy()


@dataclass(frozen=True, eq=False)
class HorizonVerification:
    """The independent check of a :class:`HorizonResult` (scipy ``solve_ivp``, DOP853).

    Attributes
    ----------
    node_errors : ndarray (cycles,)
        ‖x_sim(end of cycle k) − NLP node at the end of cycle k‖∞, each cycle simulated from the
        NLP's node at its start.
    simulation_defect : float
        The largest of ``node_errors``: the check.
    open_loop_error : float
        ‖x_sim − NLP end node‖∞ of one simulation over the whole horizon from the start state
        (reported, not a check: an unstable system amplifies any difference).
    open_loop_states : ndarray (cycles + 1, n)
        States of that long simulation at the cycle ends.
    cycle_ends : ndarray (cycles, n)
        The simulated state at the end of each cycle (from the NLP's node at its start).
    rtol : float
        Relative tolerance of the integrator.
    """

    node_errors: np.ndarray
    simulation_defect: float
    open_loop_error: float
    open_loop_states: np.ndarray
    rtol: float
    cycle_ends: np.ndarray

    def __repr__(self) -> str:
        return (f"HorizonVerification(simulation_defect={self.simulation_defect:.2e}, "
                f"open_loop_error={self.open_loop_error:.2e}, rtol={self.rtol:g})")


@dataclass(frozen=True, eq=False)
class HorizonResult(SolutionValues):
    """Solution of a :class:`HorizonOCP`.

    Attributes
    ----------
    nodes : ndarray (cycles · segments + 1, n)
        Shooting node states, the last one the end state.
    controls : dict name -> ndarray
        Control values per cycle (cycles,) or per segment (cycles · segments,).
    params : ndarray (cycles · segments, n_p)
        The system parameters over each segment.
    times : ndarray (cycles · segments + 1,)
        Physical times of the nodes from ``t0`` [units of the system's time].
    phases : ndarray (cycles · segments + 1,)
        Forcing phase of the nodes [cycles] (phase-time problems), else (t − t0)/T.
    quadratures : dict name -> float
        The integrals over the horizon.
    cycle_quadratures : dict name -> ndarray (cycles,)
        The per-cycle integrals (``quadrature(..., per_cycle=True)``).
    duration : float
        Length of the horizon [units of time].
    objective : float
        Objective at the solution.
    status : str
        IPOPT's ``return_status``.
    iterations : int
        IPOPT iterations.
    success : bool
        IPOPT reported success.
    constraint_violation : float
        Largest violation of a constraint bound.
    solve_time : float
        Wall time of build and solve [s].
    segment_times : ndarray (cycles · segments, 2)
        The time span of ``system.rhs`` over each segment (for a phase-time problem the
        phase span divided by the segment's frequency: the forcing's own clock).
    """

    nodes: np.ndarray
    controls: dict[str, np.ndarray]
    params: np.ndarray
    times: np.ndarray
    phases: np.ndarray
    quadratures: dict[str, float]
    duration: float
    objective: float
    status: str
    iterations: int
    success: bool
    constraint_violation: float
    solve_time: float
    segment_times: np.ndarray
    problem: HorizonOCP = field(repr=False)
    variables: dict[str, np.ndarray] = field(default_factory=dict)
    cycle_quadratures: dict[str, np.ndarray] = field(default_factory=dict)
    _w: ca.MX | None = field(default=None, repr=False)
    _w_opt: np.ndarray | None = field(default=None, repr=False)

    def __repr__(self) -> str:
        status = "success" if self.success else f"FAILED ({self.status})"
        return (f"HorizonResult({status}, objective={self.objective:.6g}, "
                f"{self.problem.cycles} cycles, duration={self.duration:.6g}, "
                f"{self.iterations} iterations, violation={self.constraint_violation:.2g})")

    def cycle_params(self, k: int) -> np.ndarray:
        """System parameters over cycle k (its first segment).

        Parameters
        ----------
        k : int
            Cycle index in [0, cycles).
        """
        return self.params[k * self.problem.segments].copy()

    def linearize(self, inputs: Sequence[str]) -> Any:
        """The linearisation along the optimal trajectory in the chosen input parameters
        (segment maps of :meth:`HorizonOCP.phase_system`, without the quadratures).

        Parameters
        ----------
        inputs : sequence of str
            System parameters perturbed as inputs (held over each segment).

        Returns
        -------
        orni_casadi.control.tvlqr.TrajectoryLinearization
        """
        from ..control.tvlqr import linearize_trajectory

        prob = self.problem
        tk, h = prob.segment_grid()
        return linearize_trajectory(prob.phase_system(quadratures=False), self.nodes, tk, h,
                                    self.params, inputs, integrator=prob.integrator,
                                    steps=prob.steps)

    def verify(self, *, rtol: float = 1e-11, atol: float = 1e-12) -> HorizonVerification:
        """Re-simulate with scipy's adaptive DOP853 on ``system.rhs`` (physical time).

        Each segment's parameters are applied over its physical time span; each cycle starts
        from the NLP's node at its start, and the distance of the simulated cycle end to the
        NLP's next cycle node is the check. One long simulation from the start is reported too.

        Parameters
        ----------
        rtol : float
            Relative tolerance of ``solve_ivp``.
        atol : float
            Absolute tolerance of ``solve_ivp``.

        Returns
        -------
        HorizonVerification
        """
        from scipy.integrate import solve_ivp

        prob = self.problem
        sys_ = prob.system
        N, K = prob.segments, prob.cycles

        def run(x: np.ndarray, k: int) -> np.ndarray:
            for j in range(k * N, (k + 1) * N):
                p = self.params[j]
                sol = solve_ivp(lambda t, y, p=p: sys_.rhs(t, y, p),
                                tuple(self.segment_times[j]), x, method="DOP853",
                                rtol=rtol, atol=atol)
                if not sol.success:
                    raise SolverError(f"verify: solve_ivp failed in segment {j}: "
                                      f"{sol.message}", "solve_ivp")
                x = sol.y[:, -1]
            return x

        errs = np.empty(K)
        ends = np.empty((K, sys_.n_x))
        for k in range(K):
            ends[k] = run(self.nodes[k * N].copy(), k)
            errs[k] = np.max(np.abs(ends[k] - self.nodes[(k + 1) * N]))
        long = np.empty((K + 1, sys_.n_x))
        long[0] = self.nodes[0]
        x = self.nodes[0].copy()
        for k in range(K):
            try:
                x = run(x, k)
            except SolverError:
                x = np.full(sys_.n_x, np.nan)
            long[k + 1] = x
            if not np.all(np.isfinite(x)):
                long[k + 1:] = np.nan
                break
        err = float(np.max(np.abs(long[-1] - self.nodes[-1])))
        return HorizonVerification(node_errors=errs, simulation_defect=float(np.max(errs)),
                                   open_loop_error=err if np.isfinite(err) else float("inf"),
                                   open_loop_states=long, rtol=float(rtol), cycle_ends=ends)


@dataclass(frozen=True, eq=False)
class _Transcription:
    """The constraints of one solve and the symbols the solve adds for them.

    Attributes
    ----------
    lift : bool
        Whether the controls have per-segment copies.
    copies : casadi.MX
        The per-segment copies of the scaled controls (m, KN), or (m, 0).
    increments : casadi.MX
        The quadratures' increments over each segment (nq, KN), of the variables.
    quad_nodes : casadi.MX
        The running integrals at the nodes (nq, KN + 1), variables.
    constraints : NLPColumn
        The constraint rows with their bounds.
    """

    lift: bool
    copies: ca.MX
    increments: ca.MX
    quad_nodes: ca.MX
    constraints: NLPColumn


class HorizonOCP:
    """Finite-horizon optimal control over ``cycles`` forcing cycles (multiple shooting).

    Parameters
    ----------
    system : PeriodicSystem
        A forced system (its ``period`` the forcing period when ``frequency`` is None).
    cycles : int
        Number of forcing cycles K of the horizon.
    controls : sequence of str
        System parameters that are decision variables, one value per cycle (or per segment).
    frequency : str, optional
        Name of the parameter that is the forcing frequency F [1/time]: the problem is then
        written in phase time (see the module notes) and each cycle lasts 1/F_k; F may be one
        of ``controls``.
    segments : int, optional
        Shooting segments (or collocation elements) per cycle; default 20, or the
        ``Collocation``'s ``elements``.
    integrator : {"rk8", "rk4"}, optional
        Fixed-step segment integrator (default ``"rk8"``): the shooting transcription, and
        for collocation the TV-LQR linearisation of the result.
    steps : int, optional
        Integrator steps per segment (default of the method).
    discretization : Shooting, Collocation or str, optional
        The transcription: ``Shooting(segments=, integrator=, steps=)`` (default, built from
        the keywords above), ``Collocation(elements=, degree=, scheme=)`` or the strings
        ``"shooting"`` / ``"collocation"``.
    per_segment : bool
        Controls piecewise constant per segment instead of per cycle.
    scales : mapping name -> float, optional
        Scale of each control: IPOPT sees control / scale (default 1, or the larger bound
        magnitude once :meth:`control_bounds` sets finite bounds).
    t0 : float
        Physical start time (fixed-period problems) [units of time].
    phase0 : float
        Forcing phase at the start [cycles] (phase-time problems; for fixed-period problems
        t0 + phase0 · T is the start time).
    blend_start : str, optional
        A system parameter that the problem sets, over every cycle, to the time the cycle
        starts on the system's clock (t0 + (phase0 + k) T, or (phase0 + k)/F_k in phase time),
        for systems that blend a control from its previous value over a cycle
        (:meth:`blend`).
    """

    def __init__(self, system: PeriodicSystem, *, cycles: int, controls: Sequence[str],
                 frequency: str | None = None, segments: int | None = None,
                 integrator: str | None = None, steps: int | None = None,
                 per_segment: bool = False, scales: Mapping[str, float] | None = None,
                 t0: float = 0.0, phase0: float = 0.0,
                 discretization: Discretization | str | None = None,
                 blend_start: str | None = None) -> None:
        check_system(system)
        if system.autonomous:
            raise InputError("system: a HorizonOCP needs a forced system (period given)")
        if int(cycles) != cycles or cycles < 1:
            raise InputError(f"cycles: expected a positive integer, got {cycles!r}")
        disc = as_discretization(discretization)
        if isinstance(disc, Shooting):
            if isinstance(discretization, Shooting):
                given = {"segments": (segments, disc.segments),
                         "integrator": (integrator, disc.integrator),
                         "steps": (steps, disc.steps)}
                clash = [k for k, (a, b) in given.items() if a is not None and a != b]
                if clash:
                    raise InputError(f"{', '.join(clash)}: differ from discretization="
                                     f"{disc!r}; give them in one place")
                segments, integrator, steps = disc.segments, disc.integrator, disc.steps
            segments = 20 if segments is None else segments
        else:
            if segments is not None and segments != disc.elements:
                raise InputError(f"segments: {segments!r} differs from the elements of "
                                 f"discretization={disc!r}")
            if disc.mesh is not None:
                raise InputError("discretization: a HorizonOCP uses equal elements per cycle; "
                                 "give Collocation(elements=…) without a non-uniform mesh")
            segments = disc.elements
        integrator = "rk8" if integrator is None else integrator
        if int(segments) != segments or segments < 1:
            raise InputError(f"segments: expected a positive integer, got {segments!r}")
        if integrator not in ("rk8", "rk4"):
            raise InputError(f"integrator: expected 'rk8' or 'rk4' (fixed steps), got "
                             f"{integrator!r}")
        if isinstance(controls, str):
            controls = [controls]
        controls = list(controls)
        if not controls:
            raise InputError("controls: give at least one parameter name")
        if len(set(controls)) != len(controls):
            raise InputError(f"controls: duplicate names in {controls}")
        self.system = system
        self.cycles = int(cycles)
        self.segments = int(segments)
        self.integrator = integrator
        self.steps = steps
        self.discretization: Shooting | Collocation = (
            Shooting(segments=self.segments, integrator=integrator, steps=steps)
            if isinstance(disc, Shooting) else disc)
        self._cs = (collocation_scheme(disc.degree, disc.scheme)
                    if isinstance(disc, Collocation) else None)
        self.per_segment = bool(per_segment)
        self.control_names = tuple(controls)
        self.control_indices = tuple(system.param_index(controls))
        self.frequency = frequency
        self._f_index = None if frequency is None else system.param_index(frequency)[0]
        self.t0 = float(t0)
        self.phase0 = float(phase0)
        for nm, v in (("t0", t0), ("phase0", phase0)):
            if not np.isfinite(v):
                raise InputError(f"{nm}: expected a finite number, got {v!r}")
        n, m = system.n_x, len(controls)
        KN = self.cycles * self.segments
        self._n_u = KN if self.per_segment else self.cycles
        self._scales = np.ones(m)
        self._scale_given = np.zeros(m, dtype=bool)
        for nm, s in (scales or {}).items():
            if nm not in controls:
                raise InputError(f"scales: {nm!r} is not a control ({controls})")
            if not (np.isfinite(s) and s > 0):
                raise InputError(f"scales[{nm!r}]: expected a positive number, got {s!r}")
            self._scales[controls.index(nm)] = float(s)
            self._scale_given[controls.index(nm)] = True
        self._xi = ca.MX.sym("u_scaled", m, self._n_u)
        self._X = ca.MX.sym("x", n, KN + 1)
        # Collocation states, d per element (collocation only).
        d = 0 if self._cs is None else self._cs.degree
        self._Xc = ca.MX.sym("xc", n, d * KN)
        self._u_lo = np.full(m, -np.inf)
        self._u_hi = np.full(m, np.inf)
        self._state_lo = np.full(n, -np.inf)
        self._state_hi = np.full(n, np.inf)
        self._x_start: np.ndarray | None = None
        self._start_orbit: Orbit | None = None
        self._target: tuple[str, Any] | None = None
        self._quads: list[tuple[str, ca.SX, ca.MX]] = []
        self._cycle_quads: set[str] = set()   # the names of the per-cycle quadratures
        self._constraints: list[tuple[ca.MX, np.ndarray, np.ndarray]] = []
        self._extra: list[tuple[str, ca.MX, np.ndarray, np.ndarray, np.ndarray]] = []
        self._objective: ca.MX = ca.MX(0)
        self._guess_x: np.ndarray | None = None
        self._guess_u: np.ndarray | None = None
        self._phase_systems: dict[tuple, PeriodicSystem] = {}
        # blends: system parameter index -> (control index, value before the horizon)
        self._blends: dict[int, tuple[int, float]] = {}
        self._blend_start = None
        self._finals: dict[int, float] = {}   # control index -> its fixed last value
        self._handed_out = np.zeros(m, dtype=bool)   # control() used in an expression
        if blend_start is not None:
            i = system.param_index(blend_start)[0]
            if i in self.control_indices:
                raise InputError(f"blend_start: {blend_start!r} is a control")
            self._blend_start = i

    # ------------------------------------------------------------------ symbols
    @property
    def nodes(self) -> ca.MX:
        """Node states (n, cycles · segments + 1), the last column the end state."""
        return self._X

    def state(self, k: int) -> ca.MX:
        """The state (n, 1) at node k (negative k counts from the end).

        Parameters
        ----------
        k : int
            Node index in [−(KN+1), KN].
        """
        total = self._X.size2()
        if int(k) != k or not -total <= k < total:
            raise InputError(f"k: expected an integer node index in [{-total}, {total}), "
                             f"got {k!r}")
        return self._X[:, int(k) % total]

    def control(self, name: str) -> ca.MX:
        """The control's values, a row (1, cycles) or (1, cycles · segments), in its units.

        Parameters
        ----------
        name : str
            One of the controls.
        """
        if name not in self.control_names:
            raise InputError(f"control: {name!r} is not a control {list(self.control_names)}")
        i = self.control_names.index(name)
        self._handed_out[i] = True
        return self._scales[i] * self._xi[i, :]

    def p_symbol(self, name: str) -> ca.SX:
        """The SX symbol of a system parameter, for quadrature integrands.

        Parameters
        ----------
        name : str
            A system parameter name.
        """
        return self.system.p[self.system.param_index(name)[0]]

    @property
    def cycle_durations(self) -> ca.MX:
        """Duration of each cycle (1, cycles) [units of time]."""
        if self._f_index is None:
            return ca.MX(ca.DM.ones(1, self.cycles) * float(self.system.period))
        return 1.0 / self._per_cycle_param(self._f_index)

    @property
    def duration(self) -> ca.MX:
        """Length of the horizon Σ_k (cycle duration) [units of time]."""
        return ca.sum2(self.cycle_durations)

    def cycle_param(self, name: str) -> ca.MX:
        """A system parameter's value in each cycle, a row (1, cycles): a control's values
        (its first segment's, for per-segment controls), a blend's previous values
        (:meth:`blend`) or the parameter's constant value.

        Parameters
        ----------
        name : str
            A system parameter (not ``blend_start``).
        """
        i = self.system.param_index(name)[0]
        if i == self._blend_start:
            raise InputError(f"name: {name!r} is blend_start, a time per cycle of the "
                             "system's clock")
        return self._per_cycle_param(i)

    def _per_cycle_param(self, i: int) -> ca.MX:
        if i in self.control_indices:
            row = self.control(self.control_names[self.control_indices.index(i)])
            if self.per_segment:
                row = row[:, ca.Slice(0, row.size2(), self.segments)]
            return row
        if i in self._blends:
            ci, before = self._blends[i]
            cyc = self.control(self.control_names[ci])
            return ca.horzcat(ca.MX(before), cyc[:, :self.cycles - 1])
        return ca.MX(ca.DM.ones(1, self.cycles) * float(self.system.p_values[i]))

    def variable(self, name: str, shape: int = 1, *, lower: float = -np.inf,
                 upper: float = np.inf, init: float = 0.0) -> ca.MX:
        """An extra decision variable (e.g. a slack), shape (shape, 1).

        Parameters
        ----------
        name : str
            Unique name.
        shape : int
            Its length.
        lower, upper : float
            Simple bounds.
        init : float
            Initial value.
        """
        if int(shape) != shape or shape < 1:
            raise InputError(f"shape: expected a positive integer, got {shape!r}")
        if any(name == e[0] for e in self._extra) or any(name == q[0] for q in self._quads):
            raise InputError(f"variable: {name!r} is already declared")
        v = ca.MX.sym(name, int(shape))
        full = np.ones(int(shape))
        self._extra.append((name, v, lower * full, upper * full, init * full))
        return v

    def quadrature(self, name: str, integrand: ca.SX, *, per_cycle: bool = False) -> ca.MX:
        """∫ g(t, x, p) dt over the horizon (physical time), an MX scalar for objectives and
        constraints; or, ``per_cycle``, a row (1, cycles) of the integrals over each cycle
        (e.g. cycle means ∫ g dt / T_k for path constraints on whole cycles).

        Parameters
        ----------
        name : str
            Unique name (the key in ``HorizonResult.quadratures``).
        integrand : casadi.SX
            Scalar expression of ``system.t``, ``system.x`` and ``system.p``.
        per_cycle : bool
            One integral per cycle instead of one over the horizon.
        """
        g = ca.SX(integrand)
        if g.numel() != 1:
            raise InputError(f"integrand: expected a scalar expression, got shape {g.shape}")
        allowed = [self.system.x, self.system.p]
        if self.system.t is not None:
            allowed.append(self.system.t)
        free = ca.symvar(g)
        known = {s.name() for a in allowed for s in ca.symvar(a)}
        bad = [s.name() for s in free if s.name() not in known]
        if bad:
            raise InputError(f"integrand: symbols {bad} are not the system's t, x or p")
        if any(name == q[0] for q in self._quads) or any(name == e[0] for e in self._extra):
            raise InputError(f"quadrature: {name!r} is already declared")
        v = ca.MX.sym(f"quad_{name}", 1, self.cycles if per_cycle else 1)
        self._quads.append((name, g, v))
        if per_cycle:
            self._cycle_quads.add(name)
        return v

    def energy(self, power: ca.SX, *, positive: bool = True, smoothing: float = 0.05,
               name: str = "energy") -> ca.MX:
        """∫ P dt, or ∫ max(P, 0) dt (smoothed), of a power output P(t, x, p).

        Parameters
        ----------
        power : casadi.SX
            The power [W] as a scalar expression of the system's symbols.
        positive : bool
            Integrate the positive part only (an actuator that cannot recover energy), as
            softplus_ε(P) ≥ max(P, 0), above it by at most ε ln 2.
        smoothing : float
            ε of the softplus [W].
        name : str
            Name of the quadrature.
        """
        if positive:
            if not (np.isfinite(smoothing) and smoothing > 0):
                raise InputError(f"smoothing: expected a positive number, got {smoothing!r}")
            return self.quadrature(name, softplus(ca.SX(power), float(smoothing)))
        return self.quadrature(name, power)

    def tracking(self, reference: np.ndarray, weights: Sequence[float] | None = None) -> ca.MX:
        """Σ_k Σ_i w_i (x_k,i − ref_k,i)² over the nodes.

        Parameters
        ----------
        reference : array (cycles · segments + 1, n)
            Reference node states.
        weights : sequence of float, optional
            Weight per state (default 1).
        """
        ref = np.asarray(reference, dtype=float)
        if ref.shape != (self._X.size2(), self.system.n_x) or not np.all(np.isfinite(ref)):
            raise InputError(f"reference: expected finite node states of shape "
                             f"({self._X.size2()}, {self.system.n_x}), got {ref.shape}")
        w = np.ones(self.system.n_x) if weights is None else np.asarray(weights, float)
        if w.shape != (self.system.n_x,) or np.any(w < 0):
            raise InputError(f"weights: expected {self.system.n_x} non-negative numbers")
        d = self._X - ca.DM(ref.T)
        return ca.sum1(ca.sum2((ca.DM(w) @ ca.DM.ones(1, ref.shape[0])) * d * d))

    # ------------------------------------------------------------------ conditions
    def _orbit_state(self, orbit: Orbit, phase: float) -> np.ndarray:
        if not isinstance(orbit, Orbit):
            raise InputError(f"orbit: expected an Orbit, got {type(orbit).__name__}")
        if not orbit.converged:
            raise InputError(f"orbit: not converged ({orbit.message})")
        if orbit.system.n_x != self.system.n_x:
            raise InputError(f"orbit: {orbit.system.n_x} states, the system has "
                             f"{self.system.n_x}")
        return np.asarray(orbit.state_at(orbit.times[0] + (phase % 1.0) * orbit.period),
                          dtype=float).ravel()

    def start_at(self, x0: Sequence[float]) -> None:
        """Fix the start state.

        Parameters
        ----------
        x0 : array (n,)
            State at the start.
        """
        self._x_start = self.system.check_state(x0, "x0")

    def start_on(self, orbit: Orbit) -> None:
        """Start on a periodic orbit at the start phase (``phase0``).

        Parameters
        ----------
        orbit : Orbit
            A converged orbit of the system (possibly at other parameter values).
        """
        self._x_start = self._orbit_state(orbit, self.phase0)
        self._start_orbit = orbit

    def end_on(self, orbit: Orbit) -> None:
        """End on a periodic orbit: the end state equals its state at the end phase (the
        start phase, the horizon being whole cycles).

        Parameters
        ----------
        orbit : Orbit
            The target orbit.
        """
        self._target = ("orbit", orbit)

    def end_in_box(self, lower: Sequence[float], upper: Sequence[float]) -> None:
        """End in a state box lower ≤ x(t_end) ≤ upper (±inf for free states).

        Parameters
        ----------
        lower : array (n,)
            Lower bounds.
        upper : array (n,)
            Upper bounds.
        """
        lo, hi = (np.asarray(v, dtype=float) for v in (lower, upper))
        n = self.system.n_x
        if lo.shape != (n,) or hi.shape != (n,) or np.any(lo > hi) or np.any(np.isnan(lo)):
            raise InputError(f"lower/upper: expected {n} values each with lower <= upper")
        self._target = ("box", (lo, hi))

    def state_bounds(self, lower: Sequence[float], upper: Sequence[float]) -> None:
        """Path constraint at every node: lower ≤ x_k ≤ upper.

        Parameters
        ----------
        lower : array (n,)
            Lower bounds (−inf: free).
        upper : array (n,)
            Upper bounds (inf: free).
        """
        lo, hi = (np.asarray(v, dtype=float) for v in (lower, upper))
        n = self.system.n_x
        if lo.shape != (n,) or hi.shape != (n,) or np.any(lo > hi):
            raise InputError(f"lower/upper: expected {n} values each with lower <= upper")
        self._state_lo, self._state_hi = lo, hi

    def control_bounds(self, name: str, lower: float, upper: float) -> None:
        """Simple bounds on a control (kept by IPOPT at every iterate).

        Finite bounds also set the control's scale (unless ``scales=`` gave it), so call this
        before using :meth:`control` (or :attr:`duration`) in expressions.

        Parameters
        ----------
        name : str
            The control.
        lower, upper : float
            Bounds in the control's units.
        """
        if name not in self.control_names:
            raise InputError(f"name: {name!r} is not a control {list(self.control_names)}")
        lo, hi = float(lower), float(upper)
        if not lo <= hi:
            raise InputError(f"control_bounds({name!r}): lower = {lo} > upper = {hi}")
        i = self.control_names.index(name)
        if i == self._f_index_in_controls() and lo <= 0:
            raise InputError(f"control_bounds({name!r}): a frequency needs lower > 0")
        self._u_lo[i], self._u_hi[i] = lo, hi
        if not self._scale_given[i] and np.isfinite(lo) and np.isfinite(hi):
            scale = max(abs(lo), abs(hi)) or 1.0
            if self._handed_out[i] and scale != self._scales[i]:
                # expressions made earlier hold the old scale: they would mean other values
                raise InputError(f"control_bounds({name!r}): set the bounds before using "
                                 f"control({name!r}) in constraints or objectives, or give "
                                 "its scale in scales=")
            self._scales[i] = scale

    def _f_index_in_controls(self) -> int | None:
        if self._f_index is None or self._f_index not in self.control_indices:
            return None
        return self.control_indices.index(self._f_index)

    def rate_limit(self, name: str, max_change: float, *, initial: float | None = None
                   ) -> None:
        """|u_{k+1} − u_k| ≤ max_change between consecutive cycles (or segments).

        Parameters
        ----------
        name : str
            The control.
        max_change : float
            Largest change per cycle, in the control's units.
        initial : float, optional
            A value before the horizon (e.g. the start orbit's), so that the first cycle's
            change is limited too.
        """
        if not (np.isfinite(max_change) and max_change >= 0):
            raise InputError(f"max_change: expected a non-negative number, got {max_change!r}")
        u = self.control(name)
        if initial is not None:
            u = ca.horzcat(ca.MX(float(initial)), u)
        if u.size2() > 1:
            d = ca.vec(u[:, 1:] - u[:, :-1])
            self._constraints.append((d, np.full(d.numel(), -float(max_change)),
                                      np.full(d.numel(), float(max_change))))

    def blend(self, name: str, previous: str, *, initial: float | None = None,
              final: float | None = None) -> None:
        """Let the system blend a control from its previous cycle's value over each cycle.

        The problem sets the system parameter ``previous`` over cycle k to the control's value
        in cycle k − 1 (``initial`` in cycle 0) and ``blend_start`` (constructor) to the
        cycle's start time; the system itself makes the blend, e.g.
        u(t) = u_previous + (u_k − u_previous) S((t − t_start)/T_k) with S(0) = 0, S(1) = 1,
        so that the forcing changes continuously from cycle to cycle.

        Parameters
        ----------
        name : str
            A control (per cycle; not the frequency of a phase-time problem).
        previous : str
            The system parameter that holds the previous value.
        initial : float, optional
            The value before the horizon (default the system's value of ``name``).
        final : float, optional
            The value the last cycle blends to (its control fixed to it), e.g. the target
            orbit's, so that the forcing also hands over continuously at the end.
        """
        if name not in self.control_names:
            raise InputError(f"name: {name!r} is not a control {list(self.control_names)}")
        if self.per_segment:
            raise InputError("blend: the controls are per segment; blends are between cycles")
        if self._blend_start is None:
            raise InputError("blend: give HorizonOCP(blend_start=...), the system parameter "
                             "that holds each cycle's start time")
        ci = self.control_names.index(name)
        if self.control_indices[ci] == self._f_index:
            raise InputError(f"blend: {name!r} is the frequency of a phase-time problem; "
                             "its cycles are whole periods of constant frequency")
        i = self.system.param_index(previous)[0]
        if i in self.control_indices or i == self._blend_start or i in self._blends:
            raise InputError(f"previous: {previous!r} is a control, blend_start or another "
                             "blend's parameter")
        if i == self._f_index:
            raise InputError(f"previous: {previous!r} is the frequency")
        value = float(self.system.p_values[self.control_indices[ci]] if initial is None
                      else initial)
        if not np.isfinite(value):
            raise InputError(f"initial: expected a finite number, got {initial!r}")
        self._blends[i] = (ci, value)
        if final is not None:
            if not np.isfinite(final):
                raise InputError(f"final: expected a finite number, got {final!r}")
            self._finals[ci] = float(final)

    def bounded(self, lower: Any, expr: ca.MX, upper: Any) -> Bounded:
        """``lower <= expr <= upper`` for :meth:`subject_to`.

        Parameters
        ----------
        lower : float or array
            Lower bound.
        expr : casadi.MX
            The expression.
        upper : float or array
            Upper bound.
        """
        return Bounded(lower, expr, upper)

    def subject_to(self, *constraints: Any) -> None:
        """Add constraints: ``expr == value``, ``expr <= hi``, ``expr >= lo`` or
        ``ocp.bounded(lo, expr, hi)`` (lists of them too), elementwise.

        Parameters
        ----------
        *constraints
            Comparisons of MX expressions of the problem's symbols.
        """
        for c in constraints:
            if isinstance(c, (list, tuple)):
                self.subject_to(*c)
                continue
            g, lo, hi = constraint_rows(c)
            self._constraints.append((g, lo, hi))

    def minimize(self, expr: ca.MX | float) -> None:
        """Set the scalar objective (weighted sums are sums of expressions).

        Parameters
        ----------
        expr : casadi.MX or float
            Scalar expression of the problem's symbols (quadratures, duration, controls…).
        """
        e = ca.MX(expr)
        if e.numel() != 1:
            raise InputError(f"objective: expected a scalar expression, got shape {e.shape}")
        self._objective = e

    def set_initial(self, *, controls: Mapping[str, Any] | None = None,
                    states: np.ndarray | None = None) -> None:
        """Initial guess of the controls (per cycle or segment) and node states.

        Parameters
        ----------
        controls : mapping name -> float or array, optional
            Values per control (a number or one per cycle/segment); default each control's
            system value.
        states : array (cycles · segments + 1, n), optional
            Node states; default a linear blend of the start and target orbits' states.
        """
        if controls is not None:
            u = self._default_controls()
            for nm, v in controls.items():
                if nm not in self.control_names:
                    raise InputError(f"controls: {nm!r} is not a control")
                try:
                    u[self.control_names.index(nm)] = np.broadcast_to(
                        np.asarray(v, dtype=float), (self._n_u,))
                except ValueError as exc:
                    raise InputError(f"controls[{nm!r}]: expected a number or "
                                     f"{self._n_u} values") from exc
            if not np.all(np.isfinite(u)):
                raise InputError("controls: non-finite initial values")
            self._guess_u = u
        if states is not None:
            xs = np.asarray(states, dtype=float)
            if xs.shape != (self._X.size2(), self.system.n_x) or not np.all(np.isfinite(xs)):
                raise InputError(f"states: expected finite states of shape "
                                 f"({self._X.size2()}, {self.system.n_x}), got {xs.shape}")
            self._guess_x = xs

    def _default_controls(self) -> np.ndarray:
        pv = np.asarray(self.system.p_values, dtype=float)
        return np.array([np.full(self._n_u, pv[i]) for i in self.control_indices])

    # ------------------------------------------------------------------ transcription
    def phase_system(self, *, quadratures: bool = True) -> PeriodicSystem:
        """The system the shooting integrates: the phase-time system (period 1) when
        ``frequency`` is given, else ``system``; augmented with the quadratures.

        Parameters
        ----------
        quadratures : bool
            Append the quadrature states (False: the states of ``system`` only).

        Returns
        -------
        PeriodicSystem
            Built once per problem (and flag) and reused, with its cached Functions.
        """
        key = (bool(quadratures), len(self._quads))
        if key not in self._phase_systems:
            self._phase_systems[key] = self._build_phase_system(bool(quadratures))
        return self._phase_systems[key]

    def _build_phase_system(self, quadratures: bool) -> PeriodicSystem:
        s = self.system
        quads = self._quads if quadratures else []
        g = [q[1] for q in quads]
        t = s.time_symbol
        if self._f_index is not None:
            tau = ca.SX.sym("tau")
            F = s.p[self._f_index]
            ode = ca.substitute(s.ode, t, tau / F) / F
            g = [ca.substitute(gi, t, tau / F) / F for gi in g]
            t_new, period = tau, 1.0
        else:
            ode, t_new, period = s.ode, t, float(s.period)
        q = ca.SX.sym("q", len(g))
        return PeriodicSystem(
            x=ca.vertcat(s.x, q), ode=ca.vertcat(ode, *g), t=t_new, p=s.p,
            p_values=np.asarray(s.p_values, float), period=period,
            state_names=[*s.state_names, *(f"int_{q[0]}" for q in quads)],
            param_names=list(s.param_names), name=f"{s.name}_horizon")

    def segment_grid(self) -> tuple[np.ndarray, float]:
        """Start of each segment (in the integration time of :meth:`phase_system`) and h.

        Returns
        -------
        starts : ndarray (cycles * segments,)
            The segments' start times (the phase in cycles when the frequency is a
            control, else physical time [s]).
        h : float
            The segments' length in the same time.
        """
        KN, N = self.cycles * self.segments, self.segments
        if self._f_index is not None:
            return self.phase0 + np.arange(KN) / N, 1.0 / N
        T = float(self.system.period)
        return self.t0 + self.phase0 * T + np.arange(KN) * T / N, T / N

    def _segment_controls(self) -> ca.MX:
        """The scaled controls over each segment (m, KN), an expression of ``_xi``."""
        if self.per_segment:
            return self._xi
        return self._xi @ ca.DM(np.kron(np.eye(self.cycles), np.ones((1, self.segments))))

    def _param_matrix(self, lifted: ca.MX | None = None) -> ca.MX:
        """System parameters over each segment (n_p, KN) as an MX expression of the controls
        (or of ``lifted``, per-segment copies of the scaled controls)."""
        s = self.system
        K, KN = self.cycles, self.cycles * self.segments
        xs = self._segment_controls() if lifted is None else lifted
        u = ca.diag(ca.DM(self._scales)) @ xs
        spread = ca.DM(np.kron(np.eye(K), np.ones((1, self.segments))))
        rows = []
        for i in range(s.n_p):
            if i in self.control_indices:
                rows.append(u[self.control_indices.index(i), :])
            elif i in self._blends:
                rows.append(self._per_cycle_param(i) @ spread)
            elif i == self._blend_start:
                starts = self.phase0 + np.arange(K)
                if self._f_index is not None:
                    row = ca.DM(starts[None, :]) / self._per_cycle_param(self._f_index)
                else:
                    row = ca.MX(ca.DM(self.t0 + starts[None, :] * float(s.period)))
                rows.append(row @ spread)
            else:
                rows.append(ca.MX(ca.DM.ones(1, KN) * float(s.p_values[i])))
        return ca.vertcat(*rows)

    def solve(self, *, hessian: str = "exact", ipopt_options: Mapping[str, Any] | None = None,
              raise_on_failure: bool = False, lift_controls: bool | None = None,
              progress: bool | Callable[[str], None] | Progress | None = False
              ) -> HorizonResult:
        """Transcribe and solve with IPOPT (exact gradient and Jacobian from CasADi's AD).

        Parameters
        ----------
        hessian : {"exact", "limited-memory"}
            The Hessian of the Lagrangian: exact by AD (default; quadratic convergence, but
            its cost grows with the size of the right-hand side times the integrator steps
            per segment, see the README's timings) or IPOPT's L-BFGS approximation (cheap
            iterations, more of them). ``ipopt_options["hessian_approximation"]``, if given,
            must agree.
        ipopt_options : mapping, optional
            IPOPT options without the ``ipopt.`` prefix, over ``print_level 0``, ``sb yes``.
        raise_on_failure : bool
            Raise :class:`SolverError` (IPOPT's status) instead of returning a failed result.
        lift_controls : bool, optional
            Give every segment its own copy of its cycle's controls (variables tied to them by
            linear equalities, within the same bounds), so that each segment's derivative
            blocks involve its own variables only: far fewer AD directions for the sparse
            Jacobian and Hessian. Default: with the limited-memory Hessian only (on the
            4-cycle ornithopter manoeuvre it made the L-BFGS solves 1.5–2.2× faster, but the
            exact-Hessian solves took 2–10× more IPOPT iterations; README). No effect with
            ``per_segment`` controls.
        progress : bool, callable or Progress
            Report the solve (:mod:`orni_casadi.progress`; default quiet; True: a count of
            IPOPT's iterations on stderr). A callable gets, as ``progress(message)``:
            ``"NLP: n variables, m constraints; IPOPT starts"`` (stage ``"build"``),
            ``"IPOPT iteration k: objective f, constraint violation v"`` per iteration
            (stage ``"ipopt"``, ``done=k``; :class:`~orni_casadi.optim.common.IterationReporter`)
            and ``"IPOPT <status> in k iterations (t s)"`` (stage ``"solved"``). An
            exception the callable raises stops IPOPT and is raised from here.

        Returns
        -------
        HorizonResult
        """
        started = time.perf_counter()
        if hessian not in HESSIANS:
            raise InputError(f"hessian: expected one of {HESSIANS}, got {hessian!r}")
        given = (ipopt_options or {}).get("hessian_approximation", hessian)
        if given != hessian:
            raise InputError(f"hessian: {hessian!r} but ipopt_options has "
                             f"hessian_approximation={given!r}; give it in one place")
        if self._x_start is None:
            raise InputError("start: call start_on(orbit) or start_at(x0) before solve()")
        # Controls shared by the segments of a cycle couple every segment of the cycle in
        # one row of the Hessian (and column of the Jacobian); lifted, every segment gets
        # its own copy, tied to the cycle's value by linear equalities (no curvature), and
        # the colouring CasADi uses for the sparse derivatives needs a segment block's
        # width in AD directions instead of one per state of every segment of the cycle.
        lift = (hessian == "limited-memory" if lift_controls is None else bool(lift_controls)) \
            and not self.per_segment
        report = as_progress(progress, "ipopt")
        # With IPOPT's limited-memory Hessian an iteration is mostly the constraint
        # Jacobian: the segments then run as calls of one folded SX Function whose own
        # Jacobian gives their derivatives (3-4x cheaper per evaluation on the ornithopter,
        # once its Jacobian is built, seconds). The exact Hessian keeps the map, whose
        # second derivatives are the cheaper ones (scripts/bench_manoeuvre_hessian.py).
        tr = self._transcribe(lift, fold=hessian == "limited-memory")
        w = self._decision_vector(tr)
        sol, stats = self._run_ipopt(w, tr.constraints, hessian, ipopt_options, report)
        result = self._read_back(w, tr, sol, stats, started)
        report(f"IPOPT {result.status} in {result.iterations} iterations "
               f"({result.solve_time:.1f} s)", stage="solved")
        if raise_on_failure and not result.success:
            raise SolverError(f"horizon OCP failed: IPOPT {result.status} after "
                              f"{result.iterations} iterations", result.status)
        return result

    def _transcribe(self, lift: bool, fold: bool = False) -> _Transcription:
        """The NLP's constraints as named blocks, with the symbols the solve adds for them
        (``fold``: shooting segments as calls of :meth:`_segment_function`)."""
        KN, nq = self.cycles * self.segments, len(self._quads)
        tk, h = self.segment_grid()
        copies = ca.MX.sym("u_segments", self._xi.size1(), KN if lift else 0)
        x_end, dq, own = self._transcription(tk, h, self._param_matrix(copies) if lift
                                             else self._param_matrix(), fold=fold)
        g = NLPColumn("constraints")
        for i, gi in enumerate(own):
            g.add(f"transcription {i}", gi, 0.0, 0.0)
        g.add("continuity", ca.vec(x_end - self._X[:, 1:]), 0.0, 0.0)
        if lift:
            g.add("control copies", ca.vec(copies - self._segment_controls()), 0.0, 0.0)
        # Quadratures as node states too (running integrals, zero at the start): every
        # constraint row stays local, so the sparse Jacobian and Hessian colour well.
        xq = ca.MX.sym("xq", nq, KN + 1)
        if nq:
            g.add("quadrature increments", ca.vec(xq[:, 1:] - xq[:, :-1] - dq), 0.0, 0.0)
        N = self.segments
        for j, (name, _, v) in enumerate(self._quads):
            # running integral at the horizon's end, or its increment over each cycle
            ref = xq[j, N::N] - xq[j, 0:KN:N] if name in self._cycle_quads else xq[j, KN]
            g.add(f"quadrature {name!r}", ca.vec(v - ref), 0.0, 0.0)
        for i, (gi, lo, hi) in enumerate(self._constraints):
            g.add(f"constraint {i}", gi, lo, hi)
        return _Transcription(lift=lift, copies=copies, increments=dq, quad_nodes=xq,
                              constraints=g)

    def _decision_vector(self, tr: _Transcription) -> NLPColumn:
        """The decision variables as named blocks with their bounds and initial values."""
        KN, N = self.cycles * self.segments, self.segments
        x_lo, x_hi, target_state = self._node_bounds()
        u0 = self._guess_u if self._guess_u is not None else self._default_controls()
        u0 = np.clip(u0, self._u_lo[:, None], self._u_hi[:, None])
        for ci, v in self._finals.items():
            u0[ci, -1] = v
        xg = self._guess_x
        if xg is None:
            xg = self._blend_guess(target_state)
        xg = np.clip(xg.T, x_lo, x_hi)
        sc = self._scales[:, None]
        xi0 = u0 / sc
        u_lo, u_hi = self._scaled_control_bounds()
        w = NLPColumn("variables")
        w.add("nodes", self._X, x_lo, x_hi, xg)
        w.add("controls", self._xi, u_lo, u_hi, xi0)
        xc0 = self._collocation_guess(xg, xi0) if self._cs is not None else None
        # the guessed controls over each segment (the copies' guess, the quadratures' input)
        v0 = np.asarray(ca.Function("v0", [self._xi], [self._segment_controls()])(xi0))
        if self._quads:
            q_nodes = self._quadrature_guess(tr, xg, xi0, xc0, v0)
            q_lo = np.full(q_nodes.shape, -np.inf)
            q_hi = np.full(q_nodes.shape, np.inf)
            q_lo[:, 0] = q_hi[:, 0] = 0.0
            w.add("quadrature nodes", tr.quad_nodes, q_lo, q_hi, q_nodes)
            for j, (name, _, v) in enumerate(self._quads):
                q0 = (np.diff(q_nodes[j, ::N]) if name in self._cycle_quads
                      else q_nodes[j, -1:])
                w.add(f"quadrature {name!r}", v, -np.inf, np.inf, q0)
        for name, v, lo, hi, init in self._extra:
            w.add(f"variable {name}", v, lo, hi, init)
        if xc0 is not None:
            w.add("collocation states", self._Xc, -np.inf, np.inf, xc0)
        if tr.lift:
            # the controls' bounds on the copies too: the segment maps never see a value
            # the controls themselves may not take
            w.add("control copies", tr.copies, np.tile(self._u_lo[:, None] / sc, (1, KN)),
                  np.tile(self._u_hi[:, None] / sc, (1, KN)), v0)
        return w

    def _node_bounds(self) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """Bounds (n, KN + 1) of the node states (the start fixed, the end as the target
        asks) and the target orbit's state at the end phase (None: no target orbit)."""
        KN = self.cycles * self.segments
        x_lo = np.tile(self._state_lo[:, None], (1, KN + 1))
        x_hi = np.tile(self._state_hi[:, None], (1, KN + 1))
        x_lo[:, 0] = x_hi[:, 0] = self._x_start
        target_state = None
        if self._target is not None and self._target[0] == "orbit":
            target_state = self._orbit_state(self._target[1], self.phase0)
            x_lo[:, -1] = x_hi[:, -1] = target_state
        elif self._target is not None:
            lo, hi = self._target[1]
            x_lo[:, -1] = np.maximum(x_lo[:, -1], lo)
            x_hi[:, -1] = np.minimum(x_hi[:, -1], hi)
        return x_lo, x_hi, target_state

    def _scaled_control_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Bounds (m, n_u) of the scaled controls, a blend's fixed last value included."""
        sc = self._scales[:, None]
        u_lo = np.tile(self._u_lo[:, None], (1, self._n_u)) / sc
        u_hi = np.tile(self._u_hi[:, None], (1, self._n_u)) / sc
        for ci, v in self._finals.items():
            if not self._u_lo[ci] <= v <= self._u_hi[ci]:
                raise InputError(f"blend({self.control_names[ci]!r}): final = {v} is "
                                 f"outside the control's bounds [{self._u_lo[ci]}, "
                                 f"{self._u_hi[ci]}]")
            u_lo[ci, -1] = u_hi[ci, -1] = v / sc[ci, 0]
        return u_lo, u_hi

    def _quadrature_guess(self, tr: _Transcription, xg: np.ndarray, xi0: np.ndarray,
                          xc0: np.ndarray | None, v0: np.ndarray) -> np.ndarray:
        """Running integrals (nq, KN + 1) of the quadratures along the guessed nodes, each
        segment's increment evaluated from its guessed start (non-finite ones taken as 0)."""
        nq, KN = len(self._quads), self.cycles * self.segments
        qfun = ca.Function("q0", [self._X, self._xi, self._Xc, tr.copies], [tr.increments])
        dq0 = np.asarray(qfun(xg, xi0, np.zeros(self._Xc.shape) if xc0 is None else xc0,
                              v0 if tr.lift else np.zeros(tr.copies.shape))).reshape(nq, KN)
        dq0 = np.where(np.isfinite(dq0), dq0, 0.0)
        return np.hstack([np.zeros((nq, 1)), np.cumsum(dq0, axis=1)])

    def _run_ipopt(self, w: NLPColumn, g: NLPColumn, hessian: str,
                   ipopt_options: Mapping[str, Any] | None, report: Progress = QUIET
                   ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """IPOPT on the assembled NLP from the blocks' initial values: its solution (as
        arrays) and statistics; its iterations to ``report``."""
        wv, gv = w.column(), g.column()
        try:
            ca.Function("check", [wv], [self._objective, gv])
        except RuntimeError as exc:
            raise InputError("objective/constraints: they use symbols that are not variables "
                             f"of this problem ({str(exc).splitlines()[-1][:200]})") from exc
        ip = dict(IPOPT_DEFAULTS)
        ip.update(ipopt_options or {})
        ip["hessian_approximation"] = hessian
        opts: dict[str, Any] = {"print_time": False, "ipopt": ip}
        counter = None
        if report:
            # only when asked: the callback copies the iterate out of IPOPT every iteration
            counter = IterationReporter(report, wv.numel(), gv.numel(), g.lower(), g.upper())
            opts["iteration_callback"] = counter
            report(f"NLP: {wv.numel()} variables, {gv.numel()} constraints; IPOPT starts",
                   stage="build")
        try:
            solver = ca.nlpsol(f"{self.system.name}_horizon", "ipopt",
                               {"x": wv, "f": self._objective, "g": gv}, opts)
        except RuntimeError as exc:
            raise InputError(f"ipopt_options: {str(exc).splitlines()[-1]}") from exc
        try:
            sol = solver(x0=w.initial(), lbx=w.lower(), ubx=w.upper(), lbg=g.lower(),
                         ubg=g.upper())
        finally:
            if counter is not None:
                counter.reraise()
        return {k: np.asarray(v) for k, v in sol.items()}, dict(solver.stats())

    def _read_back(self, w: NLPColumn, tr: _Transcription, sol: dict[str, np.ndarray],
                   stats: dict[str, Any], started: float) -> HorizonResult:
        """The result, every part read from the solution by its block's symbol."""
        g = tr.constraints
        w_opt = sol["x"].ravel()
        gval = sol["g"].ravel()
        viol = float(max(np.max(g.lower() - gval, initial=0.0),
                         np.max(gval - g.upper(), initial=0.0),
                         np.max(w.lower() - w_opt, initial=0.0),
                         np.max(w_opt - w.upper(), initial=0.0)))
        val = w.read(w_opt)
        xi = val["controls"]
        u = xi * self._scales[:, None]
        quads, cycle_quads = {}, {}
        for name, _, _ in self._quads:
            q = val[f"quadrature {name!r}"].ravel()
            if name in self._cycle_quads:
                cycle_quads[name] = q.copy()
            else:
                quads[name] = float(q[0])
        variables = {name: val[f"variable {name}"].ravel().copy() for name, *_ in self._extra}
        pmat = np.asarray(ca.Function("P", [self._xi], [self._param_matrix()])(xi)).T.copy()
        times, phases, seg_t, duration = self._node_times(pmat)
        status = str(stats.get("return_status", "unknown"))
        return HorizonResult(
            nodes=val["nodes"].T.copy(),
            controls={nm: u[i].copy() for i, nm in enumerate(self.control_names)},
            params=pmat, times=times, phases=phases, quadratures=quads, duration=duration,
            objective=float(sol["f"].ravel()[0]), status=status,
            iterations=int(stats.get("iter_count", -1)),
            success=bool(stats.get("success", False)), constraint_violation=viol,
            solve_time=time.perf_counter() - started, segment_times=seg_t, problem=self,
            variables=variables, cycle_quadratures=cycle_quads, _w=w.column(), _w_opt=w_opt)

    def _node_times(self, pmat: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        """Physical times and forcing phases of the nodes, each segment's time span on the
        system's clock and the horizon's length, for parameters ``pmat`` (KN, n_p)."""
        KN, N = self.cycles * self.segments, self.segments
        if self._f_index is not None:
            F = pmat[:, self._f_index]
            # The right-hand side depends on time through the phase F t only: segment j runs
            # over the phase [τ_j, τ_j+1], i.e. t ∈ [τ_j/F_j, τ_j+1/F_j] at its frequency.
            phases = self.phase0 + np.arange(KN + 1) / N
            seg_t = np.column_stack([phases[:-1] / F, phases[1:] / F])
            dt = seg_t[:, 1] - seg_t[:, 0]
            times = self.t0 + np.concatenate([[0.0], np.cumsum(dt)])
            return times, phases, seg_t, float(np.sum(dt))
        T = float(self.system.period)
        times = self.segment_grid()[0][0] + np.arange(KN + 1) * T / N
        phases = (times - self.t0) / T
        return times, phases, np.column_stack([times[:-1], times[1:]]), self.cycles * T

    def _transcription(self, tk: np.ndarray, h: float, P: ca.MX, *, fold: bool = False
                       ) -> tuple[ca.MX, ca.MX, list[ca.MX]]:
        """End states (n, KN) and quadrature increments (nq, KN) of the segments as
        expressions of the variables, and the transcription's own equality constraints."""
        n, KN, nq = self.system.n_x, self.cycles * self.segments, len(self._quads)
        t_row = ca.DM(tk[None, :])
        if self._cs is None:
            xa = ca.vertcat(self._X[:, :KN], ca.MX.zeros(nq, KN))
            if not fold:
                flow = segment_map(self.phase_system(), self.integrator, self.steps).flow
                xf = flow.map(KN)(xa, t_row, h, P)
                return xf[:n, :], xf[n:, :], []
            # One call per segment rather than a map: each call's derivatives then come from
            # the segment's own SX Jacobian (jac_penalty 0), on the parameters that vary
            # only, which costs a fraction of the map's forward sweeps over all parameters.
            free = self._varying_param_rows()
            seg = self._segment_function(free)
            Pf = P[free, :]
            xf = ca.hcat([seg(xa[:, k], float(tk[k]), h, Pf[:, k]) for k in range(KN)])
            return xf[:n, :], xf[n:, :], []
        cs = self._cs
        d = cs.degree
        base = self.phase_system(quadratures=False)
        el = collocation_element(base, d, cs.scheme).map(KN)
        # Element k's columns: its start node, then its d collocation states.
        xe = ca.reshape(ca.vertcat(self._X[:, :KN], ca.reshape(self._Xc, n * d, KN)),
                        n, (d + 1) * KN)
        defect, xend = el(xe, t_row, h, P)
        dq = ca.MX(0, KN)
        if nq:
            dq = self._element_quadrature().map(KN)(self._Xc, t_row, h, P)
        return xend, dq, [ca.vec(defect)]

    def _varying_param_rows(self) -> list[int]:
        """Rows of the parameter matrix that are not the system's value on every segment:
        the controls, the blended parameters and the blend start."""
        rows = set(self.control_indices) | set(self._blends)
        if self._blend_start is not None:
            rows.add(self._blend_start)
        return sorted(rows)

    def _segment_function(self, free: Sequence[int]) -> ca.Function:
        """The shooting segment's flow (x0, t0, h, p_free) -> xf as one SX Function, the
        parameters that do not vary folded in as the system's values; its derivatives
        through its full Jacobian (``jac_penalty`` 0), which is cheap once folded."""
        flow = segment_map(self.phase_system(), self.integrator, self.steps).flow
        x = ca.SX.sym("x0", flow.size1_in(0))
        t0, h = ca.SX.sym("t0"), ca.SX.sym("h")
        q = ca.SX.sym("p_free", len(free))
        p = [ca.SX(float(v)) for v in self.system.p_values]
        for j, i in enumerate(free):
            p[i] = q[j]
        return ca.Function(f"{self.system.name}_horizon_segment", [x, t0, h, q],
                           [flow(x, t0, h, ca.vertcat(*p))], {"jac_penalty": 0.0})

    def _element_quadrature(self) -> ca.Function:
        """``quad(xc, t0, h, p) -> h Σ_j B_j g(t0 + τ_j h, x_j, p)`` of one element: the
        collocation polynomial of the quadrature states q' = g, integrated exactly."""
        aug, cs = self.phase_system(), self._cs
        assert cs is not None

        def build() -> ca.Function:
            n, nq, d = self.system.n_x, len(self._quads), cs.degree
            xc, t0, h = ca.SX.sym("xc", n, d), ca.SX.sym("t0"), ca.SX.sym("h")
            p = ca.SX.sym("p", aug.n_p)
            inc = ca.SX.zeros(nq)
            for j in range(d):
                g = aug.f(t0 + float(cs.tau[j]) * h, ca.vertcat(xc[:, j], ca.SX.zeros(nq)),
                          p)[n:]
                inc += float(cs.B[j]) * g
            return ca.Function(f"{aug.name}_colloc_quad", [xc, t0, h, p], [h * inc],
                               ["xc", "t0", "h", "p"], ["dq"])

        return aug.cached(("horizon_collocation_quadrature", cs.degree, cs.scheme), build)

    def _collocation_guess(self, xg: np.ndarray, xi0: np.ndarray) -> np.ndarray:
        """Collocation states (n, d·KN) from the guessed nodes: each element integrated by
        the segment map from its start node to the collocation times."""
        cs = self._cs
        assert cs is not None
        n, KN = self.system.n_x, self.cycles * self.segments
        tk, h = self.segment_grid()
        P = np.asarray(ca.Function("P", [self._xi], [self._param_matrix()])(xi0))
        flow = segment_map(self.phase_system(quadratures=False), self.integrator,
                           self.steps).flow.map(KN)
        out = np.empty((n, cs.degree, KN))
        for j, tau in enumerate(cs.tau):
            xj = np.asarray(flow(xg[:, :KN], tk[None, :], float(tau) * h, P))
            lin = (1 - tau) * xg[:, :KN] + tau * xg[:, 1:]
            out[:, j, :] = np.where(np.isfinite(xj), xj, lin)
        # column k·d + j of the result is collocation state j of element k
        return out.reshape(n, cs.degree * KN, order="F")

    def _blend_guess(self, target_state: np.ndarray | None) -> np.ndarray:
        """Node states blending the start orbit and the target orbit (or the start state)."""
        KN, N = self.cycles * self.segments, self.segments
        ph = self.phase0 + np.arange(KN + 1) / N
        s = np.arange(KN + 1) / KN
        if self._start_orbit is not None:
            a = np.array([self._orbit_state(self._start_orbit, p) for p in ph])
        else:
            a = np.tile(self._x_start, (KN + 1, 1))
        if self._target is not None and self._target[0] == "orbit":
            b = np.array([self._orbit_state(self._target[1], p) for p in ph])
        elif target_state is not None:
            b = np.tile(target_state, (KN + 1, 1))
        else:
            b = a
        return (1 - s)[:, None] * a + s[:, None] * b
