"""Periodic LQR on the ornithopter's trim orbit (the paper's announced feedback design).

The inputs (``[control].inputs`` of the problem file, e.g. elevator δ_e and twist amplitude
C_t) are held constant over each shooting segment; the gains come from the discrete periodic
Riccati equation of the linearisation (Eq. 31–34) and are applied at the segment boundaries.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ...control import (
    FeedbackSimulation,
    PeriodicLinearization,
    linearize_periodic,
    periodic_lqr,
    simulate_periodic_feedback,
)
from ...control.closed_loop import GROWTH_LIMIT
from ...control.plqr import PeriodicLQRResult
from ...errors import InputError
from ..model.params import ControlSpec
from .trim import Trim

__all__ = ["UPRIGHT_PITCH", "LQRDesign", "RunVerdict", "assess_run", "closed_loop_runs",
           "design_lqr"]

#: Largest |Θ| (wrapped to ±180°) of upright flight [rad]: the envelope's limit on the mean
#: pitch of a trim (:class:`~.flight.envelope.EnvelopeLimits`), applied to every sample of a
#: simulated motion. Beyond it, or with U < 0 (flying tail first), the vehicle has departed
#: from the flight the model describes.
UPRIGHT_PITCH = math.radians(90.0)


@dataclass(frozen=True, eq=False)
class LQRDesign:
    """A periodic LQR design on a trim orbit.

    ``lin`` is the periodic linearisation, ``lqr`` the Riccati solution (gains ``lqr.K``,
    shape (N, m, n)); multipliers are sorted by modulus.
    """

    trim: Trim
    spec: ControlSpec
    lin: PeriodicLinearization
    lqr: PeriodicLQRResult
    open_loop_multipliers: np.ndarray
    closed_loop_multipliers: np.ndarray

    def __repr__(self) -> str:
        rho0 = float(np.max(np.abs(self.open_loop_multipliers)))
        rho1 = float(np.max(np.abs(self.closed_loop_multipliers)))
        n_seg, m, n = np.shape(self.lqr.K)
        return (f"LQRDesign({'stabilised' if rho1 < 1 else 'NOT stabilised'}, inputs "
                f"{', '.join(self.spec.inputs)}, rho open {rho0:.4g} -> closed {rho1:.4g}, "
                f"gains {n_seg}x{m}x{n})")


@dataclass(frozen=True)
class RunVerdict:
    """What happened in a simulated run, in the words of the summaries.

    Attributes
    ----------
    diverged : bool
        The error grew (:meth:`~orni_casadi.control.FeedbackSimulation.grew`: beyond
        :data:`~orni_casadi.control.closed_loop.GROWTH_LIMIT` times the error the run was
        given, or past the simulation's hard limit, or non-finite).
    departed : bool
        The state left upright flight at a segment boundary: |Θ| > 90° or U < 0.
    departure_time : float or None
        The first time it did [s].
    reasons : tuple of str
        One sentence per finding (empty when neither).
    error_growth : float
        Final over reference error.
    """

    diverged: bool
    departed: bool
    departure_time: float | None
    reasons: tuple[str, ...]
    error_growth: float

    @property
    def ok(self) -> bool:
        """Neither diverged nor departed."""
        return not (self.diverged or self.departed)


def assess_run(sim: FeedbackSimulation, state_names=("U", "W", "Q", "Theta")) -> RunVerdict:
    """Judge a simulated run: did the error grow, did the vehicle leave upright flight?

    Parameters
    ----------
    sim : FeedbackSimulation
        The run.
    state_names : sequence of str
        The state names (``U`` and ``Theta`` are looked up; a missing one is not checked).

    Returns
    -------
    RunVerdict
    """
    names = list(state_names)
    reasons: list[str] = []
    diverged = sim.grew()
    growth = sim.error_growth
    if sim.diverged:
        reasons.append("the state error left the simulation's limit or became non-finite")
    elif diverged:
        reasons.append(f"the state error grew {growth:.3g}-fold (more than "
                       f"{GROWTH_LIMIT:g}-fold counts as diverged)")
    finite = np.all(np.isfinite(sim.states), axis=1)
    bad = np.zeros(len(sim.states), dtype=bool)
    what = []
    if "Theta" in names:
        theta = sim.states[:, names.index("Theta")]
        wrapped = np.angle(np.exp(1j * np.where(finite, theta, 0.0)))
        flipped = finite & (np.abs(wrapped) > UPRIGHT_PITCH)
        if flipped.any():
            what.append(f"pitch attitude beyond ±{math.degrees(UPRIGHT_PITCH):g}° "
                        f"(Θ reached {math.degrees(theta[flipped][0]):+.1f}°)")
        bad |= flipped
    if "U" in names:
        backward = finite & (sim.states[:, names.index("U")] < 0.0)
        if backward.any():
            what.append("forward speed U < 0 (flying tail first)")
        bad |= backward
    departed = bool(bad.any())
    when = float(sim.times[np.argmax(bad)]) if departed else None
    if departed:
        reasons.append(f"departed from upright flight at t = {when:.3g} s: "
                       + " and ".join(what))
    return RunVerdict(diverged=diverged, departed=departed, departure_time=when,
                      reasons=tuple(reasons), error_growth=growth)


def _spec(tr: Trim, spec: ControlSpec | None) -> ControlSpec:
    spec = spec or tr.model.problem.control
    if spec is None:
        raise InputError(f"{tr.model.problem.path}: [control]: missing table (inputs, limits, "
                         "perturbation) needed for the feedback design")
    return spec


def design_lqr(tr: Trim, spec: ControlSpec | None = None) -> LQRDesign:
    """Linearise the trim orbit in the control inputs and solve the periodic LQR problem.

    Parameters
    ----------
    tr : Trim
        A converged shooting trim.
    spec : ControlSpec, optional
        Inputs, weights and limits (default: the problem file's ``[control]``).

    Returns
    -------
    LQRDesign
    """
    if not tr.converged:
        raise InputError(f"trim: not converged ({tr.orbit.message}); nothing to stabilise")
    spec = _spec(tr, spec)
    lin = linearize_periodic(tr.orbit, list(spec.inputs))
    lqr = periodic_lqr(lin.A, lin.B, np.diag(spec.state_weights), np.diag(spec.input_weights))
    return LQRDesign(trim=tr, spec=spec, lin=lin, lqr=lqr,
                     open_loop_multipliers=tr.floquet.multipliers,
                     closed_loop_multipliers=np.asarray(lqr.closed_loop_multipliers))


def closed_loop_runs(design: LQRDesign) -> dict[str, FeedbackSimulation]:
    """The documented tests: from the perturbed trim (open and closed loop) and a gust.

    ``perturbation``: x(t0) = x*(t0) + ``[control.perturbation]``, ``periods`` periods.
    ``gust``: closed loop from the trim, W jumps by ``gust_W`` at period ``gust_period``.
    Inputs are clipped to ``[control.limits]``.

    Parameters
    ----------
    design : LQRDesign
        From :func:`design_lqr`.

    Returns
    -------
    dict label -> FeedbackSimulation
        ``open_loop``, ``closed_loop`` and (if the spec has a gust) ``gust``.
    """
    spec, lin, orbit = design.spec, design.lin, design.trim.orbit
    kw = dict(periods=spec.periods, u_lower=spec.lower, u_upper=spec.upper)
    start = orbit.x0 + np.asarray(spec.perturbation)
    gust_step = spec.gust_period * lin.segments

    def gust(step: int, x: np.ndarray) -> np.ndarray:
        if step == gust_step:
            x[1] += spec.gust_W
        return x

    runs: dict[str, FeedbackSimulation] = {
        "open_loop": simulate_periodic_feedback(orbit, lin, None, start, **kw),
        "closed_loop": simulate_periodic_feedback(orbit, lin, design.lqr.K, start, **kw),
    }
    if spec.gust_W:
        disturbance: Callable[[int, np.ndarray], np.ndarray] = gust
        runs["gust"] = simulate_periodic_feedback(orbit, lin, design.lqr.K, orbit.x0,
                                                  disturbance=disturbance, **kw)
    return runs
