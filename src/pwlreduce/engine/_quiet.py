"""Quiet surfaces: switching surfaces whose crossing changes only what the engine does not compute.

A reduced model's regions differ in the lift and in the slow field.  Where two regions that
differ only in the side of surface j have equal M_r and N_r (and so, to round-off, every modal
array the kernel derives from them), crossing j changes the lifted outputs and the region's
label, not the state: the flow on both sides is the same closed form.  The stiffness model's
min/max ROMs have such a surface (the piece difference of y1, which the slow field does not read:
2 of their 6 crossings a period), so have lattice ROMs where a factor only picks a lift.

While a run logs no event and watches no output (a sweep's transient periods, the Newton maps of a
continuation without ∂F/∂Ω), such a surface need not be an event.  The kernel then runs with
``act_q`` in place of the model's ``watched`` (``act``): the quiet surfaces are unwatched
everywhere, and each region watches every surface that any region of its class watches (the
regions whose patterns differ from its own in quiet sides only), so that a region label made stale
by an unwatched quiet crossing still watches every surface that can change the state's true
region.  The kernel already takes the sides of the unwatched surfaces again wherever it leaves a
region and where it stops (``_kernels._refresh_sides``), so the label is right again at the next
event and at the end of the run.  The state is the same closed form evaluated over fewer segments:
equal to round-off, not bit for bit.
"""

from __future__ import annotations

import weakref

import numpy as np

from . import _kernels as K

#: up to this many surfaces the patterns are enumerated (2**m of them)
MAX_QUIET_SURFACES = 14
_ACT = K.REGION_FIELDS.index("act")


def quiet_watched(rt, data) -> np.ndarray | None:
    """The watches of a run that logs and watches nothing, or None where they are the model's own.

    Parameters
    ----------
    rt : PWAModel
    data : RegionData
        Its kernel data (:func:`._regions.region_data`); a keyed model's regions met so far all
        prepared.

    Returns
    -------
    ndarray of bool, shape (rows of ``data.act``, n_surfaces), or None
        ``act_q``: no quiet surface watched, and each region watching every surface that a region
        of its class can watch; None when no surface is known to be quiet.

    Notes
    -----
    Where the selector is not keyed and has at most :data:`MAX_QUIET_SURFACES` surfaces, the sign
    patterns are enumerated: surface j is quiet where every pair of patterns that differ in j alone
    has modal regions with equal M and N, and a class (the patterns that differ in quiet
    sides only) watches the union of its regions' watches.  Otherwise the model's own
    ``lift_only`` is taken (its builder's statement); a region then watches, beside its own
    surfaces, every surface read by a factor of the selector that reads a quiet one (the factors
    whose values a stale quiet side can change).
    """
    m = rt.n_surfaces
    if m == 0:
        return None
    if data.grown is None and not rt.selector.keyed and m <= MAX_QUIET_SURFACES:
        return _enumerated(rt, data)
    declared = rt.lift_only
    if declared is None or not np.count_nonzero(declared):
        return None
    quiet = np.asarray(declared, dtype=bool)
    extra = np.zeros(m, dtype=bool)
    for bits in rt.selector.bits:
        bits = np.asarray(bits, dtype=np.int64)
        if np.count_nonzero(quiet[bits]):
            extra[bits] = True
    act_q = np.asarray(data.act, dtype=bool) | extra
    act_q[:, quiet] = False
    return act_q


class _Candidates:
    """What the enumeration of a structure's sign patterns gives once for every Ω: per surface
    whose flip never changes M (equal entries), the pairs of regions (a, b) on its two sides; and the
    watches of each set of quiet surfaces met so far."""

    def __init__(self, rt):
        m = rt.n_surfaces
        pats = np.arange(1 << m, dtype=np.int64)
        self.reg = reg = np.asarray(rt.region_of_pattern(pats), dtype=np.int64)
        M = np.ascontiguousarray(rt.M)
        _, m_class = np.unique(M.reshape(M.shape[0], -1), axis=0, return_inverse=True)
        m_class = m_class.reshape(-1)
        self.pairs: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        for j in range(m):
            if rt.jumps[j]:
                continue
            other = reg[pats ^ (1 << j)]
            if np.array_equal(m_class[reg], m_class[other]):
                ab = np.unique(np.stack([reg, other], axis=1), axis=0)
                ab = ab[ab[:, 0] != ab[:, 1]]
                self.pairs[j] = (ab[:, 0], ab[:, 1])
        self.watches: dict[tuple[int, ...], np.ndarray] = {}

    def act_q(self, quiet: tuple[int, ...], act: np.ndarray) -> np.ndarray:
        """``act_q`` for the quiet surfaces ``quiet``: each class (the patterns that differ in
        quiet sides only) watching the union of its regions' watches, the quiet surfaces none."""
        got = self.watches.get(quiet)
        if got is None:
            reg = self.reg
            pats = np.arange(reg.size, dtype=np.int64)
            qmask = int(sum(1 << j for j in quiet))
            canon = pats & ~qmask
            union = np.zeros((reg.size, act.shape[1]), dtype=bool)  # per class (its canonical pattern)
            np.logical_or.at(union, canon, act[reg])
            got = np.zeros(act.shape, dtype=bool)
            np.logical_or.at(got, reg, union[canon])
            got[:, list(quiet)] = False
            self.watches[quiet] = got
        return got


#: _Candidates per runtime structure (weak: a structure freed frees its entry)
_CANDIDATES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _enumerated(rt, data) -> np.ndarray | None:
    """:func:`quiet_watched` by the enumeration of the sign patterns (every region prepared):
    the surfaces whose flip keeps M (the structure's, found once) and, at this Ω, N and the
    regions' modal form."""
    cand = _CANDIDATES.get(rt.structure)
    if cand is None:
        cand = _CANDIDATES[rt.structure] = _Candidates(rt)
    if not cand.pairs:
        return None
    modal = data.mode == K.MODE_MODAL  # (a pending region is not modal: no quiet surface yet)
    N = np.ascontiguousarray(rt.N)
    quiet = tuple(
        j for j, (a, b) in cand.pairs.items() if modal[a].all() and modal[b].all() and np.array_equal(N[a], N[b])
    )
    if not quiet:
        return None
    return cand.act_q(quiet, np.asarray(data.act, dtype=bool))


def with_watches(region: tuple, act_q: np.ndarray) -> tuple:
    """The kernel's ``region`` tuple (:data:`._kernels.REGION_FIELDS`) with ``act_q`` as its ``act``."""
    return region[:_ACT] + (act_q,) + region[_ACT + 1 :]
