"""Export, step 3: compile an export with the system C compiler and load it back.

:func:`build_export` runs ``make`` (``cc -O2``) in the package; :func:`load_export` loads the
shared library as CasADi Functions; :func:`compile_functions` compiles any Functions to a
shared library (used by the tests and benchmarks).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from collections.abc import Sequence
from pathlib import Path

import casadi as ca

from ..errors import BuildError, InputError
from .functions import C_IDENTIFIER, CODEGEN_OPTIONS, FUNCTION_KEYS
from .package import is_export

__all__ = ["CompilerNotFoundError", "build_export", "compile_functions", "load_export"]


class CompilerNotFoundError(BuildError):
    """No C compiler (``cc``) on the PATH."""



# ------------------------------------------------------------------------------------ build
def _read_manifest(out_dir: str | os.PathLike) -> tuple[Path, dict]:
    path = Path(out_dir)
    if not path.is_dir():
        raise InputError(f"out_dir: {path} is not a directory")
    if not is_export(path):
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
        extra = manifest.get("build", {})
        objs = []
        for src in (f"{name}.c", f"{name}_controller.c", *extra.get("sources", ())):
            obj = src[:-2] + ".o"
            _run([cc, *flags, "-c", "-o", obj, src], path, timeout)
            objs.append(obj)
        _run([cc, *flags, "-shared", "-o", f"lib{name}.so", *objs, "-lm"], path, timeout)
        programs = {"example": "example.c", **extra.get("programs", {})}
        for prog, src in programs.items():
            _run([cc, *flags, "-o", prog, src, *objs, "-lm"], path, timeout)
    lib = path / f"lib{name}.so"
    if not lib.is_file():
        raise BuildError(f"build finished but {lib} is missing")
    return lib


def load_export(out_dir: str | os.PathLike) -> dict[str, ca.Function]:
    """The compiled Functions of a built export, loaded with ``casadi.external``.

    Parameters
    ----------
    out_dir : path
        The export directory (after :func:`build_export`).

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
    return {key: ca.external(f"{name}_{key}", str(lib)) for key in FUNCTION_KEYS}


def compile_functions(functions: Sequence[ca.Function], directory: str | os.PathLike,
                      name: str, *, flags: Sequence[str] = ("-O2",),
                      timeout: float | None = 1800.0) -> Path:
    """Generate C for CasADi Functions and compile it to ``<directory>/lib<name>.so``.

    A lower-level helper (used by the benchmark): load the result with
    ``casadi.external(f.name(), str(path))``.

    Parameters
    ----------
    functions : sequence of casadi.Function
        The Functions to generate.
    directory : path
        Where the C file and the library go (created if missing).
    name : str
        Library and file name, a C identifier.
    flags : sequence of str
        Compiler flags.
    timeout : float or None
        Seconds the compiler may take.
    """
    if not C_IDENTIFIER.match(name):
        raise InputError(f"name: expected a C identifier, got {name!r}")
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    cc = _find_cc()
    cg = ca.CodeGenerator(f"{name}.c", dict(CODEGEN_OPTIONS))
    for f in functions:
        cg.add(f)
    cg.generate(str(directory) + os.sep)
    lib = directory / f"lib{name}.so"
    _run([cc, *flags, "-fPIC", "-shared", "-o", lib.name, f"{name}.c", "-lm"], directory,
         timeout)
    return lib


