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
from systems import richardson_reference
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


# ------------------------------------------------------------------------------------------------
# sliding orbits (the paper's Fig. 2 and its mirror image: one sliding phase per period)
# ------------------------------------------------------------------------------------------------
FIG2 = {"c_plus": 0.01, "c_minus": 1.8}
FIG2_MIRROR = {"c_plus": 1.8, "c_minus": 0.01}


SLIDING_CASES = [
    (0.94, FIG2, 0.01),
    (0.94, FIG2_MIRROR, 0.01),
    (1.2, FIG2, 0.1),
    # (two sliding phases, one through t = 0; y2's minimum inside a sliding phase)
    (1.6, FIG2, 0.01),
    (2.5, FIG2, 0.01),
]


@pytest.mark.parametrize(("omega", "base", "eps"), SLIDING_CASES)
def test_sliding_orbit_against_richardson(omega, base, eps):
    # every derivative (the orbit through the sliding entry's saltation and the sliding field's
    # variational equations, the extrema, the Floquet multiplier) against Richardson references of
    # reshot sliding orbits, to 1e-8 with the floor of _check; x1 is held constant by the sliding
    # motion (stick: x2 = 0), so the time of its extremum there is not differentiable
    params = ["c_plus", "c_minus", "eps", "R"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = orbit_sensitivity("bilinear-damping", omega, params, DISC, eps=eps, values=base)
        assert "sliding" in res.notes[0]
        flat = "x1_t_min" if base is FIG2 else "x1_t_max"
        assert set(res.not_differentiable) == {flat} and "on an interval" in res.not_differentiable[flat]
        for p in params:
            p0 = res.parameter_values[p]
            refs = [
                richardson_reference("bilinear-damping", omega, p, DISC, p0, eps, res.orbit.z0, h, values=base)
                for h in (1e-2, 1e-3)
            ]
            for name, d in res.derivatives[p].items():
                size = res.values["period"] if "_t_" in name else abs(res.values[name])
                err = min(abs(d - ref[name]) / (abs(ref[name]) + 1e-3 * size / abs(p0)) for ref in refs)
                if p == "R" and (name == "floquet_max_abs" or "_t_" in name):
                    # the orbit scales with R (homogeneous surface, linear fields): the multipliers and
                    # the times do not depend on it, the derivative is 0 and only its round-off is
                    # measured.  At Ω = 2.5 the sliding starts at t = 0 with a small normal rate
                    # (ṡ⁻ = −0.0028), whose 1/ṡ⁻² in dS/dp amplifies it to 3.4e-11 |μ| (3.2 × the floor
                    # above): held to 1e-10 of the quantity instead
                    assert abs(d) <= 1e-10 * size, (p, name, d)
                    continue
                assert err <= 1e-8, (p, name, d, [ref[name] for ref in refs])


def _sliding_orbit(base, eps, omega, params, values=None):
    from pwlreduce.periodic import ShootingOptions, shoot
    from pwlreduce.sensitivity._orbit import _problem, _sliding_orbit, array_derivative, solve_sliding
    from pwlreduce.sensitivity._sliding import SlidingOrbit

    vals = {**base, **(values or {})}
    pb = _problem("bilinear-damping", omega, params or ["c_plus"], DISC, eps, vals, None, 1, 1, 1e-3, "t")
    opt = ShootingOptions(tol=1e-12)
    orbit = shoot(pb.base, omega, None, options=opt)
    derivs = [array_derivative(pb, p, pb.rt, 1e-3) for p in params]
    so = _sliding_orbit(SlidingOrbit, pb.rt, pb.rt.period, orbit.z0, opt, 1, "t", derivs, "")
    if params:
        solve_sliding(so, orbit)
    return so


def test_sliding_lift_derivatives_inside_and_at_the_entry():
    # the formulas of an extremum inside a sliding phase and of a one-sided one at a sliding entry
    # (not reached by the paper's models' extrema), checked where they apply to any time: the
    # Filippov-weighted lift's value and rate at a fixed time inside the sliding phase, and the
    # value at the entry along the entry, against Richardson differences of reshot orbits
    omega, p, p0 = 0.94, "c_minus", 1.8
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        so = _sliding_orbit(FIG2, 0.01, omega, [p])
        g = next(i for i, s in enumerate(so.segs) if s.kind == "slide")
        sg = so.segs[g]
        tm = 0.5 * (sg.t0 + sg.t1)
        i_out = so.rt.output_names.index("y2")
        h = 1e-30
        z, S = so.at(tm, g)
        o_c, do_c = so.output(sg, i_out, z + 1j * h * S[:, 0], tm, 0, h)
        got = {"o": float(np.imag(o_c)) / h, "do": float(np.imag(do_c)) / h}
        entry = so.extremum_derivative((0.0, sg.t0, g, 1, False, False), i_out)[0][0]

        def at(q):
            o2 = _sliding_orbit(FIG2, 0.01, omega, [], {p: q})
            g2 = next(i for i, s in enumerate(o2.segs) if s.kind == "slide")
            s2 = o2.segs[g2]
            zz = o2.state(tm, g2)
            o, do = o2.output(s2, i_out, zz, tm)
            oe, _ = o2.output(s2, i_out, s2.z0, s2.t0)
            return {"o": float(np.real(o)), "do": float(np.real(do)), "entry": float(np.real(oe))}

        ref = _rich(at, p0, 1e-3 * p0)
    # ö (the denominator of dt*/dp inside a sliding phase): a complex step in time along the flow
    F = sg.M @ z + sg.N @ so.rt.phi(tm)
    ddo = float(np.imag(so.output(sg, i_out, z + 1j * h * F, tm + 1j * h)[1])) / h
    ref_t = _rich(lambda t: {"do": float(np.real(so.output(sg, i_out, so.state(t, g), t)[1]))}, tm, 1e-3)
    assert abs(ddo - ref_t["do"]) <= 1e-8 * abs(ref_t["do"]), (ddo, ref_t)
    assert abs(got["o"] - ref["o"]) <= 1e-8 * abs(ref["o"]), (got, ref)
    assert abs(got["do"] - ref["do"]) <= 1e-8 * abs(ref["do"]), (got, ref)
    assert abs(entry - ref["entry"]) <= 1e-8 * abs(ref["entry"]), (entry, ref)


def test_sliding_orbit_gradient_and_cli(capsys):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = orbit_sensitivity("bilinear-damping", 0.94, ["c_plus", "c_minus"], DISC, eps=0.01, values=FIG2)
        g = orbit_gradient("bilinear-damping", 0.94, "y1_max", ["c_plus", "c_minus"], DISC, eps=0.01, values=FIG2)
    assert g.gradient == {p: res.derivatives[p]["y1_max"] for p in ("c_plus", "c_minus")}
    assert "slides" in g.notes[0]
    assert main(["sensitivity", "bilinear-damping", "--omega", "0.94", "--param", "c_plus", "--variant", DISC,
                 "--eps", "0.01", "--set", "c_plus=0.01", "--set", "c_minus=1.8", "--json"]) == 0  # fmt: skip
    out = json.loads(capsys.readouterr().out)
    assert out["derivatives"]["c_plus"]["x1_t_min"] is None and "x1_t_min" in out["not_differentiable"]
    assert out["derivatives"]["c_plus"]["y1_max"] == pytest.approx(res.derivatives["c_plus"]["y1_max"], rel=1e-12)


@pytest.mark.parametrize(("omega", "eps"), [(0.94, 0.01), (1.6, 0.01)])
def test_sliding_orbit_omega_derivatives(omega, eps):
    # Ω at fixed phase through the sliding field too ((M_F, N_F) of the θ-form), against the
    # Richardson difference in Ω of reshot sliding orbits
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = orbit_sensitivity("bilinear-damping", omega, ["omega"], DISC, eps=eps, values=FIG2)
        ref = _rich(
            lambda w: orbit_values("bilinear-damping", w, DISC, eps=eps, values=FIG2, z0=res.orbit.z0)[0],
            omega,
            1e-3 * omega,
        )
    assert res.derivatives["omega"]["period"] == pytest.approx(-2 * np.pi / omega**2, rel=1e-14)
    for name, d in res.derivatives["omega"].items():
        size = res.values["period"] if "_t_" in name else abs(res.values[name])
        assert abs(d - ref[name]) <= 1e-8 * (abs(ref[name]) + 1e-3 * size), (name, d, ref[name])


def test_frc_peak_of_sliding_orbits():
    # the FRC's peak over a band whose orbits slide (Fig. 2's parameters): value and frequency
    # against the Richardson difference of the peak recomputed at c⁻ ± h (measured 7e-11, 1.5e-10)
    from pwlreduce.sensitivity import frc_peak, frc_peak_sensitivity

    band = (0.7, 1.3)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = frc_peak_sensitivity("bilinear-damping", band, ["c_minus"], "x1", DISC, eps=0.01, values=FIG2)

        def f(p):
            v, w = frc_peak("bilinear-damping", band, "x1", DISC, eps=0.01, values={**FIG2, "c_minus": p})
            return {"peak": v, "omega": w}

        ref = _rich(f, 1.8, 1e-3 * 1.8)
    assert res.not_differentiable == {}
    d = res.derivatives["c_minus"]
    assert abs(d["x1_peak"] - ref["peak"]) <= 1e-8 * abs(ref["peak"])
    assert abs(d["x1_peak_omega"] - ref["omega"]) <= 1e-8 * abs(ref["omega"])


HALF_CAR_SLIDING = [
    # (asymmetric dampers: the discontinuous ROM's orbit slides on a damper's surface and crosses the
    # other damper's surface while sliding, front or rear)
    ({"zeta_f_plus": 0.01, "zeta_f_minus": 1.5, "zeta_r_plus": 0.01, "zeta_r_minus": 1.5}, 2.0),
    ({"zeta_f_plus": 1.5, "zeta_f_minus": 0.01}, 2.0),
]


@pytest.mark.parametrize(("values", "omega"), HALF_CAR_SLIDING)
def test_half_car_sliding_with_a_crossing_while_sliding(values, omega):
    from pwlreduce.sensitivity import _sliding

    p = "zeta_r_plus"
    seen = []
    real = _sliding.SlidingOrbit._entry

    def entry(self, a_, b_, t, j):  # (records the boundaries that leave a sliding phase on another surface)
        if a_.kind == "slide":
            seen.append((t, j))
        return real(self, a_, b_, t, j)

    with warnings.catch_warnings(), pytest.MonkeyPatch.context() as mp:
        warnings.simplefilter("ignore")
        mp.setattr(_sliding.SlidingOrbit, "_entry", entry)
        res = orbit_sensitivity("half-car", omega, [p], DISC, values=values)
        assert seen and "sliding" in res.notes[0]
        p0 = res.parameter_values[p]
        refs = [
            _rich(
                lambda q: orbit_values("half-car", omega, DISC, values={**values, p: q}, z0=res.orbit.z0)[0], p0, h * p0
            )
            for h in (1e-2, 1e-3)
        ]
    for name, d in res.derivatives[p].items():
        size = res.values["period"] if "_t_" in name else abs(res.values[name])
        err = min(abs(d - ref[name]) / (abs(ref[name]) + 1e-3 * size / abs(p0)) for ref in refs)
        assert err <= 1e-8, (name, d, [ref[name] for ref in refs])


def test_optimize_on_the_discontinuous_rom():
    # the design's gradients through the discontinuous ROM (its orbits cross or slide): the optimiser
    # runs on it and the full model is verified at the optimum (peak:x1 of the quarter car has its
    # optimum at the bounds' corner of largest damping, as on the other models)
    from pwlreduce.sensitivity.design import optimize

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = optimize("bilinear-damping", {"c_minus": (0.05, 1.0), "c_plus": (0.05, 1.0)}, "peak:x1", "0.5:1.5:0.02",
                       variant=DISC)  # fmt: skip
    assert res.variant == DISC
    assert res.optimum == pytest.approx({"c_minus": 1.0, "c_plus": 1.0}, abs=1e-6)
    assert np.isfinite(res.objective_rom) and np.isfinite(res.objective_full)
