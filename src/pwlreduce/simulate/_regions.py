"""Per-region data of the exact simulator, computed once per model and cached.

For each region r of a :class:`~pwlreduce.runtime.PWAModel` this decides between the two
representations of :mod:`._kernels`:

* **modal** — eigen-decomposition M_r = V diag(λ) V⁻¹ and the periodic particular solution
  P_r φ(t) from the Sylvester equation M_r P − P ΩΛ = −N_r, solved harmonic by harmonic (only
  for the harmonics the forcing excites).  Used when cond(V) ≤ ``cond_max`` and every excited
  harmonic h is separated from the spectrum, min_i |λ_i − i h Ω| ≥ ``sep_min`` · scale.
* **ladder** (fallback) — for a defective or nearly defective M_r (cond(V) large) or a forcing in
  resonance with a free mode, where the modal formula would lose the digits it should keep:
  dyadic propagators expm(G h_f 2^{-l}) of the augmented matrix G = PWAModel.augmented(r) with
  h_f = 1/‖G‖₂, and the bounds ‖S̃_j G^p‖₂, μ₂(G) of the certified exclusion.  Exact up to
  round-off as well, but it steps at most h_f at a time and locates events by dyadic bisection,
  so it is slower.

The arrays are stacked over regions so that one compiled kernel serves every model.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from ..errors import ParameterError
from ..runtime import PWAModel

#: number of dyadic levels of the ladder: h_f 2^{-52} is below the resolution of any time
N_LEVELS = 53


@dataclass(frozen=True, eq=False)
class RegionData:
    """Stacked per-region arrays consumed by :func:`._kernels.propagate` (see there)."""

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
    ros: np.ndarray  # (2**m,) int64
    jumps: np.ndarray  # (m,) bool
    omega: float
    nh: int
    tscale: float
    #: per region: why it runs on the ladder ("" for modal)
    reasons: tuple[str, ...]
    cond: np.ndarray  # (R,) cond(V)
    sep: np.ndarray  # (R,) relative separation of the excited harmonics from the spectrum

    @property
    def n_ladder(self) -> int:
        return int(np.sum(self.mode == 1))


def _particular(M: np.ndarray, N: np.ndarray, omega: float, nh: int, lam: np.ndarray, scale: float):
    """P with M P − P ΩΛ = −N, and the relative separation of the excited harmonics."""
    n, nb = N.shape
    P = np.zeros((n, nb))
    sep = np.inf
    if np.any(N[:, 0]):
        sep = min(sep, np.min(np.abs(lam)) / scale)
        if sep > 0:
            P[:, 0] = np.linalg.solve(M, -N[:, 0])
    for h in range(1, nh + 1):
        c, s = 2 * h - 1, 2 * h
        if not (np.any(N[:, c]) or np.any(N[:, s])):
            continue
        w = h * omega
        sep = min(sep, np.min(np.abs(lam - 1j * w)) / scale, np.min(np.abs(lam + 1j * w)) / scale)
        if sep > 0:
            # X = [Pc, Ps]: M X − X Λ_h = −[Nc, Ns] with the block Λ_h = [[0, −w], [w, 0]] of ΩΛ
            X = scipy.linalg.solve_sylvester(M, np.array([[0.0, w], [-w, 0.0]]), -N[:, [c, s]])
            P[:, c], P[:, s] = X[:, 0], X[:, 1]
    return P, sep


def _ladder(G: np.ndarray):
    na = G.shape[0]
    gn = np.linalg.norm(G, 2)
    hf = 1.0 / gn if gn > 0 else 1.0
    LAD = np.empty((N_LEVELS, na, na))
    for lev in range(N_LEVELS):
        LAD[lev] = scipy.linalg.expm(G * (hf * 2.0**-lev))
    mu = max(0.0, float(np.max(np.linalg.eigvalsh(0.5 * (G + G.T)))))
    return LAD, hf, mu


def region_data(rt: PWAModel, cond_max: float = 1e7, sep_min: float = 1e-6, fallback: str = "auto") -> RegionData:
    """The cached :class:`RegionData` of a runtime model for the given fallback options."""
    key = ("pwlreduce.simulate.regions", float(cond_max), float(sep_min), fallback)
    cached = rt._cache.get(key)
    if cached is not None:
        return cached
    R, n, m, nb, nh = rt.n_regions, rt.n_states, rt.n_surfaces, rt.n_basis, rt.n_harmonics
    na = n + nb
    omega = float(rt.omega)
    lam = np.zeros((R, n), complex)
    V = np.zeros((R, n, n), complex)
    Vinv = np.zeros((R, n, n), complex)
    P = np.zeros((R, n, nb))
    mode = np.zeros(R, np.int64)
    conds = np.zeros(R)
    seps = np.full(R, np.inf)
    reasons = []
    rates = [nh * omega]
    for r in range(R):
        Mr, Nr = rt.M[r], rt.N[r]
        reason = ""
        if fallback == "always":
            reason = "fallback='always'"
        try:
            lr, Vr = np.linalg.eig(Mr)
            Vr = Vr / np.linalg.norm(Vr, axis=0)
            cond = float(np.linalg.cond(Vr))
        except np.linalg.LinAlgError:  # pragma: no cover - eig does not fail on finite input
            lr, Vr, cond = np.zeros(n, complex), np.eye(n, dtype=complex), np.inf
        conds[r] = cond
        rates.append(float(np.max(np.abs(lr))) if n else 0.0)
        scale = max(float(np.max(np.abs(lr))) if n else 0.0, nh * omega, 1e-300)
        if not reason and (not np.isfinite(cond) or cond > cond_max):
            reason = f"cond(V) = {cond:.3g} > cond_max = {cond_max:g} (defective or nearly defective M)"
        Pr = np.zeros((n, nb))
        if not reason:
            Pr, sep = _particular(Mr, Nr, omega, nh, lr, scale)
            seps[r] = sep
            if sep < sep_min:
                reason = f"forcing resonant with the spectrum (separation {sep:.3g} < sep_min = {sep_min:g})"
            elif not np.all(np.isfinite(Pr)):
                reason = "particular solution not finite"
        if fallback == "never" and reason:
            raise ParameterError(
                f"Exact(fallback='never'): region {r} ({rt.region_labels[r]}) needs the fallback path: {reason}; "
                "use fallback='auto'"
            )
        if reason:
            mode[r] = 1
        else:
            lam[r], V[r], Vinv[r], P[r] = lr, Vr, np.linalg.inv(Vr), Pr
        reasons.append(reason)
    S_z, S_phi = np.ascontiguousarray(rt.S_z), np.ascontiguousarray(rt.S_phi)
    C = np.einsum("jn,rnk->rjk", S_z.astype(complex), V)
    Gs = S_phi[None, :, :] + np.einsum("jn,rnb->rjb", S_z, P)
    AUG = np.stack([rt.augmented(r) for r in range(R)]) if R else np.zeros((0, na, na))
    n_lad = int(np.sum(mode))
    LAD = np.zeros((R, N_LEVELS if n_lad else 1, na, na))
    hf = np.ones(R)
    mu = np.zeros(R)
    SGp = np.zeros((R, m, 4, na))
    SGn = np.zeros((R, m, 4))
    St = np.hstack([S_z, S_phi])
    for r in range(R):
        if mode[r] != 1:
            continue
        LAD[r], hf[r], mu[r] = _ladder(AUG[r])
        rates.append(1.0 / hf[r])
        Gp = np.eye(na)
        for p in range(4):
            SGp[r, :, p, :] = St @ Gp
            SGn[r, :, p] = np.linalg.norm(SGp[r, :, p, :], axis=1)
            Gp = Gp @ AUG[r]
    rate = max(rates)
    data = RegionData(
        mode=mode,
        lam=lam,
        V=V,
        Vinv=Vinv,
        P=P,
        C=np.ascontiguousarray(C),
        Gs=np.ascontiguousarray(Gs),
        Pn=np.linalg.norm(P, axis=(1, 2)) if R else np.zeros(0),
        LAD=LAD,
        hf=hf,
        SGp=SGp,
        SGn=SGn,
        mu=mu,
        AUG=np.ascontiguousarray(AUG),
        M=np.ascontiguousarray(rt.M),
        N=np.ascontiguousarray(rt.N),
        S_z=S_z,
        S_phi=S_phi,
        Szn=np.linalg.norm(S_z, axis=1),
        Sphin=np.linalg.norm(S_phi, axis=1),
        Stn=np.linalg.norm(St, axis=1),
        ros=np.asarray(rt.region_of_signs, dtype=np.int64),
        jumps=np.asarray(rt.jumps, dtype=np.bool_),
        omega=omega,
        nh=int(nh),
        tscale=1.0 / rate if rate > 0 else 1.0,
        reasons=tuple(reasons),
        cond=conds,
        sep=seps,
    )
    rt._cache[key] = data
    return data
