"""Sphinx configuration of the orni-casadi documentation.

Build with ``sphinx-build -W --keep-going -b html docs docs/_build/html`` from the repository
root (``pip install -e ".[docs]"``). The build is offline: no intersphinx inventories are
fetched. The gallery scripts in ``docs/examples/`` run at build time; sphinx-gallery writes
their pages into ``docs/auto_examples/`` (ignored by git).
"""

from __future__ import annotations

import os
import re
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
os.environ.setdefault("MPLBACKEND", "Agg")

import orni_casadi  # noqa: E402

project = "orni-casadi"
author = "orni-casadi contributors"
copyright = "orni-casadi contributors"  # noqa: A001
release = orni_casadi.__version__ if hasattr(orni_casadi, "__version__") else "0.1.0"
version = release

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "numpydoc",
    "myst_parser",
    "sphinx_gallery.gen_gallery",
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build", "**.ipynb_checkpoints", "examples/README.txt"]
templates_path: list[str] = []

# -- autodoc / autosummary / numpydoc ---------------------------------------------------------
autodoc_member_order = "bysource"
autodoc_typehints = "none"  # the numpydoc sections carry the types
autosummary_generate = False  # the API pages are written by hand (one per public module)
# Class members are documented by autodoc (``:members:``); numpydoc's own member tables would
# list each method a second time as an autosummary table of unresolvable stubs.
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
# Cross-references are not nitpicky: docstrings name types informally ("array (n, n)",
# "callable", "(float, float)"); numpydoc's type cross-referencing stays off for that reason.
nitpicky = False
numpydoc_xref_param_type = False
numpydoc_validation_checks: set[str] = set()

# -- MyST (the Markdown pages) ------------------------------------------------------------------
myst_enable_extensions = ["dollarmath", "amsmath", "colon_fence", "deflist"]
myst_heading_anchors = 3  # links such as engine.md#continuation-and-bifurcations resolve

# -- sphinx-gallery -------------------------------------------------------------------------------
sphinx_gallery_conf = {
    "examples_dirs": "examples",
    "gallery_dirs": "auto_examples",
    "filename_pattern": r"/plot_",
    "download_all_examples": False,
    "remove_config_comments": True,
    "within_subsection_order": "FileNameSortKey",
    "show_memory": False,
    "plot_gallery": "True",
    "write_computation_times": False,
}

# -- HTML -----------------------------------------------------------------------------------------
html_theme = "pydata_sphinx_theme"
html_title = "orni-casadi"
html_theme_options = {
    "navigation_with_keys": False,
    "show_toc_level": 2,
    # Three guide pages in the header keep it on one line; the rest under "More".
    "header_links_before_dropdown": 3,
    "navbar_align": "left",
}
# The guide pages have no sub-pages: no empty "Section Navigation" column beside them
# (the API reference and the gallery keep theirs).
html_sidebars = {"*": []}
html_static_path: list[str] = []


# -- docstrings written for help() as well as for the site ------------------------------------
# The docstrings write absolute values and norms as |x| and ‖x‖, as they read in help(); to
# reStructuredText a |x| is a substitution reference, and the project defines none. Escape the
# bars outside inline literals and math roles, so they render as written.
_LITERAL = re.compile(r"(``.+?``|:math:`[^`]*`)")


def _escape_bars(line: str) -> str:
    parts = _LITERAL.split(line)
    return "".join(p if i % 2 else p.replace("|", r"\|") for i, p in enumerate(parts))


_UNDERLINE = re.compile(r"^\s*([-=~^\"'`#*+])\1{2,}\s*$")


def _docstring_bars(app, what, name, obj, options, lines):
    """Escape the bars of each docstring line; a title underline grows with its title."""
    out = [_escape_bars(line) for line in lines]
    for i in range(len(out) - 1):
        added = len(out[i]) - len(lines[i])
        if added and _UNDERLINE.match(lines[i + 1]) and len(lines[i + 1]) >= len(lines[i]):
            out[i + 1] = out[i + 1] + out[i + 1].strip()[0] * added
    lines[:] = out


def setup(app):
    app.connect("autodoc-process-docstring", _docstring_bars, priority=600)
