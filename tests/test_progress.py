"""The progress protocol: ``progress=`` as False, True, a callable or a reporter."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from orni_casadi.errors import InputError
from orni_casadi.progress import QUIET, Progress, ProgressMessage, as_progress


def test_a_message_is_a_string_with_its_count():
    m = ProgressMessage("step 2/4: w = 1", stage="step", done=2, total=4)
    assert m == "step 2/4: w = 1" and f"[x] {m}" == "[x] step 2/4: w = 1"
    assert (m.stage, m.done, m.total, m.fraction) == ("step", 2, 4, 0.5)
    back = pickle.loads(pickle.dumps(m))
    assert (back, back.stage, back.done, back.total) == (m, "step", 2, 4)
    assert ProgressMessage("ipopt", done=7).fraction is None     # no total: no fraction
    assert ProgressMessage("x", done=9, total=4).fraction == 1.0


def test_the_keyword_becomes_a_reporter(capsys):
    assert as_progress(False) is QUIET and as_progress(None) is QUIET
    assert as_progress(np.False_) is QUIET and not as_progress(0)
    rep = as_progress(True, "sweep")
    assert rep.bars and rep.lines is None and rep.label == "sweep"
    assert as_progress(rep, "other") is rep
    got = []
    cb = as_progress(got.append)
    assert not cb.bars
    cb("hello", stage="s")
    assert got == ["hello"] and got[0].stage == "s"
    for bad in ("yes", 2, 0.5):
        with pytest.raises(InputError, match="^progress: expected True, False or a callable"):
            as_progress(bad)
    QUIET("nothing")
    with QUIET.counter(3, desc="n") as c:
        c.update()
    assert capsys.readouterr() == ("", "")


def test_counts_go_to_a_callable_as_messages_or_to_stderr_as_a_bar(capsys):
    got = []
    with Progress(got.append).counter(None, desc="ipopt", unit="it") as c:
        c.update()
        c.update(2, postfix={"objective": 1.5})
        c.update(text="custom")
    assert got == ["ipopt: 1 it", "ipopt: 3 it, objective 1.5", "custom"]
    assert [m.done for m in got] == [1, 3, 4] and got[0].total is None
    # lines to a function of the caller's, bars on stderr (what the orni commands use)
    lines = []
    both = Progress(lines.append, bars=True, label="map")
    both("spine")
    with both.counter(2, desc="sweep", unit="pt") as c:
        c.update(2)
    assert lines == ["spine"]
    out, err = capsys.readouterr()
    assert out == "" and "sweep: 100%" in err and "spine" not in err
    as_progress(True, "map").relabel("sweep")("cluster up")
    assert capsys.readouterr().err == "[sweep] cluster up\n"
