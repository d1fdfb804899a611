"""Nonlinear simulation of a periodic orbit under a periodic state-feedback gain schedule."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from ..discretization import Shooting
from ..errors import InputError
from ..orbits.base import Orbit, as_orbit
from .linearize import PeriodicLinearization

__all__ = ["GROWTH_LIMIT", "FeedbackSimulation", "simulate_periodic_feedback"]

#: A run whose final error exceeds this many times its reference error (the error it was
#: given: at the start and just after each disturbance) has grown, not decayed: it counts as
#: diverged in :meth:`FeedbackSimulation.grew`, whether or not it reached ``max_error``. The
#: factor is large enough that the transient of a stable loop (which may overshoot the
#: initial error a little) does not count, small enough that an unstable mode which has run
#: for a few periods does.
GROWTH_LIMIT = 10.0

#: Errors below this [state units] never count as growth (a run started on the orbit has a
#: reference error of zero and a final error of round-off).
_GROWTH_FLOOR = 1e-6


@dataclass(frozen=True, eq=False)
class FeedbackSimulation:
    """A simulation sampled at the segment boundaries t_k.

    ``states[j]`` is x(t_j), ``inputs[j]`` the input applied over [t_j, t_{j+1}) (absolute
    values), ``errors[j]`` = x(t_j) − x*(t_j); ``diverged`` is True if the state left
    ``max_error`` or became non-finite (the rows after that are NaN): the hard stop of the
    run. ``reference_error`` is the largest ‖e‖ the run was given (at the start and just
    after each disturbance); :meth:`grew` also counts a run whose error grew past
    :data:`GROWTH_LIMIT` times that as diverged.
    """

    times: np.ndarray
    states: np.ndarray
    inputs: np.ndarray
    errors: np.ndarray
    input_names: tuple[str, ...]
    diverged: bool
    saturated_fraction: float
    reference_error: float = float("nan")

    def __repr__(self) -> str:
        status = "diverged" if self.diverged else "bounded"
        return (f"FeedbackSimulation({status}, {self.inputs.shape[0]} steps, "
                f"final |e|={self.final_error:.3g}, saturated {self.saturated_fraction:.0%})")

    @property
    def final_error(self) -> float:
        """‖x(t_end) − x*(t_end)‖₂ (inf if the run diverged)."""
        last = self.errors[-1]
        return float(np.linalg.norm(last)) if np.all(np.isfinite(last)) else float("inf")

    @property
    def error_growth(self) -> float:
        """``final_error / reference_error`` (inf if the run diverged, NaN if unknown)."""
        if self.diverged:
            return float("inf")
        ref = self.reference_error
        if not np.isfinite(ref) or ref <= 0.0:
            return float("nan")
        return self.final_error / ref

    def grew(self, limit: float = GROWTH_LIMIT) -> bool:
        """True if the run diverged: stopped at ``max_error`` or a non-finite state, or its
        final error exceeds ``limit`` times its reference error.

        Parameters
        ----------
        limit : float
            The growth factor (default :data:`GROWTH_LIMIT`).

        Returns
        -------
        bool
        """
        if self.diverged:
            return True
        ref = self.reference_error if np.isfinite(self.reference_error) else 0.0
        return self.final_error > max(limit * ref, _GROWTH_FLOOR)


def simulate_periodic_feedback(
    orbit: Orbit,
    lin: PeriodicLinearization,
    gains: np.ndarray | None,
    x_start: Sequence[float],
    *,
    periods: int = 10,
    u_lower: Sequence[float] | None = None,
    u_upper: Sequence[float] | None = None,
    disturbance: Callable[[int, np.ndarray], np.ndarray] | None = None,
    max_error: float = 1e3,
) -> FeedbackSimulation:
    """Simulate ``orbit.system`` with u_k = u* − K_k (x(t_k) − x*_k) held over segment k.

    Parameters
    ----------
    orbit : Orbit
        The trim orbit (any discretisation: the simulation uses the integrator of the
        linearisation's shooting orbit).
    lin : PeriodicLinearization
        Its periodic linearisation (gives the inputs, node states and segment grid).
    gains : ndarray (N, m, n) or None
        Periodic gain schedule K_k; ``None`` simulates the open loop (u = u*).
    x_start : array (n,)
        State at the orbit's start time t_0.
    periods : int
        Number of periods simulated.
    u_lower, u_upper : array (m,), optional
        Actuator limits on the absolute inputs (saturation).
    disturbance : callable, optional
        ``disturbance(step, x) -> x`` applied to the state at each segment boundary before the
        control law (e.g. a gust at one step).
    max_error : float
        A state error ‖x − x*‖₂ above this ends the run as diverged.
    """
    orbit = as_orbit(orbit)
    if not isinstance(lin, PeriodicLinearization):
        raise InputError(f"lin: expected a PeriodicLinearization, got {type(lin).__name__}")
    system = orbit.system
    n_seg, n, m = lin.segments, system.n_x, len(lin.input_indices)
    if gains is not None:
        gains = np.asarray(gains, dtype=float)
        if gains.shape != (n_seg, m, n):
            raise InputError(f"gains: expected shape ({n_seg}, {m}, {n}), got {gains.shape}")
    lo = np.full(m, -np.inf) if u_lower is None else np.asarray(u_lower, dtype=float)
    hi = np.full(m, np.inf) if u_upper is None else np.asarray(u_upper, dtype=float)
    if lo.shape != (m,) or hi.shape != (m,) or np.any(lo > hi):
        raise InputError(f"u_lower/u_upper: expected {m} values each with lower <= upper")
    x = system.check_state(x_start, "x_start")
    shoot = lin.orbit if lin.orbit is not None else orbit.shooting_view(
        Shooting(segments=n_seg))
    flow = shoot.segment_map.flow
    h = orbit.period / n_seg
    steps = periods * n_seg
    times = orbit.times[0] + h * np.arange(steps + 1)
    states = np.full((steps + 1, n), np.nan)
    errors = np.full((steps + 1, n), np.nan)
    inputs = np.full((steps, m), np.nan)
    p = np.array(orbit.p_values, dtype=float)
    saturated = 0
    diverged = False
    reference = 0.0
    # Sequential by nature: each input depends on the state the previous segment produced.
    for j in range(steps + 1):
        k = j % n_seg
        disturbed = j == 0
        if disturbance is not None and j < steps:
            x_new = np.asarray(disturbance(j, x.copy()), dtype=float)
            disturbed = disturbed or not np.array_equal(x_new, x)
            x = x_new
        states[j] = x
        errors[j] = x - lin.x_trim[k]
        if disturbed and np.all(np.isfinite(errors[j])):
            reference = max(reference, float(np.linalg.norm(errors[j])))
        if not np.all(np.isfinite(x)) or np.linalg.norm(errors[j]) > max_error:
            diverged = True
            states[j:] = np.nan
            errors[j:] = np.nan
            break
        if j == steps:
            break
        u = lin.u_trim.copy()
        if gains is not None:
            u = u - gains[k] @ errors[j]
        u_sat = np.clip(u, lo, hi)
        saturated += int(np.any(u_sat != u))
        inputs[j] = u_sat
        p[list(lin.input_indices)] = u_sat
        x = np.asarray(flow(x, times[j], h, p)).reshape(-1)
    return FeedbackSimulation(times=times, states=states, inputs=inputs, errors=errors,
                              input_names=lin.input_names, diverged=diverged,
                              saturated_fraction=saturated / max(steps, 1),
                              reference_error=reference)
