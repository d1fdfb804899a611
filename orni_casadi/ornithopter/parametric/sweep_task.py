"""The ornithopter as a sweep task: trim, Floquet multipliers and cycle means at each point.

:class:`OrnithopterSweep` carries the problem file's *text* (not a path), so workers on
another machine need no shared file system; each worker process parses it and builds the model
and its Functions once. Values are SI (radians), as in :meth:`Ornithopter.system_with`.
"""

from __future__ import annotations

import hashlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from ...discretization import Shooting
from ...errors import InputError
from ...sweep.task import TaskInfo, failed_row, orbit_row

__all__ = ["MEANS", "OrnithopterSolver", "OrnithopterSweep"]

#: The cycle means a row can carry (see :func:`~.flight.trim.cycle_means`).
MEANS = ("mean_U", "mean_airspeed", "mean_flight_path_angle_deg", "climb_rate", "mean_power",
         "mean_positive_power")


@dataclass(frozen=True)
class OrnithopterSweep:
    """Sweep task of an ornithopter problem file.

    Parameters
    ----------
    problem_text : str
        The problem file's TOML text.
    label : str
        Its name in messages (the path it was read from).
    discretization : Shooting, optional
        The shooting grid (default: the problem's ``[numerics]``).
    compiled : bool
        Compile the segment maps (loaded from the on-disk cache after the first build).
    means : sequence of str
        The cycle means recorded (a subset of :data:`MEANS`).
    """

    #: The task's kind in :meth:`fingerprint` (its module path when the fingerprint was first
    #: written; fixed so that moving the module does not orphan checkpoints).
    FINGERPRINT_KIND: ClassVar[str] = "orni_casadi.ornithopter.sweep_task.OrnithopterSweep"

    problem_text: str
    label: str = "<problem>"
    discretization: Shooting | None = None
    compiled: bool = False
    means: tuple[str, ...] = MEANS

    def __post_init__(self) -> None:
        object.__setattr__(self, "means", tuple(self.means))
        bad = [m for m in self.means if m not in MEANS]
        if bad:
            raise InputError(f"means: unknown {bad}; expected a subset of {list(MEANS)}")
        if self.discretization is not None and not isinstance(self.discretization, Shooting):
            raise InputError("discretization: expected a Shooting grid")

    @classmethod
    def from_file(cls, path: str | Path, **options: Any) -> OrnithopterSweep:
        """The task of a problem file (read and validated now).

        Parameters
        ----------
        path : str or Path
            The problem file.
        **options
            ``discretization``, ``compiled``, ``means``.

        Returns
        -------
        OrnithopterSweep
        """
        from ..model.params import load_problem, read_problem_text

        load_problem(path)  # validate on the client: a bad file fails before any cluster
        return cls(read_problem_text(path), label=str(path), **options)

    def problem(self) -> Any:
        """The parsed problem.

        Returns
        -------
        Problem
        """
        from ..model.params import parse_problem, tomllib

        problem = parse_problem(tomllib.loads(self.problem_text), label=self.label)
        return problem

    def fingerprint(self) -> str:
        """SHA-256 of the task's class, the problem text and the settings (not of the label).

        The class is part of it: a subclass that solves differently must not be served the
        solver a worker built for this one.

        Returns
        -------
        str
        """
        # The name is pinned, not read from the module path: checkpoints written before the
        # package was split into sub-packages must keep resuming. A subclass gets its own.
        kind = type(self).__dict__.get("FINGERPRINT_KIND") or \
            f"{type(self).__module__}.{type(self).__qualname__}"
        # the row layout is part of it: a checkpoint without the validity columns is stale
        return hashlib.sha256(repr((kind, self.problem_text, self.discretization,
                                    self.compiled, self.means, "rows: valid, validity_reasons"
                                    )).encode()).hexdigest()

    def info(self) -> TaskInfo:
        """The problem's parameters and values, the states and the means (no model build).

        Returns
        -------
        TaskInfo
        """
        from ..model.vehicle import STATE_NAMES

        values = self.problem().param_dict()
        return TaskInfo(parameters=tuple(values), nominal=values,
                        state_names=tuple(STATE_NAMES),
                        means=tuple(self.means) + ("valid", "validity_reasons"),
                        text=("validity_reasons",))

    def build(self) -> OrnithopterSolver:
        """Model and Functions of the problem (once per worker process).

        Returns
        -------
        OrnithopterSolver
        """
        from ..flight.trim import shooting_from_numerics
        from ..model.vehicle import Ornithopter

        model = Ornithopter(self.problem())
        disc = self.discretization or shooting_from_numerics(model)
        if self.compiled:
            disc = disc.with_(compiled=True)
        solver = OrnithopterSolver(model, disc, self.means)
        return solver

    def __repr__(self) -> str:
        return f"OrnithopterSweep({self.label}, compiled={self.compiled})"


class OrnithopterSolver:
    """Worker-side trims of one model: cold from the tool's guess, warm from node states.

    Parameters
    ----------
    model : Ornithopter
        The vehicle (its Functions are shared by every point).
    discretization : Shooting
        The shooting grid.
    means : sequence of str
        The cycle means recorded.
    """

    def __init__(self, model: Any, discretization: Shooting, means: Sequence[str]) -> None:
        self.model = model
        self.discretization = discretization
        self.means = tuple(means)
        self.state_names = tuple(model.system.state_names)

    def solve(self, values: Mapping[str, float], warm: Any | None) -> tuple[dict, Any | None]:
        """Trim at one point: from the neighbour's node states, or from the problem's guess.

        Parameters
        ----------
        values : mapping name -> float
            The point's parameter values (SI, radians); a frequency also sets the period.
        warm : ndarray (N, 4) or None
            Node states of the neighbour's orbit.

        Returns
        -------
        row : dict
            The generic columns and the means.
        warm : ndarray or None
            This orbit's node states (None if it did not converge).
        """
        from ...orbits import find_periodic_orbit
        from ...stability import floquet
        from ..flight.trim import cycle_means, trim

        model = self.model
        system = model.system_with(**values)
        nm = model.problem.numerics
        if warm is None:
            tr = trim(model, system=system, discretization=self.discretization)
            orbit = tr.orbit
        else:
            orbit = find_periodic_orbit(system, warm, discretization=self.discretization,
                                        tol=nm.tol, max_iter=nm.max_iterations)
        if not orbit.converged:
            return failed_row(orbit.message, self.state_names, self.means,
                              iterations=orbit.iterations, period=orbit.period), None
        row = orbit_row(orbit, floquet(orbit), self.state_names)
        means = cycle_means(model, orbit)
        for m in self.means:
            row[m] = float(means[m])
        row.update(self.extra_columns(orbit))
        return row, np.array(orbit.nodes)

    def extra_columns(self, orbit: Any) -> dict:
        """``valid`` (1.0 inside the model's validity envelope, else 0.0) and
        ``validity_reasons`` (why not, ``"; "``-joined; empty when valid); subclasses add
        theirs.

        Parameters
        ----------
        orbit : Orbit
            The point's converged orbit.

        Returns
        -------
        dict
            Column name -> value.
        """
        from ..flight.envelope import envelope

        env = envelope(self.model, orbit)
        return {"valid": float(env.valid), "validity_reasons": "; ".join(env.reasons)}
