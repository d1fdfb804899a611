"""Check an ``orni sweep`` folder: every converged row against a direct trim at its point.

Each converged row's point is trimmed again with the Python API
(:func:`orni_casadi.ornithopter.analysis.trim`), started from the row's state ``x0_*``; the
multipliers must agree to ``--tol`` (default 1e-8, absolute, largest modulus first).

    python scripts/check_sweep.py DIR [--problem problems/dietl_garcia_2008.toml] [--tol 1e-8]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from orni_casadi.ornithopter import Ornithopter, load_problem  # noqa: E402
from orni_casadi.ornithopter.analysis import trim  # noqa: E402
from orni_casadi.sweep.task import sorted_multipliers  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("out")
    p.add_argument("--problem", default=None, help="default: the one recorded in sweep.json")
    p.add_argument("--tol", type=float, default=1e-8)
    args = p.parse_args(argv)
    out = Path(args.out)
    summary = json.loads((out / "sweep.json").read_text(encoding="utf-8"))
    table = pd.read_parquet(out / "table.parquet")
    problem = args.problem or summary["provenance"]["problem_file"]
    model = Ornithopter(load_problem(problem))
    names = list(summary["grid"])
    n = len(model.system.state_names)
    worst, checked = 0.0, 0
    for _, row in table[table["converged"]].iterrows():
        values = {k: float(row[k]) for k in names}
        x0 = [row[f"x0_{s}"] for s in model.system.state_names]
        tr = trim(model, system=model.system_with(**values), guess=x0)
        if not tr.converged:
            print(f"row {values}: the direct trim did not converge: {tr.orbit.message}")
            return 1
        mu = sorted_multipliers(tr.floquet.multipliers)
        got = np.array([row[f"mu{k}_re"] + 1j * row[f"mu{k}_im"] for k in range(1, n + 1)])
        worst = max(worst, float(np.max(np.abs(got - mu))))
        checked += 1
    print(f"{len(table)} rows ({summary['points']} points), {checked} converged rows checked "
          f"against direct trims from their states: max |Δμ| = {worst:.2e} (tol {args.tol:g})")
    return 0 if worst <= args.tol and len(table) == summary["points"] else 1


if __name__ == "__main__":
    sys.exit(main())
