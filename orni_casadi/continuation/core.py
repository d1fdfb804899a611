"""The predictor–corrector pieces the continuation front doors share.

:class:`ShootingFamily` is the family F(w, λ) = 0 of multiple-shooting equations
(:class:`~orni_casadi.orbits.ShootingProblem`) in one parameter λ, with ∂F/∂λ;
:func:`solve_corrector` solves it bordered by one linear row (a pseudo-arclength condition
⟨a, u⟩ = b, or λ fixed) with the shared Newton driver; :func:`tangent` gives the unit tangent
and the sign of the bordered determinant; :func:`is_real` and :func:`pd_test` are the
multiplier tests of the branch and curve detectors.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..discretization import Shooting
from ..integrators import segment_map
from ..orbits.base import Orbit
from ..orbits.find import find_periodic_orbit
from ..orbits.newton import (
    BorderedProblem,
    FullStep,
    Linearization,
    NewtonProblem,
    NewtonReport,
    newton_solve,
)
from ..orbits.shooting import PeriodicOrbit, ShootingProblem
from ..system import PeriodicSystem

__all__ = ["ShootingFamily", "is_real", "pd_test", "solve_corrector", "tangent"]


# ---------------------------------------------------------------------------- the family
class ShootingFamily:
    """The multiple-shooting equations F(w, λ) = 0 of a system as a function of one parameter.

    Unknowns of the family u = (w, λ): the shooting unknowns w (node states, and the period of
    an autonomous orbit) and the parameter λ = p[index]; the other parameters stay at
    ``base_p``. A forced system's grid t_k = t0 + k T(p)/N follows its period where that is an
    expression of λ.

    Parameters
    ----------
    system : PeriodicSystem
        The system (its Functions take p as input: one system serves every λ).
    index : int
        Position of λ in ``p``.
    disc : Shooting
        The grid and integrator (its fixed steps per segment).
    t0 : float
        Time of the first node.
    base_p : ndarray (n_p,)
        Values of the parameters.

    Attributes
    ----------
    n, N, size : int
        States, segments, and shooting unknowns N·n (+ 1 for a free period).
    free : bool
        Whether the period is an unknown (autonomous system).
    smap : SegmentMap
        The segment integrator.
    weights : ndarray (size + 1,)
        Weights of the arclength scalar product on u: 1/N on the node states (their mean
        over the nodes), 1 on the period and on λ.
    moving : bool
        Whether the forcing period, and with it the grid, depends on λ.
    """

    def __init__(self, system: PeriodicSystem, index: int, disc: Shooting, t0: float,
                 base_p: np.ndarray):
        self.system, self.index, self.disc, self.t0 = system, index, disc, float(t0)
        self.base_p = np.array(base_p, dtype=float)
        self.n, self.N = system.n_x, disc.segments
        self.free = system.autonomous
        self.size = self.N * self.n + (1 if self.free else 0)
        self.smap = segment_map(system, disc.integrator, disc.steps_per_segment,
                                compiled=disc.compiled)
        self.weights = np.concatenate([np.full(self.N * self.n, 1.0 / self.N),
                                       np.ones(1 if self.free else 0), [1.0]])
        # ∂F/∂λ with the transition matrices in one pass of the variational equations (a λ
        # column next to the x0 columns, and the h column of an autonomous orbit's period): a
        # separate forward derivative through the flow costs more than the whole
        # linearisation. Where the forcing period T(λ) moves the grid t_k = t0 + k h, the λ
        # column is taken along the moving grid (stage times t0 + (k + (i + c_j)/m) h), so
        # it is ∂F_k/∂λ = ∂x̃/∂λ + (dx̃/dh) T'(λ)/N, in one directional derivative per stage.
        self._fused = None
        self._last_dres: tuple | None = None
        self._memo: dict[float, ShootingProblem] = {}
        self.moving = bool(not self.free and system.period_expression is not None
                           and ca.depends_on(system.period_expression, system.p[index]))
        # a forcing period that does not move with λ: the same on the whole family
        self._period = float("nan") if self.free or self.moving else float(
            system.period_function(self.base_p))
        if disc.integrator in ("rk4", "rk8"):
            if self.free:
                self._fused = system.cached(
                    ("continuation.fused_sens", disc.integrator, self.smap.steps,
                     self.smap.compiled, index, self.N), self._build_fused)
            else:
                self._fused = system.cached(
                    ("continuation.fused_param_sens", disc.integrator, self.smap.steps,
                     self.smap.compiled, index, self.moving, self.N), self._build_fused_forced)
            if self.moving:
                expr = system.period_expression
                self._dT = system.cached(
                    ("continuation.dT_dp", str(expr), index), lambda: ca.Function(
                        "dT_dlam", [system.p], [ca.jacobian(expr, system.p[index])]))

    def _build_fused(self) -> ca.Function:
        """``(x0, t0, h, p, k) -> xf, Φ, dxf/dh, dxf/dλ`` on all segments: the RK segment
        with its variational equations (as :meth:`SegmentMap.flow_sens`), the h column
        taken with the segment start t0 + k h moving with h."""
        n, smap = self.n, self.smap
        x0, t0, h, p = smap.symbols()
        k = ca.MX.sym("k")
        step = smap.step_sens((self.index,))
        m = smap.steps
        dt = h / m
        x, sens = x0, ca.horzcat(ca.DM.eye(n), ca.DM.zeros(n, 2))
        for i in range(m):
            x, sens = step(x, sens, t0 + i * dt, k + i / m, dt, p)
        fun = ca.Function("continuation_flow_dlam", [x0, t0, h, p, k],
                          [x, sens[:, :n], sens[:, n], sens[:, n + 1]],
                          ["x0", "t0", "h", "p", "k"],
                          ["xf", "dxf_dx0", "dxf_dh", "dxf_dlam"])
        return smap.finish(fun).map(self.N)

    def _build_fused_forced(self) -> ca.Function:
        """``(x0, t0, h, p, k, hl) -> xf, Φ, dxf/dλ`` on all segments of a forced system
        (:meth:`SegmentMap.step_param_sens`): no h column (the period is not an unknown), and
        on a moving grid the λ column is the total derivative along it, hl = T'(λ)/N and
        the segment start t0 + k h moving with h, in one directional derivative of f per
        stage."""
        n, smap = self.n, self.smap
        x0, t0, h, p = smap.symbols()
        k, hl = ca.MX.sym("k"), ca.MX.sym("hl")
        step = smap.step_param_sens(self.index, self.moving)
        m = smap.steps
        dt = h / m
        x, sens, sl = x0, ca.DM.eye(n), ca.DM.zeros(n, 1)
        for i in range(m):
            x, sens, sl = step(x, sens, sl, t0 + i * dt, k + i / m, dt, p, hl)
        fun = ca.Function("continuation_flow_dlam", [x0, t0, h, p, k, hl], [x, sens, sl],
                          ["x0", "t0", "h", "p", "k", "hl"], ["xf", "dxf_dx0", "dxf_dlam"])
        return smap.finish(fun).map(self.N)

    def linearize(self, w: np.ndarray, lam: float) -> Linearization:
        """The shooting linearisation at (w, λ).

        With the fused Function (``rk4``/``rk8``) it also keeps ∂F/∂λ there for
        :meth:`parameter_derivative`. Its ``data`` is (Φ, ∂x̃/∂h) of an autonomous system,
        (Φ, None) of a forced one (see :meth:`orbit_from`).

        Parameters
        ----------
        w : ndarray (size,)
            Shooting unknowns.
        lam : float
            λ.
        """
        sh = self.shooting(lam)
        if self._fused is None:
            return sh.linearize(w)
        nodes, period = sh.unpack(w)
        tk, h = sh.grid(period)
        n, N = self.n, self.N
        kk = np.arange(N, dtype=float)[None, :] if self.moving else np.zeros((1, N))
        if self.free:
            xf, phi, dh, dl = self._fused(nodes.T, tk[None, :], h, sh.p, kk)
            dh = np.asarray(dh).T
        else:  # no ∂x̃/∂h: the orbit computes it if asked
            hl = float(self._dT(sh.p)) / N if self.moving else 0.0
            xf, phi, dl = self._fused(nodes.T, tk[None, :], h, sh.p, kk, hl)
            dh = None
        xf = np.asarray(xf).T
        phi = np.asarray(phi).reshape(n, N, n).transpose(1, 0, 2)
        r = (xf - np.concatenate((nodes[1:], nodes[:1]))).ravel()
        d = np.asarray(dl).T.ravel()
        self._last_dres = (w.copy(), float(lam), np.append(d, 0.0) if self.free else d)
        jac = sh.newton_matrix(phi, dh, nodes, dense=self.size < DENSE_LIMIT)
        return Linearization(sh.residual_from_defects(r), jac, (phi, dh))

    def p_at(self, lam: float) -> np.ndarray:
        """The parameter values with λ set.

        Parameters
        ----------
        lam : float
            λ.
        """
        p = self.base_p.copy()
        p[self.index] = lam
        return p

    def system_at(self, lam: float) -> PeriodicSystem:
        """The system at λ (a copy sharing the built Functions).

        Parameters
        ----------
        lam : float
            λ.
        """
        return self.system.replace(p_values=self.p_at(lam))

    def shooting(self, lam: float) -> ShootingProblem:
        """The shooting equations at λ (the last few kept: a corrector asks repeatedly).

        Parameters
        ----------
        lam : float
            λ.
        """
        memo = self._memo
        sh = memo.get(lam)
        if sh is None:
            # The base system with other parameter values (its Functions take p as input).
            p = self.p_at(lam)
            period = (float("nan") if self.free else float(self.system.period_function(p))
                      if self.moving else self._period)
            sh = ShootingProblem(self.system, self.smap, self.N, self.t0, p, period)
            if len(memo) >= 8:
                memo.pop(next(iter(memo)))
            memo[lam] = sh
        return sh

    def parameter_derivative(self, w: np.ndarray, lam: float) -> np.ndarray:
        """∂F/∂λ at (w, λ): kept from the last :meth:`linearize` there, else
        :meth:`ShootingProblem.parameter_derivative`.

        Parameters
        ----------
        w : ndarray (size,)
            Shooting unknowns.
        lam : float
            λ.
        """
        last = self._last_dres
        if last is not None and last[1] == lam and np.array_equal(last[0], w):
            return last[2].copy()
        return self.shooting(lam).parameter_derivative(w, self.index)

    def pack(self, orbit: Orbit) -> np.ndarray:
        """The shooting unknowns w of an orbit on the family's grid.

        Parameters
        ----------
        orbit : Orbit
            An orbit with N nodes.
        """
        w = orbit.nodes.ravel()
        return np.append(w, orbit.period) if self.free else w.copy()

    def orbit_from(self, rep: NewtonReport) -> PeriodicOrbit:
        """The orbit at a corrector solution, from its last linearisation (the segment
        transition matrices are those at the solution).

        Parameters
        ----------
        rep : NewtonReport
            A report of :func:`solve_corrector` (its ``x`` is u = (w, λ)).
        """
        u = rep.x
        sh = self.shooting(float(u[-1]))
        # A forced system's linearisation has no ∂x̃/∂h (None; its Newton matrix does not use
        # it): the orbit computes it on the fixed grid if asked.
        phi, dh = rep.linearization.data
        m = self.size
        base = NewtonReport(x=u[:m].copy(), converged=rep.converged, message=rep.message,
                            iterations=rep.iterations, residuals=rep.residuals,
                            step_lengths=rep.step_lengths, tol=rep.tol,
                            solve_time=rep.solve_time,
                            linearization=Linearization(rep.linearization.residual[:m],
                                                        rep.linearization.jacobian[:m, :m],
                                                        (phi, dh)))
        return sh.orbit(base)

    def orbit_at(self, u: np.ndarray, tol: float) -> Orbit:
        """The orbit at a corrected point u by a pointwise shooting solve from it (on the
        family's grid, at most 4 iterations).

        Parameters
        ----------
        u : ndarray (size + 1,)
            (w, λ).
        tol : float
            Newton tolerance.
        """
        lam = float(u[-1])
        nodes = u[: self.N * self.n].reshape(self.N, self.n)
        period = float(u[self.N * self.n]) if self.free else None
        return find_periodic_orbit(self.system_at(lam), nodes, period=period,
                                   discretization=self.disc, t0=self.t0, tol=tol, max_iter=4)


class _Base(NewtonProblem):
    """F(w) at the bordered problem's current λ (set before each evaluation)."""

    linearize_full_step = True
    residual_name = "shooting defects"

    def __init__(self, fam: ShootingFamily):
        self.fam, self.lam, self.last = fam, None, None

    def residual(self, w: np.ndarray) -> np.ndarray:
        return self.fam.shooting(self.lam).residual(w)

    def linearize(self, w: np.ndarray) -> Linearization:
        self.last = self.fam.linearize(w, self.lam)
        return self.last

    def admissible(self, w: np.ndarray) -> bool:
        return not self.fam.free or w[-1] > 0


class _Corrector(BorderedProblem):
    """[F(w, λ); ⟨a, u⟩ − b]: one extra row a (the weighted tangent, or e_λ) and column ∂F/∂λ."""

    linearize_full_step = True  # full steps (FullStep): the linearisation is needed anyway

    def __init__(self, fam: ShootingFamily, row: np.ndarray, rhs: float):
        self.fam, self.row, self.rhs = fam, row, float(rhs)
        self.base_problem = _Base(fam)
        super().__init__(self.base_problem, fam.size, self._extra, self._residual)

    def _set(self, s: np.ndarray) -> None:
        self.base_problem.lam = float(s[0])

    def linearize(self, w: np.ndarray) -> Linearization:
        self._set(w[self.size:])
        return super().linearize(w)

    def residual(self, w: np.ndarray) -> np.ndarray:
        self._set(w[self.size:])
        return super().residual(w)

    def _g(self, wb: np.ndarray, s: np.ndarray) -> float:
        return float(self.row[:-1] @ wb + self.row[-1] * s[0] - self.rhs)

    def _extra(self, wb: np.ndarray, s: np.ndarray):
        lam = float(s[0])
        f = self.base_problem.last.residual
        return (f, self.fam.parameter_derivative(wb, lam)[:, None], [self._g(wb, s)],
                self.row[None, :-1], [[self.row[-1]]])

    def _residual(self, wb: np.ndarray, s: np.ndarray):
        return self.fam.shooting(float(s[0])).residual(wb), [self._g(wb, s)]

    def solve(self, jac, rhs: np.ndarray) -> np.ndarray:
        dense = dense_lu(jac)
        if dense is None:
            return super().solve(jac, rhs)
        return lu_solve(dense, rhs)


def solve_corrector(family: ShootingFamily, u_guess: np.ndarray, row: np.ndarray,
                    rhs: float, tol: float, max_iter: int, start_tol: float | None = None
                    ) -> NewtonReport:
    """Newton (full steps) on the bordered system [F(w, λ) = 0; row·u = rhs].

    Parameters
    ----------
    family : ShootingFamily
        The equations.
    u_guess : ndarray (size + 1,)
        Start (w, λ), e.g. the predictor u_prev + ds τ.
    row : ndarray (size + 1,)
        The extra row: the weighted tangent (pseudo-arclength) or e_λ (λ fixed).
    rhs : float
        Its right-hand side.
    tol : float
        Tolerance on the residual norm.
    max_iter : int
        Newton iterations.
    start_tol : float, optional
        The residual test on the start (default ``tol``; see :func:`newton_solve`).

    Returns
    -------
    NewtonReport
        Its linearisation is the bordered matrix at ``x`` (see :func:`tangent`), with the
        family's (Φ, ∂x̃/∂h) as ``data``.
    """
    prob = _Corrector(family, row, rhs)
    return newton_solve(prob, u_guess, tol=tol, max_iter=max_iter, globalization=FullStep(),
                        start_tol=start_tol)


def tangent(jac: sp.spmatrix, weights: np.ndarray, prev: np.ndarray | None = None
            ) -> tuple[np.ndarray, float, float]:
    """Unit tangent of a branch and the sign and log|det| of the bordered matrix.

    The tangent τ (unit in the weighted norm) solves [J; r] τ = e_last for the bordered
    matrix whose last row is the constraint row r, oriented along ``prev``; the sign is that
    of det[J; τᵀ] (sign det[J; r] times sign(r·τ): the determinant is linear in the last row
    and the null direction of J is τ, so this does not depend on the row used).

    Parameters
    ----------
    jac : sparse matrix or ndarray (m, m)
        The bordered matrix [J; r] (a corrector's Newton matrix at its solution; factorised
        dense up to :data:`DENSE_LIMIT` unknowns, sparse above).
    weights : ndarray (m,)
        Weights of the scalar product.
    prev : ndarray (m,), optional
        The previous tangent (τ is flipped to ⟨τ, prev⟩ ≥ 0).

    Returns
    -------
    tuple
        τ (m,), the determinant's sign, log|det| (for the branch-point test).
    """
    m = jac.shape[0]
    rhs = np.zeros(m)
    rhs[-1] = 1.0
    dense = dense_lu(jac)
    if dense is not None:
        lu, piv = dense
        tau = lu_solve(dense, rhs)
        du = np.diagonal(lu)
        sign = np.prod(np.sign(du)) * (-1.0) ** int(np.count_nonzero(piv != np.arange(m)))
    else:
        lu = spla.splu(sp.csc_matrix(jac))
        tau = lu.solve(rhs)
        du = lu.U.diagonal()
        sign = np.prod(np.sign(du)) * np.prod(np.sign(lu.L.diagonal()))
        sign *= _perm_sign(lu.perm_r) * _perm_sign(lu.perm_c)
    tau /= np.sqrt(np.sum(weights * tau * tau))
    if prev is not None and np.sum(weights * tau * prev) < 0:
        tau, sign = -tau, -sign
    return tau, float(sign), float(np.sum(np.log(np.abs(du))))


#: Bordered matrices up to this size are factorised dense (LAPACK ``getrf``): for the few
#: hundred unknowns of a small system's shooting equations that is faster than SuperLU's
#: set-up; larger ones stay sparse.
DENSE_LIMIT = 300


def _lapack():
    import scipy.linalg

    return scipy.linalg


def dense_lu(jac) -> tuple[np.ndarray, np.ndarray] | None:
    """LU with partial pivoting of a small matrix, LAPACK ``dgetrf`` (None: too large, or
    an exactly zero pivot, left to the sparse path and its error). Pivots 0-based."""
    if jac.shape[0] > DENSE_LIMIT:
        return None
    a = jac.toarray() if sp.issparse(jac) else np.array(jac, dtype=float)
    with np.errstate(all="ignore"):
        lu, piv, info = _lapack().lapack.dgetrf(a, overwrite_a=True)
    if info != 0 or not np.all(np.isfinite(lu)):
        return None
    return lu, piv


def lu_solve(factors: tuple[np.ndarray, np.ndarray], rhs: np.ndarray) -> np.ndarray:
    """Solve with the factors of :func:`dense_lu` (LAPACK ``dgetrs``)."""
    x, info = _lapack().lapack.dgetrs(factors[0], factors[1], rhs)
    return x


def _perm_sign(perm: np.ndarray) -> float:
    perm = np.asarray(perm).copy()
    sign = 1.0
    for i in range(perm.size):
        while perm[i] != i:
            j = perm[i]
            perm[i], perm[j] = perm[j], perm[i]
            sign = -sign
    return sign


# ---------------------------------------------------------------------------- multiplier tests
def is_real(mu: np.ndarray) -> np.ndarray:
    """Which multipliers are real: |Im μ| ≤ 1e-9 max(1, |μ|).

    Parameters
    ----------
    mu : ndarray of complex
        Multipliers (or eigenvalues).
    """
    return np.abs(mu.imag) <= 1e-9 * np.maximum(1.0, np.abs(mu))


def pd_test(multipliers: np.ndarray, trivial: int | None = None) -> float:
    """The period-doubling test function Re ∏ (μ_i + 1)/(1 + |μ_i|).

    Continuous (also where a complex pair meets on the negative real axis), scaled against
    overflow, zero where a multiplier is −1.

    Parameters
    ----------
    multipliers : ndarray of complex (n,)
        The Floquet multipliers.
    trivial : int, optional
        Index of the trivial multiplier of an autonomous orbit, left out.
    """
    mu = multipliers if trivial is None else np.delete(multipliers, trivial)
    return float(np.prod((mu + 1.0) / (1.0 + np.abs(mu))).real)
