"""∂F/∂Ω of the continuation problem in closed form, from the period map's own run.

For a model whose region matrices M_r do not depend on Ω (only the forcing matrices N_r(Ω) and
the surfaces' S_phi(Ω) do), the period map z₀ ↦ z(kT), T = 2π/Ω, has

    dz(kT)/dΩ = v(kT) − (kT/Ω) ż(kT),

with v = ∂z/∂Ω at fixed time: v̇ = M_r v + ∂_Ω(N_r φ), v(0) = 0.  Within a segment [t_a, t_b] of
region r

    v(t_b) = e^{M_r (t_b − t_a)} (v(t_a) − q_r(t_a)) + q_r(t_b),
    q_r(t) = P'_r φ(t) + t P_r Λ φ(t)                     (∂/∂Ω of the particular solution P_r φ),

where P_r solves M_r P − P ΩΛ = −N_r (the engine's region data) and P'_r solves
M_r P' − P' ΩΛ = P_r Λ − ∂N_r/∂Ω.  Where the field is continuous, v is continuous at the
crossings however the surfaces move with Ω.  At a crossing τ of a jump surface j (a
discontinuous ROM, Sect. 3) v takes the saltation v⁺ = v⁻ + (f⁻ − f⁺) τ' with the crossing's
time derivative τ' = −(S_z[j] v⁻ + ∂_Ω(S_phi[j] φ)(τ)) / ṡ_j⁻ (∂φ/∂Ω = t Λ φ at fixed t).  The
segments are the run's logged crossings, so the cost is a few small matrix products per
crossing instead of a second period map at Ω + δ (and, for a reduced model, its runtime form and
region data at Ω + δ); P' and the recursion are one call of the compiled kernel
(``engine._kernels.omega_sensitivity``).

Which models have it (:func:`omega_family`): every full model (one element or several, delayed
forcing included), and every reduced model whose slow manifolds are series (Eqs. 13–17: at every
order polynomials in Ω, so that ∂N_r/∂Ω and ∂S_phi/∂Ω are exact): the paper's critical,
discontinuous, min, max and far-field ROMs, the tabled and keyed lattice ROMs of several elements
and the bridged ROMs (``auto``), whose regions are built on first entry with rows G_r shared by
every Ω (N_r(Ω) = G_r Y(Ω), so ∂N_r/∂Ω = G_r Y'(Ω): :meth:`ReducedModel.omega_derivatives
<pwlreduce.reduction.rom.ReducedModel.omega_derivatives>`).  P' is computed for the regions the
run visits.  The forward difference remains for the ROMs built on the exact manifolds (not
polynomial in Ω), for a run that visits a region not in modal form (the ladder's), and for a run
of a discontinuous ROM that slides or grazes (its saltation is a crossing's).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..engine._regions import omega_sensitivity
from ..reduction.rom import FullModel, ReducedModel


def omega_family(model) -> Callable[[float], tuple[np.ndarray, np.ndarray | None] | None] | None:
    """``derivs`` with derivs(Ω) = (∂N_r/∂Ω of every region of ``model.runtime(Ω)``, shape
    (R, n, 1 + 2K); ∂S_phi/∂Ω of the surfaces, shape (m, 1 + 2K), for a model with jump surfaces,
    else None), for a model whose region matrices do not depend on Ω, else None (the caller
    differences); derivs(Ω) is None at an Ω whose form has no exact derivative.

    The structure is checked once against the model's own runtime forms: the same M at
    Ω = 1 ± 10⁻⁴, and ∂N/∂Ω (and ∂S_phi/∂Ω) equal to their central differences (any other
    structure: None).
    """
    if isinstance(model, FullModel) and model.continuous:
        poly = model.forcing_derivative()

        def derivs(omega: float) -> tuple[np.ndarray, np.ndarray | None] | None:
            return poly(omega), None

    elif isinstance(model, ReducedModel):
        derivs = model.omega_derivatives

    else:
        return None
    h = 1e-4
    a, b = model.runtime(1.0 - h), model.runtime(1.0 + h)
    d1 = derivs(1.0)
    R = min(a.n_regions, b.n_regions)  # (a form whose regions grow: those built at both Ω)
    if d1 is None or R == 0 or len(d1[0]) < R or not np.array_equal(a.M[:R], b.M[:R]):
        return None
    if not np.array_equal(a.jumps, b.jumps) or (a.jumps.any() and d1[1] is None):
        return None
    pairs = [(d1[0][:R], (b.N[:R] - a.N[:R]) / (2 * h))]
    if d1[1] is not None:
        pairs.append((d1[1], (b.S_phi - a.S_phi) / (2 * h)))
    for exact, fd in pairs:
        scale = max(1.0, float(np.max(np.abs(fd), initial=0.0)))
        if exact.shape != fd.shape or not np.allclose(fd, exact, rtol=0, atol=1e-6 * scale):
            return None
    return derivs


def period_map_omega_derivative(rt, run, derivs: tuple[np.ndarray, np.ndarray | None]) -> np.ndarray | None:
    """dz(t_end)/dΩ of one engine run from t = 0 (all its events logged), shape (n,); None when
    a region the run visits is not in modal form, or a run of a model with jump surfaces slides or
    grazes (the caller falls back to a finite difference).

    Parameters
    ----------
    rt : PWAModel
        With Ω-independent region matrices.
    run : ExactRun
        The period map's run, t = 0 … t_end = kT, with its crossings logged.
    derivs : (ndarray, ndarray or None)
        ∂N_r/∂Ω of every region, shape (R, n, nb), and ∂S_phi/∂Ω, shape (m, nb), for a model with
        jump surfaces (:func:`omega_family`).
    """
    d = run.data
    # P' by modal_prepare, then segment by segment v ← e^{M_r Δt}(v − q_r(t_a)) + q_r(t_b), the
    # saltations at jump surfaces, and v − (kT/Ω) ż, all compiled
    dN, dS_phi = derivs
    return omega_sensitivity(rt, d, run, dN, dS_phi)
