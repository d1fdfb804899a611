"""Ornithopter manoeuvres between trims: a short horizon (the 20-cycle runs are in scripts/)."""

from __future__ import annotations

import dataclasses
import json
import subprocess

import numpy as np
import pytest

from orni_casadi.control.closed_loop import simulate_periodic_feedback
from orni_casadi.control.tvlqr import simulate_tracking
from orni_casadi.export import build_export
from orni_casadi.integrators import compiler_available
from orni_casadi.ornithopter.feedback import design_lqr
from orni_casadi.ornithopter.manoeuvre import (
    export_manoeuvre,
    naive_manoeuvre,
    plan_manoeuvre,
    track_manoeuvre,
)


@pytest.fixture(scope="module")
def short_manoeuvre(model):
    """Four cycles from the default trim to the trim 0.2 Hz faster with δe = 20° (at 25°
    that trim is outside the validity envelope), least energy."""
    f0 = model.p_values[model.param_names.index("frequency")]
    return plan_manoeuvre(model, cycles=4, start={"frequency": f0},
                          target={"frequency": f0 + 0.2, "delta_e": np.radians(9.0)})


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


def test_blended_wing_motion_is_continuous_at_the_cycle_boundaries(short_manoeuvre):
    # C_h blends from cycle to cycle: Eq. (1) at the start of cycle k (phase 0) gives
    # φ = φ0 + C_h,k−1 and at its end φ0 + C_h,k; the last cycle ends at the target's C_h.
    man = short_manoeuvre
    r, fm = man.result, man.flown
    N, K = r.problem.segments, man.cycles
    assert fm.blend == ("C_h",) and fm is not man.model
    i_h, i_0 = man.model.param_names.index("C_h"), man.model.param_names.index("phi0")
    c_h = np.concatenate([[man.start.orbit.p_values[i_h]], r.controls["C_h"]])
    assert c_h[-1] == pytest.approx(man.target.orbit.p_values[i_h], abs=1e-9)
    assert np.ptp(c_h) > np.radians(0.1)                   # the amplitude does change
    phi0 = man.start.orbit.p_values[i_0]
    for k in range(K):
        first, last = k * N, (k + 1) * N - 1
        start = float(fm.wing_angles(r.segment_times[first, 0], r.params[first])[0])
        end = float(fm.wing_angles(r.segment_times[last, 1], r.params[last])[0])
        assert start == pytest.approx(phi0 + c_h[k], abs=1e-12)
        assert end == pytest.approx(phi0 + c_h[k + 1], abs=1e-12)
    jumps = man.kinematics_jumps()
    assert jumps["flap_angle"] < 1e-12 and jumps["flap_rate"] < 1e-9
    assert jumps["tip_twist_angle"] < 1e-12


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


@pytest.mark.skipif(not compiler_available(), reason="no C compiler")
def test_exported_example_flies_the_tracked_manoeuvre(short_manoeuvre, tmp_path):
    """The compiled schedule_example (CasADi-generated dynamics, schedule, TV-LQR, hand-over
    to the target's periodic LQR) against the Python simulation of the same run."""
    man = short_manoeuvre
    N = man.result.problem.segments
    # the gust within the manoeuvre (cycle 1 of 4), so the exported impulse is exercised
    design = design_lqr(man.target, dataclasses.replace(man.model.problem.control,
                                                        gust_period=1))
    tracked = track_manoeuvre(man, design=design, handover_periods=3)
    spec = design.spec
    assert tracked.impulses == ((N, 1, spec.gust_W),)
    # the Python run, written out here from the pieces (TV-LQR run, then periodic LQR)
    def gust(j, x):
        if j == N:
            x[1] += spec.gust_W
        return x

    run = simulate_tracking(tracked.trajectory, tracked.gains,
                            man.result.nodes[0] + np.asarray(spec.perturbation),
                            u_lower=spec.lower, u_upper=spec.upper, disturbance=gust)
    hand = simulate_periodic_feedback(man.target.orbit, design.lin, design.lqr.K,
                                      run.states[-1], periods=3, u_lower=spec.lower,
                                      u_upper=spec.upper)
    np.testing.assert_array_equal(hand.states[-1], tracked.final_state)
    ex = export_manoeuvre(man, tracked, str(tmp_path / "c"))
    assert ex.manifest["schedule"]["scheduled"] == ["frequency", "C_h", "C_h_previous",
                                                    "blend_start"]
    build_export(ex.out_dir)
    out = json.loads(subprocess.run([str(ex.out_dir / "schedule_example")],
                                    capture_output=True, text=True, check=True).stdout)
    assert out["diverged"] == 0
    assert out["schedule_steps"] == 4 * N and out["handover_steps"] == 3 * N
    np.testing.assert_allclose(out["schedule_final_state"], run.states[-1], rtol=0, atol=1e-9)
    np.testing.assert_allclose(out["final_state"], hand.states[-1], rtol=0, atol=1e-9)
    # the feedback matters: the open loop ends far from the target
    assert tracked.closed_error < 0.1 * tracked.open_error


def test_manoeuvre_figure_plots_each_control_in_its_file_unit(short_manoeuvre, problem_path):
    """Panel (c) read back from the Figure: one axis per control, labelled with the unit the
    problem file writes it in, the data np.degrees (angles) or Hz of the SI schedule."""
    import tomllib

    from orni_casadi.ornithopter.design.figures import plot_manoeuvre

    with open(problem_path, "rb") as fh:
        tables = tomllib.load(fh)
    file_unit = {k: v["unit"] for t in tables.values() if isinstance(t, dict)
                 for k, v in t.items() if isinstance(v, dict) and "unit" in v and "value" in v}
    man = short_manoeuvre
    res = man.result
    N = res.problem.segments
    to_unit = {"deg": np.degrees, "Hz": lambda v: v}
    fig = plot_manoeuvre(man)
    by_label = {ax.get_ylabel(): ax for ax in fig.axes}
    assert set(res.controls) == {"frequency", "C_h", "delta_e"}
    for name, si in res.controls.items():
        unit = file_unit[name]
        ax = by_label[f"{name} [{unit}]"]
        (line,) = ax.get_lines()
        y = np.asarray(line.get_ydata())
        ref = to_unit[unit](np.asarray(si))
        if name in man.flown.blend:
            # blended: each cycle starts at the previous cycle's value, the last ends on its own
            assert line.get_label() == f"{name} (blended)"
            assert y[N:-1:N] == pytest.approx(ref[:-1], rel=1e-12)
            assert y[-1] == pytest.approx(ref[-1], rel=1e-12)
        else:
            assert line.get_label() == name
            assert y == pytest.approx(np.append(ref, ref[-1]), rel=1e-12)
    assert "first cycle" not in " ".join(ax.get_ylabel() for ax in fig.axes)
