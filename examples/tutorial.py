"""Tutorial: your own CPWL system from a TOML file, through derivation, reduction, simulation and an FRC.

Walked through in docs/tutorial.md.  Run from anywhere:

    python examples/tutorial.py      # writes into example-output/tutorial

The system is mixed_switch.toml (shipped: pwlreduce.examples): a mass (x, v) on a spring and a damper, forced by
F cos(Ωt), tied through a bilinear spring to a light node q that is held by a spring and a weak
damper ε·d; the spring switches on x − q, a mix of a slow and a fast state.
"""

from pathlib import Path

import numpy as np

OUT = Path("example-output") / "tutorial"  # relative to the current directory
OUT.mkdir(parents=True, exist_ok=True)

# -- 1. read the system ---------------------------------------------------------------------------
from pwlreduce.examples import example_path
from pwlreduce.files.system_file import read_system_file

sf = read_system_file(example_path("mixed_switch.toml"))  # or the path of your own file
system = sf.build()  # numeric, at the file's eps (sf.build(eps=0.05, values={"c": 0.2}) overrides)
print(sf.name, "eps =", system.eps, "states", system.state_names,
      "slow", system.slow_names, "fast", system.fast_names)

# -- 2. derive the manifolds ----------------------------------------------------------------------
from pwlreduce.reduction.manifolds import slow_manifold
from pwlreduce.symbolic import latex, slow_manifold_terms

h_c, h_1 = slow_manifold_terms(sf.system, "plus", order=1)  # closed forms in the parameters
print("h_c+ =", h_c[0])
print("h_1+ =", h_1[0])
print("LaTeX:", latex(h_1[0]))

h_plus = slow_manifold(system, "plus", order=1, omega=1.0)  # numeric: q = H x + V phi(t)
print("H =", h_plus.H, "V =", h_plus.V)
print("q on the manifold at x = 0.1, v = 0, t = 0:", h_plus([0.1, 0.0], 0.0))

# -- 3. check the assumptions ---------------------------------------------------------------------
from pwlreduce.reduction.checks import check_system

checks = check_system(system)
print("continuous:", checks["continuous"], "attracting:", checks["attracting"],
      "convergent:", checks["convergent"])

# -- 4. reduce ------------------------------------------------------------------------------------
from pwlreduce.reduction import a_priori_rules, build_model

for choice in a_priori_rules(system):
    print(f"a priori rule for {choice.fast_name}: {choice.rule}")
far = build_model(system, "far-field")  # the paper's a priori min/max; also "min", "max", "critical", "discontinuous"
print(far.subsystem_table(1.0))
rom = build_model(system, "auto")  # the bridged composition
for c in rom.choices:
    print(f"auto: {c.fast_name} = {c.expression()}")

# -- 5. simulate ----------------------------------------------------------------------------------
from pwlreduce.engine import simulate

omega = 1.25
full = build_model(system, "full")
t_eval = np.linspace(0.0, 150.0, 3001)
tr_full = simulate(full, (0.0, 150.0), omega=omega, t_eval=t_eval)  # from rest
tr_rom = simulate(rom, (0.0, 150.0), omega=omega, t_eval=t_eval)
late = t_eval > 100.0
for i, name in enumerate(tr_full.output_names):
    err = np.max(np.abs(tr_rom.y_full[late, i] - tr_full.y_full[late, i]))
    print(f"{name}: max |full| = {np.max(np.abs(tr_full.y_full[late, i])):.4f}, max |ROM - full| = {err:.2e}")
print("crossings of the full model:", len(tr_full.crossings()), "sliding intervals:", len(tr_full.sliding_intervals))

# -- 6. frequency-response curves -----------------------------------------------------------------
from pwlreduce.frc import frc_error, sweep, write_frc

grid = "0.6:2.0:0.05"
frcs = {}
for variant in ("full", "min", "max", "far-field", "auto"):
    frcs[variant] = sweep(build_model(system, variant), grid, progress=False)  # 60 + 4 periods per Ω
    write_frc(frcs[variant], OUT / f"frc_{variant}.csv")
for variant in ("min", "max", "far-field", "auto"):
    E = frc_error(frcs["full"], frcs[variant], "x")["E"].values
    print(f"{variant:>9}: max |E(Omega)| of x = {np.nanmax(np.abs(E)):.3g}")
peak = int(np.argmax(frcs["full"].column("x_max")))
print("main resonance of the full model at Omega =", frcs["full"].omega[peak])

# -- 7. plot --------------------------------------------------------------------------------------
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from pwlreduce.plot import plot_frc

fig, ax = plt.subplots(figsize=(6.4, 4.0))
for variant, color in (("min", "tab:blue"), ("max", "tab:orange"), ("full", "black")):  # full model on top
    plot_frc(frcs[variant], "x", ax=ax, label=variant, color=color)
ax.set_title(f"{sf.name}, eps = {system.eps:g}")
fig.tight_layout()
fig.savefig(OUT / "frc_x.png", dpi=120)
print("wrote", OUT / "frc_x.png")
