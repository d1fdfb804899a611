"""An identifying calibration: the paper's monodromy matrix, multipliers and eigenvectors.

Dietl & Garcia (2008) print the monodromy matrix of their limit cycle (Eq. 36, sixteen
numbers), its eigenvalues (Eq. 37) and its eigenvectors (Sec. IV), but not the pitch inertia,
the kinematics amplitudes and phase, the elevator, the incidence or the coefficients. This
module fits those by weighted least squares on the printed numbers,

    r = [ (M_j − M*)/‖M*‖_F ;  w_λ (λ − λ*)/|λ*| ;  w_v (v − v*) ;  w_γ γ/1° ],

M_j the trim's monodromy at the Poincaré section of node j (the paper's t = 0, where φ is at its
maximum: node 0), λ its eigenvalues matched to the printed ones, v its unit eigenvectors turned
to the phase closest to the printed ones, γ the mean flight-path angle (the paper's cycle is
"near straight and level"). Every iterate is a shooting trim (:func:`~.flight.trim.trim`, warm
started from the previous one), and the Jacobian ∂r/∂q is exact: the orbit's parameter
sensitivities (:func:`orni_casadi.orbits.sensitivity.orbit_sensitivity`: implicit-function
theorem on the shooting equations and second derivatives of the segment maps by AD), the
eigen-derivatives of M in closed form, and the flight path's by the first-order sensitivities of
the six-state flow. The solver is scipy's bounded trust-region least squares (``trf``) in the
parameters scaled to their bounds.

What it reports (:class:`Identification`): the residual and its parts; the singular values of
the Jacobian of the scaled targets with respect to the parameters scaled to their bound ranges,
with the directions the data leave free; a 1-σ uncertainty per parameter from the precision of
the printed digits (the rounding of each number, uniform over its last digit, propagated
linearly through the fit) and, beside it, the usual misfit-scaled one; the bounds that are
active.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ...errors import ConvergenceError, InputError
from ...orbits.sensitivity import OrbitSensitivity, orbit_sensitivity
from ..model.paper import monodromy_distance, printed
from ..model.params import CalibrationSpec, FreeParameter
from ..model.vehicle import Ornithopter

__all__ = ["CalibrationTargets", "Identification", "identifiability", "identify",
           "monodromy_distance", "target_residuals", "targets_of"]

DEG = math.pi / 180.0


@dataclass(frozen=True)
class CalibrationTargets:
    """The printed targets and the weights of their groups (module docstring).

    ``node``: the shooting node of the Poincaré section; ``monodromy`` (4, 4), ``multipliers``
    (4 complex), ``vectors`` (3, 4) complex (v1, v2, v3) and their ``*_sigma``; weights of the
    multiplier, eigenvector and flight-path groups (the monodromy group has weight 1 on entries
    scaled by ‖M*‖_F).
    """

    node: int = 0
    monodromy_weight: float = 1.0
    multiplier_weight: float = 10.0
    vector_weight: float = 0.5
    flight_path_weight: float = 0.005
    speed: float | None = None
    speed_weight: float = 0.02
    monodromy: np.ndarray = field(default_factory=lambda: printed("monodromy").value)
    monodromy_sigma: np.ndarray = field(default_factory=lambda: printed("monodromy").sigma)
    multipliers: np.ndarray = field(default_factory=lambda: _paper_multipliers()[0])
    multipliers_sigma: np.ndarray = field(default_factory=lambda: _paper_multipliers()[1])
    vectors: np.ndarray = field(default_factory=lambda: np.array(
        [printed(k).value for k in ("v1", "v2", "v3")]))
    vectors_sigma: np.ndarray = field(default_factory=lambda: np.array(
        [printed(k).sigma for k in ("v1", "v2", "v3")]))

    def residual_names(self) -> list[str]:
        """One label per entry of the residual vector."""
        names = [f"M[{i},{j}]" for i in range(4) for j in range(4)]
        names += ["lambda1", "lambda2", "Re lambda3", "Im lambda3"]
        for k in (1, 2, 3):
            for i in range(4):
                names.append(f"Re v{k}[{i}]")
                if k == 3:
                    names.append(f"Im v{k}[{i}]")
        return names + ["gamma"] + (["speed"] if self.speed is not None else [])

    def data_sigma(self) -> np.ndarray:
        """The printed precision of every residual entry, in the residual's units (γ: 0)."""
        scale = 1.0 / np.linalg.norm(self.monodromy)
        lam = self.multipliers[[0, 1, 2]]
        ls = self.multipliers_sigma[[0, 1, 2]]
        out = [self.monodromy_weight * scale * self.monodromy_sigma.ravel(),
               self.multiplier_weight * np.array([ls[0].real / abs(lam[0]),
                                                  ls[1].real / abs(lam[1]),
                                                  ls[2].real / abs(lam[2]),
                                                  ls[2].imag / abs(lam[2])])]
        for k in range(3):
            s = self.vectors_sigma[k]
            if k < 2:
                out.append(self.vector_weight * s.real)
            else:
                # The printed v3 has a real first entry by its convention; the computed one is
                # turned to the best-matching phase instead, so its imaginary part there is
                # data of the printed precision of that entry, not an exact zero.
                im = s.imag.copy()
                im[0] = s[0].real
                out.append(self.vector_weight * np.column_stack([s.real, im]).ravel())
        out.append(np.zeros(2 if self.speed is not None else 1))
        return np.concatenate(out)


def targets_of(spec: CalibrationSpec | None) -> CalibrationTargets:
    """The paper's targets with the node and weights of a problem's ``[calibration]``.

    Parameters
    ----------
    spec : CalibrationSpec or None
        ``problem.calibration`` (None: the default node and weights).
    """
    if spec is None:
        return CalibrationTargets()
    return CalibrationTargets(node=spec.node, multiplier_weight=spec.multiplier_weight,
                              vector_weight=spec.vector_weight,
                              flight_path_weight=spec.flight_path_weight)


def _paper_multipliers() -> tuple[np.ndarray, np.ndarray]:
    p = printed("multipliers")
    # 1.9782, 0.014836, 0.76642 + 0.36764i, and the conjugate.
    return (np.append(p.value, np.conj(p.value[2])), np.append(p.sigma, p.sigma[2]))


# ----------------------------------------------------------------------------- residuals
def _match(eig: np.ndarray, targets: np.ndarray) -> list[int]:
    """For each of the first three targets (λ1, λ2, λ3 with Im > 0), the index of the computed
    eigenvalue matched to it (nearest in log-modulus and argument, each used once)."""
    from itertools import permutations

    best, order = np.inf, None
    logs = np.log(np.abs(eig) + 1e-300) + 1j * np.angle(eig)
    tl = np.log(np.abs(targets) + 1e-300) + 1j * np.angle(targets)
    for perm in permutations(range(4)):
        cost = sum(abs(logs[perm[i]] - tl[i]) ** 2 for i in range(4))
        if cost < best:
            best, order = cost, perm
    return list(order[:3])


def _aligned(v: np.ndarray, dv: np.ndarray, ref: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """y = u c, u = v/‖v‖, c = conj(s)/|s|, s = refᴴu (the phase that best matches ``ref``),
    and its derivative for v's derivative ``dv`` (n, k)."""
    nv = np.linalg.norm(v)
    u = v / nv
    du = dv / nv - np.outer(v, np.real(np.conj(v) @ dv)) / nv**3
    s = np.conj(ref) @ u
    ds = np.conj(ref) @ du
    c = np.conj(s) / abs(s)
    dc = np.conj(ds) / abs(s) - np.conj(s) * np.real(np.conj(s) * ds) / abs(s) ** 3
    return u * c, du * c + np.outer(u, dc)


def target_residuals(monodromy: np.ndarray, gamma_deg: float, targets: CalibrationTargets,
                     dmonodromy: np.ndarray | None = None,
                     dgamma_deg: np.ndarray | None = None, speed: float | None = None,
                     dspeed: np.ndarray | None = None
                     ) -> tuple[np.ndarray, np.ndarray | None]:
    """The residual vector (module docstring) and, given dM/dq (4, 4, k) and dγ/dq [deg],
    its Jacobian (m, k).

    Parameters
    ----------
    monodromy : ndarray (4, 4)
        M_j of the trim.
    gamma_deg : float
        Mean flight-path angle [deg].
    targets : CalibrationTargets
        Printed values and weights.
    dmonodromy, dgamma_deg : ndarray, optional
        Their derivatives with respect to the parameters.
    speed, dspeed : float, ndarray, optional
        The mean horizontal speed ΔX/T [m/s] and its derivative (used when ``targets.speed``
        is set).
    """
    M = np.asarray(monodromy, dtype=float)
    k = 0 if dmonodromy is None else dmonodromy.shape[-1]
    dM = np.zeros((4, 4, k)) if dmonodromy is None else np.asarray(dmonodromy)
    scale = 1.0 / np.linalg.norm(targets.monodromy)
    r = [targets.monodromy_weight * scale * (M - targets.monodromy).ravel()]
    J = [targets.monodromy_weight * scale * dM.reshape(16, k)]
    lam, V = np.linalg.eig(M)
    Vinv = np.linalg.inv(V)
    F = np.einsum("ia,abq,bj->ijq", Vinv, dM, V)  # V⁻¹ dM V
    order = _match(lam, targets.multipliers)
    wl = targets.multiplier_weight
    rl, Jl = [], []
    for t, idx in enumerate(order):
        ref = targets.multipliers[t]
        z = (lam[idx] - ref) / abs(ref)
        dz = F[idx, idx] / abs(ref)
        if t < 2:
            rl.append(z.real)
            Jl.append(dz.real)
        else:
            rl += [z.real, z.imag]
            Jl += [dz.real, dz.imag]
    r.append(wl * np.array(rl))
    J.append(wl * np.array(Jl).reshape(4, k))
    wv = targets.vector_weight
    for t, idx in enumerate(order):
        # dv_idx = Σ_{i≠idx} v_i F[i, idx]/(λ_idx − λ_i) (its own component is fixed by the
        # normalisation and phase below).
        coef = np.zeros((4, k), dtype=complex)
        for i in range(4):
            if i != idx:
                coef[i] = F[i, idx] / (lam[idx] - lam[i])
        y, dy = _aligned(V[:, idx], V @ coef, targets.vectors[t])
        e, de = y - targets.vectors[t], dy
        if t < 2:
            r.append(wv * e.real)
            J.append(wv * de.real)
        else:
            r.append(wv * np.column_stack([e.real, e.imag]).ravel())
            J.append(wv * np.stack([de.real, de.imag], axis=1).reshape(8, k))
    r.append(np.array([targets.flight_path_weight * gamma_deg]))
    dg = np.zeros(k) if dgamma_deg is None else np.asarray(dgamma_deg)
    J.append(targets.flight_path_weight * dg.reshape(1, k))
    if targets.speed is not None:
        if speed is None:
            raise InputError("speed: the targets have a speed; give the trim's mean speed")
        r.append(np.array([targets.speed_weight * (speed - targets.speed)]))
        ds = np.zeros(k) if dspeed is None else np.asarray(dspeed)
        J.append(targets.speed_weight * ds.reshape(1, k))
    res = np.concatenate(r)
    return res, (np.vstack(J) if dmonodromy is not None else None)


# ----------------------------------------------------------------------------- the fit
@dataclass(frozen=True, eq=False)
class Identification:
    """The calibration's targets and their sensitivities at one parameter point.

    Attributes
    ----------
    bounds : tuple of FreeParameter
        The free parameters, in the order of the arrays below.
    values : dict name -> float
        Their values (SI, radians).
    trim : Trim
        The shooting trim at these values.
    targets : CalibrationTargets
    residual : ndarray (m,)
        The weighted residual (module docstring); ``residual_names`` its labels.
    jacobian : ndarray (m, k)
        ∂r/∂q in SI units of q.
    singular_values : ndarray (k,)
        Of the Jacobian with q scaled to the bound ranges (upper − lower), largest first.
    directions : ndarray (k, k)
        The right singular vectors (columns, same order): the combinations of scaled
        parameters each singular value belongs to.
    sigma : dict name -> float
        1-σ from the printed precision of the targets (SI).
    sigma_misfit : dict name -> float
        1-σ from the misfit, s²(JᵀJ)⁻¹ with s² = ‖r‖²/(m − k) (SI).
    active_bounds : dict name -> {"lower", "upper"}
        Parameters within 0.1 % of their range from a bound.
    monodromy : ndarray (4, 4)
        M at the target node; ``monodromy_distance`` its relative Frobenius distance to
        Eq. (36) and ``best_node``/``best_distance`` the node phase that is closest.
    status, message : str
        The least-squares solver's outcome (``"evaluated"`` when no fit was run).
    evaluations : int
        Trims computed by the fit.
    """

    bounds: tuple[FreeParameter, ...]
    values: dict[str, float]
    trim: Any
    targets: CalibrationTargets
    residual: np.ndarray
    residual_names: tuple[str, ...]
    jacobian: np.ndarray
    singular_values: np.ndarray
    directions: np.ndarray
    sigma: dict[str, float]
    sigma_misfit: dict[str, float]
    active_bounds: dict[str, str]
    monodromy: np.ndarray
    monodromy_distance: float
    best_node: int
    best_distance: float
    multipliers: np.ndarray
    vectors: np.ndarray
    gamma_deg: float
    status: str = "evaluated"
    message: str = ""
    evaluations: int = 0

    @property
    def names(self) -> tuple[str, ...]:
        """The free parameters."""
        return tuple(b.name for b in self.bounds)

    @property
    def cost(self) -> float:
        """½‖r‖²."""
        return 0.5 * float(self.residual @ self.residual)

    def free_directions(self, count: int = 2, tol: float = 0.2) -> list[dict[str, float]]:
        """The ``count`` least-determined directions: for each, the scaled parameters with
        weight above ``tol`` in its singular vector (sign fixed by the largest).

        Parameters
        ----------
        count : int
            How many directions, from the smallest singular value up.
        tol : float
            Smallest |component| listed.
        """
        out = []
        for j in range(1, min(count, len(self.singular_values)) + 1):
            v = self.directions[:, -j]
            v = v * np.sign(v[np.argmax(np.abs(v))])
            out.append({"singular_value": float(self.singular_values[-j]),
                        **{n: float(c) for n, c in zip(self.names, v, strict=True)
                           if abs(c) >= tol}})
        return out

    def results(self) -> dict:
        """The ``calibration`` entry of ``results.json`` (SI, radians; multipliers as
        [re, im])."""
        params = {}
        for b in self.bounds:
            params[b.name] = {"value": self.values[b.name], "sigma": self.sigma[b.name],
                              "sigma_misfit": self.sigma_misfit[b.name],
                              "lower": b.lower, "upper": b.upper, "source": b.source}
        return {
            "active_bounds": sorted(self.active_bounds),
            "singular_values": [float(s) for s in self.singular_values],
            "free_directions": self.free_directions(),
            "parameters": params,
            "node": self.targets.node,
            "residual_norm": float(np.linalg.norm(self.residual)),
            "monodromy_distance": self.monodromy_distance,
            "multipliers": [[float(z.real), float(z.imag)] for z in self.multipliers],
            "eigenvectors": [[[float(z.real), float(z.imag)] for z in v] for v in self.vectors],
            "mean_flight_path_angle_deg": self.gamma_deg,
            "status": self.status,
        }

    def __repr__(self) -> str:
        act = ", ".join(f"{n} ({s})" for n, s in self.active_bounds.items()) or "none"
        return (f"Identification({self.status}, distance={self.monodromy_distance:.4g} at node "
                f"{self.targets.node}, |r|={np.linalg.norm(self.residual):.4g}, "
                f"active bounds: {act})")


def _aligned_vectors(M: np.ndarray, targets: CalibrationTargets) -> tuple[np.ndarray, np.ndarray]:
    lam, V = np.linalg.eig(M)
    order = _match(lam, targets.multipliers)
    vecs = np.array([_aligned(V[:, i], np.zeros((4, 0)), targets.vectors[t])[0]
                     for t, i in enumerate(order)])
    mult = np.array([lam[i] for i in order] + [np.conj(lam[order[2]])])
    return mult, vecs


def _flight_path(model: Ornithopter, orbit, sens: OrbitSensitivity
                 ) -> tuple[float, np.ndarray, float, np.ndarray]:
    """Mean flight-path angle atan2(ΔZ, ΔX) over one period [deg] and the mean horizontal
    speed ΔX/T [m/s], with their derivatives (the period is fixed: frequency is not free)."""
    from ...orbits.sensitivity import increment_sensitivity
    from ..flight.trim import full_system

    inc, dinc = increment_sensitivity(orbit, full_system(model), sens)
    dx, dz = inc
    gam = math.atan2(dz, dx)
    dgam = (dx * dinc[1] - dz * dinc[0]) / (dx**2 + dz**2)
    return math.degrees(gam), np.degrees(dgam), dx / orbit.period, dinc[0] / orbit.period


def identifiability(model: Ornithopter, trim_result, bounds: Sequence[FreeParameter], *,
                    targets: CalibrationTargets | None = None, status: str = "evaluated",
                    message: str = "", evaluations: int = 0) -> Identification:
    """The calibration targets, their exact Jacobian and the identifiability report at a trim.

    Parameters
    ----------
    model : Ornithopter
        The vehicle.
    trim_result : Trim
        A converged shooting trim of ``model`` (at the parameter values to report on).
    bounds : sequence of FreeParameter
        The free parameters and their bounds.
    targets : CalibrationTargets, optional
        Default: the paper's printed numbers with the default weights.
    status, message : str
        What to record as the fit's outcome (``"evaluated"``: no fit).
    evaluations : int
        Trims the fit computed.
    """
    targets = targets or CalibrationTargets()
    orbit = trim_result.orbit
    if not trim_result.converged:
        raise InputError(f"trim: not converged ({orbit.message})")
    names = [b.name for b in bounds]
    sens = orbit_sensitivity(orbit, names)
    node = targets.node
    M, dM = sens.monodromy_with_derivative(node)
    gam, dgam, spd, dspd = _flight_path(model, orbit, sens)
    r, J = target_residuals(M, gam, targets, dM, dgam, spd, dspd)
    rng = np.array([b.upper - b.lower for b in bounds])
    Js = J * rng[None, :]
    _, sv, vt = np.linalg.svd(Js, full_matrices=False)
    # Parameter covariance from the data's rounding: δq = −(JᵀJ)⁻¹ Jᵀ δr, δr = the rounding of
    # the printed numbers in residual units (independent, uniform over the last digit).
    pinv = np.linalg.pinv(J)
    cov_data = pinv @ np.diag(targets.data_sigma() ** 2) @ pinv.T
    dof = max(len(r) - len(names), 1)
    cov_fit = float(r @ r) / dof * (pinv @ pinv.T)
    vals = dict(zip(model.param_names, orbit.p_values, strict=True))
    values = {n: float(vals[n]) for n in names}
    active = {}
    for b in bounds:
        tol = 1e-3 * (b.upper - b.lower)
        if values[b.name] <= b.lower + tol:
            active[b.name] = "lower"
        elif values[b.name] >= b.upper - tol:
            active[b.name] = "upper"
    dists = [monodromy_distance(sens.monodromy(j), targets.monodromy)
             for j in range(orbit.segments)]
    mult, vecs = _aligned_vectors(M, targets)
    return Identification(
        bounds=tuple(bounds), values=values, trim=trim_result, targets=targets, residual=r,
        residual_names=tuple(targets.residual_names()), jacobian=J, singular_values=sv,
        directions=vt.T, sigma={n: float(np.sqrt(cov_data[i, i])) for i, n in enumerate(names)},
        sigma_misfit={n: float(np.sqrt(cov_fit[i, i])) for i, n in enumerate(names)},
        active_bounds=active, monodromy=M,
        monodromy_distance=monodromy_distance(M, targets.monodromy),
        best_node=int(np.argmin(dists)), best_distance=float(min(dists)),
        multipliers=mult, vectors=vecs, gamma_deg=gam, status=status, message=message,
        evaluations=evaluations)


def identify(model: Ornithopter, bounds: Sequence[FreeParameter], *,
             targets: CalibrationTargets | None = None, init: Mapping[str, float] | None = None,
             guess: Any = None, max_evaluations: int = 80, tol: float = 1e-8,
             callback: Callable[[int, float, dict[str, float]], None] | None = None
             ) -> Identification:
    """Fit the free parameters to the paper's printed numbers (module docstring).

    Parameters
    ----------
    model : Ornithopter
        The vehicle; parameters not in ``bounds`` keep its values.
    bounds : sequence of FreeParameter
        The free parameters with their bounds.
    targets : CalibrationTargets, optional
        The printed numbers, the node and the weights.
    init : mapping, optional
        Start values (default the model's, clipped to the bounds).
    guess : Trim, Orbit or state, optional
        A trim near the start (default the model's own trim guess).
    max_evaluations : int
        Trims the least-squares solver may compute.
    tol : float
        ``ftol``/``xtol``/``gtol`` of ``scipy.optimize.least_squares``.
    callback : callable, optional
        ``callback(evaluation, cost, values)`` after each trim.

    Returns
    -------
    Identification
        At the solver's end point, with ``status`` and ``message`` from scipy.

    Raises
    ------
    ConvergenceError
        No trim at the start values.
    """
    from scipy.optimize import least_squares

    from ..flight.trim import trim

    targets = targets or CalibrationTargets()
    names = [b.name for b in bounds]
    unknown = [n for n in names if n not in model.param_names or n == "frequency"]
    if unknown:
        raise InputError(f"bounds: {unknown} are not parameters the calibration can fit "
                         f"(the frequency sets the period and stays fixed; parameters: "
                         f"{list(model.param_names)})")
    lo = np.array([b.lower for b in bounds])
    hi = np.array([b.upper for b in bounds])
    if not np.all(hi > lo):
        raise InputError("bounds: expected lower < upper for every parameter")
    vals = dict(zip(model.param_names, model.p_values, strict=True))
    start = {n: float(np.clip((init or {}).get(n, vals[n]), lo[i], hi[i]))
             for i, n in enumerate(names)}
    x0 = (np.array([start[n] for n in names]) - lo) / (hi - lo)
    state: dict[str, Any] = {"trim": None, "x": None, "count": 0}

    def at(x: np.ndarray):
        if state["x"] is not None and np.array_equal(x, state["x"]):
            return state["trim"]
        values = dict(zip(names, lo + x * (hi - lo), strict=True))
        prev = state["trim"] if state["trim"] is not None else guess
        try:  # a value the problem file refuses counts as a failed trim
            tr = trim(model, system=model.system_with(**values), guess=prev)
        except (InputError, ConvergenceError):
            tr = None
        if tr is not None and not tr.converged:
            tr = None
        state["count"] += 1
        if tr is not None:
            state["trim"], state["x"] = tr, x.copy()
        return tr

    first = at(x0)
    if first is None:
        raise ConvergenceError(f"identify: no trim at the start values {start}; give init= "
                               "values (or a guess=) at which the vehicle has a limit cycle")
    m = len(targets.residual_names())

    def fun(x: np.ndarray) -> np.ndarray:
        tr = at(x)
        if tr is None:
            return np.full(m, 1e3)  # no limit cycle here: a step the solver rejects
        # The trim's cycle mean (trapezoidal rule over the periodic samples: spectrally
        # accurate) is the flight-path angle the Jacobian differentiates.
        spd = None
        if targets.speed is not None:
            t, fp = tr.orbit.sample(model.flight_path, 8)
            spd = float(np.trapezoid(fp[:, 0], t) / tr.orbit.period)
        r, _ = target_residuals(tr.orbit.monodromy_at(targets.node),
                                tr.mean_flight_path_angle_deg, targets, speed=spd)
        if callback is not None:
            callback(state["count"], 0.5 * float(r @ r), dict(zip(names, lo + x * (hi - lo),
                                                                  strict=True)))
        return r

    def jac(x: np.ndarray) -> np.ndarray:
        tr = at(x)
        if tr is None:
            return np.zeros((m, len(names)))
        rep = identifiability(model, tr, bounds, targets=targets)
        return rep.jacobian * (hi - lo)[None, :]

    sol = least_squares(fun, x0, jac=jac, bounds=(0.0, 1.0), method="trf", x_scale=1.0,
                        ftol=tol, xtol=tol, gtol=tol, max_nfev=max_evaluations)
    final = at(sol.x)
    if final is None:
        raise ConvergenceError("identify: the solver's end point has no trim")
    status = "converged" if sol.status > 0 else "stopped"
    return identifiability(model, final, bounds, targets=targets, status=status,
                           message=str(sol.message), evaluations=state["count"])
