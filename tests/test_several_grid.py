"""Issue 25, new-user item 5: the several-element figures draw their FRCs on an Ω grid refined
around the full model's peaks (the errors stay those of the coarse grid)."""

from __future__ import annotations

import numpy as np

from pwlreduce.reproduce.several import REFINE_FACTOR, REFINE_STEPS, refine_windows, refined_frc


def test_refine_windows_are_clipped_and_merged():
    assert refine_windows("0.3:3.0:0.05", [1.35]) == [(1.35 - REFINE_STEPS * 0.05, 1.35 + REFINE_STEPS * 0.05)]
    assert refine_windows("0.3:2.5:0.1", [0.3, 2.5])[0][0] == 0.3
    assert refine_windows("0.3:2.5:0.1", [0.3, 2.5])[-1][1] == 2.5
    assert len(refine_windows("0.3:2.5:0.1", [1.0, 1.0 + REFINE_STEPS * 0.1])) == 1  # overlapping: one


def test_refined_frc_keeps_the_coarse_points_outside_and_is_fine_inside():
    from pwlreduce.frc import SweepOptions, sweep
    from pwlreduce.models import bilinear_damping
    from pwlreduce.reduction.build import build_model

    model = build_model(bilinear_damping(), "full")
    opts = SweepOptions(periods=6, record=2, direction="up")
    grid = "0.5:1.5:0.1"
    res = sweep(model, grid, opts, progress=False)
    om, mx, mn = refined_frc(model, res, grid, [1.0], opts)
    assert np.all(np.diff(om) > 0) and mx.shape == (len(om), res.maxima.shape[1]) == mn.shape
    inside = (om >= 1.0 - REFINE_STEPS * 0.1 - 1e-9) & (om <= 1.0 + REFINE_STEPS * 0.1 + 1e-9)
    assert inside.sum() == 2 * REFINE_STEPS * REFINE_FACTOR + 1
    assert np.allclose(np.diff(om[inside]), 0.1 / REFINE_FACTOR)
    outside = ~inside
    coarse_out = (res.omega < 1.0 - REFINE_STEPS * 0.1 - 1e-9) | (res.omega > 1.0 + REFINE_STEPS * 0.1 + 1e-9)
    assert np.array_equal(om[outside], res.omega[coarse_out])
    assert np.array_equal(mx[outside], res.maxima[coarse_out])
    # the window's first coarse point is kept as computed (the fine sweep continues from its state)
    first = int(np.flatnonzero(inside)[0])
    k = int(np.argmin(np.abs(res.omega - om[first])))
    assert np.array_equal(mx[first], res.maxima[k])
