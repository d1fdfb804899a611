"""Finite-horizon time-varying LQR along a non-periodic trajectory (tracking a manoeuvre).

Along a trajectory x*_j of segments j = 0 … N−1 (parameters p*_j held over each segment), the
linearisation δx_{j+1} = A_j δx_j + B_j δu_j has A_j = ∂x_{j+1}/∂x_j and B_j = ∂x_{j+1}/∂u_j
(the chosen inputs, parameters held over the segment) by AD through the segment map, all
segments in one mapped Function. The gains minimise

    δx_Nᵀ P_N δx_N + Σ_j (δx_jᵀ Q δx_j + δu_jᵀ R δu_j)

by the backward Riccati recursion K_j = (R + B_jᵀ P_{j+1} B_j)⁻¹ B_jᵀ P_{j+1} A_j,
P_j = Q + A_jᵀ P_{j+1} (A_j − B_j K_j). A terminal cost P_N from the target orbit's periodic
LQR (its P at the phase where the trajectory ends) makes the hand-over to that controller
consistent: the finite-horizon gains are then those of the infinite-horizon problem that
continues with the periodic LQR after the trajectory.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..integrators import segment_map
from ..system import PeriodicSystem

__all__ = ["TVLQRResult", "TrackingSimulation", "TrajectoryLinearization",
           "linearize_trajectory", "simulate_tracking", "tvlqr"]


@dataclass(frozen=True, eq=False)
class TrajectoryLinearization:
    """δx_{j+1} = A_j δx_j + B_j δu_j along a trajectory.

    Attributes
    ----------
    A : ndarray (N, n, n)
        Segment transition matrices.
    B : ndarray (N, n, m)
        Input matrices (inputs held over the segment).
    x_ref : ndarray (N + 1, n)
        The trajectory's node states.
    u_ref : ndarray (N, m)
        The inputs' values along it.
    params : ndarray (N, n_p)
        All parameters over each segment.
    t_starts : ndarray (N,)
        Segment start times (integration time of ``system``).
    h : float
        Segment length.
    input_names : tuple of str
        The inputs (parameters of ``system``).
    input_indices : tuple of int
        Their positions in ``system.p``.
    system : PeriodicSystem
        The system integrated.
    """

    A: np.ndarray
    B: np.ndarray
    x_ref: np.ndarray
    u_ref: np.ndarray
    params: np.ndarray
    t_starts: np.ndarray
    h: float
    input_names: tuple[str, ...]
    input_indices: tuple[int, ...]
    system: PeriodicSystem
    integrator: str = "rk8"
    steps: int | None = None

    def __repr__(self) -> str:
        N, n, m = self.B.shape
        return f"TrajectoryLinearization({N} steps, n={n}, m={m}, inputs={list(self.input_names)})"


@dataclass(frozen=True, eq=False)
class TVLQRResult:
    """Gains K_j (N, m, n) and cost-to-go P_j (N + 1, n, n) of the finite-horizon LQR."""

    K: np.ndarray
    P: np.ndarray

    def __repr__(self) -> str:
        N, m, n = self.K.shape
        return (f"TVLQRResult({N} steps, gains {m}x{n}, "
                f"max |K| {float(np.max(np.abs(self.K))):.3g})")


@dataclass(frozen=True, eq=False)
class TrackingSimulation:
    """A nonlinear simulation under u_j = u*_j − K_j (x_j − x*_j), sampled at the nodes.

    Attributes
    ----------
    states : ndarray (N + 1, n)
        x(t_j) (NaN after a divergence).
    inputs : ndarray (N, m)
        Inputs applied (after saturation).
    errors : ndarray (N + 1, n)
        x_j − x*_j.
    diverged : bool
        The error exceeded ``max_error`` or became non-finite.
    saturated_fraction : float
        Share of steps with a saturated input.
    """

    states: np.ndarray
    inputs: np.ndarray
    errors: np.ndarray
    diverged: bool
    saturated_fraction: float

    @property
    def final_error(self) -> float:
        """‖x_N − x*_N‖₂ (inf after a divergence)."""
        e = self.errors[-1]
        return float(np.linalg.norm(e)) if np.all(np.isfinite(e)) else float("inf")

    def __repr__(self) -> str:
        status = "diverged" if self.diverged else "bounded"
        return (f"TrackingSimulation({status}, {self.inputs.shape[0]} steps, "
                f"final |e|={self.final_error:.3g})")


def linearize_trajectory(system: PeriodicSystem, nodes: np.ndarray, t_starts: Sequence[float],
                         h: float, params: np.ndarray, inputs: Sequence[str], *,
                         integrator: str = "rk8", steps: int | None = None
                         ) -> TrajectoryLinearization:
    """Linearise the segment maps along a trajectory in the chosen input parameters.

    Parameters
    ----------
    system : PeriodicSystem
        The system integrated (e.g. a phase-time system).
    nodes : array (N + 1, n)
        Node states of the trajectory.
    t_starts : array (N,)
        Segment start times [integration time of ``system``].
    h : float
        Segment length [integration time].
    params : array (N, n_p)
        Parameters over each segment.
    inputs : sequence of str
        Parameter names perturbed as inputs.
    integrator : {"rk8", "rk4"}
        Segment integrator.
    steps : int, optional
        Integrator steps per segment.

    Returns
    -------
    TrajectoryLinearization
    """
    x = np.asarray(nodes, dtype=float)
    ts = np.asarray(t_starts, dtype=float).ravel()
    P = np.asarray(params, dtype=float)
    N = ts.size
    if isinstance(inputs, str):
        inputs = [inputs]
    inputs = list(inputs)
    if not inputs or len(set(inputs)) != len(inputs):
        raise InputError(f"inputs: expected distinct parameter names, got {inputs}")
    if x.shape != (N + 1, system.n_x) or not np.all(np.isfinite(x)):
        raise InputError(f"nodes: expected finite states of shape ({N + 1}, {system.n_x}), "
                         f"got {x.shape}")
    if P.shape != (N, system.n_p):
        raise InputError(f"params: expected shape ({N}, {system.n_p}), got {P.shape}")
    if not (np.isfinite(h) and h > 0):
        raise InputError(f"h: expected a positive segment length, got {h!r}")
    idx = system.param_index(inputs)
    smap = segment_map(system, integrator, steps)
    fun = system.cached(("linearize_trajectory", smap.method, smap.steps, tuple(idx), N),
                        lambda: smap.flow_param_sens(idx).map(N))
    _xf, a, b = fun(x[:-1].T, ts[None, :], float(h), P.T)
    n, m = system.n_x, len(idx)
    a = np.asarray(a).reshape(n, N, n).transpose(1, 0, 2)
    b = np.asarray(b).reshape(n, N, m).transpose(1, 0, 2)
    return TrajectoryLinearization(A=a, B=b, x_ref=x.copy(), u_ref=P[:, idx].copy(),
                                   params=P.copy(), t_starts=ts.copy(), h=float(h),
                                   input_names=tuple(inputs), input_indices=tuple(idx),
                                   system=system, integrator=smap.method, steps=smap.steps)


def _weights(W: np.ndarray | Sequence, N: int, k: int, name: str) -> np.ndarray:
    w = np.asarray(W, dtype=float)
    if w.ndim == 2:
        w = np.broadcast_to(w, (N, k, k))
    if w.shape != (N, k, k) or not np.all(np.isfinite(w)):
        raise InputError(f"{name}: expected a ({k}, {k}) matrix or ({N}, {k}, {k}) stack")
    return w


def tvlqr(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray, *,
          terminal: np.ndarray | None = None) -> TVLQRResult:
    """Finite-horizon discrete Riccati recursion (backward), gains u_j = −K_j δx_j.

    Parameters
    ----------
    A : array (N, n, n)
        Transition matrices.
    B : array (N, n, m)
        Input matrices.
    Q : array (n, n) or (N, n, n)
        State weight (symmetric positive semi-definite).
    R : array (m, m) or (N, m, m)
        Input weight (symmetric positive definite).
    terminal : array (n, n), optional
        Terminal cost P_N (default Q).

    Returns
    -------
    TVLQRResult
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    if A.ndim != 3 or A.shape[1] != A.shape[2] or B.ndim != 3 or B.shape[:2] != A.shape[:2]:
        raise InputError(f"A/B: expected stacks (N, n, n) and (N, n, m), got {A.shape}, "
                         f"{B.shape}")
    N, n, m = B.shape
    Qs, Rs = _weights(Q, N, n, "Q"), _weights(R, N, m, "R")
    for j in range(N):
        if np.min(np.linalg.eigvalsh(0.5 * (Rs[j] + Rs[j].T))) <= 0:
            raise InputError(f"R: not positive definite at step {j}")
    Pn = Qs[-1] if terminal is None else np.asarray(terminal, dtype=float)
    if Pn.shape != (n, n) or not np.all(np.isfinite(Pn)):
        raise InputError(f"terminal: expected a finite ({n}, {n}) matrix")
    P = np.empty((N + 1, n, n))
    K = np.empty((N, m, n))
    P[N] = 0.5 * (Pn + Pn.T)
    for j in range(N - 1, -1, -1):
        a, b, p = A[j], B[j], P[j + 1]
        K[j] = np.linalg.solve(Rs[j] + b.T @ p @ b, b.T @ p @ a)
        pj = Qs[j] + a.T @ p @ (a - b @ K[j])
        P[j] = 0.5 * (pj + pj.T)
    return TVLQRResult(K=K, P=P)


def simulate_tracking(lin: TrajectoryLinearization, gains: np.ndarray | None,
                      x_start: Sequence[float], *, u_lower: Sequence[float] | None = None,
                      u_upper: Sequence[float] | None = None,
                      disturbance: Callable[[int, np.ndarray], np.ndarray] | None = None,
                      max_error: float = 1e3) -> TrackingSimulation:
    """Fly the trajectory with u_j = u*_j − K_j (x_j − x*_j) on the nonlinear segment maps.

    Parameters
    ----------
    lin : TrajectoryLinearization
        The trajectory and its linearisation (:func:`linearize_trajectory`).
    gains : array (N, m, n) or None
        The gain schedule; None flies the open loop (u = u*).
    x_start : array (n,)
        State at the first node.
    u_lower, u_upper : array (m,), optional
        Actuator limits on the absolute inputs.
    disturbance : callable, optional
        ``disturbance(step, x) -> x`` applied at each node before the control law.
    max_error : float
        An error ‖x − x*‖₂ above this ends the run as diverged.

    Returns
    -------
    TrackingSimulation
    """
    s = lin.system
    N, n, m = lin.B.shape
    if gains is not None:
        gains = np.asarray(gains, dtype=float)
        if gains.shape != (N, m, n):
            raise InputError(f"gains: expected shape ({N}, {m}, {n}), got {gains.shape}")
    lo = np.full(m, -np.inf) if u_lower is None else np.asarray(u_lower, dtype=float)
    hi = np.full(m, np.inf) if u_upper is None else np.asarray(u_upper, dtype=float)
    if lo.shape != (m,) or hi.shape != (m,) or np.any(lo > hi):
        raise InputError(f"u_lower/u_upper: expected {m} values each with lower <= upper")
    x = s.check_state(x_start, "x_start")
    flow = segment_map(s, lin.integrator, lin.steps).flow
    states = np.full((N + 1, n), np.nan)
    errors = np.full((N + 1, n), np.nan)
    inputs = np.full((N, m), np.nan)
    idx = list(lin.input_indices)
    saturated, diverged = 0, False
    for j in range(N + 1):
        if disturbance is not None and j < N:
            x = np.asarray(disturbance(j, x.copy()), dtype=float)
        states[j] = x
        errors[j] = x - lin.x_ref[j]
        if not np.all(np.isfinite(x)) or np.linalg.norm(errors[j]) > max_error:
            diverged = True
            states[j:] = np.nan
            errors[j:] = np.nan
            break
        if j == N:
            break
        u = lin.u_ref[j].copy()
        if gains is not None:
            u = u - gains[j] @ errors[j]
        u_sat = np.clip(u, lo, hi)
        saturated += int(np.any(u_sat != u))
        inputs[j] = u_sat
        p = lin.params[j].copy()
        p[idx] = u_sat
        x = np.asarray(flow(x, lin.t_starts[j], lin.h, p)).reshape(-1)
    return TrackingSimulation(states=states, inputs=inputs, errors=errors, diverged=diverged,
                              saturated_fraction=saturated / max(N, 1))

