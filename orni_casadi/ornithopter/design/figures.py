"""Figures of a manoeuvre between trims: its path, states, controls and power.

As in :mod:`orni_casadi.plotting`: each function returns its ``Figure``, draws into ``ax=`` /
``fig=`` when given, and writes a file only when given a path.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from ...errors import InputError
from ...plotting.figures import finish_figure, new_axes
from ..flight.figures import STATE_LABELS
from ..model.units import file_unit
from ..model.vehicle import blend_weight, previous_name

__all__ = ["control_unit", "plot_manoeuvre", "plot_manoeuvre_power"]


def control_unit(problem: Any, name: str) -> tuple[str, float]:
    """A control's unit as the problem file writes it and its factor to SI.

    Parameters
    ----------
    problem : Problem
        The problem (its ``quantities`` give the units as written).
    name : str
        The control (a parameter of the problem).

    Returns
    -------
    unit : str
        E.g. ``"deg"``, ``"Hz"``; ``""`` for a dimensionless parameter or one the problem
        gives no unit (its SI value is plotted then).
    factor : float
        ``value_si = value * factor``.
    """
    try:
        unit, factor = file_unit(problem, name)
    except KeyError:  # a unit the table does not know: the SI value, said so
        return "SI", 1.0
    return ("", 1.0) if unit in ("", "1") else (unit, factor)


def plot_manoeuvre(man: Any, path: str | Path | None = None, *,
                    fig: Figure | None = None) -> Figure:
    """A manoeuvre between trims: (a) the X–Z path, (b) U, W, Q, Θ against time with both
    trims' limit cycles dashed, (c) the per-cycle controls, one axis each in the problem
    file's unit (:func:`control_unit`: degrees for angles, Hz for the frequency).

    Parameters
    ----------
    man : Manoeuvre
        From :func:`~.design.manoeuvre.plan_manoeuvre`.
    path : str or Path, optional
        Write the figure to this file.
    fig : matplotlib.figure.Figure, optional
        Draw into this empty figure (default: a new 11 × 9 inch figure).

    Returns
    -------
    matplotlib.figure.Figure
    """
    res = man.result
    fig = fig if fig is not None else Figure(figsize=(11, 9))
    if fig.axes:
        raise InputError("fig: expected an empty figure")
    grid = fig.add_gridspec(3, 2, height_ratios=(1.4, 1.0, 1.0))
    ax_path = fig.add_subplot(grid[0, 0])
    cells = grid[0, 1].subgridspec(max(len(res.controls), 1), 1, hspace=0.08)
    ax_ctrl: list = []
    for k in range(max(len(res.controls), 1)):
        ax_ctrl.append(fig.add_subplot(cells[k, 0], sharex=ax_ctrl[0] if ax_ctrl else None))
    ax_states = [fig.add_subplot(grid[1 + i // 2, i % 2]) for i in range(4)]
    t = res.times
    ax_path.plot(man.X, man.Z, "k-")
    ax_path.set_xlabel("X [m]")
    ax_path.set_ylabel("Z [m]")
    ax_path.set_title("(a) path")
    ax_path.grid(True, alpha=0.3)
    span = np.linspace(0.0, t[-1], 600)
    for tr, style, label in ((man.start, "b--", "start trim"), (man.target, "r--",
                                                                  "target trim")):
        orb = tr.orbit
        xs = np.asarray(orb.state_at(orb.times[0] + np.mod(span, orb.period)))
        for i, ax in enumerate(ax_states):
            ax.plot(span, xs[:, i] * (180 / np.pi if i == 3 else 1.0), style, lw=0.8,
                    label=label)
    for i, ax in enumerate(ax_states):
        ax.plot(t, res.nodes[:, i] * (180 / np.pi if i == 3 else 1.0), "k-", lw=1.2,
                label="manoeuvre")
        ax.set_ylabel(STATE_LABELS[i])
        ax.grid(True, alpha=0.3)
    ax_states[0].legend(fontsize=7, loc="best")
    for ax in ax_states[2:]:
        ax.set_xlabel("t [s]")
    ax_states[0].set_title("(b) states; dashed: the trims' limit cycles")
    N = res.problem.segments
    t_cycle = t[::N]
    names = man.flown.param_names
    problem = getattr(getattr(man, "model", None), "problem", None)
    if problem is None:
        problem = man.flown.problem
    # a blended control's value at the nodes: previous + (control − previous) S(j/N)
    frac = np.append(np.arange(res.nodes.shape[0] - 1) % N / N, 1.0)
    for ax, (name, vals) in zip(ax_ctrl, res.controls.items(), strict=False):
        unit, factor = control_unit(problem, name)
        v = np.asarray(vals)
        if v.size != len(t_cycle) - 1:
            v = v[::N]
        if name in man.flown.blend:
            prev = np.append(res.params[:, names.index(previous_name(name))],
                             res.params[-1, names.index(previous_name(name))])
            now = np.append(res.params[:, names.index(name)], res.params[-1, names.index(name)])
            ax.plot(t, (prev + (now - prev) * blend_weight(frac)) / factor, color="C1",
                    label=f"{name} (blended)")
        else:
            ax.step(t_cycle, np.append(v, v[-1]) / factor, where="post", color="C0",
                    label=name)
        ax.set_ylabel(f"{name} [{unit}]" if unit else name, fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc="best")
    for ax in ax_ctrl[:-1]:
        ax.tick_params(labelbottom=False)
    ax_ctrl[-1].set_xlabel("t [s]")
    ax_ctrl[0].set_title("(c) controls, in the problem file's units")
    if not man.converged:  # a failed solve must not look like a result
        fig.suptitle(f"FAILED: {res.status} (not a solution)", color="C3", fontweight="bold")
    fig.tight_layout()
    return finish_figure(fig, path)


def plot_manoeuvre_power(man: Any, naive: Any = None, path: str | Path | None = None, *,
                          ax: Any = None, fig: Figure | None = None) -> Figure:
    """Mechanical power P [W] at the shooting nodes over the manoeuvre (and the naive one).

    Parameters
    ----------
    man : Manoeuvre
        The optimal manoeuvre.
    naive : NaiveManoeuvre, optional
        The reference manoeuvre (its energy is quoted in the legend).
    path : str or Path, optional
        Write the figure to this file.
    ax : matplotlib Axes, optional
        Draw into this axes.
    fig : matplotlib.figure.Figure, optional
        Draw into this empty figure.

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, axes = new_axes(1, ax=ax, fig=fig, figsize=(8, 3.5))
    a = axes[0]
    what = "optimal" if man.converged else "last iterate (FAILED)"
    a.plot(man.result.times, man.node_power(), "k-", lw=1,
           label=f"{what}: {man.energy:.4g} J of positive work")
    a.axhline(0.0, color="0.6", lw=0.6)
    title = "power over the manoeuvre"
    if not man.converged:
        title = f"FAILED: {man.result.status} (not a solution): " + title
    if naive is not None:
        title += f" (naive: {naive.energy:.4g} J)"
    a.set_title(title)
    a.set_xlabel("t [s]")
    a.set_ylabel("P [W]")
    a.legend(fontsize=8)
    a.grid(True, alpha=0.3)
    fig.tight_layout()
    return finish_figure(fig, path)
