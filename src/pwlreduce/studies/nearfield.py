"""The near-field choice of the max–min compositions: the lattice closest, along the reduced
model's own periodic orbits, to the field the full system actually follows.

The far-field rule ``"auto"`` (:mod:`pwlreduce.reduction.lattice`) decides which piece is right *deep
inside* each region.  The FRC error of a continuous ROM is made elsewhere: a lattice must follow
the other region's manifold on a set next to each switching surface (between the surface and the
set where the two pieces are equal), and how much that costs depends on where the orbits go.
Away from O(ε) relaxation layers after each crossing, the full system's fast state lies on the
*exact* slow manifold of the region it is in (docs/lattice.md, Sect. 9).  So the region-correct
field

    f_ref(x, t) = A_σ x + B_σ h_σ^exact(x, t) + r_1,σ(t),      σ the region of the critical manifold at x,

(the discontinuous ROM with exact manifolds) is what a continuous ROM should be close to.  The
near-field rule picks, per fast variable, among ``"auto"``, ``"min"`` and ``"max"`` the
composition whose matched field ``f_L`` minimises the defect

    J(L) = mean over Ω of the time average over one period of ‖(f_ref − f_L)(x(t), t) / w‖₂,

along the periodic orbits x(t) of the ``auto`` ROM at frequencies across the requested range (w:
the RMS of each component of f_ref along the orbit, so the choice does not depend on the units of
the slow states).  Only the system's matrices and runs of the reduced model are used, never the
full model.  Every combination of the candidates is compared (the fast variables interact: the
defects of two dampers add or cancel in the body's field).  Where combinations tie (symmetric
systems), the first in the order of ``CANDIDATES`` is kept.
"""

from __future__ import annotations

import itertools
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from .._util import integer, positive_float
from ..engine import simulate
from ..errors import CompositionWarning, ConvergenceError, ModelSizeError, ParameterError
from ..periodic import PeriodMap
from ..reduction.lattice import lattice_choices
from ..reduction.manifolds import parse_order, region_manifold
from ..reduction.rom import reduce_hinge
from ..system.cpwl import CPWLSystem
from ..system.forcing import basis
from ..system.hinge import HingeSystem

__all__ = ["NEAR_FIELD", "NearFieldChoice", "near_field_rules", "resolve_variant", "default_frequencies"]

#: the name of the rule (a variant, or one entry of a per-fast-variable list)
NEAR_FIELD = "near-field"
#: the candidate compositions per fast variable, in the order ties are kept
CANDIDATES = ("far-field", "min", "max")
#: an orbit is 1-periodic when z(T) − z(0) is below this fraction of max |z| (SweepOptions.period_rtol)
PERIOD_RTOL = 1e-3
#: at most this many combinations of candidate compositions are compared
MAX_COMBINATIONS = 256


@dataclass(frozen=True, eq=False)
class NearFieldChoice(Sequence):
    """The near-field rules, one per fast variable; a sequence of rules that ``reduce`` accepts.

    Attributes
    ----------
    rules : tuple of str
        Per fast variable ``"min"``, ``"max"`` or ``"auto"`` (``auto`` only where its composition
        is neither min nor max, which needs several elements), or a fixed rule given by the caller.
    fast_names : tuple of str
    omegas : ndarray, shape (F,)
        The frequencies whose orbits were used (the 1-periodic ones).
    scores : dict
        Defect J of every evaluated combination of rules.
    label : str
        ``"near-field"`` (the variant name a reduced model built from it carries).
    """

    rules: tuple[str, ...]
    fast_names: tuple[str, ...]
    omegas: np.ndarray
    scores: dict = field(repr=False)
    label: str = NEAR_FIELD

    def __len__(self) -> int:
        return len(self.rules)

    def __getitem__(self, k):
        return self.rules[k]

    def __iter__(self):
        return iter(self.rules)


def default_frequencies(system: HingeSystem, n: int = 12) -> np.ndarray:
    """n frequencies evenly spaced from half the lowest to twice the highest natural frequency of
    the regions' slow dynamics at ε = 0 (|λ| of A_σ + B_σ H_c,σ): the main resonances and the
    2:1 and 1:2 ones, the range an FRC of the model covers.

    Raises
    ------
    ParameterError
        When no region has a nonzero slow eigenvalue (then give ``omegas``).
    """
    nf = system.normal_form().system
    s = nf.n_slow
    found: list[float] = []
    for p in nf.patterns:
        K = nf.region_K(p)(0.0)
        h = region_manifold(nf.region(p), 0, 1.0)
        found.extend(np.abs(np.linalg.eigvals(K[:s, :s] + K[:s, s:] @ h.H)).tolist())
    mags = np.array(found)
    mags = mags[mags > 1e-9 * max(1.0, float(np.max(mags, initial=0.0)))]
    if not len(mags):
        raise ParameterError(
            f"near_field_rules: {system.name} has no nonzero slow eigenvalue to place the frequencies; give 'omegas'"
        )
    return np.linspace(0.5 * float(mags.min()), 2.0 * float(mags.max()), n)


def _frequencies(system: HingeSystem, omegas, n_frequencies: int) -> np.ndarray:
    if omegas is None:
        return default_frequencies(system, n_frequencies)
    om = np.atleast_1d(np.asarray(omegas, dtype=float)) if not isinstance(omegas, str) else None
    if om is None or om.ndim != 1 or not len(om):
        raise ParameterError(f"near_field_rules: 'omegas' must be a non-empty sequence of frequencies, got {omegas!r}")
    for w in om:
        positive_float("near_field_rules", "omegas", w)
    if len(om) > n_frequencies:  # a sweep grid: n_frequencies of it, evenly spread, ends included
        om = om[np.unique(np.round(np.linspace(0, len(om) - 1, n_frequencies)).astype(int))]
    return np.sort(om)


def _orbit(rt, n_periods: int, n_samples: int):
    """(t, z) of one period of the steady state from rest, or None when it is not 1-periodic."""
    T = rt.period
    z0 = PeriodMap(rt).run(np.zeros(rt.n_states), n_periods).z_end
    t = np.linspace(n_periods * T, (n_periods + 1) * T, n_samples + 1)
    z = simulate(rt, (t[0], t[-1]), z0, t_eval=t).z
    if np.max(np.abs(z[-1] - z[0])) > PERIOD_RTOL * max(float(np.max(np.abs(z))), 1e-300):
        return None
    return t, z


def _field(rt, z, t) -> np.ndarray:
    """The field M_r z + N_r φ(t) at every sample, each in its own region; shape (n_t, n)."""
    r = rt.region(z, t)
    return np.einsum("kij,kj->ki", rt.M[r], z) + np.einsum("kij,kj->ki", rt.N[r], rt.phi(t))


class _MatchedFields:
    """The matched field f_L(x, t) = A_ρ x + B_ρ ĥ(x, t) + r_1,ρ(t) of any combination of rules along
    the sampled orbits, from the pieces (what ``reduce_hinge(system, rules, order).runtime(Ω)``
    evaluates, without building each model): ĥ_i is the lattice of the pieces of fast variable i
    with the rule's groups, and ρ the elements' activity on it (docs/lattice.md, Sect. 7)."""

    def __init__(self, nfo, order, comps, start, fixed, data):
        nf = self.nf = nfo.system
        self.nfo = nfo
        self.pats = list(nf.patterns)
        s, eps = nf.n_slow, nf.eps
        self.blocks = {p: (nf.region_K(p)(eps)[:s, :s], nf.region_K(p)(eps)[:s, s:]) for p in self.pats}
        self.groups = {}  # (fast variable, rule) -> groups as pattern ints
        for i in range(nf.n_fast):
            for c, ch in comps.items():
                self.groups[(i, c)] = [[nf.pattern(lb) for lb in g] for g in ch[i].groups]
        for i, r in enumerate(start):  # the caller's fixed rules
            self.groups.setdefault((i, r), [[nf.pattern(lb) for lb in g] for g in fixed[i].groups])
        self.orbits = []  # per orbit: (x, φ, pieces {pattern: (n_t, f)}, forcing {pattern: (s, nb)}, lattice cache)
        for om, t, z, _, _ in data:
            ph = basis(t, om, nf.forcing.n_harmonics)
            h = {p: region_manifold(nf.region(p), order, om) for p in self.pats}
            vals = {p: z @ h[p].H.T + ph @ h[p].V.T for p in self.pats}
            R = {p: nf.region_forcing(p).matrix(eps, om)[:s] for p in self.pats}
            self.orbits.append((z, ph, vals, R, {}))
        m = nf.n_elements
        self.nearest = np.array([min(self.pats, key=lambda q: (bin(q ^ p).count("1"), q)) for p in range(1 << m)])

    def _lattice(self, k: int, i: int, rule: str) -> np.ndarray:
        z, ph, vals, R, cache = self.orbits[k]
        if (i, rule) not in cache:
            cache[(i, rule)] = np.max(
                [np.min([vals[p][:, i] for p in g], axis=0) for g in self.groups[(i, rule)]], axis=0
            )
        return cache[(i, rule)]

    def __call__(self, k: int, rules: tuple) -> np.ndarray:
        """The matched slow field along orbit k, shape (n_t, s)."""
        z, ph, vals, R, _ = self.orbits[k]
        nf, nfo = self.nf, self.nfo
        hh = np.column_stack([self._lattice(k, i, r) for i, r in enumerate(rules)])
        pat = np.zeros(len(z), dtype=np.int64)
        for j, e in enumerate(nf.elements):
            p = nfo.pivots[j]
            sj = (z @ e.normal[: nf.n_slow] if p is None else nfo.scales[j] * hh[:, p]) + e.offset
            pat |= (sj >= 0).astype(np.int64) << j
        pat = self.nearest[pat]
        out = np.empty_like(z)
        for p in np.unique(pat).tolist():
            sel = pat == p
            A, B = self.blocks[p]
            out[sel] = z[sel] @ A.T + hh[sel] @ B.T + ph[sel] @ R[p].T
        return out


def near_field_rules(
    system: HingeSystem | CPWLSystem,
    omegas=None,
    *,
    order=1,
    rules: Sequence[str] | None = None,
    n_frequencies: int = 12,
    n_periods: int = 60,
    n_samples: int = 1000,
) -> NearFieldChoice:
    """The near-field choice of the composition of every fast variable (see the module docstring).

    Parameters
    ----------
    system : HingeSystem or CPWLSystem
        A CPWLSystem is taken in its one-element hinge form; its rules are then ``"min"``/``"max"``.
    omegas : array_like of float, shape (F,), optional
        Frequencies of the requested range (a sweep grid is thinned to ``n_frequencies`` of its
        points); by default :func:`default_frequencies`.
    order : int or "exact"
        Order of the ROM's pieces (as in ``reduce``).
    rules : sequence of str, optional
        One entry per fast variable: ``"near-field"`` (chosen here) or a fixed rule (``"min"``,
        ``"max"``, ``"auto"``, a region label); default all ``"near-field"``.
    n_frequencies : int
        Frequencies used (≥ 1).
    n_periods : int
        Forcing periods from rest before the recorded one (≥ 1).
    n_samples : int
        Samples of the recorded period (≥ 10).

    Returns
    -------
    NearFieldChoice

    Raises
    ------
    ParameterError
        For an invalid argument.
    ModelSizeError
        For more than ``MAX_COMBINATIONS`` combinations of candidates (fix some with ``rules``).
    ConvergenceError
        When the ROM has no 1-periodic orbit at any of the frequencies.
    """
    given = None if rules is None else tuple(rules)
    if isinstance(system, CPWLSystem):
        system = HingeSystem.from_cpwl(system)
        if given is not None:  # the one-element names of the region rules
            rules = tuple({"plus": "+", "minus": "-"}.get(r, r) for r in given)
    elif not isinstance(system, HingeSystem):
        raise ParameterError(
            f"near_field_rules: 'system' must be a HingeSystem or CPWLSystem, got {type(system).__name__}"
        )
    order = parse_order(order)
    n_frequencies = integer("near_field_rules", "n_frequencies", n_frequencies, 1)
    n_periods = integer("near_field_rules", "n_periods", n_periods, 1)
    n_samples = integer("near_field_rules", "n_samples", n_samples, 10)
    f = system.n_fast
    free = [True] * f if rules is None else [r == NEAR_FIELD for r in rules]
    if rules is not None and (isinstance(rules, str) or len(rules) != f):
        raise ParameterError(f"near_field_rules: 'rules' must hold {f} entries, one per fast variable, got {rules!r}")
    start = tuple("far-field" if fr else r for fr, r in zip(free, rules or ("far-field",) * f))
    fixed = lattice_choices(system, order, start)  # validates the fixed rules (ParameterError, CompositionError)
    # per fast variable the candidates with distinct compositions (for one element auto is min or max)
    with warnings.catch_warnings():  # candidates, not the user's choice: their warnings are not the user's
        warnings.simplefilter("ignore", CompositionWarning)
        comp = {c: lattice_choices(system, order, (c,) * f) for c in CANDIDATES}
    cands = []
    for i in range(f):
        seen, keep = [], []
        for c in CANDIDATES:
            g = frozenset(frozenset(x) for x in comp[c][i].groups)
            if g not in seen:
                seen.append(g)
                keep.append(c)
        cands.append(keep)
    oms = _frequencies(system, omegas, n_frequencies)
    base = reduce_hinge(system, start, order)
    ref = reduce_hinge(system, "discontinuous", "exact")
    data = []  # per usable frequency: (omega, t, z, reference field, weights)
    for om in oms:
        orb = _orbit(base.runtime(float(om)), n_periods, n_samples)
        if orb is None:
            continue
        t, z = orb
        fr = _field(ref.runtime(float(om)), z, t)
        w = np.sqrt(np.mean(fr**2, axis=0))
        data.append((float(om), t, z, fr, np.maximum(w, 1e-12 * max(float(np.max(w)), 1e-300))))
    if not data:
        raise ConvergenceError(
            f"near_field_rules: the reduced model of {system.name} has no 1-periodic orbit at any of the frequencies "
            f"{', '.join(f'{w:g}' for w in oms)}; give other 'omegas'"
        )
    nfo = system.normal_form()
    fields = _MatchedFields(nfo, order, comp, start, fixed, data)
    scores: dict[tuple, float] = {}

    def score(rs: tuple) -> float:
        if rs not in scores:
            scores[rs] = float(
                np.mean([np.mean(np.linalg.norm((d[3] - fields(k, rs)) / d[4], axis=1)) for k, d in enumerate(data)])
            )
        return scores[rs]

    options = [cands[i] if free[i] else [start[i]] for i in range(f)]
    n_comb = int(np.prod([len(o) for o in options]))
    if n_comb > MAX_COMBINATIONS:
        raise ModelSizeError(
            f"near_field_rules: {n_comb} combinations of compositions for the {f} fast variables of {system.name} "
            f"(limit {MAX_COMBINATIONS}); fix some with 'rules' (e.g. 'auto' or 'min' for the ones that matter less)"
        )
    best = min(itertools.product(*options), key=score)  # ties: the first (candidates in CANDIDATES order)
    # name auto by the rule it equals where it is min or max (one element)
    by_caller = given if given is not None else ()  # free[i] is False only for a rule the caller gave
    named = tuple(_plain(comp, i, r) if free[i] else by_caller[i] for i, r in enumerate(best))
    return NearFieldChoice(named, system.fast_names, np.array([d[0] for d in data]), scores)


def _plain(comp, i: int, rule: str) -> str:
    """``"min"``/``"max"`` where the auto composition of fast variable i is that one."""
    if rule != "far-field":
        return rule
    g = frozenset(frozenset(x) for x in comp["far-field"][i].groups)
    for c in ("min", "max"):
        if g == frozenset(frozenset(x) for x in comp[c][i].groups):
            return c
    return rule


def resolve_variant(system, variant, order=1, omegas=None):
    """``variant`` with ``"near-field"`` (the variant, or entries of a per-fast-variable list)
    replaced by :func:`near_field_rules`; anything else unchanged."""
    if isinstance(variant, str):
        if variant != NEAR_FIELD:
            return variant
        return near_field_rules(system, omegas, order=order)
    variant = tuple(variant)
    if NEAR_FIELD not in variant:
        return variant
    hs = HingeSystem.from_cpwl(system) if isinstance(system, CPWLSystem) else system
    if len(variant) != hs.n_fast:
        raise ParameterError(
            f"argument 'variant' as a sequence must hold {hs.n_fast} rules, one per fast variable, got {len(variant)}"
        )
    return near_field_rules(system, omegas, order=order, rules=variant)
