"""The study definition: grid axes, frequency ranges, :class:`StudySpec` (JSON round trip)."""

from __future__ import annotations

import json
import math
import re
import warnings
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .._util import count_range, step_range
from ..errors import ParameterError

_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_EPS_NAMES = ("eps", "epsilon")
#: the most values of one grid axis and the most points of a study
MAX_AXIS = 100_000
MAX_POINTS = 1_000_000
#: the single-word reduced-model variants (:func:`pwlreduce.reduction.reduce`; ``near-field`` is chosen
#: from runs of the ROM at the study's frequencies, :mod:`pwlreduce.studies.nearfield`); "a/b/..."
#: gives one lattice rule per fast state from :data:`pwlreduce.reduction.RULES`, ``far-field``,
#: ``near-field`` or a region label such as ``+-`` (systems with several elements)
VARIANTS = ("min", "max", "plus", "minus", "auto", "far-field", "critical", "discontinuous", "near-field")
#: the rules of a per-fast-state variant a/b/... besides the region labels
RULE_NAMES = ("min", "max", "plus", "minus", "far-field", "near-field")


# -- grid and ranges -------------------------------------------------------------------------------
@dataclass(frozen=True)
class GridAxis:
    """One axis of a study grid.

    Attributes
    ----------
    name : str
        A model parameter, ``"eps"``, or a ratio ``"A/B"`` (A = value · B).
    values : tuple of float
    """

    name: str
    values: tuple[float, ...]

    def __post_init__(self):
        name = str(self.name).strip()
        parts = name.split("/")
        if len(parts) > 2 or not all(_NAME.match(p) for p in parts):
            raise ParameterError(
                f"grid: axis name must be a parameter name, 'eps' or a ratio 'A/B' of parameter names, got {self.name!r}"
            )
        if len(parts) == 2 and (parts[0] in _EPS_NAMES or parts[1] in _EPS_NAMES or parts[0] == parts[1]):
            raise ParameterError(f"grid: ratio axis {self.name!r} must relate two different model parameters (not eps)")
        if parts[0] == "epsilon":
            name = "eps"
        vals = tuple(float(v) for v in np.asarray(self.values, dtype=float).reshape(-1))
        if not vals:
            raise ParameterError(f"grid: axis {name!r} has no values")
        if not all(math.isfinite(v) for v in vals):
            raise ParameterError(f"grid: axis {name!r} has non-finite values")
        if len(set(vals)) != len(vals):
            raise ParameterError(f"grid: axis {name!r} has repeated values")
        if name == "eps" and min(vals) <= 0:
            raise ParameterError(f"grid: axis 'eps' must have values > 0, got {min(vals):g}")
        object.__setattr__(self, "name", name)
        object.__setattr__(self, "values", vals)

    @property
    def is_ratio(self) -> bool:
        return "/" in self.name

    @property
    def dim(self) -> str:
        """The dimension name in the dataset (``A_over_B`` for a ratio)."""
        return self.name.replace("/", "_over_")

    @property
    def target(self) -> str:
        """The parameter this axis sets."""
        return self.name.split("/")[0]


def parse_grid(text: str) -> GridAxis:
    """``NAME=START:STOP:COUNT`` (``COUNT`` equally spaced values, both ends included), or
    ``NAME=V1,V2,...`` (the listed values), or ``NAME=V`` (one value)."""
    name, sep, rng = str(text).partition("=")
    if not sep or not name.strip() or not rng.strip():
        raise ParameterError(f"grid: expected NAME=START:STOP:COUNT, got {text!r}")
    if ":" in rng and len(rng.split(":")) != 3:
        raise ParameterError(f"grid: expected NAME=START:STOP:COUNT, got {text!r}")
    count = rng.split(":")[-1] if ":" in rng else str(rng.count(",") + 1)
    try:
        too_many = float(count) > MAX_AXIS
    except ValueError:
        too_many = False  # count_range names the malformed COUNT
    if too_many:
        raise ParameterError(f"grid {name.strip()!r}: at most {MAX_AXIS} values per axis, got {count.strip()}")
    return GridAxis(name.strip(), tuple(count_range(rng, f"grid {name.strip()!r}")))


def parse_range(text: str) -> np.ndarray:
    """``START:STOP:STEP`` → START, START + STEP, … up to STOP (included when it lies on the
    grid); a single number gives one value; ``V1,V2,...`` the listed values (all > 0).

    The frequency-grid parser of ``pwlreduce frc`` (:func:`pwlreduce._util.step_range`).

    Returns
    -------
    ndarray, shape (n_omega,)
    """
    return step_range(text, "omega", allow_list=True, down_hint=False)


# -- the study definition -------------------------------------------------------------------------------
def _check_variant_name(variant: str) -> None:
    rules = variant.split("/")
    # systems with several elements: also region labels such as +- (their number is checked on building)
    ok = [r in RULE_NAMES or bool(r and set(r) <= {"+", "-"}) for r in rules]
    if (len(rules) == 1 and variant not in VARIANTS and not (ok[0] and set(variant) <= {"+", "-"})) or (
        len(rules) > 1 and not all(ok)
    ):
        raise ParameterError(
            f"study: unknown variant {variant!r}; expected one of {', '.join(VARIANTS)}, "
            f"or one rule per fast state a/b/... (on the command line also a,b,...) from {', '.join(RULE_NAMES)} "
            "(several elements: also a region label such as +-)"
        )


def _jsonable(value):
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    if isinstance(value, tuple):
        return list(value)
    return value


@dataclass(frozen=True)
class StudySpec:
    """What a study computes.

    Parameters
    ----------
    grid : sequence of GridAxis
        At least one axis; the study runs on their Cartesian product.
    omega : sequence of float
        Forcing frequencies of every FRC sweep (stored sorted; the sweep visits them upwards, or
        downwards with ``sweep={"direction": "down"}``).
    variants : sequence of str
        Reduced models (:func:`pwlreduce.reduction.build_model` variants: ``"min"``, ``"max"``,
        ``"auto"``, ``"critical"``, ``"discontinuous"``, ``"near-field"`` (chosen at each point from
        runs of the ROM at the study's frequencies); ``"min/max/..."`` gives one rule per fast
        state, from min, max, plus, minus, auto, near-field or a region label such as ``+-``, the
        rules of ``pwlreduce frc --variant min,max,...``).  The full model is always computed.
    model : str, optional
        A registered model (:data:`pwlreduce.models.MODELS`) …
    system_file : str, optional
        … or a TOML system file (exactly one of the two).
    fixed : mapping, optional
        Parameter values held fixed (``--set``); the grid overrides them.
    eps : float, optional
        ε unless the grid sweeps it; default the model's (or the file's).
    order : int or "exact"
        Order of the slow half-manifolds.
    output : str, optional
        Output whose amplitude enters E(Ω); default (None) the model's first state (a system file
        may name its states otherwise than x1, x2, …), resolved at construction.
    sweep : mapping, optional
        Options of the FRC sweep, :class:`pwlreduce.frc.SweepOptions`: ``periods`` (60),
        ``record`` (4), ``direction`` (``"up"``), ``period_rtol``.
    """

    grid: tuple[GridAxis, ...]
    omega: tuple[float, ...]
    variants: tuple[str, ...] = ("min",)
    model: str | None = None
    system_file: str | None = None
    fixed: Mapping[str, Any] = field(default_factory=dict)
    eps: float | None = None
    order: int | str = 1
    output: str | None = None
    sweep: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self):
        grid = tuple(a if isinstance(a, GridAxis) else parse_grid(a) for a in self.grid)
        if not grid:
            raise ParameterError("study: give at least one grid axis (--grid NAME=START:STOP:COUNT)")
        dims = [a.dim for a in grid]
        targets = [a.target for a in grid]
        if len(set(dims)) != len(dims) or len(set(targets)) != len(targets):
            raise ParameterError(
                f"study: each parameter may be swept by one grid axis only, got {', '.join(a.name for a in grid)}"
            )
        omega = tuple(float(w) for w in np.unique(np.asarray(self.omega, dtype=float).reshape(-1)))
        if not omega or any(not (w > 0 and math.isfinite(w)) for w in omega):
            raise ParameterError("study: 'omega' must be a non-empty list of finite frequencies > 0")
        variants = tuple(str(v) for v in ([self.variants] if isinstance(self.variants, str) else self.variants))
        if not variants:
            raise ParameterError("study: give at least one reduced-model variant (--variant V)")
        if "full" in variants:
            raise ParameterError("study: 'full' is always computed; list only reduced-model variants")
        if len(set(variants)) != len(variants):
            raise ParameterError(f"study: repeated variant in {list(variants)}")
        for v in variants:
            _check_variant_name(v)
        if (self.model is None) == (self.system_file is None):
            raise ParameterError("study: give either a model name or a system file, not both or neither")
        fixed = {str(k): _jsonable(v) for k, v in dict(self.fixed).items()}
        for key in fixed:
            if key in _EPS_NAMES:
                raise ParameterError(f"study: ε is not a model parameter ('{key}' in fixed values); give it as 'eps'")
        if self.eps is not None and not (math.isfinite(float(self.eps)) and float(self.eps) > 0):
            raise ParameterError(f"study: 'eps' must be a finite number > 0, got {self.eps!r}")
        n_points = math.prod(len(a.values) for a in grid)
        if n_points > MAX_POINTS:
            raise ParameterError(f"study: the grid has {n_points} points; at most {MAX_POINTS}")
        from ..reduction.manifolds import parse_order

        object.__setattr__(self, "grid", grid)
        object.__setattr__(self, "omega", omega)
        object.__setattr__(self, "variants", variants)
        object.__setattr__(self, "fixed", fixed)
        object.__setattr__(self, "order", parse_order(self.order))
        object.__setattr__(self, "eps", None if self.eps is None else float(self.eps))
        object.__setattr__(self, "output", None if self.output is None else str(self.output))
        object.__setattr__(self, "sweep", {str(k): _jsonable(v) for k, v in dict(self.sweep).items()})
        _sweep_options(self.sweep)  # validates the options
        if self.model is not None:
            from ..models.catalog import get_model

            get_model(self.model)  # validates the name
        if self.output is None:  # the model's first state (stored, so a resumed study compares it)
            object.__setattr__(self, "output", self._first_state())

    # -- shapes --------------------------------------------------------------------------------------
    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(len(a.values) for a in self.grid)

    @property
    def n_points(self) -> int:
        return int(np.prod(self.shape))

    @property
    def dims(self) -> tuple[str, ...]:
        return tuple(a.dim for a in self.grid)

    def indices(self) -> Iterator[tuple[int, ...]]:
        """Every grid index, C order."""
        return iter(np.ndindex(*self.shape))

    def point(self, index: Sequence[int]) -> dict[str, float]:
        """Axis name → value at a grid index."""
        return {a.name: a.values[i] for a, i in zip(self.grid, index)}

    # -- the system at one point ---------------------------------------------------------------------
    def _source(self):
        from ..models.catalog import system_builder

        return system_builder(self.model, self.system_file)

    def system_at(self, index: Sequence[int]):
        """The numeric :class:`~pwlreduce.system.CPWLSystem` at a grid index."""
        default_eps, build = self._source()
        point = self.point(index)
        eps = point.get("eps", self.eps if self.eps is not None else default_eps)
        if eps is None:
            raise ParameterError("study: the system file sets no 'eps': give eps (--eps E) or a grid over eps")
        values = dict(self.fixed)
        values.update({name: v for name, v in point.items() if name != "eps" and "/" not in name})
        ratios = [(name, v) for name, v in point.items() if "/" in name]
        if ratios:
            base = build(eps, values).params  # every parameter's value, defaults included
            for name, r in ratios:
                a, b = name.split("/")
                if a not in base or b not in base:
                    missing = a if a not in base else b
                    raise ParameterError(
                        f"study: grid axis {name!r}: {missing!r} is not a parameter of the model "
                        f"(parameters: {', '.join(base)})"
                    )
                values[a] = r * float(values.get(b, base[b]))
        return build(eps, values)

    def _first_state(self) -> str:
        """The model's first state (the default output): the system built at the study's ε, else its
        first grid value of ε, else a placeholder ε (the state names do not depend on ε)."""
        from ..models.catalog import STRUCTURE_EPS

        default_eps, build = self._source()
        eps = self.eps if self.eps is not None else default_eps
        if eps is None:
            axis = [a for a in self.grid if a.name == "eps"]
            eps = axis[0].values[0] if axis else STRUCTURE_EPS
        with warnings.catch_warnings():  # (check() warns about the system, once)
            warnings.simplefilter("ignore")
            return str(build(eps, dict(self.fixed)).state_names[0])

    def check(self) -> None:
        """Fail early on what would make every point fail: unknown fixed parameters or grid names,
        an output the model does not have, a per-state variant ``a/b/...`` with the wrong number of
        rules.  (Values are only checked point by point.)"""
        default_eps, build = self._source()
        eps = self.eps if self.eps is not None else default_eps
        if eps is None and "eps" not in [a.name for a in self.grid]:
            raise ParameterError("study: the system file sets no 'eps': give eps (--eps E) or a grid over eps")
        base = build(
            eps if eps is not None else self.grid[[a.name for a in self.grid].index("eps")].values[0], dict(self.fixed)
        )
        for axis in self.grid:
            for name in axis.name.split("/"):
                if name != "eps" and name not in base.params:
                    raise ParameterError(
                        f"study: grid axis {axis.name!r}: {name!r} is not a parameter of the model "
                        f"(parameters: {', '.join(base.params)})"
                    )
        if self.output not in base.state_names:
            raise ParameterError(
                f"study: output {self.output!r} is not a state of the model ({', '.join(base.state_names)})"
            )
        self._check_work(base)
        for v in self.variants:
            if "/" in v and len(v.split("/")) != base.n_fast:
                raise ParameterError(
                    f"study: variant {v!r} gives {len(v.split('/'))} rules; the model has {base.n_fast} fast "
                    f"state(s), so give {base.n_fast} rule(s) a/b/... (on the command line also a,b,...) or one of "
                    f"{', '.join(VARIANTS)}"
                )

    def _check_work(self, base) -> None:
        """Under a time budget (the command line's, :func:`pwlreduce.reduction.cost.work_budget`), refuse before
        any point a study whose reduced models of several elements are each estimated beyond it (at
        every point: the region structure is that of ``base``)."""
        from ..reduction.cost import time_budget
        from ..reduction.rom import _check_rom_work
        from ..system.hinge import as_hinge

        if time_budget() is None or getattr(base, "n_elements", 1) <= 1:
            return
        hs = as_hinge(base, "system")
        for v in self.variants:
            if v == "full":
                continue
            rules = tuple(v.split("/")) if "/" in v else ("min" if v == "near-field" else v)
            _check_rom_work(hs, rules)

    # -- JSON -----------------------------------------------------------------------------------------
    def to_dict(self) -> dict:
        d = {
            "grid": [{"name": a.name, "values": list(a.values)} for a in self.grid],
            "omega": list(self.omega),
            "variants": list(self.variants),
            "model": self.model,
            "system_file": self.system_file,
            "fixed": dict(self.fixed),
            "eps": self.eps,
            "order": self.order,
            "output": self.output,
            "sweep": dict(self.sweep),
        }
        return d

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), ensure_ascii=False, sort_keys=True)

    @classmethod
    def from_json(cls, text: str) -> StudySpec:
        d = json.loads(text)
        d["grid"] = tuple(GridAxis(a["name"], tuple(a["values"])) for a in d["grid"])
        return cls(**d)


#: keys of ``StudySpec.sweep`` that go to :class:`pwlreduce.frc.SweepOptions`
SWEEP_KEYS = ("periods", "record", "direction", "period_rtol")


def _sweep_options(options: Mapping[str, Any]):
    from ..frc import SweepOptions

    unknown = [k for k in options if k not in SWEEP_KEYS]
    if unknown:
        raise ParameterError(
            f"study: unknown sweep option(s) {', '.join(map(repr, unknown))}; valid: {', '.join(SWEEP_KEYS)}"
        )
    return SweepOptions(**dict(options))
