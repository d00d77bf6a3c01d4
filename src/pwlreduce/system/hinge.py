"""Slow–fast CPWL systems with several piecewise-linear elements, in hinge form.

With m elements the scaled field of Eq. (5) is continuous by construction:

    E ż = K(ε) z + Σ_j u_j(ε) max(0, n_jᵀ z + b_j) + r(t; ε, Ω),     E = diag(I_s, ε I_f).

Element j is active where s_j(z) = n_jᵀz + b_j ≥ 0.  A bilinear damper or spring (b = 0), a
unilateral support (b = the gap) and a clearance of gap δ (two parallel elements with offsets
±δ, :func:`clearance_elements`) are all of this form, and so is every :class:`CPWLSystem`
(K = K⁻, u nᵀ = K⁺ − K⁻: :meth:`HingeSystem.from_cpwl`).

In the region of sign pattern σ (bit j set where element j is active) the system is linear:

    E ż = (K + Σ_j σ_j u_j n_jᵀ) z + Σ_j σ_j u_j b_j + r(t),

and the constant term rides on the forcing's constant basis function φ_0 = 1, so the manifolds of
:mod:`pwlreduce.reduction.manifolds` apply per region unchanged (:meth:`HingeSystem.region`).  Only the
patterns that occur are regions: parallel elements exclude some (:attr:`HingeSystem.patterns`).

The normal form generalises Eq. (24): each class of parallel elements whose normal has fast
components gets its own fast coordinate ỹ_p = n_repᵀ z (:meth:`HingeSystem.normal_form`).
"""

from __future__ import annotations

import functools
import math
import warnings
import weakref
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from .._util import in_complex_step_build, is_complex, number_dtype, positive_float, real_or_complex
from ..errors import (
    DimensionError,
    ElementError,
    ModelSizeError,
    NonFiniteError,
    ParameterError,
)
from .cpwl import (
    MAX_ENTRY,
    CPWLSystem,
    LinearRegion,
    SlowFastNames,
    check_fast_block,
    normal_exponent,
    normal_form_rows,
    set_common_fields,
    state_matrix,
    warn_if_eps_large,
)
from .forcing import Forcing
from .polynomial import EpsPoly, as_eps_poly

__all__ = ["Element", "HingeSystem", "HingeNormalForm", "as_hinge", "clearance_elements", "MAX_ELEMENTS"]

#: at most this many elements (the sign patterns are enumerated)
MAX_ELEMENTS = 12
#: two normals are parallel when |cos| differs from 1 by less than this
PARALLEL_RTOL = 1e-12
#: a sign pattern is a region when its cell holds a ball of this radius relative to the offsets
REGION_RTOL = 1e-9
#: how many systems' sets of occurring sign patterns are remembered (keyed by their real normals and offsets)
PATTERN_CACHE_SIZE = 256
_PATTERN_CACHE: dict = {}


def _real_bytes(x) -> tuple:
    """(shape, bytes) of the real part of x, its trailing coefficients (the leading axes of a
    polynomial's coefficients: powers of ε, of Ω) dropped where their real part is zero (a complex
    step may add a coefficient whose real part is zero, as a complex delay's Ω term)."""
    r = np.real(np.asarray(x))
    for axis in range(min(r.ndim - 2, 2)):
        while r.shape[axis] > 1 and not np.take(r, -1, axis=axis).any():
            r = np.take(r, np.arange(r.shape[axis] - 1), axis=axis)
    return r.shape, np.ascontiguousarray(r).tobytes()


class RealPartDecisions:
    """Structural decisions of real builds, by the real parts of their system
    (:meth:`HingeSystem.real_key`) and what was decided, for the complex-step rebuilds at the
    same point (the sensitivities' :class:`~pwlreduce.sensitivity.ComplexStepDerivative`).

    Every decision of a reduction (the sign patterns, which pieces coincide, the lattice's groups,
    the runtime structure's surfaces and tables) is taken on real parts, so a rebuild at p + i h
    whose real parts are bit for bit those of the build at p takes the same ones: it takes them
    from here (the linear programs, deep checks and structure tables not repeated) instead of
    computing them again.  A rebuild whose real parts differ in a bit (a builder whose complex
    arithmetic rounds its real part otherwise) finds nothing and decides for itself.  Real builds
    store and never look up; the last ``size`` decisions are kept.
    """

    def __init__(self, size: int):
        self.size = int(size)
        self._got: dict = {}

    def get(self, system: HingeSystem, *what):
        """The decision ``what`` of a real build of the same real parts, in a complex step's
        rebuild; else None."""
        if not in_complex_step_build():
            return None
        return self._got.get((system.real_key(), *what))

    def put(self, system: HingeSystem, *what_and_value) -> None:
        """Remember a real build's decision (``*what, value``); nothing in a complex step's rebuild."""
        if in_complex_step_build() or self.size < 1:
            return
        *what, value = what_and_value
        key = (system.real_key(), *what)
        self._got.pop(key, None)
        while len(self._got) >= self.size:
            self._got.pop(next(iter(self._got)))
        self._got[key] = value


@dataclass(frozen=True, eq=False)
class Element:
    """One piecewise-linear element u(ε) max(0, nᵀz + b) of a hinge-form system.

    Parameters
    ----------
    name : str
    normal : array_like, shape (n,), or its ε-coefficients, shape (degree + 1, n)
        n(ε), in the system's state ordering (slow states first).  A normal that depends on ε
        (a bump stop on the deflection x1 − ε y1 in the paper's quarter-car coordinates) is given by
        its coefficients; in a :class:`HingeSystem` :attr:`normal` is its value at the system's ε
        (:meth:`at`), :attr:`normal_coef` keeps the coefficients.
    gain : array_like (n,), list of such ε-coefficients, or EpsPoly of shape (n, 1)
        u(ε), in the scaled form of Eq. (5) (fast rows give ε ẏ).
    offset : float
        b: the element is active where nᵀz + b ≥ 0 (a gap δ of a support: b = −δ).
    inert : bool
        A zero gain is allowed (refused otherwise): the element of a CPWLSystem whose two regions
        coincide (a linear system), which keeps its surface and its two regions.
    rescale : bool
        Normalise the normal (default): a normal whose largest entry at ε = 0 lies outside
        [1/16, 16] is multiplied by the power of two that brings that entry into [1, 2), and the
        offset with it, while the gain is divided by it (:func:`normal_exponent`).  The element
        u max(0, nᵀz + b) is the same function, bit for bit in floating point (a power of two
        scales exactly), and the region search, the event location and the normal form see
        normals of size about 1 whatever units the file was written in.  A normal inside the band
        (every shipped model's: unit normals) is kept as given.  False keeps it as given (the
        coordinates of :meth:`HingeSystem.normal_form`, whose scales refer to the given normals).
    """

    name: str
    normal: np.ndarray
    gain: EpsPoly
    offset: float = 0.0
    inert: bool = field(default=False, repr=False)
    rescale: bool = field(default=True, repr=False, compare=False)
    #: the normal's ε-coefficients, shape (degree + 1, n) (set by __post_init__ from ``normal``)
    normal_coef: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        check = not in_complex_step_build()  # (a complex step's rebuild: the real build passed the checks)
        if check:
            check_element_name(self.name, "Element")
        try:
            coef = np.array(self.normal, dtype=number_dtype(self.normal))
        except (TypeError, ValueError):
            raise ElementError(
                f"element {self.name!r}: 'normal' must be a vector of numbers, got {self.normal!r}"
            ) from None
        if coef.ndim not in (1, 2):
            raise ElementError(
                f"element {self.name!r}: 'normal' must be a vector (n,) or its ε-coefficients (degree + 1, n), "
                f"got shape {coef.shape}"
            )
        coef = coef.reshape(1 if coef.ndim == 1 else coef.shape[0], -1)
        if check and not np.all(np.isfinite(coef)):
            raise ElementError(f"element {self.name!r}: 'normal' has NaN or infinite entries")
        if check and not np.any(coef[0]):
            raise ElementError(
                f"element {self.name!r}: 'normal' is zero at ε = 0; expected a nonzero vector (its ε⁰ part "
                "decides where the element switches on the critical manifold)"
            )
        k = normal_exponent(coef[0]) if self.rescale else 0
        if k:
            coef = np.ldexp(coef, k)
        coef.setflags(write=False)
        object.__setattr__(self, "normal_coef", coef)
        nrm = np.array(coef[0])
        nrm.setflags(write=False)
        object.__setattr__(self, "normal", nrm)
        g = self.gain
        if not isinstance(g, EpsPoly):
            try:
                arr = np.asarray(g, dtype=number_dtype(g))
            except (TypeError, ValueError):
                raise ElementError(f"element {self.name!r}: 'gain' must be a vector of numbers, got {g!r}") from None
            if arr.ndim not in (1, 2):
                raise ElementError(
                    f"element {self.name!r}: 'gain' must be a vector (n,) or its ε-coefficients (degree + 1, n), "
                    f"got shape {arr.shape}"
                )
            g = EpsPoly(arr.reshape(1 if arr.ndim == 1 else arr.shape[0], -1, 1))
        g = as_eps_poly(g, f"gain of element {self.name!r}", (len(nrm), 1))
        if k:
            with np.errstate(over="ignore"):  # (an overflow is refused below)
                g = EpsPoly(np.ldexp(g.coef, -k))
        if check and (not np.all(np.isfinite(g.coef)) or np.any(np.abs(g.coef) > MAX_ENTRY)):
            scaled = " times the normal's largest entry" if k else ""
            raise ElementError(
                f"element {self.name!r}: 'gain' entries{scaled} must be finite and at most {MAX_ENTRY:g} in magnitude"
            )
        if check and not np.any(g.coef) and not self.inert:
            raise ElementError(f"element {self.name!r}: 'gain' is zero; the element would do nothing")
        object.__setattr__(self, "gain", g)
        try:
            b = complex(self.offset) if is_complex(self.offset) else float(self.offset)
        except (TypeError, ValueError):
            raise ElementError(f"element {self.name!r}: 'offset' must be a number, got {self.offset!r}") from None
        if k and np.isfinite(b):
            b = math.ldexp(b, k)
        if check and (not np.isfinite(b) or abs(b) > MAX_ENTRY):
            raise ElementError(
                f"element {self.name!r}: 'offset' must be finite and at most {MAX_ENTRY:g} times the normal's "
                f"largest entry in magnitude, got {self.offset!r}"
            )
        object.__setattr__(self, "offset", b)

    @property
    def normal0(self) -> np.ndarray:
        """The normal at ε = 0, shape (n,) (the normal itself unless it depends on ε)."""
        return self.normal_coef[0]

    @property
    def eps_dependent(self) -> bool:
        """Whether the normal depends on ε."""
        return self.normal_coef.shape[0] > 1 and bool(np.any(self.normal_coef[1:]))

    def at(self, eps: float) -> Element:
        """The element with :attr:`normal` evaluated at ε (itself if the normal does not depend on ε)."""
        if not self.eps_dependent:
            return self
        out = Element(self.name, self.normal_coef, self.gain, self.offset, self.inert, rescale=False)
        value = np.tensordot(
            real_or_complex(eps) ** np.arange(self.normal_coef.shape[0]), self.normal_coef, axes=(0, 0)
        )
        value.setflags(write=False)
        object.__setattr__(out, "normal", value)
        return out

    def switching(self, z) -> np.ndarray:
        """s(z) = nᵀz + b; z shape (n,) or (n_t, n)."""
        return np.asarray(z, dtype=float) @ self.normal + self.offset


def region_like(name: str) -> bool:
    """Whether an element name is made of '+' and '-' only, like a region label (``"+-"``)."""
    return bool(name) and not set(name) - {"+", "-"}


def check_element_name(name, owner: str) -> None:
    """Refuse an element name that is not a non-empty string or that looks like a region label.

    Raises
    ------
    ElementError
        "<owner>: element name '+-' looks like a region label …".
    """
    if not isinstance(name, str) or not name:
        raise ElementError(f"{owner}: 'name' must be a non-empty string, got {name!r}")
    if region_like(name):
        raise ElementError(
            f"{owner}: element name {name!r} looks like a region label (a label is one '+' or '-' per "
            "element, as in '+-'); give a name with a letter or a digit"
        )


def clearance_elements(name: str, normal, gain, gap: float) -> tuple[Element, Element]:
    """A symmetric clearance (dead zone) of half-width ``gap`` on s = nᵀz, as two hinges.

    The force u·(max(0, s − δ) − max(0, −s − δ)) vanishes for |s| < δ and grows with slope u
    outside; it is two elements with normals ±n, gains ±u and offset −δ.

    Parameters
    ----------
    name : str
        The elements are ``name+`` and ``name-``.
    normal : array_like, shape (n,)
    gain : array_like, shape (n,)
    gap : float
        δ > 0.
    """
    if is_complex(gap):  # (a builder's complex step in the gap)
        if not np.isfinite(gap) or np.real(gap) <= 0:
            raise ElementError(f"clearance {name!r}: 'gap' must be a finite number > 0, got {gap!r}")
    else:
        gap = positive_float(f"clearance {name!r}", "gap", gap)
    nrm = np.asarray(normal, dtype=number_dtype(normal))
    g = np.asarray(gain, dtype=number_dtype(gain))
    return Element(f"{name}+", nrm, g, -gap), Element(f"{name}-", -nrm, -g, -gap)  # type: ignore[arg-type]


@functools.lru_cache(maxsize=4096)
def _label(pattern: int, m: int) -> str:
    return "".join("+" if (pattern >> j) & 1 else "-" for j in range(m))


def hinge_parts(systems: Sequence[HingeSystem]) -> tuple[np.ndarray, np.ndarray]:
    """K's ε-coefficients (B, d, n, n) and every element's u_j(ε) n_j(ε)ᵀ (B, m, d, n, n), padded
    to one degree d, of each of B systems of one structure (the same states and elements)."""
    B, n, m = len(systems), systems[0].n_states, systems[0].n_elements
    dg = max(e.gain.coef.shape[0] for sy in systems for e in sy.elements)
    dn = max(e.normal_coef.shape[0] for sy in systems for e in sy.elements)
    # (the products' degree; zero rows where the largest degrees are other elements')
    deg = max(max(sy.K.coef.shape[0] for sy in systems), dg + dn - 1)
    K = [sy.K.coef for sy in systems]
    dtype = number_dtype(*K, *[a for sy in systems for e in sy.elements for a in (e.gain.coef, e.normal_coef)])
    base = np.zeros((B, deg, n, n), dtype=dtype)
    u = np.zeros((B, m, dg, n), dtype=dtype)
    nrm = np.zeros((B, m, dn, n), dtype=dtype)
    for i, sy in enumerate(systems):
        base[i, : K[i].shape[0]] = K[i]
        for j, e in enumerate(sy.elements):
            u[i, j, : e.gain.coef.shape[0]] = e.gain.coef[:, :, 0]
            nrm[i, j, : e.normal_coef.shape[0]] = e.normal_coef
    terms = np.zeros((B, m, deg, n, n), dtype=dtype)
    for a in range(dg):  # u(ε) n(ε)ᵀ: the product of the two polynomials
        for b in range(dn):
            terms[:, :, a + b] += u[:, :, a, :, None] * nrm[:, :, b, None, :]
    return base, terms


def region_matrices(systems: Sequence[HingeSystem], patterns: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
    """K_σ(ε) (B, R, n, n) and the constants c_σ(ε) = Σ_j σ_j u_j(ε) b_j (B, R, n) of the regions
    ``patterns`` (R,) of each of B systems of one structure (the same states and elements: a
    system and its complex-step rebuilds), each at its own ε, in one pass: the numbers of
    :meth:`HingeSystem.region_K` and :meth:`HingeSystem.region_forcing` without a LinearRegion per
    region (the full models' runtime arrays)."""
    if len(systems) == 1:  # (the parts a system keeps)
        b0, t0 = systems[0]._region_K_parts()
        base, terms = b0[None], t0[None]
    else:
        base, terms = hinge_parts(systems)
    B, m, deg, n = terms.shape[:4]
    pats = np.asarray(patterns, dtype=np.int64)
    eps = np.array([real_or_complex(sy.eps) for sy in systems])
    dtype = np.result_type(base.dtype, eps.dtype)
    coef = np.repeat(base[:, None], pats.size, axis=1).astype(dtype, copy=False)  # (B, R, d, n, n)
    for j in range(m):  # (added in element order, as region_K does)
        coef[:, (pats >> j) & 1 == 1] += terms[:, j, None]
    K = coef[:, :, 0].copy()
    for d in range(1, deg):  # (Σ_d ε^d K_d, the few powers of ε one by one)
        K += (eps**d)[:, None, None, None] * coef[:, :, d]
    offsets = np.array([[e.offset for e in sy.elements] for sy in systems])
    const = np.zeros((B, pats.size, n), dtype=np.result_type(K.dtype, offsets.dtype))
    for jo in np.flatnonzero(np.any(offsets != 0.0, axis=0)).tolist():
        u = np.stack([sy.elements[jo].gain(sy.eps)[:, 0] for sy in systems])  # (B, n)
        const[:, (pats >> jo) & 1 == 1] += (u * offsets[:, jo, None])[:, None]
    return K, const


class ElementNames:
    """The number and the names of a system's piecewise-linear elements (numeric or symbolic)."""

    elements: tuple

    @property
    def n_elements(self) -> int:
        return len(self.elements)

    @property
    def element_names(self) -> tuple[str, ...]:
        return tuple(e.name for e in self.elements)


@dataclass(frozen=True, eq=False)
class HingeSystem(SlowFastNames, ElementNames):
    """A slow–fast CPWL system with m piecewise-linear elements (see the module docstring).

    Parameters
    ----------
    n_slow : int
    K : EpsPoly or array_like, shape (n, n)
        The linear part in the scaled form of Eq. (5), slow states first.
    elements : sequence of Element
    forcing : Forcing
    eps : float
    state_names, params, name
        As for :class:`~pwlreduce.system.CPWLSystem`.
    """

    n_slow: int
    K: EpsPoly
    elements: tuple[Element, ...]
    forcing: Forcing
    eps: float
    state_names: tuple[str, ...] = ()
    params: Mapping[str, float] = field(default_factory=dict)
    name: str = "system"

    @property
    def patterns(self) -> tuple[int, ...]:
        """The sign patterns that occur (bit j set where element j is active), ascending."""
        return self._patterns  # type: ignore[attr-defined]

    def __post_init__(self):
        K = state_matrix("HingeSystem", "K", self.K, self.n_slow)
        n = K.shape[0]
        if not np.all(np.isfinite(K.coef)) or np.any(np.abs(K.coef) > MAX_ENTRY):
            raise NonFiniteError(f"HingeSystem: entries of 'K' must be finite and at most {MAX_ENTRY:g} in magnitude")
        object.__setattr__(self, "K", K)
        elements = tuple(self.elements)
        if not elements:
            raise ElementError("HingeSystem: 'elements' is empty; give at least one piecewise-linear element")
        if len(elements) > MAX_ELEMENTS:
            raise ModelSizeError(f"HingeSystem: at most {MAX_ELEMENTS} elements, got {len(elements)}")
        names = [e.name for e in elements]
        for e in elements:
            if not isinstance(e, Element):
                raise ElementError(
                    f"HingeSystem: 'elements' must hold pwlreduce.system.hinge.Element, got {type(e).__name__}"
                )
            if e.normal.shape != (n,):
                raise ElementError(f"element {e.name!r}: 'normal' must have {n} entries, got {e.normal.shape[0]}")
            if e.eps_dependent and np.any(e.normal0[self.n_slow :]) and np.any(e.normal_coef[1:, self.n_slow :]):
                raise ElementError(
                    f"element {e.name!r}: its normal's fast part depends on ε although it is not zero at ε = 0; "
                    "give an ε-independent fast part (an ε-dependent slow part, or a fast part that is O(ε), is "
                    "accepted)"
                )
            if e.gain.shape != (n, 1):
                raise ElementError(f"element {e.name!r}: 'gain' must have {n} entries, got {e.gain.shape[0]}")
        dup = sorted({x for x in names if names.count(x) > 1})
        if dup:
            raise ElementError(f"HingeSystem: element names must be unique; repeated: {', '.join(dup)}")
        elements = tuple(e.at(self.eps) for e in elements)  # ε-dependent normals: their value at ε
        object.__setattr__(self, "elements", elements)
        if not isinstance(self.forcing, Forcing):
            raise ParameterError("HingeSystem: 'forcing' must be a pwlreduce.Forcing")
        if self.forcing.n_states != n:
            raise DimensionError(f"HingeSystem: 'forcing' must act on {n} states, it acts on {self.forcing.n_states}")
        set_common_fields(self, "HingeSystem", n)
        object.__setattr__(self, "_patterns", self._occurring_patterns())
        if not in_complex_step_build():  # (a complex step's rebuild: the real build passed this check)
            self._check_fast_blocks()

    # -- construction -------------------------------------------------------------------------
    @classmethod
    def from_cpwl(cls, system: CPWLSystem) -> HingeSystem:
        """The one-element hinge form of a CPWLSystem: K = K⁻, u nᵀ = K⁺ − K⁻ (Appendix A)."""
        nrm = system.normal
        diff = system.K_plus - system.K_minus
        # K⁺ − K⁻ = u nᵀ at every power of ε (the continuity the system checked): u = (K⁺ − K⁻) n / |n|²
        u = np.einsum("kij,j->ki", diff.coef, nrm) / real_or_complex(nrm @ nrm)
        # (K⁺ = K⁻, a linear system: an element of zero gain keeps the surface and the two regions)
        gain = EpsPoly(u[:, :, None]) if np.any(u) else EpsPoly(np.zeros((1, len(nrm), 1)))
        with warnings.catch_warnings():  # the CPWLSystem has warned already (ε, repelling regions)
            warnings.simplefilter("ignore")
            return cls(
                system.n_slow,
                system.K_minus,
                (Element("h", nrm, gain, 0.0, inert=not np.any(u)),),
                system.forcing,
                system.eps,
                system.state_names,
                dict(system.params),
                system.name,
            )

    @classmethod
    def from_blocks(cls, A, B, C, D, elements: Sequence[Element], eps: float, forcing: Forcing | None = None, **kwargs):
        """Build from the blocks of the linear part (as :meth:`CPWLSystem.from_blocks`, one region)."""
        A0 = as_eps_poly(A, "A")
        s = A0.shape[0]
        D0 = as_eps_poly(D, "D")
        f = D0.shape[0]
        polys = [A0, as_eps_poly(B, "B", (s, f)), as_eps_poly(C, "C", (f, s)), D0]
        deg = max(p.degree for p in polys)
        K = np.zeros((deg + 1, s + f, s + f), dtype=number_dtype(*[p.coef for p in polys]))
        for k in range(deg + 1):
            K[k, :s, :s], K[k, :s, s:] = polys[0].term(k), polys[1].term(k)
            K[k, s:, :s], K[k, s:, s:] = polys[2].term(k), polys[3].term(k)
        return cls(
            s, EpsPoly(K), tuple(elements), forcing if forcing is not None else Forcing.zero(s + f), eps, **kwargs
        )

    def with_eps(self, eps: float) -> HingeSystem:
        """The same system at another ε."""
        return HingeSystem(
            self.n_slow, self.K, self.elements, self.forcing, eps, self.state_names, dict(self.params), self.name
        )

    # -- shapes -------------------------------------------------------------------------------
    @property
    def n_states(self) -> int:
        return self.K.shape[0]

    def label(self, pattern: int) -> str:
        """``"+-"``: character j is + where element j is active."""
        return _label(int(pattern), self.n_elements)

    def pattern(self, key) -> int:
        """The sign pattern of a label (``"+-"``) or an int; it must occur."""
        m = self.n_elements
        if isinstance(key, str):
            if len(key) != m or set(key) - {"+", "-"}:
                raise ParameterError(
                    f"argument 'region' must be a pattern of {m} characters '+' or '-' (one per element: "
                    f"{', '.join(self.element_names)}), got {key!r}"
                )
            pat = sum(1 << j for j, c in enumerate(key) if c == "+")
        elif isinstance(key, (int, np.integer)) and not isinstance(key, bool):
            pat = int(key)
        else:
            raise ParameterError(f"argument 'region' must be a pattern like {'+' * m!r} or an int, got {key!r}")
        if pat not in self.patterns:
            raise ParameterError(
                f"region {self.label(pat)!r} does not occur (the elements' half-spaces do not intersect); "
                f"the regions are {', '.join(self.label(p) for p in self.patterns)}"
            )
        return pat

    # -- regions ------------------------------------------------------------------------------
    def region_K(self, pattern: int) -> EpsPoly:
        """K + Σ_j σ_j u_j n_jᵀ, shape (n, n) in ε."""
        base, terms = self._region_K_parts()
        c = base.copy()
        for j, term in enumerate(terms):
            if (pattern >> j) & 1:
                c += term
        return EpsPoly(c)

    def _region_K_parts(self) -> tuple[np.ndarray, np.ndarray]:
        """K's coefficients (d, n, n) and every element's u_j(ε) n_j(ε)ᵀ (m, d, n, n), padded to one degree (computed once:
        :meth:`region_K` of 4096 regions then adds, instead of forming outer products)."""
        got = self._regions.get("region_K_parts")  # type: ignore[attr-defined]
        if got is not None:
            return got
        base, terms = hinge_parts([self])
        got = self._regions["region_K_parts"] = (base[0], terms[0])  # type: ignore[attr-defined]
        return got

    def region_forcing(self, pattern: int) -> Forcing:
        """r(t) plus the region's constant Σ_j σ_j u_j(ε) b_j on φ_0 = 1."""
        active = [e for j, e in enumerate(self.elements) if (pattern >> j) & 1 and e.offset != 0.0]
        if not active:
            return self.forcing
        deg = max(e.gain.degree for e in active)
        const = np.zeros(
            (deg + 1, self.n_states), dtype=number_dtype(*[e.gain.coef for e in active], *[e.offset for e in active])
        )
        for e in active:
            const[: e.gain.degree + 1] += e.gain.coef[:, :, 0] * e.offset
        return self.forcing.with_constant(const)

    def region(self, key) -> LinearRegion:
        """The linear system of one region (a label like ``"+-"`` or a pattern int)."""
        pat = self.pattern(key)
        got = self._regions.get(pat)  # type: ignore[attr-defined]
        if got is None:
            got = LinearRegion(self.n_slow, self.region_K(pat), self.region_forcing(pat), self.eps, self.label(pat))
            self._regions[pat] = got  # type: ignore[attr-defined]
        return got

    def row_scale(self) -> np.ndarray:
        """E⁻¹ as a row scale, shape (n,): 1 on the slow rows, 1/ε on the fast ones (ż = E⁻¹ K z)."""
        scale = np.ones(self.n_states, dtype=number_dtype(self.eps))
        scale[self.n_slow :] = 1.0 / self.eps
        return scale

    def first_order_matrices(self, pattern: int, omega: float) -> tuple[np.ndarray, np.ndarray]:
        """ż = M z + N φ(t) of one region at the system's ε: M (n, n), N (n, 1 + 2K)."""
        reg = self.region(pattern)
        scale = self.row_scale()
        return reg.K(self.eps) * scale[:, None], reg.forcing.matrix(self.eps, omega) * scale[:, None]

    def switching_values(self, z) -> np.ndarray:
        """s_j(z), shape (m,) or (n_t, m)."""
        z = np.asarray(z, dtype=float)
        return z @ np.array([e.normal for e in self.elements]).T + np.array([e.offset for e in self.elements])

    def _occurring_patterns(self) -> tuple[int, ...]:
        """The sign patterns whose open cell {σ_j s_j(z) > 0} is non-empty.

        Scale-free: each row (n_j, b_j) is divided by |n_j|, so that σ_j s_j ≥ τ says the ball of
        radius τ lies on side σ_j, and the states by the largest |b_j|/|n_j| (at least 1), so that
        the LP's data are of size 1; a cell is a region when it holds a ball of radius
        :data:`REGION_RTOL` in those units.

        Raises
        ------
        ElementError
            When no pattern has a cell (possible only in floating point: the offsets too large for
            the cells to be told apart).
        """
        m = self.n_elements
        # (which cells are non-empty is decided on the real parts: a complex step does not change it)
        Nm = np.real(np.array([e.normal for e in self.elements]))
        b = np.real(np.array([e.offset for e in self.elements]))
        # (a pure function of the real normals and offsets: a real build's result is remembered, and a
        # complex step's build, whose real parts are those of a real build, takes it instead of the
        # rank test and the LPs)
        key = (Nm.shape, Nm.tobytes(), b.tobytes())
        if in_complex_step_build():
            got = _PATTERN_CACHE.get(key)
            if got is not None:
                return got
        if np.linalg.matrix_rank(Nm) == m:  # independent normals: every pattern occurs
            got = tuple(range(1 << m))
        else:
            got = _PATTERN_CACHE.get(key) if self._complex() else None
            if got is None:
                got = self._cells(Nm, b)
        if len(_PATTERN_CACHE) >= PATTERN_CACHE_SIZE and key not in _PATTERN_CACHE:
            _PATTERN_CACHE.pop(next(iter(_PATTERN_CACHE)))
        _PATTERN_CACHE[key] = got
        return got

    def real_key(self) -> tuple:
        """The real parts of every number of the system (its ε, K, elements and forcing), as bytes:
        equal for a real build and a complex step's rebuild at its point (whose builder keeps the
        real parts those of the real build): the key of :class:`RealPartDecisions`."""
        got = self._regions.get("real_key")  # type: ignore[attr-defined]
        if got is None:
            parts = [np.real(self.eps), self.n_slow, self.K.coef, self.forcing.coef]
            parts += [x for tau, c in self.forcing.delayed for x in (tau, c)]
            parts += [x for e in self.elements for x in (e.normal_coef, e.gain.coef, e.offset)]
            got = tuple(_real_bytes(x) for x in parts)
            self._regions["real_key"] = got  # type: ignore[attr-defined]
        return got

    def _complex(self) -> bool:
        """Whether any array of the system is complex (a builder's complex step)."""
        arrays = [self.K.coef, self.forcing.coef, *(c for _, c in self.forcing.delayed)]
        arrays += [x for e in self.elements for x in (e.normal, e.offset, getattr(e.gain, "coef", e.gain))]
        return any(is_complex(x) for x in arrays)

    def _cells(self, Nm: np.ndarray, b: np.ndarray) -> tuple[int, ...]:
        """The patterns whose cell holds a ball of radius :data:`REGION_RTOL` (one LP each), for the
        real normals ``Nm`` (m, n) and offsets ``b`` (m,) (see :meth:`_occurring_patterns`)."""
        from scipy.optimize import linprog  # only for parallel or dependent normals

        m = Nm.shape[0]
        n = self.n_states
        size = np.linalg.norm(Nm, axis=1)
        Nm, b = Nm / size[:, None], b / size
        scale = max(1.0, float(np.max(np.abs(b))))
        b = b / scale  # (the states in units of the largest offset: z = scale·z')
        out = []
        for pat in range(1 << m):
            sg = np.array([1.0 if (pat >> j) & 1 else -1.0 for j in range(m)])
            # maximise τ subject to σ_j (n_jᵀ z' + b_j) ≥ τ, τ ≤ 1
            A_ub = np.hstack([-sg[:, None] * Nm, np.ones((m, 1))])
            res = linprog(
                np.r_[np.zeros(n), -1.0],
                A_ub=A_ub,
                b_ub=sg * b,
                bounds=[(None, None)] * n + [(None, 1.0)],
                method="highs",
            )
            if res.status == 0 and -res.fun > REGION_RTOL:
                out.append(pat)
        if not out:
            raise ElementError(
                f"HingeSystem: no region found: no sign pattern of the elements {', '.join(self.element_names)} has "
                f"a cell of width above {REGION_RTOL:g} times the largest offset ({scale:.3g} times the normal's "
                "length), which happens only when floating point cannot tell the cells apart; give offsets of a "
                "moderate size (rescale the states, or the parameters, of the system)"
            )
        return tuple(out)

    # -- validation ---------------------------------------------------------------------------
    def _check_fast_blocks(self) -> None:
        warn_if_eps_large(self.eps)
        for pat in self.patterns:
            D0 = self.region_K(pat).term(0)[self.n_slow :, self.n_slow :]
            active = [e.name for j, e in enumerate(self.elements) if (pat >> j) & 1]
            where = f"region {self.label(pat)} (active elements: {', '.join(active) or 'none'})"
            check_fast_block(D0, "HingeSystem", "the fast block D", where)

    def attracting(self) -> bool:
        """Whether every region's critical manifold attracts (D at ε = 0 Hurwitz)."""
        return not self.repelling_regions()

    def repelling_regions(self) -> dict[str, np.ndarray]:
        """The regions whose critical manifold does not attract: {label: eigenvalues of D at ε = 0}
        for those with an eigenvalue of real part ≥ 0 (empty when every region attracts)."""
        s = self.n_slow
        out = {}
        for p in self.patterns:
            ev = np.linalg.eigvals(self.region_K(p).term(0)[s:, s:])
            if np.any(ev.real >= 0):
                out[self.label(p)] = ev
        return out

    # -- normal form --------------------------------------------------------------------------
    def parallel_classes(self) -> tuple[tuple[int, ...], ...]:
        """Groups of elements with parallel normals (first element of each group its representative)."""
        classes: list[list[int]] = []
        for j, e in enumerate(self.elements):
            for cl in classes:
                r = self.elements[cl[0]].normal
                cos = abs(r @ e.normal) / (np.linalg.norm(r) * np.linalg.norm(e.normal))
                if abs(cos - 1.0) <= PARALLEL_RTOL:
                    cl.append(j)
                    break
            else:
                classes.append([j])
        return tuple(tuple(c) for c in classes)

    def normal_form(self) -> HingeNormalForm:
        """Coordinates in which each class of parallel elements with fast components switches on one
        fast state ỹ_p = n_repᵀ z (Eq. 24 per class); elements on slow states keep their normals."""
        got = self._regions.get("normal_form")  # type: ignore[attr-defined]
        if got is not None:
            return got
        s, n = self.n_slow, self.n_states
        T = np.eye(n, dtype=number_dtype(*[e.normal for e in self.elements]))
        pivot_of_class: list[int | None] = []
        used: set[int] = set()
        for cl in self.parallel_classes():
            rep = self.elements[cl[0]].normal
            ny = np.abs(self.elements[cl[0]].normal0[s:])  # a fast part of order ε: an element of the slow states
            if np.max(ny) <= 1e-12 * np.max(np.abs(rep)):
                pivot_of_class.append(None)
                continue
            order = [int(i) for i in np.argsort(-ny, kind="stable") if ny[i] > 1e-12 * np.max(np.abs(rep))]
            free = [i for i in order if i not in used]
            if not free:
                names = ", ".join(self.elements[j].name for j in cl)
                raise ElementError(
                    f"HingeSystem.normal_form: the fast parts of the normals of element(s) {names} depend on those of "
                    "other elements (more independent switching directions than fast states they touch); such systems "
                    "are not supported"
                )
            p = free[0]
            used.add(p)
            T[s + p] = rep
            pivot_of_class.append(p)
        if np.linalg.cond(T) > 1e12:
            raise ElementError(
                "HingeSystem.normal_form: the fast parts of the elements' normals are (nearly) linearly dependent; "
                "give elements whose switching directions are independent on the fast states"
            )
        T_inv = np.linalg.inv(T)
        S0, S1 = normal_form_rows(s, T)
        new_names = list(self.state_names)
        scale_of: list = [1.0] * self.n_elements
        pivot_of: list[int | None] = [None] * self.n_elements
        for cl, piv in zip(self.parallel_classes(), pivot_of_class):
            rep = self.elements[cl[0]].normal
            for j in cl:
                scale_of[j] = real_or_complex(self.elements[j].normal @ rep / (rep @ rep))
                pivot_of[j] = piv
            if piv is not None and not np.array_equal(T[s + piv], np.eye(n)[s + piv]):
                new_names[s + piv] = f"h({new_names[s + piv]})"

        def transformed(j: int, e: Element) -> np.ndarray:
            """The normal's coefficients in the new coordinates; an element of the slow states keeps no
            round-off in its fast part (only an ε-dependent fast part, which it may have)."""
            coef = e.normal_coef @ T_inv
            if pivot_of[j] is None:
                tiny = np.abs(coef[:, s:]) <= 1e-12 * np.max(np.abs(coef))
                coef[:, s:][tiny] = 0.0
            return coef

        elements = tuple(
            Element(e.name, transformed(j, e), e.gain.premultiply([S0, S1]), e.offset, e.inert, rescale=False)
            for j, e in enumerate(self.elements)
        )
        with warnings.catch_warnings():  # the user's system has warned already
            warnings.simplefilter("ignore")
            system = HingeSystem(
                s,
                self.K.premultiply([S0, S1]).postmultiply(T_inv),
                elements,
                self.forcing.transformed([S0, S1]),
                self.eps,
                tuple(new_names),
                dict(self.params),
                self.name,
            )
        got = HingeNormalForm(self, system, T, tuple(pivot_of), tuple(scale_of))
        self._regions["normal_form"] = got  # type: ignore[attr-defined]
        return got


@dataclass(frozen=True, eq=False)
class HingeNormalForm:
    """A hinge system in the coordinates of :meth:`HingeSystem.normal_form`.

    Attributes
    ----------
    original, system : HingeSystem
        The user's system and the transformed one (z_normal = T z_user).
    T : ndarray, shape (n, n)
    pivots : tuple of (int or None)
        Per element, the fast index p of its class's coordinate ỹ_p (None: the element switches on
        slow states only).
    scales : tuple of float
        Per element, c_j with n_j = c_j n_rep: its switching value is c_j ỹ_p + b_j.
    """

    original: HingeSystem
    system: HingeSystem
    T: np.ndarray
    pivots: tuple[int | None, ...]
    scales: tuple[float, ...]

    @property
    def T_inv(self) -> np.ndarray:
        return np.linalg.inv(self.T)


#: the hinge form of each CPWLSystem converted (the system's own, as long as it lives)
_HINGE_FORMS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def as_hinge(system, name: str = "system") -> HingeSystem:
    """The hinge form every model is built on: a HingeSystem as it is, a CPWLSystem converted
    once (:meth:`HingeSystem.from_cpwl`: one element named ``h``, K = K⁻, u nᵀ = K⁺ − K⁻).

    Raises
    ------
    ParameterError
        ``system`` (named ``name`` in the message) is neither.
    """
    if isinstance(system, HingeSystem):
        return system
    if isinstance(system, CPWLSystem):
        got = _HINGE_FORMS.get(system)
        if got is None:
            got = _HINGE_FORMS[system] = HingeSystem.from_cpwl(system)
        return got
    raise ParameterError(
        f"argument {name!r} must be a CPWLSystem or a HingeSystem (pwlreduce.system, pwlreduce.system.hinge), "
        f"got {type(system).__name__}"
    )
