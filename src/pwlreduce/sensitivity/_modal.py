"""The exponentials of the forward sensitivity systems in the regions' modal form.

Region r's sensitivity system (see :class:`._orbit._Propagated`) is block triangular, and its
exponential over τ holds e^{M τ}, e^{G τ} (G = [[M, N], [0, ΩΛ]], the augmented state (z, φ)) and
the Van Loan blocks

    X_p(τ) = ∫₀^τ e^{M (τ−u)} B_p e^{G u} du,   B_p = [M'_p, N'_p].

With M = V diag(λ) V⁻¹ and G = W diag(μ) W⁻¹ these are (Daleckii–Krein)

    X_p(τ) = V [(V⁻¹ B_p W) ∘ F(τ)] W⁻¹,   F_ij(τ) = ∫₀^τ e^{λ_i (τ−u)} e^{μ_j u} du
           = (e^{λ_i τ} − e^{μ_j τ}) / (λ_i − μ_j)   (τ e^{μ_j τ} φ₁((λ_i − μ_j) τ) near λ_i = μ_j),

and G's eigenvectors are known from M's: W = [[V, P U], [0, U]] with ΩΛ = U diag(ν) U⁻¹ and P the
particular solution of the forcing (M P − P ΩΛ = −N, as the engine's), so that μ = (λ, ν) and
W⁻¹ = [[V⁻¹, −V⁻¹ P], [0, U⁻¹]].  At any number of times this costs a few small products, where
``scipy.linalg.expm`` of the whole block matrix scales and squares every one of them (the full
model's fast modes make ‖M τ‖ large).  A region whose eigenvectors are ill-conditioned
(cond(V) > :data:`COND_MAX`) or whose modes resonate with the forcing has no modal form here: the
callers then take the exponential.
"""

from __future__ import annotations

import numpy as np

from ..engine._kernels import MODE_MODAL

#: cond(V) above which a region's exponentials are not taken from its modal form (the modal
#: formulas lose about cond(V) · eps relative)
COND_MAX = 1e5
#: below this |λ_i − μ_j| τ the divided difference F_ij is its series (τ e^{μ_j τ} φ₁(x))
SERIES_BELOW = 0.1
#: the terms of φ₁(x) = (e^x − 1)/x = Σ x^k / (k + 1)! kept (error < 0.1^10/11! below SERIES_BELOW)
_PHI1 = 1.0 / np.cumprod(np.arange(1.0, 11.0))  # 1/1!, 1/2!, …, 1/10!


def forcing_modes(omega: float, n_harmonics: int) -> tuple[np.ndarray, np.ndarray]:
    """(ν (nb,), U (nb, nb)) with ΩΛ = U diag(ν) Uᴴ, U unitary: the forcing basis
    (1, cos Ωt, sin Ωt, …, sin KΩt) has ν = 0 and ±i hΩ, with the eigenvectors (e_cos ∓ i e_sin)/√2
    of each harmonic's rotation block (:func:`pwlreduce.system.forcing.derivative_matrix`)."""
    nb = 1 + 2 * n_harmonics
    nu = np.zeros(nb, dtype=complex)
    U = np.zeros((nb, nb), dtype=complex)
    U[0, 0] = 1.0
    for h in range(1, n_harmonics + 1):
        c, sn = 2 * h - 1, 2 * h
        nu[c], nu[sn] = 1j * h * omega, -1j * h * omega
        U[c, c], U[sn, c] = 1 / np.sqrt(2), -1j / np.sqrt(2)
        U[c, sn], U[sn, sn] = 1 / np.sqrt(2), 1j / np.sqrt(2)
    return nu, U


def divided_differences(lam: np.ndarray, mu: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """F_ij(τ) = ∫₀^τ e^{λ_i (τ−u)} e^{μ_j u} du for each job: λ (J, a), μ (J, b), τ (J,);
    shape (J, a, b) (for the sensitivities' X_p, λ the region's eigenvalues and μ the augmented
    G's, whose first a are λ; for the adjoint's weights the other way round)."""
    d = lam[:, :, None] - mu[:, None, :]
    em = np.exp(tau[:, None] * mu)[:, None, :]
    with np.errstate(divide="ignore", invalid="ignore"):
        F = (np.exp(tau[:, None] * lam)[:, :, None] - em) / d
    # (near λ_i = μ_j, as on the diagonal of the (λ, λ) block or over a short τ: the series)
    x = d * tau[:, None, None]
    phi1 = np.full_like(x, _PHI1[-1])
    for c in _PHI1[-2::-1]:  # (Horner)
        phi1 = phi1 * x + c
    F = np.where(np.abs(x) < SERIES_BELOW, tau[:, None, None] * em * phi1, F)
    return F


def is_modal(data, regions: np.ndarray) -> bool:
    """Whether every one of ``regions`` has a modal form accurate enough here (see the module)."""
    return bool(np.all(data.mode[regions] == MODE_MODAL) and np.all(data.cond[regions] <= COND_MAX))


def _augmented_inverse(Vi: np.ndarray, P: np.ndarray, Ui: np.ndarray) -> np.ndarray:
    """W⁻¹ = [[V⁻¹, −V⁻¹ P], [0, Uᴴ]] of G = W diag(λ, ν) W⁻¹ for each job, (J, n + nb, n + nb)."""
    J, n = Vi.shape[:2]
    nb = Ui.shape[0]
    Wi = np.zeros((J, n + nb, n + nb), dtype=complex)
    Wi[:, :n, :n] = Vi
    Wi[:, :n, n:] = -Vi @ P
    Wi[:, n:, n:] = Ui
    return Wi


def _modes(data, nu: np.ndarray, regions: np.ndarray, tau) -> tuple:
    """(τ (J,), λ (J, n), V, V⁻¹, P, μ = (λ, ν) (J, n + nb)) of the jobs' regions: M's modes and
    the augmented G's (see the module)."""
    tau = np.asarray(tau, dtype=float)
    lam, V, Vi, P = data.lam[regions], data.V[regions], data.Vinv[regions], data.P[regions]
    mu = np.concatenate([lam, np.broadcast_to(nu, (lam.shape[0], nu.size))], axis=1)
    return tau, lam, V, Vi, P, mu


def state_exponentials(data, regions: np.ndarray, tau: np.ndarray) -> np.ndarray | None:
    """e^{M τ} (J, n, n) = V diag(e^{λ τ}) V⁻¹ in the regions ``regions`` (J,) over the times τ
    (J,); None if one of the regions has no modal form here (:func:`is_modal`)."""
    if not is_modal(data, regions):
        return None
    tau = np.asarray(tau, dtype=float)
    V, Vi = data.V[regions], data.Vinv[regions]
    return ((V * np.exp(tau[:, None] * data.lam[regions])[:, None, :]) @ Vi).real


def adjoint_integrals(data, nu: np.ndarray, U: np.ndarray, regions: np.ndarray, tau: np.ndarray,
                      Z: np.ndarray, lam: np.ndarray) -> np.ndarray | None:  # fmt: skip
    """∫₀^τ e^{G (τ−u)} Z λᵀ e^{M u} du (J, n + nb, n) for jobs in the regions ``regions`` (J,)
    over τ (J,), with Z (J, n + nb) the augmented state (z, φ) at a piece's start and λ (J, n) the
    adjoint at its end: the weights of the adjoint's gradient (the upper-right block of the Van
    Loan exponential of [[G, Z λᵀ], [0, M]]).  With G = W diag(μ) W⁻¹ and M = V diag(λ) V⁻¹ it is
    W [(W⁻¹ Z)(Vᵀ λ)ᵀ ∘ F'] V⁻¹, F'_ij = ∫₀^τ e^{μ_i (τ−u)} e^{λ_j u} du; None if one of the
    regions has no modal form here."""
    if not is_modal(data, regions):
        return None
    tau, ev, V, Vi, P, mu = _modes(data, nu, regions, tau)
    J, n = ev.shape
    nb = nu.size
    a = np.einsum("jab,jb->ja", _augmented_inverse(Vi, P, U.conj().T), Z)  # W⁻¹ Z
    b = np.einsum("jba,jb->ja", V, lam)  # Vᵀ λ
    F = divided_differences(mu, ev, tau)  # (J, m, n)
    Y = (a[:, :, None] * b[:, None, :]) * F
    # W Y V⁻¹, W = [[V, P U], [0, U]]
    top = V @ Y[:, :n] + (P @ U) @ Y[:, n:]
    out = np.concatenate([top, np.broadcast_to(U, (J, nb, nb)) @ Y[:, n:]], axis=1) @ Vi
    return out.real


def exponentials(data, nu: np.ndarray, U: np.ndarray, regions: np.ndarray, B: np.ndarray, tau: np.ndarray):
    """(e^{M τ} (J, n, n), X_p(τ) (J, P, n, n + nb), the z rows of e^{G τ} (J, n, n + nb)) for jobs
    in the regions ``regions`` (J,) over the times τ (J,), with B (J, P, n, n + nb) = [M'_p, N'_p]
    of each job's region (see the module), from the engine's region data ``data``
    (``ExactRun.data``) and the forcing modes (ν, U) (:func:`forcing_modes`); None if one of the
    regions is not modal there or has cond(V) > :data:`COND_MAX`."""
    if not is_modal(data, regions):
        return None
    # G = W diag(μ) W⁻¹: μ = (λ, ν), W = [[V, P U], [0, U]], W⁻¹ = [[V⁻¹, −V⁻¹ P], [0, Uᴴ]]
    tau, lam, V, Vi, P, mu = _modes(data, nu, regions, tau)
    n = lam.shape[1]
    Ui = U.conj().T
    Wi = _augmented_inverse(Vi, P, Ui)
    BM = B[..., :n]
    BW = np.concatenate([BM @ V[:, None], (BM @ P[:, None] + B[..., n:]) @ U], axis=3)
    C = Vi[:, None] @ BW  # (J, P, n, m): V⁻¹ B_p W
    F = divided_differences(lam, mu, tau)
    X = (V[:, None] @ (C * F[:, None]) @ Wi[:, None]).real
    E = state_exponentials(data, regions, tau)
    eL = ((U * np.exp(tau[:, None] * nu)[:, None, :]) @ Ui).real
    Gz = np.concatenate([E, P @ eL - E @ P], axis=2)
    return E, X, Gz
