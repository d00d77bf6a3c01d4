"""Reduced-order models of a slow–fast CPWL system, all in the runtime form of :mod:`.runtime`.

Three constructions, each evaluated in the normal form of Eq. (24) (switching on one fast state
ỹ_p or on slow states only) and lifted back to the user's coordinates:

* **critical** (Eqs. 11, 48): y = h_c±(x, t) substituted into the slow field at ε = 0, region
  chosen by the switching condition on the critical manifold, h(x, h_c⁺(x, t)) ≥ 0.  Continuous
  by Proposition 1.
* **discontinuous** (Eqs. 20, 53): the same switching condition with the order-N slow
  half-manifolds h_s± = h_c± + ε h_1± + …; the field jumps across it (a Filippov system).
* **matched** (Eqs. 32–33, 39–41, 57–58): each fast state i is given by a rule — ``min`` or
  ``max`` of h_s,i⁺ and h_s,i⁻, or one side's manifold everywhere (``plus``/``minus``).  The
  switch between h⁺ and h⁻ happens where they are equal (a switching function h⁺ − h⁻); when the
  switching state ỹ_p is itself matched, the region (which B±, D± is active, Eq. 41) follows
  the sign of its matched value, which the signs of h_s,p⁺ and h_s,p⁻ decide.  Continuous.
"""

from __future__ import annotations

import itertools
import re
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from ._util import VARIANTS
from .errors import NonFiniteError, ParameterError, UnforcedCriticalWarning
from .forcing import OmegaPolynomial
from .hinge import HingeSystem
from .hinge_reduce import HingeFullModel, HingeReducedModel, reduce_hinge
from .hinge_tables import SubsystemTable
from .manifolds import AffineManifold, manifold_family, parse_order, slow_manifold
from .runtime import (
    FullModelBase,
    OmegaForm,
    PWAModel,
    ReducedModelBase,
    RegionSelector,
    RuntimeCache,
    RuntimeStructure,
    check_omega,
)
from .system import CPWLSystem, NormalForm

__all__ = [
    "FullModel",
    "ReducedModel",
    "SubsystemTable",
    "full_model",
    "reduce",
    "build_model",
    "VARIANTS",
    "RULES",
    "RuleChoice",
    "a_priori_rules",
    "critical_forcing",
]

#: per-fast-state matching rules
RULES = ("min", "max", "plus", "minus")
#: the name of a one-element system's element in ``PWAModel.surface_elements`` (its switching
#: function h of Eq. 5; ``HingeSystem.from_cpwl`` names its element so too)
ELEMENT_NAME = "h"
# VARIANTS, the model variants accepted by build_model and the command line, is pwlreduce._util's

_SIGN = {"plus": "+", "minus": "-"}
_SIDE_INDEX = {"plus": 0, "minus": 1}


class FullModel(FullModelBase):
    """The full CPWL system in the runtime form: two regions split by nᵀz = 0.

    Parameters
    ----------
    system : CPWLSystem
    """

    system: CPWLSystem

    def __init__(self, system: CPWLSystem):
        super().__init__(system)
        self._template: PWAModel | None = None
        self._scale: np.ndarray | None = None  # E⁻¹ as a column, set with the template
        self._npoly: np.ndarray | None = None  # N(Ω)'s coefficients of Ω^j without delays, with the template

    def runtime(self, omega: float) -> PWAModel:
        """The model at forcing frequency Ω."""
        omega = check_omega(omega)
        got = self._runtime.get(omega)
        if got is not None:
            return got
        sys = self.system
        if self._template is None:
            scale = np.ones(sys.n_states)
            scale[sys.n_slow :] = 1.0 / sys.eps
            self._scale = scale[:, None]
            if not sys.forcing.delayed:
                # without delays N(Ω) = Σ_j Ω^j N_j: the N_j (ε summed, scaled) kept
                c = sys.forcing.coef
                self._npoly = np.einsum("i,ijab->jab", float(sys.eps) ** np.arange(c.shape[0]), c) * self._scale
        # the forcing, the same in both regions, is all that depends on Ω (Eq. 27, scaled by E⁻¹)
        if self._npoly is not None:
            P = self._npoly
            N = P[0].copy()
            p = 1.0
            for j in range(1, P.shape[0]):
                p *= omega
                N += p * P[j]
        else:
            N = sys.forcing.matrix(sys.eps, omega) * self._scale
        N2 = np.empty((2,) + N.shape)
        N2[0] = N2[1] = N
        if self._template is None:  # built and validated once; then only Ω and N change
            M = np.stack([sys.first_order_matrices(side, 1.0)[0] for side in ("plus", "minus")])
            n, nb = sys.n_states, sys.forcing.n_basis
            rt = self._template = PWAModel(
                omega=omega,
                n_harmonics=sys.forcing.n_harmonics,
                M=M,
                N=N2,
                S_z=sys.normal[None, :],
                S_phi=np.zeros((1, nb)),
                region_of_signs=np.array([1, 0]),
                L=np.stack([np.eye(n)] * 2),
                K=np.zeros((2, n, nb)),
                jumps=np.array([False]),
                state_names=sys.state_names,
                output_names=sys.state_names,
                surface_names=("h",),
                region_labels=("+", "-"),
                surface_elements=(ELEMENT_NAME,),
            )
        else:
            if np.count_nonzero(np.isfinite(N2)) != N2.size:
                raise NonFiniteError(f"FullModel: the forcing at Ω = {omega:g} is not finite")
            N2.setflags(write=False)
            tpl = self._template
            # the template's structure, S_phi and K (read-only: shared by every Ω)
            rt = tpl.structure.at(omega, N2, tpl.S_phi, tpl.K)
        self._runtime[omega] = rt
        return rt

    def __repr__(self) -> str:
        return f"FullModel({self.system.name}, eps={self.system.eps:g})"


def full_model(system: CPWLSystem | HingeSystem) -> FullModel | HingeFullModel:
    """The full model of a system in the runtime form."""
    if isinstance(system, HingeSystem):
        return HingeFullModel(system)
    return FullModel(system)


class ReducedModel(ReducedModelBase):
    """A reduced-order model: slow states only, fast states reconstructed by ``lift``.

    Build with :func:`reduce`.

    Attributes
    ----------
    system : CPWLSystem
        The full system (user coordinates).
    normal_form : NormalForm
    kind : {"critical", "discontinuous", "matched"}
    rules : tuple of str or None
        Per fast state (normal-form order) for matched models.
    order : int or "exact"
    """

    system: CPWLSystem

    def __init__(self, system: CPWLSystem, kind: str, order, rules=None, variant: str | None = None):
        self.system = system
        self.normal_form: NormalForm = system.normal_form()
        self.kind = kind
        self.order = parse_order(order)
        self.rules = None if rules is None else tuple(rules)
        self.variant = variant or kind
        self._runtime = RuntimeCache()
        self._block_values: dict = {}
        self._omega_parts: tuple | None = None  # _families: the Ω-independent derivations
        self._forms: dict = {}  # per structure (see _effective): its OmegaForm
        self._coincide: tuple | None = None  # what _effective reads

    # -- names ---------------------------------------------------------------------------------
    def __repr__(self) -> str:
        extra = f", rules={self.rules}" if self.rules else ""
        return f"ReducedModel({self.system.name}, kind={self.kind!r}, order={self.order!r}{extra}, eps={self.system.eps:g})"

    # -- manifolds -----------------------------------------------------------------------------
    def manifolds(self, omega: float) -> dict[str, AffineManifold]:
        """The half-manifolds used, in normal-form coordinates: {"plus": h⁺, "minus": h⁻}."""
        order = 0 if self.kind == "critical" else self.order
        nf = self.normal_form.system
        return {side: slow_manifold(nf, side, order, omega) for side in ("plus", "minus")}

    # -- structure -----------------------------------------------------------------------------
    def _families(self) -> tuple:
        """(the manifold families of h⁺ and h⁻, that of h_c⁺ for the critical switching condition
        or None, the slow forcing rows of R(Ω) as an OmegaPolynomial): Ω-independent, once per model."""
        got = self._omega_parts
        if got is None:
            sysn = self.normal_form.system
            order = 0 if self.kind == "critical" else self.order
            fam = {side: manifold_family(sysn.region(side), order) for side in ("plus", "minus")}
            hc = manifold_family(sysn.region("plus"), 0) if self.kind in ("critical", "discontinuous") else None
            # the critical ROM evaluates the slow field at ε = 0 (Eqs. 11, 48); the others keep f at ε (Eq. 39)
            eps_f = 0.0 if self.kind == "critical" else sysn.eps
            s = sysn.n_slow
            R1 = sysn.forcing.omega_polynomial(eps=eps_f).map(lambda R: R[:s])
            got = self._omega_parts = (fam["plus"], fam["minus"], hc, R1)
        return got

    def _inputs(self):
        """Y(Ω) of the runtime form (:class:`~pwlreduce.runtime.OmegaForm`): the rows
        [V⁺ (f), V⁻ (f), V_c⁺ (f, critical switching only), R[:s] (s)], as an OmegaPolynomial
        (series manifolds) or a function of Ω (the exact ones)."""
        hp, hm, hc, R1 = self._families()
        fams = [hp, hm] + ([hc] if hc is not None else [])
        if all(fm.V_poly is not None for fm in fams):
            return OmegaPolynomial.combine([fm.V_poly for fm in fams] + [R1], lambda *rows: np.concatenate(rows))
        return lambda omega: np.concatenate([fm.V(omega) for fm in fams] + [R1(omega)])

    def _effective(self, omega: float) -> tuple[str, ...]:
        """Per fast state its rule, ``"plus"`` where h⁺ and h⁻ coincide at Ω (nothing to match;
        the one thing of the structure that could depend on Ω)."""
        rules = self.rules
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
            chk = self._coincide = (matched, dH, float(np.max(np.abs(hp.H))), V)
        matched, dH, Hmax, V = chk
        if not matched.size:
            return rules
        f = self.normal_form.system.n_fast
        Vpm = V(omega)
        scale = max(Hmax, float(np.max(np.abs(Vpm[:f]))), 1.0)
        dV = np.max(np.abs(Vpm[matched] - Vpm[f + matched]), axis=1)
        same = np.maximum(dH, dV) <= 1e-13 * scale
        if not same.any():
            return rules
        # identical halves: nothing to match
        return tuple("plus" if i in set(matched[same].tolist()) else rule for i, rule in enumerate(rules))

    def _structure(self, effective: tuple[str, ...] | None):
        """Switching functions and, per sign pattern, (region side, chosen side per fast state).

        Returns (surfaces, decide, label): each surface is (S_z row, its S_phi as a row over the
        inputs Y of :meth:`_inputs`, name); ``effective`` is :meth:`_effective` (None for the
        critical and discontinuous ROMs).
        """
        nf = self.normal_form
        sysn = nf.system
        s, f = sysn.n_slow, sysn.n_fast
        hp, hm, hc, _ = self._families()
        Hp, Hm = hp.H, hm.H
        n_in = (3 if hc is not None else 2) * f + s
        # (S_z row, S_phi row over the inputs, name, the system element whose switching it is or None: internal)
        surfaces: list[tuple[np.ndarray, np.ndarray, str, str | None]] = []

        def add(sz, rows: dict, name, element=ELEMENT_NAME):
            g = np.zeros(n_in)
            for k, c in rows.items():
                g[k] = c
            surfaces.append((np.asarray(sz, float), g, name, element))
            return len(surfaces) - 1

        label = "h_c" if (self.kind == "critical" or self.order == 0) else "h_s"
        fnames = sysn.fast_names
        if self.kind in ("critical", "discontinuous"):
            assert hc is not None
            # switching condition on the critical manifold: nᵀ(x, h_c⁺(x, t)) ≥ 0 (Eq. 10)
            nx, ny = sysn.normal[:s], sysn.normal[s:]
            j = add(nx + ny @ hc.H, {2 * f + i: ny[i] for i in range(f)}, "h(x, h_c(x, t))")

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
        if nf.fast_switching:
            p = nf.pivot
            assert p is not None  # fast_switching: a pivot
            a = add(Hp[p], {p: 1.0}, f"{label}_{fnames[p]}+") if effective[p] in ("min", "max", "plus") else None
            b = add(Hm[p], {f + p: 1.0}, f"{label}_{fnames[p]}-") if effective[p] in ("min", "max", "minus") else None
        else:
            r = add(sysn.normal[:s], {}, "h(x)")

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
            if nf.fast_switching:
                # sign of the matched switching state (Eq. 41)
                side = "plus" if bits[a if chosen[p] == "plus" else b] else "minus"
            else:
                side = "plus" if bits[r] else "minus"
            return side, chosen

        return surfaces, decide, label

    def _form(self, effective: tuple[str, ...] | None) -> OmegaForm:
        """The runtime forms of one structure (built once per ``effective``, see :meth:`_effective`):
        regions, surfaces and lift from the H of the manifolds, and the map G from the inputs Y(Ω)
        to S_phi, N = R[:s] + B V_c and K = T⁻¹ [0; V_c]."""
        got = self._forms.get(effective)
        if got is not None:
            return got
        nf = self.normal_form
        sysn = nf.system
        s, f = sysn.n_slow, sysn.n_fast
        hp, hm, hc, _ = self._families()
        H = {"plus": hp.H, "minus": hm.H}
        row0 = {"plus": 0, "minus": f}  # the first row of each side's V in Y
        r1 = (3 if hc is not None else 2) * f  # the first row of R[:s]
        n_in = r1 + s
        surfaces, decide, _ = self._structure(effective)
        m = len(surfaces)
        eps_f = 0.0 if self.kind == "critical" else sysn.eps
        keys, table = [], np.zeros(2**m, dtype=np.intp)
        for pattern in range(2**m):
            bits = [(pattern >> j) & 1 for j in range(m)]
            key = decide(bits)
            if key not in keys:
                keys.append(key)
            table[pattern] = keys.index(key)
        T_inv = nf.T_inv
        n_out = T_inv.shape[0]
        R = len(keys)
        Ms, Ls, labels = [], [], []
        GN, GK = np.zeros((R, s, n_in)), np.zeros((R, n_out, n_in))
        for r, (side, chosen) in enumerate(keys):
            Hc = np.array([H[c][i] for i, c in enumerate(chosen)])
            Kf = self._block_values.get((side, eps_f))
            if Kf is None:  # Ω-independent: once per model and side
                Kf = self._block_values[(side, eps_f)] = sysn.K(side)(eps_f)
            A, B = Kf[:s, :s], Kf[:s, s:]
            Ms.append(A + B @ Hc)
            Ls.append(T_inv @ np.vstack([np.eye(s), Hc]))
            GN[r, :, r1:] = np.eye(s)  # N_r = R[:s] + B V_c
            for i, c in enumerate(chosen):
                GN[r, :, row0[c] + i] += B[:, i]
                GK[r, :, row0[c] + i] += T_inv[:, s + i]  # K_r = T⁻¹ [0; V_c]
            labels.append(
                f"region {_SIGN[side]}; " + ", ".join(f"{nm}:{_SIGN[c]}" for nm, c in zip(sysn.fast_names, chosen))
            )
        jumps = np.array([not self.continuous] * m) if self.kind == "discontinuous" else np.zeros(m, bool)
        selector = RegionSelector.dense(table)
        structure = RuntimeStructure(
            n_harmonics=sysn.forcing.n_harmonics,
            M=np.stack(Ms),
            S_z=np.array([sf[0] for sf in surfaces]).reshape(m, s),
            region_of_signs=selector,
            L=np.stack(Ls),
            jumps=jumps,
            state_names=self.state_names,
            output_names=self.output_names,
            surface_names=tuple(sf[2] for sf in surfaces),
            region_labels=tuple(labels),
            surface_elements=tuple(sf[3] for sf in surfaces),
            # the internal surfaces (pairs of pieces, an element on the piece not chosen) need not
            # be tracked where they cannot change the region
            watched=selector.relevance(R, m),
        )
        Gs = np.array([sf[1] for sf in surfaces]).reshape(m, n_in)
        Gr = np.concatenate([GN.reshape(R * s, n_in), GK.reshape(R * n_out, n_in)])
        got = self._forms[effective] = OmegaForm(structure, Gs, Gr, self._inputs())
        return got

    def runtime(self, omega: float) -> PWAModel:
        """The reduced model at forcing frequency Ω in the runtime form.

        Its :class:`~pwlreduce.runtime.RuntimeStructure` (regions, surfaces, M, S_z, L) is built
        once and shared by every Ω; a new Ω evaluates only S_phi, N and K (linear in the V of the
        manifolds and the forcing, from their Ω-coefficients: :class:`~pwlreduce.runtime.OmegaForm`).
        """
        omega = check_omega(omega)
        got = self._runtime.get(omega)
        if got is not None:
            return got
        rt = self._form(self._effective(omega) if self.kind == "matched" else None)(omega)
        self._runtime[omega] = rt
        return rt

    def subsystem_table(self, omega: float = 1.0) -> SubsystemTable:
        """The linear subsystems (Tables 1 and 2 of the paper) as data; ``str()`` prints them."""
        sysn = self.normal_form.system
        f = sysn.n_fast
        nf = self.normal_form
        label = "h_c" if (self.kind == "critical" or self.order == 0) else "h_s"
        # "h_s1+" for the default names y1, y2, …; "h_s,q+" for a fast state named q
        fn = [nm[1:] if re.fullmatch(r"y\d+", nm) else f",{nm}" for nm in sysn.fast_names]
        rows = []
        if self.kind in ("critical", "discontinuous"):
            for side in ("plus", "minus"):
                cond = [f"h(x, h_c(x, t)) {'>=' if side == 'plus' else '<'} 0"]
                rows.append(
                    {
                        "conditions": cond,
                        "fast": {nm: f"{label}{fn[i]}{_SIGN[side]}" for i, nm in enumerate(sysn.fast_names)},
                        "region": _SIGN[side],
                    }
                )
            return SubsystemTable(sysn.fast_names, tuple(rows))
        surfaces, decide, _ = self._structure(self._effective(omega))
        assert self.rules is not None  # a matched model
        matched = [i for i in range(f) if any(sf[2].startswith(f"{label}_{sysn.fast_names[i]}+ -") for sf in surfaces)]
        options = [
            ("plus", "minus") if i in matched else (self.rules[i] if self.rules[i] in ("plus", "minus") else "plus",)
            for i in range(f)
        ]
        for chosen in itertools.product(*options):
            for side in ("plus", "minus"):
                cond = []
                for i in matched:
                    other = "minus" if chosen[i] == "plus" else "plus"
                    want_small = self.rules[i] == "min"
                    # the chosen half is the smaller one for min, the larger one for max
                    lo, hi = (chosen[i], other) if want_small else (other, chosen[i])
                    cond.append(f"{label}{fn[i]}{_SIGN[lo]} < {label}{fn[i]}{_SIGN[hi]}")
                if nf.fast_switching:
                    p = nf.pivot
                    assert p is not None  # fast_switching: a pivot
                    cond.append(f"{label}{fn[p]}{_SIGN[chosen[p]]} {'>=' if side == 'plus' else '<'} 0")
                else:
                    cond.append(f"h(x) {'>=' if side == 'plus' else '<'} 0")
                rows.append(
                    {
                        "conditions": cond,
                        "fast": {nm: f"{label}{fn[i]}{_SIGN[chosen[i]]}" for i, nm in enumerate(sysn.fast_names)},
                        "region": _SIGN[side],
                    }
                )
        return SubsystemTable(sysn.fast_names, tuple(rows))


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


def a_priori_rules(system: CPWLSystem, order=1, omega: float = 1.0) -> tuple[RuleChoice, ...]:
    """Choose min or max per fast state before simulating (``variant="far-field"``).

    The paper's far-field argument (Sect. 4.1, Eqs. 35–38; Sect. 5, Eqs. 54–56), automated: deep
    inside region + trajectories are attracted to the + half-manifold, so the matched expression
    should equal h_s,i⁺ there, and h_s,i⁻ deep inside region −.  We go "deep inside" along the
    gradient g of the switching function restricted to the critical manifold, s_c(x) =
    n_xᵀx + n_yᵀ h_c⁺(x, t) (a direction in the slow states, independent of t and Ω).  The
    difference d_i = h_s,i⁺ − h_s,i⁻ is affine, so along g its sign is eventually that of
    ∇d_i · g: negative means h⁺ is the smaller one deep in region + (and the larger one deep in
    region −), so ``min`` follows the far field; positive means ``max`` does.

    Returns
    -------
    tuple of RuleChoice, one per fast state (normal-form order = the user's order)
    """
    nf = system.normal_form().system
    s = nf.n_slow
    hc = slow_manifold(nf, "plus", 0, omega)
    g = nf.normal[:s] + nf.normal[s:] @ hc.H
    hp, hm = (slow_manifold(nf, side, order, omega) for side in ("plus", "minus"))
    out = []
    scale = max(float(np.max(np.abs(hp.H))), 1.0) * max(float(np.linalg.norm(g)), 1e-300)
    for i, name in enumerate(nf.fast_names):
        dH, dV = hp.H[i] - hm.H[i], hp.V[i] - hm.V[i]
        slope = float(dH @ g)
        if not np.any(np.abs(dH) > 1e-13 * scale) and not np.any(np.abs(dV) > 1e-13 * scale):
            out.append(RuleChoice(name, "plus", 0.0, True))
        elif abs(slope) <= 1e-13 * scale:
            out.append(RuleChoice(name, "min", slope, False))
        else:
            out.append(RuleChoice(name, "min" if slope < 0 else "max", slope, True))
    return tuple(out)


def critical_forcing(system: CPWLSystem | HingeSystem) -> tuple[float, float]:
    """How much of the harmonic forcing the critical ROM (ε = 0) keeps: (kept, forcing).

    At ε = 0 the fast rows give y = h_c,σ(x, t) = −D_σ⁻¹ (C_σ x + r_y(t)) in each region σ (Eq. 61)
    and the slow field becomes ẋ = (A_σ − B_σ D_σ⁻¹ C_σ) x + r_x(t) − B_σ D_σ⁻¹ r_y(t) (Eq. 11); the
    element σ switches where n_xᵀx + n_yᵀ h_c,σ(x, t) + b = 0.  The forcing that reaches the critical
    ROM is therefore r_x − B_σ D_σ⁻¹ r_y in its field and −n_yᵀ D_σ⁻¹ r_y on its surfaces, at ε = 0.
    Only the harmonic columns count (cos kΩt, sin kΩt: a constant, such as the regions' constants
    Σ σ_j u_j b_j of the elements' offsets, shifts the equilibrium but forces nothing), for every
    power of Ω and every delayed part of the forcing.

    Returns
    -------
    kept : float
        The largest harmonic coefficient of that forcing, over the regions and elements.
    forcing : float
        The largest harmonic coefficient of the system's forcing at any order in ε (0: unforced).
        ``kept <= 1e-12 * forcing`` (with ``forcing > 0``) means the critical ROM is unforced although
        the system is not: the forcing enters at order ε only (the vehicles, whose road input is
        ε r(t), and the paper's quarter car of Sect. 2).
    """
    s = system.n_slow
    if isinstance(system, HingeSystem):
        regions = [system.region_K(p).term(0) for p in system.patterns]
        normals = [e.normal0 for e in system.elements]
    else:
        regions = [system.K(side).term(0) for side in ("plus", "minus")]
        normals = [system.normal]
    parts = [c[..., 1:] for _, c in system.forcing.parts()]  # (n_eps, n_omega, n, 2K): the harmonic columns
    forcing = max((float(np.max(np.abs(c), initial=0.0)) for c in parts), default=0.0)
    kept = 0.0
    for K0 in regions:
        B, D = K0[:s, s:], K0[s:, s:]
        BD = np.linalg.solve(D.T, B.T).T  # B D⁻¹
        for c in parts:
            r = c[0]  # ε⁰: (n_omega, n, 2K)
            field = r[:, :s] - np.einsum("ij,wjk->wik", BD, r[:, s:])
            kept = max(kept, float(np.max(np.abs(field), initial=0.0)))
            for nrm in normals:
                ny = np.linalg.solve(D.T, nrm[s:])  # D⁻ᵀ n_y
                kept = max(kept, float(np.max(np.abs(np.einsum("j,wjk->wk", ny, r[:, s:])), initial=0.0)))
    return kept, forcing


def _warn_if_unforced(system, stacklevel: int) -> None:
    try:
        kept, forcing = critical_forcing(system)
    except np.linalg.LinAlgError:  # (a singular fast block: the critical ROM's own construction says so)
        return
    if forcing > 0 and kept <= 1e-12 * forcing:
        warnings.warn(
            f"the critical ROM of {system.name} is unforced at ε = 0: the forcing reaches its slow dynamics (and "
            "its switching) only at order ε (as a road input ε r(t) does), so its slow states tend to an "
            "equilibrium whatever Ω (only the lifted fast states follow the forcing); a ROM of order ≥ 1 keeps it "
            "(variant 'auto', 'min', 'max' or 'discontinuous')",
            UnforcedCriticalWarning,
            stacklevel=stacklevel,
        )


def reduce(system: CPWLSystem | HingeSystem, variant="min", order=1) -> ReducedModel | HingeReducedModel:
    """Build a reduced-order model.

    Parameters
    ----------
    system : CPWLSystem or HingeSystem
        A HingeSystem (several piecewise-linear elements) gets a :class:`HingeReducedModel`
        (:func:`pwlreduce.hinge_reduce.reduce_hinge`, which also takes ``"auto"`` per fast
        variable and region labels).
    variant : str or sequence of str
        ``"critical"`` (Eq. 11), ``"discontinuous"`` (Eq. 20), ``"min"`` or ``"max"`` (the same rule
        for every fast state, Eqs. 32–33), ``"far-field"`` (per fast state by :func:`a_priori_rules`),
        ``"auto"`` (the bridged composition of :mod:`pwlreduce.hinge_bridge`, on
        :meth:`HingeSystem.from_cpwl`: each region's own slow manifold outside O(ε) bands),
        or one rule per fast state from ``("min", "max",
        "plus", "minus")`` — in normal-form order, which is the user's order of the fast states.
    order : int or "exact"
        Order in ε of the slow half-manifolds (ignored by ``"critical"``).

    Returns
    -------
    ReducedModel

    Warns
    -----
    UnforcedCriticalWarning
        For ``"critical"`` when the forcing reaches the slow dynamics only at order ε
        (:func:`critical_forcing`): the critical ROM then has no response to it.
    """
    if isinstance(variant, str) and variant == "critical":
        _warn_if_unforced(system, stacklevel=3)
    if isinstance(system, HingeSystem):
        return reduce_hinge(system, variant, order)
    f = system.n_fast
    if isinstance(variant, str):
        if variant in ("critical", "discontinuous"):
            return ReducedModel(system, variant, 0 if variant == "critical" else order)
        if variant in RULES:
            return ReducedModel(system, "matched", order, (variant,) * f, variant=variant)
        if variant == "auto":  # the bridged composition, on the system's hinge form
            return reduce_hinge(HingeSystem.from_cpwl(system), "auto", order)
        if variant == "far-field":
            rules = tuple(c.rule for c in a_priori_rules(system, order))
            return ReducedModel(system, "matched", order, rules, variant="far-field")
        if variant == "near-field":
            raise ParameterError(
                "argument 'variant': 'near-field' is chosen from runs of the reduced model; pass "
                "pwlreduce.hinge_nearfield.near_field_rules(system, omegas) as the variant"
            )
        raise ParameterError(
            f"argument 'variant' must be one of 'critical', 'discontinuous', 'auto', 'min', 'max', 'far-field', "
            "'plus', 'minus' "
            f"or a sequence of {f} rules, got {variant!r}"
        )
    rules = tuple(variant)
    if len(rules) != f or any(r not in RULES for r in rules):
        raise ParameterError(
            f"argument 'variant' (--variant) as a sequence must hold {f} rules, one per fast variable "
            f"({', '.join(system.fast_names)}), from {', '.join(RULES)}; got {','.join(map(str, rules))!r}"
        )
    label = getattr(variant, "label", None)  # a NearFieldChoice (pwlreduce.hinge_nearfield) names itself
    return ReducedModel(system, "matched", order, rules, variant=label or "/".join(rules))


def build_model(system: CPWLSystem | HingeSystem, variant: str | Sequence[str] = "full", order=1):
    """The full model (``variant="full"``) or a reduced model (see :func:`reduce`)."""
    if isinstance(variant, str) and variant == "full":
        return full_model(system)
    return reduce(system, variant, order)
