"""Reduction: slow manifolds and every model built from a system, in the runtime form.

* :mod:`~pwlreduce.reduction.build` — the entry points :func:`full_model`, :func:`reduce` and
  :func:`build_model` (one of each for every system);
* :mod:`~pwlreduce.reduction.rom` — the one :class:`FullModel` and the one :class:`ReducedModel`
  class, and the lattice structure of a ROM with several elements;
* :mod:`~pwlreduce.reduction.manifolds` — the slow manifolds of each region (series of any order,
  exact), Eqs. 13–17;
* :mod:`~pwlreduce.reduction.matching` — one element in closed form: the paper's min/max matching
  (Eqs. 32–33) and far-field rule (Sect. 4.1);
* :mod:`~pwlreduce.reduction.lattice`, :mod:`~pwlreduce.reduction.bridged`,
  :mod:`~pwlreduce.reduction.deep`, :mod:`~pwlreduce.reduction.keyed`,
  :mod:`~pwlreduce.reduction.tables` — several elements: the max–min lattices, the bridged
  composition (``auto``), the deep test, regions built on first entry, the tables of subsystems
  (docs/lattice.md);
* :mod:`~pwlreduce.reduction.convergence` and :mod:`~pwlreduce.reduction.checks` — the
  convergence LMI and the checks of a system and its models.
* :mod:`~pwlreduce.reduction.cost` — the time budget of the command line and the estimates
  that refuse, before any work, what would exceed it (many elements).
"""

from .._util import lazy_exports

_EXPORTS = {
    "build": "reduce full_model build_model VARIANTS RULES RuleChoice a_priori_rules critical_forcing SubsystemTable",
    "rom": "FullModel ReducedModel",
    "manifolds": "slow_manifold critical_manifold region_manifold AffineManifold",
}
__getattr__, __dir__, __all__ = lazy_exports(__name__, _EXPORTS)
