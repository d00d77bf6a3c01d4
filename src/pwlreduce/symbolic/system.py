"""The symbolic system: :class:`SymbolicSystem` (validation, affine structure) and :func:`to_numeric`.

The forcing is split into the harmonic basis φ(t) and the blocks into their ε-coefficients here;
the numeric :class:`~pwlreduce.system.CPWLSystem` comes from one lambdified function cached per
system.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from types import MappingProxyType
from typing import Any

import numpy as np
import sympy
from sympy.simplify.fu import TR8

from .._util import number_dtype, parameter_values
from ..errors import ContinuityError, DimensionError, ParameterError
from ..system.cpwl import SIDES, CPWLSystem
from ..system.forcing import Forcing, basis_size
from ..system.polynomial import EpsPoly
from .symbols import _INDEPENDENT, Omega, epsilon, parameter_symbol, t

__all__ = ["SymbolicSystem", "to_numeric"]


# -- forcing in the harmonic basis -------------------------------------------------------------
_theta = sympy.Dummy("theta")

#: highest harmonic j of a forcing term cos(jΩt) / sin(jΩt) (the basis has 1 + 2j columns)
MAX_HARMONIC = 64


def _harmonics(expr: sympy.Expr, where: str) -> dict[int, sympy.Expr]:
    """Coefficients of φ(t) = [1, cos Ωt, sin Ωt, cos 2Ωt, …] in a trig polynomial in Ωt.

    Returns ``{column of φ: coefficient}``; the coefficients are free of t.
    """
    e = sympy.expand(TR8(sympy.expand(expr.xreplace({t: _theta / Omega}))))  # products → sums
    out: dict[int, sympy.Expr] = defaultdict(lambda: sympy.S.Zero)

    def fail():
        raise ParameterError(
            f"SymbolicSystem: {where} must be a trigonometric polynomial in Omega*t "
            f"(sums of constants, cos(j*Omega*t), sin(j*Omega*t)), got {expr}"
        )

    for term in sympy.Add.make_args(e) if e != 0 else ():
        coef, rest = term.as_independent(_theta, as_Add=False)
        if rest == 1:
            out[0] += coef
            continue
        if not isinstance(rest, (sympy.sin, sympy.cos)):
            fail()
        phase, lin = rest.args[0].as_independent(_theta, as_Add=True)
        j = sympy.simplify(lin / _theta)
        if not (j.is_Integer and j != 0):
            fail()
        if abs(j) > MAX_HARMONIC:
            raise ParameterError(
                f"SymbolicSystem: {where} has the harmonic {abs(j)} (cos/sin({abs(j)}*Omega*t)); at most "
                f"{MAX_HARMONIC} harmonics are supported"
            )
        sign = 1
        if j < 0:  # sin(-a) = -sin(a), cos(-a) = cos(a)
            j, phase = -j, -phase
            sign = -1 if isinstance(rest, sympy.sin) else 1
        cos_col, sin_col = 2 * int(j) - 1, 2 * int(j)
        cp, sp = sympy.cos(phase), sympy.sin(phase)
        if isinstance(rest, sympy.sin):  # sin(jθ + φ) = sin jθ cos φ + cos jθ sin φ
            out[sin_col] += sign * coef * cp
            out[cos_col] += sign * coef * sp
        else:  # cos(jθ + φ) = cos jθ cos φ − sin jθ sin φ
            out[cos_col] += sign * coef * cp
            out[sin_col] -= sign * coef * sp
    return {col: v for col, v in out.items() if v != 0}


def _poly_terms(expr: sympy.Expr, gens: tuple, where: str) -> list[tuple[tuple[int, ...], sympy.Expr]]:
    """Monomials of ``expr`` as a polynomial in ``gens`` (coefficients free of them)."""
    if expr == 0:
        return []
    try:
        return sympy.Poly(expr, *gens).terms()
    except sympy.PolynomialError:
        names = ", ".join(str(g) for g in gens)
        raise ParameterError(f"SymbolicSystem: {where} must be polynomial in {names}, got {expr}") from None


# -- the system --------------------------------------------------------------------------------
def _column(value, rows: int, name: str) -> sympy.ImmutableMatrix:
    try:
        mat = sympy.ImmutableMatrix(sympy.Matrix(value))
    except (TypeError, ValueError, sympy.SympifyError) as exc:
        raise DimensionError(f"SymbolicSystem: '{name}' must be a column of {rows} expressions ({exc})") from None
    if mat.shape == (1, rows):
        mat = mat.T
    if mat.shape != (rows, 1):
        raise DimensionError(f"SymbolicSystem: '{name}' must have {rows} rows (one per state), got shape {mat.shape}")
    return mat


@dataclass(frozen=True)
class _Structure:
    """The affine structure of a SymbolicSystem, parameters still symbolic."""

    K: Mapping[str, tuple[sympy.ImmutableMatrix, ...]]  # ε-coefficients of K± = ∂[f; g]/∂[x; y]
    forcing: Mapping[tuple[int, int, int, int], sympy.Expr]  # (ε power, Ω power, row, φ column)
    n_harmonics: int
    normal: sympy.ImmutableMatrix  # ∇h


@dataclass(frozen=True)
class _NumericTemplate:
    """One lambdified function from parameter values to every nonzero numeric entry."""

    func: Callable[..., Any]
    index: np.ndarray  # flat positions of the lambdified entries in the concatenated output
    shapes: tuple[tuple[int, ...], ...]  # K_plus, K_minus, forcing coef, normal
    #: whether every entry is analytic in the parameters (no Abs): a complex step carries through
    analytic: bool = True

    def evaluate(self, values: Sequence[float]) -> list[np.ndarray]:
        dtype = number_dtype(*values)
        check_analytic(self.analytic, dtype)
        out = np.zeros(sum(int(np.prod(s)) for s in self.shapes), dtype=dtype)
        if self.index.size:
            out[self.index] = self.func(*values)
        parts, start = [], 0
        for shape in self.shapes:
            size = int(np.prod(shape))
            parts.append(out[start : start + size].reshape(shape))
            start += size
        return parts


class SymbolicStates:
    """The states (x1..xs, y1..yf) of a symbolic system, its sizes and its parameter names."""

    slow: tuple[sympy.Symbol, ...]
    fast: tuple[sympy.Symbol, ...]
    params: Mapping

    @property
    def n_slow(self) -> int:
        return len(self.slow)

    @property
    def n_fast(self) -> int:
        return len(self.fast)

    @property
    def states(self) -> tuple[sympy.Symbol, ...]:
        """(x1..xs, y1..yf)."""
        return self.slow + self.fast

    @property
    def parameter_names(self) -> tuple[str, ...]:
        """Names of the parameters, sorted."""
        return tuple(s.name for s in self.params)


@dataclass(frozen=True, eq=False)
class SymbolicSystem(SymbolicStates):
    """A slow–fast CPWL system (Eq. 5) with symbolic right-hand sides.

    Parameters
    ----------
    slow : sequence of sympy.Symbol
        Slow states x1..xs.
    fast : sequence of sympy.Symbol
        Fast states y1..yf.
    f_plus, f_minus : sympy Matrix, shape (s, 1)
        ẋ in regions + and − (a list of expressions is accepted).
    g_plus, g_minus : sympy Matrix, shape (f, 1)
        ε ẏ in regions + and −.
    switching : sympy.Expr
        h(x, y), linear and homogeneous in the states; region + where h ≥ 0.
    params : mapping Symbol (or name) → float
        Default value of every parameter that occurs in the expressions.
    name : str

    Notes
    -----
    The expressions may contain the states, :data:`t`, :data:`epsilon`, :data:`Omega` and the
    parameters.  They must be affine in the states with coefficients free of t and Ω and
    polynomial in ε (the blocks A, B±, C, D± of Eq. 27); the state-free part (the forcing) must be
    a trigonometric polynomial in Ωt with coefficients polynomial in ε and Ω, and the same in both
    regions.  The two regions may differ only along the switching direction (continuity,
    Appendix A).  Violations raise :class:`~pwlreduce.errors.ParameterError`,
    :class:`~pwlreduce.errors.DimensionError` or :class:`~pwlreduce.errors.ContinuityError`.
    """

    slow: tuple[sympy.Symbol, ...]
    fast: tuple[sympy.Symbol, ...]
    f_plus: sympy.ImmutableMatrix
    f_minus: sympy.ImmutableMatrix
    g_plus: sympy.ImmutableMatrix
    g_minus: sympy.ImmutableMatrix
    switching: sympy.Expr
    params: Mapping[sympy.Symbol, float] = field(default_factory=dict)
    name: str = "system"

    def __post_init__(self):
        slow, fast = tuple(self.slow), tuple(self.fast)
        for label, group in (("slow", slow), ("fast", fast)):
            if not group:
                raise DimensionError(f"SymbolicSystem: '{label}' must list at least one state symbol")
            if not all(isinstance(s, sympy.Symbol) for s in group):
                raise ParameterError(f"SymbolicSystem: '{label}' must be a sequence of sympy Symbols, got {group!r}")
        if len(set(slow + fast)) != len(slow + fast):
            raise ParameterError(f"SymbolicSystem: the state symbols must be distinct, got {slow + fast}")
        object.__setattr__(self, "slow", slow)
        object.__setattr__(self, "fast", fast)
        for side in SIDES:
            object.__setattr__(self, f"f_{side}", _column(getattr(self, f"f_{side}"), len(slow), f"f_{side}"))
            object.__setattr__(self, f"g_{side}", _column(getattr(self, f"g_{side}"), len(fast), f"g_{side}"))
        object.__setattr__(self, "switching", sympy.sympify(self.switching))
        object.__setattr__(self, "params", MappingProxyType(self._resolve_param_keys(self.params)))
        self._check_symbols()
        self._structure  # validates linearity, forcing and continuity

    def _resolve_param_keys(self, params: Mapping) -> dict[sympy.Symbol, float]:
        used = {s.name: s for s in self._free_symbols()}
        out = {}
        for key, value in dict(params).items():
            sym = key if isinstance(key, sympy.Symbol) else used.get(str(key)) or parameter_symbol(str(key))
            try:
                out[sym] = float(value)
            except (TypeError, ValueError):
                raise ParameterError(
                    f"SymbolicSystem: default of parameter '{sym}' must be a number, got {value!r}"
                ) from None
        return dict(sorted(out.items(), key=lambda kv: kv[0].name))

    def _free_symbols(self) -> set:
        syms = set(self.switching.free_symbols)
        for side in SIDES:
            syms |= self.f(side).free_symbols | self.g(side).free_symbols
        return syms

    def _check_symbols(self) -> None:
        reserved = set(self.states) | {t, epsilon, Omega}
        clash = sorted(s.name for s in set(self.params) & reserved)
        if clash:
            raise ParameterError(
                f"SymbolicSystem: {', '.join(clash)} cannot be a parameter (a state, t, epsilon or Omega); "
                "remove it from 'params'"
            )
        allowed = reserved | set(self.params)
        stray = sorted(self._free_symbols() - allowed, key=lambda s: s.name)
        if stray:
            hints = []
            for s in stray:
                if s.name in _INDEPENDENT:
                    hints.append(f"'{s}' must be pwlreduce.symbolic.{s.name} (same name, other assumptions)")
                else:
                    hints.append(f"'{s}' is neither a state, t, epsilon, Omega nor a key of 'params'")
            raise ParameterError("SymbolicSystem: unknown symbol(s) in the expressions: " + "; ".join(hints))

    # -- access -------------------------------------------------------------------------------
    def f(self, side: str) -> sympy.ImmutableMatrix:
        """f± (ẋ) of one region."""
        return getattr(self, f"f_{_check_side(side)}")

    def g(self, side: str) -> sympy.ImmutableMatrix:
        """g± (ε ẏ) of one region."""
        return getattr(self, f"g_{_check_side(side)}")

    def rhs(self, side: str) -> sympy.ImmutableMatrix:
        """[f±; g±], shape (s + f, 1)."""
        return self.f(side).col_join(self.g(side))

    def parameter_values(self, values: Mapping | None = None) -> dict[str, float]:
        """Defaults overridden by ``values`` (keyed by name or Symbol), as ``{name: float}``.

        Raises
        ------
        ParameterError
            For a name that is not a parameter of the system (the message lists the valid ones),
            or a value that is not a finite number.
        """
        return parameter_values(self.name, {s.name: v for s, v in self.params.items()}, values)

    # -- affine structure and the numeric template (cached) -----------------------------------
    @cached_property
    def _structure(self) -> _Structure:
        states = sympy.Matrix(self.states)
        K, forcing_rows = {}, {}
        for side in SIDES:
            rhs = self.rhs(side)
            J = rhs.jacobian(states)  # K± of Eq. (27), ε still symbolic
            polys = {}
            for i, j in np.ndindex(J.shape):
                entry = J[i, j]
                where = f"the coefficient of {self.states[j]} in row {i} ({self._row_name(i)}) of region {side}"
                bad = sorted(entry.free_symbols & (set(self.states) | {t, Omega}), key=str)
                if bad:
                    kind = "not affine in the states" if set(bad) & set(self.states) else "not time-invariant"
                    raise ParameterError(
                        f"SymbolicSystem: {where} depends on {', '.join(map(str, bad))}: the system is {kind} "
                        "(only the state-free forcing may depend on t and Omega)"
                    )
                polys[i, j] = _poly_terms(entry, (epsilon,), where)
            degree = max((p for terms in polys.values() for (p,), _ in terms), default=0)
            coeffs = [sympy.zeros(*J.shape) for _ in range(degree + 1)]
            for (i, j), terms in polys.items():
                for (p,), val in terms:
                    coeffs[p][i, j] = val
            K[side] = tuple(sympy.ImmutableMatrix(cf) for cf in coeffs)
            forcing_rows[side] = rhs.xreplace({s: 0 for s in self.states})
        diff = (forcing_rows["plus"] - forcing_rows["minus"]).applyfunc(sympy.simplify)
        if any(e != 0 for e in diff):
            raise ContinuityError(
                "SymbolicSystem: the forcing (state-free part) must be the same in both regions, "
                f"f/g differ by {list(diff)} at zero state"
            )
        normal = sympy.ImmutableMatrix([sympy.diff(self.switching, s) for s in self.states])
        if self.switching.xreplace({s: 0 for s in self.states}) != 0 or (
            normal.free_symbols & (set(self.states) | {t, epsilon, Omega})
        ):
            raise ParameterError(
                f"SymbolicSystem: 'switching' must be linear and homogeneous in the states with "
                f"constant coefficients (h(0) = 0), got {self.switching}"
            )
        if all(e == 0 for e in normal):
            raise ParameterError("SymbolicSystem: 'switching' does not depend on the states")
        self._check_continuity(K, normal)
        forcing: dict[tuple[int, int, int, int], sympy.Expr] = {}
        for row, expr in enumerate(forcing_rows["plus"]):
            where = f"the forcing of row {row} ({self._row_name(row)})"
            for col, coef in _harmonics(expr, where).items():
                for (pe, po), val in _poly_terms(coef, (epsilon, Omega), where + " (its coefficients)"):
                    forcing[(pe, po, row, col)] = val
        n_harm = max([1] + [(col + 1) // 2 for (_, _, _, col) in forcing])
        return _Structure(MappingProxyType(K), MappingProxyType(forcing), n_harm, normal)

    def _row_name(self, i: int) -> str:
        return f"d{self.slow[i]}/dt" if i < self.n_slow else f"epsilon*d{self.fast[i - self.n_slow]}/dt"

    def _check_continuity(self, K, normal) -> None:
        """K+ − K− = u nᵀ at every power of ε (Appendix A)."""
        n = sympy.Matrix(normal)
        proj = sympy.eye(len(n)) - n * n.T / (n.T * n)[0, 0]
        zero = sympy.zeros(len(n), len(n))
        for p in range(max(len(K["plus"]), len(K["minus"]))):
            Kp = K["plus"][p] if p < len(K["plus"]) else zero
            Km = K["minus"][p] if p < len(K["minus"]) else zero
            off = ((Kp - Km) * proj).applyfunc(sympy.simplify)
            bad = [(i, j) for i in range(off.rows) for j in range(off.cols) if off[i, j] != 0]
            if bad:
                shown = "; ".join(self._entry_text(i, j, p, off[i, j]) for i, j in bad[:4]) + (
                    "; …" if len(bad) > 4 else ""
                )
                raise ContinuityError(
                    f"SymbolicSystem: the two regions differ off the switching direction at {shown}: the right-hand "
                    "sides of the two regions may differ only by a multiple of the switching function, so that they "
                    "agree where it vanishes"
                )

    def _entry_text(self, i: int, j: int, power: int, value) -> str:
        """``B[0][0] = K[0][2] (the y1 coefficient of dx1/dt: plus − minus = -1/2)`` of an entry of K."""
        s = self.n_slow
        block = ("A" if j < s else "B") if i < s else ("C" if j < s else "D")
        col = self.slow[j] if j < s else self.fast[j - s]
        term = "" if power == 0 else (" times epsilon" if power == 1 else f" times epsilon**{power}")
        return (
            f"{block}[{i if i < s else i - s}][{j if j < s else j - s}] = K[{i}][{j}] (the {col} coefficient{term} of "
            f"{self._row_name(i)}: plus − minus = {value})"
        )

    @cached_property
    def _numeric(self) -> _NumericTemplate:
        st = self._structure
        n = self.n_slow + self.n_fast
        deg = max(len(v) for v in st.K.values())
        n_eps = 1 + max([0] + [key[0] for key in st.forcing])
        n_om = 1 + max([0] + [key[1] for key in st.forcing])
        shapes = ((deg, n, n), (deg, n, n), (n_eps, n_om, n, basis_size(st.n_harmonics)), (n,))
        entries: list[tuple[int, sympy.Expr]] = []
        offset = 0
        for side in SIDES:
            for p, mat in enumerate(st.K[side]):
                for idx, e in enumerate(mat):
                    if e != 0:
                        entries.append((offset + p * n * n + idx, e))
            offset += deg * n * n
        for key, e in st.forcing.items():
            entries.append((offset + int(np.ravel_multi_index(key, shapes[2])), e))
        offset += int(np.prod(shapes[2]))
        entries += [(offset + i, e) for i, e in enumerate(st.normal) if e != 0]
        args = tuple(self.params)
        func = sympy.lambdify(args, [e for _, e in entries], modules="numpy", cse=True)
        return _NumericTemplate(
            func, np.array([i for i, _ in entries], dtype=int), shapes, analytic([e for _, e in entries])
        )


#: the functions of a system file's expressions that are not analytic (|x| has no complex step)
_NOT_ANALYTIC = (sympy.Abs, sympy.sign)


def analytic(exprs) -> bool:
    """Whether the expressions are analytic in their symbols (no Abs or sign)."""
    return not any(sympy.sympify(e).has(*_NOT_ANALYTIC) for e in exprs)


def check_analytic(is_analytic: bool, dtype) -> None:
    """Refuse complex parameter values (a complex step) for expressions that are not analytic.

    Raises
    ------
    TypeError
        A complex value and ``abs``/``sign`` in the expressions (the complex step's caller then
        takes finite differences).
    """
    if not is_analytic and np.issubdtype(dtype, np.complexfloating):
        raise TypeError("the system's expressions use abs or sign, which a complex step does not carry through")


def _check_side(side: str) -> str:
    if side not in SIDES:
        raise ParameterError(f"argument 'side' must be 'plus' or 'minus', got {side!r}")
    return side


# -- numeric system ----------------------------------------------------------------------------
def to_numeric(system: SymbolicSystem, values: Mapping | None = None, eps: float | None = None) -> CPWLSystem:
    """The numeric :class:`CPWLSystem` of a symbolic system at given parameter values.

    K± = ∂[f±; g±]/∂[x; y] is stored by its ε-coefficients, the forcing [f; g] at zero state in the
    harmonic basis with coefficients polynomial in ε and Ω, the switching normal is ∇h.

    Parameters
    ----------
    system : SymbolicSystem
    values : mapping name (or Symbol) → float, optional
        Overrides of ``system.params``.
    eps : float
        The numeric ε of the system (required).

    Returns
    -------
    CPWLSystem
        With ``params`` the values used, ``state_names`` the symbol names, ``name`` the system's.

    Raises
    ------
    ParameterError
        If ``eps`` is missing or a key of ``values`` is not a parameter (the message lists them).
    """
    if eps is None:
        raise ParameterError(
            f"to_numeric: argument 'eps' (the numeric value of ε) is required for model '{system.name}', e.g. eps=0.01"
        )
    numbers = system.parameter_values(values)
    try:
        with np.errstate(all="raise"):
            K_plus, K_minus, coef, normal = system._numeric.evaluate(tuple(numbers.values()))
    except ArithmeticError as exc:  # ZeroDivisionError, OverflowError, FloatingPointError
        raise ParameterError(
            f"model '{system.name}': {_failing_entry(system, numbers)} cannot be evaluated at "
            f"{', '.join(f'{k} = {v:g}' for k, v in numbers.items())} ({type(exc).__name__}: {exc})"
        ) from None
    return CPWLSystem(
        system.n_slow,
        EpsPoly(K_plus),
        EpsPoly(K_minus),
        Forcing(coef),
        normal,
        eps,
        state_names=tuple(s.name for s in system.states),
        params=numbers,
        name=system.name,
    )


def _failing_entry(system: SymbolicSystem, numbers: Mapping[str, float]) -> str:
    """Where a numeric evaluation fails: "the entry K_plus[1,0] (ε^0 term) = 1/a", or "an entry"."""
    st = system._structure
    subs = {sym: sympy.Float(numbers[sym.name]) for sym in system.params}
    names = [s.name for s in system.states]
    for side in SIDES:
        for p, mat in enumerate(st.K[side]):
            for (i, j), e in np.ndenumerate(np.array(mat.tolist(), dtype=object)):
                if e != 0 and not _finite(e, subs):
                    return f"the coefficient of {names[j]} in the row of {names[i]} (region {side}, ε^{p} term), {e},"
    for (pe, po, row, col), e in st.forcing.items():
        if not _finite(e, subs):
            return f"the forcing of {names[row]}, {e},"
    return "an entry of the system"


def _finite(expr: sympy.Expr, subs: dict) -> bool:
    try:
        value = complex(expr.xreplace(subs).evalf())
    except (ArithmeticError, TypeError, ValueError):
        return False
    return bool(np.isfinite(value.real) and np.isfinite(value.imag) and abs(value) <= 1e300)
