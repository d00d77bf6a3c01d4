"""The ``pwlreduce`` command line: a thin layer over the library.

Structure (for adding sub-commands)
-----------------------------------
One module per sub-command (:mod:`.derive`, :mod:`.study`, :mod:`.check`, :mod:`.simulate`,
:mod:`.frc`, :mod:`.sensitivity`, :mod:`.optimize`, :mod:`.chart`, :mod:`.error`, :mod:`.models`, :mod:`.reproduce`, :mod:`.warmup`), each with a function ``add(subparsers)`` that adds
its parser with :func:`~._common._add_command` (the help, the description, the formatter, the
function that runs it and, for a command on a model, the model arguments) and then its own options::

    HELP = "..."                               # the line in `pwlreduce --help`
    DESCRIPTION = "..."                        # the text of `pwlreduce simulate --help`

    def add(subparsers) -> None:
        p = _add_command(subparsers, "simulate", _cmd_simulate, HELP, DESCRIPTION, model_args=True)
        p.add_argument(...)                    # model_args: MODEL | --system FILE, --set, --eps, --order

    def _cmd_simulate(args) -> int:
        from ..engine import simulate          # heavy imports here, not at module level
        system = _load_system(args)
        ...
        return 0

and listed in :data:`_SUBCOMMANDS` below (an extension may also register an adder with
:func:`subcommand`).  The command function returns the exit code.  It may raise any library
error: :func:`main` turns every :class:`~pwlreduce.errors.PwlReduceError`, ``ValueError`` and
``OSError`` — and, as a last resort, ``MemoryError``, arithmetic errors and any other exception
(named by its type) — into one line ``pwlreduce: error: <message>`` on stderr and exit code 2
(never a traceback; ``--debug`` re-raises; Ctrl-C exits 130), and prints every warning as one line
``pwlreduce: warning: <message>``.  Usage errors found by argparse are reported the same way.
Helpers (:mod:`._common`): ``_add_command``, ``_common_model_args``, ``_load_model_system`` (symbolic
and numeric), ``_load_system`` (numeric only), ``_model_choice``, ``_set_values``, ``_print_json``,
``_PARSER_KW``.  The example files' command ``python -m pwlreduce.examples`` is :mod:`.examples`.

Start-up time: the parser is built without importing sympy, numba, matplotlib, xarray, cvxpy or
dask; every command imports what it needs inside its command function.  These function-local
imports are for start-up time (``pwlreduce --help`` and argument errors stay fast), not to hide
import cycles: there are none (tests/test_layers.py).
"""

from __future__ import annotations

import argparse
import os
import sys
import warnings
from collections.abc import Callable

from .._util import single_blas
from ..errors import PwlReduceError
from . import chart, check, derive, error, frc, models, optimize, reproduce, sensitivity, simulate, study, warmup
from ._common import (  # noqa: F401  (the helpers of the module docstring, for extensions and tests)
    _PARSER_KW,
    PROG,
    LoadedModel,
    _add_command,
    _ArgumentParser,
    _common_model_args,
    _eps_defaults_text,
    _error,
    _glue_negative_values,
    _HelpFormatter,
    _load_model_system,
    _load_system,
    _model_choice,
    _model_epilog,
    _os_message,
    _print_json,
    _set_values,
    _show_warning,
    _UsageError,
)

__all__ = ["main", "build_parser", "subcommand"]

#: sub-command adders, in the order they appear in ``--help``
_SUBCOMMANDS: list[Callable[[argparse._SubParsersAction], None]] = [
    models.add,
    derive.add,
    study.add,
    check.add,
    simulate.add,
    frc.add,
    sensitivity.add,
    optimize.add,
    chart.add,
    error.add,
    reproduce.add,
    warmup.add,
]


def subcommand(adder: Callable[[argparse._SubParsersAction], None]):
    """Register a function that adds one sub-command parser (see the module docstring)."""
    _SUBCOMMANDS.append(adder)
    return adder


class _VersionAction(argparse.Action):
    """``--version``: reads the version only when asked (importlib.metadata costs start-up time)."""

    def __init__(self, option_strings, dest=argparse.SUPPRESS, default=argparse.SUPPRESS, help=None):
        super().__init__(option_strings, dest=dest, default=default, nargs=0, help=help)

    def __call__(self, parser, namespace, values, option_string=None):
        from .. import __version__

        print(f"{parser.prog} {__version__}")
        parser.exit()


# -- parser and main ---------------------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    """The full argument parser (every registered sub-command)."""
    parser = _ArgumentParser(
        prog=PROG,
        description="Model order reduction of slow–fast continuous piecewise-linear (CPWL) systems.",
        epilog=_eps_defaults_text(),
        formatter_class=_HelpFormatter,
    )
    parser.add_argument("--version", action=_VersionAction, help="show the program's version number and exit")
    parser.add_argument("--debug", action="store_true", help="show Python tracebacks of errors (for bug reports)")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for adder in _SUBCOMMANDS:
        adder(subparsers)
    for sub in subparsers.choices.values():
        _add_force(sub)
    return parser


def _add_force(sub: argparse.ArgumentParser) -> None:
    """``--force`` on every command on a model (the time budget, :data:`pwlreduce.reduction.cost.CLI_TIME_BUDGET`);
    where a command has its own ``--force`` (simulate, frc) that one lifts the time budget too."""
    from ..reduction.cost import CLI_TIME_BUDGET

    if "--system" not in sub._option_string_actions:
        return
    budget = f"estimated beyond the time budget ({CLI_TIME_BUDGET:g} s: a system of many elements)"
    own = sub._option_string_actions.get("--force")
    if own is not None:
        own.help = f"{own.help}, or {budget}"
        return
    sub.add_argument("--force", action="store_true", help=f"run even a step {budget}")


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit code (0 ok, 2 bad input)."""
    parser = build_parser()
    try:
        args = parser.parse_args(_glue_negative_values(sys.argv[1:] if argv is None else argv))
    except _UsageError as exc:
        return _error(str(exc))
    except SystemExit as exc:  # --help, --version
        return exc.code if isinstance(exc.code, int) else 0
    # every matrix here is small: BLAS threads only add overhead (parallel studies use processes)
    from ..reduction.cost import CLI_TIME_BUDGET, work_budget

    budget = None if getattr(args, "force", False) else CLI_TIME_BUDGET
    with warnings.catch_warnings(), single_blas(), work_budget(budget):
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
        except MemoryError as exc:
            if args.debug:
                raise
            detail = f" ({_lower_first(str(exc))})" if str(exc) else ""
            return _error(f"out of memory{detail}: reduce the problem size (grid, samples, periods, states)")
        except (ArithmeticError, RecursionError) as exc:  # ZeroDivisionError, OverflowError, FloatingPointError
            if args.debug:
                raise
            return _error(
                f"numerical failure ({type(exc).__name__}: {exc}): check the parameter values for "
                "zeros, huge or tiny magnitudes"
            )
        except Exception as exc:  # noqa: BLE001 - the last resort: one line, never a traceback
            if args.debug:
                raise
            return _error(
                f"unexpected {type(exc).__name__}: {exc or '(no message)'} "
                f"(a bug: please report it with the output of '{PROG} --debug ...')"
            )


def _lower_first(text: str) -> str:
    return text[:1].lower() + text[1:]
