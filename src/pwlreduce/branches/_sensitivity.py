"""∂F/∂Ω of the continuation problem in closed form, from the period map's own run.

For a model whose region matrices M_r do not depend on Ω (only the forcing matrices N_r(Ω) do)
and whose field is continuous, the period map z₀ ↦ z(kT), T = 2π/Ω, has

    dz(kT)/dΩ = v(kT) − (kT/Ω) ż(kT),

with v = ∂z/∂Ω at fixed time: v̇ = M_r v + ∂_Ω(N_r φ), v(0) = 0.  A continuous field has no
saltation, so v is continuous at the crossings (however the surfaces move with Ω) and within a
segment [t_a, t_b] of region r

    v(t_b) = e^{M_r (t_b − t_a)} (v(t_a) − q_r(t_a)) + q_r(t_b),
    q_r(t) = P'_r φ(t) + t P_r Λ φ(t)                     (∂/∂Ω of the particular solution P_r φ),

where P_r solves M_r P − P ΩΛ = −N_r (the engine's region data) and P'_r solves
M_r P' − P' ΩΛ = P_r Λ − ∂N_r/∂Ω.  The segments are the run's logged crossings, so the cost is a
few small matrix products per crossing instead of a second period map at Ω + δ; P' and the
recursion are one call of the compiled kernel (``engine._kernels.omega_sensitivity``).

Which models have it (:func:`omega_family`): every full model (one element or several, delayed
forcing included), and every continuous reduced model whose runtime forms come from one
:class:`~pwlreduce.runtime.OmegaForm` with polynomial inputs: the paper's critical, min, max and
far-field ROMs and the tabled lattice ROMs of several elements, whose slow manifolds (Eqs. 13–17)
are polynomials in Ω at every order; ∂N_r/∂Ω is then exact.  The others keep the finite
difference: the discontinuous ROMs (a jump surface has a saltation), the ROMs built on the exact
manifolds (not polynomial in Ω) and those whose regions are built on first entry (keyed, bridged).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..engine._regions import omega_sensitivity
from ..reduction.rom import FullModel, ReducedModel


def omega_family(model) -> Callable[[float], np.ndarray | None] | None:
    """``dN`` with dN(Ω) = ∂N_r/∂Ω of every region of ``model.runtime(Ω)``, shape (R, n, 1 + 2K),
    for a model whose region matrices do not depend on Ω and whose field is continuous, else
    None (the caller differences); dN(Ω) is None at an Ω whose form has no exact derivative.

    The structure is checked once against the model's own runtime forms: the same M at
    Ω = 1 ± 10⁻⁴ and ∂N/∂Ω equal to their central difference (any other structure: None).
    """
    if not getattr(model, "continuous", False):
        return None
    if isinstance(model, FullModel):
        poly = model.forcing_derivative()

        def dN(omega: float) -> np.ndarray | None:
            return poly(omega)

    elif isinstance(model, ReducedModel):
        cache: dict[int, Callable[[float], np.ndarray] | None] = {}

        def dN(omega: float) -> np.ndarray | None:
            form = model.omega_form(omega)
            if form is None:
                return None
            key = id(form)
            if key not in cache:
                cache[key] = form.forcing_derivative()
            got = cache[key]
            return None if got is None else got(omega)

    else:
        return None
    h = 1e-4
    a, b = model.runtime(1.0 - h), model.runtime(1.0 + h)
    d1 = dN(1.0)
    if d1 is None or a.M.shape != b.M.shape or not np.array_equal(a.M, b.M) or a.jumps.any():
        return None
    fd = (b.N - a.N) / (2 * h)
    if d1.shape != fd.shape or not np.allclose(fd, d1, rtol=0, atol=1e-6 * max(1.0, float(np.max(np.abs(fd))))):
        return None
    return dN


def period_map_omega_derivative(rt, run, dN: np.ndarray) -> np.ndarray | None:
    """dz(t_end)/dΩ of one engine run from t = 0 (all its events logged), shape (n,); None when
    a region of the model is not in modal form (the caller falls back to a finite difference).

    Parameters
    ----------
    rt : PWAModel
        Continuous, with Ω-independent region matrices.
    run : ExactRun
        The period map's run, t = 0 … t_end = kT, with its crossings logged.
    dN : ndarray, shape (R, n, nb)
        ∂N_r/∂Ω of every region (:func:`omega_family`).
    """
    d = run.data
    if d.family is None and d.mode.any():  # (data on a family's shared arrays is all modal)
        return None
    # P' by modal_prepare, then segment by segment v ← e^{M_r Δt}(v − q_r(t_a)) + q_r(t_b) and
    # v − (kT/Ω) ż, all compiled
    return omega_sensitivity(rt, d, run, dN)
