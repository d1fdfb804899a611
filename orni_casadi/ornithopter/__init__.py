"""The ornithopter application: Dietl & Garcia (2008) longitudinal flight.

Build a model from a problem file and hand ``model.system`` to the generic engine::

    from orni_casadi.ornithopter import Ornithopter, load_problem
    model = Ornithopter(load_problem("problems/dietl_garcia_2008.toml"))
    model.system            # PeriodicSystem over (U, W, Q, Theta), period 1/f

``[aero].model`` selects the aerodynamics: ``"wang"`` (quasi-steady, :mod:`.model.aero`) or
``"delaurier"`` (modified strip theory, :mod:`.model.delaurier`). The sub-packages follow the
work: :mod:`.model` (problem files, kinematics, aerodynamics, tail, the vehicle),
:mod:`.flight` (trim, envelope, frozen airframe, sting, periodic LQR, report and figures),
:mod:`.parametric` (branches, boundaries, maps, the sweep task), :mod:`.design` (NLPs,
calibration, manoeuvres) and :mod:`.commands` (the ``orni`` commands); each imports only the
ones before it, and the figures are not imported here so that the model does not load
matplotlib. :func:`trim` finds the trim limit cycle, :func:`trim_at` the trim at other
parameter values connected to it; :func:`stability_map` maps trims and their stability over
a plane of two parameters on Dask. The earlier flat module paths (``.vehicle``,
``.analysis`` …) still import, as the moved modules themselves (:mod:`.compat`).
"""

# The public names are loaded on first use (PEP 562): importing a command module of
# ``orni`` (which sits in this package) must not build the model's CasADi expressions, so
# that ``orni --help`` stays fast. The imports below are the same for type checkers.
from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

from . import compat

if TYPE_CHECKING:
    from .flight.sting import StingRun, sting_run
    from .flight.trim import Trim, trim, trim_at
    from .model.aero import (
        Coefficients,
        SectionLoads,
        added_mass,
        section_forces,
        section_velocity,
        to_body,
    )
    from .model.delaurier import (
        STALL_MODES,
        DeLaurierConstants,
        DeLaurierLoads,
        attached_weight,
        delaurier_section_forces,
        jones_theodorsen,
        strip_angles,
    )
    from .model.kinematics import (
        HarmonicKinematics,
        Kinematics,
        SinusoidalKinematics,
        WingMotion,
        kinematics_from_spec,
    )
    from .model.params import AERO_MODELS, COEFFICIENT_SETS, Problem, load_problem, parse_problem
    from .model.vehicle import LOAD_NAMES, STATE_NAMES, STATE_UNITS, Normalization, Ornithopter
    from .parametric.stability_map import BoundaryCurve, StabilityMap, stability_map

#: Public name -> the module (relative to this package) that defines it.
_EXPORTS: dict[str, str] = {
    "StingRun": "flight.sting",
    "sting_run": "flight.sting",
    "Trim": "flight.trim",
    "trim": "flight.trim",
    "trim_at": "flight.trim",
    "Coefficients": "model.aero",
    "SectionLoads": "model.aero",
    "added_mass": "model.aero",
    "section_forces": "model.aero",
    "section_velocity": "model.aero",
    "to_body": "model.aero",
    "STALL_MODES": "model.delaurier",
    "DeLaurierConstants": "model.delaurier",
    "DeLaurierLoads": "model.delaurier",
    "attached_weight": "model.delaurier",
    "delaurier_section_forces": "model.delaurier",
    "jones_theodorsen": "model.delaurier",
    "strip_angles": "model.delaurier",
    "HarmonicKinematics": "model.kinematics",
    "Kinematics": "model.kinematics",
    "SinusoidalKinematics": "model.kinematics",
    "WingMotion": "model.kinematics",
    "kinematics_from_spec": "model.kinematics",
    "AERO_MODELS": "model.params",
    "COEFFICIENT_SETS": "model.params",
    "Problem": "model.params",
    "load_problem": "model.params",
    "parse_problem": "model.params",
    "LOAD_NAMES": "model.vehicle",
    "STATE_NAMES": "model.vehicle",
    "STATE_UNITS": "model.vehicle",
    "Normalization": "model.vehicle",
    "Ornithopter": "model.vehicle",
    "BoundaryCurve": "parametric.stability_map",
    "StabilityMap": "parametric.stability_map",
    "stability_map": "parametric.stability_map",
}

compat.install()  # the earlier flat module paths (orni_casadi.ornithopter.vehicle …) work

__all__ = [
    "AERO_MODELS",
    "COEFFICIENT_SETS",
    "LOAD_NAMES",
    "STALL_MODES",
    "STATE_NAMES",
    "STATE_UNITS",
    "BoundaryCurve",
    "Coefficients",
    "DeLaurierConstants",
    "DeLaurierLoads",
    "HarmonicKinematics",
    "Kinematics",
    "Normalization",
    "Ornithopter",
    "Problem",
    "SectionLoads",
    "SinusoidalKinematics",
    "StabilityMap",
    "StingRun",
    "Trim",
    "WingMotion",
    "added_mass",
    "attached_weight",
    "delaurier_section_forces",
    "jones_theodorsen",
    "kinematics_from_spec",
    "load_problem",
    "parse_problem",
    "section_forces",
    "section_velocity",
    "stability_map",
    "sting_run",
    "strip_angles",
    "to_body",
    "trim",
    "trim_at",
]


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is not None:
        value = getattr(importlib.import_module(f"{__name__}.{module}"), name)
        globals()[name] = value
        return value
    # An earlier module name read as an attribute (``orni_casadi.ornithopter.analysis.trim``
    # after ``import orni_casadi.ornithopter``) imports the module that moved.
    if name in compat.MOVED:
        return importlib.import_module(f"{__name__}.{name}")
    if name in ("model", "flight", "parametric", "design", "commands"):
        return importlib.import_module(f"{__name__}.{name}")  # as after the eager imports
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
