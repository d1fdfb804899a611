"""Periodic orbits by orthogonal collocation and Newton's method (the AUTO / MatCont method).

The period [t0, t0 + T] is cut into N elements of lengths h_i = s_i T (uniform: h = T/N). On
element i the state is the Lagrange polynomial through the element start x_{i,0} and the
states x_{i,1} … x_{i,d} at the collocation points τ_1 … τ_d ∈ (0, 1] (Gauss–Legendre or
Radau IIA points from ``casadi.collocation_points``). Conditions, for every element:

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

Globalisation and starts (as multiple shooting): the dogleg trust region; for a poor guess
settling (``settle="auto"``) and then a converged multiple-shooting orbit of the guess
(``Collocation(start="auto")``); a failure names every attempt.

Mesh adaptation (as AUTO): non-uniform meshes that equidistribute de Boor's indicator (the
jumps of the d-th derivative of the polynomial between elements), the element count predicted
from the error estimate and the order, the solution interpolated onto the new mesh (mesh
continuation), until the estimated errors of the period, the states and the multipliers meet
``Collocation(rtol=…, atol=…)`` (``refine=True``, or by default when the given mesh fails the
gross-error guard ``error_threshold``).

Weaknesses: a local method (continuation runs on the orbit's shooting view); the Newton
matrix has n·(d+1)·N unknowns, so each iteration costs more than multiple shooting with few
segments; the adaptation needs a first solve on the given mesh (a mesh far too coarse for
the orbit is re-solved from the guess on a finer uniform mesh).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from functools import lru_cache
from typing import Any

import casadi as ca
import numpy as np
import scipy.sparse as sp

from ..discretization import (
    COLLOCATION_STARTS,
    Collocation,
    Discretization,
    Shooting,
    collocation_from_keywords,
    shooting_from_keywords,
)
from ..errors import GuessDivergedError, InputError
from ..system import PeriodicSystem
from .base import (
    ErrorEstimate,
    Orbit,
    check_error_threshold,
    check_initial_state,
    check_period,
    check_system,
    monodromy_from_factors,
)
from .degenerate import checked_report
from .newton import Globalization, Linearization, NewtonProblem, newton_options, newton_solve
from .shooting import PeriodicOrbit, check_settle, reference_error_estimate, shooting_view_of

__all__ = [
    "COLLOCATION_SCHEMES",
    "PHASE_CONDITIONS",
    "CollocationOrbit",
    "CollocationScheme",
    "adapted_mesh",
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
    mesh: tuple[float, ...] | None = None

    @property
    def elements(self) -> int:
        """Number of elements N."""
        return self.nodes.shape[0]

    @property
    def discretization(self) -> Collocation:
        """The :class:`~orni_casadi.Collocation` mesh of the orbit (its non-uniform ``mesh``
        when adapted; pass it to the IPOPT formulations to keep the mesh)."""
        return Collocation(elements=self.elements, degree=self.degree, scheme=self.scheme,
                           mesh=self.mesh)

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
        if self.mesh is None:
            h = self.period / self.elements
            s = np.mod(tt - self.t0, self.period) / h
            idx = np.clip(np.floor(s).astype(int), 0, self.elements - 1)
            loc = s - idx
        else:
            frac = np.mod(tt - self.t0, self.period) / self.period
            bounds = np.asarray(self.mesh)
            idx = np.clip(np.searchsorted(bounds, frac, side="right") - 1, 0,
                          self.elements - 1)
            loc = (frac - bounds[idx]) / (bounds[idx + 1] - bounds[idx])
        ell = self.coll_scheme.basis(loc)  # (M, d + 1)
        xe = np.concatenate([self.nodes[:, None, :], self.collocation_states], axis=1)
        out = np.einsum("mr,mrn->mn", ell, xe[idx])
        return out[0] if scalar else out

    def _trajectory_impl(self, samples: int) -> tuple[np.ndarray, np.ndarray]:
        if self.mesh is None:
            m = self.elements * samples
            t = self.t0 + self.period * np.arange(m + 1) / m
        else:  # ``samples`` equally spaced points per element
            tb = self.times
            t = (tb[:-1, None] + np.diff(tb)[:, None] * np.arange(samples)[None, :] / samples)
            t = np.append(t.ravel(), tb[-1])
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
                 phase: str | None, mesh: Sequence[float] | None = None):
        self.system, self.N = system, elements
        # Non-uniform mesh: element lengths s_i T and starts τ_i T (fractions of the period).
        self.mesh = None if mesh is None else np.asarray(mesh, dtype=float)
        if self.mesh is not None and self.mesh.size != elements + 1:
            raise InputError(f"mesh: expected {elements + 1} element boundaries, got "
                             f"{self.mesh.size}")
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
        wq = np.concatenate([[0.0], self.cs.B])
        if self.mesh is None:
            wq = np.tile(wq, elements) / elements
        else:
            wq = (np.diff(self.mesh)[:, None] * wq[None, :]).ravel()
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

    def _lengths(self, t0: float, period: float) -> tuple[float | np.ndarray, np.ndarray]:
        """Element lengths (a number, or a (1, N) row for a non-uniform mesh) and starts."""
        if self.mesh is None:
            h = period / self.N
            return h, t0 + h * np.arange(self.N)
        return period * np.diff(self.mesh)[None, :], t0 + period * self.mesh[:-1]

    def _eval(self, fun: ca.Function, w: np.ndarray, t0: float, p: np.ndarray,
              period: float) -> list[np.ndarray]:
        h, tb = self._lengths(t0, period)
        x = w[: self.m * self.N].reshape(self.N * (self.d + 1), self.n).T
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
            if self.mesh is None:
                vals.append(((jh + jt * np.arange(N)[None, :]) / N).T.ravel())
            else:  # t_i = t0 + τ_i T, h_i = s_i T
                vals.append((jh * np.diff(self.mesh)[None, :]
                             + jt * self.mesh[None, :-1]).T.ravel())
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
        if self.mesh is None:
            h = period / self.N
            tb = t0 + h * np.arange(self.N + 1)
            return tb, tb[:-1, None] + h * self.cs.nodes[None, :]
        tb = t0 + period * self.mesh
        tb[-1] = t0 + period
        return tb, tb[:-1, None] + np.diff(tb)[:, None] * self.cs.nodes[None, :]

    def transition_matrices(self, xe: np.ndarray, t0: float, period: float,
                            p: np.ndarray) -> np.ndarray:
        phi_map = self.system.cached(
            ("collocation_transition_map", self.N, self.d, self.cs.scheme),
            lambda: collocation_transition(self.system, self.d, self.cs.scheme).map(self.N))
        h, tb = self._lengths(t0, period)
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


#: Newton iterations from the guess of a forced system before the automatic mode settles.
AUTO_FIRST_ITERATIONS = 15
#: Periods of the automatic settling: first, then in addition (as multiple shooting).
AUTO_SETTLE = (8, 32)
#: Largest number of mesh adaptations in one solve.
MAX_ADAPTATIONS = 8


def _order(disc: Collocation) -> int:
    """Order of the scheme at the element boundaries (2d Gauss, 2d − 1 Radau)."""
    return 2 * disc.degree if disc.scheme == "legendre" else 2 * disc.degree - 1


@dataclass(eq=False)
class _Run:
    """One collocation solve: its checked inputs, the Newton attempts made and the notes."""

    system: PeriodicSystem
    phase: str
    t0: float
    p: np.ndarray
    period: float
    tol: float
    max_iter: int
    strategy: Globalization
    callback: Callable[[int, float], None] | None
    threshold: float
    attempts: list[tuple[str, CollocationOrbit]] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    start_note: str = ""

    def problem(self, disc: Collocation) -> _Collocation:
        """The collocation equations on the mesh of ``disc``."""
        return _Collocation(self.system, disc.elements, disc.degree, disc.scheme,
                            self.phase if self.system.autonomous else None, disc.mesh)

    def states(self, disc: Collocation, x0: Any, initial: Any, period: float) -> np.ndarray:
        """Polynomial node states (N, d + 1, n) on the mesh of ``disc`` from a guess."""
        xe = _initial_states(self.system, x0, initial, self.problem(disc), self.t0, period)
        if not np.all(np.isfinite(xe)):
            raise InputError("initial: non-finite states in the initial trajectory")
        return xe

    def solve(self, disc: Collocation, xe: np.ndarray, period: float, iterations: int,
              what: str | None = None) -> CollocationOrbit:
        """Newton from node states ``xe`` on the mesh of ``disc`` (no error estimate yet);
        recorded as an attempt named ``what`` when given."""
        system, t0, p = self.system, self.t0, self.p
        col = self.problem(disc)
        xref, fref = _reference(col, xe, t0, period, p)
        col.setup(t0, p, xref, fref, period)
        rep = newton_solve(col, col.pack(xe, period), tol=self.tol, max_iter=iterations,
                           globalization=self.strategy, callback=self.callback)
        xe, per = col.unpack(rep.x)
        period = per if col.free else period
        rep = checked_report(rep, system, xe[:, 0, :], period, t0)
        tb, tn = col.times(t0, period)
        with np.errstate(all="ignore"):
            phi = col.transition_matrices(xe, t0, period, p)
        orbit = CollocationOrbit(
            system=system, x0=xe[0, 0].copy(), period=float(period), nodes=xe[:, 0, :].copy(),
            times=tb, collocation_states=xe[:, 1:, :].copy(), collocation_times=tn[:, 1:],
            segment_matrices=phi, monodromy=monodromy_from_factors(phi), report=rep,
            degree=col.d, scheme=disc.scheme, phase=col.phase, tol=float(self.tol),
            p_values=p.copy(), unknowns=col.size, mesh=disc.mesh)
        if what is not None:
            self.attempts.append((what, orbit))
        return orbit

    def estimate(self, orbit: CollocationOrbit, disc: Collocation, target: bool
                 ) -> ErrorEstimate:
        """The error estimate of a solved orbit (with its ratio to the accuracy target)."""
        est = reference_error_estimate(
            self.system, orbit.nodes, orbit.period, self.t0, p_values=self.p,
            threshold=self.threshold, label="element boundaries",
            times=None if orbit.mesh is None else orbit.times,
            factors=orbit.segment_matrices)
        if not target:
            return est
        xmax = float(np.max(np.abs(orbit.nodes)))
        ratios = [est.states / (disc.atol + disc.rtol * xmax)]
        if self.system.autonomous:
            ratios.append(est.period / (disc.rtol * orbit.period))
        if not np.isnan(est.multipliers):
            with np.errstate(all="ignore"):
                mu = np.max(np.abs(np.linalg.eigvals(orbit.monodromy)))
            ratios.append(est.multipliers / (disc.atol + disc.rtol * max(1.0, float(mu))))
        ratio = float(max(ratios))
        return replace(est, target_ratio=ratio if np.isfinite(ratio) else np.inf)


def adapted_mesh(orbit: CollocationOrbit, elements: int | None = None) -> tuple[float, ...]:
    """A mesh that equidistributes de Boor's error indicator of a collocation orbit.

    The d-th derivative of the collocation polynomial is constant on each element; its jumps
    between neighbours, divided by the mean of their lengths, approximate the (d + 1)-th
    derivative of the solution at the boundaries (de Boor; AUTO's mesh adaptation). The new
    boundaries equidistribute ∫ |x^(d+1)|^(1/(d+1)) dt (states scaled by their amplitude),
    which equidistributes the local error h^(d+1) |x^(d+1)| of the elements.

    Parameters
    ----------
    orbit : CollocationOrbit
        A solved orbit (any mesh).
    elements : int, optional
        Number of elements of the new mesh (default the orbit's).

    Returns
    -------
    tuple of float
        N + 1 element boundaries as fractions of the period, 0 … 1 (``Collocation(mesh=…)``).
    """
    n_new = orbit.elements if elements is None else int(elements)
    if n_new < 1:
        raise InputError(f"elements: expected a positive integer, got {elements!r}")
    cs = orbit.coll_scheme
    d = cs.degree
    pts = cs.nodes
    # d-th derivative of ℓ_r in local time: d! / Π_{q≠r} (τ_r − τ_q), a constant.
    w = np.array([np.prod([1.0 / (pts[r] - pts[q]) for q in range(d + 1) if q != r])
                  for r in range(d + 1)]) * float(np.prod(np.arange(1, d + 1)))
    xe = np.concatenate([orbit.nodes[:, None, :], orbit.collocation_states], axis=1)
    tb = orbit.times
    h = np.diff(tb)
    deriv = np.einsum("r,irn->in", w, xe) / h[:, None] ** d  # (N, n)
    amp = np.max(np.abs(xe), axis=(0, 1))
    amp = np.maximum(amp, 1e-3 * max(float(np.max(amp)), 1e-300))
    hb = 0.5 * (h + np.roll(h, -1))
    jump = np.max(np.abs(np.roll(deriv, -1, axis=0) - deriv) / amp[None, :], axis=1) / hb
    theta = 0.5 * (jump + np.roll(jump, 1))  # element i: boundaries i and i + 1
    dens = theta ** (1.0 / (d + 1))
    dens = 0.5 * dens + 0.25 * (np.roll(dens, 1) + np.roll(dens, -1))  # mild smoothing
    total = float(np.sum(dens * h))
    if not np.isfinite(total) or total <= 0:
        return tuple(np.linspace(0.0, 1.0, n_new + 1))
    dens = dens + 0.05 * total / orbit.period  # a floor: no element longer than 20 T / N
    cum = np.concatenate([[0.0], np.cumsum(dens * h)])
    new_t = np.interp(np.linspace(0.0, cum[-1], n_new + 1), cum, tb - tb[0])
    frac = new_t / orbit.period
    frac[0], frac[-1] = 0.0, 1.0
    return tuple(float(v) for v in frac)


def _next_elements(disc: Collocation, ratio: float) -> int:
    """Elements of the next mesh: the target ratio's prediction from the order of the scheme
    (with a margin), 1.25 to 4 times the current number (from a uniform mesh at most twice),
    at most ``max_elements``."""
    n = disc.elements
    # From a uniform mesh the redistribution alone gains much: at most twice the elements.
    cap = 2.0 if disc.uniform else 4.0
    factor = (2.0 * ratio) ** (1.0 / _order(disc)) if np.isfinite(ratio) else cap
    return int(min(max(np.ceil(n * min(max(factor, 1.25), cap)), n + 1), disc.max_elements))


def _settled(system: PeriodicSystem, state: np.ndarray, t0: float, period: float,
             p: np.ndarray, periods: int) -> np.ndarray | None:
    """The state after ``periods`` periods of error-controlled rk8 simulation (None: blew
    up)."""
    from ..integrators import segment_map
    from .shooting import choose_steps, settled_state

    disc = Shooting()
    steps, _ = choose_steps(system, disc, state, t0, period, p)
    return settled_state(system, segment_map(system, "rk8", steps), state, t0, period,
                          disc.segments, p, periods)


def _from_shooting(run: _Run, disc: Collocation, state: np.ndarray, period: float,
                   settle: int | str) -> CollocationOrbit | None:
    """Collocation started on a converged multiple-shooting orbit of the guess (None, with a
    note, when shooting does not converge either)."""
    from .shooting import find_periodic_orbit_shooting

    try:
        sh = find_periodic_orbit_shooting(
            run.system, state, discretization=Shooting(),
            period=period if run.system.autonomous else None, t0=run.t0, tol=run.tol,
            max_iter=max(run.max_iter, 10), line_search=run.strategy, settle=settle,
            error_threshold=np.inf)
    except GuessDivergedError as exc:
        run.notes.append(f"multiple shooting: {exc}")
        return None
    if not sh.converged:
        run.notes.append(f"multiple shooting did not converge ({sh.message.split('. Try')[0]})")
        return None
    xe = run.states(disc, None, sh, sh.period)
    return run.solve(disc, xe, sh.period, run.max_iter,
                     "Newton from the multiple-shooting orbit of the guess")


def _newton_stage(run: _Run, disc: Collocation, x0: Any, initial: Any, settle: int | str,
                  start: str) -> CollocationOrbit:
    """Newton on the first mesh from the guess, after settling and from a shooting orbit, as
    ``settle`` and ``start`` say; the converged attempt or the best one with a message naming
    every attempt."""
    system, period = run.system, run.period
    xe = run.states(disc, x0, initial, period)
    state = xe[0, 0].copy()
    orbit = None
    if start != "shooting":
        can_settle = settle == "auto" and run.max_iter >= 10
        if isinstance(settle, int) and settle > 0:
            settled = _settled(system, state, run.t0, period, run.p, settle)
            if settled is None:
                raise GuessDivergedError(
                    f"settle: the {settle}-period simulation from x0 = "
                    f"{np.array2string(state, precision=4)} blew up; give fewer periods or "
                    "an x0 nearer the orbit")
            orbit = run.solve(disc, run.states(disc, settled, None, period), period,
                              run.max_iter, f"Newton after settling {settle} periods")
        else:
            first = (min(run.max_iter, AUTO_FIRST_ITERATIONS)
                     if can_settle and not system.autonomous else run.max_iter)
            orbit = run.solve(disc, xe, period, first, "Newton from the guess")
        if can_settle and not orbit.converged:
            done, cur = 0, state
            for periods in AUTO_SETTLE:
                cur = _settled(system, cur, run.t0, period, run.p, periods)
                done += periods
                if cur is None:
                    run.notes.append(f"settling blew up within {done} periods")
                    break
                try:
                    xs = run.states(disc, cur, None, period)
                except GuessDivergedError:
                    run.notes.append(f"the simulation after settling {done} periods blew up")
                    break
                orbit = run.solve(disc, xs, period, run.max_iter,
                                  f"Newton after settling {done} periods")
                if orbit.converged:
                    break
    if (orbit is None or not orbit.converged) and start in ("auto", "shooting") and (
            start == "shooting" or run.max_iter >= 10):
        found = _from_shooting(run, disc, state, period, settle)
        orbit = found if found is not None else orbit
    if orbit is not None and orbit.converged:
        if len(run.attempts) > 1 or start == "shooting":
            what = run.attempts[-1][0]
            first = run.attempts[0][1].message if len(run.attempts) > 1 else ""
            run.start_note = f" ({what}" + (f"; Newton from the guess stopped: {first})"
                                            if first else ")")
            orbit = _with_message(orbit, True, orbit.message + run.start_note)
        return orbit
    attempts = run.attempts
    if not attempts:  # only shooting was tried, and it failed
        msg = f"not converged; {'; '.join(run.notes)}"
        return _with_message(orbit, False, msg) if orbit is not None else _failed(
            run, disc, xe, msg)
    best = min((o for _, o in attempts), key=lambda o: o.residuals[-1]
               if np.isfinite(o.residuals[-1]) else np.inf)
    tried = "; ".join(f"{what} ({run.strategy.describe()}): {o.message}"
                      for what, o in attempts)
    hint = ("a better guess (x0 nearer the orbit, or an `initial` trajectory), more elements "
            f"(Collocation(elements={2 * disc.elements})), start='shooting', or a continuation "
            "from a known orbit")
    msg = (f"not converged; tried {tried}. Best |r| = {best.residuals[-1]:.3e}"
           + (f"; {'; '.join(run.notes)}" if run.notes else "") + f". Try {hint}")
    return _with_message(best, False, msg)


def _failed(run: _Run, disc: Collocation, xe: np.ndarray, msg: str) -> CollocationOrbit:
    """A non-converged orbit at the guess (no Newton step), carrying ``msg``."""
    orbit = run.solve(disc, xe, run.period, 0)
    return _with_message(orbit, False, msg)


def _with_message(orbit: CollocationOrbit, converged: bool, message: str) -> CollocationOrbit:
    return replace(orbit, report=replace(orbit.report, converged=converged, message=message))


def _adapt(run: _Run, disc: Collocation, orbit: CollocationOrbit, est: ErrorEstimate,
           guess: tuple[Any, Any]) -> tuple[CollocationOrbit, ErrorEstimate, Collocation,
                                             list[str]]:
    """Mesh adaptation until the estimate meets the accuracy target: each new mesh
    equidistributes de Boor's indicator with the element count the estimate predicts, the
    solution interpolated onto it starts Newton (mesh continuation). An orbit too coarse to
    continue from (above the gross-error guard) is re-solved from the guess ``(x0,
    initial)`` on a uniform mesh of the new size instead."""
    tried = [f"{disc.elements}"]
    for _ in range(MAX_ADAPTATIONS):
        if est.meets_target or disc.elements >= disc.max_elements and not disc.uniform:
            break
        n_new = _next_elements(disc, est.target_ratio)
        new_disc = disc.with_(mesh=adapted_mesh(orbit, n_new))
        xe = run.states(new_disc, None, orbit, orbit.period)
        new = run.solve(new_disc, xe, orbit.period, run.max_iter)
        label = f"{n_new} adapted"
        if not new.converged and not est.acceptable:
            new_disc = disc.with_(elements=n_new)
            new = run.solve(new_disc, run.states(new_disc, *guess, run.period), run.period,
                            run.max_iter)
            label = f"{n_new} uniform"
        if not new.converged:
            run.notes.append(f"the re-solve on {label} elements did not converge "
                             f"({new.message})")
            break
        new_est = run.estimate(new, new_disc, True)
        tried.append(label)
        if not np.isfinite(new_est.relative) and np.isfinite(est.relative):
            run.notes.append(f"no error estimate on {n_new} adapted elements")
            break
        orbit, est, disc = new, new_est, new_disc
    return orbit, est, disc, tried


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
    settle: int | str = "auto",
    start: str | None = None,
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
        Guard against gross errors: the largest accepted estimated error relative to the
        orbit's scale (default :data:`~orni_casadi.orbits.base.ERROR_THRESHOLD`, ``inf``
        accepts any). The estimate
        (:func:`~orni_casadi.orbits.shooting.reference_error_estimate` on the element
        boundaries) above it makes the solve a failure, unless mesh adaptation
        (``Collocation(refine=None)``, the default, or True) finds a mesh that meets it.
        The accuracy target of the adaptation is ``Collocation(rtol=…, atol=…)``.
    raise_on_failure : bool
        Raise :class:`ConvergenceError` instead of returning a non-converged orbit.
    initial : Orbit, callable or array (N, d + 1, n), optional
        Initial trajectory: an orbit (re-sampled on the new mesh; a shooting orbit through a
        periodic cubic spline), a callable ``t -> x`` or the polynomial node states.
    callback : callable, optional
        ``callback(iteration, residual_norm)`` after each iteration.
    settle : int or "auto"
        Periods of plain simulation (error-controlled rk8) from the guess before Newton
        starts. ``"auto"`` (default): Newton from the guess first (for a forced system at most
        15 iterations when ``max_iter`` allows settling); if that fails and ``max_iter`` ≥ 10,
        Newton again after settling 8 and then 40 periods, as multiple shooting does.
    start : {"auto", "guess", "shooting"}, optional
        Overrides ``Collocation(start=…)``: ``"auto"`` the guess and settling first, then
        collocation from a converged multiple-shooting orbit of the guess if they fail;
        ``"guess"`` never shooting; ``"shooting"`` shooting first.

    Returns
    -------
    CollocationOrbit
        Check ``converged``; a non-converged orbit carries the best iterate and a ``message``
        naming every attempt. ``error_estimate`` holds the estimated errors of the period,
        the states and the multipliers and (``target_ratio``) their ratio to the accuracy
        target; a refined orbit's ``mesh`` is its non-uniform mesh.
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
    settle = check_settle(settle)
    start = disc.start if start is None else start
    if start not in COLLOCATION_STARTS:
        raise InputError(f"start: expected one of {COLLOCATION_STARTS}, got {start!r}")
    run = _Run(system, phase, float(t0), np.asarray(system.p_values, dtype=float), period, tol,
               max_iter, strategy, callback, threshold)
    orbit = _newton_stage(run, disc, x0, initial, settle, start)
    if not orbit.converged:
        if raise_on_failure:
            orbit.raise_if_failed()
        return orbit
    adapt = disc.refine is True
    est = run.estimate(orbit, disc, disc.refine is not False)
    if disc.refine is None and not est.acceptable:
        adapt = True  # automatic: the given mesh fails the gross-error guard
    tried: list[str] = []
    if adapt:
        orbit, est, disc, tried = _adapt(run, disc, orbit, est, (x0, initial))
    orbit = replace(orbit, error_estimate=est)
    note = run.start_note if len(tried) > 1 else ""
    if len(tried) > 1:
        note += f" (mesh refined: {' -> '.join(tried)} elements"
        if not est.meets_target:
            note += (f"; the accuracy target rtol = {disc.rtol:.0e}, atol = {disc.atol:.0e} "
                     f"is not met: estimate {est.target_ratio:.1e} × target")
        note += ")"
    if run.notes and adapt:
        note += f" ({'; '.join(run.notes)})"
    if note:
        orbit = _with_message(orbit, orbit.converged, orbit.message + note)
    if not est.acceptable:
        more = (f"Collocation(elements={2 * orbit.elements}), refine=True"
                if disc.refine is False else
                f"Collocation(elements={2 * orbit.elements}), max_elements > "
                f"{disc.max_elements}")
        msg = (f"the collocation equations are solved (|r| = {orbit.residuals[-1]:.1e}) but "
               f"the estimated error of the orbit is {est.relative:.1e} relative (period "
               f"{est.period:.1e}, states {est.states:.1e}; {est.method}) > error_threshold = "
               f"{threshold:.1e}: use more elements or a higher degree ({more}), or a larger "
               "error_threshold if this accuracy is enough" + note)
        orbit = _with_message(orbit, False, msg)
    if raise_on_failure:
        orbit.raise_if_failed()
    return orbit
