"""Fig. 2 — sliding of the discontinuous ROM, and no sliding in the CPWL models.

The bilinear-damping model (ε = 0.01, Ω = 0.94) with c± as in the paper's caption and as in its text
(the paper contradicts itself), simulated from rest: the full model, the discontinuous ROM (Eq. 20)
and the continuous ROMs (min, max).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ._common import COLORS, OMEGA_DAMPING, figure_axes, plot_line, with_jumps, write_csv
from ._step import (
    HALF_DECADE,
    Claim,
    Claims,
    FigureSpec,
    Settings,
    StepData,
    fmt_g,
    paper_step,
    verdict_at_least,
    verdict_count,
)

#: the models simulated, in the columns of data/fig02_*.csv
VARIANTS = ("full", "discontinuous", "min", "max")


@dataclass
class Fig02Data(StepData):
    """The trajectories of Fig. 2.

    Attributes
    ----------
    settings : Settings
    sets : dict name → (c⁺, c⁻)
        ``"caption"`` and ``"text"``: the two readings of the paper.
    te : ndarray, shape (n,)
        Sample times of the window shown, [fig2_transient T, (fig2_transient + fig2_shown) T].
    t0w, t_end, period : float
        Start and end of the window, the forcing period T.
    runs : dict name → dict variant → Trajectory
        Each model from rest, sampled at ``te``.
    jumps : dict name → dict variant → float
        Largest relative jump of the vector field across a switching surface (checks.field_jumps).
    forced : dict name → dict variant → Trajectory
        The full model and the continuous ROMs with every surface declared a jump surface.
    zoom : dict name → (t_lo, t_hi, dict variant → Trajectory)
        Every model from rest again, densely sampled on a short window around the discontinuous
        ROM's first sliding interval in the window shown (:func:`zoom_window`); empty without one.
    """

    settings: Settings
    sets: dict[str, tuple[float, float]]
    te: np.ndarray
    t0w: float
    t_end: float
    period: float
    runs: dict[str, dict[str, Any]]
    jumps: dict[str, dict[str, float]]
    forced: dict[str, dict[str, Any]]
    zoom: dict[str, tuple[float, float, dict[str, Any]]] = field(default_factory=dict)


#: samples of the zoom window
ZOOM_SAMPLES = 600


def zoom_window(intervals, t0w: float, t_end: float, period: float) -> tuple[float, float] | None:
    """The window of the inset: the first sliding interval (a, b) inside [t0w, t_end], padded by
    max(4 (b − a), T/40) on each side (clipped to the window); None without one."""
    for a, b, *_ in intervals:
        if a >= t0w and b <= t_end:
            pad = max(4.0 * (b - a), period / 40.0)
            return max(t0w, a - pad), min(t_end, b + pad)
    return None


def _forced_filippov(model, omega, t_end, t_eval):
    """Simulate a runtime model with every switching surface declared a jump surface."""
    from ..engine import simulate

    rt = model.runtime(omega)
    return simulate(with_jumps(rt, np.ones(rt.n_surfaces, dtype=bool)), (0.0, t_end), None, t_eval=t_eval)


def compute(settings: Settings) -> Fig02Data:
    from ..engine import simulate
    from ..models.paper import bilinear_damping
    from ..reduction.build import build_model
    from ..reduction.checks import field_jumps

    st = settings
    om = OMEGA_DAMPING
    T = 2 * np.pi / om
    t_end = (st.fig2_transient + st.fig2_shown) * T
    t0w = st.fig2_transient * T
    te = np.linspace(t0w, t_end, st.fig2_shown * st.n_samples + 1)
    sets = {"caption": (0.01, 1.8), "text": (1.8, 0.01)}
    all_runs, all_jumps, all_forced, zoom = {}, {}, {}, {}
    for name, (cp, cm) in sets.items():
        sysm = bilinear_damping(0.01, c_plus=cp, c_minus=cm)
        runs = {}
        for v in VARIANTS:
            model = build_model(sysm, v)
            runs[v] = simulate(model, (0.0, t_end), None, omega=om, t_eval=te)
        all_runs[name] = runs
        all_jumps[name] = {v: field_jumps(build_model(sysm, v).runtime(om))["max_field_jump"] for v in VARIANTS}
        all_forced[name] = {
            v: _forced_filippov(build_model(sysm, v), om, t_end, te[::10]) for v in ("full", "min", "max")
        }
        win = zoom_window(runs["discontinuous"].sliding_intervals, t0w, t_end, T)
        if win is not None:
            tz = np.linspace(win[0], win[1], ZOOM_SAMPLES + 1)
            zoom[name] = (
                win[0],
                win[1],
                {v: simulate(build_model(sysm, v), (0.0, win[1]), None, omega=om, t_eval=tz) for v in VARIANTS},
            )
    return Fig02Data(
        settings=st,
        sets=sets,
        te=te,
        t0w=t0w,
        t_end=t_end,
        period=T,
        runs=all_runs,
        jumps=all_jumps,
        forced=all_forced,
        zoom=zoom,
    )


def claims(data: Fig02Data) -> list[Claim]:
    """fig02-sliding-caption, fig02-sliding-text, fig02-parameters, fig02-no-sliding, fig02-accuracy."""
    from ..reduction.checks import JUMP_RTOL

    st, sets, T, t0w, t_end = data.settings, data.sets, data.period, data.t0w, data.t_end
    out = Claims()
    for name in sets:
        d = data.runs[name]["discontinuous"]
        n_sl = len(d.sliding_intervals)
        per_period = d.sliding_time(t0w, t_end) / st.fig2_shown
        cp, cm = sets[name]
        out.add(
            f"fig02-sliding-{name}",
            text={"c_plus": cp, "c_minus": cm},
            measured=f"{n_sl} sliding intervals in t ∈ [0, {st.fig2_transient + st.fig2_shown}T]; in the window of the "
            f"figure {fmt_g(per_period)} time units of sliding per forcing period ({fmt_g(100 * per_period / T, 3)} % of T)",
            verdict=verdict_count(int(n_sl > 0), 1),
            value=float(n_sl),
        )

    pc = data.runs["caption"]["discontinuous"].sliding_time(t0w, t_end)
    pt = data.runs["text"]["discontinuous"].sliding_time(t0w, t_end)
    rel = abs(pc - pt) / max(pc, pt, 1e-300)
    mirror = {}
    for a, b in (("min", "max"), ("max", "min"), ("full", "full"), ("discontinuous", "discontinuous")):
        ya = data.runs["caption"][a].y_full[:, :2]
        yb = data.runs["text"][b].y_full[:, :2]
        # z -> -z, t -> t + T/2: compare caption at t with -text at t + T/2 (shift by half a period of samples)
        half = st.n_samples // 2
        mirror[a] = float(np.max(np.abs(ya[:-half] + yb[half:])) / np.max(np.abs(ya)))
    identical_params = sets["caption"] == sets["text"]
    mirror_ok = rel <= 1e-6 and max(mirror.values()) <= 1e-3
    out.add(
        id="fig02-parameters",
        measured=f"both readings slide; steady sliding time per window {fmt_g(pc, 6)} (caption) vs {fmt_g(pt, 6)} (text), "
        f"relative difference {fmt_g(rel)}; caption(t) = −text(t + T/2) to {fmt_g(max(mirror.values()))} "
        "(relative, x1 and x2, with min ↔ max): the two systems are mirror images under z → −z, "
        "t → t + T/2 (r(t + T/2) = −r(t)), so the swap is immaterial",
        verdict="agrees" if identical_params else ("partly" if mirror_ok else "disagrees"),
        value=rel,
    )

    max_jump = max(v for name in sets for k_, v in data.jumps[name].items() if k_ != "discontinuous")
    n_forced = sum(len(tr.sliding_intervals) for name in sets for tr in data.forced[name].values())
    kinds: dict[str, int] = {}
    for name in sets:
        for tr in data.forced[name].values():
            for e in tr.events:
                kinds[e.kind] = kinds.get(e.kind, 0) + 1
    kinds_txt = ", ".join(f"{n} {k_}" for k_, n in sorted(kinds.items())) or "none"
    disc_jump = min(data.jumps[name]["discontinuous"] for name in sets)
    ok_nosl = int(max_jump <= JUMP_RTOL) + int(n_forced == 0)
    out.add(
        id="fig02-no-sliding",
        measured=f"largest relative jump of the vector field across any switching surface: {fmt_g(max_jump)} "
        f"(full, min, max; the discontinuous ROM: {fmt_g(disc_jump)}); forced through the Filippov layer with "
        f"every surface declared a jump surface: {n_forced} sliding intervals; events: {kinds_txt}",
        criterion=f"agrees if the field jump ≤ {JUMP_RTOL:g} and no sliding interval is found, partly if one holds",
        verdict=verdict_count(ok_nosl, 2),
        value=float(n_forced),
    )

    errs = {}
    for name in sets:
        runs = data.runs[name]
        yf = runs["full"].y_full[:, :2]
        for v in ("discontinuous", "min", "max"):
            e = np.max(np.abs(runs[v].y_full[:, :2] - yf), axis=0) / np.max(np.abs(yf), axis=0)
            errs[name, v] = float(np.max(e))
    ratio = min(errs[n, "discontinuous"] / max(errs[n, "min"], errs[n, "max"]) for n in sets)
    out.add(
        id="fig02-accuracy",
        measured="largest relative error of x1, x2 in the window: "
        + "; ".join(
            f"{n}: disc. {fmt_g(errs[n, 'discontinuous'], 3)}, min {fmt_g(errs[n, 'min'], 3)}, max {fmt_g(errs[n, 'max'], 3)}"
            for n in sets
        )
        + f"; smallest ratio disc./continuous {fmt_g(ratio, 3)}",
        verdict=verdict_at_least(ratio, HALF_DECADE, 1.0),
        value=ratio,
    )
    return out


def write_data(data: Fig02Data, data_dir: Path) -> dict[str, list[Path]]:
    """``fig02_caption.csv``, ``fig02_text.csv`` (x1, x2 of every model) and ``fig02_sliding.csv``."""
    sets, te, variants = data.sets, data.te, VARIANTS
    files = []
    for name in sets:
        cols = {"t": te}
        for v in variants:
            y = data.runs[name][v].y_full
            cols[f"{v}_x1"] = y[:, 0]
            cols[f"{v}_x2"] = y[:, 1]
        files.append(write_csv(data_dir / f"fig02_{name}.csv", cols))
    rows = [(name, a, b) for name in sets for a, b, _ in data.runs[name]["discontinuous"].sliding_intervals]
    files.append(
        write_csv(
            data_dir / "fig02_sliding.csv",
            {
                "parameters": np.array([r_[0] for r_ in rows], dtype=object).astype(str),
                "t_start": np.array([r_[1] for r_ in rows]),
                "t_end": np.array([r_[2] for r_ in rows]),
            },
        )
    )
    return {"fig02": files}


def plot(data: Fig02Data, axes=None):
    """Fig. 2: rows = parameter sets, columns = x1, x2 (``axes``: 2 × 2 matplotlib axes, or None for a new figure)."""
    st, sets, t0w, t_end, om = data.settings, data.sets, data.t0w, data.t_end, OMEGA_DAMPING
    fig, axes = figure_axes(axes, 13, 6.4, 2, 2, sharex=True)
    for i, name in enumerate(sets):
        runs = data.runs[name]
        cp, cm = sets[name]
        for j, state in enumerate(("x1", "x2")):
            ax = axes[i, j]
            for v in ("discontinuous", "min", "max", "full"):
                kw: dict[str, Any] = {"ls": ":", "lw": 2.2} if v == "full" else {}
                plot_line(ax, runs[v].t, runs[v].y_full[:, j], v, **kw)
            for a, b, _ in runs["discontinuous"].sliding_intervals:
                if b >= t0w and a <= t_end:
                    ax.axvspan(max(a, t0w), min(b, t_end), color=COLORS["discontinuous"], alpha=0.45, lw=0)
            if j == 1 and name in data.zoom:
                _zoom_inset(ax, data.zoom[name], j)
            ax.set_ylabel(state)
            ax.set_title(f"({'ab'[j]}{i + 1}) {state}, {name}: c⁺ = {cp:g}, c⁻ = {cm:g}", fontsize=10)
            ax.grid(alpha=0.3)
            if j == 1:
                ax.axhline(0, color="0.5", lw=0.6)
    for ax in axes[-1]:
        ax.set_xlabel("t")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    from matplotlib.patches import Patch

    handles.append(Patch(color=COLORS["discontinuous"], alpha=0.45))
    labels.append("sliding of the discontinuous ROM")
    fig.legend(handles, labels, loc="outside lower center", ncol=5, fontsize=9)
    fig.suptitle(
        f"Fig. 2 — slow variables, Ω = {om}, ε = 0.01, m = k = R = 1, t ∈ [{st.fig2_transient}T, "
        f"{st.fig2_transient + st.fig2_shown}T] (from rest)",
        fontsize=11,
    )
    return fig


def _zoom_inset(ax, zoom, j: int) -> None:
    """An inset of the panel ``ax`` (state column ``j``) on the zoom window, its sliding shaded."""
    lo, hi, runs = zoom
    ins = ax.inset_axes([1.04, 0.08, 0.36, 0.84])  # beside the panel: the curves fill the panel itself
    for v in ("discontinuous", "min", "max", "full"):
        kw = {"ls": ":", "lw": 2.0} if v == "full" else {"lw": 1.2}
        plot_line(ins, runs[v].t, runs[v].y_full[:, j], v, **kw)
    for a, b, _ in runs["discontinuous"].sliding_intervals:
        if b >= lo and a <= hi:
            ins.axvspan(max(a, lo), min(b, hi), color=COLORS["discontinuous"], alpha=0.45, lw=0)
    ins.axhline(0, color="0.5", lw=0.6)
    ins.set_xlim(lo, hi)
    from matplotlib.ticker import MaxNLocator

    ins.xaxis.set_major_locator(MaxNLocator(3))
    ins.yaxis.set_major_locator(MaxNLocator(3))
    ins.tick_params(labelsize=7)
    ins.grid(alpha=0.3)
    ins.set_title("zoom on a sliding interval", fontsize=8)
    ins.yaxis.tick_right()  # the left side borders the panel
    indicator = ax.indicate_inset_zoom(ins, edgecolor="0.4")
    connectors = indicator[1] if isinstance(indicator, tuple) else indicator.connectors  # matplotlib < 3.10: a tuple
    for c in connectors or ():  # the rectangle only: the connectors would cross the curves
        c.set_visible(False)


def _caption(data: Fig02Data) -> str:
    st = data.settings
    return (
        f"Time histories of x1 and x2 of the full model (black dotted), the discontinuous ROM (Eq. 20, yellow; its "
        f"sliding intervals shaded; beside each x2 panel a zoom on one of them) and the continuous ROMs with min (blue) and max (orange), Ω = 0.94, ε = 0.01, "
        f"m = k = R = 1, after {st.fig2_transient} periods from rest. Top row: c± as in the paper's caption "
        f"(c⁺ = 0.01, c⁻ = 1.8); bottom row: as in its text (c⁺ = 1.8, c⁻ = 0.01)."
    )


STEP = paper_step(
    __name__,
    "Fig. 2: sliding of the discontinuous ROM",
    FigureSpec(
        "fig02",
        "Fig. 2 — sliding of the discontinuous ROM",
        _caption,
        "Time histories showing the sliding behavior in the discontinuous ROM for Ω = 0.94, c⁺ = 0.01, c⁻ = 1.8, "
        "ε = 0.01, m = k = R = 1 (text: c⁺ = 1.8, c⁻ = 0.01).",
        plot,
    ),
)
