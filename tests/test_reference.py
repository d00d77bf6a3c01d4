"""The one scipy reference driver (pwlreduce.engine.reference) against the exact simulator:
region restarts, Filippov sliding, output extrema over windows, and the sweep engine."""

import warnings

import numpy as np
import pytest
from test_filippov import relay

from pwlreduce.engine import Scipy, simulate
from pwlreduce.engine.reference import run_reference
from pwlreduce.errors import ParameterError, SlowFastWarning
from pwlreduce.frc import ScipySweep, SweepOptions, sweep
from pwlreduce.models import bilinear_damping, bilinear_stiffness
from pwlreduce.reduction import build_model

TIGHT = Scipy(method="DOP853", rtol=1e-12, atol=1e-14)


def _rom(factory, variant, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SlowFastWarning)
        return build_model(factory(eps=0.01, **kw), variant)


def test_region_restarts_match_the_exact_simulator():
    model = _rom(bilinear_stiffness, "max")
    rt = model.runtime(0.94)
    z0 = 0.1 * np.ones(rt.n_states)
    ex = simulate(rt, (0.0, 30.0), z0, n_samples=2)
    run = run_reference(rt, 0.0, 30.0, z0, TIGHT)
    assert run.status == 0 and run.t_end == 30.0
    assert len(run.events) == len(ex.events) > 10
    assert [(e.kind, e.surface, e.region_before, e.region_after) for e in run.events] == [
        (e.kind, e.surface, e.region_before, e.region_after) for e in ex.events
    ]
    np.testing.assert_allclose([e.t for e in run.events], [e.t for e in ex.events], rtol=0, atol=1e-10)
    np.testing.assert_allclose(run.z_end, ex.z_end, rtol=0, atol=1e-10 * np.max(np.abs(ex.z_end)))


def test_filippov_sliding_matches_the_exact_simulator():
    rt = relay()
    ex = simulate(rt, (0.0, 4.0), [0.0, 0.5], n_samples=2)
    run = run_reference(rt, 0.0, 4.0, np.array([0.0, 0.5]), TIGHT, sliding="filippov")
    assert [e.kind for e in run.events] == [e.kind for e in ex.events] == ["sliding-start", "sliding-end"]
    np.testing.assert_allclose([e.t for e in run.events], [e.t for e in ex.events], rtol=0, atol=1e-10)
    np.testing.assert_allclose(np.array(run.intervals), np.array(ex.sliding_intervals), rtol=0, atol=1e-10)
    np.testing.assert_allclose(run.z_end, ex.z_end, rtol=0, atol=1e-10)
    # the same model with sliding="stop" stops at the onset
    stop = run_reference(rt, 0.0, 4.0, np.array([0.0, 0.5]), TIGHT)
    assert stop.status == 1 and stop.events[-1].kind == "sliding-start"
    assert stop.t_end == pytest.approx(ex.events[0].t, abs=1e-10)


def test_fig2_rom_filippov_reference_matches_exact_over_periods():
    W = 0.94
    T = 2 * np.pi / W
    rom = _rom(bilinear_damping, "discontinuous", c_plus=1.8, c_minus=0.01)
    rt = rom.runtime(W)
    ex = simulate(rt, (0.0, 12 * T), n_samples=2)
    run = run_reference(rt, 0.0, 12 * T, np.zeros(rt.n_states), TIGHT, sliding="filippov")
    assert len(run.intervals) >= 5
    assert [(e.kind, e.surface) for e in run.events] == [(e.kind, e.surface) for e in ex.events]
    np.testing.assert_allclose(np.array(run.intervals), np.array(ex.sliding_intervals), rtol=0, atol=1e-9)
    np.testing.assert_allclose(run.z_end, ex.z_end, rtol=0, atol=1e-9 * np.max(np.abs(ex.z_end)))


def test_window_extrema_bound_the_dense_samples():
    model = _rom(bilinear_stiffness, "min")
    rt = model.runtime(1.3)
    T = rt.period
    t = np.linspace(2 * T, 3 * T, 4001)
    ex = simulate(rt, (0.0, 3 * T), t_eval=t)
    run = run_reference(rt, 0.0, 3 * T, np.zeros(rt.n_states), TIGHT, t_eval=t, windows=[(2 * T, 3 * T)])
    np.testing.assert_allclose(run.y, ex.y_full, rtol=0, atol=1e-9)
    # refined extrema: never below the sampled ones, and above them by at most the sampling error
    hi, lo = ex.y_full.max(axis=0), ex.y_full.min(axis=0)
    scale = np.max(np.abs(ex.y_full))
    assert np.all(run.maxima[0] >= hi - 1e-9 * scale) and np.all(run.minima[0] <= lo + 1e-9 * scale)
    assert np.max(run.maxima[0] - hi) < 1e-5 * scale and np.max(lo - run.minima[0]) < 1e-5 * scale


def test_sweep_of_a_sliding_rom_matches_the_exact_sweep():
    """The Fig. 2 ROM slides once per period: the reference sweep follows it (Filippov); its
    extrema match the exact sweep, and the exact simulator sampled densely around them."""
    rom = _rom(bilinear_damping, "discontinuous", c_plus=1.8, c_minus=0.01)
    omegas = [0.9, 0.94]
    opt = SweepOptions(periods=10, record=2)
    a = sweep(rom, omegas, opt, progress=False)
    b = sweep(rom, omegas, opt, method=ScipySweep(rtol=1e-12, atol=1e-14), progress=False)
    assert a.attrs.get("n_sliding_frequencies", 0) >= 1
    np.testing.assert_allclose(b.maxima, a.maxima, rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(b.minima, a.minima, rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(b.z_end, a.z_end, rtol=1e-10, atol=1e-12)
    # at Ω = 0.94, against the exact simulator on the recorded window: samples every 4e-5 and a
    # finer grid around each sampled extremum (the error of a sampled extremum is quadratic)
    rt = rom.runtime(0.94)
    T = rt.period
    t = np.linspace(10 * T, 12 * T, 300_001)
    y = simulate(rt, (0.0, 12 * T), a.z_end[0], t_eval=t).y_full
    for i in range(y.shape[1]):
        for k, ref, pick in (
            (int(np.argmax(y[:, i])), b.maxima[1, i], np.max),
            (int(np.argmin(y[:, i])), b.minima[1, i], np.min),
        ):
            tf = np.linspace(t[max(k - 2, 0)], t[min(k + 2, t.size - 1)], 4001)
            yf = simulate(rt, (0.0, 12 * T), a.z_end[0], t_eval=np.concatenate([[0.0], tf])).y_full[1:, i]
            assert abs(ref - pick(yf)) < 1e-12 * max(1.0, np.max(np.abs(y)))


def test_one_call_mode_matches_restarts_on_the_full_model():
    model = build_model(bilinear_damping(), "full")
    opt = SweepOptions(periods=6, record=2)
    a = sweep(model, [1.1], opt, method=ScipySweep(rtol=1e-11, atol=1e-13), progress=False)
    b = sweep(model, [1.1], opt, method=ScipySweep(rtol=1e-11, atol=1e-13, restart_at_events=False), progress=False)
    np.testing.assert_allclose(b.maxima, a.maxima, rtol=1e-6)
    with pytest.raises(ParameterError, match="restart_at_events"):
        simulate(model, (0, 1), omega=1.0, method=Scipy(restart_at_events=False))


def test_scipy_sweep_is_the_scipy_strategy():
    eng = ScipySweep()
    assert isinstance(eng, Scipy) and eng.method == "DOP853" and eng.restart_at_events
    assert Scipy().method == "LSODA"
    with pytest.raises(ParameterError, match="restart_at_events"):
        ScipySweep(restart_at_events=1)
