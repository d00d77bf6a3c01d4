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
* :class:`ScipySweep` — ``scipy.integrate.solve_ivp`` restarted at every crossing (located by its
  event finder), with extrema refined by ``brentq`` on the derivative of each output along the
  dense output — the independent reference.

Results are :class:`SweepResult` or :class:`~pwlreduce.continuation.ContinuationResult`; both
convert to an ``xarray.Dataset`` (:func:`to_dataset`) with dimensions ``omega`` and ``state``, and
:func:`write_frc` writes CSV or netCDF by the file's suffix.  :func:`frc_error` is Eq. (60).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np

from . import _util
from ._util import FRC_METHODS, progress_bar, single_blas
from .errors import ParameterError
from .frc_io import frc_error, model_attrs, read_frc, result_column, to_dataset, write_error, write_frc
from .periodic import ExactStepping, PeriodMap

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

# FRC_METHODS (the methods of compute_frc and the command line) and the file functions
# (write_frc, read_frc, to_dataset, frc_error, write_error) live in pwlreduce._util and
# pwlreduce.frc_io; they are re-exported here.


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
    stepping : ExactStepping
        Step control of the exact engine.
    """

    periods: int = 60
    record: int = 4
    direction: str = "up"
    period_rtol: float = 1e-3
    stepping: ExactStepping = field(default_factory=ExactStepping)

    def __post_init__(self):
        _util.integer("SweepOptions", "periods", self.periods, 0)
        _util.integer("SweepOptions", "record", self.record, 1)
        _util.choice("SweepOptions", "direction", self.direction, ("up", "down"))
        _util.number_in("SweepOptions", "period_rtol", self.period_rtol, 0.0, 1.0)
        if not isinstance(self.stepping, ExactStepping):
            raise ParameterError("SweepOptions: 'stepping' must be an ExactStepping")

    @property
    def method(self) -> str:
        return f"sweep-{self.direction}"


@dataclass(frozen=True)
class ScipySweep:
    """The scipy engine of :func:`sweep`: ``solve_ivp`` restarted at every crossing.

    Parameters
    ----------
    method : str
        A ``solve_ivp`` method (default DOP853: explicit, accurate at tight tolerances).
    rtol, atol : float
    jacobian : bool
        Give the implicit methods (Radau, BDF, LSODA) the analytic Jacobian M_r.
    restart_at_events : bool
        Locate every crossing with solve_ivp's event finder and restart in the new region (the
        default); False integrates the piecewise field across the switches in one go (cheaper,
        less accurate at the kinks; the extrema are still refined on the dense output).
    """

    method: str = "DOP853"
    rtol: float = 1e-10
    atol: float = 1e-12
    jacobian: bool = True
    restart_at_events: bool = True

    def __post_init__(self):
        if self.method not in ("RK45", "RK23", "DOP853", "Radau", "BDF", "LSODA"):
            raise ParameterError(f"ScipySweep: unknown solve_ivp method {self.method!r}")
        if not (0 < float(self.rtol) < 1) or not (float(self.atol) > 0):
            raise ParameterError("ScipySweep: 'rtol' must be in (0, 1) and 'atol' > 0")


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
    if not isinstance(text, str):
        arr = np.asarray(text, dtype=float).reshape(-1)
        if arr.size == 0 or not np.all(np.isfinite(arr)) or np.any(arr <= 0):
            raise ParameterError("frequency grid: expected finite frequencies > 0")
        return arr
    return _util.step_range(text, "frequency grid")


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
        return result_column(self, name)

    def to_dataset(self):
        return to_dataset(self)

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
    engine: str | ScipySweep = "exact",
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
    engine : "exact" or ScipySweep
        The exact kernel, or the scipy reference (``"scipy"`` means ``ScipySweep()``).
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
    if engine == "scipy":
        engine = ScipySweep()
    if not (engine == "exact" or isinstance(engine, ScipySweep)):
        raise ParameterError(f"sweep: 'engine' must be 'exact', 'scipy' or a ScipySweep, got {engine!r}")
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
    with single_blas(), progress_bar(F, f"{options.method} ({'exact' if engine == 'exact' else 'scipy:' + engine.method})",
                                     progress) as bar:
        for i, om in enumerate(grid):
            rt = model.runtime(float(om))
            if engine == "exact":
                # (not PeriodMap.of: its phase table would stay cached in every runtime model)
                res = PeriodMap(rt, options.stepping).run(z, total, record=options.record, log_events=0,
                                                          max_logged_events=1)
                mx, mn, zb, z = res.maxima, res.minima, res.z_periods, res.z_end
                n_sliding += res.sliding
            else:
                mx, mn, zb, z = _scipy_window(rt, z, options.periods, options.record, engine)
            maxima[i], minima[i], z_end[i] = mx, mn, z
            scale = float(max(np.max(np.abs(mx)), np.max(np.abs(mn))))
            period[i] = detect_period(zb, scale, options.period_rtol)
            bar.advance(1, description=f"{options.method} Ω = {om:.4g}")
    attrs = model_attrs(model)
    attrs.update(method=options.method, periods=int(options.periods), record=int(options.record),
                 engine="exact" if engine == "exact" else f"scipy:{engine.method}")
    if n_sliding:
        attrs["n_sliding_frequencies"] = n_sliding
    return SweepResult(grid.astype(float), maxima, minima, period, z_end, tuple(rt0.output_names),
                       tuple(rt0.state_names), options.method, attrs)


def _scipy_window(rt, z0, periods: int, record: int, eng: ScipySweep):
    """One frequency of the sweep with solve_ivp: returns (maxima, minima, z at period starts, z_end)."""
    from scipy.integrate import solve_ivp
    from scipy.optimize import brentq

    n, nb = rt.n_states, rt.n_basis
    T = rt.period
    G = [rt.augmented(r) for r in range(rt.n_regions)]
    P = [np.hstack([rt.L[r], rt.K[r]]) for r in range(rt.n_regions)]
    D = [P[r] @ G[r] for r in range(rt.n_regions)]
    Sw = np.hstack([rt.S_z, rt.S_phi])
    m = rt.n_surfaces
    no = len(rt.output_names)
    omax = np.full(no, -np.inf)
    omin = np.full(no, np.inf)
    z = np.array(z0, dtype=float)
    zb = np.full((record + 1, n), np.nan)
    implicit = eng.method in ("Radau", "BDF", "LSODA")

    def bits_of(t, zz):
        s = Sw @ np.concatenate([zz, rt.phi(t)]) if m else np.zeros(0)
        return int(sum(1 << j for j in range(m) if s[j] >= 0))

    def window_extrema(sol, r, ta, tb):
        """Extrema of the outputs of region r along the dense output on [ta, tb]."""
        ts = np.asarray(sol.t)
        # sample every solver step at its ends and 3 interior points
        fine = [ts[0]]
        for a, b in zip(ts[:-1], ts[1:]):
            fine.extend(a + (b - a) * np.array([0.25, 0.5, 0.75, 1.0]))
        fine = np.clip(np.array(fine), ta, tb)
        zs = sol.sol(fine).T if sol.sol is not None else sol.y.T
        ws = np.hstack([zs, rt.phi(fine).reshape(fine.size, nb)])
        o = ws @ P[r].T
        do = ws @ D[r].T
        np.maximum(omax, o.max(axis=0), out=omax)
        np.minimum(omin, o.min(axis=0), out=omin)

        def deriv(t, i):
            return D[r][i] @ np.concatenate([sol.sol(t), rt.phi(t)])

        for i in range(no):
            idx = np.nonzero(do[:-1, i] * do[1:, i] < 0)[0]
            for k in idx:
                tm = brentq(deriv, fine[k], fine[k + 1], args=(i,), xtol=1e-15, rtol=8.9e-16, maxiter=200)
                val = P[r][i] @ np.concatenate([sol.sol(tm), rt.phi(tm)])
                omax[i] = max(omax[i], val)
                omin[i] = min(omin[i], val)

    def integrate(t0, t1, z, recording):
        """From t0 to t1 restarting at every crossing; returns z(t1)."""
        t = t0
        bits = bits_of(t, z)
        stalled = touched = -1
        while t < t1:
            r = int(rt.region_of_signs[bits])
            Mr, Nr = rt.M[r], rt.N[r]
            if eng.restart_at_events:
                def f(tt, zz, Mr=Mr, Nr=Nr):
                    return Mr @ zz + Nr @ rt.phi(tt)

                jac = (lambda tt, zz, Mr=Mr: Mr) if (implicit and eng.jacobian) else None
            else:
                f = rt.rhs
                jac = (lambda tt, zz: rt.M[rt.region(zz, tt)]) if (implicit and eng.jacobian) else None
            events, ev_surf = [], []
            if eng.restart_at_events:
                for j in range(m):
                    if j == stalled:
                        continue
                    ev_surf.append(j)
                    bit = (bits >> j) & 1

                    def ev(tt, zz, j=j, bit=bit):
                        v = Sw[j, :n] @ zz + Sw[j, n:] @ rt.phi(tt)
                        # s = 0 belongs to the side s ≥ 0: an exact zero is no crossing from it
                        return v if (v != 0.0 or not bit) else 1e-300

                    ev.terminal = True
                    ev.direction = -1.0 if bit else 1.0
                    events.append(ev)
            kw = dict(jac=jac) if jac is not None else {}
            sol = solve_ivp(f, (t, t1), z, method=eng.method, rtol=eng.rtol, atol=eng.atol,
                            events=events or None, dense_output=recording, **kw)
            if sol.status < 0:
                raise RuntimeError(f"solve_ivp failed at Ω = {rt.omega:g}: {sol.message}")
            t_new = float(sol.t[-1])
            z_new = sol.y[:, -1].copy()
            if recording:
                window_extrema(sol, r, t, t_new)
            stalled = -1
            if sol.status == 1:  # an event: flip the surface that fired
                fired = [(sol.t_events[q][0], j) for q, j in enumerate(ev_surf) if sol.t_events[q].size]
                jf = min(fired)[1]
                bits ^= 1 << jf
                if t_new - t <= 1e-13 * max(1.0, abs(t)):
                    if jf == touched:
                        # twice no progress on one surface (the state stays on it): integrate the
                        # next segment without its event
                        stalled = jf
                    touched = jf
                    t_new = max(t_new, float(np.nextafter(t, np.inf)))
                else:
                    touched = -1
            t, z = t_new, z_new
        return z

    z = integrate(0.0, periods * T, z, False) if periods else z
    zb[0] = z
    for q in range(record):
        z = integrate((periods + q) * T, (periods + q + 1) * T, z, True)
        zb[q + 1] = z
    return omax, omin, zb, z


# ------------------------------------------------------------------------------------------------
# one entry for every method
# ------------------------------------------------------------------------------------------------
def compute_frc(model, omegas, method: str = "sweep-up", *, periods: int = 60, record: int = 4,
                options=None, progress: bool = True):
    """An FRC by ``method`` in :data:`FRC_METHODS`.

    ``sweep-up``/``sweep-down`` run :func:`sweep` (``options``: a :class:`SweepOptions`, else one is
    built from ``periods``/``record``); ``continuation`` runs
    :func:`~pwlreduce.continuation.continuation` over [min, max] of the grid, with the branches
    also solved exactly at every grid frequency they cross (``options``: a
    :class:`~pwlreduce.continuation.ContinuationOptions`).
    """
    grid = parse_grid(omegas)
    if method in ("sweep-up", "sweep-down"):
        if options is None:
            options = SweepOptions(periods=periods, record=record, direction=method.split("-")[1])
        return sweep(model, grid, options, progress=progress)
    if method == "continuation":
        from .continuation import continuation

        return continuation(model, (float(grid.min()), float(grid.max())), grid=grid, options=options,
                            progress=progress)
    raise ParameterError(f"unknown FRC method {method!r}; valid: {', '.join(FRC_METHODS)}")
