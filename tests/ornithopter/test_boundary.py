"""The ornithopter's Neimark–Sacker (NS) boundary in (frequency, delta_e):
``continue_boundary`` against one-parameter location with ``continue_trim`` at fixed delta_e,
and ``orni boundary`` (JSON schema, figure, bad input)."""

from __future__ import annotations

import json

import numpy as np
import pytest

import orni_casadi.ornithopter.boundary as boundary_module
from orni_casadi.cli import main
from orni_casadi.errors import InputError
from orni_casadi.ornithopter.analysis import cycle_means, trim
from orni_casadi.ornithopter.boundary import continue_boundary
from orni_casadi.ornithopter.maps import continue_trim

POINT_KEYS = {"values", "converged", "period", "x0", "multipliers", "angle", "spectral_radius",
              "mean_airspeed", "mean_flight_path_angle_deg", "valid"}
DEG = np.pi / 180


@pytest.fixture(scope="module")
def curve(model):
    # From the problem's trim up the frequency branch to its NS point (6.898 Hz), then two
    # steps of the NS curve each way in delta_e.
    return continue_boundary(model, ("frequency", "delta_e"), kind="NS",
                             a_bounds=(4.68, 7.0), b_bounds=(6 * DEG, 11 * DEG), step=0.03,
                             max_steps=2, a_max_steps=20)


def _strict(text: str) -> dict:
    def bad(c):
        raise ValueError(f"non-strict JSON constant {c}")
    return json.loads(text, parse_constant=bad)


@pytest.mark.filterwarnings("ignore::scipy.linalg.LinAlgWarning")
def test_ns_curve_points_are_one_parameter_ns_points_at_fixed_delta_e(model, problem, curve):
    assert curve.kind == "NS" and not curve.failed, curve.message
    assert len(curve) == 5 and curve.start_index == 2
    s = curve.start_index
    # The start is the NS point of the trim branch (6.8977 Hz at the problem's delta_e).
    assert curve.values[s, 0] == pytest.approx(curve.start.value, rel=1e-9)
    assert curve.values[s, 0] == pytest.approx(6.8977, abs=1e-4)
    assert curve.values[s, 1] == pytest.approx(problem.tail.delta_e, rel=1e-14)
    assert np.all(np.diff(curve.values[:, 1]) > 0)  # curve order: increasing delta_e here
    for i in range(len(curve)):
        mods = np.sort(np.abs(curve.multipliers[i]))
        assert np.all(np.abs(mods[1:3] - 1.0) < 1e-7)  # a complex pair on the circle
        means = cycle_means(model, curve.orbits[i])
        assert curve.means["mean_airspeed"][i] == pytest.approx(means["mean_airspeed"])
    # Independent of the augmented system: the NS point of the one-parameter branch in
    # frequency at the point's delta_e, located by continue_trim from a trim just below it.
    for i in (0, 4):
        f_i, b_i = (float(v) for v in curve.values[i])
        start = trim(model, system=model.system_with(frequency=f_i - 0.002, delta_e=b_i),
                     guess=curve.orbits[i].x0)
        assert start.converged
        tb = continue_trim(model, "frequency", start=start, bounds=(f_i - 0.01, f_i + 0.01),
                           step=0.02, ds_max=0.05, both_directions=False, max_steps=4,
                           detect=("NS",))
        points = [b.value for b in tb.bifurcations if b.kind == "NS"]
        assert len(points) == 1, tb
        assert f_i == pytest.approx(points[0], rel=1e-7)


def test_orni_boundary_json_and_figure(monkeypatch, capsys, tmp_path, problem_path, curve):
    # The curve computed once (the fixture) stands in for the computation.
    monkeypatch.setattr(boundary_module, "continue_boundary", lambda *a, **k: curve)
    out = tmp_path / "bd"
    code = main(["boundary", str(problem_path), "--quiet", "--bifurcation", "NS",
                 "--params", "frequency", "delta_e", "--a-min", "4.68", "--a-max", "7",
                 "--min", "6", "--max", "11", "--json", "--out", str(out)])
    text = capsys.readouterr().out
    assert code == 0
    res = _strict(text)
    assert res["parameters"] == ["frequency", "delta_e"] and res["units"] == ["Hz", "deg"]
    assert res["kind"] == "NS" and res["status"] == curve.status
    assert {"points", "start", "status", "message", "provenance"} <= set(res)
    assert len(res["points"]) == len(curve)
    for p, v, mu in zip(res["points"], curve.values, curve.multipliers, strict=True):
        assert set(p) == POINT_KEYS
        assert p["values"] == pytest.approx([v[0], v[1] / DEG], rel=1e-12)
        assert p["spectral_radius"] == pytest.approx(np.max(np.abs(mu)))
        assert p["angle"] is not None and 0 < p["angle"] < np.pi and len(p["multipliers"]) == 4
    assert res["start"]["values"] == pytest.approx([curve.start.value, 8.3967], rel=1e-12)
    assert _strict((out / "boundary.json").read_text())["points"] == res["points"]
    assert (out / "boundary.png").is_file() and (out / "manifest.json").is_file()
    # Without --json: a summary in the file's units.
    assert main(["boundary", str(problem_path), "--quiet", "--bifurcation", "NS",
                 "--params", "frequency", "delta_e"]) == 0
    text = capsys.readouterr().out
    assert "NS curve in (frequency, delta_e)" in text and " deg" in text


@pytest.mark.parametrize("argv, flag", [
    (["--bifurcation", "HOPF", "--params", "frequency", "delta_e"], "--bifurcation"),
    (["--bifurcation", "LPC", "--params", "frequency", "nope"], "--params"),
    (["--bifurcation", "LPC", "--params", "frequency", "frequency"], "--params"),
    (["--bifurcation", "LPC", "--params", "frequency", "delta_e", "--min", "30", "--max", "20"],
     "--min/--max"),
    (["--bifurcation", "LPC", "--params", "frequency", "delta_e", "--a-min", "5"],
     "--a-min/--a-max"),
    (["--bifurcation", "LPC", "--params", "frequency", "delta_e", "--min", "30", "--max", "40"],
     "--min/--max"),
    (["--bifurcation", "LPC", "--params", "frequency", "delta_e", "--step", "-1"], "--step"),
])
def test_cli_input_errors_name_the_flag(capsys, problem_path, argv, flag):
    assert main(["boundary", str(problem_path), "--quiet", *argv]) == 2
    assert flag in capsys.readouterr().err


def test_api_input_errors(monkeypatch, model, curve):
    with pytest.raises(InputError, match="kind"):
        continue_boundary(model, ("frequency", "delta_e"), kind="BP")
    with pytest.raises(InputError, match="unknown 'nope'"):
        continue_boundary(model, ("frequency", "nope"))
    with pytest.raises(InputError, match="b_bounds"):
        continue_boundary(model, ("frequency", "delta_e"), b_bounds=(0.0, 0.1))
    with pytest.raises(InputError, match="a_max_steps"):
        continue_boundary(model, ("frequency", "delta_e"), a_max_steps=0)
    # No point of the kind on the branch in A: the message lists what was found (the branch
    # computed once stands in for continue_trim).
    monkeypatch.setattr(boundary_module, "continue_trim", lambda *a, **k: curve.trim_branch)
    with pytest.raises(InputError, match=r"no PD point .* found: NS at frequency = 6\.89[0-9]* Hz"):
        continue_boundary(model, ("frequency", "delta_e"), kind="PD")
    with pytest.raises(InputError, match="no NS point with index 1"):
        continue_boundary(model, ("frequency", "delta_e"), kind="NS", index=1)


def _parabola_curve():
    """A hand-made curve that folds in frequency at (7 Hz, 0.15 rad), between samples."""
    from types import SimpleNamespace

    delta = np.linspace(0.101, 0.197, 9)
    freq = 7.0 - 40.0 * (delta - 0.15) ** 2
    i = int(np.searchsorted(delta, 0.15)) - 1  # the tangent turns between i and i + 1
    m = len(delta)
    orbit = SimpleNamespace(converged=True, period=0.2, x0=np.zeros(4),
                            p_values=np.array([freq[0], delta[0]]),
                            system=SimpleNamespace(param_names=("frequency", "delta_e")))
    start = SimpleNamespace(kind="NS", value=freq[0], orbit=orbit, period=0.2,
                            multipliers=np.ones(4), angle=0.3)
    class Curve(SimpleNamespace):
        def __len__(self):
            return len(self.values)

    return Curve(
        values=np.column_stack([freq, delta]), orbits=[orbit] * m,
        multipliers=np.ones((m, 4), dtype=complex), angles=np.full(m, 0.3),
        means={"mean_airspeed": np.ones(m), "mean_flight_path_angle_deg": np.zeros(m)},
        valid=np.ones(m, dtype=bool), validity_reasons=[()] * m, start=start, start_index=0,
        kind="NS", parameters=("frequency", "delta_e"), turns=[(i, "frequency")],
        status="bound", message="", failed=False,
        # The one-parameter branch started at the problem's (6.5 Hz, 0.12 rad).
        trim_branch=SimpleNamespace(values=np.array([6.0, 6.5, 7.0]), start_index=1,
                                    starts_at_problem=True),
        model=SimpleNamespace(system=SimpleNamespace(state_names=("U", "W", "Q", "Theta"),
                                                     state_units=("m/s",) * 4),
                              param_names=("frequency", "delta_e"),
                              p_values=np.array([6.5, 0.12])))


def test_fold_markers_json_and_text_name_the_same_located_folds(monkeypatch, capsys,
                                                                problem_path):
    """The figure's fold markers, the JSON's turns and the printed text are the folds of
    ``curve_folds``, which finds the vertex of the curve's points (here an exact parabola)."""
    from orni_casadi.ornithopter.commands.boundary import boundary_json, plot_boundary
    from orni_casadi.ornithopter.parametric.boundary import curve_folds

    curve = _parabola_curve()
    (fold,) = curve_folds(curve)
    i = curve.turns[0][0]
    assert fold.index == i and fold.parameter == "frequency"
    assert fold.point == i + int(curve.values[i + 1, 0] > curve.values[i, 0])
    assert fold.values == pytest.approx([7.0, 0.15], rel=1e-12)
    fig = plot_boundary(curve, units=("Hz", "deg"), scales=(1.0, DEG))
    ax = fig.axes[0]
    (marker,) = [ln for ln in ax.get_lines() if ln.get_label() == "fold of the curve"]
    assert marker.get_xdata() == pytest.approx([7.0], rel=1e-12)
    assert marker.get_ydata() == pytest.approx([0.15 / DEG], rel=1e-12)
    assert [t.get_text() for t in ax.texts] == ["turn in frequency"]
    (trim,) = [ln for ln in ax.get_lines() if ln.get_label().startswith("start trim")]
    assert trim.get_label() == "start trim (the problem's values)"
    assert trim.get_xdata() == pytest.approx([6.5]) and trim.get_ydata() == pytest.approx(
        [0.12 / DEG])
    (turn,) = boundary_json(curve, ("Hz", "deg"), (1.0, DEG))["turns"]
    assert turn == {"index": i, "parameter": "frequency", "point": fold.point,
                    "values": pytest.approx([7.0, 0.15 / DEG], rel=1e-12)}
    monkeypatch.setattr(boundary_module, "continue_boundary", lambda *a, **k: curve)
    assert main(["boundary", str(problem_path), "--quiet", "--bifurcation", "NS",
                 "--params", "frequency", "delta_e"]) == 0
    text = capsys.readouterr().out
    assert (f"fold of the curve in frequency at frequency = 7 Hz, delta_e = "
            f"{0.15 / DEG:.6g} deg (between points {i} and {i + 1})") in text
