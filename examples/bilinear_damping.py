"""The paper's first example: the quarter car with bilinear damping (Sects. 2 and 4, Figs. 2, 5–9).

Walked through in docs/example-bilinear-damping.md.  Run from anywhere:

    python examples/bilinear_damping.py      # writes into example-output/bilinear-damping
"""

from pathlib import Path

import numpy as np

OUT = Path("example-output") / "bilinear-damping"  # relative to the current directory
OUT.mkdir(parents=True, exist_ok=True)

# -- the model and its closed forms (Eqs. 6, 9, 17) ----------------------------------------------
from pwlreduce.models import bilinear_damping, bilinear_damping_symbolic
from pwlreduce.symbolic import slow_manifold_terms

sym = bilinear_damping_symbolic()
h_c, h_1 = slow_manifold_terms(sym, "plus", order=1)
print("h_c+ (Eq. 9) :", list(h_c))
print("h_1+ (Eq. 17):", list(h_1))

system = bilinear_damping(eps=0.1)  # parameters (42): c+ = 0.1, c- = 0.5, m = k = R = 1
print(system.params)

# -- Fig. 2: the discontinuous ROM slides, the continuous ROMs do not -----------------------------
from pwlreduce.reduction import build_model
from pwlreduce.engine import simulate

fig2 = bilinear_damping(eps=0.01, c_plus=0.01, c_minus=1.8)  # the caption's values
omega = 0.94
T = 2 * np.pi / omega
for variant in ("full", "discontinuous", "min", "max"):
    tr = simulate(build_model(fig2, variant), (0.0, 30 * T), omega=omega, n_samples=3000)
    print(f"{variant:>13}: {len(tr.sliding_intervals)} sliding intervals, "
          f"{tr.sliding_time():.3f} time units of sliding, {len(tr.crossings())} crossings")
disc = simulate(build_model(fig2, "discontinuous"), (0.0, 30 * T), omega=omega, n_samples=3000)
print("first sliding intervals (t_start, t_end, surface):", disc.sliding_intervals[:2])

# -- Tables 1 and 2: the eight linear subsystems of the min-matched ROM ---------------------------
rom_min = build_model(system, "min")
print(rom_min.subsystem_table(omega))

# -- Figs. 8 and 9: steady states at the resonance, eps = 0.1 -------------------------------------
from pwlreduce.periodic import shoot

orbits = {v: shoot(build_model(system, v), omega) for v in ("full", "min", "max")}
for v, orb in orbits.items():
    print(f"{v:>4}: max x1 = {orb.maxima[0]:.4f}, max y1 = {orb.maxima[2]:.4f}, "
          f"Floquet |mu|max = {orb.spectral_radius:.3f}, stable = {orb.stable}")

# -- Fig. 7: the frequency-response curves (a coarse grid) ----------------------------------------
from pwlreduce.frc import sweep

grid = "0.7:1.2:0.02"
frcs = {v: sweep(build_model(system, v), grid, progress=False) for v in ("full", "min", "max")}
for v, res in frcs.items():
    i = int(np.argmax(res.column("x1_max")))
    print(f"{v:>4}: peak max x1 = {res.column('x1_max')[i]:.4f} at Omega = {res.omega[i]:.2f}; "
          f"periods detected: {sorted(set(res.period.tolist()))}")

# -- no super- or subharmonic resonances: the convergence LMI -------------------------------------
from pwlreduce.reduction.convergence import check_convergence

lmi = check_convergence(system)
print("common quadratic Lyapunov function:", lmi.feasible, f"(rate {lmi.margin:.4f} 1/time)")

# -- a figure: Fig. 2's slow velocity with the sliding intervals ----------------------------------
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

t_eval = np.linspace(20 * T, 24 * T, 2001)
fig, ax = plt.subplots(figsize=(7.0, 3.4))
for v, color, ls in (("discontinuous", "#e6b800", "-"), ("min", "tab:blue", "--"), ("max", "tab:orange", "-."),
                     ("full", "black", ":")):
    tr = simulate(build_model(fig2, v), (0.0, 24 * T), omega=omega, t_eval=t_eval)
    ax.plot(tr.t, tr.y_full[:, 1], color=color, ls=ls, label=v)
for a, b, _ in disc.sliding_intervals:
    if a >= 20 * T:
        ax.axvspan(a, b, color="#e6b800", alpha=0.4, lw=0)
ax.set_xlabel("t")
ax.set_ylabel("x2")
ax.legend(fontsize=8)
fig.tight_layout()
fig.savefig(OUT / "fig2_x2.png", dpi=120)
print("wrote", OUT / "fig2_x2.png")
