"""Event-driven Filippov simulation of runtime models with jump surfaces (the discontinuous ROM, Eq. 20).

The motion is a sequence of *phases*:

* **region phases**: the exact simulator (:mod:`._kernels`) propagates the active region in closed
  form and locates every crossing; at the arrival on a jump surface s_j = 0 it classifies the
  arrival by the normal components σ± = S_z[j]·f± + S_phi[j]·ΩΛφ of the two fields (Eq. 22:
  ρ = σ⁺σ⁻): a *crossing* if σ⁻σ⁺ > 0, an *attractive sliding* onset if σ⁻ > 0 > σ⁺;
* **sliding phases**: the state follows the Filippov convex combination F = f⁻ + α (f⁺ − f⁻),
  α = σ⁻/(σ⁻ − σ⁺), along the surface until α reaches 0 (σ⁻ = 0: the − field becomes tangent,
  the motion leaves to the − side) or 1 (σ⁺ = 0: leaves to the + side).  When the jump has a
  constant direction on the surface — the paper's ROMs — F is affine in (z, φ) and the sliding
  motion is itself a runtime model in the n − 1 coordinates of the surface, propagated exactly
  with its exits σ⁻ = 0, σ⁺ = 0 located like any other event (:mod:`._sliding`).  Otherwise
  (the general fallback) the nonlinear sliding ODE is integrated with ``solve_ivp`` DOP853 at
  rtol = :data:`ODE_RTOL`, steps ≤ 1/128 of the forcing period, with terminal events σ⁻ = 0 and
  σ⁺ = 0 (step-based detection: an exit shorter than a step could be missed, unlike the
  certified exclusion of the affine path).  After each sliding segment
  the state is put back on s_j = 0 (the lift z = U ξ + Z_φ φ, or a projection).

Rules and conventions
---------------------
* **Repulsive sliding** (σ⁻ < 0 < σ⁺: both fields point away from the surface; possible only at
  the start on the surface, or when another surface changes the fields during a sliding motion)
  has no unique solution.  Rule: leave to the side with the larger normal component |σ±|
  (ties: the + side), reported as an event of kind ``"repulsive"``.
* Events: ``"sliding-start"`` (region_after = −1), ``"sliding-end"`` (region_before = −1, region_after
  = the region the motion continues in), the crossings and grazings of the region phases, crossings
  of other surfaces during a sliding motion (region_before = region_after = −1), ``"repulsive"``.
  ``Trajectory.sliding_intervals`` lists (t_start, t_end, surface); an interval still open at the
  end of the span ends at ``t_span[1]`` without a sliding-end event.
* Samples on a sliding interval have ``region = −1``; their lifted state ``y_full`` is the
  Filippov-weighted lift (1 − α) (L⁻z + K⁻φ) + α (L⁺z + K⁺φ) (continuous at the exits).
* Chattering / Zeno: more than ``max_events`` events raise
  :class:`~pwlreduce.errors.TooManyEventsError`.
* Sliding on the intersection of two jump surfaces (codimension 2) is not supported:
  :class:`SlidingIntersectionError`.

The paper's Fig. 2 (Ω = 0.94, ε = 0.01, m = k = R = 1): the caption's c⁺ = 0.01, c⁻ = 1.8 and the
text's c⁺ = 1.8, c⁻ = 0.01 are mirror images ((c⁺, c⁻, r) ↦ (c⁻, c⁺, −r) under z ↦ −z), and the
first-order discontinuous ROM slides in both: once per period for 0.05494 in steady state, at the
turning point where the motion arrives from the strongly damped side (``bench/bench_filippov.py``).

Jacobian (:func:`filippov_flow` with ``jacobian=True``): region propagators and the saltation
matrices S = I + (f_after − f_before) ∇sᵀ/σ_before of the crossings (from the kernel); at a sliding
onset the same formula with f_after = F (for a constant jump direction this is the oblique
projector I − d S_zᵀ/(S_z·d) whichever side the motion comes from); along a sliding segment
U e^{A_ξ Δt} Uᵀ (affine case) or the variational equation of the nonlinear sliding ODE (general
case); the identity at a sliding exit (F equals the field of the side the motion leaves to).  At a
repulsive departure the Jacobian is that of the chosen branch.

Why one module of ~690 lines: the driver of the phases (region, sliding, exits) and the sliding
Jacobian share the phase records they build; the sliding decisions shared with the scipy reference
are in :mod:`._sliding`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import ConvergenceError, ParameterError, StateRangeError, TooManyEventsError
from ..runtime.form import PWAModel
from . import _kernels as K
from ._common import (
    check_max_events,
    check_t_span,
    check_z0,
    initial_sides,
    make_events,
    pattern_of,
    too_many_events_message,
)
from ._regions import compiled, region_data
from ._sliding import (
    SlidingIntersectionError,
    SlidingModel,
    SlidingRecord,
    cross_while_sliding,
    filippov_field,
    normal_components,
    phi_of,
    project_on_surface,
    regions_of,
    repulsive_start,
    sliding_exit,
    sliding_lift,
    sliding_model,
)
from .exact import ExactRun, Propagation, dense_states, raise_for_status, unbounded_message
from .reference import run_reference, step_cap
from .reference import slide_ivp as _slide_ivp
from .result import STATUS_MESSAGES, Event, FlowResult, Trajectory
from .strategies import Exact

__all__ = [
    "filippov_flow",
    "filippov_trajectory",
    "run_filippov",
    "FilippovRun",
    "SlidingModel",
    "sliding_model",
    "SlidingIntersectionError",
    "ODE_RTOL",
    "ODE_ATOL",
]

_DEFAULT = Exact()
#: tolerances of the general (non-affine) sliding fallback, solve_ivp DOP853
ODE_RTOL = 1e-13
ODE_ATOL = 1e-15


def _segments_run(rt, t_end, z_end, segments, data) -> ExactRun:
    """An :class:`.exact.ExactRun` holding one phase's recorded segments, for :func:`.exact.dense_states`."""
    n = z_end.shape[0]
    seg_t, seg_r, seg_z = segments
    e = np.zeros(0)
    return ExactRun(
        t_end,
        z_end,
        0,
        "",
        (),
        None,
        seg_t,
        seg_r,
        seg_z,
        data,
        np.zeros(K.N_STATS, np.int64),
        np.zeros((0, n)),
        e,
        e,
        np.zeros((0, 2), np.int64),
        0,
        rt,
    )


@dataclass
class _Phase:
    kind: str  # "region", "slide" (affine, exact) or "slide-ode" (general fallback)
    t0: float
    t1: float
    surface: int = -1
    run: ExactRun | None = None
    sm: SlidingModel | None = None
    sol: Any = None  # the scipy OdeSolution of a "slide-ode" phase


@dataclass
class FilippovRun:
    """Raw result of :func:`run_filippov` (and of the scipy reference, :func:`filippov_trajectory`)."""

    t_end: float
    z_end: np.ndarray
    status: int
    message: str
    events: list[Event]
    Phi: np.ndarray | None
    intervals: list[tuple[float, float, int]]
    phases: list[_Phase] = field(default_factory=list)
    # scipy reference: the samples directly
    samples: tuple | None = None
    #: the period-map extras (see :class:`_ExactDriver`): states at the marks, output extrema,
    #: logged crossings per surface (down, up) and the number of events
    mark_z: np.ndarray | None = None
    maxima: np.ndarray | None = None
    minima: np.ndarray | None = None
    counts: np.ndarray | None = None


# -- shared decisions -------------------------------------------------------------------------------
def _too_many(who: str, max_events: int, t: float, omega: float, events: list[Event]) -> TooManyEventsError:
    last = events[-1].surface_name if events else None
    times = [ev.t for ev in events[-1000:]]
    return TooManyEventsError(too_many_events_message(who, max_events, t, omega, times, last))


# -- the exact Filippov driver ----------------------------------------------------------------------
class _ExactDriver(SlidingRecord):
    """The exact Filippov driver: region phases and affine sliding phases are runs of the one
    engine driver (:class:`.exact.Propagation`), on the model and on its sliding models.

    ``marks``, ``extrema_from`` and ``log_from`` are those of :class:`.exact.Propagation`, carried
    across the phases: the states at the marks, the extrema of the lifted outputs (exact in the
    region phases and, for the outputs whose lift is the same on both sides of the surface, in
    the sliding phases; the Filippov-weighted lift of the others is sampled densely along each
    sliding phase and refined, :func:`_sliding_extrema`) and the crossing counts.
    """

    def __init__(
        self,
        rt,
        strategy=_DEFAULT,
        max_events=100_000,
        want_jac=False,
        record=True,
        who="simulate",
        *,
        marks=None,
        extrema_from=np.inf,
        log_from=-np.inf,
    ):
        self.rt = rt
        self.strategy = strategy
        self.max_events = max_events
        self.want_jac = want_jac
        self.record = record
        self.who = who
        self.data = region_data(rt, strategy.cond_max, strategy.sep_min, strategy.fallback)
        self.events: list[Event] = []
        self.intervals: list[tuple[float, float, int]] = []
        self.phases: list[_Phase] = []
        self.Phi = np.eye(rt.n_states)
        self.marks = np.zeros(0) if marks is None else np.asarray(marks, float)
        self.mark_z = np.full((self.marks.size, rt.n_states), np.nan)
        self.extrema_from = float(extrema_from)
        self.log_from = float(log_from)
        no = len(rt.output_names)
        self.maxima = np.full(no, -np.inf)
        self.minima = np.full(no, np.inf)
        self.counts = np.zeros((rt.n_surfaces, 2), np.int64)
        self.H = float(self.data.tscale)

    # -- bookkeeping --
    def _add(self, ev: Event):
        self.events.append(ev)
        if len(self.events) > self.max_events:
            raise _too_many(self.who, self.max_events, ev.t, self.rt.omega, self.events)

    def _salt(self, f_before, f_after, grad, den):
        if self.want_jac and den != 0.0:
            self.Phi = (np.eye(self.rt.n_states) + np.outer((f_after - f_before) / den, grad)) @ self.Phi

    def _entry_saltation(self, j, sigma, z, t):
        if not self.want_jac:
            return
        rt = self.rt
        rm, rp = regions_of(rt, sigma, j)
        fm, fp, sm_, sp_ = normal_components(rt, rm, rp, j, z, t)
        fb, db = (fp, sp_) if sigma[j] > 0 else (fm, sm_)
        self._salt(fb, filippov_field(rt, rm, rp, j, z, t), rt.S_z[j], db)

    def _phase_marks(self, t):
        """The marks from t on, and from which time this phase tracks extrema."""
        k = int(np.searchsorted(self.marks, t, side="left"))
        ext = self.extrema_from
        if np.isfinite(ext) and t >= ext:
            ext = t
        return k, self.marks[k:], ext

    def _fold(self, k, mark_z, lift=None):
        got = ~np.isnan(mark_z[:, 0]) if mark_z.size else np.zeros(0, bool)
        for i in np.flatnonzero(got):
            self.mark_z[k + i] = mark_z[i] if lift is None else lift(self.marks[k + i], mark_z[i])

    # -- region phases --
    def _regular(self, t, t1, z, sigma, graze):
        t_start = t
        k, marks, ext = self._phase_marks(t)
        prop = Propagation(
            self.rt,
            self.strategy,
            z,
            t,
            sigma,
            want_jac=self.want_jac,
            record=self.record,
            marks=marks,
            extrema_from=ext,
            log_from=self.log_from,
            Phi=self.Phi,
        )
        prop.graze[:] = graze
        prop.H = self.H
        status, raw, segments = prop.run(t1, max_events=max(self.max_events - len(self.events), 0))
        self.events.extend(make_events(self.rt, raw[0], raw[1], raw[2], raw[3], raw[5], raw[6]))
        raise_for_status(status, self.who, prop.t, self.max_events, self.rt, raw, prop.sigma, prop.z)
        z[:] = prop.z
        sigma[:] = prop.sigma
        graze[:] = prop.graze
        self.Phi, self.H = prop.Phi, prop.H
        self._fold(k, prop.mark_z)
        if prop.maxima.size:
            np.maximum(self.maxima, prop.maxima, out=self.maxima)
            np.minimum(self.minima, prop.minima, out=self.minima)
        self.counts += prop.counts
        if self.record:
            run = _segments_run(self.rt, prop.t, z.copy(), segments, self.data)
            self.phases.append(_Phase("region", t_start, prop.t, run=run))
        return status, prop.t

    # -- sliding phases --
    def _slide_affine(self, sm: SlidingModel, t, t1, z, sigma):
        rt, st = self.rt, self.strategy
        want_ext = np.isfinite(self.extrema_from) and t1 > self.extrema_from
        xrt = _sliding_outputs(rt, sm) if want_ext else sm.rt
        assert xrt is not None  # an affine sliding model carries its runtime
        xi = np.ascontiguousarray(sm.U.T @ (z - sm.Zphi @ phi_of(rt, t)))
        sg = np.array([1, -1] + [int(sigma[k]) for k in sm.others], dtype=np.int64)
        k, marks, ext = self._phase_marks(t)
        record = self.record or want_ext
        prop = Propagation(
            xrt, st, xi, t, sg, want_jac=self.want_jac, record=record, marks=marks, extrema_from=ext, max_events=0
        )
        t_start = t
        hit = None
        segs = []
        while True:
            # max_events = 0: the kernel returns at the first event (an exit or another surface)
            status, raw, segments = prop.run(t1, cap=4)
            if record:
                segs.append(segments)
            if status == K.STATUS_DONE:
                break
            if status == K.STATUS_UNBOUNDED:
                raise StateRangeError(unbounded_message(self.who, prop.t, xrt, 0, prop.z))
            if status == K.STATUS_STALLED:
                raise ConvergenceError(
                    f"{self.who}: exit location of the sliding motion on {rt.surface_names[sm.surface]!r} stalled at "
                    f"t={prop.t:.12g}; perturb the initial state or widen Exact(noise_rtol=…)"
                )
            if status == K.STATUS_TOO_MANY and len(raw[0]):
                prop.ctr[K.CTR_EVENTS] = 0
                if int(raw[3][0]) == K.KIND_GRAZING:
                    continue  # a touch of σ⁻ = 0 or σ⁺ = 0 without exit: the sliding goes on
                hit = int(raw[2][0])
                break
            raise ConvergenceError(
                f"{self.who}: unexpected status {status} of the sliding propagation at t={prop.t:.12g}"
            )
        t = prop.t
        xi = prop.z
        znew = sm.U @ xi + sm.Zphi @ phi_of(rt, t)
        if self.want_jac:
            self.Phi = sm.U @ prop.Phi @ sm.U.T @ self.Phi
        self._fold(k, prop.mark_z, lambda tm, x: sm.U @ x + sm.Zphi @ phi_of(rt, tm))
        run = None
        if record:
            segments = tuple(np.concatenate(p) for p in zip(*segs))
            run = _segments_run(xrt, t, xi.copy(), segments, prop.data)
        if want_ext and t > ext:
            exact_rows = _affine_lift_rows(rt, sm)
            np.maximum(self.maxima, np.where(exact_rows, prop.maxima, -np.inf), out=self.maxima)
            np.minimum(self.minima, np.where(exact_rows, prop.minima, np.inf), out=self.minima)
            if not exact_rows.all():
                assert run is not None  # want_ext records the phase
                mx, mn = _sliding_extrema(rt, sm, run, max(ext, t_start), t)
                np.maximum(self.maxima, np.where(exact_rows, -np.inf, mx), out=self.maxima)
                np.minimum(self.minima, np.where(exact_rows, np.inf, mn), out=self.minima)
        if self.record:
            self.phases.append(_Phase("slide", t_start, t, surface=sm.surface, run=run, sm=sm))
        return t, znew, hit

    def _slide_ode(self, sm: SlidingModel, t, t1, z, sigma):
        rt = self.rt
        j, rm, rp = sm.surface, sm.region_minus, sm.region_plus
        t_start = t
        sol, t, znew, hit, Phi = _slide_ivp(
            rt,
            j,
            rm,
            rp,
            sm.others,
            sigma,
            t,
            t1,
            z,
            self.Phi if self.want_jac else None,
            "DOP853",
            ODE_RTOL,
            ODE_ATOL,
            np.inf,
            self.record,
        )
        if self.want_jac:
            self.Phi = Phi
        if self.record:
            self.phases.append(_Phase("slide-ode", t_start, t, surface=j, sm=sm, sol=sol))
        return t, znew, hit

    def _slide(self, j, t, t1, z, sigma):
        """Follow the sliding motion on j from (t, z); returns (t, z, side): side 0 at the end of the span."""
        rt = self.rt
        t_start = t
        while True:
            # both paths put the state on s_j = 0: ξ = Uᵀ(z − Z_φ φ) and its lift, or a projection
            sm = sliding_model(rt, j, pattern_of(sigma))
            if sm.affine:
                t, z, hit = self._slide_affine(sm, t, t1, z, sigma)
            else:
                t, z, hit = self._slide_ode(sm, t, t1, project_on_surface(rt, j, z, t), sigma)
            side = sliding_exit(hit)
            if side is None:
                side = self._other_crossing(sm, hit, t, z, sigma)
                if side == 0:
                    continue
            break
        return self._end_sliding(t_start, t, z, j, sigma, side)

    def _other_crossing(self, sm, hit, t, z, sigma):
        """Surface k = sm.others[hit − 2] crossed while sliding; returns 0 (sliding goes on) or the exit side."""
        side, ev_extra, Fb, Fa = cross_while_sliding(self.rt, sm, hit, t, z, sigma, self.who)
        k = sm.others[hit - 2]
        self._add(Event(float(t), z.copy(), k, self.rt.surface_names[k], "crossing", -1, -1))
        ph = self.rt.phi(t)
        gb = float(self.rt.S_z[k] @ Fb + self.rt.S_phi[k] @ (self.rt.Lambda @ ph))
        self._salt(Fb, Fa, self.rt.S_z[k], gb)
        for ev in ev_extra:
            self._add(ev)
        return side

    # -- the run --
    def run(self, t0, t1, z0):
        rt = self.rt
        m = rt.n_surfaces
        z = np.array(z0, dtype=float)
        sigma, slide = initial_sides(rt, t0, z, self.strategy.noise_rtol)
        graze = np.zeros(m, np.bool_)
        t = float(t0)
        j = None
        if slide is None:
            for ev in repulsive_start(rt, t0, z, sigma, self.strategy.noise_rtol):
                self._add(ev)
        else:
            j = int(slide)
            self._add(
                Event(
                    float(t0),
                    z.copy(),
                    j,
                    rt.surface_names[j],
                    "sliding-start",
                    int(rt.region_of_pattern(pattern_of(sigma))),
                    -1,
                )
            )
            self._entry_saltation(j, sigma, z, t)
        while True:
            if j is None:
                status, t = self._regular(t, t1, z, sigma, graze)
                if status == K.STATUS_DONE:
                    break
                j = self.events[-1].surface
                self._entry_saltation(j, sigma, z, t)
                continue
            t, z, side = self._slide(j, t, t1, z, sigma)
            z = np.ascontiguousarray(z)
            if side == 0:
                break
            sigma[j] = side
            graze[j] = True
            j = None
        return FilippovRun(
            float(t1),
            z,
            0,
            STATUS_MESSAGES[0],
            self.events,
            self.Phi if self.want_jac else None,
            self.intervals,
            self.phases,
            None,
            self.mark_z,
            self.maxima,
            self.minima,
            self.counts,
        )


def run_filippov(rt: PWAModel, t0: float, t1: float, z0: np.ndarray, *options, **keywords) -> FilippovRun:
    """Exact Filippov propagation from (t0, z0) to t1 (arguments already validated): the options
    of :func:`.exact.run_exact` (the driver's, :class:`_ExactDriver`), through the Filippov layer."""
    return _ExactDriver(rt, *options, **keywords).run(t0, t1, z0)


def _affine_lift_rows(rt: PWAModel, sm: SlidingModel) -> np.ndarray:
    """Outputs whose lift is the same in r⁻ and r⁺: on the surface they are affine in (z, φ)."""
    rm, rp = sm.region_minus, sm.region_plus
    return np.all(rt.L[rm] == rt.L[rp], axis=1) & np.all(rt.K[rm] == rt.K[rp], axis=1)


def _sliding_outputs(rt: PWAModel, sm: SlidingModel) -> PWAModel:
    """The sliding model with the lifted outputs of ``rt`` (in r⁻'s lift) as its outputs, so the
    engine tracks their extrema along the sliding motion: o = L⁻ (U ξ + Z_φ φ) + K⁻ φ."""

    def build():
        rm = sm.region_minus
        return PWAModel(
            omega=sm.rt.omega,
            n_harmonics=sm.rt.n_harmonics,
            M=sm.rt.M,
            N=sm.rt.N,
            S_z=sm.rt.S_z,
            S_phi=sm.rt.S_phi,
            region_of_signs=sm.rt.selector,
            L=(rt.L[rm] @ sm.U)[None],
            K=(rt.L[rm] @ sm.Zphi + rt.K[rm])[None],
            jumps=sm.rt.jumps,
            state_names=sm.rt.state_names,
            output_names=tuple(rt.output_names),
            surface_names=sm.rt.surface_names,
            region_labels=sm.rt.region_labels,
            surface_elements=sm.rt.surface_elements,
        )

    return compiled(rt, ("sliding-outputs", sm.surface, sm.pattern), build)


#: samples per sliding phase for the extrema of the Filippov-weighted lift
SLIDING_SAMPLES = 257


def _sliding_extrema(rt: PWAModel, sm: SlidingModel, run: ExactRun, ta: float, tb: float):
    """Extrema of the Filippov-weighted lift (1 − α) lift⁻ + α lift⁺ over a sliding phase [ta, tb]:
    :data:`SLIDING_SAMPLES` exact samples, the extreme one refined by a parabola through its neighbours."""
    ts = np.linspace(ta, tb, SLIDING_SAMPLES)
    xrt = sm.rt if run.rt is None else run.rt
    assert xrt is not None  # an affine sliding model carries its runtime
    tt, xi, _ = dense_states(xrt, run, ts)
    zz = xi @ sm.U.T + rt.phi(tt).reshape(len(tt), rt.n_basis) @ sm.Zphi.T
    y = sliding_lift(rt, sm.surface, sm.region_minus, sm.region_plus, zz, tt)
    no = y.shape[1]
    mx, mn = np.empty(no), np.empty(no)
    for i in range(no):
        for sign, out in ((1.0, mx), (-1.0, mn)):
            v = sign * y[:, i]
            q = int(np.argmax(v))
            best = v[q]
            if 0 < q < v.size - 1:
                den = v[q - 1] - 2 * v[q] + v[q + 1]
                if den < 0:
                    best = v[q] - 0.125 * (v[q - 1] - v[q + 1]) ** 2 / den
            out[i] = sign * best
    return mx, mn


# -- dense output -------------------------------------------------------------------------------------
def dense_filippov(rt: PWAModel, run: FilippovRun, t_eval: np.ndarray):
    """(t, z, region, y_full) at the sample times of an exact Filippov run."""
    te = np.asarray(t_eval, float)
    te = te[te <= run.t_end]
    n, no = rt.n_states, len(rt.output_names)
    Z = np.full((te.size, n), np.nan)
    Y = np.full((te.size, no), np.nan)
    Rg = np.full(te.size, -1, dtype=np.int64)
    phases = run.phases
    for i, ph in enumerate(phases):
        last = i == len(phases) - 1
        sel = np.flatnonzero((te >= ph.t0) & ((te < ph.t1) | (last & (te <= ph.t1))))
        if not sel.size:
            continue
        ts = te[sel]
        if ph.kind == "region":
            assert ph.run is not None  # recorded phases carry their run
            tt, zz, rr = dense_states(rt, ph.run, ts)
            sel = sel[: len(tt)]
            Z[sel], Rg[sel] = zz, rr
            phi = rt.phi(tt).reshape(len(tt), rt.n_basis)
            Y[sel] = rt.lift_in(rr, zz, phi)
            continue
        sm = ph.sm
        assert sm is not None  # a sliding phase has its sliding model
        if ph.kind == "slide":
            assert sm.rt is not None and ph.run is not None  # affine: exact, recorded
            tt, xi, _ = dense_states(sm.rt, ph.run, ts)
            sel = sel[: len(tt)]
            zz = xi @ sm.U.T + rt.phi(tt).reshape(len(tt), rt.n_basis) @ sm.Zphi.T
        else:
            tt = ts
            zz = np.atleast_2d(ph.sol(tt)[:n].T).reshape(len(tt), n)
            a = rt.S_z[sm.surface]
            s = zz @ a + rt.phi(tt).reshape(len(tt), rt.n_basis) @ rt.S_phi[sm.surface]
            zz = zz - np.outer(s / float(a @ a), a)
        Z[sel] = zz
        Rg[sel] = -1
        Y[sel] = sliding_lift(rt, sm.surface, sm.region_minus, sm.region_plus, zz, tt)
    return te, Z, Rg, Y


# -- public entry points ----------------------------------------------------------------------------------
def filippov_trajectory(
    rt: PWAModel, t0: float, t1: float, z0: np.ndarray, t_eval: np.ndarray, strategy, max_events: int
) -> Trajectory:
    """The Filippov :class:`Trajectory` (arguments already validated; used by ``simulate``)."""
    if isinstance(strategy, Exact):
        run = run_filippov(rt, t0, t1, z0, strategy, max_events, want_jac=False, record=True)
        ts, zs, rs, ys = dense_filippov(rt, run, t_eval)
    else:
        # the scipy reference: region steps capped at 1/16 of the period (sliding: 1/128)
        ref = run_reference(
            rt,
            t0,
            t1,
            z0,
            strategy,
            t_eval=t_eval,
            sliding="filippov",
            max_events=max_events,
            region_max_step=step_cap(rt),
            who="simulate (scipy Filippov reference)",
        )
        run = FilippovRun(
            ref.t_end,
            ref.z_end,
            ref.status,
            ref.message,
            ref.events,
            None,
            ref.intervals,
            samples=(ref.t, ref.z, ref.region, ref.y),
        )
        assert run.samples is not None
        ts, zs, rs, ys = run.samples
    method = strategy.name
    return Trajectory.from_run(rt, run, (ts, zs, rs, ys), method, run.intervals)


def filippov_flow(
    model_rt: PWAModel,
    z0,
    t0: float,
    t1: float,
    *,
    jacobian: bool = False,
    max_events: int = 100_000,
    method: Exact | None = None,
) -> FlowResult:
    """The Filippov flow map z0 ↦ z(t1) with its Jacobian on request (for shooting discontinuous models).

    Like :func:`pwlreduce.engine.flow` but follows sliding motions instead of stopping at their
    onset (status is always 0).  For a model without jump surfaces it equals ``flow``.

    Parameters
    ----------
    model_rt : PWAModel
    z0 : array_like, shape (n,)
    t0, t1 : float
        t1 > t0 (absolute times: forcing phase φ(t)).
    jacobian : bool
        Also return Phi = ∂z1/∂z0, shape (n, n): region propagators, saltation matrices at crossings
        and sliding onsets, the sliding flow's Jacobian (see the module docstring).
    max_events : int
    method : Exact, optional

    Returns
    -------
    FlowResult
        With ``sliding_intervals``.
    """
    if not isinstance(model_rt, PWAModel):
        raise ParameterError(
            f"filippov_flow: 'model_rt' must be a PWAModel (call model.runtime(omega) first), got {type(model_rt).__name__}"
        )
    t0, t1 = check_t_span((t0, t1), "filippov_flow")
    z = check_z0(z0, model_rt.n_states, model_rt.state_names, "filippov_flow")
    strategy = _DEFAULT if method is None else method
    if not isinstance(strategy, Exact):
        raise ParameterError(f"filippov_flow: 'method' must be an Exact(...) strategy, got {type(strategy).__name__}")
    run = run_filippov(
        model_rt, t0, t1, z, strategy, check_max_events(max_events), bool(jacobian), False, "filippov_flow"
    )
    return FlowResult(
        run.z_end,
        run.Phi,
        tuple(run.events),
        run.t_end,
        run.status,
        run.message,
        sliding_intervals=tuple((float(a), float(b), int(s)) for a, b, s in run.intervals),
    )
