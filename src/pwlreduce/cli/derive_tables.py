"""``pwlreduce derive`` for systems with several elements: the manifolds of every region and the
subsystem tables of the far-field, min and max ROMs (:func:`derive_tables`), and the symbolic
helpers and the table summary that :mod:`.derive` shares.

Symbolic (sympy, :mod:`pwlreduce.symbolic.manifolds` on each region of a
:class:`~pwlreduce.symbolic.hinge.SymbolicHingeSystem`) for a system file of at most
:data:`MAX_SYMBOLIC_ELEMENTS` elements and :data:`MAX_SYMBOLIC_HINGE_STATES` states; otherwise,
or for a built-in model without a symbolic form, numeric (:func:`pwlreduce.reduction.manifolds.slow_manifold_terms`
at ``--omega``), with a note saying so.
"""

from __future__ import annotations

from ._common import _print_json, _set_values

#: the largest systems with several elements derived symbolically (sympy's work grows with both)
MAX_SYMBOLIC_ELEMENTS = 4
MAX_SYMBOLIC_HINGE_STATES = 8
#: without --tables, a subsystem table of more rows is summarised (its size and compositions)
MAX_SUMMARY_ROWS = 16


def _substitutions(sym, values: dict) -> dict:
    """{parameter symbol: exact decimal} of the ``--set`` values ``values`` of the symbolic system ``sym``.

    Parameters
    ----------
    sym : SymbolicSystem or SymbolicHingeSystem
    values : dict of str to float
        Parameter values by name.

    Returns
    -------
    dict
        ``{symbol: sympy.Rational}`` (empty for no values).

    Raises
    ------
    ParameterError
        For a name that is not a parameter of ``sym`` (the message lists the valid ones).
    """
    import sympy

    if not values:
        return {}
    sym.parameter_values(values)  # validates the names
    by_name = {s.name: s for s in sym.params}
    return {by_name[n]: sympy.Rational(repr(float(v))) for n, v in values.items()}


def _linear_rows(slow, n_harmonics: int, H, V, omega: float):
    """y = H x + V φ(t) at Ω as expressions with float coefficients (15 digits).

    Parameters
    ----------
    slow : sequence of sympy.Symbol
        The slow states x.
    n_harmonics : int
        The harmonics of the forcing (φ = 1, its harmonics at Ω).
    H, V : numpy.ndarray
        The coefficients of x and φ.
    omega : float
        Ω.

    Returns
    -------
    sympy.ImmutableMatrix
        One expression per row of ``H``.
    """
    import sympy

    from ..system.forcing import basis_labels

    phi = [sympy.Integer(1)] + [
        sympy.sympify(lbl.replace("Omega", repr(float(omega)))) for lbl in basis_labels(n_harmonics)[1:]
    ]
    return sympy.ImmutableMatrix(
        [
            sum(sympy.Float(H[i, j], 15) * x for j, x in enumerate(slow))
            + sum(sympy.Float(V[i, k], 15) * phi[k] for k in range(len(phi)))
            for i in range(H.shape[0])
        ]
    )


def _symbolic_terms(sym, system, order: int, values: dict) -> dict[str, list]:
    """{region label: [h_0, ..., h_order]} in closed form, ``values`` substituted."""
    import sympy

    from ..symbolic import slow_manifold_terms
    from ..symbolic.symbols import tidy

    subs = _substitutions(sym, values)
    out = {}
    for p in system.patterns:
        terms = slow_manifold_terms(sym.region(p), "plus", order)
        out[system.label(p)] = [
            sympy.ImmutableMatrix(h.applyfunc(lambda e: tidy(e.xreplace(subs), sym.slow))) for h in terms
        ]
    return out


def _rows(system, H, V, omega: float):
    """:func:`_linear_rows` in the slow states of the numeric ``system`` (real symbols by name)."""
    import sympy

    slow = [sympy.Symbol(n, real=True) for n in system.slow_names]
    return _linear_rows(slow, system.forcing.n_harmonics, H, V, omega)


def _numeric_terms(system, order: int, omega: float) -> dict[str, list]:
    from ..reduction.manifolds import slow_manifold_terms

    return {
        system.label(p): [_rows(system, H, V, omega) for H, V in slow_manifold_terms(system, p, order, omega)]
        for p in system.patterns
    }


def _exact(system, omega: float) -> dict:
    from ..reduction.manifolds import slow_manifold

    out = {}
    for p in system.patterns:
        h = slow_manifold(system, p, "exact", omega)
        out[system.label(p)] = _rows(system, h.H, h.V, omega)
    return out


def _tables(system, order, omega: float, models: dict | None = None) -> dict:
    """{variant: SubsystemTable, or the message why there is none}; the models built go into ``models``."""
    import warnings

    from ..errors import CompositionWarning, PwlReduceError
    from ..reduction.build import reduce

    out = {}
    for v in ("far-field", "min", "max"):
        try:
            with warnings.catch_warnings():  # (every table is printed whichever is the critical manifold)
                warnings.simplefilter("ignore", CompositionWarning)
                model = reduce(system, v, order)
            out[v] = model.subsystem_table(omega)
            if models is not None:
                models[v] = model
        except PwlReduceError as exc:  # e.g. no max–min composition (CompositionError): said in the output
            out[v] = " ".join(str(exc).split())
    return out


def table_summary(table, model, omega: float, full: bool) -> list[str]:
    """The lines that stand for a subsystem table: the table itself when ``full`` or when it has at
    most :data:`MAX_SUMMARY_ROWS` rows (and is complete: a ROM whose regions are built on first
    entry lists only those built so far), else its size and the composition of each fast variable."""
    rows = len(table.rows)
    keyed = model is not None and model.runtime(omega).selector.keyed
    if full or (rows <= MAX_SUMMARY_ROWS and not keyed):
        return str(table).splitlines()
    what = (
        f"{rows} linear subsystem(s) listed, those of the regions built so far (its regions are built as "
        "trajectories enter them)"
        if keyed
        else f"{rows} linear subsystems"
    )
    out = [f"  {what}; not printed (--tables prints them, --json lists them)"]
    choices = getattr(model, "choices", None)
    if choices:
        out.append("  composition per fast variable:")
        out += [f"    {c.fast_name} = {c.expression('h')}" for c in choices]
    return out


def _element_text(system, sym) -> list[str]:
    out = []
    for j, e in enumerate(system.elements):
        if sym is not None:
            se = sym.elements[j]
            sw = str(se.switching(sym.states))
            gain = ", ".join(f"{st}: {g}" for st, g in zip(sym.states, se.gain) if g != 0)
        else:
            terms = [(a, f"*{n}") for a, n in zip(e.normal, system.state_names) if a] + (
                [(e.offset, "")] if e.offset else []
            )
            sw = " ".join(
                (f"{a:g}{t}" if k == 0 else f"{'-' if a < 0 else '+'} {abs(a):g}{t}") for k, (a, t) in enumerate(terms)
            )
            gain = ", ".join(f"{n}: {g:g}" for n, g in zip(system.state_names, e.gain.coef[0, :, 0]) if g)
        out.append(f"  {e.name}: active where {sw} >= 0; gain {gain}")
    return out


def _check_table_work(system, n_orders: int) -> None:
    """Refuse, under the time budget, numeric manifold tables of ``n_orders`` orders of every region
    estimated beyond it (:data:`pwlreduce.reduction.cost.DERIVE_ROW_SECONDS` a region, order and fast variable)."""
    from ..reduction.cost import DERIVE_ROW_SECONDS, check_work

    n_rows = len(system.patterns) * n_orders * system.n_fast
    check_work(
        DERIVE_ROW_SECONDS * n_rows,
        f"derive's manifold tables of {system.name} ({len(system.patterns)} regions × {n_orders} orders × "
        f"{system.n_fast} fast variables: {n_rows} rows)",
        "give fewer elements, or use check/simulate/frc, which need no tables",
    )


def derive_tables(args, sym, system, n_terms: int, exact: bool) -> int:
    """``pwlreduce derive`` of a system with several elements: print (or ``--json``, ``--latex``) the
    manifolds of every region and the far-field/min/max subsystem tables.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed ``derive`` command line (``--set``, ``--omega``, ``--order``, ``--tables``,
        ``--json``, ``--latex``).
    sym : SymbolicHingeSystem or None
        The symbolic form, if there is one (else, or beyond :data:`MAX_SYMBOLIC_ELEMENTS` elements
        or :data:`MAX_SYMBOLIC_HINGE_STATES` states, the terms are numeric at ``--omega``).
    system : HingeSystem
        The numeric system.
    n_terms : int
        The highest order of the printed terms h_0 … h_n.
    exact : bool
        Also print the exact slow manifolds (numeric, at ``--omega``).

    Returns
    -------
    int
        The exit code, 0.
    """
    from ..symbolic import latex as to_latex
    from ..symbolic import to_json_strings
    from ..symbolic.hinge import SymbolicHingeSystem

    note = ""
    symbolic = isinstance(sym, SymbolicHingeSystem)
    if not symbolic:
        note = f"model {system.name} has no symbolic form with several elements"
    elif system.n_elements > MAX_SYMBOLIC_ELEMENTS or system.n_states > MAX_SYMBOLIC_HINGE_STATES:
        symbolic = False
        note = (
            f"{system.n_elements} elements and {system.n_states} states are beyond the symbolic limit "
            f"({MAX_SYMBOLIC_ELEMENTS} elements, {MAX_SYMBOLIC_HINGE_STATES} states)"
        )
    values = {k: v for k, v in _set_values(args).items() if symbolic and k in sym.parameter_names}
    _check_table_work(system, (0 if symbolic else n_terms + 1) + (1 if exact else 0))
    if symbolic:
        terms = _symbolic_terms(sym, system, n_terms, values)
    else:
        note += f": the terms are numeric, at the parameter values and Ω = {args.omega:g} (--omega)"
        terms = _numeric_terms(system, n_terms, args.omega)
    exact_terms = _exact(system, args.omega) if exact else {}
    models: dict = {}
    tables = _tables(system, args.order, args.omega, models)
    full_tables = bool(getattr(args, "tables", False))
    labels = list(terms)
    names = list(system.state_names)
    fast = list(system.fast_names)

    if args.json:
        doc: dict[str, object] = {
            "states": names,
            "elements": list(system.element_names),
            "regions": labels,
            "symbolic": bool(symbolic),
        }
        if note:
            doc["note"] = note
        for j in range(n_terms + 1):
            tag = "c" if j == 0 else str(j)
            for lb in labels:
                doc[f"h_{tag}[{lb}]"] = to_json_strings(terms[lb][j])
                if system.n_elements == 1:  # the keys of a one-element system as well
                    doc[f"h_{tag}_{'plus' if lb == '+' else 'minus'}"] = doc[f"h_{tag}[{lb}]"]
        for lb, h in exact_terms.items():
            doc[f"h_exact[{lb}]"] = to_json_strings(h)
        doc["subsystems"] = {
            v: {"error": t}
            if isinstance(t, str)
            else {"rule": v, "order": args.order, "eps": float(system.eps), "fast": list(t.fast_names),
                  "rows": [dict(r) for r in t.rows]}
            for v, t in tables.items()
        }  # fmt: skip
        _print_json(doc)
        return 0

    title = {0: "critical manifold h_c", 1: "first-order terms h_1"}
    if args.latex:
        print(
            f"% {system.name}: slow {', '.join(system.slow_names)}; fast {', '.join(fast)}; regions {', '.join(labels)}"
        )
        if note:
            print(f"% {note}")
        for j in range(n_terms + 1):
            print(f"% {title.get(j, f'order-{j} terms h_{j}')}")
            for lb in labels:
                for i, e in enumerate(terms[lb][j]):
                    print(f"h_{{{'c' if j == 0 else j},{i + 1}}}^{{[{lb}]}} = {to_latex(e)}")
        for v, t in tables.items():
            print(f"% subsystems of the {v} reduced model")
            lines = (
                [f"  not available: {t}"]
                if isinstance(t, str)
                else table_summary(t, models.get(v), args.omega, full_tables)
            )
            for line in lines:
                print(f"% {line}")
        return 0

    print(f"model: {system.name}")
    print(f"states: slow {', '.join(system.slow_names)}; fast {', '.join(fast)}")
    print("elements (region labels: character j is + where element j is active):")
    for line in _element_text(system, sym if symbolic else None):
        print(line)
    print(f"regions: {', '.join(labels)}")
    params = ", ".join(
        f"{k} = {v:g} (substituted)" if k in values else f"{k} = {v:g}" for k, v in system.params.items()
    )
    print(f"parameters: {params or '(none)'}")
    if note:
        print(f"note: {note}")
    for j in range(n_terms + 1):
        print()
        print(f"{title.get(j, f'order-{j} terms h_{j}')} per region, y = h_c[σ] + ε h_1[σ] + …:")
        for lb in labels:
            label = ("h_c" if j == 0 else f"h_{j}") + f"[{lb}]"
            for i, (name, e) in enumerate(zip(fast, terms[lb][j])):
                print(f"{f'  {label}' if i == 0 else ' ' * (len(label) + 2)}  {name}: {e}")
    if exact_terms:
        print()
        print(f"exact slow manifolds (numeric, ε = {system.eps:g}, Ω = {args.omega:g}; Riccati + Sylvester):")
        for lb, h in exact_terms.items():
            label = f"h_s[{lb}]"
            for i, (name, e) in enumerate(zip(fast, h)):
                print(f"{f'  {label}' if i == 0 else ' ' * (len(label) + 2)}  {name}: {e}")
    for v, t in tables.items():
        print()
        print(f"subsystems of the {v} reduced model (order {args.order}, ε = {system.eps:g}, normal-form coordinates):")
        if isinstance(t, str):
            print(f"  not available: {t}")
        else:
            print("\n".join(table_summary(t, models.get(v), args.omega, full_tables)))
    return 0
