"""Periodic orbits: the orbit protocol, multiple shooting and collocation behind one Newton
driver, averaging guesses."""

from .averaging import AveragedEquilibrium, averaged_equilibrium
from .base import Orbit, as_orbit
from .collocation import CollocationOrbit, find_periodic_orbit_collocation
from .find import find_periodic_orbit
from .newton import (
    ArmijoLineSearch,
    BorderedProblem,
    FullStep,
    Globalization,
    Linearization,
    NewtonProblem,
    NewtonReport,
    TrustRegionDogleg,
    newton_solve,
)
from .shooting import PeriodicOrbit, ShootingProblem

__all__ = [
    "ArmijoLineSearch",
    "AveragedEquilibrium",
    "BorderedProblem",
    "CollocationOrbit",
    "FullStep",
    "Globalization",
    "Linearization",
    "NewtonProblem",
    "NewtonReport",
    "Orbit",
    "PeriodicOrbit",
    "ShootingProblem",
    "TrustRegionDogleg",
    "as_orbit",
    "averaged_equilibrium",
    "find_periodic_orbit",
    "find_periodic_orbit_collocation",
    "newton_solve",
]
