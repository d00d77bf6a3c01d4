"""``pwlreduce optimize``: damper design, a band objective of the FRC minimised on a ROM (pwlreduce.sensitivity.design)."""

from __future__ import annotations

import argparse
import re

from ..errors import ParameterError
from ._common import (
    _add_command,
    _integer,
    _model_choice,
    _Outputs,
    _print_json,
    _set_values,
    add_json,
    add_plot,
    add_variant,
)

HELP = "damper design: minimise an FRC band objective over parameters on a ROM, verified on the full model"
DESCRIPTION = (
    "Minimise, over the --param NAME=LO:HI parameters within their bounds, a band objective of the\n"
    "frequency-response curve over --omega START:STOP:STEP (period-1 orbits):\n"
    "  peak:OUTPUT                the largest over the band of the output's maximum over the orbit;\n"
    "  amplitude:OUTPUT           the same for half the peak-to-peak value (max - min)/2;\n"
    "  integral:peak:OUTPUT, integral:amplitude:OUTPUT   the band mean (trapezoidal rule) instead;\n"
    "  a weighted sum of them, [W*]QUANTITY+[W*]QUANTITY (e.g. peak:y1+peak:y3: two wheels' peaks),\n"
    "with --constraint QUANTITY<=LIMIT (repeatable) over the same band.  SLSQP on the ROM (--variant,\n"
    "default auto) with exact gradients (orbit sensitivities at the refined peak frequencies; a band\n"
    "maximum in epigraph form; the whole band evaluated where the parameters moved more than\n"
    "--track-radius, the peaks tracked in between and the band evaluated again at the optimum),\n"
    "then the objective of the full model at the optimum.  Where a\n"
    "derivative does not exist the optimisation stops there and says why (docs/damper-design.md).\n\n"
    "  pwlreduce optimize bilinear-damping --param c_minus=0.05:1 --param c_plus=0.05:1 \\\n"
    "      --objective peak:x1 --omega 0.5:1.5:0.01 --json"
)

_BOUNDS = re.compile(r"^\s*([A-Za-z_][A-Za-z0-9_]*)\s*=\s*([^:]+):([^:]+)\s*$")


def _param_bounds(text: str) -> tuple[str, float, float]:
    """An argparse type: ``NAME=LO:HI`` → (name, lo, hi) (lo < hi is checked by the command)."""
    m = _BOUNDS.match(text)
    if not m:
        raise argparse.ArgumentTypeError(f"expected NAME=LO:HI (e.g. c_minus=0.05:1), got {text!r}")
    try:
        lo, hi = float(m.group(2)), float(m.group(3))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected NAME=LO:HI with numbers LO and HI, got {text!r}") from None
    return m.group(1), lo, hi


def _track_radius(text: str) -> float:
    """An argparse type: a number in [0, 1]."""
    try:
        r = float(text)
    except ValueError:
        r = float("nan")
    if not 0 <= r <= 1:
        raise argparse.ArgumentTypeError(f"must be a number in [0, 1], got {text!r}")
    return r


#: the help texts of the options
_HELPS = {
    "param": "a design parameter and its bounds (repeatable), e.g. c_minus=0.05:1",
    "objective": "peak:OUTPUT, amplitude:OUTPUT, integral:peak:OUTPUT, integral:amplitude:OUTPUT, or a weighted "
    "sum [W*]QUANTITY+[W*]QUANTITY (e.g. peak:y1+peak:y3; default peak:x1)",
    "omega": "the band grid, e.g. 0.5:1.5:0.01",
    "constraint": "a band constraint (repeatable), e.g. amplitude:x1<=0.8",
    "variant": "the optimisation model: a ROM (auto, the default; min, max, far-field, critical, discontinuous, or "
    "rules per fast variable) or full",
    "start": "the start of a parameter (repeatable; default: 0.4, 0.6, 0.4, ... of the widths of the bounds)",
    "max-iter": "SLSQP iterations (default 60)",
    "track-radius": "evaluate the whole band where the parameters, scaled to [0, 1], moved more than R from where it "
    "was last evaluated, and track the peaks in between (default 0.05; 0: the whole band at every point)",
    "json": '{"optimum": {param: value}, "objective_rom": ..., "objective_full": ..., "evaluations": N, ...}',
    "plot": "draw the objective landscape and the optimiser's path (PNG)",
    "plot-grid": "--plot: grid points per parameter of the landscape (default 9)",
}


def add(subparsers) -> None:
    """Add ``pwlreduce optimize`` to ``subparsers``."""
    p = _add_command(subparsers, "optimize", _cmd_optimize, HELP, DESCRIPTION, model_args=True)
    g = p.add_argument_group("design")
    h = _HELPS
    g.add_argument("--param", metavar="NAME=LO:HI", action="append", type=_param_bounds, required=True, help=h["param"])
    g.add_argument("--objective", metavar="OBJ", default="peak:x1", help=h["objective"])
    g.add_argument("--omega", metavar="START:STOP:STEP", required=True, help=h["omega"])
    g.add_argument("--constraint", metavar="QUANTITY<=LIMIT", action="append", default=[], help=h["constraint"])
    add_variant(g, h["variant"], default="auto")
    g.add_argument("--start", metavar="NAME=VALUE", action="append", default=[], help=h["start"])
    g.add_argument("--max-iter", metavar="N", type=_integer(1), default=60, help=h["max-iter"])
    g.add_argument("--track-radius", metavar="R", type=_track_radius, default=None, help=h["track-radius"])
    out = p.add_argument_group("output")
    add_json(out, h["json"])
    add_plot(out, h["plot"], metavar="PATH")
    out.add_argument("--plot-grid", metavar="N", type=_integer(2), default=9, help=h["plot-grid"])


def _bounds(items) -> dict[str, tuple[float, float]]:
    out: dict[str, tuple[float, float]] = {}
    for name, lo, hi in items:
        if name in out:
            raise ParameterError(f"--param {name} is given twice")
        if not lo < hi:
            raise ParameterError(f"--param {name}={lo:g}:{hi:g}: LO must be less than HI")
        out[name] = (lo, hi)
    return out


def _starts(items) -> dict[str, float]:
    out: dict[str, float] = {}
    for text in items:
        name, sep, value = text.partition("=")
        try:
            out[name.strip()] = float(value)
        except ValueError:
            raise ParameterError(f"--start expects NAME=VALUE, got {text!r}") from None
        if not sep:
            raise ParameterError(f"--start expects NAME=VALUE, got {text!r}")
    return out


def _cmd_optimize(args) -> int:
    from ..models.catalog import check_no_eps
    from ..sensitivity.design import optimize

    model, path = _model_choice(args)
    # the model's source, as optimize and landscape take it
    source = {"eps": args.eps, "values": _set_values(args), "system_file": path, "order": args.order}
    check_no_eps(source["values"])
    outputs = _Outputs(("--plot", args.plot))
    bounds = _bounds(args.param)
    x0 = _starts(args.start) or None
    result = optimize(
        model,
        bounds,
        args.objective,
        args.omega,
        args.variant,
        args.constraint,
        x0=x0,
        max_iter=args.max_iter,
        **({} if args.track_radius is None else {"track_radius": args.track_radius}),
        **source,
    )
    plot_line = _plot(args, model, source, result, outputs) if args.plot else None
    if args.json:
        _print_json(result.to_json())
        return 0
    print(_text(result))
    if plot_line:
        print(plot_line)
    return 0


def _plot(args, model, source, result, outputs) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..sensitivity.design import landscape, plot_landscape

    land = landscape(model, result, args.plot_grid, constraints=args.constraint, **source)
    ax = plot_landscape(result, land)
    ax.figure.tight_layout()
    try:
        outputs.write(args.plot, lambda p: ax.figure.savefig(p, dpi=130))
    finally:
        plt.close(ax.figure)
    return f"  plot: {args.plot} (landscape: {land['evaluations']} model evaluations, not counted above)"


def _text(result) -> str:
    lines = [
        f"optimize: {result.objective} over Ω = {result.omega[0]:g} … {result.omega[-1]:g} "
        f"({result.omega.size} grid frequencies) on the {result.variant} model",
        "  optimum: "
        + ", ".join(f"{k} = {v:.8g}" for k, v in result.optimum.items())
        + (f" (at a bound: {', '.join(result.at_bounds)})" if result.at_bounds else " (inside the bounds)"),
        f"  objective: {result.objective_rom:.10g} ({result.variant})"
        + ("" if result.objective_full is None else f", {result.objective_full:.10g} (full model)"),
    ]
    if result.peak_omega:
        lines.append("  peak frequencies: " + ", ".join(f"{w:.8g}" for w in result.peak_omega))
    for name, v in result.constraints_rom.items():
        full = "" if result.constraints_full is None else f", {result.constraints_full[name]:.8g} (full model)"
        lines.append(f"  constraint {name}: {v:.8g} ({result.variant}){full}")
    if result.kkt_residual is not None:
        lines.append(f"  KKT residual: {result.kkt_residual:.3g}")
    c = result.counts
    lines.append(
        f"  evaluations: {result.evaluations} ({c['orbit_solves']} orbit solves and {c['sensitivity_solves']} "
        f"sensitivities at {c['parameter_points']} parameter points, the whole band at {c['band_evaluations']}"
        + (f"; verification: {c['full_orbit_solves']} full-model orbit solves" if "full_orbit_solves" in c else "")
        + f"), {result.seconds:.3g} s"
    )
    lines += [f"  {m}" for m in result.messages]
    return "\n".join(lines)
