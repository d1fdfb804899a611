"""The manoeuvre's options as one checked, immutable settings object."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from orni_casadi.cli import main
from orni_casadi.discretization import Collocation
from orni_casadi.errors import InputError
from orni_casadi.io import to_json_value
from orni_casadi.ornithopter.envelope import EnvelopeLimits
from orni_casadi.ornithopter.manoeuvre import (
    DEFAULT_STATE_BOUNDS,
    ManoeuvreSettings,
    plan_manoeuvre,
)


@pytest.mark.parametrize("field,value,shown", [
    ("controls", "C_h", "'C_h'"),
    ("controls", (), "none"),
    ("objective", "fast", "'fast'"),
    ("climb", float("nan"), "nan"),
    ("bounds", {"C_h": (1.0, 0.0)}, "(1.0, 0.0)"),
    ("smoothing", 0.0, "0.0"),
    ("steps", 0, "0"),
    ("steps", True, "True"),
    ("ipopt_options", 5, "5"),
    ("hessian", "bfgs", "'bfgs'"),
    ("discretization", "spectral", "'spectral'"),
    ("lift_controls", "yes", "'yes'"),
    ("max_flap_jump", -0.1, "-0.1"),
    ("guess", "random", "'random'"),
    ("blend", "no", "'no'"),
    ("state_bounds", {"X": (0.0, 1.0)}, "['X']"),
    ("state_bounds", {"U": (2.0, 1.0)}, "(2.0, 1.0)"),
    ("allow_invalid_trims", 2, "2"),
    ("envelope_limits", None, "None"),
    ("target_search", "guess", "'guess'"),
])
def test_settings_validation_names_the_field_and_value(field, value, shown):
    with pytest.raises(InputError) as info:
        ManoeuvreSettings(**{field: value})
    message = str(info.value)
    assert message.startswith(field) and shown in message, message


def test_settings_checks_that_involve_two_fields():
    with pytest.raises(InputError, match="^objective 'time': .*'frequency'"):
        ManoeuvreSettings(controls=("C_h",), objective="time")
    with pytest.raises(InputError, match=r"^envelope_limits: the wing's size \['span'\]"):
        ManoeuvreSettings(controls=("frequency", "span"))
    assert ManoeuvreSettings(controls=("frequency", "span"), envelope_limits=False)


def test_settings_are_immutable_and_recorded_as_plain_values():
    s = ManoeuvreSettings(controls=["frequency", "C_h"], bounds={"C_h": (0.2, 0.6)},
                          envelope_limits=EnvelopeLimits(max_reduced_frequency=0.4),
                          discretization=Collocation(elements=8, degree=3), climb=1)
    assert s.controls == ("frequency", "C_h") and s.climb == 1.0
    assert dict(s.state_bounds) == DEFAULT_STATE_BOUNDS            # None when made
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.guess = "target"
    with pytest.raises(TypeError):
        s.bounds["C_h"] = (0.0, 1.0)
    assert dataclasses.replace(s, guess="target").guess == "target"
    with pytest.raises(InputError, match="^guess"):
        dataclasses.replace(s, guess="random")
    record = s.as_dict()
    assert list(record) == [f.name for f in dataclasses.fields(ManoeuvreSettings)]
    assert record["bounds"] == {"C_h": [0.2, 0.6]}
    assert record["envelope_limits"]["type"] == "EnvelopeLimits"
    assert record["envelope_limits"]["max_reduced_frequency"] == 0.4
    assert record["discretization"]["type"] == "Collocation"
    text = json.dumps(to_json_value(record))
    assert json.loads(text)["state_bounds"]["U"] == [1.0, None]   # inf as null


def test_options_given_both_ways(model):
    # refused before any trim is computed
    with pytest.raises(InputError, match="^guess: .*give each option in one place"):
        plan_manoeuvre(model, cycles=1, settings=ManoeuvreSettings(guess="target"),
                       guess="blend")
    with pytest.raises(InputError, match="^steps"):
        plan_manoeuvre(model, cycles=1, settings=ManoeuvreSettings(), steps=-1)
    with pytest.raises(TypeError, match="'segments'"):
        plan_manoeuvre(model, cycles=1, segments=4)
    with pytest.raises(InputError, match="^settings"):
        plan_manoeuvre(model, cycles=1, settings={"guess": "target"})


def test_keywords_and_settings_give_the_identical_plan(model, trimmed):
    """One cycle from the trim to itself with options other than the defaults, given as
    keywords and as settings (with an equal keyword too): the same NLP, the same plan."""
    options = dict(controls=["frequency", "delta_e"], envelope_limits=False, guess="target",
                   smoothing=0.1, state_bounds={"U": (0.5, np.inf)})
    by_keywords = plan_manoeuvre(model, cycles=1, start_trim=trimmed, target_trim=trimmed,
                                 **options)
    by_settings = plan_manoeuvre(model, cycles=1, start_trim=trimmed, target_trim=trimmed,
                                 settings=ManoeuvreSettings(**options), guess="target")
    assert by_keywords.converged
    assert by_keywords.state_bounds == {"U": (0.5, np.inf)}
    a, b = by_keywords.result, by_settings.result
    assert a.iterations == b.iterations
    np.testing.assert_array_equal(a._w_opt, b._w_opt)
    np.testing.assert_array_equal(a.nodes, b.nodes)
    assert by_keywords.energy == by_settings.energy
    assert by_keywords.state_bounds == by_settings.state_bounds


def test_cli_builds_the_settings_from_its_flags(capsys, problem_path, tmp_path):
    assert main(["manoeuvre", str(problem_path), "--cycles", "2", "--to", "delta_e=8",
                 "--controls", ",", "--quiet", "--out", str(tmp_path / "m")]) == 2
    assert "controls: expected at least one parameter name" in capsys.readouterr().err


def test_settings_pickle_copy_and_take_what_the_keywords_took():
    import copy
    import pickle

    s = ManoeuvreSettings(controls=(c for c in ("frequency", "delta_e")),  # a generator
                          bounds={"delta_e": (0.0, 0.2)}, ipopt_options={"max_iter": 5},
                          blend=1, climb=np.array(2.0))
    assert s.controls == ("frequency", "delta_e") and s.blend is True and s.climb == 2.0
    for t in (pickle.loads(pickle.dumps(s)), copy.deepcopy(s)):   # e.g. to a Dask worker
        assert t == s and t is not s
        assert dict(t.bounds) == {"delta_e": (0.0, 0.2)}
        with pytest.raises(TypeError):
            t.ipopt_options["max_iter"] = 6    # still read-only


def test_progress_of_a_plan(model, trimmed, capsys):
    """progress=: one cycle from the trim to itself reports its stages, each IPOPT iteration
    and the end, and plans what the quiet call plans; the default prints nothing of its own
    (CasADi's warnings, such as this trim-to-itself NLP being overconstrained, are printed
    whatever progress= says)."""
    def ours(cap):
        return cap.out, [ln for ln in cap.err.splitlines() if not ln.startswith("CasADi - ")]

    options = dict(controls=["frequency", "delta_e"], envelope_limits=False)
    capsys.readouterr()
    quiet = plan_manoeuvre(model, cycles=1, start_trim=trimmed, target_trim=trimmed, **options)
    assert ours(capsys.readouterr()) == ("", [])
    msgs = []
    man = plan_manoeuvre(model, cycles=1, start_trim=trimmed, target_trim=trimmed,
                         progress=msgs.append, **options)
    assert ours(capsys.readouterr()) == ("", [])
    assert man.converged and man.result.iterations == quiet.result.iterations
    np.testing.assert_array_equal(man.result.nodes, quiet.result.nodes)
    stages = [m.stage for m in msgs]
    n = man.result.iterations
    assert stages == (["trim", "trim", "build", "build"] + ["ipopt"] * (n + 1)
                      + ["solved", "check", "end"])
    assert [str(m) for m in msgs[:3]] == [
        "start trim: given", "target trim: given",
        "manoeuvre NLP: 1 cycle, controls frequency, delta_e, objective energy"]
    assert [m.done for m in msgs if m.stage == "ipopt"] == list(range(n + 1))
    assert str(msgs[-3]).startswith(f"IPOPT {man.result.status} in {n} iterations")
    assert str(msgs[-1]) == (f"manoeuvre converged: IPOPT {man.result.status}, terminal "
                             f"defect {man.terminal_defect:.2e}")
    plan_manoeuvre(model, cycles=1, start_trim=trimmed, target_trim=trimmed, progress=True,
                   **options)
    out, lines = ours(capsys.readouterr())
    err = "\n".join(lines)
    assert out == "" and "[manoeuvre] start trim: given" in err and "IPOPT" in err
    assert "[manoeuvre] manoeuvre converged" in err
