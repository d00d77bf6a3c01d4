"""Numpy checks of the convergence certificates, independent of any SDP solver, and the input matrices.

:func:`lyapunov_decay_rate` verifies a primal certificate P, :func:`dual_value` a dual one Z₁..Z_R,
:func:`pair_certificate` looks for a pair of regions that no CQLF can have (see
:mod:`pwlreduce.reduction.convergence`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import scipy.linalg as sla

from ...errors import DimensionError, NonFiniteError, ParameterError

__all__ = ["distinct_matrices", "lyapunov_decay_rate", "dual_value", "pair_certificate", "PAIR_RTOL"]

#: relative size (of max |eig(AᵢAⱼ)|) of a negative real eigenvalue, and of its separation from the
#: others, that counts as a pair certificate (:func:`pair_certificate`)
PAIR_RTOL = 1e-8
#: relative tolerance for merging equal region matrices
DISTINCT_RTOL = 1e-12


# -- matrices ----------------------------------------------------------------------------------
def _as_matrices(matrices) -> np.ndarray:
    try:
        arr = np.asarray(matrices)
    except (TypeError, ValueError):
        raise DimensionError(
            "argument 'matrices' must be a sequence of square (n, n) arrays of one size or an array of shape (n_regions, n, n)"
        ) from None
    if arr.dtype == object:
        raise DimensionError(
            "argument 'matrices' must be square (n, n) arrays all of the same size, got a ragged sequence"
        )
    if np.iscomplexobj(arr):
        raise ParameterError("argument 'matrices' must be real, got complex entries")
    try:
        arr = arr.astype(float)
    except (TypeError, ValueError):
        raise ParameterError("argument 'matrices' must hold numbers") from None
    if arr.ndim == 2:
        arr = arr[None]
    if arr.ndim != 3 or arr.shape[1] != arr.shape[2] or arr.shape[0] == 0 or arr.shape[1] == 0:
        raise DimensionError(
            f"argument 'matrices' must have shape (n_regions, n, n) with n_regions ≥ 1 and n ≥ 1 (or be one (n, n) matrix), got {np.shape(matrices)}"
        )
    if not np.all(np.isfinite(arr)):
        raise NonFiniteError("argument 'matrices' has NaN or infinite entries")
    return arr


def distinct_matrices(matrices, rtol: float = DISTINCT_RTOL) -> np.ndarray:
    """The distinct matrices of a stack (relative tolerance ``rtol`` of the largest entry)."""
    arr = _as_matrices(matrices)
    scale = max(float(np.max(np.abs(arr))), np.finfo(float).tiny)
    tol = rtol * scale
    flat = arr.reshape(len(arr), -1)
    # the first of each group, in order (as comparing each matrix with every kept one would), but
    # compared only with the kept ones whose projection on a fixed direction v (|v|_1 = 1) is within
    # tol of its own: max|M − K| ≤ tol implies |v·M − v·K| ≤ tol, so no match is missed (a lattice
    # ROM has thousands of regions, the full model of 12 elements 4096 of 48 states)
    v = np.random.default_rng(0).uniform(0.5, 1.5, flat.shape[1])
    v /= v.sum()
    proj = flat @ v
    slack = tol * (1 + 1e-9) + 8 * np.finfo(float).eps * float(np.max(np.abs(flat) @ v))
    kept = np.empty_like(flat)
    kproj = np.empty(len(flat))
    k = 0
    for M, p in zip(flat, proj):
        if k:
            near = np.flatnonzero(np.abs(kproj[:k] - p) <= slack)
            if near.size and float(np.min(np.max(np.abs(kept[near] - M), axis=1))) <= tol:
                continue
        kept[k] = M
        kproj[k] = p
        k += 1
    return kept[:k].reshape((k,) + arr.shape[1:])


def lyapunov_decay_rate(P, matrices) -> float:
    """Certified rate of V(δ) = δᵀ P δ: min over i of −½ λ_max(L⁻¹ (AᵢᵀP + PAᵢ) L⁻ᵀ), P = L Lᵀ.

    Plain numpy (Cholesky, triangular solves by ``numpy.linalg.solve``, ``eigvalsh``), independent of
    any SDP solver.  Returns −inf when P is not positive definite.

    Parameters
    ----------
    P : array_like, shape (n, n)
        Symmetrised before use.
    matrices : array_like, shape (n_regions, n, n) or (n, n)
    """
    arr = _as_matrices(matrices)
    P = np.asarray(P, dtype=float)
    if P.shape != arr.shape[1:]:
        raise DimensionError(f"argument 'P' must have shape {arr.shape[1:]}, got {P.shape}")
    P = 0.5 * (P + P.T)
    try:
        L = np.linalg.cholesky(P)
    except np.linalg.LinAlgError:
        return float("-inf")
    rate = float("inf")
    for A in arr:
        S = A.T @ P + P @ A
        X = np.linalg.solve(L, S)
        G = np.linalg.solve(L, X.T)  # L⁻¹ S L⁻ᵀ (S symmetric)
        lam = float(np.max(np.linalg.eigvalsh(0.5 * (G + G.T))))
        rate = min(rate, -0.5 * lam)
    return rate


def _spectral_abscissa(A: np.ndarray) -> float:
    return float(np.max(np.linalg.eigvals(A).real))


def dual_value(matrices, Z: Sequence[np.ndarray], level: float = 0.0) -> float:
    """λ_min(Σᵢ((Aᵢ + aI)Zᵢ + Zᵢ(Aᵢ + aI)ᵀ)) with numpy, a = ``level``: the dual certificate's value.

    For Zᵢ ⪰ 0 with Σ tr Zᵢ = 1 and any P ≻ 0 with AᵢᵀP + PAᵢ ⪯ −2αP for all i,
    tr(P Σ₀) = Σᵢ tr(Zᵢ(AᵢᵀP + PAᵢ)) ≤ −2α tr(PZ) with Z = Σ Zᵢ, Σ₀ the sum at a = 0.  So a value
    m = dual_value > 0 at a ≤ 0 proves α < a ≤ 0 for every P (no CQLF at all), and a value m ≤ 0 at
    a < 0 still proves α ≤ a + |m| n cond(P)/2, i.e. every CQLF has cond(P) ≥ 2|a| / (|m| n).
    """
    A = _as_matrices(matrices)
    if len(Z) != A.shape[0]:
        raise DimensionError(f"argument 'Z' must hold {A.shape[0]} matrices, one per region, got {len(Z)}")
    eye = np.eye(A.shape[1])
    S = sum(
        (
            (Ai + level * eye) @ np.asarray(Zi, float) + np.asarray(Zi, float) @ (Ai + level * eye).T
            for Ai, Zi in zip(A, Z)
        ),
        np.zeros_like(eye),
    )
    return float(np.min(np.linalg.eigvalsh(0.5 * (S + S.T))))


def pair_certificate(matrices, rtol: float = PAIR_RTOL) -> tuple[int, int, float] | None:
    """A pair (i, j) for which AᵢAⱼ has a negative real eigenvalue λ, or None.

    Such a pair has no CQLF: if P were one, P would also be a Lyapunov function of Aⱼ⁻¹
    (Aⱼ⁻ᵀ(AⱼᵀP + PAⱼ)Aⱼ⁻¹ = PAⱼ⁻¹ + Aⱼ⁻ᵀP ≺ 0), hence of Aᵢ + μAⱼ⁻¹ for μ = −λ > 0, which would
    make that matrix Hurwitz, but (Aᵢ + μAⱼ⁻¹)Aⱼ v = (AᵢAⱼ − λ)v = 0 for an eigenvector v.  For two
    Hurwitz matrices whose difference has rank one (two regions across one hyperplane) the
    converse holds too (Shorten et al.): no negative real eigenvalue ⇒ a CQLF exists.

    Only eigenvalues that LAPACK returns as real, simple (separated from the others by more than
    ``rtol`` · max |eig|) and below −``rtol`` · max |eig| count, so that round-off cannot create one.

    Returns
    -------
    (i, j, λ) or None
    """
    A = _as_matrices(matrices)
    R = A.shape[0]
    for i in range(R):
        for j in range(R):
            if i == j:
                continue
            ev = np.linalg.eigvals(A[i] @ A[j])
            scale = float(np.max(np.abs(ev)))
            if scale == 0:
                continue
            for lam in ev[(ev.imag == 0) & (ev.real < -rtol * scale)].real:
                others = np.abs(ev - lam)
                if np.sum(others <= rtol * scale) == 1:  # simple (only itself is that close)
                    return i, j, float(lam)
    return None


def _balance(A: np.ndarray) -> np.ndarray:
    """Diagonal scaling d (T = diag(d)) balancing T⁻¹ Aᵢ T for all i at once."""
    _, (scale, _) = sla.matrix_balance(np.sum(np.abs(A), axis=0), permute=False, separate=True)
    scale = np.asarray(scale, dtype=float)
    return 2.0 ** np.round(np.log2(scale))  # powers of two (LAPACK's already are): T⁻¹AT is exact
