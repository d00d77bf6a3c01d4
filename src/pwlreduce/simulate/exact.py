"""The exact event-driven simulator and the flow map with its exact Jacobian.

Inside each region the flow is applied in closed form (:mod:`._regions`, :mod:`._kernels`), so
the result depends neither on ε being small nor on a step being short; every switching function
is an exponential polynomial whose roots are excluded with certified Taylor bounds and located
by safeguarded Newton to ~4 ulp in time.  See :mod:`._kernels` for the algorithm.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from ..errors import ConvergenceError, ParameterError, TooManyEventsError
from ..runtime import PWAModel
from . import _kernels as K
from ._common import (
    check_max_events,
    check_t_span,
    check_z0,
    initial_sides,
    make_events,
    sliding_message,
)
from ._regions import RegionData, region_data
from .result import STATUS_MESSAGES, Event, FlowResult
from .strategies import Exact

__all__ = ["flow", "saltation_matrix", "run_exact", "ExactRun"]

_DEFAULT = Exact()


@dataclass
class ExactRun:
    """Raw result of :func:`run_exact`."""

    t_end: float
    z_end: np.ndarray
    status: int
    message: str
    events: list[Event]
    Phi: np.ndarray | None
    seg_t: np.ndarray
    seg_r: np.ndarray
    seg_z: np.ndarray
    data: RegionData
    #: kernel counters: look-ahead tests, rejected look-aheads, Newton refinements, Newton iterations
    stats: np.ndarray


def _call(data: RegionData, t, t1, z, sigma, graze, H, strategy, max_events, n_before, want_jac, Phi, record, cap, stats):
    n = z.shape[0]
    ev_t = np.empty(cap)
    ev_z = np.empty((cap, n))
    ev_s = np.empty(cap, np.int64)
    ev_k = np.empty(cap, np.int64)
    ev_rb = np.empty(cap, np.int64)
    ev_ra = np.empty(cap, np.int64)
    ns = cap + 1 if record else 1
    seg_t = np.empty(ns)
    seg_r = np.empty(ns, np.int64)
    seg_z = np.empty((ns, n))
    d = data
    out = K.propagate(
        t, t1, z, sigma, graze, H,
        d.mode, d.lam, d.V, d.Vinv, d.P, d.C, d.Gs, d.Pn,
        d.LAD, d.hf, d.SGp, d.SGn, d.mu, d.AUG,
        d.M, d.N, d.S_z, d.S_phi, d.Szn, d.Sphin, d.Stn, d.ros, d.jumps, d.omega, d.nh,
        strategy.event_rtol, strategy.noise_rtol, d.tscale, max_events, n_before,
        want_jac, Phi, record,
        ev_t, ev_z, ev_s, ev_k, ev_rb, ev_ra,
        seg_t, seg_r, seg_z, stats,
    )
    status, n_ev, n_seg, t_out, H_out = out
    return (
        int(status), float(t_out), float(H_out),
        (ev_t[:n_ev], ev_z[:n_ev], ev_s[:n_ev], ev_k[:n_ev], ev_rb[:n_ev], ev_ra[:n_ev]),
        (seg_t[:n_seg], seg_r[:n_seg], seg_z[:n_seg]),
    )


def run_exact(
    rt: PWAModel,
    t0: float,
    t1: float,
    z0: np.ndarray,
    strategy: Exact = _DEFAULT,
    max_events: int = 100_000,
    want_jac: bool = False,
    record: bool = True,
    who: str = "simulate",
) -> ExactRun:
    """Propagate from (t0, z0) to t1 (arguments already validated)."""
    data = region_data(rt, strategy.cond_max, strategy.sep_min, strategy.fallback)
    n, m = rt.n_states, rt.n_surfaces
    z = np.array(z0, dtype=float)
    Phi = np.eye(n)
    sigma, slide = initial_sides(rt, t0, z, strategy.noise_rtol)
    if slide is not None:
        pat = int(sum(1 << j for j in range(m) if sigma[j] > 0))
        r = int(rt.region_of_signs[pat])
        ev = Event(t0, z.copy(), slide, rt.surface_names[slide], "sliding-start", r, -1)
        return ExactRun(
            t0, z, 1, sliding_message(t0, rt, slide), [ev], Phi if want_jac else None,
            np.array([t0]), np.array([r]), z[None].copy(), data, np.zeros(4, np.int64),
        )
    graze = np.zeros(m, np.bool_)
    cap = 64 if not record else 512
    events: list[Event] = []
    segs = []
    t, H = float(t0), float(data.tscale)
    n_total = 0
    stats = np.zeros(4, np.int64)
    while True:
        status, t, H, evb, segb = _call(
            data, t, float(t1), z, sigma, graze, H, strategy, max_events, n_total, want_jac, Phi, record,
            min(cap, max_events + 1), stats,
        )
        n_total += len(evb[0])
        events.extend(make_events(rt, *evb))
        if record:
            segs.append([a.copy() for a in segb])
        if status == K.STATUS_BUFFER:
            cap = min(4 * cap, 1 << 16)
            continue
        break
    if status == K.STATUS_TOO_MANY:
        last = events[-1] if events else None
        where = f" (the last on surface {last.surface_name!r} at t={last.t:.12g})" if last else ""
        raise TooManyEventsError(
            f"{who}: more than max_events={max_events} switching events before t={t:.12g}{where}: the trajectory "
            "chatters between regions or is Zeno; raise 'max_events', shorten 't_span', or check the model near "
            "that surface"
        )
    if status == K.STATUS_STALLED:
        raise ConvergenceError(
            f"{who}: event location stalled at t={t:.12g}: a switching function stays within round-off of zero "
            "without crossing; perturb the initial state or widen Exact(noise_rtol=…)"
        )
    if record:
        seg_t = np.concatenate([s[0] for s in segs])
        seg_r = np.concatenate([s[1] for s in segs])
        seg_z = np.concatenate([s[2] for s in segs])
    else:
        seg_t = seg_r = seg_z = np.empty(0)
    if status == K.STATUS_SLIDING:
        message = sliding_message(t, rt, events[-1].surface)
    else:
        message = STATUS_MESSAGES[0]
    return ExactRun(t, z, status, message, events, Phi if want_jac else None, seg_t, seg_r, seg_z, data, stats)


def dense_states(rt: PWAModel, run: ExactRun, t_eval: np.ndarray):
    """States and regions at the sample times up to ``run.t_end``."""
    d = run.data
    n = rt.n_states
    te = np.ascontiguousarray(t_eval, dtype=float)
    out_z = np.full((te.size, n), np.nan)
    out_r = np.empty(te.size, np.int64)
    K.dense_modal(
        te, run.seg_t, run.seg_r, run.seg_z, len(run.seg_t), run.t_end, d.mode, d.lam, d.V, d.Vinv, d.P,
        d.omega, d.nh, out_z, out_r,
    )
    keep = out_r != -(10**9)
    lad = np.flatnonzero(keep & (out_r < 0))
    if lad.size:
        # samples in fallback regions: expm of the augmented matrix from the segment start
        idx = np.searchsorted(run.seg_t, te[lad], side="right") - 1
        for q, i in zip(lad, idx):
            r = int(run.seg_r[i])
            Z0 = np.concatenate([run.seg_z[i], rt.phi(run.seg_t[i])])
            out_z[q] = (scipy.linalg.expm(rt.augmented(r) * (te[q] - run.seg_t[i])) @ Z0)[:n]
            out_r[q] = r
    return te[keep], out_z[keep], out_r[keep]


def flow(
    model_rt: PWAModel,
    z0,
    t0: float,
    t1: float,
    *,
    jacobian: bool = False,
    max_events: int = 100_000,
    method: Exact | None = None,
) -> FlowResult:
    """The flow map z0 ↦ z(t1) of a runtime model, with its exact Jacobian on request.

    No dense output: this is the fast path for shooting, monodromy and frequency sweeps.

    Parameters
    ----------
    model_rt : PWAModel
    z0 : array_like, shape (n,)
        State at ``t0`` (forcing phase: φ is evaluated at the absolute time).
    t0, t1 : float
        t1 > t0.
    jacobian : bool
        Also return Phi = ∂z1/∂z0 (n, n): the product of e^{M_r Δt} over the segments and the
        saltation matrices S = I + (f_after − f_before) ∇sᵀ / (∇s·f_before + ∂s/∂t) of the
        crossings (identity for a continuous field).
    max_events : int
        Raise :class:`~pwlreduce.errors.TooManyEventsError` beyond this many events.
    method : Exact, optional
        Options of the exact propagation.

    Returns
    -------
    FlowResult
    """
    if not isinstance(model_rt, PWAModel):
        raise ParameterError(
            f"flow: 'model_rt' must be a PWAModel (call model.runtime(omega) first), got {type(model_rt).__name__}"
        )
    t0, t1 = check_t_span((t0, t1), "flow")
    z = check_z0(z0, model_rt.n_states, model_rt.state_names, "flow")
    strategy = _DEFAULT if method is None else method
    if not isinstance(strategy, Exact):
        raise ParameterError(f"flow: 'method' must be an Exact(...) strategy, got {type(strategy).__name__}")
    run = run_exact(model_rt, t0, t1, z, strategy, check_max_events(max_events), bool(jacobian), False, "flow")
    return FlowResult(run.z_end, run.Phi, tuple(run.events), run.t_end, run.status, run.message)


def saltation_matrix(model_rt: PWAModel, surface: int, t: float, z, region_before: int, region_after: int) -> np.ndarray:
    """Saltation matrix of a crossing of ``surface`` at (t, z) from one region into another.

        S = I + (f_after − f_before) ∇sᵀ / (∇s·f_before + ∂s/∂t),

    with f the affine fields of the two regions at (t, z) and s the switching function.  It maps
    a perturbation just before the crossing to one just after; it is the identity when the field
    is continuous across the surface (f_after = f_before on it).  :func:`flow` applies the same
    formula at every crossing.

    Raises
    ------
    ParameterError
        If the field before the crossing is tangent to the surface (∇s·f_before + ∂s/∂t = 0).
    """
    rt = model_rt
    j = int(surface)
    z = np.asarray(z, dtype=float)
    fb = rt.field_in(int(region_before), t, z)
    fa = rt.field_in(int(region_after), t, z)
    ds = float(rt.S_z[j] @ fb + rt.S_phi[j] @ (rt.Lambda @ rt.phi(t)))
    if ds == 0.0:
        raise ParameterError(
            f"saltation_matrix: the field of region {region_before} is tangent to surface {j} at t={t!r} "
            "(a grazing point): the saltation matrix is not defined there"
        )
    return np.eye(rt.n_states) + np.outer(fa - fb, rt.S_z[j]) / ds
