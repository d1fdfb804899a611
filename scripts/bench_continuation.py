"""Benchmark: continuation of periodic orbits, in one run.

1. The Lur'e system x' = y, y' = z, z' = −a z − y − x + x² from scratch: the equilibrium
   branch, its Hopf point at a = 1, the cycle branch started there down to its period
   doubling (located), as AUTO-07p's demo-like run does (AUTO: 30 steps, NTST = 20, NCOL = 4,
   about 0.01 s of Fortran CPU on this machine, PD to 1e-6 relative; 1e-10 tightened).
2. Points per second and Newton iterations per point along that cycle branch (a warm run:
   Functions built), on the virtual machine and compiled (``Shooting(compiled=True)``).
3. The Lorenz PD at rho = 229.407 (AUTO demo ``lor``) from an orbit at rho = 240.

    python scripts/bench_continuation.py [--repeats 3] [--json]
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
import warnings

import casadi as ca
import numpy as np

import orni_casadi as oc
from orni_casadi.integrators import compiler_available


def lure() -> oc.PeriodicSystem:
    x = ca.SX.sym("x", 3)
    a = ca.SX.sym("a")
    ode = ca.vertcat(x[1], x[2], -a * x[2] - x[1] - x[0] + x[0] ** 2)
    return oc.PeriodicSystem(x=x, ode=ode, p=a, p_values=[1.2], param_names=["a"],
                             name="lure_bench")


def lorenz() -> oc.PeriodicSystem:
    x = ca.SX.sym("x", 3)
    r = ca.SX.sym("rho")
    ode = ca.vertcat(10 * (x[1] - x[0]), r * x[0] - x[1] - x[0] * x[2],
                     x[0] * x[1] - 8 / 3 * x[2])
    return oc.PeriodicSystem(x=x, ode=ode, p=r, p_values=[240.0], param_names=["rho"],
                             name="lorenz_bench")


def lure_to_pd(system, disc):
    t0 = time.perf_counter()
    eq = oc.continue_equilibrium(system, [0, 0, 0], "a", direction=-1, max_steps=10,
                                 step=0.05)
    hopf = [b for b in eq.bifurcations if b.kind == "H"][0]
    orbit = oc.orbit_from_hopf(hopf, discretization=disc)
    br = oc.continue_orbit(orbit, "a", direction=-1, step=0.02, bounds=(0.5, 1.1),
                           max_steps=40)
    elapsed = time.perf_counter() - t0
    pd = [b for b in br.bifurcations if b.kind == "PD"][0]
    return elapsed, br, pd, hopf


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    out: dict = {}
    system = lure()
    variants = [("vm", oc.Shooting())]
    if compiler_available():
        variants.append(("compiled", oc.Shooting(compiled=True)))
    for name, disc in variants:
        cold, br, pd, hopf = lure_to_pd(system, disc)
        times = [lure_to_pd(system, disc)[0] for _ in range(args.repeats)]
        warm = statistics.median(times)
        best = min(times)
        # Points along the cycle branch alone (no equilibria), from the Hopf-born orbit.
        orbit = oc.orbit_from_hopf(hopf, discretization=disc)
        t0 = time.perf_counter()
        b2 = oc.continue_orbit(orbit, "a", direction=-1, step=0.02, max_steps=30,
                               detect=())
        t_pts = time.perf_counter() - t0
        out[name] = {"cold_s": cold, "warm_s": warm, "best_s": best, "pd_value": pd.value,
                     "branch_points": len(br), "located": [b.kind for b in br.bifurcations],
                     "points_per_s": (len(b2) - 1) / t_pts,
                     "newton_per_point": float(np.mean(b2.iterations[1:])),
                     "hopf": hopf.value}
    orb = oc.find_periodic_orbit(lorenz(), [-46.795, -19.075, 317.867], period=0.4698)
    t0 = time.perf_counter()
    br = oc.continue_orbit(orb, "rho", direction=-1, step=1.0, bounds=(225, 245),
                           max_steps=30)
    t_l = time.perf_counter() - t0
    out["lorenz"] = {"s": t_l, "pd": [b.value for b in br.bifurcations if b.kind == "PD"],
                     "points": len(br)}
    if args.json:
        print(json.dumps(out, indent=2))
        return
    print("Lur'e: equilibria -> Hopf -> cycles -> PD (AUTO-07p: ~0.01 s CPU, 30 steps)")
    for name, r in out.items():
        if name == "lorenz":
            continue
        print(f"  {name:9s} cold {r['cold_s']:.3f} s, warm {r['warm_s']:.3f} s (median of "
              f"{args.repeats}, best {r['best_s']:.3f} s), PD at a = {r['pd_value']:.12g}, "
              f"{r['branch_points']} points, special {r['located']}")
        print(f"  {'':9s} {r['points_per_s']:.1f} points/s without detection, "
              f"{r['newton_per_point']:.2f} Newton iterations per point")
    r = out["lorenz"]
    print(f"Lorenz rho 240 -> 225: {r['s']:.3f} s, {r['points']} points, PD at "
          f"{[round(v, 6) for v in r['pd']]} (AUTO lor: 229.407)")


if __name__ == "__main__":
    main()
