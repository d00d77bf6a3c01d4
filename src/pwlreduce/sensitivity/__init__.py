"""Parameter sensitivities of periodic orbits through the exact engine (issue 23, item 1).

PLACEHOLDER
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

__all__ = [
    "OrbitSensitivity",
    "RuntimeDerivative",
    "orbit_sensitivity",
    "orbit_values",
    "runtime_derivative",
    "augmented_model",
    "EPS_NAMES",
]
