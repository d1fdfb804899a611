"""Branch switching at a period doubling: the period-doubled orbit, ready for continuation.

At a located PD point with critical (real) Floquet mode v (μ = −1, so v(t + T) = −v(t)), the
doubled orbit is sought on twice the segments over 2T (as DDE-BIFTOOL and BifurcationKit
advise: always with twice the mesh) along the direction (v_k, −v_k) of the doubled node
vector: the pseudo-arclength corrector from the PD orbit, traversed twice, with that direction
as the tangent and a step ``amplitude`` — the new branch crosses the old one transversally
there, so Newton converges onto it.
"""

from __future__ import annotations

import numpy as np

from ..discretization import Shooting
from ..errors import InputError
from ..orbits.base import Orbit
from ..stability.floquet import floquet
from .branch import Bifurcation
from .core import ShootingFamily, solve_corrector

__all__ = ["switch_branch"]


def switch_branch(bifurcation: Bifurcation, *, amplitude: float = 1e-2,
                  tol: float | None = None) -> Orbit:
    """The period-doubled orbit next to a located PD point.

    Parameters
    ----------
    bifurcation : Bifurcation
        A PD point from :func:`continue_orbit`.
    amplitude : float
        Distance from the doubled PD orbit along the critical mode (states' units, scaled by
        max(1, ‖x0‖)), DDE-BIFTOOL's 0.01 by default.
    tol : float, optional
        Newton tolerance (default: the PD orbit's).

    Returns
    -------
    Orbit
        A converged orbit of period ≈ 2T on 2N segments (for a forced system: of the system
        with period 2T(p)), at a parameter value near the PD point; pass it to
        :func:`continue_orbit`.
    """
    if not isinstance(bifurcation, Bifurcation) or bifurcation.kind != "PD" \
            or bifurcation.family is None:
        raise InputError(f"bifurcation: expected a PD point located by continue_orbit, got "
                         f"{bifurcation!r}")
    if not (np.isfinite(amplitude) and amplitude > 0):
        raise InputError(f"amplitude: expected a positive number, got {amplitude!r}")
    fam = bifurcation.family
    orbit: Orbit = bifurcation.orbit
    tol = float(orbit.tol if tol is None else tol)
    system = orbit.system
    fl = floquet(orbit)
    j = int(np.argmin(np.abs(fl.multipliers + 1.0)))
    v = np.real(fl.modes[:, j])
    v /= np.linalg.norm(v)
    phi = orbit.segment_matrices
    N, n = fam.N, fam.n
    vk = np.empty((N, n))
    vk[0] = v
    for k in range(1, N):
        vk[k] = phi[k - 1] @ vk[k - 1]
    if system.autonomous:
        sys2 = system
    else:
        expr = system.period_expression
        sys2 = system.replace(period=2 * expr if expr is not None else 2 * system.period)
    disc2 = Shooting(segments=2 * N, integrator=fam.disc.integrator,
                     steps=fam.disc.steps_per_segment, compiled=fam.disc.compiled)
    fam2 = ShootingFamily(sys2, fam.index, disc2, orbit.t0, orbit.p_values)
    lam = float(orbit.p_values[fam.index])
    nodes2 = np.vstack([orbit.nodes, orbit.nodes])
    tail = [2 * orbit.period] if system.autonomous else []
    u_pd = np.concatenate([nodes2.ravel(), tail, [lam]])
    d = np.concatenate([np.vstack([vk, -vk]).ravel(), [0.0] * len(tail), [0.0]])
    d /= np.sqrt(np.sum(fam2.weights * d * d))
    eps = amplitude * max(1.0, float(np.linalg.norm(orbit.x0)))
    row = fam2.weights * d
    rep = solve_corrector(fam2, u_pd + eps * d, row, float(row @ u_pd) + eps, tol, 25)
    if not rep.converged:
        raise InputError(f"amplitude: no period-doubled orbit found at distance {amplitude:g} "
                         f"({rep.message}); try another amplitude")
    out = fam2.orbit_at(rep.x, tol)
    if not out.converged:
        raise InputError(f"amplitude: the period-doubled orbit did not converge ({out.message})")
    return out
