"""Benchmark: the ornithopter on CasADi's SX virtual machine against compiled code, one run.

Three measurements, each as a median over ``--repeats``:
1. the right-hand side f(t, x, p) at 1000 points in one mapped call;
2. the one-period sensitivities: the segment maps with their transition matrices, mapped over
   the 20 shooting segments (what each Newton iteration evaluates);
3. the periodic orbit alone (``find_periodic_orbit``, 4 Newton iterations) and the whole
   ``trim`` (averaged guess, orbit, Floquet, cycle means of speed and power), warm;
3b. warm trims as multiples of one period of sensitivities (as a user times it:
   ``find_periodic_orbit`` started at the converged nodes with full steps): at the same
   parameters from the orbit, and at a flapping frequency 0.5 % and 2 % higher from the
   neighbour's orbit (chord steps with its Newton matrix, then Newton) or its node states.
"Compiled" is ``compiled=True`` of the segment maps, which for a model of this size compiles
f, ∂f/∂x and ∂f/∂t once with the C compiler and runs the RK8 stages as CasADi MX calls of it.
The one-off build/compile times are reported separately.

With ``--cold``, fresh processes (each with an empty compile cache unless stated) measure in
the same run:
4. a cold ``orni trim problems/dietl_garcia_2008.toml --json``, end to end;
5. the build of the compiled segment maps (Functions, C compilation or disk-cache load, first
   evaluation) in a first process with an empty cache and in a second process with the cache
   the first one filled;
6. one period of sensitivities on the virtual machine and compiled, in a fresh process.
``--old PATH`` runs 4 and 6 also with the package found at PATH (a checkout of an older
commit, put first on PYTHONPATH), for ratios old ÷ new within one run.

With ``--branch`` only the frequency branch of ``orni continue problems/dietl_garcia_2008.toml
--param frequency --min 3 --max 8`` (both directions from the default trim, step 0.05 Hz,
ds_max 0.2 Hz, as the command runs it) is timed in CPU seconds of this process, warm (the
first run builds the Functions; best of ``--repeats``), with its points, Newton iterations,
located points and the warm trim at the default parameters for scale; ``--compiled`` adds the
same branch started from a trim on compiled segment maps (the C compilation, or its load from
the disk cache, in the first run).

    python scripts/bench_ornithopter.py [--repeats 3] [--json] [--cold [--old PATH]]
    python scripts/bench_ornithopter.py --branch [--compiled] [--repeats 2] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from orni_casadi import find_periodic_orbit
from orni_casadi.integrators import jit_compile
from orni_casadi.ornithopter import Ornithopter, load_problem
from orni_casadi.ornithopter.analysis import shooting_from_numerics, trim

ROOT = Path(__file__).resolve().parents[1]
PROBLEM = ROOT / "problems" / "dietl_garcia_2008.toml"
#: Relative changes of the flapping frequency for the warm trims at new parameter values
#: (a small and a large continuation step).
WARM_STEPS = (0.005, 0.02)

# Run in a fresh process (old and new code alike: only long-standing API): the build of the
# compiled segment maps, then one period of sensitivities on the VM and compiled.
_CHILD = """
import json, statistics, sys, time
from orni_casadi.integrators import segment_map
from orni_casadi.ornithopter import Ornithopter, load_problem
from orni_casadi.ornithopter.analysis import trim
repeats = int(sys.argv[2])
model = Ornithopter(load_problem(sys.argv[1]))
orb = trim(model).orbit
nodes, tk, h = orb.nodes.T, orb.times[:-1][None, :], orb.period / orb.segments
args = (nodes, tk, h, orb.p_values)
t = time.perf_counter()
smap = segment_map(model.system, orb.integrator, orb.steps_per_segment, compiled=True)
sens_c = smap.mapped("flow_sens", orb.segments)
smap.mapped("flow", orb.segments)(*args)
sens_c(*args)
build = time.perf_counter() - t
sens_vm = orb.segment_map.mapped("flow_sens", orb.segments)
def median(fun):
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fun(*args)
        times.append(time.perf_counter() - t)
    return statistics.median(times)
import orni_casadi
print(json.dumps({"code": orni_casadi.__file__, "compiled_build_s": build,
                  "sensitivity_vm_s": median(sens_vm), "sensitivity_compiled_s": median(sens_c)}))
"""


def _env(cache: str, code: Path | None) -> dict[str, str]:
    env = dict(os.environ, ORNI_CACHE_DIR=cache)
    if code is not None:
        env["PYTHONPATH"] = os.pathsep.join([str(code), env.get("PYTHONPATH", "")]).rstrip(
            os.pathsep)
    return env


def _timed(cmd: list[str], env: dict[str, str]) -> tuple[float, str]:
    # Run from the (empty) cache folder: `-m`/`-c` put the working directory first on the path,
    # which must not shadow the code chosen by PYTHONPATH.
    t = time.perf_counter()
    out = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True,
                         cwd=env["ORNI_CACHE_DIR"]).stdout
    return time.perf_counter() - t, out


def cold(repeats: int, old: Path | None) -> dict[str, float]:
    """Fresh-process measurements 4-6 (see the module docstring)."""
    res: dict[str, float] = {}
    codes = {"new": ROOT} | ({"old": old} if old is not None else {})
    cli = [sys.executable, "-m", "orni_casadi", "trim", str(PROBLEM), "--json"]
    times: dict[str, list[float]] = {k: [] for k in codes}
    for _ in range(repeats):
        for label, code in codes.items():  # alternate, so both see the same load
            with tempfile.TemporaryDirectory() as cache:
                times[label].append(_timed(cli, _env(cache, code))[0])
    for label in codes:
        res[f"cold_trim_{label}_s"] = statistics.median(times[label])
    if old is not None:
        res["cold_trim_new_over_old"] = res["cold_trim_new_s"] / res["cold_trim_old_s"]
    child = [sys.executable, "-c", _CHILD, str(PROBLEM), str(max(repeats, 3))]
    with tempfile.TemporaryDirectory() as cache:
        first = json.loads(_timed(child, _env(cache, ROOT))[1])
        second = json.loads(_timed(child, _env(cache, ROOT))[1])
    res["compiled_build_first_s"] = first["compiled_build_s"]
    res["compiled_build_second_s"] = second["compiled_build_s"]
    res["compiled_build_second_over_first"] = (second["compiled_build_s"]
                                               / first["compiled_build_s"])
    for label, code in codes.items():
        with tempfile.TemporaryDirectory() as cache:
            r = first if label == "new" else json.loads(_timed(child, _env(cache, code))[1])
        res[f"period_sensitivity_vm_{label}_s"] = r["sensitivity_vm_s"]
        res[f"period_sensitivity_compiled_{label}_s"] = r["sensitivity_compiled_s"]
        if label == "old":
            res["compiled_build_old_s"] = r["compiled_build_s"]
            assert Path(r["code"]).resolve().is_relative_to(old), r["code"]
    return res


def print_cold(res: dict[str, float]) -> None:
    print("fresh processes, same run")
    line = f"  cold `orni trim --json` (empty cache): {res['cold_trim_new_s']:.2f} s"
    if "cold_trim_old_s" in res:
        line += (f"; older code {res['cold_trim_old_s']:.2f} s; ratio new/old "
                 f"{res['cold_trim_new_over_old']:.2f}")
    print(line)
    print(f"  compiled segment maps, build: first process {res['compiled_build_first_s']:.2f} s"
          f", second process (disk cache) {res['compiled_build_second_s']:.3f} s; ratio "
          f"{res['compiled_build_second_over_first']:.3f}")
    for label in ("new", "old"):
        if f"period_sensitivity_vm_{label}_s" in res:
            print(f"  one period of sensitivities ({label} code): VM "
                  f"{1e3 * res[f'period_sensitivity_vm_{label}_s']:.1f} ms, compiled "
                  f"{1e3 * res[f'period_sensitivity_compiled_{label}_s']:.1f} ms")


def median_time(fun, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fun()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def one_period(system, nodes: np.ndarray, disc) -> float:
    """One period of sensitivities as a user times it: the orbit solve started at converged
    nodes with full steps (a single evaluation of the sensitivities, no iteration)."""
    t = time.perf_counter()
    find_periodic_orbit(system, nodes, discretization=disc, line_search=False)
    return time.perf_counter() - t


#: The goal of issue "speed at the limit" for the frequency branch, CPU seconds.
BRANCH_GOAL_S = 8.0


def branch(repeats: int, compiled: bool = False) -> dict:
    """CPU seconds of the frequency branch 3-8 Hz as ``orni continue`` runs it (warm); with
    ``compiled``, started from a trim on compiled segment maps (the branch keeps its grid)."""
    from orni_casadi.ornithopter.parametric.branches import continue_trim

    model = Ornithopter(load_problem(PROBLEM))
    lo, hi = 3.0, 8.0
    step = (hi - lo) / 100
    disc = shooting_from_numerics(model).with_(compiled=True) if compiled else None
    start = trim(model, discretization=disc) if compiled else None

    def run():
        return continue_trim(model, "frequency", bounds=(lo, hi), step=step, ds_max=4 * step,
                             max_steps=400, start=start)

    t = time.process_time()
    tb = run()
    first = time.process_time() - t
    times = []
    for _ in range(repeats):
        t = time.process_time()
        tb = run()
        times.append(time.process_time() - t)
    trims = []
    for _ in range(max(repeats, 3)):
        t = time.process_time()
        trim(model, discretization=disc)
        trims.append(time.process_time() - t)
    iters = sum(int(np.sum(h.iterations)) for h in tb.branches)
    return {"branch_first_cpu_s": first, "branch_cpu_s": min(times), "points": len(tb),
            "cpu_per_point_s": min(times) / len(tb), "newton_iterations": iters or None,
            "status": tb.status, "bifurcations": [(b.kind, float(b.value))
                                                  for b in tb.bifurcations],
            "trim_cpu_s": min(trims), "goal_s": BRANCH_GOAL_S, "compiled": compiled}


def print_branch(res: dict) -> None:
    print(f"frequency branch 3-8 Hz (orni continue ... --param frequency --min 3 --max 8)"
          f"{', compiled segment maps' if res['compiled'] else ''}, CPU s: warm "
          f"{res['branch_cpu_s']:.2f} s (first run {res['branch_first_cpu_s']:.2f}"
          f" s), {res['points']} points, {res['cpu_per_point_s']:.3f} s per point, status "
          f"{res['status']}; goal {res['goal_s']:g} s")
    print("  located: " + (", ".join(f"{k} at {v:.10g} Hz" for k, v in res["bifurcations"])
                           or "none"))
    print(f"  warm trim() at the default parameters: {res['trim_cpu_s']:.3f} s CPU")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--cold", action="store_true", help="add the fresh-process measurements")
    ap.add_argument("--old", type=Path, default=None,
                    help="with --cold: also run the package found at this path")
    ap.add_argument("--compiled", action="store_true",
                    help="with --branch: also the branch on compiled segment maps")
    ap.add_argument("--branch", action="store_true",
                    help="time only the frequency branch of `orni continue` (and a warm trim)")
    args = ap.parse_args()
    if args.branch:
        res = [branch(args.repeats)] + ([branch(args.repeats, compiled=True)]
                                        if args.compiled else [])
        if args.json:
            print(json.dumps(res, indent=2))
        for r in res if not args.json else []:
            print_branch(r)
        return
    # First builds are first builds: a private, empty compile cache for this run.
    cache = tempfile.TemporaryDirectory(prefix="orni-bench-cache-")
    os.environ["ORNI_CACHE_DIR"] = cache.name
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
    res["max_mean_difference"] = max(abs(getattr(tr, k) - getattr(tc, k)) for k in (
        "mean_U", "mean_airspeed", "mean_flight_path_angle_deg", "climb_rate", "mean_power",
        "mean_positive_power"))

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
    # Warm trims against one period of sensitivities as a user times it: the orbit solve
    # started at the converged nodes with full steps (one evaluation of them, no iteration).
    freq = float(model.params()[model.param_names.index("frequency")])
    moved = {step: model.system_with(frequency=(1.0 + step) * freq) for step in WARM_STEPS}
    for label, disc, ref in (("vm", shooting_from_numerics(model), tr),
                             ("compiled", compiled, tc)):
        nodes = ref.orbit.nodes
        cases = {"same": (None, ref.orbit)}
        for step, sys_ in moved.items():
            cases[f"new{step:g}"] = (sys_, ref.orbit)
            cases[f"new{step:g}_nodes"] = (sys_, ref.orbit.nodes)
        periods: list[float] = []
        for k, (sys_, guess) in cases.items():
            # Interleaved, so that both see the same load: a period, the warm trim, a period.
            ratios, warm_times = [], []
            for _ in range(args.repeats):
                before = one_period(system, nodes, disc)
                t = time.perf_counter()
                trim(model, system=sys_, guess=guess, discretization=disc)
                warm_times.append(time.perf_counter() - t)
                after = one_period(system, nodes, disc)
                periods += [before, after]
                ratios.append(warm_times[-1] / (0.5 * (before + after)))
            res[f"warm_{k}_{label}_s"] = statistics.median(warm_times)
            res[f"warm_{k}_{label}_over_period"] = statistics.median(ratios)
            res[f"warm_{k}_{label}_over_period_range"] = [min(ratios), max(ratios)]
        res[f"period_{label}_s"] = statistics.median(periods)
    for step, sys_ in moved.items():
        warm = trim(model, system=sys_, guess=tr.orbit)
        res[f"warm_new{step:g}_iterations"] = warm.orbit.iterations
        res[f"warm_new{step:g}_how"] = warm.guess_method
        res[f"warm_new{step:g}_nodes_iterations"] = trim(model, system=sys_,
                                                         guess=tr.orbit.nodes).orbit.iterations
    for k in ("rhs", "sensitivity", "orbit", "trim"):
        res[f"{k}_speedup"] = res[f"{k}_vm_s"] / res[f"{k}_compiled_s"]
    if args.cold:
        res.update(cold(args.repeats, args.old.resolve() if args.old else None))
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
    print("warm trims, as multiples of one period of sensitivities (find_periodic_orbit at "
          "the converged nodes, full steps, timed just before and after each trim): median "
          "(range)")
    print(f"  {'':<46}{'VM':>24}{'compiled':>26}")
    print(f"  {'one period of sensitivities':<46}{1e3 * res['period_vm_s']:>13.1f} ms"
          f"{1e3 * res['period_compiled_s']:>15.1f} ms")
    rows = [("same", "same parameters, guess=orbit")]
    for step in WARM_STEPS:
        rows += [(f"new{step:g}", f"frequency +{100 * step:g} %, guess=neighbour orbit"),
                 (f"new{step:g}_nodes", f"frequency +{100 * step:g} %, guess=its nodes")]
    for k, label in rows:
        print(f"  {label:<46}" + "".join(
            f"{1e3 * res[f'warm_{k}_{c}_s']:>7.1f} ms {res[f'warm_{k}_{c}_over_period']:>4.1f}x"
            f" ({res[f'warm_{k}_{c}_over_period_range'][0]:.1f}-"
            f"{res[f'warm_{k}_{c}_over_period_range'][1]:.1f})" + ("  " if c == "vm" else "")
            for c in ("vm", "compiled")))
    for step in WARM_STEPS:
        print(f"  frequency +{100 * step:g} %: {res[f'warm_new{step:g}_iterations']} Newton "
              f"iterations from the neighbour orbit ({res[f'warm_new{step:g}_how']}), "
              f"{res[f'warm_new{step:g}_nodes_iterations']} from its nodes")
    print(f"first trim (builds Functions): VM {res['vm_first_trim_s']:.1f} s, compiled "
          f"{res['compiled_first_trim_s']:.1f} s (includes the C compilation)")
    print(f"VM and compiled: nodes agree to {res['max_node_difference']:.1e}, cycle means to "
          f"{res['max_mean_difference']:.1e}")
    if args.cold:
        print_cold(res)


if __name__ == "__main__":
    main()
