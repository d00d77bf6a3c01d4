"""Damper design (pwlreduce.sensitivity.design): band-objective gradients against finite
differences, the optimum's KKT conditions, the honest stop where a derivative does not exist,
and the command line (``pwlreduce optimize``: its JSON, its one-line errors in a real process).

The finite differences are Richardson-extrapolated central differences of the band objective
recomputed at p ± h, p ± h/2, p ± h/4 (each value a refined band maximum, located on ∂g/∂Ω = 0
to round-off); they must agree to 1e-7 relative.  Tracking the peaks between band evaluations
must reach the optimum of evaluating the band everywhere, and the certification at the optimum
must find a peak that tracking did not follow.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
from systems import richardson_reference

from pwlreduce._util import richardson as _richardson
from pwlreduce.cli import main
from pwlreduce.errors import ParameterError
from pwlreduce.models.catalog import system_builder
from pwlreduce.sensitivity import (
    BandObjective,
    optimize,
    orbit_sensitivity,
    parse_constraint,
    parse_objective,
    parse_quantity,
)

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")

SRC = Path(__file__).resolve().parents[1] / "src"


def _band(grid, names=("c_minus", "c_plus"), variant="auto"):
    eps, build = system_builder("bilinear-damping")
    return BandObjective(build, eps, {}, names, np.asarray(grid, dtype=float), variant)


def _fd(band, q, p, h_rel=1e-3):
    """Richardson-extrapolated central differences of band.value(q, ·) at p, shape (P,)."""
    out = []
    for j in range(p.size):
        h = h_rel * abs(p[j])
        d = []
        for hh in (h, h / 2, h / 4):
            e = np.zeros(p.size)
            e[j] = hh
            d.append(np.array((band.value(q, p + e) - band.value(q, p - e)) / (2 * hh)))
        out.append(float(_richardson(d)))
    return np.array(out)


@pytest.mark.parametrize(
    "objective, grid, p",
    [
        ("peak:x1", np.arange(0.5, 1.5001, 0.05), (0.5, 0.1)),  # the paper's values (42): one interior peak
        ("amplitude:x2", np.arange(0.5, 1.5001, 0.05), (0.3, 0.7)),
        ("peak:y1", np.arange(2.0, 3.0001, 0.1), (1.2, 0.5)),  # the band maximum at its upper edge
    ],
)
def test_band_maximum_gradient_matches_finite_differences(objective, grid, p):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        band = _band(grid)
        q = parse_quantity(objective)
        p = np.array(p)
        value, grad = band.value_gradient(q, p)
        ref = _fd(band, q, p)
    assert value == band.value(q, p)
    np.testing.assert_allclose(grad, ref, rtol=1e-7, atol=1e-10 * abs(value))
    # the refined peak is at least the grid's largest value
    assert value >= band.curve(q, p).max()


def test_tracking_reaches_the_same_optimum_with_fewer_evaluations():
    """The quarter car's design with the peaks tracked (the default) and with the band evaluated
    at every point (track_radius=0): the same optimum, from fewer band evaluations."""
    kw = dict(objective="peak:y1", omega="0.3:3:0.02", verify=False)
    bounds = {"c_minus": (0.05, 2.0), "c_plus": (0.05, 2.0)}
    every = optimize("bilinear-damping", bounds, track_radius=0.0, **kw)
    tracked = optimize("bilinear-damping", bounds, **kw)
    assert every.success and tracked.success
    np.testing.assert_allclose(list(tracked.optimum.values()), list(every.optimum.values()), rtol=1e-6)
    assert tracked.objective_rom == pytest.approx(every.objective_rom, rel=1e-9)
    assert tracked.counts["band_evaluations"] < every.counts["band_evaluations"]
    assert every.counts["parameter_points"] == every.counts["band_evaluations"]
    assert tracked.counts["parameter_points"] > tracked.counts["band_evaluations"]  # (the others tracked)
    assert tracked.evaluations < every.evaluations


def test_certification_finds_a_peak_that_tracking_missed():
    """At c⁻ = 2 the quarter car's y1 FRC over 0.3:3 has its maximum at the band's edge only; at
    c⁻ = 1 an interior resonance peak is higher.  Tracked from c⁻ = 2 (with a radius that never
    re-evaluates the band) the edge peak alone is followed; the certification evaluates the band,
    names the new peak and replaces the tracked value by the band's."""
    eps, build = system_builder("bilinear-damping")
    grid = np.arange(0.3, 3.0001, 0.02)
    q = parse_quantity("peak:y1")
    band = BandObjective(build, eps, {}, ("c_minus", "c_plus"), grid, "auto", track=(1.0, np.array([2.0, 2.0])),
                         source=("bilinear-damping", None))  # fmt: skip
    assert [pk.at_edge for pk in band.peaks(q, [2.0, 0.5])] == [True]
    tracked = band.peaks(q, [1.0, 0.5])
    assert band.band_evaluations == 1 and [pk.at_edge for pk in tracked] == [True]
    reference = _band(grid).peaks(q, [1.0, 0.5])
    assert not reference[0].at_edge and reference[0].value > tracked[0].value
    why = band.certify([1.0, 0.5], [q], 3, 0.25)
    assert why is not None and f"{reference[0].omega:.6g}" in why
    assert band.band_evaluations == 2
    assert band.peaks(q, [1.0, 0.5])[0].value == pytest.approx(reference[0].value, rel=1e-12)
    assert band.certify([1.0, 0.5], [q], 3, 0.25) is None  # (the band is evaluated there now)


def test_a_missed_peak_restarts_the_optimisation():
    """peak:y2 of the quarter car from c⁻ = c⁺ = 1.95 with a tracking radius that never
    re-evaluates the band on the way: the band at SLSQP's first result has a peak tracking had not
    followed, so SLSQP restarts there and ends at a KKT point whose reported objective is the whole
    band's (recomputed without tracking)."""
    bounds = {"c_minus": (0.05, 2.0), "c_plus": (0.05, 2.0)}
    r = optimize("bilinear-damping", bounds, "peak:y2", "0.3:3:0.02", x0={"c_minus": 1.95, "c_plus": 1.95},
                 track_radius=1.0, verify=False)  # fmt: skip
    assert any("which tracking had not followed: SLSQP restarted" in m for m in r.messages)
    assert r.success and r.kkt_residual < 1e-5
    band = _band(np.arange(0.3, 3.0001, 0.02))
    assert band.value(parse_quantity("peak:y2"), np.array(list(r.optimum.values()))) == pytest.approx(
        r.objective_rom, rel=1e-12
    )


def test_band_integral_gradient_matches_finite_differences():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        band = _band([0.8, 0.9, 1.0, 1.1])
        q = parse_quantity("integral:amplitude:x1")
        p = np.array([0.5, 0.1])
        value, grad = band.value_gradient(q, p)
        ref = _fd(band, q, p)
    np.testing.assert_allclose(value, band.weights @ band.curve(q, p), rtol=1e-14)
    np.testing.assert_allclose(grad, ref, rtol=1e-7)


def test_interior_optimum_is_a_kkt_point():
    """peak:y1 over a wide band (docs/damper-design.md): two equal peaks at an interior optimum."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = optimize(
            "bilinear-damping", {"c_minus": (0.05, 2.0), "c_plus": (0.05, 2.0)}, "peak:y1", "0.3:3:0.05", "auto"
        )
    assert res.success, res.messages
    assert res.at_bounds == []
    for name, (lo, hi) in res.bounds.items():
        assert lo + 0.05 * (hi - lo) < res.optimum[name] < hi - 0.05 * (hi - lo)
    assert res.kkt_residual is not None and res.kkt_residual < 1e-6
    assert len(res.peak_omega) == 2  # the equal-peak (minimax) optimum
    assert res.objective_full is not None
    assert abs(res.objective_full - res.objective_rom) < 0.01 * res.objective_full
    assert res.path[0]["objective"] > res.objective_rom
    assert res.evaluations == sum(v for k, v in res.counts.items() if k not in ("band_evaluations", "parameter_points"))


def test_constraint_is_met_and_active():
    """amplitude:x1 with peak:y1 <= 1.12: the constraint is active at the optimum, a KKT point."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = optimize(
            "bilinear-damping",
            {"c_minus": (0.05, 2.0), "c_plus": (0.05, 2.0)},
            "amplitude:x1",
            "0.3:3:0.1",
            "auto",
            ["peak:y1<=1.12"],
            verify=False,
        )
    assert res.success, res.messages
    assert res.objective_full is None
    c = res.constraints_rom["peak:y1<=1.12"]
    assert c <= 1.12 * (1 + 1e-8)
    assert c > 1.12 * (1 - 1e-6)  # active
    assert res.at_bounds == []
    assert res.kkt_residual is not None and res.kkt_residual < 1e-6


def test_band_maximum_at_a_kink_has_a_gradient():
    """At Ω = 4.5 and (c⁻, c⁺) = (0.83, 1.22) the maximum of the auto ROM's y1 over the orbit is at
    a kink of its lift (a corner at a crossing): it follows the crossing, so it has a derivative,
    which matches the re-shot orbits' Richardson differences, and the design over a band that
    holds it converges to a KKT point (it used to stop there)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        values = {"c_minus": 0.83, "c_plus": 1.22}
        kinked = orbit_sensitivity("bilinear-damping", 4.5, ["c_minus", "c_plus"], "auto", values=values)
        assert kinked.values["y1_t_max"] in kinked.orbit.run.seg_t[1:]  # (at a crossing: a kink)
        assert kinked.not_differentiable == {}
        for name, p0 in values.items():
            for h in (1e-2, 1e-3):
                ref = richardson_reference(
                    "bilinear-damping", 4.5, name, "auto", p0, None, kinked.orbit.z0, h, values=values
                )
                if abs(kinked.derivatives[name]["y1_max"] - ref["y1_max"]) <= 1e-8 * abs(ref["y1_max"]) + 1e-12:
                    break
            else:
                raise AssertionError((name, kinked.derivatives[name]["y1_max"], ref["y1_max"]))
        res = optimize(
            "bilinear-damping",
            {"c_minus": (0.05, 2.0), "c_plus": (0.05, 2.0)},
            "peak:y1",
            "4.3:4.5:0.1",
            "auto",
            x0=values,
            verify=False,
        )
    assert res.success, res.messages
    assert res.kkt_residual is not None and res.kkt_residual < 1e-6


def test_no_derivative_stops_with_a_message():
    """The clearance with its gap at the linear FRC's peak: the orbit at the band's peak grazes the
    clearance, where nothing is differentiable; the design stops there with the reason, no number."""
    from pwlreduce.sensitivity._peak import frc_peak

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        P = frc_peak("clearance", (0.8, 1.2), "x1", "full", values={"gap": 50.0}, n_grid=21)[0]
        res = optimize(
            "clearance", {"k_c": (0.5, 5.0)}, "peak:x1", "0.8:1.2:0.02", "full", values={"gap": P}, verify=False
        )
    assert not res.success
    assert any(m.startswith("stopped:") and "grazes" in m for m in res.messages), res.messages
    assert res.counts["sensitivity_solves"] >= 1


def test_weighted_sum_objective_is_a_local_minimum():
    """peak:y1 + 0.5 integral:amplitude:x1 (a band maximum, with its epigraph variable, and a band
    integral): the optimum is interior, a KKT point, and no parameter moved by ±1e-3 of its width
    lowers the objective, recomputed term by term on a fresh band."""
    bounds = {"c_minus": (0.05, 2.0), "c_plus": (0.05, 2.0)}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = optimize(
            "bilinear-damping", bounds, "peak:y1+0.5*integral:amplitude:x1", "0.3:3:0.3", "auto", verify=False
        )
        assert res.success, res.messages
        assert res.objective == "peak:y1+0.5*integral:amplitude:x1"
        assert res.at_bounds == []
        assert res.kkt_residual is not None and res.kkt_residual < 1e-6
        band = _band(np.arange(0.3, 3.0001, 0.3))
        qp, qi = parse_quantity("peak:y1"), parse_quantity("integral:amplitude:x1")
        p = np.array([res.optimum["c_minus"], res.optimum["c_plus"]])
        f0 = band.value(qp, p) + 0.5 * band.value(qi, p)
        np.testing.assert_allclose(f0, res.objective_rom, rtol=1e-10)
        for j, (lo, hi) in enumerate(bounds.values()):
            for sign in (1, -1):
                e = np.zeros(2)
                e[j] = sign * 1e-3 * (hi - lo)
                assert band.value(qp, p + e) + 0.5 * band.value(qi, p + e) > f0 - 1e-9 * f0
    assert len(res.peak_omega) >= 1


def test_parse_objective():
    obj = parse_objective("peak:y1+0.5*peak:y3")
    assert [(w, q.name) for w, q in obj.terms] == [(1.0, "peak:y1"), (0.5, "peak:y3")]
    assert obj.name == "peak:y1+0.5*peak:y3"
    assert [q.name for _, q in obj.band_maxima] == ["peak:y1", "peak:y3"] and obj.integrals == []
    assert parse_objective("integral:peak:x1").name == "integral:peak:x1"
    for bad, needle in [
        ("peak:y1+", "expected QUANTITY"),
        ("0*peak:y1", "must be > 0"),
        ("peak:y1+peak:y1", "appears twice"),
        ("x*peak:y1", "unknown objective"),
        ("-1*peak:y1", "unknown objective"),
    ]:
        with pytest.raises(ParameterError, match=needle):
            parse_objective(bad)


def test_parse_errors():
    assert parse_quantity("integral:amplitude:y2").name == "integral:amplitude:y2"
    c = parse_constraint("amplitude:x1 <= 0.8")
    assert (c.quantity.kind, c.quantity.output, c.limit) == ("amplitude", "x1", 0.8)
    for bad in ("max:x1", "peak:", "peak:x1:x2", "integral:x1"):
        with pytest.raises(ParameterError, match="unknown objective"):
            parse_quantity(bad)
    for bad in ("amplitude:x1>=0.8", "amplitude:x1<=fast", "amplitude:x1", "amplitude:x1<=inf"):
        with pytest.raises(ParameterError):
            parse_constraint(bad)
    with pytest.raises(ParameterError, match="unknown parameter"):
        optimize("bilinear-damping", {"c_nope": (0.1, 1)}, "peak:x1", "0.9:1.0:0.1", verify=False)
    with pytest.raises(ParameterError, match="lo < hi"):
        optimize("bilinear-damping", {"c_plus": (1, 0.1)}, "peak:x1", "0.9:1.0:0.1", verify=False)
    with pytest.raises(ParameterError, match="unknown output"):
        optimize("bilinear-damping", {"c_plus": (0.1, 1)}, "peak:x9", "0.9:1.0:0.1", verify=False)


def test_cli_json(capsys):
    argv = ["optimize", "bilinear-damping", "--param", "c_minus=0.2:1", "--param", "c_plus=0.05:0.3"]
    argv += ["--objective", "peak:x1", "--omega", "0.8:1.0:0.1", "--max-iter", "3", "--json"]
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    assert {"optimum", "objective_rom", "objective_full", "evaluations"} <= set(out)
    assert set(out["optimum"]) == {"c_minus", "c_plus"}
    assert isinstance(out["evaluations"], int) and out["evaluations"] > 0
    assert isinstance(out["objective_rom"], float) and isinstance(out["objective_full"], float)
    for name, v in out["optimum"].items():
        lo, hi = out["bounds"][name]
        assert lo <= v <= hi


def test_cli_track_radius(capsys):
    """--track-radius 0 evaluates the whole band at every point: the same result, every point a
    band evaluation."""
    argv = ["optimize", "bilinear-damping", "--param", "c_minus=0.2:1", "--param", "c_plus=0.05:0.3"]
    argv += ["--objective", "peak:x1", "--omega", "0.8:1.0:0.05", "--max-iter", "4", "--json"]
    runs = []
    for extra in ([], ["--track-radius", "0"]):
        assert main(argv + extra) == 0
        runs.append(json.loads(capsys.readouterr().out))
    tracked, every = runs
    assert every["counts"]["parameter_points"] == every["counts"]["band_evaluations"]
    for name, v in tracked["optimum"].items():
        assert v == pytest.approx(every["optimum"][name], rel=1e-6)


def _run(argv: list[str]) -> tuple[int, str, str]:
    env = dict(os.environ, PYTHONPATH=str(SRC), COLUMNS="200")
    p = subprocess.run([sys.executable, "-m", "pwlreduce", *argv], capture_output=True, text=True, timeout=120, env=env)
    return p.returncode, p.stdout, p.stderr


BASE = ["optimize", "bilinear-damping", "--omega", "0.9:1.0:0.1"]


@pytest.mark.parametrize(
    "extra, needle",
    [
        (["--param", "c_nope=0.1:1"], "unknown parameter 'c_nope'"),
        (["--param", "c_plus=1:0.1"], "LO must be less than HI"),
        (["--param", "c_plus=0.1"], "expected NAME=LO:HI"),
        (["--param", "c_plus=0.1:1", "--objective", "max:x1"], "unknown objective 'max:x1'"),
        (["--param", "c_plus=0.1:1", "--objective", "peak:x9"], "unknown output 'x9'"),
        (["--param", "c_plus=0.1:1", "--constraint", "amplitude:x1>=0.8"], "only QUANTITY<=LIMIT"),
        (["--param", "c_plus=0.1:1", "--track-radius", "2"], "must be a number in [0, 1]"),
    ],
)
def test_cli_bad_input_is_one_error_line(extra, needle):
    code, out, err = _run([*BASE, *extra])
    assert code == 2, err
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("pwlreduce: error: ") and needle in lines[0], lines[0]
    assert out == ""
