"""Results for people: one-line reprs, the modal table as str and HTML, comparable results."""

from __future__ import annotations

import numpy as np
import pytest

import orni_casadi as oc


@pytest.fixture(scope="module")
def vdp_results(vdp):
    orb = oc.find_periodic_orbit(vdp, [2.0, 0.0], period=6.5)
    col = oc.find_periodic_orbit_collocation(vdp, [2.0, 0.0], period=6.5)
    return orb, col, oc.floquet(orb)


def test_one_line_reprs(vdp_results, forced_lti):
    orb, col, fl = vdp_results
    for obj, start in ((orb, "PeriodicOrbit(converged, T=6.66329, 20 segments rk8×8, |r|="),
                       (col, "CollocationOrbit(converged, T=6.66329, 40 elements legendre"),
                       (fl, "FloquetResult(stable, rho=")):
        text = repr(obj)
        assert text.startswith(start) and "\n" not in text and len(text) <= 150, text
    assert repr(orb).endswith(f"{orb.iterations} iterations)")
    failed = oc.find_periodic_orbit(orb.system, [2.0, 0.0], period=6.5, max_iter=1)
    assert repr(failed).startswith("PeriodicOrbit(NOT converged")
    # Periodic LQR on a 20-step linearisation: no arrays in the repr.
    system = forced_lti[0]
    lti = oc.find_periodic_orbit(system, np.zeros(3))
    n_seg = lti.segments
    res = oc.periodic_lqr(lti.segment_matrices, np.tile(np.eye(3)[:, :1], (n_seg, 1, 1)),
                          np.eye(3), np.eye(1))
    text = repr(res)
    assert text.startswith("PeriodicLQRResult(converged, N=20") and len(text) <= 150, text
    assert "[" not in text
    eq = oc.averaged_equilibrium(system, np.zeros(3))
    for obj in (eq, orb.report, oc.product_eigenvalues(orb.segment_matrices)):
        text = repr(obj)
        assert "\n" not in text and len(text) <= 150, text


def test_floquet_str_is_the_modal_table_and_html_exists(vdp_results):
    _, _, fl = vdp_results
    assert str(fl) == fl.table()
    assert str(fl).splitlines()[0].split()[:3] == ["#", "multiplier", "|mu|"]
    html = fl._repr_html_()
    assert html.startswith("<table>") and html.count("<tr>") == 1 + len(fl.multipliers)
    assert "trivial" in html


def test_array_results_compare_without_raising(vdp_results):
    orb, col, fl = vdp_results
    other = oc.floquet(orb)
    assert fl == fl and not (fl == other) and fl != other  # identity, no elementwise error
    assert orb == orb and orb != col
    assert fl.modes_table[0] == fl.modes_table[0]
