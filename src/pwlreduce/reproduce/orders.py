"""Beyond the paper: FRC errors and invariance residual against the order of the slow half-manifolds.

The paper stops at first order; :func:`pwlreduce.studies.orders.order_study` compares orders 0–3 and the
exact half-manifolds on both models.  No claim: a table and a figure in their own section of the report.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from ._common import sweep_options, write_csv
from ._step import FigureSpec, Settings, StepData, beyond_step


@dataclass
class OrdersData(StepData):
    """The rows of :func:`pwlreduce.studies.orders.order_study` for the three cases, and the grids used.

    Attributes
    ----------
    settings : Settings
    rows : list of dict
        One row per case and order (keys ``case``, ``order``, ``residual``, ``min_max``, …).
    """

    settings: Settings
    rows: list[dict]


def compute(settings: Settings) -> OrdersData:
    from ..models.paper import bilinear_damping, bilinear_stiffness
    from ..studies.orders import ORDERS, order_study

    st = settings
    opts = sweep_options(st)
    g_stiff, g_damp = st.orders_grids
    cases = (
        ("bilinear stiffness, ε = 0.01", bilinear_stiffness(0.01), g_stiff),
        ("bilinear stiffness, ε = 0.05", bilinear_stiffness(0.05), g_stiff),
        ("bilinear damping, ε = 0.1", bilinear_damping(0.1), g_damp),
    )
    rows = []
    for label, system, grid in cases:
        rows += order_study(system, grid, orders=ORDERS, options=opts, label=label)
    return OrdersData(settings=st, rows=rows)


def write_data(data: OrdersData, data_dir: Path) -> dict[str, list[Path]]:
    """``orders.csv``: one row per case and order."""
    rows = data.rows
    return {"orders": [write_csv(data_dir / "orders.csv", {k: [r[k] for r in rows] for k in rows[0]})]}


def plot(data: OrdersData):
    """The order study, one panel per case (:func:`pwlreduce.studies.orders.plot_order_study` draws its own figure)."""
    from ..studies.orders import plot_order_study

    return plot_order_study(data.rows, title="Beyond the paper — error against the order of the slow half-manifolds")


def _caption(data: OrdersData) -> str:
    st = data.settings
    g_stiff, g_damp = st.orders_grids
    return (
        f"max and mean |E(Ω)| (Eq. 60, max x1) of the min and max ROMs with slow half-manifolds of order "
        f"0–3 and exact, against the full model (sweep-up, {st.periods} + {st.record} periods; stiffness on "
        f"Ω = {g_stiff}, damping on Ω = {g_damp}), and the invariance residual of Eq. (13). The residual "
        "falls as ε^(N+1) to round-off; the FRC error stops falling after the first orders, where the matching "
        "at the kink, not the order, dominates."
    )


STEP = beyond_step(
    "orders",
    "beyond the paper: orders 0–3 and exact",
    compute,
    write_data,
    FigureSpec(
        "orders",
        "Beyond the paper — the order of the slow half-manifolds",
        _caption,
        "(not in the paper: it stops at first order)",
        plot,
    ),
)
