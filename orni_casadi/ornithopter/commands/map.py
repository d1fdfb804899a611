"""``orni map``: the stability map of a design plane of an ornithopter problem, on Dask.

Registered in ``pyproject.toml`` under the ``orni.commands`` entry points. The two axes are
given as ``NAME=START:STOP:COUNT`` in the problem file's units (parsed as ``orni sweep``'s
``--grid``); the output folder (written atomically) holds ``map.json`` (grid in file units,
the fields, the boundary curves with their kind and status, provenance), ``table.parquet``
(the sweep's table, SI) and ``map.png``.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import asdict

import numpy as np

from ...cli import Command, add_output_folder, emit_json, progress
from ...errors import InputError
from ...progress import Progress
from .common import problem_arguments

__all__ = ["MAP", "axis_flag"]

#: Most points of one map from the command line (each is a trim).
MAX_MAP_POINTS = 250_000


def axis_flag(problem, text: str, flag: str) -> tuple[str, np.ndarray]:
    """One axis of the plane from ``NAME=START:STOP:COUNT`` (file units) as SI values.

    Parameters
    ----------
    problem : Problem
        The problem (its parameters and their units).
    text : str
        The flag's value.
    flag : str
        The flag (``--x`` or ``--y``), for the messages.

    Returns
    -------
    name : str
        The parameter.
    values : ndarray
        ``COUNT`` values from START to STOP [SI].

    Raises
    ------
    InputError
        A malformed value, an unknown parameter, fewer than 2 values, START ≥ STOP.
    """
    from .common import to_si
    from .sweep import parse_grid_flag

    name, start, stop, count = parse_grid_flag(text, flag)
    factor, _unit = to_si(problem, name, flag=flag)
    if count < 2:
        raise InputError(f"{flag} {name}: a map needs COUNT >= 2, got {count}")
    if not start < stop:
        raise InputError(f"{flag} {name}: expected START < STOP, got {text!r}")
    return name, np.linspace(start, stop, count) * factor


def _setup(p: argparse.ArgumentParser) -> None:
    problem_arguments(p)
    p.add_argument("--x", required=True, metavar="NAME=START:STOP:COUNT",
                   help="the horizontal axis, in the problem file's units, e.g. delta_e=4:12:9")
    p.add_argument("--y", required=True, metavar="NAME=START:STOP:COUNT",
                   help="the vertical axis (grid lines run along it; put a parameter in "
                        "which the trim folds here, e.g. frequency=3.5:7.5:11)")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, default=None,
                       help="worker processes of the local Dask cluster (default: CPUs)")
    where.add_argument("--scheduler", default=None, metavar="ADDRESS",
                       help="an existing Dask scheduler, e.g. tcp://scheduler:8786")
    p.add_argument("--no-boundary", action="store_true",
                   help="do not locate and trace the boundary curves")
    p.add_argument("--max-locations", type=int, default=None, metavar="N",
                   help="most one-parameter continuations that locate boundary points "
                        "(default: one per grid line, nx + ny; spread over the boundary)")
    p.add_argument("--compiled", action="store_true",
                   help="compiled segment maps (loaded from the on-disk cache on each worker)")
    add_output_folder(p, required=True, help="output folder (map.json, table, map.png)")
    p.add_argument("--allow-failures", action="store_true",
                   help="exit 0 when some points have no trim (default: exit 1 with the count)")


def _run(args: argparse.Namespace) -> int:
    """Stability map of a design plane: trims and Floquet stability on Dask, boundaries."""
    from ...io import check_output_folder
    from ..model.params import load_problem
    from ..parametric.stability_map import MAP_OUTPUTS, stability_map, write_map
    from .flags import check_flag
    from .sweep import check_grid_values, failure_exit

    started = time.perf_counter()
    check_flag(args.workers, "--workers", lo=1, hi=1024, integer=True)
    check_flag(args.max_locations, "--max-locations", lo=0, hi=100_000, integer=True)
    check_output_folder(args.out, force=args.force, command="orni map", owned=MAP_OUTPUTS)
    problem = load_problem(args.problem)
    x = axis_flag(problem, args.x, "--x")
    y = axis_flag(problem, args.y, "--y")
    if x[0] == y[0]:
        raise InputError(f"--x/--y: the same parameter {x[0]!r} on both axes")
    check_grid_values(problem, {x[0]: x[1]}, flag="--x")
    check_grid_values(problem, {y[0]: y[1]}, flag="--y")
    check_grid_values(problem, {x[0]: x[1], y[0]: y[1]}, flag="--x/--y")
    if x[1].size * y[1].size > MAX_MAP_POINTS:
        raise InputError(f"--x/--y: {x[1].size * y[1].size} points; at most {MAX_MAP_POINTS}")
    progress(f"[orni] map of {problem.name}: {x[0]} ({x[1].size}) x {y[0]} ({y[1].size}) = "
             f"{x[1].size * y[1].size} trims", quiet=args.quiet)
    # the map's lines as [orni] lines, the sweeps' bars on stderr as before
    say = None if args.quiet else Progress(lambda m: progress(f"[orni] {m}"), bars=True)
    sm = stability_map(args.problem, x, y, workers=args.workers, scheduler=args.scheduler,
                       boundary=not args.no_boundary, progress=say, compiled=args.compiled,
                       max_locations=args.max_locations)
    settings = {"flags": {k: v for k, v in vars(args).items() if not callable(v)},
                "numerics": asdict(problem.numerics)}
    doc = write_map(sm, args.out, command="orni map", problem=args.problem, settings=settings,
                    force=args.force)
    if args.json:
        emit_json(doc)
    elif not args.quiet:
        c = doc["counts"]
        kinds = ", ".join(f"{b['kind']} ({b['status']}, {len(b['points'])} points)"
                          for b in doc["boundaries"]) or "none traced"
        progress(f"[orni] {c['converged']}/{c['points']} trims, {c['stable']} stable, "
                 f"{c['valid']} inside the validity envelope, {c['stable_and_valid']} both; "
                 f"boundaries: {kinds}; {len(doc['located_points'])} special points located; "
                 f"{time.perf_counter() - started:.1f} s; {args.out}/map.png")
    if not sm.sweep.complete:
        print(f"orni map: incomplete sweep: {'; '.join(sm.sweep.errors[:3])}", file=sys.stderr)
        return 1
    if not sm.converged.any():
        print("orni map: no trim converged anywhere in the plane", file=sys.stderr)
        return 1
    return failure_exit("map", sm.sweep.table, allow=args.allow_failures)


MAP = Command(_setup, _run)
