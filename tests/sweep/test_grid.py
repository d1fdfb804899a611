"""Grids and their batches: lines walked outward from the nominal value, warm starts."""

from __future__ import annotations

import numpy as np
import pytest

from orni_casadi.errors import InputError
from orni_casadi.sweep import Grid, as_grid


def test_product_grid_lines_walk_outward_from_nominal():
    g = Grid({"a": [1.0, 2.0], "b": [10.0, 20.0, 30.0, 40.0]})
    assert len(g) == 8 and g.shape == (2, 4) and g.is_product
    batches = g.batches({"b": 29.0})
    assert [b.indices for b in batches] == [(2, 3, 1, 0), (6, 7, 5, 4)]
    # 30 cold, 40 from 30, 20 from 30, 10 from 20.
    assert batches[0].warm_from == (None, 0, 0, 2)
    assert batches[1].values[0] == (2.0, 30.0)
    # Every point exactly once.
    assert sorted(i for b in batches for i in b.indices) == list(range(8))


def test_batch_size_cuts_lines_and_cold_starts_each_chunk():
    g = Grid({"b": np.arange(5.0)}, batch_size=2)
    batches = g.batches()
    assert [b.indices for b in batches] == [(0, 1), (2, 3), (4,)]
    assert [b.warm_from for b in batches] == [(None, 0), (None, 0), (None,)]


def test_points_and_fingerprint():
    pts = [{"a": 1.0, "b": 2.0}, {"a": 3.0, "b": 4.0}, {"a": 5.0, "b": 6.0}]
    g = as_grid(pts)
    assert not g.is_product and len(g) == 3
    assert g.batches()[0].warm_from == (None, 0, 1)
    assert g.fingerprint() == as_grid(pts).fingerprint()
    assert g.fingerprint() != as_grid(pts[:2]).fingerprint()
    assert Grid({"a": [1, 2]}).fingerprint() != Grid({"a": [1, 2.5]}).fingerprint()


@pytest.mark.parametrize("bad", [{}, {"a": []}, {"a": [1, np.nan]}, {"a": [1, 1]},
                                 {"a": [[1, 2]]}, "a=1:2:3"])
def test_bad_grids_raise_input_error(bad):
    with pytest.raises(InputError, match="grid"):
        as_grid(bad)


def test_bad_points_and_batch_size():
    with pytest.raises(InputError, match=r"points\[1\]"):
        Grid(points=[{"a": 1.0}, {"b": 2.0}])
    with pytest.raises(InputError, match="batch_size"):
        Grid({"a": [1.0]}, batch_size=0)
