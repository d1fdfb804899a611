"""What the ornithopter's commands share: the problem argument, the model and trim from the
flags, ``--set`` values, the result record with its provenance, and the output of a run.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager

from ...cli import complex_list, emit_json, progress
from ...errors import InputError
from .flags import non_finite

__all__ = [
    "DEPARTED_EXIT",
    "design_from_args",
    "emit",
    "finite_or_none",
    "headline_problem",
    "model_from_args",
    "non_finite_message",
    "problem_arguments",
    "problem_unit",
    "report_invalid",
    "result_record",
    "run_settings",
    "set_values",
    "shown_values",
    "solver_interrupts",
    "state_display_units",
    "stdout_to_stderr",
    "text_table",
    "to_si",
    "trim_arguments",
    "trim_from_args",
    "trim_json",
]

#: Exit code of a command whose simulated motion diverged or departed from upright flight
#: (``orni simulate``, and ``orni lqr`` when a closed-loop test does): not a success, not
#: an error of the input, not an invalid trim (3).
DEPARTED_EXIT = 4


def problem_arguments(p: argparse.ArgumentParser) -> None:
    """Add the problem-file argument and ``--json``/``--quiet`` to a command.

    Parameters
    ----------
    p : argparse.ArgumentParser
        The command's parser.
    """

    p.add_argument("problem", help="problem file (TOML), e.g. problems/dietl_garcia_2008.toml")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument("--quiet", action="store_true", help="no progress messages on stderr")


def trim_arguments(p: argparse.ArgumentParser) -> None:
    """Add the trim's shooting flags (``--segments``, ``--compiled``) to a command.

    Parameters
    ----------
    p : argparse.ArgumentParser
        The command's parser.
    """

    p.add_argument("--segments", type=int, default=None,
                   help="shooting segments (default: the problem's [numerics])")
    p.add_argument("--compiled", action="store_true",
                   help="JIT-compile the segment maps (needs a C compiler; slower first call)")


def model_from_args(args: argparse.Namespace, problem=None):
    """The model of the flags' problem file (``--set`` values checked first).

    Parameters
    ----------
    args : argparse.Namespace
        The parsed flags.
    problem : Problem, optional
        The problem, when already read (default: read ``args.problem``).
    """

    from ..model.params import load_problem
    from ..model.vehicle import Ornithopter

    t = time.perf_counter()
    problem = load_problem(args.problem) if problem is None else problem
    set_values(problem, getattr(args, "set", None))  # refuse bad overrides before the build
    model = Ornithopter(problem)
    progress(f"[orni] model '{problem.name}' built ({len(model.param_names)} parameters, "
             f"{model.quadrature_points} strips/wing) in {time.perf_counter() - t:.1f} s",
             quiet=args.quiet)
    return model


def set_values(problem, specs) -> dict[str, float]:
    """``--set NAME=VALUE`` flags (problem-file units) as SI values by parameter name.

    Parameters
    ----------
    problem : Problem
        The problem the names refer to.
    specs : sequence of str or None
        The ``NAME=VALUE`` texts.
    """
    from .flags import check_flag
    values: dict[str, float] = {}
    for spec in specs or ():
        name, sep, text = str(spec).partition("=")
        name = name.strip()
        if not sep or not name:
            raise InputError(f"--set: expected NAME=VALUE (e.g. delta_e=6), got {spec!r}")
        try:
            value = float(text)
        except ValueError as exc:
            raise InputError(f"--set {name}: expected a number, got {text.strip()!r}") from exc
        check_flag(value, f"--set {name}")
        factor, _unit = to_si(problem, name, flag="--set")
        if name in values:
            raise InputError(f"--set: {name} is given twice")
        values[name] = value * factor
    problem.check_values(values, what="--set")
    return values


def trim_from_args(model, args: argparse.Namespace):
    """The trim of ``model`` with the flags' method, grid and ``--set`` values.

    Parameters
    ----------
    model : Ornithopter
        The model.
    args : argparse.Namespace
        The parsed flags.
    """

    from ...discretization import Collocation
    from ..flight.trim import shooting_from_numerics, trim_at

    t = time.perf_counter()
    method = getattr(args, "method", "shooting")
    progress(f"[orni] trim: {method} from the averaged equilibrium "
             "(the first call builds the sensitivities)", quiet=args.quiet)

    def cb(it: int, r: float) -> None:
        progress(f"[orni]   Newton iteration {it}: |r| = {r:.3e}", quiet=args.quiet)

    if method == "collocation":
        if args.segments is not None or args.compiled:
            raise InputError("--segments/--compiled: shooting settings, not used by "
                             "method='collocation'")
        disc = Collocation()
    else:
        disc = shooting_from_numerics(model)
        if args.segments is not None:
            disc = disc.with_(segments=args.segments)
        if args.compiled:
            disc = disc.with_(compiled=True)
    values = set_values(model.problem, getattr(args, "set", None))
    search = getattr(args, "target_search", "newton")
    if values:
        how = ("Newton at the new values" if search == "newton"
               else "the problem's trim continued to them")
        progress(f"[orni] parameters set: {shown_values(model.problem, values)} ({how})",
                 quiet=args.quiet)
    tr = trim_at(model, target_search=search, discretization=disc, callback=cb, **values)
    progress(f"[orni] trim {'converged' if tr.converged else 'FAILED'} in "
             f"{tr.orbit.iterations} iterations, {time.perf_counter() - t:.1f} s",
             quiet=args.quiet)
    return tr


def shown_values(problem, values: dict[str, float]) -> str:
    """``--set`` values in the problem file's units (degrees in, degrees out).

    Parameters
    ----------
    problem : Problem
        The problem the names refer to.
    values : dict
        SI values by parameter name.
    """
    parts = []
    for k, v in values.items():
        factor, unit = to_si(problem, k, flag="--set")
        parts.append(f"{k} = {v / factor:.6g}" + (f" {unit}" if unit and unit != "1" else ""))
    return ", ".join(parts)


def report_invalid(tr, args: argparse.Namespace, command: str) -> bool:
    """Print ``INVALID: <reasons>`` for a trim outside the validity envelope; True if the
    command must then exit 3 (without ``--allow-invalid``).

    Parameters
    ----------
    tr : Trim
        The trim.
    args : argparse.Namespace
        The parsed flags.
    command : str
        The command's name in the message.
    """
    if not tr.converged or tr.valid:
        return False
    reasons = "; ".join(tr.validity_reasons) or "outside the validity envelope"
    print(f"orni {command}: INVALID: {reasons}", file=sys.stderr)
    return not getattr(args, "allow_invalid", False)


def run_settings(args: argparse.Namespace, problem=None) -> dict:
    """The numerical settings of a run: the flags and the problem's ``[numerics]``.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed flags.
    problem : Problem, optional
        The problem whose ``[numerics]`` are recorded.
    """
    from dataclasses import asdict

    flags = {k: v for k, v in vars(args).items()
             if k not in ("problem", "json", "quiet", "out") and not callable(v)}
    out = {"flags": flags}
    if problem is not None:
        out["numerics"] = asdict(problem.numerics)
    return out


def result_record(args: argparse.Namespace, command: str, res: dict, problem=None) -> dict:
    """``res`` with the schema version and the provenance block (strict JSON on output).

    Parameters
    ----------
    args : argparse.Namespace
        The parsed flags.
    command : str
        The command's name.
    res : dict
        The result.
    problem : Problem, optional
        The problem whose ``[numerics]`` are recorded.
    """
    from ...io import with_provenance

    return with_provenance(res, command=f"orni {command}", problem=args.problem,
                           settings=run_settings(args, problem))


def non_finite_message(values: dict) -> str | None:
    """No command reports success with a NaN or an infinity in its headline result.

    Parameters
    ----------
    values : dict
        Headline values by name (numbers or arrays).
    """
    bad = non_finite(values)
    if not bad:
        return None
    return (f"non-finite result for {', '.join(bad)}; not reported as a success (check the "
            "problem's values and the flags)")


def emit(args: argparse.Namespace, res: dict) -> None:
    """One JSON object with ``--json``, otherwise ``key: value`` lines.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed flags.
    res : dict
        The result.
    """
    if args.json:
        emit_json(res)
    else:
        for k, v in res.items():
            print(f"{k}: {v}")


def design_from_args(args: argparse.Namespace, command: str):
    """Model, trim and periodic LQR design for the control commands (None if the trim fails).

    Parameters
    ----------
    args : argparse.Namespace
        The parsed flags.
    command : str
        The command's name in the message.
    """
    from ..flight.feedback import design_lqr

    model = model_from_args(args)
    tr = trim_from_args(model, args)
    if not tr.converged:
        print(f"orni {command}: trim failed: {tr.orbit.message}", file=sys.stderr)
        return None
    progress("[orni] periodic linearisation and periodic Riccati equation", quiet=args.quiet)
    return design_lqr(tr)


def trim_json(tr, method: str) -> dict:
    """The trim as the JSON object of ``orni trim --json`` (SI values: radians, except the
    fields named ``_deg``).

    Parameters
    ----------
    tr : Trim
        The trim.
    method : str
        The periodic-orbit solver's name.
    """

    orb = tr.orbit
    out = {"converged": orb.converged, "method": method, "message": orb.message,
           "iterations": orb.iterations, "residuals": orb.residuals, "period": orb.period,
           "state_names": list(tr.model.system.state_names),
           "state_units": list(tr.model.system.state_units),
           "x0": orb.x0.tolist(), "guess": tr.guess.tolist(), "guess_method": tr.guess_method,
           "multipliers": complex_list(tr.floquet.multipliers) if tr.floquet else None,
           "mean_flight_path_angle_deg": tr.mean_flight_path_angle_deg,
           "mean_speed": tr.mean_airspeed, "mean_U": tr.mean_U, "climb_rate": tr.climb_rate,
           "mean_power": tr.mean_power, "mean_positive_power": tr.mean_positive_power,
           "valid": tr.valid, "validity_reasons": list(tr.validity_reasons),
           "envelope": tr.envelope.as_dict() if tr.envelope is not None else None}
    return out


def headline_problem(tr) -> str | None:
    """A message naming the non-finite headline values of a converged trim, or None.

    Parameters
    ----------
    tr : Trim
        The converged trim.
    """

    orb = tr.orbit
    return non_finite_message({"period": orb.period, "x0": orb.x0,
                                "multipliers": tr.floquet.multipliers,
                                "mean airspeed": tr.mean_airspeed,
                                "mean flight-path angle": tr.mean_flight_path_angle_deg})


def problem_unit(problem, name: str) -> tuple[str, float]:
    """The problem file's unit of a parameter and its factor to SI.

    Parameters
    ----------
    problem : Problem
        The problem.
    name : str
        A parameter's name.
    """
    from ..model.units import file_unit

    unit, factor = file_unit(problem, name)
    return unit or "1", factor


def finite_or_none(v: float) -> float | None:
    """``v`` as a float, or None when it is not finite (JSON has no NaN).

    Parameters
    ----------
    v : float
        The value.
    """

    return float(v) if math.isfinite(v) else None


@contextmanager
def stdout_to_stderr(enabled: bool) -> Iterator[None]:
    """Send what the C solver prints (its iteration log) to stderr: stdout stays JSON.

    Parameters
    ----------
    enabled : bool
        Redirect (False: leave stdout alone, e.g. with ``--quiet``).
    """
    if not enabled:
        yield
        return
    sys.stdout.flush()
    try:
        fd_out = sys.stdout.fileno()
        fd_err = sys.stderr.fileno()
    except (AttributeError, OSError, ValueError):  # not real files (captured): leave them
        yield
        return
    saved = os.dup(fd_out)
    try:
        os.dup2(fd_err, fd_out)
        yield
    finally:
        try:
            import ctypes

            ctypes.CDLL(None).fflush(None)  # the C library's buffer, before switching back
        except (OSError, AttributeError):
            pass
        os.dup2(saved, fd_out)
        os.close(saved)


@contextmanager
def solver_interrupts() -> Iterator[None]:
    """Ctrl-C during IPOPT stays an interrupt (exit 130, outputs untouched).

    CasADi turns the KeyboardInterrupt raised inside the solver into a solver failure
    ("NonIpopt_Exception_Thrown"); a handler that notes the signal lets it be raised again
    when the solver returns, instead of being reported as a failed optimisation. The
    signal is the one :mod:`orni_casadi.interrupt` recorded (``orni`` installs its handler
    for every command).
    """
    from ...interrupt import raise_if_interrupted

    try:
        yield
    except Exception:
        raise_if_interrupted()
        raise
    raise_if_interrupted()


def to_si(problem, name: str, flag: str = "--grid") -> tuple[float, str]:
    """The factor from the problem file's unit of ``name`` to SI, and that unit.

    Parameters
    ----------
    problem : Problem
        The problem (its ``quantities`` give the units as written).
    name : str
        A parameter of the problem.
    flag : str
        The flag, for the error message.

    Returns
    -------
    factor : float
        ``value_si = value * factor``.
    unit : str
        The unit as written in the file.
    """
    from ..model.units import file_unit

    names = problem.param_names()
    if name not in names:
        raise InputError(f"{flag} {name}: not a parameter of {problem.path}; parameters are "
                         f"{names}")
    unit, factor = file_unit(problem, name)
    return factor, unit


def text_table(head: list[str], rows: list[list[str]], indent: str = "  ") -> str:
    """A plain-text table: the first column left-aligned, the others right-aligned.

    Parameters
    ----------
    head : list of str
        Column titles.
    rows : list of list of str
        The cells, already formatted.
    indent : str
        Put before every line.

    Returns
    -------
    str
    """
    widths = [max(len(r[j]) for r in [head, *rows]) for j in range(len(head))]

    def line(cells: list[str]) -> str:
        return indent + "  ".join(c.ljust(w) if j == 0 else c.rjust(w)
                                  for j, (c, w) in enumerate(zip(cells, widths, strict=True)))

    rule = indent + "-" * (sum(widths) + 2 * (len(widths) - 1))
    return "\n".join([line(head), rule, *(line(r) for r in rows)])


def labelled_state(problem, system, values) -> str:
    """``"U = 6.71 m/s, W = …, Theta = 3.1 deg"``: an SI state vector in the units
    :func:`state_display_units` shows (None, as a failed C run writes it, shown as ``?``)."""
    shown = state_display_units(problem, system.state_units)
    return ", ".join(f"{name} = {'?' if v is None else format(v / f, '.6g')} {u}"
                     for name, v, (u, f) in zip(system.state_names, values, shown,
                                                strict=True))


def state_display_units(problem, si_units) -> list[tuple[str, float]]:
    """The unit each state is shown in, and its factor to SI (degrees in, degrees out).

    The units the problem file writes the perturbation of ``[control]`` in, when it has one;
    otherwise degrees for angles and degrees per second for rates (as ``orni trim`` prints).

    Parameters
    ----------
    problem : Problem
        The problem.
    si_units : sequence of str
        The states' SI units (``system.state_units``).

    Returns
    -------
    list of (unit, factor)
        ``value_shown = value_si / factor``.
    """
    from ..model.units import unit_factor

    control = getattr(problem, "control", None)
    written = tuple(getattr(control, "perturbation_units", ()) or ())
    out = []
    for j, si in enumerate(si_units):
        unit = written[j] if len(written) == len(si_units) else {
            "rad": "deg", "rad/s": "deg/s"}.get(si, si)
        try:
            out.append((unit, float(unit_factor(unit))))
        except KeyError:  # a unit the table does not know: show SI
            out.append((si, 1.0))
    return out
