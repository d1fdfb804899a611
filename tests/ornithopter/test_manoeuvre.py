"""Ornithopter manoeuvres between trims: a short horizon (the 20-cycle runs are in scripts/)."""

from __future__ import annotations

import numpy as np
import pytest

from orni_casadi.cli import main
from orni_casadi.errors import InputError
from orni_casadi.ornithopter.cli_manoeuvre import parse_assignments
from orni_casadi.ornithopter.manoeuvre import (
    naive_manoeuvre,
    plan_manoeuvre,
    track_manoeuvre,
)


@pytest.fixture(scope="module")
def short_manoeuvre(model):
    """Four cycles from the default trim to the trim 0.2 Hz faster, least energy."""
    f0 = model.p_values[model.param_names.index("frequency")]
    return plan_manoeuvre(model, cycles=4, start={"frequency": f0},
                          target={"frequency": f0 + 0.2})


def test_manoeuvre_ends_on_the_target_orbit(short_manoeuvre):
    man = short_manoeuvre
    assert man.converged and man.result.status == "Solve_Succeeded"
    # the target: the toolbox's own trim at the target frequency, at phase 0
    x_target = man.target.orbit.x0
    assert np.max(np.abs(man.result.nodes[-1] - x_target)) < 1e-6
    assert man.terminal_defect < 1e-6
    np.testing.assert_allclose(man.result.nodes[0], man.start.orbit.x0, atol=1e-12)
    assert man.target.orbit.period == pytest.approx(1.0 / (man.target_values["frequency"]))
    # independent DOP853 simulation, cycle by cycle from the NLP's nodes
    assert man.verification.simulation_defect < 1e-6
    assert man.Z[-1] >= -1e-6                      # no height traded for energy
    lo, hi = np.radians(10), np.radians(45)
    assert np.all(man.result.controls["C_h"] >= lo - 1e-6)
    assert np.all(man.result.controls["C_h"] <= hi + 1e-6)
    assert man.duration == pytest.approx(np.sum(1.0 / man.result.controls["frequency"]))


def test_naive_and_tracked_manoeuvres(short_manoeuvre):
    man = short_manoeuvre
    naive = naive_manoeuvre(man)
    assert np.isfinite(naive.energy) and naive.energy > 0
    assert naive.duration == pytest.approx(4 * man.target.orbit.period)
    tracked = track_manoeuvre(man, handover_periods=10)
    assert tracked.gains.shape == (4 * man.result.problem.segments, 2, 4)
    # the vehicle is unstable: without feedback the perturbation grows, with it it decays
    assert tracked.closed_error < tracked.open_error
    assert tracked.closed_error < 1e-2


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


def test_cli_rejects_bad_flags(capsys, problem_path, tmp_path):
    assert main(["manoeuvre", str(problem_path), "--cycles", "0", "--quiet",
                 "--out", str(tmp_path / "m")]) == 2
    assert "--cycles" in capsys.readouterr().err
    assert main(["manoeuvre", str(problem_path), "--cycles", "2", "--to", "nope=1",
                 "--quiet", "--out", str(tmp_path / "m")]) == 2
    assert "nope" in capsys.readouterr().err
