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
    assert ds["maxima"].dims == ("variant", "omega", "state") and ds["maxima"].shape == (3, 3, 4)
    np.testing.assert_array_equal(ds["maxima"].sel(variant="max").values, sweeps["max"].maxima)
    np.testing.assert_array_equal(ds["period"].sel(variant="full").values, sweeps["full"].period)
    assert "z_end" not in ds and "component" not in ds.dims  # a ROM has fewer states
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
