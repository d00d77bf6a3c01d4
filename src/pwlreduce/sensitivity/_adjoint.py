"""The gradient of one orbit objective in many parameters by the adjoint of the period map."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg

from ..engine.exact import run_exact
from ..errors import ConvergenceError, NotDifferentiableError, ParameterError
from ..periodic import PeriodicOrbit, ShootingOptions, shoot
from ..runtime.form import PWAModel
from . import _modal
from ._orbit import (
    _KIND_CROSSING,
    RuntimeDerivative,
    SlidingOrbitError,
    _check_grazing,
    _problem,
    _Saltation,
    array_derivatives,
    augmented_model,
    base_run,
    derivative_note,
    jump_saltations,
    orbit_extrema,
    orbit_sensitivity,
    with_run,
)

__all__ = ["OrbitGradient", "orbit_gradient"]


@dataclass(frozen=True, eq=False)
class OrbitGradient:
    """The gradient of one scalar quantity of a periodic orbit with respect to named parameters.

    Attributes
    ----------
    objective : str
        ``<output>_max`` or ``<output>_min``.
    gradient : dict of str to float
        d(objective)/d(param), for every parameter.
    value : float
        The objective (the engine's exact extremum of the output over the orbit).
    t : float
        The time in [0, kT) where it is reached.
    adjoint : ndarray, shape (n,)
        μ = (I − Φ_t*)⁻ᵀ ℓ: the adjoint state at t* (ℓ = L_rᵀ e_i, Φ_t* the monodromy based at t*).
    orbit : PeriodicOrbit
    omega : float
        Ω.
    variant : str
    params : tuple of str
    parameter_values : dict of str to float
    notes : tuple of str
    """

    objective: str
    gradient: dict[str, float]
    value: float
    t: float
    adjoint: np.ndarray
    orbit: PeriodicOrbit = field(repr=False)
    omega: float = math.nan
    variant: str = ""
    params: tuple[str, ...] = ()
    parameter_values: dict[str, float] = field(default_factory=dict)
    notes: tuple[str, ...] = ()


def _objective(rt: PWAModel, objective: str) -> tuple[int, str]:
    name, _, tag = str(objective).rpartition("_")
    if tag not in ("max", "min") or name not in rt.output_names:
        outs = ", ".join(f"{o}_max, {o}_min" for o in rt.output_names)
        raise ParameterError(f"orbit_gradient: unknown objective {objective!r}; the objectives are {outs}")
    return rt.output_names.index(name), tag


def _pieces(
    run, T: float, t_star: float, z_star: np.ndarray, rt: PWAModel
) -> list[tuple[float, float, int, np.ndarray]]:
    """The orbit over [0, T] as pieces (t_a, t_b, region, (z, φ)(t_a)) inside one region each,
    split at t*."""
    seg_t = np.append(np.asarray(run.seg_t, dtype=float), T)
    out = []
    for i, r in enumerate(np.asarray(run.seg_r, dtype=np.int64)):
        a, b = float(seg_t[i]), float(seg_t[i + 1])
        Za = np.concatenate([run.seg_z[i], rt.phi(a)])
        if a < t_star < b:
            out.append((a, t_star, int(r), Za))
            out.append((t_star, b, int(r), np.concatenate([z_star, rt.phi(t_star)])))
        elif b > a:
            out.append((a, b, int(r), Za))
    return out


def _corner(rt: PWAModel, run, ext, i: int) -> tuple[int, float]:
    """(j, c) of an extremum of output i at a kink: a crossing τ of surface j where the lift changes
    region and σȯ_i changes sign.  There the value o = L_ρ z(τ) + K_ρ φ(τ) follows the crossing:
    do/dp = L_ρ s + ȯ_ρ τ' + L'_ρ z + K'_ρ φ with τ' = −(S_z[j] s + S_z'[j] z + S_phi'[j] φ)/ṡ_j,
    i.e. (L_ρ − c S_z[j]) s + L'_ρ z + K'_ρ φ − c (S_z'[j] z + S_phi'[j] φ), c = ȯ_ρ/ṡ_j (ρ the
    region entered; the field is continuous, so ṡ_j and the sum do not depend on the side)."""
    t_ev, s_ev, kinds = run.raw_events[0], run.raw_events[2], run.raw_events[3]
    at = np.flatnonzero((np.asarray(t_ev) == ext.t) & (np.asarray(kinds) == _KIND_CROSSING))
    if at.size != 1:
        raise ConvergenceError(f"orbit_gradient: the kink at t = {ext.t:.12g} is not one logged crossing")
    j, r = int(s_ev[at[0]]), int(ext.region)
    dph = rt.Lambda @ rt.phi(ext.t)
    f = rt.field_in(r, ext.t, ext.z)
    rate_s = float(rt.S_z[j] @ f + rt.S_phi[j] @ dph)
    rate_o = float(rt.L[r][i] @ f + rt.K[r][i] @ dph)
    return j, rate_o / rate_s


def orbit_gradient(
    model,
    omega: float,
    objective: str,
    params: str | Sequence[str],
    variant="auto",
    eps: float | None = None,
    values: Mapping[str, float] | None = None,
    **keywords,
) -> OrbitGradient:
    """The gradient of one output extremum of a periodic orbit in many parameters (the adjoint).

    For g = o_i(t*) (the output's maximum or minimum over the orbit, reached at t*; ȯ_i(t*) = 0),
    dg/dp = ℓᵀ s(t*) + L'_r z(t*) + K'_r φ(t*) with s the orbit's periodic sensitivity and ℓ = L_rᵀ e_i.
    Over one period from t* − kT to t*, s(t*) = Φ_t* s(t*) + b_p with Φ_t* the monodromy based at t*
    and b_p = ∫ Φ(t*, t) (M'_r z + N'_r φ)(t) dt, so ℓᵀ s(t*) = μᵀ b_p with (I − Φ_t*)ᵀ μ = ℓ.  With
    the adjoint λ(t) = Φ(t*, t)ᵀ μ (λ̇ = −M_rᵀ λ, backwards from λ(t*) = μ), μᵀ b_p = Σ_r
    tr([M'_r, N'_r] W_r), W_r = Σ over the orbit's pieces in region r of ∫ (z, φ)(t) λ(t)ᵀ dt: one
    backward pass for every parameter at once.  Each piece's integral is the upper-right block of
    expm([[G_r, (z, φ)(t_a) λ(t_b)ᵀ], [0, M_r]] Δt) (Van Loan), G_r = [[M_r, N_r], [0, ΩΛ]], whose
    lower-right block e^{M_r Δt} carries λ back to t_a.  Only the runtime arrays' derivatives are
    per parameter (see :class:`~pwlreduce.sensitivity.RuntimeDerivative`).

    Parameters
    ----------
    model, omega, variant, eps, values
        As :func:`~pwlreduce.sensitivity.orbit_sensitivity`.
    **keywords
        Its keywords ``system_file``, ``order``, ``n_periods``, ``z0``, ``options``, ``rel_step``.
    objective : str
        ``<output>_max`` or ``<output>_min`` for a lifted output of the model.
    params : str or sequence of str
        The parameters (the model's and ``eps``).

    Returns
    -------
    OrbitGradient

    Raises
    ------
    NotDifferentiableError
        For a grazing orbit, a Floquet multiplier 1 (I − Φ singular), an extremum reached at
        several times, or a region structure that changes with a parameter.  (An extremum at a
        kink of the output, a corner at a crossing, has a gradient: see :func:`_corner`.)
    DiscontinuousSensitivityError, ParameterError, ConvergenceError
        As :func:`~pwlreduce.sensitivity.orbit_sensitivity`.
    """
    who = "orbit_gradient"
    unknown = set(keywords) - {"system_file", "order", "n_periods", "z0", "options", "rel_step"}
    if unknown:
        raise ParameterError(f"{who}: unknown keyword(s) {', '.join(sorted(unknown))}")
    rel_step = float(keywords.get("rel_step", 1e-3))
    z0, options = keywords.get("z0"), keywords.get("options")
    pb = _problem(model, omega, params, variant, eps, values, keywords.get("system_file"), keywords.get("order", 1),
                  keywords.get("n_periods", 1), rel_step, who)  # fmt: skip
    rt, k = pb.rt, pb.k
    i_out, tag = _objective(rt, objective)
    options = options or ShootingOptions(tol=1e-12)
    orbit = shoot(pb.base, omega, z0, n_periods=k, options=options)
    rt.sync_regions()
    T = k * rt.period
    n, q = rt.n_states, len(rt.output_names)
    # the orbit (the base model: its regions' data are the shooting's); the grazing check takes the
    # switching functions' extrema from a run that watches them only when a surface is not crossed
    max_events = options.max_events_per_period * k

    def forward_gradient(why: str, value: float | None = None, t: float | None = None) -> OrbitGradient:
        """The gradient from the forward sensitivities along the orbit's segments (no adjoint for
        this orbit or this extremum: ``why``); ``value`` and ``t`` as found here, else theirs."""
        fw = orbit_sensitivity(model, omega, list(pb.names), variant, eps, values, z0=orbit.z0, options=options,
                               **{a: keywords[a] for a in ("system_file", "order", "n_periods", "rel_step")
                                  if a in keywords})  # fmt: skip
        missing = fw.not_differentiable.get(objective)
        if missing is not None:
            raise NotDifferentiableError(f"{who}: {objective}: {missing}") from None
        name, _, tg = objective.rpartition("_")
        return OrbitGradient(
            omega=float(omega),
            variant=variant if isinstance(variant, str) else ",".join(variant),
            objective=str(objective),
            value=float(fw.values[objective]) if value is None else value,
            t=float(fw.values[f"{name}_t_{tg}"]) if t is None else t,
            params=pb.names,
            parameter_values=dict(pb.p0),
            gradient={p: float(fw.derivatives[p][objective]) for p in pb.names},
            adjoint=np.full(n, np.nan),
            orbit=orbit,
            notes=(
                f"gradient: {why}: taken from the forward sensitivities (orbit_sensitivity), not the adjoint",
                *fw.notes[1:2],
            ),  # fmt: skip
        )

    try:
        # (the shooting's own last run where it has one: the same run to the bit; else one run)
        # (the orbit recorded, with the extrema's places)
        run = base_run(rt, T, orbit.z0, options, k, who, extrema=(orbit.maxima, orbit.minima))
    except SlidingOrbitError as exc:  # (a sliding orbit of the discontinuous ROM)
        return forward_gradient(str(exc))
    kinds, s_ev = run.raw_events[3], np.asarray(run.raw_events[2], dtype=np.int64)
    crossed = set(s_ev[kinds == _KIND_CROSSING].tolist())
    if all(j in crossed for j in range(rt.n_surfaces)):
        _check_grazing(rt, run, None, q, rt.n_surfaces)
    else:
        watch = run_exact(augmented_model(rt, []), 0.0, T, orbit.z0, options.method, max_events, False, False, who,
                          extrema_from=0.0)  # fmt: skip
        _check_grazing(rt, run, watch, q, rt.n_surfaces)
    vals, found_all = orbit_extrema(rt, run, T, k, orbit.z0, options.method, max_events, who, outputs=[i_out])
    found = found_all[i_out, rt.output_names[i_out], tag]
    if len(found) > 1:
        raise NotDifferentiableError(f"{who}: {objective} is reached at {len(found)} times: not differentiable")
    ext = found[0]
    corner = None
    if ext.kink:  # (a corner extremum at a crossing: it follows the crossing, dτ/dp)
        if np.count_nonzero(rt.jumps):
            return forward_gradient(
                f"{objective} is at a kink of the output (a crossing at t = {ext.t:.12g}) of a model with jump "
                "surfaces",
                float(vals[objective]),
                float(ext.t),
            )
        corner = _corner(rt, run, ext, i_out)
    if ext.jump:
        # (a one-sided extremum where the output jumps at a crossing of a jump surface: its value
        # follows the crossing, dτ/dp, which the forward sensitivities at the crossing give)
        return forward_gradient(
            f"{objective} is at a jump of the output (a crossing of a jump surface at t = {ext.t:.12g})",
            float(vals[objective]),
            float(ext.t),
        )
    t_star, r_star = ext.t, ext.region
    ph_star = rt.phi(t_star)
    pieces = _pieces(run, T, t_star, ext.z, rt)
    # the crossings of jump surfaces: the saltation matrix S at the start of a piece (f⁺ − f⁻ ≠ 0)
    salt = {sa.t: sa for sa in jump_saltations(rt, run, T).values()}
    # the monodromy based at t*: Φ_t* = Φ(t*, 0) Φ(kT, t*)
    # (from the regions' modal form where the engine has one, else one stacked exponential)
    regions = np.array([r for _a, _b, r, _z in pieces], dtype=np.int64)
    taus = np.array([b - a for a, b, _r, _z in pieces])
    E = _modal.state_exponentials(run.data, regions, taus)
    if E is None:
        E = scipy.linalg.expm(rt.M[regions] * taus[:, None, None])
    before, after = np.eye(n), np.eye(n)
    for (a, _b, _r, _z), e in zip(pieces, E):
        sa = salt.get(a)
        if a < t_star:
            before = e @ (before if sa is None else sa.S @ before)
        else:
            after = e @ (after if sa is None or a == t_star else sa.S @ after)
    # (t* at a crossing of a jump surface, where the output's rate vanishes on both sides: s(t*) is
    # taken after the crossing, s⁺, so the saltation there closes Φ(t*, 0); L s⁻ = L s⁺ as L f± = 0)
    at_star = salt.get(t_star)
    if at_star is not None:
        before = at_star.S @ before
    scale = max(1.0, float(np.max(np.abs(orbit.monodromy))))
    if float(np.max(np.abs(after @ before - orbit.monodromy))) > 1e-9 * scale:
        raise ConvergenceError(
            f"{who}: the product of the regions' exponentials along the orbit is not the shooting's monodromy: the "
            "switching is not resolved"
        )
    A = np.eye(n) - before @ after
    ell = rt.L[r_star][i_out]
    if corner is not None:  # (at a corner: ℓ − c S_z[j], see _corner)
        ell = ell - corner[1] * rt.S_z[corner[0]]
    if np.linalg.cond(A) > 1e12:
        raise NotDifferentiableError(
            f"{who}: I − Φ is singular to working precision (cond {np.linalg.cond(A):.3g}: a Floquet multiplier 1, "
            "a fold); the orbit is not a differentiable function of the parameters there"
        )
    mu = np.linalg.solve(A.T, ell)
    # the backward pass: from t* down to 0, then from kT down to t*
    order_back = [c for c in range(len(pieces)) if pieces[c][0] < t_star][::-1]
    order_back += [c for c in range(len(pieces)) if pieces[c][0] >= t_star][::-1]
    nz = n + rt.n_basis
    W: dict[int, np.ndarray] = {}
    # per jump crossing: λ(τ⁺)ᵀ (f⁺ − f⁻)/ṡ⁻, the weight of ∂s_j/∂p in the sensitivity's jump
    jump_w: list[tuple[float, _Saltation]] = []
    lam = mu.copy()
    if at_star is not None:
        jump_w.append((float(lam @ (at_star.f_plus - at_star.f_minus)) / at_star.rate, at_star))
        lam = at_star.S.T @ lam
    lam_end = np.empty((len(pieces), n))  # λ at each piece's end
    for c in order_back:
        a = pieces[c][0]
        lam_end[c] = lam
        lam = E[c].T @ lam
        sa = salt.get(a)
        if sa is not None and a != t_star:  # (backwards through the crossing: λ⁻ = Sᵀ λ⁺)
            jump_w.append((float(lam @ (sa.f_plus - sa.f_minus)) / sa.rate, sa))
            lam = sa.S.T @ lam
    # W_r: every piece's ∫ (z, φ) λᵀ dt, modal where the regions are, else the Van Loan exponential
    Z = np.stack([za for _a, _b, _r, za in pieces])
    Y = _modal.adjoint_integrals(run.data, *_modal.forcing_modes(rt.omega, rt.n_harmonics), regions, taus, Z, lam_end)
    if Y is None:
        C = np.zeros((len(pieces), nz + n, nz + n))
        for c, r in enumerate(regions):
            C[c, :nz, :nz] = rt.augmented(int(r))
            C[c, :nz, nz:] = np.outer(Z[c], lam_end[c])
            C[c, nz:, nz:] = rt.M[r]
        Y = scipy.linalg.expm(C * taus[:, None, None])[:, :nz, nz:]
    for c, r in enumerate(regions.tolist()):
        W[r] = W.get(r, 0.0) + Y[c]
    if not np.allclose(mu - lam, ell, rtol=1e-8, atol=1e-10 * max(1.0, float(np.max(np.abs(mu))))):
        raise ConvergenceError(f"{who}: the adjoint is not periodic: the orbit or its switching is not resolved")
    r_max = max(max(W), r_star) + 1
    grad: dict[str, float] = {}
    used: list[RuntimeDerivative] = []
    for name, dv in zip(pb.names, array_derivatives(pb, pb.names, rt, rel_step)):
        used.append(dv)
        d = dv.rows(0, r_max)
        tot = float(d["L"][r_star][i_out] @ ext.z + d["K"][r_star][i_out] @ ph_star)
        for r, w in W.items():
            tot += float(np.sum(np.concatenate([d["M"][r], d["N"][r]], axis=1) * w.T))
        for wj, sa in jump_w:
            tot += wj * float(dv.dS_z[sa.j] @ sa.z + dv.dS_phi[sa.j] @ sa.phi)
        if corner is not None:
            j_corner, rate_ratio = corner
            tot -= rate_ratio * float(dv.dS_z[j_corner] @ ext.z + dv.dS_phi[j_corner] @ ph_star)
        grad[name] = tot
    notes = (
        "gradient: the adjoint of the period map (one backward pass along the orbit, Van Loan exponentials per piece), "
        + (
            "the envelope formula at the extremum"
            if corner is None
            else f"the extremum at a kink of the output (a crossing of {rt.surface_names[corner[0]]} at t = "
            f"{ext.t:.12g}) following the crossing: ℓ = L_rᵀ e_i − (ȯ/ṡ_j) S_z[j]ᵀ"
        ),
        derivative_note(used, rel_step),
    )
    return OrbitGradient(
        omega=float(omega),
        variant=variant if isinstance(variant, str) else ",".join(variant),
        objective=str(objective),
        value=float(vals[f"{rt.output_names[i_out]}_{tag}"]),
        t=float(t_star),
        params=pb.names,
        parameter_values=dict(pb.p0),
        gradient=grad,
        adjoint=mu,
        orbit=with_run(orbit, run),
        notes=notes,
    )
