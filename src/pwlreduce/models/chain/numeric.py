"""The chain's parameters, its state layout and its numeric system (the model is in :mod:`pwlreduce.models.chain`).

The blocks are assembled as numpy ε-polynomials by one vectorised routine, O(n²) memory;
:func:`chain_physical` gives the second-order matrices for cross-checks.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from ...errors import ParameterError
from ...system.cpwl import CPWLSystem
from ...system.forcing import Forcing
from ...system.hinge import Element, HingeSystem
from ...system.polynomial import EpsPoly

__all__ = [
    "NONLINEARITIES",
    "CHAIN_DEFAULTS",
    "CHAIN_PARAMETERS",
    "ChainParameters",
    "ChainLayout",
    "chain",
    "chain_from_values",
    "chain_parameters",
    "chain_layout",
    "chain_physical",
]

#: the piecewise-linear element of a chain
NONLINEARITIES = ("damper", "spring")

#: default values (``at=None``: wheel 1 for the damper, link 1 — or the frame link 0 when
#: ``n_slow == 1`` — for the spring).  m, k, c_plus, c_minus, R are the quarter car's (42);
#: c, k_plus, k_minus those of Sect. 5 (59).
CHAIN_DEFAULTS: Mapping[str, Any] = {
    "n_slow": 2,
    "n_fast": 2,
    "m": 1.0,
    "k": 1.0,
    "c": 0.1,
    "c_plus": 0.1,
    "c_minus": 0.5,
    "k_plus": 1.0,
    "k_minus": 2.0,
    "R": 1.0,
    "nonlinearity": "damper",
    "at": None,
    "n_elements": 1,
}
#: names accepted by :func:`chain` and ``--set``
CHAIN_PARAMETERS = tuple(CHAIN_DEFAULTS)
#: the numeric (physical) parameters, i.e. the ones a symbolic chain keeps as symbols
_PHYSICAL = ("m", "k", "c", "c_plus", "c_minus", "k_plus", "k_minus", "R")

#: default ε of the registered model (that of the quarter car's FRCs, Fig. 7)
CHAIN_EPS = 0.1


# -- parameters ----------------------------------------------------------------------------------
def _integer(name: str, value, low: int, high: int | None = None) -> int:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"chain: argument '{name}' must be an integer, got {value!r}") from None
    if isinstance(value, bool) or not math.isfinite(number) or not number.is_integer():
        raise ParameterError(f"chain: argument '{name}' must be an integer, got {value!r}")
    n = int(number)
    if n < low or (high is not None and n > high):
        rng = f"≥ {low}" if high is None else f"in {low}..{high}"
        raise ParameterError(f"chain: argument '{name}' must be an integer {rng}, got {n}")
    return n


def _number(name: str, value, positive: bool = False, nonnegative: bool = False) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"chain: argument '{name}' must be a number, got {value!r}") from None
    if isinstance(value, bool) or not math.isfinite(number):
        raise ParameterError(f"chain: argument '{name}' must be a finite number, got {value!r}")
    if positive and not number > 0:
        raise ParameterError(f"chain: argument '{name}' must be > 0, got {number:g}")
    if nonnegative and number < 0:
        raise ParameterError(f"chain: argument '{name}' must be ≥ 0, got {number:g}")
    return number


@dataclass(frozen=True)
class ChainParameters:
    """Validated parameters of a chain (see the module docstring for their meaning).

    Build with :func:`chain_parameters`; ``at`` is resolved (never None).
    """

    n_slow: int
    n_fast: int
    m: float
    k: float
    c: float
    c_plus: float
    c_minus: float
    k_plus: float
    k_minus: float
    R: float
    nonlinearity: str
    at: int
    n_elements: int = 1

    @property
    def places(self) -> tuple[int, ...]:
        """The wheels (damper) or links (spring) of the elements: at, at + 1, …, at + n_elements − 1."""
        return tuple(range(self.at, self.at + self.n_elements))

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)

    def numeric(self) -> dict[str, float]:
        """Every parameter as a float (``nonlinearity`` as its index in :data:`NONLINEARITIES`), for
        :attr:`CPWLSystem.params`."""
        out = {key: float(v) for key, v in asdict(self).items() if key != "nonlinearity"}
        out["nonlinearity"] = float(NONLINEARITIES.index(self.nonlinearity))
        if self.n_elements == 1:  # one element: the parameters of the one-element chain, unchanged
            del out["n_elements"]
        return out


def chain_parameters(values: Mapping[str, Any] | None = None, **kwargs) -> ChainParameters:
    """Defaults (:data:`CHAIN_DEFAULTS`) overridden by ``values`` and ``kwargs``, validated.

    Raises
    ------
    ParameterError
        For an unknown name (the message lists the valid ones) or a value out of range (the
        message names the argument).
    """
    given = dict(values or {})
    given.update(kwargs)
    unknown = [key for key in given if key not in CHAIN_DEFAULTS]
    if unknown:
        hint = ""
        if any(key in ("eps", "epsilon") for key in unknown):
            hint = " (ε is not a model parameter: pass it as argument 'eps')"
        raise ParameterError(
            f"unknown parameter(s) {', '.join(map(repr, unknown))} for model 'chain'{hint}; "
            f"valid parameters: {', '.join(CHAIN_PARAMETERS)}"
        )
    v = {**CHAIN_DEFAULTS, **given}
    n_slow = _integer("n_slow", v["n_slow"], 1)
    n_fast = _integer("n_fast", v["n_fast"], 1)
    if n_fast > n_slow:
        raise ParameterError(
            f"chain: argument 'n_fast' must be ≤ n_slow = {n_slow} (one wheel under each body at most), got {n_fast}"
        )
    nonlin = v["nonlinearity"]
    if isinstance(nonlin, (int, float)) and not isinstance(nonlin, bool) and float(nonlin) in (0.0, 1.0):
        nonlin = NONLINEARITIES[int(nonlin)]  # the code stored in CPWLSystem.params
    if not isinstance(nonlin, str) or nonlin.strip().lower() not in NONLINEARITIES:
        raise ParameterError(
            f"chain: argument 'nonlinearity' must be one of {', '.join(map(repr, NONLINEARITIES))}, got {nonlin!r}"
        )
    nonlin = nonlin.strip().lower()
    if nonlin == "damper":
        at = 1 if v["at"] is None else _integer("at", v["at"], 1, n_fast)
    else:
        at = (1 if n_slow >= 2 else 0) if v["at"] is None else _integer("at", v["at"], 0, n_slow - 1)
    n_el = _integer("n_elements", v["n_elements"], 1)
    last = n_fast if nonlin == "damper" else n_slow - 1
    if at + n_el - 1 > last:
        where = (
            f"wheels {at}..{at + n_el - 1} of {n_fast}"
            if nonlin == "damper"
            else (f"links {at}..{at + n_el - 1} (0 = frame, the last link is {n_slow - 1})")
        )
        raise ParameterError(
            f"chain: argument 'n_elements' = {n_el} bilinear {nonlin}s from at = {at} would need {where}; "
            f"at most {last - at + 1} fit"
        )
    return ChainParameters(
        n_slow=n_slow,
        n_fast=n_fast,
        m=_number("m", v["m"], positive=True),
        k=_number("k", v["k"], positive=True),
        c=_number("c", v["c"], nonnegative=True),
        c_plus=_number("c_plus", v["c_plus"], nonnegative=True),
        c_minus=_number("c_minus", v["c_minus"], nonnegative=True),
        k_plus=_number("k_plus", v["k_plus"], nonnegative=True),
        k_minus=_number("k_minus", v["k_minus"], nonnegative=True),
        R=_number("R", v["R"]),
        nonlinearity=nonlin,
        at=at,
        n_elements=n_el,
    )


# -- layout ----------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ChainLayout:
    """Where each body and wheel lives in the state vector (0-based indices).

    Attributes
    ----------
    n_slow, n_fast : int
        Bodies and wheels (degrees of freedom).
    wheel_body : tuple of int
        1-based body under which each wheel sits.
    """

    n_slow: int
    n_fast: int
    wheel_body: tuple[int, ...]

    @property
    def n_slow_states(self) -> int:
        return 2 * self.n_slow

    @property
    def n_fast_states(self) -> int:
        return 2 * self.n_fast

    @property
    def n_states(self) -> int:
        return self.n_slow_states + self.n_fast_states

    def displacement(self, body: int) -> int:
        """Index of X_body (x_{2i−1})."""
        return 2 * (body - 1)

    def velocity(self, body: int) -> int:
        """Index of Ẋ_body (x_{2i})."""
        return 2 * (body - 1) + 1

    def wheel_position(self, wheel: int) -> int:
        """Index of y_{2j−1} = z_j / ε."""
        return self.n_slow_states + 2 * (wheel - 1)

    def wheel_relative_velocity(self, wheel: int) -> int:
        """Index of y_{2j} = Ẋ_b − ż_j."""
        return self.n_slow_states + 2 * (wheel - 1) + 1

    @property
    def state_names(self) -> tuple[str, ...]:
        return tuple(f"x{i + 1}" for i in range(self.n_slow_states)) + tuple(
            f"y{i + 1}" for i in range(self.n_fast_states)
        )

    def describe(self) -> dict[str, str]:
        """State name → physical meaning."""
        names = self.state_names
        out = {}
        for i in range(1, self.n_slow + 1):
            out[names[self.displacement(i)]] = f"X_{i} (displacement of body {i})"
            out[names[self.velocity(i)]] = f"dX_{i}/dt (velocity of body {i})"
        for j, b in enumerate(self.wheel_body, start=1):
            out[names[self.wheel_position(j)]] = f"z_{j}/eps (wheel {j} under body {b})"
            out[names[self.wheel_relative_velocity(j)]] = f"dX_{b}/dt - dz_{j}/dt (suspension velocity of wheel {j})"
        return out


def chain_layout(n_slow: int, n_fast: int) -> ChainLayout:
    """The layout of a chain with ``n_slow`` bodies and ``n_fast`` wheels."""
    n_slow = _integer("n_slow", n_slow, 1)
    n_fast = _integer("n_fast", n_fast, 1, n_slow)
    return ChainLayout(n_slow, n_fast, tuple(1 + (j * n_slow) // n_fast for j in range(n_fast)))


def _assemble_fast(p: ChainParameters, sides: Mapping[str, frozenset] | None = None):
    """Vectorised numeric assembly (the same equations as :func:`pwlreduce.models.chain.symbolic._assemble`), O(n²) memory only.

    ``sides`` maps a name to the places (:attr:`ChainParameters.places`) whose element is on its
    + branch there; default ``{"plus": all, "minus": none}``.  Returns the layout, the blocks per
    side, the forcing row values and the normals, shape (n_elements, n).
    """
    places = p.places
    if sides is None:
        sides = {"plus": frozenset(places), "minus": frozenset()}
    lay = chain_layout(p.n_slow, p.n_fast)
    s, f = lay.n_slow_states, lay.n_fast_states
    m, k, c = p.m, p.k, p.c
    bodies = np.arange(1, p.n_slow + 1)
    X, V = 2 * (bodies - 1), 2 * (bodies - 1) + 1
    wb = np.asarray(lay.wheel_body)
    wj = np.arange(p.n_fast)
    Y1, Y2 = 2 * wj, 2 * wj + 1
    blocks = {}
    for side, plus in sides.items():
        A0 = np.zeros((s, s))
        A0[X, V] = 1.0
        kl = np.full(p.n_slow - 1, k)
        for at in places:
            if p.nonlinearity == "spring" and at >= 1:
                kl[at - 1] = p.k_plus if at in plus else p.k_minus
        a, b = X[:-1], X[1:]
        va, vb = V[:-1], V[1:]
        # body a: −kl (Xa − Xb) − c (Va − Vb); body b: + the same
        np.add.at(A0, (va, a), -kl / m)
        np.add.at(A0, (va, b), kl / m)
        np.add.at(A0, (va, va), -c / m)
        np.add.at(A0, (va, vb), c / m)
        np.add.at(A0, (vb, a), kl / m)
        np.add.at(A0, (vb, b), -kl / m)
        np.add.at(A0, (vb, va), c / m)
        np.add.at(A0, (vb, vb), -c / m)
        if p.nonlinearity == "spring" and 0 in places:
            A0[V[0], X[0]] += -(p.k_plus if 0 in plus else p.k_minus) / m
        cw = np.full(p.n_fast, c)
        for at in places:
            if p.nonlinearity == "damper":
                cw[at - 1] = p.c_plus if at in plus else p.c_minus
        rows = V[wb - 1]
        np.add.at(A0, (rows, X[wb - 1]), -k / m)
        B0, B1 = np.zeros((s, f)), np.zeros((s, f))
        B1[rows, Y1] += k / m
        B0[rows, Y2] += -cw / m
        C0, C1 = np.zeros((f, s)), np.zeros((f, s))
        D0, D1, D2 = np.zeros((f, f)), np.zeros((f, f)), np.zeros((f, f))
        C0[Y1, rows] += 1.0
        D0[Y1, Y2] += -1.0
        C0[Y2, X[wb - 1]] += -k / m
        D0[Y2, Y1] += k / m
        D0[Y2, Y2] += -cw / m
        D1[Y2, Y1] += k / m
        C1[Y2] += A0[rows]
        D1[Y2] += B0[rows]
        D2[Y2] += B1[rows]
        blocks[side] = {"A": [A0], "B": [B0, B1], "C": [C0, C1], "D": [D0, D1, D2]}
    forcing = np.zeros(s + f)
    forcing[s + Y2] = -k * p.R / m
    normals = np.zeros((len(places), s + f))
    for normal, at in zip(normals, places):
        if p.nonlinearity == "damper":
            normal[s + Y2[at - 1]] = 1.0
        elif at == 0:
            normal[X[0]] = 1.0
        else:
            normal[X[at - 1]] = 1.0
            normal[X[at]] = -1.0
    return lay, blocks, forcing, normals


# -- numeric build ---------------------------------------------------------------------------------
def chain(eps: float = CHAIN_EPS, **params) -> CPWLSystem | HingeSystem:
    """A chain of ``n_slow`` bodies and ``n_fast`` wheels with bilinear elements, as a numeric system.

    Parameters
    ----------
    eps : float
        ε > 0 (wheel mass εm, tire stiffness k/ε).  Default 0.1.
    **params
        ``n_slow`` (2), ``n_fast`` (2, ≤ n_slow), ``m`` (1), ``k`` (1), ``c`` (0.1), ``c_plus``
        (0.1), ``c_minus`` (0.5), ``k_plus`` (1), ``k_minus`` (2), ``R`` (1),
        ``nonlinearity`` (``"damper"`` or ``"spring"``), ``at`` (wheel 1..n_fast for the damper;
        link 0..n_slow−1 for the spring, 0 = frame–body 1; default 1, or 0 when n_slow = 1),
        ``n_elements`` (1: that many bilinear elements of the kind ``nonlinearity``, at the
        places at, at + 1, …, at + n_elements − 1).

    Returns
    -------
    CPWLSystem or HingeSystem
        With 2 n_slow slow and 2 n_fast fast states (ordering in the module docstring); ``params``
        holds every parameter as a float (``nonlinearity``: 0 damper, 1 spring).  For
        ``n_elements`` = 1 the CPWLSystem of one element (``params`` without ``n_elements``);
        for more a :class:`~pwlreduce.system.hinge.HingeSystem` whose linear part has every element on
        its − branch and whose elements ``damper<at>`` / ``spring<at>`` add the change to the +
        branch (u nᵀ = K⁺ − K⁻ of that element).

    Raises
    ------
    ParameterError
        For an unknown parameter or a value out of range (the message names it).
    """
    p = chain_parameters(params)
    if p.n_elements > 1:
        return _chain_hinge(p, eps)
    lay, blocks, forcing, normals = _assemble_fast(p)
    normal = normals[0]
    bp, bm = blocks["plus"], blocks["minus"]
    n = lay.n_states
    frc = Forcing.from_terms(n, {("sin", 1): forcing})
    return CPWLSystem.from_blocks(
        (bp["A"], bm["A"]),
        (bp["B"], bm["B"]),
        (bp["C"], bm["C"]),
        (bp["D"], bm["D"]),
        normal,
        eps,
        frc,
        state_names=lay.state_names,
        params=p.numeric(),
        name="chain",
    )


def _full_matrix(lay: ChainLayout, b: Mapping[str, list]) -> np.ndarray:
    """The ε-coefficients (3, n, n) of the whole matrix of blocks A, B, C, D."""
    s, n = lay.n_slow_states, lay.n_states
    K = np.zeros((3, n, n))
    for name, (rows, cols) in {
        "A": (slice(0, s), slice(0, s)),
        "B": (slice(0, s), slice(s, n)),
        "C": (slice(s, n), slice(0, s)),
        "D": (slice(s, n), slice(s, n)),
    }.items():
        for d, M in enumerate(b[name]):
            K[d, rows, cols] = M
    return K


def _chain_hinge(p: ChainParameters, eps: float) -> HingeSystem:
    """The chain with ``p.n_elements`` elements: the linear part with every element on its − branch,
    each element's gain the change of the matrix when it alone switches to its + branch."""
    places = p.places
    sides: dict[str, frozenset] = {"minus": frozenset()} | {str(at): frozenset((at,)) for at in places}
    lay, blocks, forcing, normals = _assemble_fast(p, sides)
    K = _full_matrix(lay, blocks["minus"])
    elements = []
    for at, normal in zip(places, normals):
        diff = _full_matrix(lay, blocks[str(at)]) - K
        gain = diff @ normal / float(normal @ normal)  # K⁺ − K⁻ = u nᵀ for one element
        elements.append(Element(f"{p.nonlinearity}{at}", normal, gain))
    frc = Forcing.from_terms(lay.n_states, {("sin", 1): forcing})
    return HingeSystem(
        lay.n_slow_states,
        EpsPoly(K),
        tuple(elements),
        frc,
        eps,
        lay.state_names,
        p.numeric(),
        "chain",
    )


def chain_from_values(eps: float, values: Mapping[str, Any] | None = None) -> CPWLSystem | HingeSystem:
    """:func:`chain` with the parameters as a mapping (the registry's numeric builder)."""
    return chain(eps, **dict(values or {}))


def chain_physical(**params):
    """The chain as a second-order system in physical coordinates, for cross-checks.

    Returns the mass matrix, per region the damping and stiffness matrices (with ``n_elements`` > 1:
    every element on its + or every one on its − branch), and the ground input, for
    q = (X_1..X_Ns, z_1..z_Nf)::

        M q̈ + C± q̇ + K±(ε) q = g sin Ωt,   K± = K0± + K1/ε,  g = k R e_wheels

    Returns
    -------
    dict with ``M0`` (mass matrix at ε⁰: bodies m, wheels 0), ``M1`` (wheels m, so M = M0 + ε M1),
    ``C_plus``, ``C_minus``, ``K_plus``, ``K_minus`` (the ε⁰ stiffness), ``K_tire`` (k on the wheels,
    the stiffness k/ε is ``K_tire / ε``), ``g`` (ground input amplitude: k R per wheel),
    ``layout``.
    """
    p = chain_parameters(params)
    lay = chain_layout(p.n_slow, p.n_fast)
    N, Nf = p.n_slow, p.n_fast
    n = N + Nf
    M0, M1 = np.zeros((n, n)), np.zeros((n, n))
    M0[:N, :N] = np.eye(N) * p.m
    M1[N:, N:] = np.eye(Nf) * p.m
    out = {"M0": M0, "M1": M1, "layout": lay}

    def add_element(Mat, i, j, value):  # element between dofs i, j (j None: to the frame)
        Mat[i, i] += value
        if j is not None:
            Mat[j, j] += value
            Mat[i, j] -= value
            Mat[j, i] -= value

    for side in ("plus", "minus"):
        Kmat, Cmat = np.zeros((n, n)), np.zeros((n, n))
        for link in range(1, N):
            kl = p.k
            if p.nonlinearity == "spring" and link in p.places:
                kl = p.k_plus if side == "plus" else p.k_minus
            add_element(Kmat, link - 1, link, kl)
            add_element(Cmat, link - 1, link, p.c)
        if p.nonlinearity == "spring" and 0 in p.places:
            add_element(Kmat, 0, None, p.k_plus if side == "plus" else p.k_minus)
        for j, body in enumerate(lay.wheel_body):
            cj = p.c
            if p.nonlinearity == "damper" and j + 1 in p.places:
                cj = p.c_plus if side == "plus" else p.c_minus
            add_element(Kmat, body - 1, N + j, p.k)
            add_element(Cmat, body - 1, N + j, cj)
        out[f"K_{side}"] = Kmat
        out[f"C_{side}"] = Cmat
    Kt = np.zeros((n, n))
    Kt[N:, N:] = np.eye(Nf) * p.k
    out["K_tire"] = Kt
    g = np.zeros(n)
    g[N:] = p.k * p.R
    out["g"] = g
    return out
