"""Trim branches (``continue_trim``) and ``orni continue``: branch points against direct
trims, stability against the multipliers, the LQR along the branch, the JSON schema."""

from __future__ import annotations

import json

import numpy as np
import pytest

from orni_casadi.cli import main
from orni_casadi.errors import InputError
from orni_casadi.ornithopter.analysis import cycle_means, trim
from orni_casadi.ornithopter.feedback import design_lqr
from orni_casadi.ornithopter.maps import MEASURES, continue_trim

POINT_KEYS = {"value", "converged", "period", "x0", "multipliers", "spectral_radius", "stable",
              "valid", "mean_airspeed", "mean_U", "mean_flight_path_angle_deg", "climb_rate",
              "mean_power", "mean_positive_power"}
BIF_KEYS = {"kind", "value", "x0", "period", "multipliers", "angle", "mean_airspeed",
            "mean_flight_path_angle_deg"}


def _strict(text: str) -> dict:
    def bad(c):
        raise ValueError(f"non-strict JSON constant {c}")
    return json.loads(text, parse_constant=bad)


@pytest.fixture(scope="module")
def short_branch(model):
    return continue_trim(model, "frequency", step=0.1, max_steps=2, lqr=True)


@pytest.mark.filterwarnings("ignore::scipy.linalg.LinAlgWarning")
def test_branch_points_equal_direct_trims(model, short_branch):
    tb = short_branch
    assert len(tb) == 5 and tb.status == "completed"
    assert np.all(np.diff(tb.values) > 0)  # arclength order: the decreasing half reversed
    for i, (f, orbit) in enumerate(zip(tb.values, tb.orbits, strict=True)):
        direct = trim(model, system=model.system_with(frequency=float(f)), guess=orbit.x0)
        assert direct.converged
        np.testing.assert_allclose(direct.orbit.x0, orbit.x0, atol=1e-8)
        np.testing.assert_allclose(np.sort_complex(direct.floquet.multipliers),
                                   np.sort_complex(tb.multipliers[i]), atol=1e-8)
        means = cycle_means(model, direct.orbit)
        for k in MEASURES:
            assert tb.means[k][i] == pytest.approx(means[k], rel=1e-6, abs=1e-8), k
        assert tb.valid[i] == direct.valid
        assert tb.validity_reasons[i] == direct.validity_reasons
        # stability is the multipliers' verdict
        assert tb.stable[i] == bool(np.all(np.abs(tb.multipliers[i]) < 1))
        # the LQR at the point is the design on the direct trim, and it stabilises
        rho = float(np.max(np.abs(design_lqr(direct).closed_loop_multipliers)))
        assert tb.lqr_radius[i] == pytest.approx(rho, rel=1e-6)
        assert tb.lqr_radius[i] < 1.0


@pytest.mark.filterwarnings("ignore::scipy.linalg.LinAlgWarning")
def test_stability_changes_only_at_located_points(model, trimmed):
    # Up the frequency branch through its Neimark–Sacker point (6.898 Hz), from the default
    # trim's branch (started at 6.6 Hz).
    start = trim(model, system=model.system_with(frequency=6.6), guess=trimmed.orbit)
    tb = continue_trim(model, "frequency", bounds=(6.6, 7.2), step=0.05, max_steps=14,
                       start=start.orbit)
    assert [b.kind for b in tb.bifurcations] == ["NS"]
    unstable = np.sum(np.abs(tb.multipliers) > 1.0, axis=1)
    changes = {i for i in range(len(tb) - 1) if unstable[i] != unstable[i + 1]}
    assert changes == set(tb.bifurcation_index)
    ns, i = tb.bifurcations[0], tb.bifurcation_index[0]
    assert tb.values[i] <= ns.value <= tb.values[i + 1]
    assert unstable[i + 1] - unstable[i] == 2  # a complex pair leaves the unit circle
    mods = np.abs(np.asarray(ns.multipliers))
    assert np.sort(np.abs(mods - 1.0))[1] < 1e-6  # the pair on the circle


@pytest.mark.filterwarnings("ignore::scipy.linalg.LinAlgWarning")
def test_to_goes_one_way_and_stops_there(model, short_branch):
    tb = continue_trim(model, "frequency", to=4.72, step=0.01, max_steps=6,
                       start=short_branch.orbits[2])
    assert len(tb.branches) == 1 and tb.status == "target"
    assert tb.values[-1] == pytest.approx(4.72, abs=1e-12) and np.all(np.diff(tb.values) > 0)


def test_progress_of_a_trim_branch(model, trimmed, capfd):
    """progress=: quiet by default; a callable gets each direction's end and the count of
    the cycle means (the first and the last of a short branch)."""
    capfd.readouterr()
    quiet = continue_trim(model, "frequency", step=0.1, max_steps=2, start=trimmed)
    assert capfd.readouterr() == ("", "")
    msgs = []
    tb = continue_trim(model, "frequency", step=0.1, max_steps=2, start=trimmed,
                       progress=msgs.append)
    assert capfd.readouterr() == ("", "")
    np.testing.assert_array_equal(tb.values, quiet.values)
    down, up = tb.branches
    n = len(tb.values)
    def half(h):  # the frequency in the file's unit, Hz
        kinds = ", ".join(x.kind for x in h.bifurcations) or "none"
        return (f"{h.status}, {len(h.values)} points, frequency {h.values.min():.6g} Hz .. "
                f"{h.values.max():.6g} Hz, special: {kinds}: {h.message}")

    assert [str(m) for m in msgs] == [
        f"down: {half(down)}", f"up: {half(up)}",
        f"cycle means and envelope: 1/{n}", f"cycle means and envelope: {n}/{n}"]
    assert [m.stage for m in msgs] == ["end", "end", "measures", "measures"]
    assert (msgs[-1].done, msgs[-1].total) == (n, n)


def test_api_input_errors(model, short_branch):
    with pytest.raises(InputError, match="parameter"):
        continue_trim(model, "no_such_parameter", start=short_branch.orbits[2])
    with pytest.raises(InputError, match="bounds"):
        continue_trim(model, "frequency", bounds=(5.0, 4.0), start=short_branch.orbits[2])


@pytest.mark.filterwarnings("ignore::scipy.linalg.LinAlgWarning")
def test_cli_json_schema_and_outputs(capsys, tmp_path, problem_path):
    out = tmp_path / "branch"
    code = main(["continue", str(problem_path), "--param", "delta_e", "--min", "7",
                 "--max", "9", "--max-steps", "2", "--json", "--quiet", "--lqr",
                 "--out", str(out)])
    text = capsys.readouterr().out
    assert code == 0
    res = _strict(text)
    assert res["parameter"] == "delta_e" and res["unit"] == "deg"
    assert res["points"] and all(set(p) == POINT_KEYS for p in res["points"])
    assert all(set(b) == BIF_KEYS for b in res["bifurcations"])
    vals = [p["value"] for p in res["points"]]
    assert vals == sorted(vals) and min(vals) >= 7 - 1e-9 and max(vals) <= 9 + 1e-9
    for p in res["points"]:
        mu = np.array([complex(*m) for m in p["multipliers"]])
        assert p["spectral_radius"] == pytest.approx(np.max(np.abs(mu)))
        assert p["stable"] == bool(np.all(np.abs(mu) < 1))
    assert all(r is not None and r < 1 for r in res["lqr"]["closed_loop_spectral_radius"])
    assert "provenance" in res
    assert _strict((out / "continue.json").read_text())["points"] == res["points"]
    for name in ("branch_diagram.png", "branch_multipliers.png", "branch_lqr.png",
                 "manifest.json"):
        assert (out / name).is_file(), name


@pytest.mark.parametrize("argv, flag", [
    (["--param", "nope"], "--param"),
    (["--param", "frequency", "--min", "5", "--max", "4"], "--min/--max"),
    (["--param", "frequency", "--min", "4"], "--min/--max"),
    (["--param", "frequency", "--step", "-1"], "--step"),
    (["--param", "frequency", "--min", "5", "--max", "6"], "--min/--max"),
])
def test_cli_input_errors_name_the_flag(capsys, problem_path, argv, flag):
    assert main(["continue", str(problem_path), "--quiet", *argv]) == 2
    assert flag in capsys.readouterr().err


def test_a_folded_branch_names_its_folds_and_the_range_covered():
    """A branch that turns back at a fold is not summarised by its two ends ("3 .. 3 Hz")."""
    from types import SimpleNamespace

    from orni_casadi.ornithopter.commands.continuation import branch_extent

    lpc = SimpleNamespace(kind="LPC", value=3.4)
    folded = SimpleNamespace(values=np.array([3.0, 3.2, 3.39, 3.3, 3.1, 3.0]),
                             bifurcations=[lpc])
    assert branch_extent(folded) == (3.0, 3.39, [3.4])
    unlocated = SimpleNamespace(values=folded.values, bifurcations=[])
    assert branch_extent(unlocated) == (3.0, 3.39, [3.39])
    monotone = SimpleNamespace(values=np.array([1.0, 2.0, 2.0, 3.0]), bifurcations=[])
    assert branch_extent(monotone, scale=0.5) == (2.0, 6.0, [])


def test_continue_text_is_in_the_files_units(capsys, problem_path):
    """Degrees in, degrees out: the summary and the progress name delta_e in degrees."""
    code = main(["continue", str(problem_path), "--param", "delta_e", "--min", "7",
                 "--max", "9", "--max-steps", "2"])
    cap = capsys.readouterr()
    assert code == 0
    assert "covering 8." in cap.out and " deg;" in cap.out and "[" not in cap.out
    halves = [line for line in cap.err.splitlines() if " down: " in line or " up: " in line]
    assert len(halves) == 2 and all("delta_e 8." in line and " deg" in line for line in halves)


def test_parameter_values_are_shown_in_the_files_units(problem):
    from orni_casadi.ornithopter.model.units import in_file_units

    assert in_file_units(problem, "delta_e", np.radians(10.0)) == "10 deg"
    assert in_file_units(problem, "frequency", 4.5).endswith(" Hz")
    assert in_file_units(problem, "no_such_parameter", 0.25) == "0.25"


def test_branch_figures_mark_the_start_trim_on_every_panel(problem_path, short_branch):
    """The point the branch started from, read back from the Figures against the problem
    file's own frequency."""
    import tomllib

    from orni_casadi.ornithopter.parametric.figures import (
        plot_branch_diagram,
        plot_branch_lqr,
        plot_branch_multipliers,
    )

    with open(problem_path, "rb") as fh:
        f0 = tomllib.load(fh)["kinematics"]["frequency"]["value"]  # Hz
    tb = short_branch
    s = tb.start_index
    assert tb.values[s] == pytest.approx(f0, rel=1e-14) and tb.starts_at_problem
    label = "start trim (the problem's values)"

    def start_lines(ax):
        lines = [ln for ln in ax.get_lines() if ln.get_label() == label]
        assert len(lines) == 1, [ln.get_label() for ln in ax.get_lines()]
        assert label in [t.get_text() for t in ax.get_legend().get_texts()]
        return lines[0]

    diagram = plot_branch_diagram(tb, unit="Hz")
    for ax, key in zip(diagram.axes, ("mean_airspeed", "mean_flight_path_angle_deg",
                                      "mean_power"), strict=True):
        ln = start_lines(ax)
        assert ln.get_xdata() == pytest.approx([f0], rel=1e-14)
        assert ln.get_ydata() == pytest.approx([tb.means[key][s]])
    mult = plot_branch_multipliers(tb, unit="Hz")
    plane, radius = (a for a in mult.axes if a.get_label() != "<colorbar>")
    ln = start_lines(plane)
    assert np.sort_complex(ln.get_xdata() + 1j * ln.get_ydata()) == pytest.approx(
        np.sort_complex(tb.multipliers[s]))
    ln = start_lines(radius)
    assert ln.get_xdata() == pytest.approx([f0], rel=1e-14)
    assert ln.get_ydata() == pytest.approx([np.max(np.abs(tb.multipliers[s]))])
    ln = start_lines(plot_branch_lqr(tb, unit="Hz").axes[0])
    assert ln.get_xdata() == pytest.approx([f0], rel=1e-14)
