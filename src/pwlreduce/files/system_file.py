"""Read a user's slow–fast CPWL system from a TOML file into a :class:`~pwlreduce.symbolic.SymbolicSystem`.

The file is parsed into symbolic form, so ``pwlreduce derive --system FILE`` can print closed-form
manifolds in the file's parameters and ``--set NAME=VALUE`` can override them.
:meth:`SystemFile.build` (or :func:`~pwlreduce.symbolic.to_numeric`) gives the numeric
:class:`~pwlreduce.system.CPWLSystem`.

File format
-----------
Top level (all optional except the system itself)::

    name = "quarter-car"          # str; default: the file's stem
    description = "..."           # str, for reports
    eps = 0.1                     # default ε (a number > 0); --eps overrides it

    [parameters]                  # name → default value (numbers); usable in expressions
    m = 1.0
    c_plus = 0.1

The linear parts are given in **one** of two forms.

``[blocks]`` — the blocks of Eq. (27), slow states first::

    [blocks]
    slow = ["x1", "x2"]           # state names (optional; default x1, x2, … and y1, y2, …)
    fast = ["y1", "y2"]
    A = [[0, 1], ["-k/m", 0]]     # s × s, shared by both regions ...
    B_plus  = [[0, 0], ["epsilon*k/m", "-c_plus/m"]]     # ... or per region: X_plus and X_minus
    B_minus = [[0, 0], ["epsilon*k/m", "-c_minus/m"]]    # (s × f)
    C = ...                       # f × s
    D_plus = ...                  # f × f
    D_minus = ...

  so that ẋ = A± x + B± y + r1(t) and ε ẏ = C± x + D± y + r2(t).

``[regions]`` — full-state matrices in the user's ordering of the states::

    [regions]
    names = ["x", "q", "v"]       # optional; default: x1.. for the slow, y1.. for the fast states
    slow = [0, 2]                 # 0-based indices of the slow states
    fast = [1]                    # ... and of the fast states (together each index once)
    K_plus  = [[...], [...], [...]]   # n × n, rows = d/dt of a slow state or ε d/dt of a fast one
    K_minus = [[...], [...], [...]]   # (the scaled form of Eq. 5)

  The system built from such a file orders its states **slow first, then fast**, each group in
  the order of ``names``: the example gives ``state_names == ("x", "v", "q")``.  Initial states
  (``z0``, ``--x0``), trajectories, output columns and FRC files use that order; only
  ``switching.normal`` and the matrices are read in the file's order.

Matrix entries are numbers or strings that sympy parses in the parameter names and ``epsilon``
(e.g. ``"epsilon*k/m"``, ``"-c_plus/m*(1 + epsilon)"``); every entry must be a polynomial in
``epsilon`` (a stiffness k/ε of a fast row is written k, as in Eq. 5).  Functions ``sqrt, exp, log,
sin, cos, tan, atan, sinh, cosh, tanh, Abs`` and ``pi`` are available; ``**`` and ``^`` are powers.
A 1 × 1 block may be a bare number or string.  Limits (against runaway work): an expression has at
most 1000 characters, a number in it at most 10^100 in magnitude (so is a number written as such in
a normal, a gain or an offset), and a power with a numeric exponent an exponent of magnitude at most
64 (``x**2``, ``(1 + epsilon)**3``; not ``9**9**9``).  Parameter names are read in the file's own
namespace: ``N``, ``E``, ``I``, ``S``, ``beta`` or ``gamma`` are parameters like any other, not
sympy's objects; ``t``, ``epsilon``, ``eps``, ``Omega`` and the function names above are reserved.
``eps``, when given, is at least 1e-12.

The switching hyperplane, in the same ordering of the states (``[blocks]``: slow then fast;
``[regions]``: the user's ordering)::

    [switching]
    normal = [0, 0, 0, 1]         # region + where normal · state ≥ 0 (entries: numbers or
                                  # expressions in the parameters)

Several piecewise-linear elements (hinge form, :mod:`pwlreduce.system.hinge`) instead of ``[switching]``:
the linear part is given with **one** set of matrices — ``[blocks]`` with ``A``, ``B``, ``C``, ``D``
(no ``_plus``/``_minus``), or ``[regions]`` with ``names``, ``slow``, ``fast`` and ``K`` (the n × n
linear part, no ``K_plus``/``K_minus``) — and each element is one table adding
``gain(ε) · max(0, normal · state + offset)`` to the right-hand side::

    [[element]]
    name = "gap+"                 # optional; default e1, e2, …; no spaces or commas, and not
                                  # only '+' and '-' (a region label such as "+-")
    normal = { x1 = 1 }           # a vector in the file's state ordering, or {state = entry} (rest 0);
                                  # entries numbers or expressions in the parameters
    offset = "-delta"             # optional, default 0: active where normal · state + offset ≥ 0
    gain = { x2 = "-ks/m", y2 = "ks/m" }   # vector or table like normal, polynomial in epsilon

  At most 12 elements; region labels such as ``"+-"`` have character j ``+`` where element j is
  active (``clearance.toml`` is a clearance: two elements with offsets −δ and normals ±x1).  A
  normal's scale does not matter: one whose largest entry is outside [1/16, 16] is normalised
  exactly, by a power of two, with its offset and gain (:class:`~pwlreduce.system.hinge.Element`).
  The file then gives a :class:`~pwlreduce.symbolic.hinge.SymbolicHingeSystem` and
  :meth:`SystemFile.build` a :class:`~pwlreduce.system.hinge.HingeSystem`; ``[switching]`` and
  ``[[element]]`` cannot be combined.

Forcing, any number of terms (none: unforced)::

    [[forcing]]
    state = "y2"                  # a state name, or its 0-based index in the ordering above
    kind = "sin"                  # "const", "cos" or "sin"
    harmonic = 1                  # 1 ≤ j ≤ 64 of cos(j Ω t) / sin(j Ω t); default 1; not for "const"
    amplitude = "-k*R/m"          # number or expression in the parameters, epsilon and Omega

Each term adds ``amplitude · cos(j Ω t)`` (or sin, or the constant) to the row of that state; for a
fast state that is the row of ε ẏ.  The amplitude must be a polynomial in ``epsilon`` and ``Omega``
(base excitation R sin Ωt of a displacement enters as ``"R*Omega"`` with kind ``"cos"``).

Errors
------
A malformed file raises :class:`~pwlreduce.errors.SystemFileError` with a one-line message that
names the key, e.g. ``system file ex.toml: key 'blocks.B_plus' must be a 2×2 matrix, got 3 rows``.
A system whose regions do not meet continuously raises
:class:`~pwlreduce.errors.ContinuityError` (prefixed with the file name); a singular fast block
D± is reported by :class:`~pwlreduce.system.CPWLSystem` on conversion
(:class:`~pwlreduce.errors.SingularFastBlockError`).  Unreadable files raise ``OSError``.

Why one module of ~600 lines: an eighth of it is this format reference, and most of the rest is
one reader class whose expression, matrix and table methods all raise through the same key-naming
errors, so expression parsing and the file schema have no seam that would not split that class.
"""

from __future__ import annotations

import keyword
import math
import os
import re
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, overload

import sympy
from sympy.parsing.sympy_parser import convert_xor, parse_expr, rationalize, standard_transformations

from .. import symbolic
from .._util import MIN_EPS
from ..errors import ContinuityError, ParameterError, PwlReduceError, SystemFileError
from ..symbolic import SymbolicSystem, to_numeric
from ..symbolic.hinge import SymbolicHingeSystem, hinge_to_numeric
from ..symbolic.system import MAX_HARMONIC
from .element_tables import MAX_NUMBER, ElementTables

__all__ = ["SystemFile", "load_system", "load_system_text", "read_system_file", "read_system_text"]

_TOP_KEYS = ("name", "description", "eps", "parameters", "blocks", "regions", "switching", "element", "forcing")
_BLOCK_NAMES = ("A", "B", "C", "D")
_BLOCK_KEYS = ("slow", "fast") + tuple(f"{b}{s}" for b in _BLOCK_NAMES for s in ("", "_plus", "_minus"))
_FORCING_KEYS = ("state", "kind", "harmonic", "amplitude")
_KINDS = ("const", "cos", "sin")

#: functions and constants usable in expressions
_FUNCTIONS: dict[str, Any] = {
    "sqrt": sympy.sqrt,
    "exp": sympy.exp,
    "log": sympy.log,
    "sin": sympy.sin,
    "cos": sympy.cos,
    "tan": sympy.tan,
    "atan": sympy.atan,
    "sinh": sympy.sinh,
    "cosh": sympy.cosh,
    "tanh": sympy.tanh,
    "Abs": sympy.Abs,
    "abs": sympy.Abs,
    "pi": sympy.pi,
}
_RESERVED = {"t": symbolic.t, "epsilon": symbolic.epsilon, "eps": symbolic.epsilon, "Omega": symbolic.Omega}
_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")
_TOKEN = re.compile(
    r"(?P<name>[A-Za-z_][A-Za-z0-9_]*)"
    r"|(?P<number>(?:\d+\.\d*|\.\d+|\d+)(?:[eE][+-]?\d+)?)"
    r"|(?P<op>\*\*|[-+*/^()])"
    r"|(?P<space>\s+)"
    r"|(?P<other>.)"
)
_TRANSFORMS = standard_transformations + (convert_xor, rationalize)
#: expression limits (module docstring): characters, |numeric exponent|, |number|
MAX_EXPRESSION_LENGTH = 1000
MAX_EXPONENT = 64


# -- result ------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class SystemFile:
    """A system read from a TOML file.

    Attributes
    ----------
    system : SymbolicSystem or SymbolicHingeSystem
        In the file's names; slow states first, then fast (for ``[regions]`` files the states are
        taken from the user's ordering into that order).  A file with ``[[element]]`` tables gives
        a :class:`~pwlreduce.symbolic.hinge.SymbolicHingeSystem`.
    eps : float or None
        The file's default ε (``eps = ...``), None if it sets none.
    source : str
        The path (or ``"<string>"``) used in messages.
    description : str
    """

    system: SymbolicSystem | SymbolicHingeSystem
    eps: float | None
    source: str
    description: str = ""

    @property
    def name(self) -> str:
        return self.system.name

    @property
    def is_hinge(self) -> bool:
        """Whether the file has ``[[element]]`` tables (its system is a HingeSystem)."""
        return isinstance(self.system, SymbolicHingeSystem)

    def build(self, eps: float | None = None, values: Mapping[str, float] | None = None):
        """The numeric system at ``eps`` (default: the file's) with parameter overrides ``values``:
        a :class:`CPWLSystem`, or a :class:`~pwlreduce.system.hinge.HingeSystem` for ``[[element]]`` files.

        Raises
        ------
        ParameterError
            If neither ``eps`` nor the file gives ε, or a key of ``values`` is not a parameter.
        """
        if eps is None:
            eps = self.eps
        if eps is None:
            raise ParameterError(f"system file {self.source} sets no 'eps': give ε explicitly (command line: --eps E)")
        if isinstance(self.system, SymbolicHingeSystem):
            return hinge_to_numeric(self.system, values, eps)
        return to_numeric(self.system, values, eps)


#: the largest system file read (the largest shipped one is a few kB)
MAX_SYSTEM_FILE_BYTES = 2**20


def read_system_file(path: str | os.PathLike) -> SystemFile:
    """Read a system file (see the module docstring for the format).

    Raises
    ------
    SystemFileError
        For a malformed file (the message names the key).
    ContinuityError
        If the two regions do not meet continuously on the switching hyperplane.
    ParameterError
        If ``path`` is not a path.
    OSError
        If the file cannot be read.
    """
    if not isinstance(path, (str, os.PathLike)):
        raise ParameterError(
            f"read_system_file: argument 'path' must be the path of a TOML file (str or os.PathLike), "
            f"got {type(path).__name__}"
        )
    path = Path(path)
    if path.exists() and not path.is_file():  # (/dev/zero is read until memory runs out, a FIFO waits)
        raise SystemFileError(f"system file {path}: not a regular file; give the path of a TOML file")
    with open(path, "rb") as fh:
        data = fh.read(MAX_SYSTEM_FILE_BYTES + 1)
    if len(data) > MAX_SYSTEM_FILE_BYTES:
        raise SystemFileError(
            f"system file {path}: larger than {MAX_SYSTEM_FILE_BYTES // 2**20} MiB; a system file is a short TOML text"
        )
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise SystemFileError(f"system file {path}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    return read_system_text(text, source=str(path), default_name=path.stem)


def read_system_text(text: str, source: str = "<string>", default_name: str = "system") -> SystemFile:
    """Read a system from TOML text; ``source`` names it in error messages."""
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SystemFileError(f"system file {source}: invalid TOML: {exc}") from None
    return _Reader(doc, source, default_name).read()


def load_system(path: str | os.PathLike) -> SymbolicSystem | SymbolicHingeSystem:
    """The :class:`SymbolicSystem` of a system file (its ``eps`` is in :func:`read_system_file`)."""
    return read_system_file(path).system


def load_system_text(text: str, source: str = "<string>") -> SymbolicSystem | SymbolicHingeSystem:
    """The :class:`SymbolicSystem` of TOML text."""
    return read_system_text(text, source).system


# -- the reader --------------------------------------------------------------------------------
def _describe(value) -> str:
    if isinstance(value, bool):
        return f"the boolean {str(value).lower()}"
    if isinstance(value, dict):
        return "a table"
    if isinstance(value, list):
        return f"a list of {len(value)} entries"
    if isinstance(value, str):
        return f"the string {value!r}"
    return f"{type(value).__name__} {value!r}"


class _TooLarge(Exception):
    """An expression beyond the limits of the module docstring (the message says which)."""


def _check_size(expr) -> float:
    """log2 of an upper bound of |value| for a numeric (sub)expression, 0 for a symbolic one.

    Walks an unevaluated parse tree bottom-up without computing powers.

    Raises
    ------
    _TooLarge
        For a numeric exponent above :data:`MAX_EXPONENT` or a number beyond 2^4096.
    """
    if isinstance(expr, sympy.Rational):
        return max(math.log2(abs(int(expr.p)) + 1), math.log2(int(expr.q)))
    if isinstance(expr, sympy.Float):
        return math.log2(abs(float(expr)) + 1) if math.isfinite(float(expr)) else math.inf
    sizes = [_check_size(a) for a in expr.args]
    if isinstance(expr, sympy.Pow):
        base, exponent = expr.args
        if exponent.is_number:
            if sizes[1] > math.log2(MAX_EXPONENT + 1) or abs(float(exponent.evalf())) > MAX_EXPONENT:
                raise _TooLarge(f"a power with an exponent above {MAX_EXPONENT} in magnitude ({exponent})")
            size = abs(float(exponent.evalf())) * sizes[0] if base.is_number else 0.0
        else:
            size = 0.0
    else:
        size = sum(sizes) + math.log2(len(sizes) + 1) if expr.is_number else 0.0
    if size > 4096:
        raise _TooLarge("a number beyond 2**4096")
    return size


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


class _Reader(ElementTables):
    def __init__(self, doc: dict, source: str, default_name: str):
        self.doc = doc
        self.source = source
        self.default_name = default_name
        self.params: dict[str, sympy.Symbol] = {}
        self.state_syms: dict[str, sympy.Symbol] = {}

    # -- messages ---------------------------------------------------------------------------
    def fail(self, key: str, problem: str) -> SystemFileError:
        return SystemFileError(f"system file {self.source}: key '{key}' {problem}")

    def fail_file(self, problem: str) -> SystemFileError:
        return SystemFileError(f"system file {self.source}: {problem}")

    def check_keys(self, table: dict, allowed: tuple, prefix: str) -> None:
        for key in table:
            if key not in allowed:
                full = f"{prefix}.{key}" if prefix else key
                raise self.fail(full, f"is not known; expected one of: {', '.join(allowed)}")

    @overload
    def table(self, key: str, required: Literal[True]) -> dict: ...
    @overload
    def table(self, key: str, required: bool = False) -> dict | None: ...
    def table(self, key: str, required: bool = False) -> dict | None:
        value = self.doc.get(key)
        if value is None:
            if required:
                raise self.fail_file(f"key '{key}' is missing (a [{key}] table)")
            return None
        if not isinstance(value, dict):
            raise self.fail(key, f"must be a table ([{key}]), got {_describe(value)}")
        return value

    # -- top level --------------------------------------------------------------------------
    def read(self) -> SystemFile:
        """The system of the file.  Its independent parts (the top-level keys, ``[parameters]``, then
        the system's table, then the forcing and the switching or elements) are each read even when
        an earlier one failed, so that every error of those parts is reported in one run (one
        :class:`SystemFileError` listing them); a part that needs a failed one is not read."""
        errors: list[SystemFileError] = []

        def attempt(read, default=None):
            try:
                return read()
            except SystemFileError as exc:
                errors.append(exc)
                return default

        def stop_if_failed() -> None:
            if errors:
                raise self._combined(errors)

        doc = self.doc
        attempt(lambda: self.check_keys(doc, _TOP_KEYS, ""))
        name = attempt(self.read_name, self.default_name)
        description = attempt(self.read_description, "")
        eps = attempt(self.read_eps)
        defaults = attempt(self.read_parameters)
        if defaults is None:  # (the system's tables are read in its parameters)
            stop_if_failed()

        blocks, regions = self.table("blocks"), self.table("regions")
        if blocks is not None and regions is not None:
            raise self.fail_file("give either [blocks] or [regions], not both")
        if blocks is None and regions is None:
            raise self.fail_file("the system is missing: give a [blocks] or a [regions] table")
        hinge = "element" in doc
        if hinge and "switching" in doc:
            raise self.fail_file(
                "give either [switching] (one switching hyperplane) or [[element]] tables (any number of "
                "piecewise-linear elements), not both"
            )
        try:
            if blocks is not None:
                if hinge:
                    self.check_linear_blocks(blocks)
                states, slow, fast, rows = self.read_blocks(blocks)
                prefix_order = "slow states first, then fast"
            else:
                assert regions is not None  # neither table: refused above
                if hinge:
                    self.check_linear_regions(regions)
                states, slow, fast, rows = self.read_regions(regions, ("K",) if hinge else ("K_plus", "K_minus"))
                prefix_order = "the order of 'regions.names'"
        except SystemFileError as exc:  # (the rest is read in its states)
            errors.append(exc)
            stop_if_failed()
        if hinge:
            forcing = attempt(lambda: self.read_forcing(states))
            stop_if_failed()
            hinge_sys = self.hinge_system(
                name.strip(), states, slow, fast, rows["plus"], forcing, defaults, prefix_order
            )
            return SystemFile(hinge_sys, eps, self.source, description)
        normal = attempt(lambda: self.read_switching(len(states), prefix_order))
        forcing = attempt(lambda: self.read_forcing(states))
        stop_if_failed()
        switching = sum((coef * sym for coef, sym in zip(normal, states)), sympy.S.Zero)
        if switching == 0:
            raise self.fail("switching.normal", "must not be zero")
        # rows[side][i] is the right-hand side of state i (user ordering) without forcing
        index = {sym: i for i, sym in enumerate(states)}
        exprs = {}
        for side in ("plus", "minus"):
            full = [rows[side][i] + forcing[i] for i in range(len(states))]
            exprs[f"f_{side}"] = [full[index[s]] for s in slow]
            exprs[f"g_{side}"] = [full[index[s]] for s in fast]
        try:
            system = SymbolicSystem(
                slow=tuple(slow),
                fast=tuple(fast),
                switching=switching,
                params={self.params[n]: v for n, v in defaults.items()},
                name=name.strip(),
                **exprs,
            )
        except ContinuityError as exc:
            raise ContinuityError(f"system file {self.source}: {str(exc).removeprefix('SymbolicSystem: ')}") from None
        except PwlReduceError as exc:
            raise self.fail_file(str(exc)) from None
        return SystemFile(system, eps, self.source, description)

    def _combined(self, errors: list[SystemFileError]) -> SystemFileError:
        """One error of several (each without the file's name, which leads once)."""
        if len(errors) == 1:
            return errors[0]
        lead = f"system file {self.source}: "
        parts = [str(e).removeprefix(lead) for e in errors]
        return SystemFileError(f"{lead}{len(parts)} errors: " + "; ".join(parts))

    def read_name(self) -> str:
        name = self.doc.get("name", self.default_name)
        if not isinstance(name, str) or not name.strip():
            raise self.fail("name", f"must be a non-empty string, got {_describe(name)}")
        return name

    def read_description(self) -> str:
        description = self.doc.get("description", "")
        if not isinstance(description, str):
            raise self.fail("description", f"must be a string, got {_describe(description)}")
        return description

    def read_eps(self) -> float | None:
        eps = self.doc.get("eps")
        if eps is not None:
            if not _is_number(eps) or not math.isfinite(eps) or eps <= 0:
                raise self.fail("eps", f"must be a number > 0, got {_describe(eps)}")
            if eps < MIN_EPS:
                raise self.fail("eps", f"must be at least {MIN_EPS:g} (double precision), got {eps!r}")
            eps = float(eps)
        return eps

    def read_parameters(self) -> dict[str, float]:
        params = self.table("parameters") or {}
        defaults = {}
        for pname, value in params.items():
            key = f"parameters.{pname}"
            self.check_name(pname, key)
            if not _is_number(value) or not math.isfinite(value):
                raise self.fail(key, f"must be a finite number (the default value), got {_describe(value)}")
            canonical = symbolic.PARAMETER_SYMBOLS.get(pname)
            if canonical is not None and value > 0:
                sym = canonical  # the paper's symbols, so derived formulas match the built-in models
            else:
                sym = sympy.Symbol(pname, real=True)
            self.params[pname] = sym
            defaults[pname] = float(value)
        return defaults

    def check_name(self, name, key: str) -> None:
        if not isinstance(name, str) or not _NAME.match(name) or keyword.iskeyword(name):
            raise self.fail(key, f"must be a name of letters, digits and '_' starting with a letter, got {name!r}")
        if name in _RESERVED:
            raise self.fail(key, f"uses the reserved name '{name}' (t, epsilon, eps and Omega are predefined)")
        if name in _FUNCTIONS:
            raise self.fail(key, f"uses the name '{name}' of a function or constant; choose another name")
        # read in a namespace of its own, as every expression is: a name that sympy predefines (N, S,
        # E, I, Q, O, beta, gamma, ...) is the file's symbol there, not sympy's object
        try:
            parsed = parse_expr(name, local_dict={name: sympy.Symbol(name)}, transformations=_TRANSFORMS)
        except Exception:  # noqa: BLE001 - sympy raises many kinds for bad syntax
            parsed = None
        if not (isinstance(parsed, sympy.Symbol) and parsed.name == name):
            raise self.fail(key, f"uses the name '{name}', which cannot be read as a symbol; choose another name")

    # -- expressions ------------------------------------------------------------------------
    def expression(self, value, key: str, allowed: dict[str, sympy.Basic], poly_in: tuple = ()) -> sympy.Expr:
        """A number or an expression string in the names ``allowed`` (plus the functions)."""
        if _is_number(value):
            if not math.isfinite(value):
                raise self.fail(key, f"must be finite, got {value!r}")
            return sympy.Integer(value) if isinstance(value, int) else sympy.Rational(repr(float(value)))
        if not isinstance(value, str):
            raise self.fail(key, f"must be a number or an expression string, got {_describe(value)}")
        text = value.strip()
        if not text:
            raise self.fail(key, "must not be an empty string")
        if len(text) > MAX_EXPRESSION_LENGTH:
            raise self.fail(
                key, f"is an expression of {len(text)} characters; at most {MAX_EXPRESSION_LENGTH} are allowed"
            )
        names = {**_FUNCTIONS, **allowed}
        for tok in _TOKEN.finditer(text):
            if tok.group("other") is not None:
                raise self.fail(key, f"has an unexpected character {tok.group('other')!r} in expression {text!r}")
            word = tok.group("name")
            if word is not None and word not in names:
                raise self.fail(
                    key, f"has an unknown name '{word}' in expression {text!r}; {self.known_names(allowed, word)}"
                )
        try:
            # unevaluated first: a huge power (9**9**9) is refused before sympy computes it
            _check_size(parse_expr(text, local_dict=names, transformations=_TRANSFORMS, evaluate=False))
            expr = parse_expr(text, local_dict=names, transformations=_TRANSFORMS, evaluate=True)
            expr = sympy.sympify(expr)
        except _TooLarge as exc:
            raise self.fail(key, f"is too large: {text!r} has {exc}") from None
        except Exception as exc:  # noqa: BLE001 - sympy raises many kinds for bad syntax
            reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise self.fail(key, f"cannot be parsed as an expression: {text!r} ({reason})") from None
        big = [a for a in expr.atoms(sympy.Number) if abs(a) > MAX_NUMBER]
        if big:
            raise self.fail(key, f"is too large: {text!r} has a number of magnitude above 1e100")
        if not isinstance(expr, sympy.Expr):
            raise self.fail(key, f"must be an expression, got {text!r}")
        if expr.has(sympy.zoo, sympy.oo, -sympy.oo, sympy.nan, sympy.I):
            raise self.fail(key, f"is not a finite real expression: {text!r} gives {expr}")
        if poly_in and not expr.is_polynomial(*poly_in):
            names_txt = " and ".join(str(g) for g in poly_in)
            hint = ""
            if symbolic.epsilon in poly_in and not expr.is_polynomial(symbolic.epsilon):
                what = "an amplitude a/epsilon" if symbolic.Omega in poly_in else "k/epsilon"
                hint = (
                    " (write the scaled form of Eq. 5: the row of a fast state gives epsilon*dy/dt, so "
                    f"{what} is written {'a' if symbolic.Omega in poly_in else 'k'})"
                )
            raise self.fail(key, f"must be a polynomial in {names_txt}, got {text!r}{hint}")
        return expr

    def known_names(self, allowed: dict, word: str) -> str:
        params = sorted(n for n in allowed if n in self.params)
        others = sorted(n for n in allowed if n not in self.params and n != "eps")
        parts = [f"parameters: {', '.join(params) if params else '(none; declare them in [parameters])'}"]
        if others:
            parts.append(f"also: {', '.join(others)}")
        text = "known names: " + "; ".join(parts)
        if word in ("Omega", "t") and "Omega" not in allowed:
            text += " (Omega and t may appear only in forcing amplitudes, as [[forcing]] terms)"
        elif word in self.state_syms:
            text += " (states may not appear in coefficients)"
        return text

    def matrix(self, value, key: str, shape: tuple[int, int], what: str) -> list[list[sympy.Expr]]:
        rows, cols = shape
        allowed = {**self.params, "epsilon": symbolic.epsilon, "eps": symbolic.epsilon}
        if shape == (1, 1) and not isinstance(value, list):
            value = [[value]]
        label = f"{rows}×{cols} matrix ({what})"
        if not isinstance(value, list):
            raise self.fail(key, f"must be a {label}, a list of rows, got {_describe(value)}")
        if len(value) != rows:
            raise self.fail(key, f"must be a {label}, got {len(value)} row{'s' if len(value) != 1 else ''}")
        out = []
        for i, row in enumerate(value):
            if not isinstance(row, list):
                raise self.fail(key, f"must be a {label}, but row {i} is {_describe(row)}, not a list")
            if len(row) != cols:
                raise self.fail(key, f"must be a {label}, but row {i} has {len(row)} entries")
            out.append(
                [self.expression(e, f"{key}[{i}][{j}]", allowed, (symbolic.epsilon,)) for j, e in enumerate(row)]
            )
        return out

    # -- state names ------------------------------------------------------------------------
    def state_names(self, value, key: str, count: int | None, default: list[str]) -> list[str]:
        if value is None:
            return default
        if not isinstance(value, list) or not value:
            raise self.fail(key, f"must be a non-empty list of state names, got {_describe(value)}")
        if count is not None and len(value) != count:
            raise self.fail(key, f"must list {count} state names, got {len(value)}")
        for i, nm in enumerate(value):
            self.check_name(nm, f"{key}[{i}]")
        return list(value)

    def make_states(self, names: list[str], keys: list[str]) -> list[sympy.Symbol]:
        """Real symbols for the state names; ``keys[i]`` names where name i came from."""
        seen = set()
        for nm, key in zip(names, keys):
            if nm in seen:
                raise self.fail(key, f"repeats the state name '{nm}'; state names must be distinct")
            if nm in self.params:
                raise self.fail(
                    key, f"uses the name '{nm}' for a state and a parameter; states and parameters need distinct names"
                )
            seen.add(nm)
        syms = [sympy.Symbol(nm, real=True) for nm in names]
        self.state_syms = dict(zip(names, syms))
        return syms

    # -- [blocks] ---------------------------------------------------------------------------
    def read_blocks(self, blocks: dict):
        self.check_keys(blocks, _BLOCK_KEYS, "blocks")
        sources = {}
        for b in _BLOCK_NAMES:
            shared, plus, minus = (f"{b}{s}" in blocks for s in ("", "_plus", "_minus"))
            if shared and (plus or minus):
                other = f"{b}_plus" if plus else f"{b}_minus"
                raise self.fail(
                    f"blocks.{other}",
                    f"conflicts with 'blocks.{b}': give {b} for both regions or {b}_plus and {b}_minus",
                )
            if plus != minus:
                missing = f"{b}_minus" if plus else f"{b}_plus"
                raise self.fail_file(
                    f"key 'blocks.{missing}' is missing (give 'blocks.{b}' for both regions, or both '{b}_plus' and '{b}_minus')"
                )
            if not (shared or plus):
                raise self.fail_file(f"key 'blocks.{b}' is missing (or 'blocks.{b}_plus' and 'blocks.{b}_minus')")
            sources[b] = {"plus": f"{b}" if shared else f"{b}_plus", "minus": f"{b}" if shared else f"{b}_minus"}

        def rows_of(b):
            v = blocks[sources[b]["plus"]]
            if isinstance(v, list):
                return len(v)
            return 1 if not isinstance(v, dict) else None

        n_slow = len(blocks["slow"]) if isinstance(blocks.get("slow"), list) and blocks["slow"] else rows_of("A")
        n_fast = len(blocks["fast"]) if isinstance(blocks.get("fast"), list) and blocks["fast"] else rows_of("D")
        if not n_slow:
            raise self.fail(f"blocks.{sources['A']['plus']}", "must be a non-empty s×s matrix (a list of rows)")
        if not n_fast:
            raise self.fail(f"blocks.{sources['D']['plus']}", "must be a non-empty f×f matrix (a list of rows)")
        slow_names = self.state_names(blocks.get("slow"), "blocks.slow", None, [f"x{i + 1}" for i in range(n_slow)])
        fast_names = self.state_names(blocks.get("fast"), "blocks.fast", None, [f"y{i + 1}" for i in range(n_fast)])
        keys = [
            f"blocks.{group}[{i}]" if group in blocks else f"blocks.{group} (default state name)"
            for group, count in (("slow", n_slow), ("fast", n_fast))
            for i in range(count)
        ]
        states = self.make_states(slow_names + fast_names, keys)
        s, f = n_slow, n_fast
        shapes = {"A": (s, s, "s×s"), "B": (s, f, "s×f"), "C": (f, s, "f×s"), "D": (f, f, "f×f")}
        mats: dict[tuple[str, str], Any] = {}
        for b in _BLOCK_NAMES:
            r, cl, what = shapes[b]
            for side in ("plus", "minus"):
                k = sources[b][side]
                if side == "minus" and k == sources[b]["plus"]:
                    mats[b, side] = mats[b, "plus"]
                    continue
                mats[b, side] = sympy.Matrix(
                    self.matrix(blocks[k], f"blocks.{k}", (r, cl), f"{what} with s = {s}, f = {f}")
                )
        xs, ys = sympy.Matrix(states[:s]), sympy.Matrix(states[s:])
        rows = {}
        for side in ("plus", "minus"):
            top = mats["A", side] * xs + mats["B", side] * ys
            bottom = mats["C", side] * xs + mats["D", side] * ys
            rows[side] = list(top) + list(bottom)
        return states, states[:s], states[s:], rows

    # -- [regions] --------------------------------------------------------------------------
    def read_regions(self, regions: dict, matrices: tuple[str, ...] = ("K_plus", "K_minus")):
        """States and rows of a [regions] table; ``matrices``: its matrix keys (``("K",)`` with elements)."""
        self.check_keys(regions, ("names", "slow", "fast") + matrices, "regions")
        for key in matrices + ("slow", "fast"):
            if key not in regions:
                raise self.fail_file(f"key 'regions.{key}' is missing")
        first = matrices[0]
        Kp = regions[first]
        if not isinstance(Kp, list) or not Kp:
            raise self.fail(f"regions.{first}", f"must be an n×n matrix (a list of rows), got {_describe(Kp)}")
        n = len(Kp)
        if n < 2:
            raise self.fail(f"regions.{first}", "must be at least 2×2 (one slow and one fast state)")
        idx = {}
        for key in ("slow", "fast"):
            v = regions[key]
            if not isinstance(v, list) or not v:
                raise self.fail(
                    f"regions.{key}", f"must be a non-empty list of 0-based state indices, got {_describe(v)}"
                )
            for i, e in enumerate(v):
                if isinstance(e, bool) or not isinstance(e, int) or not 0 <= e < n:
                    raise self.fail(f"regions.{key}", f"entry {i} must be a state index in 0..{n - 1}, got {e!r}")
            idx[key] = list(v)
        both = idx["slow"] + idx["fast"]
        if sorted(both) != list(range(n)):
            dup = sorted({i for i in both if both.count(i) > 1})
            miss = sorted(set(range(n)) - set(both))
            detail = f"index {dup[0]} appears twice" if dup else f"index {miss[0]} is in neither"
            raise self.fail(
                "regions.slow", f"and 'regions.fast' must together list each index 0..{n - 1} once; {detail}"
            )
        default = [""] * n
        for j, i in enumerate(idx["slow"]):
            default[i] = f"x{j + 1}"
        for j, i in enumerate(idx["fast"]):
            default[i] = f"y{j + 1}"
        names = self.state_names(regions.get("names"), "regions.names", n, default)
        keys = [f"regions.names[{i}]" if "names" in regions else "regions.names (default state name)" for i in range(n)]
        states = self.make_states(names, keys)
        z = sympy.Matrix(states)
        rows = {}
        for side, key in zip(("plus", "minus"), matrices * 2 if len(matrices) == 1 else matrices):
            K = sympy.Matrix(self.matrix(regions[key], f"regions.{key}", (n, n), f"n×n with n = {n}"))
            rows[side] = list(K * z)
        return states, [states[i] for i in idx["slow"]], [states[i] for i in idx["fast"]], rows

    # -- [switching] ------------------------------------------------------------------------
    def read_switching(self, n: int, order: str) -> list[sympy.Expr]:
        sw = self.table("switching", required=True)
        self.check_keys(sw, ("normal",), "switching")
        if "normal" not in sw:
            raise self.fail_file("key 'switching.normal' is missing")
        v = sw["normal"]
        if not isinstance(v, list):
            raise self.fail("switching.normal", f"must be a vector of {n} entries ({order}), got {_describe(v)}")
        if len(v) != n:
            raise self.fail("switching.normal", f"must be a vector of {n} entries ({order}), got {len(v)}")
        return [self.coefficient(e, f"switching.normal[{i}]", dict(self.params)) for i, e in enumerate(v)]

    # -- [[forcing]] ------------------------------------------------------------------------
    def read_forcing(self, states: list[sympy.Symbol]) -> list[sympy.Expr]:
        out = [sympy.S.Zero] * len(states)
        terms = self.doc.get("forcing")
        if terms is None:
            return out
        if isinstance(terms, dict):
            raise self.fail("forcing", "must be an array of tables: write each term as [[forcing]], not [forcing]")
        if not isinstance(terms, list) or not all(isinstance(tm, dict) for tm in terms):
            raise self.fail("forcing", f"must be an array of tables ([[forcing]]), got {_describe(terms)}")
        by_name = {s.name: i for i, s in enumerate(states)}
        allowed = {**self.params, "epsilon": symbolic.epsilon, "eps": symbolic.epsilon, "Omega": symbolic.Omega}
        for j, term in enumerate(terms):
            key = f"forcing[{j}]"
            self.check_keys(term, _FORCING_KEYS, key)
            for req in ("state", "kind", "amplitude"):
                if req not in term:
                    raise self.fail_file(f"key '{key}.{req}' is missing")
            st = term["state"]
            if isinstance(st, str):
                if st not in by_name:
                    raise self.fail(f"{key}.state", f"names an unknown state '{st}'; states: {', '.join(by_name)}")
                row = by_name[st]
            elif isinstance(st, int) and not isinstance(st, bool):
                if not 0 <= st < len(states):
                    raise self.fail(f"{key}.state", f"must be a state index in 0..{len(states) - 1}, got {st}")
                row = st
            else:
                raise self.fail(f"{key}.state", f"must be a state name or a 0-based index, got {_describe(st)}")
            kind = term["kind"]
            if kind not in _KINDS:
                raise self.fail(f"{key}.kind", f"must be one of {', '.join(repr(k) for k in _KINDS)}, got {kind!r}")
            if kind == "const":
                if "harmonic" in term:
                    raise self.fail(f"{key}.harmonic", "is not used by kind 'const'; remove it")
                basis = sympy.S.One
            else:
                hm = term.get("harmonic", 1)
                if isinstance(hm, bool) or not isinstance(hm, int) or not 1 <= hm <= MAX_HARMONIC:
                    raise self.fail(f"{key}.harmonic", f"must be an integer in 1..{MAX_HARMONIC}, got {_describe(hm)}")
                fn = sympy.cos if kind == "cos" else sympy.sin
                basis = fn(hm * symbolic.Omega * symbolic.t)
            amp = self.expression(term["amplitude"], f"{key}.amplitude", allowed, (symbolic.epsilon, symbolic.Omega))
            out[row] = out[row] + amp * basis
        return out
