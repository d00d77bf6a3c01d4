"""Figs. 8 and 9 — steady-state time histories at the main resonance (bilinear damping, ε = 0.1, Ω = 0.94).

Fig. 8: the slow variables x1, x2; Fig. 9: the fast variables y1, y2 (reconstructed by the lift for
the ROMs), of the full model and the min and max CPWL ROMs over two forcing periods.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ._common import OMEGA_DAMPING, STATE_NAMES, figure_axes, orbit_history, plot_histories, write_csv
from ._step import Claim, Claims, FigureSpec, Settings, StepData, fmt_g, paper_step, verdict_count
from .fig07 import EPS, VARIANTS


@dataclass
class Fig08Data(StepData):
    """The steady states of Figs. 8 and 9.

    Attributes
    ----------
    settings : Settings
    history : dict variant → Trajectory
        Two forcing periods of each steady state (exact shooting) from phase 0,
        ``settings.n_samples`` samples per period.
    """

    settings: Settings
    history: dict[str, Any]


def compute(settings: Settings) -> Fig08Data:
    from ..models.paper import bilinear_damping
    from ..periodic import shoot
    from ..reduction.build import build_model

    om = OMEGA_DAMPING
    sysm = bilinear_damping(EPS)
    models = {v: build_model(sysm, v) for v in VARIANTS}
    orbits = {v: shoot(m_, om) for v, m_ in models.items()}
    hist = {v: orbit_history(models[v], orbits[v], om, 2, settings.n_samples) for v in models}
    return Fig08Data(settings=settings, history=hist)


def claims(data: Fig08Data) -> list[Claim]:
    """fig08-slow, fig09-fast."""
    hist = data.history
    yf = hist["full"].y_full
    n1 = data.settings.n_samples + 1  # one period of samples for the error measures
    rms = {
        (v, i): float(np.sqrt(np.mean((hist[v].y_full[:n1, i] - yf[:n1, i]) ** 2)) / np.max(np.abs(yf[:n1, i])))
        for v in ("min", "max")
        for i in range(4)
    }
    out = Claims()
    for id_, better, states in (("fig08-slow", "max", (0, 1)), ("fig09-fast", "min", (2, 3))):
        # the number of the states on which the ROM ``better`` has the smaller error
        worse = "min" if better == "max" else "max"
        n_better = sum(rms[better, i] < rms[worse, i] for i in states)
        a, b = (STATE_NAMES[i] for i in states)
        out.add(
            id_,
            text={"better": better, "worse": worse, "a": a, "b": b},
            measured="relative RMS error over one steady period: "
            + "; ".join(
                f"{STATE_NAMES[i]}: min {fmt_g(rms['min', i], 3)}, max {fmt_g(rms['max', i], 3)}" for i in states
            ),
            verdict=verdict_count(n_better, 2),
            value=float(n_better),
        )
    return out


def write_data(data: Fig08Data, data_dir: Path) -> dict[str, list[Path]]:
    """``fig08.csv`` (x1, x2 of every model) and ``fig09.csv`` (y1, y2)."""
    hist = data.history
    cols = {"t": hist["full"].t}
    for v in hist:
        for i, n in enumerate(STATE_NAMES):
            cols[f"{v}_{n}"] = hist[v].y_full[:, i]
    f8 = [
        write_csv(data_dir / "fig08.csv", {k_: v_ for k_, v_ in cols.items() if k_ == "t" or k_[-2:] in ("x1", "x2")})
    ]
    f9 = [
        write_csv(data_dir / "fig09.csv", {k_: v_ for k_, v_ in cols.items() if k_ == "t" or k_[-2:] in ("y1", "y2")})
    ]
    return {"fig08": f8, "fig09": f9}


def plot(data: Fig08Data, which: str = "slow", axes=None):
    """Fig. 8 (``which="slow"``) or Fig. 9 (``"fast"``); ``axes``: 2 matplotlib axes, or None for a new figure."""
    hist = data.history
    t = hist["full"].t
    key, idx = ("fig08", (0, 1)) if which == "slow" else ("fig09", (2, 3))
    fig, axes = figure_axes(axes, 9.0, 6.0, 2, 1, sharex=True)
    plot_histories(axes, t, hist, VARIANTS, idx)
    axes[-1, 0].set_xlabel("t")
    axes[0, 0].legend(fontsize=9, loc="upper right")
    fig.suptitle(
        f"Fig. {key[-1]} — {which} variables at Ω = {OMEGA_DAMPING}, ε = {EPS:g} (steady state, two periods)",
        fontsize=11,
    )
    return fig


def _spec(key: str, idx: tuple[int, int], what: str) -> FigureSpec:
    def caption(data: Fig08Data) -> str:
        return (
            f"Steady-state time histories (two forcing periods, phase 0 at t = 0) of {STATE_NAMES[idx[0]]} and "
            f"{STATE_NAMES[idx[1]]} for the full model (black) and the CPWL ROMs with min (blue) and max (orange), "
            f"parameters (42), ε = {EPS:g}, Ω = {OMEGA_DAMPING}"
            + ("; for the ROMs the fast variables are reconstructed by the lift." if what == "fast" else ".")
        )

    return FigureSpec(
        key,
        f"Fig. {key[-1]} — time histories of the {what} variables",
        caption,
        f"Time histories of the {what} variables for Ω = 0.94 and ε = 0.1 (the same legend as in Fig. 7).",
        lambda data: plot(data, what),
    )


STEP = paper_step(
    __name__,
    "Figs. 8–9: time histories at Ω = 0.94 (ε = 0.1)",
    _spec("fig08", (0, 1), "slow"),
    _spec("fig09", (2, 3), "fast"),
)
