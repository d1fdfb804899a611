"""A sweep over a Dask cluster started from its own command lines, as on a real cluster: a
``dask scheduler`` and two ``dask worker`` processes on the loopback interface, the sweep's
client connecting to the scheduler's address. Its table is the embedded cluster's."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import orni_casadi as oc
from orni_casadi.sweep.engine import SINGLE_THREAD_ENV
from orni_casadi.sweep.examples import duffing_task

GRID = {"F": [0.2, 0.4, 0.6], "omega": np.linspace(0.8, 1.6, 5)}


def _wait_for(path: Path, seconds: float) -> dict:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        if path.exists() and path.stat().st_size:
            try:
                return json.loads(path.read_text())
            except json.JSONDecodeError:
                pass  # being written
        time.sleep(0.1)
    raise TimeoutError(f"{path} not written within {seconds} s")


def _stop(procs: list[subprocess.Popen]) -> None:
    for p in procs:
        p.terminate()
    for p in procs:
        try:
            p.wait(timeout=20)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


def test_sweep_on_a_command_line_cluster_equals_the_embedded_one(dask_client, tmp_path):
    distributed = pytest.importorskip("distributed")
    env = {**os.environ, **SINGLE_THREAD_ENV}
    dask = [sys.executable, "-m", "dask"]
    info = tmp_path / "scheduler.json"
    procs: list[subprocess.Popen] = []
    logs = [open(tmp_path / f"{name}.log", "w") for name in ("scheduler", "w1", "w2")]
    try:
        procs.append(subprocess.Popen(
            [*dask, "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
             "--scheduler-file", str(info)], env=env, stdout=logs[0], stderr=logs[0]))
        address = _wait_for(info, 60)["address"]
        assert address.startswith("tcp://127.0.0.1:")
        for log in logs[1:]:
            procs.append(subprocess.Popen(
                [*dask, "worker", address, "--nthreads", "1", "--nworkers", "1",
                 "--no-dashboard", "--host", "127.0.0.1"], env=env, stdout=log, stderr=log))
        with distributed.Client(address, timeout=60) as client:
            client.wait_for_workers(2, timeout=60)
            workers = client.scheduler_info()["workers"]
            assert len(workers) == 2
            assert all(w.startswith("tcp://127.0.0.1:") for w in workers)
            pids = client.run(os.getpid)  # two separate processes, neither this one
            res = oc.sweep(duffing_task(), GRID, client=client, progress=False)
        assert len(set(pids.values())) == 2 and os.getpid() not in pids.values()
    finally:
        _stop(procs)
        for log in logs:
            log.close()
    assert res.complete and res.computed == 15 and res.failed == 0
    embedded = oc.sweep(duffing_task(), GRID, client=dask_client, progress=False)
    pd.testing.assert_frame_equal(res.table, embedded.table)
    assert all(p.returncode is not None for p in procs)
