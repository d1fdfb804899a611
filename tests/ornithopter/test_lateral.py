"""The six-degree-of-freedom ornithopter: symmetric flight, lateral modes, turning trims.

References are independent of the code under test: the four-state model for symmetric
flight, Liouville's formula integrated by scipy, central finite differences, textbook
approximations of the lateral modes with derivatives worked by hand, the level-turn force
balance and the mirror image.
"""

from __future__ import annotations

import copy
import json
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from orni_casadi import cli
from orni_casadi.cli import main
from orni_casadi.errors import InputError
from orni_casadi.ornithopter.commands.turn import TURN
from orni_casadi.ornithopter.flight.lateral_control import (
    design_lateral_lqr,
    export_lateral_c,
    lateral_perturbation_run,
    turn_entry,
)
from orni_casadi.ornithopter.flight.trim import trim
from orni_casadi.ornithopter.flight.turn import (
    cycle_means6,
    lateral_stability,
    symmetric_trim,
    turn,
)
from orni_casadi.ornithopter.model.params import load_problem, parse_problem
from orni_casadi.ornithopter.model.vehicle6 import (
    LATERAL,
    LONGITUDINAL,
    Ornithopter6,
    embed_longitudinal,
    mirror_state,
)

ROOT = Path(__file__).resolve().parents[2]
RATE = np.radians(20.0)


@pytest.fixture(scope="module")
def model6(problem):
    return Ornithopter6(problem)


@pytest.fixture(scope="module")
def trim4(model):
    tr = trim(model)
    assert tr.converged
    return tr


@pytest.fixture(scope="module")
def sym(model6, trim4):
    orb = symmetric_trim(model6, trim4)
    assert orb.converged
    return orb


@pytest.fixture(scope="module")
def right_turn(model6, sym):
    tu = turn(model6, RATE, start=sym, rate_tol=1e-12, tol=1e-12)
    assert tu.converged, tu.message
    return tu


@pytest.fixture(scope="module")
def jacobian(model6):
    return ca.Function("jac6", [model6.t, model6.x, model6.p],
                       [ca.jacobian(model6.rhs(model6.t, model6.x, model6.p), model6.x)])


# ---------------------------------------------------------------------------- symmetric flight
def test_symmetric_vector_field_is_the_longitudinal_one(model, model6):
    rng = np.random.default_rng(3)
    for _ in range(5):
        t = rng.uniform(0.0, model.period)
        x4 = np.array([6.5, 0.6, 0.0, 0.05]) + rng.normal(0.0, [0.5, 0.3, 1.0, 0.1])
        f4 = np.array(model.rhs(t, x4, model.p_values)).ravel()
        f6 = np.array(model6.rhs(t, embed_longitudinal(x4), model6.p_values)).ravel()
        assert np.allclose(f6[list(LONGITUDINAL)], f4, rtol=1e-12, atol=1e-12)
        assert np.max(np.abs(f6[list(LATERAL)])) <= 1e-12 * max(1.0, np.abs(f4).max())


def test_symmetric_monodromy_decouples_into_the_longitudinal_block(model6, trim4, sym):
    """The longitudinal block equals the four-state model's monodromy to 1e-8; the coupling
    blocks vanish to 1e-10 (measured: 1e-15 and 5e-16)."""
    stab = lateral_stability(model6, sym)
    M4 = trim4.orbit.monodromy_at(0)
    assert np.max(np.abs(stab.longitudinal_block - M4)) <= 1e-8
    assert stab.coupling <= 1e-10
    mu = np.sort_complex(np.linalg.eigvals(stab.longitudinal_block))
    assert np.allclose(mu, np.sort_complex(trim4.floquet.multipliers), atol=1e-8)


def test_lateral_modes_are_named_by_their_eigenvectors(model6, sym):
    stab = lateral_stability(model6, sym)
    names = [m.name for m in stab.modes]
    assert names == ["roll", "spiral", "Dutch roll", "Dutch roll"]
    roll, spiral, dutch = stab.modes[0], stab.modes[1], stab.modes[2]
    # roll: rate dominant; spiral: bank dominant; Dutch roll: sideslip and yaw, oscillatory
    assert np.argmax(np.abs(roll.shape)) == 1 and np.argmax(np.abs(spiral.shape)) == 3
    assert abs(dutch.multiplier.imag) > 0.1
    assert abs(dutch.shape[0]) + abs(dutch.shape[2]) > abs(dutch.shape[1])
    # the frozen airplane has the same three modes, and a stable roll subsidence
    assert sorted(m.name for m in stab.frozen) == sorted(names)
    assert stab.frozen[0].exponent.real < -10.0
    text = stab.table()
    assert "Dutch roll" in text and "frozen airplane" in text


# ---------------------------------------------------------------------------- AD and Liouville
def test_ad_jacobian_matches_finite_differences(model6, jacobian, fd_jac):
    x = np.array([6.5, 0.3, 0.8, 0.2, 0.1, -0.3, 0.2, 0.05])
    p = model6.params(delta_r=0.05, differential_amplitude=0.04, differential_twist=-0.03)
    for t in (0.013, 0.11):
        ad = np.array(jacobian(t, x, p))
        fd = fd_jac(lambda z, t=t: np.array(model6.rhs(t, z, p)).ravel(), x, 1e-6)
        assert np.max(np.abs(ad - fd)) <= 1e-6 * np.max(np.abs(ad))


def test_liouville_identity_on_a_turn(model6, jacobian, right_turn):
    """det M = exp ∫ tr A dt over one period of the turn (all eight states, coupled)."""
    orb = right_turn.orbit
    p = orb.p_values
    rhs = model6.rhs

    def aug(t, y):
        f = np.array(rhs(t, y[:8], p)).ravel()
        return np.r_[f, np.trace(np.array(jacobian(t, y[:8], p)))]

    sol = solve_ivp(aug, (orb.t0, orb.t0 + orb.period), np.r_[orb.x0, 0.0], method="DOP853",
                    rtol=1e-12, atol=1e-12)
    sign, logdet = np.linalg.slogdet(orb.monodromy_at(0))
    assert sign > 0
    assert abs(logdet - sol.y[8, -1]) <= 1e-6 * abs(sol.y[8, -1])
    assert np.max(np.abs(sol.y[:8, -1] - orb.x0)) <= 1e-8  # and it is periodic


# ---------------------------------------------------------------------------- textbook modes
def _frozen_lateral(model6, jacobian, sym, phi0=None):
    means = cycle_means6(model6, sym)
    p = model6.frozen_params(sym.p_values)
    if phi0 is not None:
        p[model6.param_names.index("phi0")] = phi0
    A = np.array(jacobian(0.0, means["state_mean"], p))
    return means, np.linalg.eigvals(A[np.ix_(list(LATERAL), list(LATERAL))])


def _hand(model6, U):
    v = model6.values()
    rho, c, R = v["rho"], v["wing_area"] / v["span"], 0.5 * v["span"]
    # roll damping of two strip wings: dF_n/dw = -rho c U (C_T + C_D0/2) at small angles,
    # w = P r on each strip; apparent roll inertia of the plates 2 ∫ (pi rho c^2/4) r^2 dr
    L_p = -2.0 * rho * c * U * (v["C_T"] + 0.5 * v["C_D0"]) * R**3 / 3.0
    I_x = v["I_x"] + 2.0 * (np.pi * rho * c**2 / 4.0) * R**3 / 3.0
    # the fin's weathercock stiffness: Helmbold's slope of its aspect ratio, arm |x_f|
    ar = v["fin_span"]**2 / v["fin_area"]
    k = 2.0
    a_f = 2.0 * np.pi * ar / (np.sqrt(ar**2 + k**2) + k)
    N_beta = 0.5 * rho * U**2 * v["fin_area"] * a_f * abs(v["x_f"])
    return L_p / I_x, np.sqrt(N_beta / v["I_z"])


@pytest.mark.parametrize("dihedral", ["zero", "trim"])
def test_frozen_roll_subsidence_is_L_p_over_I_x(model6, jacobian, sym, dihedral):
    """Measured: -61.4 /s (no dihedral) and -61.6 /s (18.4 deg) against -62.2 /s by hand."""
    means, lam = _frozen_lateral(model6, jacobian, sym, 0.0 if dihedral == "zero" else None)
    roll = lam[np.argmin(lam.real)]
    ref, _ = _hand(model6, means["state_mean"][0])
    assert abs(roll.imag) < 1e-9 and abs(roll.real - ref) <= 0.10 * abs(ref)


def test_frozen_dutch_roll_without_dihedral_is_the_fin_weathercock(model6, jacobian, sym):
    """With flat wings the Dutch roll's natural frequency is sqrt(N_beta / I_z) of the fin
    (measured 4.45 rad/s against 4.29 by hand). With the trim's 18 deg dihedral the wings'
    yaw moment in sideslip and the roll coupling move it to 5.1 rad/s: the textbook reading
    holds for the flat wing only."""
    means, lam = _frozen_lateral(model6, jacobian, sym, 0.0)
    pair = lam[np.abs(lam.imag) > 1e-6]
    assert pair.size == 2
    _, ref = _hand(model6, means["state_mean"][0])
    assert abs(abs(pair[0]) - ref) <= 0.10 * ref


# ---------------------------------------------------------------------------- turns
def test_turn_heading_advances_by_the_rate(model6, right_turn):
    tu = right_turn
    assert abs(tu.mean_turn_rate - RATE) <= 1e-11
    assert abs(tu.heading_advance - RATE * tu.orbit.period) <= 1e-11
    # integrate the heading independently over one period
    orb = tu.orbit
    sol = solve_ivp(lambda t, y: np.array(model6.full_rhs(t, y, orb.p_values)).ravel(),
                    (orb.t0, orb.t0 + orb.period), np.r_[orb.x0, 0.0, 0.0, 0.0, 0.0],
                    method="DOP853", rtol=1e-12, atol=1e-12)
    assert abs(sol.y[8, -1] - RATE * orb.period) <= 1e-8
    assert tu.mean_bank > 0.1 and tu.valid and tu.delta_r < 0  # right turn: rudder right


def test_coordinated_turn_obeys_the_level_turn_relation(model6, sym, right_turn):
    """tan Phi = V psi_dot / g: 0.9 % with zero mean side force (sideslip 0.6 deg); the
    rudder-only turn (sideslip 0.34 deg) carries the fin's yaw-damping side force and is off
    by 5.4 %, 1.5 % once that side force is counted."""
    tu = turn(model6, RATE, start=sym, coordinate="side_force")
    assert tu.converged and abs(tu.side_load_factor) <= 1e-9
    assert abs(np.degrees(tu.mean_sideslip)) < 1.0
    assert tu.turn_relation_error() <= 0.02
    assert right_turn.turn_relation_error(side_force=True) <= 0.02
    assert right_turn.turn_relation_error() <= 0.10


def test_left_turn_is_the_mirror_image_of_the_right_turn(model6, sym, right_turn):
    left = turn(model6, -RATE, start=sym, rate_tol=1e-12, tol=1e-12)
    assert left.converged
    assert np.max(np.abs(mirror_state(right_turn.orbit.nodes) - left.orbit.nodes)) <= 1e-10
    assert abs(left.delta_r + right_turn.delta_r) <= 1e-10
    assert np.allclose(np.sort_complex(left.multipliers),
                       np.sort_complex(right_turn.multipliers), atol=1e-8)


# ---------------------------------------------------------------------------- lateral LQR
def test_lateral_lqr_holds_a_banked_sideslipping_start(model6, sym):
    """Symmetric trim: the lateral loop alone (rudder, differential twist) damps the Dutch
    roll (|mu| 0.79 -> 0.30); the whole design holds the longitudinally unstable vehicle, and
    the nonlinear vehicle returns from V + 0.3 m/s and a 5 deg bank (the open loop departs)."""
    d = design_lateral_lqr(model6, sym)
    assert np.max(np.abs(d.closed_loop_multipliers)) < 1.0 < np.max(np.abs(
        d.open_loop_multipliers))
    dutch_open = np.abs(d.lateral_open[np.abs(d.lateral_open.imag) > 1e-6]).max()
    dutch_closed = np.abs(d.lateral_closed[np.abs(d.lateral_closed.imag) > 1e-6]).max()
    assert dutch_closed < 0.5 * dutch_open
    dx = np.zeros(8)
    dx[1], dx[6] = 0.3, np.radians(5.0)
    run = lateral_perturbation_run(d, dx, periods=20)
    assert not run.diverged and run.final_error < 1e-4
    assert lateral_perturbation_run(d, dx, periods=20, closed_loop=False).final_error > 1.0


def test_lateral_c_export_is_written(model6, sym, tmp_path):
    d = design_lateral_lqr(model6, sym)
    dx = np.zeros(8)
    dx[1] = 0.3
    res = export_lateral_c(d, tmp_path / "c", perturbation=dx, periods=2)
    names = {Path(f).name for f in res.files}
    assert {"ornithopter6.c", "ornithopter6.h", "ornithopter6_controller.c", "example.c",
            "Makefile", "manifest.json"} <= names
    manifest = json.loads((tmp_path / "c" / "manifest.json").read_text())
    assert "ornithopter6_rhs" in json.dumps(manifest)
    header = (tmp_path / "c" / "ornithopter6_controller.c").read_text()
    assert "delta_r" in header or "ornithopter6_controller_step" in header


def test_lateral_lqr_on_a_turn_captures_the_vehicle_from_level_flight(model6, sym,
                                                                      right_turn):
    """Turn entry: from the symmetric trim under the turn's periodic LQR (measured: captured
    to 1 % in 1.9 s, rudder peak 9.7 deg, no saturation)."""
    d = design_lateral_lqr(model6, right_turn.orbit)
    assert np.max(np.abs(d.closed_loop_multipliers)) < 1.0
    te = turn_entry(d, sym, periods=30)
    assert te.final_error < 1e-4 * te.initial_error and te.saturated_fraction == 0.0
    assert te.capture_time < 4.0 and te.peak_inputs["delta_r"] < np.radians(25.0)


# ---------------------------------------------------------------------------- problem files
def _doc():
    return copy.deepcopy(dict(load_problem(ROOT / "problems" / "dietl_garcia_2008.toml").document))


def test_problem_file_fin_table_is_checked(problem):
    lat = problem.lateral
    assert lat is not None and lat.fin_area == pytest.approx(0.008)
    assert problem.source_of("fin_area") == "assumed"
    assert "fin_area" not in problem.param_names()  # not a longitudinal parameter
    doc = _doc()
    del doc["fin"]
    with pytest.raises(InputError, match=r"\[fin\]"):
        parse_problem(doc)
    doc = _doc()
    doc["fin"]["delta_r"]["value"] = 40.0
    with pytest.raises(InputError, match=r"\[fin\]\.delta_r"):
        parse_problem(doc)
    doc = _doc()
    doc["lateral"]["I_xz"]["value"] = 0.01
    with pytest.raises(InputError, match=r"\[lateral\]\.I_xz"):
        parse_problem(doc)


def test_six_dof_model_needs_the_lateral_tables():
    pr = load_problem(ROOT / "problems" / "dietl_garcia_2008_delaurier.toml")
    with pytest.raises(InputError, match=r"\[lateral\]"):
        Ornithopter6(pr)


# ---------------------------------------------------------------------------- command
def test_orni_turn_json(capsys, monkeypatch):
    # in-process, whether or not the installed metadata has the entry point yet
    monkeypatch.setattr(cli, "_COMMANDS", dict(cli._COMMANDS))
    cli.register("turn", TURN.setup, TURN.run)
    problem = str(ROOT / "problems" / "dietl_garcia_2008.toml")
    code = main(["turn", problem, "--rate", "-15", "--json", "--quiet", "--lqr"])
    res = json.loads(capsys.readouterr().out)
    assert code == 0 and res["converged"] and res["valid"] is True
    assert abs(res["mean_turn_rate_deg_s"] + 15.0) < 1e-6
    assert res["mean_bank_deg"] < 0 and res["mean_speed"] > 5
    assert abs(res["mean_sideslip_deg"]) < 1.0 and len(res["multipliers"]) == 4
    assert max(np.hypot(*m) for m in res["multipliers"]) < 1.0
    assert res["lqr"]["closed_loop_spectral_radius"] < 1.0
    assert main(["turn", problem, "--rate", "1e9", "--quiet"]) == 2


def test_orni_turn_failure_leaves_stdout_to_the_json(capsys, monkeypatch):
    """A longitudinal trim that does not converge: exit 1, the reason on stderr, nothing on
    stdout (where --json writes)."""
    from types import SimpleNamespace

    from orni_casadi.ornithopter.flight import trim as trim_module

    monkeypatch.setattr(cli, "_COMMANDS", dict(cli._COMMANDS))
    cli.register("turn", TURN.setup, TURN.run)
    monkeypatch.setattr(trim_module, "trim", lambda model: SimpleNamespace(
        converged=False, orbit=SimpleNamespace(message="singular Newton matrix")))
    problem = str(ROOT / "problems" / "dietl_garcia_2008.toml")
    assert main(["turn", problem, "--rate", "30", "--json", "--quiet"]) == 1
    cap = capsys.readouterr()
    assert cap.out == ""
    assert "longitudinal trim did not converge: singular Newton matrix" in cap.err
