"""Fixtures for the ornithopter tests: the paper's problem file and the model built from it."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from orni_casadi.ornithopter import Ornithopter, load_problem

PROBLEM = Path(__file__).resolve().parents[2] / "problems" / "dietl_garcia_2008.toml"


@pytest.fixture(scope="session")
def problem_path() -> Path:
    return PROBLEM


@pytest.fixture(scope="session")
def problem():
    return load_problem(PROBLEM)


@pytest.fixture(scope="session")
def model(problem):
    return Ornithopter(problem)


@pytest.fixture(scope="session")
def fd_jac():
    """Central finite differences of ``fun`` at ``z0`` (step h·max(1, |z|)), written here
    independently of the package's own checks."""

    def jac(fun, z0, h):
        cols = []
        for j in range(z0.size):
            e = np.zeros_like(z0)
            e[j] = h * max(1.0, abs(z0[j]))
            cols.append((fun(z0 + e) - fun(z0 - e)) / (2 * e[j]))
        return np.column_stack(cols)

    return jac


@pytest.fixture(scope="session")
def trimmed(model):
    """The default problem's shooting trim from the tool's own guess."""
    from orni_casadi.ornithopter.analysis import trim

    return trim(model)
