"""The ``[[element]]`` tables of a system file: several piecewise-linear elements (hinge form).

A mixin of the system-file reader (:mod:`pwlreduce.files.system_file`, which documents the format):
it reads the elements and the one linear part they sit on into a
:class:`~pwlreduce.symbolic.hinge.SymbolicHingeSystem`.  It uses the reader's key-naming
messages (``fail``, ``expression``, ``check_keys``) and imports nothing of the reader, so the
reader can inherit it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import sympy

from .. import symbolic
from ..errors import PwlReduceError
from ..symbolic.hinge import SymbolicElement, SymbolicHingeSystem
from ..system.hinge import region_like

__all__ = ["ElementTables", "ELEMENT_KEYS", "MAX_FILE_ELEMENTS"]

#: the keys of one [[element]] table
ELEMENT_KEYS = ("name", "normal", "offset", "gain")
#: the keys of the linear part in the two forms, with [[element]] tables
LINEAR_BLOCK_KEYS = ("slow", "fast", "A", "B", "C", "D")
LINEAR_REGION_KEYS = ("names", "slow", "fast", "K")
#: at most this many elements (pwlreduce.system.hinge.MAX_ELEMENTS)
MAX_FILE_ELEMENTS = 12

#: largest magnitude of a number in a system file's expressions and coefficients
MAX_NUMBER = 10**100


class ElementTables:
    """Reader methods for ``[[element]]``, mixed into the system-file reader, which provides
    ``doc``, ``params``, ``fail``, ``fail_file``, ``check_keys`` and ``expression``."""

    if TYPE_CHECKING:  # provided by the reader
        doc: dict
        params: dict

        def fail(self, key: str, problem: str) -> Exception: ...
        def fail_file(self, problem: str) -> Exception: ...
        def check_keys(self, table: dict, allowed: tuple, prefix: str) -> None: ...
        def expression(self, value, key: str, allowed: dict, poly_in: tuple = ()) -> sympy.Expr: ...

    # -- the linear part ---------------------------------------------------------------------
    def check_linear_blocks(self, blocks: dict) -> None:
        """With elements, [blocks] has one A, B, C, D (the linear part), no X_plus / X_minus."""
        for key in blocks:
            if key.endswith(("_plus", "_minus")) and key.split("_")[0] in "ABCD":
                shared = key.split("_")[0]
                raise self.fail(
                    f"blocks.{key}",
                    f"is not used with [[element]] tables: the linear part has one set of blocks "
                    f"(give 'blocks.{shared}'; the elements add the rest)",
                )
        self.check_keys(blocks, LINEAR_BLOCK_KEYS, "blocks")
        for b in "ABCD":
            if b not in blocks:
                raise self.fail_file(
                    f"key 'blocks.{b}' is missing (with [[element]] tables give the blocks A, B, C, D of the linear part)"
                )

    def check_linear_regions(self, regions: dict) -> None:
        for key in ("K_plus", "K_minus"):
            if key in regions:
                raise self.fail(
                    f"regions.{key}",
                    "is not used with [[element]] tables: give the linear part as one matrix 'regions.K' "
                    "(the elements add the rest)",
                )
        self.check_keys(regions, LINEAR_REGION_KEYS, "regions")

    # -- [[element]] -------------------------------------------------------------------------
    def element_tables(self) -> list[dict]:
        tables = self.doc.get("element")
        if isinstance(tables, dict):
            raise self.fail("element", "must be an array of tables: write each element as [[element]], not [element]")
        if not isinstance(tables, list) or not tables or not all(isinstance(tb, dict) for tb in tables):
            raise self.fail("element", "must be a non-empty array of tables ([[element]])")
        if len(tables) > MAX_FILE_ELEMENTS:
            raise self.fail("element", f"has {len(tables)} tables; at most {MAX_FILE_ELEMENTS} elements are supported")
        return tables

    def coefficient(self, value, key: str, allowed: dict, poly_in: tuple = ()) -> sympy.Expr:
        """:meth:`expression` of an entry of a normal, a gain or an offset, with a number literal
        (``normal = [1e308, 0]``) held to the limit of the numbers in expression strings."""
        if isinstance(value, (int, float)) and not isinstance(value, bool) and abs(value) > MAX_NUMBER:
            raise self.fail(key, f"is too large: {value!r} is a number of magnitude above 1e100")
        return self.expression(value, key, allowed, poly_in)

    def element_vector(self, value, key: str, who: str, states: list, order: str, allowed: dict, poly_in=()):
        """A vector in the file's ordering (a list) or a table {state name: entry} (the rest 0)."""
        n = len(states)
        by_name = {s.name: i for i, s in enumerate(states)}
        if isinstance(value, dict):
            out: list[Any] = [sympy.S.Zero] * n
            for name, entry in value.items():
                if name not in by_name:
                    raise self.fail(key, f"({who}) names an unknown state '{name}'; states: {', '.join(by_name)}")
                out[by_name[name]] = self.coefficient(entry, f"{key}.{name}", allowed, poly_in)
            return out
        if not isinstance(value, list):
            raise self.fail(
                key,
                f"({who}) must be a vector of {n} entries ({order}) or a table {{state = entry}}, got {_describe(value)}",
            )
        if len(value) != n:
            raise self.fail(key, f"({who}) must be a vector of {n} entries ({order}), got {len(value)}")
        return [self.coefficient(e, f"{key}[{i}]", allowed, poly_in) for i, e in enumerate(value)]

    def read_elements(self, states: list, order: str) -> list[SymbolicElement]:
        """The elements, their vectors in the file's state ordering ``states``."""
        coef = dict(self.params)
        with_eps = {**self.params, "epsilon": symbolic.epsilon, "eps": symbolic.epsilon}
        out: list[SymbolicElement] = []
        seen: dict[str, int] = {}
        for j, table in enumerate(self.element_tables()):
            prefix = f"element[{j}]"
            self.check_keys(table, ELEMENT_KEYS, prefix)
            name = table.get("name", f"e{j + 1}")
            if not isinstance(name, str) or not name.strip() or any(c.isspace() or c == "," for c in name):
                raise self.fail(
                    f"{prefix}.name", f"must be a non-empty name without spaces or commas, got {_describe(name)}"
                )
            if region_like(name):
                raise self.fail(
                    f"{prefix}.name",
                    f"is {name!r}, which looks like a region label (one '+' or '-' per element, as in '+-'); "
                    "give a name with a letter or a digit",
                )
            if name in seen:
                raise self.fail(f"{prefix}.name", f"repeats the element name '{name}' of element[{seen[name]}]")
            seen[name] = j
            who = f"element '{name}'"
            for req in ("normal", "gain"):
                if req not in table:
                    raise self.fail_file(f"key '{prefix}.{req}' ({who}) is missing")
            normal = self.element_vector(
                table["normal"], f"{prefix}.normal", who, states, order, with_eps, (symbolic.epsilon,)
            )
            if all(e == 0 for e in normal):
                raise self.fail(f"{prefix}.normal", f"({who}) must not be zero")
            gain = self.element_vector(
                table["gain"], f"{prefix}.gain", who, states, order, with_eps, (symbolic.epsilon,)
            )
            if all(sympy.expand(e) == 0 for e in gain):
                raise self.fail(f"{prefix}.gain", f"({who}) must not be zero: the element would do nothing")
            offset = self.coefficient(table.get("offset", 0), f"{prefix}.offset", coef)
            out.append(SymbolicElement(name, tuple(normal), tuple(gain), offset))
        return out

    def hinge_system(self, name: str, states, slow, fast, rows, forcing, defaults, order: str) -> SymbolicHingeSystem:
        """The SymbolicHingeSystem: the linear ``rows`` (user ordering) with ``forcing``, the elements."""
        index = {sym: i for i, sym in enumerate(states)}
        perm = [index[s] for s in list(slow) + list(fast)]
        elements = [
            SymbolicElement(e.name, tuple(e.normal[i] for i in perm), tuple(e.gain[i] for i in perm), e.offset)
            for e in self.read_elements(list(states), order)
        ]
        full = [rows[i] + forcing[i] for i in range(len(states))]
        try:
            return SymbolicHingeSystem(
                tuple(slow),
                tuple(fast),
                tuple(full[i] for i in perm),
                tuple(elements),
                {self.params[n]: v for n, v in defaults.items()},
                name,
            )
        except PwlReduceError as exc:
            raise self.fail_file(str(exc).removeprefix("SymbolicSystem: ")) from None


def _describe(value) -> str:
    if isinstance(value, bool):
        return f"the boolean {str(value).lower()}"
    if isinstance(value, list):
        return f"a list of {len(value)} entries"
    if isinstance(value, str):
        return f"the string {value!r}"
    return f"{type(value).__name__} {value!r}"
