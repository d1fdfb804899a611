"""Segment maps with exact sensitivities: x(t0 + h) = Φ(x0, t0, h, p) and its AD derivatives.

Every integrator is written in the same normalised time τ ∈ [0, 1], t = t0 + τ h, so that the
segment start ``t0`` and length ``h`` are ordinary inputs: the derivative with respect to the
period of an autonomous orbit is then an AD derivative like any other.

Methods
-------
``"rk8"`` (default)
    Fixed-step explicit Runge–Kutta of order 8 (Dormand–Prince 8(5,3) tableau, the one behind
    scipy's DOP853), written out in SX: code-generation friendly, sensitivities exact for the
    discrete scheme. Weakness: fixed step, so accuracy is the user's choice of
    ``steps_per_segment``; stiff systems need many steps.
``"rk4"``
    Classical fixed-step RK4 in SX.
``"rk"``, ``"collocation"``
    CasADi's integrator plugins of the same names (fixed grid, ``steps_per_segment`` elements).
``"cvodes"``
    SUNDIALS CVODES (variable step, BDF). CasADi 3.8.2 is reported to return wrong joint
    *parameter* Jacobians for three or more parameter directions (casadi issue #4383); here the
    parameters, ``t0`` and ``h`` are appended to the state with zero derivative, so that every
    sensitivity is a *state* sensitivity. The tests check the parameter sensitivities of every
    method against finite differences.
"""

from __future__ import annotations

import atexit
import functools
import os
import shutil
import tempfile
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import casadi as ca
import numpy as np

from .errors import InputError
from .system import PeriodicSystem

__all__ = ["INTEGRATORS", "SegmentMap", "compiler_available", "explicit_rk_step", "jit_compile",
           "rk_step_expr", "rk_tableau", "segment_map", "simulate"]

INTEGRATORS = ("rk8", "rk4", "rk", "collocation", "cvodes")
DEFAULT_STEPS = {"rk8": 8, "rk4": 40, "rk": 40, "collocation": 10, "cvodes": 1}


def rk_tableau(method: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Butcher tableau (A, b, c) of ``"rk4"`` or ``"rk8"``."""
    if method == "rk4":
        a = np.array([[0, 0, 0, 0], [0.5, 0, 0, 0], [0, 0.5, 0, 0], [0, 0, 1, 0]], dtype=float)
        return a, np.array([1, 2, 2, 1]) / 6.0, np.array([0, 0.5, 0.5, 1.0])
    # The 12-stage, 8th-order part of Dormand & Prince's DOP853 (Hairer, Nørsett & Wanner),
    # taken from scipy's DOP853 implementation (a module scipy has kept since 1.4).
    try:
        from scipy.integrate._ivp import dop853_coefficients as dop
    except ImportError as exc:  # pragma: no cover - depends on the scipy build
        raise InputError("integrator 'rk8': this scipy has no DOP853 coefficients; use 'rk4'"
                         ) from exc

    s = dop.N_STAGES
    return np.asarray(dop.A[:s, :s]), np.asarray(dop.B), np.asarray(dop.C[:s])


def rk_step_expr(rhs: ca.Function, method: str, x, t, h, p):
    """One explicit RK step x + h Σ b_i k_i, k_i = rhs(t + c_i h, x + h Σ a_ij k_j, p), as an
    SX or MX expression of calls to ``rhs`` (whichever type the arguments are)."""
    a, b, c = rk_tableau(method)
    k = []
    for i in range(len(b)):
        xi = x
        for j in range(i):
            if a[i, j] != 0.0:
                xi = xi + h * a[i, j] * k[j]
        k.append(rhs(t + c[i] * h, xi, p))
    return x + h * sum(float(bi) * ki for bi, ki in zip(b, k, strict=True) if bi != 0.0)


def explicit_rk_step(system: PeriodicSystem, method: str) -> ca.Function:
    """One RK step of length h from (x, t): an SX Function ``step(x, t, h, p) -> xn``."""
    x = ca.SX.sym("x", system.n_x)
    t = ca.SX.sym("t")
    h = ca.SX.sym("h")
    p = ca.SX.sym("p", system.n_p)
    xn = rk_step_expr(system.f, method, x, t, h, p)
    return ca.Function(f"{system.name}_{method}_step", [x, t, h, p], [xn],
                       ["x", "t", "h", "p"], ["xn"])


@dataclass(eq=False)
class SegmentMap:
    """The flow over one segment, ``flow(x0, t0, h, p) -> xf``, with AD sensitivities.

    Built once per (system, method, steps) and cached on the system (see :func:`segment_map`).
    All Functions have named inputs ``x0, t0, h, p``.
    """

    system: PeriodicSystem
    method: str
    steps: int
    compiled: str = ""

    def _finish(self, fun: ca.Function) -> ca.Function:
        """Compile an SX Function to machine code through CasADi's JIT (``compiled="inline"``)."""
        if self.compiled != "inline":
            return fun
        return jit_compile(fun)

    @cached_property
    def _compiled_rhs(self) -> ca.Function:
        """``fj(t, x, p) -> f, df/dx, df/dt`` compiled once (``compiled="rhs"``)."""
        s = self.system
        t = s.time_symbol
        fun = ca.Function(f"{s.name}_fj", [t, s.x, s.p],
                          [s.ode, ca.jacobian(s.ode, s.x), ca.jacobian(s.ode, t)],
                          ["t", "x", "p"], ["f", "dfdx", "dfdt"])
        return jit_compile(fun)

    def _variational_rk(self, with_sens: bool) -> ca.Function:
        """The RK segment map as an MX graph of calls to the compiled right-hand side.

        The sensitivities propagate the same Runge–Kutta stages through the variational
        equations (forward differentiation of the discrete scheme, by hand): they equal the AD
        derivatives of the inline scheme to rounding.
        """
        s = self.system
        a, b, c = rk_tableau(self.method)
        n, m = s.n_x, self.steps
        fj = self._compiled_rhs
        x0, t0, h, p = (ca.MX.sym("x0", n), ca.MX.sym("t0"), ca.MX.sym("h"),
                        ca.MX.sym("p", s.n_p))
        dt = h / m
        e_h = ca.DM.zeros(1, n + 1)
        e_h[n] = 1.0
        x = x0
        sens = ca.horzcat(ca.DM.eye(n), ca.DM.zeros(n, 1))  # ∂x/∂(x0, h)
        for i in range(m):
            k, dk = [], []
            for j in range(len(b)):
                incr = sum((float(a[j, q]) * k[q] for q in range(j) if a[j, q] != 0.0),
                           ca.MX.zeros(n))
                xj = x + dt * incr
                tj = t0 + (i + float(c[j])) * dt
                fx, jx, ft = fj(tj, xj, p)
                k.append(fx)
                if with_sens:
                    dincr = sum((float(a[j, q]) * dk[q] for q in range(j) if a[j, q] != 0.0),
                                ca.MX.zeros(n, n + 1))
                    dxj = sens + dt * dincr + ca.mtimes(incr, e_h) / m
                    dk.append(ca.mtimes(jx, dxj) + ca.mtimes(ft, e_h) * ((i + float(c[j])) / m))
            inc = sum(float(bj) * kj for bj, kj in zip(b, k, strict=True) if bj != 0.0)
            if with_sens:
                dinc = sum(float(bj) * dkj for bj, dkj in zip(b, dk, strict=True) if bj != 0.0)
                sens = sens + dt * dinc + ca.mtimes(inc, e_h) / m
            x = x + dt * inc
        if not with_sens:
            return ca.Function(f"{s.name}_flow", [x0, t0, h, p], [x], ["x0", "t0", "h", "p"],
                               ["xf"])
        return ca.Function(f"{s.name}_flow_sens", [x0, t0, h, p],
                           [x, sens[:, :n], sens[:, n]], ["x0", "t0", "h", "p"],
                           ["xf", "dxf_dx0", "dxf_dh"])

    @cached_property
    def flow(self) -> ca.Function:
        """``flow(x0, t0, h, p) -> xf``: state after integrating from t0 over a length h."""
        s = self.system
        x0 = ca.SX.sym("x0", s.n_x)
        t0 = ca.SX.sym("t0")
        h = ca.SX.sym("h")
        p = ca.SX.sym("p", s.n_p)
        if self.compiled == "rhs":
            return self._variational_rk(with_sens=False)
        if self.method in ("rk4", "rk8"):
            step = explicit_rk_step(s, self.method)
            dt = h / self.steps
            x = x0
            for i in range(self.steps):
                x = step(x, t0 + i * dt, dt, p)
            return self._finish(ca.Function(f"{s.name}_flow", [x0, t0, h, p], [x],
                                            ["x0", "t0", "h", "p"], ["xf"]))
        return self._plugin_flow()

    def _plugin_flow(self) -> ca.Function:
        s = self.system
        tau = ca.SX.sym("tau")
        t0 = ca.SX.sym("t0")
        h = ca.SX.sym("h")
        x = s.x
        pp = ca.vertcat(t0, h, s.p)
        rhs = h * ca.substitute(s.ode, s.time_symbol, t0 + tau * h)
        if self.method == "cvodes":
            # Parameters as constant states: only state sensitivities are used (issue #4383).
            pstate = ca.SX.sym("pstate", pp.numel())
            rhs = ca.substitute(rhs, pp, pstate)
            dae = {"x": ca.vertcat(x, pstate), "t": tau,
                   "ode": ca.vertcat(rhs, ca.SX.zeros(pp.numel()))}
            opts = {"abstol": 1e-12, "reltol": 1e-11, "max_num_steps": 100000}
        else:
            dae = {"x": x, "p": pp, "t": tau, "ode": rhs}
            opts = {"number_of_finite_elements": self.steps}
            if self.method == "collocation":
                opts.update({"collocation_scheme": "legendre", "interpolation_order": 4,
                             "rootfinder": "fast_newton"})
        integ = ca.integrator(f"{s.name}_{self.method}", self.method, dae, 0.0, 1.0, opts)
        x0 = ca.MX.sym("x0", s.n_x)
        t0m = ca.MX.sym("t0")
        hm = ca.MX.sym("h")
        pm = ca.MX.sym("p", s.n_p)
        ppm = ca.vertcat(t0m, hm, pm)
        if self.method == "cvodes":
            xf = integ(x0=ca.vertcat(x0, ppm))["xf"][: s.n_x]
        else:
            xf = integ(x0=x0, p=ppm)["xf"]
        return ca.Function(f"{s.name}_flow", [x0, t0m, hm, pm], [xf],
                           ["x0", "t0", "h", "p"], ["xf"])

    @cached_property
    def _symbolic(self) -> tuple:
        s = self.system
        if self.method in ("rk4", "rk8"):
            sym = ca.SX.sym
        else:
            sym = ca.MX.sym
        x0, t0, h, p = sym("x0", s.n_x), sym("t0"), sym("h"), sym("p", s.n_p)
        # Differentiate the (uncompiled) expression graph; compile the derivative afterwards.
        flow = self.flow if not self.compiled else SegmentMap(s, self.method, self.steps).flow
        return x0, t0, h, p, flow(x0, t0, h, p)

    @cached_property
    def flow_sens(self) -> ca.Function:
        """``flow_sens(x0, t0, h, p) -> xf, dxf_dx0, dxf_dh``: value and transition matrix."""
        if self.compiled == "rhs":
            return self._variational_rk(with_sens=True)
        x0, t0, h, p, xf = self._symbolic
        return self._finish(ca.Function(
            f"{self.system.name}_flow_sens", [x0, t0, h, p],
            [xf, ca.jacobian(xf, x0), ca.jacobian(xf, h)],
            ["x0", "t0", "h", "p"], ["xf", "dxf_dx0", "dxf_dh"],
        ))

    def flow_param_sens(self, indices: Sequence[int]) -> ca.Function:
        """``(x0, t0, h, p) -> xf, dxf_dx0, dxf_dpsel``: sensitivity to the chosen parameters."""
        key = ("param_sens", tuple(int(i) for i in indices))
        ck = ("flow_param_sens", self.method, self.steps, self.compiled, key)

        def build() -> ca.Function:
            # Differentiate along p + E q at q = 0 (E selects the columns): the Jacobian is
            # taken only in the chosen directions, and MX needs a pure symbol to differentiate.
            x0, t0, h, p, _ = self._symbolic
            sym = type(x0).sym
            q = sym("q", len(indices))
            sel = np.zeros((self.system.n_p, len(indices)))
            for j, i in enumerate(indices):
                sel[int(i), j] = 1.0
            xf = self.flow(x0, t0, h, p + ca.mtimes(ca.DM(sel), q))
            aux = ca.Function("aux", [x0, t0, h, p, q],
                              [xf, ca.jacobian(xf, x0), ca.jacobian(xf, q)])
            outs = aux(x0, t0, h, p, ca.DM.zeros(len(indices)))
            return self._finish(ca.Function(
                f"{self.system.name}_flow_psens", [x0, t0, h, p], list(outs),
                ["x0", "t0", "h", "p"], ["xf", "dxf_dx0", "dxf_dpsel"],
            ))
        return self.system.cached(ck, build)

    def mapped(self, which: str, n: int) -> ca.Function:
        """``flow`` or ``flow_sens`` evaluated on ``n`` segments at once (casadi ``map``)."""
        return self.system.cached(("segment_map.mapped", self.method, self.steps,
                                   self.compiled, which, n),
                                  lambda: getattr(self, which).map(n))


@functools.lru_cache(maxsize=1)
def compiler_available() -> bool:
    """True when a C compiler for CasADi's JIT (``compiled=True``) is on the PATH."""
    return shutil.which("gcc") is not None or shutil.which("cc") is not None


@functools.lru_cache(maxsize=1)
def _jit_directory() -> str:
    """A private folder for the JIT's C files and objects, removed when Python exits (so
    compilation never litters the working directory)."""
    path = tempfile.mkdtemp(prefix="orni_casadi_jit_")
    atexit.register(shutil.rmtree, path, ignore_errors=True)
    return path + os.sep


def jit_compile(fun: ca.Function) -> ca.Function:
    """The same SX Function compiled with the system C compiler through CasADi's JIT."""
    # The folder is removed as a whole at exit; CasADi's own clean-up would run later still.
    opts = {"jit": True, "compiler": "shell", "jit_cleanup": False,
            "jit_options": {"flags": ["-O2"], "verbose": False, "cleanup": False,
                            "directory": _jit_directory()}}
    return ca.Function(fun.name(), fun.sx_in(), fun.call(fun.sx_in()), fun.name_in(),
                       fun.name_out(), opts)


#: Above this many SX instructions (right-hand side × stages × steps) ``compiled=True`` compiles
#: only the right-hand side and its Jacobians ("rhs"), not the whole unrolled segment ("inline"):
#: a C compiler takes minutes on functions of millions of instructions.
INLINE_LIMIT = 200_000


def segment_map(system: PeriodicSystem, method: str = "rk8",
                steps: int | None = None, *, compiled: bool | str = False) -> SegmentMap:
    """The (cached) :class:`SegmentMap` of ``system`` for an integrator and step count.

    ``compiled`` runs the segment maps as machine code (CasADi JIT with the system C compiler;
    a one-off cost of seconds to tens of seconds), for ``rk8``/``rk4``: ``"inline"`` compiles
    the whole unrolled segment and its AD sensitivities; ``"rhs"`` compiles f, ∂f/∂x and ∂f/∂t
    once and runs the Runge–Kutta stages and their variational equations as a CasADi MX graph
    of calls to it; ``True`` picks ``"inline"`` for small systems (see :data:`INLINE_LIMIT`).
    Without a C compiler it falls back to the virtual machine, with a warning.
    """
    if method not in INTEGRATORS:
        raise InputError(f"integrator: unknown method {method!r}; choose one of {INTEGRATORS}")
    if steps is None:
        steps = DEFAULT_STEPS[method]
    if int(steps) != steps or steps < 1:
        raise InputError(f"steps_per_segment: expected a positive integer, got {steps!r}")
    if compiled not in (False, True, "", "inline", "rhs"):
        raise InputError(f"compiled: expected False, True, 'inline' or 'rhs', got {compiled!r}")
    if compiled and method not in ("rk4", "rk8"):
        raise InputError(f"compiled: needs integrator 'rk8' or 'rk4', got {method!r}")
    if compiled and not compiler_available():
        warnings.warn("compiled=True: no C compiler found; using CasADi's virtual machine",
                      RuntimeWarning, stacklevel=2)
        compiled = False
    if compiled is True:
        stages = len(rk_tableau(method)[1])
        size = system.f.n_instructions() * stages * int(steps)
        compiled = "inline" if size <= INLINE_LIMIT else "rhs"
    structure = compiled or ""
    return system.cached(("segment_map", method, int(steps), structure),
                         lambda: SegmentMap(system, method, int(steps), structure))


def simulate(system: PeriodicSystem, x0: Sequence[float], t_grid: Sequence[float], *,
             p: Sequence[float] | None = None, integrator: str = "rk8",
             steps_per_interval: int | None = None) -> np.ndarray:
    """States at the times ``t_grid`` (ascending) starting from ``x0`` at ``t_grid[0]``.

    Returns an array (len(t_grid), n_x). Each interval is integrated with the segment map; a
    non-finite state ends the simulation and the remaining rows are NaN.
    """
    x = system.check_state(x0)
    t_grid = np.asarray(t_grid, dtype=float)
    if t_grid.ndim != 1 or t_grid.size < 1 or np.any(np.diff(t_grid) <= 0):
        raise InputError("t_grid: expected a strictly increasing 1-D array of times")
    pv = system.p_values if p is None else np.asarray(p, dtype=float)
    n = t_grid.size - 1
    out = np.full((t_grid.size, system.n_x), np.nan)
    out[0] = x
    if n == 0:
        return out
    smap = segment_map(system, integrator, steps_per_interval)
    accum = system.cached(("simulate.mapaccum", smap.method, smap.steps, n),
                          lambda: smap.flow.mapaccum(n))
    xs = np.asarray(accum(x, t_grid[:-1][None, :], np.diff(t_grid)[None, :], pv))
    out[1:] = xs.T
    bad = np.flatnonzero(~np.all(np.isfinite(out), axis=1))
    if bad.size:
        out[bad[0]:] = np.nan
    return out
