"""``orni export-c``: C code of the dynamics, segment map, trim orbit and periodic
controller.
"""

from __future__ import annotations

import argparse

from ...cli import Command, progress
from .common import design_from_args, emit, problem_arguments, result_record, trim_arguments
from .flags import check_flags

__all__ = ["EXPORT_C"]


def _export_setup(p: argparse.ArgumentParser) -> None:
    problem_arguments(p)
    trim_arguments(p)
    p.add_argument("--out", required=True, help="folder for the C sources (a new folder or an "
                   "earlier export, whose sources and build products are replaced)")
    p.add_argument("--build", action="store_true", help="also run make (needs a C compiler)")


def _export_run(args: argparse.Namespace) -> int:
    """Write C code of the dynamics, segment map, trim orbit and periodic controller."""
    from ...export import build_export, export_c
    from ...io import check_output_folder

    check_flags(args, ["segments"])
    # export_c replaces its own earlier export (keeping the user's files beside it)
    check_output_folder(args.out, owned=("*",))
    design = design_from_args(args, "export-c")
    if design is None:
        return 1
    tr, spec, model = design.trim, design.spec, design.trim.model
    progress(f"[orni] generating C into {args.out}/", quiet=args.quiet)
    res = export_c(tr.orbit, args.out, inputs=list(spec.inputs), gains=design.lqr.K,
                   u_lower=spec.lower, u_upper=spec.upper, perturbation=spec.perturbation,
                   periods=spec.periods, name="ornithopter",
                   input_units=[model.problem.quantities[n].si_unit for n in spec.inputs])
    out = {"out_dir": str(res.out_dir), "files": [str(f) for f in res.files],
           "structure": res.structure, "functions": list(res.functions)}
    if args.build:
        progress("[orni] building with make (the dynamics are large: tens of seconds)",
                 quiet=args.quiet)
        out["library"] = str(build_export(res.out_dir))
    emit(args, result_record(args, "export-c", out, model.problem) if args.json else out)
    return 0


EXPORT_C = Command(_export_setup, _export_run)
