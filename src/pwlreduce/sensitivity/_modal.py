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

from dataclasses import dataclass

import numpy as np

#: cond(V) above which a region's exponentials are not taken from its modal form (the modal
#: formulas lose about cond(V) · eps relative)
COND_MAX = 1e5
#: below this |λ_i − μ_j| τ the divided difference F_ij is its series (τ e^{μ_j τ} φ₁(x))
SERIES_BELOW = 0.1
#: the terms of φ₁(x) = (e^x − 1)/x = Σ x^k / (k + 1)! kept (error < 0.1^10/11! below SERIES_BELOW)
_PHI1 = 1.0 / np.cumprod(np.arange(1.0, 11.0))  # 1/1!, 1/2!, …, 1/10!


@dataclass(frozen=True)
class Modes:
    """One region's modal form: M = V diag(λ) V⁻¹, the particular solution P (n, nb) and the
    augmented G's eigenvalues μ = (λ, ν) and inverse eigenvector matrix W⁻¹ (n + nb, n + nb)."""

    lam: np.ndarray
    V: np.ndarray
    Vi: np.ndarray
    P: np.ndarray
    mu: np.ndarray
    Wi: np.ndarray
    U: np.ndarray
    Ui: np.ndarray
    nu: np.ndarray


class ModalForms:
    """The modal forms of a runtime form's regions, made on first use (None: no modal form).

    Parameters
    ----------
    M : ndarray, shape (R, n, n)
    N : ndarray, shape (R, n, nb)
    Lambda : ndarray, shape (nb, nb)
        ΩΛ, the forcing basis' generator (dφ/dt = ΩΛ φ).
    """

    def __init__(self, M: np.ndarray, N: np.ndarray, Lambda: np.ndarray):
        self.M, self.N = M, N
        self.nu, self.U = np.linalg.eig(Lambda)  # (a normal matrix: U is unitary up to scaling)
        self.Ui = np.linalg.inv(self.U)
        self._got: dict[int, Modes | None] = {}

    def get(self, r: int) -> Modes | None:
        if r not in self._got:
            self._got[r] = self._make(r)
        return self._got[r]

    def _make(self, r: int) -> Modes | None:
        M, N, nu, U, Ui = self.M[r], self.N[r], self.nu, self.U, self.Ui
        lam, V = np.linalg.eig(M)
        if not (np.all(np.isfinite(lam)) and np.all(np.isfinite(V))) or np.linalg.cond(V) > COND_MAX:
            return None
        Vi = np.linalg.inv(V)
        den = lam[:, None] - nu[None, :]
        size = max(1.0, float(np.max(np.abs(lam), initial=0.0)), float(np.max(np.abs(nu), initial=0.0)))
        if den.size and float(np.min(np.abs(den))) <= 1e-9 * size:
            return None  # (a mode at a forcing frequency: no periodic particular solution)
        P = (V @ (-(Vi @ N @ U) / den) @ Ui).real
        n, nb = M.shape[0], nu.size
        Wi = np.zeros((n + nb, n + nb), dtype=complex)
        Wi[:n, :n] = Vi
        Wi[:n, n:] = -Vi @ P
        Wi[n:, n:] = Ui
        return Modes(lam, V, Vi, P, np.concatenate([lam, nu]), Wi, U, Ui, nu)


def divided_differences(lam: np.ndarray, mu: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """F_ij(τ) = ∫₀^τ e^{λ_i (τ−u)} e^{μ_j u} du for every τ: shape (J, n, m)."""
    tau = np.asarray(tau, dtype=float)
    d = lam[:, None] - mu[None, :]
    x = d[None] * tau[:, None, None]
    el = np.exp(lam[None, :, None] * tau[:, None, None])
    em = np.exp(mu[None, None, :] * tau[:, None, None])
    small = np.abs(x) < SERIES_BELOW
    phi1 = np.zeros_like(x)
    for c in _PHI1[::-1]:  # (Horner)
        phi1 = phi1 * x + c
    with np.errstate(divide="ignore", invalid="ignore"):
        far = (el - em) / d[None]
    return np.where(small, tau[:, None, None] * em * phi1, far)


def blocks(md: Modes, B: np.ndarray, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(e^{M τ} (J, n, n), X_p(τ) (J, P, n, n + nb), the z rows of e^{G τ} (J, n, n + nb)) at the
    times τ (J,), for the blocks B (P, n, n + nb) = [M'_p, N'_p] (see the module)."""
    tau = np.asarray(tau, dtype=float)
    n = md.V.shape[0]
    BW = np.concatenate([B[:, :, :n] @ md.V, (B[:, :, :n] @ md.P + B[:, :, n:]) @ md.U], axis=2)
    C = md.Vi @ BW  # (P, n, m): V⁻¹ B_p W
    F = divided_differences(md.lam, md.mu, tau)  # (J, n, m)
    X = (md.V @ (C[None] * F[:, None]) @ md.Wi).real
    E = ((md.V[None] * np.exp(np.outer(tau, md.lam))[:, None, :]) @ md.Vi).real
    eL = ((md.U[None] * np.exp(np.outer(tau, md.nu))[:, None, :]) @ md.Ui).real
    Gz = np.concatenate([E, md.P @ eL - E @ md.P], axis=2)
    return E, X, Gz
