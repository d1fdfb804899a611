"""Stability boundaries of the ornithopter's trim: curves of LPC, PD or NS points in two
parameters.

:func:`continue_boundary` continues the problem's trim in the first parameter A
(:func:`.parametric.branches.continue_trim`), takes a located special point of the requested
kind and traces it in the second parameter B in both directions with
:func:`orni_casadi.continue_bifurcation` (the minimally augmented system of the trim's own
shooting segments, so the curve passes folds in either parameter), joins the two halves in
curve order and attaches the cycle means and the validity envelope to every point. SI units.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ...continuation import Bifurcation, Branch, continue_bifurcation
from ...continuation.palc import check_bounds
from ...errors import InputError
from ...progress import Progress, as_progress
from ..model.units import in_file_units
from ..model.vehicle import Ornithopter
from .branches import OrbitSeries, TrimBranch, continue_trim, measures_along

__all__ = ["BOUNDARY_KINDS", "BoundaryCurve", "CurveFold", "continue_boundary", "curve_folds"]

#: The special points whose two-parameter curves can be traced.
BOUNDARY_KINDS = ("LPC", "PD", "NS")


@dataclass(frozen=True, eq=False)
class BoundaryCurve(OrbitSeries):
    """A curve of LPC, PD or NS points of the trim in two parameters, in curve order.

    Attributes
    ----------
    model : Ornithopter
        The vehicle.
    parameters : (str, str)
        A (the start point's parameter) and B.
    kind : str
        ``"LPC"``, ``"PD"`` or ``"NS"``.
    values : ndarray (M, 2)
        (A, B) at each point [SI].
    orbits : list of Orbit
        The limit cycle at each point.
    multipliers : ndarray of complex (M, n)
        Floquet multipliers (periodic Schur).
    angles : ndarray (M,) or None
        NS: the angle θ of the critical pair e^{±iθ} [rad]; None otherwise.
    means : dict of str to ndarray (M,)
        The cycle means of :data:`.parametric.branches.MEASURES` [SI; flight-path angle in degrees].
    valid : ndarray of bool (M,)
        Inside the model's validity envelope.
    validity_reasons : list of tuple of str
        Why not, per point.
    start : Bifurcation
        The one-parameter point the curve starts from (in A).
    start_index : int
        Position of the start point in ``values``.
    trim_branch : TrimBranch
        The one-parameter branch in A the start point was located on.
    halves : tuple of Branch
        The engine's curves (decreasing B first, then increasing B).
    turns : list of tuple of (int, str)
        Folds of the curve in a parameter: ``(i, name)``, the tangent's component in ``name``
        changes sign between ``values[i]`` and ``values[i + 1]`` (:func:`curve_folds` locates
        them on the points).
    status : str
        ``"failed"`` if a half stopped on a failure, ``"resonance"`` if one ended at an NS
        resonance, else the status of the last half (``"bound"``, ``"completed"``, …).
    message : str
        Why each half stopped.
    """

    model: Ornithopter
    parameters: tuple
    kind: str
    values: np.ndarray
    orbits: list
    multipliers: np.ndarray
    angles: np.ndarray | None
    means: dict
    valid: np.ndarray
    validity_reasons: list
    start: Bifurcation
    start_index: int
    trim_branch: TrimBranch
    halves: tuple
    turns: list
    status: str
    message: str

    def __len__(self) -> int:
        return len(self.values)

    def __repr__(self) -> str:
        a, b = self.parameters
        v = self.values
        return (f"BoundaryCurve({self.kind}, {self.status}, {len(self)} points, "
                f"{a}={v[:, 0].min():.6g}..{v[:, 0].max():.6g}, "
                f"{b}={v[:, 1].min():.6g}..{v[:, 1].max():.6g})")


class CurveFold(NamedTuple):
    """A fold of a boundary curve in one of its parameters (:func:`curve_folds`).

    Attributes
    ----------
    index : int
        The tangent's component in ``parameter`` changes sign between ``values[index]`` and
        ``values[index + 1]`` of the curve (its ``turns`` entry).
    parameter : str
        The parameter the curve turns back in.
    point : int
        The curve point at the turn: of ``index`` and ``index + 1`` the one where
        ``parameter`` has a discrete extremum (``index`` when neither has).
    values : ndarray (2,)
        (A, B) of the fold [SI]: the vertex of the parabola, ``parameter`` as a function of
        the other parameter, through ``point`` and its two neighbours; ``values[point]``
        when those three points do not determine one (an end of the curve, the other
        parameter not monotonic there, the vertex outside them).
    """

    index: int
    parameter: str
    point: int
    values: np.ndarray


def curve_folds(curve: BoundaryCurve) -> list[CurveFold]:
    """The folds of a boundary curve located on its points: the one place the figure, the
    JSON and the text of ``orni boundary`` take them from.

    Parameters
    ----------
    curve : BoundaryCurve
        The curve (its ``values``, ``parameters`` and ``turns`` are read).

    Returns
    -------
    list of CurveFold
        In the order of ``curve.turns``.
    """
    v = np.asarray(curve.values, dtype=float).reshape(-1, 2)
    names = list(curve.parameters)
    last = len(v) - 1
    out = []
    for i, name in curve.turns:
        j = names.index(name)
        o = 1 - j

        def bend(k: int, j: int = j) -> float:
            """The second difference of ``name`` at k if k is a discrete extremum, else 0."""
            if not 0 < k < last or (v[k, j] - v[k - 1, j]) * (v[k + 1, j] - v[k, j]) > 0:
                return 0.0
            return abs(v[k - 1, j] - 2 * v[k, j] + v[k + 1, j])

        k = int(i) + 1 if bend(int(i) + 1) > bend(int(i)) else int(i)
        at = v[min(k, last)].copy()
        if 0 < k < last:
            xs = v[k - 1:k + 2, o] - v[k, o]
            ys = v[k - 1:k + 2, j]
            if np.all(np.diff(xs) > 0) or np.all(np.diff(xs) < 0):
                c2, c1, c0 = np.polyfit(xs, ys, 2)
                if c2 != 0 and min(xs) <= -c1 / (2 * c2) <= max(xs):
                    xv = -c1 / (2 * c2)
                    at[o] = v[k, o] + xv
                    at[j] = c0 + xv * (c1 + c2 * xv)
        out.append(CurveFold(index=int(i), parameter=str(name), point=k, values=at))
    return out


def continue_boundary(model: Ornithopter, parameters: tuple[str, str] = ("frequency",
                                                                        "delta_e"), *,
                      kind: str = "LPC", index: int = 0,
                      a_bounds: tuple[float, float] | None = None,
                      b_bounds: tuple[float, float] | None = None,
                      step: float | None = None, max_steps: int | None = None,
                      a_max_steps: int | None = None,
                      progress: bool | Callable[[str], None] | Progress | None = False
                      ) -> BoundaryCurve:
    """The curve of a special point of the trim in two parameters (A, B).

    Parameters
    ----------
    model : Ornithopter
        The vehicle; the one-parameter branch starts at its trim.
    parameters : (str, str)
        A, in which the trim is continued and the point located, and B (both in
        ``model.param_names``).
    kind : {"LPC", "PD", "NS"}
        The special point.
    index : int
        Which located point of that kind (in the order of the branch in A).
    a_bounds : (float, float), optional
        Box of A [SI], for the branch in A and the curve.
    b_bounds : (float, float), optional
        Box of B [SI]; each half of the curve stops on it.
    step : float, optional
        Initial arclength step of the curve (positive) [SI]; default 1/50 of the B box,
        else 1 % of max(|B|, 1). The branch in A starts with 1/10 of the A box, growing up
        to half of it (without a box: :func:`.parametric.branches.continue_trim`'s defaults).
    max_steps : int, optional
        Steps of each half of the curve (default 50).
    a_max_steps : int, optional
        Steps of each direction of the branch in A (default 100); fewer end that branch
        sooner once the point is passed.
    progress : bool, callable or Progress
        Report the run (:mod:`orni_casadi.progress`; default quiet): the branch in A's
        messages (:func:`.parametric.branches.continue_trim`), ``"start: <point>; tracing
        in B"`` (stage ``"start"``), ``"<direction> B: step k: A=..., B=..."`` every 5th
        step of the curve (stage ``"step"``), ``"<direction> B: <curve>: <message>"`` as
        each half ends (stage ``"end"``) and the cycle means' count.

    Returns
    -------
    BoundaryCurve
        Check ``status``/``message``: a half stopped by a failure says where and why.

    Raises
    ------
    InputError
        An unknown kind or parameter, equal parameters, bad boxes or step, or no located point
        of ``kind`` with that ``index`` on the branch in A (the message lists what was found).
    """
    if kind not in BOUNDARY_KINDS:
        raise InputError(f"kind: expected one of {', '.join(BOUNDARY_KINDS)}, got {kind!r}")
    try:
        a, b = parameters
    except (TypeError, ValueError) as exc:
        raise InputError(f"parameters: expected (A, B), got {parameters!r}") from exc
    for nm in (a, b):
        if nm not in model.param_names:
            raise InputError(f"parameters: unknown {nm!r}; the problem's parameters are "
                             f"{', '.join(model.param_names)}")
    if a == b:
        raise InputError(f"parameters: expected two different parameters, got {a!r} twice")
    if isinstance(index, bool) or not isinstance(index, (int, np.integer)) or index < 0:
        raise InputError(f"index: expected a non-negative integer, got {index!r}")
    abox, bbox = check_bounds(a_bounds, "a_bounds"), check_bounds(b_bounds, "b_bounds")
    pv = dict(zip(model.param_names, model.p_values, strict=True))
    b0 = float(pv[b])
    if bbox is not None and not bbox[0] <= b0 <= bbox[1]:
        raise InputError(f"b_bounds: the problem's {b} = {in_file_units(model.problem, b, b0)} "
                         f"is outside {bbox} (SI)")
    if step is None:
        step = (bbox[1] - bbox[0]) / 50 if bbox is not None else 0.01 * max(abs(b0), 1.0)
    elif not (np.isfinite(step) and step > 0):
        raise InputError(f"step: expected a positive number, got {step!r}")
    ms = 50 if max_steps is None else max_steps
    if isinstance(ms, bool) or not isinstance(ms, (int, np.integer)) or ms < 1:
        raise InputError(f"max_steps: expected a positive integer, got {max_steps!r}")
    report = as_progress(progress, "boundary")
    if a_max_steps is not None and (isinstance(a_max_steps, bool) or not isinstance(
            a_max_steps, (int, np.integer)) or a_max_steps < 1):
        raise InputError(f"a_max_steps: expected a positive integer, got {a_max_steps!r}")

    # Arclength steps also measure the change of the orbit's states, so a step of 1/10 of
    # the box moves A by less than that; growing to half the box keeps the run short.
    a_step = None if abox is None else (abox[1] - abox[0]) / 10
    tb = continue_trim(model, a, bounds=abox, step=a_step,
                       ds_max=None if a_step is None else 5 * a_step, detect=(kind,),
                       max_steps=a_max_steps, progress=report)
    found = [x for x in tb.bifurcations if x.kind == kind]
    if index >= len(found):
        def shown(v: float, fmt: str = ".6g") -> str:
            return in_file_units(model.problem, a, v, fmt)

        what = ", ".join(f"{x.kind} at {a} = {shown(x.value, '.8g')}"
                         for x in tb.bifurcations) or "none"
        raise InputError(f"kind: no {kind} point with index {index} on the branch in {a} "
                         f"({shown(tb.values.min())} .. {shown(tb.values.max())}; "
                         f"{tb.message}); "
                         f"found: {what}")
    start = found[index]
    report(f"start: {start!r}; tracing in {b}", stage="start")

    halves: list[Branch] = []
    for sense, name in ((-1.0, "decreasing"), (1.0, "increasing")):
        with report.counter(int(ms), desc=f"{kind} curve, {name} {b}", unit="step",
                            stage="step") as count:
            def f(k: int, vals: tuple[float, float], name=name, count=count) -> None:
                count.update(text=f"{name} {b}: step {k}: {a} = "
                             f"{in_file_units(model.problem, a, vals[0])}, {b} = "
                             f"{in_file_units(model.problem, b, vals[1])}", show=k % 5 == 0)

            half = continue_bifurcation(start, (a, b), bounds=bbox, bounds1=abox,
                                        step=sense * float(step), max_steps=int(ms),
                                        callback=f)
        halves.append(half)
        report(f"{name} {b}: {half!r}: {half.message}", stage="end")
    return _join(model, (a, b), kind, start, tb, halves, report)


def _join(model, names, kind, start, tb, halves, progress) -> BoundaryCurve:
    """One curve from the halves: the decreasing one reversed, then the increasing one."""
    down, up = halves
    order = [(down, i) for i in range(len(down) - 1, 0, -1)] + [(up, i) for i in range(len(up))]
    values = np.array([h.values[i] for h, i in order])
    orbits = [h.orbits[i] for h, i in order]
    mults = np.array([h.multipliers[i] for h, i in order])
    angles = None
    if kind == "NS":
        angles = np.array([h.angles[i] for h, i in order])
    m = len(down) - 1
    turns = [(m - 1 - i, nm) for i, nm in reversed(down.turns)] + \
            [(m + i, nm) for i, nm in up.turns]
    means, valid, reasons = measures_along(model, orbits, progress)
    statuses = [h.status for h in halves]
    status = ("failed" if "failed" in statuses else
              "resonance" if "resonance" in statuses else statuses[-1])
    message = "; ".join(f"{nm} {names[1]}: {h.message}"
                        for nm, h in zip(("decreasing", "increasing"), halves, strict=True))
    return BoundaryCurve(model=model, parameters=tuple(names), kind=kind, values=values,
                         orbits=orbits, multipliers=mults, angles=angles,
                         means={k: np.array(v) for k, v in means.items()},
                         valid=np.array(valid, dtype=bool), validity_reasons=reasons,
                         start=start, start_index=m, trim_branch=tb, halves=tuple(halves),
                         turns=turns, status=status, message=message)
