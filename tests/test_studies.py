"""Tests of pwlreduce.studies: grids, the dataset, process pool and Dask runs, resume, failures, CLI."""

import numpy as np
import pytest

try:  # the studies run FRC sweeps: fail clearly if frc.py is missing
    from pwlreduce import frc  # noqa: F401
except ImportError as exc:  # pragma: no cover
    pytest.fail(f"pwlreduce.frc (the FRC sweep the studies call) cannot be imported: {exc}", pytrace=False)

from pwlreduce.errors import ParameterError
from pwlreduce.studies import (
    GridAxis,
    StudySpec,
    evaluate_point,
    open_study,
    parse_grid,
    parse_range,
    plot_error_map,
    run_study,
)

#: few frequencies, few periods: every point costs a few hundredths of a second
SWEEP = {"periods": 6, "record": 1}
OMEGA = (0.7, 1.0, 1.3)
DATA = ("u_full", "u_rom", "E", "max_abs_E", "period_full", "period_rom")


def small_spec(**kw):
    d = dict(
        grid=(parse_grid("eps=0.02:0.08:2"), parse_grid("c_minus/c_plus=2:6:2")),
        omega=OMEGA,
        variants=("min", "max"),
        model="bilinear-damping",
        sweep=SWEEP,
    )
    d.update(kw)
    return StudySpec(**d)


def assert_same_results(a, b):
    for name in DATA:
        np.testing.assert_array_equal(a[name].values, b[name].values, err_msg=name)
    np.testing.assert_array_equal(a["status"].values, b["status"].values)
    np.testing.assert_array_equal(a["error"].values, b["error"].values)
    for dim in a["u_rom"].dims:
        np.testing.assert_array_equal(a[dim].values, b[dim].values)


@pytest.fixture(scope="module")
def serial(tmp_path_factory):
    path = tmp_path_factory.mktemp("serial") / "study.nc"
    return run_study(small_spec(), path, workers=1, progress=False), path


# -- grids -------------------------------------------------------------------------------------------------
def test_parse_grid_and_range():
    a = parse_grid("eps=0.01:0.1:4")
    assert a.name == "eps" and a.values == pytest.approx((0.01, 0.04, 0.07, 0.1))
    r = parse_grid("c_minus/c_plus=1:10:10")
    assert r.is_ratio and r.dim == "c_minus_over_c_plus" and r.target == "c_minus" and len(r.values) == 10
    assert parse_grid("m=1,2,3").values == (1.0, 2.0, 3.0)
    assert parse_grid("epsilon=0.1").name == "eps"
    np.testing.assert_allclose(parse_range("0.5:1.5:0.25"), [0.5, 0.75, 1.0, 1.25, 1.5])
    np.testing.assert_allclose(parse_range("0.1:0.3:0.1"), [0.1, 0.2, 0.3])
    for bad in ("eps", "eps=1:2", "eps=1:2:0", "eps=1:2:1.5", "1x=1:2:3", "a/b/c=1:2:2", "eps/k=1:2:2"):
        with pytest.raises(ParameterError):
            parse_grid(bad)
    for bad in ("1:0.5:0.1", "0:1:0.5", "1:2", "0.5:1:-0.1"):
        with pytest.raises(ParameterError):
            parse_range(bad)
    with pytest.raises(ParameterError, match="repeated"):
        GridAxis("m", (1.0, 1.0))


def test_spec_validation():
    with pytest.raises(ParameterError, match="model name or a system file"):
        small_spec(model=None)
    with pytest.raises(ParameterError, match="always computed"):
        small_spec(variants=("full",))
    with pytest.raises(ParameterError, match="one grid axis"):
        small_spec(grid=(parse_grid("c_minus=1:2:2"), parse_grid("c_minus/c_plus=1:2:2")))
    with pytest.raises(ParameterError, match="unknown sweep option"):
        small_spec(sweep={"periodz": 3})
    with pytest.raises(ParameterError, match="unknown model"):
        small_spec(model="quarter-car")
    # names are checked before any point runs
    with pytest.raises(ParameterError, match="'mass' is not a parameter"):
        run_study(small_spec(grid=(parse_grid("mass=1:2:2"),)), None, workers=1, progress=False)
    with pytest.raises(ParameterError, match="unknown parameter"):
        run_study(small_spec(fixed={"mass": 2.0}), None, workers=1, progress=False)
    with pytest.raises(ParameterError, match="output 'z9'"):
        run_study(small_spec(output="z9"), None, workers=1, progress=False)
    spec = small_spec()
    assert StudySpec.from_json(spec.to_json()).to_dict() == spec.to_dict()


# -- one point and the dataset -----------------------------------------------------------------------------
def test_point_matches_direct_sweeps_and_eq60():
    from pwlreduce.frc import SweepOptions, sweep
    from pwlreduce.models import bilinear_damping
    from pwlreduce.reduction import build_model

    spec = small_spec()
    r = evaluate_point(spec, (1, 0))  # eps = 0.08, c_minus = 2 c_plus
    assert r.status == "ok" and r.error == ""
    system = bilinear_damping(0.08, c_minus=0.2)
    opts = SweepOptions(periods=6, record=1)
    full = sweep(build_model(system, "full"), OMEGA, opts, progress=False)
    rom = sweep(build_model(system, "max"), OMEGA, opts, progress=False)
    np.testing.assert_array_equal(r.u_full, full.maxima[:, 0])
    np.testing.assert_array_equal(r.u_rom[1], rom.maxima[:, 0])
    E = frc.frc_error(full, rom, "x1")["E"].values
    np.testing.assert_allclose((r.u_full - r.u_rom[1]) / r.u_full, E, rtol=1e-15)


def test_dataset_layout(serial):
    ds, path = serial
    assert ds["u_rom"].dims == ("eps", "c_minus_over_c_plus", "variant", "omega")
    assert ds["u_full"].dims == ("eps", "c_minus_over_c_plus", "omega")
    assert ds["max_abs_E"].dims == ("eps", "c_minus_over_c_plus", "variant")
    assert list(ds["variant"].values) == ["min", "max"]
    assert (ds["status"] == "ok").all() and (ds["error"] == "").all()
    E = (ds["u_full"] - ds["u_rom"]) / ds["u_full"]
    np.testing.assert_allclose(ds["E"], E.transpose(*ds["E"].dims))
    np.testing.assert_allclose(ds["max_abs_E"], abs(ds["E"]).max("omega"))
    assert np.all(ds["max_abs_E"] < 0.2) and np.all(np.isfinite(ds["time_rom"]))
    assert ds.attrs["n_ok"] == 4 and ds.attrs["n_failed"] == 0
    assert StudySpec.from_json(ds.attrs["study"]).to_dict() == small_spec().to_dict()
    assert_same_results(open_study(path), ds)  # the file holds the same


# -- executors -------------------------------------------------------------------------------------------------
def test_local_cluster_equals_local_result(serial, tmp_path):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=False, protocol="tcp", dashboard_address=None
    ) as cluster:
        assert cluster.scheduler_address.startswith("tcp://")
        ds = run_study(small_spec(), tmp_path / "dask.nc", dask=cluster.scheduler_address, progress=False)
    assert ds.attrs["executor"].startswith("dask tcp://")
    assert_same_results(ds, serial[0])
    assert_same_results(open_study(tmp_path / "dask.nc"), serial[0])


def test_process_pool_equals_local_result(serial, tmp_path):
    ds = run_study(small_spec(), tmp_path / "pool.nc", workers=2, progress=False)
    assert ds.attrs["executor"] == "process pool (2 workers)"
    assert_same_results(ds, serial[0])


# -- resume and failures -------------------------------------------------------------------------------------------
def test_resume_after_an_interruption(serial, tmp_path):
    path = tmp_path / "study.nc"
    seen = []

    def interrupt_after_two(result):
        seen.append(result.index)
        if len(seen) == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_study(small_spec(), path, workers=1, progress=False, checkpoint=1e9, on_point=interrupt_after_two)
    partial = open_study(path)  # written on the way out, not only at checkpoints
    assert sorted(map(tuple, np.argwhere(partial["status"].values == "ok"))) == sorted(seen)
    assert int(np.sum(partial["status"].values == "")) == 2 and partial.attrs["n_ok"] == 2

    resumed = []
    ds = run_study(small_spec(), path, workers=1, progress=False, on_point=lambda r: resumed.append(r.index))
    assert len(resumed) == 2 and not set(resumed) & set(seen)  # only the missing points ran
    assert_same_results(ds, serial[0])
    assert_same_results(open_study(path), serial[0])
    again = []
    run_study(small_spec(), path, workers=1, progress=False, on_point=lambda r: again.append(r))
    assert again == []  # nothing left to do


def test_resume_refuses_a_different_study(serial, tmp_path):
    _, path = serial
    with pytest.raises(ParameterError, match="different study.*omega"):
        run_study(small_spec(omega=(0.7, 1.0)), path, workers=1, progress=False)
    copy = tmp_path / "copy.nc"
    copy.write_bytes(path.read_bytes())
    ds = run_study(small_spec(omega=(0.7, 1.0)), copy, workers=1, progress=False, resume=False)
    assert ds.sizes["omega"] == 2 and open_study(copy).sizes["omega"] == 2


def test_a_failing_grid_point_is_recorded_not_fatal(tmp_path):
    spec = StudySpec(
        grid=(parse_grid("m=0,1"), parse_grid("c_minus=0.3,0.6")),
        omega=(0.8, 1.2),
        variants=("min",),
        model="chain",
        fixed={"n_slow": 2, "n_fast": 1},
        eps=0.05,
        sweep=SWEEP,
    )
    path = tmp_path / "fail.nc"
    ds = run_study(spec, path, workers=2, progress=False)
    status, error = ds["status"].values, ds["error"].values
    assert list(status[0]) == ["failed", "failed"] and list(status[1]) == ["ok", "ok"]
    assert all("ParameterError" in e and "'m' must be > 0" in e for e in error[0])
    assert np.all(np.isnan(ds["u_full"].values[0])) and np.all(np.isfinite(ds["u_full"].values[1]))
    assert ds.attrs["n_failed"] == 2
    on_disk = open_study(path)
    assert list(on_disk["status"].values[0]) == ["failed", "failed"] and on_disk["error"].values[0, 1] == error[0, 1]
    retried = []
    run_study(spec, path, workers=1, progress=False, on_point=lambda r: retried.append(r.index))
    assert sorted(retried) == [(0, 0), (0, 1)]  # failed points are retried on resume


def test_a_failing_variant_keeps_the_rest_of_the_point():
    spec = small_spec(variants=("min", "min/max/plus"))  # 3 rules for 2 fast states: invalid
    r = evaluate_point(spec, (0, 0))
    assert r.status == "failed" and r.error.startswith("min/max/plus: ParameterError")
    assert np.all(np.isfinite(r.u_full)) and np.all(np.isfinite(r.u_rom[0])) and np.all(np.isnan(r.u_rom[1]))


# -- command line and plot ----------------------------------------------------------------------------------------
def test_cli_study_summary_gives_the_peak_normalised_error(tmp_path, capsys):
    """The closing summary: Eq. (60)'s max |E| and the peak-normalised error away from
    bifurcations, the latter equal to study_peak_errors of the dataset written."""
    from pwlreduce.cli import main
    from pwlreduce.studies.measures import study_peak_errors

    out = tmp_path / "s.nc"
    argv = [
        "study", "bilinear-damping", "--grid", "c_minus=0.3:0.5:2", "--omega", "0.5:1.5:0.02", "--variant", "min",
        "--out", str(out), "--workers", "1", "--no-progress",
    ]  # fmt: skip
    assert main(argv) == 0
    text = capsys.readouterr().out
    ds = open_study(out)
    worst = float(np.nanmax(study_peak_errors(ds)["min"]))
    assert np.isfinite(worst) and worst > 0
    eq60 = float(np.nanmax(ds["max_abs_E"].sel(variant="min").values))
    assert (
        f"  min: max |E(Ω)| over the grid = {eq60:.3g}; peak-normalised max |ũ − u| / max u "
        f"(away from bifurcations) = {worst:.3g}"
    ) in text


def test_cli_study_with_the_chain(tmp_path, capsys):
    from pwlreduce.cli import main

    out, png = tmp_path / "chain.nc", tmp_path / "map.png"
    argv = [
        "study", "chain", "--set", "n_slow=2,n_fast=1", "--grid", "c_minus=0.3:0.6:2", "--grid", "eps=0.02:0.05:2",
        "--omega", "0.8:1.2:0.4", "--variant", "min", "--out", str(out), "--periods", "6", "--record", "1",
        "--workers", "1", "--no-progress", "--plot", str(png),
    ]  # fmt: skip
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert "4 of 4 grid points ok" in text and "min: max |E(Ω)|" in text
    ds = open_study(out)
    assert ds["u_rom"].dims == ("c_minus", "eps", "variant", "omega")
    assert png.stat().st_size > 1000
    assert main(argv) == 0  # resumes: nothing left to do
    assert main(["study", "chain", "--set", "n_slow=1,n_fast=2", "--grid", "m=1:2:2", "--omega", "1", "--variant", "min",
                 "--out", str(tmp_path / "x.nc")]) == 2  # fmt: skip
    assert "'n_fast' must be ≤ n_slow" in capsys.readouterr().err


def test_plot_error_map(serial):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots()
    mesh = plot_error_map(serial[0], "max", ax=ax)
    assert mesh.get_array().shape == (2, 2) and ax.get_xlabel() == "eps"
    plt.close(fig)
    with pytest.raises(ParameterError, match="not a grid dimension"):
        plot_error_map(serial[0], "min", x="omega")


def test_system_file_study_and_recorded_warnings(tmp_path):
    from pathlib import Path

    toml = Path(__file__).resolve().parents[1] / "examples" / "quarter_car.toml"
    spec = StudySpec(grid=(parse_grid("c_minus=0.5,1.0"),), omega=(0.9, 1.1), variants=("min",), system_file=str(toml),
                     eps=0.25, sweep=SWEEP)  # fmt: skip
    from pwlreduce.errors import LargeEpsilonWarning

    with pytest.warns(LargeEpsilonWarning):  # once, from the up-front check in this process
        ds = run_study(spec, tmp_path / "file.nc", workers=1, progress=False)
    assert (ds["status"] == "ok").all()
    assert all("LargeEpsilonWarning" in w for w in ds["warning"].values)  # collected, not printed by workers
    from pwlreduce.models import bilinear_damping

    direct = evaluate_point(
        small_spec(grid=(parse_grid("c_minus=1.0"),), omega=(0.9, 1.1), variants=("min",), eps=0.25), (0,)
    )
    np.testing.assert_allclose(ds["u_full"].values[1], direct.u_full, rtol=1e-12)
    assert bilinear_damping().params["c_minus"] == 0.5


def test_heat_map_names_the_model_the_band_and_its_ticks(serial):
    """issue 25: ticks at the grid values, the model, the variant and the Ω range in the title."""
    import matplotlib.pyplot as plt

    from pwlreduce.studies import plot_error_map

    ds = serial[0]
    fig, ax = plt.subplots()
    try:
        plot_error_map(ds, "max", ax=ax)
        title = ax.get_title()
        assert title.startswith("bilinear-damping: max |E(Ω)| of max, Ω = ") and "max over" not in title
        assert list(ax.get_xticks()) == pytest.approx(list(ds[ds["max_abs_E"].dims[0]].values))
    finally:
        plt.close(fig)
