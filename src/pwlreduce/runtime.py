"""The one runtime form shared by the full model and every reduced model.

A :class:`PWAModel` is a piecewise-affine, periodically forced system at one forcing frequency Ω:

    ż = M_r z + N_r φ(t),        r = selector( sign bits of s_j(z, t) ),
    s_j(z, t) = S_z[j] · z + S_phi[j] · φ(t)       (affine switching functions),

with φ(t) the harmonic basis of :mod:`pwlreduce.forcing`.  A min/max matching is one more
switching function (h⁺ − h⁻), the damping switch of Eq. (41) another.  Each region also carries
the affine output map (the ``lift``) that reconstructs the full state in the user's coordinates:

    z_full = L_r z + K_r φ(t).

The selector (:class:`RegionSelector`) is a table over the sign patterns when there are few
surfaces, and a product of small tables over groups of surfaces otherwise (a continuous ROM of a
system with several piecewise-linear elements has one group per fast variable, see
:mod:`pwlreduce.hinge_reduce`), so that 2**n_surfaces is never stored.

Surfaces across which the field jumps (the discontinuous ROM, Eq. 20) are flagged in ``jumps``;
the Filippov layer handles them.  One simulator, one shooting method and one FRC code serve all
models through this form.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ._util import positive_float
from .errors import DimensionError, ModelSizeError
from .forcing import basis, derivative_matrix

__all__ = ["PWAModel", "RegionSelector", "RuntimeCache", "FullModelBase", "ReducedModelBase", "check_omega"]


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


#: at most this many switching surfaces (a sign pattern is one 64-bit integer)
MAX_SURFACES = 62
#: a dense selector table holds at most this many sign patterns
MAX_DENSE_SURFACES = 16
#: at most this many entries in the selector's tables and region index
MAX_SELECTOR_ENTRIES = 1 << 22


@dataclass(frozen=True, eq=False)
class RegionSelector:
    """The region of each sign pattern, as a product of small tables.

    Surfaces are split into groups (factors); factor k reads the bits ``bits[k]`` of the pattern
    (bit j set where s_j ≥ 0), looks up ``tables[k]`` and gives a value in ``range(radix[k])``;
    the region is ``index[Σ_k v_k Π_{l<k} radix_l]``.  A plain table over all 2**m patterns is
    the one-factor case (:meth:`dense`).

    Attributes
    ----------
    bits : tuple of ndarray of int
        Per factor, the surface indices it reads; ``len(bits[k]) ≤ 22``.
    tables : tuple of ndarray of int
        Per factor, shape (2**len(bits[k]),).
    radix : tuple of int
    index : ndarray of int, shape (prod(radix),)
    """

    bits: tuple[np.ndarray, ...]
    tables: tuple[np.ndarray, ...]
    radix: tuple[int, ...]
    index: np.ndarray

    def __post_init__(self):
        if not (len(self.bits) == len(self.tables) == len(self.radix)):
            raise DimensionError("RegionSelector: 'bits', 'tables' and 'radix' must have one entry per factor")
        bits = tuple(np.asarray(b, dtype=np.int64).reshape(-1) for b in self.bits)
        tables = tuple(np.asarray(t, dtype=np.int64).reshape(-1) for t in self.tables)
        size = 1
        for k, (b, t, r) in enumerate(zip(bits, tables, self.radix)):
            if t.shape != (1 << len(b),):
                raise DimensionError(f"RegionSelector: table {k} must have 2**{len(b)} entries, got {t.shape}")
            if len(t) and (t.min() < 0 or t.max() >= r):
                raise DimensionError(f"RegionSelector: table {k} has values outside range({r})")
            size *= int(r)
        if size + sum(len(t) for t in tables) > MAX_SELECTOR_ENTRIES:
            raise ModelSizeError(
                f"RegionSelector: {size} combinations and tables of {sum(len(t) for t in tables)} entries exceed "
                f"the limit of {MAX_SELECTOR_ENTRIES} entries"
            )
        index = np.asarray(self.index, dtype=np.int64).reshape(-1)
        if index.shape != (size,):
            raise DimensionError(f"RegionSelector: 'index' must have {size} entries, got {index.shape}")
        for b, t in zip(bits, tables):
            b.setflags(write=False)
            t.setflags(write=False)
        index.setflags(write=False)
        object.__setattr__(self, "bits", bits)
        object.__setattr__(self, "tables", tables)
        object.__setattr__(self, "radix", tuple(int(r) for r in self.radix))
        object.__setattr__(self, "index", index)

    @classmethod
    def dense(cls, table: Sequence[int] | np.ndarray) -> RegionSelector:
        """The selector of a table over all 2**m patterns."""
        table = np.asarray(table, dtype=np.int64).reshape(-1)
        m = int(len(table)).bit_length() - 1
        if len(table) != 1 << m:
            raise DimensionError(f"RegionSelector.dense: the table must have 2**m entries, got {len(table)}")
        n_regions = int(table.max()) + 1 if len(table) else 1
        return cls((np.arange(m),), (table,), (n_regions,), np.arange(n_regions))

    @classmethod
    def constant(cls, region: int = 0) -> RegionSelector:
        """Every pattern in one region."""
        return cls((), (), (), np.array([region]))

    @property
    def is_dense(self) -> bool:
        """One factor reading the surfaces 0..m-1 in order, with the identity index."""
        return (
            len(self.bits) == 1
            and np.array_equal(self.bits[0], np.arange(len(self.bits[0])))
            and np.array_equal(self.index, np.arange(len(self.index)))
        )

    def __call__(self, pattern) -> int | np.ndarray:
        """Region of a pattern (an int, or an array of them)."""
        pat = np.asarray(pattern, dtype=np.int64)
        flat = np.zeros(pat.shape, dtype=np.int64)
        mul = 1
        for b, t, r in zip(self.bits, self.tables, self.radix):
            sub = np.zeros(pat.shape, dtype=np.int64)
            for q, j in enumerate(b):
                sub |= ((pat >> j) & 1) << q
            flat += t[sub] * mul
            mul *= r
        out = self.index[flat]
        return int(out) if out.ndim == 0 else out

    def relevance(self, n_regions: int, n_surfaces: int) -> np.ndarray:
        """Which surfaces can change each region, shape (n_regions, n_surfaces) of bool.

        ``out[r, j]`` is True where flipping the side of surface j in some pattern of region r
        gives another region.  A region then stays the same while only the other surfaces
        change sides, one at a time or together (each flip keeps the pattern in the region), so
        watching these surfaces is enough; every pattern counts, those no state can have too.
        A surface read by two factors is taken as relevant everywhere.
        """
        radix = np.array(self.radix, dtype=np.int64)
        n_combos = int(np.prod(radix)) if radix.size else 1
        mul = np.cumprod(np.r_[1, radix[:-1]]).astype(np.int64) if radix.size else radix
        combos = np.arange(n_combos, dtype=np.int64)
        digits = [(combos // mul[k]) % radix[k] for k in range(len(radix))]
        # the combinations some pattern gives (each factor's value one its table takes)
        real = np.ones(n_combos, dtype=bool)
        for d, table in zip(digits, self.tables):
            real &= np.isin(d, table)
        out = np.zeros((n_regions, n_surfaces), dtype=bool)
        readers = np.bincount(np.concatenate(self.bits), minlength=n_surfaces) if self.bits else np.zeros(0, int)
        out[:, np.flatnonzero(readers > 1)] = True
        dense = self.is_dense
        for k, (bits, table) in enumerate(zip(self.bits, self.tables)):
            sub = np.arange(len(table))
            for q, j in enumerate(bits.tolist()):
                before, after = table[sub], table[sub ^ (1 << q)]
                moved = before != after
                if dense:  # the value is the region
                    out[before[moved], j] = True
                    continue
                # the factor's value moves a → b: which regions does that leave?
                for a, b in np.unique(np.stack([before[moved], after[moved]], axis=1), axis=0).tolist():
                    at = combos[(digits[k] == a) & real]
                    r0, r1 = self.index[at], self.index[at + (b - a) * mul[k]]
                    out[r0[r0 != r1], j] = True
        return out

    def program(self) -> np.ndarray:
        """The flat int64 encoding the kernel reads (see ``_kernels.region_of``).

        A dense selector is ``[-1, 2, table...]``; a factored one is ``[F, offset of the index,
        then per factor (n_bits, radix, offset of its table, bit positions...), the tables, the
        index]``.
        """
        if self.is_dense:
            return np.concatenate([[-1, 2], self.tables[0]]).astype(np.int64)
        head = [len(self.bits), 0]
        body_len = sum(3 + len(b) for b in self.bits)
        off = 2 + body_len
        entries = []
        for b, t, r in zip(self.bits, self.tables, self.radix):
            entries.extend([len(b), r, off, *b.tolist()])
            off += len(t)
        head[1] = off
        return np.concatenate([np.array(head + entries, dtype=np.int64), *self.tables, self.index]).astype(np.int64)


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
    watched : ndarray of bool, shape (n_regions, n_surfaces), or None
        ``watched[r, j]``: the engine tracks surface j while in region r.  A region need only
        watch the surfaces whose crossing can change it (a lattice ROM's region is left only
        where its own piece meets another); the others' sides are taken again from their values
        where the region is left.  None (the default): every surface everywhere, so that a
        surface that changes no region still reports its crossings as events;
        :meth:`RegionSelector.relevance` gives the surfaces the selector can change a region
        by.  Surfaces across which the field jumps are watched everywhere.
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
    watched: np.ndarray | None = None
    #: the region of each sign pattern (set by __post_init__ from ``region_of_signs``)
    selector: RegionSelector = field(init=False, repr=False)

    def __post_init__(self):
        R, n, _ = np.shape(self.M)
        nb = 1 + 2 * self.n_harmonics
        m = np.shape(self.S_z)[0]
        if m > MAX_SURFACES:
            raise ModelSizeError(f"PWAModel: at most {MAX_SURFACES} switching surfaces, got {m}")
        ros = self.region_of_signs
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
        if int(np.max(selector.index, initial=0)) >= R or int(np.min(selector.index, initial=0)) < 0:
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
        bits = (np.asarray(s_values) >= 0).astype(np.int64)
        return bits @ (np.int64(1) << np.arange(self.n_surfaces, dtype=np.int64))

    def region_of_pattern(self, pattern) -> int | np.ndarray:
        """Region index of a sign pattern (an int, or an array of them)."""
        table = self.region_of_signs
        if isinstance(table, np.ndarray):
            out = table[pattern]
            return int(out) if np.ndim(out) == 0 else out
        return self.selector(pattern)

    def region_of(self, pattern: int) -> int:
        """Region index of one sign pattern."""
        return int(self.region_of_pattern(int(pattern)))

    def region(self, z, t) -> int | np.ndarray:
        """Active region index at (z, t) (arrays: one per row)."""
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
