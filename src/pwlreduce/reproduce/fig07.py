"""Fig. 7 — frequency-response curves with bilinear damping (ε = 0.1).

Sweep-ups of the full model and the min and max CPWL ROMs (Fig. 7a: max |x1|, Fig. 7b: max |x2|),
the convergence LMI and, in full mode, a continuation of the full model looking for bifurcations.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ._common import (
    abs_max,
    figure_ax,
    label_panel,
    local_maxima,
    peak_change,
    plot_line,
    quiet_continuation,
    sweep_models,
    window_peak,
    write_csv,
)
from ._step import Claim, Claims, FigureSpec, Settings, StepData, fmt_g, of_order_eps, paper_step, verdict_count

EPS = 0.1
VARIANTS = ("full", "min", "max")


@dataclass
class Fig07Data(StepData):
    """The sweeps of Fig. 7 and the checks of its convergence claim.

    Attributes
    ----------
    settings : Settings
    sweeps : dict variant → SweepResult
        Sweep-ups on ``settings.damping_grid``.
    omega : ndarray, shape (n,)
        The frequency grid.
    amp : dict (variant, state) → ndarray, shape (n,)
        max |state| over the recorded window, state ``"x1"`` or ``"x2"``.
    peaks : dict (variant, state) → (Ω, amplitude)
        The largest value of each FRC.
    lmi : ConvergenceResult
        The convergence LMI of the full model at ε = 0.1.
    specials : list of SpecialPoint
        Folds, period doublings, Neimark–Sacker and branch points of the continuation (full mode).
    continuation_stable : bool or None
        Every continued orbit stable (None in quick mode: no continuation).
    """

    settings: Settings
    sweeps: dict[str, Any]
    omega: np.ndarray
    amp: dict[tuple[str, str], np.ndarray]
    peaks: dict[tuple[str, str], tuple[float, float]]
    lmi: Any
    specials: list
    continuation_stable: bool | None


def compute(settings: Settings) -> Fig07Data:
    from ..models.paper import bilinear_damping
    from ..reduction.build import build_model
    from ..reduction.convergence import check_convergence

    st = settings
    sysm = bilinear_damping(EPS)
    notes: list[str] = []
    sweeps, _ = sweep_models(st, notes, sysm, VARIANTS, st.damping_grid, "Fig. 7")
    om = sweeps["full"].omega
    amp = {(v, s): abs_max(sweeps[v], s) for v in sweeps for s in ("x1", "x2")}
    peaks = {(v, s): window_peak(om, amp[v, s], -np.inf, np.inf) for v in sweeps for s in ("x1", "x2")}
    lmi = check_convergence(sysm)
    specials: list = []
    stable = None
    if st.damping_continuation:
        cres = quiet_continuation(build_model(sysm, "full"), (float(om.min()), float(om.max())))
        specials = [s_ for s_ in cres.special_points if s_.kind in ("fold", "pd", "ns", "bp")]
        stable = bool(cres.stable.all())
    return Fig07Data(
        settings=st,
        sweeps=sweeps,
        omega=om,
        amp=amp,
        peaks=peaks,
        lmi=lmi,
        specials=specials,
        continuation_stable=stable,
        notes=notes,
    )


def claims(data: Fig07Data) -> list[Claim]:
    """fig07-accuracy, fig07-peaks, fig07-no-nonlinear-resonance."""
    st, eps, sweeps, om, amp, peaks = data.settings, EPS, data.sweeps, data.omega, data.amp, data.peaks
    out = Claims()

    # accuracy over the whole FRC
    rel = {
        (v, s): float(np.max(np.abs(amp[v, s] - amp["full", s]) / amp["full", s]))
        for v in ("min", "max")
        for s in ("x1", "x2")
    }
    worst = max(rel.values())
    out.add(
        id="fig07-accuracy",
        measured="largest relative error of max |x1| and max |x2| over the grid: "
        + ", ".join(f"{v} {s}: {fmt_g(rel[v, s], 3)}" for (v, s) in rel),
        how=f"sweep-up on Ω = {st.damping_grid} ({st.periods} + {st.record} periods per frequency, exact period map)",
        **of_order_eps(worst, eps),
    )

    perr = {(v, s): peak_change(peaks, v, s)[1] for v in ("min", "max") for s in ("x1", "x2")}
    better = sum(abs(perr["max", s]) < abs(perr["min", s]) for s in ("x1", "x2"))
    out.add(
        id="fig07-peaks",
        measured="peak of max |x1| / max |x2| over Ω: "
        + "; ".join(
            f"{s}: full {fmt_g(peaks['full', s][1])} at Ω = {fmt_g(peaks['full', s][0], 3)}, min {fmt_g(peaks['min', s][1])} "
            f"({100 * perr['min', s]:+.2f} %), max {fmt_g(peaks['max', s][1])} ({100 * perr['max', s]:+.2f} %)"
            for s in ("x1", "x2")
        ),
        verdict=verdict_count(better, 2),
        value=float(better),
    )

    lmi, specials = data.lmi, data.specials
    n_p1 = {v: int(np.sum(sweeps[v].period == 1)) for v in sweeps}
    n_locmax = local_maxima(amp["full", "x1"])
    if data.continuation_stable is not None:
        cont_txt = f"continuation over [{fmt_g(om.min(), 3)}, {fmt_g(om.max(), 3)}]: {len(specials)} fold/period-doubling/Neimark–Sacker/branch points, all orbits stable: {data.continuation_stable}"
        cont_ok = int(not specials and data.continuation_stable)
    else:
        cont_txt = "continuation: skipped in quick mode"
        cont_ok = 1
    checks = [lmi.feasible, all(n == len(om) for n in n_p1.values()), n_locmax == 1, bool(cont_ok)]
    out.add(
        id="fig07-no-nonlinear-resonance",
        measured=f"LMI at ε = 0.1: {lmi.status} (certified rate {fmt_g(lmi.margin, 3)} 1/time); period-1 responses on "
        + ", ".join(f"{v} {n_p1[v]}/{len(om)}" for v in n_p1)
        + f" grid frequencies; local maxima of the full "
        f"model's max |x1|(Ω): {n_locmax}; {cont_txt}",
        verdict=verdict_count(sum(map(bool, checks)), len(checks)),
        value=float(lmi.margin),
    )
    return out


def write_data(data: Fig07Data, data_dir: Path) -> dict[str, list[Path]]:
    """``frc_damping_{full,min,max}.csv`` (the raw sweeps), ``fig07a.csv`` and ``fig07b.csv``."""
    from ..frc import write_frc

    sweeps, om, amp = data.sweeps, data.omega, data.amp
    for v in sweeps:
        write_frc(sweeps[v], data_dir / f"frc_damping_{v}.csv")
    files = {}
    for key, s in (("fig07a", "x1"), ("fig07b", "x2")):
        cols = {"omega": om}
        for v in sweeps:
            cols[f"{v}_max_abs_{s}"] = amp[v, s]
            cols[f"{v}_period"] = sweeps[v].period
        files[key] = [write_csv(data_dir / f"{key}.csv", cols)] + [data_dir / f"frc_damping_{v}.csv" for v in sweeps]
    return files


_WHAT = {"x1": "car displacement", "x2": "car velocity"}


def plot(data: Fig07Data, state: str = "x1", ax=None):
    """Fig. 7a (``state="x1"``) or 7b (``"x2"``) with an inset on the peak; ``ax``: a matplotlib axes or None."""
    om, amp, s = data.omega, data.amp, state
    key = "fig07a" if s == "x1" else "fig07b"
    fig, ax = figure_ax(ax, 7.6, 5.0)
    for v in VARIANTS:
        plot_line(ax, om, amp[v, s], v)
    label_panel(ax, "Ω [rad/s]", f"max |{s}|", fontsize=9, loc="upper left")
    # zoom on the peak
    wf, uf = data.peaks["full", s]
    ins = ax.inset_axes([0.68, 0.47, 0.30, 0.36])
    sel = np.abs(om - wf) <= 0.08
    for v in VARIANTS:
        plot_line(ins, om[sel], amp[v, s][sel], v)
    from matplotlib.ticker import MaxNLocator

    # few ticks and none in the lowest fifth of the y range: the axes' labels do not collide at the corner
    ins.xaxis.set_major_locator(MaxNLocator(4))
    lo, hi = ins.get_ylim()
    ins.set_yticks([t for t in MaxNLocator(4).tick_values(lo, hi) if lo + 0.2 * (hi - lo) <= t <= hi])
    ins.set_ylim(lo, hi)
    ins.tick_params(labelsize=7)
    ins.grid(alpha=0.3)
    ins.set_title("peak", fontsize=8)
    ax.set_title(f"Fig. 7{key[-1]} — maximal {_WHAT[s]}, bilinear damping, ε = {EPS:g}", fontsize=11)
    return fig


def _caption(s: str):
    def caption(data: Fig07Data) -> str:
        st = data.settings
        return (
            f"Sweep-up FRC (Ω = {st.damping_grid}, {st.periods} + {st.record} periods per frequency) of max |{s}| "
            f"for the full model (black), the CPWL ROMs with min (blue) and max (orange), parameters (42), ε = {EPS:g}; "
            "inset: the peak."
        )

    return caption


def _spec(key: str, s: str) -> FigureSpec:
    return FigureSpec(
        key,
        f"Fig. 7{key[-1]} — FRC of the maximal {_WHAT[s]}",
        _caption(s),
        f"Frequency-response curves of the quarter car model with bilinear damping for ε = 0.1. "
        f"{'a Maximal car displacement' if s == 'x1' else 'b Maximal car velocity'}.",
        lambda data: plot(data, s),
    )


STEP = paper_step(
    __name__,
    "Fig. 7: FRCs with bilinear damping (ε = 0.1)",
    _spec("fig07a", "x1"),
    _spec("fig07b", "x2"),
)
