"""``pwlreduce error``: the relative amplitude error E(Ω) of Eq. (60) between two FRC files."""

from __future__ import annotations

import os

from ..errors import ParameterError
from ._common import _PARSER_KW, _Outputs


# -- error (pwlreduce.frc_io) -------------------------------------------------------------------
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

    from ..frc_io import frc_error_table, write_error

    for flag, path in (("REF", args.ref), ("OTHER", args.other)):
        if os.path.realpath(path) == os.path.realpath(args.out):
            raise ParameterError(f"--out {args.out!r} is the input {flag}: give the error file its own path")
    suffix = os.path.splitext(args.out)[1].lower()
    if suffix not in (".csv", ".nc"):
        raise ParameterError(f"--out must end in .csv or .nc, got {args.out!r}")
    outputs = _Outputs(("--out", args.out))
    err = frc_error_table(args.ref, args.other, args.state)  # CSV files are read without xarray
    write_error(err, args.out)  # atomic
    outputs.written(args.out)
    E = err["E"]
    om = err["omega"]
    finite = np.isfinite(E)
    if np.any(finite):
        i = int(np.nanargmax(np.abs(np.where(finite, E, np.nan))))
        print(
            f"error: E(Ω) of {args.state} on {E.size} frequencies; max |E| = {abs(E[i]):.3g} at Ω = {om[i]:g} -> {args.out}"
        )
    else:
        print(f"error: E(Ω) of {args.state} on {E.size} frequencies (no finite value) -> {args.out}")
    return 0


add = _add_error
