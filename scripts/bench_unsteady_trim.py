"""Benchmark: the trim of the unsteady vehicle against the quasi-steady one.

The same problem (problems/dietl_garcia_2008_unsteady.toml) with ``[aero].model`` = "wang"
(4 states), "wang-unsteady" (Jones' wake lag: 4 + 2 (n + 1) states, n strips per wing) and
"wang-unsteady" with dynamic stall (n + 1 more). Each model is built fresh; rows: the first
trim (builds the shooting sensitivities, from the averaged-equilibrium guess) and a second,
warm trim from the first one's x(t0) (the Functions built), with the Newton iterations. The
segment sensitivities are CasADi's forward AD of the rk8 steps, whose Jacobians keep the
sparsity of ∂f/∂x (each strip's wake states couple to the body states, not to each other).

    python scripts/bench_unsteady_trim.py [--json]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

from orni_casadi.ornithopter import Ornithopter, load_problem, trim

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print the rows as JSON")
    args = ap.parse_args()
    pr = load_problem(ROOT / "problems" / "dietl_garcia_2008_unsteady.toml")
    variants = {
        "quasi-steady": dataclasses.replace(pr, aero=dataclasses.replace(pr.aero,
                                                                         model="wang")),
        "wake lag": pr,
        "wake lag + stall": dataclasses.replace(pr, aero=dataclasses.replace(
            pr.aero, dynamic_stall=True)),
    }
    rows = []
    for name, problem in variants.items():
        start = time.perf_counter()
        model = Ornithopter(problem)
        first = trim(model)
        t_first = time.perf_counter() - start
        start = time.perf_counter()
        second = trim(model, guess=first.orbit.x0)
        t_second = time.perf_counter() - start
        jac = model.system.jac_x
        nnz = jac.sparsity_out(0).nnz()
        rows.append({"model": name, "states": model.n_x, "jacobian_nonzeros": nnz,
                     "first_trim_s": t_first, "first_iterations": first.orbit.iterations,
                     "warm_trim_s": t_second, "warm_iterations": second.orbit.iterations,
                     "converged": bool(first.converged and second.converged)})
    base = rows[0]
    for r in rows:
        r["first_ratio"] = r["first_trim_s"] / base["first_trim_s"]
        r["warm_ratio"] = r["warm_trim_s"] / base["warm_trim_s"]
    if args.json:
        print(json.dumps(rows, indent=2))
        return
    print(f"{'model':<18} {'n_x':>4} {'nnz df/dx':>9} {'first [s]':>10} {'it':>3} {'ratio':>6} "
          f"{'warm [s]':>9} {'it':>3} {'ratio':>6}")
    for r in rows:
        print(f"{r['model']:<18} {r['states']:>4} {r['jacobian_nonzeros']:>9} "
              f"{r['first_trim_s']:>10.2f} {r['first_iterations']:>3} {r['first_ratio']:>6.2f} "
              f"{r['warm_trim_s']:>9.2f} {r['warm_iterations']:>3} {r['warm_ratio']:>6.2f}")


if __name__ == "__main__":
    main()
