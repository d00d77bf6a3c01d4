"""Fig. 12 — time histories at the subharmonic resonance (bilinear stiffness, ε = 0.01, Ω = 2.31).

The period-2 steady states of the full model, the critical-manifold ROM and the min and max CPWL
ROMs, each refined by shooting from the state its Fig. 11 sweep-up reached at Ω = 2.31.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ._common import COLORS, OMEGA_SUBHARMONIC, figure_axes, plot_histories, write_csv
from ._step import Claim, Claims, FigureSpec, Settings, StepData, fmt_g, paper_step, verdict_count
from .fig11 import EPS, VARIANTS, Fig11Data

if TYPE_CHECKING:
    from ..engine import Trajectory

#: forcing periods shown
N_PERIODS = 4


@dataclass
class Fig12Data(StepData):
    """The subharmonic steady states of Fig. 12.

    Attributes
    ----------
    te : ndarray, shape (N_PERIODS · n_samples + 1,)
        Sample times over four forcing periods.
    r : ndarray, shape like ``te``
        The excitation R sin Ωt.
    orbits : dict variant → PeriodicOrbit
        The 2-period orbits by shooting.
    history : dict variant → Trajectory
        Each orbit on ``te``, in the phase closest to the full model's.
    """

    te: np.ndarray
    r: np.ndarray
    orbits: dict[str, Any]
    history: dict[str, Any]


def compute(settings: Settings, fig11: Fig11Data) -> Fig12Data:
    """Shoot the period-2 orbits from the end states of ``fig11``'s sweeps at Ω = 2.31."""
    from ..engine import simulate
    from ..models.paper import bilinear_stiffness
    from ..periodic import shoot
    from ..reduction.build import build_model

    st = settings
    om = OMEGA_SUBHARMONIC
    T = 2 * np.pi / om
    sysm = bilinear_stiffness(EPS)
    sweeps = fig11.sweeps
    orbits: dict[str, Any] = {}
    hist: dict[str, Trajectory] = {}
    n_per = N_PERIODS
    te = np.linspace(0.0, n_per * T, n_per * st.n_samples + 1)
    for v in VARIANTS:
        res = sweeps[v]
        i = int(np.argmin(np.abs(res.omega - om)))
        used = fig11.used[v]
        model = build_model(sysm, tuple(used.split("/")) if "/" in used else used)
        orbits[v] = shoot(model, om, res.z_end[i], n_periods=2)
        # the two phases of a period-2 orbit: take the one closest to the full model's
        cands = [orbits[v].z0, orbits[v].z_periods[1]] if v != "full" else [orbits[v].z0]
        best: tuple[float, Trajectory] | None = None
        for zc in cands:
            tr = simulate(model, (0.0, n_per * T), zc, omega=om, t_eval=te)
            d = 0.0 if v == "full" else float(np.max(np.abs(tr.y_full[:, 0] - hist["full"].y_full[:, 0])))
            if best is None or d < best[0]:
                best = (d, tr)
        assert best is not None  # at least one candidate
        hist[v] = best[1]
    return Fig12Data(te=te, r=sysm.params["R"] * np.sin(om * te), orbits=orbits, history=hist)


def claims(data: Fig12Data) -> list[Claim]:
    """fig12-subharmonic."""
    variants, orbits, hist = VARIANTS, data.orbits, data.history
    lp = {v: orbits[v].least_period for v in variants}
    ok = sum(int(lp[v] == 2) for v in variants)
    amp = {v: float(np.max(hist[v].y_full[:, 0])) for v in variants}
    out = Claims()
    out.add(
        "fig12-subharmonic",
        measured="least period of the steady state in forcing periods: "
        + ", ".join(f"{v} {lp[v]}" for v in variants)
        + "; max x1: "
        + ", ".join(f"{v} {fmt_g(amp[v])}" for v in variants),
        how="exact shooting of the 2-period map from the sweep-up state at Ω = 2.31 (Floquet-stable: "
        + ", ".join(f"{v} |μ|max = {fmt_g(orbits[v].spectral_radius, 3)}" for v in variants)
        + ")",
        verdict=verdict_count(ok, len(variants)),
        value=float(lp["full"]),
    )
    return out


def write_data(data: Fig12Data, data_dir: Path) -> dict[str, list[Path]]:
    """``fig12.csv``: t, r and x1, x2 of every model."""
    cols = {"t": data.te, "r": data.r}
    for v in VARIANTS:
        cols[f"{v}_x1"] = data.history[v].y_full[:, 0]
        cols[f"{v}_x2"] = data.history[v].y_full[:, 1]
    return {"fig12": [write_csv(data_dir / "fig12.csv", cols)]}


def plot(data: Fig12Data, axes=None):
    """Fig. 12: x1, x2 and the excitation; ``axes``: 3 matplotlib axes, or None for a new figure."""
    te, r, hist, om = data.te, data.r, data.history, OMEGA_SUBHARMONIC
    T = 2 * np.pi / om
    fig, axes = figure_axes(axes, 9.0, 7.0, 3, 1, sharex=True, gridspec_kw={"height_ratios": [2, 2, 1]})
    plot_histories(axes, te, hist, ("critical", "min", "max", "full"), (0, 1))
    ax = axes[2, 0]
    ax.plot(te, r, color=COLORS["excitation"], lw=1.5, label="excitation r(t) = R sin Ωt")
    ax.set_ylabel("r")
    ax.set_xlabel("t")
    ax.grid(alpha=0.3)
    h1, l1 = axes[0, 0].get_legend_handles_labels()
    h2, l2 = ax.get_legend_handles_labels()
    fig.legend(h1 + h2, l1 + l2, loc="outside lower center", ncol=5, fontsize=8.5)
    for k_ in range(1, N_PERIODS):
        for a in axes[:, 0]:
            a.axvline(k_ * T, color="0.6", lw=0.5, ls=":")
    fig.suptitle(
        f"Fig. 12 — time histories at the subharmonic peak, Ω = {om}, ε = {EPS:g} (dotted: forcing periods)",
        fontsize=11,
    )
    return fig


def _caption(data: Fig12Data) -> str:
    return (
        f"Steady-state time histories over four forcing periods at Ω = {OMEGA_SUBHARMONIC} (the period-2 orbits of "
        "the full model, black; the critical-manifold ROM, green; the CPWL ROMs with min, blue, and max, orange; each "
        "from the sweep-up state, refined by shooting) and the excitation r(t)."
    )


STEP = paper_step(
    __name__,
    "Fig. 12: time histories at Ω = 2.31",
    FigureSpec(
        "fig12",
        "Fig. 12 — time histories at the subharmonic resonance",
        _caption,
        "Time histories at the peak of the subharmonic resonance at Ω = 2.31.",
        plot,
    ),
    needs=("fig11",),
)
