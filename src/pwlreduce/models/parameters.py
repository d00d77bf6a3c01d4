"""What each built-in model's parameters mean, and in which units (``pwlreduce models MODEL``).

The paper's models (``bilinear-damping``, ``bilinear-stiffness``, ``chain``, ``clearance``) are
dimensionless: masses in units of the body mass m, stiffnesses in units of the suspension
stiffness, time in units of √(m/k), so Ω is in rad per unit time and ``--t-end`` in time units.
The vehicles (``half-car``, ``full-car``) take SI parameters and are made dimensionless inside
(mass unit M, stiffness unit the sum of the suspension stiffnesses, time unit T = √(M/K0),
lengths in metres; :mod:`pwlreduce.models.vehicles`): their Ω is in units of 1/T.
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType

__all__ = ["PARAMETER_DOCS", "TIME_UNITS", "parameter_docs"]

_QUARTER_CAR = {
    "m": "body mass (the mass unit: 1)",
    "k": "stiffness unit: the tyre spring is k/ε (Eq. 1)",
    "R": "road amplitude: the road is ε R sin Ωt (Eq. 2; length unit)",
}
_VEHICLE = {
    "M": "body mass, kg (the mass unit)",
    "R": "road amplitude: the road is ε R sin Ωt, m",
    "a": "centre of gravity to the front axle, m",
    "b": "centre of gravity to the rear axle, m",
    "kappa_f": "front tyre stiffness as a multiple of the suspension's: κ k / ε (1: exactly k/ε)",
    "kappa_r": "rear tyre stiffness as a multiple of the suspension's: κ k / ε",
    "mu_f": "front wheel mass as a multiple of ε times the body share it carries: ε μ ρ M (1: exactly ε)",
    "mu_r": "rear wheel mass as a multiple of ε times the body share it carries: ε μ ρ M",
    "v": "forward speed, m/s (the rear road input lags the front by wheelbase/v)",
    "zeta_f_minus": "front damping ratio in compression (relative velocity < 0)",
    "zeta_f_plus": "front damping ratio in rebound (relative velocity ≥ 0)",
    "zeta_r_minus": "rear damping ratio in compression (relative velocity < 0)",
    "zeta_r_plus": "rear damping ratio in rebound (relative velocity ≥ 0)",
}

#: model → parameter → its meaning and unit
PARAMETER_DOCS: Mapping[str, Mapping[str, str]] = MappingProxyType(
    {
        "bilinear-damping": {
            **_QUARTER_CAR,
            "k": "suspension stiffness; the tyre spring is k/ε (Eq. 1)",
            "c_plus": "suspension damping in rebound, relative velocity x2 − y2 ≥ 0 (Eq. 3; dimensionless)",
            "c_minus": "suspension damping in compression, relative velocity x2 − y2 < 0 (Eq. 3; dimensionless)",
        },
        "bilinear-stiffness": {
            **_QUARTER_CAR,
            "c": "suspension damping (dimensionless)",
            "k_plus": "suspension stiffness for an elongation x1 ≥ 0 (Eq. 46; in units of k)",
            "k_minus": "suspension stiffness for an elongation x1 < 0 (Eq. 46; in units of k)",
        },
        "chain": {
            **_QUARTER_CAR,
            "n_slow": "number of bodies in series (slow degrees of freedom)",
            "n_fast": "number of wheels (fast degrees of freedom, ≤ n_slow), each of mass ε m on a tyre k/ε",
            "c": "damping of the linear dampers between bodies (dimensionless)",
            "c_plus": "bilinear damper in rebound (nonlinearity=damper; dimensionless)",
            "c_minus": "bilinear damper in compression (nonlinearity=damper; dimensionless)",
            "k_plus": "bilinear spring for a positive elongation (nonlinearity=spring; in units of k)",
            "k_minus": "bilinear spring for a negative elongation (nonlinearity=spring; in units of k)",
            "nonlinearity": "damper (a bilinear damper at a wheel) or spring (a bilinear spring at a link)",
            "at": "the wheel (damper) or link (spring) of the first element, 1-based",
            "n_elements": "number of bilinear elements, at places at, at + 1, …",
        },
        "clearance": {
            **_QUARTER_CAR,
            "c": "suspension damping (dimensionless)",
            "k_s": "linear suspension spring, everywhere (k⁺ of Eq. 46; in units of k)",
            "k_c": "spring engaged outside the clearance, |x1| > gap (k⁻ − k⁺ of Eq. 46; in units of k)",
            "gap": "half-width δ of the clearance in the elongation x1 (length unit)",
        },
        "half-car": {
            **_VEHICLE,
            "J": "pitch inertia of the body, kg m²",
            "k_f": "front suspension stiffness (axle), N/m",
            "k_r": "rear suspension stiffness (axle), N/m",
        },
        "full-car": {
            **_VEHICLE,
            "J_pitch": "pitch inertia of the body, kg m²",
            "J_roll": "roll inertia of the body, kg m²",
            "k_f": "front suspension stiffness (per corner), N/m",
            "k_r": "rear suspension stiffness (per corner), N/m",
            "lr_phase": "phase lag of the right track's road input behind the left's, rad",
            "lr_ratio": "amplitude of the right track's road input relative to the left's",
            "track_f": "front track width, m",
            "track_r": "rear track width, m",
        },
    }
)

#: model → what its time (and so Ω) is measured in
TIME_UNITS: Mapping[str, str] = MappingProxyType(
    {
        "bilinear-damping": "√(m/k): dimensionless (Ω in rad per unit time)",
        "bilinear-stiffness": "√(m/k): dimensionless (Ω in rad per unit time)",
        "chain": "√(m/k): dimensionless (Ω in rad per unit time)",
        "clearance": "√(m/k): dimensionless (Ω in rad per unit time)",
        "half-car": "T = √(M/(k_f + k_r)) seconds (Ω in rad per T)",
        "full-car": "T = √(M/(2 k_f + 2 k_r)) seconds (Ω in rad per T)",
    }
)


def parameter_docs(model: str) -> Mapping[str, str]:
    """The meaning and unit of each parameter of a built-in model (empty for an unknown one)."""
    return PARAMETER_DOCS.get(model, {})
