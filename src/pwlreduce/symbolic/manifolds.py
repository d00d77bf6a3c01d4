"""Closed-form critical and slow half-manifolds of a :class:`~pwlreduce.symbolic.SymbolicSystem`.

By literal substitution into the invariance equation (13) and sympy differentiation: an
independent check of the numeric recursion in :mod:`pwlreduce.reduction.manifolds`.
"""

from __future__ import annotations

import numpy as np
import sympy

from ..errors import ParameterError, SingularFastBlockError
from .symbols import epsilon, t, tidy
from .system import SymbolicSystem, _check_side, _column

__all__ = ["critical_manifold", "slow_manifold_terms", "invariance_residual"]


# -- manifolds (Eqs. 8b, 13–15, 61) ------------------------------------------------------------
def invariance_residual(system: SymbolicSystem, side: str, h) -> sympy.Matrix:
    """Residual of the invariance equation (13) for y = h(x, t; ε), expanded.

    ε (∂h/∂t + ∂h/∂x · f±(x, h, t; ε)) − g±(x, h, t; ε); zero for an exact slow manifold, O(ε^{N+1})
    for the truncation h_0 + … + ε^N h_N.

    Parameters
    ----------
    system : SymbolicSystem
    side : {'plus', 'minus'}
    h : sympy Matrix, shape (f, 1)
        Expressions in the slow states, t and ε.

    Returns
    -------
    sympy.Matrix, shape (f, 1)
    """
    h = _column(h, system.n_fast, "h")
    on_h = dict(zip(system.fast, h))
    f, g = system.f(side).xreplace(on_h), system.g(side).xreplace(on_h)
    res = epsilon * (h.diff(t) + h.jacobian(sympy.Matrix(system.slow)) * f) - g
    return res.applyfunc(sympy.expand)


def slow_manifold_terms(system: SymbolicSystem, side: str, order: int = 1) -> list[sympy.ImmutableMatrix]:
    """Terms h_0, …, h_order of the slow half-manifold y = Σ ε^j h_j(x, t) (Eq. 14).

    Substitutes y = Σ_{i<j} ε^i h_i + ε^j u into the invariance equation (13) and solves the
    ε^j coefficient of the residual — linear in the unknown u — for h_j = u.  h_0 is the critical
    manifold (Eq. 8b / 61) and h_1 reproduces Eq. (15).

    Parameters
    ----------
    system : SymbolicSystem
    side : {'plus', 'minus'}
    order : int
        N ≥ 0.

    Returns
    -------
    list of sympy.ImmutableMatrix, each shape (f, 1)
        Expanded and collected on the states and on cos/sin(jΩt).

    Raises
    ------
    SingularFastBlockError
        If D± at ε = 0 is singular (no isolated critical manifold).
    """
    _check_side(side)
    if not isinstance(order, (int, np.integer)) or order < 0:
        raise ParameterError(f"slow_manifold_terms: argument 'order' must be an integer ≥ 0, got {order!r}")
    u = sympy.Matrix(sympy.symbols(f"u1:{system.n_fast + 1}", cls=sympy.Dummy))
    known = sympy.zeros(system.n_fast, 1)
    terms: list[sympy.ImmutableMatrix] = []
    for j in range(order + 1):
        res = invariance_residual(system, side, known + epsilon**j * u).applyfunc(lambda e: e.coeff(epsilon, j))
        A = res.jacobian(u)  # = −D±(0) at every order
        if sympy.simplify(A.det()) == 0:
            raise SingularFastBlockError(
                f"slow_manifold_terms: D{'+' if side == 'plus' else '-'} at ε = 0 is singular for system "
                f"'{system.name}': the critical manifold (Eq. 61) is not isolated"
            )
        h_j = A.LUsolve(-res.xreplace({ui: 0 for ui in u}))
        h_j = sympy.ImmutableMatrix(h_j.applyfunc(lambda e: tidy(e, system.slow)))
        terms.append(h_j)
        known = known + epsilon**j * h_j
    return terms


def critical_manifold(system: SymbolicSystem, side: str) -> sympy.ImmutableMatrix:
    """The critical half-manifold y = h_c±(x, t), the solution of g±(x, y, t; 0) = 0 (Eqs. 8b, 61).

    Returns
    -------
    sympy.ImmutableMatrix, shape (f, 1)
    """
    return slow_manifold_terms(system, side, 0)[0]
