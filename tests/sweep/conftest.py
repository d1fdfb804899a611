"""A real Dask cluster for the sweep tests: two worker processes, started and closed here
(the dashboard on a free port: test files on other workers start clusters of their own)."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def dask_client():
    distributed = pytest.importorskip("distributed")
    from orni_casadi.sweep.engine import SINGLE_THREAD_ENV

    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                       dashboard_address=":0", env=dict(SINGLE_THREAD_ENV))
    client = distributed.Client(cluster)
    try:
        yield client
    finally:
        client.close()
        cluster.close()
