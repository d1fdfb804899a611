"""``orni sweep``: trim and Floquet stability over a grid of an ornithopter problem's values.

Grid values are given in the problem file's units (``delta_e`` in degrees); the table and the
Python API are SI (radians). The output folder holds ``table.parquet`` (one row per point),
``sweep.json`` (counts, grid, timings, provenance), the map figures and ``checkpoint/`` (one
file per finished batch). The checkpoint is written into the output folder as batches finish,
outside the temporary folder of the final commit, and hard-linked into the committed folder,
so a run killed at any moment leaves it for the next run, which recomputes only what is missing.
"""

from __future__ import annotations

import argparse
import math
import os
import re
import sys
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np

from ...cli import Command, add_output_folder, emit_json, progress
from ...errors import InputError
from .common import to_si

__all__ = ["SWEEP", "SWEEP_OUTPUTS", "check_grid_values", "failure_exit", "parse_grid_flag",
           "to_si"]

#: What ``orni sweep`` writes into its folder (an earlier sweep's folder may be replaced).
SWEEP_OUTPUTS = ("table.parquet", "sweep.json", "fig_*.png", "manifest.json", "checkpoint")
#: Most points of one sweep from the command line.
MAX_POINTS = 1_000_000
_GRID = re.compile(r"^\s*([A-Za-z_][A-Za-z0-9_]*)\s*=\s*([^:]+):([^:]+):([^:]+)\s*$")


def parse_grid_flag(text: str, flag: str = "--grid") -> tuple[str, float, float, int]:
    """``NAME=START:STOP:COUNT`` as (name, start, stop, count).

    Parameters
    ----------
    text : str
        The flag's value.
    flag : str
        The flag's name in the messages (``--grid``, ``--x``, …).

    Returns
    -------
    tuple
        The name, the first and last values (file units) and the number of values.

    Raises
    ------
    InputError
        A malformed value, a non-finite bound, a count not a positive integer.
    """
    m = _GRID.match(text)
    if not m:
        raise InputError(f"{flag}: expected NAME=START:STOP:COUNT (e.g. frequency=4:6:9), "
                         f"got {text!r}")
    name, a, b, c = m.groups()
    try:
        start, stop = float(a), float(b)
    except ValueError as exc:
        raise InputError(f"{flag} {name}: START and STOP must be numbers, got {text!r}") from exc
    if not (math.isfinite(start) and math.isfinite(stop)):
        raise InputError(f"{flag} {name}: START and STOP must be finite, got {text!r}")
    try:
        count = int(c)
    except ValueError as exc:
        raise InputError(f"{flag} {name}: COUNT must be a positive integer, got {c!r}") from exc
    if count < 1 or count > MAX_POINTS:
        raise InputError(f"{flag} {name}: COUNT must be a positive integer <= {MAX_POINTS}, "
                         f"got {count}")
    if count == 1 and start != stop:
        raise InputError(f"{flag} {name}: COUNT 1 needs START = STOP, got {text!r}")
    if count > 1 and start == stop:
        raise InputError(f"{flag} {name}: START = STOP needs COUNT 1, got {text!r}")
    return name, start, stop, count


def check_grid_values(problem, axes: dict[str, np.ndarray], flag: str = "--grid") -> None:
    """Refuse a grid with a value the problem file would refuse, before any work.

    Every axis's first and last values, and every corner of the grid's box (for the rules
    that tie two keys, such as two wings lighter than the vehicle), are checked by
    :meth:`Problem.check_values <.model.params.Problem.check_values>`.

    Parameters
    ----------
    problem : Problem
        The problem.
    axes : dict name -> array
        The grid's values by parameter [SI].
    flag : str
        The flag, for the message.

    Raises
    ------
    InputError
        Naming the flag, the key and the rule.
    """
    import itertools

    ends = {n: sorted({float(np.min(v)), float(np.max(v))}) for n, v in axes.items()}
    for name, vals in ends.items():
        for v in vals:
            problem.check_values({name: v}, what=f"{flag} {name}")
    if len(ends) > 1:
        for corner in itertools.product(*ends.values()):
            problem.check_values(dict(zip(ends, corner, strict=True)), what=flag)


def _setup(p: argparse.ArgumentParser) -> None:
    p.add_argument("problem", help="problem file (TOML), e.g. problems/dietl_garcia_2008.toml")
    p.add_argument("--grid", action="append", required=True, metavar="NAME=START:STOP:COUNT",
                   help="one axis of the grid, in the problem file's units (repeat for a "
                        "product grid; the last one is the direction of the batches)")
    add_output_folder(p, required=True, help="output folder (table, figures, checkpoint)")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, default=None,
                       help="worker processes of the local Dask cluster (default: CPUs)")
    where.add_argument("--scheduler", default=None, metavar="ADDRESS",
                       help="an existing Dask scheduler, e.g. tcp://scheduler:8786")
    p.add_argument("--compiled", action="store_true",
                   help="compiled segment maps (loaded from the on-disk cache on each worker)")
    p.add_argument("--no-resume", action="store_true",
                   help="start afresh (default: reuse the checkpoint's finished points)")
    p.add_argument("--allow-failures", action="store_true",
                   help="exit 0 when some points have no trim (default: exit 1 with the count)")
    p.add_argument("--json", action="store_true", help="print sweep.json on stdout")
    p.add_argument("--quiet", action="store_true", help="no progress bar on stderr")


def _figures(res, problem, axes: list[str], factors: list[float], units: list[str],
             folder: Path) -> dict[str, str]:
    from ...sweep.figures import plot_sweep

    if len(axes) not in (1, 2) or not res.complete or not res.table["converged"].any():
        return {}
    labels = [f"{a} [{u}]" if u else a for a, u in zip(axes, units, strict=True)]
    scales = [1.0 / f for f in factors]
    specs = [("fig_spectral_radius.png", "spectral_radius", 1.0, "spectral radius max |μ|",
              "spectral radius (black: |μ| = 1)"),
             ("fig_flight_path_angle.png", "mean_flight_path_angle_deg", 0.0,
              "mean flight-path angle [deg]", "mean flight-path angle (black: level flight)"),
             ("fig_mean_power.png", "mean_power", None, "mean power [W]", "mean power")]
    out = {}
    for name, col, level, label, title in specs:
        if col not in res.table:
            continue
        plot_sweep(res.table, axes, col, folder / name, level=level, label=label,
                   axis_labels=labels, scales=scales, title=f"{problem.name}: {title}")
        out[name] = title
    return out


def _run(args: argparse.Namespace) -> int:
    """Trim and Floquet stability over a grid of the problem's values, on Dask workers."""
    from ...io import (
        MANIFEST,
        check_output_folder,
        commit_folder,
        with_provenance,
        write_json_atomic,
    )
    from ...sweep import Grid, sweep
    from ...sweep.store import link_tree
    from ..parametric.sweep_task import OrnithopterSweep
    from .flags import check_flag

    started = time.perf_counter()
    check_flag(args.workers, "--workers", lo=1, hi=1024, integer=True)
    axes_spec = [parse_grid_flag(g) for g in args.grid]
    names = [a[0] for a in axes_spec]
    if len(set(names)) != len(names):
        raise InputError(f"--grid: a parameter is given twice ({names})")
    total = int(np.prod([a[3] for a in axes_spec]))
    if total > MAX_POINTS:
        raise InputError(f"--grid: {total} points; at most {MAX_POINTS}")
    out = check_output_folder(args.out, force=args.force, command="orni sweep",
                              owned=SWEEP_OUTPUTS)
    task = OrnithopterSweep.from_file(args.problem, compiled=args.compiled)
    problem = task.problem()
    factors, units, axes, grid_json = [], [], {}, {}
    for name, start, stop, count in axes_spec:
        f, unit = to_si(problem, name)
        vals = np.linspace(start, stop, count)
        factors.append(f)
        units.append(unit)
        axes[name] = vals * f
        grid_json[name] = {"start": start, "stop": stop, "count": count, "unit": unit,
                           "to_si": f, "values": vals.tolist()}
    check_grid_values(problem, axes)
    grid = Grid(axes)
    # The checkpoint lives in the output folder itself (not in the temporary folder of the
    # final commit), under an orni manifest, so that a killed run leaves it for the next one.
    if not (out / MANIFEST).exists():
        from ... import __version__

        out.mkdir(parents=True, exist_ok=True)
        write_json_atomic(out / MANIFEST, {"schema_version": 1, "orni_casadi": __version__,
                                           "command": "orni sweep", "status": "running",
                                           "files": []})
    ckpt = out / "checkpoint"
    client = None
    if args.scheduler:
        from distributed import Client

        progress(f"[orni] connecting to the Dask scheduler at {args.scheduler}",
                 quiet=args.quiet)
        try:
            client = Client(args.scheduler, timeout="20s")
        except (OSError, TimeoutError, ValueError, TypeError) as exc:
            raise InputError(f"--scheduler: cannot connect to {args.scheduler!r} ({exc}); "
                             "expected an address such as tcp://host:8786") from None
    progress(f"[orni] sweep of {problem.name}: {len(grid)} points "
             f"({' x '.join(str(a[3]) for a in axes_spec)}), checkpoint {ckpt}/",
             quiet=args.quiet)
    try:
        res = sweep(task, grid, client=client, workers=args.workers, checkpoint=ckpt,
                    resume=not args.no_resume, progress=not args.quiet)
    except KeyboardInterrupt:
        done = len(list(ckpt.glob("batch-*.json")))
        points = len(list(ckpt.glob("point-*.json")))
        print(f"orni sweep: interrupted; {done} finished batches and {points} finished points "
              f"of unfinished ones are kept in {ckpt}/ (re-run the same command to resume)",
              file=sys.stderr)
        raise
    finally:
        if client is not None:
            client.close()
    status = "complete" if res.complete else "incomplete"
    summary = {
        "complete": res.complete, "points": len(grid), "rows": len(res.table),
        "computed": res.computed, "reused": res.reused, "failed": res.failed,
        "converged": int(res.table["converged"].sum()) if len(res.table) else 0,
        "stable": int(res.table["stable"].sum()) if len(res.table) else 0,
        "errors": res.errors, "grid": grid_json,
        "grid_order": "C order of the --grid flags; table values in SI units (radians)",
        "columns": list(res.table.columns), "table": "table.parquet",
        "checkpoint": "checkpoint/",
        "cluster": ({"scheduler": args.scheduler} if args.scheduler
                    else {"local_workers": args.workers or os.cpu_count()}),
        "timings": {"sweep_seconds": res.seconds, "point_seconds_mean": res.point_seconds,
                    "build_seconds": res.build_seconds},
    }
    # the live checkpoint is this command's (it is committed as a linked copy)
    with commit_folder(out, force=args.force, command="orni sweep", owned=SWEEP_OUTPUTS,
                       status=lambda: status, also_owned=lambda o: ["checkpoint"]) as tmp:
        res.table.to_parquet(tmp / "table.parquet", index=False)
        figures = _figures(res, problem, list(axes), factors, units, tmp)
        summary["figures"] = sorted(figures)
        summary["timings"]["total_seconds"] = time.perf_counter() - started
        doc = with_provenance(summary, command="orni sweep", problem=args.problem,
                              settings={"flags": {k: v for k, v in vars(args).items()
                                                  if not callable(v)},
                                        "numerics": asdict(problem.numerics)})
        write_json_atomic(tmp / "sweep.json", doc)
        link_tree(ckpt, tmp / "checkpoint")
    if args.json:
        emit_json(doc)
    elif not args.quiet:
        progress(f"[orni] {status}: {len(res.table)}/{len(grid)} rows ({res.failed} failed), "
                 f"computed {res.computed}, reused {res.reused}, "
                 f"{time.perf_counter() - started:.1f} s; {out}/table.parquet")
    if not res.complete:
        print(f"orni sweep: incomplete ({len(grid) - len(res.table)} points without a row): "
              + "; ".join(res.errors[:3]) + f"; re-run to resume from {ckpt}/",
              file=sys.stderr)
        return 1
    return failure_exit("sweep", res.table, allow=args.allow_failures)


def failure_exit(command: str, table, *, allow: bool) -> int:
    """Exit code of a finished sweep or map: 1 (with the count and the first reasons) when
    points have no trim, unless ``allow`` (``--allow-failures``); the count of points
    outside the validity envelope is printed either way.

    Parameters
    ----------
    command : str
        ``"sweep"`` or ``"map"``, for the messages.
    table : pandas.DataFrame
        The sweep's table (``converged``, ``message``, optionally ``valid``).
    allow : bool
        Points without a trim are accepted (exit 0).
    """
    failed = table[~table["converged"]] if len(table) else table
    if "valid" in table and len(table):
        invalid = int((table["converged"] & (table["valid"] < 0.5)).sum())
        if invalid:
            print(f"orni {command}: {invalid} of {len(table)} trims are outside the validity "
                  "envelope (valid = 0, validity_reasons in the table)", file=sys.stderr)
    if len(failed) == 0:
        return 0
    reasons = sorted({str(m) for m in failed["message"]})[:2]
    print(f"orni {command}: {len(failed)} of {len(table)} points have no trim ("
          + "; ".join(reasons) + ")" + ("" if allow else "; --allow-failures accepts that"),
          file=sys.stderr)
    return 0 if allow else 1


SWEEP = Command(_setup, _run)
