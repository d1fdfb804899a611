"""Every public function and method documents each of its parameters (numpydoc).

In the spirit of python-control's ``docstrings_test.py``: walk the package's modules, take the
public callables defined there (names in ``__all__``, or not starting with ``_``), and check
that the ``Parameters`` (or ``Other Parameters``) section of each docstring names every
parameter of the signature, and names no parameter the signature does not have. ``self``,
``cls``, ``*args`` and ``**kwargs`` are exempt; a callable without parameters needs no
section. Classes document their constructor in the class docstring, except dataclasses,
whose fields are documented as ``Attributes``.
"""

from __future__ import annotations

import dataclasses
import importlib
import inspect
import pkgutil
import re

import pytest

import orni_casadi

# Known gaps in modules whose docstrings are being reworked together with their code (the
# engine: system, integrators, orbits, stability, control, optim, export, and the shared
# discretisation module). Each entry is "module:qualname"; shrink this list as they are
# documented. A listed callable that becomes documented (or moves) fails the test, so the
# list cannot go stale; ``python tests/test_docstrings.py`` prints the current gaps.
ALLOWED_GAPS: frozenset[str] = frozenset()

_SECTION = re.compile(r"^\s*(Parameters|Other Parameters)\s*\n\s*-{3,}\s*$", re.M)
_ANY_SECTION = re.compile(r"^\s*[A-Z][A-Za-z ]+\s*\n\s*-{3,}\s*$", re.M)


def _modules():
    yield orni_casadi
    for info in pkgutil.walk_packages(orni_casadi.__path__, "orni_casadi."):
        if info.name.endswith("__main__"):
            continue
        yield importlib.import_module(info.name)


def _public_names(module) -> list[str]:
    names = getattr(module, "__all__", None)
    if names is None:
        names = [n for n in vars(module) if not n.startswith("_")]
    return list(names)


def documented_parameters(doc: str | None) -> set[str]:
    """Names listed in the docstring's Parameters / Other Parameters sections."""
    if not doc:
        return set()
    doc = inspect.cleandoc(doc)
    names: set[str] = set()
    for match in _SECTION.finditer(doc):
        body = doc[match.end():]
        nxt = _ANY_SECTION.search(body)
        body = body[: nxt.start()] if nxt else body
        for line in body.splitlines():
            if not line.strip() or line.startswith((" ", "\t")):
                continue  # descriptions are indented under their name
            head = line.split(" : ")[0].split(":")[0] if " : " in line else line
            for name in head.split(","):
                name = name.strip().lstrip("*")
                if name:
                    names.add(name)
    return names


def _signature_parameters(fn) -> list[str] | None:
    try:
        sig = inspect.signature(fn)
    except (TypeError, ValueError):
        return None
    return [p.name for p in sig.parameters.values()
            if p.name not in ("self", "cls")
            and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)]


def _problems(fn, doc: str | None) -> str | None:
    params = _signature_parameters(fn)
    if not params:
        return None
    have = documented_parameters(doc)
    missing = [p for p in params if p not in have]
    star = {p.name for p in inspect.signature(fn).parameters.values()
            if p.kind in (p.VAR_POSITIONAL, p.VAR_KEYWORD)}
    extra = sorted(have - set(params) - star)
    if not missing and not extra:
        return None
    parts = []
    if missing:
        parts.append(f"undocumented {missing}")
    if extra:
        parts.append(f"documented but not in the signature {extra}")
    return "; ".join(parts)


def _callables():
    """(key, callable, docstring) of every public function, class and method."""
    seen = set()
    for module in _modules():
        for name in _public_names(module):
            obj = getattr(module, name, None)
            if obj is None or getattr(obj, "__module__", None) != module.__name__:
                continue  # re-exported: checked where it is defined
            if inspect.isfunction(obj):
                key = f"{module.__name__}:{name}"
                if key not in seen:
                    seen.add(key)
                    yield key, obj, obj.__doc__
            elif inspect.isclass(obj):
                if not dataclasses.is_dataclass(obj) and "__init__" in vars(obj):
                    key = f"{module.__name__}:{name}"
                    if key not in seen:
                        seen.add(key)
                        yield key, obj.__init__, obj.__doc__
                for meth_name, meth in vars(obj).items():
                    if meth_name.startswith("_"):
                        continue
                    fn = meth.__func__ if isinstance(meth, (staticmethod, classmethod)) else meth
                    if inspect.isfunction(fn):
                        key = f"{module.__name__}:{name}.{meth_name}"
                        if key not in seen:
                            seen.add(key)
                            # An override without a docstring inherits the base's.
                            yield key, fn, inspect.getdoc(getattr(obj, meth_name))


def _failures() -> dict[str, str]:
    out = {}
    for key, fn, doc in _callables():
        problem = _problems(fn, doc)
        if problem:
            out[key] = problem
    return out


def test_the_parser_reads_numpydoc_sections():
    doc = """Summary.

    Parameters
    ----------
    a : int
        The first.
    b, c : float
        Two more.
    *args
        Anything.
    flag
        No type.

    Returns
    -------
    out : float
        Not a parameter.
    """
    assert documented_parameters(doc) == {"a", "b", "c", "args", "flag"}

    def f(a, b, c, flag, *args, **kwargs):
        pass

    assert _problems(f, doc) is None
    assert "undocumented ['d']" in _problems(lambda a, b, c, flag, d: None, doc)
    assert "not in the signature ['args', 'flag']" in _problems(lambda a, b, c: None, doc)


def test_walk_finds_the_package():
    keys = {key for key, _, _ in _callables()}
    assert "orni_casadi.ornithopter.design.tasks:calibrate" in keys
    assert "orni_casadi.ornithopter.design.nlp:OrnithopterOCP" in keys
    assert "orni_casadi.ornithopter.design.nlp:OrnithopterOCP.solve" in keys
    assert "orni_casadi.plotting.figures:plot_orbit" in keys


def test_every_public_callable_documents_its_parameters():
    failures = _failures()
    new = {k: v for k, v in failures.items() if k not in ALLOWED_GAPS}
    fixed = sorted(ALLOWED_GAPS - set(failures))
    assert not new, "undocumented parameters:\n" + "\n".join(
        f"  {k}: {v}" for k, v in sorted(new.items()))
    assert not fixed, f"documented now; remove from ALLOWED_GAPS: {fixed}"


@pytest.mark.parametrize("key", sorted(ALLOWED_GAPS))
def test_allowed_gaps_are_only_in_the_engine(key):
    engine = ("orni_casadi.system", "orni_casadi.integrators", "orni_casadi.orbits",
              "orni_casadi.stability", "orni_casadi.control", "orni_casadi.optim",
              "orni_casadi.export", "orni_casadi.discretization", "orni_casadi.errors")
    module = key.split(":")[0]
    reworked = ("orni_casadi.ornithopter.flight.trim:trim", "orni_casadi.ornithopter.model.params:")
    assert module.startswith(engine) or key.startswith(reworked), key


if __name__ == "__main__":  # print the current gaps, e.g. to rewrite ALLOWED_GAPS
    for key, problem in sorted(_failures().items()):
        print(f'    "{key}",  # {problem}')
