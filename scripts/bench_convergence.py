"""Benchmark: convergence from the guesses users have, and the cost of error control. One run.

1. Convergence rate from guess grids, default settings (dogleg trust region, automatic
   settling, error-controlled rk8) against the line-search Newton of before (Armijo, no
   settling, fixed rk8×8), 20 segments:
   - the stiff forced relaxation oscillator x'' − 4(1−x²)x' + x = 0.5 cos 1.8t (the 1:3
     subharmonic, T = 3·2π/1.8), 5×5 grid of (x, x') over [−2.5, 2.5]²;
   - the forced Duffing oscillator x'' + 0.1x' + x + x³ = 1.2 cos 1.4t (coexisting small and
     large responses), the same grid;
   - the unstable period-1 orbit of the Rössler system (a = b = 0.2, c = 5.7), 25 guesses: the
     orbit's point perturbed by up to ±0.5 per state, period guesses within ±15 %;
   - the unstable shortest orbit of the Lorenz system (σ = 10, ρ = 28, β = 8/3, T ≈ 1.5587),
     25 guesses perturbed by up to ±0.3 per state, period within ±15 %.
   Every converged orbit is checked by an independent scipy solve_ivp (DOP853, rtol = atol =
   1e-11) over one period: it counts only when the defect is below 1e-6 (and, for the
   autonomous systems, when it is the orbit sought: period within 1 % of the reference).
2. Cost of error control: the forced oscillator from a settled guess, default error control
   against fixed rk8 steps that reach the same error estimate; median of 5 warm solves.

    python scripts/bench_convergence.py [--json]
"""

from __future__ import annotations

import argparse
import json
import time

import casadi as ca
import numpy as np
from scipy.integrate import solve_ivp

import orni_casadi as oc


def forced_vdp():
    x, t = ca.SX.sym("x", 2), ca.SX.sym("t")
    ode = ca.vertcat(x[1], 4.0 * (1 - x[0] ** 2) * x[1] - x[0] + 0.5 * ca.cos(1.8 * t))
    rhs = lambda t, y: [y[1], 4.0 * (1 - y[0] ** 2) * y[1] - y[0] + 0.5 * np.cos(1.8 * t)]  # noqa: E731
    return oc.PeriodicSystem(x=x, t=t, ode=ode, period=3 * 2 * np.pi / 1.8, name="fvdp"), rhs


def duffing():
    x, t = ca.SX.sym("x", 2), ca.SX.sym("t")
    ode = ca.vertcat(x[1], -0.1 * x[1] - x[0] - x[0] ** 3 + 1.2 * ca.cos(1.4 * t))
    rhs = lambda t, y: [y[1], -0.1 * y[1] - y[0] - y[0] ** 3 + 1.2 * np.cos(1.4 * t)]  # noqa: E731
    return oc.PeriodicSystem(x=x, t=t, ode=ode, period=2 * np.pi / 1.4, name="duffing"), rhs


def rossler():
    x = ca.SX.sym("x", 3)
    ode = ca.vertcat(-x[1] - x[2], x[0] + 0.2 * x[1], 0.2 + x[2] * (x[0] - 5.7))
    rhs = lambda t, y: [-y[1] - y[2], y[0] + 0.2 * y[1], 0.2 + y[2] * (y[0] - 5.7)]  # noqa: E731
    return oc.PeriodicSystem(x=x, ode=ode, name="rossler"), rhs


def lorenz():
    x = ca.SX.sym("x", 3)
    ode = ca.vertcat(10 * (x[1] - x[0]), x[0] * (28 - x[2]) - x[1], x[0] * x[1] - 8 / 3 * x[2])
    rhs = lambda t, y: [10 * (y[1] - y[0]), y[0] * (28 - y[2]) - y[1],  # noqa: E731
                        y[0] * y[1] - 8 / 3 * y[2]]
    return oc.PeriodicSystem(x=x, ode=ode, name="lorenz"), rhs


def defect(orbit, rhs) -> float:
    sol = solve_ivp(rhs, (orbit.t0, orbit.t0 + orbit.period), orbit.x0, method="DOP853",
                    rtol=1e-11, atol=1e-11)
    return float(np.max(np.abs(sol.y[:, -1] - orbit.x0)))


OLD = {"line_search": "armijo", "settle": 0, "steps_per_segment": 8}


def run_case(system, rhs, guesses, ref_period=None) -> dict:
    out = {}
    for label, opts in (("new", {}), ("old", OLD)):
        ok, times = 0, []
        for x0, period in guesses:
            t0 = time.perf_counter()
            try:
                orb = oc.find_periodic_orbit(system, x0, period=period, **opts)
            except oc.InputError:
                times.append(time.perf_counter() - t0)
                continue
            times.append(time.perf_counter() - t0)
            good = orb.converged and defect(orb, rhs) < 1e-6
            if good and ref_period is not None:
                good = abs(orb.period - ref_period) < 0.01 * ref_period
            ok += bool(good)
        out[label] = {"converged": ok, "of": len(guesses), "total_s": float(np.sum(times)),
                      "median_s": float(np.median(times))}
    return out


def cost_of_error_control(system) -> dict:
    seed = oc.find_periodic_orbit(system, [1.0, 1.0])
    x0 = seed.x0 + 1e-3
    def timed(**kw):
        oc.find_periodic_orbit(system, x0, **kw)  # warm (Functions built)
        ts, orb = [], None
        for _ in range(5):
            t0 = time.perf_counter()
            orb = oc.find_periodic_orbit(system, x0, **kw)
            ts.append(time.perf_counter() - t0)
        return float(np.median(ts)), orb
    t_adapt, orb_a = timed()
    target = orb_a.error_estimate.states
    steps = 8
    while True:
        t_fix, orb_f = timed(steps_per_segment=steps)
        if orb_f.error_estimate.states <= 2 * target or steps >= 512:
            break
        steps *= 2
    return {"adaptive_s": t_adapt, "adaptive_steps": orb_a.steps_per_segment,
            "adaptive_error": target, "fixed_s": t_fix, "fixed_steps": steps,
            "fixed_error": orb_f.error_estimate.states, "ratio": t_adapt / t_fix}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print the results as JSON")
    args = ap.parse_args()
    rng = np.random.default_rng(13)
    grid = [((a, b), None) for a in np.linspace(-2.5, 2.5, 5) for b in np.linspace(-2.5, 2.5, 5)]
    results = {}
    fv, fv_rhs = forced_vdp()
    results["forced relaxation oscillator (1:3 subharmonic)"] = run_case(fv, fv_rhs, grid)
    du, du_rhs = duffing()
    results["forced Duffing (coexisting orbits)"] = run_case(du, du_rhs, grid)
    ro, ro_rhs = rossler()
    upo = oc.find_periodic_orbit(ro, [-5.5, -1.0, 0.05], period=5.9).raise_if_failed()
    guesses = [(upo.x0 + rng.uniform(-0.5, 0.5, 3) * [1, 1, 0.05],
                upo.period * rng.uniform(0.85, 1.15)) for _ in range(25)]
    results["Rossler unstable period-1 orbit"] = run_case(ro, ro_rhs, guesses, upo.period)
    lo, lo_rhs = lorenz()
    lupo = oc.find_periodic_orbit(lo, [-13.7636, -19.5787, 27.0], period=1.5587
                                  ).raise_if_failed()
    guesses = [(lupo.x0 + rng.uniform(-0.3, 0.3, 3), lupo.period * rng.uniform(0.85, 1.15))
               for _ in range(25)]
    results["Lorenz unstable orbit (T = 1.5587)"] = run_case(lo, lo_rhs, guesses, lupo.period)
    cost = cost_of_error_control(fv)
    if args.json:
        print(json.dumps({"convergence": results, "error_control": cost}, indent=2))
        return
    print("| system | new: converged | new: time (total, median per solve) "
          "| old (Armijo, fixed rk8×8): converged | old: time |")
    print("|---|---|---|---|---|")
    for name, r in results.items():
        n, o = r["new"], r["old"]
        print(f"| {name} | {n['converged']}/{n['of']} | {n['total_s']:.2f} s, "
              f"{1e3 * n['median_s']:.0f} ms | {o['converged']}/{o['of']} | "
              f"{o['total_s']:.2f} s, {1e3 * o['median_s']:.0f} ms |")
    print()
    print(f"Error control (forced relaxation oscillator, 20 segments): adaptive rk8×"
          f"{cost['adaptive_steps']} (estimate {cost['adaptive_error']:.1e}) "
          f"{1e3 * cost['adaptive_s']:.1f} ms; fixed rk8×{cost['fixed_steps']} (estimate "
          f"{cost['fixed_error']:.1e}) {1e3 * cost['fixed_s']:.1f} ms; ratio "
          f"{cost['ratio']:.2f}")


if __name__ == "__main__":
    main()
