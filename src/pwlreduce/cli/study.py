"""``pwlreduce study``: FRC errors of reduced models over a parameter grid (pwlreduce.studies)."""

from __future__ import annotations

import argparse
import signal
import sys
import warnings

from .._util import check_writable
from ..errors import ParameterError
from ..models.catalog import check_no_eps
from ._common import (
    VARIANT_HELP,
    _add_command,
    _integer,
    _model_choice,
    _one_line,
    _set_values,
    _variant,
    add_out,
    add_output_name,
    add_plot,
    add_sweep_lengths,
    add_variant,
    check_plot_format,
)

HELP = "FRC errors of reduced models over a parameter grid (local process pool or Dask)"
DESCRIPTION = (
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
)


# -- study (pwlreduce.studies) ------------------------------------------------------------------
def _grid_axis(text: str):
    from ..studies import parse_grid

    try:
        return parse_grid(text)
    except ParameterError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _omega_range(text: str):
    from ..studies import parse_range

    try:
        return parse_range(text)
    except ParameterError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _study_variant(text: str) -> str:
    """An argparse type: ``--variant`` as ``frc --variant`` takes it (a variant name, ``near-field``,
    or rules per fast variable ``min,max``, region labels ``+-``), also the older ``min/max``; the
    study's name of it (rules joined by '/', as the models name themselves)."""
    try:
        v = _variant(text.replace("/", ",") if "/" in text else text)
    except argparse.ArgumentTypeError as exc:
        raise argparse.ArgumentTypeError(f"unknown variant {text!r}: {str(exc).replace('full, ', '', 1)}") from None
    if v == "full":
        raise argparse.ArgumentTypeError("'full' is always computed: list only reduced models")
    return v if isinstance(v, str) else "/".join(v)


def _seconds(text: str) -> float:
    """An argparse type: a number of seconds ≥ 0 (``inf``: never)."""
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not value >= 0:
        raise argparse.ArgumentTypeError(f"must be a number of seconds ≥ 0, got {text!r}")
    return value


def add(subparsers) -> None:
    """Add ``pwlreduce study`` to ``subparsers``."""
    p = _add_command(subparsers, "study", _cmd_study, HELP, DESCRIPTION, model_args=True)
    g = p.add_argument_group("study")
    g.add_argument(
        "--grid",
        metavar="NAME=START:STOP:COUNT",
        action="append",
        type=_grid_axis,
        required=True,
        help="a grid axis (repeatable): a parameter, eps, or a ratio A/B (sets A = value·B); "
        "COUNT is the number of points from START to STOP, both included (unlike the STEP of --omega); "
        "also NAME=V1,V2,...",
    )
    g.add_argument(
        "--omega",
        metavar="START:STOP:STEP",
        type=_omega_range,
        required=True,
        help="forcing frequencies of each sweep: STEP is the spacing "
        "(unlike the COUNT of --grid), e.g. 0.5:1.5:0.02 is 51 frequencies",
    )
    add_variant(
        g,
        "a reduced model (repeatable), as frc --variant takes it (the full model is always computed): "
        + VARIANT_HELP.replace("full, critical", "critical", 1)
        + "; near-field is chosen at each grid point from runs of its ROM at the --omega frequencies; "
        "a/b/... is the same as a,b,...",
        required=True,
        repeat=True,
        parse=_study_variant,
    )
    add_out(g, "output dataset (.nc, or .zarr); resumed if it exists")
    add_output_name(
        g,
        "--output",
        "state whose amplitude enters E(Ω) (default: the model's first state, x1 for the built-in models)",
        metavar="STATE",
    )
    add_sweep_lengths(g, defaults=False)
    g.add_argument("--direction", choices=("up", "down"), default=None, help="sweep direction (default up)")
    run = p.add_argument_group("execution")
    run.add_argument(
        "--workers",
        metavar="N",
        type=_integer(1),
        default=None,
        help="local worker processes (default: number of cores)",
    )
    run.add_argument(
        "--dask", metavar="ADDRESS", default=None, help="submit to this Dask scheduler, e.g. tcp://127.0.0.1:8786"
    )
    run.add_argument(
        "--restart", action="store_true", help="ignore and overwrite an existing --out file instead of resuming"
    )
    run.add_argument(
        "--checkpoint",
        metavar="SECONDS",
        type=_seconds,
        default=5.0,
        help="rewrite --out at most this often (default 5; 0: after every point, inf: at the end)",
    )
    run.add_argument("--no-progress", action="store_true", help="no progress bar")
    run.add_argument(
        "--blas-threads",
        metavar="N",
        type=_integer(0),
        default=1,
        help="OpenBLAS threads per worker (default 1: parallelism comes from the workers; 0: leave BLAS alone)",
    )
    add_plot(run, "save a heat map of max |E| over the first two grid axes")


def _cmd_study(args) -> int:
    from pathlib import Path

    import numpy as np

    from ..studies import StudySpec, StudyTerminated, plot_error_map, run_study
    from ..studies.store import check_output

    if args.workers is not None and args.dask is not None:
        raise ParameterError(
            "--workers and --dask cannot be combined: with --dask the scheduler's workers run the points; "
            "drop --workers (or --dask, for a local pool)"
        )
    check_output(Path(args.out))  # before anything is imported or computed
    if args.plot:
        if len(args.grid) < 2:
            raise ParameterError("--plot needs two grid axes (--grid ... --grid ...)")
        check_plot_format(args.plot)
        check_writable(args.plot, "--plot file")
    model, path = _model_choice(args)
    values = _set_values(args)
    check_no_eps(values, "--eps E or --grid eps=...")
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
    if args.dask:  # (its client logs tracebacks when the scheduler goes: the error line below says it all)
        import logging

        import distributed  # noqa: F401 - its loggers exist once it is imported

        for name in [n for n in logging.root.manager.loggerDict if n.split(".")[0] == "distributed"]:
            logging.getLogger(name).setLevel(logging.CRITICAL)
    try:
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
    except StudyTerminated:
        saved = f"the finished points are in {args.out}: run the same command to resume"
        print(f"pwlreduce: terminated (SIGTERM); {saved if Path(args.out).exists() else 'no point was finished'}",
              file=sys.stderr)  # fmt: skip
        return 128 + signal.SIGTERM
    n_ok, n_failed = int(ds.attrs["n_ok"]), int(ds.attrs["n_failed"])
    resumed = int(ds.attrs.get("n_resumed", 0))
    if resumed:
        print(f"study: resumed: {resumed} of {spec.n_points} points were already done in {args.out}")
    print(f"study: {n_ok} of {spec.n_points} grid points ok, {n_failed} failed; wrote {args.out}")
    if n_ok == 0 and n_failed:
        # the command line was valid (checked up front, exit 2) but nothing could be computed
        first = next(str(e) for e, st in zip(ds["error"].values.ravel(), ds["status"].values.ravel()) if st == "failed")
        print(f"pwlreduce: error: every grid point of the study failed ({n_failed} of {spec.n_points}; their "
              f"messages are in the 'error' variable of {args.out}), e.g.: {_one_line(first)}", file=sys.stderr)  # fmt: skip
        return 1
    from ..studies.measures import study_peak_errors

    # Eq. (60) divides by u(Ω) itself: beside it the peak-normalised error, which a mean offset
    # bringing max u near zero (a vehicle's body) does not blow up
    peak_err = study_peak_errors(ds)
    for v in spec.variants:
        vals = ds["max_abs_E"].sel(variant=v).values
        worst = float(vals[np.isfinite(vals)].max()) if np.any(np.isfinite(vals)) else float("nan")
        pe = peak_err[v]
        worst_pe = float(pe[np.isfinite(pe)].max()) if np.any(np.isfinite(pe)) else float("nan")
        print(
            f"  {v}: max |E(Ω)| over the grid = {worst:.3g}; peak-normalised max |ũ − u| / max u "
            f"(away from bifurcations) = {worst_pe:.3g}"
        )
    if n_failed:
        first = next(str(e) for e, st in zip(ds["error"].values.ravel(), ds["status"].values.ravel()) if st == "failed")
        warnings.warn(f"{n_failed} grid point(s) failed (their messages are in the 'error' variable), e.g.: {first}")
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, axes = plt.subplots(1, len(spec.variants), figsize=(5.2 * len(spec.variants), 4.2), squeeze=False)
        vals = ds["max_abs_E"].values
        good = vals[np.isfinite(vals) & (vals > 0)]
        vmin, vmax = (float(good.min()), float(good.max())) if good.size else (None, None)
        for ax, v in zip(axes[0], spec.variants):
            plot_error_map(ds, v, ax=ax, vmin=vmin, vmax=vmax)
        fig.tight_layout()
        fig.savefig(args.plot, dpi=130)
        plt.close(fig)
        print(f"  heat map: {args.plot}")
    return 0
