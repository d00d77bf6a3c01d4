"""One data convention: to_xarray() with units/long_name, a variant coordinate, stack_frcs, Trajectory.y."""

import warnings

import numpy as np
import pytest

from pwlreduce.engine import simulate
from pwlreduce.errors import ParameterError
from pwlreduce.frc import SweepOptions, read_frc, stack_frcs, sweep, to_dataset, to_xarray, write_frc
from pwlreduce.models import bilinear_stiffness
from pwlreduce.reduction import build_model

xr = pytest.importorskip("xarray")


@pytest.fixture(scope="module")
def sweeps():
    sysm = bilinear_stiffness()
    opts = SweepOptions(periods=3, record=2)
    return {v: sweep(build_model(sysm, v), [1.0, 1.1, 1.2], opts, progress=False) for v in ("full", "max", "min")}


def test_to_xarray_attrs_and_variant(sweeps):
    ds = sweeps["max"].to_xarray()
    assert str(ds["variant"].values) == "max" and ds["variant"].ndim == 0
    assert str(sweeps["full"].to_xarray()["variant"].values) == "full"
    assert ds["omega"].attrs["units"] == "rad/s" and ds["period"].attrs["units"] == "forcing periods"
    for name in list(ds.variables):
        assert ds[name].attrs.get("long_name"), name
    # the old name is an alias
    assert sweeps["max"].to_dataset.__func__ is sweeps["max"].to_xarray.__func__ and to_dataset is to_xarray
    xr.testing.assert_identical(to_xarray(sweeps["max"]), ds)


def test_stack_frcs_without_warnings(sweeps):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ds = stack_frcs({"full": sweeps["full"], "max": sweeps["max"], "min": sweeps["min"]})
    assert list(ds["variant"].values) == ["full", "max", "min"]
    assert ds["maxima"].dims == ("variant", "omega", "output") and ds["maxima"].shape == (3, 3, 4)
    np.testing.assert_array_equal(ds["maxima"].sel(variant="max").values, sweeps["max"].maxima)
    np.testing.assert_array_equal(ds["period"].sel(variant="full").values, sweeps["full"].period)
    assert "z_end" not in ds and "state" not in ds.dims  # a ROM has fewer states
    assert ds["y_end"].dims == ("variant", "omega", "output")  # the lifted end state: the same outputs
    assert ds["omega"].attrs["units"] == "rad/s" and ds["variant"].attrs["long_name"]
    assert "variant" not in ds.attrs and ds.attrs["method"] == "sweep-up"
    # the columns of one variant are the columns of its own dataset
    xr.testing.assert_equal(
        ds["minima"].sel(variant="min", drop=True), sweeps["min"].to_xarray()["minima"].drop_vars("variant")
    )


def test_stack_frcs_rejects_other_grids(sweeps):
    other = sweep(
        build_model(bilinear_stiffness(), "max"), [1.0, 1.1], SweepOptions(periods=2, record=1), progress=False
    )
    with pytest.raises(ParameterError, match="frequency grid of 'full'"):
        stack_frcs({"full": sweeps["full"], "max": other})
    with pytest.raises(ParameterError, match="at least one"):
        stack_frcs({})


def test_netcdf_keeps_the_variant_and_attrs(sweeps, tmp_path):
    back = read_frc(write_frc(sweeps["min"], tmp_path / "m.nc"))
    assert str(back["variant"].values) == "min" and back["omega"].attrs["units"] == "rad/s"
    stacked = stack_frcs({"from-file": back, "min": sweeps["min"]})
    np.testing.assert_array_equal(stacked["maxima"].values[0], stacked["maxima"].values[1])


def test_trajectory_y_is_scipy_shaped_and_attrs():
    tr = simulate(build_model(bilinear_stiffness(), "max"), (0.0, 5.0), None, omega=1.0, n_samples=20)
    assert tr.y.shape == (tr.z.shape[1], tr.t.size) == (2, 20)
    assert np.shares_memory(tr.y, tr.z) and not tr.y.flags.writeable
    np.testing.assert_array_equal(tr.y[1], tr.z[:, 1])
    ds = tr.to_xarray()
    assert ds["t"].attrs["units"] == "s" and all(ds[v].attrs.get("long_name") for v in ds.variables)


def test_error_of_sweeps_is_that_of_their_datasets(sweeps):
    from pwlreduce.files.frc_file import frc_error_table

    direct = frc_error_table(sweeps["full"], sweeps["max"], "x1")  # read from the results, no dataset
    via = frc_error_table(to_xarray(sweeps["full"]), to_xarray(sweeps["max"]), "x1")
    for key in ("omega", "E", "u_ref", "u_other"):
        np.testing.assert_array_equal(direct[key], via[key])
    assert direct["attrs"] == via["attrs"] and np.all(np.isfinite(direct["E"]))


def test_trajectory_to_dataframe_is_the_time_history():
    """issue 25: ``to_xarray().to_dataframe()`` crosses every dimension (no rows without sliding);
    ``Trajectory.to_dataframe()`` is one row per sample."""
    from pwlreduce.engine import simulate
    from pwlreduce.models.paper import bilinear_damping
    from pwlreduce.reduction.build import build_model

    tr = simulate(build_model(bilinear_damping(eps=0.05), "full"), (0.0, 10.0), omega=1.0, n_samples=50)
    df = tr.to_dataframe()
    assert len(df) == 50 and df.index.name == "t"
    assert list(df.columns) == [f"z:{n}" for n in tr.state_names] + list(tr.output_names) + ["region"]
    assert (df["x1"].to_numpy() == tr.y_full[:, 0]).all() and (df.index.to_numpy() == tr.t).all()


# -- issue 25: one convention, output = lifted outputs, state = model states -------------------
def test_sweep_dataset_is_on_output_and_state(sweeps):
    ds = sweeps["min"].to_xarray()
    assert ds["maxima"].dims == ds["minima"].dims == ds["y_end"].dims == ("omega", "output")
    assert list(ds["output"].values) == list(sweeps["min"].output_names) == ["x1", "x2", "y1", "y2"]
    assert "z_end" not in ds and "state" not in ds.dims and "component" not in ds.dims
    assert "variant" not in ds.attrs and str(ds["variant"].values) == "min"
    assert ds["output"].attrs["long_name"] == "output" and ds["y_end"].attrs["long_name"]
    # y_end is the lift of z_end at the window's end (a full model: z_end itself)
    np.testing.assert_array_equal(sweeps["full"].y_end, sweeps["full"].z_end)
    rom = sweeps["min"]
    np.testing.assert_allclose(rom.y_end[:, :2], rom.z_end, rtol=0, atol=1e-12)  # slow states first
    # the model states on request
    full = to_xarray(rom, model_states=True)
    assert full["z_end"].dims == ("omega", "state") and list(full["state"].values) == list(rom.state_names)
    np.testing.assert_array_equal(full["z_end"].values, rom.z_end)
    assert full["state"].attrs["long_name"] == "model state"
    xr.testing.assert_identical(rom.to_xarray(model_states=True), full)


def test_plain_concat_of_full_and_rom_sweeps(sweeps):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ds = xr.concat([sweeps["full"].to_xarray(), sweeps["min"].to_xarray()], dim="variant")
    assert list(ds["variant"].values) == ["full", "min"]
    assert ds["y_end"].dims == ("variant", "omega", "output") and ds["y_end"].shape == (2, 3, 4)
    for name in ds.data_vars:
        assert not np.any(np.isnan(ds[name].values.astype(float))), name
    np.testing.assert_array_equal(ds["y_end"].sel(variant="min").values, sweeps["min"].y_end)
    assert "variant" not in ds.attrs


def test_continuation_dataset_is_on_output_and_state():
    from pwlreduce.branches import continuation

    model = build_model(bilinear_stiffness(), "min")
    res = continuation(model, (1.0, 1.05), progress=False)
    ds = res.to_xarray()
    assert ds["maxima"].dims == ("omega", "output") and ds["z0"].dims == ("omega", "state")
    assert list(ds["output"].values) == ["x1", "x2", "y1", "y2"] and list(ds["state"].values) == list(res.state_names)
    assert "component" not in ds.dims and "variant" not in ds.attrs and str(ds["variant"].values) == "min"


def test_read_frc_renames_a_file_in_the_former_names(sweeps, tmp_path):
    res = sweeps["min"]
    old = xr.Dataset(
        {
            "maxima": (("omega", "state"), res.maxima),
            "minima": (("omega", "state"), res.minima),
            "period": (("omega",), res.period),
            "z_end": (("omega", "component"), res.z_end),
        },
        coords={"omega": res.omega, "state": list(res.output_names), "component": list(res.state_names)},
        attrs={"method": "sweep-up", "variant": "min"},
    ).assign_coords(variant="min")
    old["state"].attrs["long_name"] = "output"
    old["component"].attrs["long_name"] = "model state"
    old.to_netcdf(tmp_path / "old.nc", engine="h5netcdf")
    back = read_frc(tmp_path / "old.nc")
    assert back["maxima"].dims == ("omega", "output") and back["z_end"].dims == ("omega", "state")
    assert list(back["output"].values) == list(res.output_names) and list(back["state"].values) == list(res.state_names)
    assert "component" not in back.dims and "component" not in back.variables
    assert back["state"].attrs["long_name"] == "model state" and back["output"].attrs["long_name"] == "output"
    assert "variant" not in back.attrs and str(back["variant"].values) == "min"
    np.testing.assert_array_equal(back["maxima"].values, res.maxima)
    np.testing.assert_array_equal(back["z_end"].values, res.z_end)
    # and it reads as before in the readers: the error and the stack
    from pwlreduce.files.frc_file import frc_error_table

    np.testing.assert_array_equal(frc_error_table(back, res, "x1")["E"], np.zeros(res.omega.size))
    stacked = stack_frcs({"old": back, "min": res})
    np.testing.assert_array_equal(stacked["maxima"].values[0], stacked["maxima"].values[1])
    # a dataset in the former names, not from a file, is renamed by to_xarray
    assert to_xarray(old)["maxima"].dims == ("omega", "output")
    # and plotted
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from pwlreduce.plot import plot_frc

    ax = plot_frc(tmp_path / "old.nc", "y1")
    np.testing.assert_array_equal(ax.lines[0].get_ydata(), res.maxima[:, 2])
    plt.close(ax.figure)
