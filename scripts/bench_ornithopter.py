"""Benchmark: the ornithopter on CasADi's SX virtual machine against compiled code, one run.

Three measurements, each as a median over ``--repeats``:
1. the right-hand side f(t, x, p) at 1000 points in one mapped call;
2. the one-period sensitivities: the segment maps with their transition matrices, mapped over
   the 20 shooting segments (what each Newton iteration evaluates);
3. the periodic orbit alone (``find_periodic_orbit``, 4 Newton iterations) and the whole
   ``trim`` (averaged guess, orbit, Floquet, cycle means of speed and power), warm.
"Compiled" is ``compiled=True`` of the segment maps, which for a model of this size compiles
f, ∂f/∂x and ∂f/∂t once with the C compiler and runs the RK8 stages as CasADi MX calls of it.
The one-off build/compile times are reported separately.

    python scripts/bench_ornithopter.py [--repeats 3] [--json]
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import numpy as np

from orni_casadi import find_periodic_orbit
from orni_casadi.integrators import jit_compile
from orni_casadi.ornithopter import Ornithopter, load_problem
from orni_casadi.ornithopter.analysis import shooting_from_numerics, trim

PROBLEM = Path(__file__).resolve().parents[1] / "problems" / "dietl_garcia_2008.toml"


def median_time(fun, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fun()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    model = Ornithopter(load_problem(PROBLEM))
    system = model.system
    res: dict[str, float] = {}

    t = time.perf_counter()
    tr = trim(model)
    res["vm_first_trim_s"] = time.perf_counter() - t
    t = time.perf_counter()
    compiled = shooting_from_numerics(model).with_(compiled=True)
    tc = trim(model, discretization=compiled)
    res["compiled_first_trim_s"] = time.perf_counter() - t
    assert tr.converged and tc.converged
    res["max_node_difference"] = float(np.abs(tr.orbit.nodes - tc.orbit.nodes).max())

    pts = 1000
    tt = np.linspace(0, model.period, pts)[None, :]
    xx = np.tile(tr.orbit.x0[:, None], (1, pts))
    f_vm = system.f.map(pts)
    f_c = jit_compile(system.f).map(pts)
    res["rhs_vm_s"] = median_time(lambda: f_vm(tt, xx, system.p_values), args.repeats)
    res["rhs_compiled_s"] = median_time(lambda: f_c(tt, xx, system.p_values), args.repeats)

    orb = tr.orbit
    h = orb.period / orb.segments
    nodes, tk = orb.nodes.T, orb.times[:-1][None, :]
    sens_vm = orb.segment_map.mapped("flow_sens", orb.segments)
    sens_c = tc.orbit.segment_map.mapped("flow_sens", orb.segments)
    res["sensitivity_vm_s"] = median_time(lambda: sens_vm(nodes, tk, h, orb.p_values),
                                          args.repeats)
    res["sensitivity_compiled_s"] = median_time(lambda: sens_c(nodes, tk, h, orb.p_values),
                                                args.repeats)
    guess = tr.guess
    res["orbit_vm_s"] = median_time(lambda: find_periodic_orbit(system, guess), args.repeats)
    res["orbit_compiled_s"] = median_time(
        lambda: find_periodic_orbit(system, guess, compiled=True), args.repeats)
    res["trim_vm_s"] = median_time(lambda: trim(model), args.repeats)
    res["trim_compiled_s"] = median_time(lambda: trim(model, discretization=compiled),
                                         args.repeats)
    res["newton_iterations"] = tr.orbit.iterations
    for k in ("rhs", "sensitivity", "orbit", "trim"):
        res[f"{k}_speedup"] = res[f"{k}_vm_s"] / res[f"{k}_compiled_s"]
    if args.json:
        print(json.dumps(res, indent=2))
        return
    print(f"{'ornithopter, 20 segments, rk8 x 8':<44}{'VM [s]':>10}{'compiled [s]':>14}"
          f"{'ratio':>8}")
    for k, label in (("rhs", "rhs at 1000 points (one mapped call)"),
                     ("sensitivity", "one-period sensitivities (20 segments)"),
                     ("orbit", "find_periodic_orbit from the trim guess"),
                     ("trim", "trim() incl. guess, Floquet, cycle means")):
        print(f"{label:<44}{res[f'{k}_vm_s']:>10.4f}{res[f'{k}_compiled_s']:>14.4f}"
              f"{res[f'{k}_speedup']:>8.1f}")
    print(f"first trim (builds Functions): VM {res['vm_first_trim_s']:.1f} s, compiled "
          f"{res['compiled_first_trim_s']:.1f} s (includes the C compilation)")
    print(f"nodes agree to {res['max_node_difference']:.1e}")


if __name__ == "__main__":
    main()
