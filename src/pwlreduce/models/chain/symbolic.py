"""The chain with sympy entries: :func:`chain_symbolic` and the system file :func:`chain_toml`.

Both are built from one generic assembly of the equations of :mod:`pwlreduce.models.chain` (entries
numbers or symbols); the numeric system uses the vectorised assembly of
:mod:`pwlreduce.models.chain.numeric` instead.
"""

from __future__ import annotations

from collections.abc import Mapping
from functools import lru_cache
from typing import Any

import numpy as np

from ...errors import ParameterError
from .numeric import _PHYSICAL, CHAIN_DEFAULTS, CHAIN_EPS, ChainParameters, chain_layout, chain_parameters

__all__ = ["chain_symbolic", "chain_toml"]


# -- assembly with entries of any kind (the numeric build uses the vectorised _assemble_fast) ------
def _assemble(p: ChainParameters, q: Mapping[str, Any], zeros):
    """ε-coefficients of the blocks of both regions, the forcing row values and the normal.

    ``q`` holds the physical parameters as numbers or sympy symbols, ``zeros(shape)`` makes an
    array of that kind.  Returns ``blocks[side][name] = [M_0, M_1, ...]``, ``forcing`` (n,) the
    coefficient of sin Ωt, and ``normal`` (n,) (numbers).
    """
    lay = chain_layout(p.n_slow, p.n_fast)
    s, f = lay.n_slow_states, lay.n_fast_states
    m, k = q["m"], q["k"]
    blocks = {}
    for side in ("plus", "minus"):
        A = [zeros((s, s))]
        B = [zeros((s, f)), zeros((s, f))]
        C = [zeros((f, s)), zeros((f, s))]
        D = [zeros((f, f)), zeros((f, f)), zeros((f, f))]
        for i in range(1, p.n_slow + 1):
            A[0][lay.displacement(i), lay.velocity(i)] += 1
        # links between neighbours: link l joins bodies l and l+1
        for link in range(1, p.n_slow):
            kl = k
            if p.nonlinearity == "spring" and p.at == link:
                kl = q["k_plus"] if side == "plus" else q["k_minus"]
            a, b = link, link + 1
            for body, sign in ((a, 1), (b, -1)):
                row = lay.velocity(body)
                A[0][row, lay.displacement(a)] += -sign * kl / m
                A[0][row, lay.displacement(b)] += sign * kl / m
                A[0][row, lay.velocity(a)] += -sign * q["c"] / m
                A[0][row, lay.velocity(b)] += sign * q["c"] / m
        if p.nonlinearity == "spring" and p.at == 0:  # frame link on body 1
            kf = q["k_plus"] if side == "plus" else q["k_minus"]
            A[0][lay.velocity(1), lay.displacement(1)] += -kf / m
        # wheels
        for j, body in enumerate(lay.wheel_body, start=1):
            cj = q["c"]
            if p.nonlinearity == "damper" and p.at == j:
                cj = q["c_plus"] if side == "plus" else q["c_minus"]
            row, y1, y2 = lay.velocity(body), lay.wheel_position(j) - s, lay.wheel_relative_velocity(j) - s
            # body: −(k/m)(X_b − ε y1_j) − (c_j/m) y2_j
            A[0][row, lay.displacement(body)] += -k / m
            B[1][row, y1] += k / m
            B[0][row, y2] += -cj / m
        for j, body in enumerate(lay.wheel_body, start=1):
            cj = q["c"]
            if p.nonlinearity == "damper" and p.at == j:
                cj = q["c_plus"] if side == "plus" else q["c_minus"]
            row_b = lay.velocity(body)
            y1, y2 = lay.wheel_position(j) - s, lay.wheel_relative_velocity(j) - s
            # ε ẏ1_j = ż_j = Ẋ_b − y2_j
            C[0][y1, lay.velocity(body)] += 1
            D[0][y1, y2] += -1
            # ε ẏ2_j = ε Ẍ_b − (1/m)[k (X_b − ε y1_j) + c_j y2_j] + (k/m)(y1_j − r)
            C[0][y2, lay.displacement(body)] += -k / m
            D[0][y2, y1] += k / m
            D[0][y2, y2] += -cj / m
            D[1][y2, y1] += k / m
            for col in range(s):
                C[1][y2, col] += A[0][row_b, col]
            for col in range(f):
                D[1][y2, col] += B[0][row_b, col]
                D[2][y2, col] += B[1][row_b, col]
        blocks[side] = {"A": A, "B": B, "C": C, "D": D}
    forcing = zeros((s + f,))
    for j in range(1, p.n_fast + 1):
        forcing[lay.wheel_relative_velocity(j)] += -k * q["R"] / m
    normal = np.zeros(s + f)
    if p.nonlinearity == "damper":
        normal[lay.wheel_relative_velocity(p.at)] = 1.0
    elif p.at == 0:
        normal[lay.displacement(1)] = 1.0
    else:
        normal[lay.displacement(p.at)] = 1.0
        normal[lay.displacement(p.at + 1)] = -1.0
    return lay, blocks, forcing, normal


# -- symbolic build and system files ---------------------------------------------------------------
def _one_element(p: ChainParameters, who: str) -> None:
    if p.n_elements != 1:
        raise ParameterError(
            f"{who}: argument 'n_elements' must be 1 (one switching surface), got {p.n_elements}; a chain with "
            "several elements is numeric only (pwlreduce.models.chain.chain returns a HingeSystem)"
        )


def _structure_key(values: Mapping[str, Any] | None):
    p = chain_parameters(values)
    return p.n_slow, p.n_fast, p.nonlinearity, p.at


def _symbolic_blocks(n_slow, n_fast, nonlinearity, at):
    import sympy

    from ... import symbolic as S

    p = chain_parameters(n_slow=n_slow, n_fast=n_fast, nonlinearity=nonlinearity, at=at)
    q = {name: S.parameter_symbol(name) for name in _PHYSICAL}

    def zeros(shape):
        return np.full(shape, sympy.Integer(0), dtype=object)

    lay, blocks, forcing, normal = _assemble(p, q, zeros)
    return p, q, lay, blocks, forcing, normal


@lru_cache(maxsize=32)
def _chain_symbolic_cached(n_slow: int, n_fast: int, nonlinearity: str, at: int):
    import sympy

    from ... import symbolic as S

    p, q, lay, blocks, forcing, normal = _symbolic_blocks(n_slow, n_fast, nonlinearity, at)
    x, y = S.state_symbols(lay.n_slow_states, lay.n_fast_states)
    xv, yv = sympy.Matrix(x), sympy.Matrix(y)

    def poly(mats, vec):
        out = sympy.zeros(mats[0].shape[0], 1)
        for d, M in enumerate(mats):
            out += S.epsilon**d * (sympy.Matrix(M) * vec)
        return out

    r = q["R"] * sympy.sin(S.Omega * S.t)
    fg = {}
    for side in ("plus", "minus"):
        b = blocks[side]
        f_ = poly(b["A"], xv) + poly(b["B"], yv)
        g_ = poly(b["C"], xv) + poly(b["D"], yv)
        g_ = g_ + sympy.Matrix(forcing[lay.n_slow_states :]) / q["R"] * r
        fg[side] = (f_.applyfunc(sympy.expand), g_.applyfunc(sympy.expand))
    switching = sum((sympy.Integer(int(v)) * st for v, st in zip(normal, x + y) if v), sympy.Integer(0))
    used = set()
    for side in ("plus", "minus"):
        for e in list(fg[side][0]) + list(fg[side][1]):
            used |= e.free_symbols
    defaults = chain_parameters().as_dict()
    params = {q[name]: float(defaults[name]) for name in _PHYSICAL if q[name] in used}
    return S.SymbolicSystem(
        slow=x,
        fast=y,
        f_plus=list(fg["plus"][0]),
        f_minus=list(fg["minus"][0]),
        g_plus=list(fg["plus"][1]),
        g_minus=list(fg["minus"][1]),
        switching=switching,
        params=params,
        name="chain",
    )


def chain_symbolic(
    n_slow=CHAIN_DEFAULTS["n_slow"], n_fast=CHAIN_DEFAULTS["n_fast"], nonlinearity="damper", at=None, n_elements=1
):
    """The chain with the given structure as a :class:`~pwlreduce.symbolic.SymbolicSystem`.

    The physical parameters (m, k, c, c_plus, c_minus, k_plus, k_minus, R) stay symbols (those
    that occur; defaults of :data:`CHAIN_DEFAULTS`).  Meant for small chains: the sympy build
    grows like n² (about a second for 20 states).

    Raises
    ------
    ParameterError
        For ``n_elements`` > 1: a SymbolicSystem has one switching surface.
    """
    p = chain_parameters(n_slow=n_slow, n_fast=n_fast, nonlinearity=nonlinearity, at=at, n_elements=n_elements)
    _one_element(p, "chain_symbolic")
    return _chain_symbolic_cached(p.n_slow, p.n_fast, p.nonlinearity, p.at)


def _toml_entry(mats, i, j) -> str | float:
    import sympy

    from ... import symbolic as S

    expr = sum((S.epsilon**d * M[i, j] for d, M in enumerate(mats)), sympy.Integer(0))
    expr = sympy.expand(expr)
    if expr == 0:
        return 0
    if expr.is_number:
        return float(expr)
    return str(expr)


def chain_toml(eps: float | None = CHAIN_EPS, **params) -> str:
    """A system file (``[blocks]`` format of :mod:`pwlreduce.files.system_file`) describing the chain.

    The structure (``n_slow``, ``n_fast``, ``nonlinearity``, ``at``) is fixed in the file; the
    physical parameters become its ``[parameters]`` (so ``--set`` still works on them) and every
    matrix entry an expression in them and ``epsilon``.  ``pwlreduce ... --system FILE`` then
    reads the chain like any other system file.  Meant for small chains (the file has n² entries).

    Returns
    -------
    str
        TOML text.
    """
    import json

    p = chain_parameters(params)
    _one_element(p, "chain_toml")
    _, q, lay, blocks, forcing, normal = _symbolic_blocks(p.n_slow, p.n_fast, p.nonlinearity, p.at)
    s, f = lay.n_slow_states, lay.n_fast_states

    def fmt(value):
        return json.dumps(value, ensure_ascii=False)

    def matrix(mats, rows, cols) -> str:
        lines = []
        for i in range(rows):
            lines.append("  [" + ", ".join(fmt(_toml_entry(mats, i, j)) for j in range(cols)) + "]")
        return "[\n" + ",\n".join(lines) + "\n]"

    used: set = set()
    for side in ("plus", "minus"):
        for mats in blocks[side].values():
            for M in mats:
                for e in M.ravel():
                    used |= getattr(e, "free_symbols", set())
    used.add(q["R"])  # the forcing amplitude -k*R/m
    values = p.as_dict()
    desc = (
        f"chain of {p.n_slow} bodies and {p.n_fast} wheels, bilinear {p.nonlinearity} at "
        f"{'wheel' if p.nonlinearity == 'damper' else 'link'} {p.at} (pwlreduce.models.chain)"
    )
    out = [
        "# Generated by pwlreduce.models.chain.chain_toml: see the docstring of pwlreduce.models.chain for the model.",
        "# States: " + "; ".join(f"{k} = {v}" for k, v in lay.describe().items()),
        f"name = {fmt('chain')}",
        f"description = {fmt(desc)}",
    ]
    if eps is not None:
        out.append(f"eps = {float(eps)!r}")
    out.append("")
    out.append("[parameters]")
    for name in _PHYSICAL:
        if q[name] in used:
            out.append(f"{name} = {float(values[name])!r}")
    out.append("")
    out.append("[blocks]")
    out.append(f"slow = {fmt(list(lay.state_names[:s]))}")
    out.append(f"fast = {fmt(list(lay.state_names[s:]))}")
    shapes = {"A": (s, s), "B": (s, f), "C": (f, s), "D": (f, f)}
    for name, (rows, cols) in shapes.items():
        same = all(
            _toml_entry(blocks["plus"][name], i, j) == _toml_entry(blocks["minus"][name], i, j)
            for i in range(rows)
            for j in range(cols)
        )
        if same:
            out.append(f"{name} = {matrix(blocks['plus'][name], rows, cols)}")
        else:
            for side in ("plus", "minus"):
                out.append(f"{name}_{side} = {matrix(blocks[side][name], rows, cols)}")
    out.append("")
    out.append("[switching]")
    out.append(f"normal = {fmt([int(v) for v in normal])}")
    for j in range(1, p.n_fast + 1):
        out.append("")
        out.append("[[forcing]]")
        out.append(f"state = {fmt(lay.state_names[lay.wheel_relative_velocity(j)])}")
        out.append('kind = "sin"')
        out.append("harmonic = 1")
        out.append('amplitude = "-k*R/m"')
    return "\n".join(out) + "\n"
