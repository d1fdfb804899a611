"""``orni boundary``: the curve of a fold (LPC), period doubling (PD) or Neimark–Sacker (NS)
point of the trim in two parameters, a stability boundary of the flight.

Registered in ``pyproject.toml`` under the ``orni.commands`` entry points. Values on the
command line, in the JSON and on the figure's axes are in the problem file's units of the
parameters; the Python API (:func:`.boundary.continue_boundary`) takes SI.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ...cli import Command, add_output_folder, complex_list, emit_json, progress
from ...errors import InputError
from .common import finite_or_none, model_from_args, problem_arguments, problem_unit, result_record

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from ..parametric.boundary import BoundaryCurve

#: :data:`~orni_casadi.ornithopter.parametric.boundary.BOUNDARY_KINDS`, written out so that
#: the command's help does not import the continuation engine (a test checks they agree).
BOUNDARY_KINDS = ("LPC", "PD", "NS")

__all__ = ["BOUNDARY", "boundary_json", "plot_boundary"]

_FIGURE = "boundary.png"


def _setup(p: argparse.ArgumentParser) -> None:
    problem_arguments(p)
    p.add_argument("--bifurcation", required=True, metavar="KIND",
                   help=f"the special point to trace: {', '.join(BOUNDARY_KINDS)}")
    p.add_argument("--params", nargs=2, required=True, metavar=("A", "B"),
                   help="A: the parameter the point is located in from the trim (e.g. "
                        "frequency); B: the second parameter (e.g. delta_e, C_t, x_w)")
    p.add_argument("--a-min", type=float, default=None, dest="a_lower",
                   help="lower end of A (problem-file units)")
    p.add_argument("--a-max", type=float, default=None, dest="a_upper",
                   help="upper end of A (problem-file units)")
    p.add_argument("--min", type=float, default=None, dest="lower",
                   help="lower end of B (problem-file units)")
    p.add_argument("--max", type=float, default=None, dest="upper",
                   help="upper end of B (problem-file units)")
    p.add_argument("--step", type=float, default=None,
                   help="initial arclength step of the curve in B's problem-file unit "
                        "(the arclength also counts the change of the trim state, so B moves "
                        "by less; default 1/50 of the --min/--max range, else 1 %% of B)")
    p.add_argument("--index", type=int, default=0,
                   help="which located point of KIND on the branch in A (default 0, the first)")
    p.add_argument("--max-steps", type=int, default=50,
                   help="steps of the curve in each direction of B (default 50)")
    p.add_argument("--a-max-steps", type=int, default=100,
                   help="steps of the branch in A in each direction (default 100)")
    add_output_folder(p, default=None, help="folder for the JSON result and the figure")


def _pair(flag_lo: str, lo, flag_hi: str, hi) -> None:
    for flag, v in ((flag_lo, lo), (flag_hi, hi)):
        if v is not None and not math.isfinite(v):
            raise InputError(f"{flag}: expected a finite number, got {v!r}")
    if (lo is None) != (hi is None):
        raise InputError(f"{flag_lo}/{flag_hi}: give both ends of the range (or neither)")
    if lo is not None and not lo < hi:
        raise InputError(f"{flag_lo}/{flag_hi}: expected {flag_lo} < {flag_hi}, got "
                         f"{flag_lo} {lo:g} {flag_hi} {hi:g}")


def _check(args: argparse.Namespace, names: list[str]) -> None:
    if args.bifurcation not in BOUNDARY_KINDS:
        raise InputError(f"--bifurcation: unknown kind {args.bifurcation!r}; choose one of "
                         f"{', '.join(BOUNDARY_KINDS)}")
    for nm in args.params:
        if nm not in names:
            raise InputError(f"--params: unknown parameter {nm!r}; the problem's parameters "
                             f"are {', '.join(names)}")
    if args.params[0] == args.params[1]:
        raise InputError(f"--params: expected two different parameters, got "
                         f"{args.params[0]!r} twice")
    _pair("--a-min", args.a_lower, "--a-max", args.a_upper)
    _pair("--min", args.lower, "--max", args.upper)
    if args.step is not None and not (math.isfinite(args.step) and args.step > 0):
        raise InputError(f"--step: expected a positive number, got {args.step!r}")
    if args.index < 0:
        raise InputError(f"--index: expected a non-negative integer, got {args.index}")
    if args.max_steps < 1:
        raise InputError(f"--max-steps: expected a positive integer, got {args.max_steps}")
    if args.a_max_steps < 1:
        raise InputError(f"--a-max-steps: expected a positive integer, got "
                         f"{args.a_max_steps}")


def boundary_json(curve: BoundaryCurve, units: tuple[str, str],
                  scales: tuple[float, float]) -> dict:
    """The JSON result of ``orni boundary`` (values in the problem file's units).

    Parameters
    ----------
    curve : BoundaryCurve
        The curve (:func:`.boundary.continue_boundary`).
    units : (str, str)
        The problem file's units of A and B.
    scales : (float, float)
        Their factors to SI.

    Returns
    -------
    dict
        ``parameters``, ``units``, ``kind``, ``points``, ``start``, ``turns`` (the folds of
        :func:`.boundary.curve_folds`: ``index``, ``parameter``, ``point``, ``values``),
        ``status``, ``message``, ``state_names``, ``state_units``, ``validity_reasons`` (per
        point).
    """
    from ..parametric.boundary import curve_folds

    sa, sb = scales
    points = []
    for i, orb in enumerate(curve.orbits):
        mu = np.asarray(curve.multipliers[i])
        points.append({
            "values": [float(curve.values[i, 0]) / sa, float(curve.values[i, 1]) / sb],
            "converged": bool(orb.converged), "period": float(orb.period),
            "x0": np.asarray(orb.x0).tolist(), "multipliers": complex_list(mu),
            "angle": None if curve.angles is None else finite_or_none(float(curve.angles[i])),
            "spectral_radius": float(np.max(np.abs(mu))),
            "mean_airspeed": float(curve.means["mean_airspeed"][i]),
            "mean_flight_path_angle_deg": float(curve.means["mean_flight_path_angle_deg"][i]),
            "valid": bool(curve.valid[i])})
    b = curve.start
    pb = curve.parameters[1]
    b_value = float(b.orbit.p_values[list(b.orbit.system.param_names).index(pb)])
    start = {"kind": b.kind, "values": [float(b.value) / sa, b_value / sb],
             "index": int(curve.start_index), "period": finite_or_none(float(b.period)),
             "x0": np.asarray(b.orbit.x0).tolist(), "multipliers": complex_list(b.multipliers),
             "angle": None if b.angle is None else float(b.angle)}
    return {"parameters": list(curve.parameters), "units": list(units), "kind": curve.kind,
            "points": points, "start": start,
            "turns": [{"index": f.index, "parameter": f.parameter, "point": f.point,
                       "values": [float(f.values[0]) / sa, float(f.values[1]) / sb]}
                      for f in curve_folds(curve)],
            "status": curve.status, "message": curve.message,
            "state_names": list(curve.model.system.state_names),
            "state_units": list(curve.model.system.state_units),
            "validity_reasons": [list(r) for r in curve.validity_reasons]}


def plot_boundary(curve: BoundaryCurve, path: str | Path | None = None, *,
                  units: tuple[str, str] = ("", ""), scales: tuple[float, float] = (1.0, 1.0),
                  ax: Any = None, fig: Figure | None = None) -> Figure:
    """The curve in the (A, B) plane: solid inside the validity envelope, dashed outside,
    the starting point (located in A) marked, the start trim of the branch it was located on
    (the problem's A and B) a black-edged square, the folds of the curve in a parameter circled
    where :func:`.boundary.curve_folds` locates them (as the JSON and the text do).

    Parameters
    ----------
    curve : BoundaryCurve
        The curve.
    path : str or Path, optional
        Write the figure to this file.
    units : (str, str)
        Units of the axes (the values are divided by ``scales``).
    scales : (float, float)
        Factors from those units to SI.
    ax : matplotlib Axes, optional
        Axes to draw on.
    fig : matplotlib.figure.Figure, optional
        Draw into this empty figure.

    Returns
    -------
    matplotlib.figure.Figure
    """
    from ...plotting.figures import finish_figure, new_axes
    from ..parametric.boundary import curve_folds
    from ..parametric.figures import constant_runs, mark_start

    fig, axes = new_axes(1, ax=ax, fig=fig, figsize=(6.4, 5.0))
    a = axes[0]
    x = curve.values[:, 0] / scales[0]
    y = curve.values[:, 1] / scales[1]
    labelled = set()
    for sl in constant_runs(curve.valid):
        ok = bool(curve.valid[sl.start])
        lab = ("inside the validity envelope" if ok else "outside the validity envelope")
        a.plot(x[sl], y[sl], color="C0", lw=1.8, ls="-" if ok else "--",
               label=None if lab in labelled else lab)
        labelled.add(lab)
    a.plot(x, y, ls="none", marker=".", color="C0", ms=4)
    s = curve.start_index
    a.plot([x[s]], [y[s]], marker="*", color="C3", ms=13, ls="none", zorder=5,
           label=f"start: {curve.kind} located in {curve.parameters[0]}")
    # The trim the one-parameter branch started from (the problem's A and B): the curve
    # is located from there, so a reader sees how far the boundary lies from it.
    tb = curve.trim_branch
    b_name = curve.parameters[1]
    b_start = float(dict(zip(curve.model.param_names, curve.model.p_values,
                             strict=True))[b_name])
    mark_start(a, tb, tb.values[tb.start_index] / scales[0], b_start / scales[1])
    x_mid = 0.5 * (np.min(x) + np.max(x))
    for fold in curve_folds(curve):
        xt, yt = fold.values[0] / scales[0], fold.values[1] / scales[1]
        a.plot([xt], [yt], marker="o", mfc="none", color="C2", ms=8, ls="none",
               label=None if "turn" in labelled else "fold of the curve")
        labelled.add("turn")
        right = xt > x_mid  # label towards the inside of the axes
        a.annotate(f"turn in {fold.parameter}", (xt, yt), textcoords="offset points",
                   xytext=(-10, -12) if right else (8, 6), ha="right" if right else "left",
                   fontsize=8, color="C2")
    na, nb = curve.parameters
    a.set_xlabel(f"{na} [{units[0]}]" if units[0] else na)
    a.set_ylabel(f"{nb} [{units[1]}]" if units[1] else nb)
    a.grid(True, alpha=0.3)
    a.legend(fontsize=8)
    a.set_title(f"{curve.kind} curve of the trim in ({na}, {nb}): {curve.status}")
    return finish_figure(fig, path)


def _run(args: argparse.Namespace) -> int:
    """Two-parameter curve of an LPC, PD or NS point of the trim (a stability boundary)."""
    from ...io import check_output_folder, commit_folder, dumps_strict, write_text_atomic
    from ..parametric.boundary import continue_boundary, curve_folds

    if args.out:
        check_output_folder(args.out, force=args.force, command="orni boundary")
    model = model_from_args(args)
    _check(args, list(model.param_names))
    pa, pb = args.params
    (ua, sa), (ub, sb) = problem_unit(model.problem, pa), problem_unit(model.problem, pb)
    pv = dict(zip(model.param_names, model.p_values, strict=True))
    b0 = float(pv[pb]) / sb
    a0 = float(pv[pa]) / sa
    if args.lower is not None and not args.lower <= b0 <= args.upper:
        raise InputError(f"--min/--max: the problem's {pb} = {b0:g} {ub} is outside "
                         f"[{args.lower:g}, {args.upper:g}]")
    if args.a_lower is not None and not args.a_lower <= a0 <= args.a_upper:
        raise InputError(f"--a-min/--a-max: the problem's {pa} = {a0:g} {ua} is outside "
                         f"[{args.a_lower:g}, {args.a_upper:g}]")
    abox = None if args.a_lower is None else (args.a_lower * sa, args.a_upper * sa)
    bbox = None if args.lower is None else (args.lower * sb, args.upper * sb)
    curve = continue_boundary(model, (pa, pb), kind=args.bifurcation, index=args.index,
                              a_bounds=abox, b_bounds=bbox,
                              step=None if args.step is None else args.step * sb,
                              max_steps=args.max_steps, a_max_steps=args.a_max_steps,
                              progress=lambda m: progress(f"[orni] {m}", quiet=args.quiet))
    res = result_record(args, "boundary", boundary_json(curve, (ua, ub), (sa, sb)), model.problem)
    if args.out:
        with commit_folder(args.out, force=args.force, command="orni boundary",
                           status=lambda: "failed" if curve.failed else "complete") as tmp:
            write_text_atomic(tmp / "boundary.json", dumps_strict(res) + "\n")
            plot_boundary(curve, tmp / _FIGURE, units=(ua, ub), scales=(sa, sb))
    if args.json:
        emit_json(res)
    else:
        v = curve.values
        print(f"{curve.kind} curve in ({pa}, {pb}) ({curve.status}): {len(curve)} points, "
              f"{pa} {v[:, 0].min() / sa:.6g} .. {v[:, 0].max() / sa:.6g} {ua}, "
              f"{pb} {v[:, 1].min() / sb:.6g} .. {v[:, 1].max() / sb:.6g} {ub}; "
              f"{int(np.sum(~curve.valid))} outside the validity envelope\n  {curve.message}")
        print(f"  start: {curve.start.kind} at {pa} = {curve.start.value / sa:.8g} {ua}")
        for fold in curve_folds(curve):
            print(f"  fold of the curve in {fold.parameter} at {pa} = "
                  f"{fold.values[0] / sa:.6g} {ua}, {pb} = {fold.values[1] / sb:.6g} {ub} "
                  f"(between points {fold.index} and {fold.index + 1})")
        if args.out:
            print(f"  written to {Path(args.out)}")
    if curve.failed:
        print(f"orni boundary: the curve stopped on a failure: {curve.message}",
              file=sys.stderr)
        return 1
    return 0


BOUNDARY = Command(_setup, _run)
