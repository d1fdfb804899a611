"""
Continuation: the folds of a forced Duffing oscillator
======================================================

A forced system whose period depends on a parameter: x'' + 0.2 x' + x + x³ = F cos ωt,
period 2π/ω. Starting from the settled response at ω = 0.5, the branch of periodic orbits is
continued in ω by pseudo-arclength continuation. It bends over (the hardening spring's
resonance curve) and two folds of cycles (LPC) are detected and located, where a real
multiplier crosses +1 and the stability changes.
"""

import casadi as ca
import matplotlib.pyplot as plt
import numpy as np

import orni_casadi as oc

x = ca.SX.sym("x", 2)
t = ca.SX.sym("t")
w, F = ca.SX.sym("w"), ca.SX.sym("F")
ode = ca.vertcat(x[1], -0.2 * x[1] - x[0] - x[0] ** 3 + F * ca.cos(w * t))
duffing = oc.PeriodicSystem(x=x, ode=ode, t=t, p=ca.vertcat(w, F), p_values=[0.5, 0.3],
                            period=2 * ca.pi / w, param_names=["w", "F"],
                            state_names=["x", "v"], name="duffing")

# %%
# A periodic orbit to start from: simulate until the transient has died out, then solve the
# shooting problem from there.
grid = oc.Shooting(segments=8, steps=10)
settled = oc.simulate(duffing, [0.0, 0.0], np.arange(61) * duffing.period)[-1]
orbit = oc.find_periodic_orbit(duffing, settled, discretization=grid)

# %%
# The branch in ω, with fold detection; the options could equally be given as one
# :class:`~orni_casadi.ContinuationSettings` object (``settings=``).
branch = oc.continue_orbit(orbit, "w", step=0.05, bounds=(0.5, 2.5), max_steps=200,
                           detect=("LPC",))
print(branch)
for b in branch.bifurcations:
    print(f"{b.kind} at w = {b.value:.6f}, multipliers {np.round(b.multipliers, 6)}")

# %%
# The bifurcation diagram: the amplitude of x (max − min over the cycle) and the largest
# multiplier modulus against ω, solid where the orbit is stable, dashed where it is not,
# the located folds marked. Between the folds three orbits coexist; the middle one is
# unstable, with a real multiplier above 1.
fig, (left, right) = plt.subplots(1, 2, figsize=(10, 4))
branch.plot(y="amplitude:x", ax=left)
branch.plot(y="max_multiplier", ax=right)
fig.tight_layout()
