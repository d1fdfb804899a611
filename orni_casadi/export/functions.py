"""Export, step 1: check the orbit and the export settings, build the CasADi Functions.

The Functions of (t, x, u) that the C package contains (see :mod:`orni_casadi.export`): the
right-hand side, its Jacobians and the orbit's one-segment map with its sensitivities, in one
of the code structures ``"inline"``, ``"step"`` or ``"rhs"``.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass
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
_FUNCTIONS = ("rhs", "jac_x", "jac_u", "flow", "flow_sens")
_CODEGEN_OPTS = {"with_header": True, "casadi_real": "double", "casadi_int": "long long int"}
_NAME_RE = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")


# --------------------------------------------------------------------------------- settings
@dataclass(frozen=True)
class _Settings:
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


def _check_orbit(orbit: Any) -> PeriodicOrbit:
    """The orbit to export: any converged orbit, a collocation one through its shooting view."""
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


def _resolve(orbit: Any, inputs: Sequence[str] | str | None, gains: Any, u_lower: Any,
             u_upper: Any, perturbation: Any, periods: Any, name: str | None,
             input_units: Sequence[str] | None = None, structure: str = "auto",
             time_unit: str | None = None) -> _Settings:
    """Validate the export arguments (shared by :func:`export_c` and the expected output)."""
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
        if not _NAME_RE.match(name):
            name = f"m_{name}"
    elif not isinstance(name, str) or not _NAME_RE.match(name):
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
    return _Settings(
        name=name, input_names=tuple(inputs), input_indices=tuple(idx), input_units=units,
        u_trim=u_trim, gains=k, gains_given=gains is not None, u_lower=lo, u_upper=hi,
        perturbation=dx, perturbation_given=perturbation is not None, periods=int(periods),
        structure=structure, time_unit=time_unit or "",
    )


# ---------------------------------------------------------------------------- the Functions
def _choose_structure(orbit: Any, structure: str) -> str:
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
    orbit = _check_orbit(orbit)
    s = _resolve(orbit, inputs, None, None, None, None, 1, name, structure=structure)
    return _build_functions(orbit, s.input_indices, s.name, _choose_structure(orbit, structure))


def _build_functions(orbit: Any, idx: Sequence[int], name: str,
                     structure: str) -> dict[str, ca.Function]:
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


