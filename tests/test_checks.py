"""Tests of pwlreduce.reduction.checks and of `pwlreduce check`: continuity, attractivity, convergence."""

import contextlib
import io
import json
import warnings
from pathlib import Path

import numpy as np
import pytest
from systems import quarter_car_blocks

from pwlreduce import CPWLSystem, Forcing, ParameterError, RepellingManifoldWarning
from pwlreduce.cli import main
from pwlreduce.reduction import build_model
from pwlreduce.reduction.checks import JUMP_RTOL, ROM_VARIANTS, check_model, check_system, field_jumps, format_report
from pwlreduce.runtime import PWAModel

try:
    from pwlreduce.models import bilinear_damping, bilinear_stiffness
except ImportError:  # pragma: no cover - models.py not there yet
    bilinear_damping, bilinear_stiffness = quarter_car_blocks, None

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def cli_json(*argv):
    """Run ``pwlreduce`` in-process and parse its JSON output (stdout only)."""
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = main(list(argv))
    assert code == 0
    return json.loads(buf.getvalue())


@pytest.fixture(scope="module")
def damping_report():
    """`pwlreduce check bilinear-damping --json` (ε = 0.1, the model's default)."""
    return cli_json("check", "bilinear-damping", "--json")


def test_cli_check_json_keys(damping_report):
    doc = damping_report
    assert isinstance(doc["continuous"], bool) and doc["continuous"] is True
    assert isinstance(doc["attracting"], bool) and doc["attracting"] is True
    assert set(doc["convergent"]) == {"feasible", "margin"}
    assert doc["convergent"]["feasible"] is True and isinstance(doc["convergent"]["margin"], float)
    assert doc["convergent"]["margin"] == pytest.approx(0.04122, rel=3e-3)
    assert set(doc["roms"]) == set(ROM_VARIANTS)
    assert doc["eps"] == 0.1 and doc["order"] == 1 and doc["params"]["c_minus"] == 0.5


def test_check_system_is_strict_json():
    r = check_system(quarter_car_blocks(eps=0.1), variants=("critical",), n_samples=4, rtol=1e-2)
    json.dumps(r, allow_nan=False)  # no NaN or inf anywhere
    assert r["continuous"] and r["attracting"] and r["convergent"]["feasible"]


def test_continuity_per_model(damping_report):
    r = damping_report
    assert r["full"]["continuous"] and r["full"]["max_field_jump"] <= JUMP_RTOL
    for variant in ("critical", "min", "max"):
        rom = r["roms"][variant]
        assert rom["continuous"] and rom["declared_continuous"] and rom["max_field_jump"] < 1e-12
        assert rom["max_lift_jump"] < 1e-12  # the reconstructed full state is continuous too
    disc = r["roms"]["discontinuous"]
    assert not disc["continuous"] and not disc["declared_continuous"]
    assert disc["max_field_jump"] > 1e-3 and not disc["cqlf_implies_convergence"]
    assert r["critical_manifold_gap"] < 1e-12  # Proposition 1


def test_attractivity_eigenvalues(damping_report):
    # D± at ε = 0 is [[0, -1], [k/m, -c±/m]]: eigenvalues −c±/2 ± i√(1 − c±²/4) (Eq. 12)
    for side, c in (("plus", 0.1), ("minus", 0.5)):
        ev = damping_report["eigenvalues"][side]
        np.testing.assert_allclose(ev["real"], [-c / 2, -c / 2], atol=1e-12)
        np.testing.assert_allclose(sorted(ev["imag"]), [-np.sqrt(1 - c**2 / 4), np.sqrt(1 - c**2 / 4)], atol=1e-12)


def test_convergence_per_model(damping_report):
    r = damping_report
    for name, entry in [("full", r["full"])] + list(r["roms"].items()):
        conv = entry["convergent"]
        if name == "auto":
            # the bridged ROM: every sign pattern's region is built and checked (its O(ε)-wide bands
            # have linear parts far from the others': no common quadratic Lyapunov function is found)
            assert entry["convergence"]["status"] in ("feasible", "infeasible") and entry["n_subsystems"] >= 4
            continue
        assert conv["feasible"] and conv["margin"] > 0, name
        assert entry["convergence"]["status"] == "feasible"
    assert r["convergent"] == r["full"]["convergent"]


@pytest.mark.skipif(bilinear_stiffness is None, reason="pwlreduce.models not available")
def test_stiffness_model_is_not_convergent():
    r = check_system(bilinear_stiffness(), variants=("critical", "max"), n_samples=8, rtol=1e-2)
    assert r["continuous"] and r["attracting"]
    assert r["convergent"]["feasible"] is False and r["convergent"]["margin"] < 0
    assert r["full"]["convergence"]["status"] == "infeasible"
    assert all(not rom["convergent"]["feasible"] for rom in r["roms"].values())
    assert "no common quadratic Lyapunov function" in format_report(r)


def test_repelling_manifold_is_reported():
    A = np.array([[0.0, 1.0], [-1.0, -0.2]])
    B = np.array([[0.0], [1.0]])
    C = np.array([[1.0, 0.0]])
    D = (np.array([[0.5]]), np.array([[-1.0]]))  # D⁺ > 0: the + half-manifold repels
    with pytest.warns(RepellingManifoldWarning):
        system = CPWLSystem.from_blocks(A, B, C, D, [0.0, 0.0, 1.0], 0.05, Forcing.zero(3))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = check_system(system, variants=("critical",), n_samples=8, rtol=1e-2)
    assert r["attracting"] is False
    assert r["eigenvalues"]["plus"]["real"] == [0.5]
    assert r["continuous"] is True
    assert r["convergent"]["feasible"] is False  # the + region of the full model is unstable
    json.dumps(r, allow_nan=False)


def test_field_jumps_measures_a_known_jump():
    # ż = −z + b·[z ≥ 0]: a jump of size b across z = 0; with b = 0 the field is continuous
    def model(b):
        return PWAModel(
            omega=1.0,
            n_harmonics=0,
            M=np.array([[[-1.0]], [[-1.0]]]),
            N=np.array([[[b]], [[0.0]]]),
            S_z=np.array([[1.0]]),
            S_phi=np.array([[0.0]]),
            region_of_signs=np.array([1, 0]),
            L=np.ones((2, 1, 1)),
            K=np.zeros((2, 1, 1)),
            jumps=np.array([b != 0]),
            state_names=("z",),
            output_names=("z",),
        )

    assert field_jumps(model(0.0))["max_field_jump"] == 0.0
    # on z = 0 the field is b vs 0 and the scale is ‖M‖|z| + ‖N‖|φ| = |b|: relative jump 1
    out = field_jumps(model(0.3))
    assert out["max_field_jump"] == pytest.approx(1.0)
    assert out["surfaces"]["s0"]["declared_jump"] is True
    with pytest.raises(ParameterError, match="n_samples"):
        field_jumps(model(0.0), n_samples=0)


def test_check_model_of_full_model():
    out = check_model(build_model(quarter_car_blocks(eps=0.1), "full"), n_samples=8, rtol=1e-2)
    assert out["continuous"] and out["n_regions"] == 2 and out["convergent"]["feasible"]


def test_check_system_bad_input():
    with pytest.raises(ParameterError, match="CPWLSystem"):
        check_system("bilinear-damping")
    with pytest.raises(ParameterError, match="variant"):
        check_system(quarter_car_blocks(), variants=("nosuch",))
    with pytest.raises(ParameterError, match="order"):
        check_system(quarter_car_blocks(), order=-1)


# -- command line -----------------------------------------------------------------------------
def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.skipif(bilinear_stiffness is None, reason="pwlreduce.models not available")
def test_cli_check_eps_set_and_text_output(capsys):
    # k⁻ = 1.05: the stiffness jump is small enough for a CQLF (critical-ROM boundary c > √k⁻ − √k⁺)
    code, out, err = run(capsys, "check", "bilinear-stiffness", "--eps", "0.1", "--set", "k_minus=1.05")
    assert code == 0, err
    assert "(ε = 0.1, ROM order 1)" in out and "k_minus = 1.05" in out
    assert "full model: continuous yes, convergent" in out
    assert "ROM discontinuous" in out and "no convergence claim" in out


def test_cli_check_system_file():
    doc = cli_json("check", "--system", str(EXAMPLES / "quarter_car.toml"), "--eps", "0.05", "--json")
    assert doc["eps"] == 0.05
    assert doc["continuous"] is True and doc["attracting"] is True and doc["convergent"]["feasible"] is True


@pytest.mark.parametrize(
    "argv, match",
    [
        (["check"], "MODEL"),
        (["check", "nosuch"], "unknown model"),
        (["check", "bilinear-damping", "--set", "foo=1"], "foo"),
        (["check", "bilinear-damping", "--eps", "-1"], "--eps"),
        (["check", "--system", "/nonexistent/sys.toml"], "cannot read"),
        (["check", "bilinear-damping", "--system", str(EXAMPLES / "quarter_car.toml")], "not both"),
    ],
)
def test_cli_check_bad_input(capsys, argv, match):
    code, out, err = run(capsys, *argv)
    assert code == 2 and out == ""
    assert err.startswith("pwlreduce: error:") and match in err and len(err.strip().splitlines()) == 1
