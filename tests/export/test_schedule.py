"""The exported schedule's step function (compiled C) against the same law in numpy."""

from __future__ import annotations

import shutil
import subprocess

import numpy as np
import pytest

from orni_casadi.errors import InputError
from orni_casadi.export import export_schedule


def test_schedule_step_in_c_matches_numpy(tmp_path):
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        pytest.skip("no C compiler")
    rng = np.random.default_rng(5)
    N, n, m, k = 5, 3, 2, 2
    x_ref = rng.normal(size=(N + 1, n))
    u_ref = rng.normal(size=(N, m))
    K = rng.normal(size=(N, m, n))
    sched = rng.normal(size=(N, k))
    lo, hi = np.array([-0.5, -np.inf]), np.array([0.5, np.inf])
    export_schedule(tmp_path, name="demo", t_starts=np.arange(N) * 0.1, h=0.1, x_ref=x_ref,
                    u_ref=u_ref, gains=K, input_names=["a", "b"], scheduled=sched,
                    scheduled_names=["f", "g"], u_lower=lo, u_upper=hi)
    x = rng.normal(size=(N, n))
    main = ["#include <stdio.h>", '#include "demo_schedule.h"', "int main(void) {",
            "  double x[3], u[2], p[2]; int j;"]
    for j in range(N):
        main.append("  " + " ".join(f"x[{c}] = {float(x[j, c])!r};" for c in range(n)))
        main.append(f"  j = demo_schedule_step({j}, x, u, p);")
        main.append('  printf("%.17g %.17g %.17g %.17g\\n", u[0], u[1], p[0], p[1]);')
    main.append('  printf("%d\\n", demo_schedule_step(99, x, u, p));')
    main.append("  return 0;\n}")
    (tmp_path / "main.c").write_text("\n".join(main))
    exe = tmp_path / "run"
    subprocess.run([cc, "-O1", "-o", str(exe), "main.c", "demo_schedule.c", "-lm"],
                   cwd=tmp_path, check=True)
    lines = subprocess.run([str(exe)], capture_output=True, text=True, check=True
                           ).stdout.split("\n")
    for j in range(N):
        got = np.array([float(v) for v in lines[j].split()])
        u = np.clip(u_ref[j] - K[j] @ (x[j] - x_ref[j]), lo, hi)
        np.testing.assert_allclose(got[:2], u, rtol=1e-14, atol=1e-14)
        np.testing.assert_allclose(got[2:], sched[j], rtol=0, atol=0)
    assert lines[N].strip() == "-1"


def test_schedule_rejects_bad_shapes(tmp_path):
    with pytest.raises(InputError, match="name"):
        export_schedule(tmp_path, name="1bad", t_starts=[0.0], h=1.0, x_ref=np.zeros((2, 1)),
                        u_ref=np.zeros((1, 1)), gains=np.zeros((1, 1, 1)), input_names=["u"])
    with pytest.raises(InputError, match="x_ref"):
        export_schedule(tmp_path, name="ok", t_starts=[0.0], h=1.0, x_ref=np.zeros((3, 1)),
                        u_ref=np.zeros((1, 1)), gains=np.zeros((1, 1, 1)), input_names=["u"])
