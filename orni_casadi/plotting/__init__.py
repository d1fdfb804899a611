"""Figures for notebooks and files alike: each function returns its matplotlib ``Figure``,
accepts ``ax=`` / ``fig=`` to draw into existing axes, and writes a file only when given a
path. Importing this package does not select a matplotlib backend."""

from .figures import (
    finish_figure,
    new_axes,
    plot_convergence,
    plot_multipliers,
    plot_orbit,
    save_figure,
)

__all__ = [
    "finish_figure",
    "new_axes",
    "plot_convergence",
    "plot_multipliers",
    "plot_orbit",
    "save_figure",
]
