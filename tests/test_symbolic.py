"""Tests of pwlreduce.symbolic: closed-form manifolds against the paper, the numeric bridge."""

import numpy as np
import pytest
import sympy
from hypothesis import given
from hypothesis import strategies as st

from pwlreduce import symbolic as S
from pwlreduce.errors import ContinuityError, DimensionError, ParameterError, SingularFastBlockError
from pwlreduce.models import bilinear_damping_symbolic, bilinear_stiffness_symbolic
from pwlreduce.symbolic import (
    Omega,
    R,
    SymbolicSystem,
    c,
    c_minus,
    c_plus,
    critical_manifold,
    epsilon,
    invariance_residual,
    k,
    k_minus,
    k_plus,
    m,
    parse_expression,
    slow_manifold_terms,
    t,
    to_numeric,
)
from pwlreduce.system.forcing import basis

(x1, x2), (y1, y2) = S.state_symbols(2, 2)
SIDES = {"plus": (c_plus, k_plus), "minus": (c_minus, k_minus)}


def assert_equal(actual, expected):
    actual, expected = sympy.Matrix(actual), sympy.Matrix(expected)
    assert actual.shape == expected.shape
    diff = (actual - expected).applyfunc(sympy.simplify)
    assert diff == sympy.zeros(*diff.shape), f"difference {list(diff)}"


def eq15(system, side):
    """h_1 from Eq. (15), written with sympy independently of slow_manifold_terms."""
    x, y = sympy.Matrix(system.slow), sympy.Matrix(system.fast)
    f, g = system.f(side), system.g(side)
    g0 = g.subs(epsilon, 0)
    h0 = -g0.jacobian(y).inv() * g0.subs({yi: 0 for yi in system.fast})
    at0 = {**dict(zip(system.fast, h0)), epsilon: 0}
    inner = h0.diff(t) + h0.jacobian(x) * f.subs(at0) - g.diff(epsilon).subs(at0)
    return g.jacobian(y).subs(at0).inv() * inner


# -- bilinear damping: Eqs. (9) and (17) --------------------------------------------------------
@pytest.mark.parametrize("side", ["plus", "minus"])
def test_damping_critical_manifold_eq9(side):
    cs = SIDES[side][0]
    expected = [x1 + cs / k * x2 + R * sympy.sin(Omega * t), x2]
    assert_equal(critical_manifold(bilinear_damping_symbolic(), side), expected)


@pytest.mark.parametrize("side", ["plus", "minus"])
def test_damping_first_order_eq17(side):
    cs = SIDES[side][0]
    h11 = (
        (cs**2 / (k * m) - 1) * x1
        - cs / k * (2 - cs**2 / (k * m)) * x2
        - cs * R * Omega / k * sympy.cos(Omega * t)
        - R * sympy.sin(Omega * t)
    )
    h12 = cs / m * x1 + (cs**2 / (k * m) - 1) * x2 - R * Omega * sympy.cos(Omega * t)
    h0, h1 = slow_manifold_terms(bilinear_damping_symbolic(), side, 1)
    assert_equal(h0, critical_manifold(bilinear_damping_symbolic(), side))
    assert_equal(h1, [h11, h12])


# -- bilinear stiffness: Eqs. (47), (50), (51) --------------------------------------------------
@pytest.mark.parametrize("side", ["plus", "minus"])
def test_stiffness_critical_manifold_eq47(side):
    ks = SIDES[side][1]
    cos = sympy.cos(Omega * t)
    expected = [ks / k * x1 + c / k * x2 - c * R * Omega / k * cos, R * Omega * cos]
    assert_equal(critical_manifold(bilinear_stiffness_symbolic(), side), expected)


@pytest.mark.parametrize("side", ["plus", "minus"])
def test_stiffness_first_order_eq50_eq51(side):
    ks = SIDES[side][1]
    cos, sin = sympy.cos(Omega * t), sympy.sin(Omega * t)
    h11 = (
        c**2 * ks / (m * k**2) * x1
        - c / k * (ks / k - c**2 / (m * k)) * x2
        - c * R * Omega / k * (c**2 / (m * k) - ks / k) * cos
        + R * Omega**2 * (m / k - c**2 / k**2) * sin
    )
    h12 = (
        -c * ks / (m * k) * x1
        + (ks / k - c**2 / (k * m)) * x2
        + R * Omega * (c**2 / (m * k) - ks / k) * cos
        + c * R * Omega**2 / k * sin
    )
    assert_equal(slow_manifold_terms(bilinear_stiffness_symbolic(), side, 1)[1], [h11, h12])


def _slow_manifold(system, side, order=1):
    return sum((epsilon**j * h for j, h in enumerate(slow_manifold_terms(system, side, order))), sympy.zeros(2, 1))


def test_damping_fast_jacobian_eq12():
    sys_ = bilinear_damping_symbolic()
    for side, cs in (("plus", c_plus), ("minus", c_minus)):
        jac = sys_.g(side).jacobian(sympy.Matrix(sys_.fast)).subs(epsilon, 0)
        assert_equal(jac, [[0, -1], [k / m, -cs / m]])


def test_damping_switching_line_eq34():
    """h_s,2⁺ − h_s,2⁻ = ε (c⁺ − c⁻)/m (x1 + (c⁺ + c⁻)/k x2): the edge x2 = −k/(c⁺ + c⁻) x1 of Eq. (34)."""
    sys_ = bilinear_damping_symbolic()
    diff = _slow_manifold(sys_, "plus")[1] - _slow_manifold(sys_, "minus")[1]
    assert sympy.simplify(diff - epsilon * (c_plus - c_minus) / m * (x1 + (c_plus + c_minus) / k * x2)) == 0


def test_damping_difference_eq37_sign():
    """At ε = 0, h_s,1⁺ − h_s,1⁻ = (c⁺ − c⁻)/k x2 (from Eq. 9).

    The paper's Eq. (37) prints (c⁻ − c⁺)/k x2: a sign typo, since only the derived sign makes
    Eq. (38) (min = h_s,1⁺ for x2 ≥ 0 when c⁺ < c⁻) hold.
    """
    sys_ = bilinear_damping_symbolic()
    hc = {side: critical_manifold(sys_, side)[0] for side in ("plus", "minus")}
    assert sympy.simplify(hc["plus"] - hc["minus"] - (c_plus - c_minus) / k * x2) == 0
    at = {c_plus: 0.1, c_minus: 0.5, k: 1, R: 1, Omega: 1, t: 0.3, x1: 0.2}
    assert hc["plus"].subs(at | {x2: 1.0}) < hc["minus"].subs(at | {x2: 1.0})  # Eq. (38), x2 ≥ 0
    assert hc["plus"].subs(at | {x2: -1.0}) > hc["minus"].subs(at | {x2: -1.0})  # Eq. (38), x2 < 0


def test_stiffness_difference_eq55_sign():
    """h_s,2⁺ − h_s,2⁻ = ε (k⁺ − k⁻)/(mk) (−c x1 + m (x2 − RΩ cos Ωt)) (from Eq. 51).

    The paper's Eq. (55) prints the factor (k⁻ − k⁺): a sign typo — Eq. (51) itself is confirmed
    above, and only the derived sign gives Eq. (56) (min = h_s,2⁻ for large positive x1).
    """
    sys_ = bilinear_stiffness_symbolic()
    diff = _slow_manifold(sys_, "plus")[1] - _slow_manifold(sys_, "minus")[1]
    derived = epsilon * (k_plus - k_minus) / (m * k) * (-c * x1 + m * (x2 - R * Omega * sympy.cos(Omega * t)))
    assert sympy.simplify(diff - derived) == 0
    at = {k_plus: 1, k_minus: 2, k: 1, c: 0.1, m: 1, R: 1, Omega: 1, t: 0.3, x2: 0.5, epsilon: 0.01}
    assert diff.subs(at | {x1: 100.0}) > 0  # h_s,2⁻ < h_s,2⁺: min = h_s,2⁻ as in Eq. (56)


# -- generic checks ----------------------------------------------------------------------------
def _generic_system(seed):
    """A 2-slow / 1-fast CPWL system with random integer blocks, ε-terms and two harmonics."""
    rng = np.random.default_rng(seed)
    (a1, a2), (b1,) = S.state_symbols(2, 1)
    ri = lambda: int(rng.integers(-3, 4))  # noqa: E731
    forcing = ri() * sympy.sin(Omega * t) + ri() * Omega * sympy.cos(2 * Omega * t) + ri()
    f = [ri() * a1 + (ri() + ri() * epsilon) * a2 + ri() * b1, ri() * a1 + ri() * a2 + (ri() + epsilon) * b1 + forcing]

    def g(d):
        return [(ri() + epsilon) * a1 + ri() * a2 + (d + ri() * epsilon) * b1 + epsilon * forcing + R]

    g_plus = g(-2)
    g_minus = [g_plus[0] - 3 * b1]  # differ along the switching column only
    return SymbolicSystem((a1, a2), (b1,), f, f, g_plus, g_minus, b1, {R: 1.5}, name=f"generic-{seed}")


@pytest.mark.parametrize(
    "system",
    [bilinear_damping_symbolic(), bilinear_stiffness_symbolic(), _generic_system(1), _generic_system(2)],
    ids=lambda s: s.name,
)
@pytest.mark.parametrize("side", ["plus", "minus"])
def test_first_order_term_is_eq15(system, side):
    assert_equal(slow_manifold_terms(system, side, 1)[1], eq15(system, side))


@pytest.mark.parametrize(
    "system", [bilinear_damping_symbolic(), bilinear_stiffness_symbolic(), _generic_system(3)], ids=lambda s: s.name
)
@pytest.mark.parametrize("side", ["plus", "minus"])
def test_order_two_invariance_residual_is_order_eps3(system, side):
    terms = slow_manifold_terms(system, side, 2)
    assert len(terms) == 3
    assert any(sympy.cancel(e) != 0 for e in terms[2])
    h = sum((epsilon**j * hj for j, hj in enumerate(terms)), sympy.zeros(system.n_fast, 1))
    residual = invariance_residual(system, side, h)
    for e in residual:  # expanded, rational in the parameters: cancel decides zero exactly
        for j in range(3):
            assert sympy.cancel(e.coeff(epsilon, j)) == 0
    # the truncation error is genuinely third order
    assert any(sympy.cancel(e.coeff(epsilon, 3)) != 0 for e in residual)


def test_critical_manifold_matches_eq61_numerically():
    """h_c = −D(0)⁻¹ (C(0) x + r2) with the blocks of to_numeric (Eq. 61)."""
    sys_ = bilinear_damping_symbolic()
    values = {"c_plus": 0.3, "c_minus": 0.9, "m": 1.7, "k": 0.6, "R": 0.4}
    num = to_numeric(sys_, values, eps=0.01)
    x, tt, om = np.array([0.3, -1.2]), 0.77, 1.3
    for side in ("plus", "minus"):
        _, _, C0, D0 = num.blocks(side, 0)
        r2 = num.forcing.eps_coefficient(0, om)[2:] @ basis(tt, om, num.forcing.n_harmonics)
        expected = -np.linalg.solve(D0, C0 @ x + r2)
        subs = {S.parameter_symbol(n): v for n, v in values.items()} | {x1: x[0], x2: x[1], t: tt, Omega: om}
        got = np.array(critical_manifold(sys_, side).subs(subs), dtype=float).ravel()
        np.testing.assert_allclose(got, expected, rtol=1e-12)


def test_singular_fast_block():
    (a,), (b,) = S.state_symbols(1, 1)
    sys_ = SymbolicSystem((a,), (b,), [a], [a], [a + epsilon * b], [a + epsilon * b], a)
    with pytest.raises(SingularFastBlockError):
        critical_manifold(sys_, "plus")


def test_bad_side_and_order():
    with pytest.raises(ParameterError, match="side"):
        critical_manifold(bilinear_damping_symbolic(), "+")
    with pytest.raises(ParameterError, match="order"):
        slow_manifold_terms(bilinear_damping_symbolic(), "plus", -1)


# -- to_numeric --------------------------------------------------------------------------------
def test_to_numeric_requires_eps():
    with pytest.raises(ParameterError, match="'eps'"):
        to_numeric(bilinear_damping_symbolic())


def test_to_numeric_rejects_unknown_parameter():
    with pytest.raises(ParameterError, match="unknown parameter 'zeta'") as info:
        to_numeric(bilinear_damping_symbolic(), {"zeta": 1.0}, eps=0.1)
    for name in ("R", "c_minus", "c_plus", "k", "m"):
        assert name in str(info.value)
    with pytest.raises(ParameterError, match="pass it as argument 'eps'"):
        to_numeric(bilinear_damping_symbolic(), {"eps": 0.1}, eps=0.1)


@pytest.mark.parametrize("bad", [float("nan"), "abc", None])
def test_to_numeric_rejects_non_numbers(bad):
    with pytest.raises(ParameterError, match="'m'"):
        to_numeric(bilinear_damping_symbolic(), {"m": bad}, eps=0.1)


def test_to_numeric_fills_metadata():
    num = to_numeric(bilinear_stiffness_symbolic(), {"c": 0.2}, eps=0.02)
    assert num.name == "bilinear-stiffness"
    assert num.state_names == ("x1", "x2", "y1", "y2")
    assert dict(num.params) == {"R": 1.0, "c": 0.2, "k": 1.0, "k_minus": 2.0, "k_plus": 1.0, "m": 1.0}
    assert num.eps == 0.02
    # Symbol keys work as well as names
    assert to_numeric(bilinear_stiffness_symbolic(), {c: 0.2}, eps=0.02).params["c"] == 0.2


def test_to_numeric_forcing_in_harmonic_basis():
    """Forcing with products, powers, phases and Ω-powers: Forcing.matrix @ φ(t) equals [f; g] at 0."""
    (a,), (b,) = S.state_symbols(1, 1)
    r1 = R * sympy.sin(Omega * t) ** 2 + Omega**2 * sympy.cos(Omega * t + 1) + 3
    r2 = (1 + epsilon) * R * sympy.sin(Omega * t) * sympy.cos(2 * Omega * t) - sympy.sin(2 - 3 * Omega * t)
    f = [-a + b + r1]
    g = [a - 2 * b + r2]
    sys_ = SymbolicSystem((a,), (b,), f, f, g, [a - 5 * b + r2], b, {R: 0.7})
    num = to_numeric(sys_, {"R": 1.3}, eps=0.05)
    assert num.forcing.n_harmonics == 3
    rhs = sympy.lambdify((t, Omega, epsilon), sympy.Matrix([r1, r2]).subs(R, 1.3))
    for tt, om in [(0.1, 0.5), (2.3, 1.7), (-4.0, 3.1)]:
        expected = np.array(rhs(tt, om, 0.05), dtype=float).ravel()
        got = num.forcing.matrix(0.05, om) @ basis(tt, om, 3)
        np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-12)


def test_to_numeric_cached_template_follows_new_values():
    # repeated conversions reuse one lambdified template; each must still see its own values
    sys_ = bilinear_damping_symbolic()
    for i in range(5):
        c_minus = 0.5 + 0.01 * i
        num = to_numeric(sys_, {"c_minus": c_minus}, eps=0.1)
        assert num.K_minus.term(0)[1, 3] == pytest.approx(-c_minus)  # f2 = ... − c⁻/m y2 (Eq. 6)


# -- validation of SymbolicSystem --------------------------------------------------------------
def _simple(f_plus=None, g_plus=None, g_minus=None, switching=None, params=None):
    (a,), (b,) = S.state_symbols(1, 1)
    f = [-a + b] if f_plus is None else f_plus
    gp = [a - b] if g_plus is None else g_plus
    gm = [a - 2 * b] if g_minus is None else g_minus
    return SymbolicSystem((a,), (b,), f, f, gp, gm, b if switching is None else switching, params or {})


def test_validation_rejects_nonlinear_terms():
    (a,), (b,) = S.state_symbols(1, 1)
    with pytest.raises(ParameterError, match="not affine"):
        _simple(f_plus=[a * b])
    with pytest.raises(ParameterError, match="not time-invariant"):
        _simple(f_plus=[sympy.cos(Omega * t) * a])


def test_validation_rejects_non_trig_forcing():
    (a,), (b,) = S.state_symbols(1, 1)
    for bad in (sympy.sin(t), t, sympy.exp(Omega * t), sympy.sin(Omega * t / 2)):
        with pytest.raises(ParameterError, match="trigonometric polynomial"):
            _simple(f_plus=[-a + bad])
    with pytest.raises(ParameterError, match="polynomial in epsilon, Omega"):
        _simple(f_plus=[-a + sympy.sin(Omega * t) / Omega])
    with pytest.raises(ParameterError, match="polynomial in epsilon"):
        _simple(g_plus=[a - b / (1 + epsilon)], g_minus=[a - 2 * b / (1 + epsilon)])


def test_validation_rejects_discontinuity_and_bad_switching():
    (a,), (b,) = S.state_symbols(1, 1)
    with pytest.raises(ContinuityError, match="off the switching direction"):
        _simple(g_minus=[2 * a - 2 * b])
    with pytest.raises(ContinuityError, match="forcing"):
        _simple(g_minus=[a - 2 * b + 1])
    with pytest.raises(ParameterError, match="switching"):
        _simple(switching=b + 1)
    with pytest.raises(ParameterError, match="switching"):
        _simple(switching=epsilon * b)


def test_validation_rejects_unknown_symbols_and_shapes():
    (a,), (b,) = S.state_symbols(1, 1)
    with pytest.raises(ParameterError, match="'zeta'"):
        _simple(f_plus=[-sympy.Symbol("zeta") * a])
    with pytest.raises(ParameterError, match="pwlreduce.symbolic.t"):
        _simple(f_plus=[-a + sympy.sin(Omega * sympy.Symbol("t"))])
    with pytest.raises(DimensionError, match="f_plus"):
        _simple(f_plus=[-a, b])
    with pytest.raises(ParameterError, match="cannot be a parameter"):
        _simple(params={"x1": 1.0})
    # parameters given by name resolve to the symbols used in the expressions
    sys_ = _simple(f_plus=[-k * a + b], params={"k": 2.0})
    assert sys_.params == {k: 2.0}


# -- printing and parsing ----------------------------------------------------------------------
_SAMPLE = [
    x1 + c_plus / k * x2 + R * sympy.sin(Omega * t),
    sympy.Rational(3, 7) * epsilon**2 * c_minus**3 / (k * m) * y2 - sympy.cos(2 * Omega * t) * k_plus,
    sympy.Float(0.25) * x2 - k_minus * Omega**2 * sympy.sin(3 * Omega * t) / c,
]


@pytest.mark.parametrize(
    "expr", _SAMPLE + [e for h in slow_manifold_terms(bilinear_stiffness_symbolic(), "minus", 2) for e in h]
)
def test_parse_expression_round_trips(expr):
    assert sympy.simplify(parse_expression(str(expr)) - expr) == 0


@given(st.lists(st.integers(-5, 5), min_size=6, max_size=6), st.integers(1, 4))
def test_parse_expression_round_trips_random(coeffs, j):
    a0, a1, a2, a3, a4, a5 = coeffs
    expr = (
        a0 * x1
        + a1 * c_plus * x2 / (k + a2**2)
        + a3 * R * Omega**j * sympy.cos(j * Omega * t)
        + a4 * epsilon * y1 / m
        + a5
    )
    assert sympy.simplify(parse_expression(str(expr)) - expr) == 0


def test_parse_expression_uses_system_symbols():
    (a,), (b,) = S.state_symbols(1, 1)
    alpha = sympy.Symbol("alpha", positive=True)
    sys_ = _simple(f_plus=[-alpha * a + b], params={alpha: 1.0})
    assert parse_expression("alpha*x1", sys_) == alpha * a
    assert parse_expression("alpha*x1") != alpha * a  # without the system: no assumptions


def test_to_json_strings_and_latex():
    h = critical_manifold(bilinear_damping_symbolic(), "plus")
    strings = S.to_json_strings(h)
    assert isinstance(strings, list) and len(strings) == 2 and all(isinstance(s, str) for s in strings)
    assert_equal([parse_expression(s) for s in strings], h)
    # plain sympify (no assumptions) gives the same numbers
    plain = sympy.sympify(strings[0])
    vals = {"x1": 0.3, "x2": -0.7, "t": 1.1, "Omega": 0.9, "c_plus": 0.1, "k": 2.0, "R": 1.5}
    expected = h[0].subs({parse_expression(n): v for n, v in vals.items()})
    assert float(plain.subs({sympy.Symbol(n): v for n, v in vals.items()})) == pytest.approx(float(expected))
    assert S.to_json_strings(sympy.Matrix([[x1, x2], [y1, y2]])) == [["x1", "x2"], ["y1", "y2"]]
    tex = S.latex(slow_manifold_terms(bilinear_damping_symbolic(), "minus", 1)[1])
    assert "c^{-}" in tex and r"\Omega" in tex and "x_{1}" in tex
    assert S.latex(epsilon * c_plus) in (r"\varepsilon c^{+}", r"c^{+} \varepsilon")


def test_latex_keeps_multi_letter_parameters_one_symbol():
    """issue 25 (closed forms): ``gap`` is \\mathrm{gap}, not g·a·p; ε, c⁺ and the states as before."""
    import sympy

    from pwlreduce.symbolic.symbols import latex

    gap, k_b, zeta, eps = sympy.symbols("gap k_b zeta_f_minus epsilon")
    text = latex(2 * gap * k_b + zeta * sympy.Symbol("x1") + eps)
    assert r"\mathrm{gap}" in text and "k_{b}" in text and r"\zeta_{f}^{-}" in text
    assert r"\varepsilon" in text and "x_{1}" in text


def test_derive_prints_the_form_python_gives(capsys):
    """issue 25 (closed forms): `derive`'s h_1 is slow_manifold_terms' own form, not another one."""
    from pwlreduce.cli import main
    from pwlreduce.models.paper import bilinear_damping_symbolic
    from pwlreduce.symbolic import slow_manifold_terms

    h1 = slow_manifold_terms(bilinear_damping_symbolic(), "plus", 1)[1]
    assert main(["derive", "bilinear-damping"]) == 0
    out = capsys.readouterr().out
    assert f"h_1+  y1: {h1[0]}" in out and f"y2: {h1[1]}" in out
