"""``orni continue``: the one-parameter branch of trims of a problem, with its bifurcations.

Registered in ``pyproject.toml`` under the ``orni.commands`` entry points. Values on the
command line and in the JSON are in the problem file's unit of the parameter; the Python API
(:func:`.parametric.branches.continue_trim`) takes SI.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

from ...cli import Command, add_output_folder, complex_list, emit_json, progress
from ...errors import InputError
from .common import finite_or_none, model_from_args, problem_arguments, problem_unit, result_record

__all__ = ["CONTINUE", "branch_extent", "branch_json"]

_FIGURES = ("branch_diagram.png", "branch_multipliers.png", "branch_lqr.png")


def _setup(p: argparse.ArgumentParser) -> None:
    problem_arguments(p)
    p.add_argument("--param", required=True,
                   help="the continuation parameter, e.g. frequency, delta_e, C_t, x_w, mass")
    p.add_argument("--to", type=float, default=None,
                   help="continue towards this value only (problem-file units)")
    p.add_argument("--min", type=float, default=None, dest="lower",
                   help="lower end of the parameter range (problem-file units)")
    p.add_argument("--max", type=float, default=None, dest="upper",
                   help="upper end of the parameter range (problem-file units)")
    p.add_argument("--step", type=float, default=None,
                   help="initial arclength step (problem-file units; default 1/100 of the "
                        "--min/--max range, else 1 %% of the value); steps adapt up to 4x it")
    p.add_argument("--max-steps", type=int, default=400,
                   help="steps per direction (default 400)")
    p.add_argument("--switch", action="store_true",
                   help="follow the period-doubled branch from each located PD point")
    p.add_argument("--lqr", action="store_true",
                   help="design the periodic LQR of [control] at each point (closed-loop radius)")
    p.add_argument("--compiled", action="store_true",
                   help="JIT-compile the segment maps (needs a C compiler; the first run "
                        "compiles, later ones load the disk cache): a branch in a tenth of the "
                        "time")
    add_output_folder(p, default=None, help="folder for the JSON result and the figures")


def _check(args: argparse.Namespace, names: list[str]) -> None:
    if args.param not in names:
        raise InputError(f"--param: unknown parameter {args.param!r}; the problem's parameters "
                         f"are {', '.join(names)}")
    for flag, v in (("--to", args.to), ("--min", args.lower), ("--max", args.upper),
                    ("--step", args.step)):
        if v is not None and not math.isfinite(v):
            raise InputError(f"{flag}: expected a finite number, got {v!r}")
    if (args.lower is None) != (args.upper is None):
        raise InputError("--min/--max: give both ends of the range (or neither)")
    if args.lower is not None and not args.lower < args.upper:
        raise InputError(f"--min/--max: expected --min < --max, got --min {args.lower:g} "
                         f"--max {args.upper:g}")
    if args.step is not None and not args.step > 0:
        raise InputError(f"--step: expected a positive number, got {args.step:g}")
    if not 1 <= args.max_steps <= 10_000:
        raise InputError(f"--max-steps: expected a positive integer <= 10000 (each step is "
                         f"a Newton solve of the whole orbit), got {args.max_steps}")


def _point_json(tb, i: int, scale: float) -> dict:
    orb = tb.orbits[i]
    mu = np.asarray(tb.multipliers[i])
    return {"value": float(tb.values[i]) / scale, "converged": bool(orb.converged),
            "period": float(orb.period), "x0": np.asarray(orb.x0).tolist(),
            "multipliers": complex_list(mu), "spectral_radius": float(np.max(np.abs(mu))),
            "stable": bool(tb.stable[i]), "valid": bool(tb.valid[i]),
            **{k: float(tb.means[k][i]) for k in ("mean_airspeed", "mean_U",
                                                  "mean_flight_path_angle_deg",
                                                  "climb_rate", "mean_power",
                                                  "mean_positive_power")}}


def _bif_json(b, means: dict, scale: float) -> dict:
    return {"kind": b.kind, "value": float(b.value) / scale,
            "x0": np.asarray(b.orbit.x0).tolist() if b.orbit is not None else None,
            "period": finite_or_none(float(b.period)), "multipliers": complex_list(b.multipliers),
            "angle": None if b.angle is None else float(b.angle),
            "mean_airspeed": means.get("mean_airspeed"),
            "mean_flight_path_angle_deg": means.get("mean_flight_path_angle_deg")}


def branch_extent(tb, scale: float = 1.0) -> tuple[float, float, list[float]]:
    """The parameter range a branch covers and where it folds back.

    A branch that turns at a fold (LPC) can end near where it started: its first and last
    values say nothing of how far it went. The range is the least and largest value along
    it; the folds are its located LPC points, or, when none was located, the points where
    the parameter reverses direction.

    Parameters
    ----------
    tb : TrimBranch
        The branch (``values`` in SI, ``bifurcations``).
    scale : float
        The factor from the shown unit to SI.

    Returns
    -------
    lower, upper : float
        The range covered, in the shown unit.
    folds : list of float
        The fold values, in the shown unit (empty for a monotone branch).
    """
    vals = np.asarray(tb.values, dtype=float) / scale
    vals = vals[np.isfinite(vals)]
    if vals.size == 0:
        return float("nan"), float("nan"), []
    folds = [float(b.value) / scale for b in tb.bifurcations if b.kind == "LPC"]
    if not folds and vals.size > 2:
        d = np.sign(np.diff(vals))
        d = d[d != 0]
        turns = np.nonzero(d[1:] != d[:-1])[0]
        # values[i + 1] of the steps kept: the point where the direction reverses
        moving = np.nonzero(np.diff(vals) != 0)[0]
        folds = [float(vals[moving[i] + 1]) for i in turns]
    return float(vals.min()), float(vals.max()), folds


def branch_json(tb, unit: str, scale: float) -> dict:
    """The JSON result of ``orni continue`` for a branch (values in the file's unit).

    Parameters
    ----------
    tb : TrimBranch
        The branch (:func:`.parametric.branches.continue_trim`).
    unit : str
        The problem file's unit of the parameter.
    scale : float
        Its factor to SI.

    Returns
    -------
    dict
        ``parameter``, ``unit``, ``points``, ``bifurcations``, ``status``, ``message``,
        ``validity_reasons`` (per point), ``switched``, ``range`` (the values covered,
        least and largest), ``folds`` (where the branch turns back, :func:`branch_extent`)
        and, with LQR, ``lqr``.
    """
    lower, upper, folds = branch_extent(tb, scale)
    out = {"parameter": tb.parameter, "unit": unit,
           "points": [_point_json(tb, i, scale) for i in range(len(tb))],
           "bifurcations": [_bif_json(b, m, scale) for b, m in
                            zip(tb.bifurcations, tb.bifurcation_means, strict=True)],
           "status": tb.status, "message": tb.message,
           "state_names": list(tb.model.system.state_names),
           "state_units": list(tb.model.system.state_units),
           "validity_reasons": [list(r) for r in tb.validity_reasons],
           "switched": [branch_json(s, unit, scale) for s in tb.switched],
           "range": [finite_or_none(lower), finite_or_none(upper)], "folds": folds}
    if tb.lqr_radius is not None:
        spec = tb.model.problem.control
        out["lqr"] = {"inputs": list(spec.inputs) if spec else [],
                      "closed_loop_spectral_radius": [finite_or_none(r) for r in tb.lqr_radius],
                      "messages": list(tb.lqr_messages)}
    return out


def _run(args: argparse.Namespace) -> int:
    """One-parameter branch of trims (both directions) with its located bifurcations."""
    from ...io import check_output_folder, commit_folder, dumps_strict, write_text_atomic
    from ..parametric.branches import continue_trim
    from ..parametric.figures import plot_branch_diagram, plot_branch_lqr, plot_branch_multipliers

    if args.out:
        check_output_folder(args.out, force=args.force, command="orni continue")
    model = model_from_args(args)
    _check(args, list(model.param_names))
    if args.lqr and model.problem.control is None:
        raise InputError("--lqr: the problem file has no [control] table")
    unit, scale = problem_unit(model.problem, args.param)
    v0 = float(dict(zip(model.param_names, model.p_values, strict=True))[args.param]) / scale
    if args.lower is not None and not args.lower <= v0 <= args.upper:
        raise InputError(f"--min/--max: the problem's {args.param} = {v0:g} {unit} is outside "
                         f"[{args.lower:g}, {args.upper:g}]")
    if args.to is not None and args.to == v0:
        raise InputError(f"--to: equal to the problem's {args.param} = {v0:g} {unit}")
    bounds = None if args.lower is None else (args.lower * scale, args.upper * scale)
    step = args.step * scale if args.step is not None else (
        (bounds[1] - bounds[0]) / 100 if bounds is not None else None)
    start = None
    if args.compiled:  # the branch keeps the start's grid: compiled segment maps throughout
        from ..flight.trim import shooting_from_numerics, trim

        start = trim(model, discretization=shooting_from_numerics(model).with_(compiled=True))
    tb = continue_trim(model, args.param, to=None if args.to is None else args.to * scale,
                       bounds=bounds, step=step, ds_max=None if step is None else 4 * step,
                       max_steps=args.max_steps, switch=args.switch, lqr=args.lqr, start=start,
                       progress=lambda m: progress(f"[orni] {m}", quiet=args.quiet))
    res = result_record(args, "continue", branch_json(tb, unit, scale), model.problem)
    if args.out:
        with commit_folder(args.out, force=args.force, command="orni continue",
                           status=lambda: "failed" if tb.failed else "complete") as tmp:
            write_text_atomic(tmp / "continue.json", dumps_strict(res) + "\n")
            plot_branch_diagram(tb, tmp / _FIGURES[0], unit=unit, scale=scale)
            plot_branch_multipliers(tb, tmp / _FIGURES[1], unit=unit, scale=scale)
            if args.lqr:
                plot_branch_lqr(tb, tmp / _FIGURES[2], unit=unit, scale=scale)
    if args.json:
        emit_json(res)
    else:
        kinds = ", ".join(b.kind for b in tb.bifurcations) or "none"
        lower, upper, folds = branch_extent(tb, scale)
        covered = f"covering {lower:.6g} .. {upper:.6g} {unit}"
        if folds:
            covered += (f" (folds back at {', '.join(f'{v:.6g}' for v in folds)} {unit}; ends "
                        f"at {tb.values[0] / scale:.6g} and {tb.values[-1] / scale:.6g} {unit})")
        print(f"branch in {args.param} ({tb.status}): {len(tb)} points, {covered}; special "
              f"points: {kinds}; {int(np.sum(tb.stable))} stable, "
              f"{int(np.sum(~tb.valid))} outside the validity envelope\n  {tb.message}")
        for b, m in zip(tb.bifurcations, tb.bifurcation_means, strict=True):
            print(f"  {b.kind} at {args.param} = {b.value / scale:.8g} {unit}: mean airspeed "
                  f"{m.get('mean_airspeed', float('nan')):.4g} m/s, |mu| = "
                  + ", ".join(f"{v:.5g}" for v in np.sort(np.abs(b.multipliers))[::-1]))
        if args.out:
            print(f"  written to {Path(args.out)}")
    if tb.failed:
        print(f"orni continue: the branch stopped on a failure: {tb.message}", file=sys.stderr)
        return 1
    return 0


CONTINUE = Command(_setup, _run)
