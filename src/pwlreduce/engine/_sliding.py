"""Sliding models of a Filippov runtime model (private helpers of :mod:`.filippov`).

On a jump surface s_j(z, t) = S_z[j]·z + S_phi[j]·φ(t) = 0, between the regions r⁻ (s_j < 0)
and r⁺ (s_j ≥ 0) selected by the sides of the other surfaces, the fields are
f± = M_{r±} z + N_{r±} φ and their normal components σ± = S_z[j]·f± + S_phi[j]·ΩΛφ.  The
Filippov sliding field is

    F = f⁻ + α (f⁺ − f⁻),      α = σ⁻ / (σ⁻ − σ⁺)  ∈ [0, 1] on the attractive sliding set.

**Constant jump direction.**  When the jump restricted to the surface has rank one,
[M⁺ − M⁻, N⁺ − N⁻] Q = d cᵀ with Q a basis of ker [S_z[j], S_phi[j]] (the surface in (z, φ)),
then f⁺ − f⁻ = d δ(z, t) on the surface and α (f⁺ − f⁻) = −d σ⁻ / (S_z[j]·d), so

    F = P (M⁻ z + N⁻ φ) − d (S_phi[j] ΩΛ φ) / (S_z[j]·d),      P = I − d S_z[j] / (S_z[j]·d),

is *affine* in (z, φ) and leaves s_j exactly invariant.  In the coordinates ξ ∈ R^{n−1} of the
surface, z = U ξ + Z_φ φ(t) (U an orthonormal basis of ker S_z[j], Z_φ = −S_z[j]ᵀ S_phi[j] /
|S_z[j]|²), the sliding motion is an (n−1)-state runtime model (:class:`~pwlreduce.runtime.PWAModel`)
with one region and the switching functions

    0: σ⁻ (its crossing to σ⁻ < 0 ends the sliding, to the − side; α = 0),
    1: σ⁺ (its crossing to σ⁺ > 0 ends the sliding, to the + side; α = 1),
    2…: the other surfaces s_k, k ≠ j (their crossing changes r⁻, r⁺ and so the sliding model),

so the exact simulator propagates it in closed form and locates its exits like any event.  Its
lift is z itself.  The paper's discontinuous ROMs are of this kind (only ẋ2, or one column of B,
jumps).

**General case** (rank ≥ 2, a jump tangent to the surface, or a one-state model): the nonlinear
sliding ODE ż = F(z, t) is integrated by the caller (``solve_ivp`` DOP853 at tight tolerances).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from ..errors import PwlReduceError
from ..runtime.form import PWAModel, RegionSelector
from ._common import _departure_sign, pattern_of
from ._regions import compiled
from .result import Event

__all__ = [
    "SlidingModel",
    "sliding_model",
    "surface_frame",
    "normal_components",
    "filippov_field",
    "filippov_jacobian",
    "SlidingIntersectionError",
    "regions_of",
    "region_with",
    "leave_side",
    "repulsive_start",
    "phi_of",
    "project_on_surface",
    "cross_while_sliding",
    "sliding_lift",
]

#: relative tolerance of the rank decision for the jump restricted to the surface
RANK_RTOL = 1e-11


@dataclass(frozen=True, eq=False)
class SlidingModel:
    """The sliding motion on jump surface ``surface`` for one sign pattern of the other surfaces.

    Attributes
    ----------
    surface : int
        j.
    pattern : int
        Sign pattern of all surfaces with bit j cleared.
    region_minus, region_plus : int
        r⁻ = region_of_pattern(pattern), r⁺ = region_of_pattern(pattern | 1 << j).
    affine : bool
        True when the jump has a constant direction on the surface (the sliding field is affine
        and ``rt`` propagates it exactly); False: the general nonlinear sliding ODE.
    reason : str
        Why the general path is used ("" when affine).
    U : ndarray, shape (n, n − 1)
        Orthonormal basis of ker S_z[j]; ξ = Uᵀ (z − Z_φ φ).
    Zphi : ndarray, shape (n, 1 + 2K)
        z = U ξ + Z_φ φ(t) on the surface.
    direction : ndarray, shape (n,) or None
        d with f⁺ − f⁻ = d δ on the surface (affine case).
    M, N : ndarray, shape (n, n), (n, 1 + 2K), or None
        The affine sliding field F = M z + N φ in the model's coordinates (affine case).
    rt : PWAModel or None
        The ξ-model (affine case): n − 1 states, one region, surfaces (σ⁻, σ⁺, s_k for k in
        ``others``), lift z = U ξ + Z_φ φ.
    others : tuple of int
        The other surfaces, in the order of the ξ-model's surfaces 2, 3, …
    """

    surface: int
    pattern: int
    region_minus: int
    region_plus: int
    affine: bool
    reason: str
    U: np.ndarray
    Zphi: np.ndarray
    direction: np.ndarray | None
    M: np.ndarray | None
    N: np.ndarray | None
    rt: PWAModel | None
    others: tuple[int, ...]


def surface_frame(rt: PWAModel, j: int) -> tuple[np.ndarray, np.ndarray]:
    """(U, Z_φ) of surface j (cached: the ξ coordinates are the same for every sign pattern)."""

    def build():
        a = np.asarray(rt.S_z[j], float)
        U = scipy.linalg.null_space(a[None, :]) if rt.n_states > 1 else np.zeros((1, 0))
        Zphi = -np.outer(a, rt.S_phi[j]) / float(a @ a)
        return np.ascontiguousarray(U), Zphi

    return compiled(rt, ("surface-frame", int(j)), build)


def normal_components(rt: PWAModel, rm: int, rp: int, j: int, z: np.ndarray, t: float):
    """(f⁻, f⁺, σ⁻, σ⁺) at (z, t) for surface j between regions rm and rp."""
    ph = rt.phi(t)
    gt = float(rt.S_phi[j] @ (rt.Lambda @ ph))
    fm = rt.M[rm] @ z + rt.N[rm] @ ph
    fp = rt.M[rp] @ z + rt.N[rp] @ ph
    return fm, fp, float(rt.S_z[j] @ fm) + gt, float(rt.S_z[j] @ fp) + gt


def filippov_field(rt: PWAModel, rm: int, rp: int, j: int, z: np.ndarray, t: float) -> np.ndarray:
    """The Filippov convex combination f⁻ + α (f⁺ − f⁻), α = σ⁻/(σ⁻ − σ⁺), at (z, t)."""
    fm, fp, sm, sp = normal_components(rt, rm, rp, j, z, t)
    den = sm - sp
    alpha = sm / den if den != 0.0 else 0.5
    return fm + alpha * (fp - fm)


def filippov_jacobian(rt: PWAModel, rm: int, rp: int, j: int, z: np.ndarray, t: float) -> np.ndarray:
    """∂F/∂z of the (nonlinear) Filippov sliding field at (z, t), shape (n, n)."""
    fm, fp, sm, sp = normal_components(rt, rm, rp, j, z, t)
    den = sm - sp
    if den == 0.0:
        return 0.5 * (rt.M[rm] + rt.M[rp])
    alpha = sm / den
    gm, gp = rt.S_z[j] @ rt.M[rm], rt.S_z[j] @ rt.M[rp]
    grad_alpha = (sm * gp - sp * gm) / den**2
    return rt.M[rm] + alpha * (rt.M[rp] - rt.M[rm]) + np.outer(fp - fm, grad_alpha)


def _jump_direction(rt: PWAModel, j: int, rm: int, rp: int):
    """(d, reason): the constant jump direction on surface j, or (None, why not)."""
    n = rt.n_states
    if n < 2:
        return None, "a one-state model (the surface is a point)"
    J = np.hstack([rt.M[rp] - rt.M[rm], rt.N[rp] - rt.N[rm]])
    St = np.concatenate([rt.S_z[j], rt.S_phi[j]])
    Q = scipy.linalg.null_space(St[None, :])
    JQ = J @ Q
    scale = max(
        float(np.linalg.norm(np.hstack([rt.M[rm], rt.N[rm]]))),
        float(np.linalg.norm(np.hstack([rt.M[rp], rt.N[rp]]))),
        1e-300,
    )
    u, sv, _ = np.linalg.svd(JQ)
    rank = int(np.sum(sv > RANK_RTOL * scale))
    if rank == 0:
        return None, "the field does not jump on this part of the surface"
    if rank > 1:
        return None, f"the jump f⁺ − f⁻ restricted to the surface has rank {rank} (no constant direction)"
    d = u[:, 0]
    Sd = float(rt.S_z[j] @ d)
    if abs(Sd) <= RANK_RTOL * np.linalg.norm(rt.S_z[j]):
        return None, "the jump direction is tangent to the surface"
    return d, ""


def affine_sliding_field(d, M, N, a, b, Lam) -> tuple[np.ndarray, np.ndarray]:
    """(M_F, N_F), shapes (n, n) and (n, 1 + 2K), of the affine sliding field F = M_F z + N_F φ on
    the surface a·z + b·φ = 0 whose jump f⁺ − f⁻ has the constant direction d: one side's field
    M z + N φ (either side gives the same) minus the part along d that leaves the surface,
    F = P (M z + N φ) − d (b Λ φ)/(a·d) with P = I − d aᵀ/(a·d).  Complex-analytic in its
    arguments (a complex step's arrays pass through)."""
    Sd = a @ d
    P = np.eye(a.size) - np.outer(d, a) / Sd
    return P @ M, P @ N - np.outer(d, b @ Lam) / Sd


def sliding_model(rt: PWAModel, j: int, pattern: int) -> SlidingModel:
    """The (cached) :class:`SlidingModel` of surface j for the sign pattern ``pattern``.

    Parameters
    ----------
    rt : PWAModel
    j : int
        A jump surface.
    pattern : int
        Sign pattern of the surfaces (bit k set where s_k ≥ 0); bit j is ignored.
    """
    pattern = int(pattern) & ~(1 << j)
    return compiled(rt, ("sliding-model", int(j), pattern), lambda: _sliding_model(rt, int(j), pattern))


def _sliding_model(rt: PWAModel, j: int, pattern: int) -> SlidingModel:
    n, m, nb = rt.n_states, rt.n_surfaces, rt.n_basis
    rm = int(rt.region_of_pattern(pattern))
    rp = int(rt.region_of_pattern(pattern | (1 << j)))
    U, Zphi = surface_frame(rt, j)
    others = tuple(k for k in range(m) if k != j)
    d, reason = _jump_direction(rt, j, rm, rp)
    if d is None:
        return SlidingModel(j, pattern, rm, rp, False, reason, U, Zphi, None, None, None, None, others)
    a = rt.S_z[j]
    Lam = rt.Lambda
    MF, NF = affine_sliding_field(d, rt.M[rm], rt.N[rm], a, rt.S_phi[j], Lam)
    A_xi = U.T @ MF @ U
    B_xi = U.T @ (MF @ Zphi + NF - Zphi @ Lam)
    Sz_rows, Sphi_rows, names, elements = [], [], [], []
    for r, label in ((rm, "-"), (rp, "+")):
        g = a @ rt.M[r]
        Sz_rows.append(g @ U)
        Sphi_rows.append(g @ Zphi + a @ rt.N[r] + rt.S_phi[j] @ Lam)
        names.append(f"sigma{label}[{rt.surface_names[j]}]")
        elements.append(rt.surface_elements[j])  # the end of the sliding on surface j
    for k in others:
        Sz_rows.append(rt.S_z[k] @ U)
        Sphi_rows.append(rt.S_z[k] @ Zphi + rt.S_phi[k])
        names.append(rt.surface_names[k])
        elements.append(rt.surface_elements[k])
    ms = len(Sz_rows)
    xi_rt = PWAModel(
        omega=rt.omega,
        n_harmonics=rt.n_harmonics,
        M=A_xi[None],
        N=B_xi[None],
        S_z=np.array(Sz_rows).reshape(ms, n - 1),
        S_phi=np.array(Sphi_rows).reshape(ms, nb),
        region_of_signs=RegionSelector.constant(0),
        L=U[None],
        K=Zphi[None],
        jumps=np.zeros(ms, bool),
        state_names=tuple(f"xi{i}" for i in range(n - 1)),
        output_names=tuple(rt.state_names),
        surface_names=tuple(names),
        region_labels=(f"sliding on {rt.surface_names[j]}",),
        surface_elements=tuple(elements),
    )
    return SlidingModel(j, pattern, rm, rp, True, "", U, Zphi, d, MF, NF, xi_rt, others)


# -- decisions shared by the exact Filippov layer and the scipy reference ----------------------------
class SlidingIntersectionError(PwlReduceError, RuntimeError):
    """A sliding motion reached another jump surface where both sliding fields point into it
    (sliding on the intersection of two jump surfaces, which the Filippov layer does not follow)."""


def regions_of(rt: PWAModel, sigma, j: int) -> tuple[int, int]:
    pat = pattern_of(sigma) & ~(1 << j)
    return int(rt.region_of_pattern(pat)), int(rt.region_of_pattern(pat | (1 << j)))


def region_with(rt: PWAModel, sigma, j: int, side: int) -> int:
    rm, rp = regions_of(rt, sigma, j)
    return rp if side > 0 else rm


def sliding_exit(hit: int | None) -> int | None:
    """How one step of a sliding phase on surface j ended, from its ``hit``: 0 at the end of the
    time span (``None``), −1 or +1 when the state leaves the surface to that side (hit 0 or 1: a
    normal component of the two fields changes sign, Eq. 22), None when it reached another surface
    k = ``others[hit − 2]``, which the driver crosses while sliding."""
    if hit is None:
        return 0
    if hit in (0, 1):
        return -1 if hit == 0 else 1
    return None


class SlidingRecord:
    """The end of a sliding phase, as both Filippov drivers (the exact one and the scipy
    reference) record it; they provide ``rt``, ``intervals`` and ``_add(event)``."""

    rt: PWAModel
    intervals: list[tuple[float, float, int]]

    def _add(self, ev: Event) -> None:  # pragma: no cover - provided by the driver
        raise NotImplementedError

    def _end_sliding(self, t_start: float, t: float, z: np.ndarray, j: int, sigma, side: int):
        """Close the sliding phase on j begun at ``t_start``: its interval and, unless it ends with
        the span (``side`` 0), its ``sliding-end`` event into ``side``; returns (t, z, side)."""
        self.intervals.append((t_start, t, j))
        if side:
            region = region_with(self.rt, sigma, j, side)
            self._add(Event(float(t), z.copy(), j, self.rt.surface_names[j], "sliding-end", -1, region))
        return t, z, side


def leave_side(sm_: float, sp_: float) -> tuple[int, bool]:
    """Side (±1) to leave a jump surface with normal components σ⁻, σ⁺ that are not attractive,
    and whether the point is repulsive (larger normal component rule)."""
    if sm_ < 0.0 < sp_:
        return (1 if sp_ >= -sm_ else -1), True
    if sm_ >= 0.0 and sp_ >= 0.0:
        return 1, False
    return -1, False


def repulsive_start(rt: PWAModel, t0: float, z0: np.ndarray, sigma, noise_rtol: float) -> list[Event]:
    """Apply the repulsive rule to the jump surfaces the start lies on; returns the events."""
    out = []
    ph = rt.phi(t0)
    s = rt.S_z @ z0 + rt.S_phi @ ph
    mag = np.abs(rt.S_z) @ np.abs(z0) + np.abs(rt.S_phi) @ np.abs(ph)
    Z0 = np.concatenate([z0, ph])
    for j in np.flatnonzero((np.abs(s) <= noise_rtol * mag) & rt.jumps).tolist():
        rm, rp = regions_of(rt, sigma, j)
        if _departure_sign(rt, rp, j, Z0) > 0 and _departure_sign(rt, rm, j, Z0) < 0:
            _, _, sm_, sp_ = normal_components(rt, rm, rp, j, z0, t0)
            side = 1 if sp_ >= -sm_ else -1
            sigma[j] = side
            r = region_with(rt, sigma, j, side)
            out.append(Event(float(t0), z0.copy(), j, rt.surface_names[j], "repulsive", -1, r))
    return out


def phi_of(rt: PWAModel, t: float) -> np.ndarray:
    """φ(t) for one time (the arithmetic of :func:`pwlreduce.system.forcing.basis`, without its overhead)."""
    out = np.empty(rt.n_basis)
    out[0] = 1.0
    for h in range(1, rt.n_harmonics + 1):
        a = t * (h * rt.omega)
        out[2 * h - 1] = math.cos(a)
        out[2 * h] = math.sin(a)
    return out


def project_on_surface(rt: PWAModel, j: int, z: np.ndarray, t: float) -> np.ndarray:
    """z moved along S_z[j] onto s_j(z, t) = 0."""
    a = rt.S_z[j]
    s = float(a @ z + rt.S_phi[j] @ phi_of(rt, t))
    return z - a * (s / float(a @ a))


def cross_while_sliding(rt, sm, hit, t, z, sigma, who):
    """Flip the side of surface k = sm.others[hit − 2] during a sliding motion on j.

    Returns (side, extra events, F_before, F_after): side 0 when the sliding goes on under the new
    sign pattern, else the side to leave to (crossing-type fields, or the repulsive rule).
    """
    j = sm.surface
    k = sm.others[hit - 2]
    Fb = filippov_field(rt, sm.region_minus, sm.region_plus, j, z, t)
    sigma[k] = -sigma[k]
    rm, rp = regions_of(rt, sigma, j)
    Fa = filippov_field(rt, rm, rp, j, z, t)
    ph = rt.phi(t)
    gt = float(rt.S_phi[k] @ (rt.Lambda @ ph))
    gb, ga = float(rt.S_z[k] @ Fb) + gt, float(rt.S_z[k] @ Fa) + gt
    if gb * ga < 0.0:
        raise SlidingIntersectionError(
            f"{who}: at t={t:.12g} the sliding motion on {rt.surface_names[j]!r} reaches the jump surface "
            f"{rt.surface_names[k]!r} where the sliding fields on both sides point into it: sliding on the "
            "intersection of two jump surfaces is not supported"
        )
    _, _, sm_, sp_ = normal_components(rt, rm, rp, j, z, t)
    if sm_ > 0.0 > sp_:
        return 0, [], Fb, Fa
    side, repulsive = leave_side(sm_, sp_)
    if side > 0:
        Fa = rt.M[rp] @ z + rt.N[rp] @ ph
    else:
        Fa = rt.M[rm] @ z + rt.N[rm] @ ph
    extra = []
    if repulsive:
        extra.append(Event(float(t), z.copy(), j, rt.surface_names[j], "repulsive", -1, rp if side > 0 else rm))
    return side, extra, Fb, Fa


def sliding_lift(rt: PWAModel, j: int, rm: int, rp: int, z: np.ndarray, t: np.ndarray) -> np.ndarray:
    """(1 − α) lift⁻ + α lift⁺ on a sliding segment, rows of z at times t."""
    ph = rt.phi(t).reshape(len(t), rt.n_basis)
    dph = ph @ rt.Lambda.T
    gt = dph @ rt.S_phi[j]
    sm_ = z @ (rt.S_z[j] @ rt.M[rm]) + ph @ (rt.S_z[j] @ rt.N[rm]) + gt
    sp_ = z @ (rt.S_z[j] @ rt.M[rp]) + ph @ (rt.S_z[j] @ rt.N[rp]) + gt
    den = sm_ - sp_
    alpha = np.clip(np.divide(sm_, den, out=np.full_like(den, 0.5), where=den != 0), 0.0, 1.0)
    ym = z @ rt.L[rm].T + ph @ rt.K[rm].T
    yp = z @ rt.L[rp].T + ph @ rt.K[rp].T
    return ym + alpha[:, None] * (yp - ym)
