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
"""

from __future__ import annotations

import dataclasses
import inspect
from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import solve_ivp

from ..forcing import basis_at
from ..errors import ConvergenceError, ParameterError, PwlReduceError, TooManyEventsError
from ..runtime import PWAModel
from . import _kernels as K
from ._common import (
    _departure_sign,
    check_max_events,
    check_t_span,
    check_z0,
    initial_sides,
    make_events,
    pattern_of,
)
from ._regions import region_data
from ._sliding import SlidingModel, filippov_field, filippov_jacobian, normal_components, sliding_model
from .exact import ExactRun, _call, dense_states
from .result import STATUS_MESSAGES, Event, FlowResult, Trajectory
from .strategies import Exact, Scipy

__all__ = [
    "filippov_flow",
    "filippov_trajectory",
    "run_filippov",
    "run_filippov_scipy",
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


# -- adapters over the exact simulator's private driver (its signature may still grow) ---------------
_CALL_HAS_STATS = "stats" in inspect.signature(_call).parameters


def _kernel(data, t, t1, z, sigma, graze, H, strategy, max_events, n_before, want_jac, Phi, record, cap):
    """One call of the compiled exact kernel through :func:`.exact._call`."""
    if _CALL_HAS_STATS:
        return _call(data, t, t1, z, sigma, graze, H, strategy, max_events, n_before, want_jac, Phi, record, cap,
                     np.zeros(4, np.int64))
    return _call(data, t, t1, z, sigma, graze, H, strategy, max_events, n_before, want_jac, Phi, record, cap)


def _segments_run(t_end, z_end, segs, data) -> ExactRun:
    """An :class:`.exact.ExactRun` holding recorded segments, for :func:`.exact.dense_states`."""
    vals = dict(t_end=t_end, z_end=z_end, status=0, message="", events=[], Phi=None, data=data,
                seg_t=np.concatenate([s[0] for s in segs]), seg_r=np.concatenate([s[1] for s in segs]),
                seg_z=np.concatenate([s[2] for s in segs]))
    return ExactRun(**{f.name: vals.get(f.name, np.zeros(4, np.int64)) for f in dataclasses.fields(ExactRun)})


class SlidingIntersectionError(PwlReduceError, RuntimeError):
    """A sliding motion reached another jump surface where both sliding fields point into it
    (sliding on the intersection of two jump surfaces, which the Filippov layer does not follow)."""


@dataclass
class _Phase:
    kind: str  # "region", "slide" (affine, exact) or "slide-ode" (general fallback)
    t0: float
    t1: float
    surface: int = -1
    run: ExactRun | None = None
    sm: SlidingModel | None = None
    sol: object = None


@dataclass
class FilippovRun:
    """Raw result of :func:`run_filippov` / :func:`run_filippov_scipy`."""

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


# -- shared decisions -------------------------------------------------------------------------------
def _regions_of(rt: PWAModel, sigma, j: int) -> tuple[int, int]:
    pat = pattern_of(sigma) & ~(1 << j)
    return int(rt.region_of_signs[pat]), int(rt.region_of_signs[pat | (1 << j)])


def _region_with(rt: PWAModel, sigma, j: int, side: int) -> int:
    rm, rp = _regions_of(rt, sigma, j)
    return rp if side > 0 else rm


def _leave_side(sm_: float, sp_: float) -> tuple[int, bool]:
    """Side (±1) to leave a jump surface with normal components σ⁻, σ⁺ that are not attractive,
    and whether the point is repulsive (larger normal component rule)."""
    if sm_ < 0.0 < sp_:
        return (1 if sp_ >= -sm_ else -1), True
    if sm_ >= 0.0 and sp_ >= 0.0:
        return 1, False
    return -1, False


def _repulsive_start(rt: PWAModel, t0: float, z0: np.ndarray, sigma, noise_rtol: float) -> list[Event]:
    """Apply the repulsive rule to the jump surfaces the start lies on; returns the events."""
    out = []
    ph = rt.phi(t0)
    s = rt.S_z @ z0 + rt.S_phi @ ph
    mag = np.abs(rt.S_z) @ np.abs(z0) + np.abs(rt.S_phi) @ np.abs(ph)
    Z0 = np.concatenate([z0, ph])
    for j in np.flatnonzero((np.abs(s) <= noise_rtol * mag) & rt.jumps):
        j = int(j)
        rm, rp = _regions_of(rt, sigma, j)
        if _departure_sign(rt, rp, j, Z0) > 0 and _departure_sign(rt, rm, j, Z0) < 0:
            _, _, sm_, sp_ = normal_components(rt, rm, rp, j, z0, t0)
            side = 1 if sp_ >= -sm_ else -1
            sigma[j] = side
            r = _region_with(rt, sigma, j, side)
            out.append(Event(float(t0), z0.copy(), j, rt.surface_names[j], "repulsive", -1, r))
    return out


def _phi(rt: PWAModel, t: float) -> np.ndarray:
    """φ(t) for one time."""
    return basis_at(t, rt.omega, rt.n_harmonics)


def _project(rt: PWAModel, j: int, z: np.ndarray, t: float) -> np.ndarray:
    """z moved along S_z[j] onto s_j(z, t) = 0."""
    a = rt.S_z[j]
    s = float(a @ z + rt.S_phi[j] @ _phi(rt, t))
    return z - a * (s / float(a @ a))


def _too_many(who: str, max_events: int, t: float, events: list[Event]) -> TooManyEventsError:
    last = events[-1] if events else None
    where = f" (the last on surface {last.surface_name!r} at t={last.t:.12g})" if last else ""
    return TooManyEventsError(
        f"{who}: more than max_events={max_events} switching events before t={t:.12g}{where}: the trajectory "
        "chatters between regions or sliding motions (Zeno); raise 'max_events', shorten 't_span', or check "
        "the model near that surface"
    )


# -- the exact Filippov driver ----------------------------------------------------------------------
class _ExactDriver:
    def __init__(self, rt, strategy, max_events, want_jac, record, who):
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

    # -- bookkeeping --
    def _add(self, ev: Event):
        self.events.append(ev)
        if len(self.events) > self.max_events:
            raise _too_many(self.who, self.max_events, ev.t, self.events)

    def _salt(self, f_before, f_after, grad, den):
        if self.want_jac and den != 0.0:
            self.Phi = (np.eye(self.rt.n_states) + np.outer((f_after - f_before) / den, grad)) @ self.Phi

    def _entry_saltation(self, j, sigma, z, t):
        if not self.want_jac:
            return
        rt = self.rt
        rm, rp = _regions_of(rt, sigma, j)
        fm, fp, sm_, sp_ = normal_components(rt, rm, rp, j, z, t)
        fb, db = (fp, sp_) if sigma[j] > 0 else (fm, sm_)
        self._salt(fb, filippov_field(rt, rm, rp, j, z, t), rt.S_z[j], db)

    # -- region phases --
    def _regular(self, t, t1, z, sigma, graze, H):
        segs = []
        t_start = t
        while True:
            status, t, H, evb, segb = _kernel(
                self.data, t, t1, z, sigma, graze, H, self.strategy, self.max_events, len(self.events),
                self.want_jac, self.Phi, self.record, 512,
            )
            self.events.extend(make_events(self.rt, *evb))
            if self.record:
                segs.append([a.copy() for a in segb])
            if status == K.STATUS_BUFFER:
                continue
            break
        if status == K.STATUS_TOO_MANY:
            raise _too_many(self.who, self.max_events, t, self.events)
        if status == K.STATUS_STALLED:
            raise ConvergenceError(
                f"{self.who}: event location stalled at t={t:.12g}: a switching function stays within round-off of "
                "zero without crossing; perturb the initial state or widen Exact(noise_rtol=…)"
            )
        if self.record:
            run = _segments_run(t, z.copy(), segs, self.data)
            self.phases.append(_Phase("region", t_start, t, run=run))
        return status, t, H

    # -- sliding phases --
    def _slide_affine(self, sm: SlidingModel, t, t1, z, sigma):
        rt, xrt, st = self.rt, sm.rt, self.strategy
        data = region_data(xrt, st.cond_max, st.sep_min, st.fallback)
        nx = xrt.n_states
        xi = np.ascontiguousarray(sm.U.T @ (z - sm.Zphi @ _phi(rt, t)))
        sg = np.array([1, -1] + [int(sigma[k]) for k in sm.others], dtype=np.int64)
        graze = np.zeros(sg.size, np.bool_)
        Px = np.eye(nx)
        H = float(data.tscale)
        segs = []
        t_start = t
        hit = None
        while True:
            status, t, H, evb, segb = _kernel(data, t, t1, xi, sg, graze, H, st, 0, 0, self.want_jac, Px, self.record, 4)
            if self.record:
                segs.append([a.copy() for a in segb])
            if status == K.STATUS_DONE:
                break
            if status == K.STATUS_STALLED:
                raise ConvergenceError(
                    f"{self.who}: exit location of the sliding motion on {rt.surface_names[sm.surface]!r} stalled at "
                    f"t={t:.12g}; perturb the initial state or widen Exact(noise_rtol=…)"
                )
            if status == K.STATUS_TOO_MANY and len(evb[0]):
                if int(evb[3][0]) == K.KIND_GRAZING:
                    continue  # a touch of σ⁻ = 0 or σ⁺ = 0 without exit: the sliding goes on
                hit = int(evb[2][0])
                break
            raise ConvergenceError(f"{self.who}: unexpected status {status} of the sliding propagation at t={t:.12g}")
        znew = sm.U @ xi + sm.Zphi @ _phi(rt, t)
        if self.want_jac:
            self.Phi = sm.U @ Px @ sm.U.T @ self.Phi
        if self.record:
            run = _segments_run(t, xi.copy(), segs, data)
            self.phases.append(_Phase("slide", t_start, t, surface=sm.surface, run=run, sm=sm))
        return t, znew, hit

    def _slide_ode(self, sm: SlidingModel, t, t1, z, sigma):
        rt = self.rt
        j, rm, rp = sm.surface, sm.region_minus, sm.region_plus
        t_start = t
        sol, t, znew, hit, Phi = _slide_ivp(
            rt, j, rm, rp, sm.others, sigma, t, t1, z, self.Phi if self.want_jac else None,
            "DOP853", ODE_RTOL, ODE_ATOL, np.inf, self.record, self.strategy.noise_rtol,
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
                t, z, hit = self._slide_ode(sm, t, t1, _project(rt, j, z, t), sigma)
            if hit is None:
                self.intervals.append((t_start, t, j))
                return t, z, 0
            if hit in (0, 1):
                side = -1 if hit == 0 else 1
                break
            side = self._other_crossing(sm, hit, t, z, sigma)
            if side == 0:
                continue
            break
        self.intervals.append((t_start, t, j))
        self._add(Event(float(t), z.copy(), j, rt.surface_names[j], "sliding-end", -1, _region_with(rt, sigma, j, side)))
        return t, z, side

    def _other_crossing(self, sm, hit, t, z, sigma):
        """Surface k = sm.others[hit − 2] crossed while sliding; returns 0 (sliding goes on) or the exit side."""
        side, ev_extra, Fb, Fa = _cross_while_sliding(self.rt, sm, hit, t, z, sigma, self.who)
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
        t, H = float(t0), float(self.data.tscale)
        j = None
        if slide is None:
            for ev in _repulsive_start(rt, t0, z, sigma, self.strategy.noise_rtol):
                self._add(ev)
        else:
            j = int(slide)
            self._add(Event(float(t0), z.copy(), j, rt.surface_names[j], "sliding-start", int(rt.region_of_signs[pattern_of(sigma)]), -1))
            self._entry_saltation(j, sigma, z, t)
        while True:
            if j is None:
                status, t, H = self._regular(t, t1, z, sigma, graze, H)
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
            float(t1), z, 0, STATUS_MESSAGES[0], self.events, self.Phi if self.want_jac else None,
            self.intervals, self.phases,
        )


def _cross_while_sliding(rt, sm, hit, t, z, sigma, who):
    """Flip the side of surface k = sm.others[hit − 2] during a sliding motion on j.

    Returns (side, extra events, F_before, F_after): side 0 when the sliding goes on under the new
    sign pattern, else the side to leave to (crossing-type fields, or the repulsive rule).
    """
    j = sm.surface
    k = sm.others[hit - 2]
    Fb = filippov_field(rt, sm.region_minus, sm.region_plus, j, z, t)
    sigma[k] = -sigma[k]
    rm, rp = _regions_of(rt, sigma, j)
    Fa = filippov_field(rt, rm, rp, j, z, t)
    ph = rt.phi(t)
    gt = float(rt.S_phi[k] @ (rt.Lambda @ ph))
    gb, ga = float(rt.S_z[k] @ Fb) + gt, float(rt.S_z[k] @ Fa) + gt
    if gb * ga < 0.0:
        raise SlidingIntersectionError(
            f"{who}: at t={t:.12g} the sliding motion on {rt.surface_names[j]!r} reaches the jump surface "
            f"{rt.surface_names[k]!r} where the sliding fields on both sides point into it: sliding on the "
            "intersection of two jump surfaces is not supported"
        )
    _, _, sm_, sp_ = normal_components(rt, rm, rp, j, z, t)
    if sm_ > 0.0 > sp_:
        return 0, [], Fb, Fa
    side, repulsive = _leave_side(sm_, sp_)
    if side > 0:
        Fa = rt.M[rp] @ z + rt.N[rp] @ ph
    else:
        Fa = rt.M[rm] @ z + rt.N[rm] @ ph
    extra = []
    if repulsive:
        extra.append(Event(float(t), z.copy(), j, rt.surface_names[j], "repulsive", -1, rp if side > 0 else rm))
    return side, extra, Fb, Fa


def _step_cap(rt: PWAModel, per_period: int = 16) -> float:
    """Largest solve_ivp step of the scipy paths: a fraction of the period of the highest harmonic.

    solve_ivp sees an event only as a sign change between two steps; the cap bounds how long a
    dip of a switching function below zero can be and still be missed.
    """
    return rt.period / (per_period * max(1, rt.n_harmonics))


def _slide_ivp(rt, j, rm, rp, others, sigma, t, t1, z, Phi, method, rtol, atol, max_step, dense, noise_rtol):
    """Integrate the nonlinear Filippov sliding ODE with solve_ivp until an exit or another surface.

    Returns (sol, t, z, hit, Phi): hit None at t1, 0 for σ⁻ = 0, 1 for σ⁺ = 0, 2 + i for others[i].
    """
    n = rt.n_states
    want_jac = Phi is not None

    def rhs(tt, y):
        zz = y[:n]
        F = filippov_field(rt, rm, rp, j, zz, tt)
        if not want_jac:
            return F
        Jf = filippov_jacobian(rt, rm, rp, j, zz, tt)
        return np.concatenate([F, (Jf @ y[n:].reshape(n, n)).ravel()])

    def e_minus(tt, y):
        return normal_components(rt, rm, rp, j, y[:n], tt)[2]

    def e_plus(tt, y):
        return normal_components(rt, rm, rp, j, y[:n], tt)[3]

    e_minus.terminal, e_minus.direction = True, -1.0
    e_plus.terminal, e_plus.direction = True, 1.0
    evs = [e_minus, e_plus]
    nSz, nSphi = np.linalg.norm(rt.S_z, axis=1), np.linalg.norm(rt.S_phi, axis=1)
    for k in others:
        sgk = float(sigma[k])

        def ev(tt, y, k=k, sgk=sgk):
            ph = rt.phi(tt)
            zz = y[:n]
            band = max(noise_rtol * (nSz[k] * np.linalg.norm(zz) + nSphi[k] * np.linalg.norm(ph)), 1e-300)
            return float(rt.S_z[k] @ zz + rt.S_phi[k] @ ph) + sgk * band

        ev.terminal, ev.direction = True, -sgk
        evs.append(ev)
    y0 = np.concatenate([z, Phi.ravel()]) if want_jac else np.array(z, float)
    # the exit functions oscillate with the forcing even where the state hardly moves (a sticking
    # phase), and a brief dip of σ⁻ below zero is an exit: a tight step cap keeps solve_ivp from
    # stepping over two sign changes
    max_step = min(max_step, _step_cap(rt, 128))
    sol = solve_ivp(rhs, (t, t1), y0, method=method, rtol=rtol, atol=atol, max_step=max_step, events=evs, dense_output=dense)
    if not sol.success and sol.status != 1:
        raise ConvergenceError(f"Filippov sliding ODE: solve_ivp failed at t={sol.t[-1]:.12g}: {sol.message}")
    if sol.status != 1:
        y = sol.y[:, -1]
        hit, tend = None, float(t1)
    else:
        hit = min((q for q in range(len(evs)) if len(sol.t_events[q])), key=lambda q: sol.t_events[q][0])
        tend, y = float(sol.t_events[hit][0]), sol.y_events[hit][0]
    znew = _project(rt, j, np.array(y[:n]), tend)
    return (sol.sol if dense else None), tend, znew, hit, (y[n:].reshape(n, n).copy() if want_jac else None)


def run_filippov(
    rt: PWAModel,
    t0: float,
    t1: float,
    z0: np.ndarray,
    strategy: Exact = _DEFAULT,
    max_events: int = 100_000,
    want_jac: bool = False,
    record: bool = True,
    who: str = "simulate",
) -> FilippovRun:
    """Exact Filippov propagation from (t0, z0) to t1 (arguments already validated)."""
    return _ExactDriver(rt, strategy, max_events, want_jac, record, who).run(t0, t1, z0)


# -- dense output -------------------------------------------------------------------------------------
def _sliding_lift(rt: PWAModel, j: int, rm: int, rp: int, z: np.ndarray, t: np.ndarray) -> np.ndarray:
    """(1 − α) lift⁻ + α lift⁺ on a sliding segment, rows of z at times t."""
    ph = rt.phi(t).reshape(len(t), rt.n_basis)
    dph = ph @ rt.Lambda.T
    gt = dph @ rt.S_phi[j]
    sm_ = z @ (rt.S_z[j] @ rt.M[rm]) + ph @ (rt.S_z[j] @ rt.N[rm]) + gt
    sp_ = z @ (rt.S_z[j] @ rt.M[rp]) + ph @ (rt.S_z[j] @ rt.N[rp]) + gt
    den = sm_ - sp_
    alpha = np.clip(np.divide(sm_, den, out=np.full_like(den, 0.5), where=den != 0), 0.0, 1.0)
    ym = z @ rt.L[rm].T + ph @ rt.K[rm].T
    yp = z @ rt.L[rp].T + ph @ rt.K[rp].T
    return ym + alpha[:, None] * (yp - ym)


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
            tt, zz, rr = dense_states(rt, ph.run, ts)
            sel = sel[: len(tt)]
            Z[sel], Rg[sel] = zz, rr
            phi = rt.phi(tt).reshape(len(tt), rt.n_basis)
            Y[sel] = np.einsum("tab,tb->ta", rt.L[rr], zz) + np.einsum("tab,tb->ta", rt.K[rr], phi)
            continue
        sm = ph.sm
        if ph.kind == "slide":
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
        Y[sel] = _sliding_lift(rt, sm.surface, sm.region_minus, sm.region_plus, zz, tt)
    return te, Z, Rg, Y


# -- the scipy reference --------------------------------------------------------------------------------
def run_filippov_scipy(
    rt: PWAModel,
    t0: float,
    t1: float,
    z0: np.ndarray,
    t_eval: np.ndarray,
    strategy: Scipy,
    max_events: int = 100_000,
    noise_rtol: float = 2.0**-46,
) -> FilippovRun:
    """Filippov simulation with ``solve_ivp`` only (an independent reference for cross-checks).

    Region segments integrate the affine field of the active region with terminal events on every
    switching function (as :mod:`.scipy_backend`, with the step capped at 1/16 of the forcing
    period); sliding segments integrate the *nonlinear* Filippov field f⁻ + α (f⁺ − f⁻) (never the
    affine form of :mod:`._sliding`) with terminal events σ⁻ = 0, σ⁺ = 0 and the step capped at
    1/128 of the period; the state is projected back onto the surface after each sliding segment.
    Like any step-based event detection it can miss a sign change and its return inside one step
    (a near-tangential crossing); the exact method cannot (certified root exclusion).
    Same method and tolerances (``strategy``) for both kinds of segments.
    """
    n, m = rt.n_states, rt.n_surfaces
    nSz, nSphi = np.linalg.norm(rt.S_z, axis=1), np.linalg.norm(rt.S_phi, axis=1)
    te_all = np.asarray(t_eval, float)
    out_z = np.full((te_all.size, n), np.nan)
    out_y = np.full((te_all.size, len(rt.output_names)), np.nan)
    out_r = np.full(te_all.size, -1, dtype=np.int64)
    filled = np.zeros(te_all.size, bool)
    events: list[Event] = []
    intervals: list[tuple[float, float, int]] = []
    kw = dict(method=strategy.method, rtol=strategy.rtol, atol=strategy.atol,
              max_step=min(strategy.max_step, _step_cap(rt)))
    z = np.array(z0, float)
    t = float(t0)
    sigma, slide = initial_sides(rt, t, z, noise_rtol)
    j = None

    def add(ev):
        events.append(ev)
        if len(events) > max_events:
            raise _too_many("simulate (scipy Filippov reference)", max_events, ev.t, events)

    if slide is None:
        for ev in _repulsive_start(rt, t, z, sigma, noise_rtol):
            add(ev)
    else:
        j = int(slide)
        add(Event(t, z.copy(), j, rt.surface_names[j], "sliding-start", int(rt.region_of_signs[pattern_of(sigma)]), -1))
    slide_t0 = t

    def band_value(k, tt, zz, sg):
        ph = rt.phi(tt)
        band = max(noise_rtol * (nSz[k] * np.linalg.norm(zz) + nSphi[k] * np.linalg.norm(ph)), 1e-300)
        return float(rt.S_z[k] @ zz + rt.S_phi[k] @ ph) + sg * band

    def fill(sol, ta, tb, region, jj=None, rm=None, rp=None):
        sel = np.flatnonzero(~filled & (te_all >= ta) & (te_all <= tb))
        if not sel.size:
            return
        ts = te_all[sel]
        zz = np.atleast_2d(sol(ts)[:n].T).reshape(len(ts), n)
        ph = rt.phi(ts).reshape(len(ts), rt.n_basis)
        if jj is None:
            out_y[sel] = zz @ rt.L[region].T + ph @ rt.K[region].T
            out_r[sel] = region
        else:
            a = rt.S_z[jj]
            s = zz @ a + ph @ rt.S_phi[jj]
            zz = zz - np.outer(s / float(a @ a), a)
            out_y[sel] = _sliding_lift(rt, jj, rm, rp, zz, ts)
            out_r[sel] = -1
        out_z[sel] = zz
        filled[sel] = True

    while True:
        if j is None:
            r = int(rt.region_of_signs[pattern_of(sigma)])
            across = [k for k in range(m) if sigma[k] * band_value(k, t, z, float(sigma[k])) < 0]
            if across:
                k = across[0]
                te_, ze = t, z.copy()
                sol = None
            else:
                Mr, Nr = rt.M[r], rt.N[r]
                evfuns = []
                for k in range(m):
                    def ev(tt, zz, k=k, sg=float(sigma[k])):
                        return band_value(k, tt, zz, sg)

                    ev.terminal, ev.direction = True, -float(sigma[k])
                    evfuns.append(ev)
                extra = {"jac": (lambda tt, zz, Mr=Mr: Mr)} if (strategy.jacobian and strategy.implicit) else {}
                sol = solve_ivp(lambda tt, zz: Mr @ zz + Nr @ rt.phi(tt), (t, t1), z, events=evfuns or None,
                                dense_output=True, **kw, **extra)
                if not sol.success and sol.status != 1:
                    raise ConvergenceError(f"scipy Filippov reference: solve_ivp failed at t={sol.t[-1]:.12g}: {sol.message}")
                if sol.status != 1:
                    fill(sol.sol, t, t1, r)
                    t, z = float(t1), sol.y[:, -1].copy()
                    break
                k = min((q for q in range(m) if len(sol.t_events[q])), key=lambda q: sol.t_events[q][0])
                te_, ze = float(sol.t_events[k][0]), np.array(sol.y_events[k][0])
                fill(sol.sol, t, te_, r)
            t, z = te_, ze
            old = sigma[k]
            sigma[k] = -old
            ra = int(rt.region_of_signs[pattern_of(sigma)])
            ph = rt.phi(t)
            gt = float(rt.S_phi[k] @ (rt.Lambda @ ph))
            db = float(rt.S_z[k] @ (rt.M[r] @ z + rt.N[r] @ ph)) + gt
            da = float(rt.S_z[k] @ (rt.M[ra] @ z + rt.N[ra] @ ph)) + gt
            if rt.jumps[k] and db * da < 0:
                sigma[k] = old
                add(Event(t, z.copy(), k, rt.surface_names[k], "sliding-start", r, -1))
                j, slide_t0 = k, t
                z = _project(rt, j, z, t)
                continue
            add(Event(t, z.copy(), k, rt.surface_names[k], "crossing", r, ra))
            # on the surface exactly: the located state may lie a few ulp on the old side, which
            # would read as a crossing back at the restart
            z = _project(rt, k, z, t)
            continue
        # sliding on j
        rm, rp = _regions_of(rt, sigma, j)
        others = tuple(k for k in range(m) if k != j)
        sol, te_, ze, hit, _ = _slide_ivp(rt, j, rm, rp, others, sigma, t, t1, z, None, strategy.method,
                                          strategy.rtol, strategy.atol, strategy.max_step, True, noise_rtol)
        fill(sol, t, te_, -1, j, rm, rp)
        t, z = te_, ze
        if hit is None:
            intervals.append((slide_t0, t, j))
            break
        if hit in (0, 1):
            side = -1 if hit == 0 else 1
        else:
            sm = sliding_model(rt, j, pattern_of(sigma))
            side, extra, _, _ = _cross_while_sliding(rt, sm, hit, t, z, sigma, "simulate (scipy Filippov reference)")
            k = others[hit - 2]
            add(Event(t, z.copy(), k, rt.surface_names[k], "crossing", -1, -1))
            for ev in extra:
                add(ev)
            if side == 0:
                continue
        intervals.append((slide_t0, t, j))
        sigma[j] = side
        add(Event(t, z.copy(), j, rt.surface_names[j], "sliding-end", -1, _region_with(rt, sigma, j, side)))
        j = None
    keep = filled
    return FilippovRun(
        t, z, 0, STATUS_MESSAGES[0], events, None, intervals,
        samples=(te_all[keep], out_z[keep], out_r[keep], out_y[keep]),
    )


# -- public entry points ----------------------------------------------------------------------------------
def filippov_trajectory(rt: PWAModel, t0: float, t1: float, z0: np.ndarray, t_eval: np.ndarray, strategy, max_events: int) -> Trajectory:
    """The Filippov :class:`Trajectory` (arguments already validated; used by ``simulate``)."""
    if isinstance(strategy, Exact):
        run = run_filippov(rt, t0, t1, z0, strategy, max_events, want_jac=False, record=True)
        ts, zs, rs, ys = dense_filippov(rt, run, t_eval)
    else:
        run = run_filippov_scipy(rt, t0, t1, z0, t_eval, strategy, max_events, 2.0**-46)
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

    Like :func:`pwlreduce.simulate.flow` but follows sliding motions instead of stopping at their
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
    run = run_filippov(model_rt, t0, t1, z, strategy, check_max_events(max_events), bool(jacobian), False, "filippov_flow")
    return FlowResult(
        run.z_end, run.Phi, tuple(run.events), run.t_end, run.status, run.message,
        sliding_intervals=tuple((float(a), float(b), int(s)) for a, b, s in run.intervals),
    )
