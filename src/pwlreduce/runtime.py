"""The one runtime form shared by the full model and every reduced model.

A :class:`PWAModel` is a piecewise-affine, periodically forced system at one forcing frequency Ω:

    ż = M_r z + N_r φ(t),        r = region_of_signs[ sign bits of s_j(z, t) ],
    s_j(z, t) = S_z[j] · z + S_phi[j] · φ(t)       (affine switching functions),

with φ(t) the harmonic basis of :mod:`pwlreduce.forcing`.  A min/max matching is one more
switching function (h⁺ − h⁻), the damping switch of Eq. (41) another.  Each region also carries
the affine output map (the ``lift``) that reconstructs the full state in the user's coordinates:

    z_full = L_r z + K_r φ(t).

Surfaces across which the field jumps (the discontinuous ROM, Eq. 20) are flagged in ``jumps``;
the Filippov layer handles them.  One simulator, one shooting method and one FRC code serve all
models through this form.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import DimensionError
from .forcing import basis, derivative_matrix

__all__ = ["PWAModel"]


@dataclass(frozen=True, eq=False)
class PWAModel:
    """Piecewise-affine model at one forcing frequency.

    Attributes
    ----------
    omega : float
        Ω.
    n_harmonics : int
        K of the basis φ (length 1 + 2K).
    M : ndarray, shape (n_regions, n, n)
    N : ndarray, shape (n_regions, n, 1 + 2K)
    S_z : ndarray, shape (n_surfaces, n)
    S_phi : ndarray, shape (n_surfaces, 1 + 2K)
    region_of_signs : ndarray of int, shape (2**n_surfaces,)
        Region index for each sign pattern; bit j of the pattern is 1 where s_j ≥ 0.
    L : ndarray, shape (n_regions, n_out, n)
    K : ndarray, shape (n_regions, n_out, 1 + 2K)
    jumps : ndarray of bool, shape (n_surfaces,)
        True for surfaces across which the vector field is discontinuous.
    state_names : tuple of str, length n
    output_names : tuple of str, length n_out
    surface_names : tuple of str, length n_surfaces
    region_labels : tuple of str, length n_regions
    """

    omega: float
    n_harmonics: int
    M: np.ndarray
    N: np.ndarray
    S_z: np.ndarray
    S_phi: np.ndarray
    region_of_signs: np.ndarray
    L: np.ndarray
    K: np.ndarray
    jumps: np.ndarray
    state_names: tuple[str, ...]
    output_names: tuple[str, ...]
    surface_names: tuple[str, ...] = ()
    region_labels: tuple[str, ...] = ()

    def __post_init__(self):
        R, n, _ = np.shape(self.M)
        nb = 1 + 2 * self.n_harmonics
        m = np.shape(self.S_z)[0]
        checks = {
            "M": (self.M, (R, n, n)),
            "N": (self.N, (R, n, nb)),
            "S_z": (self.S_z, (m, n)),
            "S_phi": (self.S_phi, (m, nb)),
            "region_of_signs": (self.region_of_signs, (2**m,)),
            "L": (self.L, (R, len(self.output_names), n)),
            "K": (self.K, (R, len(self.output_names), nb)),
            "jumps": (self.jumps, (m,)),
        }
        for name, (arr, shape) in checks.items():
            a = np.array(arr, dtype=bool if name == "jumps" else (np.intp if name == "region_of_signs" else float))
            if a.shape != shape:
                raise DimensionError(f"PWAModel: '{name}' must have shape {shape}, got {a.shape}")
            a.setflags(write=False)
            object.__setattr__(self, name, a)
        if len(self.state_names) != n:
            raise DimensionError(f"PWAModel: 'state_names' must have {n} entries")
        if not self.surface_names:
            object.__setattr__(self, "surface_names", tuple(f"s{j}" for j in range(m)))
        if not self.region_labels:
            object.__setattr__(self, "region_labels", tuple(f"r{j}" for j in range(R)))

    # -- sizes ---------------------------------------------------------------------------------
    @property
    def n_states(self) -> int:
        return self.M.shape[1]

    @property
    def n_regions(self) -> int:
        return self.M.shape[0]

    @property
    def n_surfaces(self) -> int:
        return self.S_z.shape[0]

    @property
    def n_basis(self) -> int:
        return 1 + 2 * self.n_harmonics

    @property
    def period(self) -> float:
        """Forcing period 2π/Ω."""
        return 2 * np.pi / self.omega

    @property
    def continuous(self) -> bool:
        return not bool(np.any(self.jumps))

    @property
    def Lambda(self) -> np.ndarray:
        """Ω Λ with dφ/dt = Ω Λ φ, shape (1 + 2K, 1 + 2K)."""
        return self.omega * derivative_matrix(self.n_harmonics)

    # -- evaluation ----------------------------------------------------------------------------
    def phi(self, t) -> np.ndarray:
        """φ(t), shape (1 + 2K,) or (n_t, 1 + 2K)."""
        return basis(t, self.omega, self.n_harmonics)

    def switching_values(self, z, t) -> np.ndarray:
        """s_j(z, t); z shape (n,) or (n_t, n), returns (m,) or (n_t, m)."""
        z = np.asarray(z, dtype=float)
        return z @ self.S_z.T + self.phi(t) @ self.S_phi.T

    def sign_pattern(self, s_values) -> int | np.ndarray:
        """Integer pattern with bit j set where s_j ≥ 0."""
        bits = (np.asarray(s_values) >= 0).astype(np.intp)
        return bits @ (1 << np.arange(self.n_surfaces, dtype=np.intp))

    def region(self, z, t) -> int | np.ndarray:
        """Active region index at (z, t) (arrays: one per row)."""
        return self.region_of_signs[self.sign_pattern(self.switching_values(z, t))]

    def rhs(self, t: float, z) -> np.ndarray:
        """ż at (t, z), shape (n,)."""
        r = self.region(z, t)
        return self.M[r] @ z + self.N[r] @ self.phi(t)

    def field_in(self, r: int, t: float, z) -> np.ndarray:
        """The affine field of region r evaluated at (t, z), whatever region (t, z) lies in."""
        return self.M[r] @ z + self.N[r] @ self.phi(t)

    def lift(self, z, t) -> np.ndarray:
        """Full state in the user's coordinates; z shape (n,) or (n_t, n), returns (n_out,) or (n_t, n_out)."""
        z = np.asarray(z, dtype=float)
        t = np.asarray(t, dtype=float)
        r = self.region(z, t)
        ph = self.phi(t)
        if z.ndim == 1:
            return self.L[r] @ z + self.K[r] @ ph
        return self.lift_in(r, z, ph)

    def lift_in(self, regions, z, phi) -> np.ndarray:
        """L_r z + K_r φ row by row, each row in its own region, without a copy of L per row.

        Parameters
        ----------
        regions : ndarray of int, shape (n_t,)
        z : ndarray, shape (n_t, n)
        phi : ndarray, shape (n_t, 1 + 2K)

        Returns
        -------
        ndarray, shape (n_t, n_out)
        """
        regions = np.asarray(regions)
        z = np.asarray(z, dtype=float)
        phi = np.asarray(phi, dtype=float).reshape(len(z), self.n_basis)
        out = np.empty((len(z), len(self.output_names)))
        for r in np.unique(regions):
            sel = regions == r
            out[sel] = z[sel] @ self.L[r].T + phi[sel] @ self.K[r].T
        return out

    def augmented(self, r: int) -> np.ndarray:
        """Autonomous form d/dt (z, φ) = [[M_r, N_r], [0, ΩΛ]] (z, φ), shape (n + nb, n + nb)."""
        n, nb = self.n_states, self.n_basis
        G = np.zeros((n + nb, n + nb))
        G[:n, :n] = self.M[r]
        G[:n, n:] = self.N[r]
        G[n:, n:] = self.Lambda
        return G
