"""The full car (issue 13): its critical and discontinuous ROMs, their FRCs against the full
model, a design study over the damper ratios through the library, and the command line."""

import numpy as np
import pytest

from pwlreduce.cli import main
from pwlreduce.errors import ParameterError
from pwlreduce.models import bilinear_damping
from pwlreduce.models.vehicles import full_car, half_car
from pwlreduce.periodic import PeriodMap
from pwlreduce.reduction import build_model, full_model, reduce
from pwlreduce.reduction.checks import field_jumps
from pwlreduce.studies import StudySpec, run_study
from pwlreduce.studies.measures import peak_errors, study_peak_errors


@pytest.fixture(scope="module")
def car():
    return full_car()


@pytest.fixture(scope="module")
def critical(car):
    return reduce(car, "critical")


def test_critical_rom_is_continuous_across_its_surfaces(critical):
    rt = critical.runtime(1.1)
    assert (rt.n_surfaces, rt.n_regions) == (4, 256)
    assert not rt.jumps.any()
    res = field_jumps(rt, n_samples=48, seed=7)
    assert len(res["surfaces"]) == 4
    assert res["max_field_jump"] <= 1e-12
    assert res["max_lift_jump"] <= 1e-12


def test_critical_rom_lifts_onto_the_critical_manifold(car, critical):
    """At random (x, t) the lifted state solves the full car's fast equations at ε = 0, and the
    reduced field is the full car's slow field there (evaluated directly from the elements)."""
    omega = 0.9
    rt = critical.runtime(omega)
    s = car.n_slow
    rng = np.random.default_rng(11)
    K0 = car.K(0.0)
    F0 = car.forcing.matrix(0.0, omega)
    active = set()
    for _ in range(200):
        x = rng.normal(size=s) * 0.05
        t = rng.uniform(0.0, rt.period)
        z = rt.lift(x, t)
        np.testing.assert_allclose(z[:s], x, rtol=0, atol=1e-14)
        field = K0 @ z + F0 @ rt.phi(t)
        pattern = 0
        for j, e in enumerate(car.elements):
            sw = e.normal @ z + e.offset
            field = field + e.gain(0.0)[:, 0] * max(0.0, sw)
            pattern |= int(sw >= 0) << j
        active.add(pattern)
        scale = 1.0 + np.abs(K0 @ z).max()
        np.testing.assert_allclose(field[s:], 0.0, rtol=0, atol=1e-12 * scale)
        np.testing.assert_allclose(rt.rhs(t, x), field[:s], rtol=0, atol=1e-12 * scale)
    assert len(active) >= 12  # the random points visit most of the 16 damper patterns


def test_critical_rom_has_no_forcing_so_its_frc_is_zero(critical):
    """The road moves the wheels by ε r(t): at ε = 0 nothing forces the body, so the critical ROM's
    response from rest is exactly zero (its error is the whole response: bench_fullcar shows it)."""
    for omega in (0.6, 1.0, 1.6):
        rt = critical.runtime(omega)
        assert np.max(np.abs(rt.N)) == 0.0
        assert np.max(np.abs(rt.K)) > 0.1  # the lift carries the road: the wheels follow it
        pr = PeriodMap(rt).run(np.zeros(rt.n_states), 8, record=2)
        s = rt.n_states
        assert np.max(np.abs(pr.maxima[:s])) == 0.0 and np.max(np.abs(pr.minima[:s])) == 0.0  # the body rests
        assert pr.maxima[s] == pytest.approx(0.1, rel=1e-12)  # y1: the tyre deflection follows the road, R


@pytest.mark.parametrize("make", [half_car, bilinear_damping], ids=["half-car", "quarter-car"])
def test_the_other_vehicles_critical_roms_are_unforced_too(make):
    rt = reduce(make(), "critical").runtime(1.0)
    assert np.max(np.abs(rt.N)) == 0.0


def _amplitude(model, omega, periods=50):
    rt = model.runtime(omega)
    pr = PeriodMap(rt).run(np.zeros(rt.n_states), periods, record=4)
    return 0.5 * (pr.maxima - pr.minima)[[0, 2, 4]]  # heave, pitch, roll


@pytest.mark.slow
def test_discontinuous_rom_is_within_a_fraction_of_eps_of_the_full_model():
    """Peak-normalised amplitude errors of heave, pitch and roll at a few frequencies around the
    body resonances below 0.8 ε (bench_fullcar measures 0.35–0.7 ε on the sweep), falling with ε."""
    omegas = (0.6, 0.9, 1.2, 2.0)
    worst = {}
    for eps in (0.05, 0.1):
        car = full_car(eps)
        full, rom = full_model(car), reduce(car, "discontinuous")
        u = np.array([_amplitude(full, w) for w in omegas])
        v = np.array([_amplitude(rom, w) for w in omegas])
        E = np.abs(u - v) / np.max(u, axis=0)
        worst[eps] = float(E.max())
        assert worst[eps] < 0.8 * eps
    assert worst[0.05] < 0.75 * worst[0.1]


def test_peak_errors_mask_and_normalisation():
    u = np.array([1.0, 1.05, 1.1, 4.0, 1.1, 1.05, 1.0, 1.0])
    E, ok = peak_errors(u, [u * 1.1, np.zeros_like(u)], np.ones(8), [np.ones(8), np.r_[np.ones(7), 2]])
    np.testing.assert_allclose(E[0], 0.1 * u / 4.0, rtol=1e-14)
    np.testing.assert_allclose(E[1], u / 4.0, rtol=1e-14)
    # the jumps 1.1 → 4 → 1.1 (> 10 % of the peak) with a neighbour each side; not 1-periodic at the end
    assert ok.tolist() == [True, False, False, False, False, False, True, False]


def test_continuous_lattice_roms_build_with_regions_on_first_entry(car):
    """The order-1 lattice ROMs couple the dampers through the body: each fast variable has up to
    14 distinct pieces, far too many for factor tables; they build with lattice factors, and
    their regions are built as trajectories enter them (tests/test_keyed_regions.py)."""
    for variant in ("far-field", "min", "max"):
        rt = build_model(car, variant).runtime(1.0)
        assert rt.selector.keyed and rt.n_surfaces > 62 and rt.continuous


@pytest.mark.slow
def test_design_study_over_damper_ratios_runs_through_the_library():
    spec = StudySpec(
        grid=("zeta_f_plus/zeta_f_minus=2,4", "zeta_r_plus/zeta_r_minus=3"),
        omega=(0.4, 0.45, 0.5),
        variants=("critical", "discontinuous"),
        model="full-car",
        sweep={"periods": 40, "record": 4},
    )
    ds = run_study(spec, None, workers=1, progress=False)
    assert list(ds["status"].values.ravel()) == ["ok", "ok"]
    assert np.all(ds["time_rom"].values > 0) and np.all(ds["time_full"].values > 0)
    # the front rebound damping reaches the model: the responses differ between the two points
    assert abs(float(ds["u_full"].values[0, 0, 0] - ds["u_full"].values[1, 0, 0])) > 1e-5
    errs = study_peak_errors(ds)
    assert errs["n_used"].tolist() == [[3], [3]]
    np.testing.assert_allclose(errs["critical"], 1.0, atol=1e-12)  # no response at all
    # on the maximum of x1 (its mean offset included): 0.04 and 0.065 here, below ε = 0.1
    assert np.all(errs["discontinuous"] < 0.1)
    assert errs["discontinuous"][1, 0] > errs["discontinuous"][0, 0]  # grows with the asymmetry


def _cli(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_cli_frc_of_the_continuous_rom(capsys, tmp_path):
    out = tmp_path / "f.csv"
    code, text, err = _cli(capsys, "frc", "full-car", "--variant", "max", "--omega", "0.9:1.0:0.1", "--out", out)
    assert code == 0, err
    lines = out.read_text().splitlines()
    assert lines[0].startswith("omega,period,x1_max") and len(lines) == 3
    x1_max = [float(line.split(",")[2]) for line in lines[1:]]
    assert all(0.01 < v < 0.05 for v in x1_max)  # the body heaves by a few cm under the 0.1 road


@pytest.mark.slow
def test_cli_frc_and_study_of_the_full_car(capsys, tmp_path):
    out = tmp_path / "f.csv"
    code, text, _ = _cli(capsys, "frc", "full-car", "--variant", "critical", "--omega", "0.8:1.0:0.2", "--out", out)
    assert code == 0 and out.exists()
    lines = out.read_text().splitlines()
    assert lines[0].startswith("omega,period,x1_max") and len(lines) == 3
    nc = tmp_path / "s.nc"
    code, text, _ = _cli(
        capsys, "study", "full-car", "--grid", "zeta_f_plus/zeta_f_minus=2,3", "--omega", "0.5:0.6:0.1",
        "--variant", "discontinuous", "--workers", "1", "--periods", "20", "--out", nc, "--no-progress",
    )  # fmt: skip
    assert code == 0, text
    assert "2 of 2 grid points ok" in text and nc.exists()


def test_cli_frc_sliding_on_two_dampers_at_once_is_a_one_line_error(capsys, tmp_path):
    """Strongly asymmetric dampers (ζ⁺ = 0.01, ζ⁻ = 0.6, as in Fig. 2): the discontinuous ROM slides
    on one damper's surface into another's; that is refused, on one line, naming both surfaces."""
    code, _, err = _cli(
        capsys, "frc", "full-car", "--variant", "discontinuous", "--omega", "0.3:0.6:0.3", "--out", tmp_path / "f.csv",
        "--set", "zeta_f_plus=0.01,zeta_f_minus=0.6,zeta_r_plus=0.01,zeta_r_minus=0.6",
    )  # fmt: skip
    assert code == 2 and err.count("\n") == 1
    assert err.startswith("pwlreduce: error: ") and "sliding on the intersection of two jump surfaces" in err
    assert err.count(" - h_c_y") == 2  # the two surfaces, each a difference of critical pieces


@pytest.mark.parametrize("make", [full_car, half_car], ids=["full-car", "half-car"])
def test_equal_damping_ratios_are_refused_naming_both_parameters(make):
    with pytest.raises(ParameterError, match="'zeta_f_plus' and 'zeta_f_minus' .* are equal .*linear") as info:
        make(zeta_f_plus=0.1)
    assert "ratio zeta_f_plus/zeta_f_minus ≠ 1" in str(info.value)
