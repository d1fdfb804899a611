"""The checkpoint of a sweep: one small JSON file per finished point or batch, atomically.

Layout of a checkpoint folder::

    sweep.json            the task's and the grid's fingerprints (what the points belong to)
    point-00000042.json   one finished point of an unfinished batch: its values, its row and
                          the warm start it hands on (written by the worker as it finishes)
    batch-000012.json     one finished batch: its point indices, values, rows and timings
                          (replaces the batch's point files)

Every file appears whole or not at all (temporary file and rename), so a sweep killed at any
moment loses at most the points in flight; the next run with the same task and grid reuses the
finished batches and points — a batch resumes after its last finished point, from the orbit
that point handed on — and computes the rest. Point files need workers that see the
checkpoint folder (the local cluster does; a remote worker that cannot write there writes no
point files, and its batches are checkpointed whole). Floats are written with their shortest
exact representation, so a row read back is bit-identical to the row computed; NaN is written
as ``null`` and read back as NaN.
"""

from __future__ import annotations

import json
import math
import os
import shutil
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from ..errors import InputError
from ..io import dumps_strict, write_json_atomic
from .grid import Batch

__all__ = ["Checkpoint", "link_tree", "round_trip", "write_point"]

_META = "sweep.json"


def _batch_name(batch_id: int) -> str:
    return f"batch-{batch_id:06d}.json"


def _point_name(index: int) -> str:
    return f"point-{index:08d}.json"


def write_point(folder: str | Path, index: int, values: Sequence[float],
                row: Mapping[str, Any], offer: Any) -> bool:
    """Write one finished point of a batch (on the worker); False if the folder is not
    writable from here (a remote worker): the batch is then checkpointed whole.

    Parameters
    ----------
    folder : str or Path
        The checkpoint folder.
    index : int
        The point's index in the grid.
    values : sequence of float
        Its parameter values (in the grid's order).
    row : mapping
        Its row.
    offer : array-like or None
        The warm start it hands on (node states), stored as a nested list.
    """
    import numpy as np

    try:
        warm = None if offer is None else np.asarray(offer, dtype=float).tolist()
    except (TypeError, ValueError):
        warm = None  # not an array: the next point starts cold when resumed
    rec = {"index": int(index), "values": [float(v) for v in values], "row": dict(row),
           "warm": warm}
    if not Path(folder).is_dir():  # a worker on another machine: nothing to write into
        return False
    try:
        write_json_atomic(Path(folder) / _point_name(index), rec)
    except OSError:
        return False
    return True


class Checkpoint:
    """The batch files of one sweep under a folder.

    Parameters
    ----------
    path : str or Path
        The checkpoint folder (created if missing).
    task_fingerprint : str
        :meth:`SweepTask.fingerprint` of the task.
    grid_fingerprint : str
        :meth:`Grid.fingerprint` of the grid.
    resume : bool
        Reuse the batches found (True) or delete them first (False).

    Raises
    ------
    InputError
        ``resume`` and the folder holds the checkpoint of another task or grid (the message
        names ``checkpoint``).
    """

    def __init__(self, path: str | Path, *, task_fingerprint: str, grid_fingerprint: str,
                 resume: bool = True) -> None:
        self.path = Path(path)
        if self.path.exists() and not self.path.is_dir():
            raise InputError(f"checkpoint: {self.path} exists and is not a folder")
        meta = {"task": task_fingerprint, "grid": grid_fingerprint}
        old = self._read_meta()
        if old is not None and resume and (old.get("task"), old.get("grid")) != (
                meta["task"], meta["grid"]):
            raise InputError(f"checkpoint: {self.path} holds the checkpoint of another sweep "
                             "(different task or grid); give another folder, or start afresh "
                             "(resume=False / --no-resume)")
        if not resume or old is None:
            self.clear()
        self.path.mkdir(parents=True, exist_ok=True)
        if old is None or not resume:
            write_json_atomic(self.path / _META, {"schema_version": 1, **meta})

    def _read_meta(self) -> dict | None:
        try:
            return json.loads((self.path / _META).read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return None

    def clear(self) -> None:
        """Delete every batch and point file and the fingerprints (a fresh start)."""
        if not self.path.is_dir():
            return
        for p in self.path.iterdir():
            if p.name == _META or (p.name.startswith(("batch-", "point-"))
                                   and p.suffix == ".json") \
                    or p.name.startswith((".batch-", ".point-")):
                p.unlink(missing_ok=True)

    def points(self, batch: Batch) -> dict[int, tuple[dict, Any]]:
        """The finished points of an unfinished batch: index -> (row, warm start).

        Parameters
        ----------
        batch : Batch
            The batch.

        Returns
        -------
        dict
            Only points whose file matches the batch's values; warm starts as arrays.
        """
        import numpy as np

        out: dict[int, tuple[dict, Any]] = {}
        for i, vals in zip(batch.indices, batch.values, strict=True):
            try:
                rec = json.loads((self.path / _point_name(i)).read_text(encoding="utf-8"))
            except (OSError, ValueError):
                continue
            if rec.get("index") != i or rec.get("values") != list(vals) \
                    or not isinstance(rec.get("row"), dict):
                continue
            warm = rec.get("warm")
            out[i] = (_restore(rec["row"]), None if warm is None else np.array(warm))
        return out

    def load(self, batches: Sequence[Batch]) -> dict[int, dict]:
        """The finished batches among ``batches`` (a file that does not match is ignored).

        Parameters
        ----------
        batches : sequence of Batch
            The sweep's batches.

        Returns
        -------
        dict batch id -> record
            Each record as written by :meth:`write` (rows with NaN restored).
        """
        done: dict[int, dict] = {}
        for b in batches:
            p = self.path / _batch_name(b.id)
            try:
                rec = json.loads(p.read_text(encoding="utf-8"))
            except (OSError, ValueError):
                continue
            if (rec.get("indices") != list(b.indices)
                    or rec.get("values") != [list(v) for v in b.values]
                    or len(rec.get("rows", ())) != len(b.indices)):
                continue
            rec["rows"] = [_restore(r) for r in rec["rows"]]
            done[b.id] = rec
            # A kill between the batch file and the removal of its point files leaves them:
            # the batch file holds those points, so they go now (no resumed run removes them).
            for i in b.indices:
                (self.path / _point_name(i)).unlink(missing_ok=True)
        return done

    def write(self, batch: Batch, rows: Sequence[Mapping[str, Any]], *,
              timings: Mapping[str, Any] | None = None) -> dict:
        """Write one finished batch (atomically) and return its record as read back.

        Parameters
        ----------
        batch : Batch
            The batch.
        rows : sequence of dict
            Its rows, in the order of ``batch.indices``.
        timings : mapping, optional
            Seconds per point, build time, worker.

        Returns
        -------
        dict
            The record, rows with NaN for ``null`` (identical to what :meth:`load` returns).
        """
        rec = {"batch": batch.id, "indices": list(batch.indices),
               "values": [list(v) for v in batch.values], "rows": [dict(r) for r in rows],
               "timings": dict(timings or {})}
        path = write_json_atomic(self.path / _batch_name(batch.id), rec)
        for i in batch.indices:  # the batch file holds them now
            (self.path / _point_name(i)).unlink(missing_ok=True)
        back = json.loads(path.read_text(encoding="utf-8"))
        back["rows"] = [_restore(r) for r in back["rows"]]
        return back


def _restore(row: Mapping[str, Any]) -> dict:
    """JSON ``null`` numbers back to NaN (strings and booleans are never null)."""
    return {k: (math.nan if v is None else v) for k, v in row.items()}


def round_trip(rows: Sequence[Mapping[str, Any]]) -> list[dict]:
    """Rows as a checkpoint reads them back, without writing them anywhere.

    A sweep without a checkpoint passes its rows through this, so that its table is the one a
    checkpointed run gives (the same JSON conversion of numbers, NaN for ``null``).

    Parameters
    ----------
    rows : sequence of mapping
        Rows of a batch.

    Returns
    -------
    list of dict
    """
    return [_restore(r) for r in json.loads(dumps_strict(list(rows)))]


def link_tree(src: str | Path, dst: str | Path) -> None:
    """Copy a folder of files by hard links (a plain copy where links are not possible).

    Parameters
    ----------
    src : str or Path
        An existing folder (flat: files only).
    dst : str or Path
        The new folder (must not exist).
    """
    src, dst = Path(src), Path(dst)
    dst.mkdir(parents=True)
    for p in src.iterdir():
        if not p.is_file() or p.name.startswith("."):
            continue
        try:
            os.link(p, dst / p.name)
        except OSError:
            shutil.copy2(p, dst / p.name)
