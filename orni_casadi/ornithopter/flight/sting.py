"""Sting runs: the body held fixed in a steady stream while the wings flap (the paper's Fig. 2)."""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ...errors import InputError
from ..model.vehicle import Ornithopter

__all__ = ["STING_SETTLING_PERIODS", "StingRun", "sting_run"]


@dataclass(frozen=True, eq=False)
class StingRun:
    """Load histories of a sting run.

    Attributes
    ----------
    speed : float
        Free-stream speed V [m/s] (horizontal; Q = 0, no body acceleration).
    t : ndarray
        Sample times [s], ``samples`` per period, whole periods, endpoint excluded.
    lift, thrust : ndarray
        Total aerodynamic lift (up, perpendicular to the stream) and thrust (forward, along
        the stream) [N]: wings, tail, fuselage. At α = 0 these are −Fz and Fx.
    pitching_moment : ndarray
        Aerodynamic pitching moment about the CG, nose-up [N m].
    wing_lift, wing_thrust : ndarray
        The wings' part of lift and thrust [N].
    mean_lift, mean_thrust, mean_pitching_moment : float
        Means over the whole periods sampled (exact for periodic signals sampled uniformly).
    period : float
        Flapping period [s].
    aero_model : str
        The aerodynamic model that produced the run, ``"wang"`` or ``"delaurier"`` (with the
        stall switch, e.g. ``"delaurier/smooth"``).
    angle_of_attack : float
        Body angle of attack α [rad] at which the body is held.
    """

    speed: float
    t: np.ndarray
    lift: np.ndarray
    thrust: np.ndarray
    pitching_moment: np.ndarray
    wing_lift: np.ndarray
    wing_thrust: np.ndarray
    mean_lift: float
    mean_thrust: float
    mean_pitching_moment: float
    period: float
    aero_model: str = "wang"
    angle_of_attack: float = 0.0

    def __repr__(self) -> str:
        return (f"StingRun({self.aero_model}, V={self.speed:.4g} m/s, "
                f"alpha={np.degrees(self.angle_of_attack):.3g} deg, {self.t.size} samples, "
                f"mean lift {self.mean_lift:.4g} N, mean thrust {self.mean_thrust:.4g} N)")


#: Flapping periods the unsteady model's aerodynamic states are run on the sting before the
#: sampled ones (the slowest wake state decays as e^(−0.091 V t/c): by e⁻²⁰ over these at the
#: default vehicle's speed and chord).
STING_SETTLING_PERIODS = 40


def _sting_aero_states(model: Ornithopter, x4: np.ndarray, t: np.ndarray, period: float,
                       samples: int, pv: np.ndarray) -> np.ndarray:
    """(n_x, len(t)) states on the sting: the body's fixed, the aerodynamic states' periodic
    response (classical RK4, ``samples`` steps per period, from their quasi-steady values,
    :data:`STING_SETTLING_PERIODS` periods)."""
    rates = model.aero_state_rates
    tt, z = ca.SX.sym("t"), ca.SX.sym("z", model.n_x - 4)
    x4c = ca.DM(x4)
    zero, p = ca.DM.zeros(4), ca.DM(pv)

    def g(ti, zi):
        return rates(ti, ca.vertcat(x4c, zi), zero, p)

    h = period / samples
    k1 = g(tt, z)
    k2 = g(tt + 0.5 * h, z + 0.5 * h * k1)
    k3 = g(tt + 0.5 * h, z + 0.5 * h * k2)
    k4 = g(tt + h, z + h * k3)
    step = ca.Function("sting_aero_step", [z, tt], [z + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)])
    settle = STING_SETTLING_PERIODS * samples
    z0 = model.extend_state(x4, 0.0, pv)[4:]
    zs = np.asarray(step.mapaccum(settle + t.size - 1)(
        z0, h * np.arange(settle + t.size - 1)[None, :]))
    zs = np.column_stack([z0, zs])[:, settle:]
    return np.vstack([np.repeat(x4[:, None], t.size, axis=1), zs])


def sting_run(model: Ornithopter, speed: float, *, periods: int = 1, samples: int = 200,
              p: np.ndarray | None = None, angle_of_attack: float = 0.0) -> StingRun:
    """Aerodynamic loads on a body held fixed in a horizontal stream of speed ``speed``.

    The body is pitched nose-up by ``angle_of_attack`` α [rad] (U = V cos α, W = V sin α,
    Q = 0); lift and thrust are in the wind axes (perpendicular to and along the stream).

    Parameters
    ----------
    model : Ornithopter
    speed : float
        Wind-tunnel speed [m/s].
    periods : int
        Number of flapping periods sampled.
    samples : int
        Samples per period.
    p : ndarray, optional
        Parameter values (default ``model.p_values``; build with ``model.params(...)``).
    angle_of_attack : float
        Body angle of attack α [rad] (0: the body x axis along the stream).

    Notes
    -----
    Works the same for every aerodynamic model (``model.aero_model``); the unsteady model's
    wake and separation states are run to their periodic response first. The added-mass (Wang)
    or apparent-mass (DeLaurier) terms see zero body acceleration but the full prescribed wing
    acceleration. Only aerodynamic loads are reported; a real balance would also feel the wings'
    inertial loads. One Function, mapped over the time grid, evaluates all samples.
    """
    speed = float(speed)
    if not np.isfinite(speed):
        raise InputError(f"speed: expected a finite number, got {speed}")
    if int(periods) < 1 or int(samples) < 2:
        raise InputError(f"periods, samples: expected >= 1 and >= 2, got {periods}, {samples}")
    pv = model.p_values if p is None else np.asarray(p, dtype=float).reshape(-1)
    if pv.size != len(model.param_names):
        raise InputError(f"p: expected {len(model.param_names)} values, got {pv.size}")
    period = 1.0 / pv[model.param_names.index("frequency")]
    n = int(periods) * int(samples)
    t = np.arange(n) * (period / int(samples))
    f = model.aero_loads.map(n)
    ca_, sa = float(np.cos(angle_of_attack)), float(np.sin(angle_of_attack))
    x = ca.DM([speed * ca_, speed * sa, 0.0, angle_of_attack])
    if model.n_x > 4:  # the wake and separation states' periodic response on the sting
        x = ca.DM(_sting_aero_states(model, np.asarray(x).ravel(), t, period, int(samples), pv))
    out = f(t=ca.DM(t).T, x=x, xdot=ca.DM.zeros(4), p=ca.DM(pv))
    get = {k: np.asarray(v).reshape(-1) for k, v in out.items()}

    def wind(fx: np.ndarray, fz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        # Body (x fwd, z down) to wind axes: lift up, thrust along the stream.
        return -fz * ca_ + fx * sa, fx * ca_ + fz * sa

    lift, thrust = wind(get["Fx"], get["Fz"])
    wing_lift, wing_thrust = wind(get["Fx_wing"], get["Fz_wing"])
    my = get["My"]
    return StingRun(
        speed=speed, t=t, lift=lift, thrust=thrust, pitching_moment=my,
        wing_lift=wing_lift, wing_thrust=wing_thrust, angle_of_attack=float(angle_of_attack),
        mean_lift=float(lift.mean()), mean_thrust=float(thrust.mean()),
        mean_pitching_moment=float(my.mean()), period=float(period),
        aero_model=(f"{model.aero_model}/{model.stall_mode}" if model.aero_model == "delaurier"
                    else model.aero_model + ("+stall" if model.dynamic_stall else "")),
    )
