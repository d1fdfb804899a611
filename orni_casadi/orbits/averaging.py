"""Initial guesses for forced systems: the equilibrium of the time-averaged vector field.

For ẋ = f(t, x, p) with period T, the averaged field f̄(x) = (1/T) ∫₀ᵀ f(t, x, p) dt (here by
the trapezoidal rule on ``samples`` equally spaced times, exact for trigonometric polynomials of
degree < samples) has equilibria near the periodic orbits when the forcing is fast compared with
the system's own time scales. It is only a guess: the periodic orbit itself comes from shooting.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..errors import InputError
from ..system import PeriodicSystem
from .base import check_system
from .newton import (
    ArmijoLineSearch,
    Linearization,
    NewtonProblem,
    NewtonReport,
    ReportedResult,
    check_newton_options,
    newton_solve,
    solve_dense_lstsq,
)

__all__ = ["AveragedEquilibrium", "averaged_equilibrium"]


@dataclass(frozen=True, eq=False, repr=False)
class AveragedEquilibrium(ReportedResult):
    """Result of :func:`averaged_equilibrium`: ``x`` with f̄(x) ≈ 0.

    Attributes
    ----------
    x : ndarray (n,)
        The equilibrium of the averaged field (the last iterate if not converged).
    report : NewtonReport
        The Newton iteration (``converged``, ``message``, ``iterations``, ``residuals``).
    """

    x: np.ndarray
    report: NewtonReport

    def __repr__(self) -> str:
        status = "converged" if self.converged else "NOT converged"
        return (f"AveragedEquilibrium({status}, |fbar|={self.residuals[-1]:.2g}, "
                f"{self.iterations} iterations, n={self.x.size})")


def _averaged_field(system: PeriodicSystem, samples: int) -> ca.Function:
    """``(x, p) -> fbar, dfbar_dx``: the average of f and of ∂f/∂x over ``samples`` times,
    an MX Function of one mapped call of f with its Jacobian (built in milliseconds; the
    Jacobian of the averaged SX expression, ``samples`` inlined copies of f, takes tenths of
    a second)."""

    def build() -> ca.Function:
        n = system.n_x
        f_jac = system.cached("averaging.f_jac_x", lambda: ca.Function(
            f"{system.name}_f_jac_x", [system.time_symbol, system.x, system.p],
            [system.ode, ca.jacobian(system.ode, system.x)], ["t", "x", "p"],
            ["xdot", "dfdx"], {"cse": True}))
        mapped = f_jac.map(samples)
        x = ca.MX.sym("x", n)
        p = ca.MX.sym("p", system.n_p)
        tj = ca.DM(np.arange(samples) * system.period / samples).T
        vals, jacs = mapped(tj, x, p)
        # map puts the n × n Jacobians side by side: sum the blocks with one product.
        blocks = ca.DM(np.kron(np.ones((samples, 1)), np.eye(n)))
        return ca.Function(f"{system.name}_fbar", [x, p],
                           [ca.sum2(vals) / samples, ca.mtimes(jacs, blocks) / samples],
                           ["x", "p"], ["fbar", "dfbar_dx"])

    # copies from replace() share the cache, so the period is part of the key
    return system.cached(("averaged_field", samples, float(system.period)), build)


class _Averaged(NewtonProblem):
    """f̄(x) = 0 with the dense Jacobian, solved in the least-squares sense."""

    linearize_full_step = False
    residual_name = "averaged field"

    def __init__(self, fun: ca.Function, p: np.ndarray) -> None:
        self.fun, self.p = fun, p

    def residual(self, w: np.ndarray) -> np.ndarray:
        return np.asarray(self.fun(w, self.p)[0]).ravel()

    def linearize(self, w: np.ndarray) -> Linearization:
        fb, jac = (np.asarray(v) for v in self.fun(w, self.p))
        return Linearization(fb.ravel(), jac)

    def solve(self, jac: np.ndarray, rhs: np.ndarray) -> np.ndarray:
        return solve_dense_lstsq(jac, rhs)


def averaged_equilibrium(system: PeriodicSystem, x_guess: Sequence[float], *,
                         samples: int = 64, tol: float = 1e-10, max_iter: int = 50
                         ) -> AveragedEquilibrium:
    """Solve f̄(x) = 0 by damped Newton from ``x_guess`` (forced systems only).

    Parameters
    ----------
    system : PeriodicSystem
        A forced system (``period`` given).
    x_guess : array (n,)
        Starting point.
    samples : int
        Time samples per period for the average.
    tol : float
        Convergence when ‖f̄(x)‖₂ ≤ tol.
    max_iter : int
        Maximum Newton iterations.
    """
    check_system(system)
    if system.autonomous:
        raise InputError("system: averaging needs a forced system (with a period)")
    if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) or samples < 2:
        raise InputError(f"samples: expected an integer of at least 2, got {samples!r}")
    tol, max_iter = check_newton_options(tol, max_iter)
    x = system.check_state(x_guess, "x_guess")
    problem = _Averaged(_averaged_field(system, int(samples)), system.p_values)
    rep = newton_solve(problem, x, tol=tol, max_iter=max_iter,
                       globalization=ArmijoLineSearch(min_step=2.0 ** -13))
    return AveragedEquilibrium(x=rep.x, report=rep)
