"""orni-casadi: trim, stability and control of periodically forced systems with CasADi.

Layers, bottom up: :mod:`system` (the ODE), :mod:`discretization` (how an orbit is
transcribed), :mod:`integrators` (segment maps with exact sensitivities), :mod:`orbits` (the
orbit protocol, multiple shooting and collocation behind one Newton driver), :mod:`stability`
(Floquet), :mod:`continuation` (branches and bifurcations), :mod:`control`, :mod:`optim`,
:mod:`export`, then the applications
(:mod:`orni_casadi.ornithopter`) and the command line (:mod:`orni_casadi.cli`).
"""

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
