"""``orni trim``: the trim limit cycle and its Floquet multipliers.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from ...cli import Command, emit_json
from .common import (
    headline_problem,
    model_from_args,
    problem_arguments,
    report_invalid,
    result_record,
    trim_arguments,
    trim_from_args,
    trim_json,
)
from .flags import check_flags

__all__ = ["TRIM"]


def _trim_setup(p: argparse.ArgumentParser) -> None:
    problem_arguments(p)
    trim_arguments(p)
    p.add_argument("--method", choices=["shooting", "collocation"], default="shooting",
                   help="periodic-orbit solver: multiple shooting (default) or Legendre "
                        "collocation (40 elements, degree 4)")
    p.add_argument("--set", action="append", metavar="NAME=VALUE", default=None,
                   help="trim with a parameter changed, in the problem file's units (e.g. "
                        "--set delta_e=7 --set frequency=4.5); repeatable. The trim is the "
                        "problem's trim continued to the new values")
    p.add_argument("--target-search", choices=["continuation", "newton"],
                   default="continuation",
                   help="how --set values are reached: continuation from the problem's trim "
                        "(default: the connected trim) or Newton from the averaged "
                        "equilibrium at the new values (any orbit it finds)")
    p.add_argument("--allow-invalid", action="store_true",
                   help="exit 0 for a trim outside the validity envelope (still printed "
                        "INVALID, and valid: false in the JSON)")


def _trim_run(args: argparse.Namespace) -> int:
    """Trim limit cycle and Floquet multipliers of an ornithopter problem."""
    check_flags(args, ["segments"])
    model = model_from_args(args)
    tr = trim_from_args(model, args)
    bad = headline_problem(tr) if tr.converged else None
    if bad:
        print(f"orni trim: {bad}", file=sys.stderr)
        return 1
    if args.json:
        emit_json(result_record(args, "trim", trim_json(tr, args.method), model.problem))
    else:
        print(f"trim of {model.problem.name}: {tr.orbit.message}")
        if tr.converged:
            for n, v, u in zip(model.system.state_names, tr.orbit.x0, model.system.state_units,
                               strict=True):
                if u == "rad":
                    print(f"  {n:>6} = {np.degrees(v):+.6g} deg")
                elif u == "rad/s":
                    print(f"  {n:>6} = {np.degrees(v):+.6g} deg/s")
                else:
                    print(f"  {n:>6} = {v:+.6g} {u}")
            print(f"  mean airspeed {tr.mean_airspeed:.4g} m/s, mean flight-path angle "
                  f"{tr.mean_flight_path_angle_deg:+.3f} deg")
            print("  valid: " + ("yes" if tr.valid else "NO: " + "; ".join(tr.validity_reasons)))
            print(tr.floquet.table())
    if not tr.converged:
        return 1
    return 3 if report_invalid(tr, args, "trim") else 0


TRIM = Command(_trim_setup, _trim_run)
