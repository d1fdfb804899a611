"""The one unit table of the ornithopter's files: units by physical dimension, factors to SI.

Problem files (:mod:`.params`), the bounds files of the optimisation tools and the problem-file
writer (:mod:`.problem_file`) all convert through this table, so a value can only be read in a
unit of its own dimension: ``I_y`` bounds in ``"deg"`` are an error naming the key, not a
silent factor.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from types import MappingProxyType

__all__ = ["PROBLEM_FILE_UNITS", "SI_UNITS", "UNITS", "dimension_of", "dimension_of_si",
           "file_unit", "in_file_units", "unit_factor"]

_DEG = math.pi / 180.0

#: Each physical dimension: the units accepted and their factor to SI.
UNITS: Mapping[str, Mapping[str, float]] = MappingProxyType({
    "mass": MappingProxyType({"kg": 1.0, "g": 1e-3}),
    "length": MappingProxyType({"m": 1.0, "cm": 1e-2, "mm": 1e-3}),
    "area": MappingProxyType({"m^2": 1.0, "cm^2": 1e-4}),
    "inertia": MappingProxyType({"kg*m^2": 1.0, "kg m^2": 1.0, "g*cm^2": 1e-7}),
    "density": MappingProxyType({"kg/m^3": 1.0}),
    "acceleration": MappingProxyType({"m/s^2": 1.0}),
    "velocity": MappingProxyType({"m/s": 1.0}),
    "rate": MappingProxyType({"rad/s": 1.0, "deg/s": _DEG}),
    "frequency": MappingProxyType({"Hz": 1.0}),
    "angle": MappingProxyType({"deg": _DEG, "rad": 1.0}),
    "dimensionless": MappingProxyType({"1": 1.0}),
})

#: The SI unit of each dimension (angles in radians).
SI_UNITS: Mapping[str, str] = MappingProxyType({
    "mass": "kg", "length": "m", "area": "m^2", "inertia": "kg*m^2", "density": "kg/m^3",
    "acceleration": "m/s^2", "velocity": "m/s", "rate": "rad/s", "frequency": "Hz",
    "angle": "rad", "dimensionless": "1"})

#: The units a problem file's physical keys may use: :data:`UNITS`, except that angles are
#: written in degrees (the schema's angle ranges are stated in degrees).
PROBLEM_FILE_UNITS: Mapping[str, Mapping[str, float]] = MappingProxyType({
    dim: (MappingProxyType({"deg": table["deg"]}) if dim == "angle" else table)
    for dim, table in UNITS.items()})

_DIMENSION = {unit: dim for dim, table in UNITS.items() for unit in table}
if len(_DIMENSION) != sum(len(t) for t in UNITS.values()):  # pragma: no cover - table check
    raise AssertionError("units: a unit is listed under two dimensions")
_DIMENSION_OF_SI = {si: dim for dim, si in SI_UNITS.items()}


def dimension_of(unit: str) -> str | None:
    """The dimension of a unit (e.g. ``"cm^2"`` → ``"area"``), None if the unit is unknown.

    Parameters
    ----------
    unit : str
        A unit as written in a file.

    Returns
    -------
    str or None
    """
    return _DIMENSION.get(unit)


def dimension_of_si(si_unit: str) -> str:
    """The dimension whose SI unit is ``si_unit`` (e.g. ``"rad"`` → ``"angle"``).

    Parameters
    ----------
    si_unit : str
        One of :data:`SI_UNITS`' values.

    Returns
    -------
    str

    Raises
    ------
    KeyError
        Not an SI unit of the table.
    """
    return _DIMENSION_OF_SI[si_unit]


def unit_factor(unit: str, dimension: str | None = None) -> float:
    """The factor from ``unit`` to SI (``value_si = value * factor``).

    Parameters
    ----------
    unit : str
        A unit of :data:`UNITS`.
    dimension : str, optional
        The dimension the unit must have.

    Returns
    -------
    float

    Raises
    ------
    KeyError
        Unknown unit, or a unit of another dimension than ``dimension`` (the message says
        which units the dimension takes).
    """
    dim = _DIMENSION.get(unit)
    if dim is None:
        raise KeyError(f"unknown unit {unit!r}")
    if dimension is not None and dim != dimension:
        raise KeyError(f"unit {unit!r} is a unit of {dim}, expected one of "
                       f"{list(UNITS[dimension])} ({dimension})")
    return UNITS[dim][unit]


def file_unit(problem, name: str) -> tuple[str, float]:
    """A parameter's unit as the problem file writes it, and its factor to SI.

    Parameters
    ----------
    problem : Problem
        The problem (its ``quantities`` give the units as written).
    name : str
        The parameter's name.

    Returns
    -------
    unit : str
        As written (``"deg"``, ``"Hz"``, ``"1"``), ``""`` for a name without a quantity.
    factor : float
        ``value_si = value * factor``.

    Raises
    ------
    KeyError
        A unit the table does not know.
    """
    q = getattr(problem, "quantities", {}).get(name)
    if q is None or not q.unit:
        return "", 1.0
    return q.unit, float(unit_factor(q.unit))


def in_file_units(problem, name: str, value: float, fmt: str = ".6g") -> str:
    """A parameter's SI value as the problem file writes it: ``"10 deg"`` (degrees in,
    degrees out), ``"4.5 Hz"``, or the bare number for a dimensionless or unknown name.

    Parameters
    ----------
    problem : Problem
        The problem (its ``quantities`` give the units as written).
    name : str
        The parameter's name.
    value : float
        Its value in SI units (radians for angles).
    fmt : str
        Format of the number.

    Returns
    -------
    str
    """
    try:
        unit, factor = file_unit(problem, name)
    except KeyError:  # a unit the table does not know: the SI value, marked so
        return f"{value:{fmt}} (SI)"
    return f"{value / factor:{fmt}}" + (f" {unit}" if unit and unit != "1" else "")
