"""Sensitivities of the discontinuous ROM (a Filippov system with jump surfaces) whose orbit crosses
the jump surfaces transversally: the forward sensitivities jump at each crossing by the saltation
(f⁺ − f⁻) ∂s_j/∂p / ṡ⁻ on top of S s⁻, the monodromy carries the saltation matrices, the adjoint
goes back through Sᵀ.  Every derivative is checked against the Richardson-extrapolated central
differences of re-shot orbits (``_check`` of test_sensitivity: 1e-8 relative, the same floor), on
the paper's two models, the half car, the clearance and two system files.  A sliding orbit is
refused (test_sensitivity.test_discontinuous_rom_sliding_orbit_is_refused).
"""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest
from test_peak_sensitivity import _rich
from test_sensitivity import _check, _check_gradient

import pwlreduce.sensitivity._orbit as orbit_mod
from pwlreduce.cli import main
from pwlreduce.sensitivity import orbit_gradient, orbit_sensitivity, orbit_values

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")

DISC = "discontinuous"

CASES = [
    ("bilinear-damping", 0.5, ["c_plus", "c_minus", "eps"], None),
    ("bilinear-damping", 0.9, ["c_plus", "c_minus", "eps"], None),
    ("bilinear-damping", 1.3, ["c_plus", "c_minus"], None),
    ("bilinear-stiffness", 1.0, ["k_minus", "eps"], None),
    ("bilinear-stiffness", 1.5, ["k_minus", "c"], None),
    ("half-car", 5.0, ["zeta_f_plus", "zeta_r_minus", "eps"], None),
    ("half-car", 8.0, ["zeta_f_plus"], None),
    ("clearance", 0.8, ["gap", "k_c", "eps"], None),
    ("clearance", 1.0, ["gap", "k_c"], None),
    (None, 0.9, ["c_minus", "R"], "examples/quarter_car.toml"),
    (None, 0.9, ["k_b", "delta"], "examples/quarter_car_bump.toml"),
]


@pytest.mark.parametrize(("model", "omega", "params", "system_file"), CASES)
def test_discontinuous_rom_against_richardson(model, omega, params, system_file):
    res, _ = _check(model, omega, params, DISC, system_file=system_file)
    assert res.not_differentiable == {}
    assert "saltation" in res.notes[0]
    assert "floquet_max_abs" in res.derivatives[params[0]]


def test_the_saltation_is_what_makes_them_right(monkeypatch):
    # without the sensitivities' jump at the crossings (a continuous-field propagation along the
    # same segments) the periodic sensitivity does not close: the consistency check refuses it
    # rather than return a wrong number
    from pwlreduce.errors import ConvergenceError

    monkeypatch.setattr(orbit_mod, "jump_saltations", lambda *a: {})
    with warnings.catch_warnings(), pytest.raises(ConvergenceError, match="sensitivity is not periodic"):
        warnings.simplefilter("ignore")
        orbit_sensitivity("bilinear-damping", 0.9, ["c_plus"], DISC)


def test_one_sided_extremum_at_a_jump_of_the_output():
    # the bilinear-stiffness ROM's lift of y2 jumps across the surface: its maximum is the limit
    # from before the crossing, whose value follows the crossing (dt*/dp = dτ/dp); the adjoint
    # delegates it to the forward sensitivities
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = orbit_sensitivity("bilinear-stiffness", 1.0, ["k_minus"], DISC)
        g = orbit_gradient("bilinear-stiffness", 1.0, "y2_max", ["k_minus"], DISC)
    assert "jump of the output" in g.notes[0]
    assert g.gradient["k_minus"] == res.derivatives["k_minus"]["y2_max"]
    # (checked against the Richardson reference by test_discontinuous_rom_against_richardson)


@pytest.mark.parametrize(
    ("model", "omega", "params"),
    [
        ("bilinear-damping", 0.9, ["c_plus", "c_minus"]),
        ("bilinear-stiffness", 1.0, ["k_minus"]),
        ("half-car", 8.0, ["zeta_f_plus", "zeta_r_minus"]),
        ("clearance", 1.0, ["gap", "k_c"]),
    ],
)
def test_adjoint_gradient_discontinuous(model, omega, params):
    # every output's max and min (x1's extrema of the quarter car are at the crossings, where the
    # adjoint passes Sᵀ at t* itself)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = orbit_sensitivity(model, omega, params[:1], DISC)
    objectives = [k for k in res.values if k.rsplit("_", 1)[-1] in ("max", "min") and "_t_" not in k]
    _check_gradient(model, omega, objectives, params, DISC)


def test_omega_derivatives_discontinuous():
    model, omega = "bilinear-damping", 0.9
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = orbit_sensitivity(model, omega, ["omega"], DISC)
        ref = _rich(lambda w: orbit_values(model, w, DISC, z0=res.orbit.z0)[0], omega, 1e-3 * omega)
        g = orbit_gradient(model, omega, "x1_max", ["omega"], DISC)
    assert res.not_differentiable == {}
    assert g.gradient["omega"] == pytest.approx(res.derivatives["omega"]["x1_max"], rel=1e-9)
    for name, d in res.derivatives["omega"].items():
        size = res.values["period"] if "_t_" in name else abs(res.values[name])
        assert abs(d - ref[name]) <= 1e-8 * (abs(ref[name]) + 1e-3 * size), (name, d, ref[name])


def test_cli_json_discontinuous(capsys):
    assert main(["sensitivity", "bilinear-damping", "--omega", "0.9", "--param", "c_plus", "--param", "c_minus",
                 "--variant", DISC, "--json"]) == 0  # fmt: skip
    out = json.loads(capsys.readouterr().out)
    assert out["omega"] == 0.9 and out["variant"] == DISC
    assert set(out["derivatives"]) == {"c_plus", "c_minus"}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = orbit_sensitivity("bilinear-damping", 0.9, ["c_plus", "c_minus"], DISC)
    for p in ("c_plus", "c_minus"):
        for k, v in out["derivatives"][p].items():
            assert isinstance(v, float) and np.isclose(v, res.derivatives[p][k], rtol=1e-12, atol=0), (p, k)
    assert out["not_differentiable"] == {}


def test_frc_peak_discontinuous():
    # the FRC's peak over a band and its frequency (the Ω-derivatives through the saltations)
    from test_peak_sensitivity import _check_peak

    res = _check_peak("bilinear-damping", (0.5, 1.5), "c_minus", "x1", DISC)
    assert 0.9 < res.values["x1_peak_omega"] < 1.0 and not res.at_edge


def test_two_period_orbit_discontinuous():
    # the 2-period map of the same orbit: the extrema's derivatives agree, the multiplier is squared
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        one = orbit_sensitivity("bilinear-damping", 0.9, ["c_minus"], DISC)
        two = orbit_sensitivity("bilinear-damping", 0.9, ["c_minus"], DISC, n_periods=2)
    d1, d2 = one.derivatives["c_minus"], two.derivatives["c_minus"]
    assert d2["x1_max"] == pytest.approx(d1["x1_max"], rel=1e-10)
    mu = one.values["floquet_max_abs"]
    assert two.values["floquet_max_abs"] == pytest.approx(mu**2, rel=1e-10)
    assert d2["floquet_max_abs"] == pytest.approx(2 * mu * d1["floquet_max_abs"], rel=1e-9)
