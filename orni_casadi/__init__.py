"""orni-casadi: trim, stability and control of periodically forced systems with CasADi.

Layers, bottom up: :mod:`system` (the ODE), :mod:`discretization` (how an orbit is
transcribed), :mod:`integrators` (segment maps with exact sensitivities), :mod:`orbits` (the
orbit protocol, multiple shooting and collocation behind one Newton driver), :mod:`stability`
(Floquet), :mod:`continuation` (branches and bifurcations), :mod:`control`, :mod:`optim`,
:mod:`export`, then the applications
(:mod:`orni_casadi.ornithopter`) and the command line (:mod:`orni_casadi.cli`).
"""

# The names of the public API are loaded on first use (PEP 562), not when the package is
# imported: ``import orni_casadi.errors`` (the command line's first import) must not pay for
# CasADi and SciPy, and ``orni --help`` stays fast. ``oc.X``, ``from orni_casadi import X``,
# ``from orni_casadi import *`` and ``dir(orni_casadi)`` work as with eager imports; the
# imports below are the same for type checkers and readers.
from __future__ import annotations

import importlib
import importlib.util
import sys
from types import ModuleType
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from . import optim
    from .continuation import (
        Bifurcation,
        Branch,
        ContinuationSettings,
        continue_bifurcation,
        continue_equilibrium,
        continue_orbit,
        multiplier_sensitivity,
        orbit_from_hopf,
        switch_branch,
    )
    from .control import (
        FeedbackSimulation,
        PeriodicLinearization,
        PeriodicLQRResult,
        linearize_periodic,
        periodic_lqr,
        simulate_periodic_feedback,
    )
    from .discretization import Collocation, Shooting
    from .errors import (
        BuildError,
        ConvergenceError,
        InputError,
        NotStabilizableError,
        OrniError,
        ProblemFileError,
        SolverError,
    )
    from .export import ExportResult, build_export, export_c, load_export
    from .integrators import INTEGRATORS, segment_map, simulate
    from .optim import OCPResult, PeriodicOCP
    from .orbits import (
        ArmijoLineSearch,
        AveragedEquilibrium,
        CollocationOrbit,
        NewtonReport,
        Orbit,
        PeriodicOrbit,
        ShootingProblem,
        TrustRegionDogleg,
        averaged_equilibrium,
        find_periodic_orbit,
        find_periodic_orbit_collocation,
    )
    from .stability import (
        FloquetResult,
        check_jacobian,
        check_segment_sensitivity,
        floquet,
        floquet_from_collocation,
        liouville_check,
        product_eigenvalues,
    )
    from .sweep import Grid, OrbitTask, SweepResult, sweep
    from .system import PeriodicSystem

#: Public name -> the sub-module (relative to this package) that defines it; ``""``: the
#: name is a sub-package of its own.
_EXPORTS: dict[str, str] = {
    "optim": "",  # the sub-package itself
    "Bifurcation": "continuation",
    "Branch": "continuation",
    "ContinuationSettings": "continuation",
    "continue_bifurcation": "continuation",
    "continue_equilibrium": "continuation",
    "continue_orbit": "continuation",
    "multiplier_sensitivity": "continuation",
    "orbit_from_hopf": "continuation",
    "switch_branch": "continuation",
    "FeedbackSimulation": "control",
    "PeriodicLinearization": "control",
    "PeriodicLQRResult": "control",
    "linearize_periodic": "control",
    "periodic_lqr": "control",
    "simulate_periodic_feedback": "control",
    "Collocation": "discretization",
    "Shooting": "discretization",
    "BuildError": "errors",
    "ConvergenceError": "errors",
    "InputError": "errors",
    "NotStabilizableError": "errors",
    "OrniError": "errors",
    "ProblemFileError": "errors",
    "SolverError": "errors",
    "ExportResult": "export",
    "build_export": "export",
    "export_c": "export",
    "load_export": "export",
    "INTEGRATORS": "integrators",
    "segment_map": "integrators",
    "simulate": "integrators",
    "OCPResult": "optim",
    "PeriodicOCP": "optim",
    "ArmijoLineSearch": "orbits",
    "AveragedEquilibrium": "orbits",
    "CollocationOrbit": "orbits",
    "NewtonReport": "orbits",
    "Orbit": "orbits",
    "PeriodicOrbit": "orbits",
    "ShootingProblem": "orbits",
    "TrustRegionDogleg": "orbits",
    "averaged_equilibrium": "orbits",
    "find_periodic_orbit": "orbits",
    "find_periodic_orbit_collocation": "orbits",
    "FloquetResult": "stability",
    "check_jacobian": "stability",
    "check_segment_sensitivity": "stability",
    "floquet": "stability",
    "floquet_from_collocation": "stability",
    "liouville_check": "stability",
    "product_eigenvalues": "stability",
    "Grid": "sweep",
    "OrbitTask": "sweep",
    "SweepResult": "sweep",
    "sweep": "sweep",
    "PeriodicSystem": "system",
}

__all__ = [
    "ArmijoLineSearch",
    "AveragedEquilibrium",
    "Bifurcation",
    "Branch",
    "BuildError",
    "Collocation",
    "CollocationOrbit",
    "ContinuationSettings",
    "ConvergenceError",
    "ExportResult",
    "FeedbackSimulation",
    "FloquetResult",
    "Grid",
    "INTEGRATORS",
    "InputError",
    "NewtonReport",
    "NotStabilizableError",
    "OCPResult",
    "Orbit",
    "OrbitTask",
    "OrniError",
    "PeriodicLQRResult",
    "PeriodicLinearization",
    "PeriodicOCP",
    "PeriodicOrbit",
    "PeriodicSystem",
    "ProblemFileError",
    "Shooting",
    "ShootingProblem",
    "SolverError",
    "SweepResult",
    "TrustRegionDogleg",
    "averaged_equilibrium",
    "build_export",
    "check_jacobian",
    "check_segment_sensitivity",
    "continue_bifurcation",
    "continue_equilibrium",
    "continue_orbit",
    "export_c",
    "find_periodic_orbit",
    "find_periodic_orbit_collocation",
    "floquet",
    "floquet_from_collocation",
    "linearize_periodic",
    "liouville_check",
    "load_export",
    "multiplier_sensitivity",
    "optim",
    "orbit_from_hopf",
    "periodic_lqr",
    "product_eigenvalues",
    "segment_map",
    "simulate",
    "simulate_periodic_feedback",
    "sweep",
    "switch_branch",
]
__version__ = "0.1.0"


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is not None:
        value = (importlib.import_module(f"{__name__}.{name}") if module == ""
                 else getattr(importlib.import_module(f"{__name__}.{module}"), name))
        # Bound on the package (next access is a plain attribute) in the module's own
        # dictionary, past the guard of _Package.__setattr__.
        globals()[name] = value
        return value
    if importlib.util.find_spec(f"{__name__}.{name}") is not None:
        # A sub-package read as an attribute (``oc.stability.floquet``), as after the eager
        # imports of earlier versions.
        return importlib.import_module(f"{__name__}.{name}")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


class _Package(ModuleType):
    """The package's module type: an export named like a sub-package stays the export.

    ``oc.sweep`` is the function :func:`orni_casadi.sweep.sweep`; the import system binds a
    sub-package on its parent when it is first imported, which would make ``oc.sweep`` the
    sub-package once anything imported ``orni_casadi.sweep.engine``. With the eager imports
    of earlier versions the function was bound after that; lazily, the binding is refused.
    """

    def __setattr__(self, name: str, value) -> None:
        if (name in _EXPORTS and _EXPORTS[name] != "" and isinstance(value, ModuleType)
                and value.__name__ == f"{__name__}.{name}"):
            return
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package
