"""The one runtime form of every model: a piecewise-affine system at one forcing frequency.

* :mod:`~pwlreduce.runtime.form` — :class:`PWAModel` (the arrays at one Ω), its Ω-independent
  :class:`RuntimeStructure` and :class:`OmegaForm` (a model's forms at every Ω);
* :mod:`~pwlreduce.runtime.selector` — which region a sign pattern of the switching functions is
  in (:class:`RegionSelector`: tables, lattice factors, regions built on first entry).
"""

from .form import (
    FullModelBase,
    OmegaForm,
    OmegaRows,
    PWAModel,
    ReducedModelBase,
    RuntimeCache,
    RuntimeStructure,
    check_omega,
)
from .selector import LatticeFactor, RegionIndex, RegionSelector

__all__ = [
    "PWAModel",
    "RuntimeStructure",
    "OmegaForm",
    "OmegaRows",
    "RegionSelector",
    "LatticeFactor",
    "RegionIndex",
    "RuntimeCache",
    "FullModelBase",
    "ReducedModelBase",
    "check_omega",
]
