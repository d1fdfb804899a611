"""The orbit protocol: what every periodic orbit offers, whatever discretisation found it.

:class:`Orbit` is the abstract base of :class:`~orni_casadi.orbits.PeriodicOrbit` (multiple
shooting) and :class:`~orni_casadi.orbits.CollocationOrbit` (collocation), in the spirit of
scipy's ``OdeSolver`` / ``DenseOutput``: the shared fields and methods live here once, a
discretisation implements :meth:`Orbit.state_at`, :meth:`Orbit._trajectory_impl` (not used
for a shooting orbit on its own grid, sampled from its segment flow) and the solve behind
:meth:`Orbit.shooting_view`, :meth:`Orbit._solve_shooting` (both discretisations hand it to
:func:`~orni_casadi.orbits.shooting.shooting_view_of`; the protocol itself imports no
solver). Every consumer (``floquet``, ``linearize_periodic``,
``export_c``, ``simulate_periodic_feedback``, the optimisation problems, the application
analyses) takes any :class:`Orbit`; :func:`as_orbit` checks the argument and raises
:class:`~orni_casadi.errors.InputError` for anything else.

Consumers that need segment-wise sensitivities of an integrator (linearisation, export,
closed-loop simulation) work on the orbit's *shooting view*: the orbit itself for a shooting
orbit on the wanted grid, otherwise one multiple-shooting Newton solve started on the orbit
(on the default ``Shooting()`` grid of 20 segments unless told otherwise).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np

from ..discretization import Shooting
from ..errors import ConvergenceError, GuessDivergedError, InputError
from ..system import PeriodicSystem
from .newton import NewtonReport, ReportedResult

if TYPE_CHECKING:
    from ..integrators import SegmentMap

__all__ = ["ERROR_THRESHOLD", "ErrorEstimate", "GuessDivergedError", "Orbit", "as_orbit",
           "check_error_threshold", "check_initial_state", "check_period",
           "check_system", "evaluate_along", "monodromy_from_factors"]


def monodromy_from_factors(factors: np.ndarray, node: int = 0) -> np.ndarray:
    """Φ_{node-1} ⋯ Φ_0 Φ_{N-1} ⋯ Φ_node: the monodromy matrix seen from a node.

    Parameters
    ----------
    factors : ndarray (N, n, n)
        The segment (or element) transition matrices Φ_k.
    node : int
        The node the product starts at, 0 <= node < N.
    """
    n_seg = factors.shape[0]
    if isinstance(node, bool) or not isinstance(node, (int, np.integer)) \
            or not 0 <= node < n_seg:
        raise InputError(f"node: expected an integer 0 <= node < {n_seg}, got {node!r}")
    m = np.eye(factors.shape[1])
    for k in list(range(node, n_seg)) + list(range(node)):
        m = factors[k] @ m
    return m


def evaluate_along(expr_fn: ca.Function, t: np.ndarray, x: np.ndarray, p: np.ndarray
                   ) -> np.ndarray:
    """``expr_fn(t, x, p) -> y1, y2, …`` at all samples in one mapped call.

    Parameters
    ----------
    expr_fn : casadi.Function
        A Function of (t, x, p).
    t : ndarray (M,)
        Sample times.
    x : ndarray (M, n)
        States at the sample times.
    p : ndarray (n_p,)
        Parameter values.

    Returns
    -------
    ndarray (M, ny)
        The outputs' entries side by side.
    """
    out = expr_fn.map(t.size)(t[None, :], x.T, p)
    outs = out if isinstance(out, (tuple, list)) else [out]
    return np.vstack([np.asarray(o) for o in outs]).T


def _positive_samples(samples: Any) -> int:
    if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) or samples < 1:
        raise InputError(f"samples: expected a positive integer, got {samples!r}")
    return int(samples)


#: Default largest accepted estimated error of an orbit (0.1 %), relative to its scale (the
#: period for the period, max(1, max|x|) for the states): above it a solved orbit is reported
#: as not converged (its discrete equations hold, but the grid is far too coarse).
ERROR_THRESHOLD = 1e-3


@dataclass(frozen=True)
class ErrorEstimate:
    """Estimated discretisation error of an orbit (against the exact periodic solution).

    Attributes
    ----------
    period : float
        Estimated error of the period (units of time; 0 for a forced system).
    states : float
        Estimated largest error of the node states (units of the states, max norm).
    scale : float
        State scale max(1, max|x|) the relative error refers to.
    relative : float
        max(states / scale, period / T).
    method : str
        How it was estimated (e.g. ``step doubling rk8×8 vs ×16``).
    threshold : float
        The largest accepted ``relative`` error of the solve (inf: not checked).
    multipliers : float
        Estimated largest error of the Floquet multipliers (NaN: not estimated).
    target_ratio : float
        The largest estimated error divided by its accuracy target (``rtol``/``atol`` of an
        adaptive collocation mesh): ≤ 1 when the target is met; NaN when the solve had none.
    """

    period: float
    states: float
    scale: float
    relative: float
    method: str
    threshold: float = ERROR_THRESHOLD
    multipliers: float = float("nan")
    target_ratio: float = float("nan")

    @property
    def acceptable(self) -> bool:
        """Whether ``relative`` is within ``threshold`` (and finite)."""
        return bool(np.isfinite(self.relative) and self.relative <= self.threshold)

    @property
    def meets_target(self) -> bool:
        """Whether the accuracy target was met (False when there was none)."""
        return bool(self.target_ratio <= 1.0)

    def __repr__(self) -> str:
        mu = "" if np.isnan(self.multipliers) else f", multipliers {self.multipliers:.1e}"
        return (f"ErrorEstimate(relative {self.relative:.1e}, period {self.period:.1e}, "
                f"states {self.states:.1e}{mu}, {self.method})")


def check_error_threshold(value: Any) -> float:
    """Validate ``error_threshold=`` of the orbit solvers (None: the default; inf: no check).

    Parameters
    ----------
    value : float or None
        Largest accepted relative error estimate, positive.
    """
    if value is None:
        return ERROR_THRESHOLD
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) \
            or not value > 0:
        raise InputError(f"error_threshold: expected a positive number (inf: no check), got "
                         f"{value!r}")
    return float(value)


@dataclass(frozen=True, eq=False, kw_only=True)
class Orbit(ReportedResult, ABC):
    """A periodic orbit x*(t) = x*(t + T) of a :class:`~orni_casadi.PeriodicSystem`.

    Attributes
    ----------
    system : PeriodicSystem
        The system the orbit belongs to.
    x0 : ndarray (n,)
        State at ``t0`` (the first node).
    period : float
        T (the forcing period of a forced system, the solved one of an autonomous system).
    nodes : ndarray (N, n)
        States at the segment or element boundaries ``times[:-1]``.
    times : ndarray (N + 1,)
        Boundary times t_0 … t_N = t_0 + T.
    segment_matrices : ndarray (N, n, n)
        Transition matrices Φ_k = ∂x_{k+1}/∂x_k of the discretisation (the Floquet factors).
    monodromy : ndarray (n, n)
        Φ_{N-1} ⋯ Φ_0, the Jacobian of the period map at ``x0``.
    report : NewtonReport
        How the Newton iteration went (``converged``, ``message``, ``iterations``,
        ``residuals``, ``step_lengths`` are read from it).
    tol : float
        Newton tolerance on ‖r‖₂.
    p_values : ndarray (n_p,)
        Parameter values the orbit was solved at.
    error_estimate : ErrorEstimate or None
        Estimated discretisation error of the period and the states (None when not estimated,
        e.g. for a failed solve).
    """

    system: PeriodicSystem
    x0: np.ndarray
    period: float
    nodes: np.ndarray
    times: np.ndarray
    segment_matrices: np.ndarray
    monodromy: np.ndarray
    report: NewtonReport = field(repr=False)
    tol: float
    p_values: np.ndarray
    error_estimate: ErrorEstimate | None = None
    _views: dict = field(default_factory=dict, init=False, repr=False, compare=False)
    _trajectories: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    # ------------------------------------------------------------------ shared fields
    @property
    def segments(self) -> int:
        """Number of segments or elements N (factors of the monodromy matrix)."""
        return self.nodes.shape[0]

    @property
    def t0(self) -> float:
        """Start time of the first node."""
        return float(self.times[0])

    # ------------------------------------------------------------------ shared methods
    def monodromy_at(self, node: int) -> np.ndarray:
        """The monodromy matrix seen from node ``node`` (cyclic reordering of the factors).

        Parameters
        ----------
        node : int
            Boundary index, 0 <= node < N.
        """
        return monodromy_from_factors(self.segment_matrices, node)

    @abstractmethod
    def state_at(self, t: float | Sequence[float] | np.ndarray) -> np.ndarray:
        """States at arbitrary times (taken modulo the period): (n,) for a scalar, else (M, n).

        Parameters
        ----------
        t : float or array of float
            Times in the units of the system's time.
        """

    @abstractmethod
    def _trajectory_impl(self, samples: int) -> tuple[np.ndarray, np.ndarray]:
        """Times and states with ``samples`` points per segment/element (validated)."""

    def trajectory(self, samples: int = 10) -> tuple[np.ndarray, np.ndarray]:
        """Times (M,) and states (M, n) along one period, including both end points.

        Parameters
        ----------
        samples : int
            Samples per segment (shooting) or element (collocation); M = N·samples + 1.

        Notes
        -----
        Computed once per ``samples`` and orbit (an orbit does not change); each call returns
        copies. A shooting orbit on its own grid is sampled at the states its segment flow
        visits (:meth:`~orni_casadi.integrators.SegmentMap.flow_samples`, one mapped call
        costing about one period of the flow); other orbits by their discretisation.
        """
        samples = _positive_samples(samples)
        if samples not in self._trajectories:
            self._trajectories[samples] = (
                self._flow_trajectory(samples) if self._own_shooting() is not None
                else self._trajectory_impl(samples))
        t, x = self._trajectories[samples]
        return t.copy(), x.copy()

    def _flow_trajectory(self, samples: int) -> tuple[np.ndarray, np.ndarray]:
        """Times and states at ``samples`` points per segment from the flow of the orbit's
        own segment map: the node, then the states at t_k + j h / samples, j = 1 … samples − 1
        of each segment, and the last segment's end."""
        n_seg = self.segments
        h = self.period / n_seg
        xs = np.asarray(self.segment_map.mapped_samples(samples, n_seg)(
            self.nodes.T, self.times[:-1][None, :], h, self.p_values))
        ends = xs.T.reshape(n_seg, samples, -1)
        states = np.concatenate([self.nodes[:, None, :], ends[:, :-1, :]], axis=1)
        states = np.vstack([states.reshape(n_seg * samples, -1), ends[-1, -1]])
        t = (self.times[:-1, None] + h * np.arange(samples)[None, :] / samples).ravel()
        return np.append(t, self.times[-1]), states

    def sample(self, expr_fn: ca.Function, samples: int = 10) -> tuple[np.ndarray, np.ndarray]:
        """Evaluate a Function ``(t, x, p) -> y1, y2, …`` along the orbit (one mapped call).

        Parameters
        ----------
        expr_fn : casadi.Function
            Function of (t, x, p) (e.g. an output of the model).
        samples : int
            Samples per segment or element, as in :meth:`trajectory`.

        Returns
        -------
        t : ndarray (M,)
        values : ndarray (M, ny)
            The outputs' entries side by side.
        """
        if not isinstance(expr_fn, ca.Function):
            raise InputError(f"expr_fn: expected a casadi.Function of (t, x, p), got "
                             f"{type(expr_fn).__name__}")
        t, x = self.trajectory(samples)
        return t, evaluate_along(expr_fn, t, x, self.p_values)

    def raise_if_failed(self) -> Orbit:
        """Return ``self`` if converged, otherwise raise :class:`ConvergenceError`."""
        if not self.converged:
            raise ConvergenceError(f"periodic orbit not found: {self.message}", self)
        return self

    # ------------------------------------------------------------------ shooting view
    @property
    def segment_map(self) -> SegmentMap:
        """The segment integrator of the orbit's shooting view (its own for shooting)."""
        return self.shooting_view().segment_map

    def shooting_view(self, discretization: Shooting | None = None) -> Orbit:
        """The orbit as a multiple-shooting orbit on a given grid (cached per grid).

        Parameters
        ----------
        discretization : Shooting, optional
            The grid and integrator; default the orbit's own grid for a shooting orbit and
            ``Shooting()`` (20 segments, rk8) otherwise.

        Returns
        -------
        PeriodicOrbit
            ``self`` for a shooting orbit on the same grid; otherwise one multiple-shooting
            Newton solve started on this orbit (check its ``converged``). Weakness: that orbit
            is the one of the shooting discretisation, differing from this one by both
            discretisation errors.
        """
        disc = self._default_shooting() if discretization is None else discretization
        if not isinstance(disc, Shooting):
            raise InputError(f"discretization: expected a Shooting(...) grid, got {disc!r}")
        own = self._own_shooting()
        if own is not None and (own.segments, own.integrator, own.steps_per_segment) == (
                disc.segments, disc.integrator, disc.steps_per_segment):
            return self  # type: ignore[return-value]
        if disc not in self._views:
            self._views[disc] = self._solve_shooting(disc)
        return self._views[disc]

    def _own_shooting(self) -> Shooting | None:
        """The orbit's own shooting grid (None for other discretisations)."""
        return None

    def _default_shooting(self) -> Shooting:
        return self._own_shooting() or Shooting()

    def _solve_shooting(self, disc: Shooting, **options: Any) -> Orbit:
        """One multiple-shooting solve on ``disc`` started at this orbit's states (a
        :class:`~orni_casadi.orbits.PeriodicOrbit`, see
        :func:`~orni_casadi.orbits.shooting.shooting_view_of`), so that this protocol needs
        no solver below it. Not abstract: an orbit class written before this hook still
        instantiates, and only its shooting views need it."""
        raise NotImplementedError(f"{type(self).__name__}: no multiple-shooting view (define "
                                  "_solve_shooting, e.g. with orbits.shooting.shooting_view_of)")

    # ------------------------------------------------------------------ display
    @abstractmethod
    def describe_discretization(self) -> str:
        """Short text of the discretisation, e.g. ``20 segments rk8×8``."""

    def __repr__(self) -> str:
        status = "converged" if self.converged else "NOT converged"
        r = self.residuals[-1] if self.residuals else float("nan")
        return (f"{type(self).__name__}({status}, T={self.period:.6g}, "
                f"{self.describe_discretization()}, |r|={r:.2g}, {self.iterations} iterations)")


def as_orbit(value: Any, name: str = "orbit", *, converged: bool = False) -> Orbit:
    """Check that ``value`` implements the orbit protocol.

    Parameters
    ----------
    value : object
        The argument to check.
    name : str
        Argument name for the error message.
    converged : bool
        Also require a converged orbit.
    """
    if not isinstance(value, Orbit):
        raise InputError(f"{name}: expected a periodic orbit (PeriodicOrbit, CollocationOrbit "
                         f"or another orni_casadi.orbits.Orbit), got {type(value).__name__}")
    if converged and not value.converged:
        raise InputError(f"{name}: not converged ({value.message}); use a converged orbit")
    return value


# --------------------------------------------------------------------------- shared checks
def check_system(system: Any) -> PeriodicSystem:
    """Check the ``system`` argument of a solver.

    Parameters
    ----------
    system : object
        Must be a :class:`~orni_casadi.PeriodicSystem`.
    """
    if not isinstance(system, PeriodicSystem):
        raise InputError(f"system: expected a PeriodicSystem, got {type(system).__name__}")
    return system


def check_period(system: PeriodicSystem, period: float | None) -> float:
    """The period to use: the guess for an autonomous system (required, positive), the
    forcing period for a forced one (a given value must equal it).

    Parameters
    ----------
    system : PeriodicSystem
        The system.
    period : float or None
        The caller's ``period=`` argument.
    """
    if period is not None:
        if isinstance(period, bool):
            raise InputError(f"period: expected a positive number, got {period!r}")
        try:
            period = float(period)
        except (TypeError, ValueError) as exc:
            raise InputError(f"period: expected a positive number, got {period!r}") from exc
    if system.autonomous:
        if period is None:
            raise InputError("period: the system is autonomous; give a guess of the period")
        if not np.isfinite(period) or period <= 0:
            raise InputError(f"period: expected a positive finite guess, got {period}")
        return period
    if period is not None and not np.isclose(period, system.period, rtol=1e-12):
        raise InputError(f"period: the system is forced with period {system.period}; got {period}")
    return float(system.period)


def check_initial_state(system: PeriodicSystem, x0: Any, nodes: int | None = None,
                        name: str = "x0") -> np.ndarray:
    """A numeric initial guess: a state (n,), or (with ``nodes``) an (nodes, n) array.

    Parameters
    ----------
    system : PeriodicSystem
        Gives the state dimension n.
    x0 : array_like
        The guess.
    nodes : int, optional
        Number of node states accepted as an (nodes, n) array (None: a state only).
    name : str
        Argument name for messages.
    """
    n = system.n_x
    shapes = f"({n},)" + (f" or ({nodes}, {n})" if nodes is not None else "")
    if x0 is None or isinstance(x0, (str, bytes)):
        raise InputError(f"{name}: expected a state of shape {shapes}, got {x0!r}")
    try:
        arr = np.asarray(x0, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name}: expected numbers of shape {shapes}, got {x0!r}") from exc
    if arr.ndim == 1:
        return system.check_state(arr, name)
    if nodes is None or arr.ndim != 2:
        raise InputError(f"{name}: expected shape {shapes}, got {arr.shape}")
    if arr.shape != (nodes, n):
        raise InputError(f"{name}: expected shape {shapes}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{name}: non-finite entries in the node guesses")
    return arr
