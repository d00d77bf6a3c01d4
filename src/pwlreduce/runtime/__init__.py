"""The one runtime form of every model: a piecewise-affine system at one forcing frequency.

* :mod:`~pwlreduce.runtime.form` — :class:`PWAModel` (the arrays at one Ω), its Ω-independent
  :class:`RuntimeStructure` and :class:`OmegaForm` (a model's forms at every Ω);
* :mod:`~pwlreduce.runtime.selector` — which region a sign pattern of the switching functions is
  in (:class:`RegionSelector`: tables, lattice factors, regions built on first entry).
"""

from . import form as _form
from .form import *  # noqa: F403

__all__ = list(_form.__all__)
