"""Stability charts: two-parameter continuation of period-doubling, fold and grazing points (issue 24).

:func:`chart` starts from a codim-1 point of a one-parameter continuation in Ω
(:func:`pwlreduce.branches.continuation`) and continues it in a second named parameter p (a model
parameter or ε) on the minimally augmented system of the exact period map: unknowns (z, Ω, p),
equations F(z, Ω, p) − z = 0 and one scalar test function g = 0, pseudo-arclength in the (Ω, p)
plane.  The curve stops at the span's ends, at a curve end or at a codim-2 point (fold–flip,
grazing–period-doubling, grazing–fold, double grazing), detected as a sign change of the other
test functions; with ``switch=True`` the other curve through each codim-2 point is started there
and continued both ways (:attr:`Chart.switched`).  The derivatives and what is exact are in
:func:`chart`'s docstring and docs/charts.md.

:func:`special_point_sensitivity` gives dΩ*/dp of a located special point by the implicit function
theorem on the same minimally augmented system, with its Jacobian in closed form
(:mod:`pwlreduce.charts._special`).
"""

from ._chart import CHART_KINDS, Chart, ChartOptions, CodimTwoPoint, chart
from ._special import SpecialPointSensitivity, special_point_sensitivity

__all__ = [
    "chart",
    "Chart",
    "ChartOptions",
    "CodimTwoPoint",
    "CHART_KINDS",
    "special_point_sensitivity",
    "SpecialPointSensitivity",
]
