"""Per-region data of the exact simulator, computed once per model and cached.

For each region r of a :class:`~pwlreduce.runtime.PWAModel` this decides between the two
representations of :mod:`._kernels`:

* **modal** — eigen-decomposition M_r = V diag(λ) V⁻¹ and the periodic particular solution
  P_r φ(t) from the Sylvester equation M_r P − P ΩΛ = −N_r, solved harmonic by harmonic (only
  for the harmonics the forcing excites).  Used when cond(V) ≤ ``cond_max`` and every excited
  harmonic h is separated from the spectrum: the resonance ratio
  min_i |λ_i − i h Ω| / max(|λ_i|, hΩ) ≥ ``sep_min`` (see :func:`._kernels.modal_prepare`).
* **ladder** (fallback) — for a defective or nearly defective M_r (cond(V) large) or a forcing in
  resonance with a free mode, where the modal formula would lose the digits it should keep:
  dyadic propagators expm(G h_f 2^{-l}) of the augmented matrix G = PWAModel.augmented(r) with
  h_f = 1/‖G‖₂, and the bounds ‖S̃_j G^p‖₂, μ₂(G) of the certified exclusion.  Exact up to
  round-off as well, but it steps at most h_f at a time and locates events by dyadic bisection,
  so it is slower.

The arrays are stacked over regions so that one compiled kernel serves every model.  What does
not depend on Ω (the eigen-decompositions, the norms of S_z, the selector's program, the watch
rows made of L, M and V) is kept per :class:`~pwlreduce.runtime.RuntimeStructure` (``_family``),
so a model's runtime forms at every Ω share it.
"""

from __future__ import annotations

import hashlib
import operator
import weakref
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass
from typing import TypeVar

import numpy as np
import scipy.linalg

from ..errors import ParameterError
from ..runtime.form import PWAModel, RuntimeStructure
from ..system.forcing import derivative_matrix
from . import _kernels as K

#: number of dyadic levels of the ladder: h_f 2^{-52} is below the resolution of any time
N_LEVELS = 53

#: compiled data kept per runtime model (region data, watches, sliding models, …); least recently used dropped
MAX_ENTRIES_PER_MODEL = 32
#: models with more regions prepare each region when the engine first enters it (prepare_region)
LAZY_REGIONS = 256
#: stacks of eigen-decompositions kept, keyed by the region matrices (Ω-independent: shared by every Ω of a model)
MAX_EIG_ENTRIES = 64

_T = TypeVar("_T")
_STORE: weakref.WeakKeyDictionary[PWAModel, OrderedDict] = weakref.WeakKeyDictionary()
_EIG: OrderedDict = OrderedDict()
#: the engine's Ω-independent data of each runtime structure (see _family): as long as the structure lives
_FAMILIES: weakref.WeakKeyDictionary[RuntimeStructure, _Family] = weakref.WeakKeyDictionary()
#: per keyed selector's RegionIndex (shared by a model's runtime forms at every Ω) the regions some
#: runtime form has entered: a new Ω's form prepares them up front (see _region_data)
_KEYED_ENTERED: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
#: per keyed selector's RegionIndex: [((regions, version of its keys, states), the _Family of those
#: regions)], the latest first (a model and its sensitivities' augmented models share the index)
_KEYED_FAMILIES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
_KEYED_FAMILIES_KEPT = 4


def compiled(rt: PWAModel, key: tuple, build: Callable[[], _T]) -> _T:
    """The one cache of the engine: ``build()`` computed once per runtime model and ``key``.

    Entries live as long as their :class:`~pwlreduce.runtime.PWAModel` (weak keys) and at most
    :data:`MAX_ENTRIES_PER_MODEL` of them per model (least recently used dropped), so the cache is
    bounded by the models a program keeps.
    """
    per = _STORE.get(rt)
    if per is None:
        per = _STORE[rt] = OrderedDict()
    got = per.get(key)
    if got is None:
        got = build()
        per[key] = got
        if len(per) > MAX_ENTRIES_PER_MODEL:
            per.popitem(last=False)
    else:
        per.move_to_end(key)
    return got


def _eig_batch(M: np.ndarray):
    """(λ (R, n), V with unit columns (R, n, n), cond(V) (R,), V⁻¹) of stacked region matrices,
    complex even where a spectrum is real (one kernel signature)."""
    R, n = M.shape[0], M.shape[1]
    lam = np.zeros((R, n), complex)
    V = np.zeros((R, n, n), complex)
    V[:] = np.eye(n)
    cond = np.full(R, np.inf)
    Vi = V.copy()
    finite = np.all(np.isfinite(M.reshape(R, -1)), axis=1)
    if np.any(finite):
        lr, Vr = np.linalg.eig(M[finite])
        Vr = Vr.astype(complex) / np.linalg.norm(Vr, axis=1)[:, None, :]
        lam[finite], V[finite] = lr.astype(complex), Vr
        cond[finite] = np.linalg.cond(Vr)
        for k in np.flatnonzero(finite):
            try:
                Vi[k] = np.linalg.inv(V[k])
            except np.linalg.LinAlgError:
                Vi[k], cond[k] = np.eye(n), np.inf
    for a in (lam, V, cond, Vi):
        a.setflags(write=False)
    return lam, V, cond, Vi


#: per keyed selector's RegionIndex: (M rows, λ, V, cond, V⁻¹) of the regions decomposed so far
_KEYED_EIG: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def keyed_eig(rt: PWAModel, r0: int, r1: int):
    """:func:`_eig_batch` of regions r0..r1-1 of a keyed model, kept with its RegionIndex: the
    runtime forms at every Ω share the regions' M (their index is the model's), so each region is
    decomposed once (a row whose M differs from the one kept is decomposed again)."""
    idx = rt.selector.regions
    got = _KEYED_EIG.get(idx)
    k = 0 if got is None else min(got[0].shape[0], r1)
    if got is not None and not np.array_equal(got[0][:k], rt.M[:k]):
        got, k = None, 0
    if got is None or got[0].shape[0] < r1:
        new = _eig_batch(np.ascontiguousarray(rt.M[k:r1]))
        kept = (rt.M[k:r1],) + tuple(new)
        got = kept if got is None else tuple(np.concatenate([a[:k], b]) for a, b in zip(got, kept))
        _KEYED_EIG[idx] = got
    return tuple(a[r0:r1] for a in got[1:])


#: the kernel's ``region`` and ``watch`` tuples of a RegionData and a WatchData (in C: packed every run)
_REGION_TUPLE = operator.attrgetter(*K.REGION_FIELDS)
_WATCH_TUPLE = operator.attrgetter(*K.WATCH_FIELDS)


@dataclass(eq=False)
class RegionData:
    """Stacked per-region arrays consumed by :func:`._kernels.propagate` (its ``region`` tuple:
    :attr:`arrays`; see there).  Mutable: regions are prepared on first entry (their rows
    filled in place, the ladder's arrays made for every region when the first needs them) and a
    keyed model's rows grow (:mod:`._grow`)."""

    mode: np.ndarray  # (R,) int64
    lam: np.ndarray  # (R, n) complex
    V: np.ndarray  # (R, n, n) complex
    Vinv: np.ndarray  # (R, n, n) complex
    P: np.ndarray  # (R, n, nb)
    C: np.ndarray  # (R, m, n) complex  (S_z V)
    Gs: np.ndarray  # (R, m, nb)  (S_phi + S_z P)
    Pn: np.ndarray  # (R,)  ‖P‖_F
    LAD: np.ndarray  # (R, L, na, na)
    hf: np.ndarray  # (R,)
    SGp: np.ndarray  # (R, m, 4, na)
    SGn: np.ndarray  # (R, m, 4)
    mu: np.ndarray  # (R,)
    AUG: np.ndarray  # (R, na, na)
    M: np.ndarray
    N: np.ndarray
    S_z: np.ndarray
    S_phi: np.ndarray
    Szn: np.ndarray  # (m,)
    Sphin: np.ndarray  # (m,)
    Stn: np.ndarray  # (m,)
    ros: np.ndarray  # int64, the region selector's program (runtime.RegionSelector.program)
    jumps: np.ndarray  # (m,) bool
    act: np.ndarray  # (R, m) bool: the surfaces each region watches (PWAModel.watched)
    omega: float
    nh: int
    tscale: float
    #: per region: why it runs on the ladder ("" for modal and pending regions)
    reasons: list[str]
    cond: np.ndarray  # (R,) cond(V)
    sep: np.ndarray  # (R,) relative separation of the excited harmonics from the spectrum
    options: tuple  # (cond_max, sep_min, fallback)
    #: the _Family whose arrays the data shares (every region modal), else None
    family: _Family | None = None
    #: a keyed model's data: [regions filled, version of the keys in ``ros``] (see sync_region_data)
    grown: list | None = None
    #: how many times :func:`._grow.sync_region_data` replaced arrays of this data or of its
    #: watches: the kernel's tuples packed at another revision are packed again
    revision: int = 0

    @property
    def n_met(self) -> int:
        """The regions with rows: all of them, or a keyed model's met so far (its spare rows are
        never entered)."""
        return self.mode.shape[0] if self.grown is None else self.grown[0]

    @property
    def lazy(self) -> bool:
        """Whether some region (of those met) is still pending."""
        return bool(np.count_nonzero(self.mode[: self.n_met] == K.MODE_PENDING))

    @property
    def n_ladder(self) -> int:
        return int(np.sum(self.mode == 1))

    @property
    def arrays(self) -> tuple:
        """The kernel's ``region`` tuple: the fields ``_kernels.REGION_FIELDS``, in that order."""
        return _REGION_TUPLE(self)


def _eig_stack(M: np.ndarray):
    """Stacked (λ (R, n), V, cond (R,), V⁻¹) of the region matrices, cached by their values: the
    M_r do not depend on Ω, so a frequency sweep decomposes each model's regions once."""
    M = np.ascontiguousarray(M)
    key = (M.shape, hashlib.sha1(M.tobytes()).hexdigest())
    got = _EIG.get(key)
    if got is not None:
        _EIG.move_to_end(key)
        return got
    got = _eig_batch(M)
    _EIG[key] = got
    if len(_EIG) > MAX_EIG_ENTRIES:
        _EIG.popitem(last=False)
    return got


def _row_powers(rows: np.ndarray, G: np.ndarray, out: np.ndarray, norms: np.ndarray) -> None:
    """out[:, p] = rows G^p and norms[:, p] = their 2-norms, p = 0…3: the time derivatives of the
    scalars rows·Z along Ż = G Z, for the ladder's certified bounds."""
    Gp = np.eye(G.shape[0])
    for p in range(4):
        out[:, p, :] = rows @ Gp
        norms[:, p] = np.linalg.norm(out[:, p, :], axis=1)
        Gp = Gp @ G


#: levels of the ladder from which expm(G h) is summed as a Taylor series: ‖G h‖ ≤ 2^-8 there and
#: the terms beyond degree 10 are below 1e-33 relative
_TAYLOR_LEVEL = 8
_TAYLOR_DEGREE = 10


def _ladder(G: np.ndarray):
    """expm(G h_f 2^-l) for every level l (h_f = 1/‖G‖₂): scipy's expm on the first levels, the
    Taylor series on the fine ones (one batched sum; each expm call costs more than the whole sum)."""
    gn = np.linalg.norm(G, 2)
    hf = 1.0 / gn if gn > 0 else 1.0
    h = hf * 2.0 ** -np.arange(N_LEVELS, dtype=float)
    k0 = min(_TAYLOR_LEVEL, N_LEVELS)
    LAD = np.empty((N_LEVELS,) + G.shape)
    LAD[:k0] = scipy.linalg.expm(G[None] * h[:k0, None, None])
    if N_LEVELS > k0:
        powers = [np.eye(G.shape[0])]
        for _ in range(_TAYLOR_DEGREE):
            powers.append(powers[-1] @ G)
        hk = h[k0:, None] ** np.arange(_TAYLOR_DEGREE + 1)[None, :] / np.cumprod(
            np.r_[1.0, np.arange(1.0, _TAYLOR_DEGREE + 1)]
        )
        LAD[k0:] = np.tensordot(hk, np.array(powers), axes=(1, 0))
    mu = max(0.0, float(np.max(np.linalg.eigvalsh(0.5 * (G + G.T)))))
    return LAD, hf, mu


@dataclass(eq=False)
class _Family:
    """The Ω-independent region and watch data of the runtime forms of one
    :class:`~pwlreduce.runtime.RuntimeStructure` (a model's forms at every Ω: only Ω, N, S_phi
    and K change).

    ``modal`` holds the :class:`RegionData` fields that do not depend on Ω when every region is
    modal; they are shared by the data of every such Ω (nothing writes them: only a ladder or a
    pending region is written after its preparation), so a new Ω redoes only the Ω-dependent parts
    (:func:`._kernels.modal_prepare`: P, C, Gs, Pn, the separations; the norms of S_phi; the watch
    rows that involve N, K, Ω and P).
    """

    eig: tuple  # (λ, V) read-only, as _eig_stack gives them (modal_prepare's argument types)
    cond_worst: float  # max cond(V) over the regions (inf if one is not finite)
    lam_max: float | None  # max |λ| (None without regions or states)
    modal: dict  # the Ω-independent RegionData fields of an all-modal model, and "shapes"
    fields: dict  # those fields alone
    watch: tuple | None = None  # (W, WC, OC, Wzn, OP, WSGp, WSGn, W², Λ), built on first use
    no_watch: WatchData | None = None  # the empty watches (no_watches)
    #: the terms of the last S_phi met: (S_phi, its RegionData fields S_phi, Sphin, Stn), see _sphi_fields
    sphi: tuple | None = None
    #: the surfaces' terms at t = 0 for the last S_phi met: (S_phi, terms), see sides_at_0
    sides0: tuple | None = None
    #: a lazily prepared structure's regions entered at some Ω (prepared up front at the next), or None
    entered: np.ndarray | None = None
    #: the RuntimeStructure it was made from
    structure: RuntimeStructure | None = None


def _family(rt: PWAModel) -> _Family:
    """The :class:`_Family` of ``rt``: its structure's (built on the first runtime form of the
    structure); for a keyed selector's forms, whose regions grow, the family of the regions its
    RegionIndex has met, shared by the forms at every Ω until the index meets another."""
    if rt.selector.keyed:
        # the regions met so far, at any Ω: the same family while the index has met no other
        # (its M, eigen-decompositions, watched rows and program do not depend on Ω).  Other models
        # share the index (a sensitivity's augmented model): a family serves a form whose M, S_z
        # and watched rows are its own
        idx = rt.selector.regions
        assert idx is not None  # (a keyed selector has its index)
        kept = _KEYED_FAMILIES.setdefault(idx, [])
        stamp = (rt.n_regions, idx.version, rt.n_states)
        for st_k, fam in kept:
            # (a form of the structure the family was made from has the same rows: they are only
            # appended to; another structure's, e.g. a sensitivity's augmented model, is compared)
            if st_k == stamp and (fam.structure is rt.structure or _same_rows(fam, rt)):
                return fam
        fam = _new_family(rt, True)
        kept.insert(0, (stamp, fam))
        del kept[_KEYED_FAMILIES_KEPT:]
        return fam
    st = rt.structure
    got = _FAMILIES.get(st)
    if got is None:
        got = _FAMILIES[st] = _new_family(rt, False)
    return got


def _same_rows(fam: _Family, rt: PWAModel) -> bool:
    """Whether ``fam`` was made from the same M, S_z and watched rows as ``rt`` has."""
    sh = fam.modal
    act = sh["act"]
    return (
        np.array_equal(sh["M"], rt.M)
        and np.array_equal(sh["S_z"], rt.S_z)
        and (act.all() if rt.watched is None else np.array_equal(act, rt.watched))
    )


def _new_family(rt: PWAModel, keyed: bool) -> _Family:
    R, n, m, nb = rt.n_regions, rt.n_states, rt.n_surfaces, rt.n_basis
    na = n + nb
    lam, V, cond, Vinv = keyed_eig(rt, 0, R) if keyed else _eig_stack(rt.M)
    S_z = np.ascontiguousarray(rt.S_z, dtype=float)
    modal = dict(
        lam=np.array(lam),  # writable copies (propagate's argument types)
        V=np.array(V),
        Vinv=np.array(Vinv),
        LAD=np.zeros((R, 1, na, na)),
        hf=np.ones(R),
        SGp=np.zeros((1, m, 4, na)),  # (the ladder rows of one region, as _region_data without ladder)
        SGn=np.zeros((1, m, 4)),
        mu=np.zeros(R),
        AUG=np.zeros((1, na, na)),
        M=np.ascontiguousarray(rt.M),
        S_z=S_z,
        Szn=np.linalg.norm(S_z, axis=1),
        ros=rt.selector.program(),
        jumps=np.asarray(rt.jumps, dtype=np.bool_),
        act=np.ones((R, m), np.bool_) if rt.watched is None else np.array(rt.watched, dtype=np.bool_),
        nh=int(rt.n_harmonics),
        cond=cond,
        shapes=(R, (R, n, nb), (R, m, n), (R, m, nb)),  # of P, C, Gs
    )
    got = _Family(
        eig=(lam, V),
        cond_worst=float(np.max(cond)) if R and np.all(np.isfinite(cond)) else (0.0 if not R else np.inf),
        lam_max=float(np.max(np.abs(lam))) if R and n else None,
        modal=modal,
        fields={k: v for k, v in modal.items() if k != "shapes"},
        structure=rt.structure,
    )
    return got


def _sphi_fields(rt: PWAModel, fam: _Family) -> dict:
    """The RegionData fields of the surfaces' forcing terms at this Ω: S_phi, its row norms and
    those of [S_z, S_phi] (computed again only for another S_phi: the full model's is the same
    array at every Ω)."""
    got = fam.sphi
    if got is None or got[0] is not rt.S_phi:
        S_phi = np.ascontiguousarray(rt.S_phi, dtype=float)
        St = np.concatenate([fam.modal["S_z"], S_phi], axis=1)
        fields = dict(  # (the row norms as np.linalg.norm computes them: every Ω of a reduced model)
            S_phi=S_phi,
            Sphin=np.sqrt(np.add.reduce(S_phi * S_phi, axis=1)),
            Stn=np.sqrt(np.add.reduce(St * St, axis=1)),
        )
        got = fam.sphi = (rt.S_phi, fields)
    return got[1]


def sides_at_0(rt: PWAModel, build: Callable[[], tuple]) -> tuple:
    """``build()`` (the surfaces' terms at t = 0 for the initial sides, which φ(0) makes
    Ω-independent) computed once per structure and S_phi (every Ω of a full model; a reduced
    model's S_phi changes with Ω)."""
    if rt.selector.keyed:  # (its family is made with its region data, of the regions met by then)
        return compiled(rt, ("sides-at-0",), build)
    fam = _family(rt)
    got = fam.sides0
    if got is None or got[0] is not rt.S_phi:
        got = fam.sides0 = (rt.S_phi, build())
    return got[1]


def _modal_region_data(rt: PWAModel, fam: _Family, opts: tuple) -> RegionData | None:
    """The data of a model whose regions are all modal at this Ω, on the family's shared arrays;
    None when some region needs the ladder (the caller builds the data in full)."""
    sh = fam.modal
    R, sP, sC, sG = sh["shapes"]
    omega = float(rt.omega)
    # (modal_prepare writes every entry of its outputs)
    P, seps, Pn, C, Gs = np.empty(sP), np.empty(R), np.empty(R), np.empty(sC, complex), np.empty(sG)
    N = np.ascontiguousarray(rt.N)
    sf = _sphi_fields(rt, fam)
    K.modal_prepare(sh["M"], N, *fam.eig, sh["S_z"], sf["S_phi"], omega, sh["nh"], P, seps, C, Gs, Pn)
    # the reasons of _fallback_reason, for every region at once
    if R and not (float(seps.min()) >= opts[1] and np.count_nonzero(np.isfinite(P)) == P.size):
        return None
    rate = max(sh["nh"] * omega, fam.lam_max if fam.lam_max is not None else 0.0)
    data = object.__new__(RegionData)  # a frozen dataclass: its fields set at once
    data.__dict__.update(
        fam.fields,
        **sf,
        mode=np.zeros(R, np.int64),
        P=P,
        C=C,
        Gs=Gs,
        Pn=Pn,
        N=N,
        omega=omega,
        tscale=1.0 / rate if rate > 0 else 1.0,
        reasons=[""] * R,
        sep=seps,
        options=opts,
        family=fam,
    )
    return data


def region_data(rt: PWAModel, cond_max: float = 1e7, sep_min: float = 1e-6, fallback: str = "auto") -> RegionData:
    """The cached :class:`RegionData` of a runtime model for the given fallback options.

    A model with more than :data:`LAZY_REGIONS` regions (the lattice ROMs of several elements)
    gets its data with every region pending: the kernel stops when it enters one
    (``STATUS_REGION``) and the driver prepares it (:func:`prepare_region`).
    """
    key = ("regions", float(cond_max), float(sep_min), fallback)
    return compiled(rt, key, lambda: _region_data(rt, float(cond_max), float(sep_min), fallback))


def _fallback_reason(rt: PWAModel, r: int, cond: float, sep: float, P: np.ndarray, opts) -> str:
    """Why region r runs on the ladder ("" for modal); raises for ``fallback='never'``."""
    cond_max, sep_min, fallback = opts
    reason = "fallback='always'" if fallback == "always" else ""
    if not reason and (not np.isfinite(cond) or cond > cond_max):
        reason = f"cond(V) = {cond:.3g} > cond_max = {cond_max:g} (defective or nearly defective M)"
    if not reason and sep < sep_min:
        reason = f"forcing resonant with the spectrum (separation {sep:.3g} < sep_min = {sep_min:g})"
    if not reason and not np.all(np.isfinite(P)):
        reason = "particular solution not finite"
    if fallback == "never" and reason:
        raise ParameterError(
            f"Exact(fallback='never'): region {r} ({rt.region_labels[r]}) needs the fallback path: {reason}; "
            "use fallback='auto'"
        )
    return reason


def _make_ladder(d: RegionData, rt: PWAModel, r: int) -> None:
    """Region r on the ladder: no modal data, the augmented matrix, its dyadic expm levels and the
    surfaces' derivative rows."""
    d.lam[r], d.V[r], d.Vinv[r], d.P[r], d.C[r] = 0, 0, 0, 0.0, 0
    d.Gs[r] = d.S_phi
    d.Pn[r] = 0.0
    if d.LAD.shape[1] != N_LEVELS:  # the first ladder region of a lazily prepared model
        R = d.mode.shape[0]
        d.LAD = np.zeros((R, N_LEVELS) + d.LAD.shape[2:])
        for name in ("SGp", "SGn", "AUG"):  # held for one region until a ladder region needs them
            a = getattr(d, name)
            setattr(d, name, np.zeros((R,) + a.shape[1:]))
    d.AUG[r] = rt.augmented(r)
    d.LAD[r], d.hf[r], d.mu[r] = _ladder(d.AUG[r])
    _row_powers(np.hstack([d.S_z, d.S_phi]), d.AUG[r], d.SGp[r], d.SGn[r])
    d.mode[r] = K.MODE_LADDER


def _region_data(rt: PWAModel, cond_max: float, sep_min: float, fallback: str) -> RegionData:
    R, n, m, nb, nh = rt.n_regions, rt.n_states, rt.n_surfaces, rt.n_basis, rt.n_harmonics
    na = n + nb
    omega = float(rt.omega)
    opts = (cond_max, sep_min, fallback)
    fam = _family(rt)
    keyed = rt.selector.keyed
    entered = None
    if keyed:  # the regions of the family (sync_region_data adds those built since)
        R = fam.modal["shapes"][0]
        entered = _KEYED_ENTERED.get(rt.selector.regions)
    lazy = R > LAZY_REGIONS or keyed
    # a keyed model whose every region met has been entered (at this Ω or another: prepared up
    # front below) is prepared as a model of R regions would be; it grows from there
    whole = keyed and R > 0 and entered is not None and entered.shape[0] >= R and bool(entered[:R].all())
    if (whole or not lazy) and fallback != "always" and fam.cond_worst <= cond_max:
        got = _modal_region_data(rt, fam, opts)
        if got is not None:
            if keyed:  # (the keys of the program: taken again on the first run, as below)
                got.grown = [R, -1]
            return got
    sh = fam.modal
    sf = _sphi_fields(rt, fam)
    conds = sh["cond"]
    P, seps, Pn = np.zeros((R, n, nb)), np.full(R, np.inf), np.zeros(R)
    C, Gs = np.zeros((R, m, n), complex), np.zeros((R, m, nb))
    if not lazy:
        K.modal_prepare(
            sh["M"], np.ascontiguousarray(rt.N), *fam.eig, sh["S_z"], sf["S_phi"], omega, nh, P, seps, C, Gs, Pn
        )
        reasons = [_fallback_reason(rt, r, conds[r], seps[r], P[r], opts) for r in range(R)]
        mode = np.array([K.MODE_LADDER if why else K.MODE_MODAL for why in reasons], np.int64)
    else:
        reasons = [""] * R
        mode = np.full(R, K.MODE_PENDING, np.int64)
    n_lad = int(np.sum(mode == K.MODE_LADDER))
    data = RegionData(
        mode=mode,
        lam=np.array(sh["lam"]),
        V=np.array(sh["V"]),
        Vinv=np.array(sh["Vinv"]),
        P=P,
        C=C,
        Gs=Gs,
        Pn=Pn,
        LAD=np.zeros((R, N_LEVELS if n_lad else 1, na, na)),
        hf=np.ones(R),
        # the ladder rows: for one region only while no region is on the ladder (see _make_ladder)
        SGp=np.zeros((R if n_lad else 1, m, 4, na)),
        SGn=np.zeros((R if n_lad else 1, m, 4)),
        mu=np.zeros(R),
        AUG=np.zeros((R if n_lad else 1, na, na)),
        M=sh["M"],
        # (a keyed model's: the rows of the family's regions; sync_region_data adds those built since)
        N=np.ascontiguousarray(rt.N[:R] if keyed else rt.N),
        S_z=sh["S_z"],
        S_phi=sf["S_phi"],
        Szn=sh["Szn"],
        Sphin=sf["Sphin"],
        Stn=sf["Stn"],
        ros=sh["ros"],
        jumps=sh["jumps"],
        act=sh["act"],
        omega=omega,
        nh=int(nh),
        tscale=1.0,
        reasons=reasons,
        cond=conds,
        sep=seps,
        options=opts,
        grown=[R, -1] if keyed else None,  # (the keys of the program: taken again on the first run)
    )
    for r in np.flatnonzero(mode == K.MODE_LADDER).tolist():
        _make_ladder(data, rt, r)
    rates = [nh * omega] + ([fam.lam_max] if fam.lam_max is not None else [])
    rates += [1.0 / data.hf[r] for r in np.flatnonzero(mode == K.MODE_LADDER).tolist()]
    rate = max(rates)
    data.tscale = 1.0 / rate if rate > 0 else 1.0
    if not keyed:
        entered = fam.entered
    if lazy and entered is not None:
        # the regions entered at other frequencies, prepared now as on their first entry (the
        # same data; the kernel then need not stop there), but for the ladder-bound ones: their
        # ladder costs ~0.3 ms a frequency, and the region a sweep starts in at rest may never be
        # met again (the kernel stops where a run enters one, and the run goes on: _run_once)
        k = min(R, entered.shape[0])  # (the regions entered: a prefix of the data's)
        prepare_regions(rt, data, np.flatnonzero(entered[:k] & ~ladder_bound(data)[:k]).tolist())
    return data


def ladder_bound(d: RegionData) -> np.ndarray:
    """Per region of ``d``: whether it runs on the ladder at every Ω (its M has no usable
    eigenbasis: cond(V) > cond_max), shape (n_regions of d,); none with fallback='always', where
    every region is (and is prepared up front)."""
    cond_max, _, fallback = d.options
    if fallback == "always":
        return np.zeros(d.cond.shape[0], dtype=bool)
    return ~(d.cond <= cond_max)


def omega_sensitivity(
    rt: PWAModel, d: RegionData, run, dN: np.ndarray, dS_phi: np.ndarray | None = None
) -> np.ndarray | None:
    """dz(t_end)/dΩ of an engine run on the region data ``d`` from its logged events, with
    ∂N_r/∂Ω = ``dN[r]`` (at least d's regions: (R, n, nb)) and, for a model with jump surfaces,
    ∂S_phi/∂Ω = ``dS_phi`` (m, nb) (see :func:`._kernels.omega_sensitivity`), shape (n,).  None
    when a region the run visits is not in modal form or a harmonic of its P' is closer to the
    spectrum than ``d``'s ``sep_min`` allows, and for a model with jump surfaces when the run
    slides, grazes or is not whole (its saltations are those of crossings)."""
    t_ev, z_ev, s_ev, kinds, _, rb, ra = run.raw_events
    jumps = np.array(rt.jumps, dtype=np.bool_)
    if jumps.any():
        if dS_phi is None or run.status != 0 or np.any(np.asarray(kinds) != K.KIND_CROSSING):
            return None
        dS_phi = np.array(dS_phi, dtype=float)
    else:
        dS_phi = np.zeros(d.S_phi.shape)
    R = d.mode.shape[0]
    crossing = (rb != ra) & (rb >= 0) & (ra >= 0)
    r_end = -1
    if crossing.any():
        visited = np.concatenate([rb[crossing], ra[crossing]])
    else:  # (no crossing: one region)
        r_end = int(rt.region(run.z_end, run.t_end))
        visited = np.array([r_end])
    used = np.zeros(R, dtype=np.bool_)
    if visited.max() >= min(R, len(dN)) or np.any(d.mode[visited] != K.MODE_MODAL):
        return None
    used[visited] = True
    out = np.empty(rt.n_states)
    # (d's rows: a keyed model's data has room for regions not built yet, which the run did not visit)
    dN_rows = np.zeros((R,) + np.shape(dN)[1:])
    k = min(R, len(dN))
    dN_rows[:k] = dN[:k]
    dN = dN_rows
    z_ev = np.ascontiguousarray(z_ev, dtype=float).reshape(len(t_ev), rt.n_states)
    args = (
        d.lam, d.V, d.Vinv, d.M, d.N, d.P, dN, d.S_z, d.S_phi, dS_phi, jumps, used, float(d.options[1]), d.omega, d.nh,
        out,
    )  # fmt: skip
    status = K.omega_sensitivity(t_ev, z_ev, s_ev, rb, ra, run.t_end, run.z_end, r_end, *args)
    return None if status else out


def prepare_region(rt: PWAModel, d: RegionData, r: int) -> None:
    """Fill the modal (or ladder) data of one pending region of a lazily prepared model."""
    prepare_regions(rt, d, [r])


def _rows_read_only(a: np.ndarray, rs: np.ndarray) -> np.ndarray:
    """The rows ``rs`` of ``a`` as a new read-only array: the kernel's one signature takes its
    inputs read-only (a keyed model's grown rows are writable; without this, numba's JIT made a
    second specialisation of ``modal_prepare`` for them)."""
    out = a[rs]
    out.setflags(write=False)
    return out


def prepare_regions(rt: PWAModel, d: RegionData, regions) -> None:
    """Fill the modal (or ladder) data of the pending ones of ``regions`` of a lazily prepared
    model, in one call of :func:`._kernels.modal_prepare` (region by region the same numbers as
    one at a time), and note them in the structure's family: a new Ω of the same structure
    prepares them up front (see :func:`_region_data`)."""
    rs = np.array([r for r in regions if d.mode[r] == K.MODE_PENDING], dtype=np.intp)
    if rs.size == 0:
        return
    k = rs.size
    n, m, nb = rt.n_states, rt.n_surfaces, rt.n_basis
    P1, sep1, Pn1 = np.zeros((k, n, nb)), np.zeros(k), np.zeros(k)
    C1, Gs1 = np.zeros((k, m, n), complex), np.zeros((k, m, nb))
    M, N, lam, V = (_rows_read_only(a, rs) for a in (d.M, d.N, d.lam, d.V))
    K.modal_prepare(M, N, lam, V, d.S_z, d.S_phi, d.omega, d.nh, P1, sep1, C1, Gs1, Pn1)
    d.sep[rs] = sep1
    cond_max, sep_min, fallback = d.options
    cond = d.cond[rs]
    # the regions _fallback_reason passes, all at once (it is asked only about the others)
    modal = (cond <= cond_max) & (sep1 >= sep_min) & np.isfinite(P1).all(axis=(1, 2))
    if fallback == "always":
        modal[:] = False
    for q in np.flatnonzero(~modal).tolist():
        r = int(rs[q])
        reason = _fallback_reason(rt, r, cond[q], sep1[q], P1[q], d.options)
        d.reasons[r] = reason
        if reason:
            _make_ladder(d, rt, r)
        else:  # (a separation the mask does not pass but _fallback_reason does: NaN)
            modal[q] = True
    ok = rs[modal]  # (a pending region's reason is "" already)
    d.P[ok], d.C[ok], d.Gs[ok], d.Pn[ok] = P1[modal], C1[modal], Gs1[modal], Pn1[modal]
    d.mode[ok] = K.MODE_MODAL
    if rt.selector.keyed:  # (a family per runtime form: noted with the regions' index, shared by every Ω)
        idx = rt.selector.regions
        got = _KEYED_ENTERED.get(idx)
        if got is None or got.shape[0] <= int(rs.max()):
            grown = np.zeros(max(2 * (int(rs.max()) + 1), 8), bool)
            if got is not None:
                grown[: got.shape[0]] = got
            got = _KEYED_ENTERED[idx] = grown
        got[rs] = True
    else:
        fam = _family(rt)
        if fam.entered is None:
            fam.entered = np.zeros(d.mode.shape[0], bool)
        fam.entered[rs] = True


@dataclass(eq=False)
class WatchData:
    """Per-region arrays of the output watches of :func:`._kernels.propagate` (mutable, prepared
    and grown with their :class:`RegionData`).

    For the outputs o = L_r z + K_r φ the watch functions are ȯ = W_r z + Wφ_r φ with
    W_r = L_r M_r and Wφ_r = L_r N_r + K_r ΩΛ; their sign changes are the interior extrema of o.
    Modal regions: ȯ = Re Σ_k (W_r V)_k w_k e^{λ_k τ} + (Wφ_r + W_r P_r)·φ (``WC``, ``WG``) and
    o = Re Σ_k (L_r V)_k w_k e^{λ_k τ} + (K_r + L_r P_r)·φ (``OC``, ``OG``); ladder regions: the
    rows [W_r, Wφ_r] G_r^p (``WSGp``) and [L_r, K_r] (``OP``) applied to Z = (z, φ).
    """

    WC: np.ndarray  # (R, q, n) complex
    WG: np.ndarray  # (R, q, nb)
    OC: np.ndarray  # (R, q, n) complex
    OG: np.ndarray  # (R, q, nb)
    Wzn: np.ndarray  # (R, q)
    Wphin: np.ndarray  # (R, q)
    WSGp: np.ndarray  # (R, q, 4, na)
    WSGn: np.ndarray  # (R, q, 4)
    Wstn: np.ndarray  # (R, q)
    OP: np.ndarray  # (R, q, na)
    ready: np.ndarray  # (R,) bool: rows filled

    @property
    def arrays(self) -> tuple:
        """The kernel's ``watch`` tuple: the fields ``_kernels.WATCH_FIELDS``, in that order."""
        return _WATCH_TUPLE(self)


def no_watches(rt: PWAModel, rows: int | None = None) -> WatchData:
    """Empty watch arrays (q = 0): the kernel then tracks no extrema (``rows``: as many regions as
    the region data has, for a keyed model's)."""
    R, n, nb = rt.n_regions if rows is None else rows, rt.n_states, rt.n_basis

    def build():
        z = np.zeros
        return WatchData(
            z((R, 0, n), complex),
            z((R, 0, nb)),
            z((R, 0, n), complex),
            z((R, 0, nb)),
            z((R, 0)),
            z((R, 0)),
            z((R, 0, 4, n + nb)),
            z((R, 0, 4)),
            z((R, 0)),
            z((R, 0, n + nb)),
            np.ones(R, bool),
        )

    if rt.selector.keyed:  # (grown with the region data they go with: one set per data)
        return build()
    fam = _family(rt)  # the same empty arrays for every Ω of a family
    if fam.no_watch is None:
        fam.no_watch = build()
    return fam.no_watch


def watch_data(rt: PWAModel, data: RegionData) -> WatchData:
    """The cached :class:`WatchData` of every lifted output of ``rt`` for the region data ``data``
    (rows of pending regions are filled by :func:`sync_watches` once the regions are prepared)."""
    return compiled(rt, ("watches", id(data)), lambda: _watch_data(rt, data))


def _watch_data(rt: PWAModel, data: RegionData) -> WatchData:
    R, n, nb = data.mode.shape[0], rt.n_states, rt.n_basis  # (a keyed model's data: its own rows)
    q, na = len(rt.output_names), n + nb
    if q and data.family is not None:  # every region modal, the family's data shared
        return _modal_watches(rt, data, data.family)
    z = np.zeros
    RL = R if data.SGp.shape[0] == R else 1  # ladder rows: as many as the region data has (_make_ladder)
    w = WatchData(
        z((R, q, n), complex),
        z((R, q, nb)),
        z((R, q, n), complex),
        z((R, q, nb)),
        z((R, q)),
        z((R, q)),
        z((RL, q, 4, na)),
        z((RL, q, 4)),
        z((R, q)),
        z((RL, q, na)),
        np.zeros(R, bool),
    )
    sync_watches(rt, data, w)
    return w


def _modal_watches(rt: PWAModel, data: RegionData, fam: _Family) -> WatchData:
    """The watches of a model whose regions are all modal: the Ω-independent rows from the family,
    the rows that involve N, Ω and P computed here (the same expressions as :func:`sync_watches`)."""
    L, Kr = rt.L, rt.K
    if fam.watch is None:
        q, na = L.shape[1], rt.n_states + rt.n_basis
        W = L @ rt.M
        fam.watch = (
            W,
            W.astype(complex) @ fam.modal["V"],
            L.astype(complex) @ fam.modal["V"],
            np.linalg.norm(W, axis=2),
            np.zeros((1, q, na)),  # OP and the ladder rows: one region's, as _watch_data without ladder
            np.zeros((1, q, 4, na)),
            np.zeros((1, q, 4)),
            W * W,
            derivative_matrix(rt.n_harmonics),
        )
    W, WC, OC, Wzn, OP, WSGp, WSGn, WW, Lam = fam.watch
    Wphi = L @ rt.N + Kr @ (rt.omega * Lam)  # (rt.Lambda)
    Wphi2 = Wphi * Wphi
    # the row norms as np.linalg.norm computes them, sqrt(Σ x²), of Wφ and [W, Wφ]
    return WatchData(
        WC,
        Wphi + W @ data.P,
        OC,
        Kr + L @ data.P,
        Wzn,
        np.sqrt(np.add.reduce(Wphi2, axis=2)),
        WSGp,
        WSGn,
        np.sqrt(np.add.reduce(np.concatenate([WW, Wphi2], axis=2), axis=2)),
        OP,
        np.ones(rt.n_regions, bool),
    )


def sync_watches(rt: PWAModel, data: RegionData, w: WatchData) -> None:
    """Fill the watch rows of every prepared region that has none yet.

    For the outputs o = L_r z + K_r φ: W_r = L_r M_r, Wφ_r = L_r N_r + K_r ΩΛ (see WatchData).
    """
    rs = np.flatnonzero((data.mode != K.MODE_PENDING) & ~w.ready)
    if rs.size == 0 or w.WC.shape[1] == 0:
        w.ready[rs] = True
        return
    if w.OP.shape[0] != data.SGp.shape[0]:  # the first ladder region: ladder rows for every region
        R = data.mode.shape[0]
        for name in ("WSGp", "WSGn", "OP"):
            setattr(w, name, np.zeros((R,) + getattr(w, name).shape[1:]))
        w.OP[: rt.n_regions] = np.concatenate([rt.L, rt.K], axis=2)  # (a keyed model's buffers may be longer)
    L, M, N, Kr = rt.L[rs], rt.M[rs], rt.N[rs], rt.K[rs]
    W = L @ M
    Wphi = L @ N + Kr @ rt.Lambda
    w.WC[rs] = W.astype(complex) @ data.V[rs]
    w.WG[rs] = Wphi + W @ data.P[rs]
    w.OC[rs] = L.astype(complex) @ data.V[rs]
    w.OG[rs] = Kr + L @ data.P[rs]
    Wt = np.concatenate([W, Wphi], axis=2)
    if w.OP.shape[0] == data.mode.shape[0]:
        w.OP[rs] = np.concatenate([L, Kr], axis=2)
    w.Wzn[rs] = np.linalg.norm(W, axis=2)
    w.Wphin[rs] = np.linalg.norm(Wphi, axis=2)
    w.Wstn[rs] = np.linalg.norm(Wt, axis=2)
    for k, r in enumerate(rs.tolist()):
        if data.mode[r] == K.MODE_LADDER:
            _row_powers(Wt[k], data.AUG[r], w.WSGp[r], w.WSGn[r])
    w.ready[rs] = True
