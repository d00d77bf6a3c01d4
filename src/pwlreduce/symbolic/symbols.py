"""The canonical sympy symbols of pwlreduce, parsing printed expressions back, and tidy printing.

t, ε and Ω, the parameter symbols of the paper's models (:data:`PARAMETER_SYMBOLS`) and the state
symbols ``x1.., y1..`` carry assumptions (real or positive), so expressions must be built from
these symbols, or parsed with :func:`parse_expression`, to compare equal.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from types import MappingProxyType
from typing import TYPE_CHECKING

import sympy
from sympy.simplify.fu import TR8

if TYPE_CHECKING:
    from .system import SymbolicSystem

__all__ = [
    "t",
    "epsilon",
    "Omega",
    "m",
    "k",
    "c",
    "c_plus",
    "c_minus",
    "k_plus",
    "k_minus",
    "R",
    "PARAMETER_SYMBOLS",
    "state_symbols",
    "parameter_symbol",
    "parse_expression",
    "latex",
    "to_json_strings",
]

# -- canonical symbols -------------------------------------------------------------------------
t = sympy.Symbol("t", real=True)
epsilon = sympy.Symbol("epsilon", positive=True)
Omega = sympy.Symbol("Omega", positive=True)
m, k, c, c_plus, c_minus, k_plus, k_minus, R = sympy.symbols("m k c c_plus c_minus k_plus k_minus R", positive=True)

#: the parameter symbols of the paper's models, by name
PARAMETER_SYMBOLS: Mapping[str, sympy.Symbol] = MappingProxyType(
    {s.name: s for s in (m, k, c, c_plus, c_minus, k_plus, k_minus, R)}
)
_INDEPENDENT = {s.name: s for s in (t, epsilon, Omega)}
_STATE_NAME = re.compile(r"^[xy][1-9][0-9]*$")

_LATEX_NAMES = {
    epsilon: r"\varepsilon",
    c_plus: "c^{+}",
    c_minus: "c^{-}",
    k_plus: "k^{+}",
    k_minus: "k^{-}",
}


def _state_symbol(name: str) -> sympy.Symbol:
    return sympy.Symbol(name, real=True)


def state_symbols(n_slow: int, n_fast: int) -> tuple[tuple[sympy.Symbol, ...], tuple[sympy.Symbol, ...]]:
    """The canonical state symbols ``(x1..xs), (y1..yf)`` (real)."""
    return (
        tuple(_state_symbol(f"x{i + 1}") for i in range(n_slow)),
        tuple(_state_symbol(f"y{i + 1}") for i in range(n_fast)),
    )


def parameter_symbol(name: str) -> sympy.Symbol:
    """The canonical symbol of a parameter: one of :data:`PARAMETER_SYMBOLS`, else a new positive symbol."""
    return PARAMETER_SYMBOLS.get(name) or sympy.Symbol(name, positive=True)


def parse_expression(text: str, system: SymbolicSystem | None = None) -> sympy.Expr:
    """Parse a printed expression back into the symbols of this module.

    ``t``, ``epsilon``, ``Omega``, the names of :data:`PARAMETER_SYMBOLS` and state names
    ``x1, x2, …, y1, …`` become the canonical symbols; with ``system`` its own state and parameter
    symbols take precedence.  Other names stay plain sympy symbols.  For any expression ``e`` built
    from these symbols, ``parse_expression(str(e)) == e`` up to simplification.

    Parameters
    ----------
    text : str
    system : SymbolicSystem, optional

    Returns
    -------
    sympy.Expr
    """
    names: dict[str, sympy.Basic] = {**_INDEPENDENT, **PARAMETER_SYMBOLS}
    if system is not None:
        names.update({s.name: s for s in system.states + tuple(system.params)})
    expr = sympy.sympify(text, locals=names)
    stray = {s: _state_symbol(s.name) for s in expr.free_symbols if s.name not in names and _STATE_NAME.match(s.name)}
    return expr.xreplace(stray) if stray else expr


# -- tidy printing -----------------------------------------------------------------------------
def tidy(expr: sympy.Expr, states: Sequence[sympy.Symbol]) -> sympy.Expr:
    """Expand (trig products into harmonics), then collect on the states and on cos/sin(jΩt):
    coefficients read like the paper's, e.g. ``x1*(c_plus**2/(k*m) - 1)`` in Eq. (17)."""
    e = sympy.expand(TR8(sympy.expand(expr)))
    trig = sorted(e.atoms(sympy.sin, sympy.cos), key=sympy.default_sort_key)
    return sympy.collect(e, list(states) + trig)


def _latex_name(name: str) -> str:
    r"""A parameter's name in LaTeX as one symbol: a multi-letter base upright (``gap`` →
    ``\mathrm{gap}``, not g·a·p), a Greek one as its letter, the parts after ``_`` a subscript
    (``plus``/``minus`` a superscript ±): ``zeta_f_minus`` → ``\zeta_{f}^{-}``."""
    from sympy.printing.latex import greek_letters_set

    base, *subs = name.split("_")
    if base.lower() in greek_letters_set:
        out = "\\" + ("var" + base if base == "epsilon" else base)
    elif len(base) > 1:
        out = rf"\mathrm{{{base}}}"
    else:
        out = base
    sign = {"plus": "+", "minus": "-"}
    low = [p for p in subs if p not in sign]
    high = [sign[p] for p in subs if p in sign]
    if low:
        out += "_{" + ",".join(low) + "}"
    if high:
        out += "^{" + "".join(high) + "}"
    return out


def latex(expr) -> str:
    """LaTeX of an expression or matrix in the paper's notation (ε, c⁺, k⁻, …); a parameter with a
    multi-letter name (``gap``, ``k_b``, ``zeta_f_minus``) is one symbol (:func:`_latex_name`)."""
    names = dict(_LATEX_NAMES)
    atoms = expr.free_symbols if hasattr(expr, "free_symbols") else set()
    for sym in atoms:
        if sym not in names and isinstance(sym, sympy.Symbol) and not _STATE_NAME.match(sym.name):
            names[sym] = _latex_name(sym.name)
    return sympy.latex(expr, symbol_names=names)


def to_json_strings(matrix) -> list:
    """``str()`` of the entries: a flat list for a vector (or a single expression), else a list of rows.

    The strings are sympy-parsable in ``x1, x2, …, t, epsilon, Omega`` and the parameter names
    (see :func:`parse_expression`).
    """
    if not isinstance(matrix, sympy.MatrixBase):
        if isinstance(matrix, (list, tuple)):
            return [str(sympy.sympify(e)) for e in matrix]
        return [str(sympy.sympify(matrix))]
    if 1 in matrix.shape:
        return [str(e) for e in matrix]
    return [[str(e) for e in matrix.row(i)] for i in range(matrix.rows)]
