"""Stability maps of a design plane: trims over a two-parameter grid on Dask, their Floquet
stability, and the curves where stability changes.

:func:`stability_map` solves the trim at every point of a grid of two problem parameters
(x, y) with the sweep engine (:func:`orni_casadi.sweep`, a local Dask cluster by default) and
returns a :class:`StabilityMap`: spectral radius, number of multipliers outside the unit
circle, mean flight-path angle, power and airspeed, the validity envelope and convergence at
every point, and the boundary curves.

One sheet of trims. The ornithopter has several trims at one parameter point (a fast,
unstable one and, past a fold, a slow descending one), and a cold trim started at each grid
line from the tool's own guess may land on either. So a *spine* is solved first: the line
along x through the y value nearest the problem's, walked outward from the problem's x with
warm starts; every grid line along y then starts from the spine's trim at its x. The map is
the sheet connected to the problem's own trim; where that sheet ends (a fold), the solver's
transient settling may land on another sheet, which the boundary curves then separate.

Boundary curves. Between neighbouring grid points of a line where the number of unstable
multipliers changes, or where one point has a trim and the next has none (the edge of the
sheet: a fold), the bifurcation is located by one-parameter continuation
(:func:`orni_casadi.continue_orbit`) from the converged point's orbit towards the other
point, and traced across the plane with :func:`orni_casadi.continue_bifurcation`, both
ways from the located point. A trace that stops on a failure (e.g. where the curve turns
back in the traced parameter) keeps the points it reached and says so in its ``message``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ...errors import InputError
from ...progress import Progress, as_progress
from ..model.units import file_unit, in_file_units
from ..model.vehicle import STATE_NAMES
from .sweep_task import OrnithopterSolver, OrnithopterSweep

__all__ = ["BoundaryCurve", "MapSolver", "MapSweep", "StabilityMap", "map_json",
           "stability_map", "write_map"]

#: Special points a boundary curve is traced for (``continue_bifurcation`` takes these).
TRACEABLE = ("LPC", "PD", "NS")


# ------------------------------------------------------------------ the sweep task
#: Worker-side base solvers by the task's fingerprint without its seeds.
_BASE_SOLVERS: dict[str, OrnithopterSolver] = {}


@dataclass(frozen=True)
class MapSweep(OrnithopterSweep):
    """The ornithopter sweep task of a map: rows also carry ``valid`` (validity envelope),
    and the first point of a grid line may start from a seed state instead of the tool's
    guess.

    Parameters
    ----------
    problem_text : str
        The problem file's TOML text.
    label : str
        Its name in messages.
    discretization : Shooting, optional
        The shooting grid (default: the problem's ``[numerics]``).
    compiled : bool
        Compile the segment maps.
    means : sequence of str
        The cycle means recorded.
    seed_axis : str, optional
        The parameter whose value selects a seed.
    seeds : tuple of (float, tuple of float)
        ``(value of seed_axis, state x0 at t0)``: a point without a warm start whose
        ``seed_axis`` value is listed starts its Newton solve from that state.
    """

    seed_axis: str | None = None
    seeds: tuple = ()

    def __post_init__(self) -> None:
        super().__post_init__()
        object.__setattr__(self, "seeds", tuple((float(v), tuple(float(s) for s in x0))
                                                for v, x0 in self.seeds))

    def fingerprint(self) -> str:
        """SHA-256 of the base task's fingerprint and the seeds.

        Returns
        -------
        str
        """
        import hashlib

        return hashlib.sha256(repr((super().fingerprint(), self.seed_axis,
                                    self.seeds)).encode()).hexdigest()

    def build(self) -> MapSolver:
        """The worker's solver (model and Functions built once per process).

        Returns
        -------
        MapSolver
        """
        # The model and its Functions do not depend on the seeds: one build per process
        # serves the spine's task and the grid's.
        key = super().fingerprint()
        base = _BASE_SOLVERS.get(key)
        if base is None:
            base = _BASE_SOLVERS[key] = super().build()
        return MapSolver(base.model, base.discretization, base.means,
                         seed_axis=self.seed_axis, seeds=dict(self.seeds))


class MapSolver(OrnithopterSolver):
    """The worker-side solver of a :class:`MapSweep`.

    Parameters
    ----------
    model : Ornithopter
        The vehicle.
    discretization : Shooting
        The shooting grid.
    means : sequence of str
        The cycle means recorded.
    seed_axis : str, optional
        The parameter whose value selects a seed.
    seeds : mapping float -> state, optional
        Seed states by value of ``seed_axis``.
    """

    def __init__(self, model: Any, discretization: Any, means: Sequence[str], *,
                 seed_axis: str | None = None,
                 seeds: Mapping[float, Sequence[float]] | None = None) -> None:
        super().__init__(model, discretization, means)
        self.seed_axis = seed_axis
        self.seeds = {float(k): np.asarray(v, dtype=float) for k, v in (seeds or {}).items()}

    def solve(self, values: Mapping[str, float], warm: Any | None) -> tuple[dict, Any | None]:
        """Trim at one point, from ``warm``, else from the seed of its line, else cold.

        Parameters
        ----------
        values : mapping name -> float
            The point's values (SI).
        warm : ndarray or None
            Node states of the neighbour's orbit.

        Returns
        -------
        row : dict
            The generic columns, the means and ``valid``.
        warm : ndarray or None
            This orbit's node states.
        """
        if warm is None and self.seed_axis is not None:
            warm = self.seeds.get(float(values[self.seed_axis]))
        return super().solve(values, warm)


# ------------------------------------------------------------------------ results
@dataclass(frozen=True, eq=False)
class BoundaryCurve:
    """A curve of special points across the plane, where stability (or the trim) changes.

    Attributes
    ----------
    kind : str
        ``"LPC"`` (fold: a real multiplier at +1, the sheet of trims ends), ``"PD"`` (−1) or
        ``"NS"`` (a complex pair on the unit circle).
    values : ndarray (M, 2)
        Points of the curve (x, y) [SI], in order along the curve.
    status : str
        ``"failed"`` if a direction of the trace stopped on a failure, else ``"bound"`` or
        ``"completed"``.
    message : str
        How each direction stopped.
    seed : tuple of float
        The point located by one-parameter continuation (x, y) [SI].
    located_along : str
        The parameter of that continuation (x or y).
    multipliers : ndarray of complex (M, n)
        Floquet multipliers along the curve.
    """

    kind: str
    values: np.ndarray
    status: str
    message: str
    seed: tuple[float, float]
    located_along: str
    multipliers: np.ndarray = field(default_factory=lambda: np.zeros((0, 0), complex))

    @property
    def failed(self) -> bool:
        """Whether a direction of the trace stopped on a failure."""
        return self.status == "failed"

    def __repr__(self) -> str:
        return (f"BoundaryCurve({self.kind}, {len(self.values)} points, {self.status}, "
                f"seed=({self.seed[0]:.6g}, {self.seed[1]:.6g}))")


@dataclass(frozen=True, eq=False)
class StabilityMap:
    """Trims and their stability over a grid of two parameters (arrays indexed [i, j] at
    ``x[i]``, ``y[j]``).

    Attributes
    ----------
    x_name, y_name : str
        The two parameters.
    x, y : ndarray
        Their grid values [SI].
    x_unit, y_unit : str
        The problem file's units of the two parameters (for display).
    x_factor, y_factor : float
        Factors from those units to SI.
    spectral_radius : ndarray (nx, ny)
        Largest multiplier modulus (NaN without a trim).
    unstable : ndarray of int (nx, ny)
        Number of multipliers outside the unit circle (−1 without a trim).
    flight_path_angle : ndarray (nx, ny)
        Cycle-mean flight-path angle [deg] (positive climbing).
    power : ndarray (nx, ny)
        Cycle-mean aerodynamic power [W].
    airspeed : ndarray (nx, ny)
        Cycle-mean airspeed [m/s].
    valid : ndarray of bool (nx, ny)
        Inside the model's validity envelope (False without a trim).
    converged : ndarray of bool (nx, ny)
        A trim was found.
    sweep : SweepResult
        The sweep of the grid (its table holds every column, SI).
    spine : SweepResult or None
        The sweep of the spine line (see the module docstring).
    boundaries : list of BoundaryCurve
        The traced boundary curves.
    located : list of (str, float, float, str)
        Every special point located between neighbouring grid points: kind, x, y [SI] and
        the parameter it was located in (independent of the traces).
    notes : list of str
        What the boundary search found or skipped (candidates without a special point, …).
    problem_name : str
        The problem's ``[meta].name``.
    origin : tuple of int
        Grid indices (i, j) of the point nearest the problem's own values (where the spine
        starts).
    seconds : float
        Wall-clock time [s].
    boundary_seconds : float
        Of that, the boundary search [s].
    """

    x_name: str
    y_name: str
    x: np.ndarray
    y: np.ndarray
    x_unit: str
    y_unit: str
    x_factor: float
    y_factor: float
    spectral_radius: np.ndarray
    unstable: np.ndarray
    flight_path_angle: np.ndarray
    power: np.ndarray
    airspeed: np.ndarray
    valid: np.ndarray
    converged: np.ndarray
    sweep: Any
    spine: Any
    boundaries: list
    located: list
    notes: list
    problem_name: str
    origin: tuple[int, int] = (0, 0)
    seconds: float = math.nan
    boundary_seconds: float = 0.0

    @property
    def shape(self) -> tuple[int, int]:
        """(nx, ny)."""
        return (self.x.size, self.y.size)

    @property
    def stable(self) -> np.ndarray:
        """Trims with every multiplier inside the unit circle."""
        return self.converged & (self.unstable == 0)

    def level_flight(self) -> np.ndarray:
        """Points (x, y) [SI] where the mean flight-path angle crosses zero, interpolated
        linearly between neighbours of the lines along y, then of those along x.

        Only neighbours with the same number of unstable multipliers are interpolated: a
        change means a special point between them (past a fold, another sheet of trims).

        Returns
        -------
        ndarray (K, 2)
        """
        pts = []
        g = np.where(self.converged, self.flight_path_angle, np.nan)
        n = self.unstable
        for i in range(self.x.size):
            for j in range(self.y.size - 1):
                a, b = g[i, j], g[i, j + 1]
                if np.isfinite(a) and np.isfinite(b) and a * b < 0 and n[i, j] == n[i, j + 1]:
                    t = a / (a - b)
                    pts.append((self.x[i], self.y[j] + t * (self.y[j + 1] - self.y[j])))
        for j in range(self.y.size):
            for i in range(self.x.size - 1):
                a, b = g[i, j], g[i + 1, j]
                if np.isfinite(a) and np.isfinite(b) and a * b < 0 and n[i, j] == n[i + 1, j]:
                    t = a / (a - b)
                    pts.append((self.x[i] + t * (self.x[i + 1] - self.x[i]), self.y[j]))
        return np.array(pts, dtype=float).reshape(-1, 2)

    def flight_sheet(self) -> np.ndarray:
        """The grid points connected to ``origin`` through neighbours with a trim and the
        same number of unstable multipliers (the problem's own sheet, up to its boundaries).

        Returns
        -------
        ndarray of bool (nx, ny)
        """
        mask = np.zeros(self.shape, bool)
        if not self.converged[self.origin]:
            return mask
        todo = [self.origin]
        mask[self.origin] = True
        while todo:
            i, j = todo.pop()
            for a, b in ((i + 1, j), (i - 1, j), (i, j + 1), (i, j - 1)):
                if (0 <= a < self.shape[0] and 0 <= b < self.shape[1] and not mask[a, b]
                        and self.converged[a, b] and self.unstable[a, b] == self.unstable[i, j]):
                    mask[a, b] = True
                    todo.append((a, b))
        return mask

    def __repr__(self) -> str:
        kinds = ",".join(f"{b.kind}({b.status})" for b in self.boundaries) or "none"
        return (f"StabilityMap({self.problem_name}, {self.x_name} x {self.y_name} = "
                f"{self.shape[0]}x{self.shape[1]}, {int(self.converged.sum())} trims, "
                f"{int(self.stable.sum())} stable, {int(self.valid.sum())} valid, "
                f"boundaries: {kinds})")


# ------------------------------------------------------------------------ inputs
def _problem_and_text(model_or_problem: Any) -> tuple[Any, str, str]:
    """The problem, its TOML text (with the problem's own values) and its label."""
    from ..model.params import Problem, load_problem, parse_problem, read_problem_text, tomllib
    from ..model.problem_file import changed_values, problem_file_text
    from ..model.vehicle import Ornithopter

    if isinstance(model_or_problem, (str, Path)):
        problem = load_problem(model_or_problem)
        return problem, read_problem_text(model_or_problem), str(model_or_problem)
    if isinstance(model_or_problem, Ornithopter):
        problem = model_or_problem.problem
    elif isinstance(model_or_problem, Problem):
        problem = model_or_problem
    else:
        raise InputError(f"model_or_problem: expected an Ornithopter, a Problem or a problem "
                         f"file path, got {type(model_or_problem).__name__}")
    path = Path(problem.path)
    if not path.is_file():
        raise InputError(f"model_or_problem: the problem's file {problem.path!r} cannot be "
                         "read (the workers get the file's text); give a problem file path")
    text = read_problem_text(path)
    # A problem changed in Python (Problem.with_params) after loading: its values go into
    # the text the workers parse.
    on_file = parse_problem(tomllib.loads(text), label=str(path))
    changed = changed_values(on_file, problem.param_dict(), rtol=0.0)
    if changed:
        units = {k: q.unit for k, q in on_file.quantities.items()}
        text = problem_file_text(text, changed, units=units, tag="assumed", digits=17)
    return problem, text, str(path)


def _axis(problem: Any, spec: Any, flag: str) -> tuple[str, np.ndarray]:
    try:
        name, values = spec
    except (TypeError, ValueError) as exc:
        raise InputError(f"{flag}: expected (name, values), got {spec!r}") from exc
    names = problem.param_names()
    if name not in names:
        raise InputError(f"{flag}: {name!r} is not a parameter of {problem.path}; parameters "
                         f"are {names}")
    arr = np.asarray(values, dtype=float).ravel()
    if arr.size < 2:
        raise InputError(f"{flag} {name}: expected at least 2 values, got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{flag} {name}: values must be finite")
    if not np.all(np.diff(arr) > 0):
        raise InputError(f"{flag} {name}: values must increase strictly")
    return str(name), arr


# --------------------------------------------------------------------- the map
def stability_map(model_or_problem: Any, x: tuple[str, Sequence[float]],
                  y: tuple[str, Sequence[float]], *, client: Any = None,
                  workers: int | None = None, scheduler: str | None = None,
                  boundary: bool = True, out: str | Path | None = None,
                  progress: bool | Callable[[str], None] | Progress | None = False,
                  compiled: bool = False, max_boundaries: int = 4,
                  max_locations: int | None = None) -> StabilityMap:
    """Trims, Floquet stability and cycle means over a plane of two problem parameters.

    Parameters
    ----------
    model_or_problem : Ornithopter, Problem, str or Path
        The vehicle, its problem, or the problem file; the workers parse the file's text
        (with the values of a problem changed in Python).
    x, y : (str, sequence of float)
        The parameters and their grid values [SI, radians], strictly increasing, at least
        2 each. Lines of the grid run along ``y``.
    client : distributed.Client, optional
        A client of an existing cluster.
    workers : int, optional
        Worker processes of the local cluster started here (default: the CPUs).
    scheduler : str, optional
        Address of a Dask scheduler to connect to (``tcp://host:8786``).
    boundary : bool
        Locate and trace the boundary curves (module docstring).
    out : str or Path, optional
        Write the results there (:func:`write_map`: ``map.json``, ``table.parquet``,
        ``map.png``), atomically.
    progress : bool, callable or Progress
        Report the run (:mod:`orni_casadi.progress`; default quiet). True: ``[map]`` lines
        and the sweeps' ``[sweep]`` lines and bars on stderr. A callable gets, as
        ``progress(message)``: ``"spine: ..."`` (stage ``"spine"``) before and after the
        spine, the two sweeps' messages (:func:`~orni_casadi.sweep`: the cluster, a count
        per batch), ``"<kind> located at ..."`` (stage ``"located"``) and ``"<curve>:
        <message>"`` (stage ``"boundary"``) per boundary. ``Progress(f, bars=True)`` sends
        the lines to ``f`` and draws the sweeps' bars on stderr.
    compiled : bool
        Compiled segment maps on the workers.
    max_boundaries : int
        Most boundary curves traced.
    max_locations : int, optional
        Most one-parameter continuations tried to locate boundary points (default: nx + ny,
        one per grid line a boundary crosses).

    Returns
    -------
    StabilityMap

    Raises
    ------
    InputError
        An unknown parameter, the same parameter twice, values not strictly increasing or
        fewer than 2, ``client``/``workers``/``scheduler`` combined, an unreachable scheduler.
    """
    from ...sweep import Grid, sweep
    from ...sweep.engine import local_cluster

    started = time.perf_counter()
    say = as_progress(progress, "map")
    problem, text, label = _problem_and_text(model_or_problem)
    xn, xs = _axis(problem, x, "x")
    yn, ys = _axis(problem, y, "y")
    if xn == yn:
        raise InputError(f"x, y: the same parameter {xn!r} twice")
    if sum(v is not None for v in (client, workers, scheduler)) > 1:
        raise InputError("client, workers, scheduler: give at most one of them")
    if max_locations is None:
        max_locations = xs.size + ys.size
    for name, v in (("max_boundaries", max_boundaries), ("max_locations", max_locations)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
            raise InputError(f"{name}: expected a non-negative integer, got {v!r}")
    nominal = problem.param_dict()
    y0 = float(ys[int(np.argmin(np.abs(ys - nominal[yn])))])
    cluster = None
    own = client is None
    if scheduler is not None:
        from distributed import Client

        try:
            client = Client(scheduler, timeout="20s")
        except (OSError, TimeoutError, ValueError, TypeError) as exc:
            raise InputError(f"scheduler: cannot connect to {scheduler!r} ({exc}); expected "
                             "an address such as tcp://host:8786") from None
    elif client is None:
        cluster, client = local_cluster(workers, progress=say.relabel("sweep"))
    bar = say.relabel("sweep")
    try:
        say(f"spine: {xs.size} trims along {xn} at {yn} = {in_file_units(problem, yn, y0)}, "
            "warm-started outward from the problem's value", stage="spine")
        spine = sweep(MapSweep(text, label=label, compiled=compiled), {yn: [y0], xn: xs},
                      client=client, progress=bar)
        st = spine.table
        seeds = tuple((float(r[xn]), tuple(float(r[f"x0_{s}"]) for s in STATE_NAMES))
                      for _, r in st[st["converged"]].iterrows())
        say(f"spine: {len(seeds)}/{xs.size} trims; the grid: {xs.size * ys.size} points",
            stage="spine")
        task = MapSweep(text, label=label, compiled=compiled, seed_axis=xn, seeds=seeds)
        res = sweep(task, Grid({xn: xs, yn: ys}), client=client, progress=bar)
    finally:
        if own:
            client.close()
            if cluster is not None:
                cluster.close()
    fields = _fields(res.table, xn, xs, yn, ys)
    xu, xf = file_unit(problem, xn)
    yu, yf = file_unit(problem, yn)
    curves: list[BoundaryCurve] = []
    located: list = []
    notes: list[str] = []
    t_b = time.perf_counter()
    if boundary and res.complete:
        curves, located, notes = _boundaries(problem, res.table, xn, xs, yn, ys, fields,
                                    max_boundaries=max_boundaries,
                                    max_locations=max_locations, say=say)
    elif boundary:
        notes.append("boundaries not searched: the sweep is incomplete")
    sm = StabilityMap(x_name=xn, y_name=yn, x=xs, y=ys, x_unit=xu, y_unit=yu, x_factor=xf,
                      y_factor=yf, **fields, sweep=res, spine=spine, boundaries=curves,
                      located=located, notes=notes, problem_name=problem.name,
                      origin=(int(np.argmin(np.abs(xs - nominal[xn]))),
                              int(np.argmin(np.abs(ys - nominal[yn])))),
                      seconds=time.perf_counter() - started,
                      boundary_seconds=time.perf_counter() - t_b)
    if out is not None:
        write_map(sm, out, problem=label)
    return sm


def _fields(table: Any, xn: str, xs: np.ndarray, yn: str, ys: np.ndarray) -> dict:
    """The table's columns as (nx, ny) arrays (rows of an incomplete sweep where they are)."""
    nx, ny = xs.size, ys.size
    pos = (np.searchsorted(xs, table[xn].to_numpy(float)) * ny
           + np.searchsorted(ys, table[yn].to_numpy(float)))
    conv = np.zeros(nx * ny, bool)
    conv[pos] = table["converged"].to_numpy(bool)

    def col(name: str) -> np.ndarray:
        v = np.full(nx * ny, np.nan)
        v[pos] = table[name].to_numpy(float)
        return np.where(conv, v, np.nan)

    mods = np.column_stack([np.hypot(col(f"mu{k}_re"), col(f"mu{k}_im"))
                            for k in range(1, len(STATE_NAMES) + 1)])
    unstable = np.where(conv, np.sum(mods > 1.0, axis=1), -1)
    return {"spectral_radius": col("spectral_radius").reshape(nx, ny),
            "unstable": unstable.reshape(nx, ny).astype(int),
            "flight_path_angle": col("mean_flight_path_angle_deg").reshape(nx, ny),
            "power": col("mean_power").reshape(nx, ny),
            "airspeed": col("mean_airspeed").reshape(nx, ny),
            "valid": (np.nan_to_num(col("valid")) > 0.5).reshape(nx, ny),
            "converged": conv.reshape(nx, ny)}


# --------------------------------------------------------------------- boundaries
def _candidates(fields: dict) -> list[tuple[tuple[int, int], tuple[int, int], int]]:
    """Neighbour pairs (from, to, axis) where the unstable count changes (first) or the trim
    ends (then); ``from`` is a converged point (the one with more unstable multipliers)."""
    conv, nun = fields["converged"], fields["unstable"]
    changes, edges = [], []
    nx, ny = conv.shape
    for axis in (1, 0):
        for i in range(nx - (axis == 0)):
            for j in range(ny - (axis == 1)):
                a, b = (i, j), (i + (axis == 0), j + (axis == 1))
                if conv[a] and conv[b] and nun[a] != nun[b]:
                    changes.append((a, b, axis) if nun[a] > nun[b] else (b, a, axis))
                elif conv[a] != conv[b]:
                    edges.append((a, b, axis) if conv[a] else (b, a, axis))
    return _spread(changes) + _spread(edges)


def _spread(items: list) -> list:
    """The items in van der Corput order of their positions (0, 1/2, 1/4, 3/4, …), so that
    the first few of them spread over the whole boundary."""
    def key(k: int) -> float:
        r, f = 0.0, 0.5
        while k:
            r, k, f = r + f * (k & 1), k >> 1, f / 2
        return r

    return [items[k] for k in sorted(range(len(items)), key=key)]


def _covered(curves: list[BoundaryCurve], mid: np.ndarray, scale: np.ndarray) -> bool:
    return any(len(c.values) and np.min(np.max(np.abs((c.values - mid) / scale), axis=1))
               <= 1.0 for c in curves)


def _boundaries(problem: Any, table: Any, xn: str, xs: np.ndarray, yn: str, ys: np.ndarray,
                fields: dict, *, max_boundaries: int, max_locations: int,
                say: Progress) -> tuple[list, list, list[str]]:
    """Locate special points between candidate neighbours; trace curves from them."""
    from ...continuation import continue_orbit
    from ...orbits import find_periodic_orbit
    from ..flight.trim import shooting_from_numerics
    from ..model.vehicle import Ornithopter

    cands = _candidates(fields)
    notes: list[str] = []
    curves: list[BoundaryCurve] = []
    located: list[tuple[str, float, float, str]] = []
    if not cands:
        notes.append("no neighbouring points differ in the number of unstable multipliers "
                     "or in having a trim: no boundary in the plane")
        return curves, located, notes
    model = Ornithopter(problem)
    disc = shooting_from_numerics(model)
    nm = problem.numerics
    axes, names = (xs, ys), (xn, yn)
    scale = np.array([np.mean(np.diff(xs)), np.mean(np.diff(ys))])
    untraceable: set[str] = set()  # kinds whose trace failed within its first step
    tried = 0
    for a, b, axis in cands:
        pa = np.array([xs[a[0]], ys[a[1]]])
        pb = np.array([xs[b[0]], ys[b[1]]])
        if _covered(curves, 0.5 * (pa + pb), scale):
            continue
        if tried >= max_locations:
            notes.append(f"stopped after {max_locations} location attempts (max_locations)")
            break
        tried += 1
        row = table.iloc[a[0] * ys.size + a[1]]
        q, other = names[axis], names[1 - axis]
        qa, qb = float(pa[axis]), float(pb[axis])
        what = (f"between {q} = {in_file_units(problem, q, qa)} and "
                f"{in_file_units(problem, q, qb)} at {other} = "
                f"{in_file_units(problem, other, pa[1 - axis])}")
        orbit = find_periodic_orbit(model.system_with(**{xn: pa[0], yn: pa[1]}),
                                    np.array([row[f"x0_{s}"] for s in STATE_NAMES]),
                                    discretization=disc, tol=nm.tol,
                                    max_iter=nm.max_iterations)
        if not orbit.converged:
            notes.append(f"{what}: the trim at {q} = {in_file_units(problem, q, qa)} did "
                         "not re-converge")
            continue
        d = abs(qb - qa)
        br = continue_orbit(orbit, q, bounds=(min(qa, qb), max(qa, qb)),
                            direction=1 if qb > qa else -1, step=d / 3, ds_max=d,
                            max_steps=40, detect=TRACEABLE)
        bif = next((bf for bf in br.bifurcations if bf.kind in TRACEABLE), None)
        if bif is None:
            notes.append(f"{what}: no special point found by continuation ({br.status}: "
                         f"{br.message})")
            continue
        pt = pa.copy()
        pt[axis] = float(bif.value)
        located.append((bif.kind, float(pt[0]), float(pt[1]), q))
        say(f"{bif.kind} located at {q} = {in_file_units(problem, q, bif.value, '.8g')} "
            f"({what})", stage="located")
        if len(curves) >= max_boundaries or bif.kind in untraceable:
            continue
        curve = _trace(bif, q, other, axes[1 - axis], axis, pa,
                       (np.array([xs[0], ys[0]]), np.array([xs[-1], ys[-1]])))
        # A curve of the minimally augmented system (the vehicle is a forced system) is one
        # connected set of special points of the located point's sheet: it is kept where the
        # grid's trims lie on another sheet too.
        curves.append(curve)
        say(f"{curves[-1]!r}: {curves[-1].message}", stage="boundary")
        if curves[-1].failed and len(curves[-1].values) < 3:
            untraceable.add(bif.kind)
            notes.append(f"the {bif.kind} curve could not be traced beyond a step from {q} = "
                         f"{bif.value:.8g} ({curves[-1].message}); further {bif.kind} points "
                         "are located on the grid lines only")
    return curves, located, notes


def _trace(bif: Any, q: str, other: str, other_values: np.ndarray, axis: int,
           start: np.ndarray, box: tuple[np.ndarray, np.ndarray]) -> BoundaryCurve:
    """Both directions of ``continue_bifurcation`` from a located point, joined; ``box`` is
    the plane's (lower, upper) corner (x, y) [SI]."""
    from ...continuation import continue_bifurcation

    lo, hi = float(other_values[0]), float(other_values[-1])
    step = float(np.mean(np.diff(other_values)))
    margin = (box[1] - box[0]) / 10
    steps = int(np.ceil((hi - lo) / step)) + 2
    parts, messages, statuses = [], [], []
    for sign in (-1, 1):
        try:
            # The curve may turn back in either parameter: box both (the located one with
            # the margin beyond the plane that the filter below keeps).
            br = continue_bifurcation(bif, (q, other), bounds=(lo, hi), step=sign * step,
                                      bounds1=(float(box[0][axis] - margin[axis]),
                                               float(box[1][axis] + margin[axis])),
                                      max_steps=2 * steps)
        except (InputError, ArithmeticError, np.linalg.LinAlgError, RuntimeError) as exc:
            parts.append((np.zeros((0, 2)), np.zeros((0, len(STATE_NAMES)), complex)))
            statuses.append("failed")
            messages.append(f"{'down' if sign < 0 else 'up'} in {other}: "
                            f"{type(exc).__name__}: {exc}")
            continue
        parts.append((np.asarray(br.values, float).reshape(-1, 2),
                      np.asarray(br.multipliers, complex)))
        statuses.append(br.status)
        messages.append(f"{'down' if sign < 0 else 'up'} in {other}: {br.status}: "
                        f"{br.message}")
    (v_dn, m_dn), (v_up, m_up) = parts
    # Both start at the relocated point: down reversed, then up without its first point.
    if len(v_dn) and len(v_up):
        v_up, m_up = v_up[1:], m_up[1:]
    vals = np.vstack([v_dn[::-1], v_up]) if len(v_dn) + len(v_up) else np.zeros((0, 2))
    mults = (np.vstack([m_dn[::-1], m_up]) if len(m_dn) + len(m_up)
             else np.zeros((0, len(STATE_NAMES)), complex))
    if axis == 1:  # values are (y, x): to (x, y)
        vals = vals[:, ::-1]
    # Drop repeated points (a direction that starts on its bound repeats the start).
    if len(vals) > 1:
        keep = np.concatenate([[True], np.any(np.abs(np.diff(vals, axis=0))
                                              > 1e-9 * (1 + np.abs(vals[1:])), axis=1)])
        vals, mults = vals[keep], mults[keep]
    # Points far outside the plane (a trace that ran away in the located parameter) are
    # not part of the map's boundary.
    if len(vals):
        inside = np.all((vals >= box[0] - margin) & (vals <= box[1] + margin), axis=1)
        if not inside.all():
            messages.append(f"{int((~inside).sum())} traced points outside the plane dropped")
            vals, mults = vals[inside], mults[inside]
    status = "failed" if "failed" in statuses else ("bound" if "bound" in statuses
                                                    else statuses[-1])
    seed_q = float(bif.value)
    seed = (seed_q, float(start[1])) if axis == 0 else (float(start[0]), seed_q)
    return BoundaryCurve(kind=bif.kind, values=vals, status=status,
                         message="; ".join(messages), seed=seed, located_along=q,
                         multipliers=mults)


# --------------------------------------------------------------------- output
def _nested(a: np.ndarray) -> list:
    return [[(None if isinstance(v, float) and not math.isfinite(v) else v)
             for v in row] for row in a.tolist()]


def map_json(sm: StabilityMap) -> dict:
    """The map as JSON-ready values in the problem file's units of the two parameters.

    Parameters
    ----------
    sm : StabilityMap
        The map.

    Returns
    -------
    dict
        ``x``/``y`` (name, unit, to_si, values), ``shape``, ``fields`` (nx × ny lists:
        ``spectral_radius``, ``unstable_multipliers`` (−1: no trim),
        ``mean_flight_path_angle_deg``, ``mean_power`` [W], ``mean_airspeed`` [m/s],
        ``valid``, ``converged``), ``counts``, ``boundaries`` (kind, status, message,
        located_along, seed, points, multipliers_abs), ``located_points`` (kind, point,
        located_along: every point located on a grid line), ``boundary_notes``,
        ``level_flight`` (points where the mean flight-path angle crosses zero), ``sweep``
        and ``timings``.
    """
    sx, sy = 1.0 / sm.x_factor, 1.0 / sm.y_factor
    res = sm.sweep

    def pts(v: np.ndarray) -> list:
        return [[float(p[0]) * sx, float(p[1]) * sy] for p in np.asarray(v).reshape(-1, 2)]

    return {
        "problem": sm.problem_name,
        "x": {"name": sm.x_name, "unit": sm.x_unit, "to_si": sm.x_factor,
              "values": (sm.x * sx).tolist()},
        "y": {"name": sm.y_name, "unit": sm.y_unit, "to_si": sm.y_factor,
              "values": (sm.y * sy).tolist()},
        "shape": list(sm.shape),
        "layout": "fields[name][i][j] belongs to x.values[i], y.values[j]",
        "fields": {"spectral_radius": _nested(sm.spectral_radius),
                   "unstable_multipliers": sm.unstable.tolist(),
                   "mean_flight_path_angle_deg": _nested(sm.flight_path_angle),
                   "mean_power": _nested(sm.power),
                   "mean_airspeed": _nested(sm.airspeed),
                   "valid": sm.valid.tolist(), "converged": sm.converged.tolist()},
        "counts": {"points": int(sm.converged.size), "converged": int(sm.converged.sum()),
                   "failed": int((~sm.converged).sum()), "stable": int(sm.stable.sum()),
                   "valid": int(sm.valid.sum()),
                   "stable_and_valid": int((sm.stable & sm.valid).sum())},
        "boundaries": [{"kind": c.kind, "status": c.status, "message": c.message,
                        "located_along": c.located_along, "seed": pts(np.array(c.seed))[0],
                        "points": pts(c.values),
                        "multipliers_abs": np.abs(c.multipliers).tolist()}
                       for c in sm.boundaries],
        "located_points": [{"kind": k, "point": pts(np.array([px, py]))[0],
                            "located_along": along} for k, px, py, along in sm.located],
        "boundary_notes": list(sm.notes),
        "level_flight": pts(sm.level_flight()),
        "sweep": {"complete": res.complete, "computed": res.computed, "failed": res.failed,
                  "errors": list(res.errors), "point_seconds_mean": res.point_seconds,
                  "build_seconds": list(res.build_seconds)},
        "timings": {"total_seconds": sm.seconds, "sweep_seconds": res.seconds,
                    "spine_seconds": None if sm.spine is None else sm.spine.seconds,
                    "boundary_seconds": sm.boundary_seconds},
    }


#: What :func:`write_map` writes into its folder.
MAP_OUTPUTS = ("map.json", "table.parquet", "map.png", "manifest.json")


def write_map(sm: StabilityMap, out: str | Path, *, command: str = "stability_map",
              problem: str | Path | None = None, settings: Mapping[str, Any] | None = None,
              status: str | None = None, force: bool = False) -> dict:
    """Write ``map.json``, ``table.parquet`` (the sweep's table, SI) and ``map.png`` into a
    folder, atomically (:func:`orni_casadi.io.commit_folder`: only the map's own files are
    replaced).

    Parameters
    ----------
    sm : StabilityMap
        The map.
    out : str or Path
        The folder.
    command : str
        Recorded in the provenance and the manifest.
    problem : str or Path, optional
        The problem file (hashed in the provenance).
    settings : mapping, optional
        The settings recorded in the provenance.
    status : str, optional
        The manifest's status (default ``"complete"``, ``"incomplete"`` for an incomplete
        sweep).
    force : bool
        Write into a folder orni did not write (its files are kept).

    Returns
    -------
    dict
        The document written as ``map.json``.
    """
    from ...io import commit_folder, with_provenance, write_json_atomic
    from .figures import plot_stability_map

    doc = with_provenance({**map_json(sm), "table": "table.parquet", "figures": ["map.png"]},
                          command=command, problem=problem, settings=settings)
    state = status or ("complete" if sm.sweep.complete else "incomplete")
    with commit_folder(out, command=command, owned=MAP_OUTPUTS, force=force,
                       status=lambda: state) as tmp:
        sm.sweep.table.to_parquet(tmp / "table.parquet", index=False)
        plot_stability_map(sm, tmp / "map.png")
        write_json_atomic(tmp / "map.json", doc)
    return doc
