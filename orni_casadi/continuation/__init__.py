"""Continuation of periodic orbits and equilibria, with bifurcation detection and location.

:func:`continue_orbit` (pseudo-arclength, multiple shooting) detects and locates folds of
cycles (LPC), period doublings (PD), Neimark–Sacker points (NS) and branch points (BP) on the
periodic-Schur multipliers; :func:`switch_branch` starts the period-doubled branch at a PD;
:func:`continue_bifurcation` traces a PD, NS or LPC point in two parameters (pseudo-arclength
on the minimally augmented system for forced orbits);
:func:`continue_equilibrium` follows equilibria with fold and Hopf detection, and
:func:`orbit_from_hopf` starts the cycle branch at a Hopf point; :func:`continue_to` follows
an orbit's branch to other parameter values along a straight line. The results are
:class:`Branch` and :class:`Bifurcation`; the options of a run are one validated
:class:`ContinuationSettings` (``settings=``, or the keywords). The shared predictor–corrector
pieces live in :mod:`.core`, the options and the step control in :mod:`.settings`. Generic
engine: no application imports.
"""

from .branch import Bifurcation, Branch
from .codim2 import continue_bifurcation
from .equilibria import continue_equilibrium, orbit_from_hopf
from .homotopy import HOMOTOPY, Homotopy, continue_to, homotopy_system
from .palc import continue_orbit, multiplier_sensitivity
from .settings import ContinuationSettings
from .switching import switch_branch

__all__ = ["HOMOTOPY", "Bifurcation", "Branch", "ContinuationSettings", "Homotopy",
           "continue_bifurcation", "continue_equilibrium", "continue_orbit", "continue_to",
           "homotopy_system", "multiplier_sensitivity", "orbit_from_hopf", "switch_branch"]
