"""``pwlreduce sensitivity``: derivatives of a periodic orbit's extrema in named parameters (pwlreduce.sensitivity)."""

from __future__ import annotations

import argparse
import re

from ._common import (
    _add_command,
    _model_choice,
    _print_json,
    _set_values,
    add_json,
    add_omega,
    add_output_name,
    add_variant,
)

HELP = "derivatives of a periodic orbit's output extrema and Floquet multiplier in named parameters"
DESCRIPTION = (
    "Shoot the periodic orbit of a model at --omega and differentiate, with respect to each\n"
    "--param (a model parameter, a system file's [parameters] entry, or eps), the maximum and\n"
    "minimum of every output over the orbit (<output>_max, <output>_min), the times where they\n"
    "occur (<output>_t_max, <output>_t_min), the period and the largest modulus of the Floquet\n"
    "multipliers (floquet_max_abs).  The orbit's derivatives are forward sensitivities through\n"
    "the exact engine (docs/sensitivity.md); floquet_max_abs's is closed form (the Frechet\n"
    "derivative of the monodromy).  The full model and every ROM are supported, the discontinuous\n"
    "ROM (a Filippov system) with the saltation of the sensitivities at its jump surfaces and the\n"
    "sliding field's variational equations.  A quantity without a derivative (an extremum at a\n"
    "kink of a ROM's lift, a grazing orbit) is reported as such, never as a number.\n\n"
    "--param omega differentiates in Ω itself (at fixed phase).  --band A:B adds, for every output\n"
    "(or each --band-output), the FRC's peak over the band and its frequency (<output>_peak,\n"
    "<output>_peak_omega): the value's derivative by the envelope theorem, the frequency's by the\n"
    "implicit function theorem (second derivatives from differences in Ω of exact first ones).\n"
    "--special KIND:W adds the location <kind>_omega of the fold, pd or grazing point of the branch\n"
    "nearest W (implicit function theorem on the minimally augmented system, closed form).\n\n"
    "  pwlreduce sensitivity bilinear-damping --omega 0.9 --param c_plus --param c_minus --json\n"
    "  pwlreduce sensitivity bilinear-damping --omega 0.9 --param c_minus --band 0.5:1.5 --band-output x1\n"
    "  pwlreduce sensitivity bilinear-stiffness --omega 1 --param k_minus --special pd:2.1255"
)

_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


def _param_name(text: str) -> str:
    name = text.strip()
    if not _NAME.match(name):
        raise argparse.ArgumentTypeError(f"expected a parameter name (such as c_plus or eps), got {text!r}")
    return name


def _band(text: str) -> tuple[float, float]:
    try:
        a, b = (float(v) for v in text.split(":"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected A:B (two frequencies, A < B), got {text!r}") from None
    if not 0 < a < b < float("inf"):
        raise argparse.ArgumentTypeError(f"expected A:B with 0 < A < B, got {text!r}")
    return a, b


def _special(text: str) -> tuple[str, float]:
    kind, _, w = text.partition(":")
    kind = kind.strip().lower()
    try:
        omega = float(w)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected KIND:W (fold, pd or grazing, and a frequency), got {text!r}"
        ) from None
    if kind not in ("fold", "pd", "grazing") or not omega > 0:
        raise argparse.ArgumentTypeError(f"expected KIND:W with KIND fold, pd or grazing and W > 0, got {text!r}")
    return kind, omega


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
        "the model: full or a ROM (auto, the default; min, max, far-field, critical, rules per fast variable, "
        "or discontinuous: crossings of its jump surfaces and sliding on them)",
        default="auto",
    )
    g.add_argument(
        "--periods", metavar="K", type=int, default=1, help="the orbit is a fixed point of the K-period map (default 1)"
    )
    g.add_argument(
        "--band",
        metavar="A:B",
        type=_band,
        help="also the FRC's peak over Ω in [A, B] and its frequency (<output>_peak, <output>_peak_omega)",
    )
    add_output_name(
        g,
        "--band-output",
        "the outputs whose peaks --band reports (repeatable; default: every output)",
        metavar="OUTPUT",
        repeat=True,
    )
    g.add_argument(
        "--special",
        metavar="KIND:W",
        action="append",
        type=_special,
        help="also the location <kind>_omega of the fold, pd or grazing point nearest W (repeatable)",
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
    if args.band is not None or args.special:
        result = _extended(result, args, model, values, path)
    if args.json:
        _print_json(result.to_json())
        return 0
    print(_table(result))
    return 0


def _extended(result, args, model, values, path):
    """``result`` with the band peaks (--band) and special points (--special) added to its values,
    derivatives (absent where not differentiable) and notes; the existing names are kept."""
    from dataclasses import replace

    from ..charts import special_point_sensitivity
    from ..errors import ParameterError
    from ..sensitivity import OMEGA_NAMES, frc_peak_sensitivity

    params = list(result.params)
    if any(p in OMEGA_NAMES for p in params):
        raise ParameterError("--param omega with --band or --special: Ω is their variable, not a parameter of theirs")
    vals, ders, bad = (
        dict(result.values),
        {p: dict(d) for p, d in result.derivatives.items()},
        dict(result.not_differentiable),
    )
    notes = list(result.notes)
    common = dict(eps=args.eps, values=values, system_file=path, order=args.order, n_periods=args.periods)
    if args.band is not None:
        outputs = args.band_output or list(result.orbit.output_names)
        for o in outputs:
            pk = frc_peak_sensitivity(model, args.band, params, o, args.variant, **common)
            vals.update(pk.values)
            bad.update(pk.not_differentiable)
            for p in params:
                ders[p].update(pk.derivatives[p])
        notes += [f"band {args.band[0]:g}…{args.band[1]:g}: {n}" for n in pk.notes]
    for kind, w in args.special or ():
        sp = special_point_sensitivity(model, (kind, w), params, args.variant, **common)
        name = f"{kind}_omega"
        vals[name] = sp.omega
        for p in params:
            ders[p][name] = sp.derivatives[p]
        notes += [f"{name}: {n}" for n in sp.notes]
    return replace(result, values=vals, derivatives=ders, not_differentiable=bad, notes=tuple(notes))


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
