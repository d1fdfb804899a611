"""Ready-made ornithopter problems on :class:`~.nlp.OrnithopterOCP` (IPOPT).

* :func:`level_flight_trim` — a trim with free parameters at a given flight-path angle and speed;
* :func:`optimal_kinematics` — the kinematics of least mean mechanical power in level flight;
* :func:`calibrate` — unreported parameters fitted to target Floquet multipliers, checked by an
  independent shooting trim (:class:`Calibration`).

Each takes ``discretization=`` (a :class:`~orni_casadi.Collocation` or
:class:`~orni_casadi.Shooting` object, or the strings) like the NLP class. Frames and units:
SI throughout, angles in radians; X forward, Z up.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from ...discretization import Collocation, Discretization
from ...errors import ConvergenceError, InputError
from ..flight.trim import PAPER, Trim
from ..model.vehicle import Ornithopter
from .nlp import NLP_COLLOCATION, OrnithopterOCP, OrnithopterOptimum, nlp_discretization

__all__ = [
    "CALIBRATION_COLLOCATION",
    "CALIBRATION_FREE",
    "KINEMATICS_FREE",
    "Calibration",
    "calibrate",
    "level_flight_trim",
    "multiplier_distances",
    "multiplier_weights",
    "optimal_kinematics",
]

#: Decision parameters of :func:`optimal_kinematics` by default (kinematics and elevator).
KINEMATICS_FREE = ("C_h", "phi0", "C_t", "phi_eta0", "delta_e")
#: Decision parameters of :func:`calibrate` by default (the values the paper does not report).
CALIBRATION_FREE = ("I_y", "C_h", "phi0", "C_t", "phi_eta0", "delta_e", "i_w", "C_T", "C_D0",
                    "C_D90")

#: The default mesh of :func:`calibrate`: 20 elements (the orbit is smooth, and the result is
#: checked by an independent shooting trim anyway).
CALIBRATION_COLLOCATION = Collocation(elements=20, degree=4)

# ----------------------------------------------------------------------------- problems
_SPEED_MEASURES = {"airspeed": "airspeed", "horizontal": "Xdot", "U": "U"}


def _level_conditions(ocp: OrnithopterOCP, gamma_deg: float, speed: float | None,
                      speed_output: str) -> None:
    tg = math.tan(math.radians(gamma_deg))
    ocp.subject_to(ocp.mean("Zdot") - tg * ocp.mean("Xdot") == 0)
    ocp.subject_to(ocp.mean("Xdot") >= 0.1)  # forward flight (γ = atan2(Ż, Ẋ))
    if speed is not None:
        ocp.subject_to(ocp.mean(speed_output) == float(speed))


def _check_speed(speed: Any, speed_measure: str) -> str:
    if speed_measure not in _SPEED_MEASURES:
        raise InputError(f"speed_measure: expected one of {list(_SPEED_MEASURES)}, "
                         f"got {speed_measure!r}")
    if speed is not None and not (isinstance(speed, (int, float)) and np.isfinite(speed)
                                  and speed > 0):
        raise InputError(f"speed: expected a positive speed in m/s, got {speed!r}")
    return _SPEED_MEASURES[speed_measure]


def level_flight_trim(model: Ornithopter, *, speed: float | None = None, gamma_deg: float = 0.0,
                      free: Sequence[str] = ("delta_e", "C_h"),
                      bounds: Mapping[str, tuple[float, float]] | None = None,
                      init: Mapping[str, float] | None = None, speed_measure: str = "airspeed",
                      discretization: Discretization | str | None = None,
                      elements: int | None = None, degree: int | None = None,
                      ipopt_options: Mapping[str, Any] | None = None,
                      guess: Sequence[float] | None = None,
                      **ocp_options: Any) -> OrnithopterOptimum:
    """Trim with free parameters: a limit cycle with mean flight-path angle ``gamma_deg``
    (level: mean Ż = 0, i.e. Z(T) = Z(0)) and, optionally, a given mean speed.

    Parameters
    ----------
    model : Ornithopter
        The vehicle; parameters not in ``free`` keep its values.
    speed : float, optional
        Mean speed [m/s] of the kind ``speed_measure``. None: any speed.
    gamma_deg : float
        Mean flight-path angle atan2(ΔZ, ΔX) over a period [deg] (Z up: positive climbs).
    free : sequence of str
        Decision parameters (default: elevator and flapping amplitude, the "stick and
        throttle"), e.g. ``("delta_e", "C_t")`` or ``("delta_e", "C_h", "frequency")``.
    bounds : mapping, optional
        Bounds (SI, radians) over :data:`DEFAULT_BOUNDS`.
    init : mapping, optional
        Initial values of the decision parameters.
    speed_measure : {"airspeed", "horizontal", "U"}
        What ``speed`` means: mean |V| of the CG, mean Ẋ, or mean body-axis U.
    discretization : Collocation, Shooting, str or None
        The transcription (default :data:`~.nlp.NLP_COLLOCATION`, 40 elements of degree 4);
        see :class:`~.nlp.OrnithopterOCP`.
    elements, degree : int, optional
        Override the collocation mesh (keywords of earlier versions).
    guess : array (4,), optional
        A state near the orbit at t = 0 (see :class:`~.nlp.OrnithopterOCP`).
    ipopt_options : mapping, optional
        IPOPT options (defaults ``tol`` 1e-9, ``max_iter`` 200).

    Returns
    -------
    OrnithopterOptimum
        The objective is the least change Σ((p − p_init)/(upper − lower))², which selects one
        trim when there are more decision parameters than conditions.

    Raises
    ------
    InputError
        Bad parameter names, bounds or speed.
    SolverError
        IPOPT failed, e.g. ``Infeasible_Problem_Detected`` when no parameters within the bounds
        trim at that speed.
    """
    out = _check_speed(speed, speed_measure)
    means = ("Xdot", "Zdot") + ((out,) if out not in ("Xdot",) else ())
    ocp = OrnithopterOCP(model, free=free, bounds=bounds, init=init, means=means,
                         discretization=nlp_discretization(discretization, default=NLP_COLLOCATION,
                                                           elements=elements, degree=degree),
                         guess=guess, **ocp_options)
    _level_conditions(ocp, gamma_deg, speed, out)
    ocp.minimize(ocp.least_change())
    return ocp.solve(ipopt_options=ipopt_options)


def optimal_kinematics(model: Ornithopter, *, objective: str = "positive_power",
                       free: Sequence[str] = KINEMATICS_FREE,
                       bounds: Mapping[str, tuple[float, float]] | None = None,
                       speed: float | str | None = None, gamma_deg: float = 0.0,
                       speed_measure: str = "airspeed", max_spectral_radius: float | None = None,
                       power_smoothing: float = 0.05, init: Mapping[str, float] | None = None,
                       discretization: Discretization | str | None = None,
                       elements: int | None = None, degree: int | None = None,
                       ipopt_options: Mapping[str, Any] | None = None,
                       guess: Sequence[float] | None = None,
                       **ocp_options: Any) -> OrnithopterOptimum:
    """Kinematics of least mean mechanical power in level flight.

    Parameters
    ----------
    objective : {"positive_power", "total_power", "power"}
        ``"positive_power"`` (= ``"power"``): the mean of max(P, 0) — an actuator that cannot
        recover energy, as Berman & Wang (2007) count it — smoothed by a softplus of width
        ``power_smoothing`` [W]; ``"total_power"``: the mean of P (negative parts recovered).
        P is :attr:`Ornithopter.power` (both wings, inertial + aerodynamic) [W].
    free : sequence of str
        Decision parameters (default :data:`KINEMATICS_FREE`: C_h, φ0, C_t, φ_η0, δ_e; add
        ``"frequency"`` to free the flapping frequency).
    speed : float, "free" or None
        Mean speed [m/s] (kind ``speed_measure``). None: the speed of the initial orbit, so
        the result compares with the model's kinematics at the same speed; ``"free"``: no
        speed condition.
    gamma_deg : float
        Mean flight-path angle [deg] (0: level).
    max_spectral_radius : float, optional
        Bound on every Floquet multiplier, |μ| ≤ this (smooth exact conditions on the
        monodromy matrix). The default orbit has ρ ≈ 1.8, so e.g. 1.8 keeps the optimum from
        being more unstable than the default.
    speed_measure : {"airspeed", "horizontal", "U"}
        What ``speed`` means (see :func:`level_flight_trim`).
    power_smoothing : float
        Softplus width ε of max(P, 0) [W].
    model : Ornithopter
        The vehicle; parameters not in ``free`` keep its values.
    bounds : mapping, optional
        Bounds (SI, radians) over :data:`~.nlp.DEFAULT_BOUNDS`.
    init : mapping, optional
        Initial values of the decision parameters (default: the model's values).
    discretization : Collocation, Shooting, str or None
        The transcription (default :data:`~.nlp.NLP_COLLOCATION`, 40 elements of degree 4).
    elements, degree : int, optional
        Override the collocation mesh (keywords of earlier versions).
    ipopt_options : mapping, optional
        IPOPT options (defaults ``tol`` 1e-9, ``max_iter`` 200).
    guess : array (4,), optional
        A state near the orbit at t = 0 (see :class:`~.nlp.OrnithopterOCP`).
    **ocp_options
        Further keywords of :class:`~.nlp.OrnithopterOCP`.

    Returns
    -------
    OrnithopterOptimum
        ``values["initial_power"]`` holds the (smoothed) objective at the initial kinematics.
    """
    names = {"positive_power": "positive_power", "power": "positive_power",
             "total_power": "power"}
    if objective not in names:
        raise InputError(f"objective: expected one of {list(names)}, got {objective!r}")
    obj = names[objective]
    free_speed = isinstance(speed, str)
    if free_speed and speed != "free":
        raise InputError(f"speed: expected a number [m/s], None or 'free', got {speed!r}")
    out = _check_speed(None if free_speed else speed, speed_measure)
    means = tuple(dict.fromkeys(("Xdot", "Zdot", out, obj)))
    ocp = OrnithopterOCP(model, free=free, bounds=bounds, init=init, means=means,
                         discretization=nlp_discretization(discretization, default=NLP_COLLOCATION,
                                                           elements=elements, degree=degree),
                         power_smoothing=power_smoothing, guess=guess, **ocp_options)
    target = None if free_speed else (ocp.initial_means[out] if speed is None else speed)
    _level_conditions(ocp, gamma_deg, target, out)
    if max_spectral_radius is not None:
        ocp.stability_constraint(max_spectral_radius)
    ocp.minimize(ocp.mean(obj))
    res = ocp.solve(ipopt_options=ipopt_options)
    res.values.update(initial_power=ocp.initial_means[obj], objective_output=obj,
                      speed=target, speed_measure=speed_measure)
    return res


# ----------------------------------------------------------------------------- calibration
def multiplier_distances(computed: Sequence[complex], targets: Sequence[complex]
                         ) -> list[dict[str, Any]]:
    """Pair computed multipliers with targets (closest, one-to-one) and give |μ − μ*|/|μ*|.

    Parameters
    ----------
    computed : sequence of complex
        The multipliers found (at least as many as ``targets``).
    targets : sequence of complex
        The reference multipliers.

    Returns
    -------
    list of dict
        One per target: ``target``, ``computed``, ``relative_distance``.
    """
    from itertools import permutations

    c = np.asarray(computed, dtype=complex)
    t = np.asarray(targets, dtype=complex)
    best = min(permutations(range(c.size), t.size),
               key=lambda perm: sum(abs(c[i] - t[j]) / abs(t[j]) for j, i in enumerate(perm)))
    return [{"target": complex(t[j]), "computed": complex(c[i]),
             "relative_distance": float(abs(c[i] - t[j]) / abs(t[j]))}
            for j, i in enumerate(best)]


@dataclass(frozen=True, eq=False)
class Calibration:
    """Result of :func:`calibrate`: the optimum and its independent verification.

    Attributes
    ----------
    optimum : OrnithopterOptimum
        The NLP solution (collocation).
    trim : Trim
        Plain shooting trim at the calibrated parameters from the optimal x0.
    multipliers : ndarray (4,) complex
        Floquet multipliers of the shooting trim.
    distances : list of dict
        Per target multiplier: computed, relative distance (see :func:`multiplier_distances`).
    mean_flight_path_angle_deg : float
        Of the shooting trim [deg].
    """

    optimum: OrnithopterOptimum
    trim: Trim
    multipliers: np.ndarray
    distances: list[dict[str, Any]]
    mean_flight_path_angle_deg: float

    def __repr__(self) -> str:
        return (f"Calibration({self.optimum.status}, max relative multiplier distance "
                f"{self.max_distance:.3g}, gamma {self.mean_flight_path_angle_deg:+.3f} deg, "
                f"{len(self.optimum.free)} parameters)")

    @property
    def max_distance(self) -> float:
        """Largest relative multiplier distance."""
        return max(d["relative_distance"] for d in self.distances)


def multiplier_weights(targets: Sequence[complex]) -> list[float]:
    """Least-squares weights of :meth:`OrnithopterOCP.multiplier_errors`: a complex pair counted
    twice (its two residuals weighted 2), a real multiplier once.

    Parameters
    ----------
    targets : sequence of complex
        Target multipliers, complex pairs given with both members.

    Returns
    -------
    list of float
        One weight per residual, in the order of ``multiplier_errors``.
    """
    weights: list[float] = []
    for li in np.asarray(targets, dtype=complex):
        if abs(li.imag) <= 1e-12:
            weights.append(1.0)
        elif li.imag > 0:
            weights += [2.0, 2.0]
    return weights


def calibrate(model: Ornithopter, *, targets: Sequence[complex] = tuple(PAPER["multipliers"]),
              free: Sequence[str] = CALIBRATION_FREE,
              bounds: Mapping[str, tuple[float, float]] | None = None,
              max_gamma_deg: float = 2.0, mode: str = "exact", gamma_weight: float = 1.0,
              regularization: float = 1.0, init: Mapping[str, float] | None = None,
              reference: Mapping[str, float] | None = None,
              discretization: Discretization | str | None = None,
              elements: int | None = None, degree: int | None = None,
              ipopt_options: Mapping[str, Any] | None = None,
              guess: Sequence[float] | None = None, **ocp_options: Any) -> Calibration:
    """Find unreported parameters such that the trim's multipliers match ``targets``.

    The multiplier conditions are the first-order relative errors r of
    :meth:`OrnithopterOCP.multiplier_errors` (linear in the characteristic-polynomial
    coefficients of the monodromy matrix: smooth, exact derivatives, no eigenvalue sorting).

    * ``mode="exact"``: r = 0 as constraints; among the parameters that satisfy them, the one
      of least ``regularization``·Σ((p − p_init)/(upper − lower))² + ``gamma_weight``·(γ/γ_max)²
      (γ the mean flight-path angle, γ_max = ``max_gamma_deg``). Well posed when there are more
      decision parameters than the 4 conditions; IPOPT reports infeasibility when no parameters
      within the bounds match.
    * ``mode="least_squares"``: minimise Σ w r² (a complex pair counted twice) plus the same
      two terms scaled by 1e-6, when an exact match may not exist.

    Both subject to the periodic orbit, |γ| ≤ ``max_gamma_deg``, mean Ẋ > 0 and the bounds.

    Parameters
    ----------
    targets : 4 complex
        Target multipliers (default: the paper's Eq. 37, 1.9782, 0.014836, 0.76642 ± 0.36764i).
    free : sequence of str
        Decision parameters (default :data:`CALIBRATION_FREE`).
    init : mapping, optional
        Start of the decision parameters (default: the model's values).
    reference : mapping, optional
        Reference p_ref of the least-change term (default: the model's values, so a multistart
        from ``init`` still prefers the parameters closest to the model's).
    discretization : Collocation, Shooting, str or None
        The transcription; default :data:`CALIBRATION_COLLOCATION`, 20 elements of degree 4
        (the orbit is smooth, and the result is checked by an independent shooting trim
        anyway).
    elements, degree : int, optional
        Override the collocation mesh (keywords of earlier versions).
    model : Ornithopter
        The vehicle; parameters not in ``free`` keep its values.
    bounds : mapping, optional
        Bounds (SI, radians) over :data:`~.nlp.DEFAULT_BOUNDS`.
    max_gamma_deg : float
        Bound on |mean flight-path angle| [deg], and its scale in the selection term.
    mode : {"exact", "least_squares"}
        Match the multipliers as constraints, or minimise the mismatch.
    gamma_weight, regularization : float
        Weights of the flight-path and the least-change terms.
    ipopt_options : mapping, optional
        IPOPT options (defaults ``tol`` 1e-9, ``max_iter`` 200).
    guess : array (4,), optional
        A state near the orbit at t = 0 (see :class:`~.nlp.OrnithopterOCP`).
    **ocp_options
        Further keywords of :class:`~.nlp.OrnithopterOCP`.

    Returns
    -------
    Calibration
        With the independent shooting verification (multipliers by periodic Schur).

    Raises
    ------
    SolverError
        IPOPT failed (e.g. ``Infeasible_Problem_Detected``).
    """
    if not (np.isfinite(max_gamma_deg) and max_gamma_deg > 0):
        raise InputError(f"max_gamma_deg: expected a positive angle, got {max_gamma_deg!r}")
    if mode not in ("exact", "least_squares"):
        raise InputError(f"mode: expected 'exact' or 'least_squares', got {mode!r}")
    disc = nlp_discretization(discretization, default=CALIBRATION_COLLOCATION,
                              elements=elements, degree=degree)
    ocp = OrnithopterOCP(model, free=free, bounds=bounds, init=init, means=("Xdot", "Zdot"),
                         discretization=disc, guess=guess, **ocp_options)
    lam = np.asarray(targets, dtype=complex)
    err = ocp.multiplier_errors(lam)
    tg = math.tan(math.radians(max_gamma_deg))
    ocp.subject_to(ocp.mean("Xdot") >= 0.1)
    ocp.subject_to(ocp.bounded(-np.inf, ocp.mean("Zdot") - tg * ocp.mean("Xdot"), 0.0))
    ocp.subject_to(ocp.bounded(0.0, ocp.mean("Zdot") + tg * ocp.mean("Xdot"), np.inf))
    ref = {n: ocp.base_values[n] for n in ocp.free}
    ref.update(reference or {})
    select = (regularization * ocp.least_change(ref)
              + gamma_weight * (ocp.mean_flight_path_angle() / math.radians(max_gamma_deg)) ** 2)
    if mode == "exact":
        ocp.subject_to(err == 0)
        ocp.minimize(select)
    else:
        ocp.minimize(ca.dot(ca.DM(multiplier_weights(lam)), err ** 2) + 1e-6 * select)
    opt = ocp.solve(ipopt_options=ipopt_options)
    tr = opt.verify()
    if not tr.converged:
        raise ConvergenceError(f"calibration: the shooting trim at the calibrated parameters "
                               f"did not converge: {tr.orbit.message}", tr)
    mults = np.asarray(tr.floquet.multipliers)
    return Calibration(optimum=opt, trim=tr, multipliers=mults,
                       distances=multiplier_distances(mults, lam),
                       mean_flight_path_angle_deg=tr.mean_flight_path_angle_deg)


