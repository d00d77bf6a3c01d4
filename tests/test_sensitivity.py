"""Parameter sensitivities of periodic orbits (pwlreduce.sensitivity) against finite differences.

Every derivative is compared with a Richardson-extrapolated central difference of the same
quantity recomputed from orbits shot at p ± h, p ± h/2, p ± h/4 (h = 1e-2 |p| and 1e-3 |p|
unless said: it must match one of the two, see _check).  The tolerance is 1e-8 relative to the reference, with a floor for
derivatives much smaller than the quantity's own size v (for a time of an extremum, the period
T): the reference's noise is about (round-off of the quantity)/h ≈ 1e-15 v / (1e-2 |p|); a time
is located only to δt ≈ ε_mach |terms of ȯ| / |ö| (a flat extremum of a fast output: 1e-13 and
more), so derivatives far below v/|p| (an extremum's time that barely moves: 1e-5 against
T/p ≈ 8) cannot be checked to 1e-8 of themselves by differences.  The floor is
1e-8 · 1e-3 v/|p| = 1e-11 v/|p|.
"""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest
from systems import richardson_reference

from pwlreduce.cli import main
from pwlreduce.errors import DiscontinuousSensitivityError, ParameterError
from pwlreduce.sensitivity import orbit_gradient, orbit_sensitivity, orbit_values

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")


def _check(model, omega, params, variant, rtol=1e-8, h_rel=(1e-2, 1e-3), system_file=None):
    """Every derivative against the references with steps ``h_rel`` (relative to |p|): it must
    match one of them (a large step is truncation-limited where the quantity is strongly
    nonlinear in p, a small one noise-limited for the times of flat extrema)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = orbit_sensitivity(model, omega, params, variant, system_file=system_file)
        eps = res.parameter_values.get("eps")
        worst = {}
        for p in params:
            p0 = res.parameter_values[p]
            steps = h_rel.get(p, (1e-2, 1e-3)) if isinstance(h_rel, dict) else h_rel
            refs = [
                richardson_reference(model, omega, p, variant, p0, eps, res.orbit.z0, h, system_file) for h in steps
            ]
            assert set(res.derivatives[p]) | set(res.not_differentiable) == set(res.values)
            errs = {}
            for name, d in res.derivatives[p].items():
                size = res.values["period"] if "_t_" in name else abs(res.values[name])  # (a time: to ulps of T)
                errs[name] = min(abs(d - ref[name]) / (abs(ref[name]) + 1e-3 * size / abs(p0)) for ref in refs)
            name = max(errs, key=errs.get)
            worst[p] = (name, errs[name])
            assert errs[name] <= rtol, (p, name, res.derivatives[p][name], [ref[name] for ref in refs])
    return res, worst


def test_quarter_car_full_model():
    # (ε ± 1 % moves the full model's y2 maximum to another local maximum: a smaller step for ε)
    res, _ = _check("bilinear-damping", 0.9, ["c_plus", "c_minus", "eps"], "full", h_rel={"eps": (1e-3, 3e-4)})
    assert res.not_differentiable == {}
    assert res.derivatives["c_plus"]["period"] == 0.0
    # the envelope formula: the extremum's derivative is not the output's derivative at a fixed time elsewhere
    assert res.values["x1_max"] > 0 > res.derivatives["c_plus"]["x1_max"]


def _complex_stepped(res, params) -> bool:
    """Whether the result's runtime arrays' derivatives were complex steps for every parameter."""
    note = next(n for n in res.notes if n.startswith("runtime arrays' derivatives"))
    return "Richardson" not in note and all(p in note for p in params)


def test_quarter_car_min_rom():
    res, _ = _check("bilinear-damping", 0.9, ["c_plus", "c_minus"], "min")
    assert _complex_stepped(res, ["c_plus", "c_minus"])


def test_quarter_car_far_field_and_plus_roms():
    # (a tabled ROM's manifolds and matching carry the complex step: exact arrays' derivatives)
    for variant in ("far-field", "plus"):
        res, _ = _check("bilinear-damping", 0.9, ["c_plus", "c_minus"], variant)
        assert _complex_stepped(res, ["c_plus", "c_minus"])


def test_bilinear_stiffness_full_and_min():
    _check("bilinear-stiffness", 1.0, ["k_minus"], "full")
    res, _ = _check("bilinear-stiffness", 1.0, ["k_minus"], "min")
    assert _complex_stepped(res, ["k_minus"])
    res, _ = _check("bilinear-stiffness", 1.0, ["k_minus", "c"], "critical")
    assert _complex_stepped(res, ["k_minus", "c"])


def test_system_file_full_and_min():
    # a system file's sympy entries evaluated at a complex parameter: exact arrays' derivatives for
    # its full model and its ROMs (the bump stop's k_b and δ, the damper's c⁺ and c⁻)
    bump = "examples/quarter_car_bump.toml"
    for variant, params in (("full", ["k_b", "c_plus", "delta", "c_minus"]), ("min", ["k_b", "delta", "c_plus"])):
        res, _ = _check(None, 0.9, params, variant, system_file=bump)
        assert _complex_stepped(res, params)
        assert res.derivatives["k_b"]["x1_max"] != 0.0
    res, _ = _check(None, 0.9, ["c_minus", "R"], "min", system_file="examples/quarter_car.toml")
    assert _complex_stepped(res, ["c_minus", "R"])


def test_extremum_at_a_crossing_where_the_rate_vanishes():
    # regression: x1 = x − z of the bump-stop quarter car has ẋ1 = x2 − y2, the damper's switching
    # function, so its minimum is at the damper's crossing, where ȯ = 0 on both sides up to round-off
    # (±0.0 or ±1e-17): at c⁻ − 1e-3 |c⁻| and δ ± 0.25 % the signs came out as (0, 0) or (0, −) and
    # no candidate was found ("no extremum of output x1 found"); it is a smooth extremum, not a kink
    bump = "examples/quarter_car_bump.toml"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for variant, name, p in (("full", "c_minus", 0.0999), ("full", "delta", 0.50125), ("full", "delta", 0.49875),
                                 ("min", "c_minus", 0.10005)):  # fmt: skip
            base, orbit = orbit_values(None, 0.9, variant, system_file=bump)
            got, _ = orbit_values(None, 0.9, variant, values={name: p}, z0=orbit.z0, system_file=bump)
            assert abs(got["x1_min"] - base["x1_min"]) < 1e-2
            assert abs(got["x1_t_min"] - base["x1_t_min"]) < 1e-2
        res = orbit_sensitivity(None, 0.9, ["c_minus"], "full", system_file=bump)
        assert "x1_min" in res.derivatives["c_minus"] and "x1_t_min" in res.derivatives["c_minus"]


def test_clearance_gap_full():
    _check("clearance", 1.0, ["gap"], "full")


@pytest.mark.slow
def test_quarter_car_auto_and_max_rom():
    _check("bilinear-damping", 0.9, ["c_plus", "c_minus", "eps"], "auto")
    _check("bilinear-damping", 0.9, ["c_plus", "c_minus", "eps"], "max")


@pytest.mark.slow
def test_bilinear_stiffness_eps_and_auto():
    # the full model's y2_t_min at ε = 0.01 varies on the scale δε ~ 1e-4 (the central difference's
    # error is 2.6e5 δε² at δε ≤ 1e-5, with much larger higher terms at 1e-4), and below δε = 3e-6
    # the reference is noise (y2's minimum is flat: its time is located to ~1e-13): no step resolves
    # it to 1e-8; the h² law of the central differences agrees with the derivative to 1.5e-8
    _check("bilinear-stiffness", 1.0, ["eps"], "full", rtol=1e-6, h_rel=(1e-3, 3e-4))
    res, _ = _check("bilinear-stiffness", 1.0, ["k_minus", "eps"], "auto")
    # the auto ROM's lifted y2 peaks where its lift changes region (a corner at a crossing, ȯ from
    # > 0 to < 0 across it): the maximum follows the crossing, so it and its time have derivatives,
    # which _check matched against the re-shot orbits' Richardson differences above
    assert res.not_differentiable == {}
    assert {"y2_max", "y2_t_max"} <= set(res.derivatives["k_minus"])
    assert res.values["y2_t_max"] in res.orbit.run.seg_t[1:]  # (at a crossing: a kink)
    # the adjoint follows the corner's crossing too (ℓ − (ȯ/ṡ_j) S_z[j]), and says so
    g = orbit_gradient("bilinear-stiffness", 1.0, "y2_max", ["k_minus", "eps"], "auto")
    assert "adjoint" in g.notes[0] and "kink" in g.notes[0]
    for p in ("k_minus", "eps"):
        assert g.gradient[p] == pytest.approx(res.derivatives[p]["y2_max"], rel=1e-10)


@pytest.mark.slow
def test_half_car():
    _check("half-car", 8.0, ["zeta_f_plus", "zeta_r_minus", "eps"], "full")
    _check("half-car", 8.0, ["zeta_f_plus", "zeta_r_minus"], "auto")


@pytest.mark.slow
def test_clearance_roms():
    res, _ = _check("clearance", 1.0, ["gap", "k_c", "eps"], "min")
    assert _complex_stepped(res, ["gap", "k_c", "eps"])
    _check("clearance", 1.0, ["gap", "k_c"], "auto")


#: the paper's Fig. 2, whose discontinuous ROM's orbit slides once per period for 0.05494
FIG2 = dict(eps=0.01, values={"c_plus": 0.01, "c_minus": 1.8})


def test_discontinuous_rom_sliding_orbit_refusals(monkeypatch):
    # (the orbits that cross the jump surfaces or slide are differentiated:
    # tests/test_sensitivity_discontinuous.py; what is not covered says where the orbit slides and
    # why): a sliding field without a constant jump direction (the general nonlinear sliding ODE),
    # forced here on the paper's ROM
    import dataclasses

    import pwlreduce.engine.filippov as fil

    real = fil.sliding_model
    monkeypatch.setattr(fil, "sliding_model", lambda *a: dataclasses.replace(real(*a), affine=False, reason="test"))
    match = (
        r"slides \(on surface h\(x, h_c\(x, t\)\) between t = 5\.8674\d* and t = 5\.9223\d*.*no constant jump direction"
    )
    with pytest.raises(DiscontinuousSensitivityError, match=match):
        orbit_sensitivity("bilinear-damping", 0.94, ["c_plus"], "discontinuous", **FIG2)
    with pytest.raises(DiscontinuousSensitivityError, match=match):
        orbit_gradient("bilinear-damping", 0.94, "x1_max", ["c_plus"], "discontinuous", **FIG2)


def test_unknown_parameter():
    with pytest.raises(ParameterError, match="unknown parameter 'nope'.*c_minus"):
        orbit_sensitivity("bilinear-damping", 0.9, ["nope"], "full")


def test_cli_json_shape(capsys):
    assert main(["sensitivity", "bilinear-damping", "--omega", "0.9", "--param", "c_plus", "--param", "eps",
                 "--variant", "full", "--json"]) == 0  # fmt: skip
    out = json.loads(capsys.readouterr().out)
    assert out["omega"] == 0.9
    names = {f"{o}_{k}" for o in ("x1", "x2", "y1", "y2") for k in ("max", "min", "t_max", "t_min")}
    assert names | {"period", "floquet_max_abs"} == set(out["values"])
    assert set(out["derivatives"]) == {"c_plus", "eps"}
    for d in out["derivatives"].values():
        assert set(d) == set(out["values"]) and all(isinstance(v, float) for v in d.values())
    assert out["not_differentiable"] == {} and out["notes"]


def test_cli_table_and_bad_input(capsys):
    assert main(["sensitivity", "bilinear-damping", "--omega", "0.9", "--param", "c_minus", "--variant", "full"]) == 0
    text = capsys.readouterr().out
    assert "d/dc_minus" in text and "x1_max" in text and "floquet_max_abs" in text
    assert main(["sensitivity", "bilinear-damping", "--omega", "0.9", "--param", "nope"]) == 2
    err = capsys.readouterr().err
    assert (
        err.startswith("pwlreduce: error:") and "unknown parameter 'nope'" in err and len(err.strip().splitlines()) == 1
    )
    assert main(["sensitivity", "bilinear-damping", "--omega", "0.9"]) == 2  # --param is required
    assert "--param" in capsys.readouterr().err


# ------------------------------------------------------------------------------------------------
# the closed-form Floquet derivative and the adjoint gradient
# ------------------------------------------------------------------------------------------------
def test_floquet_derivative_is_closed_form():
    # (its value is checked against the Richardson reference of reshot orbits by every _check above)
    res = orbit_sensitivity("bilinear-damping", 0.9, ["c_plus"], "full")
    assert any("floquet_max_abs: closed form" in n for n in res.notes)


def _check_gradient(model, omega, objectives, params, variant, h_rel=(1e-2, 1e-3)):
    """orbit_gradient against the Richardson references of reshot orbits (as _check: 1e-8 relative,
    the same floor) and against the forward sensitivities of orbit_sensitivity (1e-9 relative)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fwd = orbit_sensitivity(model, omega, params, variant)
        eps = fwd.parameter_values.get("eps")
        refs = {
            p: [
                richardson_reference(model, omega, p, variant, fwd.parameter_values[p], eps, fwd.orbit.z0, h)
                for h in h_rel
            ]
            for p in params
        }
        for obj in objectives:
            g = orbit_gradient(model, omega, obj, params, variant)
            # (the same orbit and extremum; the engine's runs differ by their outputs, so to round-off)
            assert g.value == pytest.approx(fwd.values[obj], rel=1e-14, abs=1e-15)
            assert g.t == pytest.approx(fwd.values[obj.replace("_m", "_t_m")], abs=1e-12 * fwd.values["period"])
            assert g.params == tuple(params) and set(g.gradient) == set(params)
            for p in params:
                p0 = fwd.parameter_values[p]
                err = min(
                    abs(g.gradient[p] - ref[obj]) / (abs(ref[obj]) + 1e-3 * abs(g.value) / abs(p0)) for ref in refs[p]
                )
                assert err <= 1e-8, (obj, p, g.gradient[p], [ref[obj] for ref in refs[p]])
                d = fwd.derivatives[p][obj]
                assert abs(g.gradient[p] - d) <= 1e-9 * abs(d) + 1e-12 * abs(g.value) / abs(p0), (
                    obj,
                    p,
                    g.gradient[p],
                    d,
                )


def test_gradient_quarter_car_full():
    _check_gradient("bilinear-damping", 0.9, ["x1_max", "x2_min", "y2_max"], ["c_plus", "c_minus", "eps", "k", "m"],
                    "full")  # fmt: skip


def test_gradient_bilinear_stiffness_and_clearance_full():
    _check_gradient("bilinear-stiffness", 1.0, ["x1_max", "y1_min"], ["k_minus", "c"], "full")
    _check_gradient("clearance", 1.0, ["x1_max"], ["gap", "k_c"], "full")


@pytest.mark.slow
def test_gradient_half_car_and_roms():
    _check_gradient("half-car", 8.0, ["x1_max", "y3_min"], ["zeta_f_plus", "zeta_r_minus", "eps"], "full")
    _check_gradient("bilinear-damping", 0.9, ["x1_max", "x1_min"], ["c_plus", "c_minus"], "min")
    _check_gradient("clearance", 1.0, ["x1_max"], ["gap", "k_c"], "min")


def test_gradient_refuses():
    with pytest.raises(ParameterError, match="unknown objective 'z9_max'.*x1_max"):
        orbit_gradient("bilinear-damping", 0.9, "z9_max", ["c_plus"], "full")


@pytest.mark.parametrize(
    ("model", "omega"), [("bilinear-damping", 0.9), ("bilinear-stiffness", 1.0), ("half-car", 8.0), ("clearance", 1.0)]
)
def test_complex_step_arrays(model, omega):
    # the complex step's A' against the Richardson differences of rebuilt models (an independent
    # reference, O(h⁶) with h = 1e-3 |p|: agreement to ~1e-12 of max |A'|), for every parameter the
    # builder carries a complex value through; the real part is the base model's, to round-off
    from pwlreduce.sensitivity._orbit import ComplexStepDerivative, ComplexStepError, RuntimeDerivative, _problem

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        pb = _problem(model, omega, ["eps"], "full", None, None, None, 1, 1, 1e-3, "test")
        stepped = 0
        for name, p0 in [("eps", pb.eps), *sorted(pb.base.system.params.items())]:
            try:
                cs = ComplexStepDerivative(pb.make, pb.eps, pb.values, name, p0, pb.rt)
            except ComplexStepError:
                continue
            stepped += 1
            ref = RuntimeDerivative(pb.make, pb.eps, pb.values, name, p0, pb.rt, 1e-3)
            form = cs.forms[0, 1]
            for a in ("M", "N", "L", "K"):
                got, want = cs.rows(0, pb.rt.n_regions)[a], ref.rows(0, pb.rt.n_regions)[a]
                assert np.max(np.abs(got - want), initial=0) <= 1e-10 * max(1.0, np.max(np.abs(want))), (name, a)
                base = getattr(pb.rt, a)
                assert np.allclose(np.real(getattr(form, a)), base, rtol=1e-15, atol=1e-300), (name, a)
            for got, want in ((cs.dS_z, ref.dS_z), (cs.dS_phi, ref.dS_phi)):
                assert np.max(np.abs(got - want), initial=0) <= 1e-10 * max(1.0, np.max(np.abs(want))), name
    # (the half car's road delay depends on v, a, b, M, k_f, k_r: built in float, Richardson there)
    assert stepped >= {"half-car": 9}.get(model, 1 + len(pb.base.system.params))


ROM_CASES = [
    ("bilinear-damping", 0.9, v, None, ["c_minus", "c_plus", "eps"])
    for v in ("min", "max", "far-field", "critical", "plus", "minus", "auto")
]
ROM_CASES += [
    ("bilinear-stiffness", 1.0, "min", None, ["k_minus", "eps"]),
    ("bilinear-stiffness", 1.0, "auto", None, ["k_minus"]),
    ("half-car", 8.0, "min", None, ["zeta_f_plus"]),
    ("half-car", 8.0, "auto", None, ["zeta_f_plus"]),
    ("clearance", 1.0, "min", None, ["gap", "k_c"]),
    ("clearance", 1.0, "far-field", None, ["gap"]),
    ("clearance", 1.0, "auto", None, ["gap", "k_c"]),
    (None, 0.9, "full", "examples/quarter_car.toml", ["c_minus", "R"]),
    (None, 0.9, "auto", "examples/quarter_car.toml", ["c_minus"]),
    (None, 0.9, "full", "examples/quarter_car_bump.toml", ["k_b", "delta"]),
    (None, 0.9, "min", "examples/quarter_car_bump.toml", ["k_b", "delta"]),
    (None, 0.9, "auto", "examples/quarter_car_bump.toml", ["k_b"]),
]


@pytest.mark.parametrize(("model", "omega", "variant", "system_file", "params", "order"),
                         [(*c, 1) for c in ROM_CASES] + [("bilinear-damping", 0.9, "min", None, ["c_minus", "eps"], "exact"),
                          ("clearance", 1.0, "min", None, ["gap"], "exact"), ("half-car", 8.0, "min", None, ["k_f"], 2)])  # fmt: skip
def test_complex_step_arrays_roms_and_system_files(model, omega, variant, system_file, params, order):
    # the ROMs' (manifolds of order 1, 2 and exact, matching, lattices, the bridged composition) and
    # the system files' complex step against the Richardson differences of rebuilt models, as above; a keyed
    # selector's regions (auto) are aligned as the Richardson differences align them.  The real
    # part of the complex build is the base model's; array_derivative takes the complex step for
    # every selector
    from pwlreduce.sensitivity._orbit import (
        ComplexStepDerivative,
        RuntimeDerivative,
        _problem,
        array_derivative,
    )

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        pb = _problem(model, omega, params, variant, None, None, system_file, order, 1, 1e-3, "test")
        rt = pb.rt
        for name in params:
            cs = ComplexStepDerivative(pb.make, pb.eps, pb.values, name, pb.p0[name], rt)
            ref = RuntimeDerivative(pb.make, pb.eps, pb.values, name, pb.p0[name], rt, 1e-3)
            got, want = cs.rows(0, rt.n_regions), ref.rows(0, rt.n_regions)
            got.update(S_z=cs.dS_z, S_phi=cs.dS_phi)
            want.update(S_z=ref.dS_z, S_phi=ref.dS_phi)
            scale = max(1.0, max(np.max(np.abs(w), initial=0) for w in want.values()))
            for a in got:
                assert np.max(np.abs(got[a] - want[a]), initial=0) <= 1e-10 * scale, (name, a)
            form = cs.forms[0, 1]
            for a in ("M", "N", "L", "K", "S_z", "S_phi"):
                assert np.allclose(np.real(getattr(form, a)), getattr(rt, a), rtol=1e-14, atol=1e-14), (name, a)
            assert type(array_derivative(pb, name, rt, 1e-3)) is ComplexStepDerivative


def test_complex_step_refused_by_abs_in_a_system_file(tmp_path):
    # |·| is not analytic (a complex step through it would be silently wrong): a system file using
    # abs() refuses the complex value and takes the Richardson differences
    from pwlreduce.sensitivity._orbit import (
        ComplexStepDerivative,
        ComplexStepError,
        RuntimeDerivative,
        _problem,
        array_derivative,
    )

    with open("examples/quarter_car.toml") as fh:
        text = fh.read()
    assert text.count('"-c_minus/m') == 2
    path = tmp_path / "qc_abs.toml"
    # (a name of its own: the paper's c_minus is a positive symbol, whose abs() sympy drops)
    path.write_text(text.replace("c_minus = 0.5", "c_minus = 0.5\nc_x = -0.5").replace('"-c_minus/m', '"-abs(c_x)/m'))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        pb = _problem(None, 0.9, ["c_x"], "full", None, None, str(path), 1, 1, 1e-3, "test")
        assert pb.complex_step
        with pytest.raises(ComplexStepError, match="abs or sign"):
            ComplexStepDerivative(pb.make, pb.eps, pb.values, "c_x", -0.5, pb.rt)
        assert type(array_derivative(pb, "c_x", pb.rt, 1e-3)) is RuntimeDerivative


def test_sensitivities_at_one_point_build_its_models_once(monkeypatch):
    """Orbit sensitivities at several frequencies of one parameter point (a peak's location, a
    design's band) build the base model and its complex-step models once (_orbit._built), with
    the same numbers as when every model is built afresh."""
    from pwlreduce.sensitivity import _orbit

    names = ["c_minus", "c_plus"]
    builds = []
    real = _orbit.build_model
    monkeypatch.setattr(_orbit, "build_model", lambda *a, **k: builds.append(1) or real(*a, **k))
    _orbit._BUILT.clear()
    first = [orbit_sensitivity("bilinear-damping", w, ["omega", *names]) for w in (0.9, 1.0, 1.1)]
    assert len(builds) == 1 + len(names)  # the base model and one complex-step model per parameter
    again = orbit_sensitivity("bilinear-damping", 1.0, names, values={"c_minus": 0.3})
    assert len(builds) == 2 * (1 + len(names))  # another point: built again
    for w, res in zip((0.9, 1.0, 1.1), first):
        _orbit._BUILT.clear()
        fresh = orbit_sensitivity("bilinear-damping", w, ["omega", *names])
        assert fresh.derivatives == res.derivatives and fresh.values == res.values
    assert again.derivatives["c_minus"] != first[1].derivatives["c_minus"]


def test_signs_beyond_a_run_of_zero_rates():
    """_beyond_zeros: a grid point inside a run of zero rates takes the signs beyond the run, in
    the periodic sequence of the intervals' start and end signs (found on a held-out system whose
    x1 minimum sat on two crossings a sliver apart, where ẋ1 = 0 on both: no extremum was found)."""
    from pwlreduce.sensitivity._orbit import _beyond_zeros

    # column 0: rates −, −, 0, 0, +, + (interval starts) with ends −, 0, 0, +, +, −: a minimum over
    # the zero run at grid points 2 and 3; column 1: no zeros (unchanged); column 2: all zero
    s0 = np.array([[-1, 1, 0], [-1, 1, 0], [0, -1, 0], [0, -1, 0], [1, 1, 0], [1, 1, 0]])
    s1 = np.array([[-1, 1, 0], [0, 1, 0], [0, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]])
    sp = np.roll(s1, 1, axis=0)
    left = np.where(sp != 0, sp, np.roll(s0, 1, axis=0))
    right = np.where(s0 != 0, s0, s1)
    got_left, got_right = _beyond_zeros(s0, s1, left, right)
    np.testing.assert_array_equal(got_left[:, 0], [-1, -1, -1, -1, 1, 1])
    np.testing.assert_array_equal(got_right[:, 0], [-1, -1, 1, 1, 1, 1])
    np.testing.assert_array_equal(got_left[:, 1], left[:, 1])
    np.testing.assert_array_equal(got_right[:, 1], right[:, 1])
    assert not got_left[:, 2].any() and not got_right[:, 2].any()
