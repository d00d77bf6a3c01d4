"""``pwlreduce chart``: a stability chart, a codim-1 point continued in a second parameter (pwlreduce.charts)."""

from __future__ import annotations

import argparse
import os
import re

from ..errors import ParameterError
from ._common import VARIANT_HELP, _add_command, _model_choice, _Outputs, _set_values, add_out, add_plot, add_variant

HELP = "stability chart: continue a period doubling, fold or grazing point in a second parameter"
DESCRIPTION = (
    "Find the period doubling (pd), fold or grazing point nearest --point KIND@OMEGA by a\n"
    "continuation in Ω at the parameter's base value, and continue it in --param NAME=LO:HI on the\n"
    "minimally augmented system of the exact period map (docs/charts.md), towards both ends of the\n"
    "range, until the range's ends, the end of the curve or a codim-2 point (fold-flip, grazing-pd,\n"
    "grazing-fold, double-grazing).  At each codim-2 point the other curve through it is started\n"
    "and continued both ways (its curve id <variant>.<i>; --no-switch: not).  The full model's\n"
    "chart is always computed; each --variant adds a ROM's chart.\n"
    "CSV: curve,kind,<param>,omega,stable_side (one row per curve point; curve is the model\n"
    "variant, <variant>.<i> for a switched curve; stable_side: on which side of the curve in Ω\n"
    "the orbit is stable: below, above, both or none); the curves' ends and codim-2 points go to\n"
    "FILE.special.csv: curve,kind,<param>,omega,reason (a switched curve's first row is its\n"
    "start, the codim-2 point, and names the curve it was switched from).\n\n"
    "  pwlreduce chart bilinear-stiffness --point pd@2.1255 --param k_minus=1.5:3 --variant auto \\\n"
    "      --out chart.csv --plot chart.png"
)

_POINT = re.compile(r"^\s*(pd|fold|grazing)\s*@\s*([^@\s]+)\s*$", re.IGNORECASE)
_PARAM = re.compile(r"^\s*([A-Za-z_][A-Za-z0-9_]*)\s*=\s*([^:]+):([^:]+)\s*$")


def _point(text: str) -> tuple[str, float]:
    m = _POINT.match(text)
    if m:
        try:
            omega = float(m.group(2))
        except ValueError:
            omega = float("nan")
        if omega > 0:
            return m.group(1).lower(), omega
    raise argparse.ArgumentTypeError(f"expected KIND@OMEGA with KIND pd, fold or grazing and OMEGA > 0, got {text!r}")


def _param(text: str) -> tuple[str, float, float]:
    m = _PARAM.match(text)
    if m:
        try:
            lo, hi = float(m.group(2)), float(m.group(3))
        except ValueError:
            lo = hi = float("nan")
        if lo < hi:
            return m.group(1), lo, hi
    raise argparse.ArgumentTypeError(f"expected NAME=LO:HI with LO < HI (e.g. k_minus=1.5:3), got {text!r}")


def _window(text: str) -> float:
    try:
        w = float(text)
    except ValueError:
        w = float("nan")
    if w > 0 and w < float("inf"):
        return w
    raise argparse.ArgumentTypeError(f"expected a positive half-width, got {text!r}")


def add(subparsers) -> None:
    """Add ``pwlreduce chart`` to ``subparsers``."""
    p = _add_command(subparsers, "chart", _cmd_chart, HELP, DESCRIPTION, model_args=True)
    g = p.add_argument_group("chart")
    g.add_argument("--point", metavar="KIND@OMEGA", type=_point, required=True, help="e.g. pd@2.1255")
    g.add_argument("--param", metavar="NAME=LO:HI", type=_param, required=True, help="e.g. k_minus=1.5:3")
    add_variant(
        g,
        f"a ROM whose chart is added to the full model's (repeatable): {VARIANT_HELP}; not near-field",
        default=[],
        repeat=True,
    )
    g.add_argument("--periods", metavar="K", type=int, default=1, help="the branch's period in forcing periods")
    g.add_argument(
        "--omega-window",
        metavar="W",
        type=_window,
        default=None,
        help="half-width of the Ω range of the continuation that finds the start point (default 0.1); "
        "widen it for a fold whose branch must first turn at the other fold",
    )
    g.add_argument(
        "--no-switch",
        dest="switch",
        action="store_false",
        help="do not start the curves that meet at the codim-2 points found (default: start them)",
    )
    out = p.add_argument_group("output")
    add_out(out, "the chart: FILE.csv")
    add_plot(out, "draw the charts (PNG)")


def _csv(rows: list[dict], columns: list[str]) -> str:
    lines = [",".join(columns)]
    for r in rows:
        lines.append(",".join(f"{r[c]:.12g}" if isinstance(r[c], float) else str(r[c]) for c in columns))
    return "\n".join(lines) + "\n"


def _reason(sp) -> str:
    """A special point's reason, with the switched curve that starts there (if any)."""
    extra = sp.info.get("switch")
    return sp.info["reason"] + (f"; {extra}" if extra else "")


def _ends(c, name: str) -> list[dict]:
    """The special-file rows of one curve: a switched curve's start (the link), then its two ends."""
    out = []
    link = c.attrs.get("link")
    if link:
        out.append({"curve": c.curve_id, "kind": link["kind"], name: link["value"], "omega": link["omega"],
                    "reason": f"the start: switched from {link['curve']} at its {link['kind']} point"})  # fmt: skip
    for sp in c.special_points:
        out.append({"curve": c.curve_id, "kind": sp.kind, name: sp.value, "omega": sp.omega, "reason": _reason(sp)})
    return out


def _cmd_chart(args) -> int:
    from ..charts import ChartOptions, chart
    from ..models.catalog import check_no_eps

    if os.path.splitext(args.out)[1].lower() != ".csv":
        raise ParameterError(f"--out must end in .csv, got {args.out!r}")
    special = os.path.splitext(args.out)[0] + ".special.csv"
    outputs = _Outputs(("--out", args.out), ("--out's special points", special), ("--plot", args.plot),
                       inputs=[("--system", args.system)])  # fmt: skip
    model, path = _model_choice(args)
    values = _set_values(args)
    check_no_eps(values)
    name, lo, hi = args.param
    variants: list = ["full"]
    for v in args.variant:
        if v == "near-field" or (isinstance(v, tuple) and "near-field" in v):
            raise ParameterError("--variant near-field is chosen from runs at one parameter value; give its rules")
        if v not in variants:
            variants.append(v)
    charts = []
    for v in variants:
        charts.append(
            chart(
                model,
                args.point,
                name,
                (lo, hi),
                variant=v,
                eps=args.eps,
                values=values,
                system_file=path,
                order=args.order,
                n_periods=args.periods,
                switch=args.switch,
                options=None if args.omega_window is None else ChartOptions(omega_window=args.omega_window),
            )
        )
    curves = [x for c in charts for x in c.curves()]
    rows = [r for c in curves for r in c.rows()]
    outputs.write(args.out, _csv(rows, ["curve", "kind", name, "omega", "stable_side"]))
    outputs.write(
        special, _csv([e for c in curves for e in _ends(c, name)], ["curve", "kind", name, "omega", "reason"])
    )
    kind, omega0 = args.point
    print(f"chart: {kind} point near Ω = {omega0:g} continued in {name} = {lo:g} … {hi:g} -> {args.out}, {special}")
    for c in curves:
        link = c.attrs.get("link")
        via = f" (switched from {link['curve']} at its {link['kind']} point)" if link else ""
        print(f"  {c.curve_id}: {c.kind}, {len(c)} points, start Ω = {c.attrs['omega0']:.10g} at {name} = "
              f"{c.attrs['p0']:.10g}{via}")  # fmt: skip
        for sp in c.special_points:
            print(f"    {sp.kind} at {name} = {sp.value:.10g}, Ω = {sp.omega:.10g} ({_reason(sp)})")
    if args.plot:

        def draw():
            from ..plot import plot_chart

            ax = plot_chart(charts)
            kinds = list(dict.fromkeys(x.kind for c in charts for x in c.curves()))
            ax.set_title(f"{model or path}: {' and '.join(kinds)} curves")
            return ax

        outputs.save_plot(args.plot, draw)
    return 0
