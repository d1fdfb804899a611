"""One Newton driver for every square nonlinear system of the engine.

Multiple shooting, collocation and the averaged-equilibrium guess all solve F(w) = 0 for a
vector w. Each describes its equations as a :class:`NewtonProblem` (the residual, the
linearisation, which iterates are admissible) and hands it to :func:`newton_solve`, which
owns the iteration: the linear solve (sparse LU by SuperLU, or a dense least-squares solve),
the globalisation (a pluggable :class:`Globalization`: :class:`ArmijoLineSearch` (the driver's
default), :class:`TrustRegionDogleg` (Powell's dogleg, MINPACK ``hybrj`` style, the orbit
solvers' default) or :class:`FullStep` for plain Newton), the stopping tests, the progress
callback and the one report type, :class:`NewtonReport`.

Continuation reuses it on bordered systems: :class:`BorderedProblem` appends unknowns and
equations (an extra row and column, e.g. a pseudo-arclength condition) to any problem.

Weakness: still a local method. The trust region makes every accepted step decrease ‖F‖, but
from far away it may stop at a local minimum of ‖F‖ that is not a root, and where the Jacobian
is nearly singular the iteration stalls; that is reported (``converged=False`` and a message),
never raised.
"""

from __future__ import annotations

import time
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..errors import InputError
from ..interrupt import raise_if_interrupted

__all__ = ["CONVERGENCE_TESTS", "ArmijoLineSearch", "BorderedProblem", "FullStep",
           "Globalization", "Linearization", "NewtonProblem", "NewtonReport", "ReportedResult",
           "SingularJacobianError", "TrustRegionDogleg", "as_globalization",
           "bordered_matrix", "check_newton_options", "newton_options", "newton_solve",
           "solve_dense_lstsq",
           "solve_sparse_lu"]

Jacobian = sp.spmatrix | sp.sparray | np.ndarray


class SingularJacobianError(RuntimeError):
    """The Newton matrix could not be factorised or gave a non-finite step."""


def solve_sparse_lu(jac: Jacobian, rhs: np.ndarray) -> np.ndarray:
    """Solve ``jac @ x = rhs`` by sparse LU with partial pivoting (SuperLU).

    Parameters
    ----------
    jac : sparse matrix or ndarray (m, m)
        The Newton matrix (converted to CSC).
    rhs : ndarray (m,)
        Right-hand side.
    """
    try:
        with np.errstate(all="ignore"):
            return spla.splu(sp.csc_matrix(jac)).solve(rhs)
    except RuntimeError as exc:  # SuperLU: exactly singular
        raise SingularJacobianError(str(exc)) from exc


def solve_dense_lstsq(jac: Jacobian, rhs: np.ndarray) -> np.ndarray:
    """Least-squares solve of ``jac @ x = rhs`` (dense; the minimum-norm step if singular).

    Parameters
    ----------
    jac : ndarray or sparse matrix (m, m)
        The Newton matrix.
    rhs : ndarray (m,)
        Right-hand side.
    """
    dense = jac.toarray() if sp.issparse(jac) else np.asarray(jac)
    try:
        return np.linalg.lstsq(dense, rhs, rcond=None)[0]
    except np.linalg.LinAlgError as exc:
        raise SingularJacobianError(str(exc)) from exc


@dataclass(frozen=True, eq=False)
class Linearization:
    """F and its Jacobian at one point, plus whatever the problem wants to keep from it.

    Attributes
    ----------
    residual : ndarray (m,)
        F(w).
    jacobian : sparse matrix or ndarray (m, m)
        ∂F/∂w at w.
    data : object
        Problem-specific by-products (e.g. the segment transition matrices of shooting), handed
        back in :attr:`NewtonReport.linearization`.
    """

    residual: np.ndarray
    jacobian: Jacobian
    data: Any = None

    def __repr__(self) -> str:
        shape = getattr(self.jacobian, "shape", None)
        return f"Linearization(|F|={np.linalg.norm(self.residual):.3g}, jacobian {shape})"


class NewtonProblem(ABC):
    """A square system F(w) = 0 as the Newton driver sees it.

    Subclasses implement :meth:`residual` and :meth:`linearize`; they may override
    :meth:`admissible` (e.g. a period must stay positive), :meth:`solve` (the linear solver)
    and set :attr:`linearize_full_step`.
    """

    #: Evaluate a trial full step (step length 1) with its Jacobian rather than its residual
    #: alone: worth it when the full step is usually accepted and the Jacobian comes cheaply
    #: with the residual (the next iteration then reuses it).
    linearize_full_step: bool = False
    #: What the residuals are, for messages ("shooting defects", …).
    residual_name: str = "residuals"

    @abstractmethod
    def residual(self, w: np.ndarray) -> np.ndarray:
        """F(w), shape (m,).

        Parameters
        ----------
        w : ndarray (m,)
            The unknowns.
        """

    @abstractmethod
    def linearize(self, w: np.ndarray) -> Linearization:
        """F(w) and ∂F/∂w.

        Parameters
        ----------
        w : ndarray (m,)
            The unknowns.
        """

    def admissible(self, w: np.ndarray) -> bool:
        """Whether a trial point may be evaluated at all (default: always).

        Parameters
        ----------
        w : ndarray (m,)
            A trial point.
        """
        return True

    def solve(self, jac: Jacobian, rhs: np.ndarray) -> np.ndarray:
        """The Newton step: solve ``jac @ delta = rhs`` (default sparse LU).

        Parameters
        ----------
        jac : sparse matrix or ndarray (m, m)
            The Newton matrix.
        rhs : ndarray (m,)
            Right-hand side (−F).
        """
        return solve_sparse_lu(jac, rhs)


class BorderedProblem(NewtonProblem):
    """A problem extended by k unknowns and k equations: F(w, s) = 0, g(w, s) = 0.

    The Newton matrix is the bordered matrix [[∂F/∂w, ∂F/∂s], [∂g/∂w, ∂g/∂s]] assembled
    sparse, so continuation (a pseudo-arclength row, a parameter column) reuses the driver and
    the base problem's sparse Jacobian unchanged.

    Parameters
    ----------
    base : NewtonProblem
        The system F(w) = 0 for fixed s (its unknowns come first in the bordered vector).
    size : int
        Number of unknowns m of ``base``.
    extra : callable
        ``extra(w, s) -> (F, dF_ds, g, dg_dw, dg_ds)``: the base residual F(w, s) (m,), its
        derivative with respect to the extra unknowns (m, k), the extra equations g (k,) and
        their derivatives (k, m) and (k, k). The base problem is linearised at w for the
        ∂F/∂w block; ``extra`` may call its own models for the rest.
    residual_fn : callable, optional
        ``residual_fn(w, s) -> (F, g)`` for trial points (default: from ``extra``).
    """

    def __init__(self, base: NewtonProblem, size: int,
                 extra: Callable[[np.ndarray, np.ndarray], tuple],
                 residual_fn: Callable[[np.ndarray, np.ndarray], tuple] | None = None) -> None:
        self.base, self.size = base, int(size)
        self._extra, self._residual_fn = extra, residual_fn
        self.residual_name = base.residual_name

    def _split(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return w[: self.size], w[self.size:]

    def residual(self, w: np.ndarray) -> np.ndarray:
        wb, s = self._split(w)
        if self._residual_fn is not None:
            f, g = self._residual_fn(wb, s)
        else:
            f, _, g, _, _ = self._extra(wb, s)
        return np.concatenate([np.ravel(f), np.ravel(g)])

    def linearize(self, w: np.ndarray) -> Linearization:
        wb, s = self._split(w)
        lin = self.base.linearize(wb)
        f, df_ds, g, dg_dw, dg_ds = self._extra(wb, s)
        if isinstance(lin.jacobian, np.ndarray):  # a dense base: bordered dense
            k = np.size(s)
            m = lin.jacobian.shape[1]
            jac = np.empty((m + k, m + k))
            jac[:m, :m] = lin.jacobian
            jac[:m, m:] = np.reshape(df_ds, (m, k))
            jac[m:, :m] = np.reshape(dg_dw, (k, m))
            jac[m:, m:] = np.reshape(dg_ds, (k, k))
        else:
            jac = bordered_matrix(lin.jacobian, df_ds, dg_dw, dg_ds)
        return Linearization(np.concatenate([np.ravel(f), np.ravel(g)]), jac, lin.data)

    def admissible(self, w: np.ndarray) -> bool:
        return self.base.admissible(self._split(w)[0])


def bordered_matrix(jac: Jacobian, df_ds, dg_dw, dg_ds) -> sp.csc_matrix:
    """The bordered matrix [[J, ∂F/∂s], [∂g/∂w, ∂g/∂s]] in CSC, the border stored dense.

    Assembled by index arithmetic on J's CSC arrays (one constructor call, no block
    stacking): each of J's columns gets the k border rows appended, then the k border
    columns follow whole. J in another format is converted first.

    Parameters
    ----------
    jac : sparse matrix or ndarray (m, m)
        J = ∂F/∂w.
    df_ds, dg_dw, dg_ds : array_like (m, k), (k, m), (k, k)
        The border.
    """
    J = jac if isinstance(jac, sp.csc_matrix) and jac.has_sorted_indices else \
        sp.csc_matrix(jac)
    m = J.shape[1]
    dfs = np.asarray(df_ds, dtype=float).reshape(m, -1)
    k = dfs.shape[1]
    gw = np.asarray(dg_dw, dtype=float).reshape(k, m)
    gs = np.asarray(dg_ds, dtype=float).reshape(k, k)
    ip = J.indptr.astype(np.int64)
    nnz = int(ip[-1])
    cols = np.arange(m, dtype=np.int64)
    # J's entry e of column j moves to e + k j; the border rows of column j follow its entries.
    pos_j = np.arange(nnz, dtype=np.int64) + k * np.repeat(cols, np.diff(ip))
    pos_b = (ip[1:] + k * cols)[:, None] + np.arange(k)
    total = nnz + k * m + k * (m + k)
    data = np.empty(total)
    indices = np.empty(total, dtype=np.int32)
    data[pos_j], indices[pos_j] = J.data, J.indices[:nnz]
    data[pos_b.ravel()], indices[pos_b.ravel()] = gw.T.ravel(), np.tile(np.arange(m, m + k), m)
    start = nnz + k * m
    data[start:] = np.concatenate([dfs, gs], axis=0).T.ravel()
    indices[start:] = np.tile(np.arange(m + k), k)
    indptr = np.concatenate([ip + k * np.arange(m + 1), start + (m + k) * np.arange(1, k + 1)])
    return sp.csc_matrix((data, indices, indptr.astype(np.int32)), shape=(m + k, m + k))


@dataclass(frozen=True)
class StepOutcome:
    """What a globalisation returns: the accepted point (or a failure message)."""

    accepted: bool
    w: np.ndarray | None = None
    step_length: float = 0.0
    residual: np.ndarray | None = None
    linearization: Linearization | None = None
    message: str = ""


class Globalization(ABC):
    """How a Newton direction becomes an accepted step (line search, trust region, …).

    :func:`newton_solve` calls :meth:`begin` once per solve (stateful strategies such as a
    trust region return a fresh working copy there) and then :meth:`step` per iteration, with
    the current :class:`Linearization` (strategies that need the Jacobian read it from there).
    """

    def begin(self) -> Globalization:
        """The strategy for one solve (default ``self``; stateful strategies copy)."""
        return self

    @abstractmethod
    def step(self, problem: NewtonProblem, w: np.ndarray, rnorm: float, delta: np.ndarray,
             iteration: int, *, linearization: Linearization | None = None) -> StepOutcome:
        """Find an acceptable point along (or around) the Newton direction ``delta``.

        Parameters
        ----------
        problem : NewtonProblem
            The system being solved.
        w : ndarray (m,)
            Current iterate.
        rnorm : float
            ‖F(w)‖₂.
        delta : ndarray (m,)
            Newton direction, the solution of J δ = −F.
        iteration : int
            Current iteration number (for messages).
        linearization : Linearization, optional
            F(w) and J(w) (always given by :func:`newton_solve`).
        """

    def describe(self) -> str:
        """Short text for reprs."""
        return type(self).__name__


def _trial(problem: NewtonProblem, w: np.ndarray, full: bool
           ) -> tuple[float, np.ndarray | None, Linearization | None]:
    if not problem.admissible(w):
        return np.inf, None, None
    with np.errstate(all="ignore"):
        if full and problem.linearize_full_step:
            lin = problem.linearize(w)
            r = lin.residual
        else:
            lin, r = None, problem.residual(w)
        return float(np.linalg.norm(r)), r, lin


@dataclass(frozen=True)
class FullStep(Globalization):
    """Plain Newton: always take the full step (no globalisation)."""

    def step(self, problem: NewtonProblem, w: np.ndarray, rnorm: float, delta: np.ndarray,
             iteration: int, *, linearization: Linearization | None = None) -> StepOutcome:
        trial = w + delta
        _, r, lin = _trial(problem, trial, True)
        return StepOutcome(True, trial, 1.0, r, lin)


@dataclass(frozen=True)
class ArmijoLineSearch(Globalization):
    """Backtracking line search on ½‖F‖² with the Armijo sufficient-decrease condition.

    A step length λ (1, 1/2, 1/4, …) is accepted when ‖F(w + λδ)‖² ≤ (1 − c λ) ‖F(w)‖²;
    the search fails below ``min_step``.

    Parameters
    ----------
    c : float
        Sufficient-decrease constant (0 < c < 1).
    factor : float
        Step reduction per trial (0 < factor < 1).
    min_step : float
        Smallest step length tried before the search fails.
    """

    c: float = 1e-4
    factor: float = 0.5
    min_step: float = 2.0 ** -12

    def __post_init__(self) -> None:
        if not 0 < self.c < 1:
            raise InputError(f"c: expected 0 < c < 1, got {self.c!r}")
        if not 0 < self.factor < 1:
            raise InputError(f"factor: expected 0 < factor < 1, got {self.factor!r}")
        if not 0 < self.min_step <= 1:
            raise InputError(f"min_step: expected 0 < min_step <= 1, got {self.min_step!r}")

    def step(self, problem: NewtonProblem, w: np.ndarray, rnorm: float, delta: np.ndarray,
             iteration: int, *, linearization: Linearization | None = None) -> StepOutcome:
        lam = 1.0
        while lam >= self.min_step:
            trial = w + lam * delta
            tn, r, lin = _trial(problem, trial, lam == 1.0)
            if np.isfinite(tn) and tn ** 2 <= (1 - self.c * lam) * rnorm ** 2:
                return StepOutcome(True, trial, lam, r, lin)
            lam *= self.factor
        return StepOutcome(False, message=(
            f"line search failed at iteration {iteration}: no step down to {self.min_step:.1e} "
            f"reduces |r| = {rnorm:.3e}"))

    def describe(self) -> str:
        return "Armijo"


@dataclass(eq=False)
class TrustRegionDogleg(Globalization):
    """Powell's dogleg trust region on ½‖F‖², scaled as in MINPACK's ``hybrj`` (Moré et al.).

    Each iteration combines the Newton step δ (the sparse LU solve of :func:`newton_solve`) and
    the Cauchy step along the steepest descent −Jᵀ F (one sparse product; no dense condensing)
    into the dogleg step inside the trust region ‖D p‖ ≤ Δ, D the column norms of J (kept
    as the running maximum). A step is accepted when the actual decrease of ‖F‖² is at least
    ``accept`` times the decrease its linear model predicts; Δ shrinks after poor steps and
    grows after good ones. Near a root the Newton step lies inside the region and is taken in
    full, so the local convergence stays quadratic.

    Parameters
    ----------
    initial_radius : float
        Δ₀ as a multiple of ‖D δ₀‖ (the first scaled Newton step); 1 tries the full step first.
    accept : float
        Smallest ratio actual/predicted decrease accepted (0 ≤ accept < 0.25).
    min_radius : float
        Relative trust radius Δ/‖D w‖ below which the iteration gives up.
    max_trials : int
        Trial points per iteration before giving up.
    """

    initial_radius: float = 1.0
    accept: float = 1e-4
    min_radius: float = 1e-12
    max_trials: int = 30
    _radius: float = field(default=0.0, init=False, repr=False)
    _scale: np.ndarray | None = field(default=None, init=False, repr=False)

    def __post_init__(self) -> None:
        if not (np.isfinite(self.initial_radius) and self.initial_radius > 0):
            raise InputError(f"initial_radius: expected a positive number, got "
                             f"{self.initial_radius!r}")
        if not 0 <= self.accept < 0.25:
            raise InputError(f"accept: expected 0 <= accept < 0.25, got {self.accept!r}")
        if not 0 < self.min_radius < 1:
            raise InputError(f"min_radius: expected 0 < min_radius < 1, got {self.min_radius!r}")
        if isinstance(self.max_trials, bool) or not isinstance(self.max_trials, int) \
                or self.max_trials < 1:
            raise InputError(f"max_trials: expected a positive integer, got {self.max_trials!r}")

    def begin(self) -> TrustRegionDogleg:
        return TrustRegionDogleg(self.initial_radius, self.accept, self.min_radius,
                                 self.max_trials)

    def step(self, problem: NewtonProblem, w: np.ndarray, rnorm: float, delta: np.ndarray,
             iteration: int, *, linearization: Linearization | None = None) -> StepOutcome:
        if linearization is None:
            raise InputError("linearization: the trust region needs the Jacobian")
        with np.errstate(all="ignore"):  # trial points far out may overflow: rejected below
            return self._step(problem, w, rnorm, delta, iteration, linearization)

    def _step(self, problem: NewtonProblem, w: np.ndarray, rnorm: float, delta: np.ndarray,
              iteration: int, linearization: Linearization) -> StepOutcome:
        jac = linearization.jacobian
        r = linearization.residual
        jac = sp.csc_matrix(jac) if sp.issparse(jac) else np.asarray(jac)
        cols = (np.sqrt(np.asarray(jac.multiply(jac).sum(axis=0))).ravel() if sp.issparse(jac)
                else np.linalg.norm(jac, axis=0))
        cols = np.where(cols > 0, cols, 1.0)
        self._scale = cols if self._scale is None else np.maximum(self._scale, cols)
        d = self._scale
        newton_norm = float(np.linalg.norm(d * delta))
        if self._radius <= 0:
            self._radius = self.initial_radius * newton_norm
        g = jac.T @ r                       # gradient of ½‖F‖²
        gs = g / d                          # scaled gradient
        jg = jac @ (gs / d)
        gs2, jg2 = float(gs @ gs), float(jg @ jg)
        cauchy = -(gs2 / jg2) * (gs / d) if jg2 > 0 else np.zeros_like(delta)
        cauchy_norm = float(np.linalg.norm(d * cauchy))
        floor = self.min_radius * max(float(np.linalg.norm(d * w)), newton_norm, 1e-300)
        for _ in range(self.max_trials):
            p = self._dogleg(delta, newton_norm, cauchy, cauchy_norm, gs, d)
            pnorm = float(np.linalg.norm(d * p))
            trial = w + p
            full = pnorm >= newton_norm * (1 - 1e-12)
            # Only the full Newton step is evaluated with its Jacobian (usually accepted);
            # a shortened step is often rejected, and its residual alone decides.
            tn, rt, lin = _trial(problem, trial, full)
            predicted = rnorm ** 2 - float(np.linalg.norm(r + jac @ p)) ** 2
            ratio = (rnorm ** 2 - tn ** 2) / predicted if predicted > 0 else -1.0
            if np.isfinite(tn) and ratio > self.accept and tn < rnorm:
                if ratio < 0.25:
                    self._radius = 0.5 * pnorm
                elif ratio > 0.75 or full:
                    self._radius = max(self._radius, 2.0 * pnorm)
                return StepOutcome(True, trial, pnorm / max(newton_norm, 1e-300), rt, lin)
            self._radius = 0.25 * pnorm if np.isfinite(tn) else 0.1 * pnorm
            if self._radius < floor:
                break
        return StepOutcome(False, message=(
            f"trust region collapsed at iteration {iteration}: no step within radius "
            f"{self._radius:.1e} reduces |r| = {rnorm:.3e} (a local minimum of |r| that is "
            "not a root, or a very poor guess)"))

    def _dogleg(self, delta: np.ndarray, newton_norm: float, cauchy: np.ndarray,
                cauchy_norm: float, gs: np.ndarray, d: np.ndarray) -> np.ndarray:
        radius = self._radius
        if newton_norm <= radius:
            return delta
        if cauchy_norm >= radius or cauchy_norm == 0:
            gnorm = float(np.linalg.norm(gs))
            return -(radius / max(gnorm, 1e-300)) * (gs / d)
        # Point on the segment Cauchy -> Newton with ‖D p‖ = radius.
        a = d * cauchy
        b = d * (delta - cauchy)
        bb, ab, aa = float(b @ b), float(a @ b), float(a @ a)
        tau = (-ab + np.sqrt(max(ab * ab + bb * (radius ** 2 - aa), 0.0))) / max(bb, 1e-300)
        return cauchy + min(max(tau, 0.0), 1.0) * (delta - cauchy)

    def describe(self) -> str:
        return "dogleg"


@dataclass(frozen=True, eq=False)
class NewtonReport:
    """How a Newton iteration went.

    Attributes
    ----------
    x : ndarray (m,)
        The last iterate (the root if ``converged``).
    converged : bool
        ‖F(x)‖₂ ≤ ``tol``.
    message : str
        Why the iteration stopped.
    iterations : int
        Newton steps taken.
    residuals : list of float
        ‖F‖₂ before each iteration and after the last one.
    step_lengths : list of float
        Step length accepted in each iteration (1 = full Newton step).
    tol : float
        The tolerance.
    solve_time : float
        Wall-clock time of the iteration [s].
    linearization : Linearization or None
        The linearisation at ``x`` (None if the last point was not linearised; with
        ``convergence="step"`` the one before the last, negligible, step).
    """

    x: np.ndarray
    converged: bool
    message: str
    iterations: int
    residuals: list[float]
    step_lengths: list[float]
    tol: float
    solve_time: float = 0.0
    linearization: Linearization | None = field(default=None, repr=False)

    @property
    def residual_norm(self) -> float:
        """‖F(x)‖₂ at the last iterate."""
        return self.residuals[-1] if self.residuals else float("nan")

    def __repr__(self) -> str:
        status = "converged" if self.converged else "not converged"
        return (f"NewtonReport({status}, {self.iterations} iterations, "
                f"|r|={self.residual_norm:.2g}, {self.x.size} unknowns)")


class ReportedResult:
    """Mixin of results that carry a :class:`NewtonReport` as ``report``: its status fields."""

    report: NewtonReport

    @property
    def converged(self) -> bool:
        """Whether Newton's method met the tolerance."""
        return self.report.converged

    @property
    def message(self) -> str:
        """Why the iteration stopped."""
        return self.report.message

    @property
    def iterations(self) -> int:
        """Newton iterations taken."""
        return self.report.iterations

    @property
    def residuals(self) -> list[float]:
        """‖r‖₂ before each Newton iteration and after the last one."""
        return self.report.residuals

    @property
    def step_lengths(self) -> list[float]:
        """Step length accepted in each iteration (1 = full Newton step)."""
        return self.report.step_lengths

    @property
    def solve_time(self) -> float:
        """Wall-clock time of the solve [s]."""
        return self.report.solve_time


def check_newton_options(tol: float, max_iter: int) -> tuple[float, int]:
    """Validate the shared Newton options (bools are not numbers here).

    Parameters
    ----------
    tol : float
        Convergence tolerance on ‖F‖₂, positive.
    max_iter : int
        Iteration limit, a non-negative integer.
    """
    if isinstance(tol, bool) or not isinstance(tol, (int, float, np.floating, np.integer)) \
            or not (np.isfinite(tol) and tol > 0):
        raise InputError(f"tol: expected a positive number, got {tol!r}")
    if isinstance(max_iter, bool) or not isinstance(max_iter, (int, np.integer)) \
            or max_iter < 0:
        raise InputError(f"max_iter: expected a non-negative integer, got {max_iter!r}")
    return float(tol), int(max_iter)


def as_globalization(line_search: bool | str | Globalization, min_step: float | None = None
                     ) -> Globalization:
    """``line_search=`` of the solvers: ``"dogleg"`` (trust region), True or ``"armijo"``
    (Armijo line search), False (full steps) or a strategy object.

    Parameters
    ----------
    line_search : bool, str or Globalization
        The choice.
    min_step : float, optional
        Smallest Armijo step (default 2⁻¹²): an option of the Armijo search only. Given with
        ``"dogleg"``, False or a strategy object it raises :class:`InputError` naming both
        options rather than change or ignore the strategy asked for.
    """
    if isinstance(line_search, Globalization):
        if min_step is not None:
            raise InputError("min_step: give it to the Globalization object, not separately")
        return line_search
    if line_search is True or (isinstance(line_search, str) and line_search == "armijo"):
        return ArmijoLineSearch() if min_step is None else ArmijoLineSearch(min_step=min_step)
    if isinstance(line_search, str) and line_search == "dogleg":
        if min_step is not None:
            raise InputError(f"line_search='dogleg', min_step={min_step!r}: min_step is the "
                             "smallest step of the Armijo line search, not an option of the "
                             "dogleg trust region (the default); give line_search='armijo' "
                             "with it, or leave min_step out")
        return TrustRegionDogleg()
    if line_search is False:
        if min_step is not None:
            raise InputError(f"line_search=False, min_step={min_step!r}: min_step is the "
                             "smallest step of the Armijo line search, not used with full "
                             "Newton steps; give line_search='armijo' with it, or leave "
                             "min_step out")
        return FullStep()
    raise InputError(f"line_search: expected 'dogleg', 'armijo', True, False or a "
                     f"Globalization (e.g. ArmijoLineSearch()), got {line_search!r}")


def newton_options(tol: float, max_iter: int, line_search: bool | str | Globalization,
                   min_step: float | None) -> tuple[float, int, Globalization]:
    """The checked Newton options of the orbit solvers: ``(tol, max_iter, globalization)``.

    Parameters
    ----------
    tol : float
        Convergence tolerance on ‖F‖₂.
    max_iter : int
        Iteration limit.
    line_search : bool, str or Globalization
        See :func:`as_globalization`.
    min_step : float or None
        Smallest Armijo step (Armijo search only, see :func:`as_globalization`).
    """
    tol, max_iter = check_newton_options(tol, max_iter)
    return tol, max_iter, as_globalization(line_search, min_step)


#: The convergence tests of :func:`newton_solve`.
CONVERGENCE_TESTS = ("residual", "step")


def newton_solve(problem: NewtonProblem, w0: np.ndarray, *, tol: float = 1e-10,
                 max_iter: int = 50, globalization: Globalization | None = None,
                 callback: Callable[[int, float], None] | None = None,
                 convergence: str = "residual", start_tol: float | None = None
                 ) -> NewtonReport:
    """Solve F(w) = 0 by Newton's method from ``w0``.

    Parameters
    ----------
    problem : NewtonProblem
        The residual, its linearisation and the linear solver.
    w0 : ndarray (m,)
        Starting point.
    tol : float
        The tolerance of the convergence test (see ``convergence``).
    max_iter : int
        Maximum number of Newton steps.
    globalization : Globalization, optional
        Step acceptance; default :class:`ArmijoLineSearch`.
    callback : callable, optional
        ``callback(iteration, residual_norm)`` after each accepted step.
    convergence : {"residual", "step"}
        ``"residual"`` (default): converged when ‖F(w)‖₂ ≤ tol. ``"step"``: converged when
        the Newton step δ is small, ‖δ‖∞ ≤ tol·max(1, ‖w + δ‖∞) (a test in the units of the
        unknowns, as AUTO's on Δu); that step is taken without evaluating F there, so the
        report's ``linearization`` is the one δ was computed from, within the tolerance of
        ``x`` (one evaluation fewer per solve, for problems whose linearisation is costly).
    start_tol : float, optional
        The residual test on the start ``w0`` (default ``tol``): a smaller value makes a start
        that meets ``tol`` but not ``start_tol`` (an accurate prediction) take the Newton
        step that brings its residual to rounding level, as a start from further away gets.

    Returns
    -------
    NewtonReport
        Never raises for a failed iteration: check ``converged`` and ``message``.
    """
    if not isinstance(problem, NewtonProblem):
        raise InputError(f"problem: expected a NewtonProblem, got {type(problem).__name__}")
    tol, max_iter = check_newton_options(tol, max_iter)
    if convergence not in CONVERGENCE_TESTS:
        raise InputError(f"convergence: expected one of {CONVERGENCE_TESTS}, got "
                         f"{convergence!r}")
    on_step = convergence == "step"
    strategy = globalization if globalization is not None else ArmijoLineSearch()
    if not isinstance(strategy, Globalization):
        raise InputError(f"globalization: expected a Globalization, got "
                         f"{type(strategy).__name__}")
    strategy = strategy.begin()
    started = time.perf_counter()
    w = np.array(w0, dtype=float).ravel()
    residuals: list[float] = []
    steps: list[float] = []
    message = f"maximum number of iterations ({max_iter}) reached"
    converged = False
    it = 0
    with np.errstate(all="ignore"):
        lin: Linearization | None = problem.linearize(w)
    while True:
        r = lin.residual
        rnorm = float(np.linalg.norm(r))
        residuals.append(rnorm)
        if not np.isfinite(rnorm):
            message = f"non-finite {problem.residual_name} at iteration {it}"
            break
        if not on_step and rnorm <= (tol if it or start_tol is None else start_tol):
            converged = True
            message = f"converged: |r| = {rnorm:.3e} <= tol = {tol:.1e}"
            break
        if it >= max_iter:
            break
        try:
            delta = problem.solve(lin.jacobian, -r)
        except SingularJacobianError as exc:
            message = f"singular Newton matrix at iteration {it}: {exc}"
            break
        if not np.all(np.isfinite(delta)):
            message = (f"singular Newton matrix at iteration {it} (a multiplier equal to 1 "
                       "for a forced system, or a degenerate phase condition)")
            break
        if on_step:
            trial = w + delta
            size, scale = float(np.max(np.abs(delta))), max(1.0, float(np.max(np.abs(trial))))
            if size <= tol * scale:
                w, it, converged = trial, it + 1, True
                steps.append(1.0)
                message = (f"converged: step |dw| = {size:.3e} <= tol·max(1, |w|) = "
                           f"{tol * scale:.1e}")
                break
        out = strategy.step(problem, w, rnorm, delta, it, linearization=lin)
        if not out.accepted:
            message = out.message
            break
        w = out.w
        steps.append(out.step_length)
        it += 1
        raise_if_interrupted()  # a signal CasADi swallowed while the step was built
        if out.linearization is not None:
            lin = out.linearization
        else:
            with np.errstate(all="ignore"):
                lin = problem.linearize(w)
        if callback is not None:
            callback(it, float(np.linalg.norm(lin.residual)))
    return NewtonReport(x=w, converged=converged, message=message, iterations=it,
                        residuals=residuals, step_lengths=steps, tol=tol,
                        solve_time=time.perf_counter() - started, linearization=lin)
