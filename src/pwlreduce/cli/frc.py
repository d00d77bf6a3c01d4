"""``pwlreduce frc``: a frequency-response curve by sweep or continuation (pwlreduce.frc)."""

from __future__ import annotations

import os
import sys

from .._util import FRC_METHODS, check_memory
from ..errors import ParameterError, WorkLimitError
from ._common import (
    OMEGA_UNIT,
    PROG,
    VARIANT_HELP,
    _add_command,
    _load_system,
    _Outputs,
    _variant_lines,
    add_out,
    add_output_name,
    add_plot,
    add_sweep_lengths,
    add_variant,
    resolve_variant,
    warn_composition,
)

HELP = "frequency-response curve: brute-force sweep up/down or continuation of periodic orbits"
DESCRIPTION = (
    "Compute the frequency-response curve of the full model or a reduced model on the grid\n"
    "--omega START:STOP:STEP (STOP included when it falls on the grid) and write, for every\n"
    "state (a ROM: its slow states and the lifted fast states), the maximum and minimum over\n"
    "the steady state.  CSV header: omega,period,x1_max,x1_min,x2_max,x2_min,...; a\n"
    "continuation adds branch,stable (and writes its special points to FILE.special.csv:\n"
    "kind,omega,index,branch,element, element naming the system element whose surface a grazing\n"
    "grazes; the points where a reduced model's internal surfaces (differences of its pieces,\n"
    "where it changes the piece it takes) change their crossings are no grazings of the system\n"
    "and go to FILE.internal.csv: omega,index,branch,surface).\n\n"
    "  sweep-up / sweep-down: the paper's procedure — start from rest, at each frequency\n"
    "      integrate --periods N periods (default 60) from the state of the previous frequency\n"
    "      (forcing phase restarting at 0), record --record M more (default 4); period =\n"
    "      detected period in forcing periods (0: none within the window).\n"
    "  continuation: pseudo-arclength continuation of periodic orbits over [START, STOP] with\n"
    "      stability (Floquet multipliers), solved exactly at every grid frequency, folds,\n"
    "      period doublings (with the period-2 branch), Neimark-Sacker and grazing points.\n\n"
    "  pwlreduce frc bilinear-stiffness --variant max --omega 0.4:2.6:0.01 --method sweep-up \\\n"
    "      --out max.csv --plot max.png"
)

#: sweeps: forcing periods (frequencies × (--periods + --record)) refused without --force
#: (~20 µs a period for the paper's models on one core: 2e7 periods are several minutes)
MAX_SWEEP_PERIODS = 20_000_000
#: sweeps: from this many periods the estimate is printed on stderr before the run
NOTE_SWEEP_PERIODS = 1_000_000

_FRC_METHODS = FRC_METHODS


#: the special points' kinds (as in the files) spelled out
_KIND_NAMES = {"bp": "branch point", "pd": "period doubling", "ns": "Neimark-Sacker bifurcation"}


def add(subparsers) -> None:
    """Add ``pwlreduce frc`` (a frequency-response curve by sweep or continuation) to ``subparsers``."""
    p = _add_command(subparsers, "frc", _cmd_frc, HELP, DESCRIPTION, model_args=True)
    g = p.add_argument_group("frequency-response curve")
    add_variant(g, f"the model (default full): {VARIANT_HELP}", default="full")
    g.add_argument(
        "--omega",
        metavar="START:STOP:STEP",
        required=True,
        help=f"frequency grid, e.g. 0.4:2.6:0.01 ({OMEGA_UNIT})",
    )
    g.add_argument("--method", choices=_FRC_METHODS, default="sweep-up", help="default sweep-up")
    add_sweep_lengths(g, prefix="sweeps: ")
    out = p.add_argument_group("output")
    add_out(out, "result: FILE.csv or FILE.nc (netCDF)")
    add_plot(out, "draw the FRC (PNG) of --plot-output")
    add_output_name(
        out, "--plot-output", "the output the plot shows (a state of the system, e.g. x2; default: the first)"
    )
    p.add_argument(
        "--force",
        action="store_true",
        help=f"run sweeps beyond {MAX_SWEEP_PERIODS:.0e} forcing periods in all or the memory budget",
    )


def _sweep_budget(args, n_omega: int, n_states: int) -> None:
    """Refuse (or announce) a sweep of n_omega × (periods + record) forcing periods; check its memory."""
    periods = n_omega * (args.periods + args.record)
    # the period marks of the recorded window (and a copy), and the table of results
    check_memory(
        8 * 2 * ((args.record + 1) * n_states + n_omega * (3 * n_states + 2)),
        f"--record {args.record} at {n_omega} frequencies",
        "give a smaller --record (or --force)",
        args.force,
    )
    events = f"≈ {2 * periods:.2g} switching events at 2 crossings a period"
    if periods > MAX_SWEEP_PERIODS and not args.force:
        raise WorkLimitError(
            f"the sweep integrates {n_omega} frequencies × {args.periods + args.record} periods = {periods:.3g} forcing "
            f"periods ({events}), far beyond the budget of {MAX_SWEEP_PERIODS:.0e}: use fewer --periods or "
            "frequencies, or --force to run it anyway"
        )
    if periods >= NOTE_SWEEP_PERIODS:
        print(f"{PROG}: the sweep integrates {periods:.3g} forcing periods ({events})", file=sys.stderr)


def _cmd_frc(args) -> int:
    from ..files.frc_file import write_frc
    from ..frc import compute_frc, parse_grid
    from ..reduction.build import build_model

    suffix = os.path.splitext(args.out)[1].lower()
    if suffix not in (".csv", ".nc"):
        raise ParameterError(f"--out must end in .csv or .nc, got {args.out!r}")
    csv_extras = args.method == "continuation" and suffix == ".csv"
    special = os.path.splitext(args.out)[0] + ".special.csv" if csv_extras else None
    internal = os.path.splitext(args.out)[0] + ".internal.csv" if csv_extras else None
    outputs = _Outputs(
        ("--out", args.out),
        ("--out's special points", special),
        ("--out's internal points", internal),
        ("--plot", args.plot),
        inputs=[("--system", args.system)],
    )
    grid = parse_grid(args.omega)
    system = _load_system(args)
    model = build_model(system, resolve_variant(system, args.variant, args.order, grid), args.order)
    if args.plot_output is not None and args.plot_output not in model.output_names:
        raise ParameterError(
            f"--plot-output {args.plot_output!r} is not an output of the model; expected one of "
            + ", ".join(model.output_names)
        )
    warn_composition(model)
    if args.method != "continuation":
        _sweep_budget(args, grid.size, system.n_states)
    res = compute_frc(model, grid, args.method, periods=args.periods, record=args.record, progress=True)
    write_frc(res, args.out)  # atomic (pwlreduce._util.atomic_write)
    outputs.written(args.out)
    for extra in (special, internal):
        if extra and os.path.exists(extra):
            outputs.written(extra)
    print(
        f"frc: {args.method} of the {model.variant} model of {system.name} (ε = {system.eps:g}), "
        f"Ω = {grid.min():g} … {grid.max():g} ({grid.size} grid frequencies) -> {args.out}"
    )
    for line in _variant_lines(model):
        print(line)
    if args.method == "continuation":
        print(
            f"  {len(res)} points on {len(res.branches)} branch(es): "
            + "; ".join(f"{b.id}: period {b.n_periods}, {b.n_points} points, {b.end_reason}" for b in res.branches)
        )
        for sp in res.special_points:
            what = f" of {sp.info['element']}" if sp.kind == "grazing" and sp.info.get("element") else ""
            kind = _KIND_NAMES.get(sp.kind, sp.kind)
            print(f"  {kind}{what} at Ω = {sp.omega:.10g} (branch {sp.branch}, row {sp.index})")
        if res.internal_points:
            print(
                f"  {len(res.internal_points)} point(s) where the ROM's internal surfaces (differences of its pieces) "
                "change their crossings; no grazings of the system" + (f" (-> {internal})" if internal else "") + ":"
            )
            for ip in res.internal_points:
                print(f"    Ω = {ip.omega:.10g} (branch {ip.branch}, row {ip.index}): {', '.join(ip.info['surfaces'])}")
    else:
        counts = {int(k): int((res.period == k).sum()) for k in sorted(set(res.period.tolist()))}
        unsettled = counts.pop(0, 0)
        if counts:
            print(
                "  response periods (forcing periods: frequencies): "
                + ", ".join(f"{k}: {v}" for k, v in counts.items())
            )
        if unsettled:
            where = res.omega[res.period == 0]
            print(
                f"  no periodic response detected at {unsettled} of {len(res.omega)} frequencies (Ω = "
                f"{where.min():.6g} … {where.max():.6g}): the response did not settle within the {args.periods} "
                f"transient + {args.record} recorded periods (their amplitudes are of a transient); raise --periods"
            )
    if args.plot:

        def draw():
            from ..plot import plot_frc

            ax = plot_frc(res, args.plot_output or res.output_names[0], label=f"{model.variant} ({args.method})")
            ax.set_title(f"{system.name}, ε = {system.eps:g}")
            return ax

        outputs.save_plot(args.plot, draw)
    return 0
