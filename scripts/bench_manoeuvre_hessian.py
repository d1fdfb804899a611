"""Benchmark: the ornithopter manoeuvre NLP with each transcription and Hessian choice.

Solves the manoeuvre from the problem's trim to the trim ``--df`` Hz faster with the elevator at
``--delta-e`` degrees (a trim inside the validity envelope, whose tail stalls above about
11.4°) over ``--cycles`` flapping cycles (least positive energy), once per variant, from
the same two trims, and
prints IPOPT's status, iterations, the solve time (build and solve) and the energy; with
``--per-call`` also the cost of one evaluation of the NLP's Hessian of the Lagrangian and of
its constraint Jacobian at the initial guess.

    python scripts/bench_manoeuvre_hessian.py [--cycles 4] [--df 0.2] [--delta-e 10] [--per-call]
        [--variants shooting:limited-memory,shooting:exact,collocation:exact,...]

A variant is ``transcription:hessian[:lift|:nolift]`` (the last part forces
``lift_controls``; default: the solver's rule).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import casadi as ca
import numpy as np

from orni_casadi.ornithopter import Ornithopter, load_problem
from orni_casadi.ornithopter.analysis import trim, trim_at
from orni_casadi.ornithopter.manoeuvre import plan_manoeuvre

PROBLEM = Path(__file__).resolve().parents[1] / "problems" / "dietl_garcia_2008.toml"
DEFAULT = ("shooting:limited-memory,shooting:exact,collocation:limited-memory,"
           "collocation:exact")


def _per_call(model, f0, target, cycles, ta, tb, disc, hess, lift) -> dict:
    """Build the NLP (no iterations) and time one Hessian and one Jacobian evaluation."""
    import orni_casadi.optim.horizon as hz

    captured = []
    nlpsol = ca.nlpsol

    def capture(name, plugin, nlp, opts):
        captured.append((nlp, opts))
        return nlpsol(name, plugin, nlp, opts)

    hz.ca.nlpsol = capture
    try:
        man = plan_manoeuvre(model, cycles=cycles, start={"frequency": f0},
                             target=target, start_trim=ta, target_trim=tb,
                             hessian=hess, discretization=disc, lift_controls=lift,
                             ipopt_options={"max_iter": 0})
    finally:
        hz.ca.nlpsol = nlpsol
    nlp, opts = captured[-1]
    opts = dict(opts, ipopt=dict(opts["ipopt"], hessian_approximation="exact"))
    started = time.perf_counter()
    solver = nlpsol("probe", "ipopt", nlp, opts)
    build = time.perf_counter() - started
    w = man.result._w_opt
    lam = np.random.default_rng(0).normal(size=nlp["g"].numel())
    hess, jac = solver.get_function("nlp_hess_l"), solver.get_function("nlp_jac_g")
    times = {}
    for key, call in (("hess_l", lambda: hess(w, [], 1.0, lam)), ("jac_g", lambda: jac(w, []))):
        runs = []
        for _ in range(2):
            started = time.perf_counter()
            call()
            runs.append(time.perf_counter() - started)
        times[key] = min(runs)
    return {"build_s": build, "hess_l_s": times["hess_l"], "jac_g_s": times["jac_g"],
            "variables": int(nlp["x"].numel())}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cycles", type=int, default=4)
    ap.add_argument("--df", type=float, default=0.2, help="frequency change [Hz]")
    ap.add_argument("--delta-e", type=float, default=10.0, help="target elevator [deg]")
    ap.add_argument("--variants", default=DEFAULT)
    ap.add_argument("--per-call", action="store_true",
                    help="time one Hessian and one Jacobian evaluation instead of solving")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    model = Ornithopter(load_problem(PROBLEM))
    f0 = model.p_values[model.param_names.index("frequency")]
    target = {"frequency": f0 + args.df, "delta_e": float(np.radians(args.delta_e))}
    ta = trim(model, system=model.system_with(frequency=f0))
    # The target trim connected to the start on its branch (as plan_manoeuvre finds it): a
    # Newton trim from its own guess may land on another orbit, outside the state bounds.
    tb = trim_at(model, start=ta, **target)
    rows = {}
    for v in args.variants.split(","):
        disc, hess, *rest = v.split(":")
        lift = None if not rest else rest[0] == "lift"
        if args.per_call:
            rows[v] = _per_call(model, f0, target, args.cycles, ta, tb, disc, hess, lift)
            print(v, {k: round(x, 3) for k, x in rows[v].items()}, flush=True)
            continue
        man = plan_manoeuvre(model, cycles=args.cycles, start={"frequency": f0},
                             target=target, start_trim=ta,
                             target_trim=tb, hessian=hess, discretization=disc,
                             lift_controls=lift)
        r = man.result
        rows[v] = {"status": r.status, "iterations": r.iterations,
                   "solve_time_s": r.solve_time, "energy_J": man.energy,
                   "simulation_defect": man.verification.simulation_defect}
        print(f"{v:36s} {r.status:24s} {r.iterations:4d} it {r.solve_time:7.1f} s "
              f"energy {man.energy:.6f} J", flush=True)
    if args.json:
        print(json.dumps(rows, indent=2))


if __name__ == "__main__":
    main()
