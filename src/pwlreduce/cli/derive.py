"""``pwlreduce derive``: closed-form manifolds and the reduced models' subsystem tables (sympy)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from .._util import deadline
from ..errors import PwlReduceError, WorkLimitError
from ..models.catalog import is_hinge
from ._common import (
    _add_command,
    _load_model_system,
    _load_system,
    _model_choice,
    _positive_float,
    _print_json,
    _set_values,
    add_json,
)
from .derive_tables import MAX_SUMMARY_ROWS, _linear_rows, _substitutions, derive_tables, table_summary

if TYPE_CHECKING:  # sympy is imported by the commands that use it, not at start-up
    import sympy

#: bounds on the symbolic work (sympy's cost grows about 2–4× per order: order 8 of
#: bilinear-damping takes ~20 s, order 7 of bilinear-stiffness ~60 s, the 80-state chain minutes)
MAX_SYMBOLIC_ORDER = 8
MAX_SYMBOLIC_STATES = 48
#: default --time-limit (seconds) of the symbolic derivation
TIME_LIMIT = 120.0
_NUMERIC_HINT = (
    "the numeric manifolds have no such limit: --order exact prints the exact manifold numerically, and "
    "check/simulate/frc --order N use pwlreduce.reduction.manifolds.slow_manifold(system, side, N)"
)

# -- derive ------------------------------------------------------------------------------------
_SIDE_SIGN = {"plus": "+", "minus": "-"}


HELP = "closed-form manifolds h_c±, h_1± and the reduced models' subsystem tables"
DESCRIPTION = (
    "Print the critical half-manifolds h_c± (Eq. 61) and the first-order terms h_1± (Eq. 15) of\n"
    "the slow half-manifolds y = h_c± + ε h_1± + …, in the model's own coordinates and symbolic\n"
    "in its parameters (--set substitutes numbers), and the linear subsystems of the min- and\n"
    "max-matched reduced models (Tables 1 and 2).  With several elements ([[element]] tables,\n"
    "the half car, the full car, the clearance) the manifolds of every region and the tables\n"
    "of the auto, min and max ROMs; a table of more than "
    f"{MAX_SUMMARY_ROWS} rows is summarised (its size and\n"
    "the composition of each fast variable) unless --tables is given."
)


def add(subparsers) -> None:
    """Add ``pwlreduce derive`` to ``subparsers``."""
    p = _add_command(subparsers, "derive", _cmd_derive, HELP, DESCRIPTION, model_args=True)
    p.add_argument(
        "--time-limit",
        metavar="S",
        type=float,
        default=TIME_LIMIT,
        help=f"stop the symbolic derivation after S seconds (default {TIME_LIMIT:g}; 0: no limit)",
    )
    p.add_argument(
        "--omega",
        type=_positive_float,
        default=1.0,
        metavar="W",
        help="forcing frequency of the numeric exact manifold printed with --order exact (default 1)",
    )
    group = p.add_argument_group("output")
    group.add_argument(
        "--tables",
        action="store_true",
        help=f"print every subsystem table in full; by default a table of more than {MAX_SUMMARY_ROWS} rows (a "
        "system with several elements: the half car's ROMs have 1024) is summarised by its size and the "
        "composition of each fast variable (--json always lists every row)",
    )
    out = group.add_mutually_exclusive_group()
    out.add_argument("--latex", action="store_true", help="print the formulas as LaTeX")
    add_json(
        out,
        "{states, h_c_plus, h_c_minus, h_1_plus, h_1_minus[, h_2_plus, ...], "
        "subsystems: {min, max}}; with several elements ([[element]] tables) {states, elements, regions, "
        "symbolic, h_c[LABEL], h_1[LABEL], ..., subsystems: {auto, min, max}} per region label such as +-",
    )


def _substitute(expr, subs, slow):
    from ..symbolic.symbols import tidy

    new = expr.xreplace(subs)
    return expr if new == expr else tidy(new, slow)


def _derive_terms(sym, order: int, values: dict[str, float]) -> dict[str, list]:
    """{'plus': [h_0, h_1, ...], 'minus': [...]} with ``values`` substituted (exact decimals)."""
    import sympy

    from ..symbolic import slow_manifold_terms

    subs = _substitutions(sym, values)  # validates the names (ParameterError lists the valid ones)
    out = {}
    for side in ("plus", "minus"):
        terms = slow_manifold_terms(sym, side, order)
        if subs:  # (without: as slow_manifold_terms gives them, the form Python prints too)
            terms = [sympy.ImmutableMatrix(h.applyfunc(lambda e: _substitute(e, subs, sym.slow))) for h in terms]
        out[side] = terms
    return out


def _exact_terms(sym, system, omega: float) -> dict[str, sympy.ImmutableMatrix]:
    """The exact linear slow half-manifolds y = H x + V φ(t) at Ω, as expressions with float coefficients."""
    from ..reduction.manifolds import slow_manifold

    out = {}
    for side in ("plus", "minus"):
        h = slow_manifold(system, side, "exact", omega)
        out[side] = _linear_rows(sym.slow, system.forcing.n_harmonics, h.H, h.V, omega)
    return out


def _tables(system, order) -> dict:
    """{"min": SubsystemTable, "max": SubsystemTable} of the min- and max-matched reduced models."""
    import warnings

    from ..errors import CompositionWarning
    from ..reduction.build import reduce

    with warnings.catch_warnings():  # (both tables are printed whichever is the critical manifold)
        warnings.simplefilter("ignore", CompositionWarning)
        return {variant: reduce(system, variant, order).subsystem_table() for variant in ("min", "max")}


def _check_symbolic_size(n_states: int) -> None:
    if n_states > MAX_SYMBOLIC_STATES:
        raise WorkLimitError(
            f"derive: a symbolic derivation for {n_states} states is beyond the limit of "
            f"{MAX_SYMBOLIC_STATES} states; {_NUMERIC_HINT}"
        )


def _shipped_symbolic(system, args):
    """The SymbolicHingeSystem of the example file ``<model name>.toml`` when one is shipped and
    builds exactly the built-in model at these values (the clearance); else None (numeric terms)."""
    import numpy as np

    from ..examples import example_names, example_path
    from ..files.system_file import read_system_file

    name = f"{system.name}.toml"
    if name not in example_names():
        return None
    sf = read_system_file(example_path(name))
    values = dict(_set_values(args))
    if set(values) - set(sf.system.parameter_names):
        return None
    try:
        built = sf.build(system.eps, values)
    except PwlReduceError:
        return None

    def close(a, b) -> bool:
        return a.shape == b.shape and bool(np.allclose(a, b, rtol=1e-14, atol=0))

    same = (
        close(built.K.coef, system.K.coef)
        and len(built.elements) == len(system.elements)
        and all(
            close(a.normal, b.normal) and a.offset == b.offset and close(a.gain.coef, b.gain.coef)
            for a, b in zip(built.elements, system.elements)
        )
        and close(built.forcing.matrix(system.eps, 1.3), system.forcing.matrix(system.eps, 1.3))
    )
    return sf.system if same else None


def _cmd_derive(args) -> int:
    from ..symbolic import SymbolicSystem, to_json_strings
    from ..symbolic import latex as to_latex

    exact = args.order == "exact"
    # the exact manifold has no closed form: it is printed numerically beside the first-order terms
    n_terms = 1 if exact else max(int(args.order), 1)
    if n_terms > MAX_SYMBOLIC_ORDER:
        raise WorkLimitError(
            f"derive: symbolic terms up to order {n_terms} are beyond the limit of order "
            f"{MAX_SYMBOLIC_ORDER} (sympy's work grows several-fold per order); {_NUMERIC_HINT}"
        )
    several = None
    if _model_choice(args)[0] is not None:  # a built-in model: its size from the numeric form, before sympy
        numeric = _load_system(args, require_eps=False)
        _check_symbolic_size(numeric.n_states)
        if is_hinge(numeric):  # a built-in model always has its ε
            several = numeric
    limit = f"derive: the symbolic derivation took longer than --time-limit {args.time_limit:g} s"
    with deadline(args.time_limit, f"{limit} (give a larger --time-limit, or 0 for none); {_NUMERIC_HINT}"):
        if several is not None:  # several elements: symbolic through the model's example file, if any
            return derive_tables(args, _shipped_symbolic(several, args), several, n_terms, exact)
        sym, system = _load_model_system(args, require_eps=exact, symbolic=True)
        if is_hinge(system):
            return derive_tables(args, sym, system, n_terms, exact)
        assert isinstance(sym, SymbolicSystem)  # one switching hyperplane
        assert sym is not None  # symbolic=True always builds it
        _check_symbolic_size(system.n_states)
        # structure parameters of a generated model (chain: n_slow, …) are not symbols of its formulas
        values = {k: v for k, v in _set_values(args).items() if k in sym.parameter_names}
        terms = _derive_terms(sym, n_terms, values)
    exact_terms = _exact_terms(sym, system, args.omega) if exact else {}

    if args.json:
        doc: dict[str, object] = {"states": [s.name for s in sym.states]}
        for j in range(n_terms + 1):
            label = "c" if j == 0 else str(j)
            for side in ("plus", "minus"):
                doc[f"h_{label}_{side}"] = to_json_strings(terms[side][j])
        for side, h in exact_terms.items():
            doc[f"h_exact_{side}"] = to_json_strings(h)
        # the tables the text output prints: one row per linear subsystem (conditions, fast → manifold, region)
        doc["subsystems"] = {
            v: {
                "rule": v,
                "order": args.order,
                "eps": float(system.eps),
                "fast": list(t.fast_names),
                "rows": [dict(r) for r in t.rows],
            }
            for v, t in _tables(system, args.order).items()
        }
        _print_json(doc)
        return 0

    tables = _tables(system, args.order)
    fast_names = [s.name for s in sym.fast]
    title = {0: "critical manifold h_c (Eq. 61)", 1: "first-order terms h_1 (Eq. 15)"}

    if args.latex:
        print(
            f"% {sym.name}: slow {', '.join(s.name for s in sym.slow)}; fast {', '.join(fast_names)}; "
            f"region + where {sym.switching} >= 0"
        )
        if values:
            print("% with " + ", ".join(f"{n} = {v:g}" for n, v in values.items()))
        print(
            "% y_i = h_{c,i} + epsilon h_{1,i} + ..., i = "
            + ", ".join(f"{i + 1}: {n}" for i, n in enumerate(fast_names))
        )
        for j in range(n_terms + 1):
            print(f"% {title.get(j, f'order-{j} terms h_{j}')}")
            for side in ("plus", "minus"):
                for i, e in enumerate(terms[side][j]):
                    sub = "c" if j == 0 else str(j)
                    print(f"h_{{{sub},{i + 1}}}^{{{_SIDE_SIGN[side]}}} = {to_latex(e)}")
        for variant, table in tables.items():
            print(f"% subsystems of the {variant}-matched reduced model")
            for line in table_summary(table, None, args.omega, args.tables):
                print(f"% {line}")
        return 0

    params = ", ".join(
        f"{s.name} = {values[s.name]:g} (substituted)" if s.name in values else f"{s.name} = {v:g}"
        for s, v in sym.params.items()
    )
    print(f"model: {sym.name}")
    print(f"states: slow {', '.join(s.name for s in sym.slow)}; fast {', '.join(fast_names)}")
    print(f"switching: region + where {sym.switching} >= 0")
    print(f"parameters: {params or '(none)'}")
    for j in range(n_terms + 1):
        print()
        heading = title.get(j, f"order-{j} terms h_{j}")
        print(f"{heading}, y = h_c± + ε h_1± + …:" if j == 1 else f"{heading}:")
        for side in ("plus", "minus"):
            label = ("h_c" if j == 0 else f"h_{j}") + _SIDE_SIGN[side]
            for i, (name, e) in enumerate(zip(fast_names, terms[side][j])):
                lead = f"  {label}" if i == 0 else " " * (len(label) + 2)
                print(f"{lead}  {name}: {e}")
    if exact_terms:
        print()
        print(f"exact slow half-manifolds (numeric, ε = {system.eps:g}, Ω = {args.omega:g}; Riccati + Sylvester):")
        for side, h in exact_terms.items():
            label = "h_s" + _SIDE_SIGN[side]
            for i, (name, e) in enumerate(zip(fast_names, h)):
                lead = f"  {label}" if i == 0 else " " * (len(label) + 2)
                print(f"{lead}  {name}: {e}")
    for variant, table in tables.items():
        rule = "min" if variant == "min" else "max"
        eq = "Eq. 32" if variant == "min" else "Eq. 33"
        print()
        print(f"subsystems of the {rule}-matched reduced model ({eq}, order {args.order}, ε = {system.eps:g}):")
        print("\n".join(table_summary(table, None, args.omega, args.tables)))
    return 0
