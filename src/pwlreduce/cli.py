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
from .reduce import VARIANTS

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


def _integer(minimum: int) -> Callable[[str], int]:
    """An argparse type: an integer ≥ ``minimum``."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be an integer ≥ {minimum}, got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be an integer ≥ {minimum}, got {text!r}")
        return value

    return parse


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
    group.add_argument(
        "--model", dest="model_option", metavar="MODEL", type=_model_name, default=None,
        help="the same as the positional MODEL (e.g. --model chain --set n_slow=4,n_fast=2)",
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


def _model_choice(args) -> tuple[str | None, str | None]:
    """(MODEL, --system FILE) of the common model arguments: exactly one of them is given."""
    model, path = getattr(args, "model", None), getattr(args, "system", None)
    option = getattr(args, "model_option", None)
    if model and option and model != option:
        raise ParameterError(f"give the model once: MODEL is {model} but --model is {option}")
    model = model or option
    if model and path:
        raise ParameterError(f"give either MODEL ({model}) or --system FILE ({path}), not both")
    if not model and not path:
        raise ParameterError(f"give a MODEL ({', '.join(_models())}) or --system FILE")
    return model, path


def _load_model_system(args, require_eps: bool = True, symbolic: bool = False) -> LoadedModel:
    """The SymbolicSystem and the numeric CPWLSystem chosen by the common model arguments.

    ε is ``--eps``, else the model's default (the registry's, or the system file's ``eps``).  The
    symbolic system of a generated model (the chain) is built only with ``symbolic=True``.  For a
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

    model, path = _model_choice(args)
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
    spec = _models()[model]
    eps = args.eps if args.eps is not None else spec.eps
    if spec.numeric is not None:
        # a generated family (the chain): its structure comes from --set, and its symbolic form is
        # built only when asked for (it is slow for large members)
        system = spec.build(eps, values)
        return LoadedModel(spec.symbolic_for(values)[0] if symbolic else None, system)
    sym = spec.symbolic()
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
    p.add_argument(
        "--omega",
        type=float,
        default=1.0,
        metavar="W",
        help="forcing frequency of the numeric exact manifold printed with --order exact (default 1)",
    )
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


def _exact_terms(sym, system, omega: float) -> dict[str, sympy.ImmutableMatrix]:
    """The exact linear slow half-manifolds y = H x + V φ(t) at Ω, as expressions with float coefficients."""
    from .forcing import basis_labels
    from .manifolds import slow_manifold

    nh = system.forcing.n_harmonics
    phi = [sympy.Integer(1)] + [sympy.sympify(lbl.replace("Omega", repr(float(omega)))) for lbl in basis_labels(nh)[1:]]
    out = {}
    for side in ("plus", "minus"):
        h = slow_manifold(system, side, "exact", omega)
        rows = [sum(sympy.Float(h.H[i, j], 15) * x for j, x in enumerate(sym.slow)) + sum(sympy.Float(h.V[i, k], 15) * phi[k] for k in range(len(phi))) for i in range(h.H.shape[0])]
        out[side] = sympy.ImmutableMatrix(rows)
    return out


def _cmd_derive(args) -> int:
    from .reduce import reduce
    from .symbolic import latex as to_latex
    from .symbolic import to_json_strings

    exact = args.order == "exact"
    sym, system = _load_model_system(args, require_eps=exact, symbolic=True)
    # structure parameters of a generated model (chain: n_slow, …) are not symbols of its formulas
    values = {k: v for k, v in _set_values(args).items() if k in sym.parameter_names}
    # the exact manifold has no closed form: it is printed numerically beside the first-order terms
    n_terms = 1 if exact else max(int(args.order), 1)
    terms = _derive_terms(sym, n_terms, values)
    exact_terms = _exact_terms(sym, system, args.omega) if exact else {}

    if args.json:
        doc = {"states": [s.name for s in sym.states]}
        for j in range(n_terms + 1):
            label = "c" if j == 0 else str(j)
            for side in ("plus", "minus"):
                doc[f"h_{label}_{side}"] = to_json_strings(terms[side][j])
        for side, h in exact_terms.items():
            doc[f"h_exact_{side}"] = to_json_strings(h)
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
    if exact_terms:
        print()
        print(f"exact slow half-manifolds (numeric, ε = {system.eps:g}, Ω = {args.omega:g}; Riccati + Sylvester):")
        for side, h in exact_terms.items():
            label = "h_s" + _SIDE_SIGN[side]
            for i, (name, e) in enumerate(zip(fast_names, h)):
                lead = f"  {label}" if i == 0 else " " * (len(label) + 2)
                print(f"{lead}  {name}: {e}")
    for variant, table in tables.items():
        rule = "min" if variant == "min" else "max"
        eq = "Eq. 32" if variant == "min" else "Eq. 33"
        print()
        print(f"subsystems of the {rule}-matched reduced model ({eq}, order {args.order}, ε = {system.eps:g}):")
        print(table)
    return 0


# -- study (pwlreduce.studies) ------------------------------------------------------------------
def _grid_axis(text: str):
    from .studies import parse_grid

    try:
        return parse_grid(text)
    except ParameterError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _omega_range(text: str):
    from .studies import parse_range

    try:
        return parse_range(text)
    except ParameterError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


@subcommand
def _add_study(subparsers) -> None:
    p = subparsers.add_parser(
        "study",
        help="FRC errors of reduced models over a parameter grid (local process pool or Dask)",
        description=(
            "For every point of a grid of model parameters, compute the FRC sweeps of the full model\n"
            "and of each --variant, and their errors E(Ω) (Eq. 60), into one xarray dataset (netCDF,\n"
            "or zarr for a .zarr path).  Runs on a local process pool (--workers, default: all cores)\n"
            "or on an existing Dask scheduler (--dask tcp://HOST:PORT).  A failed point is recorded\n"
            "with its message; an interrupted study resumes from its --out file.\n\n"
            "  pwlreduce study bilinear-damping --grid eps=0.01:0.1:4 --grid c_minus/c_plus=1:10:5 \\\n"
            "      --omega 0.5:1.5:0.05 --variant min --variant max --out study.nc --plot map.png\n"
            "  pwlreduce study chain --set n_slow=3,n_fast=2 --grid c_minus=0.2:1:5 --grid eps=0.02:0.1:3 \\\n"
            "      --omega 0.4:1.6:0.1 --variant min --out chain.nc\n\n"
            "(chain: --set takes numbers, so nonlinearity=0 is the bilinear damper, nonlinearity=1 the\n"
            "bilinear spring; at= picks the wheel or the link.)"
        ),
        epilog=_model_epilog(),
        **_PARSER_KW,
    )
    _common_model_args(p)
    g = p.add_argument_group("study")
    g.add_argument(
        "--grid",
        metavar="NAME=START:STOP:COUNT",
        action="append",
        type=_grid_axis,
        required=True,
        help="a grid axis (repeatable): a parameter, eps, or a ratio A/B (sets A = value·B); "
        "also NAME=V1,V2,...",
    )
    g.add_argument(
        "--omega", metavar="START:STOP:STEP", type=_omega_range, required=True, help="forcing frequencies of each sweep"
    )
    g.add_argument(
        "--variant",
        metavar="V",
        action="append",
        required=True,
        help="reduced model (repeatable): min, max, auto, critical, discontinuous, or one rule per fast state a/b/...",
    )
    g.add_argument("--out", metavar="FILE", required=True, help="output dataset (.nc, or .zarr); resumed if it exists")
    g.add_argument("--output", metavar="STATE", default="x1", help="state whose amplitude enters E(Ω) (default x1)")
    g.add_argument("--periods", metavar="N", type=_integer(0), default=None, help="periods before recording at each Ω (default 60)")
    g.add_argument("--record", metavar="N", type=_integer(1), default=None, help="periods recorded at each Ω (default 4)")
    g.add_argument("--direction", choices=("up", "down"), default=None, help="sweep direction (default up)")
    run = p.add_argument_group("execution")
    run.add_argument("--workers", metavar="N", type=_integer(1), default=None, help="local worker processes (default: number of cores)")
    run.add_argument("--dask", metavar="ADDRESS", default=None, help="submit to this Dask scheduler, e.g. tcp://127.0.0.1:8786")
    run.add_argument("--restart", action="store_true", help="ignore and overwrite an existing --out file instead of resuming")
    run.add_argument("--checkpoint", metavar="SECONDS", type=float, default=5.0, help="rewrite --out at most this often (default 5)")
    run.add_argument("--no-progress", action="store_true", help="no progress bar")
    run.add_argument(
        "--blas-threads", metavar="N", type=_integer(0), default=1,
        help="OpenBLAS threads per worker (default 1: parallelism comes from the workers; 0: leave BLAS alone)",
    )
    run.add_argument("--plot", metavar="FILE", default=None, help="also save a heat map of max |E| over the first two grid axes")
    p.set_defaults(func=_cmd_study)


def _cmd_study(args) -> int:
    import numpy as np

    from .studies import StudySpec, plot_error_map, run_study

    model, path = _model_choice(args)
    values = _set_values(args)
    for name in values:
        if name in ("eps", "epsilon"):
            raise ParameterError(f"--set {name}=...: ε is not a model parameter; give it with --eps E or --grid eps=...")
    sweep = {k: getattr(args, k) for k in ("periods", "record", "direction") if getattr(args, k) is not None}
    spec = StudySpec(
        grid=tuple(args.grid),
        omega=tuple(args.omega),
        variants=tuple(args.variant),
        model=model,
        system_file=path,
        fixed=values,
        eps=args.eps,
        order=args.order,
        output=args.output,
        sweep=sweep,
    )
    ds = run_study(
        spec,
        args.out,
        workers=args.workers,
        dask=args.dask,
        progress=not args.no_progress,
        resume=not args.restart,
        checkpoint=args.checkpoint,
        blas_threads=args.blas_threads or None,
    )
    n_ok, n_failed = int(ds.attrs["n_ok"]), int(ds.attrs["n_failed"])
    print(f"study: {n_ok} of {spec.n_points} grid points ok, {n_failed} failed; wrote {args.out}")
    for v in spec.variants:
        vals = ds["max_abs_E"].sel(variant=v).values
        worst = float(vals[np.isfinite(vals)].max()) if np.any(np.isfinite(vals)) else float("nan")
        print(f"  {v}: max |E(Ω)| over the grid = {worst:.3g}")
    if n_failed:
        first = next(str(e) for e, st in zip(ds["error"].values.ravel(), ds["status"].values.ravel()) if st == "failed")
        warnings.warn(f"{n_failed} grid point(s) failed (their messages are in the 'error' variable), e.g.: {first}")
    if args.plot:
        if len(spec.grid) < 2:
            raise ParameterError("--plot needs two grid axes (--grid ... --grid ...)")
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, axes = plt.subplots(1, len(spec.variants), figsize=(5.2 * len(spec.variants), 4.2), squeeze=False)
        vals = ds["max_abs_E"].values
        good = vals[np.isfinite(vals) & (vals > 0)]
        limits = dict(vmin=float(good.min()), vmax=float(good.max())) if good.size else {}
        for ax, v in zip(axes[0], spec.variants):
            plot_error_map(ds, v, ax=ax, **limits)
        fig.tight_layout()
        fig.savefig(args.plot, dpi=130)
        plt.close(fig)
        print(f"  heat map: {args.plot}")
    return 0


# -- check (pwlreduce.checks) -----------------------------------------------------------------
@subcommand
def _add_check(subparsers) -> None:
    from .checks import add_check_command

    p = add_check_command(subparsers, common_model_args=_common_model_args, parser_kw=_PARSER_KW, epilog=_model_epilog())
    p.set_defaults(func=_cmd_check)


def _cmd_check(args) -> int:
    """Continuity, attractivity and the convergence LMI; ``--json``: one object (see pwlreduce.checks)."""
    from .checks import run_check

    _, system = _load_model_system(args)
    return run_check(args, system)


# -- simulate (pwlreduce.simulate; Filippov sliding for the discontinuous ROM) ------------------
#: event kinds written to --events (grazings and repulsive departures are left out)
_SIM_EVENT_KINDS = ("crossing", "sliding-start", "sliding-end")


def _sim_vector(text: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers v1,v2,..., got {text!r}") from None
    if not values or any(v != v or v in (float("inf"), float("-inf")) for v in values):
        raise argparse.ArgumentTypeError(f"expected finite comma-separated numbers v1,v2,..., got {text!r}")
    return values


@subcommand
def _add_simulate(subparsers) -> None:
    p = subparsers.add_parser(
        "simulate",
        help="time history of the full model or a reduced model (Filippov sliding for 'discontinuous')",
        description=(
            "Simulate a model under its harmonic forcing with the exact event-driven simulator, from\n"
            "t = 0 (forcing phase 0) to --t-end, and write the time history of all full-model states\n"
            "(for a ROM: its slow states and the lifted fast states) to --out as CSV with the header\n"
            "t,x1,x2,...,y1,y2,...  The discontinuous ROM (Eq. 20) is a Filippov system: its sliding\n"
            "motions are followed (and lifted with the Filippov weight α); --events lists the crossings\n"
            "and sliding intervals as rows t,surface,kind with kind crossing, sliding-start or\n"
            "sliding-end (surface: the switching function's name; grazings and departures from a\n"
            "repulsive sliding set are not listed).\n\n"
            "  pwlreduce simulate bilinear-damping --variant discontinuous --eps 0.01 \\\n"
            "      --set c_plus=0.01,c_minus=1.8 --omega 0.94 --t-end 200 --out traj.csv --events events.csv"
        ),
        epilog=_model_epilog(),
        **_PARSER_KW,
    )
    _common_model_args(p)
    g = p.add_argument_group("simulation")
    g.add_argument("--variant", required=True, choices=VARIANTS, help="the model: full, or a reduced model")
    g.add_argument("--omega", metavar="W", type=_positive_float, required=True, help="forcing frequency Ω")
    g.add_argument("--t-end", metavar="T", type=_positive_float, required=True, help="end time (the run starts at t = 0)")
    g.add_argument(
        "--x0", metavar="v1,v2,...", type=_sim_vector, default=None,
        help="initial model state (default: rest); for a ROM its slow states (a full state is accepted: "
        "its slow components are used)",
    )
    g.add_argument("--samples", metavar="N", type=_integer(2), default=2000, help="equally spaced samples (default 2000)")
    out = p.add_argument_group("output")
    out.add_argument("--out", metavar="FILE", required=True, help="time history (CSV)")
    out.add_argument("--events", metavar="FILE", default=None, help="events and sliding intervals (CSV t,surface,kind)")
    out.add_argument("--plot", metavar="FILE", default=None, help="also draw the time histories (PNG), sliding shaded")
    p.set_defaults(func=_cmd_simulate)


def _sim_initial_state(x0, model, system):
    if x0 is None:
        return None
    n = model.n_states
    if len(x0) == n:
        return x0
    if model.n_states != system.n_states and len(x0) == system.n_states:
        by_name = dict(zip(system.state_names, x0))
        return [by_name[name] for name in model.state_names]
    raise ParameterError(
        f"--x0 must have {n} values (the states {', '.join(model.state_names)} of the {model.variant} model)"
        + (f" or {system.n_states} (a full state)" if n != system.n_states else "")
        + f", got {len(x0)}"
    )


def _sim_write_csv(path, header, rows) -> None:
    import csv

    try:
        with open(path, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(header)
            w.writerows(rows)
    except OSError as exc:
        raise OSError(f"cannot write {path}: {exc.strerror or exc}") from None


def _cmd_simulate(args) -> int:
    from .reduce import build_model
    from .simulate import simulate

    _, system = _load_model_system(args)
    model = build_model(system, args.variant, args.order)
    z0 = _sim_initial_state(args.x0, model, system)
    tr = simulate(model, (0.0, args.t_end), z0, omega=args.omega, n_samples=args.samples)
    rows = [(e.t, e.surface_name, e.kind) for e in tr.events if e.kind in _SIM_EVENT_KINDS]
    _sim_write_csv(args.out, ["t", *tr.output_names],
                   ([repr(float(t)), *(repr(float(v)) for v in y)] for t, y in zip(tr.t, tr.y_full)))
    if args.events:
        _sim_write_csv(args.events, ["t", "surface", "kind"], ([repr(float(t)), name, kind] for t, name, kind in rows))
    n_cross = sum(1 for r in rows if r[2] == "crossing")
    print(f"simulate: {model.variant} model of {system.name}, Ω = {args.omega:g}, ε = {system.eps:g}, t = 0 … {args.t_end:g}")
    print(f"  {len(tr.t)} samples of {', '.join(tr.output_names)} -> {args.out}")
    print(f"  {n_cross} crossings, {len(tr.sliding_intervals)} sliding intervals (total sliding time {tr.sliding_time():.6g})"
          + (f" -> {args.events}" if args.events else ""))
    if args.plot:
        _sim_plot(tr, args, model)
        print(f"  plot: {args.plot}")
    return 0


def _sim_plot(tr, args, model) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = tr.output_names
    fig, axes = plt.subplots(len(names), 1, figsize=(8, 1.7 * len(names) + 0.6), sharex=True, squeeze=False)
    for i, (ax, name) in enumerate(zip(axes[:, 0], names)):
        ax.plot(tr.t, tr.y_full[:, i], lw=1.0)
        for a, b, _ in tr.sliding_intervals:
            ax.axvspan(a, b, color="tab:red", alpha=0.3, lw=0.8)
        ax.set_ylabel(name)
    axes[-1, 0].set_xlabel("t")
    title = f"{model.variant} model, Ω = {args.omega:g}"
    if tr.sliding_intervals:
        title += f" (sliding shaded: {len(tr.sliding_intervals)} intervals)"
    axes[0, 0].set_title(title)
    fig.tight_layout()
    fig.savefig(args.plot, dpi=120)
    plt.close(fig)


# -- frc and error (pwlreduce.frc; added by the FRC/continuation module) -------------------------
_FRC_METHODS = ("sweep-up", "sweep-down", "continuation")


@subcommand
def _add_frc(subparsers) -> None:
    """``pwlreduce frc``: a frequency-response curve by sweep or continuation."""
    p = subparsers.add_parser(
        "frc",
        help="frequency-response curve: brute-force sweep up/down or continuation of periodic orbits",
        description=(
            "Compute the frequency-response curve of the full model or a reduced model on the grid\n"
            "--omega START:STOP:STEP (STOP included when it falls on the grid) and write, for every\n"
            "state (a ROM: its slow states and the lifted fast states), the maximum and minimum over\n"
            "the steady state.  CSV header: omega,period,x1_max,x1_min,x2_max,x2_min,...; a\n"
            "continuation adds branch,stable (and writes its special points to FILE.special.csv).\n\n"
            "  sweep-up / sweep-down: the paper's procedure — start from rest, at each frequency\n"
            "      integrate --periods N periods (default 60) from the state of the previous frequency\n"
            "      (forcing phase restarting at 0), record --record M more (default 4); period =\n"
            "      detected period in forcing periods (0: none within the window).\n"
            "  continuation: pseudo-arclength continuation of periodic orbits over [START, STOP] with\n"
            "      stability (Floquet multipliers), solved exactly at every grid frequency, folds,\n"
            "      period doublings (with the period-2 branch), Neimark-Sacker and grazing points.\n\n"
            "  pwlreduce frc bilinear-stiffness --variant max --omega 0.4:2.6:0.01 --method sweep-up \\\n"
            "      --out max.csv --plot max.png"
        ),
        epilog=_model_epilog(),
        **_PARSER_KW,
    )
    _common_model_args(p)
    g = p.add_argument_group("frequency-response curve")
    g.add_argument("--variant", choices=VARIANTS, default="full", help="the model (default full)")
    g.add_argument("--omega", metavar="START:STOP:STEP", required=True, help="frequency grid, e.g. 0.4:2.6:0.01")
    g.add_argument("--method", choices=_FRC_METHODS, default="sweep-up", help="default sweep-up")
    g.add_argument("--periods", metavar="N", type=_integer(0), default=60,
                   help="sweeps: periods integrated before recording at each Ω (default 60)")
    g.add_argument("--record", metavar="M", type=_integer(1), default=4,
                   help="sweeps: periods recorded at each Ω (default 4)")
    out = p.add_argument_group("output")
    out.add_argument("--out", metavar="FILE", required=True, help="result: FILE.csv or FILE.nc (netCDF)")
    out.add_argument("--plot", metavar="FILE", default=None, help="also draw the FRC of the first state (PNG)")
    p.set_defaults(func=_cmd_frc)


def _cmd_frc(args) -> int:
    from .frc import compute_frc, parse_grid, write_frc
    from .reduce import build_model

    suffix = os.path.splitext(args.out)[1].lower()
    if suffix not in (".csv", ".nc"):
        raise ParameterError(f"--out must end in .csv or .nc, got {args.out!r}")
    grid = parse_grid(args.omega)
    _, system = _load_model_system(args)
    model = build_model(system, args.variant, args.order)
    res = compute_frc(model, grid, args.method, periods=args.periods, record=args.record, progress=True)
    write_frc(res, args.out)
    print(f"frc: {args.method} of the {args.variant} model of {system.name} (ε = {system.eps:g}), "
          f"Ω = {grid.min():g} … {grid.max():g} ({grid.size} grid frequencies) -> {args.out}")
    if args.method == "continuation":
        print(f"  {len(res)} points on {len(res.branches)} branch(es): "
              + "; ".join(f"{b.id}: period {b.n_periods}, {b.n_points} points, {b.end_reason}" for b in res.branches))
        for sp in res.special_points:
            print(f"  {sp.kind} at Ω = {sp.omega:.10g} (branch {sp.branch}, row {sp.index})")
    else:
        counts = {int(k): int((res.period == k).sum()) for k in sorted(set(res.period.tolist()))}
        print("  periods: " + ", ".join(f"{k}: {v}" for k, v in counts.items()))
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        from .plot import plot_frc

        state = res.output_names[0]
        ax = plot_frc(res, state, label=f"{args.variant} ({args.method})")
        ax.set_title(f"{system.name}, ε = {system.eps:g}")
        ax.figure.tight_layout()
        ax.figure.savefig(args.plot, dpi=130)
        plt.close(ax.figure)
        print(f"  plot: {args.plot}")
    return 0


@subcommand
def _add_error(subparsers) -> None:
    """``pwlreduce error``: the relative amplitude error E(Ω) of Eq. (60) between two FRC files."""
    p = subparsers.add_parser(
        "error",
        help="relative amplitude error E(Ω) = (u - ũ)/u (Eq. 60) between two FRCs on one grid",
        description=(
            "E(Ω) = (u(Ω) - ũ(Ω)) / u(Ω) (Eq. 60), u the maximum of --state in the reference FRC (the\n"
            "full model), ũ in the other (a ROM), at every frequency of their common grid; written as\n"
            "CSV with the columns omega,E.  A continuation FRC contributes its largest stable maximum\n"
            "at each grid frequency.\n\n"
            "  pwlreduce error full.csv max.csv --state x1 --out E.csv"
        ),
        **_PARSER_KW,
    )
    p.add_argument("ref", metavar="REF", help="reference FRC (.csv or .nc), e.g. of the full model")
    p.add_argument("other", metavar="OTHER", help="FRC to compare (.csv or .nc), e.g. of a ROM")
    p.add_argument("--state", metavar="NAME", default="x1", help="state whose maximum is compared (default x1)")
    p.add_argument("--out", metavar="FILE", required=True, help="E(Ω) as CSV (columns omega,E) or .nc")
    p.set_defaults(func=_cmd_error)


def _cmd_error(args) -> int:
    import numpy as np

    from .frc import frc_error, write_error

    err = frc_error(args.ref, args.other, args.state)
    write_error(err, args.out)
    E = err["E"].values
    om = err["omega"].values
    finite = np.isfinite(E)
    if np.any(finite):
        i = int(np.nanargmax(np.abs(np.where(finite, E, np.nan))))
        print(f"error: E(Ω) of {args.state} on {E.size} frequencies; max |E| = {abs(E[i]):.3g} at Ω = {om[i]:g} -> {args.out}")
    else:
        print(f"error: E(Ω) of {args.state} on {E.size} frequencies (no finite value) -> {args.out}")
    return 0


# -- reproduce (pwlreduce.reproduce, pwlreduce.report) -------------------------------------
@subcommand
def _add_reproduce(subparsers) -> None:
    """``pwlreduce reproduce``: every computed figure of the paper, its data and the claims report."""
    p = subparsers.add_parser(
        "reproduce",
        help="reproduce the paper's figures (PNG, PDF, data) and check its claims (report.md, report.html)",
        description=(
            "Recompute every figure of the paper that shows a computed result (Figs. 2, 5, 6, 7a, 7b,\n"
            "8, 9, 11a, 11b, 12) with the paper's parameters, and write into DIR\n"
            "  figures/figNN.png, figures/figNN.pdf   the figures\n"
            "  data/figNN*.csv, data/frc_*.csv        the numbers behind them\n"
            "  claims.json, claims.csv                every quantitative claim: the paper's statement,\n"
            "                                         the measured value, how, the criterion, the verdict\n"
            "  report.md, report.html                 the report (the HTML embeds the figures)\n\n"
            "  pwlreduce reproduce --out demo-output            # the paper's grids (well under 3 min)\n"
            "  pwlreduce reproduce --out quick --quick          # coarser grids (under a minute)\n"
            "  pwlreduce reproduce --out f11 --quick --only fig11   # one figure (and what it needs)"
        ),
        **_PARSER_KW,
    )
    p.add_argument("--out", metavar="DIR", required=True, help="output directory (created if needed)")
    p.add_argument("--quick", action="store_true", help="coarser frequency grids and shorter transients (for tests)")
    p.add_argument("--no-progress", action="store_true", help="no progress display on stderr")
    p.add_argument("--only", metavar="NAME[,NAME...]",
                   help="write only these steps: closed_forms, structure, fig02, fig05_06, fig07, fig08_09, fig11, "
                        "fig12, orders, or figure keys (fig07a, ...); the steps they need are computed too")
    p.add_argument("--skip-beyond", action="store_true", help="skip the order study beyond the paper")
    p.set_defaults(func=_cmd_reproduce)


def _cmd_reproduce(args) -> int:
    from .reproduce import reproduce

    rep = reproduce(args.out, quick=args.quick, progress=not args.no_progress, only=args.only,
                    skip_beyond=args.skip_beyond)
    counts = rep.verdict_counts()
    print(f"reproduce: {len(rep.figures)} figures, {len(rep.claims)} claims ({counts['agrees']} agree, "
          f"{counts['partly']} partly, {counts['disagrees']} disagree) in {rep.total_seconds:.1f} s "
          f"({rep.settings.mode} mode) -> {args.out}")
    for c in rep.claims:
        if c.verdict != "agrees":
            print(f"  {c.verdict:<9} {c.source}: {c.paper}")
    print(f"  report: {rep.report_md}, {rep.report_html}")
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
    from threadpoolctl import threadpool_limits

    # every matrix here is small: BLAS threads only add overhead (parallel studies use processes)
    with warnings.catch_warnings(), threadpool_limits(limits=1, user_api="blas"):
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
