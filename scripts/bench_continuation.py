"""Benchmark: continuation of periodic orbits against AUTO-07p, in CPU time, in one run.

Three runs AUTO-07p does in a few milliseconds of Fortran CPU (its CPU times as measured for
the comparison, best of 5, with AUTO's demo-like settings; the located values agree with
AUTO's to 1e-10 at tightened tolerances):

1. Lur'e x' = y, y' = z, z' = −a z − y − x + x² from scratch: the equilibrium branch from
   a = 1.2, its Hopf point at a = 1, the cycle branch started there down to a = 0.5 with its
   period doubling located (AUTO: 0.009–0.010 s).
2. Holmes' Duffing oscillator x'' + δ x' − x + x³ = γ cos ωt (δ = 0.3, ω = 1.2): the forced
   orbit at the equilibrium x = 1 for γ = 0 continued in γ up to its first period doubling
   (γ ≈ 0.2656; AUTO: 0.020–0.024 s).
3. Lorenz (σ = 10, β = 8/3): the orbit at ρ = 240 continued down to ρ = 225 through the
   period doubling at ρ = 229.407 of AUTO's demo ``lor`` (AUTO: 0.0075–0.0085 s).

Each run is timed warm (Functions built; CPU time of this process, ``time.process_time``),
the runs interleaved over ``--repeats`` rounds and the best kept; ``--cold`` also runs each in
fresh processes (import included; CPU time of the child, best of ``--repeats``) against
AUTO's 0.40–0.64 s, and ``--compiled`` each run also on compiled segment maps
(``Shooting(compiled=True)``; the C compilation, or its load from the disk cache, happens in
a first run that is not timed). The located values are printed to 13 digits: the same
script run on an older checkout (``PYTHONPATH=<checkout>``) gives before/after numbers of one
machine.

    python scripts/bench_continuation.py [--repeats 5] [--cold] [--compiled] [--profile CASE]
        [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
import warnings

import casadi as ca
import numpy as np

import orni_casadi as oc
from orni_casadi.integrators import compiler_available

#: AUTO-07p CPU seconds for the three runs (range over best-of-5 measurements) and a cold
#: process (start-up included).
AUTO = {"lure": (0.009, 0.010), "duffing": (0.020, 0.024), "lorenz": (0.0075, 0.0085),
        "cold": (0.40, 0.64)}


def lure_system() -> oc.PeriodicSystem:
    x = ca.SX.sym("x", 3)
    a = ca.SX.sym("a")
    ode = ca.vertcat(x[1], x[2], -a * x[2] - x[1] - x[0] + x[0] ** 2)
    return oc.PeriodicSystem(x=x, ode=ode, p=a, p_values=[1.2], param_names=["a"],
                             name="lure_bench")


def duffing_system() -> oc.PeriodicSystem:
    x = ca.SX.sym("x", 2)
    g, t = ca.SX.sym("gamma"), ca.SX.sym("t")
    delta, omega = 0.3, 1.2
    ode = ca.vertcat(x[1], -delta * x[1] + x[0] - x[0] ** 3 + g * ca.cos(omega * t))
    return oc.PeriodicSystem(x=x, ode=ode, t=t, p=g, p_values=[0.0], period=2 * np.pi / omega,
                             param_names=["gamma"], name="holmes_duffing_bench")


def lorenz_system() -> oc.PeriodicSystem:
    x = ca.SX.sym("x", 3)
    r = ca.SX.sym("rho")
    ode = ca.vertcat(10 * (x[1] - x[0]), r * x[0] - x[1] - x[0] * x[2],
                     x[0] * x[1] - 8 / 3 * x[2])
    return oc.PeriodicSystem(x=x, ode=ode, p=r, p_values=[240.0], param_names=["rho"],
                             name="lorenz_bench")


def run_lure(system, disc=None):
    eq = oc.continue_equilibrium(system, [0, 0, 0], "a", direction=-1, max_steps=10,
                                 step=0.05)
    hopf = [b for b in eq.bifurcations if b.kind == "H"][0]
    br = oc.continue_orbit(oc.orbit_from_hopf(hopf, discretization=disc), "a", direction=-1,
                           step=0.02, bounds=(0.5, 1.1), max_steps=40)
    return {"H": hopf.value, "PD": [b.value for b in br.bifurcations if b.kind == "PD"],
            "points": len(eq) + len(br), "iterations": int(np.sum(br.iterations))}


def run_duffing(system, disc=None):
    orb = oc.find_periodic_orbit(system, [1.0, 0.0], discretization=disc)
    br = oc.continue_orbit(orb, "gamma", step=0.02, bounds=(0.0, 0.3), max_steps=40)
    return {"PD": [b.value for b in br.bifurcations if b.kind == "PD"], "points": len(br),
            "iterations": int(np.sum(br.iterations))}


def run_lorenz(system, disc=None):
    orb = oc.find_periodic_orbit(system, [-46.795, -19.075, 317.867], period=0.4698,
                                 discretization=disc)
    br = oc.continue_orbit(orb, "rho", direction=-1, step=1.0, bounds=(225.0, 245.0),
                           max_steps=30)
    return {"PD": [b.value for b in br.bifurcations if b.kind == "PD"], "points": len(br),
            "iterations": int(np.sum(br.iterations))}


CASES = {"lure": (lure_system, run_lure), "duffing": (duffing_system, run_duffing),
         "lorenz": (lorenz_system, run_lorenz)}
LABELS = {"lure": "Lur'e: equilibria -> Hopf -> cycles -> PD",
          "duffing": "Holmes Duffing: gamma = 0 -> PD",
          "lorenz": "Lorenz: rho 240 -> 225, PD"}


def _child_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def cold(case: str) -> float:
    """CPU seconds of a fresh process doing the import and the run."""
    code = ("import sys, warnings; "
            "warnings.simplefilter('ignore'); import bench_continuation as b; "
            f"s, f = b.CASES[{case!r}]; f(s())")
    before = _child_cpu()
    # Run from the scripts folder: `-c` puts the working directory first on the path, which
    # must not shadow the code chosen by PYTHONPATH.
    subprocess.run([sys.executable, "-c", code], check=True, capture_output=True,
                   cwd=os.path.dirname(os.path.abspath(__file__)))
    return _child_cpu() - before


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--cold", action="store_true", help="also time fresh processes")
    ap.add_argument("--profile", choices=sorted(CASES), default=None,
                    help="print a cProfile summary of one warm run of this case")
    ap.add_argument("--compiled", action="store_true",
                    help="also run each case on compiled segment maps (Shooting(compiled=True))")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    systems = {k: make() for k, (make, _) in CASES.items()}
    results = {k: CASES[k][1](systems[k]) for k in CASES}  # first runs: build the Functions
    if args.profile:
        import cProfile
        import pstats
        prof = cProfile.Profile()
        prof.enable()
        CASES[args.profile][1](systems[args.profile])
        prof.disable()
        pstats.Stats(prof).sort_stats("tottime").print_stats(25)
        return
    variants = {k: (k, None) for k in CASES}
    if args.compiled and compiler_available():
        disc = oc.Shooting(compiled=True)
        for k in CASES:  # first runs: compile (or load from the disk cache)
            results[k + "_compiled"] = CASES[k][1](systems[k], disc)
            variants[k + "_compiled"] = (k, disc)
    times: dict[str, list[float]] = {v: [] for v in variants}
    for _ in range(args.repeats):  # interleaved: every case sees the same load
        for v, (k, disc) in variants.items():
            t = time.process_time()
            CASES[k][1](systems[k], disc)
            times[v].append(time.process_time() - t)
    out = {v: {"cpu_s": min(times[v]), "cpu_median_s": float(np.median(times[v])),
               "auto_s": AUTO[k], "over_auto": [min(times[v]) / AUTO[k][1],
                                                min(times[v]) / AUTO[k][0]], **results[v]}
           for v, (k, _) in variants.items()}
    if args.cold:
        cold_t = {k: [] for k in CASES}
        for _ in range(args.repeats):
            for k in CASES:
                cold_t[k].append(cold(k))
        for k in CASES:
            out[k]["cold_cpu_s"] = min(cold_t[k])
    out["code"] = oc.__file__
    if args.json:
        print(json.dumps(out, indent=2))
        return
    print(f"CPU seconds, warm, best of {args.repeats} interleaved rounds "
          f"(code: {os.path.dirname(os.path.dirname(oc.__file__))})")
    print(f"{'run':<54}{'ours':>9}{'AUTO-07p':>15}{'ratio':>12}  located")
    for v, (k, disc) in variants.items():
        r = out[v]
        lo, hi = AUTO[k]
        vals = (f"H {r['H']:.13g}, " if "H" in r else "") + "PD " + ", ".join(
            f"{x:.13g}" for x in r["PD"])
        label = LABELS[k] + (", compiled" if disc is not None else "")
        print(f"{label:<54}{r['cpu_s']:>8.3f}s{lo:>8.4f}-{hi:.4f}"
              f"{r['over_auto'][0]:>6.1f}-{r['over_auto'][1]:.1f}x  {vals} "
              f"({r['points']} points, {r['iterations']} Newton iterations)")
    if args.cold:
        lo, hi = AUTO["cold"]
        print(f"cold process, import included (CPU s, best of {args.repeats}; AUTO "
              f"{lo:.2f}-{hi:.2f} s): " + ", ".join(f"{k} {out[k]['cold_cpu_s']:.2f}"
                                                     for k in CASES))


if __name__ == "__main__":
    main()
