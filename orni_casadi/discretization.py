"""Discretisation objects: how a periodic orbit is transcribed, in one place with the defaults.

In the style of rockit's ``MultipleShooting(N=…, intg=…)``: the method is a small frozen object
passed as ``discretization=`` to the solvers (``find_periodic_orbit``, ``trim``,
``PeriodicOCP``, the ornithopter NLPs, continuation and sweeps). The strings ``"shooting"`` and
``"collocation"`` are shorthands for the default objects.
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass, replace
from typing import Any

from .errors import InputError

__all__ = ["Collocation", "Discretization", "Shooting", "as_discretization",
           "collocation_from_keywords", "shooting_from_keywords"]

#: Integrators a :class:`Shooting` discretisation accepts (see :mod:`orni_casadi.integrators`).
SHOOTING_INTEGRATORS = ("rk8", "rk4", "rk", "collocation", "cvodes")
#: Fixed steps per segment when ``steps`` is None.
DEFAULT_STEPS = {"rk8": 8, "rk4": 40, "rk": 40, "collocation": 10, "cvodes": 1}
COLLOCATION_SCHEMES = ("legendre", "radau")


def _check_tolerances(disc: Any) -> None:
    """``disc.rtol`` and ``disc.atol`` as floats in (0, 1), else an InputError naming them."""
    for name in ("rtol", "atol"):
        value = getattr(disc, name)
        if isinstance(value, bool) or not isinstance(value, numbers.Real) \
                or not (value > 0 and value < 1):
            raise InputError(f"{name}: expected a number in (0, 1), got {value!r}")
        object.__setattr__(disc, name, float(value))


def _positive_int(value: object, name: str) -> int:
    # bool is an int subclass: segments=True must not mean one segment
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 1:
        raise InputError(f"{name}: expected a positive integer, got {value!r}")
    return int(value)


@dataclass(frozen=True, eq=False)
class Shooting:
    """Multiple shooting on ``segments`` equal segments of one period.

    Parameters
    ----------
    segments : int
        Number of shooting segments N per period.
    integrator : str
        Segment integrator: ``"rk8"`` (DOP853 tableau, default), ``"rk4"``, ``"rk"``,
        ``"collocation"`` or ``"cvodes"``.
    steps : int or None
        Fixed integrator steps per segment. None (default): for ``"rk8"``/``"rk4"`` the steps
        are error-controlled (see ``rtol``/``atol``), starting from the integrator's default
        (:data:`DEFAULT_STEPS`); other integrators use that default fixed. Formulations whose
        graph must be fixed (C export, the IPOPT problems) always use
        :attr:`steps_per_segment`, the fixed default.
    compiled : bool or str
        Run the segment maps as machine code: False, True, ``"inline"`` or ``"rhs"``
        (see :func:`orni_casadi.integrators.segment_map`).
    rtol, atol : float
        Error control of the orbit solvers (``steps=None`` only): the steps per segment are
        doubled until the step-doubling estimate of every segment's local error is at most
        ``atol + rtol·|x|`` (units of the states), checked at the first iterate and at the
        converged orbit.
    """

    segments: int = 20
    integrator: str = "rk8"
    steps: int | None = None
    compiled: bool | str = False
    rtol: float = 1e-10
    atol: float = 1e-10

    def __post_init__(self) -> None:
        object.__setattr__(self, "segments", _positive_int(self.segments, "segments"))
        if self.integrator not in SHOOTING_INTEGRATORS:
            raise InputError(f"integrator: unknown method {self.integrator!r}; choose one of "
                             f"{SHOOTING_INTEGRATORS}")
        if self.steps is not None:
            object.__setattr__(self, "steps", _positive_int(self.steps, "steps"))
        if self.compiled not in (False, True, "inline", "rhs"):
            raise InputError(f"compiled: expected False, True, 'inline' or 'rhs', got "
                             f"{self.compiled!r}")
        _check_tolerances(self)

    def _key(self) -> tuple:
        return (self.segments, self.integrator, self.steps_per_segment, self.compiled,
                self.adaptive, self.rtol, self.atol)

    @property
    def adaptive(self) -> bool:
        """Whether the orbit solvers choose the steps per segment by error control."""
        return self.steps is None and self.integrator in ("rk8", "rk4")

    def __eq__(self, other: object) -> bool:
        # steps=None means error control: Shooting() != Shooting(steps=8), which is fixed
        if not isinstance(other, Shooting):
            return NotImplemented
        return self._key() == other._key()

    def __hash__(self) -> int:
        return hash(self._key())

    @property
    def steps_per_segment(self) -> int:
        """Integrator steps per segment (the default for the integrator when ``steps`` is None)."""
        return self.steps if self.steps is not None else DEFAULT_STEPS[self.integrator]

    def with_(self, **changes: object) -> Shooting:
        """A copy with some fields changed (``Shooting().with_(segments=40)``).

        Parameters
        ----------
        **changes
            New values of ``segments``, ``integrator``, ``steps``, ``compiled``, ``rtol`` or
            ``atol``.
        """
        return replace(self, **changes)

    def describe(self) -> str:
        """Short text, e.g. ``20 segments rk8×8``."""
        steps = (f"(adaptive, rtol {self.rtol:.0e})" if self.adaptive
                 else f"×{self.steps_per_segment}")
        text = f"{self.segments} segments {self.integrator}{steps}"
        return text + (" compiled" if self.compiled else "")


#: Starts of the collocation orbit solver (``Collocation(start=…)``).
COLLOCATION_STARTS = ("auto", "guess", "shooting")
#: ``Collocation(refine=…)``: None is the automatic mode.
_REFINE_CHOICES = (None, True, False)


@dataclass(frozen=True)
class Collocation:
    """Orthogonal collocation on ``elements`` elements of polynomial ``degree``.

    Parameters
    ----------
    elements : int
        Number of collocation elements per period (taken from ``mesh`` when given).
    degree : int
        Polynomial degree (collocation points per element).
    scheme : str
        Collocation points: ``"legendre"`` (Gauss–Legendre, default) or ``"radau"``.
    refine : bool or None
        Mesh adaptation of the orbit solver (as AUTO's): re-solve on non-uniform meshes that
        equidistribute de Boor's error indicator, with more elements where the error estimate
        asks for them, until the estimate meets ``rtol``/``atol`` (up to ``max_elements``).
        True: always aim at the accuracy target. None (default): adapt only when the given
        mesh fails the gross-error guard ``error_threshold`` (a mesh good enough for that is
        kept as given). False: the mesh is fixed. The IPOPT formulations always use the
        fixed mesh (``elements`` / ``mesh``).
    max_elements : int
        Largest number of elements refinement may use.
    mesh : sequence of float, optional
        Element boundaries as fractions of the period: N + 1 increasing numbers from 0 to 1
        (a non-uniform mesh, e.g. ``orbit.mesh`` of an adapted orbit). None: uniform.
    rtol, atol : float
        Accuracy target of the refinement (``refine`` True or None): estimated errors of the
        period ≤ rtol·T, of the element boundary states ≤ atol + rtol·max|x| and of the
        Floquet multipliers ≤ atol + rtol·max(1, |μ|).
    start : {"auto", "guess", "shooting"}
        How the orbit solver starts: ``"guess"`` Newton from the guess (and settling, see
        ``settle=``); ``"shooting"`` from a converged multiple-shooting orbit of the guess;
        ``"auto"`` (default) the guess and settling first, the shooting orbit if they fail.
    """

    elements: int = 40
    degree: int = 4
    scheme: str = "legendre"
    refine: bool | None = None
    max_elements: int = 640
    mesh: tuple[float, ...] | None = None
    rtol: float = 1e-8
    atol: float = 1e-8
    start: str = "auto"

    def __post_init__(self) -> None:
        if self.mesh is not None:
            mesh = _check_mesh(self.mesh)
            object.__setattr__(self, "mesh", mesh)
            n_el = len(mesh) - 1
            if self.elements not in (40, n_el):
                raise InputError(f"elements: {self.elements!r} contradicts the mesh of {n_el} "
                                 "elements; give one of them")
            object.__setattr__(self, "elements", n_el)
        object.__setattr__(self, "elements", _positive_int(self.elements, "elements"))
        object.__setattr__(self, "degree", _positive_int(self.degree, "degree"))
        if self.degree > 9:
            raise InputError(f"degree: expected an integer between 1 and 9, got {self.degree}")
        if self.scheme not in COLLOCATION_SCHEMES:
            raise InputError(f"scheme: expected one of {COLLOCATION_SCHEMES}, got {self.scheme!r}")
        if not any(self.refine is c for c in _REFINE_CHOICES):
            raise InputError(f"refine: expected True, False or None (automatic), got "
                             f"{self.refine!r}")
        object.__setattr__(self, "max_elements", _positive_int(self.max_elements,
                                                               "max_elements"))
        _check_tolerances(self)
        if not isinstance(self.start, str) or self.start not in COLLOCATION_STARTS:
            raise InputError(f"start: expected one of {COLLOCATION_STARTS}, got {self.start!r}")

    @property
    def fractions(self) -> tuple[float, ...]:
        """Element lengths as fractions of the period (N numbers summing to 1)."""
        if self.mesh is None:
            return (1.0 / self.elements,) * self.elements
        return tuple(b - a for a, b in zip(self.mesh[:-1], self.mesh[1:], strict=True))

    @property
    def uniform(self) -> bool:
        """Whether all elements have the same length."""
        return self.mesh is None

    def with_(self, **changes: object) -> Collocation:
        """A copy with some fields changed (a new ``elements`` drops a non-uniform mesh).

        Parameters
        ----------
        **changes
            New values of ``elements``, ``degree``, ``scheme``, ``refine``, ``max_elements``,
            ``mesh``, ``rtol``, ``atol`` or ``start``.
        """
        if "elements" in changes and "mesh" not in changes:
            changes["mesh"] = None
        if "mesh" in changes and changes["mesh"] is not None and "elements" not in changes:
            changes["elements"] = len(changes["mesh"]) - 1
        return replace(self, **changes)

    def describe(self) -> str:
        """Short text, e.g. ``40 elements legendre degree 4`` (``(non-uniform mesh)`` after
        the count for a given mesh)."""
        kind = "" if self.mesh is None else " (non-uniform mesh)"
        return f"{self.elements} elements{kind} {self.scheme} degree {self.degree}"


def _check_mesh(mesh: object) -> tuple[float, ...]:
    """Element boundaries in [0, 1]: 0 first, 1 last, strictly increasing."""
    try:
        vals = tuple(float(v) for v in mesh)  # type: ignore[union-attr]
    except (TypeError, ValueError) as exc:
        raise InputError(f"mesh: expected a sequence of numbers from 0 to 1, got {mesh!r}"
                         ) from exc
    if len(vals) < 2 or vals[0] != 0.0 or abs(vals[-1] - 1.0) > 1e-12 or any(
            not b > a for a, b in zip(vals[:-1], vals[1:], strict=True)):
        raise InputError("mesh: expected increasing element boundaries from 0 to 1 (fractions "
                         f"of the period), got {len(vals)} values")
    return vals[:-1] + (1.0,)


Discretization = Shooting | Collocation


def as_discretization(value: Discretization | str | None,
                      default: Discretization | None = None) -> Discretization:
    """Normalise ``discretization=`` arguments.

    Accepts a :class:`Shooting` or :class:`Collocation` object, the shorthands ``"shooting"`` /
    ``"collocation"`` (the default objects), or None (``default``, else ``Shooting()``).

    Parameters
    ----------
    value : Shooting, Collocation, str or None
        The caller's ``discretization=`` argument.
    default : Shooting or Collocation, optional
        Returned for None.
    """
    if value is None:
        return default if default is not None else Shooting()
    if isinstance(value, (Shooting, Collocation)):
        return value
    if isinstance(value, str):
        if value == "shooting":
            return Shooting()
        if value == "collocation":
            return Collocation()
    raise InputError(f"discretization: expected Shooting(...), Collocation(...), 'shooting' or "
                     f"'collocation', got {value!r}")


def shooting_from_keywords(discretization: Any, segments: Any, integrator: Any,
                           steps_per_segment: Any, compiled: Any) -> Discretization:
    """The discretisation of ``find_periodic_orbit``-style keywords: ``discretization=`` or the
    loose shooting shorthands, not both in conflict.

    Parameters
    ----------
    discretization : Shooting, Collocation, str or None
        The caller's ``discretization=`` argument.
    segments, integrator, steps_per_segment, compiled : optional
        The shorthands of ``Shooting(segments=…, integrator=…, steps=…, compiled=…)``; None
        where not given.

    Returns
    -------
    Shooting or Collocation
        A collocation discretisation only when asked for without shooting shorthands.

    Raises
    ------
    InputError
        A shorthand given with a collocation discretisation, or one that contradicts the
        given ``Shooting`` (the message names it).
    """
    loose = {"segments": segments, "integrator": integrator, "steps_per_segment":
             steps_per_segment, "compiled": compiled}
    given = {k: v for k, v in loose.items() if v is not None}
    if discretization is None or (discretization == "shooting" and given):
        # no object, or the method's name with its settings as keywords
        kw = dict(given)
        if "steps_per_segment" in kw:
            kw["steps"] = kw.pop("steps_per_segment")
        return Shooting(**kw)
    disc = as_discretization(discretization)
    if not given:
        return disc
    if isinstance(disc, Collocation):
        raise InputError(f"{', '.join(given)}: shooting settings, not used with "
                         f"discretization={disc!r}")
    own = {"segments": disc.segments, "integrator": disc.integrator,
           "steps_per_segment": disc.steps_per_segment, "compiled": disc.compiled}
    clash = [k for k, v in given.items() if v != own[k]]
    if clash:
        raise InputError(f"{', '.join(clash)}: given both as a keyword and in "
                         f"discretization={disc!r}; give one")
    return disc


def collocation_from_keywords(discretization: Any, elements: Any, degree: Any,
                              scheme: Any) -> Collocation:
    """The mesh of ``find_periodic_orbit_collocation``-style keywords: ``discretization=`` or
    the loose collocation shorthands, not both in conflict.

    Parameters
    ----------
    discretization : Collocation, str or None
        The caller's ``discretization=`` argument (``"collocation"`` or a ``Collocation``).
    elements, degree, scheme : optional
        The shorthands of ``Collocation(elements=…, degree=…, scheme=…)``; None where not
        given.

    Raises
    ------
    InputError
        A shooting discretisation, or a shorthand that contradicts the given
        ``Collocation`` (the message names it).
    """
    given = {k: v for k, v in (("elements", elements), ("degree", degree), ("scheme", scheme))
             if v is not None}
    if discretization is None or (discretization == "collocation" and given):
        # no object, or the method's name with its settings as keywords
        return Collocation(**given)
    disc = as_discretization(discretization)
    if not isinstance(disc, Collocation):
        raise InputError(f"discretization: find_periodic_orbit_collocation needs "
                         f"Collocation(...), got {disc!r}")
    clash = [k for k, v in given.items() if v != getattr(disc, k)]
    if clash:
        raise InputError(f"{', '.join(clash)}: given both as a keyword and in "
                         f"discretization={disc!r}; give one")
    return disc
