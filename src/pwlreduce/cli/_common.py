"""Shared pieces of the command line: the parser class, argument types, the model arguments,
the loaders and the one-line error and warning output.

Imports only the standard library and light pwlreduce modules at module level (see the package
docstring).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import sys
from collections.abc import Callable, Sequence

from .._util import MIN_EPS, atomic_write, check_writable, integer, positive_float
from ..errors import ParameterError
from ..models.catalog import LoadedModel, check_no_eps, load

__all__ = ["PROG", "LoadedModel"]

PROG = "pwlreduce"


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


def _add_command(
    subparsers, name: str, func: Callable, help: str, description: str, *, model_args: bool = False
) -> argparse.ArgumentParser:
    """Add the parser of the sub-command ``name``, run by ``func``.

    Every sub-command's parser takes its one-line ``help`` (in ``pwlreduce --help``), its
    ``description`` (line breaks kept) and :data:`_PARSER_KW`; a command on a model also takes
    the common model arguments (:func:`_common_model_args`) and the models with their ε defaults
    as its epilog.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        What ``add_subparsers`` returned.
    name : str
        The sub-command.
    func : callable
        ``func(args) -> int``, the command (``args.func``).
    help, description : str
        The texts of ``pwlreduce --help`` and ``pwlreduce NAME --help``.
    model_args : bool
        Add the model arguments and the models' epilog.

    Returns
    -------
    argparse.ArgumentParser
        The new parser, for the command's own arguments.
    """
    epilog = _model_epilog() if model_args else None
    parser = subparsers.add_parser(name, help=help, description=description, epilog=epilog, **_PARSER_KW)
    if model_args:
        _common_model_args(parser)
    parser.set_defaults(func=func)
    return parser


# -- registry helpers --------------------------------------------------------------------------
def _models():
    from ..models.catalog import MODELS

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
            raise argparse.ArgumentTypeError(f"expected NAME=VALUE (or comma-separated a=1,b=2), got {part!r}")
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
        return positive_float(None, None, text)
    except ParameterError:
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text!r}") from None


#: options whose value may start with a minus sign (a negative first number): argparse would read
#: ``--x0 -0.17,0`` as two options, so :func:`_glue_negative_values` makes it ``--x0=-0.17,0``
#: options whose value may start with "-", and what such a value looks like: a negative number
#: (``--x0 -0.17,0``), or a region label of + and - (``--variant --,max``, ``--variant -``)
NEGATIVE_VALUE_OPTIONS = {
    "--x0": re.compile(r"^-\.?\d"),
    "--variant": re.compile(r"^[-+]+([,/].*)?$"),
}


def _glue_negative_values(argv: Sequence[str]) -> list[str]:
    """``argv`` with a value that starts with "-" joined to its option by ``=``, for the options
    of :data:`NEGATIVE_VALUE_OPTIONS` and the values they take (``--x0 -0.17,0`` →
    ``--x0=-0.17,0``, ``--variant --,max`` → ``--variant=--,max``); the arguments after ``--``
    are left alone."""
    out: list[str] = []
    for arg in argv:
        looks = NEGATIVE_VALUE_OPTIONS.get(out[-1]) if out else None
        if looks is not None and "--" not in out and looks.match(arg):
            out[-1] = f"{out[-1]}={arg}"
        else:
            out.append(arg)
    return out


def _eps(text: str) -> float:
    """An argparse type: ε, a finite number ≥ :data:`pwlreduce._util.MIN_EPS`."""
    eps = _positive_float(text)
    if eps < MIN_EPS:
        raise argparse.ArgumentTypeError(
            f"must be at least {MIN_EPS:g}, got {text!r}: below it the fast time scale is beyond what double "
            "precision separates from the slow one"
        )
    return eps


def _integer(minimum: int) -> Callable[[str], int]:
    """An argparse type: an integer ≥ ``minimum``."""

    def parse(text: str) -> int:
        try:
            return integer(None, None, int(text), minimum)
        except (ValueError, ParameterError):
            raise argparse.ArgumentTypeError(f"must be an integer ≥ {minimum}, got {text!r}") from None

    return parse


#: the per-fast-variable matching rules of pwlreduce.reduction.RULES (not imported: reduce is heavy at parse time)
_RULES = ("min", "max", "plus", "minus")

#: further rules of systems with several elements (pwlreduce.reduction.rom.HINGE_RULES), besides a
#: region label such as +- (one character per element)
_HINGE_RULES = ("far-field",)
#: the rule chosen from runs of the ROM over the requested frequencies (pwlreduce.studies.nearfield)
_NEAR_FIELD = "near-field"
_LABEL = re.compile(r"^[+-]+$")

#: help text of --variant
VARIANT_HELP = (
    "full, critical, discontinuous, auto (the bridged composition: each region's own slow manifold outside O(ε) "
    "bands, continuous; docs/lattice.md), min, max, far-field (the paper's a priori min/max lattice), near-field "
    "(a lattice chosen from runs of the reduced model over the requested frequencies), or one lattice rule per "
    "fast variable from min, max, plus, minus, far-field, near-field, comma-separated in the order of the fast "
    "variables (e.g. max,max,min); for a system with several elements ([[element]] tables) the rules are min, "
    "max, far-field or a region label such as +- (write --variant=-+,max when the value starts with '-')"
)


def _variant(text: str):
    """An argparse type: a model variant name (``pwlreduce._util.VARIANTS``) or a tuple of rules,
    one per fast variable (``max,max,min``, ``auto,+-``, or one region label ``+-``; their number
    and meaning are checked when the model is built)."""
    from .._util import VARIANTS

    name = text.strip().lower()
    if name in VARIANTS or name == _NEAR_FIELD:
        return name
    rules = tuple(r.strip().lower() for r in name.split(","))
    known = (*_RULES, *_HINGE_RULES, _NEAR_FIELD)
    if all(r in known or _LABEL.match(r) for r in rules) and ("," in name or _LABEL.match(name)):
        return rules
    if "auto" in rules and "," in name:
        raise argparse.ArgumentTypeError(
            "auto is a composition of the whole model (the bridged ROM), not a rule per fast variable; per fast "
            f"variable use {', '.join(_RULES[:2])}, far-field or a region label such as +-, got {text!r}"
        )
    raise argparse.ArgumentTypeError(
        f"expected one of {', '.join(VARIANTS)}, near-field or comma-separated rules from "
        f"{', '.join(_RULES)} (one per fast variable; with several elements also far-field or a region label "
        f"such as +-), got {text!r}"
    )


def _variant_lines(model) -> list[str]:
    """``  rules per fast variable: y1 → min, y2 → max`` for a ROM matched per fast variable (auto or a
    rule list), else nothing; for a ROM of a system with several elements the composition of each
    fast variable (``y1 = max(min(h[--], h[+-]), h[-+])``)."""
    rules = getattr(model, "rules", None)
    variant = getattr(model, "variant", "")
    one = _one_element(model)  # the paper's rules, not a lattice (nor its choices: computed on access)
    choices = None if one else getattr(model, "choices", None)
    if choices is not None and rules:
        far = any(getattr(c, "rule", "") == "far-field" for c in choices)
        how = " (a priori, Ovchinnikov's groups; docs/lattice.md)" if far else ""
        if getattr(model, "kind", "") == "bridged":
            how = " (bridged: each region's own manifold outside O(ε) bands; docs/lattice.md)"
        how = " (near-field: chosen from the ROM's orbits; docs/lattice.md)" if variant == _NEAR_FIELD else how
        out = [f"  composition per fast variable{how}:"]
        for c in choices:
            wrong = getattr(c, "wrong_regions", ())
            note = "" if c.consistent else (f" (not the own piece deep inside {', '.join(wrong)})" if wrong else
                                            " (far field undecided)")  # fmt: skip
            out.append(f"    {c.fast_name} = {c.expression('h')}{note}")
        return out
    if not rules or (variant in _RULES and len(set(rules)) == 1):
        return []
    names = model.system.fast_names
    how = (
        " (chosen a priori by the far-field argument, pwlreduce.reduction.a_priori_rules)"
        if variant == "far-field"
        else ""
    )
    how = " (near-field: chosen from the ROM's orbits, pwlreduce.studies.nearfield)" if variant == _NEAR_FIELD else how
    return [f"  rules per fast variable{how}: " + ", ".join(f"{n} → {r}" for n, r in zip(names, rules))]


def _one_element(model) -> bool:
    """Whether ``model`` is a one-element ROM other than the bridged one (the paper's closed forms)."""
    system = getattr(model, "system", None)
    return getattr(system, "n_elements", 0) == 1 and getattr(model, "kind", "") != "bridged"


def warn_composition(model) -> None:
    """Warn (one line each) where a continuous ROM's composition is not every region's own slow
    manifold deep inside it (``consistent = False``), naming the fast variables and regions."""
    import warnings

    from ..errors import CompositionWarning

    if _one_element(model):  # the paper's min/max: a composition that is not the critical manifold warned at build
        return
    bad = [c for c in getattr(model, "choices", None) or () if not c.consistent]
    if not bad or getattr(model, "kind", "") == "critical":
        return
    where = "; ".join(
        f"{c.fast_name} in region{'s' if len(c.wrong_regions) != 1 else ''} {', '.join(c.wrong_regions)}"
        if getattr(c, "wrong_regions", ())
        else f"{c.fast_name} (far field undecided)"
        for c in bad
    )
    fix = (
        "variant 'discontinuous' keeps every region's own manifold there (the bridged composition is built across "
        "coupled classes here: " + "; ".join(model.couplings) + ")"
        if getattr(model, "couplings", ())
        else "variant 'auto' (the bridged composition) keeps every region's own manifold there"
    )
    warnings.warn(
        f"the {model.variant} composition follows another region's slow manifold deep inside some regions: {where}; "
        + fix,
        CompositionWarning,
        stacklevel=2,
    )


def resolve_variant(system, variant, order, omegas):
    """``--variant`` with ``near-field`` resolved on the frequencies ``omegas`` (the others unchanged)."""
    if variant != _NEAR_FIELD and (isinstance(variant, str) or _NEAR_FIELD not in variant):
        return variant
    from ..studies.nearfield import resolve_variant as resolve

    return resolve(system, variant, order, omegas)


def _order(text: str):
    from ..reduction.manifolds import parse_order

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
    group.add_argument("model", nargs="?", metavar="MODEL", type=_model_name, help=f"a built-in model: {models}")
    group.add_argument(
        "--model",
        dest="model_option",
        metavar="MODEL",
        type=_model_name,
        default=None,
        help="the same as the positional MODEL (e.g. --model chain --set n_slow=4,n_fast=2)",
    )
    group.add_argument(
        "--system",
        metavar="FILE",
        help="read the system from a TOML file instead (examples: python -m pwlreduce.examples)",
    )
    group.add_argument(
        "--set",
        metavar="NAME=VALUE",
        action="append",
        type=_assignments,
        default=[],
        help="override a parameter (repeatable; also comma-separated: a=1,b=2)",
    )
    group.add_argument(
        "--eps", metavar="E", type=_eps, default=None, help=f"ε ≥ {MIN_EPS:g} (default: the model's, see below)"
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
    """The ``--set`` assignments as {name: value}.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line; ``args.set`` (absent or empty: none) holds one list of
        (name, value) pairs per ``--set`` option.

    Returns
    -------
    dict of str to float
        Every assigned value by name; of two assignments to one name the later wins.
    """
    out: dict[str, float] = {}
    for group in getattr(args, "set", None) or []:
        for name, value in group:
            out[name] = value
    return out


def _model_choice(args) -> tuple[str | None, str | None]:
    """(MODEL, --system FILE) of the common model arguments: exactly one of them is given.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line, with the attributes ``model``, ``model_option`` (``--model``)
        and ``system`` (any may be missing).

    Returns
    -------
    tuple of (str or None, str or None)
        The model name (positional MODEL or ``--model``) and the system file; one is None.

    Raises
    ------
    ParameterError
        For neither or both of them, or two different model names.
    """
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


def _load(args, require_eps: bool, symbolic: bool | None) -> LoadedModel:
    """:func:`pwlreduce.models.catalog.load` of the common model arguments (``--set eps=`` refused)."""
    model, path = _model_choice(args)
    values = _set_values(args)
    check_no_eps(values)
    return load(model, path, values, getattr(args, "eps", None), require_eps=require_eps, symbolic=symbolic)


def _load_model_system(args, require_eps: bool = True, symbolic: bool = False) -> LoadedModel:
    """The SymbolicSystem and the numeric CPWLSystem chosen by the common model arguments.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line (the arguments of :func:`_common_model_args`).
    require_eps : bool
        For a system file without ``eps`` and no ``--eps``: an error (True), or a placeholder ε
        (for commands whose output does not depend on ε).
    symbolic : bool
        Build the symbolic system of a generated model (the chain) too; the other models and
        system files always have it.

    Returns
    -------
    LoadedModel
        ``(symbolic, system)``; ε is ``--eps``, else the model's default (the registry's, or the
        system file's ``eps``).

    Raises
    ------
    ParameterError
        For neither or both of MODEL and --system, ε in --set, an unknown parameter, or no ε.
    SystemFileError, ContinuityError, OSError
        From reading the system file.
    """
    return _load(args, require_eps, True if symbolic else None)


def _load_system(args, require_eps: bool = True):
    """The numeric system of the common model arguments (no symbolic form; no sympy for a built-in model).

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line (the arguments of :func:`_common_model_args`).
    require_eps : bool
        As for :func:`_load_model_system`.

    Returns
    -------
    CPWLSystem or HingeSystem

    Raises
    ------
    ParameterError, SystemFileError, ContinuityError, OSError
        As :func:`_load_model_system`.
    """
    return _load(args, require_eps, False).system


# -- output files ------------------------------------------------------------------------------
#: what Ω is measured in, for the options' help
OMEGA_UNIT = "rad per the model's time unit: pwlreduce models MODEL"


def add_variant(group, help: str, *, default=None, required: bool = False, repeat: bool = False, parse=None) -> None:
    """``--variant VARIANT``: the model a command runs (``repeat``: repeatable, a list), read by
    ``parse`` (default :func:`_variant`, the syntax of every command: full, a ROM, a list per
    fast variable)."""
    options = {"action": "append"} if repeat else {}
    group.add_argument(
        "--variant", metavar="VARIANT", type=parse or _variant, default=default, required=required, help=help, **options
    )


def add_sweep_lengths(group, *, defaults: bool = True, prefix: str = "") -> None:
    """``--periods N``, the transient periods integrated before recording at each Ω (default 60),
    and ``--record M``, the periods recorded (default 4); ``help`` texts start with ``prefix``.
    With ``defaults=False`` an option not given stays None (a study tells a resume's options
    apart so)."""
    for flag, metavar, minimum, default, what in (
        ("--periods", "N", 0, 60, "periods integrated before recording at each Ω"),
        ("--record", "M", 1, 4, "periods recorded at each Ω"),
    ):
        group.add_argument(
            flag,
            metavar=metavar,
            type=_integer(minimum),
            default=default if defaults else None,
            help=f"{prefix}{what} (default {default})",
        )


def add_out(group, what: str, metavar: str = "FILE") -> None:
    """``--out FILE`` (required): where the result goes, ``what`` it holds (checked by
    :class:`_Outputs` before any work)."""
    group.add_argument("--out", metavar=metavar, required=True, help=what)


def add_json(group, what: str) -> None:
    """``--json``: print one JSON object, ``what`` it holds, instead of the text output."""
    group.add_argument("--json", action="store_true", help=f"print one JSON object {what}")


def add_plot(group, what: str, metavar: str = "FILE") -> None:
    """``--plot FILE``: also draw ``what`` (the suffix is checked by :func:`check_plot_format`)."""
    group.add_argument("--plot", metavar=metavar, default=None, help=f"also {what}")


def add_output_name(group, flag: str, help: str, *, metavar: str = "NAME", repeat: bool = False) -> None:
    """``flag NAME``: an output of the model by name (``repeat``: repeatable, a list); None when not
    given, the command's default (its first output, or every output)."""
    options = {"action": "append"} if repeat else {}
    group.add_argument(flag, metavar=metavar, default=None, help=help, **options)


def add_omega(group) -> None:
    """``--omega W``: one forcing frequency Ω (> 0), required (simulate, sensitivity)."""
    group.add_argument(
        "--omega", metavar="W", type=_positive_float, required=True, help=f"forcing frequency Ω ({OMEGA_UNIT})"
    )


def check_plot_format(path: str) -> None:
    """Refuse, before any work, a ``--plot`` path whose suffix matplotlib cannot write.

    Raises
    ------
    ParameterError
        Naming the formats it can write.
    """
    from matplotlib.backend_bases import FigureCanvasBase

    formats = FigureCanvasBase.get_supported_filetypes()
    suffix = os.path.splitext(path)[1].lower().lstrip(".")
    if suffix not in formats:
        raise ParameterError(
            f"--plot {path!r}: {'.' + suffix if suffix else 'a name without suffix'} is not an image format "
            f"matplotlib writes; give a path ending in one of {', '.join('.' + f for f in sorted(formats))}"
        )


class _Outputs:
    """The output files of one command, checked before any work is done.

    ``_Outputs(("--out", path), ("--events", None), ..., inputs=[("--system", file)])`` refuses
    two outputs on one path, an output that is one of the command's ``inputs`` (it would be
    overwritten by the result) and a path that cannot be written (OSError "cannot write ...");
    :meth:`write` writes atomically and says on stderr when it replaces a file that existed before
    the run ("pwlreduce: overwriting X").
    """

    def __init__(self, *outputs: tuple[str, str | None], inputs: Sequence[tuple[str, str | None]] = ()):
        self._existed: set[str] = set()
        read: dict[str, str] = {}
        for flag, path in inputs:  # (the first input of a path names it: REF of `error A A`)
            if path is not None:
                read.setdefault(os.path.realpath(path), flag)
        seen: dict[str, str] = {}
        for flag, path in outputs:
            if path is None:
                continue
            key = os.path.realpath(path)
            if key in read:
                raise ParameterError(
                    f"{flag} {path!r} is the input {read[key]}: the result would overwrite it; give {flag} its own path"
                )
            if key in seen:
                raise ParameterError(
                    f"{seen[key]} and {flag} name the same file {path!r}: give each output its own path"
                )
            seen[key] = flag
            if flag == "--plot":
                check_plot_format(path)
            if check_writable(path, f"{flag} file"):
                self._existed.add(key)

    def write(self, path, content, **kwargs):
        """:func:`pwlreduce._util.atomic_write` and the overwrite note."""
        out = atomic_write(path, content, **kwargs)
        self.written(path)
        return out

    def save_plot(self, path, draw: Callable) -> None:
        """Draw with ``draw() -> Axes`` on the Agg backend, save the figure to ``path`` (PNG, atomically)
        and close it; print ``  plot: path``."""
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        ax = draw()
        ax.figure.tight_layout()
        try:
            self.write(path, lambda tmp: ax.figure.savefig(tmp, dpi=130))
        finally:
            plt.close(ax.figure)
        print(f"  plot: {path}")

    def written(self, path) -> None:
        """Say that ``path`` was replaced, if it existed before the run."""
        if os.path.realpath(path) in self._existed:
            print(f"{PROG}: overwriting {path}", file=sys.stderr)


def _print_json(obj) -> None:
    """Print one JSON document on stdout."""
    print(json.dumps(obj, indent=2, ensure_ascii=False))


# -- one-line errors and warnings ------------------------------------------------------------
def _one_line(text) -> str:
    return " ".join(str(text).split())


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    print(f"{PROG}: warning: {_one_line(message)}", file=sys.stderr)


#: advice of the Python API that a command-line user cannot follow → what to do on the command line
_CLI_ADVICE = {
    "perturb the initial state or widen Exact(noise_rtol=…)": (
        "perturb the initial state (--x0), or make the model less stiff (in the system file or with --set): "
        "an element's gain far larger than the other entries keeps a switching function within round-off of zero"
    ),
}


def _error(message: str) -> int:
    for api, cli in _CLI_ADVICE.items():
        message = message.replace(api, cli)
    print(f"{PROG}: error: {_one_line(message)}", file=sys.stderr)
    return 2


def _os_message(exc: OSError) -> str:
    # writers raise "cannot write <path>: <reason>" (pwlreduce._util.atomic_write); the rest are reads
    if exc.filename is not None and exc.strerror:
        return f"cannot read {exc.filename}: {exc.strerror}"
    return str(exc) or type(exc).__name__
