"""The ``orni`` command line: sub-commands for the main tasks, ``--json`` for scripts."""

from __future__ import annotations

import argparse
import os
import signal
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from .errors import OrniError

__all__ = ["ENTRY_POINT_GROUP", "Command", "add_output_folder", "build_parser", "main",
           "register"]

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
    """Print one strict JSON object on stdout (a missing or non-finite number is ``null``).

    Parameters
    ----------
    obj : dict
        Anything :func:`orni_casadi.io.to_json_value` converts (NaN and ±inf become null).
    """
    from .io import dumps_strict

    sys.stdout.write(dumps_strict(obj) + "\n")


def progress(msg: str, *, quiet: bool = False) -> None:
    """Progress messages go to stderr, so ``--json`` output stays clean.

    Parameters
    ----------
    msg : str
        The message.
    quiet : bool
        Print nothing.

    Raises
    ------
    orni_casadi.interrupt.Interrupted
        A signal was recorded since the command started (a progress line is a check point).
    """
    from .interrupt import raise_if_interrupted

    raise_if_interrupted()
    if not quiet:
        print(msg, file=sys.stderr, flush=True)


def add_output_folder(p: argparse.ArgumentParser, *, help: str, default: str | None = None,
                      required: bool = False) -> None:
    """Add ``--out DIR`` and ``--force`` (write into a folder orni did not write).

    Parameters
    ----------
    p : argparse.ArgumentParser
        The command's parser.
    help : str
        Help of ``--out``.
    default : str, optional
        Default folder (None: no folder unless given).
    required : bool
        ``--out`` must be given.
    """
    kw = {"required": True} if required else {"default": default}
    p.add_argument("--out", help=help, **kw)
    p.add_argument("--force", action="store_true",
                   help="write into an output folder that orni did not write, or another "
                        "command's (its other files are kept; only this command's outputs "
                        "are replaced)")


# ---------------------------------------------------------------------------- demo
def _demo_setup(p: argparse.ArgumentParser) -> None:
    p.add_argument("--mu", type=float, default=1.0, help="Van der Pol parameter μ (default 1)")
    p.add_argument("--segments", type=int, default=20, help="shooting segments (default 20)")
    p.add_argument("--json", action="store_true", help="print one JSON object")


def _demo_run(args: argparse.Namespace) -> int:
    """Periodic orbit and Floquet multipliers of Van der Pol (generic engine demo)."""
    import casadi as ca

    from .io import provenance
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
        emit_json({"schema_version": 1, "system": "van der pol", "mu": args.mu,
                   "converged": orb.converged,
                   "iterations": orb.iterations, "residuals": orb.residuals,
                   "period": orb.period, "x0": orb.x0.tolist(),
                   "multipliers": complex_list(fl.multipliers),
                   "trivial_multiplier_error": fl.trivial_error,
                   "liouville_error": lv.error,
                   "provenance": provenance(command="orni demo", settings={
                       "mu": args.mu, "segments": args.segments})})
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
#: command and refers to a :class:`Command`
#: (``trim = "orni_casadi.ornithopter.commands.trim:TRIM"``).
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


def _version() -> str:
    """``orni-casadi X (CasADi Y, Python Z)``, from the installed metadata."""
    import platform
    from importlib.metadata import PackageNotFoundError, version

    from . import __version__

    try:
        casadi = version("casadi")
    except PackageNotFoundError:  # pragma: no cover - casadi is a dependency
        casadi = "not installed"
    return f"orni-casadi {__version__} (CasADi {casadi}, Python {platform.python_version()})"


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
        prog="orni", description="Trim, Floquet stability and periodic control with CasADi.",
        epilog="Exit codes: 0 success, 1 a failed computation, 2 bad input or an error, "
               "3 a trim outside the validity envelope (INVALID), 4 a simulated motion that "
               "diverged or departed from upright flight, 130 interrupted (Ctrl-C), 143 "
               "terminated (SIGTERM).")
    parser.add_argument("--version", action="version", version=_version())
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
        The exit code: 0 success, 1 a failed computation, 2 bad input or an error, 3 a
        result outside the validity envelope, 4 a simulated motion that diverged or departed
        from upright flight (``orni simulate``; ``orni lqr`` when a closed-loop test does),
        130 interrupted (Ctrl-C, SIGINT), 143 terminated (SIGTERM).
    """
    from . import interrupt

    with interrupt.handling():
        try:
            parser = build_parser()
            args = parser.parse_args(argv)
        except KeyboardInterrupt:
            print("orni: interrupted", file=sys.stderr)
            return interrupt.exit_code(interrupt.received() or signal.SIGINT)
        try:
            code = _run_command(args)
        except KeyboardInterrupt:
            code = None
        signum = interrupt.received()
        if code is None:
            # One line, no traceback; outputs stay as they were. A signal a library
            # swallowed counts too: commit_folder refused to commit after it.
            signum = signum or signal.SIGINT  # a KeyboardInterrupt raised by hand
            print(f"orni {args.command}: interrupted by {interrupt.signal_name(signum)} "
                  "(outputs of this run discarded)", file=sys.stderr)
            return interrupt.exit_code(signum)
        if signum is not None:  # arrived after the last check point: the work was done
            print(f"orni {args.command}: interrupted by {interrupt.signal_name(signum)} at "
                  "the end of the run (its outputs, if any, were complete and written "
                  "before)", file=sys.stderr)
            return interrupt.exit_code(signum)
        return code


def _run_command(args: argparse.Namespace) -> int:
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
