"""The scipy backend: ``solve_ivp`` region by region, restarted at every crossing.

Within a segment the field of the current region is smooth (affine), so the integrator's error
control is not fooled by the kink; each switching function is a terminal event with a direction
(only a crossing away from the current side counts), located by solve_ivp on its dense output.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

from ..forcing import basis_at
from ..errors import TooManyEventsError
from ..runtime import PWAModel
from ._common import initial_sides, pattern_of, sliding_message
from .result import STATUS_MESSAGES, Event
from .strategies import Scipy

__all__ = ["run_scipy"]

_TINY = np.finfo(float).tiny


@dataclass
class ScipyRun:
    t_end: float
    z_end: np.ndarray
    status: int
    message: str
    events: list[Event]
    t: np.ndarray
    z: np.ndarray
    region: np.ndarray


def _phi_fn(omega: float, nh: int):
    """t ↦ φ(t) (:func:`pwlreduce.forcing.basis_at`)."""
    return lambda t: basis_at(t, omega, nh)


def run_scipy(
    rt: PWAModel,
    t0: float,
    t1: float,
    z0: np.ndarray,
    t_eval: np.ndarray,
    strategy: Scipy,
    max_events: int,
    noise_rtol: float = 2.0**-46,
) -> ScipyRun:
    """Simulate with solve_ivp (arguments already validated)."""
    phi = _phi_fn(rt.omega, rt.n_harmonics)
    dphi_mat = rt.Lambda
    nSz, nSphi = np.linalg.norm(rt.S_z, axis=1), np.linalg.norm(rt.S_phi, axis=1)
    m = rt.n_surfaces
    sigma, slide = initial_sides(rt, t0, z0, noise_rtol)
    r = int(rt.region_of_signs[pattern_of(sigma)])
    events: list[Event] = []
    if slide is not None:
        events.append(Event(t0, z0.copy(), slide, rt.surface_names[slide], "sliding-start", r, -1))
        keep = t_eval <= t0
        return ScipyRun(t0, z0.copy(), 1, sliding_message(t0, rt, slide), events, t_eval[keep],
                        np.tile(z0, (int(keep.sum()), 1)), np.full(int(keep.sum()), r))
    out_z = np.full((t_eval.size, rt.n_states), np.nan)
    out_r = np.full(t_eval.size, -1, dtype=np.int64)
    t, z = float(t0), np.array(z0, dtype=float)
    status, message = 0, STATUS_MESSAGES[0]
    kw = dict(method=strategy.method, rtol=strategy.rtol, atol=strategy.atol, max_step=strategy.max_step)
    def band_value(j, tt, zz, sg):
        # the same round-off band as the exact backend: |s| within it counts as the current side
        ph = phi(tt)
        band = max(noise_rtol * (nSz[j] * np.linalg.norm(zz) + nSphi[j] * np.linalg.norm(ph)), _TINY)
        return float(rt.S_z[j] @ zz + rt.S_phi[j] @ ph) + sg * band

    def cross(j, r, te, ze):
        """Process a crossing of surface j at te; returns a status (1: sliding onset) or None."""
        old = sigma[j]
        sigma[j] = -old
        ra = int(rt.region_of_signs[pattern_of(sigma)])
        ph = phi(te)
        grad_t = rt.S_phi[j] @ (dphi_mat @ ph)
        db = rt.S_z[j] @ (rt.M[r] @ ze + rt.N[r] @ ph) + grad_t
        da = rt.S_z[j] @ (rt.M[ra] @ ze + rt.N[ra] @ ph) + grad_t
        if rt.jumps[j] and db * da < 0:
            sigma[j] = old
            events.append(Event(te, ze, j, rt.surface_names[j], "sliding-start", r, -1))
            return 1
        events.append(Event(te, ze, j, rt.surface_names[j], "crossing", r, ra))
        if len(events) > max_events:
            raise TooManyEventsError(
                f"simulate (scipy backend): more than max_events={max_events} switching events before t={te:.12g}: "
                "the trajectory chatters or is Zeno; raise 'max_events' or shorten 't_span'"
            )
        return None

    while True:
        r = int(rt.region_of_signs[pattern_of(sigma)])
        # a surface already beyond its band at a restart (a simultaneous crossing): cross it now
        across = [j for j in range(m) if sigma[j] * band_value(j, t, z, float(sigma[j])) < 0]
        if across:
            if cross(across[0], r, t, z.copy()) == 1:
                status, message = 1, sliding_message(t, rt, across[0])
                break
            continue
        Mr, Nr = rt.M[r], rt.N[r]

        def rhs(tt, zz, Mr=Mr, Nr=Nr):
            return Mr @ zz + Nr @ phi(tt)

        evfuns = []
        for j in range(m):
            def ev(tt, zz, j=j, sg=float(sigma[j])):
                return band_value(j, tt, zz, sg)

            ev.terminal = True
            ev.direction = -float(sigma[j])
            evfuns.append(ev)
        extra = {"jac": (lambda tt, zz, Mr=Mr: Mr)} if (strategy.jacobian and strategy.implicit) else {}
        sol = solve_ivp(rhs, (t, t1), z, events=evfuns or None, dense_output=True, **kw, **extra)
        if not sol.success and sol.status != 1:
            raise RuntimeError(f"simulate (scipy backend): solve_ivp failed at t={sol.t[-1]:.12g}: {sol.message}")
        t_stop = float(sol.t[-1])
        sel = (t_eval >= t) & (t_eval <= t_stop) if t == t0 else (t_eval > t) & (t_eval <= t_stop)
        if np.any(sel):
            out_z[sel] = sol.sol(t_eval[sel]).T
            out_r[sel] = r
        if sol.status != 1:
            t, z = t_stop, sol.y[:, -1].copy()
            break
        # the earliest event among the surfaces
        j = min((jj for jj in range(m) if len(sol.t_events[jj])), key=lambda jj: sol.t_events[jj][0])
        t, z = float(sol.t_events[j][0]), np.array(sol.y_events[j][0])
        if cross(j, r, t, z) == 1:
            status, message = 1, sliding_message(t, rt, j)
            break
        if t >= t1:
            break
    keep = t_eval <= t
    return ScipyRun(t, z, status, message, events, t_eval[keep], out_z[keep], out_r[keep])
