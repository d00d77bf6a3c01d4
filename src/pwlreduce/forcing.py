"""Periodic forcing: a constant plus harmonics of one base frequency Ω.

Every time-dependent term in pwlreduce lives in the harmonic basis

    φ(t) = [1, cos Ωt, sin Ωt, cos 2Ωt, sin 2Ωt, …, cos KΩt, sin KΩt]ᵀ   (length 1 + 2K),

so a forcing vector is a matrix times φ(t), and dφ/dt = Ω Λ φ with the constant matrix Λ of
:func:`derivative_matrix`.  Keeping time in this basis is what makes every manifold, reduced model
and propagator exact: derivatives in t become matrix products.

A :class:`Forcing` stores its coefficients as a polynomial in ε *and* in Ω (base excitation of a
displacement R sin Ωt enters the paper's Eq. 45 as R Ω cos Ωt).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import DimensionError, NonFiniteError, ParameterError

__all__ = ["basis", "basis_at", "basis_size", "derivative_matrix", "Forcing", "basis_labels"]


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


def basis_labels(n_harmonics: int) -> list[str]:
    """Human-readable names of the basis functions, e.g. ``['1', 'cos(Omega*t)', ...]``."""
    labels = ["1"]
    for j in range(1, n_harmonics + 1):
        w = "Omega*t" if j == 1 else f"{j}*Omega*t"
        labels += [f"cos({w})", f"sin({w})"]
    return labels


@dataclass(frozen=True, eq=False)
class Forcing:
    """Forcing r(t; ε, Ω) = Σ_{i,j} ε^i Ω^j F[i, j] φ(t) on the whole state.

    Parameters
    ----------
    coef : array_like, shape (n_eps_powers, n_omega_powers, n_states, 1 + 2K)
        ``coef[i, j]`` multiplies ε^i Ω^j.  Rows are the states (slow first, then fast), in the
        scaled form of Eq. (5): the fast rows are the forcing of ε ẏ.
    """

    coef: np.ndarray

    def __post_init__(self):
        c = np.array(self.coef, dtype=float)
        if c.ndim != 4 or c.shape[-1] % 2 != 1:
            raise DimensionError(
                "Forcing: argument 'coef' must have shape (n_eps_powers, n_omega_powers, n_states, 1 + 2K), "
                f"got shape {c.shape}"
            )
        if not np.all(np.isfinite(c)):
            raise NonFiniteError("Forcing: argument 'coef' has NaN or infinite entries")
        c.setflags(write=False)
        object.__setattr__(self, "coef", c)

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
        return self.coef.shape[0] - 1

    def eps_coefficient(self, k: int, omega: float) -> np.ndarray:
        """Coefficient of ε^k at frequency Ω, shape (n_states, 1 + 2K)."""
        if k >= self.coef.shape[0]:
            return np.zeros(self.coef.shape[2:])
        powers = float(omega) ** np.arange(self.coef.shape[1])
        return np.tensordot(powers, self.coef[k], axes=(0, 0))

    def matrix(self, eps: float, omega: float) -> np.ndarray:
        """R with r(t) = R φ(t) at the given ε and Ω, shape (n_states, 1 + 2K)."""
        pe = float(eps) ** np.arange(self.coef.shape[0])
        po = float(omega) ** np.arange(self.coef.shape[1])
        return np.einsum("i,j,ijab->ab", pe, po, self.coef)

    def with_harmonics(self, n_harmonics: int) -> Forcing:
        """The same forcing in a basis with more harmonics (zero-padded)."""
        if n_harmonics < self.n_harmonics:
            raise ParameterError("Forcing.with_harmonics: cannot drop harmonics")
        c = np.zeros(self.coef.shape[:3] + (basis_size(n_harmonics),))
        c[..., : self.n_basis] = self.coef
        return Forcing(c)

    def transformed(self, S_coef: list[np.ndarray]) -> Forcing:
        """Forcing premultiplied by the ε-polynomial matrix Σ ε^i S_i (used by coordinate changes)."""
        n_eps = len(S_coef) + self.coef.shape[0] - 1
        n_new = S_coef[0].shape[0]
        c = np.zeros((n_eps, self.coef.shape[1], n_new, self.n_basis))
        for i, S in enumerate(S_coef):
            for j in range(self.coef.shape[0]):
                c[i + j] += np.einsum("ab,pbk->pak", S, self.coef[j])
        return Forcing(c)
