"""Continuation of periodic orbits in the forcing frequency Ω, with bifurcation detection.

Problem, algorithm and options are separate (as in BifurcationKit.jl):

* the problem: periodic orbits of period k forcing periods of a model (anything with
  ``runtime(omega) -> PWAModel``), unknowns u = (z₀, Ω), residual F(u) = P_Ω(z₀) − z₀ with P the
  k-period map from t = 0 to 2πk/Ω (:class:`~pwlreduce.periodic.PeriodMap`);
* the algorithm: pseudo-arclength predictor–corrector (Keller) with the θ-weighted inner product
  ⟨u, v⟩ = θ z·z'/n + (1 − θ) Ω Ω'; where the branch is not steep in Ω and a frequency grid is
  given, steps land exactly on the grid frequencies (natural-parameter steps at fixed Ω);
* the options: :class:`ContinuationOptions` (frozen, validated at construction).

Jacobian.  ∂F/∂z₀ = Φ − I with Φ the exact monodromy matrix from the period-map kernel (region
propagators and saltation matrices).  ∂F/∂Ω: for the full model (Ω-independent region matrices,
a continuous field) in closed form from the period map's own run — the Ω-sensitivity of the
particular solutions propagated segment by segment between the logged crossings, plus the change
of the period (``_sensitivity``); for the reduced models (whose manifolds, switching surfaces and
forcing all depend on Ω through ``model.runtime``) a forward difference with step
``fd_rel_step``·max(1, Ω), relative error about 1e-7, which only slows the corrector from quadratic
to fast linear convergence and tilts the tangent by ~1e-7: the residual that decides convergence,
‖F‖_∞ ≤ tol·max(1, ‖z₀‖_∞), is exact either way.  The corrector run that is probably the last one
also records the orbit's data (period-boundary states, crossings, exact extrema), so a converged
point costs no extra period map.

Special points (:class:`SpecialPoint`) are detected between consecutive steps and located by
bisection in arclength:

* ``"fold"``: dΩ/ds changes sign (a multiplier crosses +1 at a turning point);
* ``"pd"``: period doubling, det(Φ + I) changes sign (a real multiplier crosses −1); with
  ``switch_period_doubling`` the period-2k branch is started along the −1 eigenvector and
  continued (up to ``max_period``);
* ``"bp"``: det(Φ − I) changes sign without a fold — on a period-2k branch the point where it
  meets the period-k orbit again; the branch ends there;
* ``"ns"``: Neimark–Sacker, a complex pair leaves/enters the unit circle;
* ``"grazing"``: the number of crossings of some switching surface per period changes (the orbit
  touches the surface: its switching sequence changes); the bisection is guided by a secant on the
  squared time gap of the two crossings that merge there (``_grazing``).

The result (:class:`ContinuationResult`) is stored by column, converts to an ``xarray.Dataset``,
and can seed the next run (:meth:`ContinuationResult.seed`).

Package layout
--------------
* :mod:`~pwlreduce.branches.options` — :class:`ContinuationOptions`;
* :mod:`~pwlreduce.branches.result` — :class:`ContinuationResult`, :class:`SpecialPoint`,
  :class:`BranchInfo`, :data:`SPECIAL_KINDS`;
* ``_continuer`` — the problem and the predictor–corrector (tests, location, branch switching);
* ``_sensitivity`` — ∂F/∂Ω in closed form and the full model's runtime form per Ω;
* ``_grazing`` — the secant measure that locates grazing points;
* ``_api`` — :func:`continuation` itself.
"""

# the private names: importable as before (the `as` marks them as deliberate re-exports)
from ._api import _assemble as _assemble
from ._api import _initial_orbit as _initial_orbit
from ._api import continuation
from ._continuer import _Continuer as _Continuer
from ._continuer import _Point as _Point
from ._continuer import _Problem as _Problem
from .options import ContinuationOptions
from .options import _int as _int
from .options import _pos as _pos
from .result import SPECIAL_KINDS, BranchInfo, ContinuationResult, SpecialPoint

__all__ = [
    "ContinuationOptions",
    "SpecialPoint",
    "BranchInfo",
    "ContinuationResult",
    "continuation",
    "SPECIAL_KINDS",
]
