"""The linear subsystems of a reduced model of a system with several elements (Tables 1–2 generalised).

:func:`subsystem_table` lists every linear subsystem of a
:class:`~pwlreduce.reduction.rom.ReducedModel`'s runtime form with

* its **conditions**: which piece of each fast variable's max–min composition is the value (a
  sufficient set: the piece is the smallest of its group S_c and that group's minimum is not below
  any other group's), and which elements are active on the chosen pieces;
* the **piece** each fast variable takes, ``h_s,y1[+-]`` (the slow manifold of region ``+-``;
  ``h_c`` for the critical pieces), in normal-form coordinates (a fast state named ``h(y2)`` is the
  switching coordinate n_repᵀz of a class of parallel elements);
* the **region**, the sign pattern of the active elements (which coefficients act).

The model is read through its attributes only (``normal_form``, ``choices``, ``kind``, ``order``,
``runtime``, ``manifolds``), so this module imports no reduction module.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .manifolds import region_manifold

__all__ = ["SubsystemTable", "subsystem_table"]


@dataclass(frozen=True)
class SubsystemTable:
    """The linear subsystems of a reduced model, like the paper's Tables 1 and 2 (one element or several).

    Attributes
    ----------
    fast_names : tuple of str
    rows : tuple of dict
        One per linear subsystem: ``conditions`` (list of str), ``fast`` (dict fast name → the
        expression it takes, e.g. ``"h_s1+"`` or ``"h_s,y1[+-]"``), ``region`` (which of the full
        system's regions, i.e. which coefficients, are active: ``"+"``/``"-"`` for one element, the
        sign pattern for several).
    """

    fast_names: tuple[str, ...]
    rows: tuple[dict, ...]

    def to_records(self) -> list[dict]:
        return [dict(r) for r in self.rows]

    def __str__(self) -> str:
        head = ["conditions"] + list(self.fast_names) + ["region"]
        body = [
            ["; ".join(r["conditions"])] + [r["fast"][f] for f in self.fast_names] + [r["region"]] for r in self.rows
        ]
        widths = [max(len(str(x)) for x in col) for col in zip(head, *body)]
        return "\n".join(
            [" | ".join(c.ljust(w) for c, w in zip(head, widths)), "-+-".join("-" * w for w in widths)]
            + [" | ".join(str(c).ljust(w) for c, w in zip(b, widths)) for b in body]
        )


def _piece_reps(nf, manifolds: dict, i: int) -> dict[str, str]:
    """{region label: label of the first region with the same piece of fast variable i}."""
    out: dict[str, str] = {}
    rows = {lb: np.r_[m.H[i], m.V[i]] for lb, m in manifolds.items()}
    scale = max(1.0, max(float(np.max(np.abs(r))) for r in rows.values()))
    for lb in (nf.label(p) for p in nf.patterns):
        out[lb] = next(
            (q for q in dict.fromkeys(out.values()) if np.max(np.abs(rows[q] - rows[lb])) <= 1e-13 * scale), lb
        )
    return out


def _number(v: float) -> str:
    return f"{v:.6g}"


def _linear_text(coef, names, offset: float) -> str:
    terms = []
    for a, nm in zip(coef, names):
        if abs(a) < 1e-14:
            continue
        mag = "" if abs(abs(a) - 1.0) < 1e-14 else f"{_number(abs(a))}*"
        terms.append(("- " if a < 0 else "+ ") + mag + nm)
    if offset:
        terms.append(("- " if offset < 0 else "+ ") + _number(abs(offset)))
    text = " ".join(terms) or "0"
    return text[2:] if text.startswith("+ ") else "-" + text[2:] if text.startswith("- ") else text


def _lattice_conditions(piece: str, groups, rep: dict[str, str], name) -> list[str]:
    """Sufficient conditions for ``max_g min_{σ∈g} h[σ]`` to equal h[piece]."""
    grps, seen = [], set()
    for g in groups:  # the groups on distinct pieces, each set once
        members = tuple(dict.fromkeys(rep[lb] for lb in g))
        if frozenset(members) not in seen:
            seen.add(frozenset(members))
            grps.append(members)
    if len({lb for g in grps for lb in g}) <= 1:
        return []
    own = next((g for g in grps if g[0] == piece), next((g for g in grps if piece in g), None))
    if own is None:  # the piece is no member of the composition (cannot happen for a runtime region)
        return [f"{name(piece)} not in the composition"]
    out = [f"{name(piece)} <= {name(o)}" for o in own if o != piece]
    for g in grps:
        if g is own or piece in g:
            continue
        other = name(g[0]) if len(g) == 1 else f"min({', '.join(name(o) for o in g)})"
        out.append(f"{name(piece)} >= {other}")
    return out


def subsystem_table(model, omega: float = 1.0) -> SubsystemTable:
    """The linear subsystems of a :class:`~pwlreduce.reduction.rom.ReducedModel` at Ω (see the
    module docstring).

    Parameters
    ----------
    model : ReducedModel
    omega : float
        Forcing frequency of the runtime form (the subsystems' structure does not depend on it for
        harmonic forcing; the pieces are compared at Ω).

    Returns
    -------
    SubsystemTable
        One row per region of the runtime form, in its order.
    """
    nfo = model.normal_form
    nf = nfo.system
    s = nf.n_slow
    rt = model.runtime(omega)
    pieces = model.manifolds(omega)  # the fast values, by region label
    if model.kind == "discontinuous":
        select = {nf.label(p): region_manifold(nf.region(p), 0, omega) for p in nf.patterns}
    else:
        select = pieces
    order = 0 if model.kind == "critical" else model.order
    value_tag = "h_c" if order == 0 else "h_s"
    sel_tag = "h_c" if (model.kind != "matched" or order == 0) else "h_s"
    fast = nf.fast_names
    reps = [_piece_reps(nf, select, i) for i in range(nf.n_fast)]
    value_reps = [_piece_reps(nf, pieces, i) for i in range(nf.n_fast)]
    live = [{reps[i][lb] for g in model.choices[i].groups for lb in g} for i in range(nf.n_fast)]
    rows = []
    for label in rt.region_labels:
        head, _, rest = label.partition("; ")
        pattern = head.removeprefix("region ").strip()
        chosen = dict(item.rsplit(":", 1) for item in rest.split(", ") if ":" in item)
        if model.kind == "discontinuous" or not chosen:
            chosen = {nm: pattern for nm in fast}
        # the selecting piece of each fast variable: a region's critical piece (discontinuous) or the value's
        sel_piece = [reps[i][chosen[nm]] for i, nm in enumerate(fast)]
        if model.kind != "discontinuous" and any(p not in live[i] for i, p in enumerate(sel_piece)):
            continue  # a combination the composition never selects (the runtime form lists them all)
        cond: list[str] = []
        for i, nm in enumerate(fast):
            cond += _lattice_conditions(
                sel_piece[i], model.choices[i].groups, reps[i], lambda lb, nm=nm: f"{sel_tag},{nm}[{lb}]"
            )
        for j, e in enumerate(nf.elements):
            active = pattern[j] == "+"
            p = nfo.pivots[j]
            if p is None:
                cond.append(f"{_linear_text(e.normal0[:s], nf.slow_names, e.offset)} {'>=' if active else '<'} 0")
                continue
            c = nfo.scales[j]
            piece = f"{sel_tag},{fast[p]}[{sel_piece[p]}]"
            bound = -e.offset / c
            rel = (">=" if active else "<") if c > 0 else ("<=" if active else ">")
            cond.append(f"{piece} {rel} {_number(bound + 0.0)}")
        rows.append(
            {
                "conditions": list(dict.fromkeys(cond)),
                "fast": {nm: f"{value_tag},{nm}[{value_reps[i][chosen[nm]]}]" for i, nm in enumerate(fast)},
                "region": pattern,
            }
        )
    return SubsystemTable(tuple(fast), tuple(rows))
