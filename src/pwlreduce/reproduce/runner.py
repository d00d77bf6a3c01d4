"""The runner of the reproduction: every step once, in order, its dependencies' data passed explicitly.

:func:`reproduce` computes, plots and writes into one output directory

* ``figures/figNN.png`` and ``figures/figNN.pdf`` for every figure of the paper that shows a
  computed result (:data:`FIGURES`: Figs. 2, 5, 6, 7a, 7b, 8, 9, 11a, 11b, 12) and ``orders`` beyond it;
* ``data/figNN*.csv`` — the numbers behind each figure (and ``data/frc_*.csv``, the raw sweeps in
  the format of :func:`pwlreduce.frc.write_frc`; ``data/orders.csv``);
* ``claims.json`` and ``claims.csv`` — every quantitative claim of the paper with pwlreduce's
  measured value, how it was measured, the explicit criterion and the verdict;
* ``report.md`` and ``report.html`` (self-contained, figures embedded) through
  :mod:`pwlreduce.reproduce.report`.

The steps (:data:`STEPS`) are one module each: :mod:`.closed_forms`, :mod:`.structure`,
:mod:`.fig02`, :mod:`.fig05_06`, :mod:`.fig07`, :mod:`.fig08_09`, :mod:`.fig11`, :mod:`.fig12` and
:mod:`.orders`, :mod:`.several` and :mod:`.chart` (beyond the paper).  Each defines a :class:`~._step.Step`: ``compute(settings,
**deps) -> data`` (a dataclass; ``deps`` are the data of the steps it ``needs`` — Fig. 12 starts
from Fig. 11's sweeps), ``claims(data) -> [Claim]``, ``write_data(data, dir)`` for its CSV files and
one ``plot(data) -> Figure`` per figure.  The runner computes each needed step once; with ``only`` it
computes the named steps and what they need but writes the claims, figures and data of the named
ones only.  Steps that share no data run in two forked worker processes at once (on Linux with two
usable CPUs; the longest first, Fig. 12 in the same process as Fig. 11); their claims, figures,
notes and timings are gathered in the order of :data:`STEPS`, so the files are those of a run in
one process.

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
the exact event-driven simulator (:func:`pwlreduce.engine.simulate`), steady states the exact
shooting method (:func:`pwlreduce.periodic.shoot`), FRCs the paper's brute-force sweep
(:func:`pwlreduce.frc.sweep`, 60 + 4 periods per frequency) and pseudo-arclength continuation with
period-doubling detection (:func:`pwlreduce.branches.continuation`).  ``quick=True``
(:meth:`Settings.quick`) uses coarser frequency grids and shorter transients (for the test suite);
its verdicts are indicative only.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import json
import platform
import time
import warnings
from collections.abc import Iterable
from pathlib import Path
from typing import cast

import scipy.linalg  # noqa: F401  (loaded before the BLAS thread limit is applied)

from .._util import ProgressBar, check_writable, integer, single_blas
from ..errors import ParameterError
from . import (
    chart,
    closed_forms,
    fig02,
    fig05_06,
    fig07,
    fig08_09,
    fig11,
    fig12,
    orders,
    sensitivity,
    several,
    structure,
)
from ._common import add_note
from ._step import FIGURES, Claim, FigureOutput, Reproduction, Settings, Step, StepData
from .report import write_report as _write

#: the steps in the order they run (a step's ``needs`` come before it)
STEPS: tuple[Step, ...] = (
    closed_forms.STEP,
    structure.STEP,
    fig02.STEP,
    fig05_06.STEP,
    fig07.STEP,
    fig08_09.STEP,
    fig11.STEP,
    fig12.STEP,
    orders.STEP,
    several.STEP,
    several.FULLCAR_STEP,
    chart.STEP,
    sensitivity.STEP,
)

#: the names ``only`` accepts besides the step names: each figure key → its step
FIGURE_STEPS: dict[str, str] = {spec.key: s.name for s in STEPS for spec in s.figures}


# ------------------------------------------------------------------------------------------------
# progress
# ------------------------------------------------------------------------------------------------
def _Progress(n_steps: int, enabled: bool) -> ProgressBar:
    """The progress display of the steps on stderr (plain lines when stderr is not a terminal)."""
    return ProgressBar(n_steps, "", enabled, prefix="reproduce", spinner=True, transient=False, plain=True)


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


def step_names(only: str | Iterable[str] | None = None, skip_beyond: bool = False) -> tuple[str, ...]:
    """The steps whose claims, figures and data a run writes, in run order.

    Parameters
    ----------
    only : str or iterable of str, optional
        Step names (``fig11``, ``closed_forms``, …) or figure keys (``fig07a``: its step), a string
        separated by commas or a sequence; ``-`` counts as ``_``.  None: every step.
    skip_beyond : bool
        Leave out the steps beyond the paper (the order study).

    Returns
    -------
    tuple of str

    Raises
    ------
    ParameterError
        An unknown name (the message lists the valid ones), or nothing left to run.
    """
    names = {s.name for s in STEPS}
    if only is None:
        chosen = set(names)
    else:
        items = only.split(",") if isinstance(only, str) else list(only)
        wanted = [str(n).strip().lower().replace("-", "_") for n in items if str(n).strip()]
        bad = [n for n in wanted if n not in names and n not in FIGURE_STEPS]
        if bad or not wanted:
            valid = ", ".join(s.name for s in STEPS)
            figs = ", ".join(k for k, v in FIGURE_STEPS.items() if k != v)
            raise ParameterError(
                f"only (--only): unknown name(s) {', '.join(map(repr, bad)) or 'none given'}; expected "
                f"a comma-separated list of {valid} (or a figure: {figs})"
            )
        chosen = {FIGURE_STEPS.get(n, n) for n in wanted}
    if skip_beyond:
        chosen = {n for n in chosen if not _step(n).beyond}
        if not chosen:
            raise ParameterError(
                "only (--only) names only steps beyond the paper, which skip_beyond (--skip-beyond) skips"
            )
    return tuple(s.name for s in STEPS if s.name in chosen)


def _step(name: str) -> Step:
    return next(s for s in STEPS if s.name == name)


def _plan(written: tuple[str, ...]) -> list[Step]:
    """The steps to compute: those written and everything they need, in the order of :data:`STEPS`."""
    needed = set(written)
    for s in reversed(STEPS):  # a step's needs come before it
        if s.name in needed:
            needed.update(s.needs)
    return [s for s in STEPS if s.name in needed]


def _save(fig_dir: Path, spec, data: StepData, files: list[Path]) -> FigureOutput:
    fig = spec.plot(data)
    png, pdf = fig_dir / f"{spec.key}.png", fig_dir / f"{spec.key}.pdf"
    fig.savefig(png, dpi=150)
    fig.savefig(pdf)
    return FigureOutput(spec.key, spec.title, spec.caption(data), spec.paper_caption, png, pdf, list(files))


#: the figures' style (set in this process and in every worker)
_RC = {
    "font.size": 10,
    "axes.titlesize": 10.5,
    "axes.labelsize": 10,
    "legend.framealpha": 0.85,
    "savefig.bbox": "tight",
    "pdf.fonttype": 42,
}

#: seconds each step took in the full mode in one process (workers=1): only the order in which a
#: parallel run hands out its work (the longest first)
_COST = {
    "orders": 12.4,
    "several": 9.5,
    "several_fullcar": 2.7,
    "chart": 6.0,
    "sensitivity": 30.0,
    "fig11": 8.5,
    "fig12": 0.9,
    "fig05_06": 2.6,
    "closed_forms": 2.3,
    "fig02": 2.0,
    "fig07": 1.8,
    "structure": 1.4,
    "fig08_09": 1.2,
}


@dataclasses.dataclass
class _Done:
    """What one step produced: its data (None once sent back from a worker, except the order
    study's), notes, claims, figures, the warnings it raised and its wall time."""

    name: str
    data: StepData | None
    notes: list[str]
    claims: list[Claim]
    figures: list[FigureOutput]
    warnings: list[tuple[str, str]]
    seconds: float


def _run_step(step: Step, settings: Settings, deps: dict, write: bool, fig_dir: Path, data_dir: Path) -> _Done:
    """Compute one step and, if ``write``, its claims, data files and figures."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        t0 = time.perf_counter()
        d = step.compute(settings, **deps)
        claims: list[Claim] = []
        figures: list[FigureOutput] = []
        if write:
            claims = step.claims(d)
            files = step.write_data(d, data_dir)
            figures = [_save(fig_dir, spec, d, files.get(spec.key, [])) for spec in step.figures]
        seconds = time.perf_counter() - t0
    msgs = [(w.category.__name__, " ".join(str(w.message).split())) for w in caught]
    return _Done(step.name, d, list(d.notes), claims, figures, msgs, seconds)


def _run_group(names: list[str], settings: Settings, written: tuple[str, ...], fig_dir: Path, data_dir: Path):
    """Run steps in order in one (worker) process; a step's needs are among the earlier ones."""
    import matplotlib

    data: dict[str, StepData] = {}
    done = []
    with single_blas(), matplotlib.rc_context(_RC):  # type: ignore[arg-type]
        for name in names:
            step = _step(name)
            r = _run_step(step, settings, {n: data[n] for n in step.needs}, name in written, fig_dir, data_dir)
            data[name] = cast(StepData, r.data)
            if name != "orders":  # the only data the runner reads (some hold unpicklable objects)
                r.data = None
            done.append(r)
    return done


def _run_job(job: tuple) -> list[_Done]:
    return _run_group(*job)


def _preload() -> None:
    """Import, before the workers are forked, what each of them would otherwise import again:
    matplotlib's figure and its PNG and PDF backends (about 0.8 s), the mathtext grammar, the
    engine and the models."""
    import matplotlib.backends.backend_agg
    import matplotlib.backends.backend_pdf
    import matplotlib.figure  # noqa: F401
    from matplotlib.mathtext import MathTextParser

    MathTextParser("path").parse("$x_1$")  # builds the parser's grammar once (kept by the class)
    from ..reduction import build as reduce  # noqa: F401


def _ignore_sigint() -> None:
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _label(step: Step, plan: list[Step], written: tuple[str, ...]) -> str:
    """The progress label of a step (and the key of its timing)."""
    if step.name in written:
        return step.label
    users = [s.name for s in plan if step.name in s.needs]
    return step.label + f" (needed by {', '.join(users)})"


def _groups(plan: list[Step]) -> list[list[str]]:
    """The plan split into groups that share no data (connected by ``needs``), the longest first."""
    group = {s.name: {s.name} for s in plan}
    for s in plan:
        for n in s.needs:
            merged = group[s.name] | group[n]
            for m in merged:
                group[m] = merged
    unique = {id(g): g for g in group.values()}.values()
    order = [[s.name for s in plan if s.name in g] for g in unique]
    return sorted(order, key=lambda g: -sum(_COST.get(n, 1.0) for n in g))


def _n_workers(workers: int | None, n_groups: int) -> int:
    import multiprocessing
    import os
    import sys

    if workers is not None:
        workers = integer("reproduce", "workers", workers, 1)
    else:
        cpus = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
        workers = 2 if cpus >= 2 else 1
    # forked workers inherit the loaded modules and kernels; elsewhere the run stays in this process
    if not sys.platform.startswith("linux") or "fork" not in multiprocessing.get_all_start_methods():
        return 1
    if multiprocessing.current_process().daemon:  # a pool's worker may not start processes
        return 1
    return max(1, min(int(workers), n_groups))


def _write_claims(out: Path, claims: list[Claim]) -> tuple[Path, Path]:
    """``claims.json`` and ``claims.csv``."""
    path_json = out / "claims.json"
    path_json.write_text(json.dumps([c.to_dict() for c in claims], indent=2, ensure_ascii=False) + "\n")
    path_csv = out / "claims.csv"
    with open(path_csv, "w", newline="") as fh:
        w = csv.writer(fh)
        fields = [f.name for f in dataclasses.fields(Claim)]
        w.writerow(fields)
        for c in claims:
            w.writerow(["" if getattr(c, f) is None else getattr(c, f) for f in fields])
    return path_json, path_csv


def reproduce(
    out,
    quick: bool = False,
    *,
    progress: bool = True,
    settings: Settings | None = None,
    write_report: bool = True,
    only: str | Iterable[str] | None = None,
    skip_beyond: bool = False,
    workers: int | None = None,
) -> Reproduction:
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
        Write ``report.md`` and ``report.html`` (:mod:`pwlreduce.reproduce.report`).
    only : str or iterable of str, optional
        Write only these steps (names or figure keys, see :func:`step_names`); the steps they need
        are computed too but not written.  The claims files and the report cover the steps written.
    skip_beyond : bool
        Skip the order study beyond the paper.
    workers : int, optional
        Processes that run the steps: groups of steps that share no data (Fig. 12 goes with
        Fig. 11) are handed out, the longest first, to this many forked worker processes (Linux);
        1 runs everything in this process.  None: 2 when at least two CPUs are usable.  The results
        are the same whichever process computes a step.

    Returns
    -------
    Reproduction

    Raises
    ------
    ParameterError
        An unknown name in ``only``, or ``workers`` not an integer ≥ 1 (before anything is computed).
    """
    import matplotlib

    written = step_names(only, skip_beyond)
    plan = _plan(written)
    groups = _groups(plan)
    n_workers = _n_workers(workers, len(groups))
    t_start = time.perf_counter()
    settings = settings or (Settings.quick() if quick else Settings.full())
    out = Path(out)
    fig_dir, data_dir = out / "figures", out / "data"
    for d in (fig_dir, data_dir):
        try:
            d.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise OSError(
                f"cannot write the report's folder {d}: {exc.strerror or exc}; give --out a writable folder"
            ) from None
    check_writable(out / "report.md", "the report")
    timings: dict[str, float] = {}
    claims: list[Claim] = []
    notes: list[str] = []
    figures: dict[str, FigureOutput] = {}
    n_steps = len(plan) + (1 if write_report else 0)
    labels = {s.name: _label(s, plan, written) for s in plan}
    rc = matplotlib.rc_context(_RC)  # type: ignore[arg-type]
    with single_blas(), rc, warnings.catch_warnings(record=True), contextlib.ExitStack() as stack:
        done: dict[str, _Done] = {}
        if n_workers > 1:
            import multiprocessing

            # forked before the progress display starts its thread; on an error or Ctrl-C (which
            # the workers leave to this process) leaving the block terminates them
            _preload()
            pool = stack.enter_context(multiprocessing.get_context("fork").Pool(n_workers, _ignore_sigint))
            jobs = [(g, settings, written, fig_dir, data_dir) for g in groups]
            bar = stack.enter_context(_Progress(n_steps, progress))
            bar.update(description=f"{len(plan)} steps in {n_workers} processes")
            for results in pool.imap_unordered(_run_job, jobs):
                for r in results:
                    done[r.name] = r
                    bar.done(labels[r.name], r.seconds)
            pool.close()
            pool.join()
        else:
            bar = stack.enter_context(_Progress(n_steps, progress))
            for step in plan:
                with bar.step(labels[step.name]):
                    deps = {n: done[n].data for n in step.needs}
                    done[step.name] = _run_step(step, settings, deps, step.name in written, fig_dir, data_dir)
        # gathered in the order of the plan, whichever process ran them
        for step in plan:
            r = done[step.name]
            for text in r.notes:
                add_note(notes, text)
            claims += r.claims
            figures.update((f.key, f) for f in r.figures)
            timings[labels[step.name]] = r.seconds
        for step in plan:
            for category, msg in done[step.name].warnings:
                if "divide" in msg or "invalid value" in msg:
                    continue
                add_note(notes, f"warning during the run ({category}): {msg}")
        rep = Reproduction(
            out=out,
            settings=settings,
            figures=figures,
            claims=claims,
            timings=timings,
            notes=notes,
            environment=_environment(),
            orders=cast(orders.OrdersData, done["orders"].data).rows if "orders" in written else [],
            steps=written,
            partial=set(written) != {s.name for s in STEPS},
            expected_figures=tuple(k for k in FIGURES if FIGURE_STEPS[k] in written),
            processes=n_workers,
        )
        rep.claims_json, rep.claims_csv = _write_claims(out, claims)
        if write_report:
            with bar.step("report.md and report.html"):
                t0 = time.perf_counter()
                rep.total_seconds = time.perf_counter() - t_start
                rep.report_md, rep.report_html = _write(rep)
                timings["report.md and report.html"] = time.perf_counter() - t0
    rep.total_seconds = time.perf_counter() - t_start
    if write_report:
        # rewrite with the final total (cheap: the figures are already encoded)
        rep.report_md, rep.report_html = _write(rep)
    return rep
