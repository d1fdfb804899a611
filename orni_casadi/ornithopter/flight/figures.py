"""Figures of the paper's ornithopter analyses (Fig. 6–8) and of the closed loop.

As in :mod:`orni_casadi.plotting`: each function returns its ``Figure``, draws into ``ax=`` /
``fig=`` when given, and writes a file only when given a path.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np
from matplotlib.figure import Figure

from ...errors import InputError
from ...plotting.figures import finish_figure, new_axes
from ..model.vehicle import Ornithopter
from .trim import FreeFlight

__all__ = ["plot_closed_loop", "plot_error_dynamics", "plot_free_flight", "plot_kinematics_power"]

#: Axis labels of the states (U, W, Q, Θ), Θ drawn in degrees.
STATE_LABELS = ("U [m/s]", "W [m/s]", "Q [rad/s]", r"$\Theta$ [deg]")


def plot_free_flight(ff: FreeFlight, path: str | Path | None = None, *, ax: Any = None,
                     fig: Figure | None = None) -> Figure:
    """(a) inertial trajectory Z(X), (b) the states over time (the paper's Fig. 7).

    Parameters
    ----------
    ff : FreeFlight
        The simulation (:func:`~.flight.trim.free_flight`).
    path : str or Path, optional
        Write the figure to this file.
    ax : sequence of 5 matplotlib Axes, optional
        Axes for the trajectory and for U, W, Q, Θ (in this order).
    fig : matplotlib.figure.Figure, optional
        Draw into this empty figure (default: a new 10 × 6 inch figure).

    Returns
    -------
    matplotlib.figure.Figure
    """
    if ax is not None:
        if fig is not None:
            raise InputError("ax, fig: give one of them, not both")
        panels = list(np.atleast_1d(np.asarray(ax, dtype=object)).ravel())
        if len(panels) != 5:
            raise InputError(f"ax: expected 5 Axes (trajectory, U, W, Q, Theta), got "
                             f"{len(panels)}")
        fig = panels[0].figure
    else:
        fig = fig if fig is not None else Figure(figsize=(10.0, 6.0))
        panels = [fig.add_subplot(1, 2, 1)] + [fig.add_subplot(4, 2, 2 * i + 2)
                                               for i in range(4)]
    ax = panels[0]
    ax.plot(ff.states[:, 4], ff.states[:, 5], color="C0", lw=1.4)
    ax.plot(ff.states[0, 4], ff.states[0, 5], "o", color="C2", label="start (perturbed trim)")
    ok = np.flatnonzero(np.isfinite(ff.states[:, 4]))
    if ok.size:
        ax.plot(ff.states[ok[-1], 4], ff.states[ok[-1], 5], "s", color="C3", label="end")
    ax.set_xlabel("X (forward) [m]")
    ax.set_ylabel("Z (altitude) [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    ax.set_title("a) inertial trajectory")
    for i in range(4):
        a = panels[i + 1]
        y = ff.states[:, i] * (180 / np.pi if i == 3 else 1.0)
        r = ff.reference[:, i] * (180 / np.pi if i == 3 else 1.0)
        a.plot(ff.t, y, color=f"C{i}", lw=1.1, label="free flight")
        a.plot(ff.t, r, color="0.5", lw=0.8, ls="--", label="trim orbit")
        a.set_ylabel(STATE_LABELS[i], fontsize=8)
        a.grid(True, alpha=0.3)
        if i == 0:
            a.set_title("b) states (dashed: trim limit cycle)")
            a.legend(fontsize=7, loc="upper left")
        if i < 3:
            a.tick_params(labelbottom=False)
    a.set_xlabel("t [s]")
    pert = ", ".join(f"{v:g}" for v in ff.perturbation)
    fig.suptitle(f"Free flight from the trim perturbed by dx = ({pert}) in (U, W, Q, Θ)",
                 fontsize=10)
    return finish_figure(fig, path)


def plot_error_dynamics(ff: FreeFlight, path: str | Path | None = None, *,
                        exponent: float | None = None, t0: float | None = None,
                        ax: Any = None, fig: Figure | None = None) -> Figure:
    """x − x* in normalised coordinates (U/V0, W/V0, Q/ω0, Θ) against t/t0 (Fig. 8).

    A second panel shows the norm on a log scale; with ``exponent`` and ``t0`` it adds the
    slope the linear theory predicts.

    Parameters
    ----------
    ff : FreeFlight
        The simulation (:func:`~.flight.trim.free_flight`).
    path : str or Path, optional
        Write the figure to this file.
    exponent : float, optional
        The unstable Floquet exponent ln μ / T [1/s].
    t0 : float, optional
        The time unit of the normalisation [s] (``model.normalization().t0``).
    ax : sequence of 2 matplotlib Axes, optional
        Axes for the deviations and for their norm.
    fig : matplotlib.figure.Figure, optional
        Draw into this empty figure.

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, axes = new_axes(2, ax=ax, fig=fig, figsize=(7.0, 6.4))
    names = [r"$\delta U/V_0$", r"$\delta W/V_0$", r"$\delta Q/\omega_0$",
             r"$\delta\Theta$ [rad]"]
    for i in range(4):
        axes[0].plot(ff.normalized_time, ff.normalized_errors[:, i], color=f"C{i}", lw=1.2,
                     label=names[i])
    axes[0].set_ylabel("deviation from the limit cycle")
    axes[0].legend(fontsize=8, loc="lower left")
    axes[0].set_title("Error dynamics of the perturbed ornithopter (normalised coordinates)")
    norm = np.linalg.norm(ff.normalized_errors, axis=1)
    axes[1].semilogy(ff.normalized_time, norm, color="k", lw=1.2, label=r"$\|\delta x\|$")
    if exponent is not None and t0 is not None:
        tn = ff.normalized_time
        # Anchor the predicted exponential where the unstable mode dominates (a third in).
        j = int(np.argmin(np.abs(tn - tn[0] - (tn[-1] - tn[0]) / 3)))
        pred = norm[j] * np.exp(exponent * t0 * (tn - tn[j]))
        axes[1].semilogy(tn, pred, "--", color="C3", lw=1.0,
                         label=rf"Floquet: $e^{{\lambda t}}$, $\lambda$ = {exponent:.3g} 1/s")
        axes[1].set_ylim(max(norm[np.isfinite(norm)].min() / 3, 1e-6),
                         10 * np.nanmax(norm))
    axes[1].set_ylabel("norm (log scale)")
    axes[1].set_xlabel(r"$t/t_0$")
    axes[1].legend(fontsize=8, loc="lower right")
    for a in axes:
        a.grid(True, alpha=0.3)
    return finish_figure(fig, path)


def plot_closed_loop(runs: dict, period: float, path: str | Path | None = None, *,
                     title: str = "Periodic LQR on the limit cycle", ax: Any = None,
                     fig: Figure | None = None) -> Figure:
    """State errors at the segment boundaries and the inputs, for each run.

    Parameters
    ----------
    runs : dict label -> ClosedLoopSimulation
        E.g. the ``open_loop``, ``closed_loop`` and ``gust`` runs of
        :func:`~.flight.feedback.closed_loop_runs`.
    period : float
        The orbit's period [s] (the time axis is t/T).
    path : str or Path, optional
        Write the figure to this file.
    title : str
        Title of the top panel.
    ax : sequence of 3 matplotlib Axes, optional
        Axes for the error norm, the pitch-angle error and the inputs.
    fig : matplotlib.figure.Figure, optional
        Draw into this empty figure.

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, axes = new_axes(3, ax=ax, fig=fig, figsize=(7.5, 7.5))
    styles = {"open_loop": ("C3", "open loop"), "closed_loop": ("C0", "closed loop (LQR)"),
              "gust": ("C2", "closed loop, gust")}
    for key, sim in runs.items():
        color, label = styles.get(key, ("C4", key))
        tp = (sim.times - sim.times[0]) / period
        err = np.linalg.norm(sim.errors, axis=1)
        axes[0].semilogy(tp, np.maximum(err, 1e-16), color=color, lw=1.2, label=label)
        axes[1].plot(tp, sim.errors[:, 3] * 180 / np.pi, color=color, lw=1.0, label=label)
        if key != "open_loop":
            for j, nm in enumerate(sim.input_names):
                axes[2].step(tp[:-1], np.degrees(sim.inputs[:, j]), where="post", color=color,
                             lw=1.0, ls=["-", "--", ":"][j % 3], label=f"{nm} ({label})")
    closed = [np.nanmax(np.abs(sim.errors[:, 3])) for k, sim in runs.items() if k != "open_loop"]
    if closed:  # keep the closed loop readable: the open loop tumbles out of the panel
        lim = max(2.0, 1.5 * np.degrees(max(closed)))
        axes[1].set_ylim(-lim, lim)
    axes[0].set_ylabel(r"$\|x - x^*\|_2$ at $t_k$")
    axes[0].legend(fontsize=8)
    axes[0].set_ylim(1e-10, None)
    axes[1].set_ylabel(r"$\Theta - \Theta^*$ [deg]")
    axes[2].set_ylabel("inputs [deg]")
    axes[2].legend(fontsize=7, ncol=2)
    axes[2].set_xlabel("t / T (flapping periods)")
    for a in axes:
        a.grid(True, alpha=0.3)
    axes[0].set_title(title)
    return finish_figure(fig, path)


def plot_kinematics_power(model: Ornithopter, runs: dict, path: str | Path | None = None, *,
                          samples: int = 16, ax: Any = None, fig: Figure | None = None
                          ) -> Figure:
    """φ(t), η at the tip and the actuator power over one cycle for several trims.

    Parameters
    ----------
    model : Ornithopter
        The model the trims were computed on (its kinematics are evaluated).
    runs : dict label -> Trim
        Converged trims (e.g. ``{"default": tr0, "optimal": tr1}``); each one's parameters are
        those of its orbit.
    path : str or Path, optional
        Write the figure to this file (PNG or PDF).
    samples : int
        Samples per shooting segment.
    ax : sequence of 3 matplotlib Axes, optional
        Axes for φ, η and the power.
    fig : matplotlib.figure.Figure, optional
        Draw into this empty figure.

    Returns
    -------
    matplotlib.figure.Figure
    """
    P = {n: model.p[i] for i, n in enumerate(model.param_names)}
    phi, eta = model.kinematics.angles(model.t, ca.SX(1.0), P)
    kin = ca.Function("kin", [model.t, model.p], [phi, eta])
    fig, axes = new_axes(3, ax=ax, fig=fig, figsize=(6.4, 6.6))
    for j, (label, tr) in enumerate(runs.items()):
        orb = tr.orbit
        t, pw = orb.sample(model.power, samples)
        ph = (t - orb.t0) / orb.period
        ang = [np.asarray(a).ravel() for a in kin.map(t.size)(t[None, :], orb.p_values)]
        style = dict(color=f"C{j}", lw=1.4, ls="-" if j else "--")
        axes[0].plot(ph, np.degrees(ang[0]), label=label, **style)
        axes[1].plot(ph, np.degrees(ang[1]), **style)
        axes[2].plot(ph, pw[:, 0], **style,
                     label=f"{label}: mean {tr.mean_power:.3g} W, positive part "
                           f"{tr.mean_positive_power:.3g} W")
    axes[0].set_ylabel("φ [deg]")
    axes[1].set_ylabel("η at the tip [deg]")
    axes[2].set_ylabel("power [W]")
    axes[2].axhline(0.0, color="0.6", lw=0.7)
    axes[2].set_xlabel("t / T")
    axes[0].legend(fontsize=8, loc="upper right")
    axes[2].legend(fontsize=7, loc="upper right")
    for a in axes:
        a.grid(True, alpha=0.3)
    axes[0].set_title("Wing kinematics and actuator power over one flapping cycle")
    fig.align_ylabels(list(axes))
    return finish_figure(fig, path)
