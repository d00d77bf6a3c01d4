"""The result of a continuation: :class:`ContinuationResult` (by column; to an ``xarray.Dataset``, to a
file, to the seed of the next run), with its special points (:class:`SpecialPoint`) and branches
(:class:`BranchInfo`)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..files.frc_file import annotate, result_column, write_frc

__all__ = ["SpecialPoint", "BranchInfo", "ContinuationResult", "SPECIAL_KINDS"]

#: kinds of special points
SPECIAL_KINDS = ("fold", "pd", "bp", "ns", "grazing", "endpoint")


@dataclass(frozen=True, eq=False)
class SpecialPoint:
    """A special point of a branch.

    Attributes
    ----------
    kind : str
        One of :data:`SPECIAL_KINDS`.
    omega : float
    index : int
        Row of the result that holds this point (it is inserted as a row).
    branch : int
    n_periods : int
        k of the branch.
    z0 : ndarray, shape (n,)
    multipliers : ndarray of complex, shape (n,)
    info : dict
        Kind-specific details.  A grazing (and an internal point): ``element`` (the system element
        whose surface is grazed, several joined by '; '; None for an internal point), ``surfaces``
        and ``surface_indices`` (the surfaces whose number of crossings changes there),
        ``elements`` (each one's element, ``PWAModel.surface_elements``) and ``crossings`` (per
        surface, down and up, over the orbit).  A period doubling: ``child`` (the period-2k branch
        started there), ``child_ends_here``.
    """

    kind: str
    omega: float
    index: int
    branch: int
    n_periods: int
    z0: np.ndarray
    multipliers: np.ndarray
    info: dict = field(default_factory=dict)

    def __repr__(self) -> str:
        return f"SpecialPoint({self.kind!r}, omega={self.omega:.10g}, branch={self.branch}, index={self.index})"


@dataclass(frozen=True)
class BranchInfo:
    """One continued branch: id, k, its parent branch and why it ended."""

    id: int
    n_periods: int
    parent: int | None
    end_reason: str
    n_points: int


@dataclass(frozen=True, eq=False)
class ContinuationResult:
    """Branches of periodic orbits, by column (all branches, one row per point along them).

    Attributes
    ----------
    omega : ndarray, shape (P,)
    z0 : ndarray, shape (P, n)
        Orbit states at t = 0.
    maxima, minima : ndarray, shape (P, n_out)
        Extrema of the lifted outputs over the orbit.
    period : ndarray of int, shape (P,)
        Least period of the orbit in forcing periods.
    stable : ndarray of bool, shape (P,)
    multipliers : ndarray of complex, shape (P, n)
    branch : ndarray of int, shape (P,)
    on_grid : ndarray of bool, shape (P,)
        True for points solved at a grid frequency (the rows a sweep can be compared with).
    arclength : ndarray, shape (P,)
        Along each branch.
    special_points : list of SpecialPoint
        Folds, period doublings, branch points, Neimark–Sacker points, grazings of the system's
        elements' surfaces (:data:`SPECIAL_KINDS`).
    branches : list of BranchInfo
    internal_points : list of SpecialPoint
        Kind ``"internal"``: where the number of crossings of a reduced model's *internal* surface
        changes (a difference of two pieces h_a − h_b, h⁺ − h⁻ of a matching: where the ROM
        changes the piece it takes, PWAModel.surface_elements None).  They are not grazings of the
        system and are listed apart; each is a row of the result like a special point.
    output_names, state_names : tuple of str
    attrs : dict
    """

    omega: np.ndarray
    z0: np.ndarray
    maxima: np.ndarray
    minima: np.ndarray
    period: np.ndarray
    stable: np.ndarray
    multipliers: np.ndarray
    branch: np.ndarray
    on_grid: np.ndarray
    arclength: np.ndarray
    special_points: list
    branches: list
    output_names: tuple[str, ...]
    state_names: tuple[str, ...]
    attrs: dict = field(default_factory=dict)
    internal_points: list = field(default_factory=list)

    method = "continuation"

    def __len__(self) -> int:
        return int(self.omega.size)

    def special(self, kind: str | None = None, branch: int | None = None) -> list[SpecialPoint]:
        """The special points of one kind and/or branch."""
        return [
            s
            for s in self.special_points
            if (kind is None or s.kind == kind) and (branch is None or s.branch == branch)
        ]

    def rows(self, branch: int | None = None, on_grid: bool | None = None) -> np.ndarray:
        """Row indices of one branch and/or of the grid points."""
        ok = np.ones(len(self), bool)
        if branch is not None:
            ok &= self.branch == branch
        if on_grid is not None:
            ok &= self.on_grid == on_grid
        return np.nonzero(ok)[0]

    def column(self, name: str) -> np.ndarray:
        """A CSV column by name (``omega``, ``period``, ``<state>_max``, ``<state>_min``, ``branch``, ``stable``)."""
        if name in ("branch", "stable"):
            return getattr(self, name)
        return result_column(self, name)

    def seed(self, index: int | SpecialPoint = -1) -> dict:
        """Keyword arguments that start :func:`continuation` from a row (default: the last one) or a special point."""
        if isinstance(index, SpecialPoint):
            return {"z0": index.z0.copy(), "omega0": index.omega, "n_periods": index.n_periods}
        i = int(index) % len(self)
        b = int(self.branch[i])
        k = next((br.n_periods for br in self.branches if br.id == b), int(self.period[i]))
        return {"z0": self.z0[i].copy(), "omega0": float(self.omega[i]), "n_periods": k}

    def to_xarray(self):
        """``xarray.Dataset`` with dimensions ``omega`` and ``output`` (the lifted outputs; the orbit's
        initial model state ``z0`` on ``state``; see :func:`pwlreduce.frc.to_xarray`)."""
        import xarray as xr

        sp = self.special_points
        ip = self.internal_points

        def element(s) -> str:
            return str(s.info.get("element") or "")

        ds = xr.Dataset(
            {
                "maxima": (("omega", "output"), self.maxima),
                "minima": (("omega", "output"), self.minima),
                "period": (("omega",), self.period.astype(np.int64)),
                "stable": (("omega",), self.stable.astype(bool)),
                "branch": (("omega",), self.branch.astype(np.int64)),
                "on_grid": (("omega",), self.on_grid.astype(bool)),
                "arclength": (("omega",), self.arclength),
                "z0": (("omega", "state"), self.z0),
                "multiplier_real": (("omega", "floquet"), self.multipliers.real),
                "multiplier_imag": (("omega", "floquet"), self.multipliers.imag),
                "special_kind": (("special",), np.array([s.kind for s in sp], dtype=str).astype(object)),
                "special_omega": (("special",), np.array([s.omega for s in sp], dtype=float)),
                "special_index": (("special",), np.array([s.index for s in sp], dtype=np.int64)),
                "special_branch": (("special",), np.array([s.branch for s in sp], dtype=np.int64)),
                "special_element": (("special",), np.array([element(s) for s in sp], dtype=str).astype(object)),
                "internal_omega": (("internal",), np.array([s.omega for s in ip], dtype=float)),
                "internal_index": (("internal",), np.array([s.index for s in ip], dtype=np.int64)),
                "internal_branch": (("internal",), np.array([s.branch for s in ip], dtype=np.int64)),
                "internal_surface": (
                    ("internal",),
                    np.array(["; ".join(s.info.get("surfaces", ())) for s in ip], dtype=str).astype(object),
                ),
            },
            coords={"omega": self.omega, "output": list(self.output_names), "state": list(self.state_names)},
            attrs=dict(self.attrs),
        )
        ds.attrs["method"] = "continuation"
        ds.attrs["branch_periods"] = ",".join(f"{b.id}:{b.n_periods}" for b in self.branches)
        ds.attrs["branch_end"] = ";".join(f"{b.id}:{b.end_reason}" for b in self.branches)
        return annotate(ds)

    #: the former name of :meth:`to_xarray`
    to_dataset = to_xarray

    def write(self, path):
        return write_frc(self, path)
