"""Parameter sensitivities of periodic orbits through the exact engine (issue 23, item 1).

:func:`orbit_sensitivity` differentiates, with respect to any named parameter p of a system
(a model parameter, a system file's ``[parameters]`` entry, or ε), the periodic orbit of the full
model or of any ROM (the discontinuous one included), the maximum and minimum of every lifted
output over the orbit,
the times where they occur, and the largest modulus of the Floquet multipliers.
:func:`orbit_values` gives the same quantities without derivatives, and :func:`orbit_gradient`
the gradient of one of the output extrema in many parameters by the adjoint of the period map.

Derivation
----------
**The runtime arrays.**  Every model runs in the one runtime form (:class:`~pwlreduce.runtime.PWAModel`)
at Ω: in region r

    ż = M_r z + N_r φ(t),   s_j = S_z[j] z + S_phi[j] φ(t),   o = L_r z + K_r φ(t),

with φ the harmonic basis (dφ/dt = ΩΛ φ).  For the full model these are the system's K± and
forcing of Eq. (5) (with the 1/ε of the fast rows); for a ROM they hold the slow manifolds'
coefficients (Eqs. 14–15, the min/max matching of Eqs. 32–33, the lattices and bands of several
elements), so the manifolds' dependence on p is in them.  A' = dA/dp for A ∈ {M, N, S_z, S_phi,
L, K} is, for a built-in model or a system file (its parameters and ε) and for its full model
and every ROM of a tabled selector, one complex step: the model is built at p + i h,
h = 1e-30 max(|p|, 1), and A' = Im A(p + i h)/h, exact to round-off (no difference is taken).
The builders on that path keep a complex parameter's imaginary part (the parameter and ε checks,
the paper models', the vehicles' and the clearance's matrices, a system file's sympy entries,
``EpsPoly``, ``Forcing``, the hinge elements, regions and normal form, the slow manifolds, the
matching, the lattices, the bridged composition, the runtime forms; real inputs build exactly what
they built before); every decision of a build (sign patterns, coinciding pieces, groups,
thresholds) is taken on real parts, so the complex build has the real one's structure.  A cast to
float on the way raises (``ComplexWarning`` as an error, ``float()`` of a complex), as does a
system file whose entries use abs or sign (not analytic), and falls back to the Richardson
differences below (:class:`ComplexStepDerivative`; a keyed selector's regions, built on first
entry, are aligned with the base form's).  These are used for builder callables (the half car's road delay, a function of v, a, b, M, k_f, k_r,
takes a complex step as the real delay plus the shift's first-order term in its Ω¹ coefficient):
the model is rebuilt at p ± h, p ± h/2, p ± h/4 and the central differences D(h) are Richardson-extrapolated, R = (16 R₂ − R₁)/15 with R₁ = (4D(h/2) − D(h))/3,
R₂ = (4D(h/4) − D(h/2))/3 (error O(h⁶), h = 10⁻³ |p|; the arrays are polynomial or rational in
their parameters).  A result's notes say which was used for which parameter.  The rebuilt models
must have the base model's region structure (numbers of regions and surfaces, labels, selector; the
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
That is the reference path (``_orbit.SENSITIVITY_PATH = "engine"``, and the one taken for an
orbit with an excursion across a surface shorter than 10⁻³ kT, a near grazing).  By default the
block-triangular structure is used instead: on (s_1, …, s_P, z, φ) region r's matrix is
H_r = [[M_r, …, 0, B_r,1], …, [0, …, M_r, B_r,P], [0, …, 0, G_r]], B_r,p = [M'_r,p, N'_r,p],
G_r = [[M_r, N_r], [0, ΩΛ]], and one exponential exp(H_r Δt) per segment of the base orbit (one
engine run of the base model; s does not jump at its crossings, below) holds e^{M_r Δt} and
X_p = ∫₀^Δt e^{M_r(Δt−u)} B_r,p e^{G_r u} du (Van Loan): s(t_b) = e^{M_r Δt} s(t_a) + X_p (z, φ)(t_a),
and the first n columns of X_p are the Fréchet derivative of expm at M_r Δt in the direction
M'_r Δt (the monodromy's derivative below).

**No saltation for a continuous field.**  Let the orbit cross surface j at τ(p), z continuous
there: z⁻(τ) = z⁺(τ).  Differentiating in p, s⁻(τ) + f⁻ τ' = s⁺(τ) + f⁺ τ', so
s⁺ − s⁻ = (f⁻ − f⁺) τ' with f± the two regions' fields at the crossing point.  The full model
(a CPWL system, Eq. 5) and the continuous ROMs (Sects. 3.2, 4.1: the matching is continuous
across every surface, internal ones included) have f⁺ = f⁻ on the surface, whatever p, so s is
continuous across every transversal crossing, however the surface moves with p (that enters τ'
only).  Only ṡ jumps (by M'-terms), which the augmented model's region change gives; it has no
jump surfaces and needs no Filippov layer.  The discontinuous ROM (Eq. 20) has f⁺ ≠ f⁻: where
its orbit crosses a jump surface transversally, s jumps by (f⁻ − f⁺) τ', i.e.
s⁺ = S s⁻ + (f⁺ − f⁻) ∂s_j/∂p / ṡ⁻_j with S = I + (f⁺ − f⁻) S_z[j]ᵀ / ṡ⁻_j the monodromy's saltation
matrix (docs/sensitivity.md, "Jump surfaces"); along a sliding motion s follows the affine
Filippov field's variational equation, with the saltation at the sliding entry
(:mod:`pwlreduce.sensitivity._sliding`); what that does not cover is refused
(:class:`~pwlreduce.errors.DiscontinuousSensitivityError`, naming the surface and the sliding
interval).  At a grazing (ṡ_j = 0 at the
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
then safeguarded Newton on ȯ_i = 0, all extrema at once, on the engine's dense output; the state
there is the region's closed-form flow from the grid point).  An extremum at a crossing τ
where the lift of a ROM changes region (a kink of o: σȯ goes from > 0 to < 0 across it) stays at
the crossing for nearby p: do/dp = L_ρ (s⁻ + f τ') + K_ρ ΩΛφ τ' + L'_ρ z + K'_ρ φ, dt*/dp = τ'
(τ' below).  One reached at two times with different slopes is reported in
``not_differentiable``, never as a number.

**Floquet multipliers (closed form).**  With no saltation the monodromy is the product of the
regions' exponentials along the orbit, Φ = E_K ⋯ E_1, E_i = expm(M_{r_i} Δt_i), Δt_i = τ_i − τ_{i−1}
between the crossings (τ_0 = 0, τ_K = kT).  At a crossing of surface j, differentiating
s_j(z(τ(p); p), τ(p); p) = 0 along the orbit (s the total sensitivity, z₀ = z*(p) included),

    τ' = −(S_z[j] s(τ) + S_z'[j] z(τ) + S_phi'[j] φ(τ)) / ṡ_j,

so Δt'_i = τ'_i − τ'_{i−1}, and dE_i/dp is the Fréchet derivative of expm at M_{r_i} Δt_i in the
direction M'_{r_i} Δt_i + M_{r_i} Δt'_i (from the segments' exponentials, see below; :func:`scipy.linalg.expm_frechet` on the engine's path): dΦ/dp =
Σ_i E_K ⋯ E_{i+1} (dE_i/dp) E_{i−1} ⋯ E_1.  For the simple multiplier μ of largest modulus (or one
of a complex pair), with right and left eigenvectors v, w, dμ/dp = wᴴ (dΦ/dp) v / (wᴴ v) and
d|μ|/dp = Re(μ̄ dμ/dp)/|μ|.  A tie of two real multipliers of largest modulus is not differentiable.

**The adjoint (one objective, many parameters).**  :func:`orbit_gradient` differentiates one output
extremum g = o_i(t*) in any number of parameters.  By the envelope formula dg/dp = ℓᵀ s(t*) + L'_r z(t*)
+ K'_r φ(t*), ℓ = L_rᵀ e_i.  Over the period that ends at t*, s(t*) = Φ_t* s(t*) + b_p with Φ_t* =
Φ(t*, 0) Φ(kT, t*) the monodromy based at t* and b_p = ∫ Φ(t*, t) (M'_r z + N'_r φ)(t) dt (no
saltation), so ℓᵀ s(t*) = μᵀ b_p with

    (I − Φ_t*)ᵀ μ = ℓ.

The adjoint λ(t) = Φ(t*, t)ᵀ μ solves λ̇ = −M_rᵀ λ backwards from λ(t*) = μ, continuous across the
crossings (the transposed saltation is I as well), and μᵀ b_p = Σ_r tr([M'_r, N'_r] W_r) with
W_r = Σ over the pieces of the orbit in region r of ∫ (z, φ)(t) λ(t)ᵀ dt.  On a piece [t_a, t_b],
(z, φ)(t) = e^{G_r (t − t_a)} (z, φ)(t_a) and λ(t) = e^{M_rᵀ (t_b − t)} λ(t_b), so the integral is the
upper-right block of expm([[G_r, (z, φ)(t_a) λ(t_b)ᵀ], [0, M_r]] Δt) (Van Loan), whose lower-right block
e^{M_r Δt} carries λ back to t_a.  One backward pass serves every parameter; per parameter only the
traces (and the runtime arrays' derivatives) remain.  The pass ends with λ = Φ_t*ᵀ μ, which is
checked (μ − λ = ℓ).

Design (issue 23, item 2): :func:`optimize` minimises a band objective of the FRC (its peak, its
amplitude, or a weighted band integral, with band constraints) on a ROM with these gradients and
verifies it on the full model (:mod:`pwlreduce.sensitivity.design`, docs/damper-design.md).

**Ω as a parameter.**  ``"omega"`` among the parameters differentiates at fixed phase Ωt
(:class:`OmegaDerivative`): M' = ∂M/∂Ω − M/Ω, N' = ∂N/∂Ω − N/Ω, so every formula above holds;
d(kT)/dΩ = −kT/Ω and the extrema' times get −t*/Ω.

**An FRC's peak over a band** (:func:`frc_peak_sensitivity`): located on ∂g/∂Ω = 0 with the
exact ∂g/∂Ω, its value's derivative by the envelope theorem, its frequency's by the implicit
function theorem with second derivatives from differences in Ω of exact first derivatives
(:mod:`pwlreduce.sensitivity._peak`).

**Special points** (:func:`pwlreduce.charts.special_point_sensitivity`): dΩ*/dp of a fold, period doubling or
grazing by the implicit function theorem on the charts' minimally augmented system, its Jacobian
closed form (:mod:`pwlreduce.charts._special`: it uses the charts' test functions).

What is not done yet (issue 23): derivatives of all parameters without a rebuild each.  See docs/sensitivity.md.
"""

from __future__ import annotations

from .._util import lazy_exports

_EXPORTS = {
    "_adjoint": "OrbitGradient orbit_gradient",
    "_orbit": "OrbitSensitivity RuntimeDerivative ComplexStepDerivative orbit_sensitivity orbit_values "
    "runtime_derivative augmented_model EPS_NAMES OMEGA_NAMES OmegaDerivative",
    "_peak": "PeakSensitivity frc_peak_sensitivity frc_peak PEAK_QUANTITIES",
    "design": "optimize DesignResult DesignObjective BandQuantity BandConstraint BandObjective parse_quantity "
    "parse_objective parse_constraint "
    "landscape plot_landscape",
}
__getattr__, __dir__, __all__ = lazy_exports(__name__, _EXPORTS)
