"""Benchmark: find_periodic_orbit against a hand-rolled scipy shooting solver, in one run.

Both solve the Van der Pol (μ = 1) limit cycle with 20 shooting segments and the same start.
The baseline is what a user would write without the toolbox: scipy ``solve_ivp`` (DOP853,
rtol 1e-10) per segment, finite-difference transition matrices (forward differences, one
extra integration per state and one for the period), a dense Newton solve.

    python scripts/bench_shooting.py [--repeats 5] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import tempfile
import time

import casadi as ca
import numpy as np
from scipy.integrate import solve_ivp

import orni_casadi as oc

N_SEG = 20
X0, T0 = np.array([2.0, 0.0]), 6.5
T_REF = 6.663286859323130


def vdp_rhs(_t, x):
    return np.array([x[1], (1 - x[0] ** 2) * x[1] - x[0]])


def baseline_solve(tol=1e-9, max_iter=30):
    """Hand-rolled multiple shooting: solve_ivp per segment, FD Jacobians, dense Newton."""
    n = 2

    def flow(x, h):
        return solve_ivp(vdp_rhs, (0, h), x, method="DOP853", rtol=1e-10, atol=1e-12).y[:, -1]

    h = T0 / N_SEG
    nodes = [X0]
    for _ in range(N_SEG - 1):
        nodes.append(flow(nodes[-1], h))
    z = np.concatenate([np.ravel(nodes), [T0]])
    for it in range(max_iter):
        xs, period = z[:-1].reshape(N_SEG, n), z[-1]
        h = period / N_SEG
        ends = np.array([flow(x, h) for x in xs])
        r = np.concatenate([(ends - np.roll(xs, -1, axis=0)).ravel(), [0.0]])
        if np.linalg.norm(r) < tol:
            return it, period
        jac = np.zeros((N_SEG * n + 1, N_SEG * n + 1))
        eps = 1e-7
        for k in range(N_SEG):
            for i in range(n):
                d = np.zeros(n)
                d[i] = eps
                jac[k * n:(k + 1) * n, k * n + i] = (flow(xs[k] + d, h) - ends[k]) / eps
            nxt = ((k + 1) % N_SEG) * n
            jac[k * n:(k + 1) * n, nxt:nxt + n] -= np.eye(n)
            jac[k * n:(k + 1) * n, -1] = (flow(xs[k], h + eps) - ends[k]) / eps / N_SEG
        jac[-1, :n] = vdp_rhs(0, xs[0])
        z = z - np.linalg.solve(jac, r)
    raise RuntimeError("baseline did not converge")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    # The compiled first call compiles: a private, empty compile cache for this run.
    cache = tempfile.TemporaryDirectory(prefix="orni-bench-cache-")
    os.environ["ORNI_CACHE_DIR"] = cache.name

    x = ca.SX.sym("x", 2)
    system = oc.PeriodicSystem(x=x, ode=ca.vertcat(x[1], (1 - x[0] ** 2) * x[1] - x[0]))
    t = time.perf_counter()
    orb = oc.find_periodic_orbit(system, X0, period=T0, segments=N_SEG)
    first = time.perf_counter() - t
    times = []
    for _ in range(args.repeats):
        t = time.perf_counter()
        orb = oc.find_periodic_orbit(system, X0, period=T0, segments=N_SEG)
        times.append(time.perf_counter() - t)
    t = time.perf_counter()
    orb_c = oc.find_periodic_orbit(system, X0, period=T0, segments=N_SEG, compiled=True)
    first_c = time.perf_counter() - t
    times_c = []
    for _ in range(args.repeats):
        t = time.perf_counter()
        orb_c = oc.find_periodic_orbit(system, X0, period=T0, segments=N_SEG, compiled=True)
        times_c.append(time.perf_counter() - t)
    base_times = []
    for _ in range(max(1, args.repeats // 2)):
        t = time.perf_counter()
        base_it, base_t = baseline_solve()
        base_times.append(time.perf_counter() - t)
    ours, base = statistics.median(times), statistics.median(base_times)
    comp = statistics.median(times_c)
    res = {"problem": "van der pol mu=1, 20 segments",
           "orni_iterations": orb.iterations, "orni_period_error": abs(orb.period - T_REF),
           "orni_first_call_s": first, "orni_cached_s": ours,
           "baseline_iterations": base_it, "baseline_period_error": abs(base_t - T_REF),
           "orni_compiled_s": comp, "orni_compiled_first_call_s": first_c,
           "orni_compiled_period_error": abs(orb_c.period - T_REF),
           "baseline_s": base, "speedup_cached": base / ours, "speedup_compiled": base / comp,
           "speedup_first_call": base / first}
    if args.json:
        print(json.dumps(res, indent=2))
        return
    print(f"{'solver':<36}{'iterations':>11}{'time [s]':>12}{'|T - T_ref|':>14}")
    print(f"{'orni find_periodic_orbit (cached)':<36}{orb.iterations:>11}{ours:>12.4f}"
          f"{res['orni_period_error']:>14.1e}")
    print(f"{'orni, first call (builds Functions)':<36}{'':>11}{first:>12.4f}")
    print(f"{'orni, compiled=True (JIT, cached)':<36}{orb_c.iterations:>11}{comp:>12.4f}"
          f"{res['orni_compiled_period_error']:>14.1e}")
    print(f"{'orni, compiled, first call':<36}{'':>11}{first_c:>12.4f}")
    print(f"{'scipy solve_ivp + FD + dense':<36}{base_it:>11}{base:>12.4f}"
          f"{res['baseline_period_error']:>14.1e}")
    print(f"speed-up: {res['speedup_cached']:.0f}x cached (virtual machine), "
          f"{res['speedup_compiled']:.0f}x compiled, {res['speedup_first_call']:.1f}x first call")


if __name__ == "__main__":
    main()
