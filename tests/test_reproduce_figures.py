"""The data that decides what the reproduction's figures mark (not their pixels)."""

import math

import numpy as np

from pwlreduce.reproduce.fig02 import zoom_window
from pwlreduce.reproduce.fig11 import amplitude_jump, period2_band


def test_period2_band_starts_at_the_period_doubling_not_at_a_transient():
    om = np.round(np.arange(2.09, 2.205, 0.01), 2)
    # the full model's quick-mode periods: 2.12 looks period-2 (a transient with multiplier ≈ −0.98)
    period = np.array([1, 1, 1, 2, 2, 0, 2, 2, 2, 2, 2, 2])
    lo, hi = period2_band(om, period, 2.1255)
    assert lo == 2.1255 and hi == 2.2
    assert period2_band(om, np.ones_like(period), 2.1255) is None


def test_period2_band_without_a_period_doubling_needs_three_in_a_row():
    om = np.round(np.arange(2.0, 2.095, 0.01), 2)
    period = np.array([1, 2, 1, 2, 2, 0, 2, 2, 2, 1])
    lo, hi = period2_band(om, period, float("nan"))
    assert (lo, hi) == (2.06, 2.08)
    assert period2_band(om, np.array([1, 2, 2, 1, 2, 2, 1, 1, 1, 1]), float("nan")) is None


def test_amplitude_jump_per_model():
    om = np.round(np.arange(2.09, 2.205, 0.01), 2)
    # max x1 of the full model and the min ROM on the paper's grid near the onset (full mode)
    full = np.array([1.7206, 1.7136, 1.7069, 1.7033, 1.7221, 2.1586, 2.9894, 3.2088, 3.3835, 3.5217, 3.6206, 3.7146])
    rom = np.array([1.7138, 1.7068, 1.7007, 1.7016, 1.7776, 2.8268, 3.0775, 3.2740, 3.4310, 3.5528, 3.6406, 3.7368])
    b, a, r = amplitude_jump(om, full, 1.74, 2.20)
    assert (b, a) == (2.14, 2.15) and math.isclose(r, 2.9894 / 2.1586)
    b, a, r = amplitude_jump(om, rom, 1.74, 2.20)
    assert (b, a) == (2.13, 2.14)  # one grid step before the full model
    # the window limits the search
    assert amplitude_jump(om, full, 2.15, 2.20)[1] == 2.16
    assert all(math.isnan(x) for x in amplitude_jump(om, full, 3.0, 4.0))


def test_zoom_window_is_the_first_sliding_interval_in_the_window():
    T = 6.68
    intervals = [(10.0, 10.05, 0), (139.55, 139.56, 0), (146.24, 146.29, 0)]
    lo, hi = zoom_window(intervals, 133.7, 160.4, T)
    assert math.isclose(lo, 139.55 - T / 40) and math.isclose(hi, 139.56 + T / 40)  # at least T/40
    lo, hi = zoom_window([(140.0, 141.0, 0)], 133.7, 160.4, T)
    assert (lo, hi) == (136.0, 145.0)  # padded by 4 × its length
    assert zoom_window([(10.0, 10.05, 0)], 133.7, 160.4, T) is None


def test_order_study_title_sits_above_the_panel_titles():
    import matplotlib

    matplotlib.use("Agg")
    from pwlreduce.studies.orders import plot_order_study

    rows = [
        {
            "case": c,
            "order": o,
            "residual": 10.0**-k,
            "min_max": 0.1,
            "min_mean": 0.01,
            "max_max": 0.1,
            "max_mean": 0.01,
        }
        for c in ("a", "b")
        for k, o in enumerate(("0", "1", "exact"))
    ]
    fig = plot_order_study(rows, title="a long figure title " * 4)
    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    top = fig._suptitle.get_window_extent(r)
    for ax in fig.axes:
        assert ax.title.get_window_extent(r).y1 <= top.y0 + 1e-6
