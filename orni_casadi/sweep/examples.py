"""Small systems for trying sweeps out (and testing them): a forced Duffing oscillator.

``duffing()`` is a :class:`~orni_casadi.PeriodicSystem` in the phase τ = ωt, so its period is
2π whatever the forcing frequency ω, and ω is an ordinary parameter a grid can sweep::

    x' = v / ω,   v' = (F cos τ − δ v − k x − β x³) / ω

With a softening spring (β < 0) and a large forcing F the motion escapes to infinity: no
periodic orbit, a failed row. :class:`FlakyOrbitTask` kills its worker process once at a given
point, for testing that Dask replaces the worker and re-runs the batch.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from .task import OrbitSolver, OrbitTask, digest

__all__ = ["FlakyOrbitTask", "duffing", "duffing_task"]


def duffing(*, delta: float = 0.3, k: float = 1.0, beta: float = 0.2, F: float = 0.4,
            omega: float = 1.2) -> Any:
    """A forced Duffing oscillator over (x, v), period 2π in the phase τ = ωt.

    Parameters
    ----------
    delta : float
        Damping.
    k : float
        Linear stiffness.
    beta : float
        Cubic stiffness (negative: softening).
    F : float
        Forcing amplitude.
    omega : float
        Forcing frequency.

    Returns
    -------
    PeriodicSystem
        Parameters ``delta, k, beta, F, omega``.
    """
    from ..system import PeriodicSystem

    x = ca.SX.sym("x", 2)
    tau = ca.SX.sym("tau")
    p = ca.SX.sym("p", 5)
    d, kk, b, f, w = ca.vertsplit(p)
    ode = ca.vertcat(x[1] / w, (f * ca.cos(tau) - d * x[1] - kk * x[0] - b * x[0] ** 3) / w)
    return PeriodicSystem(x=x, ode=ode, t=tau, p=p, p_values=[delta, k, beta, F, omega],
                          period=2 * np.pi, state_names=["x", "v"],
                          param_names=["delta", "k", "beta", "F", "omega"], name="duffing")


def duffing_task(**options: Any) -> OrbitTask:
    """An :class:`OrbitTask` on :func:`duffing` (12 RK4 shooting segments, mean of x).

    Parameters
    ----------
    **options
        Fields of :class:`OrbitTask` to change (e.g. ``kwargs={"beta": -1.0}``).

    Returns
    -------
    OrbitTask
    """
    from ..discretization import Shooting

    base: dict[str, Any] = dict(factory="orni_casadi.sweep.examples:duffing", x0=(0.5, 0.0),
                                discretization=Shooting(segments=12, integrator="rk4",
                                                        steps=8),
                                means=("x",))
    base.update(options)
    return OrbitTask(**base)


@dataclass(frozen=True)
class FlakyOrbitTask:
    """An :class:`OrbitTask` whose worker process dies once, at one point.

    Parameters
    ----------
    task : OrbitTask
        The task solved.
    die_at : mapping name -> float
        The point at which the process exits (``os._exit``), the first time only.
    marker : str
        A file created just before exiting; its existence means "already died once".
    """

    task: OrbitTask
    die_at: Mapping[str, float]
    marker: str

    def fingerprint(self) -> str:
        """The wrapped task's fingerprint (the results are the same).

        Returns
        -------
        str
        """
        return digest("Flaky", self.task.fingerprint())

    def info(self) -> Any:
        """The wrapped task's info.

        Returns
        -------
        TaskInfo
        """
        return self.task.info()

    def build(self) -> _FlakySolver:
        """The wrapped task's solver, dying once at ``die_at``.

        Returns
        -------
        _FlakySolver
        """
        return _FlakySolver(self.task.build(), dict(self.die_at), self.marker)


class _FlakySolver:
    def __init__(self, inner: OrbitSolver, die_at: dict, marker: str) -> None:
        self.inner, self.die_at, self.marker = inner, die_at, Path(marker)

    def solve(self, values: Mapping[str, float], warm: Any | None) -> tuple[dict, Any]:
        hit = all(abs(values.get(k, np.nan) - v) < 1e-12 for k, v in self.die_at.items())
        if hit and not self.marker.exists():
            self.marker.write_text(str(os.getpid()))
            os._exit(17)
        return self.inner.solve(values, warm)
