"""Results of continuation: :class:`Branch` (points along a curve) and :class:`Bifurcation`."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import InputError
from ..system import PeriodicSystem
from .core import ShootingFamily

__all__ = ["KINDS", "Bifurcation", "Branch"]


def _finite_or_none(values) -> list:
    """A list of floats with non-finite entries as None (strict JSON has no NaN)."""
    return [float(v) if np.isfinite(v) else None for v in np.ravel(values)]

#: The special points detected along branches of periodic orbits (and, for equilibria, the
#: fold "LP" and Hopf "H").
KINDS = ("LPC", "PD", "NS", "BP", "LP", "H")


@dataclass(frozen=True, eq=False, repr=False)
class Bifurcation:
    """A located special point of a branch.

    Attributes
    ----------
    kind : str
        ``"LPC"`` (fold of cycles), ``"PD"`` (period doubling), ``"NS"`` (Neimark–Sacker),
        ``"BP"`` (branch point); for equilibria ``"LP"`` (fold) and ``"H"`` (Hopf).
    value : float or tuple of float
        Parameter value at the point (a pair on a two-parameter curve).
    period : float
        Period of the orbit at the point (for a Hopf point 2π/ω) [time units of the system].
    multipliers : ndarray of complex (n,)
        Floquet multipliers at the point (eigenvalues of the Jacobian for equilibria).
    orbit : Orbit or None
        The orbit at the point (None for equilibria).
    index : int
        The point is between ``branch.values[index]`` and ``branch.values[index + 1]``.
    parameter : str or tuple of str
        The continuation parameter(s).
    angle : float or None
        For NS: the argument of the critical multiplier e^{±iθ} [rad]; for H: ω [rad/time].
    test_value : float
        The test function at the located point (≈ 0).
    state : ndarray or None
        Equilibria: the state at the point.
    family : ShootingFamily or None
        Points located by :func:`~orni_casadi.continuation.continue_orbit`: the family of
        shooting equations (system, parameter, grid) of the branch, from which
        :func:`~orni_casadi.continuation.switch_branch` starts the period-doubled one; None
        otherwise.
    system : PeriodicSystem or None
        Points of equilibria (LP, H): the system whose equilibria were continued (at the
        branch's start values), from which :func:`~orni_casadi.continuation.orbit_from_hopf`
        starts the cycle; None otherwise.
    """

    kind: str
    value: float | tuple[float, float]
    period: float
    multipliers: np.ndarray
    orbit: Any
    index: int
    parameter: str | tuple[str, str]
    angle: float | None = None
    test_value: float = 0.0
    state: np.ndarray | None = None
    family: ShootingFamily | None = field(default=None, repr=False)
    system: PeriodicSystem | None = field(default=None, repr=False)

    def __repr__(self) -> str:
        val = (f"{self.value:.10g}" if np.isscalar(self.value)
               else "(" + ", ".join(f"{v:.8g}" for v in self.value) + ")")
        extra = f", angle={self.angle:.6g}" if self.angle is not None else ""
        return (f"Bifurcation({self.kind} at {self.parameter}={val}, "
                f"period={self.period:.6g}{extra})")

    def to_dict(self) -> dict:
        """Plain (JSON-ready) fields: kind, parameter, value, period, multipliers (re, im)."""
        mu = np.asarray(self.multipliers, dtype=complex)
        val = self.value if np.isscalar(self.value) else list(self.value)
        return {"kind": self.kind, "parameter": self.parameter if isinstance(
                    self.parameter, str) else list(self.parameter),
                "value": float(val) if np.isscalar(val) else [float(v) for v in val],
                "period": _finite_or_none([self.period])[0], "index": int(self.index),
                "angle": None if self.angle is None else float(self.angle),
                "multipliers_re": mu.real.tolist(), "multipliers_im": mu.imag.tolist()}


@dataclass(frozen=True, eq=False, repr=False)
class Branch:
    """A branch of periodic orbits (or equilibria, or a curve of special points).

    Attributes
    ----------
    parameter : str or tuple of str
        The continuation parameter(s).
    values : ndarray (M,) or (M, 2)
        Parameter values in branch (arclength) order; columns in the order of ``parameter``
        for a two-parameter curve.
    orbits : list of Orbit
        The orbits (empty for equilibria).
    periods : ndarray (M,)
        The period at each point.
    multipliers : ndarray of complex (M, n)
        Floquet multipliers at each point (eigenvalues of the Jacobian for equilibria).
    stable : ndarray of bool (M,)
        Stability of each point.
    bifurcations : list of Bifurcation
        The located special points, in branch order.
    status : str
        ``"completed"`` (max_steps), ``"bound"``, ``"target"``, ``"closed"`` or ``"failed"``.
    message : str
        Why the continuation stopped (where and why for a failure).
    iterations : ndarray of int (M,)
        Corrector Newton iterations per point.
    states : ndarray (M, n)
        ``x0`` of each orbit (the state of each equilibrium).
    elapsed : float
        Wall-clock time of the run [s].
    """

    parameter: str | tuple[str, str]
    values: np.ndarray
    orbits: list
    periods: np.ndarray
    multipliers: np.ndarray
    stable: np.ndarray
    bifurcations: list
    status: str
    message: str
    iterations: np.ndarray
    states: np.ndarray
    elapsed: float = 0.0
    kind: str = "orbits"
    _resume: Any = field(default=None, repr=False)

    def __len__(self) -> int:
        return len(self.values)

    def __repr__(self) -> str:
        v = np.asarray(self.values)
        rng = (f"{v[0]:.6g}..{v[-1]:.6g}" if v.ndim == 1 else
               f"({v[0, 0]:.4g}, {v[0, 1]:.4g})..({v[-1, 0]:.4g}, {v[-1, 1]:.4g})")
        kinds = ",".join(b.kind for b in self.bifurcations) or "none"
        par = self.parameter if isinstance(self.parameter, str) else "/".join(self.parameter)
        return (f"Branch({self.status}, {len(v)} points, {par}={rng}, "
                f"special: {kinds})")[:150]

    def extend(self, *, max_steps: int | None = None, to: float | None = None,
               bounds: tuple[float, float] | None = None) -> Branch:
        """This branch continued further from its last point (same direction and step).

        Parameters
        ----------
        max_steps : int, optional
            Further steps (default: the original run's).
        to : float, optional
            Stop when the parameter reaches this value.
        bounds : (float, float), optional
            Parameter box (default: the original run's).

        Returns
        -------
        Branch
            The joined branch (this one's points followed by the new ones).
        """
        if self._resume is None:
            raise InputError("extend: this branch cannot be extended (no resume state)")
        return self._resume(self, max_steps=max_steps, to=to, bounds=bounds)

    def to_dict(self) -> dict:
        """Plain (JSON-ready) fields of the branch (no orbit objects)."""
        mu = np.asarray(self.multipliers, dtype=complex)
        return {"parameter": self.parameter if isinstance(self.parameter, str)
                else list(self.parameter), "kind": self.kind, "status": self.status,
                "message": self.message, "values": np.asarray(self.values).tolist(),
                "periods": _finite_or_none(self.periods),
                "stable": [bool(s) for s in self.stable],
                "iterations": [int(i) for i in self.iterations],
                "states": np.asarray(self.states).tolist(),
                "multipliers_re": mu.real.tolist(), "multipliers_im": mu.imag.tolist(),
                "bifurcations": [b.to_dict() for b in self.bifurcations],
                "elapsed": float(self.elapsed)}

    def to_json(self) -> str:
        """:meth:`to_dict` as strict JSON text."""
        from ..io import dumps_strict

        return dumps_strict(self.to_dict())

    def to_dataframe(self):
        """One row per point: parameter value(s), period, stability, states, |μ| (pandas).

        Raises
        ------
        ImportError
            When pandas is not installed (it is optional).
        """
        try:
            import pandas as pd
        except ImportError as exc:  # pragma: no cover - depends on the environment
            raise ImportError("Branch.to_dataframe needs pandas (pip install pandas); "
                              "Branch.to_dict() gives the same data without it") from exc
        v = np.asarray(self.values)
        cols: dict[str, Any] = {}
        if v.ndim == 1:
            cols[str(self.parameter)] = v
        else:
            for j, nm in enumerate(self.parameter):
                cols[nm] = v[:, j]
        cols["period"] = self.periods
        cols["stable"] = self.stable
        for j in range(self.states.shape[1]):
            cols[f"x{j}"] = self.states[:, j]
        for j in range(self.multipliers.shape[1]):
            cols[f"abs_mu{j}"] = np.abs(self.multipliers[:, j])
        return pd.DataFrame(cols)

    def measure(self, y: Any = "period") -> np.ndarray:
        """The quantity plotted against the parameter (see :meth:`plot`).

        Parameters
        ----------
        y : str, int or callable
            ``"period"``, ``"max_multiplier"`` (largest |μ|), a state index or name (its
            value at ``t0``), ``"amplitude:<state>"`` (max − min over the orbit), or a
            callable ``y(orbit) -> float``.
        """
        if callable(y):
            return np.array([float(y(o)) for o in self.orbits])
        if y == "period":
            return np.asarray(self.periods, dtype=float)
        if y == "max_multiplier":
            return np.abs(self.multipliers).max(axis=1)
        names = self._state_names()
        if isinstance(y, str) and y.startswith("amplitude:"):
            j = self._state_index(y.split(":", 1)[1], names)
            out = []
            for o in self.orbits:
                _, xx = o.trajectory(8)
                out.append(xx[:, j].max() - xx[:, j].min())
            return np.array(out)
        j = self._state_index(y, names)
        return np.asarray(self.states)[:, j]

    def _state_names(self) -> list[str]:
        if self.orbits:
            return list(self.orbits[0].system.state_names)
        return [f"x{j}" for j in range(self.states.shape[1])]

    @staticmethod
    def _state_index(y: Any, names: list[str]) -> int:
        if isinstance(y, (int, np.integer)) and not isinstance(y, bool) and 0 <= y < len(names):
            return int(y)
        if isinstance(y, str) and y in names:
            return names.index(y)
        raise InputError(f"y: expected 'period', 'max_multiplier', a state name or index of "
                         f"{names}, 'amplitude:<state>' or a callable, got {y!r}")

    def plot(self, y: Any = "period", *, ax: Any = None, path: str | None = None,
             column: int = 0) -> Any:
        """Bifurcation diagram: ``y`` against the parameter, solid where stable, dashed where
        unstable, special points marked and labelled.

        Parameters
        ----------
        y : str, int or callable
            What to plot (see :meth:`measure`).
        ax : matplotlib Axes, optional
            Axes to draw on (default: a new figure).
        path : str, optional
            Save the figure there (only then).
        column : int
            For a two-parameter curve: which parameter is the abscissa (the other is ``y``
            unless ``y`` is given as a callable or a state).

        Returns
        -------
        matplotlib.figure.Figure
        """
        from .plot import plot_branch

        return plot_branch(self, y, ax=ax, path=path, column=column)
