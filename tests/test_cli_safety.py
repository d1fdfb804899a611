"""The command line never reports a wrong answer as success and never leaves a mixed folder.

One test per reproduction of the "no silent wrong answer" issue: failed and interrupted runs
of ``orni analyze`` (the folder holds the previous complete run, or the failed run's own
complete record), names from files kept inside ``--out``, Ctrl-C, unreadable problem files,
sizes and flags out of range, strict JSON with provenance, IPOPT progress and ``--max-iter``,
``--out`` checked before the work, and a few runs on mutated problem files.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from orni_casadi.cli import main

ROOT = Path(__file__).resolve().parents[1]
PROBLEM = ROOT / "problems" / "dietl_garcia_2008.toml"
TEXT = PROBLEM.read_text(encoding="utf-8")


def _strict(text: str):
    def refuse(token):
        raise AssertionError(f"non-strict JSON token {token}")

    return json.loads(text, parse_constant=refuse)


def _problem(tmp_path: Path, name: str, *replacements: tuple[str, str]) -> Path:
    text = TEXT
    for old, new in replacements:
        assert old in text, old
        text = text.replace(old, new)
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def _leftovers(folder: Path) -> list[str]:
    return [p.name for p in folder.parent.iterdir() if p.name.startswith(f".{folder.name}.")]


@pytest.fixture(scope="module")
def complete_run(tmp_path_factory) -> Path:
    """A complete, successful ``orni analyze`` folder (copied by the tests that change it)."""
    out = tmp_path_factory.mktemp("complete") / "res"
    assert main(["analyze", str(PROBLEM), "--out", str(out), "--quiet", "--duration",
                 "0.5"]) == 0
    return out


# ------------------------------------------------------------------ 3, 4, 6: result folders
def test_failed_analyze_replaces_the_old_success_by_its_own_record(complete_run, tmp_path,
                                                                   capsys):
    out = tmp_path / "res"
    shutil.copytree(complete_run, out)
    capsys.readouterr()
    bad = _problem(tmp_path, "fail.toml", ("max_iterations = 30", "max_iterations = 1"))
    assert main(["analyze", str(bad), "--out", str(out), "--quiet", "--json"]) == 1
    cap = capsys.readouterr()
    err = cap.err
    assert "trim failed" in err and "maximum number of iterations (1)" in err  # even --quiet
    assert _strict(cap.out) == _strict((out / "results.json").read_text())
    assert sorted(p.name for p in out.iterdir()) == ["manifest.json", "report.md",
                                                     "results.json"]
    res = _strict((out / "results.json").read_text())
    assert res["converged"] is False and "maximum number of iterations" in res["message"]
    assert res["mean_speed"] is None  # missing numbers are null, not NaN
    assert _strict((out / "manifest.json").read_text())["status"] == "failed"
    assert not _leftovers(out)


def _analyze_process(problem: Path, out: Path) -> subprocess.Popen:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    # A suite started in the background of a non-interactive shell inherits an ignored SIGINT,
    # and so would the command: give it the default disposition, as a terminal would.
    return subprocess.Popen([sys.executable, "-m", "orni_casadi", "analyze", str(problem),
                             "--out", str(out), "--duration", "0.5"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env, cwd=ROOT,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))


def test_killed_analyze_leaves_the_previous_complete_run(complete_run, tmp_path):
    """Interrupt and kill ``orni analyze`` at several moments into a folder that holds a
    complete run: the folder is that run, byte for byte, every time; the next run cleans the
    leftovers of the killed ones and commits its own complete record."""
    out = tmp_path / "res"
    shutil.copytree(complete_run, out)
    before = _snapshot(out)
    other = _problem(tmp_path, "other.toml", ('name = "dietl_garcia_2008"', 'name = "other"'))
    # SIGINT right after "[orni] trim:" lands while CasADi builds expressions, where it
    # used to be swallowed (exit 0, a committed run): repeated, it must never be lost.
    moments = [("[orni] trim:", signal.SIGINT)] * 3 + [
        ("[orni] trim:", signal.SIGTERM), ("[orni] free flight", signal.SIGKILL),
        ("[orni] figures into", signal.SIGINT)]
    for marker, sig in moments:
        proc = _analyze_process(other, out)
        seen = []
        for line in proc.stderr:
            seen.append(line)
            if line.startswith(marker):
                proc.send_signal(sig)
                break
        rest = proc.stderr.read()
        proc.wait(timeout=60)
        assert any(s.startswith(marker) for s in seen), "".join(seen) + rest
        if sig in (signal.SIGINT, signal.SIGTERM):
            assert proc.returncode == 128 + sig, (marker, sig, rest)
            assert "Traceback" not in rest and rest.strip().count("\n") == 0, rest
            assert f"interrupted by {signal.Signals(sig).name}" in rest
        else:
            assert proc.returncode == -signal.SIGKILL
        assert _snapshot(out) == before, (marker, sig)
    # The next run (here one that fails) removes what the killed runs left, then commits.
    bad = _problem(tmp_path, "fail.toml", ("max_iterations = 30", "max_iterations = 1"))
    assert main(["analyze", str(bad), "--out", str(out), "--quiet"]) == 1
    assert not _leftovers(out)
    assert _strict((out / "results.json").read_text())["converged"] is False


def _tree(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file()}


def test_a_rerun_keeps_the_users_files_and_other_folders(complete_run, tmp_path):
    """`orni analyze --out results/` again replaces its own outputs and nothing else."""
    out = tmp_path / "results"
    shutil.copytree(complete_run, out)
    (out / "notes.txt").write_text("my notes")
    sweep = out / "sweep"  # what the README's sweep example writes there
    from orni_casadi.io import commit_folder

    with commit_folder(sweep, command="orni sweep", owned=("*",)) as tmp:
        (tmp / "table.parquet").write_bytes(b"PAR1")
        (tmp / "checkpoint").mkdir()
        (tmp / "checkpoint" / "point-0.json").write_text("{}")
    kept = {k: v for k, v in _tree(out).items() if k == "notes.txt" or k.startswith("sweep")}
    assert main(["analyze", str(PROBLEM), "--out", str(out), "--quiet", "--duration",
                 "0.5"]) == 0
    after = _tree(out)
    assert {k: after.get(k) for k in kept} == kept
    man = _strict((out / "manifest.json").read_text())
    assert "notes.txt" not in man["files"] and "results.json" in man["files"]
    # a failed run's record keeps them too
    bad = _problem(tmp_path, "fail.toml", ("max_iterations = 30", "max_iterations = 1"))
    assert main(["analyze", str(bad), "--out", str(out), "--quiet"]) == 1
    after = _tree(out)
    assert {k: after.get(k) for k in kept} == kept
    assert not (out / "fig6_limit_cycle.png").exists()  # the successful run's figures went


def test_a_folder_orni_did_not_write_needs_force(tmp_path, capsys):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "thesis.tex").write_text("chapter 1")
    bad = _problem(tmp_path, "fail.toml", ("max_iterations = 30", "max_iterations = 1"))
    assert main(["analyze", str(bad), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "--out:" in err and "thesis.tex" in err and "--force" in err
    assert main(["analyze", str(bad), "--out", str(out), "--quiet", "--force"]) == 1
    assert (out / "thesis.tex").read_text() == "chapter 1"
    assert (out / "results.json").is_file()


def test_analyze_results_carry_provenance(complete_run):
    res = _strict((complete_run / "results.json").read_text())
    assert res["schema_version"] == 1 and res["converged"] is True
    pv = res["provenance"]
    assert pv["problem_sha256"] == hashlib.sha256(PROBLEM.read_bytes()).hexdigest()
    assert pv["settings"]["numerics"]["shooting_segments"] == 20
    assert pv["settings"]["flags"]["duration"] == 0.5 and pv["orni_casadi"]
    man = _strict((complete_run / "manifest.json").read_text())
    assert man["status"] == "complete" and "results.json" in man["files"]


# ------------------------------------------------------------------------- 5: output names
def test_names_from_files_stay_inside_out(tmp_path, capsys):
    evil = _problem(tmp_path, "evil.toml", ('name = "dietl_garcia_2008"', 'name = "../../evil"'))
    work = tmp_path / "w"
    work.mkdir()
    out = work / "o" / "a"
    proc = subprocess.run([sys.executable, "-m", "orni_casadi", "optimize", str(evil), "--out",
                           str(out), "--free", "C_h,C_t", "--elements", "4", "--max-iter",
                           "60", "--json"], capture_output=True, text=True, cwd=work,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    res = _strict(proc.stdout)  # stdout is the JSON alone: IPOPT's log went to stderr
    assert "iter    objective" in proc.stderr and "EXIT: Optimal Solution Found" in proc.stderr
    assert res["problem_file"] == str(out / "evil_optimal.toml")
    assert sorted(p.name for p in out.iterdir()) == ["evil_optimal.toml", "kinematics_power.png",
                                                     "manifest.json", "optimize.json"]
    assert not list(tmp_path.rglob("*evil_optimal*"))[1:]  # only the one inside --out
    assert res["provenance"]["settings"]["max_iter"] == 60


def test_optimize_max_iter_is_passed_to_ipopt_and_a_failure_recorded(tmp_path, capsys,
                                                                    monkeypatch):
    from orni_casadi.errors import SolverError
    from orni_casadi.ornithopter import tasks

    seen = {}

    def fake(model, **kw):
        seen.update(kw["ipopt_options"])
        raise SolverError("IPOPT: Maximum_Iterations_Exceeded after 3 iterations")

    monkeypatch.setattr(tasks, "optimal_kinematics", fake)
    out = tmp_path / "opt"
    code = main(["optimize", str(PROBLEM), "--out", str(out), "--max-iter", "3", "--json",
                 "--quiet"])
    cap = capsys.readouterr()
    assert code == 1 and seen["max_iter"] == 3
    assert "Maximum_Iterations_Exceeded" in cap.err and "--max-iter" in cap.err
    res = _strict(cap.out)
    assert res["success"] is False and res["schema_version"] == 1
    assert _strict((out / "optimize.json").read_text())["success"] is False
    assert main(["optimize", str(PROBLEM), "--out", str(out), "--max-iter", "-1"]) == 2
    assert "--max-iter" in capsys.readouterr().err


# ------------------------------------------------------------------------- 7: file reading
def test_unreadable_problem_files_are_clear_errors(tmp_path, capsys):
    latin = tmp_path / "latin.toml"
    latin.write_bytes(TEXT.replace("Dietl", "Dïetl", 1).encode("latin-1", "replace"))
    assert main(["trim", str(latin), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "latin.toml: not UTF-8 text: byte" in err and "Traceback" not in err
    assert main(["trim", "/dev/zero", "--quiet"]) == 2
    assert "/dev/zero: not a problem file: a device" in capsys.readouterr().err
    fifo = tmp_path / "fifo.toml"
    os.mkfifo(fifo)
    assert main(["trim", str(fifo), "--quiet"]) == 2
    assert "a pipe" in capsys.readouterr().err
    assert main(["optimize", str(PROBLEM), "--bounds", str(latin), "--quiet", "--out",
                 str(tmp_path / "o")]) == 2  # the bounds file is read the same way
    assert "latin.toml: not UTF-8 text" in capsys.readouterr().err


# ------------------------------------------------------------------------------- 8: bounds
def test_sizes_are_bounded_before_the_work(tmp_path, capsys):
    big = _problem(tmp_path, "big.toml", ("quadrature_points = 10",
                                          "quadrature_points = 100000"))
    assert main(["trim", str(big), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "[numerics].quadrature_points" in err and "100000" in err and "strips" in err
    out = tmp_path / "res"
    assert main(["analyze", str(PROBLEM), "--out", str(out), "--duration", "1e6"]) == 2
    err = capsys.readouterr().err
    assert "--duration: 1e+06 s needs" in err and "at most 250000" in err
    assert not out.exists()
    for bad in ("nan", "-1", "0", "inf"):
        assert main(["analyze", str(PROBLEM), "--out", str(out), "--duration", bad]) == 2
        assert "--duration" in capsys.readouterr().err


# -------------------------------------------------------------------------------- 9: flags
@pytest.mark.parametrize("flags, named", [
    (["--speed", "1e300"], "--speed"), (["--alpha", "nan"], "--alpha"),
    (["--speed", "-5"], "--speed"), (["--alpha", "1e9"], "--alpha"),
    (["--samples", "0"], "--samples"), (["--speed", "inf"], "--speed"),
])
def test_sting_flags_are_validated(capsys, flags, named):
    assert main(["sting", str(PROBLEM), "--quiet", *flags]) == 2
    err = capsys.readouterr().err
    assert f"orni sting: error: {named}: expected" in err and "periods" not in err


@pytest.mark.parametrize("argv, named", [
    (["trim", "--segments", "100000"], "--segments"),
    (["lqr", "--segments", "-3"], "--segments"),
    (["optimize", "--elements", "0"], "--elements"),
    (["optimize", "--speed", "nan"], "--speed"),
    (["optimize", "--gamma", "1e9"], "--gamma"),
    (["optimize", "--max-spectral-radius", "-1"], "--max-spectral-radius"),
    (["calibrate", "--max-evaluations", "0"], "--max-evaluations"),
])
def test_other_numeric_flags_are_validated(capsys, tmp_path, argv, named):
    extra = ["--out", str(tmp_path / "o")] if argv[0] in ("optimize", "calibrate") else []
    assert main([argv[0], str(PROBLEM), *argv[1:], "--quiet", *extra]) == 2
    assert f"{named}: expected" in capsys.readouterr().err


# ------------------------------------------------------------------- 10, 12: strict JSON
def test_failed_trim_json_is_strict_with_provenance(tmp_path, capsys):
    bad = _problem(tmp_path, "fail.toml", ("max_iterations = 30", "max_iterations = 1"))
    assert main(["trim", str(bad), "--json", "--quiet"]) == 1
    out = capsys.readouterr().out
    assert "NaN" not in out
    res = _strict(out)
    assert res["converged"] is False and res["mean_speed"] is None
    assert res["schema_version"] == 1
    assert res["provenance"]["problem_sha256"] == hashlib.sha256(bad.read_bytes()).hexdigest()
    assert res["provenance"]["settings"]["numerics"]["max_iterations"] == 1


# ------------------------------------------------------------------------------- 13: --out
def test_out_errors_name_the_flag_before_the_work(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    for cmd in (["analyze"], ["sting", "--speed", "7"], ["lqr"], ["optimize"], ["calibrate"]):
        assert main([cmd[0], str(PROBLEM), *cmd[1:], "--quiet", "--out",
                     str(blocker / "sub")]) == 2, cmd
        err = capsys.readouterr().err
        assert "error: --out: cannot create" in err and "[orni]" not in err, (cmd, err)
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "thesis.tex").write_text("precious")
    assert main(["analyze", str(PROBLEM), "--quiet", "--out", str(mine)]) == 2
    assert "--out:" in capsys.readouterr().err and (mine / "thesis.tex").exists()


# ------------------------------------------------------------- end to end on mutated files
@pytest.mark.parametrize("old, new", [
    ('V_eps = { value = 1e-3', 'V_eps = { value = 1e300'),
    ('mass = { value = 0.12', 'mass = { value = 1e30'),
    ('span = { value = 0.72', 'span = { value = 1e-12'),
])
def test_mutated_problems_end_to_end(tmp_path, capsys, old, new):
    f = _problem(tmp_path, "m.toml", (old, new), ("max_iterations = 30", "max_iterations = 2"))
    code = main(["trim", str(f), "--json", "--quiet"])
    cap = capsys.readouterr()
    assert code in (0, 1, 2), cap.err
    if code == 2:
        assert "error:" in cap.err and "Traceback" not in cap.err
        assert "give a better guess" not in cap.err  # the user gave no guess
        return
    res = _strict(cap.out)
    if code == 0:  # a success has finite headline numbers
        assert res["converged"] and all(v is not None for v in res["x0"])
        assert res["period"] is not None and res["mean_speed"] is not None
    else:
        assert res["converged"] is False and res["message"]


def test_trim_blow_up_from_the_tools_own_guess_says_what_to_change(tmp_path, capsys):
    f = _problem(tmp_path, "tiny.toml", ('span = { value = 0.72', 'span = { value = 1e-12'))
    assert main(["trim", str(f), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "automatic guess" in err and "became non-finite at t =" in err
    assert "[initial_state]" in err and "better guess" not in err


def test_ctrl_c_inside_the_solver_stays_an_interrupt():
    """CasADi turns a KeyboardInterrupt inside IPOPT into a solver failure; the optimisation
    commands turn it back into an interrupt (exit 130, outputs untouched)."""
    from orni_casadi import interrupt
    from orni_casadi.ornithopter.commands.common import solver_interrupts as _solver_interrupts

    for sig in (signal.SIGINT, signal.SIGTERM):  # under the handler every command runs with
        with interrupt.handling():
            with pytest.raises(KeyboardInterrupt), _solver_interrupts():
                try:
                    os.kill(os.getpid(), sig)
                    signal.getsignal(sig)  # let the handler run
                except KeyboardInterrupt:
                    pass  # what the solver does with it ...
                raise RuntimeError("IPOPT: NonIpopt_Exception_Thrown")  # ... and reports
            assert interrupt.received() == sig
    with interrupt.handling(), _solver_interrupts():  # no signal: nothing changes
        pass
