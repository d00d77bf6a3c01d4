"""Simulation of full and reduced models: exact event-driven propagation and a scipy backend.

``simulate(model, t_span, z0, omega=…)`` returns a :class:`Trajectory` sampled on a time grid,
with the list of switching events and the lifted full state; ``flow(model_rt, z0, t0, t1,
jacobian=True)`` is the fast flow map with its exact Jacobian for shooting and continuation.

The exact method propagates each region in closed form (eigen-decomposition plus the periodic
particular solution of a Sylvester equation; a dyadic expm ladder where that is ill-conditioned)
and locates every event with certified Taylor bounds on the switching functions, which are
exponential polynomials inside a region.

Models with jump surfaces (the discontinuous ROM, Eq. 20) are Filippov systems: ``simulate``
follows their sliding motions by default (``sliding="stop"`` stops at the first onset instead) and
``filippov_flow`` is their flow map with Jacobian; see :mod:`pwlreduce.engine.filippov`.
"""

from ._api import simulate
from .exact import flow, saltation_matrix
from .filippov import SlidingIntersectionError, filippov_flow
from .result import EVENT_KINDS, Event, FlowResult, Trajectory
from .strategies import METHODS, SCIPY_METHODS, Exact, Scipy

__all__ = [
    "simulate",
    "flow",
    "saltation_matrix",
    "filippov_flow",
    "SlidingIntersectionError",
    "Trajectory",
    "Event",
    "FlowResult",
    "Exact",
    "Scipy",
    "METHODS",
    "SCIPY_METHODS",
    "EVENT_KINDS",
]
