"""Symbolic slow–fast CPWL systems: closed-form manifolds and the bridge to :class:`CPWLSystem`.

A :class:`SymbolicSystem` holds the right-hand sides of Eq. (5) as sympy expressions,

    ẋ   = f±(x, y, t; ε)      (s rows)
    ε ẏ = g±(x, y, t; ε)      (f rows),      region + where h(x, y) ≥ 0,

affine in the states, with blocks polynomial in ε and a forcing that is a trigonometric polynomial
in Ωt.  From it this module derives

* the critical half-manifolds h_c± (Eq. 8b / 61) and the terms h_0, h_1, h_2, … of the slow
  half-manifolds (Eqs. 13–15), by literal substitution into the invariance equation (13) and
  sympy differentiation — an independent check of the numeric recursion in
  :mod:`pwlreduce.reduction.manifolds`;
* the numeric :class:`~pwlreduce.system.CPWLSystem` at given parameter values
  (:func:`to_numeric`), through a lambdified function cached per system.

Printed expressions (``str``) are sympy-parsable in the names ``x1, x2, …, y1, …, t, epsilon,
Omega`` and the parameter names; :func:`parse_expression` maps those names back to the symbols
used here (plain :func:`sympy.sympify` would create symbols without assumptions).

Modules: :mod:`~pwlreduce.symbolic.symbols` (the canonical symbols, parsing and printing),
:mod:`~pwlreduce.symbolic.system` (:class:`SymbolicSystem` and :func:`to_numeric`) and
:mod:`~pwlreduce.symbolic.manifolds` (the closed-form manifolds).
"""

from . import manifolds as _manifolds
from . import symbols as _symbols
from . import system as _system
from .manifolds import *  # noqa: F403
from .symbols import *  # noqa: F403
from .system import *  # noqa: F403

#: the public names: those of the submodules' ``__all__`` (tests/test_api.py)
__all__ = [*_symbols.__all__, *_system.__all__, *_manifolds.__all__]
