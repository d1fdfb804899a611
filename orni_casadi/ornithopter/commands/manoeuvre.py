"""``orni manoeuvre`` (an ``orni.commands`` entry point): an optimal transition between trims.

``orni manoeuvre PROBLEM --from frequency=4.7 --to delta_e=7 --cycles 20 --out DIR``
finds both trims, solves the manoeuvre NLP (IPOPT; its progress on stderr), checks it cycle by
cycle with scipy's DOP853, flies the naive manoeuvre and the TV-LQR-tracked one under the
``[control]`` perturbation and gust, and writes ``DIR/manoeuvre.json``, ``DIR/manoeuvre.png``
(path, states with both trims dashed, per-cycle controls), ``DIR/manoeuvre_power.png`` and
the C package ``DIR/c/`` whose ``schedule_example`` flies the tracked manoeuvre (the schedule,
its TV-LQR gains, the hand-over to the target's periodic LQR, the vehicle's dynamics as
CasADi-generated C); ``--build`` compiles it, runs the example and records its final state
next to the Python simulation's.
Values of ``--from``/``--to`` are in the problem file's units; ``--climb H`` asks for an
altitude change of H metres (default: no height lost).
"""

from __future__ import annotations

import argparse
import math
import sys
import time

from ...cli import Command, add_output_folder, emit_json, progress
from ...errors import InputError
from ..model.units import file_unit, unit_factor
from .common import labelled_state

__all__ = ["MANOEUVRE"]


def _setup(p: argparse.ArgumentParser) -> None:
    p.add_argument("problem", help="problem file (TOML), e.g. problems/dietl_garcia_2008.toml")
    p.add_argument("--from", dest="start", default="",
                   help="NAME=VALUE[,...] of the start trim, problem-file units (default: the "
                        "problem's values)")
    p.add_argument("--to", dest="target", default="",
                   help="NAME=VALUE[,...] of the target trim, problem-file units")
    p.add_argument("--cycles", type=int, required=True, help="flapping cycles of the manoeuvre")
    p.add_argument("--controls", default="frequency,C_h,delta_e",
                   help="parameters free per cycle (default frequency,C_h,delta_e)")
    p.add_argument("--objective", choices=["energy", "time"], default="energy",
                   help="least positive mechanical energy, or least time (default energy)")
    p.add_argument("--climb", type=float, default=None,
                   help="altitude change Z(end) - Z(0) [m] (default: at least 0)")
    p.add_argument("--no-blend", action="store_true",
                   help="hold the kinematic controls (C_h, ...) constant per cycle instead of "
                        "blending each cycle from the previous cycle's value (the default, "
                        "which keeps the wing's motion continuous)")
    p.add_argument("--free-states", action="store_true",
                   help="no path constraints on the states (default: U >= 1 m/s and the "
                        "pitch attitude within +-90 deg at every node)")
    p.add_argument("--no-envelope-limits", action="store_true",
                   help="do not constrain the cycles to the validity envelope (reduced "
                        "frequency, advance ratio, outer-strip stall, body angle of attack); "
                        "they are measured and reported either way")
    p.add_argument("--target-search", choices=["continuation", "newton"],
                   default="continuation",
                   help="find the target trim on the start trim's branch by continuation "
                        "(default; a fold on the way stops with where it is) or by Newton "
                        "from the trim's own guess")
    p.add_argument("--allow-invalid-trims", action="store_true",
                   help="accept end trims outside the model's validity envelope (default: "
                        "stop with the envelope's reasons)")
    p.add_argument("--max-flap-jump", type=float, default=1.0,
                   help="with --no-blend: largest jump of the flapping angle at a cycle "
                        "boundary [deg] (default 1; a per-cycle C_h moves the wing there)")
    p.add_argument("--guess", choices=["blend", "target"], default="blend",
                   help="IPOPT's initial controls: blended from the start trim's to the "
                        "target's (default), or the target's in every cycle")
    p.add_argument("--max-iter", type=int, default=None, help="IPOPT iteration cap (500)")
    p.add_argument("--hessian", choices=["limited-memory", "exact"], default="limited-memory",
                   help="IPOPT's Hessian of the Lagrangian (default limited-memory; exact: "
                        "second derivatives by AD, seconds per evaluation)")
    p.add_argument("--discretization", choices=["shooting", "collocation"], default="shooting",
                   help="transcription: multiple shooting on the trim's segments (default) or "
                        "Legendre collocation of degree 4 on the same elements")
    add_output_folder(p, default="results", help="output folder (default: results/)")
    p.add_argument("--build", action="store_true",
                   help="compile the C package in OUT/c (make, tens of seconds) and run its "
                        "schedule_example")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument("--quiet", action="store_true", help="no progress messages on stderr")


def parse_assignments(text: str, problem, flag: str) -> dict[str, float]:
    """``NAME=VALUE[,…]`` in the problem file's units → SI values by name.

    Parameters
    ----------
    text : str
        The flag's text.
    problem : Problem
        Supplies the units of the names.
    flag : str
        The flag, for messages.

    Returns
    -------
    dict name -> float
    """
    out: dict[str, float] = {}
    for item in (s.strip() for s in text.split(",")):
        if not item:
            continue
        name, sep, val = item.partition("=")
        name = name.strip()
        if not sep or not name:
            raise InputError(f"{flag}: expected NAME=VALUE, got {item!r}")
        if name not in problem.quantities:
            raise InputError(f"{flag}: unknown parameter {name!r}")
        try:
            v = float(val)
        except ValueError as exc:
            raise InputError(f"{flag}: {name}={val!r} is not a number") from exc
        if v != v or v in (float("inf"), float("-inf")):
            raise InputError(f"{flag}: {name}={val!r} is not a finite number")
        out[name] = v * unit_factor(problem.quantities[name].unit)
    problem.check_values(out, what=flag)  # as the problem file would be checked
    return out


def _run_example(package, tracked) -> dict:
    """Build the package, run ``schedule_example`` and compare with the Python run."""
    import json
    import subprocess

    import numpy as np

    from ...errors import BuildError
    from ...export import build_export

    build_export(package.out_dir)
    proc = subprocess.run([str(package.out_dir / "schedule_example")], capture_output=True,
                          text=True, check=False, timeout=600)
    if proc.returncode != 0:
        raise BuildError(f"schedule_example exited with {proc.returncode}", proc.stderr)
    got = json.loads(proc.stdout)
    ref = tracked.final_state
    c_final = np.array([np.nan if v is None else v for v in got["final_state"]], dtype=float)
    diff = float(np.max(np.abs(c_final - ref))) if np.all(np.isfinite(ref)) else None
    return {"final_state": got["final_state"],
            "python_final_state": [float(v) for v in ref] if np.all(np.isfinite(ref))
            else None,
            "max_difference": diff if diff is None or np.isfinite(diff) else None,
            "schedule_steps": got["schedule_steps"], "handover_steps": got["handover_steps"],
            "diverged": bool(got["diverged"])}


def _run(args: argparse.Namespace) -> int:
    """Optimal manoeuvre between two trims (IPOPT), verified, compared and tracked."""
    import numpy as np

    from ...export import export_files
    from ...io import check_output_folder, commit_folder, with_provenance, write_json_atomic
    from ..design.figures import plot_manoeuvre, plot_manoeuvre_power
    from ..design.manoeuvre import (
        ManoeuvreSettings,
        export_manoeuvre,
        naive_manoeuvre,
        plan_manoeuvre,
        track_manoeuvre,
    )
    from ..model.params import load_problem
    from ..model.vehicle import STATE_NAMES, Ornithopter
    from .common import solver_interrupts, stdout_to_stderr
    from .flags import check_flag

    started = time.perf_counter()
    check_flag(args.cycles, "--cycles", lo=1, hi=200, unit="cycles")
    if args.max_iter is not None:
        check_flag(args.max_iter, "--max-iter", lo=0, hi=100000, unit="iterations")
    if args.climb is not None:
        check_flag(args.climb, "--climb", lo=-100.0, hi=100.0, unit="m")
    check_flag(args.max_flap_jump, "--max-flap-jump", lo=0.0, hi=90.0, unit="deg")
    out = check_output_folder(args.out, force=args.force, command="orni manoeuvre")
    problem = load_problem(args.problem)
    model = Ornithopter(problem)
    start = parse_assignments(args.start, problem, "--from")
    target = parse_assignments(args.target, problem, "--to")
    if args.climb is None and not _differs(problem, start, target):
        raise InputError("--to: the target trim is the start trim (give --to NAME=VALUE "
                         "with a value other than the start's, or --climb H)")
    ip = {"max_iter": 500 if args.max_iter is None else int(args.max_iter)}
    if not args.quiet:
        ip.update(print_level=5, print_frequency_iter=1)
    settings = ManoeuvreSettings(
        controls=tuple(c.strip() for c in args.controls.split(",") if c.strip()),
        objective=args.objective, climb=args.climb, ipopt_options=ip, hessian=args.hessian,
        discretization=args.discretization, max_flap_jump=math.radians(args.max_flap_jump),
        guess=args.guess, blend=not args.no_blend,
        state_bounds={} if args.free_states else None,
        allow_invalid_trims=args.allow_invalid_trims,
        envelope_limits=not args.no_envelope_limits, target_search=args.target_search)
    progress(f"[orni] trims and the manoeuvre NLP over {args.cycles} cycles (IPOPT; its "
             "iteration log follows)", quiet=args.quiet)
    with solver_interrupts(), stdout_to_stderr(not args.quiet):
        man = plan_manoeuvre(model, cycles=args.cycles, start=start, target=target,
                             settings=settings)
    res = man.result
    progress(f"[orni] IPOPT {res.status} in {res.iterations} iterations "
             f"({res.solve_time:.1f} s); naive and tracked manoeuvres", quiet=args.quiet)
    naive = naive_manoeuvre(man)
    tracked = track_manoeuvre(man)
    envelopes = man.cycle_envelopes()
    ver = man.verification
    N = res.problem.segments
    ctrl, units = {}, {}
    for name, vals in res.controls.items():
        unit, f = file_unit(problem, name)
        v = np.asarray(vals)[::N] if np.size(vals) != man.cycles else np.asarray(vals)
        ctrl[name] = (v / f).tolist()
        units[name] = "" if unit == "1" else unit
    states = {"t": res.times.tolist(), "phase": res.phases.tolist(),
              **{nm: res.nodes[:, i].tolist() for i, nm in enumerate(STATE_NAMES)},
              "X": man.X.tolist(), "Z": man.Z.tolist()}
    # the run's inputs as given, then every option as plan_manoeuvre used it (SI; the one
    # angle in degrees as its flag gave it, and named so). The IPOPT options without the
    # log's: the record does not depend on --quiet.
    recorded = {"from": args.start, "to": args.target, "cycles": args.cycles,
                **settings.as_dict(), "max_iter": args.max_iter,
                "free_states": bool(args.free_states)}
    del recorded["max_flap_jump"]
    recorded["max_flap_jump_deg"] = args.max_flap_jump
    recorded["ipopt_options"] = {k: v for k, v in recorded["ipopt_options"].items()
                                 if k not in ("print_level", "print_frequency_iter")}
    record = {
        "problem": str(args.problem), "converged": bool(man.converged), "status": res.status,
        "result": "solved" if man.converged else f"FAILED: {res.status}",
        "iterations": res.iterations, "objective": res.objective,
        "objective_kind": args.objective, "controls": ctrl, "control_units": units,
        "states": states, "state_units": {"U": "m/s", "W": "m/s", "Q": "rad/s",
                                          "Theta": "rad", "X": "m", "Z": "m", "t": "s"},
        "terminal_defect": man.terminal_defect, "energy": man.energy,
        "naive_energy": naive.energy, "duration": man.duration,
        "naive_duration": naive.duration, "naive_final_error": naive.final_error,
        "simulation_defect": ver.simulation_defect,
        "open_loop_simulation_error": ver.open_loop_error,
        "climb": float(man.Z[-1]), "constraint_violation": res.constraint_violation,
        "blended_controls": list(man.flown.blend),
        "cycle_envelope": {
            "valid": [e.valid for e in envelopes],
            "reasons": {str(k): list(e.reasons) for k, e in enumerate(envelopes)
                        if not e.valid},
            "reduced_frequency": [e.reduced_frequency for e in envelopes],
            "advance_ratio": [e.advance_ratio for e in envelopes],
            "outer_strip_fraction_above_alpha_limit": [e.outer_fraction_above
                                                       for e in envelopes]},
        # angles in deg, the flap rate in deg/s
        "kinematics_jumps_deg": {k: (math.degrees(v) if k != "boundary" else v)
                                 for k, v in man.kinematics_jumps().items()},
        "tracking": {"inputs": list(tracked.input_names),
                     "closed_loop_error": tracked.closed_error,
                     "open_loop_error": tracked.open_error,
                     "closed_loop_error_end_of_manoeuvre": tracked.closed.final_error,
                     "open_loop_error_end_of_manoeuvre": tracked.open.final_error,
                     "handover_periods": (0 if tracked.closed_handover is None else
                                          tracked.closed_handover.inputs.shape[0] // N)},
        "start_trim": {"x0": man.start.orbit.x0.tolist(), "period": man.start.orbit.period,
                       "valid": man.start.valid,
                       "validity_reasons": list(man.start.validity_reasons)},
        "target_trim": {"x0": man.target.orbit.x0.tolist(), "period": man.target.orbit.period,
                        "valid": man.target.valid,
                        "validity_reasons": list(man.target.validity_reasons)},
        "state_bounds": {k: [b if math.isfinite(b) else None for b in v]
                         for k, v in man.state_bounds.items()},
        "solve_time": res.solve_time,
    }
    ok = bool(man.converged)
    # what a `make` in the C package built there belongs to the run that wrote it
    with commit_folder(out, force=args.force, command="orni manoeuvre",
                       status=None if ok else (lambda: "failed"),
                       also_owned=lambda o: [f"c/{f}" for f in export_files(o / "c")]) as tmp:
        plot_manoeuvre(man, tmp / "manoeuvre.png")
        plot_manoeuvre_power(man, naive, tmp / "manoeuvre_power.png")
        package = export_manoeuvre(man, tracked, str(tmp / "c"))
        record["c_schedule"] = [str(out / "c" / "manoeuvre_schedule.h"),
                                str(out / "c" / "manoeuvre_schedule.c")]
        record["c_package"] = {"out_dir": str(out / "c"), "files": list(package.files),
                               "program": "schedule_example"}
        if args.build:
            progress("[orni] building the C package (make; the dynamics are large: tens of "
                     "seconds) and running schedule_example", quiet=args.quiet)
            record["c_example"] = _run_example(package, tracked)
        record["figures"] = [str(out / "manoeuvre.png"), str(out / "manoeuvre_power.png")]
        record["total_time"] = time.perf_counter() - started
        record = with_provenance(record, command="orni manoeuvre", problem=args.problem,
                                 settings=recorded)
        write_json_atomic(tmp / "manoeuvre.json", record)
    if args.json:
        emit_json(record)
    else:
        print(f"manoeuvre of {problem.name} over {man.cycles} cycles ({args.objective}): "
              f"{res.status}, {res.iterations} IPOPT iterations")
        print(f"  duration {man.duration:.4g} s, energy {man.energy:.4g} J (naive "
              f"{naive.energy:.4g} J), terminal defect {man.terminal_defect:.2e}, simulation "
              f"defect {ver.simulation_defect:.2e}")
        bad = [k for k, e in enumerate(envelopes) if not e.valid]
        print(f"  validity envelope: {len(envelopes) - len(bad)} of {len(envelopes)} cycles "
              "inside" + (f"; outside: cycles {bad} (cycle_envelope in the JSON)" if bad
                          else ""))
        print(f"  tracked under the [control] perturbation and gust: final error closed "
              f"{tracked.closed_error:.2e}, open {tracked.open_error:.2e}")
        if "c_example" in record:
            c = record["c_example"]
            state = labelled_state(problem, model.system, c["final_state"])
            gap = c["max_difference"]
            print(f"  C schedule_example: final state {state}; max difference to Python "
                  + ("not available" if gap is None else f"{gap:.2e} (SI)"))
        print(f"  wrote {out / 'manoeuvre.json'}, the figures and the C package {out / 'c'}")
    if not ok:
        print(f"orni manoeuvre: IPOPT did not solve the problem ({res.status}); record in "
              f"{out / 'manoeuvre.json'}", file=sys.stderr)
        return 1
    return 0


def _differs(problem, start: dict, target: dict) -> bool:
    """Whether the target's parameter values differ from the start's (SI)."""
    nominal = problem.param_dict()
    names = set(start) | set(target)
    return any(target.get(n, nominal[n]) != start.get(n, nominal[n]) for n in names)


MANOEUVRE = Command(_setup, _run)
