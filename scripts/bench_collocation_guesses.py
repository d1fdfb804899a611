"""Benchmark: collocation from poor guesses, beside multiple shooting, in one run.

The cases of ``scripts/bench_convergence.py`` for the orbit solvers with default settings:
``Collocation()`` (40 Legendre elements of degree 4, automatic start and mesh adaptation)
against ``Shooting()`` (20 segments, error-controlled rk8):

* the stiff forced relaxation oscillator x'' − 4(1−x²)x' + x = 0.5 cos 1.8t (the 1:3
  subharmonic, T = 3·2π/1.8), 5×5 grid of guesses (x, x') over [−2.5, 2.5]²;
* the unstable period-1 orbit of the Rössler system (a = b = 0.2, c = 5.7) from the guesses
  (1, 1, 1), (−5, 0, 0) and (5, 5, 0) with the period guess T0 = 5;
* the Van der Pol oscillator μ = 5 from (2, 0) with T0 = 11, against the period of a tight
  scipy ``solve_ivp`` (DOP853, rtol = atol = 1e-13) return map: its period error, the mesh
  the adaptation chose and the uniform mesh that reaches the same error.

Every converged orbit is checked by an independent ``solve_ivp`` (DOP853, rtol = atol =
1e-11) over one period: it counts only when the defect is below 1e-6 (for Rössler also the
period within 1 % of the reference, the orbit sought).

    python scripts/bench_collocation_guesses.py [--json]
"""

from __future__ import annotations

import argparse
import json
import time

import casadi as ca
import numpy as np

# The systems and the return-map check of the convergence benchmark beside this script.
from bench_convergence import defect, forced_vdp, rossler
from scipy.integrate import solve_ivp

import orni_casadi as oc

ROSSLER_PERIOD = 5.881088455  # the period-1 orbit (tests/orbits/test_robust.py)


def van_der_pol(mu: float):
    x = ca.SX.sym("x", 2)
    ode = ca.vertcat(x[1], mu * (1 - x[0] ** 2) * x[1] - x[0])
    rhs = lambda t, y: [y[1], mu * (1 - y[0] ** 2) * y[1] - y[0]]  # noqa: E731
    return oc.PeriodicSystem(x=x, ode=ode, name=f"vdp{mu:g}"), rhs


def reference_period(rhs, x0, settle: float, periods: int = 3) -> float:
    """Period from successive downward crossings of x' = 0 (tight solve_ivp)."""
    y0 = solve_ivp(rhs, (0, settle), x0, method="DOP853", rtol=1e-12, atol=1e-12).y[:, -1]
    ev = lambda t, y: y[1]  # noqa: E731
    ev.direction = -1
    sol = solve_ivp(rhs, (0, 12 * periods), y0, method="DOP853", rtol=1e-13, atol=1e-13,
                    events=ev)
    return float(np.diff(sol.t_events[0])[-1])


def run_case(system, rhs, guesses, ref_period=None) -> dict:
    out = {}
    for label, disc in (("collocation", oc.Collocation()), ("shooting", oc.Shooting())):
        ok, times, iters, elements = 0, [], [], []
        for x0, period in guesses:
            t0 = time.perf_counter()
            orb = oc.find_periodic_orbit(system, x0, period=period, discretization=disc)
            times.append(time.perf_counter() - t0)
            good = orb.converged and defect(orb, rhs) < 1e-6
            if good and ref_period is not None:
                good = abs(orb.period - ref_period) < 0.01 * ref_period
            ok += bool(good)
            if good:
                iters.append(orb.iterations)
                elements.append(orb.segments)
        out[label] = {"converged": ok, "of": len(guesses), "total_s": float(np.sum(times)),
                      "median_s": float(np.median(times)),
                      "median_mesh": float(np.median(elements)) if elements else None}
    return out


def van_der_pol_accuracy() -> dict:
    system, rhs = van_der_pol(5.0)
    t_ref = reference_period(rhs, [2.0, 0.0], 100.0)
    t0 = time.perf_counter()
    orb = oc.find_periodic_orbit_collocation(system, [2.0, 0.0], period=11.0)
    dt = time.perf_counter() - t0
    err = abs(orb.period - t_ref)
    uniform, n = None, orb.elements
    while n <= 1280:  # the uniform mesh reaching the same period error
        uni = oc.find_periodic_orbit_collocation(
            system, initial=orb, discretization=oc.Collocation(elements=n, refine=False),
            error_threshold=np.inf)
        if uni.converged and abs(uni.period - t_ref) <= err:
            uniform = n
            break
        n = int(np.ceil(1.25 * n))
    sh = oc.find_periodic_orbit(system, [2.0, 0.0], period=11.0)
    return {"reference_period": t_ref, "adaptive_elements": orb.elements,
            "adaptive_period_error": err, "estimate_period": orb.error_estimate.period,
            "estimate_multipliers": orb.error_estimate.multipliers,
            "meets_target": orb.error_estimate.meets_target, "time_s": dt,
            "uniform_elements_same_error": uniform, "message": orb.message,
            "shooting_period_error": abs(sh.period - t_ref), "shooting_iterations":
            sh.iterations}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print the results as JSON")
    args = ap.parse_args()
    results = {}
    fv, fv_rhs = forced_vdp()
    grid = [((a, b), None) for a in np.linspace(-2.5, 2.5, 5) for b in np.linspace(-2.5, 2.5, 5)]
    results["forced relaxation oscillator, 5x5 grid"] = run_case(fv, fv_rhs, grid)
    ro, ro_rhs = rossler()
    guesses = [([1.0, 1.0, 1.0], 5.0), ([-5.0, 0.0, 0.0], 5.0), ([5.0, 5.0, 0.0], 5.0)]
    results["Rossler period-1 orbit, T0 = 5"] = run_case(ro, ro_rhs, guesses, ROSSLER_PERIOD)
    vd, vd_rhs = van_der_pol(5.0)
    results["Van der Pol mu = 5 from (2, 0), T0 = 11"] = run_case(vd, vd_rhs,
                                                                  [([2.0, 0.0], 11.0)])
    accuracy = van_der_pol_accuracy()
    if args.json:
        print(json.dumps({"convergence": results, "van_der_pol_5": accuracy}, indent=2))
        return
    print("| case | collocation: converged | time (total, median) | median elements "
          "| shooting: converged | time (total, median) | ratio coll./shoot. time |")
    print("|---|---|---|---|---|---|---|")
    for name, r in results.items():
        c, s = r["collocation"], r["shooting"]
        print(f"| {name} | {c['converged']}/{c['of']} | {c['total_s']:.2f} s, "
              f"{1e3 * c['median_s']:.0f} ms | {c['median_mesh']} | {s['converged']}/{s['of']} "
              f"| {s['total_s']:.2f} s, {1e3 * s['median_s']:.0f} ms | "
              f"{c['total_s'] / s['total_s']:.2f} |")
    a = accuracy
    print()
    print(f"Van der Pol mu = 5: reference T = {a['reference_period']:.12f}; collocation "
          f"(default accuracy target) |T - T_ref| = {a['adaptive_period_error']:.1e} on "
          f"{a['adaptive_elements']} adapted elements (estimate {a['estimate_period']:.1e}, "
          f"multipliers {a['estimate_multipliers']:.1e}, target met: {a['meets_target']}, "
          f"{a['time_s']:.2f} s); the uniform mesh reaching that error has "
          f"{a['uniform_elements_same_error']} elements; shooting |T - T_ref| = "
          f"{a['shooting_period_error']:.1e} ({a['shooting_iterations']} iterations)")


if __name__ == "__main__":
    main()
