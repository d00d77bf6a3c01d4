"""Beyond the paper: exact parameter sensitivities and a damper design on the quarter car (Sect. 4).

The FRC's peak of the body displacement x1 over the resonance band and its exact derivatives in
the damper's coefficients c⁻, c⁺ (:func:`pwlreduce.sensitivity.frc_peak_sensitivity`: the envelope
theorem on the orbit's extremum, the forward sensitivity system through the engine) for the full
model and the ``auto`` ROM, each checked against a Richardson-extrapolated central difference of
the peak recomputed at c ± h, c ± h/2; and the damper design of docs/damper-design.md
(:func:`pwlreduce.sensitivity.optimize`: ``peak:y1`` over a wide band, gradient-based on the ROM,
verified on the full model) with its objective landscape.  No claim of the paper: a figure in its
own section of the report.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from ._common import COLORS, figure_axes, label_panel, write_csv
from ._step import FigureSpec, Settings, StepData, beyond_step

if TYPE_CHECKING:
    from ..sensitivity import PeakSensitivity
    from ..sensitivity.design import DesignResult

#: the model, the band of the peak and its output, the parameters
MODEL, BAND, OUTPUT, PARAMS = "bilinear-damping", (0.5, 1.5), "x1", ("c_minus", "c_plus")
#: the models whose peak sensitivities are taken
VARIANTS = ("full", "auto")
#: the design: objective, bounds (docs/damper-design.md)
OBJECTIVE, BOUNDS = "peak:y1", {"c_minus": (0.05, 2.0), "c_plus": (0.05, 2.0)}
#: relative step h/|p| of the Richardson check
CHECK_STEP = 1e-3
#: the step of c⁻ whose first-order prediction of the peak the figure compares with the recomputed peak
MOVE = 0.1


def _plan(settings: Settings) -> tuple[int, int, str, int]:
    """(peak grid points of the figure's FRCs, grid points bracketing the recomputed peaks of the
    Richardson check, the design's Ω grid, landscape points per axis); coarser in quick mode, which
    has no design.  The grids only bracket the peaks (brentq on ∂g/∂Ω = 0 refines each), and the
    landscape is a coarse picture behind the optimiser's path."""
    if settings.mode == "quick":
        return 11, 9, "", 0  # (no design: it alone would take a third of the quick run)
    return 41, 21, "0.3:3:0.02", 5


@dataclass
class SensitivityData(StepData):
    """The peak sensitivities, their checks, the design and its landscape.

    Attributes
    ----------
    settings : Settings
    peaks : dict
        Variant → :class:`pwlreduce.sensitivity.PeakSensitivity` at the model's c⁻, c⁺.
    checks : dict
        Variant → {param: Richardson difference of the recomputed peak value} (quick mode: the
        full model only).
    moved : PeakSensitivity
        The full model's peak recomputed at c⁻ + :data:`MOVE`.
    design : DesignResult or None
        None in quick mode.
    landscape : dict or None
        :func:`pwlreduce.sensitivity.design.landscape` of the design's ROM.
    seconds : dict
        ``peaks`` (sensitivities with their checks), ``design``, ``landscape``.
    """

    settings: Settings
    peaks: dict
    checks: dict
    moved: PeakSensitivity
    design: DesignResult | None
    landscape: dict | None
    seconds: dict


def _peak_value(variant: str, n_grid: int, values: dict) -> float:
    from ..sensitivity import frc_peak_sensitivity

    got = frc_peak_sensitivity(MODEL, BAND, [], OUTPUT, variant, values=values, n_grid=n_grid)
    return float(got.values[f"{OUTPUT}_peak"])


def _richardson(variant: str, n_grid: int, p0: dict, name: str) -> float:
    """(4 D(h/2) − D(h)) / 3 with D(h) the central difference of the recomputed peak value."""
    from .._util import richardson as extrapolate

    h = CHECK_STEP * abs(p0[name])

    def central(step: float) -> float:
        up = _peak_value(variant, n_grid, {**p0, name: p0[name] + step})
        down = _peak_value(variant, n_grid, {**p0, name: p0[name] - step})
        return (up - down) / (2.0 * step)

    return float(extrapolate([central(h), central(h / 2.0)]))


def compute(settings: Settings) -> SensitivityData:
    from ..sensitivity import frc_peak_sensitivity, optimize
    from ..sensitivity.design import landscape

    n_grid, check_grid, grid, n_land = _plan(settings)
    t0 = time.perf_counter()
    peaks, checks = {}, {}
    for v in VARIANTS:
        pk = frc_peak_sensitivity(MODEL, BAND, list(PARAMS), OUTPUT, v, n_grid=n_grid)
        peaks[v] = pk
        p0 = {k: float(pk.parameter_values[k]) for k in PARAMS}
        # (quick mode: the full model's check only; each check rebuilds the model 8 times)
        if v == "full" or settings.mode != "quick":
            checks[v] = {name: _richardson(v, check_grid, p0, name) for name in PARAMS}
    c0 = float(peaks["full"].parameter_values["c_minus"])
    moved = frc_peak_sensitivity(MODEL, BAND, [], OUTPUT, "full", values={"c_minus": c0 + MOVE}, n_grid=n_grid)
    t1 = time.perf_counter()
    design = optimize(MODEL, BOUNDS, OBJECTIVE, grid, variant="auto") if grid else None
    t2 = time.perf_counter()
    land = landscape(MODEL, design, n_land) if design is not None else None
    t3 = time.perf_counter()
    return SensitivityData(
        settings=settings,
        peaks=peaks,
        checks=checks,
        moved=moved,
        design=design,
        landscape=land,
        seconds={"peaks": t1 - t0, "design": t2 - t1, "landscape": t3 - t2},
    )


def check_error(data: SensitivityData, variant: str, name: str) -> float:
    """|exact − Richardson| / |Richardson| of d(peak)/d(name)."""
    exact = data.peaks[variant].derivatives[name][f"{OUTPUT}_peak"]
    ref = data.checks[variant][name]
    return abs(exact - ref) / abs(ref)


def write_data(data: SensitivityData, data_dir: Path) -> dict[str, list[Path]]:
    """``sensitivity.csv``: per variant the peak, its Ω* and their exact derivatives with the
    Richardson check of the peak's; ``design_path.csv``: the optimiser's iterates."""
    cols: dict[str, list] = {"variant": [], "quantity": [], "value": []}
    for name in PARAMS:
        cols[f"d_{name}"] = []
        cols[f"richardson_d_{name}"] = []
    for v, pk in data.peaks.items():
        for q in (f"{OUTPUT}_peak", f"{OUTPUT}_peak_omega"):
            cols["variant"].append(v)
            cols["quantity"].append(q)
            cols["value"].append(pk.values[q])
            for name in PARAMS:
                cols[f"d_{name}"].append(pk.derivatives[name][q])
                ref = data.checks.get(v, {}).get(name) if q.endswith("_peak") else None
                cols[f"richardson_d_{name}"].append("" if ref is None else ref)
    files = [write_csv(data_dir / "sensitivity.csv", cols)]
    if data.design is not None:
        pcols = {k: [row[k] for row in data.design.path] for k in (*BOUNDS, "objective")}
        files.append(write_csv(data_dir / "design_path.csv", pcols))
    return {"sensitivity": files}


def plot(data: SensitivityData, axes=None):
    """Left: the FRC of max x1 over the orbit in the band for both models, and the full model's at
    c⁻ + :data:`MOVE` with its recomputed peak against the first-order prediction; right: the
    design's objective landscape on the ROM with the optimiser's path.  ``axes``: 2 matplotlib
    axes, or None for a new figure."""
    from ..sensitivity.design import plot_landscape

    fig, axes = figure_axes(axes, 11.0, 4.4, 1, 2)
    ax, lx = axes[0, 0], axes[0, 1]
    for v, pk in data.peaks.items():
        color = COLORS.get(v, "tab:purple")
        ax.plot(pk.grid, pk.curve, "-" if v == "full" else "--", color=color, lw=1.8 if v == "full" else 1.3,
                label=f"{v}, c⁻ = {pk.parameter_values['c_minus']:g}")  # fmt: skip
        ax.plot([pk.values[f"{OUTPUT}_peak_omega"]], [pk.values[f"{OUTPUT}_peak"]], "o", color=color)
    full, mv = data.peaks["full"], data.moved
    P, W = full.values[f"{OUTPUT}_peak"], full.values[f"{OUTPUT}_peak_omega"]
    dP = full.derivatives["c_minus"][f"{OUTPUT}_peak"]
    dW = full.derivatives["c_minus"][f"{OUTPUT}_peak_omega"]
    c1 = full.parameter_values["c_minus"] + MOVE
    ax.plot(mv.grid, mv.curve, "-", color="0.55", lw=1.3, label=f"full, c⁻ = {c1:g}")
    ax.plot([mv.values[f"{OUTPUT}_peak_omega"]], [mv.values[f"{OUTPUT}_peak"]], "s", color="0.3", mfc="none", ms=8,
            label="its peak, recomputed")  # fmt: skip
    ax.plot([W + MOVE * dW], [P + MOVE * dP], "+", color="tab:red", ms=13, mew=2,
            label="first-order prediction from the exact derivatives")  # fmt: skip
    label_panel(
        ax,
        r"$\Omega$",
        f"max of {OUTPUT} over the orbit",
        "quarter car: the resonance peak and its exact derivative in c⁻",
        fontsize=8.5,
    )
    if data.design is not None and data.landscape is not None:
        plot_landscape(data.design, data.landscape, ax=lx)
    else:
        lx.text(0.5, 0.5, "the damper design: full mode only", ha="center", va="center", transform=lx.transAxes)
        lx.set_axis_off()
    fig.suptitle("Beyond the paper — exact sensitivities and damper design on the quarter car (Sect. 4)", fontsize=11)
    return fig


def _caption(data: SensitivityData) -> str:
    d = data.design
    parts: list[str] = []
    for v, pk in data.peaks.items():
        P, W = pk.values[f"{OUTPUT}_peak"], pk.values[f"{OUTPUT}_peak_omega"]
        ders = ", ".join(f"dP/d{n} = {pk.derivatives[n][f'{OUTPUT}_peak']:.6g}" for n in PARAMS)
        check = ""
        if v in data.checks:
            check = f" (against Richardson differences: {max(check_error(data, v, n) for n in PARAMS):.1e})"
        parts.append(f"{v}: peak P = {P:.6f} at Ω* = {W:.6f}, {ders}{check}")
    text = (
        f"The peak of {OUTPUT} over Ω ∈ [{BAND[0]:g}, {BAND[1]:g}] and its exact derivatives "
        f"(pwlreduce.sensitivity.frc_peak_sensitivity): " + "; ".join(parts) + ".  "
    )
    if d is not None and data.landscape is not None:
        opt = ", ".join(f"{k} = {val:.4f}" for k, val in d.optimum.items())
        text += (
            f"The damper design {OBJECTIVE} over Ω = {d.omega[0]:g} … {d.omega[-1]:g} with c⁻, c⁺ ∈ [0.05, 2] "
            f"(pwlreduce.sensitivity.optimize, on the auto ROM): optimum {opt}, objective {d.objective_rom:.6f} on "
            f"the ROM and {d.objective_full:.6f} on the full model there, {d.evaluations} model evaluations, "
            f"{data.seconds['design']:.1f} s (landscape: {data.landscape['evaluations']} more).  "
        )
    else:
        text += "The damper design runs in the full mode only.  "
    full = data.peaks["full"]
    predicted = full.values[OUTPUT + "_peak"] + MOVE * full.derivatives["c_minus"][OUTPUT + "_peak"]
    return text + (
        f"Time: sensitivities with their checks {data.seconds['peaks']:.1f} s.  At c⁻ + {MOVE:g} the full model's "
        f"peak is {data.moved.values[OUTPUT + '_peak']:.6f}; the first-order prediction {predicted:.6f}."
    )


STEP = beyond_step(
    "sensitivity",
    "beyond the paper: sensitivities and damper design",
    compute,
    write_data,
    FigureSpec(
        "sensitivity",
        "Beyond the paper — exact sensitivities of the resonance peak and a damper design",
        _caption,
        "(not in the paper)",
        plot,
    ),
)
