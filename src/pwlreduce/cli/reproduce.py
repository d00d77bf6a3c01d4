"""``pwlreduce reproduce``: the paper's figures, their data and the claims report."""

from __future__ import annotations

from ._common import _add_command, add_out

HELP = "reproduce the paper's figures (PNG, PDF, data) and check its claims (report.md, report.html)"
DESCRIPTION = (
    "Recompute every figure of the paper that shows a computed result (Figs. 2, 5, 6, 7a, 7b,\n"
    "8, 9, 11a, 11b, 12) with the paper's parameters, and write into DIR\n"
    "  figures/figNN.png, figures/figNN.pdf   the figures\n"
    "  data/figNN*.csv, data/frc_*.csv        the numbers behind them\n"
    "  claims.json, claims.csv                every quantitative claim: the paper's statement,\n"
    "                                         the measured value, how, the criterion, the verdict\n"
    "  report.md, report.html                 the report (the HTML embeds the figures)\n\n"
    "  pwlreduce reproduce --out demo-output            # the paper's grids \n"
    "  pwlreduce reproduce --out quick --quick          # coarser grids\n"
    "  pwlreduce reproduce --out f11 --quick --only fig11   # one figure (and what it needs)"
)


#: the steps of ``--only`` in run order (pwlreduce.reproduce.runner.STEPS, listed here so that
#: the parser needs no import of the steps; tests/test_reproduce.py checks they agree)
STEP_NAMES = ("closed_forms", "structure", "fig02", "fig05_06", "fig07", "fig08_09", "fig11", "fig12", "orders",
              "several", "several_fullcar", "chart", "sensitivity")  # fmt: skip
#: the figure keys ``--only`` takes besides the step names
FIGURE_KEYS = ("fig05", "fig06", "fig07a", "fig07b", "fig08", "fig09", "fig11a", "fig11b")
#: the steps ``--skip-beyond`` leaves out
BEYOND_STEPS = ("orders", "several", "several_fullcar", "chart", "sensitivity")


def add(subparsers) -> None:
    """Add ``pwlreduce reproduce`` (every computed figure of the paper, its data and the claims report)."""
    p = _add_command(subparsers, "reproduce", _cmd_reproduce, HELP, DESCRIPTION)
    add_out(p, "output directory (created if needed)", metavar="DIR")
    p.add_argument("--quick", action="store_true", help="coarser frequency grids and shorter transients (for tests)")
    p.add_argument("--no-progress", action="store_true", help="no progress display on stderr")
    p.add_argument(
        "--only",
        metavar="NAME[,NAME...]",
        help=f"write only these steps: {', '.join(STEP_NAMES)}; or figure keys ({', '.join(FIGURE_KEYS)}); "
        "the steps they need are computed too",
    )
    p.add_argument(
        "--skip-beyond",
        action="store_true",
        help=f"leave out the steps beyond the paper: {', '.join(BEYOND_STEPS)} (the ROMs of higher order and "
        "exact manifolds; the ROMs of several elements: the half car, the clearance and the full car; a stability "
        "chart; exact sensitivities and a damper design)",
    )


def _cmd_reproduce(args) -> int:
    from ..reproduce import reproduce

    rep = reproduce(
        args.out, quick=args.quick, progress=not args.no_progress, only=args.only, skip_beyond=args.skip_beyond
    )
    counts = rep.verdict_counts()
    print(
        f"reproduce: {len(rep.figures)} figures, {len(rep.claims)} claims ({counts['agrees']} agree, "
        f"{counts['partly']} partly, {counts['disagrees']} disagree) in {rep.total_seconds:.1f} s "
        f"({rep.settings.mode} mode) -> {args.out}"
    )
    for c in rep.claims:
        if c.verdict != "agrees":
            print(f"  {c.verdict:<9} {c.source}: {c.paper}")
    print(f"  report: {rep.report_md}, {rep.report_html}")
    return 0
