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
import importlib.util
import sys
from types import MappingProxyType, ModuleType

__all__ = ["MOVED", "EarlierPaths", "install", "moved_name"]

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
    "unsteady": "model.unsteady",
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


def moved_name(fullname: str) -> str | None:
    """The module an earlier path names now, or None when ``fullname`` is no earlier path.

    Parameters
    ----------
    fullname : str
        A module name, e.g. ``orni_casadi.ornithopter.vehicle`` or, below an earlier path
        that is a package now, ``orni_casadi.ornithopter.cli.trim``.
    """
    prefix = _PACKAGE + "."
    if not fullname.startswith(prefix):
        return None
    head, dot, rest = fullname[len(prefix):].partition(".")
    if head not in MOVED:
        return None
    return f"{_PACKAGE}.{MOVED[head]}{dot}{rest}"


class EarlierPaths(importlib.abc.MetaPathFinder, importlib.abc.InspectLoader):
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
        new = moved_name(fullname)
        if new is None:
            return None
        real = importlib.util.find_spec(new)
        if real is None:
            return None
        return importlib.machinery.ModuleSpec(fullname, self, origin=real.origin,
                                              is_package=real.submodule_search_locations
                                              is not None)

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> ModuleType:
        """The module that moved, imported under its own name.

        Parameters
        ----------
        spec : ModuleSpec
            The alias's spec.
        """
        module = importlib.import_module(moved_name(spec.name))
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

    def get_source(self, fullname: str) -> str | None:
        """The moved module's source (``python -m`` and tracebacks read it).

        Parameters
        ----------
        fullname : str
            An earlier path.
        """
        new = moved_name(fullname)
        real = importlib.util.find_spec(new)
        return real.loader.get_source(new)

    def get_code(self, fullname: str):
        """Code that runs the moved module as ``__main__`` (``python -m`` an earlier path).

        The moved module's own code would run in the alias's package, where its relative
        imports do not resolve; this runs it where it lives.

        Parameters
        ----------
        fullname : str
            An earlier path.
        """
        return compile(f"import runpy\nrunpy.run_module({moved_name(fullname)!r}, "
                       "run_name='__main__', alter_sys=True)\n", f"<{fullname}>", "exec")

    def is_package(self, fullname: str) -> bool:
        """Whether the moved module is a package.

        Parameters
        ----------
        fullname : str
            An earlier path.
        """
        return importlib.util.find_spec(moved_name(fullname)).submodule_search_locations \
            is not None


def install() -> None:
    """Put one :class:`EarlierPaths` finder first on :data:`sys.meta_path` (idempotent).

    First, so that a stale flat module left in an old installation cannot shadow the alias.
    """
    if not any(isinstance(f, EarlierPaths) for f in sys.meta_path):
        sys.meta_path.insert(0, EarlierPaths())
