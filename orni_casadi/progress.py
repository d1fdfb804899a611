"""Progress of long library calls: one keyword, ``progress=``, one reporter.

The long calls (:func:`~orni_casadi.continue_orbit`, :func:`~orni_casadi.sweep`, the
ornithopter's ``continue_trim``, ``stability_map`` and ``plan_manoeuvre``) are quiet by
default and take ``progress=``, turned into a :class:`Progress` reporter by
:func:`as_progress`:

``False`` or ``None`` (the default)
    Nothing is reported.
``True``
    Lines on stderr, written through tqdm (a line never breaks an open bar) and prefixed
    with the call's label (``[continue] step 3/100: w = 0.86``), and a ``tqdm.auto`` bar
    (a widget in a notebook) where the call has a count: steps, points, IPOPT iterations.
a callable
    Called as ``progress(message)`` with one positional argument, a
    :class:`ProgressMessage`: a short ``str`` (no prefix, no newline) that also carries
    ``stage``, ``done``, ``total`` and ``fraction``. Any function of one string (``print``,
    ``logging.info``, ``lambda m: ...``) therefore works as it is; one that drives its own
    bar reads ``message.fraction``. Where a call counts, the callable gets one message per
    count instead of a bar.
a :class:`Progress`
    Used as it is: how a call hands its reporter to the calls it makes, and how a caller
    sends lines to a function of its own while keeping tqdm bars on stderr
    (``Progress(say, bars=True)``, what the ``orni`` commands do).

The module sits at the bottom of the package's layers (it imports nothing of it but its
error type), so that every layer can report the same way.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from typing import Any

from .errors import InputError, check_flag

__all__ = ["QUIET", "Counter", "Progress", "ProgressMessage", "as_progress"]


class ProgressMessage(str):
    """One progress message: the text, and where the call is in its count, if it counts.

    Parameters
    ----------
    text : str
        The message, short and without a prefix.
    stage : str
        What the call is doing (``"step"``, ``"sweep"``, ``"ipopt"``, ``"trim"``, ...; the
        stages of each call are listed in its ``progress`` parameter).
    done : int, optional
        Items done in the current count (None: the message is not a count).
    total : int, optional
        Items of the count, if known (an upper bound for a continuation's ``max_steps``;
        None for IPOPT's iterations).
    """

    stage: str
    done: int | None
    total: int | None

    def __new__(cls, text: str, *, stage: str = "", done: int | None = None,
                total: int | None = None) -> ProgressMessage:
        self = super().__new__(cls, text)
        self.stage, self.done, self.total = str(stage), done, total
        return self

    def __getnewargs_ex__(self) -> tuple[tuple, dict]:
        # a str subclass pickles its text only; the count goes with it
        return (str(self),), {"stage": self.stage, "done": self.done, "total": self.total}

    @property
    def fraction(self) -> float | None:
        """``done / total`` in [0, 1], or None where there is no count or no total."""
        if self.done is None or not self.total:
            return None
        return min(1.0, max(0.0, self.done / self.total))


def _stderr_line(text: str) -> None:
    # tqdm.write moves an open bar out of the way and redraws it below the line
    from tqdm.auto import tqdm

    tqdm.write(text, file=sys.stderr)


class Progress:
    """A reporter: where a call's progress lines and counts go.

    Parameters
    ----------
    lines : callable, optional
        ``lines(message)`` receives every :class:`ProgressMessage`. Default: written on
        stderr through tqdm as ``[label] message``.
    bars : bool
        Counts as ``tqdm.auto`` bars on stderr; False: one message per count to ``lines``.
    label : str
        Prefix of the stderr lines (the call's name); see :meth:`relabel`.
    enabled : bool
        False: report nothing (:data:`QUIET`).
    """

    def __init__(self, lines: Callable[[str], Any] | None = None, *, bars: bool = False,
                 label: str = "orni", enabled: bool = True):
        if lines is not None and not callable(lines):
            raise InputError(f"lines: expected a callable, got {lines!r}")
        self.lines, self.bars, self.label = lines, bool(bars), str(label)
        self.enabled = bool(enabled)

    def __bool__(self) -> bool:
        return self.enabled

    def __repr__(self) -> str:
        if not self.enabled:
            return "Progress(quiet)"
        to = "stderr" if self.lines is None else getattr(self.lines, "__name__", "callable")
        return f"Progress(lines to {to}, bars={self.bars}, label={self.label!r})"

    def relabel(self, label: str) -> Progress:
        """The same reporter with another label (it changes the stderr lines only).

        Parameters
        ----------
        label : str
            The new label.

        Returns
        -------
        Progress
        """
        return Progress(self.lines, bars=self.bars, label=label, enabled=self.enabled)

    def __call__(self, text: str, *, stage: str = "", done: int | None = None,
                 total: int | None = None) -> None:
        """Report one line.

        A reporter is itself a callable of the protocol, so it can be passed wherever a
        ``progress(message)`` function is expected.

        Parameters
        ----------
        text : str
            The message.
        stage : str
            Its stage (kept from ``text`` when that is a :class:`ProgressMessage` already).
        done, total : int, optional
            Its count.
        """
        if not self.enabled:
            return
        if isinstance(text, ProgressMessage) and not stage and done is None:
            msg = text
        else:
            msg = ProgressMessage(str(text), stage=stage, done=done, total=total)
        if self.lines is None:
            _stderr_line(f"[{self.label}] {msg}")
        else:
            self.lines(msg)

    def counter(self, total: int | None, *, desc: str, unit: str = "it", initial: int = 0,
                stage: str | None = None, postfix: dict[str, Any] | None = None) -> Counter:
        """A count of the call's work: a bar, or one message per update.

        Parameters
        ----------
        total : int, optional
            Items to do (None: unknown; a tqdm bar then counts without an ETA).
        desc : str
            What is counted (the bar's title, and the default message's start).
        unit : str
            Name of one item.
        initial : int
            Items already done (e.g. taken from a checkpoint).
        stage : str, optional
            The messages' stage (default ``desc``).
        postfix : dict, optional
            Figures a bar shows from the start (``{"failed": 0}``).

        Returns
        -------
        Counter
            Update it per item, close it at the end (or use it as a context manager).
        """
        return Counter(self, total, desc=desc, unit=unit, initial=initial,
                       stage=desc if stage is None else stage, postfix=postfix)


#: The reporter of ``progress=False``: reports nothing.
QUIET = Progress(enabled=False)


class Counter:
    """A running count made by :meth:`Progress.counter`.

    Parameters
    ----------
    reporter : Progress
        Where it reports.
    total : int, optional
        Items to do.
    desc : str
        What is counted.
    unit : str
        Name of one item.
    initial : int
        Items already done.
    stage : str
        The messages' stage.
    postfix : dict, optional
        Figures a bar shows from the start.
    """

    def __init__(self, reporter: Progress, total: int | None, *, desc: str, unit: str,
                 initial: int, stage: str, postfix: dict[str, Any] | None = None):
        self.reporter, self.total, self.desc, self.unit = reporter, total, desc, unit
        self.stage, self.done = stage, int(initial)
        self._bar = None
        if reporter.enabled and reporter.bars:
            from tqdm.auto import tqdm

            self._bar = tqdm(total=total, initial=initial, unit=unit, desc=desc,
                             file=sys.stderr, dynamic_ncols=True, smoothing=0.1)
            if postfix:
                self._bar.set_postfix(postfix)

    def update(self, n: int = 1, *, text: str | None = None,
               postfix: dict[str, Any] | None = None, show: bool = True) -> None:
        """Count ``n`` more items.

        Parameters
        ----------
        n : int
            Items done since the last update.
        text : str, optional
            The message sent to a callable (default ``"desc: done/total unit"`` and the
            postfix); a bar shows the postfix instead.
        postfix : dict, optional
            Figures shown after the count (``{"failed": 2}``).
        show : bool
            Send the message to a callable (False: counted only, for calls that report
            every k-th item as lines; a bar always moves).
        """
        postfix = postfix or {}
        self.done += int(n)
        if self._bar is not None:
            self._bar.update(n)
            if postfix:
                self._bar.set_postfix(postfix)
            return
        if not (self.reporter.enabled and show):
            return
        if text is None:
            count = f"{self.done}" if self.total is None else f"{self.done}/{self.total}"
            text = f"{self.desc}: {count} {self.unit}" + "".join(
                f", {k} {v}" for k, v in postfix.items())
        self.reporter(text, stage=self.stage, done=self.done, total=self.total)

    def close(self) -> None:
        """End the count (closes a bar; nothing is sent to a callable)."""
        if self._bar is not None:
            self._bar.close()
            self._bar = None

    def __enter__(self) -> Counter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def as_progress(progress: Any, label: str = "orni") -> Progress:
    """The reporter of a call's ``progress=`` keyword (the module docstring's protocol).

    Parameters
    ----------
    progress : bool, callable, Progress or None
        False/None: quiet; True: stderr lines and tqdm bars; a callable: ``progress(message)``
        with a :class:`ProgressMessage`; a :class:`Progress`: used as it is.
    label : str
        The calling function's name for the stderr lines of ``True``.

    Returns
    -------
    Progress

    Raises
    ------
    InputError
        Anything else (a string, a number other than 1 and 0), naming ``progress``.
    """
    if isinstance(progress, Progress):
        return progress
    if progress is None:
        return QUIET
    if callable(progress):
        return Progress(progress, label=label)
    try:
        on = check_flag(progress, "progress")
    except InputError:
        raise InputError(f"progress: expected True, False or a callable of one message, "
                         f"got {progress!r}") from None
    return Progress(label=label, bars=True) if on else QUIET

