import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from systems import quarter_car_blocks, random_continuous_system

from pwlreduce import ParameterError
from pwlreduce.reduction import build_model, full_model, reduce
from pwlreduce.reduction.manifolds import slow_manifold


def field_jump_on_surfaces(rt, rng, n_points=100):
    """Largest |f(z + δn) − f(z − δn)| / δ-free jump over random points of every surface."""
    worst = 0.0
    for j in range(rt.n_surfaces):
        sz = rt.S_z[j]
        if not np.any(sz):
            continue
        for _ in range(n_points):
            t = rng.uniform(0, rt.period)
            z = rng.normal(size=rt.n_states) * 2
            z = z - (sz @ z + rt.S_phi[j] @ rt.phi(t)) / (sz @ sz) * sz
            d = 1e-9 * sz / np.linalg.norm(sz)
            worst = max(worst, np.max(np.abs(rt.rhs(t, z + d) - rt.rhs(t, z - d))))
    return worst


@pytest.mark.parametrize("variant", ["critical", "min", "max", ("min", "max"), ("plus", "min")])
def test_quarter_car_roms_are_continuous(variant):
    rt = reduce(quarter_car_blocks(eps=0.1), variant).runtime(0.94)
    assert rt.continuous
    assert field_jump_on_surfaces(rt, np.random.default_rng(0)) < 1e-6


def test_discontinuous_rom_jumps_and_is_flagged():
    model = reduce(quarter_car_blocks(eps=0.1), "discontinuous")
    rt = model.runtime(0.94)
    assert not model.continuous and rt.jumps.all()
    assert field_jump_on_surfaces(rt, np.random.default_rng(0)) > 1e-3
    # its switching condition is x2 = 0, the critical manifold's (Eq. 10)
    np.testing.assert_allclose(rt.S_z[0], [0, 1], atol=1e-14)


def test_critical_rom_is_eq_11():
    sysm = quarter_car_blocks(eps=0.1)
    rt = reduce(sysm, "critical").runtime(0.94)
    # on the critical manifold y2 = x2, so ẋ2 = -k/m x1 - c± x2 with no forcing (the paper's remark)
    x, t = np.array([0.3, 0.7]), 1.1
    np.testing.assert_allclose(rt.rhs(t, x), [0.7, -0.3 - 0.1 * 0.7], atol=1e-14)
    np.testing.assert_allclose(rt.rhs(t, -x), [-0.7, 0.3 + 0.5 * 0.7], atol=1e-14)


def test_min_rom_matches_eq_39_pointwise():
    sysm = quarter_car_blocks(eps=0.1)
    om = 0.94
    rt = reduce(sysm, "min").runtime(om)
    hp, hm = slow_manifold(sysm, "plus", 1, om), slow_manifold(sysm, "minus", 1, om)
    rng = np.random.default_rng(2)
    for _ in range(200):
        x, t = rng.normal(size=2), rng.uniform(0, 10)
        y = np.minimum(hp(x, t), hm(x, t))  # Eq. (40) with min
        c = 0.1 if y[1] >= 0 else 0.5  # Eq. (41)
        expected = [x[1], -(x[0] - 0.1 * y[0]) - c * y[1]]  # Eq. (39)
        np.testing.assert_allclose(rt.rhs(t, x), expected, atol=1e-13)
        np.testing.assert_allclose(rt.lift(x, t), np.concatenate([x, y]), atol=1e-13)


def test_subsystem_table_has_the_papers_eight_rows():
    table = reduce(quarter_car_blocks(eps=0.1), "min").subsystem_table(0.94)
    assert len(table.rows) == 8
    combos = {(r["fast"]["y1"], r["fast"]["y2"], r["region"]) for r in table.rows}
    assert combos == {(a, b, c) for a in ("h_s1+", "h_s1-") for b in ("h_s2+", "h_s2-") for c in "+-"}
    # Table 1, first row: h_s2+ < h_s2-, h_s2+ > 0, h_s1+ < h_s1- → (h_s1+, c+, h_s2+)
    row = next(r for r in table.rows if r["fast"] == {"y1": "h_s1+", "y2": "h_s2+"} and r["region"] == "+")
    assert set(row["conditions"]) == {"h_s1+ < h_s1-", "h_s2+ < h_s2-", "h_s2+ >= 0"}
    text = str(table)
    assert "h_s2+ >= 0" in text and text.count("\n") == 9


@given(
    seed=st.integers(0, 2**32 - 1),
    n_slow=st.integers(1, 3),
    n_fast=st.integers(1, 3),
    mixed=st.booleans(),
    rule=st.sampled_from(["min", "max", "critical"]),
)
def test_random_roms_are_continuous(seed, n_slow, n_fast, mixed, rule):
    rng = np.random.default_rng(seed)
    n = n_slow + n_fast
    normal = rng.normal(size=n) if mixed else np.r_[rng.normal(size=n_slow), np.zeros(n_fast)]
    sysm = random_continuous_system(rng, n_slow, n_fast, eps=0.02, normal=normal)
    rt = reduce(sysm, rule).runtime(1.3)
    assert field_jump_on_surfaces(rt, rng, 20) < 1e-5


def test_lift_maps_back_to_user_coordinates_for_mixed_switching():
    rng = np.random.default_rng(8)
    sysm = random_continuous_system(rng, 2, 2, eps=0.02, normal=[0.4, 0.2, -1.0, 0.7])
    model = reduce(sysm, ("plus", "plus"))  # one side's manifold everywhere
    h = slow_manifold(sysm, "plus", 1, 1.1)  # computed directly in user coordinates
    x, t = np.array([0.3, -0.2]), 0.4
    np.testing.assert_allclose(model.lift(x, t, 1.1), np.concatenate([x, h(x, t)]), atol=1e-12)


def test_full_model_runtime():
    sysm = quarter_car_blocks(eps=0.1)
    rt = full_model(sysm).runtime(0.94)
    z = np.array([0.1, 0.2, 0.3, -0.4])
    M, N = sysm.first_order_matrices("minus", 0.94)
    np.testing.assert_allclose(rt.rhs(0.5, z), M @ z + N @ rt.phi(0.5))
    assert build_model(sysm, "full").kind == "full"


@pytest.mark.parametrize("variant", ["middle", ("min",), ("min", "avg")])
def test_bad_variant(variant):
    with pytest.raises(ParameterError, match="variant"):
        reduce(quarter_car_blocks(), variant)


def test_bad_omega():
    with pytest.raises(ParameterError, match="omega"):
        reduce(quarter_car_blocks(), "min").runtime(-1.0)


def test_a_priori_rules_reproduce_the_papers_far_field_argument():
    from pwlreduce.reduction import a_priori_rules

    # Sect. 4.1 (c+ < c−): min for both fast states (Eqs. 35–38)
    rules = a_priori_rules(quarter_car_blocks(eps=0.1, c_plus=0.1, c_minus=0.5))
    assert [r.rule for r in rules] == ["min", "min"] and all(r.consistent for r in rules)
    # swapping the damping coefficients swaps the far fields
    rules = a_priori_rules(quarter_car_blocks(eps=0.1, c_plus=0.5, c_minus=0.1))
    assert [r.rule for r in rules] == ["max", "max"]
    model = reduce(quarter_car_blocks(eps=0.1), "far-field")
    assert model.rules == ("min", "min") and model.variant == "far-field"


def test_a_priori_rules_bilinear_stiffness_agree_with_eqs_54_56():
    from pwlreduce.models import bilinear_stiffness
    from pwlreduce.reduction import a_priori_rules

    # Sect. 5: min for y1 (Eq. 54), max for y2 (Eq. 56, which holds with the sign of Eq. 55 corrected)
    rules = a_priori_rules(bilinear_stiffness(eps=0.01))
    assert [r.rule for r in rules] == ["min", "max"]
