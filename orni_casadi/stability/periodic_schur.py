"""Eigenvalues of a product of matrices without forming the product (periodic Schur / QZ).

The eigenvalues of Φ_{N-1} ⋯ Φ_1 Φ_0 span many orders of magnitude when the factors are
strongly contracting or expanding; forming the product first loses every eigenvalue smaller
than ε·(largest) (Bojanczyk, Golub & Van Dooren 1992). SLICOT's periodic Hessenberg reduction
(MB03VD) and the periodic QZ algorithm with per-eigenvalue scaling (MB03BD) work on the
factors and return each eigenvalue as (α_r + iα_i)/β · 2^scal, so its logarithm is exact even
where the eigenvalue itself under- or overflows.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..errors import InputError, SolverError

__all__ = ["ProductEigenvalues", "product_eigenvalues"]

_LN2 = float(np.log(2.0))


@dataclass(frozen=True, eq=False)
class ProductEigenvalues:
    """Eigenvalues λ of a matrix product, sorted by modulus, descending.

    Attributes
    ----------
    values : ndarray of complex
        λ; may be 0 or inf where |λ| is outside the floating-point range.
    log_moduli : ndarray of float
        ln |λ|, exact even where ``values`` under- or overflows.
    angles : ndarray of float
        arg λ in (−π, π].
    method : str
        ``"periodic-schur"`` or ``"product"``.
    """

    values: np.ndarray
    log_moduli: np.ndarray
    angles: np.ndarray
    method: str

    def __repr__(self) -> str:
        top = float(np.max(self.log_moduli)) if self.log_moduli.size else float("nan")
        return (f"ProductEigenvalues({self.values.size} eigenvalues, {self.method}, "
                f"max ln|lambda|={top:.6g})")


def _check_factors(factors: Sequence[np.ndarray] | np.ndarray) -> np.ndarray:
    a = np.asarray(factors, dtype=float)
    if a.ndim != 3 or a.shape[1] != a.shape[2]:
        raise InputError(f"factors: expected an array (N, n, n) of square matrices, got {a.shape}")
    if a.shape[0] < 1 or a.shape[1] < 1:
        raise InputError(f"factors: expected at least one non-empty factor, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise InputError("factors: non-finite entries")
    return a


def _sorted(log_mod: np.ndarray, ang: np.ndarray, method: str) -> ProductEigenvalues:
    # Conjugate pairs stay together: sort by modulus, then by angle (positive first).
    order = np.lexsort((-ang, -np.round(log_mod, 12)))
    log_mod, ang = log_mod[order], ang[order]
    with np.errstate(over="ignore", under="ignore"):
        vals = np.exp(log_mod) * np.exp(1j * ang)
    vals = np.where(np.abs(ang) < 1e-300, vals.real + 0j, vals)
    return ProductEigenvalues(vals, log_mod, ang, method)


def product_eigenvalues(factors: Sequence[np.ndarray] | np.ndarray, *,
                        method: str = "periodic-schur") -> ProductEigenvalues:
    """Eigenvalues of ``factors[N-1] @ … @ factors[1] @ factors[0]``.

    Parameters
    ----------
    factors : array (N, n, n)
        The factors in the order they act: ``factors[0]`` first (for an orbit, the transition
        matrix of segment 0).
    method : {"periodic-schur", "product"}
        ``"product"`` forms the product explicitly (for comparison only: it loses the small
        eigenvalues of long or stiff products).
    """
    a = _check_factors(factors)
    if method == "product":
        prod = np.eye(a.shape[1])
        for f in a:
            prod = f @ prod
        ev = np.linalg.eigvals(prod)
        with np.errstate(divide="ignore"):
            return _sorted(np.log(np.abs(ev)), np.angle(ev), method)
    if method != "periodic-schur":
        raise InputError(f"method: expected 'periodic-schur' or 'product', got {method!r}")
    import ctrlsys

    n_fac, n = a.shape[0], a.shape[1]
    # SLICOT wants A_1 A_2 ⋯ A_K with A_1 acting last: reverse the order, stack as (n, n, K).
    stack = np.asfortranarray(np.transpose(a[::-1], (1, 2, 0)))
    if n == 1:
        h = stack
    else:
        h, _tau, info = ctrlsys.mb03vd(n, n_fac, 1, n, stack.copy(order="F"))
        if info != 0:
            raise SolverError(f"periodic Hessenberg reduction (MB03VD) failed, info={info}", info)
        h = np.array(h, order="F")
        # MB03VD leaves Householder vectors below the (sub)diagonal: clear them.
        h[np.tri(n, n, -2, dtype=bool), 0] = 0.0
        h[np.tri(n, n, -1, dtype=bool), 1:] = 0.0
    out = ctrlsys.mb03bd("E", "C", "N", n_fac, n, 1, 1, n, np.ones(n_fac, dtype=np.int32),
                         np.asfortranarray(h))
    alphar, alphai, beta, scal, _iwarn, info = out[2:8]
    if info != 0:
        raise SolverError(f"periodic QZ (MB03BD) did not converge, info={info}", info)
    alpha = np.asarray(alphar) + 1j * np.asarray(alphai)
    beta = np.asarray(beta, dtype=float)
    if np.any(beta == 0.0):
        raise SolverError("periodic QZ (MB03BD) returned an infinite eigenvalue", "beta=0")
    with np.errstate(divide="ignore"):
        log_mod = np.log(np.abs(alpha)) - np.log(np.abs(beta)) + np.asarray(scal) * _LN2
    ang = np.angle(alpha * np.sign(beta))
    return _sorted(log_mod, ang, method)
