"""Export of a finite-horizon schedule (a manoeuvre) and its time-varying gains as C.

:func:`export_schedule` writes ``<name>_schedule.c`` / ``<name>_schedule.h``: per step j of the
schedule its start time and length (the clock of the exported segment map ``<name>_flow``),
the reference state x*_j, the scheduled parameter values (e.g. frequency, amplitude,
elevator) and the reference feedback inputs u*_j, the gains K_j, the input limits and

    int <name>_schedule_step(int j, const double *x, double *u, double *p_sched);

which fills u = clip(u*_j − K_j (x − x*_j)) and the scheduled values, so that a program built
on the package of :func:`~orni_casadi.export.export_c` (the flow exported with the scheduled
parameters and the feedback inputs among its inputs) can fly the manoeuvre step by step. The
tables are plain ``static const double`` arrays; no CasADi code is involved.

:func:`export_tracking_c` writes the whole flyable package: the C export of the target orbit
(:func:`~orni_casadi.export.export_c`: dynamics, segment map, periodic controller, its
example) plus the schedule of a tracked trajectory (:func:`export_schedule`), the
CasADi-generated segment map ``<name>_schedule_flow`` on the trajectory's own clock (e.g. the
forcing phase of a :class:`~orni_casadi.optim.HorizonOCP` with a free frequency) and
``schedule_example.c``: from x*_0 + perturbation (and optional state impulses, e.g. a gust)
the trajectory flown with u = clip(u*_j − K_j (x − x*_j)) and the scheduled parameters, then
the hand-over to the orbit's periodic controller for a number of periods. It prints one JSON
object with the final state, the same numbers as
:func:`~orni_casadi.control.simulate_tracking` followed by
:func:`~orni_casadi.control.simulate_periodic_feedback` in Python.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from string import Template
from typing import Any

import numpy as np

from ..control.tvlqr import TrajectoryLinearization
from ..errors import InputError
from ..io import write_text_atomic
from ..system import PeriodicSystem
from .functions import (
    C_IDENTIFIER,
    EXPORTABLE_INTEGRATORS,
    MAX_ERROR,
    build_functions,
    check_orbit,
    choose_structure,
    resolve_settings,
)
from .package import ExportResult, PackageExtension, c_array, write_package

__all__ = ["export_schedule", "export_tracking_c"]


def export_schedule(out_dir: str | os.PathLike, *, name: str, t_starts: Sequence[float],
                    h: Sequence[float], x_ref: np.ndarray, u_ref: np.ndarray,
                    gains: np.ndarray, input_names: Sequence[str],
                    scheduled: np.ndarray | None = None,
                    scheduled_names: Sequence[str] = (),
                    u_lower: Sequence[float] | None = None,
                    u_upper: Sequence[float] | None = None) -> list[Path]:
    """Write the schedule tables and the step function as C source and header.

    Parameters
    ----------
    out_dir : str or PathLike
        Folder (created if missing; the two files are replaced).
    name : str
        C identifier prefix.
    t_starts : array (N,)
        Start time of each step (the exported flow's time) [s].
    h : array (N,)
        Length of each step [s].
    x_ref : array (N + 1, n)
        Reference states at the step boundaries.
    u_ref : array (N, m)
        Reference feedback inputs per step.
    gains : array (N, m, n)
        Time-varying gains K_j.
    input_names : sequence of str
        Names of the m feedback inputs.
    scheduled : array (N, k), optional
        Scheduled parameter values per step (open-loop part of the manoeuvre).
    scheduled_names : sequence of str
        Their names (k).
    u_lower, u_upper : array (m,), optional
        Input limits (default unbounded).

    Returns
    -------
    list of Path
        The header and the source file.
    """
    if not C_IDENTIFIER.match(name or ""):
        raise InputError(f"name: expected a C identifier, got {name!r}")
    ts = np.asarray(t_starts, dtype=float).ravel()
    hs = np.broadcast_to(np.asarray(h, dtype=float), ts.shape).copy()
    N = ts.size
    K = np.asarray(gains, dtype=float)
    if K.ndim != 3 or K.shape[0] != N:
        raise InputError(f"gains: expected shape ({N}, m, n), got {K.shape}")
    m, n = K.shape[1:]
    xr = np.asarray(x_ref, dtype=float)
    ur = np.asarray(u_ref, dtype=float)
    if xr.shape != (N + 1, n) or ur.shape != (N, m):
        raise InputError(f"x_ref/u_ref: expected ({N + 1}, {n}) and ({N}, {m}), got "
                         f"{xr.shape}, {ur.shape}")
    if len(input_names) != m:
        raise InputError(f"input_names: expected {m} names, got {list(input_names)}")
    sc = np.zeros((N, 0)) if scheduled is None else np.asarray(scheduled, dtype=float)
    if sc.ndim != 2 or sc.shape[0] != N or sc.shape[1] != len(scheduled_names):
        raise InputError(f"scheduled: expected shape ({N}, {len(scheduled_names)}), got "
                         f"{sc.shape}")
    lo = np.full(m, -np.inf) if u_lower is None else np.asarray(u_lower, dtype=float)
    hi = np.full(m, np.inf) if u_upper is None else np.asarray(u_upper, dtype=float)
    if lo.shape != (m,) or hi.shape != (m,) or np.any(lo > hi):
        raise InputError(f"u_lower/u_upper: expected {m} values each with lower <= upper")
    k = sc.shape[1]
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    up = name.upper()
    header = f"""/* {name}_schedule.h: a finite-horizon schedule and its time-varying LQR gains.
 * Steps: {N}; states n = {n}; feedback inputs m = {m} ({", ".join(input_names)});
 * scheduled parameters k = {k} ({", ".join(scheduled_names) or "none"}).
 * {name}_schedule_step(j, x, u, p_sched): u = clip(u*_j - K_j (x - x*_j)), p_sched = the
 * scheduled values of step j, held over [t_start[j], t_start[j] + h[j]]. Returns 0, or -1 for
 * j outside [0, {N}). */
#ifndef {up}_SCHEDULE_H
#define {up}_SCHEDULE_H
#define {up}_SCHEDULE_STEPS {N}
#define {up}_SCHEDULE_NX {n}
#define {up}_SCHEDULE_NU {m}
#define {up}_SCHEDULE_NP {k}
extern const double {name}_schedule_t_start[{N}];
extern const double {name}_schedule_h[{N}];
extern const double {name}_schedule_x_ref[{(N + 1) * n}];
int {name}_schedule_step(int j, const double *x, double *u, double *p_sched);
#endif
"""
    source = f"""/* {name}_schedule.c: tables written by orni_casadi.export.export_schedule. */
#include <math.h>
#include "{name}_schedule.h"

const double {name}_schedule_t_start[{N}] = {{
{c_array(ts)}
}};
const double {name}_schedule_h[{N}] = {{
{c_array(hs)}
}};
const double {name}_schedule_x_ref[{(N + 1) * n}] = {{
{c_array(xr)}
}};
static const double u_ref[{max(N * m, 1)}] = {{
{c_array(ur)}
}};
static const double gains[{max(N * m * n, 1)}] = {{
{c_array(K)}
}};
static const double p_sched[{max(N * k, 1)}] = {{
{c_array(sc)}
}};
static const double u_lo[{max(m, 1)}] = {{
{c_array(lo)}
}};
static const double u_hi[{max(m, 1)}] = {{
{c_array(hi)}
}};

int {name}_schedule_step(int j, const double *x, double *u, double *p) {{
  int i, c;
  if (j < 0 || j >= {N}) return -1;
  for (i = 0; i < {m}; ++i) {{
    double v = u_ref[j * {m} + i];
    for (c = 0; c < {n}; ++c)
      v -= gains[(j * {m} + i) * {n} + c] * (x[c] - {name}_schedule_x_ref[j * {n} + c]);
    u[i] = v < u_lo[i] ? u_lo[i] : (v > u_hi[i] ? u_hi[i] : v);
  }}
  for (i = 0; i < {k}; ++i) p[i] = p_sched[j * {k} + i];
  return 0;
}}
"""
    paths = [out / f"{name}_schedule.h", out / f"{name}_schedule.c"]
    write_text_atomic(paths[0], header)
    write_text_atomic(paths[1], source)
    return paths


# ------------------------------------------------------------------ the flyable package
@dataclass(frozen=True)
class _FlowSource:
    """What :func:`~orni_casadi.export.functions.build_functions` reads of an orbit: the
    system integrated, its fixed-step integrator and the parameter values baked into the
    generated code."""

    system: PeriodicSystem
    integrator: str
    steps_per_segment: int
    p_values: np.ndarray


SCHEDULE_EXAMPLE_C = Template("""\
/* schedule_example.c -- the tracked trajectory of "$system", then the hand-over.
 *
 * Generated by orni_casadi.export.export_tracking_c; do not edit.
 *
 * Starts at x*_0 + perturbation on the schedule (${name}_schedule.h), then for each of its
 * $steps steps j: adds the state impulses of step j (below), checks |x - x*_j| <= $max_error,
 * takes u = clip(u*_j - K_j (x - x*_j)) and the scheduled parameters from
 * ${name}_schedule_step and integrates one step with ${name}_schedule_flow over
 * [t_start[j], t_start[j] + h[j]] (the schedule's clock). From the trajectory's end state it
 * then flies $handover_periods periods of the orbit with ${name}_controller_step and
 * ${name}_flow from t_0, as example.c does. Python: orni_casadi.control.simulate_tracking,
 * then orni_casadi.control.simulate_periodic_feedback.
 *
 * Prints one JSON object: {"final_state": [...], "schedule_final_state": [...],
 * "schedule_steps": S1, "handover_periods": P, "handover_steps": S2, "diverged": 0|1}
 * (nulls for the states after a divergence; S1, S2 the steps integrated).
 *
 * Inputs u of ${name}_schedule_flow (parameters), in order: $flow_doc
 * State impulses (step, state index, increment): $impulse_doc
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>

#include "$name.h"
#include "${name}_controller.h"
#include "${name}_schedule.h"

#define STEPS ${NAME}_SCHEDULE_STEPS
#define HANDOVER_PERIODS $handover_periods
#define MAX_ERROR $max_error
#define NV $nv
#define N_IMPULSES $n_impulses

static const double perturbation[${NAME}_NX] = {
$perturbation
};
/* v[i] = u[v_index[i]] (feedback input) if v_scheduled[i] == 0, else the scheduled value
 * p_sched[v_index[i]]. */
static const int v_scheduled[NV] = {$v_scheduled};
static const int v_index[NV] = {$v_index};
static const long impulse_step[$n_imp1] = {$impulse_step};
static const int impulse_state[$n_imp1] = {$impulse_state};
static const double impulse_value[$n_imp1] = {
$impulse_value
};

typedef int (*flow_fn)(const casadi_real **, casadi_real **, casadi_int *, casadi_real *, int);

/* One segment of a flow: xf = F(x, t0, h, v). */
static int step(flow_fn f, int mem, double *x, double t0, double h, const double *v,
                const casadi_real **arg, casadi_real **res, casadi_int *iw, casadi_real *w) {
  double xf[${NAME}_NX];
  int i;
  arg[0] = x;
  arg[1] = &t0;
  arg[2] = &h;
  arg[3] = v;
  res[0] = xf;
  if (f(arg, res, iw, w, mem)) return 1;
  for (i = 0; i < ${NAME}_NX; ++i) x[i] = xf[i];
  return 0;
}

static int off_track(const double *x, const double *ref) {
  double err2 = 0.0;
  int i;
  for (i = 0; i < ${NAME}_NX; ++i) {
    double d = x[i] - ref[i];
    if (!isfinite(x[i])) return 1;
    err2 += d * d;
  }
  return sqrt(err2) > MAX_ERROR;
}

static void print_state(const double *x, int valid) {
  int i;
  printf("[");
  for (i = 0; i < ${NAME}_NX; ++i) {
    if (i) printf(", ");
    if (valid) printf("%.17g", x[i]); else printf("null");
  }
  printf("]");
}

int main(void) {
  casadi_int a1, r1, i1, w1, a2, r2, i2, w2, n_arg, n_res, n_iw, n_w;
  const casadi_real **arg;
  casadi_real **res, *w;
  casadi_int *iw;
  double x[${NAME}_NX], x_mid[${NAME}_NX], u[$n_u], p_sched[$n_p1], v[NV];
  double h = ${NAME}_H;
  long j, done1 = STEPS, done2 = 0, steps2 = (long)HANDOVER_PERIODS * ${NAME}_N;
  int i, k, mem1, mem2, failed = 0, failed1 = 0;

  if (${name}_schedule_flow_work(&a1, &r1, &i1, &w1)) return 2;
  if (${name}_flow_work(&a2, &r2, &i2, &w2)) return 2;
  n_arg = a1 > a2 ? a1 : a2;
  n_res = r1 > r2 ? r1 : r2;
  n_iw = i1 > i2 ? i1 : i2;
  n_w = w1 > w2 ? w1 : w2;
  arg = (const casadi_real **)malloc(sizeof(*arg) * (size_t)(n_arg > 0 ? n_arg : 1));
  res = (casadi_real **)malloc(sizeof(*res) * (size_t)(n_res > 0 ? n_res : 1));
  iw = (casadi_int *)malloc(sizeof(*iw) * (size_t)(n_iw > 0 ? n_iw : 1));
  w = (casadi_real *)malloc(sizeof(*w) * (size_t)(n_w > 0 ? n_w : 1));
  if (!arg || !res || !iw || !w) return 2;
  mem1 = ${name}_schedule_flow_checkout();
  mem2 = ${name}_flow_checkout();

  for (i = 0; i < ${NAME}_NX; ++i) x[i] = ${name}_schedule_x_ref[i] + perturbation[i];
  for (i = 0; i < $n_u; ++i) u[i] = 0.0;
  for (i = 0; i < $n_p1; ++i) p_sched[i] = 0.0;
  for (j = 0; j <= STEPS; ++j) {
    if (j < STEPS)
      for (k = 0; k < N_IMPULSES; ++k)
        if (impulse_step[k] == j) x[impulse_state[k]] += impulse_value[k];
    if (off_track(x, ${name}_schedule_x_ref + j * ${NAME}_NX)) {
      failed = failed1 = 1;
      done1 = j;
      break;
    }
    if (j == STEPS) break;
    ${name}_schedule_step((int)j, x, u, p_sched);
    for (i = 0; i < NV; ++i) v[i] = v_scheduled[i] ? p_sched[v_index[i]] : u[v_index[i]];
    if (step(${name}_schedule_flow, mem1, x, ${name}_schedule_t_start[j],
             ${name}_schedule_h[j], v, arg, res, iw, w)) return 3;
  }
  for (i = 0; i < ${NAME}_NX; ++i) x_mid[i] = x[i];
  if (!failed1) {
    done2 = steps2;
    for (j = 0; j <= steps2; ++j) {
      k = (int)(j % ${NAME}_N);
      if (off_track(x, ${name}_x_trim + k * ${NAME}_NX)) {
        failed = 1;
        done2 = j;
        break;
      }
      if (j == steps2) break;
      ${name}_controller_step(k, x, u);
      if (step(${name}_flow, mem2, x, ${NAME}_T0 + h * (double)j, h, u, arg, res, iw, w))
        return 3;
    }
  }
  ${name}_schedule_flow_release(mem1);
  ${name}_flow_release(mem2);

  printf("{\\"final_state\\": ");
  print_state(x, !failed);
  printf(", \\"schedule_final_state\\": ");
  print_state(x_mid, !failed1);
  printf(", \\"schedule_steps\\": %ld, \\"handover_periods\\": %d, \\"handover_steps\\": %ld, "
         "\\"diverged\\": %d}\\n", done1, HANDOVER_PERIODS, done2, failed);
  free((void *)arg);
  free(res);
  free(iw);
  free(w);
  return 0;
}
""")


def _int_list(values: Sequence[int]) -> str:
    return ", ".join(str(int(v)) for v in values) or "0"


def export_tracking_c(orbit: Any, out_dir: str | os.PathLike, *,
                      trajectory: TrajectoryLinearization, gains: np.ndarray,
                      handover_gains: np.ndarray | None = None,
                      u_lower: Sequence[float] | None = None,
                      u_upper: Sequence[float] | None = None,
                      perturbation: Sequence[float] | None = None,
                      impulses: Sequence[tuple[int, int, float]] = (),
                      handover_periods: int = 10, periods: int = 10,
                      scheduled: Sequence[str] | None = None, name: str | None = None,
                      input_units: Sequence[str] | None = None, time_unit: str | None = None,
                      structure: str = "auto") -> ExportResult:
    """Write a C package whose ``schedule_example`` flies a tracked trajectory, then hands
    over to the periodic controller of ``orbit`` (module docstring).

    Parameters
    ----------
    orbit : Orbit
        The orbit the trajectory ends on (exported as by :func:`~orni_casadi.export.export_c`
        with ``inputs=trajectory.input_names`` and ``gains=handover_gains``).
    out_dir : path
        Directory to create (an empty directory or a previous export is replaced).
    trajectory : TrajectoryLinearization
        The trajectory (:func:`~orni_casadi.control.linearize_trajectory`, e.g.
        ``HorizonResult.linearize``): its system, fixed-step integrator, step times and
        parameters are those of ``<name>_schedule_flow``; its inputs are the feedback inputs.
    gains : array (N, m, n)
        The time-varying gains K_j along it (:func:`~orni_casadi.control.tvlqr`).
    handover_gains : array (N_orbit, m, n), optional
        The orbit's periodic gains (None: the hand-over runs open loop at the trim inputs).
    u_lower, u_upper : array (m,), optional
        Absolute limits of the feedback inputs, on the trajectory and after it.
    perturbation : array (n,), optional
        Start offset from the trajectory's first state x*_0 (and of ``example.c`` from the
        orbit's first node); default :func:`~orni_casadi.export.default_perturbation`.
    impulses : sequence of (step, state index, increment)
        Increments added to the state at trajectory steps before the control law (a gust).
    handover_periods : int
        Orbit periods flown after the trajectory (0: none).
    periods : int
        Periods of the orbit's own closed-loop ``example``.
    scheduled : sequence of str, optional
        Parameters (other than the inputs) scheduled per step; default the ones whose value
        changes along the trajectory. The others must be constant and are baked in.
    name : str, optional
        C prefix (default: the orbit's system name).
    input_units : sequence of str, optional
        Units of the feedback inputs (header and manifest).
    time_unit : str, optional
        Unit of the orbit's time (header and manifest).
    structure : {"auto", "inline", "step", "rhs"}
        Code structure of the segment Functions.

    Returns
    -------
    ExportResult
        Built with :func:`~orni_casadi.export.build_export`, the package has the executable
        ``schedule_example`` next to ``example``.
    """
    if not isinstance(trajectory, TrajectoryLinearization):
        raise InputError(f"trajectory: expected a TrajectoryLinearization, got "
                         f"{type(trajectory).__name__}")
    lin = trajectory
    if lin.integrator not in EXPORTABLE_INTEGRATORS:
        raise InputError(f"trajectory: integrator {lin.integrator!r} cannot be exported; "
                         f"expected one of {EXPORTABLE_INTEGRATORS}")
    orbit = check_orbit(orbit)
    inputs = list(lin.input_names)
    missing = [u for u in inputs if u not in orbit.system.param_names]
    if missing:
        raise InputError(f"trajectory: inputs {missing} are not parameters of the orbit's "
                         f"system {list(orbit.system.param_names)}")
    if lin.system.n_x != orbit.system.n_x:
        raise InputError(f"trajectory: {lin.system.n_x} states, the orbit has "
                         f"{orbit.system.n_x}")
    if isinstance(handover_periods, bool) or int(handover_periods) != handover_periods \
            or handover_periods < 0:
        raise InputError(f"handover_periods: expected a non-negative integer, got "
                         f"{handover_periods!r}")
    s = resolve_settings(orbit, inputs, handover_gains, u_lower, u_upper, perturbation,
                         periods, name, input_units, structure, time_unit)
    N, n, m = lin.B.shape
    K = np.asarray(gains, dtype=float)
    if K.shape != (N, m, n) or not np.all(np.isfinite(K)):
        raise InputError(f"gains: expected finite gains of shape ({N}, {m}, {n}), got "
                         f"{K.shape}")
    names = list(lin.system.param_names)
    P = np.asarray(lin.params, dtype=float)
    if scheduled is None:
        scheduled = [nm for i, nm in enumerate(names)
                     if nm not in inputs and np.any(P[:, i] != P[0, i])]
    scheduled = list(scheduled)
    bad = [nm for nm in scheduled if nm not in names or nm in inputs]
    if bad or len(set(scheduled)) != len(scheduled):
        raise InputError(f"scheduled: {bad or scheduled} are not distinct parameters of "
                         f"{names} other than the inputs {inputs}")
    for i, nm in enumerate(names):
        if nm not in scheduled and nm not in inputs and np.any(P[:, i] != P[0, i]):
            raise InputError(f"scheduled: parameter {nm!r} changes along the trajectory; "
                             "schedule it")
    imp = []
    for item in impulses:
        try:
            j, c, dv = item
        except (TypeError, ValueError) as exc:
            raise InputError(f"impulses: expected (step, state index, increment), got "
                             f"{item!r}") from exc
        if int(j) != j or int(c) != c or not 0 <= c < n or not np.isfinite(dv):
            raise InputError(f"impulses: bad entry {item!r} (step, state index in [0, {n}), "
                             "finite increment)")
        imp.append((int(j), int(c), float(dv)))
    # Inputs of the schedule flow: scheduled and feedback parameters, in the system's order.
    v_idx = sorted(names.index(nm) for nm in (*scheduled, *inputs))
    v_names = [names[i] for i in v_idx]
    v_sched = [int(nm in scheduled) for nm in v_names]
    v_pos = [scheduled.index(nm) if nm in scheduled else inputs.index(nm) for nm in v_names]
    fixed = {nm: float(P[0, i]) for i, nm in enumerate(names) if i not in v_idx}
    src = _FlowSource(system=lin.system, integrator=lin.integrator,
                      steps_per_segment=int(lin.steps), p_values=P[0].copy())
    nm_c = s.name
    h = np.full(N, float(lin.h))

    def extension(_chosen: str) -> PackageExtension:
        chosen = choose_structure(src, s.structure)
        flow = build_functions(src, v_idx, f"{nm_c}_schedule", chosen)["flow"]
        doc = {"key": "schedule_flow",
               "doc": f"segment map of the schedule ({lin.system.name}, {lin.integrator} x "
                      f"{int(lin.steps)} steps), xf = x(t0 + h)",
               "in": [("x0", "NX", "state at the step start", ""),
                      ("t0", "1", "step start on the schedule's clock", ""),
                      ("h", "1", "step length on the schedule's clock", ""),
                      ("u", str(len(v_idx)), "parameters " + ", ".join(v_names), "")],
               "out": [("xf", "NX", "state at t0 + h", "")]}

        def write(folder: Path) -> list[str]:
            export_schedule(folder, name=nm_c, t_starts=lin.t_starts, h=h, x_ref=lin.x_ref,
                            u_ref=lin.u_ref, gains=K, input_names=inputs,
                            scheduled=P[:, [names.index(c) for c in scheduled]],
                            scheduled_names=scheduled, u_lower=s.u_lower, u_upper=s.u_upper)
            text = SCHEDULE_EXAMPLE_C.substitute(
                name=nm_c, NAME=nm_c.upper(), system=lin.system.name, steps=N,
                max_error=repr(MAX_ERROR), handover_periods=int(handover_periods),
                nv=len(v_idx), n_impulses=len(imp), n_imp1=max(1, len(imp)),
                perturbation=c_array(s.perturbation), n_u=max(1, m),
                n_p1=max(1, len(scheduled)), v_scheduled=_int_list(v_sched),
                v_index=_int_list(v_pos), impulse_step=_int_list([i[0] for i in imp]),
                impulse_state=_int_list([i[1] for i in imp]),
                impulse_value=c_array([i[2] for i in imp]),
                flow_doc=", ".join(v_names),
                impulse_doc="; ".join(f"({a}, {b}, {c!r})" for a, b, c in imp) or "none")
            (folder / "schedule_example.c").write_text(text)
            return [f"{nm_c}_schedule.c", f"{nm_c}_schedule.h", "schedule_example.c"]

        manifest = {"schedule": {
            "steps": N, "system": lin.system.name, "integrator": lin.integrator,
            "steps_per_segment": int(lin.steps), "inputs": inputs, "scheduled": scheduled,
            "flow_inputs": v_names, "fixed_parameters": fixed,
            "handover_periods": int(handover_periods),
            "perturbation": s.perturbation.tolist(),
            "x_start": (lin.x_ref[0] + s.perturbation).tolist(),
            "impulses": [list(i) for i in imp], "max_error": MAX_ERROR,
            "law": "u = clip(u_ref[j] - K[j] (x - x_ref[j]), u_lower, u_upper)",
            "program": "schedule_example", "structure": chosen}}
        return PackageExtension(functions={"schedule_flow": flow}, docs=[doc], write=write,
                                sources=[f"{nm_c}_schedule.c"],
                                programs={"schedule_example": "schedule_example.c"},
                                manifest=manifest)

    return write_package(orbit, out_dir, s, extension)
