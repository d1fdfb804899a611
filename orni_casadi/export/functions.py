"""Export, step 1: check the orbit and the export settings, build the CasADi Functions.

The Functions of (t, x, u) that the C package contains (see :mod:`orni_casadi.export`): the
right-hand side, its Jacobians and the orbit's one-segment map with its sensitivities, in one
of the code structures ``"inline"``, ``"step"`` or ``"rhs"``.

Shared with the other steps of the export (public names, not part of
:mod:`orni_casadi.export`'s own API): :func:`check_orbit` and :func:`resolve_settings` (the
checked orbit and :class:`ExportSettings`), :func:`choose_structure` and
:func:`build_functions` (the Functions), and the constants :data:`FUNCTION_KEYS`,
:data:`CODEGEN_OPTIONS` and :data:`C_IDENTIFIER`.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

import casadi as ca
import numpy as np

from ..errors import InputError
from ..integrators import explicit_rk_step, rk_step_expr, rk_tableau, segment_map
from ..orbits.base import as_orbit
from ..orbits.shooting import PeriodicOrbit

__all__ = ["EXPORTABLE_INTEGRATORS", "INLINE_LIMIT", "STRUCTURES", "default_perturbation",
           "export_functions"]

EXPORTABLE_INTEGRATORS = ("rk8", "rk4")
STRUCTURES = ("auto", "inline", "step", "rhs")
#: ``structure="auto"``: the largest estimated operation count of one generated expression
#: graph (flow for "inline", one RK step for "step") before falling back to the next structure.
INLINE_LIMIT = 5_000
#: The closed-loop runs stop when ‖x − x*_k‖₂ exceeds this (as ``simulate_periodic_feedback``).
MAX_ERROR = 1e3
#: Default perturbation: δx_i = PERTURBATION_SCALE · max(1, max_k |x*_k,i|).
PERTURBATION_SCALE = 1e-2
FORMAT_VERSION = 1
#: The keys of the orbit's Functions, in the order they are generated into ``<name>.c``.
FUNCTION_KEYS = ("rhs", "jac_x", "jac_u", "flow", "flow_sens")
#: Options of every :class:`casadi.CodeGenerator` of the export (read-only: pass a copy).
CODEGEN_OPTIONS: Mapping[str, Any] = MappingProxyType(
    {"with_header": True, "casadi_real": "double", "casadi_int": "long long int"})
#: A C identifier: what a prefix of the exported symbols and files must match.
C_IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")


# --------------------------------------------------------------------------------- settings
@dataclass(frozen=True)
class ExportSettings:
    """The export arguments, checked against the orbit by :func:`resolve_settings`.

    Attributes
    ----------
    name : str
        C prefix of every symbol and file.
    input_names : tuple of str
        The parameters that are the inputs u.
    input_indices : tuple of int
        Their indices in the system's parameter vector.
    input_units : tuple of str
        Their units ("" where not given).
    u_trim : ndarray (m,)
        The orbit's values of the inputs.
    gains : ndarray (N, m, n)
        The periodic gains (zeros when none were given).
    gains_given : bool
        Whether gains were given.
    u_lower, u_upper : ndarray (m,)
        Input limits (±inf where unbounded).
    perturbation : ndarray (n,)
        Start offset of the example from x*_0.
    perturbation_given : bool
        Whether it was given (else :func:`default_perturbation`).
    periods : int
        Periods simulated by the example.
    structure : str
        The requested code structure (``"auto"`` included).
    time_unit : str
        Unit of time ("" where not given).
    """

    name: str
    input_names: tuple[str, ...]
    input_indices: tuple[int, ...]
    input_units: tuple[str, ...]
    u_trim: np.ndarray
    gains: np.ndarray
    gains_given: bool
    u_lower: np.ndarray
    u_upper: np.ndarray
    perturbation: np.ndarray
    perturbation_given: bool
    periods: int
    structure: str
    time_unit: str


def default_perturbation(orbit: Any) -> np.ndarray:
    """The default start offset of the closed-loop example, δx_i = 0.01 · max(1, max_k |x*_k,i|).

    Parameters
    ----------
    orbit : PeriodicOrbit
        The trim orbit (its node states set the scale of each state).

    Returns
    -------
    ndarray (n,)
        Added to the first node x*_0 to give the example's start state.
    """
    orbit = as_orbit(orbit).shooting_view()
    scale = np.maximum(1.0, np.max(np.abs(np.asarray(orbit.nodes, dtype=float)), axis=0))
    return PERTURBATION_SCALE * scale


def check_orbit(orbit: Any) -> PeriodicOrbit:
    """The orbit to export: any converged orbit, a collocation one through its shooting view.

    Parameters
    ----------
    orbit : Orbit
        The orbit given to an export.

    Returns
    -------
    PeriodicOrbit
        Its shooting view, solved with an integrator of :data:`EXPORTABLE_INTEGRATORS`.

    Raises
    ------
    InputError
        The orbit (or its shooting view) did not converge, or its integrator cannot be
        exported.
    """
    orbit = as_orbit(orbit)
    if not orbit.converged:
        raise InputError(f"orbit: not converged ({orbit.message}); export a converged orbit")
    orbit = orbit.shooting_view()
    if not orbit.converged:
        raise InputError(f"orbit: its shooting view did not converge ({orbit.message})")
    if orbit.integrator not in EXPORTABLE_INTEGRATORS:
        raise InputError(
            f"orbit: integrator {orbit.integrator!r} cannot be exported to C; export supports "
            f"{EXPORTABLE_INTEGRATORS} (solve the orbit with integrator='rk8')"
        )
    return orbit


def _vector(value: Any, size: int, arg: str, default: float) -> np.ndarray:
    if value is None:
        return np.full(size, default)
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{arg}: expected {size} numbers, got {value!r}") from exc
    if arr.shape != (size,):
        raise InputError(f"{arg}: expected shape ({size},), got {arr.shape}")
    if np.any(np.isnan(arr)):
        raise InputError(f"{arg}: contains NaN")
    return arr


def resolve_settings(orbit: Any, inputs: Sequence[str] | str | None, gains: Any,
                     u_lower: Any, u_upper: Any, perturbation: Any, periods: Any,
                     name: str | None, input_units: Sequence[str] | None = None,
                     structure: str = "auto", time_unit: str | None = None) -> ExportSettings:
    """Validate the export arguments against the orbit (the arguments of :func:`export_c`).

    Shared by the writers of a package and by the Python reference of its example, so both
    read the same defaults.

    Parameters
    ----------
    orbit : PeriodicOrbit
        The checked orbit (:func:`check_orbit`).
    inputs : sequence of str, str or None
        Parameter names used as inputs u.
    gains : array (N, m, n) or None
        Periodic gains (None: zeros).
    u_lower, u_upper : array (m,) or None
        Input limits (None: unbounded).
    perturbation : array (n,) or None
        Start offset of the example (None: :func:`default_perturbation`).
    periods : int
        Periods simulated by the example.
    name : str or None
        C prefix (None: the system name made a C identifier).
    input_units : sequence of str, optional
        Units of the inputs.
    structure : str
        Requested code structure, one of :data:`STRUCTURES`.
    time_unit : str, optional
        Unit of time.

    Returns
    -------
    ExportSettings

    Raises
    ------
    InputError
        An argument that does not fit the orbit; the message names the argument.
    """
    system = orbit.system
    n, n_seg = system.n_x, orbit.nodes.shape[0]
    if inputs is None:
        inputs = []
    elif isinstance(inputs, str):
        inputs = [inputs]
    inputs = [str(s) for s in inputs]
    if len(set(inputs)) != len(inputs):
        raise InputError(f"inputs: duplicate names in {inputs}")
    try:
        idx = system.param_index(inputs) if inputs else []
    except InputError as exc:
        raise InputError(f"inputs: {exc}") from exc
    m = len(idx)
    u_trim = np.asarray(orbit.p_values, dtype=float)[idx].copy()

    if gains is None:
        k = np.zeros((n_seg, m, n))
    else:
        try:
            k = np.asarray(gains, dtype=float)
        except (TypeError, ValueError) as exc:
            raise InputError(f"gains: expected an array of shape ({n_seg}, {m}, {n})") from exc
        if k.shape != (n_seg, m, n):
            raise InputError(
                f"gains: expected shape (N, m, n) = ({n_seg}, {m}, {n}) (segments, inputs "
                f"{inputs}, states), got {k.shape}"
            )
        if not np.all(np.isfinite(k)):
            raise InputError("gains: contains non-finite entries")
    lo = _vector(u_lower, m, "u_lower", -np.inf)
    hi = _vector(u_upper, m, "u_upper", np.inf)
    if np.any(lo > hi):
        bad = [inputs[i] for i in np.flatnonzero(lo > hi)]
        raise InputError(f"u_lower/u_upper: lower limit above upper limit for {bad}")
    if perturbation is None:
        dx = default_perturbation(orbit)
    else:
        dx = _vector(perturbation, n, "perturbation", 0.0)
        if not np.all(np.isfinite(dx)):
            raise InputError("perturbation: contains non-finite entries")
    if isinstance(periods, bool) or not isinstance(periods, (int, np.integer)) or periods < 1:
        raise InputError(f"periods: expected a positive integer, got {periods!r}")
    if name is None:
        name = re.sub(r"\W", "_", system.name) or "system"
        if not C_IDENTIFIER.match(name):
            name = f"m_{name}"
    elif not isinstance(name, str) or not C_IDENTIFIER.match(name):
        raise InputError(f"name: expected a C identifier ([A-Za-z_][A-Za-z0-9_]*), got {name!r}")
    if name.lower().startswith("casadi"):
        raise InputError(f"name: {name!r} would clash with CasADi's own symbols (casadi_*)")
    if input_units is None:
        units = ("",) * m
    else:
        units = tuple(str(s) for s in input_units)
        if len(units) != m:
            raise InputError(f"input_units: expected {m} units (one per input), got {len(units)}")
    if structure not in STRUCTURES:
        raise InputError(f"structure: expected one of {STRUCTURES}, got {structure!r}")
    return ExportSettings(
        name=name, input_names=tuple(inputs), input_indices=tuple(idx), input_units=units,
        u_trim=u_trim, gains=k, gains_given=gains is not None, u_lower=lo, u_upper=hi,
        perturbation=dx, perturbation_given=perturbation is not None, periods=int(periods),
        structure=structure, time_unit=time_unit or "",
    )


# ---------------------------------------------------------------------------- the Functions
def choose_structure(orbit: Any, structure: str) -> str:
    """The code structure used for ``structure`` (``"auto"`` resolved by estimated size).

    Parameters
    ----------
    orbit : PeriodicOrbit or object
        Anything with the ``system``, ``integrator`` and ``steps_per_segment`` of an orbit.
    structure : str
        One of :data:`STRUCTURES`.

    Returns
    -------
    str
        ``"inline"``, ``"step"`` or ``"rhs"`` (module docstring of :mod:`orni_casadi.export`).
    """
    if structure != "auto":
        return structure
    stages = len(rk_tableau(orbit.integrator)[1])
    rhs_ops = orbit.system.f.n_instructions()
    if rhs_ops * stages * orbit.steps_per_segment <= INLINE_LIMIT:
        return "inline"
    if rhs_ops * stages <= INLINE_LIMIT:
        return "step"
    return "rhs"


def _full_params(orbit: Any, idx: Sequence[int], u: ca.SX) -> ca.SX:
    """The system's parameter vector with the inputs ``u`` inserted, other entries constant."""
    pos = {int(i): j for j, i in enumerate(idx)}
    pv = np.asarray(orbit.p_values, dtype=float)
    entries = [u[pos[i]] if i in pos else ca.SX(float(pv[i])) for i in range(pv.size)]
    return ca.vertcat(*entries) if entries else ca.SX(0, 1)


def export_functions(orbit: Any, inputs: Sequence[str] | str | None = None, *,
                     name: str | None = None,
                     structure: str = "auto") -> dict[str, ca.Function]:
    """The CasADi Functions that :func:`export_c` generates, without writing anything.

    Parameters
    ----------
    orbit : PeriodicOrbit
        Converged orbit solved with ``rk8`` or ``rk4`` (its integrator and step count are used).
    inputs : sequence of str, optional
        Parameter names that become the inputs u; the other parameters are fixed at
        ``orbit.p_values``. ``None``: no inputs (u has length 0).
    name : str, optional
        C prefix of the Functions (default: the system name).
    structure : {"auto", "inline", "step", "rhs"}
        Code structure of the segment Functions (module docstring).

    Returns
    -------
    dict
        ``{"rhs", "jac_x", "jac_u", "flow", "flow_sens"}`` -> Function named ``<name>_<key>``,
        with named, dense inputs and outputs: ``rhs(t, x, u) -> xdot``, ``jac_x(t, x, u) ->
        dfdx``, ``jac_u(t, x, u) -> dfdu``, ``flow(x0, t0, h, u) -> xf``,
        ``flow_sens(x0, t0, h, u) -> xf, dxf_dx0, dxf_du``.
    """
    orbit = check_orbit(orbit)
    s = resolve_settings(orbit, inputs, None, None, None, None, 1, name, structure=structure)
    return build_functions(orbit, s.input_indices, s.name, choose_structure(orbit, structure))


def build_functions(orbit: Any, idx: Sequence[int], name: str,
                    structure: str) -> dict[str, ca.Function]:
    """The Functions of :func:`export_functions` for checked settings.

    Parameters
    ----------
    orbit : PeriodicOrbit or object
        Anything with the ``system``, ``integrator``, ``steps_per_segment`` and ``p_values``
        of an orbit (the export of a schedule passes its trajectory's).
    idx : sequence of int
        Indices of the parameters that become the inputs u; the others are baked in at
        ``orbit.p_values``.
    name : str
        C prefix of the Functions (a C identifier).
    structure : str
        ``"inline"``, ``"step"`` or ``"rhs"`` (not ``"auto"``: see :func:`choose_structure`).

    Returns
    -------
    dict
        :data:`FUNCTION_KEYS` -> Function named ``<name>_<key>``.
    """
    system = orbit.system
    n, m = system.n_x, len(idx)
    method, steps = orbit.integrator, int(orbit.steps_per_segment)
    t, x, u = ca.SX.sym("t"), ca.SX.sym("x", n), ca.SX.sym("u", m)
    xdot = system.f(t, x, _full_params(orbit, idx, u))
    txu = ["t", "x", "u"]
    out = {
        "rhs": ca.Function(f"{name}_rhs", [t, x, u], [ca.densify(xdot)], txu, ["xdot"]),
        "jac_x": ca.Function(f"{name}_jac_x", [t, x, u], [ca.densify(ca.jacobian(xdot, x))],
                             txu, ["dfdx"]),
        "jac_u": ca.Function(f"{name}_jac_u", [t, x, u], [ca.densify(ca.jacobian(xdot, u))],
                             txu, ["dfdu"]),
    }
    names_in = ["x0", "t0", "h", "u"]
    if structure == "inline":
        x0, t0, h, us = ca.SX.sym("x0", n), ca.SX.sym("t0"), ca.SX.sym("h"), ca.SX.sym("u", m)
        xf = segment_map(system, method, steps).flow(x0, t0, h, _full_params(orbit, idx, us))
    else:
        # One RK step as a Function, repeated by a mapaccum: the generated code loops over the
        # steps, so its size does not grow with steps_per_segment.
        xs, ts, hs = ca.SX.sym("x", n), ca.SX.sym("t"), ca.SX.sym("h")
        uss = ca.SX.sym("u", m)
        if structure == "step":
            full_step = explicit_rk_step(system, method)
            xn = full_step(xs, ts, hs, _full_params(orbit, idx, uss))
        else:
            xs, ts, hs, uss = ca.MX.sym("x", n), ca.MX.sym("t"), ca.MX.sym("h"), ca.MX.sym("u", m)
            xn = rk_step_expr(out["rhs"], method, xs, ts, hs, uss)
        step = ca.Function(f"{name}_rk_step", [xs, ts, hs, uss], [xn], ["x", "t", "h", "u"],
                           ["xn"])
        steps_fn = step.mapaccum(f"{name}_rk_steps", steps)
        x0, t0, h, us = ca.MX.sym("x0", n), ca.MX.sym("t0"), ca.MX.sym("h"), ca.MX.sym("u", m)
        dt = h / steps
        tk = t0 + ca.DM(np.arange(steps, dtype=float)).T * dt
        xf = steps_fn(x0, tk, ca.repmat(dt, 1, steps), ca.repmat(us, 1, steps))[:, -1]
    z = ca.vertcat(x0, us)
    jac = ca.jacobian(xf, z)
    out["flow"] = ca.Function(f"{name}_flow", [x0, t0, h, us], [ca.densify(xf)], names_in,
                              ["xf"])
    out["flow_sens"] = ca.Function(
        f"{name}_flow_sens", [x0, t0, h, us],
        [ca.densify(xf), ca.densify(jac[:, :n]), ca.densify(jac[:, n:])],
        names_in, ["xf", "dxf_dx0", "dxf_du"],
    )
    return out


