"""The documentation builds offline with warnings as errors, and leaves the tree clean.

Runs ``sphinx-build -W --keep-going -b html docs <tmp>`` in a subprocess: the guide pages
(Markdown through MyST), the API reference (autodoc with numpydoc) and the gallery, whose
scripts are executed (about half a minute on a 2-core machine). Sphinx and its extensions
are in the ``test`` extra (through ``docs``): when they are missing this test fails, it does
not skip. The build may write only sphinx-gallery's generated folder in the source tree
(``docs/auto_examples/``, ignored by git); ``git status`` is the same before and after.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import myst_parser  # noqa: F401  (missing documentation tools fail here, not skip)
import numpydoc  # noqa: F401
import pydata_sphinx_theme  # noqa: F401
import sphinx  # noqa: F401
import sphinx_gallery  # noqa: F401

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"

GUIDE = ["index", "paper", "vehicle_files", "generic_engine", "engine", "continuation",
         "design_maps", "sweeps", "studies", "manoeuvres_tvlqr", "manoeuvres", "c_export",
         "model_calibration", "model", "calibration", "boundaries", "unsteady", "performance",
         "known_issues"]
API = ["index", "orni_casadi", "orbits", "stability", "control", "optim", "continuation",
       "export", "sweep", "plotting", "discretization", "system", "integrators", "errors",
       "ornithopter", "ornithopter.model", "ornithopter.flight", "ornithopter.parametric",
       "ornithopter.design"]
GALLERY = ["plot_van_der_pol", "plot_duffing_folds", "plot_ornithopter_trim"]


def _git_status() -> str | None:
    git = shutil.which("git")
    if git is None or not (ROOT / ".git").exists():
        return None
    out = subprocess.run([git, "status", "--porcelain", "--untracked-files=all"], cwd=ROOT,
                         capture_output=True, text=True, check=True)
    return out.stdout


def test_conf_fetches_nothing():
    text = (DOCS / "conf.py").read_text(encoding="utf-8")
    assert "sphinx.ext.intersphinx" not in text, "the build must stay offline"


def test_docs_build_with_warnings_as_errors(tmp_path):
    before = _git_status()
    out = tmp_path / "html"
    env = dict(os.environ, MPLBACKEND="Agg", PYTHONPATH=os.pathsep.join(
        [str(ROOT), os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep))
    run = subprocess.run(
        [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-b", "html",
         "-d", str(tmp_path / "doctrees"), str(DOCS), str(out)],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=900)
    assert run.returncode == 0, f"sphinx-build failed:\n{run.stderr[-6000:]}"

    missing = [f"{page}.html" for page in GUIDE if not (out / f"{page}.html").is_file()]
    missing += [f"api/{page}.html" for page in API if not (out / "api" / f"{page}.html").is_file()]
    missing += [f"auto_examples/{page}.html" for page in ["index", *GALLERY]
                if not (out / "auto_examples" / f"{page}.html").is_file()]
    assert not missing, f"pages not built: {missing}"
    for page in GALLERY:  # each example ran and its figure is embedded in its page
        assert (out / "_images" / f"sphx_glr_{page}_001.png").is_file(), page
        html = (out / "auto_examples" / f"{page}.html").read_text(encoding="utf-8")
        assert f"sphx_glr_{page}_001.png" in html, page
    # The API pages hold the documented objects, not only their titles.
    api = (out / "api" / "orbits.html").read_text(encoding="utf-8")
    assert 'id="orni_casadi.orbits.find_periodic_orbit"' in api
    compat = [p.name for p in (out / "api").glob("*compat*")]
    assert not compat, f"the compatibility aliases have no pages of their own: {compat}"

    after = _git_status()
    assert after == before, f"the build changed the working tree:\n{after}"
