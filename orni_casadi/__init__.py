"""orni-casadi: trim, stability and control of periodically forced systems with CasADi.

Layers, bottom up: :mod:`system` (the ODE), :mod:`discretization` (how an orbit is
transcribed), :mod:`integrators` (segment maps with exact sensitivities), :mod:`orbits` (the
orbit protocol, multiple shooting and collocation behind one Newton driver), :mod:`stability`
(Floquet), :mod:`control`, :mod:`optim`, :mod:`export`, then the applications
(:mod:`orni_casadi.ornithopter`) and the command line (:mod:`orni_casadi.cli`).
"""

from . import optim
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

__all__ = [
    "INTEGRATORS",
    "ArmijoLineSearch",
    "AveragedEquilibrium",
    "BuildError",
    "Collocation",
    "CollocationOrbit",
    "ConvergenceError",
    "ExportResult",
    "FeedbackSimulation",
    "FloquetResult",
    "InputError",
    "NewtonReport",
    "NotStabilizableError",
    "OCPResult",
    "Orbit",
    "OrniError",
    "PeriodicLQRResult",
    "PeriodicLinearization",
    "PeriodicOCP",
    "PeriodicOrbit",
    "PeriodicSystem",
    "ProblemFileError",
    "Shooting",
    "Grid",
    "OrbitTask",
    "SweepResult",
    "SolverError",
    "averaged_equilibrium",
    "build_export",
    "check_jacobian",
    "check_segment_sensitivity",
    "export_c",
    "find_periodic_orbit",
    "find_periodic_orbit_collocation",
    "floquet",
    "floquet_from_collocation",
    "linearize_periodic",
    "liouville_check",
    "load_export",
    "optim",
    "periodic_lqr",
    "product_eigenvalues",
    "segment_map",
    "simulate",
    "simulate_periodic_feedback",
    "sweep",
]
__version__ = "0.1.0"
