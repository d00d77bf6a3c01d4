"""Sensitivities of an FRC's peak and of a period doubling's location (issue 23).

Walked through in docs/sensitivity.md ("A worked example").  Run from anywhere:

    python examples/sensitivity.py    # writes into example-output/sensitivity
"""

from pathlib import Path

import numpy as np

OUT = Path("example-output") / "sensitivity"  # relative to the current directory
OUT.mkdir(parents=True, exist_ok=True)

# -- the quarter car's resonance peak over Ω in [0.5, 1.5] and its derivatives in c⁻ -------------
from pwlreduce.sensitivity import frc_peak_sensitivity

band = (0.5, 1.5)
pk = frc_peak_sensitivity("bilinear-damping", band, ["c_minus"], "x1", "full", n_grid=81)
P, W = pk.values["x1_peak"], pk.values["x1_peak_omega"]
dP, dW = pk.derivatives["c_minus"]["x1_peak"], pk.derivatives["c_minus"]["x1_peak_omega"]
print(f"peak of x1: {P:.10f} at Omega* = {W:.10f}")
print(f"d peak / d c- = {dP:.10f}   d Omega* / d c- = {dW:.10f}")
print("second derivatives at the peak:", {k: v for k, v in pk.partials.items() if k != "g_omega"})

# -- the first-order prediction against the peak recomputed at c⁻ + 0.1 ------------------------
c0, dc = pk.parameter_values["c_minus"], 0.1
moved = frc_peak_sensitivity("bilinear-damping", band, ["c_minus"], "x1", "full", values={"c_minus": c0 + dc}, n_grid=81)
P1, W1 = moved.values["x1_peak"], moved.values["x1_peak_omega"]
print(f"c- = {c0 + dc:g}: peak {P1:.6f} at {W1:.6f}; predicted {P + dP * dc:.6f} at {W + dW * dc:.6f}")

# -- the period doubling of the bilinear-stiffness oscillator (Omega ≈ 2.1255) moved by k⁻ --------
from pwlreduce.charts import ChartOptions, special_point_sensitivity

sp = special_point_sensitivity("bilinear-stiffness", ("pd", 2.1255), ["k_minus"], "full")
k0, dk = sp.parameter_values["k_minus"], sp.derivatives["k_minus"]
print(f"period doubling at Omega = {sp.omega:.10f}, d Omega / d k- = {dk:.10f}")
ks = k0 + np.array([-0.4, -0.2, 0.2, 0.4])
opts = ChartOptions(omega_window=0.05)
pd_omega = []
for k in ks:  # recomputed at each k⁻ (a continuation in Ω finds the point, then it is corrected)
    got = special_point_sensitivity(
        "bilinear-stiffness", ("pd", sp.omega + dk * (k - k0)), ["k_minus"], "full", values={"k_minus": k}, options=opts
    )
    pd_omega.append(got.omega)
print("k-:", ks.tolist(), "recomputed Omega:", np.round(pd_omega, 6).tolist())

# -- the figure -------------------------------------------------------------------------------------
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4))
a1.plot(pk.grid, pk.curve, label=f"c⁻ = {c0:g}")
a1.plot(moved.grid, moved.curve, label=f"c⁻ = {c0 + dc:g}")
a1.plot([W], [P], "ko")
a1.plot([W1], [P1], "ks", mfc="none", label="recomputed peak")
a1.plot([W + dW * dc], [P + dP * dc], "r+", ms=12, mew=2, label="first-order prediction")
a1.set_xlabel("Ω")
a1.set_ylabel("max of x1 over the orbit")
a1.set_title("quarter car: FRC peak and its sensitivity")
a1.legend(fontsize=8)
kk = np.linspace(ks[0], ks[-1], 2)
a2.plot(kk, sp.omega + dk * (kk - k0), "r-", label=f"tangent, dΩ/dk⁻ = {dk:.4f}")
a2.plot(ks, pd_omega, "ks", mfc="none", label="recomputed period doublings")
a2.plot([k0], [sp.omega], "ko")
a2.set_xlabel("k⁻")
a2.set_ylabel("Ω of the period doubling")
a2.set_title("bilinear stiffness: period doubling vs k⁻")
a2.legend(fontsize=8)
fig.tight_layout()
fig.savefig(OUT / "sensitivity.png", dpi=120)
print("wrote", OUT / "sensitivity.png")
