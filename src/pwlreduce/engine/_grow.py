"""The engine data of a model whose regions are built on first entry (a keyed selector).

:class:`~pwlreduce.runtime.PWAModel.sync_regions` appends the rows of the regions a trajectory has
just met; :func:`sync_region_data` makes the engine's data (:class:`._regions.RegionData` and its
:class:`._regions.WatchData`) follow: the new regions' rows, pending until
:func:`._regions.prepare_region`, and the selector's program with the keys met since.
"""

from __future__ import annotations

import numpy as np

from ..runtime.form import PWAModel
from . import _kernels as K
from ._regions import RegionData, WatchData, keyed_eig

__all__ = ["sync_region_data"]

#: the RegionData and WatchData arrays with one row per region (grown for a keyed model)
_DATA_ROWS = ("mode", "lam", "V", "Vinv", "P", "C", "Gs", "Pn", "LAD", "hf", "SGp", "SGn", "mu", "AUG", "M", "N",
              "act", "cond", "sep")  # fmt: skip
_WATCH_ROWS = ("WC", "WG", "OC", "OG", "Wzn", "Wphin", "WSGp", "WSGn", "Wstn", "OP", "ready")
_FILL = {"mode": K.MODE_PENDING, "hf": 1.0, "cond": np.inf, "sep": np.inf}


#: rows above this many bytes (C, Gs, the ladder's) are copied only for the prepared regions: the
#: others are zero, and np.zeros leaves their pages untouched (a keyed model meets few of its regions at one Ω)
_SPARSE_ROW_BYTES = 4096


def _enlarge(obj, names, old: int, new: int, prepared: np.ndarray) -> None:
    """Replace the arrays of ``obj`` with ``old`` rows by ones of ``new`` rows (the old rows kept;
    arrays held for one region only, see _make_ladder, stay as they are)."""
    for name in names:
        a = getattr(obj, name)
        if a.shape[0] != old or old >= new:
            continue
        fill = _FILL.get(name, 0)
        b = np.full((new,) + a.shape[1:], fill, dtype=a.dtype) if fill else np.zeros((new,) + a.shape[1:], a.dtype)
        if a[:1].nbytes > _SPARSE_ROW_BYTES:
            b[prepared] = a[prepared]
        else:
            b[:old] = a
        setattr(obj, name, b)


def sync_region_data(rt: PWAModel, d: RegionData, w: WatchData) -> bool:
    """Bring the data of a keyed model (regions built on first entry) up to its regions and keys.

    New regions get their rows (M, N, watched surfaces, eigen-decomposition) and stay pending until
    :func:`prepare_region`; the arrays grow by doubling (rows beyond the model's regions are never
    entered: the selector's program maps no key to them).  Returns True when the kernel's
    arguments must be packed again, and then counts a new ``d.revision`` (the data is shared by
    the runs with and without watches: each packs its tuples again at a new revision).
    """
    changed = _sync(rt, d, w)
    if changed:
        d.revision += 1
    return changed


def _sync(rt: PWAModel, d: RegionData, w: WatchData) -> bool:
    """:func:`sync_region_data` but for the revision."""
    idx = rt.selector.regions
    if d.grown is None or idx is None:
        return False
    rt.sync_regions()
    cap = d.mode.shape[0]
    stale = w.ready.shape[0] < cap  # watches made before the data grew under another set of them
    if stale:
        old = w.ready.shape[0]
        _enlarge(w, _WATCH_ROWS, old, cap, np.flatnonzero(d.mode[:old] != K.MODE_PENDING))
    have, R = d.grown[0], rt.n_regions
    if have >= R and d.grown[1] == idx.version:
        return stale
    if R > cap:
        new = max(2 * cap, R, 8)
        prepared = np.flatnonzero(d.mode != K.MODE_PENDING)
        _enlarge(d, _DATA_ROWS, cap, new, prepared)
        _enlarge(w, _WATCH_ROWS, cap, new, prepared)
        d.reasons = d.reasons + [""] * (new - cap)
    if R > have:
        d.family = None  # (no longer the family's data: the new regions are its own, pending)
        rows = slice(have, R)
        for name, src in (("M", rt.M), ("N", rt.N)):  # read-only, as for every model (one kernel signature)
            a = np.array(getattr(d, name))
            a[rows] = src[rows]
            a.setflags(write=False)
            setattr(d, name, a)
        d.act[rows] = True if rt.watched is None else rt.watched[rows]
        lam, V, cond, Vinv = keyed_eig(rt, have, R)
        d.lam[rows], d.V[rows], d.cond[rows], d.Vinv[rows] = lam, V, cond, Vinv
        d.mode[rows] = K.MODE_PENDING
        w.ready[rows] = False
    d.ros = rt.selector.program()
    d.grown[:] = [R, idx.version]
    return True
