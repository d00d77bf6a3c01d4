"""Tests of pwlreduce.models: the paper's systems (Eqs. 6 and 45), defaults, registry."""

import numpy as np
import pytest

from pwlreduce import CPWLSystem
from pwlreduce.errors import ParameterError
from pwlreduce.models import (
    MODELS,
    ModelSpec,
    bilinear_damping,
    bilinear_damping_symbolic,
    bilinear_stiffness,
    bilinear_stiffness_symbolic,
    get_model,
)
from pwlreduce.symbolic import SymbolicSystem
from pwlreduce.system.forcing import basis

RNG = np.random.default_rng(20240611)


def random_values(names):
    return {name: float(RNG.uniform(0.3, 2.5)) for name in names}


def damping_K(p, side, eps):
    """[[A, B±], [C, D±]] of Eq. (6), written out by hand."""
    k, m, cs = p["k"], p["m"], p["c_plus" if side == "plus" else "c_minus"]
    return np.array(
        [
            [0, 1, 0, 0],
            [-k / m, 0, eps * k / m, -cs / m],
            [0, 1, 0, -1],
            [-(1 + eps) * k / m, 0, (1 + eps) * eps * k / m + k / m, -(1 + eps) * cs / m],
        ]
    )


def stiffness_K(p, side):
    """[[A±, B], [C±, D]] of Eq. (45), written out by hand."""
    k, m, c, ks = p["k"], p["m"], p["c"], p["k_plus" if side == "plus" else "k_minus"]
    return np.array(
        [
            [0, 1, 0, -1],
            [-ks / m, -c / m, 0, c / m],
            [0, 0, 0, 1],
            [ks / m, c / m, -k / m, -c / m],
        ]
    )


@pytest.mark.parametrize("trial", range(3))
def test_damping_blocks_match_eq6(trial):
    p = random_values(["c_plus", "c_minus", "m", "k", "R"])
    eps = float(RNG.uniform(0.005, 0.15))
    sys_ = bilinear_damping(eps, **p)
    for side in ("plus", "minus"):
        K = sys_.K(side)
        # ε-coefficients, e.g. B± has ε k/m in row 2, column 1
        for j in range(4):
            e = float(RNG.uniform(-1, 1))
            np.testing.assert_allclose(K(e), damping_K(p, side, e), rtol=1e-13, atol=1e-14)
        A, B, C, D = sys_.blocks(side, 1)
        assert B[1, 0] == pytest.approx(p["k"] / p["m"])
        assert D[1, 0] == pytest.approx(p["k"] / p["m"])
        assert sys_.blocks(side, 2)[3][1, 0] == pytest.approx(p["k"] / p["m"])
        assert sys_.K(side).degree == 2
        np.testing.assert_allclose(sys_.blocks(side)[0], damping_K(p, side, eps)[:2, :2])
    np.testing.assert_array_equal(sys_.normal, [0, 0, 0, 1])
    # forcing: k/m (y1 − R sin Ωt) in the second fast row, nothing else
    for om in (0.4, 1.7):
        for tt in (0.0, 0.9):
            expected = np.array([0, 0, 0, -p["k"] / p["m"] * p["R"] * np.sin(om * tt)])
            got = sys_.forcing.matrix(eps, om) @ basis(tt, om, sys_.forcing.n_harmonics)
            np.testing.assert_allclose(got, expected, atol=1e-14)


@pytest.mark.parametrize("trial", range(3))
def test_stiffness_blocks_match_eq45(trial):
    p = random_values(["k_plus", "k_minus", "k", "c", "m", "R"])
    sys_ = bilinear_stiffness(0.01, **p)
    for side in ("plus", "minus"):
        assert sys_.K(side).degree == 0
        np.testing.assert_allclose(sys_.K(side).term(0), stiffness_K(p, side), rtol=1e-13)
    np.testing.assert_array_equal(sys_.normal, [1, 0, 0, 0])
    # forcing −R Ω cos Ωt in the first fast row: coefficient of Ω¹ ε⁰
    assert sys_.forcing.coef.shape[:2] == (1, 2)
    expected = np.zeros((4, 3))
    expected[2, 1] = -p["R"]
    np.testing.assert_allclose(sys_.forcing.coef[0, 1], expected)
    np.testing.assert_allclose(sys_.forcing.coef[0, 0], 0.0)


def test_paper_defaults():
    d = bilinear_damping()
    assert isinstance(d, CPWLSystem)
    assert d.eps == 0.1  # Fig. 7
    assert dict(d.params) == {"R": 1.0, "c_minus": 0.5, "c_plus": 0.1, "k": 1.0, "m": 1.0}  # Eq. (42)
    s = bilinear_stiffness()
    assert s.eps == 0.01  # Eq. (59), Fig. 11
    assert dict(s.params) == {"R": 1.0, "c": 0.1, "k": 1.0, "k_minus": 2.0, "k_plus": 1.0, "m": 1.0}
    for sys_ in (d, s):
        assert sys_.state_names == ("x1", "x2", "y1", "y2")
        assert sys_.n_slow == 2 and sys_.n_fast == 2
        assert sys_.attracting()
    assert d.name == "bilinear-damping" and s.name == "bilinear-stiffness"


def test_every_parameter_settable_and_unknown_rejected():
    sys_ = bilinear_damping(0.05, c_plus=1.8, c_minus=0.01, m=2.0, k=3.0, R=0.5)
    assert dict(sys_.params) == {"R": 0.5, "c_minus": 0.01, "c_plus": 1.8, "k": 3.0, "m": 2.0}
    with pytest.raises(ParameterError, match="unknown parameter 'c'") as info:
        bilinear_damping(c=0.3)
    assert "c_minus, c_plus" in str(info.value)
    with pytest.raises(ParameterError, match="k_minus"):
        bilinear_stiffness(k_minu=2.0)


def test_symbolic_constructors_are_cached():
    assert bilinear_damping_symbolic() is bilinear_damping_symbolic()
    assert isinstance(bilinear_stiffness_symbolic(), SymbolicSystem)
    assert bilinear_stiffness_symbolic().switching == bilinear_stiffness_symbolic().slow[0]
    assert bilinear_damping_symbolic().switching == bilinear_damping_symbolic().fast[1]


def test_registry():
    assert set(MODELS) == {"bilinear-damping", "bilinear-stiffness", "chain", "half-car", "clearance", "full-car"}
    for name, spec in MODELS.items():
        assert isinstance(spec, ModelSpec)
        symbolic, eps, description = spec[:3]
        assert isinstance(description, str) and description
        if symbolic is None:  # several elements: numeric only (tests/test_hinge_models.py)
            assert spec.numeric is not None and spec.build().name == name and spec.build().eps == eps
            continue
        assert symbolic().name == name
        built = spec.build(values={"m": 1.5})
        assert built.eps == eps and built.params["m"] == 1.5
    assert get_model("bilinear_stiffness") is MODELS["bilinear-stiffness"]
    assert get_model("bilinear-damping").eps == 0.1
    assert get_model("bilinear-stiffness").build(eps=0.02).eps == 0.02


def test_get_model_unknown_lists_names():
    with pytest.raises(ParameterError, match="bilinear-damping, bilinear-stiffness"):
        get_model("quarter-car")


def test_numeric_models_agree_with_set_values():
    """--set NAME=VALUE maps onto to_numeric's values."""
    spec = get_model("bilinear-stiffness")
    a = spec.build(values={"k_minus": 3.0})
    b = bilinear_stiffness(k_minus=3.0)
    np.testing.assert_array_equal(a.K_minus.coef, b.K_minus.coef)
    assert a.K_minus.coef[0, 1, 0] == -3.0


@pytest.mark.parametrize("name", ["bilinear-damping", "bilinear-stiffness"])
def test_direct_numeric_form_equals_the_symbolic_one(name):
    """The sympy-free builders of the paper's models give the systems of to_numeric, entry for entry."""
    from pwlreduce.symbolic import to_numeric

    spec = MODELS[name]
    rng = np.random.default_rng(7)
    defaults = spec.symbolic().parameter_values()
    for trial in range(12):
        values = {k: float(rng.uniform(0.2, 3.0)) for k in defaults} if trial else {}
        eps = float(rng.uniform(0.005, 0.15))
        a, b = spec.direct(eps, values), to_numeric(spec.symbolic(), values, eps)
        for side in ("plus", "minus"):
            np.testing.assert_array_equal(a.K(side).coef, b.K(side).coef)
        np.testing.assert_array_equal(a.forcing.coef, b.forcing.coef)
        np.testing.assert_array_equal(a.normal, b.normal)
        assert (a.n_slow, a.eps, a.state_names, a.name) == (b.n_slow, b.eps, b.state_names, b.name)
        assert list(a.params.items()) == list(b.params.items())
    with pytest.raises(ParameterError, match=f"unknown parameter 'mass' for model '{name}'"):
        spec.build(0.01, {"mass": 1.0})
    with pytest.raises(ParameterError, match="must be a finite number"):
        spec.build(0.01, {"m": float("nan")})
