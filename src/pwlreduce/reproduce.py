"""Reproduce every computed figure of the paper and check its quantitative claims.

:func:`reproduce` computes, plots and writes into one output directory

* ``figures/figNN.png`` and ``figures/figNN.pdf`` for every figure of the paper that shows a
  computed result (:data:`FIGURES`: Figs. 2, 5, 6, 7a, 7b, 8, 9, 11a, 11b, 12);
* ``data/figNN*.csv`` — the numbers behind each figure (and ``data/frc_*.csv``, the raw sweeps in
  the format of :func:`pwlreduce.frc.write_frc`);
* ``claims.json`` and ``claims.csv`` — every quantitative claim of the paper with pwlreduce's
  measured value, how it was measured, the explicit criterion and the verdict;
* ``report.md`` and ``report.html`` (self-contained, figures embedded) through
  :mod:`pwlreduce.report`.

Every verdict is computed from the measured numbers by one of the rules :func:`verdict_close`,
:func:`verdict_at_most`, :func:`verdict_count` or :func:`verdict_equal` with the tolerances written
in the claim's ``criterion``; none is typed in.  Two conventions fix the tolerances once for all
claims:

* a frequency the paper quotes to two decimals agrees when the measured one is within
  :data:`FREQ_AGREE` = 0.02 (two units of the quoted digit), partly within :data:`FREQ_PARTLY` = 0.05;
* "accurate" / "negligible" at a given ε means a relative error ≤ ε (agrees), ≤ √10·ε (partly:
  within half a decade), else disagrees; "of order ε" means ≤ √10·ε.

Parameters are the paper's: (42) with ε = 0.01 (Figs. 5–6) and ε = 0.1 (Figs. 7–9), Fig. 2's
c± both as in the caption and as in the text, (59) with ε = 0.01 (Figs. 11–12).  Simulations use
the exact event-driven simulator (:func:`pwlreduce.simulate.simulate`), steady states the exact
shooting method (:func:`pwlreduce.periodic.shoot`), FRCs the paper's brute-force sweep
(:func:`pwlreduce.frc.sweep`, 60 + 4 periods per frequency) and pseudo-arclength continuation with
period-doubling detection (:func:`pwlreduce.continuation.continuation`).  ``quick=True``
(:meth:`Settings.quick`) uses coarser frequency grids and shorter transients (for the test suite);
its verdicts are indicative only.
"""

from __future__ import annotations

import dataclasses
import json
import math
import platform
import sys
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np
import scipy.linalg  # noqa: F401  (loaded before the BLAS thread limit is applied)

from ._util import ProgressBar, single_blas
from .report import EXTRA_FIGURES, FIGURES, VERDICTS  # noqa: F401  (re-exported)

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
]

# FIGURES (the paper's figures that show a computed result), EXTRA_FIGURES (beyond the paper)
# and VERDICTS (of a claim) are defined in pwlreduce.report, which renders them: the report sits
# below this module (no import cycle)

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

#: frequency tolerances for frequencies the paper quotes to two decimals
FREQ_AGREE = 0.02
FREQ_PARTLY = 0.05
_HALF_DECADE = math.sqrt(10.0)

#: Ω of Figs. 2, 5, 6, 8, 9 and Fig. 12
OMEGA_DAMPING = 0.94
OMEGA_SUBHARMONIC = 2.31


# ------------------------------------------------------------------------------------------------
# settings, claims, results
# ------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Settings:
    """Grids and run lengths of one reproduction (:meth:`full` or :meth:`quick`).

    Attributes
    ----------
    mode : str
        ``"full"`` or ``"quick"``.
    damping_grid, stiffness_grid : str
        Frequency grids ``START:STOP:STEP`` of the sweeps of Figs. 7 and 11.
    periods, record : int
        Sweep periods per frequency before recording and recorded (the paper: 60 and 4).
    continuation_span : (float, float)
        Ω range of the continuation near the subharmonic onset (Fig. 11).
    damping_continuation : bool
        Also continue the bilinear-damping full model over its grid (no special points expected).
    lmi_values : tuple of float
        Values of c⁺ and c⁻ whose combinations are tested with the convergence LMI.
    eps_scaling : tuple of float
        Further values of ε (besides 0.01) at which the bilinear-stiffness errors E(Ω) are measured
        below the subharmonic onset, for their order in ε.
    fig2_transient, fig2_shown : int
        Forcing periods before and in the window of Fig. 2.
    fig5_periods : int
        Length of the trajectory of Fig. 5 in forcing periods.
    fig6_t_end : float
        Time window of Fig. 6.
    n_samples : int
        Samples per forcing period of the time histories.
    seed : int
        Seed of the random initial point of Figs. 5–6.
    """

    mode: str = "full"
    damping_grid: str = "0.5:1.5:0.01"
    stiffness_grid: str = "0.3:2.6:0.01"
    #: frequency grids (stiffness, damping) of the order study beyond the paper
    orders_grids: tuple[str, str] = ("0.4:2.6:0.01", "0.5:1.5:0.01")
    periods: int = 60
    record: int = 4
    continuation_span: tuple[float, float] = (1.9, 2.5)
    damping_continuation: bool = True
    lmi_values: tuple[float, ...] = (0.01, 0.1, 0.5, 2.0, 10.0)
    eps_scaling: tuple[float, ...] = (0.005, 0.02)
    fig2_transient: int = 60
    fig2_shown: int = 4
    fig5_periods: int = 40
    fig6_t_end: float = 3.0
    n_samples: int = 400
    seed: int = 2024

    @classmethod
    def full(cls) -> "Settings":
        """The paper's grids: step 0.01 in Ω, 60 + 4 periods per frequency."""
        return cls()

    @classmethod
    def quick(cls) -> "Settings":
        """Coarser grids and shorter runs (for the test suite; verdicts indicative only)."""
        return cls(
            mode="quick",
            damping_grid="0.5:1.5:0.05",
            stiffness_grid="0.3:2.6:0.02",
            orders_grids=("0.4:2.6:0.1", "0.5:1.5:0.1"),
            periods=30,
            record=4,
            continuation_span=(2.0, 2.3),
            damping_continuation=False,
            lmi_values=(0.1, 2.0),
            eps_scaling=(0.02,),
            fig2_transient=20,
            fig2_shown=4,
            fig5_periods=20,
            fig6_t_end=3.0,
            n_samples=200,
        )

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class Claim:
    """One quantitative claim of the paper beside what pwlreduce measures.

    Attributes
    ----------
    id : str
        Short identifier (``eq37``, ``fig11-main``, …).
    source : str
        Where the paper makes the claim (equation, figure, section).
    paper : str
        What the paper states.
    measured : str
        pwlreduce's measured value(s), with numbers.
    how : str
        How it was measured.
    criterion : str
        The explicit rule and tolerances that turn the numbers into the verdict.
    verdict : str
        One of :data:`VERDICTS`, computed by the rule.
    value : float or None
        The main measured number (None for symbolic identities).
    """

    id: str
    source: str
    paper: str
    measured: str
    how: str
    criterion: str
    verdict: str
    value: float | None = None

    def __post_init__(self):
        if self.verdict not in VERDICTS:
            raise ValueError(f"Claim {self.id}: verdict must be one of {VERDICTS}, got {self.verdict!r}")
        if not str(self.measured).strip():
            raise ValueError(f"Claim {self.id}: no measured value")

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        if d["value"] is not None and not math.isfinite(d["value"]):
            d["value"] = None
        return d


@dataclass
class FigureOutput:
    """The files of one reproduced figure."""

    key: str
    title: str
    caption: str
    paper_caption: str
    png: Path
    pdf: Path
    data: list[Path] = field(default_factory=list)


@dataclass
class Reproduction:
    """Everything one :func:`reproduce` run produced.

    Attributes
    ----------
    out : Path
    settings : Settings
    figures : dict key → FigureOutput
    claims : list of Claim
    timings : dict step → seconds
    notes : list of str
        Workarounds, warnings and measurement conventions worth reading.
    total_seconds : float
    report_md, report_html, claims_json, claims_csv : Path or None
    environment : dict
    orders : list of dict
        Rows of the order study beyond the paper (:func:`pwlreduce.orders.order_study`).
    """

    out: Path
    settings: Settings
    figures: dict[str, FigureOutput] = field(default_factory=dict)
    claims: list[Claim] = field(default_factory=list)
    timings: dict[str, float] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    total_seconds: float = float("nan")
    report_md: Path | None = None
    report_html: Path | None = None
    claims_json: Path | None = None
    claims_csv: Path | None = None
    environment: dict[str, str] = field(default_factory=dict)
    orders: list[dict] = field(default_factory=list)

    def verdict_counts(self) -> dict[str, int]:
        return {v: sum(1 for c in self.claims if c.verdict == v) for v in VERDICTS}

    def claim(self, claim_id: str) -> Claim:
        for c in self.claims:
            if c.id == claim_id:
                return c
        raise KeyError(claim_id)


# ------------------------------------------------------------------------------------------------
# verdict rules
# ------------------------------------------------------------------------------------------------
def verdict_at_most(value: float, agree_bound: float, partly_bound: float) -> str:
    """``agrees`` if value ≤ agree_bound, ``partly`` if ≤ partly_bound, else ``disagrees`` (also for NaN)."""
    v = float(value)
    if not math.isfinite(v):
        return "disagrees"
    if v <= agree_bound:
        return "agrees"
    return "partly" if v <= partly_bound else "disagrees"


def verdict_close(value: float, target: float, agree_tol: float, partly_tol: float) -> str:
    """``agrees`` if |value − target| ≤ agree_tol, ``partly`` if ≤ partly_tol, else ``disagrees``."""
    return verdict_at_most(abs(float(value) - float(target)), agree_tol, partly_tol)


def verdict_at_least(value: float, agree_bound: float, partly_bound: float) -> str:
    """``agrees`` if value ≥ agree_bound, ``partly`` if ≥ partly_bound, else ``disagrees``."""
    return verdict_at_most(-float(value), -agree_bound, -partly_bound)


def verdict_shift(delta: float, agree_tol: float, partly_tol: float, zero: float = 1e-6) -> str:
    """A claimed small but nonzero shift: ``agrees`` if zero < |delta| ≤ agree_tol, ``partly`` if ≤ partly_tol."""
    d = abs(float(delta))
    return "disagrees" if d <= zero else verdict_at_most(d, agree_tol, partly_tol)


def verdict_count(n_true: int, n_total: int) -> str:
    """``agrees`` if all of n_total checks hold, ``partly`` if some do, ``disagrees`` if none."""
    if n_total <= 0:
        return "disagrees"
    if n_true == n_total:
        return "agrees"
    return "partly" if n_true > 0 else "disagrees"


def verdict_equal(identical: bool) -> str:
    """``agrees`` for an identity that holds (sympy: simplify(a − b) == 0), else ``disagrees``."""
    return "agrees" if identical else "disagrees"


def _g(x, digits: int = 4) -> str:
    """A number for the report."""
    x = float(x)
    if not math.isfinite(x):
        return str(x)
    if x != 0 and (abs(x) < 1e-3 or abs(x) >= 1e5):
        return f"{x:.{max(digits - 1, 1)}e}"
    return f"{x:.{digits}g}"


# ------------------------------------------------------------------------------------------------
# progress
# ------------------------------------------------------------------------------------------------
def _Progress(n_steps: int, enabled: bool) -> ProgressBar:
    """The progress display of the steps on stderr (plain lines when stderr is not a terminal)."""
    return ProgressBar(n_steps, "", enabled, prefix="reproduce", spinner=True, transient=False, plain=True)


# ------------------------------------------------------------------------------------------------
# small helpers
# ------------------------------------------------------------------------------------------------
def _write_csv(path: Path, columns: dict[str, Any]) -> Path:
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
    path.write_text("\n".join(lines) + "\n")
    return path


def _abs_max(res, state: str) -> np.ndarray:
    """max |state| over the recorded window of a sweep (or continuation) result."""
    i = list(res.output_names).index(state)
    return np.maximum(res.maxima[:, i], -res.minima[:, i])


def _window_peak(omega: np.ndarray, u: np.ndarray, lo: float, hi: float, local: bool = False) -> tuple[float, float]:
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


def _local_maxima(u: np.ndarray) -> int:
    """Number of strict interior local maxima of a sampled curve."""
    u = np.asarray(u, float)
    if u.size < 3:
        return 0
    return int(np.sum((u[1:-1] > u[:-2]) & (u[1:-1] > u[2:])))


def _non_feedback_rules(system, variant: str) -> tuple[str, ...] | None:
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


class _Context:
    """State shared by the steps of one run."""

    def __init__(self, out: Path, settings: Settings, progress: bool):
        self.out = out
        self.fig_dir = out / "figures"
        self.data_dir = out / "data"
        self.settings = settings
        self.progress = progress
        self.claims: list[Claim] = []
        self.notes: list[str] = []
        self.figures: dict[str, FigureOutput] = {}
        self.store: dict[str, Any] = {}

    def claim(self, **kw) -> Claim:
        c = Claim(**kw)
        self.claims.append(c)
        return c

    def note(self, text: str) -> None:
        if text not in self.notes:
            self.notes.append(text)

    def save(self, key: str, fig, title: str, caption: str, paper_caption: str, data: list[Path]) -> FigureOutput:
        png = self.fig_dir / f"{key}.png"
        pdf = self.fig_dir / f"{key}.pdf"
        fig.savefig(png, dpi=150)
        fig.savefig(pdf)
        out = FigureOutput(key, title, caption, paper_caption, png, pdf, list(data))
        self.figures[key] = out
        return out


def _figure(width: float, height: float, nrows: int = 1, ncols: int = 1, **kw):
    """A matplotlib Figure (no pyplot state) with a grid of axes."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False, **kw)
    return fig, axes


def _line(ax, t, y, variant: str, label: str | None = None, **kw):
    kw.setdefault("color", COLORS[variant])
    kw.setdefault("ls", _STYLES[variant])
    kw.setdefault("lw", _WIDTHS[variant])
    return ax.plot(t, y, label=_LABELS[variant] if label is None else label, **kw)


def _sweep(ctx: _Context, system, variant: str, grid: str, label: str):
    """A sweep-up of one model on ``grid``; a chattering failure falls back to the equivalent rules."""
    from .errors import TooManyEventsError
    from .frc import SweepOptions, sweep
    from .reduce import build_model

    opts = SweepOptions(periods=ctx.settings.periods, record=ctx.settings.record, direction="up")
    try:
        return sweep(build_model(system, variant), grid, opts, progress=False), variant
    except TooManyEventsError as exc:
        alt = _non_feedback_rules(system, variant)
        if alt is None:
            raise
        ctx.note(
            f"{label}: the sweep of the '{variant}' ROM stopped with TooManyEventsError ({exc}); it was rerun "
            f"with the rules {alt}, which give the same slow dynamics (the fast states with rule 'plus' do "
            "not enter the slow equations, B± has a zero column for them) and differ only in their "
            "reconstruction."
        )
        return sweep(build_model(system, alt), grid, opts, progress=False), "/".join(alt)


# ------------------------------------------------------------------------------------------------
# step 1: closed forms (sympy)
# ------------------------------------------------------------------------------------------------
def _step_closed_forms(ctx: _Context) -> None:
    import sympy as sp

    from .models import bilinear_damping_symbolic, bilinear_stiffness_symbolic
    from .symbolic import Omega, R, c, c_minus, c_plus, epsilon, k, k_minus, k_plus, m, slow_manifold_terms, t

    how_sym = ("sympy: the invariance equation (13) solved order by order (pwlreduce.symbolic."
               "slow_manifold_terms) and compared with the paper's formula typed into reproduce.py; "
               "identical means sympy.simplify(derived − paper) == 0 for every component")
    crit_sym = "agrees iff simplify(derived − paper) == 0 (exact identity), else disagrees"

    def same(a, b) -> bool:
        a, b = sp.Matrix(a), sp.Matrix(b)
        return all(sp.simplify(e) == 0 for e in (a - b))

    def show(expr) -> str:
        return str(sp.factor(sp.simplify(expr))) if not isinstance(expr, sp.MatrixBase) else \
            "(" + ", ".join(str(sp.collect(sp.expand(e), list(expr.free_symbols), evaluate=True)) for e in expr) + ")"

    cos, sin = sp.cos(Omega * t), sp.sin(Omega * t)

    # -- bilinear damping (Sects. 2, 4) --
    S = bilinear_damping_symbolic()
    (x1, x2), (y1, y2) = S.slow, S.fast
    r = R * sin
    cs = {"plus": c_plus, "minus": c_minus}
    terms = {side: slow_manifold_terms(S, side, 1) for side in ("plus", "minus")}

    paper9 = {side: sp.Matrix([x1 + cs[side] / k * x2 + r, x2]) for side in cs}
    ok9 = all(same(terms[s][0], paper9[s]) for s in cs)
    ctx.claim(
        id="eq09", source="Eq. (9), Sect. 2",
        paper="critical half-manifolds of the bilinear-damping model: h_c± = (x1 + c±/k x2 + r(t), x2)",
        measured=f"derived h_c+ = {show(terms['plus'][0])}; identical to Eq. (9) for both sides: {ok9}",
        how=how_sym, criterion=crit_sym, verdict=verdict_equal(ok9))

    B_paper = {side: sp.Matrix([[0, -1], [k / m, -cs[side] / m]]) for side in cs}
    B_derived = {side: S.g(side).jacobian(sp.Matrix(S.fast)).subs(epsilon, 0) for side in cs}
    ok12 = all(same(B_derived[s], B_paper[s]) for s in cs)
    eig = {side: sp.Matrix(B_paper[side]).subs({k: 1, m: 1, cs[side]: v}).eigenvals()
           for side, v in (("plus", 0.1), ("minus", 0.5))}
    ctx.claim(
        id="eq12", source="Eq. (12), Sect. 2",
        paper="fast Jacobians B± = ∂g±/∂y at ε = 0 are [[0, −1], [k/m, −c±/m]], stable for k, m, c± > 0",
        measured=f"derived ∂g±/∂y|ε=0 identical to Eq. (12): {ok12}; eigenvalues at (42): "
                 + "; ".join(f"{s}: " + ", ".join(f"{complex(e):.3g}" for e in eig[s]) for s in eig),
        how=how_sym + "; Jacobian of g± (Eq. 6) with sympy, ε = 0", criterion=crit_sym, verdict=verdict_equal(ok12))

    def h11(cc):
        return (cc**2 / (k * m) - 1) * x1 - cc / k * (2 - cc**2 / (k * m)) * x2 - cc * R * Omega / k * cos - R * sin

    def h12(cc):
        return cc / m * x1 + (cc**2 / (k * m) - 1) * x2 - R * Omega * cos

    ok17 = all(same(terms[s][1], [h11(cs[s]), h12(cs[s])]) for s in cs)
    ctx.claim(
        id="eq17", source="Eq. (17), Sect. 2",
        paper="first-order terms h_1,1±, h_1,2± of the slow half-manifolds of the bilinear-damping model",
        measured=f"derived h_1+ = {show(terms['plus'][1])}; identical to Eq. (17) for both sides: {ok17}",
        how=how_sym, criterion=crit_sym, verdict=verdict_equal(ok17))

    hs = {s: terms[s][0] + epsilon * terms[s][1] for s in cs}
    d2 = sp.simplify(hs["plus"][1] - hs["minus"][1])
    line34 = epsilon * (c_plus - c_minus) / m * (x1 + (c_plus + c_minus) / k * x2)
    ok34 = sp.simplify(d2 - line34) == 0
    ctx.claim(
        id="eq34", source="Eq. (34), Sect. 4.1",
        paper="for c⁺ < c⁻: min(h_s,2⁺, h_s,2⁻) = h_s,2⁺ for x2 ≥ −k/(c⁺ + c⁻) x1, else h_s,2⁻ (and max the other way)",
        measured=f"derived h_s,2⁺ − h_s,2⁻ = {sp.factor(d2)}, which is negative (min = h_s,2⁺) exactly for "
                 f"x2 > −k/(c⁺ + c⁻) x1 when c⁺ < c⁻: {ok34}",
        how=how_sym + "; h_s = h_c + ε h_1 (Eq. 19), difference compared with ε (c⁺ − c⁻)/m (x1 + (c⁺ + c⁻)/k x2)",
        criterion=crit_sym, verdict=verdict_equal(ok34))

    d1 = sp.simplify((terms["plus"][0] - terms["minus"][0])[0])
    paper37 = (c_minus - c_plus) / k * x2
    ok37 = sp.simplify(d1 - paper37) == 0
    corrected37 = sp.simplify(d1 - (c_plus - c_minus) / k * x2) == 0
    ctx.claim(
        id="eq37", source="Eq. (37), Sect. 4.1",
        paper="h_s,1⁺ − h_s,1⁻ = (c⁻ − c⁺)/k · x2 at ε = 0",
        measured=f"derived h_s,1⁺ − h_s,1⁻ |ε=0 = h_c,1⁺ − h_c,1⁻ = {d1} (from Eq. 9: (x1 + c⁺x2/k + r) − (x1 + c⁻x2/k + r)); "
                 f"equal to the paper's (c⁻ − c⁺)/k x2: {ok37}; equal to the corrected (c⁺ − c⁻)/k x2: {corrected37}. "
                 "A sign typo: Eq. (38) (min = h_s,1⁺ for x2 ≥ 0 when c⁺ < c⁻) follows from the corrected sign, not the printed one",
        how=how_sym, criterion=crit_sym, verdict=verdict_equal(ok37))

    # -- bilinear stiffness (Sect. 5) --
    S2 = bilinear_stiffness_symbolic()
    (x1, x2), _ = S2.slow, S2.fast
    ks = {"plus": k_plus, "minus": k_minus}
    terms2 = {side: slow_manifold_terms(S2, side, 1) for side in ks}
    paper47 = {s: sp.Matrix([ks[s] / k * x1 + c / k * x2 - c * R * Omega / k * cos, R * Omega * cos]) for s in ks}
    ok47 = all(same(terms2[s][0], paper47[s]) for s in ks)
    ctx.claim(
        id="eq47", source="Eq. (47), Sect. 5",
        paper="critical half-manifolds of the bilinear-stiffness model: h_c± = (k±/k x1 + c/k x2 − cRΩ/k cos Ωt, RΩ cos Ωt)",
        measured=f"derived h_c+ = {show(terms2['plus'][0])}; identical to Eq. (47) for both sides: {ok47}",
        how=how_sym, criterion=crit_sym, verdict=verdict_equal(ok47))

    def h1_50(kk):
        return (c**2 * kk / (m * k**2) * x1 - c / k * (kk / k - c**2 / (m * k)) * x2
                - c * R * Omega / k * (c**2 / (m * k) - kk / k) * cos + R * Omega**2 * (m / k - c**2 / k**2) * sin)

    def h1_51(kk):
        return (-c * kk / (m * k) * x1 + (kk / k - c**2 / (k * m)) * x2 + R * Omega * (c**2 / (m * k) - kk / k) * cos
                + c * R * Omega**2 / k * sin)

    ok50 = all(sp.simplify(terms2[s][1][0] - h1_50(ks[s])) == 0 for s in ks)
    ok51 = all(sp.simplify(terms2[s][1][1] - h1_51(ks[s])) == 0 for s in ks)
    ctx.claim(
        id="eq50", source="Eq. (50), Sect. 5",
        paper="first-order term h_1,1± of the bilinear-stiffness model",
        measured=f"derived h_1,1+ = {terms2['plus'][1][0]}; identical to Eq. (50) for both sides: {ok50}",
        how=how_sym, criterion=crit_sym, verdict=verdict_equal(ok50))
    ctx.claim(
        id="eq51", source="Eq. (51), Sect. 5",
        paper="first-order term h_1,2± of the bilinear-stiffness model",
        measured=f"derived h_1,2+ = {terms2['plus'][1][1]}; identical to Eq. (51) for both sides: {ok51}",
        how=how_sym, criterion=crit_sym, verdict=verdict_equal(ok51))

    hs2 = {s: terms2[s][0] + epsilon * terms2[s][1] for s in ks}
    d55 = sp.simplify(hs2["plus"][1] - hs2["minus"][1])
    bracket = -c * x1 + m * (x2 - R * Omega * cos)
    paper55 = epsilon * (k_minus - k_plus) / (m * k) * bracket
    ok55 = sp.simplify(d55 - paper55) == 0
    corrected55 = sp.simplify(d55 - epsilon * (k_plus - k_minus) / (m * k) * bracket) == 0
    ctx.claim(
        id="eq55", source="Eq. (55), Sect. 5",
        paper="h_s,2⁺ − h_s,2⁻ = ε (k⁻ − k⁺)/(mk) (−c x1 + m(x2 − RΩ cos Ωt))",
        measured=f"derived h_s,2⁺ − h_s,2⁻ = {sp.factor(d55)}; equal to the paper's: {ok55}; equal to the corrected "
                 f"ε (k⁺ − k⁻)/(mk)(−c x1 + m(x2 − RΩ cos Ωt)): {corrected55}. A sign typo: from Eq. (51) the x1 "
                 "coefficient of h_1,2⁺ − h_1,2⁻ is −c(k⁺ − k⁻)/(mk); Eq. (56) (max = h_s,2⁺ for large positive x1, "
                 "k⁻ = 2k⁺) follows from the corrected sign",
        how=how_sym + "; h_s = h_c + ε h_1 (Eq. 52)", criterion=crit_sym, verdict=verdict_equal(ok55))


# ------------------------------------------------------------------------------------------------
# step 2: structure, a priori rules, convergence
# ------------------------------------------------------------------------------------------------
def _step_structure(ctx: _Context) -> None:
    from .convergence import check_convergence
    from .manifolds import critical_continuity_gap
    from .models import bilinear_damping, bilinear_stiffness
    from .periodic import shoot
    from .reduce import a_priori_rules, build_model, reduce

    sd, ss = bilinear_damping(0.1), bilinear_stiffness(0.01)
    gaps = {name: critical_continuity_gap(sysm, omega) for name, sysm, omega in
            (("bilinear damping", sd, OMEGA_DAMPING), ("bilinear stiffness", ss, OMEGA_SUBHARMONIC))}
    worst = max(gaps.values())
    ctx.claim(
        id="prop1", source="Proposition 1, Sect. 3.1",
        paper="the critical manifold (union of the critical half-manifolds) is continuous at the switching manifold Σ",
        measured="max |h_c⁺ − h_c⁻| on Σ ∩ M_c, relative: " + ", ".join(f"{n} {_g(v)}" for n, v in gaps.items()),
        how="pwlreduce.manifolds.critical_continuity_gap: 64 random points (x, t) on Σ ∩ M_c⁺ of each model, "
            "largest |h_c⁺ − h_c⁻| relative to max(1, |h_c|)",
        criterion="agrees if ≤ 1e-12 (round-off), partly if ≤ 1e-6", verdict=verdict_at_most(worst, 1e-12, 1e-6),
        value=worst)

    crit = build_model(sd, "critical")
    rt = crit.runtime(OMEGA_DAMPING)
    n_forcing = float(np.max(np.abs(rt.N)))
    orb = shoot(crit, OMEGA_DAMPING)
    full_orb = shoot(build_model(sd, "full"), OMEGA_DAMPING)
    amp_c, amp_f = float(np.max(np.abs([orb.maxima[0], orb.minima[0]]))), float(np.max(np.abs([full_orb.maxima[0], full_orb.minima[0]])))
    ctx.claim(
        id="sect2-critical", source="Sect. 2 (after Eq. 12)",
        paper="the reduced dynamics on the critical manifold (Eq. 11) of the bilinear-damping model is autonomous "
              "(the forcing cancels at ε = 0) and cannot approximate the forced full system",
        measured=f"largest forcing coefficient of the critical ROM's slow field: {_g(n_forcing)}; its steady-state "
                 f"max |x1| at Ω = {OMEGA_DAMPING}, ε = 0.1: {_g(amp_c)} against {_g(amp_f)} for the full model",
        how="runtime form of reduce(system, 'critical'): max |N_r| over its regions; steady states by exact shooting",
        criterion="agrees if the forcing coefficients are 0 (≤ 1e-14) and the critical ROM's amplitude is below "
                  "1% of the full model's",
        verdict=verdict_count(int(n_forcing <= 1e-14) + int(amp_c <= 0.01 * amp_f), 2), value=n_forcing)

    n_rows = {v: len(reduce(sd, v).subsystem_table(OMEGA_DAMPING).rows) for v in ("min", "max")}
    n_reg = {v: reduce(sd, v).runtime(OMEGA_DAMPING).n_regions for v in ("min", "max")}
    ctx.claim(
        id="tables12", source="Sect. 4.1, Tables 1 and 2",
        paper="the continuous ROM with min (max) is a CPWL system with eight linear subsystems",
        measured=f"linear subsystems: min {n_rows['min']}, max {n_rows['max']} (runtime regions {n_reg['min']}, {n_reg['max']})",
        how="ReducedModel.subsystem_table and the region count of the runtime form (bilinear damping, ε = 0.1)",
        criterion="agrees if both have exactly 8", verdict=verdict_count(sum(int(n == 8) for n in n_rows.values()), 2),
        value=float(n_rows["min"]))

    rules_d = {c_.fast_name: c_.rule for c_ in a_priori_rules(sd)}
    expect_d = {"y1": "min", "y2": "min"}
    ctx.claim(
        id="apriori-damping", source="Sect. 4.1, Eqs. (35)–(38)",
        paper="far-field argument for bilinear damping: min is the better choice for y2 (Eq. 35–36) and for y1 (Eq. 38)",
        measured="pwlreduce.reduce.a_priori_rules: " + ", ".join(f"{k_}: {v}" for k_, v in rules_d.items()),
        how="automated far-field argument: sign of ∇(h_s,i⁺ − h_s,i⁻) along the switching direction on the critical manifold",
        criterion="agrees if the rule equals the paper's for both fast states, partly for one",
        verdict=verdict_count(sum(rules_d.get(k_) == v for k_, v in expect_d.items()), 2))
    rules_s = {c_.fast_name: c_.rule for c_ in a_priori_rules(ss)}
    expect_s = {"y1": "min", "y2": "max"}
    ctx.claim(
        id="apriori-stiffness", source="Sect. 5, Eqs. (54)–(56)",
        paper="far-field argument for bilinear stiffness: min is the better choice for y1 (Eq. 54), max for y2 (Eq. 56)",
        measured="pwlreduce.reduce.a_priori_rules: " + ", ".join(f"{k_}: {v}" for k_, v in rules_s.items()),
        how="automated far-field argument (as above)",
        criterion="agrees if the rule equals the paper's for both fast states, partly for one",
        verdict=verdict_count(sum(rules_s.get(k_) == v for k_, v in expect_s.items()), 2))

    # convergence LMI over positive damping coefficients
    vals = ctx.settings.lmi_values
    results = []
    for cp in vals:
        for cm in vals:
            res = check_convergence(bilinear_damping(0.1, c_plus=cp, c_minus=cm))
            results.append((cp, cm, res.feasible, res.margin))
    n_ok = sum(1 for r_ in results if r_[2])
    worst_margin = min(r_[3] for r_ in results)
    ctx.store["lmi"] = results
    ctx.claim(
        id="lmi-damping", source="Sect. 4.2 (after Fig. 8)",
        paper="the LMI yields a common quadratic Lyapunov function for every combination of positive damping coefficients",
        measured=f"CQLF found for {n_ok} of {len(results)} combinations (c⁺, c⁻) ∈ {{{', '.join(_g(v) for v in vals)}}}², "
                 f"ε = 0.1, m = k = R = 1; smallest certified convergence rate {_g(worst_margin)} 1/time",
        how="pwlreduce.convergence.check_convergence (cvxpy LMI, verified certificate) on the full model of each combination",
        criterion="agrees if every combination is feasible, partly if some are (a finite grid cannot prove 'every')",
        verdict=verdict_count(n_ok, len(results)), value=float(n_ok))

    res_s = check_convergence(ss)
    ctx.store["lmi_stiffness"] = res_s
    ctx.claim(
        id="lmi-stiffness", source="Sect. 5 (first paragraph)",
        paper="with bilinear stiffness the convergence property is lost: no common quadratic Lyapunov function",
        measured=f"LMI status at (59), ε = 0.01: {res_s.status} (best rate {_g(res_s.margin)} 1/time; {res_s.message.split(';')[0]})",
        how="pwlreduce.convergence.check_convergence on the full model (pair certificate / dual)",
        criterion="agrees if proven infeasible, partly if inconclusive, disagrees if a CQLF is found",
        verdict={"infeasible": "agrees", "inconclusive": "partly"}.get(res_s.status, "disagrees"),
        value=float(res_s.margin))


# ------------------------------------------------------------------------------------------------
# step 3: Fig. 2 — sliding in the discontinuous ROM
# ------------------------------------------------------------------------------------------------
def _forced_filippov(model, omega, t_end, t_eval):
    """Simulate a runtime model with every switching surface declared a jump surface."""
    from .simulate import simulate

    rt = model.runtime(omega)
    rtj = dataclasses.replace(rt, jumps=np.ones(rt.n_surfaces, dtype=bool), _cache={})
    return simulate(rtj, (0.0, t_end), None, t_eval=t_eval)


def _step_fig02(ctx: _Context) -> None:
    from .checks import JUMP_RTOL, field_jumps
    from .models import bilinear_damping
    from .reduce import build_model
    from .simulate import simulate

    st = ctx.settings
    om = OMEGA_DAMPING
    T = 2 * np.pi / om
    t_end = (st.fig2_transient + st.fig2_shown) * T
    t0w = st.fig2_transient * T
    te = np.linspace(t0w, t_end, st.fig2_shown * st.n_samples + 1)
    sets = {"caption": (0.01, 1.8), "text": (1.8, 0.01)}
    variants = ("full", "discontinuous", "min", "max")
    data: dict[str, Any] = {}
    for name, (cp, cm) in sets.items():
        sysm = bilinear_damping(0.01, c_plus=cp, c_minus=cm)
        runs = {}
        for v in variants:
            model = build_model(sysm, v)
            runs[v] = simulate(model, (0.0, t_end), None, omega=om, t_eval=te)
        jumps = {v: field_jumps(build_model(sysm, v).runtime(om))["max_field_jump"] for v in variants}
        forced = {v: _forced_filippov(build_model(sysm, v), om, t_end, te[::10]) for v in ("full", "min", "max")}
        data[name] = {"c": (cp, cm), "runs": runs, "jumps": jumps, "forced": forced}

    # claims
    for name in sets:
        d = data[name]["runs"]["discontinuous"]
        n_sl = len(d.sliding_intervals)
        per_period = d.sliding_time(t0w, t_end) / st.fig2_shown
        cp, cm = sets[name]
        ctx.claim(
            id=f"fig02-sliding-{name}", source=f"Fig. 2 ({'caption' if name == 'caption' else 'Sect. 2 text'})",
            paper=f"the discontinuous ROM (Eq. 20) slides along Σ = {{x2 = 0}} for finite time intervals "
                  f"(Ω = 0.94, ε = 0.01, c⁺ = {cp:g}, c⁻ = {cm:g} as in the {name})",
            measured=f"{n_sl} sliding intervals in t ∈ [0, {st.fig2_transient + st.fig2_shown}T]; in the window of the "
                     f"figure {_g(per_period)} time units of sliding per forcing period ({_g(100 * per_period / T, 3)} % of T)",
            how="exact event-driven simulation from rest with the Filippov layer (Trajectory.sliding_intervals)",
            criterion="agrees if at least one sliding interval occurs, else disagrees",
            verdict=verdict_count(int(n_sl > 0), 1), value=float(n_sl))

    pc = data["caption"]["runs"]["discontinuous"].sliding_time(t0w, t_end)
    pt = data["text"]["runs"]["discontinuous"].sliding_time(t0w, t_end)
    rel = abs(pc - pt) / max(pc, pt, 1e-300)
    mirror = {}
    for a, b in (("min", "max"), ("max", "min"), ("full", "full"), ("discontinuous", "discontinuous")):
        ya = data["caption"]["runs"][a].y_full[:, :2]
        yb = data["text"]["runs"][b].y_full[:, :2]
        # z -> -z, t -> t + T/2: compare caption at t with -text at t + T/2 (shift by half a period of samples)
        half = st.n_samples // 2
        mirror[a] = float(np.max(np.abs(ya[:-half] + yb[half:])) / np.max(np.abs(ya)))
    identical_params = sets["caption"] == sets["text"]
    mirror_ok = rel <= 1e-6 and max(mirror.values()) <= 1e-3
    ctx.claim(
        id="fig02-parameters", source="Fig. 2 caption vs Sect. 2 text",
        paper="caption: c⁺ = 0.01, c⁻ = 1.8; text: c⁺ = 1.8, c⁻ = 0.01 (the paper contradicts itself)",
        measured=f"both readings slide; steady sliding time per window {_g(pc, 6)} (caption) vs {_g(pt, 6)} (text), "
                 f"relative difference {_g(rel)}; caption(t) = −text(t + T/2) to {_g(max(mirror.values()))} "
                 "(relative, x1 and x2, with min ↔ max): the two systems are mirror images under z → −z, "
                 "t → t + T/2 (r(t + T/2) = −r(t)), so the swap is immaterial",
        how="both parameter sets simulated as in the fig02 rows; sliding time over the figure's window; "
            "mirror test on samples shifted by half a forcing period",
        criterion="agrees if caption and text give the same c±; partly if they differ but the results are mirror "
                  "images (sliding times equal to 1e-6, trajectories to 1e-3); disagrees otherwise",
        verdict="agrees" if identical_params else ("partly" if mirror_ok else "disagrees"), value=rel)

    max_jump = max(v for name in sets for k_, v in data[name]["jumps"].items() if k_ != "discontinuous")
    n_forced = sum(len(tr.sliding_intervals) for name in sets for tr in data[name]["forced"].values())
    kinds: dict[str, int] = {}
    for name in sets:
        for tr in data[name]["forced"].values():
            for e in tr.events:
                kinds[e.kind] = kinds.get(e.kind, 0) + 1
    kinds_txt = ", ".join(f"{n} {k_}" for k_, n in sorted(kinds.items())) or "none"
    disc_jump = min(data[name]["jumps"]["discontinuous"] for name in sets)
    ok_nosl = int(max_jump <= JUMP_RTOL) + int(n_forced == 0)
    ctx.claim(
        id="fig02-no-sliding", source="Sect. 2 (Fig. 2), Sect. 3.2",
        paper="the CPWL full system and the continuous ROMs (min, max) only cross Σ: no sliding",
        measured=f"largest relative jump of the vector field across any switching surface: {_g(max_jump)} "
                 f"(full, min, max; the discontinuous ROM: {_g(disc_jump)}); forced through the Filippov layer with "
                 f"every surface declared a jump surface: {n_forced} sliding intervals; events: {kinds_txt}",
        how="pwlreduce.checks.field_jumps on the runtime forms; simulate() of the runtime forms with jumps=True on "
            "every surface (the Filippov layer then classifies each arrival by the normal components, Eq. 22)",
        criterion=f"agrees if the field jump ≤ {JUMP_RTOL:g} and no sliding interval is found, partly if one holds",
        verdict=verdict_count(ok_nosl, 2), value=float(n_forced))

    errs = {}
    for name in sets:
        runs = data[name]["runs"]
        yf = runs["full"].y_full[:, :2]
        for v in ("discontinuous", "min", "max"):
            e = np.max(np.abs(runs[v].y_full[:, :2] - yf), axis=0) / np.max(np.abs(yf), axis=0)
            errs[name, v] = float(np.max(e))
    ratio = min(errs[n, "discontinuous"] / max(errs[n, "min"], errs[n, "max"]) for n in sets)
    ctx.claim(
        id="fig02-accuracy", source="Fig. 2 caption, Sect. 2",
        paper="the discontinuous ROM does not accurately approximate the full model; the continuous ROMs (min, max) are far more accurate",
        measured="largest relative error of x1, x2 in the window: " + "; ".join(
            f"{n}: disc. {_g(errs[n, 'discontinuous'], 3)}, min {_g(errs[n, 'min'], 3)}, max {_g(errs[n, 'max'], 3)}" for n in sets)
                 + f"; smallest ratio disc./continuous {_g(ratio, 3)}",
        how="max over the window of |x_ROM − x_full| / max |x_full| per slow state (same samples, all from rest)",
        criterion="agrees if the discontinuous ROM's error is ≥ √10 × the continuous ROMs' (half a decade), partly if larger at all",
        verdict=verdict_at_least(ratio, _HALF_DECADE, 1.0), value=ratio)

    # data
    files = []
    for name in sets:
        cols = {"t": te}
        for v in variants:
            y = data[name]["runs"][v].y_full
            cols[f"{v}_x1"] = y[:, 0]
            cols[f"{v}_x2"] = y[:, 1]
        files.append(_write_csv(ctx.data_dir / f"fig02_{name}.csv", cols))
    rows = [(name, a, b) for name in sets for a, b, _ in data[name]["runs"]["discontinuous"].sliding_intervals]
    files.append(_write_csv(ctx.data_dir / "fig02_sliding.csv", {
        "parameters": np.array([r_[0] for r_ in rows], dtype=object).astype(str),
        "t_start": np.array([r_[1] for r_ in rows]), "t_end": np.array([r_[2] for r_ in rows])}))

    # figure: rows = parameter sets, columns = x1, x2
    fig, axes = _figure(11, 6.4, 2, 2, sharex=True)
    for i, name in enumerate(sets):
        runs = data[name]["runs"]
        cp, cm = sets[name]
        for j, state in enumerate(("x1", "x2")):
            ax = axes[i, j]
            for v in ("discontinuous", "min", "max", "full"):
                kw = {"ls": ":", "lw": 2.2} if v == "full" else {}
                _line(ax, runs[v].t, runs[v].y_full[:, j], v, **kw)
            for a, b, _ in runs["discontinuous"].sliding_intervals:
                if b >= t0w and a <= t_end:
                    ax.axvspan(max(a, t0w), min(b, t_end), color=COLORS["discontinuous"], alpha=0.45, lw=0)
            ax.set_ylabel(state)
            ax.set_title(f"({'ab'[j]}{i + 1}) {state}, {name}: c⁺ = {cp:g}, c⁻ = {cm:g}", fontsize=10)
            ax.grid(alpha=0.3)
            if j == 1:
                ax.axhline(0, color="0.5", lw=0.6)
    for ax in axes[-1]:
        ax.set_xlabel("t")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    from matplotlib.patches import Patch

    handles.append(Patch(color=COLORS["discontinuous"], alpha=0.45))
    labels.append("sliding of the discontinuous ROM")
    fig.legend(handles, labels, loc="outside lower center", ncol=5, fontsize=9)
    fig.suptitle(f"Fig. 2 — slow variables, Ω = {om}, ε = 0.01, m = k = R = 1, t ∈ [{st.fig2_transient}T, "
                 f"{st.fig2_transient + st.fig2_shown}T] (from rest)", fontsize=11)
    ctx.save("fig02", fig, "Fig. 2 — sliding of the discontinuous ROM",
             f"Time histories of x1 and x2 of the full model (black dotted), the discontinuous ROM (Eq. 20, yellow; its "
             f"sliding intervals shaded) and the continuous ROMs with min (blue) and max (orange), Ω = 0.94, ε = 0.01, "
             f"m = k = R = 1, after {st.fig2_transient} periods from rest. Top row: c± as in the paper's caption "
             f"(c⁺ = 0.01, c⁻ = 1.8); bottom row: as in its text (c⁺ = 1.8, c⁻ = 0.01).",
             "Time histories showing the sliding behavior in the discontinuous ROM for Ω = 0.94, c⁺ = 0.01, c⁻ = 1.8, "
             "ε = 0.01, m = k = R = 1 (text: c⁺ = 1.8, c⁻ = 0.01).", files)


# ------------------------------------------------------------------------------------------------
# step 4: Figs. 5 and 6 — convergence to the slow manifolds (ε = 0.01)
# ------------------------------------------------------------------------------------------------
def _kink_line(rom, omega: float, t: float, x1r: np.ndarray, x2r: np.ndarray):
    """Points (x1, x2, y1) of the kink h_s,1⁺ = h_s,1⁻ of a matched ROM at time t inside the box x1r × x2r."""
    rt = rom.runtime(omega)
    js = [j for j, name in enumerate(rt.surface_names) if name.startswith("h_s_y1+")]
    if not js:
        return None
    a, b = rt.S_z[js[0]]
    c0 = float(rt.S_phi[js[0]] @ rt.phi(t))
    if abs(b) >= abs(a):  # x2 = −(a x1 + c0)/b
        x1 = np.linspace(x1r.min(), x1r.max(), 200)
        x2 = -(a * x1 + c0) / b
    else:
        x2 = np.linspace(x2r.min(), x2r.max(), 200)
        x1 = -(b * x2 + c0) / a
    ok = (x1 >= x1r.min()) & (x1 <= x1r.max()) & (x2 >= x2r.min()) & (x2 <= x2r.max())
    if not np.any(ok):
        return None
    pts = np.column_stack([x1[ok], x2[ok]])
    y1 = rom.lift(pts, np.full(pts.shape[0], t), omega)[:, 2]
    return np.column_stack([pts, y1])


def _orbit_history(model, orbit, omega, n_periods: int, n_samples: int):
    from .simulate import simulate

    T = 2 * np.pi / omega
    te = np.linspace(0.0, n_periods * T, n_periods * n_samples + 1)
    return simulate(model, (0.0, n_periods * T), orbit.z0, omega=omega, t_eval=te)


def _step_fig05_06(ctx: _Context) -> None:
    from .models import bilinear_damping
    from .periodic import shoot
    from .reduce import build_model
    from .simulate import simulate

    st = ctx.settings
    eps, om = 0.01, OMEGA_DAMPING
    T = 2 * np.pi / om
    sysm = bilinear_damping(eps)
    models = {v: build_model(sysm, v) for v in ("full", "min", "max")}
    rng = np.random.default_rng(st.seed)
    z0 = rng.uniform(-1.0, 1.0, 4)
    t_end = st.fig5_periods * T
    te = np.linspace(0.0, t_end, st.fig5_periods * st.n_samples + 1)
    tr = simulate(models["full"], (0.0, t_end), z0, omega=om, t_eval=te)
    t_star = float(te[-1])
    orbits = {v: shoot(m_, om) for v, m_ in models.items()}
    hist = {v: _orbit_history(models[v], orbits[v], om, 1, st.n_samples) for v in models}

    # the manifolds at t*: y1 = matched h_s,1(x, t*) over the range of the trajectory
    x1r = np.linspace(tr.y_full[:, 0].min(), tr.y_full[:, 0].max(), 31)
    x2r = np.linspace(tr.y_full[:, 1].min(), tr.y_full[:, 1].max(), 31)
    X1, X2 = np.meshgrid(x1r, x2r)
    pts = np.column_stack([X1.ravel(), X2.ravel()])
    tt = np.full(pts.shape[0], t_star)
    Y1 = {v: models[v].lift(pts, tt, om)[:, 2].reshape(X1.shape) for v in ("min", "max")}

    # claims: vicinity of the steady state to the manifolds, ROM orbit accuracy, min vs max
    yf = hist["full"].y_full
    dist = {v: float(np.max(np.abs(yf[:, 2:] - models[v].lift(yf[:, :2], hist["full"].t, om)[:, 2:])) / np.max(np.abs(yf[:, 2:])))
            for v in ("min", "max")}
    worst = max(dist.values())
    ctx.claim(
        id="fig05-vicinity", source="Fig. 5, Sect. 4.2",
        paper="the steady-state solution of the full system lies in the immediate vicinity of the PWL slow manifolds at every time instant (ε = 0.01, Ω = 0.94)",
        measured="max over one period of |y − h_s(x, t)| / max |y| on the full periodic orbit: "
                 + ", ".join(f"{v} manifold {_g(dist[v], 3)}" for v in dist) + f" (ε = {eps:g})",
        how="full periodic orbit by exact shooting, simulated over one period; h_s(x, t) = ReducedModel.lift of its slow states",
        criterion="agrees if ≤ ε, partly if ≤ √10 ε, else disagrees",
        verdict=verdict_at_most(worst, eps, _HALF_DECADE * eps), value=worst)

    xf = hist["full"].y_full[:, :2]
    amp = np.max(np.abs(xf), axis=0)
    err = {v: float(np.max(np.max(np.abs(hist[v].y_full[:, :2] - xf), axis=0) / amp)) for v in ("min", "max")}
    ctx.claim(
        id="fig05-rom-orbit", source="Fig. 5, Sect. 4.2",
        paper="the CPWL ROM converges to a periodic solution which approximates the steady state of the full system very accurately",
        measured="max over one period of |x_ROM − x_full| / max |x_full| (x1, x2): "
                 + ", ".join(f"{v} {_g(err[v], 3)}" for v in err),
        how="periodic orbits of the full model and the ROMs by exact shooting (Floquet-stable: "
            + ", ".join(f"{v} |μ|max = {_g(orbits[v].spectral_radius, 3)}" for v in orbits) + "), compared on one period",
        criterion="agrees if ≤ ε, partly if ≤ √10 ε, else disagrees",
        verdict=verdict_at_most(max(err.values()), eps, _HALF_DECADE * eps), value=max(err.values()))

    dmm = float(np.max(np.max(np.abs(hist["min"].y_full[:, :2] - hist["max"].y_full[:, :2]), axis=0) / amp))
    ctx.claim(
        id="fig05-min-max", source="Fig. 5, Sect. 4.2",
        paper="for ε = 0.01 the difference between the periodic orbits obtained with max and with min is negligible",
        measured=f"max over one period of |x_min − x_max| / max |x_full|: {_g(dmm, 3)}",
        how="the two ROMs' periodic orbits by exact shooting, compared sample by sample",
        criterion="agrees if ≤ ε, partly if ≤ √10 ε, else disagrees",
        verdict=verdict_at_most(dmm, eps, _HALF_DECADE * eps), value=dmm)

    # Fig. 6: fast convergence of y toward the ROMs' reconstruction
    t6 = np.linspace(0.0, st.fig6_t_end, 3001)
    tr6 = simulate(models["full"], (0.0, st.fig6_t_end), z0, omega=om, t_eval=t6)
    rom6 = {v: simulate(models[v], (0.0, st.fig6_t_end), z0[:2], omega=om, t_eval=t6) for v in ("min", "max")}
    d_man = np.linalg.norm(tr6.y_full[:, 2:] - models["min"].lift(tr6.y_full[:, :2], t6, om)[:, 2:], axis=1)
    d_rom = {v: np.linalg.norm(tr6.y_full[:, 2:] - rom6[v].y_full[:, 2:], axis=1) for v in rom6}
    level = d_man[0] * 1e-2
    above = np.nonzero(d_man > level)[0]
    t100 = float(t6[min(above[-1] + 1, t6.size - 1)]) if above.size else float(t6[1])
    sigma_f = math.log(100.0) / t100
    rtm = models["min"].runtime(om)
    sigma_s = float(min(-np.max(np.linalg.eigvals(M).real) for M in rtm.M))
    ratio = sigma_f / sigma_s
    ctx.claim(
        id="fig06-fast", source="Fig. 6, Sect. 4.2",
        paper="the fast coordinates y1, y2 of the full trajectory converge exponentially fast toward the reduced dynamics",
        measured=f"distance |y − h_s(x, t)| falls by 100× within t = {_g(t100, 3)} (from {_g(d_man[0], 3)}): rate "
                 f"{_g(sigma_f, 3)} 1/time, against the slowest decay rate of the ROM's slow dynamics {_g(sigma_s, 3)} "
                 f"1/time: ratio {_g(ratio, 3)} (1/ε = {1 / eps:g})",
        how="exact simulation of the full model from the random initial point z0 = ("
            + ", ".join(_g(v, 3) for v in z0) + "); h_s = min-matched manifold (ReducedModel.lift); slow rate = "
            "min over the ROM's regions of −max Re λ(M_r)",
        criterion="agrees if the fast rate is ≥ 10 × the slow rate (an order of magnitude), partly if faster at all",
        verdict=verdict_at_least(ratio, 10.0, 1.0), value=ratio)

    # data
    files5 = [
        _write_csv(ctx.data_dir / "fig05_trajectory.csv", {"t": tr.t, **{n: tr.y_full[:, i] for i, n in enumerate(tr.output_names)}}),
        _write_csv(ctx.data_dir / "fig05_manifolds.csv", {"x1": X1.ravel(), "x2": X2.ravel(), "y1_min": Y1["min"].ravel(),
                                                          "y1_max": Y1["max"].ravel(), "t_star": np.full(X1.size, t_star)}),
        _write_csv(ctx.data_dir / "fig05_orbits.csv", {"t": hist["full"].t, **{f"{v}_{n}": hist[v].y_full[:, i]
                                                          for v in hist for i, n in enumerate(("x1", "x2", "y1", "y2"))}}),
    ]
    files6 = [_write_csv(ctx.data_dir / "fig06.csv", {
        "t": t6, "full_y1": tr6.y_full[:, 2], "full_y2": tr6.y_full[:, 3],
        "min_y1": rom6["min"].y_full[:, 2], "min_y2": rom6["min"].y_full[:, 3],
        "max_y1": rom6["max"].y_full[:, 2], "max_y2": rom6["max"].y_full[:, 3],
        "dist_manifold_min": d_man, "dist_rom_min": d_rom["min"], "dist_rom_max": d_rom["max"]})]

    # Fig. 5 (3-D)
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    fig = Figure(figsize=(8.6, 7.0), layout="constrained")
    ax = fig.add_subplot(projection="3d")
    ax.plot_surface(X1, X2, Y1["max"], color="hotpink", alpha=0.35, lw=0, antialiased=True)
    ax.plot_surface(X1, X2, Y1["min"], color="deepskyblue", alpha=0.35, lw=0, antialiased=True)
    ax.plot(tr.y_full[:, 0], tr.y_full[:, 1], tr.y_full[:, 2], "k--", lw=0.7)
    yo = hist["min"].y_full
    ax.plot(yo[:, 0], yo[:, 1], yo[:, 2], color="red", lw=2.2)
    ax.scatter([tr.y_full[-1, 0]], [tr.y_full[-1, 1]], [tr.y_full[-1, 2]], color="k", s=40, depthshade=False)
    kink = _kink_line(models["min"], om, t_star, x1r, x2r)
    if kink is not None:
        ax.plot(*kink.T, color="purple", lw=2.0)
    ax.set_xlabel("x1")
    ax.set_ylabel("x2")
    ax.set_zlabel("y1")
    ax.view_init(elev=18, azim=-40)
    handles = [Line2D([], [], color="k", ls="--", lw=0.8), Line2D([], [], color="k", marker="o", ls="none"),
               Line2D([], [], color="red", lw=2.2), Patch(color="deepskyblue", alpha=0.5), Patch(color="hotpink", alpha=0.5),
               Line2D([], [], color="purple", lw=2.0)]
    labels = ["full trajectory from a random point", f"full state at t* = {t_star:.4g}", "periodic orbit of the CPWL ROM (min)",
              "PWL slow manifold at t*, min", "PWL slow manifold at t*, max", "kink: h_s,1⁺ = h_s,1⁻ at t*"]
    fig.legend(handles, labels, loc="outside lower center", ncol=2, fontsize=9)
    fig.suptitle(f"Fig. 5 — projection on (x1, x2, y1), ε = {eps:g}, Ω = {om}", fontsize=11)
    ctx.save("fig05", fig, "Fig. 5 — trajectory and the PWL slow manifolds",
             f"Full trajectory (dashed) from the random initial point z0 = ({', '.join(_g(v, 3) for v in z0)}) over "
             f"{st.fig5_periods} forcing periods, its state at t* (black dot), the instantaneous PWL slow manifolds "
             "y1 = min/max(h_s,1⁺, h_s,1⁻)(x, t*) (sky blue: min, pink: max) and the periodic orbit of the min-matched "
             f"CPWL ROM (red), parameters (42), ε = {eps:g}, Ω = {om}.",
             "Instantaneous projection of the four-dimensional dynamics in the three-dimensional space (x1, x2, y1) of "
             "the computed PWL time-dependent manifolds (here depicted for t = t*) for ε = 0.01 and Ω = 0.94.", files5)

    # Fig. 6
    fig, axes = _figure(9.5, 7.2, 3, 1, sharex=True)
    for i, state in enumerate(("y1", "y2")):
        ax = axes[i, 0]
        _line(ax, t6, tr6.y_full[:, 2 + i], "full")
        _line(ax, t6, rom6["min"].y_full[:, 2 + i], "min", label="reconstruction by the CPWL ROM (min)")
        _line(ax, t6, rom6["max"].y_full[:, 2 + i], "max", label="reconstruction by the CPWL ROM (max)")
        ax.set_ylabel(state)
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=9, loc="upper right")
    ax = axes[2, 0]
    ax.semilogy(t6, d_man, color="k", lw=1.5, label="|y − h_s(x, t)| along the full trajectory (min manifold)")
    ax.semilogy(t6, d_rom["min"], color=COLORS["min"], ls="--", lw=1.2, label="|y_full − y_ROM,min|")
    ax.semilogy(t6, d_rom["max"], color=COLORS["max"], ls="-.", lw=1.2, label="|y_full − y_ROM,max|")
    ax.set_ylabel("distance")
    ax.set_xlabel("t")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8, loc="upper right")
    fig.suptitle(f"Fig. 6 — fast convergence of y1, y2, ε = {eps:g}, Ω = {om}", fontsize=11)
    ctx.save("fig06", fig, "Fig. 6 — fast convergence of the fast variables",
             "y1 and y2 along the full trajectory of Fig. 5 (black) and as reconstructed by the CPWL ROMs started from "
             "the same slow state (blue: min, orange: max); bottom: the distances on a log scale.",
             "Fast convergence of the fast coordinates y1 and y2 along the full trajectory toward the same coordinates "
             "along the continuous PWL reduced systems with ε = 0.01, Ω = 0.94.", files6)


# ------------------------------------------------------------------------------------------------
# step 5: Fig. 7 — FRCs with bilinear damping (ε = 0.1)
# ------------------------------------------------------------------------------------------------
def _step_fig07(ctx: _Context) -> None:
    from .convergence import check_convergence
    from .frc import write_frc
    from .models import bilinear_damping
    from .reduce import build_model

    st = ctx.settings
    eps = 0.1
    sysm = bilinear_damping(eps)
    sweeps = {}
    for v in ("full", "min", "max"):
        sweeps[v], used = _sweep(ctx, sysm, v, st.damping_grid, "Fig. 7")
        write_frc(sweeps[v], ctx.data_dir / f"frc_damping_{v}.csv")
    ctx.store["fig07"] = sweeps
    om = sweeps["full"].omega
    amp = {(v, s): _abs_max(sweeps[v], s) for v in sweeps for s in ("x1", "x2")}

    # accuracy over the whole FRC
    rel = {(v, s): float(np.max(np.abs(amp[v, s] - amp["full", s]) / amp["full", s])) for v in ("min", "max") for s in ("x1", "x2")}
    worst = max(rel.values())
    ctx.claim(
        id="fig07-accuracy", source="Fig. 7, Sect. 4.2",
        paper="the reduced models capture the forced response of the full system with a great accuracy (ε = 0.1)",
        measured="largest relative error of max |x1| and max |x2| over the grid: "
                 + ", ".join(f"{v} {s}: {_g(rel[v, s], 3)}" for (v, s) in rel),
        how=f"sweep-up on Ω = {st.damping_grid} ({st.periods} + {st.record} periods per frequency, exact period map)",
        criterion="agrees if ≤ ε, partly if ≤ √10 ε, else disagrees",
        verdict=verdict_at_most(worst, eps, _HALF_DECADE * eps), value=worst)

    peaks = {(v, s): _window_peak(om, amp[v, s], -np.inf, np.inf) for v in sweeps for s in ("x1", "x2")}
    perr = {(v, s): (peaks[v, s][1] - peaks["full", s][1]) / peaks["full", s][1] for v in ("min", "max") for s in ("x1", "x2")}
    better = sum(abs(perr["max", s]) < abs(perr["min", s]) for s in ("x1", "x2"))
    ctx.store["fig07_peaks"] = (peaks, perr)
    ctx.claim(
        id="fig07-peaks", source="Figs. 7–8, Sect. 4.2",
        paper="with ε = 0.1 the ROM with max gives a slightly better agreement than min with the peak amplitudes of the slow variables around the main resonance",
        measured="peak of max |x1| / max |x2| over Ω: " + "; ".join(
            f"{s}: full {_g(peaks['full', s][1])} at Ω = {_g(peaks['full', s][0], 3)}, min {_g(peaks['min', s][1])} "
            f"({100 * perr['min', s]:+.2f} %), max {_g(peaks['max', s][1])} ({100 * perr['max', s]:+.2f} %)" for s in ("x1", "x2")),
        how="largest value of each FRC of Fig. 7 on the sweep grid",
        criterion="agrees if |error| of max < |error| of min for both x1 and x2, partly for one, disagrees for none",
        verdict=verdict_count(better, 2), value=float(better))

    lmi = check_convergence(sysm)
    n_p1 = {v: int(np.sum(sweeps[v].period == 1)) for v in sweeps}
    n_locmax = _local_maxima(amp["full", "x1"])
    specials: list = []
    if st.damping_continuation:
        from .continuation import continuation

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            cres = continuation(build_model(sysm, "full"), (float(om.min()), float(om.max())), progress=False)
        specials = [s_ for s_ in cres.special_points if s_.kind in ("fold", "pd", "ns", "bp")]
        cont_txt = f"continuation over [{_g(om.min(), 3)}, {_g(om.max(), 3)}]: {len(specials)} fold/period-doubling/Neimark–Sacker/branch points, all orbits stable: {bool(cres.stable.all())}"
        cont_ok = int(not specials and bool(cres.stable.all()))
    else:
        cont_txt = "continuation: skipped in quick mode"
        cont_ok = 1
    checks = [lmi.feasible, all(n == len(om) for n in n_p1.values()), n_locmax == 1, bool(cont_ok)]
    ctx.claim(
        id="fig07-no-nonlinear-resonance", source="Fig. 7, Sect. 4.2",
        paper="the bilinear-damping system is convergent (a CQLF exists): a unique period-1 steady state, an FRC like a linear system's, no super- or subharmonic resonances",
        measured=f"LMI at ε = 0.1: {lmi.status} (certified rate {_g(lmi.margin, 3)} 1/time); period-1 responses on "
                 + ", ".join(f"{v} {n_p1[v]}/{len(om)}" for v in n_p1) + f" grid frequencies; local maxima of the full "
                 f"model's max |x1|(Ω): {n_locmax}; {cont_txt}",
        how="pwlreduce.convergence.check_convergence; period detection of the sweeps; pseudo-arclength continuation with bifurcation detection",
        criterion="agrees if all four checks hold (CQLF, period 1 everywhere, one peak, no bifurcation), partly if some do",
        verdict=verdict_count(sum(map(bool, checks)), len(checks)), value=float(lmi.margin))

    # data and figures
    files = {}
    for key, s in (("fig07a", "x1"), ("fig07b", "x2")):
        cols = {"omega": om}
        for v in sweeps:
            cols[f"{v}_max_abs_{s}"] = amp[v, s]
            cols[f"{v}_period"] = sweeps[v].period
        files[key] = [_write_csv(ctx.data_dir / f"{key}.csv", cols)] + [ctx.data_dir / f"frc_damping_{v}.csv" for v in sweeps]
    for key, s, what in (("fig07a", "x1", "car displacement"), ("fig07b", "x2", "car velocity")):
        fig, axes = _figure(7.6, 5.0)
        ax = axes[0, 0]
        for v in ("full", "min", "max"):
            _line(ax, om, amp[v, s], v)
        ax.set_xlabel("Ω [rad/s]")
        ax.set_ylabel(f"max |{s}|")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=9, loc="upper left")
        # zoom on the peak
        wf, uf = peaks["full", s]
        ins = ax.inset_axes([0.68, 0.47, 0.30, 0.36])
        sel = np.abs(om - wf) <= 0.08
        for v in ("full", "min", "max"):
            _line(ins, om[sel], amp[v, s][sel], v)
        ins.tick_params(labelsize=7)
        ins.grid(alpha=0.3)
        ins.set_title("peak", fontsize=8)
        ax.set_title(f"Fig. 7{key[-1]} — maximal {what}, bilinear damping, ε = {eps:g}", fontsize=11)
        ctx.save(key, fig, f"Fig. 7{key[-1]} — FRC of the maximal {what}",
                 f"Sweep-up FRC (Ω = {st.damping_grid}, {st.periods} + {st.record} periods per frequency) of max |{s}| "
                 f"for the full model (black), the CPWL ROMs with min (blue) and max (orange), parameters (42), ε = {eps:g}; "
                 "inset: the peak.",
                 f"Frequency-response curves of the quarter car model with bilinear damping for ε = 0.1. "
                 f"{'a Maximal car displacement' if s == 'x1' else 'b Maximal car velocity'}.", files[key])


# ------------------------------------------------------------------------------------------------
# step 6: Figs. 8 and 9 — time histories at Ω = 0.94 (ε = 0.1)
# ------------------------------------------------------------------------------------------------
def _step_fig08_09(ctx: _Context) -> None:
    from .models import bilinear_damping
    from .periodic import shoot
    from .reduce import build_model

    st = ctx.settings
    eps, om = 0.1, OMEGA_DAMPING
    sysm = bilinear_damping(eps)
    models = {v: build_model(sysm, v) for v in ("full", "min", "max")}
    orbits = {v: shoot(m_, om) for v, m_ in models.items()}
    hist = {v: _orbit_history(models[v], orbits[v], om, 2, st.n_samples) for v in models}
    t = hist["full"].t
    yf = hist["full"].y_full
    n1 = st.n_samples + 1  # one period of samples for the error measures
    rms = {(v, i): float(np.sqrt(np.mean((hist[v].y_full[:n1, i] - yf[:n1, i]) ** 2)) / np.max(np.abs(yf[:n1, i])))
           for v in ("min", "max") for i in range(4)}
    names = ("x1", "x2", "y1", "y2")
    better_slow = sum(rms["max", i] < rms["min", i] for i in (0, 1))
    ctx.claim(
        id="fig08-slow", source="Fig. 8, Sect. 4.2",
        paper="at the main resonance (Ω = 0.94, ε = 0.1) the ROM with max approximates the slow variables slightly better than min",
        measured="relative RMS error over one steady period: " + "; ".join(
            f"{names[i]}: min {_g(rms['min', i], 3)}, max {_g(rms['max', i], 3)}" for i in (0, 1)),
        how="steady states by exact shooting (full, min, max), sampled on one forcing period; RMS(x_ROM − x_full) / max |x_full|",
        criterion="agrees if max's error < min's for both x1 and x2, partly for one, disagrees for none",
        verdict=verdict_count(better_slow, 2), value=float(better_slow))
    better_fast = sum(rms["min", i] < rms["max", i] for i in (2, 3))
    ctx.claim(
        id="fig09-fast", source="Fig. 9, Sect. 4.2",
        paper="min gives the better overall reconstruction of the fast variables y1 and y2 (Ω = 0.94, ε = 0.1)",
        measured="relative RMS error over one steady period: " + "; ".join(
            f"{names[i]}: min {_g(rms['min', i], 3)}, max {_g(rms['max', i], 3)}" for i in (2, 3)),
        how="as for Fig. 8, on the reconstructed fast states (ReducedModel lift)",
        criterion="agrees if min's error < max's for both y1 and y2, partly for one, disagrees for none",
        verdict=verdict_count(better_fast, 2), value=float(better_fast))

    cols = {"t": t}
    for v in hist:
        for i, n in enumerate(names):
            cols[f"{v}_{n}"] = hist[v].y_full[:, i]
    f8 = [_write_csv(ctx.data_dir / "fig08.csv", {k_: v_ for k_, v_ in cols.items() if k_ == "t" or k_[-2:] in ("x1", "x2")})]
    f9 = [_write_csv(ctx.data_dir / "fig09.csv", {k_: v_ for k_, v_ in cols.items() if k_ == "t" or k_[-2:] in ("y1", "y2")})]
    for key, idx, what, files in (("fig08", (0, 1), "slow", f8), ("fig09", (2, 3), "fast", f9)):
        fig, axes = _figure(9.0, 6.0, 2, 1, sharex=True)
        for row, i in enumerate(idx):
            ax = axes[row, 0]
            for v in ("full", "min", "max"):
                _line(ax, t, hist[v].y_full[:, i], v)
            ax.set_ylabel(names[i])
            ax.grid(alpha=0.3)
        axes[-1, 0].set_xlabel("t")
        axes[0, 0].legend(fontsize=9, loc="upper right")
        fig.suptitle(f"Fig. {key[-1]} — {what} variables at Ω = {om}, ε = {eps:g} (steady state, two periods)", fontsize=11)
        ctx.save(key, fig, f"Fig. {key[-1]} — time histories of the {what} variables",
                 f"Steady-state time histories (two forcing periods, phase 0 at t = 0) of {names[idx[0]]} and "
                 f"{names[idx[1]]} for the full model (black) and the CPWL ROMs with min (blue) and max (orange), "
                 f"parameters (42), ε = {eps:g}, Ω = {om}" + ("; for the ROMs the fast variables are reconstructed by the lift." if what == "fast" else "."),
                 f"Time histories of the {what} variables for Ω = 0.94 and ε = 0.1 (the same legend as in Fig. 7).", files)


# ------------------------------------------------------------------------------------------------
# step 7: Fig. 11 — FRCs with bilinear stiffness (ε = 0.01)
# ------------------------------------------------------------------------------------------------
def _step_fig11(ctx: _Context) -> None:
    from .continuation import continuation
    from .errors import TooManyEventsError
    from .frc import frc_error, write_frc
    from .models import bilinear_stiffness
    from .reduce import build_model

    st = ctx.settings
    eps = 0.01
    sysm = bilinear_stiffness(eps)
    variants = ("full", "critical", "min", "max")
    sweeps, used = {}, {}
    for v in variants:
        sweeps[v], used[v] = _sweep(ctx, sysm, v, st.stiffness_grid, "Fig. 11")
        write_frc(sweeps[v], ctx.data_dir / f"frc_stiffness_{v}.csv")
    ctx.store["fig11"] = sweeps
    ctx.store["fig11_used"] = used
    om = sweeps["full"].omega
    u = {v: sweeps[v].maxima[:, 0] for v in variants}
    E = {v: frc_error(sweeps["full"], sweeps[v], "x1")["E"].values for v in ("critical", "min", "max")}

    # continuation near the subharmonic onset: period doublings
    pd = {}
    for v in variants:
        model = build_model(sysm, v)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                cres = continuation(model, st.continuation_span, progress=False)
        except TooManyEventsError:
            alt = _non_feedback_rules(sysm, v)
            if alt is None:
                raise
            ctx.note(f"Fig. 11: continuation of the '{v}' ROM stopped with TooManyEventsError; rerun with the "
                     f"equivalent rules {alt} (same slow dynamics).")
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                cres = continuation(build_model(sysm, alt), st.continuation_span, progress=False)
        pds = [s_.omega for s_ in cres.special_points if s_.kind == "pd" and s_.n_periods == 1]
        pd[v] = min(pds) if pds else float("nan")
    ctx.store["fig11_pd"] = pd

    # resonance peaks: the main one is the global maximum of the full model's FRC; the super- and
    # subharmonic ones are the highest local maxima below 0.75 Ω_main and above 1.5 Ω_main
    main_w = float(om[int(np.argmax(u["full"]))])
    windows = {"super": (float(om.min()), 0.75 * main_w, 0.58), "main": (float(om.min()), float(om.max()), 1.09),
               "sub": (1.5 * main_w, float(om.max()), 2.31)}
    peaks = {(v, w): _window_peak(om, u[v], lo, hi, local=(w != "main")) for v in variants for w, (lo, hi, _) in windows.items()}
    kp, km = sysm.params["k_plus"], sysm.params["k_minus"]
    mm = sysm.params["m"]
    w_b = 2.0 / (1.0 / math.sqrt(kp / mm) + 1.0 / math.sqrt(km / mm))
    names = {"super": "superharmonic", "main": "main", "sub": "subharmonic"}
    for w, (lo, hi, paper_w) in windows.items():
        wf, uf = peaks["full", w]
        extra = ""
        if w == "main":
            extra = (f"; the bilinear natural frequency of the slow oscillator, 2/(1/ω⁺ + 1/ω⁻) with ω± = √(k±/m), is "
                     f"{_g(w_b)} (the superharmonic and subharmonic peaks sit near ω_b/2 = {_g(w_b / 2, 3)} and "
                     f"2ω_b = {_g(2 * w_b, 3)}), so 1.09 is inconsistent with the paper's own 0.58 and 2.31")
        ctx.claim(
            id=f"fig11-{w}", source="Fig. 11a, Sect. 5",
            paper=f"{names[w]} resonance peak of the full system around Ω = {paper_w} rad/s",
            measured=f"peak of max x1 (full model) at Ω = {_g(wf, 4)} (max x1 = {_g(uf)}), Δ = {wf - paper_w:+.3f}{extra}",
            how=f"full model's sweep-up (Ω = {st.stiffness_grid}, {st.periods} + {st.record} periods): "
                + ("the global maximum of max x1" if w == "main" else
                   f"the highest local maximum of max x1 {'below 0.75' if w == 'super' else 'above 1.5'} × the main "
                   f"resonance frequency (Ω ∈ [{_g(lo, 3)}, {_g(hi, 3)}])"),
            criterion=f"agrees if |Δ| ≤ {FREQ_AGREE}, partly if ≤ {FREQ_PARTLY}, else disagrees",
            verdict=verdict_close(wf, paper_w, FREQ_AGREE, FREQ_PARTLY), value=wf)
    ok = 0
    parts = []
    for v in ("min", "max"):
        for w in windows:
            dw = peaks[v, w][0] - peaks["full", w][0]
            du = (peaks[v, w][1] - peaks["full", w][1]) / peaks["full", w][1]
            parts.append(f"{v} {names[w][:5]}.: ΔΩ = {dw:+.2f}, Δu/u = {100 * du:+.2f} %")
            ok += int(abs(dw) <= FREQ_AGREE and abs(du) <= eps)
    part_ok = sum(int(abs(peaks[v, w][0] - peaks["full", w][0]) <= FREQ_PARTLY and
                      abs((peaks[v, w][1] - peaks["full", w][1]) / peaks["full", w][1]) <= _HALF_DECADE * eps)
                  for v in ("min", "max") for w in windows)
    ctx.claim(
        id="fig11-rom-peaks", source="Fig. 11a, Sect. 5",
        paper="the main, super- and subharmonic resonance peaks are approximated accurately by the CPWL ROMs using max and min",
        measured="; ".join(parts),
        how="the peaks of the ROMs' sweeps in the same windows as the full model's",
        criterion=f"agrees if all six peaks have |ΔΩ| ≤ {FREQ_AGREE} and |Δu/u| ≤ ε; partly if all are within "
                  f"{FREQ_PARTLY} and √10 ε; else disagrees",
        verdict="agrees" if ok == 6 else ("partly" if part_ok == 6 else "disagrees"), value=float(ok))

    win = (om >= 1.9) & (om <= 2.4)
    epk = {v: float(om[win][int(np.nanargmax(np.abs(E[v][win])))]) for v in ("min", "max")}
    ctx.claim(
        id="fig11-error-peak", source="Fig. 11b, Sect. 5",
        paper="small peaks in the errors of the CPWL ROMs at Ω = 2.11 rad/s",
        measured="largest |E(Ω)| in [1.9, 2.4] at Ω = " + ", ".join(
            f"{_g(epk[v], 4)} ({v}, E = {_g(E[v][np.argmin(np.abs(om - epk[v]))], 3)})" for v in epk),
        how=f"E(Ω) = (u − ũ)/u of Eq. (60) with u = max x1 over the recorded window of the sweeps (pwlreduce.frc.frc_error)",
        criterion=f"agrees if both within {FREQ_AGREE} of 2.11, partly if within {FREQ_PARTLY}, else disagrees",
        verdict=max((verdict_close(epk[v], 2.11, FREQ_AGREE, FREQ_PARTLY) for v in epk), key=VERDICTS.index),
        value=epk["min"])

    def onset(res) -> float:
        p = res.period
        for i in range(p.size - 2):
            if p[i] == p[i + 1] == p[i + 2] == 2:
                return float(res.omega[i])
        return float("nan")

    ons = {v: onset(sweeps[v]) for v in variants}
    dpd = {v: pd[v] - pd["full"] for v in ("min", "max")}
    shift_v = [verdict_shift(dpd[v], FREQ_AGREE, FREQ_PARTLY) for v in dpd]
    ctx.claim(
        id="fig11-onset", source="Fig. 11b, Sect. 5",
        paper="the error peaks come from a slightly shifted onset of the subharmonic solution branch in the ROMs compared with the full system",
        measured="period doubling (onset of the period-2 branch) by continuation: " + ", ".join(
            f"{v} {_g(pd[v], 5)}" for v in variants) + "; shift of min " + f"{dpd['min']:+.4f}, max {dpd['max']:+.4f}; "
                 "first of three consecutive period-2 responses in the sweeps: " + ", ".join(f"{v} {_g(ons[v], 4)}" for v in variants),
        how=f"pseudo-arclength continuation of the period-1 orbits over Ω ∈ [{st.continuation_span[0]}, {st.continuation_span[1]}] "
            "with period-doubling detection (det(Φ + I) = 0, located by bisection); sweep period detection",
        criterion=f"agrees if both ROMs' onsets are shifted by 0 < |Δ| ≤ {FREQ_AGREE}, partly if ≤ {FREQ_PARTLY}, else disagrees",
        verdict=max(shift_v, key=VERDICTS.index), value=dpd["min"])

    excl = np.abs(om - pd["full"]) <= 0.05 if math.isfinite(pd["full"]) else np.zeros(om.size, bool)
    stats = {v: (float(np.nanmax(np.abs(E[v][~excl]))), float(np.nanmedian(np.abs(E[v][~excl])))) for v in E}
    worst_max = max(stats[v][0] for v in ("min", "max"))
    worst_med = max(stats[v][1] for v in ("min", "max"))
    v_err = "agrees" if worst_max <= _HALF_DECADE * eps else ("partly" if worst_med <= _HALF_DECADE * eps else "disagrees")
    ctx.claim(
        id="fig11-error-size", source="Fig. 11b, Sect. 5",
        paper="otherwise the errors of the CPWL ROMs are of the order of ε (read as: |E(Ω)| ≲ ε = 0.01 away from the onset)",
        measured="away from the onset (|Ω − Ω_PD,full| > 0.05): " + "; ".join(
            f"{v}: max |E| = {_g(stats[v][0], 3)} ({_g(stats[v][0] / eps, 3)} ε), median {_g(stats[v][1], 3)} "
            f"({_g(stats[v][1] / eps, 3)} ε)" for v in ("min", "max")),
        how="E(Ω) of Eq. (60) on the sweep grid, frequencies within 0.05 of the full model's period doubling excluded",
        criterion="agrees if max |E| ≤ √10 ε (of order ε: within half a decade), partly if the median is, else disagrees",
        verdict=v_err, value=worst_max)

    n_better = sum(stats[v][1] < stats["critical"][1] for v in ("min", "max"))
    ctx.claim(
        id="fig11-critical", source="Fig. 11b, Sect. 5",
        paper="the ROMs on the slow half-manifolds are more accurate than the reduction along the critical manifold",
        measured="median |E| away from the onset: " + ", ".join(f"{v} {_g(stats[v][1], 3)}" for v in ("critical", "min", "max"))
                 + "; mean |E| over the whole grid: " + ", ".join(f"{v} {_g(np.nanmean(np.abs(E[v])), 3)}" for v in E),
        how="E(Ω) of Eq. (60) of the critical (Eq. 48), min and max ROMs (Eq. 57–58)",
        criterion="agrees if both min and max have a smaller median |E| than the critical ROM, partly if one does",
        verdict=verdict_count(n_better, 2), value=stats["critical"][1] / max(stats["min"][1], stats["max"][1]))

    # the order in ε of the errors: median |E| below the subharmonic onset at several ε
    step = st.stiffness_grid.split(":")[2]
    below = om <= 2.0 + 1e-9
    med = {0.01: {v: float(np.nanmedian(np.abs(E[v][below]))) for v in E}}
    for e2 in st.eps_scaling:
        s2 = bilinear_stiffness(e2)
        sw2 = {v: _sweep(ctx, s2, v, f"0.3:2.0:{step}", f"E(Ω) at ε = {e2:g}")[0] for v in variants}
        med[e2] = {v: float(np.nanmedian(np.abs(frc_error(sw2["full"], sw2[v], "x1")["E"].values))) for v in E}
    eps_list = sorted(med)
    slope = {v: float(np.polyfit(np.log(eps_list), np.log([med[e_][v] for e_ in eps_list]), 1)[0]) for v in E}
    ctx.store["fig11_scaling"] = (med, slope)
    _write_csv(ctx.data_dir / "fig11b_eps_scaling.csv", {
        "eps": np.array(eps_list), **{f"median_abs_E_{v}": np.array([med[e_][v] for e_ in eps_list]) for v in E}})
    n_first = sum(slope[v] >= 0.75 for v in ("min", "max"))
    ctx.claim(
        id="fig11-error-order", source="Fig. 11b, Sect. 5",
        paper="the errors of the CPWL ROMs are of order ε",
        measured="median |E(Ω)| on Ω ∈ [0.3, 2.0] (below the subharmonic onset): " + "; ".join(
            f"ε = {e_:g}: " + ", ".join(f"{v} {_g(med[e_][v], 3)}" for v in ("min", "max", "critical")) for e_ in eps_list)
                 + "; fitted exponent p of median |E| ∝ ε^p: " + ", ".join(f"{v} {slope[v]:.2f}" for v in ("min", "max", "critical")),
        how="sweep-ups of the full model and the ROMs of the bilinear-stiffness oscillator (59) at each ε on the grid "
            f"step {step}, E(Ω) of Eq. (60), least-squares slope of log median |E| against log ε",
        criterion="agrees if p ≥ 0.75 for both min and max (the errors fall at least linearly with ε), partly for one",
        verdict=verdict_count(n_first, 2), value=min(slope["min"], slope["max"]))

    # data
    cols = {"omega": om}
    for v in variants:
        cols[f"{v}_max_x1"] = u[v]
        cols[f"{v}_period"] = sweeps[v].period
    f11a = [_write_csv(ctx.data_dir / "fig11a.csv", cols),
            _write_csv(ctx.data_dir / "fig11a_period_doubling.csv",
                       {"model": np.array(list(pd), dtype=str), "omega_pd": np.array([pd[v] for v in pd])})]
    f11a += [ctx.data_dir / f"frc_stiffness_{v}.csv" for v in variants]
    f11b = [_write_csv(ctx.data_dir / "fig11b.csv", {"omega": om, **{f"E_{v}": E[v] for v in E}}),
            ctx.data_dir / "fig11b_eps_scaling.csv"]

    fig, axes = _figure(8.6, 5.4)
    ax = axes[0, 0]
    p2 = sweeps["full"].period == 2
    if np.any(p2):
        ax.axvspan(float(om[p2].min()), float(om[p2].max()), color="0.85", lw=0, label="period-2 response (full)")
    for v in ("critical", "min", "max", "full"):
        _line(ax, om, u[v], v)
    for v in variants:
        if math.isfinite(pd[v]):
            ax.axvline(pd[v], color=COLORS[v], lw=0.8, ls=":")
    ax.set_yscale("log")
    ax.set_ylim(top=3.0 * float(np.max(u["full"])))
    ax.set_xlabel("Ω [rad/s]")
    ax.set_ylabel("max x1 over one period")
    zoom = (om >= 2.0) & (om <= 2.45)
    if np.any(zoom):
        ins = ax.inset_axes([0.40, 0.06, 0.33, 0.36])
        for v in ("critical", "min", "max", "full"):
            _line(ins, om[zoom], u[v][zoom], v)
        ins.tick_params(labelsize=7)
        ins.grid(alpha=0.3)
        ins.set_title("subharmonic onset and peak (linear scale)", fontsize=7.5)
    ax.grid(alpha=0.3, which="both")
    for w in windows:
        wf, uf = peaks["full", w]
        ax.annotate(f"{names[w]}\nΩ = {wf:.2f}", (wf, uf), textcoords="offset points", xytext=(0, 8), ha="center", fontsize=8)
    ax.legend(fontsize=8.5, loc="lower right")
    ax.set_title(f"Fig. 11a — sweep-up FRC, bilinear stiffness, ε = {eps:g} (dotted: period doublings)", fontsize=10.5)
    ctx.save("fig11a", fig, "Fig. 11a — FRC with bilinear stiffness",
             f"Sweep-up FRC (Ω = {st.stiffness_grid}, {st.periods} + {st.record} periods per frequency) of max x1 for the full "
             "model (black), the critical-manifold ROM (green) and the CPWL ROMs with min (blue) and max (orange), "
             f"parameters (59), ε = {eps:g}; log scale; grey: period-2 responses of the full model; dotted verticals: "
             "period doublings found by continuation.",
             "Frequency-response curve of the harmonically forced 2-DOF oscillator with bilinear stiffness with the "
             "parameter setting (59): a maximum amplitude of x1.", f11a)

    fig, axes = _figure(8.6, 4.8)
    ax = axes[0, 0]
    for v in ("critical", "min", "max"):
        _line(ax, om, E[v], v)
    ax.axhline(0, color="0.4", lw=0.6)
    if math.isfinite(pd["full"]):
        ax.axvline(pd["full"], color="k", lw=0.8, ls=":", label=f"period doubling of the full model, Ω = {pd['full']:.3f}")
    ax.set_xlabel("Ω [rad/s]")
    ax.set_ylabel("E(Ω) = (u − ũ)/u")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8.5, loc="lower left")
    ax.set_title(f"Fig. 11b — relative error of max x1 (Eq. 60), ε = {eps:g}", fontsize=10.5)
    ctx.save("fig11b", fig, "Fig. 11b — errors E(Ω)",
             "Relative error E(Ω) of Eq. (60) of the maximal x1 of the critical-manifold ROM (green) and the CPWL ROMs "
             "with min (blue) and max (orange) against the full model, on the sweep-up of Fig. 11a.",
             "Frequency-response curve … with the parameter setting (59): b errors E(Ω) of the ROMs.", f11b)


# ------------------------------------------------------------------------------------------------
# step 8: Fig. 12 — time histories at Ω = 2.31
# ------------------------------------------------------------------------------------------------
def _step_fig12(ctx: _Context) -> None:
    from .models import bilinear_stiffness
    from .periodic import shoot
    from .reduce import build_model
    from .simulate import simulate

    st = ctx.settings
    eps, om = 0.01, OMEGA_SUBHARMONIC
    T = 2 * np.pi / om
    sysm = bilinear_stiffness(eps)
    sweeps = ctx.store["fig11"]
    variants = ("full", "critical", "min", "max")
    orbits, hist = {}, {}
    n_per = 4
    te = np.linspace(0.0, n_per * T, n_per * st.n_samples + 1)
    for v in variants:
        res = sweeps[v]
        i = int(np.argmin(np.abs(res.omega - om)))
        used = ctx.store["fig11_used"][v]
        model = build_model(sysm, tuple(used.split("/")) if "/" in used else used)
        orbits[v] = shoot(model, om, res.z_end[i], n_periods=2)
        # the two phases of a period-2 orbit: take the one closest to the full model's
        cands = [orbits[v].z0, orbits[v].z_periods[1]] if v != "full" else [orbits[v].z0]
        best = None
        for zc in cands:
            tr = simulate(model, (0.0, n_per * T), zc, omega=om, t_eval=te)
            d = 0.0 if v == "full" else float(np.max(np.abs(tr.y_full[:, 0] - hist["full"].y_full[:, 0])))
            if best is None or d < best[0]:
                best = (d, tr)
        hist[v] = best[1]
    lp = {v: orbits[v].least_period for v in variants}
    ok = sum(int(lp[v] == 2) for v in variants)
    amp = {v: float(np.max(hist[v].y_full[:, 0])) for v in variants}
    ctx.claim(
        id="fig12-subharmonic", source="Fig. 12, Sect. 5",
        paper="at Ω = 2.31 (the peak of the subharmonic resonance) the response of the full system and of the ROMs is subharmonic (period 2T)",
        measured="least period of the steady state in forcing periods: " + ", ".join(f"{v} {lp[v]}" for v in variants)
                 + "; max x1: " + ", ".join(f"{v} {_g(amp[v])}" for v in variants),
        how="exact shooting of the 2-period map from the sweep-up state at Ω = 2.31 (Floquet-stable: "
            + ", ".join(f"{v} |μ|max = {_g(orbits[v].spectral_radius, 3)}" for v in variants) + ")",
        criterion="agrees if every model's least period is 2, partly if some are",
        verdict=verdict_count(ok, len(variants)), value=float(lp["full"]))

    r = sysm.params["R"] * np.sin(om * te)
    cols = {"t": te, "r": r}
    for v in variants:
        cols[f"{v}_x1"] = hist[v].y_full[:, 0]
        cols[f"{v}_x2"] = hist[v].y_full[:, 1]
    files = [_write_csv(ctx.data_dir / "fig12.csv", cols)]
    fig, axes = _figure(9.0, 7.0, 3, 1, sharex=True, gridspec_kw={"height_ratios": [2, 2, 1]})
    for row, (i, name) in enumerate(((0, "x1"), (1, "x2"))):
        ax = axes[row, 0]
        for v in ("critical", "min", "max", "full"):
            _line(ax, te, hist[v].y_full[:, i], v)
        ax.set_ylabel(name)
        ax.grid(alpha=0.3)
    ax = axes[2, 0]
    ax.plot(te, r, color=COLORS["excitation"], lw=1.5, label="excitation r(t) = R sin Ωt")
    ax.set_ylabel("r")
    ax.set_xlabel("t")
    ax.grid(alpha=0.3)
    h1, l1 = axes[0, 0].get_legend_handles_labels()
    h2, l2 = ax.get_legend_handles_labels()
    fig.legend(h1 + h2, l1 + l2, loc="outside lower center", ncol=5, fontsize=8.5)
    for k_ in range(1, n_per):
        for a in axes[:, 0]:
            a.axvline(k_ * T, color="0.6", lw=0.5, ls=":")
    fig.suptitle(f"Fig. 12 — time histories at the subharmonic peak, Ω = {om}, ε = {eps:g} (dotted: forcing periods)", fontsize=11)
    ctx.save("fig12", fig, "Fig. 12 — time histories at the subharmonic resonance",
             f"Steady-state time histories over four forcing periods at Ω = {om} (the period-2 orbits of the full model, "
             "black; the critical-manifold ROM, green; the CPWL ROMs with min, blue, and max, orange; each from the "
             "sweep-up state, refined by shooting) and the excitation r(t).",
             "Time histories at the peak of the subharmonic resonance at Ω = 2.31.", files)


def _step_orders(ctx: _Context) -> None:
    """Beyond the paper: FRC errors and invariance residual against the order of the slow manifolds."""
    from .frc import SweepOptions
    from .models import bilinear_damping, bilinear_stiffness
    from .orders import ORDERS, order_study, plot_order_study

    st = ctx.settings
    opts = SweepOptions(periods=st.periods, record=st.record, direction="up")
    g_stiff, g_damp = st.orders_grids
    cases = (("bilinear stiffness, ε = 0.01", bilinear_stiffness(0.01), g_stiff),
             ("bilinear stiffness, ε = 0.05", bilinear_stiffness(0.05), g_stiff),
             ("bilinear damping, ε = 0.1", bilinear_damping(0.1), g_damp))
    rows = []
    for label, system, grid in cases:
        rows += order_study(system, grid, orders=ORDERS, options=opts, label=label)
    ctx.store["orders"] = rows
    path = _write_csv(ctx.data_dir / "orders.csv", {k: [r[k] for r in rows] for k in rows[0]})
    fig = plot_order_study(rows)
    fig.suptitle("Beyond the paper — error against the order of the slow half-manifolds", fontsize=11)
    ctx.save("orders", fig, "Beyond the paper — the order of the slow half-manifolds",
             f"max and mean |E(Ω)| (Eq. 60, max x1) of the min and max ROMs with slow half-manifolds of order "
             f"0–3 and exact, against the full model (sweep-up, {st.periods} + {st.record} periods; stiffness on "
             f"Ω = {g_stiff}, damping on Ω = {g_damp}), and the invariance residual of Eq. (13). The residual "
             "falls as ε^(N+1) to round-off; the FRC error stops falling after the first orders, where the matching "
             "at the kink, not the order, dominates.",
             "(not in the paper: it stops at first order)", [path])


# ------------------------------------------------------------------------------------------------
# the run
# ------------------------------------------------------------------------------------------------
def _environment() -> dict[str, str]:
    import importlib.metadata as md
    import os

    env = {"python": platform.python_version(), "platform": platform.platform(), "cpus": str(os.cpu_count())}
    for pkg in ("pwlreduce", "numpy", "scipy", "sympy", "numba", "matplotlib", "xarray", "cvxpy"):
        try:
            env[pkg] = md.version(pkg)
        except md.PackageNotFoundError:  # pragma: no cover
            env[pkg] = "?"
    return env


_STEPS: tuple[tuple[str, Callable[[_Context], None]], ...] = (
    ("closed forms (sympy): Eqs. 9, 12, 17, 34, 37, 47, 50, 51, 55", _step_closed_forms),
    ("Prop. 1, subsystems, a priori rules, convergence LMI", _step_structure),
    ("Fig. 2: sliding of the discontinuous ROM", _step_fig02),
    ("Figs. 5–6: convergence to the slow manifolds (ε = 0.01)", _step_fig05_06),
    ("Fig. 7: FRCs with bilinear damping (ε = 0.1)", _step_fig07),
    ("Figs. 8–9: time histories at Ω = 0.94 (ε = 0.1)", _step_fig08_09),
    ("Fig. 11: FRCs, errors and onset with bilinear stiffness (ε = 0.01)", _step_fig11),
    ("Fig. 12: time histories at Ω = 2.31", _step_fig12),
    ("beyond the paper: orders 0–3 and exact", _step_orders),
)


def reproduce(out, quick: bool = False, *, progress: bool = True, settings: Settings | None = None,
              write_report: bool = True) -> Reproduction:
    """Reproduce the paper's computed figures, the data behind them and the claims report.

    Parameters
    ----------
    out : str or Path
        Output directory (created; existing files of the same names are overwritten).
    quick : bool
        Coarser grids and shorter transients (:meth:`Settings.quick`); ignored if ``settings`` is given.
    progress : bool
        Show a progress display on stderr (rich on a terminal, plain lines otherwise).
    settings : Settings, optional
    write_report : bool
        Write ``report.md`` and ``report.html`` (:mod:`pwlreduce.report`).

    Returns
    -------
    Reproduction
    """
    import matplotlib

    t_start = time.perf_counter()
    settings = settings or (Settings.quick() if quick else Settings.full())
    out = Path(out)
    ctx = _Context(out, settings, progress)
    ctx.fig_dir.mkdir(parents=True, exist_ok=True)
    ctx.data_dir.mkdir(parents=True, exist_ok=True)
    timings: dict[str, float] = {}
    n_steps = len(_STEPS) + (1 if write_report else 0)
    rc = {"font.size": 10, "axes.titlesize": 10.5, "axes.labelsize": 10, "legend.framealpha": 0.85,
          "savefig.bbox": "tight", "pdf.fonttype": 42}
    with single_blas(), matplotlib.rc_context(rc), _Progress(n_steps, progress) as bar, \
            warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        for label, func in _STEPS:
            with bar.step(label):
                t0 = time.perf_counter()
                func(ctx)
                timings[label] = time.perf_counter() - t0
        for w in caught:
            msg = " ".join(str(w.message).split())
            if "divide" in msg or "invalid value" in msg:
                continue
            ctx.note(f"warning during the run ({w.category.__name__}): {msg}")
        rep = Reproduction(out=out, settings=settings, figures=ctx.figures, claims=ctx.claims, timings=timings,
                           notes=ctx.notes, environment=_environment(), orders=ctx.store.get("orders", []))
        rep.claims_json = out / "claims.json"
        rep.claims_json.write_text(json.dumps([c.to_dict() for c in ctx.claims], indent=2, ensure_ascii=False) + "\n")
        rep.claims_csv = out / "claims.csv"
        import csv

        with open(rep.claims_csv, "w", newline="") as fh:
            w = csv.writer(fh)
            fields = [f.name for f in dataclasses.fields(Claim)]
            w.writerow(fields)
            for c in ctx.claims:
                w.writerow(["" if getattr(c, f) is None else getattr(c, f) for f in fields])
        if write_report:
            from .report import write_report as _write

            with bar.step("report.md and report.html"):
                t0 = time.perf_counter()
                rep.total_seconds = time.perf_counter() - t_start
                rep.report_md, rep.report_html = _write(rep)
                timings["report.md and report.html"] = time.perf_counter() - t0
    rep.total_seconds = time.perf_counter() - t_start
    if write_report:
        # rewrite with the final total (cheap: the figures are already encoded)
        from .report import write_report as _write

        rep.report_md, rep.report_html = _write(rep)
    return rep
