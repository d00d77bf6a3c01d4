"""The near-field choice of the max–min compositions (pwlreduce.studies.nearfield)."""

import itertools

import numpy as np
import pytest

import pwlreduce.studies.nearfield as nfm
from pwlreduce.cli import main
from pwlreduce.errors import ConvergenceError, ModelSizeError, ParameterError
from pwlreduce.models import bilinear_damping, bilinear_stiffness
from pwlreduce.models.vehicles import clearance, half_car
from pwlreduce.reduction import reduce
from pwlreduce.reduction.checks import field_jumps
from pwlreduce.reduction.lattice import lattice_choices
from pwlreduce.reduction.rom import reduce_hinge
from pwlreduce.studies.nearfield import NEAR_FIELD, near_field_rules, resolve_variant
from pwlreduce.system.hinge import HingeSystem

#: few frequencies and samples: the choice is the same as with the defaults for these systems
FAST = {"n_frequencies": 4, "n_samples": 400}


@pytest.fixture(scope="module")
def half_car_choice():
    system = half_car(0.01)
    return system, near_field_rules(system, **FAST)


def _groups(model, i):
    return frozenset(frozenset(g) for g in model.choices[i].groups)


def test_half_car_takes_min_across_each_damper(half_car_choice):
    """The dampers' relative velocities (y2, y4, the switching variables) get min, not auto's max;
    the wheel deflections (y1, y3) a max across their own damper."""
    system, choice = half_car_choice
    assert choice.rules[1] == choice.rules[3] == "min"
    assert reduce(system, "far-field").choices[1].rule == "far-field"
    # auto takes the max across a damper's own surface (its pieces of the other damper in min groups)
    assert reduce(system, "far-field").choices[1].groups == (("--", "-+"), ("+-", "++"))
    assert choice.rules[0] in ("max", "far-field") and choice.rules[2] in ("max", "far-field")
    assert set(choice.scores) >= {tuple(choice.rules), ("far-field",) * 4}
    assert choice.scores[tuple(choice.rules)] == min(choice.scores.values())
    assert choice.scores[tuple(choice.rules)] < choice.scores[("far-field",) * 4]


def test_near_field_model_is_the_min_max_lattice_where_it_picks_them(half_car_choice):
    system, choice = half_car_choice
    model = reduce(system, choice)
    assert model.variant == NEAR_FIELD
    assert model.rules == choice.rules
    for i, rule in enumerate(choice.rules):
        if rule in ("min", "max"):
            assert _groups(model, i) == _groups(reduce(system, rule), i)
    # the ROM is that of the same rules given as a list
    om = 1.2
    a, b = model.runtime(om), reduce(system, tuple(choice.rules)).runtime(om)
    np.testing.assert_array_equal(a.M, b.M)
    np.testing.assert_array_equal(a.N, b.N)


@pytest.mark.parametrize("make", [lambda: half_car(0.01), lambda: clearance(0.01)], ids=["half-car", "clearance"])
def test_near_field_models_are_continuous_across_every_surface(make, half_car_choice):
    system = make()
    choice = half_car_choice[1] if system.name == "half-car" else near_field_rules(system, **FAST)
    for om in (0.7, 1.1, 2.3):
        rt = reduce(system, choice).runtime(om)
        res = field_jumps(rt, n_samples=64, seed=5)
        assert res["max_field_jump"] <= 1e-12
        assert res["max_lift_jump"] <= 1e-12
        assert not rt.jumps.any()


def test_quarter_car_choice_per_fast_variable_and_its_mirror():
    """y1 (O(1) piece differences) as the far field says; y2 (pieces equal at ε = 0) the other one,
    for both orders of the damping coefficients; the one-element CPWL reduce takes the choice."""
    for params, want in (({}, ("min", "max")), ({"c_plus": 0.5, "c_minus": 0.1}, ("max", "min"))):
        cpwl = bilinear_damping(0.01, **params)
        choice = near_field_rules(cpwl, **FAST)
        assert choice.rules == want
        assert choice.fast_names == ("y1", "y2")
        model = reduce(cpwl, choice)
        assert model.variant == NEAR_FIELD and model.rules == want
        np.testing.assert_array_equal(model.runtime(1.0).M, reduce(cpwl, want).runtime(1.0).M)
        assert reduce(cpwl, "far-field").rules == (want[0], want[0])  # the far-field rule, unchanged


def test_bilinear_stiffness_keeps_the_papers_choice():
    assert near_field_rules(bilinear_stiffness(0.01), **FAST).rules == ("min", "max")


def test_fixed_rules_are_kept_and_the_free_ones_chosen():
    cpwl = bilinear_damping(0.01)
    choice = near_field_rules(cpwl, rules=(NEAR_FIELD, "minus"), **FAST)
    assert choice.rules[1] == "minus" and choice.rules[0] in ("min", "max")
    assert all(k[1] == "-" for k in choice.scores)  # only the free variable varied
    resolved = resolve_variant(cpwl, (NEAR_FIELD, "min"), 1, np.linspace(0.5, 1.5, 4))
    assert resolved.rules[1] == "min"
    assert resolve_variant(cpwl, "max") == "max"
    assert resolve_variant(cpwl, ("min", "max")) == ("min", "max")


def test_scores_equal_a_direct_evaluation_on_the_models_runtime():
    """The matched field scored from the pieces is the ROM's runtime field (every combination)."""
    system = clearance(0.01)
    f = system.n_fast
    comp = {c: lattice_choices(system, 1, (c,) * f) for c in nfm.CANDIDATES}
    start = ("far-field",) * f
    rng = np.random.default_rng(2)
    t = np.linspace(0.0, 4.0, 200)
    z = rng.normal(size=(200, system.n_slow))
    om = 1.3
    fields = nfm._MatchedFields(
        system.normal_form(), 1, comp, start, lattice_choices(system, 1, start), [(om, t, z, None, None)]
    )
    for rules in itertools.product(nfm.CANDIDATES, repeat=f):
        want = nfm._field(reduce_hinge(system, rules, 1).runtime(om), z, t)
        np.testing.assert_allclose(fields(0, rules), want, rtol=0, atol=1e-13 * np.max(np.abs(want)))


def test_default_frequencies_span_the_slow_resonances():
    om = nfm.default_frequencies(HingeSystem.from_cpwl(bilinear_stiffness(0.01)), 5)
    np.testing.assert_allclose(om[[0, -1]], [0.5, 2.0 * np.sqrt(2.0)], rtol=1e-3)  # ω = 1 and √2
    assert len(om) == 5


def test_argument_errors_are_named():
    cpwl = bilinear_damping(0.01)
    with pytest.raises(ParameterError, match="'omegas'"):
        near_field_rules(cpwl, [0.5, -1.0])
    with pytest.raises(ParameterError, match="'omegas'"):
        near_field_rules(cpwl, [])
    with pytest.raises(ParameterError, match="'n_frequencies'"):
        near_field_rules(cpwl, n_frequencies=0)
    with pytest.raises(ParameterError, match="'n_samples'"):
        near_field_rules(cpwl, n_samples=3)
    with pytest.raises(ParameterError, match="'rules' must hold 2"):
        near_field_rules(cpwl, rules=(NEAR_FIELD,))
    with pytest.raises(ParameterError, match="'system'"):
        near_field_rules("bilinear-damping")
    with pytest.raises(ParameterError, match="near_field_rules"):
        reduce(cpwl, NEAR_FIELD)
    with pytest.raises(ParameterError, match="near_field_rules"):
        reduce(half_car(0.01), NEAR_FIELD)


def test_too_many_combinations_are_refused(monkeypatch):
    monkeypatch.setattr(nfm, "MAX_COMBINATIONS", 3)
    with pytest.raises(ModelSizeError, match="4 combinations .* fix some with 'rules'"):
        near_field_rules(bilinear_damping(0.01), **FAST)


def test_no_periodic_orbit_is_a_convergence_error(monkeypatch):
    monkeypatch.setattr(nfm, "PERIOD_RTOL", -1.0)  # nothing counts as periodic
    with pytest.raises(ConvergenceError, match="no 1-periodic orbit"):
        near_field_rules(bilinear_damping(0.01), **FAST)


def test_cli_simulate_near_field_prints_its_rules(capsys, tmp_path):
    argv = ["simulate", "bilinear-damping", "--eps", "0.01", "--variant", "near-field", "--omega", "1"]
    code = main(argv + ["--t-end", "2", "--samples", "10", "--out", str(tmp_path / "t.csv")])
    out, err = capsys.readouterr()
    assert code == 0, err
    assert "near-field model of bilinear-damping" in out
    assert "(near-field: chosen from the ROM's orbits" in out and "y1 → min, y2 → max" in out


def test_cli_frc_near_field_per_fast_variable(capsys, tmp_path):
    argv = ["frc", "bilinear-damping", "--eps", "0.01", "--variant", "near-field,max", "--omega", "0.9:1.1:0.1"]
    code = main(argv + ["--periods", "4", "--record", "1", "--out", str(tmp_path / "f.csv")])
    out, err = capsys.readouterr()
    assert code == 0, err
    assert "y2 → max" in out
