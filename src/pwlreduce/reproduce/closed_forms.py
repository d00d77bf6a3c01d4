"""Closed forms (sympy): Eqs. 9, 12, 17, 34, 37, 47, 50, 51, 55 derived and compared with the paper.

:func:`compute` derives the critical and first-order slow half-manifolds of both models from the
invariance equation (13); :func:`claims` compares them (and the fast Jacobians, Eq. 12) with the
paper's formulas, typed in below, as exact identities.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from ..models.paper import bilinear_damping_symbolic, bilinear_stiffness_symbolic
from ._step import Claim, Claims, Settings, StepData, paper_step, verdict_equal


@dataclass
class ClosedFormsData(StepData):
    """The symbolic models and their slow-manifold terms.

    Attributes
    ----------
    damping, stiffness : SymbolicSystem
        The bilinear-damping (Sect. 2) and bilinear-stiffness (Sect. 5) models.
    damping_terms, stiffness_terms : dict side → list of sympy.Matrix
        ``[h_c, h_1]`` of each half-manifold (side ``"plus"`` or ``"minus"``), each of shape (n_fast, 1).
    """

    damping: Any
    damping_terms: dict[str, Any]
    stiffness: Any
    stiffness_terms: dict[str, Any]


def compute(settings: Settings) -> ClosedFormsData:
    """Derive h_c± and h_1± of both models (:func:`pwlreduce.symbolic.slow_manifold_terms`)."""
    from ..symbolic import slow_manifold_terms

    S, S2 = bilinear_damping_symbolic(), bilinear_stiffness_symbolic()
    return ClosedFormsData(
        damping=S,
        damping_terms={side: slow_manifold_terms(S, side, 1) for side in ("plus", "minus")},
        stiffness=S2,
        stiffness_terms={side: slow_manifold_terms(S2, side, 1) for side in ("plus", "minus")},
    )


def claims(data: ClosedFormsData) -> list[Claim]:
    """The claims eq09, eq12, eq17, eq34, eq37, eq47, eq50, eq51, eq55."""
    import sympy as sp

    from ..symbolic import Omega, R, c, c_minus, c_plus, epsilon, k, k_minus, k_plus, m, t

    out = Claims()
    how_sym = (
        "sympy: the invariance equation (13) solved order by order (pwlreduce.symbolic."
        "slow_manifold_terms) and compared with the paper's formula typed into reproduce.py; "
        "identical means sympy.simplify(derived − paper) == 0 for every component"
    )

    def identity(id: str, measured: str, ok: bool, how: str = "") -> None:
        """The claim ``id`` that a derived formula equals the paper's: ``ok``, the sympy comparison."""
        out.add(
            id,
            measured=measured,
            how=how_sym + how,
            criterion="agrees iff simplify(derived − paper) == 0 (exact identity), else disagrees",
            verdict=verdict_equal(ok),
        )

    def same(a, b) -> bool:
        a, b = sp.Matrix(a), sp.Matrix(b)
        return all(sp.simplify(e) == 0 for e in (a - b))

    def show(expr) -> str:
        return (
            str(sp.factor(sp.simplify(expr)))
            if not isinstance(expr, sp.MatrixBase)
            else "("
            + ", ".join(str(sp.collect(sp.expand(e), sorted(expr.free_symbols, key=str), evaluate=True)) for e in expr)
            + ")"
        )

    def slow_gap(terms, i: int):
        """h_s,i⁺ − h_s,i⁻ of the slow half-manifolds h_s = h_c + ε h_1 (Eqs. 19, 52), simplified."""
        hs = {side: terms[side][0] + epsilon * terms[side][1] for side in ("plus", "minus")}
        return sp.simplify(hs["plus"][i] - hs["minus"][i])

    cos, sin = sp.cos(Omega * t), sp.sin(Omega * t)

    # -- bilinear damping (Sects. 2, 4) --
    S = data.damping
    x1, x2 = S.slow
    r = R * sin
    cs = {"plus": c_plus, "minus": c_minus}
    terms = data.damping_terms

    paper9 = {side: sp.Matrix([x1 + cs[side] / k * x2 + r, x2]) for side in cs}
    ok9 = all(same(terms[s][0], paper9[s]) for s in cs)
    identity(
        "eq09",
        f"derived h_c+ = {show(terms['plus'][0])}; identical to Eq. (9) for both sides: {ok9}",
        ok9,
    )

    B_paper = {side: sp.Matrix([[0, -1], [k / m, -cs[side] / m]]) for side in cs}
    B_derived = {side: S.g(side).jacobian(sp.Matrix(S.fast)).subs(epsilon, 0) for side in cs}
    ok12 = all(same(B_derived[s], B_paper[s]) for s in cs)
    eig = {
        side: sp.Matrix(B_paper[side]).subs({k: 1, m: 1, cs[side]: v}).eigenvals()
        for side, v in (("plus", 0.1), ("minus", 0.5))
    }
    identity(
        "eq12",
        f"derived ∂g±/∂y|ε=0 identical to Eq. (12): {ok12}; eigenvalues at (42): "
        + "; ".join(f"{s}: " + ", ".join(f"{complex(e):.3g}" for e in eig[s]) for s in eig),
        ok12,
        how="; Jacobian of g± (Eq. 6) with sympy, ε = 0",
    )

    def h11(cc):
        return (cc**2 / (k * m) - 1) * x1 - cc / k * (2 - cc**2 / (k * m)) * x2 - cc * R * Omega / k * cos - R * sin

    def h12(cc):
        return cc / m * x1 + (cc**2 / (k * m) - 1) * x2 - R * Omega * cos

    ok17 = all(same(terms[s][1], [h11(cs[s]), h12(cs[s])]) for s in cs)
    identity(
        "eq17",
        f"derived h_1+ = {show(terms['plus'][1])}; identical to Eq. (17) for both sides: {ok17}",
        ok17,
    )

    d2 = slow_gap(terms, 1)
    line34 = epsilon * (c_plus - c_minus) / m * (x1 + (c_plus + c_minus) / k * x2)
    ok34 = sp.simplify(d2 - line34) == 0
    identity(
        "eq34",
        f"derived h_s,2⁺ − h_s,2⁻ = {sp.factor(d2)}, which is negative (min = h_s,2⁺) exactly for "
        f"x2 > −k/(c⁺ + c⁻) x1 when c⁺ < c⁻: {ok34}",
        ok34,
        how="; h_s = h_c + ε h_1 (Eq. 19), difference compared with ε (c⁺ − c⁻)/m (x1 + (c⁺ + c⁻)/k x2)",
    )

    d1 = sp.simplify((terms["plus"][0] - terms["minus"][0])[0])
    paper37 = (c_minus - c_plus) / k * x2
    ok37 = sp.simplify(d1 - paper37) == 0
    corrected37 = sp.simplify(d1 - (c_plus - c_minus) / k * x2) == 0
    identity(
        "eq37",
        f"derived h_s,1⁺ − h_s,1⁻ |ε=0 = h_c,1⁺ − h_c,1⁻ = {d1} (from Eq. 9: (x1 + c⁺x2/k + r) − (x1 + c⁻x2/k + r)); "
        f"equal to the paper's (c⁻ − c⁺)/k x2: {ok37}; equal to the corrected (c⁺ − c⁻)/k x2: {corrected37}. "
        "A sign typo: Eq. (38) (min = h_s,1⁺ for x2 ≥ 0 when c⁺ < c⁻) follows from the corrected sign, not the printed one",
        ok37,
    )

    # -- bilinear stiffness (Sect. 5) --
    S2 = data.stiffness
    (x1, x2), _ = S2.slow, S2.fast
    ks = {"plus": k_plus, "minus": k_minus}
    terms2 = data.stiffness_terms
    paper47 = {s: sp.Matrix([ks[s] / k * x1 + c / k * x2 - c * R * Omega / k * cos, R * Omega * cos]) for s in ks}
    ok47 = all(same(terms2[s][0], paper47[s]) for s in ks)
    identity(
        "eq47",
        f"derived h_c+ = {show(terms2['plus'][0])}; identical to Eq. (47) for both sides: {ok47}",
        ok47,
    )

    def h1_50(kk):
        return (
            c**2 * kk / (m * k**2) * x1
            - c / k * (kk / k - c**2 / (m * k)) * x2
            - c * R * Omega / k * (c**2 / (m * k) - kk / k) * cos
            + R * Omega**2 * (m / k - c**2 / k**2) * sin
        )

    def h1_51(kk):
        return (
            -c * kk / (m * k) * x1
            + (kk / k - c**2 / (k * m)) * x2
            + R * Omega * (c**2 / (m * k) - kk / k) * cos
            + c * R * Omega**2 / k * sin
        )

    ok50 = all(sp.simplify(terms2[s][1][0] - h1_50(ks[s])) == 0 for s in ks)
    ok51 = all(sp.simplify(terms2[s][1][1] - h1_51(ks[s])) == 0 for s in ks)
    identity(
        "eq50",
        f"derived h_1,1+ = {terms2['plus'][1][0]}; identical to Eq. (50) for both sides: {ok50}",
        ok50,
    )
    identity(
        "eq51",
        f"derived h_1,2+ = {terms2['plus'][1][1]}; identical to Eq. (51) for both sides: {ok51}",
        ok51,
    )

    d55 = slow_gap(terms2, 1)
    bracket = -c * x1 + m * (x2 - R * Omega * cos)
    paper55 = epsilon * (k_minus - k_plus) / (m * k) * bracket
    ok55 = sp.simplify(d55 - paper55) == 0
    corrected55 = sp.simplify(d55 - epsilon * (k_plus - k_minus) / (m * k) * bracket) == 0
    identity(
        "eq55",
        f"derived h_s,2⁺ − h_s,2⁻ = {sp.factor(d55)}; equal to the paper's: {ok55}; equal to the corrected "
        f"ε (k⁺ − k⁻)/(mk)(−c x1 + m(x2 − RΩ cos Ωt)): {corrected55}. A sign typo: from Eq. (51) the x1 "
        "coefficient of h_1,2⁺ − h_1,2⁻ is −c(k⁺ − k⁻)/(mk); Eq. (56) (max = h_s,2⁺ for large positive x1, "
        "k⁻ = 2k⁺) follows from the corrected sign",
        ok55,
        how="; h_s = h_c + ε h_1 (Eq. 52)",
    )

    return out


STEP = paper_step(
    __name__,
    "closed forms (sympy): Eqs. 9, 12, 17, 34, 37, 47, 50, 51, 55",
)
