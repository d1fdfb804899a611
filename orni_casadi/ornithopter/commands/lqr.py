"""``orni lqr``: periodic LQR on the trim orbit and the documented closed-loop tests.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from ...cli import Command, add_output_folder, complex_list, progress
from .common import (
    design_from_args,
    emit,
    non_finite_message,
    problem_arguments,
    result_record,
    trim_arguments,
)
from .flags import check_flags

__all__ = ["LQR"]


def _lqr_setup(p: argparse.ArgumentParser) -> None:
    problem_arguments(p)
    trim_arguments(p)
    add_output_folder(p, default=None, help="folder for the closed-loop figures")


def _lqr_run(args: argparse.Namespace) -> int:
    """Periodic LQR on the trim orbit, and the documented closed-loop tests."""
    from ...io import check_output_folder, commit_folder
    from ..flight.feedback import closed_loop_runs
    from ..flight.figures import plot_closed_loop

    check_flags(args, ["segments"])
    if args.out:
        check_output_folder(args.out, force=args.force, command="orni lqr")
    design = design_from_args(args, "lqr")
    if design is None:
        return 1
    tr = design.trim
    progress("[orni] closed-loop simulations (perturbation, gust)", quiet=args.quiet)
    runs = closed_loop_runs(design)
    spec = design.spec
    res = {
        "inputs": list(spec.inputs), "open_loop_multipliers":
            complex_list(design.open_loop_multipliers),
        "closed_loop_multipliers": complex_list(design.closed_loop_multipliers),
        "open_loop_spectral_radius": float(np.max(np.abs(design.open_loop_multipliers))),
        "closed_loop_spectral_radius": float(np.max(np.abs(design.closed_loop_multipliers))),
        "gains_shape": list(design.lqr.K.shape), "riccati_residual": design.lqr.riccati_residual,
        "perturbation": list(spec.perturbation), "periods": spec.periods,
        "closed_loop_final_error": runs["closed_loop"].final_error,
        "open_loop_final_error": runs["open_loop"].final_error,
        "open_loop_diverged": runs["open_loop"].diverged,
        "gust_final_error": runs["gust"].final_error if "gust" in runs else None,
        "saturated_fraction": runs["closed_loop"].saturated_fraction,
    }
    bad = non_finite_message({k: res[k] for k in ("closed_loop_spectral_radius",
                                                    "open_loop_spectral_radius",
                                                    "riccati_residual")})
    if bad:
        print(f"orni lqr: {bad}", file=sys.stderr)
        return 1
    if args.out:
        with commit_folder(args.out, force=args.force, command="orni lqr") as tmp:
            plot_closed_loop(runs, tr.orbit.period, tmp / "lqr_closed_loop.png")
        res["figure"] = str(Path(args.out) / "lqr_closed_loop.png")
    emit(args, result_record(args, "lqr", res, tr.model.problem) if args.json else res)
    return 0


LQR = Command(_lqr_setup, _lqr_run)
