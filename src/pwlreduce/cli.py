"""The ``pwlreduce`` command line: a thin layer over the library.

Structure (for adding sub-commands)
-----------------------------------
Each sub-command is one function decorated with :func:`subcommand` that receives the argparse
sub-parsers object, adds its parser and sets ``func`` to the function that runs it::

    @subcommand
    def _add_simulate(subparsers):
        p = subparsers.add_parser("simulate", help="...", **_PARSER_KW)
        _common_model_args(p)                 # MODEL | --system FILE, --set, --eps, --order
        p.add_argument(...)
        p.set_defaults(func=_cmd_simulate)

    def _cmd_simulate(args) -> int:
        symbolic_system, system = _load_model_system(args)
        ...
        return 0

The command function returns the exit code.  It may raise any library error: :func:`main` turns
every :class:`~pwlreduce.errors.PwlReduceError`, ``ValueError`` and ``OSError`` into one line
``pwlreduce: error: <message>`` on stderr and exit code 2 (never a traceback; ``--debug`` re-raises),
and prints every warning as one line ``pwlreduce: warning: <message>``.  Usage errors found by
argparse are reported the same way.  Helpers: :func:`_common_model_args`,
:func:`_load_model_system`, :func:`_set_values`, :func:`_print_json`, :data:`_PARSER_KW`.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import sys
import warnings
from typing import Callable, NamedTuple

import sympy

from . import __version__
from .errors import ParameterError, PwlReduceError

__all__ = ["main", "build_parser", "subcommand"]

PROG = "pwlreduce"

#: sub-command adders, in the order they appear in ``--help``
_SUBCOMMANDS: list[Callable[[argparse._SubParsersAction], None]] = []


def subcommand(adder: Callable[[argparse._SubParsersAction], None]):
    """Register a function that adds one sub-command parser (see the module docstring)."""
    _SUBCOMMANDS.append(adder)
    return adder


class _UsageError(Exception):
    """A command-line usage error found by argparse."""


class _ArgumentParser(argparse.ArgumentParser):
    """argparse with one-line errors: raises :class:`_UsageError` instead of printing usage."""

    def error(self, message: str):  # noqa: D401 - argparse API
        raise _UsageError(f"{message} (see '{self.prog} --help')")


class _HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Keeps the line breaks of descriptions and epilogs (so the ε-defaults line stays whole)."""

    def __init__(self, prog):
        super().__init__(prog, max_help_position=30)


#: keyword arguments for every sub-parser
_PARSER_KW = {"formatter_class": _HelpFormatter}


# -- registry helpers --------------------------------------------------------------------------
def _models():
    from .models import MODELS

    return MODELS


def _eps_defaults_text() -> str:
    """'ε defaults: 0.1 for bilinear-damping and 0.01 for bilinear-stiffness ...' from the registry."""
    items = [f"{spec.eps:g} for {name}" for name, spec in _models().items()]
    listed = items[0] if len(items) == 1 else ", ".join(items[:-1]) + " and " + items[-1]
    return (
        f"ε defaults: {listed} (the values of the paper's main figures);\n"
        "with --system FILE the file's 'eps'. --eps E overrides the default."
    )


def _model_epilog() -> str:
    lines = ["models:"]
    for name, spec in _models().items():
        lines.append(f"  {name:<20} {spec.description}")
    return "\n".join(lines) + "\n\n" + _eps_defaults_text()


# -- argument types ----------------------------------------------------------------------------
def _model_name(text: str) -> str:
    models = _models()
    name = text.strip().lower().replace("_", "-")
    if name in models:
        return name
    hint = ""
    if text.endswith(".toml") or os.path.sep in text:
        hint = f"; to read a system file use --system {text}"
    raise argparse.ArgumentTypeError(
        f"unknown model {text!r}; valid models: {', '.join(models)} (or give --system FILE){hint}"
    )


_ASSIGN_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


def _assignments(text: str) -> list[tuple[str, float]]:
    """``NAME=VALUE`` or ``a=1,b=2`` → [(name, value), ...]."""
    out = []
    for part in text.split(","):
        part = part.strip()
        if not part:
            continue
        name, sep, value = part.partition("=")
        name, value = name.strip(), value.strip()
        if not sep or not _ASSIGN_NAME.match(name) or not value:
            raise argparse.ArgumentTypeError(
                f"expected NAME=VALUE (or comma-separated a=1,b=2), got {part!r}"
            )
        try:
            number = float(value)
        except ValueError:
            raise argparse.ArgumentTypeError(f"value of {name!r} must be a number, got {value!r}") from None
        if number != number or number in (float("inf"), float("-inf")):
            raise argparse.ArgumentTypeError(f"value of {name!r} must be a finite number, got {value!r}")
        out.append((name, number))
    if not out:
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE, got {text!r}")
    return out


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number > 0, got {text!r}") from None
    if not (value > 0 and value != float("inf")):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text!r}")
    return value


def _order(text: str):
    from .manifolds import parse_order

    try:
        return parse_order(text.strip())
    except ParameterError:
        raise argparse.ArgumentTypeError(f"must be a non-negative integer or 'exact', got {text!r}") from None


# -- shared model arguments --------------------------------------------------------------------
def _common_model_args(parser: argparse.ArgumentParser, order: bool = True, order_default=1) -> None:
    """Add ``MODEL`` | ``--system FILE``, ``--set NAME=VALUE``, ``--eps E`` and (optionally) ``--order``.

    Read them back with :func:`_load_model_system` and :func:`_set_values`.
    """
    models = ", ".join(_models())
    group = parser.add_argument_group("model selection")
    group.add_argument(
        "model",
        nargs="?",
        metavar="MODEL",
        type=_model_name,
        help=f"a built-in model: {models}",
    )
    group.add_argument("--system", metavar="FILE", help="read the system from a TOML file instead (see examples/*.toml)")
    group.add_argument(
        "--set",
        metavar="NAME=VALUE",
        action="append",
        type=_assignments,
        default=[],
        help="override a parameter (repeatable; also comma-separated: a=1,b=2)",
    )
    group.add_argument(
        "--eps", metavar="E", type=_positive_float, default=None, help="ε (default: the model's, see below)"
    )
    if order:
        group.add_argument(
            "--order",
            metavar="N|exact",
            type=_order,
            default=order_default,
            help=f"order in ε of the slow half-manifolds (default {order_default}); 'exact' where supported",
        )


def _set_values(args) -> dict[str, float]:
    """The ``--set`` assignments as {name: value} (a later assignment wins)."""
    out: dict[str, float] = {}
    for group in getattr(args, "set", None) or []:
        for name, value in group:
            out[name] = value
    return out


class LoadedModel(NamedTuple):
    """What :func:`_load_model_system` returns: unpack as ``symbolic, system = ...``."""

    symbolic: object  # SymbolicSystem
    system: object  # CPWLSystem


#: ε used only to build the numeric structure when a system file sets no ε and none is given
_STRUCTURE_EPS = 0.01


def _load_model_system(args, require_eps: bool = True) -> LoadedModel:
    """The SymbolicSystem and the numeric CPWLSystem chosen by the common model arguments.

    ε is ``--eps``, else the model's default (the registry's, or the system file's ``eps``).  For a
    system file without ``eps``, ``require_eps=False`` uses a placeholder (for commands whose
    output does not depend on ε); otherwise it is an error.

    Raises
    ------
    ParameterError
        For neither or both of MODEL and --system, an unknown parameter in --set, or no ε.
    SystemFileError, ContinuityError, OSError
        From reading the system file.
    """
    from .symbolic import to_numeric

    model, path = getattr(args, "model", None), getattr(args, "system", None)
    if model and path:
        raise ParameterError(f"give either MODEL ({model}) or --system FILE ({path}), not both")
    values = _set_values(args)
    for name in values:
        if name in ("eps", "epsilon"):
            raise ParameterError(f"--set {name}=...: ε is not a model parameter; give it with --eps E")
    if path:
        from .systemfile import read_system_file

        sf = read_system_file(path)
        eps = args.eps if args.eps is not None else sf.eps
        if eps is None:
            if require_eps:
                raise ParameterError(f"system file {path} sets no 'eps': give --eps E")
            eps = _STRUCTURE_EPS
        return LoadedModel(sf.system, to_numeric(sf.system, values, eps))
    if not model:
        raise ParameterError(f"give a MODEL ({', '.join(_models())}) or --system FILE")
    spec = _models()[model]
    sym = spec.symbolic()
    eps = args.eps if args.eps is not None else spec.eps
    return LoadedModel(sym, to_numeric(sym, values, eps))


def _print_json(obj) -> None:
    """Print one JSON document on stdout."""
    print(json.dumps(obj, indent=2, ensure_ascii=False))


# -- derive ------------------------------------------------------------------------------------
_SIDE_SIGN = {"plus": "+", "minus": "-"}


@subcommand
def _add_derive(subparsers) -> None:
    p = subparsers.add_parser(
        "derive",
        help="closed-form manifolds h_c±, h_1± and the reduced models' subsystem tables",
        description=(
            "Print the critical half-manifolds h_c± (Eq. 61) and the first-order terms h_1± (Eq. 15) of\n"
            "the slow half-manifolds y = h_c± + ε h_1± + …, in the model's own coordinates and symbolic\n"
            "in its parameters (--set substitutes numbers), and the linear subsystems of the min- and\n"
            "max-matched reduced models (Tables 1 and 2)."
        ),
        epilog=_model_epilog(),
        **_PARSER_KW,
    )
    _common_model_args(p)
    out = p.add_argument_group("output").add_mutually_exclusive_group()
    out.add_argument("--latex", action="store_true", help="print the formulas as LaTeX")
    out.add_argument(
        "--json",
        action="store_true",
        help="print one JSON object {states, h_c_plus, h_c_minus, h_1_plus, h_1_minus[, h_2_plus, ...]}",
    )
    p.set_defaults(func=_cmd_derive)


def _tidy(expr, slow) -> sympy.Expr:
    e = sympy.expand(expr)
    trig = sorted(e.atoms(sympy.sin, sympy.cos), key=sympy.default_sort_key)
    return sympy.collect(e, list(slow) + trig, func=sympy.factor)


def _substitute(expr, subs, slow):
    new = expr.xreplace(subs)
    return expr if new == expr else _tidy(new, slow)


def _derive_terms(sym, order: int, values: dict[str, float]) -> dict[str, list]:
    """{'plus': [h_0, h_1, ...], 'minus': [...]} with ``values`` substituted (exact decimals)."""
    from .symbolic import slow_manifold_terms

    subs = {}
    if values:
        sym.parameter_values(values)  # validates the names (ParameterError lists the valid ones)
        by_name = {s.name: s for s in sym.params}
        subs = {by_name[n]: sympy.Rational(repr(float(v))) for n, v in values.items()}
    out = {}
    for side in ("plus", "minus"):
        terms = slow_manifold_terms(sym, side, order)
        if subs:
            terms = [sympy.ImmutableMatrix(h.applyfunc(lambda e: _substitute(e, subs, sym.slow))) for h in terms]
        out[side] = terms
    return out


def _cmd_derive(args) -> int:
    from .reduce import reduce
    from .symbolic import latex as to_latex
    from .symbolic import to_json_strings

    if args.order == "exact":
        raise ParameterError("derive: --order exact has no closed-form terms; give an integer order N")
    sym, system = _load_model_system(args, require_eps=False)
    values = _set_values(args)
    n_terms = max(int(args.order), 1)
    terms = _derive_terms(sym, n_terms, values)

    if args.json:
        doc = {"states": [s.name for s in sym.states]}
        for j in range(n_terms + 1):
            label = "c" if j == 0 else str(j)
            for side in ("plus", "minus"):
                doc[f"h_{label}_{side}"] = to_json_strings(terms[side][j])
        _print_json(doc)
        return 0

    tables = {}
    for variant in ("min", "max"):
        tables[variant] = reduce(system, variant, args.order).subsystem_table()
    fast_names = [s.name for s in sym.fast]
    title = {0: "critical manifold h_c (Eq. 61)", 1: "first-order terms h_1 (Eq. 15)"}

    if args.latex:
        print(f"% {sym.name}: slow {', '.join(s.name for s in sym.slow)}; fast {', '.join(fast_names)}; "
              f"region + where {sym.switching} >= 0")
        if values:
            print("% with " + ", ".join(f"{n} = {v:g}" for n, v in values.items()))
        print("% y_i = h_{c,i} + epsilon h_{1,i} + ..., i = " + ", ".join(f"{i + 1}: {n}" for i, n in enumerate(fast_names)))
        for j in range(n_terms + 1):
            print(f"% {title.get(j, f'order-{j} terms h_{j}')}")
            for side in ("plus", "minus"):
                for i, e in enumerate(terms[side][j]):
                    sub = "c" if j == 0 else str(j)
                    print(f"h_{{{sub},{i + 1}}}^{{{_SIDE_SIGN[side]}}} = {to_latex(e)}")
        for variant, table in tables.items():
            print(f"% subsystems of the {variant}-matched reduced model")
            for line in str(table).splitlines():
                print(f"% {line}")
        return 0

    params = ", ".join(
        f"{s.name} = {values[s.name]:g} (substituted)" if s.name in values else f"{s.name} = {v:g}"
        for s, v in sym.params.items()
    )
    print(f"model: {sym.name}")
    print(f"states: slow {', '.join(s.name for s in sym.slow)}; fast {', '.join(fast_names)}")
    print(f"switching: region + where {sym.switching} >= 0")
    print(f"parameters: {params or '(none)'}")
    for j in range(n_terms + 1):
        print()
        heading = title.get(j, f"order-{j} terms h_{j}")
        print(f"{heading}, y = h_c± + ε h_1± + …:" if j == 1 else f"{heading}:")
        for side in ("plus", "minus"):
            label = ("h_c" if j == 0 else f"h_{j}") + _SIDE_SIGN[side]
            for i, (name, e) in enumerate(zip(fast_names, terms[side][j])):
                lead = f"  {label}" if i == 0 else " " * (len(label) + 2)
                print(f"{lead}  {name}: {e}")
    for variant, table in tables.items():
        rule = "min" if variant == "min" else "max"
        eq = "Eq. 32" if variant == "min" else "Eq. 33"
        print()
        print(f"subsystems of the {rule}-matched reduced model ({eq}, order {args.order}, ε = {system.eps:g}):")
        print(table)
    return 0


# -- parser and main ---------------------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    """The full argument parser (every registered sub-command)."""
    parser = _ArgumentParser(
        prog=PROG,
        description="Model order reduction of slow–fast continuous piecewise-linear (CPWL) systems.",
        epilog=_eps_defaults_text(),
        formatter_class=_HelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    parser.add_argument("--debug", action="store_true", help="show Python tracebacks of errors (for bug reports)")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for adder in _SUBCOMMANDS:
        adder(subparsers)
    return parser


def _one_line(text) -> str:
    return " ".join(str(text).split())


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    print(f"{PROG}: warning: {_one_line(message)}", file=sys.stderr)


def _error(message: str) -> int:
    print(f"{PROG}: error: {_one_line(message)}", file=sys.stderr)
    return 2


def _os_message(exc: OSError) -> str:
    if exc.filename is not None and exc.strerror:
        return f"cannot read {exc.filename}: {exc.strerror}"
    return str(exc) or type(exc).__name__


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit code (0 ok, 2 bad input)."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except _UsageError as exc:
        return _error(str(exc))
    except SystemExit as exc:  # --help, --version
        return exc.code if isinstance(exc.code, int) else 0
    with warnings.catch_warnings():
        warnings.simplefilter("default")
        warnings.showwarning = _show_warning
        try:
            return int(args.func(args) or 0)
        except BrokenPipeError:
            # output piped into a closed reader (e.g. `| head`): stop quietly
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())
            return 1
        except KeyboardInterrupt:
            print(f"{PROG}: interrupted", file=sys.stderr)
            return 130
        except (PwlReduceError, ValueError) as exc:
            if args.debug:
                raise
            return _error(str(exc) or type(exc).__name__)
        except OSError as exc:
            if args.debug:
                raise
            return _error(_os_message(exc))
