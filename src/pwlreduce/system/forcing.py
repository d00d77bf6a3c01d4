"""Periodic forcing: a constant plus harmonics of one base frequency Ω.

Every time-dependent term in pwlreduce lives in the harmonic basis

    φ(t) = [1, cos Ωt, sin Ωt, cos 2Ωt, sin 2Ωt, …, cos KΩt, sin KΩt]ᵀ   (length 1 + 2K),

so a forcing vector is a matrix times φ(t), and dφ/dt = Ω Λ φ with the constant matrix Λ of
:func:`derivative_matrix`.  Keeping time in this basis is what makes every manifold, reduced model
and propagator exact: derivatives in t become matrix products.

A :class:`Forcing` stores its coefficients as a polynomial in ε *and* in Ω (base excitation of a
displacement R sin Ωt enters the paper's Eq. 45 as R Ω cos Ωt), plus optional delayed parts
r_d(t − τ_d) (the rear wheels of a vehicle see the road of the front ones wheelbase/speed later):
since φ(t − τ) = D(Ωτ) φ(t) with D a rotation of each harmonic pair, a delay stays exact.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._util import number_dtype, real_or_complex
from ..errors import DimensionError, NonFiniteError, ParameterError

__all__ = [
    "basis",
    "basis_at",
    "basis_size",
    "derivative_matrix",
    "delay_matrix",
    "Forcing",
    "OmegaPolynomial",
    "basis_labels",
]


def basis_size(n_harmonics: int) -> int:
    """Length 1 + 2K of the harmonic basis with K harmonics."""
    return 1 + 2 * int(n_harmonics)


def basis(t, omega: float, n_harmonics: int) -> np.ndarray:
    """Evaluate φ(t).

    Parameters
    ----------
    t : float or array_like, shape (n_t,)
    omega : float
        Base frequency Ω.
    n_harmonics : int
        K.

    Returns
    -------
    ndarray, shape (1 + 2K,) or (n_t, 1 + 2K)
    """
    t_arr = np.asarray(t, dtype=float)
    j = np.arange(1, n_harmonics + 1)
    arg = np.multiply.outer(t_arr, j * omega)
    out = np.empty(t_arr.shape + (basis_size(n_harmonics),))
    out[..., 0] = 1.0
    out[..., 1::2] = np.cos(arg)
    out[..., 2::2] = np.sin(arg)
    return out


def basis_at(t: float, omega: float, n_harmonics: int) -> np.ndarray:
    """φ(t) at one time: the arithmetic of :func:`basis` without its array overhead.

    Returns
    -------
    ndarray, shape (1 + 2K,)
    """
    out = np.empty(1 + 2 * n_harmonics)
    out[0] = 1.0
    for h in range(1, n_harmonics + 1):
        a = t * (h * omega)
        out[2 * h - 1] = math.cos(a)
        out[2 * h] = math.sin(a)
    return out


def derivative_matrix(n_harmonics: int) -> np.ndarray:
    """Λ with dφ/dt = Ω Λ φ, shape (1 + 2K, 1 + 2K)."""
    nb = basis_size(n_harmonics)
    lam = np.zeros((nb, nb))
    for j in range(1, n_harmonics + 1):
        c, s = 2 * j - 1, 2 * j
        lam[c, s] = -j  # d/dt cos(jΩt) = -jΩ sin(jΩt)
        lam[s, c] = j  # d/dt sin(jΩt) =  jΩ cos(jΩt)
    return lam


def delay_matrix(n_harmonics: int, theta: float) -> np.ndarray:
    """D with φ(t − τ) = D φ(t) for θ = Ωτ, shape (1 + 2K, 1 + 2K).

    A rotation of each harmonic pair, so it commutes with Λ (:func:`derivative_matrix`).
    """
    nb = basis_size(n_harmonics)
    D = np.eye(nb)
    for h in range(1, n_harmonics + 1):
        c, s = math.cos(h * theta), math.sin(h * theta)
        i = 2 * h - 1
        D[i, i], D[i, i + 1], D[i + 1, i], D[i + 1, i + 1] = c, s, -s, c
    return D


def _delayed(X: np.ndarray, theta: float) -> np.ndarray:
    """X D(θ) (:func:`delay_matrix`) by columns: each harmonic pair rotated, entry by entry the
    same numbers whatever X's other rows."""
    out = np.empty_like(X)
    out[..., 0] = X[..., 0]
    for h in range(1, (X.shape[-1] - 1) // 2 + 1):
        c, s = math.cos(h * theta), math.sin(h * theta)
        i = 2 * h - 1
        a, b = X[..., i], X[..., i + 1]
        out[..., i] = c * a - s * b
        out[..., i + 1] = s * a + c * b
    return out


@dataclass(frozen=True, eq=False)
class OmegaPolynomial:
    """An array that depends on Ω through its Ω-coefficients and delays:

        X(Ω) = Σ_d (Σ_j Ω^j C_d[j]) D(Ω τ_d),

    with the harmonic basis on the last axis and D the delay rotation of :func:`delay_matrix`
    (the identity for τ = 0).  Every Ω-dependent array of a runtime form (the forcing, the V of
    the slow manifolds, and what is linear in them) has this form, so a new Ω costs one
    evaluation instead of a new derivation.

    Parameters
    ----------
    parts : tuple of (float, ndarray)
        ``(τ_d, C_d)``, C_d of shape (n_powers, ..., 1 + 2K); the same shape after the first axis
        in every part, distinct delays.
    """

    parts: tuple

    @property
    def shape(self) -> tuple[int, ...]:
        """The shape of X(Ω)."""
        return self.parts[0][1].shape[1:]

    @property
    def n_harmonics(self) -> int:
        return (self.shape[-1] - 1) // 2

    def __call__(self, omega: float) -> np.ndarray:
        """X(Ω), a new array (Ω^j accumulated term by term, as the full model's N(Ω) is)."""
        omega = float(omega)
        out = None
        for tau, C in self.parts:
            acc = C[0].copy()
            p = 1.0
            for j in range(1, C.shape[0]):
                p *= omega
                acc += p * C[j]
            if tau != 0.0:
                acc = _delayed(acc, omega * tau)
            if out is None:
                out = acc
            else:
                out = out + acc  # (a complex part after a real one: a builder's complex step)
        assert out is not None  # (at least one part)
        return out

    def map(self, fn) -> OmegaPolynomial:
        """The polynomial of ``fn(X(Ω))`` for a map ``fn`` linear in X and acting on its leading
        axes only (a left multiplication, a selection of rows: it commutes with each D)."""
        return OmegaPolynomial(tuple((tau, np.stack([fn(c) for c in C])) for tau, C in self.parts))

    def derivative(self) -> OmegaPolynomial:
        """dX/dΩ, of the same form: D(θ) = exp(−θΛ) (:func:`delay_matrix`) commutes with Λ, so

        dX/dΩ = Σ_d (Σ_j j Ω^(j−1) C_d[j] − τ_d Σ_j Ω^j C_d[j] Λ) D(Ω τ_d).
        """
        lam = derivative_matrix(self.n_harmonics)
        parts = []
        for tau, C in self.parts:
            out = np.zeros(C.shape, dtype=C.dtype)
            for j in range(1, C.shape[0]):
                out[j - 1] += j * C[j]
            if tau != 0.0:
                out -= tau * (C @ lam)
            parts.append((tau, out))
        return OmegaPolynomial(tuple(parts))

    @staticmethod
    def combine(polys, fn) -> OmegaPolynomial:
        """The polynomial of ``fn(X_1(Ω), X_2(Ω), …)`` for a map linear in all its arguments
        jointly (acting on their leading axes): the parts of the same delay are combined
        coefficient by coefficient (missing ones are zero)."""
        taus: list[float] = []
        for poly in polys:
            taus += [tau for tau, _ in poly.parts if tau not in taus]
        taus.sort(key=lambda tau: (tau != 0.0, tau))
        parts = []
        for tau in taus:
            got = [dict(poly.parts).get(tau) for poly in polys]
            n_pow = max(c.shape[0] for c in got if c is not None)
            coefs = []
            for j in range(n_pow):
                args = [
                    c[j] if c is not None and j < c.shape[0] else np.zeros(poly.shape) for c, poly in zip(got, polys)
                ]
                coefs.append(fn(*args))
            parts.append((tau, np.stack(coefs)))
        return OmegaPolynomial(tuple(parts))


def basis_labels(n_harmonics: int) -> list[str]:
    """Human-readable names of the basis functions, e.g. ``['1', 'cos(Omega*t)', ...]``."""
    labels = ["1"]
    for j in range(1, n_harmonics + 1):
        w = "Omega*t" if j == 1 else f"{j}*Omega*t"
        labels += [f"cos({w})", f"sin({w})"]
    return labels


@dataclass(frozen=True, eq=False)
class Forcing:
    """Forcing r(t; ε, Ω) = Σ_{i,j} ε^i Ω^j (F[i, j] φ(t) + Σ_d F_d[i, j] φ(t − τ_d)) on the whole state.

    Parameters
    ----------
    coef : array_like, shape (n_eps_powers, n_omega_powers, n_states, 1 + 2K)
        ``coef[i, j]`` multiplies ε^i Ω^j.  Rows are the states (slow first, then fast), in the
        scaled form of Eq. (5): the fast rows are the forcing of ε ẏ.
    delayed : sequence of (float, array_like), optional
        Delayed parts ``(τ_d, F_d)``, each F_d shaped like ``coef`` (its own ε and Ω powers).
    """

    coef: np.ndarray
    delayed: tuple = ()

    def __post_init__(self):
        c = self._checked(self.coef, "coef")
        object.__setattr__(self, "coef", c)
        parts = []
        for k, item in enumerate(self.delayed):
            try:
                tau, cd = item
                tau = float(tau)
            except (TypeError, ValueError):
                raise ParameterError(
                    f"Forcing: 'delayed[{k}]' must be a pair (delay, coefficients), got {item!r}"
                ) from None
            if not np.isfinite(tau):
                raise NonFiniteError(f"Forcing: the delay of 'delayed[{k}]' must be finite, got {tau!r}")
            cd = self._checked(cd, f"delayed[{k}]")
            if cd.shape[2:] != c.shape[2:]:
                raise DimensionError(
                    f"Forcing: 'delayed[{k}]' acts on shape {cd.shape[2:]} (states, basis), 'coef' on {c.shape[2:]}"
                )
            parts.append((tau, cd))
        object.__setattr__(self, "delayed", tuple(parts))

    @staticmethod
    def _checked(coef, name: str) -> np.ndarray:
        c = np.array(coef, dtype=number_dtype(coef))
        if c.ndim != 4 or c.shape[-1] % 2 != 1:
            raise DimensionError(
                f"Forcing: argument '{name}' must have shape (n_eps_powers, n_omega_powers, n_states, 1 + 2K), "
                f"got shape {c.shape}"
            )
        if not np.all(np.isfinite(c)):
            raise NonFiniteError(f"Forcing: argument '{name}' has NaN or infinite entries")
        c.setflags(write=False)
        return c

    def parts(self):
        """(τ, coefficients) of every part, the undelayed one first with τ = 0."""
        return ((0.0, self.coef),) + self.delayed

    def _map(self, fn) -> Forcing:
        """The forcing with ``fn`` applied to the coefficients of every part."""
        return Forcing(fn(self.coef), tuple((tau, fn(cd)) for tau, cd in self.delayed))

    # -- constructors -------------------------------------------------------------------------
    @classmethod
    def zero(cls, n_states: int, n_harmonics: int = 1) -> Forcing:
        """No forcing."""
        return cls(np.zeros((1, 1, n_states, basis_size(n_harmonics))))

    @classmethod
    def from_terms(cls, n_states: int, terms: dict, n_harmonics: int | None = None) -> Forcing:
        """Build a forcing from a dict of terms.

        Parameters
        ----------
        n_states : int
        terms : dict
            Keys ``(kind, harmonic, eps_power, omega_power)`` with ``kind`` in ``{"const", "cos",
            "sin"}`` (``harmonic`` is ignored for ``"const"``); values array_like of shape
            (n_states,).  Shorter keys ``(kind, harmonic)`` mean powers 0.
        n_harmonics : int, optional
            K; by default the largest harmonic in ``terms`` (at least 1).
        """
        keys = [tuple(k) + (0,) * (4 - len(k)) for k in terms]
        if n_harmonics is None:
            n_harmonics = max([1] + [k[1] for k in keys if k[0] != "const"])
        n_eps = 1 + max([0] + [k[2] for k in keys])
        n_om = 1 + max([0] + [k[3] for k in keys])
        coef = np.zeros((n_eps, n_om, n_states, basis_size(n_harmonics)))
        for key, value in zip(keys, terms.values()):
            kind, harm, pe, po = key
            v = np.asarray(value, dtype=float)
            if v.shape != (n_states,):
                raise DimensionError(f"Forcing.from_terms: term {key!r} must have shape ({n_states},), got {v.shape}")
            if kind == "const":
                col = 0
            elif kind in ("cos", "sin"):
                if not 1 <= harm <= n_harmonics:
                    raise ParameterError(f"Forcing.from_terms: harmonic of term {key!r} must be in 1..{n_harmonics}")
                col = 2 * harm - 1 + (kind == "sin")
            else:
                raise ParameterError(f"Forcing.from_terms: kind of term {key!r} must be 'const', 'cos' or 'sin'")
            coef[pe, po, :, col] += v
        return cls(coef)

    # -- queries ------------------------------------------------------------------------------
    @property
    def n_states(self) -> int:
        return self.coef.shape[2]

    @property
    def n_harmonics(self) -> int:
        return (self.coef.shape[3] - 1) // 2

    @property
    def n_basis(self) -> int:
        return self.coef.shape[3]

    @property
    def eps_degree(self) -> int:
        return max(c.shape[0] for _, c in self.parts()) - 1

    def delay_matrix(self, theta: float) -> np.ndarray:
        """D with φ(t − τ) = D φ(t) for θ = Ωτ, shape (1 + 2K, 1 + 2K)."""
        return delay_matrix(self.n_harmonics, theta)

    def eps_coefficient(self, k: int, omega: float) -> np.ndarray:
        """Coefficient of ε^k at frequency Ω, shape (n_states, 1 + 2K)."""
        out = np.zeros(self.coef.shape[2:], dtype=number_dtype(*(c for _, c in self.parts())))
        for tau, c in self.parts():
            if k < c.shape[0]:
                powers = float(omega) ** np.arange(c.shape[1])
                term = np.tensordot(powers, c[k], axes=(0, 0))
                out += term if tau == 0.0 else term @ self.delay_matrix(float(omega) * tau)
        return out

    def matrix(self, eps: float, omega: float) -> np.ndarray:
        """R with r(t) = R φ(t) at the given ε and Ω, shape (n_states, 1 + 2K)."""
        out = np.zeros(self.coef.shape[2:], dtype=number_dtype(eps, *(c for _, c in self.parts())))
        for tau, c in self.parts():
            pe = real_or_complex(eps) ** np.arange(c.shape[0])
            po = float(omega) ** np.arange(c.shape[1])
            term = np.einsum("i,j,ijab->ab", pe, po, c)
            out += term if tau == 0.0 else term @ self.delay_matrix(float(omega) * tau)
        return out

    def omega_polynomial(self, eps: float | None = None, k: int | None = None) -> OmegaPolynomial:
        """R(Ω) as an :class:`OmegaPolynomial`: at the given ε (``eps``), or its ε^k coefficient
        (``k``; the undelayed part always present, zero where it has no such term)."""
        if (eps is None) == (k is None):
            raise ParameterError("Forcing.omega_polynomial: give exactly one of 'eps' and 'k'")
        parts = []
        for tau, c in self.parts():
            if k is None:
                C = np.einsum("i,ijab->jab", real_or_complex(eps) ** np.arange(c.shape[0]), c)
            elif k < c.shape[0]:
                C = np.array(c[k])
            elif tau == 0.0:
                C = np.zeros((1,) + c.shape[2:])
            else:
                continue
            parts.append((tau, C))
        return OmegaPolynomial(tuple(parts))

    def with_harmonics(self, n_harmonics: int) -> Forcing:
        """The same forcing in a basis with more harmonics (zero-padded)."""
        if n_harmonics < self.n_harmonics:
            raise ParameterError("Forcing.with_harmonics: cannot drop harmonics")

        def pad(coef):
            c = np.zeros(coef.shape[:3] + (basis_size(n_harmonics),))
            c[..., : coef.shape[3]] = coef
            return c

        return self._map(pad)

    def with_constant(self, constant) -> Forcing:
        """The forcing plus a constant vector polynomial in ε (on φ_0 = 1, undelayed).

        Parameters
        ----------
        constant : array_like, shape (n_eps_powers, n_states)
        """
        k = np.asarray(constant, dtype=number_dtype(constant))
        c = np.zeros((max(self.coef.shape[0], k.shape[0]),) + self.coef.shape[1:], dtype=number_dtype(k, self.coef))
        c[: self.coef.shape[0]] = self.coef
        c[: k.shape[0], 0, :, 0] += k
        return Forcing(c, self.delayed)

    def transformed(self, S_coef: list[np.ndarray]) -> Forcing:
        """Forcing premultiplied by the ε-polynomial matrix Σ ε^i S_i (used by coordinate changes)."""

        def apply(coef):
            c = np.zeros(
                (len(S_coef) + coef.shape[0] - 1, coef.shape[1], S_coef[0].shape[0], coef.shape[3]),
                dtype=number_dtype(coef, *S_coef),
            )
            for i, S in enumerate(S_coef):
                for j in range(coef.shape[0]):
                    c[i + j] += np.einsum("ab,pbk->pak", S, coef[j])
            return c

        return self._map(apply)
