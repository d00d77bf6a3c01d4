"""The systems: what a model is built from (the lowest layer above the helpers).

* :mod:`~pwlreduce.system.hinge` — :class:`HingeSystem`, the one internal form: a slow–fast
  system E ż = K z + Σ_j u_j max(0, n_jᵀz + b_j) + r(t) with m piecewise-linear elements
  (:class:`Element`), continuous by construction; every model is built on it.
* :mod:`~pwlreduce.system.cpwl` — :class:`CPWLSystem`, the paper's two-region front end (one
  switching hyperplane, Eq. 5), converted to the hinge form by :func:`as_hinge`
  (:meth:`HingeSystem.from_cpwl`), the way pyMOR's models convert with ``to_lti``; also
  :class:`LinearRegion` (one linear system) and the normal form of Eq. (24).
* :mod:`~pwlreduce.system.forcing` — the harmonic forcing r(t) = R φ(t) and its Ω-dependence
  (:class:`Forcing`, :class:`OmegaPolynomial`).
* :mod:`~pwlreduce.system.polynomial` — polynomials in ε (:class:`EpsPoly`).
"""

from .._util import lazy_exports

_EXPORTS = {
    "cpwl": "CPWLSystem LinearRegion NormalForm SIDES",
    "hinge": "HingeSystem Element HingeNormalForm as_hinge clearance_elements",
    "forcing": "Forcing OmegaPolynomial basis basis_labels",
    "polynomial": "EpsPoly as_eps_poly",
}
__getattr__, __dir__, __all__ = lazy_exports(__name__, _EXPORTS)
