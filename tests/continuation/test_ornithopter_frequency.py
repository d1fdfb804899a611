"""The ornithopter's trim branch in the flapping frequency (a short run; the full 3–8 Hz
branch is ``scripts/continue_ornithopter_frequency.py``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import orni_casadi as oc
from orni_casadi.ornithopter import Ornithopter, load_problem
from orni_casadi.ornithopter.analysis import trim

PROBLEM = Path(__file__).resolve().parents[2] / "problems" / "dietl_garcia_2008.toml"


@pytest.mark.filterwarnings("ignore::scipy.linalg.LinAlgWarning")
def test_frequency_branch_points_equal_direct_trims():
    model = Ornithopter(load_problem(PROBLEM))
    t0 = trim(model)
    assert t0.converged
    f0 = t0.orbit.p_values[model.param_names.index("frequency")]
    br = oc.continue_orbit(t0.orbit, "frequency", direction=-1, step=0.1, max_steps=3,
                           bounds=(3.0, 8.0))
    assert br.status == "completed" and len(br) == 4
    assert np.all(np.diff(br.values) < 0) and br.values[0] == pytest.approx(f0)
    np.testing.assert_allclose(br.periods, 1.0 / br.values, rtol=1e-14)
    for f, orbit in zip(br.values[1:], br.orbits[1:], strict=True):
        direct = trim(model, system=model.system_with(frequency=float(f)), guess=orbit.x0)
        assert direct.converged
        assert direct.orbit.period == pytest.approx(1.0 / f, rel=1e-14)
        np.testing.assert_allclose(direct.orbit.x0, orbit.x0, atol=1e-8)
        np.testing.assert_allclose(np.sort(np.abs(direct.floquet.multipliers)),
                                   np.sort(np.abs(br.multipliers[list(br.values).index(f)])),
                                   rtol=1e-7)
