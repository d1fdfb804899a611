"""The Markdown report of the paper's analysis, side by side with the paper's numbers."""

from __future__ import annotations

from typing import Any

import numpy as np

from .airframe import AirframeComparison
from .trim import PAPER, FreeFlight, Trim

__all__ = ["comparison_lines", "cycle_amplitudes", "match_multipliers", "trim_report"]


def _matrix(m: np.ndarray, fmt: str = "{:>10.5g}") -> str:
    return "\n".join("    " + " ".join(fmt.format(v) for v in row) for row in m)


def _c(z: complex, digits: int = 5) -> str:
    return f"{z.real:.{digits}g} {'+' if z.imag >= 0 else '−'} {abs(z.imag):.{digits}g}i" \
        if abs(z.imag) > 1e-12 else f"{z.real:.{digits}g}"


def match_multipliers(ours: np.ndarray, paper: np.ndarray) -> list[tuple[complex, complex, float]]:
    """Pair each paper multiplier with the nearest of ours (in log-polar distance).

    Parameters
    ----------
    ours : array of complex
        The model's multipliers.
    paper : array of complex
        The reference multipliers.

    Returns
    -------
    list of (complex, complex, float)
        (paper, ours, relative distance |ours − paper|/|paper|) per paper multiplier.
    """
    left = list(range(len(ours)))
    out = []
    for pm in paper:
        d = [abs(np.log(ours[j]) - np.log(pm)) if ours[j] != 0 else np.inf for j in left]
        j = left.pop(int(np.argmin(d)))
        out.append((complex(pm), complex(ours[j]), float(abs(ours[j] - pm) / abs(pm))))
    return out


def cycle_amplitudes(tr: Trim, samples: int = 8) -> dict[str, float]:
    """Means and amplitudes (half the peak-to-peak swing) over the trim cycle of the total
    aerodynamic lift and thrust (wind axes of the CG's velocity) [N] and of the actuator
    power [W]: keys ``lift_mean``, ``lift_amplitude``, ``thrust_…``, ``power_…``.

    Parameters
    ----------
    tr : Trim
        A converged trim.
    samples : int
        Samples per segment.
    """
    from ..model.vehicle import LOAD_NAMES

    orb, model = tr.orbit, tr.model
    t, loads = orb.sample(model.loads, samples)
    _, power = orb.sample(model.power, samples)
    series = {"lift": loads[:, LOAD_NAMES.index("lift")],
              "thrust": loads[:, LOAD_NAMES.index("thrust")], "power": power[:, 0]}
    out = {}
    for k, y in series.items():
        out[f"{k}_mean"] = float(np.trapezoid(y, t) / orb.period)
        out[f"{k}_amplitude"] = float(0.5 * np.ptp(y))
    return out


def _rigid_multipliers(tr: Trim) -> list[complex]:
    """The multipliers of the modes that live mostly in the rigid-body states."""
    fl = tr.floquet
    if tr.model.n_x == 4:
        return [complex(z) for z in fl.multipliers]
    return [complex(z) for z, s in zip(fl.multipliers, tr.mode_shares, strict=True)
            if s.label == "rigid"]


def comparison_lines(trims: dict[str, Trim], timings: dict[str, float] | None = None
                     ) -> list[str]:
    """A Markdown table of converged trims side by side (e.g. quasi-steady and unsteady
    aerodynamics): cycle means, the swings of lift, thrust and power, the trim state and the
    rigid-body multipliers.

    Parameters
    ----------
    trims : dict label -> Trim
        Converged trims, one column each.
    timings : dict label -> seconds, optional
        The trims' wall times (a row).
    """
    amps = {k: cycle_amplitudes(tr) for k, tr in trims.items()}
    head = "| quantity | " + " | ".join(trims) + " |"
    rows = [head, "|---|" + "---|" * len(trims)]

    def row(name: str, values: list[str]) -> None:
        rows.append(f"| {name} | " + " | ".join(values) + " |")

    row("mean airspeed [m/s]", [f"{tr.mean_airspeed:.4g}" for tr in trims.values()])
    row("mean flight-path angle [deg]",
        [f"{tr.mean_flight_path_angle_deg:+.2f}" for tr in trims.values()])
    for q, unit in (("lift", "N"), ("thrust", "N"), ("power", "W")):
        row(f"{q}: mean [{unit}]", [f"{a[f'{q}_mean']:.4g}" for a in amps.values()])
        row(f"{q}: amplitude [{unit}]", [f"{a[f'{q}_amplitude']:.4g}" for a in amps.values()])
    for i, (n, u) in enumerate(zip(("U", "W", "Q", "Θ"), ("m/s", "m/s", "rad/s", "deg"),
                                   strict=True)):
        f = 180 / np.pi if n == "Θ" else 1.0
        row(f"{n}(t0) [{u}]", [f"{f * tr.orbit.x0[i]:.4g}" for tr in trims.values()])
    row("states", [str(tr.model.n_x) for tr in trims.values()])
    row("rigid-body multipliers", [", ".join(_c(z, 4) for z in _rigid_multipliers(tr))
                                   for tr in trims.values()])
    row("Newton iterations", [str(tr.orbit.iterations) for tr in trims.values()])
    if timings:
        row("trim time [s]", [f"{timings[k]:.2f}" for k in trims])
    return rows


def _envelope_lines(tr: Trim) -> list[str]:
    env = tr.envelope
    if env is None:
        return []
    lim = env.limits
    verdict = ("**inside** the model's validity envelope" if env.valid else
               "**outside** the model's validity envelope: " + "; ".join(env.reasons))
    def ok(flag: bool) -> str:
        return "inside" if flag else "**outside**"

    lo, hi = lim.body_alpha_range
    return ["## Validity envelope (docs/model.md)", "",
            f"The trim is {verdict}.", "",
            "| quantity | this trim | limit | verdict |", "|---|---|---|---|",
            f"| reduced frequency k = π f c̄ / V | {env.reduced_frequency:.3g} | ≤ "
            f"{lim.max_reduced_frequency:g} | "
            f"{ok(env.reduced_frequency <= lim.max_reduced_frequency)} |",
            f"| advance ratio J = V / (2 Φ f R) | {env.advance_ratio:.3g} | ≥ "
            f"{lim.min_advance_ratio:g} | {ok(env.advance_ratio >= lim.min_advance_ratio)} |",
            f"| outer-wing strips above {np.degrees(lim.strip_alpha_limit):g}° (fraction of "
            f"cycle and span) | {env.outer_fraction_above:.2f} | ≤ "
            f"{lim.max_outer_fraction_above:g} | "
            f"{ok(env.outer_fraction_above <= lim.max_outer_fraction_above)} |",
            f"| largest strip angle of attack | {np.degrees(env.max_strip_alpha):.1f}° | — | — |",
            f"| mean body angle of attack | {np.degrees(env.mean_body_alpha):.1f}° | "
            f"{np.degrees(lo):g}° … {np.degrees(hi):g}° | "
            f"{ok(lo <= env.mean_body_alpha <= hi)} |"] + _tail_row(env) + [""]


def _tail_row(env) -> list[str]:
    t = env.tail_alpha_deg()
    if not np.isfinite(t["max"]):
        return []
    stall = np.degrees(env.tail_stall_angle)
    inside = max(abs(t["min"]), abs(t["max"])) <= stall
    return [f"| tail angle of attack (min / mean / max) | {t['min']:.1f}° / {t['mean']:.1f}° / "
            f"{t['max']:.1f}° | within ±{stall:g}° (stall) | "
            f"{'inside' if inside else '**outside**'} |"]


def _distance_line(orb) -> str:
    from ..model.paper import monodromy_distance

    d = [monodromy_distance(orb.monodromy_at(j)[:4, :4]) for j in range(orb.segments)]
    j = int(np.argmin(d))
    block = "" if orb.monodromy.shape[0] == 4 else "Of the rigid-body block: "
    return (block + "Relative Frobenius distance ‖M − M*‖/‖M*‖ to Eq. (36): "
            f"{d[0]:.3g} at t0 = 0 (the "
            f"paper's origin of Eq. 1, node 0); smallest over the {orb.segments} node phases "
            f"{d[j]:.3g} (node {j}).")


def _identification_lines(rep) -> list[str]:
    lines = ["## Calibration targets and identifiability", "",
             f"Weighted least-squares residual of the paper's printed numbers at node "
             f"{rep.targets.node} (Eq. 36 entries / ‖M*‖, multipliers ×"
             f"{rep.targets.multiplier_weight:g} relative, eigenvectors ×"
             f"{rep.targets.vector_weight:g}, flight path {rep.targets.flight_path_weight:g}/°): "
             f"‖r‖ = {np.linalg.norm(rep.residual):.4g}; distance to Eq. (36) "
             f"{rep.monodromy_distance:.4g}.", "",
             "| parameter | value | 1σ (printed digits) | 1σ (misfit) | bounds | source |",
             "|---|---|---|---|---|---|"]
    pr = rep.trim.model.problem
    for b in rep.bounds:
        q = pr.quantities.get(b.name)
        unit = b.unit or (q.unit if q is not None else "")
        f = _file_factor(unit)
        at = f" (at {rep.active_bounds[b.name]} bound)" if b.name in rep.active_bounds else ""
        shown = "" if unit == "1" else f" {unit}"
        lines.append(f"| {b.name} | {rep.values[b.name] / f:.5g}{shown}{at} | "
                     f"{rep.sigma[b.name] / f:.2g} | {rep.sigma_misfit[b.name] / f:.2g} | "
                     f"{b.lower / f:.4g} … {b.upper / f:.4g} | {b.source} |")
    sv = ", ".join(f"{v:.3g}" for v in rep.singular_values)
    lines += ["", f"Singular values of ∂r/∂q with q scaled to the bound ranges: {sv}.", ""]
    for d in rep.free_directions():
        comp = ", ".join(f"{k} {v:+.2f}" for k, v in d.items() if k != "singular_value")
        lines.append(f"- least-determined direction (σ = {d['singular_value']:.3g}): {comp}")
    lines.append("")
    return lines


def _file_factor(unit: str) -> float:
    from ..model.units import unit_factor

    return unit_factor(unit) if unit else 1.0


def _airframe_lines(tr: Trim, af: AirframeComparison) -> list[str]:
    st, md = af.static, af.modes
    fl = tr.floquet
    lines = ["## The frozen-flapping airplane (flapping off, same airframe)", "",
             f"Wings held at their cycle-mean dihedral and twist, at the trim's mean airspeed "
             f"{st.speed:.3g} m/s and mean body angle of attack {np.degrees(st.alpha):.1f}°:",
             "",
             f"- static margin {100 * st.static_margin:+.1f} % of the mean chord "
             f"({'stable' if st.static_margin > 0 else 'statically unstable'}); neutral point "
             f"{100 * st.neutral_point_ahead_of_cg:+.1f} cm ahead of the CG",
             f"- wing section centre of pressure at 4°: {af.wing_center_of_pressure:.3f} c from "
             "the leading edge",
             f"- tail lift slope {af.tail_lift_slope:.3g} /rad before downwash, downwash "
             f"gradient dε/dα = {af.downwash_gradient:.3g} (effective slope at small angles "
             f"{af.tail_lift_slope * (1 - af.downwash_gradient):.3g} /rad)", "",
             "Eigenvalues λ of the rigid airplane linearised at the trim's mean state, mapped "
             f"over one flapping period (exp(λT), T = {md.period:.5g} s), next to the Floquet "
             "multipliers:", "",
             "| airplane mode | λ [1/s] | exp(λT) | Floquet multiplier |", "|---|---|---|---|"]
    ours = list(fl.multipliers)
    for z in md.eigenvalues:
        mz = np.exp(z * md.period)
        j = int(np.argmin([abs(np.log(m) - np.log(mz)) if m != 0 else np.inf for m in ours]))
        mu = ours.pop(j)
        if md.phugoid is not None and abs(abs(z) - abs(md.phugoid)) < 1e-12 and abs(z.imag) > 0:
            kind = "phugoid"
        elif abs(z.imag) > 1e-12:
            kind = "short period"
        else:
            kind = "pitch divergence" if z.real > 0 else "subsidence (short period)"
        lines.append(f"| {kind} | {_c(complex(z), 4)} | {_c(complex(mz), 4)} | "
                     f"{_c(complex(mu), 5)} |")
    lines.append("")
    if md.phugoid_natural_frequency is not None:
        lines.append(f"Phugoid ω_n = {md.phugoid_natural_frequency:.3g} rad/s against "
                     f"Lanchester's √2·g/V = {md.lanchester_frequency:.3g} rad/s. ")
    lines += [f"Short period: {md.short_period_kind}. A statically unstable airframe's short "
              "period splits into a real pitch divergence and a fast real subsidence; with the "
              "phugoid that is the Floquet pattern (one real unstable, one fast real, a stable "
              "complex pair): the flapping modifies the rigid airplane's modes rather than "
              "creating new ones.", ""]
    return lines


def trim_report(tr: Trim, *, ff: FreeFlight | None = None, figures: dict[str, str] | None = None,
                checks: dict[str, float] | None = None, timings: dict[str, float] | None = None,
                airframe: AirframeComparison | None = None, identification: Any = None,
                departure: dict | None = None) -> str:
    """The report text (Markdown).

    Parameters
    ----------
    tr : Trim
        The trim (a failed one gives a short report).
    ff : FreeFlight, optional
        A free-flight simulation to summarise.
    figures : dict file name -> description, optional
        Figures written next to the report.
    checks : dict name -> float, optional
        Numerical self-checks to list.
    timings : dict name -> seconds, optional
        Wall times to list.
    airframe : AirframeComparison, optional
        The frozen-flapping airplane at the trim's mean speed and attitude.
    identification : Identification, optional
        The calibration's targets and identifiability at this trim (:mod:`.design.identify`).
    departure : dict, optional
        :func:`~.flight.trim.pitch_departure` of the free flight.

    Returns
    -------
    str
    """
    pr, orb, fl = tr.model.problem, tr.orbit, tr.floquet
    names, units = tr.model.system.state_names, tr.model.system.state_units
    lines = [f"# Ornithopter trim and stability: `{pr.name}`", "",
             f"{pr.description}", "",
             f"Problem file `{pr.path}`; aerodynamic coefficients `{pr.aero.coefficients}`; "
             f"{tr.model.quadrature_points} Gauss–Legendre strips per wing; "
             f"{orb.segments} shooting segments, integrator `{orb.integrator}` with "
             f"{orb.steps_per_segment} steps per segment.", ""]
    lines += ["## Trim (limit cycle with the flapping period, Section III)", "",
              f"- initial guess: {tr.guess_method}: "
              + ", ".join(f"{n} = {v:.5g}" for n, v in zip(names, tr.guess, strict=True)),
              f"- Newton: {'converged' if orb.converged else 'NOT converged'} in "
              f"{orb.iterations} iterations ({orb.message}); paper: about "
              f"{PAPER['newton_iterations']} iterations (Fig. 5)",
              "- residual history ‖r‖₂: " + ", ".join(f"{r:.2e}" for r in orb.residuals),
              f"- period T = {orb.period:.6g} s (f = {1 / orb.period:.5g} Hz)"]
    est = getattr(orb, "error_estimate", None)
    if est is not None:
        mu_err = (f"; multipliers ± {np.max(fl.multiplier_errors):.1e}"
                  if orb.converged and fl is not None else "")
        lines.append(f"- estimated discretisation error: states {est.states:.1e} "
                     f"(relative {est.relative:.1e}, {est.method}){mu_err}")
    lines.append("")
    if not orb.converged:
        lines += ["The limit cycle was not found; no stability analysis.", ""]
        return "\n".join(lines)
    lines += ["| state | x*(t0) | unit |", "|---|---|---|"]
    lines += [f"| {n} | {v:.6g} | {u} |" for n, v, u in zip(names, orb.x0, units, strict=True)]
    lines += ["", f"- mean U = {tr.mean_U:.4g} m/s, mean airspeed = {tr.mean_airspeed:.4g} m/s",
              f"- mean flight-path angle = {tr.mean_flight_path_angle_deg:+.3f}° "
              f"(climb rate {tr.climb_rate:+.3g} m/s); the paper's cycle is 'near straight and "
              "level'",
              f"- mean actuator power = {tr.mean_power:.4g} W (positive part only: "
              f"{tr.mean_positive_power:.4g} W)", ""]
    n_x = orb.monodromy.shape[0]
    this = ("This model:" if n_x == 4 else
            f"This model, the rigid-body block (rows and columns U, W, Q, Θ) of its "
            f"{n_x}×{n_x} monodromy matrix (the other {n_x - 4} states are the aerodynamic "
            "model's wake and separation states):")
    lines += ["## Monodromy matrix (Eq. 30) and Floquet multipliers (Eq. 36–37)", "",
              this, "", "```", _matrix(orb.monodromy[:4, :4]), "```", "",
              "Paper (Eq. 36):", "", "```", _matrix(PAPER["monodromy"]), "```", ""]
    lines += ["| paper μ | this model μ | relative distance |", "|---|---|---|"]
    for pm, om, d in match_multipliers(fl.multipliers, PAPER["multipliers"]):
        lines.append(f"| {_c(pm)} | {_c(om, 7)} | {100 * d:.2g} % |")
    lines += ["", "Multipliers from the segment matrices by the periodic Schur method; the "
              "explicitly formed product gives " + ", ".join(_c(z) for z in
                                                              fl.product_multipliers) + ".",
              "The matrix itself depends on where the cycle is cut (t0), its eigenvalues do "
              "not. " + _distance_line(orb), ""]
    lines += ["## Modal analysis (Section IV)", ""]
    if n_x > 4:
        lines += ["The last column gives the states each mode lives in: its largest share of "
                  "the eigenvector's squared norm, the states scaled to angles (rigid body, "
                  "wake, separation; orni_casadi/ornithopter/flight/modes.py).", ""]
    lines += ["```", tr.modal_table(), "```", ""]
    lines += _envelope_lines(tr)
    if airframe is not None:
        lines += _airframe_lines(tr, airframe)
    if identification is not None:
        lines += _identification_lines(identification)
    unstable = [j for j, m in enumerate(fl.modes_table) if m.kind == "real-unstable"]
    if unstable:
        v = np.real(fl.modes[:4, unstable[0]])
        v = v / np.linalg.norm(v)  # the rigid-body part, unit norm
        v = v * np.sign(v[0]) * np.sign(PAPER["unstable_mode"][0])
        lines += [f"Unstable mode (μ = {fl.multipliers[unstable[0]].real:.5g}) eigenvector: "
                  f"[{', '.join(f'{c:.2f}' for c in v)}]; paper: "
                  f"[{', '.join(f'{c:.2f}' for c in PAPER['unstable_mode'])}].", ""]
    lines += ["Paper, Section IV: doubling time 0.21618 s, fast real mode time constant "
              "0.0505 s, complex pair ζ = 0.34, ω_n = 2.16 rad/s, settling time 5.42 s.", ""]
    if checks:
        lines += ["## Numerical self-checks", ""]
        lines += [f"- {k}: {v:.2e}" for k, v in checks.items()]
        lines.append("")
    if ff is not None:
        lines += ["## Free flight from the perturbed trim (Fig. 7–8)", "",
                  f"Perturbation (U, W, Q, Θ) = {tuple(float(v) for v in ff.perturbation)}, "
                  f"{ff.t[-1] - ff.t[0]:.3g} s simulated."]
        ok = np.flatnonzero(np.all(np.isfinite(ff.states), axis=1))
        last = ff.states[ok[-1]]
        lines += [f"At t = {ff.t[ok[-1]]:.3g} s: U = {last[0]:.3g} m/s, W = {last[1]:.3g} m/s, "
                  f"Θ = {np.degrees(last[3]):.3g}°, X = {last[4]:.3g} m, Z = {last[5]:.3g} m"
                  + (f" (diverged at t = {ff.diverged_at:.3g} s)" if ff.diverged_at else "")
                  + "."]
        if departure is not None:
            lines.append(f"The pitch attitude leaves the trim ({departure['direction']}, "
                         f"|Θ − Θ*| > {departure['threshold_deg']:g}°) at t = "
                         f"{departure['time_s']:.2f} s; by the end of the run the vehicle has "
                         f"{'lost' if departure['altitude_change_m'] < 0 else 'gained'} "
                         f"{abs(departure['altitude_change_m']):.2g} m of altitude. Paper "
                         "(Fig. 7–8): the vehicle pitches up near 2 s, tumbles and dives.")
        lines.append("")
    if figures:
        lines += ["## Figures", ""]
        lines += [f"- {desc}: `{name}`" for name, desc in figures.items()]
        lines.append("")
    if timings:
        lines += ["## Timings", ""]
        lines += [f"- {k}: {v:.2f} s" for k, v in timings.items()]
        lines.append("")
    calibrated = [k for k in pr.param_names() if pr.source_of(k) == "calibrated"]
    lines += ["## How far from the paper", ""]
    if calibrated:
        lines += [f"The paper leaves {len(calibrated)} of this problem's values unreported; "
                  f"they are calibrated ({', '.join(calibrated)}) by weighted least squares on "
                  "the paper's printed monodromy matrix (Eq. 36), multipliers (Eq. 37) and "
                  "eigenvectors, in nearly level flight (docs/calibration.md). They are values "
                  "for this model, not measurements of the paper's vehicle: the sections above "
                  "give what the data determine and how far the model stays from Eq. (36).", ""]
    else:
        lines += ["The paper leaves the moment of inertia, amplitudes, mean dihedral, twist "
                  "phase, elevator and coefficient set unreported; this problem's values for "
                  "them are tagged `assumed`. The distances above are what remains before a "
                  "calibration (docs/calibration.md).", ""]
    return "\n".join(lines)
