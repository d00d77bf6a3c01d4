"""What the order of the slow half-manifolds buys (beyond the paper's first order).

For a system, the FRC of the full model and of ROMs with slow half-manifolds of order 0, 1, 2, …
and ``"exact"`` are swept exactly as the paper does (:func:`pwlreduce.frc.sweep`), and the error
E(Ω) of Eq. (60) on max x1 is summarised by its maximum and mean modulus; the invariance residual
of Eq. (13) of the + half-manifold is listed beside it.  The residual falls as ε^{N+1}; the FRC
error stops falling once the matching at the kink, not the order, dominates.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..files.frc_file import frc_error_table
from ..frc import SweepOptions, sweep
from ..reduction.build import build_model, reduce
from ..reduction.manifolds import invariance_residual, slow_manifold

__all__ = ["ORDERS", "order_study", "order_table", "plot_order_study"]

#: the orders compared by default
ORDERS = (0, 1, 2, 3, "exact")


def order_study(
    system,
    omegas,
    *,
    orders: Sequence = ORDERS,
    variants: Sequence[str] = ("min", "max"),
    options: SweepOptions | None = None,
    state: str = "x1",
    label: str = "",
) -> list[dict]:
    """Max and mean |E(Ω)| of each variant and order against the full model, and the residual.

    Parameters
    ----------
    system : CPWLSystem
    omegas : str or array_like
        Frequency grid of the sweeps (``"START:STOP:STEP"``).
    orders : sequence of int or "exact"
    variants : sequence of str
        Matching rules (``"min"``, ``"max"``, ``"auto"``, …).
    options : SweepOptions, optional
        Default: the paper's 60 + 4 periods.
    state : str
        The output whose maxima define E (Eq. 60).
    label : str
        Stored in every row (the case's name).

    Returns
    -------
    list of dict
        One row per order: ``case``, ``order``, ``residual`` and ``{variant}_max``/``{variant}_mean``.
    """
    options = options or SweepOptions()
    ref = sweep(build_model(system, "full"), omegas, options, progress=False)
    rows = []
    for order in orders:
        row = {
            "case": label,
            "order": str(order),
            "residual": invariance_residual(system, slow_manifold(system, "plus", order, 1.0)),
        }
        for v in variants:
            rom = sweep(reduce(system, v, order), omegas, options, progress=False)
            E = np.abs(frc_error_table(ref, rom, state)["E"])  # Eq. (60) as arrays: no xarray
            row[f"{v}_max"], row[f"{v}_mean"] = float(np.nanmax(E)), float(np.nanmean(E))
        rows.append(row)
    return rows


def order_table(
    rows: list[dict], variants: Sequence[str] = ("min", "max")
) -> tuple[tuple[str, ...], list[tuple[str, ...]]]:
    """Header and rows of the order table (strings), for Markdown or HTML."""
    head = ("case", "order", "residual (Eq. 13)") + tuple(f"{v}: {k} |E|" for v in variants for k in ("max", "mean"))
    body = [
        (r["case"], r["order"], f"{r['residual']:.1e}")
        + tuple(f"{r[f'{v}_{k}']:.2e}" for v in variants for k in ("max", "mean"))
        for r in rows
    ]
    return head, body


def plot_order_study(rows: list[dict], variants: Sequence[str] = ("min", "max"), title: str | None = None):
    """Error and invariance residual against the order, one panel per case; returns the figure.

    ``title``: a figure title above the panels' own titles (laid out so they do not overlap).
    """
    import matplotlib.pyplot as plt

    colours = {"min": "tab:blue", "max": "tab:orange", "auto": "tab:purple"}
    cases = list(dict.fromkeys(r["case"] for r in rows))
    fig, axes = plt.subplots(
        1, len(cases), figsize=(4.2 * len(cases), 3.6), sharey=True, squeeze=False, layout="constrained"
    )
    for ax, case in zip(axes[0], cases):
        sub = [r for r in rows if r["case"] == case]
        xs = np.arange(len(sub))
        for q, v in enumerate(variants):
            c = colours.get(v, None)
            # (the first variant's markers larger and hollow, drawn on top: where two ROMs agree, both show)
            big = dict(ms=9, mfc="none", mew=1.5, zorder=3) if q == 0 and len(variants) > 1 else dict(ms=5)
            ax.semilogy(xs, [r[f"{v}_max"] for r in sub], "o-", color=c, label=f"{v}: max |E|", **big)
            ax.semilogy(xs, [r[f"{v}_mean"] for r in sub], "s--", color=c, label=f"{v}: mean |E|", alpha=0.7, **big)
        ax.semilogy(xs, [r["residual"] for r in sub], "k^:", label="invariance residual")
        ax.set_xticks(xs, [r["order"] for r in sub])
        ax.set_xlabel("order of the slow half-manifolds")
        ax.set_title(case, fontsize=10)
        ax.grid(True, which="both", alpha=0.3)
    axes[0][0].set_ylabel("error")
    axes[0][-1].legend(fontsize=7)
    if title:
        fig.suptitle(title, fontsize=11)
    return fig
