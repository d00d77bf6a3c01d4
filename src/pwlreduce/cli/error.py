"""``pwlreduce error``: the relative amplitude error E(Ω) of Eq. (60) between two FRC files."""

from __future__ import annotations

import os

from ..errors import ParameterError
from ..files.frc_file import ERROR_MEASURES
from ._common import PROG, _add_command, _Outputs, add_out

HELP = "relative amplitude error E(Ω) = (u - ũ)/u (Eq. 60) between two FRCs on one grid"
DESCRIPTION = (
    "--measure eq60 (default): E(Ω) = (u(Ω) - ũ(Ω)) / u(Ω) (Eq. 60), u the maximum of --state in\n"
    "the reference FRC (the full model), ũ in the other (a ROM), at every frequency of their\n"
    "common grid; written as CSV with the columns omega,E.  A continuation FRC contributes its\n"
    "largest stable maximum at each grid frequency.\n\n"
    "--measure amplitude: the peak-normalised amplitude error E(Ω) = |Ã(Ω) - A(Ω)| / max A,\n"
    "A = (max - min)/2 of --state (half its peak-to-peak value) in REF, Ã in OTHER, on the\n"
    "frequencies where REF is period 1 (a continuation: its stable period-1 grid rows); its\n"
    "maximum E = max_Ω E(Ω) is printed.  It stays finite where a mean offset brings the\n"
    "maximum near zero, where Eq. (60) does not.  Columns omega,E,A_ref,A_other (the used\n"
    "frequencies); the frequencies left out (REF not period 1, or no stable point) are listed\n"
    "on stderr.\n\n"
    "  pwlreduce error full.csv max.csv --state x1 --out E.csv\n"
    "  pwlreduce error full.csv max.csv --state x1 --measure amplitude --out A.csv"
)


def add(subparsers) -> None:
    """Add ``pwlreduce error`` to ``subparsers``."""
    p = _add_command(subparsers, "error", _cmd_error, HELP, DESCRIPTION)
    p.add_argument("ref", metavar="REF", help="reference FRC (.csv or .nc), e.g. of the full model")
    p.add_argument("other", metavar="OTHER", help="FRC to compare (.csv or .nc), e.g. of a ROM")
    p.add_argument("--state", metavar="NAME", default="x1", help="state whose maximum is compared (default x1)")
    p.add_argument(
        "--measure",
        choices=ERROR_MEASURES,
        default="eq60",
        help="eq60 (default): (u - ũ)/u of Eq. (60), columns omega,E; amplitude: |Ã - A| / max A on the "
        "period-1 frequencies of REF, A = (max - min)/2, columns omega,E,A_ref,A_other",
    )
    add_out(p, "E(Ω) as CSV (columns omega,E; amplitude: omega,E,A_ref,A_other) or .nc")


def _cmd_error(args) -> int:
    import numpy as np

    from ..files.frc_file import frc_error_table, write_error

    suffix = os.path.splitext(args.out)[1].lower()
    if suffix not in (".csv", ".nc"):
        raise ParameterError(f"--out must end in .csv or .nc, got {args.out!r}")
    outputs = _Outputs(("--out", args.out), inputs=[("REF", args.ref), ("OTHER", args.other)])
    if args.measure == "amplitude":
        return _amplitude(args, outputs)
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
    if not np.all(finite):
        import sys

        listed = ", ".join(f"{w:g}" for w in om[~finite])
        print(
            f"{PROG}: note: E(Ω) is not a number at {int(np.sum(~finite))} of {E.size} frequencies (a zero or "
            f"missing amplitude of REF there), left out of max |E|: Ω = {listed}",
            file=sys.stderr,
        )
    return 0


def _amplitude(args, outputs) -> int:
    """``--measure amplitude``: E = max |Ã − A| / max A on the period-1 frequencies of REF."""
    import sys

    from ..files.frc_file import frc_amplitude_error_table, write_error

    err = frc_amplitude_error_table(args.ref, args.other, args.state)
    write_error(err, args.out)  # atomic
    outputs.written(args.out)
    left = err["left_out"]
    n = err["omega"].size
    print(
        f"error: amplitude error of {args.state} on {n} frequencies (REF period 1); E = max |Ã - A| / max A = "
        f"{err['E_max']:.3g} at Ω = {err['omega_max']:g} (max A = {err['peak']:.6g}) -> {args.out}"
    )
    if left:
        listed = ", ".join(f"{w:g} ({why})" for w, why in left.items())
        print(f"{PROG}: note: {len(left)} frequencies of REF left out: {listed}", file=sys.stderr)
    return 0
