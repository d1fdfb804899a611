"""Benchmark of ornithopter sweeps on Dask: speed-up of 2 workers over 1, per-point cost on a
worker against the same warm trims in a plain loop, warm against cold starts, Dask overhead.

All ratios come from one run (the machine's load changes between runs). The workers are
warmed up first (model built and one trim solved, as any worker is after its first point), so
the sweep timings compare solving, not start-up; the start-up is reported separately.

    python scripts/bench_sweep.py [--grid frequency=4.5:5.5:6 --grid delta_e=-6:-3:4]
                                  [--compiled] [--repeat 1] [--json]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from orni_casadi.ornithopter.cli_sweep import parse_grid_flag, to_si  # noqa: E402
from orni_casadi.ornithopter.sweep_task import OrnithopterSweep  # noqa: E402
from orni_casadi.sweep import Grid, sweep  # noqa: E402
from orni_casadi.sweep.engine import SINGLE_THREAD_ENV, run_batch, worker_solver  # noqa: E402


def _warm_up(task) -> float:
    """Build this process's solver and solve the nominal point once (a worker's first point)."""
    t = time.perf_counter()
    solver, _, _ = worker_solver(task)
    solver.solve({}, None)
    return time.perf_counter() - t


def _plain_loop(task, grid: Grid, info, *, cold: bool) -> tuple[float, list[float], list]:
    """The sweep's batches in this process, in the same order with the same warm starts."""
    rows, secs = [], []
    t = time.perf_counter()
    for b in grid.batches(info.nominal):
        if cold:
            b = type(b)(b.id, b.indices, b.values, tuple(None for _ in b.indices))
        out = run_batch(task, b, grid.names, info)
        rows += list(zip(b.indices, out["rows"], strict=True))
        secs += out["timings"]["point_seconds"]
    return time.perf_counter() - t, secs, [r for _, r in sorted(rows, key=lambda ir: ir[0])]


def _pool(task, grid: Grid, info, workers: int) -> tuple[float, list[float]]:
    """The same batches on a plain process pool (no Dask): the cost of sharing the cores."""
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    ctx = mp.get_context("spawn")
    with ProcessPoolExecutor(workers, mp_context=ctx, initializer=_warm_up,
                             initargs=(task,)) as pool:
        list(pool.map(_noop, range(workers)))  # every process warmed up before timing
        t = time.perf_counter()
        batches = grid.batches(info.nominal)
        n = len(batches)
        outs = list(pool.map(run_batch, [task] * n, batches, [grid.names] * n, [info] * n))
        wall = time.perf_counter() - t
    return wall, [s for o in outs for s in o["timings"]["point_seconds"]]


def _noop(_: int) -> None:
    time.sleep(0.5)


def _dask(task, grid: Grid, workers: int) -> dict:
    from distributed import Client, LocalCluster

    t0 = time.perf_counter()
    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                           dashboard_address=None, env=dict(SINGLE_THREAD_ENV))
    client = Client(cluster)
    try:
        t_start = time.perf_counter() - t0
        warm = client.run(_warm_up, task)
        t = time.perf_counter()
        res = sweep(task, grid, client=client, progress=False)
        wall = time.perf_counter() - t
    finally:
        client.close()
        cluster.close()
    assert res.complete
    return {"workers": workers, "cluster_start_s": t_start,
            "warm_up_s": sorted(warm.values()), "sweep_s": wall,
            "point_s_on_worker": res.point_seconds, "table": res.table}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--problem", default=str(ROOT / "problems" / "dietl_garcia_2008.toml"))
    p.add_argument("--grid", action="append", default=None,
                   help="NAME=START:STOP:COUNT in the problem file's units")
    p.add_argument("--compiled", action="store_true")
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    flags = args.grid or ["frequency=4.5:5.5:6", "delta_e=-6:-3:4"]
    task = OrnithopterSweep.from_file(args.problem, compiled=args.compiled)
    problem = task.problem()
    axes = {}
    for g in flags:
        name, a, b, n = parse_grid_flag(g)
        axes[name] = np.linspace(a, b, n) * to_si(problem, name)[0]
    grid = Grid(axes)
    info = task.info()
    n = len(grid)
    print(f"[bench] {n} points ({' x '.join(flags)}), compiled={args.compiled}",
          file=sys.stderr)

    t_build = _warm_up(task)
    loop_s, loop_pts, loop_rows = _plain_loop(task, grid, info, cold=False)
    cold_s, cold_pts, _ = _plain_loop(task, grid, info, cold=True)
    print(f"[bench] plain loop: warm {loop_s:.2f} s, cold {cold_s:.2f} s", file=sys.stderr)
    pool_s, pool_pts = _pool(task, grid, info, 2)
    print(f"[bench] process pool of 2 (no Dask): {pool_s:.2f} s", file=sys.stderr)
    one = _dask(task, grid, 1)
    print(f"[bench] dask 1 worker: {one['sweep_s']:.2f} s", file=sys.stderr)
    two = _dask(task, grid, 2)
    print(f"[bench] dask 2 workers: {two['sweep_s']:.2f} s", file=sys.stderr)
    # The same rows whatever ran them (same batches, same warm starts).
    for r in (one, two):
        got = r.pop("table")
        ref = np.array([row["mu1_re"] for row in loop_rows])
        if not np.allclose(got["mu1_re"].to_numpy(), ref, rtol=0, atol=1e-9, equal_nan=True):
            print("[bench] WARNING: the Dask rows differ from the plain loop's", file=sys.stderr)

    loop_pt = float(np.mean(loop_pts))
    out = {
        "points": n, "grid": flags, "compiled": args.compiled,
        "first_build_and_trim_s": t_build,
        "plain_loop_warm_s": loop_s, "plain_loop_warm_point_s": loop_pt,
        "plain_loop_cold_s": cold_s, "plain_loop_cold_point_s": float(np.mean(cold_pts)),
        "dask_1": one, "dask_2": two,
        "points_per_second_per_worker": 1.0 / two["point_s_on_worker"],
        "speedup_2_over_1": one["sweep_s"] / two["sweep_s"],
        "worker_point_over_loop_point": two["point_s_on_worker"] / loop_pt,
        "worker_point_over_loop_point_1": one["point_s_on_worker"] / loop_pt,
        "pool_2_s": pool_s, "pool_2_point_s": float(np.mean(pool_pts)),
        "worker_point_over_pool_point": two["point_s_on_worker"] / float(np.mean(pool_pts)),
        "dask_2_over_pool_2": two["sweep_s"] / pool_s,
        "cold_over_warm": float(np.mean(cold_pts)) / loop_pt,
        "dask_1_over_plain_loop": one["sweep_s"] / loop_s,
    }
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        print(f"points                             {n}")
        print(f"plain loop, warm starts            {loop_s:7.2f} s  ({loop_pt:.3f} s/point)")
        print(f"plain loop, cold starts            {cold_s:7.2f} s  "
              f"({out['plain_loop_cold_point_s']:.3f} s/point, "
              f"{out['cold_over_warm']:.2f}x warm)")
        print(f"process pool of 2, no Dask         {pool_s:7.2f} s  "
              f"({out['pool_2_point_s']:.3f} s/point: two processes sharing the cores)")
        for r in (one, two):
            print(f"dask {r['workers']} worker(s)                   {r['sweep_s']:7.2f} s  "
                  f"({r['point_s_on_worker']:.3f} s/point on a worker; cluster start "
                  f"{r['cluster_start_s']:.1f} s, warm-up {max(r['warm_up_s']):.1f} s)")
        print(f"speed-up 2 workers over 1          {out['speedup_2_over_1']:7.2f}x")
        print(f"per-point cost on a worker / loop  {out['worker_point_over_loop_point']:7.2f}x "
              f"(2 workers), {out['worker_point_over_loop_point_1']:.2f}x (1 worker)")
        print(f"per-point cost, dask 2 / pool of 2 {out['worker_point_over_pool_point']:7.2f}x "
              f"(Dask's own overhead at equal load); wall {out['dask_2_over_pool_2']:.2f}x")
        print(f"dask 1 worker / plain loop         {out['dask_1_over_plain_loop']:7.2f}x")
        print(f"points per second per worker       {out['points_per_second_per_worker']:7.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
