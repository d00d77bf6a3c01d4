"""Periodic orbits of a periodically forced PWA model: exact period maps, shooting, Floquet multipliers.

Everything here works on whole forcing periods T = 2π/Ω of a :class:`~pwlreduce.runtime.PWAModel`
(the runtime form of every model), which is what steady states, sweeps and continuation need:

* :class:`PeriodMap` — the exact k-period map z(0) ↦ z(kT) with its exact Jacobian (the monodromy
  matrix: the product of the region propagators expm(M_r Δt), and, for a Filippov model, of the
  saltation matrices at each crossing), the exact maxima and minima of every lifted output over a
  window of periods, the states at the period boundaries and the switching events.
* :func:`shoot` — Newton's method on F(z₀) = P(z₀) − z₀ with that exact Jacobian, giving a
  :class:`PeriodicOrbit` with its Floquet multipliers and stability.

How the period map is exact
---------------------------
It is one run of the engine (:func:`pwlreduce.engine.exact.run_exact`, or for a model with
jump surfaces the Filippov layer :func:`pwlreduce.engine.filippov.run_filippov`) from t = 0 to
kT with

* *period marks* at the recorded period boundaries (the states ``z_periods``);
* *output watches* from the first recorded period on: the lifted outputs o = L_r z + K_r φ are
  exponential polynomials inside a region, their derivatives ȯ are certified and root-found like
  the switching functions, so the window's maxima/minima are the largest/smallest of the segment
  ends, the marks and the interior extrema (roots of ȯ) — exact to round-off, not to a sampling;
* the Jacobian (region propagators, saltation matrices at crossings and sliding onsets, the
  sliding flow's Jacobian) when asked.

Sliding motions of a Filippov model are followed by the same engine; along a sliding phase the
outputs whose lift is the same on both sides of the surface stay exact, the Filippov-weighted lift
of the others is sampled densely and refined (see :mod:`pwlreduce.engine.filippov`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import lapack as _lapack

from ._util import integer, positive_float, single_blas  # (single_blas: re-exported, it was defined here)
from .engine.exact import ExactRun, run_exact
from .engine.filippov import FilippovRun, run_filippov
from .engine.strategies import Exact
from .errors import ConvergenceError, InitialStateError, ParameterError, TooManyEventsError
from .runtime.form import PWAModel

__all__ = [
    "ShootingOptions",
    "PeriodMap",
    "PeriodMapResult",
    "PeriodicOrbit",
    "shoot",
    "period_map",
    "floquet_multipliers",
    "as_runtime",
    "single_blas",
]


# ------------------------------------------------------------------------------------------------
# options
# ------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ShootingOptions:
    """Options of :func:`shoot`.

    Parameters
    ----------
    tol : float
        Converged when ‖P(z₀) − z₀‖_∞ ≤ tol · max(1, ‖z₀‖_∞).
    max_iter : int
        Newton iterations.
    warmup_periods : int
        Without an initial guess, integrate this many periods from rest (z = 0) first.
    method : Exact
        Options of the exact engine (:class:`pwlreduce.engine.Exact`).
    max_events_per_period : int
        Stop with :class:`~pwlreduce.errors.TooManyEventsError` beyond this many switching events
        per forcing period on average (chattering).
    """

    tol: float = 1e-10
    max_iter: int = 30
    warmup_periods: int = 20
    method: Exact = field(default_factory=Exact)
    max_events_per_period: int = 1000

    def __post_init__(self):
        if not (0 < float(self.tol) < 1e-2):
            raise ParameterError(f"ShootingOptions: 'tol' must be in (0, 1e-2), got {self.tol!r}")
        if not isinstance(self.max_iter, (int, np.integer)) or self.max_iter < 1:
            raise ParameterError(f"ShootingOptions: 'max_iter' must be an integer ≥ 1, got {self.max_iter!r}")
        if not isinstance(self.warmup_periods, (int, np.integer)) or self.warmup_periods < 0:
            raise ParameterError(
                f"ShootingOptions: 'warmup_periods' must be an integer ≥ 0, got {self.warmup_periods!r}"
            )
        if not isinstance(self.method, Exact):
            raise ParameterError(f"ShootingOptions: 'method' must be an Exact(...), got {type(self.method).__name__}")
        check_events_per_period("ShootingOptions", self.max_events_per_period)


def check_events_per_period(owner: str, value) -> int:
    return integer(owner, "max_events_per_period", value, 1)


# ------------------------------------------------------------------------------------------------
# the period map
# ------------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class PeriodMapResult:
    """The outcome of :meth:`PeriodMap.run`.

    Attributes
    ----------
    z_end : ndarray, shape (n,)
        State after the last period.
    Phi : ndarray, shape (n, n) or None
        ∂z_end/∂z₀ (the monodromy matrix for a periodic orbit), when requested.
    maxima, minima : ndarray, shape (n_out,) or None
        Exact extrema of every lifted output over the recorded periods.
    z_periods : ndarray, shape (n_record + 1, n) or None
        States at the starts of the recorded periods and at the end.
    event_times : ndarray, shape (n_logged,)
    event_surfaces : ndarray of int, shape (n_logged,)
    event_up : ndarray of int, shape (n_logged,)
        1 where s_j went from < 0 to ≥ 0.
    crossings : ndarray of int, shape (n_surfaces, 2)
        Number of logged crossings of each surface downwards (column 0) and upwards (column 1).
    n_events : int
        All events, logged or not.
    sliding : bool
        True when the motion slid (a Filippov model; then the extrema come from dense samples).
    run : ExactRun or FilippovRun or None
        The engine's run itself (its region data and logged events), for derived quantities.
    """

    z_end: np.ndarray
    Phi: np.ndarray | None
    maxima: np.ndarray | None
    minima: np.ndarray | None
    z_periods: np.ndarray | None
    event_times: np.ndarray
    event_surfaces: np.ndarray
    event_up: np.ndarray
    crossings: np.ndarray
    n_events: int
    sliding: bool = False
    run: ExactRun | FilippovRun | None = None


class PeriodMap:
    """The exact k-period map of a :class:`PWAModel` on the one engine (see the module docstring).

    Parameters
    ----------
    rt : PWAModel
    method : Exact, optional
        Options of the exact engine.
    max_events_per_period : int
        Chattering guard: at most this many events per forcing period on average.
    """

    def __init__(self, rt: PWAModel, method: Exact | None = None, max_events_per_period: int = 1000):
        if not isinstance(rt, PWAModel):
            raise ParameterError(f"PeriodMap: argument 'rt' must be a PWAModel, got {type(rt).__name__}")
        method = Exact() if method is None else method
        if not isinstance(method, Exact):
            raise ParameterError(f"PeriodMap: 'method' must be an Exact(...), got {type(method).__name__}")
        self.rt = rt
        self.method = method
        self.max_events_per_period = check_events_per_period("PeriodMap", max_events_per_period)
        self._continuous = not np.count_nonzero(rt.jumps)  # (rt.continuous, without np.any's overhead)
        self._T = rt.period
        self._mark_cache: dict = {}

    @classmethod
    def of(cls, rt: PWAModel, method: Exact | None = None) -> PeriodMap:
        """The period map of ``rt`` (its compiled data is cached by the engine)."""
        return cls(rt, method)

    @property
    def n_states(self) -> int:
        return self.rt.n_states

    def run(
        self,
        z0,
        n_periods: int = 1,
        *,
        jacobian: bool = False,
        record: int = 0,
        log_events: int | None = None,
        max_logged_events: int | None = None,
        extrema: bool = True,
        segments: bool = False,
    ) -> PeriodMapResult:
        """Flow ``z0`` from t = 0 over ``n_periods`` forcing periods.

        Parameters
        ----------
        z0 : array_like, shape (n,)
        n_periods : int
        jacobian : bool
            Also return Φ = ∂z_end/∂z₀ (exact).
        record : int
            Record the extrema of every output over the last ``record`` periods (0: none) and the
            states at those period boundaries.
        log_events : int, optional
            Log the events of the last ``log_events`` periods (default: all periods).
        max_logged_events : int, optional
            Accepted for compatibility; the engine grows its event buffers as needed.
        extrema : bool
            With ``record``: also the extrema of the outputs (False: only the period-boundary
            states, which cost nothing extra; ``maxima``/``minima`` are then None).
        segments : bool
            Record the run's segments (``run.seg_t``, ``seg_r``, ``seg_z``: for dense output).
        """
        z0 = np.asarray(z0, dtype=float).reshape(-1)
        n = self.n_states
        if z0.shape != (n,):
            raise InitialStateError(f"PeriodMap.run: argument 'z0' must have shape ({n},), got {z0.shape}")
        if np.count_nonzero(np.isfinite(z0)) != n:  # (count_nonzero: the cheapest all/any on small arrays)
            raise InitialStateError("PeriodMap.run: argument 'z0' has NaN or infinite entries")
        n_periods = int(n_periods)
        if n_periods < 1:
            raise ParameterError(f"PeriodMap.run: 'n_periods' must be ≥ 1, got {n_periods}")
        rt, T = self.rt, self._T
        record = int(min(max(record, 0), n_periods))
        log_events = n_periods if log_events is None else int(min(max(log_events, 0), n_periods))
        t_end = n_periods * T
        marks = self._marks(n_periods, record) if record else None
        ext = (n_periods - record) * T if record and extrema else math.inf
        log_from = (n_periods - log_events) * T if log_events else math.inf
        max_events = self.max_events_per_period * n_periods
        try:
            # one engine run.  A model with jump surfaces takes it too while nothing slides (the
            # kernel crosses a jump surface transversally, with its saltation, and stops at a
            # sliding onset); from a sliding onset the map runs through the Filippov layer, from t = 0
            jac, who = bool(jacobian), "PeriodMap.run"
            run: ExactRun | FilippovRun = run_exact(
                rt, 0.0, t_end, z0, self.method, max_events, jac, bool(segments), who,
                marks=marks, extrema_from=ext, log_from=log_from,
            )  # fmt: skip
            if run.status == 1 and not self._continuous:
                run = run_filippov(
                    rt, 0.0, t_end, z0, self.method, max_events, jac, False, who,
                    marks=marks, extrema_from=ext, log_from=log_from,
                )  # fmt: skip
            counts, n_ev = run.counts, len(run.events) if isinstance(run, FilippovRun) else run.n_events
            assert counts is not None  # both drivers count the logged crossings per surface and side
            if isinstance(run, ExactRun):
                if run.status == 1:
                    raise ParameterError(f"PeriodMap.run: {run.message}")
                sliding = False
                raw_t, raw_s, raw_d = run.raw_events[0], run.raw_events[2], run.raw_events[4]
                kinds = run.raw_events[3]
            else:
                sliding = bool(run.intervals)
                cross = [e for e in run.events if e.kind == "crossing" and e.t >= log_from and e.region_before >= 0]
                raw_t = np.array([e.t for e in cross])
                raw_s = np.array([e.surface for e in cross], dtype=np.int64)
                raw_d = np.array([_side_entered(rt, e) for e in cross], dtype=np.int64)
                kinds = np.zeros(len(cross), np.int64)
        except TooManyEventsError:
            raise TooManyEventsError(
                f"more than {self.max_events_per_period} switching events per period on average "
                f"(Ω = {rt.omega:g}): chattering? Raise max_events_per_period if the motion is genuine"
            ) from None
        if kinds.size and np.count_nonzero(kinds):  # only the crossings
            keep = kinds == 0
            raw_t, raw_s, raw_d = raw_t[keep], raw_s[keep], raw_d[keep]
        z_periods: np.ndarray | None = None
        maxima: np.ndarray | None = None
        minima: np.ndarray | None = None
        # (an exact run's arrays are its own, made for this run: no copies; a Filippov run's may
        # be shared with its phases)
        own = isinstance(run, ExactRun)
        if record:
            assert run.mark_z is not None and run.maxima is not None and run.minima is not None  # marks given
            z_periods = run.mark_z if own else run.mark_z.copy()
            z_periods[-1] = run.z_end
            if extrema:
                maxima, minima = (run.maxima, run.minima) if own else (run.maxima.copy(), run.minima.copy())
        Phi = None
        if jacobian and run.Phi is not None:
            Phi = run.Phi if own else run.Phi.copy()
        return PeriodMapResult(
            run.z_end.copy(),
            Phi,
            maxima,
            minima,
            z_periods,
            raw_t,
            raw_s,
            (raw_d > 0).astype(np.int64),
            counts,
            int(n_ev),
            sliding,
            run,
        )

    def _marks(self, n_periods: int, record: int) -> np.ndarray:
        """The period boundaries of the recorded periods (kept per (n_periods, record); the kernel
        only reads them)."""
        key = (n_periods, record)
        got = self._mark_cache.get(key)
        if got is None:
            got = self._mark_cache[key] = np.arange(n_periods - record, n_periods + 1) * self._T
        return got


def _side_entered(rt: PWAModel, e) -> int:
    """+1 where a crossing enters s_j ≥ 0: ds_j/dt > 0 under the field of the region after it."""
    j, ph = e.surface, rt.phi(e.t)
    rate = rt.S_z[j] @ rt.field_in(e.region_after, e.t, e.z) + rt.S_phi[j] @ (rt.Lambda @ ph)
    return 1 if rate >= 0 else -1


def check_model(model, expected: str = "a FullModel or a ReducedModel", who: str = "") -> None:
    """Refuse a ``model`` without ``runtime(omega)``; a system is told how to make its model.

    Raises
    ------
    ParameterError
        "<who>argument 'model' must be <expected>, got CPWLSystem (…)".
    """
    if callable(getattr(model, "runtime", None)):
        return
    hint = ""
    if callable(getattr(model, "region", None)) and hasattr(model, "n_slow"):  # a CPWLSystem or HingeSystem
        hint = " (a system: pass pwlreduce.full_model(system) or pwlreduce.reduce(system, variant))"
    raise ParameterError(f"{who}argument 'model' must be {expected}, got {type(model).__name__}{hint}")


def as_runtime(model, omega: float | None = None) -> PWAModel:
    """The runtime form of ``model`` (a FullModel/ReducedModel, or a PWAModel) at Ω = ``omega``."""
    if isinstance(model, PWAModel):
        if omega is not None and not np.isclose(float(omega), model.omega, rtol=1e-14, atol=0):
            raise ParameterError(
                f"a PWAModel is built for Ω = {model.omega:g}; got omega = {omega!r} (pass the model itself to vary Ω)"
            )
        return model
    check_model(model, "a FullModel, a ReducedModel or a PWAModel")
    if omega is None:
        raise ParameterError("argument 'omega' is required for a model that is not a PWAModel")
    return model.runtime(positive_float(None, "omega", omega))


def period_map(
    model,
    omega: float | None,
    z0,
    n_periods: int = 1,
    *,
    jacobian: bool = True,
    record: int = 0,
    method: Exact | None = None,
) -> PeriodMapResult:
    """The exact k-period map of ``model`` at Ω from z₀ (see :class:`PeriodMap`)."""
    return PeriodMap(as_runtime(model, omega), method).run(z0, n_periods, jacobian=jacobian, record=record)


def floquet_multipliers(Phi) -> np.ndarray:
    """Eigenvalues of a monodromy matrix, sorted by decreasing modulus, shape (n,)."""
    mu = eigvals_small(np.asarray(Phi, dtype=float))
    return mu[np.argsort(-np.abs(mu), kind="stable")]


def eigvals_small(A: np.ndarray) -> np.ndarray:
    """``np.linalg.eigvals`` of a small real square matrix, shape (n,): LAPACK's geev called
    directly (the routine numpy calls, without its wrapper's cost); real when every eigenvalue is."""
    if np.count_nonzero(np.isfinite(A)) != A.size:
        raise np.linalg.LinAlgError("Array must not contain infs or NaNs")
    wr, wi, _, _, info = _lapack.dgeev(A, compute_vl=0, compute_vr=0)
    if info != 0:
        raise np.linalg.LinAlgError("Eigenvalues did not converge")
    return wr + 1j * wi if np.count_nonzero(wi) else wr


def solve_small(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``np.linalg.solve(A, b)`` for a small real system, A (n, n), b (n,): LAPACK's gesv called
    directly; raises ``np.linalg.LinAlgError`` when A is singular."""
    _, _, x, info = _lapack.dgesv(A, b)
    if info != 0:
        raise np.linalg.LinAlgError("Singular matrix")
    return x


# ------------------------------------------------------------------------------------------------
# shooting
# ------------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class PeriodicOrbit:
    """A periodic orbit of period ``n_periods`` forcing periods.

    Attributes
    ----------
    omega : float
    n_periods : int
        k: the orbit is a fixed point of the k-period map (its least period may divide k).
    z0 : ndarray, shape (n,)
        State at t = 0 (forcing phase 0).
    monodromy : ndarray, shape (n, n)
        ∂P/∂z₀ of the k-period map at z₀.
    multipliers : ndarray of complex, shape (n,)
        Floquet multipliers, by decreasing modulus.
    stable : bool
        All multipliers inside the unit circle.
    residual : float
        ‖P(z₀) − z₀‖_∞.
    n_iter : int
        Newton iterations used.
    maxima, minima : ndarray, shape (n_out,)
        Extrema of the lifted outputs over the orbit.
    least_period : int
        Smallest p dividing k with ‖z(pT) − z₀‖ ≤ 1e-7 max(1, ‖z₀‖).
    crossings : ndarray of int, shape (n_surfaces, 2)
        Crossings per surface (down, up) over the k periods: the switching signature.
    z_periods : ndarray, shape (k + 1, n)
        States at t = 0, T, …, kT.
    state_names, output_names : tuple of str
    run : ExactRun or None
        With :func:`shoot`'s ``dense_output=True``: the engine's run of the orbit over [0, kT] that
        the shooting evaluated last, its segments recorded (dense output) and the outputs'
        extrema from t = 0 (the run :func:`~pwlreduce.engine.exact.run_exact` gives from z₀ with
        segments and extrema, to the bit), which a caller that needs the orbit's dense states or
        events takes instead of running the orbit again.  None otherwise, for k > 1 (that run
        stops at the inner period boundaries, so its segments differ from a plain run's in the
        last bits) and for a Filippov run.
    """

    omega: float
    n_periods: int
    z0: np.ndarray
    monodromy: np.ndarray
    multipliers: np.ndarray
    stable: bool
    residual: float
    n_iter: int
    maxima: np.ndarray
    minima: np.ndarray
    least_period: int
    crossings: np.ndarray
    z_periods: np.ndarray | None = None
    state_names: tuple[str, ...] = ()
    output_names: tuple[str, ...] = ()
    run: ExactRun | None = field(default=None, repr=False, compare=False)

    @property
    def period(self) -> float:
        """Duration k·2π/Ω."""
        return self.n_periods * 2 * np.pi / self.omega

    @property
    def spectral_radius(self) -> float:
        return float(np.abs(self.multipliers).max())


def _least_period(zb: np.ndarray, k: int, tol: float = 1e-7) -> int:
    z0 = zb[0]
    scale = max(1.0, float(np.abs(z0).max()))
    for p in range(1, k + 1):
        if k % p == 0 and np.abs(zb[p] - z0).max() <= tol * scale:
            return p
    return k


def orbit_at(
    pm: PeriodMap, z0, k: int, *, residual: float = np.nan, n_iter: int = 0, dense_output: bool = False
) -> PeriodicOrbit:
    """Evaluate monodromy, multipliers, extrema and signature of the orbit through z₀ (k periods);
    with ``dense_output`` the run records its segments and becomes the orbit's ``run`` (None for
    a Filippov run)."""
    res = pm.run(z0, k, jacobian=True, record=k, segments=dense_output)
    run = res.run if dense_output and isinstance(res.run, ExactRun) and res.run.status == 0 else None
    return orbit_from(pm.rt, z0, k, res, residual=residual, n_iter=n_iter, run=run)


def orbit_from(
    rt: PWAModel,
    z0,
    k: int,
    res: PeriodMapResult,
    *,
    residual: float = np.nan,
    n_iter: int = 0,
    run: ExactRun | None = None,
) -> PeriodicOrbit:
    """The :class:`PeriodicOrbit` through z₀ from its k-period map run ``res`` (with the Jacobian
    and ``record=k``; without extrema its maxima and minima are NaN)."""
    assert res.Phi is not None and res.z_periods is not None  # jacobian=True, record=k
    nan = np.full(len(rt.output_names), np.nan)
    mu = floquet_multipliers(res.Phi)
    if not math.isfinite(residual):
        residual = float(np.abs(res.z_end - np.asarray(z0, float)).max())
    return PeriodicOrbit(
        omega=rt.omega,
        n_periods=k,
        z0=np.array(z0, dtype=float),
        monodromy=res.Phi,
        multipliers=mu,
        stable=bool(np.abs(mu).max() < 1.0),
        residual=residual,
        n_iter=n_iter,
        maxima=nan if res.maxima is None else res.maxima,
        minima=nan if res.minima is None else res.minima,
        least_period=_least_period(res.z_periods, k),
        crossings=res.crossings,
        z_periods=res.z_periods,
        state_names=rt.state_names,
        output_names=rt.output_names,
        run=run,
    )


def newton_fixed_point(pm: PeriodMap, z, k: int, tol: float, max_iter: int) -> tuple[np.ndarray, float, int, bool]:
    """Newton on P(z) − z = 0 with the exact Jacobian, with a backtracking safeguard.

    Returns (z, residual, iterations, converged).
    """
    z, fn, it, ok, _ = newton_fixed_point_run(pm, z, k, tol, max_iter)
    return z, fn, it, ok


def likely_converged(fn: float, f_prev: float, tol_abs: float) -> bool:
    """Whether the Newton step from a residual ``fn`` (the one before it ``f_prev``, NaN for none)
    will probably land within ``tol_abs``: quadratic convergence f⁺ ≈ C fn², with C estimated
    from the last step (fn / f_prev²) and at least 0.1."""
    c = 0.1
    if math.isfinite(f_prev) and f_prev > 0:
        c = max(c, fn / (f_prev * f_prev))
    return c * fn * fn <= tol_abs


def newton_fixed_point_run(
    pm: PeriodMap, z, k: int, tol: float, max_iter: int, evaluate=None
) -> tuple[np.ndarray, float, int, bool, PeriodMapResult]:
    """:func:`newton_fixed_point` that also returns the run at the last iterate.

    ``evaluate(z, final)`` (default: the k-period map with the Jacobian) evaluates the map;
    ``final`` says that the evaluation will probably be the converged one (see
    :func:`likely_converged`), so that the caller can ask for more there (the extrema).
    """
    if evaluate is None:

        def evaluate(zz, final):
            return pm.run(zz, k, jacobian=True)

    z = np.array(z, dtype=float)
    n = z.size
    eye = np.eye(n)
    res = evaluate(z, False)
    F = res.z_end - z
    fn = float(np.abs(F).max())
    f_prev = np.nan
    for it in range(1, max_iter + 1):
        if fn <= tol * max(1.0, float(np.abs(z).max())):
            return z, fn, it - 1, True, res
        assert res.Phi is not None  # jacobian=True
        try:
            dz = solve_small(res.Phi - eye, -F)
        except np.linalg.LinAlgError:
            dz = np.linalg.lstsq(res.Phi - eye, -F, rcond=None)[0]
        lam = 1.0
        for _ in range(12):
            zt = z + lam * dz
            final = lam == 1.0 and likely_converged(fn, f_prev, tol * max(1.0, float(np.abs(zt).max())))
            rt_ = evaluate(zt, final)
            Ft = rt_.z_end - zt
            ft = float(np.abs(Ft).max())
            if math.isfinite(ft) and (ft < fn or lam < 1e-3 or ft <= tol * max(1.0, float(np.abs(zt).max()))):
                break
            lam *= 0.5
        f_prev = fn
        z, res, F, fn = zt, rt_, Ft, ft
    return z, fn, max_iter, fn <= tol * max(1.0, float(np.abs(z).max())), res


def shoot(
    model,
    omega: float | None = None,
    z0=None,
    *,
    n_periods: int = 1,
    options: ShootingOptions | None = None,
    dense_output: bool = False,
) -> PeriodicOrbit:
    """A periodic orbit by shooting: Newton on F(z₀) = P_Ω(z₀) − z₀ with the exact monodromy.

    Parameters
    ----------
    model : FullModel, ReducedModel or PWAModel
    omega : float
        Ω (optional for a PWAModel).
    z0 : array_like, shape (n,), optional
        Initial guess; by default the state after ``options.warmup_periods`` periods from rest.
    n_periods : int
        k: look for a fixed point of the k-period map (k = 2 for a period-2 subharmonic).
    options : ShootingOptions, optional
    dense_output : bool
        Keep the orbit's last run, its segments recorded, as ``run`` of the result (see
        :class:`PeriodicOrbit`).

    Returns
    -------
    PeriodicOrbit

    Raises
    ------
    ConvergenceError
        If the residual does not fall below ``options.tol`` (relative to max(1, ‖z₀‖_∞)).
    """
    return _shoot(model, omega, z0, n_periods, options, bool(dense_output))


def _shoot(model, omega, z0, n_periods, options, segments: bool) -> PeriodicOrbit:
    """:func:`shoot` (with ``segments`` the last run kept as the orbit's ``run``, k = 1 only)."""
    options = options or ShootingOptions()
    k = int(n_periods)
    if k < 1:
        raise ParameterError(f"shoot: 'n_periods' must be an integer ≥ 1, got {n_periods!r}")
    rt = as_runtime(model, omega)
    pm = PeriodMap(rt, options.method, options.max_events_per_period)
    n = rt.n_states
    if z0 is None:
        z = np.zeros(n)
        if options.warmup_periods:
            z = pm.run(z, options.warmup_periods).z_end
    else:
        z = np.asarray(z0, dtype=float).reshape(-1)
        if z.shape != (n,):
            raise InitialStateError(f"shoot: argument 'z0' must have shape ({n},), got {z.shape}")
    with single_blas():
        z, fn, it, ok = newton_fixed_point(pm, z, k, options.tol, options.max_iter)
    if not ok:
        raise ConvergenceError(
            f"shoot: Newton did not converge at Ω = {rt.omega:g} (k = {k}): residual {fn:.3g} after {it} "
            f"iterations (tol {options.tol:g}); give a better 'z0' or raise ShootingOptions(max_iter=...)"
        )
    return orbit_at(pm, z, k, residual=fn, n_iter=it, dense_output=segments and k == 1)
