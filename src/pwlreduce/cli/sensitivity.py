"""``pwlreduce sensitivity``: derivatives of a periodic orbit's extrema in named parameters (pwlreduce.sensitivity)."""

from __future__ import annotations

import argparse
import re

from ._common import _add_command, _model_choice, _print_json, _set_values, add_json, add_omega, add_variant

HELP = "derivatives of a periodic orbit's output extrema and Floquet multiplier in named parameters"
DESCRIPTION = (
    "Shoot the periodic orbit of a model at --omega and differentiate, with respect to each\n"
    "--param (a model parameter, a system file's [parameters] entry, or eps), the maximum and\n"
    "minimum of every output over the orbit (<output>_max, <output>_min), the times where they\n"
    "occur (<output>_t_max, <output>_t_min), the period and the largest modulus of the Floquet\n"
    "multipliers (floquet_max_abs).  The orbit's derivatives are forward sensitivities through\n"
    "the exact engine (docs/sensitivity.md); floquet_max_abs's is closed form (the Frechet\n"
    "derivative of the monodromy).  The full model and the continuous ROMs are supported, not the\n"
    "discontinuous ROM (a Filippov system).  A quantity without a derivative (an extremum at a\n"
    "kink of a ROM's lift, a grazing orbit) is reported as such, never as a number.\n\n"
    "  pwlreduce sensitivity bilinear-damping --omega 0.9 --param c_plus --param c_minus --json"
)

_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


def _param_name(text: str) -> str:
    name = text.strip()
    if not _NAME.match(name):
        raise argparse.ArgumentTypeError(f"expected a parameter name (such as c_plus or eps), got {text!r}")
    return name


def add(subparsers) -> None:
    """Add ``pwlreduce sensitivity`` to ``subparsers``."""
    p = _add_command(subparsers, "sensitivity", _cmd_sensitivity, HELP, DESCRIPTION, model_args=True)
    g = p.add_argument_group("sensitivity")
    add_omega(g)
    g.add_argument(
        "--param",
        metavar="NAME",
        action="append",
        type=_param_name,
        required=True,
        help="a parameter to differentiate in (repeatable): a model parameter (see --set) or eps",
    )
    add_variant(
        g,
        "the model: full or a continuous ROM (auto, the default; min, max, far-field, critical, or rules "
        "per fast variable); not discontinuous",
        default="auto",
    )
    g.add_argument(
        "--periods", metavar="K", type=int, default=1, help="the orbit is a fixed point of the K-period map (default 1)"
    )
    out = p.add_argument_group("output")
    add_json(out, '{"omega": W, "values": {name: value}, "derivatives": {param: {name: value}}, ...}')


def _cmd_sensitivity(args) -> int:
    from ..models.catalog import check_no_eps
    from ..sensitivity import orbit_sensitivity

    model, path = _model_choice(args)
    values = _set_values(args)
    check_no_eps(values)
    result = orbit_sensitivity(
        model,
        args.omega,
        args.param,
        args.variant,
        eps=args.eps,
        values=values,
        system_file=path,
        order=args.order,
        n_periods=args.periods,
    )
    if args.json:
        _print_json(result.to_json())
        return 0
    print(_table(result))
    return 0


def _table(result) -> str:
    """The readable table: one row per quantity, its value and one column per parameter."""
    params = list(result.params)
    head = ["quantity", "value", *(f"d/d{p}" for p in params)]
    rows = []
    for name, value in result.values.items():
        cells = [name, f"{value:.10g}"]
        for p in params:
            d = result.derivatives[p].get(name)
            cells.append("n/a" if d is None else f"{d:.10g}")
        rows.append(cells)
    widths = [max(len(r[i]) for r in [head, *rows]) for i in range(len(head))]
    lines = [
        f"sensitivity: {result.variant} model, Ω = {result.omega:g}, "
        + ", ".join(f"{p} = {v:g}" for p, v in result.parameter_values.items()),
        "  ".join(h.ljust(w) for h, w in zip(head, widths)),
    ]
    lines += ["  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip() for r in rows]
    if result.not_differentiable:
        lines.append("not differentiable (n/a):")
        lines += [f"  {k}: {why}" for k, why in result.not_differentiable.items()]
    lines.append("notes:")
    lines += [f"  {n}" for n in result.notes]
    return "\n".join(lines)
