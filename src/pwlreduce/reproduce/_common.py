"""Shared computations and plot helpers of the reproduction's steps: CSV, sweeps, peaks, figures.

Every figure module (:mod:`.fig02`, …) imports from here and from :mod:`._step` (the settings,
claims, verdict rules and steps); nothing here imports a figure module.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .._util import atomic_write
from ._step import Settings

if TYPE_CHECKING:  # pragma: no cover
    from ..runtime.form import PWAModel


#: the paper's line colours: full black, min blue, max orange, discontinuous yellow, critical green
COLORS = {
    "full": "black",
    "min": "tab:blue",
    "max": "tab:orange",
    "discontinuous": "#e6b800",
    "critical": "tab:green",
    "excitation": "tab:gray",
}
_STYLES = {"full": "-", "min": "--", "max": "-.", "discontinuous": "-", "critical": ":"}
_WIDTHS = {"full": 2.0, "min": 1.5, "max": 1.5, "discontinuous": 1.5, "critical": 1.5}
_LABELS = {
    "full": "full model",
    "min": "CPWL ROM (min)",
    "max": "CPWL ROM (max)",
    "discontinuous": "discontinuous ROM",
    "critical": "critical-manifold ROM",
}

#: Ω of Figs. 2, 5, 6, 8, 9 and Fig. 12
OMEGA_DAMPING = 0.94
OMEGA_SUBHARMONIC = 2.31

#: the states of the 2-DOF models of the paper (both have two slow and two fast states)
STATE_NAMES = ("x1", "x2", "y1", "y2")


# ------------------------------------------------------------------------------------------------
# small helpers
# ------------------------------------------------------------------------------------------------
def write_csv(path: Path, columns: dict[str, Any]) -> Path:
    """Columns of equal or shorter length (padded with empty fields) as CSV with a header."""
    names = list(columns)
    arrays = [np.asarray(v).reshape(-1) for v in columns.values()]
    n = max((a.size for a in arrays), default=0)

    def fmt(a, i):
        if i >= a.size:
            return ""
        v = a[i]
        if isinstance(v, (str, np.str_)):
            return str(v)
        if isinstance(v, (bool, np.bool_)):
            return "1" if v else "0"
        if isinstance(v, (int, np.integer)):
            return str(int(v))
        v = float(v)
        return repr(v) if math.isfinite(v) else "nan"

    lines = [",".join(names)]
    for i in range(n):
        lines.append(",".join(fmt(a, i) for a in arrays))
    atomic_write(path, "\n".join(lines) + "\n")
    return path


def abs_max(res, state: str) -> np.ndarray:
    """max |state| over the recorded window of a sweep (or continuation) result."""
    i = list(res.output_names).index(state)
    return np.maximum(res.maxima[:, i], -res.minima[:, i])


def window_peak(omega: np.ndarray, u: np.ndarray, lo: float, hi: float, local: bool = False) -> tuple[float, float]:
    """(Ω, u) of the largest u with lo ≤ Ω ≤ hi (``local``: among the interior local maxima only)."""
    inside = (omega >= lo - 1e-12) & (omega <= hi + 1e-12)
    if local:
        is_max = np.zeros(u.size, bool)
        is_max[1:-1] = (u[1:-1] > u[:-2]) & (u[1:-1] >= u[2:])
        inside &= is_max
    sel = np.nonzero(inside)[0]
    if sel.size == 0:
        return float("nan"), float("nan")
    j = sel[int(np.argmax(u[sel]))]
    return float(omega[j]), float(u[j])


def local_maxima(u: np.ndarray) -> int:
    """Number of strict interior local maxima of a sampled curve."""
    u = np.asarray(u, float)
    if u.size < 3:
        return 0
    return int(np.sum((u[1:-1] > u[:-2]) & (u[1:-1] > u[2:])))


def peak_change(peaks: dict, variant: str, key: str) -> tuple[float, float]:
    """(ΔΩ, Δu/u) of the peak ``peaks[variant, key]`` against the full model's ``peaks["full", key]``."""
    (w, u), (wf, uf) = peaks[variant, key], peaks["full", key]
    return w - wf, (u - uf) / uf


def non_feedback_rules(system, variant: str) -> tuple[str, ...] | None:
    """Rules equivalent to ``variant`` for the slow dynamics, with unmatched non-feedback fast states.

    A fast state whose column of B± is zero in both regions does not enter the slow dynamics
    (the bilinear-stiffness model's y1, Eq. 57): its matching rule only changes its reconstruction.
    Returns ``(rule per fast state)`` with such states set to ``"plus"`` (no matching surface), or
    None if no fast state qualifies.
    """
    if variant not in ("min", "max"):
        return None
    s = system.n_slow
    rules = []
    changed = False
    for i in range(system.n_fast):
        free = all(np.all(system.blocks(side)[1][:, i] == 0) for side in ("plus", "minus"))
        free = free and all(np.all(system.K(side)(system.eps)[:s, s + i] == 0) for side in ("plus", "minus"))
        rules.append("plus" if free else variant)
        changed |= free
    return tuple(rules) if changed else None


def new_figure(width: float, height: float, nrows: int = 1, ncols: int = 1, **kw):
    """A matplotlib Figure (no pyplot state) with a grid of axes, shape (nrows, ncols)."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False, **kw)
    return fig, axes


def figure_axes(axes, width: float, height: float, nrows: int = 1, ncols: int = 1, **kw):
    """``(figure, axes of shape (nrows, ncols))``: the given axes and their figure, or a new figure."""
    if axes is None:
        return new_figure(width, height, nrows, ncols, **kw)
    grid = np.asarray(axes, dtype=object)
    if grid.size != nrows * ncols:
        from ..errors import ParameterError

        raise ParameterError(f"axes: expected {nrows} × {ncols} axes, got {grid.size}")
    grid = grid.reshape(nrows, ncols)
    return grid.flat[0].figure, grid


def figure_ax(ax, width: float, height: float):
    """``(figure, axes)`` of a one-panel figure: ``ax`` and its figure, or a new figure of that size."""
    fig, axes = figure_axes(None if ax is None else [ax], width, height)
    return fig, axes[0, 0]


def plot_histories(axes, t, runs: dict, variants, states) -> None:
    """Time histories, one panel a state: row ``k`` of ``axes`` shows state ``states[k]`` of every variant.

    Parameters
    ----------
    axes : ndarray of matplotlib Axes, shape (n_rows, 1)
    t : ndarray
        The sample times of every trajectory in ``runs``.
    runs : dict variant → Trajectory
    variants : sequence of str
        The variants drawn, in drawing order.
    states : sequence of int
        Column of ``y_full`` per row (named by :data:`STATE_NAMES`).
    """
    for row, i in enumerate(states):
        ax = axes[row, 0]
        for v in variants:
            plot_line(ax, t, runs[v].y_full[:, i], v)
        ax.set_ylabel(STATE_NAMES[i])
        ax.grid(alpha=0.3)


def label_panel(ax, xlabel: str, ylabel: str, title: str | None = None, **legend) -> None:
    """A panel's axis labels, its ``title`` (if any) and the figures' light grid, then a legend with
    the options ``legend`` (e.g. ``fontsize=8.5, loc="lower left"``)."""
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    if title is not None:
        ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(**legend)


def plot_line(ax, t, y, variant: str, label: str | None = None, **kw):
    kw.setdefault("color", COLORS[variant])
    kw.setdefault("ls", _STYLES[variant])
    kw.setdefault("lw", _WIDTHS[variant])
    return ax.plot(t, y, label=_LABELS[variant] if label is None else label, **kw)


def orbit_history(model, orbit, omega, n_periods: int, n_samples: int):
    """``n_periods`` forcing periods of a periodic orbit from its phase 0, ``n_samples`` samples per period."""
    from ..engine import simulate

    T = 2 * np.pi / omega
    te = np.linspace(0.0, n_periods * T, n_periods * n_samples + 1)
    return simulate(model, (0.0, n_periods * T), orbit.z0, omega=omega, t_eval=te)


def sweep_options(settings: Settings):
    """The :class:`~pwlreduce.frc.SweepOptions` of every sweep-up of the reproduction."""
    from ..frc import SweepOptions

    return SweepOptions(periods=settings.periods, record=settings.record, direction="up")


def with_equivalent_rules(
    notes: list[str], system, variant: str, run: Callable, note: Callable[[Exception, tuple], str]
):
    """``run(model)`` of the ``variant`` ROM; on a chattering failure, of the ROM with the equivalent rules.

    ``run`` takes a built model.  A :class:`~pwlreduce.errors.TooManyEventsError` is retried with
    :func:`non_feedback_rules` (same slow dynamics) and explained by ``note(exc, rules)``, appended to
    ``notes``; without equivalent rules it is raised.  Returns ``(result, rules used)``, the rules as
    ``variant`` or ``"plus/min"``-style.
    """
    from ..errors import TooManyEventsError
    from ..reduction.build import build_model

    try:
        return run(build_model(system, variant)), variant
    except TooManyEventsError as exc:
        alt = non_feedback_rules(system, variant)
        if alt is None:
            raise
        add_note(notes, note(exc, alt))
        return run(build_model(system, alt)), "/".join(alt)


def sweep_model(settings: Settings, notes: list[str], system, variant: str, grid: str, label: str):
    """A sweep-up of one model on ``grid``; a chattering failure falls back to the equivalent rules.

    Returns ``(SweepResult, rules used)``; a fallback is explained by a line appended to ``notes``.
    """
    from ..frc import sweep

    opts = sweep_options(settings)
    return with_equivalent_rules(
        notes,
        system,
        variant,
        lambda model: sweep(model, grid, opts, progress=False),
        lambda exc, alt: (
            f"{label}: the sweep of the '{variant}' ROM stopped with TooManyEventsError ({exc}); it was rerun "
            f"with the rules {alt}, which give the same slow dynamics (the fast states with rule 'plus' do "
            "not enter the slow equations, B± has a zero column for them) and differ only in their "
            "reconstruction."
        ),
    )


def sweep_models(settings: Settings, notes: list[str], system, variants, grid: str, label: str):
    """:func:`sweep_model` of each of ``variants``: ``({variant: SweepResult}, {variant: rules used})``."""
    sweeps, used = {}, {}
    for v in variants:
        sweeps[v], used[v] = sweep_model(settings, notes, system, v, grid, label)
    return sweeps, used


def quiet_continuation(model, span: tuple[float, float]):
    """:func:`pwlreduce.branches.continuation` of ``model`` over Ω ∈ ``span``, its warnings silenced."""
    from ..branches import continuation

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return continuation(model, span, progress=False)


def add_note(notes: list[str], text: str) -> None:
    """Append ``text`` to ``notes`` unless it is already there."""
    if text not in notes:
        notes.append(text)


def with_jumps(rt: PWAModel, jumps: np.ndarray) -> PWAModel:
    """The runtime model ``rt`` with its jump-surface flags replaced by ``jumps`` (shape (n_surfaces,))."""
    return dataclasses.replace(rt, jumps=jumps)
