"""Sweeps on a real two-process Dask cluster: rows against direct solves, failed points,
kill-and-resume, a worker that dies, and the ornithopter's ``orni sweep`` on a tiny grid."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import orni_casadi as oc
from orni_casadi.errors import InputError
from orni_casadi.sweep import Grid
from orni_casadi.sweep.examples import FlakyOrbitTask, duffing, duffing_task
from orni_casadi.sweep.task import sorted_multipliers

pytest.importorskip("distributed")

GRID = {"F": [0.2, 0.4, 0.6], "omega": np.linspace(0.8, 1.6, 5)}


def _row_multipliers(row: pd.Series, n: int) -> np.ndarray:
    return np.array([row[f"mu{k}_re"] + 1j * row[f"mu{k}_im"] for k in range(1, n + 1)])


def _check_rows_against_direct_solves(table: pd.DataFrame, task, names) -> int:
    """Every converged row equals a direct solve at its point, started from its state."""
    system0 = duffing(**task.kwargs)
    checked = 0
    for _, row in table[table["converged"]].iterrows():
        system = system0.with_params(**{n: row[n] for n in names})
        x0 = np.array([row["x0_x"], row["x0_v"]])
        orb = oc.find_periodic_orbit(system, x0, discretization=task.discretization,
                                     tol=task.tol, max_iter=task.max_iter)
        assert orb.converged
        mu = sorted_multipliers(oc.floquet(orb).multipliers)
        np.testing.assert_allclose(_row_multipliers(row, 2), mu, rtol=0, atol=1e-8)
        np.testing.assert_allclose([row["x0_x"], row["x0_v"]], orb.x0, atol=1e-8)
        assert row["spectral_radius"] == pytest.approx(np.max(np.abs(mu)), abs=1e-8)
        checked += 1
    return checked


def test_sweep_on_a_cluster_matches_direct_solves(dask_client, tmp_path):
    task = duffing_task()
    res = oc.sweep(task, GRID, client=dask_client, checkpoint=tmp_path / "ck",
                   progress=False)
    assert res.complete and res.computed == 15 and res.reused == 0 and res.failed == 0
    t = res.table
    assert list(t.columns[:6]) == ["F", "omega", "converged", "message", "iterations",
                                   "period"]
    assert list(t.columns[6:]) == ["x0_x", "x0_v", "mu1_re", "mu1_im", "mu2_re", "mu2_im",
                                   "spectral_radius", "stable", "mean_x"]
    # Grid order (C order of the axes) and the values.
    np.testing.assert_array_equal(t[["F", "omega"]].to_numpy(), Grid(GRID).points)
    assert _check_rows_against_direct_solves(t, task, ["F", "omega"]) == 15
    ds = res.to_xarray()
    assert dict(ds.sizes) == {"F": 3, "omega": 5}
    assert float(ds["spectral_radius"].sel(F=0.4, omega=1.2, method="nearest")) == pytest.approx(
        t.loc[(t.F == 0.4) & np.isclose(t.omega, 1.2), "spectral_radius"].item())
    assert "15/15 points" in repr(res) and "\n" not in repr(res)
    # Resumed from the checkpoint: nothing recomputed, the same table.
    again = oc.sweep(task, GRID, client=dask_client, checkpoint=tmp_path / "ck",
                     progress=False)
    assert again.reused == 15 and again.computed == 0
    pd.testing.assert_frame_equal(again.table, t)


def test_a_point_without_orbit_is_a_row_with_its_message(dask_client):
    # omega = 0: the vector field is infinite, no orbit (warm-started from omega = 1).
    task = duffing_task()
    res = oc.sweep(task, {"F": [0.3, 0.5], "omega": [0.0, 1.0, 1.2]}, client=dask_client,
                   progress=False)
    assert res.complete and len(res.table) == 6 and res.failed == 2
    bad = res.table[res.table.omega == 0.0]
    assert len(bad) == 2 and not bad["converged"].any() and not bad["stable"].any()
    assert all(m and "converged" not in m[:9] for m in bad["message"])
    assert bad["spectral_radius"].isna().all() and bad["x0_x"].isna().all()
    assert _check_rows_against_direct_solves(res.table, task, ["F", "omega"]) == 4
    # An error inside a point's solve (a negative period) is a row too, not a crash.
    res = oc.sweep(task, [{"period": 2 * np.pi}, {"period": -1.0}], client=dask_client,
                   progress=False)
    assert res.complete and res.failed == 1
    msg = res.table.loc[1, "message"]
    assert "period" in msg and "InputError" in msg, msg


def test_explicit_points(dask_client):
    pts = [{"omega": 1.0, "F": 0.3}, {"omega": 1.1, "F": 0.35}, {"omega": 1.3, "F": 0.2}]
    res = oc.sweep(duffing_task(), pts, client=dask_client, progress=False)
    assert res.complete and list(res.table["omega"]) == [1.0, 1.1, 1.3]
    _check_rows_against_direct_solves(res.table, duffing_task(), ["omega", "F"])
    with pytest.raises(InputError, match="to_xarray"):
        res.to_xarray()


_KILL_SCRIPT = textwrap.dedent("""
    import sys
    import numpy as np
    import orni_casadi as oc
    from orni_casadi.sweep.examples import duffing_task
    if __name__ == "__main__":
        grid = {"F": np.linspace(0.1, 0.6, 60), "omega": np.linspace(0.9, 1.5, 4)}
        oc.sweep(duffing_task(), grid, workers=1, checkpoint=sys.argv[1], progress=False)
""")
_KILL_GRID = {"F": np.linspace(0.1, 0.6, 60), "omega": np.linspace(0.9, 1.5, 4)}


def test_killed_sweep_resumes_and_gives_the_same_table(dask_client, tmp_path):
    ck = tmp_path / "ck"
    script = tmp_path / "run.py"
    script.write_text(_KILL_SCRIPT)
    proc = subprocess.Popen([sys.executable, str(script), str(ck)], start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and proc.poll() is None:
            if len(list(ck.glob("batch-*.json"))) >= 3:
                break
            time.sleep(0.02)
    finally:  # the machine going down: the client and its workers, at once
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    finished = len(list(ck.glob("batch-*.json")))
    # Point files of the batch in flight are kept too. A kill between a batch file's write
    # and the removal of its point files leaves those behind: they are not reused twice.
    done = {i for f in ck.glob("batch-*.json")
            for i in json.loads(f.read_text(encoding="utf-8"))["indices"]}
    points = sum(int(f.stem.split("-")[1]) not in done for f in ck.glob("point-*.json"))
    assert 3 <= finished < 60, "the sweep should have been killed part-way"
    # One batch (4 points) in flight; a kill after its 4th point and before its batch file
    # leaves all 4 point files.
    assert points <= 4
    resumed = oc.sweep(duffing_task(), _KILL_GRID, client=dask_client, checkpoint=ck,
                       progress=False)
    assert resumed.complete and resumed.reused == 4 * finished + points
    assert not list(ck.glob("point-*.json"))  # all in batch files now
    assert resumed.reused > 0 and resumed.reused + resumed.computed == 240
    whole = oc.sweep(duffing_task(), _KILL_GRID, client=dask_client, progress=False)
    pd.testing.assert_frame_equal(resumed.table, whole.table)
    # --no-resume: everything again.
    fresh = oc.sweep(duffing_task(), {"F": [0.2], "omega": [1.0, 1.2]}, client=dask_client,
                     checkpoint=tmp_path / "ck2", progress=False)
    assert fresh.computed == 2
    fresh = oc.sweep(duffing_task(), {"F": [0.2], "omega": [1.0, 1.2]}, client=dask_client,
                     checkpoint=tmp_path / "ck2", resume=False, progress=False)
    assert fresh.computed == 2 and fresh.reused == 0


class _InterruptAt:
    """A task whose solver is interrupted (Ctrl-C) at one point of its batch."""

    def __init__(self, task, omega: float) -> None:
        self.task, self.omega = task, omega

    def fingerprint(self) -> str:
        return "interrupt-at-" + self.task.fingerprint()

    def info(self):
        return self.task.info()

    def build(self):
        inner, omega = self.task.build(), self.omega

        class Solver:
            def solve(self, values, warm):
                if values["omega"] == omega:
                    raise KeyboardInterrupt
                return inner.solve(values, warm)

        return Solver()


def test_a_batch_resumes_after_its_last_finished_point(tmp_path):
    """Points are checkpointed one by one: a batch interrupted at its fifth point keeps the
    first four, and the next run solves only the rest, from the orbit the fourth handed on,
    to the same rows as an uninterrupted run."""
    from orni_casadi.sweep.engine import run_batch
    from orni_casadi.sweep.store import Checkpoint

    task = duffing_task()
    grid = Grid({"F": [0.3], "omega": np.linspace(0.9, 1.5, 7)})
    info = task.info()
    (batch,) = grid.batches(info.nominal)
    store = Checkpoint(tmp_path / "ck", task_fingerprint=task.fingerprint(),
                       grid_fingerprint=grid.fingerprint())
    fifth = batch.values[4][grid.names.index("omega")]
    with pytest.raises(KeyboardInterrupt):
        run_batch(_InterruptAt(task, fifth), batch, grid.names, info, str(store.path))
    kept = store.points(batch)
    assert sorted(kept) == sorted(batch.indices[:4])
    resumed = run_batch(task, batch, grid.names, info, str(store.path), kept)
    assert resumed["reused"] == 4 and len(resumed["timings"]["point_seconds"]) == 3
    whole = run_batch(task, batch, grid.names, info)
    assert resumed["rows"] == whole["rows"]
    store.write(batch, resumed["rows"])
    assert not list(store.path.glob("point-*.json"))



def test_point_files_a_kill_left_beside_their_finished_batch_are_removed_on_resume(tmp_path):
    """Killed between a batch file and the removal of its point files: the next run reads
    the batch and removes them (they are not points of a batch in flight)."""
    from orni_casadi.sweep.engine import run_batch
    from orni_casadi.sweep.store import Checkpoint, write_point

    task = duffing_task()
    grid = Grid({"F": [0.3], "omega": np.linspace(0.9, 1.5, 3)})
    info = task.info()
    (batch,) = grid.batches(info.nominal)
    store = Checkpoint(tmp_path / "ck", task_fingerprint=task.fingerprint(),
                       grid_fingerprint=grid.fingerprint())
    rows = run_batch(task, batch, grid.names, info)["rows"]
    store.write(batch, rows)
    for i, v, row in zip(batch.indices, batch.values, rows, strict=True):  # as a kill left them
        write_point(store.path, i, v, row, None)
    assert len(list(store.path.glob("point-*.json"))) == 3
    assert list(store.load([batch])) == [batch.id]
    assert not list(store.path.glob("point-*.json"))

def test_a_dead_worker_is_replaced_and_its_batch_rerun(dask_client, tmp_path):
    marker = tmp_path / "died"
    grid = {"F": [0.2, 0.4], "omega": [1.0, 1.2, 1.4]}
    flaky = FlakyOrbitTask(duffing_task(), die_at={"F": 0.4, "omega": 1.4}, marker=str(marker))
    res = oc.sweep(flaky, grid, client=dask_client, progress=False)
    assert marker.exists(), "the worker should have died once"
    assert res.complete and res.computed == 6
    plain = oc.sweep(duffing_task(), grid, client=dask_client, progress=False)
    pd.testing.assert_frame_equal(res.table, plain.table)


def test_progress_of_a_sweep(dask_client, capsys):
    """progress=: quiet by default; a callable gets one count per finished batch (points
    done of the grid's, failed ones shown); True draws the bar on stderr."""
    grid = {"F": [0.2, 0.4], "omega": [1.0, 1.2]}   # two batches of two points
    capsys.readouterr()
    oc.sweep(duffing_task(), grid, client=dask_client)
    assert capsys.readouterr() == ("", "")
    msgs = []
    res = oc.sweep(duffing_task(), grid, client=dask_client, progress=msgs.append)
    assert res.complete and res.failed == 0
    assert capsys.readouterr() == ("", "")
    assert [str(m) for m in msgs] == ["sweep: 2/4 pt, failed 0", "sweep: 4/4 pt, failed 0"]
    assert [(m.stage, m.done, m.total, m.fraction) for m in msgs] == [
        ("sweep", 2, 4, 0.5), ("sweep", 4, 4, 1.0)]
    oc.sweep(duffing_task(), grid, client=dask_client, progress=True)
    out, err = capsys.readouterr()
    assert out == "" and "sweep: 100%" in err and "4/4" in err and "failed=0" in err
    with pytest.raises(InputError, match="^progress"):
        oc.sweep(duffing_task(), grid, client=dask_client, progress="quiet")


def test_input_errors(dask_client, tmp_path):
    with pytest.raises(InputError, match="unknown parameter"):
        oc.sweep(duffing_task(), {"stiffness": [1.0]}, client=dask_client, progress=False)
    with pytest.raises(InputError, match="workers"):
        oc.sweep(duffing_task(), GRID, client=dask_client, workers=2, progress=False)
    with pytest.raises(InputError, match="workers"):
        oc.sweep(duffing_task(), GRID, workers=0, progress=False)
    with pytest.raises(InputError, match="task"):
        oc.sweep(object(), GRID, client=dask_client, progress=False)
    oc.sweep(duffing_task(), {"F": [0.2]}, client=dask_client, checkpoint=tmp_path / "c",
             progress=False)
    with pytest.raises(InputError, match="checkpoint"):
        oc.sweep(duffing_task(), {"F": [0.3]}, client=dask_client, checkpoint=tmp_path / "c",
                 progress=False)


# ------------------------------------------------------------------------- ornithopter
ROOT = Path(__file__).resolve().parents[2]
PROBLEM = ROOT / "problems" / "dietl_garcia_2008.toml"


def test_orni_sweep_tiny_ornithopter_grid_on_a_scheduler(dask_client, tmp_path):
    from orni_casadi.cli import main
    from orni_casadi.ornithopter import Ornithopter, load_problem
    from orni_casadi.ornithopter.analysis import trim

    out = tmp_path / "sweep"
    addr = dask_client.scheduler.address
    argv = [str(PROBLEM), "--grid", "delta_e=8:9:2", "--out", str(out), "--scheduler",
            addr, "--quiet", "--json"]
    assert main(["sweep", *argv]) == 0
    summary = json.loads((out / "sweep.json").read_text())
    assert summary["complete"] and summary["computed"] == 2 and summary["reused"] == 0
    assert summary["provenance"]["command"] == "orni sweep"
    assert sorted(summary["figures"]) == ["fig_flight_path_angle.png", "fig_mean_power.png",
                                          "fig_spectral_radius.png"]
    table = pd.read_parquet(out / "table.parquet")
    assert len(table) == 2 and table["converged"].all()
    np.testing.assert_allclose(table["delta_e"], np.radians([8.0, 9.0]))
    assert {"x0_U", "x0_Theta", "mean_flight_path_angle_deg", "mean_power"} <= set(table)
    model = Ornithopter(load_problem(PROBLEM))
    for _, row in table.iterrows():
        tr = trim(model, system=model.system_with(delta_e=row["delta_e"]),
                  guess=[row["x0_U"], row["x0_W"], row["x0_Q"], row["x0_Theta"]])
        mu = sorted_multipliers(tr.floquet.multipliers)
        np.testing.assert_allclose(_row_multipliers(row, 4), mu, rtol=0, atol=1e-8)
        assert row["mean_flight_path_angle_deg"] == pytest.approx(
            tr.mean_flight_path_angle_deg, abs=1e-6)
    # The checkpoint is in the committed folder; a re-run reuses it.
    assert len(list((out / "checkpoint").glob("batch-*.json"))) == 1
    assert main(["sweep", *argv]) == 0
    summary = json.loads((out / "sweep.json").read_text())
    assert summary["reused"] == 2 and summary["computed"] == 0
    pd.testing.assert_frame_equal(pd.read_parquet(out / "table.parquet"), table)


@pytest.mark.parametrize("grid, match", [
    ("delta_e=-5:-4", "NAME=START:STOP:COUNT"), ("delta_e=-5:-4:0", "COUNT"),
    ("delta_e=a:-4:2", "numbers"), ("nope=1:2:2", "not a parameter"),
    ("delta_e=-5:-4:1", "COUNT 1")])
def test_orni_sweep_bad_grid_flags(tmp_path, capsys, grid, match):
    from orni_casadi.cli import main

    rc = main(["sweep", str(PROBLEM), "--grid", grid, "--out", str(tmp_path / "o"),
               "--workers", "1", "--quiet"])
    assert rc == 2
    assert match in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_orni_trim_set_is_in_problem_file_units(capsys):
    from orni_casadi.cli import main

    assert main(["trim", str(PROBLEM), "--set", "delta_e=6", "--json", "--quiet"]) == 0
    got = json.loads(capsys.readouterr().out)
    from orni_casadi.ornithopter import Ornithopter, load_problem
    from orni_casadi.ornithopter.analysis import trim

    model = Ornithopter(load_problem(PROBLEM))
    tr = trim(model, system=model.system_with(delta_e=np.radians(6.0)))
    np.testing.assert_allclose(got["x0"], tr.orbit.x0, atol=1e-9)
    assert got["provenance"]["settings"]["flags"]["set"] == ["delta_e=6"]
    assert main(["trim", str(PROBLEM), "--set", "delta_e", "--quiet"]) == 2
    assert main(["trim", str(PROBLEM), "--set", "nope=1", "--quiet"]) == 2
    assert main(["trim", str(PROBLEM), "--set", "delta_e=inf", "--quiet"]) == 2


# ------------------------------------------------------------------ incomplete sweeps
class _BrokenBuild:
    """A task whose solver cannot be built on the workers (a batch-level failure)."""

    def __init__(self, task):
        self.task = task

    def fingerprint(self):
        return "broken-" + self.task.fingerprint()

    def info(self):
        return self.task.info()

    def build(self):
        raise RuntimeError("no solver on this worker")


def _by_value():
    import cloudpickle

    cloudpickle.register_pickle_by_value(sys.modules[__name__])


def test_a_batch_that_cannot_run_leaves_an_incomplete_sweep(dask_client, tmp_path):
    _by_value()
    res = oc.sweep(_BrokenBuild(duffing_task()), {"F": [0.2, 0.3], "omega": [1.0, 1.2]},
                   client=dask_client, checkpoint=tmp_path / "ck", progress=False)
    assert not res.complete and len(res.table) == 0 and res.computed == 0
    assert len(res.errors) == 2 and "no solver on this worker" in res.errors[0]
    assert "INCOMPLETE" in repr(res)


def test_orni_sweep_exits_1_when_the_sweep_did_not_complete(dask_client, tmp_path,
                                                            monkeypatch, capsys):
    from orni_casadi.cli import main
    from orni_casadi.ornithopter import sweep_task

    _by_value()

    class Broken(sweep_task.OrnithopterSweep):
        def build(self):
            raise RuntimeError("no solver on this worker")

    monkeypatch.setattr(sweep_task, "OrnithopterSweep", Broken)
    out = tmp_path / "o"
    rc = main(["sweep", str(PROBLEM), "--grid", "delta_e=8:9:2", "--out", str(out),
               "--scheduler", dask_client.scheduler.address, "--quiet"])
    assert rc == 1
    assert "incomplete" in capsys.readouterr().err
    summary = json.loads((out / "sweep.json").read_text())
    assert not summary["complete"] and summary["rows"] == 0 and summary["points"] == 2
    assert json.loads((out / "manifest.json").read_text())["status"] == "incomplete"
