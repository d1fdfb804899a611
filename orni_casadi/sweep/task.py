"""What a sweep computes at each point: a picklable task, and the solver it builds on a worker.

A *task* is a small, picklable description (a factory name and its arguments, or a problem
file's text, plus what to compute). Each worker process calls :meth:`SweepTask.build` once
and keeps the returned :class:`PointSolver` for all its points, so the CasADi Functions are
built (or loaded from the compiled-code cache) once per process; no CasADi object is ever
pickled.

:class:`OrbitTask` is the generic task: a :class:`~orni_casadi.PeriodicSystem` from a factory
``"module:function"``, a periodic orbit by the given discretisation at each point, its Floquet
multipliers and the cycle means of chosen states.
"""

from __future__ import annotations

import hashlib
import importlib
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np

from ..discretization import Shooting
from ..errors import InputError

__all__ = ["OrbitTask", "PointSolver", "SweepTask", "TaskInfo", "failed_row", "orbit_row",
           "resolve", "sorted_multipliers"]


@dataclass(frozen=True)
class TaskInfo:
    """What the client needs to know of a task without building it.

    Attributes
    ----------
    parameters : tuple of str
        Names a grid may sweep.
    nominal : mapping name -> float
        The task's own values (lines of a grid start nearest them).
    state_names : tuple of str
        The states (columns ``x0_<name>``).
    means : tuple of str
        The columns of the requested cycle means (numbers, NaN for a failed point).
    text : tuple of str
        Those of ``means`` that hold text (empty for a failed point), e.g. reasons.
    """

    parameters: tuple[str, ...]
    nominal: Mapping[str, float]
    state_names: tuple[str, ...]
    means: tuple[str, ...]
    text: tuple[str, ...] = ()


@runtime_checkable
class PointSolver(Protocol):
    """Built once per worker process by :meth:`SweepTask.build`; solves one point at a time."""

    def solve(self, values: Mapping[str, float], warm: Any | None) -> tuple[dict, Any | None]:
        """The row of one point and the warm start it offers to its neighbour.

        Parameters
        ----------
        values : mapping name -> float
            The point's parameter values (SI).
        warm : object or None
            What the previous point of the batch offered (None: cold start).

        Returns
        -------
        row : dict
            ``converged``, ``message``, ``iterations``, ``period``, ``x0_<state>``, the
            multipliers, ``spectral_radius``, ``stable`` and the means.
        warm : object or None
            The warm start for the next point (None: it starts cold).
        """


@runtime_checkable
class SweepTask(Protocol):
    """A picklable description of what to compute at each point of a sweep."""

    def fingerprint(self) -> str:
        """A stable identifier of everything that changes the results (checkpoints, caches)."""

    def info(self) -> TaskInfo:
        """Parameters, nominal values, state names and means, cheaply, on the client."""

    def build(self) -> PointSolver:
        """The point solver (called once per worker process)."""


def resolve(ref: str, what: str = "factory") -> Any:
    """The object named by ``"package.module:attribute"``.

    Parameters
    ----------
    ref : str
        Module and attribute, separated by a colon.
    what : str
        The argument's name for error messages.

    Returns
    -------
    object
    """
    if not isinstance(ref, str) or ref.count(":") != 1:
        raise InputError(f"{what}: expected 'package.module:function', got {ref!r}")
    mod, attr = ref.split(":")
    try:
        obj = getattr(importlib.import_module(mod), attr)
    except (ImportError, AttributeError) as exc:
        raise InputError(f"{what}: cannot import {ref!r} ({exc})") from exc
    return obj


def sorted_multipliers(mu: np.ndarray) -> np.ndarray:
    """Floquet multipliers in the order of a row's ``mu<k>`` columns.

    Parameters
    ----------
    mu : array-like of complex
        The multipliers.

    Returns
    -------
    ndarray of complex
        Largest modulus first; a conjugate pair with the positive imaginary part first.
    """
    mu = np.asarray(mu, dtype=complex)
    return mu[np.lexsort((-np.angle(mu), -np.abs(mu)))]


def multiplier_columns(n: int) -> list[str]:
    """``mu1_re, mu1_im, …``: the multiplier columns of an n-state system.

    Parameters
    ----------
    n : int
        Number of states.

    Returns
    -------
    list of str
    """
    return [f"mu{k}_{part}" for k in range(1, n + 1) for part in ("re", "im")]


def orbit_row(orbit: Any, fl: Any, state_names: Sequence[str]) -> dict:
    """The generic columns of a point's row from a converged orbit and its Floquet result.

    Parameters
    ----------
    orbit : Orbit
        The periodic orbit (converged).
    fl : FloquetResult
        Its multipliers.
    state_names : sequence of str
        Names of the states.

    Returns
    -------
    dict
        ``converged``, ``message``, ``iterations``, ``period``, ``x0_<state>``,
        ``mu<k>_re``/``mu<k>_im`` (largest modulus first), ``spectral_radius``, ``stable``.
    """
    row: dict[str, Any] = {"converged": bool(orbit.converged), "message": str(orbit.message),
                           "iterations": int(orbit.iterations), "period": float(orbit.period)}
    for name, v in zip(state_names, np.asarray(orbit.x0, dtype=float), strict=True):
        row[f"x0_{name}"] = float(v)
    mu = sorted_multipliers(fl.multipliers)
    for k, m in enumerate(mu, start=1):
        row[f"mu{k}_re"], row[f"mu{k}_im"] = float(m.real), float(m.imag)
    row["spectral_radius"] = float(fl.spectral_radius)
    row["stable"] = bool(fl.stable)
    return row


def failed_row(message: str, state_names: Sequence[str], means: Sequence[str], *,
               iterations: int = 0, period: float = math.nan) -> dict:
    """The row of a point without an orbit: NaN numbers, ``converged=False`` and the message.

    Parameters
    ----------
    message : str
        Why the point failed.
    state_names : sequence of str
        Names of the states.
    means : sequence of str
        The mean columns.
    iterations : int
        Newton iterations taken.
    period : float
        The period of the point's system.

    Returns
    -------
    dict
    """
    row: dict[str, Any] = {"converged": False, "message": str(message),
                           "iterations": int(iterations), "period": float(period)}
    for name in state_names:
        row[f"x0_{name}"] = math.nan
    for c in multiplier_columns(len(state_names)):
        row[c] = math.nan
    row["spectral_radius"] = math.nan
    row["stable"] = False
    for m in means:
        row[m] = math.nan
    return row


def digest(*parts: Any) -> str:
    """A task fingerprint: the SHA-256 of the ``repr`` of its parts.

    Shared by the tasks of this package (and usable by others) so that every fingerprint is
    made the same way.

    Parameters
    ----------
    *parts
        Values whose ``repr`` is stable across processes and runs (strings, numbers, tuples,
        sorted items, frozen dataclasses of those).

    Returns
    -------
    str
        64 hex digits.
    """
    return hashlib.sha256(repr(parts).encode()).hexdigest()


@dataclass(frozen=True)
class OrbitTask:
    """Generic sweep task: the periodic orbit and Floquet multipliers of a factory's system.

    Parameters
    ----------
    factory : str
        ``"package.module:function"`` returning a :class:`~orni_casadi.PeriodicSystem` (called
        with ``**kwargs`` once per worker process).
    x0 : sequence of float
        The cold-start guess of the state at t0.
    kwargs : mapping, optional
        Keyword arguments of the factory (picklable values).
    discretization : Shooting
        The transcription of every orbit.
    tol : float
        Newton tolerance.
    max_iter : int
        Most Newton iterations.
    means : sequence of str
        States whose cycle mean is recorded (column ``mean_<state>``).

    Notes
    -----
    Grid names are parameter names of the system; the name ``period`` sets the period.
    """

    factory: str
    x0: tuple[float, ...]
    kwargs: Mapping[str, Any] = field(default_factory=dict)
    discretization: Shooting = field(default_factory=Shooting)
    tol: float = 1e-10
    max_iter: int = 50
    means: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "x0", tuple(float(v) for v in self.x0))
        object.__setattr__(self, "means", tuple(self.means))
        object.__setattr__(self, "kwargs", dict(self.kwargs))

    def _system(self) -> Any:
        system = resolve(self.factory)(**self.kwargs)
        bad = [m for m in self.means if m not in system.state_names]
        if bad:
            raise InputError(f"means: {bad} are not states of the system "
                             f"{list(system.state_names)}")
        return system

    def fingerprint(self) -> str:
        """SHA-256 of the task's fields.

        Returns
        -------
        str
        """
        return digest(f"{type(self).__module__}.{type(self).__qualname__}", self.factory,
                       sorted(self.kwargs.items()), self.x0,
                       self.discretization, self.tol, self.max_iter, self.means)

    def info(self) -> TaskInfo:
        """Parameters, nominal values, states and mean columns (builds the system's symbols).

        Returns
        -------
        TaskInfo
        """
        system = self._system()
        nominal = dict(zip(system.param_names, map(float, system.p_values), strict=True))
        if system.period is not None:
            nominal["period"] = float(system.period)
        return TaskInfo(parameters=tuple(system.param_names) + ("period",), nominal=nominal,
                        state_names=tuple(system.state_names),
                        means=tuple(f"mean_{m}" for m in self.means))

    def build(self) -> OrbitSolver:
        """The point solver of this task.

        Returns
        -------
        OrbitSolver
        """
        return OrbitSolver(self, self._system())

    def __repr__(self) -> str:
        return f"OrbitTask({self.factory}, {self.discretization!r})"


class OrbitSolver:
    """The worker-side solver of an :class:`OrbitTask` (one system, Functions shared).

    Parameters
    ----------
    task : OrbitTask
        The task.
    system : PeriodicSystem
        Its system at the nominal values.
    """

    def __init__(self, task: OrbitTask, system: Any) -> None:
        self.task = task
        self.system = system
        self.state_names = tuple(system.state_names)
        self.mean_columns = tuple(f"mean_{m}" for m in task.means)

    def system_at(self, values: Mapping[str, float]) -> Any:
        """The system with the point's values (the period under the name ``period``).

        Parameters
        ----------
        values : mapping name -> float
            The point's values.

        Returns
        -------
        PeriodicSystem
        """
        vals = dict(values)
        period = vals.pop("period", None)
        system = self.system.with_params(**vals) if vals else self.system
        if period is not None:
            system = system.replace(period=float(period))
        return system

    def solve(self, values: Mapping[str, float], warm: Any | None) -> tuple[dict, Any | None]:
        """Orbit, multipliers and means at one point, from ``warm`` (node states) or cold.

        Parameters
        ----------
        values : mapping name -> float
            The point's values.
        warm : ndarray (N, n) or None
            Node states of the neighbour's orbit.

        Returns
        -------
        row : dict
            See :class:`PointSolver`.
        warm : ndarray or None
            This orbit's node states (None if it did not converge).
        """
        from ..orbits import find_periodic_orbit
        from ..stability import floquet

        system = self.system_at(values)
        start = self.task.x0 if warm is None else warm
        orbit = find_periodic_orbit(system, start, discretization=self.task.discretization,
                                    tol=self.task.tol, max_iter=self.task.max_iter)
        if not orbit.converged:
            return failed_row(orbit.message, self.state_names, self.mean_columns,
                              iterations=orbit.iterations, period=orbit.period), None
        row = orbit_row(orbit, floquet(orbit), self.state_names)
        if self.task.means:
            t, xs = orbit.trajectory(8)
            for m in self.task.means:
                j = self.state_names.index(m)
                row[f"mean_{m}"] = float(np.trapezoid(xs[:, j], t) / orbit.period)
        return row, np.array(orbit.nodes)
