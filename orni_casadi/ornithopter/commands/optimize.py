"""``orni optimize`` (optimal kinematics) and ``orni calibrate`` (``orni.commands`` entry points).

``orni optimize PROBLEM.toml --objective power --out DIR`` minimises the mean mechanical power
in level flight at the default trim's speed and writes ``DIR/<name>_optimal.toml`` (same
layout, changed values tagged ``calibrated`` with a comment saying they are optimised),
``DIR/kinematics_power.png`` (φ, η at the tip and the power over a cycle, default against
optimal) and ``DIR/optimize.json``. ``orni calibrate PROBLEM.toml --out DIR`` fits the
unreported parameters to the paper's multipliers (one start; ``scripts/`` has the multistart)
and writes ``DIR/<name>_calibrated.toml`` and ``DIR/calibrate.json``.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

from ...cli import Command, add_output_folder, complex_list, emit_json, progress
from ...errors import InputError, SolverError
from ..model.units import unit_factor
from .common import solver_interrupts, stdout_to_stderr

__all__ = ["CALIBRATE", "OPTIMIZE"]


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("problem", help="problem file (TOML), e.g. problems/dietl_garcia_2008.toml")
    add_output_folder(p, default="results", help="output folder (default: results/)")
    p.add_argument("--free", default=None,
                   help="comma-separated decision parameters (default: the command's set, "
                        "or `free` of the --bounds file)")
    p.add_argument("--bounds", default=None,
                   help="TOML file with [optimize] free = [...] and [optimize.bounds] "
                        "name = { lower, upper, unit } (default: the documented bounds)")
    p.add_argument("--elements", type=int, default=None, help="collocation elements")
    p.add_argument("--max-iter", type=int, default=None,
                   help="IPOPT iteration cap (default: the command's, 200 or 500)")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument("--quiet", action="store_true", help="no progress messages on stderr")


def _spec(args: argparse.Namespace, default: tuple[str, ...], problem):
    from ..model.params import read_problem_text
    from ..model.problem_file import load_optimize_spec

    if args.bounds:
        read_problem_text(args.bounds)  # a regular UTF-8 file of sane size, else a clear error
    spec = load_optimize_spec(args.bounds, problem) if args.bounds else None
    if args.free:
        free = tuple(s.strip() for s in args.free.split(",") if s.strip())
    elif spec is not None and spec.free:
        free = spec.free
    else:
        free = default
    return free, (dict(spec.bounds) if spec else None)


def _model(args: argparse.Namespace):
    from ..model.params import load_problem
    from ..model.vehicle import Ornithopter

    problem = load_problem(args.problem)
    return Ornithopter(problem)


def _out_dir(args: argparse.Namespace, command: str) -> Path:
    from ...io import check_output_folder

    return check_output_folder(args.out, force=args.force, command=command)


def _ipopt_options(args: argparse.Namespace, base: dict | None = None) -> dict:
    """IPOPT options of the flags: the iteration cap, and progress unless ``--quiet``."""
    ip = dict(base or {})
    if args.max_iter is not None:
        ip["max_iter"] = int(args.max_iter)
    if not args.quiet:
        ip["print_level"] = 5
        ip["print_frequency_iter"] = 1
    return ip


def _check(args: argparse.Namespace, names: list[str]) -> None:
    from .flags import check_flags

    check_flags(args, ["elements", "max_iter", *names])


def _display(name: str, value: float, problem) -> tuple[float, str]:
    """A parameter value (SI) in its problem file's unit, through the shared unit table."""
    q = problem.quantities.get(name)
    if q is None:
        return float(value), ""
    return float(value) / unit_factor(q.unit), "" if q.unit == "1" else q.unit


def _values_json(values: dict, problem) -> dict:
    out = {}
    for k, v in values.items():
        val, unit = _display(k, v, problem)
        out[k] = {"value": val, "unit": unit, "si": float(v)}
    return out


def _check_start_inside(model, free, bounds) -> None:
    """Refuse an optimisation whose bounds exclude the default trim it is compared with."""
    from ..design.nlp import DEFAULT_BOUNDS

    merged = {**DEFAULT_BOUNDS, **(bounds or {})}
    values = dict(zip(model.param_names, model.p_values, strict=True))
    for name in free:
        if name not in merged or name not in values:
            continue  # the NLP names the missing bounds or the unknown parameter itself
        lo, hi = merged[name]
        if not lo <= values[name] <= hi:
            v, unit = _display(name, values[name], model.problem)
            a, _ = _display(name, lo, model.problem)
            b, _ = _display(name, hi, model.problem)
            raise InputError(f"--free {name}: the default trim's {name} = {v:.6g} {unit} lies "
                             f"outside the optimisation's bounds [{a:.6g}, {b:.6g}] {unit}; "
                             "the optimum would start elsewhere and not compare with the "
                             "default trim (widen the bounds with --bounds FILE)")


def _baseline(model, tr0, tr1) -> dict:
    """Whether the default trim flies as the optimum does (speed, flight path), and what a
    difference in climb is worth in power (m g V sin γ)."""
    g = model.problem.environment.g
    m = model.problem.vehicle.mass
    d_gamma = tr0.mean_flight_path_angle_deg - tr1.mean_flight_path_angle_deg
    d_speed = tr0.mean_airspeed - tr1.mean_airspeed
    def climb(tr) -> float:
        return tr.mean_airspeed * math.sin(math.radians(tr.mean_flight_path_angle_deg))

    climb_power = m * g * (climb(tr0) - climb(tr1))
    like = abs(d_gamma) <= 0.05 and abs(d_speed) <= 1e-3 * max(tr1.mean_airspeed, 1.0)
    note = ("" if like else
            f"the default trim flies at {tr0.mean_airspeed:.4g} m/s, gamma "
            f"{tr0.mean_flight_path_angle_deg:+.2f} deg, the optimum at "
            f"{tr1.mean_airspeed:.4g} m/s, gamma {tr1.mean_flight_path_angle_deg:+.2f} deg: "
            f"the power difference includes {climb_power:+.3g} W of climb (m g V sin gamma)")
    return {"like_for_like": bool(like), "speed_difference": float(d_speed),
            "flight_path_angle_difference_deg": float(d_gamma),
            "climb_power_difference": float(climb_power), "note": note}


def _flight_label(what: str, tr) -> str:
    return (f"{what} ({tr.mean_airspeed:.3g} m/s, gamma "
            f"{tr.mean_flight_path_angle_deg + 0.0:+.1f} deg)")


def _trim_summary(tr) -> dict:
    return {"converged": tr.converged, "iterations": tr.orbit.iterations,
            "period": tr.orbit.period, "x0": tr.orbit.x0.tolist(),
            "multipliers": complex_list(tr.floquet.multipliers) if tr.floquet else None,
            "spectral_radius": tr.floquet.spectral_radius if tr.floquet else None,
            "mean_flight_path_angle_deg": tr.mean_flight_path_angle_deg,
            "mean_airspeed": tr.mean_airspeed, "mean_power": tr.mean_power,
            "mean_positive_power": tr.mean_positive_power}


def _header(tr, what: str) -> list[str]:
    mu = tr.floquet.multipliers
    mults = ", ".join(f"{m.real:.5g}" + (f"{m.imag:+.5g}i" if abs(m.imag) > 1e-12 else "")
                      for m in mu)
    gamma = round(tr.mean_flight_path_angle_deg, 3) + 0.0  # no "-0.000"
    return [what,
            f"mean airspeed {tr.mean_airspeed:.4g} m/s, mean flight-path angle {gamma:+.3f} deg,",
            f"mean power {tr.mean_power:.3g} W (positive part {tr.mean_positive_power:.3g} W),",
            f"Floquet multipliers {mults}"]


# ----------------------------------------------------------------------------- optimize
def _optimize_setup(p: argparse.ArgumentParser) -> None:
    _common(p)
    p.add_argument("--objective", choices=["power", "positive_power", "total_power"],
                   default="power", help="power = positive_power: mean of max(P, 0) (no "
                   "energy recovery); total_power: mean of P (default: power)")
    p.add_argument("--speed", default=None,
                   help="mean airspeed [m/s], or 'free' (default: the default trim's speed)")
    p.add_argument("--gamma", type=float, default=0.0,
                   help="mean flight-path angle [deg] (default 0: level flight)")
    p.add_argument("--max-spectral-radius", type=float, default=None,
                   help="bound on every Floquet multiplier's modulus (exact smooth conditions)")
    p.add_argument("--smoothing", type=float, default=0.05,
                   help="softplus width of max(P, 0) [W] (default 0.05)")


def _optimize_run(args: argparse.Namespace) -> int:
    """Optimal kinematics: least mean mechanical power in level flight (IPOPT)."""
    from ...io import commit_folder, safe_name, with_provenance, write_json_atomic
    from ..design.tasks import KINEMATICS_FREE, optimal_kinematics
    from ..flight.figures import plot_kinematics_power
    from ..flight.trim import trim
    from ..model.problem_file import write_problem_file
    from .flags import check_flag

    started = time.perf_counter()
    _check(args, ["gamma", "max_spectral_radius", "smoothing"])
    speed: float | str | None = None
    if args.speed is not None:
        if args.speed == "free":
            speed = "free"
        else:
            try:
                speed = float(args.speed)
            except ValueError as exc:
                raise InputError(f"--speed: expected a number or 'free', got {args.speed!r}"
                                 ) from exc
            check_flag(speed, "--speed", lo=0.0, hi=100.0, unit="m/s", lo_open=True,
                       why="the quasi-steady aerodynamics are a low-speed model")
    out = _out_dir(args, "orni optimize")
    model = _model(args)
    free, bounds = _spec(args, KINEMATICS_FREE, model.problem)
    progress(f"[orni] default trim of {model.problem.name}", quiet=args.quiet)
    tr0 = trim(model)
    if not tr0.converged:
        print(f"orni optimize: default trim failed: {tr0.orbit.message}", file=sys.stderr)
        return 1
    _check_start_inside(model, free, bounds)
    progress(f"[orni] optimising {', '.join(free)} for {args.objective} (IPOPT; its "
             "iteration log follows)", quiet=args.quiet)
    kw = {} if args.elements is None else {"elements": args.elements}
    settings = {"objective": args.objective, "free": list(free), "speed": args.speed,
                "gamma": args.gamma, "max_spectral_radius": args.max_spectral_radius,
                "smoothing": args.smoothing, "elements": args.elements,
                "max_iter": args.max_iter, "bounds": args.bounds}
    res: dict = {"problem": str(args.problem), "objective": args.objective,
                 "free": list(free), "default_trim": _trim_summary(tr0)}
    try:
        with solver_interrupts(), stdout_to_stderr(not args.quiet):
            opt = optimal_kinematics(model, objective=args.objective, free=free, bounds=bounds,
                                     speed=speed, gamma_deg=args.gamma,
                                     max_spectral_radius=args.max_spectral_radius,
                                     power_smoothing=args.smoothing, guess=tr0.orbit.x0,
                                     ipopt_options=_ipopt_options(args), **kw)
    except SolverError as exc:
        opt, why = None, f"{exc} (raise --max-iter, or relax the constraints)"
    else:
        progress(f"[orni] IPOPT {opt.status} in {opt.iterations} iterations "
                 f"({opt.solve_time:.1f} s); checking by shooting", quiet=args.quiet)
        res.update(status=opt.status, success=opt.success, ipopt_iterations=opt.iterations,
                   solve_time=opt.solve_time)
        why = None if opt.success else f"IPOPT did not solve the problem ({opt.status})"
    tr1 = opt.verify() if why is None else None
    if why is None and not tr1.converged:
        why = f"the shooting check of the optimum failed: {tr1.orbit.message}"
    if why is not None:
        res.update(success=False, message=why)
        res = with_provenance(res, command="orni optimize", problem=args.problem,
                              settings=settings)
        with commit_folder(out, force=args.force, command="orni optimize",
                           status=lambda: "failed") as tmp:
            write_json_atomic(tmp / "optimize.json", res)
        print(f"orni optimize: {why}; record in {out / 'optimize.json'}", file=sys.stderr)
        if args.json:
            emit_json(res)
        return 1
    name = f"{safe_name(model.problem.name)}_optimal"
    note = f"optimized: orni optimize --objective {args.objective}"
    head = _header(tr1, f"optimal kinematics ({args.objective}; default kinematics: positive "
                        f"power {tr0.mean_positive_power:.3g} W, mean {tr0.mean_power:.3g} W):")
    with commit_folder(out, force=args.force, command="orni optimize") as tmp:
        changed = write_problem_file(model.problem, opt.free, tmp / f"{name}.toml", note=note,
                                     header=head, name=name)
        # the labels say where each cycle flies: the two need not share speed and climb
        plot_kinematics_power(model, {_flight_label("default", tr0): tr0,
                                      _flight_label("optimal", tr1): tr1},
                              tmp / "kinematics_power.png")
        toml, fig = out / f"{name}.toml", out / "kinematics_power.png"
        res.update({
            "objective_value": opt.objective,
            "initial_objective_value": opt.values.get("initial_power"),
            "speed": opt.values.get("speed"),
            "optimal": _values_json(opt.free, model.problem),
            "initial": _values_json(opt.initial, model.problem), "changed": sorted(changed),
            "optimal_trim": _trim_summary(tr1),
            "baseline": _baseline(model, tr0, tr1),
            "problem_file": str(toml), "figure": str(fig),
            "total_time": time.perf_counter() - started,
        })
        res = with_provenance(res, command="orni optimize", problem=args.problem,
                              settings=settings)
        write_json_atomic(tmp / "optimize.json", res)
    if args.json:
        emit_json(res)
    else:
        key = "mean_power" if args.objective == "total_power" else "mean_positive_power"
        print(f"optimal kinematics of {model.problem.name} ({args.objective}): {opt.status}, "
              f"{opt.iterations} IPOPT iterations")
        for k in free:
            a, unit = _display(k, opt.initial[k], model.problem)
            b, _ = _display(k, opt.free[k], model.problem)
            print(f"  {k:>10}: {a:10.5g} -> {b:10.5g} {unit}")
        print(f"  {key}: {getattr(tr0, key):.4g} W -> {getattr(tr1, key):.4g} W "
              f"(shooting check: gamma {tr1.mean_flight_path_angle_deg:+.2e} deg, "
              f"airspeed {tr1.mean_airspeed:.4g} m/s)")
        if not res["baseline"]["like_for_like"]:
            print(f"  NOTE: {res['baseline']['note']}")
        print(f"  wrote {toml} and {fig}")
    return 0


OPTIMIZE = Command(_optimize_setup, _optimize_run)


# ---------------------------------------------------------------------------- calibrate
def _calibrate_setup(p: argparse.ArgumentParser) -> None:
    p.add_argument("problem", help="problem file (TOML) with a [calibration] table, e.g. "
                                   "problems/dietl_garcia_2008.toml")
    add_output_folder(p, default="results", help="output folder (default: results/)")
    p.add_argument("--free", default=None,
                   help="comma-separated subset of the file's [calibration.free] parameters "
                        "(default: all of them)")
    p.add_argument("--max-evaluations", type=int, default=60,
                   help="trims the least-squares solver may compute (default 60)")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument("--quiet", action="store_true", help="no progress messages on stderr")


def _calibrate_run(args: argparse.Namespace) -> int:
    """Fit the file's [calibration.free] parameters to the paper's monodromy matrix (Eq. 36),
    multipliers (Eq. 37) and eigenvectors, from the file's values (one start)."""
    from ...io import commit_folder, safe_name, with_provenance, write_json_atomic
    from ..design.identify import identify, targets_of
    from ..model.problem_file import write_problem_file
    from .flags import check_flags

    check_flags(args, ["max_evaluations"])
    out = _out_dir(args, "orni calibrate")
    model = _model(args)
    spec = model.problem.calibration
    if spec is None:
        raise InputError(f"{args.problem}: no [calibration] table (the free parameters and "
                         "their bounds); see problems/dietl_garcia_2008.toml")
    free = spec.free
    if args.free:
        names = [s.strip() for s in args.free.split(",") if s.strip()]
        known = {f.name: f for f in free}
        bad = [n for n in names if n not in known]
        if bad or not names:
            raise InputError(f"--free: expected parameters of [calibration.free] "
                             f"({', '.join(known)}), got {args.free!r}")
        free = tuple(known[n] for n in names)
    progress(f"[orni] calibrating {', '.join(f.name for f in free)} to Eq. (36)-(37) and the "
             f"eigenvectors (least squares, exact sensitivities; up to {args.max_evaluations} "
             "trims)", quiet=args.quiet)
    started = time.perf_counter()

    def report(i: int, cost: float, values: dict) -> None:
        progress(f"[orni] trim {i}: cost {cost:.6g}", quiet=args.quiet)

    with solver_interrupts():
        rep = identify(model, free, targets=targets_of(spec), callback=report,
                       max_evaluations=args.max_evaluations)
    tr = rep.trim
    name = f"{safe_name(model.problem.name)}_calibrated"
    toml = out / f"{name}.toml"
    settings = {"free": [f.name for f in free], "max_evaluations": args.max_evaluations}
    head = _header(tr, "calibrated to Dietl & Garcia (2008), Eq. (36)-(37) and eigenvectors "
                       f"(relative distance to Eq. 36: {rep.monodromy_distance:.4g})")
    with commit_folder(out, force=args.force, command="orni calibrate") as tmp:
        changed = write_problem_file(model.problem, rep.values, tmp / f"{name}.toml",
                                     header=head, name=name,
                                     note="calibrated: orni calibrate")
        res = {
            "problem": str(args.problem), "status": rep.status, "message": rep.message,
            "evaluations": rep.evaluations, "calibrated": _values_json(rep.values,
                                                                       model.problem),
            "changed": sorted(changed), "calibration": rep.results(),
            "trim": _trim_summary(tr), "problem_file": str(toml),
            "total_time": time.perf_counter() - started,
        }
        res = with_provenance(res, command="orni calibrate", problem=args.problem,
                              settings=settings)
        write_json_atomic(tmp / "calibrate.json", res)
    if args.json:
        emit_json(res)
    else:
        print(f"calibration of {model.problem.name}: {rep.status} after {rep.evaluations} "
              f"trims; relative distance to Eq. (36) {rep.monodromy_distance:.4g} (node "
              f"{rep.targets.node}), mean flight-path angle {rep.gamma_deg:+.3f} deg")
        print("  (1-sigma from the paper's printed digits / from the misfit)")
        for f in free:
            v, unit = _display(f.name, rep.values[f.name], model.problem)
            sg, _ = _display(f.name, rep.sigma[f.name], model.problem)
            sm, _ = _display(f.name, rep.sigma_misfit[f.name], model.problem)
            flag = f"  at its {rep.active_bounds[f.name]} bound" if f.name in rep.active_bounds \
                else ""
            print(f"  {f.name:>12} = {v:.6g} ± {sg:.2g} / ± {sm:.2g} {unit}{flag}")
        print("  multipliers " + ", ".join(f"{z.real:.5g}{z.imag:+.5g}i" if abs(z.imag) > 0
                                          else f"{z.real:.5g}" for z in rep.multipliers))
        print(f"  wrote {toml}")
    return 0


CALIBRATE = Command(_calibrate_setup, _calibrate_run)
