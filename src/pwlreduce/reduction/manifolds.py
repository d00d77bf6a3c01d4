"""Critical and slow half-manifolds of each linear region, numerically.

In one region every manifold is affine in x with periodic time dependence, y = H x + V φ(t)
(:class:`AffineManifold`).  Inserting it into the invariance equation (13),

    ε (∂h/∂t + ∂h/∂x f) = g,     f = A x + B y + R1 φ,   g = C x + D y + R2 φ,

splits into a matrix equation for H and one for V (∂φ/∂t = ΩΛφ):

    ε H (A + B H) = C + D H,                       (x terms)
    ε (V ΩΛ + H (B V + R1)) = D V + R2.             (φ terms)

With every block a polynomial in ε these are solved order by order (the ε^0 terms give the critical
manifold, Eq. 61; the ε^1 terms give Eq. 15; the ε^k terms one linear solve with D0 each), or exactly:
the x-equation is a non-symmetric algebraic Riccati equation solved by Newton's method started at
the critical manifold, and the φ-equation then is a Sylvester equation.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from .._util import number_dtype, positive_float
from ..errors import ConvergenceError, DimensionError, NonFiniteError, ParameterError
from ..system.cpwl import CPWLSystem, LinearRegion
from ..system.forcing import OmegaPolynomial, basis, derivative_matrix

__all__ = [
    "AffineManifold",
    "critical_manifold",
    "slow_manifold_terms",
    "slow_manifold",
    "region_manifold",
    "ManifoldFamily",
    "manifold_family",
    "invariance_residual",
    "critical_continuity_gap",
    "parse_order",
]


def parse_order(order) -> int | str:
    """Validate an order argument: a non-negative integer or ``"exact"``."""
    if isinstance(order, str):
        if order == "exact":
            return order
        try:
            order = int(order)
        except ValueError:
            raise ParameterError(f"argument 'order' must be a non-negative integer or 'exact', got {order!r}") from None
    if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or order < 0:
        raise ParameterError(f"argument 'order' must be a non-negative integer or 'exact', got {order!r}")
    return int(order)


@dataclass(frozen=True, eq=False)
class AffineManifold:
    """The graph y = H x + V φ(t) of one region.

    Attributes
    ----------
    H : ndarray, shape (f, s)
    V : ndarray, shape (f, 1 + 2K)
    omega : float
    side : str
        The region's label: ``"plus"`` or ``"minus"``, or a sign pattern of a
        :class:`~pwlreduce.system.hinge.HingeSystem` (``"+-"``).
    order : int or str
        Asymptotic order in ε, or ``"exact"``.
    """

    H: np.ndarray
    V: np.ndarray
    omega: float
    side: str
    order: int | str

    def __post_init__(self):
        # (non-finite H or V are kept: the checks downstream say where they come from)
        H = _array_arg("H", self.H, "a matrix of shape (f, s)", finite=False)
        V = _array_arg("V", self.V, "a matrix of shape (f, 1 + 2K)", finite=False)
        if H.ndim != 2:
            raise DimensionError(f"AffineManifold: argument 'H' must be a matrix of shape (f, s), got shape {H.shape}")
        if V.ndim != 2 or V.shape[0] != H.shape[0] or V.shape[1] % 2 != 1:
            raise DimensionError(
                f"AffineManifold: argument 'V' must be a matrix of shape ({H.shape[0]}, 1 + 2K) (H has {H.shape[0]} "
                f"rows), got shape {V.shape}"
            )
        if not isinstance(self.side, str):
            raise ParameterError(f"AffineManifold: argument 'side' must be a region label (str), got {self.side!r}")
        object.__setattr__(self, "H", H)
        object.__setattr__(self, "V", V)
        object.__setattr__(self, "omega", positive_float("AffineManifold", "omega", self.omega))
        object.__setattr__(self, "order", parse_order(self.order))

    @property
    def n_harmonics(self) -> int:
        return (self.V.shape[1] - 1) // 2

    def __call__(self, x, t) -> np.ndarray:
        """y at slow state x (shape (s,) or (n_t, s)) and time t (scalar or (n_t,)).

        Raises
        ------
        DimensionError
            For an x that is not s numbers (or rows of s numbers), or a t that is not a number or
            a vector (of the n_t times of the rows of x).
        NonFiniteError
            For NaN or infinite entries of x or t.
        """
        s = self.H.shape[1]
        x = _array_arg("x", x, f"a slow state of {s} numbers, shape ({s},) or (n_t, {s})")
        t = _array_arg("t", t, "a time or a vector of times, shape (n_t,)")
        if x.ndim not in (1, 2) or x.shape[-1] != s:
            raise DimensionError(
                f"AffineManifold: argument 'x' must be a slow state of {s} numbers, shape ({s},) or (n_t, {s}); "
                f"got shape {x.shape}"
            )
        if t.ndim > 1 or (t.ndim == 1 and x.ndim == 2 and t.shape[0] != x.shape[0]):
            rows = f" of the {x.shape[0]} rows of x" if x.ndim == 2 else ""
            raise DimensionError(
                f"AffineManifold: argument 't' must be a time or a vector of the times{rows}; got shape {t.shape}"
            )
        return x @ self.H.T + basis(t, self.omega, self.n_harmonics) @ self.V.T


def _array_arg(name: str, value, expected: str, finite: bool = True) -> np.ndarray:
    """``value`` as a float array (complex for a builder's complex step; finite unless ``finite``
    is False), or an error naming the argument of AffineManifold."""
    try:
        arr = np.asarray(value, dtype=number_dtype(value)) if value is not None else None
    except (TypeError, ValueError):
        arr = None
    if arr is None:
        raise DimensionError(f"AffineManifold: argument '{name}' must be {expected}, got {value!r}")
    if finite and not np.all(np.isfinite(arr)):
        raise NonFiniteError(f"AffineManifold: argument '{name}' has NaN or infinite entries")
    return arr


#: Ω-independent parts of the slow manifolds (the blocks' ε-coefficients, the LU of D0 and the H
#: series), per region: a frequency sweep of a ROM computes them once
_H_SERIES: weakref.WeakKeyDictionary[LinearRegion, dict] = weakref.WeakKeyDictionary()


def _region_of(system, side) -> LinearRegion:
    """The region ``side`` of a system (anything with ``region(label)``) or a LinearRegion itself."""
    if isinstance(system, LinearRegion):
        return system
    region = getattr(system, "region", None)
    if region is None:
        raise ParameterError(
            f"argument 'system' must be a CPWLSystem, a HingeSystem or a LinearRegion, got {type(system).__name__}"
        )
    return region(side)


def _h_series(region: LinearRegion, order: int):
    """(blocks (A_k, B_k, C_k, D_k) for k ≤ order, LU of D0, [H_0 … H_order]) — independent of Ω.

    The ε^k coefficient of the invariance equation for H (Eq. 15 for k = 1):
    D0 H_k = [H (A + B H)]_{k-1} − C_k − Σ_{j=1..k} D_j H_{k-j}.
    """
    per = _H_SERIES.setdefault(region, {})
    got = per.get(order)
    if got is not None:
        return got
    blocks = [region.blocks(k) for k in range(order + 1)]
    lu = sla.lu_factor(blocks[0][3])
    H = [-sla.lu_solve(lu, blocks[0][2])]  # Eq. (61)
    for k in range(1, order + 1):
        rhs = -blocks[k][2].copy()
        for j in range(1, k + 1):
            rhs = rhs - blocks[j][3] @ H[k - j]
        for a in range(k):
            for b in range(k - a):
                Ab, Bb = blocks[b][0], blocks[b][1]
                c = k - 1 - a - b
                if c == 0:
                    rhs = rhs + H[a] @ Ab
                rhs = rhs + H[a] @ Bb @ H[c]
        H.append(sla.lu_solve(lu, rhs))
    got = per[order] = (blocks, lu, H)
    return got


def slow_manifold_terms(system, side: str, order: int | str, omega: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """The terms (H_j, V_j), j = 0..order, of h_s = Σ ε^j (H_j x + V_j φ) (Eq. 14).

    The ε^k coefficient of the invariance equation gives D0 H_k and D0 V_k in terms of the lower
    orders (for k = 1 this is Eq. 15):

        D0 H_k = [H (A + B H)]_{k-1} − C_k − Σ_{j=1..k} D_j H_{k-j}
        D0 V_k = [V ΩΛ + H (B V + R1)]_{k-1} − R2_k − Σ_{j=1..k} D_j V_{k-j}

    where [·]_{k-1} is the ε^{k-1} coefficient of the product.  The H_k do not depend on Ω and
    are computed once per system (:func:`_h_series`); only the V_k are solved per Ω.

    Parameters
    ----------
    system : CPWLSystem, HingeSystem or LinearRegion
    side : str
        The region: ``"plus"``/``"minus"``, or a HingeSystem's sign pattern (ignored for a LinearRegion).

    Returns
    -------
    list of (H_j (f, s), V_j (f, 1 + 2K))
    """
    region = _region_of(system, side)
    order = parse_order(order)
    if isinstance(order, str):  # "exact"
        raise ParameterError("slow_manifold_terms: the exact manifold has no terms; use slow_manifold(order='exact')")
    blocks, lu, H = _h_series(region, order)
    s = region.n_slow
    R = [region.forcing.eps_coefficient(k, omega) for k in range(order + 1)]
    R1, R2 = [Rk[:s] for Rk in R], [Rk[s:] for Rk in R]
    lam = omega * derivative_matrix(region.forcing.n_harmonics)
    V = [-sla.lu_solve(lu, R2[0])]
    for k in range(1, order + 1):
        rhs_V = -R2[k].copy()
        for j in range(1, k + 1):
            rhs_V = rhs_V - blocks[j][3] @ V[k - j]
        # ε^{k-1} coefficient of V ΩΛ + H (B V + R1)
        rhs_V = rhs_V + V[k - 1] @ lam
        for a in range(k):
            for b in range(k - a):
                c = k - 1 - a - b
                if c == 0:
                    rhs_V = rhs_V + H[a] @ R1[b]
                rhs_V = rhs_V + H[a] @ blocks[b][1] @ V[c]
        V.append(sla.lu_solve(lu, rhs_V))
    return list(zip(H, V))


def _sylvester(a: np.ndarray, b: np.ndarray, q: np.ndarray) -> np.ndarray:
    """X with a X + X b = q: Bartels–Stewart (scipy) for real arrays; for complex ones (a builder's
    complex step) one LU solve of the Kronecker form, whose real part is the real solve's and whose
    imaginary part is carried analytically (a complex Schur form would mix the real part's
    round-off into the imaginary part wherever a or b has complex eigenvalues)."""
    if not (np.iscomplexobj(a) or np.iscomplexobj(b) or np.iscomplexobj(q)):
        return sla.solve_sylvester(a, b, q)
    n, m = q.shape
    K = np.kron(np.eye(m), a) + np.kron(b.T, np.eye(n))
    return np.linalg.solve(K, q.reshape(-1, order="F")).reshape(n, m, order="F")


def _exact_H(region: LinearRegion, A, B, C, D, tol: float, max_iter: int) -> np.ndarray:
    eps = region.eps
    # start from the first-order series, well inside Newton's basin for small ε
    _, _, Hs = _h_series(region, 1)
    H = Hs[0] + eps * Hs[1]
    scale = max(float(np.linalg.norm(C)), float(np.linalg.norm(D)), 1.0)
    for _ in range(max_iter):
        F = eps * H @ (A + B @ H) - C - D @ H
        if np.linalg.norm(F) <= tol * scale:
            break
        # derivative of F in direction Δ: (ε H B − D) Δ + Δ ε (A + B H)
        delta = _sylvester(eps * H @ B - D, eps * (A + B @ H), -F)
        H = H + delta
    else:
        raise ConvergenceError(
            f"exact slow manifold of region {region.label}: Newton's method on the Riccati equation did not converge "
            f"in {max_iter} iterations (residual {np.linalg.norm(F):.2e}); ε = {eps:g} may be too large for a slow manifold"
        )
    return H


def _exact_manifold(region: LinearRegion, omega: float, tol: float = 1e-13, max_iter: int = 50):
    """Exact linear slow manifold: Newton on ε H (A + B H) = C + D H (Ω-independent, once per
    region), then a Sylvester solve for V at Ω."""
    eps = region.eps
    A, B, C, D = region.blocks()
    R = region.forcing.matrix(eps, omega)
    s = region.n_slow
    R1, R2 = R[:s], R[s:]
    per = _H_SERIES.setdefault(region, {})
    H = per.get("exact")
    if H is None:
        H = per["exact"] = _exact_H(region, A, B, C, D, tol, max_iter)
    lam = omega * derivative_matrix(region.forcing.n_harmonics)
    # (D − ε H B) V − V ε ΩΛ = ε H R1 − R2
    V = _sylvester(D - eps * H @ B, -eps * lam, eps * H @ R1 - R2)
    return H, V


def slow_manifold(system, side: str, order=1, omega: float = 1.0) -> AffineManifold:
    """Slow half-manifold of one region at the system's ε.

    Parameters
    ----------
    system : CPWLSystem or HingeSystem
    side : str
        ``"plus"``/``"minus"``, or a HingeSystem's sign pattern (e.g. ``"+-"``).
    order : int or "exact"
        0 is the critical manifold (Eq. 61), 1 the paper's h_c + ε h_1 (Eq. 19).
    omega : float
        Forcing frequency Ω > 0.

    Raises
    ------
    ParameterError
        For a ``system`` that has no regions, an unknown ``side``, a bad ``order`` or an
        ``omega`` that is not a finite number > 0.
    """
    return region_manifold(_region_of(system, side), order, omega)


def region_manifold(region: LinearRegion, order=1, omega: float = 1.0) -> AffineManifold:
    """Slow manifold of one linear region (see :func:`slow_manifold`).

    Raises
    ------
    ParameterError
        For an order that is not a non-negative integer or ``"exact"``, or an ``omega`` that is
        not a finite number > 0.
    """
    order = parse_order(order)
    omega = positive_float(None, "omega", omega)
    if order == "exact":
        H, V = _exact_manifold(region, omega)
    else:
        terms = slow_manifold_terms(region, region.label, order, omega)
        H = sum(region.eps**j * Hj for j, (Hj, _) in enumerate(terms))
        V = sum(region.eps**j * Vj for j, (_, Vj) in enumerate(terms))
    return AffineManifold(np.asarray(H), np.asarray(V), float(omega), region.label, order)


@dataclass(frozen=True, eq=False)
class ManifoldFamily:
    """The slow manifold of one region at every Ω: y = H x + V(Ω) φ(t).

    H does not depend on Ω and is the one of :func:`region_manifold` (the same value); V(Ω)
    is evaluated from what was derived once per region:

    * an order-N series: V = Σ_k ε^k V_k is linear in the forcing, whose ε^k coefficients are
      polynomials in Ω (with delays, rotated by D(Ωτ)); the recursion of
      :func:`slow_manifold_terms` run on those coefficients gives V(Ω) as an
      :class:`~pwlreduce.system.forcing.OmegaPolynomial` (``V_poly``): a new Ω costs one evaluation,
      no solve;
    * the exact manifold: (D − εHB) V − V εΩΛ = εH R1 − R2 splits per harmonic h into
      (D − εHB + iεΩh) (V_cos + i V_sin) = Q_cos + i Q_sin with Q(Ω) an OmegaPolynomial: one small
      solve per harmonic, no Schur decompositions.

    Both equal :func:`region_manifold`'s V up to round-off (not bit for bit: the sums run in
    another order); ``tests/test_manifolds.py`` holds them to 1e-12.

    Attributes
    ----------
    H : ndarray, shape (f, s)
    V_poly : OmegaPolynomial or None
        V(Ω) of a series manifold (None for the exact one).
    side : str
    order : int or str
    """

    H: np.ndarray
    V_poly: OmegaPolynomial | None
    side: str
    order: int | str
    #: the exact manifold's (D − εHB, Q(Ω), ε) (None for a series)
    sylvester: tuple | None = None

    def V(self, omega: float) -> np.ndarray:
        """V(Ω), shape (f, 1 + 2K)."""
        if self.V_poly is not None:
            return self.V_poly(omega)
        assert self.sylvester is not None
        A, Q_poly, eps = self.sylvester
        Q = Q_poly(omega)
        K = (Q.shape[1] - 1) // 2
        V = np.empty(Q.shape, dtype=number_dtype(A, Q))
        V[:, 0] = np.linalg.solve(A, Q[:, 0])
        if K and np.iscomplexobj(V):
            # a complex step: the real 2f × 2f system per harmonic (cos + i sin would mix in its imaginary part)
            f = A.shape[0]
            for j in range(1, K + 1):
                w = eps * float(omega) * j * np.eye(f)
                big = np.block([[A, -w], [w, A]])
                x = np.linalg.solve(big, np.concatenate([Q[:, 2 * j - 1], Q[:, 2 * j]]))
                V[:, 2 * j - 1], V[:, 2 * j] = x[:f], x[f:]
        elif K:
            h = np.arange(1, K + 1)
            lhs = A[None].astype(complex) + (1j * eps * float(omega) * h)[:, None, None] * np.eye(A.shape[0])
            rhs = (Q[:, 1::2] + 1j * Q[:, 2::2]).T[:, :, None]  # (K, f, 1)
            w = np.linalg.solve(lhs, rhs)[:, :, 0].T  # (f, K)
            V[:, 1::2], V[:, 2::2] = w.real, w.imag
        return V

    def at(self, omega: float) -> AffineManifold:
        """The manifold at Ω."""
        return AffineManifold(self.H, self.V(omega), float(omega), self.side, self.order)


def _v_polynomial(region: LinearRegion, order: int) -> OmegaPolynomial:
    """V(Ω) = Σ_k ε^k V_k of the order-``order`` series as Ω-coefficients (see ManifoldFamily).

    The recursion of :func:`slow_manifold_terms` on polynomials in Ω with matrix coefficients
    (leading axis: the power of Ω), per delayed part of the forcing: every step is a left
    multiplication, a solve with D0 or a right multiplication by Λ, all of which commute with the
    delay rotation.
    """
    blocks, lu, H = _h_series(region, order)
    s, f = region.n_slow, region.n_fast
    nb = region.forcing.n_basis
    lam = derivative_matrix(region.forcing.n_harmonics)

    def solve(X: np.ndarray) -> np.ndarray:  # D0⁻¹ X for every coefficient at once
        P = X.shape[0]
        flat = np.ascontiguousarray(X.transpose(1, 0, 2)).reshape(f, P * nb)
        return sla.lu_solve(lu, flat).reshape(f, P, nb).transpose(1, 0, 2)

    def add(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        if a.shape[0] < b.shape[0]:
            a, b = b, a
        out = a.astype(np.result_type(a, b))
        out[: b.shape[0]] += b
        return out

    parts = []
    for tau, c in region.forcing.parts():

        def R(k: int, c=c) -> np.ndarray:  # (powers of Ω, n, nb): the ε^k coefficient of this part
            return c[k] if k < c.shape[0] else np.zeros((1,) + c.shape[2:], dtype=c.dtype)

        V = [-solve(R(0)[:, s:])]
        for k in range(1, order + 1):
            rhs = -R(k)[:, s:]
            for j in range(1, k + 1):
                rhs = add(rhs, -(blocks[j][3] @ V[k - j]))
            # Ω V_{k-1} Λ: one power of Ω up
            rhs = add(rhs, np.concatenate([np.zeros((1, f, nb), dtype=V[k - 1].dtype), V[k - 1] @ lam]))
            for a in range(k):
                for b in range(k - a):
                    cc = k - 1 - a - b
                    if cc == 0:
                        rhs = add(rhs, H[a] @ R(b)[:, :s])
                    rhs = add(rhs, H[a] @ blocks[b][1] @ V[cc])
            V.append(solve(rhs))
        total = V[0]
        for k in range(1, order + 1):
            total = add(total, region.eps**k * V[k])
        parts.append((tau, total))
    return OmegaPolynomial(tuple(parts))


def manifold_family(region: LinearRegion, order=1) -> ManifoldFamily:
    """The :class:`ManifoldFamily` of one region and order (derived once per region and order)."""
    order = parse_order(order)
    per = _H_SERIES.setdefault(region, {})
    key = ("family", order)
    got = per.get(key)
    if got is not None:
        return got
    if order == "exact":
        eps = region.eps
        A, B, C, D = region.blocks()
        H = per.get("exact")
        if H is None:
            H = per["exact"] = _exact_H(region, A, B, C, D, 1e-13, 50)
        s = region.n_slow
        Q = region.forcing.omega_polynomial(eps=eps).map(lambda R: eps * H @ R[:s] - R[s:])
        got = ManifoldFamily(H, None, region.label, order, (D - eps * H @ B, Q, eps))
    else:
        _, _, Hs = _h_series(region, order)
        # the H of region_manifold, summed the same way (bit for bit)
        H = np.asarray(sum(region.eps**j * Hj for j, Hj in enumerate(Hs)))
        got = ManifoldFamily(H, _v_polynomial(region, order), region.label, order)
    per[key] = got
    return got


def critical_manifold(system: CPWLSystem, side: str, omega: float = 1.0) -> AffineManifold:
    """h_c± = −(D0±)⁻¹ (C0 x + r2(t)) (Eq. 61)."""
    return slow_manifold(system, side, 0, omega)


def invariance_residual(system, manifold: AffineManifold) -> float:
    """Frobenius norm of the residual of the invariance equation (13) for y = H x + V φ(t).

    O(ε^{N+1}) for the order-N series; round-off for the exact manifold.  ``system``: a
    CPWLSystem or HingeSystem (the manifold's region is ``manifold.side``), or the LinearRegion.
    """
    region = _region_of(system, manifold.side)
    eps = region.eps
    A, B, C, D = region.blocks()
    R = region.forcing.matrix(eps, manifold.omega)
    s = region.n_slow
    H, V = manifold.H, manifold.V
    lam = manifold.omega * derivative_matrix(region.forcing.n_harmonics)
    res_x = eps * H @ (A + B @ H) - C - D @ H
    res_t = eps * (V @ lam + H @ (B @ V + R[:s])) - D @ V - R[s:]
    return float(np.sqrt(np.sum(res_x**2) + np.sum(res_t**2)))


def critical_continuity_gap(system: CPWLSystem, omega: float = 1.0, n_samples: int = 64, seed: int = 0) -> float:
    """Numerical check of Proposition 1: max |h_c⁺ − h_c⁻| over random points of Σ ∩ M_c.

    Points (x, t) are sampled where the critical manifold meets the switching hyperplane, i.e.
    nᵀ(x, h_c⁺(x, t)) = 0, by projecting random slow states onto that affine condition.
    Returns the largest difference relative to the size of h_c there (0 up to round-off when the
    proposition holds).
    """
    rng = np.random.default_rng(seed)
    hp = critical_manifold(system, "plus", omega)
    hm = critical_manifold(system, "minus", omega)
    s = system.n_slow
    nx, ny = system.normal[:s], system.normal[s:]
    a = nx + ny @ hp.H  # switching on the critical manifold: a·x + b·φ(t) = 0
    worst = 0.0
    for _ in range(n_samples):
        t = rng.uniform(0, 2 * np.pi / omega)
        ph = basis(t, omega, system.forcing.n_harmonics)
        b = ny @ hp.V @ ph
        x = rng.normal(size=s)
        if np.dot(a, a) > 0:
            x = x - (a @ x + b) / np.dot(a, a) * a
        elif abs(b) > 1e-12:
            continue  # the critical manifold never meets Σ at this time
        yp, ym = hp(x, t), hm(x, t)
        worst = max(worst, float(np.max(np.abs(yp - ym)) / max(1.0, np.max(np.abs(yp)))))
    return worst
