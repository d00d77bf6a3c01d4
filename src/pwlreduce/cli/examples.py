"""``python -m pwlreduce.examples``: list the shipped example system files, or copy some of them.

The command of :mod:`pwlreduce.examples` (its ``__main__``); the files and the functions that list
and copy them stay in that package.
"""

from __future__ import annotations

import argparse
import sys

from ..errors import ParameterError
from ..examples import copy_examples, example_names

#: the program name in the usage line and the error messages
PROG = "python -m pwlreduce.examples"


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``python -m pwlreduce.examples [NAME...] [--to DIR]``.

    Returns
    -------
    argparse.ArgumentParser
        A plain argparse parser: a usage error prints the usage and exits with code 2.
    """
    parser = argparse.ArgumentParser(
        prog=PROG,
        description="List the example system files of pwlreduce, or copy some of them.",
    )
    parser.add_argument("names", nargs="*", metavar="NAME", help="example files to copy (none: list them)")
    parser.add_argument("--to", default=".", metavar="DIR", help="directory to copy into (default: the current one)")
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run ``python -m pwlreduce.examples [NAME...] [--to DIR]``.

    Without names it prints the example file names, one a line; with names it copies those files
    into ``--to`` (default the current directory) and prints the new paths.

    Parameters
    ----------
    argv : list of str, optional
        The arguments (default ``sys.argv[1:]``).

    Returns
    -------
    int
        The exit code: 0, or 2 for an unknown name or a directory that cannot be written (one
        line ``pwlreduce.examples: error: <message>`` on stderr).
    """
    args = build_parser().parse_args(argv)
    if not args.names:
        print("\n".join(example_names()))
        return 0
    try:
        for path in copy_examples(args.names, args.to):
            print(path)
    except (ParameterError, OSError) as exc:
        print(f"pwlreduce.examples: error: {exc}", file=sys.stderr)
        return 2
    return 0
