"""Optimisation through IPOPT: periodic problems (free-parameter trim, design, stability
constraints) and finite-horizon manoeuvres over forcing cycles."""

from .horizon import HorizonOCP, HorizonResult, HorizonVerification, segment_integrals
from .ocp import DISCRETIZATIONS, OCPResult, PeriodicOCP
from .stability import (
    charpoly_coefficients,
    deflate_unit_root,
    schur_stability_conditions,
    spectral_radius_conditions,
)

__all__ = [
    "DISCRETIZATIONS",
    "HorizonOCP",
    "HorizonResult",
    "HorizonVerification",
    "OCPResult",
    "PeriodicOCP",
    "charpoly_coefficients",
    "deflate_unit_root",
    "schur_stability_conditions",
    "segment_integrals",
    "spectral_radius_conditions",
]
