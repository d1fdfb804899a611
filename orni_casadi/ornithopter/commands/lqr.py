"""``orni lqr``: periodic LQR on the trim orbit and the documented closed-loop tests.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from ...cli import Command, add_output_folder, complex_list, progress
from .common import (
    DEPARTED_EXIT,
    design_from_args,
    emit,
    non_finite_message,
    problem_arguments,
    result_record,
    state_display_units,
    text_table,
    trim_arguments,
)
from .flags import check_flags

__all__ = ["LQR"]


def _lqr_setup(p: argparse.ArgumentParser) -> None:
    problem_arguments(p)
    trim_arguments(p)
    add_output_folder(p, default=None, help="folder for the closed-loop figures")
    p.epilog = (f"Exit codes: 0 the closed loop is stable and its tests converge, 1 a failed "
                f"computation, 2 bad input, {DEPARTED_EXIT} a closed-loop test (perturbation "
                "or gust) diverged or departed from upright flight. The open loop diverging "
                "is the expected finding for an unstable trim (open_loop_diverged: true), "
                "not a failure.")


def _lqr_run(args: argparse.Namespace) -> int:
    """Periodic LQR on the trim orbit, and the documented closed-loop tests."""
    from ...control.closed_loop import GROWTH_LIMIT
    from ...io import check_output_folder, commit_folder
    from ..flight.feedback import assess_run, closed_loop_runs
    from ..flight.figures import plot_closed_loop

    check_flags(args, ["segments"])
    if args.out:
        check_output_folder(args.out, force=args.force, command="orni lqr")
    design = design_from_args(args, "lqr")
    if design is None:
        return 1
    tr = design.trim
    progress("[orni] closed-loop simulations (perturbation, gust)", quiet=args.quiet)
    runs = closed_loop_runs(design)
    spec = design.spec
    names = list(tr.model.system.state_names)
    verdicts = {label: assess_run(sim, names) for label, sim in runs.items()}
    res = {
        "inputs": list(spec.inputs), "open_loop_multipliers":
            complex_list(design.open_loop_multipliers),
        "closed_loop_multipliers": complex_list(design.closed_loop_multipliers),
        "open_loop_spectral_radius": float(np.max(np.abs(design.open_loop_multipliers))),
        "closed_loop_spectral_radius": float(np.max(np.abs(design.closed_loop_multipliers))),
        "gains_shape": list(design.lqr.K.shape), "riccati_residual": design.lqr.riccati_residual,
        "perturbation": list(spec.perturbation), "periods": spec.periods,
        "closed_loop_final_error": runs["closed_loop"].final_error,
        "open_loop_final_error": runs["open_loop"].final_error,
        # Diverged = the error grew past GROWTH_LIMIT times the one the run was given (or
        # hit the simulation's hard limit): what the figure shows, not only the hard stop.
        "open_loop_diverged": verdicts["open_loop"].diverged,
        "gust_final_error": runs["gust"].final_error if "gust" in runs else None,
        "saturated_fraction": runs["closed_loop"].saturated_fraction,
        "open_loop_departed": verdicts["open_loop"].departed,
        "closed_loop_diverged": verdicts["closed_loop"].diverged,
        "closed_loop_departed": verdicts["closed_loop"].departed,
        "gust_diverged": verdicts["gust"].diverged if "gust" in runs else None,
        "gust_departed": verdicts["gust"].departed if "gust" in runs else None,
        "divergence_growth_limit": GROWTH_LIMIT,
        "runs": {label: {"final_error": runs[label].final_error,
                         "reference_error": runs[label].reference_error,
                         "error_growth": v.error_growth, "diverged": v.diverged,
                         "departed": v.departed, "departure_time": v.departure_time,
                         "reasons": list(v.reasons)} for label, v in verdicts.items()},
        "units": {"perturbation": list(tr.model.system.state_units),
                  "final_error": "SI state norm (m/s, rad/s, rad)",
                  "reference_error": "SI state norm", "departure_time": "s",
                  "multipliers": "1 (per period)", "saturated_fraction": "1",
                  "gust_W": "m/s"},
    }
    bad = non_finite_message({k: res[k] for k in ("closed_loop_spectral_radius",
                                                    "open_loop_spectral_radius",
                                                    "riccati_residual")})
    if bad:
        print(f"orni lqr: {bad}", file=sys.stderr)
        return 1
    if args.out:
        with commit_folder(args.out, force=args.force, command="orni lqr") as tmp:
            plot_closed_loop(runs, tr.orbit.period, tmp / "lqr_closed_loop.png")
        res["figure"] = str(Path(args.out) / "lqr_closed_loop.png")
    if args.json:
        emit(args, result_record(args, "lqr", res, tr.model.problem))
    else:
        _print_lqr(design, runs, verdicts, res.get("figure"))
    failed = [label for label in ("closed_loop", "gust")
              if label in verdicts and not verdicts[label].ok]
    for label in failed:
        print(f"orni lqr: {label.replace('_', ' ')} test: " + "; ".join(verdicts[label].reasons),
              file=sys.stderr)
    return DEPARTED_EXIT if failed else 0


def _mu_cells(mu: complex) -> list[str]:
    text = (f"{mu.real:.6g}{mu.imag:+.6g}i" if abs(mu.imag) > 1e-12 * max(abs(mu), 1e-300)
            else f"{mu.real:.6g}")
    return [text, f"{abs(mu):.5g}"]


def _print_lqr(design, runs, verdicts, figure) -> None:
    """The text summary of ``orni lqr``: multipliers, the closed-loop tests, the verdicts."""
    from ...control.closed_loop import GROWTH_LIMIT

    tr, spec = design.trim, design.spec
    system = tr.model.system
    n_seg, m, n = np.shape(design.lqr.K)
    print(f"periodic LQR of {tr.model.problem.name}: inputs {', '.join(spec.inputs)}; gains "
          f"{n_seg} x {m} x {n} (segments x inputs x states); Riccati residual "
          f"{design.lqr.riccati_residual:.2e}")
    ol, cl = design.open_loop_multipliers, design.closed_loop_multipliers
    # The closed loop's multipliers are those of another matrix: a row does not pair an
    # open-loop multiplier with "its" closed-loop one, so each set is ranked on its own.
    rows = [[str(j + 1), *_mu_cells(a), *_mu_cells(b)] for j, (a, b) in enumerate(zip(
        sorted(ol, key=abs, reverse=True), sorted(cl, key=abs, reverse=True), strict=True))]
    print("Floquet multipliers per period, each set ranked by modulus (a row does not pair "
          "them):")
    print(text_table(["rank", "open loop mu", "|mu|", "closed loop mu", "|mu|"], rows))
    rho0, rho1 = float(np.max(np.abs(ol))), float(np.max(np.abs(cl)))
    print(f"  spectral radius: open loop {rho0:.5g} ({'unstable' if rho0 > 1 else 'stable'})"
          f" -> closed loop {rho1:.5g} ({'unstable' if rho1 > 1 else 'stable'})")
    shown = state_display_units(tr.model.problem, system.state_units)
    pert = ", ".join(f"{name} {v / f:+.4g} {u}" for name, v, (u, f) in zip(
        system.state_names, spec.perturbation, shown, strict=True))
    print(f"closed-loop tests, {spec.periods} periods from the trim perturbed by {pert}"
          + (f"; gust: W {spec.gust_W:+.3g} m/s at period {spec.gust_period}"
             if "gust" in runs else ""))
    labels = {"open_loop": "open loop", "closed_loop": "closed loop",
              "gust": "gust (closed loop)"}
    rows = []
    for label, sim in runs.items():
        v = verdicts[label]
        status = ("DEPARTED" if v.departed else "") + (" DIVERGED" if v.diverged else "")
        rows.append([labels.get(label, label), f"{sim.reference_error:.3g}",
                     f"{sim.final_error:.3g}", f"{v.error_growth:.3g}",
                     f"{sim.saturated_fraction:.0%}", status.strip() or "decays"])
    print(text_table(["run", "|e| given", "final |e|", "growth", "saturated", "verdict"], rows))
    print(f"  |e| = ||x - x*||_2 of the SI state ({', '.join(system.state_units)}); a run "
          f"whose error grows more than {GROWTH_LIMIT:g}-fold counts as diverged")
    for label, v in verdicts.items():
        for reason in v.reasons:
            print(f"  {labels.get(label, label)}: {reason}")
    if figure:
        print(f"figure: {figure}")


LQR = Command(_lqr_setup, _lqr_run)
