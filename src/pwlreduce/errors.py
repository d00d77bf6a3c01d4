"""Exception and warning classes of pwlreduce.

Every error a user can cause is one of these: they subclass the built-in exception that fits
(``ValueError`` for bad input, ``RuntimeError`` for a run that cannot go on), so ``except ValueError``
keeps working, and their messages name the argument and what was expected.
"""

from __future__ import annotations

__all__ = [
    "StateRangeError",
    "PwlReduceError",
    "DimensionError",
    "NonFiniteError",
    "ParameterError",
    "SingularFastBlockError",
    "ContinuityError",
    "SwitchingNormalError",
    "SystemFileError",
    "TimeSpanError",
    "InitialStateError",
    "TooManyEventsError",
    "ConvergenceError",
    "WorkLimitError",
    "ModelSizeError",
    "ElementError",
    "CompositionError",
    "CoupledClassesError",
    "NotDifferentiableError",
    "DiscontinuousSensitivityError",
    "RepellingManifoldError",
    "SlowFastWarning",
    "LargeEpsilonWarning",
    "RepellingManifoldWarning",
    "CompositionWarning",
    "UnforcedCriticalWarning",
    "OutputWarning",
]


class PwlReduceError(Exception):
    """Base class of every pwlreduce error."""


class DimensionError(PwlReduceError, ValueError):
    """An array argument has the wrong shape."""


class NonFiniteError(PwlReduceError, ValueError):
    """An array argument holds NaN or infinite entries."""


class ParameterError(PwlReduceError, ValueError):
    """A scalar or option argument is outside its admissible range."""


class SingularFastBlockError(PwlReduceError, ValueError):
    """A fast block D± at ε = 0 is singular: the critical manifold (Eq. 61) is not isolated."""


class ContinuityError(PwlReduceError, ValueError):
    """The two regions' vector fields differ on the switching hyperplane."""


class SwitchingNormalError(PwlReduceError, ValueError):
    """The switching normal is zero or does not fit the state."""


class SystemFileError(PwlReduceError, ValueError):
    """A system file (TOML) is malformed; the message names the key."""


class TimeSpanError(PwlReduceError, ValueError):
    """A time span is empty, reversed or not finite."""


class InitialStateError(PwlReduceError, ValueError):
    """An initial state has the wrong shape or non-finite entries."""


class TooManyEventsError(PwlReduceError, RuntimeError):
    """A simulation met more switching events than allowed (chattering or Zeno behaviour)."""


class StateRangeError(PwlReduceError, ArithmeticError):
    """The state of a simulation left the range of floating-point numbers the engine can certify:
    it grew without bound (an unstable model or a huge initial state) or decayed below the normal
    range (an unforced model coming to rest); the run is stopped there with where, when and why."""


class ConvergenceError(PwlReduceError, RuntimeError):
    """An iterative solve (Newton, Riccati, shooting) did not converge."""


class WorkLimitError(PwlReduceError, RuntimeError):
    """A computation would exceed a work, memory or time budget (the message says how to override)."""


class ModelSizeError(WorkLimitError, ValueError):
    """A model is too large for the runtime form (too many surfaces, regions or table entries)."""


class ElementError(PwlReduceError, ValueError):
    """A piecewise-linear element of a hinge-form system is malformed (the message names it)."""


class CompositionError(PwlReduceError, ValueError):
    """No continuous max–min composition of the regions' slow manifolds meets the requested
    property; the message names the fast variable and region and offers a usable choice."""


class CoupledClassesError(CompositionError):
    """The critical manifold couples two classes of elements (a slow element acting at O(1) on a
    fast element's coordinate), the premise of the bridged composition's gates and self-consistent
    values; the message names the fast variable and the elements (``reduce(system, "auto")`` then
    builds the bridged composition with those couplings named and warns)."""


class NotDifferentiableError(PwlReduceError, ArithmeticError):
    """A derivative asked for does not exist: a grazing orbit (a switching function touches zero
    without crossing, or crosses tangentially), or a model whose region structure changes with
    the parameter (the message says which and where); no number is returned."""


class DiscontinuousSensitivityError(PwlReduceError, ValueError):
    """Sensitivities of a model with jump surfaces (the discontinuous ROM, Eq. 20, a Filippov
    system) that are not implemented: the sliding orbits not covered (a jump of non-constant
    direction, a repulsive point, a keyed selector; the message names the surface and the
    sliding interval).  Orbits that cross the jump surfaces transversally or slide on them (a
    constant jump direction, the paper's ROMs) are differentiated (:mod:`pwlreduce.sensitivity`)."""


class RepellingManifoldError(PwlReduceError):
    """No reduced model: a region's critical manifold does not attract (its fast block D at
    ε = 0 has an eigenvalue with real part ≥ 0, such as a saddle), so there is no slow manifold
    the fast states follow there."""


class SlowFastWarning(UserWarning):
    """Base class of the warnings about the slow–fast assumptions."""


class LargeEpsilonWarning(SlowFastWarning):
    """ε is not small (≥ 0.2): the O(ε) reduction may be inaccurate."""


class RepellingManifoldWarning(SlowFastWarning):
    """A critical half-manifold is not attracting (an eigenvalue of D± has real part ≥ 0)."""


class CompositionWarning(SlowFastWarning):
    """A continuous ROM's composition is not each region's own slow manifold deep inside that region,
    or a uniform min/max does not reproduce the critical manifold (the message names the fast
    variables, the regions and the choices that do)."""


class UnforcedCriticalWarning(SlowFastWarning):
    """The critical ROM (``variant="critical"``, ε = 0) has no forcing: the harmonic forcing reaches
    the slow dynamics, and the switching on the critical manifold, only at order ε (a vehicle's road
    input ε r(t)), so the ROM's slow states tend to an equilibrium whatever Ω
    (:func:`pwlreduce.reduction.critical_forcing`)."""


class OutputWarning(UserWarning):
    """Something about an output file the user should know (an unreadable study file overwritten
    on ``--restart``)."""
