"""Up-front estimates of the expensive steps of a system of many elements, and a time budget.

The steps whose work grows with the number of regions R = 2^m of m elements (all sign patterns
occur for independent normals: 4096 at the documented maximum of 12 elements) are estimated
before they start, from counts that are cheap to take, and refused when the estimate exceeds the
budget of :func:`work_budget` (the command line sets :data:`CLI_TIME_BUDGET`; ``--force`` lifts
it; the Python API has no budget unless a caller sets one):

* the far-field lattice of the critical, far-field and ``auto`` (lattice) ROMs: one linear
  program per cell and one per pair of regions whose critical pieces of a fast variable differ
  (:func:`lattice_estimate`), :data:`LP_SECONDS` each;
* the convergence LMI (``check``): :data:`LMI_SECONDS` × subsystems × states³ (:func:`lmi_estimate`);
* the numeric manifold tables of ``derive``: :data:`DERIVE_ROW_SECONDS` per region, order and
  fast variable.

The constants were measured on a chain of m = 3 … 8 dampers (``chain --set
n_elements=m,n_fast=m,n_slow=m``, one core of a shared 2-core machine): 2.4 ms a linear program
(m = 5: 2560 programs in 6.2 s; m = 6: 12288 in 33–54 s; the constant is the slower), the
checks over pairs of regions of a lattice 25 µs per pair and fast variable (``min`` of m = 6: 1.2 s), the full model's LMI 2.9 s (16
subsystems of 16 states), 8.3 s (32 of 20), 55 s (64 of 24), and derive's tables 31 ms per
region and order at 16 fast variables.  An estimate is of the order of magnitude, not a promise.
"""

from __future__ import annotations

import contextlib
import contextvars
from collections.abc import Iterator

from ..errors import WorkLimitError

__all__ = [
    "CLI_TIME_BUDGET",
    "LP_SECONDS",
    "LMI_SECONDS",
    "DERIVE_ROW_SECONDS",
    "work_budget",
    "time_budget",
    "check_work",
    "format_seconds",
    "lattice_estimate",
    "lmi_estimate",
    "rom_estimate",
    "PAIR_SECONDS",
]

#: seconds a command-line command may be estimated to take before it is refused (``--force``: no limit)
CLI_TIME_BUDGET = 60.0
#: seconds of one linear program of the far-field lattice (scipy's HiGHS, a few dozen variables)
LP_SECONDS = 3.5e-3
#: seconds per (region² × fast variable) of a reduced model's checks over pairs of regions (the
#: critical lattice at interior points, the deep check; ``min`` of 6 elements: 1.2 s)
PAIR_SECONDS = 2.5e-5
#: seconds per (linear subsystem × states³) of the convergence LMI (cvxpy and Clarabel)
LMI_SECONDS = 6.0e-5
#: seconds per region, order and fast variable of derive's numeric manifold tables
DERIVE_ROW_SECONDS = 2.0e-3
#: above this many regions the pairs of differing pieces are estimated (R² f / 4) instead of counted
_COUNT_PAIRS_MAX_REGIONS = 1024

_BUDGET: contextvars.ContextVar[float | None] = contextvars.ContextVar("pwlreduce_time_budget", default=None)


@contextlib.contextmanager
def work_budget(seconds: float | None) -> Iterator[None]:
    """Refuse, inside the block, every estimated step longer than ``seconds`` (None: no budget).

    Parameters
    ----------
    seconds : float or None
        The budget in seconds of wall-clock time; None (the default outside the command line)
        runs everything.

    Examples
    --------
    >>> from pwlreduce.reduction.cost import work_budget
    >>> with work_budget(60):
    ...     pass  # a reduce(...) whose lattice is estimated above a minute raises WorkLimitError
    """
    token = _BUDGET.set(None if seconds is None else float(seconds))
    try:
        yield
    finally:
        _BUDGET.reset(token)


def time_budget() -> float | None:
    """The budget of the enclosing :func:`work_budget` (None: none)."""
    return _BUDGET.get()


def format_seconds(seconds: float) -> str:
    """``75`` → ``"1.2 min"``, ``5400`` → ``"1.5 h"``, ``4e6`` → ``"46 days"``."""
    for unit, size in (("days", 86400.0), ("h", 3600.0), ("min", 60.0)):
        if seconds >= (2 if unit == "days" else 1) * size:
            return f"{seconds / size:.2g} {unit}"
    return f"{seconds:.2g} s"


def check_work(seconds: float, what: str, how: str | None = None) -> None:
    """Refuse a step estimated at ``seconds`` when it exceeds the current :func:`work_budget`.

    Parameters
    ----------
    seconds : float
        The estimate.
    what : str
        The step and what the estimate counts, e.g. "the far-field lattice of 4096 regions
        (1e8 linear programs)".
    how : str, optional
        Another way than ``--force``, e.g. "give fewer elements".

    Raises
    ------
    WorkLimitError
        "<what> is estimated at about <time>, more than the budget of <budget>: --force runs it[; how]" (in
        Python: leave the work_budget block, or give it None).
    """
    budget = _BUDGET.get()
    if budget is None or seconds <= budget:
        return
    tail = f"; {how}" if how else ""
    raise WorkLimitError(
        f"{what} is estimated at about {format_seconds(seconds)}, more than the budget of "
        f"{format_seconds(budget)}: --force runs it{tail}"
    )


def lattice_estimate(nf, fast_indices) -> tuple[float, int, bool]:
    """(seconds, linear programs, counted) of the far-field lattice of a normal-form system.

    One linear program per region (its critical cell) and, for every fast variable in
    ``fast_indices``, one per ordered pair of regions whose critical pieces of it differ.  Up
    to ``_COUNT_PAIRS_MAX_REGIONS`` regions the pairs are counted from the critical pieces
    (milliseconds); beyond, f R² / 4 is taken (the chain of dampers has exactly that) and
    ``counted`` is False.

    Parameters
    ----------
    nf : HingeSystem
        In its normal form.
    fast_indices : iterable of int
        The fast variables whose far-field groups are still to be computed.

    Returns
    -------
    tuple of (float, int, bool)
    """
    import numpy as np

    fast = list(fast_indices)
    n_regions = len(nf.patterns)
    if not fast:
        return 0.0, 0, True
    if n_regions > _COUNT_PAIRS_MAX_REGIONS:
        n_lp = n_regions + len(fast) * n_regions * n_regions // 4
        return n_lp * LP_SECONDS, n_lp, False
    from .manifolds import region_manifold

    pieces = [region_manifold(nf.region(p), 0, 1.0) for p in nf.patterns]
    n_lp = n_regions
    for i in fast:
        rows = np.array([np.r_[h.H[i], h.V[i, 0]] for h in pieces])
        _, counts = np.unique(np.round(rows, 11), axis=0, return_counts=True)
        n_lp += n_regions * n_regions - int(np.sum(counts.astype(np.int64) ** 2))
    return n_lp * LP_SECONDS, n_lp, True


def lmi_estimate(n_subsystems: int, n_states: int) -> float:
    """Seconds of the convergence LMI of ``n_subsystems`` linear subsystems of ``n_states`` states."""
    return LMI_SECONDS * n_subsystems * float(n_states) ** 3


#: the reduced models that build the far-field lattice of the critical manifold (its exact lattice
#: selects their regions)
_LATTICE_VARIANTS = ("critical", "discontinuous", "far-field")


def rom_estimate(hs, variant) -> tuple[float, str]:
    """(seconds, what they count) of building a reduced model of a system of several elements.

    Parameters
    ----------
    hs : HingeSystem
    variant : str or sequence of str
        As for :func:`pwlreduce.reduction.rom.reduce_hinge`.

    Returns
    -------
    tuple of (float, str)
        The estimate and, for the message, the linear programs and pairs of regions it counts.
    """
    n_regions = len(hs.patterns)
    rules = (variant,) if isinstance(variant, str) else tuple(variant)
    f = hs.n_fast
    pairs = n_regions * n_regions * f
    seconds = PAIR_SECONDS * pairs
    detail = f"{pairs:.3g} region pairs × fast variables"
    far = [i for i, r in enumerate(rules * (f if len(rules) == 1 else 1)) if r in _LATTICE_VARIANTS]
    if far:
        lp_s, n_lp, counted = lattice_estimate(hs.normal_form().system, far)
        seconds += lp_s
        detail = f"{'' if counted else 'about '}{n_lp:.3g} linear programs, {detail}"
    return seconds, detail
