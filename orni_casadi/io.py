"""Result files written whole or not at all (temporary file, then an atomic rename)."""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

__all__ = ["atomic_path", "write_json_atomic", "write_text_atomic"]


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; on success it replaces ``path`` atomically.

    The file gets the usual permissions (0666 less the umask), not the private ones of a
    temporary file; on an exception the temporary file is removed and ``path`` is untouched.

    Parameters
    ----------
    path : str or Path
        The final file (its folder is created if needed).

    Yields
    ------
    Path
        The temporary file to write.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=path.suffix, dir=path.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)


def write_text_atomic(path: str | Path, text: str) -> Path:
    """Write ``text`` to ``path`` via a temporary file in the same folder.

    Parameters
    ----------
    path : str or Path
        The file.
    text : str
        Its content (UTF-8).

    Returns
    -------
    Path
    """
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(path)


def write_json_atomic(path: str | Path, obj: Any) -> Path:
    """Write ``obj`` as indented JSON (NaN allowed) atomically.

    Parameters
    ----------
    path : str or Path
        The file.
    obj : object
        JSON-serialisable.

    Returns
    -------
    Path
    """
    return write_text_atomic(path, json.dumps(obj, indent=2, allow_nan=True) + "\n")
