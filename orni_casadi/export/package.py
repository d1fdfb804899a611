"""Export, step 2: write the C package (generated code, controller, example, Makefile).

:func:`export_c` writes into a temporary sibling folder and moves it into place at the end.

Shared with the other steps of the export (public names, not part of
:mod:`orni_casadi.export`'s own API): :func:`write_package` writes a package from checked
settings, with more content given as a :class:`PackageExtension` (the schedule of
:func:`~orni_casadi.export.export_tracking_c`); :func:`is_export` tells a folder holding an
export; :func:`c_array` formats numbers as the body of a C array.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import uuid
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

import casadi as ca
import numpy as np

from ..errors import InputError
from . import templates as tpl
from .functions import (
    CODEGEN_OPTIONS,
    FORMAT_VERSION,
    FUNCTION_KEYS,
    MAX_ERROR,
    PERTURBATION_SCALE,
    ExportSettings,
    build_functions,
    check_orbit,
    choose_structure,
    resolve_settings,
)

__all__ = ["ExportResult", "export_c", "export_files"]


@dataclass(frozen=True, eq=False)
class PackageExtension:
    """More content for a package (e.g. a finite-horizon schedule and its own example).

    Attributes
    ----------
    functions : Mapping[str, casadi.Function]
        Key -> Function named ``<name>_<key>``, generated into ``<name>.c`` next to the
        orbit's.
    docs : sequence of dict
        Their header documentation: one entry per Function with ``key``, ``doc`` and the
        ``in``/``out`` rows (name, shape, text, unit), as those of the orbit's Functions.
    write : callable
        ``write(folder)`` writes further files into the package folder and returns their
        names.
    sources : sequence of str
        C files among them compiled into the library.
    programs : Mapping[str, str]
        Executable -> its C source (linked against the library's objects).
    manifest : Mapping
        Merged into ``manifest.json``.
    """

    functions: Mapping[str, ca.Function]
    docs: Sequence[dict]
    write: Callable[[Path], Sequence[str]]
    sources: Sequence[str] = ()
    programs: Mapping[str, str] = field(default_factory=dict)
    manifest: Mapping[str, Any] = field(default_factory=dict)


# ------------------------------------------------------------------------------ text utilities
def _c_double(v: float) -> str:
    v = float(v)
    if np.isnan(v):
        raise InputError("export: NaN in an exported table")
    if np.isinf(v):
        return "HUGE_VAL" if v > 0 else "-HUGE_VAL"
    return repr(v)


def c_array(values: Any, per_line: int = 4) -> str:
    """The numbers of ``values`` (flattened) as the body of a C array initialiser.

    Parameters
    ----------
    values : array-like
        Finite numbers or ±inf (written ``HUGE_VAL``); an empty array gives ``0.0``, so the
        C array keeps a size of at least 1.
    per_line : int
        Numbers per line.

    Returns
    -------
    str
        Indented, comma-separated lines of exact (``repr``) doubles.

    Raises
    ------
    InputError
        A NaN among the values.
    """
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

    def __repr__(self) -> str:
        built = "built" if self.library.exists() else "not built"
        return (f"ExportResult({built}, {self.name!r} in {self.out_dir.name}/, "
                f"{self.structure}, {len(self.files)} files, {self.periods} periods)")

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
    if out.is_dir() and any(out.iterdir()) and not is_export(out):
        raise InputError(
            f"out_dir: {out} is not empty and holds no previous export (manifest.json); "
            "choose a new or empty directory"
        )
    return out


def is_export(path: Path) -> bool:
    """Whether ``path`` holds an export: a ``manifest.json`` written by :func:`export_c`.

    Parameters
    ----------
    path : Path
        A folder.

    Returns
    -------
    bool
    """
    try:
        data = json.loads((path / "manifest.json").read_text())
    except (OSError, ValueError):
        return False
    return isinstance(data, dict) and data.get("generator") == "orni_casadi.export"


def export_files(out: str | os.PathLike) -> set[str]:
    """What an export in the folder ``out`` wrote or built: its manifest, sources and the
    products of its Makefile (relative paths; empty when ``out`` holds no export).

    Parameters
    ----------
    out : path
        A folder written by :func:`export_c` (or any folder).
    """
    out = Path(out)
    try:
        man = json.loads((out / "manifest.json").read_text())
    except (OSError, ValueError):
        return set()
    if not isinstance(man, dict) or man.get("generator") != "orni_casadi.export":
        return set()
    name = str(man.get("name", ""))
    build = man.get("build") if isinstance(man.get("build"), dict) else {}
    files = {str(f) for f in man.get("files", ()) if isinstance(f, str)}
    sources = [f"{name}.c", f"{name}_controller.c", *map(str, build.get("sources", ()))]
    products = {f"lib{name}.so", "example", *map(str, build.get("programs", {}))}
    return files | {"manifest.json"} | {src[:-2] + ".o" for src in sources} | products


def _move_into_place(tmp: Path, out: Path) -> None:
    # The previous export (and what its Makefile built) is replaced; the user's own files
    # in the folder are kept.
    from ..io import replace_folder

    replace_folder(tmp, out, ours=export_files(out))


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
    orbit = check_orbit(orbit)
    s = resolve_settings(orbit, inputs, gains, u_lower, u_upper, perturbation, periods, name,
                         input_units, structure, time_unit)
    return write_package(orbit, out_dir, s)


def write_package(orbit: Any, out_dir: str | os.PathLike, settings: ExportSettings,
                  extension: Callable[[str], PackageExtension] | None = None) -> ExportResult:
    """Write the package of :func:`export_c` from a checked orbit and settings.

    Parameters
    ----------
    orbit : PeriodicOrbit
        The checked orbit (:func:`~orni_casadi.export.functions.check_orbit`).
    out_dir : path
        Directory to create (an empty directory or a previous export is replaced).
    settings : ExportSettings
        The checked settings (:func:`~orni_casadi.export.functions.resolve_settings`).
    extension : callable, optional
        ``extension(structure)`` -> :class:`PackageExtension`, called with the code structure
        chosen for the orbit's Functions: more content for the package.

    Returns
    -------
    ExportResult
    """
    s = settings
    out = _check_out_dir(out_dir)
    system = orbit.system
    n, m, n_seg = system.n_x, len(s.input_indices), orbit.nodes.shape[0]
    chosen = choose_structure(orbit, s.structure)
    funcs = build_functions(orbit, s.input_indices, s.name, chosen)
    docs = _function_docs(n, m, s.time_unit)
    ext = extension(chosen) if extension is not None else None
    if ext is not None:
        funcs.update(ext.functions)
        docs.extend(ext.docs)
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
        files = _write_files(tmp, orbit, s, funcs, docs, chosen, fixed, formulation_hash, h, t0,
                             ext)
        manifest = _manifest(orbit, s, funcs, docs, chosen, fixed, formulation_hash, data_hash,
                             h, t0, files)
        if ext is not None:
            manifest.update(ext.manifest)
            manifest["build"] = {"sources": list(ext.sources), "programs": dict(ext.programs)}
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


def _write_files(tmp: Path, orbit: Any, s: ExportSettings, funcs: dict[str, ca.Function],
                 docs: list[dict], structure: str, fixed: dict[str, float],
                 formulation_hash: str, h: float, t0: float,
                 ext: PackageExtension | None = None) -> tuple[str, ...]:
    import casadi

    from .. import __version__

    system = orbit.system
    n, m, n_seg = system.n_x, len(s.input_indices), orbit.nodes.shape[0]
    name = s.name
    cg = ca.CodeGenerator(f"{name}.c", dict(CODEGEN_OPTIONS))
    for key in (*FUNCTION_KEYS, *(ext.functions if ext is not None else ())):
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
        common, t_nodes=c_array(orbit.times), x_trim=c_array(orbit.nodes),
        gain=c_array(s.gains), u_trim=c_array(s.u_trim), u_lower=c_array(s.u_lower),
        u_upper=c_array(s.u_upper)))
    pert_doc = ("given to export_c" if s.perturbation_given else
                f"default: {PERTURBATION_SCALE!r} * max(1, max_k |x*_k,i|)")
    pert_table = "\n".join(f" *   {nm:<12} {float(v)!r}" for nm, v in
                           zip(system.state_names, s.perturbation, strict=True))
    (tmp / "example.c").write_text(tpl.EXAMPLE_C.substitute(
        common, periods=s.periods, max_error=repr(MAX_ERROR), n_x=n,
        perturbation=c_array(s.perturbation), perturbation_doc=pert_doc,
        perturbation_table=pert_table))
    extra_files: tuple[str, ...] = ()
    make = dict(name=name, extra_objs="", extra_programs="", extra_rules="")
    if ext is not None:
        extra_files = tuple(ext.write(tmp))
        objs = [src[:-2] + ".o" for src in ext.sources]
        rules = [f"{o}: {src} {src[:-2]}.h\n\t$(CC) $(CFLAGS) -c -o $@ {src}\n\n"
                 for o, src in zip(objs, ext.sources, strict=True)]
        rules += [f"{prog}: {src} $(OBJS) {name}.h {name}_controller.h\n"
                  f"\t$(CC) $(CFLAGS) -o $@ {src} $(OBJS) $(LDLIBS)\n\n"
                  for prog, src in ext.programs.items()]
        make.update(extra_objs="".join(" " + o for o in objs),
                    extra_programs="".join(" " + p for p in ext.programs),
                    extra_rules="".join(rules))
    (tmp / "Makefile").write_text(tpl.MAKEFILE.substitute(make))
    return (f"{name}.c", f"{name}.h", f"{name}_controller.c", f"{name}_controller.h",
            "example.c", "Makefile", *extra_files)


def _manifest(orbit: Any, s: ExportSettings, funcs: dict[str, ca.Function], docs: list[dict],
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


