"""Trim branches of the ornithopter: one-parameter continuation with the vehicle's measures.

:func:`continue_trim` continues the problem's trim limit cycle in any parameter of the
problem (SI units) with :func:`orni_casadi.continue_orbit`, in both directions by default,
joins the two halves into one branch in arclength order and attaches to every point the
ornithopter's cycle means (:func:`.flight.trim.cycle_means`), the validity envelope
(:func:`.flight.envelope.envelope`) and, when asked, the periodic LQR designed at that point
(:func:`.flight.feedback.design_lqr`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ...continuation import Branch, continue_orbit, switch_branch
from ...continuation.palc import ORBIT_DEFAULTS
from ...errors import InputError
from ...progress import Progress, as_progress
from ..flight.envelope import envelope
from ..flight.trim import Trim, cycle_means, trim
from ..model.units import in_file_units
from ..model.vehicle import Ornithopter

__all__ = ["MEASURES", "OrbitSeries", "TrimBranch", "continue_trim"]

#: The cycle means attached to every branch point (SI units).
MEASURES = ("mean_airspeed", "mean_U", "mean_flight_path_angle_deg", "climb_rate",
            "mean_power", "mean_positive_power")


class OrbitSeries:
    """Read-outs shared by the ornithopter's branches and curves of orbits: they have
    ``status``, ``multipliers`` (M, n) and ``orbits``."""

    status: str
    multipliers: np.ndarray
    orbits: list

    @property
    def failed(self) -> bool:
        """Whether a half (of the branch or curve) stopped on a failure."""
        return self.status == "failed"

    @property
    def spectral_radius(self) -> np.ndarray:
        """Largest multiplier modulus at each point."""
        return np.max(np.abs(self.multipliers), axis=1)

    @property
    def periods(self) -> np.ndarray:
        """The period of each orbit [s]."""
        return np.array([o.period for o in self.orbits])


@dataclass(frozen=True, eq=False)
class TrimBranch(OrbitSeries):
    """A one-parameter branch of ornithopter trims, in branch (arclength) order.

    Attributes
    ----------
    model : Ornithopter
        The vehicle.
    parameter : str
        The continuation parameter.
    values : ndarray (M,)
        Parameter values [SI].
    orbits : list of Orbit
        The limit cycles.
    multipliers : ndarray of complex (M, n)
        Floquet multipliers.
    stable : ndarray of bool (M,)
        All multipliers inside the unit circle.
    means : dict of str to ndarray (M,)
        The cycle means of :data:`MEASURES` [SI; the flight-path angle in degrees].
    valid : ndarray of bool (M,)
        Inside the model's validity envelope.
    validity_reasons : list of tuple of str
        Why not, per point.
    bifurcations : list of Bifurcation
        Located special points, in branch order (each one's ``index`` refers to its half in
        ``branches``).
    bifurcation_index : list of int
        For each special point, ``i`` such that it lies between ``values[i]`` and
        ``values[i + 1]`` of this branch.
    bifurcation_means : list of dict
        The cycle means at each special point's orbit.
    branches : tuple of Branch
        The engine's branches this one joins (decreasing half first, then increasing).
    status : str
        ``"failed"`` if a half stopped on a failure, else the last half's status.
    message : str
        Why each half stopped.
    switched : list of TrimBranch
        The period-doubled branches followed from PD points (``switch=True``).
    lqr_radius : ndarray (M,) or None
        Closed-loop spectral radius of the periodic LQR at each point (NaN where the design
        failed); None unless ``lqr=True``.
    lqr_messages : list of str
        Why the design failed, per point ("" where it succeeded).
    start_index : int
        Position in ``values`` of the point the branch was started from (the problem's trim
        unless ``continue_trim`` was given another ``start``; the start of a switched branch
        is its PD point's doubled orbit).
    """

    model: Ornithopter
    parameter: str
    values: np.ndarray
    orbits: list
    multipliers: np.ndarray
    stable: np.ndarray
    means: dict
    valid: np.ndarray
    validity_reasons: list
    bifurcations: list
    bifurcation_index: list
    bifurcation_means: list
    branches: tuple
    status: str
    message: str
    switched: list = field(default_factory=list)
    lqr_radius: np.ndarray | None = None
    lqr_messages: list = field(default_factory=list)
    start_index: int = 0

    @property
    def starts_at_problem(self) -> bool:
        """Whether the start point has the problem's own parameter values
        (``model.p_values``)."""
        orbit = self.orbits[self.start_index]
        return bool(np.allclose(np.asarray(orbit.p_values, dtype=float),
                                np.asarray(self.model.p_values, dtype=float),
                                rtol=1e-12, atol=0.0))

    def __len__(self) -> int:
        return len(self.values)

    def __repr__(self) -> str:
        kinds = ",".join(b.kind for b in self.bifurcations) or "none"
        return (f"TrimBranch({self.status}, {len(self)} points, {self.parameter}="
                f"{self.values[0]:.6g}..{self.values[-1]:.6g}, special: {kinds})")


def _measures(model: Ornithopter, orbit) -> tuple[dict, bool, tuple[str, ...]]:
    means = cycle_means(model, orbit)
    env = envelope(model, orbit)
    return means, bool(env.valid), tuple(env.reasons)


def measures_along(model: Ornithopter, orbits: list,
                   progress: bool | Callable[[str], None] | Progress | None = False
                   ) -> tuple[dict[str, list], list[bool], list[tuple[str, ...]]]:
    """The cycle means, validity and reasons at every orbit of a branch or curve.

    Parameters
    ----------
    model : Ornithopter
        The model the orbits belong to.
    orbits : list of PeriodicOrbit
        The orbits.
    progress : bool, callable or Progress
        Report (:mod:`orni_casadi.progress`): a callable gets
        ``"cycle means and envelope: i/n"`` (stage ``"measures"``) at the first orbit,
        every 20th after it and the last; True: a bar.

    Returns
    -------
    means : dict of list
        Each of :data:`MEASURES` along the orbits.
    valid : list of bool
        Inside the validity envelope.
    reasons : list of tuple of str
        Why not, where not.
    """
    means: dict[str, list] = {m: [] for m in MEASURES}
    valid, reasons = [], []
    n = len(orbits)
    with as_progress(progress, "measures").counter(n, desc="cycle means and envelope",
                                                   unit="orbit", stage="measures") as count:
        for i, orb in enumerate(orbits):
            mv, ok, why = _measures(model, orb)
            for m in MEASURES:
                means[m].append(mv[m])
            valid.append(ok)
            reasons.append(why)
            count.update(text=f"cycle means and envelope: {i + 1}/{n}",
                         show=i % 20 == 0 or i == n - 1)
    return means, valid, reasons


def _lqr_at(model: Ornithopter, orbit, parameter: str, value: float) -> tuple[float, str]:
    """Closed-loop spectral radius of the periodic LQR designed on the trim at one point."""
    from ..flight.feedback import design_lqr

    try:
        tr: Trim = trim(model, system=model.system_with(**{parameter: float(value)}),
                        guess=orbit)
        if not tr.converged:
            return float("nan"), f"trim: {tr.orbit.message}"
        d = design_lqr(tr)
    except (InputError, ArithmeticError, np.linalg.LinAlgError, RuntimeError) as exc:
        return float("nan"), f"{type(exc).__name__}: {exc}"
    return float(np.max(np.abs(d.closed_loop_multipliers))), ""


def _join(model: Ornithopter, parameter: str, halves: list[Branch], *, lqr: bool,
          progress: Progress) -> TrimBranch:
    """One branch from the halves (the decreasing one first, reversed)."""
    values: list[float] = []
    orbits: list = []
    mults: list = []
    stable: list = []
    bifs: list = []
    bif_idx: list[int] = []
    start_index = 0
    for k, br in enumerate(halves):
        idx = range(len(br))
        if k == 0 and len(halves) == 2:
            idx = range(len(br) - 1, 0, -1)  # reversed, without the shared start point
        for i in idx:
            # a half that starts on its bound repeats the start point
            repeat = bool(values) and values[-1] == float(br.values[i]) and np.array_equal(
                orbits[-1].x0, br.orbits[i].x0)
            if k == len(halves) - 1 and i == 0:  # the last (or only) half begins at the start
                start_index = len(values) - 1 if repeat else len(values)
            if repeat:
                continue
            values.append(float(br.values[i]))
            orbits.append(br.orbits[i])
            mults.append(np.asarray(br.multipliers[i]))
            stable.append(bool(br.stable[i]))
        if k == 0 and len(halves) == 2:
            m = len(br)
            bifs.extend(reversed(br.bifurcations))
            bif_idx.extend(m - 2 - b.index for b in reversed(br.bifurcations))
        else:
            offset = len(values) - len(br)
            bifs.extend(br.bifurcations)
            bif_idx.extend(offset + b.index for b in br.bifurcations)
    means, valid, reasons = measures_along(model, orbits, progress)
    bif_means = [cycle_means(model, b.orbit) if b.orbit is not None else {} for b in bifs]
    lqr_radius, lqr_msgs = None, []
    if lqr:
        radii = []
        with progress.counter(len(orbits), desc="periodic LQR", unit="trim",
                              stage="lqr") as count:
            for i, (v, orb) in enumerate(zip(values, orbits, strict=True)):
                r, msg = _lqr_at(model, orb, parameter, v)
                radii.append(r)
                lqr_msgs.append(msg)
                count.update(text=f"periodic LQR {i + 1}/{len(orbits)}: {parameter} = "
                             f"{in_file_units(model.problem, parameter, v)}, "
                             f"closed-loop radius {r:.4g}", postfix={"radius": f"{r:.4g}"})
        lqr_radius = np.array(radii)
    failed = [b for b in halves if b.status == "failed"]
    status = "failed" if failed else halves[-1].status
    message = "; ".join(f"{'decreasing' if k == 0 and len(halves) == 2 else 'increasing'}"
                        f" {parameter}: {b.message}" if len(halves) == 2 else b.message
                        for k, b in enumerate(halves))
    return TrimBranch(model=model, parameter=parameter, values=np.array(values),
                      orbits=orbits, multipliers=np.array(mults), stable=np.array(stable),
                      means={m: np.array(v) for m, v in means.items()},
                      valid=np.array(valid, dtype=bool), validity_reasons=reasons,
                      bifurcations=bifs, bifurcation_index=bif_idx,
                      bifurcation_means=bif_means, branches=tuple(halves),
                      status=status, message=message, lqr_radius=lqr_radius,
                      lqr_messages=lqr_msgs, start_index=start_index)


def _half_summary(model: Ornithopter, parameter: str, half: Any) -> str:
    """One direction of a branch in the problem file's units (the engine's repr is SI)."""
    ends = (" .. ".join(in_file_units(model.problem, parameter, v)
                        for v in (half.values.min(), half.values.max()))
            if len(half.values) else "no points")
    kinds = ", ".join(x.kind for x in half.bifurcations) or "none"
    return (f"{half.status}, {len(half.values)} points, {parameter} {ends}, special: {kinds}: "
            f"{half.message}")


def continue_trim(model: Ornithopter, parameter: str, *, to: float | None = None,
                  bounds: tuple[float, float] | None = None, step: float | None = None,
                  max_steps: int | None = None, both_directions: bool = True,
                  ds_max: float | None = None, switch: bool = False, lqr: bool = False,
                  start: Any = None,
                  detect: tuple[str, ...] = ("LPC", "PD", "NS", "BP"),
                  progress: bool | Callable[[str], None] | Progress | None = False
                  ) -> TrimBranch:
    """The branch of trims of ``model`` in one parameter, with the cycle means attached.

    Parameters
    ----------
    model : Ornithopter
        The vehicle; the branch starts at its trim (or at ``start``).
    parameter : str
        A parameter of the problem (``model.param_names``), e.g. ``"frequency"``.
    to : float, optional
        Continue towards this value only (one direction) and stop there [SI].
    bounds : (float, float), optional
        Parameter box [SI]; each direction stops on its boundary.
    step : float, optional
        Initial arclength step [SI] (default: the engine's, 1 % of the value).
    max_steps : int, optional
        Steps per direction (default 100).
    ds_max : float, optional
        Largest arclength step [SI] (default: the engine's, 20 steps).
    both_directions : bool
        Continue down and up from the start (ignored when ``to`` is given).
    switch : bool
        Follow the period-doubled branch from every located PD point (within the same
        bounds and step count).
    lqr : bool
        Design the periodic LQR of the problem's ``[control]`` table at every point and
        record the closed-loop spectral radius.
    start : Trim or Orbit, optional
        The starting trim (default: ``trim(model)``).
    detect : tuple of str
        Special points to locate, of ``("LPC", "PD", "NS", "BP")``.
    progress : bool, callable or Progress
        Report the run (:mod:`orni_casadi.progress`; default quiet; True: a bar per
        direction, per measure pass and per LQR pass on stderr). A callable gets, as
        ``progress(message)``: ``"step k: <parameter>=<value>"`` every 10th step (stage
        ``"step"``, ``done=k``, ``total`` the steps per direction), ``"down: <branch>:
        <message>"`` / ``"up: ..."`` as each direction ends (stage ``"end"``), then
        ``"cycle means and envelope: i/n"`` (stage ``"measures"``; the first, every 20th
        and the last) and, with ``lqr``, ``"periodic LQR i/n: ..."`` per point (stage
        ``"lqr"``); the same for each switched branch.

    Returns
    -------
    TrimBranch
        The joined branch; ``branches`` holds the engine's :class:`~orni_casadi.Branch`
        halves. Check ``status``/``message``: a half stopped by a failure says where and why.

    Raises
    ------
    InputError
        An unknown parameter, bounds in the wrong order or not around the start, a start
        trim that did not converge.
    """
    if parameter not in model.param_names:
        raise InputError(f"parameter: unknown {parameter!r}; the problem's parameters are "
                         f"{', '.join(model.param_names)}")
    if bounds is not None:
        lo, hi = (float(b) for b in bounds)
        if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
            raise InputError(f"bounds: expected (lower, upper) with lower < upper, got "
                             f"{bounds!r}")
        bounds = (lo, hi)
    if start is None:
        start = trim(model)
    orbit = start.orbit if isinstance(start, Trim) else start
    if not orbit.converged:
        raise InputError(f"start: the trim did not converge ({orbit.message})")
    v0 = float(orbit.p_values[model.param_names.index(parameter)])
    if to is not None:
        if not np.isfinite(to) or to == v0:
            raise InputError(f"to: expected a finite value other than the start "
                             f"{in_file_units(model.problem, parameter, v0)}, "
                             f"got {to!r}")
        directions = [1 if to > v0 else -1]
    else:
        directions = [-1, 1] if both_directions else [1]
    if bounds is not None and not bounds[0] <= v0 <= bounds[1]:
        raise InputError(f"bounds: the start's {parameter} = "
                         f"{in_file_units(model.problem, parameter, v0)} is outside "
                         f"{bounds} (SI)")

    report = as_progress(progress, "continue")
    halves = []
    for d in directions:
        # the steps as lines every 10th step (a branch has hundreds), or a bar of them
        with report.counter(max_steps or ORBIT_DEFAULTS.max_steps, unit="step", stage="step",
                            desc=f"{parameter} {'down' if d < 0 else 'up'}") as count:
            def cb(k: int, value: float, _orbit: Any, count=count) -> None:
                count.update(text=f"step {k}: {parameter} = "
                                  f"{in_file_units(model.problem, parameter, value)}",
                             show=k % 10 == 0,
                             postfix={parameter: f"{value:.6g}"})

            halves.append(continue_orbit(orbit, parameter, to=to, bounds=bounds,
                                         direction=d, step=step, max_steps=max_steps,
                                         detect=detect, ds_max=ds_max, callback=cb))
        report(f"{'down' if d < 0 else 'up'}: {_half_summary(model, parameter, halves[-1])}",
               stage="end")
    out = _join(model, parameter, halves, lqr=lqr, progress=report)
    if switch:
        for b in out.bifurcations:
            if b.kind != "PD":
                continue
            doubled = switch_branch(b)
            br = continue_orbit(doubled, parameter, bounds=bounds, step=step,
                                max_steps=max_steps, detect=detect, ds_max=ds_max,
                                direction=1 if to is None or to > b.value else -1)
            out.switched.append(_join(model, parameter, [br], lqr=False, progress=report))
    return out
