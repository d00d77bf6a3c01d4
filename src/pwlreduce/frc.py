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
* :class:`ScipySweep` — the scipy reference driver (:mod:`pwlreduce.simulate.reference`):
  ``solve_ivp`` restarted at every crossing (located by its event finder; Filippov sliding for a
  model with jump surfaces), with extrema refined by ``brentq`` on the derivative of each output
  along the dense output — the independent reference.

Results are :class:`SweepResult` or :class:`~pwlreduce.continuation.ContinuationResult`; both
convert to an ``xarray.Dataset`` (:func:`to_dataset`) with dimensions ``omega`` and ``state``, and
:func:`write_frc` writes CSV or netCDF by the file's suffix.  :func:`frc_error` is Eq. (60).
"""

from __future__ import annotations

import contextlib
import json
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np

from .errors import ParameterError
from .periodic import PeriodMap, check_events_per_period, single_blas
from .simulate.reference import run_reference
from .simulate.strategies import Exact, ScipySweep

__all__ = [
    "SweepOptions",
    "ScipySweep",
    "SweepResult",
    "sweep",
    "parse_grid",
    "compute_frc",
    "to_dataset",
    "write_frc",
    "read_frc",
    "frc_error",
    "write_error",
    "detect_period",
    "FRC_METHODS",
]

#: the methods of :func:`compute_frc` and the command line
FRC_METHODS = ("sweep-up", "sweep-down", "continuation")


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
        if isinstance(self.periods, bool) or not isinstance(self.periods, (int, np.integer)) or self.periods < 0:
            raise ParameterError(f"SweepOptions: 'periods' must be an integer ≥ 0, got {self.periods!r}")
        if isinstance(self.record, bool) or not isinstance(self.record, (int, np.integer)) or self.record < 1:
            raise ParameterError(f"SweepOptions: 'record' must be an integer ≥ 1, got {self.record!r}")
        if self.direction not in ("up", "down"):
            raise ParameterError(f"SweepOptions: 'direction' must be 'up' or 'down', got {self.direction!r}")
        if not (0 < float(self.period_rtol) < 1):
            raise ParameterError(f"SweepOptions: 'period_rtol' must be in (0, 1), got {self.period_rtol!r}")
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

    A sequence of numbers is returned as an array (validated: finite, > 0).
    """
    if not isinstance(text, str):
        arr = np.asarray(text, dtype=float).reshape(-1)
        if arr.size == 0 or not np.all(np.isfinite(arr)) or np.any(arr <= 0):
            raise ParameterError("frequency grid: expected finite frequencies > 0")
        return arr
    parts = text.split(":")
    if len(parts) != 3:
        raise ParameterError(f"frequency grid must be START:STOP:STEP, got {text!r}")
    try:
        start, stop, step = (float(p) for p in parts)
    except ValueError:
        raise ParameterError(f"frequency grid START:STOP:STEP must hold three numbers, got {text!r}") from None
    if not all(math.isfinite(v) for v in (start, stop, step)):
        raise ParameterError(f"frequency grid {text!r}: START, STOP and STEP must be finite")
    if start <= 0 or stop <= 0:
        raise ParameterError(f"frequency grid {text!r}: START and STOP must be > 0")
    if step <= 0:
        raise ParameterError(f"frequency grid {text!r}: STEP must be > 0")
    if stop < start:
        raise ParameterError(f"frequency grid {text!r}: STOP must be ≥ START (use --method sweep-down to go down)")
    n = int(math.floor((stop - start) / step * (1 + 1e-12) + 1e-9)) + 1
    decimals = max(_decimals(parts[0]), _decimals(parts[2]))
    grid = start + step * np.arange(n)
    return np.round(grid, min(decimals + 3, 15)) if decimals is not None else grid


def _decimals(s: str) -> int:
    s = s.strip().lower()
    if "e" in s:
        mant, _, exp = s.partition("e")
        return max(0, _decimals(mant) - int(exp))
    return len(s.partition(".")[2])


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
        Model state at the end of each frequency's window (carried on to the next).
    output_names : tuple of str
        Names of the ``state`` dimension (the lifted full state).
    state_names : tuple of str
        The model's own states.
    method : str
        ``"sweep-up"`` or ``"sweep-down"``.
    attrs : dict
        Metadata (model, variant, ε, periods, record, engine, …).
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

    def __len__(self) -> int:
        return int(self.omega.size)

    def column(self, name: str) -> np.ndarray:
        """A CSV column by name: ``omega``, ``period``, ``<state>_max``, ``<state>_min``."""
        return _column(self, name)

    def to_dataset(self):
        return to_dataset(self)

    def write(self, path) -> Path:
        return write_frc(self, path)


def _column(res, name: str) -> np.ndarray:
    if name in ("omega", "period"):
        return getattr(res, name)
    stem, _, kind = name.rpartition("_")
    if kind in ("max", "min") and stem in res.output_names:
        i = res.output_names.index(stem)
        return (res.maxima if kind == "max" else res.minima)[:, i]
    raise ParameterError(f"unknown column {name!r}; columns: omega, period, " + ", ".join(
        f"{s}_max, {s}_min" for s in res.output_names))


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
# progress bar
# ------------------------------------------------------------------------------------------------
class _NoBar:
    def advance(self, n: float = 1.0, **fields):
        pass

    def update(self, **fields):
        pass


@contextlib.contextmanager
def progress_bar(total: float | None, description: str, enabled: bool = True):
    """A rich progress bar on stderr (only when ``enabled`` and stderr is a terminal).

    Yields an object with ``advance(n)`` and ``update(description=..., completed=...)``.
    """
    show = bool(enabled)
    if show:
        try:
            from rich.console import Console

            console = Console(stderr=True)
            show = console.is_terminal
        except Exception:  # pragma: no cover - rich missing or broken terminal
            show = False
    if not show:
        yield _NoBar()
        return
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TaskProgressColumn, TextColumn, TimeElapsedColumn

    counted = isinstance(total, (int, np.integer))
    columns = [TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn() if counted else TaskProgressColumn(),
               TimeElapsedColumn()]
    with Progress(*columns, console=console, transient=True) as prog:
        task = prog.add_task(description, total=total)

        class _Bar:
            def advance(self, n: float = 1.0, **fields):
                prog.update(task, advance=n, **fields)

            def update(self, **fields):
                prog.update(task, **fields)

        yield _Bar()


# ------------------------------------------------------------------------------------------------
# sweeps
# ------------------------------------------------------------------------------------------------
def _model_attrs(model) -> dict:
    attrs = {}
    sysm = getattr(model, "system", None)
    if sysm is not None:
        attrs["model"] = str(getattr(sysm, "name", ""))
        attrs["eps"] = float(sysm.eps)
        params = dict(getattr(sysm, "params", {}) or {})
        if params:
            attrs["params"] = json.dumps({str(k): float(v) for k, v in params.items()})
    variant = getattr(model, "variant", None)
    if variant is not None:
        attrs["variant"] = str(variant)
    order = getattr(model, "order", None)
    if order is not None and getattr(model, "kind", "full") != "full":
        attrs["order"] = str(order)
    return attrs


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
        The integrator, as in :func:`pwlreduce.simulate.simulate`: the exact engine (with its
        options), or the scipy reference (``"scipy"`` means ``ScipySweep()``).
    progress : bool
        Show a progress bar (only on a terminal).

    Returns
    -------
    SweepResult
    """
    options = options or SweepOptions()
    grid = np.unique(parse_grid(omegas))
    if options.direction == "down":
        grid = grid[::-1]
    if isinstance(method, str) and method in ("exact", "scipy"):
        method = Exact() if method == "exact" else ScipySweep()
    if not isinstance(method, (Exact, ScipySweep)):
        raise ParameterError(f"sweep: 'method' must be 'exact', 'scipy', an Exact or a ScipySweep, got {method!r}")
    exact = isinstance(method, Exact)
    label = "exact" if exact else f"scipy:{method.method}"
    rt0 = model.runtime(float(grid[0]))
    n, no = rt0.n_states, len(rt0.output_names)
    z = np.zeros(n) if z0 is None else np.asarray(z0, dtype=float).reshape(n)
    F = grid.size
    maxima = np.empty((F, no))
    minima = np.empty((F, no))
    period = np.zeros(F, dtype=np.int64)
    z_end = np.empty((F, n))
    total = options.periods + options.record
    n_sliding = 0
    with single_blas(), progress_bar(F, f"{options.algorithm} ({label})", progress) as bar:
        for i, om in enumerate(grid):
            rt = model.runtime(float(om))
            if exact:
                res = PeriodMap(rt, method, options.max_events_per_period).run(
                    z, total, record=options.record, log_events=0)
                mx, mn, zb, z = res.maxima, res.minima, res.z_periods, res.z_end
                n_sliding += res.sliding
            else:
                mx, mn, zb, z = _reference_window(rt, z, options.periods, options.record, method)
            maxima[i], minima[i], z_end[i] = mx, mn, z
            scale = float(max(np.max(np.abs(mx)), np.max(np.abs(mn))))
            period[i] = detect_period(zb, scale, options.period_rtol)
            bar.advance(1, description=f"{options.algorithm} Ω = {om:.4g}")
    attrs = _model_attrs(model)
    attrs.update(method=options.algorithm, periods=int(options.periods), record=int(options.record), engine=label)
    if n_sliding:
        attrs["n_sliding_frequencies"] = n_sliding
    return SweepResult(grid.astype(float), maxima, minima, period, z_end, tuple(rt0.output_names),
                       tuple(rt0.state_names), options.algorithm, attrs)


def _reference_window(rt, z0, periods: int, record: int, eng: ScipySweep):
    """One frequency of the sweep with the scipy reference driver: (maxima, minima, z at period starts, z_end).

    The transient and each recorded period are separate runs (the region is re-read at each start);
    a model with jump surfaces follows its sliding motions (Filippov).
    """
    T = rt.period
    mode = "stop" if rt.continuous else "filippov"
    kw = dict(sliding=mode, max_events=None, who=f"sweep (scipy reference, Ω = {rt.omega:g})")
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
        np.maximum(omax, run.maxima[0], out=omax)
        np.minimum(omin, run.minima[0], out=omin)
        z = zb[q + 1] = run.z_end
    return omax, omin, zb, z


# ------------------------------------------------------------------------------------------------
# one entry for every method
# ------------------------------------------------------------------------------------------------
def compute_frc(model, omegas, algorithm: str = "sweep-up", *, periods: int = 60, record: int = 4,
                options=None, progress: bool = True):
    """An FRC by ``algorithm`` in :data:`FRC_METHODS` (the CLI's ``frc --method``).

    ``sweep-up``/``sweep-down`` run :func:`sweep` (``options``: a :class:`SweepOptions`, else one is
    built from ``periods``/``record``); ``continuation`` runs
    :func:`~pwlreduce.continuation.continuation` over [min, max] of the grid, with the branches
    also solved exactly at every grid frequency they cross (``options``: a
    :class:`~pwlreduce.continuation.ContinuationOptions`).
    """
    grid = parse_grid(omegas)
    if algorithm in ("sweep-up", "sweep-down"):
        if options is None:
            options = SweepOptions(periods=periods, record=record, direction=algorithm.split("-")[1])
        return sweep(model, grid, options, progress=progress)
    if algorithm == "continuation":
        from .continuation import continuation

        return continuation(model, (float(grid.min()), float(grid.max())), grid=grid, options=options,
                            progress=progress)
    raise ParameterError(f"compute_frc: unknown FRC algorithm {algorithm!r}; valid: {', '.join(FRC_METHODS)}")


# ------------------------------------------------------------------------------------------------
# datasets and files
# ------------------------------------------------------------------------------------------------
def to_dataset(result):
    """An ``xarray.Dataset`` with dimensions ``omega`` and ``state``.

    Variables: ``maxima``, ``minima`` (omega, state), ``period`` (omega); for continuation results
    also ``branch``, ``stable``, ``on_grid`` (omega), the Floquet multipliers
    ``multiplier_real``/``multiplier_imag`` (omega, floquet), the orbit's initial state ``z0``
    (omega, component), and the special points ``special_kind``, ``special_omega``,
    ``special_index``, ``special_branch`` (special).
    """
    import xarray as xr

    if isinstance(result, xr.Dataset):
        return result
    if hasattr(result, "to_dataset") and not isinstance(result, SweepResult):
        return result.to_dataset()
    ds = xr.Dataset(
        {
            "maxima": (("omega", "state"), np.asarray(result.maxima)),
            "minima": (("omega", "state"), np.asarray(result.minima)),
            "period": (("omega",), np.asarray(result.period, dtype=np.int64)),
            "z_end": (("omega", "component"), np.asarray(result.z_end)),
        },
        coords={"omega": np.asarray(result.omega, float), "state": list(result.output_names),
                "component": list(result.state_names)},
        attrs={k: v for k, v in result.attrs.items()},
    )
    ds.attrs["method"] = result.method
    return ds


def _csv_columns(ds) -> tuple[list[str], list[np.ndarray]]:
    names = ["omega", "period"]
    cols = [ds["omega"].values, ds["period"].values]
    for i, s in enumerate(ds["state"].values):
        names += [f"{s}_max", f"{s}_min"]
        cols += [ds["maxima"].values[:, i], ds["minima"].values[:, i]]
    if "branch" in ds:
        names += ["branch", "stable"]
        cols += [ds["branch"].values, ds["stable"].values]
    return names, cols


def _fmt(v) -> str:
    if isinstance(v, (bool, np.bool_)):
        return "True" if v else "False"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    return repr(float(v)) if np.isfinite(v) else "nan"


def write_frc(result, path) -> Path:
    """Write an FRC to ``path``: netCDF for ``.nc``, CSV for ``.csv`` (header ``omega,period,x1_max,...``).

    A continuation CSV adds the columns ``branch,stable``; its special points (kind, Ω, row index,
    branch) go to a second file ``<stem>.special.csv`` next to it.
    """
    path = Path(path)
    ds = to_dataset(result)
    suffix = path.suffix.lower()
    if suffix == ".nc":
        out = ds.copy()
        for k, v in list(out.attrs.items()):
            if isinstance(v, (bool, np.bool_)):
                out.attrs[k] = int(v)
            elif v is None:
                del out.attrs[k]
        if "stable" in out:
            out["stable"] = out["stable"].astype(np.int8)
            out["stable"].attrs["flag_values"] = "0: unstable, 1: stable"
        if "on_grid" in out:
            out["on_grid"] = out["on_grid"].astype(np.int8)
        out.to_netcdf(path, engine="h5netcdf")
        return path
    if suffix != ".csv":
        raise ParameterError(f"FRC output file must end in .csv or .nc, got {path.name!r}")
    names, cols = _csv_columns(ds)
    lines = [",".join(names)]
    for row in zip(*cols):
        lines.append(",".join(_fmt(v) for v in row))
    path.write_text("\n".join(lines) + "\n")
    if "special_kind" in ds and ds.sizes.get("special", 0):
        sp = path.with_name(path.stem + ".special.csv")
        rows = ["kind,omega,index,branch"]
        for kd, om, ix, br in zip(ds["special_kind"].values, ds["special_omega"].values,
                                  ds["special_index"].values, ds["special_branch"].values):
            rows.append(f"{kd},{_fmt(float(om))},{int(ix)},{int(br)}")
        sp.write_text("\n".join(rows) + "\n")
    return path


def read_frc(path):
    """Read an FRC written by :func:`write_frc` (CSV or netCDF) as an ``xarray.Dataset``."""
    import xarray as xr

    path = Path(path)
    if path.suffix.lower() == ".nc":
        ds = xr.load_dataset(path, engine="h5netcdf")
        if "stable" in ds:
            ds["stable"] = ds["stable"].astype(bool)
        if "on_grid" in ds:
            ds["on_grid"] = ds["on_grid"].astype(bool)
        return ds
    if path.suffix.lower() != ".csv":
        raise ParameterError(f"FRC file must end in .csv or .nc, got {path.name!r}")
    text = path.read_text().strip().splitlines()
    if not text:
        raise ParameterError(f"FRC file {path} is empty")
    header = [h.strip() for h in text[0].split(",")]
    if header[:1] != ["omega"]:
        raise ParameterError(f"FRC file {path}: the first column must be 'omega', got {header[:1]}")
    rows = [line.split(",") for line in text[1:] if line.strip()]
    if any(len(r) != len(header) for r in rows):
        raise ParameterError(f"FRC file {path}: every row must have {len(header)} fields")
    data = {h: [r[i].strip() for r in rows] for i, h in enumerate(header)}
    states = [h[:-4] for h in header if h.endswith("_max") and f"{h[:-4]}_min" in header]
    if not states:
        raise ParameterError(f"FRC file {path}: no '<state>_max,<state>_min' columns")
    omega = np.array(data["omega"], dtype=float)
    vars_ = {
        "maxima": (("omega", "state"), np.array([data[f"{s}_max"] for s in states], dtype=float).T.reshape(-1, len(states))),
        "minima": (("omega", "state"), np.array([data[f"{s}_min"] for s in states], dtype=float).T.reshape(-1, len(states))),
    }
    if "period" in data:
        vars_["period"] = (("omega",), np.array(data["period"], dtype=float).astype(np.int64))
    if "branch" in data:
        vars_["branch"] = (("omega",), np.array(data["branch"], dtype=float).astype(np.int64))
    if "stable" in data:
        vars_["stable"] = (("omega",), np.array([v.lower() in ("true", "1", "1.0") for v in data["stable"]]))
    return xr.Dataset(vars_, coords={"omega": omega, "state": states}, attrs={"source": str(path)})


# ------------------------------------------------------------------------------------------------
# error metric (Eq. 60)
# ------------------------------------------------------------------------------------------------
def _amplitude_by_omega(ds, state: str, rtol: float) -> dict:
    """{rounded Ω key: (Ω, max of ``state``)}; several rows at one Ω (a continuation) → the largest stable one."""
    import xarray as xr  # noqa: F401

    if state not in list(ds["state"].values):
        raise ParameterError(f"state {state!r} is not in the FRC; states: {', '.join(map(str, ds['state'].values))}")
    om = ds["omega"].values
    u = ds["maxima"].sel(state=state).values
    ok = np.ones(om.size, bool)
    if "stable" in ds:
        ok &= ds["stable"].values.astype(bool)
    if "on_grid" in ds:
        ok &= ds["on_grid"].values.astype(bool)
    out: dict = {}
    for w, v, good in zip(om, u, ok):
        if not good:
            continue
        key = _omega_key(w, rtol)
        if key not in out or v > out[key][1]:
            out[key] = (float(w), float(v))
    return out


def _omega_key(w: float, rtol: float) -> int:
    return int(round(float(w) / rtol))


def frc_error(ref, other, state: str = "x1", *, rtol: float = 1e-9):
    """The relative amplitude error E(Ω) = (u(Ω) − ũ(Ω)) / u(Ω) of Eq. (60).

    u is the maximum of ``state`` over the recorded window in the reference FRC ``ref`` (the full
    model), ũ the same in ``other`` (a ROM), on the frequencies the two have in common (matched to
    ``rtol``·1 in Ω).  Sweeps must be on the same grid.  A continuation result contributes, at each
    grid frequency, its largest *stable* maximum there.

    Parameters
    ----------
    ref, other : SweepResult, ContinuationResult, xarray.Dataset, or path of an FRC file
    state : str
    rtol : float
        Frequencies closer than this are the same grid point.

    Returns
    -------
    xarray.Dataset
        Variable ``E`` on dimension ``omega`` (also ``u_ref``, ``u_other``).
    """
    import xarray as xr

    dss = [read_frc(x) if isinstance(x, (str, Path)) else to_dataset(x) for x in (ref, other)]
    a, b = (_amplitude_by_omega(d, state, rtol) for d in dss)
    sweepish = ["branch" not in d for d in dss]
    if all(sweepish) and set(a) != set(b):
        only_a = sorted(v[0] for k, v in a.items() if k not in b)[:3]
        only_b = sorted(v[0] for k, v in b.items() if k not in a)[:3]
        raise ParameterError(
            "frc_error: the two FRCs are not on the same frequency grid "
            f"(only in REF: {only_a}…, only in OTHER: {only_b}…); compute them on one grid"
        )
    keys = sorted(set(a) & set(b), key=lambda k: a[k][0])
    if not keys:
        raise ParameterError("frc_error: the two FRCs have no frequency in common")
    om = np.array([a[k][0] for k in keys])
    u = np.array([a[k][1] for k in keys])
    ut = np.array([b[k][1] for k in keys])
    with np.errstate(divide="ignore", invalid="ignore"):
        E = (u - ut) / u
    return xr.Dataset({"E": (("omega",), E), "u_ref": (("omega",), u), "u_other": (("omega",), ut)},
                      coords={"omega": om}, attrs={"state": state, "definition": "E = (u - u_tilde) / u (Eq. 60)"})


def write_error(err, path) -> Path:
    """Write the error metric as CSV with columns ``omega,E`` (or netCDF for ``.nc``)."""
    path = Path(path)
    if path.suffix.lower() == ".nc":
        err.to_netcdf(path, engine="h5netcdf")
        return path
    if path.suffix.lower() != ".csv":
        raise ParameterError(f"error output file must end in .csv or .nc, got {path.name!r}")
    lines = ["omega,E"] + [f"{_fmt(w)},{_fmt(e)}" for w, e in zip(err["omega"].values, err["E"].values)]
    path.write_text("\n".join(lines) + "\n")
    return path
