"""``orni study``: the design study of a problem, written up as ``study.md``.

Two parts: the frequency branch of the problem's trim
(:func:`.parametric.branches.continue_trim`, 3–8 Hz by default, with the figures of
:mod:`.parametric.figures`) and the stability map of one design plane
(:func:`.parametric.stability_map.stability_map`, on Dask). ``study.md`` states what changes
stability,
which mode crosses the unit circle, at which parameter value, and where the vehicle trims
level; every number in it is computed by this run.

A command of its own, not a section of ``orni analyze``: ``analyze`` reproduces the paper's
trim in seconds on one process, while the study starts a Dask cluster and runs for minutes.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import asdict

import numpy as np

from ...cli import Command, add_output_folder, emit_json, progress
from ...errors import InputError
from ...progress import Progress
from .common import model_from_args, problem_arguments, result_record

__all__ = ["DEFAULT_X", "DEFAULT_Y", "STUDY", "mode_name", "study_text"]

#: The default design plane (problem-file units): see the module docstring of
#: :mod:`.parametric.stability_map` for why the folding parameter (frequency) runs along the lines.
DEFAULT_X = "delta_e=4:12:9"
DEFAULT_Y = "frequency=3.5:7.5:11"
#: What ``orni study`` writes into its folder.
STUDY_OUTPUTS = ("study.md", "study.json", "branch_diagram.png", "branch_multipliers.png",
                 "map.png", "map.json", "table.parquet", "manifest.json")


def mode_name(mu: complex) -> str:
    """The longitudinal mode a Floquet multiplier belongs to, for this vehicle class.

    The pattern of the frozen-flapping airplane (``orni analyze``): a real multiplier above 1
    is the pitch divergence (the split short period of a statically unstable airframe), a
    complex pair the phugoid, a real multiplier inside the unit circle the subsidence.

    Parameters
    ----------
    mu : complex
        The multiplier.

    Returns
    -------
    str
    """
    if abs(mu.imag) > 1e-9 * max(1.0, abs(mu)):
        return "phugoid"
    if mu.real < 0:
        return "oscillatory (negative real)"
    return "pitch divergence" if abs(mu) > 1 else "subsidence"


def _fmt_mu(mu) -> str:
    return ", ".join(f"{m.real:.4g}{m.imag:+.4g}i" if abs(m.imag) > 1e-12 else f"{m.real:.4g}"
                     for m in mu)


def _crossings(v: np.ndarray, g: np.ndarray) -> list[float]:
    """Values of v where g crosses zero (linear interpolation between neighbours)."""
    out = []
    for i in range(len(v) - 1):
        if np.isfinite(g[i]) and np.isfinite(g[i + 1]) and g[i] * g[i + 1] < 0:
            out.append(float(v[i] + g[i] / (g[i] - g[i + 1]) * (v[i + 1] - v[i])))
    return out


def _branch_part(tr, tb) -> tuple[list[str], dict]:
    f0 = float(tr.orbit.p_values[tr.model.param_names.index("frequency")])
    mu0 = np.asarray(tr.floquet.multipliers)
    out = np.abs(mu0) > 1
    names = [mode_name(complex(m)) for m in mu0]
    T = tr.orbit.period
    lines = ["## The trim at the problem's values", "",
             f"At the flapping frequency f = {f0:.5g} Hz (period {T:.5g} s) the trim flies at "
             f"a mean airspeed of {tr.mean_airspeed:.4g} m/s on a mean flight path of "
             f"{tr.mean_flight_path_angle_deg:+.3g}° with {tr.mean_power:.3g} W mean power; "
             f"it is {'inside' if tr.valid else 'outside'} the model's validity envelope.",
             f"Its Floquet multipliers are {_fmt_mu(mu0)} (spectral radius "
             f"{np.max(np.abs(mu0)):.4g}).", ""]
    if out.any():
        for m, nm in zip(mu0[out], np.array(names)[out], strict=True):
            dbl = T * np.log(2) / np.log(abs(m))
            lines.append(f"- Unstable: the {nm}, μ = {_fmt_mu([m])}, doubling time "
                         f"{dbl:.4g} s ({dbl / T:.3g} periods).")
    else:
        lines.append("- Every multiplier is inside the unit circle: the trim is passively "
                     "stable.")
    for m, nm in zip(mu0[~out], np.array(names)[~out], strict=True):
        if nm == "phugoid" and m.imag < 0:
            continue
        lines.append(f"- Stable: the {nm}, |μ| = {abs(m):.4g}.")
    fr = tb.values
    rho = tb.spectral_radius
    gam = tb.means["mean_flight_path_angle_deg"]
    lines += ["", f"## Flapping frequency: the branch from {fr.min():.3g} to {fr.max():.3g} Hz",
              "", f"Pseudo-arclength continuation of this trim in the frequency "
              f"({len(tb)} points, {tb.status}: {tb.message}).", ""]
    info = {"points": len(tb), "status": tb.status, "bifurcations": []}
    for b, bm in zip(tb.bifurcations, tb.bifurcation_means, strict=True):
        mb = np.asarray(b.multipliers)
        j = int(np.argmin(np.abs(mb - (1.0 if b.kind == "LPC" else -1.0))))
        crossing = mode_name(complex(mu0[np.argmax(np.abs(mu0))])) if b.kind == "LPC" and \
            out.any() else mode_name(complex(mb[j]))
        what = {"LPC": "a fold: a real multiplier reaches +1 and the branch turns back",
                "PD": "a period doubling: a real multiplier passes −1",
                "NS": "a Neimark–Sacker point: a complex pair crosses the unit circle",
                "BP": "a branch point"}.get(b.kind, b.kind)
        lines.append(f"- {b.kind} at f = {b.value:.5g} Hz, {what} (multipliers "
                     f"{_fmt_mu(mb)}; the multiplier at the crossing, {_fmt_mu([mb[j]])}, "
                     f"continues the {crossing}); mean airspeed "
                     f"{bm.get('mean_airspeed', np.nan):.3g} m/s, flight path "
                     f"{bm.get('mean_flight_path_angle_deg', np.nan):+.3g}°.")
        info["bifurcations"].append({"kind": b.kind, "frequency": float(b.value),
                                     "crossing_mode": crossing})
    stab = tb.stable
    first_lpc = next((i for i, b in zip(tb.bifurcation_index, tb.bifurcations, strict=True)
                      if b.kind == "LPC"), None)
    side = np.zeros(len(tb), bool)
    start = int(np.argmin(np.abs(fr - f0) + 1e9 * (np.abs(rho - np.max(np.abs(mu0))) > 1e-6)))
    if first_lpc is not None:  # the trim's own side of the branch: up to the first fold
        side[: first_lpc + 1] = True
        if start > first_lpc:
            side = ~side
    else:
        side[:] = True
    lv = _crossings(fr[side], gam[side])
    info.update({"stable_points": int(stab.sum()),
                 "stable_and_valid_points": int((stab & tb.valid).sum()),
                 "level_flight_frequencies": lv,
                 "spectral_radius_range_own_side": [float(rho[side].min()),
                                                   float(rho[side].max())]})
    lines += ["", f"On the trim's own side of the branch the spectral radius runs from "
              f"{rho[side].min():.3g} to {rho[side].max():.3g} "
              f"({int(np.sum(~stab[side]))} of {int(side.sum())} points unstable)"
              + (f"; it flies level at f = {', '.join(f'{v:.4g}' for v in lv)} Hz." if lv
                 else "; it does not cross level flight in this range.")]
    if stab.any():
        sv = stab & tb.valid
        lines.append(f"{int(stab.sum())} points are passively stable (f = "
                     f"{fr[stab].min():.3g} … {fr[stab].max():.3g} Hz, flight path "
                     f"{gam[stab].min():+.3g}° … {gam[stab].max():+.3g}°, mean airspeed "
                     f"{tb.means['mean_airspeed'][stab].min():.3g} … "
                     f"{tb.means['mean_airspeed'][stab].max():.3g} m/s); "
                     + (f"{int(sv.sum())} of them inside the validity envelope."
                        if sv.any() else "none of them is inside the model's validity "
                        "envelope, so frequency alone does not give a passively stable "
                        "flight condition the model can vouch for."))
    else:
        lines.append("No point of the branch is passively stable.")
    lines += ["", "![frequency branch](branch_diagram.png)", "",
              "![multipliers along the branch](branch_multipliers.png)", ""]
    return lines, info


def _map_part(sm, doc: dict) -> tuple[list[str], dict]:
    xu, yu = sm.x_unit, sm.y_unit
    sx, sy = 1 / sm.x_factor, 1 / sm.y_factor
    c = doc["counts"]
    lines = [f"## The design plane {sm.x_name} × {sm.y_name}", "",
             f"{sm.shape[0]} × {sm.shape[1]} trims over {sm.x_name} = {sm.x[0] * sx:.4g} … "
             f"{sm.x[-1] * sx:.4g} {xu} and {sm.y_name} = {sm.y[0] * sy:.4g} … "
             f"{sm.y[-1] * sy:.4g} {yu}, on the sheet of trims connected to the problem's "
             f"own trim ({c['converged']} converged, {c['failed']} without a trim).", ""]
    conv, stab, valid = sm.converged, sm.stable, sm.valid
    unstable_valid = conv & valid & ~stab
    if unstable_valid.any():
        r = sm.spectral_radius[unstable_valid]
        modes = sorted({mode_name(complex(m)) for m in _largest(sm, unstable_valid)})
        lines.append(f"- Inside the validity envelope {int(unstable_valid.sum())} trims are "
                     f"unstable, with spectral radius {r.min():.3g} … {r.max():.3g}; the "
                     f"largest multiplier there is the {' / '.join(modes)}.")
    lines.append(f"- {c['stable']} trims are passively stable, {c['stable_and_valid']} of "
                 "them inside the validity envelope.")
    if stab.any():
        g = sm.flight_path_angle[stab]
        v = sm.airspeed[stab]
        lines.append(f"  The stable trims fly at {v.min():.3g} … {v.max():.3g} m/s on flight "
                     f"paths of {g.min():+.3g}° … {g.max():+.3g}°.")
    info = {"counts": c, "located": [], "level_flight": doc["level_flight"]}
    by_kind: dict[str, list] = {}
    for k, px, py, _along in sm.located:
        by_kind.setdefault(k, []).append((px * sx, py * sy))
    for k, pts in by_kind.items():
        pts = sorted(pts)
        what = {"LPC": "the fold where the pitch-divergence multiplier reaches +1 and the "
                       "sheet of trims ends",
                "PD": "period doubling (a real multiplier at −1)",
                "NS": "a Neimark–Sacker boundary where the complex pair (the "
                      f"{mode_name(1j)}) crosses the unit circle"}[k]
        traced = [np.asarray(b["points"], float) for b in doc["boundaries"]
                  if b["kind"] == k and len(b["points"]) >= 2]
        if traced:
            # The traced curve's extent (problem-file units), not only the located points.
            v = np.vstack(traced)
            span = (f"located on {len(pts)} grid line{'s' if len(pts) > 1 else ''} and "
                    f"traced over {sm.x_name} = {v[:, 0].min():.4g} … {v[:, 0].max():.4g} "
                    f"{xu}, {sm.y_name} = {v[:, 1].min():.5g} … {v[:, 1].max():.5g} {yu}")
        else:
            span = (f"located on {len(pts)} grid lines, from ({sm.x_name}, {sm.y_name}) = "
                    f"({pts[0][0]:.4g} {xu}, {pts[0][1]:.5g} {yu}) to ({pts[-1][0]:.4g} "
                    f"{xu}, {pts[-1][1]:.5g} {yu})")
        lines.append(f"- Boundary: {what}, {span}.")
        info["located"].append({"kind": k, "points": pts})
    if not by_kind:
        lines.append("- No boundary was located in the plane.")
    for b in doc["boundaries"]:
        lines.append(f"- Traced {b['kind']} curve ({len(b['points'])} points): {b['status']}; "
                     f"{b['message']}.")
    lf = np.array(doc["level_flight"]).reshape(-1, 2)
    if len(lf):
        lines.append(f"- Level flight (mean flight-path angle 0) runs through {len(lf)} "
                     f"interpolated grid crossings, {sm.y_name} = {lf[:, 1].min():.4g} … "
                     f"{lf[:, 1].max():.4g} {yu} over {sm.x_name} = {lf[:, 0].min():.4g} … "
                     f"{lf[:, 0].max():.4g} {xu}.")
    else:
        lines.append("- The plane holds no level-flight trim.")
    lines.append("")
    if c["stable_and_valid"] == 0:
        lines.append(f"Within this plane the vehicle is passively stable nowhere inside the "
                     f"model's validity envelope: changing {sm.x_name} and {sm.y_name} moves "
                     "the trim and its level-flight line, but no trim is both stable and "
                     "valid" + (f"; all {c['stable']} stable trims are outside the envelope."
                                if c["stable"] else "."))
    else:
        ok = stab & valid
        lines.append(f"Passively stable and valid trims exist at {sm.x_name} = "
                     f"{sm.x[np.any(ok, 1)].min() * sx:.4g} … {sm.x[np.any(ok, 1)].max() * sx:.4g}"
                     f" {xu}, {sm.y_name} = {sm.y[np.any(ok, 0)].min() * sy:.4g} … "
                     f"{sm.y[np.any(ok, 0)].max() * sy:.4g} {yu}.")
    lines += ["", "![stability map](map.png)", ""]
    return lines, info


def _largest(sm, mask: np.ndarray) -> list[complex]:
    t = sm.sweep.table
    ny = sm.y.size
    out = []
    for i, j in zip(*np.nonzero(mask), strict=True):
        r = t.iloc[i * ny + j]
        out.append(complex(r["mu1_re"], r["mu1_im"]))
    return out


def study_text(problem_name: str, branch_lines: list[str], map_lines: list[str],
               timings: dict) -> str:
    """``study.md`` from its computed parts.

    Parameters
    ----------
    problem_name : str
        The problem's name.
    branch_lines, map_lines : list of str
        The two sections (Markdown lines).
    timings : dict
        Seconds per part.

    Returns
    -------
    str
    """
    head = [f"# Design study: {problem_name}", "",
            "What changes the passive stability of this ornithopter, which mode crosses the "
            "unit circle, where, and where it trims level. Every number below was computed "
            "by this run (`orni study`).", ""]
    tail = ["## Run", "", ", ".join(f"{k} {v:.1f} s" for k, v in timings.items()), ""]
    return "\n".join(head + branch_lines + map_lines + tail)


def _setup(p: argparse.ArgumentParser) -> None:
    problem_arguments(p)
    add_output_folder(p, required=True, help="output folder (study.md, figures, JSON)")
    p.add_argument("--x", default=DEFAULT_X, metavar="NAME=START:STOP:COUNT",
                   help=f"horizontal axis of the design plane (default {DEFAULT_X})")
    p.add_argument("--y", default=DEFAULT_Y, metavar="NAME=START:STOP:COUNT",
                   help=f"vertical axis of the design plane (default {DEFAULT_Y})")
    p.add_argument("--min", type=float, default=3.0, dest="fmin",
                   help="lower end of the frequency branch [Hz] (default 3)")
    p.add_argument("--max", type=float, default=8.0, dest="fmax",
                   help="upper end of the frequency branch [Hz] (default 8)")
    p.add_argument("--max-locations", type=int, default=8, metavar="N",
                   help="most one-parameter continuations that locate boundary points of "
                        "the map (default 8, spread over the boundary)")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, default=None,
                       help="worker processes of the local Dask cluster (default: CPUs)")
    where.add_argument("--scheduler", default=None, metavar="ADDRESS",
                       help="an existing Dask scheduler, e.g. tcp://scheduler:8786")


def _run(args: argparse.Namespace) -> int:
    """Design study: the frequency branch, a design-plane stability map, study.md."""
    from ...io import check_output_folder, commit_folder, write_json_atomic, write_text_atomic
    from ..flight.trim import trim
    from ..parametric.branches import continue_trim
    from ..parametric.figures import (
        plot_branch_diagram,
        plot_branch_multipliers,
        plot_stability_map,
    )
    from ..parametric.stability_map import map_json, stability_map
    from .continuation import branch_json
    from .flags import check_flag
    from .map import axis_flag

    started = time.perf_counter()
    check_flag(args.workers, "--workers", lo=1, hi=1024, integer=True)
    check_flag(args.max_locations, "--max-locations", lo=0, hi=100_000, integer=True)
    for flag, v in (("--min", args.fmin), ("--max", args.fmax)):
        check_flag(v, flag, lo=0.0, lo_open=True, unit="Hz")
    if not args.fmin < args.fmax:
        raise InputError(f"--min/--max: expected --min < --max, got {args.fmin:g}, "
                         f"{args.fmax:g}")
    check_output_folder(args.out, force=args.force, command="orni study", owned=STUDY_OUTPUTS)
    model = model_from_args(args)
    x = axis_flag(model.problem, args.x, "--x")
    y = axis_flag(model.problem, args.y, "--y")
    if x[0] == y[0]:
        raise InputError(f"--x/--y: the same parameter {x[0]!r} on both axes")
    f0 = float(model.problem.kinematics.frequency)
    if not args.fmin <= f0 <= args.fmax:
        raise InputError(f"--min/--max: the problem's frequency {f0:g} Hz is outside "
                         f"[{args.fmin:g}, {args.fmax:g}]")
    say = (lambda m: None) if args.quiet else (lambda m: progress(f"[orni] {m}"))
    tr = trim(model)
    if not tr.converged:
        print(f"orni study: the problem's trim failed: {tr.orbit.message}", file=sys.stderr)
        return 1
    t = time.perf_counter()
    step = (args.fmax - args.fmin) / 100
    tb = continue_trim(model, "frequency", bounds=(args.fmin, args.fmax), step=step,
                       ds_max=4 * step, max_steps=400, start=tr, progress=say)
    t_branch = time.perf_counter() - t
    t = time.perf_counter()
    sm = stability_map(args.problem, x, y, workers=args.workers, scheduler=args.scheduler,
                       progress=None if args.quiet else Progress(say, bars=True),
                       max_locations=args.max_locations)
    t_map = time.perf_counter() - t
    doc = map_json(sm)
    b_lines, b_info = _branch_part(tr, tb)
    m_lines, m_info = _map_part(sm, doc)
    timings = {"frequency branch": t_branch, "map": t_map,
               "total": time.perf_counter() - started}
    text = study_text(model.problem.name, b_lines, m_lines, timings)
    res = result_record(args, "study", {"branch": b_info, "map": m_info, "timings": timings},
                  model.problem)
    status = "complete" if (sm.sweep.complete and not tb.failed) else "incomplete"
    with commit_folder(args.out, force=args.force, command="orni study", owned=STUDY_OUTPUTS,
                       status=lambda: status) as tmp:
        plot_branch_diagram(tb, tmp / "branch_diagram.png", unit="Hz")
        plot_branch_multipliers(tb, tmp / "branch_multipliers.png", unit="Hz")
        plot_stability_map(sm, tmp / "map.png")
        sm.sweep.table.to_parquet(tmp / "table.parquet", index=False)
        write_json_atomic(tmp / "map.json", {**doc, "settings": {
            "numerics": asdict(model.problem.numerics)}})
        write_json_atomic(tmp / "study.json", {**res, "branch_json": branch_json(tb, "Hz",
                                                                                 1.0)})
        write_text_atomic(tmp / "study.md", text)
    if args.json:
        emit_json(res)
    else:
        progress(f"[orni] study written to {args.out}/study.md ({timings['total']:.0f} s)",
                 quiet=args.quiet)
    return 0 if status == "complete" else 1


STUDY = Command(_setup, _run)
