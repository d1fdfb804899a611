"""Floquet multipliers, modes and the modal table of a periodic orbit (Dietl & Garcia, Sec. IV).

The multipliers are the eigenvalues of the monodromy matrix M = Φ_{N-1} ⋯ Φ_0. They are
computed from the factors Φ_k by the periodic Schur / QZ method (see
:mod:`orni_casadi.stability.periodic_schur`), so their logarithms stay exact when the multipliers
span many orders of magnitude. The modes (eigenvectors) come from the explicit monodromy
matrix, refined by inverse iteration at the accurate multiplier; for multipliers below
ε·max|μ| the vectors are as inaccurate as the explicit product (documented weakness).
"""

from __future__ import annotations

import html
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from functools import cached_property
from typing import Any

import numpy as np
import scipy.linalg as sla

from ..discretization import Shooting
from ..errors import InputError
from ..orbits.base import Orbit, as_orbit
from .periodic_schur import product_eigenvalues

__all__ = ["FloquetResult", "Mode", "floquet", "floquet_from_collocation", "modal_properties"]


@dataclass(frozen=True, eq=False)
class Mode:
    """One Floquet mode and its continuous-time reading.

    ``exponent`` is λ = ln(μ)/T (1/s); for a complex pair ``natural_frequency`` ω_n = |λ| (rad/s),
    ``damping_ratio`` ζ = −Re λ/|λ| and ``settling_time`` 4/(ζ ω_n) (s). Real modes have a
    ``doubling_time`` ln 2/λ (unstable) or a ``time_constant`` −1/λ (stable).
    """

    multiplier: complex
    modulus: float
    log_modulus: float
    exponent: complex
    kind: str
    doubling_time: float | None
    time_constant: float | None
    damping_ratio: float | None
    natural_frequency: float | None
    settling_time: float | None
    vector: np.ndarray

    def __repr__(self) -> str:
        return f"Mode({self.kind}, mu={self.multiplier:.6g}, |mu|={self.modulus:.6g})"


def modal_properties(multiplier: complex, period: float, *, log_modulus: float | None = None
                     ) -> dict[str, object]:
    """Continuous-time reading of one multiplier μ over the period T (units of T).

    Parameters
    ----------
    multiplier : complex
        The Floquet multiplier μ.
    period : float
        The period T.
    log_modulus : float, optional
        ln |μ| when known more accurately than from μ (periodic Schur).
    """
    mu = complex(multiplier)
    lm = float(np.log(abs(mu))) if log_modulus is None else float(log_modulus)
    ang = float(np.angle(mu))
    lam = complex(lm / period, ang / period)
    out: dict[str, object] = dict(exponent=lam, doubling_time=None, time_constant=None,
                                  damping_ratio=None, natural_frequency=None, settling_time=None)
    if abs(mu.imag) > 1e-12 * max(abs(mu), 1e-300) and abs(ang) < np.pi:
        wn = abs(lam)
        zeta = -lam.real / wn
        out.update(kind="complex", natural_frequency=wn, damping_ratio=zeta,
                   settling_time=(4.0 / (zeta * wn)) if zeta > 0 else None)
    elif mu.real < 0:
        # A negative real multiplier: the mode flips sign every period (period doubling).
        out.update(kind="negative-real")
        if lam.real > 0:
            out["doubling_time"] = np.log(2.0) / lam.real
        elif lam.real < 0:
            out["time_constant"] = -1.0 / lam.real
    else:
        if lam.real > 0:
            out.update(kind="real-unstable", doubling_time=np.log(2.0) / lam.real)
        elif lam.real < 0:
            out.update(kind="real-stable", time_constant=-1.0 / lam.real)
        else:
            out.update(kind="real-neutral")
    return out


@dataclass(frozen=True, eq=False)
class FloquetResult:
    """Floquet analysis of a periodic orbit.

    Attributes
    ----------
    multipliers : ndarray of complex (n,)
        Sorted by modulus, descending (conjugate pairs adjacent, positive imaginary first).
    log_moduli : ndarray (n,)
        ln |μ| from the periodic Schur method (exact where |μ| under/overflows).
    exponents : ndarray of complex (n,)
        ln(μ)/T, 1/time unit of the system.
    modes : ndarray of complex (n, n)
        Column j is the eigenvector of M for ``multipliers[j]`` (unit 2-norm).
    modes_table : list of Mode
        The modal reading of each multiplier (paper Sec. IV).
    trivial_index : int or None
        For autonomous systems, the multiplier nearest 1 whose mode is the flow direction.
    trivial_error : float or None
        |μ_trivial − 1|.
    spectral_radius : float
        max |μ| excluding the trivial multiplier.
    stable : bool
        All multipliers (but the trivial one) inside the unit circle.
    product_multipliers : ndarray of complex
        Eigenvalues of the explicitly formed monodromy matrix, for comparison.
    orbit : Orbit or None
        The orbit analysed (for :attr:`multiplier_errors`).
    """

    multipliers: np.ndarray
    log_moduli: np.ndarray
    exponents: np.ndarray
    modes: np.ndarray
    modes_table: list[Mode]
    trivial_index: int | None
    trivial_error: float | None
    spectral_radius: float
    stable: bool
    period: float
    node: int
    product_multipliers: np.ndarray
    state_names: tuple[str, ...]
    orbit: Orbit | None = field(default=None, repr=False)

    @cached_property
    def multiplier_errors(self) -> np.ndarray:
        """Estimated error of each multiplier (same order as :attr:`multipliers`), computed on
        first use: 2 |μ − μ_ref| (a safety factor 2), μ_ref the multipliers of the orbit
        re-solved on an accurate rk8 grid of at least 20 segments
        (:func:`~orni_casadi.orbits.shooting.reference_factors`), plus a rounding floor of
        1e-13·max(1, |μ|). NaN when the orbit is not known."""
        n = len(self.multipliers)
        if self.orbit is None:
            return np.full(n, np.nan)
        from ..orbits.shooting import reference_factors

        orb = self.orbit
        # Reference grid of at least 20 segments (a multiple of the orbit's), started on the
        # orbit's own trajectory: short segments keep the reference integration cheap.
        k = int(np.ceil(20 / orb.segments))
        _, states = orb.trajectory(k)
        phi, how = reference_factors(orb.system, states[:-1], orb.period, orb.t0,
                                     p_values=orb.p_values)
        if not how.startswith("re-solved"):
            return np.full(n, np.inf)  # the accurate grid did not confirm the orbit
        ref = product_eigenvalues(phi).values
        used = np.zeros(n, dtype=bool)
        errs = np.empty(n)
        for j in np.argsort(-np.abs(self.multipliers)):
            dist = np.where(used, np.inf, np.abs(ref - self.multipliers[j]))
            k = int(np.argmin(dist))
            used[k] = True
            errs[j] = dist[k]
        return 2.0 * errs + 1e-13 * np.maximum(1.0, np.abs(self.multipliers))

    def __repr__(self) -> str:
        status = "stable" if self.stable else "unstable"
        n = len(self.multipliers)
        lead = self.multipliers[0] if n else complex("nan")
        text = f"{lead.real:.6g}" if abs(lead.imag) == 0 else f"{lead:.6g}"
        triv = "" if self.trivial_index is None else f", trivial #{self.trivial_index}"
        return (f"FloquetResult({status}, rho={self.spectral_radius:.6g}, {n} multipliers, "
                f"largest {text}, T={self.period:.6g}{triv})")

    def __str__(self) -> str:
        return self.table()

    def _repr_html_(self) -> str:
        """The modal table as an HTML table (Jupyter)."""
        head = ["#", "multiplier", "|μ|", "kind", "t_double", "τ", "ζ", "ω_n", "t_settle"]

        def fmt(v: float | None) -> str:
            return "–" if v is None else f"{v:.4g}"

        rows = []
        for j, m in enumerate(self.modes_table):
            mu = m.multiplier
            s = f"{mu.real:.6g}{mu.imag:+.6g}i" if m.kind == "complex" else f"{mu.real:.6g}"
            cells = [str(j), s, f"{m.modulus:.5g}", m.kind, fmt(m.doubling_time),
                     fmt(m.time_constant), fmt(m.damping_ratio), fmt(m.natural_frequency),
                     fmt(m.settling_time)]
            rows.append("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in cells) + "</tr>")
        caption = html.escape(repr(self))
        return ("<table><caption>" + caption + "</caption><thead><tr>"
                + "".join(f"<th>{html.escape(h)}</th>" for h in head)
                + "</tr></thead><tbody>" + "".join(rows) + "</tbody></table>")

    def table(self, *, errors: bool = False, labels: Sequence[str] | None = None) -> str:
        """The modal table as plain text (the paper's Section IV quantities).

        Parameters
        ----------
        errors : bool
            Add the column of :attr:`multiplier_errors` (computed on first use).
        labels : sequence of str, optional
            One label per mode (e.g. which states it lives in), as a last column.
        """
        head = (f"{'#':>2} {'multiplier':>26} {'|mu|':>10} {'kind':>14} {'t_double':>9} "
                f"{'tau':>9} {'zeta':>7} {'w_n':>8} {'t_settle':>9}")
        errs = self.multiplier_errors if errors else None
        if errors:
            head += f" {'err(mu)':>8}"
        if labels is not None:
            labels = [str(s) for s in labels]
            if len(labels) != len(self.modes_table):
                raise InputError(f"labels: expected {len(self.modes_table)} labels, got "
                                 f"{len(labels)}")
            head += f"  {'states':<12}"
        lines = [head, "-" * len(head)]

        def fmt(v: float | None, w: int = 9, p: int = 4) -> str:
            return f"{v:>{w}.{p}g}" if v is not None else f"{'-':>{w}}"

        for j, m in enumerate(self.modes_table):
            mu = m.multiplier
            s = f"{mu.real:.6g}{mu.imag:+.6g}i" if m.kind == "complex" else f"{mu.real:.6g}"
            tag = " (trivial)" if j == self.trivial_index else ""
            lines.append(f"{j:>2} {s:>26} {m.modulus:>10.5g} {m.kind:>14} "
                         f"{fmt(m.doubling_time)} {fmt(m.time_constant)} "
                         f"{fmt(m.damping_ratio, 7, 3)} {fmt(m.natural_frequency, 8)} "
                         f"{fmt(m.settling_time)}"
                         + (f" {errs[j]:>8.1e}" if errs is not None else "")
                         + (f"  {labels[j]:<12}" if labels is not None else "") + tag)
        return "\n".join(lines if labels is None else [line.rstrip() for line in lines])


def _mode_vectors(m: np.ndarray, mults: np.ndarray) -> np.ndarray:
    n = m.shape[0]
    vecs = np.zeros((n, n), dtype=complex)
    scale = max(np.linalg.norm(m, 2), 1e-300)
    for j, mu in enumerate(mults):
        if not np.isfinite(mu):
            continue
        a = m - mu * np.eye(n)
        # Inverse iteration at the accurate multiplier: the null vector of M − μI.
        _, _, vh = sla.svd(a)
        v = vh[-1].conj()
        for _ in range(2):
            try:
                with warnings.catch_warnings():
                    # inverse iteration: the shifted matrix is near-singular by design
                    warnings.simplefilter("ignore", sla.LinAlgWarning)
                    w = sla.solve(a + 1e-14 * scale * np.eye(n), v)
            except (sla.LinAlgError, ValueError):
                break
            if not np.all(np.isfinite(w)) or np.linalg.norm(w) == 0:
                break
            v = w / np.linalg.norm(w)
        k = int(np.argmax(np.abs(v)))
        v = v * (abs(v[k]) / v[k]) if v[k] != 0 else v
        # Pairs share one phase convention: the conjugate mode is the conjugate vector.
        vecs[:, j] = v / np.linalg.norm(v)
    return vecs


def floquet(orbit: Orbit, *, node: int = 0, method: str = "periodic-schur",
            trivial_tol: float = 1e-4, discretization: Shooting | None = None
            ) -> FloquetResult:
    """Floquet multipliers, modes and modal table of a periodic orbit.

    Parameters
    ----------
    orbit : Orbit
        A converged orbit of any discretisation (its ``segment_matrices`` are the factors:
        the segment Jacobians of shooting, the condensed element transition matrices of
        collocation — exact for the discretisation).
    node : int
        The monodromy matrix is taken at this node (cyclic reordering of the factors): the
        multipliers do not depend on it, the modes do.
    method : {"periodic-schur", "product"}
        How the multipliers are computed (``"product"``: from the explicit monodromy matrix).
    trivial_tol : float
        For autonomous systems, the tolerance |μ − 1| below which the multiplier whose mode
        is most parallel to the flow is flagged trivial (it is identified either way).
    discretization : Shooting, optional
        Analyse the orbit's shooting view on this grid instead (one Newton solve started on
        the orbit, see :meth:`Orbit.shooting_view`): for a collocation orbit, multipliers
        independent of the collocation mesh. Raises :class:`ConvergenceError` if that solve
        fails.
    """
    orbit = as_orbit(orbit)
    if discretization is not None:
        orbit = orbit.shooting_view(discretization).raise_if_failed()
    if not orbit.converged:
        raise InputError(f"orbit: not converged ({orbit.message}); its multipliers are "
                         "meaningless")
    factors = np.asarray(orbit.segment_matrices)
    if factors.ndim != 3:
        raise InputError("orbit: expected segment_matrices of shape (N, n, n)")
    n_seg = factors.shape[0]
    if not 0 <= node < n_seg:
        raise InputError(f"node: expected 0 <= node < {n_seg}, got {node}")
    order = list(range(node, n_seg)) + list(range(node))
    ev = product_eigenvalues(factors[order], method=method)
    m = orbit.monodromy_at(node)
    vecs = _mode_vectors(m, ev.values)
    period = float(orbit.period)
    system = orbit.system

    trivial_index = trivial_error = None
    if system.autonomous:
        fdir = system.rhs(orbit.times[node], orbit.nodes[node], orbit.p_values)
        fdir = fdir / max(np.linalg.norm(fdir), 1e-300)
        near = np.abs(ev.values - 1.0)
        align = np.abs(vecs.conj().T @ fdir)
        # Nearest to 1, ties broken by alignment of the mode with the flow direction.
        score = near - 1e-3 * align
        trivial_index = int(np.argmin(score))
        trivial_error = float(near[trivial_index])

    table = []
    for j, (mu, lm) in enumerate(zip(ev.values, ev.log_moduli, strict=True)):
        props = modal_properties(mu if np.isfinite(mu) and mu != 0 else np.exp(1j * ev.angles[j]),
                                 period, log_modulus=lm)
        table.append(Mode(multiplier=complex(mu), modulus=float(np.exp(lm)) if lm < 700 else
                          np.inf, log_modulus=float(lm), vector=vecs[:, j], **props))
    if trivial_index is not None:
        # The trivial mode is a phase shift along the orbit, not a dynamic mode.
        table[trivial_index] = replace(table[trivial_index], kind="trivial", time_constant=None,
                                       doubling_time=None)
    keep = [j for j in range(len(ev.values)) if j != trivial_index]
    rho = float(np.exp(max(ev.log_moduli[keep]))) if keep else 0.0
    prod = np.linalg.eigvals(m)
    prod = prod[np.lexsort((-np.angle(prod), -np.abs(prod)))]
    return FloquetResult(
        multipliers=ev.values, log_moduli=ev.log_moduli,
        exponents=np.array([t.exponent for t in table]), modes=vecs, modes_table=table,
        trivial_index=trivial_index, trivial_error=trivial_error, spectral_radius=rho,
        stable=bool(rho < 1.0), period=period, node=node, product_multipliers=prod,
        state_names=tuple(system.state_names), orbit=orbit,
    )


def floquet_from_collocation(orbit: Orbit, *, method: str = "condensed", node: int = 0,
                             segments: int = 20, **shooting_kw: Any) -> FloquetResult:
    """Deprecated: use :func:`floquet` (``discretization=Shooting(...)`` for ``"shooting"``).

    Parameters
    ----------
    orbit : CollocationOrbit
        A converged orbit.
    method : {"condensed", "shooting"}
        ``"condensed"``: ``floquet(orbit)``; ``"shooting"``:
        ``floquet(orbit, discretization=Shooting(segments=segments, ...))``.
    node : int
        Boundary at which the monodromy matrix is taken (modes only).
    segments : int
        Shooting segments for ``method="shooting"``.
    **shooting_kw
        ``integrator`` / ``steps`` / ``steps_per_segment`` of the shooting grid.
    """
    warnings.warn("floquet_from_collocation is deprecated; use floquet(orbit) or "
                  "floquet(orbit, discretization=Shooting(...))", DeprecationWarning,
                  stacklevel=2)
    if method == "condensed":
        if shooting_kw:
            raise InputError(f"method='condensed' takes no shooting options, got "
                             f"{sorted(shooting_kw)}")
        return floquet(orbit, node=node)
    if method == "shooting":
        if "steps_per_segment" in shooting_kw:
            shooting_kw["steps"] = shooting_kw.pop("steps_per_segment")
        unknown = set(shooting_kw) - {"integrator", "steps"}
        if unknown:
            raise InputError(f"floquet_from_collocation: unknown option(s) {sorted(unknown)}")
        as_orbit(orbit, converged=True)
        return floquet(orbit, node=node,
                       discretization=Shooting(segments=segments, **shooting_kw))
    raise InputError(f"method: expected 'condensed' or 'shooting', got {method!r}")
