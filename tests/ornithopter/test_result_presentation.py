"""Ornithopter results read well in a notebook: one-line reprs, a text summary, an HTML table."""

from __future__ import annotations

import numpy as np
import pytest

from orni_casadi.ornithopter.analysis import free_flight, trim
from orni_casadi.ornithopter.sting import sting_run


@pytest.fixture(scope="module")
def tr(model):
    out = trim(model)
    assert out.converged
    return out


def _one_line(text: str, limit: int = 150) -> None:
    assert "\n" not in text and len(text) <= limit, text
    assert "array(" not in text and "[[" not in text, text


def test_trim_repr_is_one_line_status_first(tr):
    text = repr(tr)
    _one_line(text)
    assert text.startswith("Trim(converged, ")
    assert f"T={tr.orbit.period:.5g} s" in text and "20 segments" in text
    assert f"rho={tr.floquet.spectral_radius:.4g}" in text


def test_failed_trim_says_so_first(model):
    bad = trim(model, max_iter=1, guess=[3.0, 1.0, 0.0, 0.3])
    assert not bad.converged
    text = repr(bad)
    _one_line(text)
    assert text.startswith("Trim(FAILED: ")
    assert str(bad).splitlines()[0].startswith(f"Trim of {model.problem.name}: FAILED")
    assert "<table" not in bad._repr_html_()


def test_trim_str_is_the_modal_table_and_the_cycle_means(tr):
    text = str(tr)
    assert tr.floquet.table() in text  # the modal table, row for row
    assert f"mean airspeed {tr.mean_airspeed:.5g} m/s" in text
    assert f"mean flight-path angle {tr.mean_flight_path_angle_deg + 0.0:+.4f} deg" in text
    assert f"mean power {tr.mean_power:.4g} W" in text


def test_trim_html_has_one_row_per_mode(tr):
    html = tr._repr_html_()
    assert html.count("<tr>") == 1 + len(tr.floquet.multipliers)  # header + modes
    mu = tr.floquet.multipliers[0]
    assert f"{mu.real:.6g}" in html and "real-unstable" in html


def test_array_results_compare_by_identity(tr):
    # eq=False: comparing results never evaluates arrays elementwise.
    assert tr == tr and tr != trim(tr.model, guess=tr.orbit.x0)
    assert isinstance(hash(tr), int)


def test_free_flight_and_sting_reprs(tr, model):
    ff = free_flight(tr, duration=0.5)
    _one_line(repr(ff))
    assert repr(ff).startswith("FreeFlight(") and f"{ff.t.size} samples" in repr(ff)
    run = sting_run(model, 6.0, samples=16)
    _one_line(repr(run))
    assert f"mean lift {run.mean_lift:.4g} N" in repr(run)
    assert np.isfinite(run.mean_lift)


def test_optimum_calibration_and_lqr_reprs():
    from types import SimpleNamespace

    from orni_casadi.ornithopter.feedback import LQRDesign
    from orni_casadi.ornithopter.nlp import OrnithopterOptimum
    from orni_casadi.ornithopter.tasks import Calibration

    opt = OrnithopterOptimum(
        model=None, free={"delta_e": 0.05, "C_h": 0.5}, initial={}, params={}, means={},
        x0=np.zeros(4), period=0.2, objective=1.25, initial_objective=2.5,
        status="Solve_Succeeded", success=True, iterations=7, constraint_violation=1e-12,
        solve_time=1.0, setup_time=0.5, ocp=None)
    text = repr(opt)
    _one_line(text)
    assert text.startswith("OrnithopterOptimum(Solve_Succeeded, 7 iterations")
    assert "delta_e=0.05" in text and "from 2.5" in text
    cal = Calibration(optimum=opt, trim=None, multipliers=np.ones(4, complex),
                      distances=[{"relative_distance": 2e-6}, {"relative_distance": 7e-6}],
                      mean_flight_path_angle_deg=0.25)
    _one_line(repr(cal))
    assert repr(cal).startswith("Calibration(Solve_Succeeded") and "7e-06" in repr(cal)
    design = LQRDesign(trim=None, spec=SimpleNamespace(inputs=("delta_e", "C_t")), lin=None,
                       lqr=SimpleNamespace(K=np.zeros((20, 2, 4))),
                       open_loop_multipliers=np.array([1.98, 0.5]),
                       closed_loop_multipliers=np.array([0.55, 0.1]))
    _one_line(repr(design))
    assert repr(design).startswith("LQRDesign(stabilised") and "20x2x4" in repr(design)
