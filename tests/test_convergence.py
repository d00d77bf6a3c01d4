"""Tests of the convergence LMI (pwlreduce.reduction.convergence): a common quadratic Lyapunov function.

Reference values: closed forms (the spectral abscissa of one matrix; the Shorten–Narendra test for
two matrices with a rank-one difference: a CQLF exists iff A₁A₂ has no negative real eigenvalue;
for two oscillators [[0, 1], [-k±, -c]] this is c > |√k⁻ − √k⁺|), an unstable switching signal
for a pair without CQLF, and every certificate re-checked here with scipy/numpy eigenvalues.
"""

import dataclasses
import json
import warnings

import numpy as np
import pytest
import scipy.linalg as sla
from systems import quarter_car_blocks, random_continuous_system

from pwlreduce import DimensionError, NonFiniteError, ParameterError
from pwlreduce.reduction import build_model
from pwlreduce.reduction.convergence import (
    ConvergenceResult,
    check_convergence,
    common_lyapunov,
    dual_value,
    lyapunov_decay_rate,
    model_matrices,
)

try:
    from pwlreduce.models import bilinear_damping, bilinear_stiffness
except ImportError:  # pragma: no cover - models.py not there yet
    bilinear_damping, bilinear_stiffness = quarter_car_blocks, None

ROMS = ("critical", "discontinuous", "min", "max")


def certified_rate(P, matrices):
    """Independent check: min over i of −½ λ_max of the pencil (AᵢᵀP + PAᵢ, P) (scipy's eigh)."""
    P = 0.5 * (P + P.T)
    assert np.all(np.linalg.eigvalsh(P) > 0)
    return min(-0.5 * np.max(sla.eigh(A.T @ P + P @ A, P, eigvals_only=True)) for A in matrices)


def assert_certificate(res, matrices, rel=1e-6):
    """The returned P proves the reported margin (up to round-off relative to the time scale)."""
    assert res.feasible and res.status == "feasible" and res.P is not None
    np.testing.assert_allclose(res.P, res.P.T, atol=0)
    rate = certified_rate(res.P, matrices)
    assert rate >= res.margin - rel * res.time_scale
    assert 0 < res.margin <= res.upper_bound * (1 + 1e-9)


def shorten_narendra(A1, A2) -> bool:
    """CQLF of Hurwitz A1, A2 with rank(A1 − A2) = 1 ⇔ A1 A2 has no negative real eigenvalue."""
    assert np.linalg.matrix_rank(A1 - A2) == 1
    ev = np.linalg.eigvals(A1 @ A2)
    return not np.any((np.abs(ev.imag) <= 1e-9 * np.abs(ev)) & (ev.real < 0))


# -- single matrices: closed forms ------------------------------------------------------------
def test_single_normal_matrix_margin_is_its_decay_rate():
    res = common_lyapunov(np.diag([-1.0, -2.0, -5.0]))
    assert res.feasible and res.margin == pytest.approx(1.0, rel=1e-9)
    assert res.upper_bound == pytest.approx(1.0)
    assert_certificate(res, [np.diag([-1.0, -2.0, -5.0])])


@pytest.mark.parametrize(
    "A, rate",
    [
        (np.array([[-1.0, 2.0], [0.0, -3.0]]), 1.0),  # non-normal, diagonalisable
        (np.array([[-0.3, 4.0], [-1.0, -0.3]]), 0.3),  # damped oscillator, eigenvalues −0.3 ± 2j
    ],
)
def test_single_matrix_margin_reaches_spectral_abscissa(A, rate):
    res = common_lyapunov(A, rtol=1e-4)
    assert_certificate(res, [A])
    assert res.margin == pytest.approx(rate, rel=2e-3)
    assert res.upper_bound == pytest.approx(rate, rel=1e-12)


def test_margin_is_invariant_under_coordinates_and_scales_with_time():
    A = np.array([[-0.3, 4.0], [-1.0, -0.3]])
    T = np.array([[1e3, 1.0], [0.0, 1e-2]])
    B = T @ A @ np.linalg.inv(T)  # badly scaled coordinates, same dynamics
    ra, rb = common_lyapunov(A, rtol=1e-4), common_lyapunov(B, rtol=1e-4)
    assert rb.margin == pytest.approx(ra.margin, rel=2e-3)
    assert_certificate(rb, [B])
    rc = common_lyapunov(50.0 * A, rtol=1e-4)  # time 50× faster
    assert rc.margin == pytest.approx(50.0 * ra.margin, rel=2e-3)


def test_unstable_matrix_is_infeasible():
    A = np.array([[0.1, 1.0], [-1.0, 0.0]])
    res = common_lyapunov(A)
    assert not res.feasible and res.status == "infeasible" and res.P is None
    assert res.upper_bound < 0 and res.margin < 0
    assert "not Hurwitz" in res.message


@pytest.mark.parametrize("damping", [0.0, 1e-9])
def test_marginal_cases_are_inconclusive(damping):
    # a centre (margin 0) and a solver-"optimal" margin of 1e-9 relative to the time scale 1
    A = np.array([[-damping, 1.0], [-1.0, -damping]])
    res = common_lyapunov(A)
    assert not res.feasible and res.status == "inconclusive" and res.P is None
    assert abs(res.margin) <= res.threshold
    assert "inconclusive" in res.message


def test_margin_rtol_zero_accepts_tiny_but_certified_margin():
    A = np.array([[-1e-9, 1.0], [-1.0, -1e-9]])
    res = common_lyapunov(A, margin_rtol=0.0)
    assert res.feasible and res.margin == pytest.approx(1e-9, rel=1e-3)
    assert certified_rate(res.P, [A]) > 0


# -- pairs ------------------------------------------------------------------------------------
def test_stable_pair_without_common_lyapunov_function():
    A1 = np.array([[-0.1, 1.0], [-2.0, -0.1]])
    A2 = np.array([[-0.1, 2.0], [-1.0, -0.1]])
    assert np.all(np.linalg.eigvals(A1).real < 0) and np.all(np.linalg.eigvals(A2).real < 0)
    # the switched system is unstable: switching every 1.1 time units grows (spectral radius > 1),
    # so no common quadratic Lyapunov function can exist
    monodromy = sla.expm(1.1 * A2) @ sla.expm(1.1 * A1)
    assert np.max(np.abs(np.linalg.eigvals(monodromy))) > 1.5
    res = common_lyapunov([A1, A2])
    assert not res.feasible and res.status == "infeasible" and res.P is None
    assert res.margin < 0 < res.upper_bound
    # the pair certificate: A1 A2 has a negative real eigenvalue
    i, j, lam = res.pair
    assert lam < 0 and np.min(np.abs(np.linalg.eigvals([A1, A2][i] @ [A1, A2][j]) - lam)) < 1e-12
    # the dual certificate (without the pair test), checked here: Zᵢ ⪰ 0 and Σ(AᵢZᵢ + ZᵢAᵢᵀ) ≻ 0
    res = common_lyapunov([A1, A2], pair_test=False)
    assert res.status == "infeasible" and res.pair is None
    Z = res.dual
    assert Z is not None and len(Z) == 2 and res.dual_cond_bound == float("inf")
    for Zi in Z:
        assert np.min(np.linalg.eigvalsh(Zi)) >= -1e-12 * np.max(np.linalg.eigvalsh(Zi))
    S = sum(A @ Zi + Zi @ A.T for A, Zi in zip((A1, A2), Z))
    assert np.min(np.linalg.eigvalsh(0.5 * (S + S.T))) > 1e-6 * np.linalg.norm(S)
    assert dual_value([A1, A2], Z) > 0 and dual_value(res.matrices, Z, res.dual_level) > 0


@pytest.mark.parametrize("seed", range(8))
def test_rank_one_pairs_agree_with_shorten_narendra(seed):
    rng = np.random.default_rng(seed)
    for _ in range(4):
        k1, k2 = np.exp(rng.uniform(-1, 2, size=2))
        c = np.exp(rng.uniform(-2.5, 0.5))
        A1, A2 = (np.array([[0.0, 1.0], [-k, -c]]) for k in (k1, k2))
        expected = c > abs(np.sqrt(k2) - np.sqrt(k1))  # closed form of the A1 A2 criterion here
        if abs(c - abs(np.sqrt(k2) - np.sqrt(k1))) < 0.02 * c:
            continue  # too close to the boundary for a strict answer either way
        assert shorten_narendra(A1, A2) == expected
        res = common_lyapunov([A1, A2], rtol=1e-2)
        assert res.status == ("feasible" if expected else "infeasible"), (k1, k2, c, res.message)
        if expected:
            assert_certificate(res, [A1, A2])


@pytest.mark.parametrize("eps", [0.1, 0.01])
def test_random_full_models_agree_with_the_rank_one_criterion(eps):
    """Random continuous CPWL full models (two regions, K⁻ − K⁺ of rank one, stiff as 1/ε)."""
    rng = np.random.default_rng(int(eps * 1e4))  # seeds with both outcomes at ε = 0.1 and 0.01
    for _ in range(8):
        system = random_continuous_system(rng, eps=eps)
        A, _ = model_matrices(build_model(system, "full"))
        hurwitz = all(np.max(np.linalg.eigvals(M).real) < 0 for M in A)
        expected = "feasible" if hurwitz and shorten_narendra(*A) else "infeasible"
        res = common_lyapunov(A, rtol=1e-2)
        assert res.status == expected, res.message
        if expected == "feasible":
            assert_certificate(res, A)


def test_equal_regions_are_merged():
    A = np.array([[-1.0, 0.5], [0.0, -2.0]])
    res = common_lyapunov(np.stack([A, A, A.copy()]))
    assert res.n_regions == 1 and res.feasible


# -- the paper's models -----------------------------------------------------------------------
@pytest.mark.parametrize("eps", [0.01, 0.1])
def test_bilinear_damping_grid_is_convergent(eps):
    """Sect. 4.2: a CQLF exists for every combination of positive damping coefficients."""
    for c_plus in (0.1, 0.5, 1.8):
        for c_minus in (0.1, 0.5, 1.8):
            system = bilinear_damping(eps=eps, c_plus=c_plus, c_minus=c_minus)
            A, info = model_matrices(build_model(system, "full"))
            assert info["omega_independent"] and info["continuous"]
            res = common_lyapunov(A, rtol=1e-2)
            assert_certificate(res, A)
            # the common rate is close to the slowest subsystem's
            assert res.margin >= 0.9 * res.upper_bound
            if c_plus != c_minus:
                assert shorten_narendra(*A)


def test_bilinear_damping_stiff_limit_is_solved_to_the_bound():
    # eigenvalues ~1/ε = 10⁴ next to a slow rate 0.05: balancing and the rate weight keep it exact
    res = check_convergence(bilinear_damping(eps=1e-4), "full")
    assert res.feasible and res.margin == pytest.approx(res.upper_bound, rel=5e-3)
    assert res.margin == pytest.approx(0.04985, rel=1e-3)


def test_bilinear_damping_defaults_and_roms():
    system = bilinear_damping(eps=0.1)
    expected = {"full": 0.04122, "critical": 0.04987, "discontinuous": 0.04102, "min": 0.02383, "max": 0.02383}
    matrices = {}
    for variant, margin in expected.items():
        A, info = model_matrices(build_model(system, variant))
        assert info["omega_independent"]
        res = check_convergence(A, rtol=1e-3)
        assert_certificate(res, A)
        assert res.margin == pytest.approx(margin, rel=3e-3)
        matrices[variant] = A
    # min and max share their eight linear parts (only the sign table differs)
    assert len(matrices["min"]) == len(matrices["max"]) == 8
    assert all(any(np.allclose(M, K, atol=1e-14) for K in matrices["max"]) for M in matrices["min"])


def test_discontinuous_rom_result_carries_the_caveat():
    res = check_convergence(bilinear_damping(eps=0.1), "discontinuous")
    assert res.feasible and "does not imply convergence" in res.message


def test_min_rom_loses_the_certificate_for_very_unequal_damping():
    # c⁺ = 0.01, c⁻ = 1.8 at ε = 0.01: the full model is convergent, but the min-matched ROM has a
    # linear part (region +, y1 from h_s⁻) with a positive real part: no CQLF can exist
    system = bilinear_damping(eps=0.01, c_plus=0.01, c_minus=1.8)
    assert check_convergence(system, "full", rtol=1e-2).feasible
    res = check_convergence(system, "min", rtol=1e-2)
    assert res.status == "infeasible" and res.upper_bound < 0
    assert max(np.max(np.linalg.eigvals(M).real) for M in res.matrices) > 0


@pytest.mark.skipif(bilinear_stiffness is None, reason="pwlreduce.models not available")
@pytest.mark.parametrize("eps", [0.01, 0.1])
def test_bilinear_stiffness_defaults_have_no_cqlf(eps):
    """Sect. 5: at the defaults (59) no CQLF exists, for the full model and every ROM."""
    system = bilinear_stiffness(eps=eps)
    A, _ = model_matrices(build_model(system, "full"))
    assert not shorten_narendra(*A)  # independent proof: M⁺M⁻ has negative real eigenvalues
    expected_margin = {0.01: -0.1514, 0.1: -0.1283}[eps]
    for variant in ("full",) + ROMS:
        res = check_convergence(system, variant, rtol=1e-2)
        assert res.status == "infeasible" and not res.feasible and res.P is None, (variant, res.message)
        assert res.pair is not None and res.upper_bound > 0  # every region is stable, yet no CQLF
        if variant == "full":
            assert res.margin == pytest.approx(expected_margin, rel=6e-2)  # INFEASIBLE_RTOL = 5 %
    # the dual alone proves it too, for every P (stiff full model included)
    res = check_convergence(system, "full", rtol=1e-2, pair_test=False)
    assert res.status == "infeasible" and res.dual is not None and res.dual_cond_bound >= 1e10


@pytest.mark.skipif(bilinear_stiffness is None, reason="pwlreduce.models not available")
def test_bilinear_stiffness_critical_rom_boundary_is_c_equals_sqrt_k_difference():
    # critical ROM: ẋ2 = −k± x1 − c x2 (m = 1): a CQLF exists iff c > √k⁻ − √k⁺ = √2 − 1
    c_star = np.sqrt(2.0) - 1.0
    below = check_convergence(bilinear_stiffness(eps=0.01, c=0.9 * c_star), "critical", rtol=1e-2)
    above = check_convergence(bilinear_stiffness(eps=0.01, c=1.1 * c_star), "critical", rtol=1e-2)
    assert below.status == "infeasible" and above.status == "feasible"
    # ... and the full model follows it at small ε
    assert check_convergence(bilinear_stiffness(eps=0.01, c=1.3 * c_star), "full", rtol=1e-2).feasible
    assert not check_convergence(bilinear_stiffness(eps=0.01, c=0.7 * c_star), "full", rtol=1e-2).feasible


def test_roms_linear_parts_do_not_depend_on_omega():
    # the ROMs' Ω enters only the forcing terms V of the manifolds, never H (model_matrices checks
    # this against a second frequency and warns otherwise)
    system = quarter_car_blocks(eps=0.1)
    for variant in ROMS:
        model = build_model(system, variant)
        A, info = model_matrices(model, omega=0.5)
        assert info["omega_independent"]
        np.testing.assert_allclose(A, distinct := model_matrices(model.runtime(3.0))[0], rtol=0, atol=1e-13)
        assert len(distinct) == len(A)


def test_check_convergence_accepts_runtime_and_matrices():
    model = build_model(quarter_car_blocks(eps=0.1), "full")
    a = check_convergence(model.runtime(0.9), rtol=1e-2)
    b = check_convergence(model.runtime(0.9).M, rtol=1e-2)
    assert a.feasible and b.feasible and a.margin == pytest.approx(b.margin)


# -- the result object and bad input ----------------------------------------------------------
def test_result_is_frozen_and_serialisable():
    res = common_lyapunov(np.array([[-1.0, 1.0], [0.0, -2.0]]))
    assert isinstance(res, ConvergenceResult)
    with pytest.raises(dataclasses.FrozenInstanceError):
        res.margin = 3.0
    doc = json.loads(json.dumps(res.to_dict()))
    assert doc["feasible"] is True and isinstance(doc["margin"], float)
    assert res.summary() == {"feasible": True, "margin": res.margin}
    assert [f.name for f in dataclasses.fields(res)][:6] == ["feasible", "margin", "P", "solver", "status", "message"]


def test_lyapunov_decay_rate():
    A = np.diag([-1.0, -3.0])
    assert lyapunov_decay_rate(np.eye(2), A) == pytest.approx(1.0)
    assert lyapunov_decay_rate(-np.eye(2), A) == float("-inf")
    with pytest.raises(DimensionError, match="'P'"):
        lyapunov_decay_rate(np.eye(3), A)


@pytest.mark.parametrize(
    "matrices, error, match",
    [
        (np.zeros((2, 3)), DimensionError, "shape"),
        ([np.eye(2), np.eye(3)], DimensionError, "same size|ragged|shape"),
        (np.zeros((0, 2, 2)), DimensionError, "n_regions"),
        (np.array([[np.nan, 0.0], [0.0, -1.0]]), NonFiniteError, "NaN"),
        (np.array([[1j, 0], [0, -1]]), ParameterError, "real"),
        ("abc", ParameterError, "numbers"),
    ],
)
def test_bad_matrices(matrices, error, match):
    with pytest.raises(error, match=match):
        common_lyapunov(matrices)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"kappa": 1.0}, "kappa"),
        ({"kappa": "big"}, "kappa"),
        ({"rtol": 0.0}, "rtol"),
        ({"rtol": 2.0}, "rtol"),
        ({"max_iter": -1}, "max_iter"),
        ({"margin_rtol": -1e-3}, "margin_rtol"),
        ({"solver": "NOSUCH"}, "solver"),
        ({"solver": "OSQP"}, "solver"),
    ],
)
def test_bad_options(kwargs, match):
    with pytest.raises(ParameterError, match=match):
        common_lyapunov(-np.eye(2), **kwargs)


def test_bad_model_argument():
    with pytest.raises(ParameterError):
        check_convergence(build_model(quarter_car_blocks(), "full"), omega=-1.0)
    with pytest.raises(ParameterError, match="variant"):
        check_convergence(quarter_car_blocks(), "nosuch")
    with pytest.raises(ParameterError, match="model"):
        model_matrices("not a model")


def test_scs_solver_gives_the_same_answer():
    import cvxpy as cp

    if "SCS" not in cp.installed_solvers():
        pytest.skip("SCS not installed")
    A = np.array([[-1.0, 2.0], [0.0, -3.0]])  # non-normal: P = I is not optimal, the solver is needed
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = common_lyapunov(A, solver="scs", rtol=1e-2)
    assert res.solver == "SCS" and res.feasible
    assert_certificate(res, [A])
    assert res.margin == pytest.approx(1.0, rel=2e-2)
