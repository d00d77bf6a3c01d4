"""The scipy reference driver: ``solve_ivp`` with events, region by region (the independent cross-check).

One driver behind ``simulate(method="scipy")``, the scipy Filippov reference (``simulate`` of a
model with jump surfaces with a :class:`~.strategies.Scipy` method) and ``sweep(method=ScipySweep(…))``;
the callers choose the solver and tolerances (:class:`~.strategies.Scipy`).

* **Region phases** integrate the affine field ż = M_r z + N_r φ(t) of the active region r, so the
  integrator's error control never sees a kink.  Every switching function s_j is a terminal event
  located by solve_ivp on its dense output, with one crossing rule: s_j ≥ 0 is the + side, and an
  exact zero is no crossing *from* the + side (it is one from the − side).  After a crossing the
  side of the surface is flipped (not re-read from the located state, which may lie a few ulp on
  the old side) and the integration restarts in the new region.  No progress (an event at the
  restart time, twice on one surface: the state stays on it) integrates the next segment without
  that surface's event.  A surface found clearly on its other side at a restart (beyond the
  round-off band, a simultaneous crossing) is crossed at once.
  With ``Scipy(restart_at_events=False)`` the whole span is one call with the region-picking
  right-hand side ``PWAModel.rhs`` and no events (cheaper, less accurate at the kinks).
* **Arrival on a jump surface** whose two fields point towards each other (σ⁻σ⁺ < 0, Eq. 22) is a
  sliding onset: ``sliding="stop"`` stops there with status 1; ``sliding="filippov"`` follows the
  sliding motion by integrating the *nonlinear* Filippov field F = f⁻ + α (f⁺ − f⁻),
  α = σ⁻/(σ⁻ − σ⁺), with terminal events σ⁻ = 0 (exit to the − side), σ⁺ = 0 (exit to the + side)
  and the other surfaces, steps capped at 1/128 of the period (:func:`slide_ivp`); the state is
  projected back onto s_j = 0 after each sliding segment.  The decisions at the exits (the
  repulsive rule, crossings of other surfaces while sliding) are those of :mod:`.filippov`.
* **Samples** at ``t_eval`` come from the dense output (region r: the lift L_r z + K_r φ; sliding:
  the Filippov-weighted lift).  **Output extrema** over time windows: the outputs sampled at every
  solver step (ends and three interior points), each sign change of the output's derivative
  D_r (z, φ) = [L_r K_r] G_r (z, φ) (G_r the augmented matrix) refined by ``brentq`` on the dense
  output; on sliding segments the sampled local extrema of the lift are refined by a bounded
  scalar minimisation.

Like any step-based event detection it can miss a sign change and its return inside one step (a
near-tangential crossing); the exact method cannot (certified root exclusion).

Why one module of ~640 lines: it is the one independent driver every cross-check uses (simulation,
period maps with extrema, Filippov sliding), and its parts share the same segment loop and event
rules; split, each part would import the others' private helpers.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from types import SimpleNamespace

import numpy as np

from ..errors import ConvergenceError, ParameterError, TooManyEventsError
from ..runtime.form import PWAModel
from ._common import initial_sides, pattern_of, sliding_message, too_many_events_message
from ._sliding import (
    SlidingRecord,
    cross_while_sliding,
    filippov_field,
    filippov_jacobian,
    normal_components,
    regions_of,
    repulsive_start,
    sliding_exit,
    sliding_lift,
    sliding_model,
)
from .result import STATUS_MESSAGES, Event
from .strategies import Scipy


# scipy.integrate and scipy.optimize on first use: the exact engine imports this module (for the
# nonlinear sliding ODE) but most commands never call it, and the two cost ~0.3 s of start-up
def solve_ivp(*args, **kwargs):
    """:func:`scipy.integrate.solve_ivp`, imported on first call."""
    from scipy.integrate import solve_ivp as _solve_ivp

    return _solve_ivp(*args, **kwargs)


def brentq(*args, **kwargs):
    """:func:`scipy.optimize.brentq`, imported on first call."""
    from scipy.optimize import brentq as _brentq

    return _brentq(*args, **kwargs)


def minimize_scalar(*args, **kwargs):
    """:func:`scipy.optimize.minimize_scalar`, imported on first call."""
    from scipy.optimize import minimize_scalar as _minimize_scalar

    return _minimize_scalar(*args, **kwargs)


__all__ = ["ReferenceRun", "run_reference", "slide_ivp", "step_cap"]

#: no-progress threshold: a segment shorter than this (relative to max(1, |t|)) made no progress
_NO_PROGRESS = 1e-13
#: round-off band of a switching function for the "clearly on the other side" check at restarts
_NOISE_RTOL = 2.0**-46


@dataclass
class ReferenceRun:
    """Raw result of :func:`run_reference`.

    Attributes
    ----------
    t_end : float
    z_end : ndarray, shape (n,)
    status : int
        0 (end of the span) or 1 (stopped at a sliding onset, ``sliding="stop"``).
    message : str
    events : list of Event
    intervals : list of (float, float, int)
        Sliding intervals (t_start, t_end, surface) (``sliding="filippov"``).
    t, z, region, y : ndarray, shapes (n_t,), (n_t, n), (n_t,), (n_t, n_out)
        The samples at the ``t_eval`` points reached (region −1 on a sliding segment).
    maxima, minima : ndarray, shape (n_windows, n_out)
        Output extrema over each window (±inf for a window the run never entered).
    """

    t_end: float
    z_end: np.ndarray
    status: int
    message: str
    events: list[Event]
    intervals: list[tuple[float, float, int]] = field(default_factory=list)
    t: np.ndarray | None = None
    z: np.ndarray | None = None
    region: np.ndarray | None = None
    y: np.ndarray | None = None
    maxima: np.ndarray | None = None
    minima: np.ndarray | None = None


def step_cap(rt: PWAModel, per_period: int = 16) -> float:
    """Largest solve_ivp step of the Filippov reference: a fraction of the period of the highest harmonic.

    solve_ivp sees an event only as a sign change between two steps; the cap bounds how long a
    dip of a switching function below zero can be and still be missed.
    """
    return rt.period / (per_period * max(1, rt.n_harmonics))


def _switch_event(rt: PWAModel, k: int, side: int, n: int):
    """Terminal event of s_k for a trajectory on side ``side`` (±1) of it (the one crossing rule).

    The value is s_k itself, except that an exact zero on the + side reads as the smallest
    positive number (s = 0 belongs to the + side: arriving there is no crossing from it).
    """
    a, b = rt.S_z[k], rt.S_phi[k]
    plus = side > 0

    def ev(t, y):
        v = float(a @ y[:n] + b @ rt.phi(t))
        return v if (v != 0.0 or not plus) else 1e-300

    ev.terminal = True  # type: ignore[attr-defined]  # solve_ivp reads its options off the function
    ev.direction = -1.0 if plus else 1.0  # type: ignore[attr-defined]
    return ev


def _region_of(rt: PWAModel, sigma) -> int:
    if rt.selector.keyed:  # (the sides themselves: the pattern of many surfaces is a long integer)
        return int(rt.region_of_sides(sigma))
    return int(rt.region_of_pattern(pattern_of(sigma)))


def _onto_surface(rt: PWAModel, j: int, z: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Rows of z (at times t) moved along S_z[j] onto s_j = 0."""
    a = rt.S_z[j]
    s = z @ a + rt.phi(t).reshape(len(t), rt.n_basis) @ rt.S_phi[j]
    return z - np.outer(s / float(a @ a), a)


def slide_ivp(rt, j, rm, rp, others, sigma, t, t1, z, Phi, method, rtol, atol, max_step, dense, skip=()):
    """Integrate the nonlinear Filippov sliding ODE with solve_ivp until an exit or another surface.

    Parameters
    ----------
    rt : PWAModel
    j, rm, rp : int
        The jump surface and the regions r⁻, r⁺ on its two sides.
    others : sequence of int
        The other surfaces (their events are 2, 3, …), on the sides ``sigma``.
    sigma : ndarray of int, shape (m,)
    t, t1 : float
    z : ndarray, shape (n,)
        Start on s_j = 0.
    Phi : ndarray, shape (n, n), or None
        Also integrate the variational equation from this Jacobian.
    method, rtol, atol, max_step
        solve_ivp's; the step is capped at 1/128 of the period of the highest harmonic.
    dense : bool
        Return the dense output.
    skip : sequence of int
        Indices into ``others`` whose events are left out (no-progress handling).

    Returns
    -------
    (sol, t, z, hit, Phi)
        hit None at t1, 0 for σ⁻ = 0, 1 for σ⁺ = 0, 2 + i for others[i]; z projected onto s_j = 0.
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
    evs, ids = [e_minus, e_plus], [0, 1]
    for i, k in enumerate(others):
        if i in skip:
            continue
        evs.append(_switch_event(rt, k, int(sigma[k]), n))
        ids.append(2 + i)
    y0 = np.concatenate([z, Phi.ravel()]) if want_jac else np.array(z, float)
    # the exit functions oscillate with the forcing even where the state hardly moves (a sticking
    # phase), and a brief dip of σ⁻ below zero is an exit: a tight step cap keeps solve_ivp from
    # stepping over two sign changes
    max_step = min(max_step, step_cap(rt, 128))
    sol = solve_ivp(
        rhs, (t, t1), y0, method=method, rtol=rtol, atol=atol, max_step=max_step, events=evs, dense_output=dense
    )
    if not sol.success and sol.status != 1:
        raise ConvergenceError(f"Filippov sliding ODE: solve_ivp failed at t={sol.t[-1]:.12g}: {sol.message}")
    if sol.status != 1:
        y = sol.y[:, -1]
        hit, tend = None, float(t1)
    else:
        q = min((q for q in range(len(evs)) if len(sol.t_events[q])), key=lambda q: sol.t_events[q][0])
        hit, tend, y = ids[q], float(sol.t_events[q][0]), sol.y_events[q][0]
    znew = _onto_surface(rt, j, np.array(y[:n])[None, :], np.array([tend]))[0]
    return (sol.sol if dense else None), tend, znew, hit, (y[n:].reshape(n, n).copy() if want_jac else None)


class _Driver(SlidingRecord):
    def __init__(self, rt, strategy, t_eval, windows, sliding, max_events, region_max_step, who):
        self.rt = rt
        self.st = strategy
        self.te = np.asarray(t_eval if t_eval is not None else np.zeros(0), float).reshape(-1)
        self.windows = [(float(a), float(b)) for a, b in (windows or ())]
        self.sliding = sliding
        self.max_events = max_events
        self.who = who
        self.max_step = min(strategy.max_step, region_max_step)
        n, no = rt.n_states, len(rt.output_names)
        self.out_z = np.full((self.te.size, n), np.nan)
        self.out_y = np.full((self.te.size, no), np.nan)
        self.out_r = np.full(self.te.size, -1, dtype=np.int64)
        self.filled = np.zeros(self.te.size, bool)
        self.omax = np.full((len(self.windows), no), -np.inf)
        self.omin = np.full((len(self.windows), no), np.inf)
        self.dense = bool(self.te.size or self.windows)
        self.events: list[Event] = []
        self.intervals: list[tuple[float, float, int]] = []
        self._P: list = []
        self._D: list = []
        if self.windows:
            self._outs()
        self._implicit_jac = strategy.jacobian and strategy.implicit

    def _outs(self) -> tuple[list, list]:
        """Per region the output rows [L_r, K_r] on (z, φ) and those of their time derivative,
        extended to the regions built since (a keyed selector's regions are built on first entry)."""
        rt = self.rt
        for r in range(len(self._P), rt.n_regions):
            P = np.hstack([rt.L[r], rt.K[r]])
            self._P.append(P)
            self._D.append(P @ rt.augmented(r))
        return self._P, self._D

    # -- bookkeeping --
    def _add(self, ev: Event):
        self.events.append(ev)
        if self.max_events is not None and len(self.events) > self.max_events:
            last = self.events[-1]
            times = [e.t for e in self.events[-1000:]]
            raise TooManyEventsError(
                too_many_events_message(self.who, self.max_events, ev.t, self.rt.omega, times, last.surface_name)
            )

    def _fill(self, sol, ta, tb, region, j=None, rm=None, rp=None):
        """Samples of t_eval in [ta, tb] not taken yet, from the dense output ``sol``."""
        rt = self.rt
        sel = np.flatnonzero(~self.filled & (self.te >= ta) & (self.te <= tb))
        if not sel.size:
            return
        ts = self.te[sel]
        n = rt.n_states
        zz = np.atleast_2d(sol(ts)[:n].T).reshape(len(ts), n)
        if j is None:
            if region is None:  # one call across the switches: each sample's own region
                rr = np.atleast_1d(rt.region(zz, ts))
            else:
                rr = np.full(len(ts), region, dtype=np.int64)
            ph = rt.phi(ts).reshape(len(ts), rt.n_basis)
            self.out_y[sel] = rt.lift_in(rr, zz, ph)
            self.out_r[sel] = rr
        else:
            zz = _onto_surface(rt, j, zz, ts)
            self.out_y[sel] = sliding_lift(rt, j, rm, rp, zz, ts)
            self.out_r[sel] = -1
        self.out_z[sel] = zz
        self.filled[sel] = True

    @staticmethod
    def _fine(sol, lo, hi):
        """Every solver step's ends and three interior points, clipped to [lo, hi]."""
        ts = np.asarray(sol.t)
        fine = [ts[0]]
        for a, b in zip(ts[:-1], ts[1:]):
            fine.extend(a + (b - a) * np.array([0.25, 0.5, 0.75, 1.0]))
        return np.clip(np.array(fine), lo, hi)

    def _extrema(self, sol, ta, tb, region, j=None, rm=None, rp=None):
        """Fold the outputs along the dense output on [ta, tb] into the windows' extrema."""
        for w, (wa, wb) in enumerate(self.windows):
            lo, hi = max(ta, wa), min(tb, wb)
            if lo > hi:
                continue
            if j is None:
                self._region_extrema(w, sol, lo, hi, region)
            else:
                self._sliding_extrema(w, sol, lo, hi, j, rm, rp)

    def _region_extrema(self, w, sol, lo, hi, region):
        rt = self.rt
        nb = rt.n_basis
        fine = self._fine(sol, lo, hi)
        zs = sol.sol(fine).T
        ws = np.hstack([zs, rt.phi(fine).reshape(fine.size, nb)])
        if region is None:
            regs = np.atleast_1d(rt.region(zs, fine))
            P, D = self._outs()
            o = np.einsum("tab,tb->ta", np.stack(P)[regs], ws)
            do = np.einsum("tab,tb->ta", np.stack(D)[regs], ws)
        else:
            P, D = self._outs()
            o = ws @ P[region].T
            do = ws @ D[region].T
        omax, omin = self.omax[w], self.omin[w]
        np.maximum(omax, o.max(axis=0), out=omax)
        np.minimum(omin, o.min(axis=0), out=omin)

        def state(t):
            zt = sol.sol(t)
            return np.concatenate([zt, rt.phi(t)]), (region if region is not None else int(rt.region(zt, t)))

        def deriv(t, i):
            v, r = state(t)
            return self._outs()[1][r][i] @ v

        for i in range(o.shape[1]):
            for k in np.nonzero(do[:-1, i] * do[1:, i] < 0)[0]:
                tm = brentq(deriv, fine[k], fine[k + 1], args=(i,), xtol=1e-15, rtol=8.9e-16, maxiter=200)
                v, r = state(tm)
                val = self._outs()[0][r][i] @ v
                omax[i] = max(omax[i], val)
                omin[i] = min(omin[i], val)

    def _sliding_extrema(self, w, sol, lo, hi, j, rm, rp):
        rt = self.rt
        n = rt.n_states
        fine = self._fine(sol, lo, hi)

        def lift(t):
            tt = np.atleast_1d(np.asarray(t, float))
            zz = np.atleast_2d(sol.sol(tt)[:n].T).reshape(len(tt), n)
            return sliding_lift(rt, j, rm, rp, _onto_surface(rt, j, zz, tt), tt)

        o = lift(fine)
        omax, omin = self.omax[w], self.omin[w]
        np.maximum(omax, o.max(axis=0), out=omax)
        np.minimum(omin, o.min(axis=0), out=omin)
        for i in range(o.shape[1]):
            for sgn, best in ((1.0, omax), (-1.0, omin)):
                u = sgn * o[:, i]
                for k in np.nonzero(
                    (u[1:-1] >= u[:-2]) & (u[1:-1] >= u[2:]) & ((u[1:-1] > u[:-2]) | (u[1:-1] > u[2:]))
                )[0]:
                    a, b = fine[k], fine[k + 2]
                    if not b > a:
                        continue
                    res = minimize_scalar(
                        lambda t: -sgn * lift(t)[0, i],
                        bounds=(a, b),
                        method="bounded",
                        options={"xatol": 1e-14 * max(1.0, abs(b))},
                    )
                    val = float(lift(res.x)[0, i])
                    best[i] = max(best[i], val) if sgn > 0 else min(best[i], val)

    # -- region phases --
    def _one_call(self, t, t1, z):
        rt, st = self.rt, self.st
        jac = (lambda tt, zz: rt.M[rt.region(zz, tt)]) if self._implicit_jac else None
        kw = dict(jac=jac) if jac is not None else {}
        sol = solve_ivp(
            rt.rhs,
            (t, t1),
            z,
            method=st.method,
            rtol=st.rtol,
            atol=st.atol,
            max_step=self.max_step,
            dense_output=self.dense,
            **kw,
        )
        if sol.status < 0:
            raise ConvergenceError(
                f"{self.who}: solve_ivp failed at t={sol.t[-1]:.12g} (Ω = {rt.omega:g}): {sol.message}"
            )
        if self.dense:
            self._fill(sol.sol, t, t1, None)
            if self.windows:
                self._extrema(sol, t, t1, None)
        return float(t1), sol.y[:, -1].copy()

    def _watched(self, r: int) -> np.ndarray:
        """The surfaces region r tracks (PWAModel.watched), shape (m,) of bool."""
        w = self.rt.watched
        return np.ones(self.rt.n_surfaces, bool) if w is None else w[r]

    def _refresh(self, r, t, z, sigma, skip=-1):
        """The sides of the surfaces region r does not track, from their signs at (t, z) (a tie keeps the side)."""
        stale = ~self._watched(r)
        if skip >= 0:
            stale[skip] = False
        if stale.any():
            s = self.rt.S_z[stale] @ z + self.rt.S_phi[stale] @ self.rt.phi(t)
            sigma[stale] = np.where(s > 0, 1, np.where(s < 0, -1, sigma[stale]))

    def _crossing(self, k, r, t, z, sigma):
        """Flip surface k at (t, z) from region r; returns True at a sliding onset (side not flipped)."""
        rt = self.rt
        old = sigma[k]
        sigma[k] = -old
        self._refresh(r, t, z, sigma, skip=k)
        ra = _region_of(rt, sigma)
        ph = rt.phi(t)
        gt = float(rt.S_phi[k] @ (rt.Lambda @ ph))
        db = float(rt.S_z[k] @ rt.field_in(r, t, z)) + gt
        da = float(rt.S_z[k] @ rt.field_in(ra, t, z)) + gt
        if rt.jumps[k] and db * da < 0:  # the fields point towards each other (Eq. 22)
            sigma[k] = old
            self._add(Event(t, z.copy(), k, rt.surface_names[k], "sliding-start", r, -1))
            return True
        self._add(Event(t, z.copy(), k, rt.surface_names[k], "crossing", r, ra))
        return False

    def _across(self, r, t, z, sigma, exclude):
        """A surface region r watches, other than ``exclude``, clearly (beyond its round-off band) on
        the other side of its recorded side (a simultaneous crossing), or None.  The surface just crossed is left out:
        its located state may lie on the old side by the event finder's tolerance."""
        rt = self.rt
        ph = rt.phi(t)
        s = rt.S_z @ z + rt.S_phi @ ph
        band = _NOISE_RTOL * (np.abs(rt.S_z) @ np.abs(z) + np.abs(rt.S_phi) @ np.abs(ph))
        bad = [k for k in np.flatnonzero((sigma * s < -band) & self._watched(r)) if k != exclude]
        return int(bad[0]) if bad else None

    def _regular(self, t, t1, z, sigma, exclude=-1):
        """Region phases from (t, z) to t1 or a sliding onset; returns (t, z, j): j the onset's surface or None."""
        rt, st = self.rt, self.st
        n, m = rt.n_states, rt.n_surfaces
        stalled = touched = -1
        while t < t1:
            r = _region_of(rt, sigma)
            k = self._across(r, t, z, sigma, exclude) if m else None
            if k is not None:
                if self._crossing(k, r, t, z, sigma):
                    return t, z, k
                exclude = k
                continue
            Mr, Nr = rt.M[r], rt.N[r]

            def f(tt, zz, Mr=Mr, Nr=Nr):
                return Mr @ zz + Nr @ rt.phi(tt)

            tracked = self._watched(r)
            surf = [q for q in range(m) if q != stalled and tracked[q]]
            events = [_switch_event(rt, q, int(sigma[q]), n) for q in surf]
            kw = {"jac": (lambda tt, zz, Mr=Mr: Mr)} if self._implicit_jac else {}
            sol = solve_ivp(
                f,
                (t, t1),
                z,
                method=st.method,
                rtol=st.rtol,
                atol=st.atol,
                max_step=self.max_step,
                events=events or None,
                dense_output=self.dense,
                **kw,
            )
            if sol.status < 0:
                raise ConvergenceError(
                    f"{self.who}: solve_ivp failed at t={sol.t[-1]:.12g} (Ω = {rt.omega:g}): {sol.message}"
                )
            t_new = float(sol.t[-1])
            z_new = sol.y[:, -1].copy()
            if self.dense:
                self._fill(sol.sol, t, t_new, r)
                if self.windows:
                    self._extrema(sol, t, t_new, r)
            stalled = -1
            if sol.status != 1:
                self._refresh(r, t_new, z_new, sigma)
                return t_new, z_new, None
            q = min((q for q in range(len(surf)) if sol.t_events[q].size), key=lambda q: sol.t_events[q][0])
            jf = surf[q]
            t_ev, z_ev = float(sol.t_events[q][0]), np.array(sol.y_events[q][0])
            if t_ev - t <= _NO_PROGRESS * max(1.0, abs(t)):
                if jf == touched:
                    stalled = jf  # twice no progress on one surface (the state stays on it): leave its event out
                touched = jf
            else:
                touched = -1
            if self._crossing(jf, r, t_ev, z_ev, sigma):
                return t_ev, z_ev, jf
            exclude = jf
            t, z = (t_ev if t_ev > t else float(np.nextafter(t, np.inf))), z_ev
        return t, z, None

    # -- sliding phases (Filippov) --
    def _slide(self, j, t, t1, z, sigma):
        """Follow the sliding motion on j; returns (t, z, side): side 0 at the end of the span."""

        rt, st = self.rt, self.st
        m = rt.n_surfaces
        t_start = t
        z = _onto_surface(rt, j, np.asarray(z, float)[None, :], np.array([t]))[0]
        touched, skip = -1, ()
        while True:
            rm, rp = regions_of(rt, sigma, j)
            others = tuple(k for k in range(m) if k != j)
            sol, t_new, z_new, hit, _ = slide_ivp(
                rt, j, rm, rp, others, sigma, t, t1, z, None, st.method, st.rtol, st.atol, st.max_step, self.dense, skip
            )
            if self.dense:
                self._fill(sol, t, t_new, -1, j, rm, rp)
                if self.windows:
                    self._extrema(SimpleNamespace(t=sol.ts, sol=sol), t, t_new, -1, j, rm, rp)
            progress = t_new - t > _NO_PROGRESS * max(1.0, abs(t))
            t, z = t_new, z_new
            side = sliding_exit(hit)
            if side is not None:
                break
            skip = (hit - 2,) if (not progress and hit == touched) else ()
            touched = hit if not progress else -1
            sm = sliding_model(rt, j, pattern_of(sigma))
            side, extra, _, _ = cross_while_sliding(rt, sm, hit, t, z, sigma, self.who)
            k = others[hit - 2]
            self._add(Event(t, z.copy(), k, rt.surface_names[k], "crossing", -1, -1))
            for ev in extra:
                self._add(ev)
            if side != 0:
                break
        if side:
            sigma[j] = side
        return self._end_sliding(t_start, t, z, j, sigma, side)

    # -- the run --
    def run(self, t0, t1, z0) -> ReferenceRun:
        rt = self.rt
        z = np.array(z0, dtype=float)
        t = float(t0)
        if not self.st.restart_at_events:
            t, z = self._one_call(t, t1, z)
            return self._result(t, z, 0, STATUS_MESSAGES[0])
        sigma, slide = initial_sides(rt, t, z, _NOISE_RTOL)
        j = None
        if slide is not None:
            j = int(slide)
            self._add(Event(t, z.copy(), j, rt.surface_names[j], "sliding-start", _region_of(rt, sigma), -1))
            if self.sliding == "stop":
                keep = self.te <= t
                self.out_z[keep], self.out_r[keep], self.filled[keep] = z, _region_of(rt, sigma), True
                self.out_y[keep] = rt.L[_region_of(rt, sigma)] @ z + rt.K[_region_of(rt, sigma)] @ rt.phi(t)
                return self._result(t, z, 1, sliding_message(t, rt, j))
        elif self.sliding == "filippov":
            for ev in repulsive_start(rt, t, z, sigma, _NOISE_RTOL):
                self._add(ev)
        exclude = -1
        while True:
            if j is None:
                t, z, j = self._regular(t, t1, z, sigma, exclude)
                if j is None:
                    break
                if self.sliding == "stop":
                    return self._result(t, z, 1, sliding_message(t, rt, j))
                continue
            t, z, side = self._slide(j, t, t1, z, sigma)
            if side == 0:
                break
            exclude, j = j, None
        return self._result(t, z, 0, STATUS_MESSAGES[0])

    def _result(self, t, z, status, message) -> ReferenceRun:
        keep = self.filled
        return ReferenceRun(
            float(t),
            z,
            status,
            message,
            self.events,
            self.intervals,
            self.te[keep],
            self.out_z[keep],
            self.out_r[keep],
            self.out_y[keep],
            self.omax,
            self.omin,
        )


def run_reference(
    rt: PWAModel,
    t0: float,
    t1: float,
    z0: np.ndarray,
    strategy: Scipy,
    *,
    t_eval: np.ndarray | None = None,
    windows=(),
    sliding: str = "stop",
    max_events: int | None = 100_000,
    region_max_step: float = np.inf,
    who: str = "simulate (scipy)",
) -> ReferenceRun:
    """Simulate ``rt`` from (t0, z0) to t1 with solve_ivp (arguments already validated).

    Parameters
    ----------
    rt : PWAModel
    t0, t1 : float
        t1 > t0, absolute times of φ(t).
    z0 : ndarray, shape (n,)
    strategy : Scipy
        Method, tolerances, analytic Jacobian, ``max_step``, ``restart_at_events``.
    t_eval : ndarray, shape (n_t,), optional
        Sorted sample times in [t0, t1].
    windows : sequence of (float, float)
        Time windows over which the output extrema are computed.
    sliding : {"stop", "filippov"}
        At a sliding onset on a jump surface: stop (status 1) or follow the Filippov motion.
    max_events : int or None
        Raise :class:`~pwlreduce.errors.TooManyEventsError` beyond this many events (None: no limit).
    region_max_step : float
        Cap on the step of the region phases (with ``strategy.max_step``).
    who : str
        Name of the caller in the error messages.

    Returns
    -------
    ReferenceRun
    """
    if sliding not in ("stop", "filippov"):
        raise ParameterError(f"run_reference: 'sliding' must be 'stop' or 'filippov', got {sliding!r}")
    return _Driver(rt, strategy, t_eval, windows, sliding, max_events, region_max_step, who).run(t0, t1, z0)
