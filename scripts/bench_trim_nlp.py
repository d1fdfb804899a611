"""Benchmark: ornithopter trims by Newton and by IPOPT (free parameters), in one run.

Rows (the default problem, problems/dietl_garcia_2008.toml):
* Newton multiple-shooting trim (20 segments, rk8) from the averaged-equilibrium guess, first
  call (builds the sensitivities) and second call;
* Newton collocation trim (40 elements, degree 4, Legendre);
* IPOPT free-parameter level-flight trim (δ_e and C_h free, mean γ = 0, mean airspeed 0.5 m/s
  below the default trim's) with collocation on 20 and 40 elements and with multiple shooting
  (20 segments, rk4, 4 steps): setup (initial orbit and means) and solve (NLP construction +
  IPOPT) times, IPOPT iterations, and the check by an independent shooting trim;
* with ``--all`` also optimal kinematics (least positive power) and one calibration start.

    python scripts/bench_trim_nlp.py [--json] [--all]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from orni_casadi.ornithopter import Ornithopter, load_problem
from orni_casadi.ornithopter.analysis import trim
from orni_casadi.ornithopter.tasks import calibrate, level_flight_trim, optimal_kinematics

ROOT = Path(__file__).resolve().parents[1]


def timed(fn):
    start = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - start


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print the rows as JSON")
    ap.add_argument("--all", action="store_true",
                    help="also optimal kinematics and one calibration start")
    ap.add_argument("--problem", default=str(ROOT / "problems" / "dietl_garcia_2008.toml"))
    args = ap.parse_args()
    model = Ornithopter(load_problem(args.problem))
    rows = []

    for label in ("shooting trim, Newton (cold)", "shooting trim, Newton (warm)"):
        tr, dt = timed(lambda: trim(model))
        rows.append(dict(case=label, time_s=dt, iterations=tr.orbit.iterations,
                         converged=tr.converged,
                         result=f"gamma {tr.mean_flight_path_angle_deg:+.3f} deg"))
    base = tr
    col, dt = timed(lambda: trim(model, discretization="collocation"))
    rows.append(dict(case="collocation trim, Newton (40 el., d 4)", time_s=dt,
                     iterations=col.orbit.iterations, converged=col.converged,
                     result=f"gamma {col.mean_flight_path_angle_deg:+.3f} deg"))

    speed = base.mean_airspeed - 0.5
    cases = [("IPOPT level trim, collocation 20 el.", dict(elements=20)),
             ("IPOPT level trim, collocation 40 el.", dict(elements=40)),
             ("IPOPT level trim, shooting 20 seg.", dict(discretization="shooting"))]
    for label, kw in cases:
        res, dt = timed(lambda kw=kw: level_flight_trim(
            model, speed=speed, free=("delta_e", "C_h"), guess=base.orbit.x0, **kw))
        chk = res.verify()
        rows.append(dict(case=label, time_s=dt, setup_s=res.setup_time,
                         solve_s=res.solve_time, iterations=res.iterations,
                         converged=res.success and chk.converged,
                         result=f"check: gamma {chk.mean_flight_path_angle_deg:+.1e} deg, "
                                f"V - V* {chk.mean_airspeed - speed:+.1e} m/s"))
    if args.all:
        res, dt = timed(lambda: optimal_kinematics(model, guess=base.orbit.x0))
        chk = res.verify()
        rows.append(dict(case="IPOPT optimal kinematics (5 free, 40 el.)", time_s=dt,
                         setup_s=res.setup_time, solve_s=res.solve_time,
                         iterations=res.iterations, converged=res.success and chk.converged,
                         result=f"positive power {base.mean_positive_power:.3f} -> "
                                f"{chk.mean_positive_power:.3f} W"))
        cal, dt = timed(lambda: calibrate(
            model, elements=10, ipopt_options={"hessian_approximation": "limited-memory"}))
        rows.append(dict(case="IPOPT calibration, 10 free, 10 el., L-BFGS", time_s=dt,
                         setup_s=cal.optimum.setup_time, solve_s=cal.optimum.solve_time,
                         iterations=cal.optimum.iterations, converged=cal.optimum.success,
                         result=f"max multiplier distance {100 * cal.max_distance:.1e} %"))

    if args.json:
        print(json.dumps(rows, indent=2))
        return
    print(f"{'case':<44} {'time [s]':>9} {'setup':>7} {'solve':>7} {'iter':>5}  result")
    for r in rows:
        setup = f"{r['setup_s']:7.2f}" if "setup_s" in r else f"{'':>7}"
        solve = f"{r['solve_s']:7.2f}" if "solve_s" in r else f"{'':>7}"
        ok = "" if r["converged"] else "  (FAILED)"
        print(f"{r['case']:<44} {r['time_s']:9.2f} {setup} {solve} {r['iterations']:>5}  "
              f"{r['result']}{ok}")


if __name__ == "__main__":
    main()
