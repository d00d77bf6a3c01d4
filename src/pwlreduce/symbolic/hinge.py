"""Symbolic hinge-form systems (several piecewise-linear elements): :class:`SymbolicHingeSystem`.

The symbolic counterpart of :class:`~pwlreduce.system.hinge.HingeSystem`, as a system file with
``[[element]]`` tables reads it (:mod:`pwlreduce.files.system_file`):

    E ż = [f; g](z, t; ε) + Σ_j u_j(ε) max(0, n_jᵀ z + b_j),

``[f; g]`` the linear part with the forcing (affine in the states, as for
:class:`~pwlreduce.symbolic.SymbolicSystem`), n_j and b_j expressions in the parameters, u_j
polynomial in ε.  Each region (sign pattern) is a linear :class:`SymbolicSystem`
(:meth:`SymbolicHingeSystem.region`, both sides equal) whose constant term Σ σ_j u_j b_j is part
of its forcing, so the closed-form manifolds of :mod:`pwlreduce.symbolic.manifolds` apply per
region unchanged.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from types import MappingProxyType
from typing import Any

import numpy as np
import sympy

from .._util import number_dtype, parameter_values, real_or_complex
from ..errors import DimensionError, ElementError, ParameterError
from ..system.forcing import Forcing
from ..system.hinge import ElementNames, check_element_name
from ..system.polynomial import EpsPoly
from .symbols import epsilon
from .system import SymbolicStates, SymbolicSystem, _poly_terms, analytic, check_analytic

__all__ = ["SymbolicElement", "SymbolicHingeSystem", "hinge_to_numeric"]


@dataclass(frozen=True, eq=False)
class SymbolicElement:
    """One element u(ε) max(0, nᵀz + b), entries in the system's order (slow states first).

    Parameters
    ----------
    name : str
    normal : sequence of sympy.Expr, length n
        In the parameters only.
    gain : sequence of sympy.Expr, length n
        Polynomial in ε (the scaled form of Eq. 5: fast rows give ε ẏ).
    offset : sympy.Expr
        In the parameters only.
    """

    name: str
    normal: tuple[sympy.Expr, ...]
    gain: tuple[sympy.Expr, ...]
    offset: sympy.Expr = sympy.S.Zero

    def __post_init__(self):
        check_element_name(self.name, "SymbolicElement")
        object.__setattr__(self, "normal", tuple(sympy.sympify(e) for e in self.normal))
        object.__setattr__(self, "gain", tuple(sympy.sympify(e) for e in self.gain))
        object.__setattr__(self, "offset", sympy.sympify(self.offset))

    def switching(self, states: Sequence[sympy.Symbol]) -> sympy.Expr:
        """nᵀz + b."""
        return sum((a * z for a, z in zip(self.normal, states)), sympy.S.Zero) + self.offset


@dataclass(frozen=True)
class _HingeTemplate:
    func: Callable[..., Any]
    n_states: int
    degree: int  # of the gains in ε
    normal_degree: int = 0  # of the normals in ε
    #: whether every entry is analytic in the parameters (no Abs): a complex step carries through
    analytic: bool = True

    def evaluate(self, values: Sequence[float], m: int):
        """Per element (normal ε-coefficients (normal_degree + 1, n), gain ε-coefficients (degree + 1, n), offset)."""
        n, d, dn = self.n_states, self.degree, self.normal_degree
        k = (dn + 1) * n
        dtype = number_dtype(*values)
        check_analytic(self.analytic, dtype)
        flat = np.asarray(self.func(*values), dtype=dtype).reshape(m, k + 1 + (d + 1) * n)
        return [(row[:k].reshape(dn + 1, n), row[k + 1 :].reshape(d + 1, n), real_or_complex(row[k])) for row in flat]


@dataclass(frozen=True, eq=False)
class SymbolicHingeSystem(SymbolicStates, ElementNames):
    """A slow–fast CPWL system in hinge form with symbolic entries (see the module docstring).

    Parameters
    ----------
    slow, fast : sequence of sympy.Symbol
    rhs : sequence of sympy.Expr, length s + f
        The linear part with the forcing: ẋ (slow rows), then ε ẏ (fast rows).
    elements : sequence of SymbolicElement
    params : mapping Symbol → float
        Default of every parameter.
    name : str
    """

    slow: tuple[sympy.Symbol, ...]
    fast: tuple[sympy.Symbol, ...]
    rhs: tuple[sympy.Expr, ...]
    elements: tuple[SymbolicElement, ...]
    params: Mapping[sympy.Symbol, float] = field(default_factory=dict)
    name: str = "system"

    def __post_init__(self):
        object.__setattr__(self, "slow", tuple(self.slow))
        object.__setattr__(self, "fast", tuple(self.fast))
        object.__setattr__(self, "rhs", tuple(sympy.sympify(e) for e in self.rhs))
        object.__setattr__(self, "elements", tuple(self.elements))
        object.__setattr__(
            self, "params", MappingProxyType(dict(sorted(self.params.items(), key=lambda kv: kv[0].name)))
        )
        n = len(self.states)
        if len(self.rhs) != n:
            raise DimensionError(f"SymbolicHingeSystem: 'rhs' must have {n} rows, got {len(self.rhs)}")
        if not self.elements:
            raise ElementError("SymbolicHingeSystem: 'elements' is empty; give at least one element")
        allowed = set(self.params)
        for e in self.elements:
            if len(e.normal) != n or len(e.gain) != n:
                raise DimensionError(f"element {e.name!r}: 'normal' and 'gain' must have {n} entries")
            for what, exprs, extra in (
                ("normal", e.normal, {epsilon}),
                ("offset", (e.offset,), set()),
                ("gain", e.gain, {epsilon}),
            ):
                stray = set().union(*(x.free_symbols for x in exprs)) - allowed - extra
                if stray:
                    names = ", ".join(sorted(s.name for s in stray))
                    raise ParameterError(
                        f"element {e.name!r}: '{what}' depends on {names} (expected the parameters"
                        + (" and epsilon)" if extra else " only)")
                    )
            for i, g in enumerate(e.gain):
                _poly_terms(g, (epsilon,), f"entry {i} of the gain of element {e.name!r}")
            for i, v in enumerate(e.normal):
                _poly_terms(v, (epsilon,), f"entry {i} of the normal of element {e.name!r}")
        self._linear  # validates the linear part (affine, time-invariant, forcing a trig polynomial)

    def parameter_values(self, values: Mapping | None = None) -> dict[str, float]:
        """Defaults overridden by ``values`` (ParameterError for an unknown name)."""
        return parameter_values(self.name, {s.name: v for s, v in self.params.items()}, values)

    # -- regions ------------------------------------------------------------------------------
    def _system(self, rows) -> SymbolicSystem:
        s = self.n_slow
        # one region: both sides equal; the switching function is a placeholder (never used)
        return SymbolicSystem(
            self.slow, self.fast, rows[:s], rows[:s], rows[s:], rows[s:], self.slow[0], dict(self.params), self.name
        )

    @cached_property
    def _linear(self) -> SymbolicSystem:
        return self._system(list(self.rhs))

    def region_rhs(self, pattern: int) -> list[sympy.Expr]:
        """[f; g] of the region of a sign pattern (bit j: element j active), constants included."""
        rows = list(self.rhs)
        for j, e in enumerate(self.elements):
            if (pattern >> j) & 1:
                sw = e.switching(self.states)
                rows = [r + u * sw for r, u in zip(rows, e.gain)]
        return rows

    def region(self, pattern: int) -> SymbolicSystem:
        """The linear region of a sign pattern as a :class:`SymbolicSystem` (side ``"plus"`` = ``"minus"``)."""
        cache = self.__dict__.setdefault("_regions", {})
        if pattern not in cache:
            cache[pattern] = self._system(self.region_rhs(pattern))
        return cache[pattern]

    # -- numeric ------------------------------------------------------------------------------
    @cached_property
    def _element_template(self) -> _HingeTemplate:
        deg = dn = 0
        for e in self.elements:
            for g in e.gain:
                deg = max([deg] + [p for (p,), _ in _poly_terms(g, (epsilon,), "a gain")])
            for v in e.normal:
                dn = max([dn] + [p for (p,), _ in _poly_terms(v, (epsilon,), "a normal")])
        n = len(self.states)
        entries: list[sympy.Expr] = []
        for e in self.elements:
            ncoef = [[sympy.S.Zero] * n for _ in range(dn + 1)]
            for i, v in enumerate(e.normal):
                for (p,), c in _poly_terms(v, (epsilon,), "a normal"):
                    ncoef[p][i] = c
            entries += [v for row in ncoef for v in row] + [e.offset]
            coef = [[sympy.S.Zero] * n for _ in range(deg + 1)]
            for i, g in enumerate(e.gain):
                for (p,), v in _poly_terms(g, (epsilon,), "a gain"):
                    coef[p][i] = v
            entries += [v for row in coef for v in row]
        func = sympy.lambdify(tuple(self.params), entries, modules="numpy", cse=True)
        return _HingeTemplate(func, n, deg, dn, analytic(entries))


def hinge_to_numeric(system: SymbolicHingeSystem, values: Mapping | None = None, eps: float | None = None):
    """The numeric :class:`~pwlreduce.system.hinge.HingeSystem` at given parameter values and ε.

    Raises
    ------
    ParameterError
        If ``eps`` is missing, a key of ``values`` is not a parameter, or an entry cannot be
        evaluated (a division by zero at the values given).
    ElementError
        From :class:`~pwlreduce.system.hinge.Element` (a zero normal or gain at these values).
    """
    from ..system.hinge import Element, HingeSystem

    if eps is None:
        raise ParameterError(f"hinge_to_numeric: argument 'eps' is required for model '{system.name}', e.g. eps=0.01")
    numbers = system.parameter_values(values)
    args = tuple(numbers[s.name] for s in system.params)
    try:
        with np.errstate(all="raise"):
            K, _, coef, _ = system._linear._numeric.evaluate(args)
            parts = system._element_template.evaluate(args, system.n_elements)
    except (ArithmeticError, ValueError) as exc:
        shown = ", ".join(f"{k} = {v:g}" for k, v in numbers.items())
        raise ParameterError(
            f"model '{system.name}': an entry cannot be evaluated at {shown} ({type(exc).__name__}: {exc})"
        ) from None
    elements = [Element(e.name, nrm, gain, off) for e, (nrm, gain, off) in zip(system.elements, parts)]
    return HingeSystem(
        system.n_slow,
        EpsPoly(K),
        tuple(elements),
        Forcing(coef),
        eps,
        state_names=tuple(s.name for s in system.states),
        params=numbers,
        name=system.name,
    )
