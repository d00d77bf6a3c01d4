"""The parts of a hinge ROM's runtime form that serve keyed selectors (regions built on first entry).

:func:`keyed_runtime` makes the runtime form of a continuous ROM whose factor tables would be too
large (:mod:`pwlreduce.hinge_reduce`): its regions are those the model's
:class:`~pwlreduce.selector.RegionIndex` has met, and ``PWAModel.grow`` builds the others as
trajectories enter them.  :func:`watched_surfaces` gives each region's watched surfaces, for the
keyed and the tabled ROMs alike.
"""

from __future__ import annotations

import weakref
from typing import TYPE_CHECKING

import numpy as np

from .forcing import basis
from .runtime import PWAModel

if TYPE_CHECKING:
    from .hinge_reduce import HingeReducedModel, _Structure

__all__ = ["keyed_runtime", "watched_surfaces", "surface_elements"]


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
        surface_elements=surface_elements(st, nf),
        region_labels=(),
        watched=np.zeros((0, m), dtype=bool),
        grow=grow,
    )
