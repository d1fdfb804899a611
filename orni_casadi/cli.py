"""The ``orni`` command line: sub-commands for the main tasks, ``--json`` for scripts."""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable, Sequence

import numpy as np

from .errors import OrniError

__all__ = ["main", "register"]

_COMMANDS: dict[str, tuple[Callable[[argparse.ArgumentParser], None],
                           Callable[[argparse.Namespace], int]]] = {}


def register(name: str, setup: Callable[[argparse.ArgumentParser], None],
             run: Callable[[argparse.Namespace], int]) -> None:
    """Add a sub-command: ``setup`` adds its arguments, ``run`` executes it (returns exit code)."""
    _COMMANDS[name] = (setup, run)


def complex_list(values: Sequence[complex]) -> list[list[float]]:
    """Complex numbers as JSON-friendly [re, im] pairs."""
    return [[float(np.real(v)), float(np.imag(v))] for v in values]


def emit_json(obj: dict) -> None:
    """Print one strict JSON object on stdout (a missing or non-finite number is ``null``)."""
    from .io import dumps_strict

    sys.stdout.write(dumps_strict(obj) + "\n")


def progress(msg: str, *, quiet: bool = False) -> None:
    """Progress messages go to stderr, so ``--json`` output stays clean."""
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


def _load_plugins() -> None:
    # Application sub-commands register themselves on import; missing ones are skipped only if
    # their module is absent, never on an error inside it.
    import importlib
    import importlib.util

    for mod in ("orni_casadi.ornithopter.cli", "orni_casadi.ornithopter.cli_optimize"):
        if importlib.util.find_spec(mod) is not None:
            importlib.import_module(mod)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every registered sub-command."""
    _load_plugins()
    parser = argparse.ArgumentParser(
        prog="orni", description="Trim, Floquet stability and periodic control with CasADi.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, (setup, _run) in _COMMANDS.items():
        doc = (_run.__doc__ or "").strip().splitlines()
        sp = sub.add_parser(name, help=doc[0] if doc else None)
        setup(sp)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``orni`` console script."""
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
    except KeyboardInterrupt:
        print("orni: interrupted", file=sys.stderr)
        return 130
    try:
        return _COMMANDS[args.command][1](args)
    except KeyboardInterrupt:  # Ctrl-C: one line, no traceback; outputs stay as they were
        print(f"orni {args.command}: interrupted (outputs of this run discarded)",
              file=sys.stderr)
        return 130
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
