"""The exact event-driven simulator and the flow map with its exact Jacobian.

Inside each region the flow is applied in closed form (:mod:`._regions`, :mod:`._kernels`), so
the result depends neither on ε being small nor on a step being short; every switching function
is an exponential polynomial whose roots are excluded with certified Taylor bounds and located
by safeguarded Newton to ~4 ulp in time.  See :mod:`._kernels` for the algorithm.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from ..errors import ConvergenceError, ParameterError, StateRangeError, TooManyEventsError
from ..runtime.form import PWAModel
from . import _kernels as K
from ._common import (
    check_max_events,
    check_t_span,
    check_z0,
    initial_sides,
    make_events,
    sliding_message,
    too_many_events_message,
)
from ._grow import sync_region_data
from ._quiet import quiet_watched, with_watches
from ._regions import (
    RegionData,
    WatchData,
    compiled,
    ladder_bound,
    no_watches,
    prepare_region,
    region_data,
    sync_watches,
    watch_data,
)
from .result import STATUS_MESSAGES, Event, FlowResult
from .strategies import Exact

__all__ = ["flow", "saltation_matrix", "run_exact", "ExactRun", "Propagation"]

_DEFAULT = Exact()
_NO_MARKS = np.zeros(0)
_EYES: dict = {}
_SEG1: dict = {}
_NO_SEGMENTS: dict = {}
_TEMPLATES: dict = {}
#: the kernel's counters at the start of a run (``_kernels.CTR_*``): no events, the first mark, the
#: watches off, no pending region, no crossing to complete
_CTR0 = np.full(K.CTR_LONG, -1, np.int64)
_CTR0[[K.CTR_EVENTS, K.CTR_NEXT_MARK, K.CTR_WATCHING]] = 0
#: where the region tuple of the kernel's arguments has the ladder propagators (see Propagation.run)
_LAD = K.REGION_FIELDS.index("LAD")
_OP = K.WATCH_FIELDS.index("OP")


def _seg1(n: int) -> tuple:
    """Scratch segment buffers of one entry (a run that records no segments)."""
    got = _SEG1.get(n)
    if got is None:
        got = _SEG1[n] = (np.empty(1), np.empty(1, np.int64), np.empty((1, n)))
    return got


def _no_segments(n: int) -> tuple:
    """The (shared, empty) segments of a run that records none."""
    got = _NO_SEGMENTS.get(n)
    if got is None:
        got = _NO_SEGMENTS[n] = (np.empty(0), np.empty(0, np.int64), np.empty((0, n)))
    return got


def _identity(n: int) -> np.ndarray:
    """A new identity matrix of size n (a copy of a cached one: cheaper than np.eye)."""
    got = _EYES.get(n)
    if got is None:
        got = _EYES[n] = np.eye(n)
    return got.copy()


@dataclass
class ExactRun:
    """Raw result of :func:`run_exact` (the engine's driver).

    Attributes
    ----------
    t_end : float
    z_end : ndarray, shape (n,)
    status : int
        A ``_kernels.STATUS_*`` code (0 done, 1 sliding onset).
    message : str
    raw_events : tuple of ndarray
        The logged events as arrays (t, z, surface, kind, side entered, region before, region after).
    Phi : ndarray, shape (n, n) or None
    seg_t, seg_r, seg_z : ndarray
        Recorded segments (start time, region, state) for dense output.
    data : RegionData
    stats : ndarray of int, shape (4,)
        Kernel counters (slots ``_kernels.STAT_*``): look-ahead tests, rejected look-aheads,
        Newton refinements, Newton iterations.
    mark_z : ndarray, shape (n_marks, n)
        The state at each mark (NaN for marks after ``t_end``).
    maxima, minima : ndarray, shape (n_out,)
        Extrema of the lifted outputs over t ≥ ``extrema_from`` (±inf without watches).
    counts : ndarray of int, shape (n_surfaces, 2)
        Logged crossings of each surface downwards (column 0) and upwards (column 1).
    n_events : int
        All events, logged or not.
    rt : PWAModel
    extrema_at : ndarray, shape (n_out, _kernels.EXT_COLS)
        Where each extremum was reached (columns ``_kernels.EXT_*``: its time, region, the kind
        of place and the runner-up value); see :func:`extrema_ext`.
    """

    t_end: float
    z_end: np.ndarray
    status: int
    message: str
    raw_events: tuple
    Phi: np.ndarray | None
    seg_t: np.ndarray
    seg_r: np.ndarray
    seg_z: np.ndarray
    data: RegionData
    stats: np.ndarray
    mark_z: np.ndarray
    maxima: np.ndarray
    minima: np.ndarray
    counts: np.ndarray
    n_events: int
    rt: PWAModel | None = None
    extrema_at: np.ndarray | None = None

    @property
    def events(self) -> list[Event]:
        """The logged events as :class:`~.result.Event` objects."""
        t, z, s, k, _, rb, ra = self.raw_events
        assert self.rt is not None  # every run built by run_exact or the Filippov driver has it
        return make_events(self.rt, t, z, s, k, rb, ra)


def _empty_events(n: int) -> tuple:
    i = np.zeros(0, np.int64)
    return (np.zeros(0), np.zeros((0, n)), i, i, i, i, i)


def unbounded_message(who: str, t: float, rt: PWAModel, region: int, z=None) -> str:
    """Why a run stopped with ``STATUS_UNBOUNDED``: where, when and which eigenvalue grows (or
    that the state fell below the normal floating-point range)."""
    if z is not None and np.all(np.isfinite(z)) and 0 < np.max(np.abs(z)) < 1e-200:
        return (
            f"{who}: the state decayed below {K.Z_MIN:.0e} at t={t:.12g} (region {region}, "
            f"{rt.region_labels[region]}): an unforced model has come to rest; its switching events would "
            "no longer be resolved in floating point, so the run stops here; shorten the time span"
        )
    lam = np.linalg.eigvals(rt.M[region]) if rt.n_states else np.zeros(0)
    k = int(np.argmax(lam.real)) if lam.size else -1
    label = rt.region_labels[region]
    if k >= 0 and lam[k].real > 0:
        why = (
            f"region {region} ({label}) is unstable: its matrix has the eigenvalue {lam[k]:.6g} "
            f"(growth rate {lam[k].real:.4g} per unit time)"
        )
    else:
        why = (
            f"in region {region} ({label}), whose matrix is stable (largest real part of an eigenvalue "
            f"{lam[k].real:.4g}): the initial state or the forcing is too large"
        )
    return (
        f"{who}: the state grew without bound (|z| beyond {K.Z_MAX:.0e}, or not finite) at t={t:.12g}; "
        f"{why}; check the model's parameters (e.g. with `pwlreduce check`) or shorten the time span"
    )


def raise_for_status(status: int, who: str, t: float, max_events: int, rt: PWAModel, raw, sigma=None, z=None) -> None:
    if status == K.STATUS_UNBOUNDED:
        pat = 0 if sigma is None else int(sum(1 << j for j, sg in enumerate(sigma) if sg > 0))
        raise StateRangeError(unbounded_message(who, t, rt, int(rt.region_of_pattern(pat)), z))
    if status == K.STATUS_TOO_MANY:
        last = rt.surface_names[int(raw[2][-1])] if len(raw[0]) else None
        raise TooManyEventsError(too_many_events_message(who, max_events, t, rt.omega, raw[0], last))
    if status == K.STATUS_STALLED:
        raise ConvergenceError(
            f"{who}: event location stalled at t={t:.12g}: a switching function stays within round-off of zero "
            "without crossing; perturb the initial state or widen Exact(noise_rtol=…)"
        )


class Propagation:
    """One propagation through the compiled kernel, resumable: the state, the sides of the
    surfaces, the Jacobian, the marks and the extrema are carried between calls of :meth:`run`.

    This is the engine's one driver: :func:`run_exact` (simulate, flow), the Filippov layer's
    region and sliding phases and the period map all go through it.

    Parameters
    ----------
    rt : PWAModel
    strategy : Exact
    z0 : ndarray, shape (n,)
    t0 : float
    sigma : ndarray of int, shape (n_surfaces,)
        Side ±1 of each surface at the start.
    want_jac, record : bool
        Track ∂z/∂z0; record segments for dense output.
    marks : ndarray, shape (n_marks,), optional
        Sorted times at which to store the state.
    extrema_from : float
        Track the extrema of the lifted outputs from this time on (``inf``: none); it must be
        ≤ t0 or one of the marks.
    log_from : float
        Log the events from this time on.
    max_events : int
    ext_band, ext_sep : ndarray of shape (n_out,) and float, optional
        The kernel's inputs ``EXT_BAND`` and ``EXT_SEP`` (see :func:`extrema_ext`).
    """

    def __init__(
        self,
        rt,
        strategy,
        z0,
        t0,
        sigma,
        *,
        want_jac=False,
        record=False,
        marks=None,
        extrema_from=np.inf,
        log_from=-np.inf,
        max_events=100_000,
        Phi=None,
        ext_band=None,
        ext_sep=0.0,
    ):
        self.rt = rt
        self.strategy = strategy
        watched = math.isfinite(extrema_from)
        self._kernel = _kernel_data(rt, strategy, watched)  # [data, watches, (region, watch) tuples], shared
        self.data, self.watch = self._kernel[0], self._kernel[1]
        n = rt.n_states
        self.z = np.array(z0, dtype=float)
        self.t = float(t0)
        self.H = float(self.data.tscale)
        self.sigma = np.ascontiguousarray(sigma, dtype=np.int64)
        self.graze = np.zeros(rt.n_surfaces, np.bool_)
        self.want_jac = bool(want_jac)
        self.Phi = _identity(n) if Phi is None else Phi
        self.record = bool(record)
        if marks is None:  # (the kernel only reads the marks; empty arrays stay empty)
            self.marks, self.mark_z, first = _NO_MARKS, np.empty((0, n)), 0
        else:
            self.marks = np.ascontiguousarray(marks, dtype=float)
            self.mark_z = np.full((self.marks.size, n), np.nan)
            first = int(np.searchsorted(self.marks, self.t, side="left")) if self.marks.size else 0
        q = self.watch.WC.shape[1]
        self.maxima = np.full(q, -np.inf)
        self.minima = np.full(q, np.inf)
        self.counts = np.zeros((rt.n_surfaces, 2), np.int64)
        self.ext = extrema_ext(q, ext_band, ext_sep)
        self.ctr = _CTR0.copy()
        self.ctr[K.CTR_NEXT_MARK] = first
        self.extrema_from = float(extrema_from)
        self.log_from = float(log_from)
        self.max_events = int(max_events)
        self.stats = np.zeros(K.N_STATS, np.int64)

    def run(self, t1: float, cap: int = 512, max_events: int | None = None):
        """Propagate to ``t1`` or to the first sliding onset / terminal status.

        Returns ``(status, raw_events, segments)``: the logged events of this call as arrays,
        and the recorded segments (empty arrays without ``record``).
        """
        d, w, st = self.data, self.watch, self.strategy
        if d.grown is not None:  # a keyed model: regions met elsewhere since, or its data's arrays
            sync_region_data(self.rt, d, w)  # replaced by a run with another set of watches (the
            # tuples packed again by _current_args at a new revision)
        if d.family is None and not w.ready.all():  # (all-modal data has every watch row from the start)
            sync_watches(self.rt, d, w)
        _current_args(self._kernel)
        n = self.z.shape[0]
        limit = self.max_events if max_events is None else int(max_events)
        # the kernel's settings and what it tracks (the tuples of _kernels.propagate), for every call
        settings = (
            st.event_rtol, st.noise_rtol, d.tscale, limit, self.want_jac, self.record, self.log_from, self.extrema_from,
        )  # fmt: skip
        track = (self.marks, self.mark_z, self.maxima, self.minima, self.counts, self.stats, self.ext)
        t_stop = float(t1)
        evs, segs = [], []
        while True:
            ev = _event_buffers(cap, n)
            # (without recording, the kernel's one-entry segment buffers are scratch, never read)
            seg = (np.empty(cap + 1), np.empty(cap + 1, np.int64), np.empty((cap + 1, n))) if self.record else _seg1(n)
            region, watch = self._kernel[2]
            state = (self.t, self.H, self.z, self.sigma, self.graze, self.Phi, self.ctr)
            status, n_ev, n_seg, t, H = K.propagate(t_stop, state, region, watch, settings, track, ev, seg)
            self.t, self.H = float(t), float(H)
            evs.append(_logged(ev, n_ev))
            if self.record:
                segs.append((seg[0][:n_seg], seg[1][:n_seg], seg[2][:n_seg]))
            if status == K.STATUS_BUFFER:
                cap = min(4 * cap, 1 << 16)
                continue
            if status == K.STATUS_REGION:
                # entering a region of a lazily prepared model for the first time
                r = int(self.ctr[K.CTR_REGION])
                repack = False
                if r <= -2:  # a keyed selector's combination not met yet: its region built now, from
                    r = int(self.rt.region_of_sides(self.sigma > 0))  # the sides the kernel looked up
                    repack = sync_region_data(self.rt, d, w)
                prepare_region(self.rt, d, r)
                sync_watches(self.rt, d, w)
                if repack:  # (new rows)
                    self._kernel[2] = _kernel_args(d, w)
                _current_args(self._kernel)  # (the first ladder region: new ladder arrays)
                continue
            break
        raw = evs[0] if len(evs) == 1 else tuple(np.concatenate(parts) for parts in zip(*evs))
        if self.record and segs:
            segments = tuple(np.concatenate(parts) for parts in zip(*segs))
        else:
            segments = _no_segments(n)
        return int(status), raw, segments

    @property
    def n_events(self) -> int:
        return int(self.ctr[K.CTR_EVENTS])

    def result(self, status: int, message: str, raw: tuple, segments: tuple, n_events: int) -> ExactRun:
        """The run so far as an :class:`ExactRun`: its end (t, z), the Jacobian if tracked, the
        marks, extrema and counters, with ``status``, ``message``, the logged events ``raw`` and the
        ``segments`` (seg_t, seg_r, seg_z) given."""
        seg_t, seg_r, seg_z = segments
        return ExactRun(
            self.t, self.z, status, message, raw, self.Phi if self.want_jac else None, seg_t, seg_r, seg_z,
            self.data, self.stats, self.mark_z, self.maxima, self.minima, self.counts, n_events, self.rt, self.ext,
        )  # fmt: skip


def extrema_ext(q: int, band=None, sep: float = 0.0) -> np.ndarray:
    """The kernel's ``ext`` array (q, ``EXT_COLS``) for q outputs at the start of a run: no places
    yet (NaN times, region and kind −1), runner-ups ∓inf, the band ``band`` (q,) (default 0: the
    round-off band alone) and ``sep``.

    With a band b_q, every local extremum of output q within b_q of its final maximum (minimum)
    is resolved and folded in, so that ``EXT_2ND_MAX`` ≥ max − b_q exactly when some other place,
    more than ``sep`` away in time from the maximum's, reaches within b_q of it (a local extremum,
    or a segment's end or a mark: both are folded in).
    """
    ext = np.empty((q, K.EXT_COLS))
    ext[:, [K.EXT_T_MAX, K.EXT_T_MIN]] = np.nan
    ext[:, [K.EXT_R_MAX, K.EXT_K_MAX, K.EXT_R_MIN, K.EXT_K_MIN]] = -1.0
    ext[:, K.EXT_2ND_MAX] = -np.inf
    ext[:, K.EXT_2ND_MIN] = np.inf
    ext[:, K.EXT_BAND] = 0.0 if band is None else np.asarray(band, dtype=float)
    ext[:, K.EXT_SEP] = float(sep)
    return ext


def _event_buffers(cap: int, n: int) -> tuple:
    """The kernel's event buffers for ``cap`` events of an n-state model: times (cap,), states
    (cap, n), surfaces, kinds, sides, regions before and after (cap,) each."""
    return (np.empty(cap), np.empty((cap, n)), *(np.empty(cap, np.int64) for _ in range(5)))


def _logged(ev: tuple, n_ev: int) -> tuple:
    """The first ``n_ev`` entries of each event buffer (the events a kernel call wrote)."""
    return (ev[0][:n_ev], ev[1][:n_ev], ev[2][:n_ev], ev[3][:n_ev], ev[4][:n_ev], ev[5][:n_ev], ev[6][:n_ev])


def _kernel_args(d: RegionData, w: WatchData) -> tuple:
    """The kernel's ``region`` and ``watch`` tuples (:func:`._kernels.propagate`), built once per
    data (again only where a lazily prepared model replaces arrays)."""
    return d.arrays, w.arrays


def _current_args(kd: list) -> tuple:
    """``kd``'s kernel tuples (:func:`_kernel_data`), packed again where its data or watches
    replaced the arrays they hold: a lazily prepared model's first ladder region makes new ladder
    arrays (``_regions._make_ladder``, and ``sync_watches`` for the watches), and the region data
    is shared by the runs with and without watches, whose tuples would otherwise keep the old ones."""
    d, w, args = kd[0], kd[1], kd[2]
    if args[0][_LAD] is not d.LAD or args[1][_OP] is not w.OP or kd[4] != d.revision:
        args = kd[2] = _kernel_args(d, w)
        kd[4] = d.revision
    return args


def _kernel_data(rt: PWAModel, strategy: Exact, watched: bool) -> list:
    """[region data, watches (or none), the kernel's ``region`` and ``watch`` tuples made of them
    (:func:`_kernel_args`), the watches of a quiet run (:func:`_quiet_region`; None until asked)];
    cached per model and strategy (a list: a lazily prepared model may replace its tuples)."""

    def build():
        d = region_data(rt, strategy.cond_max, strategy.sep_min, strategy.fallback)
        if watched:
            w = watch_data(rt, d)
        else:  # (the family's empty watches, without looking the family up again)
            nw = None if d.family is None else d.family.no_watch
            w = nw if nw is not None else no_watches(rt, d.mode.shape[0])
        return [d, w, _kernel_args(d, w), None, d.revision]

    key = ("kernel-data", strategy.cond_max, strategy.sep_min, strategy.fallback, watched)
    return compiled(rt, key, build)


def _pending(d: RegionData, w: WatchData) -> bool:
    """Whether a region met is still pending or a prepared one lacks its watch rows; pending
    ladder-bound regions (:func:`._regions.ladder_bound`) do not count: they are prepared when a
    run enters them (the kernel stops there, and :func:`_run_once` prepares it and goes on)."""
    n = d.n_met
    if not d.lazy:
        return not w.ready[:n].all()
    pending = d.mode[:n] == K.MODE_PENDING
    return bool(np.any(pending & ~ladder_bound(d)[:n]) or not np.all(w.ready[:n] | pending))


def _quiet_region(rt, kd: list):
    """The kernel's ``region`` tuple without the quiet surfaces' watches (:mod:`._quiet`), or None;
    their ``act_q`` kept in ``kd[3]`` with what it was made from (the watches, the regions met,
    the regions pending)."""
    d = kd[0]
    got = kd[3]
    if got is not None and got[1] == "final":  # (all regions prepared, none to come: as it is)
        return None if got[2] is None else with_watches(kd[2][0], got[2])
    if d.grown is None and not d.lazy:
        stamp: object = "final"
    else:
        stamp = (None if d.grown is None else tuple(d.grown), int(np.count_nonzero(d.mode == K.MODE_PENDING)))
    if got is None or got[0] is not d.act or got[1] != stamp:
        act_q = quiet_watched(rt, d)
        got = kd[3] = (d.act, stamp, None if act_q is None else np.ascontiguousarray(act_q))
    return None if got[2] is None else with_watches(kd[2][0], got[2])


def _run_once(
    rt, t0, t1, z, sigma, strategy, max_events, want_jac, marks, extrema_from, log_from, who, ext_band, ext_sep
):
    """:func:`run_exact` without segments as one kernel call on fresh buffers (the common case of
    flows and period maps: it saves :class:`Propagation`'s set-up), or two where quiet crossings
    are skipped up to the first output watch (:mod:`._quiet`).  A pending region the kernel enters
    (a ladder-bound one: :func:`_pending`) is prepared and the call goes on from there; None when
    the kernel stops otherwise to continue (full event buffers, a keyed combination without a
    region yet): then the caller runs it from the start."""
    n = z.shape[0]
    kd = _kernel_data(rt, strategy, math.isfinite(extrema_from))
    d, w = kd[0], kd[1]
    if d.grown is not None:  # a keyed model: regions met elsewhere since, or its data's arrays replaced
        sync_region_data(rt, d, w)  # by a run with another set of watches (the tuples packed again
        # by _current_args at a new revision)
    if d.family is None and _pending(d, w):
        return None  # (regions to prepare or watch rows to fill on the way: Propagation.run does it)
    _current_args(kd)
    q = w.WC.shape[1]
    m = rt.n_surfaces
    tpl = _TEMPLATES.get((n, q, m))
    if tpl is None:  # (copies of small templates: cheaper than np.full and np.array)
        tpl = _TEMPLATES[(n, q, m)] = (
            np.full(q, -np.inf),
            np.full(q, np.inf),
            _CTR0.copy(),  # (with the slots of a crossing into a region the next call completes)
            np.zeros((m, 2), np.int64),
            np.zeros(m, np.bool_),
            extrema_ext(q, None, 0.0),
        )
    ctr = tpl[2].copy()
    if marks is None:
        mk, mark_z = _NO_MARKS, np.empty((0, n))
    else:
        mk = np.ascontiguousarray(marks, dtype=float)
        mark_z = np.full((mk.size, n), np.nan)
        ctr[K.CTR_NEXT_MARK] = int(np.searchsorted(mk, t0, side="left")) if mk.size else 0
    omax, omin = tpl[0].copy(), tpl[1].copy()
    counts = tpl[3].copy()
    stats = np.zeros(K.N_STATS, np.int64)
    Phi = _identity(n)
    zz = z.copy()  # (z stays the start for a restart)
    sg = sigma.copy()
    cap = 512
    ev = _event_buffers(cap, n)
    # the tuples of _kernels.propagate, of the types Propagation.run gives them (one signature)
    state = (float(t0), float(d.tscale), zz, sg, tpl[4].copy(), Phi, ctr)
    settings = (
        strategy.event_rtol, strategy.noise_rtol, d.tscale, int(max_events),
        bool(want_jac), False, float(log_from), float(extrema_from),
    )  # fmt: skip
    ext = tpl[5].copy() if ext_band is None else extrema_ext(q, ext_band, ext_sep)
    track = (mk, mark_z, omax, omin, counts, stats, ext)
    # a run that logs nothing runs up to the first output watch (or to its end) without stopping at
    # the quiet surfaces' crossings; the kernel leaves the sides right where it stops
    t_quiet = min(float(t1), float(extrema_from))
    phases = [(float(t1), False)]
    if strategy.skip_quiet and log_from == math.inf and t_quiet > t0 and _quiet_region(rt, kd) is not None:
        phases = [(t_quiet, True)] + ([(float(t1), False)] if t_quiet < t1 else [])
    settings_q = settings[:-1] + (math.inf,)
    parts = []
    for t_end, is_quiet in phases:
        while True:
            region = _quiet_region(rt, kd) if is_quiet else None
            region = kd[2][0] if region is None else region
            status, n_ev, _, t, H = K.propagate(
                t_end, state, region, kd[2][1], settings_q if is_quiet else settings, track, ev, _seg1(n)
            )
            state = (float(t), float(H), zz, sg, state[4], Phi, ctr)
            if status != K.STATUS_REGION:
                break
            # a pending region entered (a ladder-bound one, see _pending): prepared, the run goes on
            r = int(ctr[K.CTR_REGION])
            if r < 0:
                return None  # (a keyed combination not met yet: Propagation.run builds it)
            prepare_region(rt, d, r)
            sync_watches(rt, d, w)
            kd[2] = _kernel_args(d, w)
            if n_ev:  # (the next call writes its events from the start of new buffers)
                parts.append(_logged(ev, n_ev))
                ev = _event_buffers(cap, n)
        if status != K.STATUS_DONE:
            break
    if status == K.STATUS_BUFFER:
        return None
    raw = _logged(ev, n_ev)
    if parts:
        raw = tuple(np.concatenate(p) for p in zip(*parts, raw))
    raise_for_status(int(status), who, float(t), max_events, rt, raw, sg, zz)
    message = sliding_message(float(t), rt, int(raw[2][-1])) if status == K.STATUS_SLIDING else STATUS_MESSAGES[0]
    seg_t, seg_r, seg_z = _no_segments(n)
    return ExactRun(
        float(t), zz, int(status), message, raw, Phi if want_jac else None, seg_t, seg_r, seg_z, d, stats,
        mark_z, omax, omin, counts, int(ctr[K.CTR_EVENTS]), rt, ext,
    )  # fmt: skip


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
    *,
    marks=None,
    extrema_from: float = np.inf,
    log_from: float = -np.inf,
    ext_band: np.ndarray | None = None,
    ext_sep: float = 0.0,
) -> ExactRun:
    """Propagate from (t0, z0) to t1 (arguments already validated); see :class:`Propagation`."""
    m = rt.n_surfaces
    z = np.array(z0, dtype=float)
    sigma, slide = initial_sides(rt, t0, z, strategy.noise_rtol)
    if slide is None and not record:
        got = _run_once(
            rt, t0, t1, z, sigma, strategy, max_events, want_jac, marks, extrema_from, log_from, who, ext_band, ext_sep
        )
        if got is not None:
            return got
    prop = Propagation(
        rt,
        strategy,
        z,
        t0,
        sigma,
        want_jac=want_jac,
        record=record,
        marks=marks,
        extrema_from=extrema_from,
        log_from=log_from,
        max_events=max_events,
        ext_band=ext_band,
        ext_sep=ext_sep,
    )
    if slide is not None:
        pat = int(sum(1 << j for j in range(m) if sigma[j] > 0))
        r = int(rt.region_of_pattern(pat))
        i = np.array([slide], np.int64)
        raw = (
            np.array([t0]),
            z[None].copy(),
            i,
            np.array([K.KIND_SLIDING]),
            np.array([sigma[slide]]),
            np.array([r]),
            np.array([-1]),
        )
        segments = (np.array([t0]), np.array([r]), z[None].copy())
        return prop.result(K.STATUS_SLIDING, sliding_message(t0, rt, slide), raw, segments, 1)
    status, raw, segments = prop.run(t1, 512)
    raise_for_status(status, who, prop.t, max_events, rt, raw, prop.sigma, prop.z)
    if status == K.STATUS_SLIDING:
        message = sliding_message(prop.t, rt, int(raw[2][-1]))
    else:
        message = STATUS_MESSAGES[0]
    return prop.result(status, message, raw, segments, prop.n_events)


def dense_states(rt: PWAModel, run: ExactRun, t_eval: np.ndarray):
    """States and regions at the sample times up to ``run.t_end``."""
    d = run.data
    n = rt.n_states
    te = np.ascontiguousarray(t_eval, dtype=float)
    out_z = np.full((te.size, n), np.nan)
    out_r = np.empty(te.size, np.int64)
    K.dense_modal(
        te,
        run.seg_t,
        run.seg_r,
        run.seg_z,
        len(run.seg_t),
        run.t_end,
        d.mode,
        d.lam,
        d.V,
        d.Vinv,
        d.P,
        d.omega,
        d.nh,
        out_z,
        out_r,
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


def saltation_matrix(
    model_rt: PWAModel, surface: int, t: float, z, region_before: int, region_after: int
) -> np.ndarray:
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
