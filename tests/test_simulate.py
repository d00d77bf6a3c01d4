"""Exact simulator: closed forms, the API, guards and the result objects."""

import math

import numpy as np
import pytest
from test_simulate_support import bilinear_stiffness_full, continuous_cpwl, linear_solution, pwa

from pwlreduce.engine import EVENT_KINDS, Event, Exact, Scipy, Trajectory, flow, simulate
from pwlreduce.errors import InitialStateError, ParameterError, TimeSpanError, TooManyEventsError


# -- closed forms ---------------------------------------------------------------------------------
def test_single_region_matches_expm_exactly():
    rng = np.random.default_rng(1)
    A = rng.normal(size=(3, 3))
    M = A - (np.max(np.linalg.eigvals(A).real) + 0.5) * np.eye(3)
    N = rng.normal(size=(3, 5))  # two harmonics
    rt = pwa(M, N, np.zeros((0, 3)), omega=1.7)
    z0 = rng.normal(size=3)
    t = np.linspace(0.3, 40.0, 25)
    tr = simulate(rt, (0.3, 40.0), z0, t_eval=t)
    ref = linear_solution(rt, 0, z0, 0.3, t)
    assert tr.n_events == 0 and tr.status == 0
    np.testing.assert_allclose(tr.z, ref, rtol=0, atol=1e-12 * np.max(np.abs(ref)))
    np.testing.assert_allclose(tr.z_end, ref[-1], rtol=0, atol=1e-12 * np.max(np.abs(ref)))


def test_one_state_two_regions_closed_form():
    # ż = 1 − z below z = 0.5, ż = 1.5 − 2z above (continuous at 0.5); from 0 the crossing is at ln 2
    rt = pwa([[[-2.0]], [[-1.0]]], [[[1.5, 0, 0]], [[1.0, 0, 0]]], [[1.0]], [[-0.5, 0, 0]], ros=[1, 0])
    t = np.linspace(0, 3, 301)
    tr = simulate(rt, (0, 3), [0.0], t_eval=t)
    assert [e.kind for e in tr.events] == ["crossing"]
    ev = tr.events[0]
    assert abs(ev.t - math.log(2)) < 1e-14
    assert (ev.region_before, ev.region_after) == (1, 0)
    assert abs(ev.z[0] - 0.5) < 1e-15
    ref = np.where(t < math.log(2), 1 - np.exp(-t), 0.75 - 0.25 * np.exp(-2 * (t - math.log(2))))
    np.testing.assert_allclose(tr.z[:, 0], ref, rtol=0, atol=2e-15)
    np.testing.assert_array_equal(tr.region, np.where(t < math.log(2), 1, 0))


def test_two_state_oscillator_event_times():
    # x = cos t (λ = ±i, undamped): crossings of x = c at ±arccos(c) + 2πk, to 1e-12 over 10 periods
    c = 0.3
    rt = pwa([[0, 1.0], [-1.0, 0]], np.zeros((2, 3)), [[1.0, 0]], [[-c, 0, 0]], ros=[0, 0])
    tr = simulate(rt, (0, 20 * np.pi), [1.0, 0.0])
    a = math.acos(c)
    ref = np.sort(np.concatenate([a + 2 * np.pi * np.arange(10), 2 * np.pi - a + 2 * np.pi * np.arange(10)]))
    got = tr.crossings()
    assert got.shape == ref.shape
    assert np.max(np.abs(got - ref)) < 1e-12
    np.testing.assert_allclose(tr.z[:, 0], np.cos(tr.t), atol=1e-13)


def test_stiff_model_exact_whatever_eps():
    # ε = 1e-4 makes the fast eigenvalues ~ −500 ± 1e4 i: the exact flow does not care
    rt = bilinear_stiffness_full(eps=1e-4)
    t = np.linspace(0, 3, 31)
    tr = simulate(rt, (0, 3), [0.1, 0, 0, 0], t_eval=t)
    # before the first crossing the solution is region +'s linear one
    t1 = tr.events[0].t
    early = t < t1
    ref = linear_solution(rt, 0, [0.1, 0, 0, 0], 0.0, t[early])
    np.testing.assert_allclose(tr.z[early], ref, atol=1e-10 * np.max(np.abs(ref)))
    for e in tr.events:
        assert abs(e.z[0]) < 1e-10


def test_events_lie_on_their_surfaces_and_regions_chain():
    rt = bilinear_stiffness_full(omega=1.2)
    tr = simulate(rt, (0, 60), [0.2, -0.1, 0.0, 0.3])
    assert tr.n_events > 10
    prev = None
    for e in tr.events:
        s = rt.switching_values(e.z, e.t)[e.surface]
        assert abs(s) < 1e-10
        if prev is not None:
            assert e.region_before == prev.region_after
            assert e.t >= prev.t
        prev = e


# -- models with runtime(omega), lift -------------------------------------------------------------
def test_model_with_runtime_needs_omega():
    class Wrapper:
        def runtime(self, omega):
            return bilinear_stiffness_full(omega=omega)

    with pytest.raises(ParameterError, match="omega"):
        simulate(Wrapper(), (0, 1))
    tr = simulate(Wrapper(), (0, 5), omega=0.8)
    ref = simulate(bilinear_stiffness_full(omega=0.8), (0, 5))
    np.testing.assert_array_equal(tr.z, ref.z)


def test_rom_lift_reconstructs_fast_variables():
    from pwlreduce.models import bilinear_stiffness
    from pwlreduce.reduction import reduce

    rom = reduce(bilinear_stiffness(eps=0.01), "max")
    rt = rom.runtime(1.0)
    tr = simulate(rom, (0, 30), omega=1.0, n_samples=500)
    assert tr.y_full.shape == (500, len(rt.output_names))
    assert tr.output_names == tuple(rt.output_names)
    # away from the surfaces the simulation's region is the one lift picks
    s = rt.switching_values(tr.z, tr.t)
    away = np.all(np.abs(s) > 1e-9, axis=1)
    np.testing.assert_allclose(tr.y_full[away], rt.lift(tr.z[away], tr.t[away]), atol=1e-13)
    # the slow states are the first two outputs (x1, x2) of the lift
    np.testing.assert_allclose(tr.y_full[:, :2], tr.z, atol=1e-12)


def test_full_model_lift_is_identity():
    rt = bilinear_stiffness_full()
    tr = simulate(rt, (0, 10), [0.1, 0.2, 0.0, 0.0], n_samples=101)
    np.testing.assert_array_equal(tr.y_full, tr.z)


# -- sampling, results -----------------------------------------------------------------------------
def test_default_grid_and_user_grid():
    rt = bilinear_stiffness_full()
    tr = simulate(rt, (1.0, 5.0), n_samples=9)
    np.testing.assert_array_equal(tr.t, np.linspace(1.0, 5.0, 9))
    assert tr.t[0] == 1.0 and tr.t[-1] == 5.0
    grid = np.array([1.0, 1.5, 4.99])
    tr2 = simulate(rt, (1.0, 5.0), t_eval=grid)
    np.testing.assert_array_equal(tr2.t, grid)
    np.testing.assert_allclose(tr2.z[1], tr.z[1], atol=1e-14)
    np.testing.assert_allclose(tr.z_end, tr.z[-1], atol=1e-14)
    assert tr.t_end == 5.0


def test_trajectory_tables_and_xarray():
    pytest.importorskip("xarray")
    rt = bilinear_stiffness_full()
    tr = simulate(rt, (0, 20), n_samples=50)
    assert isinstance(tr, Trajectory)
    rows = tr.events_table()
    assert len(rows) == tr.n_events > 0
    assert all(isinstance(e, Event) for e in tr.events)
    assert rows[0] == (tr.events[0].t, "s0", "crossing")
    assert all(k in EVENT_KINDS for _, _, k in rows)
    ds = tr.to_xarray()
    assert ds["z"].shape == (50, 4)
    assert list(ds["state"].values) == ["x1", "x2", "y1", "y2"]
    assert ds.sizes["event"] == tr.n_events
    np.testing.assert_array_equal(ds["event_t"].values, [e.t for e in tr.events])
    assert ds.attrs["status"] == 0


def test_results_are_read_only():
    tr = simulate(bilinear_stiffness_full(), (0, 2), n_samples=5)
    with pytest.raises(ValueError):
        tr.z[0, 0] = 1.0
    with pytest.raises(Exception):
        tr.status = 3


# -- strategies -----------------------------------------------------------------------------------
def test_strategy_objects_and_options():
    rt = bilinear_stiffness_full()
    a = simulate(rt, (0, 5), method="scipy", rtol=1e-11, atol=1e-13)
    b = simulate(rt, (0, 5), method=Scipy(method="LSODA", rtol=1e-11, atol=1e-13))
    np.testing.assert_array_equal(a.z, b.z)
    assert a.method == "scipy:LSODA"
    c = simulate(rt, (0, 5), method=Exact(), cond_max=1e6)
    assert c.method == "exact"
    with pytest.raises(ParameterError, match="method"):
        simulate(rt, (0, 5), method="euler")
    with pytest.raises(ParameterError, match="options"):
        simulate(rt, (0, 5), method="exact", rtol=1e-3)
    with pytest.raises(ParameterError, match="rtol"):
        Scipy(rtol=-1)
    with pytest.raises(ParameterError, match="method"):
        Scipy(method="Euler")
    with pytest.raises(ParameterError, match="fallback"):
        Exact(fallback="sometimes")
    with pytest.raises(ParameterError, match="cond_max"):
        Exact(cond_max=0)


# -- guards -----------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "span, what", [((5.0, 1.0), "reversed"), ((2.0, 2.0), "empty"), ((0.0, np.inf), "finite"), ((0.0,), "pair")]
)
def test_bad_time_span(span, what):
    rt = bilinear_stiffness_full()
    with pytest.raises(TimeSpanError, match=what) as info:
        simulate(rt, span)
    assert isinstance(info.value, ValueError)
    with pytest.raises(TimeSpanError):
        flow(rt, np.zeros(4), *(tuple(span) + (0.0,))[:2]) if len(span) == 2 else flow(rt, np.zeros(4), 0.0, 0.0)


def test_bad_t_eval():
    rt = bilinear_stiffness_full()
    with pytest.raises(TimeSpanError, match="inside t_span"):
        simulate(rt, (0, 1), t_eval=[0.0, 2.0])
    with pytest.raises(TimeSpanError, match="sorted"):
        simulate(rt, (0, 1), t_eval=[0.5, 0.2])


@pytest.mark.parametrize(
    "z0, what",
    [
        (np.zeros(3), r"shape \(4,\)"),
        (np.zeros((4, 1)), r"shape \(4,\)"),
        ([0, np.nan, 0, 0], "x2"),
        ("abc", "numbers"),
    ],
)
def test_bad_initial_state(z0, what):
    rt = bilinear_stiffness_full()
    with pytest.raises(InitialStateError, match=what):
        simulate(rt, (0, 1), z0)
    with pytest.raises(InitialStateError):
        flow(rt, z0, 0.0, 1.0)


def test_too_many_events_names_the_option():
    # a fast undamped oscillator crosses x = 0 about 3000 times in 100 time units
    w = 100.0
    rt = pwa([[0, 1.0], [-w * w, 0]], np.zeros((2, 3)), [[1.0, 0]], ros=[0, 0])
    with pytest.raises(TooManyEventsError, match="max_events=100") as info:
        simulate(rt, (0, 100), [1.0, 0.0], max_events=100)
    assert "raise 'max_events'" in str(info.value)
    # 100/π crossings per time unit is a regular rate, not chattering: the message says so
    assert "normal switching rate" in str(info.value) and "Zeno" not in str(info.value)
    assert isinstance(info.value, RuntimeError)
    with pytest.raises(TooManyEventsError):
        flow(rt, [1.0, 0.0], 0.0, 100.0, max_events=100)
    with pytest.raises(TooManyEventsError):
        simulate(rt, (0, 100), [1.0, 0.0], max_events=100, method="scipy", rtol=1e-8)
    # with room enough it runs and the count is right: x = cos(100 t) has 3183 zeros in (0, 100)
    tr = simulate(rt, (0, 100), [1.0, 0.0], max_events=10_000, n_samples=3)
    assert tr.n_events == math.floor(100 * 100 / math.pi + 0.5)


def test_unforced_system_at_rest_has_no_events():
    # s ≡ 0 along the whole trajectory: no chattering, no events
    rt = continuous_cpwl(-np.eye(2), np.zeros((2, 3)), [[0.5, 0.1]], [[1.0, 0.0]], [[0, 0, 0]])
    tr = simulate(rt, (0, 10), None)
    assert tr.n_events == 0
    np.testing.assert_array_equal(tr.z_end, 0.0)


def test_too_many_events_message_tells_a_long_run_from_chattering():
    from pwlreduce.engine._common import CHATTER_EVENTS_PER_PERIOD, too_many_events_message

    # 10 events a time unit at Ω = 1: 2π·10 ≈ 62.8 a forcing period
    long_run = too_many_events_message("simulate", 50, 5.0, 1.0, np.arange(50) * 0.1, "s")
    assert "62.8 per forcing period" in long_run and "Zeno" not in long_run
    assert "the last on surface 's' at t=4.9" in long_run
    # events 1e-9 apart: far above the threshold, a chattering or Zeno point
    rate = 2 * math.pi / 1e-9
    assert rate > CHATTER_EVENTS_PER_PERIOD
    chatter = too_many_events_message("simulate", 50, 1.0, 1.0, 1.0 + np.arange(50) * 1e-9, "s")
    assert "chatters" in chatter and "per forcing period" not in chatter
    # no logged events (or a single one): no rate to tell, so the cautious message
    assert "chatters" in too_many_events_message("simulate", 50, 1.0, 1.0, [], None)
    assert "the last on surface" not in too_many_events_message("simulate", 50, 1.0, 1.0, [], None)
