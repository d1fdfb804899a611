"""Fuzzing the problem file: every mutation loads, or raises ProblemFileError naming the key.

A seeded generator mutates the paper's problem file — keys and tables removed, values replaced
by other types, NaN and infinities, huge, negative and zero numbers, unknown keys, random bytes
in the text — and each mutation is loaded and, if it loads, the model is built. Nothing but
:class:`ProblemFileError` may come out, and its message names the file and the table or key.
"""

from __future__ import annotations

import copy
import math
import random
import sys
from pathlib import Path

import pytest

from orni_casadi.errors import ProblemFileError
from orni_casadi.ornithopter import Ornithopter, load_problem
from orni_casadi.ornithopter.params import parse_problem

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

PROBLEM = Path(__file__).resolve().parents[2] / "problems" / "dietl_garcia_2008.toml"
LABEL = "fuzz.toml"
REPLACEMENTS = ["abc", "", True, False, 0, 1, -1, 7, 10 ** 30, -(10 ** 30), 2 ** 63 - 1,
                0.5, -0.5, 1e308, -1e308, 1e-308, math.nan, math.inf, -math.inf, [], [1, 2],
                ["x"], [math.nan], {}, {"value": 1}, {"value": math.nan, "unit": "kg"},
                {"value": 1.0, "unit": "deg", "source": "assumed"}, "wang", "delaurier",
                "rk4", "custom", "elliptic", "harmonic", [[1]], {"a": {"b": 1}}]


def _paths(node, prefix=()):
    """Every (path) to a table or value in the document."""
    out = []
    if isinstance(node, dict):
        for k, v in node.items():
            out.append((*prefix, k))
            out.extend(_paths(v, (*prefix, k)))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            out.append((*prefix, i))
            out.extend(_paths(v, (*prefix, i)))
    return out


def _parent(doc, path):
    node = doc
    for k in path[:-1]:
        node = node[k]
    return node


def _mutations(doc, n, seed=20081):
    """``n`` mutated documents with the path each one changed."""
    rng = random.Random(seed)
    paths = _paths(doc)
    for _ in range(n):
        d = copy.deepcopy(doc)
        path = rng.choice(paths)
        parent = _parent(d, path)
        kind = rng.random()
        if kind < 0.25 and isinstance(parent, dict):
            del parent[path[-1]]
        elif kind < 0.35 and isinstance(parent, dict):
            parent[f"unknown_{rng.randrange(100)}"] = rng.choice(REPLACEMENTS)
            path = (*path[:-1], "unknown_")
        elif kind < 0.55 and isinstance(parent[path[-1]], (int, float)) \
                and not isinstance(parent[path[-1]], bool):
            v = parent[path[-1]]
            parent[path[-1]] = rng.choice([-v, 0, v * 1e6, v * 1e300, v * 1e-300, -1e9, 1e9])
        else:
            parent[path[-1]] = copy.deepcopy(rng.choice(REPLACEMENTS))
        yield d, path


def _assert_named(exc: ProblemFileError, path) -> None:
    msg = str(exc)
    assert msg.startswith(LABEL), msg
    names = [str(k) for k in path if isinstance(k, str)]
    assert any(k.rstrip("_") in msg for k in names), (path, msg)


def test_problem_file_mutations_load_or_name_the_key():
    doc = tomllib.loads(PROBLEM.read_text(encoding="utf-8"))
    loaded = refused = 0
    for d, path in _mutations(doc, 600):
        try:
            problem = parse_problem(d, label=LABEL)
        except ProblemFileError as exc:
            _assert_named(exc, path)
            refused += 1
            continue
        loaded += 1
        Ornithopter(problem)  # the model builds from every problem that loads
    assert refused > 300 and loaded > 30  # the generator exercises both outcomes


def test_random_bytes_in_the_text_load_or_are_refused(tmp_path):
    raw = PROBLEM.read_bytes()
    rng = random.Random(37)
    f = tmp_path / LABEL
    outcomes = set()
    for i in range(150):
        data = bytearray(raw)
        for _ in range(rng.randrange(1, 4)):
            pos = rng.randrange(len(data))
            what = rng.random()
            if what < 0.4:
                data[pos] = rng.randrange(256)
            elif what < 0.7:
                data[pos:pos] = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 8)))
            else:
                del data[pos:pos + rng.randrange(1, 40)]
        f.write_bytes(bytes(data))
        try:
            load_problem(f)
            outcomes.add("loaded")
        except ProblemFileError as exc:
            assert str(exc).startswith(str(f)), (i, str(exc))
            outcomes.add("refused")
    assert outcomes == {"loaded", "refused"}


@pytest.mark.parametrize("text, where", [
    ("quadrature_points = 10", "quadrature_points = 100000"),
    ("shooting_segments = 20", "shooting_segments = 100000000"),
    ("steps_per_segment = 8", "steps_per_segment = 1001"),
    ("tol = 1e-10", "tol = 1e300"),
    ("max_iterations = 30", "max_iterations = 10000000"),
    ("periods = 20 ", "periods = 100000000 "),
])
def test_sizes_are_bounded_with_the_reason(tmp_path, text, where):
    f = tmp_path / "big.toml"
    f.write_text(PROBLEM.read_text(encoding="utf-8").replace(text, where), encoding="utf-8")
    key = where.split(" =")[0]
    with pytest.raises(ProblemFileError, match=key) as info:
        load_problem(f)
    assert "(" in str(info.value)  # the bound comes with its reason


def test_steps_per_period_are_bounded(tmp_path):
    f = tmp_path / "steps.toml"
    f.write_text(PROBLEM.read_text(encoding="utf-8").replace(
        "shooting_segments = 20", "shooting_segments = 200").replace(
        "steps_per_segment = 8", "steps_per_segment = 200"), encoding="utf-8")
    with pytest.raises(ProblemFileError, match="40000 integrator steps per period; at most"):
        load_problem(f)


def test_non_utf8_file_names_the_byte_offset(tmp_path):
    f = tmp_path / "latin1.toml"
    data = PROBLEM.read_bytes()
    pos = data.index(b"Dietl")
    f.write_bytes(data[:pos] + "Dïetl".encode("latin-1") + data[pos + 5:])
    with pytest.raises(ProblemFileError, match=r"latin1.toml: not UTF-8 text: byte \d+") as e:
        load_problem(f)
    assert f"byte {pos + 1}" in str(e.value)


def test_non_regular_and_huge_files_are_refused(tmp_path):
    import os

    with pytest.raises(ProblemFileError, match="device"):
        load_problem("/dev/zero")
    fifo = tmp_path / "pipe.toml"
    os.mkfifo(fifo)
    with pytest.raises(ProblemFileError, match="pipe"):
        load_problem(fifo)  # refused without opening it (which would block)
    with pytest.raises(ProblemFileError, match="folder"):
        load_problem(tmp_path)
    big = tmp_path / "big.toml"
    big.write_bytes(b"#" * (2 << 20))
    with pytest.raises(ProblemFileError, match="at most"):
        load_problem(big)
