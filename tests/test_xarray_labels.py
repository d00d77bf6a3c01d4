"""Issue 25, new-user item 6: the axis labels xarray builds from ``long_name`` are short; the
details are in each variable's ``description``."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

#: the longest long_name (an axis label is "long_name [units]")
MAX_LONG_NAME = 30


def _datasets():
    from pwlreduce.engine import simulate
    from pwlreduce.frc import SweepOptions, sweep
    from pwlreduce.models import bilinear_damping
    from pwlreduce.reduction.build import build_model

    model = build_model(bilinear_damping(), "full")
    frc = sweep(model, [0.8, 1.0], SweepOptions(periods=3, record=1), progress=False).to_xarray()
    traj = simulate(model, (0.0, 20.0), omega=1.0, n_samples=50).to_xarray()
    return frc, traj


def test_long_names_are_short_and_details_kept():
    from pwlreduce.engine.result import _TRAJECTORY_ATTRS
    from pwlreduce.files.frc_file import VARIABLE_ATTRS

    for table in (VARIABLE_ATTRS, _TRAJECTORY_ATTRS):
        for name, attrs in table.items():
            assert len(attrs["long_name"]) <= MAX_LONG_NAME, (name, attrs["long_name"])
    assert "user's coordinates" in VARIABLE_ATTRS["output"]["description"]
    assert VARIABLE_ATTRS["state"] == _TRAJECTORY_ATTRS["state"]  # one convention
    assert VARIABLE_ATTRS["output"] == _TRAJECTORY_ATTRS["output"]
    assert "slow states" in _TRAJECTORY_ATTRS["state"]["description"]
    frc, traj = _datasets()
    for ds in (frc, traj):
        for name in ds.variables:
            assert len(ds[name].attrs["long_name"]) <= MAX_LONG_NAME, name


def test_plot_labels_are_readable():
    import matplotlib.pyplot as plt

    frc, traj = _datasets()
    fig, ax = plt.subplots()
    frc["maxima"].sel(output="x1").plot(ax=ax)
    assert ax.get_ylabel() == "maximum" and ax.get_xlabel() == "forcing frequency Ω [rad/s]"
    ax.clear()
    traj["y_full"].sel(output="x1").plot(ax=ax)
    assert ax.get_ylabel() == "full state" and ax.get_xlabel() == "time [s]"
    plt.close(fig)
