import casadi as ca
import numpy as np
import pytest

import orni_casadi as oc


def test_validation_messages():
    x = ca.SX.sym("x", 2)
    t = ca.SX.sym("t")
    with pytest.raises(oc.InputError, match="ode: expected 2 entries"):
        oc.PeriodicSystem(x=x, ode=x[0])
    with pytest.raises(oc.InputError, match="casadi.MX"):
        oc.PeriodicSystem(x=ca.MX.sym("x", 2), ode=ca.MX.sym("y", 2))
    with pytest.raises(oc.InputError, match="period: the ode depends on time"):
        oc.PeriodicSystem(x=x, ode=ca.vertcat(x[1], ca.sin(t)), t=t)
    with pytest.raises(oc.InputError, match="period: expected a positive"):
        oc.PeriodicSystem(x=x, ode=ca.vertcat(x[1], ca.sin(t)), t=t, period=-1.0)
    with pytest.raises(oc.InputError, match="neither states"):
        oc.PeriodicSystem(x=x, ode=ca.vertcat(x[1], ca.SX.sym("k") * x[0]))
    with pytest.raises(oc.InputError, match="pure symbol"):
        oc.PeriodicSystem(x=ca.vertcat(x[0], 2 * x[1]), ode=x)
    k = ca.SX.sym("k")
    with pytest.raises(oc.InputError, match="p_values: the system has 1 parameters"):
        oc.PeriodicSystem(x=x, ode=ca.vertcat(x[1], -k * x[0]), p=k)
    with pytest.raises(oc.InputError, match="non-finite value for \\['k'\\]"):
        oc.PeriodicSystem(x=x, ode=ca.vertcat(x[1], -k * x[0]), p=k, p_values=[np.nan])
    with pytest.raises(oc.InputError, match="state_names: expected 2 names"):
        oc.PeriodicSystem(x=x, ode=x, state_names=["a"])


def test_params_by_name_and_copy(vdp):
    s2 = vdp.with_params(mu=2.0)
    assert s2.p_values[0] == 2.0 and vdp.p_values[0] == 1.0
    assert s2.f is vdp.f  # same expressions share the built Functions
    np.testing.assert_allclose(s2.rhs(0.0, [1.0, 1.0]), [1.0, -1.0])
    with pytest.raises(oc.InputError, match="unknown parameter 'nu'"):
        vdp.with_params(nu=1.0)
    with pytest.raises(oc.InputError, match="x0: expected shape \\(2,\\)"):
        vdp.check_state([1.0, 2.0, 3.0])


def test_a_copy_from_replace_builds_nothing_new():
    # A fresh system, so that the counts belong to this test alone.
    x = ca.SX.sym("x", 2)
    mu = ca.SX.sym("mu")
    s1 = oc.PeriodicSystem(x=x, ode=ca.vertcat(x[1], mu * (1 - x[0] ** 2) * x[1] - x[0]),
                           p=mu, p_values=[1.0], name="vdp_cache")
    orb1 = oc.find_periodic_orbit(s1, [2.0, 0.0], period=6.5)
    oc.linearize_periodic(orb1, ["mu"])
    orb1.trajectory(samples=4)
    before = s1.cache_info()
    keys = s1.cache_keys()
    assert before.builds == before.size > 0
    s2 = s1.replace(p_values=[1.2])
    orb2 = oc.find_periodic_orbit(s2, [2.0, 0.0], period=6.5)
    oc.linearize_periodic(orb2, ["mu"])
    orb2.trajectory(samples=4)
    after = s2.cache_info()
    assert after.builds == before.builds and s2.cache_keys() == keys
    assert after.hits > before.hits
    assert orb2.converged and abs(orb2.period - orb1.period) > 1e-3  # other numbers
    # A system with other expressions has a cache of its own.
    s3 = oc.PeriodicSystem(x=x, ode=-x, name="decay")
    assert s3.cache_info().size == 0


def test_cache_keys_are_named():
    x = ca.SX.sym("x")
    s = oc.PeriodicSystem(x=x, ode=-x)
    built = []
    assert s.cached(("thing", 1), lambda: built.append(1) or "value") == "value"
    assert s.cached(("thing", 1), lambda: built.append(2) or "other") == "value"
    assert built == [1] and s.cached("name", lambda: 3) == 3
    for bad in ((1, 2), (), ["list"], ("name", [1])):
        with pytest.raises(oc.InputError, match="key"):
            s.cached(bad, lambda: None)
