"""The Newton driver on small systems with known roots."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from orni_casadi.errors import InputError
from orni_casadi.orbits.newton import (
    ArmijoLineSearch,
    BorderedProblem,
    FullStep,
    Linearization,
    NewtonProblem,
    NewtonReport,
    newton_solve,
    solve_dense_lstsq,
)


class Circle(NewtonProblem):
    """w0² + w1² = 4, w0 = w1: the root (√2, √2) from a start in the first quadrant."""

    def __init__(self) -> None:
        self.calls = 0

    def residual(self, w):
        return np.array([w[0] ** 2 + w[1] ** 2 - 4.0, w[0] - w[1]])

    def linearize(self, w):
        self.calls += 1
        jac = sp.csc_matrix(np.array([[2 * w[0], 2 * w[1]], [1.0, -1.0]]))
        return Linearization(self.residual(w), jac)


class Arctan(NewtonProblem):
    """arctan(w) = 0: full Newton steps diverge from |w| > 1.39, a line search converges."""

    def residual(self, w):
        return np.arctan(w)

    def linearize(self, w):
        return Linearization(np.arctan(w), np.diag(1.0 / (1.0 + w ** 2)))

    def solve(self, jac, rhs):
        return solve_dense_lstsq(jac, rhs)


class NoRoot(NewtonProblem):
    """w² + 1 = 0 has no real root; at w = 0 the Jacobian is exactly singular."""

    def residual(self, w):
        return w ** 2 + 1.0

    def linearize(self, w):
        return Linearization(w ** 2 + 1.0, sp.csc_matrix(np.diag(2.0 * w)))


def test_known_root_and_quadratic_convergence():
    seen = []
    rep = newton_solve(Circle(), [3.0, 0.5], tol=1e-13,
                       callback=lambda k, r: seen.append((k, r)))
    assert isinstance(rep, NewtonReport) and rep.converged
    np.testing.assert_allclose(rep.x, [np.sqrt(2.0), np.sqrt(2.0)], rtol=0, atol=1e-14)
    r = np.array(rep.residuals)
    assert r[-1] <= 1e-13 and rep.iterations == len(r) - 1 == len(rep.step_lengths)
    # Quadratic convergence: r_{k+1} ≈ C r_k² once in the basin, the same C each step
    # (here C = 1/16), until rounding (~1e-15) takes over.
    tail = [b / a ** 2 for a, b in zip(r[:-1], r[1:], strict=True) if a < 0.1 and b > 1e-14]
    assert len(tail) >= 2 and max(tail) < 0.1 and max(tail) / min(tail) < 1.1
    assert all(s == 1.0 for s in rep.step_lengths)
    assert [k for k, _ in seen] == list(range(1, rep.iterations + 1))
    np.testing.assert_allclose([v for _, v in seen], r[1:])
    assert rep.linearization is not None
    np.testing.assert_allclose(rep.linearization.residual, Circle().residual(rep.x))
    text = repr(rep)
    assert text.startswith("NewtonReport(converged") and len(text) <= 150


def test_armijo_globalises_where_full_steps_diverge():
    full = newton_solve(Arctan(), [3.0], globalization=FullStep(), max_iter=20)
    assert not full.converged
    rep = newton_solve(Arctan(), [3.0], globalization=ArmijoLineSearch())
    assert rep.converged and abs(rep.x[0]) < 1e-10
    assert rep.step_lengths[0] < 1.0 and rep.step_lengths[-1] == 1.0
    # Each accepted step met the sufficient-decrease condition.
    r = np.array(rep.residuals)
    lam = np.array(rep.step_lengths)
    assert np.all(r[1:] ** 2 <= (1 - 1e-4 * lam) * r[:-1] ** 2)


def test_failures_are_reported_not_raised():
    rep = newton_solve(NoRoot(), [0.0])
    assert not rep.converged and "singular Newton matrix at iteration 0" in rep.message
    rep = newton_solve(NoRoot(), [0.5], globalization=ArmijoLineSearch(min_step=0.25))
    assert not rep.converged and "line search failed" in rep.message
    rep = newton_solve(Circle(), [3.0, 0.5], max_iter=1)
    assert not rep.converged and "maximum number of iterations (1)" in rep.message
    assert rep.iterations == 1 and len(rep.residuals) == 2


def test_bordered_system_reuses_the_driver():
    # F(w; s) = w − s (the base system for fixed s), border g = w + s² − 2: root w = s = 1.
    class Shift(NewtonProblem):
        s = 0.0

        def residual(self, w):
            return w - self.s

        def linearize(self, w):
            return Linearization(w - self.s, sp.identity(1, format="csc"))

    base = Shift()

    def extra(w, s):
        base.s = float(s[0])
        return (w - s, -np.ones((1, 1)), w + s ** 2 - 2.0, np.ones((1, 1)),
                np.array([[2.0 * s[0]]]))

    rep = newton_solve(BorderedProblem(base, 1, extra), [0.0, 2.0], tol=1e-14)
    assert rep.converged
    np.testing.assert_allclose(rep.x, [1.0, 1.0], atol=1e-14)


def test_options_are_checked():
    with pytest.raises(InputError, match="tol"):
        newton_solve(Circle(), [1.0, 1.0], tol=0.0)
    with pytest.raises(InputError, match="max_iter"):
        newton_solve(Circle(), [1.0, 1.0], max_iter=True)
    with pytest.raises(InputError, match="problem"):
        newton_solve(lambda w: w, [1.0])
    with pytest.raises(InputError, match="min_step"):
        ArmijoLineSearch(min_step=0.0)
