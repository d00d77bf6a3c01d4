"""``pwlreduce check``: continuity, attractivity and the convergence LMI (pwlreduce.reduction.checks)."""

from __future__ import annotations

from ._common import _add_command, _load_system, _print_json, add_json

HELP = "continuity, attractivity and the convergence LMI of a model and its ROMs"
#: the description of ``pwlreduce check --help`` ({max}: LMI_AUTO_MAX of pwlreduce.reduction.checks)
DESCRIPTION = (
    "Check a model and its reduced models (critical, discontinuous, min, max): continuity of\n"
    "the vector field across the switching surfaces (measured), attractivity of the critical\n"
    "half-manifolds (eigenvalues of D± at ε = 0) and the convergence property (a common\n"
    "quadratic Lyapunov function of all linear subsystems, by an LMI; margin = certified\n"
    "common convergence rate in 1/time, > 0 ⇔ convergent).  By default (--lmi auto) the\n"
    "LMI runs on the full model and on every ROM with at most {max} distinct linear\n"
    "subsystems; a lattice ROM of several elements has many more (the half car's: 1024) and\n"
    "is listed as skipped, --lmi all runs it too.  The table's 'regions' are the regions of\n"
    "each model's runtime form, 'subsystems' their distinct linear parts (what the LMI takes);\n"
    "below it the report says what the regions of each kind of ROM are and which models the\n"
    "LMI ran on."
)


def add(subparsers) -> None:
    """Add ``pwlreduce check`` to ``subparsers``."""
    from ..reduction.checks import LMI_AUTO_MAX, LMI_POLICIES

    p = _add_command(subparsers, "check", _cmd_check, HELP, DESCRIPTION.format(max=LMI_AUTO_MAX), model_args=True)
    c = p.add_argument_group("convergence LMI")
    c.add_argument(
        "--lmi",
        choices=LMI_POLICIES,
        default="auto",
        help=f"which models the LMI runs on: auto (default) the full model and every ROM with at most {LMI_AUTO_MAX} "
        "distinct linear subsystems (larger ones, such as the half car's lattice ROMs with 1024, are listed as "
        "skipped); full: the full model only; all: every model (the half car: about 20 s)",
    )
    g = p.add_argument_group("output")
    add_json(g, 'with keys "continuous", "attracting", "convergent": {"feasible", "margin"} and details')


def _cmd_check(args) -> int:
    """Continuity, attractivity and the convergence LMI; ``--json``: one object (see pwlreduce.reduction.checks)."""
    from ..reduction.checks import check_report, format_report

    report = check_report(_load_system(args), order=getattr(args, "order", 1), lmi=getattr(args, "lmi", "auto"))
    if args.json:
        _print_json(report)
    else:
        print(format_report(report))
    return 0
