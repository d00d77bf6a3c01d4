"""The reduced models of one element in closed form: the paper's matching (Sects. 3–4).

A system with one piecewise-linear element has two regions, the element active (pattern 1, ``+``)
and inactive (pattern 0, ``-``), and each fast state two half-manifolds h⁺, h⁻.  The reduced
models are evaluated in the normal form of Eq. (24) (the element switches on one fast state ỹ_p,
or on slow states only) and lifted back to the user's coordinates:

* **critical** (Eqs. 11, 48): y = h_c±(x, t) substituted into the slow field at ε = 0, the
  region chosen by the switching condition on the critical manifold, s(x, h_c⁺(x, t)) ≥ 0
  (s = nᵀz + b, b the element's offset).  Continuous by Proposition 1.
* **discontinuous** (Eqs. 20, 53): the same switching condition with the order-N slow
  half-manifolds h_s± = h_c± + ε h_1± + …; the field jumps across it (a Filippov system).
* **matched** (Eqs. 32–33, 39–41, 57–58): each fast state i is given by a rule — ``min`` or
  ``max`` of h_s,i⁺ and h_s,i⁻, or one region's manifold everywhere (``plus``/``minus``, the
  region labels ``+``/``-``).  The switch between h⁺ and h⁻ happens where they are equal (a
  switching function h⁺ − h⁻); when the switching state ỹ_p is itself matched, the region (which
  B±, D± is active, Eq. 41) follows the sign of the element's switching value on the matched
  ỹ_p, c ỹ_p + b, which the signs of c h_s,p⁺ + b and c h_s,p⁻ + b decide.  Continuous.

These are closed forms: no linear programs (the lattice of several elements,
:mod:`pwlreduce.reduction.lattice`, reduces to them for one element; tests hold the two to 1e-11).
:class:`PairMatching` is the part of :class:`~pwlreduce.reduction.rom.ReducedModel` that builds
them; :func:`a_priori_rules` is the paper's far-field choice of min or max (Sects. 4.1, 5).
"""

from __future__ import annotations

import itertools
import re
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .._util import number_dtype, real_or_complex
from ..runtime.form import OmegaForm, PWAModel, RegionSelector, RuntimeStructure
from ..system.forcing import OmegaPolynomial
from .manifolds import AffineManifold, manifold_family, region_manifold
from .tables import SubsystemTable

__all__ = ["PairMatching", "RuleChoice", "a_priori_rules", "PLUS", "MINUS", "SIDE_PATTERN"]

#: the element's patterns: active (region +) and inactive (region −)
PLUS, MINUS = 1, 0
#: the paper's side names (Tables 1–2) and the region labels they alias
SIDE_PATTERN = {"plus": PLUS, "minus": MINUS, "+": PLUS, "-": MINUS}
_SIGN = {"plus": "+", "minus": "-"}


class PairMatching:
    """The runtime forms of the one-element ROMs of a reduced model (see the module docstring).

    Parameters
    ----------
    model : ReducedModel
        Its ``normal_form`` (a HingeNormalForm of one element), ``kind`` ("critical",
        "discontinuous" or "matched"), ``order``, ``rules`` (matched: per fast state "min", "max",
        "plus" or "minus"), ``continuous``, ``state_names`` and ``output_names`` are read.
    """

    def __init__(self, model):
        self.model = model
        nfo = model.normal_form
        nf = nfo.system
        assert nf.n_elements == 1
        self.nf = nf
        self.element = nf.elements[0]
        self.pivot = nfo.pivots[0]  # the fast state the element switches on (None: slow states)
        self.scale = nfo.scales[0]  # its switching value is c ỹ_p + b
        self._omega_parts: tuple | None = None
        self._forms: dict = {}
        self._coincide: tuple | None = None
        self._block_values: dict = {}

    # -- what does not depend on Ω -------------------------------------------------------------
    def _families(self) -> tuple:
        """(the manifold families of h⁺ and h⁻, that of h_c⁺ for the critical switching condition
        or None, the slow forcing rows of each region as OmegaPolynomials (R⁺, R⁻)): once per model."""
        got = self._omega_parts
        if got is None:
            nf, m = self.nf, self.model
            order = 0 if m.kind == "critical" else m.order
            fam = {p: manifold_family(nf.region(p), order) for p in (PLUS, MINUS)}
            hc = manifold_family(nf.region(PLUS), 0) if m.kind in ("critical", "discontinuous") else None
            # the critical ROM evaluates the slow field at ε = 0 (Eqs. 11, 48); the others keep f at ε (Eq. 39)
            eps_f = 0.0 if m.kind == "critical" else nf.eps
            s = nf.n_slow
            R1 = tuple(nf.region_forcing(p).omega_polynomial(eps=eps_f).map(lambda R: R[:s]) for p in (PLUS, MINUS))
            got = self._omega_parts = (fam[PLUS], fam[MINUS], hc, R1)
        return got

    def _n_inputs(self) -> tuple[int, int]:
        """(the first row of the slow forcing rows in Y, the number of rows of Y)."""
        f, s = self.nf.n_fast, self.nf.n_slow
        r1 = (3 if self._families()[2] is not None else 2) * f
        return r1, r1 + 2 * s + 1

    def inputs(self):
        """Y(Ω) of the runtime form (:class:`~pwlreduce.runtime.OmegaForm`): the rows [V⁺ (f),
        V⁻ (f), V_c⁺ (f, critical switching only), R⁺[:s] (s), R⁻[:s] (s), e₀ (the constant basis
        function, for the offset)], an OmegaPolynomial (series manifolds) or a function of Ω."""
        hp, hm, hc, R1 = self._families()
        fams = [hp, hm] + ([hc] if hc is not None else [])
        nb = self.nf.forcing.n_basis
        e0 = np.zeros((1, 1, nb))
        e0[0, 0, 0] = 1.0
        if all(fm.V_poly is not None for fm in fams):
            return OmegaPolynomial.combine(
                [fm.V_poly for fm in fams] + list(R1) + [OmegaPolynomial(((0.0, e0),))],
                lambda *rows: np.concatenate(rows),
            )
        return lambda omega: np.concatenate([fm.V(omega) for fm in fams] + [r(omega) for r in R1] + [e0[0]])

    def effective(self, omega: float) -> tuple[str, ...]:
        """Per fast state its rule, ``"plus"`` where h⁺ and h⁻ coincide at Ω (nothing to match;
        the one thing of the structure that could depend on Ω)."""
        rules = self.model.rules
        assert rules is not None  # a matched model
        chk = self._coincide
        if chk is None:  # (the fast states matched, max |H⁺_i − H⁻_i|, max |H⁺|, [V⁺; V⁻](Ω))
            hp, hm, _, _ = self._families()
            matched = np.array([i for i, rule in enumerate(rules) if rule in ("min", "max")], dtype=np.intp)
            V: OmegaPolynomial | Callable[[float], np.ndarray]
            if matched.size and hp.V_poly is not None and hm.V_poly is not None:
                V = OmegaPolynomial.combine([hp.V_poly, hm.V_poly], lambda a, b: np.concatenate([a, b]))
            else:
                V = lambda omega: np.concatenate([hp.V(omega), hm.V(omega)])  # noqa: E731
            dH = np.max(np.abs(hp.H[matched] - hm.H[matched]), axis=1, initial=0.0)
            # a bound of max |V⁺(Ω)| (the scale below) by its coefficients, per delay and power of Ω
            # (a delay rotates each cos/sin pair: √2 at most)
            f = self.nf.n_fast
            bound = None
            if isinstance(V, OmegaPolynomial):
                bound = (
                    [
                        (1.0 if tau == 0.0 else np.sqrt(2.0)) * float(c)
                        for tau, C in V.parts
                        for c in np.max(np.abs(C[:, :f]), axis=tuple(range(1, C.ndim)))
                    ],
                    [j for _, C in V.parts for j in range(C.shape[0])],
                )
            chk = self._coincide = (matched, dH, float(np.max(np.abs(hp.H))), V, bound)
        matched, dH, Hmax, V, bound = chk
        if not matched.size:
            return rules
        if bound is not None and dH.size:
            w = abs(float(omega))
            v_max = sum(c * w**j for c, j in zip(*bound))
            if float(dH.min()) > 1e-13 * max(Hmax, v_max, 1.0):  # (the halves differ at every Ω: no V needed)
                return rules
        f = self.nf.n_fast
        Vpm = V(omega)
        scale = max(Hmax, float(np.max(np.abs(Vpm[:f]))), 1.0)
        dV = np.max(np.abs(Vpm[matched] - Vpm[f + matched]), axis=1)
        same = np.maximum(dH, dV) <= 1e-13 * scale
        if not same.any():
            return rules
        # identical halves: nothing to match
        return tuple("plus" if i in set(matched[same].tolist()) else rule for i, rule in enumerate(rules))

    # -- the structure -------------------------------------------------------------------------
    def structure(self, effective: tuple[str, ...] | None):
        """Switching functions and, per sign pattern, (region side, chosen side per fast state).

        Returns (surfaces, decide, label): each surface is (S_z row, its S_phi as a row over the
        inputs Y of :meth:`inputs`, name, the element's name or None for a surface internal to the
        ROM); ``effective`` is :meth:`effective` (None for the critical and discontinuous ROMs).
        """
        nf, model = self.nf, self.model
        s, f = nf.n_slow, nf.n_fast
        hp, hm, hc, _ = self._families()
        Hp, Hm = hp.H, hm.H
        _, n_in = self._n_inputs()
        one = n_in - 1  # the row of e₀
        b = real_or_complex(self.element.offset)
        name = self.element.name
        surfaces: list[tuple[np.ndarray, np.ndarray, str, str | None]] = []
        dt = number_dtype(Hp, Hm, b, self.scale, self.element.normal0, *([] if hc is None else [hc.H]))

        def add(sz, rows: dict, label, element=name):
            g = np.zeros(n_in, dtype=dt)
            for k, c in rows.items():
                g[k] += c
            surfaces.append((np.asarray(sz, dt), g, label, element))
            return len(surfaces) - 1

        label = "h_c" if (model.kind == "critical" or model.order == 0) else "h_s"
        fnames = nf.fast_names
        c = self.scale
        if model.kind in ("critical", "discontinuous"):
            assert hc is not None
            # switching condition on the critical manifold: nᵀ(x, h_c⁺(x, t)) + b ≥ 0 (Eq. 10), at ε = 0
            nx = np.zeros(s) if self.pivot is not None else self.element.normal0[:s]
            ny = np.zeros(f)
            if self.pivot is not None:
                ny[self.pivot] = c
            j = add(nx + ny @ hc.H, {**{2 * f + i: ny[i] for i in range(f)}, one: b}, "h(x, h_c(x, t))")

            def decide_critical(bits):
                side = "plus" if bits[j] else "minus"
                return side, (side,) * f

            return surfaces, decide_critical, label

        assert effective is not None  # a matched model
        d_index = {}
        for i, rule in enumerate(effective):
            if rule in ("min", "max"):
                d_index[i] = add(
                    Hp[i] - Hm[i], {i: 1.0, f + i: -1.0}, f"{label}_{fnames[i]}+ - {label}_{fnames[i]}-", None
                )
        p = self.pivot
        if p is not None:  # the element's switching value on each piece of ỹ_p: c h_p± + b
            a = (
                add(c * Hp[p], {p: c, one: b}, f"{label}_{fnames[p]}+")
                if effective[p] in ("min", "max", "plus")
                else None
            )
            bm = (
                add(c * Hm[p], {f + p: c, one: b}, f"{label}_{fnames[p]}-")
                if effective[p] in ("min", "max", "minus")
                else None
            )
        else:
            r = add(self.element.normal0[:s], {one: b}, "h(x)")

        def choose(i, bits):
            rule = effective[i]
            if rule in ("plus", "minus"):
                return rule
            d_nonneg = bits[d_index[i]]  # h⁺ ≥ h⁻
            if rule == "min":
                return "minus" if d_nonneg else "plus"
            return "plus" if d_nonneg else "minus"

        def decide(bits):
            chosen = tuple(choose(i, bits) for i in range(f))
            if p is not None:
                # sign of the element's switching value on the matched state (Eq. 41)
                side = "plus" if bits[a if chosen[p] == "plus" else bm] else "minus"
            else:
                side = "plus" if bits[r] else "minus"
            return side, chosen

        return surfaces, decide, label

    def form(self, effective: tuple[str, ...] | None) -> OmegaForm:
        """The runtime forms of one structure (built once per ``effective``): regions, surfaces and
        lift from the H of the manifolds, and the map G from the inputs Y(Ω) to S_phi,
        N = R[:s] + B V_c and K = T⁻¹ [0; V_c]."""
        got = self._forms.get(effective)
        if got is not None:
            return got
        nf, model = self.nf, self.model
        s, f = nf.n_slow, nf.n_fast
        hp, hm, hc, _ = self._families()
        H = {"plus": hp.H, "minus": hm.H}
        row0 = {"plus": 0, "minus": f}  # the first row of each side's V in Y
        r1, n_in = self._n_inputs()
        rrow = {"plus": r1, "minus": r1 + s}  # the first row of each region's slow forcing in Y
        surfaces, decide, _ = self.structure(effective)
        m = len(surfaces)
        eps_f = 0.0 if model.kind == "critical" else nf.eps
        keys, table = [], np.zeros(2**m, dtype=np.intp)
        for pattern in range(2**m):
            bits = [(pattern >> j) & 1 for j in range(m)]
            key = decide(bits)
            if key not in keys:
                keys.append(key)
            table[pattern] = keys.index(key)
        T_inv = model.normal_form.T_inv
        n_out = T_inv.shape[0]
        R = len(keys)
        Ms, Ls, labels = [], [], []
        dt = number_dtype(T_inv, eps_f, *[nf.region_K(p).coef for p in (PLUS, MINUS)])
        GN, GK = np.zeros((R, s, n_in), dtype=dt), np.zeros((R, n_out, n_in), dtype=dt)
        for r, (side, chosen) in enumerate(keys):
            Hc = np.array([H[c][i] for i, c in enumerate(chosen)])
            Kf = self._block_values.get((side, eps_f))
            if Kf is None:  # Ω-independent: once per model and side
                Kf = self._block_values[(side, eps_f)] = nf.region_K(SIDE_PATTERN[side])(eps_f)
            A, B = Kf[:s, :s], Kf[:s, s:]
            Ms.append(A + B @ Hc)
            Ls.append(T_inv @ np.vstack([np.eye(s), Hc]))
            GN[r, :, rrow[side] : rrow[side] + s] = np.eye(s)  # N_r = R_side[:s] + B V_c
            for i, c in enumerate(chosen):
                GN[r, :, row0[c] + i] += B[:, i]
                GK[r, :, row0[c] + i] += T_inv[:, s + i]  # K_r = T⁻¹ [0; V_c]
            labels.append(
                f"region {_SIGN[side]}; " + ", ".join(f"{nm}:{_SIGN[c]}" for nm, c in zip(nf.fast_names, chosen))
            )
        jumps = np.array([not model.continuous] * m) if model.kind == "discontinuous" else np.zeros(m, bool)
        selector = RegionSelector.dense(table)
        structure = RuntimeStructure(
            n_harmonics=nf.forcing.n_harmonics,
            M=np.stack(Ms),
            S_z=np.array([sf[0] for sf in surfaces]).reshape(m, s),
            region_of_signs=selector,
            L=np.stack(Ls),
            jumps=jumps,
            state_names=model.state_names,
            output_names=model.output_names,
            surface_names=tuple(sf[2] for sf in surfaces),
            region_labels=tuple(labels),
            surface_elements=tuple(sf[3] for sf in surfaces),
            # the internal surfaces (pairs of pieces, an element on the piece not chosen) need not
            # be tracked where they cannot change the region
            watched=selector.relevance(R, m),
        )
        Gs = np.array([sf[1] for sf in surfaces]).reshape(m, n_in)
        Gr = np.concatenate([GN.reshape(R * s, n_in), GK.reshape(R * n_out, n_in)])
        got = self._forms[effective] = OmegaForm(structure, Gs, Gr, self.inputs())
        return got

    def runtime(self, omega: float) -> PWAModel:
        """The runtime form at Ω: one structure for every Ω (:class:`~pwlreduce.runtime.OmegaForm`)."""
        return self.form(self.effective(omega) if self.model.kind == "matched" else None)(omega)

    def manifolds(self, omega: float) -> dict[str, AffineManifold]:
        """The half-manifolds used, in normal-form coordinates, by region label: {"+": h⁺, "-": h⁻}."""
        order = 0 if self.model.kind == "critical" else self.model.order
        return {self.nf.label(p): region_manifold(self.nf.region(p), order, omega) for p in (PLUS, MINUS)}

    def subsystem_table(self, omega: float = 1.0) -> SubsystemTable:
        """The linear subsystems (Tables 1 and 2 of the paper) as data; ``str()`` prints them."""
        nf, model = self.nf, self.model
        f = nf.n_fast
        label = "h_c" if (model.kind == "critical" or model.order == 0) else "h_s"
        # "h_s1+" for the default names y1, y2, …; "h_s,q+" for a fast state named q
        fn = [nm[1:] if re.fullmatch(r"y\d+", nm) else f",{nm}" for nm in nf.fast_names]
        rows = []
        if model.kind in ("critical", "discontinuous"):
            for side in ("plus", "minus"):
                cond = [f"h(x, h_c(x, t)) {'>=' if side == 'plus' else '<'} 0"]
                rows.append(
                    {
                        "conditions": cond,
                        "fast": {nm: f"{label}{fn[i]}{_SIGN[side]}" for i, nm in enumerate(nf.fast_names)},
                        "region": _SIGN[side],
                    }
                )
            return SubsystemTable(nf.fast_names, tuple(rows))
        surfaces, _, _ = self.structure(self.effective(omega))
        rules = model.rules
        assert rules is not None  # a matched model
        matched = [i for i in range(f) if any(sf[2].startswith(f"{label}_{nf.fast_names[i]}+ -") for sf in surfaces)]
        options = [
            ("plus", "minus") if i in matched else (rules[i] if rules[i] in ("plus", "minus") else "plus",)
            for i in range(f)
        ]
        for chosen in itertools.product(*options):
            for side in ("plus", "minus"):
                cond = []
                for i in matched:
                    other = "minus" if chosen[i] == "plus" else "plus"
                    # the chosen half is the smaller one for min, the larger one for max
                    lo, hi = (chosen[i], other) if rules[i] == "min" else (other, chosen[i])
                    cond.append(f"{label}{fn[i]}{_SIGN[lo]} < {label}{fn[i]}{_SIGN[hi]}")
                if self.pivot is not None:
                    p = self.pivot
                    cond.append(f"{label}{fn[p]}{_SIGN[chosen[p]]} {'>=' if side == 'plus' else '<'} 0")
                else:
                    cond.append(f"h(x) {'>=' if side == 'plus' else '<'} 0")
                rows.append(
                    {
                        "conditions": cond,
                        "fast": {nm: f"{label}{fn[i]}{_SIGN[chosen[i]]}" for i, nm in enumerate(nf.fast_names)},
                        "region": _SIGN[side],
                    }
                )
        return SubsystemTable(nf.fast_names, tuple(rows))


@dataclass(frozen=True)
class RuleChoice:
    """The a priori choice of min or max for one fast state (the far-field argument of Sects. 4.1, 5).

    Attributes
    ----------
    fast_name : str
    rule : str
        ``"min"``, ``"max"``, or ``"plus"`` when the two halves coincide (nothing to match).
    slope : float
        ∇(h_s,i⁺ − h_s,i⁻) · g, with g the gradient (in the slow states) of the switching function
        on the critical manifold.  Negative: h⁺ < h⁻ deep in region +, so ``min`` returns the
        manifold of the region the far field lies in; positive: ``max`` does.
    consistent : bool
        Whether the rule also returns h⁻ deep in region − (it does whenever slope ≠ 0, since the
        difference is affine); False for a zero slope, where the far field does not decide.
    """

    fast_name: str
    rule: str
    slope: float
    consistent: bool


def a_priori_rules(system, order=1, omega: float = 1.0) -> tuple[RuleChoice, ...]:
    """Choose min or max per fast state before simulating (``variant="far-field"``), one element.

    The paper's far-field argument (Sect. 4.1, Eqs. 35–38; Sect. 5, Eqs. 54–56), automated: deep
    inside region + trajectories are attracted to the + half-manifold, so the matched expression
    should equal h_s,i⁺ there, and h_s,i⁻ deep inside region −.  We go "deep inside" along the
    gradient g of the switching function restricted to the critical manifold, s_c(x) =
    n_xᵀx + n_yᵀ h_c⁺(x, t) (a direction in the slow states, independent of t and Ω).  The
    difference d_i = h_s,i⁺ − h_s,i⁻ is affine, so along g its sign is eventually that of
    ∇d_i · g: negative means h⁺ is the smaller one deep in region + (and the larger one deep in
    region −), so ``min`` follows the far field; positive means ``max`` does.

    Parameters
    ----------
    system : CPWLSystem or HingeSystem
        One element (a CPWLSystem is taken in its hinge form, :meth:`CPWLSystem.to_hinge`).
    order : int or "exact"
    omega : float

    Returns
    -------
    tuple of RuleChoice, one per fast state (normal-form order = the user's order)
    """
    from ..system.hinge import as_hinge

    hs = as_hinge(system, "system")
    nfo = hs.normal_form()
    nf = nfo.system
    s = nf.n_slow
    hc = region_manifold(nf.region(PLUS), 0, omega)
    c, p = nfo.scales[0], nfo.pivots[0]
    if p is None:
        g = nf.elements[0].normal0[:s].copy()
    else:
        g = c * hc.H[p]
    hp, hm = (region_manifold(nf.region(q), order, omega) for q in (PLUS, MINUS))
    out = []
    scale = max(float(np.max(np.abs(hp.H))), 1.0) * max(float(np.linalg.norm(g)), 1e-300)
    for i, name in enumerate(nf.fast_names):
        dH, dV = hp.H[i] - hm.H[i], hp.V[i] - hm.V[i]
        slope = float(np.real(dH @ g))  # (a decision: the real part, as at a complex step's real point)
        if not np.any(np.abs(dH) > 1e-13 * scale) and not np.any(np.abs(dV) > 1e-13 * scale):
            out.append(RuleChoice(name, "plus", 0.0, True))
        elif abs(slope) <= 1e-13 * scale:
            out.append(RuleChoice(name, "min", slope, False))
        else:
            out.append(RuleChoice(name, "min" if slope < 0 else "max", slope, True))
    return tuple(out)
