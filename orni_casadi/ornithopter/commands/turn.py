"""``orni turn``: a turning trim of the six-degree-of-freedom ornithopter and its lateral modes.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from ...cli import Command, complex_list, emit_json, progress
from .common import model_from_args, problem_arguments, result_record
from .flags import check_flags

__all__ = ["TURN"]


def _turn_setup(p: argparse.ArgumentParser) -> None:
    problem_arguments(p)
    p.add_argument("--rate", type=float, required=True, metavar="DEG_PER_S",
                   help="mean heading rate [deg/s], positive to the right")
    p.add_argument("--coordinate", choices=["side_force", "sideslip"], default=None,
                   help="a coordinated turn: the wings' differential twist holds the mean side "
                        "force (the ball centred) or the mean sideslip at zero; default the "
                        "rudder alone (yaw-roll coupling through the dihedral)")
    p.add_argument("--lqr", action="store_true",
                   help="also a periodic LQR on the turn with the problem's [control] inputs, "
                        "the rudder and the differential twist (closed-loop multipliers)")
    p.add_argument("--allow-invalid", action="store_true",
                   help="exit 0 for a turn outside the validity envelope (still reported, "
                        "valid: false in the JSON)")


def _turn_run(args: argparse.Namespace) -> int:
    """Turning trim (rudder for a heading rate) and lateral Floquet multipliers."""
    check_flags(args, ["rate"])
    from ..flight.trim import trim
    from ..flight.turn import lateral_stability, symmetric_trim, turn
    from ..model.vehicle6 import STATE_NAMES6, Ornithopter6

    model4 = model_from_args(args)
    tr = trim(model4)
    if not tr.converged:
        print(f"orni turn: the longitudinal trim did not converge: {tr.orbit.message}",
              file=sys.stderr)
        return 1
    t = time.perf_counter()
    model = Ornithopter6(model4.problem)
    sym = symmetric_trim(model, tr)
    if not sym.converged:
        print(f"orni turn: the symmetric six-degree-of-freedom orbit did not converge: "
              f"{sym.message}", file=sys.stderr)
        return 1
    progress(f"[orni] symmetric orbit of the six-degree-of-freedom model in "
             f"{time.perf_counter() - t:.1f} s; trimming the turn", quiet=args.quiet)
    stab = lateral_stability(model, sym)
    tu = turn(model, np.radians(args.rate), start=sym, coordinate=args.coordinate)
    progress(f"[orni] turn {'converged' if tu.converged else 'FAILED'} after "
             f"{tu.iterations} control steps, {time.perf_counter() - t:.1f} s", quiet=args.quiet)
    design = None
    if args.lqr and tu.converged:
        from ..flight.lateral_control import design_lateral_lqr

        design = design_lateral_lqr(model, tu.orbit)
    deg = np.degrees
    if args.json:
        res = {
            "converged": tu.converged, "message": tu.message,
            "target_turn_rate_deg_s": args.rate,
            "mean_speed": tu.mean_speed, "mean_bank_deg": deg(tu.mean_bank),
            "mean_turn_rate_deg_s": deg(tu.mean_turn_rate),
            "mean_sideslip_deg": deg(tu.mean_sideslip), "mean_pitch_deg": deg(tu.mean_pitch),
            "side_load_factor": tu.side_load_factor,
            "heading_advance_deg": deg(tu.heading_advance),
            "delta_r_deg": deg(tu.delta_r), "coordinate": tu.coordinate,
            "differential_twist_deg": deg(tu.roll_control), "control_steps": tu.iterations,
            "period": tu.orbit.period, "state_names": list(STATE_NAMES6),
            "x0": list(tu.orbit.x0),
            "multipliers": complex_list(tu.lateral_multipliers),
            "all_multipliers": complex_list(tu.multipliers),
            "turn_relation_error": tu.turn_relation_error(),
            "turn_relation_error_with_side_force": tu.turn_relation_error(side_force=True),
            "symmetric_lateral_modes": [
                {"name": m.name, "multiplier": [m.multiplier.real, m.multiplier.imag],
                 "exponent": [m.exponent.real, m.exponent.imag]} for m in stab.modes],
            "frozen_airplane_modes": [
                {"name": m.name, "eigenvalue": [m.exponent.real, m.exponent.imag]}
                for m in stab.frozen],
            "valid": tu.valid, "validity_reasons": list(tu.validity_reasons),
        }
        if design is not None:
            res["lqr"] = {
                "inputs": list(design.inputs),
                "open_loop_multipliers": complex_list(design.open_loop_multipliers),
                "closed_loop_multipliers": complex_list(design.closed_loop_multipliers),
                "closed_loop_spectral_radius": float(np.max(np.abs(
                    design.closed_loop_multipliers)))}
        emit_json(result_record(args, "turn", res, model.problem))
    else:
        print(f"turn of {model.problem.name}: {tu.message}")
        print(f"  rudder delta_r {deg(tu.delta_r):+.4f} deg" + (
            f", differential twist {deg(tu.roll_control):+.4f} deg (zero mean "
            f"{tu.coordinate.replace('_', ' ')})" if tu.coordinate else ""))
        print(f"  mean speed {tu.mean_speed:.4g} m/s, bank {deg(tu.mean_bank):+.4g} deg, "
              f"turn rate {deg(tu.mean_turn_rate):+.5g} deg/s, sideslip "
              f"{deg(tu.mean_sideslip):+.3g} deg, side load factor {tu.side_load_factor:+.3g}")
        print(f"  tan(bank) against V psi_dot / g: {100 * tu.turn_relation_error():.2f} % "
              f"({100 * tu.turn_relation_error(side_force=True):.2f} % with the side force)")
        print("  lateral multipliers of the turn: " + ", ".join(
            f"{m.real:.5g}{m.imag:+.5g}i" for m in tu.lateral_multipliers))
        print("  valid: " + ("yes" if tu.valid else "NO: " + "; ".join(tu.validity_reasons)))
        if design is not None:
            print(f"  periodic LQR ({', '.join(design.inputs)}): spectral radius "
                  f"{np.max(np.abs(design.open_loop_multipliers)):.4g} open loop, "
                  f"{np.max(np.abs(design.closed_loop_multipliers)):.4g} closed loop")
        print("\nlateral modes of the symmetric trim (V, P, R, Phi block):")
        print(stab.table())
    if not tu.converged:
        return 1
    return 3 if (not tu.valid and not args.allow_invalid) else 0


TURN = Command(_turn_setup, _turn_run)
