"""Export, the Python reference: what the exported example prints, computed in Python."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from .functions import MAX_ERROR, check_orbit, resolve_settings

__all__ = ["expected_example_output", "expected_final_state"]


# ---------------------------------------------------------------------- Python counterpart
def expected_example_output(orbit: Any, *, inputs: Sequence[str] | str | None = None,
                            gains: Any = None, u_lower: Sequence[float] | None = None,
                            u_upper: Sequence[float] | None = None,
                            perturbation: Sequence[float] | None = None,
                            periods: int = 10) -> dict[str, Any]:
    """What the exported ``example`` prints, computed in Python.

    Runs :func:`orni_casadi.control.simulate_periodic_feedback` from x*_0 + perturbation with
    the same arguments as :func:`export_c` (same defaults).

    Parameters
    ----------
    orbit : Orbit
        The exported orbit (a collocation orbit through its shooting view).
    inputs : sequence of str, optional
        Parameter names used as inputs u.
    gains : array (N, m, n), optional
        Periodic gain schedule (None: open loop at the trim inputs).
    u_lower, u_upper : array (m,), optional
        Input limits.
    perturbation : array (n,), optional
        Start offset from x*_0 (default :func:`default_perturbation`).
    periods : int
        Number of periods simulated.

    Returns
    -------
    dict
        ``{"final_state": list of float (None entries if the run diverged), "periods": P,
        "steps": S}`` with S the number of segments integrated.
    """
    from ..control.closed_loop import simulate_periodic_feedback
    from ..control.linearize import PeriodicLinearization, linearize_periodic

    orbit = check_orbit(orbit)
    # The name is not exported here; any valid one lets the other settings be checked.
    s = resolve_settings(orbit, inputs, gains, u_lower, u_upper, perturbation, periods, "x")
    system = orbit.system
    n_seg, n = orbit.nodes.shape[0], system.n_x
    if s.input_names:
        lin = linearize_periodic(orbit, list(s.input_names))
    else:
        lin = PeriodicLinearization(
            A=np.asarray(orbit.segment_matrices), B=np.zeros((n_seg, n, 0)), input_names=(),
            input_indices=(), u_trim=np.zeros(0), x_trim=np.asarray(orbit.nodes).copy(),
            times=np.asarray(orbit.times).copy(), period=float(orbit.period),
            state_names=tuple(system.state_names))
    x_start = np.asarray(orbit.nodes[0], dtype=float) + s.perturbation
    sim = simulate_periodic_feedback(orbit, lin, s.gains if s.gains_given else None, x_start,
                                     periods=s.periods, u_lower=s.u_lower, u_upper=s.u_upper,
                                     max_error=MAX_ERROR)
    final = sim.states[-1]
    if np.all(np.isfinite(final)):
        return {"final_state": [float(v) for v in final], "periods": s.periods,
                "steps": s.periods * n_seg}
    bad = np.flatnonzero(~np.all(np.isfinite(sim.states), axis=1))
    return {"final_state": [None] * n, "periods": s.periods, "steps": int(bad[0])}


def expected_final_state(orbit: Any, **kwargs: Any) -> np.ndarray:
    """Final state of the exported example computed in Python (NaN entries if it diverged).

    Parameters
    ----------
    orbit : Orbit
        The exported orbit.
    **kwargs
        The keyword arguments of :func:`expected_example_output`.
    """
    out = expected_example_output(orbit, **kwargs)
    return np.array([np.nan if v is None else v for v in out["final_state"]])


