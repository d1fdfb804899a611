"""The corrector's building blocks against their references: Brent's iteration against
scipy's brentq (the same trial points, the same root), the bordered matrix against dense
stacking, the dense tangent against the sparse one, and an orbit's lazily computed dxf_dh
against the shooting solver's."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
import scipy.optimize as so
import scipy.sparse as sp

import orni_casadi as oc
from orni_casadi.continuation import core
from orni_casadi.continuation.brent import brentq
from orni_casadi.orbits.newton import bordered_matrix

FUNCTIONS = [
    (lambda x: np.cos(x) - x, 0.0, 2.0),
    (lambda x: x ** 3 - 2 * x - 5, 0.0, 3.0),
    (lambda x: np.tanh(50 * (x - 0.3)) + 1e-3, 0.1, 1.0),
    (lambda x: (x - 1e-3) * np.exp(x), -1.0, 3.0),
]


@pytest.mark.parametrize("fun, a, b", FUNCTIONS)
@pytest.mark.parametrize("xtol, rtol", [(1e-13, 1e-14), (1e-15, 1e-15),
                                        (2e-12, 4 * np.finfo(float).eps)])
def test_brent_is_scipys_iteration(fun, a, b, xtol, rtol):
    seen, ref_seen = [], []
    ours = brentq(lambda x: seen.append(x) or fun(x), a, b, xtol=xtol, rtol=rtol, maxiter=60)
    ref = so.brentq(lambda x: ref_seen.append(x) or fun(x), a, b, xtol=xtol, rtol=rtol,
                    maxiter=60)
    assert ours == ref and seen == ref_seen


def test_brent_refuses_a_bracket_without_a_sign_change_and_a_nan():
    with pytest.raises(ValueError, match="different signs"):
        brentq(lambda x: x * x + 1.0, -1.0, 1.0)
    with pytest.raises(ValueError, match="NaN"):
        brentq(lambda x: np.nan, -1.0, 1.0)


@pytest.mark.parametrize("m, k", [(1, 1), (5, 1), (7, 2)])
def test_bordered_matrix_is_the_stacked_matrix(m, k):
    rng = np.random.default_rng(m + k)
    jac = sp.random(m, m, density=0.4, random_state=m, format="csc")
    a, b, c = rng.random((m, k)), rng.random((k, m)), rng.random((k, k))
    out = bordered_matrix(jac, a, b, c)
    assert out.has_sorted_indices
    np.testing.assert_array_equal(out.toarray(), np.block([[jac.toarray(), a], [b, c]]))
    np.testing.assert_array_equal(bordered_matrix(jac.toarray(), a, b, c).toarray(),
                                  out.toarray())


def test_dense_tangent_is_the_sparse_one(monkeypatch):
    rng = np.random.default_rng(0)
    for m in (2, 9, 40):
        a = rng.normal(size=(m, m))
        w = rng.random(m) + 0.1
        tau, sign, logdet = core.tangent(a, w)
        with monkeypatch.context() as mp:
            mp.setattr(core, "DENSE_LIMIT", 0)
            tau_s, sign_s, logdet_s = core.tangent(sp.csc_matrix(a), w)
        ref_sign, ref_logdet = np.linalg.slogdet(a)
        assert sign == sign_s == ref_sign
        assert logdet == pytest.approx(logdet_s, rel=1e-12)
        assert logdet == pytest.approx(ref_logdet, rel=1e-12)
        np.testing.assert_allclose(tau, tau_s, rtol=1e-9, atol=1e-12)


def test_lazy_dxf_dh_of_a_moving_grid_is_the_solvers():
    x, w, t = ca.SX.sym("x", 2), ca.SX.sym("w"), ca.SX.sym("t")
    ode = ca.vertcat(x[1], -0.2 * x[1] - x[0] - x[0] ** 3 + 0.3 * ca.cos(w * t))
    sysm = oc.PeriodicSystem(x=x, ode=ode, t=t, p=w, p_values=[0.8], period=2 * ca.pi / w,
                             param_names=["w"])
    br = oc.continue_orbit(oc.find_periodic_orbit(sysm, [0.0, 0.0]), "w", step=0.02,
                           max_steps=2)
    orbit = br.orbits[-1]
    ref = oc.find_periodic_orbit(orbit.system, orbit.nodes)
    assert ref.iterations <= 1
    np.testing.assert_allclose(orbit.dxf_dh, ref.dxf_dh, atol=1e-12)
