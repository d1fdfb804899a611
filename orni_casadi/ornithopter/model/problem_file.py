"""Reading and writing the optimisation tools' files next to the problem files.

* :func:`load_optimize_spec` reads a bounds file (decision parameters and their bounds) into an
  :class:`OptimizeSpec`, converting every bound through the shared unit table of :mod:`.units`
  after checking that its unit has the parameter's dimension.
* :func:`write_problem_file` writes a copy of a problem file with new parameter values, keeping
  its layout and comments (:func:`problem_file_text` rewrites the text, :func:`changed_values`
  picks the values worth writing).

The problem files themselves are read by :mod:`.params`.
"""

from __future__ import annotations

import math
import re
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType

from ...errors import InputError, ProblemFileError
from ...io import write_text_atomic
from . import params
from .params import Problem, load_problem
from .units import SI_UNITS, UNITS, dimension_of, dimension_of_si, unit_factor
from .vehicle import STATE_NAMES

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

__all__ = [
    "OptimizeSpec",
    "changed_values",
    "load_optimize_spec",
    "parameter_dimension",
    "problem_file_text",
    "write_problem_file",
]

# ----------------------------------------------------------------------------- bounds files
@dataclass(frozen=True)
class OptimizeSpec:
    """Decision parameters and bounds read from a TOML file (:func:`load_optimize_spec`).

    Attributes
    ----------
    free : tuple of str or None
        Decision parameters (None: the caller's default).
    bounds : dict name -> (lower, upper)
        SI units, radians.
    """

    free: tuple[str, ...] | None
    bounds: Mapping[str, tuple[float, float]]


def parameter_dimension(name: str, problem: Problem | None = None) -> str | None:
    """The physical dimension of a model parameter (``"inertia"``, ``"angle"``, …).

    Parameters
    ----------
    name : str
        A parameter name (an entry of ``Ornithopter.param_names``, e.g. ``"I_y"`` or the
        harmonic coefficient ``"phi_cos_2"``).
    problem : Problem, optional
        Take the dimension from this problem's quantities; without it (or for a name the
        problem does not have) from the problem-file schema of :mod:`.params`.

    Returns
    -------
    str or None
        The dimension, None for a name that is no physical parameter.
    """
    if problem is not None and name in problem.quantities:
        return dimension_of_si(problem.quantities[name].si_unit)
    return params.schema_dimension(name)


def load_optimize_spec(path: str | Path, problem: Problem | None = None) -> OptimizeSpec:
    """Read decision parameters and bounds from a TOML file.

    Format (the table may be ``[optimize]`` or the file's top level)::

        [optimize]
        free = ["delta_e", "C_t"]            # optional
        [optimize.bounds]
        delta_e = { lower = -20, upper = 20, unit = "deg" }
        I_y = { lower = 5e-4, upper = 1e-2, unit = "kg*m^2", source = "assumed" }

    Parameters
    ----------
    path : str or Path
        The bounds file.
    problem : Problem, optional
        The problem the bounds are for: parameter names and dimensions are checked against
        its quantities (default: against the problem-file schema).

    Returns
    -------
    OptimizeSpec
        Bounds in SI units (radians).

    Notes
    -----
    Units are those of the shared table (:data:`.units.UNITS`: deg or rad, Hz, kg*m^2, m, cm,
    cm^2, 1, …), and each bound's unit must have its parameter's dimension; ``source`` is
    optional and not used.

    Raises
    ------
    ProblemFileError
        Unreadable file, unknown key, parameter or unit, a unit of the wrong dimension (e.g.
        ``I_y`` in ``"deg"``), non-numeric or inverted bounds; the message names the file and
        the key.
    """
    path = Path(path)
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise ProblemFileError(f"{path}: cannot read the bounds file ({exc})") from exc
    tab = doc.get("optimize", doc)
    unknown = set(tab) - {"free", "bounds"}
    if unknown:
        raise ProblemFileError(f"{path}: [optimize]: unknown key(s) {sorted(unknown)} "
                               "(allowed: free, bounds)")
    free = tab.get("free")
    if free is not None and (not isinstance(free, list)
                             or not all(isinstance(v, str) for v in free)):
        raise ProblemFileError(f"{path}: [optimize].free: expected a list of parameter names, "
                               f"got {free!r}")
    bounds: dict[str, tuple[float, float]] = {}
    for name, raw in tab.get("bounds", {}).items():
        where = f"{path}: [optimize.bounds].{name}"
        if not isinstance(raw, Mapping) or not {"lower", "upper", "unit"} <= set(raw) \
                or set(raw) - {"lower", "upper", "unit", "source"}:
            raise ProblemFileError(f"{where}: expected {{ lower = …, upper = …, unit = \"…\" }}"
                                   f", got {raw!r}")
        dim = parameter_dimension(name, problem)
        if dim is None:
            raise ProblemFileError(f"{where}: unknown parameter {name!r}")
        unit = raw["unit"]
        if not isinstance(unit, str) or dimension_of(unit) != dim:
            found = dimension_of(unit) if isinstance(unit, str) else None
            what = f"a unit of {found}" if found else "an unknown unit"
            raise ProblemFileError(f"{where}.unit: expected one of {list(UNITS[dim])} ({dim}, "
                                   f"SI {SI_UNITS[dim]}), got {unit!r} ({what})")
        factor = unit_factor(unit, dim)
        vals = []
        for key in ("lower", "upper"):
            v = raw[key]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ProblemFileError(f"{where}.{key}: expected a finite number, got {v!r}")
            vals.append(float(v) * factor)
        if not vals[0] < vals[1]:
            raise ProblemFileError(f"{where}: expected lower < upper, got {raw['lower']!r}, "
                                   f"{raw['upper']!r}")
        bounds[name] = (vals[0], vals[1])
    return OptimizeSpec(None if free is None else tuple(free), MappingProxyType(bounds))


# ----------------------------------------------------------------------------- problem files
_TABLE_RE = re.compile(r"^\s*\[([^\]]+)\]\s*(#.*)?$")


_HEADER_MARK = "# Orbit of this file"


def _replace_header(lines: list[str], header: Sequence[str]) -> list[str]:
    """Replace (or insert after the leading comments) the block that starts with
    ``# Orbit of this file`` and continues with lines starting ``#   ``."""
    block = [f"{_HEADER_MARK} (written by orni's optimisation tools):\n"]
    block += [f"#   {h}\n" for h in header]
    start = next((i for i, ln in enumerate(lines) if ln.startswith(_HEADER_MARK)), None)
    if start is not None:
        end = start + 1
        while end < len(lines) and lines[end].startswith("#   "):
            end += 1
        return lines[:start] + block + lines[end:]
    k = 0
    while k < len(lines) and lines[k].startswith("#"):
        k += 1
    return lines[:k] + block + lines[k:]


def problem_file_text(text: str, values: Mapping[str, float], *, units: Mapping[str, str],
                      tag: str = "calibrated", note: str | None = None, digits: int = 6,
                      header: Sequence[str] | None = None, name: str | None = None) -> str:
    """Rewrite the ``value``/``source`` of some parameters in a problem file's text.

    Parameters
    ----------
    text : str
        The problem file (TOML with ``key = { value = …, unit = "…", source = "…" }`` lines).
    values : mapping name -> float
        New values in SI units (radians), converted to each key's unit in the file.
    units : mapping name -> str
        The file unit of each key (``Problem.quantities[name].unit``).
    tag : str
        The new source tag of the changed values.
    note : str, optional
        A comment for the changed lines (replaces their trailing comment).
    digits : int
        Significant digits written.
    header : sequence of str, optional
        Comment lines stating the orbit's numbers, written as a block that starts with
        ``# Orbit of this file`` (replaced if present, else inserted after the leading
        comments).
    name : str, optional
        A new ``[meta].name``.

    Returns
    -------
    str
        The new text; everything else (tables, comments, order) is kept.

    Raises
    ------
    InputError
        A key is not found as a ``{ value = … }`` line, or its unit is unknown.
    """
    lines = text.splitlines(keepends=True)
    done: set[str] = set()
    table = ""
    for i, line in enumerate(lines):
        mt = _TABLE_RE.match(line)
        if mt:
            table = mt.group(1).strip()
            continue
        if table.startswith("control"):
            continue  # limits and perturbations are not the parameter values
        if name is not None and table == "meta" and re.match(r"^\s*name\s*=", line):
            lines[i] = f'name = "{name}"\n'
            continue
        mk = re.match(r"^(\s*)([A-Za-z_][A-Za-z0-9_]*)(\s*=\s*\{\s*value\s*=\s*)([^,]+?)"
                      r"(\s*,\s*unit\s*=\s*\"([^\"]*)\"\s*,\s*source\s*=\s*\")([^\"]*)(\"\s*\})"
                      r"(.*?)(\r?\n)?$", line)
        if not mk or mk.group(2) not in values or mk.group(2) in done:
            continue
        name = mk.group(2)
        unit = units.get(name, mk.group(6))
        if dimension_of(unit) is None:
            raise InputError(f"problem file: unknown unit {unit!r} of {name!r}")
        v = float(values[name]) / unit_factor(unit)
        num = f"{v:.{digits}g}"
        if "e" not in num and "." not in num:
            num += ".0"
        comment = f"  # {note}" if note else mk.group(9)
        lines[i] = (f"{mk.group(1)}{name}{mk.group(3)}{num}{mk.group(5)}{tag}{mk.group(8)}"
                    f"{comment}{mk.group(10) or ''}")
        done.add(name)
    missing = sorted(set(values) - done)
    if missing:
        raise InputError(f"problem file: no `key = {{ value = … }}` line for {missing}")
    if header:
        lines = _replace_header(lines, header)
    return "".join(lines)


def changed_values(problem: Problem, values: Mapping[str, float], *, rtol: float = 1e-6
                   ) -> dict[str, float]:
    """The entries of ``values`` that differ from the problem's, i.e. those worth rewriting.

    Parameters
    ----------
    problem : Problem
        The problem the values are compared with.
    values : mapping name -> float
        New values (SI, radians).
    rtol : float
        A value differs when it moves by more than ``rtol`` · max(|old|, the factor of its
        file unit).

    Returns
    -------
    dict name -> float
    """
    old = problem.param_dict()
    out = {}
    for k, v in values.items():
        ref = old[k]
        unit = problem.quantities[k].unit if k in problem.quantities else "1"
        scale = max(abs(ref), unit_factor(unit) if dimension_of(unit) else 1.0)
        if abs(float(v) - ref) > rtol * scale:
            out[k] = float(v)
    return out


def write_problem_file(problem: Problem, values: Mapping[str, float], path: str | Path, *,
                       tag: str = "calibrated", note: str | None = None,
                       header: Sequence[str] | None = None, name: str | None = None,
                       initial_state: Sequence[float] | None = None) -> dict[str, float]:
    """Write a copy of ``problem``'s file with new parameter values (same layout).

    Only values that change (:func:`changed_values`) are rewritten. The written file is read
    back with ``load_problem`` (a format check).

    Parameters
    ----------
    problem : Problem
        The problem whose file (``problem.path``) is copied.
    values : mapping name -> float
        New parameter values (SI, radians).
    path : str or Path
        The new file (written atomically).
    tag : str
        Source tag of the changed values.
    note : str, optional
        Comment on the changed lines.
    header : sequence of str, optional
        Comment lines of the ``# Orbit of this file`` block (see :func:`problem_file_text`).
    name : str, optional
        A new ``[meta].name``.
    initial_state : sequence of 4 float, optional
        (U, W, Q, Θ) in SI; replaces the file's ``[initial_state]`` values if it has that
        table.

    Returns
    -------
    dict name -> float
        The changed values (SI).

    Raises
    ------
    InputError
        A value cannot be written (a coefficient of a named set: use ``coefficients =
        "custom"``; a list-valued harmonic coefficient).
    """
    src = Path(problem.path)
    text = src.read_text(encoding="utf-8")
    changed = changed_values(problem, values)
    fixed_by_set = [k for k in changed if k in ("C_T", "C_R", "C_D0", "C_D90")
                    and problem.aero.coefficients != "custom"]
    if fixed_by_set:
        raise InputError(f"write_problem_file: {fixed_by_set} are fixed by the coefficient set "
                         f"{problem.aero.coefficients!r}; use coefficients = \"custom\"")
    units = {k: problem.quantities[k].unit for k in changed}
    vals = dict(changed)
    if initial_state is not None and problem.initial_state is not None:
        st = dict(zip(STATE_NAMES, (float(v) for v in initial_state), strict=True))
        ist = _initial_state_text(text, st)
        text = ist
    text = problem_file_text(text, vals, units=units, tag=tag, note=note, header=header,
                             name=name)
    out = write_text_atomic(path, text)
    load_problem(out)
    return changed


def _initial_state_text(text: str, state: Mapping[str, float]) -> str:
    lines = text.splitlines(keepends=True)
    table = ""
    for i, line in enumerate(lines):
        mt = _TABLE_RE.match(line)
        if mt:
            table = mt.group(1).strip()
            continue
        if table != "initial_state":
            continue
        mk = re.match(r"^(\s*)(U|W|Q|Theta)(\s*=\s*\{\s*value\s*=\s*)([^,]+?)"
                      r"(\s*,\s*unit\s*=\s*\"([^\"]*)\".*)$", line, re.S)
        if mk:
            unit = mk.group(6)
            v = state[mk.group(2)] / (unit_factor(unit) if dimension_of(unit) else 1.0)
            lines[i] = f"{mk.group(1)}{mk.group(2)}{mk.group(3)}{v:.6g}{mk.group(5)}"
    return "".join(lines)
