import numpy as np
import pytest
from systems import quarter_car_blocks, random_continuous_system

from pwlreduce import ParameterError
from pwlreduce.reduction.manifolds import (
    critical_manifold,
    invariance_residual,
    slow_manifold,
    slow_manifold_terms,
)


@pytest.mark.parametrize("side,c", [("plus", 0.1), ("minus", 0.5)])
def test_first_order_terms_match_eq_17(side, c):
    om = 0.94
    (H0, V0), (H1, V1) = slow_manifold_terms(quarter_car_blocks(), side, 1, om)
    # Eq. (9): h_c = (x1 + c/k x2 + R sin, x2); basis [1, cos, sin]
    np.testing.assert_allclose(H0, [[1, c], [0, 1]], atol=1e-14)
    np.testing.assert_allclose(V0, [[0, 0, 1], [0, 0, 0]], atol=1e-14)
    # Eq. (17) with m = k = R = 1
    np.testing.assert_allclose(H1, [[c * c - 1, -c * (2 - c * c)], [c, c * c - 1]], atol=1e-14)
    np.testing.assert_allclose(V1, [[0, -c * om, -1], [0, -om, 0]], atol=1e-14)


@pytest.mark.parametrize("order", [0, 1, 2, 3])
def test_invariance_residual_is_order_eps_power(order):
    rng = np.random.default_rng(7)
    base = random_continuous_system(rng, 2, 2, eps=0.01)
    for side in ("plus", "minus"):
        r1 = invariance_residual(base.with_eps(0.01), slow_manifold(base.with_eps(0.01), side, order, 1.2))
        r2 = invariance_residual(base.with_eps(0.005), slow_manifold(base.with_eps(0.005), side, order, 1.2))
        # halving ε divides the residual by 2^(order+1)
        assert r1 / r2 == pytest.approx(2 ** (order + 1), rel=0.15)


def test_quarter_car_first_order_residual_divides_by_four():
    r = [
        invariance_residual(quarter_car_blocks(eps=e), slow_manifold(quarter_car_blocks(eps=e), "plus", 1, 0.94))
        for e in (0.02, 0.01)
    ]
    assert r[0] / r[1] == pytest.approx(4, rel=0.05)


def test_exact_manifold_is_invariant_and_is_the_slow_eigenspace():
    rng = np.random.default_rng(11)
    sysm = random_continuous_system(rng, 2, 3, eps=0.02)
    for side in ("plus", "minus"):
        h = slow_manifold(sysm, side, "exact", 0.8)
        assert invariance_residual(sysm, h) < 1e-11
        M, _ = sysm.first_order_matrices(side, 0.8)
        lam, W = np.linalg.eig(M)
        slow = np.argsort(np.abs(lam))[:2]
        X, Y = W[:2, slow], W[2:, slow]
        np.testing.assert_allclose(h.H, np.real(Y @ np.linalg.inv(X)), atol=1e-9)
        # the order-N series converges to it as O(ε^{N+1}): halving ε divides the gap by 2^{N+1}
        for order in (1, 2):
            gaps = []
            for e in (0.01, 0.005):
                se = sysm.with_eps(e)
                gaps.append(
                    np.max(np.abs(slow_manifold(se, side, order, 0.8).H - slow_manifold(se, side, "exact", 0.8).H))
                )
            assert gaps[0] / gaps[1] == pytest.approx(2 ** (order + 1), rel=0.15)


def test_critical_manifold_solves_algebraic_equation():
    rng = np.random.default_rng(5)
    sysm = random_continuous_system(rng, 3, 2)
    for side in ("plus", "minus"):
        h = critical_manifold(sysm, side, 2.0)
        A, B, C, D = sysm.blocks(side, 0)
        R2 = sysm.forcing.eps_coefficient(0, 2.0)[3:]
        np.testing.assert_allclose(C + D @ h.H, 0, atol=1e-12)
        np.testing.assert_allclose(D @ h.V + R2, 0, atol=1e-12)


@pytest.mark.parametrize("order", [-1, 1.5, "two", True])
def test_bad_order(order):
    with pytest.raises(ParameterError, match="order"):
        slow_manifold(quarter_car_blocks(), "plus", order)


def test_bad_side():
    with pytest.raises(ParameterError, match="side"):
        slow_manifold_terms(quarter_car_blocks(), "up", 1, 1.0)


@pytest.mark.parametrize("model", ["bilinear-damping", "bilinear-stiffness"])
@pytest.mark.parametrize("side", ["plus", "minus"])
def test_numeric_terms_equal_symbolic_at_random_parameters(model, side):
    """The numeric matrix recursion and the sympy derivation of Eq. (13) are independent codes."""
    import sympy

    from pwlreduce import symbolic as S
    from pwlreduce.models import get_model
    from pwlreduce.system.forcing import basis

    spec = get_model(model)
    sym = spec.symbolic()
    rng = np.random.default_rng(len(model) * 7 + len(side))
    terms_sym = S.slow_manifold_terms(sym, side, 2)
    for _ in range(3):
        values = {name: float(rng.uniform(0.5, 2.0)) for name in sym.parameter_names}
        eps, om = float(rng.uniform(0.01, 0.1)), float(rng.uniform(0.3, 3.0))
        num = S.to_numeric(sym, values, eps=eps)
        terms_num = slow_manifold_terms(num, side, 2, om)
        x, tt = rng.normal(size=sym.n_slow), float(rng.uniform(0, 10))
        subs = {S.parameter_symbol(k): v for k, v in values.items()}
        subs.update({s: float(v) for s, v in zip(sym.slow, x)})
        subs.update({S.t: tt, S.Omega: om})
        for order in range(3):
            expected = np.array(sympy.Matrix(terms_sym[order]).subs(subs).evalf(), dtype=float).ravel()
            H, V = terms_num[order]
            got = H @ x + V @ basis(tt, om, num.forcing.n_harmonics)
            np.testing.assert_allclose(got, expected, rtol=1e-10, atol=1e-12)
