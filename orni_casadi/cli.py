"""The ``orni`` command line: sub-commands for the main tasks, ``--json`` for scripts."""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from .errors import OrniError

__all__ = ["ENTRY_POINT_GROUP", "Command", "build_parser", "main", "register"]

_COMMANDS: dict[str, tuple[Callable[[argparse.ArgumentParser], None],
                           Callable[[argparse.Namespace], int]]] = {}


@dataclass(frozen=True)
class Command:
    """A sub-command of ``orni``, the object an ``orni.commands`` entry point refers to.

    Parameters
    ----------
    setup : callable
        ``setup(parser)`` adds the command's arguments to its ``argparse`` sub-parser.
    run : callable
        ``run(args) -> int`` executes it and returns the exit code; the first line of its
        docstring is the command's help.
    """

    setup: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]


def register(name: str, setup: Callable[[argparse.ArgumentParser], None],
             run: Callable[[argparse.Namespace], int]) -> None:
    """Add a sub-command by hand (the package's own commands come from entry points).

    Parameters
    ----------
    name : str
        The command's name on the command line.
    setup : callable
        ``setup(parser)`` adds its arguments.
    run : callable
        ``run(args) -> int`` executes it (returns the exit code).
    """
    _COMMANDS[name] = (setup, run)


def complex_list(values: Sequence[complex]) -> list[list[float]]:
    """Complex numbers as JSON-friendly [re, im] pairs.

    Parameters
    ----------
    values : sequence of complex
        The numbers.

    Returns
    -------
    list of [float, float]
    """
    return [[float(np.real(v)), float(np.imag(v))] for v in values]


def emit_json(obj: dict) -> None:
    """Print one JSON object on stdout.

    Parameters
    ----------
    obj : dict
        JSON-serialisable (NaN allowed).
    """
    json.dump(obj, sys.stdout, indent=2, allow_nan=True)
    sys.stdout.write("\n")


def progress(msg: str, *, quiet: bool = False) -> None:
    """Progress messages go to stderr, so ``--json`` output stays clean.

    Parameters
    ----------
    msg : str
        The message.
    quiet : bool
        Print nothing.
    """
    if not quiet:
        print(msg, file=sys.stderr, flush=True)


# ---------------------------------------------------------------------------- demo
def _demo_setup(p: argparse.ArgumentParser) -> None:
    p.add_argument("--mu", type=float, default=1.0, help="Van der Pol parameter μ (default 1)")
    p.add_argument("--segments", type=int, default=20, help="shooting segments (default 20)")
    p.add_argument("--json", action="store_true", help="print one JSON object")


def _demo_run(args: argparse.Namespace) -> int:
    """Periodic orbit and Floquet multipliers of Van der Pol (generic engine demo)."""
    import casadi as ca

    from .orbits import find_periodic_orbit
    from .stability import floquet, liouville_check
    from .system import PeriodicSystem

    x = ca.SX.sym("x", 2)
    mu = ca.SX.sym("mu")
    system = PeriodicSystem(x=x, ode=ca.vertcat(x[1], mu * (1 - x[0] ** 2) * x[1] - x[0]),
                            p=mu, p_values=[args.mu], state_names=["x", "v"], name="vdp")
    orb = find_periodic_orbit(system, [2.0, 0.0], period=2 * np.pi, segments=args.segments)
    if not orb.converged:
        print(f"orni demo: {orb.message}", file=sys.stderr)
        return 1
    fl = floquet(orb)
    lv = liouville_check(orb)
    if args.json:
        emit_json({"system": "van der pol", "mu": args.mu, "converged": orb.converged,
                   "iterations": orb.iterations, "residuals": orb.residuals,
                   "period": orb.period, "x0": orb.x0.tolist(),
                   "multipliers": complex_list(fl.multipliers),
                   "trivial_multiplier_error": fl.trivial_error,
                   "liouville_error": lv.error})
        return 0
    print(f"Van der Pol, mu = {args.mu}: periodic orbit by {args.segments}-segment shooting")
    print(f"  Newton iterations {orb.iterations}, residuals "
          + ", ".join(f"{r:.2e}" for r in orb.residuals))
    print(f"  period T = {orb.period:.15g}, x0 = {orb.x0}")
    print(fl.table())
    print(f"  trivial multiplier error {fl.trivial_error:.2e}, Liouville error {lv.error:.2e}")
    return 0


register("demo", _demo_setup, _demo_run)


#: Entry-point group of the application's sub-commands: each entry point is named after its
#: command and refers to a :class:`Command` (``trim = "orni_casadi.ornithopter.cli:TRIM"``).
ENTRY_POINT_GROUP = "orni.commands"


def _load_entry_points() -> None:
    # Commands come from the installed packages' entry points, so an application (this
    # package's ornithopter, or another distribution) adds commands without cli.py knowing
    # its modules. An error inside a command's module propagates; only an entry point whose
    # module is gone (stale metadata of an editable install) is skipped.
    from importlib.metadata import entry_points

    for ep in entry_points(group=ENTRY_POINT_GROUP):
        if ep.name in _COMMANDS:
            continue
        try:
            command = ep.load()
        except ModuleNotFoundError as exc:
            if exc.name and ep.module.startswith(exc.name):
                continue
            raise
        if not isinstance(command, Command):
            raise TypeError(f"entry point {ep.name} = {ep.value!r} in {ENTRY_POINT_GROUP!r}: "
                            f"expected an orni_casadi.cli.Command, got "
                            f"{type(command).__name__}")
        _COMMANDS[ep.name] = (command.setup, command.run)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every registered sub-command.

    Returns
    -------
    argparse.ArgumentParser
        With the built-in ``demo`` and the commands of the ``orni.commands`` entry points.
    """
    # Figures are written to files here: never open a window, whatever the user's default
    # backend (the library itself leaves the backend alone).
    os.environ.setdefault("MPLBACKEND", "Agg")
    _load_entry_points()
    parser = argparse.ArgumentParser(
        prog="orni", description="Trim, Floquet stability and periodic control with CasADi.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, (setup, _run) in _COMMANDS.items():
        doc = (_run.__doc__ or "").strip().splitlines()
        sp = sub.add_parser(name, help=doc[0] if doc else None)
        setup(sp)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``orni`` console script.

    Parameters
    ----------
    argv : sequence of str, optional
        Command-line arguments without the program name (default: ``sys.argv[1:]``).

    Returns
    -------
    int
        The exit code: 0 success, 1 a failed computation, 2 bad input or an error.
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return _COMMANDS[args.command][1](args)
    except OrniError as exc:
        print(f"orni {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # the reader of stdout went away (e.g. `| head`): stop quietly
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 1
    except OSError as exc:  # an output folder that cannot be written, a missing compiler, …
        print(f"orni {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except RuntimeError as exc:  # raised by CasADi (a JIT compilation, a solver plugin)
        print(f"orni {args.command}: error: {str(exc).strip().splitlines()[-1]}",
              file=sys.stderr)
        return 2


if __name__ == "__main__":
    # Run through the package module so that application commands register on the same
    # registry (``python -m orni_casadi`` is the equivalent).
    from orni_casadi.cli import main as _main

    sys.exit(_main())
