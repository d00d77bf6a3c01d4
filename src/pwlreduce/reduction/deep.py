"""Deep inside each region a continuous ROM's lift should be that region's own slow manifold: a test.

A point x is *deep inside region σ* (at time t) when every element's switching value on the
critical manifold has σ's sign with a margin that grows with |x|:

    σ_j s_j(x, h_c,σ(x, t)) ≥ θ ‖∂s_j/∂x‖₁ ‖x‖_∞      for every element j,   θ = DEEP_MARGIN,

and |x| is large against the forcing and the elements' offsets (the points are drawn at
‖x‖_∞ = ``radius``), or, for a region with no such cone of directions (the slab |x1| < δ of a
clearance), inside its bounded part with the same margin.  The O(ε) corrections of the pieces
are then small against every margin, so no other region's piece can be the right one there: a
composition whose lift differs from h_σ at such points follows another region's piece deep inside
σ.  :func:`deep_mismatches` lists, per fast variable, the regions where that happens; the lattice
rules (:mod:`pwlreduce.reduction.lattice`) mark such a composition ``consistent = False``, and the
bridged composition (:mod:`pwlreduce.reduction.bridged`) has none by construction.
"""

from __future__ import annotations

import weakref
from collections.abc import Callable, Mapping

import numpy as np

from ..system.forcing import basis
from ..system.hinge import HingeSystem
from .manifolds import AffineManifold, region_manifold

__all__ = ["DEEP_MARGIN", "deep_points", "deep_mismatches"]

#: the angular margin θ of a deep point (the bridged composition saturates beyond it)
DEEP_MARGIN = 0.1
#: relative difference beyond which a lift is not the region's own piece (round-off at ‖x‖ ~ 1e4 is far below)
_RTOL = 1e-7


def _switch_rows(nf: HingeSystem, pattern: int, omega: float) -> tuple[np.ndarray, np.ndarray]:
    """Rows (S_x, S_phi) of the elements' switching values on the critical piece of ``pattern``,
    signed so that the region is where all are ≥ 0, shape (m, s) and (m, nb)."""
    s = nf.n_slow
    hc = region_manifold(nf.region(pattern), 0, omega)
    rows_x, rows_p = [], []
    for j, e in enumerate(nf.elements):
        sg = 1.0 if (pattern >> j) & 1 else -1.0
        n0 = e.normal0  # switching on the critical manifold: the normal at ε = 0
        # (decisions: the real parts, the structure at a complex step's real point)
        ax = np.real(n0[:s] + n0[s:] @ hc.H)
        ap = np.real(n0[s:] @ hc.V).copy()
        ap[0] += np.real(e.offset)
        rows_x.append(sg * ax)
        rows_p.append(sg * ap)
    return np.array(rows_x), np.array(rows_p)


def deep_points(
    nf: HingeSystem, pattern: int, n_points: int, rng: np.random.Generator, omega: float = 1.0, radius: float = 1e4
) -> tuple[np.ndarray, np.ndarray]:
    """Up to ``n_points`` points deep inside a region (see the module docstring) and their times.

    Parameters
    ----------
    nf : HingeSystem
        In normal form (:meth:`HingeSystem.normal_form`).
    pattern : int
        An occurring pattern.
    n_points : int
    rng : numpy.random.Generator
    omega : float
    radius : float
        ‖x‖_∞ of the far points, relative to the scale of the forcing and the offsets.

    Returns
    -------
    X : ndarray, shape (k, s)
    T : ndarray, shape (k,)
        k ≤ n_points (fewer where the region's deep part is thin).
    """
    s, nh = nf.n_slow, nf.forcing.n_harmonics
    Sx, Sp = _switch_rows(nf, pattern, omega)
    grad = np.abs(Sx).sum(axis=1)
    scale = max(1.0, float(np.max(np.abs(Sp))))
    out_x: list[np.ndarray] = []
    out_t: list[float] = []
    for far in (True, False):
        R = radius * scale if far else 4.0 * scale / DEEP_MARGIN
        for _ in range(200):
            if len(out_x) >= n_points:
                break
            X = rng.uniform(-1.0, 1.0, size=(256, s)) * R
            if far:  # on the sphere ‖x‖_∞ = R
                X /= np.max(np.abs(X), axis=1, keepdims=True) / R
            T = rng.uniform(0.0, 2 * np.pi / omega, size=len(X))
            vals = X @ Sx.T + basis(T, omega, nh) @ Sp.T
            need = DEEP_MARGIN * grad[None, :] * np.max(np.abs(X), axis=1, keepdims=True)
            ok = np.all(vals >= np.maximum(need, DEEP_MARGIN * scale), axis=1)
            out_x.extend(X[ok][: n_points - len(out_x)])
            out_t.extend(T[ok][: n_points - len(out_t)])
        if len(out_x) >= n_points // 2 and far:
            break
    return np.array(out_x).reshape(-1, s), np.array(out_t)


def deep_mismatches(
    nf: HingeSystem,
    pieces: Mapping[int, AffineManifold],
    value: Callable[[np.ndarray, np.ndarray], np.ndarray],
    omega: float = 1.0,
    n_points: int = 32,
    seed: int | None = 0,
    left_out: Callable[[int, np.ndarray, np.ndarray], np.ndarray] | None = None,
) -> dict[int, list[int]]:
    """Per fast variable, the regions deep inside which a composition is not the region's own piece.

    Parameters
    ----------
    nf : HingeSystem
        In normal form.
    pieces : mapping
        Per occurring pattern its slow manifold (the composition's order), at Ω.
    value : callable
        ``value(X, T)``: the composition's fast values ĥ at points X (k, s) and times T (k,),
        shape (k, f).
    omega : float
    n_points, seed
        Deep points drawn per region.
    left_out : callable, optional
        ``left_out(pattern, X, T)``: the part of the region's piece a composition leaves out by
        design (the bridged composition's Möbius terms below the pieces' truncation error where they act),
        shape (k, f); the composition must equal the piece minus it.

    Returns
    -------
    dict
        ``fast index → sorted list of patterns`` (only fast variables with a mismatch).
    """
    nh = nf.forcing.n_harmonics
    out: dict[int, list[int]] = {}
    for p, X, T in _region_points(nf, omega, n_points, seed):
        if not len(X):
            continue
        want = X @ pieces[p].H.T + basis(T, omega, nh) @ pieces[p].V.T
        if left_out is not None:
            want = want - left_out(p, X, T)
        got = np.real(np.asarray(value(X, T)).reshape(want.shape))
        want = np.real(want)
        scale = np.maximum(1.0, np.max(np.abs(want), axis=0))
        bad = np.any(np.abs(got - want) > _RTOL * scale[None, :], axis=0)
        for i in np.flatnonzero(bad):
            out.setdefault(int(i), []).append(p)
    return out


#: per normal-form system: the deep points of :func:`deep_mismatches` by (Ω, n_points, seed), the
#: same for every composition of that system (its ROMs are checked on one set of points)
_POINTS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _region_points(nf: HingeSystem, omega: float, n_points: int, seed: int | None) -> list:
    """[(pattern, X, T)] of every occurring pattern, drawn in order from one generator seeded ``seed``
    (:func:`deep_points`), computed once per system and arguments; the arrays are read-only."""
    per = _POINTS.setdefault(nf, {}) if seed is not None else {}  # (seed None: fresh points each call)
    key = (float(omega), int(n_points), seed)
    got = per.get(key)
    if got is None:
        rng = np.random.default_rng(seed)
        got = []
        for p in nf.patterns:
            X, T = deep_points(nf, p, n_points, rng, omega)
            X.flags.writeable = False
            T.flags.writeable = False
            got.append((p, X, T))
        per[key] = got
    return got
