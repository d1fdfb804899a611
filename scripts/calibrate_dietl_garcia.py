"""Calibrate the unreported parameters of Dietl & Garcia (2008) to the paper's multipliers.

The paper gives the Floquet multipliers of its trim, Eq. (37): 1.9782, 0.014836,
0.76642 ± 0.36764i, for a "near straight and level" cycle, but not I_y, the kinematics
amplitudes, φ0, the twist phase, the elevator, the incidence or the coefficient set. This
script solves, with :func:`orni_casadi.ornithopter.tasks.calibrate` (collocation + IPOPT):

    match the four multipliers exactly (first-order relative residuals = 0),
    |mean flight-path angle| <= 2 deg, the documented plausible bounds,
    minimise Σ((p − p_prior)/(upper − lower))² + (γ / 2°)²,

i.e. the parameters closest to the prior (assumed) values that reproduce Eq. (37). It runs a
few structured starts (the prior, the Berman & Wang hawkmoth coefficients, other inertia,
twist and dihedral values; starts without a limit cycle are skipped), keeps the best,
re-solves it on a finer mesh and checks the result independently: the plain shooting trim
(``trim(model)`` from its own averaged-equilibrium guess, at most 8 Newton iterations) and the
periodic-Schur multipliers. ``--write`` stores the values in the problem file (tagged
``calibrated``) and the orbit's numbers in its header comment.

    python scripts/calibrate_dietl_garcia.py [--write] [--problem FILE] [--json FILE]

Run time: a few minutes (each start ~20-40 s with L-BFGS on 10 elements).
"""

from __future__ import annotations

import argparse
import json
import math
import tempfile
import time
from pathlib import Path

import numpy as np

from orni_casadi.errors import OrniError
from orni_casadi.ornithopter import Ornithopter, load_problem
from orni_casadi.ornithopter.analysis import PAPER, trim
from orni_casadi.ornithopter.nlp import DEFAULT_BOUNDS
from orni_casadi.ornithopter.problem_file import write_problem_file
from orni_casadi.ornithopter.tasks import CALIBRATION_FREE, calibrate, multiplier_distances

ROOT = Path(__file__).resolve().parents[1]
DEG = math.pi / 180.0
#: The assumed values before calibration (the prior of the least-change term), SI / radians.
PRIOR = {"I_y": 3.0e-3, "C_h": 30 * DEG, "phi0": 0.0, "C_t": 30 * DEG, "phi_eta0": 90 * DEG,
         "delta_e": 3.7 * DEG, "i_w": 0.0, "C_T": math.pi, "C_D0": 0.05, "C_D90": 2.4}
#: Structured starts (changes to the prior).
STARTS = {
    "prior": {},
    "hawkmoth coefficients": {"C_T": 1.678, "C_D0": 0.07, "C_D90": 3.06},
    "I_y = 6e-3": {"I_y": 6e-3},
    "C_t = 15 deg": {"C_t": 15 * DEG},
    "phi0 = 10 deg, C_t = 20 deg": {"phi0": 10 * DEG, "C_t": 20 * DEG},
}
IPOPT = {"hessian_approximation": "limited-memory", "max_iter": 500}
#: Calibration bounds: the defaults, with the wing kept twisting as the paper describes it
#: (twist "approximately 90 deg out of phase from plunging", Sec. II): C_t 15–45°, φ_η0 75–105°.
#: Without this the least-change solution is an almost untwisted wing (C_t ≈ 1.7°).
BOUNDS = {**DEFAULT_BOUNDS, "C_t": (15 * DEG, 45 * DEG), "phi_eta0": (75 * DEG, 105 * DEG)}
ANGLES = {"C_h", "phi0", "C_t", "phi_eta0", "delta_e", "i_w"}


def show(name: str, value: float) -> str:
    if name in ANGLES:
        return f"{value / DEG:9.4f} deg"
    if name == "I_y":
        return f"{value:9.4e} kg m^2"
    return f"{value:9.5f}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--problem", default=str(ROOT / "problems" / "dietl_garcia_2008.toml"))
    ap.add_argument("--write", action="store_true", help="write the result into --problem")
    ap.add_argument("--json", default=None, help="also write the summary as JSON here")
    ap.add_argument("--elements", type=int, default=10, help="mesh of the starts")
    ap.add_argument("--final-elements", type=int, default=20, help="mesh of the re-solve")
    args = ap.parse_args()
    started = time.perf_counter()
    problem = load_problem(args.problem)
    free = CALIBRATION_FREE
    prior_model = Ornithopter(problem.with_params(**PRIOR))
    targets = np.asarray(PAPER["multipliers"])

    runs = []
    for label, change in STARTS.items():
        t = time.perf_counter()
        init = {**PRIOR, **change}
        try:
            cal = calibrate(prior_model, free=free, init=init, reference=PRIOR, bounds=BOUNDS,
                            elements=args.elements, ipopt_options=IPOPT)
        except OrniError as exc:
            print(f"start {label!r}: skipped ({type(exc).__name__}: {str(exc)[:120]})",
                  flush=True)
            continue
        opt = cal.optimum
        print(f"start {label!r}: {opt.status}, {opt.iterations} it., objective "
              f"{opt.objective:.4f}, gamma {cal.mean_flight_path_angle_deg:+.3f} deg, max "
              f"distance {100 * cal.max_distance:.2g} %, {time.perf_counter() - t:.0f} s",
              flush=True)
        runs.append((opt.objective, label, cal))
    if not runs:
        raise SystemExit("no start converged")
    runs.sort(key=lambda r: r[0])
    _, best_label, best = runs[0]
    print(f"best start: {best_label!r}; re-solving on {args.final_elements} elements",
          flush=True)
    final = calibrate(prior_model, free=free, init=best.optimum.free, reference=PRIOR,
                      bounds=BOUNDS, elements=args.final_elements, ipopt_options=IPOPT)
    opt = final.optimum

    # Independent checks on a model read back from the file as written (values rounded to
    # 6 significant digits in the file's units).
    with tempfile.TemporaryDirectory() as tmp:
        check_file = Path(tmp) / "calibrated.toml"
        write_problem_file(problem, opt.free, check_file)
        model = Ornithopter(load_problem(check_file))
    tr = trim(model)
    if not tr.converged:
        raise SystemExit(f"the plain shooting trim failed: {tr.orbit.message}")
    fl = tr.floquet
    dist = multiplier_distances(fl.multipliers, targets)
    unstable = [j for j, m in enumerate(fl.modes_table) if m.kind == "real-unstable"]
    vec = fl.modes[:, unstable[0]] if unstable else None

    print("\nparameter      prior            calibrated        bounds")
    for n in free:
        lo, hi = BOUNDS[n]
        print(f"  {n:>9} {show(n, PRIOR[n])}  {show(n, opt.free[n])}   "
              f"[{show(n, lo).strip()}, {show(n, hi).strip()}]")
    print(f"\nplain shooting trim from its averaged-equilibrium guess: {tr.orbit.iterations} "
          f"Newton iterations, residual {tr.orbit.residuals[-1]:.1e}")
    print(f"mean flight-path angle {tr.mean_flight_path_angle_deg:+.4f} deg, mean airspeed "
          f"{tr.mean_airspeed:.4f} m/s, mean power {tr.mean_power:.3f} W "
          f"(positive part {tr.mean_positive_power:.3f} W)")
    for d in dist:
        print(f"  multiplier {d['target']:.6g}: computed {d['computed']:.6g}, distance "
              f"{100 * d['relative_distance']:.2e} %")
    if vec is not None:
        v = np.real(vec) / np.linalg.norm(np.real(vec))
        v = v * np.sign(v[0] * PAPER["unstable_mode"][0])
        print(f"unstable mode (U, W, Q, Theta), unit 2-norm: {np.round(v, 3)} "
              f"(paper: {PAPER['unstable_mode']})")
    for m in fl.modes_table:
        print(f"  mode {m.kind:>13}: doubling time {m.doubling_time}, time constant "
              f"{m.time_constant}, damping ratio {m.damping_ratio}, natural frequency "
              f"{m.natural_frequency}")
    print(f"paper: doubling time {PAPER['doubling_time']} s, time constant "
          f"{PAPER['time_constant']} s, damping ratio {PAPER['damping_ratio']}, natural "
          f"frequency {PAPER['natural_frequency']} rad/s")
    elapsed = time.perf_counter() - started
    print(f"total time {elapsed:.0f} s")

    summary = {
        "free": list(free), "prior": PRIOR, "calibrated": opt.free,
        "starts": [{"label": lab, "objective": obj, "free": c.optimum.free,
                    "gamma_deg": c.mean_flight_path_angle_deg, "max_distance": c.max_distance}
                   for obj, lab, c in runs],
        "ipopt": {"status": opt.status, "iterations": opt.iterations,
                  "objective": opt.objective},
        "trim_iterations": tr.orbit.iterations,
        "mean_flight_path_angle_deg": tr.mean_flight_path_angle_deg,
        "mean_airspeed": tr.mean_airspeed, "mean_power": tr.mean_power,
        "mean_positive_power": tr.mean_positive_power,
        "multipliers": [[float(m.real), float(m.imag)] for m in fl.multipliers],
        "distances": [{"target": [d["target"].real, d["target"].imag],
                       "computed": [d["computed"].real, d["computed"].imag],
                       "relative_distance": d["relative_distance"]} for d in dist],
        "time_s": elapsed,
    }
    if args.json:
        Path(args.json).write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    if args.write:
        mults = ", ".join(f"{m.real:.5g}" + (f"{m.imag:+.5g}i" if abs(m.imag) > 1e-12 else "")
                          for m in fl.multipliers)
        worst = max(d["relative_distance"] for d in dist)
        header = [
            "values tagged \"calibrated\" reproduce the multipliers of the paper's Eq. (37)",
            "(scripts/calibrate_dietl_garcia.py; bounds and method in docs/calibration.md).",
            f"Shooting trim: mean airspeed {tr.mean_airspeed:.4g} m/s, mean flight-path angle "
            f"{tr.mean_flight_path_angle_deg:+.3f} deg,",
            f"mean power {tr.mean_power:.3g} W (positive part {tr.mean_positive_power:.3g} W); "
            f"{tr.orbit.iterations} Newton iterations from the averaged equilibrium.",
            f"Floquet multipliers {mults}",
            f"(largest relative distance to Eq. (37): {worst:.1e}).",
        ]
        changed = write_problem_file(problem, opt.free, args.problem, header=header,
                                     note="see docs/calibration.md")
        print(f"wrote {args.problem} ({len(changed)} values changed: {', '.join(changed)})")


if __name__ == "__main__":
    main()
