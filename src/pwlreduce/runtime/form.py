"""The one runtime form shared by the full model and every reduced model.

A :class:`PWAModel` is a piecewise-affine, periodically forced system at one forcing frequency Ω:

    ż = M_r z + N_r φ(t),        r = selector( sign bits of s_j(z, t) ),
    s_j(z, t) = S_z[j] · z + S_phi[j] · φ(t)       (affine switching functions),

with φ(t) the harmonic basis of :mod:`pwlreduce.system.forcing`.  A min/max matching is one more
switching function (h⁺ − h⁻), the damping switch of Eq. (41) another.  Each region also carries
the affine output map (the ``lift``) that reconstructs the full state in the user's coordinates:

    z_full = L_r z + K_r φ(t).

The selector (:class:`RegionSelector`, :mod:`pwlreduce.runtime.selector`) is a table over the sign
patterns when there are few surfaces, and a product of small tables over groups of surfaces
otherwise (a continuous ROM of a system with several piecewise-linear elements has one group per
fast variable, see :mod:`pwlreduce.reduction.rom`), so that 2**n_surfaces is never stored; or of
lattice factors evaluated from the sides, with the regions built on first entry (a keyed
selector: :meth:`PWAModel.sync_regions`).

Surfaces across which the field jumps (the discontinuous ROM, Eq. 20) are flagged in ``jumps``;
the Filippov layer handles them.  One simulator, one shooting method and one FRC code serve all
models through this form.

What does not depend on Ω (M, S_z, L, jumps, the selector, the watched surfaces, names and
labels) is one :class:`RuntimeStructure`, shared by a model's runtime forms at every Ω
(:meth:`RuntimeStructure.at`, :attr:`PWAModel.structure`); :class:`OmegaForm` makes a reduced
model's forms at every Ω from its structure and the Ω-coefficients of what S_phi, N and K are
made of.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from .._util import number_dtype, positive_float
from ..errors import DimensionError, ModelSizeError, NonFiniteError
from ..system.forcing import OmegaPolynomial, basis, derivative_matrix
from .selector import (
    MAX_DENSE_SURFACES,
    MAX_SURFACES,
    LatticeFactor,
    RegionIndex,
    RegionRows,
    RegionSelector,
    sides_of_patterns,
)

__all__ = [
    "PWAModel",
    "RuntimeArrays",
    "GrowingPWAModel",
    "RuntimeStructure",
    "OmegaForm",
    "OmegaRows",
    "RegionSelector",
    "LatticeFactor",
    "RegionIndex",
    "RegionRows",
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


class _ModelFromSystem:
    """Names and sizes of a model, read from its system: its states (the attribute named by
    ``_state_attr``, of size ``_size_attr``) and its outputs, always the full state."""

    system: object
    _state_attr = "state_names"
    _size_attr = "n_states"

    @property
    def state_names(self) -> tuple[str, ...]:
        return getattr(self.system, self._state_attr)

    @property
    def output_names(self) -> tuple[str, ...]:
        return self.system.state_names  # type: ignore[attr-defined]

    @property
    def n_states(self) -> int:
        return getattr(self.system, self._size_attr)


class FullModelBase(_ModelFromSystem):
    """What every full model says of itself, from its system: names, sizes, continuity."""

    kind = "full"
    variant = "full"

    def __init__(self, system):
        self.system = system
        self._runtime = RuntimeCache()

    @property
    def continuous(self) -> bool:
        return True


class ReducedModelBase(_ModelFromSystem):
    """What every reduced model says of itself: slow states in, the full state out (its lift)."""

    kind: str
    order: object
    _state_attr = "slow_names"
    _size_attr = "n_slow"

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


def _frozen(a, dtype, name: str, shape: tuple, share: bool = False) -> np.ndarray:
    """``a`` as a read-only array of ``dtype`` and ``shape``: a copy, or with ``share`` ``a``
    itself when it already is one."""
    if not (share and isinstance(a, np.ndarray) and a.dtype == dtype and not a.flags.writeable):
        a = np.array(a, dtype=dtype)
        a.setflags(write=False)
    if a.shape != shape:
        raise DimensionError(f"PWAModel: '{name}' must have shape {shape}, got {a.shape}")
    return a


class RegionSizes:
    """The sizes of a piecewise-affine system from its arrays M (regions, n, n), S_z (surfaces, n)
    and its number of harmonics."""

    __slots__ = ()
    M: np.ndarray
    S_z: np.ndarray
    n_harmonics: int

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


class RuntimeStructure(RegionSizes):
    """The Ω-independent part of a model's runtime forms: regions, surfaces, selector, lift.

    A :class:`PWAModel` at one Ω is this object plus the arrays that depend on Ω (``omega``,
    ``N``, ``S_phi``, ``K``): for a reduced model M_r = A + B H_r, the surfaces' S_z (the H rows
    of the pieces) and the lift's L_r (its H part) do not depend on Ω; the forcing columns
    (the V of the pieces) do.  A model builds its structure once and makes its runtime form at
    each Ω with :meth:`at`, so that every Ω shares it; the engine keeps its Ω-independent
    per-region data (eigen-decompositions, norms, the selector's program, watch rows) per
    structure (``simulate._regions``), not per runtime form.  A :class:`PWAModel` made from
    arrays by its constructor gets a structure of its own.

    Parameters
    ----------
    n_harmonics, M, S_z, region_of_signs, L, jumps, state_names, output_names, surface_names,
    region_labels, surface_elements, watched, lift_only
        As for :class:`PWAModel` (validated the same way).

    Notes
    -----
    The attributes are read-only copies of the arrays given (``region_of_signs`` is None for a
    factored selector; :attr:`selector` holds the selector either way).  A structure with a keyed
    selector (regions built on first entry) belongs to its one runtime form
    (:class:`GrowingPWAModel`): its region rows are a :class:`RegionRows` (:attr:`rows`), appended
    as trajectories meet regions (:meth:`GrowingPWAModel.sync_regions`).
    """

    n_harmonics: int
    S_z: np.ndarray
    jumps: np.ndarray
    selector: RegionSelector
    region_of_signs: np.ndarray | None
    state_names: tuple[str, ...]
    output_names: tuple[str, ...]
    surface_names: tuple[str, ...]
    surface_elements: tuple[str | None, ...]
    lift_only: np.ndarray | None
    fields: dict
    #: a keyed selector's regions, appended as they are met (M, L, watched, region_labels read
    #: them), or None
    rows: RegionRows | None
    #: the shapes of N, S_phi and K at one Ω (None for a keyed selector's: its regions grow)
    omega_shapes: tuple | None
    #: the region rows of a structure that does not grow (``rows`` None; read through M, L, …)
    _M: np.ndarray
    _L: np.ndarray
    _watched: np.ndarray | None
    _region_labels: tuple[str, ...]

    __slots__ = (
        "n_harmonics",
        "_M",
        "S_z",
        "_L",
        "jumps",
        "selector",
        "region_of_signs",
        "_watched",
        "state_names",
        "output_names",
        "surface_names",
        "_region_labels",
        "surface_elements",
        "lift_only",
        "fields",
        "omega_shapes",
        "rows",
        "__weakref__",
    )

    def __init__(
        self,
        *,
        n_harmonics: int,
        M,
        S_z,
        region_of_signs,
        L,
        jumps,
        state_names,
        output_names,
        surface_names=(),
        region_labels=(),
        surface_elements=(),
        watched=None,
        lift_only=None,
    ):
        set_ = object.__setattr__
        R, n, _ = np.shape(M)
        m = np.shape(S_z)[0]
        ros = region_of_signs
        keyed = isinstance(ros, RegionSelector) and ros.keyed
        if m > MAX_SURFACES and not keyed:
            raise ModelSizeError(
                f"PWAModel: at most {MAX_SURFACES} switching surfaces without a keyed RegionSelector, got {m}"
            )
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
        set_(self, "n_harmonics", n_harmonics)
        set_(self, "rows", None)
        # (float arrays; complex ones only for a builder's complex step, never run)
        set_(self, "_M", _frozen(M, number_dtype(M), "M", (R, n, n)))
        set_(self, "S_z", _frozen(S_z, number_dtype(S_z), "S_z", (m, n)))
        set_(self, "_L", _frozen(L, number_dtype(L), "L", (R, len(output_names), n)))
        jumps = _frozen(jumps, bool, "jumps", (m,))
        set_(self, "jumps", jumps)
        if ros is not None:
            ros = _frozen(ros, np.intp, "region_of_signs", (2**m,))
            selector = RegionSelector.dense(ros)
        set_(self, "region_of_signs", ros)
        assert selector is not None
        if not keyed and (int(np.max(selector.index, initial=0)) >= R or int(np.min(selector.index, initial=0)) < 0):
            raise DimensionError(f"PWAModel: the region selector gives regions outside 0..{R - 1}")
        set_(self, "selector", selector)
        if watched is not None:
            w = np.array(watched, dtype=bool)
            if w.shape != (R, m):
                raise DimensionError(f"PWAModel: 'watched' must have shape {(R, m)}, got {w.shape}")
            w[:, jumps] = True  # the Filippov layer needs every jump surface
            w.setflags(write=False)
            watched = w
        set_(self, "_watched", watched)
        if len(state_names) != n:
            raise DimensionError(f"PWAModel: 'state_names' must have {n} entries")
        set_(self, "state_names", tuple(state_names))
        set_(self, "output_names", tuple(output_names))
        set_(self, "surface_names", tuple(surface_names) or tuple(f"s{j}" for j in range(m)))
        set_(self, "_region_labels", tuple(region_labels) or tuple(f"r{j}" for j in range(R)))
        elements = tuple(surface_elements) if len(surface_elements) else self.surface_names
        if len(elements) != m or any(e is not None and not isinstance(e, str) for e in elements):
            raise DimensionError(
                f"PWAModel: 'surface_elements' must hold {m} entries, each an element name (str) or None (a surface "
                "internal to a reduced model)"
            )
        set_(self, "surface_elements", elements)
        if lift_only is not None:
            lift_only = _frozen(lift_only, bool, "lift_only", (m,))
            if np.any(lift_only & jumps):
                raise DimensionError(
                    "PWAModel: 'lift_only' marks a surface across which the field jumps "
                    f"({[self.surface_names[j] for j in np.flatnonzero(lift_only & jumps)]}): a lift-only "
                    "surface changes neither M nor N"
                )
        set_(self, "lift_only", lift_only)
        if keyed:  # (its regions are appended as they are met: GrowingPWAModel.sync_regions)
            first = {"M": self._M, "L": self._L} | ({} if watched is None else {"watched": watched})
            set_(self, "rows", RegionRows(first, self._region_labels))
        set_(self, "fields", None)
        self._set_fields()
        nb = 1 + 2 * n_harmonics
        set_(self, "omega_shapes", None if keyed else ((R, n, nb), (m, nb), (R, len(output_names), nb)))

    def __setattr__(self, name, value):
        raise AttributeError(f"RuntimeStructure is read-only (attribute {name!r})")

    def _set_fields(self) -> None:
        """The PWAModel fields this structure gives (``fields``, read by :meth:`at`; a keyed
        structure's region rows are its runtime form's, read through :class:`GrowingPWAModel`)."""
        rows = ("M", "L", "region_labels", "watched") if self.rows is not None else ()
        names = tuple(k for k in _STRUCTURE_FIELDS if k not in rows) + ("selector",)
        object.__setattr__(self, "fields", {k: getattr(self, k) for k in names})

    # -- the regions' Ω-independent rows (a keyed selector's grow with its runtime form) ------
    @property
    def M(self) -> np.ndarray:  # type: ignore[override]  # (RegionSizes: an attribute of the classes below)
        """M_r, shape (n_regions, n, n)."""
        return self._M if self.rows is None else self.rows.M

    @property
    def L(self) -> np.ndarray:
        """L_r, shape (n_regions, n_out, n)."""
        return self._L if self.rows is None else self.rows.L

    @property
    def watched(self) -> np.ndarray | None:
        """The surfaces each region watches, shape (n_regions, n_surfaces), or None (all)."""
        if self._watched is None or self.rows is None:
            return self._watched
        return self.rows.watched

    @property
    def region_labels(self) -> tuple[str, ...]:
        return self._region_labels if self.rows is None else self.rows.labels

    # -- sizes ---------------------------------------------------------------------------------
    @property
    def keyed(self) -> bool:
        return self.selector.keyed

    # -- the runtime form at one Ω -------------------------------------------------------------
    def omega_arrays(
        self, N, S_phi, K, share: bool = False, n_regions: int | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(N, S_phi, K) validated against this structure: read-only float copies (with ``share``,
        arrays that already are read-only float arrays are taken as they are).  ``n_regions``:
        the rows N and K have (default the structure's regions; a keyed structure shared by the
        forms at every Ω has the rows of the form that has met the most)."""
        R, n, _ = self.M.shape
        R = R if n_regions is None else n_regions
        nb = 1 + 2 * self.n_harmonics
        return (
            _frozen(N, number_dtype(N), "N", (R, n, nb), share),
            _frozen(S_phi, number_dtype(S_phi), "S_phi", (self.S_z.shape[0], nb), share),
            _frozen(K, number_dtype(K), "K", (R, len(self.output_names), nb), share),
        )

    def at(self, omega: float, N, S_phi, K) -> PWAModel:
        """The runtime form at Ω: this structure and the Ω-dependent arrays.

        Parameters
        ----------
        omega : float
        N : array_like, shape (n_regions, n, 1 + 2K)
        S_phi : array_like, shape (n_surfaces, 1 + 2K)
        K : array_like, shape (n_regions, n_out, 1 + 2K)
            Read-only float arrays are taken as they are (shared, e.g. the full model's S_phi
            and K at every Ω), others copied.
        """
        shapes = self.omega_shapes
        if shapes is None:
            raise DimensionError("RuntimeStructure.at: a keyed selector's structure grows with its runtime form")
        # (_frozen's checks inline: this is every Ω's path)
        for a in (N, S_phi, K):
            if not (isinstance(a, np.ndarray) and a.dtype == float and not a.flags.writeable):
                N, S_phi, K = self.omega_arrays(N, S_phi, K, share=True)
                break
        else:
            if N.shape != shapes[0] or S_phi.shape != shapes[1] or K.shape != shapes[2]:
                N, S_phi, K = self.omega_arrays(N, S_phi, K, share=True)  # (raises)
        rt = object.__new__(PWAModel)
        rt.__dict__.update(self.fields, omega=omega, N=N, S_phi=S_phi, K=K, grow=None, _structure=self)
        return rt


class OmegaForm:
    """A model's runtime forms at every Ω: one :class:`RuntimeStructure` and the Ω-dependent
    arrays as linear maps of a few input rows,

        S_phi(Ω) = G_s Y(Ω),        (N(Ω) rows, then K(Ω) rows) = G_r Y(Ω),

    where Y(Ω) (rows × 1 + 2K) holds what the model's Ω-dependent arrays are made of (the V rows
    of its manifolds' pieces, the slow forcing rows, a constant row).  With Y an
    :class:`~pwlreduce.system.forcing.OmegaPolynomial` the products are taken once per coefficient, so
    a new Ω costs one evaluation of the polynomials; otherwise (the exact manifolds) ``Y`` is a
    function of Ω and the products are taken at each Ω.

    Parameters
    ----------
    structure : RuntimeStructure
    G_s : ndarray, shape (m, n_inputs)
    G_r : ndarray, shape (n_regions (n + n_out), n_inputs)
    Y : OmegaPolynomial of shape (n_inputs, 1 + 2K), or callable Ω ↦ ndarray of that shape
    """

    def __init__(self, structure: RuntimeStructure, G_s: np.ndarray, G_r: np.ndarray, Y):
        self.structure = structure
        R, n, _ = structure.M.shape
        m, q = structure.S_z.shape[0], len(structure.output_names)
        nb = structure.n_basis
        self._split = (R * n, (R, n, nb), (R, q, nb))
        if G_s.shape[0] != m or G_r.shape[0] != R * (n + q):
            raise DimensionError(f"OmegaForm: 'G_s' and 'G_r' must have {m} and {R * (n + q)} rows")
        self.surfaces = OmegaRows(G_s, Y)
        self.regions = OmegaRows(G_r, Y)

    def forcing_derivative(self) -> Callable[[float], np.ndarray] | None:
        """Ω ↦ ∂N_r/∂Ω of every region, shape (n_regions, n, 1 + 2K), exact; None when Y is not a
        polynomial in Ω.  The regions' M do not depend on Ω (the structure is shared by every Ω)."""
        dX = self.regions.derivative()
        if dX is None:
            return None
        e, sN, _ = self._split

        def dN(omega: float) -> np.ndarray:
            return dX(omega)[:e].reshape(sN)

        return dN

    def surface_derivative(self) -> Callable[[float], np.ndarray] | None:
        """Ω ↦ ∂S_phi/∂Ω of the surfaces, shape (n_surfaces, 1 + 2K), exact; None when Y is not
        a polynomial in Ω (the saltation at a jump surface that moves with Ω needs it)."""
        return self.surfaces.derivative()

    def __call__(self, omega: float) -> PWAModel:
        """The runtime form at Ω."""
        S_phi, X = self.surfaces(omega), self.regions(omega)
        if np.count_nonzero(np.isfinite(X)) != X.size or np.count_nonzero(np.isfinite(S_phi)) != S_phi.size:
            raise NonFiniteError(f"the runtime form at Ω = {omega:g} is not finite")
        S_phi.setflags(write=False)
        X.setflags(write=False)  # (its slices become the model's arrays, read-only, no copies)
        e, sN, sK = self._split
        return self.structure.at(omega, X[:e].reshape(sN), S_phi, X[e:].reshape(sK))


def _rows_times(G: np.ndarray, Y: np.ndarray) -> np.ndarray:
    """G Y row by row (einsum's own loops, not BLAS: each row's sum the same whatever the other
    rows, so that the rows of a subset of regions equal those of all of them)."""
    return np.einsum("rw,wb->rb", G, Y)


class OmegaRows:
    """G Y(Ω) (see :class:`OmegaForm`): from G times each Ω-coefficient of Y when Y is an
    OmegaPolynomial, else G Y(Ω) at each Ω.  Row by row the same numbers whatever G's other
    rows (a keyed model's regions built later equal those of a table)."""

    def __init__(self, G: np.ndarray, Y):
        self.G = np.asarray(G, dtype=number_dtype(G))
        if isinstance(Y, OmegaPolynomial):
            self._X: OmegaPolynomial | None = Y.map(lambda c: _rows_times(self.G, c))
            self._Y = None
        else:
            self._X, self._Y = None, Y

    def __call__(self, omega: float) -> np.ndarray:
        if self._X is not None:
            return self._X(omega)
        return _rows_times(self.G, self._Y(omega))  # type: ignore[misc]

    def derivative(self) -> OmegaPolynomial | None:
        """d(G Y)/dΩ as an OmegaPolynomial (exact, :meth:`OmegaPolynomial.derivative`); None when
        Y is not a polynomial in Ω (the exact manifolds)."""
        return None if self._X is None else self._X.derivative()


#: the fields of a PWAModel that make its RuntimeStructure
_STRUCTURE_FIELDS = ("n_harmonics", "M", "S_z", "region_of_signs", "L", "jumps", "state_names", "output_names") + (
    "surface_names",
    "region_labels",
    "surface_elements",
    "watched",
    "lift_only",
)


@dataclass(frozen=True, eq=False)
class RuntimeArrays(RegionSizes):
    """The arrays at one Ω that make a piecewise-affine model's dynamics: Ω, the number K of
    harmonics, the regions' M_r (n_regions, n, n) and N_r (n_regions, n, 1 + 2K) and the surfaces'
    S_z (n_surfaces, n) and S_phi (n_surfaces, 1 + 2K) (ż = M_r z + N_r φ(t), s = S_z z + S_phi φ):
    the first fields of :class:`PWAModel` (see there), and of a model's arrays computed without
    one (:class:`~pwlreduce.reduction.rom.FullModelArrays`)."""

    omega: float
    n_harmonics: int
    M: np.ndarray
    N: np.ndarray
    S_z: np.ndarray
    S_phi: np.ndarray


@dataclass(frozen=True, eq=False)
class PWAModel(RuntimeArrays):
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
    lift_only : ndarray of bool, shape (n_surfaces,), or None
        ``lift_only[j]``: flipping the side of surface j, in any sign pattern, changes neither
        M_r nor N_r, only the lift (L_r, K_r): a reduced model's piece that the slow field does not
        read.  While a run logs no event and tracks no output, the engine does not stop at such
        crossings (:attr:`~pwlreduce.engine.Exact.skip_quiet`).  Where it can enumerate the sign
        patterns (a selector that is not keyed, at most 14 surfaces) it finds them itself and does
        not read this; otherwise it takes this statement on trust (the reduced models' builders
        prove theirs from the structure, docs/lattice.md).  None (the default): no such surface.
    grow : callable, optional
        For a keyed selector (regions built on first entry, :class:`RegionIndex`): ``grow(r0, r1)``
        gives the rows of regions r0..r1-1 as a dict of ``M``, ``N``, ``L``, ``K`` (leading axis
        r1 - r0), ``watched`` (or None) and ``labels``.  Such a model is a :class:`GrowingPWAModel`
        (which ``PWAModel(...)`` makes for a keyed selector); :meth:`sync_regions` appends them.
    """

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
    lift_only: np.ndarray | None = None
    grow: Callable[[int, int], dict] | None = field(default=None, repr=False)
    #: the region of each sign pattern (set by __post_init__ from ``region_of_signs``)
    selector: RegionSelector = field(init=False, repr=False)

    def __new__(cls, *args, **kwargs):
        # a keyed selector's form grows (its regions built on first entry): GrowingPWAModel
        ros = kwargs.get("region_of_signs", args[6] if len(args) > 6 else None)
        if cls is PWAModel and isinstance(ros, RegionSelector) and ros.keyed:
            cls = GrowingPWAModel
        return object.__new__(cls)

    def __post_init__(self):
        # the Ω-independent part validated and made its own object, then the arrays of this Ω
        st = RuntimeStructure(**{k: getattr(self, k) for k in _STRUCTURE_FIELDS})
        if st.keyed:
            raise DimensionError(
                "PWAModel: a keyed RegionSelector's regions are built on first entry: make a GrowingPWAModel "
                "(with 'grow', the rows of its regions)"
            )
        N, S_phi, K = st.omega_arrays(self.N, self.S_phi, self.K)
        self.__dict__.update(st.fields, N=N, S_phi=S_phi, K=K, omega=self.omega, _structure=st)

    @property
    def structure(self) -> RuntimeStructure:
        """The Ω-independent part (shared by the runtime forms of a model at every Ω)."""
        return self._structure  # type: ignore[attr-defined]

    # -- regions built on first entry (a keyed selector) -------------------------------------------
    def sync_regions(self) -> bool:
        """Build the regions the keyed selector has met since (False: none new; always False
        for a model whose regions are all built: only a :class:`GrowingPWAModel` grows)."""
        return False

    def region_of_sides(self, sides) -> int | np.ndarray:
        """Region of the sides (m,) or (k, m) of bool (s_j ≥ 0), or ±1 sides (positive: s_j ≥ 0)."""
        sides = np.asarray(sides)
        if sides.dtype != bool:
            sides = sides > 0
        if not self.selector.keyed:
            if self.n_surfaces > MAX_SURFACES:  # (Python ints: patterns beyond 62 bits)
                flat = [sum(1 << j for j in np.flatnonzero(row).tolist()) for row in sides.reshape(-1, self.n_surfaces)]
                return self.region_of_pattern(flat[0] if sides.ndim == 1 else np.array(flat, dtype=object))
            pat = sides.astype(np.int64) @ (np.int64(1) << np.arange(self.n_surfaces, dtype=np.int64))
            return self.region_of_pattern(int(pat) if pat.ndim == 0 else pat)
        out = self.selector.of_sides(sides)
        self.sync_regions()
        return out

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

    def region_of_pattern(self, pattern) -> int | np.ndarray:
        """Region index of a sign pattern (an int, or an array of them): bit j set where s_j ≥ 0,
        the engine's encoding of the sides (:meth:`region_of_sides`)."""
        table = self.region_of_signs
        if isinstance(table, np.ndarray):
            out = table[pattern]
            return int(out) if np.ndim(out) == 0 else out
        if self.selector.keyed:
            return self.region_of_sides(sides_of_patterns(pattern, self.n_surfaces))
        return self.selector(pattern)

    def region(self, z, t) -> int | np.ndarray:
        """Active region index at (z, t) (arrays: one per row): the region of the sides there."""
        return self.region_of_sides(self.switching_values(z, t) >= 0)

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


class GrowingPWAModel(PWAModel):
    """A :class:`PWAModel` whose regions are built on first entry (a keyed selector).

    Its selector's :class:`RegionIndex` adds a region whenever a trajectory meets a new
    combination of factor values; :meth:`sync_regions` then appends that region's rows, from
    ``grow(r0, r1)``: M, L, the watched surfaces and the labels to the structure's
    :class:`RegionRows` (:attr:`RuntimeStructure.rows`), N and K to this form's own.  ``M``,
    ``N``, ``L``, ``K``, ``watched`` and ``region_labels`` read those rows (read-only views of
    regions 0..n_regions-1), so a model's arrays are never replaced; indices of the regions
    already there do not change.

    A structure may be shared by the forms at every Ω (``structure``, as
    :func:`~pwlreduce.reduction.keyed.growing_form` does): its rows are then those of the form that has met the
    most regions, and each form reads the first of them, as many as it has synced.

    Parameters
    ----------
    structure : RuntimeStructure, optional
        A keyed structure to share (its fields then are not given again).
    **fields
        As for :class:`PWAModel`, with ``region_of_signs`` a keyed :class:`RegionSelector` and
        ``grow`` given; the arrays (usually of no region yet) are the first rows.
    """

    def __init__(self, structure: RuntimeStructure | None = None, **fields):
        grow = fields.pop("grow", None)
        unknown = set(fields) - set(_STRUCTURE_FIELDS) - {"omega", "N", "S_phi", "K"}
        if structure is not None:  # (its fields are the structure's)
            unknown |= set(fields) & set(_STRUCTURE_FIELDS)
        if unknown:
            raise TypeError(f"GrowingPWAModel: unexpected fields {sorted(unknown)}")
        if grow is None:
            raise DimensionError("PWAModel: a keyed RegionSelector needs 'grow' (the rows of its regions)")
        st = structure
        if st is None:
            st = RuntimeStructure(**{k: fields[k] for k in _STRUCTURE_FIELDS if k in fields})
        if not st.keyed:
            raise DimensionError("GrowingPWAModel: 'region_of_signs' must be a keyed RegionSelector")
        N, K = np.asarray(fields["N"]), np.asarray(fields["K"])
        if structure is not None and (N.shape[0] or K.shape[0]):
            raise DimensionError(
                "GrowingPWAModel: a form on a shared structure starts with no regions (N, K of 0 rows)"
            )
        # (a form's own structure has its rows, N and K one per region; a shared one may have more)
        N, S_phi, K = st.omega_arrays(N, fields["S_phi"], K, n_regions=None if structure is None else 0)
        self.__dict__.update(
            st.fields, omega=fields["omega"], S_phi=S_phi, grow=grow, _structure=st, _rows=RegionRows({"N": N, "K": K})
        )
        self.sync_regions()

    @classmethod
    def on_shared(cls, structure: RuntimeStructure, omega: float, S_phi, N, K, grow) -> GrowingPWAModel:
        """A form at Ω on a shared keyed ``structure`` whose rows hold every region its index has
        met, with those regions' N and K given: what ``GrowingPWAModel(structure, ..., grow=grow)``
        makes after its first :meth:`sync_regions`, without checking the structure's fields again
        (a continuation makes one per Ω it evaluates).

        Parameters
        ----------
        structure : RuntimeStructure
            Keyed, shared by the forms at every Ω; ``structure.rows`` has at least ``len(N)`` regions.
        omega : float
        S_phi : ndarray, shape (n_surfaces, 1 + 2K)
        N : ndarray, shape (n_regions, n, 1 + 2K)
        K : ndarray, shape (n_regions, n_out, 1 + 2K)
            The rows of regions 0..n_regions-1 of the index (copied).
        grow : callable
            As for the constructor: the rows of regions met later.
        """
        nb = 1 + 2 * structure.n_harmonics
        R, n = N.shape[0], structure.S_z.shape[1]
        rows, index = structure.rows, structure.selector.regions
        if (
            not structure.keyed
            or rows is None
            or index is None
            or rows.n < R
            or index.n_regions != R
            or N.shape != (R, n, nb)
            or K.shape != (R, len(structure.output_names), nb)
            or S_phi.shape != (structure.S_z.shape[0], nb)
        ):
            raise DimensionError("GrowingPWAModel.on_shared: rows that do not fit the shared structure")
        S_phi = np.array(S_phi, dtype=number_dtype(S_phi))
        S_phi.setflags(write=False)
        rt = object.__new__(cls)
        rt.__dict__.update(
            structure.fields, omega=omega, S_phi=S_phi, grow=grow, _structure=structure,
            _rows=RegionRows({"N": N, "K": K}),
        )  # fmt: skip
        return rt

    @property
    def n_regions(self) -> int:
        return self._rows.n  # type: ignore[attr-defined]

    @property
    def n_states(self) -> int:
        return self.structure.S_z.shape[1]

    def _own(self, a: np.ndarray) -> np.ndarray:
        """The rows of this form's regions of a structure's array (shared: it may have more)."""
        n = self._rows.n  # type: ignore[attr-defined]
        return a if a.shape[0] == n else a[:n]

    @property
    def M(self) -> np.ndarray:  # type: ignore[override]
        return self._own(self.structure.M)

    @property
    def L(self) -> np.ndarray:
        return self._own(self.structure.L)

    @property
    def watched(self) -> np.ndarray | None:
        w = self.structure.watched
        return None if w is None else self._own(w)

    @property
    def region_labels(self) -> tuple[str, ...]:
        labels = self.structure.region_labels
        n = self._rows.n  # type: ignore[attr-defined]
        return labels if len(labels) == n else labels[:n]

    @property
    def N(self) -> np.ndarray:
        return self._rows.N  # type: ignore[attr-defined]

    @property
    def K(self) -> np.ndarray:
        return self._rows.K  # type: ignore[attr-defined]

    def sync_regions(self) -> bool:
        """Append the rows of the regions the keyed selector has met since (False: none new)."""
        idx = self.selector.regions
        rows = self._rows  # type: ignore[attr-defined]
        if idx is None or idx.n_regions <= rows.n:
            return False
        got = self.grow(rows.n, idx.n_regions)  # type: ignore[misc]
        static = self.structure.rows
        assert static is not None
        base = rows.n
        if static.n < idx.n_regions:  # (a shared structure may have them: another form's syncs)
            if "watched" in static.names:  # (the Filippov layer needs every jump surface)
                w = got.get("watched")
                w = np.ones((idx.n_regions - base, self.n_surfaces), bool) if w is None else np.array(w, dtype=bool)
                w[:, self.jumps] = True
                got = {**got, "watched": w}

            def part(r0: int, r1: int) -> dict:
                # (the rows r0..r1-1 of those grown, base..n_regions-1: the structure may have more than this form)
                return {k: v[r0 - base : r1 - base] for k, v in got.items() if v is not None}

            static.extend(idx.n_regions, part)
        rows.extend(idx.n_regions, lambda r0, r1: got)
        return True
