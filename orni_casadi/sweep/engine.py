"""The sweep engine: batches of grid points on Dask workers, checkpointed as they finish.

By default :func:`sweep` starts a :class:`distributed.LocalCluster` of single-threaded worker
processes on this machine and closes it at the end; ``client=`` takes a
:class:`distributed.Client` of any cluster (``Client("tcp://scheduler:8786")``) with no other
change. Processes, not threads: each solve runs in its own interpreter (CasADi's solvers are not
thread-safe), with the BLAS/OpenMP thread pools pinned to one thread.

Each worker process builds the task's :class:`~orni_casadi.sweep.task.PointSolver` once (a
per-process cache keyed by the task's fingerprint) and reuses it for every batch it gets. A
batch is solved in order with warm starts from the neighbour's orbit; each finished batch is
written to the checkpoint at once by the client, so a killed sweep loses at most the batches in
flight. A worker that dies is replaced by Dask and its batch re-run elsewhere; a point that
fails (no convergence, a non-finite simulation, any error in its solve) becomes a row with
``converged=False`` and the message.
"""

from __future__ import annotations

import math
import os
import sys
import time
import traceback
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputError
from ..progress import QUIET, Progress, as_progress
from .grid import Batch, Grid, as_grid
from .store import Checkpoint, round_trip
from .task import PointSolver, SweepTask, TaskInfo, failed_row, multiplier_columns

__all__ = ["SweepResult", "local_cluster", "run_batch", "sweep", "worker_solver"]

#: Environment of the worker processes started by :func:`sweep`: one BLAS/OpenMP thread each.
SINGLE_THREAD_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1",
                     "MKL_NUM_THREADS": "1", "VECLIB_MAXIMUM_THREADS": "1",
                     "NUMEXPR_NUM_THREADS": "1"}

# ------------------------------------------------------------------ worker-process side
#: The point solvers built in this process, by task fingerprint (one build per process).
_SOLVERS: dict[str, tuple[PointSolver, float]] = {}


def _pin_threads() -> None:
    for k, v in SINGLE_THREAD_ENV.items():
        os.environ.setdefault(k, v)
    try:  # the pools of a library already loaded (on a cluster started elsewhere)
        from threadpoolctl import threadpool_limits

        threadpool_limits(1)
    except ImportError:
        pass


def worker_solver(task: SweepTask) -> tuple[PointSolver, float, bool]:
    """This process's solver of ``task``, built on the first call.

    Parameters
    ----------
    task : SweepTask
        The task.

    Returns
    -------
    solver : PointSolver
        The cached solver.
    build_seconds : float
        How long its build took.
    built_now : bool
        Whether this call built it.
    """
    key = task.fingerprint()
    if key in _SOLVERS:
        solver, secs = _SOLVERS[key]
        return solver, secs, False
    _pin_threads()
    t = time.perf_counter()
    solver = task.build()
    secs = time.perf_counter() - t
    _SOLVERS[key] = (solver, secs)
    return solver, secs, True


def _error_message(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def run_batch(task: SweepTask, batch: Batch, names: tuple[str, ...], info: TaskInfo,
              checkpoint: str | None = None,
              finished: Mapping[int, tuple[dict, Any]] | None = None) -> dict:
    """Solve the points of one batch in order (runs on a worker).

    Parameters
    ----------
    task : SweepTask
        The task (its solver is built once per process).
    batch : Batch
        The points, their solve order and warm starts.
    names : tuple of str
        The grid's parameter names (the order of ``batch.values``).
    info : TaskInfo
        The task's columns (for the rows of failed points).
    checkpoint : str, optional
        The checkpoint folder: each point is written there as it finishes
        (:func:`.store.write_point`), so a kill loses only the point in flight.
    finished : mapping index -> (row, warm start), optional
        Points of this batch finished by an earlier run: taken as they are, and their warm
        starts passed on.

    Returns
    -------
    dict
        ``rows`` (in the order of ``batch.indices``), ``reused`` (points taken from
        ``finished``) and ``timings`` (seconds per computed point, the build time if this
        batch built the solver, the worker's process id).
    """
    from .store import write_point

    finished = dict(finished or {})
    solver = None
    build_secs, built = 0.0, False
    rows: list[dict] = []
    warms: list[Any] = []
    seconds: list[float] = []
    reused = 0
    for index, values, warm_from in zip(batch.indices, batch.values, batch.warm_from,
                                        strict=True):
        if index in finished:
            row, offer = finished[index]
            rows.append(dict(row))
            warms.append(offer)
            reused += 1
            continue
        if solver is None:
            solver, build_secs, built = worker_solver(task)
        point = dict(zip(names, values, strict=True))
        warm = None if warm_from is None else warms[warm_from]
        t = time.perf_counter()
        try:
            row, offer = solver.solve(point, warm)
        except Exception as exc:  # a failed point is a row, never a failed sweep
            row = failed_row(_error_message(exc), info.state_names, info.means)
            offer = None
        seconds.append(time.perf_counter() - t)
        # An unconverged point passes on its own warm start (the last good orbit).
        if offer is None and warm is not None:
            offer = warm
        rows.append({**point, **row})
        warms.append(offer)
        if checkpoint is not None and len(rows) < len(batch.indices):
            write_point(checkpoint, index, values, rows[-1], offer)
    return {"rows": rows, "reused": reused,
            "timings": {"point_seconds": seconds,
                        "build_seconds": build_secs if built else 0.0,
                        "built": built, "pid": os.getpid()}}


# ------------------------------------------------------------------------ client side
@dataclass(frozen=True, eq=False)
class SweepResult:
    """The outcome of a sweep: the table, how much was computed or reused, and timings.

    Attributes
    ----------
    table : pandas.DataFrame
        One row per point (grid order): the grid parameters, then ``converged``,
        ``message``, ``iterations``, ``period``, ``x0_<state>``, ``mu<k>_re``/``mu<k>_im``
        (largest modulus first), ``spectral_radius``, ``stable`` and the task's means.
        Points of unfinished batches (an incomplete sweep) are missing.
    grid : Grid
        The grid.
    computed, reused : int
        Points computed in this run, and taken from the checkpoint.
    failed : int
        Rows with ``converged=False``.
    complete : bool
        Whether every point has a row.
    errors : list of str
        Why batches did not finish (an incomplete sweep).
    seconds : float
        Wall-clock time of the run.
    point_seconds : float
        Mean solve time of a point computed in this run, on its worker (NaN if none).
    build_seconds : list of float
        Build times of the solvers built in this run (one per worker process that built).
    checkpoint : Path or None
        The checkpoint folder.
    """

    table: Any
    grid: Grid
    computed: int
    reused: int
    failed: int
    complete: bool
    errors: list[str] = field(default_factory=list)
    seconds: float = math.nan
    point_seconds: float = math.nan
    build_seconds: list[float] = field(default_factory=list)
    checkpoint: Path | None = None

    @property
    def total(self) -> int:
        """Number of points of the grid."""
        return len(self.grid)

    def to_xarray(self) -> Any:
        """The table as an :class:`xarray.Dataset` with the grid parameters as coordinates.

        Returns
        -------
        xarray.Dataset
            Every column not a grid parameter as a variable over the grid's axes.

        Raises
        ------
        InputError
            For a list of points (not a full grid) or an incomplete sweep.
        """
        import xarray as xr

        if not self.grid.is_product:
            raise InputError("to_xarray: the grid is a list of points, not a full grid; use "
                             "the table")
        if not self.complete:
            raise InputError("to_xarray: the sweep is incomplete (resume it first)")
        names = list(self.grid.names)
        return xr.Dataset.from_dataframe(self.table.set_index(names))

    def __repr__(self) -> str:
        state = "complete" if self.complete else "INCOMPLETE"
        return (f"SweepResult({state}, {len(self.table)}/{self.total} points, "
                f"{self.failed} failed, computed {self.computed}, reused {self.reused}, "
                f"{self.seconds:.3g} s)")


def _columns(names: tuple[str, ...], info: TaskInfo) -> list[str]:
    return (list(names) + ["converged", "message", "iterations", "period"]
            + [f"x0_{s}" for s in info.state_names] + multiplier_columns(len(info.state_names))
            + ["spectral_radius", "stable"] + list(info.means))


def _table(rows_by_index: Mapping[int, dict], columns: list[str],
           text: tuple[str, ...] = ()) -> Any:
    import pandas as pd

    idx = sorted(rows_by_index)
    df = pd.DataFrame([rows_by_index[i] for i in idx], columns=columns)
    if len(df):
        df["converged"] = df["converged"].astype(bool)
        df["stable"] = df["stable"].astype(bool)
        df["iterations"] = df["iterations"].astype("int64")
        df["message"] = df["message"].astype(str)
        for c in dict.fromkeys(columns):
            if c in ("converged", "stable", "iterations", "message"):
                continue
            if c in text:  # a text column (e.g. reasons): empty for a failed point
                df[c] = df[c].where(df[c].notna(), "").astype(str)
            else:
                df[c] = df[c].astype("float64")
    return df


def _check_names(grid: Grid, info: TaskInfo) -> None:
    bad = [n for n in grid.names if n not in info.parameters]
    if bad:
        raise InputError(f"grid: unknown parameter(s) {bad}; the task's parameters are "
                         f"{list(info.parameters)}")


def _check_task(task: Any) -> None:
    if not isinstance(task, SweepTask):
        raise InputError(f"task: expected a sweep task (fingerprint, info, build), got "
                         f"{type(task).__name__}")


@dataclass(frozen=True)
class _Options:
    """How a sweep runs: on which cluster, with which checkpoint, showing what.

    Built once by the front doors (:func:`sweep`, :func:`local_cluster`) from their keywords
    and checked here, so that every refusal is worded once.

    Attributes
    ----------
    client : distributed.Client or None
        A client of an existing cluster (None: a local cluster is started and closed).
    workers : int or None
        Worker processes of the local cluster (None: the number of CPUs).
    checkpoint : str, Path or None
        Folder of the batch files.
    resume : bool
        Reuse the checkpoint's finished batches and points.
    progress : Progress
        Where the cluster link and the count of points go (:mod:`orni_casadi.progress`).
    """

    client: Any = None
    workers: int | None = None
    checkpoint: str | Path | None = None
    resume: bool = True
    progress: Progress = QUIET

    def __post_init__(self) -> None:
        w = self.workers
        if w is not None and (isinstance(w, bool) or not isinstance(w, (int, np.integer))
                              or w < 1):
            raise InputError(f"workers: expected a positive integer, got {w!r}")
        if w is not None and self.client is not None:
            raise InputError("workers: not used with client= (the cluster has its own workers)")


@dataclass(frozen=True, eq=False)
class _Plan:
    """One sweep, checked: the task, its grid and what the task tells of itself, and how it runs.

    Attributes
    ----------
    task : SweepTask
        The task.
    grid : Grid
        The points (names checked against the task's parameters).
    info : TaskInfo
        The task's columns, read once on the client.
    options : _Options
        How the sweep runs.
    """

    task: SweepTask
    grid: Grid
    info: TaskInfo
    options: _Options

    def __post_init__(self) -> None:
        _check_names(self.grid, self.info)


@dataclass(frozen=True)
class _Resumed:
    """What a sweep finds done before it submits anything (all empty without a checkpoint).

    Attributes
    ----------
    rows : Mapping[int, dict]
        Point index -> row, of the finished batches.
    pending : tuple of Batch
        The batches left to submit.
    partial : Mapping[int, Mapping[int, tuple[dict, Any]]]
        Batch id -> its finished points (index -> row and warm start), of pending batches.
    """

    rows: Mapping[int, dict]
    pending: tuple[Batch, ...]
    partial: Mapping[int, Mapping[int, tuple[dict, Any]]]

    @property
    def reused(self) -> int:
        """Points taken from the checkpoint (finished batches and finished points)."""
        return len(self.rows) + sum(len(v) for v in self.partial.values())


@dataclass(frozen=True)
class _Ran:
    """What the submitted batches gave.

    Attributes
    ----------
    rows : Mapping[int, dict]
        Point index -> row, of the batches that finished.
    computed : int
        Points solved (not taken from the checkpoint).
    errors : tuple of str
        Why batches did not finish.
    point_seconds : tuple of float
        Solve time of each point computed.
    build_seconds : tuple of float
        Build time of each solver built.
    """

    rows: Mapping[int, dict] = field(default_factory=dict)
    computed: int = 0
    errors: tuple[str, ...] = ()
    point_seconds: tuple[float, ...] = ()
    build_seconds: tuple[float, ...] = ()


def _start_cluster(options: _Options) -> tuple[Any, Any]:
    from distributed import Client, LocalCluster

    n = options.workers if options.workers is not None else max(1, os.cpu_count() or 1)
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                           dashboard_address=":0", env=dict(SINGLE_THREAD_ENV))
    client = Client(cluster)
    if options.progress:
        try:
            import bokeh  # noqa: F401  (Dask's dashboard needs it)

            link = getattr(client, "dashboard_link", None)
        except ImportError:
            link = "not served (install bokeh for Dask's dashboard)"
        options.progress(f"local Dask cluster, {n} worker process{'es' if n != 1 else ''}"
                         + (f"; dashboard {link}" if link else ""), stage="cluster")
    return cluster, client


def local_cluster(workers: int | None = None, *,
                  progress: bool | Callable[[str], None] | Progress | None = False
                  ) -> tuple[Any, Any]:
    """A :class:`distributed.LocalCluster` of single-threaded worker processes and its client.

    The cluster :func:`sweep` starts when given no client; for callers that run several
    sweeps on one cluster (each worker then builds a task's solver once). Close both.

    Parameters
    ----------
    workers : int, optional
        Worker processes (default: the number of CPUs).
    progress : bool, callable or Progress
        Report the cluster's size and dashboard link (:mod:`orni_casadi.progress`; True:
        on stderr).

    Returns
    -------
    cluster : distributed.LocalCluster
    client : distributed.Client
    """
    return _start_cluster(_Options(workers=workers, progress=as_progress(progress, "sweep")))


def sweep(task: SweepTask, grid: Grid | Mapping[str, Any] | list, *, client: Any = None,
          workers: int | None = None, checkpoint: str | Path | None = None,
          resume: bool = True,
          progress: bool | Callable[[str], None] | Progress | None = False) -> SweepResult:
    """Solve ``task`` at every point of ``grid`` on Dask workers, checkpointing each batch.

    Parameters
    ----------
    task : SweepTask
        A picklable task (e.g. :class:`~orni_casadi.sweep.OrbitTask`, or the ornithopter's
        ``OrnithopterSweep``); values in SI units.
    grid : Grid, mapping name -> 1-D array, or list of point mappings
        The points: a product of named axes, or an explicit list.
    client : distributed.Client, optional
        A client of an existing cluster (``Client("tcp://scheduler:8786")``). Default: a
        :class:`~distributed.LocalCluster` of worker processes, started and closed here.
    workers : int, optional
        Worker processes of the local cluster (default: the number of CPUs); not with
        ``client``.
    checkpoint : str or Path, optional
        Folder of the batch files. Default: none (nothing survives a kill).
    resume : bool
        Reuse the checkpoint's finished batches (default); False deletes them first.
    progress : bool, callable or Progress
        Report the run (:mod:`orni_casadi.progress`; default quiet). True: the local
        cluster's dashboard link and a bar (points done, failed, rate, ETA) on stderr, a
        batch's failure with its traceback. A callable gets, as ``progress(message)``:
        ``"local Dask cluster, n worker processes; dashboard <link>"`` (stage
        ``"cluster"``) when one is started, ``"sweep: k/n pt, failed f"`` per finished
        batch (stage ``"sweep"``, ``done=k`` points of ``total=n``, those taken from the
        checkpoint included) and ``"batch i (points [...]) failed: <error>"`` (stage
        ``"error"``).

    Returns
    -------
    SweepResult
        ``complete`` is False if some batch could not be finished (its error in ``errors``).

    Raises
    ------
    InputError
        An unknown grid parameter, ``workers`` not a positive integer or given with
        ``client``, a checkpoint of another sweep.
    """
    started = time.perf_counter()
    # Checked in this order: the grid, the task, the options, then the grid's names against
    # the task's parameters (the task's info may be costly, so it comes after the cheap ones).
    grid = as_grid(grid)
    _check_task(task)
    options = _Options(client=client, workers=workers, checkpoint=checkpoint, resume=resume,
                       progress=as_progress(progress, "sweep"))
    plan = _Plan(task=task, grid=grid, info=task.info(), options=options)
    columns = _columns(grid.names, plan.info)
    store, before = _resume(plan)
    ran = _run(plan, store, before) if before.pending else _Ran()
    rows = {**before.rows, **ran.rows}
    table = _table(rows, columns, tuple(getattr(plan.info, "text", ())))
    failed = int((~table["converged"]).sum()) if len(table) else 0
    return SweepResult(table=table, grid=grid, computed=ran.computed, reused=before.reused,
                       failed=failed, complete=len(rows) == len(grid), errors=list(ran.errors),
                       seconds=time.perf_counter() - started,
                       point_seconds=(float(np.mean(ran.point_seconds)) if ran.point_seconds
                                      else math.nan),
                       build_seconds=list(ran.build_seconds),
                       checkpoint=None if store is None else store.path)


def _resume(plan: _Plan) -> tuple[Checkpoint | None, _Resumed]:
    """The plan's checkpoint (None without one) and what it holds of the plan's batches."""
    opts = plan.options
    batches = plan.grid.batches(plan.info.nominal)
    if opts.checkpoint is None:
        return None, _Resumed(rows={}, pending=tuple(batches), partial={})
    store = Checkpoint(opts.checkpoint, task_fingerprint=plan.task.fingerprint(),
                       grid_fingerprint=plan.grid.fingerprint(), resume=opts.resume)
    done = store.load(batches) if opts.resume else {}
    rows: dict[int, dict] = {}
    for bid, rec in done.items():
        for i, r in zip(batches[bid].indices, rec["rows"], strict=True):
            rows[i] = r
    pending = tuple(b for b in batches if b.id not in done)
    # points an interrupted run finished inside the unfinished batches
    partial = {b.id: store.points(b) for b in pending} if opts.resume else {}
    return store, _Resumed(rows=rows, pending=pending, partial=partial)


def _run(plan: _Plan, store: Checkpoint | None, before: _Resumed) -> _Ran:
    """Submit the pending batches, checkpoint each as it finishes, gather their rows."""
    from distributed import as_completed

    opts, grid = plan.options, plan.grid
    cluster, client = None, opts.client
    own = client is None
    if own:
        cluster, client = _start_cluster(opts)
    bar = None
    report = opts.progress
    rows: dict[int, dict] = {}
    computed = 0
    errors: list[str] = []
    point_secs: list[float] = []
    build_secs: list[float] = []
    failed = sum(not r["converged"] for r in before.rows.values())
    try:
        bar = report.counter(len(grid), initial=before.reused, unit="pt", desc="sweep",
                             postfix={"failed": failed})
        by_key = {}
        futures = []
        folder = None if store is None else str(store.path.resolve())
        for b in before.pending:
            fut = client.submit(run_batch, plan.task, b, grid.names, plan.info, folder,
                                before.partial.get(b.id), pure=False,
                                key=f"sweep-batch-{b.id}-{os.urandom(4).hex()}")
            by_key[fut.key] = b
            futures.append(fut)
        for fut in as_completed(futures):
            b = by_key[fut.key]
            try:
                out = fut.result()
            except Exception as exc:  # the batch itself failed (e.g. its workers kept dying)
                errors.append(f"batch {b.id} (points {list(b.indices)}): "
                              f"{_error_message(exc)}")
                if report and report.lines is None:  # on stderr: where it was raised too
                    traceback.print_exception(type(exc), exc, exc.__traceback__,
                                              limit=1, file=sys.stderr)
                else:
                    report(f"batch {b.id} (points {list(b.indices)}) failed: "
                           f"{_error_message(exc)}", stage="error")
                continue
            finally:
                fut.release()
            if store is not None:
                rec = store.write(b, out["rows"], timings=out["timings"])
                batch_rows = rec["rows"]
            else:  # the same JSON round trip, so a checkpointed run gives the same table
                batch_rows = round_trip(out["rows"])
            for i, r in zip(b.indices, batch_rows, strict=True):
                rows[i] = r
            failed += sum(not r["converged"] for r in batch_rows)
            computed += len(b.indices) - out["reused"]
            point_secs.extend(out["timings"]["point_seconds"])
            if out["timings"]["built"]:
                build_secs.append(out["timings"]["build_seconds"])
            bar.update(len(b.indices) - out["reused"], postfix={"failed": failed})
    finally:
        if bar is not None:
            bar.close()
        if own:
            client.close()
            cluster.close()
    return _Ran(rows=rows, computed=computed, errors=tuple(errors),
                point_seconds=tuple(point_secs), build_seconds=tuple(build_secs))
