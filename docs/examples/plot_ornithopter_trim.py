"""
The ornithopter's trim and its multipliers
==========================================

The default problem, ``problems/dietl_garcia_2008.toml``: the vehicle of Dietl & Garcia
(2008) with the values the paper does not print calibrated on its Eq. (36)-(37). The trim
is the periodic orbit of the flapping flight (the period is the flapping period), found by
multiple shooting from the tool's own guess; its Floquet multipliers are compared with the
paper's Eq. (37). ``orni analyze problems/dietl_garcia_2008.toml --out results/`` runs this
and the rest of the paper's analysis from the command line.
"""

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from orni_casadi.ornithopter import Ornithopter, load_problem
from orni_casadi.ornithopter.flight.trim import trim
from orni_casadi.ornithopter.model.paper import printed
from orni_casadi.plotting import plot_convergence, plot_multipliers

# The repository's problems/ folder, from the current folder or one above it (the gallery
# runs this script in docs/examples/).
here = Path.cwd().resolve()
ROOT = next(p for p in (here, *here.parents) if (p / "problems").is_dir())

model = Ornithopter(load_problem(ROOT / "problems" / "dietl_garcia_2008.toml"))
tr = trim(model)
print(repr(tr))

# %%
# The multipliers, sorted by modulus, next to the paper's Eq. (37).
paper = printed("multipliers").value
paper = np.concatenate([paper, np.conj(paper[paper.imag != 0])])  # the pair's conjugate
ours = tr.floquet.multipliers
for mu in ours:
    nearest = paper[np.argmin(np.abs(paper - mu))]
    print(f"{mu:.6f}   paper {nearest:.6f}   relative distance "
          f"{abs(mu - nearest) / abs(nearest):.1e}")

# %%
# Newton's convergence from the guess (the paper's Fig. 5) and the multipliers against the
# unit circle: one outside it, the unstable pitch mode.
fig, (left, right) = plt.subplots(1, 2, figsize=(9, 3.8))
plot_convergence(tr.orbit, ax=left)
plot_multipliers(tr.floquet, ax=right)
fig.tight_layout()
