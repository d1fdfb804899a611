"""ContinuationSettings: one validated, immutable set of options for the continuation front
doors, equivalent to their keywords."""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np
import pytest

import orni_casadi as oc
from orni_casadi.continuation.settings import next_step
from orni_casadi.errors import InputError


def duffing(w: float = 0.8) -> oc.PeriodicSystem:
    x = ca.SX.sym("x", 2)
    t = ca.SX.sym("t")
    om, f = ca.SX.sym("w"), ca.SX.sym("F")
    ode = ca.vertcat(x[1], -0.1 * x[1] - x[0] - 0.1 * x[0] ** 3 + f * ca.cos(om * t))
    return oc.PeriodicSystem(x=x, ode=ode, t=t, p=ca.vertcat(om, f), p_values=[w, 0.5],
                             period=2 * ca.pi / om, param_names=["w", "F"], name="duffing")


@pytest.fixture(scope="module")
def orbit() -> oc.PeriodicOrbit:
    return oc.find_periodic_orbit(duffing(), [0, 0], discretization=oc.Shooting(segments=10))


@pytest.mark.parametrize("field, value, words", [
    ("step", 0.0, "non-zero"),
    ("step", float("nan"), "finite"),
    ("ds_min", -1e-3, "positive"),
    ("ds_max", "big", "a number"),
    ("tol", 0.0, "positive"),
    ("max_steps", 0, "positive integer"),
    ("max_iter", -1, "non-negative integer"),
    ("max_iter", 2.5, "non-negative integer"),
    ("to", float("inf"), "finite"),
    ("bounds", (2.0, 1.0), "low < high"),
    ("bounds1", "ab", "(low, high)"),
    ("direction", 0, "+1 or -1"),
    ("detect", ("PD", "XX"), "unknown kinds ['XX']"),
    ("gate", -1.0, ">= 0"),
    ("arclength_scaling", 2, "True or False"),
    ("step_growth", ((3, 1.5), (2, 1.2)), "increasing"),
    ("step_growth", ((3, 0.5),), "factors >= 1"),
    ("step_shrink", (6, 1.5), "0 < factor <= 1"),
    ("ds_max_ratio", 0, "positive"),
])
def test_validation_errors_name_the_field_and_the_value(field, value, words):
    with pytest.raises(InputError, match=f"^{field}: ") as info:
        oc.ContinuationSettings(**{field: value})
    # The value is shown (for a sequence of kinds: the unknown ones).
    shown = repr(value)[:6] if field != "detect" else "'XX'"
    assert words in str(info.value) and shown in str(info.value)


def test_settings_are_immutable_normalised_and_copied_with_changes():
    s = oc.ContinuationSettings(step=1, bounds=[0.5, 2], detect=["PD"], max_iter=np.int64(4))
    assert s.step == 1.0 and isinstance(s.step, float)
    assert s.bounds == (0.5, 2.0) and s.detect == ("PD",) and type(s.max_iter) is int
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.step = 2.0
    t = s.with_(step=0.5, bounds=None)
    assert (t.step, t.bounds, t.detect, s.step) == (0.5, None, ("PD",), 1.0)
    assert t.given() == {"step": 0.5, "max_iter": 4, "detect": ("PD",)}
    with pytest.raises(InputError, match="step: expected a non-zero"):
        s.with_(step=0)


def _same_branch(a: oc.continuation.Branch, b: oc.continuation.Branch) -> None:
    assert (a.status, a.message, len(a)) == (b.status, b.message, len(b))
    np.testing.assert_array_equal(a.values, b.values)
    np.testing.assert_array_equal(a.states, b.states)
    np.testing.assert_array_equal(a.iterations, b.iterations)
    np.testing.assert_array_equal(a.multipliers, b.multipliers)
    assert [(x.kind, x.value) for x in a.bifurcations] == [(x.kind, x.value)
                                                          for x in b.bifurcations]


def test_the_settings_object_and_the_keywords_give_the_identical_branch(orbit):
    kw = dict(step=0.03, max_steps=6, ds_max=0.05, max_iter=6, tol=1e-9, direction=-1,
              detect=("LPC",), arclength_scaling=False)
    by_keywords = oc.continue_orbit(orbit, "w", **kw)
    by_settings = oc.continue_orbit(orbit, "w", settings=oc.ContinuationSettings(**kw))
    _same_branch(by_keywords, by_settings)
    # Mixed: some options in the object, others (and an equal duplicate) as keywords.
    mixed = oc.continue_orbit(orbit, "w", settings=oc.ContinuationSettings(
        step=0.03, max_steps=6, ds_max=0.05, tol=1e-9), max_iter=6, direction=-1,
        detect=("LPC",), arclength_scaling=False, step=0.03)
    _same_branch(by_keywords, mixed)
    # Branch.extend keeps the run's settings.
    _same_branch(by_keywords.extend(max_steps=2), by_settings.extend(max_steps=2))


def test_step_control_is_a_setting(orbit):
    # A branch whose steps never grow: the step stays at its first value until ds_max.
    flat = oc.continue_orbit(orbit, "w", step=0.01, max_steps=4, settings=oc.ContinuationSettings(
        step_growth=((0, 1.0),), step_shrink=(50, 1.0)), arclength_scaling=False)
    default = oc.continue_orbit(orbit, "w", step=0.01, max_steps=4, arclength_scaling=False)
    assert np.ptp(np.diff(flat.values)) < 0.1 * np.ptp(np.diff(default.values))
    cfg = oc.continuation.palc.ORBIT_DEFAULTS.with_(ds_min=1e-3, ds_max=1.0)
    assert [next_step(0.1, k, cfg) for k in (1, 3, 4, 5, 6, 9)] == pytest.approx(
        [0.15, 0.15, 0.1, 0.1, 0.07, 0.07])
    curve = oc.continuation.codim2.CURVE_DEFAULTS.with_(ds_min=1e-3, ds_max=0.11)
    assert [next_step(0.1, k, curve) for k in (3, 4, 6, 7)] == pytest.approx(
        [0.11, 0.11, 0.1, 0.07])


def test_an_option_given_both_ways_or_foreign_to_the_front_door_is_refused(orbit):
    with pytest.raises(InputError, match=r"^max_steps: given both as a keyword and in "
                                         r"settings= with different values \(max_steps=3 "
                                         r"and settings.max_steps=4\)"):
        oc.continue_orbit(orbit, "w", settings=oc.ContinuationSettings(max_steps=4),
                          max_steps=3)
    with pytest.raises(InputError, match="^bounds1: not an option of continue_orbit"):
        oc.continue_orbit(orbit, "w", settings=oc.ContinuationSettings(bounds1=(0, 1)))
    with pytest.raises(InputError, match="^settings: expected a ContinuationSettings"):
        oc.continue_orbit(orbit, "w", settings={"max_steps": 3})
    with pytest.raises(InputError, match="^step: expected a positive number"):
        oc.continue_orbit(orbit, "w", settings=oc.ContinuationSettings(step=-0.1))
    # Keywords are checked by the same rules, naming the keyword.
    with pytest.raises(InputError, match="^gate: "):
        oc.continue_orbit(orbit, "w", gate=-1.0)
    br = oc.continue_orbit(orbit, "w", step=0.05, max_steps=60, detect=("LPC",),
                           bounds=(0.5, 2.5))
    fold = next(b for b in br.bifurcations if b.kind == "LPC")
    with pytest.raises(InputError, match="^detect, gate: not an option of "
                                         "continue_bifurcation"):
        oc.continue_bifurcation(fold, ("w", "F"), settings=oc.ContinuationSettings(
            detect=("PD",), gate=1.0))
    with pytest.raises(InputError, match="^tol: given both"):
        oc.continue_bifurcation(fold, ("w", "F"), tol=1e-10,
                                settings=oc.ContinuationSettings(tol=1e-9))
    kw = dict(step=-0.02, max_steps=3, tol=1e-10, ds_max=0.05, bounds1=(0.5, 2.5))
    by_keywords = oc.continue_bifurcation(fold, ("w", "F"), **kw)
    by_settings = oc.continue_bifurcation(fold, ("w", "F"),
                                          settings=oc.ContinuationSettings(**kw))
    _same_branch(by_keywords, by_settings)


def test_counts_and_flags_take_their_plain_spellings():
    s = oc.ContinuationSettings(max_iter=8.0, arclength_scaling=1)
    assert s.max_iter == 8 and type(s.max_iter) is int and s.arclength_scaling is True
