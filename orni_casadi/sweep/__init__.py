"""Design-space sweeps on Dask: the same code on one machine (default) or on a cluster.

``sweep(task, grid)`` solves a picklable task at every point of a grid on Dask worker
processes: by default a :class:`distributed.LocalCluster` started and closed on the spot,
with ``client=`` any cluster. Points are batched by grid lines and warm-started from their
neighbour's orbit; each finished batch is checkpointed at once, so a killed sweep re-run with
the same arguments recomputes only what was unfinished. A failed point is a row with
``converged=False`` and its message.

* :mod:`.grid` — :class:`Grid` (product of axes or a list of points) and its batches;
* :mod:`.task` — the task protocol and the generic :class:`OrbitTask`;
* :mod:`.store` — the checkpoint (one JSON file per batch);
* :mod:`.engine` — :func:`sweep` and :class:`SweepResult`;
* :mod:`~orni_casadi.sweep.figures` — maps and line plots of a sweep's table;
* :mod:`.examples` — a forced Duffing oscillator to try it on.
"""

from .engine import SweepResult, sweep
from .grid import Batch, Grid, as_grid
from .store import Checkpoint
from .task import OrbitSolver, OrbitTask, PointSolver, SweepTask, TaskInfo

__all__ = ["Batch", "Checkpoint", "Grid", "OrbitSolver", "OrbitTask", "PointSolver",
           "SweepResult", "SweepTask", "TaskInfo", "as_grid", "sweep"]
