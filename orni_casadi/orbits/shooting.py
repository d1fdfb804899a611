"""Periodic orbits by multiple shooting and Newton's method (Dietl & Garcia, Eq. 25–30).

Unknowns: the node states x_0 … x_{N-1} (and the period T for an autonomous system).
Conditions: r_k = Φ(x_k, t_k, h) − x_{k+1} = 0 for k = 0 … N−1 with x_N ≡ x_0, i.e. Eq. (28)
with the last node identified with the first, plus for autonomous systems the phase condition
f(x_0^ref)·(x_0 − x_0^ref) = 0 (the next iterate stays on the plane through the current one,
orthogonal to the flow). The Newton matrix is the block-cyclic matrix of Eq. (29): transition
matrices Φ_k on the diagonal and −I on the super-diagonal (and in the corner). It is solved as a
sparse matrix with partial pivoting (SuperLU), which, unlike condensing to (M − I) Δx_0, stays
accurate when the monodromy matrix has multipliers of very different size.

Globalisation: backtracking (Armijo) line search on ½‖r‖², so a guess from a simulation that
is only roughly periodic converges. Weakness: a local method — no continuation; an orbit far
from the guess, or a nearly singular M − I (a multiplier near +1 other than the trivial one),
shows up as a failed line search or slow convergence and is reported as not converged.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import casadi as ca
import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..errors import ConvergenceError, InputError
from ..integrators import SegmentMap, segment_map
from ..system import PeriodicSystem
from .degenerate import check_degenerate

__all__ = ["PeriodicOrbit", "evaluate_along", "find_periodic_orbit", "monodromy_from_factors",
           "shooting_residual"]


@dataclass(frozen=True, eq=False)
class PeriodicOrbit:
    """A periodic orbit found by multiple shooting.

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
    residuals : list of float
        ‖r‖₂ before each Newton iteration and after the last one.
    iterations : int
        Newton iterations taken.
    converged : bool
        ``residuals[-1] <= tol``.
    message : str
        Why the iteration stopped.
    step_lengths : list of float
        Line-search step length accepted in each iteration (1 = full Newton step).
    dxf_dh : ndarray (N, n)
        ∂x̃_{k+1}/∂h, the segment ends' sensitivity to the segment length h = T/N.
    """

    system: PeriodicSystem
    x0: np.ndarray
    nodes: np.ndarray
    times: np.ndarray
    period: float
    segment_matrices: np.ndarray
    monodromy: np.ndarray
    residuals: list[float]
    iterations: int
    converged: bool
    message: str
    step_lengths: list[float]
    dxf_dh: np.ndarray
    integrator: str
    steps_per_segment: int
    compiled: str
    tol: float
    p_values: np.ndarray
    solve_time: float = 0.0
    history: list[np.ndarray] = field(default_factory=list, repr=False)

    @property
    def segments(self) -> int:
        """Number of shooting segments N."""
        return self.nodes.shape[0]

    @property
    def t0(self) -> float:
        """Start time of the first node."""
        return float(self.times[0])

    @property
    def segment_map(self) -> SegmentMap:
        """The segment integrator the orbit was solved with."""
        return segment_map(self.system, self.integrator, self.steps_per_segment,
                           compiled=self.compiled)

    def monodromy_at(self, node: int) -> np.ndarray:
        """The monodromy matrix seen from node ``node`` (cyclic reordering of the factors)."""
        return monodromy_from_factors(self.segment_matrices, node)

    def state_at(self, t: float | Sequence[float] | np.ndarray) -> np.ndarray:
        """States at arbitrary times (periodic cubic spline through 16 samples per segment;
        times are taken modulo the period). Shape (n,) for a scalar, (M, n) otherwise."""
        from scipy.interpolate import CubicSpline

        key = "_spline"
        if key not in self.__dict__:
            tt, xx = self.trajectory(16)
            xx = xx.copy()
            xx[-1] = xx[0]
            self.__dict__[key] = CubicSpline(tt, xx, axis=0, bc_type="periodic")
        t = np.asarray(t, dtype=float)
        return self.__dict__[key](self.t0 + np.mod(t - self.t0, self.period))

    def trajectory(self, samples_per_segment: int = 10) -> tuple[np.ndarray, np.ndarray]:
        """Times (M,) and states (M, n) along one period, including both end points."""
        if samples_per_segment < 1:
            raise InputError("samples_per_segment: expected a positive integer")
        smap = self.segment_map
        n_seg, n_sub = self.segments, int(samples_per_segment)
        h = self.period / n_seg
        key = (smap.method, smap.steps, "traj", n_sub, n_seg)
        cache = self.system._cache
        if key not in cache:
            # All segments at once: sub-steps accumulated within a segment, segments mapped.
            cache[key] = smap.flow.mapaccum(n_sub).map(n_seg)
        t_sub = (self.times[:-1, None] + h * np.arange(n_sub)[None, :] / n_sub).ravel()
        ends = np.asarray(cache[key](self.nodes.T, t_sub[None, :], h / n_sub, self.p_values))
        ends = ends.T.reshape(n_seg, n_sub, -1)
        # Row j of a segment is the state at sub-time j+1; prepend the node, drop the end.
        states = np.concatenate([self.nodes[:, None, :], ends[:, :-1, :]], axis=1)
        states = np.vstack([states.reshape(n_seg * n_sub, -1), ends[-1, -1]])
        return np.append(t_sub, self.times[-1]), states

    def sample(self, expr_fn: ca.Function, samples_per_segment: int = 10) -> tuple[np.ndarray,
                                                                                  np.ndarray]:
        """Evaluate a Function ``(t, x, p) -> y1, y2, …`` along the orbit (all samples in one
        mapped call): times (M,), values (M, ny) with the outputs' entries side by side."""
        t, x = self.trajectory(samples_per_segment)
        return t, evaluate_along(expr_fn, t, x, self.p_values)

    def raise_if_failed(self) -> PeriodicOrbit:
        """Return ``self`` if converged, otherwise raise :class:`ConvergenceError`."""
        if not self.converged:
            raise ConvergenceError(f"periodic orbit not found: {self.message}", self)
        return self


def check_period(system: PeriodicSystem, period: float | None) -> float:
    """The period to use: the guess for an autonomous system (required, positive), the
    forcing period for a forced one (a given value must equal it)."""
    if system.autonomous:
        if period is None:
            raise InputError("period: the system is autonomous; give a guess of the period")
        period = float(period)
        if not np.isfinite(period) or period <= 0:
            raise InputError(f"period: expected a positive finite guess, got {period}")
        return period
    if period is not None and not np.isclose(float(period), system.period, rtol=1e-12):
        raise InputError(f"period: the system is forced with period {system.period}; got {period}")
    return float(system.period)


def monodromy_from_factors(factors: np.ndarray, node: int = 0) -> np.ndarray:
    """Φ_{node-1} ⋯ Φ_0 Φ_{N-1} ⋯ Φ_node: the monodromy matrix seen from a node."""
    n_seg = factors.shape[0]
    if not 0 <= node < n_seg:
        raise InputError(f"node: expected 0 <= node < {n_seg}, got {node}")
    m = np.eye(factors.shape[1])
    for k in list(range(node, n_seg)) + list(range(node)):
        m = factors[k] @ m
    return m


def evaluate_along(expr_fn: ca.Function, t: np.ndarray, x: np.ndarray, p: np.ndarray
                   ) -> np.ndarray:
    """``expr_fn(t, x, p) -> y1, y2, …`` at all samples in one mapped call: (M, ny), the
    outputs' entries side by side."""
    out = expr_fn.map(t.size)(t[None, :], x.T, p)
    outs = out if isinstance(out, (tuple, list)) else [out]
    return np.vstack([np.asarray(o) for o in outs]).T


class _Shooting:
    """The multiple-shooting equations of one system on a fixed grid (built once per call)."""

    def __init__(self, system: PeriodicSystem, smap: SegmentMap, n_seg: int, t0: float,
                 p_values: np.ndarray):
        self.system, self.smap, self.n_seg, self.t0 = system, smap, n_seg, t0
        self.p = p_values
        self.n = system.n_x
        self.free_period = system.autonomous
        self.sens = smap.mapped("flow_sens", n_seg)
        self.flow = smap.mapped("flow", n_seg)
        key = ("newton_pattern", n_seg, self.free_period)
        if key not in system._cache:
            system._cache[key] = self._pattern(self.n, n_seg, self.free_period)
        self.size, self._pos, self._indices, self._indptr = system._cache[key]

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

    def grid(self, period: float) -> tuple[np.ndarray, float]:
        h = period / self.n_seg
        return self.t0 + h * np.arange(self.n_seg), h

    def residual(self, nodes: np.ndarray, period: float) -> np.ndarray:
        tk, h = self.grid(period)
        xf = np.asarray(self.flow(nodes.T, tk[None, :], h, self.p)).T
        return (xf - np.concatenate((nodes[1:], nodes[:1]))).ravel()

    def linearise(self, nodes: np.ndarray, period: float):
        tk, h = self.grid(period)
        xf, phi, dh = self.sens(nodes.T, tk[None, :], h, self.p)
        xf = np.asarray(xf).T
        # map stacks the n×n blocks horizontally: (n, N·n) -> (N, n, n).
        phi = np.asarray(phi).reshape(self.n, self.n_seg, self.n).transpose(1, 0, 2)
        dh = np.asarray(dh).T
        r = (xf - np.concatenate((nodes[1:], nodes[:1]))).ravel()
        return r, phi, dh

    def newton_matrix(self, phi: np.ndarray, dh: np.ndarray, nodes: np.ndarray,
                      period: float) -> sp.csc_matrix:
        vals = [phi.reshape(self.n_seg, -1).ravel(), -np.ones(self.n_seg * self.n)]
        if self.free_period:
            vals.append(dh.ravel() / self.n_seg)
            vals.append(self.system.rhs(self.t0, nodes[0], self.p))
        data = np.bincount(self._pos, weights=np.concatenate(vals), minlength=self._indices.size)
        return sp.csc_matrix((data, self._indices, self._indptr), shape=(self.size, self.size))


def shooting_residual(system: PeriodicSystem, nodes: np.ndarray, *, period: float | None = None,
                      integrator: str = "rk8", steps_per_segment: int | None = None,
                      t0: float = 0.0) -> np.ndarray:
    """The shooting defects r_k = Φ(x_k) − x_{k+1}, shape (N, n), for given node states."""
    nodes = np.asarray(nodes, dtype=float)
    period = system.period if period is None else float(period)
    if period is None:
        raise InputError("period: the system is autonomous; give the period of the nodes")
    sh = _Shooting(system, segment_map(system, integrator, steps_per_segment), nodes.shape[0],
                   t0, system.p_values)
    return sh.residual(nodes, period).reshape(nodes.shape)


def _initial_nodes(sh: _Shooting, x0: np.ndarray, period: float) -> np.ndarray:
    """Node guesses: a given (N, n) array, or a simulation of one period from x0."""
    n, ns = sh.n, sh.n_seg
    if x0.ndim == 2:
        if x0.shape != (ns, n):
            raise InputError(f"x0: expected shape ({n},) or ({ns}, {n}), got {x0.shape}")
        return x0.copy()
    tk, h = sh.grid(period)
    key = (sh.smap.method, sh.smap.steps, sh.smap.compiled, "mapaccum", ns)
    cache = sh.system._cache
    if key not in cache:
        cache[key] = sh.smap.flow.mapaccum(ns)
    ends = np.asarray(cache[key](x0, tk[None, :], h, sh.p)).T
    nodes = np.vstack([x0, ends[:-1]])
    bad = np.flatnonzero(~np.all(np.isfinite(ends), axis=1))
    if bad.size:
        raise InputError(
            f"x0: the simulation from the initial guess blew up in segment {bad[0]} "
            f"(t = {tk[bad[0]]:.6g}); give a better guess or node states"
        )
    return nodes


def find_periodic_orbit(
    system: PeriodicSystem,
    x0: Sequence[float] | np.ndarray,
    *,
    period: float | None = None,
    segments: int = 20,
    integrator: str = "rk8",
    steps_per_segment: int | None = None,
    compiled: bool | str = False,
    t0: float = 0.0,
    tol: float = 1e-10,
    max_iter: int = 50,
    line_search: bool = True,
    min_step: float = 2.0 ** -12,
    raise_on_failure: bool = False,
    callback: Callable[[int, float], None] | None = None,
) -> PeriodicOrbit:
    """Find a periodic orbit by multiple shooting and Newton's method.

    Parameters
    ----------
    system : PeriodicSystem
        Forced (fixed ``system.period``) or autonomous (period unknown).
    x0 : array (n,) or (segments, n)
        Guess of the state at ``t0`` (nodes from a simulation of one period), or guesses of all
        node states.
    period : float, optional
        Guess of the period (required for autonomous systems; for forced systems it must be
        omitted or equal to ``system.period``).
    segments : int
        Number of shooting segments N (equal length T/N).
    integrator : str
        Segment integrator, one of :data:`orni_casadi.integrators.INTEGRATORS`.
    steps_per_segment : int, optional
        Integrator steps per segment (method default if omitted).
    compiled : bool or {"inline", "rhs"}
        Run the segment maps as compiled code (CasADi JIT; see :func:`segment_map`).
    t0 : float
        Time of the first node (forced systems: the phase of the forcing).
    tol : float
        Convergence when ‖r‖₂ ≤ tol (r: all shooting defects, units of the states).
    max_iter : int
        Maximum Newton iterations.
    line_search : bool
        Backtracking line search (Armijo) on ½‖r‖²; ``False`` takes full Newton steps.
    min_step : float
        Smallest line-search step before giving up.
    raise_on_failure : bool
        Raise :class:`ConvergenceError` instead of returning a non-converged orbit.
    callback : callable, optional
        Called as ``callback(iteration, residual_norm)`` after each iteration (progress).

    Returns
    -------
    PeriodicOrbit
        Check ``converged``; a non-converged orbit carries the last iterate and ``message``.
    """
    if not isinstance(system, PeriodicSystem):
        raise InputError(f"system: expected a PeriodicSystem, got {type(system).__name__}")
    if int(segments) != segments or segments < 1:
        raise InputError(f"segments: expected a positive integer, got {segments!r}")
    segments = int(segments)
    if not (np.isfinite(tol) and tol > 0):
        raise InputError(f"tol: expected a positive number, got {tol}")
    period = check_period(system, period)
    x0 = np.asarray(x0, dtype=float)
    if x0.ndim == 1:
        system.check_state(x0, "x0")
    elif not np.all(np.isfinite(x0)):
        raise InputError("x0: non-finite entries in the node guesses")

    smap = segment_map(system, integrator, steps_per_segment, compiled=compiled)
    started = time.perf_counter()
    sh = _Shooting(system, smap, segments, float(t0), np.asarray(system.p_values, dtype=float))
    nodes = _initial_nodes(sh, x0, period)
    free = system.autonomous
    residuals: list[float] = []
    steps: list[float] = []
    history: list[np.ndarray] = [nodes[0].copy()]
    message = f"maximum number of iterations ({max_iter}) reached"
    converged = False
    it = 0
    r, phi, dh = sh.linearise(nodes, period)
    while True:
        rnorm = float(np.linalg.norm(r))
        residuals.append(rnorm)
        if not np.isfinite(rnorm):
            message = f"non-finite shooting defects at iteration {it}"
            break
        if rnorm <= tol:
            converged = True
            message = f"converged: |r| = {rnorm:.3e} <= tol = {tol:.1e}"
            break
        if it >= max_iter:
            break
        rhs = -r if not free else -np.concatenate([r, [0.0]])
        jac = sh.newton_matrix(phi, dh, nodes, period)
        try:
            with np.errstate(all="ignore"):
                delta = spla.spsolve(jac, rhs)
        except RuntimeError as exc:  # SuperLU: exactly singular
            message = f"singular Newton matrix at iteration {it}: {exc}"
            break
        if not np.all(np.isfinite(delta)):
            message = (f"singular Newton matrix at iteration {it} (a multiplier equal to 1 "
                       "for a forced system, or a degenerate phase condition)")
            break
        dx = delta[: segments * system.n_x].reshape(segments, system.n_x)
        d_t = float(delta[-1]) if free else 0.0
        lam = 1.0
        lin = None
        while True:
            trial_nodes = nodes + lam * dx
            trial_period = period + lam * d_t
            if trial_period > 0:
                with np.errstate(all="ignore"):
                    # The full step is usually accepted: evaluate it with its sensitivities,
                    # which the next iteration then reuses; shorter trials need values only.
                    if lam == 1.0:
                        lin = sh.linearise(trial_nodes, trial_period)
                        r_trial = lin[0]
                    else:
                        lin = None
                        r_trial = sh.residual(trial_nodes, trial_period)
                tn = float(np.linalg.norm(r_trial))
            else:
                tn = np.inf
            if not line_search or (np.isfinite(tn) and tn ** 2 <= (1 - 1e-4 * lam) * rnorm ** 2):
                break
            lam *= 0.5
            if lam < min_step:
                break
        if lam < min_step:
            message = (f"line search failed at iteration {it}: no step down to {min_step:.1e} "
                       f"reduces |r| = {rnorm:.3e}")
            break
        nodes, period = trial_nodes, trial_period
        steps.append(lam)
        it += 1
        history.append(nodes[0].copy())
        r, phi, dh = lin if lin is not None else sh.linearise(nodes, period)
        if callback is not None:
            callback(it, float(np.linalg.norm(r)))

    # -- degenerate orbits (orbits/degenerate.py): refuse a collapsed period or an equilibrium
    if converged:
        converged, message = check_degenerate(system, nodes, period, t0, message)
    # --
    monodromy = np.eye(system.n_x)
    for k in range(segments):
        monodromy = phi[k] @ monodromy
    h = period / segments
    orbit = PeriodicOrbit(
        system=system, x0=nodes[0].copy(), nodes=nodes, period=float(period),
        times=float(t0) + h * np.arange(segments + 1), segment_matrices=phi,
        monodromy=monodromy, residuals=residuals, iterations=it, converged=converged,
        message=message, step_lengths=steps, dxf_dh=dh, integrator=smap.method,
        steps_per_segment=smap.steps, compiled=smap.compiled, tol=float(tol),
        p_values=np.array(system.p_values, dtype=float),
        solve_time=time.perf_counter() - started, history=history,
    )
    if raise_on_failure:
        orbit.raise_if_failed()
    return orbit
