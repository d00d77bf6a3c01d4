"""The reproduction's data model: settings, claims and their verdict rules, figures, steps, the result.

A step of the reproduction (:class:`Step`) is one module — its ``compute``, ``claims`` and
``write_data`` and its figures (:class:`FigureSpec`); :func:`paper_step` and :func:`beyond_step` make
the two kinds.  The computations and plots the steps share are in :mod:`._common`.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import sys
import tomllib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure


#: the paper's figures that show a computed result, in order
FIGURES = ("fig02", "fig05", "fig06", "fig07a", "fig07b", "fig08", "fig09", "fig11a", "fig11b", "fig12")

#: figures beyond the paper, in their own section of the report
EXTRA_FIGURES = ("orders", "several", "several_fullcar", "chart", "sensitivity")

#: the allowed verdicts of a claim
VERDICTS = ("agrees", "partly", "disagrees")

#: frequency tolerances for frequencies the paper quotes to two decimals
FREQ_AGREE = 0.02
FREQ_PARTLY = 0.05
HALF_DECADE = math.sqrt(10.0)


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
    def full(cls) -> Settings:
        """The paper's grids: step 0.01 in Ω, 60 + 4 periods per frequency."""
        return cls()

    @classmethod
    def quick(cls) -> Settings:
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
        Rows of the order study beyond the paper (:func:`pwlreduce.studies.orders.order_study`).
    steps : tuple of str
        Names of the steps whose claims, figures and data were written (all but the order study with
        ``skip_beyond``; those of ``only`` with it).
    expected_figures : tuple of str
        The paper's figures these steps produce (all of :data:`FIGURES` for a full run).    processes : int
        The processes that ran the steps (their times then add up to more than the total).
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
    steps: tuple[str, ...] = ()
    #: True when ``steps`` is not every step (``--only``, ``--skip-beyond``)
    partial: bool = False
    expected_figures: tuple[str, ...] = FIGURES
    processes: int = 1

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


def of_order_eps(value: float, eps: float) -> dict[str, Any]:
    """The rule "of order ε" for a relative error: the ``criterion``, ``verdict`` and ``value`` of a claim.

    ``agrees`` if value ≤ ε, ``partly`` if ≤ √10 ε (within half a decade), else ``disagrees``.
    """
    return {
        "criterion": "agrees if ≤ ε, partly if ≤ √10 ε, else disagrees",
        "verdict": verdict_at_most(value, eps, HALF_DECADE * eps),
        "value": value,
    }


@functools.cache
def paper_claims() -> dict[str, dict[str, str]]:
    """The paper's side of every claim, keyed by claim id: ``claims.toml`` beside this module.

    Each table holds where the paper makes the claim (``source``), what it states (``paper``)
    and, where they do not depend on the run, how it is measured (``how``) and the rule of its
    verdict (``criterion``). The steps' code adds what a run measures.
    """
    with resources.files(__package__).joinpath("claims.toml").open("rb") as fh:
        return tomllib.load(fh)


class Claims(list[Claim]):
    """The claims of one step, in order; :meth:`add` appends one."""

    def add(self, id: str, *, text: Mapping[str, Any] | None = None, **fields: Any) -> None:
        """Append the claim ``id``: its fields in :func:`paper_claims` (``str.format``-ted with
        ``text`` where given), completed or overridden by ``fields`` (what the run measured:
        ``measured``, ``verdict``, ``value``, and any field that depends on the run)."""
        stated = paper_claims().get(id, {})
        if text is not None:
            stated = {name: value.format(**text) for name, value in stated.items()}
        self.append(Claim(id=id, **{**stated, **fields}))


def fmt_g(x, digits: int = 4) -> str:
    """A number for the report."""
    x = float(x)
    if not math.isfinite(x):
        return str(x)
    if x != 0 and (abs(x) < 1e-3 or abs(x) >= 1e5):
        return f"{x:.{max(digits - 1, 1)}e}"
    return f"{x:.{digits}g}"


# ------------------------------------------------------------------------------------------------
# the steps
# ------------------------------------------------------------------------------------------------
@dataclass(kw_only=True)
class StepData:
    """Base of the data one step computes: the notes of the computation (fallbacks, workarounds)."""

    notes: list[str] = field(default_factory=list)


@dataclass(frozen=True)
class FigureSpec:
    """One figure of a step.

    Attributes
    ----------
    key : str
        File stem (``fig07a``); one of :data:`FIGURES` or :data:`EXTRA_FIGURES`.
    title : str
    caption : callable
        ``caption(data) -> str``: this reproduction's caption.
    paper_caption : str
        The paper's caption.
    plot : callable
        ``plot(data) -> matplotlib.figure.Figure``.
    """

    key: str
    title: str
    caption: Callable[[Any], str]
    paper_caption: str
    plot: Callable[[Any], Figure]


def _no_files(data, data_dir: Path) -> dict[str, list[Path]]:
    return {}


@dataclass(frozen=True)
class Step:
    """One step of the reproduction: what it needs, how it computes, what it claims, plots and writes.

    Attributes
    ----------
    name : str
        Name for ``--only`` (``fig11``) and for the dependencies of other steps.
    label : str
        The progress label (also the key of the timings).
    compute : callable
        ``compute(settings, **deps) -> data``: ``deps`` maps each name of ``needs`` to that step's data.
    claims : callable
        ``claims(data) -> list[Claim]``.
    figures : tuple of FigureSpec
    write_data : callable
        ``write_data(data, data_dir) -> {figure key: [Path, ...]}``: writes the CSV files.
    needs : tuple of str
        Names of the steps whose data ``compute`` takes.
    beyond : bool
        Beyond the paper (skipped by ``skip_beyond``).
    """

    name: str
    label: str
    compute: Callable[..., StepData]
    claims: Callable[[Any], list[Claim]]
    figures: tuple[FigureSpec, ...] = ()
    write_data: Callable[[Any, Path], dict[str, list[Path]]] = _no_files
    needs: tuple[str, ...] = ()
    beyond: bool = False


def no_claims(data) -> list[Claim]:
    """The claims of a step beyond the paper: none."""
    return []


def beyond_step(
    name: str,
    label: str,
    compute: Callable[..., StepData],
    write_data: Callable[[Any, Path], dict[str, list[Path]]],
    figure: FigureSpec,
) -> Step:
    """A step beyond the paper: no claim, one figure in its own section of the report, skipped by ``skip_beyond``."""
    return Step(name, label, compute, no_claims, (figure,), write_data, beyond=True)


def paper_step(module: str, label: str, *figures: FigureSpec, needs: tuple[str, ...] = ()) -> Step:
    """The step of a module of the paper's claims, named as the module: its ``compute``, ``claims``, ``write_data``.

    Called last in the module, ``STEP = paper_step(__name__, label, *figures)``; a module without
    ``write_data`` writes no file.

    Parameters
    ----------
    module : str
        The module's ``__name__`` (``pwlreduce.reproduce.fig07``: the step ``fig07``).
    label : str
        The progress label (also the key of the timings).
    *figures : FigureSpec
    needs : tuple of str
        Names of the steps whose data ``compute`` takes.
    """
    mod = sys.modules[module]
    write_data = getattr(mod, "write_data", _no_files)
    return Step(module.rsplit(".", 1)[-1], label, mod.compute, mod.claims, figures, write_data, needs)
