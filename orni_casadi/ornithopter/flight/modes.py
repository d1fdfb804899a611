"""Which states a Floquet mode lives in: the rigid body's, the wake's or the separation's.

With the unsteady model (``[aero].model = "wang-unsteady"``) the state vector holds, after
(U, W, Q, Θ), the wake states of every strip and of the tail [m²/s] and the separation states
(dimensionless). A mode's share of each kind is the part of its eigenvector's squared norm in
those states, with every state made an angle first: U/V and W/V (V the mean airspeed),
Q/ω (ω = 2πf the flapping frequency), Θ, the wake states Γ/(π c̄ V) (the circulation of a
thin-airfoil section at that angle of attack), the separation states x·2Δ (the change of angle
of attack that moves the static attached fraction by x where it is steepest, ½/Δ per radian,
Δ the stall half-width). A mode is labelled by its largest share.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model.vehicle import STATE_KINDS, Ornithopter

__all__ = ["ModeShares", "mode_shares", "state_scales"]


@dataclass(frozen=True)
class ModeShares:
    """One mode's ``shares`` of its scaled squared norm by state kind (``"rigid"``,
    ``"wake"``, ``"stall"``; they sum to 1) and its ``label``, the largest."""

    shares: dict[str, float]
    label: str

    def text(self) -> str:
        """``"rigid 97 %"`` (the label and its share)."""
        return f"{self.label} {100 * self.shares[self.label]:.0f} %"


def state_scales(model: Ornithopter, airspeed: float, p: np.ndarray | None = None
                 ) -> np.ndarray:
    """The angle scale of each state (module docstring): x / scale is an angle [rad].

    Parameters
    ----------
    model : Ornithopter
        The vehicle.
    airspeed : float
        The mean airspeed V [m/s].
    p : ndarray, optional
        Parameter values (default ``model.p_values``).
    """
    vals = dict(zip(model.param_names, model.p_values if p is None else p, strict=True))
    omega = 2.0 * np.pi * vals["frequency"]
    cbar = vals["wing_area"] / vals["span"]
    names = model.state_names
    scales = [airspeed, airspeed, omega, 1.0]
    for name, kind in zip(names[4:], model.state_kinds[4:], strict=True):
        if kind == "wake":
            scales.append(np.pi * cbar * airspeed)
        else:  # separation: the wing's or the tail's stall half-width
            width = vals["tail_stall_width" if name.endswith("tail") else "wing_stall_width"]
            scales.append(0.5 / width)
    return np.array(scales)


def mode_shares(model: Ornithopter, modes: np.ndarray, airspeed: float,
                p: np.ndarray | None = None) -> list[ModeShares]:
    """Each mode's shares of the state kinds.

    Parameters
    ----------
    model : Ornithopter
        The vehicle.
    modes : ndarray (n_x, m)
        Eigenvectors in the columns (``FloquetResult.modes``).
    airspeed : float
        Mean airspeed [m/s] of the orbit.
    p : ndarray, optional
        Parameter values.
    """
    v = np.abs(np.asarray(modes) / state_scales(model, airspeed, p)[:, None]) ** 2
    kinds = np.array(model.state_kinds)
    out = []
    for j in range(v.shape[1]):
        total = float(v[:, j].sum()) or 1.0
        shares = {k: float(v[kinds == k, j].sum()) / total for k in STATE_KINDS
                  if np.any(kinds == k)}
        out.append(ModeShares(shares, max(shares, key=shares.get)))
    return out
