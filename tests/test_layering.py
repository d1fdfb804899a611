"""The package's import layering: lower layers never import upper ones.

The layers, bottom up, are the pipeline of the toolbox: the problem and its error types, the
segment maps, periodic orbits, stability, control and NLPs, continuation, export and sweeps, the
package's top level, the ornithopter application, the command line. Every ``import`` in every
module (function-level imports included) is read with :mod:`ast`, so a lazy import that breaks
the layering fails here too.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "orni_casadi"

#: Rank of each top-level part of the package; a module may import parts of equal or lower rank.
RANKS = {
    "__version__": 0, "errors": 0, "interrupt": 0, "progress": 0,
    "discretization": 1, "io": 1, "compile": 1, "system": 1,
    "integrators": 2, "plotting": 2,
    "orbits": 3,
    "stability": 4,
    "control": 5, "optim": 5,
    "continuation": 6, "export": 6,
    "sweep": 7,
    "": 8,  # the package's __init__: the public generic API
    "ornithopter.compat": 9.0,  # the earlier module paths
    "ornithopter.model": 9.1,
    "ornithopter.flight": 9.2,
    "ornithopter.parametric": 9.3,
    "ornithopter.design": 9.3,
    "ornithopter": 9.5,  # the application's __init__: its public API
    "cli": 10,
    "ornithopter.commands": 10,  # the application's commands sit on the command line
    "__main__": 11,
}
#: Parts of equal rank that must not import each other either.
SIBLINGS = {frozenset({"ornithopter.parametric", "ornithopter.design"})}


def _part(module: str) -> str:
    parts = module.split(".")
    if len(parts) > 2 and parts[1] == "ornithopter" and f"ornithopter.{parts[2]}" in RANKS:
        return f"ornithopter.{parts[2]}"
    return parts[1] if len(parts) > 1 else ""


def _imports(path: Path) -> list[tuple[str, int]]:
    rel = path.relative_to(PACKAGE.parent).with_suffix("")
    package = ".".join(rel.parts[:-1])  # a module's package, or an __init__'s own package
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                if node.level > 1:
                    base = base[: -(node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target.startswith("orni_casadi"):
                names = ([target] if node.module and target != "orni_casadi"
                         else [f"{target}.{a.name}" for a in node.names])
                found += [(n, node.lineno) for n in names]
        elif isinstance(node, ast.Import):
            found += [(a.name, node.lineno) for a in node.names
                      if a.name.startswith("orni_casadi")]
    return found


MODULES = sorted(PACKAGE.rglob("*.py"))


@pytest.mark.parametrize("path", MODULES, ids=lambda p: str(p.relative_to(PACKAGE.parent)))
def test_lower_layers_never_import_upper_ones(path):
    rel = path.relative_to(PACKAGE.parent).with_suffix("")
    module = ".".join(rel.parts[:-1] if path.name == "__init__.py" else rel.parts)
    part = _part(module)
    assert part in RANKS, f"{module}: add its part {part!r} to RANKS in this test"
    rank = RANKS[part]
    bad = []
    for target, line in _imports(path):
        tpart = _part(target)
        assert tpart in RANKS, f"{module}:{line} imports {target}: unknown part {tpart!r}"
        if tpart != part and (RANKS[tpart] > rank or frozenset({part, tpart}) in SIBLINGS):
            bad.append(f"{module}:{line} imports {target}")
    assert bad == []


def test_the_application_is_split_by_job():
    # Its folder holds sub-packages, the public __init__ and the earlier paths' aliases only.
    folder = PACKAGE / "ornithopter"
    loose = sorted(p.name for p in folder.glob("*.py") if p.stem not in ("__init__", "compat"))
    assert loose == []
    subs = sorted(p.name for p in folder.iterdir() if (p / "__init__.py").exists())
    assert [f"ornithopter.{s}" for s in subs] == sorted(
        k for k in RANKS if k.startswith("ornithopter.") and k != "ornithopter.compat")


def test_the_generic_engine_never_imports_the_ornithopter():
    generic = [p for p in MODULES if p.relative_to(PACKAGE).parts[0] not in
               ("ornithopter", "cli.py", "__main__.py")]
    offenders = [f"{p.relative_to(PACKAGE.parent)}:{line}" for p in generic
                 for target, line in _imports(p) if _part(target) == "ornithopter"]
    assert offenders == []
