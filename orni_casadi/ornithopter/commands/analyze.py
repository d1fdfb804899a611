"""``orni analyze``: the paper's whole analysis — trim, Floquet modes, free flight, the
frozen airframe, figures and report — into one output folder.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from ...cli import Command, add_output_folder, emit_json, progress
from ...errors import InputError
from .common import (
    headline_problem,
    model_from_args,
    problem_arguments,
    result_record,
    trim_arguments,
    trim_from_args,
    trim_json,
)
from .flags import check_flags, check_free_flight_length
from .sting import plot_sting, sting_both

__all__ = ["ANALYZE"]


def _analyze_setup(p: argparse.ArgumentParser) -> None:
    problem_arguments(p)
    trim_arguments(p)
    add_output_folder(p, default="results", help="output folder (default: results/)")
    p.add_argument("--duration", type=float, default=4.0,
                   help="free-flight simulation length [s] (default 4)")
    p.add_argument("--format", choices=["png", "pdf"], default="png", help="figure format")


def _analyze_run(args: argparse.Namespace) -> int:
    """The paper's whole analysis: trim, Floquet modes, free flight, figures and report."""
    from ...io import check_output_folder, commit_folder, write_json_atomic, write_text_atomic
    from ..flight.report import trim_report
    from ..model.params import load_problem

    started = time.perf_counter()
    check_flags(args, ["segments", "duration"])
    out = check_output_folder(args.out, force=args.force, command="orni analyze")
    problem = load_problem(args.problem)
    check_free_flight_length(args.duration, problem.kinematics.frequency,
                             args.segments or problem.numerics.shooting_segments)
    state = {"status": "complete"}

    def failure_record(folder: Path, exc: Exception) -> None:
        msg = str(exc)
        write_text_atomic(folder / "report.md", f"# orni analyze: failed\n\nProblem file "
                          f"`{args.problem}`.\n\nThe analysis stopped with an error: {msg}\n")
        write_json_atomic(folder / "results.json", result_record(
            args, "analyze", {"converged": False, "message": msg, "error": msg,
                              "report": "report.md"}, problem))

    with commit_folder(out, force=args.force, command="orni analyze", on_error=failure_record,
                       status=lambda: state["status"]) as tmp:
        model = model_from_args(args, problem)
        t_model = time.perf_counter() - started
        tr = trim_from_args(model, args)
        t_trim = time.perf_counter() - started - t_model
        bad = headline_problem(tr) if tr.converged else tr.orbit.message
        if bad:
            state["status"] = "failed"
            write_text_atomic(tmp / "report.md", trim_report(tr))
            summary = trim_json(tr, "shooting")
            summary.update(converged=False, message=bad, report="report.md")
            summary = result_record(args, "analyze", summary, problem)
            write_json_atomic(tmp / "results.json", summary)
            failed = True
        else:
            summary = _analyze_outputs(args, tr, tmp, out, started, t_model, t_trim)
            failed = False
    if failed:
        print(f"orni analyze: trim failed: {bad}; the failed run's report and results.json "
              f"(converged: false) are in {out}/", file=sys.stderr)
        if args.json:
            emit_json(summary)
        return 1
    progress(f"[orni] done in {time.perf_counter() - started:.1f} s: {out}/report.md",
             quiet=args.quiet)
    if args.json:
        emit_json(summary)
    else:
        print((out / "report.md").read_text(encoding="utf-8").rstrip("\n"))
    return 0


def _analyze_outputs(args: argparse.Namespace, tr, tmp: Path, out: Path, started: float,
                     t_model: float, t_trim: float) -> dict:
    """Floquet checks, free flight, figures, report and results.json of a converged trim,
    written into the folder ``tmp`` (committed as ``out``)."""
    from ...io import write_json_atomic, write_text_atomic
    from ...orbits import PeriodicOrbit
    from ...plotting import plot_convergence, plot_multipliers, plot_orbit
    from ...stability import check_jacobian, check_segment_sensitivity, liouville_check
    from ..design.identify import identifiability, monodromy_distance, targets_of
    from ..flight.airframe import compare_airframe
    from ..flight.envelope import plot_strip_alpha
    from ..flight.figures import plot_error_dynamics, plot_free_flight
    from ..flight.report import trim_report
    from ..flight.trim import PAPER, free_flight, pitch_departure

    model = tr.model
    ext = args.format
    figures: dict[str, str] = {}
    progress("[orni] Floquet analysis and self-checks", quiet=args.quiet)
    orb, fl = tr.orbit, tr.floquet
    checks = {
        "Liouville |ln det M − ∫ tr ∂f/∂x dt|": liouville_check(orb).error,
        "AD vs finite differences, ∂f/∂x (max rel.)":
            check_jacobian(model.system, orb.x0, t=orb.t0).max_rel_error,
        "AD vs finite differences, Φ_0 (max rel.)": check_segment_sensitivity(orb, 0)
        .max_rel_error,
        "explicit product vs periodic Schur multipliers (max rel.)": float(np.max(
            np.abs(fl.product_multipliers - fl.multipliers) / np.abs(fl.multipliers))),
    }
    progress(f"[orni] free flight for {args.duration:g} s from the perturbed trim",
             quiet=args.quiet)
    ff = free_flight(tr, duration=args.duration)
    progress(f"[orni] figures into {out}/", quiet=args.quiet)
    nz = model.normalization()
    figures[f"fig5_convergence.{ext}"] = "Newton convergence (Fig. 5)"
    plot_convergence(orb, tmp / f"fig5_convergence.{ext}")
    figures[f"fig6_limit_cycle.{ext}"] = "limit cycle over three periods (Fig. 6)"
    plot_orbit(orb, tmp / f"fig6_limit_cycle.{ext}", periods=3,
               scale=[1.0, 1.0, 1.0, 180 / np.pi], units=["m/s", "m/s", "rad/s", "deg"],
               states=range(4))
    figures[f"fig7_free_flight.{ext}"] = "free flight from the perturbed trim (Fig. 7)"
    plot_free_flight(ff, tmp / f"fig7_free_flight.{ext}")
    figures[f"fig8_error_dynamics.{ext}"] = "error dynamics, normalised coordinates (Fig. 8)"
    unstable = [m for m in fl.modes_table if m.kind == "real-unstable"]
    plot_error_dynamics(ff, tmp / f"fig8_error_dynamics.{ext}", t0=nz.t0,
                        exponent=unstable[0].exponent.real if unstable else None)
    figures[f"multipliers.{ext}"] = "Floquet multipliers and the unit circle"
    plot_multipliers(fl, tmp / f"multipliers.{ext}", reference=PAPER["multipliers"],
                     reference_label="paper, Eq. 37")
    # On the sting at the trim's mean airspeed and mean body angle of attack.
    _, fp = orb.sample(model.flight_path, 8)
    alpha = float(np.mean(fp[:-1, 3]))
    runs = sting_both(model, tr.mean_airspeed, 200, args.quiet, alpha)
    sting = runs[model.aero_model]
    figures[f"fig2_sting.{ext}"] = (f"sting run at the trim's mean airspeed and body angle of "
                                    f"attack ({np.degrees(alpha):.1f} deg), "
                                    + " vs ".join(runs) + " (Fig. 2)")
    plot_sting(runs, tmp / f"fig2_sting.{ext}")
    figures[f"strip_alpha.{ext}"] = ("strip angles of attack over the cycle, outside the "
                                     "attached-flow limit greyed (validity envelope)")
    plot_strip_alpha(model, orb, tr.envelope, tmp / f"strip_alpha.{ext}")
    progress("[orni] frozen-flapping airplane: static margin and eigenvalues", quiet=args.quiet)
    airframe = compare_airframe(model, orb)
    ident = None
    if model.problem.calibration is not None and isinstance(orb, PeriodicOrbit):
        progress("[orni] calibration: the paper's targets and their exact sensitivities at the "
                 "file's values (identifiability)", quiet=args.quiet)
        ident = identifiability(model, tr, model.problem.calibration.free,
                                targets=targets_of(model.problem.calibration))
    departure = pitch_departure(ff)
    others = _other_static_margins(model, tr, args.quiet)
    timings = {"model build": t_model, "trim (incl. building the sensitivities)": t_trim,
               "whole analysis": time.perf_counter() - started}
    report = trim_report(tr, ff=ff, figures=figures, checks=checks, timings=timings,
                         airframe=airframe, identification=ident, departure=departure)
    if others:
        report += "\n".join(
            ["", "## Static margin with the other aerodynamic model", "",
             "Same airframe, flapping frozen, same mean speed and attitude:", ""]
            + [f"- {k}: static margin {100 * v['static_margin']:+.1f} % of the mean chord, "
               f"neutral point {100 * v['neutral_point_ahead_of_cg_m']:+.1f} cm ahead of the CG"
               for k, v in others.items()] + [""])
    quasi = _quasi_steady_comparison(args, tr, t_trim) if model.unsteady else None
    if quasi is not None:
        report += "\n".join(quasi["lines"]) + "\n"
    lateral = _lateral_modes(args, tr)
    if lateral is not None:
        report += "\n".join(lateral["lines"]) + "\n"
    write_text_atomic(tmp / "report.md", report)
    summary = trim_json(tr, "shooting")
    if quasi is not None:
        summary["quasi_steady_comparison"] = quasi["results"]
    if lateral is not None:
        summary["lateral"] = lateral["results"]
    summary.update(monodromy=orb.monodromy.tolist(), checks=checks,
                   normalization={"l0": nz.l0, "V0": nz.V0, "t0": nz.t0, "omega0": nz.omega0},
                   sting={"speed": sting.speed, "angle_of_attack": sting.angle_of_attack,
                          "mean_lift": sting.mean_lift, "mean_thrust": sting.mean_thrust},
                   figures=sorted(figures), report="report.md", timings=timings)
    summary.update(airframe.results())
    summary["tail_alpha_deg"] = tr.envelope.tail_alpha_deg()
    dists = [monodromy_distance(orb.monodromy_at(j)[:4, :4]) for j in range(orb.segments)]
    summary["paper_monodromy_node"] = int(np.argmin(dists))
    summary["paper_monodromy_distance"] = float(min(dists))
    summary["pitch_departure"] = departure
    if ident is not None:
        summary["calibration"] = ident.results()
    summary["static_margin_by_aero_model"] = {
        model.aero_model: {"static_margin": summary["static_margin"],
                           "neutral_point_ahead_of_cg_m": summary["neutral_point_ahead_of_cg_m"]},
        **others}
    summary = result_record(args, "analyze", summary, model.problem)
    write_json_atomic(tmp / "results.json", summary)
    return summary


def _lateral_modes(args: argparse.Namespace, tr) -> dict | None:
    """The lateral Floquet modes beside the longitudinal ones, when the problem has the
    ``[lateral]`` and ``[fin]`` tables (Wang's strips): the six-degree-of-freedom vehicle's
    symmetric orbit through this trim, its lateral block's modes named by their eigenvectors
    and the frozen airplane's. Report lines and results; None without a fin (or when the
    symmetric orbit does not converge, with a message)."""
    problem = tr.model.problem
    if problem.lateral is None or problem.aero.model != "wang":
        return None
    from ..flight.turn import lateral_stability, symmetric_trim
    from ..model.vehicle6 import Ornithopter6

    progress("[orni] lateral modes: the six-degree-of-freedom vehicle in symmetric flight",
             quiet=args.quiet)
    start = time.perf_counter()
    model6 = Ornithopter6(problem)
    sym = symmetric_trim(model6, tr)
    if not sym.converged:
        progress(f"[orni] the symmetric six-degree-of-freedom orbit did not converge "
                 f"({sym.message}); no lateral modes", quiet=args.quiet)
        return None
    stab = lateral_stability(model6, sym)
    elapsed = time.perf_counter() - start
    lon = sorted(tr.floquet.multipliers, key=abs, reverse=True)
    lines = ["", "## Lateral stability (six-degree-of-freedom model)", "",
             "The same trim flown by the six-degree-of-freedom vehicle of the `[lateral]` and "
             "`[fin]` tables (both wings from their own velocities, the fin and rudder): in "
             "symmetric flight its monodromy decouples into the longitudinal block above and "
             f"a lateral block in (V, P, R, Phi); largest coupling entry {stab.coupling:.1e}. "
             "The lateral modes are named by their eigenvectors, beside the frozen-flapping "
             "airplane's:", "", "```", stab.table(), "```", "",
             "Longitudinal multipliers (above): "
             + ", ".join(f"{abs(m):.4g}" for m in lon) + " in modulus; lateral: "
             + ", ".join(f"{m.name} {abs(m.multiplier):.4g}" for m in stab.modes)
             + f". ({elapsed:.1f} s)", ""]

    def mode(m) -> dict:
        return {"name": m.name, "multiplier": [m.multiplier.real, m.multiplier.imag],
                "modulus": abs(m.multiplier),
                "exponent_per_s": [m.exponent.real, m.exponent.imag]}

    results = {"modes": [mode(m) for m in stab.modes],
               "frozen_airplane": [mode(m) for m in stab.frozen],
               "coupling": stab.coupling, "period": stab.period,
               "stable": bool(all(abs(m.multiplier) < 1 for m in stab.modes)),
               "time_s": elapsed}
    return {"lines": lines, "results": results}


def _quasi_steady_comparison(args: argparse.Namespace, tr, t_trim: float) -> dict | None:
    """The unsteady model's trim beside the same problem's quasi-steady trim (Wang's model):
    report lines and results; None (with a message) when the quasi-steady trim fails."""
    from ..flight.report import comparison_lines, cycle_amplitudes
    from ..flight.trim import model_with_aero, trim

    progress("[orni] the same problem with quasi-steady aerodynamics, for comparison",
             quiet=args.quiet)
    qs_model = model_with_aero(tr.model, "wang")
    start = time.perf_counter()
    qs = trim(qs_model, guess=tr.orbit.x0[:4])
    t_qs = time.perf_counter() - start
    if not qs.converged:
        progress(f"[orni] quasi-steady trim failed ({qs.orbit.message}); no comparison",
                 quiet=args.quiet)
        return None
    label = "wake lag" + (" + dynamic stall" if tr.model.dynamic_stall else "")
    trims = {"quasi-steady (wang)": qs, f"unsteady ({label})": tr}
    lines = ["", "## Unsteady against quasi-steady aerodynamics", "",
             "The same problem with `[aero].model = \"wang\"` (the quasi-steady default), "
             "trimmed from this trim's state. Amplitudes are half the peak-to-peak swing "
             "over the cycle; lift and thrust are the total aerodynamic loads in the wind "
             "axes of the CG's velocity, power the actuators'.", ""]
    lines += comparison_lines(trims, {k: v for k, v in zip(trims, (t_qs, t_trim),
                                                           strict=True)})
    a_qs, a_un = cycle_amplitudes(qs), cycle_amplitudes(tr)
    ratios = {q: a_un[f"{q}_amplitude"] / a_qs[f"{q}_amplitude"]
              for q in ("lift", "thrust", "power")}
    lines += ["", "Unsteady over quasi-steady amplitude: " + ", ".join(
        f"{q} {r:.2f}" for q, r in ratios.items()) + ".", ""]
    results = {"quasi_steady": {"mean_airspeed": qs.mean_airspeed,
                                "mean_flight_path_angle_deg": qs.mean_flight_path_angle_deg,
                                "multipliers": [[z.real, z.imag] for z in
                                                qs.floquet.multipliers.tolist()],
                                **a_qs, "trim_time_s": t_qs},
               "unsteady": {**a_un, "trim_time_s": t_trim}, "amplitude_ratios": ratios}
    return {"lines": lines, "results": results}


def _other_static_margins(model, tr, quiet: bool) -> dict:
    """Static margin of the same airframe with the other aerodynamic model (when the problem
    file gives its keys), at the trim's mean speed and attitude."""
    from ..flight.airframe import static_stability
    from ..flight.trim import model_with_aero

    other = "wang" if model.aero_model == "delaurier" else "delaurier"
    try:
        om = model_with_aero(model, other)
    except InputError as exc:
        progress(f"[orni] static margin: {model.aero_model} only ({exc})", quiet=quiet)
        return {}
    _, fp = tr.orbit.sample(model.flight_path, 8)
    vals = dict(zip(model.param_names, tr.orbit.p_values, strict=True))
    pv = om.params(**{n: v for n, v in vals.items() if n in om.param_names})
    st = static_stability(om, tr.mean_airspeed, float(np.mean(fp[:-1, 3])), pv)
    return {other: {"static_margin": st.static_margin,
                    "neutral_point_ahead_of_cg_m": st.neutral_point_ahead_of_cg}}


ANALYZE = Command(_analyze_setup, _analyze_run)
