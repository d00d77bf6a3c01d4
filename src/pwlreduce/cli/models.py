"""``pwlreduce models``: the built-in models, and one model's parameters with their defaults,
meanings and units (pwlreduce.models)."""

from __future__ import annotations

from ._common import _add_command, _print_json, add_json

HELP = "the built-in models; with MODEL its parameters, defaults, meanings and units"
DESCRIPTION = (
    "List the built-in models (their names, default ε and what they are), or, with MODEL, its\n"
    "parameters: the default value of each (what --set NAME=VALUE changes), its meaning and unit,\n"
    "and the model's time unit (what --omega and --t-end are measured in).\n\n"
    "  pwlreduce models\n"
    "  pwlreduce models half-car --json"
)


def add(subparsers) -> None:
    """Add ``pwlreduce models`` to ``subparsers``."""
    p = _add_command(subparsers, "models", _cmd_models, HELP, DESCRIPTION)
    p.add_argument("model", nargs="?", metavar="MODEL", help="a built-in model (default: list them all)")
    add_json(p, "instead of a table")


def _cmd_models(args) -> int:
    from ..models.paper import MODELS, get_model
    from ..models.parameters import TIME_UNITS, parameter_docs

    if args.model is None:
        rows = {name: {"eps": spec.eps, "description": spec.description} for name, spec in MODELS.items()}
        if args.json:
            _print_json(rows)
        else:
            for name, row in rows.items():
                print(f"{name:<20} ε = {row['eps']:<6g} {row['description']}")
        return 0
    spec = get_model(args.model)
    name = next(n for n, s in MODELS.items() if s is spec)
    values = dict(spec.build().params)
    docs = parameter_docs(name)
    doc = {
        "model": name,
        "eps": spec.eps,
        "time_unit": TIME_UNITS.get(name, ""),
        "parameters": {k: {"default": v, "meaning": docs.get(k, "")} for k, v in values.items()},
    }
    if args.json:
        _print_json(doc)
        return 0
    print(f"{name}: {spec.description}")
    print(f"  default ε = {spec.eps:g}; time unit {doc['time_unit']}")
    width = max(len(k) for k in values)
    for k, v in values.items():
        print(f"  {k:<{width}} = {v:<10g} {docs.get(k, '')}")
    return 0
