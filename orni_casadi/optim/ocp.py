"""Periodic optimisation problems solved by IPOPT: trim with free parameters, optimal design.

A :class:`PeriodicOCP` holds the decision variables of a periodic orbit — the node states of a
multiple-shooting or collocation discretisation, the period of an autonomous system and every
system parameter — as CasADi MX symbols. The user adds constraints and an objective written with
those symbols, in the spirit of ``casadi.Opti``::

    prob = PeriodicOCP(system, discretization=Shooting(segments=20))
    mu = prob.parameter("mu", lower=0.1, upper=5.0)
    prob.set_initial([2.0, 0.0], period=6.6)
    prob.subject_to(prob.period == 7.0)
    prob.minimize((mu - 1.0) ** 2)
    sol = prob.solve()

The NLP goes to ``casadi.nlpsol("ipopt")`` with the exact sparse Jacobian and Hessian of the
Lagrangian from CasADi's AD. Parameters not declared with :meth:`PeriodicOCP.parameter` are
variables with equal bounds (IPOPT removes them), so declaring one never rebuilds an expression.

Weaknesses: IPOPT is a local method and the periodicity constraints are nonconvex, so the
initial guess matters (by default the orbit is first trimmed by Newton at the initial parameter
values); an autonomous problem can also be satisfied by an equilibrium (x(t) constant, any
period) — bound the orbit away from it (e.g. an amplitude constraint) if IPOPT drifts there.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from ..discretization import (
    Discretization,
    Shooting,
    as_discretization,
    collocation_from_keywords,
    shooting_from_keywords,
)
from ..errors import InputError, SolverError
from ..integrators import segment_map, simulate
from ..orbits.base import Orbit, check_initial_state, check_period, check_system
from ..orbits.collocation import (
    collocation_element,
    collocation_scheme,
    collocation_transition,
    find_periodic_orbit_collocation,
)
from ..orbits.find import find_periodic_orbit
from ..orbits.shooting import PeriodicOrbit
from ..system import PeriodicSystem
from .common import IPOPT_DEFAULTS, Bounded, NLPColumn, SolutionValues, constraint_rows
from .stability import spectral_radius_conditions

__all__ = ["DISCRETIZATIONS", "OCPResult", "PeriodicOCP"]

DISCRETIZATIONS = ("shooting", "collocation")  # the string shorthands of discretization=


@dataclass(frozen=True, eq=False)
class OCPResult(SolutionValues):
    """Solution of a :class:`PeriodicOCP`.

    Attributes
    ----------
    x0 : ndarray (n,)
        State at ``t0`` on the optimal orbit.
    nodes : ndarray (N, n)
        Shooting nodes or collocation element starts.
    period : float
        T at the solution (fixed for a forced system).
    params : dict of str -> float
        All system parameters at the solution (declared ones optimised, others fixed).
    p_values : ndarray (n_p,)
        The same, in the order of ``system.p``.
    objective : float
        Objective value at the solution.
    initial_objective : float
        Objective value at the initial guess.
    constraint_violation : float
        Largest violation of a constraint bound at the solution.
    status : str
        IPOPT's ``return_status`` (e.g. ``"Solve_Succeeded"``, ``"Infeasible_Problem_Detected"``).
    iterations : int
        IPOPT iterations.
    success : bool
        IPOPT reported success.
    message : str
        Human-readable summary.
    stats : dict
        ``solver.stats()`` of the CasADi nlpsol.
    system : PeriodicSystem
        The system with ``p_values`` at the solution (for an independent check, a Floquet
        analysis or a controller design).
    discretization : Shooting or Collocation
        The transcription the problem was solved on.
    """

    x0: np.ndarray
    nodes: np.ndarray
    period: float
    params: dict[str, float]
    p_values: np.ndarray
    objective: float
    initial_objective: float
    constraint_violation: float
    status: str
    iterations: int
    success: bool
    message: str
    stats: dict
    system: PeriodicSystem
    discretization: Discretization
    solve_time: float = 0.0
    variables: dict[str, np.ndarray] = field(default_factory=dict)
    _w: ca.MX | None = field(default=None, repr=False)
    _w_opt: np.ndarray | None = field(default=None, repr=False)

    def __repr__(self) -> str:
        status = "success" if self.success else f"FAILED ({self.status})"
        return (f"OCPResult({status}, objective={self.objective:.6g}, T={self.period:.6g}, "
                f"{self.discretization.describe()}, {self.iterations} iterations, "
                f"violation={self.constraint_violation:.2g})")


class PeriodicOCP:
    """A periodic optimisation problem: free parameters, constraints, objective, IPOPT.

    Parameters
    ----------
    system : PeriodicSystem
        Forced (fixed period) or autonomous (the period is a decision variable).
    discretization : Shooting, Collocation or {"shooting", "collocation"}
        Multiple shooting with the segment integrator (defects of mapped integrator calls), or
        orthogonal collocation (the element equations of
        :func:`~orni_casadi.orbits.find_periodic_orbit_collocation`, mapped). Shooting has few
        variables but an expensive exact Hessian (second derivatives through the integrator);
        collocation has many variables but a cheap, very sparse Hessian. Default
        ``Shooting()``. A collocation mesh is fixed: ``elements`` equal elements, or the
        non-uniform ``mesh`` (e.g. ``orbit.discretization`` of an adapted orbit);
        ``refine`` does not apply.
    segments : int, optional
        Shorthand for ``Shooting(segments=…)``.
    integrator : str, optional
        Shorthand for ``Shooting(integrator=…)``.
    steps_per_segment : int, optional
        Shorthand for ``Shooting(steps=…)``.
    elements : int, optional
        Shorthand for ``Collocation(elements=…)``.
    degree : int, optional
        Shorthand for ``Collocation(degree=…)``.
    scheme : str, optional
        Shorthand for ``Collocation(scheme=…)``.
    t0 : float
        Start time (forced systems: the phase of the forcing).
    x0 : array (n,) or orbit, optional
        Initial guess, as in :meth:`set_initial`.
    period : float, optional
        Guess of the period (autonomous systems), as in :meth:`set_initial`.
    """

    def __init__(self, system: PeriodicSystem, *,
                 discretization: Discretization | str | None = None,
                 segments: int | None = None, integrator: str | None = None,
                 steps_per_segment: int | None = None, elements: int | None = None,
                 degree: int | None = None, scheme: str | None = None, t0: float = 0.0,
                 x0: Sequence[float] | np.ndarray | Orbit | None = None,
                 period: float | None = None) -> None:
        check_system(system)
        disc = as_discretization(discretization)
        if isinstance(disc, Shooting):
            other = {"elements": elements, "degree": degree, "scheme": scheme}
            disc = shooting_from_keywords(discretization, segments, integrator,
                                          steps_per_segment, None)
        else:
            other = {"segments": segments, "integrator": integrator,
                     "steps_per_segment": steps_per_segment}
            disc = collocation_from_keywords(discretization, elements, degree, scheme)
        mixed = [k for k, v in other.items() if v is not None]
        if mixed:
            raise InputError(f"{', '.join(mixed)}: not a setting of discretization={disc!r}")
        self.system = system
        self.discretization = disc
        self.N = disc.segments if isinstance(disc, Shooting) else disc.elements
        self.t0 = float(t0)
        n = system.n_x
        if isinstance(disc, Shooting):
            self._smap = segment_map(system, disc.integrator, disc.steps_per_segment,
                                     compiled=disc.compiled)
            self._x = ca.MX.sym("x", n, self.N)
            self._cs = None
        else:
            self._cs = collocation_scheme(disc.degree, disc.scheme)
            self._x = ca.MX.sym("x", n, (self._cs.degree + 1) * self.N)
        self._period = ca.MX.sym("T") if system.autonomous else ca.MX(system.period)
        self._psyms = [ca.MX.sym(nm) for nm in system.param_names]
        self._p = ca.vertcat(*self._psyms) if self._psyms else ca.MX(0, 1)
        self._declared: dict[int, tuple[float, float, float]] = {}
        self._extra: list[tuple[str, ca.MX, np.ndarray, np.ndarray, np.ndarray]] = []
        self._constraints: list[tuple[ca.MX, np.ndarray, np.ndarray]] = []
        self._objective: ca.MX = ca.MX(0)
        self._period_bounds = (0.0, np.inf)
        self._guess: tuple[Any, float | None, bool] | None = None
        self._aux_systems: list[PeriodicSystem] = []
        self._monodromy: ca.MX | None = None
        self._lift: tuple[ca.MX, ca.MX] | None = None
        self._lift_constraints: ca.MX | None = None
        if x0 is not None:
            self.set_initial(x0, period=period)
        elif period is not None:
            raise InputError("period: give it together with x0 (or use set_initial)")

    # ------------------------------------------------------------------ symbols
    @property
    def period(self) -> ca.MX:
        """The period T: a decision variable (autonomous) or a constant (forced)."""
        return self._period

    @property
    def p(self) -> ca.MX:
        """All system parameters, a column of MX symbols in the order of ``system.p``."""
        return self._p

    @property
    def nodes(self) -> ca.MX:
        """Node states (n, N): shooting nodes or collocation element starts."""
        if self._cs is None:
            return self._x
        return self._x[:, ca.Slice(0, self._x.size2(), self._cs.degree + 1)]

    def state(self, k: int = 0, *, at: str = "node") -> ca.MX:
        """The state (n, 1) at node k (time t0 + kT/N); negative k counts from the end.

        Parameters
        ----------
        k : int
            Node index in [-N, N).
        at : str
            Only ``"node"``.
        """
        if at != "node":
            raise InputError(f"at: only 'node' is supported, got {at!r}")
        if int(k) != k or not -self.N <= k < self.N:
            raise InputError(f"k: expected an integer in [{-self.N}, {self.N}), got {k!r}")
        return self.nodes[:, int(k) % self.N]

    def parameter(self, name: str, *, lower: float = -np.inf, upper: float = np.inf,
                  init: float | None = None) -> ca.MX:
        """Declare a system parameter a decision variable; returns its MX symbol.

        ``lower``/``upper`` are simple bounds (kept by IPOPT at every iterate, so use them for
        parameters that must stay, e.g., positive); ``init`` defaults to ``system.p_values``.

        Parameters
        ----------
        name : str
            A system parameter name.
        lower, upper : float
            Simple bounds.
        init : float, optional
            Initial value (default its value in ``system.p_values``).
        """
        i = self.system.param_index(name)[0]
        if i in self._declared:
            raise InputError(f"parameter: {name!r} is already declared")
        lo, hi = float(lower), float(upper)
        if not lo <= hi:
            raise InputError(f"parameter {name!r}: lower = {lo} > upper = {hi}")
        val = float(self.system.p_values[i]) if init is None else float(init)
        if not (np.isfinite(val) and lo <= val <= hi):
            raise InputError(f"parameter {name!r}: init = {val} outside [{lo}, {hi}]")
        self._declared[i] = (lo, hi, val)
        return self._psyms[i]

    def variable(self, name: str, shape: int = 1, *, lower: float = -np.inf,
                 upper: float = np.inf, init: float = 0.0) -> ca.MX:
        """An extra decision variable (e.g. a slack or a bound to minimise), shape (shape, 1).

        Parameters
        ----------
        name : str
            Name of the variable (unique).
        shape : int
            Its length.
        lower, upper : float
            Simple bounds.
        init : float
            Initial value.
        """
        if int(shape) != shape or shape < 1:
            raise InputError(f"shape: expected a positive integer, got {shape!r}")
        if any(name == e[0] for e in self._extra):
            raise InputError(f"variable: {name!r} is already declared")
        v = ca.MX.sym(name, int(shape))
        full = np.ones(int(shape))
        self._extra.append((name, v, lower * full, upper * full, init * full))
        return v

    def period_bounds(self, lower: float = 0.0, upper: float = np.inf) -> None:
        """Simple bounds on the period of an autonomous system (default (0, ∞)).

        Parameters
        ----------
        lower : float
            Lower bound (>= 0).
        upper : float
            Upper bound.
        """
        if not self.system.autonomous:
            raise InputError("period_bounds: the system is forced; its period is fixed")
        if not 0 <= lower < upper:
            raise InputError(f"period_bounds: expected 0 <= lower < upper, got {lower}, {upper}")
        self._period_bounds = (float(lower), float(upper))

    # ------------------------------------------------------------------ discretisation
    def _grid(self) -> tuple[ca.MX, ca.MX]:
        """Segment / element lengths (one, or a (1, N) row on a non-uniform collocation mesh)
        and start times (1, N)."""
        mesh = getattr(self.discretization, "mesh", None)
        if mesh is None:
            h = self._period / self.N
            return h, self.t0 + h * ca.DM(np.arange(self.N)).T
        b = np.asarray(mesh)
        return (self._period * ca.DM(np.diff(b)).T, self.t0 + self._period * ca.DM(b[:-1]).T)

    def _defects(self) -> ca.MX:
        h, tk = self._grid()
        if self._cs is None:
            xf = self._smap.mapped("flow", self.N)(self._x, tk, h, self._p)
            return ca.vec(xf - ca.horzcat(self._x[:, 1:], self._x[:, 0]))
        el = collocation_element(self.system, self._cs.degree, self._cs.scheme).map(self.N)
        defect, xend = el(self._x, tk, h, self._p)
        starts = self.nodes
        return ca.vec(ca.vertcat(defect, xend - ca.horzcat(starts[:, 1:], starts[:, 0])))

    def _transition(self) -> ca.Function:
        """``lift(x0, t0, h, p, P) -> Φ P`` for one segment / element (SX where possible)."""
        n = self.system.n_x
        if self._cs is None:
            base = self._smap.flow_sens
            ins = base.sx_in() if base.is_a("SXFunction") else base.mx_in()
            phi = base(*ins)[1]
        else:
            base = collocation_transition(self.system, self._cs.degree, self._cs.scheme)
            ins = base.sx_in()
            phi = base(*ins)
        pk = type(phi).sym("P", n, n)
        return ca.Function("lift", [*ins, pk], [ca.mtimes(phi, pk), phi],
                           ["x0", "t0", "h", "p", "P"], ["phiP", "phi"])

    def monodromy(self) -> ca.MX:
        """The monodromy matrix M = Φ_{N−1} ⋯ Φ_0 at node 0 as an MX expression (n, n).

        Φ_k are the segment Jacobians of the integrator (shooting, AD) or the element
        transition matrices condensed from the collocation equations — exact for the
        discretisation. The product is *lifted*: the partial products P_k = Φ_{k−1} ⋯ Φ_0 are
        decision variables with the constraints P_{k+1} = Φ_k P_k (one mapped Function), so the
        Jacobian and Hessian stay sparse (a plain product chain couples every node with every
        other and makes the exact Hessian slow). Weakness: the explicit product loses
        multipliers below ε·max|μ| (harmless for a bound on the largest), and for a strongly
        unstable orbit the partial products grow like ρ^{k/N} (badly scaled variables).
        """
        if self._monodromy is None:
            n, N = self.system.n_x, self.N
            h, tk = self._grid()
            lift = self._transition().map(N)
            p_lift = ca.MX.sym("P_partial", n, n * (N - 1))
            pin = ca.horzcat(ca.MX.eye(n), p_lift)
            prod, phi = lift(self._x, tk, h, self._p, pin)
            if N > 1:
                self._lift = (p_lift, phi)
                gl = ca.vec(prod[:, : n * (N - 1)] - p_lift)
                self._lift_constraints = gl
            self._monodromy = prod[:, n * (N - 1):]
        return self._monodromy

    def mean(self, fn: Callable | ca.Function) -> ca.MX:
        """Cycle average (1/T)∫ g(t, x, p) dt over the orbit, as an MX expression.

        ``fn`` is a callable ``(t, x, p) -> SX expression`` called with the system's SX symbols
        (``system.time_symbol``, ``system.x``, ``system.p``), or a ``casadi.Function`` of
        (t, x, p). Shooting: the integrand is appended to the state as a quadrature and
        integrated with the segment integrator (one more integration per call: group several
        integrands in one vector-valued ``fn``). Collocation: Gauss/Radau quadrature on the
        collocation points.

        Parameters
        ----------
        fn : callable or casadi.Function
            The integrand g(t, x, p).
        """
        s = self.system
        t, x, p = s.time_symbol, s.x, s.p
        g = fn(t, x, p) if isinstance(fn, ca.Function) else fn(t, x, p)
        if isinstance(g, ca.MX):
            raise InputError("fn: must build an SX expression of the system's symbols "
                             "(t, x, p), not use the MX decision variables")
        g = ca.vec(ca.SX(g))
        unknown = {v.name() for v in ca.symvar(g)} - {v.name() for v in
                                                      ca.symvar(ca.vertcat(t, x, p))}
        if unknown:
            raise InputError(f"fn: the integrand depends on unknown symbols {sorted(unknown)}")
        m = g.numel()
        h, tk = self._grid()
        if self._cs is not None:
            d = self._cs.degree
            gf = ca.Function("integrand", [t, x, p], [g]).map(self.N * d)
            cols = [j for j in range((d + 1) * self.N) if j % (d + 1)]
            mesh = self.discretization.mesh
            if mesh is None:
                loc = np.add.outer(np.arange(self.N), self._cs.tau).ravel()
                vals = gf(self.t0 + h * ca.DM(loc).T, self._x[:, cols], self._p)
                return ca.mtimes(vals, ca.DM(np.tile(self._cs.B, self.N) / self.N))
            b = np.asarray(mesh)
            frac = (b[:-1, None] + np.diff(b)[:, None] * self._cs.tau[None, :]).ravel()
            vals = gf(self.t0 + self._period * ca.DM(frac).T, self._x[:, cols], self._p)
            return ca.mtimes(vals, ca.DM((np.diff(b)[:, None] * self._cs.B[None, :]).ravel()))
        depends_t = bool(ca.depends_on(g, t))
        if depends_t and s.autonomous:
            raise InputError("fn: the integrand of an autonomous system cannot depend on t")
        q = ca.SX.sym("q", m)
        aux = PeriodicSystem(
            x=ca.vertcat(x, q), ode=ca.vertcat(s.ode, g),
            t=t if (s.t is not None or depends_t) else None, p=s.p if s.n_p else None,
            p_values=s.p_values if s.n_p else None, period=s.period,
            name=f"{s.name}_mean{len(self._aux_systems)}")
        self._aux_systems.append(aux)
        smap = segment_map(aux, self.discretization.integrator,
                           self.discretization.steps_per_segment)
        xa = ca.vertcat(self._x, ca.MX.zeros(m, self.N))
        ends = smap.mapped("flow", self.N)(xa, tk, h, self._p)[s.n_x:, :]
        return ca.sum2(ends) / self._period

    # ------------------------------------------------------------------ problem
    def bounded(self, lower: Any, expr: ca.MX, upper: Any) -> Bounded:
        """``lower <= expr <= upper`` for :meth:`subject_to` (Python cannot chain MX compares).

        Parameters
        ----------
        lower : float or array
            Lower bound(s).
        expr : casadi.MX
            The bounded expression.
        upper : float or array
            Upper bound(s).
        """
        return Bounded(lower, expr, upper)

    def _known(self) -> set:
        # CasADi hashes an MX by its node, so a symbol returned by ca.symvar matches.
        syms = [self._x, *self._psyms, *(e[1] for e in self._extra)]
        if self._lift is not None:
            syms.append(self._lift[0])
        if self.system.autonomous:
            syms.append(self._period)
        return {hash(v) for v in syms}

    def _check_symbols(self, expr: ca.MX, what: str) -> None:
        known = self._known()
        free = [v for v in ca.symvar(expr) if hash(v) not in known]
        if free:
            raise InputError(f"{what}: depends on symbols that are not decision variables of "
                             f"this problem: {[v.name() for v in free]}")

    def subject_to(self, *constraints: Any) -> None:
        """Add constraints: ``expr == value``, ``expr <= hi``, ``expr >= lo``,
        ``prob.bounded(lo, expr, hi)`` (or lists of them). Elementwise for vector expressions.

        Parameters
        ----------
        *constraints
            Comparisons of MX expressions, ``prob.bounded(...)`` or lists of them.
        """
        for c in constraints:
            if isinstance(c, (list, tuple)):
                self.subject_to(*c)
                continue
            g, lo, hi = constraint_rows(c)
            self._check_symbols(g, "constraint")
            self._constraints.append((g, lo, hi))

    def minimize(self, expr: ca.MX | float) -> None:
        """Set the (scalar) objective.

        Parameters
        ----------
        expr : casadi.MX or float
            The objective, a scalar expression of the problem's symbols.
        """
        e = ca.MX(expr)
        if e.numel() != 1:
            raise InputError(f"objective: expected a scalar expression, got shape {e.shape}")
        self._check_symbols(e, "objective")
        self._objective = e

    def stability_constraint(self, max_radius: float = 1.0, *, margin: float = 0.0) -> ca.MX:
        """Constrain every non-trivial Floquet multiplier to |μ| ≤ ``max_radius``.

        Exact and smooth: the Liénard–Chipart conditions of the Cayley-transformed
        characteristic polynomial of M/``max_radius`` (trivial multiplier divided out for an
        autonomous system), see :mod:`orni_casadi.optim.stability` — each condition ≥
        ``margin``. Returns the condition vector. Limits: n up to ~8 states; the conditions
        are a feasible-set description (use an extra variable bound on ``max_radius`` through
        a bisection, not this constraint, to *minimise* the spectral radius).

        Parameters
        ----------
        max_radius : float
            Bound on the moduli of the non-trivial multipliers.
        margin : float
            Each condition must be at least this (0: the bound itself).
        """
        if not (np.isfinite(max_radius) and max_radius > 0):
            raise InputError(f"max_radius: expected a positive number, got {max_radius!r}")
        if self.system.autonomous and self.system.n_x < 2:
            raise InputError("stability_constraint: a 1-state autonomous orbit has only the "
                             "trivial multiplier")
        g = spectral_radius_conditions(self.monodromy(), float(max_radius),
                                       deflate_trivial=self.system.autonomous)
        self._constraints.append((g, np.full(g.numel(), float(margin)),
                                  np.full(g.numel(), np.inf)))
        return g

    def set_initial(self, guess: Sequence[float] | np.ndarray | Orbit,
                    *, period: float | None = None, trim: bool = True) -> None:
        """Initial guess: a state at t0 (n,), or a converged orbit of either discretisation.

        From a state, ``trim=True`` first solves the orbit by Newton at the initial parameter
        values (same discretisation); if that fails, a one-period simulation is used.

        Parameters
        ----------
        guess : array (n,) or Orbit
            State at ``t0`` or an orbit (any discretisation, re-sampled on this grid).
        period : float, optional
            Guess of the period (autonomous systems; taken from an orbit if omitted).
        trim : bool
            Solve the orbit by Newton at the initial parameters first.
        """
        if isinstance(guess, Orbit):
            period = guess.period if period is None else period
        else:
            check_initial_state(self.system, guess)
        check_period(self.system, period)
        self._guess = (guess, None if period is None else float(period), bool(trim))

    # ------------------------------------------------------------------ solve
    def _initial_p(self) -> np.ndarray:
        p = np.array(self.system.p_values, dtype=float)
        for i, (_, _, val) in self._declared.items():
            p[i] = val
        return p

    def _initial_states(self, p_init: np.ndarray) -> tuple[np.ndarray, float]:
        """Initial node / collocation states (n, columns of self._x) and period."""
        if self._guess is None:
            raise InputError("initial guess: call set_initial(x0, period=...) before solve()")
        guess, period, trim = self._guess
        s = self.system
        sys0 = s if np.array_equal(p_init, s.p_values) else s.replace(p_values=p_init)
        period = s.period if period is None else period
        per_kw = period if s.autonomous else None
        is_orbit = isinstance(guess, Orbit)
        if self._cs is None:
            tk = self.t0 + period * np.arange(self.N) / self.N
            if isinstance(guess, PeriodicOrbit):
                same = guess.segments == self.N and np.isclose(guess.t0, self.t0)
                start = guess.nodes.copy() if same else guess.state_at(tk)
            elif is_orbit:
                start = guess.state_at(tk)
            else:
                start = np.asarray(guess, dtype=float)
            if trim:
                orb = find_periodic_orbit(sys0, start, period=per_kw,
                                          discretization=self.discretization, t0=self.t0)
                if orb.converged:
                    return orb.nodes.T.copy(), orb.period
            if is_orbit:
                return start.T.copy(), period
            xs = simulate(sys0, start, np.append(tk, self.t0 + period))
            if not np.all(np.isfinite(xs)):
                raise InputError("x0: the simulation from the initial guess blew up")
            return xs[:-1].T.copy(), period
        # The NLP's own mesh (fixed, no adaptation); the solved collocation equations are the
        # start whatever their error estimate (accuracy is the NLP's mesh's business).
        kw = dict(period=per_kw, discretization=self.discretization.with_(refine=False),
                  t0=self.t0, error_threshold=np.inf)
        x0 = None if is_orbit else np.asarray(guess, dtype=float)
        init = guess if is_orbit else None
        orb = None
        if trim:
            orb = find_periodic_orbit_collocation(sys0, x0, initial=init, **kw)
        if orb is None or not orb.converged:
            orb = find_periodic_orbit_collocation(sys0, x0, initial=init, max_iter=0,
                                                  start="guess", **kw)
        xe = np.concatenate([orb.nodes[:, None, :], orb.collocation_states], axis=1)
        return xe.reshape(-1, s.n_x).T.copy(), orb.period

    def solve(self, *, ipopt_options: dict | None = None, solver_options: dict | None = None,
              raise_on_failure: bool = False) -> OCPResult:
        """Solve the NLP with IPOPT.

        Parameters
        ----------
        ipopt_options : dict, optional
            IPOPT options (without the ``ipopt.`` prefix), over the quiet defaults
            ``print_level 0``, ``sb yes``; e.g. ``{"tol": 1e-10, "max_iter": 200}`` or
            ``{"hessian_approximation": "limited-memory"}``. Unknown options raise InputError.
        solver_options : dict, optional
            Options of ``casadi.nlpsol`` itself (e.g. ``{"expand": True}``).
        raise_on_failure : bool
            Raise :class:`SolverError` (with IPOPT's ``return_status``) when IPOPT fails,
            instead of returning a result with ``success=False``.

        Returns
        -------
        OCPResult
        """
        s = self.system
        started = time.perf_counter()
        p_init = self._initial_p()
        x_init, t_init = self._initial_states(p_init)

        w = NLPColumn("variables")
        w.add("x", self._x, -np.inf, np.inf, x_init)
        if s.autonomous:
            w.add("period", self._period, *self._period_bounds, t_init)
        lo_p = np.array(p_init)
        hi_p = np.array(p_init)
        for i, (lo, hi, _) in self._declared.items():
            lo_p[i], hi_p[i] = lo, hi
        if self._psyms:
            w.add("p", self._p, lo_p, hi_p, p_init)
        for name, v, lo, hi, init in self._extra:
            w.add(f"variable {name}", v, lo, hi, init)
        if self._lift is not None:
            p_lift, phi = self._lift
            args = [self._x] + ([self._period] if s.autonomous else []) + [self._p, p_lift]
            vals = [x_init] + ([t_init] if s.autonomous else []) + [p_init, 0.0]
            phi0 = np.asarray(ca.Function("phi0", args, [phi])(*vals))
            n = s.n_x
            parts, acc = [], np.eye(n)
            for k in range(self.N - 1):
                acc = phi0[:, k * n:(k + 1) * n] @ acc
                parts.append(acc)
            w.add("lifted monodromy", p_lift, -np.inf, np.inf, np.hstack(parts))
        wv, w0v, lbwv, ubwv = w.column(), w.initial(), w.lower(), w.upper()

        g = NLPColumn("constraints")
        g.add("defects", self._defects(), 0.0, 0.0)
        if s.autonomous:
            # Phase: the Poincaré plane through the initial x(t0), normal to the flow there.
            x_ref = x_init[:, 0]
            f_ref = s.rhs(self.t0, x_ref, p_init)
            g.add("phase", ca.dot(ca.DM(f_ref), self.nodes[:, 0] - ca.DM(x_ref)), 0.0, 0.0)
        if self._lift_constraints is not None:
            g.add("lifted monodromy", self._lift_constraints, 0.0, 0.0)
        for k, (gi, lo, hi) in enumerate(self._constraints):
            g.add(f"constraint {k}", gi, lo, hi)
        gv, lbgv, ubgv = g.column(), g.lower(), g.upper()

        ip = dict(IPOPT_DEFAULTS)
        ip.update(ipopt_options or {})
        opts = {"print_time": False, "ipopt": ip}
        opts.update(solver_options or {})
        nlp = {"x": wv, "f": self._objective, "g": gv}
        try:
            solver = ca.nlpsol(f"{s.name}_ocp", "ipopt", nlp, opts)
        except RuntimeError as exc:
            text = str(exc)
            if "IPOPT option" in text or "option" in text.lower():
                raise InputError(f"ipopt_options/solver_options: {text.splitlines()[-1]}"
                                 ) from exc
            raise
        f0 = float(ca.Function("f0", [wv], [self._objective])(w0v))
        sol = solver(x0=w0v, lbx=lbwv, ubx=ubwv, lbg=lbgv, ubg=ubgv)
        stats = dict(solver.stats())
        status = str(stats.get("return_status", "unknown"))
        success = bool(stats.get("success", False))
        iters = int(stats.get("iter_count", -1))
        w_opt = np.asarray(sol["x"]).ravel()
        gval = np.asarray(sol["g"]).ravel()
        viol = float(max(np.max(lbgv - gval, initial=0.0), np.max(gval - ubgv, initial=0.0)))
        got = w.read(w_opt)  # by symbol: no offsets to keep in step with the packing
        xmat = got["x"]
        period = float(got["period"].item()) if s.autonomous else float(s.period)
        p_opt = got["p"].ravel() if self._psyms else np.zeros(0)
        variables = {name: got[f"variable {name}"].ravel() for name, *_ in self._extra}
        nodes = xmat.T if self._cs is None else xmat[:, ::self._cs.degree + 1].T
        objective = float(sol["f"])
        message = (f"IPOPT: {status} after {iters} iterations, objective {objective:.6g}, "
                   f"max constraint violation {viol:.2e}")
        result = OCPResult(
            x0=nodes[0].copy(), nodes=nodes.copy(), period=period,
            params={nm: float(v) for nm, v in zip(s.param_names, p_opt, strict=True)},
            p_values=p_opt, objective=objective, initial_objective=f0,
            constraint_violation=viol, status=status, iterations=iters, success=success,
            message=message, stats=stats,
            system=s.replace(p_values=p_opt) if s.n_p else s,
            discretization=self.discretization, solve_time=time.perf_counter() - started,
            variables=variables, _w=wv, _w_opt=w_opt,
        )
        if raise_on_failure and not success:
            raise SolverError(f"periodic OCP failed: {message}", status)
        return result
