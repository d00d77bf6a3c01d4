"""Figures.  matplotlib is imported lazily, inside each function; every function takes ``ax=``.

:func:`plot_chart` draws stability charts (:func:`pwlreduce.charts.chart`) in the (Ω, parameter)
plane, one line per model, their ends and codim-2 points marked.

:func:`plot_frc` draws frequency-response curves: sweeps as lines with dots, continuation branches
with stable parts solid and unstable parts dashed, and the special points marked by kind.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .errors import ParameterError

__all__ = ["plot_frc", "plot_chart", "SPECIAL_MARKERS", "CHART_MARKERS"]

#: marker of each kind of special point
SPECIAL_MARKERS = {
    "fold": ("o", "fold"),
    "pd": ("s", "period doubling"),
    "bp": ("D", "branch point"),
    "ns": ("^", "Neimark–Sacker"),
    "grazing": ("x", "grazing"),
}


def _axes(ax):
    """``ax``, or the axes of a new figure of the package's default size."""
    if ax is None:
        import matplotlib.pyplot as plt

        _, ax = plt.subplots(figsize=(6.4, 4.0))
    return ax


def _values(ds, state: str, kind: str) -> np.ndarray:
    from .files.frc_file import _renamed

    states = [str(s) for s in _renamed(ds)["output"].values]
    if state not in states:
        raise ParameterError(f"plot_frc: state {state!r} is not in the FRC; states: {', '.join(states)}")
    i = states.index(state)
    mx = ds["maxima"].values[:, i]
    mn = ds["minima"].values[:, i]
    if kind == "max":
        return mx
    if kind == "min":
        return mn
    if kind == "amplitude":
        return 0.5 * (mx - mn)
    raise ParameterError(f"plot_frc: 'kind' must be 'max', 'min', 'amplitude' or 'both', got {kind!r}")


def plot_frc(
    result,
    state: str = "x1",
    *,
    kind: str = "max",
    ax=None,
    label: str | None = None,
    color=None,
    special: bool = True,
    legend: bool = True,
    **line_kw,
):
    """Plot an FRC: max (or min, amplitude, both) of one output against Ω.

    Parameters
    ----------
    result : SweepResult, ContinuationResult, xarray.Dataset or path of an FRC file
    state : str
        Output name (``x1``, ``y2``, …).
    kind : {"max", "min", "amplitude", "both"}
        ``"both"`` draws the maxima and the minima.
    ax : matplotlib Axes, optional
        Drawn into (default: a new figure).
    label, color : optional
        Legend label and colour of the curve.
    special : bool
        Mark the special points of a continuation (fold ○, period doubling □, branch point ◇,
        Neimark–Sacker △, grazing ×).
    legend : bool
    **line_kw
        Passed to ``ax.plot``.

    Returns
    -------
    matplotlib Axes
    """
    from .files.frc_file import read_frc, to_xarray

    ds = read_frc(result) if isinstance(result, (str, Path)) else to_xarray(result)
    ax = _axes(ax)
    kinds = ("max", "min") if kind == "both" else (kind,)
    om = ds["omega"].values
    is_cont = "branch" in ds and "stable" in ds
    method = str(ds.attrs.get("method", "continuation" if is_cont else "sweep"))
    base = label if label is not None else method
    for q, kd in enumerate(kinds):
        u = _values(ds, state, kd)
        lab = base if q == 0 else None
        if not is_cont:
            (line,) = ax.plot(om, u, ".-", ms=3, lw=1.0, color=color, label=lab, **line_kw)
            color = line.get_color()
            continue
        br = ds["branch"].values
        st = ds["stable"].values.astype(bool)
        for b in np.unique(br):
            idx = np.nonzero(br == b)[0]
            # runs of equal stability, each extended by one point so the curve stays connected
            start = 0
            while start < idx.size:
                end = start
                while end + 1 < idx.size and st[idx[end + 1]] == st[idx[start]]:
                    end += 1
                seg = idx[start : min(end + 2, idx.size)]
                (line,) = ax.plot(
                    om[seg], u[seg], "-" if st[idx[start]] else "--", lw=1.2, color=color, label=lab, **line_kw
                )
                color = line.get_color()
                lab = None
                start = end + 1
        if special and "special_kind" in ds and ds.sizes.get("special", 0):
            seen = set(h.get_label() for h in ax.get_lines())
            for kind_sp, (marker, name) in SPECIAL_MARKERS.items():
                sel = [
                    int(i) for k_, i in zip(ds["special_kind"].values, ds["special_index"].values) if str(k_) == kind_sp
                ]
                if not sel:
                    continue
                lbl = name if (q == 0 and name not in seen) else None
                ax.plot(om[sel], u[sel], linestyle="none", marker=marker, ms=6, mfc="none", color="k", label=lbl)
    ax.set_xlabel(r"$\Omega$ [rad/s]")
    ax.set_ylabel(
        f"{'max ' if kind == 'max' else 'min ' if kind == 'min' else ''}{state}"
        if kind != "amplitude"
        else f"amplitude of {state}"
    )
    if legend:
        ax.legend(fontsize="small")
    return ax


#: marker of each kind of end of a chart's curve
CHART_MARKERS = {
    kind: (marker, name)
    for kind, marker, name in (
        ("fold-flip", "o", "fold–flip"),
        ("grazing-pd", "s", "grazing–period doubling"),
        ("grazing-fold", "D", "grazing–fold"),
        ("double-grazing", "^", "double grazing"),
        ("curve-end", "x", "curve end"),
    )
}


def plot_chart(charts, *, ax=None, legend: bool = True, **line_kw):
    """Plot stability charts: the parameter against Ω along each curve, the codim-2 points and curve
    ends marked (span ends are not).

    Parameters
    ----------
    charts : Chart or sequence of Chart
        :func:`pwlreduce.charts.chart` results, e.g. the full model's and the ROMs' of one point;
        the curves switched to at their codim-2 points (:attr:`Chart.switched`) are drawn dashed.
    ax : matplotlib Axes, optional
    legend : bool
    **line_kw
        Passed to ``ax.plot`` for the curves.

    Returns
    -------
    matplotlib Axes
    """
    if not isinstance(charts, (list, tuple)):
        charts = [charts]
    ax = _axes(ax)
    seen: set = set()
    # each chart and the curves switched to from it (dashed)
    for c in [x for ch in charts for x in ch.curves()]:
        # the full model's curve wide and grey under the ROMs' (which may lie on it)
        full = {"color": "0.6", "lw": 3.0} if c.variant == "full" else {"lw": 1.2}
        style = "--" if c.attrs.get("link") else "-"
        ax.plot(c.omega, c.value, style, label=f"{c.curve_id}: {c.kind}", **{**full, **line_kw})
        for sp in c.special_points:
            if sp.kind not in CHART_MARKERS:
                continue
            marker, name = CHART_MARKERS[sp.kind]
            ax.plot([sp.omega], [sp.value], linestyle="none", marker=marker, ms=7, mfc="none", color="k",
                    label=None if name in seen else name)  # fmt: skip
            seen.add(name)
    ax.set_xlabel(r"$\Omega$ [rad/s]")
    ax.set_ylabel(charts[0].param if charts else "")
    if legend:
        ax.legend(fontsize="small")
    return ax
