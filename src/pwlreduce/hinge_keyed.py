"""The parts of a hinge ROM's runtime form beside its structure: keyed selectors, watched
surfaces and the forms at every Ω.

:func:`keyed_runtime` makes the runtime form of a continuous ROM whose factor tables would be too
large (:mod:`pwlreduce.hinge_reduce`): its regions are those the model's
:class:`~pwlreduce.selector.RegionIndex` has met, and ``PWAModel.grow`` builds the others as
trajectories enter them.  :func:`watched_surfaces` gives each region's watched surfaces, for the
keyed and the tabled ROMs alike.  :class:`HingePieces` holds what the pieces of a ROM are made of
at every Ω (derived once per model), :func:`omega_form` the runtime forms of one tabled
structure at every Ω (a :class:`HingeForm`, built once per structure).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from .forcing import OmegaPolynomial, basis
from .manifolds import AffineManifold, manifold_family
from .runtime import OmegaRows, PWAModel, RuntimeStructure

if TYPE_CHECKING:
    from .hinge_reduce import HingeReducedModel, _Structure

__all__ = ["keyed_runtime", "watched_surfaces", "HingePieces", "HingeForm", "surface_rows", "omega_form"]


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


def keyed_runtime(
    model: HingeReducedModel, omega: float, st: _Structure, rows: np.ndarray, h, blocks, R_of
) -> PWAModel:
    """The runtime form of a keyed structure at Ω: the regions met so far (at any Ω) built now, the
    others when a trajectory first enters them (PWAModel.grow: the formulas of
    :meth:`~pwlreduce.hinge_reduce.HingeReducedModel.runtime`).

    Parameters
    ----------
    model : HingeReducedModel
    omega : float
    st : hinge_reduce._Structure
        With a keyed selector (its RegionIndex holds the regions' keys).
    rows : ndarray, shape (n_surfaces, s + nb)
        The surfaces' rows (S_z, S_phi) at Ω.
    h : dict
        Per pattern the manifold (AffineManifold) of its region at Ω.
    blocks, R_of : dict
        Per pattern the slow blocks (A, B) and the slow forcing at Ω.
    """
    nfo = model.normal_form
    nf = nfo.system
    s, f, nb = nf.n_slow, nf.n_fast, nf.forcing.n_basis
    pats = nf.patterns
    row = {p: k for k, p in enumerate(pats)}
    Vp, Hp = np.array([h[p].V for p in pats]), np.array([h[p].H for p in pats])
    Ap, Bp = np.array([blocks[p][0] for p in pats]), np.array([blocks[p][1] for p in pats])
    Rp = np.array([R_of[p] for p in pats])
    T_inv = nfo.T_inv
    lab = {p: nf.label(p) for p in pats}
    idx = st.selector.regions
    assert idx is not None
    m, n_out = len(st.first), len(model.output_names)
    if not idx.n_regions:  # the region at rest at t = 0 first: a runtime form has a region from the start
        st.selector.of_sides(rows[:, s:] @ basis(0.0, omega, nf.forcing.n_harmonics) >= 0)

    def grow(r0: int, r1: int) -> dict:
        keys = np.array(idx.ids[r0:r1], dtype=np.int64).reshape(r1 - r0, 1 + f)
        n_r = len(keys)
        p_ix = np.array([row[p] for p in keys[:, 0].tolist()], dtype=np.int64)
        c_ix = np.array([[row[c] for c in keys[:, 1 + i].tolist()] for i in range(f)], dtype=np.int64)
        c_ix = c_ix.reshape(f, n_r)
        Vc = np.stack([Vp[c_ix[i], i, :] for i in range(f)], axis=1) if f else np.empty((n_r, 0, nb))
        Hc = np.stack([Hp[c_ix[i], i, :] for i in range(f)], axis=1) if f else np.empty((n_r, 0, s))
        B = Bp[p_ix]
        labels = tuple(
            f"region {lab[int(k[0])]}; " + ", ".join(f"{nm}:{lab[int(c)]}" for nm, c in zip(nf.fast_names, k[1:]))
            for k in keys
        )
        return {
            "M": Ap[p_ix] + B @ Hc,
            "N": Rp[p_ix] + B @ Vc,
            "L": T_inv @ np.concatenate([np.broadcast_to(np.eye(s), (n_r, s, s)), Hc], axis=1),
            "K": T_inv @ np.concatenate([np.zeros((n_r, s, nb)), Vc], axis=1),
            "watched": watched_surfaces(st.factors, keys, m),
            "labels": labels,
        }

    return PWAModel(
        omega=omega,
        n_harmonics=nf.forcing.n_harmonics,
        M=np.zeros((0, s, s)),
        N=np.zeros((0, s, nb)),
        S_z=rows[:, :s],
        S_phi=rows[:, s:],
        region_of_signs=st.selector,
        L=np.zeros((0, n_out, s)),
        K=np.zeros((0, n_out, nb)),
        jumps=np.array(st.jumps, dtype=bool),
        state_names=model.state_names,
        output_names=model.output_names,
        surface_names=tuple(st.names),
        region_labels=(),
        watched=np.zeros((0, m), dtype=bool),
        grow=grow,
    )


@dataclass(frozen=True, eq=False)
class HingePieces:
    """What the pieces of a hinge ROM are made of at every Ω, derived once per model.

    Attributes
    ----------
    patterns : tuple of int
    h : dict
        Per pattern the :class:`~pwlreduce.manifolds.ManifoldFamily` of its region (the pieces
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
    def of(cls, model: HingeReducedModel) -> HingePieces:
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

    def at(self, omega: float) -> tuple[dict, dict, dict]:
        """(h, sel, R_of) at Ω: per pattern the manifolds (AffineManifold) and the slow forcing."""
        h = {p: fm.at(omega) for p, fm in self.h.items()}
        sel = h if self.sel is self.h else {p: fm.at(omega) for p, fm in self.sel.items()}
        return h, sel, {p: poly(omega) for p, poly in self.R1.items()}

    def inputs(self):
        """Y(Ω) of :func:`omega_form`: the rows [V of h per pattern (f each), V of sel per pattern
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


def surface_rows(model: HingeReducedModel, st: _Structure, pieces: HingePieces, term_row) -> tuple:
    """(S_z (m, s), G_s (m, n_inputs)) of a structure's surfaces: S_phi(Ω) = G_s Y(Ω) for the
    inputs Y of :meth:`HingePieces.inputs`.

    ``term_row`` is :func:`pwlreduce.hinge_reduce._term_row` (affine in the pieces' V): called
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


class HingeForm:
    """The runtime forms at every Ω of a tabled structure (see :func:`omega_form`)."""

    def __init__(self, structure: RuntimeStructure, surfaces: OmegaRows, p_ix, c_ix, B, T_inv):
        self.structure = structure
        self.surfaces = surfaces
        self._p_ix, self._c_ix, self._B, self._T_inv = p_ix, c_ix, B, T_inv

    def __call__(self, omega: float, h: dict, R_of: dict, patterns) -> PWAModel:
        """The runtime form at Ω from the pieces h and slow forcing R_of at Ω (:meth:`HingePieces.at`):
        N = R1 + B V_c and K = T⁻¹ [0; V_c] region by region, as :func:`keyed_runtime` grows them."""
        st = self.structure
        n_r, s = st.M.shape[0], st.M.shape[1]
        f = self._c_ix.shape[0]
        Vp = np.array([h[p].V for p in patterns])  # (patterns, f, nb)
        nb = Vp.shape[2]
        Vc = np.stack([Vp[self._c_ix[i], i, :] for i in range(f)], axis=1) if f else np.empty((n_r, 0, nb))
        R1 = np.array([R_of[p] for p in patterns])[self._p_ix]
        N = R1 + self._B @ Vc
        K = self._T_inv @ np.concatenate([np.zeros((n_r, s, nb)), Vc], axis=1)
        return st.at(omega, N, self.surfaces(omega), K)


def omega_form(model: HingeReducedModel, st: _Structure, pieces: HingePieces, term_row) -> HingeForm:
    """The runtime forms at every Ω of a tabled structure (``st.keys`` given): the structure
    (M = A + B H_c, the surfaces' S_z, L = T⁻¹ [I; H_c], as the per-Ω construction had them), the
    surfaces' S_phi(Ω) from the inputs of :meth:`HingePieces.inputs` (:func:`surface_rows`) and
    what N = R1 + B V_c and K = T⁻¹ [0; V_c] take per region.

    ``term_row``: see :func:`surface_rows`.
    """
    nfo = model.normal_form
    nf = nfo.system
    s, f = nf.n_slow, nf.n_fast
    pats = pieces.patterns
    keys = st.keys
    assert keys is not None  # a tabled structure
    row = {p: k for k, p in enumerate(pats)}
    S_z, G_s = surface_rows(model, st, pieces, term_row)
    n_r = len(keys)
    T_inv = nfo.T_inv
    p_ix = np.array([row[p] for p in keys[:, 0].tolist()], dtype=np.int64)
    c_ix = np.array([[row[c] for c in keys[:, 1 + i].tolist()] for i in range(f)], dtype=np.int64).reshape(f, n_r)
    Hp = np.array([pieces.h[p].H for p in pats])  # (patterns, f, s)
    Hc = np.stack([Hp[c_ix[i], i, :] for i in range(f)], axis=1) if f else np.empty((n_r, 0, s))
    A = np.array([pieces.blocks[p][0] for p in pats])[p_ix]
    B = np.array([pieces.blocks[p][1] for p in pats])[p_ix]
    L = T_inv @ np.concatenate([np.broadcast_to(np.eye(s), (n_r, s, s)), Hc], axis=1)
    lab = {p: nf.label(p) for p in pats}
    labels = tuple(
        f"region {lab[int(k[0])]}; " + ", ".join(f"{nm}:{lab[int(c)]}" for nm, c in zip(nf.fast_names, k[1:]))
        for k in keys
    )
    structure = RuntimeStructure(
        n_harmonics=nf.forcing.n_harmonics,
        M=A + B @ Hc,
        S_z=S_z,
        region_of_signs=st.selector,
        L=L,
        jumps=np.array(st.jumps, dtype=bool),
        state_names=model.state_names,
        output_names=model.output_names,
        surface_names=tuple(st.names),
        region_labels=labels,
        watched=st.watched,
    )
    return HingeForm(structure, OmegaRows(G_s, pieces.inputs()), p_ix, c_ix, B, T_inv)
