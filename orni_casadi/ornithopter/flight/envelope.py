"""The validity envelope of the quasi-steady strip model, checked on every trim.

The section models (:mod:`.model.aero`, :mod:`.model.delaurier`) are quasi-steady (Wang) or
one-harmonic unsteady (DeLaurier) strip theories without induced inflow, with full leading-edge
suction in attached flow. They are credible at low reduced frequency, at advance ratios where
the flight speed dominates the flapping speed, at moderate strip angles of attack and moderate
body angles of attack. :func:`envelope` measures these along a periodic orbit and compares them
with :class:`EnvelopeLimits` (documented in docs/model.md, "Validity envelope"):

* reduced frequency k = π f c̄ / V̄ (V̄ the mean airspeed): at most 0.5;
* advance ratio J = V̄ / (2 Φ f R) (Φ the peak-to-peak flapping amplitude [rad], R the semi-span):
  at least 1 (below, the flapping speed exceeds the flight speed: hover-like flow, dominated by
  the induced inflow the model does not have);
* strip angles of attack atan2(w, u) at the quarter chord: on the outer half of the wing
  (r ≥ R/2), the fraction of cycle and span with |α| above 15° (attached flow; DeLaurier's
  stall angle is 13°) at most 0.5;
* the tail's angle of attack after the wing's downwash (:mod:`.model.tail`): below the stall
  angle of its plate law over the whole cycle (|α_t| ≤ ``tail_stall_angle``): a trimmed tail flies
  attached;
* cycle-mean body angle of attack atan2(W, U): within −10° … 20°;
* cycle-mean pitch attitude Θ̄ (wrapped to ±180°): within ±90°. Not a limit of the
  aerodynamics, which are written in body axes, but of the flight regime the toolbox's
  problems describe: beyond it a trim is a vertical dive or an inverted glide (the elevator
  branch of the default problem turns over through both), which the figures should not show
  as a flight condition of the vehicle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..model.vehicle import STATE_NAMES, Ornithopter

__all__ = ["Envelope", "EnvelopeLimits", "envelope", "envelope_of_samples", "plot_strip_alpha"]

_DEG = math.pi / 180.0


@dataclass(frozen=True)
class EnvelopeLimits:
    """Limits of the validity envelope (module docstring).

    Attributes
    ----------
    max_reduced_frequency : float
        Largest k = π f c̄ / V̄ (dimensionless).
    min_advance_ratio : float
        Smallest J = V̄ / (2 Φ f R) (dimensionless).
    strip_alpha_limit : float
        Attached-flow limit of the strip angle of attack [rad].
    max_outer_fraction_above : float
        Largest fraction of cycle and outer span (r ≥ R/2) with |α| above the limit.
    body_alpha_range : tuple of float
        Allowed cycle-mean body angle of attack (lower, upper) [rad].
    max_abs_mean_pitch : float
        Largest |Θ̄| of upright flight [rad].
    """

    max_reduced_frequency: float = 0.5
    min_advance_ratio: float = 1.0
    strip_alpha_limit: float = 15.0 * _DEG
    max_outer_fraction_above: float = 0.5
    body_alpha_range: tuple[float, float] = (-10.0 * _DEG, 20.0 * _DEG)
    max_abs_mean_pitch: float = 90.0 * _DEG


@dataclass(frozen=True)
class Envelope:
    """The envelope quantities of one orbit and the verdict.

    Attributes
    ----------
    reduced_frequency : float
        k = π f c̄ / V̄.
    advance_ratio : float
        J = V̄ / (2 Φ f R).
    flapping_amplitude : float
        Φ = max φ − min φ over the cycle [rad].
    outer_fraction_above : float
        Fraction of cycle and outer span with |α_strip| above the limit.
    max_strip_alpha : float
        Largest |α_strip| over the cycle and the span [rad].
    mean_body_alpha : float
        Cycle mean of atan2(W, U) [rad].
    mean_pitch : float
        Cycle mean of the pitch attitude Θ, wrapped to (−π, π] [rad].
    tail_alpha : tuple of float
        The tail's angle of attack (min, mean, max) over the cycle [rad] (NaN when not
        sampled).
    tail_stall_angle : float
        The stall angle of the tail's plate law [rad]: the limit on |α_t|.
    valid : bool
        All limits met.
    reasons : tuple of str
        One sentence per limit not met (empty when valid).
    limits : EnvelopeLimits
        The limits used.
    """

    reduced_frequency: float
    advance_ratio: float
    flapping_amplitude: float
    outer_fraction_above: float
    max_strip_alpha: float
    mean_body_alpha: float
    mean_pitch: float
    valid: bool
    reasons: tuple[str, ...]
    tail_alpha: tuple[float, float, float] = (math.nan, math.nan, math.nan)
    tail_stall_angle: float = math.nan
    limits: EnvelopeLimits = field(default_factory=EnvelopeLimits)

    def tail_alpha_deg(self) -> dict[str, float]:
        """The tail's angle of attack ``{min, mean, max}`` over the cycle [deg]."""
        return dict(zip(("min", "mean", "max"), (math.degrees(v) for v in self.tail_alpha),
                        strict=True))

    def as_dict(self) -> dict:
        """JSON-ready values (angles in degrees)."""
        return {"reduced_frequency": self.reduced_frequency,
                "advance_ratio": self.advance_ratio,
                "flapping_amplitude_deg": math.degrees(self.flapping_amplitude),
                "outer_strip_fraction_above_alpha_limit": self.outer_fraction_above,
                "max_strip_alpha_deg": math.degrees(self.max_strip_alpha),
                "mean_body_alpha_deg": math.degrees(self.mean_body_alpha),
                "mean_pitch_deg": math.degrees(self.mean_pitch),
                "tail_alpha_deg": self.tail_alpha_deg(),
                "tail_stall_angle_deg": math.degrees(self.tail_stall_angle),
                "valid": self.valid, "validity_reasons": list(self.reasons),
                "limits": {"max_reduced_frequency": self.limits.max_reduced_frequency,
                           "min_advance_ratio": self.limits.min_advance_ratio,
                           "strip_alpha_limit_deg": math.degrees(self.limits.strip_alpha_limit),
                           "max_outer_fraction_above": self.limits.max_outer_fraction_above,
                           "body_alpha_range_deg": [math.degrees(v) for v in
                                                    self.limits.body_alpha_range],
                           "max_abs_mean_pitch_deg": math.degrees(
                               self.limits.max_abs_mean_pitch)}}


def envelope(model: Ornithopter, orbit, *, limits: EnvelopeLimits | None = None,
             samples: int = 8) -> Envelope:
    """Measure the validity envelope along a periodic orbit (module docstring).

    Parameters
    ----------
    model : Ornithopter
        The vehicle the orbit belongs to.
    orbit : PeriodicOrbit or CollocationOrbit
        A converged orbit; its ``p_values`` are used.
    limits : EnvelopeLimits, optional
        Default :class:`EnvelopeLimits`.
    samples : int
        Samples per segment or element for the cycle statistics.

    Returns
    -------
    Envelope
    """
    t, fp = orbit.sample(model.flight_path, samples)
    _, sa = orbit.sample(model.strip_kinematics, samples)
    _, ta = orbit.sample(model.tail_angles, samples)
    _, xs = orbit.trajectory(samples)
    return envelope_of_samples(model, orbit.p_values, t, fp, sa,
                               xs[:, STATE_NAMES.index("Theta")], limits=limits,
                               tail_alpha=ta[:, 0])


def envelope_of_samples(model: Ornithopter, p, t, flight_path, strip_kinematics, theta, *,
                        limits: EnvelopeLimits | None = None,
                        tail_alpha: np.ndarray | None = None) -> Envelope:
    """Measure the validity envelope over one flapping cycle given by samples.

    The cycle statistics are trapezoidal sums over the samples (for the samples of a
    periodic orbit the same as left-point sums, which converge spectrally there); the cycle
    lasts t[-1] − t[0] (one period of a trim, or one cycle of a manoeuvre).

    Parameters
    ----------
    model : Ornithopter
        The vehicle (its ``flight_path`` and ``strip_kinematics`` made the samples).
    p : array
        Parameter values of the cycle (the frequency and the wing's size are read).
    t : array (M,)
        Sample times over the cycle, both ends included [s].
    flight_path : array (M, 5)
        ``model.flight_path`` at the samples.
    strip_kinematics : array (M, strips + 1)
        ``model.strip_kinematics`` at the samples.
    theta : array (M,)
        The pitch attitude Θ at the samples [rad].
    limits : EnvelopeLimits, optional
        Default :class:`EnvelopeLimits`.
    tail_alpha : array (M,), optional
        ``model.tail_angles`` (its first output) at the samples [rad].

    Returns
    -------
    Envelope
    """
    lim = limits or EnvelopeLimits()
    vals = dict(zip(model.param_names, np.asarray(p, dtype=float).ravel(), strict=True))
    t = np.asarray(t, dtype=float)
    fp, sa = np.asarray(flight_path, dtype=float), np.asarray(strip_kinematics, dtype=float)
    n_q = model.quadrature_points
    alpha, phi = sa[:, :n_q], sa[:, n_q]
    period = float(t[-1] - t[0])
    dt = np.diff(t)
    wt = np.zeros(t.size)  # trapezoidal weights over one cycle
    wt[:-1] += 0.5 * dt
    wt[1:] += 0.5 * dt
    mean_v = float(np.sum(fp[:, 4] * wt) / period)
    mean_body_alpha = float(np.sum(fp[:, 3] * wt) / period)
    th = np.asarray(theta, dtype=float)
    mean_pitch = float(np.angle(np.exp(1j * np.sum(th * wt) / period)))
    f = vals["frequency"]
    cbar = vals["wing_area"] / vals["span"]
    R = 0.5 * vals["span"]
    k = math.pi * f * cbar / mean_v
    amp = float(np.max(phi) - np.min(phi))
    J = mean_v / (2.0 * amp * f * R) if amp > 0 else math.inf
    s = model.strips["s"]
    w_s = model.strips["weights"]
    outer = s >= 0.5
    above = (np.abs(alpha[:, outer]) > lim.strip_alpha_limit).astype(float)
    wts = np.outer(wt / period, w_s[outer])
    frac = float(np.sum(above * wts) / np.sum(wts))
    reasons = []
    if k > lim.max_reduced_frequency:
        reasons.append(f"reduced frequency k = {k:.3g} above {lim.max_reduced_frequency:g} "
                       "(quasi-steady strip theory)")
    if J < lim.min_advance_ratio:
        reasons.append(f"advance ratio J = {J:.3g} below {lim.min_advance_ratio:g} (hover-like "
                       "flow; the model has no induced inflow)")
    if frac > lim.max_outer_fraction_above:
        reasons.append(f"outer-wing strips above {math.degrees(lim.strip_alpha_limit):g}° "
                       f"angle of attack for {100 * frac:.0f} % of cycle and span (limit "
                       f"{100 * lim.max_outer_fraction_above:.0f} %)")
    lo, hi = lim.body_alpha_range
    if not lo <= mean_body_alpha <= hi:
        reasons.append(f"mean body angle of attack {math.degrees(mean_body_alpha):.1f}° outside "
                       f"{math.degrees(lo):g}° … {math.degrees(hi):g}°")
    if abs(mean_pitch) > lim.max_abs_mean_pitch:
        reasons.append(f"mean pitch attitude {math.degrees(mean_pitch):.1f}° beyond "
                       f"±{math.degrees(lim.max_abs_mean_pitch):g}° (a vertical dive or an "
                       "inverted glide, not upright flight)")
    stall = float(vals["tail_stall_angle"])
    tail = (math.nan, math.nan, math.nan)
    if tail_alpha is not None:
        ta = np.asarray(tail_alpha, dtype=float).ravel()
        tail = (float(np.min(ta)), float(np.sum(ta * wt) / period), float(np.max(ta)))
        worst = max(abs(tail[0]), abs(tail[2]))
        if worst > stall:
            reasons.append(f"tail angle of attack up to {math.degrees(worst):.1f}° (range "
                           f"{math.degrees(tail[0]):.1f}° … {math.degrees(tail[2]):.1f}°), "
                           f"beyond its stall angle {math.degrees(stall):g}° (a stalled tail)")
    return Envelope(reduced_frequency=k, advance_ratio=J, flapping_amplitude=amp,
                    outer_fraction_above=frac, max_strip_alpha=float(np.max(np.abs(alpha))),
                    mean_body_alpha=mean_body_alpha, mean_pitch=mean_pitch, valid=not reasons,
                    reasons=tuple(reasons), limits=lim, tail_alpha=tail,
                    tail_stall_angle=stall)


def plot_strip_alpha(model: Ornithopter, orbit, env: Envelope, path=None, *, samples: int = 8):
    """Strip angle of attack over the cycle and the span, with the region outside the
    attached-flow limit greyed out, and the envelope verdict in the title.

    Parameters
    ----------
    model : Ornithopter
        The vehicle of the orbit.
    orbit : PeriodicOrbit or CollocationOrbit
        A converged orbit.
    env : Envelope
        Its envelope (:func:`envelope`).
    path : str or Path, optional
        Output file (format from the suffix, written atomically); the figure is only returned
        when omitted.
    samples : int
        Samples per segment or element.

    Returns
    -------
    matplotlib.figure.Figure
        The figure (no pyplot state, no backend selection).
    """
    from matplotlib.figure import Figure

    t, sa = orbit.sample(model.strip_kinematics, samples)
    n_q = model.quadrature_points
    alpha = np.degrees(sa[:, :n_q])
    s = model.strips["s"]
    tau = (t - t[0]) / orbit.period
    lim = math.degrees(env.limits.strip_alpha_limit)
    fig = Figure(figsize=(7.0, 4.0), constrained_layout=True)
    ax = fig.add_subplot()
    cs = ax.contourf(tau, s, alpha.T, levels=21, cmap="coolwarm")
    fig.colorbar(cs, ax=ax, label="strip angle of attack [deg]")
    top = max(float(np.max(np.abs(alpha))), lim) + 1.0
    ax.contourf(tau, s, np.abs(alpha).T, levels=[lim, top], colors=["0.6"], alpha=0.85)
    ax.contour(tau, s, np.abs(alpha).T, levels=[lim], colors="k", linewidths=0.8)
    ax.axhline(0.5, color="k", lw=0.6, ls=":")
    ax.text(0.99, 0.51, "outer half", ha="right", va="bottom", fontsize=8,
            transform=ax.get_yaxis_transform())
    verdict = "inside the validity envelope" if env.valid else "OUTSIDE the validity envelope"
    ax.set_title(f"strip angle of attack; grey: |α| > {lim:g}° (outer half: "
                 f"{100 * env.outer_fraction_above:.0f} %) — {verdict}", fontsize=9)
    ax.set_xlabel("t / T")
    ax.set_ylabel("r / R")
    if path is not None:
        from ...plotting.figures import save_figure

        save_figure(fig, path, dpi=120)
    return fig
