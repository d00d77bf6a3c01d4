"""Matrices that are polynomials in ε.

The paper's bilinear-damping model carries ε inside f and g (Eq. 6); the first-order manifold
(Eq. 15) needs f and g at ε = 0 and ∂g/∂ε, while the reduced slow dynamics keeps f at the given ε
(Eq. 39).  So every block is stored as its ε-Taylor coefficients, never as numbers at one ε.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._util import in_complex_step_build, number_dtype, real_or_complex
from ..errors import DimensionError, NonFiniteError

__all__ = ["EpsPoly", "as_eps_poly"]


@dataclass(frozen=True, eq=False)
class EpsPoly:
    """A matrix-valued polynomial Σ_k ε^k M_k.

    Parameters
    ----------
    coef : array_like, shape (degree + 1, rows, cols)
        ``coef[k]`` is M_k.
    """

    coef: np.ndarray

    def __post_init__(self):
        c = np.array(self.coef, dtype=number_dtype(self.coef))
        if c.ndim == 2:
            c = c[None]
        if c.ndim != 3:
            raise DimensionError(f"EpsPoly: 'coef' must have shape (degree + 1, rows, cols), got {c.shape}")
        if not in_complex_step_build() and not np.all(np.isfinite(c)):  # (a complex step: the real build's checked)
            raise NonFiniteError("EpsPoly: 'coef' has NaN or infinite entries")
        # trailing zero coefficients carry no information
        while c.shape[0] > 1 and not np.any(c[-1]):
            c = c[:-1]
        c.setflags(write=False)
        object.__setattr__(self, "coef", c)

    @property
    def shape(self) -> tuple[int, int]:
        return self.coef.shape[1:]

    @property
    def degree(self) -> int:
        return self.coef.shape[0] - 1

    def __call__(self, eps: float) -> np.ndarray:
        """Value at ε, shape (rows, cols) (a new array)."""
        c = self.coef
        e = real_or_complex(eps)
        out = c[0] * (1.0 if isinstance(e, float) else complex(1.0))  # (a copy, complex at a complex ε)
        p = 1.0
        for k in range(1, c.shape[0]):  # (Σ_k ε^k M_k: a few powers, term by term)
            p = p * e
            out = out + p * c[k]
        return out

    def term(self, k: int) -> np.ndarray:
        """M_k (zeros beyond the degree), shape (rows, cols)."""
        if k < self.coef.shape[0]:
            return np.array(self.coef[k])
        return np.zeros(self.shape, dtype=self.coef.dtype)

    def block(self, rows: slice, cols: slice) -> EpsPoly:
        """A sub-block of every coefficient."""
        return EpsPoly(self.coef[:, rows, cols])

    def premultiply(self, S_coef: list[np.ndarray]) -> EpsPoly:
        """(Σ ε^i S_i) · self."""
        c = np.zeros(
            (len(S_coef) + self.degree, S_coef[0].shape[0], self.shape[1]), dtype=number_dtype(self.coef, *S_coef)
        )
        for i, S in enumerate(S_coef):
            for j in range(self.degree + 1):
                c[i + j] += S @ self.coef[j]
        return EpsPoly(c)

    def postmultiply(self, T: np.ndarray) -> EpsPoly:
        """self · T for a constant matrix T."""
        return EpsPoly(self.coef @ T)

    def __sub__(self, other: EpsPoly) -> EpsPoly:
        n = max(self.coef.shape[0], other.coef.shape[0])
        return EpsPoly(np.stack([self.term(k) - other.term(k) for k in range(n)]))


def as_eps_poly(value, name: str, shape: tuple[int, int] | None = None) -> EpsPoly:
    """Coerce an array (constant in ε), a list of arrays ``[M0, M1, ...]`` or an :class:`EpsPoly`.

    Raises
    ------
    DimensionError
        If the result does not have ``shape`` (the message names ``name``).
    NonFiniteError
        If an entry is NaN or infinite.
    """
    if isinstance(value, EpsPoly):
        poly = value
    else:
        try:
            arr = (
                np.array(value, dtype=number_dtype(value))
                if not isinstance(value, (list, tuple)) or not value or np.ndim(value[0]) < 2
                else np.array([np.asarray(v, dtype=number_dtype(v)) for v in value])
            )
        except (TypeError, ValueError):  # text, None in a list, ragged rows
            raise DimensionError(
                f"argument '{name}' must be a matrix of numbers{f' of shape {shape}' if shape else ''} or a list of "
                f"such ε-coefficients, got {value!r}"
            ) from None
        if arr.ndim == 0 and shape is not None and shape == (1, 1):
            arr = arr.reshape(1, 1)
        if arr.ndim == 1 and shape is not None and 1 in shape:
            arr = arr.reshape(shape)
        if arr.ndim not in (2, 3):
            raise DimensionError(
                f"argument '{name}' must be a matrix of shape {shape} or a list of such ε-coefficients, got an array of shape {arr.shape}"
            )
        if not np.all(np.isfinite(arr)):
            raise NonFiniteError(f"argument '{name}' has NaN or infinite entries")
        poly = EpsPoly(arr)
    if shape is not None and tuple(poly.shape) != tuple(shape):
        raise DimensionError(f"argument '{name}' must have shape {tuple(shape)}, got {tuple(poly.shape)}")
    return poly
