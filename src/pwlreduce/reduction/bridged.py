"""The bridged composition: a continuous ROM equal to every region's own slow manifold outside O(ε) bands.

The paper's min/max matching (Sect. 3.2, Eqs. 32–33), and any max–min lattice of the regions'
pieces, switches between two pieces only where they are equal.  Where two regions' pieces
coincide at ε = 0 (the relative velocity y2 of the quarter car, Eq. 9, or a damper's fast variable
across a bump stop) their O(ε) difference vanishes on a set that crosses the switching surface,
and a lattice follows the other region's piece on wedges of O(1) angle next to it: an O(ε) error
of the reduced field on a set every orbit visits, where the discontinuous ROM (Eq. 20) has none.
The bridged composition keeps each region's own piece everywhere but in bands of O(ε) width next
to the switching surfaces, and is continuous.  In the normal form (:meth:`HingeSystem.normal_form`),
with h_σ the order-N (or exact) slow manifold of pattern σ and the Möbius coefficients

    δ_S = Σ_{T ⊆ S} (−1)^{|S∖T|} h_T            (h_σ = Σ_{S ⊆ σ} δ_S, σ and S sets of active elements),

* **gates** g_j: element j's switching value, on the slow states for an element of the slow
  states, and on the piece of ỹ_p of the region just on j's active side for an element of the
  fast coordinate ỹ_p (the other elements inactive);
* **bridges** B(δ, Q) = clip(δ, −κQ⁺, κQ⁺) with Q = min_{j ∈ S} g_j: zero where some element of
  S is inactive, δ_S where all are active beyond a band of width |δ_S|/κ, a ramp in the band;
* the **self-consistent** value of an element coordinate ỹ_p over its own elements (breakpoints
  β_1 < … < β_K of the class, pieces h^r of the intervals between them, the others inactive):

      ĝ_p = Σ_r clip(h^r, β_r, β_{r+1}) − Σ_r β_r,

  equal to the piece h^r whose own switching puts it in interval r (for one element,
  ĝ = min(h⁻, β) + max(h⁺, β) − β), and continuous in the thin wedges where two pieces are both
  (or neither) self-consistent;
* each fast variable: ĥ_p = ĝ_p + Σ_{S ⊄ class} B(δ_S,p, Q_S) for an element coordinate, and
  ĥ_i = h_∅,i + Σ_{S ≠ ∅} B(δ_S,i, Q_S) otherwise;
* the elements' activity max(0, s_j) in the slow rows: exact for an element of the slow states;
  for an element of ỹ_p, its own part of ĝ_p (the clips beyond β_j) plus the bridges of the other
  elements gated by j itself.

Deep inside region σ, where every gate has σ's sign with a margin, every bridge is saturated and
ĥ = h_σ: the lift is the region's own piece and the reduced field is the discontinuous ROM's.  The
field is continuous everywhere (clip, min and max of affine functions), so no sliding.  κ is the
ramp's slope per unit of gate, at least the fast variable's own slope (‖∂h_c,i/∂x‖ / ‖∂g/∂x‖) and
at least twice what saturation needs at every point whose gates exceed :data:`DEEP_MARGIN` times
their gradient (so non-tied pieces, δ ≈ v g, saturate too).  See docs/lattice.md.

The runtime form has one factor per clip or bridge (a table over the few surfaces it reads), its
regions built as trajectories enter them (a keyed :class:`~pwlreduce.runtime.selector.RegionSelector`).
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .._util import analytic_abs, analytic_max, analytic_min, number_dtype, real_or_complex
from ..errors import CompositionError, CoupledClassesError, ModelSizeError
from ..runtime.form import PWAModel
from ..runtime.selector import RegionIndex, RegionSelector
from ..system.cpwl import LinearRegion
from ..system.forcing import OmegaPolynomial, basis
from ..system.hinge import HingeSystem, RealPartDecisions
from .deep import DEEP_MARGIN, deep_mismatches
from .keyed import growing_form
from .lattice import Composition
from .manifolds import AffineManifold, ManifoldFamily, manifold_family, region_manifold

__all__ = ["BridgedComposition", "MAX_BRIDGED_ELEMENTS"]

#: the bridged composition needs the pieces of all 2**m patterns (Möbius coefficients)
MAX_BRIDGED_ELEMENTS = 8
#: Möbius coefficients below this relative size are zero (pieces equal to round-off)
_ZERO_RTOL = 1e-11
#: the reference frequencies at which pieces are compared (coincidences must hold at both)
_OMEGA_REF = (1.0, 1.7320508075688772)


# -- the algebra: affine functions as combinations of atoms ----------------------------------------
class _Atoms:
    """Affine functions of (x, φ) as vectors over atoms: the pieces (pattern, i) (identical pieces
    are one atom), the slow coordinates x_k and φ_0 = 1."""

    def __init__(self, s: int, f: int, pieces_ref: dict[int, list[np.ndarray]]):
        self.s, self.f = s, f
        self.key: list = []  # per atom: ("piece", pattern, i), ("x", k) or ("one",)
        self.of: dict = {}
        for i in range(f):
            reps: list[tuple[int, np.ndarray]] = []
            for p in sorted(pieces_ref):
                row = np.concatenate([pieces_ref[p][k][i] for k in range(len(_OMEGA_REF))])
                scale = max(1.0, float(np.max(np.abs(row))))
                for q, rrow in reps:
                    if np.max(np.abs(rrow - row)) <= 1e-13 * scale:
                        self.of[("piece", p, i)] = self.of[("piece", q, i)]
                        break
                else:
                    reps.append((p, row))
                    self.of[("piece", p, i)] = len(self.key)
                    self.key.append(("piece", p, i))
        for k in range(s):
            self.of[("x", k)] = len(self.key)
            self.key.append(("x", k))
        self.of[("one",)] = len(self.key)
        self.key.append(("one",))
        self.n = len(self.key)

    def vec(self, key, coef: float = 1.0) -> np.ndarray:
        v = np.zeros(self.n, dtype=number_dtype(coef))
        v[self.of[key]] = coef
        return v

    def piece(self, p: int, i: int) -> np.ndarray:
        return self.vec(("piece", p, i))

    def one(self, c: float = 1.0) -> np.ndarray:
        return self.vec(("one",), c)

    def rows(self, h: dict[int, AffineManifold], nb: int) -> np.ndarray:
        """The atoms' rows (H, V) at the pieces ``h`` of one Ω, shape (n_atoms, s + nb)."""
        out = np.zeros((self.n, self.s + nb), dtype=number_dtype(*[a for m in h.values() for a in (m.H, m.V)]))
        for a, key in enumerate(self.key):
            if key[0] == "piece":
                _, p, i = key
                out[a, : self.s], out[a, self.s :] = h[p].H[i], h[p].V[i]
            elif key[0] == "x":
                out[a, key[1]] = 1.0
            else:
                out[a, self.s] = 1.0
        return out


@dataclass
class _Term:
    """A scalar continuous piecewise-affine term: its value is ``branches[table[pattern]]``, the
    pattern that of the sides of the surfaces ``reads`` (bit q set where surface reads[q] ≥ 0)."""

    name: str
    branches: np.ndarray  # (n_branches, n_atoms)
    reads: list[int]
    table: np.ndarray  # (2**len(reads),) of int
    #: the patterns that can occur (a saturated bridge whose gate is negative cannot: κ Q > |δ| ≥ 0)
    feasible: np.ndarray | None = None

    @property
    def radix(self) -> int:
        return len(self.branches)

    def relevant(self) -> list[np.ndarray]:
        """Per value, the surfaces whose flip in some feasible pattern of that value gives another
        feasible pattern of another value."""
        out = []
        sub = np.arange(len(self.table))
        ok = np.ones(len(self.table), bool) if self.feasible is None else self.feasible
        for v in range(self.radix):
            rel = []
            here = (self.table[sub] == v) & ok
            for q, k in enumerate(self.reads):
                flipped = sub ^ (1 << q)
                if np.any(here & ok[flipped] & (self.table[flipped] != v)):
                    rel.append(k)
            out.append(np.array(rel, dtype=np.int64))
        return out


class _Surfaces:
    """The surfaces of the composition: combinations, one per geometric surface (shared terms)."""

    def __init__(self, atoms: _Atoms, ref_rows: list[np.ndarray]):
        self.atoms = atoms
        self.ref_rows = ref_rows  # atom rows at the reference frequencies
        self.combos: list[np.ndarray] = []
        self.units: list[np.ndarray] = []
        self.names: list[str] = []
        self.elements: list[str | None] = []

    def _unit(self, c: np.ndarray) -> tuple[np.ndarray | None, float]:
        # (a decision: the real part, the structure at a complex step's real point)
        row = np.real(np.concatenate([c @ R for R in self.ref_rows]))
        nrm = float(np.linalg.norm(row))
        if nrm <= 1e-300:
            return None, 0.0
        u = row / nrm
        lead = u[np.flatnonzero(np.abs(u) > 1e-9)[0]]
        return u * np.sign(lead), float(np.sign(lead))

    def add(self, c: np.ndarray, name: str, element: str | None = None) -> tuple[int, float]:
        """(surface index, sign): ``c`` is a positive multiple of the surface's combination times that
        sign (a stored combination's rows have a positive leading entry)."""
        u, sign = self._unit(c)
        if u is None:
            raise CompositionError(f"bridged composition: the surface {name} vanishes identically")
        for k, w in enumerate(self.units):
            if np.max(np.abs(w - u)) <= 1e-10:
                if element is not None and self.elements[k] is None:
                    self.elements[k], self.names[k] = element, name
                return k, sign
        self.units.append(u)
        self.combos.append(c * sign)
        self.names.append(name)
        self.elements.append(element)
        return len(self.units) - 1, sign


def _table(n_bits: int, rule) -> np.ndarray:
    """The table of a factor: rule(sides) for every pattern (sides: tuple of bool, bit q)."""
    return np.array([rule(tuple(bool((sub >> q) & 1) for q in range(n_bits))) for sub in range(1 << n_bits)],
                    dtype=np.int64)  # fmt: skip


#: the real builds' weak columns and truncation sizes (by order) and compositions (by order,
#: "choices"), for the complex-step rebuilds at their point
_DECIDED = RealPartDecisions(32)


class BridgedComposition:
    """The Ω-independent structure of the bridged ROM of a hinge system (see the module docstring).

    Parameters
    ----------
    system : HingeSystem
    order : int or "exact"
        Order of the regions' slow manifolds.
    coupled : bool
        Build it where the critical manifold couples two classes of elements too (their gates and
        self-consistent values then taken with the other classes inactive all the same; the
        couplings in :attr:`couplings`); False: :class:`~pwlreduce.errors.CoupledClassesError`.

    Attributes
    ----------
    couplings : tuple of str
        Per coupling found, the fast variable and the elements it couples (empty for a system
        whose critical manifold couples no two classes).
    """

    def __init__(self, system: HingeSystem, order, coupled: bool = False):
        nfo = system.normal_form()
        nf = nfo.system
        self.system, self.normal_form, self.order = system, nfo, order
        s, f, m = nf.n_slow, nf.n_fast, nf.n_elements
        if m > MAX_BRIDGED_ELEMENTS:
            raise ModelSizeError(
                f"the bridged composition ('auto') takes at most {MAX_BRIDGED_ELEMENTS} elements (it needs the "
                f"slow manifolds of all 2**m patterns), {system.name} has {m}; use variant='discontinuous', "
                "'critical' or a lattice rule ('min', 'max', 'far-field')"
            )
        self.s, self.f, self.m = s, f, m
        self.nb = nf.forcing.n_basis
        self._regions: dict[int, LinearRegion | None] = {}
        self.patterns = [p for p in range(1 << m) if self._region(p) is not None]
        # (a complex step's rebuild: the weak columns and the truncation sizes, thresholds decided on
        # real parts, from the real build of the same real parts; its checks not repeated)
        decided = _DECIDED.get(nf, order)
        self.weak_columns = np.zeros(self.nb, dtype=bool)
        self.weak_columns = self._weak_columns() if decided is None else decided[0]
        if 0 not in self.patterns:
            raise CompositionError(
                f"bridged composition of {system.name}: the pattern with every element inactive has a singular fast "
                "block, so it cannot be the reference of the Möbius coefficients; use a lattice rule ('min', 'max', "
                "'far-field') or 'discontinuous'"
            )
        self.couplings: tuple[str, ...] = ()
        if decided is None:
            self.couplings = self._couplings()
            if self.couplings and not coupled:
                raise CoupledClassesError(
                    f"bridged composition of {system.name}: the critical manifold couples elements of two classes "
                    f"({'; '.join(self.couplings)}: their critical Möbius coefficient is not zero), so the gates and "
                    "self-consistent values, taken with the other elements inactive, are not the critical "
                    "manifold's where those are active; use 'discontinuous' or the far-field lattice ('far-field')"
                )
        ref = {p: [self._piece(p, w) for w in _OMEGA_REF] for p in self.patterns}
        atoms = self.atoms = _Atoms(s, f, {p: [np.c_[h.H, h.V] for h in ref[p]] for p in self.patterns})
        self.ref_rows = [atoms.rows({p: ref[p][k] for p in self.patterns}, self.nb) for k in range(len(_OMEGA_REF))]
        self.surf = _Surfaces(atoms, self.ref_rows)
        self.truncation = self._truncation() if decided is None else decided[1]
        _DECIDED.put(nf, order, (self.weak_columns, self.truncation))
        self.dropped: list[list[tuple[int, np.ndarray]]] = [[] for _ in range(f)]
        self.terms: list[_Term] = []
        self.labels = [nf.label(p) if p in nf.patterns else _label(p, m) for p in range(1 << m)]
        self._build(nf, nfo, ref)

    # -- construction ----------------------------------------------------------------------------
    def _linear(self, p: int) -> LinearRegion:
        """The linear system of a pattern with a slow manifold (one of :attr:`patterns`)."""
        got = self._region(p)
        if got is None:
            raise CompositionError(f"bridged composition: pattern {_label(p, self.m)} has a singular fast block")
        return got

    def _region(self, p: int) -> LinearRegion | None:
        """The linear system of pattern p (occurring or not), None if its fast block is singular."""
        if p in self._regions:
            return self._regions[p]
        nf = self.normal_form.system
        K = nf.region_K(p)
        D0 = K.term(0)[nf.n_slow :, nf.n_slow :]
        got: LinearRegion | None = None
        if np.linalg.matrix_rank(D0) == nf.n_fast:
            got = nf.region(p) if p in nf.patterns else LinearRegion(
                nf.n_slow, K, nf.region_forcing(p), nf.eps, _label(p, nf.n_elements))  # fmt: skip
        self._regions[p] = got
        return got

    def _families(self, p: int) -> tuple[ManifoldFamily, ManifoldFamily | None]:
        """Pattern p's manifold family of order N and, where there are weak columns (see
        :meth:`_weak_columns`), that of order N + 1 (derived once per region: Ω-independent)."""
        reg = self._linear(p)
        weak = self.order != "exact" and bool(self.weak_columns.any())
        return manifold_family(reg, self.order), (manifold_family(reg, self.order + 1) if weak else None)

    def _piece(self, p: int, omega: float) -> AffineManifold:
        """The slow manifold of pattern p at Ω; a forcing column forced only at O(ε) (in every row
        and region, :attr:`weak_columns`) one order further (see :meth:`_weak_columns`)."""
        fam, fam_next = self._families(p)
        h = fam.at(omega)
        if fam_next is None:
            return h
        V = h.V.copy()
        V[:, self.weak_columns] = fam_next.V(omega)[:, self.weak_columns]
        return AffineManifold(h.H, V, h.omega, h.side, h.order)

    def _inputs(self):
        """Y(Ω) of the runtime forms (made once): the atoms' V rows (n_atoms, nb) at Ω, then the
        slow forcing rows R_x(Ω) (s, nb); an OmegaPolynomial (series pieces) or a function of Ω
        (exact ones).  Every Ω-dependent array of the ROM is linear in Y: the surfaces' S_phi,
        and per region N = R_x + K_xy V̂ + U V_a and K = T⁻¹ [0; V̂] (see :meth:`runtime`)."""
        got = self.__dict__.get("_Y")
        if got is not None:
            return got
        nf = self.normal_form.system
        s, nb, pats, at = self.s, self.nb, self.patterns, self.atoms
        fams = [self._families(p) for p in pats]
        weak = self.weak_columns.astype(float)
        P = len(pats)
        pos = {p: k for k, p in enumerate(pats)}

        def assemble(*args):
            """The rows of Y from [V_N per pattern, V_N+1 per pattern (weak columns), R_x, e0]."""
            out = np.zeros((at.n + s, nb), dtype=number_dtype(*args))
            for a, key in enumerate(at.key):
                if key[0] == "piece":
                    k, i = pos[key[1]], key[2]
                    row = args[k][i]
                    if fams[k][1] is not None:  # (masks of whole column pairs commute with the delays)
                        row = row * (1.0 - weak) + args[P + k][i] * weak
                    out[a] = row
                elif key[0] == "one":
                    out[a] = args[-1][0]
            out[at.n :] = args[-2]
            return out

        Rx = nf.forcing.omega_polynomial(eps=nf.eps).map(lambda R: R[:s])
        e0 = np.zeros((1, 1, nb))
        e0[0, 0, 0] = 1.0
        const = OmegaPolynomial(((0.0, e0),))
        nexts = [fn for _, fn in fams if fn is not None]
        if all(fm.V_poly is not None for fm, _ in fams):
            polys = [fm.V_poly for fm, _ in fams] + [fn.V_poly for fn in nexts] + [Rx, const]
            got = OmegaPolynomial.combine(polys, assemble)
        else:
            got = lambda omega: assemble(  # noqa: E731
                *[fm.V(omega) for fm, _ in fams], *[fn.V(omega) for fn in nexts], Rx(omega), e0[0]
            )
        self._Y = got
        return got

    def _weak_columns(self) -> np.ndarray:
        """The forcing columns (the constant φ_0, or both columns of a harmonic) that the critical
        reduced field does not see: in every region the slow rows' forcing R_x + B h_c at ε = 0
        vanishes in them (the
        vehicles: the road input enters the slow rows only through ε y, Sect. 2).  The response to
        such a column is O(ε), so an order-N piece gives its part of the reduced field only to
        ε^N relative to it, where the other columns and the slow states' part are accurate to
        ε^(N+1): the pieces take those columns one order further, so that every part of the
        reduced field has the same relative accuracy."""
        s = self.s
        weak = np.ones(self.nb, dtype=bool)
        for w in _OMEGA_REF:
            for p in self.patterns:
                reg = self._linear(p)
                B0 = reg.K.term(0)[:s, s:]
                N0 = reg.forcing.eps_coefficient(0, w)[:s] + B0 @ region_manifold(reg, 0, w).V
                scale = max(1.0, float(np.max(np.abs(reg.forcing.eps_coefficient(0, w)))))
                weak &= ~np.any(np.abs(N0) > 1e-12 * scale, axis=0)
        # a harmonic is one column pair: its response mixes cos and sin (weak only if both are)
        weak[1::2] = weak[2::2] = weak[1::2] & weak[2::2]
        return weak

    def _couplings(self) -> tuple[str, ...]:
        """Where the composition's premise fails: the critical manifold couples two classes of elements.

        The premise: the critical Möbius coefficients δ_c,S of every fast variable vanish for every
        set S of elements from two or more classes, and an element coordinate's critical piece does
        not depend on the elements of other classes (a tie across them: the dampers of a vehicle, a
        bump stop on a slow deflection beside a damper).  Where one does, the gates and the
        self-consistent values, taken with the other elements inactive, are O(1) off in the regions
        where those are active.  Returns ``"fast variable: element, element"`` per fast variable and
        set S where it fails (empty: the premise holds)."""
        nfo = self.normal_form
        nf = nfo.system
        m = self.m
        cls = [nfo.pivots[j] if nfo.pivots[j] is not None else ("slow", j) for j in range(m)]
        hc = {p: region_manifold(self._linear(p), 0, 1.0) for p in self.patterns}
        scale = max(1.0, max(float(np.max(np.abs(np.c_[h.H, h.V]))) for h in hc.values()))
        found: list[str] = []
        for S in range(1, 1 << m):
            js = [j for j in range(m) if (S >> j) & 1]
            subs = [T for T in range(1 << m) if T & ~S == 0]
            if any(T not in hc for T in subs):
                continue
            d = np.sum([((-1) ** bin(S ^ T).count("1")) * np.c_[hc[T].H, hc[T].V] for T in subs], axis=0)
            for i in range(self.f):
                own = {j for j in js if nfo.pivots[j] == i}
                coupled = len({cls[j] for j in js}) > 1 or (own and len(own) < len(js))
                if coupled and np.max(np.abs(d[i])) > 1e-9 * scale:
                    found.append(f"{nf.fast_names[i]}: {', '.join(nf.elements[j].name for j in js)}")
        return tuple(found)

    def _truncation(self) -> np.ndarray:
        """Per pattern and fast variable the size of the pieces' truncation error, (‖·‖₁ of the
        slow-state part, of the forcing part), shape (2^m, f, 2): the next-order term over the
        reference frequencies (zero for exact manifolds, and for patterns without a piece)."""
        out = np.zeros((1 << self.m, self.f, 2))
        if self.order == "exact":
            return out
        for p in self.patterns:
            reg = self._linear(p)
            for w in _OMEGA_REF:
                now = self._piece(p, w)
                nxt = region_manifold(reg, self.order + 1, w)
                V = nxt.V.copy()
                if self.weak_columns.any():
                    V[:, self.weak_columns] = region_manifold(reg, self.order + 2, w).V[:, self.weak_columns]
                out[p, :, 0] = np.maximum(out[p, :, 0], np.abs(nxt.H - now.H).sum(axis=1))
                out[p, :, 1] = np.maximum(out[p, :, 1], np.abs(V - now.V).sum(axis=1))
        return out

    def _negligible(self, d: np.ndarray, S: int, i: int) -> bool:
        """Whether the Möbius coefficient d = δ_S of fast variable i is below the pieces'
        truncation error in every region where it acts.

        δ_S enters the lift of the regions σ ⊇ S only (h_σ = Σ_{T ⊆ σ} δ_T), so leaving it out
        (one bridge and its crossings fewer) changes nothing the ROM resolves where its slow-state
        part and its forcing part are both below the truncation error of each of those regions'
        own pieces.  The rule until stop 41 compared it with the largest truncation error over all
        the regions, which a stiff region far from S can set: it left out terms several times a
        region's own truncation error, and a held-out system's error rose 2.5-fold
        (``bench/holdout/double_stop_car.toml`` at ε = 0.01: 0.33 ε → 0.85 ε, its damper ∧
        rebound-stop term of the wheel's velocity at 3.4 times the truncation error of the regions
        where it acts, 0.8 of the largest; docs/lattice.md, Sect. 6)."""
        s = self.s
        part = np.zeros(2)
        for R in self.ref_rows:
            row = d @ R
            part = np.maximum(part, [np.abs(row[:s]).sum(), np.abs(row[s:]).sum()])
        where = [p for p in self.patterns if p & S == S]
        return bool(np.all(part <= np.min(self.truncation[where, i], axis=0)))

    def _mobius(self, S: int, i: int) -> np.ndarray | None:
        """δ_S,i over the atoms (None if a subset's pattern has no piece, or δ vanishes)."""
        at = self.atoms
        subs = [T for T in range(1 << self.m) if T & ~S == 0]
        if any(T not in self.patterns for T in subs):
            return None
        d = np.sum([((-1) ** bin(S ^ T).count("1")) * at.piece(T, i) for T in subs], axis=0)
        rows = np.concatenate([d @ R for R in self.ref_rows])
        scale = max(float(np.max(np.abs(np.concatenate([at.piece(T, i) @ R for R in self.ref_rows])))) for T in subs)
        if np.max(np.abs(rows)) <= _ZERO_RTOL * max(1.0, scale):
            return None
        return d

    def _build(self, nf: HingeSystem, nfo, ref) -> None:
        s, f, m = self.s, self.f, self.m
        at, surf = self.atoms, self.surf
        names = [e.name for e in nf.elements]
        classes: dict[int, list[int]] = {}
        for j, p in enumerate(nfo.pivots):
            if p is not None:
                classes.setdefault(p, []).append(j)
        self.classes = classes
        # gates g_j and their surfaces
        gates: list[np.ndarray] = []
        self.class_intervals: dict[int, tuple] = {}
        for p, members in classes.items():
            betas = sorted({-nf.elements[j].offset / nfo.scales[j] for j in members}, key=np.real)
            pats = []
            for r in range(len(betas) + 1):  # interval r: (β_r, β_{r+1}), β_0 = −∞
                mid = (
                    betas[0] - 1.0
                    if r == 0
                    else (betas[-1] + 1.0 if r == len(betas) else 0.5 * (betas[r - 1] + betas[r]))
                )
                pat = 0
                for j in members:
                    if np.real(nfo.scales[j] * mid + nf.elements[j].offset) > 0:
                        pat |= 1 << j
                pats.append(pat)
            self.class_intervals[p] = (betas, pats)
        gate_of: dict[int, np.ndarray] = {}
        for j, e in enumerate(nf.elements):
            p = nfo.pivots[j]
            if p is None:  # on the slow states; an O(ε) fast part of its normal on the piece where j alone is active
                g = sum(e.normal[k] * at.vec(("x", k)) for k in range(s)) + at.one(e.offset)
                for q in np.flatnonzero(e.normal[s:]).tolist():
                    if (1 << j) not in self.patterns:
                        raise CompositionError(
                            f"bridged composition: the region where element {e.name} alone is active has no slow "
                            "manifold (its fast block is singular)"
                        )
                    g = g + e.normal[s + q] * at.piece(1 << j, q)
            else:
                betas, pats = self.class_intervals[p]
                beta = -e.offset / nfo.scales[j]
                r_plus = betas.index(beta) + (1 if np.real(nfo.scales[j]) > 0 else 0)
                piece = pats[r_plus]
                if piece not in self.patterns:
                    raise CompositionError(
                        f"bridged composition: the region where element {e.name} is active has no slow manifold"
                    )
                g = nfo.scales[j] * at.piece(piece, p) + at.one(e.offset)
            gate_of[j] = g
            gates.append(g)
        self.gates = gates
        self.gate_surface = [surf.add(g, f"{names[j]}", names[j]) for j, g in enumerate(gates)]
        # κ ingredients: the x-gradients of the gates and of the fast variables
        Rx = self.ref_rows[0][:, :s]
        # (κ's ingredients are values of the ROM: |·| and max continued analytically for a complex step)
        grad_g = [analytic_abs(g @ Rx).sum() for g in gates]

        def kappa(d: np.ndarray, S: int, i: int) -> float:
            """The ramp's slope per unit of gate: the jump per unit of ε over the gate's gradient
            (a band of O(ε) relative width, whatever the units), and at least twice what saturation
            needs where the gates exceed DEEP_MARGIN times their gradient."""
            js = [j for j in range(m) if (S >> j) & 1]
            gmin = analytic_min(grad_g[j] for j in js)
            size = analytic_max(analytic_abs(d @ R).sum() for R in self.ref_rows)
            sat = analytic_abs(d @ Rx).sum() / (DEEP_MARGIN * gmin)
            return real_or_complex(analytic_max([size / (nf.eps * gmin), 2.0 * sat]))

        def bridge(d: np.ndarray, S: int, i: int, what: str) -> int:
            """The term B(d, Q_S) = clip(d, −κQ⁺, κQ⁺), Q = min_{j ∈ S} g_j; its index."""
            js = [j for j in range(m) if (S >> j) & 1]
            k = kappa(d, S, i)
            reads: list[int] = []
            sign: list[float] = []

            def read(c, name, element=None):
                idx, sg = surf.add(c, name, element)
                reads.append(idx)
                sign.append(sg)
                return len(reads) - 1

            gpos = [read(gate_of[j], names[j], names[j]) for j in js]
            cmp = {(a, b): read(gate_of[js[a]] - gate_of[js[b]], f"{names[js[a]]} − {names[js[b]]} ({what})")
                   for a, b in itertools.combinations(range(len(js)), 2)}  # fmt: skip
            up = [read(d - k * gate_of[j], f"band {what} {names[j]}+") for j in js]
            dn = [read(d + k * gate_of[j], f"band {what} {names[j]}−") for j in js]
            branches = [np.zeros(at.n), d] + [k * gate_of[j] for j in js] + [-k * gate_of[j] for j in js]
            nj = len(js)

            def rule(sides):
                def ge(q):  # the statement "combination q ≥ 0" (sides hold the stored surfaces' signs)
                    return sides[q] if sign[q] > 0 else not sides[q]

                arg = 0
                for b in range(1, nj):  # the smallest gate (arg < b throughout)
                    if ge(cmp[(arg, b)]):  # g_arg ≥ g_b
                        arg = b
                if not ge(up[arg]) and ge(dn[arg]):
                    # saturated, |d| < κ g: which implies g > 0 for every gate, so the gates' own sides
                    # are taken as they are implied (a region of saturated bridges need not watch them)
                    return 1
                if not all(ge(q) for q in gpos):
                    return 0  # some element of S inactive: Q < 0
                if ge(up[arg]):
                    return 2 + arg  # d ≥ κ g: the ramp +κQ
                return 2 + nj + arg  # d < −κ g: the ramp −κQ

            def feasible(sides):
                def ge(q):
                    return sides[q] if sign[q] > 0 else not sides[q]

                arg = 0
                for b in range(1, nj):
                    if ge(cmp[(arg, b)]):
                        arg = b
                saturated = not ge(up[arg]) and ge(dn[arg])
                return not saturated or all(ge(q) for q in gpos)

            table = _table(len(reads), rule)
            ok = _table(len(reads), feasible).astype(bool)
            self.terms.append(_Term(f"B{{{what}}}", np.array(branches), reads, table, ok))
            return len(self.terms) - 1

        def clip(u: np.ndarray, lo: float | None, hi: float | None, name: str, element=None) -> int:
            reads: list[int] = []
            sign: list[float] = []
            for c in ([u - at.one(lo)] if lo is not None else []) + ([u - at.one(hi)] if hi is not None else []):
                idx, sg = surf.add(c, name, element)
                reads.append(idx)
                sign.append(sg)
            branches = [
                at.one(lo) if lo is not None else np.zeros(at.n),
                u,
                at.one(hi) if hi is not None else np.zeros(at.n),
            ]

            def rule(sides):
                ge = [v if sg > 0 else not v for v, sg in zip(sides, sign)]
                q = 0
                if lo is not None:
                    if not ge[q]:
                        return 0
                    q += 1
                if hi is not None and ge[q]:
                    return 2
                return 1

            self.terms.append(_Term(name, np.array(branches), reads, _table(len(reads), rule)))
            return len(self.terms) - 1

        # each fast variable: (constant combination, [(coefficient, term)]); each element's activity likewise
        self.value: list[tuple[np.ndarray, list[tuple[float, int]]]] = []
        self.activity: list[tuple[np.ndarray, list[tuple[float, int]]]] = [None] * m  # type: ignore[list-item]
        self.parts: list[list[str]] = []
        self.active_when: list[tuple[int, tuple[int, ...]]] = []  # per element: (term, its values where j is active)
        fn = nf.fast_names
        sc_terms: dict[int, list[int]] = {}
        for i in range(f):
            base = np.zeros(at.n)
            parts: list[str] = []
            terms: list[tuple[float, int]] = []
            own = set(classes.get(i, []))
            if own:
                betas, pats = self.class_intervals[i]
                ks = []
                for r, pat in enumerate(pats):
                    lo = betas[r - 1] if r > 0 else None
                    hi = betas[r] if r < len(betas) else None
                    ks.append(clip(at.piece(pat, i), lo, hi, f"{fn[i]}[{self.labels[pat]}]",
                                   names[min(own)] if len(own) == 1 else None))  # fmt: skip
                    terms.append((1.0, ks[-1]))
                base = base - at.one(sum(betas))
                sc_terms[i] = ks
                parts.append("SC(" + ", ".join(f"h[{self.labels[p]}]" for p in pats) + ")")
            else:
                base = base + at.piece(0, i)
                parts.append(f"h[{self.labels[0]}]")
            own_mask = sum(1 << j for j in own)
            for S in range(1, 1 << m):
                if own and not (S & ~own_mask):
                    continue  # the own elements alone: in the self-consistent value
                d = self._mobius(S, i)
                if d is None:
                    continue
                if self._negligible(d, S, i):
                    self.dropped[i].append((S, d))
                    continue
                what = "∧".join(names[j] for j in range(m) if (S >> j) & 1)
                terms.append((1.0, bridge(d, S, i, f"{what} on {fn[i]}")))
                parts.append(f"B{{{what}}}")
            self.value.append((base, terms))
            self.parts.append(parts)

        def gated_cross(i: int, j: int, keep_out: int, weight: float, terms: list) -> None:
            """The bridges of fast variable i, gated by element j as well: Σ_T B(δ_T + δ_T∖j, Q_T) over
            T ∋ j, for the Möbius sets S ⊄ keep_out (those already in the element's own part)."""
            gated: dict[int, np.ndarray] = {}
            for S in range(1, 1 << m):
                if not (S & ~keep_out):
                    continue
                d = self._mobius(S, i)
                if d is None or self._negligible(d, S, i):
                    continue
                T = S | (1 << j)
                gated[T] = gated.get(T, 0.0) + d
            for T, d in sorted(gated.items()):
                what = "∧".join(names[q] for q in range(m) if (T >> q) & 1)
                terms.append((weight, bridge(d, T, i, f"{what} on {names[j]}'s force")))

        # the elements' activities
        for j, e in enumerate(nf.elements):
            p = nfo.pivots[j]
            if p is None:  # max(0, g_j), and for an O(ε) fast part n_y the pieces' change from j's own
                k = clip(gate_of[j], 0.0, None, names[j], names[j])
                terms = [(1.0, k)]
                for q in np.flatnonzero(e.normal[s:]).tolist():
                    gated_cross(q, j, 1 << j, real_or_complex(e.normal[s + q]), terms)
                self.activity[j] = (np.zeros(at.n), terms)
                self.active_when.append((k, (1,)))
                continue
            betas, pats = self.class_intervals[p]
            c, beta = nfo.scales[j], -e.offset / nfo.scales[j]
            rb = betas.index(beta)
            ks = sc_terms[p]
            # j is active where the piece of the interval on its active side is beyond β_j
            self.active_when.append((ks[rb + 1], (1, 2)) if np.real(c) > 0 else (ks[rb], (0, 1)))
            const = np.zeros(at.n)
            terms = []
            if np.real(c) > 0:  # active above β_j: c Σ_{r > rb} (clip_r − β_r)
                for r in range(rb + 1, len(pats)):
                    terms.append((c, ks[r]))
                    const = const - c * at.one(betas[r - 1])
            else:  # active below: |c| Σ_{r ≤ rb} (β_{r+1} − clip_r)
                for r in range(rb + 1):
                    terms.append((c, ks[r]))
                    const = const - c * at.one(betas[r])
            gated_cross(p, j, sum(1 << q for q in classes[p]), c, terms)
            self.activity[j] = (const, terms)
        if sum(len(t.reads) for t in self.terms) == 0:
            raise CompositionError("bridged composition: no surfaces")

    # -- evaluation and description -------------------------------------------------------------
    def values(self, X: np.ndarray, T: np.ndarray, omega: float) -> tuple[np.ndarray, np.ndarray]:
        """The composition evaluated directly: ĥ (k, f) and the elements' activities (k, m) at
        slow states X (k, s) and times T (k,), in normal-form coordinates."""
        nf = self.normal_form.system
        h = {p: self._piece(p, omega) for p in self.patterns}
        AR = self.atoms.rows(h, self.nb)
        Z = np.hstack([np.asarray(X, float).reshape(-1, self.s), basis(np.asarray(T, float).reshape(-1), omega,
                                                                          nf.forcing.n_harmonics)])  # fmt: skip
        sides = np.real(Z @ np.array([c @ AR for c in self.surf.combos]).T) >= 0
        key = np.zeros((len(Z), len(self.terms)), dtype=np.int64)
        for t, term in enumerate(self.terms):
            sub = sides[:, term.reads].astype(np.int64) @ (np.int64(1) << np.arange(len(term.reads), dtype=np.int64))
            key[:, t] = term.table[sub]
        vals = [np.array([Z @ (b @ AR) for b in term.branches]) for term in self.terms]  # (n_branches, k)
        rows = np.arange(len(Z))

        def total(spec):
            base, terms = spec
            out = Z @ (base @ AR)
            for c, t in terms:
                out = out + c * vals[t][key[:, t], rows]
            return out

        return np.array([total(v) for v in self.value]).T, np.array([total(a) for a in self.activity]).T

    def choices(self) -> tuple[Composition, ...]:
        """The composition of each fast variable; ``consistent`` from :func:`deep_mismatches` (in a
        complex step's rebuild, the real build's of the same real parts)."""
        nf = self.normal_form.system
        got = _DECIDED.get(nf, self.order, "choices")
        if got is None:
            got = self._choices()
            _DECIDED.put(nf, self.order, "choices", got)
        return got

    def _choices(self) -> tuple[Composition, ...]:
        nf = self.normal_form.system
        pieces = {p: self._piece(p, 1.0) for p in nf.patterns}
        AR = self.atoms.rows({p: self._piece(p, 1.0) for p in self.patterns}, self.nb)

        def left_out(pattern: int, X: np.ndarray, T: np.ndarray) -> np.ndarray:
            Z = np.hstack([X, basis(T, 1.0, nf.forcing.n_harmonics)])
            out = np.zeros((len(X), self.f), dtype=AR.dtype)
            for i, terms in enumerate(self.dropped):
                for S, d in terms:
                    if S & ~pattern == 0:
                        out[:, i] += Z @ (d @ AR)
            return out

        bad = deep_mismatches(nf, pieces, lambda X, T: self.values(X, T, 1.0)[0], left_out=left_out)
        return tuple(
            Composition(
                nf.fast_names[i],
                "auto",
                consistent=i not in bad,
                wrong_regions=tuple(nf.label(p) for p in bad.get(i, ())),
                parts=tuple(self.parts[i]),
            )
            for i in range(self.f)
        )

    # -- the runtime form ----------------------------------------------------------------------
    def selector(self) -> RegionSelector:
        """A keyed selector over the terms' factors (created once; its RegionIndex is the model's)."""
        got = getattr(self, "_selector", None)
        if got is None:
            radix = [t.radix for t in self.terms]
            got = RegionSelector(
                tuple(np.array(t.reads, dtype=np.int64) for t in self.terms),
                tuple(t.table for t in self.terms),
                tuple(radix),
                np.zeros(0, np.int64),
                (),
                RegionIndex(lambda values: [tuple(v) for v in np.asarray(values).tolist()]),
            )
            self._selector = got
            self._relevant = [t.relevant() for t in self.terms]
        return got

    def _static(self, model) -> tuple:
        """What the runtime forms share at every Ω (made once): the surfaces' S_z and their S_phi
        as rows G_s over the inputs Y of :meth:`_inputs`, and the function that computes the
        regions' Ω-independent rows (kept in the index's
        :attr:`~pwlreduce.runtime.selector.RegionIndex.rows`, grown as it meets regions)."""
        got = self.__dict__.get("_shared")
        if got is not None:
            return got
        nfo = self.normal_form
        nf = nfo.system
        s, f, m, n_at = self.s, self.f, self.m, self.atoms.n
        H = {p: self._families(p)[0].H for p in self.patterns}
        AH = self.atoms.rows({p: AffineManifold(H[p], np.zeros((f, self.nb)), 1.0, "", 0) for p in H}, self.nb)[:, :s]
        combos = np.array(self.surf.combos).reshape(len(self.surf.combos), n_at)
        S_z = combos @ AH
        G_s = np.concatenate([combos, np.zeros((len(combos), s))], axis=1)
        K0 = nf.K(nf.eps)
        Kxx, Kxy = K0[:s, :s], K0[:s, s:]
        U = np.array([np.asarray(e.gain(nf.eps))[:s, 0] for e in nf.elements]).T.reshape(s, m)  # (s, m)
        T_inv = nfo.T_inv
        sel = self.selector()
        relevant, value, activity = self._relevant, self.value, self.activity
        idx = sel.regions
        assert idx is not None

        def coef(spec, keys: np.ndarray) -> np.ndarray:
            """A value (base, [(coefficient, term)]) in each region of the keys, over the atoms (k, n_atoms)."""
            base, terms = spec
            out = np.broadcast_to(base, (len(keys), n_at)).copy()
            for c, t in terms:
                out = out + c * self.terms[t].branches[keys[:, t]]
            return out

        def compute(r0: int, r1: int) -> dict:
            """The rows M, L, watched, labels, GN, GK of regions r0..r1-1: with the fast values
            ĥ = C Y_atoms and the activities a = D Y_atoms over the atoms, M = K_xx + K_xy Ĥ + U A_x,
            L = T⁻¹ [I; Ĥ]; N = GN Y, K = GK Y (GN = [K_xy C + U D, I], GK = [T⁻¹_y C, 0])."""
            keys = np.array(idx.ids[r0:r1], dtype=np.int64).reshape(r1 - r0, len(self.terms))
            n_r = len(keys)
            C = np.stack([coef(v, keys) for v in value], axis=1).reshape(n_r, f, n_at)
            D = np.stack([coef(a, keys) for a in activity], axis=1).reshape(n_r, m, n_at)
            Hx, Ax = C @ AH, D @ AH
            watched = np.zeros((n_r, len(combos)), dtype=bool)
            for t in range(len(self.terms)):
                for v in np.unique(keys[:, t]).tolist():
                    watched[np.ix_(keys[:, t] == v, relevant[t][v])] = True
            GN = np.concatenate([Kxy @ C + U @ D, np.broadcast_to(np.eye(s), (n_r, s, s))], axis=2)
            GK = np.concatenate([T_inv[:, s:] @ C, np.zeros((n_r, T_inv.shape[0], s))], axis=2)
            M = Kxx + Kxy @ Hx + U @ Ax
            L = T_inv @ np.concatenate([np.broadcast_to(np.eye(s), (n_r, s, s)), Hx], axis=1)
            labels = tuple(self._region_label(key) for key in keys.tolist())
            return {"M": M, "L": L, "watched": watched, "labels": labels, "GN": GN, "GK": GK}

        got = self._shared = (S_z, G_s, compute, self._lift_only(Kxy, U))
        return got

    def _lift_only(self, Kxy: np.ndarray, U: np.ndarray) -> np.ndarray:
        """Per surface: True where only terms that the slow rows do not read look at it (their
        values change the lift alone), shape (n_surfaces,).

        M = K_xx + K_xy Ĥ + U A_x and N = GN Y with GN = [K_xy C + U D, I] (:meth:`_static`) read
        fast variable i's value through the column K_xy[:, i] and element j's activity through
        U[:, j]: a term in no value with a nonzero column and in no activity with a nonzero gain
        changes neither M nor N, and nor does flipping a surface that only such terms read.
        """
        read: set[int] = set()
        for i, (_, terms) in enumerate(self.value):
            if np.count_nonzero(Kxy[:, i]):
                read.update(t for _, t in terms)
        for j, (_, terms) in enumerate(self.activity):
            if np.count_nonzero(U[:, j]):
                read.update(t for _, t in terms)
        n_surf = len(self.surf.combos)
        looked_at = np.zeros(n_surf, dtype=bool)
        by_slow = np.zeros(n_surf, dtype=bool)
        for t, term in enumerate(self.terms):
            looked_at[term.reads] = True
            if t in read:
                by_slow[term.reads] = True
        return looked_at & ~by_slow

    def runtime(self, omega: float, model) -> PWAModel:
        """The runtime form at Ω: the regions the index has met (at any Ω) built now, the others
        on first entry.  Their M, L, watched surfaces and labels are computed once per region and
        shared by the forms at every Ω (:meth:`_static`); a new Ω evaluates only S_phi and the
        regions' N and K, linear in the inputs Y(Ω) (:meth:`_inputs`)."""
        nf = self.normal_form.system
        S_z, G_s, compute, lift_only = self._static(model)
        Y = self._inputs()(omega)  # (evaluated once: every Ω-dependent row is G Y)
        S_phi = G_s @ Y
        sel = self.selector()
        idx = sel.regions
        assert idx is not None
        if not idx.n_regions:  # the region at rest at t = 0 first
            sel.of_sides(S_phi @ basis(0.0, omega, nf.forcing.n_harmonics) >= 0)
        no_jumps = self.__dict__.get("_no_jumps")  # (one array for every Ω: the structure is shared)
        if no_jumps is None:
            no_jumps = self.__dict__["_no_jumps"] = np.zeros(len(S_z), dtype=bool)
        return growing_form(
            model,
            omega,
            compute,
            lambda G_r: G_r @ Y,
            S_z,
            S_phi,
            sel,
            no_jumps,
            tuple(self.surf.names),
            tuple(self.surf.elements),
            lift_only=lift_only,
        )

    def _region_label(self, key: Sequence[int]) -> str:
        """The elements' sides in a region (``"+-"``) and the bridges on their ramps, if any."""
        signs = "".join("+" if key[t] in vals else "-" for t, vals in self.active_when)
        ramps = [self.terms[t].name for t, v in enumerate(key) if self.terms[t].name.startswith("B") and v >= 2]
        return signs + (f" (bands: {', '.join(ramps)})" if ramps else "")


def _label(pattern: int, m: int) -> str:
    return "".join("+" if (pattern >> j) & 1 else "-" for j in range(m))
