"""Periodic orbits by multiple shooting and Newton's method (Dietl & Garcia, Eq. 25–30).

Unknowns: the node states x_0 … x_{N-1} (and the period T for an autonomous system).
Conditions: r_k = Φ(x_k, t_k, h) − x_{k+1} = 0 for k = 0 … N−1 with x_N ≡ x_0, i.e. Eq. (28)
with the last node identified with the first, plus for autonomous systems the phase condition
f(x_0^ref)·(x_0 − x_0^ref) = 0 (the next iterate stays on the plane through the current one,
orthogonal to the flow). The Newton matrix is the block-cyclic matrix of Eq. (29): transition
matrices Φ_k on the diagonal and −I on the super-diagonal (and in the corner). It is solved as a
sparse matrix with partial pivoting (SuperLU), which, unlike condensing to (M − I) Δx_0, stays
accurate when the monodromy matrix has multipliers of very different size.

Globalisation: Powell's dogleg trust region on ½‖r‖² (Armijo line search as an option), and
for a poor guess transient settling: a few periods of plain simulation put the nodes near an
attracting orbit (``settle=``; automatic by default after Newton from the guess fails).

Accuracy: with ``Shooting(steps=None)`` (the default) the rk8/rk4 steps per segment are chosen
by step doubling against ``rtol``/``atol`` on the first iterate and re-checked at the converged
orbit (re-solved with more steps if the check fails). Every converged orbit carries an
``error_estimate``: the step-doubling defects propagated by one sparse solve with the Newton
matrix. An estimate above ``error_threshold`` makes the solve a failure whose message names the
estimate and the fix.

Weakness: a local method — an orbit far from the guess and not attracting (settling does not
reach it), or a nearly singular M − I (a multiplier near +1 other than the trivial one), shows
up as a failed solve, reported with what was tried.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import casadi as ca
import numpy as np
import scipy.sparse as sp

from ..discretization import Shooting
from ..errors import InputError
from ..integrators import SegmentMap, segment_map
from ..system import PeriodicSystem
from .base import (
    ErrorEstimate,
    GuessDivergedError,
    Orbit,
    check_error_threshold,
    check_initial_state,
    check_period,
    check_system,
    evaluate_along,
    monodromy_from_factors,
)
from .degenerate import checked_report
from .newton import (
    Globalization,
    Linearization,
    NewtonProblem,
    NewtonReport,
    newton_options,
    newton_solve,
)

__all__ = ["PeriodicOrbit", "ShootingProblem", "evaluate_along", "find_periodic_orbit_shooting",
           "monodromy_from_factors", "reference_error_estimate", "reference_factors",
           "shooting_view_of"]


@dataclass(frozen=True, eq=False, kw_only=True, repr=False)
class PeriodicOrbit(Orbit):
    """A periodic orbit found by multiple shooting (implements :class:`~orni_casadi.orbits.Orbit`).

    Attributes
    ----------
    x0 : ndarray (n,)
        State at ``t0`` (the first node).
    nodes : ndarray (N, n)
        Node states x_k at ``times[k]``.
    times : ndarray (N + 1,)
        Node times t_0 … t_N = t_0 + T (units of the system's time).
    period : float
        T (the forcing period for a forced system, the solved one for an autonomous system).
    segment_matrices : ndarray (N, n, n)
        Transition matrices Φ_k = ∂x̃_{k+1}/∂x_k at the returned nodes (Eq. 29).
    monodromy : ndarray (n, n)
        Φ_{N-1} ⋯ Φ_0 (Eq. 30), the Jacobian of the period map at ``x0``.
    report : NewtonReport
        The Newton iteration (``residuals``, ``iterations``, ``converged``, ``message``,
        ``step_lengths`` are read from it).
    dxf_dh : ndarray (N, n)
        ∂x̃_{k+1}/∂h, the segment ends' sensitivity to the segment length h = T/N (on the
        fixed grid t_k = t0 + k h; computed on first access where the solver did not keep
        it, as continuation on a grid that moves with the parameter).
    integrator : str
        Segment integrator.
    steps_per_segment : int
        Integrator steps per segment.
    compiled : str
        ``""`` (virtual machine), ``"inline"`` or ``"rhs"`` (see :func:`segment_map`).
    requested : Shooting or None
        The discretisation asked for (``steps=None``: error control chose
        ``steps_per_segment``).
    """

    integrator: str
    steps_per_segment: int
    compiled: str
    requested: Shooting | None = None
    _dxf_dh: np.ndarray | None = None

    @property
    def dxf_dh(self) -> np.ndarray:
        """∂x̃_{k+1}/∂h at the nodes (N, n), on the fixed grid (see the class attributes)."""
        dh = self._dxf_dh
        if dh is None:
            n_seg = self.segments
            fun = self.segment_map.mapped("flow_sens", n_seg)
            out = fun(self.nodes.T, self.times[None, :-1], self.period / n_seg, self.p_values)
            dh = np.asarray(out[2]).T
            object.__setattr__(self, "_dxf_dh", dh)
        return dh

    @property
    def discretization(self) -> Shooting:
        """The :class:`~orni_casadi.Shooting` grid the orbit was asked for (error-controlled
        grids keep ``steps=None``; :attr:`steps_per_segment` holds the steps chosen)."""
        if self.requested is not None:
            return self.requested
        return Shooting(segments=self.segments, integrator=self.integrator,
                        steps=self.steps_per_segment, compiled=self.compiled or False)

    def _own_shooting(self) -> Shooting:
        return self.discretization

    def _solve_shooting(self, disc: Shooting, **options: Any) -> PeriodicOrbit:
        return shooting_view_of(self, disc, **options)

    @property
    def segment_map(self) -> SegmentMap:
        """The segment integrator the orbit was solved with."""
        return segment_map(self.system, self.integrator, self.steps_per_segment,
                           compiled=self.compiled)

    @cached_property
    def _spline(self):
        from scipy.interpolate import CubicSpline

        tt, xx = self.trajectory(16)
        xx = xx.copy()
        xx[-1] = xx[0]
        return CubicSpline(tt, xx, axis=0, bc_type="periodic")

    def state_at(self, t: float | Sequence[float] | np.ndarray) -> np.ndarray:
        """States at arbitrary times (periodic cubic spline through 16 samples per segment;
        times are taken modulo the period). Shape (n,) for a scalar, (M, n) otherwise.

        Parameters
        ----------
        t : float or array of float
            Times in the units of the system's time.
        """
        t = np.asarray(t, dtype=float)
        return self._spline(self.t0 + np.mod(t - self.t0, self.period))

    def _trajectory_impl(self, samples: int) -> tuple[np.ndarray, np.ndarray]:
        smap = self.segment_map
        n_seg, n_sub = self.segments, samples
        h = self.period / n_seg
        # All segments at once: sub-steps accumulated within a segment, segments mapped.
        traj = self.system.cached(("trajectory", smap.method, smap.steps, n_sub, n_seg),
                                  lambda: smap.flow.mapaccum(n_sub).map(n_seg))
        t_sub = (self.times[:-1, None] + h * np.arange(n_sub)[None, :] / n_sub).ravel()
        ends = np.asarray(traj(self.nodes.T, t_sub[None, :], h / n_sub, self.p_values))
        ends = ends.T.reshape(n_seg, n_sub, -1)
        # Row j of a segment is the state at sub-time j+1; prepend the node, drop the end.
        states = np.concatenate([self.nodes[:, None, :], ends[:, :-1, :]], axis=1)
        states = np.vstack([states.reshape(n_seg * n_sub, -1), ends[-1, -1]])
        return np.append(t_sub, self.times[-1]), states

    def describe_discretization(self) -> str:
        """Short text of the grid, e.g. ``20 segments rk8×8``."""
        text = f"{self.segments} segments {self.integrator}×{self.steps_per_segment}"
        return text + (" compiled" if self.compiled else "")


class ShootingProblem(NewtonProblem):
    """The multiple-shooting equations F(w) = 0 of one system on one grid (Eq. 28–29).

    The contract the Newton driver and continuation build on: :meth:`residual`,
    :meth:`linearize` (residual and Jacobian), :meth:`parameter_derivative` (∂F/∂p) and
    :meth:`orbit` (the :class:`PeriodicOrbit` at a solution).

    Unknowns w = [vec(nodes); T]: the node states x_0 … x_{N−1} (row by row) and, for an
    autonomous system only, the period T. The grid is t_k = t0 + k h, h = T/N. The residual
    stacks the segment defects r_k = x̃_{k+1}(x_k, t_k, h) − x_{k+1}, k = 0 … N−1, with
    x_N ≡ x_0 (units of the states), and for an autonomous system the phase condition
    f(t0, x_0^ref)·(x_0 − x_0^ref) = 0 on the moving Poincaré plane through the current
    iterate: its residual is zero there, its Jacobian row is f(t0, x_0)ᵀ. The Jacobian is the
    sparse block-cyclic Newton matrix of Eq. (29): Φ_k = ∂x̃_{k+1}/∂x_k on the diagonal, −I on
    the super-diagonal and in the corner, (∂x̃_{k+1}/∂h)/N in the period column.

    Parameters
    ----------
    system : PeriodicSystem
        The system (its Functions take ``p_values`` as input, so one system serves all
        parameter values).
    segment_map : SegmentMap
        The segment integrator (method and steps per segment).
    segments : int
        Number of segments N.
    t0 : float
        Time of the first node.
    p_values : ndarray (n_p,)
        Parameter values of the equations.
    period : float
        The forcing period T(p) of a forced system (not used for an autonomous one, whose
        period is an unknown; NaN will do).

    Attributes
    ----------
    smap : SegmentMap
        ``segment_map``.
    n_seg, n : int
        Number of segments N and of states n.
    p : ndarray (n_p,)
        ``p_values``.
    free_period : bool
        Whether T is an unknown (autonomous system).
    fixed_period : float
        ``period``.
    size : int
        Number of unknowns N·n (+ 1 for a free period).
    """

    linearize_full_step = True  # the full step is usually accepted: keep its sensitivities
    residual_name = "shooting defects"

    def __init__(self, system: PeriodicSystem, segment_map: SegmentMap, segments: int,
                 t0: float, p_values: np.ndarray, period: float):
        self.system, self.smap, self.n_seg, self.t0 = system, segment_map, segments, t0
        self.p = p_values
        self.n = system.n_x
        self.free_period = system.autonomous
        self.fixed_period = period
        self.sens = segment_map.mapped("flow_sens", segments)
        self.flow = segment_map.mapped("flow", segments)
        self.size, self._pos, self._indices, self._indptr = system.cached(
            ("shooting.newton_pattern", segments, self.free_period),
            lambda: self._pattern(self.n, segments, self.free_period))

    @staticmethod
    def _pattern(n: int, ns: int, free_period: bool):
        """Sparsity of the block-cyclic Newton matrix: Φ_k blocks, −I blocks, period column."""
        rows, cols = [], []
        rr, cc = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
        for k in range(ns):
            rows.append(k * n + rr.ravel())
            cols.append(k * n + cc.ravel())
        for k in range(ns):
            nxt = ((k + 1) % ns) * n
            rows.append(k * n + np.arange(n))
            cols.append(nxt + np.arange(n))
        size = ns * n + (1 if free_period else 0)
        if free_period:
            rows.append(np.arange(ns * n))
            cols.append(np.full(ns * n, ns * n))
            rows.append(np.full(n, ns * n))
            cols.append(np.arange(n))
        rows, cols = np.concatenate(rows), np.concatenate(cols)
        # Fixed pattern: build the CSC structure once; each new set of values is summed into it
        # (entries coincide when N = 1, where the matrix is Φ_0 − I).
        key = cols.astype(np.int64) * size + rows
        uniq = np.unique(key)
        indptr = np.searchsorted(uniq // size, np.arange(size + 1)).astype(np.int32)
        return size, np.searchsorted(uniq, key), (uniq % size).astype(np.int32), indptr

    # ------------------------------------------------------------------ w <-> (nodes, T)
    def pack(self, nodes: np.ndarray, period: float) -> np.ndarray:
        """The unknowns w of node states and a period (the period dropped when fixed).

        Parameters
        ----------
        nodes : ndarray (N, n)
            Node states.
        period : float
            The period (used for an autonomous system only).
        """
        w = nodes.ravel()
        return np.append(w, period) if self.free_period else w.copy()

    def unpack(self, w: np.ndarray) -> tuple[np.ndarray, float]:
        """Node states (N, n) (a view into ``w``) and the period of the unknowns.

        Parameters
        ----------
        w : ndarray (size,)
            The unknowns.
        """
        nodes = w[: self.n_seg * self.n].reshape(self.n_seg, self.n)
        return nodes, (float(w[-1]) if self.free_period else self.fixed_period)

    def grid(self, period: float) -> tuple[np.ndarray, float]:
        """Node times t_k (N,) and the segment length h = T/N.

        Parameters
        ----------
        period : float
            T.
        """
        h = period / self.n_seg
        return self.t0 + h * np.arange(self.n_seg), h

    def residual_from_defects(self, defects: np.ndarray) -> np.ndarray:
        """The residual F from the stacked segment defects: for an autonomous system with the
        phase condition's residual (zero on the moving plane) appended.

        Parameters
        ----------
        defects : ndarray (N·n,)
            r_0 … r_{N−1} stacked (or any quantity with the layout of the defects, such as
            their error estimates).
        """
        return np.append(defects, 0.0) if self.free_period else defects

    # ------------------------------------------------------------------ NewtonProblem
    def admissible(self, w: np.ndarray) -> bool:
        """A free period must stay positive.

        Parameters
        ----------
        w : ndarray (size,)
            A trial point.
        """
        return not self.free_period or w[-1] > 0

    def residual(self, w: np.ndarray) -> np.ndarray:
        """F(w): the segment defects (and the phase condition), one mapped flow call.

        Parameters
        ----------
        w : ndarray (size,)
            The unknowns.
        """
        nodes, period = self.unpack(w)
        tk, h = self.grid(period)
        xf = np.asarray(self.flow(nodes.T, tk[None, :], h, self.p)).T
        return self.residual_from_defects((xf - np.concatenate((nodes[1:], nodes[:1]))).ravel())

    def linearize(self, w: np.ndarray) -> Linearization:
        """F(w) and the sparse Newton matrix, from one mapped call of the segment
        sensitivities; ``data`` is (Φ (N, n, n), ∂x̃/∂h (N, n)) for :meth:`orbit`.

        Parameters
        ----------
        w : ndarray (size,)
            The unknowns.
        """
        nodes, period = self.unpack(w)
        tk, h = self.grid(period)
        xf, phi, dh = self.sens(nodes.T, tk[None, :], h, self.p)
        xf = np.asarray(xf).T
        # map stacks the n×n blocks horizontally: (n, N·n) -> (N, n, n).
        phi = np.asarray(phi).reshape(self.n, self.n_seg, self.n).transpose(1, 0, 2)
        dh = np.asarray(dh).T
        r = (xf - np.concatenate((nodes[1:], nodes[:1]))).ravel()
        return Linearization(self.residual_from_defects(r), self.newton_matrix(phi, dh, nodes),
                             (phi, dh))

    def newton_matrix(self, phi: np.ndarray, dh: np.ndarray | None, nodes: np.ndarray, *,
                      dense: bool = False) -> sp.csc_matrix | np.ndarray:
        """The block-cyclic Newton matrix from the segment sensitivities (Eq. 29).

        Parameters
        ----------
        phi : ndarray (N, n, n)
            Transition matrices Φ_k.
        dh : ndarray (N, n) or None
            ∂x̃_{k+1}/∂h (used for a free period only).
        nodes : ndarray (N, n)
            Node states (the phase row is f(t0, x_0)ᵀ).
        dense : bool
            Return it as a dense array (for small systems, factorised dense).
        """
        vals = [phi.reshape(self.n_seg, -1).ravel(), -np.ones(self.n_seg * self.n)]
        if self.free_period:
            vals.append(dh.ravel() / self.n_seg)
            vals.append(self.system.rhs(self.t0, nodes[0], self.p))
        if dense:
            size = self.size
            flat = self.system.cached(("shooting.newton_dense_positions", self.n_seg,
                                       self.free_period), self._dense_positions)
            return np.bincount(flat, weights=np.concatenate(vals),
                               minlength=size * size).reshape(size, size)
        data = np.bincount(self._pos, weights=np.concatenate(vals), minlength=self._indices.size)
        return sp.csc_matrix((data, self._indices, self._indptr), shape=(self.size, self.size))

    def _dense_positions(self) -> np.ndarray:
        """Row-major positions in the dense Newton matrix of the values summed into it."""
        cols = np.repeat(np.arange(self.size), np.diff(self._indptr))
        return (self._indices.astype(np.int64) * self.size + cols)[self._pos]

    def parameter_derivative(self, w: np.ndarray, index: int) -> np.ndarray:
        """∂F/∂p_index at w: a forward derivative through the flow (AD).

        For a forced system whose period T(p) depends on the parameter the grid moves with
        it (t_k = t0 + k T(p)/N); the phase condition's entry is zero.

        Parameters
        ----------
        w : ndarray (size,)
            The unknowns.
        index : int
            Position of the parameter in ``p``.

        Returns
        -------
        ndarray (size,)
            In the units of the residual per unit of the parameter.
        """
        e = np.zeros(self.system.n_p)
        e[index] = 1.0
        X = w[: self.n_seg * self.n].reshape(self.n_seg, self.n).T
        sysm = self.system
        fun = sysm.cached(
            ("continuation.dres_dp", self.smap.method, self.smap.steps, self.n_seg,
             self.free_period, self.t0, str(sysm.period_expression)),
            self._build_parameter_derivative)
        if self.free_period:
            return np.append(np.asarray(fun(X, w[-1], self.p, e)).ravel(), 0.0)
        return np.asarray(fun(X, self.p, e)).ravel()

    def _build_parameter_derivative(self) -> ca.Function:
        sysm, n, N = self.system, self.n, self.n_seg
        # The virtual-machine flow: the derivative Function is built once and stays small.
        smap = segment_map(sysm, self.smap.method, self.smap.steps)
        X = ca.MX.sym("X", n, N)
        p = ca.MX.sym("p", sysm.n_p)
        e = ca.MX.sym("e", sysm.n_p)
        T = ca.MX.sym("T") if self.free_period else sysm.period_function(p)
        h = T / N
        tk = self.t0 + h * ca.DM(np.arange(N)).T
        xf = smap.mapped("flow", N)(X, tk, h, p)
        r = ca.vec(xf - ca.horzcat(X[:, 1:], X[:, 0]))
        dr = ca.jtimes(r, p, e)
        ins = [X, T, p, e] if self.free_period else [X, p, e]
        return ca.Function("continuation_dres_dp", ins, [dr])

    # ------------------------------------------------------------------ the result
    def orbit(self, report: NewtonReport, *, error_estimate: ErrorEstimate | None = None,
              requested: Shooting | None = None) -> PeriodicOrbit:
        """The :class:`PeriodicOrbit` of a solve of these equations.

        Parameters
        ----------
        report : NewtonReport
            The iteration: ``x`` the unknowns (node states and a free period), its
            ``linearization.data`` the segment factors (Φ, ∂x̃/∂h) at ``x`` (as
            :meth:`linearize` gives them; ∂x̃/∂h may be None for a forced system: the orbit
            then computes it when asked), ``tol`` the orbit's tolerance. A non-converged
            report gives a non-converged orbit.
        error_estimate : ErrorEstimate, optional
            The orbit's estimated discretisation error.
        requested : Shooting, optional
            The grid asked for (error-controlled grids keep ``steps=None``).

        Returns
        -------
        PeriodicOrbit
            Of the system at ``p_values`` (a copy of ``system`` with them, unless they are
            its own).
        """
        nodes, period = self.unpack(report.x)
        phi, dh = report.linearization.data
        h = period / self.n_seg
        smap = self.smap
        system = self.system
        if not np.array_equal(system.p_values, self.p):
            system = system.replace(p_values=self.p)
        return PeriodicOrbit(
            system=system, x0=nodes[0].copy(), nodes=nodes.copy(), period=float(period),
            times=self.t0 + h * np.arange(self.n_seg + 1), segment_matrices=phi,
            monodromy=monodromy_from_factors(phi), report=report, _dxf_dh=dh,
            integrator=smap.method, steps_per_segment=smap.steps, compiled=smap.compiled,
            tol=float(report.tol), p_values=np.array(self.p, dtype=float),
            error_estimate=error_estimate, requested=requested)


def _initial_nodes(sh: ShootingProblem, x0: np.ndarray, period: float) -> np.ndarray:
    """Node guesses: a given (N, n) array, or a simulation of one period from x0."""
    n, ns = sh.n, sh.n_seg
    if x0.ndim == 2:
        if x0.shape != (ns, n):
            raise InputError(f"x0: expected shape ({n},) or ({ns}, {n}), got {x0.shape}")
        return x0.copy()
    tk, h = sh.grid(period)
    smap = sh.smap
    accum = sh.system.cached(("shooting.initial_nodes", smap.method, smap.steps, smap.compiled,
                              ns), lambda: smap.flow.mapaccum(ns))
    with np.errstate(all="ignore"):
        ends = np.asarray(accum(x0, tk[None, :], h, sh.p)).T
    nodes = np.vstack([x0, ends[:-1]])
    bad = np.flatnonzero(~np.all(np.isfinite(ends), axis=1))
    if bad.size:
        k = int(bad[0])
        raise GuessDivergedError(
            f"x0: the one-period simulation from x0 = {np.array2string(x0, precision=4)} that "
            f"places the shooting nodes blew up in segment {k} (t = {tk[k]:.6g}; the state "
            f"became non-finite); give node states (an ({ns}, {n}) array) or an x0 nearer the "
            "orbit", segment=k, time=float(tk[k]))
    return nodes


#: Largest steps per segment error control may choose (per integrator).
MAX_ADAPTIVE_STEPS = {"rk8": 512, "rk4": 4096}
#: Periods simulated by the automatic settling: first, then in addition.
AUTO_SETTLE = (8, 32)
#: Safety factor on the first-order error estimates.
SAFETY = 2.0
#: Newton iterations from the guess before the automatic mode settles instead.
AUTO_FIRST_ITERATIONS = 15


def _scaled_error(diff: np.ndarray, ref: np.ndarray, disc: Shooting) -> float:
    with np.errstate(all="ignore"):
        err = np.abs(diff) / (disc.atol + disc.rtol * np.abs(ref))
    return float(np.max(err)) if np.all(np.isfinite(err)) else np.inf


def _doubling_defects(system: PeriodicSystem, method: str, steps: int, compiled: str,
                      nodes: np.ndarray, ends: np.ndarray, tk: np.ndarray, h: float,
                      p: np.ndarray) -> np.ndarray:
    """Φ_2m(x_k) − Φ_m(x_k) per segment (rows): the step-doubling estimate of the local error
    of the m-step segments (``ends`` holds Φ_m(x_k))."""
    fine = segment_map(system, method, 2 * steps, compiled=compiled)
    with np.errstate(all="ignore"):
        xf = np.asarray(fine.mapped("flow", nodes.shape[0])(nodes.T, tk[None, :], h, p)).T
    return xf - ends


def _steps_for(m: int, err: float, method: str) -> int:
    """Next step count after a failed check: doubled at least, by the predicted factor."""
    order = 8 if method == "rk8" else 4
    factor = (max(err, 1.0) * 2.0) ** (1.0 / order) if np.isfinite(err) else 2.0
    new = m * max(2, int(2 ** np.ceil(np.log2(factor))))
    return min(new, MAX_ADAPTIVE_STEPS[method])


def _simulate_nodes(system: PeriodicSystem, smap: SegmentMap, x0: np.ndarray, t0: float,
                    period: float, n_seg: int, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Nodes from a one-period simulation (rows: x_0 … x_{N−1}) and the segment ends."""
    accum = system.cached(("shooting.initial_nodes", smap.method, smap.steps, smap.compiled,
                           n_seg), lambda: smap.flow.mapaccum(n_seg))
    h = period / n_seg
    tk = t0 + h * np.arange(n_seg)
    with np.errstate(all="ignore"):
        ends = np.asarray(accum(x0, tk[None, :], h, p)).T
    return np.vstack([x0, ends[:-1]]), ends


def choose_steps(system: PeriodicSystem, disc: Shooting, x0: np.ndarray, t0: float,
                  period: float, p: np.ndarray) -> tuple[int, str]:
    """Steps per segment whose step-doubling estimate meets rtol/atol along the one-period
    simulation from ``x0`` (the first iterate); a simulation that blows up doubles too."""
    m = disc.steps_per_segment
    n_seg = disc.segments
    h = period / n_seg
    tk = t0 + h * np.arange(n_seg)
    while True:
        smap = segment_map(system, disc.integrator, m, compiled=disc.compiled)
        nodes, ends = _simulate_nodes(system, smap, x0, t0, period, n_seg, p)
        if np.all(np.isfinite(ends)):
            d = _doubling_defects(system, disc.integrator, m, smap.compiled, nodes, ends, tk,
                                  h, p)
            err = _scaled_error(d, ends, disc)
        else:
            err = np.inf
        if err <= 1.0:
            return m, ""
        if m >= MAX_ADAPTIVE_STEPS[disc.integrator]:
            return m, (f"error control: {m} steps per segment (the limit) still give a local "
                       f"error estimate {err:.1e} × tolerance on the guess")
        m = _steps_for(m, err, disc.integrator)


def settled_state(system: PeriodicSystem, smap: SegmentMap, x0: np.ndarray, t0: float,
                   period: float, n_seg: int, p: np.ndarray, periods: int) -> np.ndarray | None:
    """The state after ``periods`` periods of plain simulation from x0 (None if it blew up)."""
    x = np.array(x0, dtype=float)
    for _ in range(periods):
        _, ends = _simulate_nodes(system, smap, x, t0, period, n_seg, p)
        x = ends[-1]
        if not np.all(np.isfinite(x)):
            return None
    return x


@dataclass(frozen=True)
class _Attempt:
    what: str
    report: Any
    sh: Any


def _error_estimate(sh: ShootingProblem, rep: Any, disc: Shooting, threshold: float
                    ) -> tuple[ErrorEstimate, float]:
    """Step-doubling estimate at the converged nodes: the defects d_k = Φ_2m(x_k) − x_{k+1}
    propagated to the unknowns by one sparse solve with the Newton matrix, δw = −J⁻¹ d
    (first order in d, the difference between the m-step and the 2m-step orbits), plus the
    Newton residual's own share. Returns the estimate and the scaled local error."""
    nodes, period = sh.unpack(rep.x)
    tk, h = sh.grid(period)
    smap = sh.smap
    ends = np.concatenate((nodes[1:], nodes[:1]))
    d = _doubling_defects(sh.system, smap.method, smap.steps, smap.compiled, nodes,
                          ends, tk, h, sh.p)
    local = _scaled_error(d, ends, disc)
    # d estimates Φ_exact − Φ_m to leading order up to 2^p / (2^p − 1); a safety factor 2 on
    # top of the first-order propagation.
    order = 8 if smap.method == "rk8" else 4
    rhs = sh.residual_from_defects(d.ravel()) * (SAFETY * 2.0 ** order / (2.0 ** order - 1.0))
    r = rep.linearization.residual
    try:
        with np.errstate(all="ignore"):
            dw = np.abs(sh.solve(rep.linearization.jacobian, -rhs))
            dw = dw + SAFETY * np.abs(sh.solve(rep.linearization.jacobian, -r))
    except Exception:  # noqa: BLE001 - a singular matrix: no estimate
        dw = np.full(rhs.shape, np.inf)
    node_err = float(np.max(dw[: sh.n_seg * sh.n])) if dw.size else 0.0
    per_err = float(dw[-1]) if sh.free_period else 0.0
    scale = max(1.0, float(np.max(np.abs(nodes))))
    rel = max(node_err / scale, per_err / period)
    if not np.isfinite(rel):
        rel = np.inf
    est = ErrorEstimate(period=per_err, states=node_err, scale=scale, relative=rel,
                        method=f"step doubling {smap.method}×{smap.steps} vs "
                               f"×{2 * smap.steps}", threshold=threshold)
    return est, local


def check_settle(settle: Any) -> int | str:
    if settle == "auto" and isinstance(settle, str):
        return "auto"
    if isinstance(settle, bool) or not isinstance(settle, (int, np.integer)) or settle < 0:
        raise InputError(f"settle: expected 'auto' or a number of periods >= 0, got {settle!r}")
    if settle > 10_000:
        raise InputError(f"settle: at most 10000 periods of settling, got {settle}")
    return int(settle)


def _with_message(rep: Any, converged: bool, message: str) -> Any:
    from dataclasses import replace

    return replace(rep, converged=converged, message=message)


@dataclass(eq=False)
class _Solve:
    """One shooting solve: its checked inputs, the Newton attempts made so far and the notes
    for the message."""

    system: PeriodicSystem
    disc: Shooting
    period: float
    t0: float
    p: np.ndarray
    tol: float
    max_iter: int
    strategy: Globalization
    callback: Callable[[int, float], None] | None
    attempts: list[_Attempt] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    def problem(self, steps: int) -> ShootingProblem:
        """The shooting equations with ``steps`` integrator steps per segment."""
        smap = segment_map(self.system, self.disc.integrator, steps, compiled=self.disc.compiled)
        return ShootingProblem(self.system, smap, self.disc.segments, self.t0, self.p,
                               self.period)

    def newton(self, sh: ShootingProblem, w: np.ndarray, iterations: int) -> NewtonReport:
        """Newton's method from ``w``, its report checked for a degenerate orbit."""
        rep = newton_solve(sh, w, tol=self.tol, max_iter=iterations,
                           globalization=self.strategy, callback=self.callback)
        nodes, period = sh.unpack(rep.x)
        return checked_report(rep, self.system, nodes, period, self.t0)

    def attempt(self, what: str, nodes: np.ndarray, iterations: int, sh: ShootingProblem
                ) -> NewtonReport:
        """Newton from node states, recorded as an attempt named ``what``."""
        rep = self.newton(sh, sh.pack(nodes, self.period), iterations)
        self.attempts.append(_Attempt(what, rep, sh))
        return rep


def find_periodic_orbit_shooting(
    system: PeriodicSystem,
    x0: Sequence[float] | np.ndarray,
    *,
    discretization: Shooting,
    period: float | None = None,
    t0: float = 0.0,
    tol: float = 1e-10,
    max_iter: int = 50,
    line_search: bool | str | Globalization = "dogleg",
    min_step: float | None = None,
    settle: int | str = "auto",
    error_threshold: float | None = None,
    raise_on_failure: bool = False,
    callback: Callable[[int, float], None] | None = None,
) -> PeriodicOrbit:
    """Find a periodic orbit by multiple shooting on a given grid (the shooting path of
    :func:`~orni_casadi.orbits.find_periodic_orbit`, whose parameters these are).

    The steps: the steps per segment (error control on the first iterate for
    ``steps=None``), Newton from the guess and, as ``settle`` says, after settling, the best
    attempt with a message naming what was tried, the error check (re-solved with more steps
    for ``steps=None`` where it fails, a failure above ``error_threshold``), the orbit.

    Parameters
    ----------
    system : PeriodicSystem
        Forced or autonomous.
    x0 : array (n,) or (segments, n)
        Guess of the state at ``t0``, or of all node states.
    discretization : Shooting
        The grid and integrator.
    period : float, optional
        Guess of the period (autonomous systems; forced ones: omitted or ``system.period``).
    t0 : float
        Time of the first node.
    tol : float
        Convergence when ‖r‖₂ ≤ tol.
    max_iter : int
        Maximum Newton iterations per attempt.
    line_search : bool, str or Globalization
        The globalisation.
    min_step : float, optional
        Smallest Armijo step (with ``line_search="armijo"`` or True).
    settle : int or "auto"
        Periods of plain simulation before Newton, or ``"auto"``.
    error_threshold : float, optional
        Largest accepted estimated relative error.
    raise_on_failure : bool
        Raise :class:`ConvergenceError` instead of returning a non-converged orbit.
    callback : callable, optional
        ``callback(iteration, residual_norm)`` after each iteration.

    Returns
    -------
    PeriodicOrbit
        Check ``converged`` and ``message``.
    """
    if not isinstance(discretization, Shooting):
        raise InputError(f"discretization: expected a Shooting(...) grid, got "
                         f"{discretization!r}")
    check_system(system)
    tol, max_iter, strategy = newton_options(tol, max_iter, line_search, min_step)
    period = check_period(system, period)
    x0 = check_initial_state(system, x0, discretization.segments)
    settle = check_settle(settle)
    threshold = check_error_threshold(error_threshold)
    run = _Solve(system, discretization, period, float(t0),
                 np.asarray(system.p_values, dtype=float), tol, max_iter, strategy, callback)
    start_state = x0 if x0.ndim == 1 else x0[0]
    sh = run.problem(_first_steps(run, start_state))
    rep = _solve_from_guess(run, sh, x0, start_state, settle)
    rep, sh = _outcome(run, rep, settle)
    rep, sh, estimate = _checked_accuracy(run, rep, sh, threshold)
    orbit = sh.orbit(rep, error_estimate=estimate, requested=discretization)
    if raise_on_failure:
        orbit.raise_if_failed()
    return orbit


def _first_steps(run: _Solve, start_state: np.ndarray) -> int:
    """Steps per segment to start with: chosen by error control on the one-period simulation
    from the guess (``steps=None``), else the grid's fixed ones."""
    disc = run.disc
    if not disc.adaptive:
        return disc.steps_per_segment
    steps, note = choose_steps(run.system, disc, start_state, run.t0, run.period, run.p)
    if note:
        run.notes.append(note)
    return steps


def _solve_from_guess(run: _Solve, sh: ShootingProblem, x0: np.ndarray,
                      start_state: np.ndarray, settle: int | str) -> NewtonReport:
    """Newton after ``settle`` periods of settling, or from the guess and then (``"auto"``)
    after settling 8 and 40 periods until one converges; the last attempt's report."""
    system, period, n_seg, p, t0 = run.system, run.period, run.disc.segments, run.p, run.t0
    if isinstance(settle, int) and settle > 0:
        settled = settled_state(system, sh.smap, start_state, t0, period, n_seg, p, settle)
        if settled is None:
            raise GuessDivergedError(
                f"settle: the {settle}-period simulation from x0 = "
                f"{np.array2string(start_state, precision=4)} blew up; give fewer periods or "
                "an x0 nearer the orbit")
        return run.attempt(f"Newton after settling {settle} periods",
                           _initial_nodes(sh, settled, period), run.max_iter, sh)
    can_settle = settle == "auto" and run.max_iter >= 10
    # A forced system's attracting orbit is cheaper to reach by settling than by a long
    # Newton iteration; an autonomous orbit sought is often unstable: full budget first.
    first = (min(run.max_iter, AUTO_FIRST_ITERATIONS) if can_settle and not system.autonomous
             else run.max_iter)
    rep = run.attempt("Newton from the guess", _initial_nodes(sh, x0, period), first, sh)
    if can_settle and not rep.converged:
        done, state = 0, start_state
        for periods in AUTO_SETTLE:
            state = settled_state(system, sh.smap, state, t0, period, n_seg, p, periods)
            done += periods
            if state is None:
                run.notes.append(f"settling blew up within {done} periods")
                break
            rep = run.attempt(f"Newton after settling {done} periods",
                              _initial_nodes(sh, state, period), run.max_iter, sh)
            if rep.converged:
                break
    return rep


def _outcome(run: _Solve, rep: NewtonReport, settle: int | str
             ) -> tuple[NewtonReport, ShootingProblem]:
    """The converged attempt, or the best one (least residual) with a message naming every
    attempt and what to try; the message says how a converged orbit was reached."""
    attempts = run.attempts
    last = attempts[-1]
    if not rep.converged:
        best = min(attempts, key=lambda a: a.report.residual_norm
                   if np.isfinite(a.report.residual_norm) else np.inf)
        tried = "; ".join(f"{a.what} ({run.strategy.describe()}): {a.report.message}"
                          for a in attempts)
        hint = ("a better guess (x0 nearer the orbit, or node states), more segments "
                f"(Shooting(segments={2 * run.disc.segments})), or a continuation from a known "
                "orbit")
        msg = (f"not converged; tried {tried}. Best |r| = {best.report.residual_norm:.3e}"
               + (f"; {'; '.join(run.notes)}" if run.notes else "") + f". Try {hint}")
        return _with_message(best.report, False, msg), best.sh
    if len(attempts) > 1:
        rep = _with_message(rep, True, f"{rep.message} ({last.what}; Newton from the guess "
                            f"stopped: {attempts[0].report.message})")
    elif isinstance(settle, int) and settle > 0:
        rep = _with_message(rep, True, f"{rep.message} ({last.what})")
    return rep, last.sh


def _checked_accuracy(run: _Solve, rep: NewtonReport, sh: ShootingProblem, threshold: float
                      ) -> tuple[NewtonReport, ShootingProblem, ErrorEstimate | None]:
    """The error estimate of a converged orbit; with error control (``steps=None``) re-solved
    with more steps per segment (up to three times) while the local error check fails; a
    failure when the estimate exceeds ``threshold``."""
    if not rep.converged:
        return rep, sh, None
    disc = run.disc
    estimate, local = _error_estimate(sh, rep, disc, threshold)
    refined = 0
    while disc.adaptive and local > 1.0 and sh.smap.steps < MAX_ADAPTIVE_STEPS[
            disc.integrator] and refined < 3:
        refined += 1
        m = _steps_for(sh.smap.steps, local, disc.integrator)
        old = rep
        sh = run.problem(m)
        rep = run.newton(sh, rep.x.copy(), run.max_iter)
        if not rep.converged:
            rep = _with_message(rep, False, f"re-solve with {m} steps per segment after the "
                                f"error check failed: {rep.message}")
            return rep, sh, None
        rep = _with_message(rep, True, f"{old.message}; re-solved with {m} steps per segment "
                            f"(error check): {rep.message}")
        estimate, local = _error_estimate(sh, rep, disc, threshold)
    if not estimate.acceptable:
        rep = _with_message(rep, False, (
            f"the shooting equations are solved (|r| = {rep.residual_norm:.1e}) but the "
            f"estimated error of the orbit is {estimate.relative:.1e} relative "
            f"(period {estimate.period:.1e}, states {estimate.states:.1e}; "
            f"{estimate.method}) > error_threshold = {threshold:.1e}: use more segments "
            f"or steps per segment (Shooting(segments={2 * disc.segments}) or steps=None for "
            "error control), or a larger error_threshold if this accuracy is enough"))
    return rep, sh, estimate


def shooting_view_of(orbit: Orbit, discretization: Shooting, **options: Any) -> PeriodicOrbit:
    """One multiple-shooting Newton solve on ``discretization`` started at an orbit's states
    (what :meth:`Orbit.shooting_view` caches per grid).

    Parameters
    ----------
    orbit : Orbit
        The orbit (any discretisation): its states at the grid's node times are the guess,
        its period the period guess of an autonomous system, its ``t0`` the grid's start.
    discretization : Shooting
        The grid.
    **options
        Further keywords of :func:`find_periodic_orbit_shooting` (default ``tol`` the
        orbit's; not ``period`` or ``t0``, which come from the orbit).

    Returns
    -------
    PeriodicOrbit
        Check its ``converged``.
    """
    if "period" in options or "t0" in options:
        raise InputError("period, t0: taken from the orbit, not given")
    options.setdefault("tol", orbit.tol)
    tk = orbit.t0 + orbit.period * np.arange(discretization.segments) / discretization.segments
    system = orbit.system
    if not np.array_equal(system.p_values, orbit.p_values):
        system = system.replace(p_values=orbit.p_values)
    period = orbit.period if system.autonomous else None
    return find_periodic_orbit_shooting(system, orbit.state_at(tk), period=period,
                                        discretization=discretization, t0=orbit.t0, **options)


def reference_error_estimate(system: PeriodicSystem, nodes: np.ndarray, period: float,
                             t0: float, *, p_values: np.ndarray | None = None,
                             threshold: float | None = None, rtol: float = 1e-12,
                             label: str = "boundaries", times: np.ndarray | None = None,
                             factors: np.ndarray | None = None) -> ErrorEstimate:
    """Error estimate of an orbit given by boundary states, against accurate shooting.

    The boundaries x_k (at t0 + kT/N) are taken as multiple-shooting nodes of an rk8 grid whose
    steps meet ``rtol`` by step doubling; the shooting defects r_k = Φ(x_k) − x_{k+1} there are
    propagated to the unknowns by one sparse solve with that grid's Newton matrix,
    δw = −J⁻¹ r: to first order the distance from the given orbit to the accurate one (times
    the safety factor :data:`SAFETY`).

    Parameters
    ----------
    system : PeriodicSystem
        The system.
    nodes : ndarray (N, n)
        Boundary states.
    period : float
        The orbit's period.
    t0 : float
        Time of the first boundary.
    p_values : ndarray, optional
        Parameter values (default the system's).
    threshold : float, optional
        Stored in the estimate (default :data:`~orni_casadi.orbits.base.ERROR_THRESHOLD`).
    rtol : float
        Relative (and absolute) local tolerance of the reference integration.
    label : str
        What the nodes are, for ``method``.
    times : ndarray (N + 1,), optional
        Boundary times of a non-uniform mesh t0 … t0 + T (default: uniform, t0 + kT/N).
    factors : ndarray (N, n, n), optional
        The orbit's own transition matrices: the estimate then also holds the error of its
        Floquet multipliers (``multipliers``), 2 max |μ − μ_ref| with μ_ref the eigenvalues of
        the reference transition matrices' product at the same boundaries.

    Returns
    -------
    ErrorEstimate
        ``relative`` is inf when the reference integration or the solve fails.
    """
    nodes = np.asarray(nodes, dtype=float)
    n_seg = nodes.shape[0]
    p = np.asarray(system.p_values if p_values is None else p_values, dtype=float)
    thr = check_error_threshold(threshold)
    ends_next = np.concatenate((nodes[1:], nodes[:1]))
    mesh = None if times is None else np.asarray(times, dtype=float)
    m = _reference_steps(system, nodes, period, t0, p, rtol, mesh)
    scale = max(1.0, float(np.max(np.abs(nodes))))
    method = f"rk8×{2 * m} shooting check on the {n_seg} {label}"
    sh = ShootingProblem(system, segment_map(system, "rk8", 2 * m), n_seg, t0, p, period)
    with np.errstate(all="ignore"):
        if mesh is None:
            lin = sh.linearize(sh.pack(nodes, period))
        else:  # segment k of length h_k: ∂x̃_{k+1}/∂T = (∂x̃_{k+1}/∂h) h_k / T
            hk = np.diff(mesh)
            xf, phi, dh = sh.sens(nodes.T, mesh[None, :-1], hk[None, :], p)
            xf = np.asarray(xf).T
            phi = np.asarray(phi).reshape(sh.n, n_seg, sh.n).transpose(1, 0, 2)
            dh = np.asarray(dh).T * (hk * n_seg / period)[:, None]
            r = sh.residual_from_defects((xf - ends_next).ravel())
            lin = Linearization(r, sh.newton_matrix(phi, dh, nodes), (phi, dh))
        try:
            dw = SAFETY * np.abs(sh.solve(lin.jacobian, -lin.residual))
        except Exception:  # noqa: BLE001 - singular: no estimate
            dw = np.full(lin.residual.shape, np.inf)
    if not np.all(np.isfinite(dw)) or not np.all(np.isfinite(ends_next)):
        return ErrorEstimate(np.inf, np.inf, scale, np.inf, method, thr,
                             multipliers=np.inf if factors is not None else np.nan)
    node_err = float(np.max(dw[: n_seg * sh.n]))
    per_err = float(dw[-1]) if sh.free_period else 0.0
    rel = max(node_err / scale, per_err / period)
    mu_err = np.nan
    if factors is not None:
        mu_err = SAFETY * _multiplier_distance(np.asarray(factors), lin.data[0])
    return ErrorEstimate(per_err, node_err, scale, rel, method, thr, multipliers=mu_err)


def _multiplier_distance(factors: np.ndarray, reference: np.ndarray) -> float:
    """Largest distance between the eigenvalues of two products of transition matrices,
    matched greedily from the largest modulus down (inf when either is not finite)."""
    with np.errstate(all="ignore"):
        a, b = monodromy_from_factors(factors), monodromy_from_factors(reference)
        if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
            return np.inf
        mu, ref = np.linalg.eigvals(a), np.linalg.eigvals(b)
    used = np.zeros(ref.size, dtype=bool)
    worst = 0.0
    for j in np.argsort(-np.abs(mu)):
        dist = np.where(used, np.inf, np.abs(ref - mu[j]))
        k = int(np.argmin(dist))
        used[k] = True
        worst = max(worst, float(dist[k]))
    return worst


def _reference_steps(system: PeriodicSystem, nodes: np.ndarray, period: float, t0: float,
                     p: np.ndarray, rtol: float, times: np.ndarray | None = None) -> int:
    """rk8 steps per segment whose step-doubling estimate meets ``rtol`` on the given nodes
    (segments of equal length, or between the boundary ``times``)."""
    n_seg = nodes.shape[0]
    ref = Shooting(segments=n_seg, rtol=rtol, atol=rtol)
    if times is None:
        h = period / n_seg
        tk = t0 + h * np.arange(n_seg)
    else:
        h, tk = np.diff(times)[None, :], times[:-1]
    m = 8
    while True:
        smap = segment_map(system, "rk8", m)
        with np.errstate(all="ignore"):
            ends = np.asarray(smap.mapped("flow", n_seg)(nodes.T, tk[None, :], h, p)).T
        err = (_scaled_error(_doubling_defects(system, "rk8", m, "", nodes, ends, tk, h, p),
                             ends, ref) if np.all(np.isfinite(ends)) else np.inf)
        if err <= 1.0 or m >= MAX_ADAPTIVE_STEPS["rk8"]:
            return m
        m = _steps_for(m, err, "rk8")


def reference_factors(system: PeriodicSystem, nodes: np.ndarray, period: float, t0: float,
                      *, p_values: np.ndarray | None = None, rtol: float = 1e-12
                      ) -> tuple[np.ndarray, str]:
    """Segment transition matrices of the orbit re-solved on an accurate shooting grid.

    The boundaries are the nodes of an rk8 grid whose steps meet ``rtol`` (step doubling,
    doubled once more); up to three full Newton steps from them land on that grid's orbit,
    whose factors are returned (those at the given nodes if the re-solve fails).

    Parameters
    ----------
    system : PeriodicSystem
        The system.
    nodes : ndarray (N, n)
        Boundary states of the orbit.
    period : float
        Its period.
    t0 : float
        Time of the first boundary.
    p_values : ndarray, optional
        Parameter values (default the system's).
    rtol : float
        Local tolerance of the reference grid.

    Returns
    -------
    tuple
        The factors (N, n, n) and a text saying how they were obtained.
    """
    from .newton import FullStep

    nodes = np.asarray(nodes, dtype=float)
    n_seg = nodes.shape[0]
    p = np.asarray(system.p_values if p_values is None else p_values, dtype=float)
    m = 2 * _reference_steps(system, nodes, period, t0, p, rtol)
    sh = ShootingProblem(system, segment_map(system, "rk8", m), n_seg, t0, p, period)
    w0 = sh.pack(nodes, period)
    scale = max(1.0, float(np.max(np.abs(nodes))))
    with np.errstate(all="ignore"):
        rep = newton_solve(sh, w0, tol=1e-12 * scale * max(1, n_seg), max_iter=3,
                           globalization=FullStep())
    if rep.converged:
        return rep.linearization.data[0], f"re-solved on rk8×{m}"
    with np.errstate(all="ignore"):
        lin = sh.linearize(w0)
    return lin.data[0], f"rk8×{m} at the orbit's nodes"


def __getattr__(name: str):
    # ``find_periodic_orbit`` was defined here; its front door is orbits/find.py now, which
    # imports this module (so it is looked up when asked for, not imported at the top).
    if name == "find_periodic_orbit":
        from .find import find_periodic_orbit

        return find_periodic_orbit
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
