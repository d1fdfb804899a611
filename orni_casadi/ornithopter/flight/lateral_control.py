"""Periodic LQR of the six-degree-of-freedom ornithopter with the rudder and a differential
wing control, on a symmetric trim or a turn.

The longitudinal inputs of the problem's ``[control]`` (δ_e, C_t) and the lateral inputs
(δ_r and the differential twist by default) are held over each shooting segment; the gains
come from the discrete periodic Riccati equation of the eight-state linearisation
(:func:`orni_casadi.control.linearize_periodic`, :func:`orni_casadi.control.periodic_lqr`).
The longitudinal trim is unstable, so a lateral controller alone cannot hold the vehicle:
the design always closes both loops. In symmetric flight the linearisation decouples and the
design is the longitudinal LQR beside a lateral one.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ...control import (
    FeedbackSimulation,
    PeriodicLinearization,
    linearize_periodic,
    periodic_lqr,
    simulate_periodic_feedback,
)
from ...control.plqr import PeriodicLQRResult
from ...errors import InputError
from ...orbits import PeriodicOrbit
from ...stability import product_eigenvalues
from ..model.vehicle6 import LATERAL, LONGITUDINAL, Ornithopter6

__all__ = ["LATERAL_INPUT_WEIGHTS", "LATERAL_STATE_WEIGHTS", "LateralLQR",
           "TurnEntry", "design_lateral_lqr", "export_lateral_c", "input_limits",
           "lateral_perturbation_run", "turn_entry"]

#: Default diagonal weights of (V, P, R, Φ) [SI: (m/s)⁻², (rad/s)⁻², (rad/s)⁻², rad⁻²]: bank
#: weighted as the problem weights pitch.
LATERAL_STATE_WEIGHTS = (1.0, 1.0, 1.0, 10.0)
#: Default weights of the rudder and the differential control [rad⁻²].
LATERAL_INPUT_WEIGHTS = (10.0, 10.0)


@dataclass(frozen=True, eq=False)
class LateralLQR:
    """A periodic LQR design on a six-degree-of-freedom orbit.

    Attributes
    ----------
    model : Ornithopter6
        The vehicle.
    orbit : PeriodicOrbit
        The orbit (symmetric trim or turn).
    inputs : tuple of str
        Longitudinal then lateral inputs.
    lin : PeriodicLinearization
        The periodic linearisation (A: (N, 8, 8), B: (N, 8, m)).
    lqr : PeriodicLQRResult
        The Riccati solution; gains ``lqr.K`` (N, m, 8).
    open_loop_multipliers, closed_loop_multipliers : ndarray of complex
        Sorted by modulus.
    lateral_open, lateral_closed : ndarray of complex (4,)
        In symmetric flight: the multipliers of the lateral block of the open- and
        closed-loop monodromy (the lateral loop alone).
    """

    model: Ornithopter6
    orbit: PeriodicOrbit
    inputs: tuple[str, ...]
    lin: PeriodicLinearization
    lqr: PeriodicLQRResult
    open_loop_multipliers: np.ndarray
    closed_loop_multipliers: np.ndarray
    lateral_open: np.ndarray
    lateral_closed: np.ndarray

    def __repr__(self) -> str:
        rho0 = float(np.max(np.abs(self.open_loop_multipliers)))
        rho1 = float(np.max(np.abs(self.closed_loop_multipliers)))
        return (f"LateralLQR({'stabilised' if rho1 < 1 else 'NOT stabilised'}, inputs "
                f"{', '.join(self.inputs)}, rho open {rho0:.4g} -> closed {rho1:.4g})")


def _sorted(mu: np.ndarray) -> np.ndarray:
    mu = np.asarray(mu, dtype=complex)
    return mu[np.argsort(-np.abs(mu), kind="stable")]


def design_lateral_lqr(model: Ornithopter6, orbit: PeriodicOrbit, *,
                       lateral_inputs: Sequence[str] = ("delta_r", "differential_twist"),
                       lateral_state_weights: Sequence[float] = LATERAL_STATE_WEIGHTS,
                       lateral_input_weights: Sequence[float] = LATERAL_INPUT_WEIGHTS
                       ) -> LateralLQR:
    """Periodic LQR of the eight states with the problem's longitudinal inputs and
    ``lateral_inputs``.

    Parameters
    ----------
    model : Ornithopter6
        The vehicle; its problem's ``[control]`` gives the longitudinal inputs and weights.
    orbit : PeriodicOrbit
        A converged orbit of ``model.system`` (shooting).
    lateral_inputs : sequence of str
        Lateral inputs, parameters of the model (δ_r, a differential control).
    lateral_state_weights : sequence of 4 float
        Diagonal weights of (V, P, R, Φ) [SI].
    lateral_input_weights : sequence of float
        Weights of the lateral inputs [rad⁻²].

    Returns
    -------
    LateralLQR
    """
    spec = model.problem.control
    if spec is None:
        raise InputError(f"{model.problem.path}: [control]: missing table (the longitudinal "
                         "inputs and weights of the design)")
    lateral_inputs = tuple(lateral_inputs)
    bad = [n for n in lateral_inputs if n not in model.param_names]
    if bad:
        raise InputError(f"lateral_inputs: {bad} are not parameters of the model")
    if len(lateral_state_weights) != 4 or len(lateral_input_weights) != len(lateral_inputs):
        raise InputError("lateral_state_weights, lateral_input_weights: expected 4 weights and "
                         f"one per lateral input ({len(lateral_inputs)})")
    if not orbit.converged:
        raise InputError("orbit: expected a converged orbit")
    inputs = (*spec.inputs, *lateral_inputs)
    lin = linearize_periodic(orbit, list(inputs))
    q = np.zeros(8)
    q[list(LONGITUDINAL)] = spec.state_weights
    q[list(LATERAL)] = lateral_state_weights
    r = np.r_[spec.input_weights, lateral_input_weights]
    lqr = periodic_lqr(lin.A, lin.B, np.diag(q), np.diag(r))
    lat = list(LATERAL)
    A = np.asarray(lin.A)
    B = np.asarray(lin.B)
    K = np.asarray(lqr.K)
    closed = np.array([A[k] - B[k] @ K[k] for k in range(A.shape[0])])
    return LateralLQR(
        model=model, orbit=orbit, inputs=inputs, lin=lin, lqr=lqr,
        open_loop_multipliers=_sorted(product_eigenvalues(A).values),
        closed_loop_multipliers=_sorted(lqr.closed_loop_multipliers),
        lateral_open=_sorted(product_eigenvalues(A[:, lat][:, :, lat]).values),
        lateral_closed=_sorted(product_eigenvalues(closed[:, lat][:, :, lat]).values))


def input_limits(design: LateralLQR) -> tuple[list[float], list[float]]:
    """Lower and upper limits of the design's inputs [SI]: the problem's
    ``[control.limits]``, the rudder's ``[fin.limits]``, ±30° for a differential control.

    Parameters
    ----------
    design : LateralLQR
        From :func:`design_lateral_lqr`.
    """
    spec = design.model.problem.control
    limits = dict(zip(spec.inputs, zip(spec.lower, spec.upper, strict=True), strict=True))
    limits["delta_r"] = design.model.lateral.delta_r_limits
    wide = (-np.radians(30.0), np.radians(30.0))
    return ([limits.get(n, wide)[0] for n in design.inputs],
            [limits.get(n, wide)[1] for n in design.inputs])


def export_lateral_c(design: LateralLQR, out_dir: str | os.PathLike, *,
                     perturbation: Sequence[float], periods: int = 20,
                     structure: str = "auto"):
    """The C package (:func:`orni_casadi.export.export_c`) of the six-degree-of-freedom
    vehicle, its orbit and the design's periodic controller; prefix ``ornithopter6``.

    Parameters
    ----------
    design : LateralLQR
        From :func:`design_lateral_lqr`.
    out_dir : path
        The package's folder (new, or an earlier export).
    perturbation : sequence of 8 float
        The example's start offset from the orbit [SI].
    periods : int
        Periods the example flies.
    structure : {"auto", "inline", "step", "rhs"}
        Code structure of the segment Functions.

    Returns
    -------
    ExportResult
    """
    from ...export import export_c

    lo, hi = input_limits(design)
    units = ["rad" if n in ("delta_r", "differential_twist", "differential_amplitude")
             else design.model.problem.quantities[n].si_unit for n in design.inputs]
    return export_c(design.orbit, out_dir, inputs=list(design.inputs), gains=design.lqr.K,
                    u_lower=lo, u_upper=hi, perturbation=perturbation, periods=periods,
                    name="ornithopter6", input_units=units, time_unit="s",
                    structure=structure)


def lateral_perturbation_run(design: LateralLQR, perturbation: Sequence[float], *,
                             periods: int = 20, closed_loop: bool = True) -> FeedbackSimulation:
    """The nonlinear vehicle from the orbit's start state plus ``perturbation``, with the
    design's gains (or open loop), inputs clipped to the problem's ``[control.limits]``, the
    rudder's ``[fin.limits]`` and ±30° for a differential control.

    Parameters
    ----------
    design : LateralLQR
        From :func:`design_lateral_lqr`.
    perturbation : sequence of 8 float
        Added to the orbit's state at t0 [SI].
    periods : int
        Periods simulated.
    closed_loop : bool
        With the gains (True) or the open loop.
    """
    dx = np.asarray(perturbation, dtype=float)
    if dx.shape != (8,):
        raise InputError(f"perturbation: expected 8 values, got {dx.shape}")
    lo, hi = input_limits(design)
    orbit = design.orbit
    return simulate_periodic_feedback(orbit, design.lin, design.lqr.K if closed_loop else None,
                                      orbit.x0 + dx, periods=periods, u_lower=lo, u_upper=hi)


@dataclass(frozen=True, eq=False)
class TurnEntry:
    """Entry into a turn: the nonlinear vehicle starts on the symmetric trim and flies under
    the periodic LQR of the turn orbit, which captures it.

    Attributes
    ----------
    run : FeedbackSimulation
        States, inputs and errors at the segment boundaries.
    initial_error, final_error : float
        ‖x − x*‖₂ at the start and the end [SI].
    capture_time : float
        First time after which the error stays below 1 % of the initial error [s] (NaN if
        it does not).
    peak_inputs : dict name -> float
        Largest |input| during the entry [rad].
    peak_bank : float
        Largest |Φ| [rad].
    saturated_fraction : float
        Fraction of input samples at a limit.
    """

    run: FeedbackSimulation
    initial_error: float
    final_error: float
    capture_time: float
    peak_inputs: dict
    peak_bank: float
    saturated_fraction: float


def turn_entry(design: LateralLQR, start: PeriodicOrbit, *, periods: int = 30) -> TurnEntry:
    """Fly from the state of ``start`` (e.g. the symmetric trim) at t0 into the orbit of
    ``design`` (a turn) under its periodic LQR.

    Parameters
    ----------
    design : LateralLQR
        The turn's design (:func:`design_lateral_lqr` on the turn orbit).
    start : PeriodicOrbit
        The orbit flown before (same forcing phase t0).
    periods : int
        Periods simulated.
    """
    if abs(start.t0 - design.orbit.t0) > 1e-12:
        raise InputError(f"start: expected the turn's start time t0 = {design.orbit.t0}, got "
                         f"{start.t0}")
    run = lateral_perturbation_run(design, start.x0 - design.orbit.x0, periods=periods)
    err = np.linalg.norm(run.errors, axis=1)
    above = np.nonzero(~(err < 0.01 * err[0]))[0]
    capture = (float(run.times[above[-1] + 1]) - float(run.times[0])
               if above.size and above[-1] + 1 < err.size else float("nan"))
    peak = {n: float(np.nanmax(np.abs(run.inputs[:, j])))
            for j, n in enumerate(design.inputs)}
    return TurnEntry(run=run, initial_error=float(err[0]), final_error=float(err[-1]),
                     capture_time=capture, peak_inputs=peak,
                     peak_bank=float(np.nanmax(np.abs(run.states[:, 6]))),
                     saturated_fraction=float(run.saturated_fraction))
