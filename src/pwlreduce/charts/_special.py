"""Sensitivities of the location of a continuation's special points (fold, period doubling, grazing).

A special point of the period-k branch in Ω is a solution x = (z, Ω) of the minimally augmented
system of :func:`pwlreduce.charts.chart` at fixed parameters p,

    H(x, p) = (F(z, Ω, p) − z,  g(z, Ω, p)) = 0,

with F the exact k-period map and g its test function: for a period doubling (fold) the
bordered-system value of Φ + I (Φ − I), [[Φ ± I, b], [cᵀ, 0]] (v, g) = (0, 1), zero exactly where
Φ ± I is singular; for a grazing the extremum over the orbit of the grazed surface's switching
function.  By the implicit function theorem

    dx/dp = −(∂H/∂x)⁻¹ ∂H/∂p,   ∂H/∂x = [[Φ − I, ∂F/∂Ω], [∂g/∂z, ∂g/∂Ω]],  ∂H/∂p = [∂F/∂p; ∂g/∂p],

so dΩ*/dp is its last entry (dz*/dp the others).

Every entry is closed form through one engine run of the forward sensitivity system
(:func:`~pwlreduce.sensitivity.augmented_model`) from (z*, [I, 0, 0]) over kT, with the directions
z₀ (unit initial sensitivities, no array derivatives), Ω (at fixed phase,
:class:`~pwlreduce.sensitivity.OmegaDerivative`) and the parameters:

* ∂F/∂z = Φ, ∂F/∂Ω, ∂F/∂p: the sensitivities at kT;
* ∂g/∂u for a period doubling or a fold: with Bᵀ (w, γ) = (0, 1), ∂g/∂u = −wᵀ (∂Φ/∂u) v, where
  ∂Φ/∂u is the closed-form derivative of the monodromy (the Fréchet derivatives of the regions'
  exponentials along the orbit with the crossing times' derivatives, as for the Floquet
  multipliers' derivatives of :func:`~pwlreduce.sensitivity.orbit_sensitivity`);
* ∂g/∂u for a grazing: the envelope formula of the switching function's extremum at its time t*,
  S_z[j] s_u(t*) + S_z'[j] z(t*) + S_phi'[j] φ(t*).

Exact to round-off given the runtime arrays' derivatives (a complex step for a built-in model or a
system file, full model or tabled ROM, Richardson differences of the arrays otherwise; the arrays' own Ω-dependence by differences of the
runtime forms).  The chart's own corrector (whose g row is forward differences) locates the point;
here it is corrected again with the exact Jacobian to ``tol``.

At a grazing the period map is not smooth on the crossing side: for a continuous field the
orbit's excursion across the surface changes F by O(|g|^{3/2}) and its Jacobian by O(|g|^{1/2}).
The derivatives are those of the smooth (non-crossing) side, evaluated on the no-crossing side at
Ω* + δ and Ω* + 2δ (δ = ``graze_step`` Ω*, the orbit there followed by Newton) and extrapolated
linearly to Ω* (error O(δ²)): a **difference** in Ω of exact Jacobians, said in the notes.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import scipy.linalg

from .._util import single_blas
from ..engine.exact import run_exact
from ..errors import ConvergenceError, NotDifferentiableError, ParameterError
from ..periodic import solve_small
from ..sensitivity._orbit import (
    AUGMENTED_COND_MAX,
    OMEGA_NAMES,
    OmegaDerivative,
    _crossing_time_derivatives,
    _monodromy_derivative,
    _params,
    _Problem,
    _segments,
    array_derivatives,
    augmented_model,
    derivative_note,
    orbit_extrema,
)

__all__ = ["SpecialPointSensitivity", "special_point_sensitivity"]

#: the located point's tolerance (the residual of F − z relative to max(1, |z|), and |g|)
SPECIAL_TOL = 1e-13


class _ZeroDerivative:
    """The direction of an initial state component: no array derivative (a :class:`RuntimeDerivative`
    interface with zeros)."""

    def __init__(self, rt, name: str):
        self.name, self.rt = name, rt
        self.dS_z = np.zeros_like(rt.S_z)
        self.dS_phi = np.zeros_like(rt.S_phi)

    def rows(self, r0: int, r1: int) -> dict:
        rt = self.rt
        rt.sync_regions()
        k = r1 - r0
        return {
            "M": np.zeros((k, rt.n_states, rt.n_states)),
            "N": np.zeros((k, rt.n_states, rt.n_basis)),
            "L": np.zeros((k, len(rt.output_names), rt.n_states)),
            "K": np.zeros((k, len(rt.output_names), rt.n_basis)),
        }


@dataclass(frozen=True, eq=False)
class SpecialPointSensitivity:
    """The location of a special point of the branch in Ω and its derivatives in parameters.

    Attributes
    ----------
    kind : str
        ``pd``, ``fold`` or ``grazing``.
    omega : float
        Ω* at the base parameters.
    z0 : ndarray, shape (n,)
        The orbit's state at t = 0 there.
    surface : str or None
        The grazed surface (a grazing).
    params : tuple of str
    parameter_values : dict of str to float
    derivatives : dict of str to float
        dΩ*/dp per parameter.
    state_derivatives : dict of str to ndarray, shape (n,)
        dz*/dp.
    jacobian : ndarray, shape (n + 1, n + 1 + P)
        [∂H/∂(z, Ω), ∂H/∂p] at the point.
    residual : float
        max(|F − z| / max(1, |z|), |g|) at the located point.
    variant : str
    n_periods : int
    notes : tuple of str
    """

    kind: str
    omega: float
    z0: np.ndarray
    surface: str | None
    params: tuple[str, ...]
    parameter_values: dict[str, float]
    derivatives: dict[str, float]
    state_derivatives: dict[str, np.ndarray]
    jacobian: np.ndarray = field(repr=False)
    residual: float = math.nan
    variant: str = ""
    n_periods: int = 1
    notes: tuple[str, ...] = ()


def _jacobian(st, z, omega, pb: _Problem, names, rel_step):
    """[∂H/∂(z, Ω), ∂H/∂p] (n + 1, n + 1 + P) at (z, Ω) and (F − z, g) there, exact (see the module)."""
    curve, k = st.curve, st.k
    base = pb.base
    rt = base.runtime(float(omega))
    n = rt.n_states
    T = k * rt.period
    dirs: list[Any] = [_ZeroDerivative(rt, f"z{i}") for i in range(n)]  # (RuntimeDerivative's interface)
    dirs.append(OmegaDerivative(base, rt, rel_step))
    dirs.extend(array_derivatives(pb, names, rt, rel_step))
    P = len(dirs)
    aug = augmented_model(rt, dirs)
    w0 = np.zeros(n * (1 + P))
    w0[:n] = z
    for i in range(n):
        w0[n * (i + 1) + i] = 1.0
    method = st.fam.copts.method
    strategy = replace(method, cond_max=min(method.cond_max, AUGMENTED_COND_MAX))
    run = run_exact(aug, 0.0, T, w0, strategy, 1000 * k, False, True, "special_point_sensitivity", extrema_from=0.0)
    S = run.z_end[n:].reshape(P, n).T  # (n, P): [Φ, F_Ω, F_p]
    F = run.z_end[:n] - z
    J = np.zeros((n + 1, P))
    J[:n] = S
    J[:n, :n] -= np.eye(n)
    if curve.kind == "grazing":
        q, j = len(rt.output_names), curve.surface
        rt_g = augmented_model(rt, [])  # (the switching functions as outputs q + j)
        base_run = run_exact(
            rt_g, 0.0, T, z, method, 1000 * k, False, True, "special_point_sensitivity", extrema_from=0.0
        )
        sign = 1.0 if curve.which > 0 else -1.0
        tag = "max" if sign > 0 else "min"
        vals, found = orbit_extrema(
            rt_g, base_run, T, k, z, method, 1000 * k, "special_point_sensitivity", outputs=[q + j]
        )
        c = found[q + j, rt_g.output_names[q + j], tag][0]
        g = float(vals[f"{rt_g.output_names[q + j]}_{tag}"])
        # the augmented state at t* (the region's closed-form flow from its segment's start)
        i_seg = int(np.searchsorted(run.seg_t, c.t, side="right") - 1)
        t_a = float(run.seg_t[i_seg])
        W = scipy.linalg.expm(aug.augmented(int(run.seg_r[i_seg])) * (c.t - t_a)) @ np.concatenate(
            [run.seg_z[i_seg], aug.phi(t_a)]
        )
        zt, ph = W[:n], rt.phi(c.t)
        for a, dv in enumerate(dirs):
            J[n, a] = rt.S_z[j] @ W[n * (a + 1) : n * (a + 2)] + dv.dS_z[j] @ zt + dv.dS_phi[j] @ ph
    else:
        seg = _segments(run, T, n)
        Phi, dPhi = _monodromy_derivative(rt, seg, dirs, _crossing_time_derivatives(rt, seg, dirs))
        B = curve.bordered(Phi)
        e = np.zeros(n + 1)
        e[n] = 1.0
        vg = solve_small(B, e)
        wg = solve_small(B.T, e)
        v, g = vg[:n], float(vg[n])
        J[n] = -np.einsum("i,pij,j->p", wg[:n], dPhi, v)
    return J, F, g, dirs


def special_point_sensitivity(
    model, point, params: str | Sequence[str], variant="full", eps: float | None = None,
    values: Mapping[str, float] | None = None, *, system_file=None, order=1, n_periods: int = 1, options=None,
    rel_step: float = 1e-3, graze_step: float = 1e-6,
) -> SpecialPointSensitivity:  # fmt: skip
    """dΩ*/dp of a fold, period doubling or grazing of the period-k branch in Ω (see the module).

    Parameters
    ----------
    model : str or callable or (float, callable)
        As :func:`~pwlreduce.sensitivity.orbit_sensitivity`.
    point : (str, float)
        (kind, Ω0): the special point of that kind (``pd``, ``fold``, ``grazing``) nearest Ω0 of a
        one-parameter continuation over Ω0 ± ``options.omega_window`` (as :func:`pwlreduce.charts.chart`).
    params : str or sequence of str
        Model parameters or ``eps``.
    variant, eps, values, system_file, order, n_periods
        As :func:`~pwlreduce.sensitivity.orbit_sensitivity`.
    options : pwlreduce.charts.ChartOptions, optional
        The start point's search and the chart's corrector (to its ``tol``); the point is then
        corrected by Newton with the exact Jacobian to 1e-13.
    rel_step : float
        Step of the Richardson differences of the runtime arrays (relative).
    graze_step : float
        δ/Ω* of the no-crossing side's evaluations at a grazing.

    Returns
    -------
    SpecialPointSensitivity

    Raises
    ------
    ParameterError
        For a bad point, parameter or variant, or no special point of the kind near Ω0.
    NotDifferentiableError
        If ∂H/∂(z, Ω) is singular (a codimension-2 point: the special point is not a smooth
        function of p there).
    ConvergenceError
        If the point does not converge.
    """
    from ._chart import ChartOptions, _located

    names = _params(params)
    if any(p in OMEGA_NAMES for p in names):
        raise ParameterError("special_point_sensitivity: Ω is the special point's coordinate, not a parameter")
    opt = options or ChartOptions()
    who = "special_point_sensitivity"
    with single_blas():
        st = _located(model, point, names[0], variant, opt, n_periods, eps, values, system_file, order, who)
        known = dict(getattr(st.base.system, "params", {}) or {})
        p0 = {
            p: (st.eps if p in ("eps", "epsilon") else float(st.values.get(p, known.get(p, math.nan)))) for p in names
        }
        for p, v in p0.items():
            if not math.isfinite(v):
                raise ParameterError(
                    f"{who}: unknown parameter {p!r}; the parameters are eps, {', '.join(sorted(known))}"
                )
        full = isinstance(variant, str) and variant == "full"
        pb = _Problem(
            st.make, st.base, st.rt0, st.eps, st.values, names, p0, st.k,
            full and isinstance(model, str) and system_file is None,
        )  # fmt: skip
        n = st.n
        u = st.start.u.copy()
        z, om = u[:n].copy(), float(u[n])
        # Newton on H = 0 at fixed p with the exact Jacobian
        resid = math.inf
        for _ in range(8):
            J, F, g, dirs = _jacobian(st, z, om, pb, names, rel_step)
            resid = max(float(np.abs(F).max()) / max(1.0, float(np.abs(z).max())), abs(g))
            if resid <= SPECIAL_TOL:
                break
            dx = np.linalg.solve(J[:, : n + 1], -np.concatenate([F, [g]]))
            z, om = z + dx[:n], om + float(dx[n])
        if resid > 1e3 * SPECIAL_TOL:
            raise ConvergenceError(f"{who}: the {st.kind} point near Ω = {om:.12g} does not converge ({resid:.3g})")
        notes = [derivative_note(dirs[n:], rel_step)]
        if st.kind == "grazing":
            J = _graze_side(st, z, om, pb, names, rel_step, graze_step, J)
            notes.append(
                "grazing: the Jacobian of the smooth (no-crossing) side, exact at Ω* + δ and Ω* + 2δ "
                f"(δ = {graze_step:g} Ω*) and extrapolated linearly to Ω* (a difference in Ω, error O(δ²))"
            )
        A, Bp = J[:, : n + 1], J[:, n + 1 :]
        cond = np.linalg.cond(A)
        if not cond < 1e12:
            raise NotDifferentiableError(
                f"{who}: ∂H/∂(z, Ω) is singular at the {st.kind} point Ω = {om:.12g} (cond {cond:.3g}: a codimension-2 "
                "point): its location is not a differentiable function of the parameters there"
            )
        dx = -np.linalg.solve(A, Bp)
    notes.insert(
        0,
        "implicit function theorem on the minimally augmented system (F − z, g) = 0: ∂F/∂(z, Ω, p) and ∂g/∂(z, Ω, p) "
        "closed form through one forward-sensitivity run (monodromy derivative or envelope formula)",
    )
    return SpecialPointSensitivity(
        kind=st.kind,
        omega=om,
        z0=z,
        surface=None if st.surface < 0 else st.rt0.surface_names[st.surface],
        params=names,
        parameter_values=p0,
        derivatives={p: float(dx[n, i]) for i, p in enumerate(names)},
        state_derivatives={p: dx[:n, i].copy() for i, p in enumerate(names)},
        jacobian=J,
        residual=resid,
        variant=variant if isinstance(variant, str) else ",".join(variant),
        n_periods=st.k,
        notes=tuple(notes),
    )


def _graze_side(st, z, om, pb, names, rel_step, graze_step, J0):
    """The exact Jacobian on the no-crossing side at Ω* + δ, Ω* + 2δ, extrapolated to Ω*."""
    n = st.n
    g_om = J0[n, n]
    # the side where the switching function's extremum moves away from the surface: g's sign away from
    # crossing is that of the extremum kind (a maximum below the surface: g < 0 off it when which = +1)
    off = -1.0 if st.curve.which > 0 else 1.0
    step = math.copysign(graze_step * om, off * g_om)
    Js = []
    zz = z.copy()
    for m in (1, 2):
        w = om + m * step
        for _ in range(8):  # the orbit at w (Newton on F − z with Φ exact)
            J, F, _, _ = _jacobian(st, zz, w, pb, names, rel_step)
            if float(np.abs(F).max()) <= 1e-14 * max(1.0, float(np.abs(zz).max())):
                break
            zz = zz + np.linalg.solve(J[:n, :n], -F)
        Js.append(J)
    return 2 * Js[0] - Js[1]
