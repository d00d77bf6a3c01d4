"""Shipped systems with several piecewise-linear elements, as :class:`~pwlreduce.system.hinge.HingeSystem`\\ s.

* :func:`half_car` — body heave and pitch, two wheels, a bilinear damper at each wheel, the rear
  road input delayed by wheelbase/speed;
* :func:`full_car` — heave, pitch and roll, four wheels, four bilinear dampers (16 regions);
* :func:`clearance` — the oscillator of Sect. 5 with a symmetric clearance (gap δ) instead of
  the one-sided spring (three regions, two parallel hyperplanes with offsets).

The vehicles are the paper's quarter car (Sect. 2, Eqs. 1–6) at every wheel: wheel i of static
body share ρ_i M (the part of the body mass the axle or corner carries) has mass ε μ_i ρ_i M, a
suspension spring k_i, a bilinear damper c_i± (c⁺ for a positive relative velocity of body corner
and wheel, Eq. 3) and a tyre spring κ_i k_i / ε to the road ε r_i(t).  ε is therefore the
wheel-to-body mass ratio and the suspension-to-tyre stiffness ratio at once (μ_i = κ_i = 1: both
exactly ε; a passenger car has about 0.1 for both).

Non-dimensionalisation: mass unit the body mass M, stiffness unit K0 = Σ_i k_i (the sum of the
suspension stiffnesses), time unit T = √(M / K0) (so the heave frequency on rigid tyres is 1),
lengths in metres.  Then Ω is the excitation frequency in units of 1/T, the damping enters as
d_i± = c_i± T / M = 2 ζ_i± √(s_i ρ_i) with s_i = k_i / K0 and the damping ratios ζ_i± (the
damper's c_i± = 2 ζ_i± √(k_i ρ_i M)), and the delay of the rear road input is τ = (L / v) / T.

A delay is exact: the rear input is a delayed part of the :class:`~pwlreduce.system.forcing.Forcing`,
r(t − τ) in the basis φ(t − τ) = D(Ωτ) φ(t) (both the cos and the sin terms, rotated by Ωτ).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from types import MappingProxyType
from typing import Any

import numpy as np

from .._util import is_complex, number_dtype, parameter_values
from ..errors import ParameterError
from ..system.forcing import Forcing
from ..system.hinge import Element, HingeSystem, clearance_elements
from ..system.polynomial import EpsPoly

__all__ = [
    "half_car",
    "full_car",
    "clearance",
    "HALF_CAR_DEFAULTS",
    "FULL_CAR_DEFAULTS",
    "CLEARANCE_DEFAULTS",
    "VEHICLE_EPS",
    "CLEARANCE_EPS",
]

#: default ε of the vehicles: a passenger car's wheel-to-body mass ratio
VEHICLE_EPS = 0.1
#: default ε of the clearance oscillator (that of Sect. 5, Eq. 59)
CLEARANCE_EPS = 0.01

#: half car (pitch-plane model; axle values): SI units, sorted by name
HALF_CAR_DEFAULTS: Mapping[str, float] = MappingProxyType(
    {
        "J": 2400.0,  # pitch inertia, kg m²
        "M": 1500.0,  # body mass, kg
        "R": 0.1,  # road amplitude: the road is ε R sin Ωt (Eq. 2), m
        "a": 1.2,  # CG to front axle, m
        "b": 1.5,  # CG to rear axle, m
        "k_f": 40000.0,  # front suspension stiffness (axle), N/m
        "k_r": 36000.0,  # rear suspension stiffness (axle), N/m
        "kappa_f": 1.0,  # tyre stiffness κ k / ε
        "kappa_r": 1.0,
        "mu_f": 1.0,  # wheel mass ε μ ρ M
        "mu_r": 1.0,
        "v": 20.0,  # speed, m/s
        "zeta_f_minus": 0.1,  # damping ratio in compression (y2 < 0)
        "zeta_f_plus": 0.3,  # damping ratio in rebound (y2 ≥ 0)
        "zeta_r_minus": 0.1,
        "zeta_r_plus": 0.3,
    }
)
#: full car (corner values; symmetric left/right): SI units, sorted by name
FULL_CAR_DEFAULTS: Mapping[str, float] = MappingProxyType(
    {
        "J_pitch": 2400.0,
        "J_roll": 550.0,
        "M": 1500.0,
        "R": 0.1,
        "a": 1.2,
        "b": 1.5,
        "k_f": 20000.0,  # per corner
        "k_r": 18000.0,
        "kappa_f": 1.0,
        "kappa_r": 1.0,
        "lr_phase": 0.5,  # phase lag of the right track's road input, rad
        "lr_ratio": 1.0,  # amplitude of the right track's road input relative to the left
        "mu_f": 1.0,
        "mu_r": 1.0,
        "track_f": 1.5,  # m
        "track_r": 1.5,
        "v": 20.0,
        "zeta_f_minus": 0.1,
        "zeta_f_plus": 0.3,
        "zeta_r_minus": 0.1,
        "zeta_r_plus": 0.3,
    }
)
#: the clearance oscillator (dimensionless, Eq. 59): k_s = k⁺ = k, k_c = k⁻ − k⁺ = k
CLEARANCE_DEFAULTS: Mapping[str, float] = MappingProxyType(
    {"R": 1.0, "c": 0.1, "gap": 1.0, "k": 1.0, "k_c": 1.0, "k_s": 1.0, "m": 1.0}
)

_POSITIVE_VEHICLE = {
    "M": "mass",
    "J": "moment of inertia",
    "J_pitch": "moment of inertia",
    "J_roll": "moment of inertia",
    "a": "distance",
    "b": "distance",
    "track_f": "track width",
    "track_r": "track width",
    "k_f": "stiffness",
    "k_r": "stiffness",
    "kappa_f": "stiffness ratio",
    "kappa_r": "stiffness ratio",
    "mu_f": "mass ratio",
    "mu_r": "mass ratio",
    "v": "speed",
    "lr_ratio": "amplitude ratio",
}
_POSITIVE_CLEARANCE = {"m": "mass", "k": "stiffness", "gap": "clearance (half-width δ)"}


def _check_bilinear(model: str, p: Mapping[str, float]) -> None:
    """Each axle's dampers must switch: ζ⁺ = ζ⁻ would make an element of zero gain."""
    for axle, where in (("f", "front"), ("r", "rear")):
        plus, minus = p[f"zeta_{axle}_plus"], p[f"zeta_{axle}_minus"]
        if plus == minus:
            raise ParameterError(
                f"parameters 'zeta_{axle}_plus' and 'zeta_{axle}_minus' of model '{model}' are equal ({plus:g}): "
                f"the {where} dampers would be linear, not bilinear; give two different damping ratios "
                f"(a ratio zeta_{axle}_plus/zeta_{axle}_minus ≠ 1)"
            )


# -- the delayed road input ------------------------------------------------------------------------
def _road_forcing(n: int, rows, gains, amps, phases, delays) -> Forcing:
    """−gain_i · amp_i sin(Ω(t − τ_i) − ψ_i) in state row_i: one delayed part per distinct delay.

    A complex delay τ = τ₀ + iδ (a builder's complex step, δ ≈ 1e-30 τ') is the real delay τ₀ with
    the first-order term of the shift in its Ω¹ coefficient: sin(x − iΩδ) = sin x − iΩδ cos x + O(δ²),
    x = Ω(t − τ₀) − ψ, exact for the complex step (the Forcing's delays are real).
    """
    cplx = any(is_complex(tau) for tau in delays)
    shape = (1, 2 if cplx else 1, n, 3)
    dtype = np.complex128 if cplx else number_dtype(gains)
    parts: dict[float, np.ndarray] = {}
    for row, g, amp, psi, tau in zip(rows, gains, amps, phases, delays):
        t0, delta = (complex(tau).real, complex(tau).imag) if is_complex(tau) else (float(tau), 0.0)
        c = parts.setdefault(t0, np.zeros(shape, dtype=dtype))
        # sin(Ωt' − ψ) = cos ψ sin Ωt' − sin ψ cos Ωt', t' = t − τ
        c[0, 0, row, 2] += -g * amp * math.cos(psi)
        c[0, 0, row, 1] += g * amp * math.sin(psi)
        if delta:
            # + iδ Ω g amp cos x, cos x = cos ψ cos Ωt' + sin ψ sin Ωt' (g's real part: δ Im g is of
            # the step's second order, and would give the term a real part the real build has not)
            gr = float(np.real(g))
            c[0, 1, row, 1] += 1j * delta * gr * amp * math.cos(psi)
            c[0, 1, row, 2] += 1j * delta * gr * amp * math.sin(psi)
    base = parts.pop(0.0, np.zeros(shape, dtype=dtype))
    return Forcing(base, tuple(sorted(parts.items())))


def _div(a, b):
    """a / b; for complex operands a complex step's first order, ar/br + i (ai br − ar bi)/br²
    (exact to O(h²) = 1e-60 relative), so that the real part is the real quotient to the bit
    (numpy's and Python's complex divisions multiply by a rounded reciprocal)."""
    if not (is_complex(a) or is_complex(b)):
        return a / b
    ar, ai, br, bi = np.real(a), np.imag(a), np.real(b), np.imag(b)
    return ar / br + 1j * ((ai * br - ar * bi) / (br * br))


def _sqrt(x):
    """√x; for a complex x (a complex step) √xr + i xi / (2√xr), the real part the real root's."""
    if not is_complex(x):
        return np.sqrt(x)
    r = np.sqrt(np.real(x))
    return r + 1j * (np.imag(x) / (2.0 * r))


def _mm(a, b) -> np.ndarray:
    """a @ b; for complex operands (a complex step) by real and imaginary parts to first order in
    the step, ar br + i (ar bi + ai br), so that the real part is the real product's to the bit (a
    complex BLAS sums in another order, and the pitch couplings s_f a − s_r b cancel; the second
    order ai bi, 1e-60 relative, would move a cancelled 0 off it)."""
    a, b = np.asarray(a), np.asarray(b)
    ca, cb = a.dtype.kind == "c", b.dtype.kind == "c"
    if not (ca or cb):
        return a @ b
    ar, br = a.real, b.real
    if ca and cb:
        im = ar @ b.imag + a.imag @ br
    else:
        im = ar @ b.imag if cb else a.imag @ br
    return ar @ br + 1j * im


# -- a rigid body on quarter cars ------------------------------------------------------------------
def _vehicle(eps, name, params, P, inv_inertia, share, k, zeta_plus, zeta_minus, mu, kappa, road):
    """The hinge system of a rigid body (dofs q, corner displacements P q) on quarter cars.

    Dimensionless (mass unit M, stiffness unit K0 = Σ k, lengths in m).  Per corner i, with the
    suspension force F_i = s_i (P_i q − ε y_i1) + d_i y_i2 (d_i = d_i⁻ + (d_i⁺ − d_i⁻)·[y_i2 ≥ 0]):

        q'' = −M⁻¹ Pᵀ F,   ε y_i1' = P_i q' − y_i2,
        ε y_i2' = −ε (G F)_i − (F_i − κ_i s_i (y_i1 − r_i(t))) / w_i,   G = P M⁻¹ Pᵀ, w_i = μ_i ρ_i.

    ``road``: (amplitudes, phases, delays) per corner; the road at corner i is ε r_i(t) with
    r_i = R amp_i sin(Ω(t − τ_i) − ψ_i).
    """
    # (float; complex for a complex step in one of the parameters: numpy's own type of each list)
    P, inv_inertia, share, k, zeta_plus, zeta_minus, mu, kappa = (
        np.asarray(x) for x in (P, inv_inertia, share, k, zeta_plus, zeta_minus, mu, kappa)
    )
    dt = number_dtype(P, inv_inertia, share, k, zeta_plus, zeta_minus, mu, kappa)
    nc, nq = P.shape
    s_idx, f_idx = 2 * nq, 2 * nc
    n = s_idx + f_idx
    Minv = np.diag(inv_inertia)
    G = _mm(_mm(P, Minv), P.T)
    K0 = np.sum(k) if is_complex(k) else float(np.sum(k))
    s = _div(np.asarray(k, dtype=number_dtype(k)), K0)
    rho = np.asarray(share, dtype=number_dtype(share))
    d_plus = 2.0 * np.asarray(zeta_plus) * _sqrt(s * rho)
    d_minus = 2.0 * np.asarray(zeta_minus) * _sqrt(s * rho)
    w = np.asarray(mu, dtype=number_dtype(mu)) * rho
    kap = np.asarray(kappa, dtype=number_dtype(kappa))
    disp, vel = 2 * np.arange(nq), 2 * np.arange(nq) + 1
    y1, y2 = s_idx + 2 * np.arange(nc), s_idx + 2 * np.arange(nc) + 1
    # F = (Φ0 + ε Φ1) z, with the dampers in compression (d⁻): the linear part K = K⁻
    Phi = np.zeros((2, nc, n), dtype=dt)
    Phi[0][:, disp] = s[:, None] * P
    Phi[0][np.arange(nc), y2] = d_minus
    Phi[1][np.arange(nc), y1] = -s
    Kc = np.zeros((3, n, n), dtype=dt)
    Kc[0, disp, vel] = 1.0
    ForceToVel = -_mm(Minv, P.T)  # (nq, nc): q'' per unit F_i
    for deg in (0, 1):
        Kc[deg, vel] = _mm(ForceToVel, Phi[deg])
    Kc[0][y1[:, None], vel[None, :]] = P
    Kc[0, y1, y2] = -1.0
    Kc[0, y2] = -_div(Phi[0], w[:, None])
    Kc[0, y2, y1] += _div(kap * s, w)
    Kc[1, y2] = -_mm(G, Phi[0]) - _div(Phi[1], w[:, None])
    Kc[2, y2] = -_mm(G, Phi[1])
    elements = []
    for i in range(nc):
        normal = np.zeros(n)
        normal[y2[i]] = 1.0
        gain = np.zeros((2, n), dtype=dt)
        gain[0, vel] = ForceToVel[:, i]
        gain[0, y2[i]] = _div(-1.0, w[i])
        gain[1, y2] = -G[:, i]
        elements.append(Element(f"damper{i + 1}", normal, (d_plus[i] - d_minus[i]) * gain))
    amps, phases, delays = road
    forcing = _road_forcing(n, y2, _div(kap * s, w) * params["R"], amps, phases, delays)
    names = tuple(f"x{i + 1}" for i in range(s_idx)) + tuple(f"y{i + 1}" for i in range(f_idx))
    return HingeSystem(s_idx, EpsPoly(Kc), tuple(elements), forcing, eps, names, dict(params), name)


def _time_unit(M: float, K0: float) -> float:
    r = _div(M, K0)
    return complex(_sqrt(r)) if isinstance(r, complex) else math.sqrt(r)  # type: ignore[return-value]


def half_car(eps: float = VEHICLE_EPS, **params: float) -> HingeSystem:
    """The half car (pitch-plane model) with a bilinear damper at each axle, in hinge form.

    A rigid body (mass M, pitch inertia J; CG a behind the front and b ahead of the rear axle,
    wheelbase L = a + b) on two quarter cars of Sect. 2 (the front carries ρ_f = b/L of the body,
    the rear ρ_r = a/L).  Body heave X and pitch θ (nose up): the axles are at X_f = X + a θ and
    X_r = X − b θ.  Per axle i ∈ {f, r}: suspension spring k_i, bilinear damper c_i± =
    2 ζ_i± √(k_i ρ_i M) acting on the relative velocity Ẋ_i − ż_i (c⁺ for ≥ 0, i.e. rebound, Eq. 3),
    wheel mass ε μ_i ρ_i M, tyre spring κ_i k_i / ε to the road ε r_i(t); r_f = R sin Ωt and the
    rear input is the front one delayed by L / v: r_r(t) = r_f(t − τ).  Dimensionless as in the
    module docstring (mass M, stiffness k_f + k_r, time T = √(M / (k_f + k_r)), metres).

    States (slow, Eq. 4 per dof): x1 = X, x2 = X', x3 = θ, x4 = θ'; fast (Eq. 4 per wheel):
    ε y1 = z_f, y2 = X_f' − z_f', ε y3 = z_r, y4 = X_r' − z_r'.  Elements ``damper1`` (front,
    switching y2 = 0) and ``damper2`` (rear, y4 = 0); four regions.

    Parameters
    ----------
    eps : float
        ε: the wheel-to-body mass ratio and the suspension-to-tyre stiffness ratio (default 0.1).
    **params : float
        Overrides of :data:`HALF_CAR_DEFAULTS`: ``M`` (kg), ``J`` (kg m²), ``a``, ``b`` (m),
        ``k_f``, ``k_r`` (N/m per axle), ``zeta_f_plus``, ``zeta_f_minus``, ``zeta_r_plus``,
        ``zeta_r_minus`` (damping ratios), ``mu_f``, ``mu_r``, ``kappa_f``, ``kappa_r``, ``v``
        (m/s), ``R`` (m).

    Returns
    -------
    HingeSystem
        8 states (4 slow), 2 elements; ``params`` holds the values used.

    Raises
    ------
    ParameterError
        For an unknown name, a value that is not a finite number, a non-positive mass, inertia,
        distance, stiffness, speed or ratio, or equal rebound and compression damping ratios
        (ζ⁺ = ζ⁻: a linear damper).
    """
    p = parameter_values("half-car", dict(HALF_CAR_DEFAULTS), params, _POSITIVE_VEHICLE)
    _check_bilinear("half-car", p)
    M, L = p["M"], p["a"] + p["b"]
    K0 = p["k_f"] + p["k_r"]
    tau = _div(_div(L, p["v"]), _time_unit(M, K0))
    return _vehicle(
        eps,
        "half-car",
        p,
        P=[[1.0, p["a"]], [1.0, -p["b"]]],
        inv_inertia=[1.0, _div(M, p["J"])],
        share=[_div(p["b"], L), _div(p["a"], L)],
        k=[p["k_f"], p["k_r"]],
        zeta_plus=[p["zeta_f_plus"], p["zeta_r_plus"]],
        zeta_minus=[p["zeta_f_minus"], p["zeta_r_minus"]],
        mu=[p["mu_f"], p["mu_r"]],
        kappa=[p["kappa_f"], p["kappa_r"]],
        road=([1.0, 1.0], [0.0, 0.0], [0.0, tau]),
    )


def full_car(eps: float = VEHICLE_EPS, **params: float) -> HingeSystem:
    """The full car with a bilinear damper at each of its four corners, in hinge form (16 regions).

    A rigid body (mass M, pitch and roll inertias J_pitch, J_roll; CG a behind the front and b
    ahead of the rear axle, L = a + b; track widths t_f, t_r) on four quarter cars of Sect. 2:
    front-left, front-right, rear-left, rear-right, at X_i = X + e_i θ + l_i φ with e = (a, a, −b,
    −b), l = (t_f/2, −t_f/2, t_r/2, −t_r/2) (θ nose up, φ left side up).  The front corners carry
    ρ = b/(2L) of the body each, the rear ones a/(2L).  Per corner: spring k_f or k_r, damper
    c± = 2 ζ± √(k ρ M) on Ẋ_i − ż_i (Eq. 3), wheel ε μ ρ M, tyre κ k / ε to the road ε r_i(t):
    r_FL = R sin Ωt, the right track ``lr_ratio`` · R sin(Ωt − ``lr_phase``), the rear inputs
    those of the front delayed by L / v.  Dimensionless as in the module docstring (stiffness unit
    the sum of the four corner stiffnesses).

    States: x1 = X, x2 = X', x3 = θ, x4 = θ', x5 = φ, x6 = φ' (slow); per corner c = 1..4 (FL, FR,
    RL, RR) ε y_{2c−1} = z_c, y_{2c} = X_c' − z_c' (fast).  Elements ``damper1`` … ``damper4``.

    Parameters
    ----------
    eps : float
        ε: the wheel-to-body mass ratio and the suspension-to-tyre stiffness ratio (default 0.1).
    **params : float
        Overrides of :data:`FULL_CAR_DEFAULTS` (as for :func:`half_car`, per corner, plus
        ``J_pitch``, ``J_roll``, ``track_f``, ``track_r``, ``lr_phase`` (rad), ``lr_ratio``).

    Returns
    -------
    HingeSystem
        14 states (6 slow), 4 elements.

    Raises
    ------
    ParameterError
        As for :func:`half_car`.
    """
    p = parameter_values("full-car", dict(FULL_CAR_DEFAULTS), params, _POSITIVE_VEHICLE)
    _check_bilinear("full-car", p)
    M, a, b = p["M"], p["a"], p["b"]
    L = a + b
    K0 = 2.0 * (p["k_f"] + p["k_r"])
    tau = _div(_div(L, p["v"]), _time_unit(M, K0))
    wf, wr = p["track_f"] / 2.0, p["track_r"] / 2.0
    lr, psi = p["lr_ratio"], p["lr_phase"]
    return _vehicle(
        eps,
        "full-car",
        p,
        P=[[1.0, a, wf], [1.0, a, -wf], [1.0, -b, wr], [1.0, -b, -wr]],
        inv_inertia=[1.0, _div(M, p["J_pitch"]), _div(M, p["J_roll"])],
        share=[_div(b, 2 * L)] * 2 + [_div(a, 2 * L)] * 2,
        k=[p["k_f"]] * 2 + [p["k_r"]] * 2,
        zeta_plus=[p["zeta_f_plus"]] * 2 + [p["zeta_r_plus"]] * 2,
        zeta_minus=[p["zeta_f_minus"]] * 2 + [p["zeta_r_minus"]] * 2,
        mu=[p["mu_f"]] * 2 + [p["mu_r"]] * 2,
        kappa=[p["kappa_f"]] * 2 + [p["kappa_r"]] * 2,
        road=([1.0, lr, 1.0, lr], [0.0, psi, 0.0, psi], [0.0, 0.0, tau, tau]),
    )


def clearance(eps: float = CLEARANCE_EPS, **params: float) -> HingeSystem:
    """The oscillator of Sect. 5 with a symmetric clearance instead of the one-sided spring.

    Eqs. (43)–(45) with the suspension force k± x1 of Eq. (46) replaced by a linear spring k_s
    (k⁺ of Eq. 46) and a spring k_c (k⁻ − k⁺ of Eq. 46) behind a clearance of half-width δ
    (``gap``): k_s x1 + k_c dz(x1), dz(s) = max(0, s − δ) − max(0, −s − δ).  With the defaults
    (Eq. 59) the stiffness is k for |x1| < δ and 2k outside.  States (Eq. 43): x1 = x − z (the
    spring's elongation), x2 = ẋ (slow), ε y1 = z − r, y2 = ż (fast); road r(t) = R sin Ωt, tyre
    k/ε, wheel mass ε m::

        x1' = x2 − y2,   x2' = −(k_s x1 + k_c dz(x1))/m − (c/m)(x2 − y2),
        ε y1' = y2 − R Ω cos Ωt,   ε y2' = (k_s x1 + k_c dz(x1))/m + (c/m)(x2 − y2) − (k/m) y1.

    Elements ``gap+`` (x1 − δ ≥ 0) and ``gap-`` (−x1 − δ ≥ 0), parallel with offsets; three
    regions ``--`` (inside the gap), ``+-`` and ``-+``.

    Parameters
    ----------
    eps : float
        ε: the wheel-to-body mass ratio and the suspension-to-tyre stiffness ratio (default 0.01).
    **params : float
        Overrides of :data:`CLEARANCE_DEFAULTS`: ``m``, ``k``, ``R`` (1), ``c`` (0.1), ``k_s``
        (1), ``k_c`` (1), ``gap`` (δ = 1, the order of the response amplitude at resonance, so
        that the frequency response passes from the soft to the stiff branch).

    Returns
    -------
    HingeSystem
        4 states (2 slow), 2 elements, 3 regions.

    Raises
    ------
    ParameterError
        For an unknown name, a non-finite value, or m, k or gap ≤ 0.
    ElementError
        For k_c = 0 (no clearance spring).
    """
    p = parameter_values("clearance", dict(CLEARANCE_DEFAULTS), params, _POSITIVE_CLEARANCE)
    inv_m = 1.0 / p["m"]
    cm, km, sm = p["c"] * inv_m, p["k"] * inv_m, p["k_s"] * inv_m
    K = np.array([[0, 1, 0, -1], [-sm, -cm, 0, cm], [0, 0, 0, 1], [sm, cm, -km, -cm]], dtype=number_dtype(sm, cm, km))
    gain = p["k_c"] * inv_m * np.array([0.0, -1.0, 0.0, 1.0])
    elements = clearance_elements("gap", [1.0, 0.0, 0.0, 0.0], gain, p["gap"])
    coef = np.zeros((1, 2, 4, 3), dtype=number_dtype(p["R"]))
    coef[0, 1, 2, 1] = -p["R"]  # −ṙ = −R Ω cos Ωt in row y1
    names = ("x1", "x2", "y1", "y2")
    return HingeSystem(2, EpsPoly(K[None]), elements, Forcing(coef), eps, names, p, "clearance")


def half_car_from_values(eps: float, values: Mapping[str, Any] | None = None) -> HingeSystem:
    """:func:`half_car` with the parameters as a mapping (the registry's numeric builder)."""
    return half_car(eps, **dict(values or {}))


def full_car_from_values(eps: float, values: Mapping[str, Any] | None = None) -> HingeSystem:
    """:func:`full_car` with the parameters as a mapping (the registry's numeric builder)."""
    return full_car(eps, **dict(values or {}))


def clearance_from_values(eps: float, values: Mapping[str, Any] | None = None) -> HingeSystem:
    """:func:`clearance` with the parameters as a mapping (the registry's numeric builder)."""
    return clearance(eps, **dict(values or {}))
