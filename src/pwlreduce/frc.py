"""Frequency-response curves: brute-force sweeps, continuation FRCs, the error metric of Eq. (60), files.

Sweeps (:func:`sweep`) follow the paper's procedure exactly: start from rest at the first
frequency; at each frequency integrate ``periods`` forcing periods from the state carried over
from the previous frequency, with the forcing phase restarting at 0, then record ``record`` more
periods and report, for every output, the maximum and minimum over the recorded window; carry the
final state on.  The period of the response is detected as the least p ∈ {1, …, record} with
‖z(t₀ + (j + p)T) − z(t₀ + jT)‖_∞ ≤ ``period_rtol`` · scale for every j in the window (scale: the
largest |output| in the window, at least 1e-12), and 0 when there is none.

The outputs are the lifted full state (``PWAModel.lift``, in the user's coordinates): a full model
reports its states, a reduced model its slow states and the reconstructed fast states, under the
same names — so the FRCs of the full model and of every ROM have the same columns.

Two engines run the same procedure:

* ``"exact"`` — the compiled exact period-map kernel (:class:`~pwlreduce.periodic.PeriodMap`),
  extrema refined to round-off between samples;
* :class:`ScipySweep` — the scipy reference driver (:mod:`pwlreduce.engine.reference`):
  ``solve_ivp`` restarted at every crossing (located by its event finder; Filippov sliding for a
  model with jump surfaces), with extrema refined by ``brentq`` on the derivative of each output
  along the dense output — the independent reference.

Results are :class:`SweepResult` or :class:`~pwlreduce.branches.ContinuationResult`; both
convert to an ``xarray.Dataset`` (:func:`to_xarray`; ``to_dataset`` is its former name) with
dimensions ``omega`` and ``output`` (the lifted outputs; the model's own states, where stored, on
``state``: the convention of :meth:`pwlreduce.engine.Trajectory.to_xarray`), :func:`stack_frcs`
stacks several along ``variant`` (so does a plain ``xr.concat(..., dim="variant")`` of sweeps), and
:func:`write_frc` writes CSV or netCDF by the file's suffix.  :func:`frc_error` is Eq. (60).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from . import _util
from ._util import FRC_METHODS, progress_bar, single_blas
from .branches import continuation
from .engine.reference import run_reference
from .engine.strategies import Exact, ScipySweep
from .errors import ParameterError
from .files.frc_file import (
    frc_error,
    model_attrs,
    read_frc,
    result_column,
    stack_frcs,
    to_dataset,
    to_xarray,
    write_error,
    write_frc,
)
from .periodic import PeriodMap, check_events_per_period, check_model

__all__ = [
    "SweepOptions",
    "ScipySweep",
    "SweepResult",
    "sweep",
    "parse_grid",
    "compute_frc",
    "to_xarray",
    "to_dataset",
    "stack_frcs",
    "write_frc",
    "read_frc",
    "frc_error",
    "write_error",
    "detect_period",
    "FRC_METHODS",
]

# FRC_METHODS (the methods of compute_frc and the command line) and the file functions
# (write_frc, read_frc, to_xarray, stack_frcs, frc_error, write_error) live in pwlreduce._util and
# pwlreduce.files.frc_file; they are re-exported here.


# ------------------------------------------------------------------------------------------------
# options and engines
# ------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SweepOptions:
    """Options of :func:`sweep`.

    Parameters
    ----------
    periods : int
        Forcing periods integrated at each frequency before recording (the paper: 60).
    record : int
        Periods recorded for the maxima/minima and the period detection (≥ 1).
    direction : {"up", "down"}
        Visit the frequencies in increasing or decreasing order.
    period_rtol : float
        Tolerance of the period detection, relative to the largest |output| in the window
        (see :func:`detect_period`).
    max_events_per_period : int
        Chattering guard of the exact engine (events per forcing period on average).
    """

    periods: int = 60
    record: int = 4
    direction: str = "up"
    period_rtol: float = 1e-3
    max_events_per_period: int = 1000

    def __post_init__(self):
        _util.integer("SweepOptions", "periods", self.periods, 0)
        _util.integer("SweepOptions", "record", self.record, 1)
        _util.choice("SweepOptions", "direction", self.direction, ("up", "down"))
        _util.number_in("SweepOptions", "period_rtol", self.period_rtol, 0.0, 1.0)
        check_events_per_period("SweepOptions", self.max_events_per_period)

    @property
    def algorithm(self) -> str:
        """The FRC algorithm's name: ``"sweep-up"`` or ``"sweep-down"``."""
        return f"sweep-{self.direction}"


# ------------------------------------------------------------------------------------------------
# grid
# ------------------------------------------------------------------------------------------------
def parse_grid(text: str | Sequence[float]) -> np.ndarray:
    """The frequency grid ``START:STOP:STEP`` (STOP included when it falls on the grid).

    A sequence of numbers is returned as an array (validated: finite, > 0).  See
    :func:`pwlreduce._util.step_range`.

    Returns
    -------
    ndarray, shape (n_omega,)
    """
    return _util.frequency_grid(text)


# ------------------------------------------------------------------------------------------------
# results
# ------------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class SweepResult:
    """A brute-force FRC, by column.

    Attributes
    ----------
    omega : ndarray, shape (n_omega,)
        Frequencies in the order visited.
    maxima, minima : ndarray, shape (n_omega, n_out)
        Extrema of every output over the recorded window.
    period : ndarray of int, shape (n_omega,)
        Detected period in forcing periods (0: none within the window).
    z_end : ndarray, shape (n_omega, n)
        Model state at the end of each frequency's window (carried on to the next); in the
        dataset only on request (``to_xarray(model_states=True)``: ``z_end`` on ``state``).
    output_names : tuple of str
        Names of the ``output`` dimension of the dataset (the lifted full state).
    state_names : tuple of str
        The model's own states (the ``state`` dimension of ``z_end``).
    method : str
        ``"sweep-up"`` or ``"sweep-down"``.
    attrs : dict
        Metadata (model, variant, ε, periods, record, engine, …).
    y_end : ndarray, shape (n_omega, n_out), optional
        The lifted end state: ``z_end`` lifted to the outputs at the window's end (``L_r z + K_r φ``,
        :meth:`PWAModel.lift`); the same outputs for a model and its ROMs, so it is what the
        dataset stores (``y_end`` on ``output``).
    """

    omega: np.ndarray
    maxima: np.ndarray
    minima: np.ndarray
    period: np.ndarray
    z_end: np.ndarray
    output_names: tuple[str, ...]
    state_names: tuple[str, ...]
    method: str
    attrs: dict = field(default_factory=dict)
    y_end: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.omega.size)

    def column(self, name: str) -> np.ndarray:
        """A CSV column by name: ``omega``, ``period``, ``<state>_max``, ``<state>_min``."""
        return result_column(self, name)

    def to_xarray(self, *, model_states: bool = False):
        """The sweep as an ``xarray.Dataset`` (:func:`pwlreduce.frc.to_xarray`); ``model_states=True``
        adds the model state ``z_end`` on ``state``."""
        return to_xarray(self, model_states=model_states)

    #: the former name of :meth:`to_xarray`
    to_dataset = to_xarray

    def write(self, path) -> Path:
        return write_frc(self, path)


def detect_period(z_periods: np.ndarray, scale: float, rtol: float, stationarity: float = 0.05) -> int:
    """The period of a response from its states z_j at the starts of the recorded periods.

    The least p with m_p = max_j ‖z_{j+p} − z_j‖_∞ ≤ ``rtol``·scale.  A p > 1 is accepted only as
    a genuine pattern: for every q < p the mismatches a_j = ‖z_{j+q} − z_j‖ must be at least 10 m_p
    and repeat with period p (|a_{j+p} − a_j| ≤ ``stationarity`` max a) — a decaying transient with
    a negative multiplier (which also makes m_2 ≪ m_1) is not a period-2 response.  0 if none.
    """
    zb = np.asarray(z_periods, dtype=float)
    M = zb.shape[0] - 1
    tol = rtol * max(scale, 1e-300)
    seqs = {p: np.max(np.abs(zb[p:] - zb[:-p]), axis=1) for p in range(1, M + 1)}
    for p in range(1, M + 1):
        mp = float(np.max(seqs[p]))
        if mp > tol:
            continue
        if p == 1:
            return 1
        ok = True
        for q in range(1, p):
            a = seqs[q]
            drift = np.abs(a[p:] - a[:-p]) if a.size > p else np.zeros(0)
            if np.min(a) < 10 * mp or (drift.size and np.max(drift) > stationarity * np.max(a)):
                ok = False
                break
        if ok:
            return p
    return 0


# ------------------------------------------------------------------------------------------------
# sweeps
# ------------------------------------------------------------------------------------------------
def sweep(
    model,
    omegas,
    options: SweepOptions | None = None,
    *,
    z0=None,
    method: str | Exact | ScipySweep = "exact",
    progress: bool = True,
) -> SweepResult:
    """A brute-force FRC sweep (the paper's procedure; see the module docstring).

    Parameters
    ----------
    model : FullModel or ReducedModel
        Anything with ``runtime(omega) -> PWAModel``.
    omegas : array_like or str
        Frequencies (any order; visited increasing for ``direction="up"``, decreasing for
        ``"down"``) or a grid ``"START:STOP:STEP"``.
    options : SweepOptions, optional
    z0 : array_like, shape (n,), optional
        State at the first frequency (default: rest, z = 0).
    method : "exact", Exact, "scipy" or ScipySweep
        The integrator, as in :func:`pwlreduce.engine.simulate`: the exact engine (with its
        options), or the scipy reference (``"scipy"`` means ``ScipySweep()``).
    progress : bool
        Show a progress bar (only on a terminal).

    Returns
    -------
    SweepResult
    """
    check_model(model, who="sweep: ")
    options = options or SweepOptions()
    grid = np.unique(parse_grid(omegas))
    if options.direction == "down":
        grid = grid[::-1]
    if isinstance(method, str) and method in ("exact", "scipy"):
        method = Exact() if method == "exact" else ScipySweep()
    if not isinstance(method, (Exact, ScipySweep)):
        raise ParameterError(f"sweep: 'method' must be 'exact', 'scipy', an Exact or a ScipySweep, got {method!r}")
    label = "exact" if isinstance(method, Exact) else f"scipy:{method.method}"
    F = grid.size
    total = options.periods + options.record
    n_sliding = 0
    with single_blas(), progress_bar(F, f"{options.algorithm} ({label})", progress) as bar:
        rt0 = model.runtime(float(grid[0]))  # (a model's Ω-independent set-up: on one BLAS thread too)
        n, no = rt0.n_states, len(rt0.output_names)
        z = np.zeros(n) if z0 is None else np.asarray(z0, dtype=float).reshape(n)
        maxima = np.empty((F, no))
        minima = np.empty((F, no))
        period = np.zeros(F, dtype=np.int64)
        z_end = np.empty((F, n))
        y_end = np.empty((F, no))
        for i, om in enumerate(grid):
            rt = model.runtime(float(om))
            if isinstance(method, Exact):
                res = PeriodMap(rt, method, options.max_events_per_period).run(
                    z, total, record=options.record, log_events=0
                )
                assert res.maxima is not None and res.minima is not None and res.z_periods is not None  # record ≥ 1
                mx, mn, zb, z = res.maxima, res.minima, res.z_periods, res.z_end
                n_sliding += res.sliding
            else:
                mx, mn, zb, z = _reference_window(rt, z, options.periods, options.record, method)
            maxima[i], minima[i], z_end[i] = mx, mn, z
            y_end[i] = rt.lift(z, total * rt.period)  # the window ends at t = total·T
            scale = float(max(np.max(np.abs(mx)), np.max(np.abs(mn))))
            period[i] = detect_period(zb, scale, options.period_rtol)
            bar.advance(1, description=f"{options.algorithm} Ω = {om:.4g}")
    attrs = model_attrs(model)
    attrs.update(method=options.algorithm, periods=int(options.periods), record=int(options.record), engine=label)
    if n_sliding:
        attrs["n_sliding_frequencies"] = n_sliding
    return SweepResult(
        grid.astype(float),
        maxima,
        minima,
        period,
        z_end,
        tuple(rt0.output_names),
        tuple(rt0.state_names),
        options.algorithm,
        attrs,
        y_end,
    )


def _reference_window(rt, z0, periods: int, record: int, eng: ScipySweep):
    """One frequency of the sweep with the scipy reference driver: (maxima, minima, z at period starts, z_end).

    The transient and each recorded period are separate runs (the region is re-read at each start);
    a model with jump surfaces follows its sliding motions (Filippov).
    """
    T = rt.period
    mode = "stop" if rt.continuous else "filippov"
    kw: dict[str, Any] = dict(sliding=mode, max_events=None, who=f"sweep (scipy reference, Ω = {rt.omega:g})")
    z = np.array(z0, dtype=float)
    if periods:
        z = run_reference(rt, 0.0, periods * T, z, eng, **kw).z_end
    zb = np.full((record + 1, rt.n_states), np.nan)
    zb[0] = z
    omax = np.full(len(rt.output_names), -np.inf)
    omin = np.full(len(rt.output_names), np.inf)
    for q in range(record):
        ta, tb = (periods + q) * T, (periods + q + 1) * T
        run = run_reference(rt, ta, tb, z, eng, windows=[(ta, tb)], **kw)
        assert run.maxima is not None and run.minima is not None  # windows given
        np.maximum(omax, run.maxima[0], out=omax)
        np.minimum(omin, run.minima[0], out=omin)
        z = zb[q + 1] = run.z_end
    return omax, omin, zb, z


# ------------------------------------------------------------------------------------------------
# one entry for every method
# ------------------------------------------------------------------------------------------------
def compute_frc(
    model,
    omegas,
    algorithm: str = "sweep-up",
    *,
    periods: int = 60,
    record: int = 4,
    options=None,
    progress: bool = True,
):
    """An FRC by ``algorithm`` in :data:`FRC_METHODS` (the CLI's ``frc --method``).

    ``sweep-up``/``sweep-down`` run :func:`sweep` (``options``: a :class:`SweepOptions`, else one is
    built from ``periods``/``record``); ``continuation`` runs
    :func:`~pwlreduce.branches.continuation` over [min, max] of the grid, with the branches
    also solved exactly at every grid frequency they cross (``options``: a
    :class:`~pwlreduce.branches.ContinuationOptions`).
    """
    grid = parse_grid(omegas)
    if algorithm in ("sweep-up", "sweep-down"):
        check_model(model, who="compute_frc: ")
        if options is None:
            options = SweepOptions(periods=periods, record=record, direction=algorithm.split("-")[1])
        return sweep(model, grid, options, progress=progress)
    if algorithm == "continuation":
        return continuation(
            model, (float(grid.min()), float(grid.max())), grid=grid, options=options, progress=progress
        )
    raise ParameterError(f"compute_frc: unknown FRC algorithm {algorithm!r}; valid: {', '.join(FRC_METHODS)}")
