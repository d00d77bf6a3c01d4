"""∂F/∂Ω of the continuation problem in closed form, from the period map's own run.

For a model whose region matrices M_r do not depend on Ω (the full model: only the forcing
matrix N(Ω) does) and whose field is continuous, the period map z₀ ↦ z(kT), T = 2π/Ω, has

    dz(kT)/dΩ = v(kT) − (kT/Ω) ż(kT),

with v = ∂z/∂Ω at fixed time: v̇ = M_r v + ∂_Ω(N_r φ), v(0) = 0.  A continuous field has no
saltation, so v is continuous at the crossings and within a segment [t_a, t_b] of region r

    v(t_b) = e^{M_r (t_b − t_a)} (v(t_a) − q_r(t_a)) + q_r(t_b),
    q_r(t) = P'_r φ(t) + t P_r Λ φ(t)                     (∂/∂Ω of the particular solution P_r φ),

where P_r solves M_r P − P ΩΛ = −N_r (the engine's region data) and P'_r solves
M_r P' − P' ΩΛ = P_r Λ − ∂N_r/∂Ω.  The segments are the run's logged crossings, so the cost is a
few small matrix products per crossing instead of a second period map at Ω + δ; P' and the
recursion are one call of the compiled kernel (``simulate._kernels.omega_sensitivity``).  Every
full model (one element or several, delayed forcing included) has it; models with Ω-dependent
region matrices (the ROMs) keep the finite difference.
"""

from __future__ import annotations

import numpy as np

from ..engine._regions import omega_sensitivity
from ..reduction.rom import FullModel


def full_model_family(model):
    """``dN`` with dN(Ω) = ∂N/∂Ω, shape (n, nb), for a model whose region matrices do not depend on
    Ω, else None.

    Only the :class:`~pwlreduce.reduction.rom.FullModel` qualifies: its M_r are Ω-independent and
    its N_r(Ω) an :class:`~pwlreduce.system.forcing.OmegaPolynomial` (delays included), whose derivative
    is the same in every region (the regions' forcing differs only by the elements' constants).
    The structure is checked once against the model's own runtime data (a finite difference of N
    at Ω = 1; any other structure: None, and the caller uses differences).
    """
    if not isinstance(model, FullModel) or not getattr(model, "continuous", False):
        return None
    dN_all = model.forcing_derivative()

    def dN(omega: float) -> np.ndarray:
        return dN_all(omega)[0]

    h = 1e-4
    a, b, c = (model.runtime(w) for w in (1.0 - h, 1.0 + h, 1.3))
    fd = (b.N - a.N) / (2 * h)
    d1 = dN_all(1.0)
    if not (
        np.array_equal(a.M, c.M)
        and c.continuous
        and np.all(d1 == d1[:1])
        and np.allclose(fd, d1, rtol=0, atol=1e-6 * max(1.0, float(np.max(np.abs(fd)))))
    ):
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
    dN : ndarray, shape (n, nb)
        ∂N_r/∂Ω (the same in every region).
    """
    d = run.data
    if d.family is None and d.mode.any():  # (data on a family's shared arrays is all modal)
        return None
    # P' by modal_prepare, then segment by segment v ← e^{M_r Δt}(v − q_r(t_a)) + q_r(t_b) and
    # v − (kT/Ω) ż, all compiled
    return omega_sensitivity(rt, d, run, dN)
