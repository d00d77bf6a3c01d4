"""Beyond the paper: continuous reduced models of systems with several piecewise-linear elements.

The half car (a bilinear damper at each wheel, the rear road input delayed) and the Sect. 5
oscillator with a symmetric clearance instead of its one-sided spring
(:mod:`pwlreduce.models.vehicles`): FRC sweeps of the full model and of the ``auto`` (far-field
max–min lattice), ``min``, ``max`` and ``near-field`` (the a priori choice of
:func:`pwlreduce.studies.nearfield.near_field_rules`, made at each ε) ROMs at three ε, and the
peak-normalised amplitude error away from bifurcations
(:func:`pwlreduce.studies.measures.hinge_accuracy_study`).  No claim of the paper:
a table and a figure in their own section of the report.

A subsection on the full car (:func:`pwlreduce.models.vehicles.full_car`, four bilinear dampers, 16
regions) at its default ε = 0.1: the FRCs of the full model and of its ``critical``,
``discontinuous`` and ``auto`` ROMs (the order-1 continuous lattice ROM: 488 surfaces, lattice
factors evaluated from the sides, regions built as the sweep enters them), in a step of its own
(:data:`FULLCAR_STEP`).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import UnforcedCriticalWarning
from ._common import COLORS, sweep_options, write_csv
from ._step import FigureSpec, Settings, StepData, beyond_step

#: (model name, state) of the two cases
CASES = (("clearance", "x1"), ("half-car", "x1"))
VARIANTS = ("auto", "min", "max", "near-field")
#: frequencies of each case's range the near-field choice runs the ROM at (as bench_hinge)
NEAR_FIELD_FREQUENCIES = 12
#: the full car: its ROMs shown, and its outputs (heave, pitch, roll)
FULLCAR_VARIANTS = ("critical", "discontinuous", "auto")
FULLCAR_STATES = (("x1", "heave"), ("x3", "pitch"), ("x5", "roll"))
#: colour and line style of each model's FRC: the two cases, the full car
STYLES = {"full": ("k", "-"), "auto": ("C0", "--"), "min": ("C1", ":"), "max": ("C2", ":"), "near-field": ("C3", "-.")}
FULLCAR_STYLES = {
    "full": (COLORS["full"], "-"),
    "critical": (COLORS["critical"], ":"),
    "discontinuous": (COLORS["discontinuous"], "--"),
    "auto": ("tab:purple", "-."),
}


def _plan(settings: Settings) -> tuple[tuple[float, ...], dict[str, str]]:
    """ε values and the grid of each case (coarse in quick mode)."""
    if settings.mode == "quick":
        return (0.01,), {"clearance": "0.3:3.0:0.1", "half-car": "0.3:2.5:0.2"}
    return (0.005, 0.01, 0.02), {"clearance": "0.3:3.0:0.05", "half-car": "0.3:2.5:0.1"}


#: the drawn FRCs are refined around each resonance peak of the full model: step / REFINE_FACTOR
#: within ±REFINE_STEPS coarse steps of it (the peaks are curves, not polygons); the errors are
#: those of the coarse grid, unchanged
REFINE_FACTOR = 5
REFINE_STEPS = 2
#: how the captions state the refinement
_REFINED = (
    f"drawn with the step divided by {REFINE_FACTOR} within {REFINE_STEPS} steps of the full model's peak; "
    "the errors on the coarse grid"
)


def refine_windows(grid: str, peaks) -> list[tuple[float, float]]:
    """The windows [Ω* − REFINE_STEPS·step, Ω* + REFINE_STEPS·step] (clipped to the grid) of each
    peak Ω* of ``peaks`` on the coarse grid ``"START:STOP:STEP"``, overlapping ones merged."""
    lo, hi, step = (float(v) for v in grid.split(":"))
    wins = sorted((max(lo, w - REFINE_STEPS * step), min(hi, w + REFINE_STEPS * step)) for w in peaks)
    out: list[tuple[float, float]] = []
    for a, b in wins:
        if out and a <= out[-1][1]:
            out[-1] = (out[-1][0], max(out[-1][1], b))
        else:
            out.append((a, b))
    return out


def refined_frc(model, res, grid: str, peaks, opts) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(Ω, maxima, minima) of the coarse sweep ``res`` with each window of :func:`refine_windows`
    swept again on points step / :data:`REFINE_FACTOR` apart, continuing the sweep-up from ``res``'s
    state at the window's first coarse point (the branch a finer sweep-up follows)."""
    from ..frc import sweep

    step = float(grid.split(":")[2])
    om, mx, mn = res.omega, res.maxima, res.minima
    tiny = 1e-9 * step
    for a, b in refine_windows(grid, peaks):
        ia = int(np.searchsorted(res.omega, a + tiny)) - 1
        start = float(res.omega[max(ia, 0)])
        n = int(round((b - start) / step * REFINE_FACTOR))
        if ia < 0 or n < 2:
            continue
        fine = sweep(model, np.linspace(start, b, n + 1)[1:], opts, z0=res.z_end[ia], progress=False)
        keep = (om <= start + tiny) | (om > b + tiny)
        om = np.concatenate([om[keep], fine.omega])
        order = np.argsort(om, kind="stable")
        om = om[order]
        mx = np.concatenate([mx[keep], fine.maxima])[order]
        mn = np.concatenate([mn[keep], fine.minima])[order]
    return om, mx, mn


def _peak_omegas(res, states) -> list[float]:
    """Ω of the largest amplitude of each of ``states`` in a sweep result."""
    out = []
    for st in states:
        i = res.output_names.index(st)
        out.append(float(res.omega[int(np.argmax(res.maxima[:, i] - res.minima[:, i]))]))
    return sorted(set(out))


@dataclass
class SeveralData(StepData):
    """Rows of :func:`~pwlreduce.studies.measures.hinge_accuracy_study` and the FRCs at ε = 0.01.

    Attributes
    ----------
    settings : Settings
    rows : list of dict
    frcs : dict
        ``(model, variant) -> (omega, amplitude of x1)`` at ε = 0.01.
    """

    settings: Settings
    rows: list[dict]
    frcs: dict


def compute(settings: Settings) -> SeveralData:
    from ..models.vehicles import clearance, half_car
    from ..reduction.build import build_model
    from ..studies.measures import hinge_accuracy_study

    eps_values, grids = _plan(settings)
    opts = sweep_options(settings)
    from ..studies.nearfield import near_field_rules

    rows, frcs = [], {}
    for (name, state), build in zip(CASES, (clearance, half_car)):
        lo, hi = (float(v) for v in grids[name].split(":")[:2])

        def near_field(system, lo=lo, hi=hi):
            return tuple(near_field_rules(system, np.linspace(lo, hi, NEAR_FIELD_FREQUENCIES)))

        variants = VARIANTS[:-1] + ((VARIANTS[-1], near_field),)
        r, f = hinge_accuracy_study(build, name, eps_values, grids[name], variants, state=state, options=opts)
        rows += r
        system = build(0.01)
        peaks = _peak_omegas(f[(0.01, "full")], (state,))
        for v in ("full",) + VARIANTS:
            res = f[(0.01, v)]
            i = res.output_names.index(state)
            chosen = [row["rules"] for row in r if row["eps"] == 0.01 and row["variant"] == v and "rules" in row]
            spec = tuple(chosen[0].split("/")) if chosen else v
            om, mx, mn = refined_frc(build_model(system, spec), res, grids[name], peaks, opts)
            frcs[(name, v)] = (om, 0.5 * (mx[:, i] - mn[:, i]))
    return SeveralData(settings=settings, rows=rows, frcs=frcs)


def write_data(data: SeveralData, data_dir: Path) -> dict[str, list[Path]]:
    """``several.csv`` (one row per model, ε and variant) and ``several_frc.csv`` (the FRCs at ε = 0.01)."""
    rows = data.rows
    keys = ("model", "eps", "variant", "max_E", "median_E", "n_used", "n_freq", "n_surfaces", "n_regions")
    table = {k: [r[k] for r in rows] for k in keys}
    table["rules"] = [r.get("rules", r["variant"]) for r in rows]
    files = [write_csv(data_dir / "several.csv", table)]
    cols: dict = {}
    for (name, v), (om, amp) in data.frcs.items():
        cols[f"{name}_omega"] = om
        cols[f"{name}_{v}_amplitude"] = amp
    files.append(write_csv(data_dir / "several_frc.csv", cols))
    return {"several": files}


def _frc_panel(
    ax, frcs: dict, styles: dict[str, tuple[str, str]], lw: float, title: str, state: str = "the output"
) -> None:
    """One panel of FRCs: ``frcs[v] = (omega, amplitude)`` of each model ``v`` of ``styles`` (colour, line style)."""
    for v, (color, ls) in styles.items():
        om, amp = frcs[v]
        ax.plot(om, amp, color=color, ls=ls, lw=lw, label=v)
    ax.set_title(title)
    ax.set_xlabel("Ω (rad per the model's time unit)")
    ax.set_ylabel(f"amplitude of {state} (half peak-to-peak)")
    ax.legend()


def plot(data: SeveralData):
    """Top: the FRCs of each case at ε = 0.01; bottom: the largest error against ε."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(10, 7))
    for col, (name, state) in enumerate(CASES):
        frcs = {v: data.frcs[(name, v)] for v in STYLES}
        _frc_panel(axes[0, col], frcs, STYLES, 1.2, f"{name}, ε = 0.01: amplitude of {state}", state)
        ax = axes[1, col]
        rows = [r for r in data.rows if r["model"] == name]
        for v, mk in (("auto", "o-"), ("min", "s--"), ("max", "^--"), ("near-field", "D-")):
            pts = sorted((r["eps"], r["max_E"]) for r in rows if r["variant"] == v)
            ax.loglog([p[0] for p in pts], [p[1] for p in pts], mk, color=STYLES[v][0], label=v)
        e = np.array(sorted({r["eps"] for r in rows}))
        ax.loglog(e, e, "k:", lw=0.8, label="ε")
        ax.set_xlabel("ε")
        ax.set_ylabel("max E(Ω) away from bifurcations")
        ax.legend()
    fig.suptitle("Beyond the paper — several piecewise-linear elements")
    fig.tight_layout()
    return fig


def _caption(data: SeveralData) -> str:
    eps_values, grids = _plan(data.settings)
    parts = []
    for name, _ in CASES:
        for v in VARIANTS:
            errs = [r["max_E"] / r["eps"] for r in data.rows if r["model"] == name and r["variant"] == v]
            parts.append(f"{name} {v}: " + ", ".join(f"{e:.2f}" for e in errs))
    return (
        "Top: the amplitude (max − min)/2 of x1 of the full model and of the auto (far-field max–min lattice), "
        "min, max and near-field (the a priori choice along the ROM's orbits, docs/lattice.md Sect. 9) ROMs at "
        "ε = 0.01 (sweep-up, "
        f"{data.settings.periods} + {data.settings.record} periods; clearance on Ω = {grids['clearance']}, half car "
        f"on Ω = {grids['half-car']}, {_REFINED}). Bottom: the largest peak-normalised error |u − ũ| / max u on the "
        "frequencies where every FRC is 1-periodic and away from jumps, against ε = "
        + ", ".join(f"{e:g}" for e in eps_values)
        + ". In units of ε: "
        + "; ".join(parts)
        + "."
    )


# -- the full car ---------------------------------------------------------------------------------
def _fullcar_grid(settings: Settings) -> str:
    return "0.3:3.0:0.15" if settings.mode == "quick" else "0.3:3.0:0.05"


@dataclass
class FullCarData(StepData):
    """The full car's FRCs at its default ε and the errors of its ROMs.

    Attributes
    ----------
    settings : Settings
    eps : float
    frcs : dict
        ``(model, state) -> (omega, amplitude)``, model ``"full"`` or a ROM variant.
    errors : dict
        ``(variant, state) -> (max E away from bifurcations, max E over every Ω, n_used, n_freq)``.
    """

    settings: Settings
    eps: float
    frcs: dict
    errors: dict


def compute_fullcar(settings: Settings) -> FullCarData:
    from ..frc import sweep
    from ..models.vehicles import VEHICLE_EPS, full_car
    from ..reduction.build import build_model
    from ..studies.measures import amplitude, peak_errors

    system = full_car(VEHICLE_EPS)
    opts = sweep_options(settings)
    grid = _fullcar_grid(settings)
    with warnings.catch_warnings():  # the critical ROM is unforced at ε = 0: the section says so
        warnings.simplefilter("ignore", UnforcedCriticalWarning)
        models = {v: build_model(system, v) for v in ("full",) + FULLCAR_VARIANTS}
    res = {v: sweep(models[v], grid, opts, progress=False) for v in models}
    frcs, errors = {}, {}
    peaks = _peak_omegas(res["full"], [st for st, _ in FULLCAR_STATES])
    drawn = {v: refined_frc(models[v], r, grid, peaks, opts) for v, r in res.items()}
    for st, _ in FULLCAR_STATES:
        amps = {v: amplitude(r, st) for v, r in res.items()}
        i = res["full"].output_names.index(st)
        frcs.update({(v, st): (om, 0.5 * (mx[:, i] - mn[:, i])) for v, (om, mx, mn) in drawn.items()})
        E, ok = peak_errors(
            amps["full"], [amps[v] for v in FULLCAR_VARIANTS], res["full"].period,
            [res[v].period for v in FULLCAR_VARIANTS],
        )  # fmt: skip
        for k, v in enumerate(FULLCAR_VARIANTS):
            used = float(np.max(E[k][ok])) if ok.any() else float("nan")
            errors[(v, st)] = (used, float(np.max(E[k])), int(ok.sum()), int(len(ok)))
    return FullCarData(settings=settings, eps=VEHICLE_EPS, frcs=frcs, errors=errors)


def write_fullcar(data: FullCarData, data_dir: Path) -> dict[str, list[Path]]:
    """``several_fullcar.csv``: the FRCs (amplitudes of x1, x3, x5) of the full car and its ROMs."""
    cols: dict = {"omega": data.frcs[("full", "x1")][0]}
    for (v, st), (_, amp) in data.frcs.items():
        cols[f"{v}_{st}_amplitude"] = amp
    return {"several_fullcar": [write_csv(data_dir / "several_fullcar.csv", cols)]}


def plot_fullcar(data: FullCarData):
    """The FRCs of the full car and its ROMs, one panel per output."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(FULLCAR_STATES), figsize=(13, 3.8))
    for ax, (st, label) in zip(axes, FULLCAR_STATES):
        frcs = {v: data.frcs[(v, st)] for v in FULLCAR_STYLES}
        _frc_panel(ax, frcs, FULLCAR_STYLES, 1.3, f"full car, ε = {data.eps:g}: amplitude of {st} ({label})", st)
    fig.tight_layout()
    return fig


def _fullcar_caption(data: FullCarData) -> str:
    e = data.errors
    disc = ", ".join(f"{st} {e[('discontinuous', st)][0]:.3f}" for st, _ in FULLCAR_STATES)
    auto = ", ".join(f"{st} {e[('auto', st)][0]:.3f}" for st, _ in FULLCAR_STATES)
    crit = ", ".join(f"{st} {e[('critical', st)][1]:.2f}" for st, _ in FULLCAR_STATES)
    n_used, n_freq = e[("discontinuous", "x1")][2:]
    return (
        f"The amplitudes (max − min)/2 of heave x1, pitch x3 and roll x5 of the full car (four bilinear dampers, "
        f"16 regions) at ε = {data.eps:g}, sweep-up on Ω = {_fullcar_grid(data.settings)} ({_REFINED}), {data.settings.periods} + "
        f"{data.settings.record} periods: the full model, the discontinuous ROM (order 1, Filippov), the critical "
        "ROM (order 0, the exact critical manifold as a max–min lattice) and the order-1 continuous ROM auto (a "
        "max–min lattice of up to 16 pieces per fast variable: the body couples the four dampers at O(ε); 488 "
        "surfaces, its regions built as the sweep enters them). Largest peak-normalised error |u − ũ| / max u away "
        f"from bifurcations ({n_used} of {n_freq} frequencies), discontinuous ROM: {disc}; auto ROM: {auto}. "
        "The critical ROM has no response at all (error over every Ω: "
        f"{crit}): the road moves the wheels by ε r(t), so at ε = 0 nothing forces the body. "
        f"{FULLCAR_SPEED}"
    )


#: what bench/bench_fullcar.py measured of the continuous ROMs' cost (bench/results/fullcar.md)
FULLCAR_SPEED = (
    "The continuous auto ROM is as accurate as the discontinuous one in the heave amplitude, more accurate in "
    "its mean, and the slowest of the full car's ROMs: `bench/bench_fullcar.py` (ε = 0.025, 0.05, 0.1, "
    "Ω = 0.3:3.0:0.01) measures the auto ROM within 0.31–0.45 ε in the heave amplitude (slope 1.27 in ε; the "
    "discontinuous ROM 0.35–0.43 ε, slope 0.96) and its mean offset within 1 % of the peak (the discontinuous "
    "ROM's 6.5 %), at 0.01× the full model's speed over the sweep (min and max: 0.03–0.05×)."
)


FULLCAR_STEP = beyond_step(
    "several_fullcar",
    "beyond the paper: the full car (four bilinear dampers)",
    compute_fullcar,
    write_fullcar,
    FigureSpec(
        "several_fullcar",
        "Beyond the paper — the full car",
        _fullcar_caption,
        "(not in the paper: it has one element)",
        plot_fullcar,
    ),
)


STEP = beyond_step(
    "several",
    "beyond the paper: several piecewise-linear elements",
    compute,
    write_data,
    FigureSpec(
        "several",
        "Beyond the paper — several piecewise-linear elements",
        _caption,
        "(not in the paper: it has one element)",
        plot,
    ),
)
