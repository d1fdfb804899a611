"""The ornithopter trim's error estimate: against the same trim on a grid with twice the steps."""

from __future__ import annotations

import numpy as np

import orni_casadi as oc
from orni_casadi.ornithopter.analysis import trim
from orni_casadi.ornithopter.report import trim_report


def test_trim_error_estimate_and_report_line(model):
    tr = trim(model)
    orbit = tr.orbit
    assert orbit.converged and orbit.iterations <= 5  # Fig. 5: quadratic from the guess
    est = orbit.error_estimate
    assert est is not None and est.states < 1e-9
    fine = trim(model, discretization=oc.Shooting(segments=20, steps=16))
    assert fine.orbit.converged
    # The default grid's error, measured against the finer one, within the estimate (plus
    # rounding of the Newton tolerance).
    assert np.max(np.abs(fine.orbit.x0 - orbit.x0)) <= est.states + 1e-11
    errs = tr.floquet.multiplier_errors
    assert np.all(np.abs(fine.floquet.multipliers - tr.floquet.multipliers) <= errs + 1e-11)
    assert "estimated discretisation error" in trim_report(tr)
