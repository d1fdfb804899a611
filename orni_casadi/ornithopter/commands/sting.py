"""``orni sting``: the body fixed in a steady stream, lift and thrust over one cycle.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from ...cli import Command, add_output_folder, emit_json, progress
from ...errors import InputError
from .common import (
    model_from_args,
    non_finite_message,
    problem_arguments,
    result_record,
    trim_from_args,
)
from .flags import check_flags

__all__ = ["STING", "plot_sting", "sting_both"]


def sting_both(model, speed: float, samples: int, quiet: bool, alpha: float = 0.0) -> dict:
    """Sting runs with the problem's model and, where the file gives its keys, the other.

    Parameters
    ----------
    model : Ornithopter
        The model.
    speed : float
        Wind-tunnel speed [m/s].
    samples : int
        Samples over the cycle.
    quiet : bool
        No progress messages.
    alpha : float
        Body angle of attack [rad].
    """
    from ..flight.sting import sting_run
    from ..flight.trim import model_with_aero

    kw = dict(samples=samples, angle_of_attack=alpha)
    runs = {model.aero_model: sting_run(model, speed, **kw)}
    if model.aero_model == "wang-unsteady":  # and the quasi-steady section it lags
        runs["wang"] = sting_run(model_with_aero(model, "wang"), speed, **kw)
    other = "wang" if model.aero_model == "delaurier" else "delaurier"
    try:
        runs[other] = sting_run(model_with_aero(model, other), speed, **kw)
    except InputError as exc:
        progress(f"[orni] sting: {model.aero_model} only ({exc})", quiet=quiet)
    return runs


def plot_sting(runs: dict, path: Path) -> Path:
    """Draw the sting runs of both models into ``path`` (the paper's Fig. 2).

    Parameters
    ----------
    runs : dict
        Sting runs by aerodynamic model name.
    path : Path
        The figure file.
    """

    from ..flight.sting_figure import plot_sting_comparison

    labels = {"wang": "Wang (quasi-steady)", "delaurier": "DeLaurier (strip theory)",
              "wang-unsteady": "Wang with wake lag (Jones)"}
    plot_sting_comparison({labels.get(k, k): v for k, v in runs.items()}, path)
    return path


def _sting_setup(p: argparse.ArgumentParser) -> None:
    problem_arguments(p)
    p.add_argument("--aero", choices=["wang", "delaurier"], default=None,
                   help="aerodynamic model (default: the problem file's [aero].model)")
    p.add_argument("--speed", type=float, default=None,
                   help="wind-tunnel speed [m/s] (default: the trim's mean U)")
    p.add_argument("--alpha", type=float, default=0.0,
                   help="body angle of attack on the sting [deg] (default 0)")
    p.add_argument("--samples", type=int, default=100, help="samples over the cycle")
    add_output_folder(p, default=None,
                   help="folder for fig2_sting.png (both models when the problem gives both)")


def _sting_run(args: argparse.Namespace) -> int:
    """Sting run (body fixed in a steady stream): lift and thrust over one flapping cycle."""
    from ...io import check_output_folder, commit_folder
    from ..flight.sting import sting_run
    from ..flight.trim import model_with_aero

    check_flags(args, ["speed", "alpha", "samples"])
    if args.out:
        check_output_folder(args.out, force=args.force, command="orni sting")
    model = model_from_args(args)
    if args.speed is None:
        tr = trim_from_args(model, argparse.Namespace(segments=None, compiled=False,
                                                      quiet=args.quiet))
        if not tr.converged:
            raise InputError(f"--speed: not given and the trim failed ({tr.orbit.message})")
        speed = tr.mean_airspeed
    else:
        speed = float(args.speed)
    aero = args.aero or model.aero_model
    alpha = float(np.radians(args.alpha))
    run = sting_run(model_with_aero(model, aero), speed, samples=args.samples,
                    angle_of_attack=alpha)
    bad = non_finite_message({"mean lift": run.mean_lift, "mean thrust": run.mean_thrust,
                               "mean pitching moment": run.mean_pitching_moment})
    if bad:
        print(f"orni sting: {bad}", file=sys.stderr)
        return 1
    res = {"aero": run.aero_model, "speed": run.speed, "angle_of_attack_deg": args.alpha,
           "period": run.period,
           "mean_lift": run.mean_lift, "mean_thrust": run.mean_thrust,
           "mean_pitching_moment": run.mean_pitching_moment, "t": run.t.tolist(),
           "lift": run.lift.tolist(), "thrust": run.thrust.tolist(),
           "pitching_moment": run.pitching_moment.tolist()}
    if args.out:
        runs = sting_both(model_with_aero(model, aero), speed, args.samples, args.quiet, alpha)
        with commit_folder(args.out, force=args.force, command="orni sting") as tmp:
            plot_sting(runs, tmp / "fig2_sting.png")
        res["figure"] = str(Path(args.out) / "fig2_sting.png")
    if args.json:
        emit_json(result_record(args, "sting", res, model.problem))
    else:
        print(f"sting run, {run.aero_model} aerodynamics, {speed:.4g} m/s: mean lift "
              f"{run.mean_lift:.4g} N, mean thrust {run.mean_thrust:.4g} N, mean pitching "
              f"moment {run.mean_pitching_moment:.4g} N m")
    return 0


STING = Command(_sting_setup, _sting_run)
