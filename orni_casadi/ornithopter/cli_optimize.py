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
import time
from pathlib import Path

from ..cli import Command, complex_list, emit_json, progress
from ..errors import InputError
from .units import unit_factor

__all__ = ["CALIBRATE", "OPTIMIZE"]


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("problem", help="problem file (TOML), e.g. problems/dietl_garcia_2008.toml")
    p.add_argument("--out", default="results", help="output folder (default: results/)")
    p.add_argument("--free", default=None,
                   help="comma-separated decision parameters (default: the command's set, "
                        "or `free` of the --bounds file)")
    p.add_argument("--bounds", default=None,
                   help="TOML file with [optimize] free = [...] and [optimize.bounds] "
                        "name = { lower, upper, unit } (default: the documented bounds)")
    p.add_argument("--elements", type=int, default=None, help="collocation elements")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument("--quiet", action="store_true", help="no progress messages on stderr")


def _spec(args: argparse.Namespace, default: tuple[str, ...], problem):
    from .problem_file import load_optimize_spec

    spec = load_optimize_spec(args.bounds, problem) if args.bounds else None
    if args.free:
        free = tuple(s.strip() for s in args.free.split(",") if s.strip())
    elif spec is not None and spec.free:
        free = spec.free
    else:
        free = default
    return free, (dict(spec.bounds) if spec else None)


def _model(args: argparse.Namespace):
    from .params import load_problem
    from .vehicle import Ornithopter

    problem = load_problem(args.problem)
    return Ornithopter(problem)


def _out_dir(args: argparse.Namespace) -> Path:
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise InputError(f"--out: {out} exists and is not a folder")
    return out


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
    from .analysis import trim
    from .problem_file import write_problem_file
    from .tasks import KINEMATICS_FREE, optimal_kinematics

    started = time.perf_counter()
    out = _out_dir(args)
    model = _model(args)
    free, bounds = _spec(args, KINEMATICS_FREE, model.problem)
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
    progress(f"[orni] default trim of {model.problem.name}", quiet=args.quiet)
    tr0 = trim(model)
    if not tr0.converged:
        progress(f"[orni] default trim failed: {tr0.orbit.message}", quiet=args.quiet)
        return 1
    progress(f"[orni] optimising {', '.join(free)} for {args.objective} (IPOPT)",
             quiet=args.quiet)
    kw = {} if args.elements is None else {"elements": args.elements}
    opt = optimal_kinematics(model, objective=args.objective, free=free, bounds=bounds,
                             speed=speed, gamma_deg=args.gamma,
                             max_spectral_radius=args.max_spectral_radius,
                             power_smoothing=args.smoothing, guess=tr0.orbit.x0, **kw)
    progress(f"[orni] IPOPT {opt.status} in {opt.iterations} iterations "
             f"({opt.solve_time:.1f} s); checking by shooting", quiet=args.quiet)
    tr1 = opt.verify()
    if not tr1.converged:
        progress(f"[orni] shooting check failed: {tr1.orbit.message}", quiet=args.quiet)
        return 1
    name = f"{model.problem.name}_optimal"
    toml = out / f"{name}.toml"
    note = f"optimized: orni optimize --objective {args.objective}"
    head = _header(tr1, f"optimal kinematics ({args.objective}; default kinematics: positive "
                        f"power {tr0.mean_positive_power:.3g} W, mean {tr0.mean_power:.3g} W):")
    changed = write_problem_file(model.problem, opt.free, toml, note=note, header=head,
                                 name=name)
    from .figures import plot_kinematics_power

    fig = out / "kinematics_power.png"
    plot_kinematics_power(model, {"default": tr0, "optimal": tr1}, fig)
    res = {
        "problem": str(args.problem), "objective": args.objective, "free": list(free),
        "status": opt.status, "success": opt.success, "ipopt_iterations": opt.iterations,
        "solve_time": opt.solve_time, "objective_value": opt.objective,
        "initial_objective_value": opt.values.get("initial_power"),
        "speed": opt.values.get("speed"), "optimal": _values_json(opt.free, model.problem),
        "initial": _values_json(opt.initial, model.problem), "changed": sorted(changed),
        "default_trim": _trim_summary(tr0), "optimal_trim": _trim_summary(tr1),
        "problem_file": str(toml), "figure": str(fig),
        "total_time": time.perf_counter() - started,
    }
    from ..io import write_json_atomic

    write_json_atomic(out / "optimize.json", res)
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
        print(f"  wrote {toml} and {fig}")
    return 0


OPTIMIZE = Command(_optimize_setup, _optimize_run)


# ---------------------------------------------------------------------------- calibrate
def _calibrate_setup(p: argparse.ArgumentParser) -> None:
    _common(p)
    p.add_argument("--max-gamma", type=float, default=2.0,
                   help="bound on |mean flight-path angle| [deg] (default 2)")
    p.add_argument("--mode", choices=["exact", "least_squares"], default="exact",
                   help="exact: match the multipliers as constraints, least change of the "
                        "parameters; least_squares: minimise the mismatch (default exact)")


def _calibrate_run(args: argparse.Namespace) -> int:
    """Calibrate unreported parameters to the paper's Floquet multipliers (one start)."""
    from ..io import write_json_atomic
    from .analysis import PAPER
    from .problem_file import write_problem_file
    from .tasks import CALIBRATION_FREE, calibrate

    out = _out_dir(args)
    model = _model(args)
    free, bounds = _spec(args, CALIBRATION_FREE, model.problem)
    progress(f"[orni] calibrating {', '.join(free)} to the multipliers of Eq. (37)",
             quiet=args.quiet)
    kw = {} if args.elements is None else {"elements": args.elements}
    cal = calibrate(model, free=free, bounds=bounds, max_gamma_deg=args.max_gamma,
                    mode=args.mode, ipopt_options={"hessian_approximation": "limited-memory",
                                                    "max_iter": 500}, **kw)
    opt, tr = cal.optimum, cal.trim
    name = f"{model.problem.name}_calibrated"
    toml = out / f"{name}.toml"
    head = _header(tr, "calibrated to the multipliers of Dietl & Garcia (2008), Eq. (37)")
    changed = write_problem_file(model.problem, opt.free, toml, header=head, name=name,
                                 note="calibrated to Eq. (37) multipliers")
    res = {
        "problem": str(args.problem), "free": list(free), "status": opt.status,
        "ipopt_iterations": opt.iterations, "solve_time": opt.solve_time,
        "calibrated": _values_json(opt.free, model.problem),
        "initial": _values_json(opt.initial, model.problem),
        "changed": sorted(changed), "targets": complex_list(PAPER["multipliers"]),
        "distances": [{"target": complex_list([d["target"]])[0],
                       "computed": complex_list([d["computed"]])[0],
                       "relative_distance": d["relative_distance"]} for d in cal.distances],
        "trim": _trim_summary(tr), "problem_file": str(toml),
    }
    write_json_atomic(out / "calibrate.json", res)
    if args.json:
        emit_json(res)
    else:
        print(f"calibration of {model.problem.name}: {opt.status}, {opt.iterations} IPOPT "
              f"iterations, gamma {cal.mean_flight_path_angle_deg:+.3f} deg")
        for d in cal.distances:
            print(f"  target {d['target']:.6g}: computed {d['computed']:.6g}, relative "
                  f"distance {100 * d['relative_distance']:.3g} %")
        print(f"  wrote {toml}")
    return 0


CALIBRATE = Command(_calibrate_setup, _calibrate_run)
