"""C export: generated code against the Python evaluation, example against the closed loop."""

from __future__ import annotations

import ctypes
import dataclasses
import json
import shutil
import subprocess

import casadi as ca
import numpy as np
import pytest

import orni_casadi as oc
from orni_casadi.control.closed_loop import simulate_periodic_feedback
from orni_casadi.control.linearize import linearize_periodic
from orni_casadi.export import (
    BuildError,
    build_export,
    default_perturbation,
    expected_example_output,
    expected_final_state,
    export_c,
    export_functions,
    load_export,
)
from orni_casadi.export import package as cg_mod

HAVE_CC = shutil.which("cc") is not None or shutil.which("gcc") is not None
needs_cc = pytest.mark.skipif(not HAVE_CC, reason="no C compiler on the PATH")

INPUTS = ["forcing", "damping"]
LIMITS = {"u_lower": [0.498, 0.0], "u_upper": [0.502, 1.0]}


@pytest.fixture(scope="module")
def pendulum():
    """Damped, forced pendulum; parameters: damping, stiffness, forcing amplitude."""
    x = ca.SX.sym("x", 2)
    t = ca.SX.sym("t")
    c = ca.SX.sym("c", 3)
    ode = ca.vertcat(x[1], -c[0] * x[1] - c[1] * ca.sin(x[0]) + c[2] * ca.cos(t))
    system = oc.PeriodicSystem(
        x=x, ode=ode, t=t, p=c, p_values=[0.4, 1.0, 0.5], period=2 * np.pi,
        param_names=["damping", "stiffness", "forcing"], state_names=["theta", "omega"],
        state_units=["rad", "rad/s"], name="pend",
    )
    orbit = oc.find_periodic_orbit(system, [0.0, 0.0], segments=10, steps_per_segment=4)
    assert orbit.converged
    return orbit


@pytest.fixture(scope="module")
def gains(pendulum):
    lin = linearize_periodic(pendulum, INPUTS)
    try:
        from orni_casadi.control.plqr import periodic_lqr
    except ImportError:  # any (N, m, n) schedule will do
        return np.tile(np.array([[0.3, 0.5], [0.1, 0.2]]), (pendulum.segments, 1, 1))
    return periodic_lqr(lin.A, lin.B, np.eye(2), np.eye(2)).K


@pytest.fixture(scope="module", params=["inline", "step", "rhs"])
def built(request, pendulum, gains, tmp_path_factory):
    out = tmp_path_factory.mktemp(f"export_{request.param}") / "pend_c"
    if not HAVE_CC:
        pytest.skip("no C compiler on the PATH")
    res = export_c(pendulum, out, inputs=INPUTS, gains=gains, periods=6, structure=request.param,
                   input_units=["rad/s^2", "1/s"], time_unit="s", **LIMITS)
    build_export(out)
    return res


def _references(orbit):
    """Independent Python evaluations from the system itself (full parameter vector)."""
    s = orbit.system
    idx = s.param_index(INPUTS)
    smap = orbit.segment_map
    jac_p = ca.Function("jp", [s.time_symbol, s.x, s.p], [ca.jacobian(s.ode, s.p)])

    def full(u):
        p = np.array(orbit.p_values, dtype=float)
        p[idx] = u
        return p

    psens = smap.flow_param_sens(idx)
    return {
        "rhs": lambda t, x, u: [s.f(t, x, full(u))],
        "jac_x": lambda t, x, u: [s.jac_x(t, x, full(u))],
        "jac_u": lambda t, x, u: [np.asarray(jac_p(t, x, full(u)))[:, idx]],
        "flow": lambda x0, t0, h, u: [smap.flow(x0, t0, h, full(u))],
        "flow_sens": lambda x0, t0, h, u: list(psens(x0, t0, h, full(u))),
    }


def _random_args(key, rng):
    if key in ("rhs", "jac_x", "jac_u"):
        return [rng.uniform(0, 7), rng.normal(size=2), rng.uniform(0.1, 1.0, 2)]
    return [rng.normal(size=2), rng.uniform(0, 7), rng.uniform(0.2, 0.8), rng.uniform(0.1, 1, 2)]


def _close(a, b, rtol=1e-12):
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    assert a.shape == b.shape
    np.testing.assert_allclose(a, b, rtol=rtol, atol=rtol * max(1.0, np.abs(b).max()))


# -------------------------------------------------------------------------------- no compiler
def test_export_writes_documented_package(pendulum, gains, tmp_path):
    res = export_c(pendulum, tmp_path / "out", inputs=INPUTS, gains=gains, time_unit="s",
                   input_units=["rad/s^2", "1/s"])
    assert set(res.files) == {"pend.c", "pend.h", "pend_controller.c", "pend_controller.h",
                              "example.c", "Makefile", "manifest.json"}
    assert sorted(p.name for p in res.out_dir.iterdir()) == sorted(res.files)
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temp dirs left
    man = json.loads((res.out_dir / "manifest.json").read_text())
    assert man == dict(res.manifest)
    assert [s["name"] for s in man["states"]] == ["theta", "omega"]
    assert [s["unit"] for s in man["states"]] == ["rad", "rad/s"]
    assert [u["name"] for u in man["inputs"]] == INPUTS
    assert man["fixed_parameters"] == {"stiffness": 1.0}
    shapes = {f: ([i["shape"] for i in d["inputs"]], [o["shape"] for o in d["outputs"]])
              for f, d in man["functions"].items()}
    assert shapes["pend_flow_sens"] == ([[2, 1], [1, 1], [1, 1], [2, 1]],
                                        [[2, 1], [2, 2], [2, 2]])
    assert shapes["pend_jac_u"] == ([[1, 1], [2, 1], [2, 1]], [[2, 2]])
    assert len(man["formulation_sha256"]) == 64
    header = res.header.read_text()
    for word in ("theta", "[rad/s]", "forcing", "[rad/s^2]", "stiffness", "pend_flow_sens",
                 "dxf_du", "column-major", "int pend_flow(const casadi_real** arg"):
        assert word in header
    ctrl = (res.out_dir / "pend_controller.h").read_text()
    assert "int pend_controller_step(int k, const double *x, double *u);" in ctrl
    assert "#define PEND_N 10" in ctrl and "#define PEND_NU 2" in ctrl
    # Every Function has named, dense inputs and outputs.
    for f in res.functions.values():
        assert not any(nm.startswith("i") and nm[1:].isdigit() for nm in f.name_in())
        assert not any(nm.startswith("o") and nm[1:].isdigit() for nm in f.name_out())
        assert all(f.sparsity_out(i).is_dense() for i in range(f.n_out()))
    # Same formulation, same hash; another trim point changes the data hash only.
    again = export_c(pendulum, tmp_path / "out", inputs=INPUTS, gains=gains)
    assert again.manifest["formulation_sha256"] == man["formulation_sha256"]
    assert again.manifest["data_sha256"] == man["data_sha256"]


@pytest.mark.parametrize("structure", ["inline", "step", "rhs"])
def test_python_functions_match_references(pendulum, structure):
    funcs = export_functions(pendulum, INPUTS, structure=structure)
    refs = _references(pendulum)
    rng = np.random.default_rng(3)
    for key, f in funcs.items():
        assert f.name() == f"pend_{key}"
        for _ in range(3):
            args = _random_args(key, rng)
            out = f(*args)
            out = [out] if f.n_out() == 1 else list(out)
            for a, b in zip(out, refs[key](*args), strict=True):
                _close(a, b)


def test_bad_input_names_the_argument(pendulum, gains, tmp_path):
    with pytest.raises(oc.InputError, match="orbit: integrator 'cvodes'"):
        export_c(dataclasses.replace(pendulum, integrator="cvodes"), tmp_path / "a",
                 inputs=INPUTS, gains=gains)
    with pytest.raises(oc.InputError, match=r"gains: expected shape \(N, m, n\) = \(10, 2, 2\)"):
        export_c(pendulum, tmp_path / "a", inputs=INPUTS, gains=gains[:, :1])
    with pytest.raises(oc.InputError, match="gains"):
        export_c(pendulum, tmp_path / "a", inputs=INPUTS, gains=np.ones(3))
    afile = tmp_path / "file.txt"
    afile.write_text("x")
    with pytest.raises(oc.InputError, match="out_dir: .* not a directory"):
        export_c(pendulum, afile, inputs=INPUTS, gains=gains)
    (tmp_path / "busy").mkdir()
    (tmp_path / "busy" / "notes.txt").write_text("mine")
    with pytest.raises(oc.InputError, match="out_dir: .* not empty"):
        export_c(pendulum, tmp_path / "busy", inputs=INPUTS, gains=gains)
    with pytest.raises(oc.InputError, match="inputs: unknown parameter 'thrust'"):
        export_c(pendulum, tmp_path / "a", inputs=["thrust"])
    with pytest.raises(oc.InputError, match="name:"):
        export_c(pendulum, tmp_path / "a", name="2fast")
    with pytest.raises(oc.InputError, match="periods:"):
        export_c(pendulum, tmp_path / "a", periods=0)
    with pytest.raises(oc.InputError, match="u_lower/u_upper"):
        export_c(pendulum, tmp_path / "a", inputs=INPUTS, u_lower=[1, 1], u_upper=[0, 0])
    with pytest.raises(oc.InputError, match="perturbation:"):
        export_c(pendulum, tmp_path / "a", perturbation=[1.0])
    with pytest.raises(oc.InputError, match="structure:"):
        export_c(pendulum, tmp_path / "a", structure="fast")
    with pytest.raises(oc.InputError, match="input_units:"):
        export_c(pendulum, tmp_path / "a", inputs=INPUTS, input_units=["s"])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["busy", "file.txt"]


def test_failed_export_leaves_nothing(pendulum, tmp_path, monkeypatch):
    def boom(*args, **kwargs):
        raise RuntimeError("disk full")

    monkeypatch.setattr(cg_mod, "_manifest", boom)
    with pytest.raises(RuntimeError, match="disk full"):
        export_c(pendulum, tmp_path / "out", inputs=INPUTS)
    assert list(tmp_path.iterdir()) == []


def test_expected_output_is_the_closed_loop_simulation(pendulum, gains):
    from scipy.integrate import solve_ivp

    exp = expected_example_output(pendulum, inputs=INPUTS, gains=gains, periods=3, **LIMITS)
    assert (exp["periods"], exp["steps"]) == (3, 30)
    # Independent reference: the pendulum written out here, integrated by scipy's DOP853, with
    # the clipped law u = clip(u* − K_k (x(t_k) − x*_k)) held over each segment.
    c = np.array(pendulum.p_values, dtype=float)  # damping, stiffness, forcing
    idx = [pendulum.system.param_names.index(n) for n in INPUTS]
    h = pendulum.period / pendulum.segments
    x, t = pendulum.nodes[0] + default_perturbation(pendulum), float(pendulum.times[0])
    for j in range(3 * pendulum.segments):
        k = j % pendulum.segments
        cj = c.copy()
        cj[idx] = np.clip(c[idx] - gains[k] @ (x - pendulum.nodes[k]), LIMITS["u_lower"],
                          LIMITS["u_upper"])

        def rhs(tt, y, cj=cj):
            return [y[1], -cj[0] * y[1] - cj[1] * np.sin(y[0]) + cj[2] * np.cos(tt)]

        x = solve_ivp(rhs, (t, t + h), x, method="DOP853", rtol=1e-12, atol=1e-13).y[:, -1]
        t += h
    # The segment integrator is RK8 with 4 steps per segment: agreement to ~1e-9.
    np.testing.assert_allclose(exp["final_state"], x, rtol=1e-7, atol=1e-8)
    np.testing.assert_allclose(
        expected_final_state(pendulum, inputs=INPUTS, gains=gains, periods=3, **LIMITS), x,
        rtol=1e-7, atol=1e-8)
    far = expected_example_output(pendulum, perturbation=[2e3, 0.0], periods=2)
    assert far == {"final_state": [None, None], "periods": 2, "steps": 0}


# ----------------------------------------------------------------------------- with compiler
@needs_cc
def test_compiled_functions_match_python(built, pendulum):
    ext = load_export(built.out_dir)
    refs = _references(pendulum)
    rng = np.random.default_rng(11)
    for key, f in ext.items():
        assert f.name_in() == built.functions[key].name_in()
        assert f.name_out() == built.functions[key].name_out()
        for _ in range(5):
            args = _random_args(key, rng)
            out = f(*args)
            out = [out] if f.n_out() == 1 else list(out)
            for a, b in zip(out, refs[key](*args), strict=True):
                _close(a, b)


@needs_cc
def test_example_matches_python_closed_loop(built, pendulum, gains):
    run = subprocess.run([str(built.example)], capture_output=True, text=True, check=True,
                         timeout=60)
    got = json.loads(run.stdout)
    assert run.stdout.count("{") == 1
    exp = expected_example_output(pendulum, inputs=INPUTS, gains=gains, periods=6, **LIMITS)
    assert (got["periods"], got["steps"]) == (exp["periods"], exp["steps"]) == (6, 60)
    np.testing.assert_allclose(got["final_state"], exp["final_state"], rtol=1e-9, atol=1e-9)
    # The limits are active, and the loop has pulled the pendulum back onto the orbit.
    lin = linearize_periodic(pendulum, INPUTS)
    sim = simulate_periodic_feedback(pendulum, lin, gains, built.x_start, periods=6, **LIMITS)
    assert sim.saturated_fraction > 0
    assert sim.final_error < 1e-2 * np.linalg.norm(built.perturbation)


@needs_cc
def test_controller_step_is_the_clipped_law(built, pendulum, gains):
    lib = ctypes.CDLL(str(built.library))
    step = lib.pend_controller_step
    step.argtypes = [ctypes.c_int, ctypes.POINTER(ctypes.c_double),
                     ctypes.POINTER(ctypes.c_double)]
    step.restype = ctypes.c_int
    rng = np.random.default_rng(5)
    lo, hi = np.array(LIMITS["u_lower"]), np.array(LIMITS["u_upper"])
    u_trim = pendulum.p_values[pendulum.system.param_index(INPUTS)]
    for j in range(25):
        k = j % 13  # also k >= N (taken modulo N)
        x = pendulum.nodes[k % 10] + 0.05 * rng.normal(size=2)
        u = np.zeros(2)
        n_clip = step(k, x.ctypes.data_as(ctypes.POINTER(ctypes.c_double)),
                      u.ctypes.data_as(ctypes.POINTER(ctypes.c_double)))
        raw = u_trim - gains[k % 10] @ (x - pendulum.nodes[k % 10])
        np.testing.assert_allclose(u, np.clip(raw, lo, hi), rtol=1e-14, atol=1e-15)
        assert n_clip == int(np.sum((raw < lo) | (raw > hi)))
    assert step(-1, x.ctypes.data_as(ctypes.POINTER(ctypes.c_double)),
                u.ctypes.data_as(ctypes.POINTER(ctypes.c_double))) == -1


@needs_cc
def test_hand_written_c_is_strict_c99(built):
    cc = shutil.which("cc") or shutil.which("gcc")
    for src in ("pend_controller.c", "example.c"):
        run = subprocess.run([cc, "-std=c99", "-Wall", "-Wextra", "-pedantic", "-Werror",
                              "-fsyntax-only", src], cwd=built.out_dir, capture_output=True,
                             text=True)
        assert run.returncode == 0, run.stderr


@needs_cc
def test_open_loop_export_without_inputs(pendulum, tmp_path):
    res = export_c(pendulum, tmp_path / "open", structure="step", periods=4)
    build_export(res.out_dir)
    got = json.loads(subprocess.run([str(res.example)], capture_output=True, text=True,
                                    check=True).stdout)
    exp = expected_example_output(pendulum, periods=4)
    np.testing.assert_allclose(got["final_state"], exp["final_state"], rtol=1e-9, atol=1e-9)
    assert got["steps"] == 40
    ext = load_export(res.out_dir)
    assert ext["jac_u"].size_out(0) == (2, 0)


@needs_cc
def test_build_error_shows_compiler_output(pendulum, tmp_path):
    res = export_c(pendulum, tmp_path / "bad", structure="step")
    src = res.out_dir / "pend_controller.c"
    src.write_text(src.read_text() + "\nthis is not C;\n")
    with pytest.raises(BuildError, match="pend_controller.c"):
        build_export(res.out_dir)
    with pytest.raises(oc.InputError, match="not built yet"):
        load_export(res.out_dir)
