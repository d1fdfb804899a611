"""Figures of a trim branch (:func:`.parametric.branches.continue_trim`): bifurcation diagrams, the
multipliers against the unit circle, power and the closed-loop radius of the LQR; and the
stability map of a design plane (:func:`.stability_map.stability_map`).

As in :mod:`orni_casadi.plotting`: each function returns its ``Figure``, draws into ``ax=`` /
``fig=`` when given, and writes a file only when given a path.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from ...plotting.figures import HATCH_GREY, finish_figure, hatch_region, new_axes
from .branches import TrimBranch

__all__ = ["mark_start", "plot_branch_diagram", "plot_branch_lqr", "plot_branch_multipliers",
           "plot_stability_map", "start_label"]

_MARKERS = {"LPC": ("s", "C3"), "PD": ("D", "C1"), "NS": ("o", "C2"), "BP": ("^", "C4")}


def constant_runs(mask: np.ndarray) -> list[slice]:
    """Slices of consecutive points where ``mask`` is constant (sharing the end points).

    Parameters
    ----------
    mask : ndarray of bool
        E.g. the stability of each point of a branch.
    """
    out, start = [], 0
    for i in range(1, len(mask) + 1):
        if i == len(mask) or mask[i] != mask[start]:
            out.append(slice(start, min(i + 1, len(mask))))
            start = i
    return out


def start_label(tb: TrimBranch) -> str:
    """The legend entry of a branch's start point: ``"start trim (the problem's values)"``
    when it has the problem's parameter values, else ``"start trim"``.

    Parameters
    ----------
    tb : TrimBranch
        The branch.

    Returns
    -------
    str
    """
    return "start trim (the problem's values)" if tb.starts_at_problem else "start trim"


def mark_start(ax: Any, tb: TrimBranch, x: Any, y: Any) -> None:
    """The branch's start point (``tb.start_index``) at (x, y): a black-edged white square.

    Parameters
    ----------
    ax : matplotlib Axes
        Axes to draw on.
    tb : TrimBranch
        The branch (its legend entry: :func:`start_label`).
    x, y : float
        The point, in the axes' units.
    """
    ax.plot([x], [y], ls="none", marker="s", ms=8, mfc="w", mec="k", mew=1.6, zorder=6,
            label=start_label(tb))


def _draw_measure(ax: Any, tb: TrimBranch, y: np.ndarray, y_bif: list[float], scale: float,
                  color: str = "C0", label: str | None = None) -> None:
    x = tb.values / scale
    for sl in constant_runs(tb.stable):
        ax.plot(x[sl], y[sl], color=color, lw=1.6, ls="-" if tb.stable[sl.start] else "--",
                label=(label if sl.start == 0 else None))
    bad = ~tb.valid
    if np.any(bad):
        ax.plot(x[bad], y[bad], ls="none", marker="x", color="0.55", ms=4,
                label="outside the model's validity envelope" if label else None)
    for b, yb in zip(tb.bifurcations, y_bif, strict=True):
        mk, col = _MARKERS.get(b.kind, ("*", "k"))
        ax.plot([b.value / scale], [yb], marker=mk, color=col, ms=7, ls="none", zorder=5)
        ax.annotate(b.kind, (b.value / scale, yb), textcoords="offset points", xytext=(5, 5),
                    fontsize=8, color=col)


def plot_branch_diagram(tb: TrimBranch, path: str | Path | None = None, *, unit: str = "",
                        scale: float = 1.0, ax: Any = None, fig: Figure | None = None) -> Figure:
    """Bifurcation diagrams: mean airspeed, mean flight-path angle and power along a branch.

    Stable parts solid, unstable dashed, points outside the validity envelope crossed in
    grey, located special points marked and labelled (switched PD branches in orange), the
    start trim (``tb.start_index``) a black square on every panel (:func:`start_label`).

    Parameters
    ----------
    tb : TrimBranch
        The branch.
    path : str or Path, optional
        Write the figure to this file.
    unit : str
        Unit of the parameter axis (the values are divided by ``scale``).
    scale : float
        Factor from the axis unit to SI.
    ax : sequence of 3 matplotlib Axes, optional
        Axes for airspeed, flight-path angle and power.
    fig : matplotlib.figure.Figure, optional
        Draw into this empty figure.

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, axes = new_axes(3, ax=ax, fig=fig, figsize=(7.0, 8.5))
    rows = [("mean_airspeed", "mean airspeed [m/s]"),
            ("mean_flight_path_angle_deg", "mean flight-path angle [deg]")]
    for a, (key, lab) in zip(axes[:2], rows, strict=False):
        _draw_measure(a, tb, tb.means[key], [m.get(key, np.nan) for m in
                                             tb.bifurcation_means], scale, label="trim branch")
        for sw in tb.switched:
            _draw_measure(a, sw, sw.means[key], [m.get(key, np.nan) for m in
                                                 sw.bifurcation_means], scale, color="C1")
        a.set_ylabel(lab)
    axes[1].axhline(0.0, color="k", lw=0.6, alpha=0.5)
    _draw_measure(axes[2], tb, tb.means["mean_power"],
                  [m.get("mean_power", np.nan) for m in tb.bifurcation_means], scale,
                  label="mean power")
    axes[2].plot(tb.values / scale, tb.means["mean_positive_power"], color="C5", lw=1.0,
                 label="mean positive power")
    s = tb.start_index
    for a, key in zip(axes, ("mean_airspeed", "mean_flight_path_angle_deg", "mean_power"),
                      strict=True):
        mark_start(a, tb, tb.values[s] / scale, tb.means[key][s])
    axes[2].set_ylabel("power [W]")
    axes[2].set_xlabel(f"{tb.parameter} [{unit}]" if unit else tb.parameter)
    for a in axes:
        a.legend(fontsize=8)
        a.grid(True, alpha=0.3)
    axes[0].set_title(f"Trim branch in {tb.parameter} (solid stable, dashed unstable)")
    return finish_figure(fig, path)


def plot_branch_multipliers(tb: TrimBranch, path: str | Path | None = None, *,
                            unit: str = "", scale: float = 1.0, ax: Any = None,
                            fig: Figure | None = None) -> Figure:
    """The Floquet multipliers along a branch against the unit circle, coloured by the
    parameter, with the spectral radius against the parameter; the start trim's
    multipliers and radius in black squares.

    Parameters
    ----------
    tb : TrimBranch
        The branch.
    path : str or Path, optional
        Write the figure to this file.
    unit : str
        Unit of the parameter (the values are divided by ``scale``).
    scale : float
        Factor from that unit to SI.
    ax : sequence of 2 matplotlib Axes, optional
        Axes for the complex plane and the spectral radius.
    fig : matplotlib.figure.Figure, optional
        Draw into this empty figure.

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, axes = new_axes(2, ax=ax, fig=fig, figsize=(11.0, 4.8), sharex=False, row=True,
                         layout="constrained")
    x = tb.values / scale
    th = np.linspace(0, 2 * np.pi, 361)
    axes[0].plot(np.cos(th), np.sin(th), color="k", lw=0.8)
    mu = np.asarray(tb.multipliers)
    col = np.repeat(x[:, None], mu.shape[1], axis=1)
    sc = axes[0].scatter(mu.real.ravel(), mu.imag.ravel(), c=col.ravel(), s=9, cmap="viridis")
    fig.colorbar(sc, ax=axes[0], label=f"{tb.parameter} [{unit}]" if unit else tb.parameter)
    for b in tb.bifurcations:
        mk, c = _MARKERS.get(b.kind, ("*", "k"))
        m = np.asarray(b.multipliers)
        axes[0].plot(m.real, m.imag, ls="none", marker=mk, mfc="none", color=c, ms=8,
                     label=f"{b.kind} at {b.value / scale:.4g}")
    ms = mu[tb.start_index]
    axes[0].plot(ms.real, ms.imag, ls="none", marker="s", ms=8, mfc="none", mec="k", mew=1.6,
                 zorder=6, label=start_label(tb))
    far = int(np.sum(np.abs(mu) > 2.0))
    axes[0].set_xlim(-2.0, 2.0)
    axes[0].set_ylim(-2.0, 2.0)
    axes[0].set_aspect("equal")
    if far:
        axes[0].text(0.02, 0.02, f"{far} multiplier(s) beyond |μ| = 2 not shown (see right)",
                     transform=axes[0].transAxes, fontsize=7)
    axes[0].set_xlabel(r"Re $\mu$")
    axes[0].set_ylabel(r"Im $\mu$")
    axes[0].set_title("Floquet multipliers along the branch")
    axes[0].legend(fontsize=7)
    rho = tb.spectral_radius
    for sl in constant_runs(tb.stable):
        axes[1].plot(x[sl], rho[sl], color="C0", ls="-" if tb.stable[sl.start] else "--")
    mark_start(axes[1], tb, x[tb.start_index], rho[tb.start_index])
    axes[1].legend(fontsize=7)
    axes[1].axhline(1.0, color="k", lw=0.6)
    axes[1].set_yscale("log")
    axes[1].set_xlabel(f"{tb.parameter} [{unit}]" if unit else tb.parameter)
    axes[1].set_ylabel(r"spectral radius max $|\mu|$")
    for a in axes:
        a.grid(True, alpha=0.3)
    return finish_figure(fig, path)


def plot_branch_lqr(tb: TrimBranch, path: str | Path | None = None, *, unit: str = "",
                    scale: float = 1.0, ax: Any = None, fig: Figure | None = None) -> Figure:
    """Open- and closed-loop (periodic LQR) spectral radius against the parameter, the start
    trim's open-loop radius a black square.

    Parameters
    ----------
    tb : TrimBranch
        A branch computed with ``lqr=True``.
    path : str or Path, optional
        Write the figure to this file.
    unit : str
        Unit of the parameter (the values are divided by ``scale``).
    scale : float
        Factor from that unit to SI.
    ax : matplotlib Axes, optional
        Draw into these axes.
    fig : matplotlib.figure.Figure, optional
        Draw into this empty figure.

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, axes = new_axes(1, ax=ax, fig=fig, figsize=(7.0, 4.0))
    x = tb.values / scale
    axes[0].semilogy(x, tb.spectral_radius, color="C3", label="open loop")
    if tb.lqr_radius is not None:
        axes[0].semilogy(x, tb.lqr_radius, color="C0", label="closed loop (periodic LQR)")
    mark_start(axes[0], tb, x[tb.start_index], tb.spectral_radius[tb.start_index])
    axes[0].axhline(1.0, color="k", lw=0.6)
    axes[0].set_xlabel(f"{tb.parameter} [{unit}]" if unit else tb.parameter)
    axes[0].set_ylabel(r"spectral radius max $|\mu|$")
    axes[0].legend(fontsize=8)
    axes[0].grid(True, alpha=0.3)
    return finish_figure(fig, path)


_CURVE_STYLE = {"LPC": ("k", "-.", "fold (LPC): multiplier +1"),
                "PD": ("C1", "-.", "period doubling (PD): multiplier −1"),
                "NS": ("m", "-.", "Neimark–Sacker (NS): complex pair on |μ| = 1")}


def plot_stability_map(sm: Any, path: str | Path | None = None, *, ax: Any = None,
                       fig: Figure | None = None) -> Figure:
    """The stability map of a design plane: spectral radius and mean power, with the
    |μ| = 1 contour (bold), the level-flight contour, the boundary curves, and the points
    without a trim or outside the validity envelope marked.

    Parameters
    ----------
    sm : StabilityMap
        The map (:func:`.stability_map.stability_map`); axes in the problem file's units.
    path : str or Path, optional
        Write the figure to this file.
    ax : sequence of 2 matplotlib Axes, optional
        Axes for the spectral radius and the mean power.
    fig : matplotlib.figure.Figure, optional
        Draw into this empty figure.

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.colors import TwoSlopeNorm
    from matplotlib.lines import Line2D

    fig, axes = new_axes(2, ax=ax, fig=fig, figsize=(13.0, 5.4), sharex=False, row=True,
                         layout="constrained")
    X, Y = np.meshgrid(sm.x / sm.x_factor, sm.y / sm.y_factor, indexing="ij")
    conv, valid = sm.converged, sm.valid
    enough = int(conv.sum()) >= 4
    lrho = np.ma.masked_invalid(np.log10(sm.spectral_radius))
    handles: list = []
    if enough:
        lo, hi = float(lrho.min()), float(lrho.max())
        lo, hi = min(lo, -1e-3), max(hi, 1e-3)
        levels = np.unique(np.concatenate([np.linspace(lo, 0, 8), np.linspace(0, hi, 10)]))
        cs = axes[0].contourf(X, Y, lrho, levels=levels, cmap="RdBu_r",
                              norm=TwoSlopeNorm(vmin=lo, vcenter=0.0, vmax=hi))
        ticks = [t for t in (0.1, 0.2, 0.5, 1, 2, 5, 10, 20, 50, 100, 200)
                 if lo <= np.log10(t) <= hi]
        cb = fig.colorbar(cs, ax=axes[0], ticks=np.log10(ticks))
        cb.ax.set_yticklabels([f"{t:g}" for t in ticks])
        cb.set_label(r"spectral radius max $|\mu|$ (blue stable, red unstable)")
        if lo < 0 < hi:
            axes[0].contour(X, Y, lrho, levels=[0.0], colors="k", linewidths=2.6)
            handles.append(Line2D([], [], color="k", lw=2.6, label=r"$|\mu| = 1$ (grid)"))
        pw = np.ma.masked_invalid(sm.power)
        cp = axes[1].contourf(X, Y, pw, levels=14, cmap="viridis")
        fig.colorbar(cp, ax=axes[1], label="mean power [W]")
        axes[1].contour(X, Y, pw, levels=cp.levels[::2], colors="w", linewidths=0.5,
                        alpha=0.6)
        # Level flight on the problem's own sheet (a contour across a fold would join two
        # sheets of trims).
        gam = np.ma.masked_invalid(np.where(sm.flight_sheet(), sm.flight_path_angle, np.nan))
        if gam.count() >= 4 and gam.min() < 0 < gam.max():
            for a in axes:
                a.contour(X, Y, gam, levels=[0.0], colors="lime", linewidths=2.0,
                          linestyles="--")
            handles.append(Line2D([], [], color="lime", lw=2.0, ls="--",
                                  label="level flight (mean flight-path angle 0) on the "
                                        "problem's sheet"))
        bad = conv & ~valid
        if bad.any():
            for a in axes:
                handle = hatch_region(a, X, Y, bad,
                                      label="outside the model's validity envelope")
                a.plot(X[bad], Y[bad], ls="none", marker=".", color=HATCH_GREY, ms=3)
            handles.append(handle)
    else:
        for a in axes:
            a.text(0.5, 0.5, "too few trims for a map", transform=a.transAxes, ha="center")
    if (~conv).any():
        for a in axes:
            a.plot(X[~conv], Y[~conv], ls="none", marker="x", color="0.15", ms=5)
        handles.append(Line2D([], [], ls="none", marker="x", color="0.15",
                              label="no trim on this sheet"))
    kinds = set()
    for c in sm.boundaries:
        col, ls, lab = _CURVE_STYLE.get(c.kind, ("k", ":", c.kind))
        v = np.asarray(c.values).reshape(-1, 2)
        for a in axes:
            a.plot(v[:, 0] / sm.x_factor, v[:, 1] / sm.y_factor, color=col, ls=ls, lw=2.2,
                   marker="o", ms=2.5)
            a.plot([c.seed[0] / sm.x_factor], [c.seed[1] / sm.y_factor], marker="*",
                   color=col, ms=11, ls="none")
        if len(v):
            mid = v[len(v) // 2]
            axes[0].annotate(c.kind + (" (trace stopped)" if c.failed else ""),
                             (mid[0] / sm.x_factor, mid[1] / sm.y_factor),
                             textcoords="offset points", xytext=(6, 6), fontsize=9,
                             color=col, weight="bold")
        if c.kind not in kinds:
            kinds.add(c.kind)
            handles.append(Line2D([], [], color=col, ls=ls, lw=2.2, label=lab))
    for kind in sorted({k for k, *_ in sm.located}):
        col = _CURVE_STYLE.get(kind, ("k", ":", kind))[0]
        pts = np.array([(px, py) for k, px, py, _ in sm.located if k == kind])
        for a in axes:
            a.plot(pts[:, 0] / sm.x_factor, pts[:, 1] / sm.y_factor, ls="none", marker="D",
                   mfc="w", mec=col, ms=5, mew=1.4)
        handles.append(Line2D([], [], ls="none", marker="D", mfc="w", mec=col, mew=1.4,
                              label=f"{kind} located on a grid line"))
    xl = f"{sm.x_name} [{sm.x_unit}]" if sm.x_unit else sm.x_name
    yl = f"{sm.y_name} [{sm.y_unit}]" if sm.y_unit else sm.y_name
    for a, title in zip(axes, ("Floquet stability of the trims", "mean power"), strict=True):
        a.set_xlim(X.min(), X.max())
        a.set_ylim(Y.min(), Y.max())
        a.set_xlabel(xl)
        a.set_ylabel(yl)
        a.set_title(f"{sm.problem_name}: {title}")
    if handles:
        fig.legend(handles=handles, loc="outside lower center", ncol=min(len(handles), 3),
                   fontsize=8, frameon=False)
    return finish_figure(fig, path)
