"""Simulation methods as small immutable strategy objects (validated at construction).

``simulate(..., method="exact")`` and ``simulate(..., method=Exact())`` are the same call; extra
keyword options of :func:`~pwlreduce.engine.simulate` go to the strategy's constructor.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._util import positive_float as _positive
from ..errors import ParameterError

__all__ = ["Exact", "Scipy", "ScipySweep", "METHODS", "SCIPY_METHODS"]

#: solve_ivp methods the scipy backend accepts
SCIPY_METHODS = ("RK45", "RK23", "DOP853", "Radau", "BDF", "LSODA")
_IMPLICIT = ("Radau", "BDF", "LSODA")


@dataclass(frozen=True)
class Exact:
    """Exact event-driven propagation (closed-form flow inside each region).

    Parameters
    ----------
    cond_max : float
        Largest condition number of a region's eigenvector matrix for the modal formula; above
        it (a defective or nearly defective M_r) the region uses the slower dyadic-expm fallback.
        The modal formula loses about eps·cond(V) relative accuracy, so 1e7 keeps ~1e-9.
    sep_min : float
        Smallest relative distance between the spectrum of M_r and an excited forcing harmonic
        (0, ±iΩ, …) for the modal formula; closer means resonance and the fallback is used.
    fallback : {"auto", "always", "never"}
        ``"always"`` forces the fallback everywhere (for cross-checks); ``"never"`` raises where
        it would be needed.
    event_rtol : float
        Events are located to ``event_rtol · max(|t|, τ_fast)`` in time (τ_fast = 1/the fastest
        rate of the model); the default is 4 units in the last place.
    noise_rtol : float
        Round-off band of a switching function, relative to the size of its terms: a sign change
        smaller than this is not a crossing (a touch within it is reported as "grazing").
    skip_quiet : bool
        While a run logs no event and tracks no output extremum (a sweep's transient periods, a
        continuation's Newton maps), do not stop at the crossings of *quiet* surfaces, those
        between regions with the same closed-form flow (a reduced model's piece that only the
        lift reads; :mod:`pwlreduce.engine._quiet`).  The state is then the same to round-off,
        not bit for bit; False stops at every crossing.
    """

    cond_max: float = 1e7
    sep_min: float = 1e-6
    fallback: str = "auto"
    event_rtol: float = 2.0**-50
    noise_rtol: float = 2.0**-46
    skip_quiet: bool = True

    def __post_init__(self):
        object.__setattr__(self, "cond_max", _positive("Exact", "cond_max", self.cond_max))
        object.__setattr__(self, "sep_min", _positive("Exact", "sep_min", self.sep_min))
        object.__setattr__(self, "event_rtol", _positive("Exact", "event_rtol", self.event_rtol, 1e-3))
        object.__setattr__(self, "noise_rtol", _positive("Exact", "noise_rtol", self.noise_rtol, 1e-3))
        if self.fallback not in ("auto", "always", "never"):
            raise ParameterError(f"Exact: 'fallback' must be 'auto', 'always' or 'never', got {self.fallback!r}")
        if not isinstance(self.skip_quiet, (bool, np.bool_)):
            raise ParameterError(f"Exact: 'skip_quiet' must be True or False, got {self.skip_quiet!r}")
        object.__setattr__(self, "skip_quiet", bool(self.skip_quiet))

    @property
    def name(self) -> str:
        return "exact"


@dataclass(frozen=True)
class Scipy:
    """``scipy.integrate.solve_ivp`` with terminal events, restarted at every crossing (the reference).

    Each segment integrates one region's smooth affine field; the crossing of each switching
    function is an event (``brentq`` on the dense output), after which the region changes and the
    integration restarts (:mod:`pwlreduce.engine.reference`).  For cross-checks: it can miss a
    double crossing inside one step.

    Parameters
    ----------
    method : str
        One of :data:`SCIPY_METHODS`.
    rtol, atol : float
    jacobian : bool
        Pass the analytic Jacobian M_r to the implicit methods (Radau, BDF, LSODA).
    max_step : float
        solve_ivp's ``max_step``.
    restart_at_events : bool
        True (the default): locate every crossing and restart in the new region.  False: one
        solve_ivp call across the switches with the region-picking right-hand side
        ``PWAModel.rhs`` and no events (cheaper, less accurate at the kinks; sweeps only).
    """

    method: str = "LSODA"
    rtol: float = 1e-10
    atol: float = 1e-12
    jacobian: bool = True
    max_step: float = math.inf
    restart_at_events: bool = True

    def __post_init__(self):
        who = type(self).__name__
        if self.method not in SCIPY_METHODS:
            raise ParameterError(f"{who}: 'method' must be one of {', '.join(SCIPY_METHODS)}, got {self.method!r}")
        object.__setattr__(self, "rtol", _positive(who, "rtol", self.rtol, 1.0))
        object.__setattr__(self, "atol", _positive(who, "atol", self.atol))
        for name in ("jacobian", "restart_at_events"):
            if not isinstance(getattr(self, name), bool):
                raise ParameterError(f"{who}: '{name}' must be True or False, got {getattr(self, name)!r}")
        ms = float(self.max_step) if self.max_step is not None else math.inf
        if not ms > 0:
            raise ParameterError(f"{who}: 'max_step' must be > 0, got {self.max_step!r}")
        object.__setattr__(self, "max_step", ms)

    @property
    def name(self) -> str:
        return f"scipy:{self.method}"

    @property
    def implicit(self) -> bool:
        return self.method in _IMPLICIT


@dataclass(frozen=True)
class ScipySweep(Scipy):
    """The scipy engine of :func:`pwlreduce.frc.sweep`: :class:`Scipy` with DOP853 by default
    (explicit, accurate at tight tolerances)."""

    method: str = "DOP853"


#: name → strategy class (``simulate(method=name, **options)`` builds ``METHODS[name](**options)``)
METHODS = {"exact": Exact, "scipy": Scipy}
