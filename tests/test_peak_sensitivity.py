"""Ω as a parameter and the sensitivities of an FRC's peak over a band (pwlreduce.sensitivity).

The Ω-derivatives are compared with Richardson-extrapolated central differences of orbits
recomputed at Ω ± h; the peak's value and frequency with those of the peak recomputed
(:func:`frc_peak`, located on the exact ∂g/∂Ω = 0) at p ± h, p ± h/2, p ± h/4, h = 1e-2 |p|
and 1e-3 |p| (it must match one of them), to 1e-8 relative.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from pwlreduce._util import richardson as _richardson
from pwlreduce.errors import NotDifferentiableError, ParameterError
from pwlreduce.sensitivity import frc_peak, frc_peak_sensitivity, orbit_gradient, orbit_sensitivity, orbit_values

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")


def _rich(f, x0, h):
    d = []
    for hh in (h, h / 2, h / 4):
        up, dn = f(x0 + hh), f(x0 - hh)
        d.append({k: (up[k] - dn[k]) / (2 * hh) for k in up})
    return {k: float(_richardson([np.array(x[k]) for x in d])) for k in d[0]}


@pytest.mark.parametrize(
    ("model", "omega", "variant"),
    # (the stiffness oscillator's auto ROM at Ω = 1: its y2 maximum at a kink of the lift, which follows its crossing)
    [("bilinear-damping", 0.9, "full"), ("clearance", 1.0, "min"), ("bilinear-stiffness", 1.0, "auto")],
)
def test_omega_derivatives(model, omega, variant):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = orbit_sensitivity(model, omega, ["omega"], variant)
        ref = _rich(lambda w: orbit_values(model, w, variant, z0=res.orbit.z0)[0], omega, 1e-3 * omega)
    assert res.not_differentiable == {}
    # the adjoint takes Ω as any parameter (the same fixed-phase arrays' derivatives)
    g = orbit_gradient(model, omega, "x1_max", ["omega"], variant)
    assert g.gradient["omega"] == pytest.approx(res.derivatives["omega"]["x1_max"], rel=1e-9)
    assert res.derivatives["omega"]["period"] == pytest.approx(-2 * np.pi / omega**2, rel=1e-14)
    for name, d in res.derivatives["omega"].items():
        size = res.values["period"] if "_t_" in name else abs(res.values[name])
        assert abs(d - ref[name]) <= 1e-8 * (abs(ref[name]) + 1e-3 * size), (name, d, ref[name])


def _check_peak(model, band, param, output, variant, quantity="peak"):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = frc_peak_sensitivity(model, band, [param], output, variant, quantity)
        assert res.not_differentiable == {}, res.not_differentiable
        p0 = res.parameter_values[param]
        errs = []
        for h_rel in (1e-2, 1e-3):

            def f(p):
                v, w = frc_peak(model, band, output, variant, quantity, values={param: p})
                return {"peak": v, "omega": w}

            ref = _rich(f, p0, h_rel * abs(p0))
            d = res.derivatives[param]
            errs.append(
                max(
                    abs(d[f"{res.key}_peak"] - ref["peak"]) / abs(ref["peak"]),
                    abs(d[f"{res.key}_peak_omega"] - ref["omega"]) / abs(ref["omega"]),
                )
            )
            if errs[-1] <= 1e-8:
                break
    assert min(errs) <= 1e-8, (errs, res.derivatives)
    # the peak is a stationary point of the FRC, to round-off
    assert (
        abs(res.partials["g_omega"]) <= 1e-9 * abs(res.partials["g_omega_omega"]) * res.values[f"{res.key}_peak_omega"]
    )
    return res


def test_peak_quarter_car_full_and_auto():
    res = _check_peak("bilinear-damping", (0.5, 1.5), "c_minus", "x1", "full")
    assert 0.9 < res.values["x1_peak_omega"] < 1.0 and not res.at_edge
    _check_peak("bilinear-damping", (0.5, 1.5), "c_plus", "x1", "auto")


def test_peak_amplitude_bilinear_stiffness_and_clearance():
    _check_peak("bilinear-stiffness", (0.5, 1.5), "k_minus", "x1", "full")
    _check_peak("clearance", (0.5, 1.5), "gap", "x1", "full", "amplitude")


def test_peak_half_car():
    # the resonance of x2 near Ω = 7.1, in the front damper's ζ⁺
    _check_peak("half-car", (5.0, 10.0), "zeta_f_plus", "x2", "full")


def test_peak_not_differentiable():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        # a period doubling of the bilinear-stiffness oscillator's branch at Ω ≈ 2.1255 inside the band
        res = frc_peak_sensitivity("bilinear-stiffness", (1.9, 2.4), ["k_minus"], "x1", "full")
        assert set(res.not_differentiable) == {"x1_peak", "x1_peak_omega"}
        assert "period doubling" in res.not_differentiable["x1_peak"]
        assert res.derivatives["k_minus"] == {}
        # the FRC still rises at the band's upper edge: the value's derivative exists, the frequency's not
        res = frc_peak_sensitivity("bilinear-damping", (0.5, 0.8), ["c_minus"], "x1", "full")
        assert res.at_edge and res.values["x1_peak_omega"] == 0.8
        assert set(res.not_differentiable) == {"x1_peak_omega"} and "edge" in res.not_differentiable["x1_peak_omega"]
        o = orbit_sensitivity("bilinear-damping", 0.8, ["c_minus"], "full")
        assert res.derivatives["c_minus"]["x1_peak"] == pytest.approx(o.derivatives["c_minus"]["x1_max"], rel=1e-12)


def test_peak_at_a_grazing_raises():
    """The clearance with its gap at the linear FRC's peak: the orbit at the peak touches gap+."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        P = frc_peak("clearance", (0.8, 1.2), "x1", "full", values={"gap": 50.0}, n_grid=21)[0]
        for gap in (P, P * (1 - 1e-7)):
            with pytest.raises(NotDifferentiableError, match="graz"):
                frc_peak_sensitivity("clearance", (0.8, 1.2), ["k_c"], "x1", "full", values={"gap": gap}, n_grid=21)


def test_peak_refuses():
    with pytest.raises(ParameterError, match="band"):
        frc_peak_sensitivity("bilinear-damping", (1.5, 0.5), ["c_minus"], "x1", "full")
    with pytest.raises(ParameterError, match="output"):
        frc_peak_sensitivity("bilinear-damping", (0.5, 1.5), ["c_minus"], "nope", "full")
    with pytest.raises(ParameterError, match="quantity"):
        frc_peak_sensitivity("bilinear-damping", (0.5, 1.5), ["c_minus"], "x1", "full", "rms")
    with pytest.raises(ParameterError, match="band's variable"):
        frc_peak_sensitivity("bilinear-damping", (0.5, 1.5), ["omega"], "x1", "full")


def _json(capsys, argv):
    import json

    from pwlreduce.cli import main

    assert main(argv) == 0
    return json.loads(capsys.readouterr().out)


def test_cli_band_and_special(capsys):
    base = ["sensitivity", "bilinear-damping", "--omega", "0.9", "--param", "c_minus", "--variant", "full", "--json"]
    plain = _json(capsys, base)
    got = _json(capsys, [*base, "--band", "0.5:1.5", "--band-output", "x1"])
    # the existing names are unchanged, the band's added
    assert {k: got["values"][k] for k in plain["values"]} == plain["values"]
    assert {k: got["derivatives"]["c_minus"][k] for k in plain["values"]} == plain["derivatives"]["c_minus"]
    assert set(got["values"]) - set(plain["values"]) == {"x1_peak", "x1_peak_omega"}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ref = frc_peak_sensitivity("bilinear-damping", (0.5, 1.5), ["c_minus"], "x1", "full")
    assert got["derivatives"]["c_minus"]["x1_peak_omega"] == ref.derivatives["c_minus"]["x1_peak_omega"]
    # a period doubling inside the band: null derivatives with the reason
    pd = _json(
        capsys,
        ["sensitivity", "bilinear-stiffness", "--omega", "1", "--param", "k_minus", "--variant", "full", "--json",
         "--band", "1.9:2.4", "--band-output", "x1", "--special", "pd:2.1255"],
    )  # fmt: skip
    assert pd["derivatives"]["k_minus"]["x1_peak"] is None and "period doubling" in pd["not_differentiable"]["x1_peak"]
    assert abs(pd["values"]["pd_omega"] - 2.1255) < 1e-3 and pd["derivatives"]["k_minus"]["pd_omega"] > 0
    from pwlreduce.cli import main

    assert main([*base, "--band", "1.5:0.5"]) == 2
    assert "0 < A < B" in capsys.readouterr().err
