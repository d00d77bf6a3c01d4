"""Beyond the paper: a stability chart — the period-doubling curve of Sect. 5's oscillator in (Ω, k⁻).

The period doubling of the bilinear-stiffness oscillator at Ω ≈ 2.1255 (k⁻ = 2, ε = 0.01, the
subharmonic onset of Fig. 11) continued in k⁻ (:func:`pwlreduce.charts.chart`) for the full model
and the ROMs of Fig. 11 (``critical``, ``min``, ``max``, and ``discontinuous``, whose jump surfaces
have no forward sensitivity: its ∂F/∂p is a difference of its exact period maps), and the distance
of each ROM's curve from the full model's along k⁻.  No claim of the paper: a figure in its own section of the report.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ._common import COLORS, figure_axes, label_panel, write_csv
from ._step import FigureSpec, Settings, StepData, beyond_step

#: the model, its period-doubling point, the parameter and ε (Fig. 11's)
MODEL, POINT, PARAM, EPS = "bilinear-stiffness", ("pd", 2.1255), "k_minus", 0.01
#: the models charted: the full model first (the ROMs are compared with it)
VARIANTS = ("full", "critical", "min", "max", "discontinuous")
_STYLE = {"full": "-", "critical": ":", "min": "--", "max": "-.", "discontinuous": (0, (1, 1))}


def _plan(settings: Settings) -> tuple[tuple[float, float], float]:
    """The span of k⁻ and the largest step along the curve (shorter and coarser in quick mode)."""
    if settings.mode == "quick":
        return (1.8, 2.4), 0.2
    return (1.5, 3.0), 0.1


@dataclass
class ChartData(StepData):
    """The charts of :data:`VARIANTS` and the settings.

    Attributes
    ----------
    settings : Settings
    span : (float, float)
        The range of k⁻.
    charts : dict
        Variant → :class:`pwlreduce.charts.Chart`.
    seconds : dict
        Variant → seconds its chart took.
    """

    settings: Settings
    span: tuple[float, float]
    charts: dict
    seconds: dict


def compute(settings: Settings) -> ChartData:
    import time

    from ..charts import ChartOptions, chart

    span, ds_max = _plan(settings)
    opt = ChartOptions(ds=min(0.05, ds_max), ds_max=ds_max)
    charts, seconds = {}, {}
    for v in VARIANTS:
        t0 = time.perf_counter()
        charts[v] = chart(MODEL, POINT, PARAM, span, variant=v, eps=EPS, options=opt)
        seconds[v] = time.perf_counter() - t0
    return ChartData(settings=settings, span=span, charts=charts, seconds=seconds)


def deviation(data: ChartData, variant: str) -> tuple[np.ndarray, np.ndarray]:
    """(k⁻, Ω_ROM − Ω_full) at the ROM's curve points, the full model's Ω interpolated linearly in
    k⁻ between its points (both curves are graphs over k⁻ here)."""
    f, r = data.charts["full"], data.charts[variant]
    order = np.argsort(f.value)
    return r.value, r.omega - np.interp(r.value, f.value[order], f.omega[order])


def write_data(data: ChartData, data_dir: Path) -> dict[str, list[Path]]:
    """``chart.csv``: the curves' points, with the columns of ``pwlreduce chart`` (curve = the variant)."""
    rows = [r for c in data.charts.values() for r in c.rows()]
    cols = {k: [r[k] for r in rows] for k in ("curve", "kind", PARAM, "omega", "stable_side")}
    return {"chart": [write_csv(data_dir / "chart.csv", cols)]}


def plot(data: ChartData, axes=None):
    """Left: the period-doubling curves in the (Ω, k⁻) plane; right: each ROM's Ω minus the full
    model's along k⁻.  ``axes``: 2 matplotlib axes, or None for a new figure."""
    fig, axes = figure_axes(axes, 10.0, 4.2, 1, 2)
    ax, dx = axes[0, 0], axes[0, 1]
    for v, c in data.charts.items():
        lw = 2.5 if v == "full" else 1.3
        ax.plot(c.omega, c.value, linestyle=_STYLE[v], color=COLORS[v], lw=lw, label=v)
        if v != "full":
            k, d = deviation(data, v)
            dx.plot(k, d, linestyle=_STYLE[v], color=COLORS[v], lw=1.3, label=v)
    f = data.charts["full"]
    ax.plot([f.omega[f.start]], [f.value[f.start]], "o", color="k", mfc="none", ms=7, label="start (Fig. 11's onset)")
    label_panel(ax, r"$\Omega$", r"$k^-$", "period doubling of the period-1 orbit (stable at smaller Ω)", fontsize=8.5)
    dx.axhline(0.0, color="k", lw=0.8)
    dx.axhline(EPS, color="0.5", lw=0.8, ls=":")
    dx.axhline(-EPS, color="0.5", lw=0.8, ls=":", label=r"$\pm\varepsilon$")
    label_panel(
        dx,
        r"$k^-$",
        r"$\Omega_{\mathrm{ROM}} - \Omega_{\mathrm{full}}$",
        "the ROMs' curves against the full model's",
        fontsize=8.5,
        loc="center right",
    )
    fig.suptitle(f"Beyond the paper — stability chart of Sect. 5's oscillator in (Ω, k⁻), ε = {EPS:g}", fontsize=11)
    return fig


def _caption(data: ChartData) -> str:
    lo, hi = data.span
    f = data.charts["full"]
    ends = {sp.kind for c in data.charts.values() for sp in c.special_points}
    met = "no codim-2 point on the way" if ends == {"span-end"} else f"ends: {', '.join(sorted(ends))}"
    devs = ", ".join(f"{v} {np.abs(deviation(data, v)[1]).max():.2g}" for v in VARIANTS[1:])
    secs = ", ".join(f"{v} {data.seconds[v]:.1f} s" for v in VARIANTS)
    return (
        f"The period doubling of the period-1 orbit at Ω = {f.omega[f.start]:.6f} (k⁻ = 2, the subharmonic onset "
        f"of Fig. 11) continued in k⁻ = {lo:g} … {hi:g} by pwlreduce.charts (minimally augmented system of the "
        f"exact period map, {len(f)} points of the full model's curve; {met}), for the full "
        f"model and the ROMs of Fig. 11 (the discontinuous ROM's ∂F/∂p by differences of its exact period maps: "
        f"it has jump surfaces).  max |Ω_ROM − Ω_full| along k⁻: {devs} (ε = {EPS:g}).  Time: {secs}."
    )


STEP = beyond_step(
    "chart",
    "beyond the paper: a stability chart",
    compute,
    write_data,
    FigureSpec(
        "chart",
        "Beyond the paper — a stability chart: the period-doubling curve in (Ω, k⁻)",
        _caption,
        "(not in the paper: it shows one-parameter FRCs at k⁻ = 2)",
        plot,
    ),
)
