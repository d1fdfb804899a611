"""Compatibility module: the ornithopter's optimisation tools under their earlier import path.

The tools now live by job: the NLP class in :mod:`.nlp`, the ready-made problems in
:mod:`.tasks`, and the bounds-file reader and problem-file writer in :mod:`.model.problem_file`.
Scripts may keep importing from here; new code imports from those modules.
"""

from ..model.problem_file import (
    OptimizeSpec,
    changed_values,
    load_optimize_spec,
    problem_file_text,
    write_problem_file,
)
from .nlp import (
    DEFAULT_BOUNDS,
    OUTPUT_NAMES,
    OrnithopterOCP,
    OrnithopterOptimum,
    multiplier_residuals,
)
from .tasks import (
    CALIBRATION_FREE,
    KINEMATICS_FREE,
    Calibration,
    calibrate,
    level_flight_trim,
    multiplier_distances,
    optimal_kinematics,
)

__all__ = [
    "CALIBRATION_FREE",
    "DEFAULT_BOUNDS",
    "KINEMATICS_FREE",
    "OUTPUT_NAMES",
    "Calibration",
    "OptimizeSpec",
    "OrnithopterOCP",
    "OrnithopterOptimum",
    "calibrate",
    "changed_values",
    "level_flight_trim",
    "load_optimize_spec",
    "multiplier_distances",
    "multiplier_residuals",
    "optimal_kinematics",
    "problem_file_text",
    "write_problem_file",
]
