"""Export a trim orbit and its periodic controller as a self-contained C package.

:func:`export_c` writes, into one directory,

``<name>.c``, ``<name>.h``
    CasADi-generated code of five Functions of (t, x, u): the right-hand side ``<name>_rhs``,
    its Jacobians ``<name>_jac_x`` and ``<name>_jac_u``, the one-segment map ``<name>_flow``
    (x0, t0, h, u) -> xf of the orbit's fixed-step integrator and ``<name>_flow_sens`` ->
    (xf, dxf_dx0, dxf_du). The inputs u are the chosen system parameters; every other
    parameter is fixed at the orbit's value and baked in as a constant. The header documents
    each signature, shape and unit.
``<name>_controller.c``, ``<name>_controller.h``
    Hand-written C: the orbit's node times and states, the periodic gain table, the trim
    inputs and limits and ``<name>_controller_step(k, x, u)``, u = clip(u* − K_k (x − x*_k)).
``example.c``
    The closed loop from x*_0 + perturbation over a number of periods; prints one JSON object
    that :func:`expected_example_output` reproduces in Python.
``Makefile``, ``manifest.json``
    ``make`` builds ``lib<name>.so`` and ``example`` with ``cc -O2 -fPIC -lm``; the manifest
    lists the Functions with their shapes, names, units and a hash of the formulation.

Code structure (``structure=``): ``"inline"`` writes each segment Function as one flat
expression graph (fastest code; its size grows with steps × stages × size of f), ``"step"``
generates one Runge–Kutta step and calls it ``steps`` times, ``"rhs"`` generates only f (and
the derivatives CasADi needs) and calls it for every stage, so the code stays about the size of
f. ``"auto"`` picks the first whose estimated size is below :data:`INLINE_LIMIT` operations.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import subprocess
import uuid
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

import casadi as ca
import numpy as np

from ..errors import BuildError, InputError
from ..integrators import explicit_rk_step, rk_step_expr, rk_tableau, segment_map
from ..orbits.base import as_orbit
from ..orbits.shooting import PeriodicOrbit
from . import _templates as tpl

__all__ = [
    "EXPORTABLE_INTEGRATORS",
    "INLINE_LIMIT",
    "STRUCTURES",
    "BuildError",
    "CompilerNotFoundError",
    "ExportResult",
    "build_export",
    "compile_functions",
    "default_perturbation",
    "expected_example_output",
    "expected_final_state",
    "export_c",
    "export_functions",
    "load_export",
]

EXPORTABLE_INTEGRATORS = ("rk8", "rk4")
STRUCTURES = ("auto", "inline", "step", "rhs")
#: ``structure="auto"``: the largest estimated operation count of one generated expression
#: graph (flow for "inline", one RK step for "step") before falling back to the next structure.
INLINE_LIMIT = 5_000
#: The closed-loop runs stop when ‖x − x*_k‖₂ exceeds this (as ``simulate_periodic_feedback``).
MAX_ERROR = 1e3
#: Default perturbation: δx_i = PERTURBATION_SCALE · max(1, max_k |x*_k,i|).
PERTURBATION_SCALE = 1e-2
FORMAT_VERSION = 1
_FUNCTIONS = ("rhs", "jac_x", "jac_u", "flow", "flow_sens")
_CODEGEN_OPTS = {"with_header": True, "casadi_real": "double", "casadi_int": "long long int"}
_NAME_RE = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")


class CompilerNotFoundError(BuildError):
    """No C compiler (``cc``) on the PATH."""


# --------------------------------------------------------------------------------- settings
@dataclass(frozen=True)
class _Settings:
    name: str
    input_names: tuple[str, ...]
    input_indices: tuple[int, ...]
    input_units: tuple[str, ...]
    u_trim: np.ndarray
    gains: np.ndarray
    gains_given: bool
    u_lower: np.ndarray
    u_upper: np.ndarray
    perturbation: np.ndarray
    perturbation_given: bool
    periods: int
    structure: str
    time_unit: str


def default_perturbation(orbit: Any) -> np.ndarray:
    """The default start offset of the closed-loop example, δx_i = 0.01 · max(1, max_k |x*_k,i|).

    Parameters
    ----------
    orbit : PeriodicOrbit
        The trim orbit (its node states set the scale of each state).

    Returns
    -------
    ndarray (n,)
        Added to the first node x*_0 to give the example's start state.
    """
    orbit = as_orbit(orbit).shooting_view()
    scale = np.maximum(1.0, np.max(np.abs(np.asarray(orbit.nodes, dtype=float)), axis=0))
    return PERTURBATION_SCALE * scale


def _check_orbit(orbit: Any) -> PeriodicOrbit:
    """The orbit to export: any converged orbit, a collocation one through its shooting view."""
    orbit = as_orbit(orbit).shooting_view()
    if orbit.integrator not in EXPORTABLE_INTEGRATORS:
        raise InputError(
            f"orbit: integrator {orbit.integrator!r} cannot be exported to C; export supports "
            f"{EXPORTABLE_INTEGRATORS} (solve the orbit with integrator='rk8')"
        )
    if not orbit.converged:
        raise InputError(f"orbit: not converged ({orbit.message}); export a converged orbit")
    return orbit


def _vector(value: Any, size: int, arg: str, default: float) -> np.ndarray:
    if value is None:
        return np.full(size, default)
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{arg}: expected {size} numbers, got {value!r}") from exc
    if arr.shape != (size,):
        raise InputError(f"{arg}: expected shape ({size},), got {arr.shape}")
    if np.any(np.isnan(arr)):
        raise InputError(f"{arg}: contains NaN")
    return arr


def _resolve(orbit: Any, inputs: Sequence[str] | str | None, gains: Any, u_lower: Any,
             u_upper: Any, perturbation: Any, periods: Any, name: str | None,
             input_units: Sequence[str] | None = None, structure: str = "auto",
             time_unit: str | None = None) -> _Settings:
    """Validate the export arguments (shared by :func:`export_c` and the expected output)."""
    system = orbit.system
    n, n_seg = system.n_x, orbit.nodes.shape[0]
    if inputs is None:
        inputs = []
    elif isinstance(inputs, str):
        inputs = [inputs]
    inputs = [str(s) for s in inputs]
    if len(set(inputs)) != len(inputs):
        raise InputError(f"inputs: duplicate names in {inputs}")
    try:
        idx = system.param_index(inputs) if inputs else []
    except InputError as exc:
        raise InputError(f"inputs: {exc}") from exc
    m = len(idx)
    u_trim = np.asarray(orbit.p_values, dtype=float)[idx].copy()

    if gains is None:
        k = np.zeros((n_seg, m, n))
    else:
        try:
            k = np.asarray(gains, dtype=float)
        except (TypeError, ValueError) as exc:
            raise InputError(f"gains: expected an array of shape ({n_seg}, {m}, {n})") from exc
        if k.shape != (n_seg, m, n):
            raise InputError(
                f"gains: expected shape (N, m, n) = ({n_seg}, {m}, {n}) (segments, inputs "
                f"{inputs}, states), got {k.shape}"
            )
        if not np.all(np.isfinite(k)):
            raise InputError("gains: contains non-finite entries")
    lo = _vector(u_lower, m, "u_lower", -np.inf)
    hi = _vector(u_upper, m, "u_upper", np.inf)
    if np.any(lo > hi):
        bad = [inputs[i] for i in np.flatnonzero(lo > hi)]
        raise InputError(f"u_lower/u_upper: lower limit above upper limit for {bad}")
    if perturbation is None:
        dx = default_perturbation(orbit)
    else:
        dx = _vector(perturbation, n, "perturbation", 0.0)
        if not np.all(np.isfinite(dx)):
            raise InputError("perturbation: contains non-finite entries")
    if isinstance(periods, bool) or not isinstance(periods, (int, np.integer)) or periods < 1:
        raise InputError(f"periods: expected a positive integer, got {periods!r}")
    if name is None:
        name = re.sub(r"\W", "_", system.name) or "system"
        if not _NAME_RE.match(name):
            name = f"m_{name}"
    elif not isinstance(name, str) or not _NAME_RE.match(name):
        raise InputError(f"name: expected a C identifier ([A-Za-z_][A-Za-z0-9_]*), got {name!r}")
    if name.lower().startswith("casadi"):
        raise InputError(f"name: {name!r} would clash with CasADi's own symbols (casadi_*)")
    if input_units is None:
        units = ("",) * m
    else:
        units = tuple(str(s) for s in input_units)
        if len(units) != m:
            raise InputError(f"input_units: expected {m} units (one per input), got {len(units)}")
    if structure not in STRUCTURES:
        raise InputError(f"structure: expected one of {STRUCTURES}, got {structure!r}")
    return _Settings(
        name=name, input_names=tuple(inputs), input_indices=tuple(idx), input_units=units,
        u_trim=u_trim, gains=k, gains_given=gains is not None, u_lower=lo, u_upper=hi,
        perturbation=dx, perturbation_given=perturbation is not None, periods=int(periods),
        structure=structure, time_unit=time_unit or "",
    )


# ---------------------------------------------------------------------------- the Functions
def _choose_structure(orbit: Any, structure: str) -> str:
    if structure != "auto":
        return structure
    stages = len(rk_tableau(orbit.integrator)[1])
    rhs_ops = orbit.system.f.n_instructions()
    if rhs_ops * stages * orbit.steps_per_segment <= INLINE_LIMIT:
        return "inline"
    if rhs_ops * stages <= INLINE_LIMIT:
        return "step"
    return "rhs"


def _full_params(orbit: Any, idx: Sequence[int], u: ca.SX) -> ca.SX:
    """The system's parameter vector with the inputs ``u`` inserted, other entries constant."""
    pos = {int(i): j for j, i in enumerate(idx)}
    pv = np.asarray(orbit.p_values, dtype=float)
    entries = [u[pos[i]] if i in pos else ca.SX(float(pv[i])) for i in range(pv.size)]
    return ca.vertcat(*entries) if entries else ca.SX(0, 1)


def export_functions(orbit: Any, inputs: Sequence[str] | str | None = None, *,
                     name: str | None = None,
                     structure: str = "auto") -> dict[str, ca.Function]:
    """The CasADi Functions that :func:`export_c` generates, without writing anything.

    Parameters
    ----------
    orbit : PeriodicOrbit
        Converged orbit solved with ``rk8`` or ``rk4`` (its integrator and step count are used).
    inputs : sequence of str, optional
        Parameter names that become the inputs u; the other parameters are fixed at
        ``orbit.p_values``. ``None``: no inputs (u has length 0).
    name : str, optional
        C prefix of the Functions (default: the system name).
    structure : {"auto", "inline", "step", "rhs"}
        Code structure of the segment Functions (module docstring).

    Returns
    -------
    dict
        ``{"rhs", "jac_x", "jac_u", "flow", "flow_sens"}`` -> Function named ``<name>_<key>``,
        with named, dense inputs and outputs: ``rhs(t, x, u) -> xdot``, ``jac_x(t, x, u) ->
        dfdx``, ``jac_u(t, x, u) -> dfdu``, ``flow(x0, t0, h, u) -> xf``,
        ``flow_sens(x0, t0, h, u) -> xf, dxf_dx0, dxf_du``.
    """
    orbit = _check_orbit(orbit)
    s = _resolve(orbit, inputs, None, None, None, None, 1, name, structure=structure)
    return _build_functions(orbit, s.input_indices, s.name, _choose_structure(orbit, structure))


def _build_functions(orbit: Any, idx: Sequence[int], name: str,
                     structure: str) -> dict[str, ca.Function]:
    system = orbit.system
    n, m = system.n_x, len(idx)
    method, steps = orbit.integrator, int(orbit.steps_per_segment)
    t, x, u = ca.SX.sym("t"), ca.SX.sym("x", n), ca.SX.sym("u", m)
    xdot = system.f(t, x, _full_params(orbit, idx, u))
    txu = ["t", "x", "u"]
    out = {
        "rhs": ca.Function(f"{name}_rhs", [t, x, u], [ca.densify(xdot)], txu, ["xdot"]),
        "jac_x": ca.Function(f"{name}_jac_x", [t, x, u], [ca.densify(ca.jacobian(xdot, x))],
                             txu, ["dfdx"]),
        "jac_u": ca.Function(f"{name}_jac_u", [t, x, u], [ca.densify(ca.jacobian(xdot, u))],
                             txu, ["dfdu"]),
    }
    names_in = ["x0", "t0", "h", "u"]
    if structure == "inline":
        x0, t0, h, us = ca.SX.sym("x0", n), ca.SX.sym("t0"), ca.SX.sym("h"), ca.SX.sym("u", m)
        xf = segment_map(system, method, steps).flow(x0, t0, h, _full_params(orbit, idx, us))
    else:
        # One RK step as a Function, repeated by a mapaccum: the generated code loops over the
        # steps, so its size does not grow with steps_per_segment.
        xs, ts, hs = ca.SX.sym("x", n), ca.SX.sym("t"), ca.SX.sym("h")
        uss = ca.SX.sym("u", m)
        if structure == "step":
            full_step = explicit_rk_step(system, method)
            xn = full_step(xs, ts, hs, _full_params(orbit, idx, uss))
        else:
            xs, ts, hs, uss = ca.MX.sym("x", n), ca.MX.sym("t"), ca.MX.sym("h"), ca.MX.sym("u", m)
            xn = rk_step_expr(out["rhs"], method, xs, ts, hs, uss)
        step = ca.Function(f"{name}_rk_step", [xs, ts, hs, uss], [xn], ["x", "t", "h", "u"],
                           ["xn"])
        steps_fn = step.mapaccum(f"{name}_rk_steps", steps)
        x0, t0, h, us = ca.MX.sym("x0", n), ca.MX.sym("t0"), ca.MX.sym("h"), ca.MX.sym("u", m)
        dt = h / steps
        tk = t0 + ca.DM(np.arange(steps, dtype=float)).T * dt
        xf = steps_fn(x0, tk, ca.repmat(dt, 1, steps), ca.repmat(us, 1, steps))[:, -1]
    z = ca.vertcat(x0, us)
    jac = ca.jacobian(xf, z)
    out["flow"] = ca.Function(f"{name}_flow", [x0, t0, h, us], [ca.densify(xf)], names_in,
                              ["xf"])
    out["flow_sens"] = ca.Function(
        f"{name}_flow_sens", [x0, t0, h, us],
        [ca.densify(xf), ca.densify(jac[:, :n]), ca.densify(jac[:, n:])],
        names_in, ["xf", "dxf_dx0", "dxf_du"],
    )
    return out


# ------------------------------------------------------------------------------ text utilities
def _c_double(v: float) -> str:
    v = float(v)
    if np.isnan(v):
        raise InputError("export: NaN in an exported table")
    if np.isinf(v):
        return "HUGE_VAL" if v > 0 else "-HUGE_VAL"
    return repr(v)


def _c_array(values: Any, per_line: int = 4) -> str:
    vals = [_c_double(v) for v in np.asarray(values, dtype=float).ravel()] or ["0.0"]
    lines = [", ".join(vals[i:i + per_line]) for i in range(0, len(vals), per_line)]
    return ",\n".join("  " + ln for ln in lines)


def _unit(u: str) -> str:
    return f"[{u}]" if u else "(unit not given)"


def _function_docs(n: int, m: int, time_unit: str) -> list[dict]:
    tu = time_unit or "the system's time unit"
    state = "state, units as listed above"
    inp = "inputs, units as listed above"
    txu = [("t", "1", "time", tu), ("x", "NX", state, ""), ("u", "NU", inp, "")]
    seg = [("x0", "NX", "state at the segment start t0", ""),
           ("t0", "1", "segment start time", tu), ("h", "1", "segment length", tu),
           ("u", "NU", "inputs, held constant over the segment", "")]
    return [
        {"key": "rhs", "doc": "right-hand side xdot = f(t, x, u)", "in": txu,
         "out": [("xdot", "NX", "time derivative of the state", f"state unit / {tu}")]},
        {"key": "jac_x", "doc": "Jacobian of the right-hand side with respect to x",
         "in": txu, "out": [("dfdx", "NX x NX", "entry (i, j) = d xdot_i / d x_j", "")]},
        {"key": "jac_u", "doc": "Jacobian of the right-hand side with respect to u",
         "in": txu, "out": [("dfdu", "NX x NU", "entry (i, j) = d xdot_i / d u_j", "")]},
        {"key": "flow", "doc": "segment map xf = x(t0 + h), x(t0) = x0, u held constant",
         "in": seg,
         "out": [("xf", "NX", "state at t0 + h", "")]},
        {"key": "flow_sens", "doc": "segment map and its exact sensitivities (AD of the "
         "discrete scheme)", "in": seg,
         "out": [("xf", "NX", "state at t0 + h", ""),
                 ("dxf_dx0", "NX x NX", "entry (i, j) = d xf_i / d x0_j", ""),
                 ("dxf_du", "NX x NU", "entry (i, j) = d xf_i / d u_j", "")]},
    ]


def _format_function_docs(name: str, docs: list[dict]) -> str:
    lines: list[str] = []
    for d in docs:
        lines.append(f" * {name}_{d['key']} -- {d['doc']}")
        for label, key, arr in (("in ", "in", "arg"), ("out", "out", "res")):
            for i, (nm, shape, text, unit) in enumerate(d[key]):
                head = f" *   {label if i == 0 else '   '}  {arr}[{i}] {nm:<8} {shape:<9}"
                lines.append(f"{head} {text}" + (f" [{unit}]" if unit else ""))
        lines.append(" *")
    return "\n".join(lines) + "\n"


def _hash(*parts: bytes) -> str:
    h = hashlib.sha256()
    for p in parts:
        h.update(len(p).to_bytes(8, "little"))
        h.update(p)
    return h.hexdigest()


# ----------------------------------------------------------------------------------- export
@dataclass(frozen=True, eq=False)
class ExportResult:
    """What :func:`export_c` wrote.

    Attributes
    ----------
    out_dir : Path
        The export directory.
    name : str
        C prefix of every exported symbol.
    structure : str
        Code structure used for the segment Functions ("inline", "step" or "rhs").
    files : tuple of str
        File names written into ``out_dir``.
    functions : Mapping[str, casadi.Function]
        The generated Functions (keys ``rhs, jac_x, jac_u, flow, flow_sens``), for evaluation
        in Python.
    x_start : ndarray (n,)
        Start state of the example, x*_0 + ``perturbation``.
    perturbation : ndarray (n,)
    periods : int
    manifest : Mapping
        Contents of ``manifest.json``.
    """

    out_dir: Path
    name: str
    structure: str
    files: tuple[str, ...]
    functions: Mapping[str, ca.Function] = field(repr=False)
    x_start: np.ndarray = field(repr=False)
    perturbation: np.ndarray = field(repr=False)
    periods: int = 10
    manifest: Mapping[str, Any] = field(default_factory=dict, repr=False)

    @property
    def library(self) -> Path:
        """Path of the shared library (exists after :func:`build_export`)."""
        return self.out_dir / f"lib{self.name}.so"

    @property
    def example(self) -> Path:
        """Path of the example executable (exists after :func:`build_export`)."""
        return self.out_dir / "example"

    @property
    def header(self) -> Path:
        """Path of the documented header ``<name>.h``."""
        return self.out_dir / f"{self.name}.h"


def _check_out_dir(out_dir: str | os.PathLike) -> Path:
    try:
        out = Path(out_dir).expanduser().absolute()
    except TypeError as exc:
        raise InputError(f"out_dir: expected a path, got {out_dir!r}") from exc
    if out.exists() and not out.is_dir():
        raise InputError(f"out_dir: {out} exists and is not a directory")
    if out.is_dir() and any(out.iterdir()) and not _is_export(out):
        raise InputError(
            f"out_dir: {out} is not empty and holds no previous export (manifest.json); "
            "choose a new or empty directory"
        )
    return out


def _is_export(path: Path) -> bool:
    try:
        data = json.loads((path / "manifest.json").read_text())
    except (OSError, ValueError):
        return False
    return isinstance(data, dict) and data.get("generator") == "orni_casadi.export"


def _move_into_place(tmp: Path, out: Path) -> None:
    if out.exists():
        old = tmp.with_name(tmp.name + ".old")
        os.rename(out, old)
        try:
            os.rename(tmp, out)
        except OSError:
            os.rename(old, out)
            raise
        shutil.rmtree(old, ignore_errors=True)
    else:
        os.rename(tmp, out)


def export_c(orbit: Any, out_dir: str | os.PathLike, *, inputs: Sequence[str] | str | None = None,
             gains: Any = None, u_lower: Sequence[float] | None = None,
             u_upper: Sequence[float] | None = None, perturbation: Sequence[float] | None = None,
             periods: int = 10, name: str | None = None,
             input_units: Sequence[str] | None = None, time_unit: str | None = None,
             structure: str = "auto") -> ExportResult:
    """Write the C package of a trim orbit and its periodic state feedback (module docstring).

    Parameters
    ----------
    orbit : PeriodicOrbit
        Converged orbit, solved with integrator ``rk8`` or ``rk4``.
    out_dir : path
        Directory to create (an empty directory or a previous export is replaced). Files are
        written into a temporary sibling directory first and moved into place at the end.
    inputs : sequence of str, optional
        Parameter names used as control inputs u (``None``: no inputs).
    gains : array (N, m, n), optional
        Periodic gain schedule K_k (e.g. ``periodic_lqr(lin.A, lin.B, Q, R).K``); ``None``:
        zero gains, the example then runs the open loop at the trim inputs.
    u_lower, u_upper : array (m,), optional
        Input limits (absolute values; default unbounded).
    perturbation : array (n,), optional
        Start offset of the example from x*_0 (default :func:`default_perturbation`).
    periods : int
        Periods simulated by the example.
    name : str, optional
        C prefix of every symbol and file (default: the system name made a C identifier).
    input_units : sequence of str, optional
        Units of the inputs, for the header and manifest.
    time_unit : str, optional
        Unit of time, for the header and manifest.
    structure : {"auto", "inline", "step", "rhs"}
        Code structure of the segment Functions (module docstring).

    Returns
    -------
    ExportResult
    """
    orbit = _check_orbit(orbit)
    s = _resolve(orbit, inputs, gains, u_lower, u_upper, perturbation, periods, name,
                 input_units, structure, time_unit)
    out = _check_out_dir(out_dir)
    system = orbit.system
    n, m, n_seg = system.n_x, len(s.input_indices), orbit.nodes.shape[0]
    chosen = _choose_structure(orbit, s.structure)
    funcs = _build_functions(orbit, s.input_indices, s.name, chosen)
    docs = _function_docs(n, m, s.time_unit)
    for d in docs:
        f = funcs[d["key"]]
        assert f.name_in() == [r[0] for r in d["in"]], f.name_in()
        assert f.name_out() == [r[0] for r in d["out"]], f.name_out()

    nodes = np.asarray(orbit.nodes, dtype=float)
    times = np.asarray(orbit.times, dtype=float)
    period = float(orbit.period)
    h = period / n_seg
    t0 = float(times[0])
    x_start = nodes[0] + s.perturbation
    pv = np.asarray(orbit.p_values, dtype=float)
    fixed = {system.param_names[i]: float(pv[i]) for i in range(system.n_p)
             if i not in s.input_indices}
    formulation_hash = _hash(
        json.dumps({"integrator": orbit.integrator, "steps": int(orbit.steps_per_segment),
                    "inputs": list(s.input_names)}).encode(),
        funcs["rhs"].serialize().encode(),
    )
    data_hash = _hash(*(np.ascontiguousarray(a, dtype="<f8").tobytes() for a in
                        (times, nodes, s.gains, s.u_trim, s.u_lower, s.u_upper)))

    parent = out.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
        tmp = parent / f".{out.name}.{uuid.uuid4().hex[:12]}.tmp"
        tmp.mkdir()
    except OSError as exc:
        raise InputError(f"out_dir: cannot create {out}: {exc}") from exc
    try:
        files = _write_files(tmp, orbit, s, funcs, docs, chosen, fixed, formulation_hash, h, t0)
        manifest = _manifest(orbit, s, funcs, docs, chosen, fixed, formulation_hash, data_hash,
                             h, t0, files)
        (tmp / "manifest.json").write_text(json.dumps(manifest, indent=2) + "\n")
        files = (*files, "manifest.json")
        _move_into_place(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return ExportResult(out_dir=out, name=s.name, structure=chosen, files=files,
                        functions=MappingProxyType(funcs), x_start=x_start,
                        perturbation=s.perturbation.copy(), periods=s.periods,
                        manifest=MappingProxyType(manifest))


def _write_files(tmp: Path, orbit: Any, s: _Settings, funcs: dict[str, ca.Function],
                 docs: list[dict], structure: str, fixed: dict[str, float],
                 formulation_hash: str, h: float, t0: float) -> tuple[str, ...]:
    import casadi

    from .. import __version__

    system = orbit.system
    n, m, n_seg = system.n_x, len(s.input_indices), orbit.nodes.shape[0]
    name = s.name
    cg = ca.CodeGenerator(f"{name}.c", _CODEGEN_OPTS)
    for key in _FUNCTIONS:
        cg.add(funcs[key])
    cg.generate(str(tmp) + os.sep)
    casadi_header = (tmp / f"{name}.h").read_text()

    def table(rows: list[tuple[str, str, str]]) -> str:
        if not rows:
            return " *   (none)"
        w = max(len(r[1]) for r in rows)
        return "\n".join(f" *   {r[0]:<7} {r[1]:<{w}}  {r[2]}" for r in rows)

    state_rows = [(f"x[{i}]", nm, _unit(un)) for i, (nm, un) in
                  enumerate(zip(system.state_names, system.state_units, strict=True))]
    input_rows = [
        (f"u[{j}]", nm, f"{_unit(un)}  trim {float(s.u_trim[j])!r}, limits "
         f"[{_c_double(s.u_lower[j])}, {_c_double(s.u_upper[j])}]")
        for j, (nm, un) in enumerate(zip(s.input_names, s.input_units, strict=True))
    ]
    fixed_rows = [("", k, f"= {v!r}") for k, v in fixed.items()]
    guard = f"{name.upper()}_H_INCLUDED"
    header = tpl.HEADER.substitute(
        name=name, system=system.name, version=__version__, casadi_version=casadi.__version__,
        formulation_hash=formulation_hash, integrator=orbit.integrator,
        steps=int(orbit.steps_per_segment), structure=structure,
        time_unit=s.time_unit or "the system's time unit", period=repr(float(orbit.period)),
        segments=n_seg, h=repr(h), t0=repr(t0), nx=n, nu=m, state_table=table(state_rows),
        input_table=table(input_rows), fixed_table=table(fixed_rows),
        function_docs=_format_function_docs(name, docs), guard=guard,
        casadi_header=casadi_header,
    )
    (tmp / f"{name}.h").write_text(header)

    common = dict(name=name, NAME=name.upper(), system=system.name, segments=n_seg, nx=n, nu=m,
                  period=repr(float(orbit.period)), h=repr(h), t0=repr(t0),
                  time_unit=s.time_unit or "time unit", n_times=n_seg + 1,
                  n_xtrim=n_seg * n, n_gain=max(1, n_seg * m * n), n_u=max(1, m))
    (tmp / f"{name}_controller.h").write_text(tpl.CONTROLLER_H.substitute(
        common, guard=f"{name.upper()}_CONTROLLER_H_INCLUDED"))
    (tmp / f"{name}_controller.c").write_text(tpl.CONTROLLER_C.substitute(
        common, t_nodes=_c_array(orbit.times), x_trim=_c_array(orbit.nodes),
        gain=_c_array(s.gains), u_trim=_c_array(s.u_trim), u_lower=_c_array(s.u_lower),
        u_upper=_c_array(s.u_upper)))
    pert_doc = ("given to export_c" if s.perturbation_given else
                f"default: {PERTURBATION_SCALE!r} * max(1, max_k |x*_k,i|)")
    pert_table = "\n".join(f" *   {nm:<12} {float(v)!r}" for nm, v in
                           zip(system.state_names, s.perturbation, strict=True))
    (tmp / "example.c").write_text(tpl.EXAMPLE_C.substitute(
        common, periods=s.periods, max_error=repr(MAX_ERROR), n_x=n,
        perturbation=_c_array(s.perturbation), perturbation_doc=pert_doc,
        perturbation_table=pert_table))
    (tmp / "Makefile").write_text(tpl.MAKEFILE.substitute(name=name))
    return (f"{name}.c", f"{name}.h", f"{name}_controller.c", f"{name}_controller.h",
            "example.c", "Makefile")


def _manifest(orbit: Any, s: _Settings, funcs: dict[str, ca.Function], docs: list[dict],
              structure: str, fixed: dict[str, float], formulation_hash: str, data_hash: str,
              h: float, t0: float, files: tuple[str, ...]) -> dict[str, Any]:
    from .. import __version__

    system = orbit.system

    def lim(v: float) -> float | None:
        return None if np.isinf(v) else float(v)

    functions = {}
    for d in docs:
        f = funcs[d["key"]]
        functions[f.name()] = {
            "description": d["doc"],
            "inputs": [{"name": f.name_in(i), "shape": list(f.size_in(i)), "doc": d["in"][i][2]}
                       for i in range(f.n_in())],
            "outputs": [{"name": f.name_out(i), "shape": list(f.size_out(i)),
                         "doc": d["out"][i][2]} for i in range(f.n_out())],
        }
    return {
        "generator": "orni_casadi.export",
        "format_version": FORMAT_VERSION,
        "orni_casadi_version": __version__,
        "casadi_version": ca.__version__,
        "name": s.name,
        "system": system.name,
        "integrator": orbit.integrator,
        "steps_per_segment": int(orbit.steps_per_segment),
        "structure": structure,
        "segments": int(orbit.nodes.shape[0]),
        "period": float(orbit.period),
        "h": h,
        "t0": t0,
        "time_unit": s.time_unit,
        "states": [{"name": nm, "unit": un} for nm, un in
                   zip(system.state_names, system.state_units, strict=True)],
        "inputs": [{"name": nm, "unit": s.input_units[j], "parameter_index": s.input_indices[j],
                    "trim": float(s.u_trim[j]), "lower": lim(s.u_lower[j]),
                    "upper": lim(s.u_upper[j])} for j, nm in enumerate(s.input_names)],
        "fixed_parameters": fixed,
        "functions": functions,
        "controller": {"function": f"{s.name}_controller_step",
                       "law": "u = clip(u_trim - K[k] (x - x_trim[k]), u_lower, u_upper)",
                       "gains_given": s.gains_given},
        "example": {"periods": s.periods, "perturbation": s.perturbation.tolist(),
                    "x_start": (orbit.nodes[0] + s.perturbation).tolist(),
                    "max_error": MAX_ERROR},
        "formulation_sha256": formulation_hash,
        "data_sha256": data_hash,
        "library": f"lib{s.name}.so",
        "files": list(files),
    }


# ------------------------------------------------------------------------------------ build
def _read_manifest(out_dir: str | os.PathLike) -> tuple[Path, dict]:
    path = Path(out_dir)
    if not path.is_dir():
        raise InputError(f"out_dir: {path} is not a directory")
    if not _is_export(path):
        raise InputError(f"out_dir: {path} holds no export (manifest.json missing or invalid)")
    return path, json.loads((path / "manifest.json").read_text())


def _find_cc() -> str:
    cc = shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")
    if cc is None:
        raise CompilerNotFoundError("no C compiler (cc, gcc or clang) found on the PATH")
    return cc


def _run(cmd: list[str], cwd: Path, timeout: float | None) -> None:
    try:
        proc = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=timeout,
                              check=False)
    except subprocess.TimeoutExpired as exc:
        raise BuildError(f"build timed out after {timeout} s: {' '.join(cmd)}") from exc
    if proc.returncode != 0:
        raise BuildError(f"build failed (exit {proc.returncode}): {' '.join(cmd)}",
                         (proc.stdout + proc.stderr).strip())


def build_export(out_dir: str | os.PathLike, *, timeout: float | None = 1800.0) -> Path:
    """Compile an export with its Makefile: ``lib<name>.so`` and ``example``.

    Parameters
    ----------
    out_dir : path
        Directory written by :func:`export_c`.
    timeout : float, optional
        Seconds allowed for the whole build.

    Returns
    -------
    Path
        The shared library.

    Raises
    ------
    CompilerNotFoundError
        No C compiler on the PATH.
    BuildError
        The compiler failed; the message includes its output.

    Notes
    -----
    Without ``make`` on the PATH the Makefile's commands are run directly with the compiler
    found (``cc``, ``gcc`` or ``clang``).
    """
    path, manifest = _read_manifest(out_dir)
    name = manifest["name"]
    cc = _find_cc()
    make = shutil.which("make")
    if make is not None:
        cmd = [make, "--no-print-directory"]
        if shutil.which("cc") is None:
            cmd.append(f"CC={cc}")
        _run(cmd, path, timeout)
    else:
        flags = ["-O2", "-fPIC"]
        objs = []
        for src in (f"{name}.c", f"{name}_controller.c"):
            obj = src[:-2] + ".o"
            _run([cc, *flags, "-c", "-o", obj, src], path, timeout)
            objs.append(obj)
        _run([cc, *flags, "-shared", "-o", f"lib{name}.so", *objs, "-lm"], path, timeout)
        _run([cc, *flags, "-o", "example", "example.c", *objs, "-lm"], path, timeout)
    lib = path / f"lib{name}.so"
    if not lib.is_file():
        raise BuildError(f"build finished but {lib} is missing")
    return lib


def load_export(out_dir: str | os.PathLike) -> dict[str, ca.Function]:
    """The compiled Functions of a built export, loaded with ``casadi.external``.

    Returns
    -------
    dict
        ``{"rhs", "jac_x", "jac_u", "flow", "flow_sens"}`` -> external Function.
    """
    path, manifest = _read_manifest(out_dir)
    name = manifest["name"]
    lib = path / f"lib{name}.so"
    if not lib.is_file():
        raise InputError(f"out_dir: {lib} not built yet; run build_export({str(path)!r})")
    return {key: ca.external(f"{name}_{key}", str(lib)) for key in _FUNCTIONS}


def compile_functions(functions: Sequence[ca.Function], directory: str | os.PathLike,
                      name: str, *, flags: Sequence[str] = ("-O2",),
                      timeout: float | None = 1800.0) -> Path:
    """Generate C for CasADi Functions and compile it to ``<directory>/lib<name>.so``.

    A lower-level helper (used by the benchmark): load the result with
    ``casadi.external(f.name(), str(path))``.
    """
    if not _NAME_RE.match(name):
        raise InputError(f"name: expected a C identifier, got {name!r}")
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    cc = _find_cc()
    cg = ca.CodeGenerator(f"{name}.c", _CODEGEN_OPTS)
    for f in functions:
        cg.add(f)
    cg.generate(str(directory) + os.sep)
    lib = directory / f"lib{name}.so"
    _run([cc, *flags, "-fPIC", "-shared", "-o", lib.name, f"{name}.c", "-lm"], directory,
         timeout)
    return lib


# ---------------------------------------------------------------------- Python counterpart
def expected_example_output(orbit: Any, *, inputs: Sequence[str] | str | None = None,
                            gains: Any = None, u_lower: Sequence[float] | None = None,
                            u_upper: Sequence[float] | None = None,
                            perturbation: Sequence[float] | None = None,
                            periods: int = 10) -> dict[str, Any]:
    """What the exported ``example`` prints, computed in Python.

    Runs :func:`orni_casadi.control.simulate_periodic_feedback` from x*_0 + perturbation with
    the same arguments as :func:`export_c` (same defaults).

    Returns
    -------
    dict
        ``{"final_state": list of float (None entries if the run diverged), "periods": P,
        "steps": S}`` with S the number of segments integrated.
    """
    from ..control.closed_loop import simulate_periodic_feedback
    from ..control.linearize import PeriodicLinearization, linearize_periodic

    orbit = _check_orbit(orbit)
    s = _resolve(orbit, inputs, gains, u_lower, u_upper, perturbation, periods, "x")
    system = orbit.system
    n_seg, n = orbit.nodes.shape[0], system.n_x
    if s.input_names:
        lin = linearize_periodic(orbit, list(s.input_names))
    else:
        lin = PeriodicLinearization(
            A=np.asarray(orbit.segment_matrices), B=np.zeros((n_seg, n, 0)), input_names=(),
            input_indices=(), u_trim=np.zeros(0), x_trim=np.asarray(orbit.nodes).copy(),
            times=np.asarray(orbit.times).copy(), period=float(orbit.period),
            state_names=tuple(system.state_names))
    x_start = np.asarray(orbit.nodes[0], dtype=float) + s.perturbation
    sim = simulate_periodic_feedback(orbit, lin, s.gains if s.gains_given else None, x_start,
                                     periods=s.periods, u_lower=s.u_lower, u_upper=s.u_upper,
                                     max_error=MAX_ERROR)
    final = sim.states[-1]
    if np.all(np.isfinite(final)):
        return {"final_state": [float(v) for v in final], "periods": s.periods,
                "steps": s.periods * n_seg}
    bad = np.flatnonzero(~np.all(np.isfinite(sim.states), axis=1))
    return {"final_state": [None] * n, "periods": s.periods, "steps": int(bad[0])}


def expected_final_state(orbit: Any, **kwargs: Any) -> np.ndarray:
    """Final state of the exported example computed in Python (NaN entries if it diverged).

    Takes the keyword arguments of :func:`expected_example_output`.
    """
    out = expected_example_output(orbit, **kwargs)
    return np.array([np.nan if v is None else v for v in out["final_state"]])

