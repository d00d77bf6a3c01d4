"""The parts of a hinge ROM's runtime form beside its structure: keyed selectors, watched
surfaces and the forms at every Ω.

:func:`keyed_runtime` makes the runtime form of a continuous ROM whose factor tables would be too
large (:mod:`pwlreduce.reduction.rom`): its regions are those the model's
:class:`~pwlreduce.runtime.selector.RegionIndex` has met, and ``PWAModel.grow`` builds the others as
trajectories enter them.  :func:`watched_surfaces` gives each region's watched surfaces, for the
keyed and the tabled ROMs alike.  :class:`HingePieces` holds what the pieces of a ROM are made of
at every Ω (derived once per model), :func:`omega_form` the runtime forms of one tabled
structure at every Ω (built once per structure), from the rows of :func:`surface_rows` and
:func:`region_rows` (which a keyed structure's regions take too).
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np

from .._util import number_dtype
from ..runtime.form import GrowingPWAModel, OmegaForm, OmegaRows, PWAModel, RuntimeStructure
from ..runtime.selector import RegionRows
from ..system.forcing import OmegaPolynomial, basis
from .manifolds import AffineManifold, manifold_family

if TYPE_CHECKING:
    from .rom import ReducedModel, _Structure

__all__ = [
    "keyed_runtime",
    "watched_surfaces",
    "HingePieces",
    "surface_rows",
    "region_rows",
    "omega_form",
    "surface_elements",
    "lattice_lift_only",
]


def surface_elements(st: _Structure, nf) -> tuple[str | None, ...]:
    """``PWAModel.surface_elements`` of a hinge ROM's surfaces: the element's name for a surface of
    an "elem" term (element j on a piece of its normal-form coordinate) or a "slow" term (an element
    on the slow states), None for one of "pair" terms only (h_a − h_b: internal to the ROM).  A
    surface stored once for several terms (two pieces that differ by a multiple of an element's
    switching function) is the element's; several elements on one surface are joined by '; '.

    Parameters
    ----------
    st : hinge_reduce._Structure
        ``first`` (the defining term of each surface) and ``terms`` ((surface, term, sign) of every
        term, the defining ones included).
    nf : HingeSystem
        The normal-form system (its ``elements`` give the names).
    """
    got = _ELEMENTS.get(st)
    if got is not None:  # (the structure is Ω-independent: one pass per structure, not per Ω)
        return got
    names: list[list[str]] = [[] for _ in st.first]
    for k, term in [(k, t) for k, t in enumerate(st.first)] + [(k, t) for k, t, _ in st.terms]:
        if term[0] in ("elem", "slow"):
            name = nf.elements[term[2] if term[0] == "elem" else term[1]].name
            if name not in names[k]:
                names[k].append(name)
    out = tuple("; ".join(n) if n else None for n in names)
    _ELEMENTS[st] = out
    return out


#: surface_elements per structure (weak: a structure rebuilt at a coincidence frees its entry)
_ELEMENTS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def watched_surfaces(factors, keys: np.ndarray, m: int) -> np.ndarray:
    """The surfaces each region of a lattice ROM must watch, shape (n_regions, m).

    Fast variable i is in the region where its piece t is the lattice's value ĥ_i = max_g min_{G_g}:
    t is the least of its group and every other group has a piece ≤ t.  Both statements hold as long
    as t keeps its order with every other piece, so the region is left only across a surface
    h_t − h_q (or an element's surface on h_t); differences of two other pieces cannot change it.
    """
    watched = np.zeros((len(keys), m), dtype=bool)
    for bits, _, _, dec, surf in factors:
        if dec[0] != "fast":  # elements of the slow variables: always watched
            watched[:, bits] = True
            continue
        i, reps = dec[1], dec[2]
        position = {rep: u for u, rep in enumerate(reps)}
        top = np.array([position[c] for c in keys[:, 1 + i].tolist()], dtype=np.int64)
        by_top = np.zeros((len(reps), m), dtype=bool)  # the surfaces watched where piece u is the value
        for (a, b), k in surf[0].items():
            by_top[[a, b], k] = True
        for (_, u), k in surf[1].items():
            by_top[u, k] = True
        watched |= by_top[top]
    return watched


def _static_rows(model: ReducedModel, pieces: HingePieces, st: _Structure, keys: np.ndarray, m: int) -> dict:
    f = model.normal_form.system.n_fast
    keys = keys.reshape(-1, 1 + f)
    M, L, labels, GN, GK = region_rows(model, pieces, keys)
    return {"M": M, "L": L, "watched": watched_surfaces(st.factors, keys, m), "labels": labels, "GN": GN, "GK": GK}


def keyed_runtime(model: ReducedModel, omega: float, st: _Structure, rows: np.ndarray, pieces: HingePieces) -> PWAModel:
    """The runtime form of a keyed structure at Ω: the regions met so far (at any Ω) built now, the
    others when a trajectory first enters them (PWAModel.grow: the rows of :func:`region_rows`,
    as a tabled structure's).

    Parameters
    ----------
    model : ReducedModel
    omega : float
    st : hinge_reduce._Structure
        With a keyed selector (its RegionIndex holds the regions' keys).
    rows : ndarray, shape (n_surfaces, s + nb)
        The surfaces' rows (S_z, S_phi) at Ω.
    pieces : HingePieces
    """
    nf = model.normal_form.system
    s = nf.n_slow
    idx = st.selector.regions
    assert idx is not None
    m = len(st.first)
    if not idx.n_regions:  # the region at rest at t = 0 first: a runtime form has a region from the start
        st.selector.of_sides(rows[:, s:] @ basis(0.0, omega, nf.forcing.n_harmonics) >= 0)
    return growing_form(
        model,
        omega,
        lambda a, b: _static_rows(model, pieces, st, np.array(idx.ids[a:b], dtype=np.int64), m),
        lambda G_r: OmegaRows(G_r, pieces.inputs)(omega),
        rows[:, :s],
        rows[:, s:],
        st.selector,
        np.array(st.jumps, dtype=bool),
        tuple(st.names),
        surface_elements(st, nf),
        lift_only=lattice_lift_only(model, st, pieces),
    )


def lattice_lift_only(model: ReducedModel, st: _Structure, pieces: HingePieces) -> np.ndarray | None:
    """``PWAModel.lift_only`` of a lattice ROM: the surfaces read only by factors whose value
    changes the lift alone, shape (n_surfaces,); None for a discontinuous ROM.

    A fast variable's factor gives the piece it takes and the sides of the elements of its normal-
    form coordinate on that piece.  M_r = A_p + B_p H_c and N_r = R1_p + B_p V_c (:func:`region_rows`)
    read the piece of fast variable i through the column B_p[:, i] only, so a factor of a
    variable with no element of its own and B_p[:, i] = 0 in every pattern p changes neither.
    """
    if model.kind != "matched":
        return None
    got = _LIFT_ONLY.get(st)
    if got is not None:  # (the structure is Ω-independent: one pass per structure, not per Ω)
        return got
    m = len(st.first)
    lift = np.zeros(m, dtype=bool)
    read = np.zeros(m, dtype=bool)
    for bits, _, _, dec, _ in st.factors:
        bits = np.asarray(bits, dtype=np.int64)
        if (
            dec[0] == "fast"
            and not dec[3]
            and all(not np.count_nonzero(pieces.blocks[p][1][:, dec[1]]) for p in pieces.patterns)
        ):
            lift[bits] = True
        else:
            read[bits] = True
    got = _LIFT_ONLY[st] = lift & ~read
    return got


#: lattice_lift_only per structure (weak, as _ELEMENTS)
_LIFT_ONLY: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def growing_form(model, omega, compute, evaluate, S_z, S_phi, selector, jumps, surface_names, elements, lift_only=None):
    """A runtime form at Ω with no regions yet, each built when a trajectory first enters it
    (``PWAModel.grow``): its Ω-independent rows from the selector's
    :attr:`RegionIndex.rows <pwlreduce.runtime.selector.RegionIndex.rows>` (shared by the forms at
    every Ω, extended by ``compute(r0, r1)``), its N and K rows ``evaluate(G_r)`` at Ω.

    Parameters
    ----------
    model : ReducedModel
    omega : float
    compute : callable
        ``compute(r0, r1)``: the rows of regions r0..r1-1, a dict of M, L, watched, labels, GN and GK
        (N = GN Y(Ω), K = GK Y(Ω)).
    evaluate : callable
        ``evaluate(G_r)``: ``G_r @ Y(Ω)``, G_r of shape (k (s + n_out), ·).
    S_z, S_phi : ndarray, shapes (m, s), (m, nb)
    selector : RegionSelector
        Keyed: its RegionIndex orders the regions.
    jumps : ndarray of bool, shape (m,)
    surface_names, elements : tuple of str
    lift_only : ndarray of bool, shape (m,), optional
        The surfaces whose crossing changes only the lift (``PWAModel.lift_only``).
    """
    nf = model.normal_form.system
    s, nb = nf.n_slow, nf.forcing.n_basis
    n_out, m = len(model.output_names), len(S_z)
    idx = selector.regions
    if idx.rows is None:
        idx.rows = RegionRows(("M", "L", "watched", "GN", "GK"), labels=())
    static = idx.rows

    def grow(r0: int, r1: int) -> dict:
        static.extend(r1, compute)
        k = r1 - r0
        X = evaluate(_stacked_rows(static, r0, r1, s, n_out))
        return {
            "M": static.M[r0:r1],
            "N": X[: k * s].reshape(k, s, nb),
            "L": static.L[r0:r1],
            "K": X[k * s :].reshape(k, n_out, nb),
            "watched": static.watched[r0:r1],
            "labels": tuple(static.labels[r0:r1]),
        }

    # the Ω-independent part: one RuntimeStructure per index and these fields, shared by the
    # forms at every Ω (its region rows those of the form that has met the most regions)
    arrays = (S_z, jumps, lift_only)
    names = (nf.forcing.n_harmonics, model.state_names, model.output_names, tuple(surface_names), tuple(elements))
    got = _STRUCTURES.get(idx)
    if got is not None and got[1] == names and all(_same_array(a, b) for a, b in zip(got[0], arrays)):
        st = got[2]
    else:
        st = RuntimeStructure(
            n_harmonics=names[0],
            M=np.zeros((0, s, s)),
            S_z=S_z,
            region_of_signs=selector,
            L=np.zeros((0, n_out, s)),
            jumps=jumps,
            state_names=names[1],
            output_names=names[2],
            surface_names=names[3],
            surface_elements=names[4],
            region_labels=(),
            watched=np.zeros((0, m), dtype=bool),
            lift_only=lift_only,
        )
        _STRUCTURES[idx] = (arrays, names, st)
    n0 = idx.n_regions
    if n0 and static.n >= n0 and st.rows is not None and st.rows.n >= n0:
        # every region met has its Ω-independent rows: this Ω's N and K of all of them in one product
        # (the first sync_regions of a new form, without its checks: a continuation makes one per Ω)
        X = evaluate(_stacked_rows(static, 0, n0, s, n_out))
        N, K = X[: n0 * s].reshape(n0, s, nb), X[n0 * s :].reshape(n0, n_out, nb)
        return GrowingPWAModel.on_shared(st, omega, S_phi, N, K, grow)
    return GrowingPWAModel(
        structure=st, omega=omega, N=np.zeros((0, s, nb)), S_phi=S_phi, K=np.zeros((0, n_out, nb)), grow=grow
    )


#: per RegionRows of an index: (regions, [GN; GK] of regions 0..regions-1) for the forms at a new Ω
_STACKED: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _stacked_rows(static: RegionRows, r0: int, r1: int, s: int, n_out: int) -> np.ndarray:
    """[GN; GK] of regions r0..r1-1, shape ((r1 - r0)(s + n_out), ·): a form's N and K rows are
    these times Y(Ω); a new form's (r0 = 0, the regions met so far) kept until the index meets more."""
    got = _STACKED.get(static) if r0 == 0 else None
    if got is not None and got[0] == r1:
        return got[1]
    k = r1 - r0
    G = np.concatenate([static.GN[r0:r1].reshape(k * s, -1), static.GK[r0:r1].reshape(k * n_out, -1)])
    if r0 == 0:
        _STACKED[static] = (r1, G)
    return G


#: per RegionIndex: (S_z, jumps, lift_only; the sizes and names; their RuntimeStructure) of the
#: forms growing_form made last (made again where one differs)
_STRUCTURES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _same_array(a, b) -> bool:
    """Whether two arrays (or Nones) are the same object or equal in shape and entries."""
    if a is b:
        return True
    if a is None or b is None:
        return False
    return a.shape == b.shape and bool(np.array_equal(a, b))


@dataclass(frozen=True, eq=False)
class HingePieces:
    """What the pieces of a hinge ROM are made of at every Ω, derived once per model.

    Attributes
    ----------
    patterns : tuple of int
    h : dict
        Per pattern the :class:`~pwlreduce.reduction.manifolds.ManifoldFamily` of its region (the pieces
        used, order N; order 0 for the critical ROM).
    sel : dict
        Per pattern the family of the pieces that select (the critical ones for the discontinuous
        ROM, Eq. 20; else ``h``'s).
    blocks : dict
        Per pattern the slow blocks (A, B) at ε_f (0 for the critical ROM).
    R1 : dict
        Per pattern the slow forcing rows (offsets included) at ε_f, an OmegaPolynomial.
    """

    patterns: tuple
    h: dict
    sel: dict
    blocks: dict
    R1: dict

    @classmethod
    def of(cls, model: ReducedModel) -> HingePieces:
        nf = model.normal_form.system
        s = nf.n_slow
        order = 0 if model.kind == "critical" else model.order
        pats = tuple(nf.patterns)
        h = {p: manifold_family(nf.region(p), order) for p in pats}
        sel = h if model.kind != "discontinuous" else {p: manifold_family(nf.region(p), 0) for p in pats}
        eps_f = 0.0 if model.kind == "critical" else nf.eps
        blocks, R1 = {}, {}
        for p in pats:
            Kr = nf.region_K(p)(eps_f)
            blocks[p] = (Kr[:s, :s], Kr[:s, s:])
            R1[p] = nf.region_forcing(p).omega_polynomial(eps=eps_f).map(lambda R: R[:s])
        return cls(pats, h, sel, blocks, R1)

    def selecting(self, omega: float) -> dict:
        """The selecting pieces at Ω: per pattern its AffineManifold."""
        return {p: fm.at(omega) for p, fm in self.sel.items()}

    @cached_property
    def inputs(self):
        """Y(Ω) of :func:`omega_form` (made once): the rows [V of h per pattern (f each), V of sel per pattern
        (the discontinuous ROM only), slow forcing per pattern (s each), e0 (the constant basis
        function, for the offsets)], an OmegaPolynomial or (exact manifolds) a function of Ω."""
        fams = [self.h[p] for p in self.patterns]
        if self.sel is not self.h:
            fams += [self.sel[p] for p in self.patterns]
        R1 = [self.R1[p] for p in self.patterns]
        nb = R1[0].shape[-1]
        e0 = np.zeros((1, 1, nb))
        e0[0, 0, 0] = 1.0
        const = OmegaPolynomial(((0.0, e0),))
        if all(fm.V_poly is not None for fm in fams):
            return OmegaPolynomial.combine(
                [fm.V_poly for fm in fams] + R1 + [const], lambda *rows: np.concatenate(rows)
            )
        return lambda omega: np.concatenate([fm.V(omega) for fm in fams] + [r(omega) for r in R1] + [e0[0]])


def surface_rows(model: ReducedModel, st: _Structure, pieces: HingePieces, term_row) -> tuple:
    """(S_z (m, s), G_s (m, n_inputs)) of a structure's surfaces: S_phi(Ω) = G_s Y(Ω) for the
    inputs Y of :attr:`HingePieces.inputs`.

    ``term_row`` is :func:`pwlreduce.reduction.rom._term_row` (affine in the pieces' V): called
    on pieces with their H and unit rows over the inputs for V, it gives each surface's S_z row
    and its S_phi as a row over the inputs.
    """
    nfo = model.normal_form
    nf = nfo.system
    s, f = nf.n_slow, nf.n_fast
    pats = pieces.patterns
    P = len(pats)
    r_sel = P * f if pieces.sel is not pieces.h else 0  # the first row of sel's V in the inputs
    n_in = (2 * P * f if r_sel else P * f) + P * s + 1
    eye = np.eye(n_in)
    unit_sel = {
        p: AffineManifold(pieces.sel[p].H, eye[r_sel + k * f : r_sel + (k + 1) * f], 1.0, nf.label(p), 0)
        for k, p in enumerate(pats)
    }
    m = len(st.first)
    rows = np.array([term_row(t, unit_sel, nf, nfo.scales, eye[n_in - 1]) for t in st.first]).reshape(m, s + n_in)
    return rows[:, :s], rows[:, s:]


def region_rows(model: ReducedModel, pieces: HingePieces, keys: np.ndarray) -> tuple:
    """The rows of the regions ``keys`` (per region its element pattern and the region whose piece
    each fast variable takes, shape (k, 1 + f)): M = A + B H_c, L = T⁻¹ [I; H_c] (k, ·, ·), the
    labels, and GN (k, s, n_inputs), GK (k, n_out, n_inputs) with N_r(Ω) = GN_r Y(Ω),
    K_r(Ω) = GK_r Y(Ω) for the inputs of :attr:`HingePieces.inputs`: N = R1 + B V_c,
    K = T⁻¹ [0; V_c]."""
    nfo = model.normal_form
    nf = nfo.system
    s, f = nf.n_slow, nf.n_fast
    pats = pieces.patterns
    P = len(pats)
    row = {p: k for k, p in enumerate(pats)}
    r_R1 = (2 if pieces.sel is not pieces.h else 1) * P * f  # the first row of the slow forcing in the inputs
    n_in = r_R1 + P * s + 1
    n_r = len(keys)
    T_inv = nfo.T_inv
    n_out = T_inv.shape[0]
    p_ix = np.array([row[p] for p in keys[:, 0].tolist()], dtype=np.int64)
    c_ix = np.array([[row[c] for c in keys[:, 1 + i].tolist()] for i in range(f)], dtype=np.int64).reshape(f, n_r)
    Hp = np.array([pieces.h[p].H for p in pats])  # (patterns, f, s)
    Hc = np.stack([Hp[c_ix[i], i, :] for i in range(f)], axis=1) if f else np.empty((n_r, 0, s))
    A = np.array([pieces.blocks[p][0] for p in pats])[p_ix]
    B = np.array([pieces.blocks[p][1] for p in pats])[p_ix]
    L = T_inv @ np.concatenate([np.broadcast_to(np.eye(s), (n_r, s, s)), Hc], axis=1)
    dt = number_dtype(B, T_inv)
    GN, GK = np.zeros((n_r, s, n_in), dtype=dt), np.zeros((n_r, n_out, n_in), dtype=dt)
    ar = np.arange(n_r)
    for a in range(s):  # N_r = R1 of its pattern + B V_c
        GN[ar, a, r_R1 + p_ix * s + a] = 1.0
    for i in range(f):  # (the columns of different i differ: no index repeats within one assignment)
        col = c_ix[i] * f + i
        GN[ar, :, col] += B[:, :, i]
        GK[ar, :, col] += T_inv[None, :, s + i]
    lab = {p: nf.label(p) for p in pats}
    labels = tuple(
        f"region {lab[int(k[0])]}; " + ", ".join(f"{nm}:{lab[int(c)]}" for nm, c in zip(nf.fast_names, k[1:]))
        for k in keys
    )
    return A + B @ Hc, L, labels, GN, GK


def omega_form(model: ReducedModel, st: _Structure, pieces: HingePieces, term_row) -> OmegaForm:
    """The runtime forms at every Ω of a tabled structure (``st.keys`` given): the structure
    (M = A + B H_c, the surfaces' S_z, L = T⁻¹ [I; H_c], as the per-Ω construction had them) and
    S_phi, N, K from the inputs of :attr:`HingePieces.inputs` (:func:`surface_rows`,
    :func:`region_rows`).

    ``term_row``: see :func:`surface_rows`.
    """
    keys = st.keys
    assert keys is not None  # a tabled structure
    S_z, G_s = surface_rows(model, st, pieces, term_row)
    M, L, labels, GN, GK = region_rows(model, pieces, keys)
    n_in = GN.shape[2]
    G_r = np.concatenate([GN.reshape(-1, n_in), GK.reshape(-1, n_in)])
    structure = RuntimeStructure(
        n_harmonics=model.normal_form.system.forcing.n_harmonics,
        M=M,
        S_z=S_z,
        region_of_signs=st.selector,
        L=L,
        jumps=np.array(st.jumps, dtype=bool),
        state_names=model.state_names,
        output_names=model.output_names,
        surface_names=tuple(st.names),
        region_labels=labels,
        surface_elements=surface_elements(st, model.normal_form.system),
        watched=st.watched,
        lift_only=lattice_lift_only(model, st, pieces),
    )
    return OmegaForm(structure, G_s, G_r, pieces.inputs)
