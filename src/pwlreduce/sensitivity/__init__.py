"""Parameter sensitivities of periodic orbits through the exact engine (issue 23, item 1).

:func:`orbit_sensitivity` differentiates, with respect to any named parameter p of a system
(a model parameter, a system file's ``[parameters]`` entry, or ε), the periodic orbit of the full
model or of a continuous ROM, the maximum and minimum of every lifted output over the orbit,
the times where they occur, and the largest modulus of the Floquet multipliers.
:func:`orbit_values` gives the same quantities without derivatives.

Derivation
----------
**The runtime arrays.**  Every model runs in the one runtime form (:class:`~pwlreduce.runtime.PWAModel`)
at Ω: in region r

    ż = M_r z + N_r φ(t),   s_j = S_z[j] z + S_phi[j] φ(t),   o = L_r z + K_r φ(t),

with φ the harmonic basis (dφ/dt = ΩΛ φ).  For the full model these are the system's K± and
forcing of Eq. (5) (with the 1/ε of the fast rows); for a ROM they hold the slow manifolds'
coefficients (Eqs. 14–15, the min/max matching of Eqs. 32–33, the lattices and bands of several
elements), so the manifolds' dependence on p is in them.  A' = dA/dp for A ∈ {M, N, S_z, S_phi,
L, K} is taken from the model rebuilt at p ± h, p ± h/2, p ± h/4 (the builders cast to float, so
no complex step): the central differences D(h) are Richardson-extrapolated,
R = (16 R₂ − R₁)/15 with R₁ = (4D(h/2) − D(h))/3, R₂ = (4D(h/4) − D(h/2))/3 (error O(h⁶); the
shipped models' arrays are polynomial or rational in their parameters).  The rebuilt models must
have the base model's region structure (numbers of regions and surfaces, labels, selector; the
regions of a keyed selector are matched by identity), else :class:`~pwlreduce.errors.NotDifferentiableError`.

**Variational equations per region.**  s = ∂z/∂p at fixed t obeys, inside region r,

    ṡ = M_r s + M'_r z + N'_r φ(t),

so w = (z, s) is itself a piecewise-affine system with the same regions:
M_aug,r = [[M_r, 0], [M'_r, M_r]], N_aug,r = [N_r; N'_r], surfaces on z only
(S_z,aug = [S_z, 0], S_phi) and the base model's selector (:func:`augmented_model`; several
parameters stack as (z, s_1, …, s_P)).  Its flow is applied in closed form and its crossings are
located by the engine (:func:`pwlreduce.engine.exact.run_exact`) like any model's.  M_aug,r has
every eigenvalue of M_r twice (a Jordan block where M'_r couples them), so the engine's modal
formula, which loses about eps·cond(V) digits, is used only where cond(V) ≤ 100 (two uncoupled
copies of M_r) and the dyadic-expm ladder elsewhere (exact to round-off, slower).

**No saltation for a continuous field.**  Let the orbit cross surface j at τ(p), z continuous
there: z⁻(τ) = z⁺(τ).  Differentiating in p, s⁻(τ) + f⁻ τ' = s⁺(τ) + f⁺ τ', so
s⁺ − s⁻ = (f⁻ − f⁺) τ' with f± the two regions' fields at the crossing point.  The full model
(a CPWL system, Eq. 5) and the continuous ROMs (Sects. 3.2, 4.1: the matching is continuous
across every surface, internal ones included) have f⁺ = f⁻ on the surface, whatever p, so s is
continuous across every transversal crossing, however the surface moves with p (that enters τ'
only).  Only ṡ jumps (by M'-terms), which the augmented model's region change gives; it has no
jump surfaces and needs no Filippov layer.  The discontinuous ROM (Eq. 20) has f⁺ ≠ f⁻: its s
jumps by (f⁻ − f⁺) τ' and follows the sliding flow, which is not done here
(:class:`~pwlreduce.errors.DiscontinuousSensitivityError`).  At a grazing (ṡ_j = 0 at the
crossing, or a switching function touching 0) τ' is infinite and nothing is differentiable
(:class:`~pwlreduce.errors.NotDifferentiableError`).

**The orbit.**  The period map F(z₀, p) = z(kT; z₀, p), T = 2π/Ω, has ∂F/∂z₀ = Φ (the monodromy,
a product of expm(M_r Δt): no saltation) and ∂F/∂p = s(kT) from s(0) = 0 along the orbit (one
engine run of the augmented model).  The fixed point z* = F(z*, p) then has

    dz*/dp = (I − Φ)⁻¹ ∂F/∂p,

undefined at a Floquet multiplier 1 (a fold).  A second run of the augmented model from
(z*, dz*/dp) gives the orbit's total sensitivity s(t) over the period (periodic: s(kT) = s(0)).

**Output extrema (envelope formula).**  For an interior extremum of output i at t*,
ȯ_i(t*; p) = 0, so with o_max(p) = o_i(t*(p); p)

    d o_max/dp = ∂o_i/∂p|_t* + ȯ_i(t*) dt*/dp = L_r s(t*) + L'_r z(t*) + K'_r φ(t*),

and differentiating ȯ_i(t*(p); p) = 0,

    dt*/dp = −(∂ȯ_i/∂p)/ö_i = −(L_r ṡ + L'_r ż + K'_r ΩΛφ)/ö_i,   ṡ = M_r s + M'_r z + N'_r φ,

(undefined for a degenerate extremum, ö_i = 0).  The extremum's value is the engine's exact one
(its output watches); its time is found on the orbit's dense output (grid with every crossing,
then safeguarded Newton on ȯ_i = 0 with the region's closed-form flow).  An extremum at a crossing
where the lift of a ROM changes region (a kink of o: ȯ changes sign across it) or reached at two
times with different slopes is reported in ``not_differentiable``, never as a number.

**Floquet multipliers.**  d|μ|max/dp is, for now, the Richardson-extrapolated central difference
of the multipliers of the orbits shot at p ± h, p ± h/2, p ± h/4 (the rebuilt models of the
arrays' differences, shot from z*); a closed form (the derivative of Φ through the crossing
times and the Fréchet derivative of expm) is left to do.  A tie of two real multipliers of
largest modulus is not differentiable.

Design (issue 23, item 2): :func:`optimize` minimises a band objective of the FRC (its peak, its
amplitude, or a weighted band integral, with band constraints) on a ROM with these gradients and
verifies it on the full model (:mod:`pwlreduce.sensitivity.design`, docs/damper-design.md).

What is not done yet (issue 23): the adjoint of the period map (one objective, many parameters),
special points (fold, period doubling, grazing).
See docs/sensitivity.md.
"""

from __future__ import annotations

from ._orbit import (
    EPS_NAMES,
    OrbitSensitivity,
    RuntimeDerivative,
    augmented_model,
    orbit_sensitivity,
    orbit_values,
    runtime_derivative,
)
from .design import (
    BandConstraint,
    BandObjective,
    BandQuantity,
    DesignResult,
    landscape,
    optimize,
    parse_constraint,
    parse_quantity,
    plot_landscape,
)

__all__ = [
    "OrbitSensitivity",
    "RuntimeDerivative",
    "orbit_sensitivity",
    "orbit_values",
    "runtime_derivative",
    "augmented_model",
    "EPS_NAMES",
    "optimize",
    "DesignResult",
    "BandQuantity",
    "BandConstraint",
    "BandObjective",
    "parse_quantity",
    "parse_constraint",
    "landscape",
    "plot_landscape",
]
