"""The ``orni`` command line, run in-process."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from orni_casadi.cli import main
from orni_casadi.ornithopter import load_problem

PROBLEM = str(Path(__file__).resolve().parents[1] / "problems" / "dietl_garcia_2008.toml")


def _json(capsys, argv):
    code = main(argv)
    out = capsys.readouterr().out
    return code, json.loads(out)


def test_demo_json(capsys):
    code, res = _json(capsys, ["demo", "--json"])
    assert code == 0 and res["converged"]
    assert abs(res["period"] - 6.663286859323130) < 1e-9


def test_trim_json_fields(capsys):
    code, res = _json(capsys, ["trim", PROBLEM, "--json", "--quiet"])
    assert code == 0 and res["converged"] and res["iterations"] <= 8
    for key in ("residuals", "period", "state_names", "x0", "multipliers",
                "mean_flight_path_angle_deg", "mean_speed", "valid", "validity_reasons",
                "envelope"):
        assert key in res
    assert res["valid"] is True and res["envelope"]["advance_ratio"] > 1
    assert res["state_names"] == ["U", "W", "Q", "Theta"] and len(res["x0"]) == 4
    assert res["residuals"][-1] < 1e-10 and res["mean_speed"] > 0
    mu = np.array([complex(*m) for m in res["multipliers"]])
    assert np.sum(np.abs(mu) > 1) == 1


def test_lqr_json(capsys, tmp_path):
    code, res = _json(capsys, ["lqr", PROBLEM, "--json", "--quiet", "--out", str(tmp_path)])
    assert code == 0
    assert res["open_loop_spectral_radius"] > 1 > res["closed_loop_spectral_radius"]
    assert res["gains_shape"] == [20, 2, 4]
    assert res["closed_loop_final_error"] < 1e-4 < res["open_loop_final_error"]
    assert (tmp_path / "lqr_closed_loop.png").stat().st_size > 10_000



def test_lqr_text_is_a_labelled_table_and_says_the_open_loop_diverged(capsys):
    """The text summary has the multipliers with |mu| and the runs' verdicts, no raw lists;
    its divergence agrees with the simulation (the open loop's error grows, the vehicle
    flips), and the JSON says the same."""
    assert main(["lqr", PROBLEM, "--quiet", "--segments", "10"]) == 0
    out = capsys.readouterr().out
    assert "[[" not in out and "open_loop_multipliers:" not in out
    assert "|mu|" in out and "closed loop mu" in out and "spectral radius" in out
    assert "Theta +2 deg" in out  # the perturbation in the file's units
    row = next(line for line in out.splitlines() if line.strip().startswith("open loop "))
    assert "DIVERGED" in row and "DEPARTED" in row
    row = next(line for line in out.splitlines() if line.strip().startswith("closed loop "))
    assert "decays" in row
    code, res = _json(capsys, ["lqr", PROBLEM, "--json", "--quiet", "--segments", "10"])
    assert code == 0
    assert res["open_loop_diverged"] is True and res["open_loop_departed"] is True
    assert res["closed_loop_diverged"] is False and res["gust_diverged"] is False
    assert res["runs"]["open_loop"]["error_growth"] > res["divergence_growth_limit"]
    assert res["units"]["perturbation"] == ["m/s", "m/s", "rad/s", "rad"]


def test_lqr_exits_4_when_the_gust_test_loses_the_vehicle(capsys, tmp_path):
    """A 1 m/s gust stalls the tail and the periodic LQR loses the vehicle (the problem
    file's comment on [control.gust]): ``orni lqr`` exits with the documented 4, names the
    gust test and the departure on stderr, and its JSON says the gust run departed (the
    pitch attitude past 90 degrees) while the perturbation test still decays."""
    text = Path(PROBLEM).read_text()
    calm = 'W = { value = 0.3, unit = "m/s", source = "assumed" }\nat_period = 5'
    assert calm in text
    strong = tmp_path / "strong_gust.toml"
    strong.write_text(text.replace(calm, calm.replace("0.3", "1.0")))
    code = main(["lqr", str(strong), "--json", "--quiet", "--segments", "10"])
    cap = capsys.readouterr()
    res, err = json.loads(cap.out), cap.err
    assert code == 4
    assert res["gust_departed"] is True and res["runs"]["gust"]["departure_time"] > 0
    assert res["closed_loop_departed"] is False and res["closed_loop_diverged"] is False
    assert res["runs"]["closed_loop"]["error_growth"] < 1
    assert "gust test: departed from upright flight" in err


def test_simulate_departure_exits_4_and_says_so(capsys):
    """The open loop from the documented perturbation flips the vehicle: the text says so
    in a table in the file's units, the exit code is the documented 4; the closed loop
    exits 0."""
    assert main(["simulate", PROBLEM, "--quiet", "--segments", "10"]) == 4
    cap = capsys.readouterr()
    assert "final_state:" not in cap.out and "[" not in cap.out.split("\n")[2]
    theta = next(line for line in cap.out.splitlines() if line.strip().startswith("Theta"))
    assert " deg " in theta
    assert "departed from upright flight" in cap.out and "departed" in cap.err
    code, res = _json(capsys, ["simulate", PROBLEM, "--json", "--quiet", "--segments", "10"])
    assert code == 4 and res["departed"] is True and res["error_grew"] is True
    assert len(res["final_state"]) == 4 and res["units"]["final_state"][3] == "rad"
    code, res = _json(capsys, ["simulate", PROBLEM, "--json", "--quiet", "--segments", "10",
                               "--closed-loop"])
    assert code == 0 and not res["departed"] and not res["error_grew"]
    assert res["final_error"] < 1e-3


def test_help_lists_the_exit_codes(capsys):
    with pytest.raises(SystemExit):
        main(["--help"])
    out = capsys.readouterr().out
    assert "4 a simulated motion" in " ".join(out.split())

# The paper's Floquet multipliers (Dietl & Garcia 2008, Eq. 37), written out here as the
# independent reference: one real unstable mode, a stable complex pair, a fast real mode.
EQ37 = np.array([1.9782, 0.76642 + 0.36764j, 0.76642 - 0.36764j, 0.014836])
#: Tolerance of this end-to-end check: 5 % relative distance per multiplier. Loose on purpose
#: (the model's exact distances are pinned by the model tests); tight enough that a wrong
#: pattern, a lost mode or a mismatched unit cannot pass.
EQ37_RTOL = 0.05


def test_analyze_writes_report_and_figures(capsys, tmp_path):
    out = tmp_path / "res"
    assert main(["analyze", PROBLEM, "--out", str(out), "--quiet", "--duration", "2"]) == 0
    capsys.readouterr()
    for name in ("report.md", "results.json", "fig2_sting.png", "fig5_convergence.png",
                 "fig6_limit_cycle.png", "fig7_free_flight.png", "fig8_error_dynamics.png",
                 "multipliers.png"):
        assert (out / name).stat().st_size > 500, name
    res = json.loads((out / "results.json").read_text())
    assert res["converged"] and len(res["monodromy"]) == 4
    # The frozen-flapping airplane and the validity envelope (keys read by scripts).
    for key in ("static_margin", "neutral_point_ahead_of_cg_m", "wing_center_of_pressure",
                "tail_lift_slope_per_rad", "downwash_gradient", "valid", "validity_reasons"):
        assert key in res, key
    assert res["wing_center_of_pressure"] == pytest.approx(0.25, abs=0.03)
    assert res["static_margin"] == pytest.approx(
        -res["neutral_point_ahead_of_cg_m"] / (0.0803 / 0.72))
    assert res["valid"] is True and res["validity_reasons"] == []
    assert set(res["static_margin_by_aero_model"]) == {"wang", "delaurier"}
    # The paper's monodromy matrix (Eq. 36, written out here): the distance at node 0 from the
    # matrix the run wrote bounds the best over the node phases that it reports.
    eq36 = np.array([[1.0565, -0.16208, -0.29621, -2.0939], [-0.37531, 0.33912, 0.63510, 0.34042],
                     [-0.34225, 0.55420, 1.1198, 0.15016],
                     [-0.039648, 0.079971, 0.20947, 1.0105]])
    d0 = np.linalg.norm(np.array(res["monodromy"]) - eq36) / np.linalg.norm(eq36)
    assert 0 < res["paper_monodromy_distance"] <= d0 + 1e-12
    assert 0 <= res["paper_monodromy_node"] < 20
    ta = res["tail_alpha_deg"]
    assert ta["min"] <= ta["mean"] <= ta["max"] < res["envelope"]["tail_stall_angle_deg"]
    cal = res["calibration"]
    assert set(cal) >= {"active_bounds", "singular_values", "parameters"}
    assert cal["active_bounds"] == []
    assert len(cal["singular_values"]) == len(cal["parameters"])
    assert np.all(np.diff(cal["singular_values"]) <= 0)  # largest first
    file_values = load_problem(PROBLEM).param_dict()
    for name, entry in cal["parameters"].items():
        assert entry["lower"] < entry["value"] < entry["upper"], name
        assert entry["value"] == pytest.approx(file_values[name], rel=1e-12), name
        assert entry["sigma"] > 0 and entry["source"], name
    text = (out / "report.md").read_text()
    assert "frozen-flapping airplane" in text and "Validity envelope" in text
    # The problem has a fin: the lateral modes beside the longitudinal ones, named, the
    # blocks decoupled in symmetric flight, the roll subsidence within 10 % of the frozen
    # airplane's (the monodromy itself is checked in tests/ornithopter/test_lateral.py).
    lat = res["lateral"]
    assert "## Lateral stability" in text
    assert sorted(m["name"] for m in lat["modes"]) == ["Dutch roll", "Dutch roll", "roll",
                                                       "spiral"]
    assert lat["coupling"] < 1e-10 and lat["stable"] is True
    roll = next(m for m in lat["modes"] if m["name"] == "roll")
    frozen = next(m for m in lat["frozen_airplane"] if m["name"] == "roll")
    assert roll["exponent_per_s"][0] == pytest.approx(frozen["exponent_per_s"][0], rel=0.1)
    mu = complex(*roll["multiplier"])
    assert abs(mu) == pytest.approx(np.exp(roll["exponent_per_s"][0] * lat["period"]),
                                    rel=1e-9)
    assert not list(out.glob(".*"))  # no temporary files left behind

    # The model's multipliers, as computed and written by the run (not the paper's constant).
    mu = np.array([complex(*m) for m in res["multipliers"]])
    assert mu.shape == (4,)
    # They are the eigenvalues of the monodromy matrix the run wrote.
    eig = np.linalg.eigvals(np.array(res["monodromy"]))
    for m in mu:
        assert np.min(np.abs(eig - m)) < 1e-6 * abs(m) + 1e-9
    # The paper's pattern: one real multiplier outside the unit circle, a complex-conjugate
    # pair inside, and a fast real one near 0; no multiplier at 1 (the forced system has no
    # trivial multiplier).
    real = np.abs(mu.imag) < 1e-9
    assert np.sum(real & (np.abs(mu) > 1)) == 1
    pair = mu[~real]
    assert pair.size == 2 and abs(pair[0] - np.conj(pair[1])) < 1e-9 and np.all(abs(pair) < 1)
    assert np.sum(real & (np.abs(mu) < 0.1)) == 1
    assert np.min(np.abs(mu - 1)) > 0.1
    # Each within EQ37_RTOL of its Eq. 37 counterpart (closest pairing, one to one).
    left = list(mu)
    for target in EQ37:
        j = int(np.argmin([abs(m - target) for m in left]))
        m = left.pop(j)
        assert abs(m - target) / abs(target) < EQ37_RTOL, (target, m)
    # The report prints the model's multipliers (its "this model" column), matching the JSON.
    report = (out / "report.md").read_text()
    assert "Liouville" in report
    rows = [ln for ln in report.splitlines()
            if ln.startswith("| ") and ln.count("|") == 4 and "%" in ln]
    shown = [complex(ln.split("|")[2].strip().replace(" ", "").replace("−", "-").replace("i", "j"))
             for ln in rows]
    assert len(shown) == 4
    for m in shown:
        assert np.min(np.abs(mu - m)) < 1e-6 * abs(m), (m, mu)


def test_bad_problem_file_is_a_clear_error(capsys, tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(Path(PROBLEM).read_text().replace(
        'mass = { value = 0.12, unit = "kg"', 'mass = { value = -0.12, unit = "kg"'))
    assert main(["trim", str(bad), "--json"]) == 2
    err = capsys.readouterr().err
    assert "[vehicle].mass" in err and "-0.12" in err
    with pytest.raises(SystemExit):
        main(["trim"])  # missing argument: argparse's usage error


def test_sting_json_both_models(capsys, tmp_path):
    dl = PROBLEM.replace("dietl_garcia_2008.toml", "dietl_garcia_2008_delaurier.toml")
    means = {}
    for aero in ("wang", "delaurier"):
        code, res = _json(capsys, ["sting", dl, "--aero", aero, "--speed", "7", "--json",
                                   "--quiet", "--samples", "64", "--out", str(tmp_path)])
        assert code == 0 and res["aero"].startswith(aero)
        assert len(res["lift"]) == len(res["t"]) == 64
        assert res["mean_lift"] == pytest.approx(np.mean(res["lift"]), rel=1e-9)
        means[aero] = (res["mean_lift"], res["mean_thrust"])
    # The two models differ but agree in sign and order of magnitude (the paper's Fig. 2). At
    # zero body angle of attack the flat-plate Wang wing has no mean lift, DeLaurier's
    # cambered one (α0 = 0.5°) about 0.1 N, and the finite-span tail with downwash adds little.
    (lw, tw), (ld, td) = means["wang"], means["delaurier"]
    assert ld != lw and 0.2 < ld / lw < 5 and 0.5 < td / tw < 2
    assert (tmp_path / "fig2_sting.png").stat().st_size > 10_000


def test_cli_errors_are_messages_not_tracebacks(capsys, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert main(["sting", PROBLEM, "--speed", "7", "--quiet", "--out",
                 str(blocker / "sub")]) == 2
    assert "orni sting: error:" in capsys.readouterr().err
    assert main(["trim", PROBLEM, "--quiet", "--segments", "0"]) == 2
    assert "segments: expected a positive integer" in capsys.readouterr().err
    assert main(["trim", PROBLEM, "--quiet", "--method", "collocation", "--segments", "10"]) == 2
    assert "not used by method='collocation'" in capsys.readouterr().err


def test_python_dash_m_runs_the_application_commands():
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-m", "orni_casadi", "--help"], capture_output=True,
                         text=True, check=True).stdout
    assert "trim" in out and "analyze" in out and "demo" in out


def test_commands_come_from_entry_points(monkeypatch):
    from importlib.metadata import EntryPoint, entry_points

    from orni_casadi import cli

    eps = {ep.name: ep for ep in entry_points(group=cli.ENTRY_POINT_GROUP)}
    assert set(eps) == {"trim", "analyze", "sting", "lqr", "simulate", "export-c", "optimize",
                        "calibrate", "continue", "manoeuvre", "sweep", "boundary", "map",
                        "study", "turn"}
    for ep in eps.values():
        assert isinstance(ep.load(), cli.Command), ep
    parser = cli.build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    assert set(sub.choices) == set(eps) | {"demo"}
    # A package may add a command; an entry point that is not a Command is an error.
    extra = cli.Command(lambda p: p.add_argument("--n", type=int, default=3),
                        lambda args: 40 + args.n)
    monkeypatch.setattr(cli, "_COMMANDS", dict(cli._COMMANDS))
    monkeypatch.setitem(sys.modules, "orni_test_plugin",
                        type(sys)("orni_test_plugin"))
    sys.modules["orni_test_plugin"].EXTRA = extra
    sys.modules["orni_test_plugin"].WRONG = object()
    fake = [EntryPoint("extra", "orni_test_plugin:EXTRA", cli.ENTRY_POINT_GROUP)]
    monkeypatch.setattr("importlib.metadata.entry_points", lambda group: fake)
    assert main(["extra", "--n", "2"]) == 42
    fake[:] = [EntryPoint("wrong", "orni_test_plugin:WRONG", cli.ENTRY_POINT_GROUP)]
    with pytest.raises(TypeError, match="orni_casadi.cli.Command"):
        cli.build_parser()


def test_version_names_the_package_and_casadi(capsys):
    from importlib.metadata import version

    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    out = capsys.readouterr().out.strip()
    assert out.startswith(f"orni-casadi {version('orni-casadi')} (CasADi {version('casadi')}, ")


def test_help_and_version_do_not_import_the_engine():
    """``orni --help`` and ``--version`` load the commands' modules but neither CasADi,
    SciPy nor matplotlib (the package and the application load their API lazily)."""
    import subprocess

    code = ("import sys, orni_casadi.cli as c\n"
            "for argv in (['--help'], ['--version'], ['trim', '--help']):\n"
            "    try:\n"
            "        c.main(argv)\n"
            "    except SystemExit:\n"
            "        pass\n"
            "heavy = [m for m in ('casadi', 'scipy', 'matplotlib') if m in sys.modules]\n"
            "assert not heavy, heavy\n")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert run.returncode == 0, run.stderr


def test_the_lazy_package_keeps_its_api():
    import orni_casadi as oc
    import orni_casadi.sweep.engine  # noqa: F401  (binds the sub-package on its parent)
    from orni_casadi.ornithopter.commands.boundary import BOUNDARY_KINDS
    from orni_casadi.ornithopter.parametric import boundary

    assert callable(oc.sweep) and oc.optim.__name__ == "orni_casadi.optim"
    assert set(oc.__all__) <= set(dir(oc)) and oc.stability.floquet is oc.floquet
    names: dict = {}
    exec("from orni_casadi import *", names)
    assert set(oc.__all__) <= set(names)
    import orni_casadi.ornithopter as orn

    assert set(orn.__all__) <= set(dir(orn)) and orn.trim_at.__name__ == "trim_at"
    assert BOUNDARY_KINDS == boundary.BOUNDARY_KINDS


def test_labelled_state_shows_angles_in_degrees_and_marks_missing_values():
    """The C example's final state is printed with names and units (degrees in, degrees
    out: the units the problem file writes [control.perturbation] in, Q in rad/s and Theta
    in deg), not as a raw list; a value the C run did not write shows as ``?``."""
    from orni_casadi.ornithopter import Ornithopter
    from orni_casadi.ornithopter.commands.common import labelled_state

    problem = load_problem(PROBLEM)
    system = Ornithopter(problem).system
    text = labelled_state(problem, system, [6.5, -0.25, 0.125, None])
    assert text == "U = 6.5 m/s, W = -0.25 m/s, Q = 0.125 rad/s, Theta = ? deg"
    text = labelled_state(problem, system, [6.5, -0.25, 0.125, np.radians(3.0)])
    assert text.endswith("Theta = 3 deg")
