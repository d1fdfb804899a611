"""Ornithopter optimisation: free-parameter trim, optimal kinematics, calibration pieces, CLI.

Every NLP result is checked by an *independent* multiple-shooting trim at the returned
parameters (``OrnithopterOptimum.verify``), not by the NLP's own numbers.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from orni_casadi.discretization import Collocation, Shooting
from orni_casadi.errors import InputError, ProblemFileError, SolverError
from orni_casadi.optim import charpoly_coefficients
from orni_casadi.ornithopter import load_problem
from orni_casadi.ornithopter.analysis import PAPER, trim
from orni_casadi.ornithopter.nlp import (
    DEFAULT_BOUNDS,
    NLP_COLLOCATION,
    NLP_SHOOTING,
    OrnithopterOCP,
    multiplier_residuals,
    nlp_discretization,
)
from orni_casadi.ornithopter.problem_file import load_optimize_spec, write_problem_file
from orni_casadi.ornithopter.tasks import (
    CALIBRATION_COLLOCATION,
    level_flight_trim,
    multiplier_distances,
    optimal_kinematics,
)

#: The elevator's actuator limits of the default problem's [control.limits] (radians).
ELEVATOR_LIMITS = (-20 * math.pi / 180, 25 * math.pi / 180)
ELEMENTS = 20  # the orbit is smooth: 20 degree-4 Legendre elements agree with shooting to ~1e-9


@pytest.fixture(scope="module")
def default_trim(model):
    tr = trim(model)
    assert tr.converged
    return tr


def test_level_flight_trim_meets_its_conditions(model, default_trim):
    # Faster: the calibrated default's elevator sits at its 25° actuator limit (above the
    # default bounds' 20°), so give the elevator its actuator limits and fly faster.
    speed = default_trim.mean_airspeed + 0.5
    bounds = {"delta_e": ELEVATOR_LIMITS}
    res = level_flight_trim(model, speed=speed, free=("delta_e", "C_h"), elements=ELEMENTS,
                            guess=default_trim.orbit.x0, bounds=bounds)
    assert res.success and res.status == "Solve_Succeeded"
    for name, (lo, hi) in {**DEFAULT_BOUNDS, **bounds}.items():
        if name in res.free:
            assert lo <= res.free[name] <= hi
    assert abs(res.free["delta_e"] - model.problem.tail.delta_e) > 1e-3  # it moved
    check = res.verify()  # independent shooting trim at the returned parameters
    assert check.converged and check.orbit.iterations <= 2
    assert abs(check.mean_flight_path_angle_deg) < 1e-3
    assert check.mean_airspeed == pytest.approx(speed, abs=1e-4)
    np.testing.assert_allclose(check.orbit.x0, res.x0, atol=1e-6)
    # The NLP's own means agree with the shooting cycle means.
    assert res.means["airspeed"] == pytest.approx(check.mean_airspeed, abs=1e-6)


def test_optimal_kinematics_lowers_positive_power_in_trim(model, default_trim):
    res = optimal_kinematics(model, objective="positive_power",
                             free=("C_h", "C_t", "phi_eta0", "delta_e"), elements=ELEMENTS,
                             guess=default_trim.orbit.x0, bounds={"delta_e": ELEVATOR_LIMITS})
    assert res.success
    check = res.verify()
    assert check.converged
    assert abs(check.mean_flight_path_angle_deg) < 1e-3  # level
    assert check.mean_airspeed == pytest.approx(default_trim.mean_airspeed, abs=1e-4)
    # Exact mean of max(P, 0) on the shooting orbit, against the default kinematics.
    assert check.mean_positive_power < default_trim.mean_positive_power - 0.02
    assert res.objective < res.values["initial_power"]


def test_scripted_trim_with_stability_and_path_constraints(model, default_trim):
    """The scripting API: level flight, a path constraint and |μ| <= 1.8 inside the NLP."""
    ocp = OrnithopterOCP(model, free=("delta_e", "C_h", "I_y"), means=("Xdot", "Zdot"),
                         elements=10, guess=default_trim.orbit.x0)
    assert default_trim.floquet.spectral_radius > 1.9
    ocp.subject_to(ocp.mean("Zdot") == 0)
    ocp.subject_to(ocp.path("airspeed") >= 5.0)
    ocp.stability_constraint(1.8)
    ocp.minimize(ocp.least_change())
    res = ocp.solve(ipopt_options={"hessian_approximation": "limited-memory"})
    check = res.verify()
    assert check.converged and abs(check.mean_flight_path_angle_deg) < 1e-3
    assert check.floquet.spectral_radius == pytest.approx(1.8, abs=1e-5)  # active, met


def test_infeasible_speed_raises_solver_error_with_ipopt_status(model, default_trim):
    tight = {"delta_e": (0.0, 0.1), "C_t": (0.4, 0.6)}
    with pytest.raises(SolverError) as err:
        level_flight_trim(model, speed=50.0, free=("delta_e", "C_t"), bounds=tight,
                          elements=10, guess=default_trim.orbit.x0,
                          ipopt_options={"max_iter": 60})
    status = err.value.status
    assert isinstance(status, str) and status != "Solve_Succeeded"
    assert status in str(err.value)


def test_bad_decision_parameter_names_raise_input_error(model):
    with pytest.raises(InputError, match="unknown parameter"):
        OrnithopterOCP(model, free=("delta_e", "elevator"))
    with pytest.raises(InputError, match="duplicate"):
        OrnithopterOCP(model, free=("delta_e", "delta_e"))
    with pytest.raises(InputError, match="no bounds"):
        OrnithopterOCP(model, free=("mass",))
    with pytest.raises(InputError, match="unknown output"):
        OrnithopterOCP(model, free=("delta_e",), means=("Zdot", "lift_to_drag"))
    with pytest.raises(InputError, match="outside its bounds"):
        OrnithopterOCP(model, free=("delta_e",), init={"delta_e": 1.0})
    with pytest.raises(InputError, match="bounds"):
        OrnithopterOCP(model, free=("delta_e",), bounds={"delta_e": (0.2, 0.1)})
    with pytest.raises(InputError, match="objective"):
        optimal_kinematics(model, objective="lift")
    with pytest.raises(InputError, match="speed"):
        level_flight_trim(model, speed=-3.0)


def test_multiplier_residuals_are_relative_root_errors():
    lam = np.asarray(PAPER["multipliers"])
    rng = np.random.default_rng(1)
    v = rng.standard_normal((4, 4))

    def matrix(mu):
        a = np.zeros((4, 4))
        a[0, 0], a[3, 3] = mu[0].real, mu[3].real
        a[1:3, 1:3] = [[mu[1].real, mu[1].imag], [-mu[1].imag, mu[1].real]]
        return v @ a @ np.linalg.inv(v)

    assert np.max(np.abs(multiplier_residuals(charpoly_coefficients(matrix(lam)), lam))) < 1e-12
    moved = lam * np.array([1.001, 1.0, 1.0, 0.998])
    r = multiplier_residuals(charpoly_coefficients(matrix(moved)), lam)
    np.testing.assert_allclose(r, [1e-3, 0.0, 0.0, -2e-3], atol=2e-5)
    d = multiplier_distances(lam[::-1], lam)
    assert max(x["relative_distance"] for x in d) < 1e-15
    with pytest.raises(InputError, match="conjugate"):
        multiplier_residuals(np.ones(4), [1.0, 0.5 + 0.1j, 0.3])


def test_problem_file_keeps_its_layout(problem, tmp_path):
    new = {"I_y": 4.2e-3, "C_h": math.radians(27.5), "delta_e": math.radians(4.25),
           "C_D0": problem.aero.C_D0}  # unchanged: not rewritten
    out = tmp_path / "p.toml"
    changed = write_problem_file(problem, new, out, note="test", header=["a line"],
                                 name="copy")
    assert sorted(changed) == ["C_h", "I_y", "delta_e"]
    pr = load_problem(out)
    assert pr.name == "copy"
    assert pr.vehicle.I_y == pytest.approx(4.2e-3)
    assert pr.kinematics.values["C_h"] == pytest.approx(math.radians(27.5))
    assert pr.source_of("I_y") == "calibrated" and pr.source_of("C_h") == "calibrated"
    assert pr.source_of("C_D0") == problem.source_of("C_D0")
    def body(text):  # everything but the header block
        return [ln for ln in text.splitlines()
                if not ln.startswith(("# Orbit of this file", "#   "))]

    old_text = open(problem.path, encoding="utf-8").read()
    new_text = out.read_text(encoding="utf-8")
    old_body, new_body = body(old_text), body(new_text)
    assert len(new_body) == len(old_body)
    diff = [i for i, (a, b) in enumerate(zip(old_body, new_body, strict=True)) if a != b]
    assert len(diff) == 4  # [meta].name and the three changed values
    assert "# Orbit of this file" in new_text and "#   a line" in new_text


def test_bounds_file(tmp_path):
    f = tmp_path / "b.toml"
    f.write_text('[optimize]\nfree = ["delta_e", "frequency"]\n[optimize.bounds]\n'
                 'delta_e = { lower = -5, upper = 10, unit = "deg" }\n'
                 'frequency = { lower = 4, upper = 6, unit = "Hz", source = "assumed" }\n')
    spec = load_optimize_spec(f)
    assert spec.free == ("delta_e", "frequency")
    assert spec.bounds["delta_e"] == pytest.approx((math.radians(-5), math.radians(10)))
    f.write_text('[optimize.bounds]\ndelta_e = { lower = 5, upper = 1, unit = "deg" }\n')
    with pytest.raises(InputError, match="delta_e"):
        load_optimize_spec(f)
    f.write_text('[optimize.bounds]\ndelta_e = { lower = 1, upper = 5, unit = "furlong" }\n')
    with pytest.raises(InputError, match="unit"):
        load_optimize_spec(f)


def test_bounds_in_a_unit_of_another_dimension_name_the_key(problem, tmp_path):
    f = tmp_path / "b.toml"
    # I_y is an inertia: a bound in degrees is an error naming the key, with or without the
    # problem to check against.
    f.write_text('[optimize.bounds]\nI_y = { lower = 1, upper = 5, unit = "deg" }\n')
    for pr in (None, problem):
        with pytest.raises(ProblemFileError, match=r"\[optimize.bounds\]\.I_y\.unit.*inertia"):
            load_optimize_spec(f, pr)
    f.write_text('[optimize.bounds]\ndelta_e = { lower = 1, upper = 5, unit = "cm" }\n')
    with pytest.raises(ProblemFileError, match="delta_e.*angle"):
        load_optimize_spec(f)
    f.write_text('[optimize.bounds]\nelevator = { lower = 1, upper = 5, unit = "deg" }\n')
    with pytest.raises(ProblemFileError, match="unknown parameter 'elevator'"):
        load_optimize_spec(f, problem)
    # Every unit of the right dimension converts with the same factor as in a problem file:
    # 1 g cm² = 1e-7 kg m², 1 rad = 1 rad, harmonic coefficients are angles.
    f.write_text('[optimize.bounds]\nI_y = { lower = 5e3, upper = 1e5, unit = "g*cm^2" }\n'
                 'delta_e = { lower = -0.1, upper = 0.2, unit = "rad" }\n'
                 'phi_cos_2 = { lower = -10, upper = 10, unit = "deg" }\n')
    spec = load_optimize_spec(f)
    assert spec.bounds["I_y"] == pytest.approx((5e-4, 1e-2), rel=1e-12)
    assert spec.bounds["delta_e"] == pytest.approx((-0.1, 0.2), rel=1e-12)
    assert spec.bounds["phi_cos_2"] == pytest.approx((-math.pi / 18, math.pi / 18), rel=1e-12)


def test_problem_files_and_bounds_files_share_one_unit_table(problem_path, tmp_path):
    # The same inertia written in g*cm^2 in a problem file reads as in a bounds file.
    text = problem_path.read_text(encoding="utf-8")
    pr0 = load_problem(problem_path)
    i_y = pr0.vehicle.I_y
    old = next(ln for ln in text.splitlines() if ln.lstrip().startswith("I_y"))
    new = f'I_y = {{ value = {i_y * 1e7!r}, unit = "g*cm^2", source = "assumed" }}'
    p = tmp_path / "p.toml"
    p.write_text(text.replace(old, new), encoding="utf-8")
    assert load_problem(p).vehicle.I_y == pytest.approx(i_y, rel=1e-14)
    b = tmp_path / "b.toml"
    b.write_text(f'[optimize.bounds]\nI_y = {{ lower = {i_y * 1e7!r}, upper = '
                 f'{2 * i_y * 1e7!r}, unit = "g*cm^2" }}\n')
    assert load_optimize_spec(b).bounds["I_y"][0] == pytest.approx(i_y, rel=1e-14)


def test_nlp_discretization_objects_strings_and_old_keywords():
    assert nlp_discretization(None) == NLP_COLLOCATION == Collocation(elements=40, degree=4)
    assert nlp_discretization("collocation") == NLP_COLLOCATION
    # The NLPs' shooting default is RK4 x 4 on 20 segments (today's numbers).
    assert nlp_discretization("shooting") == Shooting(segments=20, integrator="rk4", steps=4)
    assert NLP_SHOOTING.steps_per_segment == 4
    assert nlp_discretization(None, elements=10) == Collocation(elements=10, degree=4)
    assert nlp_discretization(None, default=CALIBRATION_COLLOCATION) == Collocation(elements=20)
    mine = Shooting(segments=8)
    assert nlp_discretization(mine) is mine
    assert nlp_discretization("shooting", segments=10).segments == 10
    with pytest.raises(InputError, match="elements"):
        nlp_discretization("shooting", elements=10)
    with pytest.raises(InputError, match="segments"):
        nlp_discretization(Collocation(), segments=10)
    with pytest.raises(InputError, match="discretization"):
        nlp_discretization("multiple-shooting")


def test_cli_optimize_writes_problem_and_figure(problem_path, tmp_path, capsys):
    import orni_casadi.ornithopter.cli_optimize  # noqa: F401  (registers the commands)
    from orni_casadi.cli import main

    code = main(["optimize", str(problem_path), "--objective", "power", "--out",
                 str(tmp_path), "--free", "C_h,C_t,delta_e", "--elements", "10", "--json",
                 "--quiet"])
    assert code == 0
    res = json.loads(capsys.readouterr().out)
    assert res["success"]
    # Values are reported in the problem file's units (the shared unit table) and in SI.
    c_h = res["optimal"]["C_h"]
    assert c_h["unit"] == "deg" and c_h["value"] == pytest.approx(math.degrees(c_h["si"]))
    opt, base = res["optimal_trim"], res["default_trim"]
    assert opt["mean_positive_power"] < base["mean_positive_power"]
    assert abs(opt["mean_flight_path_angle_deg"]) < 1e-3
    pr = load_problem(tmp_path / f"{load_problem(problem_path).name}_optimal.toml")
    assert pr.source_of("C_t") == "calibrated"
    assert (tmp_path / "kinematics_power.png").stat().st_size > 10_000
    assert (tmp_path / "optimize.json").exists()
