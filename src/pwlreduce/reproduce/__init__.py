"""Reproduce every computed figure of the paper and check its quantitative claims.

:func:`reproduce` writes, into one output directory, ``figures/figNN.png`` and ``.pdf`` for every
figure of the paper that shows a computed result (:data:`FIGURES`: Figs. 2, 5, 6, 7a, 7b, 8, 9,
11a, 11b, 12) and the studies beyond it (:data:`EXTRA_FIGURES`: the orders, several elements, a
stability chart), ``data/*.csv`` (the numbers
behind each figure and the raw sweeps), ``claims.json`` and ``claims.csv`` (every quantitative
claim: the paper's statement, the measured value, how, the explicit criterion and the verdict) and
``report.md`` / ``report.html`` (:mod:`pwlreduce.reproduce.report`).

The package has one module per step — :mod:`.closed_forms` and :mod:`.structure` (claims without a
figure), :mod:`.fig02`, :mod:`.fig05_06`, :mod:`.fig07`, :mod:`.fig08_09`, :mod:`.fig11`,
:mod:`.fig12` and :mod:`.orders` (beyond the paper) — each with ``compute(settings, **deps)``
returning a dataclass, ``claims(data)``, ``write_data(data, dir)`` and its plot functions, so one
figure can be recomputed and redrawn alone::

    from pwlreduce.reproduce import Settings, fig11
    data = fig11.compute(Settings.quick())
    fig = fig11.plot_fig11a(data)

The settings, claims, verdict rules and steps are in :mod:`._step`, the shared sweeps, CSV and plot
helpers in :mod:`._common`;
:mod:`.runner` runs the steps (``reproduce(out, only=..., skip_beyond=...)``) and documents the
conventions that fix the verdicts' tolerances.
"""

from ._common import COLORS, OMEGA_DAMPING, OMEGA_SUBHARMONIC
from ._step import (
    EXTRA_FIGURES,
    FIGURES,
    FREQ_AGREE,
    FREQ_PARTLY,
    VERDICTS,
    Claim,
    FigureOutput,
    FigureSpec,
    Reproduction,
    Settings,
    Step,
    verdict_at_least,
    verdict_at_most,
    verdict_close,
    verdict_count,
    verdict_equal,
    verdict_shift,
)
from .runner import STEPS, reproduce, step_names

__all__ = [
    "FIGURES",
    "VERDICTS",
    "COLORS",
    "FREQ_AGREE",
    "FREQ_PARTLY",
    "Settings",
    "Claim",
    "FigureOutput",
    "Reproduction",
    "reproduce",
    "verdict_close",
    "verdict_at_most",
    "verdict_at_least",
    "verdict_shift",
    "verdict_count",
    "verdict_equal",
    "EXTRA_FIGURES",
    "OMEGA_DAMPING",
    "OMEGA_SUBHARMONIC",
    "FigureSpec",
    "Step",
    "STEPS",
    "step_names",
]
