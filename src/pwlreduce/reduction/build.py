"""Building models: the full model and the reduced models of any system, one entry point each.

:func:`full_model` and :func:`reduce` take a :class:`~pwlreduce.system.CPWLSystem` (the paper's
two regions) or a :class:`~pwlreduce.system.hinge.HingeSystem` (one or several elements); both build on
the hinge form (:func:`~pwlreduce.system.hinge.as_hinge`) and return the one
:class:`~pwlreduce.reduction.rom.FullModel` and :class:`~pwlreduce.reduction.rom.ReducedModel`
classes, in the runtime form of :mod:`.runtime`.  For one element the reduced models are the
paper's closed forms (:mod:`pwlreduce.reduction.matching`: the critical ROM of Eqs. 11, 48, the
discontinuous one of Eqs. 20, 53 and the min/max matching of Eqs. 32–33, 39–41, 57–58); for
several, the lattices and the bridged composition of docs/lattice.md.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence

import numpy as np

from .._util import VARIANTS
from ..errors import UnforcedCriticalWarning
from ..system.cpwl import CPWLSystem
from ..system.hinge import HingeSystem
from .matching import RuleChoice, a_priori_rules
from .rom import FullModel, ReducedModel, reduce_hinge
from .tables import SubsystemTable

__all__ = [
    "FullModel",
    "ReducedModel",
    "SubsystemTable",
    "full_model",
    "reduce",
    "build_model",
    "VARIANTS",
    "RULES",
    "RuleChoice",
    "a_priori_rules",
    "critical_forcing",
]

#: per-fast-state matching rules of one element (the region labels +, - alias plus, minus)
RULES = ("min", "max", "plus", "minus")
#: the name of a one-element system's element in ``PWAModel.surface_elements`` (its switching
#: function h of Eq. 5; ``HingeSystem.from_cpwl`` names its element so too)
ELEMENT_NAME = "h"
# VARIANTS, the model variants accepted by build_model and the command line, is pwlreduce._util's


def full_model(system: CPWLSystem | HingeSystem) -> FullModel:
    """The full model of a system in the runtime form (:class:`~pwlreduce.reduction.rom.FullModel`)."""
    return FullModel(system)


def critical_forcing(system: CPWLSystem | HingeSystem) -> tuple[float, float]:
    """How much of the harmonic forcing the critical ROM (ε = 0) keeps: (kept, forcing).

    At ε = 0 the fast rows give y = h_c,σ(x, t) = −D_σ⁻¹ (C_σ x + r_y(t)) in each region σ (Eq. 61)
    and the slow field becomes ẋ = (A_σ − B_σ D_σ⁻¹ C_σ) x + r_x(t) − B_σ D_σ⁻¹ r_y(t) (Eq. 11); the
    element σ switches where n_xᵀx + n_yᵀ h_c,σ(x, t) + b = 0.  The forcing that reaches the critical
    ROM is therefore r_x − B_σ D_σ⁻¹ r_y in its field and −n_yᵀ D_σ⁻¹ r_y on its surfaces, at ε = 0.
    Only the harmonic columns count (cos kΩt, sin kΩt: a constant, such as the regions' constants
    Σ σ_j u_j b_j of the elements' offsets, shifts the equilibrium but forces nothing), for every
    power of Ω and every delayed part of the forcing.

    Returns
    -------
    kept : float
        The largest harmonic coefficient of that forcing, over the regions and elements.
    forcing : float
        The largest harmonic coefficient of the system's forcing at any order in ε (0: unforced).
        ``kept <= 1e-12 * forcing`` (with ``forcing > 0``) means the critical ROM is unforced although
        the system is not: the forcing enters at order ε only (the vehicles, whose road input is
        ε r(t), and the paper's quarter car of Sect. 2).
    """
    s = system.n_slow
    if isinstance(system, HingeSystem):
        regions = [system.region_K(p).term(0) for p in system.patterns]
        normals = [e.normal0 for e in system.elements]
    else:
        regions = [system.K(side).term(0) for side in ("plus", "minus")]
        normals = [system.normal]
    parts = [c[..., 1:] for _, c in system.forcing.parts()]  # (n_eps, n_omega, n, 2K): the harmonic columns
    forcing = max((float(np.max(np.abs(c), initial=0.0)) for c in parts), default=0.0)
    kept = 0.0
    for K0 in regions:
        B, D = K0[:s, s:], K0[s:, s:]
        BD = np.linalg.solve(D.T, B.T).T  # B D⁻¹
        for c in parts:
            r = c[0]  # ε⁰: (n_omega, n, 2K)
            field = r[:, :s] - np.einsum("ij,wjk->wik", BD, r[:, s:])
            kept = max(kept, float(np.max(np.abs(field), initial=0.0)))
            for nrm in normals:
                ny = np.linalg.solve(D.T, nrm[s:])  # D⁻ᵀ n_y
                kept = max(kept, float(np.max(np.abs(np.einsum("j,wjk->wk", ny, r[:, s:])), initial=0.0)))
    return kept, forcing


def _warn_if_unforced(system, stacklevel: int) -> None:
    try:
        kept, forcing = critical_forcing(system)
    except np.linalg.LinAlgError:  # (a singular fast block: the critical ROM's own construction says so)
        return
    if forcing > 0 and kept <= 1e-12 * forcing:
        warnings.warn(
            f"the critical ROM of {system.name} is unforced at ε = 0: the forcing reaches its slow dynamics (and "
            "its switching) only at order ε (as a road input ε r(t) does), so its slow states tend to an "
            "equilibrium whatever Ω (only the lifted fast states follow the forcing); a ROM of order ≥ 1 keeps it "
            "(variant 'auto', 'min', 'max' or 'discontinuous')",
            UnforcedCriticalWarning,
            stacklevel=stacklevel,
        )


def reduce(system: CPWLSystem | HingeSystem, variant="auto", order=1) -> ReducedModel:
    """Build a reduced-order model (:class:`~pwlreduce.reduction.rom.ReducedModel`).

    Parameters
    ----------
    system : CPWLSystem or HingeSystem
        One element (the paper's two regions) or several; a CPWLSystem is taken in its hinge form
        (:func:`~pwlreduce.system.hinge.as_hinge`).
    variant : str or sequence of str
        ``"auto"`` (the default: the bridged composition of :mod:`pwlreduce.reduction.bridged`, each
        region's own slow manifold outside O(ε) bands), ``"critical"`` (Eq. 11),
        ``"discontinuous"`` (Eq. 20), ``"min"`` or ``"max"`` (the same rule for every fast state,
        Eqs. 32–33), ``"far-field"`` (the a priori lattice; for one element the paper's far-field
        choice, :func:`a_priori_rules`), ``"plus"``/``"minus"`` (one element: one region's
        manifold everywhere), or one rule per fast state (normal-form order, which is the user's
        order of the fast states) from ``min``, ``max``, ``far-field`` and the region labels
        (``plus``/``minus`` are ``+``/``-`` of one element).
    order : int or "exact"
        Order in ε of the slow manifolds (ignored by ``"critical"``).

    Returns
    -------
    ReducedModel

    Warns
    -----
    UnforcedCriticalWarning
        For ``"critical"`` when the forcing reaches the slow dynamics only at order ε
        (:func:`critical_forcing`): the critical ROM then has no response to it.
    CompositionWarning
        For a uniform ``min`` or ``max`` that is not the critical manifold for some fast variable
        (it names the rules that are), and where ``"auto"`` falls back to the far-field lattice.
    """
    if isinstance(variant, str) and variant == "critical":
        _warn_if_unforced(system, stacklevel=3)
    return reduce_hinge(system, variant, order)


def build_model(system: CPWLSystem | HingeSystem, variant: str | Sequence[str] = "full", order=1):
    """The full model (``variant="full"``) or a reduced model (see :func:`reduce`)."""
    if isinstance(variant, str) and variant == "full":
        return full_model(system)
    return reduce(system, variant, order)
