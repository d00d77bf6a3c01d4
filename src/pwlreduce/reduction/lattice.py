"""The max–min (lattice) composition of the regions' slow manifolds, per fast variable.

For one fast variable i with affine pieces h_σ,i (one per region σ that occurs) the composition is

    ĥ_i = max_g min_{σ ∈ G_g} h_σ,i,

continuous for any groups G_g.  ``"auto"`` builds Ovchinnikov's groups (Ovchinnikov 2002:
every continuous piecewise-affine function f with pieces f_σ on cells P_σ is
max_σ min_{τ ∈ S_σ} f_τ with S_σ = {τ : f_τ ≥ f_σ on P_σ}) on the cells of the critical manifold,
with linear programs, so that the composition of the critical pieces *is* the critical manifold
and that of the O(ε) pieces follows each region's piece deep inside its cell.  Where two regions'
pieces coincide at ε = 0 the O(ε) difference decides in the far field of the cell (the paper's
argument of Sect. 4.1, Eqs. 35–38, along the cell's deepest recession direction).  See docs/lattice.md.
"""

from __future__ import annotations

import weakref
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..errors import CompositionError, ParameterError
from ..system.hinge import HingeSystem, RealPartDecisions, as_hinge
from .manifolds import AffineManifold, region_manifold

__all__ = ["Composition", "LatticeChoice", "lattice_choices", "lattice_value", "HINGE_RULES"]

#: per-fast-variable rules of a matched hinge ROM (besides a region label such as "+-")
HINGE_RULES = ("min", "max", "far-field")
_TOL = 1e-11


@dataclass(frozen=True)
class Composition:
    """How a continuous ROM composes one fast variable from the regions' pieces (``model.choices``):
    a max–min lattice (``groups``) or the bridged composition of variant ``"auto"`` (``parts``).

    Attributes
    ----------
    fast_name : str
    rule : str
        ``"far-field"``, ``"min"``, ``"max"`` or a region label (a lattice), ``"auto"`` (bridged).
    groups : tuple of tuple of str
        A lattice: ĥ = max over groups of min over the regions' pieces in the group (region
        labels); empty for the bridged composition.
    consistent : bool
        Whether deep inside every region the composition is that region's own piece
        (:func:`pwlreduce.reduction.deep.deep_mismatches`), and, for ``"far-field"``, whether the far
        field decides every comparison the groups rest on.  False: the composition is continuous
        but follows another region's piece deep inside the regions ``wrong_regions``.
    wrong_regions : tuple of str
        The regions deep inside which it is not the region's own piece.
    parts : tuple of str
        The bridged composition: the terms of ĥ, the self-consistent value over the variable's own
        elements and one bridge per set of elements whose Möbius coefficient is not zero; empty
        for a lattice.
    """

    fast_name: str
    rule: str
    groups: tuple[tuple[str, ...], ...] = ()
    consistent: bool = True
    wrong_regions: tuple[str, ...] = ()
    parts: tuple[str, ...] = ()

    def expression(self, label: str = "h") -> str:
        """``max(min(h[++], h[+-]), h[--])`` (a lattice) or ``SC(h[--], h[+-]) + B{bump}`` (bridged)."""
        if self.parts:
            return " + ".join(p.replace("h[", f"{label}[") for p in self.parts)

        def grp(g):
            return g[0] if len(g) == 1 else f"min({', '.join(g)})"

        parts = [grp(tuple(f"{label}[{r}]" for r in g)) for g in self.groups]
        return parts[0] if len(parts) == 1 else f"max({', '.join(parts)})"


#: the former name of :class:`Composition` (a lattice's composition), kept for scripts that use it
LatticeChoice = Composition


def _critical_cells(nf: HingeSystem, hc: dict[int, AffineManifold]):
    """Per pattern σ the cell P_σ = {x : σ_j s_j(x, h_c,σ(x)) ≥ 0} of the critical manifold
    (forcing frozen at its constant part, φ = e_0) as (A_ub, b_ub) with A_ub x ≤ b_ub, and an
    interior point (None when the cell has no interior)."""
    from scipy.optimize import linprog

    s = nf.n_slow
    cells = {}
    for pat, h in hc.items():
        rows, rhs = [], []
        for j, e in enumerate(nf.elements):
            n0 = e.normal0  # the critical manifold's cells: the normal at ε = 0
            a = np.real(n0[:s] + n0[s:] @ h.H)  # (decisions: the real parts)
            beta = np.real(n0[s:] @ h.V[:, 0] + e.offset)
            sg = 1.0 if (pat >> j) & 1 else -1.0
            rows.append(-sg * a)  # σ (a·x + β) ≥ 0  ⇔  −σ a·x ≤ σ β
            rhs.append(sg * beta)
        A_ub, b_ub = np.array(rows), np.array(rhs)
        # interior: maximise τ with A_ub x + τ |a| ≤ b_ub, τ ≤ 1
        norms = np.maximum(np.linalg.norm(A_ub, axis=1), 1e-300)
        res = linprog(
            np.r_[np.zeros(s), -1.0],
            A_ub=np.hstack([A_ub, norms[:, None]]),
            b_ub=b_ub,
            bounds=[(None, None)] * s + [(None, 1.0)],
            method="highs",
        )
        inside = res.x[:s] if res.status == 0 and -res.fun > 1e-9 else None
        cells[pat] = (A_ub, b_ub, inside)
    return cells


def _lp_min(c, A_ub, b_ub, box: float | None = None):
    """min c·x over {A_ub x ≤ b_ub} (and |x_i| ≤ box); None when unbounded below.  Without a box,
    the closed form :func:`_cell_min` where it decides, else a linear program."""
    from scipy.optimize import linprog

    if box is None:
        got = _cell_min(np.asarray(c, dtype=float), np.asarray(A_ub, dtype=float), np.asarray(b_ub, dtype=float))
        if got is not _UNDECIDED:
            return got

    bounds = [(None, None) if box is None else (-box, box)] * len(c)
    res = linprog(c, A_ub=A_ub, b_ub=b_ub, bounds=bounds, method="highs")
    if res.status == 3:
        return None
    if res.status != 0:
        return None
    return float(res.fun)


#: what :func:`_cell_min` returns when it leaves the minimum to the linear program
_UNDECIDED = object()
#: :func:`_cell_min`: relative size below which a part of c, or a multiplier, counts as a tie
_CELL_TIE = 1e-6


def _cell_min(c: np.ndarray, A: np.ndarray, b: np.ndarray):
    """min c·x over a cell {A x ≤ b} with an interior, by its dual where that is clear-cut.

    The dual is max −b·λ over λ ≥ 0 with Aᵀλ = −c; its solutions of the equation are
    λ = −μ + t n, μ the least-squares solution of Aᵀμ = c and n spanning the null space of Aᵀ.
    If c has a part across the rows' span there are none: c·x is unbounded below (``None``).  With
    independent rows (no n) or one dependent row (a line of solutions, as the full car's four
    wheels on three body coordinates), λ ≥ 0 is an interval of t: empty, the primal is unbounded
    (``None``); else the primal minimum is the dual's, b·μ − t* (b·n) at the end t* of the interval
    that maximises it (the cell is not empty, so that end is finite).  ``_UNDECIDED`` (the linear
    program decides) for more dependent rows, and where a relative :data:`_CELL_TIE` decides
    (c's part across the span, an interval of nearly zero length, an end at infinity).
    """
    m, s = A.shape
    norms = np.linalg.norm(A, axis=1)
    cn = float(np.linalg.norm(c))
    if cn == 0.0 or np.any(norms == 0.0):
        return _UNDECIDED
    A, b = A / norms[:, None], b / norms  # unit rows: λ in units of |c|
    U, sv, Vt = np.linalg.svd(A)
    rank = int(np.sum(sv > 1e-9 * sv[0]))
    if m - rank > 1 or (rank < len(sv) and sv[rank] > 1e-13 * sv[0]):
        return _UNDECIDED  # (nearly dependent rows beyond one)
    mu = U[:, :rank] @ ((Vt[:rank] @ c) / sv[:rank])  # Aᵀμ ≈ c, least squares (Aᵀ = V S Uᵀ)
    across = float(np.linalg.norm(c - A.T @ mu))
    if across > _CELL_TIE * cn:
        return None
    if across > 1e-12 * cn:
        return _UNDECIDED
    lam0 = -mu
    if rank == m:  # λ = −μ is the only candidate
        if np.any(np.abs(lam0) <= _CELL_TIE * cn):
            return _UNDECIDED
        return None if np.any(lam0 < 0) else float(b @ mu)
    n = U[:, rank]
    lo, hi = -np.inf, np.inf
    for lj, nj in zip(lam0, n):
        if abs(nj) <= 1e-12:
            if abs(lj) <= _CELL_TIE * cn:
                return _UNDECIDED
            if lj < 0:
                return None
        elif nj > 0:
            lo = max(lo, -lj / nj)
        else:
            hi = min(hi, -lj / nj)
    if hi - lo < -_CELL_TIE * cn:
        return None
    if hi - lo <= _CELL_TIE * cn:
        return _UNDECIDED
    bn = float(b @ n)
    t = lo if bn > 0 else hi  # the dual objective −b·λ0 − t (b·n), maximised
    if abs(bn) <= 1e-12 * max(1.0, float(np.max(np.abs(b)))):
        t = lo if np.isfinite(lo) else hi  # (constant along the line)
    if not np.isfinite(t):
        return _UNDECIDED
    return float(b @ mu - t * bn)


def _auto_groups(nf: HingeSystem, i: int, hc, hs, cells, memo: dict | None = None):
    """Ovchinnikov's groups for fast variable i and whether the far field decided every test.

    ``memo`` (:func:`_shared`) holds the results that depend on the critical pieces and cells
    only, shared by every order and fast variable: each cell's deep direction and each O(1)
    comparison (``("lp", i, σ, τ)``), so the ROMs of one system solve each linear program once.
    """
    memo = {} if memo is None else memo
    consistent = True
    groups = []
    live = [p for p in hc if cells[p][2] is not None]
    scale = max(1.0, max(float(np.max(np.abs(h.H[i]))) for h in hc.values()))
    for sig in live:
        A_ub, b_ub, _ = cells[sig]
        members = [sig]
        for tau in live:
            if tau == sig:
                continue
            dH = hc[tau].H[i] - hc[sig].H[i]
            dg = hc[tau].V[i, 0] - hc[sig].V[i, 0]
            if np.max(np.abs(dH)) > _TOL * scale or abs(dg) > _TOL * scale:
                key = ("lp", i, sig, tau)
                if key not in memo:
                    low = _lp_min(dH, A_ub, b_ub)
                    memo[key] = low is not None and low + dg >= -1e-9 * scale
                if memo[key]:
                    members.append(tau)
                continue
            # equal at ε = 0: the O(ε) difference decides, deep inside the cell (the paper's far field)
            dS = hs[tau].H[i] - hs[sig].H[i]
            dS0 = hs[tau].V[i, 0] - hs[sig].V[i, 0]
            if np.max(np.abs(dS)) <= _TOL * scale and abs(dS0) <= _TOL * scale:
                members.append(tau)  # the same piece: either is the one
                continue
            if ("deep", sig) not in memo:
                memo["deep", sig] = _deep_direction(A_ub, b_ub)
            deep, point = memo["deep", sig]
            slope = float(dS @ deep) if deep is not None else float(dS @ point + dS0)
            if abs(slope) <= 1e-9 * max(float(np.max(np.abs(dS))), abs(dS0)):
                consistent = False  # the far field does not decide: min, as for one element (RuleChoice)
                members.append(tau)
                continue
            if deep is None and _varies_along_cone(dS, A_ub):
                consistent = False  # a slab whose pieces cross along it: decided at its centre only
            if slope > 0:
                members.append(tau)
        groups.append(tuple(members))
    return groups, consistent


def _deep_direction(A_ub, b_ub):
    """(v, None) with v the unit direction of the cell's recession cone farthest from its walls
    (for a half-space: its inward normal, the paper's g), or (None, x) with x the point farthest
    from the walls when the cone has no interior (a slab between parallel surfaces)."""
    from scipy.optimize import linprog

    s = A_ub.shape[1]
    norms = np.maximum(np.linalg.norm(A_ub, axis=1), 1e-300)
    units = A_ub / norms[:, None]
    if all(np.max(np.abs(u - units[0])) <= 1e-12 for u in units):  # one wall: its normal
        return -units[0], None
    # maximise τ with A_ub v + τ |a| ≤ 0 and |v|_1 ≤ 1 (v = p − q, p, q ≥ 0)
    res = linprog(
        np.r_[np.zeros(2 * s), -1.0],
        A_ub=np.vstack([np.hstack([A_ub, -A_ub, norms[:, None]]), np.r_[np.ones(2 * s), 0.0][None, :]]),
        b_ub=np.r_[np.zeros(len(b_ub)), 1.0],
        bounds=[(0.0, None)] * (2 * s) + [(None, None)],
        method="highs",
    )
    if res.status == 0 and -res.fun > 1e-9:
        v = res.x[:s] - res.x[s : 2 * s]
        return v / np.linalg.norm(v), None
    # no interior cone: the point farthest from the walls, and of those the smallest (|x|_1)
    res = linprog(
        np.r_[np.zeros(s), -1.0],
        A_ub=np.hstack([A_ub, norms[:, None]]),
        b_ub=b_ub,
        bounds=[(None, None)] * s + [(None, None)],
        method="highs",
    )
    if res.status != 0:
        return None, np.zeros(s)
    tau = -res.fun
    res2 = linprog(
        np.r_[np.zeros(s), np.ones(2 * s)],
        A_ub=np.vstack(
            [
                np.hstack([A_ub, np.zeros((len(b_ub), 2 * s))]),
                np.hstack([np.eye(s), -np.eye(s), np.zeros((s, s))]),
                np.hstack([-np.eye(s), np.zeros((s, s)), -np.eye(s)]),
            ]
        ),
        b_ub=np.r_[b_ub - (tau - 1e-12 * max(1.0, abs(tau))) * norms, np.zeros(2 * s)],
        bounds=[(None, None)] * s + [(0.0, None)] * (2 * s),
        method="highs",
    )
    return None, (res2.x[:s] if res2.status == 0 else res.x[:s])


def _varies_along_cone(d: np.ndarray, A_ub: np.ndarray) -> bool:
    """Whether d·v takes both signs on the recession cone {A_ub v ≤ 0} (|v|_∞ ≤ 1)."""
    lo = _lp_min(d, A_ub, np.zeros(A_ub.shape[0]), box=1.0)
    hi = _lp_min(-d, A_ub, np.zeros(A_ub.shape[0]), box=1.0)
    tol = 1e-9 * float(np.max(np.abs(d)))
    return lo is not None and hi is not None and lo < -tol and -hi > tol


def lattice_value(groups, values) -> float:
    """max over groups of min over the members' values (``values``: a mapping member → value)."""
    return max(min(values[p] for p in g) for g in groups)


def lattice_choices(system: HingeSystem, order=1, rules: Sequence[str] | str = "far-field") -> tuple[Composition, ...]:
    """The max–min composition of every fast variable (normal-form order = the user's order).

    ``"auto"`` (the a priori choice) is computed on the critical manifold with the forcing frozen
    at its constant part, so it does not depend on Ω; it is then checked: the lattice of the
    critical pieces must equal each region's critical piece inside that region, or a
    :class:`~pwlreduce.errors.CompositionError` says where it does not (the critical manifold is
    then not the graph of a continuous function there) and that ``variant="critical"``, or a
    region's manifold for that fast variable, is the usable choice.

    Parameters
    ----------
    system : HingeSystem
    order : int or "exact"
        Order of the pieces used where the critical pieces coincide.
    rules : str or sequence of str
        One rule for every fast variable or one per fast variable: ``"auto"``, ``"min"``,
        ``"max"`` or a region label.

    Returns
    -------
    tuple of Composition
    """
    nfo = as_hinge(system, "system").normal_form()
    nf = nfo.system
    f = nf.n_fast
    rules = (rules,) * f if isinstance(rules, str) else tuple(rules)
    if len(rules) != f:
        raise ParameterError(f"argument 'rules' must hold {f} rules (one per fast variable), got {len(rules)}")
    quiet = "min" not in rules and "max" not in rules  # (min and max may warn: composed at every call)
    done = _GEOMETRY.get(nf, {}).get(order, {}).get("choices", {}).get(rules) if quiet else None
    if done is not None:  # (the critical and the discontinuous ROM compose the same lattice)
        return done
    done = _CHOICES.get(nf, order, rules)  # (a complex step's rebuild: the real build's, on the same real parts)
    if done is not None:
        return done
    pats = nf.patterns
    labels = [nf.label(p) for p in pats]
    out: list[Composition] = []
    need_auto = "far-field" in rules or "min" in rules or "max" in rules
    if need_auto:
        _check_lattice_work(nf, order, [i for i, r in enumerate(rules) if r == "far-field"])
        got = _geometry(nf, order)
        hc, hs, cells = got["hc"], got["hs"], got["cells"]
    for i, rule in enumerate(rules):
        name = nf.fast_names[i]
        if rule == "min":
            out.append(Composition(name, rule, (tuple(labels),)))
        elif rule == "max":
            out.append(Composition(name, rule, tuple((lb,) for lb in labels)))
        elif rule == "far-field":
            known = got["groups"]
            if i not in known:
                known[i] = _auto_groups(nf, i, hc, hs, cells, got["memo"])
            groups, consistent = known[i]
            if not consistent and _same_critical_piece(hc, i):
                # no O(1) structure and a far field that does not decide: the smallest piece, as for
                # one element when the slope vanishes (RuleChoice, the paper's Sect. 4.1 undecided)
                groups = [tuple(pats)]
            groups = _prune(groups)
            _check_critical_lattice(nf, i, groups, hc, cells)
            out.append(Composition(name, "far-field", tuple(tuple(nf.label(p) for p in g) for g in groups), consistent))
        elif isinstance(rule, str) and rule in labels:
            out.append(Composition(name, rule, ((rule,),)))
        else:
            raise ParameterError(
                f"rule {rule!r} for fast variable {name}: expected one of {', '.join(HINGE_RULES)} or a region "
                f"label ({', '.join(labels)})"
            )
    if "min" in rules or "max" in rules:
        _warn_if_not_critical(nf, rules, out, hc, cells)
    result = _with_deep_check(nf, order, tuple(out))
    if quiet and need_auto:
        got["choices"][rules] = result
    _CHOICES.put(nf, order, rules, result)
    return result


#: per normal-form system: per order its pieces, critical cells, far-field groups (the linear
#: programs of a system of several elements, computed once for all its ROMs) and the compositions
#: made of them without a warning (``choices``, by rules)
_GEOMETRY: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
#: per normal-form system: what every order shares (:func:`_shared`)
_SHARED: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
#: the real builds' compositions by (order, rules), for the complex-step rebuilds at their point
_CHOICES = RealPartDecisions(64)


def _check_lattice_work(nf: HingeSystem, order, far_field: list[int]) -> None:
    """Refuse, before any linear program, a lattice estimated beyond the time budget
    (:func:`pwlreduce.reduction.cost.check_work`): its cells and the far-field groups not yet computed."""
    from .cost import LP_SECONDS, check_work, lattice_estimate, time_budget

    if time_budget() is None:
        return
    got = _GEOMETRY.get(nf, {}).get(order)
    todo = [i for i in far_field if got is None or i not in got["groups"]]
    if got is not None and not todo:
        return
    seconds, n_lp, counted = lattice_estimate(nf, todo)
    if got is None and not todo:
        seconds, n_lp = len(nf.patterns) * LP_SECONDS, len(nf.patterns)
    check_work(
        seconds,
        f"the lattice of the reduced model of {nf.name} ({nf.n_elements} elements, {len(nf.patterns)} regions: "
        f"{'' if counted else 'about '}{n_lp:.3g} linear programs)",
        "give fewer elements, or use the full model (variant 'full')",
    )


def _geometry(nf: HingeSystem, order) -> dict:
    """The critical and order-N pieces of every region, the critical cells (:func:`_critical_cells`)
    and, filled as they are asked for, the far-field groups of each fast variable (:func:`_auto_groups`)."""
    per_order = _GEOMETRY.setdefault(nf, {})
    got = per_order.get(order)
    if got is None:
        # (decisions only: the real parts, the structure at a complex step's real point)
        shared = _shared(nf)
        hs = {p: _real(region_manifold(nf.region(p), order, 1.0)) for p in nf.patterns}
        got = per_order[order] = {"hc": shared["hc"], "hs": hs, "cells": shared["cells"], "groups": {},
                                  "memo": shared["memo"], "choices": {}}  # fmt: skip
    return got


def _shared(nf: HingeSystem) -> dict:
    """What the lattices of every order share: the critical pieces ``hc`` (real parts: decisions
    only), their cells ``cells`` (:func:`_critical_cells`) and ``memo``, the linear programs'
    results on them (:func:`_auto_groups`)."""
    got = _SHARED.get(nf)
    if got is None:
        hc = {p: _real(region_manifold(nf.region(p), 0, 1.0)) for p in nf.patterns}
        got = _SHARED[nf] = {"hc": hc, "cells": _critical_cells(nf, hc), "memo": {}}
    return got


def _real(h: AffineManifold) -> AffineManifold:
    """The manifold's real part (a complex step's pieces, for decisions)."""
    if not (np.iscomplexobj(h.H) or np.iscomplexobj(h.V)):
        return h
    return AffineManifold(np.real(h.H), np.real(h.V), h.omega, h.side, h.order)


def _reproduces(nf: HingeSystem, i: int, groups, hc, cells) -> bool:
    """Whether the lattice of the groups (labels) over the critical pieces is the critical manifold."""
    try:
        _check_critical_lattice(nf, i, [tuple(nf.pattern(lb) for lb in g) for g in groups], hc, cells)
    except CompositionError:
        return False
    return True


def _warn_if_not_critical(nf: HingeSystem, rules, choices, hc, cells) -> None:
    """Warn where a min or max composition is not the critical manifold (it then follows another
    region's piece at O(1) inside a region), naming the rules that reproduce it for that variable."""
    import warnings

    from .._util import user_stacklevel
    from ..errors import CompositionWarning

    labels = [nf.label(p) for p in nf.patterns]
    bad = []
    for i, (rule, c) in enumerate(zip(rules, choices)):
        if rule not in ("min", "max") or _reproduces(nf, i, c.groups, hc, cells):
            continue
        works = [r for r, g in (("min", (tuple(labels),)), ("max", tuple((lb,) for lb in labels)))
                 if r != rule and _reproduces(nf, i, g, hc, cells)]  # fmt: skip
        bad.append(f"{c.fast_name} ({rule}; reproduces it: {', '.join(works + ['far-field'])})")
    if bad:
        warnings.warn(
            "the composition is not the critical manifold for the fast variable(s) "
            + "; ".join(bad)
            + ": it follows another region's slow manifold at O(1) inside some regions; the rules named reproduce "
            "it, and so does variant 'auto' (the bridged composition) where the critical manifold couples no two "
            "classes of elements",
            CompositionWarning,
            stacklevel=user_stacklevel(),
        )


def _with_deep_check(nf: HingeSystem, order, choices: tuple[Composition, ...]) -> tuple[Composition, ...]:
    """The choices with ``consistent``/``wrong_regions`` from the deep test of :mod:`pwlreduce.reduction.deep`:
    deep inside every region the lattice of the order-N pieces must take that region's piece."""
    from dataclasses import replace

    from .deep import deep_mismatches

    pats = nf.patterns
    pieces = {p: _real(region_manifold(nf.region(p), order, 1.0)) for p in pats}
    index = {nf.label(p): k for k, p in enumerate(pats)}

    def value(X, T):
        from ..system.forcing import basis

        B = basis(T, 1.0, nf.forcing.n_harmonics)
        out = np.empty((len(X), nf.n_fast))
        for i, c in enumerate(choices):
            vals = np.array([X @ pieces[p].H[i] + B @ pieces[p].V[i] for p in pats])  # (P, k)
            out[:, i] = np.max([np.min(vals[[index[lb] for lb in g]], axis=0) for g in c.groups], axis=0)
        return out

    bad = deep_mismatches(nf, pieces, value)
    return tuple(
        replace(c, consistent=False, wrong_regions=tuple(nf.label(p) for p in bad[i])) if i in bad else c
        for i, c in enumerate(choices)
    )


def _prune(groups) -> list[tuple]:
    """The groups without repeats and without supersets of another group: max(min A, min B) =
    min A when A ⊆ B, so the lattice's value is the same with fewer comparisons."""
    sets = [frozenset(g) for g in groups]
    keep = []
    for k, g in enumerate(groups):
        dominated = any(sets[q] < sets[k] or (sets[q] == sets[k] and q < k) for q in range(len(groups)))
        if not dominated:
            keep.append(tuple(g))
    return keep


def _same_critical_piece(hc, i: int) -> bool:
    """Whether every region has the same critical piece for fast variable i."""
    rows = [np.r_[h.H[i], h.V[i]] for h in hc.values()]
    scale = max(1.0, max(float(np.max(np.abs(r))) for r in rows))
    return all(np.max(np.abs(r - rows[0])) <= _TOL * scale for r in rows)


def _check_critical_lattice(nf: HingeSystem, i: int, groups, hc, cells) -> None:
    """The lattice of the critical pieces equals h_c,σ,i at interior points of each cell."""
    rng = np.random.default_rng(0)
    s = nf.n_slow
    pieces = list(hc)
    where = {p: k for k, p in enumerate(pieces)}
    Hi = np.array([hc[p].H[i] for p in pieces]).reshape(len(pieces), s)
    Vi = np.array([hc[p].V[i, 0] for p in pieces])
    # the groups as rows of piece indices, padded with their first member (a min is not changed by it)
    width = max(len(g) for g in groups)
    G = np.array([[where[p] for p in g] + [where[g[0]]] * (width - len(g)) for g in groups])
    owners, points = [], []
    for sig, (A_ub, b_ub, inside) in cells.items():
        if inside is None:
            continue
        owners.append(where[sig])
        points.append(inside)
        for _ in range(6):  # random points of the cell around its centre, pushed outwards
            x = inside + rng.normal(size=s) * (1.0 + np.linalg.norm(inside))
            if np.all(A_ub @ x <= b_ub - 1e-6 * (1 + np.abs(b_ub))):
                owners.append(where[sig])
                points.append(x)
    # every piece at every point, a block of points at a time (4096 regions: 28672 points × 4096 pieces)
    step = max(1, 2_000_000 // max(len(pieces), G.size))
    for start in range(0, len(points), step):
        X = np.array(points[start : start + step]).reshape(-1, s)
        vals = X @ Hi.T + Vi
        got = vals[:, G].min(axis=2).max(axis=1)
        want = vals[np.arange(len(X)), owners[start : start + step]]
        bad = np.abs(got - want) > 1e-8 * np.maximum(np.maximum(1.0, np.abs(want)), np.max(np.abs(vals), axis=1))
        if np.any(bad):
            sig = pieces[owners[start + int(np.argmax(bad))]]
            raise CompositionError(
                f"no max–min composition of the critical pieces of fast variable {nf.fast_names[i]} equals the "
                f"critical manifold of region {nf.label(sig)} inside that region (the critical manifold is not the "
                "graph of a continuous function of the slow states there); usable choices for "
                f"{nf.fast_names[i]}: the rule 'min', 'max' or {nf.label(sig)!r} (that region's manifold)"
            )
