"""Calibrate the unreported parameters of Dietl & Garcia (2008) to the paper's multipliers.

The paper gives the Floquet multipliers of its trim, Eq. (37): 1.9782, 0.014836,
0.76642 ± 0.36764i, for a "near straight and level" cycle, but not I_y, the kinematics
amplitudes, φ0, the twist phase, the elevator, the incidence or the coefficient set. This
script builds, on :class:`orni_casadi.ornithopter.nlp.OrnithopterOCP` (collocation +
IPOPT), the NLP

    closest match: minimise Σ w r² (r the first-order relative multiplier residuals, a
    complex pair counted twice) + 1e-4 · [Σ((p − p_prior)/(upper − lower))² + (γ / 2°)²]
    subject to the periodic orbit, |mean flight-path angle| <= 2 deg, mean Ẋ > 0,
    0 <= mean body angle of attack <= 12 deg and the plausible bounds (wing incidence 0–6°,
    mean dihedral φ0 0–20°, elevator within its actuator limits −20…25°, …),

and, if that match is close (every multiplier within 1 % by an independent shooting trim),
re-solves with r = 0 as constraints and the least-change term as the objective (the
closest-match objective trades a small residual against the least-change term). It runs a
few structured starts (starts without a limit cycle are skipped), keeps the best, re-solves
it on a finer mesh and checks the result independently: the plain shooting trim
(``trim(model)`` from its own averaged-equilibrium guess) and the periodic-Schur multipliers.
It reports the active bounds. ``--write`` stores the values in the problem file (tagged
``calibrated``) and the orbit's numbers in its header.

    python scripts/calibrate_dietl_garcia.py [--write] [--problem FILE] [--json FILE]

Run time: about 15 minutes on two shared cores (starts 30-130 s with L-BFGS on 10
elements, the re-solves on 20 elements several minutes).
"""

from __future__ import annotations

import argparse
import json
import math
import tempfile
import time
from pathlib import Path

import casadi as ca
import numpy as np

from orni_casadi.errors import OrniError
from orni_casadi.ornithopter import Ornithopter, load_problem
from orni_casadi.ornithopter.analysis import PAPER, trim
from orni_casadi.ornithopter.nlp import DEFAULT_BOUNDS, OrnithopterOCP
from orni_casadi.ornithopter.problem_file import write_problem_file
from orni_casadi.ornithopter.tasks import (
    CALIBRATION_FREE,
    multiplier_distances,
    multiplier_weights,
)

ROOT = Path(__file__).resolve().parents[1]
DEG = math.pi / 180.0
#: The assumed values before calibration (the prior of the least-change term), SI / radians.
PRIOR = {"I_y": 3.0e-3, "C_h": 30 * DEG, "phi0": 0.0, "C_t": 30 * DEG, "phi_eta0": 90 * DEG,
         "delta_e": 3.7 * DEG, "i_w": 0.0, "C_T": math.pi, "C_D0": 0.05, "C_D90": 2.4}
#: Structured starts (changes to the prior); each must have a limit cycle. With the moment of
#: the corrected model the prior itself has none (the vehicle tumbles): positive elevator.
STARTS = {
    "delta_e = 10 deg, phi0 = 20 deg": {"delta_e": 10 * DEG, "phi0": 20 * DEG},
    "delta_e = 10 deg, phi0 = 10 deg": {"delta_e": 10 * DEG, "phi0": 10 * DEG},
    "delta_e = 15 deg, C_h = 40 deg, I_y = 6e-3": {"delta_e": 15 * DEG, "phi0": 20 * DEG,
                                                   "C_h": 40 * DEG, "I_y": 6e-3},
}
IPOPT = {"hessian_approximation": "limited-memory", "max_iter": 500}
#: Calibration bounds: the defaults, with the wing kept twisting as the paper describes it
#: (twist "approximately 90 deg out of phase from plunging", Sec. II): C_t 15–45°, φ_η0 75–105°;
#: physically plausible rigging: wing incidence 0–6°, mean dihedral 0–20°; the elevator within
#: its actuator limits of the problem file's [control.limits] (−20 … 25°).
BOUNDS = {**DEFAULT_BOUNDS, "C_t": (15 * DEG, 45 * DEG), "phi_eta0": (75 * DEG, 105 * DEG),
          "i_w": (0.0, 6 * DEG), "phi0": (0.0, 20 * DEG), "delta_e": (-20 * DEG, 25 * DEG)}
#: Mean body angle of attack atan2(W, U) over the cycle [rad].
ALPHA_RANGE = (0.0, 12 * DEG)
MAX_GAMMA_DEG = 2.0
#: Weight of the least-change and level-flight terms in the closest-match objective.
SELECT_WEIGHT = 1e-4


def solve(model, *, init, elements, exact=False, guess=None):
    """One NLP (module docstring): closest match, or exact match with least change."""
    ocp = OrnithopterOCP(model, free=CALIBRATION_FREE, bounds=BOUNDS, init=init,
                         means=("Xdot", "Zdot", "alpha"), elements=elements, guess=guess)
    lam = np.asarray(PAPER["multipliers"], dtype=complex)
    err = ocp.multiplier_errors(lam)
    tg = math.tan(math.radians(MAX_GAMMA_DEG))
    ocp.subject_to(ocp.mean("Xdot") >= 0.1)
    ocp.subject_to(ocp.bounded(-np.inf, ocp.mean("Zdot") - tg * ocp.mean("Xdot"), 0.0))
    ocp.subject_to(ocp.bounded(0.0, ocp.mean("Zdot") + tg * ocp.mean("Xdot"), np.inf))
    ocp.subject_to(ocp.bounded(ALPHA_RANGE[0], ocp.mean("alpha"), ALPHA_RANGE[1]))
    select = (ocp.least_change(PRIOR)
              + (ocp.mean_flight_path_angle() / math.radians(MAX_GAMMA_DEG)) ** 2)
    if exact:
        ocp.subject_to(err == 0)
        ocp.minimize(select)
    else:
        ocp.minimize(ca.dot(ca.DM(multiplier_weights(lam)), err ** 2) + SELECT_WEIGHT * select)
    opt = ocp.solve(ipopt_options=IPOPT, raise_on_failure=False)
    return opt


def active_bounds(values, rtol=1e-3):
    """Decision parameters at (within rtol of the range) one of their bounds."""
    out = {}
    for n, v in values.items():
        lo, hi = BOUNDS[n]
        if abs(v - lo) <= rtol * (hi - lo):
            out[n] = "lower"
        elif abs(v - hi) <= rtol * (hi - lo):
            out[n] = "upper"
    return out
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
        init = {n: float(np.clip({**PRIOR, **change}[n], *BOUNDS[n])) for n in free}
        try:
            opt = solve(prior_model, init=init, elements=args.elements)
        except OrniError as exc:
            print(f"start {label!r}: skipped ({type(exc).__name__}: {str(exc)[:120]})",
                  flush=True)
            continue
        gam = math.degrees(math.atan2(opt.means["Zdot"], opt.means["Xdot"]))
        print(f"start {label!r}: {opt.status}, {opt.iterations} it., objective "
              f"{opt.objective:.4g}, gamma {gam:+.3f} deg, alpha "
              f"{math.degrees(opt.means['alpha']):.2f} deg, {time.perf_counter() - t:.0f} s",
              flush=True)
        if opt.success or opt.constraint_violation < 1e-6:
            runs.append((opt.objective, label, opt))
    if not runs:
        raise SystemExit("no start converged")
    runs.sort(key=lambda r: r[0])
    _, best_label, best = runs[0]
    print(f"best start: {best_label!r}; re-solving on {args.final_elements} elements",
          flush=True)
    opt = solve(prior_model, init=best.free, elements=args.final_elements, guess=best.x0)
    check = opt.verify()
    close = check.converged and max(
        d["relative_distance"] for d in multiplier_distances(check.floquet.multipliers,
                                                             targets)) < 1e-2
    exact = False
    if close:
        print("close match within the bounds: re-solving with the multipliers as equality "
              "constraints, for the least change", flush=True)
        ex = solve(prior_model, init=opt.free, elements=args.final_elements, exact=True,
                   guess=opt.x0)
        if ex.success:
            opt, exact = ex, True
    active = active_bounds(opt.free)
    alpha = opt.means["alpha"]
    if abs(alpha - ALPHA_RANGE[1]) < 1e-4 or abs(alpha - ALPHA_RANGE[0]) < 1e-4:
        active["mean body angle of attack"] = ("upper" if abs(alpha - ALPHA_RANGE[1]) < 1e-4
                                               else "lower")
    print(f"IPOPT: {opt.status}, objective {opt.objective:.6g}; active bounds: "
          + (", ".join(f"{n} ({s})" for n, s in active.items()) or "none"), flush=True)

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
    print(f"\nplain shooting trim from the tool's own guess ({tr.guess_method}): "
          f"{tr.orbit.iterations} Newton iterations, residual {tr.orbit.residuals[-1]:.1e}")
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
        "bounds": {n: list(BOUNDS[n]) for n in free}, "active_bounds": active,
        "exact_match": exact, "nlp_means": opt.means,
        "starts": [{"label": lab, "objective": obj, "free": o.free, "means": o.means}
                   for obj, lab, o in runs],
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
            ("values tagged \"calibrated\" reproduce the multipliers of the paper's Eq. (37)"
             if exact else "values tagged \"calibrated\" are the closest match to the paper's "
             "Eq. (37) within plausible bounds"),
            "(scripts/calibrate_dietl_garcia.py; bounds and method in docs/calibration.md).",
            f"Shooting trim: mean airspeed {tr.mean_airspeed:.4g} m/s, mean flight-path angle "
            f"{tr.mean_flight_path_angle_deg:+.3f} deg,",
            f"mean power {tr.mean_power:.3g} W (positive part {tr.mean_positive_power:.3g} W); "
            f"{tr.orbit.iterations} Newton iterations from the tool's own guess",
            f"({tr.guess_method.split(' (')[0]}).",
            f"Floquet multipliers {mults}",
            f"(largest relative distance to Eq. (37): {worst:.1e}).",
        ]
        changed = write_problem_file(problem, opt.free, args.problem, header=header,
                                     note="see docs/calibration.md")
        print(f"wrote {args.problem} ({len(changed)} values changed: {', '.join(changed)})")


if __name__ == "__main__":
    main()
