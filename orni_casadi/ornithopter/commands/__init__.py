"""The ``orni`` sub-commands of the ornithopter application, one module per command.

Each command is a :class:`~orni_casadi.cli.Command` registered in ``pyproject.toml`` under the
``orni.commands`` entry points (``trim = "orni_casadi.ornithopter.commands.trim:TRIM"``), which
is how ``orni`` finds it. :mod:`.common` holds what the commands share (the problem argument,
the model and trim from the flags, the result record), :mod:`.flags` the checks of the flags.
The six commands of the paper's analysis are importable from here as well (their earlier
home, ``orni_casadi.ornithopter.cli``, is this package).
"""

# Loaded on first use (PEP 562): ``orni`` imports each command's own module through its entry
# point, and importing one must not import the others.
from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from .analyze import ANALYZE
    from .export_c import EXPORT_C
    from .lqr import LQR
    from .simulate import SIMULATE
    from .sting import STING
    from .trim import TRIM

__all__ = ["ANALYZE", "EXPORT_C", "LQR", "SIMULATE", "STING", "TRIM"]

_EXPORTS = {"ANALYZE": "analyze", "EXPORT_C": "export_c", "LQR": "lqr", "SIMULATE": "simulate",
            "STING": "sting", "TRIM": "trim"}


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{module}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
