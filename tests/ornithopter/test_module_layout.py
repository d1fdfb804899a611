"""The application's modules: sorted ``__all__`` naming what exists, the old import path kept."""

from __future__ import annotations

import importlib
import pkgutil

import pytest

import orni_casadi.ornithopter as orni

MODULES = sorted(info.name for info in pkgutil.walk_packages(orni.__path__, orni.__name__ + "."))


def _isort_key(name: str) -> tuple[int, str]:
    # Constants, then classes, then functions (ruff's "isort-style" order of __all__).
    return (0 if name.isupper() else 1 if name[:1].isupper() else 2, name)


@pytest.mark.parametrize("name", [orni.__name__, *MODULES])
def test_all_is_sorted_and_names_exist(name):
    module = importlib.import_module(name)
    names = list(module.__all__)
    assert names == sorted(names, key=_isort_key)
    assert len(set(names)) == len(names)
    assert [n for n in names if not hasattr(module, n)] == []


def test_optimize_keeps_the_earlier_import_path():
    from orni_casadi.ornithopter import nlp, optimize, problem_file, tasks

    for n in optimize.__all__:
        home = next(m for m in (nlp, tasks, problem_file) if n in m.__all__)
        assert getattr(optimize, n) is getattr(home, n), n
    assert {"OrnithopterOCP", "calibrate", "load_optimize_spec", "write_problem_file",
            "level_flight_trim", "optimal_kinematics", "Calibration"} <= set(optimize.__all__)


def test_sweep_fingerprint_does_not_depend_on_the_module_path():
    # The formula the checkpoints of earlier releases were written with, the task's module
    # path spelled out: a moved module must still produce it, or old checkpoints stop resuming.
    import hashlib
    from pathlib import Path

    from orni_casadi.ornithopter.sweep_task import MEANS, OrnithopterSweep

    text = (Path(__file__).resolve().parents[2] / "problems" / "dietl_garcia_2008.toml"
            ).read_text(encoding="utf-8")
    kind = "orni_casadi.ornithopter.sweep_task.OrnithopterSweep"
    expected = hashlib.sha256(repr((kind, text, None, False, MEANS,
                                    "rows: valid, validity_reasons")).encode()).hexdigest()
    assert OrnithopterSweep(text).fingerprint() == expected

    class Variant(OrnithopterSweep):  # a subclass solves differently: its own fingerprint
        pass

    assert Variant(text).fingerprint() != expected


# The flat layout before the split by job, spelled out (not read from compat.MOVED): each
# earlier path must give the module that moved, the same object.
EARLIER = {
    "units": "model", "params": "model", "problem_file": "model", "kinematics": "model",
    "aero": "model", "delaurier": "model", "tail": "model", "vehicle": "model",
    "paper": "model", "analysis": "flight.trim", "envelope": "flight", "airframe": "flight",
    "sting": "flight", "sting_figure": "flight", "feedback": "flight", "report": "flight",
    "figures": "flight", "maps": "parametric.branches", "boundary": "parametric",
    "stability_map": "parametric", "sweep_task": "parametric", "maps_figures":
    "parametric.figures", "nlp": "design", "tasks": "design", "optimize": "design",
    "identify": "design", "manoeuvre": "design", "flags": "commands", "cli": "commands",
    "cli_boundary": "commands.boundary", "cli_continue": "commands.continuation",
    "cli_manoeuvre": "commands.manoeuvre", "cli_map": "commands.map",
    "cli_optimize": "commands.optimize", "cli_study": "commands.study",
    "cli_sweep": "commands.sweep",
}


@pytest.mark.parametrize("old", sorted(EARLIER))
def test_earlier_module_paths_give_the_moved_module(old):
    new = EARLIER[old] if "." in EARLIER[old] or old == "cli" else f"{EARLIER[old]}.{old}"
    moved = importlib.import_module(f"orni_casadi.ornithopter.{new}")
    assert importlib.import_module(f"orni_casadi.ornithopter.{old}") is moved
    assert moved.__spec__.name == moved.__name__ == f"orni_casadi.ornithopter.{new}"


def test_earlier_entry_point_targets_still_resolve():
    from importlib.metadata import EntryPoint

    from orni_casadi.cli import Command

    for target in ("orni_casadi.ornithopter.cli:TRIM", "orni_casadi.ornithopter.cli_sweep:SWEEP",
                   "orni_casadi.ornithopter.cli_optimize:CALIBRATE"):
        ep = EntryPoint(name="x", value=target, group="orni.commands")
        assert isinstance(ep.load(), Command), target


def test_earlier_module_names_are_attributes_of_the_package_and_paths_below_them_resolve():
    import orni_casadi.ornithopter.cli.trim as below
    from orni_casadi.ornithopter.commands import trim as moved

    assert orni.analysis is importlib.import_module("orni_casadi.ornithopter.flight.trim")
    assert orni.maps.continue_trim is orni.parametric.branches.continue_trim
    assert below is moved  # not a second copy of the module under the alias's package
    with pytest.raises(AttributeError, match="no attribute 'nonesuch'"):
        orni.nonesuch  # noqa: B018
