"""Hand-built PWAModels for the simulator tests (helpers only; no tests here)."""

from __future__ import annotations

import numpy as np
import scipy.linalg

from pwlreduce.runtime import PWAModel


def pwa(M, N, S_z, S_phi=None, *, omega=1.0, ros=None, jumps=None, L=None, K=None, names=None):
    """A PWAModel from stacked region matrices (identity lift by default)."""
    M = np.asarray(M, float)
    if M.ndim == 2:
        M = M[None]
    R, n, _ = M.shape
    N = np.asarray(N, float)
    if N.ndim == 2:
        N = N[None]
    nb = N.shape[2]
    S_z = np.asarray(S_z, float).reshape(-1, n)
    m = S_z.shape[0]
    S_phi = np.zeros((m, nb)) if S_phi is None else np.asarray(S_phi, float).reshape(m, nb)
    if ros is None:
        ros = np.arange(2**m) % R
    if jumps is None:
        jumps = np.zeros(m, bool)
    names = tuple(names or (f"z{i}" for i in range(n)))
    return PWAModel(
        omega=omega,
        n_harmonics=(nb - 1) // 2,
        M=M,
        N=N,
        S_z=S_z,
        S_phi=S_phi,
        region_of_signs=np.asarray(ros),
        L=np.stack([np.eye(n)] * R) if L is None else L,
        K=np.zeros((R, n, nb)) if K is None else K,
        jumps=np.asarray(jumps, bool),
        state_names=names,
        output_names=names,
    )


def continuous_cpwl(M0, N0, U, S_z, S_phi, omega=1.0):
    """A continuous CPWL model with m surfaces and 2^m regions (region index = sign pattern):

        ż = M0 z + N0 φ + Σ_j [s_j ≥ 0] u_j s_j(z, t),   s_j = S_z[j]·z + S_phi[j]·φ,

    i.e. M_r = M0 + Σ_j bit_j(r) u_j S_z[j]ᵀ and N_r = N0 + Σ_j bit_j(r) u_j S_phi[j]ᵀ.
    """
    M0, N0, U = np.asarray(M0, float), np.asarray(N0, float), np.asarray(U, float).reshape(-1, M0.shape[0])
    S_z = np.asarray(S_z, float).reshape(U.shape[0], -1)
    S_phi = np.asarray(S_phi, float).reshape(U.shape[0], -1)
    m = U.shape[0]
    Ms, Ns = [], []
    for r in range(2**m):
        Mr, Nr = M0.copy(), N0.copy()
        for j in range(m):
            if (r >> j) & 1:
                Mr += np.outer(U[j], S_z[j])
                Nr += np.outer(U[j], S_phi[j])
        Ms.append(Mr)
        Ns.append(Nr)
    return pwa(np.stack(Ms), np.stack(Ns), S_z, S_phi, omega=omega, ros=np.arange(2**m))


def linear_solution(rt: PWAModel, r: int, z0, t0, t):
    """Exact solution of region r's affine system (whatever the switching), by expm."""
    G = rt.augmented(r)
    Z0 = np.concatenate([np.asarray(z0, float), rt.phi(t0)])
    t = np.atleast_1d(np.asarray(t, float))
    if t.size <= 64:
        return np.array([(scipy.linalg.expm(G * (ti - t0)) @ Z0)[: rt.n_states] for ti in t])
    # long grids: eigen-decomposition of the augmented matrix (must be diagonalizable)
    lam, V = np.linalg.eig(G)
    assert np.linalg.cond(V) < 1e6
    c = np.linalg.solve(V, Z0)
    return ((np.exp(np.outer(t - t0, lam)) * c) @ V.T).real[:, : rt.n_states]


def bilinear_stiffness_full(omega=1.0, eps=0.01, c=0.1, k=1.0, k_plus=1.0, k_minus=2.0, R=1.0):
    """Eq. (45) by hand: states (x1, x2, y1, y2), region + (index 0) where x1 ≥ 0."""

    def Mk(kk):
        return np.array(
            [
                [0.0, 1.0, 0.0, -1.0],
                [-kk, -c, 0.0, c],
                [0.0, 0.0, 0.0, 1.0 / eps],
                [kk / eps, c / eps, -k / eps, -c / eps],
            ]
        )

    N = np.zeros((4, 3))
    N[2, 1] = -R * omega / eps
    return pwa(
        np.stack([Mk(k_plus), Mk(k_minus)]),
        np.stack([N, N]),
        [[1.0, 0, 0, 0]],
        omega=omega,
        ros=[1, 0],
        names=("x1", "x2", "y1", "y2"),
    )


def random_stable_cpwl(rng: np.random.Generator, n: int, m: int, nh: int, omega: float):
    """A random continuous CPWL model whose regions are all Hurwitz, or None."""
    nb = 1 + 2 * nh
    A = rng.normal(size=(n, n))
    M0 = A - (np.max(np.linalg.eigvals(A).real) + rng.uniform(0.3, 1.5)) * np.eye(n)
    N0 = rng.normal(size=(n, nb))
    U = 0.7 * rng.normal(size=(m, n))
    S_z = rng.normal(size=(m, n))
    S_phi = 0.3 * rng.normal(size=(m, nb))
    rt = continuous_cpwl(M0, N0, U, S_z, S_phi, omega)
    if max(np.max(np.linalg.eigvals(Mr).real) for Mr in rt.M) > -0.05:
        return None
    return rt
