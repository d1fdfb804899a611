"""Exception types of orni-casadi.

Bad input raises a subclass of :class:`ValueError` or :class:`TypeError` whose message names the
offending argument, key or value. A numerical method that fails returns a result with
``converged=False`` and a ``message``; it raises :class:`ConvergenceError` only where the caller
asked for it (``raise_on_failure=True``) or where no meaningful result exists.
"""

from __future__ import annotations


class OrniError(Exception):
    """Base class of every error raised on purpose by orni-casadi."""


class InputError(OrniError, ValueError):
    """An argument has the wrong shape, type or value (the message names it)."""


class ProblemFileError(InputError):
    """A problem file is missing a key, has an unknown key or an invalid value."""


class ConvergenceError(OrniError, RuntimeError):
    """An iterative method did not converge; ``result`` holds the last iterate if any.

    Parameters
    ----------
    message : str
        What did not converge and why.
    result : object, optional
        The non-converged result (e.g. the orbit with its last iterate).
    """

    def __init__(self, message: str, result: object | None = None) -> None:
        super().__init__(message)
        self.result = result


class SolverError(OrniError, RuntimeError):
    """An external solver (IPOPT, a Riccati or Schur routine) reported a failure status.

    Parameters
    ----------
    message : str
        What failed.
    status : str or int, optional
        The solver's status (e.g. IPOPT's ``return_status``).
    """

    def __init__(self, message: str, status: str | int | None = None) -> None:
        super().__init__(message)
        self.status = status


class NotStabilizableError(InputError):
    """A control design problem has no stabilising solution (not stabilisable/detectable)."""


class GuessDivergedError(InputError):
    """A simulation from the initial guess became non-finite (the guess is the input at fault).

    Parameters
    ----------
    message : str
        What blew up (from which state) and what to change.
    segment : int, optional
        The shooting segment where the state became non-finite.
    time : float, optional
        The time at which it did.
    """

    def __init__(self, message: str, *, segment: int | None = None,
                 time: float | None = None) -> None:
        super().__init__(message)
        self.segment = segment
        self.time = time


class BuildError(OrniError, RuntimeError):
    """Building generated code failed; ``output`` holds the compiler's messages.

    Parameters
    ----------
    message : str
        What failed (the command, the exit status).
    output : str
        The compiler's output, appended to the message.
    """

    def __init__(self, message: str, output: str = "") -> None:
        super().__init__(message if not output else f"{message}\n{output}")
        self.output = output


def check_flag(value: object, name: str) -> bool:
    """``value`` as a bool: True or False (numpy's too) or the integers 1 and 0.

    Parameters
    ----------
    value : bool
        The value to check.
    name : str
        The option's name, for the message.

    Raises
    ------
    InputError
        For anything else (a string "False" is not False), naming ``name``.
    """
    import numbers

    # numpy's bool is named bool_ before numpy 2 and bool since
    numpy_bool = type(value).__module__ == "numpy" and type(value).__name__ in ("bool_", "bool")
    if isinstance(value, bool) or numpy_bool or (
            isinstance(value, numbers.Integral) and value in (0, 1)):
        return bool(value)
    raise InputError(f"{name}: expected True or False, got {value!r}")
