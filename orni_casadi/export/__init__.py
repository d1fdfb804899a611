"""Export of a trim orbit, its model and its periodic controller as a self-contained C package.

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
``schedule_example.c`` (only from :func:`export_tracking_c`)
    A tracked trajectory flown with its time-varying gains (``<name>_schedule.c``), then the
    hand-over to the periodic controller; same output as the Python tracking simulation.
``Makefile``, ``manifest.json``
    ``make`` builds ``lib<name>.so`` and ``example`` with ``cc -O2 -fPIC -lm``; the manifest
    lists the Functions with their shapes, names, units and a hash of the formulation.

Code structure (``structure=``): ``"inline"`` writes each segment Function as one flat
expression graph (fastest code; its size grows with steps × stages × size of f), ``"step"``
generates one Runge–Kutta step and calls it ``steps`` times, ``"rhs"`` generates only f (and
the derivatives CasADi needs) and calls it for every stage, so the code stays about the size of
f. ``"auto"`` picks the first whose estimated size is below :data:`INLINE_LIMIT` operations.

The pipeline, one module a step: :mod:`~orni_casadi.export.functions` (check the orbit,
build the Functions), :mod:`~orni_casadi.export.package` (write the files, the hand-written
ones from the C text of :mod:`~orni_casadi.export.templates`),
:mod:`~orni_casadi.export.build` (compile and load), :mod:`~orni_casadi.export.reference`
(the example's output computed in Python); :mod:`~orni_casadi.export.schedule` adds a
finite-horizon schedule to a package. Any orbit is accepted; a collocation orbit is
exported through its shooting view. The modules share their steps through public names that
are not part of this package's API (listed in each module's docstring).
"""

from ..errors import BuildError
from .build import CompilerNotFoundError, build_export, compile_functions, load_export
from .functions import (
    EXPORTABLE_INTEGRATORS,
    INLINE_LIMIT,
    STRUCTURES,
    default_perturbation,
    export_functions,
)
from .package import ExportResult, export_c, export_files
from .reference import expected_example_output, expected_final_state
from .schedule import export_schedule, export_tracking_c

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
    "export_files",
    "export_functions",
    "export_schedule",
    "export_tracking_c",
    "load_export",
]
