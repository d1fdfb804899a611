"""``orni simulate``: from the documented perturbation of the trim, open or closed loop.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from ...cli import Command
from .common import (
    DEPARTED_EXIT,
    design_from_args,
    emit,
    problem_arguments,
    result_record,
    state_display_units,
    text_table,
    trim_arguments,
)
from .flags import check_flags

__all__ = ["SIMULATE"]


def _simulate_setup(p: argparse.ArgumentParser) -> None:
    problem_arguments(p)
    trim_arguments(p)
    p.add_argument("--closed-loop", action="store_true",
                   help="apply the periodic LQR gains at the segment boundaries")
    p.epilog = (f"Exit codes: 0 the motion stayed upright and its error did not grow, 1 a "
                f"failed computation, 2 bad input, {DEPARTED_EXIT} the simulated motion "
                "diverged (its error grew more than 10-fold, or became non-finite) or "
                "departed from upright flight (|Theta| > 90 deg or U < 0).")


def _simulate_run(args: argparse.Namespace) -> int:
    """Simulate from the documented perturbation of the trim (open or closed loop)."""
    from ...control import simulate_periodic_feedback
    from ...control.closed_loop import GROWTH_LIMIT
    from ..flight.feedback import assess_run

    check_flags(args, ["segments"])
    design = design_from_args(args, "simulate")
    if design is None:
        return 1
    tr, spec, model = design.trim, design.spec, design.trim.model
    sim = simulate_periodic_feedback(
        tr.orbit, design.lin, design.lqr.K if args.closed_loop else None,
        tr.orbit.x0 + np.asarray(spec.perturbation), periods=spec.periods,
        u_lower=spec.lower, u_upper=spec.upper)
    names = list(model.system.state_names)
    verdict = assess_run(sim, names)
    final = sim.states[-1]
    res = {"closed_loop": args.closed_loop, "periods": spec.periods,
           "steps": spec.periods * design.lin.segments,
           "final_state": None if sim.diverged else final.tolist(),
           "final_error": sim.final_error, "state_names": names}
    if sim.diverged:
        res["diverged"] = True
    res.update({"trim_state": np.asarray(design.lin.x_trim[0]).tolist(),
                "state_units": list(model.system.state_units),
                "initial_error": sim.reference_error, "error_growth": verdict.error_growth,
                "divergence_growth_limit": GROWTH_LIMIT,
                "error_grew": verdict.diverged, "departed": verdict.departed,
                "departure_time": verdict.departure_time, "reasons": list(verdict.reasons),
                "units": {"final_state": list(model.system.state_units),
                          "trim_state": list(model.system.state_units),
                          "final_error": "SI state norm", "initial_error": "SI state norm",
                          "departure_time": "s"}})
    if args.json:
        emit(args, result_record(args, "simulate", res, model.problem))
    else:
        _print_simulation(model, sim, design, args.closed_loop, verdict)
    if verdict.ok:
        return 0
    print("orni simulate: " + "; ".join(verdict.reasons), file=sys.stderr)
    return DEPARTED_EXIT


def _print_simulation(model, sim, design, closed_loop: bool, verdict) -> None:
    """The text summary: the final state against the trim, in the problem's units."""
    system, spec = model.system, design.spec
    shown = state_display_units(model.problem, system.state_units)
    end = len(sim.states) - 1
    k = end % design.lin.segments
    print(f"{'closed' if closed_loop else 'open'}-loop simulation of {model.problem.name}: "
          f"{spec.periods} periods ({end} segment steps, {sim.times[-1] - sim.times[0]:.3g} s)"
          " from the perturbed trim")
    rows = []
    for j, (name, (unit, f)) in enumerate(zip(system.state_names, shown, strict=True)):
        x_trim = design.lin.x_trim[k][j] / f
        start = sim.states[0][j] / f
        last = sim.states[-1][j] / f
        rows.append([name, unit, f"{start:+.5g}", f"{last:+.5g}", f"{x_trim:+.5g}",
                     f"{last - x_trim:+.4g}"])
    print(text_table(["state", "unit", "start", "final", "trim", "final error"], rows))
    print(f"  |e| = ||x - x*||_2 of the SI state: {sim.reference_error:.3g} at the start, "
          f"{sim.final_error:.3g} at the end (growth {verdict.error_growth:.3g}), saturated "
          f"{sim.saturated_fraction:.0%} of the steps")
    if verdict.ok:
        print("  the motion stayed upright and its error did not grow")
    for reason in verdict.reasons:
        print(f"  {reason}")


SIMULATE = Command(_simulate_setup, _simulate_run)
