"""The paper's second example: the oscillator with bilinear stiffness (Sect. 5, Figs. 11 and 12).

Walked through in docs/example-bilinear-stiffness.md.  Run from anywhere:

    python examples/bilinear_stiffness.py    # writes into example-output/bilinear-stiffness
"""

from pathlib import Path

import numpy as np

OUT = Path("example-output") / "bilinear-stiffness"  # relative to the current directory
OUT.mkdir(parents=True, exist_ok=True)

# -- the model, its manifolds and the a priori rules (Eqs. 45-56) --------------------------------
from pwlreduce.models import bilinear_stiffness, bilinear_stiffness_symbolic
from pwlreduce.reduction import a_priori_rules
from pwlreduce.symbolic import slow_manifold_terms

h_c, h_1 = slow_manifold_terms(bilinear_stiffness_symbolic(), "minus", order=1)
print("h_c- (Eq. 47):", list(h_c))

system = bilinear_stiffness(eps=0.01)  # parameters (59): k+ = k, k- = 2k, m = k = R = 1, c = 0.1
print({c.fast_name: c.rule for c in a_priori_rules(system)})  # min for y1 (Eq. 54), max for y2 (Eq. 56)

# -- no common quadratic Lyapunov function: nonlinear resonances are possible --------------------
from pwlreduce.reduction.convergence import check_convergence

print("convergence LMI:", check_convergence(system).status)

# -- Fig. 11a: brute-force sweep-up FRCs (a coarse grid) ------------------------------------------
from pwlreduce.frc import frc_error, sweep, write_frc
from pwlreduce.reduction import build_model

grid = "0.4:2.6:0.04"
frcs = {}
for variant in ("full", "critical", "min", "max"):
    frcs[variant] = sweep(build_model(system, variant), grid, progress=False)
    write_frc(frcs[variant], OUT / f"frc_{variant}.csv")
full = frcs["full"]
print("period-2 responses of the full model at Omega =", full.omega[full.period == 2])

# -- Fig. 11b: the errors E(Omega) of Eq. (60) ----------------------------------------------------
for variant in ("critical", "min", "max"):
    E = frc_error(full, frcs[variant], "x1")
    print(f"{variant:>8}: median |E| = {float(np.nanmedian(np.abs(E['E'].values))):.4f}")

# -- the onset of the subharmonic branch: continuation with period doubling ----------------------
from pwlreduce.branches import continuation

cont = continuation(build_model(system, "full"), (2.0, 2.3), progress=False)
for sp in cont.special_points:
    if sp.kind == "pd":
        print(f"period doubling at Omega = {sp.omega:.4f} (branch {sp.branch}, period {sp.n_periods})")

# -- Fig. 12: the period-2 orbit at Omega = 2.31 --------------------------------------------------
from pwlreduce.periodic import shoot

i = int(np.argmin(np.abs(full.omega - 2.32)))
orbit = shoot(build_model(system, "full"), full.omega[i], full.z_end[i], n_periods=2)
print(f"Omega = {orbit.omega:.2f}: least period {orbit.least_period}, stable {orbit.stable}, max x1 = {orbit.maxima[0]:.3f}")

# -- a figure: the FRCs with pwlreduce.plot -------------------------------------------------------
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from pwlreduce.plot import plot_frc

fig, ax = plt.subplots(figsize=(7.0, 4.0))
for variant, color in (("full", "black"), ("critical", "tab:green"), ("min", "tab:blue"), ("max", "tab:orange")):
    plot_frc(frcs[variant], "x1", ax=ax, label=variant, color=color)
ax.set_yscale("log")
fig.tight_layout()
fig.savefig(OUT / "frc_x1.png", dpi=120)
print("wrote", OUT / "frc_x1.png")
