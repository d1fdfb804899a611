"""The ornithopter's periodic NLP: decision parameters, cycle means, stability (IPOPT).

A thin ornithopter layer over :class:`~orni_casadi.optim.PeriodicOCP`. :class:`OrnithopterOCP`
is the scripting API: choose decision parameters, read cycle means, path values, node states
and the monodromy matrix as CasADi MX expressions, add constraints and an objective, solve::

    ocp = OrnithopterOCP(model, free=("delta_e", "C_h"), means=("Xdot", "Zdot", "airspeed"))
    ocp.subject_to(ocp.mean("Zdot") == 0, ocp.mean("airspeed") == 6.5)
    ocp.minimize((ocp.param("delta_e") - 0.06) ** 2)
    res = ocp.solve()
    res.verify()          # an independent shooting trim at the optimal parameters

Three ready-made problems use it (:mod:`.tasks`): :func:`~.tasks.level_flight_trim`,
:func:`~.tasks.optimal_kinematics` and :func:`~.tasks.calibrate`.

How the NLP is built (the reasons matter for speed and robustness):

* **Phase time.** The forced system is written in the flapping phase τ = f t ∈ [0, 1), so
  dx/dτ = f(τ/f, x, p)/f has period 1 whatever the frequency: ``frequency`` can be a decision
  parameter like any other. Multipliers and cycle means are the same in either time.
* **Reduced, scaled parameters.** Only the decision parameters stay symbolic; the others are
  substituted as numbers (a smaller expression, and no derivative columns for constants). Each
  decision parameter is scaled by ``max(|lower|, |upper|)`` so that IPOPT sees O(1) variables
  (I_y ~ 1e-3 kg m² next to angles ~ 1 rad).
* **Cycle means as parameters.** A mean ḡ = ∫₀¹ g dτ is a new decision variable μ and a
  quadrature state q with dq/dτ = g − μ, q(0) = 0: periodicity of q is exactly μ = ḡ. A mean
  written as a quadrature over all collocation points would be a *dense* constraint row, and
  together with the dense parameter columns it defeats the colouring of the sparse Jacobian
  (every Jacobian then costs hundreds of directional derivatives); as a parameter the NLP
  stays sparse. The monodromy matrix of the augmented system is block-triangular; the 4 × 4
  block of (U, W, Q, Θ) is the vehicle's, and only it enters the stability expressions.
* **Positive power.** max(P, 0) has no derivative at P = 0; the mean positive power uses
  softplus_ε(P) = ε ln(1 + e^{P/ε}) (ε = ``power_smoothing``, default 0.05 W), which
  overestimates max(P, 0) by at most ε ln 2 ≈ 0.035 W, only near the zero crossings of P.
  Results report the exact mean positive power of the verified orbit as well.

Frames and units: SI throughout, angles in radians; X forward, Z up (a positive ``Zdot`` climbs);
``gamma`` is the mean flight-path angle atan2(ΔZ, ΔX) of one period, as in
:class:`~.flight.trim.Trim`.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import casadi as ca
import numpy as np

from ...discretization import Collocation, Discretization, Shooting, as_discretization
from ...errors import ConvergenceError, InputError, SolverError
from ...optim import OCPResult, PeriodicOCP, charpoly_coefficients, spectral_radius_conditions
from ...optim.common import softplus
from ...orbits import CollocationOrbit, find_periodic_orbit_collocation
from ...orbits.collocation import collocation_scheme
from ...system import PeriodicSystem
from ..flight.trim import Trim, trim, trim_guess
from ..model.vehicle import LOAD_NAMES, STATE_NAMES, Ornithopter

__all__ = [
    "DEFAULT_BOUNDS",
    "NLP_COLLOCATION",
    "NLP_SHOOTING",
    "OUTPUT_NAMES",
    "OrnithopterOCP",
    "OrnithopterOptimum",
    "multiplier_residuals",
    "nlp_discretization",
]

_DEG = math.pi / 180.0

#: Default bounds of decision parameters, SI units and radians: (lower, upper).
#: Reasons (see docs/calibration.md): I_y 5e-4 … 1e-2 kg m² brackets a 0.12 kg, 0.4 m long
#: vehicle (m L²/12 ≈ 2e-3); flapping amplitude C_h 10–45°, twist amplitude C_t 0–60°, mean
#: dihedral φ0 ±20°, twist phase φ_η0 45–135° (thrust-producing twist around 90°); elevator
#: δ_e ±20°, wing and tail incidence ±10°; frequency 3–8 Hz around the paper's 4.7 Hz; the
#: quasi-steady coefficients within the range of the literature sets (C_T from Wang 2004's 1.2
#: to the thin-airfoil π, C_D(0) 0.05–0.4, C_D(π/2) 2.4–3.06, C_R π/2–π); tail span 0.1–0.3 m
#: (aspect ratio 0.5–4.3 for 209 cm²); fuselage drag area 5–30 cm², C_D 0.1–1.
DEFAULT_BOUNDS: Mapping[str, tuple[float, float]] = MappingProxyType({
    "I_y": (5e-4, 1e-2),
    "C_h": (10 * _DEG, 45 * _DEG),
    "C_t": (0.0, 60 * _DEG),
    "phi0": (-20 * _DEG, 20 * _DEG),
    "phi_eta0": (45 * _DEG, 135 * _DEG),
    "delta_e": (-20 * _DEG, 20 * _DEG),
    "i_w": (-10 * _DEG, 10 * _DEG),
    "i_t": (-10 * _DEG, 10 * _DEG),
    "frequency": (3.0, 8.0),
    "C_T": (1.2, math.pi),
    "C_R": (math.pi / 2, math.pi),
    "C_D0": (0.05, 0.4),
    "C_D90": (2.4, 3.06),
    "tail_span": (0.10, 0.30),
    "fuselage_area": (5e-4, 3e-3),
    "fuselage_C_D": (0.1, 1.0),
    "wing_cg_offset": (0.15, 0.5),
    "wing_gyration": (0.2, 0.35),
})

_FLIGHT_PATH = ("Xdot", "Zdot", "gamma", "alpha", "airspeed")
_POWER = ("power", "power_aero", "power_inertial")
#: Built-in outputs g(t, x, p) for :meth:`OrnithopterOCP.mean` and :meth:`OrnithopterOCP.path`.
OUTPUT_NAMES = (*STATE_NAMES, *_FLIGHT_PATH, *_POWER, "positive_power", *LOAD_NAMES)


#: The NLPs' default transcription: Legendre collocation, 40 elements of degree 4 (the engine's
#: ``Collocation()``). Collocation has a cheap exact Hessian.
NLP_COLLOCATION = Collocation(elements=40, degree=4)
#: The NLPs' shooting transcription (``discretization="shooting"``): 20 segments of 4 RK4
#: steps. It differs from the engine's ``Shooting()`` (RK8 × 8) on purpose: IPOPT's exact
#: Hessian takes second derivatives through every integrator step, and RK4 × 4 keeps them
#: cheap; the result is checked by an independent RK8 shooting trim (``verify``) anyway.
NLP_SHOOTING = Shooting(segments=20, integrator="rk4", steps=4)


def nlp_discretization(discretization: Discretization | str | None = None, *,
                       default: Discretization = NLP_COLLOCATION,
                       elements: int | None = None, degree: int | None = None,
                       segments: int | None = None, integrator: str | None = None,
                       steps_per_segment: int | None = None) -> Discretization:
    """The transcription of an ornithopter NLP from ``discretization=`` and the older keywords.

    Parameters
    ----------
    discretization : Shooting, Collocation, {"collocation", "shooting"} or None
        The method; the strings mean :data:`NLP_COLLOCATION` and :data:`NLP_SHOOTING`, None
        means ``default``.
    default : Shooting or Collocation
        The method when ``discretization`` is None.
    elements, degree : int, optional
        Override the collocation mesh (the keywords of earlier versions; collocation only).
    segments, integrator, steps_per_segment : optional
        Override the shooting settings (earlier keywords; shooting only).

    Returns
    -------
    Shooting or Collocation

    Raises
    ------
    InputError
        Unknown method, or settings of the other method (e.g. ``elements`` with shooting).
    """
    if isinstance(discretization, str):
        table = {"collocation": NLP_COLLOCATION, "shooting": NLP_SHOOTING}
        if discretization not in table:
            as_discretization(discretization)  # raises the common message
        disc: Discretization = table[discretization]
    else:
        disc = as_discretization(discretization, default)
    coll = {k: v for k, v in (("elements", elements), ("degree", degree)) if v is not None}
    shoot = {k: v for k, v in (("segments", segments), ("integrator", integrator),
                               ("steps", steps_per_segment)) if v is not None}
    if isinstance(disc, Collocation):
        if shoot:
            raise InputError(f"{'/'.join(shoot).replace('steps', 'steps_per_segment')}: "
                             f"shooting settings, not used by {disc.describe()} collocation")
        return disc.with_(**coll) if coll else disc
    if coll:
        raise InputError(f"{'/'.join(coll)}: collocation settings, not used by shooting "
                         f"({disc.describe()})")
    return disc.with_(**shoot) if shoot else disc


def _periodic_ocp(system: PeriodicSystem, disc: Discretization) -> PeriodicOCP:
    """``PeriodicOCP`` on the transcription ``disc`` (its settings as keywords)."""
    if isinstance(disc, Collocation):
        return PeriodicOCP(system, discretization="collocation", elements=disc.elements,
                           degree=disc.degree, scheme=disc.scheme)
    return PeriodicOCP(system, discretization="shooting", segments=disc.segments,
                       integrator=disc.integrator, steps_per_segment=disc.steps_per_segment)


# ----------------------------------------------------------------------------- results
@dataclass(frozen=True, eq=False)
class OrnithopterOptimum:
    """Solution of an :class:`OrnithopterOCP`.

    Attributes
    ----------
    model : Ornithopter
        The model the problem was built on (its other parameters are unchanged).
    free : dict name -> float
        Optimal decision parameters (SI, radians).
    initial : dict name -> float
        Their initial values.
    params : dict name -> float
        All model parameters at the solution.
    means : dict name -> float
        The declared cycle means at the solution (SI).
    x0 : ndarray (4,)
        (U, W, Q, Θ) at t = 0 on the optimal orbit [m/s, m/s, rad/s, rad].
    period : float
        1/f at the solution [s].
    objective, initial_objective : float
        Objective at the solution and at the initial guess.
    status : str
        IPOPT's ``return_status``; ``success`` whether IPOPT reported success.
    iterations : int
        IPOPT iterations.
    constraint_violation : float
        Largest violation of a constraint at the solution (NLP units).
    solve_time, setup_time : float
        Wall time of ``PeriodicOCP.solve`` (NLP build and IPOPT) and of the initial guess [s].
    ocp : OCPResult
        The raw result (phase time τ ∈ [0, 1), scaled parameters, quadrature states).
    """

    model: Ornithopter
    free: dict[str, float]
    initial: dict[str, float]
    params: dict[str, float]
    means: dict[str, float]
    x0: np.ndarray
    period: float
    objective: float
    initial_objective: float
    status: str
    success: bool
    iterations: int
    constraint_violation: float
    solve_time: float
    setup_time: float
    ocp: OCPResult = field(repr=False)
    values: dict[str, Any] = field(default_factory=dict, repr=False)

    def __repr__(self) -> str:
        free = ", ".join(f"{k}={v:.4g}" for k, v in self.free.items())
        if len(free) > 60:
            free = f"{len(self.free)} parameters"
        return (f"OrnithopterOptimum({self.status}, {self.iterations} iterations, "
                f"objective {self.objective:.4g} (from {self.initial_objective:.4g}), {free})")

    @property
    def system(self) -> PeriodicSystem:
        """The model's (physical-time) system at the optimal parameters."""
        return self.model.system_with(**self.free)

    def problem(self):
        """The model's problem with the optimal parameters (``Problem.with_params``)."""
        return self.model.problem.with_params(**self.free)

    def verify(self, **trim_options: Any) -> Trim:
        """An independent multiple-shooting trim (:func:`~.flight.trim.trim`) at the optimal
        parameters, started from the optimal x0: its means and multipliers check the NLP."""
        return trim(self.model, system=self.system, guess=self.x0, **trim_options)


# ----------------------------------------------------------------------------- the problem
class OrnithopterOCP:
    """A periodic optimisation problem on the ornithopter (a layer over ``PeriodicOCP``).

    Parameters
    ----------
    model : Ornithopter
        The vehicle; parameters not in ``free`` keep the model's values.
    free : sequence of str
        Decision parameters (names of ``model.param_names``).
    bounds : mapping name -> (lower, upper), optional
        Bounds of the decision parameters (SI, radians), over :data:`DEFAULT_BOUNDS`. A free
        parameter needs bounds from one of them.
    init : mapping name -> float, optional
        Initial values of decision parameters (default: the model's values, clipped into the
        bounds).
    means : sequence of str
        Cycle means to make available through :meth:`mean` (names of :data:`OUTPUT_NAMES` or
        of ``outputs``). Each adds one quadrature state and one variable.
    outputs : mapping name -> callable, optional
        Extra outputs ``g(t, x, p) -> SX scalar`` with physical time t [s], the state SX
        (U, W, Q, Θ) and a mapping parameter name -> SX (e.g. a custom force or a penalty).
    discretization : Collocation, Shooting, {"collocation", "shooting"} or None
        The transcription (mesh in phase: elements or segments per flapping period). Default
        :data:`NLP_COLLOCATION` (40 Legendre elements of degree 4), which has a cheap exact
        Hessian; ``"shooting"`` is :data:`NLP_SHOOTING` (20 segments of RK4 × 4), few
        variables but second derivatives through the integrator.
    elements, degree : int, optional
        Override the collocation mesh (keywords of earlier versions; see
        :func:`nlp_discretization`).
    segments, integrator, steps_per_segment : optional
        Override the shooting settings (earlier keywords).
    power_smoothing : float
        Width ε [W] of the softplus in the ``positive_power`` output.
    guess : array (4,), optional
        A state near the orbit at t = 0 at the initial parameters (default: the averaged
        equilibrium, :func:`~.flight.trim.trim_guess`).

    Raises
    ------
    InputError
        Unknown or duplicate decision parameter or output name, missing bounds, an initial
        value outside its bounds.
    ConvergenceError
        No initial orbit at the initial parameter values.
    """

    def __init__(self, model: Ornithopter, *, free: Sequence[str],
                 bounds: Mapping[str, tuple[float, float]] | None = None,
                 init: Mapping[str, float] | None = None,
                 means: Sequence[str] = ("Xdot", "Zdot", "airspeed"),
                 outputs: Mapping[str, Callable] | None = None,
                 discretization: Discretization | str | None = None,
                 elements: int | None = None, degree: int | None = None,
                 segments: int | None = None, integrator: str | None = None,
                 steps_per_segment: int | None = None, power_smoothing: float = 0.05,
                 guess: Sequence[float] | np.ndarray | None = None) -> None:
        started = time.perf_counter()
        if not isinstance(model, Ornithopter):
            raise InputError(f"model: expected an Ornithopter, got {type(model).__name__}")
        disc = nlp_discretization(discretization, elements=elements, degree=degree,
                                  segments=segments, integrator=integrator,
                                  steps_per_segment=steps_per_segment)
        # The initial orbit is always found by collocation (on the NLP's mesh if it is one).
        mesh = disc if isinstance(disc, Collocation) else NLP_COLLOCATION
        self.discretization = disc
        if not (np.isfinite(power_smoothing) and power_smoothing > 0):
            raise InputError(f"power_smoothing: expected a positive width in W, "
                             f"got {power_smoothing!r}")
        self.model = model
        names = list(model.param_names)
        free = tuple(free)
        if not free:
            raise InputError("free: give at least one decision parameter")
        unknown = [n for n in free if n not in names]
        if unknown:
            raise InputError(f"free: unknown parameter(s) {unknown}; parameters are {names}")
        if len(set(free)) != len(free):
            raise InputError(f"free: duplicate names in {list(free)}")
        merged = dict(DEFAULT_BOUNDS)
        for k, v in (bounds or {}).items():
            if k not in names:
                raise InputError(f"bounds: unknown parameter {k!r}; parameters are {names}")
            lo, hi = (float(v[0]), float(v[1]))
            if not lo < hi:
                raise InputError(f"bounds[{k!r}]: expected lower < upper, got {lo}, {hi}")
            merged[k] = (lo, hi)
        missing = [n for n in free if n not in merged]
        if missing:
            raise InputError(f"bounds: no bounds for decision parameter(s) {missing}; give them "
                             "in `bounds` (SI units, radians)")
        self.free = free
        self.bounds = {n: merged[n] for n in free}
        base = dict(zip(names, (float(v) for v in model.p_values), strict=True))
        for k in init or {}:
            if k not in free:
                raise InputError(f"init: {k!r} is not a decision parameter (free: {list(free)})")
        self.initial: dict[str, float] = {}
        for n in free:
            lo, hi = self.bounds[n]
            if init and n in init:
                v = float(init[n])
                slack = 1e-6 * (hi - lo)  # IPOPT's relaxed bounds: accept its own optima
                if not lo - slack <= v <= hi + slack:
                    raise InputError(f"init[{n!r}] = {v} outside its bounds [{lo}, {hi}]")
                v = min(max(v, lo), hi)
            else:
                v = float(np.clip(base[n], lo, hi))
            self.initial[n] = v
        self._base = base
        self._scale = {n: max(abs(self.bounds[n][0]), abs(self.bounds[n][1]), 1e-12)
                       for n in free}
        self.power_smoothing = float(power_smoothing)

        # --- symbolic outputs g(t, x, p) of the model (full p, physical time) ---------------
        out_fns = dict(outputs or {})
        clash = [k for k in out_fns if k in OUTPUT_NAMES]
        if clash:
            raise InputError(f"outputs: names {clash} are built-in outputs")
        means = tuple(means)
        bad = [k for k in means if k not in OUTPUT_NAMES and k not in out_fns]
        if bad:
            raise InputError(f"means: unknown output(s) {bad}; built-in outputs are "
                             f"{list(OUTPUT_NAMES)}, extra ones come from `outputs`")
        if len(set(means)) != len(means):
            raise InputError(f"means: duplicate names in {list(means)}")
        self._out_fns = out_fns
        self.means_declared = means

        # --- reduced phase-time system --------------------------------------------------
        t, x, p = model.t, model.x, model.p
        idx = [names.index(n) for n in free]
        fixed = [i for i in range(len(names)) if i not in idx]
        self._xi = ca.SX.sym("xi", len(free))  # scaled decision parameters
        p_free = ca.vertcat(*[p[i] for i in idx])
        p_fixed = ca.vertcat(*[p[i] for i in fixed])
        fixed_vals = ca.DM([float(model.p_values[i]) for i in fixed])
        scaled = ca.vertcat(*[self._scale[n] * self._xi[k] for k, n in enumerate(free)])
        tau = ca.SX.sym("tau")
        freq = p[names.index("frequency")]
        self._tau = tau

        def to_phase(expr: ca.SX) -> ca.SX:
            e = ca.substitute(expr, t, tau / freq)
            return ca.substitute(ca.substitute(e, p_fixed, fixed_vals), p_free, scaled)

        self._to_phase = to_phase
        ode = to_phase(model.system.ode / freq)
        self._ode4 = ode
        q = ca.SX.sym("q", len(means))
        mu = ca.SX.sym("mu", len(means))
        g_means = ca.vertcat(*[self._output(n) for n in means]) if means else ca.SX(0, 1)
        self._g_means = g_means
        sys_aug = PeriodicSystem(
            x=ca.vertcat(x, q), ode=ca.vertcat(ode, g_means - mu), t=tau,
            p=ca.vertcat(self._xi, mu), p_values=np.zeros(len(free) + len(means)), period=1.0,
            state_names=[*STATE_NAMES, *(f"int_{n}" for n in means)],
            param_names=[*free, *(f"mean_{n}" for n in means)], name="ornithopter_phase")
        self._sys4 = PeriodicSystem(x=x, ode=ode, t=tau, p=self._xi,
                                    p_values=self._xi_values(self.initial), period=1.0,
                                    state_names=list(STATE_NAMES), param_names=list(free),
                                    name="ornithopter_phase4")

        # --- initial orbit at the initial parameter values ------------------------------
        g0 = self._initial_guess(guess)
        # On the NLP's own (fixed) mesh: no adaptation.
        fixed = mesh.with_(refine=False)
        orb = find_periodic_orbit_collocation(self._sys4, g0, discretization=fixed)
        if not orb.converged:
            # The ornithopter's own trim (its guesses and numerics); then collocation from it.
            tr = trim(model, system=model.system_with(**self.initial), guess=g0)
            if tr.converged:
                orb = find_periodic_orbit_collocation(self._sys4, tr.orbit.x0,
                                                      discretization=fixed)
        if not orb.converged:
            raise ConvergenceError(f"no initial orbit at the initial parameter values "
                                   f"{self.initial}: {orb.message}", orb)
        self.initial_orbit = orb
        mean0, q_nodes, q_coll = self._quadrature_guess(orb, g_means)
        self.initial_means = dict(zip(means, (float(v) for v in mean0), strict=True))
        p_aug = np.concatenate([self._xi_values(self.initial), mean0])
        sys_aug = sys_aug.replace(p_values=p_aug)
        self.system = sys_aug
        self._ocp = _periodic_ocp(sys_aug, disc)
        if isinstance(disc, Collocation):
            nodes = np.concatenate([orb.nodes, q_nodes], axis=1)
            aug = dataclasses.replace(
                orb, system=sys_aug, x0=nodes[0], nodes=nodes, p_values=p_aug,
                collocation_states=np.concatenate([orb.collocation_states, q_coll], axis=2))
            self._ocp.set_initial(aug, trim=False)
        else:
            self._ocp.set_initial(np.concatenate([orb.x0, np.zeros(len(means))]), trim=False)
        self._xi_sym = [self._ocp.parameter(n, lower=self.bounds[n][0] / self._scale[n],
                                            upper=self.bounds[n][1] / self._scale[n],
                                            init=self.initial[n] / self._scale[n])
                        for n in free]
        self._mu_sym = {n: self._ocp.parameter(f"mean_{n}", init=float(v))
                        for n, v in zip(means, mean0, strict=True)}
        if means:
            self._ocp.subject_to(self._ocp.state(0)[4:] == 0)
        self._objective_set = False
        self.setup_time = time.perf_counter() - started

    # ------------------------------------------------------------------ helpers
    def _xi_values(self, values: Mapping[str, float]) -> np.ndarray:
        return np.array([values[n] / self._scale[n] for n in self.free])

    def _initial_guess(self, guess) -> np.ndarray:
        if guess is not None:
            return self.model.system.check_state(guess, "guess")
        g, _ = trim_guess(self.model, system=self.model.system_with(**self.initial))
        return g

    def _output(self, name: str) -> ca.SX:
        """Output ``name`` as an SX expression of (τ, x, scaled decision parameters)."""
        m = self.model
        t, x, p = m.t, m.x, m.p
        if name in STATE_NAMES:
            e = x[STATE_NAMES.index(name)]
        elif name in _FLIGHT_PATH:
            e = m.flight_path(t, x, p)[_FLIGHT_PATH.index(name)]
        elif name in _POWER:
            e = m.power(t, x, p)[_POWER.index(name)]
        elif name == "positive_power":
            e = softplus(m.power(t, x, p)[0], self.power_smoothing)
        elif name in LOAD_NAMES:
            e = m.loads(t, x, p)[LOAD_NAMES.index(name)]
        elif name in self._out_fns:
            pd = {n: p[i] for i, n in enumerate(m.param_names)}
            e = ca.SX(self._out_fns[name](t, x, pd))
            if e.numel() != 1:
                raise InputError(f"outputs[{name!r}]: expected a scalar, got shape {e.shape}")
        else:
            raise InputError(f"unknown output {name!r}; built-in outputs are "
                             f"{list(OUTPUT_NAMES)}, extra ones come from `outputs`")
        return self._to_phase(ca.SX(e))

    def _quadrature_guess(self, orb: CollocationOrbit, g: ca.SX
                          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Means and quadrature states q on the collocation mesh of ``orb`` (exact for the
        discretisation: q solves the collocation equations of dq/dτ = g − μ with q(0) = 0)."""
        m = g.numel()
        n_el, d = orb.elements, orb.degree
        if m == 0:
            return np.zeros(0), np.zeros((n_el, 0)), np.zeros((n_el, d, 0))
        cs = collocation_scheme(d, orb.scheme)
        gf = ca.Function("g", [self._tau, self.model.x, self._xi], [g]).map(n_el * d)
        vals = np.asarray(gf(orb.collocation_times.reshape(1, -1),
                             orb.collocation_states.reshape(-1, 4).T, self._sys4.p_values))
        vals = vals.reshape(m, n_el, d)
        hs = np.diff(orb.times)  # element lengths (a non-uniform mesh too)
        mean = np.einsum("kid,d,i->k", vals, cs.B, hs) / orb.period
        a = cs.C[1:, :].T
        q_nodes = np.zeros((n_el, m))
        q_coll = np.zeros((n_el, d, m))
        start = np.zeros(m)
        for i in range(n_el):
            q_nodes[i] = start
            rhs = hs[i] * (vals[:, i, :].T - mean) - np.outer(cs.C[0, :], start)
            q_coll[i] = np.linalg.solve(a, rhs)
            start = cs.D[0] * start + cs.D[1:] @ q_coll[i]
        return mean, q_nodes, q_coll

    # ------------------------------------------------------------------ symbols
    @property
    def base_values(self) -> Mapping[str, float]:
        """Every parameter's value before optimisation (SI), free or fixed, by name."""
        return MappingProxyType(self._base)

    @property
    def ocp(self) -> PeriodicOCP:
        """The underlying :class:`~orni_casadi.optim.PeriodicOCP` (phase time, scaled
        parameters, quadrature states after the 4 vehicle states)."""
        return self._ocp

    def param(self, name: str) -> ca.MX:
        """A model parameter (SI, radians) as MX: the decision variable (scaled back) or a
        constant for a parameter that is not free.

        Parameters
        ----------
        name : str
            One of ``model.param_names``.

        Returns
        -------
        casadi.MX
        """
        if name in self.free:
            k = self.free.index(name)
            return self._scale[name] * self._xi_sym[k]
        if name not in self._base:
            raise InputError(f"unknown parameter {name!r}; parameters are "
                             f"{list(self.model.param_names)}")
        return ca.MX(self._base[name])

    def mean(self, name: str) -> ca.MX:
        """Cycle mean of a declared output (a decision variable tied to the orbit).

        Parameters
        ----------
        name : str
            An output declared in ``means``.

        Returns
        -------
        casadi.MX
        """
        if name not in self._mu_sym:
            raise InputError(f"mean: {name!r} was not declared in `means` "
                             f"(declared: {list(self.means_declared)})")
        return self._mu_sym[name]

    def mean_flight_path_angle(self) -> ca.MX:
        """atan2(mean Ż, mean Ẋ) [rad] (needs ``Xdot`` and ``Zdot`` among the means)."""
        return ca.atan2(self.mean("Zdot"), self.mean("Xdot"))

    def state(self, k: int = 0) -> ca.MX:
        """(U, W, Q, Θ) at node k, i.e. at t = k/(N f) [SI].

        Parameters
        ----------
        k : int
            Node index (element or segment boundary).

        Returns
        -------
        casadi.MX (4, 1)
        """
        return self._ocp.state(k)[:4]

    def path(self, name: str) -> ca.MX:
        """An output (built-in or from ``outputs``) at every node, for path constraints
        (e.g. ``ocp.path("airspeed") >= 3``).

        Parameters
        ----------
        name : str
            A name of :data:`OUTPUT_NAMES` or of ``outputs``.

        Returns
        -------
        casadi.MX (1, N)
        """
        g = self._output(name)
        fn = ca.Function(f"path_{name}", [self._tau, self.model.x, self._xi], [g])
        n_nodes = self._ocp.N
        tk = ca.DM(np.arange(n_nodes) / n_nodes).T
        xi = ca.vertcat(*self._xi_sym)
        return fn.map(n_nodes)(tk, self._ocp.nodes[:4, :], xi)

    def monodromy(self) -> ca.MX:
        """The vehicle's monodromy matrix (4 × 4, over U, W, Q, Θ at t = 0), exact for the
        discretisation (lifted products, see :meth:`PeriodicOCP.monodromy`)."""
        return self._ocp.monodromy()[:4, :4]

    def stability_constraint(self, max_radius: float = 1.0, *, margin: float = 0.0) -> ca.MX:
        """Every Floquet multiplier |μ| ≤ ``max_radius`` (smooth, exact: Cayley transform and
        Liénard–Chipart conditions of the characteristic polynomial; see
        :mod:`orni_casadi.optim.stability`).

        Parameters
        ----------
        max_radius : float
            Bound on the multipliers' moduli.
        margin : float
            The conditions are imposed as g ≥ ``margin``.

        Returns
        -------
        casadi.MX
            The condition vector g.
        """
        if not (np.isfinite(max_radius) and max_radius > 0):
            raise InputError(f"max_radius: expected a positive number, got {max_radius!r}")
        g = spectral_radius_conditions(self.monodromy(), float(max_radius))
        self._ocp.subject_to(g >= margin)
        return g

    def multiplier_errors(self, targets: Sequence[complex]) -> ca.MX:
        """Smooth relative distances of the multipliers to ``targets`` (first order), see
        :func:`multiplier_residuals`.

        Parameters
        ----------
        targets : sequence of 4 complex
            Target multipliers (complex ones in conjugate pairs).

        Returns
        -------
        casadi.MX (4, 1)
            A function of the monodromy matrix.
        """
        return multiplier_residuals(charpoly_coefficients(self.monodromy()), targets)

    def subject_to(self, *constraints: Any) -> None:
        """Add constraints (as :meth:`PeriodicOCP.subject_to`)."""
        self._ocp.subject_to(*constraints)

    def bounded(self, lower: Any, expr: ca.MX, upper: Any):
        """``lower <= expr <= upper`` for :meth:`subject_to`.

        Parameters
        ----------
        lower, upper : float or casadi.MX
            The bounds (``-inf``/``inf`` for one-sided).
        expr : casadi.MX
            The bounded expression.

        Returns
        -------
        casadi.MX
        """
        return self._ocp.bounded(lower, expr, upper)

    def minimize(self, expr: ca.MX | float) -> None:
        """Set the scalar objective.

        Parameters
        ----------
        expr : casadi.MX or float
            The objective to minimise.
        """
        self._ocp.minimize(expr)
        self._objective_set = True

    def least_change(self, reference: Mapping[str, float] | None = None) -> ca.MX:
        """Σ ((p − p_ref)/(upper − lower))² over the decision parameters (dimensionless).

        Parameters
        ----------
        reference : mapping name -> float, optional
            p_ref of some decision parameters (default: their initial values).

        Returns
        -------
        casadi.MX
        """
        ref = dict(self.initial)
        for k, v in (reference or {}).items():
            if k not in self.free:
                raise InputError(f"reference: {k!r} is not a decision parameter")
            ref[k] = float(v)
        out = ca.MX(0)
        for n in self.free:
            lo, hi = self.bounds[n]
            out += ((self.param(n) - ref[n]) / (hi - lo)) ** 2
        return out

    # ------------------------------------------------------------------ solve
    def solve(self, *, ipopt_options: Mapping[str, Any] | None = None,
              raise_on_failure: bool = True) -> OrnithopterOptimum:
        """Solve with IPOPT (exact Hessian).

        Parameters
        ----------
        ipopt_options : mapping, optional
            IPOPT options over the defaults ``tol`` 1e-9, ``max_iter`` 200.
        raise_on_failure : bool
            Raise :class:`SolverError` when IPOPT does not report success (default True).

        Returns
        -------
        OrnithopterOptimum

        Raises
        ------
        SolverError
            IPOPT failed (``raise_on_failure=True``); the message and ``.status`` carry IPOPT's
            ``return_status`` (e.g. ``Infeasible_Problem_Detected``).
        """
        ip = {"tol": 1e-9, "max_iter": 200}
        ip.update(ipopt_options or {})
        res = self._ocp.solve(ipopt_options=ip)
        xi = res.p_values[: len(self.free)]
        # IPOPT relaxes simple bounds by ~1e-8 (bound_relax_factor): clip back into them.
        free = {n: float(np.clip(self._scale[n] * xi[k], *self.bounds[n]))
                for k, n in enumerate(self.free)}
        means = {n: float(res.params[f"mean_{n}"]) for n in self.means_declared}
        params = dict(self._base)
        params.update(free)
        out = OrnithopterOptimum(
            model=self.model, free=free, initial=dict(self.initial), params=params,
            means=means, x0=res.x0[:4].copy(), period=1.0 / params["frequency"],
            objective=res.objective, initial_objective=res.initial_objective,
            status=res.status, success=res.success, iterations=res.iterations,
            constraint_violation=res.constraint_violation, solve_time=res.solve_time,
            setup_time=self.setup_time, ocp=res)
        if raise_on_failure and not res.success:
            raise SolverError(f"ornithopter optimisation failed: {res.message}", res.status)
        return out


def multiplier_residuals(coeffs: Any, targets: Sequence[complex]) -> Any:
    """First-order relative distances of the roots of a polynomial to target roots.

    With p(z) = z^n + c_1 z^{n−1} + … + c_n (``coeffs`` = [1, c_1, …, c_n], e.g. the
    characteristic polynomial det(zI − M) of a monodromy matrix from
    :func:`~orni_casadi.optim.charpoly_coefficients`) and p*(z) = Π (z − λ_i), the root of p
    near λ_i is λ_i + δ_i with δ_i ≈ −p(λ_i)/p*'(λ_i). Returned: δ_i/λ_i for each real target,
    and Re, Im of δ_i/λ_i for one member of each complex-conjugate pair (n values in all).
    Linear in the coefficients — exact derivatives, no eigenvalue sorting — and zero exactly
    when the roots equal the targets. Needs distinct, non-zero targets.

    Parameters
    ----------
    coeffs : array (n + 1,) or casadi column
        Monic coefficients, highest power first.
    targets : n complex
        Target roots (complex ones in conjugate pairs).

    Returns
    -------
    ndarray or casadi expression, (n,)
    """
    lam = np.asarray(targets, dtype=complex).ravel()
    numeric = isinstance(coeffs, (np.ndarray, list, tuple))
    c = ca.DM(np.asarray(coeffs, dtype=float)) if numeric else coeffs
    n = lam.size
    if c.numel() != n + 1:
        raise InputError(f"targets: expected {c.numel() - 1} targets, got {n}")
    if np.any(lam == 0) or len(set(np.round(lam, 12))) != n:
        raise InputError(f"targets: expected distinct non-zero roots, got {lam}")
    dp = np.polyder(np.poly(lam))
    rows: list[np.ndarray] = []
    for li in lam:
        if li.imag < -1e-12 and np.any(np.abs(lam - np.conj(li)) < 1e-12):
            continue  # the conjugate's residual carries the same information
        w = -np.array([li ** (n - k) for k in range(n + 1)]) / (np.polyval(dp, li) * li)
        rows.append(w.real)
        if abs(li.imag) > 1e-12:
            rows.append(w.imag)
    if len(rows) != n:
        raise InputError(f"targets: complex roots must come in conjugate pairs, got {lam}")
    out = ca.mtimes(ca.DM(np.array(rows)), c)
    return np.asarray(ca.DM(out)).ravel() if numeric else out


