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

from . import compat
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
    # An earlier module name read as an attribute (``orni_casadi.ornithopter.analysis.trim``
    # after ``import orni_casadi.ornithopter``) imports the module that moved.
    if name in compat.MOVED:
        import importlib

        return importlib.import_module(f"{__name__}.{name}")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
