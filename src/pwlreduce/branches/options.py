"""Options of :func:`~pwlreduce.branches.continuation`: :class:`ContinuationOptions` (frozen, validated
at construction) and its number validators."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from .._util import integer as _int
from .._util import number_in as _pos
from ..engine.strategies import Exact
from ..errors import ParameterError

__all__ = ["ContinuationOptions", "check_steps"]


def check_steps(owner: str, opt) -> None:
    """Check the step options shared by the continuation and the charts: ``ds_min`` ≤ ``ds`` ≤
    ``ds_max`` (all positive), ``tol`` in (0, 1e-3), ``max_newton`` ≥ 1 and ``method`` an Exact."""
    ds_min = _pos(owner, "ds_min", opt.ds_min)
    ds_max = _pos(owner, "ds_max", opt.ds_max)
    ds = _pos(owner, "ds", opt.ds)
    if not ds_min <= ds <= ds_max:
        raise ParameterError(f"{owner}: need ds_min ≤ ds ≤ ds_max, got {ds_min:g}, {ds:g}, {ds_max:g}")
    _pos(owner, "tol", opt.tol, 0.0, 1e-3)
    _int(owner, "max_newton", opt.max_newton, 1)
    if not isinstance(opt.method, Exact):
        raise ParameterError(f"{owner}: 'method' must be an Exact(...), got {type(opt.method).__name__}")


@dataclass(frozen=True)
class ContinuationOptions:
    """Options of :func:`continuation` (all validated at construction).

    Parameters
    ----------
    ds, ds_min, ds_max : float
        Initial, smallest and largest arclength step (θ-weighted norm).
    max_steps : int
        Steps per branch.
    tol : float
        Corrector converged when ‖P(z₀) − z₀‖_∞ ≤ tol · max(1, ‖z₀‖_∞).
    max_newton : int
        Corrector iterations per step.
    theta : float
        Weight of the state in the arclength norm (BifurcationKit's θ), in (0, 1).
    detect_bifurcations : bool
        Detect and locate special points.
    bisection_tol : float
        Special points are located to this arclength.
    internal_tol : float
        The points where a reduced model's *internal* surfaces (differences of its pieces, not
        switchings of the system: ``ContinuationResult.internal_points``) change their crossings
        are located to this arclength (default 1e-3: they mark kinks of the ROM's lift, not
        bifurcations; give ``bisection_tol`` to locate them as tightly as grazings).
    max_bisection : int
    switch_period_doubling : bool
        Start and continue the period-2k branch at every period doubling.
    max_period : int
        Largest k of a branch started by period doubling.
    pd_amplitude : float
        Size of the branch-switching step along the −1 eigenvector, relative to max(1, ‖z₀‖).
    fd_rel_step : float
        Relative step of the finite difference ∂F/∂Ω (models without its closed form: the ROMs).
    natural_fraction : float
        Land on grid frequencies with fixed-Ω steps where the Ω-part of the unit tangent carries at
        least this fraction of its squared norm.
    max_angle : float
        Largest angle (radians) between successive tangents; larger turns reject the step.
    warmup_periods : int
        Without a starting orbit, periods integrated from rest before the first Newton solve.
    secant_omega : bool
        Update the ∂F/∂Ω column of the corrector by secants instead of a forward difference per
        iteration (fewer model builds at Ω + δ, but smaller steps; off by default).
    method : Exact
        Options of the exact engine (:class:`pwlreduce.engine.Exact`).
    """

    ds: float = 0.02
    ds_min: float = 1e-8
    ds_max: float = 2.0
    max_steps: int = 4000
    tol: float = 1e-10
    max_newton: int = 10
    theta: float = 0.5
    detect_bifurcations: bool = True
    bisection_tol: float = 1e-7
    internal_tol: float = 1e-3
    max_bisection: int = 40
    switch_period_doubling: bool = True
    max_period: int = 2
    pd_amplitude: float = 1e-3
    fd_rel_step: float = 1e-7
    natural_fraction: float = 0.1
    max_angle: float = 0.5
    warmup_periods: int = 40
    secant_omega: bool = False
    method: Exact = field(default_factory=Exact)

    def __post_init__(self):
        o = "ContinuationOptions"
        check_steps(o, self)
        _int(o, "max_steps", self.max_steps, 1)
        _pos(o, "theta", self.theta, 0.0, 1.0)
        _pos(o, "bisection_tol", self.bisection_tol)
        _pos(o, "internal_tol", self.internal_tol)
        _int(o, "max_bisection", self.max_bisection, 0)
        _int(o, "max_period", self.max_period, 1)
        _pos(o, "pd_amplitude", self.pd_amplitude, 0.0, 1.0)
        _pos(o, "fd_rel_step", self.fd_rel_step, 0.0, 1e-2)
        _pos(o, "natural_fraction", self.natural_fraction, 0.0, 1.0, incl_lo=True)
        _pos(o, "max_angle", self.max_angle, 0.0, math.pi)
        _int(o, "warmup_periods", self.warmup_periods, 0)
