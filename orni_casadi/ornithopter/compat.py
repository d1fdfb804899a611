"""The application's earlier import paths, kept working after its split into sub-packages.

Until version 0.1 every module of the application sat in one flat folder
(``orni_casadi.ornithopter.vehicle``, ``.analysis``, ``.cli_sweep`` …). The modules now live by
job — :mod:`.model`, :mod:`.flight`, :mod:`.parametric`, :mod:`.design`, :mod:`.commands` — and
the earlier path of each is an alias of its module: ``import orni_casadi.ornithopter.vehicle``
gives the module object ``orni_casadi.ornithopter.model.vehicle`` itself, so that a name set on
one (a test's ``monkeypatch``) is seen through the other, and pickles and checkpoints written
under either path stay readable. New code imports from the new paths or from
:mod:`orni_casadi.ornithopter`.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import sys
from types import MappingProxyType, ModuleType

__all__ = ["MOVED", "EarlierPaths"]

#: Earlier module name (under ``orni_casadi.ornithopter``) → its module now.
MOVED = MappingProxyType({
    "units": "model.units",
    "params": "model.params",
    "problem_file": "model.problem_file",
    "kinematics": "model.kinematics",
    "aero": "model.aero",
    "delaurier": "model.delaurier",
    "tail": "model.tail",
    "vehicle": "model.vehicle",
    "paper": "model.paper",
    "analysis": "flight.trim",
    "envelope": "flight.envelope",
    "airframe": "flight.airframe",
    "sting": "flight.sting",
    "sting_figure": "flight.sting_figure",
    "feedback": "flight.feedback",
    "report": "flight.report",
    "figures": "flight.figures",
    "maps": "parametric.branches",
    "boundary": "parametric.boundary",
    "stability_map": "parametric.stability_map",
    "sweep_task": "parametric.sweep_task",
    "maps_figures": "parametric.figures",
    "nlp": "design.nlp",
    "tasks": "design.tasks",
    "optimize": "design.optimize",
    "identify": "design.identify",
    "manoeuvre": "design.manoeuvre",
    "flags": "commands.flags",
    "cli": "commands",
    "cli_boundary": "commands.boundary",
    "cli_continue": "commands.continuation",
    "cli_manoeuvre": "commands.manoeuvre",
    "cli_map": "commands.map",
    "cli_optimize": "commands.optimize",
    "cli_study": "commands.study",
    "cli_sweep": "commands.sweep",
})

_PACKAGE = __name__.rpartition(".")[0]


class EarlierPaths(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Import finder that answers an earlier module path with the module that moved.

    Installed once on :data:`sys.meta_path` by :mod:`orni_casadi.ornithopter`.
    """

    def find_spec(self, fullname: str, path=None, target=None):
        """The alias's spec when ``fullname`` is an earlier path, else None.

        Parameters
        ----------
        fullname : str
            The module name asked for.
        path, target
            Unused (the import protocol's arguments).
        """
        head, _, name = fullname.rpartition(".")
        if head != _PACKAGE or name not in MOVED:
            return None
        return importlib.machinery.ModuleSpec(fullname, self)

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> ModuleType:
        """The module that moved, imported under its own name.

        Parameters
        ----------
        spec : ModuleSpec
            The alias's spec.
        """
        module = importlib.import_module(f"{_PACKAGE}.{MOVED[spec.name.rpartition('.')[2]]}")
        spec.loader_state = module.__spec__
        return module

    def exec_module(self, module: ModuleType) -> None:
        """Nothing to run (the module ran under its own name).

        Parameters
        ----------
        module : module
            The module that moved.
        """
        # The import system stamped the alias's spec on the module: give it back its own, so
        # that reloading and introspection see the module where it lives.
        module.__spec__ = module.__spec__.loader_state


def install() -> None:
    """Put one :class:`EarlierPaths` finder on :data:`sys.meta_path` (idempotent)."""
    if not any(isinstance(f, EarlierPaths) for f in sys.meta_path):
        sys.meta_path.append(EarlierPaths())
