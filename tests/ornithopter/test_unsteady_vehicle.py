"""The unsteady vehicle (``[aero].model = "wang-unsteady"``): its states, its loads against the
quasi-steady model's, the energy balance with the wake states, the trim and its labelled modes."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from orni_casadi.errors import InputError
from orni_casadi.ornithopter import Ornithopter, load_problem, parse_problem, trim

ROOT = Path(__file__).resolve().parents[2]
FILE = ROOT / "problems" / "dietl_garcia_2008_unsteady.toml"


@pytest.fixture(scope="module")
def problem():
    return load_problem(FILE)


@pytest.fixture(scope="module")
def model(problem):
    return Ornithopter(problem)


@pytest.fixture(scope="module")
def stall_model(problem):
    return Ornithopter(dataclasses.replace(
        problem, aero=dataclasses.replace(problem.aero, dynamic_stall=True)))


@pytest.fixture(scope="module")
def quasi_steady(problem):
    return Ornithopter(dataclasses.replace(
        problem, aero=dataclasses.replace(problem.aero, model="wang")))


def test_states(model, stall_model):
    n = model.quadrature_points
    assert model.n_x == 4 + 2 * (n + 1) == model.system.n_x
    assert model.state_names[:4] == ("U", "W", "Q", "Theta")
    assert model.state_kinds.count("wake") == 2 * (n + 1)
    assert stall_model.n_x == model.n_x + n + 1
    assert stall_model.state_kinds[-1] == "stall" and stall_model.state_names[-1] == "sep_tail"
    assert "stall_tau1" in stall_model.param_names and "stall_tau1" not in model.param_names


def test_problem_file_refusals():
    text = FILE.read_text(encoding="utf-8")
    with pytest.raises(InputError, match=r"\[aero\].dynamic_stall"):
        parse_problem_text(text.replace('model = "wang-unsteady"', 'model = "wang"')
                           .replace("dynamic_stall = false", "dynamic_stall = true"))
    with pytest.raises(InputError, match=r"\[aero\].dynamic_stall"):
        parse_problem_text(text.replace("dynamic_stall = false", 'dynamic_stall = "yes"'))
    lines = [ln for ln in text.splitlines() if not ln.startswith("stall_tau1")]
    with pytest.raises(InputError, match=r"\[aero\].stall_tau1"):
        parse_problem_text("\n".join(lines).replace("dynamic_stall = false",
                                                    "dynamic_stall = true"))


def parse_problem_text(text: str):
    import tomllib

    return parse_problem(tomllib.loads(text), label="unsteady.toml")


def _states(model, rng, k=5):
    x4 = np.array([6.8, 0.4, -0.8, 0.05]) + rng.normal(scale=[0.3, 0.2, 0.5, 0.05], size=(k, 4))
    t = rng.uniform(0.0, model.period, k)
    return t, x4


def test_wake_at_its_equilibrium_gives_the_quasi_steady_loads(model, quasi_steady):
    # With every wake state at the quasi-steady circulation (steady flow's wake), the lagged
    # circulation is the quasi-steady one: loads, power, accelerations all the same.
    rng = np.random.default_rng(0)
    for t, x4 in zip(*_states(model, rng), strict=True):
        x = model.extend_state(x4, t)
        a = np.concatenate([np.asarray(v).ravel() for v in model.loads(t, x, model.p_values)])
        b = np.concatenate([np.asarray(v).ravel()
                            for v in quasi_steady.loads(t, x4, quasi_steady.p_values)])
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)
        f = np.asarray(model.rhs(t, x, model.p_values)).ravel()
        f0 = np.asarray(quasi_steady.rhs(t, x4, quasi_steady.p_values)).ravel()
        np.testing.assert_allclose(f[:4], f0, rtol=1e-12, atol=1e-12)
        # the wake states relax towards Γ_qs: at it they do not move
        np.testing.assert_allclose(f[4:], 0.0, atol=1e-12)


def test_energy_balance_with_wake_and_stall_states(stall_model):
    # dE/dt = aero power + actuator power at any state, the aerodynamic states anywhere.
    m = stall_model
    rng = np.random.default_rng(1)
    for t, x4 in zip(*_states(m, rng), strict=True):
        x = m.extend_state(x4, t)
        x[4:] += rng.normal(scale=0.05, size=m.n_x - 4)
        _, de, pa = (float(v) for v in m.energy(t, x, m.p_values))
        pw = float(m.power(t, x, m.p_values)[0])
        assert de == pytest.approx(pa + pw, rel=1e-9, abs=1e-9)


def test_mean_power_is_the_work_of_the_forces_on_the_trim(model):
    tr = trim(model)
    assert tr.converged
    orb = tr.orbit
    t, x = orb.trajectory(16)
    e = np.array([[float(v) for v in model.energy(ti, xi, orb.p_values)] for ti, xi
                  in zip(t, x, strict=True)])
    pw = np.array([float(model.power(ti, xi, orb.p_values)[0]) for ti, xi
                   in zip(t, x, strict=True)])
    T = orb.period
    # Over the cycle the kinetic energy returns and the potential energy changes by
    # m g ΔZ: mean(dE/dt) = mean aero power + mean actuator power.
    mean = lambda y: np.trapezoid(y, t) / T  # noqa: E731
    assert mean(e[:, 1]) == pytest.approx(mean(e[:, 2]) + mean(pw), abs=1e-6)
    assert mean(pw) == pytest.approx(tr.mean_power, rel=1e-6)
    # the unsteady cycle's modes: three rigid-body modes among the leading ones, the rest
    # wake modes, labelled
    shares = tr.mode_shares
    assert [s.label for s in shares[:3]] == ["rigid"] * 3
    assert sum(s.label == "wake" for s in shares) >= model.n_x - 5
    table = tr.modal_table()
    assert "states" in table.splitlines()[0] and "wake" in table


def test_sting_with_both_models(model, quasi_steady):
    # Fig. 2's setting: the body held fixed; the unsteady model's wake states run to their
    # periodic response. The wake's lag lowers the lift's swing (|C(k)| < 1).
    from orni_casadi.ornithopter import sting_run

    a = np.radians(3.0)
    qs = sting_run(quasi_steady, 6.73, angle_of_attack=a)
    us = sting_run(model, 6.73, angle_of_attack=a)
    assert us.aero_model == "wang-unsteady" and qs.aero_model == "wang"
    ratio = np.ptp(us.lift) / np.ptp(qs.lift)
    assert 0.6 < ratio < 0.9
    # periodic: two sampled periods agree
    us2 = sting_run(model, 6.73, angle_of_attack=a, periods=2, samples=100)
    np.testing.assert_allclose(us2.lift[:100], us2.lift[100:], atol=1e-6 * np.ptp(us.lift))
