"""The ``orni`` sub-commands of the ornithopter application, one module per command.

Each command is a :class:`~orni_casadi.cli.Command` registered in ``pyproject.toml`` under the
``orni.commands`` entry points (``trim = "orni_casadi.ornithopter.commands.trim:TRIM"``), which
is how ``orni`` finds it. :mod:`.common` holds what the commands share (the problem argument,
the model and trim from the flags, the result record), :mod:`.flags` the checks of the flags.
The six commands of the paper's analysis are importable from here as well (their earlier
home, ``orni_casadi.ornithopter.cli``, is this package).
"""

from .analyze import ANALYZE
from .export_c import EXPORT_C
from .lqr import LQR
from .simulate import SIMULATE
from .sting import STING
from .trim import TRIM

__all__ = ["ANALYZE", "EXPORT_C", "LQR", "SIMULATE", "STING", "TRIM"]
