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

import functools
import importlib.util
import sys
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from types import ModuleType

import casadi as ca
import numpy as np

from .compile import compile_function, compiler_command
from .errors import InputError
from .system import PeriodicSystem

__all__ = ["INTEGRATORS", "SegmentMap", "compiler_available", "explicit_rk_step", "inline_size",
           "jit_compile", "rk_step_expr", "rk_tableau", "segment_map", "simulate"]

INTEGRATORS = ("rk8", "rk4", "rk", "collocation", "cvodes")
DEFAULT_STEPS = {"rk8": 8, "rk4": 40, "rk": 40, "collocation": 10, "cvodes": 1}


@functools.cache
def _dop853_coefficients() -> ModuleType:
    """scipy's table of DOP853 coefficients. Loaded from its file where possible: importing it
    as ``scipy.integrate._ivp.dop853_coefficients`` would first import all of
    ``scipy.integrate`` (and ``scipy.optimize``), a quarter of a second of every cold start."""
    if "scipy.integrate" not in sys.modules:
        spec = importlib.util.find_spec("scipy")
        for folder in (spec.submodule_search_locations or []) if spec else []:
            path = Path(folder) / "integrate" / "_ivp" / "dop853_coefficients.py"
            if path.is_file():
                file_spec = importlib.util.spec_from_file_location(
                    "orni_casadi._dop853_coefficients", path)
                if file_spec is not None and file_spec.loader is not None:
                    module = importlib.util.module_from_spec(file_spec)
                    file_spec.loader.exec_module(module)
                    return module
    try:
        from scipy.integrate._ivp import dop853_coefficients as dop
    except ImportError as exc:  # pragma: no cover - depends on the scipy build
        raise InputError("integrator 'rk8': this scipy has no DOP853 coefficients; use 'rk4'"
                         ) from exc
    return dop


def rk_tableau(method: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Butcher tableau (A, b, c) of an explicit Runge–Kutta method.

    Parameters
    ----------
    method : {"rk4", "rk8"}
        Classical RK4, or the 12-stage 8th-order part of DOP853.

    Returns
    -------
    tuple of numpy.ndarray
        ``A`` (s × s, strictly lower triangular), ``b`` (s,) and ``c`` (s,).
    """
    if method == "rk4":
        a = np.array([[0, 0, 0, 0], [0.5, 0, 0, 0], [0, 0.5, 0, 0], [0, 0, 1, 0]], dtype=float)
        return a, np.array([1, 2, 2, 1]) / 6.0, np.array([0, 0.5, 0.5, 1.0])
    # The 12-stage, 8th-order part of Dormand & Prince's DOP853 (Hairer, Nørsett & Wanner),
    # taken from scipy's DOP853 implementation (a module scipy has kept since 1.4).
    dop = _dop853_coefficients()
    s = dop.N_STAGES
    return np.asarray(dop.A[:s, :s]), np.asarray(dop.B), np.asarray(dop.C[:s])


def rk_step_expr(rhs: ca.Function, method: str, x, t, h, p):
    """One explicit RK step x + h Σ b_i k_i, k_i = rhs(t + c_i h, x + h Σ a_ij k_j, p), as an
    SX or MX expression of calls to ``rhs`` (whichever type the arguments are).

    Parameters
    ----------
    rhs : casadi.Function
        ``rhs(t, x, p) -> xdot``.
    method : {"rk4", "rk8"}
        The tableau (see :func:`rk_tableau`).
    x, t, h, p : casadi.SX or casadi.MX
        State, start time, step length and parameters.

    Returns
    -------
    casadi.SX or casadi.MX
        The state after the step.
    """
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
    """One RK step of length h from (x, t): an SX Function ``step(x, t, h, p) -> xn``.

    Parameters
    ----------
    system : PeriodicSystem
        Supplies ``f(t, x, p)``.
    method : {"rk4", "rk8"}
        The tableau (see :func:`rk_tableau`).

    Returns
    -------
    casadi.Function
        The step with the stage calls of f inlined.
    """
    x = ca.SX.sym("x", system.n_x)
    t = ca.SX.sym("t")
    h = ca.SX.sym("h")
    p = ca.SX.sym("p", system.n_p)
    xn = rk_step_expr(system.f, method, x, t, h, p)
    return ca.Function(f"{system.name}_{method}_step", [x, t, h, p], [xn],
                       ["x", "t", "h", "p"], ["xn"])


#: Options of the SX Functions the segment maps are made of: common subexpression elimination.
_SX_OPTS = {"cse": True}


@dataclass(eq=False)
class SegmentMap:
    """The flow over one segment, ``flow(x0, t0, h, p) -> xf``, with AD sensitivities.

    Built once per (system, method, steps) and cached on the system (see :func:`segment_map`).
    All Functions have named inputs ``x0, t0, h, p``; each is built on first use.

    For ``rk8``/``rk4`` every Function is an MX graph of calls to small SX Functions: the flow
    chains ``steps`` calls of one RK step (itself the stage calls of ``f``), and the
    sensitivities propagate the same stages through the variational equations — forward
    differentiation of the discrete scheme, by hand, with ∂f/∂x, ∂f/∂t (and ∂f/∂p) from one
    AD Jacobian of the right-hand side. They equal the AD derivatives of the unrolled scheme to
    rounding, without ever forming that Jacobian. Small systems (see :data:`INLINE_LIMIT`) get
    these graphs expanded into one SX Function each, where the virtual machine spends no time
    on calls; large ones keep the calls, which build in milliseconds.
    """

    system: PeriodicSystem
    method: str
    steps: int
    compiled: str = ""
    _parts: dict = field(default_factory=dict, init=False, repr=False)

    def finish(self, fun: ca.Function) -> ca.Function:
        """An RK segment Function as it is run: expanded to SX for small systems, and as
        machine code for ``compiled="inline"`` (through the disk cache of
        :mod:`orni_casadi.compile`).

        Every segment Function of the map goes through here; a caller that builds its own
        from :meth:`symbols` and :meth:`step_sens` (e.g. continuation's fused parameter
        column) finishes it the same way.

        Parameters
        ----------
        fun : casadi.Function
            An MX Function of the segment (other integrators: returned as it is).
        """
        if self.method not in ("rk4", "rk8") or self.compiled == "rhs":
            return fun
        if not (self.compiled == "inline" or self._small):
            return fun
        # No second common-subexpression pass: the stages already had one, and on a whole
        # unrolled segment it costs seconds for nothing.
        sx = fun.expand()
        return jit_compile(sx) if self.compiled == "inline" else sx

    @cached_property
    def _small(self) -> bool:
        """Whether the unrolled segment stays within :data:`INLINE_LIMIT` instructions."""
        return inline_size(self.system, self.method, self.steps) <= INLINE_LIMIT

    def _part(self, key: tuple, build) -> ca.Function:
        if key not in self._parts:
            self._parts[key] = build()
        return self._parts[key]

    @property
    def _rhs(self) -> ca.Function:
        """``f(t, x, p)`` as called by the RK stages of the flow: with common subexpressions
        eliminated (bitwise the same values, a third to a half fewer instructions for the
        ornithopter), compiled for ``"rhs"``."""

        def build() -> ca.Function:
            s = self.system
            fun = ca.Function(f"{s.name}_stage", [s.time_symbol, s.x, s.p], [s.ode],
                              ["t", "x", "p"], ["xdot"], _SX_OPTS)
            return jit_compile(fun) if self.compiled == "rhs" else fun

        return self._part(("rhs",), build)

    def _stage(self, sel: tuple[int, ...]) -> ca.Function:
        """``stage(t, x, p, D) -> k, dk``: k = f(t, x, p) and its directional derivative
        dk = [∂f/∂x ∂f/∂t] D + [0 ∂f/∂p_sel] (D: (n+1) × (n+1+len(sel)), the derivatives of
        the stage's state and time with respect to x0, h and the selected parameters)."""

        def build() -> ca.Function:
            s = self.system
            n, t = s.n_x, s.time_symbol
            jac = ca.jacobian(s.ode, ca.vertcat(s.x, t))
            d = ca.SX.sym("D", n + 1, n + 1 + len(sel))
            dk = ca.mtimes(jac, d)
            if sel:
                jp = ca.jacobian(s.ode, ca.vertcat(*[s.p[i] for i in sel]))
                dk = dk + ca.horzcat(ca.SX.zeros(n, n + 1), jp)
            fun = ca.Function(f"{s.name}_stage_sens", [t, s.x, s.p, d], [s.ode, dk],
                              ["t", "x", "p", "D"], ["k", "dk"], _SX_OPTS)
            return jit_compile(fun) if self.compiled == "rhs" else fun

        return self._part(("stage", sel), build)

    def _step(self) -> ca.Function:
        """One RK step ``step(x, t, dt, p) -> xn`` (an MX graph of stage calls of f)."""

        def build() -> ca.Function:
            s = self.system
            x, t, dt = ca.MX.sym("x", s.n_x), ca.MX.sym("t"), ca.MX.sym("dt")
            p = ca.MX.sym("p", s.n_p)
            xn = rk_step_expr(self._rhs, self.method, x, t, dt, p)
            return ca.Function(f"{s.name}_{self.method}_step", [x, t, dt, p], [xn],
                               ["x", "t", "dt", "p"], ["xn"])

        return self._part(("step",), build)

    def step_sens(self, sel: tuple[int, ...]) -> ca.Function:
        """One RK step with its variational equations,
        ``step(x, S, t, tfrac, dt, p) -> xn, Sn``: S = ∂x/∂(x0, h, p_sel) before the step,
        t = t0 + tfrac·h its start and dt = h/steps its length (``rk4``/``rk8`` only).

        Parameters
        ----------
        sel : tuple of int
            Positions in ``p`` of the parameters whose columns S carries after the x0 and h
            columns (cached per selection).
        """

        def build() -> ca.Function:
            s = self.system
            a, b, c = rk_tableau(self.method)
            n, k, m = s.n_x, len(sel), self.steps
            d = n + 1 + k
            stage = self._stage(sel)
            x, sens = ca.MX.sym("x", n), ca.MX.sym("S", n, d)
            t, tfrac, dt = ca.MX.sym("t"), ca.MX.sym("tfrac"), ca.MX.sym("dt")
            p = ca.MX.sym("p", s.n_p)

            def h_column(v: ca.MX) -> ca.MX:
                """v e_hᵀ / m: a state increment's derivative through dt = h/m."""
                return ca.horzcat(ca.MX.zeros(n, n), v / m, ca.MX.zeros(n, k))

            def combine(coef: np.ndarray, ks: list, dks: list) -> tuple[ca.MX, ca.MX]:
                """Σ coef_q k_q and Σ coef_q dk_q as two products with constant (sparse)
                matrices: a dozen graph nodes per stage instead of a hundred."""
                if not ks or not np.any(coef):
                    return ca.MX.zeros(n), ca.MX.zeros(n, d)
                col = ca.sparsify(ca.DM(coef[:, None]))
                block = ca.sparsify(ca.DM(np.kron(coef[:, None], np.eye(d))))
                return ca.mtimes(ca.horzcat(*ks), col), ca.mtimes(ca.horzcat(*dks), block)

            ks, dks = [], []
            for j in range(len(b)):
                incr, dincr = combine(np.asarray(a[j, :j], dtype=float), ks, dks)
                dtj = ca.horzcat(ca.MX.zeros(1, n), tfrac + float(c[j]) / m, ca.MX.zeros(1, k))
                kj, dkj = stage(t + float(c[j]) * dt, x + dt * incr, p,
                                ca.vertcat(sens + dt * dincr + h_column(incr), dtj))
                ks.append(kj)
                dks.append(dkj)
            inc, dinc = combine(np.asarray(b, dtype=float), ks, dks)
            return ca.Function(f"{s.name}_{self.method}_step_sens", [x, sens, t, tfrac, dt, p],
                               [x + dt * inc, sens + dt * dinc + h_column(inc)],
                               ["x", "S", "t", "tfrac", "dt", "p"], ["xn", "Sn"])

        return self._part(("step_sens", sel), build)

    def _stage_param(self, index: int, moving: bool) -> ca.Function:
        """``stage(t, x, p, Dx, dl) -> k, dKx, dkl`` of a forced system: k = f(t, x, p), its
        derivative dKx = ∂f/∂x Dx along the n state columns Dx (n × n, no time seed), and
        along one parameter column dkl, the directional derivative of f in (x, t, p_index)
        along (dl, 1) with dl the column's state (and, ``moving``, time) seed: one forward
        sweep, where separate ∂f/∂t and ∂f/∂p columns would cost two."""

        def build() -> ca.Function:
            s = self.system
            n, t = s.n_x, s.time_symbol
            dx = ca.SX.sym("Dx", n, n)
            dl = ca.SX.sym("dl", n + (1 if moving else 0))
            z = ca.vertcat(s.x, t, s.p[index]) if moving else ca.vertcat(s.x, s.p[index])
            dkl = ca.jtimes(s.ode, z, ca.vertcat(dl, 1.0))
            fun = ca.Function(f"{s.name}_stage_psens", [t, s.x, s.p, dx, dl],
                              [s.ode, ca.mtimes(ca.jacobian(s.ode, s.x), dx), dkl],
                              ["t", "x", "p", "Dx", "dl"], ["k", "dKx", "dkl"], _SX_OPTS)
            return jit_compile(fun) if self.compiled == "rhs" else fun

        return self._part(("stage_param", index, moving), build)

    def step_param_sens(self, index: int, moving: bool) -> ca.Function:
        """One RK step of a forced system with the transition matrix and one parameter
        column, ``step(x, S, sl, t, tfrac, dt, p, hl) -> xn, Sn, sln`` (``rk4``/``rk8``):
        S = ∂x/∂x0 and sl = dx/dp_index before the step, t = t0 + tfrac·h its start and
        dt = h/steps its length. On a ``moving`` grid (the forcing period T a function of
        the parameter, h = T/N) the column is the total derivative along the grid,
        hl = dh/dp_index = T'/N: the stage times t0 + (tfrac + c_j/m) h and the step dt
        move with it. No column for h itself: a forced orbit's Newton matrix has none.

        Parameters
        ----------
        index : int
            Position of the parameter in ``p``.
        moving : bool
            Whether the grid moves with it.
        """

        def build() -> ca.Function:
            s = self.system
            a, b, c = rk_tableau(self.method)
            n, m = s.n_x, self.steps
            stage = self._stage_param(index, moving)
            x, sens, sl = ca.MX.sym("x", n), ca.MX.sym("S", n, n), ca.MX.sym("sl", n)
            t, tfrac, dt = ca.MX.sym("t"), ca.MX.sym("tfrac"), ca.MX.sym("dt")
            p, hl = ca.MX.sym("p", s.n_p), ca.MX.sym("hl")

            def combine(coef: np.ndarray, vals: list, width: int) -> ca.MX:
                if not vals or not np.any(coef):
                    return ca.MX.zeros(n, width)
                block = ca.sparsify(ca.DM(np.kron(coef[:, None], np.eye(width))))
                return ca.mtimes(ca.horzcat(*vals), block)

            ks, dks, dls = [], [], []
            for j in range(len(b)):
                coef = np.asarray(a[j, :j], dtype=float)
                incr, dincr, dlincr = combine(coef, ks, 1), combine(coef, dks, n), \
                    combine(coef, dls, 1)
                seed = sl + dt * dlincr
                if moving:  # the stage's state and time move with h: dt = h/m
                    seed = ca.vertcat(seed + hl * incr / m, hl * (tfrac + float(c[j]) / m))
                kj, dkj, dlj = stage(t + float(c[j]) * dt, x + dt * incr, p,
                                     sens + dt * dincr, seed)
                ks.append(kj)
                dks.append(dkj)
                dls.append(dlj)
            coef = np.asarray(b, dtype=float)
            inc, dinc, dlinc = combine(coef, ks, 1), combine(coef, dks, n), combine(coef, dls, 1)
            sln = sl + dt * dlinc + (hl * inc / m if moving else 0)
            return ca.Function(f"{s.name}_{self.method}_step_psens",
                               [x, sens, sl, t, tfrac, dt, p, hl],
                               [x + dt * inc, sens + dt * dinc, sln],
                               ["x", "S", "sl", "t", "tfrac", "dt", "p", "hl"],
                               ["xn", "Sn", "sln"])

        return self._part(("step_param_sens", index, moving), build)

    def symbols(self) -> tuple[ca.MX, ca.MX, ca.MX, ca.MX]:
        """Fresh MX symbols ``(x0, t0, h, p)`` of a segment Function's inputs."""
        s = self.system
        return ca.MX.sym("x0", s.n_x), ca.MX.sym("t0"), ca.MX.sym("h"), ca.MX.sym("p", s.n_p)

    def _rk_sens(self, sel: tuple[int, ...]) -> tuple[tuple[ca.MX, ...], ca.MX, ca.MX]:
        """Symbols (x0, t0, h, p), the final state and S = ∂xf/∂(x0, h, p_sel) of the RK
        segment: ``steps`` chained calls of :meth:`step_sens`."""
        s = self.system
        n, m = s.n_x, self.steps
        x0, t0, h, p = self.symbols()
        step = self.step_sens(sel)
        dt = h / m
        x = x0
        sens = ca.horzcat(ca.DM.eye(n), ca.DM.zeros(n, 1 + len(sel)))
        for i in range(m):
            x, sens = step(x, sens, t0 + i * dt, i / m, dt, p)
        return (x0, t0, h, p), x, sens

    @cached_property
    def flow(self) -> ca.Function:
        """``flow(x0, t0, h, p) -> xf``: state after integrating from t0 over a length h."""
        if self.method not in ("rk4", "rk8"):
            return self._plugin_flow()
        s = self.system
        x0, t0, h, p = self.symbols()
        step = self._step()
        dt = h / self.steps
        x = x0
        for i in range(self.steps):
            x = step(x, t0 + i * dt, dt, p)
        return self.finish(ca.Function(f"{s.name}_flow", [x0, t0, h, p], [x],
                                        ["x0", "t0", "h", "p"], ["xf"]))

    def flow_samples(self, samples: int) -> ca.Function:
        """``flow_samples(x0, t0, h, p) -> xs``: the states at t0 + j h / samples, j = 1 …
        samples, side by side (n × samples; the last column is the segment's end state).

        For ``rk8``/``rk4`` with ``steps`` a multiple of ``samples`` these are the states the
        flow itself visits (every steps/samples-th RK step, the same steps as :attr:`flow`);
        otherwise each of the ``samples`` sub-intervals is integrated with ⌈steps/samples⌉ RK
        steps (plugin integrators: with :attr:`flow` over the sub-interval). One period of
        samples then costs about one period of the flow.

        Parameters
        ----------
        samples : int
            Sub-intervals of the segment (positive).

        Returns
        -------
        casadi.Function
            Cached per ``samples``; expanded and compiled like the other segment Functions.
        """
        if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) \
                or samples < 1:
            raise InputError(f"samples: expected a positive integer, got {samples!r}")
        samples = int(samples)

        def build() -> ca.Function:
            s = self.system
            x0, t0, h, p = self.symbols()
            x, cols = x0, []
            if self.method in ("rk4", "rk8"):
                step = self._step()
                if self.steps % samples == 0:
                    per, dt = self.steps // samples, h / self.steps
                else:
                    per = -(-self.steps // samples)
                    dt = h / (samples * per)
                for j in range(samples * per):
                    x = step(x, t0 + j * dt, dt, p)
                    if (j + 1) % per == 0:
                        cols.append(x)
            else:
                hs = h / samples
                for j in range(samples):
                    x = self.flow(x, t0 + j * hs, hs, p)
                    cols.append(x)
            return self.finish(ca.Function(
                f"{s.name}_flow_samples_{samples}", [x0, t0, h, p], [ca.horzcat(*cols)],
                ["x0", "t0", "h", "p"], ["xs"]))

        return self._part(("flow_samples", samples), build)

    def mapped_samples(self, samples: int, n: int) -> ca.Function:
        """:meth:`flow_samples` on ``n`` segments at once (casadi ``map``).

        Parameters
        ----------
        samples : int
            Sub-intervals per segment.
        n : int
            Number of segments.

        Returns
        -------
        casadi.Function
            ``(x0 (n_x × n), t0 (1 × n), h, p) -> xs (n_x × n·samples)``, segment after
            segment; cached.
        """
        fun = self.flow_samples(samples)
        return self.system.cached(("segment_map.mapped_samples", self.method, self.steps,
                                   self.compiled, int(samples), int(n)),
                                  lambda: fun.map(int(n)))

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
        """Plugin integrators: symbols and the flow's MX expression, to differentiate."""
        x0, t0, h, p = self.symbols()
        return x0, t0, h, p, self.flow(x0, t0, h, p)

    @cached_property
    def flow_sens(self) -> ca.Function:
        """``flow_sens(x0, t0, h, p) -> xf, dxf_dx0, dxf_dh``: value and transition matrix."""
        n = self.system.n_x
        if self.method in ("rk4", "rk8"):
            (x0, t0, h, p), xf, sens = self._rk_sens(())
            outs = [xf, sens[:, :n], sens[:, n]]
        else:
            x0, t0, h, p, xf = self._symbolic
            outs = [xf, ca.jacobian(xf, x0), ca.jacobian(xf, h)]
        return self.finish(ca.Function(
            f"{self.system.name}_flow_sens", [x0, t0, h, p], outs,
            ["x0", "t0", "h", "p"], ["xf", "dxf_dx0", "dxf_dh"],
        ))

    def flow_param_sens(self, indices: Sequence[int]) -> ca.Function:
        """``(x0, t0, h, p) -> xf, dxf_dx0, dxf_dpsel``: sensitivity to the chosen parameters.

        Parameters
        ----------
        indices : sequence of int
            Positions in ``p`` of the parameters, in the order of the columns of
            ``dxf_dpsel``.

        Returns
        -------
        casadi.Function
            Cached per selection.
        """
        key = ("param_sens", tuple(int(i) for i in indices))
        ck = ("flow_param_sens", self.method, self.steps, self.compiled, key)

        def build() -> ca.Function:
            sel = key[1]
            n = self.system.n_x
            if any(not 0 <= i < self.system.n_p for i in sel):
                raise InputError(f"indices: expected parameter indices in [0, "
                                 f"{self.system.n_p}), got {list(sel)}")
            if self.method in ("rk4", "rk8"):
                (x0, t0, h, p), xf, sens = self._rk_sens(sel)
                outs = [xf, sens[:, :n], sens[:, n + 1:]]
            else:
                # Differentiate along p + E q at q = 0 (E selects the columns): the Jacobian is
                # taken only in the chosen directions, and MX needs a pure symbol for it.
                x0, t0, h, p, _ = self._symbolic
                q = ca.MX.sym("q", len(sel))
                e = np.zeros((self.system.n_p, len(sel)))
                for j, i in enumerate(sel):
                    e[i, j] = 1.0
                xq = self.flow(x0, t0, h, p + ca.mtimes(ca.DM(e), q))
                aux = ca.Function("aux", [x0, t0, h, p, q],
                                  [xq, ca.jacobian(xq, x0), ca.jacobian(xq, q)])
                outs = list(aux(x0, t0, h, p, ca.DM.zeros(len(sel))))
            return self.finish(ca.Function(
                f"{self.system.name}_flow_psens", [x0, t0, h, p], outs,
                ["x0", "t0", "h", "p"], ["xf", "dxf_dx0", "dxf_dpsel"],
            ))
        return self.system.cached(ck, build)

    def mapped(self, which: str, n: int) -> ca.Function:
        """``flow`` or ``flow_sens`` evaluated on ``n`` segments at once (casadi ``map``).

        Parameters
        ----------
        which : {"flow", "flow_sens"}
            The Function to map.
        n : int
            Number of segments.

        Returns
        -------
        casadi.Function
            Inputs and outputs side by side, one column (block) per segment; cached.
        """
        return self.system.cached(("segment_map.mapped", self.method, self.steps,
                                   self.compiled, which, n),
                                  lambda: getattr(self, which).map(n))


@functools.lru_cache(maxsize=1)
def compiler_available() -> bool:
    """True when a C compiler for ``compiled=True`` is available (``$CC``, ``gcc`` or ``cc``)."""
    return compiler_command() is not None


def jit_compile(fun: ca.Function) -> ca.Function:
    """The same Function as machine code: generated C compiled with the system C compiler,
    through the disk cache of :func:`orni_casadi.compile.compile_function` (built once per
    Function, compiler and flags; later processes load the stored library).

    Parameters
    ----------
    fun : casadi.Function
        An SX Function, or an MX Function of calls to SX Functions.

    Returns
    -------
    casadi.Function
        The compiled Function, with the same name, inputs and outputs.
    """
    return compile_function(fun)


#: Above this many SX instructions (right-hand side × stages × steps, :func:`inline_size`)
#: ``compiled=True`` compiles only the right-hand side and the stage Function ("rhs"), not each
#: whole segment ("inline"): a C compiler takes minutes on functions of millions of
#: instructions. Below it, the virtual machine also runs each segment as one SX Function.
INLINE_LIMIT = 200_000


def inline_size(system: PeriodicSystem, method: str, steps: int) -> int:
    """Instructions of one unrolled segment, estimated as those of f × stages × steps.

    Parameters
    ----------
    system : PeriodicSystem
        Supplies f.
    method : {"rk4", "rk8"}
        The tableau (its number of stages).
    steps : int
        Steps per segment.

    Returns
    -------
    int
        The estimate compared with :data:`INLINE_LIMIT`.
    """
    return system.f.n_instructions() * len(rk_tableau(method)[1]) * int(steps)


def segment_map(system: PeriodicSystem, method: str = "rk8",
                steps: int | None = None, *, compiled: bool | str = False) -> SegmentMap:
    """The (cached) :class:`SegmentMap` of ``system`` for an integrator and step count.

    Parameters
    ----------
    system : PeriodicSystem
        The system to integrate.
    method : str
        One of :data:`INTEGRATORS`.
    steps : int, optional
        Integrator steps (or finite elements) per segment; :data:`DEFAULT_STEPS` if omitted.
    compiled : bool or {"inline", "rhs"}
        Run the segment maps as machine code (generated C and the system C compiler, for
        ``rk8``/``rk4``), through the disk cache of :mod:`orni_casadi.compile`: the first
        build costs seconds to tens of seconds, later processes load the stored libraries.
        ``"inline"`` compiles each whole segment Function (flow, sensitivities) expanded to
        SX; ``"rhs"`` compiles f and the stage Function (f with its variational equations)
        once and runs the Runge–Kutta stages as a CasADi MX graph of calls to them; ``True``
        picks ``"inline"`` for small systems (see :data:`INLINE_LIMIT`). Without a C compiler
        it falls back to the virtual machine, with a warning.

    Returns
    -------
    SegmentMap
        Shared by all callers with the same arguments; its Functions are built on first use.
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
        compiled = "inline" if inline_size(system, method, int(steps)) <= INLINE_LIMIT else "rhs"
    structure = compiled or ""
    return system.cached(("segment_map", method, int(steps), structure),
                         lambda: SegmentMap(system, method, int(steps), structure))


def simulate(system: PeriodicSystem, x0: Sequence[float], t_grid: Sequence[float], *,
             p: Sequence[float] | None = None, integrator: str = "rk8",
             steps_per_interval: int | None = None) -> np.ndarray:
    """States at the times ``t_grid`` (ascending) starting from ``x0`` at ``t_grid[0]``.

    Each interval is integrated with the segment map; a non-finite state ends the simulation
    and the remaining rows are NaN.

    Parameters
    ----------
    system : PeriodicSystem
        The system to simulate.
    x0 : sequence of float
        State at ``t_grid[0]``.
    t_grid : sequence of float
        Strictly increasing output times.
    p : sequence of float, optional
        Parameter values (``system.p_values`` if omitted).
    integrator : str
        One of :data:`INTEGRATORS`.
    steps_per_interval : int, optional
        Integrator steps per output interval (method default if omitted).

    Returns
    -------
    numpy.ndarray
        States, shape (len(t_grid), n_x).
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
