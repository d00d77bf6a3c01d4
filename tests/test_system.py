import warnings

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from systems import quarter_car_blocks, random_continuous_system

from pwlreduce import (
    ContinuityError,
    CPWLSystem,
    DimensionError,
    Forcing,
    LargeEpsilonWarning,
    NonFiniteError,
    ParameterError,
    RepellingManifoldWarning,
    SingularFastBlockError,
    SwitchingNormalError,
)
from pwlreduce.reduction.manifolds import critical_continuity_gap

A = np.array([[0.0, 1.0], [-1.0, 0.0]])
B = np.array([[0.0, 0.0], [0.0, -0.1]])
C = np.array([[0.0, 1.0], [-1.0, 0.0]])
D = np.array([[0.0, -1.0], [1.0, -0.1]])
NORMAL = [0, 0, 0, 1.0]


def test_from_blocks_assembles_K():
    sysm = quarter_car_blocks(eps=0.1)
    Kp = sysm.K_plus(0.1)
    assert Kp[1, 2] == pytest.approx(0.1)  # ε k/m y1 in f2 (Eq. 6)
    assert Kp[3, 2] == pytest.approx(1 + 0.1 + 0.01)  # k/m (1 + ε + ε²) y1 in g2
    assert sysm.n_slow == 2 and sysm.n_fast == 2
    assert sysm.state_names == ("x1", "x2", "y1", "y2")


def test_wrong_shape_names_argument():
    with pytest.raises(DimensionError, match="B_plus.*shape \\(2, 2\\)"):
        CPWLSystem.from_blocks(A, np.zeros((3, 2)), C, D, NORMAL, 0.1)
    with pytest.raises(DimensionError, match="normal"):
        CPWLSystem.from_blocks(A, B, C, D, [0, 1.0], 0.1)
    with pytest.raises(DimensionError, match="forcing"):
        CPWLSystem.from_blocks(A, B, C, D, NORMAL, 0.1, Forcing.zero(3))


def test_non_finite_entries():
    bad = A.copy()
    bad[0, 0] = np.nan
    with pytest.raises(NonFiniteError, match="'A'"):
        CPWLSystem.from_blocks(bad, B, C, D, NORMAL, 0.1)
    with pytest.raises(NonFiniteError, match="normal"):
        CPWLSystem.from_blocks(A, B, C, D, [0, 0, np.inf, 1], 0.1)


@pytest.mark.parametrize("eps", [0.0, -0.1, np.nan, "abc"])
def test_bad_eps(eps):
    with pytest.raises(ParameterError, match="eps"):
        CPWLSystem.from_blocks(A, B, C, D, NORMAL, eps)


def test_singular_fast_block():
    with pytest.raises(SingularFastBlockError, match="D\\+ at ε = 0 is singular"):
        CPWLSystem.from_blocks(A, B, C, np.array([[1.0, 1.0], [1.0, 1.0]]), [0, 0, 1.0, 0], 0.1)


def test_discontinuous_fields_name_the_entries():
    Dm = D.copy()
    Dm[1, 0] = 2.0  # column 0 is y1, but the switch is on y2
    with pytest.raises(ContinuityError, match=r"D\[1,0\]"):
        CPWLSystem.from_blocks(A, B, C, (D, Dm), NORMAL, 0.1)
    # differences in the switching column are fine
    Dm = D.copy()
    Dm[1, 1] = -0.5
    CPWLSystem.from_blocks(A, B, C, (D, Dm), NORMAL, 0.1)


def test_zero_normal():
    with pytest.raises(SwitchingNormalError, match="zero"):
        CPWLSystem.from_blocks(A, B, C, D, [0, 0, 0, 0], 0.1)


def test_warnings():
    with pytest.warns(LargeEpsilonWarning, match="not small"):
        CPWLSystem.from_blocks(A, B, C, D, NORMAL, 0.25)
    with pytest.warns(RepellingManifoldWarning, match="not attracting"):
        CPWLSystem.from_blocks(A, B, C, np.array([[0.0, -1.0], [1.0, 0.1]]), NORMAL, 0.1)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        quarter_car_blocks(eps=0.1)


def test_from_regions_matches_from_blocks():
    ref = quarter_car_blocks(eps=0.05)
    # user ordering (y2, x1, y1, x2)
    order = [3, 0, 2, 1]
    P = np.eye(4)[order]
    Kp = [P @ ref.K_plus.term(k) @ P.T for k in range(ref.K_plus.degree + 1)]
    Km = [P @ ref.K_minus.term(k) @ P.T for k in range(ref.K_minus.degree + 1)]
    frc = Forcing(np.einsum("ab,ijbk->ijak", P, ref.forcing.coef))
    normal = P @ ref.normal
    user = CPWLSystem.from_regions(
        Kp, Km, slow=[1, 3], fast=[2, 0], normal=normal, eps=0.05, forcing=frc, state_names=["y2", "x1", "y1", "x2"]
    )
    assert user.state_names == ("x1", "x2", "y1", "y2")
    np.testing.assert_allclose(user.K_plus.coef, ref.K_plus.coef)
    np.testing.assert_allclose(user.forcing.coef, ref.forcing.coef)
    with pytest.raises(DimensionError, match="slow.*fast"):
        CPWLSystem.from_regions(Kp, Km, slow=[0, 1], fast=[1, 2], normal=normal, eps=0.05)


def test_normal_form_mixed_switching_is_equivalent():
    rng = np.random.default_rng(3)
    sysm = random_continuous_system(rng, 2, 2, eps=0.02, normal=[0.5, -1.0, 0.3, 2.0])
    nf = sysm.normal_form()
    assert nf.fast_switching and nf.pivot == 1
    np.testing.assert_allclose(nf.system.normal, [0, 0, 0, 1.0])
    T = nf.T
    for side in ("plus", "minus"):
        M, N = sysm.first_order_matrices(side, 1.3)
        Mt, Nt = nf.system.first_order_matrices(side, 1.3)
        np.testing.assert_allclose(Mt, T @ M @ np.linalg.inv(T), atol=1e-12)
        np.testing.assert_allclose(Nt, T @ N, atol=1e-12)


def test_normal_form_slow_switching_is_identity():
    rng = np.random.default_rng(4)
    sysm = random_continuous_system(rng, 2, 2, normal=[1.0, 0.5, 0, 0])
    nf = sysm.normal_form()
    assert not nf.fast_switching
    np.testing.assert_array_equal(nf.T, np.eye(4))


@given(seed=st.integers(0, 2**32 - 1), n_slow=st.integers(1, 3), n_fast=st.integers(1, 3))
def test_proposition_1_on_random_continuous_systems(seed, n_slow, n_fast):
    rng = np.random.default_rng(seed)
    sysm = random_continuous_system(rng, n_slow, n_fast)
    assert critical_continuity_gap(sysm, omega=1.7) < 1e-9


@given(seed=st.integers(0, 2**32 - 1), n_slow=st.integers(1, 3), n_fast=st.integers(1, 3))
def test_continuity_check_rejects_random_discontinuous_systems(seed, n_slow, n_fast):
    rng = np.random.default_rng(seed)
    good = random_continuous_system(rng, n_slow, n_fast)
    n = good.n_states
    nrm = good.normal / np.linalg.norm(good.normal)
    # a perturbation orthogonal to the normal: changes the field on Σ
    w = rng.normal(size=n)
    w -= (w @ nrm) * nrm
    Km = good.K_minus.term(0) + 0.1 * np.outer(rng.normal(size=n), w)
    with pytest.raises(ContinuityError):
        CPWLSystem(good.n_slow, good.K_plus, Km, good.forcing, good.normal, good.eps)
