"""Generic figures of periodic orbits: Newton convergence, states, multipliers.

Every function draws into new axes (or into the ``ax=`` / ``fig=`` it is given), returns the
:class:`matplotlib.figure.Figure`, and writes a file only when given a ``path`` (PNG or PDF,
by the suffix; written atomically). Figures are made without pyplot, so importing this module
leaves the matplotlib backend alone and a figure made here is not kept open by pyplot; in a
notebook the returned figure displays itself.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from ..errors import InputError
from ..io import atomic_path

__all__ = ["HATCH_GREY", "finish_figure", "hatch_region", "new_axes", "plot_convergence",
           "plot_multipliers", "plot_orbit", "save_figure"]

#: Grey of hatched regions (points outside a model's validity envelope).
HATCH_GREY = "0.35"


def hatch_region(ax: Any, X: np.ndarray, Y: np.ndarray, mask: np.ndarray, *,
                 label: str) -> Any:
    """Hatch the cells of a 2-D grid where ``mask`` holds (e.g. outside a validity envelope).

    Parameters
    ----------
    ax : matplotlib Axes
        Where to draw.
    X, Y : ndarray (nx, ny)
        The grid.
    mask : ndarray of bool (nx, ny)
        The cells to hatch.
    label : str
        The legend entry.

    Returns
    -------
    matplotlib.patches.Patch
        A legend handle for the hatching.
    """
    from matplotlib.patches import Patch

    hatch = ax.contourf(X, Y, np.asarray(mask, dtype=float), levels=[0.5, 1.5],
                        colors="none", hatches=["///"])
    if hasattr(hatch, "set_hatchcolor"):  # matplotlib >= 3.10
        hatch.set_hatchcolor(HATCH_GREY)
    return Patch(facecolor="none", edgecolor=HATCH_GREY, hatch="///", label=label)


def save_figure(fig: Figure, path: str | Path, *, dpi: int = 150) -> Path:
    """Save a figure atomically (temporary file, then rename).

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure to write (it stays usable afterwards).
    path : str or Path
        Output file; the suffix picks the format (``.png``, ``.pdf``, …).
    dpi : int
        Resolution of raster formats.

    Returns
    -------
    Path
        The written file.
    """
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi, bbox_inches="tight", format=Path(path).suffix[1:] or None)
    return Path(path)


def new_axes(panels: int, *, ax: Any = None, fig: Figure | None = None,
             figsize: tuple[float, float] = (6.4, 4.8), sharex: bool = True,
             row: bool = False, layout: str | None = None) -> tuple[Figure, np.ndarray]:
    """The figure and the ``panels`` axes (one column, or one row) a plot function draws
    into.

    Parameters
    ----------
    panels : int
        Number of axes the plot needs.
    ax : matplotlib Axes or sequence of Axes, optional
        Draw into these (exactly ``panels`` of them); their figure is returned.
    fig : matplotlib.figure.Figure, optional
        Add the panels to this (empty) figure instead of a new one.
    figsize : (float, float)
        Size of a new figure [inch].
    sharex : bool
        Whether new panels share the x axis.
    row : bool
        New panels side by side in one row instead of one column.
    layout : str, optional
        Layout engine of a new figure (e.g. ``"constrained"``).

    Returns
    -------
    fig : matplotlib.figure.Figure
    axes : ndarray of Axes, shape (panels,)

    Raises
    ------
    InputError
        Both ``ax`` and ``fig`` given, or ``ax`` with the wrong number of axes.
    """
    if ax is not None:
        if fig is not None:
            raise InputError("ax, fig: give one of them, not both")
        axes = np.array(np.atleast_1d(np.asarray(ax, dtype=object)).ravel())
        if axes.size != panels:
            raise InputError(f"ax: expected {panels} Axes, got {axes.size}")
        return axes[0].figure, axes
    fig = fig if fig is not None else Figure(figsize=figsize, layout=layout)
    shape = (1, panels) if row else (panels, 1)
    axes = np.atleast_1d(fig.subplots(*shape, sharex=sharex, squeeze=False).ravel())
    return fig, axes


def finish_figure(fig: Figure, path: str | Path | None) -> Figure:
    """Save ``fig`` when ``path`` is given (:func:`save_figure`), and return it.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        A finished figure.
    path : str or Path or None
        Output file, or None to only return the figure.

    Returns
    -------
    matplotlib.figure.Figure
    """
    if path is not None:
        save_figure(fig, path)
    return fig


def plot_convergence(orbit: Any, path: str | Path | None = None, *, ax: Any = None,
                     fig: Figure | None = None, title: str | None = None) -> Figure:
    """Shooting residual ‖r‖₂ against Newton iteration (log scale), as the paper's Fig. 5.

    Parameters
    ----------
    orbit : PeriodicOrbit
        An orbit with ``residuals``, ``tol`` and ``segments``.
    path : str or Path, optional
        Write the figure to this file.
    ax : matplotlib Axes, optional
        Draw into these axes.
    fig : matplotlib.figure.Figure, optional
        Draw into this empty figure.
    title : str, optional
        Axes title (default: the number of segments).

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, (a,) = new_axes(1, ax=ax, fig=fig, figsize=(5.0, 3.4))
    r = np.asarray(orbit.residuals, dtype=float)
    a.semilogy(np.arange(r.size), np.maximum(r, 1e-17), "o-", color="C0")
    a.axhline(orbit.tol, color="0.5", ls="--", lw=0.8, label=f"tol = {orbit.tol:.0e}")
    a.set_xlabel("Newton iteration")
    a.set_ylabel(r"shooting defect $\|r\|_2$")
    a.set_xticks(np.arange(r.size))
    a.grid(True, which="both", alpha=0.3)
    a.legend(loc="upper right", fontsize=8)
    a.set_title(title or f"Multiple-shooting convergence ({orbit.segments} segments)")
    return finish_figure(fig, path)


def plot_orbit(orbit: Any, path: str | Path | None = None, *, periods: int = 3,
               samples_per_segment: int = 8, scale: Sequence[float] | None = None,
               names: Sequence[str] | None = None, units: Sequence[str] | None = None,
               title: str | None = None, ax: Any = None, fig: Figure | None = None,
               states: Sequence[int] | None = None) -> Figure:
    """The orbit's states over ``periods`` periods, node states marked (paper's Fig. 6).

    Parameters
    ----------
    orbit : PeriodicOrbit
        A shooting orbit (``trajectory``, ``nodes``, ``times``, ``period``, ``system``).
    path : str or Path, optional
        Write the figure to this file.
    periods : int
        Number of periods drawn.
    samples_per_segment : int
        Trajectory samples per shooting segment.
    scale : sequence of float, optional
        Factor per state (e.g. 180/π to draw an angle in degrees).
    names, units : sequence of str, optional
        Axis labels (default: the system's state names and units).
    title : str, optional
        Title of the top panel.
    ax : sequence of matplotlib Axes, optional
        One Axes per state to draw into.
    fig : matplotlib.figure.Figure, optional
        Draw into this empty figure.
    states : sequence of int, optional
        The indices of the states drawn (default all); ``scale``, ``names`` and ``units``
        then go with these.

    Returns
    -------
    matplotlib.figure.Figure
    """
    t, x = orbit.trajectory(samples_per_segment)
    nodes = orbit.nodes
    if states is not None:
        idx = [int(i) for i in states]
        x, nodes = x[:, idx], nodes[:, idx]
        names = names or [orbit.system.state_names[i] for i in idx]
        units = units or [orbit.system.state_units[i] for i in idx]
    t1, x1 = t[:-1], x[:-1]
    tt = np.concatenate([t1 + k * orbit.period for k in range(periods)] + [[t[-1] + (periods - 1)
                                                                             * orbit.period]])
    xx = np.vstack([x1] * periods + [x[-1:]])
    sc = np.ones(x.shape[1]) if scale is None else np.asarray(scale, dtype=float)
    names = list(names or orbit.system.state_names)
    units = list(units or orbit.system.state_units)
    fig, axes = new_axes(x.shape[1], ax=ax, fig=fig, figsize=(6.4, 1.7 * x.shape[1] + 0.6))
    nt = np.concatenate([orbit.times[:-1] + k * orbit.period for k in range(periods)])
    nx = np.vstack([nodes] * periods)
    for i, a in enumerate(axes):
        a.plot(tt, xx[:, i] * sc[i], color=f"C{i}", lw=1.2)
        a.plot(nt, nx[:, i] * sc[i], ".", color="k", ms=3)
        for k in range(periods + 1):
            a.axvline(orbit.times[0] + k * orbit.period, color="0.75", lw=0.6)
        a.set_ylabel(f"{names[i]}" + (f" [{units[i]}]" if units[i] else ""))
        a.grid(True, alpha=0.3)
    axes[-1].set_xlabel("t [s]")
    axes[0].set_title(title or f"Limit cycle over {periods} periods (T = {orbit.period:.5g} s); "
                      "dots: shooting nodes")
    fig.align_ylabels(list(axes))
    return finish_figure(fig, path)


def plot_multipliers(fl: Any, path: str | Path | None = None, *,
                     reference: Sequence[complex] | None = None,
                     reference_label: str = "reference", title: str | None = None,
                     ax: Any = None, fig: Figure | None = None) -> Figure:
    """Floquet multipliers against the unit circle, labelled with their values.

    Parameters
    ----------
    fl : FloquetResult
        The multipliers to draw (``fl.multipliers``).
    path : str or Path, optional
        Write the figure to this file.
    reference : sequence of complex, optional
        Multipliers to compare with (open circles), e.g. a paper's values.
    reference_label : str
        Legend entry of ``reference``.
    title : str, optional
        Axes title.
    ax : matplotlib Axes, optional
        Draw into these axes.
    fig : matplotlib.figure.Figure, optional
        Draw into this empty figure.

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, (a,) = new_axes(1, ax=ax, fig=fig, figsize=(4.8, 4.6))
    th = np.linspace(0, 2 * np.pi, 400)
    a.plot(np.cos(th), np.sin(th), color="0.5", lw=0.8)
    mu = np.asarray(fl.multipliers)
    a.plot(mu.real, mu.imag, "x", color="C3", ms=9, mew=2, label="computed")
    if reference is not None:
        ref = np.asarray(reference, dtype=complex)
        a.plot(ref.real, ref.imag, "o", mfc="none", color="C0", ms=9, label=reference_label)
    for j, m in enumerate(mu):
        a.annotate(f"{m.real:.4g}" + (f"{m.imag:+.3g}i" if abs(m.imag) > 1e-12 else ""),
                   (m.real, m.imag), textcoords="offset points", xytext=(6, 6 - 12 * (j % 2)),
                   fontsize=7)
    lim = max(1.15, 1.1 * float(np.max(np.abs(mu[np.isfinite(mu)]))))
    a.set_xlim(-lim, lim)
    a.set_ylim(-lim, lim)
    a.set_aspect("equal")
    a.axhline(0, color="0.85", lw=0.6)
    a.axvline(0, color="0.85", lw=0.6)
    a.set_xlabel("Re μ")
    a.set_ylabel("Im μ")
    a.grid(True, alpha=0.3)
    a.legend(loc="lower left", fontsize=8)
    a.set_title(title or "Floquet multipliers and the unit circle")
    return finish_figure(fig, path)
