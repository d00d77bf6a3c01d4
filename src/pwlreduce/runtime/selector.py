"""The region selector of the runtime form: the region of each side pattern of the surfaces.

A :class:`RegionSelector` is a product of *factors*, each reading a few surfaces and giving a
value; the combination of the factors' values selects the region.  Two kinds of factor:

* a **table** over the 2**bits patterns of the surfaces it reads (a plain table over all
  patterns is the one-factor case, :meth:`RegionSelector.dense`);
* a **lattice factor** (:class:`LatticeFactor`), evaluated from the sides themselves: the piece
  a max–min lattice ĥ = max_g min_{G_g} h_u of affine pieces takes, read from the signs of the
  pieces' pairwise differences, and the sides of the elements' surfaces on that piece (the
  continuous ROMs of :mod:`pwlreduce.reduction.rom` whose tables would be too large).

The combination is mapped to a region through a table over every combination (``index``), or,
for a *keyed* selector, through a :class:`RegionIndex` of the combinations met so far: the
regions of such a model are built on first entry (:meth:`pwlreduce.runtime.PWAModel.sync_regions`).
"""

from __future__ import annotations

import weakref
from collections.abc import Callable, Hashable, Sequence
from dataclasses import dataclass, field

import numpy as np

from ..errors import DimensionError, ModelSizeError

__all__ = ["LatticeFactor", "RegionIndex", "RegionRows", "RegionSelector", "sides_of_patterns", "values_of_keys"]

#: at most this many switching surfaces for a selector without a lattice factor (a sign
#: pattern is one 64-bit integer there); a keyed selector takes any number
MAX_SURFACES = 62
#: a dense selector table holds at most this many sign patterns
MAX_DENSE_SURFACES = 16
#: at most this many entries in the selector's tables and region index
MAX_SELECTOR_ENTRIES = 1 << 22
#: a keyed selector's combinations are one int64 key
MAX_KEY = 1 << 62
#: a keyed selector remembers the region of at most this many single side patterns (see of_sides)
MAX_SIDES_MEMO = 1 << 16

# keyed selector → {sides.tobytes(): region}: a registered combination keeps its region for good,
# so the region of one row of sides (a lift, a run's start) is looked up once per pattern
_SIDES_MEMO: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def sides_of_patterns(pattern, m: int) -> np.ndarray:
    """The sides (bit j of the pattern set: s_j ≥ 0) of patterns, shape (..., m) of bool.

    ``pattern`` is an int (any size), or an array of them (int64, or Python ints as objects).
    """
    pat = np.asarray(pattern)
    if pat.dtype != object and m <= MAX_SURFACES:
        pat = pat.astype(np.int64)
        return ((pat[..., None] >> np.arange(m, dtype=np.int64)) & 1).astype(bool)
    flat = pat.reshape(-1)
    out = np.array([[(int(p) >> j) & 1 for j in range(m)] for p in flat.tolist()], dtype=bool).reshape(-1, m)
    return out.reshape(pat.shape + (m,))


def values_of_keys(flat, radix: Sequence[int]) -> np.ndarray:
    """The factor values of mixed-radix keys (the first factor varies fastest), shape (k, n_factors)."""
    flat = np.asarray(flat, dtype=np.int64).reshape(-1)
    out = np.zeros((len(flat), len(radix)), dtype=np.int64)
    mul = 1
    for k, r in enumerate(radix):
        out[:, k] = (flat // mul) % r
        mul *= int(r)
    return out


@dataclass(frozen=True, eq=False)
class LatticeFactor:
    """A factor whose value is the piece a max–min lattice takes, and its elements' sides there.

    The lattice is ĥ = max_g min_{u ∈ groups[g]} h_u over pieces u in ``range(n_pieces)``.  A
    surface is coded ``2 s + 1`` when the statement is s ≥ 0, ``2 s`` when it is s < 0.

    Attributes
    ----------
    n_pieces : int
    groups : tuple of tuple of int
        Ovchinnikov's groups (pieces).
    pair : ndarray of int, shape (n_pieces, n_pieces)
        ``pair[a, b]`` (a < b, both in some group): the code of h_a − h_b ≥ 0; −1 elsewhere.
    elem : ndarray of int, shape (n_elements, n_pieces)
        ``elem[q, u]``: the code of "element q is active on piece u"; −1 for pieces in no group.

    The factor's value is ``top + n_pieces · Σ_q [element q active on top] 2**q``, ``top`` the
    piece: in each group the first piece ≤ all the others, then the first of those ≥ all of them.
    """

    n_pieces: int
    groups: tuple[tuple[int, ...], ...]
    pair: np.ndarray
    elem: np.ndarray

    def __post_init__(self):
        u = int(self.n_pieces)
        pair = np.array(self.pair, dtype=np.int64).reshape(u, u)
        elem = np.array(self.elem, dtype=np.int64).reshape(-1, u)
        groups = tuple(tuple(int(a) for a in g) for g in self.groups)
        if not groups or any(not g for g in groups) or any(a < 0 or a >= u for g in groups for a in g):
            raise DimensionError(f"LatticeFactor: 'groups' must be non-empty groups of pieces in range({u})")
        live = sorted({a for g in groups for a in g})
        for i, a in enumerate(live):
            if elem.shape[0] and np.any(elem[:, a] < 0):
                raise DimensionError(f"LatticeFactor: 'elem' has no surface for piece {a}")
            for b in live[i + 1 :]:
                if pair[a, b] < 0:
                    raise DimensionError(f"LatticeFactor: 'pair' has no surface for pieces ({a}, {b})")
        pair.setflags(write=False)
        elem.setflags(write=False)
        object.__setattr__(self, "n_pieces", u)
        object.__setattr__(self, "groups", groups)
        object.__setattr__(self, "pair", pair)
        object.__setattr__(self, "elem", elem)

    @property
    def radix(self) -> int:
        return self.n_pieces << self.elem.shape[0]

    @property
    def surfaces(self) -> np.ndarray:
        """The surfaces the factor reads (sorted)."""
        codes = np.concatenate([self.pair.reshape(-1), self.elem.reshape(-1)])
        return np.unique(codes[codes >= 0] >> 1)

    def values(self, sides: np.ndarray) -> np.ndarray:
        """The factor's value for each row of sides (k, m) of bool, shape (k,)."""
        k, u = sides.shape[0], self.n_pieces
        if k <= 4:  # a few rows (a lookup per event): only the comparisons needed, as the kernel does
            return np.array([self._value(row) for row in sides], dtype=np.int64)

        def holds(codes):  # the coded statements, per row (codes: (k,) or scalar)
            s = sides[np.arange(k), np.asarray(codes) >> 1] if np.ndim(codes) else sides[:, codes >> 1]
            return np.where(np.asarray(codes) & 1, s, ~s)

        ge = np.ones((k, u, u), dtype=bool)  # ge[:, a, b]: h_a ≥ h_b
        ia, ib = np.nonzero(self.pair >= 0)
        for a, b in zip(ia.tolist(), ib.tolist()):
            if a < b:
                v = holds(int(self.pair[a, b]))
                ge[:, a, b], ge[:, b, a] = v, ~v
        rows = np.arange(k)
        mins = np.empty((k, len(self.groups)), dtype=np.int64)
        for g, members in enumerate(self.groups):
            mem = np.array(members)
            ok = np.all(ge[:, mem[:, None], mem[None, :]], axis=1)  # ok[:, a]: every b ≥ a
            mins[:, g] = np.where(np.any(ok, axis=1), mem[np.argmax(ok, axis=1)], mem[0])
        top_ok = np.all(ge[rows[:, None, None], mins[:, :, None], mins[:, None, :]], axis=2)
        top = np.where(np.any(top_ok, axis=1), mins[rows, np.argmax(top_ok, axis=1)], mins[:, 0])
        eb = np.zeros(k, dtype=np.int64)
        for q in range(self.elem.shape[0]):
            eb |= holds(self.elem[q][top]).astype(np.int64) << q
        return top + u * eb

    def _value(self, row: np.ndarray) -> int:
        """The value for one row of sides (the algorithm of ``_kernels._lattice_value``)."""
        pair, elem = self.pair, self.elem

        def holds(code: int) -> bool:
            return bool(row[code >> 1]) == bool(code & 1)

        def ge(a: int, b: int) -> bool:
            if a == b:
                return True
            return holds(int(pair[a, b])) if a < b else not holds(int(pair[b, a]))

        mins = [next((a for a in g if all(ge(b, a) for b in g)), g[0]) for g in self.groups]
        top = next((a for a in mins if all(ge(a, b) for b in mins)), mins[0])
        eb = sum(int(holds(int(elem[q, top]))) << q for q in range(elem.shape[0]))
        return top + self.n_pieces * eb

    def encode(self) -> tuple[list[int], list[int]]:
        """(entry after the kind and radix, data) of the kernel program; offsets relative to the data."""
        u, ne = self.n_pieces, self.elem.shape[0]
        groups = [x for g in self.groups for x in (len(g), *g)]
        data = [*self.pair.reshape(-1).tolist(), *self.elem.reshape(-1).tolist(), *groups]
        return [u, ne, len(self.groups), 0, u * u, u * u + ne * u], data


class RegionRows:
    """Per-region arrays of regions built on first entry, appended in the order they are met.

    Each named array has one row per region (leading axis); :meth:`extend` appends the rows of
    new regions, into buffers grown by doubling, so that appending k regions costs O(k) and the
    indices of the regions already there never change.  Reading a name gives the read-only view
    of rows 0..n-1 (the same view object until the next :meth:`extend`).

    Parameters
    ----------
    initial : dict of str to ndarray, or sequence of str
        Per name its first rows, shape (n0, ...) (n0 may be 0: the trailing shape and the dtype
        are what count; every array must have the same n0); or the names alone, each array then
        taking its trailing shape and dtype from the first rows appended.
    labels : sequence of str, optional
        The labels of those n0 regions (None: the rows carry no labels).
    """

    def __init__(self, initial: dict | Sequence[str], labels: Sequence[str] | None = None):
        arrays = {name: np.asarray(a) for name, a in initial.items()} if isinstance(initial, dict) else {}
        sizes = {a.shape[0] for a in arrays.values()} | ({len(labels)} if labels is not None else set())
        if len(sizes) > 1:
            raise DimensionError(f"RegionRows: every array and the labels need one row per region, got {sizes}")
        self.names = tuple(arrays) if arrays else tuple(initial)
        self.n = sizes.pop() if sizes else 0
        if not arrays and self.n:
            raise DimensionError("RegionRows: regions given by their labels alone need their arrays too")
        self._bufs = {name: np.array(a) for name, a in arrays.items()}  # (named only: made at the first extend)
        self._labels: list[str] | None = None if labels is None else list(labels)
        self._views: dict = {}

    def __getattr__(self, name):
        bufs = self.__dict__.get("_bufs")
        if bufs is None or name not in bufs:
            raise AttributeError(name)
        view = self._views.get(name)
        if view is None:
            view = self._views[name] = bufs[name][: self.n]
            view.setflags(write=False)
        return view

    @property
    def labels(self) -> tuple[str, ...]:
        """The regions' labels, length n (rows made with labels)."""
        got = self._views.get("labels")
        if got is None:
            if self._labels is None:
                raise AttributeError("RegionRows: these rows carry no labels")
            got = self._views["labels"] = tuple(self._labels)
        return got

    def extend(self, r1: int, compute: Callable[[int, int], dict]) -> bool:
        """Append the rows of regions n..r1-1 (False: there were none to append).

        ``compute(r0, r1)`` gives a dict with, per name, the rows of regions r0..r1-1 (leading
        axis r1 - r0) and, for rows with labels, ``labels`` (r1 - r0 strings).
        """
        r0 = self.n
        if r1 <= r0:
            return False
        rows = compute(r0, r1)
        for name in self.names:
            buf = self._bufs.get(name)
            if buf is None:
                first = np.asarray(rows[name])
                buf = np.empty((0,) + first.shape[1:], dtype=first.dtype)
            elif np.iscomplexobj(rows[name]) and not np.iscomplexobj(buf):  # (a builder's complex step)
                buf = buf.astype(np.result_type(buf, np.complex128))
            new = np.asarray(rows[name], dtype=buf.dtype).reshape((r1 - r0,) + buf.shape[1:])
            if buf.shape[0] < r1:
                grown = np.empty((max(2 * r1, 8),) + buf.shape[1:], dtype=buf.dtype)
                grown[:r0] = buf[:r0]
                buf = grown
            self._bufs[name] = buf
            buf[r0:r1] = new
        if self._labels is not None:
            labels = tuple(rows["labels"])
            if len(labels) != r1 - r0:
                raise DimensionError(f"RegionRows: {r1 - r0} labels expected, got {len(labels)}")
            self._labels += labels
        self.n = r1
        self._views = {}
        return True


class RegionIndex:
    """The regions of a keyed selector: the combinations of factor values met so far.

    Keys (one int64 per combination) are added as trajectories meet them, with the factors'
    values; ``identify`` gives the region of each new combination as a hashable identity, and
    combinations of one identity share a region.  Region indices are append-only, so events logged
    earlier keep their meaning.  One index serves every frequency of a model (regions met at one
    Ω are built up front at the next).

    Parameters
    ----------
    identify : callable
        ``identify(values (k, n_factors) int64) -> sequence of k hashables``.
    """

    def __init__(self, identify: Callable[[np.ndarray], Sequence[Hashable]]):
        self._identify = identify
        self.keys = np.zeros(0, dtype=np.int64)  # sorted
        self.regions = np.zeros(0, dtype=np.int64)  # the region of each key
        self.values = np.zeros((0, 0), dtype=np.int64)  # the factors' values of each key (in key order)
        self.ids: list = []  # the identity of each region
        self._of_id: dict = {}
        self.version = 0
        #: the Ω-independent rows of the regions met (a :class:`RegionRows`, set by the model that
        #: builds them: one index serves every Ω of a model, so its regions' rows do too)
        self.rows: RegionRows | None = None
        #: (selector, version, its kernel program): :meth:`RegionSelector.program` of these keys
        self.program_of: tuple | None = None

    @property
    def n_regions(self) -> int:
        return len(self.ids)

    def find(self, keys) -> np.ndarray:
        """The region of each key, −1 for keys not met yet."""
        keys = np.asarray(keys, dtype=np.int64)
        pos = np.minimum(np.searchsorted(self.keys, keys), max(len(self.keys) - 1, 0))
        if not len(self.keys):
            return np.full(keys.shape, -1, dtype=np.int64)
        return np.where(self.keys[pos] == keys, self.regions[pos], -1)

    def add(self, keys, values) -> np.ndarray:
        """The region of each key (its factors' values ``values``, shape (k, n_factors)), new keys
        registered (and new regions appended).

        Raises
        ------
        ModelSizeError
            If a key is already registered with other values (two combinations of a hashed
            selector with one key: practically never, see :class:`RegionSelector`).
        """
        keys = np.asarray(keys, dtype=np.int64)
        values = np.asarray(values, dtype=np.int64).reshape(len(keys), -1)
        out = self.find(keys)
        known = out >= 0
        if known.any() and self.values.size:
            pos = np.searchsorted(self.keys, keys[known])
            if np.any(self.values[pos] != values[known]):
                raise ModelSizeError(
                    "RegionSelector: two combinations of factor values share one hashed key; rebuild the model "
                    "(a rare coincidence of 62-bit hashes)"
                )
        new, first = np.unique(keys[~known], return_index=True)
        if new.size:
            new_values = values[~known][first]
            regs = []
            for ident in self._identify(new_values):
                r = self._of_id.get(ident)
                if r is None:
                    r = self._of_id[ident] = len(self.ids)
                    self.ids.append(ident)
                regs.append(r)
            allk = np.concatenate([self.keys, new])
            order = np.argsort(allk, kind="stable")
            self.keys = allk[order]
            self.regions = np.concatenate([self.regions, np.array(regs, dtype=np.int64)])[order]
            old_values = self.values if self.values.size else np.zeros((0, new_values.shape[1]), np.int64)
            self.values = np.concatenate([old_values, new_values])[order]
            self.version += 1
            out = self.find(keys)
        return out


@dataclass(frozen=True, eq=False)
class RegionSelector:
    """The region of each sign pattern, as a product of factors.

    Factor k reads the surfaces ``bits[k]`` and gives a value in ``range(radix[k])``: from
    ``tables[k]`` (indexed by the pattern of those surfaces, bit q set where ``s_bits[k][q] ≥ 0``), or,
    where ``lattices[k]`` is given, from that :class:`LatticeFactor`.  The combination is the
    key ``Σ_k v_k Π_{l<k} radix_l``; the region is ``index[key]``, or, for a keyed selector
    (``regions`` given), the region the :class:`RegionIndex` gives it.  A plain table over all
    2**m patterns is the one-factor case (:meth:`dense`).

    Attributes
    ----------
    bits : tuple of ndarray of int
        Per factor, the surface indices it reads; ``len(bits[k]) ≤ 22`` for a table.
    tables : tuple of ndarray of int
        Per factor, shape (2**len(bits[k]),); shape (0,) for a lattice factor.
    radix : tuple of int
    index : ndarray of int, shape (prod(radix),), or shape (0,) for a keyed selector
    lattices : tuple of (LatticeFactor or None)
        Per factor (empty: no lattice factor).
    regions : RegionIndex or None
        The regions met so far of a keyed selector.
    """

    bits: tuple[np.ndarray, ...]
    tables: tuple[np.ndarray, ...]
    radix: tuple[int, ...]
    index: np.ndarray
    lattices: tuple[LatticeFactor | None, ...] = ()
    regions: RegionIndex | None = None
    #: a keyed selector whose combinations exceed one int64 keys them by a 62-bit hash (set by
    #: __post_init__): Σ_k v_k c_k mod 2**64 with fixed odd multipliers c_k, its top 62 bits
    hashed: bool = field(init=False, default=False)

    def __post_init__(self):
        if not (len(self.bits) == len(self.tables) == len(self.radix)):
            raise DimensionError("RegionSelector: 'bits', 'tables' and 'radix' must have one entry per factor")
        lattices = tuple(self.lattices) or (None,) * len(self.bits)
        if len(lattices) != len(self.bits):
            raise DimensionError("RegionSelector: 'lattices' must have one entry per factor (or none)")
        if any(lf is not None for lf in lattices) and self.regions is None:
            raise DimensionError("RegionSelector: lattice factors need a keyed selector ('regions')")
        bits = tuple(np.asarray(b, dtype=np.int64).reshape(-1) for b in self.bits)
        tables = tuple(np.asarray(t, dtype=np.int64).reshape(-1) for t in self.tables)
        size = 1
        for k, (b, t, r, lf) in enumerate(zip(bits, tables, self.radix, lattices)):
            if lf is not None:
                if t.size or r != lf.radix or not np.array_equal(np.sort(b), lf.surfaces):
                    raise DimensionError(
                        f"RegionSelector: factor {k} is a lattice factor: no table, radix {lf.radix} and its surfaces"
                    )
            elif t.shape != (1 << len(b),):
                raise DimensionError(f"RegionSelector: table {k} must have 2**{len(b)} entries, got {t.shape}")
            if len(t) and (t.min() < 0 or t.max() >= r):
                raise DimensionError(f"RegionSelector: table {k} has values outside range({r})")
            size *= int(r)
        index = np.asarray(self.index, dtype=np.int64).reshape(-1)
        if self.regions is not None:
            object.__setattr__(self, "hashed", size > MAX_KEY)
            if index.size:
                raise DimensionError("RegionSelector: a keyed selector has no 'index'")
            if sum(len(t) for t in tables) > MAX_SELECTOR_ENTRIES:
                raise ModelSizeError(f"RegionSelector: tables exceed the limit of {MAX_SELECTOR_ENTRIES} entries")
        else:
            if size + sum(len(t) for t in tables) > MAX_SELECTOR_ENTRIES:
                raise ModelSizeError(
                    f"RegionSelector: {size} combinations and tables of {sum(len(t) for t in tables)} entries exceed "
                    f"the limit of {MAX_SELECTOR_ENTRIES} entries"
                )
            if index.shape != (size,):
                raise DimensionError(f"RegionSelector: 'index' must have {size} entries, got {index.shape}")
        for b, t in zip(bits, tables):
            b.setflags(write=False)
            t.setflags(write=False)
        index.setflags(write=False)
        object.__setattr__(self, "bits", bits)
        object.__setattr__(self, "tables", tables)
        object.__setattr__(self, "radix", tuple(int(r) for r in self.radix))
        object.__setattr__(self, "index", index)
        object.__setattr__(self, "lattices", lattices)

    @classmethod
    def dense(cls, table: Sequence[int] | np.ndarray) -> RegionSelector:
        """The selector of a table over all 2**m patterns."""
        table = np.asarray(table, dtype=np.int64).reshape(-1)
        m = int(len(table)).bit_length() - 1
        if len(table) != 1 << m:
            raise DimensionError(f"RegionSelector.dense: the table must have 2**m entries, got {len(table)}")
        n_regions = int(table.max()) + 1 if len(table) else 1
        return cls((np.arange(m),), (table,), (n_regions,), np.arange(n_regions))

    @classmethod
    def constant(cls, region: int = 0) -> RegionSelector:
        """Every pattern in one region."""
        return cls((), (), (), np.array([region]))

    @property
    def keyed(self) -> bool:
        """Regions built on first entry (a :class:`RegionIndex`)."""
        return self.regions is not None

    @property
    def is_dense(self) -> bool:
        """One factor reading the surfaces 0..m-1 in order, with the identity index."""
        return (
            not self.keyed
            and len(self.bits) == 1
            and np.array_equal(self.bits[0], np.arange(len(self.bits[0])))
            and np.array_equal(self.index, np.arange(len(self.index)))
        )

    @property
    def n_read(self) -> int:
        """1 + the largest surface index read (0 without factors)."""
        return 1 + max((int(b.max()) for b in self.bits if b.size), default=-1)

    def factor_values(self, sides) -> np.ndarray:
        """Each factor's value for rows of sides (k, m) of bool (s_j ≥ 0), shape (k, n_factors)."""
        sides = np.asarray(sides, dtype=bool).reshape(-1, np.shape(sides)[-1])
        out = np.zeros((sides.shape[0], len(self.bits)), dtype=np.int64)
        for k, (b, t, lf) in enumerate(zip(self.bits, self.tables, self.lattices)):
            if lf is not None:
                out[:, k] = lf.values(sides)
            else:
                sub = sides[:, b].astype(np.int64) @ (np.int64(1) << np.arange(len(b), dtype=np.int64))
                out[:, k] = t[sub]
        return out

    def keys_of_values(self, values: np.ndarray) -> np.ndarray:
        """The key of each combination of factor values (k, n_factors), shape (k,)."""
        values = np.asarray(values, dtype=np.int64).reshape(-1, len(self.radix))
        if self.hashed:
            h = (values.astype(np.uint64) * self.multipliers().astype(np.uint64)[None, :]).sum(axis=1, dtype=np.uint64)
            return (h >> np.uint64(2)).astype(np.int64)
        mul = np.cumprod(np.r_[1, self.radix[:-1]]).astype(np.int64) if self.radix else np.zeros(0, np.int64)
        return values @ mul

    def keys(self, sides) -> np.ndarray:
        """The combination (key) of each row of sides (k, m), shape (k,)."""
        return self.keys_of_values(self.factor_values(sides))

    def multipliers(self) -> np.ndarray:
        """The hashed selector's fixed odd multipliers c_k, one per factor (int64 bit patterns)."""
        rng = np.random.default_rng(0x5EED)
        c = rng.integers(0, 1 << 62, size=len(self.radix), dtype=np.int64) * 2 + 1
        return c

    def of_sides(self, sides) -> int | np.ndarray:
        """Region of sides (m,) or (k, m) of bool (s_j ≥ 0); a keyed selector registers new keys."""
        sides = np.asarray(sides, dtype=bool)
        memo, key = None, b""
        if sides.ndim == 1 and self.regions is not None:
            memo = _SIDES_MEMO.get(self)
            if memo is None:
                memo = _SIDES_MEMO[self] = {}
            key = sides.tobytes()
            got = memo.get(key)
            if got is not None:
                return got
        rows = sides.reshape(-1, sides.shape[-1]) if sides.size else sides.reshape(-1, max(1, self.n_read))
        values = self.factor_values(rows)
        flat = self.keys_of_values(values)
        out = self.regions.add(flat, values) if self.regions is not None else self.index[flat]
        if memo is not None:
            if len(memo) >= MAX_SIDES_MEMO:
                memo.clear()
            memo[key] = int(out[0])
        return int(out[0]) if sides.ndim == 1 else out.reshape(sides.shape[:-1])

    def __call__(self, pattern) -> int | np.ndarray:
        """Region of a pattern (an int, or an array of them)."""
        if not self.keyed and not any(lf is not None for lf in self.lattices):
            pat = np.asarray(pattern, dtype=np.int64)
            flat = np.zeros(pat.shape, dtype=np.int64)
            mul = 1
            for b, t, r in zip(self.bits, self.tables, self.radix):
                sub = np.zeros(pat.shape, dtype=np.int64)
                for q, j in enumerate(b):
                    sub |= ((pat >> j) & 1) << q
                flat += t[sub] * mul
                mul *= r
            out = self.index[flat]
            return int(out) if out.ndim == 0 else out
        return self.of_sides(sides_of_patterns(pattern, self.n_read))

    def relevance(self, n_regions: int, n_surfaces: int) -> np.ndarray:
        """Which surfaces can change each region, shape (n_regions, n_surfaces) of bool.

        ``out[r, j]`` is True where flipping the side of surface j in some pattern of region r
        gives another region.  A region then stays the same while only the other surfaces
        change sides, one at a time or together (each flip keeps the pattern in the region), so
        watching these surfaces is enough; every pattern counts, those no state can have too.
        A surface read by two factors is taken as relevant everywhere; so is every surface of a
        keyed selector (its regions are not all known).
        """
        if self.keyed:
            return np.ones((n_regions, n_surfaces), dtype=bool)
        radix = np.array(self.radix, dtype=np.int64)
        n_combos = int(np.prod(radix)) if radix.size else 1
        mul = np.cumprod(np.r_[1, radix[:-1]]).astype(np.int64) if radix.size else radix
        combos = np.arange(n_combos, dtype=np.int64)
        digits = [(combos // mul[k]) % radix[k] for k in range(len(radix))]
        # the combinations some pattern gives (each factor's value one its table takes)
        real = np.ones(n_combos, dtype=bool)
        for d, table in zip(digits, self.tables):
            real &= np.isin(d, table)
        out = np.zeros((n_regions, n_surfaces), dtype=bool)
        readers = np.bincount(np.concatenate(self.bits), minlength=n_surfaces) if self.bits else np.zeros(0, int)
        out[:, np.flatnonzero(readers > 1)] = True
        dense = self.is_dense
        for k, (bits, table) in enumerate(zip(self.bits, self.tables)):
            sub = np.arange(len(table))
            for q, j in enumerate(bits.tolist()):
                before, after = table[sub], table[sub ^ (1 << q)]
                moved = before != after
                if dense:  # the value is the region
                    out[before[moved], j] = True
                    continue
                # the factor's value moves a → b: which regions does that leave?
                for a, b in np.unique(np.stack([before[moved], after[moved]], axis=1), axis=0).tolist():
                    at = combos[(digits[k] == a) & real]
                    r0, r1 = self.index[at], self.index[at + (b - a) * mul[k]]
                    out[r0[r0 != r1], j] = True
        return out

    def program(self) -> np.ndarray:
        """The flat int64 encoding the kernel reads (see ``_kernels.region_of``).

        A dense selector is ``[-1, 2, table...]``; a factored one is ``[F, offset of the index,
        then per factor (n_bits, radix, offset of its table, bit positions...), the tables, the
        index]``.  A keyed selector is ``[-2, F, offset of the keys, number of keys, then per factor
        (0, radix, n_bits, offset of its table, bit positions...) for a table or (1, radix, n_pieces,
        n_elements, n_groups, offsets of its pair codes, element codes and groups) for a lattice
        factor, the tables and lattice data, the sorted keys, their regions]``; a hashed one is
        ``[-3, F, offset of the keys, number of keys, offset of the multipliers, offset of the
        values, the factors as above, their data, the multipliers, the sorted keys, their
        regions, each key's factor values]``.
        """
        if self.keyed:  # (the same keys give the same program: kept per version of the index)
            idx = self.regions
            assert idx is not None  # (a keyed selector has its index)
            got = idx.program_of
            if got is None or got[0] is not self or got[1] != idx.version:
                got = idx.program_of = (self, idx.version, self._keyed_program())
            return got[2]
        if self.is_dense:
            return np.concatenate([[-1, 2], self.tables[0]]).astype(np.int64)
        head = [len(self.bits), 0]
        body_len = sum(3 + len(b) for b in self.bits)
        off = 2 + body_len
        entries = []
        for b, t, r in zip(self.bits, self.tables, self.radix):
            entries.extend([len(b), r, off, *b.tolist()])
            off += len(t)
        head[1] = off
        return np.concatenate([np.array(head + entries, dtype=np.int64), *self.tables, self.index]).astype(np.int64)

    def _keyed_program(self) -> np.ndarray:
        entries: list[int] = []
        sizes = [4 + len(b) if lf is None else 8 for b, lf in zip(self.bits, self.lattices)]
        head_len = 6 if self.hashed else 4
        off = head_len + sum(sizes)
        data: list[int] = []
        for b, t, r, lf in zip(self.bits, self.tables, self.radix, self.lattices):
            if lf is None:
                entries.extend([0, r, len(b), off + len(data), *b.tolist()])
                data.extend(t.tolist())
            else:
                head, body = lf.encode()
                base = off + len(data)
                entries.extend([1, r, *head[:3], *(base + x for x in head[3:])])
                data.extend(body)
        idx = self.regions
        assert idx is not None
        if not self.hashed:
            head = [-2, len(self.bits), off + len(data), len(idx.keys)]
            return np.concatenate([np.array(head + entries + data, dtype=np.int64), idx.keys, idx.regions]).astype(
                np.int64
            )
        F, n_keys = len(self.bits), len(idx.keys)
        off_mult = off + len(data)
        off_keys = off_mult + F
        head = [-3, F, off_keys, n_keys, off_mult, off_keys + 2 * n_keys]
        values = idx.values.reshape(-1) if idx.values.size else np.zeros(0, np.int64)
        return np.concatenate(
            [np.array(head + entries + data, dtype=np.int64), self.multipliers(), idx.keys, idx.regions, values]
        ).astype(np.int64)
