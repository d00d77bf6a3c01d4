"""Reduced models of hinge-form systems with several elements (:mod:`pwlreduce.system.hinge`).

Everything happens in the normal form of :meth:`HingeSystem.normal_form` and is lifted back.
Every region σ that occurs has its slow manifold y = h_σ(x, t) (``order`` N or exact, Eq. 14);
each fast variable i therefore has the affine *pieces* h_σ,i.  The models:

* **critical**: the pieces at ε = 0 form a continuous piecewise-affine function (the critical
  manifold, Prop. 1 generalised); it is written exactly as a max–min lattice of its pieces
  (Ovchinnikov 2002, below) and the slow field is evaluated at ε = 0.
* **discontinuous**: the region is the one the critical manifold is in (Eq. 20 generalised);
  there the order-N pieces h_σ are used.  The field jumps across the elements' surfaces
  (a Filippov system).
* **matched** (continuous): each fast variable is a lattice of its order-N pieces,

      ĥ_i(x, t) = max_g min_{σ ∈ G_g} h_σ,i(x, t),

  continuous because max and min of affine functions are.  The groups G_g are chosen per fast
  variable: ``"min"`` (one group: the smallest piece), ``"max"`` (singletons: the largest),
  a region label (that region's piece everywhere) or ``"far-field"``, the a priori choice of
  :func:`lattice_choices`: Ovchinnikov's groups S_σ = {τ : h_τ,i ≥ h_σ,i on region σ} computed
  on the critical manifold, which reproduce each region's piece deep inside that region and
  reduce to the paper's far-field choice of min or max for one element (docs/lattice.md).
  The elements' activity on the reduced model follows the matched fast values (Eq. 41
  generalised): element j is active where c_j ĥ_p + b_j ≥ 0, ỹ_p its normal-form coordinate.

In the runtime form the surfaces are the pairwise differences of the pieces of each fast
variable and the elements' switching values on each piece (shared surfaces appear once); the
region selector is a product of one table per fast variable (:class:`~pwlreduce.runtime.RegionSelector`),
or, for a continuous ROM whose tables would be too large (the full car at order 1), of one
:class:`~pwlreduce.runtime.selector.LatticeFactor` per fast variable with its regions built as
trajectories enter them (a keyed selector, :class:`~pwlreduce.runtime.selector.RegionIndex`).
"""

from __future__ import annotations

import itertools
import warnings
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .._util import number_dtype, real_or_complex, user_stacklevel
from ..errors import (
    CompositionError,
    CompositionWarning,
    CoupledClassesError,
    ElementError,
    ModelSizeError,
    ParameterError,
    RepellingManifoldError,
)
from ..runtime.form import (
    FullModelBase,
    OmegaForm,
    OmegaRows,
    PWAModel,
    ReducedModelBase,
    RuntimeArrays,
    RuntimeCache,
    check_omega,
)
from ..runtime.selector import MAX_SURFACES, LatticeFactor, RegionIndex, RegionSelector, values_of_keys
from ..system.forcing import OmegaPolynomial
from ..system.hinge import HingeNormalForm, HingeSystem, RealPartDecisions, as_hinge, region_matrices
from .bridged import BridgedComposition
from .keyed import HingePieces, keyed_runtime, omega_form, surface_rows, watched_surfaces
from .lattice import HINGE_RULES, Composition, lattice_choices
from .manifolds import AffineManifold, parse_order, region_manifold
from .matching import PairMatching, a_priori_rules

__all__ = ["FullModel", "ReducedModel", "reduce_hinge"]

#: at most this many surfaces read by one fast variable's table
MAX_FACTOR_BITS = 20
#: at most this many regions in a reduced model's runtime form (regions built up front)
MAX_REGIONS = 4096
#: runtime forms a model with regions built on first entry keeps (each holds the engine data of the
#: regions met at its Ω, about 60 kB a region for the full car's 488 surfaces)
KEYED_RUNTIME_FORMS = 8
#: at most this many elements for the bridged composition across coupled classes (``auto``): it keeps
#: every Möbius term there (none is a tie), and on random systems of 4 coupled elements it took
#: seconds to build and seconds a period to run where the far-field lattice took a fraction of one
#: (stop 42), so beyond it ``auto`` is the far-field lattice
MAX_COUPLED_ELEMENTS = 3
#: what the warning of ``reduce(system, "auto")`` on a system whose critical manifold couples two
#: classes of elements says was measured (bench/bench_holdout.py, bench/results/holdout.md)
COUPLED_MEASURED = (
    "on three held-out systems of this kind (bench/results/holdout.md) its error was 0.02-0.37 of the "
    "far-field lattice's and 0.15-54 times the discontinuous ROM's"
)


def _nearest_pattern(pat: int, patterns: Sequence[int]) -> int:
    """The occurring pattern with the fewest bits differing from ``pat`` (lowest on ties)."""
    return min(patterns, key=lambda p: (bin(p ^ pat).count("1"), p))


def _nearest_indices(m: int, patterns: Sequence[int]) -> np.ndarray:
    """For every pattern of m bits, the index in ``patterns`` of :func:`_nearest_pattern`'s choice.

    An occurring pattern is its own; the others are found by one vectorised popcount each
    (12 elements: 4096 patterns, formerly 16.8 million Python comparisons, 23 s).
    """
    arr = np.asarray(patterns, dtype=np.int64)
    where = {int(p): i for i, p in enumerate(patterns)}
    out = np.empty(1 << m, dtype=np.int64)
    for p in range(1 << m):
        i = where.get(p)
        if i is None:
            i = int(np.lexsort((arr, np.bitwise_count(arr ^ p)))[0])
        out[p] = i
    return out


@dataclass(frozen=True, eq=False)
class FullModelArrays(RuntimeArrays):
    """The arrays of a full model's runtime form at one Ω (:meth:`FullModel.runtime_arrays`): those of
    :class:`~pwlreduce.runtime.PWAModel` of the same names, and the names that fix its structure (the
    region table is a function of the region labels, i.e. of the occurring sign patterns)."""

    L: np.ndarray
    K: np.ndarray
    state_names: tuple[str, ...]
    surface_names: tuple[str, ...]
    region_labels: tuple[str, ...]

    @property
    def output_names(self) -> tuple[str, ...]:
        return self.state_names


class FullModel(FullModelBase):
    """The full system in the runtime form: a region per occurring pattern of the elements, one
    surface n_jᵀz + b_j per element (E⁻¹ applied: M_σ = E⁻¹ K_σ, N_σ(Ω) = E⁻¹ R_σ(Ω)).

    Parameters
    ----------
    system : HingeSystem or CPWLSystem
        A CPWLSystem is taken in its hinge form (:meth:`~pwlreduce.system.hinge.HingeSystem.from_cpwl`,
        one element named ``h``); ``system`` is that form, ``source`` what was given.
    """

    system: HingeSystem

    def __init__(self, system):
        self.source = system
        super().__init__(as_hinge(system, "system"))
        self._form: tuple | None = None  # (structure, N(Ω), S_phi, K): built at the first Ω

    def _regions(self) -> tuple[int, ...]:
        """The patterns in region order: the paper's (+, −) for one element, else ascending."""
        pats = self.system.patterns
        return tuple(sorted(pats, reverse=True)) if self.system.n_elements == 1 else pats

    def runtime(self, omega: float) -> PWAModel:
        """The model at forcing frequency Ω (its structure built once, N(Ω) from Ω-coefficients)."""
        omega = check_omega(omega)
        got = self._runtime.get(omega)
        if got is not None:
            return got
        if self._form is None:
            self._runtime[omega] = rt0 = self._first(omega)
            return rt0
        structure, N, S_phi, K = self._form
        self._runtime[omega] = rt = structure.at(omega, N(omega), S_phi, K)
        return rt

    def _first(self, omega: float) -> PWAModel:
        """The runtime form at the first Ω, and the structure and N(Ω) kept for the others: the
        regions' M do not depend on Ω; N(Ω) = Σ Ω^j N_j (delays rotated)."""
        sys = self.system
        a, N = self._full_arrays(omega)
        rt0 = PWAModel(
            omega=a.omega,
            n_harmonics=a.n_harmonics,
            M=a.M,
            N=a.N,
            S_z=a.S_z,
            S_phi=a.S_phi,
            region_of_signs=_nearest_indices(sys.n_elements, self._regions()),
            L=a.L,
            K=a.K,
            jumps=np.zeros(sys.n_elements, bool),
            state_names=a.state_names,
            output_names=a.output_names,
            surface_names=a.surface_names,
            region_labels=a.region_labels,
        )
        self._form = (rt0.structure, N, rt0.S_phi, rt0.K)
        return rt0

    def _full_arrays(self, omega: float) -> tuple[FullModelArrays, OmegaPolynomial]:
        """The arrays at Ω of the regions in region order, and N as an OmegaPolynomial (for the other Ω)."""
        (arrays,), N = full_arrays([self], omega)
        return arrays, N.map(lambda c: c[0])

    def runtime_arrays(self, omega: float) -> FullModelArrays:
        """The arrays of :meth:`runtime` at Ω (M, N, S_z, S_phi; L = I and K = 0) and what names its
        structure, without the runtime form itself: all that a complex step's rebuild of the model
        needs (:class:`~pwlreduce.sensitivity.ComplexStepDerivative`), the same numbers as
        :meth:`runtime`'s, and no PWAModel, region table or engine data built."""
        return self._full_arrays(check_omega(omega))[0]

    def forcing_derivative(self) -> OmegaPolynomial:
        """∂N_σ/∂Ω of every region σ as an OmegaPolynomial of shape (n_regions, n, 1 + 2K): the
        regions' M do not depend on Ω, so this is all of ∂F/∂Ω (the closed form of
        :mod:`pwlreduce.branches._sensitivity`; the same in every region, as the regions'
        forcing differs only by constants)."""
        if self._form is None:
            self.runtime(1.0)
        assert self._form is not None
        return self._form[1].derivative()

    def __repr__(self) -> str:
        return f"FullModel({self.system.name}, {self.system.n_elements} element(s), eps={self.system.eps:g})"


def full_arrays(models: Sequence[FullModel], omega: float) -> tuple[list[FullModelArrays], OmegaPolynomial]:
    """The runtime arrays at Ω of B full models of one structure (a model and its complex-step
    rebuilds: the same states, elements, regions and forcing delays) and their N as one
    OmegaPolynomial of shape (B, R, n, 1 + 2K), in one stacked pass over the models
    (:func:`~pwlreduce.system.hinge.region_matrices`): M_σ = E⁻¹ K_σ(ε), N_σ(Ω) = E⁻¹ (R(Ω) +
    c_σ φ_0ᵀ), each model at its own ε."""
    pats = models[0]._regions()
    systems = [m.system for m in models]
    sy0 = systems[0]
    n, R, nb = sy0.n_states, len(pats), sy0.forcing.n_basis
    forcings = [sy.forcing.parts() for sy in systems]
    taus = [tau for tau, _ in forcings[0]]
    for m, f in zip(models, forcings):
        if m._regions() != pats or [tau for tau, _ in f] != taus or m.system.n_states != n:
            raise ParameterError("full_arrays: the models are not of one structure (regions, states, forcing delays)")
    K, const = region_matrices(systems, pats)
    eps = np.array([real_or_complex(sy.eps) for sy in systems])
    scale = np.stack([sy.row_scale() for sy in systems])  # E⁻¹ of each system, (B, n)
    # R(Ω) at each ε (the forcing's ε-coefficients summed), the regions' constants on φ_0 = 1, E⁻¹
    parts = []
    for q, tau in enumerate(taus):
        cs = [f[q][1] for f in forcings]  # (n_eps, n_pow, n, nb) each
        d_eps, d_pow = max(c.shape[0] for c in cs), max(c.shape[1] for c in cs)
        C = np.zeros((len(systems), d_eps, d_pow, n, nb), dtype=number_dtype(*cs))
        for b, c in enumerate(cs):
            C[b, : c.shape[0], : c.shape[1]] = c
        C = np.einsum("bi,bijxk->jbxk", eps[:, None] ** np.arange(d_eps), C)  # (n_pow, B, n, nb)
        C = np.repeat(C[:, :, None], R, axis=2)  # (n_pow, B, R, n, nb)
        if tau == 0.0 and np.any(const):
            C = C.astype(np.result_type(C.dtype, const.dtype))
            C[0, :, :, :, 0] += const
        parts.append((tau, C * scale[:, None, :, None]))
    N = OmegaPolynomial(tuple(parts))
    NO = N(omega)
    L, Kout = np.stack([np.eye(n)] * R), np.zeros((R, n, nb))
    L.setflags(write=False)
    Kout.setflags(write=False)
    M = K * scale[:, None, :, None]
    out = []
    for b, sy in enumerate(systems):
        S_phi = np.zeros((sy.n_elements, nb), dtype=number_dtype(*[e.offset for e in sy.elements]))
        S_phi[:, 0] = [e.offset for e in sy.elements]
        out.append(
            FullModelArrays(
                omega=omega,
                n_harmonics=sy.forcing.n_harmonics,
                # (M of HingeSystem.first_order_matrices, without its N(Ω), which N gives for every Ω)
                M=M[b],
                N=NO[b],
                S_z=np.array([e.normal for e in sy.elements]),
                S_phi=S_phi,
                L=L,
                K=Kout,
                state_names=sy.state_names,
                surface_names=sy.element_names,
                region_labels=tuple(sy.label(p) for p in pats),
            )
        )
    return out, N


# -- the structure of a reduced model's runtime form -------------------------------------------------


def _term_row(term, sel, nf: HingeSystem, scales, e0) -> np.ndarray:
    """The row (S_z, S_phi) of a surface term at the pieces ``sel`` of one Ω.

    Terms: ("pair", i, a, b): h_a,i − h_b,i; ("elem", i, j, u): c_j h_u,i + b_j (element j on the
    piece of region u of its normal-form coordinate i); ("slow", j): n_j,x·x + b_j.
    """
    kind = term[0]
    s = nf.n_slow
    if kind == "pair":
        _, i, a, b = term
        return np.concatenate([sel[a].H[i] - sel[b].H[i], sel[a].V[i] - sel[b].V[i]])
    if kind == "elem":
        _, i, j, u = term
        e = nf.elements[j]
        return np.concatenate([scales[j] * sel[u].H[i], scales[j] * sel[u].V[i] + e.offset * e0])
    _, j = term
    e = nf.elements[j]  # (an O(ε) fast part of its normal is refused by the lattices: critical and
    return np.concatenate([e.normal0[:s], e.offset * e0])  # discontinuous ROMs switch at ε = 0)


def _unit(v: np.ndarray) -> tuple[np.ndarray, int]:
    """v/|v| with its leading entry positive, and the sign used (of the real part: the structure is
    decided at a complex step's real point)."""
    v = np.real(v)
    u = v / np.linalg.norm(v)
    sign = 1 if u[np.flatnonzero(np.abs(u) > 1e-12)[0]] > 0 else -1
    return u * sign, sign


@dataclass(frozen=True, eq=False)
class _Structure:
    """The Ω-independent part of a hinge ROM's runtime form (checked again at every Ω).

    Attributes
    ----------
    merged : list of (i, p, q)
        Region p's piece of fast variable i is region q's (the same affine function).
    terms : list of (surface, term, sign)
        Every surface term and the surface it is (up to a factor of that sign).
    first : list of term
        The defining term of each surface.
    names, jumps : list
    selector : RegionSelector
    keys : ndarray of int, shape (n_regions, 1 + f), or None
        Per region: its element pattern and the region whose piece each fast variable takes
        (None for a keyed selector: its RegionIndex holds them, as the regions are met).
    watched : ndarray of bool, shape (n_regions, n_surfaces), or None
        The surfaces each region's engine run tracks (PWAModel.watched); None: all of them (or a
        keyed selector's, computed per region from ``factors``).
    factors : list
        Per factor: (surfaces read, table, radix, decoding, surfaces of its terms), see hinge_keyed.watched_surfaces.
    """

    merged: list
    terms: list
    first: list
    names: list
    jumps: list
    selector: RegionSelector
    keys: np.ndarray | None
    watched: np.ndarray | None
    factors: list

    def holds(self, sel, nf, scales, e0) -> bool:
        """Whether the merged pieces and surfaces are still merged at these pieces."""
        for i, p, q in self.merged:
            a = np.r_[sel[p].H[i], sel[p].V[i]]
            b = np.r_[sel[q].H[i], sel[q].V[i]]
            if np.max(np.abs(a - b)) > 1e-13 * max(1.0, float(np.max(np.abs(a)))):
                return False
        units = [_unit(_term_row(t, sel, nf, scales, e0)) for t in self.first]
        for k, t, sign in self.terms:
            v = _term_row(t, sel, nf, scales, e0)
            if not np.any(v):
                return False
            u, sg = _unit(v)
            if sg * units[k][1] != sign or np.max(np.abs(u - units[k][0])) > 1e-12:
                return False
        return True


def _unique_pieces(pats, h: dict[int, AffineManifold], i: int):
    """Representative patterns of the distinct pieces of fast variable i, and piece index per pattern."""
    reps: list[int] = []
    index: dict[int, int] = {}
    scale = max(1.0, max(float(np.max(np.abs(np.r_[m.H[i], m.V[i]]))) for m in h.values()))
    for p in pats:
        row = np.r_[h[p].H[i], h[p].V[i]]
        for k, q in enumerate(reps):
            if np.max(np.abs(np.r_[h[q].H[i], h[q].V[i]] - row)) <= 1e-13 * scale:
                index[p] = k
                break
        else:
            index[p] = len(reps)
            reps.append(p)
    return reps, index


def _lattice_table(n_bits: int, groups, n_u: int, mine, pair_bit, elem_bit, chunk: int = 1 << 15) -> np.ndarray:
    """A fast variable's factor table: for every side pattern ``sub`` of its ``n_bits`` surfaces
    (bit q: the side of its q-th surface), the piece the max–min lattice takes and its own
    elements' sides on that piece, as ``top + n_u * element bits``; shape (2**n_bits,).

    The lattice is max over ``groups`` of the min over each group (h_a ≥ h_b read from the pair
    surfaces ``pair_bit[(a, b)]``, a < b; the first piece that is ≤ every other of its group, then
    the first group minimum ≥ every other), ``elem_bit[(j, u)]`` the side of element j on piece u.
    Evaluated for all patterns at once, ``chunk`` at a time (2**20 patterns at most)."""
    out = np.empty(1 << n_bits, dtype=np.int64)
    live = sorted({a for g in groups for a in g})
    for start in range(0, out.size, chunk):
        sub = np.arange(start, min(out.size, start + chunk), dtype=np.int64)

        def bit(pos_sign, sub=sub):
            pos, sg = pos_sign
            v = (sub >> pos) & 1
            return v if sg > 0 else 1 - v

        ge = np.ones((n_u, n_u, sub.size), dtype=bool)  # ge[a, b]: h_a ≥ h_b
        for a in live:
            for b in live:
                if a < b:
                    ge[a, b] = bit(pair_bit[(a, b)]).astype(bool)
                    ge[b, a] = ~ge[a, b]
        cols = np.arange(sub.size)
        mins = []
        for g in groups:
            pick = np.full(sub.size, g[0], dtype=np.int64)
            found = np.zeros(sub.size, dtype=bool)
            for a in g:
                take = ~found & np.all([ge[b, a] for b in g], axis=0)
                pick[take] = a
                found |= take
            mins.append(pick)
        top = mins[0].copy()
        found = np.zeros(sub.size, dtype=bool)
        for ma in mins:
            take = ~found & np.all([ge[ma, mb, cols] for mb in mins], axis=0)
            top[take] = ma[take]
            found |= take
        ebits = np.zeros(sub.size, dtype=np.int64)
        for q, j in enumerate(mine):
            side = np.zeros((n_u, sub.size), dtype=np.int64)
            for u in live:
                side[u] = bit(elem_bit[(j, u)])
            ebits |= side[top, cols] << q
        out[sub] = top + n_u * ebits
    return out


def _build_structure(model, sel) -> _Structure:
    """Surfaces, factor tables and regions of a hinge ROM from its selecting pieces at one Ω."""
    nfo = model.normal_form
    nf = nfo.system
    f, m, nb = nf.n_fast, nf.n_elements, nf.forcing.n_basis
    pats = nf.patterns
    e0 = np.zeros(nb)
    e0[0] = 1.0
    tag = "h_c" if (model.kind != "matched" or model.order == 0) else "h_s"
    jump = model.kind == "discontinuous" and not model.continuous
    units: list[np.ndarray] = []
    first: list = []
    terms: list = []
    names: list[str] = []
    jumps: list[bool] = []
    merged: list = []

    signs: list[int] = []

    # the surfaces' unit rows, a term's found again by one vectorised comparison with all of them
    # (the first within 1e-12; a system of many elements has thousands)
    stack = np.zeros((0, 0))  # rows 0..len(units)-1 are the units

    def add(term, name: str, is_jump: bool = False) -> tuple[int, int]:
        """(surface, sign): the term is the surface's row (the first term's) times a factor of that sign."""
        nonlocal stack
        u, sign = _unit(_term_row(term, sel, nf, nfo.scales, e0))
        k = None
        if units:
            close = np.flatnonzero(np.max(np.abs(stack[: len(units)] - u), axis=1) <= 1e-12)
            k = int(close[0]) if close.size else None
        if k is not None:
            jumps[k] = jumps[k] or is_jump
            terms.append((k, term, sign * signs[k]))
            return k, sign * signs[k]
        if stack.shape[0] <= len(units):
            grown = np.empty((2 * len(units) + 8, u.size))
            if units:
                grown[: len(units)] = stack[: len(units)]
            stack = grown
        stack[len(units)] = u
        units.append(u)
        signs.append(sign)
        first.append(term)
        names.append(name)
        jumps.append(is_jump)
        return len(units) - 1, 1

    factors: list = []  # per factor: (surfaces read, table, radix, decoding, surfaces of the terms)
    lattices: list = []  # per fast variable: its LatticeFactor (a keyed selector)
    for i in range(f):
        reps, index = _unique_pieces(pats, sel, i)
        merged.extend((i, p, reps[index[p]]) for p in pats if reps[index[p]] != p)
        groups = [sorted({index[nf.pattern(lb)] for lb in g}) for g in model.choices[i].groups]
        live = sorted({u for g in groups for u in g})
        bits: list[int] = []

        def read(k_sign, bits=bits):
            k, sg = k_sign
            if k not in bits:
                bits.append(k)
            return bits.index(k), sg

        fn = nf.fast_names[i]
        pair_ks = {
            (a, b): add(
                ("pair", i, reps[a], reps[b]), f"{tag}_{fn}[{nf.label(reps[a])}] - {tag}_{fn}[{nf.label(reps[b])}]"
            )
            for a, b in itertools.combinations(live, 2)
        }
        pair_bit = {key: read(ks) for key, ks in pair_ks.items()}
        mine = [j for j in range(m) if nfo.pivots[j] == i]
        elem_ks = {
            (j, u): add(("elem", i, j, reps[u]), f"{nf.elements[j].name} on {tag}_{fn}[{nf.label(reps[u])}]", jump)
            for j in mine
            for u in live
        }
        elem_bit = {key: read(ks) for key, ks in elem_ks.items()}
        n_u = len(reps)
        pair = np.full((n_u, n_u), -1, dtype=np.int64)
        elem = np.full((len(mine), n_u), -1, dtype=np.int64)
        for (a, b), (k, sg) in pair_ks.items():
            pair[a, b] = 2 * k + int(sg > 0)
        for (j, u), (k, sg) in elem_ks.items():
            elem[mine.index(j), u] = 2 * k + int(sg > 0)
        lattices.append(LatticeFactor(n_u, tuple(tuple(g) for g in groups), pair, elem))
        surf = ({key: k for key, (k, _) in pair_ks.items()}, {key: k for key, (k, _) in elem_ks.items()})
        factors.append((bits, None, n_u << len(mine), ("fast", i, reps, mine, pair_bit, elem_bit), surf))
    slow_el = [j for j in range(m) if nfo.pivots[j] is None]
    if slow_el:
        read_s = [add(("slow", j), nf.elements[j].name, jump) for j in slow_el]
        table = np.zeros(1 << len(slow_el), dtype=np.int64)
        for sub in range(1 << len(slow_el)):
            table[sub] = sum(
                (((sub >> q) & 1) if sg > 0 else 1 - ((sub >> q) & 1)) << q for q, (_, sg) in enumerate(read_s)
            )
        factors.append(([k for k, _ in read_s], table, 1 << len(slow_el), ("slow", slow_el), None))

    radix = [fac[2] for fac in factors]
    n_combos = int(np.prod(radix)) if radix else 1
    wide = [(nf.fast_names[fac[3][1]], len(fac[0]), fac[3]) for fac in factors[:f] if len(fac[0]) > MAX_FACTOR_BITS]
    # a continuous ROM whose tables or regions would be too large: lattice factors, regions built on first entry
    keyed = model.kind == "matched" and (bool(wide) or n_combos > MAX_REGIONS * 16 or len(units) > MAX_SURFACES)
    if wide and not keyed:
        fn, n_bits, dec = wide[0]
        raise ModelSizeError(
            f"the composition of fast variable {fn} reads {n_bits} surfaces ({len(dec[2])} distinct pieces); "
            f"at most {MAX_FACTOR_BITS} are supported for the {model.kind} ROM. The elements are coupled at O(ε) "
            "through the slow dynamics (docs/lattice.md, Sect. 7); what builds: variant='discontinuous' (order 1, "
            "Filippov), variant='critical' (the exact critical manifold, order 0; it has no forcing where the "
            "forcing enters the fast rows only at O(ε), as the vehicles' road input does), or a continuous "
            "variant ('auto', 'min', 'max', 'far-field': regions built on first entry)"
        )
    nearest = np.asarray(pats, dtype=np.int64)[_nearest_indices(m, pats)]

    def decode(values: np.ndarray) -> np.ndarray:
        """Per combination of the factors' values (k, n_factors): its element pattern and the region
        whose piece each fast variable takes, shape (k, 1 + f)."""
        pat = np.zeros(len(values), dtype=np.int64)
        chosen = np.zeros((len(values), f), dtype=np.int64)
        for k, (_, _, r, dec, _) in enumerate(factors):
            v = values[:, k]
            if dec[0] == "fast":
                _, i, reps, mine = dec[:4]
                chosen[:, i] = np.asarray(reps, dtype=np.int64)[v % len(reps)]
                eb = v // len(reps)
                for q, j in enumerate(mine):
                    pat |= ((eb >> q) & 1) << j
            else:
                for q, j in enumerate(dec[1]):
                    pat |= ((v >> q) & 1) << j
        pat = nearest[pat]
        if model.kind == "discontinuous":
            chosen[:] = pat[:, None]
        return np.column_stack([pat, chosen])

    if keyed:
        n_slow = len(factors) - f
        selector = RegionSelector(
            tuple(lf.surfaces for lf in lattices) + tuple(np.array(fac[0], dtype=np.int64) for fac in factors[f:]),
            tuple(np.zeros(0, np.int64) for _ in range(f)) + tuple(fac[1] for fac in factors[f:]),
            tuple(radix),
            np.zeros(0, np.int64),
            tuple(lattices) + (None,) * n_slow,
            RegionIndex(lambda values: [tuple(row) for row in decode(values).tolist()]),
        )
        return _Structure(merged, terms, first, names, jumps, selector, None, None, factors)
    for bits, _, _, dec, _ in factors[:f]:
        _, i, reps, mine, pair_bit, elem_bit = dec
        table = _lattice_table(len(bits), [list(g) for g in lattices[i].groups], len(reps), mine, pair_bit, elem_bit)
        factors[i] = (bits, table) + factors[i][2:]
    if n_combos > MAX_REGIONS * 16:
        raise ModelSizeError(
            f"the reduced model of {model.system.name} would have {n_combos} region combinations (limit "
            f"{MAX_REGIONS * 16}); use order=0 (variant='critical') or fewer elements"
        )
    keys, index = np.unique(decode(values_of_keys(np.arange(n_combos, dtype=np.int64), radix)), axis=0,
                            return_inverse=True)  # fmt: skip
    if len(keys) > MAX_REGIONS:
        raise ModelSizeError(
            f"the reduced model of {model.system.name} has {len(keys)} regions (limit {MAX_REGIONS}); use "
            "order=0 (variant='critical') or fewer elements"
        )
    watched = None if model.kind == "discontinuous" else watched_surfaces(factors, keys, len(units))
    selector = RegionSelector(
        tuple(np.array(fac[0], dtype=np.int64) for fac in factors),
        tuple(fac[1] for fac in factors),
        tuple(radix),
        index.reshape(-1),
    )
    return _Structure(merged, terms, first, names, jumps, selector, keys, watched, factors)


#: the real builds' tabled runtime structures by (kind, order, compositions), for the complex-step
#: rebuilds at their point (ReducedModel._decided_structure)
_STRUCTURES = RealPartDecisions(32)


class ReducedModel(ReducedModelBase):
    """A reduced model of a system with one or several elements (see the module docstring); build
    with :func:`reduce`.

    One element gets the paper's closed forms (:class:`~pwlreduce.reduction.matching.PairMatching`: the
    min/max matching of Eqs. 32–33, no linear programs), several the lattices of
    :mod:`pwlreduce.reduction.lattice` or the bridged composition of :mod:`pwlreduce.reduction.bridged`.

    Attributes
    ----------
    system : HingeSystem
        The hinge form the model is built on (a CPWLSystem's :func:`~pwlreduce.system.hinge.as_hinge`).
    source : CPWLSystem or HingeSystem
        The system given.
    normal_form : HingeNormalForm
    kind : {"critical", "discontinuous", "matched", "bridged"}
    order : int or "exact"
    rules : tuple of str or None
        Per fast variable its rule (matched and bridged models): for one element ``"min"``,
        ``"max"``, ``"plus"`` or ``"minus"`` (the far-field rule resolved), else a lattice rule.
    choices : tuple of Composition
        The composition of each fast variable (not for the one-element critical and
        discontinuous ROMs: their region is the critical manifold's).
    """

    system: HingeSystem

    def __init__(self, system, kind: str, order, rules=None, variant: str | None = None, coupled: bool = False):
        self.source = system
        system = self.system = as_hinge(system, "system")
        self.normal_form: HingeNormalForm = system.normal_form()
        self.kind = kind
        self.order = parse_order(order)
        self.variant = variant or kind
        f = system.n_fast
        self._bridged: BridgedComposition | None = None
        #: the Ω-derivatives of the runtime forms' inputs, per form or inputs (id → (the object, its derivatives))
        self._omega_derivs: dict = {}
        self._pair: PairMatching | None = None
        self._choices: tuple | None = None
        self._runtime = RuntimeCache()
        self._structure: _Structure | None = None
        self._pieces: HingePieces | None = None  # Ω-independent: the pieces' H, blocks, Ω-coefficients
        self._form: tuple | None = None  # (structure, its OmegaForm; keyed: its surfaces' S_z and OmegaRows)
        self.rules: tuple[str, ...] | None = None
        nfo = self.normal_form
        if kind == "matched":
            odd = [e.name for j, e in enumerate(nfo.system.elements) if nfo.pivots[j] is None
                   and np.any(e.normal[nfo.system.n_slow:])]  # fmt: skip
            if odd:
                raise ElementError(
                    f"the normal of element(s) {', '.join(odd)} has a fast part of order ε (it switches on the slow "
                    "states at ε = 0): the lattice rules (min, max, far-field, region labels) take elements whose "
                    "switching is on the slow states or on a fast coordinate; use variant 'auto', 'discontinuous' "
                    "or 'critical'"
                )
        if kind == "bridged":
            self._bridged = BridgedComposition(system, self.order, coupled=coupled)
            self._choices = self._bridged.choices()
            self.rules = tuple(c.rule for c in self._choices)
        elif system.n_elements == 1:  # the paper's closed forms
            self.rules = None if kind != "matched" else _pair_rules(system, rules, self.order)
            self._pair = PairMatching(self)
            if kind == "matched":
                _warn_if_pair_not_critical(self)
        elif kind == "matched":
            self._choices = lattice_choices(system, self.order, rules if rules is not None else "far-field")
            self.rules = tuple(c.rule for c in self._choices)
        else:  # the exact lattice of the critical manifold selects the region
            self._choices = lattice_choices(system, 0, ("far-field",) * f)
            self.rules = None

    @property
    def choices(self) -> tuple:
        """The composition of each fast variable (:class:`~pwlreduce.reduction.lattice.Composition`); for one element
        computed on first access (the closed forms need none to build)."""
        if self._choices is None:
            self._choices = _pair_choices(self)
        return self._choices

    @property
    def couplings(self) -> tuple[str, ...]:
        """Where the critical manifold couples two classes of elements and the bridged composition
        (variant ``"auto"``) was built all the same: per coupling the fast variable and the
        elements (empty otherwise; see docs/lattice.md, Sect. 6)."""
        return () if self._bridged is None else self._bridged.couplings

    def __repr__(self) -> str:
        extra = f", rules={self.rules}" if self.rules else ""
        return (
            f"ReducedModel({self.system.name}, kind={self.kind!r}, variant={self.variant!r}, "
            f"order={self.order!r}{extra}, eps={self.system.eps:g})"
        )

    def manifolds(self, omega: float) -> dict[str, AffineManifold]:
        """The regions' slow manifolds used, in normal-form coordinates, by region label."""
        if self._pair is not None:
            return self._pair.manifolds(omega)
        nf = self.normal_form.system
        order = 0 if self.kind == "critical" else self.order
        return {nf.label(p): region_manifold(nf.region(p), order, omega) for p in nf.patterns}

    def runtime(self, omega: float) -> PWAModel:
        """The reduced model at forcing frequency Ω in the runtime form.

        The pieces' H, the slow blocks and the forcing's Ω-coefficients are derived once
        (:class:`~pwlreduce.reduction.keyed.HingePieces`); a tabled structure's runtime forms share one
        :class:`~pwlreduce.runtime.RuntimeStructure` and evaluate only S_phi, N and K at a new Ω
        (:func:`~pwlreduce.reduction.keyed.omega_form`).
        """
        omega = check_omega(omega)
        if omega in self._runtime:
            return self._runtime[omega]
        if self._bridged is not None:
            self._runtime.size = KEYED_RUNTIME_FORMS
            rt = self._bridged.runtime(omega, self)
            self._runtime[omega] = rt
            return rt
        if self._pair is not None:
            self._runtime[omega] = rt = self._pair.runtime(omega)
            return rt
        nfo = self.normal_form
        nf = nfo.system
        nb = nf.forcing.n_basis
        if self._pieces is None:
            self._pieces = HingePieces.of(self)
        pieces = self._pieces
        sel = pieces.selecting(omega)
        e0 = np.zeros(nb)
        e0[0] = 1.0
        st = self._structure
        if st is None or not st.holds(sel, nf, nfo.scales, e0):  # Ω-independent but for coincidences
            st = self._structure = self._decided_structure(sel, e0)
        if st.keys is None:  # regions built on first entry
            if self._form is None or self._form[0] is not st:  # the surfaces as a tabled structure's
                S_z, G_s = surface_rows(self, st, pieces, _term_row)
                self._form = (st, (S_z, OmegaRows(G_s, pieces.inputs)))
            S_z, S_phi = self._form[1]
            rows = np.concatenate([S_z, S_phi(omega)], axis=1)
            self._runtime.size = KEYED_RUNTIME_FORMS
            rt = keyed_runtime(self, omega, st, rows, pieces)
            self._runtime[omega] = rt
            return rt
        if self._form is None or self._form[0] is not st:
            self._form = (st, omega_form(self, st, pieces, _term_row))
        rt = self._form[1](omega)
        self._runtime[omega] = rt
        return rt

    def _decided_structure(self, sel: dict, e0: np.ndarray) -> _Structure:
        """:func:`_build_structure` at the pieces ``sel``, or, in a complex step's rebuild, the
        tabled structure that a real build of the same real parts made for the same kind, order
        and compositions (:class:`~pwlreduce.system.hinge.RealPartDecisions`), where it holds at
        these pieces.  A keyed structure, whose regions are added as they are met, is not shared."""
        nfo = self.normal_form
        nf = nfo.system
        what = (self.kind, self.order, self.choices)
        st = _STRUCTURES.get(nf, *what)
        if st is not None and st.holds(sel, nf, nfo.scales, e0):
            return st
        st = _build_structure(self, sel)
        if st.keys is not None:
            _STRUCTURES.put(nf, *what, st)
        return st

    def omega_form(self, omega: float) -> OmegaForm | None:
        """The :class:`~pwlreduce.runtime.OmegaForm` that gives this model's runtime form at Ω
        (its regions' M are those of every Ω it serves), or None for a model whose regions are
        built as trajectories enter them (several elements: keyed or bridged)."""
        structure = self.runtime(omega).structure
        if self._pair is not None:
            forms = list(self._pair._forms.values())
        else:
            forms = [] if self._bridged is not None or self._form is None else [self._form[1]]
        return next((f for f in forms if isinstance(f, OmegaForm) and f.structure is structure), None)

    def omega_derivatives(self, omega: float) -> tuple[np.ndarray, np.ndarray | None] | None:
        """The Ω-derivatives of the runtime form's arrays at Ω, exact: (∂N_r/∂Ω of its regions,
        shape (R, n, 1 + 2K); ∂S_phi/∂Ω, shape (m, 1 + 2K), for a model with jump surfaces, else
        None), or None where they are not polynomials in Ω (the exact manifolds).  The regions'
        M do not depend on Ω.  For a form whose regions are built on first entry (keyed or
        bridged) R is every region met so far, at any Ω: each region's N(Ω) = G_r Y(Ω) with its
        rows G_r shared by every Ω, so ∂N/∂Ω = G_r Y'(Ω) (the continuation's closed-form ∂F/∂Ω,
        :mod:`pwlreduce.branches._sensitivity`)."""
        rt = self.runtime(omega)
        jumps = bool(np.any(rt.jumps))
        form = None if self._bridged is not None else self.omega_form(omega)  # (bridged: none)
        if form is not None:
            got = self._omega_derivs.get(id(form))
            if got is None:
                got = self._omega_derivs[id(form)] = (
                    form,
                    form.forcing_derivative(),
                    form.surface_derivative() if jumps else None,
                )
            _, dN, dS = got
            if dN is None or (jumps and dS is None):
                return None
            return dN(omega), None if dS is None else dS(omega)
        if self._bridged is not None:
            Y = self._bridged._inputs()
            G_s = self._bridged._static(self)[1]
            index = self._bridged.selector().regions
        elif self._structure is not None and self._structure.keys is None and self._form and self._pieces:
            Y, G_s, index = self._pieces.inputs, self._form[1][1].G, self._structure.selector.regions
        else:
            return None
        if not isinstance(Y, OmegaPolynomial) or index is None or index.rows is None:
            return None
        got = self._omega_derivs.get(id(Y))
        if got is None:
            got = self._omega_derivs[id(Y)] = (Y, Y.derivative())
        dY = got[1](omega)
        rows = index.rows
        R, s = rows.n, rt.n_states
        dN = (rows.GN.reshape(R * s, -1) @ dY).reshape(R, s, -1)
        return dN, (G_s @ dY if jumps else None)

    def subsystem_table(self, omega: float = 1.0):
        """The linear subsystems (Tables 1–2 generalised): :func:`pwlreduce.reduction.tables.subsystem_table`."""
        from .tables import subsystem_table

        if self._pair is not None:
            return self._pair.subsystem_table(omega)
        if self._bridged is not None:
            raise ParameterError(
                "the bridged ROM (variant 'auto') has no table of subsystems: its regions are built as trajectories "
                "enter them; deep inside each region it is the discontinuous ROM (variant='discontinuous' lists "
                "those subsystems), and model.choices gives its composition"
            )
        return subsystem_table(self, omega)


def _pair_rules(system: HingeSystem, rules, order) -> tuple[str, ...]:
    """One element's rules in the paper's names: per fast variable ``"min"``, ``"max"``,
    ``"plus"`` or ``"minus"`` from a lattice rule (``"+"``/``"-"`` are the region labels of
    ``"plus"``/``"minus"``; ``"far-field"`` is resolved by :func:`~pwlreduce.reduction.matching.a_priori_rules`)."""
    f = system.n_fast
    rules = ("far-field",) * f if rules is None else ((rules,) * f if isinstance(rules, str) else tuple(rules))
    far = None
    out = []
    for i, rule in enumerate(rules):
        if rule == "far-field":
            if far is None:
                far = a_priori_rules(system, order)
            out.append(far[i].rule)
        elif rule in ("min", "max", "plus", "minus"):
            out.append(rule)
        elif rule in ("+", "-"):
            out.append("plus" if rule == "+" else "minus")
        else:
            raise ParameterError(
                f"argument 'variant' (--variant): rule {rule!r} for fast variable {system.fast_names[i]}: expected "
                "one of min, max, far-field, plus, minus or a region label (+, -)"
            )
    return tuple(out)


def _pair_critical(model: ReducedModel) -> list[tuple[float, bool]]:
    """Per fast variable of a one-element ROM (the slope of h_c⁺ − h_c⁻ along the switching's
    gradient on the critical manifold, whether the critical pieces coincide): the closed form of
    the lattice's critical check (min reproduces the critical manifold where the slope is negative,
    max where it is positive, both where the pieces coincide)."""
    crit = a_priori_rules(model.system, 0)
    return [(c.slope, c.rule == "plus") for c in crit]


def _warn_if_pair_not_critical(model: ReducedModel) -> None:
    """Warn where a one-element min or max is not the critical manifold (as the lattices do)."""
    assert model.rules is not None
    bad = []
    for (slope, same), rule, name in zip(_pair_critical(model), model.rules, model.system.fast_names):
        if rule in ("min", "max") and not same and slope != 0.0 and (rule == "min") != (slope < 0):
            bad.append(f"{name} ({rule}; reproduces it: {'max' if rule == 'min' else 'min'}, far-field)")
    if bad:
        warnings.warn(
            "the composition is not the critical manifold for the fast variable(s) "
            + "; ".join(bad)
            + ": it follows another region's slow manifold at O(1) inside some regions; the rules named (variant "
            "'auto' picks them) reproduce it",
            CompositionWarning,
            stacklevel=user_stacklevel(),
        )


def _pair_choices(model: ReducedModel) -> tuple:
    """The Composition of each fast variable of a one-element ROM (its groups over the region
    labels ``-``, ``+``), marked by the deep test as the lattices' are."""
    from .lattice import _with_deep_check

    groups = {"min": (("-", "+"),), "max": (("-",), ("+",)), "plus": (("+",),), "minus": (("-",),)}
    nf = model.normal_form.system
    order = 0 if model.rules is None else model.order
    # (critical and discontinuous: the critical manifold's lattice)
    rules = tuple(c.rule for c in a_priori_rules(model.system, 0)) if model.rules is None else model.rules
    out = tuple(Composition(name, rule, groups[rule]) for name, rule in zip(nf.fast_names, rules))
    return _with_deep_check(nf, order, out)


def _check_rom_work(hs: HingeSystem, variant) -> None:
    """Refuse, under a time budget (:func:`pwlreduce.reduction.cost.work_budget`), a reduced model of several
    elements estimated beyond it: the far-field lattice's linear programs (critical, discontinuous,
    far-field) and the checks over pairs of regions every lattice runs (:func:`pwlreduce.reduction.cost.rom_estimate`)."""
    from .cost import check_work, rom_estimate, time_budget

    if time_budget() is None:
        return
    seconds, detail = rom_estimate(hs, variant)
    name = variant if isinstance(variant, str) else ",".join(map(str, variant))
    check_work(
        seconds,
        f"the {name} reduced model of {hs.name or 'the system'} ({hs.n_elements} elements, {len(hs.patterns)} regions: "
        f"{detail})",
        "give fewer elements, or use the full model (variant 'full')",
    )


def reduce_hinge(system, variant="auto", order=1) -> ReducedModel:
    """A reduced model of a system of one or several elements (:func:`pwlreduce.reduction.reduce`,
    which also warns where the critical ROM is unforced).

    Parameters
    ----------
    system : HingeSystem or CPWLSystem
    variant : str or sequence of str
        ``"critical"``, ``"discontinuous"``, ``"auto"`` (the bridged composition,
        :mod:`pwlreduce.reduction.bridged`), ``"min"``, ``"max"``, ``"far-field"`` (the a priori max–min
        lattice; for one element the paper's far-field choice of min or max), or one rule per fast
        variable (``"min"``, ``"max"``, ``"far-field"`` or a region label such as ``"+-"``); the
        paper's ``"plus"``/``"minus"`` are the labels ``"+"``/``"-"`` of one element.
    order : int or "exact"

    Raises
    ------
    RepellingManifoldError
        Where a region's critical manifold does not attract (a reduction needs every region's to).
    """
    hs = as_hinge(system, "system")
    bad = hs.repelling_regions()
    if bad:
        which = "; ".join(f"{lb}: {np.array2string(ev, precision=4)}" for lb, ev in bad.items())
        raise RepellingManifoldError(
            f"no reduced model of {hs.name or 'the system'}: the critical manifold of region(s) {', '.join(bad)} does "
            f"not attract (eigenvalues of the fast block D at ε = 0 with real part ≥ 0: {which}), so the fast states "
            "follow no slow manifold there and a ROM's response would not be the system's; use the full model "
            "(variant 'full')"
        )
    f = hs.n_fast
    one = hs.n_elements == 1
    if not one:
        _check_rom_work(hs, variant)
    if isinstance(variant, str):
        if variant in ("critical", "discontinuous"):
            return ReducedModel(system, variant, 0 if variant == "critical" else order)
        if variant == "auto":
            try:
                try:
                    return ReducedModel(system, "bridged", order, variant="auto")
                except CoupledClassesError as exc:  # the critical manifold couples two classes of elements
                    if hs.n_elements > MAX_COUPLED_ELEMENTS:
                        raise CompositionError(
                            f"{exc}; with {hs.n_elements} elements (more than {MAX_COUPLED_ELEMENTS}) the bridged "
                            "composition across coupled classes keeps every Möbius term and is slow to build and run"
                        ) from exc
                    model = ReducedModel(system, "bridged", order, variant="auto", coupled=True)
                    warnings.warn(
                        f"{exc}. Variant 'auto' builds the bridged composition all the same, with the couplings "
                        f"named in model.couplings; {COUPLED_MEASURED}: compare it with variant='discontinuous'",
                        CompositionWarning,
                        stacklevel=user_stacklevel(),
                    )
                    return model
            except CompositionError as exc:  # (a singular fast block at the reference pattern)
                warnings.warn(
                    f"{exc}; variant 'auto' builds the far-field lattice instead, whose error falls like ε (as "
                    "every lattice's measured, docs/lattice.md, Sect. 9): compare it with variant='discontinuous'",
                    CompositionWarning,
                    stacklevel=user_stacklevel(),
                )
                return ReducedModel(system, "matched", order, ("far-field",) * f, variant="auto")
        if variant in HINGE_RULES or (one and variant in ("plus", "minus", "+", "-")):
            return ReducedModel(system, "matched", order, (variant,) * f, variant=variant)
        if variant == "near-field":  # chosen from runs of the ROM: a layer above this one
            raise ParameterError(
                "argument 'variant': 'near-field' is chosen from runs of the reduced model; pass "
                "pwlreduce.studies.nearfield.near_field_rules(system, omegas) as the variant (or use "
                "pwlreduce.studies.nearfield.resolve_variant)"
            )
        raise ParameterError(
            "argument 'variant' must be one of 'critical', 'discontinuous', 'auto', 'min', 'max', 'far-field'"
            + (", 'plus', 'minus'" if one else "")
            + f" or a sequence of {f} rules, got {variant!r}"
        )
    try:
        rules = tuple(variant)
    except TypeError:  # neither a name nor a sequence (None, 3)
        raise ParameterError(
            "argument 'variant' must be a string ('auto', 'min', 'max', 'far-field', 'critical', 'discontinuous', "
            f"...) or a sequence of {f} rules, one per fast variable ({', '.join(hs.fast_names)}); "
            f"got {type(variant).__name__} {variant!r}"
        ) from None
    if len(rules) != f:
        raise ParameterError(
            f"argument 'variant' (--variant) as a sequence must hold {f} rules, one per fast variable "
            f"({', '.join(hs.fast_names)}); got {len(rules)}"
        )
    label = getattr(variant, "label", None)  # a NearFieldChoice names itself "near-field"
    return ReducedModel(system, "matched", order, rules, variant=label or "/".join(map(str, rules)))
