"""Bifurcation diagrams of branches (matplotlib, imported lazily)."""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["plot_branch"]


def plot_branch(branch: Any, y: Any = "period", *, ax: Any = None, path: str | None = None,
                column: int = 0) -> Any:
    """Draw ``branch``: solid stable, dashed unstable segments, special points labelled.

    Parameters
    ----------
    branch : Branch
        The branch.
    y : str, int or callable
        The ordinate (see :meth:`Branch.measure`); on a two-parameter curve ``"period"`` is
        replaced by the other parameter.
    ax : matplotlib Axes, optional
        Axes to draw on (default: a new figure).
    path : str, optional
        Save the figure there (only then).
    column : int
        Abscissa column of a two-parameter curve.

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib

    if ax is None:
        import matplotlib.figure

        fig = matplotlib.figure.Figure(figsize=(6, 4))
        ax = fig.add_subplot(1, 1, 1)
    else:
        fig = ax.figure
    v = np.asarray(branch.values, dtype=float)
    two = v.ndim == 2
    if two:
        xs = v[:, column]
        ys = v[:, 1 - column] if y == "period" else branch.measure(y)
        xlabel, ylabel = branch.parameter[column], (branch.parameter[1 - column]
                                                   if y == "period" else str(y))
    else:
        xs, ys = v, branch.measure(y)
        xlabel, ylabel = str(branch.parameter), str(y) if not callable(y) else "y"
    stable = np.asarray(branch.stable, dtype=bool)
    color = matplotlib.rcParams["axes.prop_cycle"].by_key()["color"][0]
    start = 0
    for i in range(1, len(xs) + 1):
        if i == len(xs) or stable[i] != stable[start]:
            stop = min(i + 1, len(xs))
            ax.plot(xs[start:stop], ys[start:stop], "-" if stable[start] else "--",
                    color=color, lw=1.5)
            start = i
    for b in branch.bifurcations:
        j = b.index
        if two:
            bx, by = b.value[column], b.value[1 - column]
        else:
            frac = 0.5
            if j + 1 < len(xs) and xs[j + 1] != xs[j]:
                frac = float(np.clip((b.value - xs[j]) / (xs[j + 1] - xs[j]), 0, 1))
            bx = b.value
            by = ys[j] + frac * (ys[min(j + 1, len(ys) - 1)] - ys[j])
        ax.plot([bx], [by], "o", color="k", ms=4)
        ax.annotate(b.kind, (bx, by), textcoords="offset points", xytext=(4, 4), fontsize=8)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    if path is not None:
        fig.savefig(path)
    return fig
