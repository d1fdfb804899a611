"""Discrete-time periodic linearisation about a periodic orbit (Dietl & Garcia, Eq. 31–34).

The inputs u are chosen parameters of the system, held constant over each shooting segment
(zero-order hold per segment) and perturbed about their trim values. Around the orbit,

    δx_{k+1} = A_k δx_k + B_k δu_k,   A_k = M(k) = ∂x̃_{k+1}/∂x_k,   B_k = G(k) = ∂x̃_{k+1}/∂u,

periodic with the number of segments N (Eq. 34). Both come from AD through the same segment
integrator that found the orbit, all segments in one mapped CasADi Function.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..discretization import Shooting
from ..errors import InputError
from ..orbits.base import Orbit, as_orbit

__all__ = ["PeriodicLinearization", "linearize_periodic"]


@dataclass(frozen=True, eq=False)
class PeriodicLinearization:
    """The linear periodic discrete-time system δx_{k+1} = A_k δx_k + B_k δu_k.

    Attributes
    ----------
    A : ndarray (N, n, n)
        State transition matrices M(k) of the segments.
    B : ndarray (N, n, m)
        Input matrices G(k): sensitivity of the segment end to the inputs held over segment k.
    input_names : tuple of str
        Names of the inputs (system parameters), in the column order of ``B``.
    u_trim : ndarray (m,)
        Trim values of the inputs (the orbit's parameter values).
    x_trim : ndarray (N, n)
        Orbit node states x*_k (the linearisation points).
    times : ndarray (N + 1,)
        Node times t_k.
    period : float
        Period T of the orbit.
    state_names : tuple of str
        Names of the states (rows of ``A``).
    orbit : PeriodicOrbit
        The shooting orbit the matrices were taken on (a collocation orbit's shooting view).
    """

    A: np.ndarray
    B: np.ndarray
    input_names: tuple[str, ...]
    input_indices: tuple[int, ...]
    u_trim: np.ndarray
    x_trim: np.ndarray
    times: np.ndarray
    period: float
    state_names: tuple[str, ...]
    orbit: Orbit | None = None

    def __repr__(self) -> str:
        n_seg, n, m = self.B.shape
        return (f"PeriodicLinearization({n_seg} steps per period, n={n}, m={m}, "
                f"inputs={list(self.input_names)}, T={self.period:.6g})")

    @property
    def segments(self) -> int:
        """Number of steps per period N."""
        return self.A.shape[0]

    @property
    def monodromy(self) -> np.ndarray:
        """A_{N-1} ⋯ A_0, the monodromy matrix of the orbit (Eq. 30)."""
        m = np.eye(self.A.shape[1])
        for a in self.A:
            m = a @ m
        return m


def linearize_periodic(orbit: Orbit, inputs: Sequence[str], *,
                       discretization: Shooting | None = None) -> PeriodicLinearization:
    """Periodic discrete-time linearisation of ``orbit`` with respect to parameters ``inputs``.

    Parameters
    ----------
    orbit : Orbit
        A converged orbit of a system whose parameters include ``inputs``. A shooting orbit is
        linearised on its own grid; any other orbit (collocation) through its shooting view
        (:meth:`~orni_casadi.orbits.Orbit.shooting_view`), on ``Shooting()`` (20 segments)
        unless ``discretization`` says otherwise.
    inputs : sequence of str
        Parameter names used as control inputs (held constant over each segment).
    discretization : Shooting, optional
        The grid of the linearisation (default: the orbit's own shooting grid, else
        ``Shooting()``).
    """
    orbit = as_orbit(orbit, converged=True)
    if isinstance(inputs, str):
        inputs = [inputs]
    inputs = list(inputs)
    if not inputs:
        raise InputError("inputs: give at least one parameter name")
    if len(set(inputs)) != len(inputs):
        raise InputError(f"inputs: duplicate names in {inputs}")
    idx = orbit.system.param_index(inputs)
    orbit = orbit.shooting_view(discretization)
    if not orbit.converged:
        raise InputError(f"orbit: its shooting view did not converge ({orbit.message}); "
                         "give another discretization=")
    system = orbit.system
    smap = orbit.segment_map
    n_seg, n, m = orbit.segments, system.n_x, len(idx)
    psens = system.cached(("linearize_periodic.psens_map", smap.method, smap.steps,
                           smap.compiled, tuple(idx), n_seg),
                          lambda: smap.flow_param_sens(idx).map(n_seg))
    h = orbit.period / n_seg
    _xf, a, b = psens(orbit.nodes.T, orbit.times[:-1][None, :], h, orbit.p_values)
    a = np.asarray(a).reshape(n, n_seg, n).transpose(1, 0, 2)
    b = np.asarray(b).reshape(n, n_seg, m).transpose(1, 0, 2)
    return PeriodicLinearization(
        A=a, B=b, input_names=tuple(inputs), input_indices=tuple(idx),
        u_trim=np.asarray(orbit.p_values)[idx].copy(), x_trim=orbit.nodes.copy(),
        times=orbit.times.copy(), period=orbit.period, state_names=tuple(system.state_names),
        orbit=orbit,
    )
