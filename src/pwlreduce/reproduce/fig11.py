"""Fig. 11 — frequency-response curves, errors and the subharmonic onset with bilinear stiffness (ε = 0.01).

Sweep-ups of the full model, the critical-manifold ROM and the min and max CPWL ROMs of the 2-DOF
oscillator (59) (Fig. 11a: max x1; Fig. 11b: the errors E(Ω) of Eq. 60), continuations near the
subharmonic onset with period-doubling detection, and sweeps at further ε for the order of the errors.
Fig. 12 starts from these sweeps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ._common import (
    COLORS,
    figure_ax,
    label_panel,
    peak_change,
    plot_line,
    quiet_continuation,
    sweep_models,
    window_peak,
    with_equivalent_rules,
    write_csv,
)
from ._step import (
    FREQ_AGREE,
    FREQ_PARTLY,
    HALF_DECADE,
    VERDICTS,
    Claim,
    Claims,
    FigureSpec,
    Settings,
    StepData,
    fmt_g,
    paper_step,
    verdict_close,
    verdict_count,
    verdict_shift,
)

EPS = 0.01
VARIANTS = ("full", "critical", "min", "max")
_NAMES = {"super": "superharmonic", "main": "main", "sub": "subharmonic"}


@dataclass
class Fig11Data(StepData):
    """The sweeps, errors, period doublings and peaks of Fig. 11.

    Attributes
    ----------
    settings : Settings
    sweeps : dict variant → SweepResult
        Sweep-ups on ``settings.stiffness_grid`` (variants :data:`VARIANTS`).
    used : dict variant → str
        The matching rules actually used (``"min"``, or ``"plus/min"`` after a chattering fallback).
    omega : ndarray, shape (n,)
    u : dict variant → ndarray, shape (n,)
        max x1 over the recorded window.
    E : dict variant → ndarray, shape (n,)
        E(Ω) of Eq. (60) of the critical, min and max ROMs.
    pd : dict variant → float
        The first period doubling of the period-1 branch found by continuation (NaN if none).
    windows : dict name → (lo, hi, paper's Ω)
        Search windows of the superharmonic, main and subharmonic peaks.
    peaks : dict (variant, window) → (Ω, u)
    w_bilinear : float
        The bilinear natural frequency 2/(1/ω⁺ + 1/ω⁻), ω± = √(k±/m).
    median_E : dict ε → dict variant → float
        median |E(Ω)| below the subharmonic onset (Ω ≤ 2) at ε = 0.01 and ``settings.eps_scaling``.
    slope : dict variant → float
        Least-squares exponent p of median |E| ∝ ε^p.
    """

    settings: Settings
    sweeps: dict[str, Any]
    used: dict[str, str]
    omega: np.ndarray
    u: dict[str, np.ndarray]
    E: dict[str, np.ndarray]
    pd: dict[str, float]
    windows: dict[str, tuple[float, float, float]]
    peaks: dict[tuple[str, str], tuple[float, float]]
    w_bilinear: float
    median_E: dict[float, dict[str, float]]
    slope: dict[str, float]


def compute(settings: Settings) -> Fig11Data:
    from ..files.frc_file import frc_error_table  # E(Ω) as arrays: no xarray to import
    from ..models.paper import bilinear_stiffness

    st = settings
    eps = EPS
    sysm = bilinear_stiffness(eps)
    variants = VARIANTS
    notes: list[str] = []
    sweeps, used = sweep_models(st, notes, sysm, variants, st.stiffness_grid, "Fig. 11")
    om = sweeps["full"].omega
    u = {v: sweeps[v].maxima[:, 0] for v in variants}
    E = {v: frc_error_table(sweeps["full"], sweeps[v], "x1")["E"] for v in ("critical", "min", "max")}

    # continuation near the subharmonic onset: period doublings
    pd = {}
    for v in variants:
        cres, _ = with_equivalent_rules(
            notes,
            sysm,
            v,
            lambda model: quiet_continuation(model, st.continuation_span),
            lambda exc, alt: (
                f"Fig. 11: continuation of the '{v}' ROM stopped with TooManyEventsError; rerun with the "
                f"equivalent rules {alt} (same slow dynamics)."
            ),
        )
        pds = [s_.omega for s_ in cres.special_points if s_.kind == "pd" and s_.n_periods == 1]
        pd[v] = min(pds) if pds else float("nan")

    # resonance peaks: the main one is the global maximum of the full model's FRC; the super- and
    # subharmonic ones are the highest local maxima below 0.75 Ω_main and above 1.5 Ω_main
    main_w = float(om[int(np.argmax(u["full"]))])
    windows = {
        "super": (float(om.min()), 0.75 * main_w, 0.58),
        "main": (float(om.min()), float(om.max()), 1.09),
        "sub": (1.5 * main_w, float(om.max()), 2.31),
    }
    peaks = {
        (v, w): window_peak(om, u[v], lo, hi, local=(w != "main"))
        for v in variants
        for w, (lo, hi, _) in windows.items()
    }
    kp, km = sysm.params["k_plus"], sysm.params["k_minus"]
    mm = sysm.params["m"]
    w_b = 2.0 / (1.0 / math.sqrt(kp / mm) + 1.0 / math.sqrt(km / mm))

    # the order in ε of the errors: median |E| below the subharmonic onset at several ε
    step = st.stiffness_grid.split(":")[2]
    below = om <= 2.0 + 1e-9
    med = {0.01: {v: float(np.nanmedian(np.abs(E[v][below]))) for v in E}}
    for e2 in st.eps_scaling:
        s2 = bilinear_stiffness(e2)
        sw2, _ = sweep_models(st, notes, s2, variants, f"0.3:2.0:{step}", f"E(Ω) at ε = {e2:g}")
        med[e2] = {v: float(np.nanmedian(np.abs(frc_error_table(sw2["full"], sw2[v], "x1")["E"]))) for v in E}
    eps_list = sorted(med)
    slope = {v: float(np.polyfit(np.log(eps_list), np.log([med[e_][v] for e_ in eps_list]), 1)[0]) for v in E}
    return Fig11Data(
        settings=st,
        sweeps=sweeps,
        used=used,
        omega=om,
        u=u,
        E=E,
        pd=pd,
        windows=windows,
        peaks=peaks,
        w_bilinear=w_b,
        median_E=med,
        slope=slope,
        notes=notes,
    )


def amplitude_jump(omega: np.ndarray, u: np.ndarray, lo: float, hi: float) -> tuple[float, float, float]:
    """The jump of a sweep onto the subharmonic branch: the largest rise u[i+1]/u[i] with both
    frequencies in [lo, hi].

    Returns
    -------
    (Ω before, Ω after, ratio) : the grid frequencies around the jump and u[i+1]/u[i] (NaNs if the
    window holds fewer than two frequencies).  The onset of the sweep is the Ω after.
    """
    idx = np.nonzero((omega >= lo - 1e-12) & (omega <= hi + 1e-12))[0]
    if idx.size < 2:
        return float("nan"), float("nan"), float("nan")
    r = u[idx[1:]] / u[idx[:-1]]
    k = int(np.nanargmax(r))
    return float(omega[idx[k]]), float(omega[idx[k + 1]]), float(r[k])


def period2_band(omega: np.ndarray, period: np.ndarray, omega_pd: float) -> tuple[float, float] | None:
    """The Ω range shaded as the full model's period-2 response in Fig. 11a.

    Near a period doubling the period-1 orbit's multiplier is close to −1, so a sweep's finite
    window can still look period-2 below it (a decaying transient).  The band therefore starts at
    the period doubling found by continuation, ``omega_pd``, and ends at the last period-2 sweep
    response above it; without a period doubling (NaN) it starts at the first of three
    consecutive period-2 responses.  None if there is no period-2 response in that range.
    """
    p2 = np.asarray(period) == 2
    if math.isfinite(omega_pd):
        lo = float(omega_pd)
    else:
        lo = next((float(omega[i]) for i in range(p2.size - 2) if p2[i] and p2[i + 1] and p2[i + 2]), float("nan"))
        if not math.isfinite(lo):
            return None
    above = p2 & (np.asarray(omega) >= lo)
    if not np.any(above):
        return None
    return lo, float(np.asarray(omega)[above].max())


def claims(data: Fig11Data) -> list[Claim]:
    """fig11-super, -main, -sub, -rom-peaks, -error-peak, -onset, -error-size, -critical, -error-order."""
    st, eps, variants, names = data.settings, EPS, VARIANTS, _NAMES
    om, E, pd, windows, peaks, w_b = data.omega, data.E, data.pd, data.windows, data.peaks, data.w_bilinear
    out = Claims()
    for w, (lo, hi, paper_w) in windows.items():
        wf, uf = peaks["full", w]
        extra = ""
        if w == "main":
            extra = (
                f"; the bilinear natural frequency of the slow oscillator, 2/(1/ω⁺ + 1/ω⁻) with ω± = √(k±/m), is "
                f"{fmt_g(w_b)} (the superharmonic and subharmonic peaks sit near ω_b/2 = {fmt_g(w_b / 2, 3)} and "
                f"2ω_b = {fmt_g(2 * w_b, 3)}), so 1.09 is inconsistent with the paper's own 0.58 and 2.31"
            )
        sweep = {"grid": st.stiffness_grid, "periods": st.periods, "record": st.record}
        out.add(
            f"fig11-{w}",
            text={**sweep, "lo": fmt_g(lo, 3), "hi": fmt_g(hi, 3), "agree": FREQ_AGREE, "partly": FREQ_PARTLY},
            measured=f"peak of max x1 (full model) at Ω = {fmt_g(wf, 4)} (max x1 = {fmt_g(uf)}), Δ = {wf - paper_w:+.3f}{extra}",
            verdict=verdict_close(wf, paper_w, FREQ_AGREE, FREQ_PARTLY),
            value=wf,
        )
    change = {(v, w): peak_change(peaks, v, w) for v in ("min", "max") for w in windows}
    parts = [f"{v} {names[w][:5]}.: ΔΩ = {dw:+.2f}, Δu/u = {100 * du:+.2f} %" for (v, w), (dw, du) in change.items()]
    ok = sum(int(abs(dw) <= FREQ_AGREE and abs(du) <= eps) for dw, du in change.values())
    part_ok = sum(int(abs(dw) <= FREQ_PARTLY and abs(du) <= HALF_DECADE * eps) for dw, du in change.values())
    out.add(
        id="fig11-rom-peaks",
        measured="; ".join(parts),
        criterion=f"agrees if all six peaks have |ΔΩ| ≤ {FREQ_AGREE} and |Δu/u| ≤ ε; partly if all are within "
        f"{FREQ_PARTLY} and √10 ε; else disagrees",
        verdict="agrees" if ok == 6 else ("partly" if part_ok == 6 else "disagrees"),
        value=float(ok),
    )

    win = (om >= 1.9) & (om <= 2.4)
    epk = {v: float(om[win][int(np.nanargmax(np.abs(E[v][win])))]) for v in ("min", "max")}
    out.add(
        id="fig11-error-peak",
        measured="largest |E(Ω)| in [1.9, 2.4] at Ω = "
        + ", ".join(f"{fmt_g(epk[v], 4)} ({v}, E = {fmt_g(E[v][np.argmin(np.abs(om - epk[v]))], 3)})" for v in epk),
        criterion=f"agrees if both within {FREQ_AGREE} of 2.11, partly if within {FREQ_PARTLY}, else disagrees",
        verdict=max((verdict_close(epk[v], 2.11, FREQ_AGREE, FREQ_PARTLY) for v in epk), key=VERDICTS.index),
        value=epk["min"],
    )

    sub_lo = windows["sub"][0]
    jumps = {v: amplitude_jump(om, data.u[v], sub_lo, peaks[v, "sub"][0]) for v in variants}
    d_om = float(st.stiffness_grid.split(":")[2])
    steps = {v: int(round((jumps[v][1] - jumps["full"][1]) / d_om)) for v in ("critical", "min", "max")}
    dpd = {v: pd[v] - pd["full"] for v in ("min", "max")}
    shift_v = [verdict_shift(dpd[v], FREQ_AGREE, FREQ_PARTLY) for v in dpd]
    out.add(
        id="fig11-onset",
        measured="period doubling (onset of the period-2 branch) by continuation: "
        + ", ".join(f"{v} {fmt_g(pd[v], 5)}" for v in variants)
        + "; shift of min "
        + f"{dpd['min']:+.4f}, max {dpd['max']:+.4f}; "
        "onset of the subharmonic branch in the sweeps (the largest rise of max x1 between neighbouring grid "
        "frequencies, Ω before → after, ratio): "
        + ", ".join(f"{v} {fmt_g(jumps[v][0], 4)} → {fmt_g(jumps[v][1], 4)} (×{jumps[v][2]:.2f})" for v in variants)
        + "; ROM onsets against the full model's, in grid steps: "
        + ", ".join(f"{v} {steps[v]:+d}" for v in steps),
        how=f"pseudo-arclength continuation of the period-1 orbits over Ω ∈ [{st.continuation_span[0]}, {st.continuation_span[1]}] "
        "with period-doubling detection (det(Φ + I) = 0, located by bisection); in each model's sweep, the largest "
        f"ratio u(Ω_i+1)/u(Ω_i) of max x1 with both frequencies between {fmt_g(sub_lo, 3)} (1.5 × the main resonance) "
        "and the model's subharmonic peak",
        criterion=f"agrees if both ROMs' onsets are shifted by 0 < |Δ| ≤ {FREQ_AGREE}, partly if ≤ {FREQ_PARTLY}, else disagrees",
        verdict=max(shift_v, key=VERDICTS.index),
        value=dpd["min"],
    )

    excl = np.abs(om - pd["full"]) <= 0.05 if math.isfinite(pd["full"]) else np.zeros(om.size, bool)
    stats = {v: (float(np.nanmax(np.abs(E[v][~excl]))), float(np.nanmedian(np.abs(E[v][~excl])))) for v in E}
    worst_max = max(stats[v][0] for v in ("min", "max"))
    worst_med = max(stats[v][1] for v in ("min", "max"))
    v_err = (
        "agrees" if worst_max <= HALF_DECADE * eps else ("partly" if worst_med <= HALF_DECADE * eps else "disagrees")
    )
    out.add(
        id="fig11-error-size",
        measured="away from the onset (|Ω − Ω_PD,full| > 0.05): "
        + "; ".join(
            f"{v}: max |E| = {fmt_g(stats[v][0], 3)} ({fmt_g(stats[v][0] / eps, 3)} ε), median {fmt_g(stats[v][1], 3)} "
            f"({fmt_g(stats[v][1] / eps, 3)} ε)"
            for v in ("min", "max", "critical")
        )
        + " (the critical ROM for comparison, "
        "not in the verdict)",
        verdict=v_err,
        value=worst_max,
    )

    n_better = sum(stats[v][1] < stats["critical"][1] for v in ("min", "max"))
    out.add(
        id="fig11-critical",
        measured="median |E| away from the onset: "
        + ", ".join(f"{v} {fmt_g(stats[v][1], 3)}" for v in ("critical", "min", "max"))
        + "; mean |E| over the whole grid: "
        + ", ".join(f"{v} {fmt_g(np.nanmean(np.abs(E[v])), 3)}" for v in E),
        verdict=verdict_count(n_better, 2),
        value=stats["critical"][1] / max(stats["min"][1], stats["max"][1]),
    )

    # the order in ε of the errors
    step = st.stiffness_grid.split(":")[2]
    med, slope = data.median_E, data.slope
    eps_list = sorted(med)
    n_first = sum(slope[v] >= 0.75 for v in ("min", "max"))
    out.add(
        id="fig11-error-order",
        measured="median |E(Ω)| on Ω ∈ [0.3, 2.0] (below the subharmonic onset): "
        + "; ".join(
            f"ε = {e_:g}: " + ", ".join(f"{v} {fmt_g(med[e_][v], 3)}" for v in ("min", "max", "critical"))
            for e_ in eps_list
        )
        + "; fitted exponent p of median |E| ∝ ε^p: "
        + ", ".join(f"{v} {slope[v]:.2f}" for v in ("min", "max", "critical")),
        how="sweep-ups of the full model and the ROMs of the bilinear-stiffness oscillator (59) at each ε on the grid "
        f"step {step}, E(Ω) of Eq. (60), least-squares slope of log median |E| against log ε",
        verdict=verdict_count(n_first, 2),
        value=min(slope["min"], slope["max"]),
    )
    return out


def write_data(data: Fig11Data, data_dir: Path) -> dict[str, list[Path]]:
    """``frc_stiffness_*.csv`` (the raw sweeps), ``fig11a*.csv`` and ``fig11b*.csv``."""
    from ..frc import write_frc

    variants, sweeps, om, u, E, pd = VARIANTS, data.sweeps, data.omega, data.u, data.E, data.pd
    for v in variants:
        write_frc(sweeps[v], data_dir / f"frc_stiffness_{v}.csv")
    med = data.median_E
    eps_list = sorted(med)
    write_csv(
        data_dir / "fig11b_eps_scaling.csv",
        {"eps": np.array(eps_list), **{f"median_abs_E_{v}": np.array([med[e_][v] for e_ in eps_list]) for v in E}},
    )
    cols = {"omega": om}
    for v in variants:
        cols[f"{v}_max_x1"] = u[v]
        cols[f"{v}_period"] = sweeps[v].period
    f11a = [
        write_csv(data_dir / "fig11a.csv", cols),
        write_csv(
            data_dir / "fig11a_period_doubling.csv",
            {"model": np.array(list(pd), dtype=str), "omega_pd": np.array([pd[v] for v in pd])},
        ),
    ]
    f11a += [data_dir / f"frc_stiffness_{v}.csv" for v in variants]
    f11b = [
        write_csv(data_dir / "fig11b.csv", {"omega": om, **{f"E_{v}": E[v] for v in E}}),
        data_dir / "fig11b_eps_scaling.csv",
    ]
    return {"fig11a": f11a, "fig11b": f11b}


def plot_fig11a(data: Fig11Data, ax=None):
    """Fig. 11a: the FRCs (log scale) with an inset on the subharmonic onset; ``ax``: a matplotlib axes or None."""
    variants, sweeps, om, u, pd, windows, peaks, names = (
        VARIANTS,
        data.sweeps,
        data.omega,
        data.u,
        data.pd,
        data.windows,
        data.peaks,
        _NAMES,
    )
    eps = EPS
    fig, ax = figure_ax(ax, 8.6, 5.4)
    band = period2_band(om, sweeps["full"].period, pd["full"])
    if band is not None:
        ax.axvspan(*band, color="0.85", lw=0, label="period-2 response (full)")
    for v in ("critical", "min", "max", "full"):
        plot_line(ax, om, u[v], v)
    for v in variants:
        if math.isfinite(pd[v]):
            ax.axvline(pd[v], color=COLORS[v], lw=0.8, ls=":")
    ax.set_yscale("log")
    ax.set_ylim(top=1.5 * float(np.max(u["full"])))  # (log scale: room for the legend, not 3× the peak)
    ax.set_xlabel("Ω [rad/s]")
    ax.set_ylabel("max x1 over one period")
    zoom = (om >= 2.0) & (om <= 2.45)
    if np.any(zoom):
        ins = ax.inset_axes([0.40, 0.06, 0.33, 0.36])
        if band is not None:
            ins.axvspan(*band, color="0.85", lw=0)
        for v in ("critical", "min", "max", "full"):
            plot_line(ins, om[zoom], u[v][zoom], v)
        for v in variants:
            if math.isfinite(pd[v]):
                ins.axvline(pd[v], color=COLORS[v], lw=0.8, ls=":")
        ins.set_xlim(float(om[zoom].min()), float(om[zoom].max()))
        ins.tick_params(labelsize=7)
        ins.grid(alpha=0.3)
        ins.set_title("subharmonic onset and peak (linear scale)", fontsize=7.5)
    ax.grid(alpha=0.3, which="both")
    for w in windows:
        wf, uf = peaks["full", w]
        ax.annotate(
            f"{names[w]}\nΩ = {wf:.2f}", (wf, uf), textcoords="offset points", xytext=(0, 8), ha="center", fontsize=8
        )
    ax.legend(fontsize=8.5, loc="lower right")
    ax.set_title(f"Fig. 11a — sweep-up FRC, bilinear stiffness, ε = {eps:g} (dotted: period doublings)", fontsize=10.5)
    return fig


def plot_fig11b(data: Fig11Data, ax=None):
    """Fig. 11b: the errors E(Ω); ``ax``: a matplotlib axes or None."""
    om, E, pd, eps = data.omega, data.E, data.pd, EPS
    fig, ax = figure_ax(ax, 8.6, 4.8)
    for v in ("critical", "min", "max"):
        plot_line(ax, om, E[v], v)
    ax.axhline(0, color="0.4", lw=0.6)
    for v in ("full", "critical", "min", "max"):
        if math.isfinite(pd[v]):
            ax.axvline(
                pd[v],
                color=COLORS[v],
                lw=0.9,
                ls=":",
                label=f"period doubling, {'full model' if v == 'full' else v + ' ROM'}: Ω = {pd[v]:.3f}",
            )
    fin = [pd[v] for v in pd if math.isfinite(pd[v])]
    if fin:  # the doublings lie within a few thousandths: an inset on them
        lo, hi = min(fin) - 0.04, max(fin) + 0.06
        zoom = (om >= lo) & (om <= hi)
        ins = ax.inset_axes([0.40, 0.58, 0.34, 0.37])  # between the critical ROM's main hump and the onset
        for v in ("critical", "min", "max"):
            plot_line(ins, om[zoom], E[v][zoom], v, marker=".", ms=4)
        for v in ("full", "critical", "min", "max"):
            if math.isfinite(pd[v]):
                ins.axvline(pd[v], color=COLORS[v], lw=1.0, ls=":")
        ins.axhline(0, color="0.4", lw=0.6)
        ins.set_xlim(lo, hi)
        ins.tick_params(labelsize=7)
        ins.grid(alpha=0.3)
        ins.set_title("period doublings (dotted) and the error peak", fontsize=7.5)
    label_panel(ax, "Ω [rad/s]", "E(Ω) = (u − ũ)/u", fontsize=8.5, loc="lower left")
    ax.set_title(f"Fig. 11b — relative error of max x1 (Eq. 60), ε = {eps:g}", fontsize=10.5)
    return fig


def _caption11a(data: Fig11Data) -> str:
    st = data.settings
    return (
        f"Sweep-up FRC (Ω = {st.stiffness_grid}, {st.periods} + {st.record} periods per frequency) of max x1 for the full "
        "model (black), the critical-manifold ROM (green) and the CPWL ROMs with min (blue) and max (orange), "
        f"parameters (59), ε = {EPS:g}; log scale; grey: the full model's period-2 response, from its period "
        "doubling (continuation) to its last period-2 sweep response; dotted verticals: period doublings found "
        "by continuation."
    )


def _caption11b(data: Fig11Data) -> str:
    return (
        "Relative error E(Ω) of Eq. (60) of the maximal x1 of the critical-manifold ROM (green) and the CPWL ROMs "
        "with min (blue) and max (orange) against the full model, on the sweep-up of Fig. 11a; dotted verticals: the "
        "period doublings of each model found by continuation, in its colour."
    )


STEP = paper_step(
    __name__,
    "Fig. 11: FRCs, errors and onset with bilinear stiffness (ε = 0.01)",
    FigureSpec(
        "fig11a",
        "Fig. 11a — FRC with bilinear stiffness",
        _caption11a,
        "Frequency-response curve of the harmonically forced 2-DOF oscillator with bilinear stiffness with the "
        "parameter setting (59): a maximum amplitude of x1.",
        plot_fig11a,
    ),
    FigureSpec(
        "fig11b",
        "Fig. 11b — errors E(Ω)",
        _caption11b,
        "Frequency-response curve … with the parameter setting (59): b errors E(Ω) of the ROMs.",
        plot_fig11b,
    ),
)
