r"""Discrete-time periodic linear-quadratic regulator (periodic LQR).

For the linear periodic system

.. math:: x_{k+1} = A_k x_k + B_k u_k, \qquad A_{k+N} = A_k,\; B_{k+N} = B_k,

and the cost :math:`\sum_k x_k^T Q_k x_k + 2 x_k^T S_k u_k + u_k^T R_k u_k`, the optimal
feedback is :math:`u_k = -K_k x_k` with

.. math:: K_k = (R_k + B_k^T P_{k+1} B_k)^{-1} (B_k^T P_{k+1} A_k + S_k^T),

where :math:`P_k = P_{k+N}` is the stabilising periodic solution of the periodic discrete-time
Riccati equation (PDRE)

.. math:: P_k = Q_k + A_k^T P_{k+1} A_k - (A_k^T P_{k+1} B_k + S_k)
          (R_k + B_k^T P_{k+1} B_k)^{-1} (B_k^T P_{k+1} A_k + S_k^T).

Three independent solvers are provided (see :func:`periodic_lqr`):

``"collapse"``
    Orthogonal swap-and-collapse of the periodic symplectic pencil followed by an ordered QZ
    decomposition (Hench & Laub [1]_; swapping lemma of Benner, Byers, Mayo, Quintana-Orti &
    Hernandez [2]_; see also Varga [3]_).
``"lifted"``
    Time-invariant lifted problem over one period solved by
    :func:`scipy.linalg.solve_discrete_are` (reference method; cost grows like :math:`(Nm)^3`).
``"iteration"``
    Backward Riccati iteration until the periodic solution is reached (slow, simple).

References
----------
.. [1] J. J. Hench and A. J. Laub, "Numerical solution of the discrete-time periodic Riccati
   equation", IEEE Trans. Automat. Control 39(6):1197-1210, 1994.
.. [2] P. Benner, R. Byers, R. Mayo, E. S. Quintana-Orti and V. Hernandez, "Parallel algorithms
   for LQ optimal control of discrete-time periodic linear systems", J. Parallel Distrib.
   Comput. 62(2):306-325, 2002 (swap and collapse).
.. [3] A. Varga, "On solving periodic Riccati equations", Numer. Linear Algebra Appl.
   15(9):809-835, 2008.
.. [4] S. Bittanti and P. Colaneri, *Periodic Systems: Filtering and Control*, Springer, 2009.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg as sla
from numpy.typing import ArrayLike

from ..errors import ConvergenceError, InputError, NotStabilizableError, SolverError
from ..stability.periodic_schur import product_eigenvalues

__all__ = [
    "PeriodicLQRResult",
    "closed_loop_multipliers",
    "lifted_system",
    "periodic_lqr",
    "periodic_riccati_residual",
    "to_statespace",
]

METHODS = ("collapse", "lifted", "iteration")

#: Pencil eigenvalues with ``| |lambda| - 1 | <= _UNIT_CIRCLE_TOL`` count as on the unit circle;
#: a gain is accepted only if all closed-loop multipliers have modulus ``< 1 - _UNIT_CIRCLE_TOL``.
_UNIT_CIRCLE_TOL = 1e-6
#: Largest accepted 2-norm condition number of ``U11`` in ``P = U21 U11^{-1}``.
_MAX_COND_U11 = 1e13
#: Above this 2-norm condition number of the monodromy matrix a failure of the lifted DARE is
#: reported as :class:`SolverError` (numerical) instead of :class:`NotStabilizableError`.
_MAX_COND_LIFTED = 1e10
#: Relative tolerances for the symmetry / definiteness checks of the weights.
_SYM_TOL = 1e-10
_PSD_TOL = 1e-10
#: Refinement sweeps (backward Riccati recursion over one period) allowed for direct methods.
_MAX_REFINE_SWEEPS = 50


@dataclass(frozen=True, eq=False)
class PeriodicLQRResult:
    """Result of :func:`periodic_lqr`.

    Attributes
    ----------
    K : numpy.ndarray
        Feedback gains, shape ``(N, m, n)``; the control is ``u_k = -K[k] @ x_k``.
    P : numpy.ndarray
        Stabilising periodic Riccati solution, shape ``(N, n, n)``; ``P[k]`` is the cost-to-go
        matrix at step ``k`` (``x_k' P[k] x_k`` is the optimal cost from step ``k`` on).
    closed_loop_multipliers : numpy.ndarray
        Characteristic multipliers of the closed loop, i.e. the eigenvalues of
        ``(A_{N-1} - B_{N-1} K_{N-1}) ... (A_0 - B_0 K_0)``; complex, shape ``(n,)``, sorted by
        modulus in descending order. All have modulus ``< 1 - 1e-6``.
    riccati_residual : float
        ``max_k ||P_k - RHS_k(P_{k+1})||_F / max(1, ||P_k||_F)`` with ``P_N = P_0`` (Frobenius
        norm), see :func:`periodic_riccati_residual`.
    method : str
        The method that produced the solution (``"collapse"``, ``"lifted"`` or ``"iteration"``).
    converged : bool
        ``riccati_residual <= tol``. ``False`` means the residual stayed above ``tol`` (at the
        rounding-error level of an ill-conditioned problem, or ``method="iteration"`` hit
        ``max_iter``); it is still ``<= sqrt(tol)`` and the gain is stabilising. See
        ``message``.
    message : str
        Human-readable summary of the solve.
    refinement_sweeps : int
        Number of backward Riccati sweeps over one period applied after the direct solve to
        bring the residual below ``tol`` (0 when the direct solution was accurate enough; for
        ``method="iteration"`` this includes the iteration sweeps).
    """

    K: np.ndarray
    P: np.ndarray
    closed_loop_multipliers: np.ndarray
    riccati_residual: float
    method: str
    converged: bool = True
    message: str = ""
    refinement_sweeps: int = 0

    @property
    def N(self) -> int:
        """Period (number of steps)."""
        return int(self.K.shape[0])

    def __repr__(self) -> str:
        status = "converged" if self.converged else "NOT converged"
        n_seg, m, n = self.K.shape
        rho = float(np.max(np.abs(self.closed_loop_multipliers))) \
            if self.closed_loop_multipliers.size else float("nan")
        return (f"PeriodicLQRResult({status}, N={n_seg}, K {n_seg}×{m}×{n}, "
                f"closed-loop rho={rho:.6g}, residual={self.riccati_residual:.2g}, "
                f"{self.method})")


# --------------------------------------------------------------------------------------------
# input validation
# --------------------------------------------------------------------------------------------


def _as_real_array(x: Any, name: str) -> np.ndarray:
    """Convert ``x`` to a float array; raise :class:`InputError` naming ``name`` on failure."""
    if x is None:
        raise InputError(f"{name}: expected an array, got None")
    try:
        arr = np.asarray(x)
    except Exception as exc:  # pragma: no cover - exotic array-likes
        raise InputError(f"{name}: cannot convert to an array ({exc})") from exc
    if np.iscomplexobj(arr):
        raise InputError(f"{name}: expected real entries, got dtype {arr.dtype}")
    try:
        arr = np.array(arr, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name}: expected a real numeric array ({exc})") from exc
    if not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))[0]
        where = f" at index {tuple(int(i) for i in bad)}" if arr.ndim else ""
        raise InputError(f"{name}: contains non-finite entries (nan or inf){where}")
    return arr


def _check_AB(A: Any, B: Any) -> tuple[np.ndarray, np.ndarray]:
    """Validate ``A`` (N, n, n) and ``B`` (N, n, m) or (n, m); return 3-D float copies."""
    A = _as_real_array(A, "A")
    if A.ndim == 2:
        A = A[None]
    if A.ndim != 3 or A.shape[1] != A.shape[2] or A.shape[0] < 1 or A.shape[1] < 1:
        raise InputError(
            f"A: expected shape (N, n, n) (or (n, n) for N = 1) with N, n >= 1, got {A.shape}"
        )
    N, n, _ = A.shape
    B = _as_real_array(B, "B")
    if B.ndim == 2 and B.shape[0] == n and B.shape[1] >= 1:
        B = np.broadcast_to(B, (N, *B.shape)).copy()
    if B.ndim != 3 or B.shape[0] != N or B.shape[1] != n or B.shape[2] < 1:
        raise InputError(
            f"B: expected shape (N, n, m) = ({N}, {n}, ?) matching A {A.shape}, got {B.shape}"
        )
    return A, B


def _per_step(
    X: Any, name: str, N: int, rows: int, cols: int, rows_sym: str, cols_sym: str
) -> np.ndarray:
    """Validate a weight given as one matrix or per step; return an (N, rows, cols) array."""
    X = _as_real_array(X, name)
    if X.shape == (rows, cols):
        return np.broadcast_to(X, (N, rows, cols)).copy()
    if X.shape == (N, rows, cols):
        return X
    raise InputError(
        f"{name}: expected shape ({rows_sym}, {cols_sym}) = ({rows}, {cols}) or "
        f"(N, {rows_sym}, {cols_sym}) = ({N}, {rows}, {cols}), got {X.shape}"
    )


def _step_name(name: str, k: int, per_step: bool) -> str:
    return f"{name}[{k}]" if per_step else name


def _symmetrize_checked(X: np.ndarray, name: str, per_step: bool) -> np.ndarray:
    """Check every ``X[k]`` is symmetric (relative tolerance); return the symmetric part."""
    Xt = np.swapaxes(X, 1, 2)
    scale = np.maximum(np.linalg.norm(X, axis=(1, 2)), np.finfo(float).tiny)
    asym = np.linalg.norm(X - Xt, axis=(1, 2)) / scale
    bad = np.flatnonzero(asym > _SYM_TOL)
    if bad.size:
        k = int(bad[0])
        raise InputError(
            f"{_step_name(name, k, per_step)}: must be symmetric "
            f"(||X - X'||_F / ||X||_F = {asym[k]:.3g})"
        )
    return 0.5 * (X + Xt)


def _first_bad_step(lam_min: np.ndarray, threshold: np.ndarray) -> int | None:
    bad = np.flatnonzero(~(lam_min >= threshold))
    return int(bad[0]) if bad.size else None


def _check_weights(
    Q: Any, R: Any, S: Any, N: int, n: int, m: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Validate the weights; Q_k symmetric PSD, R_k symmetric PD, [[Q, S], [S', R]] PSD.

    ``R_k`` must be numerically positive definite (smallest eigenvalue above
    ``m * eps * ||R_k||_2``); ``Q_k`` and the joint weight may have eigenvalues down to
    ``-1e-10 * max(1, ||.||_2)`` (rounding in user-assembled weights).
    """
    Qa = _per_step(Q, "Q", N, n, n, "n", "n")
    Ra = _per_step(R, "R", N, m, m, "m", "m")
    q_steps = np.ndim(Q) == 3
    r_steps = np.ndim(R) == 3
    Qa = _symmetrize_checked(Qa, "Q", q_steps)
    Ra = _symmetrize_checked(Ra, "R", r_steps)
    lam_r = np.linalg.eigvalsh(Ra)
    eps, tiny = np.finfo(float).eps, np.finfo(float).tiny
    k = _first_bad_step(lam_r[:, 0], np.maximum(m * eps * np.abs(lam_r).max(axis=1), tiny))
    if k is not None:
        raise InputError(
            f"{_step_name('R', k, r_steps)}: must be symmetric positive definite "
            f"(smallest eigenvalue {lam_r[k, 0]:.3g})"
        )
    lam_q = np.linalg.eigvalsh(Qa)
    k = _first_bad_step(lam_q[:, 0], -_PSD_TOL * np.maximum(1.0, np.abs(lam_q).max(axis=1)))
    if k is not None:
        raise InputError(
            f"{_step_name('Q', k, q_steps)}: must be symmetric positive semidefinite "
            f"(smallest eigenvalue {lam_q[k, 0]:.3g})"
        )
    if S is None:
        return Qa, Ra, np.zeros((N, n, m))
    Sa = _per_step(S, "S", N, n, m, "n", "m")
    s_steps = np.ndim(S) == 3
    W = np.block([[Qa, Sa], [np.swapaxes(Sa, 1, 2), Ra]])
    lam_w = np.linalg.eigvalsh(W)
    k = _first_bad_step(lam_w[:, 0], -_PSD_TOL * np.maximum(1.0, np.abs(lam_w).max(axis=1)))
    if k is not None:
        raise InputError(
            f"{_step_name('S', k, s_steps)}: the joint weight [[Q, S], [S', R]] at step {k} "
            f"must be positive semidefinite (smallest eigenvalue {lam_w[k, 0]:.3g})"
        )
    return Qa, Ra, Sa


def _check_square_stack(X: Any, name: str, N: int, n: int) -> np.ndarray:
    X = _as_real_array(X, name)
    if X.shape != (N, n, n):
        raise InputError(f"{name}: expected shape (N, n, n) = ({N}, {n}, {n}), got {X.shape}")
    return X


# --------------------------------------------------------------------------------------------
# Riccati building blocks
# --------------------------------------------------------------------------------------------


def _sym(X: np.ndarray) -> np.ndarray:
    return 0.5 * (X + X.T)


def _riccati_step(
    A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray, S: np.ndarray, Pn: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """One backward Riccati step: return ``(RHS(Pn), K)`` for the next-step matrix ``Pn``.

    ``RHS(Pn) = Q + A' Pn A - T' H^{-1} T`` with ``H = R + B' Pn B``, ``T = B' Pn A + S'`` is
    evaluated in the algebraically identical "Joseph" form
    ``(A - B K)' Pn (A - B K) + Q - S K - K' S' + K' R K`` with ``K = H^{-1} T``: it avoids the
    cancellation between ``A' Pn A`` and ``T' H^{-1} T`` (large when ``A`` is strongly
    unstable) and is insensitive to first order to errors in ``K``.
    """
    PnB = Pn @ B
    H = _sym(R + B.T @ PnB)
    T = PnB.T @ A + S.T
    K = np.linalg.solve(H, T)
    Acl = A - B @ K
    SK = S @ K
    Pk = Acl.T @ Pn @ Acl + Q + K.T @ R @ K - SK - SK.T
    return _sym(Pk), K


def _backward_sweep(
    A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray, S: np.ndarray, P0: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Backward recursion over one period from ``P_N = P0``.

    Returns ``(P, K, P0_new)`` where ``P[0] = P0``, ``P[k] = RHS_k(P[k+1])`` for ``k >= 1``,
    ``K[k]`` is the gain from ``P[k+1]`` and ``P0_new = RHS_0(P[1])``.
    """
    N, n, m = B.shape
    P = np.empty((N, n, n))
    K = np.empty((N, m, n))
    Pn = P0
    for k in range(N - 1, -1, -1):
        Pk, K[k] = _riccati_step(A[k], B[k], Q[k], R[k], S[k], Pn)
        if k > 0:
            P[k] = Pk
        Pn = Pk
    P[0] = P0
    return P, K, Pn


def _residual(
    A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray, S: np.ndarray, P: np.ndarray
) -> float:
    N = A.shape[0]
    res = np.empty(N)
    for k in range(N):
        rhs, _ = _riccati_step(A[k], B[k], Q[k], R[k], S[k], P[(k + 1) % N])
        res[k] = np.linalg.norm(P[k] - rhs) / max(1.0, np.linalg.norm(P[k]))
    return float(np.max(res))  # propagates nan


def _sweep_residual(P: np.ndarray, P0_new: np.ndarray) -> float:
    """Periodic residual of the output of :func:`_backward_sweep`.

    There ``P[k] = RHS_k(P[k+1])`` holds by construction for ``k >= 1`` (same floating-point
    operations as :func:`_residual`, so those terms are exactly zero) and ``RHS_0(P[1])`` is
    ``P0_new``; the residual of :func:`_residual` reduces to the ``k = 0`` term.
    """
    return float(np.linalg.norm(P[0] - P0_new) / max(1.0, np.linalg.norm(P[0])))


def _multipliers(Acl: np.ndarray) -> np.ndarray:
    """Eigenvalues of ``Acl[N-1] @ ... @ Acl[0]`` sorted by modulus (descending).

    From the factors by the periodic Schur method: the explicit product loses the small ones.
    """
    return product_eigenvalues(Acl).values


# --------------------------------------------------------------------------------------------
# public functions
# --------------------------------------------------------------------------------------------


def periodic_riccati_residual(
    A: ArrayLike,
    B: ArrayLike,
    Q: ArrayLike,
    R: ArrayLike,
    P: ArrayLike,
    S: ArrayLike | None = None,
) -> float:
    """Relative residual of the periodic discrete-time Riccati equation.

    Parameters
    ----------
    A : array_like, shape (N, n, n)
        State matrices ``A_k``.
    B : array_like, shape (N, n, m) or (n, m)
        Input matrices ``B_k``.
    Q : array_like, shape (n, n) or (N, n, n)
        State weights (symmetric positive semidefinite).
    R : array_like, shape (m, m) or (N, m, m)
        Input weights (symmetric positive definite).
    P : array_like, shape (N, n, n)
        Candidate periodic solution, ``P[k]`` at step ``k`` and ``P_N = P_0``.
    S : array_like, shape (n, m) or (N, n, m), optional
        Cross weights (default zero).

    Returns
    -------
    float
        ``max_k ||P_k - RHS_k(P_{k+1})||_F / max(1, ||P_k||_F)`` where ``RHS_k`` is the right-hand
        side of the PDRE and ``||.||_F`` the Frobenius norm.

    Notes
    -----
    ``RHS_k(P) = Q_k + A_k' P A_k - T_k' H_k^{-1} T_k`` (``H_k = R_k + B_k' P B_k``,
    ``T_k = B_k' P A_k + S_k'``) is evaluated in the algebraically identical form
    ``(A_k - B_k K_k)' P (A_k - B_k K_k) + Q_k - S_k K_k - K_k' S_k' + K_k' R_k K_k`` with
    ``K_k = H_k^{-1} T_k``, which avoids the cancellation of the textbook form when ``A_k`` is
    strongly unstable (so the residual of an accurate solution is not dominated by rounding).
    """
    A_, B_ = _check_AB(A, B)
    N, n, m = B_.shape
    Q_, R_, S_ = _check_weights(Q, R, S, N, n, m)
    P_ = _check_square_stack(P, "P", N, n)
    return _residual(A_, B_, Q_, R_, S_, P_)


def closed_loop_multipliers(A: ArrayLike, B: ArrayLike, K: ArrayLike) -> np.ndarray:
    """Characteristic multipliers of the periodic closed loop ``x_{k+1} = (A_k - B_k K_k) x_k``.

    Parameters
    ----------
    A : array_like, shape (N, n, n)
        State matrices.
    B : array_like, shape (N, n, m) or (n, m)
        Input matrices.
    K : array_like, shape (N, m, n)
        Feedback gains (``u_k = -K_k x_k``).

    Returns
    -------
    numpy.ndarray
        Complex eigenvalues of ``(A_{N-1} - B_{N-1} K_{N-1}) ... (A_0 - B_0 K_0)``, shape
        ``(n,)``, sorted by modulus in descending order, from the factors by the periodic
        Schur method (the product is never formed).
    """
    A_, B_ = _check_AB(A, B)
    N, n, m = B_.shape
    K_ = _as_real_array(K, "K")
    if K_.ndim == 2 and N == 1:
        K_ = K_[None]
    if K_.shape != (N, m, n):
        raise InputError(f"K: expected shape (N, m, n) = ({N}, {m}, {n}), got {K_.shape}")
    return _multipliers(A_ - B_ @ K_)


def lifted_system(A: ArrayLike, B: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Time-invariant lifted (monodromy) system over one period starting at step 0.

    Parameters
    ----------
    A : array_like, shape (N, n, n)
        State matrices.
    B : array_like, shape (N, n, m) or (n, m)
        Input matrices.

    Returns
    -------
    Phi : numpy.ndarray, shape (n, n)
        Monodromy matrix ``A_{N-1} ... A_0``.
    Gamma : numpy.ndarray, shape (n, N*m)
        Lifted input matrix such that ``x_N = Phi x_0 + Gamma @ concatenate([u_0, ..., u_{N-1}])``;
        block ``j`` is ``A_{N-1} ... A_{j+1} B_j``.
    """
    A_, B_ = _check_AB(A, B)
    Phi, Gamma, *_ = _lift(A_, B_, None, None, None)
    return Phi, Gamma


def to_statespace(A: ArrayLike, B: ArrayLike, *, dt: float | bool = True) -> list[Any]:
    """Per-step ``control.StateSpace`` objects (python-control interoperability).

    Parameters
    ----------
    A : array_like, shape (N, n, n)
        State matrices.
    B : array_like, shape (N, n, m) or (n, m)
        Input matrices.
    dt : float or bool, optional
        Sampling time passed to ``control.StateSpace`` (``True``: unspecified discrete time).

    Returns
    -------
    list of control.StateSpace
        ``[StateSpace(A_k, B_k, I, 0, dt) for k in range(N)]`` (full state output).

    Raises
    ------
    ImportError
        If python-control is not installed (it is an optional dependency).
    """
    try:
        import control
    except ImportError as exc:
        raise ImportError(
            "to_statespace requires the optional package python-control "
            "(install it with 'pip install control')"
        ) from exc
    A_, B_ = _check_AB(A, B)
    N, n, m = B_.shape
    return [control.StateSpace(A_[k], B_[k], np.eye(n), np.zeros((n, m)), dt) for k in range(N)]


# --------------------------------------------------------------------------------------------
# solvers
# --------------------------------------------------------------------------------------------


def _lift(
    A: np.ndarray,
    B: np.ndarray,
    Q: np.ndarray | None,
    R: np.ndarray | None,
    S: np.ndarray | None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None, np.ndarray | None]:
    """Lifted system and (if ``Q`` is given) lifted weights over one period from step 0.

    With ``x_k = E_k x_0 + F_k U`` and ``u_k = J_k U`` the one-period cost is
    ``x_0' Qbar x_0 + 2 x_0' Sbar U + U' Rbar U``.
    """
    N, n, m = B.shape
    E = np.eye(n)
    F = np.zeros((n, N * m))
    weights = Q is not None
    if weights:
        assert R is not None and S is not None
        Qbar = np.zeros((n, n))
        Sbar = np.zeros((n, N * m))
        Rbar = np.zeros((N * m, N * m))
    for k in range(N):
        sl = slice(k * m, (k + 1) * m)
        if weights:
            QF = Q[k] @ F
            Qbar += E.T @ Q[k] @ E
            Sbar += E.T @ QF
            Sbar[:, sl] += E.T @ S[k]
            FS = F.T @ S[k]  # (Nm, m)
            Rbar += F.T @ QF
            Rbar[:, sl] += FS
            Rbar[sl, :] += FS.T
            Rbar[sl, sl] += R[k]
        E = A[k] @ E
        F = A[k] @ F
        F[:, sl] += B[k]
    if not weights:
        return E, F, None, None, None
    return E, F, _sym(Qbar), _sym(Rbar), Sbar


def _p0_lifted(
    A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray, S: np.ndarray
) -> np.ndarray:
    Phi, Gamma, Qbar, Rbar, Sbar = _lift(A, B, Q, R, S)
    try:
        X = sla.solve_discrete_are(Phi, Gamma, Qbar, Rbar, s=Sbar)
    except np.linalg.LinAlgError as exc:
        cond_phi = float(np.linalg.cond(Phi))
        if not cond_phi <= _MAX_COND_LIFTED:
            raise SolverError(
                "periodic_lqr(method='lifted'): solve_discrete_are failed on the lifted problem, "
                f"which is too ill-conditioned (cond(Phi) = {cond_phi:.3g}); use "
                f"method='collapse': {exc}"
            ) from exc
        raise NotStabilizableError(
            "periodic_lqr(method='lifted'): no stabilising solution of the lifted DARE: (A,B) "
            "not stabilisable or (A,Q) not detectable: eigenvalues on/near the unit circle or "
            f"an uncontrollable unstable mode ({exc})"
        ) from exc
    except ValueError as exc:
        raise SolverError(
            f"periodic_lqr(method='lifted'): solve_discrete_are failed: {exc}"
        ) from exc
    return _sym(X)


def _collapse_pencil(
    Ar: np.ndarray, G: np.ndarray, Qr: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Collapse the periodic symplectic pencil into one pencil ``(L, M)`` starting at step 0.

    Step ``k`` of the Hamiltonian recursion is ``M_k z_{k+1} = L_k z_k`` with ``z = [x; lambda]``,
    ``L_k = [[A_k, 0], [-Q_k, I]]`` and ``M_k = [[I, G_k], [0, A_k']]``. Given a collapsed pencil
    with ``z_k = M^{-1} L z_0``, the swap computes an orthogonal ``W = [W1, W2]`` with
    ``W @ [L_k; -M] = 0`` (the last 2n columns of the full QR factor of ``[L_k; -M]``), hence
    ``L_k M^{-1} = W1^{-1} W2`` and ``M_k^{-1} L_k M^{-1} L = (W1 M_k)^{-1} (W2 L)``; no matrix is
    inverted. The result satisfies ``z_N = M^{-1} L z_0`` (monodromy of the Hamiltonian system).
    """
    N, n, _ = Ar.shape
    n2 = 2 * n
    Ls = np.zeros((N, n2, n2))
    Ms = np.zeros((N, n2, n2))
    Ls[:, :n, :n] = Ar
    Ls[:, n:, :n] = -Qr
    Ls[:, n:, n:] = np.eye(n)
    Ms[:, :n, :n] = np.eye(n)
    Ms[:, :n, n:] = G
    Ms[:, n:, n:] = np.swapaxes(Ar, 1, 2)
    L, M = Ls[0], Ms[0]
    stacked = np.empty((2 * n2, n2))
    for k in range(1, N):
        stacked[:n2] = Ls[k]
        stacked[n2:] = -M
        Qf, _ = np.linalg.qr(stacked, mode="complete")
        W = Qf[:, n2:].T
        L = W[:, n2:] @ L
        M = W[:, :n2] @ Ms[k]
        s = max(np.abs(L).max(), np.abs(M).max())  # a common scalar leaves the pencil alone
        L /= s
        M /= s
    return L, M


def _p0_collapse(
    A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray, S: np.ndarray
) -> np.ndarray:
    n = A.shape[1]
    # remove the cross term: A~ = A - B R^{-1} S', Q~ = Q - S R^{-1} S', G = B R^{-1} B'
    RiBt = np.linalg.solve(R, np.swapaxes(B, 1, 2))  # batched; R_k is symmetric pos. definite
    RiSt = np.linalg.solve(R, np.swapaxes(S, 1, 2))
    Ar = A - B @ RiSt
    Qr = Q - S @ RiSt
    Qr = 0.5 * (Qr + np.swapaxes(Qr, 1, 2))
    G = B @ RiBt
    G = 0.5 * (G + np.swapaxes(G, 1, 2))
    # balance the cost scale (Q, R) -> (c Q, c R): P -> c P, G -> G / c, with ||c Q|| = ||G / c||
    q_norm = float(np.linalg.norm(Qr, axis=(1, 2)).max())
    g_norm = float(np.linalg.norm(G, axis=(1, 2)).max())
    c = np.sqrt(g_norm / q_norm) if q_norm > 0.0 and g_norm > 0.0 else 1.0
    L, M = _collapse_pencil(Ar, G / c, c * Qr)
    try:
        _, _, alpha, beta, _, Z = sla.ordqz(L, M, sort="iuc", output="real")
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise SolverError(f"periodic_lqr(method='collapse'): ordered QZ failed: {exc}") from exc
    a_abs = np.abs(alpha)
    b_abs = np.abs(beta)
    n_near = int(np.sum(np.abs(a_abs - b_abs) <= _UNIT_CIRCLE_TOL * np.maximum(a_abs, b_abs)))
    n_in = int(np.sum(a_abs < (1.0 - _UNIT_CIRCLE_TOL) * b_abs))
    if n_near > 0 or n_in != n:
        raise NotStabilizableError(
            "periodic_lqr: no stabilising periodic Riccati solution: (A,B) not stabilisable or "
            f"(A,Q) not detectable: {n_near} eigenvalues of the collapsed symplectic pencil "
            f"on/near the unit circle, {n_in} strictly inside (expected {n})"
        )
    U11 = Z[:n, :n]
    U21 = Z[n:, :n]
    cond = np.linalg.cond(U11)
    if not np.isfinite(cond) or cond > _MAX_COND_U11:
        raise NotStabilizableError(
            "periodic_lqr: no stabilising periodic Riccati solution: (A,B) not stabilisable or "
            "(A,Q) not detectable: the stable deflating subspace has a singular upper block "
            f"(cond(U11) = {cond:.3g}); an unstable mode is uncontrollable in every step"
        )
    P0 = np.linalg.solve(U11.T, U21.T).T  # P0 = U21 U11^{-1}
    return _sym(P0) / c


def _p0_iteration(
    A: np.ndarray,
    B: np.ndarray,
    Q: np.ndarray,
    R: np.ndarray,
    S: np.ndarray,
    tol: float,
    max_iter: int,
) -> tuple[np.ndarray, int, bool]:
    """Backward Riccati iteration from ``P_N = 0``; return ``(P_0, sweeps, converged)``."""
    n = A.shape[1]
    P0 = np.zeros((n, n))
    for sweep in range(1, max_iter + 1):
        with np.errstate(over="ignore", invalid="ignore"):
            _, _, P0_new = _backward_sweep(A, B, Q, R, S, P0)
            nrm = np.linalg.norm(P0_new)
        if not np.isfinite(nrm) or nrm > 1e150:
            raise NotStabilizableError(
                "periodic_lqr(method='iteration'): backward Riccati iteration diverged "
                f"(||P_0|| = {nrm:.3g} after {sweep} sweeps): (A,B) not stabilisable or (A,Q) "
                "not detectable"
            )
        step = np.linalg.norm(P0_new - P0) / max(1.0, nrm)
        P0 = P0_new
        if step <= 0.1 * tol:
            return P0, sweep, True
    return P0, max_iter, False


def periodic_lqr(
    A: ArrayLike,
    B: ArrayLike,
    Q: ArrayLike,
    R: ArrayLike,
    *,
    S: ArrayLike | None = None,
    method: str = "collapse",
    tol: float = 1e-10,
    max_iter: int = 100_000,
) -> PeriodicLQRResult:
    """Discrete-time periodic LQR via the stabilising periodic Riccati solution.

    Solves the PDRE (module docstring) for ``x_{k+1} = A_k x_k + B_k u_k`` with period ``N`` and
    the cost ``sum_k x_k' Q_k x_k + 2 x_k' S_k u_k + u_k' R_k u_k``; the optimal feedback is
    ``u_k = -K_k x_k`` with ``K_k = (R_k + B_k' P_{k+1} B_k)^{-1} (B_k' P_{k+1} A_k + S_k')`` and
    ``P_N = P_0``.

    Parameters
    ----------
    A : array_like, shape (N, n, n)
        State matrices ``A_0 ... A_{N-1}`` (a single ``(n, n)`` matrix means ``N = 1``).
    B : array_like, shape (N, n, m) or (n, m)
        Input matrices (a single matrix is used at every step).
    Q : array_like, shape (n, n) or (N, n, n)
        State weights, symmetric positive semidefinite.
    R : array_like, shape (m, m) or (N, m, m)
        Input weights, symmetric positive definite.
    S : array_like, shape (n, m) or (N, n, m), optional
        Cross weights; ``[[Q_k, S_k], [S_k', R_k]]`` must be positive semidefinite.
    method : {"collapse", "lifted", "iteration"}, optional
        ``"collapse"`` (default): the cross term is removed (``A -> A - B R^{-1} S'``,
        ``Q -> Q - S R^{-1} S'``), the N pencils ``L_k - lambda M_k`` with
        ``L_k = [[A_k, 0], [-Q_k, I]]``, ``M_k = [[I, G_k], [0, A_k']]`` and
        ``G_k = B_k R_k^{-1} B_k'`` are collapsed by orthogonal swaps (QR factorisations, no
        inverses) into one 2n x 2n pencil, whose stable deflating subspace ``[U11; U21]`` from
        :func:`scipy.linalg.ordqz` (``sort="iuc"``) gives ``P_0 = U21 U11^{-1}``. Cost
        ``O(N n^3)``.
        ``"lifted"``: reference solution of the lifted time-invariant problem over one period
        (monodromy ``Phi``, lifted input ``Gamma`` and lifted weights including the cross terms
        of the intermediate states) with :func:`scipy.linalg.solve_discrete_are`; cost
        ``O(N^2 m^2 n + (N m)^3)``, accurate only while ``Phi`` is moderately conditioned.
        ``"iteration"``: backward Riccati iteration from ``P_N = 0`` until ``P_0`` changes by
        less than ``tol / 10`` (relative) over one period; converges linearly with rate
        ``max|closed_loop_multipliers|**2``.
        In all methods ``P_1 ... P_{N-1}`` and the gains follow from the backward Riccati
        recursion ``P_k = RHS_k(P_{k+1})`` started at ``P_N = P_0`` (stable: errors are damped
        by the closed loop). If the periodic residual still exceeds ``tol``, up to 50 further
        backward sweeps (``P_0 <- RHS_0(P_1)``) are applied while they reduce it; the count is
        reported in ``refinement_sweeps``.
    tol : float, optional
        Target relative periodic Riccati residual (see :func:`periodic_riccati_residual`).
        ``converged`` reports whether it was reached; a residual above ``sqrt(tol)`` is an
        error.
    max_iter : int, optional
        Maximum number of period sweeps of ``method="iteration"`` (then ``converged`` tells
        whether the residual reached ``tol``).

    Returns
    -------
    PeriodicLQRResult
        Gains ``K`` (N, m, n), solution ``P`` (N, n, n), closed-loop multipliers, residual,
        ``converged`` flag and ``message``.

    Raises
    ------
    InputError
        Bad shapes, non-finite entries, ``R_k`` not symmetric positive definite, ``Q_k`` not
        symmetric positive semidefinite, unknown ``method`` or bad ``tol``/``max_iter``; the
        message names the argument (and the step ``k`` for per-step weights).
    NotStabilizableError
        No stabilising periodic solution exists (numerically): ``(A, B)`` not stabilisable or
        ``(A, Q)`` has an unobservable mode on/near the unit circle. No gain is returned.
    SolverError
        The residual stays above ``sqrt(tol)`` after refinement, the lifted problem is too
        ill-conditioned for :func:`scipy.linalg.solve_discrete_are`, or a LAPACK routine failed.
    ConvergenceError
        ``method="iteration"`` stopped at ``max_iter`` with a gain that is not yet stabilising
        or a residual above ``sqrt(tol)`` (``result`` holds the last ``P``). If the gain is
        stabilising and the residual is ``<= sqrt(tol)`` the result is returned with
        ``converged=False`` instead.

    Notes
    -----
    ``RHS_k`` is evaluated in the algebraically equivalent Joseph form
    ``(A_k - B_k K_k)' P_{k+1} (A_k - B_k K_k) + Q_k - S_k K_k - K_k' S_k' + K_k' R_k K_k``,
    which avoids the cancellation of the textbook form for strongly unstable ``A_k``.
    The other ``P_k`` could also be obtained by collapsing the pencil cyclically from each
    ``k`` (``O(N^2 n^3)``); the backward recursion is used instead and the periodic residual
    (which closes the loop ``P_N = P_0``) is verified.

    Examples
    --------
    >>> import numpy as np
    >>> A = np.array([[[2.0]]]); B = np.array([[[1.0]]])
    >>> res = periodic_lqr(A, B, np.eye(1), np.eye(1))
    >>> bool(np.isclose(res.P[0, 0, 0], 2 + np.sqrt(5)))
    True
    """
    if method not in METHODS:
        raise InputError(f"method: expected one of {', '.join(map(repr, METHODS))}, got {method!r}")
    if isinstance(tol, bool) or not isinstance(tol, (int, float, np.integer, np.floating)):
        raise InputError(f"tol: expected a positive finite number, got {tol!r}")
    tol = float(tol)
    if not 0.0 < tol < np.inf:
        raise InputError(f"tol: expected a positive finite number, got {tol!r}")
    if isinstance(max_iter, bool) or not isinstance(max_iter, (int, np.integer)) or max_iter < 1:
        raise InputError(f"max_iter: expected a positive integer, got {max_iter!r}")
    A_, B_ = _check_AB(A, B)
    N, n, m = B_.shape
    Q_, R_, S_ = _check_weights(Q, R, S, N, n, m)

    sweeps = 0
    max_refine = _MAX_REFINE_SWEEPS
    iteration_done = True
    if method == "collapse":
        P0 = _p0_collapse(A_, B_, Q_, R_, S_)
    elif method == "lifted":
        P0 = _p0_lifted(A_, B_, Q_, R_, S_)
    else:
        P0, sweeps, iteration_done = _p0_iteration(A_, B_, Q_, R_, S_, tol, int(max_iter))
        max_refine = 0  # the iteration is its own refinement; respect max_iter

    try:
        with np.errstate(over="ignore", invalid="ignore"):
            P, K, P0_new = _backward_sweep(A_, B_, Q_, R_, S_, P0)
            res = _sweep_residual(P, P0_new)
            refine = 0
            while res > tol and refine < max_refine:
                P_t, K_t, P0_t = _backward_sweep(A_, B_, Q_, R_, S_, P0_new)
                res_t = _sweep_residual(P_t, P0_t)
                if not res_t < res:
                    break
                P, K, P0_new, res = P_t, K_t, P0_t, res_t
                refine += 1
    except np.linalg.LinAlgError as exc:
        raise SolverError(
            f"periodic_lqr(method={method!r}): R_k + B_k' P_(k+1) B_k singular in the backward "
            f"Riccati recursion: {exc}"
        ) from exc
    if not (np.all(np.isfinite(P)) and np.all(np.isfinite(K)) and np.isfinite(res)):
        raise NotStabilizableError(
            f"periodic_lqr(method={method!r}): the backward Riccati recursion from P_0 "
            "overflowed: no stabilising periodic solution ((A,B) not stabilisable or (A,Q) not "
            "detectable)"
        )

    mult = _multipliers(A_ - B_ @ K)
    rho = float(np.abs(mult[0]))
    if not iteration_done and not (rho < 1.0 - _UNIT_CIRCLE_TOL and res <= np.sqrt(tol)):
        raise ConvergenceError(
            f"periodic_lqr(method='iteration'): not converged within max_iter = {max_iter} "
            f"sweeps (periodic residual {res:.3g}, largest closed-loop multiplier modulus "
            f"{rho:.6g}); increase max_iter or use method='collapse'",
            result=P,
        )
    if not rho < 1.0 - _UNIT_CIRCLE_TOL:
        raise NotStabilizableError(
            f"periodic_lqr(method={method!r}): the computed gain is not stabilising "
            f"(largest closed-loop multiplier modulus {rho:.12g}); (A,B) not stabilisable or "
            "(A,Q) not detectable: eigenvalues on/near the unit circle"
        )
    if not res <= np.sqrt(tol):
        raise SolverError(
            f"periodic_lqr(method={method!r}): periodic Riccati residual {res:.3g} > sqrt(tol) = "
            f"{np.sqrt(tol):.3g} after {refine} refinement sweeps (ill-conditioned problem; "
            f"largest closed-loop multiplier modulus {rho:.6g})"
        )
    converged = res <= tol
    total = sweeps + refine
    if converged:
        message = (
            f"{method}: residual {res:.3g} <= tol = {tol:.3g} ({total} sweeps), largest "
            f"closed-loop multiplier modulus {rho:.6g}"
        )
    else:
        why = (
            f"max_iter = {max_iter} reached"
            if not iteration_done
            else "refinement stagnated at the rounding level or reached its sweep limit"
        )
        message = (
            f"{method}: residual {res:.3g} > tol = {tol:.3g} after {total} sweeps ({why}; "
            f"max ||P_k||_F = {max(float(np.linalg.norm(p)) for p in P):.3g}); largest "
            f"closed-loop multiplier modulus {rho:.6g}"
        )
    return PeriodicLQRResult(
        K=K,
        P=P,
        closed_loop_multipliers=mult,
        riccati_residual=res,
        method=method,
        converged=converged,
        message=message,
        refinement_sweeps=total,
    )
