"""The paper's Fig. 2: lift (and thrust) over a flapping cycle on a sting, one curve per model."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from ...errors import InputError
from ...plotting.figures import finish_figure, new_axes
from .sting import StingRun

__all__ = ["plot_sting_comparison"]


def plot_sting_comparison(runs: Mapping[str, StingRun], path: str | Path | None = None, *,
                          title: str | None = None, thrust: bool = True, ax: Any = None,
                          fig: Figure | None = None) -> Figure:
    """Lift and thrust histories of several sting runs on the same axes (Dietl & Garcia, Fig. 2).

    Parameters
    ----------
    runs : mapping label -> StingRun
        Typically ``{"Wang": sting_run(wang_model, U), "DeLaurier": sting_run(dl_model, U)}``.
        All runs must share the flapping period and the speed. Each is drawn over its first
        period against the phase t/T.
    path : str or Path, optional
        Write the figure to this file (the suffix picks the format, e.g. ``.png``).
    title : str, optional
        Figure title (default: the speed and the flapping frequency).
    thrust : bool
        Add a second panel with the thrust (default True).
    ax : matplotlib Axes or sequence of 2, optional
        Axes for lift (and thrust) to draw into.
    fig : matplotlib.figure.Figure, optional
        Draw into this empty figure.

    Returns
    -------
    matplotlib.figure.Figure

    Notes
    -----
    The loads are the total aerodynamic loads (wings, tail and fuselage) with the body fixed
    at Θ = 0, U = speed, W = Q = 0. Lift is up (−F_z) and thrust is forward (F_x), in N. The
    dotted lines are the cycle means, which the legend also gives.
    """
    if not runs:
        raise InputError("runs: expected at least one StingRun, got none")
    first = next(iter(runs.values()))
    for label, run in runs.items():
        if not isinstance(run, StingRun):
            raise InputError(f"runs[{label!r}]: expected a StingRun, got {type(run).__name__}")
        if not np.isclose(run.period, first.period, rtol=1e-9) or run.speed != first.speed:
            raise InputError(f"runs[{label!r}]: expected period {first.period:.6g} s and speed "
                             f"{first.speed:g} m/s like the first run, got {run.period:.6g} s "
                             f"and {run.speed:g} m/s")
    panels = [("lift", "lift $L$ [N]")] + ([("thrust", "thrust $T$ [N]")] if thrust else [])
    fig, axes = new_axes(len(panels), ax=ax, fig=fig,
                         figsize=(6.4, 2.6 * len(panels) + 0.5))
    for i, (label, run) in enumerate(runs.items()):
        n = int(np.sum(run.t < run.t[0] + run.period * (1 - 1e-12)))  # one period
        phase = np.append(run.t[:n] - run.t[0], run.period) / run.period
        color = f"C{i}"
        for ax, (key, _) in zip(axes, panels, strict=True):
            y = getattr(run, key)[:n]
            mean = float(getattr(run, f"mean_{key}"))
            ax.plot(phase, np.append(y, y[0]), color=color, lw=1.6,
                    label=f"{label} (mean {mean:+.3f} N)")
            ax.axhline(mean, color=color, ls=":", lw=1.0)
    for ax, (_, ylabel) in zip(axes, panels, strict=True):
        ax.axhline(0.0, color="0.6", lw=0.6)
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
        lo, hi = ax.get_ylim()
        ax.set_ylim(lo, hi + 0.18 * len(runs) * (hi - lo))  # headroom for the legend
        ax.legend(loc="upper center", fontsize=8, framealpha=0.9)
        ax.set_xlim(0.0, 1.0)
    axes[-1].set_xlabel("phase $t/T$ of the flapping cycle")
    f_hz = 1.0 / first.period
    alpha = getattr(first, "angle_of_attack", 0.0)
    aoa = f", α = {np.degrees(alpha):.1f}°" if alpha else ""
    axes[0].set_title(title or f"Sting run: body fixed at V = {first.speed:.3g} m/s{aoa}, "
                      f"f = {f_hz:.2f} Hz (Dietl & Garcia Fig. 2)", fontsize=10)
    return finish_figure(fig, path)
