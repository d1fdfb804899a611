"""Periodic orbits by orthogonal collocation and Newton's method (the AUTO / MatCont method).

The period [t0, t0 + T] is cut into N elements of length h = T/N. On element i the state is
the Lagrange polynomial through the element start x_{i,0} and the states x_{i,1} … x_{i,d} at
the collocation points τ_1 … τ_d ∈ (0, 1] (Gauss–Legendre or Radau IIA points from
``casadi.collocation_points``). Conditions, for every element:

* collocation: Σ_r C_{rj} x_{i,r} − h f(t_i + τ_j h, x_{i,j}, p) = 0, j = 1 … d;
* continuity: Σ_r D_r x_{i,r} − x_{i+1,0} = 0, with x_{N,0} ≡ x_{0,0} (periodicity);

and for an autonomous system (period unknown) one phase condition, by default the integral
condition of AUTO, ∫₀¹ ⟨x(τ) − x_ref(τ), f(x_ref(τ))⟩ dτ = 0 with the initial guess as the
reference (``phase="integral"``), or the Poincaré plane f(x_ref(0))·(x(0) − x_ref(0)) = 0
(``phase="poincare"``). The element equations are ONE CasADi Function mapped over the elements
(``Function.map``); the square system is solved by Newton's method with the sparse CasADi
Jacobian, factorised by SuperLU, and a backtracking line search.

Accuracy: Gauss–Legendre collocation of degree d is of order 2d at the element boundaries
(Radau IIA: 2d − 1), so the period and the node states converge like h^{2d}; between the
element boundaries the polynomial is accurate to O(h^{d+1}).

Weaknesses: a local method (no continuation); the number of elements is fixed (no mesh
adaptation), so orbits with sharp relaxation phases need many elements; the Newton matrix has
n·(d+1)·N unknowns, so each iteration costs more than multiple shooting with few segments.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import casadi as ca
import numpy as np
import scipy.sparse as sp

from ..discretization import (
    Collocation,
    Discretization,
    Shooting,
    collocation_from_keywords,
    shooting_from_keywords,
)
from ..errors import GuessDivergedError, InputError
from ..system import PeriodicSystem
from .base import (
    Orbit,
    check_error_threshold,
    check_initial_state,
    check_period,
    check_system,
    monodromy_from_factors,
)
from .degenerate import checked_report
from .newton import Globalization, Linearization, NewtonProblem, newton_options, newton_solve
from .shooting import PeriodicOrbit, reference_error_estimate, shooting_view_of

__all__ = [
    "COLLOCATION_SCHEMES",
    "PHASE_CONDITIONS",
    "CollocationOrbit",
    "CollocationScheme",
    "collocation_element",
    "collocation_element_jacobian",
    "collocation_scheme",
    "collocation_transition",
    "find_periodic_orbit_collocation",
]

COLLOCATION_SCHEMES = ("legendre", "radau")
PHASE_CONDITIONS = ("integral", "poincare")


# --------------------------------------------------------------------------- the scheme
@dataclass(frozen=True, eq=False)
class CollocationScheme:
    """Collocation points and the coefficients of the element polynomial.

    Attributes
    ----------
    degree : int
        d, the number of collocation points per element.
    scheme : str
        ``"legendre"`` (Gauss, order 2d) or ``"radau"`` (Radau IIA, order 2d − 1, τ_d = 1).
    tau : ndarray (d,)
        Collocation points in (0, 1].
    nodes : ndarray (d + 1,)
        0 followed by ``tau``: the interpolation points of the element polynomial.
    C : ndarray (d + 1, d)
        Derivative matrix: dx/dτ at τ_j is Σ_r C[r, j] x_r.
    D : ndarray (d + 1,)
        Continuity weights: x(1) = Σ_r D[r] x_r.
    B : ndarray (d,)
        Quadrature weights: ∫₀¹ g dτ ≈ Σ_j B[j] g(τ_j).
    """

    degree: int
    scheme: str
    tau: np.ndarray
    nodes: np.ndarray
    C: np.ndarray
    D: np.ndarray
    B: np.ndarray

    def __repr__(self) -> str:
        return f"CollocationScheme({self.scheme}, degree {self.degree})"

    def basis(self, s: np.ndarray) -> np.ndarray:
        """Lagrange basis ℓ_r(s) at the points ``s`` (any shape ⇒ shape + (d + 1,)).

        Parameters
        ----------
        s : array_like
            Points in local element time τ ∈ [0, 1].
        """
        s = np.asarray(s, dtype=float)
        pts = self.nodes
        out = np.ones(s.shape + (pts.size,))
        for r in range(pts.size):
            for q in range(pts.size):
                if q != r:
                    out[..., r] *= (s - pts[q]) / (pts[r] - pts[q])
        return out


@lru_cache(maxsize=32)
def collocation_scheme(degree: int, scheme: str = "legendre") -> CollocationScheme:
    """The :class:`CollocationScheme` of a degree and point family (cached)."""
    if scheme not in COLLOCATION_SCHEMES:
        raise InputError(f"scheme: expected one of {COLLOCATION_SCHEMES}, got {scheme!r}")
    if int(degree) != degree or not 1 <= degree <= 9:
        raise InputError(f"degree: expected an integer between 1 and 9, got {degree!r}")
    tau = ca.collocation_points(int(degree), scheme)
    c, d, b = ca.collocation_coeff(tau)
    tau = np.asarray(tau, dtype=float)
    return CollocationScheme(
        degree=int(degree), scheme=scheme, tau=tau, nodes=np.concatenate([[0.0], tau]),
        C=np.asarray(ca.DM(c)), D=np.asarray(ca.DM(d)).ravel(), B=np.asarray(ca.DM(b)).ravel(),
    )


def collocation_element(system: PeriodicSystem, degree: int, scheme: str = "legendre"
                        ) -> ca.Function:
    """The equations of one element, ``element(xe, t0, h, p) -> defect, xend`` (cached SX).

    ``xe`` is (n, d + 1): the element start followed by the d collocation states; ``t0`` the
    element start time, ``h`` its length. ``defect`` (n·d) are the collocation equations
    Σ_r C_{rj} x_r − h f(t0 + τ_j h, x_j, p), units of the state; ``xend`` (n) the state at the
    element end.

    Parameters
    ----------
    system : PeriodicSystem
        The system (the Function is cached on it).
    degree : int
        Collocation points per element.
    scheme : {"legendre", "radau"}
        Collocation point family.
    """

    def build() -> ca.Function:
        cs = collocation_scheme(degree, scheme)
        n, d = system.n_x, cs.degree
        xe = ca.SX.sym("xe", n, d + 1)
        t0, h = ca.SX.sym("t0"), ca.SX.sym("h")
        p = ca.SX.sym("p", system.n_p)
        xdot = ca.mtimes(xe, ca.DM(cs.C))  # (n, d): dx/dτ at the collocation points
        fm = system.f.map(d)
        tc = t0 + h * ca.DM(cs.tau).T
        defect = xdot - h * fm(tc, xe[:, 1:], p)
        xend = ca.mtimes(xe, ca.DM(cs.D))
        return ca.Function(
            f"{system.name}_colloc_{scheme}{d}", [xe, t0, h, p], [ca.vec(defect), xend],
            ["xe", "t0", "h", "p"], ["defect", "xend"])

    return system.cached(("collocation_element", int(degree), scheme), build)


def collocation_transition(system: PeriodicSystem, degree: int, scheme: str = "legendre"
                           ) -> ca.Function:
    """Transition matrix of one element, ``transition(xe, t0, h, p) -> phi`` (cached SX).

    Condensing the collocation equations G(x_0, X_c) = 0 of the element,
    ∂X_c/∂x_0 = −(∂G/∂X_c)⁻¹ ∂G/∂x_0, gives φ = ∂x_end/∂x_0 = D_0 I + Σ_j D_j ∂x_j/∂x_0: the
    exact Jacobian of the collocation (implicit Runge–Kutta) step. The linear solve is symbolic
    (QR in SX), fine for n·d up to a few tens.

    Parameters
    ----------
    system : PeriodicSystem
        The system (the Function is cached on it).
    degree : int
        Collocation points per element.
    scheme : {"legendre", "radau"}
        Collocation point family.
    """

    def build() -> ca.Function:
        el = collocation_element(system, degree, scheme)
        n = system.n_x
        xe, t0, h, p = el.sx_in()
        defect, _ = el(xe, t0, h, p)
        cs = collocation_scheme(degree, scheme)
        xv = ca.vec(xe)
        jac = ca.jacobian(defect, xv)
        j0, jc = jac[:, :n], jac[:, n:]
        dxc = -ca.solve(jc, j0)  # (n d, n)
        phi = cs.D[0] * ca.SX.eye(n)
        for j in range(cs.degree):
            phi = phi + cs.D[j + 1] * dxc[j * n:(j + 1) * n, :]
        return ca.Function(
            f"{system.name}_colloc_phi_{scheme}{cs.degree}", [xe, t0, h, p], [phi],
            ["xe", "t0", "h", "p"], ["phi"])

    return system.cached(("collocation_transition", int(degree), scheme), build)


# --------------------------------------------------------------------------- the result
@dataclass(frozen=True, eq=False, kw_only=True, repr=False)
class CollocationOrbit(Orbit):
    """A periodic orbit found by orthogonal collocation (implements
    :class:`~orni_casadi.orbits.Orbit`).

    Attributes
    ----------
    x0 : ndarray (n,)
        State at ``t0``.
    period : float
        T (the forcing period of a forced system, the solved one of an autonomous system).
    nodes : ndarray (N, n)
        Element start states x_{i,0} at ``times[i]``.
    times : ndarray (N + 1,)
        Element boundaries t0 … t0 + T.
    collocation_states : ndarray (N, d, n)
        States at the collocation points.
    collocation_times : ndarray (N, d)
        Times of the collocation points.
    segment_matrices : ndarray (N, n, n)
        Element transition matrices φ_i = ∂x_{i+1,0}/∂x_{i,0} condensed from the collocation
        equations (exact Jacobians of the discretisation); :func:`orni_casadi.floquet` accepts
        the orbit directly.
    monodromy : ndarray (n, n)
        φ_{N-1} ⋯ φ_0.
    report : NewtonReport
        The Newton iteration (``residuals``, ``iterations``, ``converged``, ``message``,
        ``step_lengths`` are read from it).
    degree, scheme : int, str
        The collocation scheme.
    phase : str or None
        Phase condition (autonomous systems).
    unknowns : int
        Size of the Newton system.
    """

    collocation_states: np.ndarray
    collocation_times: np.ndarray
    degree: int
    scheme: str
    phase: str | None
    unknowns: int = 0

    @property
    def elements(self) -> int:
        """Number of elements N."""
        return self.nodes.shape[0]

    @property
    def discretization(self) -> Collocation:
        """The :class:`~orni_casadi.Collocation` mesh of the orbit."""
        return Collocation(elements=self.elements, degree=self.degree, scheme=self.scheme)

    @property
    def coll_scheme(self) -> CollocationScheme:
        """The :class:`CollocationScheme` of the orbit."""
        return collocation_scheme(self.degree, self.scheme)

    def state_at(self, t: float | Sequence[float] | np.ndarray) -> np.ndarray:
        """States of the collocation polynomial at times ``t`` (wrapped into one period).

        Parameters
        ----------
        t : float or array of float
            Times in the units of the system's time.

        Returns
        -------
        ndarray
            Shape (n,) for a scalar ``t``, else (len(t), n).
        """
        tt = np.asarray(t, dtype=float)
        scalar = tt.ndim == 0
        tt = np.atleast_1d(tt)
        h = self.period / self.elements
        s = np.mod(tt - self.t0, self.period) / h
        idx = np.clip(np.floor(s).astype(int), 0, self.elements - 1)
        loc = s - idx
        ell = self.coll_scheme.basis(loc)  # (M, d + 1)
        xe = np.concatenate([self.nodes[:, None, :], self.collocation_states], axis=1)
        out = np.einsum("mr,mrn->mn", ell, xe[idx])
        return out[0] if scalar else out

    def _trajectory_impl(self, samples: int) -> tuple[np.ndarray, np.ndarray]:
        m = self.elements * samples
        t = self.t0 + self.period * np.arange(m + 1) / m
        x = self.state_at(t[:-1])
        return t, np.vstack([x, x[:1]])

    def to_shooting(self, segments: int = 20, **kw: Any) -> Orbit:
        """One multiple-shooting Newton solve started at this orbit (see ``find_periodic_orbit``).

        Prefer :meth:`shooting_view` (cached, takes a :class:`~orni_casadi.Shooting`).

        Parameters
        ----------
        segments : int
            Shooting segments.
        **kw
            Further keywords of :func:`~orni_casadi.orbits.find_periodic_orbit` (not
            ``period`` or ``t0``, which come from this orbit).
        """
        disc = shooting_from_keywords(kw.pop("discretization", None), segments,
                                      kw.pop("integrator", None),
                                      kw.pop("steps_per_segment", None),
                                      kw.pop("compiled", None))
        return self._solve_shooting(disc, **kw)

    def _solve_shooting(self, disc: Shooting, **options: Any) -> PeriodicOrbit:
        return shooting_view_of(self, disc, **options)

    def describe_discretization(self) -> str:
        """Short text of the mesh, e.g. ``40 elements legendre degree 4``."""
        return self.discretization.describe()


# --------------------------------------------------------------------------- the equations
def collocation_element_jacobian(system: PeriodicSystem, degree: int,
                                 scheme: str = "legendre") -> ca.Function:
    """``element_jac(xe, t0, h, p) -> r, dr_dxe, dr_dt0, dr_dh`` of one element (cached SX).

    ``r = [defect; xend]`` (n (d + 1)) stacks the collocation equations and the element end
    state (see :func:`collocation_element`); the derivatives are AD Jacobians, ``dr_dxe``
    with respect to ``vec(xe)``.

    Parameters
    ----------
    system : PeriodicSystem
        The system (the Function is cached on it).
    degree : int
        Collocation points per element.
    scheme : {"legendre", "radau"}
        Collocation point family.
    """

    def build() -> ca.Function:
        el = collocation_element(system, degree, scheme)
        xe, t0, h, p = el.sx_in()
        defect, xend = el(xe, t0, h, p)
        r = ca.vertcat(defect, xend)
        return ca.Function(
            f"{system.name}_colloc_jac_{scheme}{int(degree)}", [xe, t0, h, p],
            [r, ca.jacobian(r, ca.vec(xe)), ca.jacobian(r, t0), ca.jacobian(r, h)],
            ["xe", "t0", "h", "p"], ["r", "dr_dxe", "dr_dt0", "dr_dh"])

    return system.cached(("collocation_element_jac", int(degree), scheme), build)


class _Collocation(NewtonProblem):
    """The collocation equations of a system on N elements (Functions cached on the system).

    One element Function (value and AD Jacobian blocks) is mapped over the N elements; the
    sparse Newton matrix is assembled from its blocks on a fixed pattern: dense element blocks
    on the diagonal, −I continuity blocks on the (cyclic) super-diagonal, the period column
    and the phase row.
    """

    def __init__(self, system: PeriodicSystem, elements: int, degree: int, scheme: str,
                 phase: str | None):
        self.system, self.N = system, elements
        self.cs = collocation_scheme(degree, scheme)
        self.n, self.d = system.n_x, self.cs.degree
        self.m = self.n * (self.d + 1)
        self.free = system.autonomous
        self.phase = phase
        self.res_map, self.jac_map = system.cached(
            ("collocation_maps", elements, self.d, scheme),
            lambda: (collocation_element(system, self.d, scheme).map(elements),
                     collocation_element_jacobian(system, self.d, scheme).map(elements)))
        self.size = self.m * elements + (1 if self.free else 0)
        self._rows, self._cols = self._pattern()
        wq = np.tile(np.concatenate([[0.0], self.cs.B]), elements) / elements
        self._wq = wq  # quadrature weights of the polynomial nodes over one period

    def _pattern(self) -> tuple[np.ndarray, np.ndarray]:
        n, m, N = self.n, self.m, self.N
        el = np.arange(N)[:, None, None]
        rr, cc = np.meshgrid(np.arange(m), np.arange(m), indexing="ij")
        rows = [(el * m + rr[None]).ravel()]
        cols = [(el * m + cc[None]).ravel()]
        cont = (np.arange(N)[:, None] * m + n * self.d + np.arange(n)[None, :]).ravel()
        nxt = (((np.arange(N) + 1) % N)[:, None] * m + np.arange(n)[None, :]).ravel()
        rows.append(cont)
        cols.append(nxt)
        if self.free:
            rows.append(np.arange(N * m))
            cols.append(np.full(N * m, N * m))
            nph = N * m if self.phase == "integral" else n
            rows.append(np.full(nph, N * m))
            cols.append(np.arange(nph))
        return np.concatenate(rows), np.concatenate(cols)

    def _eval(self, fun: ca.Function, w: np.ndarray, t0: float, p: np.ndarray,
              period: float) -> list[np.ndarray]:
        h = period / self.N
        x = w[: self.m * self.N].reshape(self.N * (self.d + 1), self.n).T
        tb = t0 + h * np.arange(self.N)
        return [np.asarray(o) for o in fun(x, tb[None, :], h, p)]

    def _phase(self, w: np.ndarray, xref: np.ndarray, fref: np.ndarray) -> float:
        x = w[: self.m * self.N].reshape(-1, self.n).T
        if self.phase == "integral":
            return float(np.sum(np.sum((x - xref) * fref, axis=0) * self._wq))
        return float(fref[:, 0] @ (x[:, 0] - xref[:, 0]))

    def setup(self, t0: float, p: np.ndarray, xref: np.ndarray, fref: np.ndarray,
              period: float) -> None:
        """Fix the data of one solve: start time, parameters, phase reference, fixed period."""
        self.t0, self.p, self.xref, self.fref, self.period = t0, p, xref, fref, period

    residual_name = "collocation residuals"

    def admissible(self, w: np.ndarray) -> bool:
        return not self.free or w[-1] > 0

    def residual(self, w: np.ndarray) -> np.ndarray:
        """All residuals: per element [collocation defects; continuity], then the phase."""
        period = float(w[-1]) if self.free else self.period
        defect, xend = self._eval(self.res_map, w, self.t0, self.p, period)
        starts = w[: self.m * self.N].reshape(self.N, self.d + 1, self.n)[:, 0, :]
        cont = xend - np.roll(starts, -1, axis=0).T
        r = np.vstack([defect, cont]).T.ravel()
        return np.append(r, self._phase(w, self.xref, self.fref)) if self.free else r

    def linearize(self, w: np.ndarray) -> Linearization:
        """Residual and sparse Newton matrix (CSC)."""
        period = float(w[-1]) if self.free else self.period
        xref, fref = self.xref, self.fref
        n, m, N = self.n, self.m, self.N
        re, jx, jt, jh = self._eval(self.jac_map, w, self.t0, self.p, period)
        starts = w[: m * N].reshape(N, self.d + 1, n)[:, 0, :]
        re = re.copy()
        re[n * self.d:, :] -= np.roll(starts, -1, axis=0).T
        r = re.T.ravel()
        vals = [jx.reshape(m, N, m).transpose(1, 0, 2).ravel(), -np.ones(N * n)]
        if self.free:
            r = np.append(r, self._phase(w, xref, fref))
            vals.append(((jh + jt * np.arange(N)[None, :]) / N).T.ravel())
            if self.phase == "integral":
                vals.append((fref * self._wq[None, :]).T.ravel())
            else:
                vals.append(fref[:, 0])
        jac = sp.coo_matrix((np.concatenate(vals), (self._rows, self._cols)),
                            shape=(self.size, self.size)).tocsc()
        return Linearization(r, jac)

    def unpack(self, w: np.ndarray) -> tuple[np.ndarray, float | None]:
        n, d, N = self.n, self.d, self.N
        xe = w[: n * (d + 1) * N].reshape(N, d + 1, n)
        return xe, (float(w[-1]) if self.free else None)

    def pack(self, xe: np.ndarray, period: float) -> np.ndarray:
        w = xe.reshape(-1)
        return np.append(w, period) if self.free else w.copy()

    def times(self, t0: float, period: float) -> tuple[np.ndarray, np.ndarray]:
        """Element boundaries (N + 1,) and the times of all polynomial nodes (N, d + 1)."""
        h = period / self.N
        tb = t0 + h * np.arange(self.N + 1)
        return tb, tb[:-1, None] + h * self.cs.nodes[None, :]

    def transition_matrices(self, xe: np.ndarray, t0: float, period: float,
                            p: np.ndarray) -> np.ndarray:
        phi_map = self.system.cached(
            ("collocation_transition_map", self.N, self.d, self.cs.scheme),
            lambda: collocation_transition(self.system, self.d, self.cs.scheme).map(self.N))
        h = period / self.N
        tb = t0 + h * np.arange(self.N)
        xm = xe.transpose(2, 0, 1).reshape(self.n, -1)  # (n, N (d + 1)), element-major
        phi = np.asarray(phi_map(xm, tb[None, :], h, p))
        return phi.reshape(self.n, self.N, self.n).transpose(1, 0, 2)


def _reference(col: _Collocation, xe: np.ndarray, t0: float, period: float,
               p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Reference states and flow at all polynomial nodes, both (n, (d + 1) N), element-major."""
    _, tn = col.times(t0, period)
    xc = xe.reshape(-1, col.n).T
    tc = tn.reshape(1, -1)
    f_map = col.system.cached(("f_map", xc.shape[1]), lambda: col.system.f.map(xc.shape[1]))
    return xc, np.asarray(f_map(tc, xc, p))


def _initial_states(system: PeriodicSystem, x0, initial, col: _Collocation, t0: float,
                    period: float) -> np.ndarray:
    """Polynomial node states (N, d + 1, n) from the initial guess."""
    n, d, N = col.n, col.d, col.N
    _, tn = col.times(t0, period)
    if initial is None:
        x0 = check_initial_state(system, x0)
        from ..integrators import simulate

        flat = tn.ravel()
        uniq, inv = np.unique(np.round(flat, 13), return_inverse=True)
        grid = np.append(uniq, t0 + period) if uniq[-1] < t0 + period - 1e-12 else uniq
        with np.errstate(all="ignore"):
            xs = simulate(system, x0, grid)
        bad = np.flatnonzero(~np.all(np.isfinite(xs), axis=1))
        if bad.size:
            tb = float(grid[bad[0]])
            raise GuessDivergedError(
                f"x0: the one-period simulation from x0 = {np.array2string(x0, precision=4)} "
                f"that starts the collocation blew up at t = {tb:.6g} (the state became "
                "non-finite); give an `initial` trajectory (an orbit or a callable t -> x) or "
                "an x0 nearer the orbit",
                time=tb)
        return xs[inv.ravel()].reshape(N, d + 1, n)
    if isinstance(initial, Orbit):
        # Same phase of the cycle: the guess's period may differ from the one sought.
        phase = np.mod(tn.ravel() - t0, period) / period
        return initial.state_at(initial.t0 + phase * initial.period).reshape(N, d + 1, n)
    if callable(initial):
        vals = np.array([np.asarray(initial(float(ti)), dtype=float).reshape(-1)
                         for ti in tn.ravel()])
        if vals.shape != (tn.size, n):
            raise InputError(f"initial: the callable must return ({n},) states, got "
                             f"{vals.shape[1:]}")
        return vals.reshape(N, d + 1, n)
    arr = np.asarray(initial, dtype=float)
    if arr.shape != (N, d + 1, n):
        raise InputError(f"initial: expected an orbit, a callable t -> x or an array "
                         f"({N}, {d + 1}, {n}), got shape {arr.shape}")
    return arr.copy()


def _solve_collocation(system: PeriodicSystem, disc: Collocation, x0: Any, initial: Any,
                       phase: str, t0: float, p: np.ndarray, period: float, tol: float,
                       max_iter: int, strategy: Globalization,
                       callback: Callable[[int, float], None] | None,
                       threshold: float) -> CollocationOrbit:
    """One Newton solve on one mesh, with the error estimate of a solved orbit."""
    col = _Collocation(system, disc.elements, disc.degree, disc.scheme,
                       phase if system.autonomous else None)
    xe = _initial_states(system, x0, initial, col, t0, period)
    if not np.all(np.isfinite(xe)):
        raise InputError("initial: non-finite states in the initial trajectory")
    xref, fref = _reference(col, xe, t0, period, p)
    col.setup(t0, p, xref, fref, period)
    rep = newton_solve(col, col.pack(xe, period), tol=tol, max_iter=max_iter,
                       globalization=strategy, callback=callback)

    xe, per = col.unpack(rep.x)
    period = per if col.free else period
    rep = checked_report(rep, system, xe[:, 0, :], period, t0)
    tb, tn = col.times(t0, period)
    with np.errstate(all="ignore"):
        phi = col.transition_matrices(xe, t0, period, p)
    estimate = (reference_error_estimate(system, xe[:, 0, :], period, t0, p_values=p,
                                         threshold=threshold, label="element boundaries")
                if rep.converged else None)
    return CollocationOrbit(
        system=system, x0=xe[0, 0].copy(), period=float(period), nodes=xe[:, 0, :].copy(),
        times=tb, collocation_states=xe[:, 1:, :].copy(), collocation_times=tn[:, 1:],
        segment_matrices=phi, monodromy=monodromy_from_factors(phi), report=rep,
        degree=col.d, scheme=disc.scheme, phase=col.phase, tol=float(tol), p_values=p.copy(),
        unknowns=col.size, error_estimate=estimate,
    )


def find_periodic_orbit_collocation(
    system: PeriodicSystem,
    x0: Sequence[float] | np.ndarray | None = None,
    *,
    period: float | None = None,
    discretization: Discretization | str | None = None,
    elements: int | None = None,
    degree: int | None = None,
    scheme: str | None = None,
    phase: str = "integral",
    t0: float = 0.0,
    tol: float = 1e-10,
    max_iter: int = 50,
    line_search: bool | str | Globalization = "dogleg",
    min_step: float | None = None,
    error_threshold: float | None = None,
    raise_on_failure: bool = False,
    initial: Orbit | Callable | np.ndarray | None = None,
    callback: Callable[[int, float], None] | None = None,
) -> CollocationOrbit:
    """Find a periodic orbit by orthogonal collocation and Newton's method.

    Parameters
    ----------
    system : PeriodicSystem
        Forced (fixed ``system.period``) or autonomous (period unknown).
    x0 : array (n,), optional
        Guess of the state at ``t0``; the initial trajectory is a simulation of one period
        from it (rk8). Not needed when ``initial`` is given.
    period : float, optional
        Guess of the period (autonomous systems; taken from ``initial`` if omitted). Forced
        systems: omit it or give ``system.period``.
    discretization : Collocation or "collocation", optional
        The mesh and scheme; default ``Collocation()`` (40 elements, degree 4, Legendre).
    elements : int, optional
        Shorthand for ``Collocation(elements=…)``: number of elements N (equal length T/N).
    degree : int, optional
        Shorthand for ``Collocation(degree=…)``: collocation points d per element.
    scheme : {"legendre", "radau"}, optional
        Shorthand for ``Collocation(scheme=…)``: Gauss–Legendre (order 2d, the default) or
        Radau IIA points (order 2d − 1, stiffly accurate: better when the orbit has very fast
        contracting directions).
    phase : {"integral", "poincare"}
        Phase condition of an autonomous orbit, relative to the initial trajectory: AUTO's
        integral condition (robust for poor guesses) or a Poincaré plane at ``t0``.
    t0 : float
        Start time (forced systems: the phase of the forcing).
    tol : float
        Convergence when ‖r‖₂ ≤ tol (all collocation, continuity and phase residuals).
    max_iter : int
        Maximum Newton iterations.
    line_search : bool, str or Globalization
        ``"dogleg"`` (default): trust region; ``True`` or ``"armijo"``: Armijo backtracking on
        ½‖r‖²; ``False``: full Newton steps; or a globalisation object (see
        :mod:`orni_casadi.orbits.newton`).
    min_step : float, optional
        Smallest step of the Armijo line search before it gives up (default 2⁻¹²); only
        with ``line_search="armijo"`` or True (given with the dogleg trust region, the
        default, it raises :class:`~orni_casadi.errors.InputError`).
    error_threshold : float, optional
        Largest accepted estimated error relative to the orbit's scale (default
        :data:`~orni_casadi.orbits.base.ERROR_THRESHOLD`, ``inf`` accepts any). The estimate
        (:func:`~orni_casadi.orbits.shooting.reference_error_estimate` on the element
        boundaries) above it makes the solve a failure, unless ``Collocation(refine=True)``
        finds a mesh that meets it.
    raise_on_failure : bool
        Raise :class:`ConvergenceError` instead of returning a non-converged orbit.
    initial : Orbit, callable or array (N, d + 1, n), optional
        Initial trajectory: an orbit (re-sampled on the new mesh; a shooting orbit through a
        periodic cubic spline), a callable ``t -> x`` or the polynomial node states.
    callback : callable, optional
        ``callback(iteration, residual_norm)`` after each iteration.

    Returns
    -------
    CollocationOrbit
        Check ``converged``; a non-converged orbit carries the last iterate and ``message``.
    """
    check_system(system)
    disc = collocation_from_keywords(discretization, elements, degree, scheme)
    tol, max_iter, strategy = newton_options(tol, max_iter, line_search, min_step)
    if phase not in PHASE_CONDITIONS:
        raise InputError(f"phase: expected one of {PHASE_CONDITIONS}, got {phase!r}")
    if x0 is None and initial is None:
        raise InputError("x0: give a guess of the initial state, or an `initial` trajectory")
    if system.autonomous and period is None and isinstance(initial, Orbit):
        period = initial.period
    period = check_period(system, period)

    threshold = check_error_threshold(error_threshold)
    t0 = float(t0)
    p = np.asarray(system.p_values, dtype=float)
    orbit = _solve_collocation(system, disc, x0, initial, phase, t0, p, period, tol, max_iter,
                               strategy, callback, threshold)
    tried = [disc.elements]
    while (disc.refine and orbit.converged and not orbit.error_estimate.acceptable
           and disc.elements < disc.max_elements):
        est = orbit.error_estimate
        order = 2 * disc.degree if disc.scheme == "legendre" else 2 * disc.degree - 1
        ratio = est.relative / (0.1 * threshold) if np.isfinite(est.relative) else 16.0
        factor = min(max(ratio ** (1.0 / order), 1.5), 8.0)
        disc = disc.with_(elements=min(int(np.ceil(disc.elements * factor)), disc.max_elements))
        tried.append(disc.elements)
        orbit = _solve_collocation(system, disc, None, orbit, phase, t0, p,
                                   orbit.period if system.autonomous else period, tol,
                                   max_iter, strategy, callback, threshold)
    if len(tried) > 1:
        from dataclasses import replace

        note = f" (mesh refined: {' -> '.join(map(str, tried))} elements)"
        orbit = replace(orbit, report=replace(orbit.report,
                                              message=orbit.report.message + note))
    est = orbit.error_estimate
    if orbit.converged and est is not None and not est.acceptable:
        from dataclasses import replace

        msg = (f"the collocation equations are solved (|r| = {orbit.residuals[-1]:.1e}) but "
               f"the estimated error of the orbit is {est.relative:.1e} relative (period "
               f"{est.period:.1e}, states {est.states:.1e}; {est.method}) > error_threshold = "
               f"{threshold:.1e}: use more elements or a higher degree "
               f"(Collocation(elements={2 * orbit.elements}), or refine=True), or a larger "
               "error_threshold if this accuracy is enough")
        orbit = replace(orbit, report=replace(orbit.report, converged=False, message=msg))
    if raise_on_failure:
        orbit.raise_if_failed()
    return orbit
