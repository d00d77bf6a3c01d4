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
Inside one region the augmented state w = (z, φ) obeys the autonomous linear system ẇ = G_r w,
G_r = [[M_r, N_r], [0, ΩΛ]] (:meth:`PWAModel.augmented`).  The period is cut into n equal steps
h = T/n with n ≥ ``min_steps_per_period`` and ρ h ≤ θ, ρ the largest |eigenvalue| of any M_r and of
ΩΛ (``theta`` of :class:`ExactStepping`).  A step is one product with expm(G_r h)
(precomputed per region and per Ω); φ at the step ends comes from an exact table.  Within a step
the in-region solution w(τ) = Σ_k G_r^k w₀ τ^k / k! is a rapidly convergent Taylor series
(ρτ ≤ θ; summed to round-off), so any scalar along it — a switching function s_j, an output o_i
or their time derivatives — is a polynomial in τ that is solved to round-off:

* a crossing of surface j: s_j changes sign between the step ends, or ṡ_j changes sign with s_j
  turning back towards the surface and reaching it inside the step (the double crossing a plain
  sign test misses);
* an extremum of an output: ȯ_i changes sign between the ends of a segment; the extremum value is
  the polynomial at the root.  The window's maximum/minimum is the largest/smallest of the segment
  end values and these interior extrema, so it is exact to round-off, not to the sampling.

The kernel is compiled with numba (``cache=True``; the first call of a session compiles or loads it).

When a Filippov model enters an attracting sliding motion the kernel stops and the period map is
computed by :func:`pwlreduce.simulate.filippov_flow` instead (exact end state and Jacobian, with
the saltation and sliding-flow terms; extrema from dense samples).  Limits: two sign changes of ṡ_j or ȯ_i
within one step (ρh ≤ θ) are not resolved; lower ``theta`` if a model has such fine structure.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numba
import numpy as np

from .errors import ConvergenceError, InitialStateError, ParameterError, TooManyEventsError
from ._util import single_blas  # re-exported (it was defined here)
from .runtime import PWAModel

__all__ = [
    "ExactStepping",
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

_KMAX = 64  # highest Taylor degree inside one step
_OK, _TOO_MANY_EVENTS, _SLIDING = 0, 1, 2


# ------------------------------------------------------------------------------------------------
# options
# ------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ExactStepping:
    """How the exact period-map kernel cuts a forcing period into steps.

    Parameters
    ----------
    theta : float
        ρ h ≤ theta with ρ the largest |eigenvalue| of any region's M_r and of ΩΛ (0 < theta ≤ 1.5).
        Every step is exact whatever theta is; theta only sets how finely sign changes of
        switching functions and output derivatives are looked for.
    min_steps_per_period : int
        At least this many steps per forcing period (≥ 4).
    max_events_per_period : int
        Stop with :class:`~pwlreduce.errors.TooManyEventsError` beyond this many switching events
        per forcing period on average (chattering).
    """

    theta: float = 0.5
    min_steps_per_period: int = 32
    max_events_per_period: int = 1000

    def __post_init__(self):
        if not (isinstance(self.theta, (int, float)) and 0 < float(self.theta) <= 1.5):
            raise ParameterError(f"ExactStepping: 'theta' must be in (0, 1.5], got {self.theta!r}")
        if not isinstance(self.min_steps_per_period, (int, np.integer)) or self.min_steps_per_period < 4:
            raise ParameterError(
                f"ExactStepping: 'min_steps_per_period' must be an integer ≥ 4, got {self.min_steps_per_period!r}"
            )
        if not isinstance(self.max_events_per_period, (int, np.integer)) or self.max_events_per_period < 1:
            raise ParameterError(
                f"ExactStepping: 'max_events_per_period' must be an integer ≥ 1, got {self.max_events_per_period!r}"
            )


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
    stepping : ExactStepping
    """

    tol: float = 1e-10
    max_iter: int = 30
    warmup_periods: int = 20
    stepping: ExactStepping = field(default_factory=ExactStepping)

    def __post_init__(self):
        if not (0 < float(self.tol) < 1e-2):
            raise ParameterError(f"ShootingOptions: 'tol' must be in (0, 1e-2), got {self.tol!r}")
        if not isinstance(self.max_iter, (int, np.integer)) or self.max_iter < 1:
            raise ParameterError(f"ShootingOptions: 'max_iter' must be an integer ≥ 1, got {self.max_iter!r}")
        if not isinstance(self.warmup_periods, (int, np.integer)) or self.warmup_periods < 0:
            raise ParameterError(
                f"ShootingOptions: 'warmup_periods' must be an integer ≥ 0, got {self.warmup_periods!r}"
            )
        if not isinstance(self.stepping, ExactStepping):
            raise ParameterError("ShootingOptions: 'stepping' must be an ExactStepping")


# ------------------------------------------------------------------------------------------------
# the compiled kernel
# ------------------------------------------------------------------------------------------------
@numba.njit(cache=True)
def _basis_into(t, omega, nh, out):
    out[0] = 1.0
    for j in range(1, nh + 1):
        a = j * omega * t
        out[2 * j - 1] = math.cos(a)
        out[2 * j] = math.sin(a)


@numba.njit(cache=True, inline="always")
def _dot(a, b):
    acc = 0.0
    for i in range(a.size):
        acc += a[i] * b[i]
    return acc


@numba.njit(cache=True)
def _taylor(G, w, dt, U):
    """U[k] = G^k w / k!; returns the highest degree K kept (terms below round-off dropped)."""
    d = w.size
    wn = 1e-300
    for i in range(d):
        U[0, i] = w[i]
        if abs(w[i]) > wn:
            wn = abs(w[i])
    small = 0
    k = 0
    p = 1.0
    while k < _KMAX:
        nrm = 0.0
        for i in range(d):
            acc = 0.0
            for j in range(d):
                acc += G[i, j] * U[k, j]
            acc /= k + 1
            U[k + 1, i] = acc
            if abs(acc) > nrm:
                nrm = abs(acc)
        k += 1
        p *= dt
        term = nrm * p
        if term > wn:
            wn = term
        if term <= 1e-18 * wn:
            small += 1
            if small >= 2:
                break
        else:
            small = 0
    return k


@numba.njit(cache=True)
def _poly_vec(U, K, tau, out):
    d = out.size
    for i in range(d):
        acc = U[K, i]
        for k in range(K - 1, -1, -1):
            acc = acc * tau + U[k, i]
        out[i] = acc


@numba.njit(cache=True)
def _row_coeffs(c, U, K, cs):
    d = c.size
    for k in range(K + 1):
        acc = 0.0
        for i in range(d):
            acc += c[i] * U[k, i]
        cs[k] = acc


@numba.njit(cache=True)
def _peval(cs, K, tau):
    acc = cs[K]
    for k in range(K - 1, -1, -1):
        acc = acc * tau + cs[k]
    return acc


@numba.njit(cache=True)
def _pderiv(cs, K, dcs):
    for k in range(K):
        dcs[k] = (k + 1) * cs[k + 1]
    dcs[K] = 0.0


@numba.njit(cache=True)
def _bracket(cs, K, lo, hi, lo_nonneg):
    """Shrink [lo, hi] around the sign change of the polynomial; return the end on the far side.

    ``lo_nonneg`` is the side (p ≥ 0 or not) of ``lo``; ``hi`` is assumed on the other side.
    Illinois regula falsi with bisection safeguard, to round-off.
    """
    flo = _peval(cs, K, lo)
    fhi = _peval(cs, K, hi)
    side = 0
    for _ in range(200):
        width = hi - lo
        if width <= 2.5e-16 * max(abs(hi), abs(lo)) or width <= 1e-300:
            break
        if flo != fhi:
            x = hi - fhi * (hi - lo) / (fhi - flo)
        else:
            x = 0.5 * (lo + hi)
        if not (lo < x < hi):
            x = 0.5 * (lo + hi)
        # keep the bracket shrinking fast: fall back to bisection every other stagnant step
        fx = _peval(cs, K, x)
        if (fx >= 0.0) == lo_nonneg:
            lo, flo = x, fx
            if side == -1:
                fhi *= 0.5
            side = -1
        else:
            hi, fhi = x, fx
            if side == 1:
                flo *= 0.5
            side = 1
        if hi - lo > 0.5 * width:  # poor progress: bisect
            x = 0.5 * (lo + hi)
            fx = _peval(cs, K, x)
            if (fx >= 0.0) == lo_nonneg:
                lo, flo = x, fx
            else:
                hi, fhi = x, fx
            side = 0
    return hi


@numba.njit(cache=True)
def _taylor_series(A, scale, X, T1, T2, kmax):
    """X = Σ_k (scale·A)^k / k! summed until two consecutive terms are below 1e-18 (or k = kmax)."""
    n = A.shape[0]
    for i in range(n):
        for j in range(n):
            X[i, j] = 0.0
            T1[i, j] = 0.0
        X[i, i] = 1.0
        T1[i, i] = 1.0
    small = 0
    for k in range(1, kmax + 1):
        nrm = 0.0
        for i in range(n):
            for j in range(n):
                acc = 0.0
                for l in range(n):
                    acc += A[i, l] * T1[l, j]
                T2[i, j] = acc * scale / k
                if abs(T2[i, j]) > nrm:
                    nrm = abs(T2[i, j])
        for i in range(n):
            for j in range(n):
                T1[i, j] = T2[i, j]
                X[i, j] += T2[i, j]
        if nrm <= 1e-18:
            small += 1
            if small >= 2:
                break
        else:
            small = 0


@numba.njit(cache=True)
def _expm_taylor(M, dt, X, T1, T2):
    """X = expm(M dt) by its Taylor series (‖M dt‖ moderate: dt is at most one step)."""
    _taylor_series(M, dt, X, T1, T2, _KMAX)


@numba.njit(cache=True)
def _left_mul(A, Phi, tmp):
    """Phi ← A @ Phi for square n × n (A may be a view with leading n columns used)."""
    n = Phi.shape[0]
    for i in range(n):
        for j in range(n):
            acc = 0.0
            for l in range(n):
                acc += A[i, l] * Phi[l, j]
            tmp[i, j] = acc
    for i in range(n):
        for j in range(n):
            Phi[i, j] = tmp[i, j]


@numba.njit(cache=True, inline="always")
def _segment_extrema(r, wa, wb, dt, U, K, have_u, G, P, D, oa, da, ob, db, omax, omin, cs, dcs):
    """Update omax/omin with the extrema of every output on one in-region segment [0, dt].

    ``oa``/``da`` hold the outputs and their derivatives at the segment start (region r); ``ob``/``db``
    receive them at the end.
    """
    no = P.shape[1]
    d = wb.size
    for i in range(no):
        acc_o = 0.0
        acc_d = 0.0
        for l in range(d):
            acc_o += P[r, i, l] * wb[l]
            acc_d += D[r, i, l] * wb[l]
        ob[i] = acc_o
        db[i] = acc_d
    for i in range(no):
        o_b = ob[i]
        d_b = db[i]
        if oa[i] > omax[i]:
            omax[i] = oa[i]
        if oa[i] < omin[i]:
            omin[i] = oa[i]
        if o_b > omax[i]:
            omax[i] = o_b
        if o_b < omin[i]:
            omin[i] = o_b
        if da[i] * d_b < 0.0:
            # an interior extremum: a local max (da > 0 > db) can only raise omax, a local min only
            # lower omin; skip it when a generous bound shows it cannot (|ȯ| ≤ max(|da|, |db|) on
            # a short segment, doubled for safety)
            reach = 2.0 * dt * max(abs(da[i]), abs(d_b))
            if da[i] > 0.0:
                if max(oa[i], o_b) + reach < omax[i]:
                    continue
            elif min(oa[i], o_b) - reach > omin[i]:
                continue
            if not have_u:
                K = _taylor(G[r], wa, dt, U)
                have_u = True
            _row_coeffs(P[r, i], U, K, cs)
            _pderiv(cs, K, dcs)
            # the derivative polynomial's sign change, by the exact polynomial
            d0 = _peval(dcs, K, 0.0)
            d1 = _peval(dcs, K, dt)
            if (d0 >= 0.0) != (d1 >= 0.0):
                tm = _bracket(dcs, K, 0.0, dt, d0 >= 0.0)
                om = _peval(cs, K, tm)
                if om > omax[i]:
                    omax[i] = om
                if om < omin[i]:
                    omin[i] = om
    return K, have_u


@numba.njit(cache=True)
def _start_values(r, w, P, D, dSw, oa, da, dsa, recording):
    """Outputs, their derivatives and the switching derivatives at w in region r."""
    for j in range(dSw.shape[1]):
        dsa[j] = _dot(dSw[r, j], w)
    if recording:
        for i in range(P.shape[1]):
            oa[i] = _dot(P[r, i], w)
            da[i] = _dot(D[r, i], w)


@numba.njit(cache=True)
def _expm(A, out):
    """out = expm(A) by scaling and squaring of a Taylor series (accurate to round-off)."""
    d = A.shape[0]
    nrm = 0.0
    for j in range(d):
        col = 0.0
        for i in range(d):
            col += abs(A[i, j])
        if col > nrm:
            nrm = col
    sq = 0
    while nrm > 0.25 and sq < 60:
        nrm *= 0.5
        sq += 1
    T = np.zeros((d, d))
    X = np.zeros((d, d))
    Y = np.zeros((d, d))
    _taylor_series(A, 0.5**sq, X, T, Y, 29)
    for _ in range(sq):
        for i in range(d):
            for j in range(d):
                acc = 0.0
                for l in range(d):
                    acc += X[i, l] * X[l, j]
                Y[i, j] = acc
        for i in range(d):
            for j in range(d):
                X[i, j] = Y[i, j]
    for i in range(d):
        for j in range(d):
            out[i, j] = X[i, j]


@numba.njit(cache=True)
def _run(
    z0, n_steps, n_per, h, t0, omega, nh,
    G, E, M, N, Sw, dSw, table, jumps, P, D, phi_tab,
    jacobian, rec_start, log_start, max_events,
    z_out, Phi, omax, omin, zb, ev_t, ev_j, ev_up, counts,
):
    """Advance z0 over n_steps steps of length h from t0 (see the module docstring).

    Returns (status, n_events_logged, n_events_total, t_end).
    """
    n = z0.size
    nb = phi_tab.shape[1]
    d = n + nb
    m = Sw.shape[0]
    no = P.shape[1]
    w = np.empty(d)
    wb = np.empty(d)
    ws = np.empty(d)
    U = np.empty((_KMAX + 1, d))
    cs = np.empty(_KMAX + 1)
    dcs = np.empty(_KMAX + 1)
    X = np.empty((n, n))
    T1 = np.empty((n, n))
    T2 = np.empty((n, n))
    tmp = np.empty((n, n))
    Sal = np.empty((n, n))
    fo = np.empty(n)
    fn = np.empty(n)
    oa = np.empty(no)
    da = np.empty(no)
    ob = np.empty(no)
    db = np.empty(no)
    dsa = np.empty(m)
    dsb = np.empty(m)
    for i in range(n):
        w[i] = z0[i]
    for i in range(nb):
        w[n + i] = phi_tab[0, i]
    if jacobian:
        for i in range(n):
            for j in range(n):
                Phi[i, j] = 1.0 if i == j else 0.0
    for i in range(no):
        omax[i] = -np.inf
        omin[i] = np.inf
    # initial sign bits
    bits = 0
    for j in range(m):
        if _dot(Sw[j], w) >= 0.0:
            bits |= 1 << j
    r = table[bits]
    n_log = 0
    n_tot = 0
    status = 0
    valid = False  # oa, da, dsa hold the values at w in region r
    for step in range(n_steps):
        if step == rec_start:
            for i in range(n):
                zb[0, i] = w[i]
            valid = False
        nxt = (step + 1) % n_per
        t_step = t0 + step * h
        recording = step >= rec_start
        logging = step >= log_start
        a = 0.0
        suppress = -1
        while True:
            if not valid:
                _start_values(r, w, P, D, dSw, oa, da, dsa, recording)
                valid = True
            dt = h - a
            full = a == 0.0
            have_u = False
            K = 0
            if full:
                for i in range(n):
                    acc = 0.0
                    for j in range(d):
                        acc += E[r, i, j] * w[j]
                    wb[i] = acc
            else:
                K = _taylor(G[r], w, dt, U)
                have_u = True
                _poly_vec(U, K, dt, wb)
            for i in range(nb):
                wb[n + i] = phi_tab[nxt, i]
            # --- crossings --------------------------------------------------------------------
            cand = -1
            best = np.inf
            for j in range(m):
                bit = (bits >> j) & 1
                sb = 0.0
                acc = 0.0
                for l in range(d):
                    sb += Sw[j, l] * wb[l]
                    acc += dSw[r, j, l] * wb[l]
                dsb[j] = acc
                need = False
                hi = dt
                if (sb >= 0.0) != (bit == 1):
                    if j == suppress:
                        scale = 0.0
                        for i in range(d):
                            scale += abs(Sw[j, i] * wb[i])
                        if abs(sb) <= 1e-11 * scale:
                            continue
                    need = True
                else:
                    turning = (bit == 1 and dsa[j] < 0.0 and dsb[j] > 0.0) or (bit == 0 and dsa[j] > 0.0 and dsb[j] < 0.0)
                    if turning:
                        if not have_u:
                            K = _taylor(G[r], w, dt, U)
                            have_u = True
                        _row_coeffs(Sw[j], U, K, cs)
                        _pderiv(cs, K, dcs)
                        d0 = _peval(dcs, K, 0.0)
                        d1 = _peval(dcs, K, dt)
                        if (d0 >= 0.0) != (d1 >= 0.0):
                            tm = _bracket(dcs, K, 0.0, dt, d0 >= 0.0)
                            sm = _peval(cs, K, tm)
                            if (sm >= 0.0) != (bit == 1):
                                need = True
                                hi = tm
                                if j == suppress:
                                    scale = 0.0
                                    for i in range(d):
                                        scale += abs(Sw[j, i] * wb[i])
                                    if abs(sm) <= 1e-11 * scale:
                                        need = False
                if need:
                    if not have_u:
                        K = _taylor(G[r], w, dt, U)
                        have_u = True
                    _row_coeffs(Sw[j], U, K, cs)
                    p_hi = _peval(cs, K, hi)
                    if (p_hi >= 0.0) == (bit == 1):
                        continue  # round-off: the exact polynomial does not cross
                    p_lo = _peval(cs, K, 0.0)
                    if (p_lo >= 0.0) != (bit == 1):
                        scale = 0.0
                        for i in range(d):
                            scale += abs(Sw[j, i] * w[i])
                        if j == suppress and abs(p_lo) <= 1e-11 * scale:
                            # round-off at the point of the last event on this surface: the start
                            # belongs to the side just entered; look for the genuine return
                            tau = _bracket(cs, K, 0.0, hi, bit == 1)
                        else:
                            tau = 0.0
                    else:
                        tau = _bracket(cs, K, 0.0, hi, bit == 1)
                    if tau < best:
                        best = tau
                        cand = j
            if cand < 0:
                if recording:
                    K, have_u = _segment_extrema(r, w, wb, dt, U, K, have_u, G, P, D, oa, da, ob, db, omax, omin, cs, dcs)
                    for i in range(no):
                        oa[i] = ob[i]
                        da[i] = db[i]
                for j in range(m):
                    dsa[j] = dsb[j]
                if jacobian:
                    if full:
                        _left_mul(E[r], Phi, tmp)
                    else:
                        _expm_taylor(M[r], dt, X, T1, T2)
                        _left_mul(X, Phi, tmp)
                for i in range(d):
                    w[i] = wb[i]
                break
            # --- an event at a + best ------------------------------------------------------------
            tau = best
            j = cand
            at_end = a + tau >= h * (1.0 - 1e-15)
            _poly_vec(U, K, tau, ws)
            if at_end:
                for i in range(nb):
                    ws[n + i] = phi_tab[nxt, i]
            else:
                _basis_into(t_step + a + tau, omega, nh, ws[n:])
            if recording:
                K, have_u = _segment_extrema(r, w, ws, tau, U, K, have_u, G, P, D, oa, da, ob, db, omax, omin, cs, dcs)
            if jacobian and tau > 0.0:
                _expm_taylor(M[r], tau, X, T1, T2)
                _left_mul(X, Phi, tmp)
            bit = (bits >> j) & 1
            bits ^= 1 << j
            r_new = table[bits]
            if jumps[j]:
                ds_old = _dot(dSw[r, j], ws)
                ds_new = _dot(dSw[r_new, j], ws)
                going_up = bit == 0
                if (going_up and ds_new < 0.0) or ((not going_up) and ds_new > 0.0):
                    status = 2
                    for i in range(n):
                        z_out[i] = ws[i]
                    return status, n_log, n_tot, t_step + a + tau
                if jacobian and ds_old != 0.0:
                    for i in range(n):
                        acc_o = 0.0
                        acc_n = 0.0
                        for l in range(d):
                            if l < n:
                                acc_o += M[r, i, l] * ws[l]
                                acc_n += M[r_new, i, l] * ws[l]
                            else:
                                acc_o += N[r, i, l - n] * ws[l]
                                acc_n += N[r_new, i, l - n] * ws[l]
                        fo[i] = acc_o
                        fn[i] = acc_n
                    for i in range(n):
                        for l in range(n):
                            Sal[i, l] = (1.0 if i == l else 0.0) + (fn[i] - fo[i]) * Sw[j, l] / ds_old
                    _left_mul(Sal, Phi, tmp)
            n_tot += 1
            if logging:
                counts[j, 1 - bit] += 1
                if n_log < ev_t.size:
                    ev_t[n_log] = t_step + a + tau
                    ev_j[n_log] = j
                    ev_up[n_log] = 1 - bit
                    n_log += 1
            if n_tot > max_events:
                status = 1
                for i in range(n):
                    z_out[i] = ws[i]
                return status, n_log, n_tot, t_step + a + tau
            r = r_new
            for i in range(d):
                w[i] = ws[i]
            valid = False
            suppress = j
            if at_end:
                break
            a = a + tau
        if recording and (step + 1 - rec_start) % n_per == 0:
            q = (step + 1 - rec_start) // n_per
            if q < zb.shape[0]:
                for i in range(n):
                    zb[q, i] = w[i]
    for i in range(n):
        z_out[i] = w[i]
    return status, n_log, n_tot, t0 + n_steps * h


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


class PeriodMap:
    """The exact k-period map of a :class:`PWAModel` (see the module docstring).

    Parameters
    ----------
    rt : PWAModel
    stepping : ExactStepping, optional

    Attributes
    ----------
    n_per : int
        Steps per forcing period.
    h : float
        Step length T / n_per.
    """

    def __init__(self, rt: PWAModel, stepping: ExactStepping | None = None):
        if not isinstance(rt, PWAModel):
            raise ParameterError(f"PeriodMap: argument 'rt' must be a PWAModel, got {type(rt).__name__}")
        stepping = stepping or ExactStepping()
        self.rt = rt
        self.stepping = stepping
        n, nb, R = rt.n_states, rt.n_basis, rt.n_regions
        rho = max(float(np.max(np.abs(np.linalg.eigvals(rt.M[r])))) if n else 0.0 for r in range(R))
        rho = max(rho, rt.omega * rt.n_harmonics)
        T = rt.period
        self.n_per = int(max(stepping.min_steps_per_period, math.ceil(T * rho / stepping.theta)))
        self.h = T / self.n_per
        G = np.stack([rt.augmented(r) for r in range(R)])
        self.G = np.ascontiguousarray(G)
        E = np.empty((R, n + nb, n + nb))
        for r in range(R):
            _expm(np.ascontiguousarray(G[r] * self.h), E[r])
        self.E = np.ascontiguousarray(E[:, :n])
        Sw = np.hstack([rt.S_z, rt.S_phi]) if rt.n_surfaces else np.zeros((0, n + nb))
        self.Sw = np.ascontiguousarray(Sw)
        self.dSw = np.ascontiguousarray(np.stack([Sw @ G[r] for r in range(R)]))
        P = np.concatenate([rt.L, rt.K], axis=2)
        self.P = np.ascontiguousarray(P)
        self.D = np.ascontiguousarray(np.einsum("rab,rbc->rac", P, G))
        self.phi_tab = np.ascontiguousarray(rt.phi(np.arange(self.n_per) * self.h).reshape(self.n_per, nb))
        self.table = np.ascontiguousarray(rt.region_of_signs.astype(np.int64))
        self.jumps = np.ascontiguousarray(rt.jumps.astype(np.bool_))
        self.M = np.ascontiguousarray(rt.M)
        self.N = np.ascontiguousarray(rt.N)

    @classmethod
    def of(cls, rt: PWAModel, stepping: ExactStepping | None = None) -> "PeriodMap":
        """The (cached) period map of ``rt``."""
        stepping = stepping or ExactStepping()
        key = ("PeriodMap", stepping)
        pm = rt._cache.get(key)
        if pm is None:
            pm = cls(rt, stepping)
            rt._cache[key] = pm
        return pm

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
        max_logged_events: int = 100_000,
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
        """
        z0 = np.asarray(z0, dtype=float).reshape(-1)
        n = self.n_states
        if z0.shape != (n,):
            raise InitialStateError(f"PeriodMap.run: argument 'z0' must have shape ({n},), got {z0.shape}")
        if not np.all(np.isfinite(z0)):
            raise InitialStateError("PeriodMap.run: argument 'z0' has NaN or infinite entries")
        n_periods = int(n_periods)
        if n_periods < 1:
            raise ParameterError(f"PeriodMap.run: 'n_periods' must be ≥ 1, got {n_periods}")
        record = int(min(max(record, 0), n_periods))
        log_events = n_periods if log_events is None else int(min(max(log_events, 0), n_periods))
        n_steps = n_periods * self.n_per
        rec_start = (n_periods - record) * self.n_per if record else n_steps + 1
        log_start = (n_periods - log_events) * self.n_per
        no = self.P.shape[1]
        m = self.Sw.shape[0]
        z_out = np.empty(n)
        Phi = np.empty((n, n))
        omax = np.empty(no)
        omin = np.empty(no)
        zb = np.full((record + 1, n), np.nan)
        cap = int(max_logged_events)
        ev_t = np.empty(cap)
        ev_j = np.empty(cap, dtype=np.int64)
        ev_up = np.empty(cap, dtype=np.int64)
        counts = np.zeros((m, 2), dtype=np.int64)
        max_events = self.stepping.max_events_per_period * n_periods
        status, n_log, n_tot, t_end = _run(
            z0, n_steps, self.n_per, self.h, 0.0, self.rt.omega, self.rt.n_harmonics,
            self.G, self.E, self.M, self.N, self.Sw, self.dSw, self.table, self.jumps, self.P, self.D, self.phi_tab,
            bool(jacobian), rec_start, log_start, max_events,
            z_out, Phi, omax, omin, zb, ev_t, ev_j, ev_up, counts,
        )
        if status == _TOO_MANY_EVENTS:
            raise TooManyEventsError(
                f"more than {self.stepping.max_events_per_period} switching events per period on average "
                f"(Ω = {self.rt.omega:g}, stopped at t = {t_end:.6g}): chattering? Raise "
                "ExactStepping(max_events_per_period=...) if the motion is genuine"
            )
        if status == _SLIDING:
            # the kernel follows crossings only: a sliding Filippov motion goes through the Filippov
            # simulator, whose flow map carries the exact Jacobian of the sliding segments too
            return self._run_filippov(z0, n_periods, jacobian, record)
        return PeriodMapResult(
            z_end=z_out,
            Phi=Phi if jacobian else None,
            maxima=omax if record else None,
            minima=omin if record else None,
            z_periods=zb if record else None,
            event_times=ev_t[:n_log].copy(),
            event_surfaces=ev_j[:n_log].copy(),
            event_up=ev_up[:n_log].copy(),
            crossings=counts,
            n_events=int(n_tot),
        )


    def _run_filippov(self, z0: np.ndarray, n_periods: int, jacobian: bool, record: int,
                      samples_per_period: int = 4000) -> "PeriodMapResult":
        """:meth:`run` for a Filippov model that slides: exact end state and Jacobian from
        :func:`pwlreduce.simulate.filippov_flow`; extrema from dense samples (:func:`_sampled_extrema`)."""
        from .simulate import filippov_flow, simulate

        rt, T = self.rt, self.rt.period
        t_rec = (n_periods - record) * T
        res = filippov_flow(rt, z0, 0.0, n_periods * T, jacobian=jacobian,
                            max_events=self.stepping.max_events_per_period * n_periods)
        crossings = [e for e in res.events if e.kind == "crossing"]
        times = np.array([e.t for e in crossings])
        surfaces = np.array([e.surface for e in crossings], dtype=np.int64)
        # upward where ṡ_j = S_z·f + S_phi·φ' > 0 in the region entered
        up = np.array([int(rt.S_z[e.surface] @ rt.field_in(e.region_after, e.t, e.z)
                           + rt.S_phi[e.surface] @ (rt.Lambda @ rt.phi(e.t)) > 0) for e in crossings], dtype=np.int64)
        counts = np.zeros((rt.n_surfaces, 2), dtype=np.int64)
        for j, u in zip(surfaces, up):
            counts[j, u] += 1
        omax = omin = zb = None
        if record:
            z_rec = simulate(rt, (0.0, t_rec), z0, t_eval=np.array([t_rec])).z_end if t_rec > 0 else z0
            N = int(samples_per_period)
            tr = simulate(rt, (t_rec, n_periods * T), z_rec, t_eval=np.linspace(t_rec, n_periods * T, record * N + 1))
            omax, omin = _sampled_extrema(np.asarray(tr.y_full))
            zb = np.asarray(tr.z)[::N][: record + 1]
        return PeriodMapResult(
            z_end=np.array(res.z1), Phi=np.array(res.Phi) if jacobian else None, maxima=omax, minima=omin,
            z_periods=zb, event_times=times, event_surfaces=surfaces, event_up=up, crossings=counts,
            n_events=len(res.events), sliding=bool(res.sliding_intervals),
        )

def _sampled_extrema(y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Maxima and minima of each column of densely sampled outputs, refined by a parabola through
    the extreme sample and its neighbours (relative error ~(π/N)⁴ at a smooth extremum with N
    samples per period; exact at a kink that falls on a sample)."""
    no = y.shape[1]
    omax, omin = np.empty(no), np.empty(no)
    for i in range(no):
        for sign, out in ((1.0, omax), (-1.0, omin)):
            v = sign * y[:, i]
            j = int(np.argmax(v))
            best = v[j]
            if 0 < j < v.size - 1:
                a, b, c = v[j - 1], v[j], v[j + 1]
                den = a - 2 * b + c
                if den < 0:
                    best = b - 0.125 * (a - c) ** 2 / den
            out[i] = sign * best
    return omax, omin


def as_runtime(model, omega: float | None = None) -> PWAModel:
    """The runtime form of ``model`` (a FullModel/ReducedModel, or a PWAModel) at Ω = ``omega``."""
    if isinstance(model, PWAModel):
        if omega is not None and not np.isclose(float(omega), model.omega, rtol=1e-14, atol=0):
            raise ParameterError(
                f"a PWAModel is built for Ω = {model.omega:g}; got omega = {omega!r} (pass the model itself to vary Ω)"
            )
        return model
    if not hasattr(model, "runtime"):
        raise ParameterError(
            f"argument 'model' must be a FullModel, a ReducedModel or a PWAModel, got {type(model).__name__}"
        )
    if omega is None:
        raise ParameterError("argument 'omega' is required for a model that is not a PWAModel")
    return model.runtime(float(omega))


def period_map(model, omega: float | None, z0, n_periods: int = 1, *, jacobian: bool = True,
               record: int = 0, stepping: ExactStepping | None = None) -> PeriodMapResult:
    """The exact k-period map of ``model`` at Ω from z₀ (see :class:`PeriodMap`)."""
    return PeriodMap.of(as_runtime(model, omega), stepping).run(z0, n_periods, jacobian=jacobian, record=record)


def floquet_multipliers(Phi) -> np.ndarray:
    """Eigenvalues of a monodromy matrix, sorted by decreasing modulus, shape (n,)."""
    mu = np.linalg.eigvals(np.asarray(Phi, dtype=float))
    return mu[np.argsort(-np.abs(mu), kind="stable")]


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

    @property
    def period(self) -> float:
        """Duration k·2π/Ω."""
        return self.n_periods * 2 * np.pi / self.omega

    @property
    def spectral_radius(self) -> float:
        return float(np.max(np.abs(self.multipliers)))


def _least_period(zb: np.ndarray, k: int, tol: float = 1e-7) -> int:
    z0 = zb[0]
    scale = max(1.0, float(np.max(np.abs(z0))))
    for p in range(1, k + 1):
        if k % p == 0 and np.max(np.abs(zb[p] - z0)) <= tol * scale:
            return p
    return k


def orbit_at(pm: PeriodMap, z0, k: int, *, residual: float = np.nan, n_iter: int = 0) -> PeriodicOrbit:
    """Evaluate monodromy, multipliers, extrema and signature of the orbit through z₀ (k periods)."""
    res = pm.run(z0, k, jacobian=True, record=k)
    mu = floquet_multipliers(res.Phi)
    rt = pm.rt
    if not np.isfinite(residual):
        residual = float(np.max(np.abs(res.z_end - np.asarray(z0, float))))
    return PeriodicOrbit(
        omega=rt.omega,
        n_periods=k,
        z0=np.array(z0, dtype=float),
        monodromy=res.Phi,
        multipliers=mu,
        stable=bool(np.max(np.abs(mu)) < 1.0),
        residual=residual,
        n_iter=n_iter,
        maxima=res.maxima,
        minima=res.minima,
        least_period=_least_period(res.z_periods, k),
        crossings=res.crossings,
        z_periods=res.z_periods,
        state_names=rt.state_names,
        output_names=rt.output_names,
    )


def newton_fixed_point(pm: PeriodMap, z, k: int, tol: float, max_iter: int) -> tuple[np.ndarray, float, int, bool]:
    """Newton on P(z) − z = 0 with the exact Jacobian, with a backtracking safeguard.

    Returns (z, residual, iterations, converged).
    """
    z = np.array(z, dtype=float)
    n = z.size
    I = np.eye(n)
    res = pm.run(z, k, jacobian=True)
    F = res.z_end - z
    fn = float(np.max(np.abs(F)))
    for it in range(1, max_iter + 1):
        if fn <= tol * max(1.0, float(np.max(np.abs(z)))):
            return z, fn, it - 1, True
        try:
            dz = np.linalg.solve(res.Phi - I, -F)
        except np.linalg.LinAlgError:
            dz = np.linalg.lstsq(res.Phi - I, -F, rcond=None)[0]
        lam = 1.0
        for _ in range(12):
            zt = z + lam * dz
            rt_ = pm.run(zt, k, jacobian=True)
            Ft = rt_.z_end - zt
            ft = float(np.max(np.abs(Ft)))
            if np.isfinite(ft) and (ft < fn or lam < 1e-3 or ft <= tol * max(1.0, float(np.max(np.abs(zt))))):
                break
            lam *= 0.5
        z, res, F, fn = zt, rt_, Ft, ft
    return z, fn, max_iter, fn <= tol * max(1.0, float(np.max(np.abs(z))))


def shoot(
    model,
    omega: float | None = None,
    z0=None,
    *,
    n_periods: int = 1,
    options: ShootingOptions | None = None,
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

    Returns
    -------
    PeriodicOrbit

    Raises
    ------
    ConvergenceError
        If the residual does not fall below ``options.tol`` (relative to max(1, ‖z₀‖_∞)).
    """
    options = options or ShootingOptions()
    k = int(n_periods)
    if k < 1:
        raise ParameterError(f"shoot: 'n_periods' must be an integer ≥ 1, got {n_periods!r}")
    rt = as_runtime(model, omega)
    pm = PeriodMap.of(rt, options.stepping)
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
    return orbit_at(pm, z, k, residual=fn, n_iter=it)
