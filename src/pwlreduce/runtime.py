"""The one runtime form shared by the full model and every reduced model.

A :class:`PWAModel` is a piecewise-affine, periodically forced system at one forcing frequency Ω:

    ż = M_r z + N_r φ(t),        r = selector( sign bits of s_j(z, t) ),
    s_j(z, t) = S_z[j] · z + S_phi[j] · φ(t)       (affine switching functions),

with φ(t) the harmonic basis of :mod:`pwlreduce.forcing`.  A min/max matching is one more
switching function (h⁺ − h⁻), the damping switch of Eq. (41) another.  Each region also carries
the affine output map (the ``lift``) that reconstructs the full state in the user's coordinates:

    z_full = L_r z + K_r φ(t).

The selector (:class:`RegionSelector`, :mod:`pwlreduce.selector`) is a table over the sign
patterns when there are few surfaces, and a product of small tables over groups of surfaces
otherwise (a continuous ROM of a system with several piecewise-linear elements has one group per
fast variable, see :mod:`pwlreduce.hinge_reduce`), so that 2**n_surfaces is never stored; or of
lattice factors evaluated from the sides, with the regions built on first entry (a keyed
selector: :meth:`PWAModel.sync_regions`).

Surfaces across which the field jumps (the discontinuous ROM, Eq. 20) are flagged in ``jumps``;
the Filippov layer handles them.  One simulator, one shooting method and one FRC code serve all
models through this form.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ._util import positive_float
from .errors import DimensionError, ModelSizeError
from .forcing import basis, derivative_matrix
from .selector import MAX_DENSE_SURFACES, MAX_SURFACES, LatticeFactor, RegionIndex, RegionSelector, sides_of_patterns

__all__ = [
    "PWAModel",
    "RegionSelector",
    "LatticeFactor",
    "RegionIndex",
    "RuntimeCache",
    "FullModelBase",
    "ReducedModelBase",
    "check_omega",
]


class RuntimeCache(OrderedDict):
    """The runtime forms of a model's last few frequencies (a continuation visits thousands of Ω)."""

    size = 64

    def __setitem__(self, omega, rt):
        super().__setitem__(omega, rt)
        self.move_to_end(omega)
        while len(self) > self.size:
            self.popitem(last=False)


class FullModelBase:
    """What every full model says of itself, from its system: names, sizes, continuity."""

    kind = "full"
    variant = "full"
    system: object

    def __init__(self, system):
        self.system = system
        self._runtime = RuntimeCache()

    @property
    def state_names(self) -> tuple[str, ...]:
        return self.system.state_names  # type: ignore[attr-defined]

    @property
    def output_names(self) -> tuple[str, ...]:
        return self.system.state_names  # type: ignore[attr-defined]

    @property
    def n_states(self) -> int:
        return self.system.n_states  # type: ignore[attr-defined]

    @property
    def continuous(self) -> bool:
        return True


class ReducedModelBase:
    """What every reduced model says of itself: slow states in, the full state out (its lift)."""

    system: object
    kind: str
    order: object

    @property
    def state_names(self) -> tuple[str, ...]:
        return self.system.slow_names  # type: ignore[attr-defined]

    @property
    def output_names(self) -> tuple[str, ...]:
        return self.system.state_names  # type: ignore[attr-defined]

    @property
    def n_states(self) -> int:
        return self.system.n_slow  # type: ignore[attr-defined]

    @property
    def continuous(self) -> bool:
        """False for the discontinuous ROM of order ≥ 1 (a Filippov system)."""
        return self.kind != "discontinuous" or self.order == 0

    def lift(self, x, t, omega: float) -> np.ndarray:
        """Full state (user coordinates) reconstructed from slow states x at times t.

        Parameters
        ----------
        x : array_like, shape (s,) or (n_t, s)
        t : float or array_like, shape (n_t,)
        omega : float

        Returns
        -------
        ndarray, shape (n,) or (n_t, n)
        """
        return self.runtime(omega).lift(x, t)  # type: ignore[attr-defined]


def check_omega(omega) -> float:
    """Ω as a finite float > 0 (the message names 'omega')."""
    return positive_float(None, "omega", omega)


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
    region_of_signs : ndarray of int, shape (2**n_surfaces,), or RegionSelector
        Region index for each sign pattern; bit j of the pattern is 1 where s_j ≥ 0.  Given as a
        RegionSelector with several factors (many surfaces), the attribute is None and
        :attr:`selector` holds it; look regions up with :meth:`region_of_pattern`.
    L : ndarray, shape (n_regions, n_out, n)
    K : ndarray, shape (n_regions, n_out, 1 + 2K)
    jumps : ndarray of bool, shape (n_surfaces,)
        True for surfaces across which the vector field is discontinuous.
    state_names : tuple of str, length n
    output_names : tuple of str, length n_out
    surface_names : tuple of str, length n_surfaces
    region_labels : tuple of str, length n_regions
    surface_elements : tuple of (str or None), length n_surfaces
        What each switching surface is to the *system*: the name of the system element whose
        switching it is, or None for a surface internal to a reduced model.  A full model's surfaces
        are its elements (one element: ``"h"``, the switching function of Eq. 5).  A reduced model
        has the elements' surfaces, the element's switching condition evaluated on a piece of the
        reduced fast values (the one-element ROMs' h_s,p± = 0 of Eq. 41 on the chosen piece, an
        element's c_j ĥ_p + b_j = 0 on a lattice piece, or an element on the slow states), and
        internal ones: the differences of two pieces (h⁺ − h⁻ of a min/max matching, h_a − h_b of a
        lattice) or ramps of a composition, where the model changes which piece it takes but the
        system switches nothing.  A surface that is both (two pieces that differ by a multiple of
        an element's switching function, stored once) is the element's.  Reports of grazings and
        crossings (continuation, ``simulate --events``) name the element and list the internal
        surfaces apart.  Default (empty): every surface is an element named by its surface name,
        which is right for a model built by hand from a system's own surfaces; a model with
        internal surfaces must say so.
    watched : ndarray of bool, shape (n_regions, n_surfaces), or None
        ``watched[r, j]``: the engine tracks surface j while in region r.  A region need only
        watch the surfaces whose crossing can change it (a lattice ROM's region is left only
        where its own piece meets another); the others' sides are taken again from their values
        where the region is left.  None (the default): every surface everywhere, so that a
        surface that changes no region still reports its crossings as events;
        :meth:`RegionSelector.relevance` gives the surfaces the selector can change a region
        by.  Surfaces across which the field jumps are watched everywhere.
    grow : callable, optional
        For a keyed selector (regions built on first entry, :class:`RegionIndex`): ``grow(r0, r1)``
        gives the rows of regions r0..r1-1 as a dict of ``M``, ``N``, ``L``, ``K`` (leading axis
        r1 - r0), ``watched`` (or None) and ``labels``; :meth:`sync_regions` appends them.
    """

    omega: float
    n_harmonics: int
    M: np.ndarray
    N: np.ndarray
    S_z: np.ndarray
    S_phi: np.ndarray
    region_of_signs: np.ndarray | RegionSelector | None
    L: np.ndarray
    K: np.ndarray
    jumps: np.ndarray
    state_names: tuple[str, ...]
    output_names: tuple[str, ...]
    surface_names: tuple[str, ...] = ()
    region_labels: tuple[str, ...] = ()
    surface_elements: tuple[str | None, ...] = ()
    watched: np.ndarray | None = None
    grow: Callable[[int, int], dict] | None = field(default=None, repr=False)
    #: the region of each sign pattern (set by __post_init__ from ``region_of_signs``)
    selector: RegionSelector = field(init=False, repr=False)

    def __post_init__(self):
        R, n, _ = np.shape(self.M)
        nb = 1 + 2 * self.n_harmonics
        m = np.shape(self.S_z)[0]
        ros = self.region_of_signs
        keyed = isinstance(ros, RegionSelector) and ros.keyed
        if m > MAX_SURFACES and not keyed:
            raise ModelSizeError(
                f"PWAModel: at most {MAX_SURFACES} switching surfaces without a keyed RegionSelector, got {m}"
            )
        if keyed and self.grow is None:
            raise DimensionError("PWAModel: a keyed RegionSelector needs 'grow' (the rows of its regions)")
        if isinstance(ros, RegionSelector):
            selector = ros
            if selector.is_dense and len(selector.bits[0]) == m:
                ros = selector.tables[0]
            else:
                ros = None
                used = np.concatenate(selector.bits) if selector.bits else np.zeros(0, np.int64)
                if used.size and (used.min() < 0 or used.max() >= m):
                    raise DimensionError(f"PWAModel: the region selector reads surfaces outside 0..{m - 1}")
        elif ros is None:
            raise DimensionError(
                "PWAModel: 'region_of_signs' must be a table over the sign patterns or a RegionSelector"
            )
        else:
            if m > MAX_DENSE_SURFACES:
                raise ModelSizeError(
                    f"PWAModel: a table over all sign patterns of {m} surfaces is too large (at most "
                    f"{MAX_DENSE_SURFACES}); give a factored RegionSelector"
                )
            selector = None
        checks = {
            "M": (self.M, (R, n, n)),
            "N": (self.N, (R, n, nb)),
            "S_z": (self.S_z, (m, n)),
            "S_phi": (self.S_phi, (m, nb)),
            "L": (self.L, (R, len(self.output_names), n)),
            "K": (self.K, (R, len(self.output_names), nb)),
            "jumps": (self.jumps, (m,)),
        }
        if ros is not None:
            checks["region_of_signs"] = (ros, (2**m,))
        for name, (arr, shape) in checks.items():
            a = np.array(arr, dtype=bool if name == "jumps" else (np.intp if name == "region_of_signs" else float))
            if a.shape != shape:
                raise DimensionError(f"PWAModel: '{name}' must have shape {shape}, got {a.shape}")
            a.setflags(write=False)
            object.__setattr__(self, name, a)
        if ros is None:
            object.__setattr__(self, "region_of_signs", None)
        else:
            selector = RegionSelector.dense(self.region_of_signs)
        if not keyed and (int(np.max(selector.index, initial=0)) >= R or int(np.min(selector.index, initial=0)) < 0):
            raise DimensionError(f"PWAModel: the region selector gives regions outside 0..{R - 1}")
        object.__setattr__(self, "selector", selector)
        if self.watched is not None:
            w = np.array(self.watched, dtype=bool)
            if w.shape != (R, m):
                raise DimensionError(f"PWAModel: 'watched' must have shape {(R, m)}, got {w.shape}")
            w[:, self.jumps] = True  # the Filippov layer needs every jump surface
            w.setflags(write=False)
            object.__setattr__(self, "watched", w)
        if len(self.state_names) != n:
            raise DimensionError(f"PWAModel: 'state_names' must have {n} entries")
        if not self.surface_names:
            object.__setattr__(self, "surface_names", tuple(f"s{j}" for j in range(m)))
        elements = tuple(self.surface_elements) if len(self.surface_elements) else tuple(self.surface_names)
        if len(elements) != m or any(e is not None and not isinstance(e, str) for e in elements):
            raise DimensionError(
                f"PWAModel: 'surface_elements' must hold {m} entries, each an element name (str) or None (a surface "
                "internal to a reduced model)"
            )
        object.__setattr__(self, "surface_elements", elements)
        if not self.region_labels:
            object.__setattr__(self, "region_labels", tuple(f"r{j}" for j in range(R)))
        if keyed:
            object.__setattr__(self, "_rows", {})
            self.sync_regions()

    # -- regions built on first entry (a keyed selector) -------------------------------------------
    def sync_regions(self) -> bool:
        """Append the rows of the regions the keyed selector has met since (False: none new).

        The arrays are replaced by longer ones (views of buffers grown by doubling); indices of
        the regions already there do not change.
        """
        idx = self.selector.regions
        R0 = self.M.shape[0]
        if idx is None or idx.n_regions <= R0:
            return False
        R1 = idx.n_regions
        rows = self.grow(R0, R1)  # type: ignore[misc]
        m = self.S_z.shape[0]
        if self.watched is not None:
            w = np.ones((R1 - R0, m), bool) if rows.get("watched") is None else np.array(rows["watched"], bool)
            w[:, self.jumps] = True
            rows = {**rows, "watched": w}
        bufs = self._rows  # type: ignore[attr-defined]
        for name in ("M", "N", "L", "K") + (("watched",) if self.watched is not None else ()):
            old = getattr(self, name)
            new = np.asarray(rows[name], dtype=old.dtype).reshape((R1 - R0,) + old.shape[1:])
            buf = bufs.get(name)
            if buf is None or buf.shape[0] < R1:
                buf = np.empty((max(2 * R1, 8),) + old.shape[1:], dtype=old.dtype)
                buf[:R0] = old
                bufs[name] = buf
            buf[R0:R1] = new
            view = buf[:R1]
            view.setflags(write=False)
            object.__setattr__(self, name, view)
        object.__setattr__(self, "region_labels", tuple(self.region_labels) + tuple(rows["labels"]))
        return True

    def region_of_sides(self, sides) -> int | np.ndarray:
        """Region of the sides (m,) or (k, m) of bool (s_j ≥ 0), or ±1 sides (positive: s_j ≥ 0)."""
        sides = np.asarray(sides)
        if sides.dtype != bool:
            sides = sides > 0
        if not self.selector.keyed:
            pat = sides.astype(np.int64) @ (np.int64(1) << np.arange(self.n_surfaces, dtype=np.int64))
            return self.region_of_pattern(int(pat) if pat.ndim == 0 else pat)
        out = self.selector.of_sides(sides)
        self.sync_regions()
        return out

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
    def element_surfaces(self) -> np.ndarray:
        """Mask of the surfaces that are a system element's switching (``surface_elements`` not None), shape (m,)."""
        return np.array([e is not None for e in self.surface_elements], dtype=bool)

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
        """Integer pattern with bit j set where s_j ≥ 0 (Python ints beyond 62 surfaces)."""
        if self.n_surfaces > MAX_SURFACES:
            bits = np.asarray(s_values) >= 0
            flat = [sum(1 << j for j in np.flatnonzero(row).tolist()) for row in bits.reshape(-1, self.n_surfaces)]
            return flat[0] if bits.ndim == 1 else np.array(flat, dtype=object)
        bits = (np.asarray(s_values) >= 0).astype(np.int64)
        return bits @ (np.int64(1) << np.arange(self.n_surfaces, dtype=np.int64))

    def region_of_pattern(self, pattern) -> int | np.ndarray:
        """Region index of a sign pattern (an int, or an array of them)."""
        table = self.region_of_signs
        if isinstance(table, np.ndarray):
            out = table[pattern]
            return int(out) if np.ndim(out) == 0 else out
        if self.selector.keyed:
            return self.region_of_sides(sides_of_patterns(pattern, self.n_surfaces))
        return self.selector(pattern)

    def region_of(self, pattern: int) -> int:
        """Region index of one sign pattern."""
        return int(self.region_of_pattern(int(pattern)))

    def region(self, z, t) -> int | np.ndarray:
        """Active region index at (z, t) (arrays: one per row)."""
        if self.selector.keyed:
            return self.region_of_sides(self.switching_values(z, t) >= 0)
        return self.region_of_pattern(self.sign_pattern(self.switching_values(z, t)))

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
