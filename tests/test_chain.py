"""Tests of pwlreduce.models.chain: the n-DOF slow–fast chain, its registry entry, and its reduction."""

import time

import numpy as np
import pytest

from pwlreduce.errors import ParameterError
from pwlreduce.files.system_file import read_system_text
from pwlreduce.models import MODELS, ModelSpec, bilinear_damping, get_model
from pwlreduce.models.chain import (
    CHAIN_PARAMETERS,
    chain,
    chain_layout,
    chain_parameters,
    chain_physical,
    chain_symbolic,
    chain_toml,
)
from pwlreduce.reduction import build_model
from pwlreduce.reduction.manifolds import critical_continuity_gap, invariance_residual, slow_manifold
from pwlreduce.symbolic import to_numeric
from pwlreduce.system.forcing import basis

RNG = np.random.default_rng(8)

STRUCTURES = [
    dict(n_slow=1, n_fast=1),
    dict(n_slow=3, n_fast=2),
    dict(n_slow=4, n_fast=4, at=3),
    dict(n_slow=5, n_fast=2, at=2),
    dict(n_slow=1, n_fast=1, nonlinearity="spring"),  # frame link
    dict(n_slow=3, n_fast=3, nonlinearity="spring", at=2),
    dict(n_slow=3, n_fast=1, nonlinearity="spring", at=0),
]


def random_physical():
    return {
        name: float(RNG.uniform(0.3, 2.0)) for name in ("m", "k", "c", "c_plus", "c_minus", "k_plus", "k_minus", "R")
    }


# -- the quarter car is the case N_s = N_f = 1 --------------------------------------------------------
@pytest.mark.parametrize("trial", range(4))
def test_one_body_one_wheel_is_the_quarter_car_block_for_block(trial):
    p = {name: float(RNG.uniform(0.2, 2.5)) for name in ("c_plus", "c_minus", "m", "k", "R")}
    eps = float(RNG.uniform(0.005, 0.15))
    ref = bilinear_damping(eps, **p)
    sys_ = chain(eps, n_slow=1, n_fast=1, nonlinearity="damper", at=1, c=float(RNG.uniform(0.1, 1)), **p)
    for side in ("plus", "minus"):
        # every ε-coefficient of every block, including the ε² term of D±
        np.testing.assert_allclose(sys_.K(side).coef, ref.K(side).coef, rtol=1e-15, atol=1e-15)
        assert sys_.K(side).degree == ref.K(side).degree == 2
        for k in range(3):
            for a, b in zip(sys_.blocks(side, k), ref.blocks(side, k)):
                np.testing.assert_allclose(a, b, rtol=1e-15, atol=1e-15)
    np.testing.assert_allclose(sys_.forcing.coef, ref.forcing.coef, rtol=1e-15, atol=1e-15)
    np.testing.assert_array_equal(sys_.normal, ref.normal)
    assert sys_.state_names == ref.state_names == ("x1", "x2", "y1", "y2")
    assert sys_.n_slow == ref.n_slow == 2 and sys_.eps == ref.eps


def test_one_body_quarter_car_reduced_models_are_equal():
    p = dict(c_plus=0.1, c_minus=1.8, m=1.0, k=1.0, R=1.0)
    a, b = chain(0.05, n_slow=1, n_fast=1, **p), bilinear_damping(0.05, **p)
    for variant in ("min", "max", "critical", "far-field"):
        ra, rb = build_model(a, variant).runtime(0.94), build_model(b, variant).runtime(0.94)
        for name in ("M", "N", "S_z", "S_phi", "L", "K", "region_of_signs"):
            np.testing.assert_allclose(getattr(ra, name), getattr(rb, name), rtol=1e-14, atol=1e-14)


# -- independent checks of the assembly -----------------------------------------------------------------
@pytest.mark.parametrize("structure", STRUCTURES, ids=lambda s: "-".join(f"{k}{v}" for k, v in s.items()))
def test_scaled_equations_equal_the_physical_second_order_model(structure):
    """ẋ and ε ẏ of the scaled coordinates from M q̈ + C± q̇ + K±(ε) q = g sin Ωt (assembled separately)."""
    p = random_physical()
    eps, omega = 0.07, 1.3
    sys_ = chain(eps, **structure, **p)
    P = chain_physical(**structure, **p)
    lay = P["layout"]
    N, Nf = lay.n_slow, lay.n_fast
    for _ in range(6):
        z = RNG.normal(size=lay.n_states)
        t = float(RNG.uniform(0, 10))
        region = "plus" if sys_.normal @ z >= 0 else "minus"
        # physical state from the scaled one (Eq. 4 per body and wheel)
        X = z[[lay.displacement(i) for i in range(1, N + 1)]]
        V = z[[lay.velocity(i) for i in range(1, N + 1)]]
        zw = eps * z[[lay.wheel_position(j) for j in range(1, Nf + 1)]]
        zdw = (
            np.array([V[b - 1] for b in lay.wheel_body]) - z[[lay.wheel_relative_velocity(j) for j in range(1, Nf + 1)]]
        )
        q, qd = np.concatenate([X, zw]), np.concatenate([V, zdw])
        force = -P[f"C_{region}"] @ qd - (P[f"K_{region}"] + P["K_tire"] / eps) @ q + P["g"] * np.sin(omega * t)
        acc = force / np.diag(P["M0"] + eps * P["M1"])
        expected = np.zeros(lay.n_states)
        for i in range(1, N + 1):
            expected[lay.displacement(i)] = V[i - 1]
            expected[lay.velocity(i)] = acc[i - 1]
        for j, b in enumerate(lay.wheel_body, start=1):
            expected[lay.wheel_position(j)] = zdw[j - 1]  # ε ẏ1 = ż
            expected[lay.wheel_relative_velocity(j)] = eps * (acc[b - 1] - acc[N + j - 1])  # ε ẏ2 = ε(Ẍ_b − z̈)
        got = sys_.K(region)(eps) @ z + sys_.forcing.matrix(eps, omega) @ basis(t, omega, 1)
        np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("structure", STRUCTURES[:6], ids=lambda s: "-".join(f"{k}{v}" for k, v in s.items()))
def test_symbolic_and_toml_builds_equal_the_numeric_build(structure):
    p = random_physical()
    eps = 0.03
    ref = chain(eps, **structure, **p)
    sym = chain_symbolic(**{k: structure[k] for k in structure if k in ("n_slow", "n_fast", "nonlinearity", "at")})
    used = {k: v for k, v in p.items() if k in sym.parameter_names}
    from_sym = to_numeric(sym, used, eps)
    from_toml = read_system_text(chain_toml(eps, **structure, **p), "chain.toml").build()
    for other in (from_sym, from_toml):
        for side in ("plus", "minus"):
            np.testing.assert_allclose(other.K(side).coef, ref.K(side).coef, rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(other.forcing.matrix(eps, 1.7), ref.forcing.matrix(eps, 1.7), rtol=1e-13, atol=1e-13)
        np.testing.assert_array_equal(other.normal, ref.normal)
        assert other.eps == eps


# -- structure and properties ---------------------------------------------------------------------------------
def test_layout_and_switching():
    lay = chain_layout(5, 2)
    assert lay.wheel_body == (1, 3)
    assert chain_layout(4, 4).wheel_body == (1, 2, 3, 4)
    assert chain_layout(3, 1).wheel_body == (1,)
    s = chain(0.1, n_slow=5, n_fast=2, at=2)
    assert s.n_slow == 10 and s.n_fast == 4 and s.n_states == 14
    assert s.state_names[0] == "x1" and s.state_names[10] == "y1"
    assert np.flatnonzero(s.normal).tolist() == [lay.wheel_relative_velocity(2)]  # fast switching on y4
    sp = chain(0.1, n_slow=5, n_fast=2, nonlinearity="spring", at=3)
    assert sp.normal[lay.displacement(3)] == 1 and sp.normal[lay.displacement(4)] == -1
    assert np.count_nonzero(sp.normal) == 2 and not np.any(sp.normal[10:])  # slow switching
    assert chain(0.1, n_slow=1, n_fast=1, nonlinearity="spring").normal.tolist() == [1, 0, 0, 0]  # frame link
    assert set(lay.describe()) == set(lay.state_names)


@pytest.mark.parametrize("structure", STRUCTURES, ids=lambda s: "-".join(f"{k}{v}" for k, v in s.items()))
def test_fast_subsystem_attracts_and_critical_manifold_is_continuous(structure):
    sys_ = chain(0.02, **structure)
    assert sys_.attracting()
    assert critical_continuity_gap(sys_, omega=1.1) < 1e-10  # Proposition 1


def test_params_round_trip_rebuilds_the_system():
    s = chain(0.05, n_slow=4, n_fast=2, nonlinearity="spring", at=0, k_plus=0.0, k_minus=3.0)
    again = chain(0.05, **s.params)
    for side in ("plus", "minus"):
        np.testing.assert_array_equal(again.K(side).coef, s.K(side).coef)
    assert s.params["nonlinearity"] == 1.0 and s.params["at"] == 0.0


def test_200_states_build_in_milliseconds():
    chain(0.05, n_slow=50, n_fast=50)  # warm up
    t0 = time.perf_counter()
    s = chain(0.05, n_slow=50, n_fast=50, nonlinearity="spring", at=17)
    assert s.n_states == 200 and time.perf_counter() - t0 < 0.5


@pytest.mark.parametrize(
    "kwargs, name",
    [
        (dict(n_slow=2, n_fast=3), "n_fast"),
        (dict(n_slow=0), "n_slow"),
        (dict(n_slow=2.5), "n_slow"),
        (dict(n_slow=3, n_fast=2, at=3), "at"),
        (dict(nonlinearity="spring", n_slow=3, at=3), "at"),
        (dict(nonlinearity="friction"), "nonlinearity"),
        (dict(m=0.0), "m"),
        (dict(k=-1.0), "k"),
        (dict(c_minus=-0.1), "c_minus"),
        (dict(R=float("nan")), "R"),
    ],
)
def test_invalid_parameters_name_the_argument(kwargs, name):
    with pytest.raises(ParameterError, match=f"'{name}'"):
        chain(0.1, **kwargs)


def test_unknown_parameter_lists_the_valid_ones():
    with pytest.raises(ParameterError, match="n_slow, n_fast, m, k"):
        chain(0.1, mass=2.0)
    with pytest.raises(ParameterError, match="pass it as argument 'eps'"):
        chain_parameters(eps=0.1)
    assert CHAIN_PARAMETERS[:2] == ("n_slow", "n_fast")


def test_cli_style_float_values_are_accepted():
    a = chain(0.1, n_slow=3.0, n_fast=2.0, at=2.0, nonlinearity=1.0)  # --set passes floats; 1 = spring
    b = chain(0.1, n_slow=3, n_fast=2, at=2, nonlinearity="spring")
    np.testing.assert_array_equal(a.K_minus.coef, b.K_minus.coef)


# -- registry ------------------------------------------------------------------------------------------------
def test_registry_entry():
    spec = get_model("chain")
    assert spec is MODELS["chain"] and isinstance(spec, ModelSpec) and spec.numeric is not None
    s = spec.build(values={"n_slow": 3, "n_fast": 2, "c_minus": 0.9})
    assert s.n_states == 10 and s.eps == spec.eps and s.params["c_minus"] == 0.9
    assert spec.build(eps=0.02, values={}).eps == 0.02
    assert spec.symbolic().name == "chain"  # the default structure
    with pytest.raises(ParameterError, match="valid parameters"):
        spec.build(values={"n_bodies": 3})
    # the paper's models still build through sympy
    assert MODELS["bilinear-damping"].numeric is None
    assert get_model("bilinear-damping").build(values={"m": 1.5}).params["m"] == 1.5


# -- the reduction of Sect. 3 applied to the chain, with its validation -----------------------------------------
def _steady_amplitude(model, omega):
    from pwlreduce.periodic import shoot

    orbit = shoot(model, omega)
    return float(orbit.maxima[list(orbit.output_names).index("x1")])


def test_linear_chain_frc_equals_the_transfer_function():
    """With c⁺ = c⁻ the chain is linear: its steady amplitude of X_1 is |H(iΩ)| of the physical model."""
    kw = dict(n_slow=3, n_fast=2, c=0.3, c_plus=0.3, c_minus=0.3, m=1.2, k=0.9, R=0.7)
    eps = 0.05
    full = build_model(chain(eps, **kw), "full")
    P = chain_physical(**kw)
    for omega in (0.5, 1.3):
        Z = -(omega**2) * (P["M0"] + eps * P["M1"]) + 1j * omega * P["C_plus"] + P["K_plus"] + P["K_tire"] / eps
        ref = abs(np.linalg.solve(Z, P["g"].astype(complex))[0])
        assert _steady_amplitude(full, omega) == pytest.approx(ref, rel=1e-10)


@pytest.mark.parametrize(
    "structure",
    [
        dict(n_slow=2, n_fast=2, c=0.2),
        dict(n_slow=3, n_fast=1, nonlinearity="spring", at=0, c=0.2, k_plus=0.5, k_minus=1.5),
    ],
    ids=["damper", "spring-frame"],
)
def test_reduced_chain_converges_to_the_full_chain(structure):
    """Order-1 half-manifolds: invariance residual O(ε²); FRC error E(Ω) of the min/max ROMs O(ε)."""
    worst = {}
    for eps in (0.04, 0.01):
        s = chain(eps, **structure)
        res = [invariance_residual(s, slow_manifold(s, side, 1, 1.0)) for side in ("plus", "minus")]
        worst[eps] = {"residual": max(res)}
        full = build_model(s, "full")
        for variant in ("min", "max"):
            rom = build_model(s, variant)
            assert rom.n_states == s.n_slow
            errors = []
            for omega in (0.6, 1.0, 1.4):
                u = _steady_amplitude(full, omega)
                errors.append(abs(u - _steady_amplitude(rom, omega)) / u)
            worst[eps][variant] = max(errors)
    assert worst[0.04]["residual"] / worst[0.01]["residual"] > 12  # O(ε²): 16 ideally
    for variant in ("min", "max"):
        assert worst[0.01][variant] < 0.01
        assert worst[0.04][variant] / worst[0.01][variant] > 2.5  # at least O(ε)


def test_symbolic_for_selects_the_structure():
    sym, rest = get_model("chain").symbolic_for({"n_slow": 3.0, "n_fast": 1.0, "m": 2.0})
    assert sym.n_slow == 6 and sym.n_fast == 2 and rest == {"m": 2.0}
    num = to_numeric(sym, rest, 0.1)
    np.testing.assert_allclose(num.K_plus.coef, chain(0.1, n_slow=3, n_fast=1, m=2.0).K_plus.coef, atol=1e-15)
    sym2, rest2 = get_model("bilinear-damping").symbolic_for({"m": 2.0})
    assert sym2.name == "bilinear-damping" and rest2 == {"m": 2.0}
