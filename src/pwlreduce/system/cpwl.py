"""The slow–fast continuous piecewise-linear system of Eqs. (5), (26)–(27).

In each region ± the state z = (x, y) with s slow states x and f fast states y obeys

    ẋ   = A± x + B± y + r1(t)          (rows 0 .. s-1 of K±)
    ε ẏ = C± x + D± y + r2(t)          (rows s .. s+f-1 of K±)

which we store as E ż = K±(ε) z + r(t; ε, Ω) with E = diag(I_s, ε I_f).  Every block is a
polynomial in ε (:class:`~pwlreduce.system.polynomial.EpsPoly`), the forcing a
:class:`~pwlreduce.system.forcing.Forcing`.  The region is + where h(z) = nᵀz ≥ 0 and − otherwise.

Continuity of the vector field on Σ = {nᵀz = 0} means K+ − K− = u nᵀ for some vector u at every
power of ε: the two regions may only differ "along the switching column" (Appendix A).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np

from .._util import MIN_EPS, in_complex_step_build, is_complex, number_dtype, parameter_number, positive_float
from ..errors import (
    ContinuityError,
    DimensionError,
    LargeEpsilonWarning,
    NonFiniteError,
    ParameterError,
    RepellingManifoldWarning,
    SingularFastBlockError,
    SwitchingNormalError,
)
from .forcing import Forcing
from .polynomial import EpsPoly, as_eps_poly

__all__ = ["CPWLSystem", "LinearRegion", "NormalForm", "SIDES", "normal_form_rows", "set_common_fields"]

SIDES = ("plus", "minus")
_SIGN = {"plus": "+", "minus": "-"}

#: relative tolerance of the continuity check (entries of K+ − K− off the switching direction)
CONTINUITY_RTOL = 1e-10
#: largest magnitude of a matrix or forcing entry (products of such entries stay far from overflow)
MAX_ENTRY = 1e100
#: a normal whose largest entry lies outside this band is rescaled by a power of two (:func:`normal_exponent`)
NORMAL_BAND = (1.0 / 16.0, 16.0)


def normal_exponent(normal) -> int:
    """The power of two that normalises a normal: 0 when its largest entry in magnitude lies in
    [1/16, 16], else the k for which 2**k times that entry lies in [1, 2).

    Scaling by 2**k is exact in floating point (``numpy.ldexp``), so an element or a switching
    normal rescaled by it is the same function; the band keeps every normal of a moderate size
    (the unit normals of the shipped models) as given, bit for bit.

    Parameters
    ----------
    normal : ndarray, shape (n,)
        Finite, not zero.

    Returns
    -------
    int
    """
    big = float(np.max(np.abs(normal)))
    if NORMAL_BAND[0] <= big <= NORMAL_BAND[1]:
        return 0
    return 1 - math.frexp(big)[1]  # big = m 2**e with m in [1/2, 1): 2**(1 - e) big in [1, 2)


def _default_names(n_slow: int, n_fast: int) -> tuple[str, ...]:
    return tuple(f"x{i + 1}" for i in range(n_slow)) + tuple(f"y{i + 1}" for i in range(n_fast))


class SlowFastSizes:
    """The sizes of a slow–fast state (x, y): n_fast from ``n_states`` and ``n_slow``."""

    n_slow: int

    @property
    def n_states(self) -> int:  # (overridden by each class: the size of its matrices)
        raise NotImplementedError

    @property
    def n_fast(self) -> int:
        return self.n_states - self.n_slow


class SlowFastNames(SlowFastSizes):
    """The names of the slow states x and the fast states y, the first ``n_slow`` of ``state_names``."""

    state_names: tuple[str, ...]

    @property
    def slow_names(self) -> tuple[str, ...]:
        return self.state_names[: self.n_slow]

    @property
    def fast_names(self) -> tuple[str, ...]:
        return self.state_names[self.n_slow :]


@dataclass(frozen=True, eq=False)
class LinearRegion(SlowFastSizes):
    """One linear region of a slow–fast CPWL system: E ż = K(ε) z + r(t; ε, Ω) (Eq. 27).

    The manifolds of :mod:`pwlreduce.reduction.manifolds` are computed per region; a region of a system
    with offsets (a clearance, :mod:`pwlreduce.system.hinge`) carries its constant term in the forcing's
    constant basis function φ_0 = 1.

    Attributes
    ----------
    n_slow : int
    K : EpsPoly, shape (n, n)
    forcing : Forcing
    eps : float
    label : str
        ``"plus"``/``"minus"`` for the two regions of a :class:`CPWLSystem`, the sign pattern
        (e.g. ``"+-"``) for a region of a :class:`~pwlreduce.system.hinge.HingeSystem`.
    """

    n_slow: int
    K: EpsPoly
    forcing: Forcing
    eps: float
    label: str

    @property
    def n_states(self) -> int:
        return self.K.shape[0]

    def blocks(self, k: int | None = None) -> tuple[np.ndarray, ...]:
        """(A, B, C, D) at the region's ε, or the ε^k coefficients when ``k`` is given."""
        M = self.K(self.eps) if k is None else self.K.term(k)
        s = self.n_slow
        return M[:s, :s], M[:s, s:], M[s:, :s], M[s:, s:]


def state_matrix(owner: str, name: str, value, n_slow) -> EpsPoly:
    """The right-hand side matrix ``name`` (n, n) of a system with ``n_slow`` slow states, as an
    EpsPoly: square, with n_slow ≥ 1 and at least one fast state (DimensionError otherwise)."""
    if not isinstance(n_slow, (int, np.integer)) or n_slow < 1:
        raise DimensionError(f"{owner}: 'n_slow' must be an integer ≥ 1, got {n_slow!r}")
    K = as_eps_poly(value, name)
    n = K.shape[0]
    if K.shape != (n, n):
        raise DimensionError(f"{owner}: '{name}' must be square, got shape {K.shape}")
    if n - n_slow < 1:
        raise DimensionError(f"{owner}: need at least one fast state: n_slow = {n_slow} but the state has {n} entries")
    return K


def warn_if_eps_large(eps: float) -> None:
    """LargeEpsilonWarning for ε ≥ 0.2, where the O(ε) accuracy of the reduction means little."""
    if np.real(eps) >= 0.2:
        warnings.warn(
            f"eps = {eps:g} is not small (≥ 0.2): the slow–fast reduction may be inaccurate",
            LargeEpsilonWarning,
            stacklevel=4,
        )


def check_fast_block(D0: np.ndarray, owner: str, block: str, where: str) -> None:
    """The fast block ``D0`` (f, f) of one region at ε = 0: invertible, or the critical manifold
    (Eq. 61) is not isolated (SingularFastBlockError); Hurwitz, or it repels (RepellingManifoldWarning).
    ``block`` names the block (``"D+"``) and ``where`` the region in the messages.

    A complex block (a builder's complex step, whose real part is the real build's, checked
    there) is not checked again."""
    if np.iscomplexobj(D0):
        return
    f = D0.shape[0]
    rank = np.linalg.matrix_rank(D0)
    if rank < f:
        raise SingularFastBlockError(
            f"{owner}: {block} at ε = 0 is singular in {where} (rank {rank} < {f}): the critical manifold "
            "(Eq. 61) is not isolated there; give a fast block with full rank"
        )
    ev = np.linalg.eigvals(D0)
    if np.any(ev.real >= 0):
        warnings.warn(
            f"the critical manifold of {where} is not attracting: {block} at ε = 0 has eigenvalues "
            f"{np.array2string(ev, precision=4)} with real part ≥ 0",
            RepellingManifoldWarning,
            stacklevel=4,
        )


def set_common_fields(system, owner: str, n: int) -> None:
    """Validate and normalise the fields a CPWLSystem and a HingeSystem share: ``eps`` (a finite
    float > 0), ``state_names`` (default ``x1..xs, y1..yf``), ``params`` (read-only) and an empty
    region cache."""
    if is_complex(system.eps):  # (a builder's complex step in ε)
        try:
            eps = parameter_number(system.eps)
        except (TypeError, ValueError):
            raise ParameterError(f"{owner}: 'eps' must be a positive number, got {system.eps!r}") from None
        if not np.isfinite(eps) or np.real(eps) <= 0:
            raise ParameterError(f"{owner}: 'eps' must be a finite number > 0, got {system.eps!r}")
    else:
        eps = positive_float(owner, "eps", system.eps)
    if np.real(eps) < MIN_EPS:
        raise ParameterError(
            f"{owner}: 'eps' = {np.real(eps):g} is below {MIN_EPS:g}: the fast time scale would be beyond what double "
            "precision separates from the slow one (round-off grows like 1e-16/ε); give ε ≥ 1e-12"
        )
    object.__setattr__(system, "eps", eps)
    names = tuple(system.state_names) or _default_names(system.n_slow, n - system.n_slow)
    if len(names) != n:
        raise DimensionError(f"{owner}: 'state_names' must have {n} entries, got {len(names)}")
    object.__setattr__(system, "state_names", names)
    object.__setattr__(system, "params", MappingProxyType(dict(system.params)))
    object.__setattr__(system, "_regions", {})


def normal_form_rows(n_slow: int, T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """E T E⁻¹ = S0 + ε S1 for a change of coordinates T whose fast rows may mix in slow states.

    The slow part of a fast row of T is multiplied by ε in the scaled form of Eq. (24)/(25).

    Returns
    -------
    S0, S1 : ndarray, shape (n, n)
    """
    s = n_slow
    S0 = np.array(T, dtype=number_dtype(T))
    S1 = np.zeros_like(S0)
    S1[s:, :s] = S0[s:, :s]
    S0[s:, :s] = 0.0
    return S0, S1


@dataclass(frozen=True, eq=False)
class CPWLSystem(SlowFastNames):
    """A slow–fast CPWL system with one switching hyperplane.

    Use :meth:`from_blocks` or :meth:`from_regions` rather than the raw constructor.

    Parameters
    ----------
    n_slow : int
        s ≥ 1.
    K_plus, K_minus : EpsPoly, shape (n, n)
        [[A±, B±], [C±, D±]] as polynomials in ε, n = s + f.
    forcing : Forcing
        r(t) = (r1, r2) on all n rows.
    normal : ndarray, shape (n,)
        Switching normal: region + where nᵀz ≥ 0.
    eps : float
        ε > 0.
    state_names : tuple of str, optional
        Default ``x1..xs, y1..yf``.
    params : mapping, optional
        Parameter values the system was built from (for reports).
    name : str, optional
    """

    n_slow: int
    K_plus: EpsPoly
    K_minus: EpsPoly
    forcing: Forcing
    normal: np.ndarray
    eps: float
    state_names: tuple[str, ...] = ()
    params: Mapping[str, float] = field(default_factory=dict)
    name: str = "system"

    # -- construction -------------------------------------------------------------------------
    def __post_init__(self):
        Kp = state_matrix("CPWLSystem", "K_plus", self.K_plus, self.n_slow)
        n = Kp.shape[0]
        Km = as_eps_poly(self.K_minus, "K_minus", (n, n))
        object.__setattr__(self, "K_plus", Kp)
        object.__setattr__(self, "K_minus", Km)
        if not isinstance(self.forcing, Forcing):
            raise ParameterError("CPWLSystem: 'forcing' must be a pwlreduce.Forcing")
        if self.forcing.n_states != n:
            raise DimensionError(f"CPWLSystem: 'forcing' must act on {n} states, it acts on {self.forcing.n_states}")
        nrm = np.array(self.normal, dtype=number_dtype(self.normal)).reshape(-1)
        if nrm.shape != (n,):
            raise DimensionError(f"CPWLSystem: 'normal' must have shape ({n},), got {np.shape(self.normal)}")
        if not np.all(np.isfinite(nrm)):
            raise NonFiniteError("CPWLSystem: 'normal' has NaN or infinite entries")
        if not np.any(nrm):
            raise SwitchingNormalError("CPWLSystem: the switching normal 'normal' is zero; expected a nonzero vector")
        k = normal_exponent(nrm)  # (only its direction matters: normalised exactly, as an Element's)
        if k:
            nrm = np.ldexp(nrm, k)
        nrm.setflags(write=False)
        object.__setattr__(self, "normal", nrm)
        set_common_fields(self, "CPWLSystem", n)
        if in_complex_step_build():  # (a complex step's rebuild: the real build passed these checks)
            return
        self._check_magnitudes()
        self._check_continuity()
        self._check_fast_blocks()

    @classmethod
    def from_blocks(cls, A, B, C, D, normal, eps: float, forcing: Forcing | None = None, **kwargs) -> CPWLSystem:
        """Build from the blocks of Eq. (27).

        Parameters
        ----------
        A, B, C, D : array_like, list of arrays, EpsPoly, or a pair ``(plus, minus)`` of those
            A (s, s), B (s, f), C (f, s), D (f, f).  A single value is shared by both regions; a
            list ``[M0, M1, ...]`` is the polynomial M0 + ε M1 + ….
        normal : array_like, shape (s + f,)
        eps : float
        forcing : Forcing, optional
            Zero forcing by default.
        **kwargs
            ``state_names``, ``params``, ``name``.
        """

        def pair(value, name):
            if isinstance(value, tuple) and len(value) == 2:
                return value
            return value, value

        Ap, Am = pair(A, "A")
        Bp, Bm = pair(B, "B")
        Cp, Cm = pair(C, "C")
        Dp, Dm = pair(D, "D")
        A0 = as_eps_poly(Ap, "A")
        s = A0.shape[0]
        if A0.shape != (s, s):
            raise DimensionError(f"from_blocks: argument 'A' must be square (s, s), got {A0.shape}")
        D0 = as_eps_poly(Dp, "D_plus")
        f = D0.shape[0]
        if D0.shape != (f, f):
            raise DimensionError(f"from_blocks: argument 'D' must be square (f, f), got {D0.shape}")
        polys = {
            "A_plus": A0,
            "A_minus": as_eps_poly(Am, "A_minus", (s, s)),
            "B_plus": as_eps_poly(Bp, "B_plus", (s, f)),
            "B_minus": as_eps_poly(Bm, "B_minus", (s, f)),
            "C_plus": as_eps_poly(Cp, "C_plus", (f, s)),
            "C_minus": as_eps_poly(Cm, "C_minus", (f, s)),
            "D_plus": D0,
            "D_minus": as_eps_poly(Dm, "D_minus", (f, f)),
        }

        def assemble(side):
            deg = max(polys[f"{b}_{side}"].degree for b in "ABCD")
            K = np.zeros((deg + 1, s + f, s + f), dtype=number_dtype(*[polys[f"{b}_{side}"].coef for b in "ABCD"]))
            for k in range(deg + 1):
                K[k, :s, :s] = polys[f"A_{side}"].term(k)
                K[k, :s, s:] = polys[f"B_{side}"].term(k)
                K[k, s:, :s] = polys[f"C_{side}"].term(k)
                K[k, s:, s:] = polys[f"D_{side}"].term(k)
            return EpsPoly(K)

        if forcing is None:
            forcing = Forcing.zero(s + f)
        return cls(s, assemble("plus"), assemble("minus"), forcing, normal, eps, **kwargs)

    @classmethod
    def from_regions(
        cls,
        K_plus,
        K_minus,
        slow: Sequence[int],
        fast: Sequence[int],
        normal,
        eps: float,
        forcing: Forcing | None = None,
        **kwargs,
    ) -> CPWLSystem:
        """Build from full-state matrices per region and the lists of slow and fast indices.

        Parameters
        ----------
        K_plus, K_minus : array_like (n, n), list of such ε-coefficients, or EpsPoly
            Right-hand sides in the scaled form of Eq. (5): the rows of the fast states give ε ẏ,
            so a stiff spring k/ε appears as k in its row (polynomials in ε are allowed).
        slow, fast : sequence of int
            Indices of the slow and fast states in the user's ordering; together a permutation of
            0..n-1.
        normal : array_like, shape (n,)
            Switching normal in the user's ordering.
        forcing : Forcing, optional
            On the user's ordering of the states.
        """
        Kp = as_eps_poly(K_plus, "K_plus")
        n = Kp.shape[0]
        Km = as_eps_poly(K_minus, "K_minus", (n, n))
        perm = list(slow) + list(fast)
        if sorted(perm) != list(range(n)):
            raise DimensionError(
                f"from_regions: 'slow' and 'fast' must together list each index 0..{n - 1} once, got slow={list(slow)}, fast={list(fast)}"
            )
        P = np.eye(n)[perm]
        names = kwargs.pop("state_names", None)
        if names is not None:
            names = tuple(names[i] for i in perm)
        frc = forcing if forcing is not None else Forcing.zero(n)
        if frc.n_states != n:
            raise DimensionError(f"from_regions: 'forcing' must act on {n} states, it acts on {frc.n_states}")
        return cls(
            len(slow),
            EpsPoly(P @ Kp.coef @ P.T),
            EpsPoly(P @ Km.coef @ P.T),
            frc.transformed([P]),
            P @ np.asarray(normal, dtype=number_dtype(normal)).reshape(-1),
            eps,
            state_names=names or (),
            **kwargs,
        )

    # -- shapes -------------------------------------------------------------------------------
    @property
    def n_states(self) -> int:
        return self.K_plus.shape[0]

    def K(self, side: str) -> EpsPoly:
        """K± as a polynomial in ε."""
        if side not in SIDES:
            raise ParameterError(f"argument 'side' must be 'plus' or 'minus', got {side!r}")
        return self.K_plus if side == "plus" else self.K_minus

    def region(self, side: str) -> LinearRegion:
        """The linear system of one region (one object per side: the manifolds cache on it)."""
        got = self._regions.get(side)  # type: ignore[attr-defined]
        if got is None:
            got = self._regions[side] = LinearRegion(self.n_slow, self.K(side), self.forcing, self.eps, side)  # type: ignore[attr-defined]
        return got

    def blocks(self, side: str, k: int | None = None) -> tuple[np.ndarray, ...]:
        """(A, B, C, D) of one region: at the system's ε, or the ε^k coefficients when ``k`` is given."""
        return self.region(side).blocks(k)

    def with_eps(self, eps: float) -> CPWLSystem:
        """The same system at another ε."""
        return CPWLSystem(
            self.n_slow,
            self.K_plus,
            self.K_minus,
            self.forcing,
            self.normal,
            eps,
            self.state_names,
            dict(self.params),
            self.name,
        )

    def first_order_matrices(self, side: str, omega: float) -> tuple[np.ndarray, np.ndarray]:
        """The unscaled form ż = M z + N φ(t) of one region at the system's ε.

        Returns
        -------
        M : ndarray, shape (n, n)
        N : ndarray, shape (n, 1 + 2K)
        """
        s = self.n_slow
        scale = np.ones(self.n_states)
        scale[s:] = 1.0 / self.eps
        M = self.K(side)(self.eps) * scale[:, None]
        N = self.forcing.matrix(self.eps, omega) * scale[:, None]
        return M, N

    # -- validation ---------------------------------------------------------------------------
    def _check_magnitudes(self) -> None:
        """Every entry of K± and of the forcing finite and at most :data:`MAX_ENTRY` in magnitude."""
        for side, K in (("plus", self.K_plus), ("minus", self.K_minus)):
            bad = ~np.isfinite(K.coef) | (np.abs(K.coef) > MAX_ENTRY)
            if np.any(bad):
                k, i, j = (int(v) for v in np.argwhere(bad)[0])
                name = self._entry_name(i, j, k).replace("[", f"{_SIGN[side]}[", 1)
                raise NonFiniteError(
                    f"CPWLSystem: entry {name} of K_{side} is {K.coef[k, i, j]:g}: entries must be finite and at most "
                    f"{MAX_ENTRY:g} in magnitude (products of larger ones overflow); rescale the model or check "
                    "the parameter values"
                )
        for _, c in self.forcing.parts():
            bad = ~np.isfinite(c) | (np.abs(c) > MAX_ENTRY)
            if np.any(bad):
                idx = tuple(int(v) for v in np.argwhere(bad)[0])
                raise NonFiniteError(
                    f"CPWLSystem: the forcing of state {self.state_names[idx[2]]} has the coefficient {c[idx]:g}: "
                    f"forcing coefficients must be finite and at most {MAX_ENTRY:g} in magnitude"
                )

    def _check_continuity(self) -> None:
        n = self.normal / np.linalg.norm(self.normal)
        proj = np.eye(self.n_states) - np.outer(n, n)
        diff = self.K_plus - self.K_minus
        scale = max(np.max(np.abs(self.K_plus.coef)), np.max(np.abs(self.K_minus.coef)), 1.0)
        bad = []
        for k in range(diff.degree + 1):
            off = diff.term(k) @ proj
            for i, j in zip(*np.nonzero(np.abs(off) > CONTINUITY_RTOL * scale)):
                bad.append(self._entry_name(int(i), int(j), k))
        if bad:
            shown = ", ".join(bad[:6]) + (" ..." if len(bad) > 6 else "")
            raise ContinuityError(
                "CPWLSystem: the vector fields of the two regions differ on the switching hyperplane: "
                f"K_plus − K_minus must be (vector)·normalᵀ, but these entries differ off the switching direction: {shown}"
            )

    def _entry_name(self, i: int, j: int, k: int) -> str:
        s = self.n_slow
        block = ("A" if j < s else "B") if i < s else ("C" if j < s else "D")
        ii = i if i < s else i - s
        jj = j if j < s else j - s
        power = "" if k == 0 else f" (ε^{k} term)"
        return f"{block}[{ii},{jj}]{power}"

    def _check_fast_blocks(self) -> None:
        warn_if_eps_large(self.eps)
        for side in SIDES:
            check_fast_block(self.blocks(side, 0)[3], "CPWLSystem", f"D{_SIGN[side]}", f"region {_SIGN[side]}")

    def fast_eigenvalues(self, side: str) -> np.ndarray:
        """Eigenvalues of D± at ε = 0 (all real parts < 0 ⇔ the critical half-manifold attracts)."""
        return np.linalg.eigvals(self.blocks(side, 0)[3])

    def attracting(self) -> bool:
        """Whether both critical half-manifolds are attracting."""
        return all(np.all(self.fast_eigenvalues(side).real < 0) for side in SIDES)

    # -- normal form (Eq. 24) -----------------------------------------------------------------
    def normal_form(self) -> NormalForm:
        """Coordinates in which the switching is on one fast state or on slow states only (Eq. 24).

        When the normal has fast components, the fast state p with the largest |n_y| is replaced by
        ỹ_p = h(z) = nᵀz; its scaled dynamics is ε ỹ̇_p = ε n_xᵀ f + n_yᵀ g (Eq. 25), which raises
        the ε-degree of that row by one.  Otherwise the coordinates are unchanged.
        """
        s, n = self.n_slow, self.n_states
        ny = self.normal[s:]
        if np.max(np.abs(ny)) <= 1e-12 * np.max(np.abs(self.normal)):
            return NormalForm(self, self, np.eye(n), None)
        p = int(np.argmax(np.abs(ny)))
        T = np.eye(n)
        T[s + p] = self.normal
        T_inv = np.linalg.inv(T)
        S0, S1 = normal_form_rows(s, T)  # E T E⁻¹ = S0 + ε S1
        Kp = self.K_plus.premultiply([S0, S1]).postmultiply(T_inv)
        Km = self.K_minus.premultiply([S0, S1]).postmultiply(T_inv)
        names = list(self.state_names)
        if not np.allclose(T, np.eye(n)):
            names[s + p] = f"h({names[s + p]})"
        transformed = CPWLSystem(
            s,
            Kp,
            Km,
            self.forcing.transformed([S0, S1]),
            np.eye(n)[s + p],
            self.eps,
            tuple(names),
            dict(self.params),
            self.name,
        )
        return NormalForm(self, transformed, T, p)


@dataclass(frozen=True, eq=False)
class NormalForm:
    """A system in the normal form of Eq. (26) and the map back to the user's coordinates.

    Attributes
    ----------
    original : CPWLSystem
    system : CPWLSystem
        The transformed system: switching normal e_{s+p} (fast switching) or the original slow
        normal.
    T : ndarray, shape (n, n)
        z_normal = T z_user.
    pivot : int or None
        Index p (among the fast states) of the switching fast state, or None for slow switching.
    """

    original: CPWLSystem
    system: CPWLSystem
    T: np.ndarray
    pivot: int | None

    @property
    def T_inv(self) -> np.ndarray:
        return np.linalg.inv(self.T)

    @property
    def fast_switching(self) -> bool:
        return self.pivot is not None
