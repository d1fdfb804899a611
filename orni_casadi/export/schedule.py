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
"""

from __future__ import annotations

import os
import re
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..io import write_text_atomic
from .package import _c_array

__all__ = ["export_schedule"]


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
    if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", name or ""):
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
{_c_array(ts)}
}};
const double {name}_schedule_h[{N}] = {{
{_c_array(hs)}
}};
const double {name}_schedule_x_ref[{(N + 1) * n}] = {{
{_c_array(xr)}
}};
static const double u_ref[{max(N * m, 1)}] = {{
{_c_array(ur)}
}};
static const double gains[{max(N * m * n, 1)}] = {{
{_c_array(K)}
}};
static const double p_sched[{max(N * k, 1)}] = {{
{_c_array(sc)}
}};
static const double u_lo[{max(m, 1)}] = {{
{_c_array(lo)}
}};
static const double u_hi[{max(m, 1)}] = {{
{_c_array(hi)}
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
