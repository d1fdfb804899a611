"""``orni simulate``: from the documented perturbation of the trim, open or closed loop.
"""

from __future__ import annotations

import argparse

import numpy as np

from ...cli import Command
from .common import design_from_args, emit, problem_arguments, result_record, trim_arguments
from .flags import check_flags

__all__ = ["SIMULATE"]


def _simulate_setup(p: argparse.ArgumentParser) -> None:
    problem_arguments(p)
    trim_arguments(p)
    p.add_argument("--closed-loop", action="store_true",
                   help="apply the periodic LQR gains at the segment boundaries")


def _simulate_run(args: argparse.Namespace) -> int:
    """Simulate from the documented perturbation of the trim (open or closed loop)."""
    from ...control import simulate_periodic_feedback

    check_flags(args, ["segments"])
    design = design_from_args(args, "simulate")
    if design is None:
        return 1
    tr, spec, model = design.trim, design.spec, design.trim.model
    sim = simulate_periodic_feedback(
        tr.orbit, design.lin, design.lqr.K if args.closed_loop else None,
        tr.orbit.x0 + np.asarray(spec.perturbation), periods=spec.periods,
        u_lower=spec.lower, u_upper=spec.upper)
    final = sim.states[-1]
    res = {"closed_loop": args.closed_loop, "periods": spec.periods,
           "steps": spec.periods * design.lin.segments,
           "final_state": None if sim.diverged else final.tolist(),
           "final_error": sim.final_error, "state_names": list(model.system.state_names)}
    if sim.diverged:
        res["diverged"] = True
    emit(args, result_record(args, "simulate", res, model.problem) if args.json else res)
    return 0


SIMULATE = Command(_simulate_setup, _simulate_run)
