"""The paper's two example systems, symbolic and numeric, and a registry by command-line name.

* ``bilinear-damping``: the quarter car with bilinear damping, Eqs. (1)–(6), defaults (42).
* ``bilinear-stiffness``: the oscillator with a unilateral spring, Eqs. (43)–(46), defaults (59).
* ``chain``: the n-DOF generalisation (:mod:`pwlreduce.models.chain`): ``n_slow`` bodies, ``n_fast``
  wheels, one bilinear damper or spring (``n_elements`` of them: a HingeSystem); built
  numerically (a :class:`ModelSpec` with a ``numeric`` builder), its ``symbolic`` constructor
  gives the default structure.
* ``half-car``, ``full-car``, ``clearance``: systems with several piecewise-linear elements
  (:mod:`pwlreduce.models.vehicles`), numeric only: :class:`~pwlreduce.system.hinge.HingeSystem` objects, no
  symbolic form (``symbolic`` is None).

Every parameter can be set (``bilinear_damping(eps=0.05, c_minus=1.8)``); the symbolic
constructors return one cached :class:`~pwlreduce.symbolic.SymbolicSystem` each, so repeated
numeric builds reuse its lambdified template.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from functools import cache
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from .._util import number_dtype, parameter_values
from ..errors import ParameterError
from ..system.cpwl import CPWLSystem
from ..system.forcing import Forcing
from ..system.polynomial import EpsPoly
from .chain import CHAIN_EPS, chain, chain_from_values, chain_symbolic
from .vehicles import CLEARANCE_EPS, VEHICLE_EPS, clearance_from_values, full_car_from_values, half_car_from_values

if TYPE_CHECKING:  # sympy is imported only where symbolic work is done
    from ..symbolic import SymbolicSystem
    from ..system.hinge import HingeSystem

__all__ = [
    "bilinear_damping_symbolic",
    "bilinear_damping",
    "bilinear_stiffness_symbolic",
    "bilinear_stiffness",
    "chain",
    "ModelSpec",
    "MODELS",
    "get_model",
]


def _two_regions(region, p_plus, p_minus, slow, fast, switching, params, name) -> SymbolicSystem:
    """The paper's two-region :class:`SymbolicSystem`: ``region(p)`` gives the rows (f, g) of Eq. (5)
    with the element's coefficient p, taken as ``p_plus`` where the switching is ≥ 0."""
    from ..symbolic import SymbolicSystem

    (fp, gp), (fm, gm) = region(p_plus), region(p_minus)
    return SymbolicSystem(
        slow=slow,
        fast=fast,
        f_plus=fp,
        f_minus=fm,
        g_plus=gp,
        g_minus=gm,
        switching=switching,
        params=params,
        name=name,
    )


@cache
def bilinear_damping_symbolic() -> SymbolicSystem:
    """Quarter car with bilinear damping, Eqs. (1)–(6).

    States (Eq. 4): x1 = x, x2 = ẋ (car body, slow), ε y1 = z, y2 = ẋ − ż (wheel, fast);
    switching h = y2 (Eq. 7), damping c⁺ for y2 ≥ 0 and c⁻ otherwise (Eq. 3); road r(t) = R sin Ωt.
    Defaults (42): c_plus = 0.1, c_minus = 0.5, m = k = R = 1.
    """
    import sympy

    from ..symbolic import Omega, R, c_minus, c_plus, epsilon, k, m, state_symbols, t

    (x1, x2), (y1, y2) = state_symbols(2, 2)
    r = R * sympy.sin(Omega * t)

    def region(cd):  # Eq. (6) with damping coefficient cd
        f = [x2, -k / m * (x1 - epsilon * y1) - cd / m * y2]
        g = [
            x2 - y2,
            -k / m * (x1 - epsilon * y1) * (1 + epsilon) - cd / m * (1 + epsilon) * y2 + k / m * (y1 - r),
        ]
        return f, g

    return _two_regions(
        region,
        c_plus,
        c_minus,
        (x1, x2),
        (y1, y2),
        y2,
        {c_plus: 0.1, c_minus: 0.5, m: 1.0, k: 1.0, R: 1.0},
        "bilinear-damping",
    )


@cache
def bilinear_stiffness_symbolic() -> SymbolicSystem:
    """Oscillator with bilinear stiffness, Eqs. (43)–(46).

    States (Eq. 43): x1 = x − z, x2 = ẋ (slow), ε y1 = z − r, y2 = ż (fast); switching h = x1,
    spring k⁺ for x1 ≥ 0 and k⁻ otherwise (Eq. 46).  ``k`` is the stiffness of the road spring
    k/ε, ``k_plus``/``k_minus`` the suspension stiffness in the two regions, ``c`` the damping;
    road r(t) = R sin Ωt enters through ṙ = R Ω cos Ωt.
    Defaults (59): k_plus = 1 (= k), k_minus = 2 (= 2k), k = 1, c = 0.1, m = 1, R = 1.
    """
    import sympy

    from ..symbolic import Omega, R, c, k, k_minus, k_plus, m, state_symbols, t

    (x1, x2), (y1, y2) = state_symbols(2, 2)
    r_dot = sympy.diff(R * sympy.sin(Omega * t), t)

    def region(ks):  # Eq. (45) with suspension stiffness ks
        f = [x2 - y2, -ks / m * x1 - c / m * (x2 - y2)]
        g = [y2 - r_dot, ks / m * x1 + c / m * (x2 - y2) - k / m * y1]
        return f, g

    return _two_regions(
        region,
        k_plus,
        k_minus,
        (x1, x2),
        (y1, y2),
        x1,
        {k_plus: 1.0, k_minus: 2.0, k: 1.0, c: 0.1, m: 1.0, R: 1.0},
        "bilinear-stiffness",
    )


# -- direct numeric forms (no sympy) --------------------------------------------------------------
#: the paper models' parameters and defaults, sorted by name like SymbolicSystem.params
_DAMPING_DEFAULTS = {"R": 1.0, "c_minus": 0.5, "c_plus": 0.1, "k": 1.0, "m": 1.0}
_STIFFNESS_DEFAULTS = {"R": 1.0, "c": 0.1, "k": 1.0, "k_minus": 2.0, "k_plus": 1.0, "m": 1.0}


def _values(model: str, defaults: Mapping[str, float], values: Mapping[str, Any] | None) -> dict[str, float]:
    """Defaults overridden by ``values``, checked like :meth:`SymbolicSystem.parameter_values`
    (the same :func:`pwlreduce._util.parameter_values`), and the paper's masses positive."""
    return parameter_values(model, dict(defaults), values, _POSITIVE, _NONNEGATIVE)


#: parameters of the paper's models that must be positive for the model to mean anything
_POSITIVE = {"m": "mass", "k": "stiffness"}
#: ... and those that may be zero (an undamped region, a missing spring) but not negative, as the
#: chain's (a model with an unstable region is built from a system file or CPWLSystem.from_blocks)
_NONNEGATIVE = {
    "c": "damping",
    "c_plus": "damping",
    "c_minus": "damping",
    "k_plus": "stiffness",
    "k_minus": "stiffness",
}


def _paper_system(name: str, K_plus: EpsPoly, K_minus: EpsPoly, coef, switch: int, eps: float, p) -> CPWLSystem:
    """A paper model on z = (x1, x2, y1, y2): two slow states, forcing coefficients ``coef`` and
    the switching h = z[switch] (Eq. 7: y2; Eq. 46: x1)."""
    normal = np.zeros(4)
    normal[switch] = 1.0
    return CPWLSystem(
        2, K_plus, K_minus, Forcing(coef), normal, eps, state_names=("x1", "x2", "y1", "y2"), params=p, name=name
    )


def _bilinear_damping_direct(eps: float, values: Mapping[str, Any] | None = None) -> CPWLSystem:
    """The numeric form of :func:`bilinear_damping_symbolic` (Eq. 6) without sympy.

    K± = K0 + ε K1 + ε² K2 on z = (x1, x2, y1, y2); the ε-terms come from the ε y1 in the body
    spring and the (1 + ε) of the wheel row; forcing −(k/m) R sin Ωt in the last row.
    """
    p = _values("bilinear-damping", _DAMPING_DEFAULTS, values)
    inv_m = p["m"] ** -1.0  # the arithmetic of the lambdified symbolic form: bit-identical entries
    km = p["k"] * inv_m

    def K(cd):
        cm = cd * inv_m
        K = np.zeros((3, 4, 4), dtype=number_dtype(cm, km))
        K[0] = [[0, 1, 0, 0], [-km, 0, 0, -cm], [0, 1, 0, -1], [-km, 0, km, -cm]]
        K[1, 1, 2] = km
        K[1, 3] = [-km, 0, km, -cm]
        K[2, 3, 2] = km
        return EpsPoly(K)

    coef = np.zeros((1, 1, 4, 3), dtype=number_dtype(km, p["R"]))
    coef[0, 0, 3, 2] = -km * p["R"]
    return _paper_system("bilinear-damping", K(p["c_plus"]), K(p["c_minus"]), coef, 3, eps, p)


def _bilinear_stiffness_direct(eps: float, values: Mapping[str, Any] | None = None) -> CPWLSystem:
    """The numeric form of :func:`bilinear_stiffness_symbolic` (Eq. 45) without sympy.

    K± on z = (x1, x2, y1, y2) (no ε-terms); forcing −R Ω cos Ωt (the road velocity ṙ) in row y1.
    """
    p = _values("bilinear-stiffness", _STIFFNESS_DEFAULTS, values)
    inv_m = p["m"] ** -1.0  # the arithmetic of the lambdified symbolic form: bit-identical entries
    cm, km = p["c"] * inv_m, p["k"] * inv_m

    def K(ks):
        sm = ks * inv_m
        rows = [[[0, 1, 0, -1], [-sm, -cm, 0, cm], [0, 0, 0, 1], [sm, cm, -km, -cm]]]
        return EpsPoly(np.array(rows, dtype=number_dtype(sm, cm, km)))

    coef = np.zeros((1, 2, 4, 3), dtype=number_dtype(p["R"]))
    coef[0, 1, 2, 1] = -p["R"]
    return _paper_system("bilinear-stiffness", K(p["k_plus"]), K(p["k_minus"]), coef, 0, eps, p)


class ModelSpec(NamedTuple):
    """A registered model: its symbolic constructor, default ε and a one-line description.

    ``numeric``, when given, builds the numeric system directly, ``numeric(eps, values) ->
    CPWLSystem``: for generated families (the ``chain``) whose structure depends on parameters
    (``n_slow``, ``nonlinearity``, …) and whose large members would be slow to build through sympy.
    ``symbolic()`` then gives the default structure only.  ``symbolic`` is None for a model
    that has no SymbolicSystem (several piecewise-linear elements: ``numeric`` returns a
    :class:`~pwlreduce.system.hinge.HingeSystem`).
    """

    symbolic: Callable[..., SymbolicSystem] | None
    eps: float
    description: str
    numeric: Callable[[float, Mapping[str, Any]], CPWLSystem | HingeSystem] | None = None
    direct: Callable[[float, Mapping[str, Any]], CPWLSystem] | None = None

    def build(self, eps: float | None = None, values: Mapping[str, Any] | None = None) -> CPWLSystem | HingeSystem:
        """The numeric system at ``eps`` (default: the model's) with parameter overrides ``values``.

        ``direct``, when given, is a sympy-free builder of the same system as ``symbolic`` (so that
        commands that need only numbers do not import sympy); it must agree with
        :func:`~pwlreduce.symbolic.to_numeric` of ``symbolic()`` (tests/test_models.py checks it).
        """
        eps = self.eps if eps is None else eps
        if self.numeric is not None:
            return self.numeric(eps, dict(values or {}))
        if self.direct is not None:
            return self.direct(eps, dict(values or {}))
        from ..symbolic import to_numeric

        assert self.symbolic is not None  # a model without a symbolic form has a numeric builder
        return to_numeric(self.symbolic(), values, eps)

    def symbolic_for(self, values: Mapping[str, Any] | None = None) -> tuple[SymbolicSystem, dict[str, Any]]:
        """The symbolic system of the structure ``values`` selects, and the remaining values.

        For a model with a ``numeric`` builder, the values whose names are keyword arguments of
        ``symbolic`` (the chain's ``n_slow``, ``n_fast``, ``nonlinearity``, ``at``) choose the
        structure; the rest are returned for :func:`~pwlreduce.symbolic.to_numeric` or
        substitution.  For the other models: ``(symbolic(), values)``.

        Raises
        ------
        ParameterError
            For a model without a symbolic form (``symbolic`` is None).
        """
        values = dict(values or {})
        if self.symbolic is None:
            raise ParameterError(
                f"this model has no symbolic form ({self.description}): it is numeric only (a HingeSystem)"
            )
        if self.numeric is None:
            return self.symbolic(), values
        import inspect

        names = set(inspect.signature(self.symbolic).parameters)
        structure = {k: v for k, v in values.items() if k in names}
        return self.symbolic(**structure), {k: v for k, v in values.items() if k not in names}


#: command-line name → model
MODELS: Mapping[str, ModelSpec] = {
    "bilinear-damping": ModelSpec(
        bilinear_damping_symbolic,
        0.1,
        "quarter car with bilinear damping c± (Sects. 2, 4; Eqs. 1–6, parameters 42, ε = 0.1 of Fig. 7)",
        direct=_bilinear_damping_direct,
    ),
    "bilinear-stiffness": ModelSpec(
        bilinear_stiffness_symbolic,
        0.01,
        "oscillator with bilinear stiffness k± (Sect. 5; Eqs. 43–46, parameters 59, ε = 0.01 of Fig. 11)",
        direct=_bilinear_stiffness_direct,
    ),
    "chain": ModelSpec(
        chain_symbolic,
        CHAIN_EPS,
        "n_slow bodies in series with n_fast wheels (εm, tire k/ε); one bilinear damper "
        "(nonlinearity=damper, at=wheel) or spring (nonlinearity=spring, at=link); "
        "n_slow=n_fast=1 is bilinear-damping; n_elements=k: k such elements at places at..at+k-1",
        chain_from_values,
    ),
    "half-car": ModelSpec(
        None,
        VEHICLE_EPS,
        "half car: body heave and pitch on two quarter cars (Sect. 2 scaling), a bilinear damper at each "
        "wheel, rear road input delayed by wheelbase/speed",
        half_car_from_values,
    ),
    "clearance": ModelSpec(
        None,
        CLEARANCE_EPS,
        "oscillator of Sect. 5 (Eqs. 43-45, parameters 59) with a symmetric clearance (gap) instead of the "
        "one-sided spring: three regions",
        clearance_from_values,
    ),
    "full-car": ModelSpec(
        None,
        VEHICLE_EPS,
        "full car: heave, pitch and roll on four quarter cars, four bilinear dampers (16 regions), "
        "delayed rear and phase-shifted right road inputs",
        full_car_from_values,
    ),
}


def get_model(name: str) -> ModelSpec:
    """The registered model called ``name`` (underscores are accepted for dashes).

    Raises
    ------
    ParameterError
        If there is no such model; the message lists the valid names.
    """
    spec = MODELS.get(str(name).strip().lower().replace("_", "-"))
    if spec is None:
        raise ParameterError(f"unknown model {name!r}; valid models: {', '.join(MODELS)}")
    return spec


def _one_element(name: str, eps: float, params: Mapping[str, float]) -> CPWLSystem:
    """The registered one-element model ``name`` built at ``eps`` with the overrides ``params``."""
    system = MODELS[name].build(eps, params)
    assert isinstance(system, CPWLSystem)  # one element
    return system


def bilinear_damping(eps: float = 0.1, **params: float) -> CPWLSystem:
    """The bilinear-damping quarter car (Eq. 6) as a numeric system.

    Parameters
    ----------
    eps : float
        ε; the default 0.1 is the value of the paper's frequency-response curves (Fig. 7)
        (Figs. 5–6 use 0.01).
    **params : float
        Overrides of ``c_plus`` (0.1), ``c_minus`` (0.5), ``m``, ``k``, ``R`` (1).

    Raises
    ------
    ParameterError
        For an unknown parameter name.
    """
    return _one_element("bilinear-damping", eps, params)


def bilinear_stiffness(eps: float = 0.01, **params: float) -> CPWLSystem:
    """The bilinear-stiffness oscillator (Eq. 45) as a numeric system.

    Parameters
    ----------
    eps : float
        ε; the default 0.01 is the value of Eq. (59) and Fig. 11.
    **params : float
        Overrides of ``k_plus`` (1), ``k_minus`` (2), ``k`` (1), ``c`` (0.1), ``m`` (1), ``R`` (1).

    Raises
    ------
    ParameterError
        For an unknown parameter name.
    """
    return _one_element("bilinear-stiffness", eps, params)
