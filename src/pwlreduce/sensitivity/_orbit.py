"""Parameter sensitivities of a periodic orbit and of its output extrema (see the package docstring)."""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import scipy.linalg

from .._util import complex_step_build
from .._util import richardson as _richardson
from ..engine._kernels import (
    EXT_2ND_MAX,
    EXT_2ND_MIN,
    EXT_BAND,
    EXT_K_MAX,
    EXT_K_MIN,
    EXT_KIND_ACROSS,
    EXT_KIND_BOUNDARY,
    EXT_KIND_ROOT,
    EXT_R_MAX,
    EXT_R_MIN,
    EXT_SEP,
    EXT_T_MAX,
    EXT_T_MIN,
)
from ..engine.exact import ExactRun, dense_states, run_exact
from ..errors import (
    ConvergenceError,
    DiscontinuousSensitivityError,
    NotDifferentiableError,
    ParameterError,
)
from ..models.catalog import check_no_eps, system_builder
from ..periodic import PeriodicOrbit, ShootingOptions, shoot
from ..reduction.build import build_model
from ..reduction.rom import FullModel, FullModelArrays, full_arrays
from ..runtime.form import PWAModel
from . import _modal

__all__ = [
    "OrbitSensitivity",
    "RuntimeDerivative",
    "orbit_sensitivity",
    "orbit_values",
    "runtime_derivative",
    "augmented_model",
    "EPS_NAMES",
    "OMEGA_NAMES",
    "OmegaDerivative",
]

#: the names under which ε is a parameter
EPS_NAMES = ("eps", "epsilon")
#: samples per forcing period of the search for the extrema' times (refined by Newton)
SAMPLES_PER_PERIOD = 400
#: relative distance of a switching function's extremum from zero below which an orbit that does
#: not cross the surface is taken to touch it (grazing), and relative rate ṡ below which a crossing is
#: tangential
GRAZING_RTOL = 1e-9
#: largest cond(V) of an augmented region's eigenvectors for the engine's modal formula (above: the ladder)
AUGMENTED_COND_MAX = 1e2
#: relative tolerance of a tie between two extrema of one output (attained at two times)
TIE_RTOL = 1e-9
#: relative size (to the largest |ȯ| of the output on the orbit's grid) below which an output's rate
#: at a grid point is taken as zero (its sign is round-off)
RATE_ZERO_RTOL = 1e-11
#: relative size (to the largest |o| of the output on the orbit) above which an output is taken to
#: jump at a crossing (its lift changes across a jump surface)
OUTPUT_JUMP_RTOL = 1e-12

_KIND_CROSSING, _KIND_GRAZING = 0, 1


# ------------------------------------------------------------------------------------------------
# the derivatives of the runtime arrays
# ------------------------------------------------------------------------------------------------
def _selector_signature(rt: PWAModel) -> tuple:
    """What fixes the regions of a non-keyed selector (tables and factors), as bytes."""
    sel = rt.selector
    parts: list = [tuple(int(r) for r in sel.radix), sel.index.tobytes()]
    for b, t, lf in zip(sel.bits, sel.tables, sel.lattices):
        parts.append(
            (
                np.asarray(b).tobytes(),
                None if t is None else np.asarray(t).tobytes(),
                None if lf is None else lf.encode(),
            )
        )
    return tuple(parts)


class RuntimeDerivative:
    """dA/dp of the runtime arrays A ∈ {M, N, S_z, S_phi, L, K} of a model at Ω, for one parameter.

    The model is rebuilt at p ± h, p ± h/2, p ± h/4 (``make``) and the central differences of its
    runtime arrays are Richardson-extrapolated (error O(h⁶); the arrays of the shipped models are
    polynomial or rational in their parameters).  The regions of the rebuilt forms are those of
    the base form, matched by label (a tabled selector) or by identity (a keyed selector, whose
    regions are built on first entry: the base form's regions are built in the rebuilt forms in
    the base form's order).

    Parameters
    ----------
    make : callable
        ``make(eps, values) -> model`` (a FullModel or ReducedModel).
    eps : float
    values : mapping of str to float
        The base parameter values (overrides of the model's defaults).
    name : str
        The parameter ("eps" for ε).
    p0 : float
        Its base value.
    rt : PWAModel
        The base runtime form at Ω.
    rel_step : float
        h = rel_step · |p0| (rel_step itself when p0 = 0).

    Attributes
    ----------
    steps : tuple of float, length 3
    dS_z : ndarray, shape (m, n)
    dS_phi : ndarray, shape (m, 1 + 2K)
    models : dict
        ``(level, sign) -> model`` at p0 + sign · steps[level] (for finite differences of the orbit).

    Raises
    ------
    NotDifferentiableError
        If the region structure (numbers of regions and surfaces, labels, the selector) differs
        between p − h and p + h.
    """

    steps: tuple[float, ...]
    #: why the differences were taken and not a complex step (set by :func:`array_derivative`)
    why: str | None = None

    def __init__(self, make: Callable, eps: float, values: Mapping[str, float], name: str, p0: float, rt, rel_step):
        self.name = name
        self.p0 = float(p0)
        self.rt = rt
        h = rel_step * abs(self.p0) if self.p0 != 0 else rel_step
        self.steps = (h, h / 2.0, h / 4.0)
        self.models: dict = {}
        self.forms: dict = {}
        for lv, hh in enumerate(self.steps):
            for sg in (1, -1):
                p = self.p0 + sg * hh
                if name in EPS_NAMES:
                    model = make(p, values)
                else:
                    model = make(eps, {**values, name: p})
                form = model.runtime(rt.omega)
                self._check(form, p)
                self.models[lv, sg] = model
                self.forms[lv, sg] = form
        self.dS_z = self._diff(lambda f: f.S_z)
        self.dS_phi = self._diff(lambda f: f.S_phi)
        self._rows: dict = {}
        self._n = 0

    def _check(self, form: PWAModel | FullModelArrays, p: float) -> None:
        rt = self.rt
        why = ""
        if form.n_states != rt.n_states or form.n_surfaces != rt.n_surfaces or form.n_harmonics != rt.n_harmonics:
            why = (
                f"{form.n_states} states, {form.n_surfaces} surfaces, {form.n_harmonics} harmonics instead of "
                f"{rt.n_states}, {rt.n_surfaces}, {rt.n_harmonics}"
            )
        elif form.surface_names != rt.surface_names or form.output_names != rt.output_names:
            why = "other switching surfaces"
        elif (False if isinstance(form, FullModelArrays) else form.selector.keyed) != rt.selector.keyed:
            why = "another kind of region selector"
        elif not rt.selector.keyed and (
            form.region_labels != rt.region_labels
            # (a full model's region table is a function of its labels: FullModelArrays has none)
            or (not isinstance(form, FullModelArrays) and _selector_signature(form) != _selector_signature(rt))
        ):
            why = "other regions"
        if why:
            raise NotDifferentiableError(
                f"sensitivity to {self.name}: the model's region structure changes between {self.name} = "
                f"{self.p0:g} and {p:.12g} ({why}); the runtime form is not differentiable in {self.name} there"
            )

    def _aligned(self, form: PWAModel, r0: int, r1: int) -> np.ndarray:
        """The indices in ``form`` of the base form's regions r0..r1-1."""
        if not self.rt.selector.keyed:
            return np.arange(r0, r1)
        base = self.rt.selector.regions
        into = form.selector.regions
        assert base is not None and into is not None  # keyed selectors
        pos = np.array([int(np.flatnonzero(base.regions == r)[0]) for r in range(r0, r1)], dtype=np.int64)
        got = into.add(base.keys[pos], base.values[pos])
        form.sync_regions()
        ids = into.ids
        for r, g in zip(range(r0, r1), got):
            if ids[int(g)] != base.ids[r]:
                raise NotDifferentiableError(
                    f"sensitivity to {self.name}: region {self.rt.region_labels[r]!r} of the model is another region "
                    f"when {self.name} changes by {self.steps[0]:.3g}: the model is not differentiable in {self.name} there"
                )
        return got

    def _diff(self, get: Callable[[PWAModel], np.ndarray]) -> np.ndarray:
        d = []
        for lv, hh in enumerate(self.steps):
            d.append((get(self.forms[lv, 1]) - get(self.forms[lv, -1])) / (2.0 * hh))
        return _richardson(d)

    def rows(self, r0: int, r1: int) -> dict:
        """dM, dN, dL, dK of the base form's regions r0..r1-1 (leading axis r1 - r0)."""
        if r1 > self._n:
            idx = {key: self._aligned(form, self._n, r1) for key, form in self.forms.items()}
            new = {a: self._diff_rows(a, idx) for a in ("M", "N", "L", "K")}
            for a, v in new.items():
                old = self._rows.get(a)
                self._rows[a] = v if old is None else np.concatenate([old, v])
            self._n = r1
        return {a: v[r0:r1] for a, v in self._rows.items()}

    def _diff_rows(self, a: str, idx: dict) -> np.ndarray:
        d = []
        for lv, hh in enumerate(self.steps):
            up, dn = self.forms[lv, 1], self.forms[lv, -1]
            d.append((getattr(up, a)[idx[lv, 1]] - getattr(dn, a)[idx[lv, -1]]) / (2.0 * hh))
        return _richardson(d)


def runtime_derivative(make, eps, values, name, p0, rt, rel_step: float = 1e-3) -> RuntimeDerivative:
    """:class:`RuntimeDerivative` (the derivatives of the runtime arrays in one parameter)."""
    return RuntimeDerivative(make, eps, values, name, p0, rt, rel_step)


#: the complex step's imaginary part, relative to max(|p|, 1)
COMPLEX_STEP = 1e-30


class ComplexStepDerivative(RuntimeDerivative):
    """dA/dp of the runtime arrays by one complex step: A' = Im A(p + i h) / h, h = 1e-30 max(|p|, 1).

    Exact to round-off (no difference is taken) where the builder is complex-analytic in p: the
    built-in models (the paper models, the vehicles, the clearance) and the system files (their
    sympy entries evaluated at the complex value), and on them the full model and every ROM (the
    slow manifolds' series and exact Riccati/Sylvester solves, the one-element matching, the
    lattices, the bridged composition's ramps, the runtime forms).  Every decision of a build
    (sign patterns, which pieces coincide, groups, thresholds) is taken on real parts, so the
    structure at p + i h is the one at p (:meth:`_check` verifies it); the numbers carry the
    imaginary part analytically.  A keyed selector's regions (built on first entry) are aligned
    with the base form's as :class:`RuntimeDerivative` aligns them.  The interface is
    :class:`RuntimeDerivative`'s (``dS_z``, ``dS_phi``, :meth:`rows`); ``steps`` and ``models``
    hold the one step and model.  ``built``, when given, is the (model, runtime arrays) of the
    step already made (:func:`array_derivatives` makes those of several parameters at once).

    Raises
    ------
    ComplexStepError
        When the builder does not carry the imaginary part through (it casts the parameter to
        float on the way, ``ComplexWarning``, or refuses a complex value, as a system file whose
        entries use abs or sign does): then the caller takes the Richardson differences.
    NotDifferentiableError
        If the region structure differs at p + i h.
    """

    def __init__(self, make: Callable, eps: float, values: Mapping[str, float], name: str, p0: float, rt, built=None):
        self.name = name
        self.p0 = float(p0)
        self.rt = rt
        h = _complex_step(self.p0)
        self.steps = (h,)
        # (``built``: the (model, form) of this step from array_derivatives' stacked pass)
        model, form = _complex_build(make, eps, values, name, self.p0, rt.omega) if built is None else built
        if not any(np.iscomplexobj(getattr(form, a)) for a in ("M", "N", "S_z", "S_phi", "L", "K")):
            raise ComplexStepError("the runtime form is real: the parameter was cast to float on the way")
        self._check(form, self.p0)
        self.models = {(0, 1): model}
        self.forms = {(0, 1): form}
        self._h = h
        self.dS_z = np.imag(form.S_z) / h
        self.dS_phi = np.imag(form.S_phi) / h
        self._rows = {}
        self._n = 0

    def _diff_rows(self, a: str, idx: dict) -> np.ndarray:
        # (regions aligned as RuntimeDerivative's: a keyed selector's built in the base form's order)
        return np.imag(getattr(self.forms[0, 1], a)[idx[0, 1]]) / self._h


class ComplexStepError(Exception):
    """The builder does not carry a complex step through (see :class:`ComplexStepDerivative`)."""


def _complex_step(p0: float) -> float:
    """The complex step's h for a parameter of value p0."""
    return COMPLEX_STEP * max(abs(p0), 1.0)


@contextmanager
def _complex_context():
    """A complex step's build: the real build's checks not repeated, a ComplexWarning an error,
    and any refusal of the complex value a :class:`ComplexStepError`."""
    try:
        with warnings.catch_warnings(), complex_step_build():
            warnings.simplefilter("error", np.exceptions.ComplexWarning)
            warnings.simplefilter("ignore", UserWarning)
            yield
    except ComplexStepError:
        raise
    except Exception as exc:  # (any refusal of the complex value: Richardson instead)
        raise ComplexStepError(f"{type(exc).__name__}: {exc}") from exc


def _complex_model(make: Callable, eps: float, values: Mapping[str, float], name: str, p0: float):
    """The model rebuilt at p0 + i h in the parameter ``name`` (h = :func:`_complex_step`)."""
    p = complex(p0, _complex_step(p0))
    with _complex_context():
        return make(p, values) if name in EPS_NAMES else make(eps, {**values, name: p})


def _complex_build(make: Callable, eps: float, values: Mapping[str, float], name: str, p0: float, omega: float):
    """(model, runtime arrays at Ω) of the complex-step rebuild in ``name``."""
    model = _complex_model(make, eps, values, name, p0)
    with _complex_context():
        # (a full model's arrays alone, without its runtime form: the same numbers)
        return model, (model.runtime_arrays(omega) if isinstance(model, FullModel) else model.runtime(omega))


#: the name under which the forcing frequency Ω is a parameter
OMEGA_NAMES = ("omega",)


class OmegaDerivative(RuntimeDerivative):
    """The runtime arrays' "derivative" in the forcing frequency Ω, at fixed phase θ = Ωt.

    In the phase θ the period is 2πk whatever Ω, and region r's flow is dz/dθ = (M_r z + N_r φ(θ))/Ω
    with φ(θ) independent of Ω, so Ω is an ordinary parameter of the arrays M_r/Ω, N_r/Ω.  Written
    back in t = θ/Ω, the sensitivity σ = ∂z/∂Ω at fixed θ obeys

        σ̇ = M_r σ + (∂M_r/∂Ω − M_r/Ω) z + (∂N_r/∂Ω − N_r/Ω) φ(t),

    the forward sensitivity system of :func:`augmented_model` with M' = ∂M/∂Ω − M/Ω,
    N' = ∂N/∂Ω − N/Ω, L' = ∂L/∂Ω, K' = ∂K/∂Ω, S_z' = ∂S_z/∂Ω, S_phi' = ∂S_phi/∂Ω (the
    switching functions and outputs are algebraic in (z, φ)).  σ(kT) from σ(0) = 0 is ∂F/∂Ω of the
    period map, and every formula of :func:`orbit_sensitivity` (the orbit, the extrema' values by
    the envelope formula, the crossing phases, the monodromy) holds at fixed phase.  The times of
    the extrema are t* = θ*/Ω, so dt*/dΩ = (the fixed-phase formula) − t*/Ω, and d(kT)/dΩ = −kT/Ω.

    The arrays' own Ω-dependence (a ROM's forced slow manifolds, Eqs. 14–15; the full model's
    arrays do not depend on Ω unless the forcing's amplitude does) is the Richardson-extrapolated
    central difference of the runtime forms at Ω ± h, Ω ± h/2, Ω ± h/4 (h = rel_step Ω), as
    :class:`RuntimeDerivative`: no orbit is differenced.

    Parameters
    ----------
    model : FullModel or ReducedModel
        The base model (its runtime form is taken at the shifted Ω).
    rt : PWAModel
        The base runtime form at Ω.
    rel_step : float
    """

    def __init__(self, model, rt: PWAModel, rel_step: float):
        self.name = OMEGA_NAMES[0]
        self.p0 = float(rt.omega)
        self.rt = rt
        h = rel_step * abs(self.p0)
        self.steps = (h, h / 2.0, h / 4.0)
        self.models = {}
        self.forms = {}
        for lv, hh in enumerate(self.steps):
            for sg in (1, -1):
                form = model.runtime(self.p0 + sg * hh)
                self._check(form, self.p0 + sg * hh)
                self.models[lv, sg] = model
                self.forms[lv, sg] = form
        self.dS_z = self._diff(lambda f: f.S_z)
        self.dS_phi = self._diff(lambda f: f.S_phi)
        self._rows = {}
        self._n = 0

    def rows(self, r0: int, r1: int) -> dict:
        """M', N', L', K' (see the class) of the base form's regions r0..r1-1 (leading axis r1 - r0)."""
        d = super().rows(r0, r1)
        self.rt.sync_regions()
        w = self.p0
        return {**d, "M": d["M"] - self.rt.M[r0:r1] / w, "N": d["N"] - self.rt.N[r0:r1] / w}


def array_derivative(pb, name: str, rt: PWAModel, rel_step: float) -> RuntimeDerivative:
    """The runtime arrays' derivative in one parameter of the problem ``pb``: a complex step
    (:class:`ComplexStepDerivative`) for a built-in model or a system file, full model or any ROM
    (a keyed selector's regions aligned with the base form's); the Richardson differences of
    :class:`RuntimeDerivative` for a builder callable, or when the build refuses a complex value.
    The returned object's ``why`` says why the Richardson differences were taken (None for a
    complex step)."""
    if name in OMEGA_NAMES:
        return OmegaDerivative(pb.base, rt, rel_step)
    why = "a builder callable"
    if pb.complex_step:
        try:
            return ComplexStepDerivative(pb.make, pb.eps, pb.values, name, pb.p0[name], rt)
        except ComplexStepError as exc:
            why = f"the build refused a complex value: {str(exc)[:120]}"
    out = RuntimeDerivative(pb.make, pb.eps, pb.values, name, pb.p0[name], rt, rel_step)
    out.why = why
    return out


def array_derivatives(pb, names: Sequence[str], rt: PWAModel, rel_step: float) -> list[RuntimeDerivative]:
    """:func:`array_derivative` of each of ``names``; where the base model is a full model, the
    complex-step rebuilds' runtime arrays are taken in one stacked pass over the parameters
    (:func:`~pwlreduce.reduction.rom.full_arrays`): a gradient in many parameters builds each
    rebuilt system, and computes their regions' arrays at once."""
    built: dict[str, tuple] = {}
    if pb.complex_step and isinstance(pb.base, FullModel):
        models = {}
        for name in names:
            if name not in OMEGA_NAMES:
                try:
                    models[name] = _complex_model(pb.make, pb.eps, pb.values, name, pb.p0[name])
                except ComplexStepError:
                    pass  # (array_derivative below says why)
        full = [name for name, m in models.items() if isinstance(m, FullModel)]
        if full:
            try:
                with _complex_context():
                    forms, _ = full_arrays([models[name] for name in full], rt.omega)
                built = {name: (models[name], form) for name, form in zip(full, forms)}
            except ComplexStepError:
                built = {}
    out: list[RuntimeDerivative] = []
    for name in names:
        got = built.get(name)
        if got is not None:
            try:
                out.append(ComplexStepDerivative(pb.make, pb.eps, pb.values, name, pb.p0[name], rt, got))
                continue
            except ComplexStepError:
                pass
        out.append(array_derivative(pb, name, rt, rel_step))
    return out


def derivative_note(derivs: Sequence[RuntimeDerivative], rel_step: float) -> str:
    """How the runtime arrays' derivatives of ``derivs`` were taken (for the results' notes)."""
    cs = [d.name for d in derivs if isinstance(d, ComplexStepDerivative)]
    om = [d.name for d in derivs if isinstance(d, OmegaDerivative)]
    rich: dict = {}  # why → names
    for d in derivs:
        if not isinstance(d, (ComplexStepDerivative, OmegaDerivative)):
            rich.setdefault(getattr(d, "why", None), []).append(d.name)
    parts = []
    if cs:
        parts.append(f"complex step (h = {COMPLEX_STEP:g} max(|p|, 1), exact to round-off) for {', '.join(cs)}")
    for why, names in rich.items():
        parts.append(
            "Richardson-extrapolated central differences of the rebuilt model (steps h, h/2, h/4, "
            f"h = {rel_step:g} |p|; error O(h⁶)) for {', '.join(names)}" + (f" ({why})" if why else "")
        )
    if om:
        parts.append(
            "Ω at fixed phase Ωt (M' = ∂M/∂Ω − M/Ω, N' = ∂N/∂Ω − N/Ω), the arrays' own ∂/∂Ω by Richardson-extrapolated "
            f"central differences of the runtime form (h, h/2, h/4, h = {rel_step:g} Ω)"
        )
    return "runtime arrays' derivatives: " + "; ".join(parts)


# ------------------------------------------------------------------------------------------------
# the augmented model (z, s_1, …, s_P)
# ------------------------------------------------------------------------------------------------
def augmented_model(rt: PWAModel, derivs: Sequence[RuntimeDerivative]) -> PWAModel:
    """The forward sensitivity system of ``rt`` for the parameters of ``derivs`` as one PWAModel.

    On w = (z, s_1, …, s_P), s_i = ∂z/∂p_i, in every region r::

        ż   = M_r z + N_r φ,
        ṡ_i = M_r s_i + M'_{r,i} z + N'_{r,i} φ,

    i.e. M_aug = [[M_r, 0, …], [M'_{r,1}, M_r, 0, …], …] (block lower triangular), N_aug = [N_r;
    N'_{r,1}; …]; the surfaces read z only (S_z_aug = [S_z, 0, …], S_phi), with the base form's
    selector (shared: a keyed selector's regions stay those of the base form) and no jump surfaces.
    Its outputs are the base outputs (lift [L_r, 0, …], K_r) followed by the switching functions
    s_j (rows [S_z, 0, …], S_phi), whose exact extrema over the orbit the engine then gives.

    Parameters
    ----------
    rt : PWAModel
        Continuous (no jump surfaces).
    derivs : sequence of RuntimeDerivative

    Returns
    -------
    PWAModel
        n (1 + P) states, the base form's regions and surfaces, n_out + m outputs.
    """
    n, q, m, nb = rt.n_states, len(rt.output_names), rt.n_surfaces, rt.n_basis
    P = len(derivs)
    na = n * (1 + P)

    def rows(r0: int, r1: int) -> dict:
        k = r1 - r0
        M = np.zeros((k, na, na))
        N = np.zeros((k, na, nb))
        M[:, :n, :n] = rt.M[r0:r1]
        N[:, :n] = rt.N[r0:r1]
        for i, dv in enumerate(derivs):
            d = dv.rows(r0, r1)
            a = n * (i + 1)
            M[:, a : a + n, :n] = d["M"]
            M[:, a : a + n, a : a + n] = rt.M[r0:r1]
            N[:, a : a + n] = d["N"]
        L = np.zeros((k, q + m, na))
        L[:, :q, :n] = rt.L[r0:r1]
        L[:, q:, :n] = rt.S_z
        K = np.concatenate([rt.K[r0:r1], np.broadcast_to(rt.S_phi, (k, m, nb))], axis=1)
        return {"M": M, "N": N, "L": L, "K": K}

    names = tuple(rt.state_names) + tuple(f"d{z}/d{dv.name}" for dv in derivs for z in rt.state_names)
    outputs = tuple(rt.output_names) + tuple(f"s[{s}]" for s in rt.surface_names)
    S_z = np.zeros((m, na))
    S_z[:, :n] = rt.S_z
    common: dict[str, Any] = dict(
        omega=rt.omega,
        n_harmonics=rt.n_harmonics,
        S_z=S_z,
        S_phi=rt.S_phi,
        jumps=np.zeros(m, dtype=bool),
        state_names=names,
        output_names=outputs,
        surface_names=rt.surface_names,
        surface_elements=rt.surface_elements,
    )
    if rt.selector.keyed:

        def grow(r0: int, r1: int) -> dict:
            rt.sync_regions()
            out = rows(r0, r1)
            w = None if rt.watched is None else rt.watched[r0:r1]
            return {**out, "watched": w, "labels": tuple(rt.region_labels[r0:r1])}

        return PWAModel(
            M=np.zeros((0, na, na)),
            N=np.zeros((0, na, nb)),
            region_of_signs=rt.selector,
            L=np.zeros((0, q + m, na)),
            K=np.zeros((0, q + m, nb)),
            region_labels=(),
            watched=None if rt.watched is None else np.zeros((0, m), dtype=bool),
            grow=grow,
            **common,
        )
    a = rows(0, rt.n_regions)
    return PWAModel(
        M=a["M"],
        N=a["N"],
        region_of_signs=rt.region_of_signs if rt.region_of_signs is not None else rt.selector,
        L=a["L"],
        K=a["K"],
        region_labels=rt.region_labels,
        watched=rt.watched,
        **common,
    )


# ------------------------------------------------------------------------------------------------
# the result
# ------------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class OrbitSensitivity:
    """Derivatives of a periodic orbit's quantities with respect to named parameters.

    Attributes
    ----------
    omega : float
        Ω.
    variant : str
        The model variant (``"full"``, ``"auto"``, …).
    params : tuple of str
        The parameters, in the order asked.
    parameter_values : dict of str to float
        Their values at the orbit.
    values : dict of str to float
        The orbit's quantities: ``<output>_max``, ``<output>_min`` (the extrema of each lifted
        output over the orbit), ``<output>_t_max``, ``<output>_t_min`` (the times in [0, kT)
        where they occur), ``period`` (kT) and ``floquet_max_abs`` (the largest modulus of the
        Floquet multipliers).
    derivatives : dict of str to dict of str to float
        ``derivatives[param][name]``: d(value)/d(param).  A name that is not differentiable is
        absent (see ``not_differentiable``).
    not_differentiable : dict of str to str
        The names without a derivative and why (an extremum at a kink of the output, attained at
        several times, or a degenerate extremum for its time).
    orbit_derivative : dict of str to ndarray, shape (n,)
        dz*/dp, the derivative of the orbit's state at t = 0 (the period map's fixed point).
    period_map_derivative : dict of str to ndarray, shape (n,)
        ∂F/∂p at the fixed point: s(kT) from s(0) = 0.
    orbit : PeriodicOrbit
        The orbit (at the base values).
    notes : tuple of str
        How each kind of derivative was obtained.
    """

    omega: float
    variant: str
    params: tuple[str, ...]
    parameter_values: dict[str, float]
    values: dict[str, float]
    derivatives: dict[str, dict[str, float]]
    not_differentiable: dict[str, str]
    orbit_derivative: dict[str, np.ndarray]
    period_map_derivative: dict[str, np.ndarray]
    orbit: PeriodicOrbit = field(repr=False)
    notes: tuple[str, ...] = ()

    def to_json(self) -> dict:
        """The JSON object of ``pwlreduce sensitivity --json``.

        ``{"omega": W, "values": {name: value}, "derivatives": {param: {name: value}}}`` and
        ``variant``, ``parameters`` (their values), ``not_differentiable`` (name: why; those
        names' derivatives are null) and ``notes``.
        """
        names = list(self.values)
        return {
            "omega": self.omega,
            "variant": self.variant,
            "parameters": dict(self.parameter_values),
            "values": {k: float(v) for k, v in self.values.items()},
            "derivatives": {
                p: {k: (float(d[k]) if k in d else None) for k in names} for p, d in self.derivatives.items()
            },
            "not_differentiable": dict(self.not_differentiable),
            "notes": list(self.notes),
        }


# ------------------------------------------------------------------------------------------------
# the extrema of the outputs along the orbit
# ------------------------------------------------------------------------------------------------
@dataclass
class _Extremum:
    value: float
    t: float
    region: int
    kink: bool
    z: np.ndarray
    #: at a crossing where the output jumps (a lift that changes across a jump surface): −1 the
    #: limit from before the crossing (``region`` is the one left), +1 the value after it; 0 inside
    jump: int = 0


def _newton_extrema(
    rt: PWAModel, run: ExactRun, r: np.ndarray, i: np.ndarray, sg: np.ndarray, a, b, t, T: float
) -> list[_Extremum]:
    """The extrema of outputs i (sign sg = +1: maximum) of the recorded run ``run``, each in region
    r inside a bracket (a, b) with σȯ_i > 0 at a and < 0 at b, from the start t: safeguarded
    Newton on ȯ_i = 0, vectorised over the jobs, on the engine's dense output; the state at the
    located time is then taken from the region's closed-form flow."""
    lam = rt.Lambda
    a, b, t = np.array(a, dtype=float), np.array(b, dtype=float), np.array(t, dtype=float)
    M, N, L, K = rt.M[r], rt.N[r], rt.L[r, i], rt.K[r, i]
    tol = 4 * np.finfo(float).eps * np.maximum(np.abs(b), T)
    live = np.ones(t.size, bool)
    # ȯ_i = L ż + K φ̇ and ö_i = L z̈ + K φ̈ in region r are linear in (z, φ): their rows, once
    LM = np.einsum("kj,kjl->kl", L, M)
    LN = np.einsum("kj,kjl->kl", L, N)
    LMM = np.einsum("kj,kjl->kl", LM, M)
    LMN = np.einsum("kj,kjl->kl", LM, N)
    aLM = np.einsum("kj,kjl->kl", np.abs(L), np.abs(M))
    aLN = np.einsum("kj,kjl->kl", np.abs(L), np.abs(N))
    aK = np.abs(K)
    for _ in range(60):
        order = np.argsort(t, kind="stable")  # (the dense output walks the segments forwards)
        z = np.empty((t.size, rt.n_states))
        z[order] = dense_states(rt, run, t[order])[1]
        t_z = t
        ph = rt.phi(t)
        dph = ph @ lam.T
        g = sg * ((LM * z).sum(1) + (LN * ph).sum(1) + (K * dph).sum(1))
        dg = sg * ((LMM * z).sum(1) + (LMN * ph).sum(1) + (LN * dph).sum(1) + (K * (dph @ lam.T)).sum(1))
        # (at round-off: ȯ's terms, |L| (|M||z| + |N||φ|) + |K||dφ|, times a few ulps; steps are noise there)
        size = (aLM * np.abs(z)).sum(1) + (aLN * np.abs(ph)).sum(1) + (aK * np.abs(dph)).sum(1)
        flat = np.abs(g) <= 8 * np.finfo(float).eps * size
        a = np.where(live & (g > 0), t, a)
        b = np.where(live & (g <= 0), t, b)
        with np.errstate(divide="ignore", invalid="ignore"):
            tn = t - g / dg
        # (converged: ȯ at round-off, or a Newton step below the time's ulps, which may land on
        # the bracket's end: kept, not bisected)
        conv = flat | (np.abs(tn - t) <= tol)
        bad = ~((a < tn) & (tn < b)) | ~np.isfinite(tn)
        tn = np.where(conv, t, np.where(bad, 0.5 * (a + b), tn))
        done = conv | (b - a <= tol)
        t = np.where(live, tn, t)
        live &= ~done
        if not live.any():
            break
    # (the states at the located times: the last evaluation's, if it was at them)
    return _extrema_at(rt, run, r, i, t, z if np.array_equal(t, t_z) else None)


def _extrema_at(rt: PWAModel, run: ExactRun, r: np.ndarray, i: np.ndarray, t: np.ndarray, z=None) -> list[_Extremum]:
    """The :class:`_Extremum` of output i (each job) at time t in region r: its state from the
    engine's dense output of ``run`` (one call; ``z`` (jobs, n) where known), its value."""
    if z is None:
        order = np.argsort(t, kind="stable")
        z = np.empty((t.size, rt.n_states))
        z[order] = dense_states(rt, run, t[order])[1]
    o = np.einsum("kj,kj->k", rt.L[r, i], z) + np.einsum("kj,kj->k", rt.K[r, i], rt.phi(t))
    return [_Extremum(float(o[c]), float(t[c]), int(r[c]), False, z[c]) for c in range(t.size)]


class _Orbit:
    """The base orbit's dense states on a grid that holds every crossing, and the closed-form flow
    inside each grid interval (one region)."""

    def __init__(self, rt: PWAModel, run: ExactRun, T: float, k: int):
        self.rt = rt
        self.T = T
        lam = rt.Lambda
        self.lam = lam
        n_s = SAMPLES_PER_PERIOD * k
        t_ev = np.asarray(run.seg_t, dtype=float)
        grid = np.unique(np.concatenate([np.linspace(0.0, T, n_s + 1)[:-1], t_ev[(t_ev > 0) & (t_ev < T)]]))
        te, z, _ = dense_states(rt, run, grid)
        if te.size != grid.size:
            raise ConvergenceError("orbit_sensitivity: the dense output of the orbit is incomplete")
        i = np.searchsorted(run.seg_t, te, side="right") - 1
        self.t = np.append(te, T)
        self.z = np.vstack([z, run.z_end[None]])
        self.r = np.asarray(run.seg_r, dtype=np.int64)[i]  # region of the interval [t_k, t_k+1]
        self.crossing = np.zeros(self.t.size, bool)
        self.crossing[np.searchsorted(self.t, t_ev[(t_ev > 0) & (t_ev < T)])] = True
        self.phi = rt.phi(self.t)
        self._o, self._do_left = self.rates(self.r, self.z[:-1], self.phi[:-1])
        self._o_right, self._do_right = self.rates(self.r, self.z[1:], self.phi[1:])
        self._prev = np.roll(self._do_right, 1, axis=0)
        self._sign_cache: dict[float, tuple[np.ndarray, ...]] = {}
        self._sign_base: tuple[np.ndarray, ...] | None = None  # (σ = +1's signs, which σ = −1 negates)

    def rates(self, region: np.ndarray, z: np.ndarray, phi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(o, ȯ) of every output at states z (k, n), φ (k, nb), each in its region (k,)."""
        rt = self.rt
        dphi = phi @ self.lam.T
        do = np.empty((region.size, len(rt.output_names)))
        o = np.empty_like(do)
        # (run by run of one region: the grid's intervals are in time order, so a region is a few
        # runs, one per visit, and each run a few matrix products on slices)
        cut = np.flatnonzero(region[1:] != region[:-1]) + 1
        for a, b in zip(np.r_[0, cut], np.r_[cut, region.size]):
            r = int(region[a])
            zr, pr = z[a:b], phi[a:b]
            dz = zr @ rt.M[r].T + pr @ rt.N[r].T
            o[a:b] = zr @ rt.L[r].T + pr @ rt.K[r].T
            do[a:b] = dz @ rt.L[r].T + dphi[a:b] @ rt.K[r].T
        return o, do

    def at(self, k: int, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(z(t), φ(t)) for t in the grid interval k, by the region's closed-form flow from t_k."""
        rt, r = self.rt, int(self.r[k])
        G = rt.augmented(r)
        Z0 = np.concatenate([self.z[k], self.phi[k]])
        Z = scipy.linalg.expm(G * (t - self.t[k])) @ Z0
        return Z[: rt.n_states], rt.phi(t)

    def derivs(self, r: int, z: np.ndarray, ph: np.ndarray, i: int) -> tuple[float, float, float]:
        """(o_i, ȯ_i, ö_i) at (z, φ) in region r."""
        rt = self.rt
        dz = rt.M[r] @ z + rt.N[r] @ ph
        dph = self.lam @ ph
        ddz = rt.M[r] @ dz + rt.N[r] @ dph
        L, K = rt.L[r][i], rt.K[r][i]
        return float(L @ z + K @ ph), float(L @ dz + K @ dph), float(L @ ddz + K @ (self.lam @ dph))

    def refine(self, run: ExactRun, jobs: Sequence[tuple[int, int, float]]) -> list[_Extremum]:
        """The extrema of outputs i (sign +1: maximum) inside grid intervals k, for every job
        (k, i, sign) at once (σȯ_i > 0 at the interval's start, < 0 at its end): :func:`_newton_extrema`
        from the zero of σȯ_i interpolated linearly between the interval's ends."""
        if not jobs:
            return []
        k = np.array([j[0] for j in jobs], dtype=np.int64)
        i = np.array([j[1] for j in jobs], dtype=np.int64)
        sg = np.array([j[2] for j in jobs], dtype=float)
        a, b = self.t[k].copy(), self.t[k + 1].copy()
        g0 = sg * self._do_left[k, i]
        g1 = sg * self._do_right[k, i]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = a + (b - a) * (g0 / (g0 - g1))
        t = np.where(np.isfinite(t) & (a < t) & (t < b), t, 0.5 * (a + b))
        return _newton_extrema(self.rt, run, self.r[k], i, sg, a, b, t, self.T)

    def _signs(self, sign: float) -> tuple[np.ndarray, ...]:
        """For every output at once (columns), once per sign (see :meth:`candidates`): the signs
        s0, sp of σȯ at each interval's start and at the previous one's end (0 within
        :data:`RATE_ZERO_RTOL` of the output's largest |ȯ|), the signs left and right of each grid
        point, σ o at the previous interval's end, the intervals where σȯ goes from + to −, the
        grid points where it does so across the point, and the crossings where the output jumps."""
        got = self._sign_cache.get(sign)
        if got is not None:
            return got
        if self._sign_base is None:
            g0, g1, prev = self._do_left, self._do_right, self._prev  # (prev: interval k-1 at its end = t_k;
            # periodic: the last interval ends at T ≡ 0)
            tiny = RATE_ZERO_RTOL * np.maximum(
                np.max(np.abs(g0), axis=0, initial=0.0), np.max(np.abs(g1), axis=0, initial=0.0)
            )

            def sgn(x: np.ndarray) -> np.ndarray:
                return np.where(x > tiny, 1, np.where(x < -tiny, -1, 0))

            s0, s1, sp = sgn(g0), sgn(g1), sgn(prev)
            # at grid point k: the sign on its left (interval k-1's end, else its start) and on its
            # right (interval k's start, else its end)
            left = np.where(sp != 0, sp, np.roll(s0, 1, axis=0))
            right = np.where(s0 != 0, s0, s1)
            # a run of zero rates over several grid points (ȯ = 0 at two crossings a sliver apart, as
            # a damper's surfaces met together at ẋ = 0): its first point takes the signs beyond the run
            run_start = left != 0
            left, right = _beyond_zeros(s0, s1, left, right)
            # a crossing where the output jumps (a jump surface whose sides lift differently): the
            # limit from before and the value after are one-sided extrema
            o_left = np.roll(self._o_right, 1, axis=0)  # (interval k-1's end, in its region)
            size = np.maximum(np.max(np.abs(self._o), axis=0, initial=0.0), 1e-300)
            crossing = self.crossing[: s0.shape[0], None]
            jumps = crossing & (np.abs(self._o - o_left) > OUTPUT_JUMP_RTOL * size)
            # (the signs of σ = +1; those of σ = −1 are their negatives: the zero band is symmetric)
            self._sign_base = (
                s0, s1, sp, left, right, o_left, jumps, ((sp == 0) | (s0 == 0) | crossing) & run_start
            )  # fmt: skip
        s0, s1, sp, left, right, o_left, jumps, flat_or_crossing = self._sign_base
        if sign < 0:
            s0, s1, sp, left, right, o_left = -s0, -s1, -sp, -left, -right, -o_left
        at_point = (left > 0) & (right < 0) & flat_or_crossing & ~jumps
        got = self._sign_cache[sign] = (s0, sp, left, right, o_left, (s0 > 0) & (s1 < 0), at_point, jumps)
        return got

    def candidates(self, outputs: Sequence[int], sign: float) -> dict[int, tuple[list[int], list[_Extremum]]]:
        """Where each output i of ``outputs`` may reach its maximum (sign +1) or minimum:
        {i: (the grid intervals where σȯ_i changes sign from + to − inside (to refine), the grid
        points where it does so across a grid point (a kink at a crossing, or ȯ = 0 there))}.

        A rate within :data:`RATE_ZERO_RTOL` of the largest |ȯ_i| on the grid counts as zero (its
        sign is round-off): a zero of ȯ_i at a grid point (an extremum at a crossing where ȯ_i is
        continuous and vanishes, as x1 = x − z of a damper switching on ẋ1 = 0) is found by the
        signs of ȯ_i beyond it, at the start of the interval before and the end of the one after,
        and it is not a kink."""
        o = self._o
        s0, sp, left, right, o_left, inside, at_point, jumps = self._signs(sign)
        out: dict[int, tuple[list[int], list[_Extremum]]] = {int(i): ([], []) for i in outputs}
        # (all outputs at once: the (interval, output) pairs in interval order)
        for k, i in zip(*np.nonzero(inside)):
            got = out.get(int(i))
            if got is not None:
                got[0].append(int(k))
        size = s0.shape[0]
        for k, i in zip(*np.nonzero(jumps)):
            got = out.get(int(i))
            if got is None:
                continue
            km = (k - 1) % size
            here = sign * o[k, i]
            if o_left[k, i] > here and left[k, i] > 0:
                got[1].append(
                    _Extremum(sign * float(o_left[k, i]), float(self.t[k]), int(self.r[km]), False, self.z[k], -1)
                )
            if here > o_left[k, i] and right[k, i] < 0:
                got[1].append(_Extremum(float(o[k, i]), float(self.t[k]), int(self.r[k]), False, self.z[k], 1))
        for k, i in zip(*np.nonzero(at_point)):
            got = out.get(int(i))
            if got is None:
                continue
            kink = bool(self.crossing[k]) and bool(sp[k, i] > 0 and s0[k, i] < 0)
            got[1].append(_Extremum(float(o[k, i]), float(self.t[k]), int(self.r[k]), kink, self.z[k]))
        # (the points in grid order per output, as one output's scan gave them: jumps, then the others)
        return out

    def select(self, i: int, sign: float, engine_value: float, cands: list[_Extremum]) -> list[_Extremum]:
        """The candidates where output i reaches its maximum (sign +1) or minimum over the orbit,
        with the value the engine found (``engine_value``) as the check; several for a tie."""
        if not cands:
            raise ConvergenceError(f"orbit_sensitivity: no extremum of output {self.rt.output_names[i]} found")
        best = max(sign * c.value for c in cands)
        scale = max(abs(best), float(np.max(np.abs(self._o[:, i]))), 1e-300)
        if abs(best - sign * engine_value) > 1e-8 * scale:
            raise ConvergenceError(
                f"orbit_sensitivity: the extremum of {self.rt.output_names[i]} located at {sign * best!r} is not the "
                f"engine's {engine_value!r}"
            )
        return [c for c in cands if sign * c.value >= best - TIE_RTOL * scale]


def _beyond_zeros(s0: np.ndarray, s1: np.ndarray, left: np.ndarray, right: np.ndarray) -> tuple[np.ndarray, ...]:
    """``left`` and ``right`` (the signs of σȯ either side of each grid point, shape (size, n_out))
    with each zero replaced by the nearest nonzero sign beyond it, in the periodic sequence s0[0],
    s1[0], s0[1], s1[1], … of the intervals' start and end signs (left: before the point; right:
    from it on); a column of zeros stays zero."""
    if (left != 0).all() and (right != 0).all():
        return left, right
    size = s0.shape[0]
    seq = np.empty((2 * size, s0.shape[1]), dtype=s0.dtype)
    seq[0::2], seq[1::2] = s0, s1
    seq3 = np.concatenate([seq, seq, seq])  # (periodic: the middle copy sees both neighbours)
    pos = np.arange(seq3.shape[0])[:, None]
    last = np.maximum.accumulate(np.where(seq3 != 0, pos, -1), axis=0)
    first = np.minimum.accumulate(np.where(seq3 != 0, pos, seq3.shape[0])[::-1], axis=0)[::-1]
    k = 2 * size + 2 * np.arange(size)  # the middle copy's s0[k] positions
    cols = np.arange(s0.shape[1])[None, :]
    li, ri = last[k - 1], first[k]
    before = np.where(li >= 0, seq3[np.clip(li, 0, None), cols], 0)
    after = np.where(ri < seq3.shape[0], seq3[np.clip(ri, None, seq3.shape[0] - 1), cols], 0)
    return np.where(left != 0, left, before), np.where(right != 0, right, after)


# ------------------------------------------------------------------------------------------------
# the API
# ------------------------------------------------------------------------------------------------
def _builder(model, system_file, who: str = "orbit_sensitivity") -> tuple[float | None, Callable]:
    """(ε, build) of a model name, a builder or a system file; ``who`` names the caller in errors."""
    if system_file is not None:
        if model is not None:
            raise ParameterError(f"{who}: give either a model or a system file, not both")
        return system_builder(None, str(system_file))
    if isinstance(model, str):
        return system_builder(model)
    if isinstance(model, tuple) and len(model) == 2 and callable(model[1]):
        return model[0], model[1]
    if callable(model):
        return None, model
    raise ParameterError(
        f"{who}: 'model' must be a model name, a builder build(eps, values) or (eps, build), got {type(model).__name__}"
    )


def _params(params) -> tuple[str, ...]:
    if isinstance(params, str):
        params = (params,)
    out = tuple(dict.fromkeys(str(p).strip() for p in params))
    if not out or any(not p for p in out):
        raise ParameterError("orbit_sensitivity: give at least one parameter name")
    return out


def _floquet_max_abs(orbit: PeriodicOrbit) -> tuple[float, bool]:
    """(|μ|max, whether it is differentiable: a simple multiplier or a complex-conjugate pair)."""
    mu = orbit.multipliers
    a = np.abs(mu)
    top = a[0]
    same = np.flatnonzero(np.abs(a - top) <= 1e-9 * max(top, 1e-300))
    if same.size == 1:
        return float(top), True
    if same.size == 2 and abs(mu[same[0]].imag) > 1e-9 * top and abs(mu[same[0]] - np.conj(mu[same[1]])) <= 1e-9 * top:
        return float(top), True
    return float(top), False


@dataclass
class _Problem:
    """A validated sensitivity problem: the builder, the base model and its runtime form at Ω,
    the parameters and their base values."""

    make: Callable
    base: Any
    rt: PWAModel
    eps: float
    values: dict[str, float]
    names: tuple[str, ...]
    p0: dict[str, float]
    k: int
    #: whether the builder is one whose complex step is exact (a built-in model or a system file,
    #: any variant; not a builder callable, which may take |p| or a branch of p unseen)
    complex_step: bool = False


#: the models built last (:func:`_built`), most recent last
_BUILT: dict[tuple, Any] = {}
#: how many of them are kept
BUILT_CACHE_SIZE = 16


def _built(source, build: Callable, eps, values: Mapping[str, Any], variant, order):
    """``build_model(build(eps, values), variant, order)``, remembered for the last
    ``BUILT_CACHE_SIZE`` arguments: the orbit sensitivities of one parameter point at several
    frequencies (a peak's location, a design's band) build the base model and its complex-step
    or difference models once, not per frequency. ``source`` (a model name, ``("file", path)``
    or the builder itself) identifies the builder."""
    key = (source, eps, tuple(sorted(values.items())), variant if isinstance(variant, str) else tuple(variant), order)
    got = _BUILT.pop(key, None)
    if got is None:
        got = build_model(build(eps, values), variant, order)
        while len(_BUILT) >= BUILT_CACHE_SIZE:
            _BUILT.pop(next(iter(_BUILT)))
    _BUILT[key] = got
    return got


def complex_step_builder(model, system_file) -> bool:
    """Whether the runtime arrays of a model's builder may be differentiated by a complex step: a
    built-in model's name or a system file (their builders, reductions and runtime forms are
    complex-analytic in the parameters; a build that is not refuses the complex value), not a
    builder callable."""
    return system_file is not None or isinstance(model, str)


def _problem(model, omega, params, variant, eps, values, system_file, order, n_periods, rel_step, who: str) -> _Problem:
    """Check the arguments of :func:`orbit_sensitivity` / :func:`orbit_gradient` and build the base model."""
    eps0, build = _builder(model, system_file)
    eps = eps0 if eps is None else float(eps)
    if eps is None:
        raise ParameterError(f"{who}: give 'eps' (the system sets none)")
    values = {str(k): float(v) for k, v in dict(values or {}).items()}
    check_no_eps(values, "eps=...")
    names = _params(params)
    if isinstance(variant, str) and variant == "near-field":
        raise ParameterError(
            f"{who}: variant 'near-field' is chosen from runs of the ROM and may change with the "
            "parameter; give the rules it chose (e.g. max,min)"
        )
    k = int(n_periods)
    if k < 1:
        raise ParameterError(f"{who}: 'n_periods' must be an integer ≥ 1, got {n_periods!r}")
    if not (0 < float(rel_step) < 0.1):
        raise ParameterError(f"{who}: 'rel_step' must be in (0, 0.1), got {rel_step!r}")

    source = ("file", str(system_file)) if system_file is not None else model if isinstance(model, str) else build

    def make(e, vals):
        return _built(source, build, e, vals, variant, order)

    base = make(eps, values)
    rt = base.runtime(float(omega))
    known = dict(getattr(base.system, "params", {}) or {})
    p0: dict[str, float] = {}
    for name in names:
        if name in EPS_NAMES:
            p0[name] = eps
        elif name in OMEGA_NAMES:
            if name in known:
                raise ParameterError(f"{who}: the system's parameter {name!r} is also the name of Ω")
            p0[name] = float(omega)
        elif name in known:
            p0[name] = float(known[name])
        else:
            raise ParameterError(
                f"{who}: unknown parameter {name!r}; the parameters are eps, {', '.join(sorted(known))}"
            )
    return _Problem(make, base, rt, eps, values, names, p0, k, complex_step_builder(model, system_file))


def orbit_sensitivity(
    model,
    omega: float,
    params: str | Sequence[str],
    variant="auto",
    eps: float | None = None,
    values: Mapping[str, float] | None = None,
    *,
    system_file=None,
    order=1,
    n_periods: int = 1,
    z0=None,
    options: ShootingOptions | None = None,
    rel_step: float = 1e-3,
) -> OrbitSensitivity:
    """Derivatives of a periodic orbit, of its output extrema and of its largest Floquet multiplier
    with respect to named parameters (see :mod:`pwlreduce.sensitivity`).

    Parameters
    ----------
    model : str or callable or (float, callable)
        A built-in model name (``bilinear-damping``, …), a builder ``build(eps, values) -> system``
        (then ``eps`` is required), or ``(default eps, build)`` as
        :func:`pwlreduce.models.catalog.system_builder` returns; None with ``system_file``.
    omega : float
        Ω.
    params : str or sequence of str
        Parameter names: the model's parameters (``system.params``) and ``eps``.
    variant : str or sequence of str
        ``full`` or a continuous ROM (see :func:`pwlreduce.reduction.build_model`); not
        ``discontinuous`` (a Filippov system: the saltation of the sensitivities at each crossing
        of a jump surface and sliding entry, the sliding field's variational equations); not
        ``near-field``.
    eps : float, optional
        ε (default: the model's).
    values : mapping of str to float, optional
        Parameter overrides (as ``--set``).
    system_file : str or path, optional
        A TOML system file instead of ``model``.
    order : int or "exact"
        Order of the slow manifolds of a ROM.
    n_periods : int
        k: the orbit is a fixed point of the k-period map.
    z0 : array_like, shape (n,), optional
        Initial guess of the orbit (default: from rest, see :func:`pwlreduce.periodic.shoot`).
    options : ShootingOptions, optional
        Default: ``ShootingOptions(tol=1e-12)``.
    rel_step : float
        Step of the Richardson differences of the runtime arrays where they are not a complex
        step (see :func:`array_derivative`), relative to |p|: h, h/2, h/4 with h = rel_step |p|.

    Returns
    -------
    OrbitSensitivity

    Raises
    ------
    DiscontinuousSensitivityError
        For a sliding orbit of a model with jump surfaces that :mod:`._sliding` does not cover
        (the message names the surface and the sliding interval, and what is not covered).
    NotDifferentiableError
        For a grazing orbit, a Floquet multiplier 1 (a fold: I − Φ singular), or a model whose
        region structure changes with a parameter.
    ParameterError
        For an unknown parameter, no ε, or a bad variant.
    ConvergenceError
        If the orbit is not found.
    """
    pb = _problem(
        model, omega, params, variant, eps, values, system_file, order, n_periods, rel_step, "orbit_sensitivity"
    )
    base, rt, eps, values, names, p0, k = pb.base, pb.rt, pb.eps, pb.values, pb.names, pb.p0, pb.k
    options = options or ShootingOptions(tol=1e-12)
    orbit = shoot(base, omega, z0, n_periods=k, options=options)
    rt.sync_regions()
    T = k * rt.period
    derivs = array_derivatives(pb, names, rt, rel_step)
    who = "orbit_sensitivity"
    sens: _EngineSensitivity | _SegmentSensitivity
    if SENSITIVITY_PATH == "engine" and not np.count_nonzero(rt.jumps):
        sens = _EngineSensitivity(rt, orbit, derivs, options, T, k, who)
    elif np.count_nonzero(rt.jumps):  # (jump surfaces: the saltation of the segments' path only)
        try:
            sens = _SegmentSensitivity(rt, orbit, derivs, options, T, k, who, near_grazing=False)
        except SlidingOrbitError as exc:
            return _sliding_sensitivity(pb, orbit, derivs, options, T, float(omega), variant, rel_step, str(exc))
    else:
        try:
            sens = _SegmentSensitivity(rt, orbit, derivs, options, T, k, who)
        except _NearGrazing:  # (the engine's augmented run, with its own location of the crossings)
            sens = _EngineSensitivity(rt, orbit, derivs, options, T, k, who)
    dF, dz, base_run = sens.dF, sens.dz, sens.base_run
    values_out, found_all = sens.extrema

    def monodromy_derivative() -> np.ndarray:
        Phi, dPhi = sens.monodromy_derivative()
        scale = max(1.0, float(np.max(np.abs(orbit.monodromy))))
        if float(np.max(np.abs(Phi - orbit.monodromy))) > 1e-9 * scale:
            raise ConvergenceError(
                "orbit_sensitivity: the product of the regions' exponentials along the orbit is not the shooting's "
                f"monodromy (difference {float(np.max(np.abs(Phi - orbit.monodromy))):.3g}): the switching is not resolved"
            )
        return dPhi

    derivatives, bad = _quantity_derivatives(
        found_all, sens.extremum_derivative, monodromy_derivative, names, float(omega), T, orbit, values_out,
        t_of=lambda c: c.t,
    )  # fmt: skip
    notes = (
        "orbit and extrema: forward sensitivities "
        + getattr(sens, "how_full", sens.how)
        + ", exact to round-off given the runtime arrays' "
        "derivatives",
        derivative_note(derivs, rel_step),
        "floquet_max_abs: closed form, dμ = wᴴ (dΦ/dp) v / (wᴴ v) with dΦ/dp from the Fréchet derivatives of the "
        "regions' exponentials along the orbit and the crossing times' derivatives",
        "period: kT with T = 2π/Ω does not depend on the parameters (d(kT)/dΩ = −kT/Ω)",
    )
    return _result(omega, variant, names, p0, values_out, derivatives, bad, dz, dF, with_run(orbit, base_run), notes)


def with_run(orbit: PeriodicOrbit, run: ExactRun) -> PeriodicOrbit:
    """The orbit with ``run`` (its recorded run over [0, kT] from z₀, extrema from t = 0: the base
    run of the sensitivities) as its ``run``, as ``shoot(..., dense_output=True)`` gives it."""
    return orbit if orbit.run is not None or run.status != 0 else replace(orbit, run=run)


#: how :func:`orbit_sensitivity` propagates the sensitivities: ``"segments"`` (one exponential of
#: each base segment's block-triangular sensitivity system, :class:`_Propagated`) or ``"engine"``
#: (the augmented model of :func:`augmented_model` through the engine: the reference)
SENSITIVITY_PATH = "segments"


def _solve_orbit_derivative(orbit: PeriodicOrbit, dF: np.ndarray) -> np.ndarray:
    """dz*/dp = (I − Φ)⁻¹ ∂F/∂p, refused at a Floquet multiplier 1."""
    n = dF.shape[0]
    A = np.eye(n) - orbit.monodromy
    try:
        dz = np.linalg.solve(A, dF)
    except np.linalg.LinAlgError:
        raise NotDifferentiableError(
            "orbit_sensitivity: I − Φ is singular (a Floquet multiplier 1: a fold of the branch); the orbit is not "
            "a differentiable function of the parameters there"
        ) from None
    if np.linalg.cond(A) > 1e12:
        raise NotDifferentiableError(
            f"orbit_sensitivity: I − Φ is singular to working precision (cond {np.linalg.cond(A):.3g}: a Floquet "
            "multiplier 1, a fold); the orbit is not a differentiable function of the parameters there"
        )
    return dz


def _check_periodic(s_end: np.ndarray, dz: np.ndarray) -> None:
    atol = 1e-9 * max(1.0, float(np.max(np.abs(dz))))
    if not np.all(np.abs(s_end - dz) <= atol + 1e-6 * np.abs(dz)):  # (np.allclose's test, without its overhead)
        raise ConvergenceError(
            f"orbit_sensitivity: the orbit's sensitivity is not periodic (|s(kT) − s(0)| = "
            f"{float(np.max(np.abs(s_end - dz))):.3g}): the orbit or its switching is not resolved"
        )


class _EngineSensitivity:
    """The forward sensitivities through the engine: the augmented model (z, s_1, …, s_P) of
    :func:`augmented_model`, run from s(0) = 0 (∂F/∂p) and from s(0) = dz*/dp (the periodic ones)."""

    how = "through the engine (an augmented PWA model on (z, ∂z/∂p))"

    def __init__(self, rt, orbit, derivs, options, T, k, who):
        n, P = rt.n_states, len(derivs)
        self.rt, self.derivs, self.T, self.n, self.P = rt, derivs, T, n, P
        self.aug = aug = augmented_model(rt, derivs)
        # the augmented matrices have every eigenvalue of M_r twice: nearly defective (a Jordan block
        # where M'_r couples them), so the modal formula, which loses eps·cond(V), is taken only where
        # the eigenvectors are well conditioned (M'_r = 0: two copies of M_r); the ladder elsewhere
        strategy = replace(options.method, cond_max=min(options.method.cond_max, AUGMENTED_COND_MAX))
        max_events = options.max_events_per_period * k
        w0 = np.zeros(n * (1 + P))
        w0[:n] = orbit.z0
        run1 = run_exact(aug, 0.0, T, w0, strategy, max_events, False, False, who)
        self.dF = run1.z_end[n:].reshape(P, n).T.copy()
        self.dz = dz = _solve_orbit_derivative(orbit, self.dF)
        w0[n:] = dz.T.reshape(-1)
        self.run2 = run2 = run_exact(aug, 0.0, T, w0, strategy, max_events, False, True, who, extrema_from=0.0)
        _check_periodic(run2.z_end[n:].reshape(P, n).T, dz)
        # (the segments' path's base run: the same run, with the extrema's places)
        self.base_run = run_exact(
            rt, 0.0, T, orbit.z0, options.method, max_events, False, True, who,
            extrema_from=0.0, ext_band=_tie_band(orbit.maxima, orbit.minima), ext_sep=_ext_sep(T),
        )  # fmt: skip
        q = len(rt.output_names)
        _check_grazing(rt, self.base_run, run2, q, rt.n_surfaces)
        self.extrema = orbit_extrema(rt, self.base_run, T, k, orbit.z0, options.method, max_events, who)

    def extremum_derivative(self, c: _Extremum, i: int):
        """See :func:`_extremum_derivative`; at a kink (a corner at a crossing) the crossing's
        :func:`_crossing_value_derivative`, on the augmented run's crossing nearest to it."""
        if not c.kink:
            return _extremum_derivative(self.rt, self.aug, self.run2, self.derivs, c, i, self.n, self.P)
        seg, dtau = self._crossings()
        inner = seg.t[1:-1]
        b = int(np.argmin(np.abs(inner - c.t))) if inner.size else -1
        if b < 0 or abs(inner[b] - c.t) > 1e-9 * self.T:
            raise ConvergenceError(f"orbit_sensitivity: no crossing of the augmented run at the kink t = {c.t:.12g}")
        n, P, rho = self.n, self.P, c.region
        w = seg.w[b]
        dLK = [(d["L"][0][i], d["K"][0][i]) for d in (dv.rows(rho, rho + 1) for dv in self.derivs)]
        s_minus = w[n:].reshape(P, n).T
        dval = _crossing_value_derivative(self.rt, i, int(seg.r[b]), rho, w[:n], float(inner[b]), s_minus, dtau[b], dLK)
        return dval, np.array(dtau[b], dtype=float), False

    def _crossings(self) -> tuple[_Segments, np.ndarray]:
        """The augmented run's segments and their crossings' dτ/dp (K − 1, P), once."""
        got = getattr(self, "_seg", None)
        if got is None:
            seg = _segments(self.run2, self.T, self.n)
            got = self._seg = (seg, _crossing_time_derivatives(self.rt, seg, self.derivs))
        return got

    def monodromy_derivative(self) -> tuple[np.ndarray, np.ndarray]:
        """(Φ, dΦ/dp) along the orbit (:func:`_monodromy_derivative`)."""
        seg, dtau = self._crossings()
        return _monodromy_derivative(self.rt, seg, self.derivs, dtau)


#: a region visited for less than this fraction of kT between two crossings of one surface (an
#: excursion across it: the orbit nearly grazes it) sends :func:`orbit_sensitivity` to the engine's
#: augmented run, whose independent location of the crossings then checks their resolution
NEAR_GRAZING_FRACTION = 1e-3


class _NearGrazing(Exception):
    """The orbit makes a short excursion across a surface (see :data:`NEAR_GRAZING_FRACTION`)."""


def _smooth_extrema(found_all: Mapping) -> list[tuple[_Extremum, int]]:
    """(extremum, output index) of the outputs whose extrema are all smooth (none at a kink: the
    derivatives of a corner follow its crossing instead), from :func:`orbit_extrema`'s places."""
    return [(c, i) for (i, _, _), found in found_all.items() if not any(f.kink for f in found) for c in found]


class _SegmentSensitivity:
    """The forward sensitivities from each base segment's exponential (:class:`_Propagated`): one
    engine run (the base orbit, recorded) and one exponential of size n (P + 1) + 1 + 2K per segment,
    instead of two augmented runs.  The grazing check takes the switching functions' extrema from
    an engine run that watches them only when a surface is not crossed."""

    how = "by the regions' exponentials of the block-triangular sensitivity system along the base orbit's segments"

    @property
    def how_full(self) -> str:
        if np.count_nonzero(self.rt.jumps):
            return self.how + ", with the saltation of the sensitivities at each crossing of a jump surface"
        return self.how

    def __init__(self, rt, orbit, derivs, options, T, k, who, near_grazing: bool = True):
        self.rt, self.derivs = rt, derivs
        max_events = options.max_events_per_period * k
        # (the base orbit recorded, with the places of its extrema for orbit_extrema)
        self.base_run = base = base_run(rt, T, orbit.z0, options, k, who, extrema=(orbit.maxima, orbit.minima))
        kinds, s_ev = base.raw_events[3], np.asarray(base.raw_events[2], dtype=np.int64)
        t_cr, j_cr = np.asarray(base.raw_events[0], dtype=float)[kinds == _KIND_CROSSING], s_ev[kinds == _KIND_CROSSING]
        if near_grazing and np.any((np.diff(t_cr) < NEAR_GRAZING_FRACTION * T) & (j_cr[1:] == j_cr[:-1])):
            raise _NearGrazing
        self.extrema = orbit_extrema(rt, base, T, k, orbit.z0, options.method, max_events, who)
        # (the smooth extrema's exponentials in the segments' pass: one stacked exponential)
        jobs = [(c, i) for c, i in _smooth_extrema(self.extrema[1]) if not c.jump]
        self.prop = prop = _Propagated(rt, base, T, derivs, at=np.array([c.t for c, _ in jobs]))
        self.dF = prop.dF
        self.dz = dz = _solve_orbit_derivative(orbit, self.dF)
        self.s_seg = prop.periodic(dz)
        _check_periodic(self.s_seg[-1], dz)
        self._batch = self._extremum_derivatives(jobs)
        q, m = len(rt.output_names), rt.n_surfaces
        crossed = set(j_cr.tolist())
        if all(j in crossed for j in range(m)):
            _check_grazing(rt, base, None, q, m)
        else:  # (the switching functions' exact extrema over the orbit: the base orbit watching them)
            watch = run_exact(augmented_model(rt, []), 0.0, T, orbit.z0, options.method, max_events, False, False,
                              who, extrema_from=0.0)  # fmt: skip
            _check_grazing(rt, base, watch, q, m)

    def extremum_derivative(self, c: _Extremum, i: int):
        """See :func:`_extremum_derivative` (from :meth:`prepare`'s batch when it holds ``c``); at a
        crossing (a jump of the output, or a kink: a corner extremum) :meth:`_jump_derivative`."""
        if c.jump or c.kink:
            return self._jump_derivative(c, i)
        got = self._batch.get(id(c))
        if got is not None:
            return got
        z, S = self.prop.at(c.t, self.s_seg)
        return _extremum_derivative_at(self.rt, self.derivs, c, i, z, S)

    def _extremum_derivatives(self, jobs: Sequence[tuple[_Extremum, int]]) -> dict:
        """The derivatives of every extremum ``c`` of output ``i`` in ``jobs`` at once, by ``id(c)``:
        the exponentials of the segments' H_r over the times from the segments' starts (taken in the
        segments' pass, :class:`_Propagated`'s ``at``), then the formulas of
        :func:`_extremum_derivative_at` vectorised over the extrema and parameters."""
        if not jobs:
            return {}
        rt, prop, P = self.rt, self.prop, self.prop.P
        t = np.array([c.t for c, _ in jobs])
        r = np.array([c.region for c, _ in jobs], dtype=np.int64)
        io = np.array([i for _, i in jobs], dtype=np.int64)
        seg, (E, X, Gz) = prop.at_seg, prop.at_exponentials
        Zs = prop.Z[seg]
        z = np.einsum("cij,cj->ci", Gz, Zs)
        S = np.einsum("cij,cjp->cip", E, self.s_seg[seg]) + np.einsum("cqim,cm->ciq", X, Zs)
        ph = rt.phi(t)
        lam = rt.Lambda
        dph = ph @ lam.T
        ddph = dph @ lam.T
        M, N, L, K = rt.M[r], rt.N[r], rt.L[r, io], rt.K[r, io]
        dz = np.einsum("cij,cj->ci", M, z) + np.einsum("cij,cj->ci", N, ph)
        ddz = np.einsum("cij,cj->ci", M, dz) + np.einsum("cij,cj->ci", N, dph)
        ddo = np.einsum("cj,cj->c", L, ddz) + np.einsum("cj,cj->c", K, ddph)
        scale = np.einsum("cj,cj->c", np.abs(L), np.abs(ddz)) + np.einsum("cj,cj->c", np.abs(K), np.abs(ddph))
        dval = np.empty((t.size, P))
        dts = np.empty((t.size, P))
        for q, d in enumerate(prop.rows):
            dL, dK, dM, dN = d["L"][r, io], d["K"][r, io], d["M"][r], d["N"][r]
            sq = S[:, :, q]
            dval[:, q] = np.einsum("cj,cj->c", L, sq) + np.einsum("cj,cj->c", dL, z) + np.einsum("cj,cj->c", dK, ph)
            ds = np.einsum("cij,cj->ci", M, sq) + np.einsum("cij,cj->ci", dM, z) + np.einsum("cij,cj->ci", dN, ph)
            num = np.einsum("cj,cj->c", L, ds) + np.einsum("cj,cj->c", dL, dz) + np.einsum("cj,cj->c", dK, dph)
            with np.errstate(divide="ignore", invalid="ignore"):
                dts[:, q] = np.where(ddo != 0, -num / np.where(ddo != 0, ddo, 1.0), math.nan)
        degenerate = ~(np.abs(ddo) > 1e-9 * np.maximum(scale, 1e-300))
        return {id(c): (dval[k], dts[k], bool(degenerate[k])) for k, (c, _) in enumerate(jobs)}

    def crossing_time_derivatives(self) -> np.ndarray:
        """dτ/dp (K − 1, P) at the segments' boundaries (:func:`_crossing_time_derivatives`), once."""
        got = getattr(self, "_dtau", None)
        if got is None:
            seg = self.prop.segments(self.base_run, self.s_seg)
            got = self._dtau = _crossing_time_derivatives(self.rt, seg, self.derivs)
        return got

    def monodromy_derivative(self) -> tuple[np.ndarray, np.ndarray]:
        """(Φ, dΦ/dp) along the orbit (:meth:`_Propagated.monodromy_derivative`)."""
        return self.prop.monodromy_derivative(self.crossing_time_derivatives())

    def _jump_derivative(self, c: _Extremum, i: int):
        """(do/dp, dt*/dp, False) at an extremum at a crossing τ of output i: one-sided where the
        output jumps, or a corner (a kink) where it is continuous and σȯ goes from > 0 to < 0
        across τ, so that the extremum stays at the crossing for every nearby p.  The value
        o = L_ρ z(τ) + K_ρ φ(τ) of the side ρ (the region left, or entered; either for a kink)
        along the orbit has do/dp = L_ρ (s⁻ + f⁻ τ') + K_ρ ΩΛφ τ' + L'_ρ z + K'_ρ φ (s⁻, f⁻ the
        sensitivities and the field before the crossing), and t* = τ: dt*/dp = τ'."""
        rt, prop = self.rt, self.prop
        at = np.flatnonzero(prop.t[1:-1] == c.t)
        if at.size != 1 or prop.s_minus is None:
            raise ConvergenceError(f"orbit_sensitivity: the crossing at t = {c.t:.12g} is not a segment boundary")
        b = int(at[0])
        dtau = self.crossing_time_derivatives()[b]
        rho = c.region
        dLK = [(d["L"][rho][i], d["K"][rho][i]) for d in prop.rows]
        dval = _crossing_value_derivative(rt, i, int(prop.r[b]), rho, prop.z[b + 1], c.t, prop.s_minus[b], dtau, dLK)
        return dval, np.array(dtau, dtype=float), False


def _crossing_value_derivative(rt, i: int, rm: int, rho: int, z, t: float, s_minus, dtau, dLK) -> np.ndarray:
    """do/dp (P,) of o = L_ρ z(τ) + K_ρ φ(τ) (output i, side ρ) at a crossing τ = t that the
    extremum follows: L_ρ (s⁻ + f⁻ τ') + K_ρ ΩΛφ τ' + L'_ρ z + K'_ρ φ, with z, s⁻ (n, P) the state
    and the sensitivities arriving at τ, f⁻ the field of the region before it (rm), τ' (P,) the
    crossing's time derivatives and ``dLK`` the P pairs (L'_ρ[i], K'_ρ[i])."""
    ph = rt.phi(t)
    lph = rt.Lambda @ ph
    fm = rt.field_in(rm, t, z)
    L, K = rt.L[rho][i], rt.K[rho][i]
    dval = np.empty(len(dLK))
    for q, (dL, dK) in enumerate(dLK):
        dval[q] = L @ (s_minus[:, q] + fm * dtau[q]) + K @ lph * dtau[q] + dL @ z + dK @ ph
    return dval


def _extrema_values(
    rt: PWAModel, orb: _Orbit, run: ExactRun, outputs: Sequence[int] | None = None
) -> tuple[dict[str, float], dict]:
    """The extrema of the outputs (all, or the indices ``outputs``) and their times, from the
    engine's exact extrema of ``run`` (watched from t = 0) located on ``orb``: (values,
    {(i, output, "max"|"min"): [_Extremum, …]})."""
    which = list(range(len(rt.output_names))) if outputs is None else [int(i) for i in outputs]
    keys: list = []
    jobs: list[tuple[int, int, float]] = []
    points: list = []
    per_sign = {sign: orb.candidates(which, sign) for sign in (1.0, -1.0)}
    for i in which:
        for sign, tag in ((1.0, "max"), (-1.0, "min")):
            intervals, pts = per_sign[sign][i]
            keys.append((i, sign, tag, len(jobs), len(jobs) + len(intervals)))
            jobs.extend((k, i, sign) for k in intervals)
            points.append(pts)
    refined = orb.refine(run, jobs)
    values: dict[str, float] = {}
    found_all: dict = {}
    for (i, sign, tag, j0, j1), pts in zip(keys, points):
        oname = rt.output_names[i]
        engine_value = float(run.maxima[i] if sign > 0 else run.minima[i])
        found = orb.select(i, sign, engine_value, refined[j0:j1] + pts)
        values[f"{oname}_{tag}"] = engine_value
        values[f"{oname}_t_{tag}"] = float(found[0].t)
        found_all[i, oname, tag] = found
    return values, found_all


def orbit_extrema(
    rt: PWAModel,
    run: ExactRun,
    T: float,
    k: int,
    z0: np.ndarray,
    method,
    max_events: int,
    who: str,
    outputs: Sequence[int] | None = None,
) -> tuple[dict[str, float], dict]:
    """:func:`_extrema_values` of the orbit recorded in ``run`` (from z0 over [0, T], extrema
    watched from t = 0): from the places where the engine reached them (:func:`_engine_extrema`),
    and on the grid of :class:`_Orbit` for the outputs where those do not settle both extrema."""
    which = list(range(len(rt.output_names))) if outputs is None else [int(i) for i in outputs]
    values, found_all, left = _engine_extrema(rt, run, T, z0, method, max_events, who, which)
    if left:
        more_values, more_found = _extrema_values(rt, _Orbit(rt, run, T, k), run, left)
        values.update(more_values)
        found_all.update(more_found)
    # (in the order of the outputs, as _extrema_values gives them)
    order = {i: n for n, i in enumerate(which)}
    values = {f"{rt.output_names[i]}_{w}": values[f"{rt.output_names[i]}_{w}"] for i in which
              for w in ("max", "t_max", "min", "t_min")}  # fmt: skip
    found_all = dict(sorted(found_all.items(), key=lambda kv: (order[kv[0][0]], kv[0][2] != "max")))
    return values, found_all


def _engine_extrema(rt, run, T, z0, method, max_events, who, which) -> tuple[dict[str, float], dict, list[int]]:
    """The extrema of the outputs ``which`` from the engine's own location of them: (values,
    {(i, output, "max"|"min"): [_Extremum]}, the outputs it does not settle).

    One more run of the orbit (not recorded) folds every local extremum within the tie band
    b_i = ``TIE_RTOL`` max(|max o_i|, |min o_i|) of the final ones into the running extrema and
    keeps their places (:func:`pwlreduce.engine.exact.extrema_ext`).  An extremum is settled when no
    other place comes within b_i of it (no tie) and the engine reached it either at a zero of ȯ_i
    inside a modal step (a root, or a step's start where ȯ_i changed sign within its round-off
    band: then polished by :func:`_newton_extrema` in the base run's segment) or at a crossing of
    the base run where :func:`_extremum_at_crossing` classifies it (a smooth extremum or a corner).
    Both are checked against the engine's value, as :meth:`_Orbit.select` does.  A tie, a jump of a
    lift, an extremum at t = 0 or in a ladder region is left to the grid.
    """
    omax, omin = np.asarray(run.maxima, dtype=float), np.asarray(run.minima, dtype=float)
    band = _tie_band(omax, omin, margin=1.0)
    if band is None or run.seg_t.size == 0:
        return {}, {}, list(which)
    scale = band / TIE_RTOL
    ext = run.extrema_at
    if ext is not None and np.all(ext[:, EXT_BAND] >= band) and np.all(ext[:, EXT_SEP] >= _ext_sep(T)):
        chk = run  # (the base run was made with the band: :func:`base_run` with the orbit's extrema)
    else:
        chk = run_exact(
            rt, 0.0, T, z0, method, max_events, False, False, who,
            extrema_from=0.0, ext_band=band, ext_sep=_ext_sep(T),
        )  # fmt: skip
    ext = chk.extrema_at
    if chk.status != 0 or ext is None:
        return {}, {}, list(which)
    seg_t = np.append(np.asarray(run.seg_t, dtype=float), T)
    seg_r = np.asarray(run.seg_r, dtype=np.int64)
    jobs, points, left = [], [], []
    for i in which:
        mine, at = [], []
        for sign, tag, (ct, cr, ck, c2), best in (
            (1.0, "max", (EXT_T_MAX, EXT_R_MAX, EXT_K_MAX, EXT_2ND_MAX), chk.maxima[i]),
            (-1.0, "min", (EXT_T_MIN, EXT_R_MIN, EXT_K_MIN, EXT_2ND_MIN), chk.minima[i]),
        ):
            t, r, kind = float(ext[i, ct]), int(ext[i, cr]), int(ext[i, ck])
            engine_value = float(omax[i] if sign > 0 else omin[i])
            if not (
                0.0 < t < T
                and sign * ext[i, c2] < sign * best - band[i]  # (no tie, no other place near it)
                and abs(best - engine_value) <= 1e-8 * scale[i]  # (the base run's extremum)
            ):
                continue
            if kind == EXT_KIND_BOUNDARY:  # (at a crossing: a zero of ȯ there, or a corner)
                c = _extremum_at_crossing(rt, run, i, sign, t, T)
                if c is not None:
                    at.append((i, tag, c, engine_value))
                continue
            g = int(np.searchsorted(seg_t, t, side="right") - 1)
            if kind in (EXT_KIND_ROOT, EXT_KIND_ACROSS) and 0 <= g < seg_r.size and seg_r[g] == r:
                mine.append((i, sign, tag, t, r, seg_t[g], seg_t[g + 1], engine_value, kind == EXT_KIND_ACROSS))
        if len(mine) + len(at) == 2:
            jobs.extend(mine)
            points.extend(at)
        else:
            left.append(i)
    values: dict[str, float] = {}
    found_all: dict = {}
    for i, tag, c, engine_value in points:
        if abs(c.value - engine_value) > 1e-8 * scale[i]:
            left.append(i)
            continue
        values[f"{rt.output_names[i]}_{tag}"] = engine_value
        values[f"{rt.output_names[i]}_t_{tag}"] = float(c.t)
        found_all[i, rt.output_names[i], tag] = [c]
    if not jobs:
        return _settled(rt, values, found_all, left)
    # (a root of ȯ is located to the event tolerance, as Newton would; a step's start where ȯ
    # changed sign within its round-off band is polished by Newton in its segment)
    regions = np.array([j[4] for j in jobs], dtype=np.int64)
    io = np.array([j[0] for j in jobs], dtype=np.int64)
    t0 = np.array([j[3] for j in jobs])
    located = _extrema_at(rt, run, regions, io, t0)
    polish = [n for n, j in enumerate(jobs) if j[8]]
    if polish:
        sel = np.array(polish)
        sg = np.array([jobs[n][1] for n in polish])
        a, b = [jobs[n][5] for n in polish], [jobs[n][6] for n in polish]
        for n, c in zip(polish, _newton_extrema(rt, run, regions[sel], io[sel], sg, a, b, t0[sel], T)):
            located[n] = c
    for (i, _, tag, t, _, _, _, engine_value, _), c in zip(jobs, located):
        oname = rt.output_names[i]
        if abs(c.t - t) > 1e-6 * T or abs(c.value - engine_value) > 1e-8 * scale[i]:
            left.append(i)  # (not where the engine put it: the grid decides)
            continue
        values[f"{oname}_{tag}"] = engine_value
        values[f"{oname}_t_{tag}"] = float(c.t)
        found_all[i, oname, tag] = [c]
    return _settled(rt, values, found_all, left)


def _tie_band(maxima, minima, margin: float = 1.0 + 1e-6) -> np.ndarray | None:
    """The tie band b_i = ``TIE_RTOL`` max(|max o_i|, |min o_i|) (times ``margin``: a run made with
    the band of another run's extrema of the same orbit, which may differ in the last bits, still
    covers its own), or None without finite extrema."""
    omax, omin = np.asarray(maxima, dtype=float), np.asarray(minima, dtype=float)
    if not (np.all(np.isfinite(omax)) and np.all(np.isfinite(omin))):
        return None
    return margin * TIE_RTOL * np.maximum(np.maximum(np.abs(omax), np.abs(omin)), 1e-300)


def _ext_sep(T: float) -> float:
    """Places closer than this in time are one place (``EXT_SEP``): a few ulps of kT."""
    return 16 * np.finfo(float).eps * T


def _settled(rt, values: dict, found_all: dict, left: list) -> tuple[dict, dict, list[int]]:
    """(values, found_all, left) without the outputs ``left`` (both of their extrema go to the grid)."""
    for i in set(left):
        for tag in ("max", "min"):
            found_all.pop((i, rt.output_names[i], tag), None)
            values.pop(f"{rt.output_names[i]}_{tag}", None)
            values.pop(f"{rt.output_names[i]}_t_{tag}", None)
    return values, found_all, sorted(set(left))


def _extremum_at_crossing(rt: PWAModel, run: ExactRun, i: int, sign: float, t: float, T: float) -> _Extremum | None:
    """The extremum (sign +1: maximum) of output i that the engine reached at the crossing of the
    base run ``run`` at about t, as the grid's candidates at a crossing have it: the state at the
    crossing and the region entered; a corner (``kink``) where σȯ goes from > 0 to < 0 across it,
    a smooth extremum where ȯ is zero to round-off on both sides (ȯ_i is the switching function
    itself, as the deflection of a damper switching on its rate).  None (the grid decides) where the
    output jumps there, or its rates are neither."""
    seg_t = np.asarray(run.seg_t, dtype=float)
    if seg_t.size < 2:
        return None
    k = int(np.argmin(np.abs(seg_t[1:] - t))) + 1
    if abs(seg_t[k] - t) > 1e-9 * T:
        return None
    tc, rb, ra = float(seg_t[k]), int(run.seg_r[k - 1]), int(run.seg_r[k])
    z = np.asarray(run.seg_z[k], dtype=float)
    ph = rt.phi(tc)
    dph = rt.Lambda @ ph
    side = {}
    for r in (rb, ra):
        L, K = rt.L[r, i], rt.K[r, i]
        f = rt.M[r] @ z + rt.N[r] @ ph
        size = float(np.abs(L) @ np.abs(z) + np.abs(K) @ np.abs(ph))
        # (the rate's terms before they cancel: ȯ = L (M z + N φ) + K ΩΛ φ)
        rate_size = float(
            np.abs(L) @ (np.abs(rt.M[r]) @ np.abs(z) + np.abs(rt.N[r]) @ np.abs(ph)) + np.abs(K) @ np.abs(dph)
        )
        side[r] = (float(L @ z + K @ ph), sign * float(L @ f + K @ dph), size, rate_size)
    (ob, db, sb, rsb), (oa, da, sa, rsa) = side[rb], side[ra]
    if abs(oa - ob) > OUTPUT_JUMP_RTOL * max(sa, sb, 1e-300):
        return None  # (a jump of the lift: one-sided extrema, the grid's)
    round_off = 1e3 * np.finfo(float).eps
    if abs(db) <= round_off * rsb and abs(da) <= round_off * rsa:
        kink = False
    elif db > 1e-8 * rsb and da < -1e-8 * rsa:
        kink = True
    else:
        return None
    return _Extremum(oa, tc, ra, kink, z.copy())


def orbit_values(
    model,
    omega: float,
    variant="auto",
    eps: float | None = None,
    values: Mapping[str, float] | None = None,
    *,
    system_file=None,
    order=1,
    n_periods: int = 1,
    z0=None,
    options: ShootingOptions | None = None,
) -> tuple[dict[str, float], PeriodicOrbit]:
    """The quantities of :class:`OrbitSensitivity` (``values``) of the orbit at the given
    parameters, without derivatives (for finite-difference checks and studies).

    The parameters are those of :func:`orbit_sensitivity` (without ``params``).

    Returns
    -------
    values : dict of str to float
    orbit : PeriodicOrbit
    """
    eps0, build = _builder(model, system_file, "orbit_values")
    eps = eps0 if eps is None else float(eps)
    if eps is None:
        raise ParameterError("orbit_values: give 'eps' (the system sets none)")
    m = build_model(build(eps, dict(values or {})), variant, order)
    rt = m.runtime(float(omega))
    options = options or ShootingOptions(tol=1e-12)
    k = int(n_periods)
    orbit = shoot(m, omega, z0, n_periods=k, options=options)
    T = k * rt.period
    try:  # (the orbit recorded, with the extrema's places)
        run = base_run(rt, T, orbit.z0, options, k, "orbit_values", extrema=(orbit.maxima, orbit.minima))
    except SlidingOrbitError as exc:
        from ._sliding import SlidingOrbit

        so = _sliding_orbit(SlidingOrbit, rt, T, orbit.z0, options, k, "orbit_values", [], str(exc))
        out, _ = so.extrema(RATE_ZERO_RTOL, TIE_RTOL)
        out["period"] = float(T)
        out["floquet_max_abs"] = float(np.abs(orbit.multipliers).max())
        return out, orbit
    out, _ = orbit_extrema(rt, run, T, k, orbit.z0, options.method, options.max_events_per_period * k, "orbit_values")
    out["period"] = float(T)
    out["floquet_max_abs"] = float(np.abs(orbit.multipliers).max())
    return out, with_run(orbit, run)


class SlidingOrbitError(DiscontinuousSensitivityError):
    """The orbit of a model with jump surfaces slides (raised by :func:`base_run`; the callers
    take the sliding orbit's path, :mod:`._sliding`, which names what it does not cover)."""


def _sliding_orbit(cls, rt, T, z0, options, k, who, derivs, where: str):
    """:class:`._sliding.SlidingOrbit` of the orbit, its refusals prefixed by where it slides."""
    kinds = [
        "omega"
        if isinstance(d, OmegaDerivative)
        else "complex"
        if isinstance(d, ComplexStepDerivative)
        else "richardson"
        for d in derivs
    ]
    try:
        return cls(rt, T, z0, options, k, who, derivs, kinds)
    except DiscontinuousSensitivityError as exc:
        raise DiscontinuousSensitivityError(f"{where}: {exc}") from None


def solve_sliding(so, orbit) -> None:
    """∂F/∂p, dz*/dp = (I − Φ)⁻¹ ∂F/∂p and the periodic sensitivities of a sliding orbit ``so``
    (:class:`._sliding.SlidingOrbit`), checked periodic."""
    dz = _solve_orbit_derivative(orbit, so.period_map_derivative())
    _check_periodic(so.periodic(dz), dz)


def _result(omega, variant, names, p0, values, derivatives, bad, dz, dF, orbit, notes) -> OrbitSensitivity:
    """The :class:`OrbitSensitivity` of an orbit, with dz*/dp and ∂F/∂p (n, P) split by parameter."""
    return OrbitSensitivity(
        omega=float(omega),
        variant=variant if isinstance(variant, str) else ",".join(variant),
        params=names,
        parameter_values=p0,
        values=values,
        derivatives=derivatives,
        not_differentiable=bad,
        orbit_derivative={p: dz[:, j].copy() for j, p in enumerate(names)},
        period_map_derivative={p: dF[:, j].copy() for j, p in enumerate(names)},
        orbit=orbit,
        notes=notes,
    )


def _quantity_derivatives(
    found_all: Mapping,
    derivative: Callable,
    monodromy_derivative: Callable,
    names,
    omega: float,
    T: float,
    orbit: PeriodicOrbit,
    values_out: dict,
    *,
    t_of: Callable,
    kink: Callable = lambda c: False,
    held: Callable = lambda c: False,
    kink_at: str = "t = {t:.12g}",
) -> tuple[dict[str, dict[str, float]], dict[str, str]]:
    """(derivatives {p: {name: value}}, bad {name: why not}) of the orbit's quantities, for a smooth
    or a sliding orbit: every output's extrema ``found_all`` ({(i, name, tag): candidates}) and their
    times, the period and ``floquet_max_abs`` (whose values go into ``values_out``).

    ``derivative(c, i)`` gives (d value (P,), d t* (P,), degenerate) of a candidate c, ``kink(c)``
    whether it sits at a kink of the output that ``derivative`` cannot follow (the sliding path's:
    the smooth paths follow a kink's crossing), ``t_of(c)`` its time and ``held(c)`` whether a sliding
    motion holds the output there (its time then has no derivative), ``kink_at`` where a kink is
    (formatted with its time t); ``monodromy_derivative()``
    gives dΦ/dp (P, n, n).  An extremum reached at several times has the value's derivative where
    their slopes agree, and no time derivative."""
    derivatives: dict[str, dict[str, float]] = {p: {} for p in names}
    bad: dict[str, str] = {}
    for (i, oname, tag), found in found_all.items():
        vname, tname = f"{oname}_{tag}", f"{oname}_t_{tag}"
        if any(kink(c) for c in found):
            bad[vname] = bad[tname] = (
                f"the {tag}imum of {oname} is at a kink of the output ({kink_at.format(t=t_of(found[0]))}): not "
                "differentiable here"
            )
            continue
        per = [derivative(c, i) for c in found]
        if len(found) > 1:
            d_val = np.array([d[0] for d in per])
            spread = np.max(np.abs(d_val - d_val[0]), axis=0)
            if np.any(spread > 1e-6 * np.maximum(np.abs(d_val[0]), 1e-12)):
                bad[vname] = f"the {tag}imum of {oname} is reached at {len(found)} times with different slopes"
            else:
                for j, p in enumerate(names):
                    derivatives[p][vname] = float(d_val[0, j])
            bad[tname] = f"the {tag}imum of {oname} is reached at {len(found)} times"
            continue
        dval, dt, degenerate = per[0]
        on_hold = bool(held(found[0]))
        for j, p in enumerate(names):
            derivatives[p][vname] = float(dval[j])
            if not degenerate and not on_hold:
                # (Ω: the fixed-phase formula, and t* = θ*/Ω, see OmegaDerivative)
                derivatives[p][tname] = float(dt[j]) - (t_of(found[0]) / omega if p in OMEGA_NAMES else 0.0)
        if on_hold:
            bad[tname] = (
                f"the {tag}imum of {oname} is reached on an interval (from t = {t_of(found[0]):.12g}, a sliding "
                "motion that holds the output constant): its time is not differentiable"
            )
        elif degenerate:
            bad[tname] = f"the {tag}imum of {oname} is degenerate (ö = 0 there): its time is not differentiable"
    values_out["period"] = float(T)
    for p in names:
        derivatives[p]["period"] = -float(T) / float(omega) if p in OMEGA_NAMES else 0.0
    mu_max, smooth = _floquet_max_abs(orbit)
    values_out["floquet_max_abs"] = mu_max
    if not smooth:
        bad["floquet_max_abs"] = "the largest Floquet multipliers are two of equal modulus (not a complex pair)"
    else:
        _, dmu = _multiplier_derivative(orbit.monodromy, monodromy_derivative())
        for j, p in enumerate(names):
            derivatives[p]["floquet_max_abs"] = float(dmu[j])
    return derivatives, bad


def _sliding_sensitivity(pb, orbit, derivs, options, T, omega, variant, rel_step, where) -> OrbitSensitivity:
    """:func:`orbit_sensitivity` of a sliding orbit (:mod:`._sliding`)."""
    from ._sliding import SlidingOrbit

    who = "orbit_sensitivity"
    rt, names = pb.rt, pb.names
    so = _sliding_orbit(SlidingOrbit, rt, T, orbit.z0, options, pb.k, who, derivs, where)
    Phi = so.monodromy()
    scale = max(1.0, float(np.max(np.abs(orbit.monodromy))))
    if float(np.max(np.abs(Phi - orbit.monodromy))) > 1e-9 * scale:
        raise ConvergenceError(
            f"{who}: the product of the segments' exponentials and saltations along the sliding orbit is not the "
            f"shooting's monodromy (difference {float(np.max(np.abs(Phi - orbit.monodromy))):.3g})"
        )
    for bd in so.bounds:
        if bd.kind != "exit" and abs(bd.rate) <= GRAZING_RTOL * max(1.0, float(np.max(np.abs(bd.jump)))):
            raise NotDifferentiableError(f"{who}: the orbit reaches surface {rt.surface_names[bd.j]} tangentially "
                                         f"at t = {bd.t:.12g}: not differentiable")  # fmt: skip
    solve_sliding(so, orbit)
    values_out, found_all = so.extrema(RATE_ZERO_RTOL, TIE_RTOL)
    derivatives, bad = _quantity_derivatives(
        found_all, so.extremum_derivative, lambda: so.monodromy_derivative()[1], names, float(omega), T, orbit,
        values_out, kink=lambda c: c[4], t_of=lambda c: c[1], held=lambda c: c[5],
    )  # fmt: skip
    notes = (
        "orbit and extrema: forward sensitivities along the sliding orbit's segments (regions and the affine "
        f"Filippov field), with the saltations at the crossings and sliding entries ({where})",
        derivative_note(derivs, rel_step),
        "floquet_max_abs: closed form, dμ = wᴴ (dΦ/dp) v / (wᴴ v), dΦ/dp with the saltation matrices' derivatives",
        "period: kT with T = 2π/Ω does not depend on the parameters",
    )
    return _result(omega, variant, names, pb.p0, values_out, derivatives, bad, so.dz, so.dF, orbit, notes)


def base_run(
    rt: PWAModel, T: float, z0: np.ndarray, options: ShootingOptions, k: int, who: str, extrema=None
) -> ExactRun:
    """The orbit over [0, kT] from z0, recorded, with the extrema of its outputs (one engine run);
    with ``extrema`` = (maxima, minima) of the orbit (the shooting's) also where the engine reached
    them, with the tie band (:func:`_tie_band`), so that :func:`orbit_extrema` needs no other run.

    A model with jump surfaces whose orbit slides (the kernel stops at a sliding onset) raises
    :class:`DiscontinuousSensitivityError`, naming the surface and the sliding intervals (from the
    Filippov layer's run of the orbit): the sensitivities of a sliding motion are not implemented."""
    max_events = options.max_events_per_period * k
    band = None if extrema is None else _tie_band(*extrema)
    run = run_exact(
        rt, 0.0, T, z0, options.method, max_events, False, True, who,
        extrema_from=0.0, ext_band=band, ext_sep=_ext_sep(T),
    )  # fmt: skip
    if run.status == 1 and np.count_nonzero(rt.jumps):
        from ..engine.filippov import run_filippov

        fr = run_filippov(rt, 0.0, T, np.asarray(z0, dtype=float), options.method, max_events, False, False, who)
        where = (
            "; ".join(
                f"on surface {rt.surface_names[int(j)]} between t = {a:.12g} and t = {b:.12g}"
                for a, b, j in fr.intervals
            )
            or f"from t = {run.t_end:.12g}"
        )
        raise SlidingOrbitError(f"the orbit of the model with jump surfaces slides ({where}, over [0, kT = {T:.12g}])")
    if run.status != 0:
        raise ConvergenceError(f"{who}: the orbit's run stopped at t = {run.t_end:.12g}: {run.message}")
    return run


def _check_grazing(rt: PWAModel, base_run: ExactRun, run2: ExactRun | None, q: int, m: int) -> None:
    """Raise :class:`NotDifferentiableError` for an orbit that grazes a switching surface: a logged
    grazing event, a crossing with ṡ_j ≈ 0, or a surface not crossed whose switching function's
    extremum over the orbit (outputs q..q+m-1 of ``run2``; None when every surface is crossed) is ≈ 0."""
    kinds = base_run.raw_events[3]
    t_ev, z_ev, s_ev = base_run.raw_events[0], base_run.raw_events[1], base_run.raw_events[2]
    if np.any(kinds == _KIND_GRAZING):
        g = int(np.flatnonzero(kinds == _KIND_GRAZING)[0])
        raise NotDifferentiableError(
            f"orbit_sensitivity: the orbit grazes surface {rt.surface_names[int(s_ev[g])]} at t = {t_ev[g]:.12g}: "
            "it is not differentiable in the parameters there"
        )
    cross = np.flatnonzero(kinds == _KIND_CROSSING)
    if cross.size:  # (ṡ_j at every crossing at once, in the region after it)
        jc, t, z = np.asarray(s_ev, dtype=np.int64)[cross], np.asarray(t_ev, dtype=float)[cross], z_ev[cross]
        r = np.asarray(base_run.raw_events[6], dtype=np.int64)[cross]
        ph = rt.phi(t)
        # (every crossing at once, in the region after it; a jump surface in the region before it too:
        # the normal rates of both sides must be away from zero, the one of the region entered at 0
        # is the boundary of the sliding set)
        rb = np.asarray(base_run.raw_events[5], dtype=np.int64)[cross]
        jump = np.asarray(rt.jumps, dtype=bool)[jc]
        e = np.concatenate([np.arange(cross.size), np.flatnonzero(jump)])
        r, jc, t, z, ph = np.concatenate([r, rb[jump]]), jc[e], t[e], z[e], ph[e]
        dph = ph @ rt.Lambda.T
        f = np.einsum("kij,kj->ki", rt.M[r], z) + np.einsum("kij,kj->ki", rt.N[r], ph)
        Sz, Sp = rt.S_z[jc], rt.S_phi[jc]
        rate = (Sz * f).sum(1) + (Sp * dph).sum(1)
        size = (np.abs(Sz) * np.abs(f)).sum(1) + (np.abs(Sp) * np.abs(dph)).sum(1)
        tangential = np.flatnonzero(np.abs(rate) <= GRAZING_RTOL * np.maximum(size, 1e-300))
        if tangential.size:
            g = int(tangential[np.argmin(e[tangential])])  # (the first such crossing)
            raise NotDifferentiableError(
                f"orbit_sensitivity: the orbit crosses surface {rt.surface_names[int(jc[g])]} tangentially at "
                f"t = {float(t[g]):.12g} (a grazing, or the edge of a sliding set on a jump surface): it is not "
                "differentiable in the parameters there"
            )
    if run2 is None:  # (every surface crossed: the checks above are the whole test)
        return
    smax, smin = run2.maxima[q : q + m], run2.minima[q : q + m]
    for j in range(m):
        if smax[j] < 0:
            gap = -smax[j]
        elif smin[j] > 0:
            gap = smin[j]
        else:
            continue  # (crossed: a watched crossing is checked above, an unwatched one changes no region)
        size = max(abs(smax[j]), abs(smin[j]), 1e-300)
        if gap <= GRAZING_RTOL * size:
            raise NotDifferentiableError(
                f"orbit_sensitivity: the orbit touches surface {rt.surface_names[j]} without crossing it (its switching "
                f"function reaches {smax[j] if smax[j] < 0 else smin[j]:.3g}): a grazing orbit, not differentiable"
            )


def _extremum_derivative(rt, aug, run2, derivs, c: _Extremum, i: int, n: int, P: int):
    """(d o_i(t*)/dp (P,), dt*/dp (P,), degenerate) at an interior extremum ``c`` of output i.

    d o/dp = L_r s + L'_r z + K'_r φ (the envelope: ȯ = 0 at t*), and
    dt*/dp = −(L_r ṡ + L'_r ż + K'_r ΩΛ φ) / ö with ṡ = M_r s + M'_r z + N'_r φ.
    """
    t = c.t
    i_seg = int(np.searchsorted(run2.seg_t, t, side="right") - 1)
    ra = int(run2.seg_r[i_seg])
    t_a = float(run2.seg_t[i_seg])
    W0 = np.concatenate([run2.seg_z[i_seg], aug.phi(t_a)])
    W = scipy.linalg.expm(aug.augmented(ra) * (t - t_a)) @ W0
    return _extremum_derivative_at(rt, derivs, c, i, W[:n], W[n : n * (1 + P)].reshape(P, n).T)


def _extremum_derivative_at(rt, derivs, c: _Extremum, i: int, z: np.ndarray, S: np.ndarray):
    """:func:`_extremum_derivative` given the state z (n,) and the sensitivities S (n, P) at the
    extremum's time."""
    t, r = c.t, c.region
    P = len(derivs)
    ph = rt.phi(t)
    lam = rt.Lambda
    dph = lam @ ph
    M, N, L, K = rt.M[r], rt.N[r], rt.L[r][i], rt.K[r][i]
    dz = M @ z + N @ ph
    ddz = M @ dz + N @ dph
    ddo = float(L @ ddz + K @ (lam @ dph))
    scale = float(np.abs(L) @ np.abs(ddz) + np.abs(K) @ np.abs(lam @ dph))
    dval = np.empty(P)
    dt = np.empty(P)
    for j, dv in enumerate(derivs):
        s = S[:, j]
        d = dv.rows(r, r + 1)
        dL, dK, dM, dN = d["L"][0][i], d["K"][0][i], d["M"][0], d["N"][0]
        dval[j] = L @ s + dL @ z + dK @ ph
        ds = M @ s + dM @ z + dN @ ph
        dt[j] = -(L @ ds + dL @ dz + dK @ dph) / ddo if ddo != 0 else math.nan
    degenerate = not (abs(ddo) > 1e-9 * max(scale, 1e-300))
    return dval, dt, degenerate


# ------------------------------------------------------------------------------------------------
# the monodromy along the orbit and the derivative of the Floquet multipliers (closed form)
# ------------------------------------------------------------------------------------------------
@dataclass
class _Segments:
    """The orbit's regions between crossings over [0, kT] and the crossings' data.

    Attributes
    ----------
    t : ndarray, shape (K + 1,)
        0, the crossing times τ_1 < … < τ_{K-1}, kT: segment i is [t_i, t_{i+1}] in region r_i.
    r : ndarray of int, shape (K,)
    z : ndarray, shape (K, n)
        The state at each segment's start.
    surface : ndarray of int, shape (K - 1,)
        The surface crossed at t_{i+1}.
    w : ndarray, shape (K - 1, n (1 + P))
        The augmented state (z, s_1, …, s_P) at each crossing (the total sensitivities).
    """

    t: np.ndarray
    r: np.ndarray
    z: np.ndarray
    surface: np.ndarray
    w: np.ndarray


def _boundary_crossings(run: ExactRun, inner: np.ndarray) -> np.ndarray:
    """The indices in ``run``'s event log of the crossings at the segment boundaries ``inner``
    (shape (k,)); every boundary must be a logged transversal crossing of a surface, else the
    region change is not differentiable (NotDifferentiableError)."""
    t_ev, kinds = run.raw_events[0], run.raw_events[3]
    cross = np.flatnonzero(kinds == _KIND_CROSSING)
    pos = np.searchsorted(t_ev[cross], inner)
    ok = (pos < cross.size) & (np.take(t_ev[cross], np.minimum(pos, max(cross.size - 1, 0)), mode="clip") == inner)
    if inner.size and (cross.size == 0 or not np.all(ok)):
        raise NotDifferentiableError(
            "orbit_sensitivity: the orbit changes region where no surface is crossed transversally: its "
            "monodromy is not differentiable there"
        )
    return cross[pos] if inner.size else np.zeros(0, np.int64)


def _segments(run2: ExactRun, T: float, n: int) -> _Segments:
    """The segments of the augmented run ``run2`` over [0, T] with their crossings (every segment
    boundary must be a logged crossing of a surface: else the region change is not a transversal
    crossing and nothing is differentiable)."""
    w_ev, s_ev = run2.raw_events[1], run2.raw_events[2]
    seg_t = np.asarray(run2.seg_t, dtype=float)
    e = _boundary_crossings(run2, seg_t[1:])
    return _Segments(
        t=np.append(seg_t, T),
        r=np.asarray(run2.seg_r, dtype=np.int64),
        z=np.asarray(run2.seg_z, dtype=float)[:, :n],
        surface=np.asarray(s_ev, dtype=np.int64)[e],
        w=np.asarray(w_ev, dtype=float)[e],
    )


def _crossing_time_derivatives(rt: PWAModel, seg: _Segments, derivs: Sequence[RuntimeDerivative]) -> np.ndarray:
    """dτ/dp at every crossing, shape (K - 1, P): τ' = −(S_z[j] s + S_z'[j] z + S_phi'[j] φ) / ṡ_j,
    from differentiating s_j(z(τ(p); p), τ(p); p) = 0 along the orbit (s the total sensitivity)."""
    n, P = rt.n_states, len(derivs)
    out = np.zeros((seg.surface.size, P))
    lam = rt.Lambda
    for c, j in enumerate(seg.surface):
        t = float(seg.t[c + 1])
        z, ph = seg.w[c, :n], rt.phi(t)
        r = int(seg.r[c])
        rate = float(rt.S_z[j] @ (rt.M[r] @ z + rt.N[r] @ ph) + rt.S_phi[j] @ (lam @ ph))
        for i, dv in enumerate(derivs):
            s = seg.w[c, n * (i + 1) : n * (i + 2)]
            out[c, i] = -(rt.S_z[j] @ s + dv.dS_z[j] @ z + dv.dS_phi[j] @ ph) / rate
    return out


def _monodromy_derivative(
    rt: PWAModel, seg: _Segments, derivs: Sequence[RuntimeDerivative], dtau: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(Φ, dΦ/dp) with Φ = E_K ⋯ E_1, E_i = expm(M_{r_i} Δt_i) (no saltation: the field is continuous).

    dE_i/dp is the Fréchet derivative of expm at M_{r_i} Δt_i in the direction
    M'_{r_i} Δt_i + M_{r_i} Δt'_i, Δt'_i = τ'_{i+1} − τ'_i (τ' = 0 at t = 0 and t = kT).

    Returns
    -------
    Phi : ndarray, shape (n, n)
    dPhi : ndarray, shape (P, n, n)
    """
    n, P, K = rt.n_states, len(derivs), seg.r.size
    dt = np.diff(seg.t)
    dtau_ext = np.zeros((K + 1, P))
    dtau_ext[1:K] = dtau
    ddt = np.diff(dtau_ext, axis=0)  # (K, P)
    Phi = np.eye(n)
    dPhi = np.zeros((P, n, n))
    for i in range(K):
        r = int(seg.r[i])
        A = rt.M[r] * dt[i]
        E = None
        dE = np.empty((P, n, n))
        for q, dv in enumerate(derivs):
            E, dE[q] = scipy.linalg.expm_frechet(A, dv.rows(r, r + 1)["M"][0] * dt[i] + rt.M[r] * ddt[i, q])
        if E is None:
            E = scipy.linalg.expm(A)
        dPhi = E @ dPhi + dE @ Phi
        Phi = E @ Phi
    return Phi, dPhi


class _Propagated:
    """The forward sensitivities along the base orbit's segments, from each region's exponential.

    Region r's sensitivity system is block triangular: on (s_1, …, s_P, z, φ) its matrix is

        H_r = [[M_r, …, 0, B_r,1], …, [0, …, M_r, B_r,P], [0, …, 0, G_r]],
        B_r,p = [M'_r,p, N'_r,p],  G_r = [[M_r, N_r], [0, ΩΛ]],

    and exp(H_r Δ) holds e^{M_r Δ}, e^{G_r Δ} and X_p = ∫₀^Δ e^{M_r (Δ−u)} B_r,p e^{G_r u} du (Van Loan), whose
    first n columns are the Fréchet derivative of exp at M_r Δ in the direction M'_r,p Δ.  One exponential
    per segment of the base run (the crossings are the base orbit's: the field is continuous, so the
    sensitivities do not jump) gives the particular solution over a segment, s ↦ e^{M_r Δ} s + X_p (z, φ)(t_a),
    the period map's ∂F/∂p, the periodic sensitivities at every crossing, and the monodromy's derivative.

    Parameters
    ----------
    rt : PWAModel
    run : ExactRun
        The base orbit over [0, kT] (recorded).
    T : float
        kT.
    derivs : sequence of RuntimeDerivative
    at : ndarray, shape (J,), optional
        Times inside [0, kT] whose exponentials from their segments' starts are taken in the same
        stacked pass (the smooth extrema's): ``at_seg`` (J,) and ``at_exponentials`` (E, X, Gz).
    """

    def __init__(self, rt: PWAModel, run: ExactRun, T: float, derivs: Sequence[RuntimeDerivative], at=None):
        rt.sync_regions()
        n, P = rt.n_states, len(derivs)
        self.rt, self.n, self.P, self.T = rt, n, P, T
        self.t = np.append(np.asarray(run.seg_t, dtype=float), T)
        self.r = np.asarray(run.seg_r, dtype=np.int64)
        self.z = np.asarray(run.seg_z, dtype=float)
        r_max = int(self.r.max()) + 1 if self.r.size else 0
        self.rows = [dv.rows(0, r_max) for dv in derivs]
        self.dS_z = [dv.dS_z for dv in derivs]
        self.dS_phi = [dv.dS_phi for dv in derivs]
        K = self.r.size
        self.Z = np.concatenate([self.z, rt.phi(self.t[:-1])], axis=1)  # (z, φ) at each segment's start
        self._H: dict[int, np.ndarray] = {}
        self._data = run.data  # (the engine's region data: the modal regions' eigen-decompositions)
        self._forcing_modes = _modal.forcing_modes(rt.omega, rt.n_harmonics)
        # (with the times ``at`` inside the orbit: their segments and exponentials from the segments' starts)
        at = np.zeros(0) if at is None else np.asarray(at, dtype=float)
        self.at_seg = np.clip(np.searchsorted(self.t, at, side="right") - 1, 0, K - 1)
        E, X, Gz = self.exponentials(np.concatenate([np.arange(K), self.at_seg]),
                                     np.concatenate([np.diff(self.t), at - self.t[self.at_seg]]))  # fmt: skip
        self.at_exponentials = (E[K:], X[K:], Gz[K:])
        E, X = E[:K], X[:K]
        self.E = E
        self.F = X[..., :n]  # (K, P, n, n): the Fréchet parts L(M Δ, M' Δ)
        self.J = np.einsum("kpim,km->kpi", X, self.Z)  # (K, P, n): the particular solutions over each segment
        self.salt = self._saltations(run)
        # the period map's ∂F/∂p: s(kT) from s(0) = 0
        d = np.zeros((n, P))
        for i in range(K):
            d = self.E[i] @ d + self.J[i].T
            got = self.salt.get(i)
            if got is not None:
                d = got.S @ d + got.c
        self.dF = d
        self.s_minus: np.ndarray | None = None

    def _saltations(self, run: ExactRun) -> dict[int, _Saltation]:
        """The saltations of the sensitivities at the crossings of jump surfaces, by the index i of
        the segment that ends there (see :class:`_Saltation`); none in a continuous model."""
        out = jump_saltations(self.rt, run, self.T)
        for sa in out.values():
            gp = np.array([dz[sa.j] @ sa.z + dp[sa.j] @ sa.phi for dz, dp in zip(self.dS_z, self.dS_phi)])
            sa.c = np.outer((sa.f_plus - sa.f_minus) / sa.rate, gp)
        return out

    def exponentials(self, seg: np.ndarray, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(e^{M τ} (J, n, n), X_p(τ) (J, P, n, n + nb), the z rows of e^{G τ} (J, n, n + nb)) in the
        regions of the segments ``seg`` (J,) over the times τ (J,): from the regions' modal form
        (:mod:`._modal`) where every one of them has one, else from one stacked exponential of the
        H_r τ (scipy takes each of the stack as alone)."""
        n, P, m = self.n, self.P, self.n + self.rt.n_basis
        regions = self.r[seg]
        B = np.zeros((seg.size, P, n, m))
        for q, d in enumerate(self.rows):
            B[:, q, :, :n], B[:, q, :, n:] = d["M"][regions], d["N"][regions]
        got = _modal.exponentials(self._data, *self._forcing_modes, regions, B, tau)
        if got is not None:
            return got
        E, X, Gz = np.empty((seg.size, n, n)), np.empty((seg.size, P, n, m)), np.empty((seg.size, n, m))
        Y = scipy.linalg.expm(np.stack([self.matrix(int(r)) * tt for r, tt in zip(regions, tau)]))
        E[:] = Y[:, :n, :n]
        for q in range(P):
            X[:, q] = Y[:, q * n : (q + 1) * n, P * n :]
        Gz[:] = Y[:, P * n : P * n + n, P * n :]
        return E, X, Gz

    def matrix(self, r: int) -> np.ndarray:
        """H_r (see the class), built once per region."""
        H = self._H.get(r)
        if H is None:
            rt, n, P = self.rt, self.n, self.P
            H = np.zeros((P * n + n + rt.n_basis,) * 2)
            for q, d in enumerate(self.rows):
                a = q * n
                H[a : a + n, a : a + n] = rt.M[r]
                H[a : a + n, P * n : P * n + n] = d["M"][r]
                H[a : a + n, P * n + n :] = d["N"][r]
            H[P * n :, P * n :] = rt.augmented(r)
            self._H[r] = H
        return H

    def periodic(self, dz: np.ndarray) -> np.ndarray:
        """The periodic sensitivities s(t_i) (K + 1, n, P) at the segments' starts (after the
        saltation at a jump surface) and s(kT), from s(0) = dz (n, P); their values at the segments'
        ends (before the saltation) are kept in ``s_minus`` (K, n, P)."""
        out = np.empty((self.r.size + 1, self.n, self.P))
        self.s_minus = np.empty((self.r.size, self.n, self.P))
        out[0] = dz
        for i in range(self.r.size):
            self.s_minus[i] = sm = self.E[i] @ out[i] + self.J[i].T
            got = self.salt.get(i)
            out[i + 1] = sm if got is None else got.S @ sm + got.c
        return out

    def at(self, t: float, s_seg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(z(t), s(t) (n, P)) inside the orbit, from the segment's start (``s_seg``: :meth:`periodic`)."""
        i = int(np.clip(np.searchsorted(self.t, t, side="right") - 1, 0, self.r.size - 1))
        E, X, Gz = self.exponentials(np.array([i]), np.array([t - self.t[i]]))
        return Gz[0] @ self.Z[i], E[0] @ s_seg[i] + (X[0] @ self.Z[i]).T

    def segments(self, run: ExactRun, s_seg: np.ndarray) -> _Segments:
        """The :class:`_Segments` of the base run with the sensitivities ``s_seg`` at the crossings."""
        n, P = self.n, self.P
        s_ev = run.raw_events[2]
        inner = self.t[1:-1]
        e = _boundary_crossings(run, inner)
        # (the sensitivities on the crossings' arriving side: before a saltation)
        s_cr = s_seg[1:-1] if self.s_minus is None else self.s_minus[:-1]
        w = np.concatenate([self.z[1:], s_cr.transpose(0, 2, 1).reshape(inner.size, n * P)], axis=1)
        return _Segments(t=self.t, r=self.r, z=self.z, surface=np.asarray(s_ev, dtype=np.int64)[e], w=w)

    def monodromy_derivative(self, dtau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(Φ, dΦ/dp (P, n, n)) with dE_i = L(M Δt_i, M' Δt_i) + Δt'_i M E_i (L(A, A c) = c A e^A),
        Δt'_i = τ'_{i+1} − τ'_i: as :func:`_monodromy_derivative`, from the segments' exponentials."""
        n, P, K = self.n, self.P, self.r.size
        dtau_ext = np.zeros((K + 1, P))
        dtau_ext[1:K] = dtau
        ddt = np.diff(dtau_ext, axis=0)
        Phi = np.eye(n)
        dPhi = np.zeros((P, n, n))
        for i in range(K):
            E = self.E[i]
            ME = self.rt.M[int(self.r[i])] @ E
            dE = self.F[i] + ddt[i][:, None, None] * ME[None]
            dPhi = E @ dPhi + dE @ Phi
            Phi = E @ Phi
            got = self.salt.get(i)
            if got is not None:
                assert self.s_minus is not None  # (periodic() ran)
                dS = got.derivative(self.rt, self.rows, self.dS_z, self.dS_phi, self.s_minus[i], dtau[i])
                dPhi = got.S @ dPhi + dS @ Phi
                Phi = got.S @ Phi
        return Phi, dPhi


def jump_saltations(rt: PWAModel, run: ExactRun, T: float) -> dict[int, _Saltation]:
    """The crossings of jump surfaces at the segment boundaries of the recorded run ``run`` over
    [0, T], by the index i of the segment that ends there, with their saltation matrices S (see
    :class:`_Saltation`; ``c`` left empty); none in a continuous model."""
    seg_t = np.append(np.asarray(run.seg_t, dtype=float), T)
    seg_r, seg_z = np.asarray(run.seg_r, dtype=np.int64), np.asarray(run.seg_z, dtype=float)
    if not np.count_nonzero(rt.jumps) or seg_r.size < 2:
        return {}
    n = rt.n_states
    e = _boundary_crossings(run, seg_t[1:-1])
    surf = np.asarray(run.raw_events[2], dtype=np.int64)[e]
    lam = rt.Lambda
    out: dict[int, _Saltation] = {}
    for i, j in enumerate(surf):
        j = int(j)
        if not rt.jumps[j]:
            continue
        t = float(seg_t[i + 1])
        z, ph = seg_z[i + 1], rt.phi(t)
        ra, rb = int(seg_r[i]), int(seg_r[i + 1])
        fm = rt.M[ra] @ z + rt.N[ra] @ ph
        fp = rt.M[rb] @ z + rt.N[rb] @ ph
        a = rt.S_z[j]
        rate = float(a @ fm + rt.S_phi[j] @ (lam @ ph))
        S = np.eye(n) + np.outer((fp - fm) / rate, a)
        out[i] = _Saltation(j, ra, rb, t, z, ph, fm, fp, rate, S, np.zeros((n, 0)))
    return out


@dataclass
class _Saltation:
    """The saltation of the sensitivities where the orbit crosses jump surface j at τ from region
    r⁻ into r⁺ (z continuous, the field jumps from f⁻ to f⁺).

    z(τ(p); p) is the same from both sides; differentiating, s⁺ + f⁺ τ' = s⁻ + f⁻ τ' with
    τ' = −(∇s_j · s⁻ + ∂s_j/∂p)/ṡ⁻_j (ṡ⁻_j = S_z[j] f⁻ + S_phi[j] ΩΛφ, ∂s_j/∂p = S_z'[j] z + S_phi'[j] φ):

        s⁺ = S s⁻ + (f⁺ − f⁻) ∂s_j/∂p / ṡ⁻_j,   S = I + (f⁺ − f⁻) S_z[j]ᵀ / ṡ⁻_j

    (S the saltation matrix of the monodromy).  ``c`` is the second term (n, P)."""

    j: int
    r_minus: int
    r_plus: int
    t: float
    z: np.ndarray
    phi: np.ndarray
    f_minus: np.ndarray
    f_plus: np.ndarray
    rate: float
    S: np.ndarray
    c: np.ndarray

    def derivative(self, rt: PWAModel, rows, dS_z, dS_phi, s_minus: np.ndarray, dtau: np.ndarray) -> np.ndarray:
        """dS/dp (P, n, n) along the orbit: S's entries are functions of (z(τ), φ(τ)) and of the
        arrays, so with the state's total derivative at the crossing ż_τ = s⁻ + f⁻ τ', φ' = ΩΛφ τ',

            df± = M± ż_τ + N± φ' + M'± z + N'± φ,   dṡ⁻ = S_z'[j] f⁻ + S_z[j] df⁻ + S_phi'[j] ΩΛφ + S_phi[j] ΩΛ φ',
            dS = ((df⁺ − df⁻) S_z[j]ᵀ + (f⁺ − f⁻) S_z'[j]ᵀ) / ṡ⁻ − (f⁺ − f⁻) S_z[j]ᵀ dṡ⁻ / ṡ⁻²."""
        j, a, b = self.j, self.r_minus, self.r_plus
        lam = rt.Lambda
        lph = lam @ self.phi
        jump = self.f_plus - self.f_minus
        sz = rt.S_z[j]
        out = np.empty((len(rows), sz.size, sz.size))
        for q, d in enumerate(rows):
            zt = s_minus[:, q] + self.f_minus * dtau[q]
            pt = lph * dtau[q]
            dfm = rt.M[a] @ zt + rt.N[a] @ pt + d["M"][a] @ self.z + d["N"][a] @ self.phi
            dfp = rt.M[b] @ zt + rt.N[b] @ pt + d["M"][b] @ self.z + d["N"][b] @ self.phi
            drate = dS_z[q][j] @ self.f_minus + sz @ dfm + dS_phi[q][j] @ lph + rt.S_phi[j] @ (lam @ pt)
            out[q] = (np.outer(dfp - dfm, sz) + np.outer(jump, dS_z[q][j])) / self.rate - np.outer(jump, sz) * (
                drate / self.rate**2
            )
        return out


def _multiplier_derivative(Phi: np.ndarray, dPhi: np.ndarray) -> tuple[float, np.ndarray]:
    """(|μ|max, d|μ|max/dp (P,)) for the largest-modulus eigenvalue μ of Φ (simple, or one of a
    complex pair): dμ = wᴴ dΦ v / (wᴴ v) with v, w its right and left eigenvectors, and
    d|μ| = Re(μ̄ dμ) / |μ|; wᴴ/(wᴴ v) is row k of V⁻¹ (V the right eigenvectors), one solve."""
    mu, V = np.linalg.eig(Phi)
    k = int(np.argmax(np.abs(mu)))
    e = np.zeros(mu.size)
    e[k] = 1.0
    u = np.linalg.solve(V.T, e)
    dmu = (dPhi @ V[:, k]) @ u
    a = abs(mu[k])
    return float(a), np.real(np.conj(mu[k]) * dmu) / a
