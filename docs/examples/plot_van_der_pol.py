"""
Van der Pol: a periodic orbit and its Floquet multipliers
=========================================================

The generic engine on a textbook autonomous system. The period is an unknown of the
multiple-shooting Newton problem; the monodromy matrix comes with the orbit (exact
sensitivities), and its eigenvalues, the Floquet multipliers, are computed by a periodic
Schur method. One multiplier of an autonomous orbit is 1 (the phase); the other is
``exp(∫ tr ∂f/∂x dt)`` by Liouville's formula.
"""

import casadi as ca
import matplotlib.pyplot as plt

import orni_casadi as oc
from orni_casadi.plotting import plot_multipliers

x = ca.SX.sym("x", 2)
vdp = oc.PeriodicSystem(x=x, ode=ca.vertcat(x[1], (1 - x[0] ** 2) * x[1] - x[0]),
                        state_names=["x", "v"], name="vanderpol")
orb = oc.find_periodic_orbit(vdp, [2.0, 0.0], period=6.5, segments=20)
print(f"period {orb.period:.10f} (literature: 6.6632868593)")

# %%
# The Floquet multipliers, sorted by modulus, and Liouville's identity as a self-check.
fl = oc.floquet(orb)
print("multipliers:", fl.multipliers)
print("trivial multiplier index:", fl.trivial_index)
print(f"Liouville check error: {oc.liouville_check(orb).error:.1e}")
print(fl.table())

# %%
# The orbit over one period (the states on a fine grid) and the multipliers against the
# unit circle.
ts = [orb.period * k / 400 for k in range(401)]
xs = oc.simulate(vdp, orb.x0, ts)
fig, (left, right) = plt.subplots(1, 2, figsize=(9, 4))
left.plot(xs[:, 0], xs[:, 1])
left.plot(orb.nodes[:, 0], orb.nodes[:, 1], "o", label="shooting nodes")
left.set_xlabel("x")
left.set_ylabel("v")
left.legend()
plot_multipliers(fl, ax=right)
fig.tight_layout()
