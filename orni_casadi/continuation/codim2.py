"""Curves of special points (LPC, PD, NS) of periodic orbits in two parameters.

Forced orbits (the period T(p) is given by the system): pseudo-arclength continuation of the
minimally augmented system (Govaerts; Kuznetsov, *Elements of Applied Bifurcation Theory*,
Sec. 10.2; AUTO and MatCont do the same). Unknowns z = (x0, p1, p2) ∈ R^{n+2}; equations

    P(x0; p) − x0 = 0,    g(z) = 0,

with P the period map composed of the orbit's own shooting segments (same integrator, steps
and grid t0 + k·T(p)/N, so a forcing frequency can be either parameter) and g from the
bordered system [[A, b], [cᵀ, 0]] [v; g] = [0; 1], where A = M − I (LPC), M + I (PD) or the
bialternate product M⊙M − I (NS, size n(n−1)/2, eigenvalues μ_i μ_j, i < j), M = ∂P/∂x0. The
gradient g_z = −wᵀ A_z v (w from the adjoint bordered system) is the AD gradient of wᵀ A(z) v
with v, w frozen, one cached CasADi Function per kind. The borders b, c are reset to the
latest left/right null vectors after every accepted point. The tangent is the null vector of
the (n+1)×(n+2) Jacobian; the shared Newton driver (dense solves, full steps, converged on the
step ‖Δz‖∞ ≤ tol·max(1, ‖z‖∞)) corrects on [G(z); τᵀ(z − z_prev) − ds], so the curve passes
folds in either parameter. NS curves report the angle θ of the critical pair e^{±iθ} and stop
at a 1:1 or 1:2 resonance (θ → 0 or π) or where the critical pair becomes real (a neutral
saddle): the curve leaves the NS kind there.

Each point gets its multiple-shooting orbit (one Newton solve from the period map's nodes,
converging in 0–1 iterations) and its periodic-Schur multipliers.

Autonomous orbits (free period): the fallback of stepping the second parameter and
relocating the point in the first one by the secant method on the one-parameter test
function, with full orbit re-solves. Its weakness: it cannot pass a fold with respect to the
second parameter (the run stops there and says so).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ..discretization import Shooting
from ..errors import InputError
from ..orbits.find import find_periodic_orbit
from ..orbits.newton import (
    FullStep,
    Linearization,
    NewtonProblem,
    NewtonReport,
    SingularJacobianError,
    newton_solve,
)
from ..orbits.shooting import ShootingProblem
from ..stability.floquet import floquet
from .branch import Bifurcation, Branch
from .core import is_real, pd_test
from .settings import ContinuationSettings, next_step, resolve_settings

__all__ = ["BifurcationCurve", "continue_bifurcation", "critical_pair", "second_compound"]

#: Where an NS curve stops as a resonance: θ within this of 0 or π [rad].
RESONANCE_ANGLE = 1e-3
#: :func:`continue_bifurcation`'s defaults. ``step``, ``ds_min`` and ``ds_max`` follow from the
#: start: 1 % of max(|p2|, 1), ``|step|``·1e-4 and ``|step|``·10.
CURVE_DEFAULTS = ContinuationSettings(
    max_steps=20, tol=1e-11, max_iter=10, step_growth=((3, 1.5), (4, 1.25)),
    step_shrink=(7, 0.7), ds_min_ratio=1e-4, ds_max_ratio=10.0)


@dataclass(frozen=True, eq=False, repr=False)
class BifurcationCurve(Branch):
    """A two-parameter curve of LPC, PD or NS points (a :class:`Branch` with extras).

    Attributes
    ----------
    angles : ndarray (M,) or None
        NS curves: the angle θ ∈ (0, π) of the critical pair e^{±iθ} at each point [rad];
        None for LPC and PD.
    turns : list of tuple of (int, str)
        Folds of the curve with respect to a parameter: ``(i, name)`` where the tangent's
        component in ``name`` changes sign between points ``i`` and ``i + 1``.
    method : str
        ``"minimally augmented"`` (forced orbits) or ``"relocation"`` (autonomous fallback).
    """

    angles: np.ndarray | None = None
    turns: list = field(default_factory=list)
    method: str = "minimally augmented"

    def to_dict(self) -> dict:
        """:meth:`Branch.to_dict` with ``angles`` (NS; None otherwise), ``turns`` and
        ``method``."""
        out = super().to_dict()
        out["angles"] = None if self.angles is None else [
            float(a) if np.isfinite(a) else None for a in self.angles]
        out["turns"] = [[int(i), str(nm)] for i, nm in self.turns]
        out["method"] = self.method
        return out


# ---------------------------------------------------------------------------- linear algebra
def _pairs(n: int) -> list[tuple[int, int]]:
    return [(i, j) for i in range(1, n) for j in range(i)]


def second_compound(m):
    """The bialternate product M⊙M (the second compound matrix of M).

    Entry ((i, j), (k, h)), i > j, k > h, is the 2×2 minor m_ik m_jh − m_ih m_jk; its
    eigenvalues are the products μ_i μ_j (i < j) of the eigenvalues of M.

    Parameters
    ----------
    m : ndarray (n, n) or casadi MX/SX
        The matrix.

    Returns
    -------
    ndarray or casadi matrix (n(n−1)/2, n(n−1)/2)
    """
    n = m.shape[0]
    idx = _pairs(n)
    if isinstance(m, np.ndarray):
        out = np.empty((len(idx), len(idx)), dtype=m.dtype)
        for r, (i, j) in enumerate(idx):
            for c, (k, h) in enumerate(idx):
                out[r, c] = m[i, k] * m[j, h] - m[i, h] * m[j, k]
        return out
    rows = []
    for i, j in idx:
        rows.append(ca.horzcat(*[m[i, k] * m[j, h] - m[i, h] * m[j, k] for k, h in idx]))
    return ca.vertcat(*rows)


def _a_matrix(kind: str, m):
    """A(M) of the defining system: M − I, M + I or M⊙M − I."""
    if kind == "NS":
        c2 = second_compound(m)
        k = c2.shape[0]
        return c2 - (np.eye(k) if isinstance(m, np.ndarray) else ca.DM.eye(k))
    n = m.shape[0]
    eye = np.eye(n) if isinstance(m, np.ndarray) else ca.DM.eye(n)
    return m - eye if kind == "LPC" else m + eye


def _bordered(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray,
                                                                      float]:
    """v, w and g of [[A, b], [cᵀ, 0]] [v; g] = [0; 1] and its adjoint (same g)."""
    k = a.shape[0]
    big = np.zeros((k + 1, k + 1))
    big[:k, :k], big[:k, k], big[k, :k] = a, b, c
    rhs = np.zeros(k + 1)
    rhs[k] = 1.0
    sol = np.linalg.solve(big, rhs)
    adj = np.linalg.solve(big.T, rhs)
    return sol[:k], adj[:k], float(sol[k])


def critical_pair(kind: str, multipliers: np.ndarray) -> tuple[float, bool]:
    """For NS: the angle θ of the multiplier pair whose product is nearest 1, and whether
    that pair is complex (False: a real pair μ_i μ_j ≈ 1, a neutral saddle).

    Parameters
    ----------
    kind : str
        ``"NS"`` (other kinds return ``(nan, True)``).
    multipliers : ndarray of complex (n,)
        The Floquet multipliers.

    Returns
    -------
    (float, bool)
        θ ∈ [0, π] [rad] and whether the pair is a complex-conjugate one.
    """
    if kind != "NS":
        return float("nan"), True
    mu = np.asarray(multipliers, dtype=complex)
    best, pair = np.inf, (0, 1)
    for i in range(mu.size):
        for j in range(i + 1, mu.size):
            d = abs(mu[i] * mu[j] - 1.0)
            if d < best:
                best, pair = d, (i, j)
    a, b = mu[pair[0]], mu[pair[1]]
    real = bool(is_real(np.array([a]))[0] and is_real(np.array([b]))[0])
    return float(abs(np.angle(a))), not real


# ---------------------------------------------------------------------------- the system
class _Augmented:
    """G(z) = [P(x0; p) − x0; g(z)] of a forced orbit in two parameters, with its Jacobian."""

    def __init__(self, orbit, kind: str, i1: int, i2: int):
        self.kind, self.i1, self.i2 = kind, i1, i2
        self.system = system = orbit.system
        self.n = n = system.n_x
        self.base_p = np.array(orbit.p_values, dtype=float)
        self.t0 = float(orbit.t0)
        sh = orbit.shooting_view()
        self.N = int(sh.segments)
        self.smap = sh.segment_map
        # The grid with the steps the orbit was solved with (not re-chosen per point).
        self.disc = Shooting(segments=self.N, integrator=self.smap.method,
                             steps=self.smap.steps, compiled=self.smap.compiled or False)
        self.tol = float(orbit.tol)
        self.m = n * (n - 1) // 2 if kind == "NS" else n
        # The period enters as T(p) (an expression of p, or a constant); not as its value.
        period = (str(system.period_expression) if system.period_expression is not None
                  else float(system.period))
        key = (self.smap.method, self.smap.steps, self.smap.compiled, self.N, self.t0,
               period, i1, i2)
        self._map = system.cached(("codim2.period_map",) + key, self._build_map)
        self._grad = system.cached(("codim2.g_gradient", kind) + key, self._build_grad)
        self.b = self.c = None

    # ------------------------------------------------------------------ Functions
    def _symbols(self):
        sysm, n = self.system, self.n
        x0, q = ca.MX.sym("x0", n), ca.MX.sym("q", 2)
        z = ca.vertcat(x0, q)  # a valid Function input: a concatenation of symbols
        p = ca.MX.sym("p", sysm.n_p)
        e = np.zeros((sysm.n_p, 2))
        e[self.i1, 0] = e[self.i2, 1] = 1.0
        keep = np.diag(1.0 - e.sum(axis=1))
        pe = ca.mtimes(ca.DM(keep), p) + ca.mtimes(ca.DM(e), q)
        return z, q, p, pe

    def _chain(self, z, pe, sens: bool):
        """The period map along the segments (t_k = t0 + k T(p)/N): end state, nodes, M."""
        n, N = self.n, self.N
        h = self.system.period_function(pe) / N
        x, mono, nodes = z[:n], ca.MX.eye(n), []
        for k in range(N):
            nodes.append(x)
            tk = self.t0 + k * h
            if sens:
                x, phi, _ = self.smap.flow_sens(x, tk, h, pe)
                mono = ca.mtimes(phi, mono)
            else:
                x = self.smap.flow(x, tk, h, pe)
        return x, ca.horzcat(*nodes), mono

    def _build_map(self) -> ca.Function:
        z, q, p, pe = self._symbols()
        _, nodes, mono = self._chain(z, pe, sens=True)
        # ∂P/∂(p1, p2) through the flow alone (including the grid's dependence on T(p)).
        xf, _, _ = self._chain(z, pe, sens=False)
        return ca.Function("codim2_period_map", [z, p],
                           [xf, mono, ca.jacobian(xf, q), nodes],
                           ["z", "p"], ["P", "M", "P_q", "nodes"])

    def _build_grad(self) -> ca.Function:
        z, _, p, pe = self._symbols()
        _, _, mono = self._chain(z, pe, sens=True)
        v = ca.MX.sym("v", self.m)
        w = ca.MX.sym("w", self.m)
        s = ca.dot(w, ca.mtimes(_a_matrix(self.kind, mono), v))
        return ca.Function(f"codim2_{self.kind}_wAv_gradient", [z, p, v, w],
                           [ca.gradient(s, z)], ["z", "p", "v", "w"], ["grad"])

    # ------------------------------------------------------------------ evaluation
    def p_at(self, z: np.ndarray) -> np.ndarray:
        p = self.base_p.copy()
        p[self.i1], p[self.i2] = z[self.n], z[self.n + 1]
        return p

    def period_map(self, z: np.ndarray):
        """P, M, ∂P/∂(p1, p2), nodes (N, n) at z."""
        out = self._map(z, self.base_p)
        return (np.asarray(out[0]).ravel(), np.asarray(out[1]), np.asarray(out[2]),
                np.asarray(out[3]).T)

    def init_borders(self, z: np.ndarray) -> None:
        """b, c: the left and right singular vectors of A's smallest singular value."""
        _, mono, _, _ = self.period_map(z)
        u, _, vt = np.linalg.svd(_a_matrix(self.kind, mono))
        self.b, self.c = u[:, -1].copy(), vt[-1].copy()

    def update_borders(self, v: np.ndarray, w: np.ndarray) -> None:
        self.b, self.c = w / np.linalg.norm(w), v / np.linalg.norm(v)

    def g_gradient(self, z: np.ndarray, v: np.ndarray, w: np.ndarray) -> np.ndarray:
        """g_z = −∇_z (wᵀ A(z) v) with v, w frozen (AD)."""
        return -np.asarray(self._grad(z, self.base_p, v, w)).ravel()

    def evaluate(self, z: np.ndarray):
        """G(z), its Jacobian (n+1, n+2), the null vectors v, w and M."""
        n = self.n
        P, mono, pq, _ = self.period_map(z)
        v, w, g = _bordered(_a_matrix(self.kind, mono), self.b, self.c)
        jac = np.zeros((n + 1, n + 2))
        jac[:n, :n] = mono - np.eye(n)
        jac[:n, n:] = pq
        jac[n] = self.g_gradient(z, v, w)
        return np.append(P - z[:n], g), jac, v, w, mono


def _null_vector(jac: np.ndarray, prev: np.ndarray | None) -> np.ndarray:
    t = np.linalg.svd(jac)[2][-1]
    if prev is not None and t @ prev < 0:
        t = -t
    return t / np.linalg.norm(t)


@dataclass(eq=False)
class _CurvePoint:
    z: np.ndarray
    tau: np.ndarray
    v: np.ndarray
    w: np.ndarray
    iterations: int
    jac: np.ndarray
    mono: np.ndarray  # M of the last evaluation (within tol of z)


class _CurveProblem(NewtonProblem):
    """[G(z); row·z − rhs] (n + 2 unknowns and equations) for the shared Newton driver: a
    dense system, its linearisation one period-map evaluation, whose Jacobian, null vectors
    and monodromy matrix it keeps as ``data`` (for the tangent and the borders)."""

    linearize_full_step = True  # full steps: the next iteration needs the linearisation
    residual_name = "augmented-system residual"

    def __init__(self, aug: _Augmented, row: np.ndarray, rhs: float):
        self.aug, self.row, self.rhs = aug, row, rhs
        self.failure = ""  # why an evaluation or a solve failed, in the curve's words

    def _fail(self, message: str, size: int) -> Linearization:
        # A non-finite residual stops the driver; the message says why.
        self.failure = message
        return Linearization(np.full(size, np.nan), np.eye(size))

    def linearize(self, z: np.ndarray) -> Linearization:
        try:
            res, jac, v, w, mono = self.aug.evaluate(z)
        except np.linalg.LinAlgError as exc:
            return self._fail(f"singular bordered system: {exc}", z.size)
        if not np.all(np.isfinite(res)) or not np.all(np.isfinite(jac)):
            return self._fail("non-finite residual (the flow diverged)", z.size)
        return Linearization(np.append(res, self.row @ z - self.rhs), np.vstack([jac, self.row]),
                             (jac, v, w, mono))

    def residual(self, z: np.ndarray) -> np.ndarray:
        return self.linearize(z).residual

    def solve(self, jac: np.ndarray, rhs: np.ndarray) -> np.ndarray:
        try:
            return np.linalg.solve(jac, rhs)
        except np.linalg.LinAlgError as exc:
            self.failure = "singular Newton matrix"
            raise SingularJacobianError(str(exc)) from exc


def _correct(aug: _Augmented, z: np.ndarray, row: np.ndarray, rhs: float, *, tol: float,
             max_iter: int) -> tuple[_CurvePoint | None, str]:
    """Newton on [G(z); row·z − rhs] by the shared driver: full steps, converged when the
    step is small (‖Δz‖∞ ≤ tol·max(1, ‖z‖∞)); the point with the Jacobian and null vectors of
    the last evaluation (within the tolerance of z), or None and why not."""
    prob = _CurveProblem(aug, row, rhs)
    rep = newton_solve(prob, z, tol=tol, max_iter=max_iter, globalization=FullStep(),
                       convergence="step")
    if rep.converged:
        # The Jacobian and null vectors of the last evaluation, within the tolerance of z:
        # good for the tangent and the borders, and one period-map evaluation less.
        jac, v, w, mono = rep.linearization.data
        return _CurvePoint(z=rep.x, tau=_null_vector(jac, None), v=v, w=w,
                           iterations=rep.iterations, jac=jac, mono=mono), ""
    if prob.failure:
        return None, prob.failure
    if rep.iterations >= max_iter:
        return None, (f"Newton did not converge in {max_iter} iterations (residual "
                      f"{np.max(np.abs(rep.linearization.residual)):.3e})")
    return None, rep.message


# ---------------------------------------------------------------------------- the driver
def continue_bifurcation(
    bifurcation: Bifurcation,
    parameters: tuple[str, str],
    *,
    settings: ContinuationSettings | None = None,
    to: float | None = None,
    bounds: tuple[float, float] | None = None,
    step: float | None = None,
    max_steps: int | None = None,
    tol: float | None = None,
    bounds1: tuple[float, float] | None = None,
    ds_min: float | None = None,
    ds_max: float | None = None,
    max_iter: int | None = None,
    callback: Callable[[int, tuple[float, float]], None] | None = None,
) -> BifurcationCurve:
    """Trace a located LPC, PD or NS point in two parameters.

    Parameters
    ----------
    bifurcation : Bifurcation
        A point located by :func:`continue_orbit` in ``parameters[0]``.
    parameters : (str, str)
        The located point's parameter p1 and the second parameter p2.
    settings : ContinuationSettings, optional
        The options below as one object (defaults :data:`CURVE_DEFAULTS`); a keyword given
        as well counts as its field, the same option given both ways with different values
        raises :class:`~orni_casadi.errors.InputError` (see
        :func:`~orni_casadi.continuation.settings.resolve_settings`).
    to : float, optional
        Stop when p2 reaches this value (the last point exactly there).
    bounds : (float, float), optional
        Box of p2; the curve stops on it (the last point exactly there).
    step : float, optional
        Signed initial step: its sign is the initial sense of p2. Forced orbits: arclength in
        z = (x0, p1, p2) (Euclidean; states and parameters in the system's units); autonomous
        orbits: the fixed step of p2. Default 1 % of max(|p2|, 1).
    max_steps : int, optional
        Steps (default 20): K steps give K + 1 points unless a stop comes first.
    tol : float, optional
        Forced orbits: Newton stops when ‖Δz‖∞ ≤ tol·max(1, ‖z‖∞). Autonomous orbits:
        relocation stops when the secant update of p1 is below tol·max(1, |p1|). Default
        1e-11.
    bounds1 : (float, float), optional
        Box of p1 (forced orbits).
    ds_min, ds_max : float, optional
        Step bounds of the arclength (default |step|·1e-4 and |step|·10; forced orbits).
    max_iter : int, optional
        Newton iterations per point (forced orbits; default 10).
    callback : callable, optional
        ``callback(step, (p1, p2))`` after each accepted point (progress).

    Returns
    -------
    BifurcationCurve
        ``values`` (M, 2) in the order of ``parameters``; ``kind`` ``"LPC curve"``,
        ``"PD curve"`` or ``"NS curve"``; ``status`` ``"completed"`` (max_steps),
        ``"bound"``, ``"target"``, ``"closed"``, ``"resonance"`` (NS: θ → 0 or π, or the
        critical pair became real) or ``"failed"`` (``message`` says where and why).

    Raises
    ------
    InputError
        Not an LPC/PD/NS point, wrong parameters, a neutral saddle given as NS, a start
        outside the boxes, or a point whose defining system does not converge at the start.
    """
    if not isinstance(bifurcation, Bifurcation) or bifurcation.kind not in ("PD", "NS", "LPC"):
        raise InputError(f"bifurcation: expected a PD, NS or LPC point, got {bifurcation!r}")
    try:
        p1, p2 = parameters
    except (TypeError, ValueError) as exc:
        raise InputError(f"parameters: expected (p1, p2), got {parameters!r}") from exc
    if p1 != bifurcation.parameter:
        raise InputError(f"parameters: the first must be the point's parameter "
                         f"{bifurcation.parameter!r}, got {p1!r}")
    if p2 == p1:
        raise InputError(f"parameters: expected two different parameters, got {parameters!r}")
    orbit = bifurcation.orbit
    if orbit is None:
        raise InputError("bifurcation: the point has no orbit (an equilibrium's point?)")
    system = orbit.system
    i1, i2 = system.param_index([p1, p2])
    cfg = resolve_settings(CURVE_DEFAULTS, settings, dict(
        to=to, bounds=bounds, step=step, max_steps=max_steps, tol=tol, bounds1=bounds1,
        ds_min=ds_min, ds_max=ds_max, max_iter=max_iter), front_door="continue_bifurcation")
    box2 = cfg.bounds or (-np.inf, np.inf)
    box1 = cfg.bounds1 or (-np.inf, np.inf)
    pv = np.array(orbit.p_values, dtype=float)
    dstep = 0.01 * max(abs(pv[i2]), 1.0) if cfg.step is None else cfg.step
    if not box2[0] <= pv[i2] <= box2[1]:
        raise InputError(f"bounds: the point's {p2}={pv[i2]:.6g} is outside {box2}")
    if not box1[0] <= pv[i1] <= box1[1]:
        raise InputError(f"bounds1: the point's {p1}={pv[i1]:.6g} is outside {box1}")
    if system.autonomous:
        return _relocation_curve(bifurcation, p1, p2, i1, i2, to=cfg.to, box=box2,
                                 dstep=dstep, ms=cfg.max_steps, tol=cfg.tol)
    started = time.perf_counter()
    kind = bifurcation.kind
    aug = _Augmented(orbit, kind, i1, i2)
    ds = abs(dstep)
    cfg = cfg.with_(step=dstep,
                    ds_min=ds * cfg.ds_min_ratio if cfg.ds_min is None else cfg.ds_min,
                    ds_max=ds * cfg.ds_max_ratio if cfg.ds_max is None else cfg.ds_max)
    tr = _Tracer(aug, (p1, p2), cfg, callback)
    first = tr.start(orbit, pv, np.sign(dstep))
    pts, status, message = tr.run(first, ds=ds)
    return tr.branch(pts, status, message, time.perf_counter() - started)


class _Tracer:
    """One pseudo-arclength run of the minimally augmented system."""

    def __init__(self, aug: _Augmented, names: tuple[str, str], settings: ContinuationSettings,
                 callback: Callable | None):
        self.aug, self.names, self.settings, self.callback = aug, names, settings, callback
        self.box1 = settings.bounds1 or (-np.inf, np.inf)
        self.box2 = settings.bounds or (-np.inf, np.inf)
        self.to = settings.to
        self.kind = aug.kind
        self.orbit_message = ""

    def fixed(self, z: np.ndarray, col: int, value: float) -> tuple[_CurvePoint | None, str]:
        """The point with z[col] = value (a bound, the target, the start)."""
        row = np.zeros(z.size)
        row[col] = 1.0
        zz = np.array(z, dtype=float)
        zz[col] = value
        return _correct(self.aug, zz, row, value, tol=self.settings.tol,
                        max_iter=self.settings.max_iter)

    def start(self, orbit, pv: np.ndarray, sense: float) -> _CurvePoint:
        aug, n = self.aug, self.aug.n
        z0 = np.concatenate([orbit.x0, [pv[aug.i1], pv[aug.i2]]])
        if self.kind == "NS":
            _, complex_pair = critical_pair("NS", floquet(orbit).multipliers)
            if not complex_pair:
                raise InputError("bifurcation: the NS point is a neutral saddle (a real pair "
                                 "with μ_i μ_j = 1), not a Neimark–Sacker point")
        aug.init_borders(z0)
        pt, msg = self.fixed(z0, n + 1, float(pv[aug.i2]))
        if pt is None:
            raise InputError(f"bifurcation: the {self.kind} point could not be relocated on "
                             f"the minimally augmented system: {msg}")
        aug.update_borders(pt.v, pt.w)
        if pt.tau[n + 1] * sense < 0 or (pt.tau[n + 1] == 0 and pt.tau[n] * sense < 0):
            pt.tau = -pt.tau
        return pt

    def _outside(self, z: np.ndarray) -> tuple[int, float, str] | None:
        n = self.aug.n
        for col, (lo, hi) in ((n, self.box1), (n + 1, self.box2)):
            if not lo <= z[col] <= hi:
                return col, (lo if z[col] < lo else hi), "bound"
        return None

    def run(self, first: _CurvePoint, *, ds: float):
        aug, n, cfg = self.aug, self.aug.n, self.settings
        max_steps = cfg.max_steps
        pts = [first]
        self.solved = [self._solve_orbit(first)]
        if self.solved[0] is None:
            raise InputError(f"bifurcation: the multiple-shooting orbit at the start "
                             f"({self._where(first.z)}) did not converge: {self.orbit_message}")
        status, message = "completed", f"max_steps ({max_steps}) reached"
        while len(pts) <= max_steps:
            a = pts[-1]
            while True:
                b, msg = _correct(aug, a.z + ds * a.tau, a.tau, a.tau @ a.z + ds,
                                  tol=cfg.tol, max_iter=cfg.max_iter)
                if b is not None:
                    b.tau = _null_vector(self._jac(b), a.tau)
                    cosang = float(np.clip(b.tau @ a.tau, -1.0, 1.0))
                    if cosang < 0.9 and ds > cfg.ds_min:
                        b, msg = None, f"tangent turned by {np.degrees(np.arccos(cosang)):.0f}°"
                if b is not None:
                    break
                ds *= 0.5
                if ds < cfg.ds_min:
                    return pts, "failed", (f"corrector failed at ({self._where(a.z)}) with the "
                                           f"step down to ds_min={cfg.ds_min:.2e}: {msg}")
            stop = self._outside(b.z)
            if stop is None and self.to is not None and (a.z[n + 1] - self.to) * (
                    b.z[n + 1] - self.to) <= 0 and b.z[n + 1] != a.z[n + 1]:
                stop = (n + 1, float(self.to), "target")
            if stop is not None:
                col, value, status = stop
                frac = (value - a.z[col]) / (b.z[col] - a.z[col])
                b2, msg = self.fixed(a.z + frac * (b.z - a.z), col, value)
                if b2 is None:
                    return pts, "failed", (f"the point at the {status} "
                                           f"{self._name(col)}={value:.10g} did not converge: "
                                           f"{msg}")
                b2.tau = _null_vector(self._jac(b2), a.tau)
                b = b2
            if self.kind == "NS":
                end = self._ns_end(b, a)
                if end:
                    return pts, "resonance", end
            orb = self._solve_orbit(b)
            if orb is None:
                return pts, "failed", (f"the multiple-shooting orbit at ({self._where(b.z)}) "
                                       f"did not converge: {self.orbit_message}")
            aug.update_borders(b.v, b.w)
            pts.append(b)
            self.solved.append(orb)
            if self.callback is not None:
                self.callback(len(pts) - 1, (float(b.z[n]), float(b.z[n + 1])))
            if stop is not None:
                return pts, status, f"reached the {status} {self._name(stop[0])}={stop[1]:.10g}"
            if len(pts) > 4 and np.linalg.norm(b.z - pts[0].z) < 0.5 * ds \
                    and b.tau @ pts[0].tau > 0.9:
                return pts, "closed", "closed curve: back at the first point"
            # (the count includes the final, negligible step: CURVE_DEFAULTS' thresholds are
            # one above a branch's)
            ds = next_step(ds, b.iterations, cfg)
        return pts, status, message

    @staticmethod
    def _jac(pt: _CurvePoint) -> np.ndarray:
        return pt.jac

    def _name(self, col: int) -> str:
        return self.names[col - self.aug.n]

    def _where(self, z: np.ndarray) -> str:
        n = self.aug.n
        return f"{self.names[0]}={z[n]:.10g}, {self.names[1]}={z[n + 1]:.10g}"

    def _ns_end(self, pt: _CurvePoint, prev: _CurvePoint) -> str:
        """Why an NS curve ends at this point ("" if it does not)."""
        theta, complex_pair = critical_pair("NS", np.linalg.eigvals(pt.mono))
        if not complex_pair:
            theta0 = critical_pair("NS", np.linalg.eigvals(prev.mono))[0]
            which = "1:1 (θ → 0)" if theta0 < np.pi / 2 else "1:2 (θ → π)"
            return (f"the critical pair became real between ({self._where(prev.z)}), "
                    f"θ = {theta0:.4g}, and ({self._where(pt.z)}): the curve left the NS "
                    f"kind (to a neutral saddle) through a {which} resonance")
        if theta < RESONANCE_ANGLE:
            return f"1:1 resonance (θ → 0) at ({self._where(pt.z)})"
        if theta > np.pi - RESONANCE_ANGLE:
            return f"1:2 resonance (θ → π) at ({self._where(pt.z)})"
        return ""

    def _solve_orbit(self, pt: _CurvePoint):
        """The multiple-shooting orbit at a curve point and its Floquet analysis.

        The period map's nodes come from the same segment maps, so they usually solve the
        shooting equations already (0 Newton iterations): the orbit is then assembled from
        one linearisation (no step-doubling re-solve, which is singular at a fold). Otherwise
        a shooting Newton solve from the nodes, which must stay at the same orbit."""
        aug = self.aug
        _, _, _, nodes = aug.period_map(pt.z)
        p = aug.p_at(pt.z)
        system = aug.system.replace(p_values=p)
        period = float(system.period)
        sh = ShootingProblem(system, aug.smap, aug.N, aug.t0, p, period)
        w = nodes.ravel()
        started = time.perf_counter()
        lin = sh.linearize(w)
        res = float(np.linalg.norm(lin.residual))
        if res <= aug.tol:
            rep = NewtonReport(x=w.copy(), converged=True,
                               message=f"converged: |r| = {res:.1e} at the curve point's nodes",
                               iterations=0, residuals=[res], step_lengths=[], tol=aug.tol,
                               solve_time=time.perf_counter() - started, linearization=lin)
            o = sh.orbit(rep)
            return o, floquet(o)
        o = find_periodic_orbit(system, nodes, discretization=aug.disc, t0=aug.t0,
                                tol=aug.tol, max_iter=6, settle=0)
        # The same orbit or nothing: never one the Newton iteration wandered to.
        if not o.converged or np.max(np.abs(o.x0 - pt.z[:aug.n])) > 1e-6 * max(
                1.0, np.max(np.abs(pt.z[:aug.n]))):
            self.orbit_message = o.message
            return None
        return o, floquet(o)

    def branch(self, pts: list[_CurvePoint], status: str, message: str,
               elapsed: float) -> BifurcationCurve:
        n = self.aug.n
        orbits = [s[0] for s in self.solved]
        fls = [s[1] for s in self.solved]
        angles = None
        if self.kind == "NS":
            angles = np.array([critical_pair("NS", f.multipliers)[0] for f in fls])
        turns = []
        for i in range(len(pts) - 1):
            for j in (0, 1):
                if pts[i].tau[n + j] * pts[i + 1].tau[n + j] < 0:
                    turns.append((i, self.names[j]))
        return BifurcationCurve(
            parameter=tuple(self.names), values=np.array([p.z[n:] for p in pts]),
            orbits=orbits, periods=np.array([o.period for o in orbits]),
            multipliers=np.array([f.multipliers for f in fls]),
            stable=np.array([f.stable for f in fls]), bifurcations=[], status=status,
            message=message, iterations=np.array([p.iterations for p in pts]),
            states=np.array([p.z[:n] for p in pts]), elapsed=elapsed,
            kind=f"{self.kind} curve", angles=angles, turns=turns)


# ---------------------------------------------------------------------------- autonomous
def _test(kind: str, mult: np.ndarray, trivial: int | None) -> float:
    if kind == "PD":
        return pd_test(mult, trivial)
    mu = mult if trivial is None else np.delete(mult, trivial)
    if kind == "NS":
        c = mu[~is_real(mu)]
        if not c.size:
            return np.nan
        lm = np.log(np.abs(c))
        return float(lm[np.argmin(np.abs(lm))])
    return float(np.prod((mu - 1.0) / (1.0 + np.abs(mu))).real)


def _relocation_curve(bifurcation: Bifurcation, p1: str, p2: str, i1: int, i2: int, *,
                      to, box, dstep: float, ms: int, tol: float) -> BifurcationCurve:
    """Autonomous orbits: step p2, relocate p1 by the secant method with orbit re-solves."""
    kind = bifurcation.kind
    orbit = bifurcation.orbit
    system = orbit.system
    lo, hi = box
    pv = np.array(orbit.p_values, dtype=float)
    disc = orbit.discretization
    started = time.perf_counter()

    def solve(v1, v2, guess):
        p = pv.copy()
        p[i1], p[i2] = v1, v2
        o = find_periodic_orbit(system.replace(p_values=p), guess.nodes,
                                period=guess.period, discretization=disc, t0=guess.t0,
                                tol=orbit.tol)
        if not o.converged:
            return None, None
        return o, floquet(o)

    def relocate(v1, v2, guess):
        o, fl = solve(v1, v2, guess)
        if o is None:
            return None
        f0 = _test(kind, fl.multipliers, fl.trivial_index)
        h = 1e-6 * max(1.0, abs(v1))
        va, fa = v1, f0
        vb = v1 + h
        ob, flb = solve(vb, v2, o)
        if ob is None:
            return None
        fb = _test(kind, flb.multipliers, flb.trivial_index)
        for _ in range(30):
            if not np.isfinite(fa) or not np.isfinite(fb) or fb == fa:
                return None
            vc = vb - fb * (vb - va) / (fb - fa)
            oc_, flc = solve(vc, v2, ob)
            if oc_ is None:
                return None
            va, fa = vb, fb
            vb, ob, flb = vc, oc_, flc
            fb = _test(kind, flc.multipliers, flc.trivial_index)
            if abs(vb - va) <= tol * max(1.0, abs(vb)):
                return vb, ob, flb
        return None

    first = relocate(float(pv[i1]), float(pv[i2]), orbit)
    if first is None:
        raise InputError(f"bifurcation: the {kind} point could not be relocated")
    pts = [(first[0], float(pv[i2]), first[1], first[2])]
    status, message = "completed", f"max_steps ({ms}) reached"
    while len(pts) <= ms:
        v1, v2, o, _ = pts[-1]
        nv2 = v2 + dstep
        if not lo <= nv2 <= hi:
            nv2, status = (lo if nv2 < lo else hi), "bound"
        if to is not None and (v2 - to) * (nv2 - to) <= 0 and nv2 != v2:
            nv2, status = float(to), "target"
        pred = v1 if len(pts) < 2 else v1 + (v1 - pts[-2][0]) * (nv2 - v2) / (v2 - pts[-2][1])
        r = relocate(pred, nv2, o)
        if r is None:
            status = "failed"
            message = (f"the {kind} point was not relocated at {p2}={nv2:.10g} (from "
                       f"{p1}={v1:.10g}); the curve may turn back in {p2}")
            break
        pts.append((r[0], nv2, r[1], r[2]))
        if status in ("bound", "target"):
            message = f"reached the {status} {p2}={nv2:.10g}"
            break
    fls = [p[3] for p in pts]
    angles = None
    if kind == "NS":
        angles = np.array([critical_pair("NS", np.delete(f.multipliers, f.trivial_index))[0]
                           for f in fls])
    return BifurcationCurve(
        parameter=(p1, p2), values=np.array([[p[0], p[1]] for p in pts]),
        orbits=[p[2] for p in pts], periods=np.array([p[2].period for p in pts]),
        multipliers=np.array([f.multipliers for f in fls]),
        stable=np.array([f.stable for f in fls]), bifurcations=[], status=status,
        message=message, iterations=np.array([p[2].iterations for p in pts]),
        states=np.array([p[2].x0 for p in pts]), elapsed=time.perf_counter() - started,
        kind=f"{kind} curve", angles=angles, method="relocation")
