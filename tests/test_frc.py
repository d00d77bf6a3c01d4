"""Brute-force FRC sweeps, the error metric of Eq. (60), datasets, files and the command line."""

import numpy as np
import pytest
import xarray as xr
from systems import quarter_car_blocks

from pwlreduce import ParameterError
from pwlreduce.cli import main
from pwlreduce.frc import (
    ScipySweep,
    SweepOptions,
    detect_period,
    frc_error,
    parse_grid,
    read_frc,
    sweep,
    write_error,
    write_frc,
)
from pwlreduce.models import bilinear_damping, bilinear_stiffness
from pwlreduce.reduction import build_model

VARIANTS = ["full", "critical", "discontinuous", "min", "max"]


# -- grid ---------------------------------------------------------------------------------------
def test_grid_includes_stop_when_on_the_grid():
    g = parse_grid("0.4:2.6:0.01")
    assert g.size == 221 and g[0] == 0.4 and g[-1] == 2.6
    assert g[3] == 0.43  # no 0.43000000000000005 in the files
    assert parse_grid("1:2:0.3").tolist() == [1.0, 1.3, 1.6, 1.9]
    assert parse_grid("1:1:0.1").tolist() == [1.0]
    for bad in ("1:2", "a:2:0.1", "2:1:0.1", "1:2:0", "0:1:0.1", "1:2:-0.1"):
        with pytest.raises(ParameterError):
            parse_grid(bad)


# -- sweeps against an independent scipy sweep -------------------------------------------------
@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.parametrize("factory,omegas", [(bilinear_damping, [0.8, 1.0]), (bilinear_stiffness, [1.0, 2.3])])
def test_sweep_matches_scipy_sweep(factory, omegas, variant):
    """Same procedure (carried state, phase restarting at 0, extrema refined on the dense output)."""
    model = build_model(factory(), variant)
    if factory is bilinear_stiffness and variant == "full":
        omegas = omegas[:1]  # the stiff full model is slow in scipy: one frequency
    opt = SweepOptions(periods=8, record=2)
    z0 = np.full(model.n_states, 0.3)  # (the critical damping ROM is unforced: start off rest)
    a = sweep(model, omegas, opt, z0=z0, progress=False)
    b = sweep(model, omegas, opt, z0=z0, method=ScipySweep(rtol=1e-10, atol=1e-12), progress=False)
    assert a.output_names == b.output_names == tuple(model.output_names)
    np.testing.assert_allclose(a.maxima, b.maxima, rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(a.minima, b.minima, rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(a.z_end, b.z_end, rtol=1e-7, atol=1e-9)


def test_sweep_of_a_linear_model_is_its_frequency_response():
    """|H(iΩ)|: ẍ + c ẋ + x = cos Ωt written as a slow–fast system with identical regions."""
    # x1 = x, x2 = ẋ (slow); one fast filter state ε ẏ = x1 - y (does not act back)
    c = 0.3
    A = np.array([[0.0, 1.0], [-1.0, -c]])
    B = np.zeros((2, 1))
    C = np.array([[1.0, 0.0]])
    D = np.array([[-1.0]])
    from pwlreduce import CPWLSystem, Forcing

    f = Forcing.from_terms(3, {("cos", 1): [0.0, 1.0, 0.0]})
    sysm = CPWLSystem.from_blocks(A, B, C, D, [0.0, 0.0, 1.0], 0.01, f)
    om = np.array([0.5, 0.9, 1.0, 1.3])
    res = sweep(build_model(sysm, "full"), om, SweepOptions(periods=300, record=2), progress=False)
    H = 1.0 / np.abs(1 - om**2 + 1j * c * om)
    np.testing.assert_allclose(res.maxima[:, 0], H, rtol=1e-9)
    np.testing.assert_allclose(res.minima[:, 0], -H, rtol=1e-9)
    np.testing.assert_allclose(res.maxima[:, 1], om * H, rtol=1e-9)
    assert np.all(res.period == 1)


def test_sweep_up_and_down_agree_for_a_convergent_system():
    # bilinear damping is convergent (Sect. 4.2): one steady state, whatever the history
    model = build_model(quarter_car_blocks(eps=0.1), "full")
    om = parse_grid("0.8:1.2:0.1")
    up = sweep(model, om, SweepOptions(periods=150), progress=False)
    down = sweep(model, om, SweepOptions(periods=150, direction="down"), progress=False)
    assert up.omega.tolist() == om.tolist() and down.omega.tolist() == om[::-1].tolist()
    np.testing.assert_allclose(up.maxima, down.maxima[::-1], rtol=1e-9)
    assert np.all(up.period == 1)


def test_figure_11_features_of_the_sweep_up():
    """Fig. 11 (bilinear stiffness, ε = 0.01, Eq. 59): main, superharmonic and subharmonic resonance.

    The main resonance lies at the bilinear natural frequency 2ω₊ω₋/(ω₊ + ω₋) = 2√2/(1 + √2) = 1.172
    of the slow oscillator (ω± = √k±); the 2:1 superharmonic at half of it, the period-2 subharmonic
    near twice it.  Windows of ±0.06 around these closed-form values (and the paper's 2.31, 2.11)
    allow for damping and the O(ε) fast dynamics; a wrong model or a broken sweep misses them.
    """
    model = build_model(bilinear_stiffness(), "max")  # the ROM: same features, fast to sweep
    om = parse_grid("0.4:2.6:0.01")
    res = sweep(model, om, progress=False)
    u = res.column("x1_max")
    wb = 2 * np.sqrt(2) / (1 + np.sqrt(2))
    main = om[np.argmax(np.where(om < 1.6, u, 0))]
    assert abs(main - wb) < 0.06
    sup = om[(om > 0.45) & (om < 0.75)][np.argmax(u[(om > 0.45) & (om < 0.75)])]
    assert abs(sup - wb / 2) < 0.06 and u[om == sup] > 1.2 * u[np.isclose(om, 0.7)]
    p2 = om[res.period == 2]
    assert p2.size > 20 and abs(p2.min() - 2.11) < 0.06  # onset of the period-2 branch
    sub = om[(om > 2.0)][np.argmax(u[om > 2.0])]
    assert abs(sub - 2.31) < 0.06 and res.period[om == sub] == 2
    assert u[om == sub] > 3 * u[np.isclose(om, 2.0)]


# -- period detection --------------------------------------------------------------------------
def test_detect_period_on_constructed_sequences():
    a, b, c = np.array([1.0, 0.0]), np.array([0.0, 1.0]), np.array([0.5, 0.5])
    assert detect_period(np.array([a, a, a, a, a]), 1.0, 1e-6) == 1
    assert detect_period(np.array([a, b, a, b, a]), 1.0, 1e-6) == 2
    assert detect_period(np.array([a, b, c, a, b]), 1.0, 1e-6) == 3
    rng = np.random.default_rng(0)
    assert detect_period(rng.normal(size=(5, 2)), 1.0, 1e-6) == 0
    # a decaying transient with a negative multiplier is not a period-2 response
    mu = -0.9
    z = np.array([a + 1e-4 * mu**j * b for j in range(5)])
    assert detect_period(z, 1.0, 1e-6) == 0
    assert detect_period(z, 1.0, 1e-3) == 1


# -- error metric (Eq. 60) ---------------------------------------------------------------------
def _fake_sweep(omega, u, name="x1"):
    return xr.Dataset(
        {
            "maxima": (("omega", "output"), np.asarray(u, float)[:, None]),
            "minima": (("omega", "output"), -np.asarray(u, float)[:, None]),
            "period": (("omega",), np.ones(len(omega), int)),
        },
        coords={"omega": np.asarray(omega, float), "output": [name]},
    )


def test_error_metric_on_constructed_data(tmp_path):
    om = [0.5, 1.0, 1.5]
    ref, rom = _fake_sweep(om, [2.0, 4.0, 1.0]), _fake_sweep(om, [1.9, 4.4, 1.0])
    err = frc_error(ref, rom, "x1")
    np.testing.assert_allclose(err["E"].values, [0.05, -0.1, 0.0], atol=1e-15)
    path = write_error(err, tmp_path / "E.csv")
    lines = path.read_text().splitlines()
    assert lines[0] == "omega,E" and len(lines) == 4 and lines[1].startswith("0.5,")
    with pytest.raises(ParameterError, match="same frequency grid"):
        frc_error(ref, _fake_sweep([0.5, 1.0, 1.6], [1, 1, 1]))
    with pytest.raises(ParameterError, match="state"):
        frc_error(ref, rom, "x9")


def test_error_metric_with_a_continuation_uses_stable_grid_points():
    om = [1.0, 1.0, 1.05, 1.1]
    cont = _fake_sweep(om, [3.0, 5.0, 9.0, 2.0])
    cont["branch"] = (("omega",), np.array([0, 1, 0, 0]))
    cont["stable"] = (("omega",), np.array([True, True, True, False]))
    cont["on_grid"] = (("omega",), np.array([True, True, False, True]))
    ref = _fake_sweep([1.0, 1.1], [4.0, 2.0])
    with pytest.warns(UserWarning, match=r"1 of the 2 frequencies of REF.*no stable point"):
        err = frc_error(ref, cont)
    # at 1.0 the largest stable maximum (5); 1.05 is off the grid; at 1.1 nothing is stable
    assert err["omega"].values.tolist() == [1.0]
    np.testing.assert_allclose(err["E"].values, [(4.0 - 5.0) / 4.0])


# -- datasets and files ------------------------------------------------------------------------
def test_csv_header_and_round_trip(tmp_path):
    model = build_model(bilinear_damping(), "min")
    res = sweep(model, [0.9, 1.0], SweepOptions(periods=5, record=2), progress=False)
    path = write_frc(res, tmp_path / "rom.csv")
    header = path.read_text().splitlines()[0]
    # a ROM lists its slow states and its lifted fast states, under the full model's names
    assert header == "omega,period,x1_max,x1_min,x2_max,x2_min,y1_max,y1_min,y2_max,y2_min"
    ds = read_frc(path)
    assert set(ds.dims) == {"omega", "output"}
    np.testing.assert_array_equal(ds["maxima"].values, res.maxima)
    np.testing.assert_array_equal(ds["period"].values, res.period)
    nc = write_frc(res, tmp_path / "rom.nc")
    back = read_frc(nc)
    np.testing.assert_array_equal(back["minima"].values, res.minima)
    assert back.attrs["method"] == "sweep-up"
    with pytest.raises(ParameterError, match=r"\.csv or \.nc"):
        write_frc(res, tmp_path / "rom.txt")


def test_dataset_of_a_sweep():
    res = sweep(build_model(bilinear_stiffness(), "min"), [1.0], SweepOptions(periods=3, record=1), progress=False)
    ds = res.to_dataset()
    assert ds["maxima"].dims == ("omega", "output") and list(ds["output"].values) == ["x1", "x2", "y1", "y2"]
    assert str(ds["variant"].values) == "min" and "variant" not in ds.attrs and ds.attrs["eps"] == 0.01
    assert res.attrs["variant"] == "min"  # the result's own metadata keeps it


def test_options_are_validated():
    for kw in (dict(periods=-1), dict(record=0), dict(direction="sideways"), dict(period_rtol=2.0)):
        with pytest.raises(ParameterError):
            SweepOptions(**kw)
    with pytest.raises(ParameterError):
        ScipySweep(method="Euler")


# -- command line ------------------------------------------------------------------------------
def test_cli_frc_sweep_and_error(tmp_path, capsys):
    full, rom, E = tmp_path / "full.csv", tmp_path / "max.nc", tmp_path / "E.csv"
    args = ["bilinear-stiffness", "--omega", "0.9:1.1:0.1", "--periods", "6", "--record", "2"]
    assert main(["frc", *args, "--variant", "full", "--out", str(full)]) == 0
    assert main(["frc", *args, "--variant", "max", "--out", str(rom), "--plot", str(tmp_path / "max.png")]) == 0
    text = full.read_text().splitlines()
    assert text[0] == "omega,period,x1_max,x1_min,x2_max,x2_min,y1_max,y1_min,y2_max,y2_min"
    assert [line.split(",")[0] for line in text[1:]] == ["0.9", "1.0", "1.1"]
    assert (tmp_path / "max.png").stat().st_size > 1000
    assert main(["error", str(full), str(rom), "--state", "x1", "--out", str(E)]) == 0
    lines = E.read_text().splitlines()
    assert lines[0] == "omega,E" and len(lines) == 4
    values = np.array([float(v.split(",")[1]) for v in lines[1:]])
    assert np.all(np.abs(values) < 0.1)  # a ROM at ε = 0.01 off the bifurcations: small errors
    out = capsys.readouterr().out
    assert "max |E|" in out and "sweep-up" in out


def test_cli_frc_continuation(tmp_path, capsys):
    out = tmp_path / "cont.csv"
    assert (
        main(
            [
                "frc",
                "bilinear-damping",
                "--variant",
                "min",
                "--omega",
                "0.8:1.2:0.1",
                "--method",
                "continuation",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    lines = out.read_text().splitlines()
    assert lines[0] == "omega,period,x1_max,x1_min,x2_max,x2_min,y1_max,y1_min,y2_max,y2_min,branch,stable"
    rows = [line.split(",") for line in lines[1:]]
    assert {r[-1] for r in rows} == {"True"} and {r[-2] for r in rows} == {"0"}
    grid = {float(r[0]) for r in rows} & {0.8, 0.9, 1.0, 1.1, 1.2}
    assert grid == {0.8, 0.9, 1.0, 1.1, 1.2}


def test_cli_frc_errors(tmp_path, capsys):
    assert main(["frc", "bilinear-damping", "--omega", "1:0.5:0.1", "--out", str(tmp_path / "a.csv")]) == 2
    assert "STOP" in capsys.readouterr().err
    assert main(["frc", "bilinear-damping", "--omega", "0.5:1:0.1", "--out", str(tmp_path / "a.txt")]) == 2
    assert main(["frc", "bilinear-damping", "--omega", "0.5:1:0.1", "--variant", "nope", "--out", "a.csv"]) == 2


def test_sweep_of_a_sliding_filippov_model():
    """Fig. 2 parameters: the discontinuous ROM slides; those frequencies go through the Filippov simulator."""
    pytest.importorskip("pwlreduce.engine")
    system = bilinear_damping(eps=0.01, c_plus=0.01, c_minus=1.8)
    opt = SweepOptions(periods=15, record=2)
    disc = sweep(build_model(system, "discontinuous"), [0.9, 0.94], opt, progress=True)
    assert disc.attrs.get("n_sliding_frequencies", 0) >= 1
    assert np.all(np.isfinite(disc.maxima)) and np.all(disc.period == 1)
    full = sweep(build_model(system, "full"), [0.9, 0.94], opt, progress=False)
    # the Filippov ROM is a poor but sane approximation (Fig. 2): same order of magnitude
    ratio = disc.column("x1_max") / full.column("x1_max")
    assert np.all((ratio > 0.5) & (ratio < 2.0))
