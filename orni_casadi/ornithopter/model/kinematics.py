"""Prescribed wing kinematics: flapping angle φ(t) and twist η(r, t), as CasADi expressions.

A kinematics component declares the parameter names it reads and returns φ (a scalar) and η at
a vector of span fractions s = r/R. Time is explicit, so the vehicle model is a system forced with
the flapping period 1/f. The time derivatives φ̇, φ̈, η̇, η̈ are taken by algorithmic
differentiation with respect to t (:meth:`Kinematics.evaluate`), so a new component only has to
write the angles.

Signs (body axes x forward, y right, z down; right wing):
φ is the dihedral (flapping) angle, positive with the wing tip *up*; η is the section twist about
the quarter-chord line, positive *nose up*. With these signs, nose-down twist on the downstroke
(φ̇ < 0), the thrust-producing phase, is φ_η0 = +π/2 in :class:`SinusoidalKinematics`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass

import casadi as ca

from ...errors import InputError

__all__ = ["HarmonicKinematics", "Kinematics", "SinusoidalKinematics", "WingMotion",
           "kinematics_from_spec"]


@dataclass(frozen=True, eq=False)
class WingMotion:
    """Wing angles and their time derivatives (SX).

    ``phi``, ``phi_dot``, ``phi_ddot``: scalar flapping angle [rad], rate [rad/s], acceleration
    [rad/s²]. ``eta``, ``eta_dot``, ``eta_ddot``: twist at each span fraction (column, one entry
    per strip) [rad], [rad/s], [rad/s²].
    """

    phi: ca.SX
    phi_dot: ca.SX
    phi_ddot: ca.SX
    eta: ca.SX
    eta_dot: ca.SX
    eta_ddot: ca.SX


class Kinematics(ABC):
    """A prescribed-kinematics component (base class).

    Subclasses set :attr:`param_names` (every name must be an entry of the model's ``p``; all
    components read ``"frequency"`` [Hz]) and implement :meth:`angles`.
    """

    #: Names of the parameters (entries of ``p``) the component reads.
    param_names: tuple[str, ...] = ("frequency",)

    @abstractmethod
    def angles(self, t: ca.SX, s: ca.SX, p: Mapping[str, ca.SX]) -> tuple[ca.SX, ca.SX]:
        """φ(t) [rad] (scalar) and η(s, t) [rad] (same shape as ``s``).

        Parameters
        ----------
        t : casadi.SX
            Time [s] (a scalar symbol).
        s : casadi.SX
            Span fractions r/R ∈ [0, 1], a column.
        p : mapping name -> casadi.SX
            The model parameters by name.
        """

    def evaluate(self, t: ca.SX, s: ca.SX, p: Mapping[str, ca.SX]) -> WingMotion:
        """Angles and their first and second time derivatives (AD in ``t``).

        Parameters
        ----------
        t : casadi.SX
            Time [s] (a scalar symbol).
        s : casadi.SX
            Span fractions r/R ∈ [0, 1], a column.
        p : mapping name -> casadi.SX
            The model parameters by name (must hold :attr:`param_names`).

        Returns
        -------
        WingMotion
        """
        missing = [n for n in self.param_names if n not in p]
        if missing:
            raise InputError(f"{type(self).__name__}: parameters {missing} are not in p")
        phi, eta = self.angles(t, s, p)
        phi_dot = ca.jacobian(phi, t)
        eta_dot = ca.jacobian(eta, t)
        return WingMotion(phi, phi_dot, ca.jacobian(phi_dot, t), eta, eta_dot,
                          ca.jacobian(eta_dot, t))

    @staticmethod
    def omega(p: Mapping[str, ca.SX]) -> ca.SX:
        """Flapping circular frequency ω = 2πf [rad/s].

        Parameters
        ----------
        p : mapping name -> casadi.SX
            The model parameters by name (``frequency`` [Hz]).

        Returns
        -------
        casadi.SX
        """
        return 2.0 * ca.pi * p["frequency"]


class SinusoidalKinematics(Kinematics):
    """Dietl & Garcia Eq. (1)–(2).

    φ(t) = C_h cos(ωt) + φ0,  η(r, t) = C_t (r/R) cos(ωt + φ_η0),  ω = 2πf.

    Parameters read: ``frequency`` [Hz], ``C_h``, ``phi0``, ``C_t``, ``phi_eta0`` [rad].
    """

    param_names = ("frequency", "C_h", "phi0", "C_t", "phi_eta0")

    def angles(self, t, s, p):
        wt = self.omega(p) * t
        phi = p["C_h"] * ca.cos(wt) + p["phi0"]
        eta = p["C_t"] * s * ca.cos(wt + p["phi_eta0"])
        return phi, eta


class HarmonicKinematics(Kinematics):
    """Fourier-series kinematics (the extension point for optimal kinematics).

    φ(t) = φ0 + Σ_k [a_k cos(kωt) + b_k sin(kωt)],
    η(r, t) = (r/R) {η̄ + Σ_k [c_k cos(kωt) + d_k sin(kωt)]},

    with parameters ``phi0``, ``phi_cos_k`` = a_k, ``phi_sin_k`` = b_k, ``eta_mean`` = η̄,
    ``eta_cos_k`` = c_k, ``eta_sin_k`` = d_k [rad], k = 1 … n. The sinusoidal case is
    a_1 = C_h, c_1 = C_t cos φ_η0, d_1 = −C_t sin φ_η0.

    Parameters
    ----------
    n_phi, n_eta : int
        Number of harmonics of φ and of η.
    """

    def __init__(self, n_phi: int, n_eta: int) -> None:
        if n_phi < 0 or n_eta < 0:
            raise InputError(f"HarmonicKinematics: expected n_phi, n_eta >= 0, got {n_phi}, "
                             f"{n_eta}")
        self.n_phi = int(n_phi)
        self.n_eta = int(n_eta)
        names = ["frequency", "phi0"]
        names += [f"phi_cos_{k}" for k in range(1, n_phi + 1)]
        names += [f"phi_sin_{k}" for k in range(1, n_phi + 1)]
        names += ["eta_mean"]
        names += [f"eta_cos_{k}" for k in range(1, n_eta + 1)]
        names += [f"eta_sin_{k}" for k in range(1, n_eta + 1)]
        self.param_names = tuple(names)

    def angles(self, t, s, p):
        wt = self.omega(p) * t
        phi = p["phi0"]
        for k in range(1, self.n_phi + 1):
            phi = phi + p[f"phi_cos_{k}"] * ca.cos(k * wt) + p[f"phi_sin_{k}"] * ca.sin(k * wt)
        tip = p["eta_mean"]
        for k in range(1, self.n_eta + 1):
            tip = tip + p[f"eta_cos_{k}"] * ca.cos(k * wt) + p[f"eta_sin_{k}"] * ca.sin(k * wt)
        return phi, s * tip


def kinematics_from_spec(kind: str, values: Mapping[str, float]) -> Kinematics:
    """The component matching a problem file's ``[kinematics].type`` and its values.

    Parameters
    ----------
    kind : {"sinusoidal", "harmonic"}
        The ``[kinematics].type``.
    values : mapping name -> float
        The kinematic parameters (SI, radians), e.g. ``Problem.kinematics.values``.

    Returns
    -------
    Kinematics
    """
    if kind == "sinusoidal":
        return SinusoidalKinematics()
    if kind == "harmonic":
        n_phi = sum(1 for k in values if k.startswith("phi_cos_"))
        n_eta = sum(1 for k in values if k.startswith("eta_cos_"))
        return HarmonicKinematics(n_phi, n_eta)
    raise InputError(f"kinematics type: expected 'sinusoidal' or 'harmonic', got {kind!r}")
