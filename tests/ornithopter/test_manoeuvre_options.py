"""Ornithopter manoeuvres: options without the blended four-cycle plan of test_manoeuvre.py
(constant controls per cycle, refused inputs and targets, the command line). A file of its
own so that its solves run beside that file's, on another test worker."""

from __future__ import annotations

import json

import numpy as np
import pytest

from orni_casadi.cli import main
from orni_casadi.errors import InputError
from orni_casadi.ornithopter.cli_manoeuvre import parse_assignments
from orni_casadi.ornithopter.manoeuvre import plan_manoeuvre


def test_kinematics_jumps_of_controls_constant_per_cycle(model):
    # Without blends, Eq. (1) at phase 0 is φ = φ0 + C_h and η_tip = C_t cos φ_η0: the jumps
    # are the changes of C_h (and of C_t cos φ_η0) between consecutive cycles, the two trims
    # included, each within the default limit of 1°.
    f0 = model.p_values[model.param_names.index("frequency")]
    man = plan_manoeuvre(model, cycles=4, start={"frequency": f0},
                         target={"frequency": f0 + 0.2, "delta_e": np.radians(9.0)},
                         blend=False, envelope_limits=False)
    assert man.converged and man.flown is model
    names = model.param_names
    N = man.result.problem.segments
    ps = np.vstack([man.start.orbit.p_values, man.result.params[::N],
                    man.target.orbit.p_values])
    i_h, i_0 = names.index("C_h"), names.index("phi0")
    i_t, i_e = names.index("C_t"), names.index("phi_eta0")
    flap = np.abs(np.diff(ps[:, i_h] + ps[:, i_0]))
    tip = np.abs(np.diff(ps[:, i_t] * np.cos(ps[:, i_e])))
    jumps = man.kinematics_jumps()
    assert jumps["flap_angle"] == pytest.approx(flap.max(), abs=1e-12)
    assert jumps["tip_twist_angle"] == pytest.approx(tip.max(), abs=1e-12)
    assert jumps["boundary"] == int(np.argmax(flap))
    assert jumps["flap_angle"] <= np.radians(1.0) + 1e-8


def test_bad_manoeuvre_input(model, problem):
    with pytest.raises(InputError, match="controls"):
        plan_manoeuvre(model, cycles=2, controls=["not_a_parameter"])
    with pytest.raises(InputError, match="objective"):
        plan_manoeuvre(model, cycles=2, objective="fast")
    with pytest.raises(InputError, match="frequency"):
        plan_manoeuvre(model, cycles=2, controls=["C_h"], objective="time")
    with pytest.raises(InputError, match="--from"):
        parse_assignments("frequency", problem, "--from")
    with pytest.raises(InputError, match="unknown"):
        parse_assignments("nope=3", problem, "--to")
    assert parse_assignments("C_h=30", problem, "--to")["C_h"] == pytest.approx(np.radians(30))
    with pytest.raises(InputError, match="state_bounds: unknown"):
        plan_manoeuvre(model, cycles=2, state_bounds={"X": (0.0, 1.0)})
    with pytest.raises(InputError, match="state_bounds: the start trim"):
        plan_manoeuvre(model, cycles=2, state_bounds={"U": (8.0, np.inf)})


def test_cycle_envelopes_of_a_manoeuvre_that_stays_on_the_trim(model):
    """From the trim to itself with the frequency and the elevator as controls the
    least-energy controls are the trim's (without the envelope constraints, which keep margins
    from the limits; with the flapping amplitude free too, a cheaper way through the two
    cycles exists); every cycle's envelope (the NLP's integrator sampling each segment from
    its node) equals the trim's (the orbit's own samples)."""
    man = plan_manoeuvre(model, cycles=2, envelope_limits=False,
                         controls=["frequency", "delta_e"])
    assert man.converged
    ref = man.target.envelope
    for env in man.cycle_envelopes(samples=8):
        for name in ("reduced_frequency", "advance_ratio", "outer_fraction_above",
                     "mean_body_alpha", "mean_pitch", "flapping_amplitude"):
            assert getattr(env, name) == pytest.approx(getattr(ref, name), rel=1e-8,
                                                       abs=1e-10), name
        assert env.tail_alpha == pytest.approx(ref.tail_alpha, rel=1e-8, abs=1e-10)
        assert env.valid == ref.valid


def test_targets_outside_the_envelope_are_refused(model):
    """At 14° elevator the tail stalls (the elevator branch of the default trim leaves the
    validity envelope above 11.4°): the target trim, connected to the start trim on that
    branch, is refused with the envelope's reason. At 7.5 Hz (Newton's trim from its own
    guess) the outer wing strips are stalled for most of the cycle: refused too. (A target
    past a fold of the branch is refused as not connected: tests/continuation/test_homotopy.py.)"""
    with pytest.raises(InputError, match="target: .*validity envelope: .*tail angle of attack"):
        plan_manoeuvre(model, cycles=2, target={"delta_e": np.radians(14.0)})
    with pytest.raises(InputError, match="target: .*validity envelope: .*outer-wing strips"):
        plan_manoeuvre(model, cycles=2, target={"frequency": 7.5}, target_search="newton")
    with pytest.raises(InputError, match="target_search"):
        plan_manoeuvre(model, cycles=2, target_search="guess")


def test_cli_rejects_bad_flags(capsys, problem_path, tmp_path):
    assert main(["manoeuvre", str(problem_path), "--cycles", "0", "--quiet",
                 "--out", str(tmp_path / "m")]) == 2
    assert "--cycles" in capsys.readouterr().err
    assert main(["manoeuvre", str(problem_path), "--cycles", "2", "--to", "nope=1",
                 "--quiet", "--out", str(tmp_path / "m")]) == 2
    assert "nope" in capsys.readouterr().err


def test_cli_json_keys_and_values(capsys, problem_path, tmp_path):
    """``orni manoeuvre --json``: stdout holds one JSON object with the keys scripts read; the
    duration is Σ 1/f_k of its own per-cycle controls, the end on the target trim."""
    out = tmp_path / "m"
    assert main(["manoeuvre", str(problem_path), "--cycles", "2", "--to", "delta_e=8",
                 "--json", "--quiet", "--out", str(out)]) == 0
    rec = json.loads(capsys.readouterr().out)
    for key in ("converged", "status", "iterations", "objective", "controls", "states",
                "terminal_defect", "energy", "naive_energy", "duration", "simulation_defect",
                "cycle_envelope", "kinematics_jumps_deg", "blended_controls", "tracking"):
        assert key in rec, key
    assert rec["converged"] and rec["status"] == "Solve_Succeeded"
    assert rec["duration"] == pytest.approx(sum(1 / f for f in rec["controls"]["frequency"]),
                                            rel=1e-12)
    assert rec["terminal_defect"] < 1e-6 and rec["simulation_defect"] < 1e-6
    assert rec["blended_controls"] == ["C_h"]
    assert all(rec["cycle_envelope"]["valid"])
    assert rec["state_bounds"]["U"] == [1.0, None]
    assert (out / "manoeuvre.json").exists() and (out / "manoeuvre.png").exists()
