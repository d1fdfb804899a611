"""Ornithopter problem files: parse, validate, convert to SI, and fill the parameter vector ``p``.

A problem file is TOML. Every physical value is a table ``{ value = …, unit = "…", source = "…" }``
with ``source`` one of ``paper``, ``literature: <reference>``, ``assumed``, ``calibrated``. Angles
are written in degrees (``unit = "deg"``) and held in radians here. Numerical settings (the
``[numerics]`` table) are plain values. The whole file is parsed and checked before anything is
built; the first problem found raises one :class:`~orni_casadi.errors.ProblemFileError` whose
message names the file, the table and the key, e.g.
``problems/x.toml: [vehicle].mass: expected a positive value in kg, got -0.1``.

Layout (tables and keys; ``*`` marks optional keys)::

    [meta]         name, description*
    [environment]  rho, g
    [vehicle]      mass (total, wings included), wing_mass (each wing), I_y (about the CG, wings
                   in the reference position φ = 0, η = 0)
    [wing]         span, wing_area (both wings), x_w, i_w, wing_cg_offset, wing_gyration,
                   chord_shape = "rectangular" | "elliptic"
    [kinematics]   type = "sinusoidal": frequency, C_h, phi0, C_t, phi_eta0
                   type = "harmonic":   frequency, phi0, phi_cos, phi_sin, eta_mean*, eta_cos,
                                        eta_sin (lists, harmonic k = 1, 2, …)
    [tail]         tail_area, tail_span, x_t, i_t, delta_e, elevator_effectiveness,
                   downwash_gradient* (dε/dα; default the estimate 2 a_w/(π AR_w), see
                   :func:`downwash_gradient_estimate`), downwash_angle (ε0),
                   tail_stall_angle, tail_stall_width, tail_C_N90, tail_C_D0 (the plate law
                   of :mod:`.tail`), lift_slope* = "helmbold" (default) | "section" (the
                   wing section's 2-D slope: 2 C_T with Wang's model, 2π with DeLaurier's)
    [fuselage]     fuselage_area, fuselage_C_D
    [aero]         model* = "wang" (default) | "delaurier" | "wang-unsteady" (Wang's section
                   with wake lag and, with dynamic_stall* = true, Goman–Khrabrov stall on the
                   strips and the tail: wing_stall_angle, wing_stall_width, stall_tau1,
                   stall_tau2; :mod:`.unsteady`); added_mass_factor, V_eps;
                   rotational_lift* = "coefficient" (default: the given C_R) |
                   "three_quarter_chord" (C_R = C_T, Theodorsen's rule; C_R not given);
                   coefficients = "wang2004" | "berman_wang2007_hawkmoth" | "custom" (required
                   with Wang's models, optional with "delaurier"); C_T, C_R, C_D0, C_D90 (only, and
                   all, with "custom");
                   alpha0, eta_s, stall_angle, C_dcf, C_df, C_mac, blend_width (required with
                   "delaurier", optional with "wang"); stall_mode* = "smooth" (default) | "sharp"
    [numerics]     quadrature_points, shooting_segments, integrator, steps_per_segment, tol,
                   max_iterations
    [initial_state]*  U, W, Q, Theta (a point near the periodic orbit at t = 0)
    [calibration]*    node*, multiplier_weight*, vector_weight*, flight_path_weight*, and
                      [calibration.free] name = { lower, upper, unit, source, reason* }: the
                      identifying calibration (:mod:`.design.identify`)

The two aerodynamic models each need their own keys. The other model's keys may also be given:
they are then validated and kept in :class:`Aero`, but they are not entries of ``p`` (the
active model does not use them). One file can therefore carry both sets and switch models with
the single key ``model``.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

from ...errors import ProblemFileError
from ...integrators import INTEGRATORS
from .delaurier import STALL_MODES
from .units import PROBLEM_FILE_UNITS, SI_UNITS, UNITS, dimension_of_si, unit_factor

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

__all__ = [
    "AERO_MODELS",
    "CHORD_SHAPES",
    "COEFFICIENT_SETS",
    "DELAURIER_KEYS",
    "STALL_MODES",
    "TAIL_LIFT_SLOPES",
    "Aero",
    "CalibrationSpec",
    "Environment",
    "FreeParameter",
    "Fuselage",
    "KinematicsSpec",
    "Lateral",
    "Numerics",
    "Problem",
    "Quantity",
    "Tail",
    "Vehicle",
    "Wing",
    "downwash_gradient_estimate",
    "helmbold_slope",
    "load_problem",
    "parse_problem",
    "read_problem_text",
    "schema_dimension",
]

# ----------------------------------------------------------------------------- units
# Units accepted in a file per dimension and their factor to SI: the shared table of .units.
_UNITS = PROBLEM_FILE_UNITS
_SI = SI_UNITS

# ----------------------------------------------------------------------------- coefficient sets
#: Quasi-steady section coefficient sets (C_T, C_R, C_D(0), C_D(π/2)) and where they come from.
COEFFICIENT_SETS: Mapping[str, Mapping[str, Any]] = MappingProxyType({
    "wang2004": MappingProxyType({
        "C_T": 1.2, "C_R": math.pi, "C_D0": 0.4, "C_D90": 2.4,
        "source": "literature: Wang, Birch & Dickinson 2004 (C_L = 1.2 sin 2α, "
                  "C_D = 1.4 − cos 2α); C_R = π from Andersen, Pesavento & Wang 2005",
    }),
    "berman_wang2007_hawkmoth": MappingProxyType({
        "C_T": 1.678, "C_R": math.pi, "C_D0": 0.07, "C_D90": 3.06,
        "source": "literature: Berman & Wang 2007, hawkmoth",
    }),
})
CHORD_SHAPES = ("rectangular", "elliptic")
#: Tail lift-slope models of ``[tail].lift_slope`` (Wang's model): Helmbold's low-aspect-ratio
#: slope of a thin-airfoil (2π) section, or the wing section's 2-D slope 2·C_T.
TAIL_LIFT_SLOPES = ("helmbold", "section")
#: Source tag of the default downwash gradient (when the file does not give one).
DOWNWASH_ESTIMATE_SOURCE = ("literature: 2 a_w/(pi AR_w) with a_w the Helmbold slope of the "
                            "wing (e.g. Etkin & Reid, Dynamics of Flight)")
#: Values of the tail's plate law and elevator when a file does not give them: (value in the
#: file's unit, unit, source). The default problem files state them explicitly.
TAIL_DEFAULTS: Mapping[str, tuple[float, str, str]] = MappingProxyType({
    "elevator_effectiveness": (1.0, "1", "assumed"),  # an all-moving tail
    "downwash_angle": (0.0, "deg", "assumed"),  # a flat, untwisted wing
    "tail_stall_angle": (15.0, "deg", "literature: Torres & Mueller 2004, AR-2 rectangular "
                         "flat plate at Re 1e5"),
    "tail_stall_width": (2.0, "deg", "assumed"),
    "tail_C_N90": (1.18, "1", "literature: Hoerner 1965, flat plates across the flow, AR 1-5"),
    "tail_C_D0": (0.02, "1", "literature: Pelletier & Mueller 2000, thin flat plates at "
                  "Re 6e4-2e5"),
})
#: ``[aero].rotational_lift``: the given C_R, or C_R = C_T (Theodorsen's three-quarter chord).
ROTATIONAL_LIFT = ("coefficient", "three_quarter_chord")
KINEMATICS_TYPES = ("sinusoidal", "harmonic")
_COEFF_KEYS = ("C_T", "C_R", "C_D0", "C_D90")
WANG_KEYS = _COEFF_KEYS  # the quasi-steady (Wang) model's coefficient keys
#: Aerodynamic models of ``[aero].model``: Wang's quasi-steady model, DeLaurier's strip theory,
#: Wang's section with wake lag and dynamic stall (:mod:`.unsteady`).
AERO_MODELS = ("wang", "delaurier", "wang-unsteady")
#: The models that use Wang's section coefficients.
WANG_MODELS = ("wang", "wang-unsteady")
#: Goman–Khrabrov stall constants (``[aero]``, with ``model = "wang-unsteady"`` and
#: ``dynamic_stall = true``): the wing's static stall and the lag's time constants.
STALL_KEYS = ("wing_stall_angle", "wing_stall_width", "stall_tau1", "stall_tau2")
#: The constants DeLaurier's model requires (``[aero]``, with ``model = "delaurier"``).
DELAURIER_KEYS = ("alpha0", "eta_s", "stall_angle", "C_dcf", "C_df", "C_mac", "blend_width")


@dataclass(frozen=True)
class _Spec:
    """What a physical key must look like: dimension, sign/range (in file units), list or not."""

    dim: str
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    listy: bool = False
    what: str = ""

    def describe(self, unit: str) -> str:
        if self.what:
            return self.what
        if self.lo is not None and self.hi is not None:
            return f"a value in [{self.lo:g}, {self.hi:g}] {unit}"
        if self.lo == 0.0 and self.lo_open:
            return f"a positive value in {unit}"
        if self.lo == 0.0:
            return f"a non-negative value in {unit}"
        return f"a finite value in {unit}"


def _pos(dim: str) -> _Spec:
    return _Spec(dim, 0.0, None, lo_open=True)


def _nonneg(dim: str) -> _Spec:
    return _Spec(dim, 0.0, None)


def _any(dim: str) -> _Spec:
    return _Spec(dim)


def _ang(lo: float, hi: float, listy: bool = False) -> _Spec:
    return _Spec("angle", lo, hi, listy=listy)


# Physical keys per table (the key is also the parameter name in ``p``).
_TABLES: dict[str, dict[str, _Spec]] = {
    "environment": {"rho": _pos("density"), "g": _pos("acceleration")},
    "vehicle": {"mass": _pos("mass"), "wing_mass": _nonneg("mass"), "I_y": _pos("inertia")},
    "wing": {
        "span": _pos("length"), "wing_area": _pos("area"), "x_w": _any("length"),
        "i_w": _ang(-30.0, 30.0),
        "wing_cg_offset": _Spec("dimensionless", -0.25, 0.75),
        "wing_gyration": _Spec("dimensionless", 0.0, 0.5),
    },
    "tail": {
        "tail_area": _pos("area"), "tail_span": _pos("length"), "x_t": _any("length"),
        "i_t": _ang(-30.0, 30.0), "delta_e": _ang(-45.0, 45.0),
        "elevator_effectiveness": _Spec("dimensionless", 0.0, 1.0, lo_open=True,
                                        what="a value in (0, 1]"),
        "downwash_gradient": _Spec("dimensionless", 0.0, 1.0),
        "downwash_angle": _ang(-15.0, 15.0),
        "tail_stall_angle": _Spec("angle", 0.0, 90.0, lo_open=True,
                                  what="a value in (0, 90] deg"),
        "tail_stall_width": _Spec("angle", 0.0, 30.0, lo_open=True,
                                  what="a value in (0, 30] deg"),
        "tail_C_N90": _nonneg("dimensionless"),
        "tail_C_D0": _nonneg("dimensionless"),
    },
    "fuselage": {"fuselage_area": _nonneg("area"), "fuselage_C_D": _nonneg("dimensionless")},
    # The six-degree-of-freedom model only (not parameters of the longitudinal model).
    "lateral": {"I_x": _pos("inertia"), "I_z": _pos("inertia"), "I_xz": _any("inertia")},
    "fin": {
        "fin_area": _pos("area"), "fin_span": _pos("length"), "x_f": _any("length"),
        "h_f": _any("length"),
        "sidewash_gradient": _Spec("dimensionless", -1.0, 1.0),
        "rudder_effectiveness": _Spec("dimensionless", 0.0, 1.0, lo_open=True,
                                      what="a value in (0, 1]"),
        "delta_r": _ang(-45.0, 45.0),
    },
    "aero": {
        "C_T": _nonneg("dimensionless"), "C_R": _nonneg("dimensionless"),
        "C_D0": _nonneg("dimensionless"), "C_D90": _nonneg("dimensionless"),
        "added_mass_factor": _Spec("dimensionless", 0.0, 10.0),
        "V_eps": _pos("velocity"),
        # DeLaurier (1993) modified strip theory
        "alpha0": _ang(-10.0, 10.0),
        "eta_s": _Spec("dimensionless", 0.0, 1.0),
        "stall_angle": _Spec("angle", 0.0, 90.0, lo_open=True,
                             what="a value in (0, 90] deg"),
        "C_dcf": _nonneg("dimensionless"),
        "C_df": _nonneg("dimensionless"),
        "C_mac": _Spec("dimensionless", -1.0, 1.0),
        "blend_width": _Spec("angle", 0.0, 30.0, lo_open=True, what="a value in (0, 30] deg"),
        # Goman & Khrabrov (1994) dynamic stall (model = "wang-unsteady")
        "wing_stall_angle": _Spec("angle", 0.0, 90.0, lo_open=True,
                                  what="a value in (0, 90] deg"),
        "wing_stall_width": _Spec("angle", 0.0, 30.0, lo_open=True,
                                  what="a value in (0, 30] deg"),
        "stall_tau1": _pos("dimensionless"),
        "stall_tau2": _nonneg("dimensionless"),
    },
}
_KIN: dict[str, dict[str, _Spec]] = {
    "sinusoidal": {
        "frequency": _pos("frequency"), "C_h": _ang(0.0, 90.0), "phi0": _ang(-90.0, 90.0),
        "C_t": _ang(0.0, 90.0), "phi_eta0": _ang(-360.0, 360.0),
    },
    "harmonic": {
        "frequency": _pos("frequency"), "phi0": _ang(-90.0, 90.0),
        "phi_cos": _ang(-90.0, 90.0, True), "phi_sin": _ang(-90.0, 90.0, True),
        "eta_mean": _ang(-90.0, 90.0), "eta_cos": _ang(-90.0, 90.0, True),
        "eta_sin": _ang(-90.0, 90.0, True),
    },
}
_KIN_OPTIONAL = {"harmonic": {"eta_mean"}, "sinusoidal": set()}
_INITIAL: dict[str, _Spec] = {"U": _any("velocity"), "W": _any("velocity"), "Q": _any("rate"),
                              "Theta": _ang(-180.0, 180.0)}
# Numerics: key -> (type, lower bound, default description)
_NUMERICS: dict[str, tuple[type, float]] = {
    "quadrature_points": (int, 1), "shooting_segments": (int, 1), "integrator": (str, 0),
    "steps_per_segment": (int, 1), "tol": (float, 0.0), "max_iterations": (int, 1),
}


# ----------------------------------------------------------------------------- dataclasses
@dataclass(frozen=True)
class Quantity:
    """One physical value as read: SI ``value`` (radians for angles), ``unit`` as written in the
    file, the SI ``si_unit`` and the ``source`` tag."""

    key: str
    value: float | tuple[float, ...]
    unit: str
    si_unit: str
    source: str


@dataclass(frozen=True)
class Environment:
    """Air density ``rho`` [kg/m³] and gravity ``g`` [m/s²]."""

    rho: float
    g: float


@dataclass(frozen=True)
class Vehicle:
    """Total mass ``mass`` [kg] (wings included), ``wing_mass`` [kg] of each wing, pitch inertia
    ``I_y`` [kg m²] about the CG with the wings in the reference position (φ = 0, η = 0)."""

    mass: float
    wing_mass: float
    I_y: float


@dataclass(frozen=True)
class Wing:
    """Wing geometry. ``span`` [m] tip to tip (semi-span R = span/2, hinge on the centre line);
    ``wing_area`` [m²] both wings; ``x_w`` [m] body-x of the quarter-chord line from the CG;
    ``i_w`` [rad] incidence; ``wing_cg_offset`` section CG aft of the quarter chord, fraction of
    chord; ``wing_gyration`` chordwise radius of gyration about the section CG, fraction of
    chord; ``chord_shape`` "rectangular" or "elliptic"."""

    span: float
    wing_area: float
    x_w: float
    i_w: float
    wing_cg_offset: float
    wing_gyration: float
    chord_shape: str

    @property
    def semi_span(self) -> float:
        """R = span/2 [m]."""
        return 0.5 * self.span

    @property
    def mean_chord(self) -> float:
        """c̄ = S/(2R) = S/span [m]."""
        return self.wing_area / self.span


@dataclass(frozen=True)
class KinematicsSpec:
    """Wing kinematics as read: ``type`` and its values (SI, radians) by parameter name."""

    type: str
    frequency: float
    values: Mapping[str, float]

    @property
    def period(self) -> float:
        """Flapping period 1/f [s]."""
        return 1.0 / self.frequency


@dataclass(frozen=True)
class Tail:
    """Horizontal tail (:mod:`.tail`): ``tail_area`` [m²], ``tail_span`` [m], ``x_t`` [m]
    body-x of its quarter chord from the CG (negative: behind), setting ``i_t`` and elevator
    ``delta_e`` [rad] with its ``elevator_effectiveness`` τ (incidence i_t + τ δ_e; 1 for an
    all-moving tail); the wing's downwash at the tail ε = ``downwash_angle`` +
    ``downwash_gradient``·α_w [rad]; the plate law: ``tail_stall_angle``, ``tail_stall_width``
    [rad], ``tail_C_N90``, ``tail_C_D0``; ``lift_slope`` the lift-slope model (``"helmbold"``
    or ``"section"``)."""

    tail_area: float
    tail_span: float
    x_t: float
    i_t: float
    delta_e: float
    elevator_effectiveness: float = TAIL_DEFAULTS["elevator_effectiveness"][0]
    downwash_gradient: float = 0.0
    downwash_angle: float = math.radians(TAIL_DEFAULTS["downwash_angle"][0])
    tail_stall_angle: float = math.radians(TAIL_DEFAULTS["tail_stall_angle"][0])
    tail_stall_width: float = math.radians(TAIL_DEFAULTS["tail_stall_width"][0])
    tail_C_N90: float = TAIL_DEFAULTS["tail_C_N90"][0]
    tail_C_D0: float = TAIL_DEFAULTS["tail_C_D0"][0]
    lift_slope: str = "helmbold"

    @property
    def aspect_ratio(self) -> float:
        """b_t²/S_t."""
        return self.tail_span**2 / self.tail_area


def helmbold_slope(aspect_ratio: float, section_slope: float = 2.0 * math.pi) -> float:
    """Helmbold's lift slope of a low-aspect-ratio wing [1/rad].

    a = a0 A / (√(A² + (a0/π)²) + a0/π), with a0 the section lift slope [1/rad] and A the
    aspect ratio; it tends to a0 for A → ∞ and to Jones's slender-wing πA/2 for A → 0
    (Helmbold 1942). A float version of :func:`.aero.helmbold_lift_slope`.

    Parameters
    ----------
    aspect_ratio : float
        A = b²/S.
    section_slope : float
        Section lift slope a0 [1/rad] (thin-airfoil 2π by default).
    """
    k = section_slope / math.pi
    return section_slope * aspect_ratio / (math.sqrt(aspect_ratio**2 + k**2) + k)


def downwash_gradient_estimate(wing_span: float, wing_area: float) -> float:
    """The usual estimate of dε/dα at the tail: 2 a_w/(π AR_w) (elliptic loading).

    Parameters
    ----------
    wing_span, wing_area : float
        Span [m] and planform area [m²] of the wing; AR_w = b²/S, and a_w its Helmbold slope
        from a thin-airfoil section [1/rad].
    """
    ar = wing_span**2 / wing_area
    return 2.0 * helmbold_slope(ar) / (math.pi * ar)


@dataclass(frozen=True)
class Fuselage:
    """Fuselage parasite drag: reference area ``fuselage_area`` [m²], coefficient
    ``fuselage_C_D``."""

    fuselage_area: float
    fuselage_C_D: float


@dataclass(frozen=True)
class Lateral:
    """The lateral data of the six-degree-of-freedom model (``[lateral]`` and ``[fin]``).

    Inertias about the CG with the wings in the reference position (φ = 0, η = 0), body axes:
    ``I_x``, ``I_z`` [kg m²] and the product ``I_xz`` = Σ m x z [kg m²]. The vertical fin: area
    ``fin_area`` [m²], height ``fin_span`` [m], quarter chord at body x ``x_f`` [m] and its
    centre of pressure ``h_f`` [m] above the body x axis; ``sidewash_gradient`` dσ/dβ (the
    fin sees the sideslip β − σ, σ = (dσ/dβ) β); the rudder turns the fin's zero-lift line by
    ``rudder_effectiveness``·``delta_r`` [rad] (δ_r positive trailing edge left, a yaw to the
    left); ``delta_r_limits`` (lower, upper) [rad] from ``[fin.limits]``.
    """

    I_x: float
    I_z: float
    I_xz: float
    fin_area: float
    fin_span: float
    x_f: float
    h_f: float
    sidewash_gradient: float
    rudder_effectiveness: float
    delta_r: float
    delta_r_limits: tuple[float, float]

    #: The parameters the six-degree-of-freedom model appends to the problem's ``p``.
    PARAMS = ("I_x", "I_z", "I_xz", "fin_area", "fin_span", "x_f", "h_f", "sidewash_gradient",
              "rudder_effectiveness", "delta_r")

    def param_dict(self) -> dict[str, float]:
        """The lateral parameters by name (SI, radians)."""
        return {k: float(getattr(self, k)) for k in self.PARAMS}


@dataclass(frozen=True)
class Aero:
    """Section aerodynamics.

    ``model`` is ``"wang"`` (quasi-steady, :mod:`.aero`), ``"delaurier"`` (modified strip
    theory, :mod:`.delaurier`) or ``"wang-unsteady"`` (Wang's section with Jones' wake lag on
    the strips and the tail, :mod:`.unsteady`; with ``dynamic_stall`` also Goman–Khrabrov
    stall: ``wing_stall_angle``, ``wing_stall_width`` [rad], ``stall_tau1``, ``stall_tau2``
    in convective times c/|V|). Wang's model uses the coefficient set name ``coefficients``
    and C_T, C_R, C_D(0) = ``C_D0``, C_D(π/2) = ``C_D90``. DeLaurier's model uses ``alpha0``
    [rad] (zero-lift angle), ``eta_s`` (leading-edge suction efficiency), ``stall_angle``
    [rad], ``C_dcf`` (cross-flow drag), ``C_df`` (friction drag), ``C_mac`` (moment about the
    aerodynamic centre, nose-up) and ``blend_width`` [rad] (half-width of the smooth stall
    blend), with the option ``stall_mode`` = ``"smooth"`` | ``"sharp"``. The inactive model's
    values are None when the file does not give them, and are never entries of ``p``
    (:meth:`inactive_keys`). ``rotational_lift`` = ``"coefficient"`` uses C_R as given;
    ``"three_quarter_chord"`` sets C_R = C_T (Theodorsen's three-quarter-chord rule for the
    pitch-rate lift at any lift slope), and C_R is then not an entry of ``p``. Both models use
    ``added_mass_factor`` (1 = thin-plate added or apparent mass, 0 = none) and ``V_eps``
    [m/s], the speed that regularises |V| = √(u² + w² + ε²) and, for DeLaurier, the strip's
    forward speed.
    """

    coefficients: str | None
    C_T: float | None
    C_R: float | None
    C_D0: float | None
    C_D90: float | None
    added_mass_factor: float
    V_eps: float
    model: str = "wang"
    stall_mode: str = "smooth"
    rotational_lift: str = "coefficient"
    alpha0: float | None = None
    eta_s: float | None = None
    stall_angle: float | None = None
    C_dcf: float | None = None
    C_df: float | None = None
    C_mac: float | None = None
    blend_width: float | None = None
    dynamic_stall: bool = False
    wing_stall_angle: float | None = None
    wing_stall_width: float | None = None
    stall_tau1: float | None = None
    stall_tau2: float | None = None

    def inactive_keys(self) -> tuple[str, ...]:
        """The parameter names left out of ``p``: the other models', C_R when
        ``rotational_lift = "three_quarter_chord"`` ties it to C_T, and the stall constants
        without ``model = "wang-unsteady"`` and ``dynamic_stall = true``."""
        stall = () if (self.model == "wang-unsteady" and self.dynamic_stall) else STALL_KEYS
        if self.model in WANG_MODELS:
            return (DELAURIER_KEYS + (("C_R",) if self.rotational_lift != "coefficient" else ())
                    + stall)
        return _COEFF_KEYS + stall


@dataclass(frozen=True)
class Numerics:
    """Numerical settings: Gauss–Legendre ``quadrature_points`` per wing, multiple-shooting
    ``shooting_segments``, ``integrator`` name and ``steps_per_segment``, Newton ``tol`` and
    ``max_iterations``."""

    quadrature_points: int = 10
    shooting_segments: int = 20
    integrator: str = "rk8"
    steps_per_segment: int = 8
    tol: float = 1e-10
    max_iterations: int = 30


@dataclass(frozen=True)
class ControlSpec:
    """The ``[control]`` table: periodic-LQR design and closed-loop test settings (SI units).

    ``inputs`` are parameter names held constant over each shooting segment; ``lower``/
    ``upper`` their absolute actuator limits; ``state_weights`` the diagonal of Q on
    (U, W, Q, Θ) and ``input_weights`` the diagonal of R; ``perturbation`` the documented
    initial state error added to the trim state at t0; ``periods`` the closed-loop test length;
    ``gust_W`` a vertical-gust velocity disturbance added to W at the start of period
    ``gust_period``. ``perturbation_units`` are the units the perturbation is written in
    (for display: degrees in, degrees out; empty when built by hand: SI).
    """

    inputs: tuple[str, ...]
    lower: tuple[float, ...]
    upper: tuple[float, ...]
    state_weights: tuple[float, ...]
    input_weights: tuple[float, ...]
    perturbation: tuple[float, float, float, float]
    periods: int
    gust_W: float
    gust_period: int
    perturbation_units: tuple[str, ...] = ()


@dataclass(frozen=True)
class FreeParameter:
    """A parameter the calibration fits: its bounds ``lower``/``upper`` (SI, radians), the
    ``unit`` they are written in, the ``source`` tag of the bounds and the ``reason`` for
    them (from the problem file's ``[calibration.free]``)."""

    name: str
    lower: float
    upper: float
    unit: str = ""
    source: str = "assumed"
    reason: str = ""


@dataclass(frozen=True)
class CalibrationSpec:
    """The ``[calibration]`` table: the free parameters and their plausible bounds, the
    shooting ``node`` of the paper's Poincaré section, and the weights of the target groups
    (:class:`~.design.identify.CalibrationTargets`)."""

    free: tuple[FreeParameter, ...]
    node: int = 0
    multiplier_weight: float = 10.0
    vector_weight: float = 0.5
    flight_path_weight: float = 0.005

    def bounds(self) -> dict[str, tuple[float, float]]:
        """name -> (lower, upper) in SI."""
        return {f.name: (f.lower, f.upper) for f in self.free}


@dataclass(frozen=True)
class Problem:
    """A validated ornithopter problem (SI units, radians).

    Use :meth:`param_names` / :meth:`param_vector` / :meth:`param_dict` to fill the CasADi
    parameter vector ``p`` of :class:`~orni_casadi.ornithopter.Ornithopter`, and
    :meth:`with_params` for a copy with some values changed.
    """

    path: str
    name: str
    description: str
    environment: Environment
    vehicle: Vehicle
    wing: Wing
    kinematics: KinematicsSpec
    tail: Tail
    fuselage: Fuselage
    aero: Aero
    numerics: Numerics
    initial_state: tuple[float, float, float, float] | None = None
    control: ControlSpec | None = None
    calibration: CalibrationSpec | None = None
    lateral: Lateral | None = None
    quantities: Mapping[str, Quantity] = field(default_factory=dict, repr=False)
    #: The parsed TOML document (what :meth:`check_values` re-reads with values changed).
    document: Mapping[str, Any] | None = field(default=None, repr=False, compare=False)

    # The order of ``p`` (kinematics parameters come from the kinematics component).
    _GROUPS = ("environment", "vehicle", "wing", "tail", "fuselage", "aero")

    def param_dict(self) -> dict[str, float]:
        """All scalar physical parameters by name (SI, radians), in the order of ``p``."""
        out: dict[str, float] = {}
        inactive = set(self.aero.inactive_keys())
        for group in self._GROUPS:
            obj = getattr(self, group)
            for f in fields(obj):
                if group == "aero" and f.name in inactive:
                    continue
                val = getattr(obj, f.name)
                if isinstance(val, (int, float)) and not isinstance(val, bool):
                    out[f.name] = float(val)
        out["frequency"] = float(self.kinematics.frequency)
        out.update({k: float(v) for k, v in self.kinematics.values.items()})
        return out

    def param_names(self) -> list[str]:
        """Names of the entries of ``p``."""
        return list(self.param_dict())

    def param_vector(self) -> np.ndarray:
        """Values of ``p`` (SI, radians) in the order of :meth:`param_names`."""
        return np.array(list(self.param_dict().values()), dtype=float)

    def source_of(self, name: str) -> str:
        """The source tag of a parameter (``paper``, ``literature: …``, ``assumed``, …).

        Parameters
        ----------
        name : str
            The parameter's name (a key of :attr:`quantities`).
        """
        q = self.quantities.get(name)
        if q is None:
            raise KeyError(name)
        return q.source

    def check_values(self, values: Mapping[str, float], *, what: str = "values") -> None:
        """Refuse parameter values the problem file itself would refuse.

        The file is read again with the values written in (in the file's units): a
        negative mass, an inertia of zero, an angle outside its documented range, two
        wings heavier than the vehicle, an input outside its ``[control.limits]`` fail
        exactly as they would in the file. Parameters that are not keys of the file (a
        blend's ``blend_start``) are only checked to be finite.

        Parameters
        ----------
        values : mapping name -> float
            SI values (radians) by parameter name.
        what : str
            Where the values come from (``"--set"``, ``"--grid"``), for the message.

        Raises
        ------
        InputError
            Naming ``what``, the key and the file's rule it breaks.
        """
        from ...errors import InputError

        if not values:
            return
        for name, v in values.items():
            if not math.isfinite(float(v)):
                raise InputError(f"{what} {name}: expected a finite number, got {v!r}")
        if self.document is None:
            return
        doc = _with_document_values(self.document, values)
        shown = []
        for name, v in values.items():
            entry = _document_entry(doc, name)
            if entry is not None:
                unit = "" if entry[2] == "1" else f" {entry[2]}"
                shown.append(f"{name} = {float(v) / unit_factor(entry[2]):.6g}{unit}")
        try:
            parse_problem(doc, label=what)
        except ProblemFileError as exc:
            detail = str(exc).removeprefix(f"{what}: ")
            raise InputError(f"{what}: {', '.join(shown)} is refused as the problem file "
                             f"would refuse it: {detail}") from None

    def with_params(self, **values: float) -> Problem:
        """A copy with some scalar parameters replaced (SI units, radians)."""
        known = self.param_dict()
        unknown = sorted(set(values) - set(known))
        if unknown:
            raise ProblemFileError(f"with_params: unknown parameter(s) {unknown}")
        changes: dict[str, Any] = {}
        for group in self._GROUPS:
            obj = getattr(self, group)
            sub = {f.name: float(values[f.name]) for f in fields(obj) if f.name in values}
            if sub:
                changes[group] = replace(obj, **sub)
        kin = self.kinematics
        kin_sub = {k: float(v) for k, v in values.items() if k in kin.values}
        if kin_sub or "frequency" in values:
            changes["kinematics"] = KinematicsSpec(
                kin.type, float(values.get("frequency", kin.frequency)),
                MappingProxyType({**kin.values, **kin_sub}))
        if self.document is not None:
            changes["document"] = _with_document_values(self.document, values)
        return replace(self, **changes)


# ----------------------------------------------------------------------------- parsing
class _Reader:
    """Collects the context (file name) for error messages."""

    def __init__(self, label: str) -> None:
        self.label = label

    def fail(self, where: str, msg: str) -> ProblemFileError:
        return ProblemFileError(f"{self.label}: {where}: {msg}")

    def table(self, doc: Mapping[str, Any], name: str, *, optional: bool = False
              ) -> Mapping[str, Any] | None:
        if name not in doc:
            if optional:
                return None
            return self.reject(f"[{name}]", "missing table")
        tab = doc[name]
        if not isinstance(tab, Mapping):
            return self.reject(f"[{name}]", f"expected a table, got {type(tab).__name__}")
        return tab

    def reject(self, where: str, msg: str):
        raise self.fail(where, msg)

    def check_keys(self, tab: Mapping[str, Any], table: str, allowed: set[str],
                   required: set[str]) -> None:
        for key in tab:
            if key not in allowed:
                self.reject(f"[{table}].{key}",
                            f"unknown key (allowed: {', '.join(sorted(allowed))})")
        for key in sorted(required):
            if key not in tab:
                self.reject(f"[{table}].{key}", "missing key")

    def quantity(self, tab: Mapping[str, Any], table: str, key: str, spec: _Spec) -> Quantity:
        where = f"[{table}].{key}"
        raw = tab[key]
        if not isinstance(raw, Mapping):
            self.reject(where, "expected a table { value = …, unit = \"…\", source = \"…\" }, "
                        f"got {raw!r}")
        for sub in raw:
            if sub not in ("value", "unit", "source"):
                self.reject(f"{where}.{sub}", "unknown key (allowed: value, unit, source)")
        for sub in ("value", "unit", "source"):
            if sub not in raw:
                self.reject(f"{where}.{sub}", "missing key")
        units = _UNITS[spec.dim]
        unit = raw["unit"]
        if not isinstance(unit, str) or unit not in units:
            self.reject(f"{where}.unit",
                        f"expected one of {list(units)} ({spec.dim}), got {unit!r}")
        source = raw["source"]
        if not isinstance(source, str) or not _valid_source(source):
            self.reject(f"{where}.source", "expected 'paper', 'literature: <reference>', "
                        f"'assumed' or 'calibrated', got {source!r}")
        value = raw["value"]
        if spec.listy:
            if not isinstance(value, list):
                self.reject(where, f"expected a list of numbers in {unit}, got {value!r}")
            if len(value) > _MAX_HARMONICS:
                self.reject(where, f"expected at most {_MAX_HARMONICS} harmonics (the model "
                            f"builds one term per harmonic), got {len(value)}")
            vals = tuple(self._number(v, f"{where}[{i}]", spec, unit)
                         for i, v in enumerate(value))
            si: float | tuple[float, ...] = tuple(v * units[unit] for v in vals)
        else:
            si = self._number(value, where, spec, unit) * units[unit]
        return Quantity(key, si, unit, _SI[spec.dim], source)

    def _number(self, value: Any, where: str, spec: _Spec, unit: str) -> float:
        expect = spec.describe(unit)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            self.reject(where, f"expected {expect}, got {value!r}")
        v = float(value)
        if not math.isfinite(v):
            self.reject(where, f"expected {expect}, got {value!r}")
        # Ranges are stated in the file's unit only for angles (always deg) and dimensionless
        # numbers; for the other dimensions only the sign matters, which no factor changes.
        if spec.lo is not None and (v < spec.lo or (spec.lo_open and v <= spec.lo)):
            self.reject(where, f"expected {expect}, got {value!r}")
        if spec.hi is not None and v > spec.hi:
            self.reject(where, f"expected {expect}, got {value!r}")
        return v


def schema_dimension(name: str) -> str | None:
    """The dimension the problem-file schema gives a parameter (``"length"``, ``"angle"`` …).

    Parameters
    ----------
    name : str
        A key of a problem-file table, or ``key_<i>`` for entry i of a list-valued key
        (``harmonics_amplitude_2``).

    Returns
    -------
    str or None
        The dimension, None for a name the schema does not know.
    """
    specs = {k: spec for table in (*_TABLES.values(), *_KIN.values()) for k, spec in table.items()}
    if name in specs and not specs[name].listy:
        return specs[name].dim
    base, _, index = name.rpartition("_")
    if index.isdigit() and base in specs and specs[base].listy:
        return specs[base].dim
    return None


def _valid_source(source: str) -> bool:
    if source in ("paper", "assumed", "calibrated"):
        return True
    return source.startswith("literature:") and bool(source[len("literature:"):].strip())


def load_problem(path: str | Path) -> Problem:
    """Read and validate an ornithopter problem file.

    Parameters
    ----------
    path : str or Path
        A TOML file laid out as described in this module's docstring.

    Returns
    -------
    Problem
        Frozen dataclasses in SI units (angles in radians).

    Raises
    ------
    ProblemFileError
        For an unreadable file, a TOML syntax error, a missing or unknown table or key, a wrong
        unit, a non-numeric or non-finite value, a value out of its range (negative mass,
        inertia, length or area; an angle out of its documented range), an unknown coefficient
        set, chord shape, kinematics type or integrator. The message names the key.
    """
    path = Path(path)
    label = str(path)
    text = read_problem_text(path)
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ProblemFileError(f"{label}: invalid TOML ({exc})") from exc
    except RecursionError as exc:  # pathological nesting of arrays or inline tables
        raise ProblemFileError(f"{label}: invalid TOML (nested too deeply)") from exc
    return parse_problem(doc, label=label)


#: Largest problem file read [bytes]: the paper's file is about 6 kB; anything far larger is
#: not a problem file (and ``/dev/zero`` would never end).
MAX_PROBLEM_FILE_BYTES = 1 << 20


def read_problem_text(path: str | Path) -> str:
    """The text of a TOML input file: a regular file of at most 1 MiB, valid UTF-8.

    Parameters
    ----------
    path : str or Path
        The file (problem file, bounds file).

    Returns
    -------
    str
        Its text.

    Raises
    ------
    ProblemFileError
        Unreadable; a folder, pipe or device; above :data:`MAX_PROBLEM_FILE_BYTES`; not UTF-8
        (the message names the file and the byte offset of the first bad byte). A leading
        UTF-8 byte-order mark is dropped.
    """
    import stat

    path = Path(path)
    label = str(path)
    try:
        st = path.stat()
    except OSError as exc:
        raise ProblemFileError(f"{label}: cannot read the problem file ({exc})") from exc
    if not stat.S_ISREG(st.st_mode):
        kind = ("a folder" if stat.S_ISDIR(st.st_mode) else "a pipe" if stat.S_ISFIFO(st.st_mode)
                else "a device" if stat.S_ISCHR(st.st_mode) or stat.S_ISBLK(st.st_mode)
                else "not a regular file")
        raise ProblemFileError(f"{label}: not a problem file: {kind} (expected a regular "
                               "TOML file)")
    if st.st_size > MAX_PROBLEM_FILE_BYTES:
        raise ProblemFileError(f"{label}: {st.st_size} bytes; a problem file has at most "
                               f"{MAX_PROBLEM_FILE_BYTES} bytes (is it the right file?)")
    try:
        with open(path, "rb") as fh:
            data = fh.read(MAX_PROBLEM_FILE_BYTES + 1)
    except OSError as exc:
        raise ProblemFileError(f"{label}: cannot read the problem file ({exc})") from exc
    if len(data) > MAX_PROBLEM_FILE_BYTES:
        raise ProblemFileError(f"{label}: more than {MAX_PROBLEM_FILE_BYTES} bytes; not a "
                               "problem file")
    if data.startswith(b"\xef\xbb\xbf"):  # a byte-order mark some editors write: not TOML
        data = data[3:]
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise ProblemFileError(f"{label}: not UTF-8 text: byte {exc.start} (line {line}) is "
                               f"{data[exc.start:exc.start + 1]!r}; save the file as UTF-8"
                               ) from exc


def _document_entry(doc: Mapping[str, Any], name: str
                    ) -> tuple[dict, int | None, str] | None:
    """Where parameter ``name`` sits in a problem document: its ``{value, unit, …}`` table,
    the list index of a harmonic (``C_h_2`` → ``C_h[1]``) or None, and the unit.

    A key the file leaves out (a tail constant with a literature default, the estimated
    downwash gradient, an optional kinematics value) is added to its table in SI units, so
    that a value given for it is checked by the same rules."""
    found = _existing_entry(doc, name)
    if found is not None:
        return found
    spec, table = None, None
    for tname, specs in _TABLES.items():
        if name in specs:
            spec, table = specs[name], tname
    kin = doc.get("kinematics")
    if spec is None and isinstance(kin, dict) and kin.get("type") in _KIN:
        spec = _KIN[kin["type"]].get(name)
        table = "kinematics" if spec is not None and not spec.listy else None
    if spec is None or table is None or not isinstance(doc.get(table), dict):
        return None
    unit = _SI[spec.dim] if _SI[spec.dim] in _UNITS[spec.dim] else next(iter(_UNITS[spec.dim]))
    doc[table][name] = {"value": 0.0, "unit": unit, "source": "assumed"}
    return doc[table][name], None, unit


def _existing_entry(doc: Mapping[str, Any], name: str
                    ) -> tuple[dict, int | None, str] | None:
    for table in doc.values():
        if not isinstance(table, dict):
            continue
        raw = table.get(name)
        if isinstance(raw, dict) and "value" in raw and isinstance(raw.get("unit"), str):
            return raw, None, raw["unit"]
        base, _, k = name.rpartition("_")
        if base and k.isdigit():
            raw = table.get(base)
            if (isinstance(raw, dict) and isinstance(raw.get("value"), list)
                    and isinstance(raw.get("unit"), str) and 1 <= int(k) <= len(raw["value"])):
                return raw, int(k) - 1, raw["unit"]
    return None


def _with_document_values(document: Mapping[str, Any], values: Mapping[str, float]
                          ) -> dict[str, Any]:
    """A copy of a problem document with SI ``values`` written in, in the file's units."""
    import copy

    doc = copy.deepcopy(dict(document))
    for name, v in values.items():
        entry = _document_entry(doc, name)
        if entry is None:
            continue
        raw, index, unit = entry
        file_value = float(f"{float(v) / unit_factor(unit):.12g}")  # no deg-rad-deg noise
        if index is None:
            raw["value"] = file_value
        else:
            raw["value"] = list(raw["value"])
            raw["value"][index] = file_value
    return doc


def parse_problem(doc: Mapping[str, Any], *, label: str = "<problem>") -> Problem:
    """Validate an already-parsed TOML document (see :func:`load_problem`).

    Parameters
    ----------
    doc : mapping
        The document as :mod:`tomllib` returns it (tables as dicts).
    label : str
        Where the document came from, for the messages (a file name).

    Returns
    -------
    Problem
        The validated problem (as :func:`load_problem` returns it).
    """
    rd = _Reader(label)
    tables = {"meta", "environment", "vehicle", "wing", "kinematics", "tail", "fuselage", "aero",
              "numerics", "initial_state", "control", "calibration", "lateral", "fin"}
    for key in doc:
        if key not in tables:
            rd.reject(f"[{key}]", f"unknown table (allowed: {', '.join(sorted(tables))})")

    quantities: dict[str, Quantity] = {}

    meta = rd.table(doc, "meta")
    rd.check_keys(meta, "meta", {"name", "description"}, {"name"})
    name = meta["name"]
    if not isinstance(name, str) or not name:
        rd.reject("[meta].name", f"expected a non-empty string, got {name!r}")
    description = meta.get("description", "")
    if not isinstance(description, str):
        rd.reject("[meta].description", f"expected a string, got {description!r}")

    def physical(table: str, extra: dict[str, type] | None = None,
                 optional: set[str] | None = None) -> tuple[dict[str, float], Mapping]:
        specs = _TABLES[table]
        tab = rd.table(doc, table)
        extra = extra or {}
        optional = optional or set()
        rd.check_keys(tab, table, set(specs) | set(extra), (set(specs) | set(extra)) - optional)
        vals: dict[str, float] = {}
        for key, spec in specs.items():
            if key in tab:
                q = rd.quantity(tab, table, key, spec)
                quantities[key] = q
                vals[key] = float(q.value)  # type: ignore[arg-type]
        return vals, tab

    env, _ = physical("environment")
    veh, _ = physical("vehicle")
    if 2.0 * veh["wing_mass"] >= veh["mass"]:
        rd.reject("[vehicle].wing_mass", f"expected two wings lighter than the total mass "
                  f"{veh['mass']:g} kg, got {veh['wing_mass']:g} kg each")
    wing, wtab = physical("wing", {"chord_shape": str})
    shape = wtab["chord_shape"]
    if not isinstance(shape, str) or shape not in CHORD_SHAPES:
        rd.reject("[wing].chord_shape", f"expected one of {list(CHORD_SHAPES)}, got {shape!r}")
    ttab0 = rd.table(doc, "tail")
    if "tail_downwash_factor" in ttab0:
        rd.reject("[tail].tail_downwash_factor", "replaced: the downwash is an angle, "
                  "epsilon = downwash_angle + downwash_gradient * alpha_wing; give "
                  "downwash_gradient = 1 - (the old factor) and downwash_angle = 0 deg")
    tail, ttab = physical("tail", {"lift_slope": str},
                          optional={"downwash_gradient", "lift_slope", *TAIL_DEFAULTS})
    for key, (val, unit, source) in TAIL_DEFAULTS.items():
        if key not in tail:
            si = val * _UNITS[_TABLES["tail"][key].dim][unit]
            tail[key] = si
            quantities[key] = Quantity(key, si, unit, _SI[_TABLES["tail"][key].dim], source)
    if "downwash_gradient" not in tail:
        est = downwash_gradient_estimate(wing["span"], wing["wing_area"])
        tail["downwash_gradient"] = est
        quantities["downwash_gradient"] = Quantity("downwash_gradient", est, "1", "1",
                                                   DOWNWASH_ESTIMATE_SOURCE)
    slope_model = ttab.get("lift_slope", "helmbold")
    if slope_model not in TAIL_LIFT_SLOPES:
        rd.reject("[tail].lift_slope", f"expected one of {list(TAIL_LIFT_SLOPES)}, got "
                  f"{slope_model!r}")
    tail["lift_slope"] = slope_model
    fus, _ = physical("fuselage")

    aero = _parse_aero(rd, doc, quantities)

    # Kinematics
    ktab = rd.table(doc, "kinematics")
    if "type" not in ktab:
        rd.reject("[kinematics].type", "missing key")
    ktype = ktab["type"]
    if not isinstance(ktype, str) or ktype not in KINEMATICS_TYPES:
        rd.reject("[kinematics].type", f"expected one of {list(KINEMATICS_TYPES)}, got {ktype!r}")
    kspecs = _KIN[ktype]
    rd.check_keys(ktab, "kinematics", set(kspecs) | {"type"},
                  (set(kspecs) - _KIN_OPTIONAL[ktype]) | {"type"})
    kvals: dict[str, float] = {}
    frequency = math.nan
    for key, spec in kspecs.items():
        if key not in ktab:
            continue
        q = rd.quantity(ktab, "kinematics", key, spec)
        if key == "frequency":
            frequency = float(q.value)  # type: ignore[arg-type]
            quantities[key] = q
        elif spec.listy:
            for k, v in enumerate(q.value, start=1):  # type: ignore[arg-type]
                pname = f"{key}_{k}"
                kvals[pname] = float(v)
                quantities[pname] = Quantity(pname, float(v), q.unit, q.si_unit, q.source)
        else:
            kvals[key] = float(q.value)  # type: ignore[arg-type]
            quantities[key] = q
    if ktype == "harmonic":
        for a, b in (("phi_cos", "phi_sin"), ("eta_cos", "eta_sin")):
            na = sum(1 for k in kvals if k.startswith(a + "_"))
            nb = sum(1 for k in kvals if k.startswith(b + "_"))
            if na != nb:
                rd.reject(f"[kinematics].{b}", f"expected {na} harmonics (as many as {a}), "
                          f"got {nb}")
        kvals.setdefault("eta_mean", 0.0)
        quantities.setdefault("eta_mean", Quantity("eta_mean", 0.0, "deg", "rad", "assumed"))

    # Numerics (plain values; all keys optional, defaults in Numerics)
    ntab = rd.table(doc, "numerics")
    rd.check_keys(ntab, "numerics", set(_NUMERICS), set())
    nvals: dict[str, Any] = {}
    for key, (typ, lo) in _NUMERICS.items():
        if key not in ntab:
            continue
        v = ntab[key]
        where = f"[numerics].{key}"
        hi, why = _NUMERICS_BOUNDS.get(key, (None, ""))
        if typ is str:
            if not isinstance(v, str) or v not in INTEGRATORS:
                rd.reject(where, f"expected one of {list(INTEGRATORS)}, got {v!r}")
        elif typ is int:
            if isinstance(v, bool) or not isinstance(v, int) or v < lo:
                rd.reject(where, f"expected an integer >= {lo:g}, got {v!r}")
            if hi is not None and v > hi:
                rd.reject(where, f"expected an integer in [{lo:g}, {hi:g}] ({why}), got {v!r}")
        else:
            if (isinstance(v, bool) or not isinstance(v, (int, float))
                    or not math.isfinite(v) or v <= lo):
                rd.reject(where, f"expected a positive finite number, got {v!r}")
            if hi is not None and v > hi:
                rd.reject(where, f"expected a positive number <= {hi:g} ({why}), got {v!r}")
            v = float(v)
        nvals[key] = v
    numerics = Numerics(**nvals)
    steps = numerics.shooting_segments * numerics.steps_per_segment
    if steps > _MAX_STEPS_PER_PERIOD:
        rd.reject("[numerics].steps_per_segment", f"shooting_segments × steps_per_segment = "
                  f"{steps} integrator steps per period; at most {_MAX_STEPS_PER_PERIOD} (each "
                  "step is unrolled into the sensitivity graph of every Newton iteration)")

    # Initial state (optional)
    initial = None
    itab = rd.table(doc, "initial_state", optional=True)
    if itab is not None:
        rd.check_keys(itab, "initial_state", set(_INITIAL), set(_INITIAL))
        initial = tuple(float(rd.quantity(itab, "initial_state", k, s).value)  # type: ignore
                        for k, s in _INITIAL.items())

    inactive = set(aero.inactive_keys())  # validated, but not parameters of this problem
    active = {k: q for k, q in quantities.items() if k not in inactive}
    control = _parse_control(rd, doc, active)
    calibration = _parse_calibration(rd, doc, active, numerics.shooting_segments)
    lateral = _parse_lateral(rd, doc, quantities)

    return Problem(
        path=label, name=name, description=description,
        environment=Environment(**env), vehicle=Vehicle(**veh),
        wing=Wing(chord_shape=shape, **wing),
        kinematics=KinematicsSpec(ktype, frequency, MappingProxyType(kvals)),
        tail=Tail(**tail), fuselage=Fuselage(**fus),
        aero=aero, numerics=numerics,
        initial_state=initial,  # type: ignore[arg-type]
        control=control, calibration=calibration, lateral=lateral,
        quantities=MappingProxyType(quantities), document=doc,
    )


#: Upper bounds of the [numerics] keys, with the reason (what the machine can do).
_NUMERICS_BOUNDS: dict[str, tuple[float, str]] = {
    "quadrature_points": (100, "the trim's cost grows linearly with the strips, about 0.3 s "
                          "each with the default settings: 100 strips take half a minute, "
                          "400 several minutes"),
    "shooting_segments": (1000, "each segment adds a dense block and an integrator call to "
                          "every Newton iteration"),
    "steps_per_segment": (1000, "the steps are unrolled into the segment's sensitivity graph"),
    "max_iterations": (1000, "Newton's method converges in a few iterations or not at all"),
    "tol": (1e-2, "a looser tolerance accepts states that are not periodic"),
}
_MAX_STEPS_PER_PERIOD = 20_000
#: Longest lists of harmonic coefficients read (k = 1 … this).
_MAX_HARMONICS = 50


def _parse_aero(rd: _Reader, doc: Mapping[str, Any], quantities: dict[str, Quantity]) -> Aero:
    """The ``[aero]`` table: the model, its keys, and the other model's keys if given."""
    atab = rd.table(doc, "aero")
    model = atab.get("model", "wang")
    if not isinstance(model, str) or model not in AERO_MODELS:
        rd.reject("[aero].model", f"expected one of {list(AERO_MODELS)}, got {model!r}")
    stall_mode = atab.get("stall_mode", "smooth")
    if not isinstance(stall_mode, str) or stall_mode not in STALL_MODES:
        rd.reject("[aero].stall_mode", f"expected one of {list(STALL_MODES)}, got {stall_mode!r}")
    rot = atab.get("rotational_lift", "coefficient")
    if not isinstance(rot, str) or rot not in ROTATIONAL_LIFT:
        rd.reject("[aero].rotational_lift", f"expected one of {list(ROTATIONAL_LIFT)}, got "
                  f"{rot!r}")
    # Wang's coefficients: a named set fixes the four; "custom" requires all four.
    cset = atab.get("coefficients")
    if cset is None and model in WANG_MODELS:
        rd.reject("[aero].coefficients", f'missing key (required with model = "{model}")')
    if cset is not None and (not isinstance(cset, str)
                             or (cset != "custom" and cset not in COEFFICIENT_SETS)):
        rd.reject("[aero].coefficients", f"expected one of {[*COEFFICIENT_SETS, 'custom']}, "
                  f"got {cset!r}")
    if cset != "custom":
        given = [k for k in _COEFF_KEYS if k in atab]
        if given and cset is None:
            rd.reject(f"[aero].{given[0]}", "given without a coefficient set; add "
                      "coefficients = \"custom\" to use Wang coefficients")
        if given:
            rd.reject(f"[aero].{given[0]}", f"given, but coefficients = {cset!r} fixes it; "
                      "use coefficients = \"custom\" to set the coefficients yourself")
    specs = _TABLES["aero"]
    allowed = set(specs) | {"model", "stall_mode", "coefficients", "rotational_lift",
                            "dynamic_stall"}
    rd.check_keys(atab, "aero", allowed, set())
    if rot == "three_quarter_chord" and "C_R" in atab:
        rd.reject("[aero].C_R", 'given, but rotational_lift = "three_quarter_chord" sets '
                  'C_R = C_T; remove it, or use rotational_lift = "coefficient"')
    required = ["added_mass_factor", "V_eps"]
    if cset == "custom":
        required += [k for k in _COEFF_KEYS if not (k == "C_R" and rot != "coefficient")]
    if model == "delaurier":
        required += list(DELAURIER_KEYS)
    dyn = atab.get("dynamic_stall", False)
    if not isinstance(dyn, bool):
        rd.reject("[aero].dynamic_stall", f"expected true or false, got {dyn!r}")
    if dyn and model != "wang-unsteady":
        rd.reject("[aero].dynamic_stall", f'true needs model = "wang-unsteady", got {model!r}')
    if dyn:
        required += list(STALL_KEYS)
    for key in required:
        if key not in atab:
            why = "" if key in ("added_mass_factor", "V_eps") else (
                ' (required with coefficients = "custom")' if key in _COEFF_KEYS
                else ' (required with dynamic_stall = true)' if key in STALL_KEYS
                else ' (required with model = "delaurier")')
            rd.reject(f"[aero].{key}", f"missing key{why}")
    vals: dict[str, float] = {}
    for key, spec in specs.items():
        if key in atab:
            q = rd.quantity(atab, "aero", key, spec)
            quantities[key] = q
            vals[key] = float(q.value)  # type: ignore[arg-type]
    if cset is not None and cset != "custom":
        lib = COEFFICIENT_SETS[cset]
        for k in _COEFF_KEYS:
            vals[k] = float(lib[k])
            quantities[k] = Quantity(k, float(lib[k]), "1", "1", str(lib["source"]))
    return Aero(
        coefficients=cset, C_T=vals.get("C_T"), C_R=vals.get("C_R"), C_D0=vals.get("C_D0"),
        C_D90=vals.get("C_D90"), added_mass_factor=vals["added_mass_factor"],
        V_eps=vals["V_eps"], model=model, stall_mode=stall_mode, rotational_lift=rot,
        **{k: vals.get(k) for k in DELAURIER_KEYS}, dynamic_stall=dyn,
        **{k: vals.get(k) for k in STALL_KEYS},
    )


_MAX_CONTROL_PERIODS = 10_000


def _bounds_table(rd: _Reader, raw: Any, table: str, name: str, quantity: Quantity,
                  extra: tuple[str, ...] = ()) -> tuple[float, float]:
    """A ``{ lower, upper, unit, source }`` table of a parameter (control limits, calibration
    bounds): the bounds in SI, lower < upper, the unit one of the parameter's dimension."""
    keys = {"lower", "upper", "unit", "source"}
    where = f"[{table}].{name}"
    if not isinstance(raw, Mapping):
        rd.reject(where, "expected { " + ", ".join(f"{k} = …" for k in (*sorted(keys), *extra))
                  + " }")
    rd.check_keys(raw, f"{table}.{name}", keys | set(extra), keys)
    factor = UNITS[dimension_of_si(quantity.si_unit)]
    unit = raw["unit"]
    if not isinstance(unit, str) or unit not in factor:
        rd.reject(f"{where}.unit", f"expected one of {list(factor)}, got {unit!r}")
    if not isinstance(raw["source"], str) or not _valid_source(raw["source"]):
        rd.reject(f"{where}.source", "expected 'paper', 'literature: <reference>', "
                  f"'assumed' or 'calibrated', got {raw['source']!r}")
    lo_hi = []
    for key in ("lower", "upper"):
        v = raw[key]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            rd.reject(f"{where}.{key}", f"expected a finite number, got {v!r}")
        lo_hi.append(float(v) * factor[unit])
    if not lo_hi[0] < lo_hi[1]:
        rd.reject(where, f"expected lower < upper, got {raw['lower']!r}, {raw['upper']!r}")
    return lo_hi[0], lo_hi[1]


def _parse_lateral(rd: _Reader, doc: Mapping[str, Any],
                   quantities: dict[str, Quantity]) -> Lateral | None:
    """The optional ``[lateral]`` and ``[fin]`` tables (both or neither), with the rudder's
    ``[fin.limits]``."""
    ltab = rd.table(doc, "lateral", optional=True)
    ftab = rd.table(doc, "fin", optional=True)
    if ltab is None and ftab is None:
        return None
    if ltab is None or ftab is None:
        missing = "lateral" if ltab is None else "fin"
        return rd.reject(f"[{missing}]", "missing table (the six-degree-of-freedom model needs "
                         "both [lateral] and [fin])")
    vals: dict[str, float] = {}
    for table, tab, extra in (("lateral", ltab, set()), ("fin", ftab, {"limits"})):
        specs = _TABLES[table]
        rd.check_keys(tab, table, set(specs) | extra, set(specs) | extra)
        for key, spec in specs.items():
            q = rd.quantity(tab, table, key, spec)
            quantities[key] = q
            vals[key] = float(q.value)  # type: ignore[arg-type]
    lim = ftab["limits"]
    if not isinstance(lim, Mapping):
        rd.reject("[fin.limits]", f"expected a table, got {type(lim).__name__}")
    rd.check_keys(lim, "fin.limits", {"delta_r"}, {"delta_r"})
    bounds = _bounds_table(rd, lim["delta_r"], "fin.limits", "delta_r", quantities["delta_r"])
    if not bounds[0] <= vals["delta_r"] <= bounds[1]:
        rd.reject("[fin].delta_r", f"expected a value within [fin.limits].delta_r, got "
                  f"{math.degrees(vals['delta_r']):g} deg")
    if vals["I_xz"] ** 2 >= vals["I_x"] * vals["I_z"]:
        rd.reject("[lateral].I_xz", "expected I_xz^2 < I_x I_z (a positive-definite inertia "
                  "tensor)")
    return Lateral(delta_r_limits=bounds, **vals)


def _parse_control(rd: _Reader, doc: Mapping[str, Any],
                   quantities: Mapping[str, Quantity]) -> ControlSpec | None:
    """The optional ``[control]`` table (inputs must be parameters of the problem)."""
    ctab = rd.table(doc, "control", optional=True)
    if ctab is None:
        return None
    allowed = {"inputs", "state_weights", "input_weights", "periods", "limits", "perturbation",
               "gust"}
    rd.check_keys(ctab, "control", allowed, {"inputs", "limits", "perturbation"})
    inputs = ctab["inputs"]
    if (not isinstance(inputs, list) or not inputs
            or not all(isinstance(v, str) for v in inputs) or len(set(inputs)) != len(inputs)):
        rd.reject("[control].inputs", f"expected a non-empty list of distinct parameter names, "
                  f"got {inputs!r}")
    for name in inputs:
        if name not in quantities:
            rd.reject("[control].inputs", f"unknown parameter {name!r} (parameters: "
                      f"{', '.join(quantities)})")

    def weights(key: str, count: int) -> tuple[float, ...]:
        v = ctab.get(key, [1.0] * count)
        ok = (isinstance(v, list) and len(v) == count and all(
            isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)
            and x >= 0 for x in v))
        if not ok:
            rd.reject(f"[control].{key}", f"expected {count} non-negative numbers, got {v!r}")
        return tuple(float(x) for x in v)

    q_w = weights("state_weights", 4)
    r_w = weights("input_weights", len(inputs))
    if any(x <= 0 for x in r_w):
        rd.reject("[control].input_weights", f"expected positive weights, got {list(r_w)}")
    periods = ctab.get("periods", 20)
    if isinstance(periods, bool) or not isinstance(periods, int) or periods < 1:
        rd.reject("[control].periods", f"expected a positive integer, got {periods!r}")
    if periods > _MAX_CONTROL_PERIODS:
        rd.reject("[control].periods", f"expected at most {_MAX_CONTROL_PERIODS} periods (the "
                  f"closed-loop runs are held in memory), got {periods!r}")

    ltab = ctab["limits"]
    if not isinstance(ltab, Mapping):
        rd.reject("[control.limits]", "expected a table")
    rd.check_keys(ltab, "control.limits", set(inputs), set(inputs))
    lower, upper = [], []
    for name in inputs:
        where = f"[control.limits].{name}"
        lo_hi = _bounds_table(rd, ltab[name], "control.limits", name, quantities[name])
        trim = quantities[name].value
        if not lo_hi[0] <= trim <= lo_hi[1]:  # type: ignore[operator]
            rd.reject(where, "the trim value of the input lies outside its limits")
        lower.append(lo_hi[0])
        upper.append(lo_hi[1])

    ptab = ctab["perturbation"]
    if not isinstance(ptab, Mapping):
        rd.reject("[control.perturbation]", "expected a table")
    rd.check_keys(ptab, "control.perturbation", set(_INITIAL), set(_INITIAL))
    pert_q = [rd.quantity(ptab, "control.perturbation", k, sp) for k, sp in _INITIAL.items()]
    pert = tuple(float(q.value) for q in pert_q)  # type: ignore[arg-type]

    gust_w, gust_period = 0.0, 0
    gtab = ctab.get("gust")
    if gtab is not None:
        if not isinstance(gtab, Mapping):
            rd.reject("[control.gust]", "expected a table")
        rd.check_keys(gtab, "control.gust", {"W", "at_period"}, {"W", "at_period"})
        gust_w = float(rd.quantity(gtab, "control.gust", "W", _any("velocity")).value)  # type: ignore
        gp = gtab["at_period"]
        if isinstance(gp, bool) or not isinstance(gp, int) or not 0 <= gp < periods:
            rd.reject("[control.gust].at_period", f"expected an integer in [0, {periods}), "
                      f"got {gp!r}")
        gust_period = gp
    return ControlSpec(tuple(inputs), tuple(lower), tuple(upper), q_w, r_w,
                       pert, int(periods), gust_w, gust_period,  # type: ignore[arg-type]
                       tuple(q.unit for q in pert_q))


def _parse_calibration(rd: _Reader, doc: Mapping[str, Any], quantities: Mapping[str, Quantity],
                       segments: int) -> CalibrationSpec | None:
    """The optional ``[calibration]`` table: ``node``, weights and ``[calibration.free]``
    name = { lower, upper, unit, source, reason } (parameters of the problem)."""
    ctab = rd.table(doc, "calibration", optional=True)
    if ctab is None:
        return None
    weights = ("multiplier_weight", "vector_weight", "flight_path_weight")
    rd.check_keys(ctab, "calibration", {"node", "free", *weights}, {"free"})
    node = ctab.get("node", 0)
    if isinstance(node, bool) or not isinstance(node, int) or not 0 <= node < segments:
        rd.reject("[calibration].node", f"expected a shooting node in [0, {segments}) "
                  f"([numerics].shooting_segments), got {node!r}")
    wvals = {}
    for key in weights:
        if key in ctab:
            v = ctab[key]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                    or v < 0:
                rd.reject(f"[calibration].{key}", f"expected a non-negative number, got {v!r}")
            wvals[key] = float(v)
    ftab = ctab["free"]
    if not isinstance(ftab, Mapping) or not ftab:
        rd.reject("[calibration.free]", "expected a table of parameters "
                  "name = { lower, upper, unit, source, reason }")
    free = []
    for name, raw in ftab.items():
        where = f"[calibration.free].{name}"
        if name not in quantities or name == "frequency":
            rd.reject(where, "not a parameter of this problem that the calibration can fit "
                      f"(parameters: {', '.join(k for k in quantities if k != 'frequency')})")
        lo_hi = _bounds_table(rd, raw, "calibration.free", name, quantities[name],
                              extra=("reason",))
        reason = raw.get("reason", "")
        if not isinstance(reason, str):
            rd.reject(f"{where}.reason", f"expected a string, got {reason!r}")
        free.append(FreeParameter(name, lo_hi[0], lo_hi[1], raw["unit"], raw["source"], reason))
    return CalibrationSpec(tuple(free), node=node, **wvals)
