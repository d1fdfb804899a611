"""Nothing invalid presented as a result: overrides checked as the file is, messages that name
the input at fault, connected trims by default, failures that do not look like results.

Each case is a reproduction from a user's or an adversary's session, with the exit code and
the message it must give (2: bad input, named; 3: a trim outside the validity envelope).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from orni_casadi.cli import main
from orni_casadi.errors import InputError

ROOT = Path(__file__).resolve().parents[1]
PROBLEM = ROOT / "problems" / "dietl_garcia_2008.toml"
TEXT = PROBLEM.read_text(encoding="utf-8")


def _run(capsys, *argv: str) -> tuple[int, str, str]:
    capsys.readouterr()
    code = main([str(a) for a in argv])
    cap = capsys.readouterr()
    return code, cap.out, cap.err


# ------------------------------------------------------------ overrides checked like the file
@pytest.mark.parametrize("setting, key", [
    ("I_y=0", "[vehicle].I_y: expected a positive value"),
    ("delta_e=1e6", "[tail].delta_e: expected a value in [-45, 45] deg, got 1000000"),
    ("wing_mass=0.1", "[vehicle].wing_mass: expected two wings lighter than the total mass"),
    ("mass=-1", "[vehicle].mass: expected a positive value"),
    ("delta_e=25", "[control.limits].delta_e: the trim value of the input lies outside"),
    ("frequency=nan", "--set frequency"),
])
def test_set_is_checked_as_the_problem_file(capsys, setting, key):
    code, out, err = _run(capsys, "trim", PROBLEM, "--set", setting, "--quiet")
    assert code == 2, err
    assert err.startswith("orni trim: error: --set") and key in err, err
    assert "Traceback" not in err and out == ""


def test_system_with_refuses_what_the_file_refuses():
    from orni_casadi.ornithopter import Ornithopter, load_problem

    model = Ornithopter(load_problem(PROBLEM))
    with pytest.raises(InputError, match=r"system_with: I_y = 0 .*\[vehicle\]\.I_y"):
        model.system_with(I_y=0.0)
    with pytest.raises(InputError, match=r"system_with: .*\[control.limits\]\.delta_e"):
        model.system_with(delta_e=math.radians(30.0))
    assert model.system_with(delta_e=math.radians(7.0)).p_values is not None


def test_a_huge_mass_names_the_values_not_a_state(capsys):
    code, _, err = _run(capsys, "trim", PROBLEM, "--set", "mass=1e308", "--quiet",
                        "--target-search", "newton")
    assert code == 2 and "mass, g, rho, wing_area" in err and "mass = 1e+308" in err, err
    assert "x_guess" not in err


def test_zero_gravity_is_refused_by_the_file(tmp_path, capsys):
    bad = tmp_path / "g0.toml"
    bad.write_text(TEXT.replace('g = { value = 9.81', 'g = { value = 0.0'), encoding="utf-8")
    assert bad.read_text() != TEXT
    code, _, err = _run(capsys, "trim", bad, "--quiet")
    assert code == 2 and "[environment].g: expected a positive value" in err, err


def test_a_byte_order_mark_is_accepted(tmp_path):
    from orni_casadi.ornithopter import load_problem

    bom = tmp_path / "bom.toml"
    bom.write_bytes(b"\xef\xbb\xbf" + PROBLEM.read_bytes())
    assert load_problem(bom).param_dict() == load_problem(PROBLEM).param_dict()


def test_grids_are_checked_before_any_work(tmp_path, capsys):
    code, _, err = _run(capsys, "sweep", PROBLEM, "--grid", "I_y=0:0.01:3", "--out",
                        tmp_path / "s", "--quiet")
    assert code == 2 and "--grid I_y: I_y = 0 kg*m^2" in err, err
    assert not (tmp_path / "s").exists()  # nothing started, nothing written
    code, _, err = _run(capsys, "map", PROBLEM, "--x", "delta_e=0:30:4", "--y",
                        "frequency=4:5:2", "--out", tmp_path / "m", "--quiet")
    assert code == 2 and "--x delta_e: delta_e = 30 deg" in err and "limits" in err, err


def test_a_bad_scheduler_address_is_named(tmp_path, capsys):
    code, _, err = _run(capsys, "sweep", PROBLEM, "--grid", "frequency=4.5:4.6:2",
                        "--scheduler", "not a url", "--out", tmp_path / "s", "--quiet")
    assert code == 2 and "--scheduler: cannot connect to 'not a url'" in err, err
    assert "Traceback" not in err


def test_an_unwritable_out_names_the_flag(tmp_path):
    from orni_casadi import io

    with pytest.raises(InputError, match=r"^--out: cannot write /proc/orni-x"):
        with io.commit_folder("/proc/orni-x") as tmp:
            (tmp / "a").write_text("x")


def test_library_arguments_name_themselves(vdp_orbit):
    import orni_casadi as oc

    with pytest.raises(InputError, match=r"grid: axis 'mu': expected numbers"):
        oc.Grid({"mu": "abc"})
    with pytest.raises(InputError, match=r"^to: expected a finite number"):
        oc.continue_orbit(vdp_orbit, "mu", to=np.nan)
    with pytest.raises(InputError, match=r"^step: expected a finite number"):
        oc.continue_orbit(vdp_orbit, "mu", step=np.inf)
    with pytest.raises(InputError, match=r"^step: expected a positive number"):
        oc.continue_orbit(vdp_orbit, "mu", step=-0.1)
    with pytest.raises(InputError, match=r"^max_steps: expected a positive integer <= "):
        oc.continue_orbit(vdp_orbit, "mu", max_steps=10**9)


@pytest.fixture(scope="module")
def vdp_orbit():
    import casadi as ca

    import orni_casadi as oc

    x, mu = ca.SX.sym("x", 2), ca.SX.sym("mu")
    system = oc.PeriodicSystem(x=x, ode=ca.vertcat(x[1], mu * (1 - x[0] ** 2) * x[1] - x[0]),
                               p=mu, p_values=[1.0], name="vdp")
    orb = oc.find_periodic_orbit(system, [2.0, 0.0], period=2 * np.pi, segments=10)
    assert orb.converged
    return orb


def test_continue_refuses_absurd_step_counts(capsys):
    code, _, err = _run(capsys, "continue", PROBLEM, "--param", "frequency",
                        "--max-steps", "1000000000", "--quiet")
    assert code == 2 and "--max-steps: expected a positive integer <= 10000" in err, err


def test_a_manoeuvre_to_nowhere_is_refused(tmp_path, capsys):
    code, _, err = _run(capsys, "manoeuvre", PROBLEM, "--cycles", "3", "--out",
                        tmp_path / "m", "--quiet")
    assert code == 2 and "--to: the target trim is the start trim" in err, err
    code, _, err = _run(capsys, "manoeuvre", PROBLEM, "--to", "delta_e=30", "--cycles", "3",
                        "--out", tmp_path / "m", "--quiet")
    assert code == 2 and "--to: delta_e = 30 deg" in err, err


def test_optimize_refuses_a_default_trim_outside_its_bounds(tmp_path, capsys):
    bounds = tmp_path / "bounds.toml"
    bounds.write_text('[optimize]\nfree = ["delta_e", "C_t"]\n[optimize.bounds]\n'
                      'delta_e = { lower = 10, upper = 20, unit = "deg" }\n')
    code, _, err = _run(capsys, "optimize", PROBLEM, "--bounds", bounds, "--out",
                        tmp_path / "o", "--quiet")
    assert code == 2, err
    assert "--free delta_e: the default trim's delta_e = 8.39" in err and "[10, 20] deg" in err


# ------------------------------------------------------------- connected, valid trims
def test_set_gives_the_connected_upright_trim(capsys):
    """The --help example: Newton from the averaged equilibrium at 5 Hz once found an
    inverted, backwards orbit; continuation from the problem's trim flies forward."""
    code, out, err = _run(capsys, "trim", PROBLEM, "--set", "frequency=5", "--json",
                          "--quiet")
    res = json.loads(out)
    assert code == (0 if res["valid"] else 3), err
    assert res["converged"] and res["x0"][0] > 0 and abs(res["x0"][3]) < math.pi / 2
    assert res["mean_speed"] > 0 and abs(res["mean_flight_path_angle_deg"]) < 30


def test_an_invalid_trim_exits_3_and_says_why(capsys):
    """δe = 14°: the connected trim exists, but its tail is stalled."""
    code, out, err = _run(capsys, "trim", PROBLEM, "--set", "delta_e=14", "--quiet")
    assert code == 3, err
    assert "orni trim: INVALID: " in err and "tail" in err
    assert "valid: NO: " in out
    code, _, _ = _run(capsys, "trim", PROBLEM, "--set", "delta_e=14", "--quiet",
                      "--allow-invalid")
    assert code == 0


def test_trim_at_follows_the_branch():
    from orni_casadi.ornithopter import Ornithopter, load_problem, trim, trim_at

    model = Ornithopter(load_problem(PROBLEM))
    start = trim(model)
    tr = trim_at(model, start=start, delta_e=math.radians(7.0))
    assert tr.converged and tr.valid
    # the connected trim is a continuation of the start: a small step, not another orbit
    assert abs(tr.orbit.x0[3] - start.orbit.x0[3]) < math.radians(10)
    with pytest.raises(InputError, match="target_search"):
        trim_at(model, target_search="bisection", delta_e=0.1)
    assert trim_at(model, start=start) is start


# --------------------------------------------------------- failures that are not results
def test_sweeps_and_maps_with_failed_points_exit_1(capsys):
    from orni_casadi.ornithopter.cli_sweep import failure_exit

    table = pd.DataFrame({"converged": [True, False, True], "valid": [1.0, np.nan, 0.0],
                          "message": ["converged", "singular Newton matrix", "converged"]})
    assert failure_exit("sweep", table, allow=False) == 1
    err = capsys.readouterr().err
    assert "1 of 3 points have no trim (singular Newton matrix)" in err
    assert "--allow-failures" in err and "1 of 3 trims are outside the validity" in err
    assert failure_exit("sweep", table, allow=True) == 0
    assert failure_exit("map", table[table["converged"]], allow=False) == 0


def test_a_failed_manoeuvre_says_so_everywhere(tmp_path, capsys):
    """IPOPT stopped early: exit 1, FAILED in the JSON, the manifest and both figures."""
    import matplotlib.image

    out = tmp_path / "m"
    code, stdout, err = _run(capsys, "manoeuvre", PROBLEM, "--to", "delta_e=8", "--cycles",
                             "2", "--max-iter", "1", "--json", "--quiet", "--out", out)
    assert code == 1 and "IPOPT did not solve the problem (Maximum_Iterations_Exceeded)" in err
    rec = json.loads(stdout)
    assert rec["result"] == "FAILED: Maximum_Iterations_Exceeded" and not rec["converged"]
    assert json.loads((out / "manifest.json").read_text())["status"] == "failed"
    for name in ("manoeuvre.png", "manoeuvre_power.png"):
        assert matplotlib.image.imread(out / name).size > 0


def test_failed_manoeuvre_figures_carry_the_status(monkeypatch):
    """The titles the figures get (read back from the Figure, not from pixels)."""
    from orni_casadi.ornithopter.design import figures

    seen = []
    monkeypatch.setattr(figures, "finish_figure", lambda fig, path: seen.append(fig) or fig)

    class Result:
        status = "Infeasible_Problem_Detected"

    class Man:
        converged = False
        result = Result()
        energy = 1.0

        @staticmethod
        def node_power():
            return np.zeros(3)

    Man.result.times = np.arange(3.0)
    fig = figures.plot_manoeuvre_power(Man())
    title = fig.axes[0].get_title()
    assert title.startswith("FAILED: Infeasible_Problem_Detected (not a solution)")
    assert "last iterate (FAILED)" in fig.axes[0].get_legend().get_texts()[0].get_text()


def test_a_key_the_file_leaves_out_is_checked_by_its_rule(tmp_path):
    """Tail constants with a literature default and the estimated downwash gradient are
    parameters too: a value given for them follows the rule the file would apply."""
    from orni_casadi.ornithopter import load_problem

    text = "\n".join(line for line in TEXT.splitlines()
                     if not line.startswith(("tail_C_N90 =", "downwash_gradient =",
                                             "tail_stall_width =")))
    path = tmp_path / "defaults.toml"
    path.write_text(text, encoding="utf-8")
    problem = load_problem(path)
    assert problem.source_of("downwash_gradient") != "paper"
    for values, rule in (({"tail_C_N90": -5.0}, r"\[tail\]\.tail_C_N90: expected a non-neg"),
                         ({"downwash_gradient": 7.0}, r"\[tail\]\.downwash_gradient"),
                         ({"tail_stall_width": math.radians(-2)}, r"tail_stall_width")):
        with pytest.raises(InputError, match=rule):
            problem.check_values(values, what="--set")
    problem.check_values({"tail_C_N90": 1.2, "downwash_gradient": 0.3}, what="--set")
