"""Smooth, exact stability conditions on a monodromy matrix, for use as NLP constraints.

The spectral radius ρ(M) is not a smooth function of M (it has kinks where two multipliers
have the same modulus and is not differentiable at a multiple eigenvalue), so it makes a poor
NLP constraint. The *set* {M : ρ(M) ≤ r} is, however, described exactly by polynomial
inequalities in the entries of M:

1. The characteristic polynomial det(zI − M) = z^n + c_1 z^{n−1} + … + c_n, by the
   Faddeev–LeVerrier recursion (polynomial in M).
2. For an autonomous orbit the trivial multiplier 1 is divided out, q(z) = det(zI − M)/(z − 1),
   by synthetic division (exact when the orbit is periodic, as the NLP constraints enforce).
3. Scaling z = r w maps the disc |z| ≤ r to the unit disc; the Cayley (bilinear) transform
   w = (1 + s)/(1 − s) maps the unit disc onto the left half-plane:
   Q(s) = (1 − s)^m P((1 + s)/(1 − s)).
4. Q is Hurwitz iff (Liénard–Chipart) all its coefficients are positive and the Hurwitz
   determinants Δ_{m−1}, Δ_{m−3}, … are positive.

All conditions ≥ 0 therefore describes the closure of {ρ(M) < r}: smooth (polynomial)
constraints whose CasADi derivatives (Jacobian and Hessian) are exact.

Limits: the conditions are polynomials of degree up to n(m − 1) in the entries of M, so their
scale varies strongly and, for n beyond ~8, the Hurwitz determinants become ill-conditioned;
the Faddeev–LeVerrier coefficients lose the tiny multipliers of a strongly contracting orbit
(harmless for a bound on the largest one); the conditions bound *all* (non-trivial) multipliers
at once and are not a measure of ρ to minimise. On the boundary several conditions may be
active together (a multiplier pair on the circle), which is a degenerate constraint set only
in exceptional cases.
"""

from __future__ import annotations

from functools import lru_cache

import casadi as ca
import numpy as np
from numpy.polynomial import polynomial as npoly

from ..errors import InputError

__all__ = [
    "charpoly_coefficients",
    "deflate_unit_root",
    "schur_stability_conditions",
    "spectral_radius_conditions",
]


def charpoly_coefficients(m):
    """Coefficients [1, c_1, …, c_n] of det(zI − M), highest power first (Faddeev–LeVerrier).

    Parameters
    ----------
    m : ndarray, casadi.DM, casadi.SX or casadi.MX (n, n)
        The matrix; for a CasADi type the result is a column of the same type, polynomial in
        the entries of ``m``.
    """
    numeric = isinstance(m, np.ndarray)
    mm = ca.DM(m) if numeric else m
    n = mm.shape[0]
    if mm.shape != (n, n) or n < 1:
        raise InputError(f"m: expected a square matrix, got shape {mm.shape}")
    coeffs = [1.0]
    mk = type(mm).zeros(n, n)
    for k in range(1, n + 1):
        mk = ca.mtimes(mm, mk) + coeffs[-1] * type(mm).eye(n)
        coeffs.append(-ca.trace(ca.mtimes(mm, mk)) / k)
    out = ca.vertcat(*[type(mm)(c) if not hasattr(c, "shape") else c for c in coeffs])
    return np.asarray(ca.DM(out)).ravel() if numeric else out


def deflate_unit_root(coeffs):
    """Divide a monic polynomial (highest power first) by (z − 1); the remainder is dropped.

    Parameters
    ----------
    coeffs : ndarray or CasADi column
        Coefficients, highest power first.
    """
    numeric = isinstance(coeffs, np.ndarray)
    c = ca.DM(coeffs) if numeric else coeffs
    m = c.numel()
    if m < 2:
        raise InputError("coeffs: a polynomial of degree >= 1 is needed to deflate a root")
    q = [c[0]]
    for k in range(1, m - 1):
        q.append(c[k] + q[-1])
    out = ca.vertcat(*q)
    return np.asarray(ca.DM(out)).ravel() if numeric else out


@lru_cache(maxsize=16)
def _conditions_function(m: int) -> ca.Function:
    """``cond(a, r) -> g``: Liénard–Chipart conditions of the Cayley transform of a(z/r)."""
    a = ca.SX.sym("a", m + 1)  # highest power first, a[0] = 1 for a monic polynomial
    r = ca.SX.sym("r")
    scaled = [a[k] / r ** k for k in range(m + 1)]
    # Q(s) = Σ_k a_k (1 + s)^{m−k} (1 − s)^k, coefficients in ascending powers of s.
    basis = np.zeros((m + 1, m + 1))
    for k in range(m + 1):
        poly = npoly.polymul(npoly.polypow([1.0, 1.0], m - k), npoly.polypow([1.0, -1.0], k))
        basis[:, k] = np.pad(poly, (0, m + 1 - poly.size))
    q_asc = ca.mtimes(ca.DM(basis), ca.vertcat(*scaled))
    b = [q_asc[m - i] for i in range(m + 1)]  # b_0 s^m + b_1 s^{m−1} + … + b_m
    conds = list(b)
    hur = ca.SX.zeros(m, m)
    for i in range(m):
        for j in range(m):
            idx = 2 * (j + 1) - (i + 1)
            if 0 <= idx <= m:
                hur[i, j] = b[idx]
    for k in range(m - 1, 1, -2):
        conds.append(ca.det(hur[:k, :k]))
    return ca.Function(f"schur_conditions_{m}", [a, r], [ca.vertcat(*conds)], ["a", "r"],
                       ["g"])


def schur_stability_conditions(coeffs, radius: float = 1.0):
    """Smooth conditions g(a) ≥ 0 ⇔ every root of the polynomial a has |z| ≤ ``radius``.

    Parameters
    ----------
    coeffs : array or casadi column
        Monic polynomial coefficients, highest power first (length m + 1).
    radius : float
        The bound r > 0 on the moduli of the roots.

    Returns
    -------
    The vector g (NumPy array for numeric input, else a CasADi expression); the roots lie in
    the open disc |z| < r iff every entry of g is > 0 (Cayley transform + Liénard–Chipart).
    """
    if not (np.isfinite(radius) and radius > 0):
        raise InputError(f"radius: expected a positive number, got {radius!r}")
    numeric = isinstance(coeffs, (np.ndarray, list, tuple))
    c = ca.DM(np.asarray(coeffs, dtype=float)) if numeric else coeffs
    m = c.numel() - 1
    if m < 1:
        raise InputError("coeffs: expected a polynomial of degree >= 1")
    g = _conditions_function(m)(c, float(radius))
    return np.asarray(ca.DM(g)).ravel() if numeric else g


def spectral_radius_conditions(m, max_radius: float = 1.0, *, deflate_trivial: bool = False):
    """Smooth conditions g(M) ≥ 0 ⇔ ρ(M) ≤ ``max_radius`` (optionally ignoring multiplier 1).

    See the module docstring for the method and its limits.

    Parameters
    ----------
    m : ndarray or CasADi matrix (n, n)
        The monodromy matrix (numeric or symbolic).
    max_radius : float
        The bound on the spectral radius.
    deflate_trivial : bool
        Divide the trivial multiplier of an autonomous orbit (μ = 1) out of the
        characteristic polynomial first.
    """
    c = charpoly_coefficients(m)
    if deflate_trivial:
        c = deflate_unit_root(c)
        if (c.size if isinstance(c, np.ndarray) else c.numel()) < 2:
            raise InputError("m: a 1x1 monodromy has only the trivial multiplier")
    return schur_stability_conditions(c, max_radius)
