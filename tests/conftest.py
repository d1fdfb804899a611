"""Shared test systems with known answers."""

from __future__ import annotations

import os

import casadi as ca
import numpy as np
import pytest

import orni_casadi as oc

VDP_PERIOD = 6.663286859323130  # μ = 1, literature value


@pytest.fixture(scope="session", autouse=True)
def _private_compile_cache(tmp_path_factory):
    """Compiled code of the whole test session goes to a temporary cache folder, never the
    user's (subprocesses started by tests inherit it)."""
    old = os.environ.get("ORNI_CACHE_DIR")
    os.environ["ORNI_CACHE_DIR"] = str(tmp_path_factory.mktemp("orni-cache"))
    yield
    if old is None:
        os.environ.pop("ORNI_CACHE_DIR", None)
    else:
        os.environ["ORNI_CACHE_DIR"] = old


@pytest.fixture(scope="session")
def vdp() -> oc.PeriodicSystem:
    x = ca.SX.sym("x", 2)
    mu = ca.SX.sym("mu")
    ode = ca.vertcat(x[1], mu * (1 - x[0] ** 2) * x[1] - x[0])
    return oc.PeriodicSystem(x=x, ode=ode, p=mu, p_values=[1.0], state_names=["x", "v"],
                             name="vdp")


@pytest.fixture(scope="session")
def forced_lti():
    """ẋ = A x + b cos(ω t): orbit and monodromy in closed form."""
    rng = np.random.default_rng(7)
    a = np.array([[-0.3, 2.0, 0.0], [-2.0, -0.3, 0.5], [0.1, 0.0, 0.4]])
    b = rng.standard_normal(3)
    omega = 1.7
    x = ca.SX.sym("x", 3)
    t = ca.SX.sym("t")
    ode = ca.mtimes(ca.DM(a), x) + ca.DM(b) * ca.cos(omega * t)
    system = oc.PeriodicSystem(x=x, ode=ode, t=t, period=2 * np.pi / omega, name="lti")
    return system, a, b, omega
